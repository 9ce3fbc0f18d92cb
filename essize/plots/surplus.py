"""The surplus at the candidate sites: per site and service period, and over time in one
window."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import pandas as pd

from essize.plots import style
from essize.plots.style import WIDTH_IN, category_ticks, thousands


def site_surplus_figure(wide: pd.DataFrame, km: dict[str, float] | None = None):
    """Bars of the surplus per site (groups, in the given order; ``km`` its chainage
    [km] for the labels) and period (bars) per hour of service [kWh/h]: what a receptive
    device there would absorb."""
    fig, ax = plt.subplots(figsize=(WIDTH_IN, 4.8), layout="constrained")
    wide.plot.bar(ax=ax, width=0.85, edgecolor="k", linewidth=0.3)
    labels = [f"{s} ({km[s]:g} km)" if km and s in km else str(s) for s in wide.index]
    category_ticks(ax, labels)
    ax.set_xlabel("candidate site (chainage)")
    ax.set_ylabel("surplus [kWh/h]")
    ax.set_title("Surplus regenerated energy a receptive device would absorb, per site and "
                 "period (per hour of service)")
    ax.legend(title="period", fontsize=8, title_fontsize=8)
    ax.grid(True, axis="y", alpha=0.3)
    thousands(ax)
    return fig


def plot_site_surplus(wide: pd.DataFrame, path: Path, km: dict[str, float] | None = None
                      ) -> Path:
    """Bars of surplus per site (rows) and period (columns) [kWh/h]."""
    return style.save_figure(site_surplus_figure(wide, km=km), path)


def surplus_profiles_figure(window: pd.DataFrame, sites):
    """Surplus over time of some sites in one window [kW] (tidy rows of the profiles)."""
    fig, ax = plt.subplots(figsize=(WIDTH_IN, 4), layout="constrained")
    for s in sites:
        block = window[window["site"] == s]
        ax.step(block["t_s"], block["surplus_kw"], where="post", label=s, linewidth=0.8)
    ax.set_xlabel("time in the window [s]")
    ax.set_ylabel("surplus [kW]")
    sc = window["scenario"].iloc[0] if "scenario" in window else ""
    ax.set_title(f"Surplus over time at the top sites, {window['period'].iloc[0]} window"
                 + (f" ({sc})" if sc else ""))
    ax.legend(fontsize=8, title="site", title_fontsize=8)
    ax.grid(True, alpha=0.3)
    thousands(ax)
    return fig


def plot_surplus_profiles(window: pd.DataFrame, sites, path: Path) -> Path:
    """:func:`surplus_profiles_figure` as PNG."""
    return style.save_figure(surplus_profiles_figure(window, sites), path)
