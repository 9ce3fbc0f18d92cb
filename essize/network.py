"""DC traction network: substations with rectifier diodes, conductors whose resistance
follows the trains, trains as constant-power loads and sources with on-board braking
resistors; the nonlinear nodal equations solved at every time step. The whole model, its
states and what its energy figures include: docs/network-model.md.

Circuit (paper Section IV, Fig. 4, generalised to a line and a fleet). Each track is one
loop conductor (positive plus return, ``supply.conductors``, Ohm/km) along the chainage;
both tracks are bonded at every bonded node: substation (its busbar; kept when out of
service only where ``bonds_tracks_when_out``), ESS and cross bond (``supply.cross_bonds_km``,
a track paralleling post). Nodes: one per bonded node (shared by both tracks) and one per
train (on its track). Between neighbouring nodes of a track the conductance is
1 / (r |dx|) (|dx| floored at ``MIN_SPACING_M``).

Devices (current injected into the network, A):

- substation s: an ideal source U_0 behind R_s with a diode, I = max((U_0 - V) / R_s, 0),
  U_0 and R_s from the substation's data (:func:`substation_source`); reversible: below
  that, an inverter returns power to the AC side above U_on, I = -min((V - U_on) / R_d,
  P_inv / V). At the AC side a rectifier draws V I + I^2 R_loss (R_loss the dissipative
  part of R_s) and an inverter returns its DC power times its efficiency.
- train drawing P > 0: constant power I = -P / V down to the full-power voltage U_full
  (EN 50163 U_min1); below it traction is curtailed: the current falls linearly from
  P / U_full at U_full to zero at U_zero, so that every demand has a solution (the rule of
  a train's line-voltage current limitation, EN 50388 sec. 12 in spirit; U_zero is a
  modelling choice, ``supply.zero_power_voltage_v``, default 0.8 U_full).
- train regenerating P < 0: I = |P| / V while V <= U_max (the highest voltage at which it
  may regenerate, EN 50163); above, the braking chopper regulates the voltage at U_max and
  its resistor burns the rest (paper Table I: R_ch switched in above V_ref), modelled as
  I = max(|P| / V - G_ch (V - U_max), 0) with a stiff G_ch = ``CHOPPER_S``, so the voltage
  stays within I_burnt / G_ch of U_max (0.5 V at 5 kA). The resistor burns at most the
  train's own regenerated power (reached at V*, :func:`chopper_voltage`): voltage above
  U_max that comes from the substations or other trains is not dissipated by trains.

Solver: Newton-Raphson on F(V) = G V - I(V) = 0, each law evaluated in the state its
current voltage gives (diode conducting or blocked, converter on or off, traction curtailed,
chopper on). A diode's or converter's corner at its threshold is rounded by a parabola over
+/- ``KINK_V`` = 0.5 V: the law stays continuous with a continuous slope, which keeps the
iteration from cycling across the corner; the diode never conducts backwards, and within
0.5 V of U_0 it passes at most 0.5 V / (4 R_s) (a few amperes). The choppers' limit is
applied in a second pass (:func:`_solve_chunk`); steps where no current can flow are set
to the level the line floats at (:func:`_floating`). Batched over time steps (the trains
eliminated along the conductor chains, :mod:`essize.chains`; steps that have converged drop
out). Converged when a step's largest voltage update is below ``tol_v``; otherwise
:class:`~essize.errors.ConvergenceError` names the first failing step.
"""

from __future__ import annotations

import math
from contextlib import contextmanager
from dataclasses import dataclass, field, fields, replace
from functools import lru_cache

import numpy as np

from essize import _netkernel
from essize.chains import Chains
from essize.chains import subset as _subset_chains
from essize.config import Rectifier, RectifierRating, Study, SubstationSite
from essize.errors import MISSING, ConfigError, ConvergenceError, Problem

MIN_SPACING_M = 1.0
IDLE_TRACK = 2        # track index of trains out of service (see _conductance_matrix)
CHUNK_STEPS = 4096
REGULARISE_S = 1e-6   # Jacobian conductance at a blocked diode or idle converter [S]
LOCAL_V = 20.0        # below this last update, the exact (negative) slopes are used [V]
TOL_A = 1e-9          # a node balances when its net current is below this [A]
CHOPPER_S = 1e4       # droop of a braking chopper regulating at U_max [S] (0.1 mOhm)
MAX_STEP_V = 100.0    # largest Newton voltage update per iteration [V]
STORAGE_WINDOW = 256  # steps solved together while no state of charge saturates
STORAGE_FILL_STEPS = 1024  # steps of one availability solved together (network.StepCache)
PERIODIC_PASSES = 60  # bisection passes for a cyclic state of charge over a window
PERIODIC_TOL = 1e-6   # of the capacity: a state of charge this close is periodic
FIXED_POINT_PASSES = 4   # passes of the fixed point before bisection alone
MEAN_CYCLES = 20      # cycles averaged where no periodic state of charge exists
WARM_START_MIN_STEPS = 32  # below this many steps, no further halving for warm starts
KINK_V = 0.5          # half-width of the rounded corner of diode and converter laws [V]


def rectifier_source(rect: Rectifier) -> tuple[float, float]:
    """No-load voltage [V] and equivalent source resistance [Ohm] of diode bridges.

    U_d0 = (3 sqrt(2) / pi) U_LL = 1.35 U_LL for a 6-pulse bridge; the commutation (overlap)
    resistance 3 omega L_s / pi plus the two conducting phases' winding resistance 2 R_w per
    bridge, bridges in parallel (N. Mohan, T. Undeland, W. Robbins, "Power Electronics",
    3rd ed., Wiley 2003, ch. 5; docs/paper-notes.md, "Section IV circuit").
    """
    u0 = 3 * math.sqrt(2) / math.pi * rect.secondary_voltage_v
    omega = 2 * math.pi * rect.frequency_hz
    r_bridge = 3 * omega * rect.leakage_inductance_mh * 1e-3 / math.pi \
        + 2 * rect.winding_resistance_ohm
    return u0, r_bridge / rect.bridges


def rated_source(rr: RectifierRating) -> tuple[float, float, float]:
    """No-load voltage U_d0 [V], source resistance R_s [Ohm] and its dissipative part
    R_loss [Ohm] of rectifier-transformer groups from their rating plate.

    Inherent regulation d at rated current I_dN = P_dN / U_dN, in per unit of U_d0 (IEC
    60146-1-1:2009, sec. 3.7 and 6.2): U_dN = (1 - d) U_d0, so U_d0 = U_dN / (1 - d) and
    R_s = (U_d0 - U_dN) / I_dN per group. Load losses at rated load, P_dN (1 / eta - 1),
    taken as I^2 R_loss: R_loss = P_dN (1 / eta - 1) / I_dN^2 (the rest of the regulation
    is the commutation drop, which dissipates nothing). Groups in parallel divide both.
    """
    u_n = rr.rated_voltage_v
    i_n = rr.group_rating_kw * 1e3 / u_n
    u0 = u_n / (1.0 - rr.regulation_pct / 100.0)
    r_group = (u0 - u_n) / i_n
    r_loss = rr.group_rating_kw * 1e3 * (100.0 / rr.efficiency_pct - 1.0) / i_n**2
    return u0, r_group / rr.groups, r_loss / rr.groups


def substation_source(sub: SubstationSite) -> tuple[float, float, float]:
    """U_0 [V], R_s [Ohm] and its dissipative part R_loss [Ohm] of a substation, from
    whichever data it gives: a rating plate (:func:`rated_source`), transformer data
    (:func:`rectifier_source`; R_loss = the windings' 2 R_w per bridge, the commutation
    resistance 3 omega L_s / pi being a reactive drop) or U_0 and R_s directly (R_loss =
    ``loss_resistance_ohm``, default all of R_s)."""
    if sub.rectifier_rating is not None:
        return rated_source(sub.rectifier_rating)
    if sub.rectifier is not None:
        u0, r = rectifier_source(sub.rectifier)
        return u0, r, 2 * sub.rectifier.winding_resistance_ohm / sub.rectifier.bridges
    r = float(sub.source_resistance_ohm)
    loss = sub.loss_resistance_ohm
    return float(sub.no_load_voltage_v), r, r if loss is None else float(loss)


@dataclass(frozen=True)
class NetworkModel:
    """The supply in SI units: substations (position [m], U_0 [V], R_s [Ohm] and its
    dissipative part [Ohm], inverter data, rating [W], in service or not), the tracks'
    cross bonds [m], the conductors (loop resistance per track [Ohm/m]) and the voltage
    limits [V].

    A substation out of service passes no current; its node stays in the network (a plain
    junction bonding both tracks) where ``bonded``, and is left out of it otherwise (the
    solver's view, :func:`_node_view`; its results are then NaN voltage, zero current).
    """

    names: tuple[str, ...]
    x_m: np.ndarray
    u0_v: np.ndarray
    r_ohm: np.ndarray
    inv_on_v: np.ndarray       # inf where not reversible
    inv_max_w: np.ndarray      # 0 where not reversible
    inv_droop_ohm: np.ndarray
    r_track_ohm_per_m: float
    u_regen_max_v: float
    u_full_v: float
    u_zero_v: float
    ess: EssModel | None = None
    r_loss_ohm: np.ndarray | None = None     # default: all of r_ohm
    inv_eta: np.ndarray | None = None        # DC to AC efficiency; default 1
    rating_w: np.ndarray | None = None       # NaN where not rated
    in_service: np.ndarray | None = None     # default: all
    bonded: np.ndarray | None = None         # node in the network (default: all)
    cross_bond_x_m: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def __post_init__(self) -> None:
        n = len(self.x_m)
        for name, default in (("r_loss_ohm", self.r_ohm), ("inv_eta", np.ones(n)),
                              ("rating_w", np.full(n, np.nan)),
                              ("in_service", np.ones(n, dtype=bool)),
                              ("bonded", np.ones(n, dtype=bool))):
            if getattr(self, name) is None:
                object.__setattr__(self, name, np.array(default))

    @property
    def bond_x_m(self) -> np.ndarray:
        """Positions of the nodes bonded to both tracks: substations, ESS, cross bonds
        [m]."""
        parts = [self.x_m] + ([] if self.ess is None else [self.ess.x_m])
        return np.concatenate([*parts, self.cross_bond_x_m])

    @property
    def n_bond(self) -> int:
        return len(self.bond_x_m)

    @property
    def n_ess(self) -> int:
        return 0 if self.ess is None else len(self.ess.x_m)

    @classmethod
    def from_study(cls, study: Study) -> NetworkModel:
        """Build from a study's ``supply:`` block; ConfigError for what is missing."""
        sup = study.supply
        problems = []
        if sup is None:
            raise ConfigError([Problem("supply", MISSING, "a supply: block")])
        for key in ("regen_max_voltage_v", "full_power_min_voltage_v", "conductors"):
            if getattr(sup, key) is None:
                problems.append(Problem(f"supply.{key}", MISSING, "needed by the network"))
        if not sup.substations:
            problems.append(Problem("supply.substations", MISSING, "at least one substation"))
        for k, sub in enumerate(sup.substations):
            if not sub.has_source:
                problems.append(Problem(f"supply.substations.{k}", MISSING,
                                        "no_load_voltage_v and source_resistance_ohm, "
                                        "rectifier data or a rectifier_rating"))
        if problems:
            raise ConfigError(problems)
        sources = np.array([substation_source(s) for s in sup.substations])
        inv = [s.reversible for s in sup.substations]
        u_full = float(sup.full_power_min_voltage_v)
        in_service = np.array([s.in_service for s in sup.substations])
        return cls(
            names=tuple(s.name for s in sup.substations),
            x_m=np.array([s.km * 1e3 for s in sup.substations]),
            u0_v=sources[:, 0], r_ohm=sources[:, 1], r_loss_ohm=sources[:, 2],
            inv_on_v=np.array([np.inf if r is None else r.on_voltage_v for r in inv]),
            inv_max_w=np.array([0.0 if r is None else r.inverter_kw * 1e3 for r in inv]),
            inv_droop_ohm=np.array([1.0 if r is None else r.droop_ohm for r in inv]),
            inv_eta=np.array([1.0 if r is None else r.efficiency for r in inv]),
            rating_w=np.array([np.nan if s.rated_kw is None else s.rated_kw * 1e3
                               for s in sup.substations]),
            in_service=in_service,
            bonded=in_service | np.array([s.bonds_tracks_when_out for s in sup.substations]),
            r_track_ohm_per_m=sup.conductors.loop_ohm_per_m,
            u_regen_max_v=float(sup.regen_max_voltage_v), u_full_v=u_full,
            u_zero_v=float(sup.zero_power_voltage_v or 0.8 * u_full),
            ess=EssModel.from_study(study),
            cross_bond_x_m=np.array([km * 1e3 for km in sup.cross_bonds_km], dtype=float))


def _node_view(model: NetworkModel) -> tuple[NetworkModel, np.ndarray]:
    """The model the solver sees, and the indices of its substations in ``model``:
    substations out of service pass no current (R_s = inf, no inverter) and those not
    ``bonded`` are left out. The model itself where every substation is in service."""
    if model.in_service.all():
        return model, np.arange(len(model.x_m))
    keep = np.flatnonzero(model.bonded)
    out = ~model.in_service[keep]
    live_u0 = float(np.min(model.u0_v[model.in_service]))
    view = replace(
        model, names=tuple(model.names[k] for k in keep), x_m=model.x_m[keep],
        u0_v=np.where(out, live_u0, model.u0_v[keep]),
        r_ohm=np.where(out, np.inf, model.r_ohm[keep]),
        r_loss_ohm=np.where(out, 0.0, model.r_loss_ohm[keep]),
        inv_on_v=np.where(out, np.inf, model.inv_on_v[keep]),
        inv_max_w=np.where(out, 0.0, model.inv_max_w[keep]),
        inv_droop_ohm=model.inv_droop_ohm[keep], inv_eta=model.inv_eta[keep],
        rating_w=model.rating_w[keep], in_service=np.ones(len(keep), dtype=bool),
        bonded=np.ones(len(keep), dtype=bool))
    return view, keep


@dataclass(frozen=True)
class EssModel:
    """Wayside storage in SI units, one entry per device (``supply.ess``)."""

    names: tuple[str, ...]
    x_m: np.ndarray
    p_max_w: np.ndarray
    e_min_j: np.ndarray
    e_max_j: np.ndarray
    e0_j: np.ndarray
    eta_c: np.ndarray
    eta_d: np.ndarray
    v_ch: np.ndarray
    v_dis: np.ndarray
    droop_ohm: np.ndarray
    # a periodic window needs a periodic state of charge (simulate_fleet finds it); False:
    # start from e0_j as given (a probe whose storage never fills or empties)
    cyclic: bool = True

    @classmethod
    def from_study(cls, study: Study) -> EssModel | None:
        """The study's ESS, located at their station or substation; None if there are none."""
        sup = study.supply
        if sup is None or not sup.ess:
            return None
        where = {s.name: s.km for s in sup.substations}
        if study.line is not None:
            where.update({s.name: s.km for s in study.line.stations})
        e = sup.ess
        cap = np.array([x.energy_kwh * 3.6e6 for x in e])
        return cls(tuple(f"ESS {x.site}" for x in e), np.array([where[x.site] * 1e3 for x in e]),
                   np.array([x.power_kw * 1e3 for x in e]), cap * [x.soc_min for x in e],
                   cap * [x.soc_max for x in e], cap * [x.soc_initial for x in e],
                   np.array([x.charge_efficiency for x in e]),
                   np.array([x.discharge_efficiency for x in e]),
                   np.array([x.charge_above_v for x in e]),
                   np.array([x.discharge_below_v for x in e]),
                   np.array([x.droop_ohm for x in e]))


@dataclass(frozen=True)
class NetworkResult:
    """Per time step (rows) and device (columns), SI units.

    ``v_train_v`` and ``v_sub_v`` node voltages (NaN for a substation out of service and
    not bonded: it is not in the network); ``i_sub_a`` substation currents (> 0 forward
    through the rectifier, < 0 reverse through an inverter); ``p_sub_w`` their DC output
    V I; ``p_sub_ac_w`` the same at the AC side (> 0 drawn from the grid: V I plus the
    source's losses I^2 R_loss; < 0 returned by an inverter: its DC power x its
    efficiency), so that ``p_sub_ac_w - p_sub_w`` is each substation's own losses;
    ``p_demand_w`` what each train asked for (> 0 traction, < 0 regenerated before any
    resistor); ``p_train_w`` what it exchanged with the network (drawn > 0, returned < 0);
    ``p_resistor_w`` burnt on board (>= 0); ``p_curtailed_w`` traction not delivered
    (>= 0); ``p_loss_w`` conductor losses per step; ``iterations`` Newton iterations per
    step; ``v_ess_v``, ``p_ess_w`` (> 0 charging) of each ESS and ``e_ess_j`` its stored
    energy at the start of each step [J]; ``v_bond_v`` the voltages at the cross bonds.
    """

    v_train_v: np.ndarray
    v_sub_v: np.ndarray
    i_sub_a: np.ndarray
    p_sub_w: np.ndarray
    p_demand_w: np.ndarray
    p_train_w: np.ndarray
    p_resistor_w: np.ndarray
    p_curtailed_w: np.ndarray
    p_loss_w: np.ndarray
    iterations: np.ndarray
    v_ess_v: np.ndarray
    p_ess_w: np.ndarray
    e_ess_j: np.ndarray
    v_bond_v: np.ndarray
    p_sub_ac_w: np.ndarray

    @property
    def v_nodes(self) -> np.ndarray:
        """All node voltages in the solver's order: substations, ESS, cross bonds, trains
        (steps, nodes) [V]."""
        return np.concatenate([self.v_sub_v, self.v_ess_v, self.v_bond_v, self.v_train_v],
                              axis=1)

    def energy_balance(self, dt_s: float) -> dict[str, float]:
        """Both energy balances over the steps [kWh] and their relative residuals.

        DC side: substations + ESS discharge = trains' net + conductor losses + resistor
        + ESS charge, with ``trains_net_kwh`` the traction delivered minus all energy
        regenerated at the pantographs before any resistor and ``substations_kwh`` the
        substations' net DC output (forward minus what inverters take).
        AC side: ``substations_ac_kwh`` (drawn from the grid) - ``returned_ac_kwh``
        (inverters, after their losses) = ``substations_kwh`` + ``substation_losses_kwh``
        (the sources' I^2 R_loss and the inverters' losses).
        """
        k = dt_s / 3.6e6
        # traction as delivered, regeneration as generated (before any resistor)
        trains_net = np.where(self.p_demand_w > 0, self.p_train_w, self.p_demand_w).sum() * k
        sub = self.p_sub_w.sum() * k
        loss = self.p_loss_w.sum() * k
        res = self.p_resistor_w.sum() * k
        charge = np.maximum(self.p_ess_w, 0.0).sum() * k
        discharge = -np.minimum(self.p_ess_w, 0.0).sum() * k
        ac_in = np.maximum(self.p_sub_ac_w, 0.0).sum() * k
        ac_out = np.maximum(-self.p_sub_ac_w, 0.0).sum() * k
        sub_loss = (self.p_sub_ac_w - self.p_sub_w).sum() * k
        return close_balance({
            "substations_kwh": float(sub), "trains_net_kwh": float(trains_net),
            "losses_kwh": float(loss), "resistor_kwh": float(res),
            "ess_charge_kwh": float(charge), "ess_discharge_kwh": float(discharge),
            "substations_ac_kwh": float(ac_in), "returned_ac_kwh": float(ac_out),
            "substation_losses_kwh": float(sub_loss)})


BALANCE_KEYS = ("substations_kwh", "trains_net_kwh", "losses_kwh", "resistor_kwh",
                "ess_charge_kwh", "ess_discharge_kwh", "substations_ac_kwh",
                "returned_ac_kwh", "substation_losses_kwh")


def close_balance(t: dict[str, float]) -> dict[str, float]:
    """An energy balance (the keys of :data:`BALANCE_KEYS`, kWh) with the relative
    residuals of its DC side (``residual_relative``) and AC side (``residual_ac_relative``)
    added; each residual is scaled by the largest term of its side."""
    # scaled by the largest flow: the substations' gross flows (their AC side) too, which
    # a net DC figure hides where inverters return what rectifiers draw
    dc_scale = max(abs(t["substations_kwh"]), abs(t["trains_net_kwh"]), t["losses_kwh"],
                   t["resistor_kwh"], t["ess_charge_kwh"], t["ess_discharge_kwh"],
                   t["substations_ac_kwh"], t["returned_ac_kwh"], 1e-12)
    t["residual_relative"] = (t["substations_kwh"] + t["ess_discharge_kwh"]
                              - t["trains_net_kwh"] - t["losses_kwh"] - t["resistor_kwh"]
                              - t["ess_charge_kwh"]) / dc_scale
    ac_scale = max(t["substations_ac_kwh"], t["returned_ac_kwh"], abs(t["substations_kwh"]),
                   t["substation_losses_kwh"], 1e-12)
    t["residual_ac_relative"] = (t["substations_ac_kwh"] - t["returned_ac_kwh"]
                                 - t["substations_kwh"] - t["substation_losses_kwh"]
                                 ) / ac_scale
    return t


def _conductance_matrix(model: NetworkModel, x: np.ndarray, track: np.ndarray) -> np.ndarray:
    """G (steps, n, n): conductor chains of both tracks through the substation nodes."""
    n_steps, n_tr = x.shape
    n_sub = model.n_bond
    n = n_sub + n_tr
    g_mat = np.zeros((n_steps, n * n))
    rows = np.arange(n_steps)[:, None]
    for tr in (0, 1):
        pos = np.concatenate([np.broadcast_to(model.bond_x_m, (n_steps, n_sub)),
                              np.where(track == tr, x, np.inf)], axis=1)  # idle: on none
        order = np.argsort(pos, axis=1, kind="stable")
        sorted_pos = np.take_along_axis(pos, order, axis=1)
        a, b = order[:, :-1], order[:, 1:]
        with np.errstate(invalid="ignore"):  # inf - inf: nodes not on this track
            dx = np.diff(sorted_pos, axis=1)
        valid = np.isfinite(dx)
        g = np.where(valid, 1.0 / (model.r_track_ohm_per_m
                                   * np.maximum(np.where(valid, dx, 1.0), MIN_SPACING_M)), 0.0)
        for i, j, sign in ((a, a, 1.0), (b, b, 1.0), (a, b, -1.0), (b, a, -1.0)):
            np.add.at(g_mat, (np.broadcast_to(rows, i.shape), i * n + j), sign * g)
    # trains out of service (track IDLE_TRACK) hang off the first substation on a stub of
    # MIN_SPACING_M: they carry no current and do not sit in series in a chain
    g_stub = 1.0 / (model.r_track_ohm_per_m * MIN_SPACING_M)
    idle = np.where(track == IDLE_TRACK, g_stub, 0.0)
    k = n_sub + np.arange(n_tr)
    g_mat[:, k * n + k] += idle
    g_mat[:, 0] += idle.sum(axis=1)
    g_mat[:, k] -= idle
    g_mat[:, k * n] -= idle
    return g_mat.reshape(n_steps, n, n)


def _soft_relu(x: np.ndarray, width: float) -> tuple[np.ndarray, np.ndarray]:
    """max(x, 0) with its corner rounded over [-w, w] by a parabola (C1): value and slope."""
    inside = np.abs(x) < width
    value = np.where(x >= width, x, np.where(inside, (x + width) ** 2 / (4 * width), 0.0))
    slope = np.where(x >= width, 1.0, np.where(inside, (x + width) / (2 * width), 0.0))
    return value, slope


def _threshold_device(v: np.ndarray, on_v: np.ndarray, droop_ohm: np.ndarray,
                      cap_w: np.ndarray, sign: float) -> tuple[np.ndarray, np.ndarray]:
    """A converter that conducts beyond a voltage threshold: current
    min(relu(|V - V_on|) / R_d, P_cap / V) [A] flowing in when ``sign`` = +1 (it discharges
    below V_on) or out when -1 (it charges or returns power above V_on), and the slope used
    in the iteration matrix (positive conductance; the power-capped branch as P / V^2).
    The corner at the threshold is rounded over +/- ``KINK_V`` (see the module docstring)."""
    dist = sign * (on_v - v)
    ramp, d_ramp = _soft_relu(dist, KINK_V)
    i_lin = ramp / droop_ohm
    i_cap = cap_w / np.maximum(v, 1.0)
    capped = i_lin > i_cap
    current = sign * np.minimum(i_lin, i_cap)
    slope = np.where(capped, -cap_w / np.maximum(v, 1.0) ** 2, -d_ramp / droop_ohm)
    return current, slope


def _capped_sink(v: np.ndarray, on_v: np.ndarray, droop_ohm: np.ndarray,
                 cap_w: np.ndarray) -> np.ndarray:
    """P_cap / V^2 [S] where a converter that takes power above its threshold (an
    inverter, a charging ESS: :func:`_threshold_device` with ``sign`` = -1) is at its
    power cap, else 0: the magnitude of its exact slope there, dI/dV = P_cap / V^2 (a
    constant-power sink, I = -P_cap / V), which the iteration matrix takes as a negative
    conductance only where :func:`_device_currents` keeps exact slopes."""
    ramp, _ = _soft_relu(v - on_v, KINK_V)
    vs = np.maximum(v, 1.0)
    return np.where(ramp / droop_ohm > cap_w / vs, cap_w / vs**2, 0.0)


def _device_currents(model: NetworkModel, v: np.ndarray, p: np.ndarray, n_sub: int,
                     g_diag: np.ndarray | None = None, caps: np.ndarray | None = None,
                     local: np.ndarray | None = None, clip: bool = True
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Injected current I(V) [A] and the slope dI/dV [S] used in the iteration matrix
    (exact, except for constant-power loads and capped converters, see below) of every
    node: substations, ESS (``caps``: charge and discharge power caps per step [W]), trains.
    ``clip=False``: the chopper's law without its limit (it may then burn energy from the
    line), the solver's first pass (see :func:`_solve_chunk`).
    """
    n_s = len(model.x_m)
    vs, vt = v[:, :n_s], v[:, n_sub:]
    # substations: diode (corner rounded over +/- KINK_V, never a reverse current), then
    # an inverter above its on-voltage
    ramp, d_ramp = _soft_relu(model.u0_v - vs, KINK_V)
    i_s = ramp / model.r_ohm
    d_diode = -d_ramp / model.r_ohm
    i_inv, d_inv = _threshold_device(vs, model.inv_on_v, model.inv_droop_ohm,
                                     model.inv_max_w, -1.0)
    i_s = i_s + i_inv
    # trains: constant power, traction curtailed below U_full
    vt_safe = np.maximum(vt, 1.0)
    load = p > 0
    full = vt >= model.u_full_v
    span = model.u_full_v - model.u_zero_v
    frac = np.clip((vt - model.u_zero_v) / span, 0.0, 1.0)
    i_lim = p / model.u_full_v
    # regeneration: |P| / V up to U_max; above it the chopper's resistor takes the rest with
    # a stiff droop CHOPPER_S (the voltage settles within |I_burnt| / CHOPPER_S of U_max),
    # but at most all the train regenerates: its current never reverses (the resistor
    # burns the train's own surplus, never energy from the line)
    u_max = model.u_regen_max_v
    i_chop = -p / vt_safe - CHOPPER_S * (vt - u_max)
    chop = ~load & (p < 0) & (vt > u_max)
    silent = chop & (i_chop <= 0.0) & clip    # burning all it regenerates
    chop &= ~silent
    i_t = np.where(load, np.where(full, -p / vt_safe, -i_lim * frac),
                   np.where(chop, i_chop, np.where(silent, 0.0, -p / vt_safe)))
    fading = load & ~full & (vt > model.u_zero_v)
    # for the Jacobian a constant-power load is taken as the conductance P / V^2 (the
    # "admittance" iteration): positive, so the iteration matrix stays positive definite and
    # an infeasible demand drives the voltage down into the curtailment range instead of
    # away from it; regeneration keeps its exact derivative -|P| / V^2 (also positive)
    # Where the load's negative conductance is small beside the node's conductor
    # conductance (``g_diag``), the exact derivative is kept for quadratic convergence.
    exact = p / vt_safe**2
    d_regen = np.where(chop, p / vt_safe**2 - CHOPPER_S,
                       np.where(silent, 0.0, p / vt_safe**2))
    # Exact (negative) slopes only once the iteration is local (its last update was small):
    # far from the solution, and beyond a maximum-power point, they can make it cycle.
    # And only while the devices that ground the network (conducting diodes, inverters,
    # choppers) hold at least twice the negative conductance kept: with every diode
    # blocked and the choppers silent, a few weak ones could make the iteration matrix
    # indefinite (its common mode) and send the iteration the wrong way.
    # A converter at its power cap taking power from the line (an inverter, a charging
    # ESS) is a constant-power sink too: its slope is taken the same way (admittance, or
    # exact where kept), else the iteration converges only linearly while it is capped
    # (by about 2 P_cap / V^2 over its node's conductance an iteration: 0.085 for the
    # example's 921 kW inverter, 5-10 iterations more a step).
    near = np.zeros((len(v), 1), dtype=bool) if local is None else local[:, None]
    n_e = model.n_ess
    ve = v[:, n_s:n_s + n_e]
    if model.ess is not None:
        ess = model.ess
        cap_c, cap_d = (caps[..., 0], caps[..., 1]) if caps is not None else (ess.p_max_w,) * 2
    if g_diag is not None:
        cand = load & full & (exact < 0.5 * g_diag) & near
        sink_s = _capped_sink(vs, model.inv_on_v, model.inv_droop_ohm, model.inv_max_w)
        cand_s = (sink_s > 0.0) & near
        sink_e = (_capped_sink(ve, ess.v_ch, ess.droop_ohm, cap_c) if model.ess is not None
                  else np.zeros((len(v), 0)))
        cand_e = (sink_e > 0.0) & near
        # the ground: conducting diodes, inverters (but those that are candidates), and
        # regenerating trains and choppers
        g_ground = (np.maximum(-(d_diode + np.where(cand_s, 0.0, d_inv)), 0.0).sum(axis=1)
                    + np.maximum(-np.where(load, 0.0, d_regen), 0.0).sum(axis=1))
        negative = (np.where(cand_s, sink_s, 0.0).sum(axis=1)
                    + np.where(cand_e, sink_e, 0.0).sum(axis=1)
                    + np.where(cand, exact, 0.0).sum(axis=1))
        grounded = (g_ground > 2.0 * negative)[:, None]
        keep, keep_s, keep_e = cand & grounded, cand_s & grounded, cand_e & grounded
        d_inv = np.where(keep_s, sink_s, d_inv)
    else:
        keep = np.zeros_like(exact, dtype=bool)
        keep_e, sink_e = None, None
    d_s = d_diode + d_inv
    exact = np.where(keep, exact, -exact)
    d_t = np.where(load, np.where(full, exact, np.where(fading, -i_lim / span, 0.0)),
                   d_regen)
    # cross bonds: plain junctions
    bonds = np.zeros((len(v), n_sub - n_s - n_e))
    if model.ess is None:
        return (np.concatenate([i_s, bonds, i_t], axis=1),
                np.concatenate([d_s, bonds, d_t], axis=1))
    i_c, d_c = _threshold_device(ve, ess.v_ch, ess.droop_ohm, cap_c, -1.0)
    i_d, d_d = _threshold_device(ve, ess.v_dis, ess.droop_ohm, cap_d, +1.0)
    if keep_e is not None:
        d_c = np.where(keep_e, sink_e, d_c)
    return (np.concatenate([i_s, i_c + i_d, bonds, i_t], axis=1),
            np.concatenate([d_s, d_c + d_d, bonds, d_t], axis=1))


# the parameters in which two models without storage may differ and still share the
# solutions of steps (solve's ``base``): the inverters'
_INVERTER_FIELDS = frozenset({"inv_on_v", "inv_max_w", "inv_droop_ohm", "inv_eta"})


def _same_but_inverters(a: NetworkModel, b: NetworkModel) -> bool:
    """Whether two models without storage differ in their inverters only (the conductors,
    substations, trains' limits and everything else the same)."""
    if a.ess is not None or b.ess is not None:
        return False
    for f in fields(NetworkModel):
        if f.name in _INVERTER_FIELDS:
            continue
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
            if not (isinstance(x, np.ndarray) and isinstance(y, np.ndarray)
                    and x.shape == y.shape and np.array_equal(
                        x, y, equal_nan=x.dtype.kind == "f" and y.dtype.kind == "f")):
                return False
        elif x != y:
            return False
    return True


def shared_steps(model: NetworkModel, base_model: NetworkModel, base: NetworkResult
                 ) -> np.ndarray:
    """The steps (bool per step) whose solution under ``base_model`` (``base``) also
    solves ``model``, a model that differs from it in its inverters only
    (:func:`_same_but_inverters`): where every inverter passes the same current (within
    ``TOL_A``, the solver's own balance test) at the base's substation voltages under both
    models' laws (:func:`_threshold_device`; an inverter that is off under both, or
    passes less than either power cap, sees no change), the node balances of the step
    are those of the base's solution, residual for residual; and where an inverter's
    efficiency differs (one added or removed) it passes no current (within ``TOL_A``), so
    that the AC powers are the base's too. None of them where the models differ in
    more."""
    if not _same_but_inverters(model, base_model):
        return np.zeros(len(base.p_loss_w), dtype=bool)
    return _shared(model, base_model, base)


def _shared(model: NetworkModel, base_model: NetworkModel, base: NetworkResult
            ) -> np.ndarray:
    """:func:`shared_steps` for models known to differ in their inverters only."""
    view, keep = _node_view(model)
    base_view, _ = _node_view(base_model)
    vs = base.v_sub_v[:, keep]
    i_new, _ = _threshold_device(vs, view.inv_on_v, view.inv_droop_ohm, view.inv_max_w, -1.0)
    i_old, _ = _threshold_device(vs, base_view.inv_on_v, base_view.inv_droop_ohm,
                                 base_view.inv_max_w, -1.0)
    idle = np.abs(i_old) <= TOL_A
    other_eta = view.inv_eta != base_view.inv_eta
    return np.all((np.abs(i_new - i_old) <= TOL_A) & (idle | ~other_eta), axis=1)


def _solve_from_base(model: NetworkModel, km: np.ndarray, track: np.ndarray,
                     p_demand_w: np.ndarray, base: tuple[NetworkModel, NetworkResult],
                     tol_v: float, max_iter: int, t_s: np.ndarray | None
                     ) -> NetworkResult | None:
    """:func:`solve` for a model without storage that differs from ``base``'s model in
    its inverters only (None otherwise): the steps whose solution the base's also is
    (:func:`shared_steps`) taken from it, the others solved. Equal to a fresh solve to the
    solver's tolerance: each taken step's balances are those the base converged to, which
    a fresh solve would reach to within ``tol_v``."""
    base_model, base_res = base
    if len(base_res.p_loss_w) != len(km) or not _same_but_inverters(model, base_model):
        return None
    rows = np.flatnonzero(~_shared(model, base_model, base_res))
    parts = {f: getattr(base_res, f) for f in NetworkResult.__dataclass_fields__}
    if len(rows):
        sub = solve(model, km[rows], track[rows] if np.ndim(track) else track,
                    p_demand_w[rows], tol_v=tol_v, max_iter=max_iter,
                    t_s=None if t_s is None else t_s[rows])
        for f in parts:
            merged = parts[f].copy()
            merged[rows] = getattr(sub, f)
            parts[f] = merged
    return NetworkResult(**parts)


def solve(model: NetworkModel, km: np.ndarray, track: np.ndarray, p_demand_w: np.ndarray,
          *, dt_s: float | None = None, tol_v: float = 1e-6, max_iter: int = 100,
          t_s: np.ndarray | None = None, e0_j: np.ndarray | None = None,
          cache: StepCache | None = None, periodic: bool = False,
          base: tuple[NetworkModel, NetworkResult] | None = None) -> NetworkResult:
    """Solve the network at every time step.

    km : train chainages [km] (steps, trains), NaN when out of service;
    track : 0 (up) or 1 (down) per train and step; p_demand_w : pantograph demand [W]
    (> 0 traction, < 0 regeneration before the resistor); dt_s : the step [s], needed with
    storage (its state of charge couples the steps); t_s : times, for messages;
    e0_j : stored energy of each ESS at the start [J] (default its soc_initial);
    cache : a :class:`StepCache` of these same inputs, kept across calls that differ only
    in ``e0_j`` (as the passes for a cyclic state of charge do); periodic : with the
    compiled kernel, seek the start the window ends with: with one ESS exactly
    (:func:`_solve_storage_one`), with several by laps round the window from ``e0_j``
    (:func:`_solve_storage_seq`; the caller checks the last lap's end).

    Without storage all steps are independent and solved together in chunks. With storage,
    windows of steps are solved together with each ESS's availability (room to charge,
    energy to discharge) as at the window's start; where a state of charge would leave its
    window, the steps before are kept, the step that saturates is solved again with the
    ESS's power cut to what fits, and the next window starts after it. With the compiled
    kernel, the same rule by a cheaper route: a run solved step by step in one call
    (:func:`_solve_storage_seq`, every ESS followed), and with one ESS a window whose
    passes share ``cache`` by the walk of :func:`_solve_storage_one`.

    ``base`` (model, result): the same steps solved for a model that differs from this
    one in its inverters only (a plan beside the plan perturbed): its steps' solutions
    are taken where they solve this model too, and only the others solved
    (:func:`_solve_from_base`); ignored for any other model.
    """
    if base is not None and model.ess is None:
        reused = _solve_from_base(model, km, track, p_demand_w, base, tol_v, max_iter, t_s)
        if reused is not None:
            return reused
    full, (model, keep) = model, _node_view(model)
    km = np.asarray(km, dtype=float)
    p = np.where(np.isfinite(km), np.asarray(p_demand_w, dtype=float), 0.0)
    x = np.where(np.isfinite(km), km * 1e3, model.x_m[0])
    on = np.isfinite(km)
    track = np.where(on, np.asarray(track, dtype=int) * np.ones_like(km, dtype=int),
                     IDLE_TRACK)
    if model.ess is None and _use_kernel():
        return _expand(_solve_plain_compiled(model, x, track, p, on, tol_v, max_iter, t_s),
                       full, keep)
    if model.ess is None:
        parts = [_solve_compact(model, x[s:s + CHUNK_STEPS], track[s:s + CHUNK_STEPS],
                                p[s:s + CHUNK_STEPS], on[s:s + CHUNK_STEPS], tol_v, max_iter,
                                s, t_s)
                 for s in range(0, len(x), CHUNK_STEPS)]
        return _expand(_join(parts), full, keep)
    if dt_s is None:
        raise ValueError("dt_s is needed to follow the ESS state of charge")
    if model.n_ess == 1 and _use_kernel():
        if (cache is None or (not periodic and cache.known is None)
                or len(x) != cache.period):
            # a run solved once (a day, a window repeated): step by step
            res = _solve_storage_seq(model, x, track, p, dt_s, tol_v, max_iter, t_s, e0_j)
            if cache is not None:
                cache.solved_steps += len(x)
            return _expand(res, full, keep)
        res = _solve_storage_one(model, x, track, p, dt_s, tol_v, max_iter, t_s, e0_j,
                                 cache, periodic)
        if res is not None:
            return _expand(res, full, keep)
    elif _use_kernel():
        # several ESS: step by step; a periodic window up to STORAGE_LAPS laps round it
        # (each from where the one before ended: see _solve_chunk_compiled), whose last
        # lap simulate_fleet checks and, where it has not closed, follows by its passes
        info = np.zeros(model.n_ess + 1)
        res = _solve_storage_seq(model, x, track, p, dt_s, tol_v, max_iter, t_s, e0_j,
                                 laps=STORAGE_LAPS if periodic else 1, info=info)
        if cache is not None:
            cache.solved_steps += len(x) + int(info[-1])
        return _expand(res, full, keep)
    cache = cache or StepCache(len(x))
    res = _solve_with_storage(model, x, track, p, dt_s, tol_v, max_iter, t_s, e0_j, cache)
    return _expand(_masked(res, on), full, keep)


def _masked(res: NetworkResult, on: np.ndarray) -> NetworkResult:
    """NaN voltages for the trains out of service."""
    fields = {f: getattr(res, f) for f in NetworkResult.__dataclass_fields__}
    fields["v_train_v"] = np.where(on, fields["v_train_v"], np.nan)
    return NetworkResult(**fields)


_TRAIN_FIELDS = ("v_train_v", "p_demand_w", "p_train_w", "p_resistor_w", "p_curtailed_w")


def _solve_compact(model: NetworkModel, x: np.ndarray, track: np.ndarray, p: np.ndarray,
                   on: np.ndarray, tol_v: float, max_iter: int, offset: int | np.ndarray,
                   t_s: np.ndarray | None, caps: np.ndarray | None = None,
                   v0: np.ndarray | None = None, plan: bool = False) -> NetworkResult:
    """Solve a chunk with only as many train nodes as the chunk has trains in service at
    once: each step's trains in service come first, the rest are dropped (they draw
    nothing); results are put back in the trains' own columns (NaN voltage, zero power
    for trains out of service). ``caps``: every ESS's charge and discharge caps (ESS, 2)
    [W], the same at every step (default their ratings); ``v0``: node voltages to start
    from (steps, nodes) [V] (NaN for a train out of service). Without either, the warm
    starts of :func:`_two_pass`; with storage (``caps``), cold or from ``v0``."""
    n_steps, n_tr = x.shape
    width = int(on.sum(axis=1).max()) if n_tr else 0
    if _use_kernel() and (v0 is None or width == n_tr):
        # the kernel takes each step's trains in service itself (``width``)
        steps = np.asarray(offset) if np.ndim(offset) else offset + np.arange(n_steps)
        stacked = None if caps is None else np.broadcast_to(caps, (n_steps, *caps.shape))
        warm_plan = (caps is None and v0 is None) or (plan and v0 is None)
        return _solve_chunk_compiled(
            model, x, track, p, tol_v, max_iter, steps, t_s, stacked,
            None if v0 is None else np.where(np.isfinite(v0), v0,
                                             0.98 * float(np.min(model.u0_v))),
            False, plan=_warm_plan(n_steps) if warm_plan else None,
            width=np.full(n_steps, width, dtype=np.int64))

    def run(x: np.ndarray, track: np.ndarray, p: np.ndarray,
            start: np.ndarray | None) -> NetworkResult:
        if start is None and caps is None:
            return _two_pass(model, x, track, p, tol_v, max_iter, offset, t_s)
        stacked = None if caps is None else np.broadcast_to(caps, (n_steps, *caps.shape))
        if plan and start is None and _use_kernel():   # the warm starts of _two_pass
            steps = np.asarray(offset) if np.ndim(offset) else offset + np.arange(n_steps)
            return _solve_chunk_compiled(model, x, track, p, tol_v, max_iter, steps, t_s,
                                         stacked, None, False, plan=_warm_plan(n_steps))
        if start is not None:
            start = np.where(np.isfinite(start), start, 0.98 * float(np.min(model.u0_v)))
        return _solve_chunk(model, x, track, p, tol_v, max_iter, offset, t_s, stacked,
                            v0=start)

    if width == n_tr:
        return _masked(run(x, track, p, v0), on)
    order = np.argsort(~on, axis=1, kind="stable")[:, :width]
    x, track, p = (np.take_along_axis(a, order, axis=1) for a in (x, track, p))
    if v0 is not None:
        n_b = model.n_bond
        v0 = np.concatenate([v0[:, :n_b], np.take_along_axis(v0[:, n_b:], order, axis=1)],
                            axis=1)
    res = run(x, track, p, v0)
    fields = {f: getattr(res, f) for f in NetworkResult.__dataclass_fields__}
    rows = np.arange(n_steps)[:, None]
    for f in _TRAIN_FIELDS:
        full = np.full((n_steps, n_tr), np.nan if f == "v_train_v" else 0.0)
        full[rows, order] = fields[f]
        fields[f] = full
    fields["v_train_v"] = np.where(on, fields["v_train_v"], np.nan)
    return NetworkResult(**fields)


def _solve_plain_compiled(model: NetworkModel, x: np.ndarray, track: np.ndarray,
                          p: np.ndarray, on: np.ndarray, tol_v: float, max_iter: int,
                          t_s: np.ndarray | None) -> NetworkResult:
    """Every step of a run without storage in one call of the kernel: the chunks of
    ``CHUNK_STEPS`` of :func:`solve`, each with its own number of train nodes (the most
    trains in service at once in it, :func:`_solve_compact`) and the warm starts of
    :func:`_two_pass` within it (:func:`_warm_plan`), the same iteration step by step."""
    n_steps, n_tr = x.shape
    counts = on.sum(axis=1)
    width = np.zeros(n_steps, dtype=np.int64)
    orders, srcs = [], []
    for s in range(0, n_steps, CHUNK_STEPS):
        e = min(s + CHUNK_STEPS, n_steps)
        width[s:e] = counts[s:e].max() if n_tr else 0
        order, src = _warm_plan(e - s)
        orders.append(order + s)
        srcs.append(np.where(src >= 0, src + s, -1))
    plan = ((np.concatenate(orders), np.concatenate(srcs)) if orders
            else (np.zeros(0, dtype=np.int64), np.zeros((0, 2), dtype=np.int64)))
    return _solve_chunk_compiled(model, x, track, p, tol_v, max_iter, 0, t_s, None, None,
                                 False, plan=plan, width=width)


def _two_pass(model: NetworkModel, x: np.ndarray, track: np.ndarray, p: np.ndarray,
              tol_v: float, max_iter: int, offset: int | np.ndarray,
              t_s: np.ndarray | None) -> NetworkResult:
    """Solve every other step, then the steps in between starting from the mean of their
    neighbours' solutions (consecutive steps differ little, so these converge in fewer
    iterations); the every-other steps are solved the same way, recursively."""
    n_steps = len(x)
    steps = np.asarray(offset) if np.ndim(offset) else offset + np.arange(n_steps)
    if _use_kernel():
        return _solve_chunk_compiled(model, x, track, p, tol_v, max_iter, steps, t_s, None,
                                     None, False, plan=_warm_plan(n_steps))
    if n_steps < WARM_START_MIN_STEPS:
        return _solve_chunk(model, x, track, p, tol_v, max_iter, steps, t_s, None)
    ev, od = slice(0, None, 2), slice(1, None, 2)
    # the even steps the same way, recursively (every 4th first, then every 2nd, ...)
    first = _two_pass(model, x[ev], track[ev], p[ev], tol_v, max_iter, steps[ev], t_s)
    v_even = first.v_nodes
    n_odd = len(range(1, n_steps, 2))
    nxt = np.minimum(np.arange(n_odd) + 1, len(v_even) - 1)
    v0 = 0.5 * (v_even[:n_odd] + v_even[nxt])
    v0 = np.where(np.isfinite(v0), v0, 0.98 * float(np.min(model.u0_v)))
    second = _solve_chunk(model, x[od], track[od], p[od], tol_v, max_iter, steps[od], t_s,
                          None, v0=v0)
    fields = {}
    for f in NetworkResult.__dataclass_fields__:
        a, b = getattr(first, f), getattr(second, f)
        out = np.empty((n_steps, *a.shape[1:]), dtype=a.dtype)
        out[ev], out[od] = a, b
        fields[f] = out
    return NetworkResult(**fields)


def _join(parts: list[NetworkResult]) -> NetworkResult:
    return NetworkResult(*(np.concatenate([getattr(r, f) for r in parts])
                           for f in NetworkResult.__dataclass_fields__))


def _slice(res: NetworkResult, a: int, b: int) -> NetworkResult:
    return NetworkResult(*(getattr(res, f)[a:b] for f in NetworkResult.__dataclass_fields__))


def _stored_after(ess: EssModel, e_j: np.ndarray, p_ess_w: np.ndarray, dt_s: float
                  ) -> np.ndarray:
    """Stored energy after each step [J]: charging stores eta_c P dt, discharging draws
    P dt / eta_d (P > 0 charging)."""
    de = np.where(p_ess_w > 0, ess.eta_c * p_ess_w, p_ess_w / ess.eta_d) * dt_s
    return e_j + np.cumsum(de, axis=0)


class StepCache:
    """Solutions of the steps of one window with storage, by step and storage
    availability.

    A step's solution depends only on its trains (positions, tracks, powers) and on each
    ESS's power caps, not on the stored energy itself (:func:`_device_currents`). The
    availabilities of the stacks (each ESS side open at its rating, or closed) are
    patterns; each is solved once for every step it is asked for, in blocks of
    ``STORAGE_FILL_STEPS`` (a steady-state window is one block: ``period`` steps; in a
    window repeated, step k and k + period are the same), in one batch as the network
    without storage is (:func:`_solve_compact`), and the stacks of every pass take their
    rows from there. Opening or closing a side changes nothing where it is idle: a
    pattern's step whose solution under a pattern solved already has the same ESS
    currents under both (within ``TOL_A``, the solver's own balance test; the solution is
    unique) is taken from there, so a pattern after the first costs only the steps where
    it differs. A saturating step's cut caps are kept by their exact value (:meth:`step`).
    """

    def __init__(self, period: int) -> None:
        self.period = max(int(period), 1)
        # pattern -> (every field for every step of the period, which steps are solved)
        self._stacks: dict[bytes, tuple[dict[str, np.ndarray], np.ndarray]] = {}
        self._steps: dict[tuple[int, bytes], NetworkResult] = {}
        self.solved_steps = 0     # steps the solver was asked for (statistics)
        self.borrowed_steps = 0   # steps taken from another pattern's solution
        # one ESS (network._solve_storage_one): the steps' solutions by caps pattern
        # (their stored energy, ESS voltage, cut caps and the batches that solved them)
        self.known: dict | None = None

    def stack(self, model: NetworkModel, x: np.ndarray, track: np.ndarray, p: np.ndarray,
              tol_v: float, max_iter: int, t_s: np.ndarray | None, k: int, end: int,
              caps: np.ndarray) -> NetworkResult:
        """Steps k..end-1 with the caps ``caps`` (ESS, 2) [W] at every step."""
        base = np.arange(k, end) % self.period
        key = caps.tobytes()
        entry = self._stacks.get(key)
        if entry is None or not entry[1][base].all():
            blocks = np.unique(base // STORAGE_FILL_STEPS)
            rows = np.concatenate([np.arange(b * STORAGE_FILL_STEPS,
                                             min((b + 1) * STORAGE_FILL_STEPS, self.period))
                                   for b in blocks])
            entry = self._fill(model, x, track, p, tol_v, max_iter, t_s, caps, rows)
        return NetworkResult(**{f: a[base] for f, a in entry[0].items()})

    def _fill(self, model: NetworkModel, x: np.ndarray, track: np.ndarray, p: np.ndarray,
              tol_v: float, max_iter: int, t_s: np.ndarray | None, caps: np.ndarray,
              rows: np.ndarray) -> tuple[dict[str, np.ndarray], np.ndarray]:
        """Steps ``rows`` of the window with the caps ``caps``: taken from a pattern solved
        there already where its solution holds for these caps too, the rest solved."""
        ess = model.ess
        key = caps.tobytes()
        entry = self._stacks.get(key)
        todo = rows if entry is None else rows[~entry[1][rows]]
        takes: list[tuple[np.ndarray, dict[str, np.ndarray]]] = []
        warm: dict[str, np.ndarray] | None = None      # a solution at every step to solve
        for other, (known, done) in self._stacks.items():
            if other == key or not len(todo):
                continue
            have = todo[done[todo]]
            ve = known["v_ess_v"][have]
            old = np.frombuffer(other, dtype=caps.dtype).reshape(caps.shape)

            def current(c: np.ndarray, ve: np.ndarray = ve) -> np.ndarray:
                return (_threshold_device(ve, ess.v_ch, ess.droop_ohm, c[:, 0], -1.0)[0]
                        + _threshold_device(ve, ess.v_dis, ess.droop_ohm, c[:, 1], 1.0)[0])
            same = np.all(np.abs(current(caps) - current(old)) <= TOL_A, axis=1)
            if len(have) == len(todo) and warm is None:
                warm = known
            if same.any():
                takes.append((have[same], known))
                todo = np.setdiff1d(todo, have[same], assume_unique=True)
                self.borrowed_steps += int(same.sum())
        res = None
        if len(todo):
            # a pattern's steps start from the solution of another where there is one (the
            # Newton iteration is then local from the first step), else cold
            start = None if warm is None else NetworkResult(
                **{f: a[todo] for f, a in warm.items()}).v_nodes
            on = track[todo] != IDLE_TRACK
            parts = [_solve_compact(model, x[todo[s:s + CHUNK_STEPS]],
                                    track[todo[s:s + CHUNK_STEPS]],
                                    p[todo[s:s + CHUNK_STEPS]], on[s:s + CHUNK_STEPS],
                                    tol_v, max_iter, todo[s:s + CHUNK_STEPS], t_s, caps,
                                    None if start is None else start[s:s + CHUNK_STEPS])
                     for s in range(0, len(todo), CHUNK_STEPS)]
            res = _join(parts)
            self.solved_steps += len(todo)
        if entry is None:
            like = res if res is not None else NetworkResult(**takes[0][1])
            entry = ({f: np.zeros((self.period, *getattr(like, f).shape[1:]),
                                  dtype=getattr(like, f).dtype)
                      for f in NetworkResult.__dataclass_fields__},
                     np.zeros(self.period, dtype=bool))
            self._stacks[key] = entry
        fields, done = entry
        for taken, known in takes:
            for f, a in fields.items():
                a[taken] = known[f][taken]
            done[taken] = True
        if res is not None:
            for f, a in fields.items():
                a[todo] = getattr(res, f)
            done[todo] = True
        return entry

    def step(self, model: NetworkModel, x: np.ndarray, track: np.ndarray, p: np.ndarray,
             tol_v: float, max_iter: int, t_s: np.ndarray | None, k: int,
             caps: np.ndarray, v0: np.ndarray | None = None) -> NetworkResult:
        """Step k alone with the caps ``caps`` (ESS, 2) [W], from the node voltages
        ``v0`` (1, nodes) [V] (its solution with the stack's caps: close to this one)."""
        key = (k % self.period, caps.tobytes())
        res = self._steps.get(key)
        if res is None:
            if v0 is not None:   # a train out of service has no voltage (NaN)
                v0 = np.where(np.isfinite(v0), v0, 0.98 * float(np.min(model.u0_v)))
            # one step alone: the compiled kernel where there is one, else the dense
            # solve, which costs less per iteration than the chain elimination's set-up
            # (the same Newton iteration; 5.4 against 9.3 ms a step on the example,
            # solutions within 1.3e-10 V)
            res = self._steps[key] = _solve_chunk(model, x[k:k + 1], track[k:k + 1],
                                                  p[k:k + 1], tol_v, max_iter, k, t_s,
                                                  caps[None], dense=not _use_kernel(),
                                                  v0=v0)
            self.solved_steps += 1
        return res


def _solve_with_storage(model: NetworkModel, x: np.ndarray, track: np.ndarray,
                        p: np.ndarray, dt_s: float, tol_v: float, max_iter: int,
                        t_s: np.ndarray | None, e0_j: np.ndarray | None,
                        cache: StepCache) -> NetworkResult:
    """Steps solved in stacks of ``STORAGE_WINDOW`` with each ESS's availability as at
    the stack's start (see :func:`solve`); every step's solution is taken from ``cache``
    where it was solved already with the same availability."""
    ess = model.ess
    e = ess.e0_j.copy() if e0_j is None else np.asarray(e0_j, dtype=float).copy()
    slack = 1e-9 * ess.e_max_j
    parts: list[NetworkResult] = []
    k, n_steps = 0, len(x)
    while k < n_steps:
        end = min(k + STORAGE_WINDOW, n_steps)
        caps = np.stack([np.where(e < ess.e_max_j - slack, ess.p_max_w, 0.0),
                         np.where(e > ess.e_min_j + slack, ess.p_max_w, 0.0)], axis=-1)
        res = cache.stack(model, x, track, p, tol_v, max_iter, t_s, k, end, caps)
        after = _stored_after(ess, e, res.p_ess_w, dt_s)
        bad = np.flatnonzero(((after > ess.e_max_j + slack) | (after < ess.e_min_j - slack))
                             .any(axis=1))
        # a storage that started the stack full (or empty) has its charging (discharging)
        # closed for the whole stack: once it has left that bound, the rest of the stack
        # is solved again with it open
        closed_c, closed_d = caps[:, 0] == 0.0, caps[:, 1] == 0.0
        reopen = np.flatnonzero(((closed_c & (after < ess.e_max_j - slack))
                                 | (closed_d & (after > ess.e_min_j + slack))).any(axis=1))
        if len(reopen) and (not len(bad) or reopen[0] < bad[0]):
            j = int(reopen[0]) + 1
            parts.append(_with_stored(_slice(res, 0, j), np.vstack([e, after[:j - 1]])))
            e = after[j - 1]
            k += j
            continue
        j = int(bad[0]) if len(bad) else end - k
        if j:
            parts.append(_with_stored(_slice(res, 0, j), np.vstack([e, after[:j - 1]])))
            e = after[j - 1]
        if not len(bad):
            k = end
            continue
        # the saturating step again, its power cut to what fits in the window
        room_c = np.maximum(ess.e_max_j - e, 0.0) / (ess.eta_c * dt_s)
        room_d = np.maximum(e - ess.e_min_j, 0.0) * ess.eta_d / dt_s
        cap1 = np.stack([np.minimum(ess.p_max_w, room_c), np.minimum(ess.p_max_w, room_d)],
                        axis=-1)
        one = cache.step(model, x, track, p, tol_v, max_iter, t_s, k + j, cap1,
                         v0=res.v_nodes[j:j + 1])
        parts.append(_with_stored(one, e[None]))
        e = np.clip(_stored_after(ess, e, one.p_ess_w, dt_s)[-1], ess.e_min_j, ess.e_max_j)
        k += j + 1
    return _join(parts)


STORAGE_ROUNDS = 20   # rounds of solving the steps a state-of-charge walk asks for
STORAGE_LAPS = 6      # laps round a periodic window solved step by step (_solve_storage_one)


def _solve_storage_one(model: NetworkModel, x: np.ndarray, track: np.ndarray,
                       p: np.ndarray, dt_s: float, tol_v: float, max_iter: int,
                       t_s: np.ndarray | None, e0_j: np.ndarray | None, cache: StepCache,
                       periodic: bool) -> NetworkResult | None:
    """A window with one ESS, as :func:`_solve_with_storage` keeps it, from few solves:
    the window is first solved step by step from ``e0_j`` (:func:`_solve_storage_seq`,
    one compiled call, each step once with the caps its stored energy gives; periodic:
    up to ``STORAGE_LAPS`` laps round the window, each from where the one before ended,
    a step solved again only where its caps differ from the lap before's and its ESS
    current with them too, a lap that touched neither bound followed by one started
    past the room to the bound it drifts to; done where a lap ends where it began, to
    1e-9 of the capacity). Those solutions are kept by caps pattern (each side open or
    closed, or cut to the room left) in ``cache``. The state of charge is then walked
    through the window
    (:func:`essize._netkernel.soc_walk`), and only the steps where the walk meets caps
    whose solution is not known (nor equal to a known one: the same ESS current under
    both caps) are solved, the walk repeated with their energies until it asks for no
    new step. A step's solution depends on the caps only, not on the stored energy
    (:class:`StepCache`), so this is the same run. ``periodic``: start from the energy e0
    the window ends with (bisection on the walk, whose end rises with e0 at a slope of at
    most 1, :func:`essize._netkernel.periodic_start`), exact where the walk is: the
    storage's own solutions of every step it needs are solved (and the result checked by
    :func:`simulate_fleet`). None where the walk does not settle (then the general path)."""
    ess = model.ess
    n = len(x)
    p_max = float(ess.p_max_w[0])
    scal = (p_max, float(ess.e_min_j[0]), float(ess.e_max_j[0]), float(ess.eta_c[0]),
            float(ess.eta_d[0]), float(dt_s), float(1e-9 * ess.e_max_j[0]),
            float(ess.v_ch[0]), float(ess.v_dis[0]), float(ess.droop_ohm[0]), KINK_V, TOL_A)
    e0 = float(ess.e0_j[0] if e0_j is None else np.asarray(e0_j, dtype=float).reshape(-1)[0])
    on = track != IDLE_TRACK
    known = cache.known
    if known is None:
        # by pattern 2 (charging open) + (discharging open), and 4 (cut to the room left)
        known = cache.known = {"mask": np.zeros((n, 5), dtype=bool), "de": np.zeros((n, 5)),
                               "ve": np.zeros((n, 5)), "cut": np.zeros((n, 2)), "batches": []}
        # periodic: twice round the window, the second lap from where the first ended
        # (only the steps whose caps differ solved again): where the storage forgets its
        # start (it fills or empties), the second lap ends where it began
        info = np.zeros(2)
        res, caps = _solve_storage_seq(model, x, track, p, dt_s, tol_v, max_iter, t_s,
                                       np.array([e0]), caps_out=True,
                                       laps=STORAGE_LAPS if periodic else 1,
                                       info=info)
        cache.solved_steps += n + int(info[1])
        e = res.e_ess_j[:, 0]
        if periodic and abs(info[0] - e[0]) <= 1e-3 * PERIODIC_TOL * scal[2]:
            cache.known = None     # a later pass (another start) solves the window again
            return res
        slack = scal[6]
        pat_c = np.where(e < scal[2] - slack, p_max, 0.0)
        pat_d = np.where(e > scal[1] + slack, p_max, 0.0)
        cut = (caps[:, 0] != pat_c) | (caps[:, 1] != pat_d)
        slot = np.where(cut, 4, 2 * (pat_c > 0) + (pat_d > 0))
        _keep_solutions(known, ess, dt_s, np.arange(n), slot, caps, res)
    caps = np.empty((n, 2))
    kind = np.empty(n, dtype=np.int64)
    src = np.empty(n, dtype=np.int64)
    e_s = np.empty(n)
    need = np.empty(n, dtype=bool)
    args = (known["mask"], known["de"], known["ve"], known["cut"], *scal)
    for _ in range(STORAGE_ROUNDS):
        if periodic:
            e0 = float(_netkernel.periodic_start(*args, 1e-3 * PERIODIC_TOL * scal[2], 200))
        _netkernel.soc_walk(e0, *args, caps, kind, src, e_s, need)
        rows = np.flatnonzero(need)
        if not len(rows):
            break
        # from a solution of the step known already (the Newton iteration then local)
        v0 = _known_nodes(known, rows)
        v0 = np.where(np.isfinite(v0), v0, 0.98 * float(np.min(model.u0_v)))
        solved = _masked(_solve_chunk(model, x[rows], track[rows], p[rows], tol_v, max_iter,
                                      rows, t_s, caps[rows][:, None, :], v0=v0), on[rows])
        cache.solved_steps += len(rows)
        _keep_solutions(known, ess, dt_s, rows, kind[rows], caps[rows], solved)
    else:
        return None
    # every step's result from the batch that solved the slot it takes (the last, for a cut)
    batches = known["batches"]
    out = {f: getattr(batches[0][2], f).copy() for f in NetworkResult.__dataclass_fields__}
    for rows, slot, res in batches[1:]:
        take = src[rows] == slot
        if take.any():
            for f, a in out.items():
                a[rows[take]] = getattr(res, f)[take]
    cache.borrowed_steps += int((src != kind).sum())
    out["e_ess_j"] = e_s[:, None].copy()
    return NetworkResult(**out)


def _known_nodes(known: dict, rows: np.ndarray) -> np.ndarray:
    """Node voltages (rows, nodes) [V] of a solution known at each of the steps ``rows``
    (the last batch's that solved the step)."""
    v0 = np.full((len(rows), known["batches"][0][2].v_nodes.shape[1]), np.nan)
    where = np.full(known["mask"].shape[0], -1)
    where[rows] = np.arange(len(rows))
    for b_rows, _slot, res in known["batches"]:
        at = where[b_rows]
        hit = at >= 0
        if hit.any():
            v0[at[hit]] = res.v_nodes[hit]
    return v0


def _keep_solutions(known: dict, ess: EssModel, dt_s: float, rows: np.ndarray,
                    slot: np.ndarray, caps: np.ndarray, res: NetworkResult) -> None:
    """Keep the solutions ``res`` of steps ``rows`` in their slots of ``known`` (caps
    pattern 0-3, or 4 cut with ``caps`` [W]): the energy each stores in a step
    (eta_c P dt charging, P dt / eta_d discharging, P > 0 charging) [J], the ESS voltage
    [V] and the batch itself (its fields, taken at the end)."""
    pe = res.p_ess_w[:, 0]
    known["de"][rows, slot] = np.where(pe > 0, ess.eta_c[0] * pe, pe / ess.eta_d[0]) * dt_s
    known["ve"][rows, slot] = res.v_ess_v[:, 0]
    known["mask"][rows, slot] = True
    cut = slot == 4
    known["cut"][rows[cut]] = caps[cut]
    known["batches"].append((rows, slot, res))


def _with_stored(res: NetworkResult, e_start: np.ndarray) -> NetworkResult:
    fields = {f: getattr(res, f) for f in NetworkResult.__dataclass_fields__}
    fields["e_ess_j"] = e_start
    return NetworkResult(**fields)


def _solve_chunk(model: NetworkModel, x: np.ndarray, track: np.ndarray, p: np.ndarray,
                 tol_v: float, max_iter: int, offset: int, t_s: np.ndarray | None,
                 caps: np.ndarray | None, dense: bool = False,
                 v0: np.ndarray | None = None, clip: bool = False) -> NetworkResult:
    """Newton-Raphson on a stack of steps, every law evaluated in its current state.

    Two passes for the braking choppers: the first solves with their law unlimited
    (``clip=False``: a chopper regulating at U_max may then burn energy from the line),
    which keeps every step's solution unique and the iteration quick; the steps where a
    chopper did burn energy from the line (the line held above its V* by a substation
    whose no-load voltage exceeds U_max, or by another braking train) are solved again,
    from there, with the limit (``clip=True``: it burns at most its train's own
    regenerated power; the update stopped at each train's V* corner).

    ``offset``: the global index of the first step, or an array of every step's global
    index (for messages); ``v0``: initial node voltages (default just below U_0).

    The linear systems are solved by eliminating the trains along the conductor chains
    (:mod:`essize.chains`); ``dense=True`` uses ``np.linalg.solve`` on the full matrix
    instead (the benchmark's baseline).

    A blocked diode or idle ESS leaves its node without a path to ground, so the Jacobian
    (not the residual) gets a conductance ``REGULARISE_S`` there to stay invertible; the
    update is limited to a trust radius (at most ``MAX_STEP_V``, halved whenever an update
    reverses the previous one) and keeps voltages positive. Converged when the largest
    update of a step is below ``tol_v``, or every node's current balances to ``TOL_A``.
    """
    if not dense and _use_kernel():
        return _solve_chunk_compiled(model, x, track, p, tol_v, max_iter, offset, t_s, caps,
                                     v0, clip)
    return _solve_chunk_numpy(model, x, track, p, tol_v, max_iter, offset, t_s, caps,
                              dense, v0, clip)


def _solve_chunk_numpy(model: NetworkModel, x: np.ndarray, track: np.ndarray, p: np.ndarray,
                       tol_v: float, max_iter: int, offset: int, t_s: np.ndarray | None,
                       caps: np.ndarray | None, dense: bool, v0: np.ndarray | None,
                       clip: bool) -> NetworkResult:
    """The batched NumPy iteration of :func:`_solve_chunk` (the reference)."""
    n_steps, n_tr = x.shape
    n_sub = model.n_bond
    n = n_sub + n_tr
    ops = (_DenseOps(_conductance_matrix(model, x, track), n_sub) if dense
           else Chains.build(model.bond_x_m, x, track, model.r_track_ohm_per_m,
                             MIN_SPACING_M, IDLE_TRACK))
    v = _start(model, n_steps, n) if v0 is None else np.array(v0, dtype=float)
    iterations = np.zeros(n_steps, dtype=int)
    g_diag = ops.train_diag
    floats, level = _floating(model, p, caps)     # solved as they are: no current flows
    v[floats] = level[:, None]
    active = np.setdiff1d(np.arange(n_steps), floats)
    # a warm start (from the neighbouring steps) is taken as local from the first iteration
    last = np.full(n_steps, np.inf if v0 is None else 0.5 * LOCAL_V)
    radius = np.full(n_steps, MAX_STEP_V)
    dv_prev = np.zeros((n_steps, n))
    cur_ops, cur_active = ops, np.arange(n_steps)   # the operators of the steps iterating
    for _ in range(max_iter):
        if not len(active):
            break
        every = len(active) == n_steps
        if len(active) != len(cur_active):   # fewer steps: narrow the last selection
            cur_ops = subset(cur_ops, np.searchsorted(cur_active, active))
            cur_active = active
        ga = cur_ops
        va, pa = (v, p) if every else (v[active], p[active])
        ca = caps if (every or caps is None) else caps[active]
        i_dev, di = _device_currents(model, va, pa, n_sub,
                                     g_diag if every else g_diag[active], ca,
                                     last[active] < LOCAL_V, clip)
        f = ga.matvec(va) - i_dev
        # a step whose every node balances to TOL_A has converged (this also ends the slow,
        # linear approach to a rounded corner, as at no load)
        balanced = np.abs(f).max(axis=1) <= TOL_A
        if balanced.any():
            keep = ~balanced
            active, va, pa, f, i_dev, di = (active[keep], va[keep], pa[keep], f[keep],
                                            i_dev[keep], di[keep])
            ga = cur_ops = subset(ga, keep)
            cur_active = active
            ca = None if ca is None else ca[keep]
            if not len(active):
                break
        di[:, :n_sub] = np.where(di[:, :n_sub] == 0.0, -REGULARISE_S, di[:, :n_sub])
        dv, radius[active] = _trust_region(ga.solve(-di, -f), va, dv_prev[active],
                                           radius[active])
        dv *= _stop_at_corners(model, va, dv, pa, clip)[:, None]
        v[active] = va + dv
        dv_prev[active] = dv
        iterations[active] += 1
        last[active] = np.abs(dv).max(axis=1)
        active = active[last[active] > tol_v]
        if not len(active):
            break
    else:
        # the last update may have balanced the remaining steps: check before failing
        i_dev, _ = _device_currents(model, v[active], p[active], n_sub, None,
                                    None if caps is None else caps[active], None, clip)
        f = subset(ops, active).matvec(v[active]) - i_dev
        active = active[np.abs(f).max(axis=1) > TOL_A]
    def again(rows: np.ndarray, start: np.ndarray | None, limit: bool) -> None:
        """Solve some steps again (in place), from ``start`` (None: cold)."""
        steps = np.asarray(offset).reshape(-1)[rows] if np.ndim(offset) else offset + rows
        res = _solve_chunk(model, x[rows], track[rows], p[rows], tol_v, max_iter, steps,
                           t_s, None if caps is None else caps[rows], dense, v0=start,
                           clip=limit)
        v[rows] = res.v_nodes
        iterations[rows] += res.iterations

    if len(active) and v0 is not None:
        # a warm start (exact slopes from the first iteration) can cycle where the state
        # of a device changes between neighbouring steps: those steps again, cold
        again(active, None, clip)
        active = active[:0]
    if len(active):
        _not_converged(offset, int(active[0]), t_s, max_iter)
    if not clip:   # the steps where a chopper burnt energy from the line, with the limit
        vt = v[:, n_sub:]
        i_chop = -p / np.maximum(vt, 1.0) - CHOPPER_S * (vt - model.u_regen_max_v)
        drew = np.flatnonzero(((p < 0) & (vt > model.u_regen_max_v) & (i_chop < 0.0))
                              .any(axis=1))
        if len(drew):
            again(drew, v[drew], True)
    return _results(model, ops, v, p, iterations, caps)


_KERNEL = [True]   # the compiled per-step Newton (essize._netkernel) where numba is there


def _use_kernel() -> bool:
    return _netkernel.AVAILABLE and _KERNEL[0]


@contextmanager
def reference_path():
    """Within this block, the network is solved by the batched NumPy iteration (the
    reference the compiled kernel is tested against) even where numba is installed."""
    before = _KERNEL[0]
    _KERNEL[0] = False
    try:
        yield
    finally:
        _KERNEL[0] = before


def _kernel_model(model: NetworkModel) -> tuple:
    """The model's arrays and constants as the kernel takes them (essize._netkernel),
    computed once per model (kept on it: a frozen model's arrays are not changed)."""
    known = model.__dict__.get("_kernel_args")
    if known is not None:
        return known
    bond_x = model.bond_x_m
    order_b = np.argsort(bond_x, kind="stable")
    ess = model.ess
    empty = np.zeros(0)
    e_ch, e_dis, e_droop = ((empty,) * 3 if ess is None
                            else (ess.v_ch.astype(float), ess.v_dis.astype(float),
                                  ess.droop_ohm.astype(float)))
    consts = np.array([KINK_V, REGULARISE_S, LOCAL_V, TOL_A, CHOPPER_S, MAX_STEP_V,
                       MIN_SPACING_M, 1.0 / (model.r_track_ohm_per_m * MIN_SPACING_M)])
    def f(a: np.ndarray, dtype: type = float) -> np.ndarray:
        return np.require(np.array(a, dtype=dtype), dtype, ["C", "W"])

    args = (f(bond_x[order_b], dtype=float), f(order_b, dtype=np.int64),
            int(np.flatnonzero(order_b == 0)[0]), len(model.x_m), model.n_ess,
            f(model.u0_v, dtype=float), f(model.r_ohm, dtype=float),
            f(model.inv_on_v, dtype=float), f(model.inv_max_w, dtype=float),
            f(model.inv_droop_ohm, dtype=float), f(e_ch), f(e_dis), f(e_droop),
            float(model.r_track_ohm_per_m), float(model.u_regen_max_v),
            float(model.u_full_v), float(model.u_zero_v), consts,
            f(model.r_loss_ohm, dtype=float), f(model.inv_eta, dtype=float))
    object.__setattr__(model, "_kernel_args", args)
    return args


def _step_levels(model: NetworkModel, p: np.ndarray, caps: np.ndarray | None,
                 followed: bool) -> np.ndarray:
    """The floating levels of the steps as :func:`essize._netkernel.solve_steps` takes
    them (T, 4) [V], NaN where a step does not float (:func:`_floating`): with the caps
    ``caps`` of every step; ``followed`` (each step's caps found in the kernel): with one
    ESS by caps pattern, 2 (charging open) + (discharging open); with several, in column 0
    the level with every ESS closed (the kernel checks each ESS's current there under the
    caps it gives the step)."""
    n_steps, n_e = len(p), model.n_ess
    lev = np.full((n_steps, 4), np.nan)
    if not followed:
        floats, level = _floating(model, p, caps)
        lev[floats] = level[:, None]
    elif n_e == 1:
        p_max = model.ess.p_max_w
        patterns = [np.stack([p_max * a, p_max * b], axis=-1)
                    for a, b in ((0.0, 0.0), (0.0, 1.0), (1.0, 0.0), (1.0, 1.0))]
        for k, (floats, level) in enumerate(_floating_each(model, p, patterns)):
            lev[floats, k] = level
    else:
        floats, level = _floating(model, p, np.zeros((n_steps, n_e, 2)))
        lev[floats, 0] = level
    return lev


def _solve_chunk_compiled(model: NetworkModel, x: np.ndarray, track: np.ndarray,
                          p: np.ndarray, tol_v: float, max_iter: int, offset: int | np.ndarray,
                          t_s: np.ndarray | None, caps: np.ndarray | None,
                          v0: np.ndarray | None, clip: bool,
                          plan: tuple[np.ndarray, np.ndarray] | None = None,
                          seq: tuple | None = None, width: np.ndarray | None = None,
                          lev: np.ndarray | None = None) -> NetworkResult:
    """:func:`_solve_chunk` by the compiled per-step kernel (:mod:`essize._netkernel`):
    the same iteration step by step, the same results to rounding. ``plan``: the order
    of the steps and each one's two source steps whose mean it starts from (-1: cold),
    the warm starts of :func:`_two_pass` in one call (``v0`` then unused). ``seq``: every
    ESS followed step by step (:func:`_solve_storage_seq`), as (dt_s, e0_j (n_ess,),
    laps, info): ``laps`` above 1, the window again from where it ended (only the steps
    whose caps differ solved again), ``info`` (n_ess + 1,) None or filled with each
    ESS's energy at the end [J] and the number of steps solved again. ``width``:
    each step's number of train nodes, its trains in service first (:func:`_solve_compact`;
    the results in the trains' own columns, NaN voltage out of service; ``v0`` then in
    that order); default every train, in column order. ``lev``: the floating levels of
    the steps (T, 4) [V] if known (:func:`_floating`)."""
    n_steps, n_tr = x.shape
    n_b = model.n_bond
    n_e = model.n_ess
    xb, order_b, rank0, n_s, n_e, *rest, consts, r_loss, inv_eta = _kernel_model(model)
    if lev is None:
        lev = _step_levels(model, p, caps, seq is not None)
    mask = width is not None
    if width is None:
        width = np.full(n_steps, n_tr, dtype=np.int64)
    n = n_b + (int(width.max()) if n_steps else 0)
    if plan is not None:
        order, src = plan
        v = np.empty((n_steps, n))
        warm = src[:, 0] >= 0
    else:
        order, src = np.arange(n_steps), np.full((n_steps, 2), -1, dtype=np.int64)
        v = (np.empty((n_steps, n)) if v0 is None
             else np.array(v0, dtype=float, order="C", copy=True))
        warm = np.full(n_steps, v0 is not None)
    if caps is None:
        caps_k = np.zeros((n_steps, n_e, 2))
        if n_e:
            caps_k[:] = model.ess.p_max_w[None, :, None]
    elif seq is not None:   # the caller's array: each step's caps written there
        caps_k = caps
    else:
        caps_k = np.array(np.broadcast_to(caps, (n_steps, n_e, 2)), dtype=float, order="C")
    iterations = np.zeros(n_steps, dtype=np.int64)
    status = np.zeros(n_steps, dtype=np.int64)
    losses = np.empty(n_steps)
    e_out = np.zeros((n_steps, max(n_e, 1)))
    seq_k = np.zeros(4)
    ess_q = np.zeros((max(n_e, 1), 9))
    if seq is not None:
        ess, (dt_s, e0, laps, info) = model.ess, seq
        seq_k[:3] = (1.0, dt_s, laps)
        # per ESS (the kernel's columns QP .. QEND): the lap tolerance, a lap that ends
        # where it began
        ess_q[:, :8] = np.stack([ess.p_max_w, ess.e_min_j, ess.e_max_j, ess.eta_c,
                                 ess.eta_d, 1e-9 * ess.e_max_j, e0,
                                 1e-3 * PERIODIC_TOL * ess.e_max_j], axis=1)
        # every step cold, as the stacked solver's stacks: a start from the step before
        # can land a step whose solution is not unique (a chopper at its limit) elsewhere
        src = np.full((n_steps, 2), -1, dtype=np.int64)
        warm = np.zeros(n_steps, dtype=bool)
    cold = _start(model, 1, n)[0]
    out_tr = np.empty((4, n_steps, n_tr))
    out_s = np.empty((4, n_steps, n_s))
    out_e = np.empty((2, n_steps, n_e))
    out_b = np.empty((n_steps, n_b - n_s - n_e))
    # writeable C arrays throughout: numba compiles a variant per layout and read-only flag
    p = np.require(p, float, ["C", "W"])
    _netkernel.solve_steps(np.require(x, float, ["C", "W"]),
                           np.require(track, np.int64, ["C", "W"]), p,
                           np.require(width, np.int64, ["C", "W"]), v,
                           np.require(order, np.int64, ["C", "W"]),
                           np.require(src, np.int64, ["C", "W"]),
                           np.require(warm, np.bool_, ["C", "W"]), lev, caps_k, bool(clip),
                           cold, xb, order_b, rank0, n_s, n_e, *rest, consts, float(tol_v),
                           int(max_iter), iterations, status, losses, seq_k, ess_q, e_out, r_loss,
                           inv_eta, mask, out_tr, out_s, out_e, out_b)
    failed = np.flatnonzero(status != 0)
    if len(failed):
        rank = np.empty(n_steps, dtype=int)
        rank[order] = np.arange(n_steps)
        row = int(failed[np.argmin(rank[failed])])     # the first one solved
        _not_converged(offset, row, t_s, max_iter)
    if seq is not None and info is not None:
        info[:n_e] = ess_q[:, 8]    # the energies at the end [J]
        info[n_e] = seq_k[3]        # the steps solved again
    e_ess = e_out if seq is not None else np.zeros((n_steps, n_e))
    return NetworkResult(out_tr[0], out_s[0], out_s[1], out_s[2], p, out_tr[1], out_tr[2],
                         out_tr[3], losses, iterations, out_e[0], out_e[1], e_ess, out_b,
                         out_s[3])


def _solve_storage_seq(model: NetworkModel, x: np.ndarray, track: np.ndarray, p: np.ndarray,
                       dt_s: float, tol_v: float, max_iter: int, t_s: np.ndarray | None,
                       e0_j: np.ndarray | None, caps_out: bool = False, laps: int = 1,
                       info: np.ndarray | None = None
                       ) -> NetworkResult | tuple[NetworkResult, np.ndarray]:
    """A run with storage followed step by step in one compiled call: each step solved
    once with the caps every ESS's stored energy gives (a side open while there is room),
    from a cold start, and a step where an ESS would overfill (overdraw) solved again,
    from there, with every ESS's powers cut to the room it has left: the rule of
    :func:`_solve_with_storage`, one step at a time (a day-mode run, or a window solved
    once; with one ESS, a periodic window's cyclic start is found by
    :func:`_solve_storage_one`, whose cache its passes share). ``laps``, ``info``: see
    :func:`_solve_chunk_compiled` (``info`` (n_ess + 1,)); ``caps_out``: the caps of each
    step (T, 2) [W] too (one ESS)."""
    n_e = model.n_ess
    e0 = np.array(model.ess.e0_j if e0_j is None else np.asarray(e0_j, dtype=float)
                  .reshape(-1), dtype=float) * np.ones(n_e)
    caps = np.zeros((len(x), n_e, 2))
    on = track != IDLE_TRACK
    res = _solve_chunk_compiled(model, x, track, p, tol_v, max_iter, 0, t_s, caps, None,
                                False, seq=(float(dt_s), e0, laps, info))
    return (_masked(res, on), caps[:, 0]) if caps_out else _masked(res, on)


@lru_cache(maxsize=16)
def _warm_plan(n_steps: int) -> tuple[np.ndarray, np.ndarray]:
    """The order in which :func:`_two_pass` solves a stack's steps and the two steps
    whose mean each starts from (-1, -1: cold), for the kernel to follow in one call
    (kept per length, read-only)."""
    if n_steps < WARM_START_MIN_STEPS:
        order, src = np.arange(n_steps), np.full((n_steps, 2), -1, dtype=np.int64)
        order.flags.writeable = src.flags.writeable = False
        return order, src
    even = np.arange(0, n_steps, 2)
    order_e, src_e = _warm_plan(len(even))
    odd = np.arange(1, n_steps, 2)
    nxt = np.minimum(np.arange(len(odd)) + 1, len(even) - 1)
    src = np.full((n_steps, 2), -1, dtype=np.int64)
    src[even] = np.where(src_e >= 0, even[np.maximum(src_e, 0)], -1)
    src[odd, 0] = even[:len(odd)]
    src[odd, 1] = even[nxt]
    order = np.concatenate([even[order_e], odd])
    order.flags.writeable = src.flags.writeable = False
    return order, src


def _floating_each(model: NetworkModel, p: np.ndarray, patterns: list[np.ndarray]
                   ) -> list[tuple[np.ndarray, np.ndarray]]:
    """:func:`_floating` for each of several caps (ESS, 2) [W] the same at every step,
    the steps where no train draws and their levels found once."""
    idle, level, trial = _float_trial(model, p)
    out = []
    for caps in patterns:
        if not len(idle):
            out.append((idle, level))
            continue
        i_q, _ = _device_currents(model, trial, p[idle], model.n_bond, None,
                                  np.broadcast_to(caps, (len(idle), *caps.shape)))
        ok = np.all(np.abs(i_q) <= TOL_A, axis=1)
        out.append((idle[ok], level[ok]))
    return out


def _float_trial(model: NetworkModel, p: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The steps where no train draws, the level each would float at [V] and every node
    at that level (:func:`_floating`)."""
    idle = np.flatnonzero(np.all(p <= TOL_A * float(np.max(model.u0_v)), axis=1))
    floor = float(np.max(model.u0_v)) + KINK_V
    braking = p[idle] < 0.0
    held = np.where(braking, chopper_voltage(model.u_regen_max_v, np.maximum(-p[idle], 0.0)),
                    0.0).max(axis=1, initial=0.0)
    level = np.maximum(floor, held * (1.0 + 1e-12))
    trial = np.broadcast_to(level[:, None], (len(idle), model.n_bond + p.shape[1]))
    return idle, level, trial


def _floating(model: NetworkModel, p: np.ndarray, caps: np.ndarray | None
              ) -> tuple[np.ndarray, np.ndarray]:
    """The steps whose line floats with no current anywhere, and the level it floats at
    [V]. Where no train draws, every diode blocks and no converter takes anything, what a
    braking train returns has nowhere to go but its own resistor, so no current flows and
    every voltage from a lowest level up balances: the Newton iteration would stop anywhere
    in that set, or crawl towards it on the regularising slopes. The line really floats at
    the set's lowest point: the top of the diodes' rounded corners, max U_0 + ``KINK_V``,
    or higher where a braking train's chopper holds it at V* (its regenerated |P| / V*
    equal to G_ch (V* - U_max), :func:`chopper_voltage`). A step is such a step when every
    device passes no current with every node at that level (then KCL holds trivially);
    no current is below ``TOL_A``, the solver's own balance."""
    # only steps where no train draws (more than TOL_A at the lowest possible level)
    idle, level, trial = _float_trial(model, p)
    if not len(idle):
        return idle, np.zeros(0)
    i_q, _ = _device_currents(model, trial, p[idle], model.n_bond, None,
                              None if caps is None else caps[idle])
    ok = np.all(np.abs(i_q) <= TOL_A, axis=1)
    return idle[ok], level[ok]


def chopper_voltage(u_max_v: float, p_regen_w: np.ndarray) -> np.ndarray:
    """The voltage V* [V] at which a braking chopper (droop ``CHOPPER_S`` above U_max)
    burns all of a regenerated power |P| [W]: |P| / V = G_ch (V - U_max), so
    V* = (U_max + sqrt(U_max^2 + 4 |P| / G_ch)) / 2 (U_max where nothing is regenerated).
    """
    return 0.5 * (u_max_v + np.sqrt(u_max_v**2 + 4.0 * p_regen_w / CHOPPER_S))


@dataclass(frozen=True)
class _DenseOps:
    """The conductor Laplacian as dense matrices G (T, n, n): the baseline of the
    benchmark and the reference of the tests, with the interface of
    :class:`~essize.chains.Chains`."""

    g: np.ndarray
    n_bond: int

    @property
    def train_diag(self) -> np.ndarray:
        """G's diagonal at the trains (T, n_tr) [S]."""
        return np.einsum("tii->ti", self.g)[:, self.n_bond:]

    def matvec(self, v: np.ndarray) -> np.ndarray:
        return np.einsum("tij,tj->ti", self.g, v)

    def losses(self, v: np.ndarray) -> np.ndarray:
        dvv = v[:, :, None] - v[:, None, :]
        return -0.5 * np.einsum("tij,tij->t", self.g, dvv * dvv)

    def solve(self, d: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        n = self.g.shape[1]
        jac = self.g.copy()
        jac[:, np.arange(n), np.arange(n)] += d
        return np.linalg.solve(jac, rhs[:, :, None])[:, :, 0]


def subset(ops: Chains | _DenseOps, rows: np.ndarray) -> Chains | _DenseOps:
    """The operators of some of the steps (row indices or a boolean mask)."""
    if isinstance(ops, _DenseOps):
        return _DenseOps(ops.g[rows], ops.n_bond)
    return _subset_chains(ops, rows)


def _start(model: NetworkModel, n_steps: int, n: int) -> np.ndarray:
    """A cold start: every node just below the substations' no-load voltages [V]."""
    v = np.full((n_steps, n), 0.98 * float(np.min(model.u0_v)))
    v[:, :len(model.x_m)] = 0.98 * model.u0_v
    return v


def _not_converged(offset: int | np.ndarray, row: int, t_s: np.ndarray | None,
                   max_iter: int) -> None:
    """Raise :class:`~essize.errors.ConvergenceError` naming the step (and its time)."""
    step = int(np.asarray(offset).reshape(-1)[row] if np.ndim(offset) else offset + row)
    when = f" (t = {t_s[step]:.0f} s)" if t_s is not None else ""
    raise ConvergenceError(f"the network did not converge at time step {step}{when} "
                           f"after {max_iter} Newton iterations")


def _trust_region(dv: np.ndarray, v: np.ndarray, prev: np.ndarray, radius: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Newton updates limited per step, and the new radii: an update that reverses the
    previous one (the iteration bouncing across a corner of a law) halves the radius, a
    steady one widens it (at most ``MAX_STEP_V``); no voltage may fall below 1 V."""
    reverse = np.einsum("ti,ti->t", dv, prev) < 0
    radius = np.where(reverse, 0.5 * np.minimum(radius, np.abs(prev).max(axis=1)),
                      np.minimum(2 * radius, MAX_STEP_V))
    big = np.abs(dv).max(axis=1, keepdims=True)
    dv = dv * np.minimum(1.0, radius[:, None] / np.maximum(big, 1e-300))
    neg = v + dv < 1.0
    if neg.any():
        ratio = np.where(neg, 0.5 * (v - 1.0) / np.maximum(-dv, 1e-12), 1.0)
        dv *= np.minimum(1.0, ratio.min(axis=1, keepdims=True))
    return dv, radius


def _stop_at_corners(model: NetworkModel, v: np.ndarray, dv: np.ndarray, p: np.ndarray,
                     clip: bool) -> np.ndarray:
    """Fraction of each step's update (:func:`_corner_fraction`) that stops it where an
    ESS or an inverter jumps across one of its thresholds, and (``clip``) where a braking
    train's chopper reaches all its train regenerates (V*, where its stiff slope ends)."""
    n_s, n_e, n_b = len(model.x_m), model.n_ess, model.n_bond
    frac = np.ones(len(v))
    if model.ess is not None:
        frac = np.minimum(frac, _corner_fraction(
            v[:, n_s:n_s + n_e], dv[:, n_s:n_s + n_e],
            np.stack([model.ess.v_ch, model.ess.v_dis])))
    reversible = np.isfinite(model.inv_on_v)
    if reversible.any():
        frac = np.minimum(frac, _corner_fraction(
            v[:, :n_s], dv[:, :n_s], np.where(reversible, model.inv_on_v, np.inf)[None]))
    if clip:
        v_star = np.where(p < 0, chopper_voltage(model.u_regen_max_v, np.maximum(-p, 0.0)),
                          np.inf)
        frac = np.minimum(frac, _corner_fraction(v[:, n_b:], dv[:, n_b:], v_star[None], 0.0))
    return frac


def _corner_fraction(v: np.ndarray, dv: np.ndarray, thresholds: np.ndarray,
                     width: float = KINK_V) -> np.ndarray:
    """Fraction of an update that brings the first node jumping right across the corner
    at one of its thresholds (from beyond -width to beyond +width or back; ``width`` the
    rounding, KINK_V for converters, 0 for a chopper's V*) onto the threshold itself, so
    that the next iteration sees the corner's slope; 1 where no node does. A stiff law
    (a converter's small droop, a chopper) otherwise makes the iteration cycle across its
    corner."""
    frac = np.ones(len(v))
    for theta in thresholds:
        a, b = v - theta, v + dv - theta
        jump = ((a < -width) & (b > width)) | ((a > width) & (b < -width))
        with np.errstate(divide="ignore", invalid="ignore"):
            f = np.where(jump, -a / dv, 1.0)
        frac = np.minimum(frac, f.min(axis=1))
    return np.clip(frac, 1e-3, 1.0)


def _results(model: NetworkModel, ops: Chains | _DenseOps, v: np.ndarray,
             p: np.ndarray, iterations: np.ndarray, caps: np.ndarray | None,
             i_dev: np.ndarray | None = None) -> NetworkResult:
    """Every quantity of the steps from their node voltages ``v`` [V] (``i_dev``: the
    devices' currents there [A], if known already)."""
    n_s, n_e, n_bond = len(model.x_m), model.n_ess, model.n_bond
    if i_dev is None:
        i_dev, _ = _device_currents(model, v, p, n_bond, None, caps)
    vs, vt = v[:, :n_s], v[:, n_bond:]
    ve, vb = v[:, n_s:n_s + n_e], v[:, n_s + n_e:n_bond]
    i_s, i_t = i_dev[:, :n_s], i_dev[:, n_bond:]
    p_train = -i_t * vt                                       # drawn > 0
    p_resistor = np.where(p < 0, p_train - p, 0.0)            # burnt on board
    p_curtailed = np.where(p > 0, p - p_train, 0.0)
    # sum over the conductor sections of g dV^2, from the voltage differences (the
    # quadratic form v^T G v would lose digits to cancellation on short, stiff sections)
    p_loss = ops.losses(v)
    p_ess = -i_dev[:, n_s:n_s + n_e] * ve                     # charging > 0
    # AC side: the rectifier's part of the current draws V I + I^2 R_loss from the grid,
    # an inverter's part returns its DC power times its efficiency
    with np.errstate(invalid="ignore", divide="ignore"):
        i_rect = _soft_relu(model.u0_v - vs, KINK_V)[0] / model.r_ohm
    i_inv = i_s - i_rect
    p_ac = vs * i_rect + i_rect**2 * model.r_loss_ohm + model.inv_eta * vs * i_inv
    return NetworkResult(vt, vs, i_s, vs * i_s, p, p_train, np.maximum(p_resistor, 0.0),
                         np.maximum(p_curtailed, 0.0), p_loss, iterations, ve, p_ess,
                         np.zeros_like(p_ess), vb, p_ac)


def _expand(res: NetworkResult, model: NetworkModel, keep: np.ndarray) -> NetworkResult:
    """Results of the solver's view (:func:`_node_view`) in the columns of every
    substation of ``model``: NaN voltage and no current or power where one is not in
    the network."""
    if len(keep) == len(model.x_m):
        return res
    fields_ = {f: getattr(res, f) for f in NetworkResult.__dataclass_fields__}
    for f in ("v_sub_v", "i_sub_a", "p_sub_w", "p_sub_ac_w"):
        full = np.full((len(res.v_sub_v), len(model.x_m)), np.nan if f == "v_sub_v" else 0.0)
        full[:, keep] = fields_[f]
        fields_[f] = full
    return NetworkResult(**fields_)


# --------------------------------------------------------------------------------------
# A fleet on the network


@dataclass(frozen=True)
class NetworkRun:
    """The network solved for one fleet (one period's headway, or a whole day)."""

    name: str
    model: NetworkModel
    t_s: np.ndarray
    dt_s: float
    km: np.ndarray
    result: NetworkResult
    periodic: bool

    def energy_balance(self) -> dict[str, float]:
        """See :meth:`NetworkResult.energy_balance`."""
        return self.result.energy_balance(self.dt_s)


def _cycle_mean(model: NetworkModel, fleet, track: np.ndarray, p: np.ndarray,
                e0_j: np.ndarray, cache: StepCache) -> NetworkResult:
    """The periodic window repeated ``MEAN_CYCLES`` times from ``e0_j``, each step's
    quantities averaged over the cycles (per-step balances are linear in the powers, so
    they still close; the stored energy's drift over the mean window is at most the
    capacity over ``MEAN_CYCLES``)."""
    n = len(fleet.t_s)
    tile = (MEAN_CYCLES, *([1] * (fleet.km.ndim - 1)))
    res = solve(model, np.tile(fleet.km, tile), np.tile(track, tile), np.tile(p, tile),
                dt_s=fleet.dt_s, e0_j=e0_j, cache=cache)
    fields = {}
    for f in NetworkResult.__dataclass_fields__:
        a = getattr(res, f).reshape(MEAN_CYCLES, n, *getattr(res, f).shape[1:])
        fields[f] = a.max(axis=0) if f == "iterations" else a.mean(axis=0)
    return NetworkResult(**fields)


def simulate_fleet(model: NetworkModel, fleet, base: NetworkRun | None = None
                   ) -> NetworkRun:
    """Solve the network at every step of a :class:`~essize.timetable.Fleet`.

    ``base``: the same fleet simulated on a model that differs from this one in its
    inverters only (without storage): the steps it solves for this model too are taken
    from it (:func:`solve`'s ``base``).

    Trains are on the up track (0) when running up or standing at a terminal, on the down
    track (1) when running down; their demand is the fleet's pantograph power (interval
    averages, auxiliaries included), placed at their position at the start of the step.
    With storage on a periodic (steady-state) fleet, the starting state of charge is found
    so that the window ends where it began (a cyclic state of charge): fixed-point passes
    safeguarded by bisection (see the code).
    """
    track = np.where(fleet.direction < 0, 1, 0)
    p = fleet.p_elec_kw * 1e3
    # the window's steps by storage availability, shared by every pass below (and by the
    # window repeated, where no periodic state exists)
    cache = StepCache(len(fleet.t_s))
    cyclic = fleet.periodic and model.ess is not None and model.ess.cyclic
    shared = ((base.model, base.result) if base is not None and base.dt_s == fleet.dt_s
              and np.array_equal(base.t_s, fleet.t_s)
              and np.array_equal(base.km, fleet.km, equal_nan=True)
              and np.array_equal(base.result.p_demand_w,
                                 np.where(np.isfinite(fleet.km), p, 0.0)) else None)
    result = solve(model, fleet.km, track, p, dt_s=fleet.dt_s, t_s=fleet.t_s, cache=cache,
                   periodic=cyclic, base=shared)
    if cyclic:
        # a periodic window needs a periodic state of charge e0 = F(e0), F the energy the
        # window ends with; F rises with e0 (slope 1 while the storage never fills or
        # empties in the window, 0 once it does: from there on it forgets e0). So: where
        # the window touched a bound, start the next pass where this one ended (a step of
        # the fixed point, exact where F's slope is 0); where it touched none, shift the
        # start by the room to the bound it drifts to (the drift is the same every pass);
        # every pass also brackets the periodic start (lo, hi), and a proposal outside the
        # bracket is replaced by its middle (bisection), as is every proposal after
        # FIXED_POINT_PASSES: at most that many passes more than bisection alone
        ess = model.ess
        lo, hi = ess.e_min_j.copy(), ess.e_max_j.copy()
        tol = PERIODIC_TOL * ess.e_max_j
        slack = 1e-9 * ess.e_max_j
        for n_pass in range(PERIODIC_PASSES):
            start = result.e_ess_j[0]
            end = _stored_after(ess, result.e_ess_j[-1], result.p_ess_w[-1:], fleet.dt_s)[-1]
            end = np.clip(end, ess.e_min_j, ess.e_max_j)
            gain = end - start
            # periodic, or bracketed to the tolerance (where the window's end jumps, as when
            # the storage runs empty or full in it)
            if np.all((np.abs(gain) <= tol) | (hi - lo <= tol)):
                break
            lo = np.where(gain > 0, start, lo)
            hi = np.where(gain < 0, start, hi)
            top, bottom = result.e_ess_j.max(axis=0), result.e_ess_j.min(axis=0)
            touched = (top >= ess.e_max_j - slack) | (bottom <= ess.e_min_j + slack)
            drift = np.where(gain > 0, ess.e_max_j - top, bottom - ess.e_min_j)
            nxt = np.where(touched, end, start + np.sign(gain) * drift)
            # after FIXED_POINT_PASSES, bisection alone (devices that interact can make
            # the fixed point creep)
            inside = (nxt >= lo) & (nxt <= hi) & (n_pass < FIXED_POINT_PASSES)
            nxt = np.where(inside | (np.abs(gain) <= tol), nxt, 0.5 * (lo + hi))
            result = solve(model, fleet.km, track, p, dt_s=fleet.dt_s, t_s=fleet.t_s,
                           e0_j=np.clip(nxt, ess.e_min_j, ess.e_max_j), cache=cache)
        else:
            raise ConvergenceError(f"the ESS state of charge did not become periodic over "
                                   f"the {fleet.name} window in {PERIODIC_PASSES} passes")
        if np.any(np.abs(gain) > PERIODIC_TOL * ess.e_max_j):
            # no periodic state: the window's end jumps across the start (the storage runs
            # empty or full in it); follow the window repeated, as the line repeats it,
            # and take the mean over cycles
            result = _cycle_mean(model, fleet, track, p, 0.5 * (lo + hi), cache)
    return NetworkRun(fleet.name, model, fleet.t_s, fleet.dt_s, fleet.km, result,
                      fleet.periodic)
