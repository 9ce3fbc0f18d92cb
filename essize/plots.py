"""Plots (matplotlib, non-interactive Agg backend). Each function writes one PNG."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import pandas as pd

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
    """Speed and pantograph power of one trip over time (two panels)."""
    import numpy as np

    t = trip.t_s
    dt = np.diff(t)
    with np.errstate(divide="ignore", invalid="ignore"):
        p = np.where(dt > 0, np.diff(trip.e_elec_j) / dt, np.nan) / 1e6
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(11, 6), sharex=True, layout="constrained")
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
    fig.savefig(path, dpi=110)
    plt.close(fig)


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


def _save(fig, path: Path, dpi: int = 100) -> None:
    """Write one figure and free it."""
    fig.savefig(path, dpi=dpi)
    plt.close(fig)


def plot_site_surplus(wide: pd.DataFrame, path: Path) -> None:
    """Bars of surplus per site (rows) and period (columns) [kWh/h]."""
    fig, ax = plt.subplots(figsize=(11, 4.5), layout="constrained")
    wide.plot.bar(ax=ax, width=0.85)
    ax.set_ylabel("surplus [kWh/h]")
    ax.set_title("Surplus regenerated power a receptive device would absorb, per site")
    ax.grid(True, axis="y", alpha=0.3)
    _save(fig, path)


def plot_surplus_profiles(window: pd.DataFrame, sites, path: Path) -> None:
    """Surplus over time of some sites in one window (tidy rows of the profiles)."""
    fig, ax = plt.subplots(figsize=(11, 4), layout="constrained")
    for s in sites:
        block = window[window["site"] == s]
        ax.step(block["t_s"], block["surplus_kw"], where="post", label=s, linewidth=0.8)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("surplus [kW]")
    ax.set_title(f"Surplus profiles, {window['period'].iloc[0]} window (top sites)")
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    _save(fig, path)


def plot_alternatives(sizing, path: Path) -> None:
    """Capital, annual saving and net benefit of each sizing alternative [kEUR]."""
    import numpy as np

    names = list(sizing.alternatives)
    alts = [sizing.alternatives[n] for n in names]
    x = np.arange(len(names))
    fig, ax = plt.subplots(figsize=(9, 4), layout="constrained")
    ax.bar(x - 0.27, [a.capital_eur / 1e3 for a in alts], 0.27, label="capital [kEUR]")
    ax.bar(x, [a.annual_saving_eur / 1e3 for a in alts], 0.27,
           label="annual saving [kEUR/yr]")
    ax.bar(x + 0.27, [a.net_benefit_eur / 1e3 for a in alts], 0.27,
           label="net benefit [kEUR/yr]")
    ax.set_xticks(x, [n + (" (best)" if n == sizing.best else "") for n in names])
    ax.axhline(0.0, color="k", linewidth=0.6)
    ax.legend(fontsize=8)
    ax.set_title("Alternatives: cost and saving")
    _save(fig, path)


def plot_soc(run, key: str, path: Path) -> None:
    """Stored energy of every ESS of a network run [kWh]."""
    fig, ax = plt.subplots(figsize=(11, 4), layout="constrained")
    for k, name in enumerate(run.model.ess.names):
        ax.plot(run.t_s, run.result.e_ess_j[:, k] / 3.6e6, label=name)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("stored energy [kWh]")
    ax.set_title(f"State of charge of the chosen ESS in the network ({key})")
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    _save(fig, path)


def plot_compare(frame: pd.DataFrame, columns: list[str], path: Path) -> None:
    """One panel per result, one bar per study."""
    fig, axes = plt.subplots(1, len(columns), figsize=(2.2 * len(columns) + 1, 3.6),
                             layout="constrained", squeeze=False)
    for ax, c in zip(axes[0], columns, strict=True):
        ax.bar(range(len(frame)), frame[c].astype(float))
        ax.set_xticks(range(len(frame)), [str(i) for i in frame.index], rotation=45,
                      ha="right", fontsize=7)
        ax.set_title(c.replace("_", " "), fontsize=7)
    _save(fig, path)


def plot_tornado(result, outputs, path: Path) -> None:
    """Tornado of a one-at-a-time sensitivity: per output, bars from the low and the high
    value's result to the base."""
    fig, axes = plt.subplots(1, len(outputs), figsize=(13, 1.2 + 0.45 * len(result.rows)),
                             layout="constrained", squeeze=False)
    for ax, out in zip(axes[0], outputs, strict=True):
        ranked = result.ranked(out).iloc[::-1]
        base = float(result.base[out] or 0.0)
        rows = ranked.to_dict(orient="records")
        for i, row in enumerate(rows):
            lo, hi = float(row[f"{out}_low"] or 0.0), float(row[f"{out}_high"] or 0.0)
            ax.barh(i, lo - base, left=base, color="tab:blue")
            ax.barh(i, hi - base, left=base, color="tab:orange")
        ax.set_yticks(range(len(rows)), [f"{r['key']} ({r['low']}:{r['high']})" for r in rows],
                      fontsize=7)
        ax.axvline(base, color="k", linewidth=0.8)
        ax.set_title(out.replace("_", " "), fontsize=8)
    fig.suptitle("Tornado: blue = low value, orange = high value")
    _save(fig, path)


def report_plots(result, folder: Path) -> list[tuple[str, str]]:
    """Write the PNGs of an ``essize run`` report (a :class:`essize.pipeline.RunResult`)
    into ``folder``: (file name, caption) each, in the order the report shows them."""
    made = []
    study, tt = result.study, result.timetable
    period = study.timetable.periods[0].name
    if (period, "up") in tt.trips:
        plot_trip(tt.trips[(period, "up")], study, folder / "trip.png",
                  f"{period}, up direction")
        made.append(("trip.png", f"Speed and pantograph power of a trip ({period}, up)"))
    wide = result.profiles.site_summary().pivot_table(
        index="site", columns="period", values="surplus_kwh_per_h", sort=False)
    plot_site_surplus(wide, folder / "surplus_per_site.png")
    made.append(("surplus_per_site.png", "Per-site surplus by service period"))
    prof = result.profiles.profiles
    top = prof.groupby("site")["surplus_kw"].sum().nlargest(4).index
    first = prof[(prof["scenario"] == prof["scenario"].iloc[0])
                 & (prof["period"] == prof["period"].iloc[0])]
    plot_surplus_profiles(first, top, folder / "surplus_profiles.png")
    made.append(("surplus_profiles.png", "Per-site surplus over time"))
    sz = result.sizing
    if sz is not None:
        plot_alternatives(sz, folder / "alternatives.png")
        made.append(("alternatives.png", "Sizes and costs per alternative"))
        if sz.verified is not None and sz.verified.study.supply.ess:
            key = next(iter(sz.verified.runs))
            plot_soc(sz.verified.runs[key], key, folder / "soc.png")
            made.append(("soc.png", "State of charge of the chosen ESS (verification run)"))
    return made
