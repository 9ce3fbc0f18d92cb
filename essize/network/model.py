"""The network as the solver sees it, in SI units: substations and their sources
(:func:`substation_source` from rectifier data, a rating plate or U_0 and R_s), the
conductors, the trains' voltage limits (:class:`NetworkModel`) and the wayside storage
(:class:`EssModel`), built from a study's ``supply:`` block; and the view without the
substations out of service (:func:`node_view`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from essize.config import Rectifier, RectifierRating, Study, SubstationSite
from essize.errors import MISSING, ConfigError, Problem

MIN_SPACING_M = 1.0   # the shortest conductor section [m] (docs/network-model.md, "Circuit")
IDLE_TRACK = 2        # track index of trains out of service (linsolve.conductance_matrix)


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
    solver's view, :func:`node_view`; its results are then NaN voltage, zero current).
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


def node_view(model: NetworkModel) -> tuple[NetworkModel, np.ndarray]:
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
