"""One trip and one network run over time: a trip's speed and pantograph power, a network
run's train voltages and site surplus, and the state of charge of the ESS in a run."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib.pyplot as plt

from essize.plots import style
from essize.plots.style import WIDTH_IN, thousands

if TYPE_CHECKING:
    from essize.network import NetworkRun
    from essize.profiles import ProfileResult


def plot_trip(trip, study, path: Path, title: str) -> None:
    """Speed [km/h] and pantograph power [MW] of one trip over time (two panels)."""
    style.save_figure(trip_figure(trip, study, title), path, dpi=110)


def trip_figure(trip, study, title: str):
    """Speed [km/h] and pantograph power [MW] of one trip over time (two panels): the
    Figure :func:`plot_trip` writes."""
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


def plot_network(run: NetworkRun, result: ProfileResult, path: Path,
                 scenario: str | None = None) -> None:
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


def soc_figure(run: NetworkRun, key: str, capacity_kwh=None, max_window_s: float = 3600.0):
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
    thousands(ax2)
    lines, names = ax2.get_legend_handles_labels()
    more, more_names = ax3.get_legend_handles_labels()
    ax2.legend(lines + more, names + more_names, fontsize=7, loc="lower right", ncol=2)
    ax2.grid(True, alpha=0.3)
    ax2.set_xlabel("time in the window [s]" if run.periodic else "time of day [s]")
    fig.suptitle(f"State of charge of the chosen ESS in the network ({key} window)")
    return fig


def plot_soc(run: NetworkRun, key: str, path: Path, capacity_kwh=None) -> Path:
    """:func:`soc_figure` as PNG."""
    return style.save_figure(soc_figure(run, key, capacity_kwh), path)
