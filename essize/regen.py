"""Regenerative energy on the paper's trapezoidal run: speed profile, power time series,
phase energies by numerical integration and in closed form (paper eq. 17-25).

Phases: ``powering`` (t_o..t_c, constant acceleration a), ``coasting`` (t_c..t_d, constant
speed V_max; the paper's "coasting" holds speed, so it may need traction or braking) and
``braking`` (t_d..t_s, constant deceleration d). Energies are signed at the pantograph:
positive drawn from the supply, negative returned to it.

Two conventions (paper-notes 6):

``physical`` (default)
    motoring draws P_wheel / (eta_G eta_motor eta_inv), braking returns
    P_wheel eta_G eta_motor eta_inv, decided instant by instant by the sign of the wheel power.
``paper``
    eq. 23-25 as published: eta_inv eta_motor (1 + C_G) in powering and coasting,
    eta_inv eta_motor (1 - C_G) in braking, with the corrections of paper-notes 3-5.

The paper: docs/reference-paper.md. "paper-notes N" is item N of docs/paper-notes.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike

from essize import dynamics as dyn
from essize import effort
from essize.config import Convention, Environment, Run, Study, Train
from essize.errors import MISSING as MISSING_VALUE
from essize.errors import ConfigError, ModelError, Problem

PHASES: tuple[str, ...] = ("powering", "coasting", "braking")
J_PER_KWH = 3.6e6


# --------------------------------------------------------------------------------------
# Speed profile (eq. 17-19)


@dataclass(frozen=True)
class TrapezoidProfile:
    """The paper's speed profile (eq. 17-19): times [s] and cruising speed [m/s]."""

    t_o: float
    t_c: float
    t_d: float
    t_s: float
    v_max: float

    @classmethod
    def from_run(cls, run: Run) -> TrapezoidProfile:
        """Profile of a validated :class:`~essize.config.Run`."""
        return cls(run.t_o_s, run.t_c_s, run.t_d_s, run.t_s_s, run.v_max_mps)

    @property
    def a(self) -> float:
        """Acceleration a = V_max / (t_c - t_o) [m/s^2] (eq. 17)."""
        return self.v_max / (self.t_c - self.t_o)

    @property
    def d(self) -> float:
        """Deceleration d = V_max / (t_d - t_s) [m/s^2] (eq. 18); negative, as printed
        (paper-notes 3), so that v = d (t - t_s) >= 0 in braking."""
        return self.v_max / (self.t_d - self.t_s)

    def bounds(self, phase: str) -> tuple[float, float]:
        """Start and end time of a phase [s]."""
        return {"powering": (self.t_o, self.t_c), "coasting": (self.t_c, self.t_d),
                "braking": (self.t_d, self.t_s)}[phase]

    def acceleration(self, phase: str) -> float:
        """dv/dt in a phase [m/s^2]: a, 0 or d."""
        return {"powering": self.a, "coasting": 0.0, "braking": self.d}[phase]

    def speed(self, t: ArrayLike) -> np.ndarray:
        """v(t) [m/s] (eq. 19), zero before t_o and after t_s."""
        t = np.asarray(t, dtype=float)
        return np.select(
            [t <= self.t_o, t <= self.t_c, t <= self.t_d, t <= self.t_s],
            [0.0, self.a * (t - self.t_o), self.v_max, self.d * (t - self.t_s)], 0.0)

    def distance(self, phase: str | None = None) -> float:
        """Distance run in a phase, or in the whole run [m]."""
        if phase is None:
            return sum(self.distance(p) for p in PHASES)
        t0, t1 = self.bounds(phase)
        return self.v_max * (t1 - t0) * (1.0 if phase == "coasting" else 0.5)


# --------------------------------------------------------------------------------------
# Time series and numerical integration


def _check_convention(convention: str) -> Convention:
    if convention not in ("physical", "paper"):
        raise ConfigError([Problem("convention", convention, "expected 'physical' or 'paper'")])
    return convention  # type: ignore[return-value]


def time_series(train: Train, env: Environment, run: Run,
                convention: Convention | None = None, time_step_s: float | None = None
                ) -> pd.DataFrame:
    """Sampled run: one block of samples per phase, both phase ends included.

    At a phase boundary the acceleration (and so the power) jumps; the boundary time then
    appears twice, once per phase, so that each phase integrates exactly over its interval.

    Columns: ``t_s`` [s], ``phase``, ``v_mps`` [m/s], ``a_mps2`` [m/s^2], ``force_n``
    (tractive force at the wheels, eq. 2) [N], ``p_mech_kw`` (F_trac v) [kW],
    ``p_friction_kw`` (braking taken by friction, above the electric-brake limit) [kW],
    ``p_elec_kw`` (at the pantograph, auxiliaries included, eq. 23) [kW].
    """
    convention = _check_convention(convention or run.convention)
    prof = TrapezoidProfile.from_run(run)
    dt = time_step_s or run.time_step_s
    blocks = []
    for phase in PHASES:
        t0, t1 = prof.bounds(phase)
        if t1 <= t0:
            continue
        n = max(2, math.ceil((t1 - t0) / dt) + 1)
        t = np.linspace(t0, t1, n)
        blocks.append(pd.DataFrame({"t_s": t, "phase": phase,
                                    "a_mps2": prof.acceleration(phase)}))
    df = pd.concat(blocks, ignore_index=True)
    t = df["t_s"].to_numpy()
    v = np.select([df["phase"] == "powering", df["phase"] == "coasting"],
                  [prof.a * (t - prof.t_o), np.full_like(t, prof.v_max)],
                  prof.d * (t - prof.t_s))
    df.insert(2, "v_mps", np.maximum(v, 0.0))
    p_wheel, p_electric_brake, force = _wheel_power(train, env, run, df["v_mps"].to_numpy(),
                                                    df["a_mps2"].to_numpy())
    p_elec = dyn.electrical_power(p_electric_brake, train.gearbox_efficiency,
                                  train.motor_efficiency, train.inverter_efficiency,
                                  convention, motoring=(df["phase"] != "braking").to_numpy())
    df["force_n"] = force
    df["p_mech_kw"] = p_wheel / 1e3
    df["p_friction_kw"] = (p_wheel - p_electric_brake) / 1e3
    df["p_elec_kw"] = (p_elec + train.auxiliary_power_w) / 1e3
    return df


def run_state(study: Study, t_s: ArrayLike, convention: Convention | None = None
              ) -> dict[str, np.ndarray]:
    """The train of the study's run at times ``t_s`` [s] (eq. 17-19, 1-2, 23): phase
    name, speed ``v_mps`` [m/s], distance from the start ``x_m`` [m] (the integral of eq.
    19: a (t - t_o)^2 / 2 powering, then V_max (t - t_c) coasting, then V_max tau +
    d tau^2 / 2 braking with tau = t - t_d), wheel power ``p_mech_w`` [W], friction-brake
    power ``p_friction_w`` [W] and pantograph power ``p_elec_w`` [W] (auxiliaries
    included). At a phase boundary the left-hand phase applies; standing (before t_o,
    after t_s) the train draws its auxiliaries only."""
    run = require_run(study)
    convention = _check_convention(convention or run.convention)
    prof = TrapezoidProfile.from_run(run)
    t = np.asarray(t_s, dtype=float)
    phase = np.select([t <= prof.t_o, t <= prof.t_c, t <= prof.t_d, t <= prof.t_s],
                      ["standing", "powering", "coasting", "braking"], "standing")
    accel = np.select([phase == "powering", phase == "braking"], [prof.a, prof.d], 0.0)
    v = prof.speed(t)
    d_pow, d_coast = prof.distance("powering"), prof.distance("coasting")
    tau_c, tau_b = t - prof.t_c, t - prof.t_d
    x = np.select([t <= prof.t_o, t <= prof.t_c, t <= prof.t_d, t <= prof.t_s],
                  [0.0, 0.5 * prof.a * (t - prof.t_o) ** 2, d_pow + prof.v_max * tau_c,
                   d_pow + d_coast + prof.v_max * tau_b + 0.5 * prof.d * tau_b**2],
                  prof.distance())
    train = study.train
    p_wheel, p_eb, _ = _wheel_power(train, study.environment, run, v, accel)
    moving = phase != "standing"
    p_wheel, p_eb = np.where(moving, p_wheel, 0.0), np.where(moving, p_eb, 0.0)
    p_elec = dyn.electrical_power(p_eb, train.gearbox_efficiency, train.motor_efficiency,
                                  train.inverter_efficiency, convention,
                                  motoring=phase != "braking")
    return {"phase": phase, "v_mps": v, "x_m": x, "p_mech_w": p_wheel,
            "p_friction_w": p_wheel - p_eb, "p_elec_w": p_elec + train.auxiliary_power_w}


def _wheel_power(train: Train, env: Environment, run: Run, v: np.ndarray,
                 accel: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Wheel power [W], the part of it the electric brake takes [W], and F_trac [N]
    (eq. 1-2 with the train's resistance model and its load)."""
    mass = train.loaded_mass_kg(run.load_factor)
    k1, b, k_ae = dyn.resistance_coefficients(train, mass, run.gradient_rad,
                                              env.air_density_kgpm3, env.gravity_mps2)
    f_res = k1 + b * v + k_ae * v**2
    force = f_res + train.inertial_mass_kg(run.load_factor) * accel        # eq. 2
    p_wheel = dyn.wheel_power(force, v)
    p_eb = dyn.electric_brake_power(p_wheel, v, effort.electric_brake_force_n(train, v))
    return p_wheel, p_eb, force


def integrate_phases(series: pd.DataFrame, column: str = "p_elec_kw") -> dict[str, float]:
    """Trapezoidal integral of a power column [kW] over each phase -> energy [kWh]."""
    out = dict.fromkeys(PHASES, 0.0)
    for phase, block in series.groupby("phase", sort=False):
        out[str(phase)] = float(np.trapezoid(block[column].to_numpy(),
                                             block["t_s"].to_numpy())) / 3600.0
    return out


def peak_powers(series: pd.DataFrame, column: str = "p_elec_kw") -> dict[str, float]:
    """Largest-magnitude power in each phase, with its sign [kW]."""
    out = dict.fromkeys(PHASES, 0.0)
    for phase, block in series.groupby("phase", sort=False):
        p = block[column].to_numpy()
        out[str(phase)] = float(p[np.argmax(np.abs(p))])
    return out


# --------------------------------------------------------------------------------------
# Closed forms (eq. 22, 25), vectorised


@dataclass(frozen=True)
class PhaseEnergies:
    """Signed phase energies at the pantograph [J] (arrays broadcast over the inputs)."""

    powering: np.ndarray
    coasting: np.ndarray
    braking: np.ndarray

    def as_dict(self) -> dict[str, np.ndarray]:
        return {p: getattr(self, p) for p in PHASES}

    def regen_share_pct(self) -> np.ndarray:
        """Regenerated share [%] (Table III): returned braking energy over the sum of the
        magnitudes of the three phase energies. Braking that draws net energy (steep uphill)
        regenerates 0 %."""
        total = np.abs(self.powering) + np.abs(self.coasting) + np.abs(self.braking)
        return 100.0 * np.maximum(-self.braking, 0.0) / total


def _ramp_integrals(c0: np.ndarray, b: np.ndarray, k_ae: np.ndarray, v_max: np.ndarray,
                    accel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positive and negative parts [J] of the integral of P(t) = (c0 + B v + K_ae v^2) v over
    a ramp between 0 and V_max at constant |dv/dt| = |accel|.

    With v linear in t, dt = dv / |accel| and the integral is
    G(v) = c0 v^2 / 2 + B v^3 / 3 + K_ae v^4 / 4 (the antiderivative behind eq. 22 and 25;
    B = 0 for the paper's resistance). P changes sign where c0 + B v + K_ae v^2 = 0, at the
    positive root v* when c0 < 0; the two parts are split there (needed by the physical
    convention, which applies the efficiency instant by instant).
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        root = np.where(k_ae > 0,
                        (-b + np.sqrt(b**2 - 4 * k_ae * np.minimum(c0, 0.0))) / (2 * k_ae),
                        np.where(b > 0, -c0 / b, np.inf))
    v_star = np.where(c0 < 0, root, 0.0)
    v_split = np.clip(v_star, 0.0, v_max)

    def g(v: np.ndarray) -> np.ndarray:
        return c0 * v**2 / 2 + b * v**3 / 3 + k_ae * v**4 / 4

    negative = (g(v_split) - g(np.zeros_like(v_split))) / np.abs(accel)
    positive = (g(v_max) - g(v_split)) / np.abs(accel)
    return positive, negative


def phase_energies_closed(*, mass_kg: ArrayLike, alpha_rad: ArrayLike, v_max_mps: ArrayLike,
                          t_o_s: ArrayLike, t_c_s: ArrayLike, t_d_s: ArrayLike,
                          t_s_s: ArrayLike, eta_g: ArrayLike, eta_motor: ArrayLike,
                          eta_inv: ArrayLike, f_r: ArrayLike = 0.0, c_w: ArrayLike = 0.0,
                          area_m2: ArrayLike = 0.0, davis_a_n: ArrayLike | None = None,
                          davis_b_n_per_mps: ArrayLike = 0.0,
                          davis_c_n_per_mps2: ArrayLike = 0.0, rho_kgpm3: ArrayLike = 1.225,
                          g_mps2: ArrayLike = 9.81, rotating_mass_factor: ArrayLike = 1.0,
                          inertial_mass_kg: ArrayLike | None = None,
                          auxiliary_power_w: ArrayLike = 0.0,
                          convention: Convention = "physical") -> PhaseEnergies:
    """Closed-form phase energies [J] on the trapezoid profile (generalises eq. 22 and 25).

    All arguments broadcast (SI units: kg, rad, m/s, s, -, m^2, N, N/(m/s), N/(m/s)^2,
    kg/m^3, m/s^2, W). Resistance is the paper's (f_r, c_w, area_m2; eq. 1) unless
    ``davis_a_n`` is given (Davis A + B v + C v^2 plus the gradient force). The inertial mass
    is ``inertial_mass_kg`` if given, else ``rotating_mass_factor * mass_kg``. With
    ``convention="paper"``, paper resistance, lambda = 1 and no auxiliaries this is eq. 25
    exactly (braking with the corrections of paper-notes 3-4, signed negative when returned).
    No electric-brake limit is modelled here (use :func:`time_series`).

    Per phase, with c0 = K_1 + lambda M dv/dt and K_1, K_ae of eq. 11-12:
    powering and braking integrate (c0 v + B v^2 + K_ae v^3) over v, dt = dv / |dv/dt|;
    coasting is (K_1 V_max + B V_max^2 + K_ae V_max^3)(t_d - t_c) (eq. 25, second line).
    """
    m = np.asarray(mass_kg, dtype=float)
    v = np.asarray(v_max_mps, dtype=float)
    grade = dyn.gradient_force(m, alpha_rad, g_mps2)
    if davis_a_n is None:
        k1 = dyn.constant_resistance(m, f_r, alpha_rad, g_mps2)
        b = np.zeros_like(k1)
        k_ae = dyn.aero_coefficient(c_w, area_m2, rho_kgpm3) * np.ones_like(k1)
    else:
        k1 = np.asarray(davis_a_n) + grade
        b = np.asarray(davis_b_n_per_mps) * np.ones_like(k1)
        k_ae = np.asarray(davis_c_n_per_mps2) * np.ones_like(k1)
    lam_m = (np.asarray(rotating_mass_factor) * m if inertial_mass_kg is None
             else np.asarray(inertial_mass_kg, dtype=float))
    a = v / (np.asarray(t_c_s) - np.asarray(t_o_s))            # eq. 17
    d = v / (np.asarray(t_d_s) - np.asarray(t_s_s))            # eq. 18 (negative)
    t_coast = np.asarray(t_d_s) - np.asarray(t_c_s)
    pos_p, neg_p = _ramp_integrals(k1 + lam_m * a, b, k_ae, v, a)
    pos_b, neg_b = _ramp_integrals(k1 + lam_m * d, b, k_ae, v, d)
    p_coast = (k1 + b * v + k_ae * v**2) * v * t_coast
    pos_c, neg_c = np.maximum(p_coast, 0.0), np.minimum(p_coast, 0.0)
    aux = np.asarray(auxiliary_power_w, dtype=float)
    durations = (np.asarray(t_c_s) - np.asarray(t_o_s), t_coast,
                 np.asarray(t_s_s) - np.asarray(t_d_s))
    eta_g = np.asarray(eta_g, dtype=float)
    if convention == "paper":
        eta_e = np.asarray(eta_inv) * np.asarray(eta_motor)
        c_g = 1.0 - eta_g                                       # eq. 15
        factors = (eta_e * (1 + c_g), eta_e * (1 + c_g), eta_e * (1 - c_g))
        parts = [f * (pos + neg) for f, pos, neg in
                 zip(factors, (pos_p, pos_c, pos_b), (neg_p, neg_c, neg_b), strict=True)]
    else:
        eta = eta_g * np.asarray(eta_motor) * np.asarray(eta_inv)
        parts = [pos / eta + neg * eta for pos, neg in
                 zip((pos_p, pos_c, pos_b), (neg_p, neg_c, neg_b), strict=True)]
    return PhaseEnergies(*(part + aux * dur for part, dur in zip(parts, durations, strict=True)))


def _resistance_kwargs(train: Train) -> dict[str, Any]:
    if train.uses_davis:
        return {"davis_a_n": train.davis_a_n, "davis_b_n_per_mps": train.davis_b_n_per_mps,
                "davis_c_n_per_mps2": train.davis_c_n_per_mps2}
    return {"f_r": train.rolling_resistance, "c_w": train.drag_coefficient,
            "area_m2": train.frontal_area_m2}


def eq25_phase_energies(K1: ArrayLike, K_ae: ArrayLike, M: ArrayLike, V_max: ArrayLike,
                        t_o: ArrayLike, t_c: ArrayLike, t_d: ArrayLike, t_s: ArrayLike,
                        eta_inv: ArrayLike, eta_motor: ArrayLike, eta_G: ArrayLike
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eq. 25 exactly as published, in J, with a = eq. 17 and d = eq. 18 (d < 0).

    K1 [N], K_ae [N s^2/m^2], M [kg], V_max [m/s], times [s], efficiencies [-].
    Returns (E_powering, E_coasting, E_braking) as printed: the braking line evaluates, with
    d < 0, to the *magnitude* of the returned energy (positive); see :func:`eq22_regen_energy`
    for the signed form.
    """
    a = np.asarray(V_max) / (np.asarray(t_c) - np.asarray(t_o))
    d = np.asarray(V_max) / (np.asarray(t_d) - np.asarray(t_s))
    eta = np.asarray(eta_inv) * np.asarray(eta_motor)
    c_g = 1 - np.asarray(eta_G)
    k1 = np.asarray(K1)
    m = np.asarray(M)
    e_p = eta * (1 + c_g) * ((k1 * a + m * a**2) / 2 * (np.asarray(t_c) - t_o) ** 2
                             + K_ae * a**3 / 4 * (np.asarray(t_c) - t_o) ** 4)
    e_c = eta * (1 + c_g) * (k1 * V_max + K_ae * np.asarray(V_max) ** 3) * (np.asarray(t_d) - t_c)
    e_b = eta * (1 - c_g) * ((k1 * d + m * d**2) / 2 * (np.asarray(t_d) - t_s) ** 2
                             + K_ae * d**3 / 4 * (np.asarray(t_d) - t_s) ** 4)
    return e_p, e_c, e_b


def eq22_regen_energy(K1: ArrayLike, K_ae: ArrayLike, M: ArrayLike, V_max: ArrayLike,
                      t_d: ArrayLike, t_s: ArrayLike, eta_inv: ArrayLike, eta_motor: ArrayLike,
                      eta_G: ArrayLike) -> np.ndarray:
    """Eq. 22 with the printed ``a`` corrected to ``d`` (paper-notes 4), in J, signed:
    E_regen = -eta_inv eta_motor (1 - C_G) [K1 d T_b^2 / 2 + K_ae d^3 T_b^4 / 4 + M V^2 / 2]
    with T_b = t_s - t_d and d < 0, i.e. minus eta (1 - C_G)
    [M V^2 / 2 - K1 |d| T_b^2 / 2 - K_ae |d|^3 T_b^4 / 4]: negative when energy is returned.
    """
    d = np.asarray(V_max) / (np.asarray(t_d) - np.asarray(t_s))
    t_b = np.asarray(t_s) - np.asarray(t_d)
    eta = np.asarray(eta_inv) * np.asarray(eta_motor) * np.asarray(eta_G)
    return -eta * (np.asarray(K1) * d / 2 * t_b**2 + np.asarray(K_ae) * d**3 / 4 * t_b**4
                   + np.asarray(M) / 2 * np.asarray(V_max) ** 2)


def closed_form(train: Train, env: Environment, run: Run,
                convention: Convention | None = None) -> PhaseEnergies:
    """:func:`phase_energies_closed` for one study's train, environment and run."""
    if train.has_brake_limit:
        raise ModelError("the closed forms (eq. 22, 25) have no electric-brake limit; "
                         "use the numerical time series")
    return phase_energies_closed(
        mass_kg=train.loaded_mass_kg(run.load_factor), alpha_rad=run.gradient_rad,
        v_max_mps=run.v_max_mps, t_o_s=run.t_o_s, t_c_s=run.t_c_s, t_d_s=run.t_d_s,
        t_s_s=run.t_s_s, eta_g=train.gearbox_efficiency, eta_motor=train.motor_efficiency,
        eta_inv=train.inverter_efficiency, rho_kgpm3=env.air_density_kgpm3,
        g_mps2=env.gravity_mps2, inertial_mass_kg=train.inertial_mass_kg(run.load_factor),
        auxiliary_power_w=train.auxiliary_power_w,
        convention=_check_convention(convention or run.convention), **_resistance_kwargs(train))


# --------------------------------------------------------------------------------------
# One study -> result


@dataclass(frozen=True)
class PhaseResult:
    """One phase of a run: signed energy [kWh], signed peak power [kW], duration [s],
    distance [m]."""

    energy_kwh: float
    peak_power_kw: float
    duration_s: float
    distance_m: float


@dataclass(frozen=True)
class RegenResult:
    """Regenerative-energy result of one run.

    ``phases`` come from the numerical time series (the general model, brake limits
    included); ``closed_form_kwh`` from eq. 22/25 generalised (None when an electric-brake
    limit makes them inapplicable). ``regenerated_kwh`` is all energy returned at the
    pantograph over the run (any phase), ``friction_kwh`` the braking energy taken by
    friction brakes (> 0).
    """

    convention: Convention
    phases: dict[str, PhaseResult]
    regen_share_pct: float
    regenerated_kwh: float
    drawn_kwh: float
    friction_kwh: float
    distance_m: float
    closed_form_kwh: dict[str, float] | None
    series: pd.DataFrame = field(repr=False, compare=False)

    @property
    def closed_form_rel_diff(self) -> float | None:
        """Largest relative difference, numeric vs closed form, over the phases [-]."""
        if self.closed_form_kwh is None:
            return None
        scale = max(abs(p.energy_kwh) for p in self.phases.values()) or 1.0
        return max(abs(self.phases[k].energy_kwh - v) / max(abs(v), 1e-12 * scale)
                   for k, v in self.closed_form_kwh.items() if abs(v) > 1e-9 * scale)

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form (the ``--json`` output of ``essize regen``)."""
        return {
            "convention": self.convention,
            "phases": {k: {"energy_kwh": p.energy_kwh, "peak_power_kw": p.peak_power_kw,
                           "duration_s": p.duration_s, "distance_m": p.distance_m}
                       for k, p in self.phases.items()},
            "regen_share_pct": self.regen_share_pct,
            "regenerated_kwh": self.regenerated_kwh,
            "drawn_kwh": self.drawn_kwh,
            "friction_kwh": self.friction_kwh,
            "distance_m": self.distance_m,
            "closed_form": None if self.closed_form_kwh is None else {
                "energy_kwh": self.closed_form_kwh,
                "max_rel_diff": self.closed_form_rel_diff},
        }


def require_run(study: Study) -> Run:
    """The study's ``run:`` block, or a ConfigError saying it is needed."""
    if study.run is None:
        raise ConfigError([Problem("run", MISSING_VALUE, "a run: block (gradient, v_max_mps, "
                                   "t_o_s, t_c_s, t_d_s, t_s_s) is needed for this command")])
    return study.run


def regen(study: Study, convention: Convention | None = None,
          time_step_s: float | None = None) -> RegenResult:
    """Regenerative energy of the study's run, numerically and (where valid) in closed form.

    convention : ``physical`` or ``paper``; default the study's ``run.convention``.
    time_step_s : sampling step [s]; default the study's ``run.time_step_s``.
    """
    run = require_run(study)
    convention = _check_convention(convention or run.convention)
    # overflow and NaN are found by _check_finite (a ModelError), not warned of line by line
    with np.errstate(over="ignore", invalid="ignore"):
        result = _regen(study, run, convention, time_step_s)
    _check_finite(result)
    return result


def _regen(study: Study, run: Run, convention: Convention, time_step_s: float | None
           ) -> RegenResult:
    series = time_series(study.train, study.environment, run, convention, time_step_s)
    energies = integrate_phases(series)
    peaks = peak_powers(series)
    prof = TrapezoidProfile.from_run(run)
    phases = {p: PhaseResult(energies[p], peaks[p], prof.bounds(p)[1] - prof.bounds(p)[0],
                             prof.distance(p)) for p in PHASES}
    e = PhaseEnergies(*(np.asarray(energies[p]) for p in PHASES))
    by_phase = series.groupby("phase", sort=False)
    regenerated = -sum(float(np.trapezoid(np.minimum(b["p_elec_kw"].to_numpy(), 0.0),
                                          b["t_s"].to_numpy())) for _, b in by_phase) / 3600
    drawn = sum(float(np.trapezoid(np.maximum(b["p_elec_kw"].to_numpy(), 0.0),
                                   b["t_s"].to_numpy())) for _, b in by_phase) / 3600
    friction = -sum(integrate_phases(series, "p_friction_kw").values()) + 0.0
    closed = None
    if not study.train.has_brake_limit:
        cf = closed_form(study.train, study.environment, run, convention)
        closed = {k: float(v) / J_PER_KWH for k, v in cf.as_dict().items()}
    return RegenResult(convention, phases, float(e.regen_share_pct()), regenerated, drawn,
                       friction, prof.distance(), closed, series)


def _check_finite(result: RegenResult) -> None:
    """ModelError if the run's figures are not finite (inputs such as train.mass_t = 1e308,
    run.v_max_mps = 1e200 or train.inverter_efficiency = 5e-324 overflow double precision):
    nothing non-finite is reported or written."""
    figures = {"regenerated_kwh": result.regenerated_kwh, "drawn_kwh": result.drawn_kwh,
               "friction_kwh": result.friction_kwh, "distance_m": result.distance_m,
               **{f"{k}.energy_kwh": p.energy_kwh for k, p in result.phases.items()},
               **{f"{k}.peak_power_kw": p.peak_power_kw for k, p in result.phases.items()},
               **{f"closed_form.{k}_kwh": v for k, v in (result.closed_form_kwh or {}).items()}}
    bad = [k for k, v in figures.items() if not math.isfinite(v)]
    numeric = result.series.select_dtypes("number")
    bad += [f"series.{c}" for c in numeric.columns if not np.isfinite(numeric[c]).all()]
    if bad:
        raise ModelError(
            "the run's results are not finite numbers (" + ", ".join(bad[:6])
            + (", ..." if len(bad) > 6 else "") + "): an input is too large (or an "
            "efficiency too small) for double precision (check train.mass_t, run.v_max_mps, "
            "the run: times and the train's efficiencies)")


def eq24_electrical_power(t_s: ArrayLike, K1: float, K_ae: float, M: float, V_max: float,
                          t_o: float, t_c: float, t_d: float, t_s_stop: float,
                          eta_inv: float, eta_motor: float, eta_G: float,
                          phase: ArrayLike | None = None) -> np.ndarray:
    """P_elec(t) [W] by eq. 24 as published (paper convention), the third branch's range
    corrected to t_d < t <= t_s (paper-notes 5); zero outside t_o < t <= t_s.

    t_s : time [s]; K1 [N]; K_ae [N s^2/m^2]; M [kg]; V_max [m/s]; t_o..t_s_stop [s].
    phase : optional phase name per sample; where given it picks the branch, so that a
    sample at a phase boundary gets its own phase's value rather than the left limit.
    """
    t = np.asarray(t_s, dtype=float)
    a = V_max / (t_c - t_o)                                   # eq. 17
    d = V_max / (t_d - t_s_stop)                              # eq. 18
    eta = eta_inv * eta_motor
    c_g = 1 - eta_G                                           # eq. 15
    powering = eta * (1 + c_g) * ((K1 * a + M * a**2) * (t - t_o) + K_ae * a**3 * (t - t_o) ** 3)
    coasting = np.full_like(t, eta * (1 + c_g) * (K1 * V_max + K_ae * V_max**3))
    braking = eta * (1 - c_g) * ((K1 * d + M * d**2) * (t - t_s_stop)
                                 + K_ae * d**3 * (t - t_s_stop) ** 3)
    if phase is not None:
        ph = np.asarray(phase)
        return np.select([ph == "powering", ph == "coasting", ph == "braking"],
                         [powering, coasting, braking], 0.0)
    return np.select([t <= t_o, t <= t_c, t <= t_d, t <= t_s_stop],
                     [np.zeros_like(t), powering, coasting, braking], 0.0)


_SWEEP_KEYS: dict[str, tuple[str, Any]] = {
    "mass_t": ("tare_kg", lambda x: x * 1e3),
    "load_factor": ("load_factor", None),
    "gradient_deg": ("alpha_rad", np.radians),
    "gradient_permille": ("alpha_rad", lambda x: np.arctan(x / 1e3)),
    "v_max_mps": ("v_max_mps", None), "t_o_s": ("t_o_s", None), "t_c_s": ("t_c_s", None),
    "t_d_s": ("t_d_s", None), "t_s_s": ("t_s_s", None),
    "rolling_resistance": ("f_r", None), "drag_coefficient": ("c_w", None),
    "frontal_area_m2": ("area_m2", None), "davis_a_n": ("davis_a_n", None),
    "davis_b_n_per_mps": ("davis_b_n_per_mps", None),
    "davis_c_n_per_mps2": ("davis_c_n_per_mps2", None),
    "gearbox_efficiency": ("eta_g", None),
    "motor_efficiency": ("eta_motor", None), "inverter_efficiency": ("eta_inv", None),
    "air_density_kgpm3": ("rho_kgpm3", None), "gravity_mps2": ("g_mps2", None),
    "rotating_mass_factor": ("rotating_mass_factor", None),
    "auxiliary_power_kw": ("auxiliary_power_w", lambda x: x * 1e3),
}


def _check_sweep_array(key: str, values: ArrayLike, study: Study) -> Problem | None:
    x = np.asarray(values, dtype=float)
    if not np.all(np.isfinite(x)):
        return Problem(key, values, "finite numbers")
    if key.endswith("efficiency") and not np.all((x > 0) & (x <= 1)):
        return Problem(key, values, "efficiencies in (0, 1]")
    if key in {"mass_t", "v_max_mps"} and not np.all(x > 0):
        return Problem(key, values, "numbers > 0")
    if key == "load_factor" and not np.all((x >= 0) & (x <= 2)):
        return Problem(key, values, "load factors in [0, 2]")
    if key.startswith("davis_") != study.train.uses_davis and key in {
            "rolling_resistance", "drag_coefficient", "frontal_area_m2", "davis_a_n",
            "davis_b_n_per_mps", "davis_c_n_per_mps2"}:
        return Problem(key, values, "a key of the train's own resistance model")
    return None


def closed_form_sweep(study: Study, convention: Convention | None = None,
                      **arrays: ArrayLike) -> PhaseEnergies:
    """Closed-form phase energies [J] of the study with some keys replaced by arrays.

    Keys are the study's own key names (``mass_t``, ``load_factor``, ``gradient_deg``,
    ``v_max_mps``, ``inverter_efficiency``, ...); arrays broadcast against each other, so a
    grid is built with ``np.meshgrid`` or by shaping (e.g. ``mass_t=m[:, None, None]``).
    Values are checked against the same bounds as a study file; use
    :func:`essize.config.study_with` for single variants that need the full validation.
    """
    run = require_run(study)
    train = study.train
    if train.has_brake_limit:
        raise ModelError("the closed forms (eq. 22, 25) have no electric-brake limit")
    kwargs: dict[str, Any] = {
        "tare_kg": train.mass_kg, "load_factor": run.load_factor,
        "alpha_rad": run.gradient_rad, "v_max_mps": run.v_max_mps, "t_o_s": run.t_o_s,
        "t_c_s": run.t_c_s, "t_d_s": run.t_d_s, "t_s_s": run.t_s_s,
        "eta_g": train.gearbox_efficiency, "eta_motor": train.motor_efficiency,
        "eta_inv": train.inverter_efficiency,
        "rho_kgpm3": study.environment.air_density_kgpm3,
        "g_mps2": study.environment.gravity_mps2,
        "rotating_mass_factor": train.rotating_mass_factor,
        "auxiliary_power_w": train.auxiliary_power_w, **_resistance_kwargs(train),
    }
    problems = []
    for key, values in arrays.items():
        if key not in _SWEEP_KEYS:
            problems.append(Problem(key, MISSING_VALUE, "a sweepable key: "
                                    + ", ".join(sorted(_SWEEP_KEYS))))
            continue
        problem = _check_sweep_array(key, values, study)
        if problem is not None:
            problems.append(problem)
            continue
        name, convert = _SWEEP_KEYS[key]
        x = np.asarray(values, dtype=float)
        kwargs[name] = convert(x) if convert else x
    t = [np.asarray(kwargs[k]) for k in ("t_o_s", "t_c_s", "t_d_s", "t_s_s")]
    if not np.all((t[0] < t[1]) & (t[1] <= t[2]) & (t[2] < t[3])):
        problems.append(Problem("run", MISSING_VALUE, "t_o_s < t_c_s <= t_d_s < t_s_s for "
                                "every variant"))
    if problems:
        raise ConfigError(problems)
    tare = kwargs.pop("tare_kg")
    pax = kwargs.pop("load_factor") * train.passenger_capacity * train.passenger_mass_kg
    lam = kwargs.pop("rotating_mass_factor")
    return phase_energies_closed(mass_kg=tare + pax, inertial_mass_kg=lam * tare + pax,
                                 convention=_check_convention(convention or run.convention),
                                 **kwargs)
