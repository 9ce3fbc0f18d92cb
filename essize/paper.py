"""Reproduction of the reference paper (Saleh et al., IEEE 2017; docs/reference-paper.md):
Table III, the claims of its Section V prose, and the data behind Figs. 6-13, in both
efficiency conventions.

Where essize disagrees with a published number, the reproduction says so and why; the
reasons are those of docs/paper-notes.md. "paper-notes N" in the notes below (and so in the
output) is item N of that file.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from essize import dynamics as dyn
from essize.config import CONVENTIONS, Convention, Study, default_study_path, load_study, study_with
from essize.outputs import atomic_dir
from essize.regen import (
    J_PER_KWH,
    closed_form_sweep,
    eq24_electrical_power,
    regen,
    require_run,
    time_series,
)

# Published values (paper Table III and Section V prose).
TABLE_III: tuple[tuple[str, str, str, np.ndarray, str], ...] = (
    ("M = 350 to 760 t", "mass_t", "~46 %", np.linspace(350.0, 760.0, 42), "approx:46"),
    ("V_max = 10 to 55 m/s", "v_max_mps", "~44.54 to 47.33 %", np.linspace(10.0, 55.0, 46),
     "range:44.54:47.33"),
    ("eta_motor = 90 to 100 %", "motor_efficiency", "~46 %", np.linspace(0.9, 1.0, 11),
     "approx:46"),
    ("eta_inv = 90 to 100 %", "inverter_efficiency", "~46 %", np.linspace(0.9, 1.0, 11),
     "approx:46"),
)
FIGURE_SWEEPS: dict[str, tuple[str, str, list[float]]] = {
    "fig07_gradient": ("alpha [deg]", "gradient_deg", [-2.0, -1.0, 0.0, 1.0, 2.0]),
    "fig08_gradient_pm1": ("alpha [deg]", "gradient_deg", [-1.0, 0.0, 1.0]),
    "fig09_frontal_area": ("A [m^2]", "frontal_area_m2", [10.0, 20.0, 30.0, 40.0]),
    "fig10_mass": ("M [t]", "mass_t", [350.0, 380.0, 500.0, 760.0]),
    "fig11_v_max": ("V_max [m/s]", "v_max_mps", [10.0, 14.0, 18.0, 22.0]),
    "fig12_inverter_efficiency": ("eta_inv", "inverter_efficiency", [0.90, 0.95, 1.00]),
}
KEY_OF_VARIABLE = {"mass_t": "train.mass_t", "gradient_deg": "run.gradient_deg",
                   "frontal_area_m2": "train.frontal_area_m2", "v_max_mps": "run.v_max_mps",
                   "inverter_efficiency": "train.inverter_efficiency",
                   "motor_efficiency": "train.motor_efficiency"}
FIG_STEP_S = 0.05


@dataclass(frozen=True)
class PaperReproduction:
    """Everything ``essize paper`` shows and writes; ``circuit`` is the Fig. 6 comparison
    of eq. 24 with the Section IV circuit (:func:`circuit_comparison`), empty when the
    study has no supply."""

    study: Study
    table_iii: pd.DataFrame
    claims: pd.DataFrame
    figures: dict[str, pd.DataFrame] = field(repr=False)
    circuit: pd.DataFrame = field(default_factory=pd.DataFrame)

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form (``essize paper --json``)."""
        return {"table_iii": self.table_iii.to_dict(orient="records"),
                "claims": self.claims.to_dict(orient="records"),
                "circuit": [{k: _plain(v) for k, v in row.items()}
                            for row in self.circuit.to_dict(orient="records")],
                "figures": sorted(self.figures)}


def _plain(v: Any) -> Any:
    v = v.item() if hasattr(v, "item") else v
    return None if isinstance(v, float) and not np.isfinite(v) else v


def paper_study() -> Study:
    """The paper's Table II case (``configs/paper-case.yaml``)."""
    return load_study(default_study_path())


def _share(study: Study, convention: Convention, **arrays: Any) -> np.ndarray:
    return closed_form_sweep(study, convention, **arrays).regen_share_pct()


def _agrees(rule: str, lo: float, hi: float) -> bool:
    kind, *vals = rule.split(":")
    if kind == "approx":  # "~46 %": every value rounds to the published integer
        return bool(abs(lo - float(vals[0])) <= 0.5 and abs(hi - float(vals[0])) <= 0.5)
    return bool(abs(lo - float(vals[0])) <= 0.1 and abs(hi - float(vals[1])) <= 0.1)


_ETA_NOTE = ("unchanged in the paper convention only: multiplying by eta in motoring and "
             "braking cancels it; physically the share rises with eta (paper-notes 6)")
TABLE_III_NOTES = {
    "mass_t": ("mass cancels in the share in both conventions; the physical convention "
               "gives ~35.7 % because motoring divides by the efficiencies (paper-notes 6)"),
    "v_max_mps": ("Table III does not say how t_o..t_s change with V_max; with the Table II "
                  "times held fixed the share runs as shown (paper-notes 10)"),
    "motor_efficiency": _ETA_NOTE,
    "inverter_efficiency": _ETA_NOTE,
}


def table_iii(study: Study) -> pd.DataFrame:
    """Table III: regenerated share over each published parameter range, both conventions."""
    rows = []
    for label, key, published, values, rule in TABLE_III:
        shares = {c: _share(study, c, **{key: values}) for c in CONVENTIONS}
        paper_lo, paper_hi = float(shares["paper"][0]), float(shares["paper"][-1])
        ok = _agrees(rule, paper_lo, paper_hi)
        rows.append({
            "parameter": label, "key": key, "published": published,
            "paper_min_pct": float(shares["paper"].min()),
            "paper_max_pct": float(shares["paper"].max()),
            "paper_first_pct": paper_lo, "paper_last_pct": paper_hi,
            "physical_min_pct": float(shares["physical"].min()),
            "physical_max_pct": float(shares["physical"].max()),
            "physical_first_pct": float(shares["physical"][0]),
            "physical_last_pct": float(shares["physical"][-1]),
            "agrees": ok, "note": TABLE_III_NOTES[key],
        })
    return pd.DataFrame(rows)


@dataclass(frozen=True)
class _Claim:
    claim: str
    where: str
    published: str
    unit: str
    target: float | None
    rel_tol: float
    compute: Callable[[Study, Convention], float]
    note: Callable[[dict[str, float]], str]


def _braking_kwh(s: Study, c: Convention) -> float:
    return regen(s, c).phases["braking"].energy_kwh


def _peak(s: Study, c: Convention, phase: str) -> float:
    return regen(s, c).phases[phase].peak_power_kw


def _gradient_regen_change(s: Study, c: Convention) -> float:
    base = _braking_kwh(s, c)
    ups = [abs(_braking_kwh(study_with(s, {"run.gradient_deg": g}), c) / base - 1) * 100
           for g in (-1.0, 1.0)]
    return float(np.mean(ups))


def _gradient_peak_change(phase: str) -> Callable[[Study, Convention], float]:
    def f(s: Study, c: Convention) -> float:
        up = _peak(study_with(s, {"run.gradient_deg": 1.0}), c, phase)
        down = _peak(study_with(s, {"run.gradient_deg": -1.0}), c, phase)
        return abs(up - down) / 2 / 1e3
    return f


def _area_power_change(s: Study, c: Convention) -> float:
    """Coasting P_elec difference between A = 10 and 40 m^2 [MW] (Fig. 9 prose)."""
    p = [regen(study_with(s, {"train.frontal_area_m2": a}), c).phases["coasting"]
         .peak_power_kw for a in (10.0, 40.0)]
    return (p[1] - p[0]) / 1e3


def _area_energy_per_year(s: Study, c: Convention) -> float:
    """Yearly energy difference for A = 10 vs 40 m^2 at 50 cycles a day [kWh/yr] (Fig. 9)."""
    e = closed_form_sweep(s, c, frontal_area_m2=np.array([10.0, 40.0]))
    total = e.powering + e.coasting + e.braking
    return float(total[1] - total[0]) / J_PER_KWH * 50 * 365


def _claims() -> tuple[_Claim, ...]:
    phys = "matches the physical convention"
    return (
        _Claim("regenerated share, Table II case", "Table III", "~46", "%", 46.0, 0.011,
               lambda s, c: float(regen(s, c).regen_share_pct),
               lambda v: "the paper convention reproduces it; the physical convention "
               f"gives {v['physical']:.1f} % (efficiencies divide in motoring, paper-notes 6)"),
        _Claim("E_regen change for +/-1 deg of alpha", "Fig. 8 prose", "~15", "%", 15.0, 0.03,
               _gradient_regen_change, lambda v: "both conventions"),
        _Claim("peak P_elec change in acceleration, +/-1 deg", "Fig. 8 prose", "~1.5", "MW",
               1.5, 0.05, _gradient_peak_change("powering"),
               lambda v: f"{phys}; the paper's eq. 23 (multiplying by eta in motoring) gives "
               f"{v['paper']:.2f} MW (paper-notes 6)"),
        _Claim("peak P_elec change in braking, +/-1 deg", "Fig. 8 prose", "~1.5", "MW", 1.5,
               0.05, _gradient_peak_change("braking"),
               lambda v: f"M g sin(1 deg) V_max eta = {v['physical']:.2f} MW at the start of "
               "braking in both conventions; the prose's 1.5 MW holds for acceleration only"),
        _Claim("E_regen in braking (eq. 25)", "docs/paper-notes.md", "47.0 MJ = 13.06", "kWh",
               47.0e6 / J_PER_KWH, 0.002, lambda s, c: -_braking_kwh(s, c),
               lambda v: "eq. 25 with d for a (paper-notes 4)"),
        _Claim("peak regenerated power, start of braking",
               "docs/paper-notes.md", "6.16", "MW", 6.16,
               0.002, lambda s, c: -_peak(s, c, "braking") / 1e3, lambda v: ""),
        _Claim("P_elec difference for A = 10 to 40 m^2", "Fig. 9 prose", "~0.001", "MW",
               0.001, 0.5, _area_power_change,
               lambda v: "the published figure is ~50x too small: Delta(1/2 C_w A rho v^3) "
               "at 18 m/s is 54 kW mechanical (paper-notes 9); the conclusion (A matters "
               "little) holds"),
        _Claim("energy difference per year, A = 10 to 40 m^2, 50 cycles/day", "Fig. 9 prose",
               "~100", "kWh/yr", 100.0, 0.5, _area_energy_per_year,
               lambda v: "follows from the 50x error in the power difference (paper-notes 9); "
               "still small beside the ~23 kWh drawn per cycle"),
    )


def claims(study: Study) -> pd.DataFrame:
    """Each published claim beside essize's value in both conventions."""
    rows = []
    for cl in _claims():
        values = {c: float(cl.compute(study, c)) for c in CONVENTIONS}
        ok = {c: cl.target is None or abs(v - cl.target) <= cl.rel_tol * abs(cl.target)
              for c, v in values.items()}
        rows.append({"claim": cl.claim, "where": cl.where, "published": cl.published,
                     "paper": values["paper"], "physical": values["physical"],
                     "unit": cl.unit, "agrees_paper": ok["paper"],
                     "agrees_physical": ok["physical"], "agrees": ok["paper"] or ok["physical"],
                     "note": cl.note(values)})
    return pd.DataFrame(rows)


def _power_series(study: Study, label: str, key: str, values: Iterable[float]) -> pd.DataFrame:
    frames = []
    for value in values:
        variant = study_with(study, {KEY_OF_VARIABLE[key]: value})
        run = require_run(variant)
        by = {c: time_series(variant.train, variant.environment, run, c, FIG_STEP_S)
              for c in CONVENTIONS}
        frame = by["paper"][["t_s", "phase", "v_mps"]].copy()
        frame.insert(0, "value", value)
        frame.insert(0, "parameter", label)
        frame["p_elec_kw_paper"] = by["paper"]["p_elec_kw"]
        frame["p_elec_kw_physical"] = by["physical"]["p_elec_kw"]
        frames.append(frame)
    return pd.concat(frames, ignore_index=True)


def fig06_data(study: Study) -> pd.DataFrame:
    """Fig. 6: P_elec(t) from eq. 24 against the numerical model, both conventions."""
    run = require_run(study)
    tr, env = study.train, study.environment
    by = {c: time_series(tr, env, run, c, FIG_STEP_S) for c in CONVENTIONS}
    frame = by["paper"][["t_s", "phase", "v_mps"]].copy()
    k1 = float(dyn.constant_resistance(tr.mass_kg, tr.rolling_resistance, run.gradient_rad,
                                       env.gravity_mps2))
    k_ae = float(dyn.aero_coefficient(tr.drag_coefficient, tr.frontal_area_m2,
                                      env.air_density_kgpm3))
    p24 = eq24_electrical_power(frame["t_s"].to_numpy(), k1, k_ae, tr.mass_kg, run.v_max_mps,
                                run.t_o_s, run.t_c_s, run.t_d_s, run.t_s_s,
                                tr.inverter_efficiency, tr.motor_efficiency,
                                tr.gearbox_efficiency, phase=frame["phase"].to_numpy())
    frame["p_elec_kw_eq24"] = p24 / 1e3
    frame["p_elec_kw_paper"] = by["paper"]["p_elec_kw"]
    frame["p_elec_kw_physical"] = by["physical"]["p_elec_kw"]
    return frame


def fig13_data(study: Study) -> pd.DataFrame:
    """Fig. 13: E_regen over deceleration time (t_s - t_d) and V_max (t_d held)."""
    run = require_run(study)
    decel = np.linspace(5.0, 30.0, 26)
    v_max = np.array([10.0, 14.0, 18.0, 22.0, 26.0])
    dd, vv = np.meshgrid(decel, v_max, indexing="ij")
    out = {"decel_time_s": dd.ravel(), "v_max_mps": vv.ravel()}
    for c in CONVENTIONS:
        e = closed_form_sweep(study, c, v_max_mps=vv, t_s_s=run.t_d_s + dd)
        out[f"e_regen_kwh_{c}"] = (-e.braking / J_PER_KWH).ravel()
    return pd.DataFrame(out)


def fig06_circuit_data(study: Study) -> pd.DataFrame:
    """Fig. 6 on the Section IV circuit: the single train's run simulated on the Table I
    network (two substations, the rails' resistance following the train, the chopper),
    per step: eq. 24's P_elec (paper convention) at the middle of the step, what the train
    asks (the study's convention), its pantograph power, voltage, braking-resistor and
    curtailed power, and both substations' currents."""
    from essize.profiles import profile

    prof = profile(study)
    run = prof.runs["run"]
    res = run.result
    tr, env, r = study.train, study.environment, require_run(study)
    t_mid = run.t_s + 0.5 * run.dt_s
    k1 = float(dyn.constant_resistance(tr.mass_kg, tr.rolling_resistance, r.gradient_rad,
                                       env.gravity_mps2))
    k_ae = float(dyn.aero_coefficient(tr.drag_coefficient, tr.frontal_area_m2,
                                      env.air_density_kgpm3))
    p24 = eq24_electrical_power(t_mid, k1, k_ae, tr.mass_kg, r.v_max_mps, r.t_o_s, r.t_c_s,
                                r.t_d_s, r.t_s_s, tr.inverter_efficiency,
                                tr.motor_efficiency, tr.gearbox_efficiency)
    phase = np.select([t_mid <= r.t_o_s, t_mid <= r.t_c_s, t_mid <= r.t_d_s],
                      ["standing", "powering", "coasting"], "braking")
    frame = pd.DataFrame({"t_s": run.t_s, "phase": phase, "km": run.km[:, 0],
                          "p_elec_kw_eq24": p24 / 1e3,
                          "p_demand_kw": res.p_demand_w[:, 0] / 1e3,
                          "p_pantograph_kw": res.p_train_w[:, 0] / 1e3,
                          "v_train_v": res.v_train_v[:, 0],
                          "p_resistor_kw": res.p_resistor_w[:, 0] / 1e3,
                          "p_curtailed_kw": res.p_curtailed_w[:, 0] / 1e3})
    for k, name in enumerate(run.model.names):
        frame[f"i_{name}_a"] = res.i_sub_a[:, k]
    frame.attrs["dt_s"] = run.dt_s
    frame.attrs["u0_v"] = float(np.max(run.model.u0_v))
    frame.attrs["u_full_v"] = run.model.u_full_v
    frame.attrs["u_regen_max_v"] = run.model.u_regen_max_v
    frame.attrs["convention"] = r.convention
    return frame


CIRCUIT_RTOL = 0.02   # eq. 24 and the circuit agree when within 2 % (a figure read by eye)


def circuit_comparison(series: pd.DataFrame) -> pd.DataFrame:
    """Fig. 6's claim, "P_elec from (24) matches P_elec from the simulation", checked on
    the circuit per phase: energy and peak of eq. 24 against the pantograph, with the
    circuit's own figures (lowest voltage, substation currents, chopper energy), each
    marked agrees / DIFFERS with the reason."""
    dt = series.attrs["dt_s"]
    u0, u_full = series.attrs["u0_v"], series.attrs["u_full_v"]
    u_max, conv = series.attrs["u_regen_max_v"], series.attrs["convention"]
    rows = []
    for phase in ("powering", "coasting", "braking"):
        b = series[series["phase"] == phase]
        e24 = float(b["p_elec_kw_eq24"].sum()) * dt / 3600
        e_ask = float(b["p_demand_kw"].sum()) * dt / 3600
        e_pan = float(b["p_pantograph_kw"].sum()) * dt / 3600
        burnt = float(b["p_resistor_kw"].sum()) * dt / 3600
        cut = float(b["p_curtailed_kw"].sum()) * dt / 3600
        why = []
        if abs(e_ask - e24) > CIRCUIT_RTOL * abs(e24):
            why.append(f"the train asks {e_ask:.3g} kWh in the {conv} convention, eq. 24 "
                       f"multiplies by the efficiencies in motoring too (paper-notes 6)")
        if cut > 1e-6:
            why.append(f"{cut:.3g} kWh curtailed: the train voltage fell to "
                       f"{float(b['v_train_v'].min()):.1f} V, below the {u_full:g} V of full "
                       f"power (EN 50163 U_min1)")
        if burnt > 1e-6:
            why.append(f"{burnt:.3g} kWh burnt on board: the chopper's V_ref = {u_max:g} V "
                       f"is below the substations' no-load {u0:.1f} V, so a lone braking "
                       f"train cannot return energy to diode substations (paper-notes 11)")
        ok = abs(e_pan - e24) <= CIRCUIT_RTOL * abs(e24)
        rows.append({"quantity": f"{phase}: energy at the pantograph", "unit": "kWh",
                     "eq24": e24, "circuit": e_pan, "agrees": ok,
                     "note": "; ".join(why) if not ok else ""})
        i = int(np.argmax(np.abs(b["p_elec_kw_eq24"].to_numpy())))
        p24, p_pan = float(b["p_elec_kw_eq24"].iloc[i]), float(b["p_pantograph_kw"].iloc[i])
        ok = abs(p_pan - p24) <= CIRCUIT_RTOL * abs(p24)
        rows.append({"quantity": f"{phase}: P_elec at eq. 24's peak (t = "
                     f"{float(b['t_s'].iloc[i]):.2f} s)", "unit": "kW", "eq24": p24,
                     "circuit": p_pan, "agrees": ok,
                     "note": "" if ok else "as for the energy above"})
    v = series["v_train_v"]
    subs = [c for c in series.columns if c.startswith("i_") and c.endswith("_a")]
    extra = [("lowest train voltage", "V", float(v.min()),
              f"EN 50163 U_min1 {u_full:g} V"),
             ("highest train voltage", "V", float(v.max()),
              f"substations' no-load {u0:.1f} V")]
    extra += [(f"peak current {c[2:-2]}", "A", float(series[c].max()), "")
              for c in subs]
    extra.append(("energy burnt in the braking resistor", "kWh",
                  float(series["p_resistor_kw"].sum()) * dt / 3600, ""))
    for quantity, unit, value, note in extra:
        rows.append({"quantity": quantity, "unit": unit, "eq24": np.nan, "circuit": value,
                     "agrees": None, "note": note})
    return pd.DataFrame(rows)


def figure_data(study: Study) -> dict[str, pd.DataFrame]:
    """The data behind Figs. 6-13, one tidy table per figure (and Fig. 6 on the Section
    IV circuit, where the study has a line and a supply)."""
    figs = {"fig06_eq24_vs_model": fig06_data(study)}
    if study.supply is not None and study.line is not None:
        figs["fig06_circuit"] = fig06_circuit_data(study)
    for name, (label, key, values) in FIGURE_SWEEPS.items():
        figs[name] = _power_series(study, label, key, values)
    figs["fig13_decel_time_v_max"] = fig13_data(study)
    return figs


def reproduce(study: Study | None = None) -> PaperReproduction:
    """Table III, claims, figure data and the circuit comparison for the paper case (or a
    variant of it)."""
    study = study or paper_study()
    figs = figure_data(study)
    circuit = (circuit_comparison(figs["fig06_circuit"]) if "fig06_circuit" in figs
               else pd.DataFrame())
    return PaperReproduction(study, table_iii(study), claims(study), figs, circuit)


def write_outputs(rep: PaperReproduction, out_dir: str | Path) -> list[Path]:
    """Write table_iii.csv, claims.csv, one CSV and one PNG per figure into ``out_dir``.

    Everything is written to a temporary folder first and moved in only when complete.
    """
    from essize.plots import plot_paper_figure

    out_dir = Path(out_dir)
    names: list[str] = []
    with atomic_dir(out_dir) as tmp:
        rep.table_iii.to_csv(tmp / "table_iii.csv", index=False)
        rep.claims.to_csv(tmp / "claims.csv", index=False)
        names += ["table_iii.csv", "claims.csv"]
        if not rep.circuit.empty:
            rep.circuit.to_csv(tmp / "circuit.csv", index=False)
            names.append("circuit.csv")
        for name, frame in rep.figures.items():
            frame.to_csv(tmp / f"{name}.csv", index=False, float_format="%.6g")
            plot_paper_figure(name, frame, tmp / f"{name}.png")
            names += [f"{name}.csv", f"{name}.png"]
    return [out_dir / n for n in names]
