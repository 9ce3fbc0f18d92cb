"""Studies side by side: the headline results per study (``essize compare``) and the
tornado of a one-at-a-time sensitivity."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib.pyplot as plt
import pandas as pd

from essize.plots import style
from essize.plots.style import WIDTH_IN, thousands, unit_label, wrap

if TYPE_CHECKING:
    from essize.sensitivity import SensitivityResult


def compare_figure(frame: pd.DataFrame, columns: list[str]):
    """One panel per result (a grid of at most four columns, no empty panels), one bar per
    study."""
    import math

    n = len(columns)
    ncols = min(4, max(n, 1))
    nrows = max(1, math.ceil(n / ncols))
    fig, axes = plt.subplots(nrows, ncols, figsize=(WIDTH_IN, 2.9 * nrows + 0.6),
                             layout="constrained", squeeze=False)
    flat = list(axes.flat)
    labels = [str(i) for i in frame.index]
    for ax, c in zip(flat, columns, strict=False):
        ax.bar(range(len(frame)), frame[c].astype(float), color="tab:blue")
        ax.set_xticks(range(len(frame)), [wrap(s, 16) for s in labels], rotation=30,
                      ha="right", fontsize=7)
        title = unit_label(c)
        ax.set_title(title.split(" [")[0], fontsize=8)
        ax.set_ylabel(f"[{title.split(' [')[1]}" if " [" in title else title, fontsize=8)
        ax.axhline(0.0, color="k", linewidth=0.5)
        ax.tick_params(axis="y", labelsize=7)
        thousands(ax)
        ax.grid(True, axis="y", alpha=0.3)
    for ax in flat[n:]:
        fig.delaxes(ax)
    fig.supxlabel("study", fontsize=9)
    fig.suptitle("Headline results per study")
    return fig


def plot_compare(frame: pd.DataFrame, columns: list[str], path: Path) -> Path:
    """:func:`compare_figure` as PNG."""
    return style.save_figure(compare_figure(frame, columns), path)


def tornado_figure(result: SensitivityResult, outputs):
    """Tornado of a one-at-a-time sensitivity: per output (a panel; x = the output with
    its unit), per varied input (y, with its low:high values) bars from the base to the
    result at the low and the high value."""
    from matplotlib.patches import Patch

    fig, axes = plt.subplots(1, len(outputs),
                             figsize=(WIDTH_IN, 1.6 + 0.45 * len(result.rows)),
                             layout="constrained", squeeze=False)
    for j, (ax, out) in enumerate(zip(axes[0], outputs, strict=True)):
        ranked = result.ranked(out).iloc[::-1]
        base = float(result.base[out] or 0.0)
        rows = ranked.to_dict(orient="records")
        for i, row in enumerate(rows):
            lo, hi = float(row[f"{out}_low"] or 0.0), float(row[f"{out}_high"] or 0.0)
            # the longer bar first: where both lie on one side of the base, both show
            for v, colour in sorted(((lo, "tab:blue"), (hi, "tab:orange")),
                                    key=lambda b: -abs(b[0] - base)):
                ax.barh(i, v - base, left=base, color=colour, height=0.7 if
                        abs(v - base) == max(abs(lo - base), abs(hi - base)) else 0.4)
        ax.set_yticks(range(len(rows)),
                      [f"{r['key']} ({r['low']}:{r['high']})" for r in rows] if j == 0
                      else [""] * len(rows), fontsize=7)
        ax.axvline(base, color="k", linewidth=0.8)
        ax.set_xlabel(unit_label(out), fontsize=8)
        ax.set_title(f"{unit_label(out).split(' [')[0]} (base {base:,.4g})", fontsize=8)
        ax.tick_params(axis="x", labelsize=7)
        thousands(ax, "x")
        ax.grid(True, axis="x", alpha=0.3)
    axes[0, 0].set_ylabel("varied input (low:high)", fontsize=8)
    fig.legend(handles=[Patch(color="tab:blue", label="at the low value"),
                        Patch(color="tab:orange", label="at the high value")],
               loc="outside lower center", ncol=2, fontsize=8)
    fig.suptitle("One-at-a-time sensitivity: each result at the low and the high value of "
                 "each input (black: base case)")
    return fig


def plot_tornado(result: SensitivityResult, outputs, path: Path) -> Path:
    """:func:`tornado_figure` as PNG."""
    return style.save_figure(tornado_figure(result, outputs), path)
