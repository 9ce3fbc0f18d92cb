"""The report folder of ``essize run``: report.html (self-contained, plots embedded),
report.md, the tables as CSV, the time series as CSV, the fully resolved study, summary.json
and a manifest for reproduction. Written into a temporary folder and moved into place only
when complete (:func:`essize.outputs.atomic_dir`), so a failed run never leaves a
half-written report nor replaces an earlier good one. The words and tables for people come
from :mod:`essize.report.decision`."""


from __future__ import annotations

import base64
import hashlib
import json
import platform
import sys
import time
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd
import yaml

from essize import fmt
from essize.outputs import atomic_dir, check_replaceable, safe_name
from essize.pipeline import RunResult
from essize.plots import report_plots
from essize.report.decision import (
    INVEST_MIN,
    alternatives_table,
    decision_sentences,
    devices,
    devices_thresholds,
    energy_balance_table,
    period_tables,
    plan_table,
    simulated_by_alternative,
    sizes_table,
    surplus_table,
    verification_table,
)
from essize.report.terminal import network_frame

if TYPE_CHECKING:
    import jinja2

    from essize.config import Study

REPORT_FILES = ("report.html", "report.md", "summary.json", "manifest.json",
                "study.resolved.yaml")


def resolved_yaml(study: Study) -> str:
    """The study with every default filled in, as YAML (runs again as it is)."""
    data = study.model_dump(mode="json", exclude_none=True)
    return yaml.safe_dump(data, sort_keys=False, allow_unicode=True)


def _versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for pkg in ("essize", "cvxpy", "clarabel", "numpy", "pandas", "scipy", "highspy"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = "not installed"
    return out


def manifest(result: RunResult, source: Path | None, solver: str,
             overrides: list[str]) -> dict[str, Any]:
    """What it takes to reproduce the run: versions, inputs and their hashes, timing."""
    text = resolved_yaml(result.study)
    return {
        "essize_command": sys.argv[1:] if sys.argv else [],
        "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "versions": _versions(), "solver": solver, "machine": platform.platform(),
        "study_file": str(source) if source else None,
        "study_file_sha256": (hashlib.sha256(source.read_bytes()).hexdigest()
                              if source and source.is_file() else None),
        "overrides": list(overrides),
        "resolved_study_sha256": hashlib.sha256(text.encode()).hexdigest(),
        "run_time_s": result.elapsed_s,
    }


def summary(result: RunResult) -> dict[str, Any]:
    """Key results, and the profile and sizing results in their JSON forms."""
    out: dict[str, Any] = {"study": result.study.name, "key_results": result.key_results(),
                           "profile": result.profiles.to_dict()}
    if result.sizing is not None:
        out["sizing"] = result.sizing.to_dict()
    return out


# --------------------------------------------------------------------------------------
# tables and documents


def _tables(result: RunResult) -> dict[str, pd.DataFrame]:
    prof = result.profiles
    eb = prof.annual.day_balance_kwh
    tables = {
        "key_results": pd.DataFrame([{"quantity": k, "value": v}
                                     for k, v in result.key_results().items()]),
        "energy_balance": pd.DataFrame([{"term": k, "kwh_per_day": v}
                                        for k, v in eb.items()]),
        "periods": prof.periods.drop(columns=["run"]),
        "sites": prof.site_summary(),
    }
    if result.sizing is not None:
        d = result.sizing.to_dict()
        tables["alternatives"] = pd.DataFrame([
            {"alternative": k, **{key: v for key, v in a.items() if key != "sites"}}
            for k, a in d["alternatives"].items()])
        tables["sizes"] = result.sizing.table()
        if d["verification"] is not None:
            tables["verification"] = pd.DataFrame([
                {"quantity": k, "value": v} for k, v in d["verification"].items()
                if not isinstance(v, dict | list)])
    return tables


def _no_soc(result: RunResult) -> str:
    """Why the report has no state-of-charge plot."""
    if result.sizing is None:
        return "No sizing block: no ESS was sized, so there is no state of charge to show."
    return (f"The chosen plan ({result.sizing.best}) has no ESS, so there is no state of "
            f"charge to show.")


def _human_tables(result: RunResult, tables: dict[str, pd.DataFrame]
                  ) -> tuple[fmt.Table | None, list[dict[str, Any]], list[fmt.Table]]:
    """The alternatives table, the detail sections and the appendix."""
    prof, sizing = result.profiles, result.sizing
    sections: list[dict[str, Any]] = []
    appendix: list[fmt.Table] = []
    alternatives = alternatives_table(sizing) if sizing is not None else None
    if sizing is not None:
        plan = plan_table(sizing, title=f"The chosen plan ({sizing.best})")
        text = [] if plan is not None else [
            f"The chosen plan ({sizing.best}) has no device."]
        others = sizes_table(sizing)
        sections.append({"id": "plan", "title": "Devices and sizes", "text": text,
                         "tables": [t for t in (plan, others) if t is not None]})
        v = sizing.verification
        ver = verification_table(v) if v is not None else None
        sections.append({"id": "verification", "title": "Verification in the network",
                         "text": ([v["note"].capitalize() + "."] if v is not None
                                  and "note" in v else [] if v is not None else
                                  ["Not simulated (verification switched off)."]),
                         "tables": [ver] if ver is not None else []})
        invested = sorted({d["site"] for a in sizing.alternatives
                           for d in devices(sizing, a)})
        sur = surplus_table(prof, invested, "Surplus at the sites with an investment")
        if sur is not None:
            sections.append({"id": "surplus", "title": "Surplus at the chosen sites",
                             "text": [], "tables": [sur]})
    else:
        sur = surplus_table(prof, None)
        if sur is not None:
            sections.append({"id": "surplus", "title": "Surplus per site", "text": [],
                             "tables": [sur]})
    sections.append({"id": "network", "title": "The network without devices", "text": [],
                     "tables": [*period_tables(prof), energy_balance_table(prof)]})
    # the appendix: every table in full
    appendix.append(fmt.key_value(result.key_results().items(), title="Key results",
                                  reasons={"verification_difference_pct":
                                           "nothing predicted"}))
    if sizing is not None:
        full = sizing.table()
        if not full.empty:
            appendix.append(fmt.format_frame(full, title="Sizes per alternative and site, "
                                             "every candidate site"))
        thr = pd.DataFrame([{"alternative": a, **dict(zip(
            ("ess_charge_above_v", "ess_discharge_below_v", "inverter_on_voltage_v"),
            devices_thresholds(sizing, a), strict=True))} for a in sizing.alternatives
            if devices(sizing, a)])
        if not thr.empty:
            appendix.append(fmt.format_frame(
                thr, title="Controller thresholds of the alternatives that invest"))
        for name, row in simulated_by_alternative(sizing).items():
            t = verification_table(row)
            if t is not None:
                t.title = f"Verification, the {name} plan"
                appendix.append(t)
    sur = surplus_table(prof, None, "Surplus per site, every candidate site")
    if sur is not None:
        appendix.append(sur)
    appendix.append(fmt.format_frame(tables["sites"], title="Surplus and demand per site "
                                     "and period"))
    for t in period_tables(prof, full=True):
        t.title = t.title.replace(": per period", ": per period, every column")
        appendix.append(t)
    return alternatives, sections, appendix


# --------------------------------------------------------------------------------------
# the documents, from the templates in essize/templates

_TEMPLATES = Path(__file__).parents[1] / "templates"
KEY_PLOTS = 3      # the first plots of essize.plots.report_plots shown after the decision


def _environment() -> jinja2.Environment:
    import jinja2

    return jinja2.Environment(loader=jinja2.FileSystemLoader(_TEMPLATES),
                              autoescape=jinja2.select_autoescape(
                                  enabled_extensions=("html.j2",), default=False),
                              trim_blocks=False, lstrip_blocks=False,
                              undefined=jinja2.StrictUndefined, keep_trailing_newline=True)


def _context(result: RunResult, tables: dict[str, pd.DataFrame],
             plots: list[tuple[str, str]], folder: Path | None, man: dict) -> dict[str, Any]:
    """What both documents show (report.html embeds the plots from ``folder``)."""
    name = result.study.name or "study"
    figures = [{"file": f, "caption": c,
                "data": (base64.b64encode((folder / f).read_bytes()).decode()
                         if folder is not None else "")} for f, c in plots]
    alternatives, sections, appendix = _human_tables(result, tables)
    csv = [*sorted(f"{k}.csv" for k in tables), "profiles.csv", "network_*.csv"]
    about = [f"essize {man['versions']['essize']}, solver {man['solver']}, run "
             f"{man['created_utc']}, {fmt.number(man['run_time_s'], 'run_time_s')} s; "
             f"resolved study hash {man['resolved_study_sha256'][:16]} "
             f"(study.resolved.yaml; versions and input hashes in manifest.json).",
             "Numbers: " + fmt.NOISE_NOTE,
             f"A site counts as investing from {INVEST_MIN:g} kWh or kW of device."]
    return {"name": name, "heading": f"essize report: {name}",
            "meta": (f"Study {name} · {man['created_utc']} · essize "
                     f"{man['versions']['essize']} (details at the end)"),
            "decision_title": "Decision" if result.sizing is not None else "What the study "
            "shows",
            "decision": decision_sentences(result), "alternatives": alternatives,
            "key_plots": figures[:KEY_PLOTS], "more_plots": figures[KEY_PLOTS:],
            "plot_notes": ([] if any(f == "soc.png" for f, _ in plots) else [_no_soc(result)]),
            "sections": sections, "appendix": appendix, "csv_files": csv, "about": about,
            "css": (_TEMPLATES / "report.css").read_text(encoding="utf-8")}


def _html(result: RunResult, tables: dict[str, pd.DataFrame],
          plots: list[tuple[str, str]], folder: Path, man: dict) -> str:
    """report.html: one self-contained file (stylesheet inline, plots as data URIs)."""
    return _environment().get_template("report.html.j2").render(
        **_context(result, tables, plots, folder, man))


def _md(result: RunResult, tables: dict[str, pd.DataFrame], plots: list[tuple[str, str]],
        man: dict) -> str:
    """report.md: the same content and order, the plots beside it as PNG files."""
    text = _environment().get_template("report.md.j2").render(
        **_context(result, tables, plots, None, man))
    while "\n\n\n" in text:
        text = text.replace("\n\n\n", "\n\n")
    return text.rstrip("\n") + "\n"


def write_run(result: RunResult, out_dir: str | Path, *, source: Path | None = None,
              solver: str = "CLARABEL", overrides: list[str] | None = None) -> list[Path]:
    """Write the whole report folder atomically (replacing an earlier report only once
    the new one is complete). Returns the files written."""
    out_dir = Path(out_dir)
    man = manifest(result, source, solver, overrides or [])
    check_replaceable(out_dir, "--out", "manifest.json")   # an earlier report, or nothing
    with atomic_dir(out_dir, replace=True) as tmp:
        plots = report_plots(result, tmp)
        tables = _tables(result)
        for key, frame in tables.items():
            frame.to_csv(tmp / f"{key}.csv", index=False, float_format="%.6g")
        result.profiles.profiles.to_csv(tmp / "profiles.csv", index=False,
                                        float_format="%.6g")
        for key, run in result.profiles.runs.items():
            network_frame(run).to_csv(tmp / f"network_{safe_name(key)}.csv",
                                      index=False, float_format="%.6g")
        (tmp / "study.resolved.yaml").write_text(resolved_yaml(result.study),
                                                 encoding="utf-8")
        (tmp / "summary.json").write_text(json.dumps(clean_json(summary(result)), indent=2,
                                                     allow_nan=False) + "\n",
                                          encoding="utf-8")
        (tmp / "manifest.json").write_text(json.dumps(man, indent=2) + "\n",
                                           encoding="utf-8")
        (tmp / "report.html").write_text(_html(result, tables, plots, tmp, man),
                                         encoding="utf-8")
        (tmp / "report.md").write_text(_md(result, tables, plots, man), encoding="utf-8")
        names = sorted(p.name for p in tmp.iterdir())
    return [out_dir / n for n in names]


def clean_json(value: Any) -> Any:
    """Plain JSON: NumPy scalars as numbers, NaN and infinities as null."""
    if isinstance(value, dict):
        return {str(k): clean_json(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [clean_json(v) for v in value]
    if hasattr(value, "item") and getattr(value, "ndim", 1) == 0:
        value = value.item()
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value


def read_summary(folder: str | Path, option: str = "STUDIES") -> dict[str, Any]:
    """The summary of an earlier ``essize run`` folder (for ``essize compare``).

    Raises
    ------
    ConfigError : (key ``option``, the file as value) a summary.json that cannot be read,
        is not UTF-8 JSON, or is not an object whose ``key_results`` maps names to numbers
        or text; the message says which and where (line and column of a syntax error)
    """
    from essize.errors import ConfigError, Problem

    path = Path(folder) / "summary.json"

    def bad(what: str, line: int | None = None) -> ConfigError:
        return ConfigError([Problem(option, str(path), "the summary.json of a folder "
                                    f"written by essize run --out ({what}); run it again "
                                    "or give the study file", line, str(path))])

    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise bad("not found") from None
    except UnicodeDecodeError as exc:
        raise bad(f"not UTF-8 text: {exc.reason} at byte {exc.start}") from None
    except OSError as exc:
        raise bad(f"cannot be read: {exc.strerror or exc}") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise bad(f"not valid JSON: {exc.msg} at line {exc.lineno} column {exc.colno}",
                  exc.lineno) from None
    except RecursionError:
        raise bad("not valid JSON: nested too deeply") from None
    if not isinstance(data, dict):
        raise bad(f"a JSON object, not {type(data).__name__}")
    results = data.get("key_results")
    if not isinstance(results, dict) or not results:
        raise bad("no key_results object in it")
    wrong = [k for k, v in results.items()
             if isinstance(v, bool) or not isinstance(v, int | float | str | None)]
    if wrong:
        raise bad(f"key_results.{wrong[0]} is not a number or text")
    return data
