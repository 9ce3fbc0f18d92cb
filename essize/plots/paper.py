"""The paper's figures: Figs. 6-13 from their tidy tables, paper and physical convention
side by side, and Fig. 6 on the Section IV circuit."""

from __future__ import annotations

from pathlib import Path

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
