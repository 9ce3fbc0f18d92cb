"""Driving: minimum-time runs between stations under the train's envelopes, the line's
gradients, curves and speed limits, with optional coasting (issue "Lines, timetables").

Method (the classical speed-profile construction of train-performance calculators, e.g.
Goodman 2008, paper ref. [10]): integrate the motion in the position domain, where
``d(v^2)/ds = 2 a(v, s)``.

1. Forward: from standstill, full traction a = min(a_max, (F_max(v) - R(v, s)) / m_i),
   F_max(v) = min(F_force, P_max / v) (force limit up to the base speed, then power limit),
   or the train's tractive-effort table interpolated linearly in speed (essize.effort),
   integrated with Heun's method on a uniform grid and capped at the speed limit (where the
   train cruises: traction or electric braking balances the resistance). With a coasting
   rule, traction is off from the coasting speed on, a = -R(v, s) / m_i.
2. Backward: the service-brake curve v^2 = v_lim^2(s') + 2 b (s' - s), i.e. braking at the
   service rate b to every lower limit ahead and to standstill at the next station,
   computed in closed form as a reverse running minimum.
3. The run is the pointwise minimum of the two; it ends at the station at standstill by
   construction (the grid ends there), so the stopping error is zero.

Forces per grid step follow from the kinematics: F = m_i dv^2/ds / 2 + R_mean with the
trapezoidal mean resistance of the step, so that wheel work = kinetic energy change +
resistance work exactly. m_i = lambda M_tare + M_passengers. Speed limits are applied to
every grid point over the neighbouring steps, so no limit is exceeded between points.
All lanes (interstation x direction x load) are integrated together, vectorised.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from essize import dynamics as dyn
from essize import effort
from essize.config import Environment, Train
from essize.errors import MISSING, ConfigError, Problem
from essize.line import LineGeometry

BISECTION_STEPS = 40
TARGET_TOLERANCE_S = 0.5  # a target run time is met to this [s], or refused


@dataclass(frozen=True)
class Lane:
    """One run to compute: from one stopping point to the next, in a direction, with a load
    and driving rule. Chainages in metres; ``direction`` +1 up, -1 down."""

    start_m: float
    end_m: float
    direction: int
    load_factor: float = 0.0
    v_cap_mps: float = math.inf
    coast_from_mps: float = math.inf
    target_run_time_s: float | None = None
    label: str = ""
    path: str = "driving"  # key path for errors about this lane's driving rule


def require_line_train(train: Train) -> None:
    """The train keys that line runs need, or a ConfigError naming them."""
    problems = []
    if train.service_deceleration_mps2 is None:
        problems.append(Problem("train.service_deceleration_mps2", MISSING,
                                "a service braking rate [m/s^2] (needed to stop at stations)"))
    if (train.max_acceleration_mps2 is None and train.max_traction_force_kn is None
            and train.tractive_effort_curve is None):
        problems.append(Problem("train.max_acceleration_mps2", MISSING,
                                "a maximum acceleration or a traction force limit "
                                "(max_traction_force_kn or tractive_effort_curve), or "
                                "acceleration is unbounded"))
    if problems:
        raise ConfigError(problems)


@dataclass(frozen=True)
class Runs:
    """Many runs on grids of N + 1 points (one row per lane).

    Grid values: ``s_m`` distance from the departure stop [m], ``km`` chainage [km],
    ``t_s`` time since departure [s], ``v_mps``, ``limit_mps`` (the limit the run obeys).
    Step values (N per lane, between grid points): ``force_n`` tractive force at the wheels,
    ``f_elec_n`` the part the drive takes (traction, or electric braking up to its envelope
    or table), ``f_max_n`` the traction envelope or table at the step's start speed,
    ``e_mech_j`` wheel work, ``e_elec_j`` pantograph energy (physical convention,
    auxiliaries included), ``e_fric_j`` friction-brake work (<= 0), ``coasting`` (bool).
    Per lane: masses, ``coast_from_mps`` (coasting speed, inf = none) and ``coast_at_m``
    (coasting point from the departure stop found for a target run time, inf = none).
    """

    lanes: tuple[Lane, ...]
    s_m: np.ndarray
    km: np.ndarray
    t_s: np.ndarray
    v_mps: np.ndarray
    limit_mps: np.ndarray
    force_n: np.ndarray
    f_elec_n: np.ndarray
    f_max_n: np.ndarray
    e_mech_j: np.ndarray
    e_elec_j: np.ndarray
    e_fric_j: np.ndarray
    coasting: np.ndarray
    mass_kg: np.ndarray
    inertial_mass_kg: np.ndarray
    coast_from_mps: np.ndarray
    coast_at_m: np.ndarray
    extras: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def run_time_s(self) -> np.ndarray:
        """Run time per lane [s]."""
        return self.t_s[:, -1]

    def summary(self) -> pd.DataFrame:
        """One row per lane: distance, run time, top speed, energies at the pantograph
        (traction > 0, braking < 0 = returned) and at the wheel, friction, mass."""
        e = self.e_elec_j
        return pd.DataFrame({
            "label": [ln.label for ln in self.lanes],
            "direction": ["up" if ln.direction > 0 else "down" for ln in self.lanes],
            "distance_m": self.s_m[:, -1],
            "run_time_s": self.run_time_s,
            "top_speed_mps": self.v_mps.max(axis=1),
            "traction_kwh": np.where(e > 0, e, 0.0).sum(axis=1) / 3.6e6,
            "braking_kwh": np.where(e < 0, e, 0.0).sum(axis=1) / 3.6e6,
            "wheel_kwh": self.e_mech_j.sum(axis=1) / 3.6e6,
            "friction_kwh": -self.e_fric_j.sum(axis=1) / 3.6e6 + 0.0,
            "mass_t": self.mass_kg / 1e3,
            "load_factor": [ln.load_factor for ln in self.lanes],
        })


@dataclass(frozen=True)
class _Grid:
    ds: np.ndarray         # (L, 1) step [m]
    s: np.ndarray          # (L, N+1)
    km: np.ndarray
    k1: np.ndarray         # (L, N+1) speed-independent resistance [N]
    b: np.ndarray          # (L, 1)
    k_ae: np.ndarray       # (L, 1)
    w_lim: np.ndarray      # (L, N+1) squared limit
    limit: np.ndarray
    m_i: np.ndarray        # (L, 1) inertial mass
    mass: np.ndarray       # (L, 1)


def _grid(train: Train, env: Environment, geo: LineGeometry, lanes: tuple[Lane, ...],
          step_m: float) -> _Grid:
    start = np.array([ln.start_m for ln in lanes])[:, None]
    direction = np.array([ln.direction for ln in lanes])[:, None]
    dist = np.abs(np.array([ln.end_m for ln in lanes])[:, None] - start)
    n = max(2, math.ceil(float(dist.max()) / step_m))
    ds = dist / n
    s = ds * np.arange(n + 1)[None, :]
    x = start + direction * s                                   # front chainage [m]
    length = train.length_m
    sin_a = geo.mean_sin_alpha(x, direction, length)
    cos_a = np.sqrt(1.0 - sin_a**2)
    curve = geo.mean_curve_specific(x, direction, length)
    loads = np.array([ln.load_factor for ln in lanes])[:, None]
    mass = train.mass_kg + loads * train.passenger_capacity * train.passenger_mass_kg
    m_i = train.rotating_mass_factor * train.mass_kg + (mass - train.mass_kg)
    g = env.gravity_mps2
    if train.uses_davis:
        k1 = train.davis_a_n + mass * g * (sin_a + curve)
        b, k_ae = train.davis_b_n_per_mps, train.davis_c_n_per_mps2
    else:
        k1 = train.rolling_resistance * mass * g * cos_a + mass * g * (sin_a + curve)
        b = 0.0
        k_ae = float(dyn.aero_coefficient(train.drag_coefficient, train.frontal_area_m2,
                                          env.air_density_kgpm3))
    # the limit a grid point must obey: the lowest one under the train over both
    # neighbouring steps, so the speed (monotone within a step) never exceeds a limit
    x_prev = start + direction * np.maximum(s - ds, 0.0)
    x_next = start + direction * np.minimum(s + ds, dist)
    limit = geo.speed_limit.minimum(x_prev - direction * length, x_next)
    cap = np.array([ln.v_cap_mps for ln in lanes])[:, None]
    # a tractive table with zero force beyond its last point: the train holds that speed
    top = min(train.v_max_mps, effort.traction_speed_cap_mps(train))
    limit = np.minimum(np.minimum(limit, top), cap)
    w_lim = limit**2
    w_lim[:, -1] = 0.0
    ones = np.ones_like(ds)
    return _Grid(ds, s, x / 1e3, k1, b * ones, k_ae * ones, w_lim, limit, m_i, mass)


def _traction_envelope(train: Train, v: np.ndarray) -> np.ndarray:
    """F_max(v) [N]: the train's tractive-effort table, or min(F_force, P_max / v), the force
    limit below the base speed (essize.effort)."""
    return effort.traction_force_n(train, v)


def _forward(train: Train, gr: _Grid, coast_from: np.ndarray, coast_at_m: np.ndarray,
             remotor: float) -> tuple[np.ndarray, np.ndarray]:
    """Forward pass (Heun in v^2 over position); returns v^2 on the grid and the coasting
    flag per step.

    Traction is cut once the speed reaches ``coast_from`` (the step is shortened so that the
    speed reaches it exactly) or the front passes ``coast_at_m`` from the departure stop;
    while coasting, traction resumes below ``remotor``. A powered step whose force, rebuilt
    from the kinematics as m_i dv^2/ds / 2 + trapezoidal resistance, would exceed the
    envelope at the step's start speed is shortened to meet it exactly (a quadratic in the
    end speed), so the envelope holds for the forces reported.
    """
    n_lanes, n1 = gr.k1.shape
    a_max = train.max_acceleration_mps2 or math.inf
    w = np.zeros((n_lanes, n1))
    coast_steps = np.zeros((n_lanes, n1 - 1), dtype=bool)
    coast = np.zeros(n_lanes, dtype=bool)
    ds = gr.ds[:, 0]
    b, k_ae, m_i = gr.b[:, 0], gr.k_ae[:, 0], gr.m_i[:, 0]
    w_c = coast_from**2
    w_r = remotor**2
    envelope = effort.traction_force_function(train)   # table or force/power envelope
    alpha = m_i / (2 * ds) + k_ae / 2          # of the envelope quadratic in the end speed

    def accel(v: np.ndarray, k1: np.ndarray, c: np.ndarray) -> np.ndarray:
        """Acceleration with the share c of the step coasting (c = 1: traction off)."""
        resist = k1 + (b + k_ae * v) * v
        trac = np.minimum(a_max, (envelope(v) - resist) / m_i)
        return trac + c * (-resist / m_i - trac)

    for k in range(n1 - 1):
        wk = w[:, k]
        coast = np.where(coast, wk >= w_r, (wk >= w_c) | (gr.s[:, k] >= coast_at_m))
        coast_steps[:, k] = coast
        # the share of this step beyond the coasting point, so that the run time is a
        # continuous function of the point (bisection for target run times needs it)
        c = np.where(coast, 1.0, np.clip((gr.s[:, k + 1] - coast_at_m) / ds, 0.0, 1.0))
        vk = np.sqrt(wk)
        k1a, k1b = gr.k1[:, k], gr.k1[:, k + 1]
        a1 = accel(vk, k1a, c)
        wp = np.maximum(wk + 2 * a1 * ds, 0.0)
        a2 = accel(np.sqrt(wp), k1b, c)
        wn = np.maximum(wk + (a1 + a2) * ds, 0.0)
        wn = np.where(~coast & (wk < w_c) & (wn > w_c), w_c, wn)   # reach v_coast exactly
        # the envelope for the rebuilt step force
        vn = np.sqrt(wn)
        r_k = k1a + (b + k_ae * vk) * vk
        f_step = m_i * (wn - wk) / (2 * ds) + 0.5 * (r_k + k1b + (b + k_ae * vn) * vn)
        f_cap = (1.0 - c) * envelope(vk)
        over = (c < 1.0) & (f_step > f_cap)
        if over.any():
            gamma = 0.5 * (r_k + k1b) - m_i * wk / (2 * ds) - f_cap
            disc = np.maximum(b * b / 4 - 4 * alpha * gamma, 0.0)
            v_end = np.maximum((-b / 2 + np.sqrt(disc)) / (2 * alpha), 0.0)
            wn = np.where(over, np.minimum(wn, v_end**2), wn)
        w[:, k + 1] = np.minimum(wn, gr.w_lim[:, k + 1])
    return w, coast_steps


def _backward(gr: _Grid, decel: float) -> np.ndarray:
    """Service-brake envelope: min over s' >= s of (v_lim(s')^2 + 2 b (s' - s)) [m^2/s^2]."""
    z = gr.w_lim + 2 * decel * gr.s
    return np.minimum.accumulate(z[:, ::-1], axis=1)[:, ::-1] - 2 * decel * gr.s


def _profile(train: Train, gr: _Grid, coast_from: np.ndarray, coast_at_m: np.ndarray,
             remotor: float) -> tuple[np.ndarray, np.ndarray, list[int]]:
    """Speed profile v^2 on the grid, coasting flag per step, and the lanes where the train
    comes to a stand before the station (it cannot climb)."""
    w_fwd, coast = _forward(train, gr, coast_from, coast_at_m, remotor)
    w = np.minimum(w_fwd, _backward(gr, train.service_deceleration_mps2))
    w[:, 0] = 0.0
    w[:, -1] = 0.0
    w = np.maximum(w, 0.0)
    stalled = [int(i) for i in np.flatnonzero((w[:, 1:-1] <= 0).any(axis=1))]
    coast &= np.isclose(w[:, 1:], w_fwd[:, 1:], rtol=0, atol=1e-9)
    return w, coast, stalled


def _run_times(w: np.ndarray, ds: np.ndarray) -> np.ndarray:
    v = np.sqrt(w)
    vs = v[:, :-1] + v[:, 1:]
    with np.errstate(divide="ignore"):
        return np.where(vs > 0, 2 * ds / vs, np.inf).sum(axis=1)


def _solve_coasting(train: Train, gr: _Grid, lanes: tuple[Lane, ...], remotor: float
                    ) -> np.ndarray:
    """Coasting point per lane [m from the departure stop]: ``inf`` (coast by speed only,
    or not at all), or the point found by bisection that meets the lane's target run time.

    The run time falls continuously as the coasting point moves towards the next station (at
    the station it is the minimum run time), so bisection on the point meets any target
    above the minimum; the result is checked to within ``TARGET_TOLERANCE_S``.
    """
    n = len(lanes)
    coast_from = np.array([ln.coast_from_mps for ln in lanes], dtype=float)
    targets = np.array([np.nan if ln.target_run_time_s is None else ln.target_run_time_s
                        for ln in lanes])
    coast_at = np.full(n, np.inf)
    todo = np.flatnonzero(np.isfinite(targets))
    if not len(todo):
        return coast_at
    w_min, _, _ = _profile(train, gr, coast_from, coast_at, remotor)
    t_min = _run_times(w_min, gr.ds)
    problems = [Problem(f"{lanes[i].path}.target_run_time_s", float(targets[i]),
                        f"at least the minimum run time {t_min[i]:.1f} s of {lanes[i].label}")
                for i in todo if targets[i] < t_min[i] - 1e-9]
    if problems:
        raise ConfigError(problems)
    dist = gr.s[:, -1]
    lo, hi = np.zeros(n), dist.copy()          # coasting at lo: too slow; at hi: fast enough
    has = np.isfinite(targets)
    for _ in range(BISECTION_STEPS):
        mid = np.where(has, 0.5 * (lo + hi), np.inf)
        w, _, _ = _profile(train, gr, coast_from, mid, remotor)
        slow = _run_times(w, gr.ds) > targets
        lo = np.where(has & slow, mid, lo)
        hi = np.where(has & ~slow, mid, hi)
    coast_at = np.where(has, hi, np.inf)
    w, _, _ = _profile(train, gr, coast_from, coast_at, remotor)
    t = _run_times(w, gr.ds)
    problems = [Problem(f"{lanes[i].path}.target_run_time_s", float(targets[i]),
                        f"a run time coasting can meet on {lanes[i].label}: the closest is "
                        f"{t[i]:.1f} s") for i in todo
                if abs(t[i] - targets[i]) > TARGET_TOLERANCE_S]
    if problems:
        raise ConfigError(problems)
    return coast_at


def drive(train: Train, env: Environment, geo: LineGeometry, lanes: list[Lane] | tuple,
          step_m: float = 5.0, remotor_below_mps: float | None = None) -> Runs:
    """Minimum-time runs (or coasting runs) of all lanes, vectorised.

    Raises ConfigError if the train needs keys it lacks, cannot climb a gradient (stalls),
    or a target run time cannot be met.
    """
    require_line_train(train)
    lanes = tuple(lanes)
    remotor = 0.0 if remotor_below_mps is None else remotor_below_mps
    gr = _grid(train, env, geo, lanes, step_m)
    coast_from = np.array([ln.coast_from_mps for ln in lanes], dtype=float)
    coast_at = _solve_coasting(train, gr, lanes, remotor)
    w, coast, stalled = _profile(train, gr, coast_from, coast_at, remotor)
    if stalled:
        raise ConfigError([Problem("train", MISSING, f"enough traction to climb: the train stalls "
                                   f"on {lanes[i].label} (load {lanes[i].load_factor:g}); "
                                   "raise max_traction_force_kn (or the "
                                   "tractive_effort_curve) or, when coasting, set "
                                   "driving.remotor_below_mps") for i in stalled])
    return _kinetics(train, gr, lanes, w, coast, coast_from, coast_at)


def _kinetics(train: Train, gr: _Grid, lanes: tuple[Lane, ...], w: np.ndarray,
              coast: np.ndarray, coast_from: np.ndarray, coast_at: np.ndarray) -> Runs:
    """Forces, energies and times per step from the speed profile."""
    v = np.sqrt(w)
    ds = gr.ds
    vs = v[:, :-1] + v[:, 1:]
    dt = 2 * ds / vs                                           # exact for constant a
    t = np.concatenate([np.zeros((len(lanes), 1)), np.cumsum(dt, axis=1)], axis=1)
    resist = gr.k1 + gr.b * v + gr.k_ae * v**2
    r_mean = 0.5 * (resist[:, :-1] + resist[:, 1:])
    accel = (w[:, 1:] - w[:, :-1]) / (2 * ds)
    force = gr.m_i * accel + r_mean                            # eq. 2 per step
    v_mid = 0.5 * vs
    f_eb = effort.electric_brake_force_n(train, v_mid)        # table or envelope [N]
    f_elec = np.where(force < 0, np.maximum(force, -f_eb), force)
    eta = train.drive_efficiency
    e_drive = np.where(f_elec > 0, f_elec * ds / eta, f_elec * ds * eta)
    e_elec = e_drive + train.auxiliary_power_w * dt
    return Runs(
        lanes=lanes, s_m=gr.s, km=gr.km, t_s=t, v_mps=v, limit_mps=gr.limit,
        force_n=force, f_elec_n=f_elec, f_max_n=_traction_envelope(train, v[:, :-1]),
        e_mech_j=force * ds, e_elec_j=e_elec, e_fric_j=(force - f_elec) * ds,
        coasting=coast, mass_kg=gr.mass[:, 0], inertial_mass_kg=gr.m_i[:, 0],
        coast_from_mps=coast_from, coast_at_m=coast_at, extras={"resistance_j": r_mean * ds,
                                           "accel_mps2": accel, "dt_s": dt})
