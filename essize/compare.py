"""What-if comparisons: the key results of several studies (or of earlier ``essize run``
folders) side by side, with the deltas to the first."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
from rich.table import Table

from essize.config import load_study
from essize.errors import ConfigError, Problem
from essize.progress import ProgressLike, prefixed

# the figures shown by default (others are in the CSV and JSON)
HEADLINE = ("regenerated_mwh_per_year", "burnt_mwh_per_year", "burnt_share_pct",
            "substations_ac_mwh_per_year", "losses_mwh_per_year", "best",
            "ess_energy_kwh", "ess_power_kw", "reversible_inverter_kw",
            "both_net_benefit_eur_per_year", "both_payback_years")


def _label(path: Path, taken: set[str]) -> str:
    label = path.stem if path.is_file() else path.name
    k = 2
    while label in taken:
        label = f"{path.stem}-{k}"
        k += 1
    taken.add(label)
    return label


def compare(items: list[Path], overrides: list[str], solver: str = "CLARABEL",
            progress: ProgressLike = None) -> pd.DataFrame:
    """One row per study (index: its label) with its key results; a study file is run
    (``--set`` overrides apply to each), a folder of ``essize run --out`` is read.
    ``progress`` (:mod:`essize.progress`): each run's stages, named ``[k/n] label: ...``."""
    from essize.pipeline import key_results
    from essize.report.document import read_summary

    if len(items) < 2:
        raise ConfigError([Problem("STUDIES", [str(p) for p in items],
                                   "at least two studies or run folders to compare")])
    rows, taken = {}, set()
    for k, path in enumerate(items, start=1):
        label = _label(path, taken)
        step = prefixed(progress, f"[{k}/{len(items)}] {label}")
        if path.is_dir():
            if not (path / "summary.json").is_file():
                raise ConfigError([Problem("STUDIES", str(path), "a study file, or a folder "
                                           "written by essize run --out (with summary.json)")])
            if overrides:
                raise ConfigError([Problem("--set", overrides, "no --set with run folders "
                                           "(their results are fixed)")])
            step.stage("read from its run folder")
            rows[label] = read_summary(path)["key_results"]
        else:
            rows[label] = key_results(load_study(path, overrides), solver=solver,
                                      progress=step)
    return pd.DataFrame.from_dict(rows, orient="index")


def deltas(frame: pd.DataFrame) -> pd.DataFrame:
    """Numeric columns minus the first row's."""
    num = frame.select_dtypes("number")
    return num - num.iloc[0]


def compare_table(frame: pd.DataFrame) -> Table:
    """The headline figures, one column per study: each value formatted by its key
    (:func:`essize.fmt.number`), the studies after the first with their delta to it."""
    from rich.text import Text

    from essize import fmt

    cols = [c for c in HEADLINE if c in frame.columns]
    d = deltas(frame)
    t = Table(title=f"Comparison (deltas to {frame.index[0]})", title_justify="left")
    t.add_column("quantity")
    for label in frame.index:
        t.add_column(Text(str(label)), justify="right", overflow="fold")
    for c in cols:
        cells = []
        for i, label in enumerate(frame.index):
            v = frame.loc[label, c]
            if isinstance(v, int | float) and c in d.columns:
                text = fmt.number(v, c)
                if i:
                    dv = d.loc[label, c]
                    text += f" ({'+' if dv > 0 else ''}{fmt.number(dv, c)})"
            else:
                text = fmt.MISSING if fmt.is_missing(v) else str(v)
            cells.append(text)
        t.add_row(Text(fmt.label(c)), *cells)
    return t


def write_compare(frame: pd.DataFrame, out_dir: str | Path) -> list[Path]:
    """compare.csv (values and deltas) and compare.png (headline figures, one bar per
    study), written atomically into ``out_dir`` (created if needed); other files there are
    kept (the folder is the user's: ``--out .`` must not replace it whole)."""
    from essize.outputs import atomic_dir
    from essize.plots import plot_compare

    out_dir = Path(out_dir)
    with atomic_dir(out_dir, option="--out") as tmp:
        both = frame.join(deltas(frame).add_prefix("delta_"))
        both.to_csv(tmp / "compare.csv", index_label="study")
        cols = [c for c in HEADLINE if c in frame.columns
                and pd.api.types.is_numeric_dtype(frame[c])]
        plot_compare(frame, cols, tmp / "compare.png")
    return [out_dir / "compare.csv", out_dir / "compare.png"]
