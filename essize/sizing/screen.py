"""The screen: a small program that proves where no ESS pays at a site before its program
(:class:`essize.sizing.program.SiteProgram`) is built.

In the nearest-site picture most candidate stations of a study earn nothing from an ESS;
building and solving their programs is most of the sizing's time. The screen is a
relaxation of the site's program by runs (:func:`screened`): a cone, whose minimum over
unit sizes is 0 exactly where no small ESS gains. Where it proves that, the site's solution
is to invest nothing at the program's objective without a device; elsewhere the full
program is solved (:func:`essize.sizing.program_cache.solve_cached`).
"""

from __future__ import annotations

import dataclasses

import cvxpy as cp
import numpy as np
import scipy.sparse as sp

from essize.config import Technology
from essize.sizing.economics import Economics
from essize.sizing.program import solve_problem
from essize.sizing.solution import SiteSolution, no_investment
from essize.sizing.windows import (
    DEMAND_INTERVAL_S,
    SiteData,
    next_run,
    step_runs,
    window_intervals,
)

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
    nearest-site picture, storage only: :class:`essize.sizing.program.SiteProgram`
    with ``devices=(True, False)``); None where one might, and the full program must say how much.

    A relaxation of the site's program, by runs (the class docstring of
    :class:`~essize.sizing.program.SiteProgram`): each step's surplus and demand limits
    dropped, a run's charge C_r (surplus run) or discharge D_r (demand run) limited only
    by P h_r, with h_r its steps' hours (of demand steps with demand), and a run's
    discharge valued at the highest year-weight of its steps; the demand charge's saving
    bounded by the demand charge x the mean discharge over the peak's metering interval (a
    run's discharge at its steps' highest weight in that mean) and x the power sum P. The
    state of charge, C-rate, efficiency, replacement planes and O&M are the program's.
    Every solution of the program maps onto one of the relaxation with the same sizes and
    no higher objective, so the program's optimum is no lower than the relaxation's. The
    relaxation is a cone (its constraints and objective are positively homogeneous in all
    its variables), so its minimum over sizes with sum(E + P) <= 1 [MWh + MW] is 0 where no
    device of any size gains, else negative: then zero sizes are the program's optimum, up
    to ``SCREEN_RTOL`` of a unit device's annual cost (at least ``SCREEN_TOL_KEUR``) per
    MWh + MW. For small sizes no step's limit binds, so without a demand charge the
    relaxation is exact there: the screen fails only where some small ESS does pay (with
    one, also where a run reaches beyond the peak's interval), and then the full program
    is solved.

    Units as the program's: MW, MWh, kEUR/yr; the objective's terms as
    :meth:`~essize.sizing.program.SiteProgram.set_values` sets them."""
    d, n_k = data, len(techs)
    if not d.n_steps or not n_k:
        return None
    sur = d.surplus_kw > 0
    runs = step_runs(d, sur)
    n_r = int(runs.max()) + 1
    can_dis = ~sur & (d.demand_kw > 0)
    h_s = np.bincount(runs[sur], weights=d.hours[sur], minlength=n_r)
    h_d = np.bincount(runs[can_dis], weights=d.hours[can_dis], minlength=n_r)
    w_d = np.zeros(n_r)
    np.maximum.at(w_d, runs[can_dis], d.weight[can_dis])
    nxt = next_run(d, runs, n_r)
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
        no_investment(d.site, techs), objective_keur=objective, status=status,
        iterations=int(stats.num_iters or 0),
        solve_time_s=float(stats.solve_time if stats.solve_time is not None else elapsed),
        wall_time_s=elapsed)
