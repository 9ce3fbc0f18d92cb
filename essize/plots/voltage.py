"""The voltage envelope: the lowest and highest train voltage along the line per period and
load scenario, against the EN 50163 limits and the study's own."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib.pyplot as plt

from essize import results
from essize.plots import style
from essize.plots.line_diagram import chosen_devices
from essize.plots.style import SCENARIO_STYLES, WIDTH_IN, study_name, thousands

if TYPE_CHECKING:
    from essize.pipeline import RunResult
    from essize.profiles import ProfileResult


def _run_keys(prof: ProfileResult) -> list[tuple[str, str, str]]:
    """(run key, scenario, period) of every network run of a profile result, in order."""
    rows = prof.periods.drop_duplicates("run")
    return [(str(r.run), str(r.scenario), str(r.period)) for r in rows.itertuples()]


def voltage_envelope_figure(result: RunResult, bin_m: float | None = None):
    """Lowest and highest train voltage along the line [V] per period (colour) and load
    scenario (line style), without devices and, where the chosen plan invests, with it
    (a second panel); EN 50163 limits for the nominal voltage (U_min1, U_max1, U_max2) and
    the study's own limits drawn."""
    import numpy as np

    study = result.study
    x0, x1 = study.line.first_km, study.line.last_km
    if bin_m is None:                     # 50 m, or 200 bins on a longer line
        bin_m = max(50.0, (x1 - x0) * 1e3 / 200)
    n = int(np.clip(round((x1 - x0) * 1e3 / bin_m), 10, 400))
    edges = np.linspace(x0, x1, n + 1)
    mid = 0.5 * (edges[:-1] + edges[1:])
    cases = [("no device", result.profiles)]
    sz = result.sizing
    if sz is not None and sz.verified is not None and not chosen_devices(result).empty:
        cases.append((f"with the chosen plan ({sz.best})", sz.verified))
    fig, axes = plt.subplots(len(cases), 1, figsize=(WIDTH_IN, 4.2 * len(cases)),
                             sharex=True, sharey=True, layout="constrained", squeeze=False)
    periods = list(dict.fromkeys(p.name for p in study.timetable.periods))
    scenarios = list(dict.fromkeys(result.profiles.scenarios["scenario"]))
    colours = {p: f"C{i % 10}" for i, p in enumerate(periods)}
    styles = {s: SCENARIO_STYLES[i % len(SCENARIO_STYLES)] for i, s in enumerate(scenarios)}
    limits = results.en50163_limits(study.supply.nominal_voltage_v)
    for ax, (label, prof) in zip(axes[:, 0], cases, strict=True):
        for key, scenario, period in _run_keys(prof):
            lo, hi = results.voltage_envelope(prof.runs[key], edges)
            name = f"{scenario}, {period}" if len(scenarios) > 1 else period
            c, ls = colours.get(period, "k"), styles.get(scenario, "-")
            ax.plot(mid, hi, color=c, linestyle=ls, linewidth=1.3, label=f"{name}: max, min")
            ax.plot(mid, lo, color=c, linestyle=ls, linewidth=1.3)
        for value, (names, ls, colour) in _voltage_levels(study, limits).items():
            ax.axhline(value, color=colour, linestyle=ls, linewidth=0.9)
            ax.annotate(f"{' = '.join(names)} {value:,.0f} V", (1.0, value),
                        xycoords=("axes fraction", "data"), xytext=(4, 0),
                        textcoords="offset points", va="center", fontsize=7, color=colour)
        for sub in study.supply.substations:
            ax.axvline(sub.km, color="tab:red", linewidth=0.6, alpha=0.5)
        ax.set_ylabel("train voltage [V]")
        ax.set_title(f"{label}", fontsize=9)
        ax.grid(True, alpha=0.3)
        thousands(ax)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=7, ncol=min(4, max(1, len(labels))),
               loc="outside lower center",
               title="scenario, period: highest and lowest (colour: period, line style: "
               "scenario)", title_fontsize=7)
    top = axes[0, 0].secondary_xaxis("top")
    top.set_xticks([s.km for s in study.line.stations],
                   [s.name for s in study.line.stations], fontsize=7,
                   rotation=30 if len(study.line.stations) > 8 else 0)
    axes[-1, 0].set_xlabel("chainage [km] (red: substations)")
    fig.suptitle(f"{study_name(result)}: lowest and highest train voltage along the line, "
                 f"in {bin_m:,.0f} m bins")
    return fig


def _voltage_levels(study, limits: dict[str, float]) -> dict[float, tuple[list[str], str, str]]:
    """The horizontal lines of the voltage plot: value [V] -> (names, line style, colour);
    a study limit equal to an EN 50163 one shares its line."""
    levels: dict[float, tuple[list[str], str, str]] = {}
    for name, value, ls, colour in (
            ("EN 50163 U_max2", limits.get("u_max2_v"), "-", "k"),
            ("EN 50163 U_max1", limits.get("u_max1_v"), "--", "k"),
            ("U_n", limits.get("u_n_v"), ":", "k"),
            ("EN 50163 U_min1", limits.get("u_min1_v"), "--", "k"),
            ("trains regenerate up to", study.supply.regen_max_voltage_v, "-.", "grey"),
            ("full traction down to", study.supply.full_power_min_voltage_v, "-.", "grey")):
        if value is None:
            continue
        value = float(value)
        if value in levels:
            levels[value][0].append(name)
        else:
            levels[value] = ([name], ls, colour)
    return levels


def plot_voltage_envelope(result: RunResult, path: Path) -> Path:
    """:func:`voltage_envelope_figure` as PNG."""
    return style.save_figure(voltage_envelope_figure(result), path)
