"""Plots (matplotlib, non-interactive Agg backend).

The paper's figures (``plot_paper_figure``, ``plot_circuit``), a trip (``plot_trip``) and a
network run (``plot_network``) each write one PNG. The plots of an ``essize run`` report
come in pairs: ``*_figure`` returns the matplotlib Figure (for a notebook, or to restyle),
``plot_*`` writes it; :func:`report_plots` writes them all in the report's order, the key
plots first (line diagram, energy balance, costs and benefits per alternative).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import pandas as pd

from essize import results

_TITLES = {
    "fig06_eq24_vs_model": "Fig. 6: P_elec from eq. 24 and the numerical model",
    "fig07_gradient": "Fig. 7: P_elec for several gradients alpha [deg]",
    "fig08_gradient_pm1": "Fig. 8: P_elec for alpha = -1, 0, +1 deg",
    "fig09_frontal_area": "Fig. 9: P_elec for several frontal areas A [m^2]",
    "fig10_mass": "Fig. 10: P_elec for several masses M [t]",
    "fig11_v_max": "Fig. 11: P_elec for several V_max [m/s] (Table II times)",
    "fig12_inverter_efficiency": "Fig. 12: P_elec for several eta_inv [-]",
    "fig13_decel_time_v_max": "Fig. 13: E_regen over deceleration time and V_max",
}


def plot_circuit(frame: pd.DataFrame, path: Path) -> None:
    """Fig. 6 on the Section IV circuit: eq. 24's P_elec, what the train asks and its
    pantograph power; the train voltage against the supply's limits; both substations'
    currents (three panels over time)."""
    fig, (ax1, ax2, ax3) = plt.subplots(3, 1, figsize=(11, 8), sharex=True,
                                        layout="constrained")
    t = frame["t_s"]
    ax1.plot(t, frame["p_elec_kw_eq24"] / 1e3, "--", label="eq. 24 (paper convention)")
    ax1.plot(t, frame["p_demand_kw"] / 1e3,
             label=f"asked by the train ({frame.attrs['convention']} convention)")
    ax1.plot(t, frame["p_pantograph_kw"] / 1e3, label="pantograph, circuit")
    ax1.plot(t, frame["p_resistor_kw"] / 1e3, ":", label="braking resistor, circuit")
    ax1.set_ylabel("P [MW]")
    ax2.plot(t, frame["v_train_v"], label="train")
    for level, what in ((frame.attrs["u0_v"], "substations' no-load"),
                        (frame.attrs["u_regen_max_v"], "chopper V_ref"),
                        (frame.attrs["u_full_v"], "full power (U_min1)")):
        ax2.axhline(level, linewidth=0.8, linestyle="--", color="grey")
        ax2.annotate(f"{what} {level:.1f} V", (float(t.iloc[0]), level), fontsize=8,
                     va="bottom")
    ax2.set_ylabel("train voltage [V]")
    for col in (c for c in frame.columns if c.startswith("i_") and c.endswith("_a")):
        ax3.plot(t, frame[col] / 1e3, label=col[2:-2])
    ax3.set_ylabel("substation current [kA]")
    ax3.set_xlabel("t [s]")
    for ax in (ax1, ax2, ax3):
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("Fig. 6 on the Section IV circuit (Table I): one train from station A to B")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_paper_figure(name: str, frame: pd.DataFrame, path: Path) -> None:
    """One of the paper's Figs. 6-13 from its tidy table, paper and physical convention
    side by side (the circuit's Fig. 6 by :func:`plot_circuit`)."""
    if name == "fig06_circuit":
        plot_circuit(frame, path)
        return
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True, layout="constrained")
    for ax, conv in zip(axes, ("paper", "physical"), strict=True):
        if name.startswith("fig06"):
            ax.plot(frame["t_s"], frame[f"p_elec_kw_{conv}"] / 1e3, label=f"model ({conv})")
            if conv == "paper":
                ax.plot(frame["t_s"], frame["p_elec_kw_eq24"] / 1e3, "--", label="eq. 24")
            ax.set_xlabel("t [s]")
            ax.set_ylabel("P_elec [MW]")
        elif name.startswith("fig13"):
            for v, block in frame.groupby("v_max_mps"):
                ax.plot(block["decel_time_s"], block[f"e_regen_kwh_{conv}"],
                        label=f"V_max = {v:g} m/s")
            ax.set_xlabel("deceleration time t_s - t_d [s]")
            ax.set_ylabel("E_regen [kWh]")
        else:
            for (label, value), block in frame.groupby(["parameter", "value"], sort=False):
                ax.plot(block["t_s"], block[f"p_elec_kw_{conv}"] / 1e3,
                        label=f"{label} = {value:g}")
            ax.set_xlabel("t [s]")
            ax.set_ylabel("P_elec [MW]")
        ax.set_title(f"{conv} convention")
        ax.grid(True, alpha=0.3)
        ax.axhline(0.0, color="k", linewidth=0.6)
        ax.legend(fontsize=8)
    fig.suptitle(_TITLES.get(name, name))
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_trip(trip, study, path: Path, title: str) -> None:
    """Speed [km/h] and pantograph power [MW] of one trip over time (two panels)."""
    save_figure(_trip_figure(trip, study, title), path, dpi=110)


def plot_network(run, result, path: Path, scenario: str | None = None) -> None:
    """Trains' voltage range and per-site surplus over time for one network run (of one
    load scenario, when the study has several)."""
    import numpy as np

    res = run.result
    active = np.isfinite(run.km)
    with np.errstate(all="ignore"):
        v_min = np.where(active, res.v_train_v, np.inf).min(axis=1)
        v_max = np.where(active, res.v_train_v, -np.inf).max(axis=1)
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(11, 6), sharex=True, layout="constrained")
    ax1.fill_between(run.t_s, v_min, v_max, alpha=0.4, step="post", label="trains")
    ax1.plot(run.t_s, res.v_sub_v.mean(axis=1), label="substations (mean)")
    for value, label in ((run.model.u_regen_max_v, "regeneration limit"),
                         (run.model.u_full_v, "full-power limit")):
        ax1.axhline(value, linestyle="--", linewidth=0.8, color="k")
        ax1.text(run.t_s[0], value, label, fontsize=7, va="bottom")
    ax1.set_ylabel("voltage [V]")
    ax1.legend(fontsize=8)
    prof = result.profiles
    if scenario is not None:
        prof = prof[prof["scenario"] == scenario]
    rows = prof[(prof["period"] == run.name) | (run.name == "day")]
    top = rows.groupby("site")["surplus_kw"].sum().nlargest(6).index
    for site in top:
        block = rows[rows["site"] == site]
        ax2.step(block["t_s"], block["surplus_kw"], where="post", label=site, linewidth=0.8)
    ax2.set_ylabel("surplus [kW]")
    ax2.set_xlabel("t [s]")
    ax2.legend(fontsize=7, ncol=3)
    for ax in (ax1, ax2):
        ax.grid(True, alpha=0.3)
    which = f"{scenario}, {run.name}" if scenario else run.name
    fig.suptitle(f"{result.study.name or 'study'}: network, {which}")
    fig.savefig(path, dpi=110)
    plt.close(fig)


# --------------------------------------------------------------------------------------
# The plots of an ``essize run`` report. Each is a ``*_figure`` function that returns the
# matplotlib Figure (for notebooks and tests) and a ``plot_*`` function that writes it.
# Every figure has a title, axis labels with units and a legend where it shows several
# series; constrained layout keeps the labels inside, and PNGs are written with
# bbox_inches="tight" as well. 11 in at 100 dpi: about 1100 px wide.

DPI = 100
WIDTH_IN = 11.0


_SCENARIO_STYLES = ("-", "--", ":", "-.")


def unit_label(key: str) -> str:
    """A result key as an axis label, words then the unit in brackets
    (``burnt_mwh_per_year`` -> ``burnt [MWh/yr]``; ``[-]`` for a key without a unit)."""
    from essize import fmt

    suffix = fmt.unit_suffix(key)       # the units of essize.fmt, one table for all outputs
    if suffix is None:
        return f"{key.replace('_', ' ')} [-]"
    return f"{key[:-len(suffix)].replace('_', ' ')} [{fmt.UNITS[suffix].text}]"


def save_figure(fig, path: Path, dpi: int = DPI) -> Path:
    """Write a figure as PNG (whatever sticks out of the canvas included) and free it."""
    fig.savefig(path, dpi=dpi, bbox_inches="tight", pad_inches=0.1)
    plt.close(fig)
    return Path(path)


_save = save_figure


def _wrap(name: object, width: int = 14) -> str:
    """A long name on several lines (site names under a crowded axis)."""
    import textwrap

    return "\n".join(textwrap.wrap(str(name), width)) or str(name)


def _category_ticks(ax, labels: list[str]) -> None:
    """Category labels on the x axis, slanted when they are many or long."""
    import numpy as np

    crowded = len(labels) > 6 or max((len(s) for s in labels), default=0) > 12
    ax.set_xticks(np.arange(len(labels)), [_wrap(s, 18) for s in labels],
                  rotation=30 if crowded else 0, ha="right" if crowded else "center")


def _thousands(ax, axis: str = "y") -> None:
    """Thousands separators on an axis (no exponent notation)."""
    from matplotlib.ticker import FuncFormatter

    fmt = FuncFormatter(lambda v, _pos: f"{v:,.0f}" if abs(v) >= 10 else f"{v:,.3g}")
    (ax.yaxis if axis == "y" else ax.xaxis).set_major_formatter(fmt)


NOISE = 1e-6   # relative to the largest value shown: below it a value is shown as 0


def _amount(v: float, scale: float = 1.0) -> str:
    """A value for a bar label: thousands separators, two significant digits below 10, and
    0 for numerical noise (below :data:`NOISE` x ``scale`` or 0.005)."""
    if abs(v) < max(NOISE * abs(scale), 0.005):
        return "0"
    return f"{v:,.0f}" if abs(v) >= 10 else f"{v:.2g}"


def _study_name(result) -> str:
    return result.study.name or "study"


def _gradient_permille(seg) -> float:
    import math

    if seg.gradient_permille is not None:
        return float(seg.gradient_permille)
    return 1000.0 * math.tan(math.radians(seg.gradient_deg or 0.0))


def chosen_devices(result, alternative: str | None = None) -> pd.DataFrame:
    """The devices of a sizing alternative (default the best): one row per site and device,
    ``site``, ``km``, ``device`` ("ESS" or "inverter"), ``technology``, ``energy_kwh``,
    ``power_kw``, ``inverter_kw`` and the controller thresholds of the plan
    (``charge_above_v``, ``discharge_below_v``, ``inverter_on_v``) [V]. Sizes below
    :data:`essize.sizing.ZERO_KWH` / :data:`~essize.sizing.ZERO_KW` (the program's numerical
    noise) are no device. Empty without a sizing block or for an alternative that invests
    in nothing."""
    from essize.profiles import candidate_sites
    from essize.sizing import ZERO_KW, ZERO_KWH, controller_thresholds

    cols = ["site", "km", "device", "technology", "energy_kwh", "power_kw", "inverter_kw",
            "charge_above_v", "discharge_below_v", "inverter_on_v"]
    sz = result.sizing
    if sz is None:
        return pd.DataFrame(columns=cols)
    alt = sz.alternatives[alternative or sz.best]
    km = candidate_sites(result.study).set_index("site")["km"]
    charge, discharge, on_v = alt.thresholds or controller_thresholds(result.study)
    rows = []
    for site, sol in alt.sites.items():
        for tech, e, p in zip(sol.techs, sol.energy_kwh, sol.power_kw, strict=True):
            if e >= ZERO_KWH or p >= ZERO_KW:
                rows.append({"site": site, "km": float(km[site]), "device": "ESS",
                             "technology": tech, "energy_kwh": float(e), "power_kw": float(p),
                             "inverter_kw": 0.0, "charge_above_v": charge,
                             "discharge_below_v": discharge, "inverter_on_v": float("nan")})
        if sol.inverter_kw >= ZERO_KW:
            rows.append({"site": site, "km": float(km[site]), "device": "inverter",
                         "technology": "inverter", "energy_kwh": 0.0, "power_kw": 0.0,
                         "inverter_kw": float(sol.inverter_kw),
                         "charge_above_v": float("nan"), "discharge_below_v": float("nan"),
                         "inverter_on_v": on_v})
    return pd.DataFrame(rows, columns=cols)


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


def _levels(kms: list[float], gap_km: float, n: int = 3) -> list[int]:
    """Heights (0 .. n - 1) for labels along the chainage: a label closer than ``gap_km``
    to the one before it goes one level further out."""
    out: list[int] = []
    for i, km in enumerate(kms):
        out.append((out[-1] + 1) % n if i and km - kms[i - 1] < gap_km else 0)
    return out


# -- 1. line diagram ---------------------------------------------------------------------

def line_diagram_figure(result, alternative: str | None = None):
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


def _draw_line(ax, result, alternative: str | None) -> None:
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
    for row, level in zip(ess_rows.itertuples(), _levels(list(ess_rows["km"]), gap),
                          strict=True):
        # above the station; a close neighbour one level higher
        ax.annotate(device_text(row), (row.km, 0.0), xytext=(0, 42 + 30 * level),
                    textcoords="offset points", ha="center", va="bottom", fontsize=8,
                    bbox={"boxstyle": "round", "fc": "#fff4d6", "ec": "tab:orange"},
                    arrowprops={"arrowstyle": "->", "color": "k", "shrinkB": 16})
    inv_rows = devices[devices["device"] == "inverter"].sort_values("km")
    for row, level in zip(inv_rows.itertuples(), _levels(list(inv_rows["km"]), gap),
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
    ax.set_title(f"{_study_name(result)}: line diagram, {what}")
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], marker="o", color="tab:blue", linestyle="",
                      markeredgecolor="k", label="station"),
               Line2D([], [], marker="s", color="tab:red", linestyle="",
                      markeredgecolor="k", label="substation (rated DC power)")]
    ax.legend(handles=handles, loc="upper right", fontsize=8, framealpha=0.9)


def _draw_site_surplus(ax_s, result, span: float) -> None:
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
        ax_s.annotate(_amount(mwh), (x, mwh),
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
    _thousands(ax_s)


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


def _site_km(result, site: str) -> float:
    from essize.profiles import candidate_sites

    km = candidate_sites(result.study).set_index("site")["km"]
    if site in km.index:
        return float(km[site])
    return float(km[f"{site} (substation)"])


def plot_line_diagram(result, path: Path, alternative: str | None = None) -> Path:
    """:func:`line_diagram_figure` as PNG."""
    return save_figure(line_diagram_figure(result, alternative), path)


# -- 2. voltage envelope -----------------------------------------------------------------


def _run_keys(prof) -> list[tuple[str, str, str]]:
    """(run key, scenario, period) of every network run of a profile result, in order."""
    rows = prof.periods.drop_duplicates("run")
    return [(str(r.run), str(r.scenario), str(r.period)) for r in rows.itertuples()]


def voltage_envelope_figure(result, bin_m: float | None = None):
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
    styles = {s: _SCENARIO_STYLES[i % len(_SCENARIO_STYLES)] for i, s in enumerate(scenarios)}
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
        _thousands(ax)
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
    fig.suptitle(f"{_study_name(result)}: lowest and highest train voltage along the line, "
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


def plot_voltage_envelope(result, path: Path) -> Path:
    """:func:`voltage_envelope_figure` as PNG."""
    return save_figure(voltage_envelope_figure(result), path)


# -- 3. substation load ------------------------------------------------------------------


def substation_load_figure(result):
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
    _category_ticks(ax, subs)
    ax.set_xlabel("substation")
    ax.set_ylabel("DC output power [kW]")
    _thousands(ax)
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(fontsize=7, ncol=min(4, 2 * n + 1), loc="upper center",
              bbox_to_anchor=(0.5, -0.18 if len(subs) <= 6 else -0.3))
    note = "" if np.isfinite(ratings.to_numpy(dtype=float)).any() else " (no ratings given)"
    ax.set_title(f"{_study_name(result)}: substation load against rating, no device{note}")
    top = float(np.nanmax([loads["peak_kw"].max(), np.nanmax(ratings.to_numpy(dtype=float))
                           if np.isfinite(ratings.to_numpy(dtype=float)).any() else 0.0]))
    ax.set_ylim(0, max(top, 1.0) * 1.15)
    return fig


def plot_substation_load(result, path: Path) -> Path:
    """:func:`substation_load_figure` as PNG."""
    return save_figure(substation_load_figure(result), path)


# -- 4. per-site surplus by period -------------------------------------------------------

def site_surplus_figure(wide: pd.DataFrame, km: dict[str, float] | None = None):
    """Bars of the surplus per site (groups, in the given order; ``km`` its chainage
    [km] for the labels) and period (bars) per hour of service [kWh/h]: what a receptive
    device there would absorb."""
    fig, ax = plt.subplots(figsize=(WIDTH_IN, 4.8), layout="constrained")
    wide.plot.bar(ax=ax, width=0.85, edgecolor="k", linewidth=0.3)
    labels = [f"{s} ({km[s]:g} km)" if km and s in km else str(s) for s in wide.index]
    _category_ticks(ax, labels)
    ax.set_xlabel("candidate site (chainage)")
    ax.set_ylabel("surplus [kWh/h]")
    ax.set_title("Surplus regenerated energy a receptive device would absorb, per site and "
                 "period (per hour of service)")
    ax.legend(title="period", fontsize=8, title_fontsize=8)
    ax.grid(True, axis="y", alpha=0.3)
    _thousands(ax)
    return fig


def plot_site_surplus(wide: pd.DataFrame, path: Path, km: dict[str, float] | None = None
                      ) -> Path:
    """Bars of surplus per site (rows) and period (columns) [kWh/h]."""
    return save_figure(site_surplus_figure(wide, km=km), path)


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
    _thousands(ax)
    return fig


def plot_surplus_profiles(window: pd.DataFrame, sites, path: Path) -> Path:
    """:func:`surplus_profiles_figure` as PNG."""
    return save_figure(surplus_profiles_figure(window, sites), path)


# -- 5. state of charge ------------------------------------------------------------------

def soc_figure(run, key: str, capacity_kwh=None, max_window_s: float = 3600.0):
    """State of charge of every ESS of a network run over its window (a day-mode run: the
    first ``max_window_s`` [s] from the first step any ESS charges or discharges): in %
    of ``capacity_kwh`` (each ESS's rated energy, in the order of ``run.model.ess``), else
    the stored energy [kWh]; its SoC window dashed. Below: the ESS power [kW] (charging
    positive) and the voltage at its node [V] with its controller's thresholds."""
    import numpy as np

    ess = run.model.ess
    res = run.result
    t = run.t_s
    sel = np.ones(len(t), dtype=bool)
    if t[-1] - t[0] > max_window_s:
        active = np.flatnonzero(np.abs(res.p_ess_w).max(axis=1) > 1.0)
        t0 = t[active[0]] if len(active) else t[0]
        sel = (t >= t0) & (t < t0 + max_window_s)
    tt = t[sel]
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(WIDTH_IN, 6.4), sharex=True,
                                   layout="constrained")
    ax3 = ax2.twinx()
    for k, name in enumerate(ess.names):
        c = f"C{k % 10}"
        scale = (100.0 / (float(capacity_kwh[k]) * 3.6e6) if capacity_kwh is not None
                 else 1.0 / 3.6e6)
        ax1.plot(tt, res.e_ess_j[sel, k] * scale, color=c, label=name)
        for bound in (ess.e_min_j[k], ess.e_max_j[k]):
            ax1.axhline(float(bound) * scale, color=c, linestyle="--", linewidth=0.8)
        ax2.plot(tt, res.p_ess_w[sel, k] / 1e3, color=c, label=f"{name}: power")
        ax3.plot(tt, res.v_ess_v[sel, k], color=c, linestyle=":", linewidth=0.9,
                 label=f"{name}: voltage")
        for v, what in ((ess.v_ch[k], "charges above"), (ess.v_dis[k], "discharges below")):
            ax3.axhline(float(v), color="grey", linestyle="-.", linewidth=0.7)
            ax3.annotate(f"{what} {float(v):,.0f} V", (0.0, float(v)),
                         xycoords=("axes fraction", "data"), xytext=(3, 2),
                         textcoords="offset points", fontsize=7, color="grey")
    if capacity_kwh is not None:
        ax1.set_ylabel("state of charge [%]")
        ax1.set_ylim(-5, 105)
    else:
        ax1.set_ylabel("stored energy [kWh]")
    ax1.legend(fontsize=8, title="ESS (dashed: its SoC window)", title_fontsize=8,
               loc="upper right")
    ax1.grid(True, alpha=0.3)
    ax2.axhline(0.0, color="k", linewidth=0.6)
    ax2.set_ylabel("ESS power, charging > 0 [kW]")
    ax3.set_ylabel("voltage at the ESS [V]")
    _thousands(ax2)
    lines, names = ax2.get_legend_handles_labels()
    more, more_names = ax3.get_legend_handles_labels()
    ax2.legend(lines + more, names + more_names, fontsize=7, loc="lower right", ncol=2)
    ax2.grid(True, alpha=0.3)
    ax2.set_xlabel("time in the window [s]" if run.periodic else "time of day [s]")
    fig.suptitle(f"State of charge of the chosen ESS in the network ({key} window)")
    return fig


def plot_soc(run, key: str, path: Path, capacity_kwh=None) -> Path:
    """:func:`soc_figure` as PNG."""
    return save_figure(soc_figure(run, key, capacity_kwh), path)


# -- 6. alternatives ---------------------------------------------------------------------

def alternatives_figure(sizing):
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
    _category_ticks(ax1, labels)
    ax1.set_xlabel("alternative")
    ax1.set_ylabel("capital [EUR]")
    ax1.set_title("Capital", fontsize=10)
    _thousands(ax1)
    ax1.grid(True, axis="y", alpha=0.3)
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
    _category_ticks(ax2, labels)
    ax2.set_xlabel("alternative")
    ax2.set_ylabel("cost, saving, benefit [EUR/yr]")
    ax2.set_title("Per year: net benefit = annual saving - annualised cost", fontsize=10)
    _thousands(ax2)
    ax2.grid(True, axis="y", alpha=0.3)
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


def plot_alternatives(sizing, path: Path) -> Path:
    """:func:`alternatives_figure` as PNG."""
    return save_figure(alternatives_figure(sizing), path)


# -- 7. energy balance -------------------------------------------------------------------

# (key, label, colour) of the terms: where the energy comes from, where it goes
BALANCE_SOURCES = (("grid_ac_mwh_per_year", "drawn from the grid (substations, AC side)",
                    "tab:grey"),
                   ("regenerated_mwh_per_year", "regenerated by braking trains",
                    "tab:green"),
                   ("ess_net_discharge_mwh_per_year", "ESS net discharge", "tab:olive"))
BALANCE_USES = (("traction_mwh_per_year", "traction delivered to the trains", "tab:blue"),
                ("conductor_losses_mwh_per_year", "conductor losses", "tab:orange"),
                ("substation_losses_mwh_per_year", "substation (and inverter) losses",
                 "tab:brown"),
                ("burnt_mwh_per_year", "burnt in braking resistors", "tab:red"),
                ("ess_losses_mwh_per_year", "ESS losses (charge - discharge)", "tab:pink"),
                ("returned_ac_mwh_per_year", "returned to the grid (inverters)",
                 "tab:purple"))


def energy_balance_figure(result):
    """Stacked horizontal bars of the energy balance over a year [MWh/yr]: for the network
    without devices and, where the chosen plan invests, with it (the verification's
    network run), where the energy comes from and where it goes
    (:attr:`essize.results.AnnualResults.balance_mwh`), with the braking energy reused and
    burnt in words; below, the smaller terms (losses, burnt, exported) side by side per case."""
    cases = [("no device", result.profiles.annual.balance_mwh)]
    sz = result.sizing
    if sz is not None and sz.verified is not None and not chosen_devices(result).empty:
        cases.append((f"chosen plan ({sz.best})", sz.verified.annual.balance_mwh))
    fig, (ax, ax2) = plt.subplots(
        2, 1, figsize=(WIDTH_IN, 5.6 + 1.5 * len(cases)), layout="constrained",
        gridspec_kw={"height_ratios": [1.2 + 1.5 * len(cases), 3.2]})
    y, labels = 0.0, []
    top = max(sum(b[key] for key, _, _ in BALANCE_SOURCES) for _, b in cases)
    shown: set[str] = set()
    for name, bal in cases:
        for side, terms in (("sources", BALANCE_SOURCES), ("uses", BALANCE_USES)):
            left = 0.0
            for key, label, colour in terms:
                v = bal[key]
                if v <= 0:
                    continue
                ax.barh(y, v, 0.7, left=left, color=colour, edgecolor="white",
                        label=label if label not in shown else None)
                shown.add(label)
                if v > 0.06 * top:
                    ax.text(left + v / 2, y, f"{v:,.0f}", ha="center", va="center",
                            fontsize=7, color="white")
                left += v
            labels.append(f"{name}:\n{'comes from' if side == 'sources' else 'goes to'}")
            y += 1.0
        regen = bal["regenerated_mwh_per_year"]
        share = 100 * bal["recovered_mwh_per_year"] / regen if regen > 0 else 0.0
        ax.annotate(f"braking energy reused: {bal['recovered_mwh_per_year']:,.0f} MWh/yr "
                    f"({share:.0f} % of regenerated); burnt "
                    f"{bal['burnt_mwh_per_year']:,.0f} MWh/yr",
                    (0.0, y - 0.28), xytext=(2, 0), textcoords="offset points", fontsize=8,
                    va="center")
        y += 0.8
    ticks = [i + (i // 2) * 0.8 for i in range(len(labels))]
    ax.set_yticks(ticks, labels, fontsize=8)
    ax.set_ylim(y - 0.3, -0.6)            # top down, the last note inside
    ax.set_xlabel("energy per year [MWh/yr]")
    ax.set_ylabel("case")
    ax.set_xlim(0, top * 1.05)
    _thousands(ax, "x")
    ax.grid(True, axis="x", alpha=0.3)
    ax.legend(fontsize=7, ncol=3, loc="upper center", bbox_to_anchor=(0.5, -0.22))
    days = result.profiles.annual.days_per_year
    ax.set_title(f"Where the energy comes from and where it goes, per year ({days:g} "
                 f"service days)", fontsize=10)
    _small_terms(ax2, cases)
    fig.suptitle(f"{_study_name(result)}: energy balance of the network")
    return fig


SMALL_TERMS = (("conductor_losses_mwh_per_year", "conductor\nlosses"),
               ("substation_losses_mwh_per_year", "substation and\ninverter losses"),
               ("burnt_mwh_per_year", "burnt in\nresistors"),
               ("ess_losses_mwh_per_year", "ESS losses"),
               ("returned_ac_mwh_per_year", "returned to\nthe grid"))


def _small_terms(ax, cases: list[tuple[str, dict[str, float]]]) -> None:
    """Grouped bars of the balance's smaller terms [MWh/yr], one bar per case."""
    import numpy as np

    terms = [(k, label) for k, label in SMALL_TERMS
             if any(abs(b[k]) > 0.005 for _, b in cases)]
    x = np.arange(len(terms))
    w = 0.8 / len(cases)
    top = max((b[k] for _, b in cases for k, _ in terms), default=1.0)
    for j, (name, bal) in enumerate(cases):
        xs = x - 0.4 + (j + 0.5) * w
        values = [bal[k] for k, _ in terms]
        ax.bar(xs, values, w * 0.9, color=("tab:grey", "tab:green", "tab:blue")[j % 3],
               label=name)
        for xi, v in zip(xs, values, strict=True):
            ax.annotate(_amount(v, top), (xi, v), xytext=(0, 2), textcoords="offset points",
                        ha="center", fontsize=7)
    ax.set_xticks(x, [label for _, label in terms], fontsize=8)
    ax.set_xlabel("term of the balance")
    ax.set_ylabel("energy per year [MWh/yr]")
    ax.set_ylim(0, max(top, 1e-3) * 1.15)
    _thousands(ax)
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(fontsize=8, title="case", title_fontsize=8)
    ax.set_title("The smaller terms side by side", fontsize=10)


def plot_energy_balance(result, path: Path) -> Path:
    """:func:`energy_balance_figure` as PNG."""
    return save_figure(energy_balance_figure(result), path)


# -- comparisons and sensitivity ---------------------------------------------------------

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
        ax.set_xticks(range(len(frame)), [_wrap(s, 16) for s in labels], rotation=30,
                      ha="right", fontsize=7)
        title = unit_label(c)
        ax.set_title(title.split(" [")[0], fontsize=8)
        ax.set_ylabel(f"[{title.split(' [')[1]}" if " [" in title else title, fontsize=8)
        ax.axhline(0.0, color="k", linewidth=0.5)
        ax.tick_params(axis="y", labelsize=7)
        _thousands(ax)
        ax.grid(True, axis="y", alpha=0.3)
    for ax in flat[n:]:
        fig.delaxes(ax)
    fig.supxlabel("study", fontsize=9)
    fig.suptitle("Headline results per study")
    return fig


def plot_compare(frame: pd.DataFrame, columns: list[str], path: Path) -> Path:
    """:func:`compare_figure` as PNG."""
    return save_figure(compare_figure(frame, columns), path)


def tornado_figure(result, outputs):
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
        _thousands(ax, "x")
        ax.grid(True, axis="x", alpha=0.3)
    axes[0, 0].set_ylabel("varied input (low:high)", fontsize=8)
    fig.legend(handles=[Patch(color="tab:blue", label="at the low value"),
                        Patch(color="tab:orange", label="at the high value")],
               loc="outside lower center", ncol=2, fontsize=8)
    fig.suptitle("One-at-a-time sensitivity: each result at the low and the high value of "
                 "each input (black: base case)")
    return fig


def plot_tornado(result, outputs, path: Path) -> Path:
    """:func:`tornado_figure` as PNG."""
    return save_figure(tornado_figure(result, outputs), path)


# -- the report's plots ------------------------------------------------------------------

def report_figures(result) -> list[tuple[str, str, object]]:
    """The figures of an ``essize run`` report (a :class:`essize.pipeline.RunResult`):
    (file name, caption, make) each, ``make()`` drawing the matplotlib Figure, in the order
    the report shows them, the key plots first (line diagram, energy balance, costs and
    benefits per alternative)."""
    return list(_report_figures(result))


def _report_figures(result):
    study, tt = result.study, result.timetable
    sz = result.sizing
    invests = sz is not None and not chosen_devices(result).empty
    plan = f" ({sz.best})" if sz is not None else ""
    yield ("line_diagram.png",
           f"Line diagram along the chainage: stations, substations with their rated DC "
           f"power, the devices of the chosen plan{plan} with their sizes at their sites, "
           f"the surplus each candidate site would absorb per year [MWh/yr] and the "
           f"gradient [permille]", lambda: line_diagram_figure(result))
    yield ("energy_balance.png",
           "Energy balance of the network over a year [MWh/yr]: where the energy comes "
           "from (grid, braking trains) and where it goes (traction, losses, resistors, "
           "export)" + (", without devices and with the chosen plan" if invests
                        else ", without devices"), lambda: energy_balance_figure(result))
    if sz is not None:
        yield ("alternatives.png",
               "Costs and benefits per alternative: capital [EUR]; annualised cost, annual "
               "saving and net benefit [EUR/yr]", lambda: alternatives_figure(sz))
    yield ("voltage_envelope.png",
           "Lowest and highest train voltage along the line per period and load scenario "
           "[V], with the EN 50163 limits" + (", without devices and with the chosen plan"
                                              if invests else ""),
           lambda: voltage_envelope_figure(result))
    yield ("substation_load.png",
           "Substation load against rating: peak over 1 s and 1 min and the mean over the "
           "service day [kW] per load scenario", lambda: substation_load_figure(result))
    wide = result.profiles.site_summary().pivot_table(
        index="site", columns="period", values="surplus_kwh_per_h", sort=False)
    km = result.profiles.sites.set_index("site")["km"].to_dict()
    yield ("surplus_per_site.png",
           "Surplus per site and service period per hour of service [kWh/h] (scenarios "
           "weighted by their days)", lambda: site_surplus_figure(wide, km=km))
    if sz is not None and sz.verified is not None and sz.verified.study.supply.ess:
        key = _busiest_ess_run(sz.verified)
        yield ("soc.png",
               f"State of charge of the chosen ESS [%] and its power [kW] over the {key} "
               f"window (verification run in the network)",
               lambda: soc_figure(sz.verified.runs[key], key,
                                  [e.energy_kwh for e in sz.verified.study.supply.ess]))
    prof = result.profiles.profiles
    top = prof.groupby("site")["surplus_kw"].sum().nlargest(4).index
    first = prof[(prof["scenario"] == prof["scenario"].iloc[0])
                 & (prof["period"] == prof["period"].iloc[0])]
    yield ("surplus_profiles.png",
           f"Surplus over time at the top sites [kW], {first['period'].iloc[0]} window",
           lambda: surplus_profiles_figure(first, top))
    period = study.timetable.periods[0].name
    if tt is not None and (period, "up") in tt.trips:
        yield ("trip.png", f"Speed [km/h] and pantograph power [MW] of one trip ({period}, "
               f"up direction)", lambda: _trip_figure(tt.trips[(period, "up")], study,
                                                      f"{period}, up direction"))


def _busiest_ess_run(prof) -> str:
    """The run key where the ESS move most energy (charge) per hour of window."""
    import numpy as np

    def per_hour(run) -> float:
        return float(np.maximum(run.result.p_ess_w, 0.0).sum() * run.dt_s
                     / max(run.t_s[-1] - run.t_s[0] + run.dt_s, 1.0))
    return max(prof.runs, key=lambda k: per_hour(prof.runs[k]))


def _trip_figure(trip, study, title: str):
    import numpy as np

    t = trip.t_s
    dt = np.diff(t)
    with np.errstate(divide="ignore", invalid="ignore"):
        p = np.where(dt > 0, np.diff(trip.e_elec_j) / dt, np.nan) / 1e6
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(WIDTH_IN, 6), sharex=True,
                                   layout="constrained")
    ax1.plot(t, trip.v_mps * 3.6)
    ax1.set_ylabel("speed [km/h]")
    ax1.grid(True, alpha=0.3)
    ax2.step(t[:-1], p, where="post", linewidth=0.8)
    ax2.axhline(0.0, color="k", linewidth=0.6)
    ax2.set_ylabel("P_elec at the pantograph [MW]")
    ax2.set_xlabel("time since departure [s]")
    ax2.grid(True, alpha=0.3)
    names = [s.name for s in study.line.stations]
    fig.suptitle(f"{study.name or 'study'}: {names[0]} to {names[-1]}, {title}")
    return fig


def report_plots(result, folder: Path) -> list[tuple[str, str]]:
    """Write the PNGs of an ``essize run`` report (a :class:`essize.pipeline.RunResult`)
    into ``folder``: (file name, caption) each, in the order the report shows them, the
    key plots first: ``line_diagram.png``, ``energy_balance.png``, ``alternatives.png``
    (with a sizing block); then ``voltage_envelope.png``, ``substation_load.png``,
    ``surplus_per_site.png``, ``soc.png`` (when the chosen plan has an ESS),
    ``surplus_profiles.png`` and ``trip.png``."""
    made = []
    for name, caption, make in _report_figures(result):
        save_figure(make(), Path(folder) / name)
        made.append((name, caption))
    return made
