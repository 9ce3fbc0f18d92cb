"""Convex sizing of wayside ESS and reversible substation inverters (CVXPY + Clarabel).

Input: the per-site profiles of surplus regenerated power (what is burnt in braking
resistors, attributed to the nearest candidate site) and local traction demand
(:mod:`essize.profiles`), for every load scenario and service period. Output: per site the
storage energy E [kWh] and power P [kW] of each technology and the inverter rating
P_inv [kW], for the alternatives ``none``, ``ess``, ``reversible`` and ``both``.

The program of one site (all scenarios and periods share its capacities; sites do not share
anything, so each site is solved on its own). Windows j (a period's repeating headway in
steady state, or a whole service day) repeat w_j times a year (scenario days x period hours
/ window hours); steps t of h_t hours:

    minimise   sum_k [max_j (A_kj E_k + B_kj D_k) + om_E,k E_k + a_P,k P_k] + a_inv P_inv
               - sum_t w h_t (price sum_k d_k,t + export_price eta_inv x_t)
               (+ demand charge x peak, when one is set)
    subject to sum_k c_k,t + x_t <= s_t           surplus: charged, exported, the rest burnt
               sum_k d_k,t <= q_t                 discharge serves at most the local demand
               c_k,t <= P_k,  d_k,t <= P_k,  x_t <= P_inv,  P_k <= C_k E_k   (C-rate)
               e_k,t+1 = e_k,t + h_t (eta_c,k c_k,t - d_k,t / eta_d,k)  (cyclic per window)
               soc_min,k E_k <= e_k,t <= soc_max,k E_k
               peak >= mean_m(q - sum_k d_k) over every metering interval m
               x_t >= slope_t P_inv + floor_t   (network in the loop, in a trust region:
                                                 the controller's intake, see prepare)
               E_k, P_k, P_inv within the alternative's bounds (and a trust region's)
               all variables >= 0

The demand charge is paid on a metered peak: the highest mean power over a metering
interval (``sizing.demand_interval_min``, 15 min by default;
:func:`essize.sizing.windows.interval_matrix`), not a 1 s peak. In this nearest-site
picture the site's catchment demand stands in for the substation's draw; with the network
in the loop the substations' own metered peaks are held, in the sites' programs joined
(:mod:`essize.sizing.joint`).

Energy is valued where it is paid, at the substations' AC side: ``price`` above is the
energy price times ``ac_per_dc``, the AC energy the baseline network's substations draw per
kWh of their DC output (their own losses, :mod:`essize.network`), since a kWh an ESS
discharges in place of a substation saves that much at the meter; an exported kWh reaches
the AC side after the inverter's efficiency.

Annualised capital a = CRF(r, life) x unit cost + O&M, with CRF(r, n) = r / (1 - (1 + r)^-n)
(the capital recovery factor; e.g. W. Short, D. Packey, T. Holt, "A Manual for the Economic
Evaluation of Energy Efficiency and Renewable Energy Technologies", NREL/TP-462-5173, 1995,
eq. 4-7). Storage is replaced at its calendar life L_c or when its cycle life is used up,
whichever comes first, and every replacement is paid as an annuity: its energy part costs
c E CRF(r, L) a year with L = min(L_c, N E / D), N the full cycles of its usable window and
D = sum_t w h d_t its annual discharge. That is convex in (E, D) (the perspective of the
convex g(u) = CRF(r, 1 / u)), so the program holds it exactly at the tangent planes
A_kj E + B_kj D of :func:`replacement_planes` (the calendar plane and tangents at
fractions of L_c; between them it is low by at most 0.21 %) and reports the exact cost. Without
discounting this is the larger of E c / L_c and a linear cycle-ageing cost c / N per kWh
discharged (as in B. Xu et al., "Factoring the cycle aging cost of batteries participating
in electricity markets", IEEE Trans. Power Syst. 33(2), 2018); discounting adds 11-42 %
for replacement intervals of 2-10 years at 7 %.

Why charging and discharging at once cannot happen: before solving, each site's surplus
and demand are netted step by step (s' = max(s - q, 0), q' = max(q - s, 0)), so at every
step s'_t q'_t = 0 and either c or d is forced to zero. Without netting, charging and
discharging at once *could* pay (a braking and a powering train beside the same device,
the energy passing through the storage with losses). The netted part min(s, q) is not
credited to any alternative: it is reported (``netted_mwh_per_year``) and left to the
verification, which simulates it. A site that can only get an inverter (the
``reversible`` alternative, or a substation outside ``ess_sites``) has no use for the
demand and is offered its whole surplus, without netting.

Each family of constraints is one function below, its equation in its docstring, and
:class:`SiteProgram` assembles them in this order (the order of the solver's rows), each
constraint by name in :attr:`SiteProgram.families`: :func:`discharge_constraints` (the
demand), :func:`capacity_constraints` (the storage's sizes: bounds, C-rate),
:func:`storage_constraints` (power, state of charge, annual discharge),
:func:`inverter_constraints`, :func:`intake_floor_constraints` (network in the loop),
:func:`surplus_constraints` and :func:`demand_charge_constraints`; the objective's terms
are :func:`cost_terms`, :func:`value_terms` and the demand charge's.

Exact reductions (no approximation): steps with s' = q' = 0 change nothing (no self-
discharge) and are dropped; the program is solved in MW, MWh and kEUR (plain kW, kWh and
EUR make interior-point solvers stall). Built once per site with ``cp.Parameter``s for all
data, prices, costs, efficiencies and bounds, so the alternatives and sweeps re-solve
without rebuilding (the compiled programs a session keeps: :mod:`essize.sizing.program_cache`).
The site's data and its windows are :mod:`essize.sizing.windows`; the screen that proves
where no ESS pays before a program is built, :mod:`essize.sizing.screen`.
"""

from __future__ import annotations

import contextlib
import os
import sys
import time
import warnings
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import cvxpy as cp
import numpy as np
import scipy.sparse as sp

from essize.config import Technology
from essize.errors import InfeasibleError, SolverError
from essize.sizing.economics import N_PLANES, Economics
from essize.sizing.solution import ZERO_KW, ZERO_KWH, SiteSolution
from essize.sizing.windows import (
    DEMAND_INTERVAL_S,
    SiteData,
    next_run,
    run_sum,
    step_runs,
    window_intervals,
)

DEFAULT_SOLVER = "CLARABEL"
FLOOR_MIN_MW = 1e-3        # a trust region narrower than this floors the intake flat [MW]
OK_STATUSES = (cp.OPTIMAL,)
# settings tried in turn when a solver stops short of optimal (Clarabel can stall at
# "almost solved" where many planes of the replacement cost meet at E = 0); only an
# optimal status is ever reported. First Clarabel's defaults with a shorter iterative
# refinement of its KKT solves (at most 3 rounds, each kept only while it gains 50x; the
# defaults: 10 rounds while they gain 5x): on the example's programs Clarabel's time
# about halves and every size agrees with the defaults' to 5e-14; the tolerances of the
# optimal status are the same.
RETRY_OPTIONS: dict[str, tuple[dict[str, Any], ...]] = {
    "CLARABEL": ({"iterative_refinement_stop_ratio": 50.0, "iterative_refinement_max_iter": 3},
                 {}, {"equilibrate_enable": False},
                 {"static_regularization_constant": 1e-7, "max_iter": 500}),
}
# ... and then these solvers (those installed): the programs are linear, and HiGHS's
# simplex ends optimal where an interior point stalls at "almost solved" on a trust region
# a few watts wide round a small ESS (on the example's supercapacitor case, ESS of
# 0.1 kWh / 12.5 kW at 1/128 of their size)
FALLBACK_SOLVERS = ("HIGHS",)

# the families of constraints, in the program's order (SiteProgram.families)
FAMILIES = ("discharge", "capacity", "storage", "inverter", "intake_floor", "surplus",
            "demand_charge")

Constraints = dict[str, cp.Constraint]


@dataclass(frozen=True)
class Bounds:
    """Ranges of one site's capacities (per technology, and the inverter) [kWh, kW]."""

    e_lo_kwh: np.ndarray
    e_hi_kwh: np.ndarray
    p_lo_kw: np.ndarray
    p_hi_kw: np.ndarray
    inv_lo_kw: float
    inv_hi_kw: float


@dataclass(frozen=True)
class SiteSteps:
    """What a program takes from its site's data (:class:`SiteData`), in MW and h/yr.

    surplus_index, demand_index : the kept steps with surplus (where the site can only
        charge or export) and with demand (where it can only discharge)
    surplus_mw, demand_mw : their powers [MW] (one zero where there are none)
    year_hours : (surplus steps, demand steps) year-hours w h of each [h/yr]
    factors : (surplus steps, demand steps) year-hours x the network's value per kWh
        absorbed or discharged [h/yr]; None in the nearest-site picture
    tops : the highest surplus or demand [MW], the highest surplus [MW] and the most
        energy any window offers to store [MWh] (the never-binding bounds of
        :meth:`SiteProgram.set_values`)
    """

    surplus_index: np.ndarray
    demand_index: np.ndarray
    surplus_mw: np.ndarray
    demand_mw: np.ndarray
    year_hours: tuple[np.ndarray, np.ndarray]
    factors: tuple[np.ndarray, np.ndarray] | None
    tops: tuple[float, float, float]

    @classmethod
    def of(cls, d: SiteData) -> SiteSteps:
        sur = d.surplus_kw > 0
        i_s, i_d = np.flatnonzero(sur), np.flatnonzero(~sur)
        s_mw = d.surplus_kw[i_s] / 1e3 if len(i_s) else np.zeros(1)
        q_mw = d.demand_kw[i_d] / 1e3 if len(i_d) else np.zeros(1)
        wh = d.weight * d.hours                  # year-hours per step [h/yr]
        year_hours = (wh[i_s] if len(i_s) else np.zeros(1),
                      wh[i_d] if len(i_d) else np.zeros(1))
        factors = None
        if d.absorb_factor is not None:   # year-hours x value per kWh, per step [h/yr]
            factors = (
                (wh * d.absorb_factor)[i_s] if len(i_s) else np.zeros(1),
                (wh * d.discharge_factor)[i_d] if len(i_d) else np.zeros(1))
        # the most energy any window offers to store [MWh] (a bound for E, see set_values)
        win = np.repeat(np.arange(len(d.windows)), d.windows["steps"].to_numpy()) \
            if d.n_steps else np.zeros(0, dtype=int)
        offered = np.bincount(win, weights=d.surplus_kw * d.hours / 1e3,
                              minlength=max(len(d.windows), 1))
        tops = (max(float(s_mw.max()), float(q_mw.max()), 1e-3), float(s_mw.max()),
                max(float(offered.max()), 1e-6))
        return cls(i_s, i_d, s_mw, q_mw, year_hours, factors, tops)


# --------------------------------------------------------------------------------------
# The families of constraints (MW, MWh, h; each returns its constraints by name, in order)


def storage_variables(n_s: int, n_d: int, n_r: int, n_k: int) -> dict[str, cp.Variable]:
    """The storage's variables (k a technology, t a kept step, r a run): sizes E_k [MWh]
    and P_k [MW], charge c_t,k on the surplus steps and discharge d_t,k on the demand
    steps [MW], stored energy e_r,k at each run's start [MWh] and annual discharge D_k
    [MWh/yr] (a variable, so that the replacement's planes share one dense row of the
    constraint matrix, not one each)."""
    return {"E": cp.Variable(n_k, nonneg=True, name="E"),
            "P": cp.Variable(n_k, nonneg=True, name="P"),
            "c": cp.Variable((n_s, n_k), nonneg=True, name="c"),
            "d": cp.Variable((n_d, n_k), nonneg=True, name="d"),
            "e": cp.Variable((n_r, n_k), nonneg=True, name="e"),
            "discharged": cp.Variable(n_k, name="discharged")}


def discharge_constraints(discharged_mw: cp.Expression, demand_mw: np.ndarray
                          ) -> Constraints:
    """The discharge serves at most the site's local (netted) demand, at each demand
    step t [MW]:

        sum_k d_k,t <= q_t
    """
    return {"discharge_within_demand": discharged_mw <= demand_mw}


def capacity_constraints(v: dict[str, cp.Variable], par: dict[str, cp.Parameter]
                         ) -> Constraints:
    """The storage's sizes within the alternative's bounds (a trust region's, with the
    network in the loop; zero to exclude an investment) and its C-rate, per technology k
    [MWh, MW, 1/h]:

        E_k <= e_max,k,  P_k <= p_max,k,  E_k >= e_min,k,  P_k >= p_min,k,
        P_k <= C_k E_k
    """
    e_cap, p_cap = v["E"], v["P"]
    return {"energy_at_most": e_cap <= par["e_max"], "power_at_most": p_cap <= par["p_max"],
            "energy_at_least": e_cap >= par["e_min"], "power_at_least": p_cap >= par["p_min"],
            "c_rate": p_cap <= cp.multiply(par["c_rate"], e_cap)}


def storage_constraints(v: dict[str, cp.Variable], par: dict[str, cp.Parameter],
                        shift: sp.csr_matrix, a_s: sp.csr_matrix, a_d: sp.csr_matrix,
                        year_hours_d: np.ndarray) -> Constraints:
    """Per technology k: the power limits, the state of charge by runs (the class
    docstring of :class:`SiteProgram`) and the annual discharge [MW, MWh, MWh/yr]:

        c_k,t <= P_k,  d_k,t <= P_k
        soc_min,k E_k <= e_k,r <= soc_max,k E_k                 (at each run's start r)
        e_k,next(r) - e_k,r = eta_c,k h_max (A_s c_k)_r - h_max / eta_d,k (A_d d_k)_r
        D_k = sum_t w_t h_t d_k,t                               (demand steps t)

    with (A_s c)_r = sum over the run's surplus steps of h_t / h_max c_t (and A_d likewise:
    ``a_s``, ``a_d``), next(r) the run after r in its window (cyclic: ``shift`` is the
    matrix of e_next(r) - e_r) and w_t h_t the steps' year-hours ``year_hours_d``. This is
    e_k,t+1 = e_k,t + h_t (eta_c,k c_k,t - d_k,t / eta_d,k) of the module docstring summed
    over a run, in which the state of charge moves one way (so its bounds bind only at the
    run's ends)."""
    e_cap, p_cap, c, dis, e = v["E"], v["P"], v["c"], v["d"], v["e"]
    out: Constraints = {}
    for k in range(e_cap.shape[0]):
        out[f"charge_within_power[{k}]"] = c[:, k] <= p_cap[k]
        out[f"discharge_within_power[{k}]"] = dis[:, k] <= p_cap[k]
        out[f"soc_at_least[{k}]"] = e[:, k] >= par["soc_min"][k] * e_cap[k]
        out[f"soc_at_most[{k}]"] = e[:, k] <= par["soc_max"][k] * e_cap[k]
        out[f"soc_balance[{k}]"] = (shift @ e[:, k] == par["eta_c_h"][k] * (a_s @ c[:, k])
                                    - par["inv_eta_d_h"][k] * (a_d @ dis[:, k]))
    out["annual_discharge"] = v["discharged"] == year_hours_d @ dis
    return out


def inverter_constraints(v: dict[str, cp.Variable], par: dict[str, cp.Parameter]
                         ) -> Constraints:
    """The inverter's intake within its rating, the rating within the alternative's bounds
    (a trust region's) [MW]:

        x_t <= P_inv,  P_inv <= inv_max,  P_inv >= inv_min
    """
    x, inv = v["x"], v["P_inv"]
    return {"intake_within_rating": x <= inv, "rating_at_most": inv <= par["inv_max"],
            "rating_at_least": inv >= par["inv_min"]}


def intake_floor_constraints(v: dict[str, cp.Variable], par: dict[str, cp.Parameter]
                             ) -> Constraints:
    """With the network's values, the inverter's controller takes all it is offered up
    to its rating: a floor on its intake at each surplus step t [MW], zero but in a trust
    region (the secant of :meth:`SiteProgram._intake_floor`):

        x_t >= slope_t P_inv + floor_t
    """
    return {"intake_floor": v["x"] >= cp.multiply(par["x_slope"], v["P_inv"])
            + par["x_floor"]}


def surplus_constraints(absorbed: cp.Expression, surplus: np.ndarray | cp.Parameter
                        ) -> Constraints:
    """What the site absorbs at each surplus step t, charged and exported, is at most
    the surplus; the rest is burnt [MW]:

        sum_k c_k,t + x_t <= s_t
    """
    return {"absorbed_within_surplus": absorbed <= surplus}


def demand_charge_constraints(peak: cp.Variable, meter: tuple[sp.csr_matrix, np.ndarray],
                              discharged_mw: cp.Expression) -> Constraints:
    """The metered peak after the discharge: at least the mean of the catchment's demand
    less the discharge over every metering interval m (``meter``: the intervals' mean
    matrix M over the demand steps and the means of the demand M q, :func:`window_intervals`)
    [MW]:

        peak >= mean_m(q - sum_k d_k) = (M q)_m - (M sum_k d_k)_m
    """
    m, mean_q = meter
    return {"metered_peak": peak >= mean_q - m @ discharged_mw}


# --------------------------------------------------------------------------------------
# The objective's terms [kEUR/yr]


def cost_terms(v: dict[str, cp.Variable], par: dict[str, cp.Parameter],
               planes: list[tuple[cp.Parameter, cp.Parameter]]) -> list[cp.Expression]:
    """The annualised cost of the devices [kEUR/yr]: the storage energy's replacement at
    its calendar or cycle life (the largest of its planes, :func:`replacement_planes`), its
    energy O&M, its power part and the inverter's:

        sum_k max_j (A_kj E_k + B_kj D_k) + om_E,k E_k + a_P,k P_k  +  a_inv P_inv
    """
    terms: list[cp.Expression] = []
    if "E" in v:
        e_cap, discharged = v["E"], v["discharged"]
        terms += [cp.sum(cp.hstack([cp.max(a * e_cap[k] + b * discharged[k])
                                    for k, (a, b) in enumerate(planes)])),
                  par["om_e"] @ e_cap, par["a_p"] @ v["P"]]
    if "P_inv" in v:
        terms.append(par["a_inv"] * v["P_inv"])
    return terms


def value_terms(v: dict[str, cp.Variable], par: dict[str, cp.Parameter], steps: SiteSteps,
                absorbed: cp.Expression, discharged_mw: cp.Expression | None,
                loaded: bool) -> list[cp.Expression]:
    """The value of the energy the devices save [kEUR/yr]. In the nearest-site picture
    the discharge at the energy price (times ``ac_per_dc``) and the export at the export
    price after the inverter:

        sum_k price D_k  +  export_price eta_inv sum_t w_t h_t x_t

    With the network's values (``steps.factors``), each step's absorption and discharge at
    its measured value instead of the discharge's (alpha_t, delta_t per kWh, times w_t h_t):

        export_price eta_inv sum_t w_t h_t x_t
        + price (sum_t w_t h_t alpha_t (sum_k c_k,t + x_t) + sum_t w_t h_t delta_t sum_k d_k,t)

    A ``loaded`` program (an inverter's, its data as parameters: :meth:`SiteProgram.load`)
    holds the value of each step's intake as one parameter, sum_t v_t x_t."""
    terms: list[cp.Expression] = []
    if "E" in v and steps.factors is None:
        terms.append(par["price"] * cp.sum(v["discharged"]))
    if loaded:
        terms.append(par["x_value"] @ v["x"])
    else:
        if "x" in v:
            terms.append(par["export_value"] * (steps.year_hours[0] @ v["x"]))
        if steps.factors is not None:
            f_a, f_d = steps.factors
            terms.append(par["price"] * (f_a @ absorbed))
            if discharged_mw is not None:
                terms.append(par["price"] * (f_d @ discharged_mw))
    return terms


class _Slot:
    """A parameter's value where the program has no such parameter (:class:`SiteProgram`)."""

    def __init__(self, shape: tuple[int, ...]) -> None:
        self.shape = shape
        self.value: Any = None


def _slots_for_unused(par: dict[str, Any], problem: cp.Problem) -> dict[str, Any]:
    """``par`` with the parameters ``problem`` leaves out (another device's) in plain
    slots: setting a CVXPY parameter validates its value, on every solve."""
    used = {id(q) for q in problem.parameters()}
    return {name: q if id(q) in used else _Slot(q.shape) for name, q in par.items()}


# --------------------------------------------------------------------------------------
# The program of one site


@dataclass
class SiteProgram:
    """The CVXPY program of one site, built once; :meth:`solve` sets the parameters.

    Exact compression by runs: after netting and dropping idle steps, every step either
    has surplus (it can only charge or export) or demand (it can only discharge), and
    consecutive steps of one kind in a window form a run in which the state of charge
    moves one way. Its bounds then bind only at the run's ends, so the stored energy is a
    variable per run start only: e[next run] = e[run] + sum over the run of
    h (eta_c c - d / eta_d). Charging variables exist on surplus steps, discharging ones
    on demand steps.

    The site's profile enters as constants; prices, costs, efficiencies, windows and the
    bounds that select an alternative are ``cp.Parameter``s, so a sweep over them (or the
    alternatives) re-solves the compiled program. ``devices`` leaves out the variables of
    a device no alternative solved with the program may size (an inverter's site has no
    storage variables). An inverter's program with the network's values can hold its
    data as parameters too, over ``capacity`` steps (the steps beyond the data's offer
    nothing), and :meth:`load` another data set of the site into it: the coupling loop
    builds it once per site (:meth:`essize.sizing.program_cache.ProgramCache.loaded`).

    ``families``: each family's constraints by name (the module docstring), in the order
    the program holds them; ``objective_terms``: its costs, values and demand charge.
    """

    data: SiteData
    techs: tuple[Technology, ...]
    demand_charge: bool
    demand_interval_s: float = DEMAND_INTERVAL_S
    # the devices the program can size (ESS, inverter): the variables of the others are
    # left out (a smaller program, the same optimum as the full one with them excluded)
    devices: tuple[bool, bool] = (True, True)
    # an inverter-only program with the network's values: its data are parameters over
    # this many steps (0: constants), so that :meth:`load` takes another data set of the
    # site (the coupling loop's next probe) without building the program again
    capacity: int = 0
    problem: cp.Problem = field(init=False, repr=False)
    par: dict[str, cp.Parameter] = field(init=False, repr=False)
    planes: list = field(init=False, repr=False)       # per technology (A, B) parameters
    var: dict[str, cp.Variable] = field(init=False, repr=False)
    families: dict[str, Constraints] = field(init=False, repr=False)
    objective_terms: dict[str, list[cp.Expression]] = field(init=False, repr=False)
    steps: SiteSteps = field(init=False, repr=False)
    # (surplus steps, demand steps) of the program's variables: at least one each, and
    # the capacity's surplus steps
    shape: tuple[int, int] = field(init=False, repr=False)
    # each kept step's absorbed and discharged power [MW] (the joint program's terms;
    # None: the site does not discharge)
    flows: tuple[cp.Expression, cp.Expression | None] = field(init=False, repr=False)
    # the catchment's metering intervals over the demand steps and their means of the
    # demand [MW] (the nearest-site picture with an ESS; None otherwise)
    meter: tuple[sp.csr_matrix, np.ndarray] | None = field(init=False, repr=False)
    h_max: float = field(init=False, repr=False)    # the longest step at build [h]

    def __post_init__(self) -> None:
        d, n_k = self.data, len(self.techs)
        has_ess, has_inv = self.devices
        if not (has_ess or has_inv):
            raise ValueError(f"site {d.site}: a program needs an ESS or an inverter to size")
        if self.capacity and (has_ess or d.absorb_factor is None):
            raise ValueError("only an inverter's program with the network's values holds "
                             "its data as parameters (capacity)")
        steps = self.steps = SiteSteps.of(d)
        i_s, i_d = steps.surplus_index, steps.demand_index
        n_s, n_d = max(len(i_s), 1, self.capacity), max(len(i_d), 1)
        self.shape = (n_s, n_d)
        par = {name: cp.Parameter(shape, nonneg=True, name=name) for name, shape in (
            ("price", ()), ("export_value", ()), ("om_e", n_k), ("a_p", n_k),
            ("a_inv", ()), ("eta_c_h", n_k), ("inv_eta_d_h", n_k), ("soc_min", n_k),
            ("soc_max", n_k), ("c_rate", n_k), ("e_max", n_k), ("p_max", n_k),
            ("inv_max", ()), ("demand_charge", ()), ("e_min", n_k), ("p_min", n_k),
            ("inv_min", ()), ("x_slope", n_s), ("x_floor", n_s))}
        self.par = par
        self.h_max = float(d.hours.max()) if d.n_steps else 1.0
        var: dict[str, cp.Variable] = {}
        families: dict[str, Constraints] = {}
        absorbed, discharged_mw = None, None       # per kept step [MW]
        self.planes = []
        if has_ess:
            runs = step_runs(d, d.surplus_kw > 0)       # run index of every kept step
            n_r = max(int(runs.max()) + 1 if d.n_steps else 1, 1)
            # run sums of h / h_max over the surplus and the demand steps
            a_s = run_sum(runs[i_s], d.hours[i_s] / self.h_max, n_r, n_s)
            a_d = run_sum(runs[i_d], d.hours[i_d] / self.h_max, n_r, n_d)
            nxt = next_run(d, runs, n_r)
            shift = sp.csr_matrix((np.ones(n_r), (np.arange(n_r), nxt)), shape=(n_r, n_r)) \
                - sp.eye(n_r, format="csr")
            var.update(storage_variables(n_s, n_d, n_r, n_k))
            absorbed, discharged_mw = cp.sum(var["c"], axis=1), cp.sum(var["d"], axis=1)
            families["discharge"] = discharge_constraints(discharged_mw, steps.demand_mw)
            families["capacity"] = capacity_constraints(var, par)
            families["storage"] = storage_constraints(var, par, shift, a_s, a_d,
                                                      steps.year_hours[1])
            # the energy part's replacement: the largest of its planes (replacement_planes)
            self.planes = [(cp.Parameter(N_PLANES, name=f"rep_a{k}"),
                            cp.Parameter(N_PLANES, name=f"rep_b{k}")) for k in range(n_k)]
        if has_inv:
            var["P_inv"] = cp.Variable(nonneg=True, name="P_inv")
            x = var["x"] = cp.Variable(n_s, nonneg=True, name="x")
            absorbed = x if absorbed is None else absorbed + x
            families["inverter"] = inverter_constraints(var, par)
            if d.absorb_factor is not None:
                families["intake_floor"] = intake_floor_constraints(var, par)
        surplus: np.ndarray | cp.Parameter = steps.surplus_mw
        if self.capacity:
            # the data as parameters (load): each step's surplus [MW] and the value of a
            # MW the inverter takes there, price x factor + export value, x year-hours
            surplus = par["surplus"] = cp.Parameter(n_s, nonneg=True, name="surplus")
            par["x_value"] = cp.Parameter(n_s, name="x_value")
        families["surplus"] = surplus_constraints(absorbed, surplus)
        cost = cost_terms(var, par, self.planes)
        value = value_terms(var, par, steps, absorbed, discharged_mw, bool(self.capacity))
        objective = sum(cost[1:], cost[0]) - sum(value[1:], value[0])
        # the metered peak: the highest mean of the catchment's demand over a metering
        # interval (nearest-site picture; with the network's values the substations' own
        # peaks are metered, in the joint program of essize.sizing.joint)
        self.meter = None
        if len(i_d) and d.absorb_factor is None and has_ess:
            m = window_intervals(d, self.demand_interval_s)[:, i_d]
            self.meter = (m, m @ (d.demand_kw[i_d] / 1e3))
        charge: list[cp.Expression] = []
        if self.demand_charge and self.meter is not None:
            peak = var["peak"] = cp.Variable(nonneg=True, name="peak")
            families["demand_charge"] = demand_charge_constraints(peak, self.meter,
                                                                  discharged_mw)
            charge.append(par["demand_charge"] * peak)
            objective = objective + charge[0]
        self.flows = (absorbed, discharged_mw)
        self.families = families
        self.objective_terms = {"cost": cost, "value": value, "demand_charge": charge}
        self.problem = cp.Problem(cp.Minimize(objective),
                                  [c for fam in families.values() for c in fam.values()])
        self.var = var
        self.par = _slots_for_unused(par, self.problem)

    def load(self, data: SiteData) -> None:
        """Another data set of the same site into a program built with a ``capacity``
        (its data are parameters, set with the alternative's): no program is built."""
        if not self.capacity:
            raise ValueError("only a program built with a capacity loads new data")
        n = int((data.surplus_kw > 0).sum())
        if n > self.capacity or data.absorb_factor is None:
            raise ValueError(f"site {data.site}: {n} steps do not fit a program of "
                             f"{self.capacity}")
        self.data = data
        self.steps = SiteSteps.of(data)

    def set_values(self, econ: Economics, allow_ess: bool, allow_inv: bool) -> None:
        """Set every parameter (units scaled to MW, MWh, kEUR: EUR/kWh = kEUR/MWh)."""
        par, techs = self.par, self.techs
        if (allow_ess and not self.devices[0]) or (allow_inv and not self.devices[1]):
            raise ValueError(f"site {self.data.site}: the program was built without "
                             f"{'an ESS' if allow_ess and not self.devices[0] else 'an inverter'}"
                             f" to size")
        # network-measured values are at the AC side already; the nearest-site picture
        # values a discharged kWh at the AC energy it saves, ac_per_dc
        par["price"].value = econ.price * (econ.ac_per_dc if self.data.absorb_factor is None
                                           else 1.0)
        par["export_value"].value = econ.export_price * econ.eta_inv
        for (a, b), t in zip(self.planes, techs if self.planes else (), strict=True):
            a.value, b.value = econ.replacement(t.name)
        par["om_e"].value = np.array([econ.om_e[t.name] for t in techs])
        par["a_p"].value = np.array([econ.a_p[t.name] for t in techs])
        par["a_inv"].value = econ.a_inv
        h = self.h_max
        par["eta_c_h"].value = np.array([t.charge_efficiency * h for t in techs])
        par["inv_eta_d_h"].value = np.array([h / t.discharge_efficiency for t in techs])
        par["soc_min"].value = np.array([t.soc_min for t in techs])
        par["soc_max"].value = np.array([t.soc_max for t in techs])
        par["c_rate"].value = np.array([t.max_c_rate_per_h for t in techs])
        # bounds that never bind at an optimum (no window offers more energy to store than
        # all its surplus; no power above the highest surplus or demand, and the energy a
        # C-rate then asks for), or zero to exclude an investment; they keep the
        # interior-point iterates in scale
        p_top, s_top, offered = self.steps.tops
        window = min(t.soc_max - t.soc_min for t in techs)
        rate = min(t.max_c_rate_per_h for t in techs)
        e_top = 2.0 * max(offered / window, p_top / rate)
        par["e_max"].value = np.full(len(techs), e_top if allow_ess else 0.0)
        par["p_max"].value = np.full(len(techs), 2.0 * p_top if allow_ess else 0.0)
        par["inv_max"].value = 2.0 * s_top + 1e-3 if allow_inv else 0.0
        par["demand_charge"].value = econ.demand_charge
        par["e_min"].value = np.zeros(len(techs))
        par["p_min"].value = np.zeros(len(techs))
        par["inv_min"].value = 0.0
        par["x_slope"].value = np.zeros(par["x_slope"].shape)
        par["x_floor"].value = np.zeros(par["x_floor"].shape)
        if self.capacity:          # the data (load), the steps beyond them offer nothing
            f_a, _ = self.steps.factors
            par["surplus"].value = self._padded(self.steps.surplus_mw)
            par["x_value"].value = self._padded(par["price"].value * f_a
                                                + par["export_value"].value
                                                * self.steps.year_hours[0])

    def _padded(self, v: np.ndarray) -> np.ndarray:
        """A surplus steps' vector with zeros for the program's further steps."""
        return np.concatenate([v, np.zeros(self.shape[0] - len(v))])

    def prepare(self, econ: Economics, allow_ess: bool, allow_inv: bool,
                bounds: Bounds | None = None) -> None:
        """Set the parameters for one alternative (:meth:`set_values`), and ``bounds``:
        each technology's energy [kWh] and power [kW] and the inverter [kW] within given
        ranges (a trust region, :mod:`essize.sizing.coupling`), inside the
        alternative's."""
        self.set_values(econ, allow_ess, allow_inv)
        if bounds is not None:
            par = self.par
            for name, lo, hi in (("e", bounds.e_lo_kwh, bounds.e_hi_kwh),
                                 ("p", bounds.p_lo_kw, bounds.p_hi_kw),
                                 ("inv", bounds.inv_lo_kw, bounds.inv_hi_kw)):
                top = np.minimum(par[f"{name}_max"].value, np.asarray(hi) / 1e3)
                par[f"{name}_max"].value = top
                par[f"{name}_min"].value = np.minimum(np.asarray(lo) / 1e3, top)
            if allow_inv and self.data.absorb_factor is not None:
                self._intake_floor(float(par["inv_min"].value), float(par["inv_max"].value))

    def _intake_floor(self, lo: float, hi: float) -> None:
        """The inverter's intake as its controller takes it, within the trust region
        [lo, hi] of its rating P [MW]: an inverter above its on-voltage takes all it is
        offered up to its rating, x_t = min(a_t, P) with a_t the probe's intake (its
        rating is hi). That is concave in P; the program keeps x_t <= a_t and x_t <= P
        and, as the floor, the secant of min(a_t, P) between lo and hi (exact at both
        ends; a step offered less than lo takes all of it, one offered at least hi takes
        P). So the program cannot decline the power the controller would take where it
        is worth less than nothing (taken from powering trains, or raising a metered
        peak) by more than the secant's gap, which shrinks with the trust region. A
        region narrower than ``FLOOR_MIN_MW`` floors at min(a_t, lo)."""
        a = self.steps.surplus_mw
        f_lo, f_hi = np.minimum(a, lo), np.minimum(a, hi)
        slope = np.zeros_like(a) if hi - lo < FLOOR_MIN_MW else (f_hi - f_lo) / (hi - lo)
        self.par["x_slope"].value = self._padded(slope)
        self.par["x_floor"].value = self._padded(np.maximum(f_lo - slope * lo, 0.0))

    def solve(self, econ: Economics, allow_ess: bool, allow_inv: bool,
              solver: str = DEFAULT_SOLVER, label: str = "",
              bounds: Bounds | None = None) -> SiteSolution:
        """Solve for one alternative (``bounds``: see :meth:`prepare`); SolverError unless
        the solver reports optimal."""
        self.prepare(econ, allow_ess, allow_inv, bounds)
        status, elapsed = solve_problem(self.problem, solver, label)
        return self.solution(econ, status, elapsed)

    def solution(self, econ: Economics, status: str, elapsed: float,
                 problem: cp.Problem | None = None) -> SiteSolution:
        """The solution from the variables' values (once solved, status ``status`` in
        ``elapsed`` s); ``problem``: the program solved, when this site's is part of a
        joint one (its statistics; the objective is this site's part)."""
        stats = (problem or self.problem).solver_stats
        d, steps = self.data, self.steps
        i_s, i_d = steps.surplus_index, steps.demand_index
        wh_s, wh_d = steps.year_hours
        n_k, (n_s, n_d) = len(self.techs), self.shape

        def value(name: str, shape: Any) -> np.ndarray:
            """A variable's value, zero where the program has no such variable."""
            var = self.var.get(name)
            return np.zeros(shape) if var is None else np.asarray(var.value, dtype=float)

        e_mw, p_mw = value("E", n_k), value("P", n_k)
        e_kwh = np.where(e_mw * 1e3 < ZERO_KWH, 0.0, e_mw * 1e3)
        p_kw = np.where(p_mw * 1e3 < ZERO_KW, 0.0, p_mw * 1e3)
        inv_kw = float(value("P_inv", ())) * 1e3
        inv_kw = 0.0 if inv_kw < ZERO_KW else inv_kw
        # flows of a capacity reported as zero are solver round-off: zero them too
        dis = np.where(p_kw[None, :] > 0, value("d", (n_d, n_k)) * 1e3, 0.0)[: len(i_d)]
        chg = np.where(p_kw[None, :] > 0, value("c", (n_s, n_k)) * 1e3, 0.0)[: len(i_s)]
        x = (value("x", n_s) * 1e3 if inv_kw > 0 else np.zeros(len(wh_s)))[: len(i_s)]
        discharged = (wh_d[: len(i_d), None] * dis).sum(axis=0)       # kWh/yr per tech
        taken = float(wh_s[: len(i_s)] @ (chg.sum(axis=1) + x))
        exported = float(wh_s[: len(i_s)] @ x) * econ.eta_inv
        drawn_fall = None
        if steps.factors is not None:
            f_a, f_d = steps.factors
            drawn_fall = float(f_d[: len(i_d)] @ dis.sum(axis=1)
                               + f_a[: len(i_s)] @ (chg.sum(axis=1) + x))
        peak_before = peak_after = 0.0
        if self.meter is not None:           # the metered peak of the catchment [kW]
            m, mean_q = self.meter
            peak_before = 1e3 * float(mean_q.max())
            peak_after = float(np.max(1e3 * mean_q - m @ dis.sum(axis=1)))
        return SiteSolution(
            site=d.site, techs=tuple(t.name for t in self.techs), energy_kwh=e_kwh,
            power_kw=p_kw, inverter_kw=inv_kw, discharged_kwh_per_year=discharged,
            exported_kwh_per_year=exported, taken_kwh_per_year=taken,
            peak_reduction_kw=max(peak_before - peak_after, 0.0),
            objective_keur=float(self.problem.objective.value), status=status,
            iterations=int(stats.num_iters or 0),
            solve_time_s=float(stats.solve_time if stats.solve_time is not None
                               else elapsed),
            wall_time_s=elapsed, drawn_fall_kwh_per_year=drawn_fall)


def solve_problem(problem: cp.Problem, solver: str, label: str) -> tuple[str, float]:
    """Solve a sizing program, retrying with ``RETRY_OPTIONS`` and then the
    ``FALLBACK_SOLVERS`` while the solver stops short of optimal: its status and the time
    it took [s]. SolverError (InfeasibleError)
    unless the solver reports optimal: the programs are always feasible (no investment),
    so anything else is the solver's failure, never a result."""
    t0 = time.perf_counter()
    def tries() -> Iterator[tuple[str, dict[str, Any]]]:
        yield from ((solver, options) for options in RETRY_OPTIONS.get(solver, ({},)))
        installed = cp.installed_solvers()     # asked only when the first stops short
        yield from ((other, {}) for other in FALLBACK_SOLVERS
                    if other != solver and other in installed)

    for name, options in tries():
        try:
            with _quiet():
                problem.solve(solver=name, **options)
        except cp.SolverError as exc:
            if name != solver:
                continue        # a fallback that fails leaves the first's verdict
            raise SolverError(f"{label}: the solver {solver} failed ({exc}); the program "
                              f"is always feasible (no investment), so this points at "
                              f"badly scaled data: check the costs and prices of the "
                              f"sizing block") from None
        if problem.status in OK_STATUSES:
            break
    elapsed = time.perf_counter() - t0
    status = problem.status
    if status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
        raise InfeasibleError(f"{label}: the solver {solver} reports the sizing program "
                              f"infeasible ({status}); with no investment it is always "
                              f"feasible, so the solver failed: try --solver")
    if status not in OK_STATUSES:
        raise SolverError(f"{label}: the solver {solver} ended with status {status!r}, "
                          f"not optimal (likely cause: costs or prices many orders of "
                          f"magnitude apart); the result is not reported")
    return status, elapsed


@contextlib.contextmanager
def _quiet() -> Iterator[None]:
    """Keep solvers' banners off stdout (HiGHS prints one from C, which would break
    ``--json``) and CVXPY's internal bound-inference RuntimeWarnings out of the output."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as null, warnings.catch_warnings():
            warnings.filterwarnings("ignore", category=RuntimeWarning, module="cvxpy")
            # an inaccurate solution is retried or reported as an error, not a warning
            warnings.filterwarnings("ignore", message="Solution may be inaccurate",
                                    category=UserWarning)
            os.dup2(null.fileno(), 1)
            yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)
