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

    minimise   sum_k max_j (A_kj E_k + B_kj D_k) + a_P,k P_k + a_inv P_inv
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
               all variables >= 0

The demand charge is paid on a metered peak: the highest mean power over a metering
interval (``sizing.demand_interval_min``, 15 min by default; :func:`interval_matrix`), not
a 1 s peak. In this nearest-site picture the site's catchment demand stands in for the
substation's draw; with the network in the loop the substations' own metered peaks are
held, in the sites' programs joined (:mod:`essize.sizing.joint`).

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

Exact reductions (no approximation): steps with s' = q' = 0 change nothing (no self-
discharge) and are dropped; the program is solved in MW, MWh and kEUR (plain kW, kWh and
EUR make interior-point solvers stall). Built once per site with ``cp.Parameter``s for all
data, prices, costs, efficiencies and bounds, so the alternatives and sweeps re-solve
without rebuilding.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
import sys
import time
import warnings
from collections import OrderedDict
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import cvxpy as cp
import numpy as np
import pandas as pd
import scipy.sparse as sp

from essize.config import Technology
from essize.errors import InfeasibleError, SolverError
from essize.profiles import (
    ProfileResult,
)
from essize.sizing.economics import N_PLANES, Economics

DEFAULT_SOLVER = "CLARABEL"
DEMAND_INTERVAL_S = 900.0  # the demand charge's metering interval by default [s]
INTERVAL_PHASES = 4        # metering intervals start every this share of one [-]
FLOOR_MIN_MW = 1e-3        # a trust region narrower than this floors the intake flat [MW]
OK_STATUSES = (cp.OPTIMAL,)
# capacities below these are reported as zero (solver round-off at an optimum of zero)
ZERO_KWH = 1e-3
ZERO_KW = 1e-2
# settings tried in turn when a solver stops short of optimal (Clarabel can stall at
# "almost solved" where many planes of the replacement cost meet at E = 0); only an
# optimal status is ever reported. First Clarabel's defaults with a shorter iterative
# refinement of its KKT solves (at most 3 rounds, each kept only while it gains 50x; the
# defaults: 10 rounds while they gain 5x): on the example's programs Clarabel's time
# halves (16.96 -> 8.89 s) and every size agrees with the defaults' to 5e-14; the
# tolerances of the optimal status are the same.
RETRY_OPTIONS: dict[str, tuple[dict[str, Any], ...]] = {
    "CLARABEL": ({"iterative_refinement_stop_ratio": 50.0, "iterative_refinement_max_iter": 3},
                 {}, {"equilibrate_enable": False},
                 {"static_regularization_constant": 1e-7, "max_iter": 500}),
}

# --------------------------------------------------------------------------------------
# Data: one site's netted, compressed windows


@dataclass(frozen=True)
class SiteData:
    """A site's netted profile over all windows, idle steps dropped.

    surplus_kw, demand_kw, hours, weight : per kept step [kW], [kW], [h], [1/yr]
    next_step : index of the following step within the same window (cyclic)
    windows : (scenario, period, first kept step, kept steps, all steps, weight, dt_s,
        periodic: the window repeats, so that a metering interval may wrap around its end)
    netted_kwh_per_year : energy of min(surplus, demand) removed by netting [kWh/yr]
    absorb_factor, discharge_factor : per kept step, the fall in energy drawn from the
        grid at the substations' AC side per kWh the device absorbs or discharges there
        [-], measured in the network (:mod:`essize.sizing.coupling`); None: the nearest-site
        picture (a discharged kWh saves ``ac_per_dc``, an absorbed one nothing)
    """

    site: str
    surplus_kw: np.ndarray
    demand_kw: np.ndarray
    hours: np.ndarray
    weight: np.ndarray
    next_step: np.ndarray
    windows: pd.DataFrame
    netted_kwh_per_year: float
    surplus_kwh_per_year: float
    demand_kwh_per_year: float
    absorb_factor: np.ndarray | None = None
    discharge_factor: np.ndarray | None = None
    step_of: np.ndarray | None = None     # each kept step's index in its window

    @property
    def n_steps(self) -> int:
        return len(self.surplus_kw)

    @classmethod
    def from_windows(cls, site: str, windows: list[dict[str, Any]], storage: bool = True
                     ) -> SiteData:
        """``windows``: dicts with scenario, period, weight [1/yr], dt_s [s], surplus_kw and
        demand_kw arrays, optionally absorb_factor and discharge_factor (network-measured
        values, see the class). ``storage=False`` (a site that can only get an inverter):
        the demand is of no use there, so nothing is netted and all the surplus is
        offered."""
        parts, rows, start = [], [], 0
        factors = any("absorb_factor" in w for w in windows)
        netted = total_s = total_q = 0.0
        for w in windows:
            s = np.asarray(w["surplus_kw"], dtype=float)
            q = np.asarray(w["demand_kw"], dtype=float)
            if not storage:
                q = np.zeros_like(q)
            h = w["dt_s"] / 3600.0
            both = np.minimum(s, q)
            netted += w["weight"] * h * both.sum()
            total_s += w["weight"] * h * s.sum()
            total_q += w["weight"] * h * q.sum()
            s_net, q_net = s - both, q - both
            keep = (s_net > 0) | (q_net > 0)
            n = int(keep.sum())
            rows.append({"scenario": w["scenario"], "period": w["period"], "first": start,
                         "steps": n, "all_steps": len(s), "weight": w["weight"],
                         "dt_s": w["dt_s"], "periodic": bool(w.get("periodic", True))})
            if n:
                nxt = start + (np.arange(1, n + 1) % n)
                f_a = np.asarray(w.get("absorb_factor", np.zeros(len(s))), dtype=float)
                f_d = np.asarray(w.get("discharge_factor", np.ones(len(s))), dtype=float)
                parts.append((s_net[keep], q_net[keep], np.full(n, h),
                              np.full(n, float(w["weight"])), nxt, f_a[keep], f_d[keep],
                              np.flatnonzero(keep)))
            start += n
        cat = [np.concatenate([p[i] for p in parts]) if parts else np.zeros(0)
               for i in range(8)]
        return cls(site, cat[0], cat[1], cat[2], cat[3], cat[4].astype(int),
                   pd.DataFrame(rows), netted, total_s, total_q,
                   cat[5] if factors else None, cat[6] if factors else None,
                   cat[7].astype(int))


def profile_windows(prof: ProfileResult) -> dict[str, list[dict[str, Any]]]:
    """Every site's windows (one per scenario and period in steady state, one per scenario
    in day mode) with their weights [repetitions per year]."""
    out: dict[str, list[dict[str, Any]]] = {s: [] for s in prof.sites["site"]}
    table = prof.profiles
    blocks = table.groupby(["scenario", "period"], sort=False).indices
    for (scenario, run_key), rows in prof.periods.groupby(["scenario", "run"], sort=False):
        run = prof.runs[run_key]
        days = float(rows["days_per_year"].iloc[0])
        if run.periodic:
            for row in rows.itertuples():
                at = blocks.get((scenario, row.period), np.zeros(0, dtype=int))
                _add_windows(out, table.iloc[at], scenario, row.period, days * row.scale,
                             run.dt_s, True)
        else:   # a day run: the whole day is one window (it empties overnight anyway)
            mine = table[table["scenario"] == scenario]
            block = mine[mine["period"].isin(rows["period"])].drop_duplicates(["site", "t_s"])
            _add_windows(out, block, scenario, "day", days, run.dt_s, False)
    return out


def _add_windows(out: dict, block: pd.DataFrame, scenario: str, period: str, weight: float,
                 dt_s: float, periodic: bool) -> None:
    """Each site's window of ``block`` (its rows in time order), the sites in the order
    they first appear."""
    codes, sites = pd.factorize(block["site"].to_numpy())
    order = np.lexsort((block["t_s"].to_numpy(), codes))
    cuts = np.flatnonzero(np.diff(codes[order])) + 1
    surplus = np.split(block["surplus_kw"].to_numpy()[order], cuts)
    demand = np.split(block["demand_kw"].to_numpy()[order], cuts)
    for k, site in enumerate(sites if len(codes) else []):
        out[str(site)].append({"scenario": scenario, "period": period, "weight": weight,
                               "dt_s": dt_s, "periodic": periodic,
                               "surplus_kw": surplus[k], "demand_kw": demand[k]})


def interval_matrix(n_all: int, n: int, periodic: bool) -> sp.csr_matrix:
    """The (intervals x steps) matrix whose rows take the mean power of a window's metering
    intervals of ``n`` steps [-]. The meter's clock is not known, so the intervals start
    every 1 / ``INTERVAL_PHASES`` of an interval; a periodic window's intervals wrap
    around its end (it repeats), a day's do not (its last interval ends at its end); a
    window shorter than an interval is its own mean (as :func:`essize.plans.metered_peaks_kw`
    measures it)."""
    if n_all <= n:
        return sp.csr_matrix(np.full((1, max(n_all, 1)), 1.0 / max(n_all, 1))[:, :n_all])
    stride = max(1, n // INTERVAL_PHASES)
    starts = np.arange(0, n_all if periodic else n_all - n + 1, stride)
    if not periodic and starts[-1] != n_all - n:
        starts = np.append(starts, n_all - n)
    cols = (starts[:, None] + np.arange(n)[None, :]).ravel() % n_all
    rows = np.repeat(np.arange(len(starts)), n)
    return sp.csr_matrix((np.full(len(cols), 1.0 / n), (rows, cols)),
                         shape=(len(starts), n_all))


def window_intervals(d: SiteData, interval_s: float) -> sp.csr_matrix:
    """The metering intervals of every window of a site, over its kept steps: an
    (intervals x kept steps) matrix of interval means (:func:`interval_matrix`; a dropped
    step has no flow and adds nothing to a mean). Intervals without a kept step are left
    out."""
    offset = 0
    rows_all, cols_all, vals_all = [], [], []
    for w in d.windows.itertuples():
        if not w.steps:
            continue
        n = max(1, round(interval_s / w.dt_s))
        m = interval_matrix(int(w.all_steps), n, bool(w.periodic))
        m = m[:, d.step_of[w.first:w.first + w.steps]].tocoo()
        rows_all.append(m.row + offset)
        cols_all.append(m.col + w.first)
        vals_all.append(m.data)
        offset += m.shape[0]
    if not rows_all:
        return sp.csr_matrix((0, d.n_steps))
    out = sp.csr_matrix((np.concatenate(vals_all), (np.concatenate(rows_all),
                                                    np.concatenate(cols_all))),
                        shape=(offset, d.n_steps))
    return out[np.flatnonzero(out.getnnz(axis=1))]


# --------------------------------------------------------------------------------------
# The program of one site


@dataclass(frozen=True)
class Bounds:
    """Ranges of one site's capacities (per technology, and the inverter) [kWh, kW]."""

    e_lo_kwh: np.ndarray
    e_hi_kwh: np.ndarray
    p_lo_kw: np.ndarray
    p_hi_kw: np.ndarray
    inv_lo_kw: float
    inv_hi_kw: float


class _Slot:
    """A parameter's value where the program has no such parameter (:class:`SiteProgram`)."""

    def __init__(self, shape: tuple[int, ...]) -> None:
        self.shape = shape
        self.value: Any = None


def _slots_for_unused(par: dict[str, Any], problem: cp.Problem) -> dict[str, Any]:
    """``par`` with the parameters ``problem`` leaves out (another device's) in plain
    slots: setting a CVXPY parameter validates its value (0.2-0.5 ms each, on every
    solve)."""
    used = {id(q) for q in problem.parameters()}
    return {name: q if id(q) in used else _Slot(q.shape) for name, q in par.items()}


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
    builds it once per site (:func:`_loaded`).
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

    def __post_init__(self) -> None:
        d, n_k = self.data, len(self.techs)
        has_ess, has_inv = self.devices
        if not (has_ess or has_inv):
            raise ValueError(f"site {d.site}: a program needs an ESS or an inverter to size")
        if self.capacity and (has_ess or d.absorb_factor is None):
            raise ValueError("only an inverter's program with the network's values holds "
                             "its data as parameters (capacity)")
        self._derive(d)
        i_s, i_d = self._index
        n_s, n_d = max(len(i_s), 1, self.capacity), max(len(i_d), 1)
        self._shape = (n_s, n_d)
        s_mw = self._surplus_mw
        par = {name: cp.Parameter(shape, nonneg=True, name=name) for name, shape in (
            ("price", ()), ("export_value", ()), ("om_e", n_k), ("a_p", n_k),
            ("a_inv", ()), ("eta_c_h", n_k), ("inv_eta_d_h", n_k), ("soc_min", n_k),
            ("soc_max", n_k), ("c_rate", n_k), ("e_max", n_k), ("p_max", n_k),
            ("inv_max", ()), ("demand_charge", ()), ("e_min", n_k), ("p_min", n_k),
            ("inv_min", ()), ("x_slope", n_s), ("x_floor", n_s))}
        self.par = par
        self._h_max = float(d.hours.max()) if d.n_steps else 1.0
        var: dict[str, cp.Variable] = {}
        cons: list[cp.Constraint] = []
        absorbed, discharged_mw = None, None       # per kept step [MW]
        cost, value = [], []                       # the objective's terms [kEUR/yr]
        wh_s = self._wh[0]
        self.planes = []
        if has_ess:
            absorbed, discharged_mw = self._storage(var, cons, cost, value)
        if has_inv:
            inv = var["P_inv"] = cp.Variable(nonneg=True, name="P_inv")
            x = var["x"] = cp.Variable(n_s, nonneg=True, name="x")
            absorbed = x if absorbed is None else absorbed + x
            cons += [x <= inv, inv <= par["inv_max"], inv >= par["inv_min"]]
            if d.absorb_factor is not None:
                # the inverter's controller takes all it is offered up to its rating: a
                # floor on its intake (zero but in a trust region, see prepare)
                cons.append(x >= cp.multiply(par["x_slope"], inv) + par["x_floor"])
            cost.append(par["a_inv"] * inv)
        if self.capacity:
            # the data as parameters (load): each step's surplus [MW] and the value of a
            # MW the inverter takes there, price x factor + export value, x year-hours
            par["surplus"] = cp.Parameter(n_s, nonneg=True, name="surplus")
            par["x_value"] = cp.Parameter(n_s, name="x_value")
            cons.append(absorbed <= par["surplus"])
            value.append(par["x_value"] @ x)
        else:
            if has_inv:
                value.append(par["export_value"] * (wh_s @ x))
            cons.append(absorbed <= s_mw)   # surplus: charged, exported, the rest burnt
        if d.absorb_factor is not None and not self.capacity:
            # the network's measured value of each step's flows
            f_a, f_d = self._factors
            value.append(par["price"] * (f_a @ absorbed))
            if discharged_mw is not None:
                value.append(par["price"] * (f_d @ discharged_mw))
        objective = sum(cost[1:], cost[0]) - sum(value[1:], value[0])
        # the metered peak: the highest mean of the catchment's demand over a metering
        # interval (nearest-site picture; with the network's values the substations' own
        # peaks are metered, in the joint program of essize.sizing.joint)
        self._meter = None
        if len(i_d) and d.absorb_factor is None and has_ess:
            m = window_intervals(d, self.demand_interval_s)[:, i_d]
            self._meter = (m, m @ (d.demand_kw[i_d] / 1e3))
        if self.demand_charge and self._meter is not None:
            peak = cp.Variable(nonneg=True, name="peak")
            m, mean_q = self._meter
            cons.append(peak >= mean_q - m @ discharged_mw)
            objective = objective + par["demand_charge"] * peak
        # each kept step's absorbed and discharged power [MW] (the joint program's terms;
        # None: the site does not discharge)
        self.flows = (absorbed, discharged_mw)
        self.problem = cp.Problem(cp.Minimize(objective), cons)
        self.var = var
        self.par = _slots_for_unused(par, self.problem)

    def _storage(self, var: dict[str, cp.Variable], cons: list, cost: list, value: list
                 ) -> tuple[cp.Expression, cp.Expression]:
        """The storage's variables, constraints and objective terms (added to ``var``,
        ``cons``, ``cost`` and ``value``): each kept step's charged and discharged power
        [MW]. The stored energy per run start (the class docstring)."""
        d, par, n_k = self.data, self.par, len(self.techs)
        i_s, i_d = self._index
        n_s, n_d = self._shape
        runs = _runs(d, d.surplus_kw > 0)       # run index of every kept step
        n_r = max(int(runs.max()) + 1 if d.n_steps else 1, 1)
        h_max = self._h_max
        # run sums of h / h_max over the surplus and the demand steps
        a_s = _run_sum(runs[i_s], d.hours[i_s] / h_max, n_r, n_s)
        a_d = _run_sum(runs[i_d], d.hours[i_d] / h_max, n_r, n_d)
        nxt = _next_run(d, runs, n_r)
        shift = sp.csr_matrix((np.ones(n_r), (np.arange(n_r), nxt)), shape=(n_r, n_r)) \
            - sp.eye(n_r, format="csr")
        e_cap = var["E"] = cp.Variable(n_k, nonneg=True, name="E")
        p_cap = var["P"] = cp.Variable(n_k, nonneg=True, name="P")
        c = var["c"] = cp.Variable((n_s, n_k), nonneg=True, name="c")
        dis = var["d"] = cp.Variable((n_d, n_k), nonneg=True, name="d")
        e = var["e"] = cp.Variable((n_r, n_k), nonneg=True, name="e")
        charged, discharged_mw = cp.sum(c, axis=1), cp.sum(dis, axis=1)
        cons += [discharged_mw <= self._demand_mw, e_cap <= par["e_max"],
                 p_cap <= par["p_max"], e_cap >= par["e_min"], p_cap >= par["p_min"],
                 p_cap <= cp.multiply(par["c_rate"], e_cap)]
        for k in range(n_k):
            cons += [c[:, k] <= p_cap[k], dis[:, k] <= p_cap[k],
                     e[:, k] >= par["soc_min"][k] * e_cap[k],
                     e[:, k] <= par["soc_max"][k] * e_cap[k],
                     shift @ e[:, k] == par["eta_c_h"][k] * (a_s @ c[:, k])
                     - par["inv_eta_d_h"][k] * (a_d @ dis[:, k])]
        # MWh/yr per technology: a variable, so that the replacement's planes below share
        # one dense row of the constraint matrix (not one each)
        discharged = cp.Variable(n_k, name="discharged")
        cons.append(discharged == self._wh[1] @ dis)
        # the energy part's replacement: the largest of its planes (replacement_planes)
        self.planes = [(cp.Parameter(N_PLANES, name=f"rep_a{k}"),
                        cp.Parameter(N_PLANES, name=f"rep_b{k}")) for k in range(n_k)]
        cost += [cp.sum(cp.hstack([cp.max(a * e_cap[k] + b * discharged[k])
                                   for k, (a, b) in enumerate(self.planes)])),
                 par["om_e"] @ e_cap, par["a_p"] @ p_cap]
        if d.absorb_factor is None:
            value.append(par["price"] * cp.sum(discharged))
        return charged, discharged_mw

    def _derive(self, d: SiteData) -> None:
        """What the program and its solution take from the site's data: the surplus and
        the demand steps, their powers [MW], year-hours [h/yr] and values, and the
        bounds of set_values."""
        sur = d.surplus_kw > 0
        i_s, i_d = np.flatnonzero(sur), np.flatnonzero(~sur)
        self._index = (i_s, i_d)
        s_mw = d.surplus_kw[i_s] / 1e3 if len(i_s) else np.zeros(1)
        q_mw = d.demand_kw[i_d] / 1e3 if len(i_d) else np.zeros(1)
        self._surplus_mw, self._demand_mw = s_mw, q_mw
        wh = d.weight * d.hours                  # year-hours per step [h/yr]
        self._wh = (wh[i_s] if len(i_s) else np.zeros(1), wh[i_d] if len(i_d) else
                    np.zeros(1))
        if d.absorb_factor is not None:   # year-hours x value per kWh, per step [h/yr]
            self._factors = (
                (wh * d.absorb_factor)[i_s] if len(i_s) else np.zeros(1),
                (wh * d.discharge_factor)[i_d] if len(i_d) else np.zeros(1))
        # the most energy any window offers to store [MWh] (a bound for E, see set_values)
        win = np.repeat(np.arange(len(d.windows)), d.windows["steps"].to_numpy()) \
            if d.n_steps else np.zeros(0, dtype=int)
        offered = np.bincount(win, weights=d.surplus_kw * d.hours / 1e3,
                              minlength=max(len(d.windows), 1))
        self._tops = (max(float(s_mw.max()), float(q_mw.max()), 1e-3), float(s_mw.max()),
                      max(float(offered.max()), 1e-6))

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
        self._derive(data)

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
        h = self._h_max
        par["eta_c_h"].value = np.array([t.charge_efficiency * h for t in techs])
        par["inv_eta_d_h"].value = np.array([h / t.discharge_efficiency for t in techs])
        par["soc_min"].value = np.array([t.soc_min for t in techs])
        par["soc_max"].value = np.array([t.soc_max for t in techs])
        par["c_rate"].value = np.array([t.max_c_rate_per_h for t in techs])
        # bounds that never bind at an optimum (no window offers more energy to store than
        # all its surplus; no power above the highest surplus or demand, and the energy a
        # C-rate then asks for), or zero to exclude an investment; they keep the
        # interior-point iterates in scale
        p_top, s_top, offered = self._tops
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
            f_a, _ = self._factors
            par["surplus"].value = self._padded(self._surplus_mw)
            par["x_value"].value = self._padded(par["price"].value * f_a
                                                + par["export_value"].value * self._wh[0])

    def _padded(self, v: np.ndarray) -> np.ndarray:
        """A surplus steps' vector with zeros for the program's further steps."""
        return np.concatenate([v, np.zeros(self._shape[0] - len(v))])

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
        a = self._surplus_mw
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
        return self._solution(econ, status, elapsed)

    def _solution(self, econ: Economics, status: str, elapsed: float,
                  problem: cp.Problem | None = None) -> SiteSolution:
        """The solution from the variables' values; ``problem``: the program solved, when
        this site's is part of a joint one (its statistics; the objective is this
        site's part)."""
        stats = (problem or self.problem).solver_stats
        d = self.data
        i_s, i_d = self._index
        wh_s, wh_d = self._wh
        n_k, (n_s, n_d) = len(self.techs), self._shape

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
        if d.absorb_factor is not None:
            f_a, f_d = self._factors
            drawn_fall = float(f_d[: len(i_d)] @ dis.sum(axis=1)
                               + f_a[: len(i_s)] @ (chg.sum(axis=1) + x))
        peak_before = peak_after = 0.0
        if self._meter is not None:           # the metered peak of the catchment [kW]
            m, mean_q = self._meter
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
    """Solve a sizing program, retrying with ``RETRY_OPTIONS`` while the solver stops
    short of optimal: its status and the time it took [s]. SolverError (InfeasibleError)
    unless the solver reports optimal: the programs are always feasible (no investment),
    so anything else is the solver's failure, never a result."""
    t0 = time.perf_counter()
    for options in RETRY_OPTIONS.get(solver, ({},)):
        try:
            with _quiet():
                problem.solve(solver=solver, **options)
        except cp.SolverError as exc:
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


def _runs(d: SiteData, sur: np.ndarray) -> np.ndarray:
    """Run index of every kept step: a new run where the kind (surplus or demand) changes
    or a window starts."""
    if not d.n_steps:
        return np.zeros(0, dtype=int)
    new = np.ones(d.n_steps, dtype=bool)
    new[1:] = sur[1:] != sur[:-1]
    new[d.windows["first"].to_numpy()[d.windows["steps"].to_numpy() > 0]] = True
    return np.cumsum(new) - 1


def _run_sum(run_of: np.ndarray, weight: np.ndarray, n_runs: int, n_cols: int
             ) -> sp.csr_matrix:
    """Sparse (runs x steps) matrix adding each step's weight into its run."""
    return sp.csr_matrix((weight, (run_of, np.arange(len(run_of)))), shape=(n_runs, n_cols))


def _next_run(d: SiteData, runs: np.ndarray, n_runs: int) -> np.ndarray:
    """The run after each run within its window (cyclic: the last goes to the first)."""
    nxt = np.arange(1, n_runs + 1)
    for w in d.windows.itertuples():
        if w.steps:
            first, last = runs[w.first], runs[w.first + w.steps - 1]
            nxt[last] = first
    return np.minimum(nxt, n_runs - 1) if not d.n_steps else nxt




@dataclass(frozen=True)
class SiteSolution:
    """One site's optimum for one alternative (kWh, kW, kWh/yr, kEUR/yr)."""

    site: str
    techs: tuple[str, ...]
    energy_kwh: np.ndarray
    power_kw: np.ndarray
    inverter_kw: float
    discharged_kwh_per_year: np.ndarray
    exported_kwh_per_year: float
    taken_kwh_per_year: float         # charged plus exported before the inverter [kWh/yr]
    peak_reduction_kw: float
    objective_keur: float
    status: str
    iterations: int
    solve_time_s: float
    wall_time_s: float
    # the predicted fall in energy drawn at the substations' AC side [kWh/yr], from the
    # network-measured values (None: the nearest-site picture, ac_per_dc x discharge)
    drawn_fall_kwh_per_year: float | None = None

    @property
    def recovered_kwh_per_year(self) -> float:
        """Energy saved [kWh/yr]: in the network-consistent program the fall in energy
        drawn at the substations' AC side plus the energy exported (what the meter sees,
        as :func:`essize.plans.evaluate` measures it); in the nearest-site picture the
        energy put to use instead of burnt, discharged on the DC side plus exported."""
        if self.drawn_fall_kwh_per_year is not None:
            return self.drawn_fall_kwh_per_year + self.exported_kwh_per_year
        return float(self.discharged_kwh_per_year.sum()) + self.exported_kwh_per_year

    def capital_eur(self, econ: Economics) -> float:
        return (sum(econ.capex_e[t] * e + econ.capex_p[t] * p
                    for t, e, p in zip(self.techs, self.energy_kwh, self.power_kw, strict=True))
                + econ.capex_inv * self.inverter_kw)

    def om_eur(self, econ: Economics) -> float:
        return (sum(econ.om_share[t] * (econ.capex_e[t] * e + econ.capex_p[t] * p)
                    for t, e, p in zip(self.techs, self.energy_kwh, self.power_kw, strict=True))
                + econ.om_inv * econ.capex_inv * self.inverter_kw)

    def annual_saving_eur(self, econ: Economics) -> float:
        """Value of the energy recovered and of the lower demand charge [EUR/yr]."""
        drawn = (self.drawn_fall_kwh_per_year if self.drawn_fall_kwh_per_year is not None
                 else econ.ac_per_dc * float(self.discharged_kwh_per_year.sum()))
        return (econ.price * drawn + econ.export_price * self.exported_kwh_per_year
                + econ.demand_charge * self.peak_reduction_kw)

    def annualised_cost_eur(self, econ: Economics) -> float:
        """Annualised capital (replacement at calendar or cycle life) plus O&M [EUR/yr]:
        the objective's cost terms."""
        total = econ.a_inv * self.inverter_kw
        for t, e, p, dis in zip(self.techs, self.energy_kwh, self.power_kw,
                                self.discharged_kwh_per_year, strict=True):
            total += (econ.energy_cost(t, float(e), float(dis)) + econ.om_e[t] * e
                      + econ.a_p[t] * p)
        return total



def solve_site(data: SiteData, techs: tuple[Technology, ...], demand_charge: bool,
               econ: Economics, allow_ess: bool, allow_inv: bool, solver: str, label: str,
               bounds: Sequence[Bounds | None]) -> list[SiteSolution]:
    """One site's program built and solved once per entry of ``bounds`` (a job for the
    local cores, :func:`essize.workers.map_runs`: its arguments and results pickle)."""
    if (allow_ess, allow_inv) == (False, True) and data.absorb_factor is not None:
        program = _loaded(data, techs, demand_charge)
    else:
        program = SiteProgram(data, techs, demand_charge, devices=(allow_ess, allow_inv))
    return [program.solve(econ, allow_ess, allow_inv, solver, label, b) for b in bounds]


_LOADED: OrderedDict[tuple, SiteProgram] = OrderedDict()
LOADED_CACHE_SIZE = 64
CAPACITY_STEPS = 4        # a new loaded program's capacity: 2^(k / this) steps [-]
CAPACITY_SLACK = 1.5      # a loaded program serves data of at least 1 / this of it [-]


def _loaded(data: SiteData, techs: tuple[Technology, ...], demand_charge: bool
            ) -> SiteProgram:
    """An inverter's program with the network's values, from this process's cache, its
    data loaded (:meth:`SiteProgram.load`): the site's program of the least capacity
    that holds the data's surplus steps and at most ``CAPACITY_SLACK`` times them, or a
    new one of 2^(k / CAPACITY_STEPS) steps. The coupling loop's probes give a site new
    data at every step with about as many steps, so its program is built once and then
    only its parameters are set (CVXPY's compiled form reused, DPP)."""
    n = max(int((data.surplus_kw > 0).sum()), 1)
    fits = [(p.capacity, k) for k, p in _LOADED.items()
            if k[:3] == (data.site, len(techs), demand_charge)
            and n <= p.capacity <= CAPACITY_SLACK * n]
    if fits:
        key = min(fits)[1]
        program = _LOADED[key]
        _LOADED.move_to_end(key)
        program.techs = techs
        program.load(data)
        return program
    capacity = math.ceil(2.0 ** (math.ceil(CAPACITY_STEPS * math.log2(n) - 1e-9)
                                 / CAPACITY_STEPS))
    program = SiteProgram(data, techs, demand_charge, devices=(False, True),
                          capacity=capacity)
    _LOADED[(data.site, len(techs), demand_charge, capacity)] = program
    while len(_LOADED) > LOADED_CACHE_SIZE:
        _LOADED.popitem(last=False)
    return program


_PROGRAMS: OrderedDict[tuple, SiteProgram] = OrderedDict()
PROGRAM_CACHE_SIZE = 256


def _program(key: tuple, alt: str, own: tuple[str, ...], data: SiteData,
             techs: tuple[Technology, ...], demand_charge: bool,
             interval_s: float = DEMAND_INTERVAL_S,
             devices: tuple[bool, bool] = (True, True)) -> SiteProgram:
    """The compiled program of a site, reused while the profiles and the structure (the
    alternative's sites, the number of technologies, a demand charge or not and its
    metering interval) are the same: a sweep over prices, costs or technology data only
    sets its parameters."""
    cache_key = (key, alt, own, data.site, len(techs), demand_charge,
                 interval_s if demand_charge else None, devices)
    program = _PROGRAMS.get(cache_key)
    if program is None:
        program = _PROGRAMS[cache_key] = SiteProgram(data, techs, demand_charge,
                                                     interval_s, devices)
        while len(_PROGRAMS) > PROGRAM_CACHE_SIZE:
            _PROGRAMS.popitem(last=False)
    else:
        _PROGRAMS.move_to_end(cache_key)
        program.techs = techs
    return program


def solve_cached(data: SiteData, key: tuple, alt: str, own: tuple[str, ...],
                 techs: tuple[Technology, ...], demand_charge: bool, econ: Economics,
                 allow_ess: bool, allow_inv: bool, solver: str, label: str,
                 interval_s: float = DEMAND_INTERVAL_S) -> tuple[SiteSolution, float]:
    """One site's program from this process's cache (:func:`_program`) solved for one
    alternative, and the time its building took [s] (a job for the local cores)."""
    t0 = time.perf_counter()
    if allow_ess and not allow_inv and data.absorb_factor is None:
        nothing = screened(data, techs, demand_charge, econ, solver, label, interval_s)
        if nothing is not None:       # no ESS pays here: the program need not be built
            return nothing, 0.0
    program = _program(key, alt, own, data, techs, demand_charge, interval_s,
                       (allow_ess, allow_inv))
    build_s = time.perf_counter() - t0
    return program.solve(econ, allow_ess, allow_inv, solver, label), build_s


# the screen's tolerance: an ESS gaining less than a millionth of the annual cost of
# 1 MWh and 1 MW of the dearest technology, per MWh + MW of its sizes, counts as gaining
# nothing (the interior-point minimum of the screen is that far off its exact 0 when the
# costs and year-weights are large: -2.5e-6 kEUR/yr for costs of 1.8 kEUR/MWh/yr), and so
# does one gaining less than SCREEN_TOL_KEUR [kEUR/yr per MWh + MW] (free storage)
SCREEN_RTOL = 1e-6
SCREEN_TOL_KEUR = 1e-6


def screened(data: SiteData, techs: tuple[Technology, ...], demand_charge: bool,
             econ: Economics, solver: str, label: str,
             interval_s: float = DEMAND_INTERVAL_S) -> SiteSolution | None:
    """No investment, where a small program proves that no ESS pays at the site (the
    nearest-site picture, storage only: :class:`SiteProgram` with ``devices=(True,
    False)``); None where one might, and the full program must say how much.

    A relaxation of the site's program, by runs (the class docstring of
    :class:`SiteProgram`): each step's surplus and demand limits dropped, a run's charge
    C_r (surplus run) or discharge D_r (demand run) limited only by P h_r, with h_r its
    steps' hours (of demand steps with demand), and a run's discharge valued at the
    highest year-weight of its steps; the demand charge's saving bounded by the demand
    charge x the mean discharge over the peak's metering interval (a run's discharge at
    its steps' highest weight in that mean) and x the power sum P. The state of
    charge, C-rate, efficiency, replacement planes and O&M are the program's. Every
    solution of the program maps onto one of the relaxation with the same sizes and no
    higher objective, so the program's optimum is no lower than the relaxation's. The
    relaxation is a cone (its constraints and objective are positively homogeneous in
    all its variables), so its minimum over sizes with sum(E + P) <= 1 [MWh + MW] is 0
    where no device of any size gains, else negative: then zero sizes are the
    program's optimum, up to ``SCREEN_RTOL`` of a unit device's annual cost (at least
    ``SCREEN_TOL_KEUR``) per MWh + MW. For small sizes no step's
    limit binds, so without a demand charge the relaxation is exact there: the screen
    fails only where some small ESS does pay (with one, also where a run reaches beyond
    the peak's interval), and then the full program is solved.

    Units as the program's: MW, MWh, kEUR/yr; the objective's terms as
    :meth:`SiteProgram.set_values` sets them."""
    d, n_k = data, len(techs)
    if not d.n_steps or not n_k:
        return None
    sur = d.surplus_kw > 0
    runs = _runs(d, sur)
    n_r = int(runs.max()) + 1
    can_dis = ~sur & (d.demand_kw > 0)
    h_s = np.bincount(runs[sur], weights=d.hours[sur], minlength=n_r)
    h_d = np.bincount(runs[can_dis], weights=d.hours[can_dis], minlength=n_r)
    w_d = np.zeros(n_r)
    np.maximum.at(w_d, runs[can_dis], d.weight[can_dis])
    nxt = _next_run(d, runs, n_r)
    shift = sp.csr_matrix((np.ones(n_r), (np.arange(n_r), nxt)), shape=(n_r, n_r)) \
        - sp.eye(n_r, format="csr")
    e_cap = cp.Variable(n_k, nonneg=True)
    p_cap = cp.Variable(n_k, nonneg=True)
    c = cp.Variable((n_r, n_k), nonneg=True)          # charged per run [MWh]
    dis = cp.Variable((n_r, n_k), nonneg=True)        # discharged per run [MWh]
    e = cp.Variable((n_r, n_k), nonneg=True)          # stored at each run's start [MWh]
    discharged = w_d @ dis                            # per technology [MWh/yr]
    cons = [cp.sum(e_cap) + cp.sum(p_cap) <= 1.0]
    cost = []
    for k, t in enumerate(techs):
        a, b = econ.replacement(t.name)
        cons += [c[:, k] <= h_s * p_cap[k], dis[:, k] <= h_d * p_cap[k],
                 p_cap[k] <= t.max_c_rate_per_h * e_cap[k],
                 e[:, k] >= t.soc_min * e_cap[k], e[:, k] <= t.soc_max * e_cap[k],
                 shift @ e[:, k] == t.charge_efficiency * c[:, k]
                 - dis[:, k] / t.discharge_efficiency]
        cost += [cp.max(a * e_cap[k] + b * discharged[k]),
                 econ.om_e[t.name] * e_cap[k] + econ.a_p[t.name] * p_cap[k]]
    value = econ.price * econ.ac_per_dc * cp.sum(discharged)
    objective = 0.0                # the program's objective with no device [kEUR/yr]
    if demand_charge and can_dis.any():
        # the metered peak falls by no more than the mean discharge over the interval of
        # the peak without a device (interval i: mean_i - m_i d <= peak after), which a
        # run's discharge enters at most at its steps' highest weight in that interval's
        # mean, m_iq / h_q; nor by more than the power sum
        i_d = np.flatnonzero(~sur)
        m = window_intervals(d, interval_s)[:, i_d]
        mean = m @ (d.demand_kw[i_d] / 1e3)
        top = int(np.argmax(mean))
        objective = econ.demand_charge * float(mean[top])
        row = np.asarray(m[top].todense()).ravel() / d.hours[i_d]
        alpha = np.zeros(n_r)
        np.maximum.at(alpha, runs[i_d], row)
        fall = cp.Variable(nonneg=True)
        cons += [fall <= cp.sum(p_cap), fall <= alpha @ cp.sum(dis, axis=1)]
        value = value + econ.demand_charge * fall
    problem = cp.Problem(cp.Minimize(cp.sum(cp.hstack(cost)) - value), cons)
    status, elapsed = solve_problem(problem, solver, f"{label} (the screen of its ESS)")
    unit = max(float(np.max(econ.replacement(t.name)[0])) + econ.om_e[t.name]
               + econ.a_p[t.name] for t in techs)        # 1 MWh + 1 MW a year [kEUR/yr]
    if problem.value < -max(SCREEN_RTOL * unit, SCREEN_TOL_KEUR):
        return None
    stats = problem.solver_stats
    return dataclasses.replace(
        _nothing(d.site, techs), objective_keur=objective, status=status,
        iterations=int(stats.num_iters or 0),
        solve_time_s=float(stats.solve_time if stats.solve_time is not None else elapsed),
        wall_time_s=elapsed)


def _nothing(site: str, techs: tuple[Technology, ...]) -> SiteSolution:
    n = len(techs)
    return SiteSolution(site, tuple(t.name for t in techs), np.zeros(n), np.zeros(n), 0.0,
                        np.zeros(n), 0.0, 0.0, 0.0, 0.0, "no investment", 0, 0.0, 0.0)

