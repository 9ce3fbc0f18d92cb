"""The line diagram: stations, substations and the devices of a sizing alternative along
the chainage, with the surplus each candidate site would absorb and the gradient."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib.pyplot as plt
import pandas as pd

from essize.plots import style
from essize.plots.style import WIDTH_IN, amount, study_name, thousands

if TYPE_CHECKING:
    from essize.pipeline import RunResult


def chosen_devices(result: RunResult, alternative: str | None = None) -> pd.DataFrame:
    """The devices of a sizing alternative (default the best) as a table
    (:meth:`essize.sizing.SizingResult.devices`); empty without a sizing block."""
    if result.sizing is None:
        from essize.sizing.study import DEVICE_COLUMNS

        return pd.DataFrame(columns=DEVICE_COLUMNS)
    return result.sizing.devices(alternative)


def device_text(row) -> str:
    """One device and its size on two lines: ``ESS li-ion`` / ``120 kWh, 1,500 kW``, or
    ``inverter`` / ``755 kW``."""
    if row.device == "inverter":
        return f"inverter\n{row.inverter_kw:,.0f} kW"
    e = f"{row.energy_kwh:,.0f}" if row.energy_kwh >= 10 else f"{row.energy_kwh:.3g}"
    return f"ESS {row.technology}\n{e} kWh, {row.power_kw:,.0f} kW"


def thresholds_text(devices: pd.DataFrame) -> str:
    """The controller thresholds of a plan's devices in words [V] (one set per plan)."""
    parts = []
    ess = devices[devices["device"] == "ESS"]
    if len(ess):
        parts.append(f"ESS charge above {ess['charge_above_v'].iloc[0]:,.0f} V and "
                     f"discharge below {ess['discharge_below_v'].iloc[0]:,.0f} V")
    inv = devices[devices["device"] == "inverter"]
    if len(inv):
        parts.append(f"inverters return power above {inv['inverter_on_v'].iloc[0]:,.0f} V")
    return ("Controller: " + "; ".join(parts)) if parts else ""


def label_levels(kms: list[float], gap_km: float, n: int = 3) -> list[int]:
    """Heights (0 .. n - 1) for labels along the chainage: a label closer than ``gap_km``
    to the one before it goes one level further out."""
    out: list[int] = []
    for i, km in enumerate(kms):
        out.append((out[-1] + 1) % n if i and km - kms[i - 1] < gap_km else 0)
    return out


def line_diagram_figure(result: RunResult, alternative: str | None = None):
    """The line along the chainage [km], three panels: stations (circles, names) and
    substations (squares, name and rated DC power [kW]) with the devices of the chosen plan
    (or of ``alternative``) annotated at their sites with their sizes; the surplus a device
    at each candidate site would absorb [MWh/yr] (bars); the gradient [permille, up
    direction, uphill positive]."""
    line = result.study.line
    x0, x1 = line.first_km, line.last_km
    span = max(x1 - x0, 1e-6)
    bare = chosen_devices(result, alternative).empty      # a lower top panel
    fig, (ax, ax_s, ax_g) = plt.subplots(
        3, 1, figsize=(WIDTH_IN, 7.0 if bare else 8.0), sharex=True, layout="constrained",
        gridspec_kw={"height_ratios": [1.5 if bare else 2.4, 1.3, 1.0]})
    _draw_line(ax, result, alternative)
    _draw_site_surplus(ax_s, result, span)
    _draw_gradients(ax_g, line)
    pad = 0.04 * span
    ax_g.set_xlim(x0 - pad, x1 + pad)
    return fig


def _draw_line(ax, result: RunResult, alternative: str | None) -> None:
    """The track, stations above it, substations below, the plan's devices annotated."""
    import numpy as np

    study = result.study
    line, supply = study.line, study.supply
    x0, x1 = line.first_km, line.last_km
    span = max(x1 - x0, 1e-6)
    ax.plot([x0, x1], [0.0, 0.0], color="k", linewidth=2.5, solid_capstyle="butt")
    kms = [s.km for s in line.stations]
    gaps = np.diff(kms) / span if len(kms) > 1 else np.array([1.0])
    tilt = 35 if (gaps.min() < 0.08 or max(len(s.name) for s in line.stations) > 14) else 0
    for st in line.stations:
        ax.plot(st.km, 0.0, "o", color="tab:blue", markersize=9, zorder=3,
                markeredgecolor="k")
        ax.annotate(st.name, (st.km, 0.0), xytext=(0, 9), textcoords="offset points",
                    rotation=tilt, ha="left" if tilt else "center", va="bottom", fontsize=9)
    outs = {}
    for sc in study.scenario_list:
        for name in sc.out_of_service:
            outs.setdefault(name, []).append(sc.name)
    subs = supply.substations if supply is not None else []
    lines_below: dict[float, int] = {}
    for sub in subs:
        ax.plot([sub.km, sub.km], [0.0, -0.45], color="tab:red", linewidth=1.2)
        ax.plot(sub.km, -0.45, "s", color="tab:red", markersize=10, markeredgecolor="k",
                zorder=3)
        rating = (f"\n{sub.rated_kw:,.0f} kW" if sub.rated_kw is not None
                  else "\nrating not given")
        inv = (f"\ninverter {sub.reversible.inverter_kw:,.0f} kW (given)"
               if sub.reversible is not None else "")
        out = (f"\nout of service in: {', '.join(outs[sub.name])}" if sub.name in outs
               else "")
        text = f"{sub.name}{rating}{inv}{out}"
        lines_below[sub.km] = max(lines_below.get(sub.km, 0), text.count("\n") + 1)
        ax.annotate(text, (sub.km, -0.45), xytext=(0, -9), textcoords="offset points",
                    ha="center", va="top", fontsize=8, color="tab:red")
    for ess in (supply.ess if supply is not None else []):
        ax.annotate(f"ESS (given) {ess.energy_kwh:,.0f} kWh / {ess.power_kw:,.0f} kW",
                    (_site_km(result, ess.site), 0.0), xytext=(0, 40),
                    textcoords="offset points", ha="center", fontsize=8, color="grey",
                    arrowprops={"arrowstyle": "-", "color": "grey"})
    devices = chosen_devices(result, alternative)
    plan = alternative or (result.sizing.best if result.sizing is not None else None)
    gap = 0.1 * span                      # about a label's width
    ess_rows = devices[devices["device"] == "ESS"].sort_values("km")
    for row, level in zip(ess_rows.itertuples(), label_levels(list(ess_rows["km"]), gap),
                          strict=True):
        # above the station; a close neighbour one level higher
        ax.annotate(device_text(row), (row.km, 0.0), xytext=(0, 42 + 30 * level),
                    textcoords="offset points", ha="center", va="bottom", fontsize=8,
                    bbox={"boxstyle": "round", "fc": "#fff4d6", "ec": "tab:orange"},
                    arrowprops={"arrowstyle": "->", "color": "k", "shrinkB": 16})
    inv_rows = devices[devices["device"] == "inverter"].sort_values("km")
    for row, level in zip(inv_rows.itertuples(), label_levels(list(inv_rows["km"]), gap),
                          strict=True):
        # under the substation's own label; a close neighbour one level lower
        ax.annotate(device_text(row), (row.km, -0.45),
                    xytext=(0, -14 - 11 * lines_below.get(row.km, 1) - 28 * level),
                    textcoords="offset points", ha="center", va="top", fontsize=8,
                    bbox={"boxstyle": "round", "fc": "#e6f0ff", "ec": "tab:blue"})
    note = thresholds_text(devices)
    if note:
        ax.text(0.0, 1.0, note, transform=ax.transAxes, fontsize=8, va="top")
    has_inv = len(inv_rows) > 0
    ax.set_ylim(-2.0 if has_inv else -1.25, 1.7 if len(ess_rows) else 1.0)
    ax.set_yticks([])
    ax.tick_params(axis="x", length=0)
    for spine in ("left", "right", "top", "bottom"):
        ax.spines[spine].set_visible(False)
    if result.sizing is None:
        what = "no sizing block: no devices sized"
    elif devices.empty:
        what = f"the chosen plan ({plan}) builds no device"
    else:
        what = f"devices of the {'chosen ' if alternative is None else ''}plan ({plan})"
    ax.set_title(f"{study_name(result)}: line diagram, {what}")
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], marker="o", color="tab:blue", linestyle="",
                      markeredgecolor="k", label="station"),
               Line2D([], [], marker="s", color="tab:red", linestyle="",
                      markeredgecolor="k", label="substation (rated DC power)")]
    ax.legend(handles=handles, loc="upper right", fontsize=8, framealpha=0.9)


def _draw_site_surplus(ax_s, result: RunResult, span: float) -> None:
    """Bars of each attribution site's surplus per year [MWh/yr] at its chainage."""
    surplus = result.profiles.annual.site_surplus_mwh_per_year
    sites = result.profiles.sites.set_index("site")
    width = 0.018 * span
    seen: dict[float, int] = {}
    for site, mwh in surplus.items():
        km = float(sites.loc[site, "km"])
        k = seen.get(km, 0)
        seen[km] = k + 1
        kind = sites.loc[site, "kind"]
        x = km + (k - 0.5) * width if any(
            abs(float(o) - km) < 1e-9 for o in sites["km"][sites.index != site]) else km
        ax_s.bar(x, mwh, width, color="tab:blue" if kind == "station" else "tab:red",
                 edgecolor="k", linewidth=0.5)
        ax_s.annotate(amount(mwh), (x, mwh),
                      xytext=(0, 2), textcoords="offset points", ha="center", fontsize=7)
    from matplotlib.patches import Patch

    ax_s.legend(handles=[Patch(color="tab:blue", label="at a station"),
                         Patch(color="tab:red", label="at a substation")],
                fontsize=8, loc="upper left")
    ax_s.set_ylabel("surplus [MWh/yr]")
    ax_s.set_title("Surplus a receptive device at each site would absorb (burnt energy "
                   "attributed to the nearest site), per year", fontsize=9)
    ax_s.set_ylim(0, max(float(surplus.max()) if len(surplus) else 0.0, 1e-3) * 1.25)
    ax_s.grid(True, axis="y", alpha=0.3)
    thousands(ax_s)


def _draw_gradients(ax_g, line) -> None:
    """The gradient profile [permille] along the chainage."""
    x0, x1 = line.first_km, line.last_km
    if line.gradients:
        xs, ys = [], []
        for seg in line.gradients:
            xs += [seg.from_km, seg.to_km]
            ys += [_gradient_permille(seg)] * 2
        ax_g.plot(xs, ys, color="tab:green")
        ax_g.fill_between(xs, ys, 0.0, color="tab:green", alpha=0.2)
    else:
        ax_g.plot([x0, x1], [0.0, 0.0], color="tab:green")
        ax_g.text(0.5, 0.6, "level track (no gradients given)", transform=ax_g.transAxes,
                  ha="center", fontsize=8)
    ax_g.axhline(0.0, color="k", linewidth=0.6)
    ax_g.set_ylabel("gradient [permille]")
    ax_g.set_title("Gradient in the up direction (uphill positive)", fontsize=9)
    ax_g.set_xlabel("chainage [km]")
    ax_g.grid(True, alpha=0.3)


def _gradient_permille(seg) -> float:
    import math

    if seg.gradient_permille is not None:
        return float(seg.gradient_permille)
    return 1000.0 * math.tan(math.radians(seg.gradient_deg or 0.0))


def _site_km(result: RunResult, site: str) -> float:
    from essize.profiles import candidate_sites

    km = candidate_sites(result.study).set_index("site")["km"]
    if site in km.index:
        return float(km[site])
    return float(km[f"{site} (substation)"])


def plot_line_diagram(result: RunResult, path: Path, alternative: str | None = None) -> Path:
    """:func:`line_diagram_figure` as PNG."""
    return style.save_figure(line_diagram_figure(result, alternative), path)
