"""Costs and benefits per sizing alternative: capital, annualised cost, annual saving and
net benefit."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib.pyplot as plt

from essize.plots import style
from essize.plots.style import WIDTH_IN, category_ticks, thousands

if TYPE_CHECKING:
    from essize.sizing import SizingResult


def _finish(ax, labels: list[str], ylabel: str, title: str) -> None:
    """A panel's alternatives on the x axis, its y label and title, thousands, the grid."""
    category_ticks(ax, labels)
    ax.set_xlabel("alternative")
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    thousands(ax)
    ax.grid(True, axis="y", alpha=0.3)


def alternatives_figure(sizing: SizingResult):
    """Per sizing alternative: capital [EUR] (left); annualised cost, annual saving and net
    benefit [EUR/yr] (right), the best marked; the net benefit the verification measured
    in the network, where there is one."""
    import numpy as np

    names = list(sizing.alternatives)
    alts = [sizing.alternatives[n] for n in names]
    x = np.arange(len(names))
    labels = [n + (" (best)" if n == sizing.best else "") for n in names]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(WIDTH_IN, 4.6), layout="constrained",
                                   gridspec_kw={"width_ratios": [1, 2]})
    cap = [a.capital_eur for a in alts]
    ax1.bar(x, cap, 0.6, color="tab:grey", label="capital")
    for xi, v in zip(x, cap, strict=True):
        ax1.annotate(f"{v:,.0f}", (xi, v), xytext=(0, 2), textcoords="offset points",
                     ha="center", fontsize=7)
    _finish(ax1, labels, "capital [EUR]", "Capital")
    series = (("annualised cost", [a.annualised_cost_eur for a in alts], "tab:red"),
              ("annual saving", [a.annual_saving_eur for a in alts], "tab:green"),
              ("net benefit", [a.net_benefit_eur for a in alts], "tab:blue"))
    for j, (label, values, colour) in enumerate(series):
        xs = x + (j - 1) * 0.27
        ax2.bar(xs, values, 0.27, color=colour, label=label)
        for xi, v in zip(xs, values, strict=True):
            ax2.annotate(f"{v:,.0f}", (xi, v), xytext=(0, 2 if v >= 0 else -9),
                         textcoords="offset points", ha="center", fontsize=6)
    v = sizing.verification or {}
    sim = v.get("simulated_net_benefit_eur_per_year")
    if sim is not None and v.get("alternative") in names:
        i = names.index(v["alternative"])
        ax2.plot(x[i] + 0.45, float(sim), "D", color="k", markersize=7,
                 label="net benefit in the network (verification)")
    ax2.axhline(0.0, color="k", linewidth=0.6)
    _finish(ax2, labels, "cost, saving, benefit [EUR/yr]",
            "Per year: net benefit = annual saving - annualised cost")
    ax2.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    values = [cap, *(v for _, v, _ in series)]
    for ax, vals in ((ax1, values[:1]), (ax2, values[1:])):
        flat = [float(x) for v in vals for x in v] + ([float(sim)] if sim is not None else [])
        lo, hi = min(0.0, *flat), max(0.0, *flat)
        span = hi - lo
        if span < 1.0:                    # nothing invested: all zero
            ax.set_ylim(0.0, 1.0)
            ax.set_yticks([0.0])
            ax.text(0.5, 0.5, "no alternative invests: 0 EUR", transform=ax.transAxes,
                    ha="center", fontsize=9)
        else:
            ax.set_ylim(lo - 0.08 * span if lo < 0 else 0.0, hi + 0.1 * span)
    fig.suptitle(f"{sizing.study.name or 'study'}: costs and benefits per alternative "
                 f"(best: {sizing.best})")
    return fig


def plot_alternatives(sizing: SizingResult, path: Path) -> Path:
    """:func:`alternatives_figure` as PNG."""
    return style.save_figure(alternatives_figure(sizing), path)
