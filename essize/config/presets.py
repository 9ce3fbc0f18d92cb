"""Presets and bundled files: rolling stock (``data/trains``), storage technologies
(``data/technologies``) and the bundled studies (``configs/``)."""

from __future__ import annotations

from pathlib import Path

from essize.config.base import ALTERNATIVE_KEYS
from essize.config.effort_tables import drop_replaced
from essize.config.reading import read_yaml
from essize.errors import ConfigError, Problem


def data_dir() -> Path:
    """The reference data folder (``data/`` of the repository, bundled in the wheel)."""
    here = Path(__file__).resolve().parents[1]   # the essize package
    for candidate in (here / "_bundled" / "data", here.parent / "data"):
        if candidate.is_dir():
            return candidate
    raise ConfigError([Problem("", "data", "the bundled data folder is missing from this "
                               "installation")])


def train_presets() -> list[str]:
    """Names of the rolling-stock presets in ``data/trains``."""
    return sorted(p.stem for p in (data_dir() / "trains").glob("*.yaml"))


def technology_presets() -> list[str]:
    """Names of the storage technology presets in ``data/technologies``."""
    return sorted(p.stem for p in (data_dir() / "technologies").glob("*.yaml"))


def _resolve_technologies(data: dict) -> dict:
    """``sizing.technologies: [{preset: NAME, ...}]`` -> the preset's keys, overridden by
    the study's own; no ``technologies`` key -> the supercapacitor preset."""
    sizing = data.get("sizing")
    if not isinstance(sizing, dict):
        return data
    techs = sizing.get("technologies", [{"preset": "supercapacitor"}])
    if not isinstance(techs, list):
        return data
    names = technology_presets()
    out, problems = [], []
    for k, tech in enumerate(techs):
        if not isinstance(tech, dict) or "preset" not in tech:
            out.append(tech)
            continue
        name = tech["preset"]
        if not isinstance(name, str) or name not in names:
            problems.append(Problem(f"sizing.technologies.{k}.preset", name,
                                    "one of the presets in data/technologies: "
                                    + ", ".join(names)))
            continue
        preset, _ = read_yaml(data_dir() / "technologies" / f"{name}.yaml")
        out.append({**preset, **{key: v for key, v in tech.items() if key != "preset"}})
    if problems:
        raise ConfigError(problems)
    return {**data, "sizing": {**sizing, "technologies": out}}


def resolve_presets(data: dict) -> dict:
    """Replace ``train: {preset: NAME, ...}`` (and each ``sizing.technologies`` entry with
    a ``preset``) by the preset's keys, the study's own keys taking precedence (so a study
    can override any preset value)."""
    data = _resolve_technologies(data)
    train = data.get("train")
    if not isinstance(train, dict) or "preset" not in train:
        return data
    name = train["preset"]
    names = train_presets()
    if not isinstance(name, str) or name not in names:
        raise ConfigError([Problem("train.preset", name, "one of the presets in data/trains: "
                                   + ", ".join(names))])
    preset, _ = read_yaml(data_dir() / "trains" / f"{name}.yaml")
    merged = {**preset, **{k: v for k, v in train.items() if k != "preset"}}
    merged = drop_replaced(merged, list(train))  # a study's effort table drops the envelope
    for group in ALTERNATIVE_KEYS:  # the study's spelling of a quantity wins
        given = group & set(train)
        if given:
            for other in group - given:
                merged.pop(other, None)
    return {**data, "train": merged}


def bundled_config(name: str) -> Path:
    """A study bundled with essize (``configs/NAME``, in the wheel under _bundled)."""
    here = Path(__file__).resolve().parents[1]   # the essize package
    for candidate in (here / "_bundled" / "configs" / name, here.parent / "configs" / name):
        if candidate.is_file():
            return candidate
    raise ConfigError([Problem("", name, "the bundled study is missing from this "
                               "installation; pass a STUDY file")])


def default_study_path() -> Path:
    """The bundled paper case (the default of ``essize regen`` and ``essize paper``)."""
    return bundled_config("paper-case.yaml")


def default_run_study_path() -> Path:
    """The bundled default study of ``essize run``: the example metro, the whole
    pipeline from timetable to sizing."""
    return bundled_config("example-metro.yaml")
