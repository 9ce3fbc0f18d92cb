"""Study configuration: YAML -> validated, frozen models.

A study is a YAML document, read with ``yaml.safe_load`` semantics plus YAML 1.2 floats
(``1e3``) and limits on nesting, alias expansion and integer size (:class:`StudyLoader`,
:data:`MAX_YAML_DEPTH`, :data:`MAX_YAML_NODES`, :data:`MAX_INT_DIGITS`). Every quantity's
unit is in its key name (``mass_t``, ``v_max_mps``, ``gradient_deg``); inside the code the
models expose SI values through properties (``Train.mass_kg``, ``Run.gradient_rad``).

Validation happens before any modelling: unknown keys, wrong types and physically impossible
values are all collected and raised together as one :class:`~essize.errors.ConfigError`,
each problem with its key path, value, expectation and file line.

One idea per module; every public name is importable from ``essize.config`` itself:

- schema, one module per block: :mod:`~essize.config.train` (``train``, ``environment``,
  ``run``), :mod:`~essize.config.line`, :mod:`~essize.config.timetable`,
  :mod:`~essize.config.driving`, :mod:`~essize.config.supply`,
  :mod:`~essize.config.scenarios`, :mod:`~essize.config.sizing`, :mod:`~essize.config.limits`,
  the whole :mod:`~essize.config.study`, and the shared :mod:`~essize.config.base` types;
- :mod:`~essize.config.checks`: the consistency checks across keys;
- :mod:`~essize.config.allocation`: what a study will allocate, against its ``limits``;
- :mod:`~essize.config.reading`: YAML read safely, with line marks and the YAML limits;
- :mod:`~essize.config.validation`: pydantic's errors as keyed problems;
- :mod:`~essize.config.overrides`: ``--set``, :func:`study_with`, :func:`scenario_study`;
- :mod:`~essize.config.presets`: rolling-stock and technology presets, bundled studies;
- :mod:`~essize.config.loading`: :func:`load_study` and :func:`validate_study`.
"""

from __future__ import annotations

from essize.config.base import (
    ALTERNATIVE_KEYS,
    CONVENTIONS,
    Convention,
    Efficiency,
    Fraction,
    Km,
    LoadFactor,
    NonNegative,
    Positive,
)
from essize.config.checks import (
    check_driving,
    check_line,
    check_scenarios,
    check_sizing,
    check_study,
    check_supply,
    check_timetable,
)
from essize.config.driving import Driving, InterstationDriving
from essize.config.line import Curve, GradientSegment, Line, SpeedLimit, Station
from essize.config.loading import load_study, validate_study
from essize.config.overrides import (
    apply_overrides,
    parse_override,
    scenario_study,
    set_path,
    study_with,
)
from essize.config.presets import (
    bundled_config,
    data_dir,
    default_run_study_path,
    default_study_path,
    resolve_presets,
    technology_presets,
    train_presets,
)
from essize.config.reading import (
    MAX_FILE_BYTES,
    MAX_INT_DIGITS,
    MAX_YAML_DEPTH,
    MAX_YAML_NODES,
    StudyLoader,
    YamlLimitError,
    check_regular_file,
    load_yaml_text,
    parse_yaml_value,
    read_user_text,
    read_yaml,
)
from essize.config.scenarios import DEFAULT_SCENARIO, Scenario
from essize.config.sizing import (
    ALTERNATIVES,
    EXPORT_PRICE_DEFAULT,
    OM_PCT_DEFAULT,
    Alternative,
    Inverter,
    Sizing,
    Technology,
)
from essize.config.study import Study
from essize.config.supply import (
    DUTY_CLASSES,
    Conductors,
    DutyClass,
    EssSite,
    Rectifier,
    RectifierRating,
    Reversible,
    SubstationSite,
    Supply,
)
from essize.config.timetable import LoadProfile, Period, Timetable, parse_hhmm
from essize.config.train import Environment, Run, Train
from essize.config.validation import problems_from_validation

__all__ = [
    "ALTERNATIVES",
    "ALTERNATIVE_KEYS",
    "CONVENTIONS",
    "DEFAULT_SCENARIO",
    "DUTY_CLASSES",
    "EXPORT_PRICE_DEFAULT",
    "MAX_FILE_BYTES",
    "MAX_INT_DIGITS",
    "MAX_YAML_DEPTH",
    "MAX_YAML_NODES",
    "OM_PCT_DEFAULT",
    "Alternative",
    "Conductors",
    "Convention",
    "Curve",
    "Driving",
    "DutyClass",
    "Efficiency",
    "Environment",
    "EssSite",
    "Fraction",
    "GradientSegment",
    "InterstationDriving",
    "Inverter",
    "Km",
    "Line",
    "LoadFactor",
    "LoadProfile",
    "NonNegative",
    "Period",
    "Positive",
    "Rectifier",
    "RectifierRating",
    "Reversible",
    "Run",
    "Scenario",
    "Sizing",
    "SpeedLimit",
    "Station",
    "Study",
    "StudyLoader",
    "SubstationSite",
    "Supply",
    "Technology",
    "Timetable",
    "Train",
    "YamlLimitError",
    "apply_overrides",
    "bundled_config",
    "check_driving",
    "check_line",
    "check_regular_file",
    "check_scenarios",
    "check_sizing",
    "check_study",
    "check_supply",
    "check_timetable",
    "data_dir",
    "default_run_study_path",
    "default_study_path",
    "load_study",
    "load_yaml_text",
    "parse_hhmm",
    "parse_override",
    "parse_yaml_value",
    "problems_from_validation",
    "read_user_text",
    "read_yaml",
    "resolve_presets",
    "scenario_study",
    "set_path",
    "study_with",
    "technology_presets",
    "train_presets",
    "validate_study",
]
