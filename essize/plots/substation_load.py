"""The substation load: each substation's peak and mean DC output per load scenario
against its rating."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib.pyplot as plt

from essize.plots import style
from essize.plots.style import WIDTH_IN, category_ticks, study_name, thousands

if TYPE_CHECKING:
    from essize.pipeline import RunResult


def substation_load_figure(result: RunResult):
    """Per substation (groups) and load scenario (bars): the highest DC output over one
    step and over one minute and the mean over the service day [kW], against the
    substation's rated DC power (a black line over its group)."""
    import numpy as np

    loads = result.profiles.annual.substation_loads
    subs = list(dict.fromkeys(loads["substation"]))
    scenarios = list(dict.fromkeys(loads["scenario"]))
    fig, ax = plt.subplots(figsize=(WIDTH_IN, 4.8), layout="constrained")
    n = len(scenarios)
    w = 0.8 / n
    for j, sc in enumerate(scenarios):
        block = loads[loads["scenario"] == sc].set_index("substation").reindex(subs)
        x = np.arange(len(subs)) - 0.4 + (j + 0.5) * w
        colour = f"C{j % 10}"
        tag = f" ({sc})" if n > 1 else ""
        ax.bar(x, block["peak_kw"], w * 0.9, color=colour, alpha=0.35,
               label=f"peak over 1 s{tag}")
        ax.bar(x, block["peak_1min_kw"], w * 0.6, color=colour, alpha=0.75,
               label=f"peak over 1 min{tag}")
        ax.bar(x, block["mean_kw"], w * 0.3, color="k", alpha=0.8,
               label="mean over the service day" if j == 0 else None)
        for xi, on in zip(x, block["in_service"], strict=True):
            if not on:
                ax.annotate("out of\nservice", (xi, 0), xytext=(0, 3),
                            textcoords="offset points", ha="center", fontsize=7)
    ratings = loads.drop_duplicates("substation").set_index("substation")["rating_kw"]
    for i, s in enumerate(subs):
        r = float(ratings[s])
        if np.isfinite(r):
            ax.hlines(r, i - 0.45, i + 0.45, color="k", linewidth=2.0,
                      label="rated DC power" if i == 0 else None)
            ax.annotate(f"rating {r:,.0f} kW", (i, r), xytext=(0, 3),
                        textcoords="offset points", ha="center", fontsize=8,
                        bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none",
                              "alpha": 0.8})
    category_ticks(ax, subs)
    ax.set_xlabel("substation")
    ax.set_ylabel("DC output power [kW]")
    thousands(ax)
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(fontsize=7, ncol=min(4, 2 * n + 1), loc="upper center",
              bbox_to_anchor=(0.5, -0.18 if len(subs) <= 6 else -0.3))
    note = "" if np.isfinite(ratings.to_numpy(dtype=float)).any() else " (no ratings given)"
    ax.set_title(f"{study_name(result)}: substation load against rating, no device{note}")
    top = float(np.nanmax([loads["peak_kw"].max(), np.nanmax(ratings.to_numpy(dtype=float))
                           if np.isfinite(ratings.to_numpy(dtype=float)).any() else 0.0]))
    ax.set_ylim(0, max(top, 1.0) * 1.15)
    return fig


def plot_substation_load(result: RunResult, path: Path) -> Path:
    """:func:`substation_load_figure` as PNG."""
    return style.save_figure(substation_load_figure(result), path)
