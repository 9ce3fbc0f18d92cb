"""The report of ``essize run``: a folder with report.html (self-contained, plots embedded),
report.md, the tables as CSV, the time series as CSV, the fully resolved study and a
manifest for reproduction. Written into a temporary folder and moved into place only when
complete (:func:`essize.io.atomic_dir`), so a failed run never leaves a half-written report
nor replaces an earlier good one."""

from __future__ import annotations

import base64
import hashlib
import html
import json
import platform
import sys
import time
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import yaml

from essize.io import atomic_dir
from essize.pipeline import RunResult
from essize.plots import report_plots

REPORT_FILES = ("report.html", "report.md", "summary.json", "manifest.json",
                "study.resolved.yaml")


def resolved_yaml(study) -> str:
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
    eb = prof.energy_balance()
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


def _md_table(frame: pd.DataFrame) -> str:
    def cell(v: object) -> str:
        if isinstance(v, float):
            return f"{v:,.4g}" if abs(v) < 1e4 else f"{v:,.0f}"
        return str(v).replace("|", "/")

    head = "| " + " | ".join(map(str, frame.columns)) + " |"
    rule = "|" + "---|" * len(frame.columns)
    rows = ["| " + " | ".join(cell(v) for v in row) + " |"
            for row in frame.itertuples(index=False)]
    return "\n".join([head, rule, *rows])


_CSS = """body{font-family:system-ui,sans-serif;max-width:1150px;margin:2em auto;color:#222}
table{border-collapse:collapse;margin:1em 0;font-size:0.85em}
td,th{border:1px solid #ccc;padding:3px 7px;text-align:right}th{background:#f0f0f0}
img{max-width:100%;border:1px solid #ddd;margin:0.5em 0}h1{font-size:1.6em}"""

_TITLES = {"key_results": "Key results", "alternatives": "Alternatives",
           "sizes": "Sizes per alternative and site", "verification":
           "Verification in the network", "energy_balance":
           "Energy balance (per average service day)", "periods": "Service periods",
           "sites": "Per-site surplus and demand"}


def _html(result: RunResult, tables: dict[str, pd.DataFrame],
          plots: list[tuple[str, str]], folder: Path, man: dict) -> str:
    name = html.escape(result.study.name or "study")
    parts = [f"<!doctype html><html><head><meta charset='utf-8'><title>essize: {name}"
             f"</title><style>{_CSS}</style></head><body><h1>essize report: {name}</h1>",
             f"<p>essize {html.escape(man['versions']['essize'])}, solver "
             f"{html.escape(man['solver'])}, run {man['created_utc']}, "
             f"{man['run_time_s']:.1f} s. Study hash {man['resolved_study_sha256'][:16]}."
             f"</p>"]
    if result.sizing is not None:
        parts.append(f"<p><b>Best alternative: {html.escape(result.sizing.best)}</b></p>")
    for key in ("key_results", "alternatives", "sizes", "verification", "energy_balance",
                "periods", "sites"):
        if key in tables:
            parts.append(f"<h2>{_TITLES[key]}</h2>")
            parts.append(tables[key].to_html(index=False, float_format=lambda v: f"{v:,.4g}",
                                             border=0))
    parts.append("<h2>Plots</h2>")
    if not any(f == "soc.png" for f, _ in plots):
        parts.append(f"<p>{html.escape(_no_soc(result))}</p>")
    for file, caption in plots:
        data = base64.b64encode((folder / file).read_bytes()).decode()
        parts.append(f"<figure><img alt='{html.escape(caption)}' "
                     f"src='data:image/png;base64,{data}'><figcaption>"
                     f"{html.escape(caption)}</figcaption></figure>")
    parts.append("</body></html>")
    return "\n".join(parts)


def _md(result: RunResult, tables: dict[str, pd.DataFrame], plots: list[tuple[str, str]],
        man: dict) -> str:
    lines = [f"# essize report: {result.study.name or 'study'}", "",
             f"essize {man['versions']['essize']}, solver {man['solver']}, run "
             f"{man['created_utc']}, {man['run_time_s']:.1f} s.", ""]
    if result.sizing is not None:
        lines += [f"**Best alternative: {result.sizing.best}**", ""]
    for key in ("key_results", "alternatives", "sizes", "verification", "energy_balance",
                "periods", "sites"):
        if key in tables:
            lines += [f"## {_TITLES[key]}", "", _md_table(tables[key]), ""]
    lines += ["## Plots", ""] + [f"![{c}]({f})" for f, c in plots]
    if not any(f == "soc.png" for f, _ in plots):
        lines += ["", _no_soc(result)]
    return "\n".join(lines) + "\n"


def write_run(result: RunResult, out_dir: str | Path, *, source: Path | None = None,
              solver: str = "CLARABEL", overrides: list[str] | None = None) -> list[Path]:
    """Write the whole report folder atomically (replacing an earlier report only once
    the new one is complete). Returns the files written."""
    from essize.report import network_frame

    out_dir = Path(out_dir)
    man = manifest(result, source, solver, overrides or [])
    with atomic_dir(out_dir, replace=True) as tmp:
        plots = report_plots(result, tmp)
        tables = _tables(result)
        for key, frame in tables.items():
            frame.to_csv(tmp / f"{key}.csv", index=False, float_format="%.6g")
        result.profiles.profiles.to_csv(tmp / "profiles.csv", index=False,
                                        float_format="%.6g")
        for key, run in result.profiles.runs.items():
            network_frame(run).to_csv(tmp / f"network_{key.replace('/', '_')}.csv",
                                      index=False, float_format="%.6g")
        (tmp / "study.resolved.yaml").write_text(resolved_yaml(result.study),
                                                 encoding="utf-8")
        (tmp / "summary.json").write_text(json.dumps(_clean(summary(result)), indent=2,
                                                     allow_nan=False) + "\n",
                                          encoding="utf-8")
        (tmp / "manifest.json").write_text(json.dumps(man, indent=2) + "\n",
                                           encoding="utf-8")
        (tmp / "report.html").write_text(_html(result, tables, plots, tmp, man),
                                         encoding="utf-8")
        (tmp / "report.md").write_text(_md(result, tables, plots, man), encoding="utf-8")
        names = sorted(p.name for p in tmp.iterdir())
    return [out_dir / n for n in names]


def _clean(value: Any) -> Any:
    """Plain JSON: NumPy scalars as numbers, NaN and infinities as null."""
    if isinstance(value, dict):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    if hasattr(value, "item") and getattr(value, "ndim", 1) == 0:
        value = value.item()
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value


def read_summary(folder: str | Path) -> dict[str, Any]:
    """The summary of an earlier ``essize run`` folder (for ``essize compare``)."""
    path = Path(folder) / "summary.json"
    return json.loads(path.read_text(encoding="utf-8"))
