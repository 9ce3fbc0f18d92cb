"""Read, override and validate a study: the whole path from a file or a dict to a
:class:`~essize.config.study.Study`."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

from pydantic import ValidationError

from essize.config.checks import check_study
from essize.config.overrides import apply_overrides, scenario_study, yaml_limit_overrides
from essize.config.presets import resolve_presets
from essize.config.reading import read_yaml, yaml_limits
from essize.config.study import Study
from essize.config.validation import problems_from_validation
from essize.errors import ConfigError, Problem


def validate_study(
    data: dict,
    *,
    overrides: Iterable[str] = (),
    lines: dict[tuple[str, ...], int] | None = None,
    source: str = "<dict>",
) -> Study:
    """Validate a study given as a plain dict (as from YAML), applying ``--set`` overrides."""
    try:
        data, set_paths = apply_overrides(data, overrides)
    except ConfigError as exc:
        raise ConfigError(exc.problems, study=source) from None
    try:
        data = resolve_presets(data)
    except ConfigError as exc:
        raise ConfigError([_locate(p, lines or {}, set_paths, source) for p in exc.problems],
                          study=source) from None
    try:
        study = Study.model_validate(data)
    except ValidationError as exc:
        problems = problems_from_validation(exc, lines or {}, set_paths, source)
        raise ConfigError(problems, study=source) from None
    problems = check_study(study, scenario_study)
    if problems:
        raise ConfigError([_locate(p, lines or {}, set_paths, source) for p in problems],
                          study=source)
    return study


def _locate(problem: Problem, lines: dict[tuple[str, ...], int],
            set_paths: set[tuple[str, ...]], source: str) -> Problem:
    """Give a consistency problem its file line (or mark it as coming from --set)."""
    loc = tuple(problem.path.split(".")) if problem.path else ()
    if any(loc[: len(p)] == p for p in set_paths):
        return Problem(problem.path, problem.value, problem.expected, None, "--set")
    line = next((lines[loc[:i]] for i in range(len(loc), 0, -1) if loc[:i] in lines), None)
    return Problem(problem.path, problem.value, problem.expected, line, source)


def load_study(path: str | Path, overrides: Iterable[str] = ()) -> Study:
    """Read, override and validate a study file.

    Parameters
    ----------
    path : the YAML study file
    overrides : ``dotted.key=value`` strings (the CLI's ``--set``), validated like the file;
        ``limits.max_yaml_depth``, ``max_yaml_nodes``, ``max_int_digits`` and
        ``max_file_bytes`` among them apply while the file is read

    Raises
    ------
    ConfigError : every problem found, with key path, value, expectation and line
    """
    overrides = list(overrides)
    with yaml_limits(**yaml_limit_overrides(overrides)):   # --set limits.max_yaml_* first
        data, lines = read_yaml(path)
        return validate_study(data, overrides=overrides, lines=lines, source=str(path))
