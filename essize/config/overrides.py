"""Changes to a study: ``--set dotted.key=value`` overrides on the YAML tree, :func:`study_with`
on a validated study, and the study of one scenario."""

from __future__ import annotations

import copy
from collections.abc import Iterable
from typing import Any

from pydantic import ValidationError

from essize import session
from essize.config.base import ALTERNATIVE_KEYS
from essize.config.checks import check_study
from essize.config.effort_tables import REPLACES
from essize.config.limits import YAML_LIMIT_KEYS
from essize.config.presets import resolve_presets
from essize.config.reading import ASCII_INDEX, current_limit, parse_yaml_value, shown
from essize.config.scenarios import Scenario
from essize.config.study import Study
from essize.config.validation import problems_from_validation
from essize.errors import MISSING, ConfigError, Problem


def parse_override(text: str) -> tuple[tuple[str, ...], Any]:
    """Split one ``--set dotted.key=value`` override into its key path and YAML value.

    Raises :class:`ConfigError` if the text has no ``=``, an empty key, or a value that is
    not valid YAML.
    """
    key, sep, raw = text.partition("=")
    key = key.strip()
    if not sep or not key or any(not part for part in key.split(".")):
        raise ConfigError([Problem(key or text, MISSING,
                                   "an override must look like dotted.key=value, e.g. "
                                   "--set train.mass_t=760", source="--set")])
    most = current_limit("max_yaml_depth")
    if len(key.split(".")) > most:
        raise ConfigError([Problem(shown(key), MISSING, f"a key of at most {most} parts "
                                   "(limits.max_yaml_depth)", source="--set")])
    return tuple(key.split(".")), parse_yaml_value(raw, key, "--set")


def yaml_limit_overrides(overrides: Iterable[str]) -> dict[str, int]:
    """The YAML limits among ``--set`` overrides (``limits.max_yaml_nodes=1e6``), to read
    the study under (:func:`~essize.config.reading.yaml_limits`). A value that is not a
    whole number >= 1 is left out here; validating the study reports it at its key."""
    out: dict[str, int] = {}
    for text in overrides:
        key, sep, raw = text.partition("=")
        parts = key.strip().split(".")
        if not sep or len(parts) != 2 or parts[0] != "limits" or parts[1] not in YAML_LIMIT_KEYS:
            continue
        try:
            value = parse_yaml_value(raw, key.strip())
        except ConfigError:
            continue
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        if isinstance(value, int) and not isinstance(value, bool) and value >= 1:
            out[parts[1]] = value
    return out


def set_path(data: dict, path: tuple[str, ...], value: Any,
             source: str = "--set") -> Problem | None:
    """Set ``data[path[0]][path[1]]... = value`` in place, creating missing mappings; a
    numeric part indexes into a list (``timetable.periods.1.headway_s``).

    A key that has an alternative spelling in other units (``ALTERNATIVE_KEYS``) replaces
    it, and an effort table its envelope keys (``essize.config.effort_tables.REPLACES``).
    NumPy scalars are stored as plain Python numbers. Returns a Problem (and changes
    nothing) if the path runs through a value that is not a mapping.
    """
    node: Any = data
    for i, part in enumerate(path[:-1]):
        if isinstance(node, list):           # a list entry by its index: periods.0.name
            if not _index_ok(part, node):
                return Problem(shown(".".join(path[: i + 1])), shown(part),
                               _index_expected(node), source=source)
            child = node[int(part)]
        else:
            child = node.get(part)
            if child is None:
                child = node[part] = {}
        if not isinstance(child, dict | list):
            return Problem(".".join(path[: i + 1]), child,
                           "a mapping, so that sub-keys can be set", source=source)
        node = child
    return _set_last(node, path, value, source)


def _index_expected(node: list) -> str:
    """What a list index into ``node`` must be."""
    if not node:
        return "an index into a list, but the list is empty"
    return f"a list index from 0 to {len(node) - 1}, in digits 0-9"


def _index_ok(part: str, node: list) -> bool:
    """An index of ``node`` written in ASCII digits ('²'.isdigit() is True; int('²') fails)."""
    return ASCII_INDEX.fullmatch(part) is not None and int(part) < len(node)


def _set_last(node: Any, path: tuple[str, ...], value: Any, source: str) -> Problem | None:
    """The last step of :func:`set_path`."""
    last = path[-1]
    if hasattr(value, "item") and getattr(value, "ndim", None) == 0:
        value = value.item()  # numpy scalar -> Python number
    if isinstance(node, list):
        if not _index_ok(last, node):
            return Problem(shown(".".join(path)), shown(last), _index_expected(node),
                           source=source)
        node[int(last)] = value
        return None
    for group in ALTERNATIVE_KEYS:
        if last in group:
            for other in group - {last}:
                node.pop(other, None)
    for other in REPLACES.get(last, ()) if value is not None else ():
        node.pop(other, None)  # an effort table replaces its envelope keys
    if value is None:  # null removes the key, so that its default applies
        node.pop(last, None)
        return None
    node[last] = value
    return None


def apply_overrides(data: dict, overrides: Iterable[str]) -> tuple[dict, set[tuple[str, ...]]]:
    """Return a copy of ``data`` with the ``--set`` overrides applied, and their key paths."""
    data = copy.deepcopy(data)
    paths: set[tuple[str, ...]] = set()
    problems: list[Problem] = []
    for text in overrides:
        try:
            path, value = parse_override(text)
        except ConfigError as exc:
            problems += exc.problems
            continue
        problem = set_path(data, path, value)
        if problem is None:
            paths.add(path)
        else:
            problems.append(problem)
    if problems:
        raise ConfigError(problems)
    return data, paths


def scenario_study(study: Study, scenario: Scenario) -> Study:
    """The study of one scenario: load factors scaled, changes applied, no scenarios
    block. ConfigError if the result is not a valid study (e.g. a load factor above 2).
    The same study and scenario objects give the same (frozen) result, built once (kept in
    the session's ``scenario_studies``, :mod:`essize.session`: a study is checked by
    building its scenarios' studies and simulated by building them again, each a
    validation of the whole study)."""
    kept = session.current().scenario_studies
    key = (id(study), id(scenario))
    hit = kept.get(key)
    if hit is not None and hit[0] is study and hit[1] is scenario:
        return hit[2]
    variant = _scenario_study(study, scenario)
    kept.put(key, (study, scenario, variant))
    return variant


def _scenario_study(study: Study, scenario: Scenario) -> Study:
    changes: dict[str, Any] = {"scenarios": None}
    if study.timetable is not None and scenario.load_factor_scale != 1.0:
        f = scenario.load_factor_scale
        periods = []
        for per in study.timetable.periods:
            d = per.model_dump(exclude_none=True)
            d["load_factor"] = per.load_factor * f
            if per.load_factors is not None:
                d["load_factors"] = {k: [x * f for x in v]
                                     for k, v in per.load_factors.model_dump(
                                         exclude_none=True).items()}
            periods.append(d)
        changes["timetable.periods"] = periods
    if scenario.out_of_service and study.supply is not None:
        out = set(scenario.out_of_service)
        changes["supply.substations"] = [
            {**sub.model_dump(exclude_none=True), "in_service": False} if sub.name in out
            else sub.model_dump(exclude_none=True) for sub in study.supply.substations]
    changes.update(scenario.changes)
    return study_with(study, changes)


def study_with(study: Study, changes: dict[str, Any]) -> Study:
    """A copy of ``study`` with dotted-key changes (``{"train.mass_t": 760}``), validated
    like a study file (so a sweep can never build an impossible study). A value of None
    removes the key (its default applies).

    Only the top-level blocks the changes touch are dumped and validated again; the others
    go to the validation as the (frozen, validated) models they are, which pydantic takes
    as they are (``revalidate_instances="never"``): a plan's study changes only ``supply``
    and ``sizing``, and its line, train and timetable are not validated again (a local
    search's trial validates its study and its three scenarios' each time)."""
    touched = {key.split(".", 1)[0] for key in changes}
    data = {name: (getattr(study, name) if name not in touched
                   else study.model_dump(include={name}, exclude_none=True).get(name))
            for name in type(study).model_fields}
    data = {name: value for name, value in data.items() if value is not None}
    if "train.preset" in changes:   # another preset is another train: start from it
        data["train"] = {}
    problems = []
    paths: set[tuple[str, ...]] = set()
    for key, value in changes.items():
        path = tuple(key.split("."))
        problem = set_path(data, path, value, source="change")
        if problem is not None:
            problems.append(problem)
        paths.add(path)
    name = study.name or "<study>"
    if problems:
        raise ConfigError(problems, study=name)
    data = resolve_presets(data)
    try:
        variant = Study.model_validate(data)
    except ValidationError as exc:
        problems = problems_from_validation(exc, {}, paths, name, set_label="change")
        raise ConfigError(problems, study=name) from None
    problems = check_study(variant, scenario_study)
    if problems:
        raise ConfigError(problems, study=name)
    return variant
