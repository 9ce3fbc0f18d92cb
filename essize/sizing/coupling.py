"""The network in the sizing loop: the plan the program picks is the plan the network
confirms.

The site programs of :mod:`essize.sizing` are convex (CVXPY, Clarabel) and exact for the
data they are given. The nearest-site picture gives them a catchment's burnt power and
local demand, which the network does not bear out: a braking train's surplus reaches
several sites over lossy conductors, a device also takes power other trains would have
used (worth almost nothing: the substations then supply it), a discharging ESS lowers
conductor and substation losses, and what a site can take depends on what the others
take. Here the program's data come from the network itself, linearised around a
simulated operating point, and the loop is closed by simulation (sequential linear
programming with a trust region, e.g. J. Nocedal, S. J. Wright, "Numerical
Optimization", 2nd ed., Springer 2006, ch. 4 and 18):

1. **Probe.** The current plan, with every candidate site i of the alternative given
   ``rho`` x S_i more power (S_i: the site's own device, at least ``MIN_PROBE_KW``,
   :func:`~essize.sizing.probe.site_scales`) and every ESS ``rho`` x S_E,i more energy
   (S_E,i = S_i x ``PROBE_SECONDS``; the first technology's
   state-of-charge window, the state of charge cyclic as built), is simulated in every
   load scenario and period at the plan's controller thresholds. Per step t and site i it
   gives what the site absorbs, a_it (inverter intake, ESS charge) and discharges, g_it:
   the site's receptivity and acceptance with the other devices in place, the reach and
   the losses of every path and the voltage limits included, and what the controllers
   do with a little more of each device, an ESS running full or empty included. (A probe
   of unlimited energy, which never fills or empties, let the program schedule storage as
   no threshold controller does: on the example's supercapacitor case its plans came out
   22 % below their prediction in energy, 58 % in net benefit.)
2. **Values.** Against the network without devices, each step's fall in energy drawn
   from the grid at the substations' AC side, dD_t, is shared among the step's flows:
   dD_t = alpha_t sum_i a_it + delta_t sum_i g_it
   (:func:`~essize.sizing.probe.step_factors`). A kWh absorbed from a braking train that
   would have burnt it changes nothing drawn (alpha = 0, its value is in the discharge or
   the export); one taken from a powering train is drawn
   again by the substations (alpha < 0); a kWh discharged saves delta (> 1 where it
   also lowers the losses). An inverter's export reaches the AC side after its
   efficiency, exactly.
3. **Program.** Each site's program (:class:`essize.sizing.SiteProgram`) is solved with
   a_it as its surplus, g_it as its demand and those values per step; its capacities are
   bounded by the probe's (the trust region: each site's power within +- ``rho`` S_i and
   energy within +- ``rho`` S_E,i of the plan's, and at most the probe's). An
   inverter's controller takes all it is offered up to its rating, so its intake is
   floored at the secant of min(a_it, P) over the trust region
   (:meth:`essize.sizing.SiteProgram.prepare`): the program cannot decline intake worth
   less than nothing (taken from powering trains, or raising a metered peak) that the
   inverter would take. Its predicted saving is
   sum_t w h (alpha_t (c_t + x_t) + delta_t d_t + eta_inv x_t) [kWh/yr at the AC side].
   With a demand charge the sites share the substations' metered peaks, which the probe
   also measures per substation: the sites' programs are then joined into one
   (:mod:`essize.sizing.joint`) and its predicted saving adds the peaks' fall at the
   charge.
4. **Check.** The new plan is simulated as built (:func:`essize.plans.evaluate`: cyclic
   state of charge, its own thresholds) and valued. It is accepted if its simulated net
   benefit is not below the best so far (the first step always: the nearest-site
   start is no network prediction); otherwise ``rho`` halves. Each step also values the
   best plan in its new linearisation (the program with the plan's capacities held): a
   fresh prediction of it, from a probe nearer to it as ``rho`` shrinks. The loop ends
   when a plan within ``CHOOSE_PCT`` of the best simulated one has predicted and simulated
   saving and net benefit within ``AGREE_PCT`` and no step gains, or after
   ``MAX_ITERATIONS``; ``rho`` shrinks where the model's gain is not borne out, so the
   probe tends to the plan and the linearisation to its simulation.

5. **Thresholds.** The controller settings are outputs: once the sizes settle, the
   inverter's on-voltage and the ESS's charge and discharge thresholds are moved one at a
   time by ``THRESHOLD_STEP`` of the span from the highest no-load voltage U_0 to the
   regeneration limit U_max (within it: below U_0 an inverter would return the
   rectifiers' own power), each trial simulated, while the network's net benefit rises
   (at most ``THRESHOLD_ROUNDS`` moves); the sizes are then sized again at the thresholds
   found (``THRESHOLD_ITERATIONS`` steps).
6. **Local search.** Before that last sizing, the plan is polished in the network alone
   (:mod:`essize.sizing.search`): each site's sizes up and down, its device removed, a
   device added at a candidate site without one, each threshold moved, every trial
   simulated, the best taken while it gains (a pattern search whose step halves when
   none does). The loop steps by its linearisation, which is exact only near its probe,
   and with storage its path depends on how the probes fall; the search makes the
   plan one that no such change improves, whatever the path. The last sizing then
   steps once more from the polished plan, at a small radius.
   Then its thresholds are moved, sizes held, to raise the worst of its net benefit
   as set and with every threshold offset by the controllers' measurement error
   (:mod:`essize.sizing.band`), and the chosen plan's figures at the band's edges are
   reported.
7. **Prediction.** The chosen plan (the best simulated) is valued in the linearisation
   around it as built: a probe with each of its devices ``PREDICT_RHO`` x its own size
   larger and no device elsewhere, against the network with its own ESS sites bonded,
   the program solved with its capacities held. The loop's probes cannot give this:
   they put a device at every candidate site, so that the program may add one there,
   and their ESS bond the tracks at every candidate station, a network the plan does not
   build.

ESS are valued against the network with their sites bonded (an ESS node bonds both
tracks, as a cross bond would without storage: :func:`essize.plans.bonded_study`). The
simulated figures of the final plan are the verification; the iterations are kept (a
threshold trial with rho = 0, a step the solver or the network could not complete with
NaN). The runs of each simulation go to the local cores (:mod:`essize.workers`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from essize.config import Study
from essize.errors import ConvergenceError, SolverError
from essize.plans import PlanEvaluation, bonded_study, evaluate, plan_of
from essize.profiles import ProfileResult, profile_cached
from essize.progress import NO_PROGRESS, Progress, ProgressLike, as_progress
from essize.sizing.alternative import AlternativeResult
from essize.sizing.band import band_of, robust_thresholds
from essize.sizing.economics import Economics
from essize.sizing.joint import MeterWindow, solve_joint
from essize.sizing.probe import (
    MIN_PROBE_KW,
    PROBE_SECONDS,
    Labels,
    probe_study,
    probe_windows,
    simulate_runs,
    site_scales,
)
from essize.sizing.program import Bounds, SiteProgram
from essize.sizing.program_cache import solve_site
from essize.sizing.search import SEARCH_ROUNDS, local_search
from essize.sizing.solution import SiteSolution, no_investment
from essize.sizing.thresholds import (
    THRESHOLD_STEP,
    controller_thresholds,
    threshold_range,
    threshold_trials,
)
from essize.sizing.trials import (
    GAIN_TOL,
    GAIN_TOL_EUR,
    Coupled,
    Iteration,
    TrialMemo,
    evaluate_or_none,
)
from essize.sizing.windows import SiteData
from essize.workers import map_runs

MAX_ITERATIONS = 8
AGREE_PCT = 3.0            # predicted and simulated agree within this [%]
CHOOSE_PCT = 1.0           # an agreeing plan this close to the best simulated one wins [%]
FIXED_TOL = 1e-6           # capacities held "fixed" within this share (solver round-off)
THRESHOLD_ROUNDS = 2       # moves of the thresholds at most
THRESHOLD_ITERATIONS = 3   # steps of the sizes again at moved thresholds
# ... from this trust-region radius: the sizes are polished already, so the steps are
# small (each site's step is THRESHOLD_RHO x its scale, the scale at least MIN_PROBE_KW:
# a step of 6.25 kW or more)
THRESHOLD_RHO = 1.0 / 32.0
# the chosen plan's prediction: from a probe of each of its devices this much larger
# (:meth:`_Loop.predict`; on the example's supercapacitor case 1/32, 1/128 and 1/512 gave
# net benefit within 0.4, 1.9 and 2.3 % of the simulation for ESS, 1.8, 0.4 and 0.05 % for
# both; energy within 0.4 % for all)
PREDICT_RHO = 1.0 / 128.0


# --------------------------------------------------------------------------------------
# The loop


def _bounds(sol: SiteSolution | None, n_techs: int, ess: bool, inv: bool, step_kw: float,
            step_kwh: float, fixed: bool) -> Bounds:
    """The trust region around a site's capacities: each within +- the step, or (``fixed``)
    the capacities themselves (to the solver's tolerance)."""
    e = sol.energy_kwh if sol is not None else np.zeros(n_techs)
    p = sol.power_kw if sol is not None else np.zeros(n_techs)
    x = float(sol.inverter_kw) if sol is not None else 0.0
    if fixed:
        lo, hi = 1.0 - FIXED_TOL, 1.0 + FIXED_TOL
        return Bounds(e * lo, e * hi + FIXED_TOL, p * lo, p * hi + FIXED_TOL, x * lo,
                      x * hi + FIXED_TOL)
    zero = np.zeros(n_techs)
    return Bounds(np.maximum(e - step_kwh, 0.0) if ess else zero,
                  e + step_kwh if ess else zero, np.maximum(p - step_kw, 0.0) if ess else zero,
                  p + step_kw if ess else zero, max(x - step_kw, 0.0) if inv else 0.0,
                  x + step_kw if inv else 0.0)


def couple(study: Study, name: str, start: AlternativeResult, labels: Labels,
           base: ProfileResult, econ: Economics, solver: str, stats: dict[str, Any],
           start_evaluation: PlanEvaluation | None = None,
           progress: ProgressLike = None, memo: TrialMemo | None = None) -> Coupled:
    """Size one alternative with the network in the loop (the module docstring), from
    ``start`` (an :class:`essize.sizing.AlternativeResult`: the nearest-site optimum, or
    another alternative's network-consistent plan). ``labels``: every candidate site of
    the alternative -> (the substation that may get an inverter, the site that may get
    an ESS), either None; ``start_evaluation``: the start's simulation, if known.

    The sizes at fixed controller thresholds first; then each threshold the alternative
    uses (inverter on, ESS charge, ESS discharge) is moved by ``THRESHOLD_STEP`` of the
    span between the highest no-load voltage and the regeneration limit while the network
    says the plan earns more; the plan is polished by the local search
    (:func:`essize.sizing.search.local_search`), and its sizes are sized again from
    there. ``progress`` (:mod:`essize.progress`): a stage per loop, advanced as each iteration
    starts (the one running is shown). ``memo``: the plans the study's other alternatives'
    searches simulated (:class:`essize.sizing.trials.TrialMemo`)."""
    thresholds = start.thresholds or controller_thresholds(study)
    start = AlternativeResult(name, {s: sol for s, sol in start.sites.items()
                                     if s in labels}, econ, thresholds=thresholds)
    best = Coupled(start, start_evaluation or evaluate_or_none(study, start, base))
    if best.evaluation is None or (start_evaluation is None
                                   and best.evaluation.net_benefit_eur_per_year < 0):
        # a start that loses money in the network (or that it cannot solve) is a poor
        # centre for the trust region: start from no investment instead
        empty = AlternativeResult(name, {}, econ, thresholds=thresholds)
        best = Coupled(empty, evaluate(study, plan_of(study, empty), base))
    # the probe's ESS bond the tracks at their sites: its values are measured against the
    # network bonded there, so that storage is not credited with what a cross bond does
    ess_sites = [e for _, e in labels.values() if e is not None]
    bonded = bonded_study(study, ess_sites)
    reference = base if bonded is study else profile_cached(bonded, base.sites)
    # a start from the network (another alternative's plan) is a candidate: the result is
    # never below it
    candidates: list[Coupled] = [best] if start_evaluation is not None else []
    start_coupled = best if start_evaluation is not None else None
    log: list[Iteration] = []
    bar = as_progress(progress)
    loop = _Loop(study, name, labels, base, reference, econ, solver, stats, candidates, log,
                 bar)
    bar.stage(f"{name}: network-consistent sizing, iterations", total=MAX_ITERATIONS)
    best = loop.run(best, MAX_ITERATIONS)
    bar.stage(f"{name}: controller thresholds")
    moved = _move_thresholds(study, best, labels, base, log)
    bar.stage(f"{name}: local search around the plan, rounds", total=SEARCH_ROUNDS)
    moved, search = local_search(study, moved, labels, log, bar, memo)
    bar.stage(f"{name}: thresholds across the controllers' tolerance")
    moved, _ = robust_thresholds(study, moved, labels, log, memo)
    if moved is not best:
        bar.stage(f"{name}: sizing at the thresholds and sizes found, iterations",
                  total=THRESHOLD_ITERATIONS)
        best = loop.run(moved, THRESHOLD_ITERATIONS, rho=THRESHOLD_RHO, predict_centre=True)
    # the best simulated plan, with the prediction of the linearisation around it as
    # built; where that probe fails, the best agreeing plan if it is close to the best
    # simulated one, else the best with its latest prediction (the disagreement is
    # reported)
    chosen = loop.predict(best, PREDICT_RHO)
    if chosen is best:
        chosen = (_choose(candidates) if _settled(candidates, best)
                  else _latest(candidates, best))
    if (start_coupled is not None and start_coupled.evaluation.net_benefit_eur_per_year
            > chosen.evaluation.net_benefit_eur_per_year):
        # the thresholds' tolerance band trades the figure as set for its worst case, so
        # the plan can end below the start it was searched from: the start is a plan of
        # this alternative too, and the result is never below it
        chosen = dataclasses.replace(start_coupled)
    chosen.iterations = log
    chosen.search = search
    if any(s.inverter_kw > 0 or s.energy_kwh.sum() > 0
           for s in chosen.alternative.sites.values()):
        chosen.band = band_of(study, chosen.alternative,
                              chosen.evaluation.net_benefit_eur_per_year, memo)
    return chosen


@dataclass
class _Loop:
    """The trust-region iteration of :func:`couple` at the thresholds of its centre."""

    study: Study
    name: str
    labels: Labels
    base: ProfileResult
    reference: ProfileResult
    econ: Economics
    solver: str
    stats: dict[str, Any]
    candidates: list[Coupled]
    log: list[Iteration]
    progress: Progress = NO_PROGRESS

    def solve_all(self, best: Coupled, datas: dict[str, SiteData], meters: list[MeterWindow],
                  step_kw: dict[str, float], step_kwh: dict[str, float]
                  ) -> tuple[AlternativeResult, AlternativeResult]:
        """Every site's program from ``datas``, solved with its capacities held at the
        centre's (the model's value there) and within the trust region (the step): the two
        plans. Without a demand charge the sites' programs are independent: built and
        solved on the local cores; with one they are joined by the substations' metered
        peaks (``meters``, :mod:`essize.sizing.joint`) and solved as one."""
        techs = tuple(self.study.sizing.technologies)
        label = f"study {self.study.name or '<study>'}, alternative {self.name}"
        jobs, sites = [], []
        for site, (sub, ess_site) in self.labels.items():
            if datas[site].n_steps == 0:
                continue
            centre = best.alternative.sites.get(site)
            bounds = [_bounds(centre, len(techs), ess_site is not None, sub is not None,
                              step_kw[site], step_kwh[site], fixed)
                      for fixed in (True, False)]
            jobs.append((datas[site], techs, False, self.econ, ess_site is not None,
                         sub is not None, self.solver, f"{label}, site {site}", bounds))
            sites.append(site)
        falls = [0.0, 0.0]
        joined = self.econ.demand_charge > 0 and bool(jobs) and bool(meters)
        if joined:
            programs = [SiteProgram(job[0], techs, False, devices=(job[4], job[5]))
                        for job in jobs]
            joint = solve_joint(programs, meters, self.study.sizing.demand_interval_min
                                * 60.0, self.econ, [(job[4], job[5]) for job in jobs],
                                [[job[8][k] for job in jobs] for k in range(2)],
                                self.solver, label)
            solved = {site: [joint[k][0][site] for k in range(2)] for site in sites}
            falls = [joint[k][1] for k in range(2)]
            for k in range(2):      # one program, solved twice
                sol = joint[k][0][sites[0]]
                self.stats["iterations"] += sol.iterations
                self.stats["solve_time_s"] += sol.solve_time_s
                self.stats["problems"] += 1
        else:
            solved = dict(zip(sites, map_runs(solve_site, jobs), strict=True))
        plans = []
        for k in range(2):
            sols = {}
            for site in self.labels:
                if site not in solved:
                    sols[site] = no_investment(site, techs)
                    continue
                sol = sols[site] = solved[site][k]
                if not joined:
                    self.stats["iterations"] += sol.iterations
                    self.stats["solve_time_s"] += sol.solve_time_s
                    self.stats["problems"] += 1
            plans.append(AlternativeResult(self.name, sols, self.econ,
                                           thresholds=best.alternative.thresholds,
                                           peak_reduction_kw=falls[k]))
        return plans[0], plans[1]

    def linearise(self, best: Coupled, rho: float, floor: float = MIN_PROBE_KW,
                  kind: str = "step"
                  ) -> tuple[AlternativeResult, AlternativeResult, dict[str, SiteData]] | None:
        """The probe around ``best``'s plan at trust-region radius ``rho`` (each site's
        step ``rho`` x :func:`site_scales` with ``floor``) simulated and solved: the
        program with the plan's capacities held (its value of the plan) and within the
        trust region, with the data, or None where the network cannot solve the probe or
        the solver a site's program (each logged, as ``kind``)."""
        current = best.alternative.sites
        step_kw = {site: rho * s
                   for site, s in site_scales(current, self.labels, floor).items()}
        step_kwh = {site: s * PROBE_SECONDS / 3600.0 for site, s in step_kw.items()}
        inv_probe, ess_probe, ess_energy = {}, {}, {}
        for site, (sub, ess_site) in self.labels.items():
            sol = current.get(site)
            if sub is not None:
                inv_probe[sub] = (float(sol.inverter_kw) if sol else 0.0) + step_kw[site]
            if ess_site is not None:
                ess_probe[ess_site] = (float(sol.power_kw.sum()) if sol else 0.0) \
                    + step_kw[site]
                ess_energy[ess_site] = (float(sol.energy_kwh.sum()) if sol else 0.0) \
                    + step_kwh[site]
        probe = probe_study(self.study, inv_probe, ess_probe,
                            best.alternative.thresholds, ess_energy)
        try:
            runs = simulate_runs(probe)
            windows, meters = probe_windows(self.study, self.reference, runs, self.labels,
                                            self.econ.ac_per_dc)
            datas = {site: SiteData.from_windows(site, windows[site],
                                                 storage=ess is not None)
                     for site, (_, ess) in self.labels.items()}
            here, new = self.solve_all(best, datas, meters, step_kw, step_kwh)
        except (ConvergenceError, SolverError):
            # a probe the network cannot solve (no operating point at some step), or a
            # site's program the solver could not bring to optimal (only optimal is ever
            # used): no step from these data
            self.log.append(Iteration(rho, False, math.nan, math.nan, math.nan, math.nan,
                                      kind=kind))
            return None
        return here, new, datas

    def predict(self, best: Coupled, rho: float) -> Coupled:
        """``best`` with the prediction of the linearisation around it as built: a probe
        at radius ``rho`` with each of its devices ``rho`` x its own size larger and no
        probe device where the plan has none, valued against the network with its own
        ESS sites bonded (as :func:`essize.plans.evaluate` values it). The loop's probes
        put a device at every candidate site, so that the program may add one there, and
        their ESS bond the tracks at every candidate station: a plan's value in them is
        that of the plan in another network (on the example's supercapacitor case,
        ``both``'s plan was predicted 4.5 % low at rho = 1/512, the loop's new plans
        there within 0.2 %). ``best`` as it is where the probe fails; logged as a step
        of kind "prediction"."""
        sites = best.alternative.sites
        own = {}
        for site, (sub, ess_site) in self.labels.items():
            sol = sites.get(site)
            if sol is None:
                continue
            roles = (sub if sol.inverter_kw > 0 else None,
                     ess_site if sol.energy_kwh.sum() > 0 else None)
            if roles != (None, None):
                own[site] = roles
        if not own:
            return best
        bonded = bonded_study(self.study, [e for _, e in own.values() if e is not None])
        reference = self.base if bonded is self.study else profile_cached(bonded,
                                                                          self.base.sites)
        lin = dataclasses.replace(self, labels=own, reference=reference).linearise(
            best, rho, floor=0.0, kind="prediction")
        if lin is None:
            return best
        here, _, datas = lin
        held = _held(here, best.alternative)
        held = dataclasses.replace(held, sites={**{s: sol for s, sol in sites.items()
                                                   if s not in own}, **held.sites})
        out = Coupled(held, best.evaluation, [], datas)
        self.log.append(Iteration(rho, True, held.recovered_mwh_per_year,
                                  best.evaluation.recovered_mwh_per_year,
                                  held.net_benefit_eur,
                                  best.evaluation.net_benefit_eur_per_year,
                                  kind="prediction"))
        return out

    def run(self, best: Coupled, iterations: int, rho: float = 1.0,
            predict_centre: bool = False) -> Coupled:
        """Up to ``iterations`` steps from ``best``, the first of trust-region radius
        ``rho``; the best simulated plan. ``predict_centre``: ``best``'s prediction is
        stale (its thresholds were moved): the first linearisation's model at it (the
        capacities held) is its prediction, and it becomes a candidate."""
        for n_iter in range(iterations):
            self.progress.advance()
            lin = self.linearise(best, rho)
            if lin is None:
                rho *= 0.25         # a smaller step around the best plan instead
                continue
            here, new, datas = lin
            # the best plan valued in this linearisation (its capacities held): a fresh
            # prediction of it, from a probe nearer to it as the trust region shrinks; a
            # candidate (its plan and simulation are the best's)
            centre = Coupled(_held(here, best.alternative), best.evaluation, [], datas)
            self.candidates.append(centre)
            if predict_centre and n_iter == 0:
                best = centre
                self.log.append(Iteration(rho, True, here.recovered_mwh_per_year,
                                          best.evaluation.recovered_mwh_per_year,
                                          here.net_benefit_eur,
                                          best.evaluation.net_benefit_eur_per_year))
            gain = new.net_benefit_eur - here.net_benefit_eur
            if gain <= max(GAIN_TOL * abs(best.evaluation.net_benefit_eur_per_year),
                           GAIN_TOL_EUR) and _settled(self.candidates, best):
                break   # no gain in reach, and a plan whose prediction agrees is at hand
            try:
                ev = evaluate(self.study, plan_of(self.study, new), self.base)
            except ConvergenceError:
                # a plan the network cannot solve (no operating point at some step) is no
                # candidate: a smaller step around the best plan instead
                self.log.append(Iteration(rho, False, new.recovered_mwh_per_year, math.nan,
                                          new.net_benefit_eur, math.nan))
                rho *= 0.25
                continue
            actual = ev.net_benefit_eur_per_year - best.evaluation.net_benefit_eur_per_year
            ratio = actual / gain if gain > 0 else -1.0
            self.log.append(Iteration(rho, actual > 0, new.recovered_mwh_per_year,
                                      ev.recovered_mwh_per_year, new.net_benefit_eur,
                                      ev.net_benefit_eur_per_year))
            self.candidates.append(Coupled(new, ev, [], datas))
            if actual > 0:
                best = self.candidates[-1]
            rho = (min(2.0 * rho, 1.0) if ratio > 0.75 else rho if ratio > 0.25
                   else 0.25 * rho if ratio < 0 else 0.5 * rho)
        return best


def _latest(candidates: list[Coupled], best: Coupled) -> Coupled:
    """``best`` with the latest prediction of its plan among the candidates (the same plan
    valued in a later linearisation shares its simulation)."""
    same = [c for c in candidates if c.evaluation is best.evaluation]
    return same[-1] if same else best


def _held(here: AlternativeResult, centre: AlternativeResult) -> AlternativeResult:
    """``here`` (the program solved with the centre's capacities held, to the solver's
    tolerance) with the centre's capacities exactly: the plan it describes is the centre's,
    whose simulation it is compared with."""
    sites = {}
    for site, sol in here.sites.items():
        c = centre.sites.get(site)
        sites[site] = sol if c is None else dataclasses.replace(
            sol, energy_kwh=c.energy_kwh, power_kw=c.power_kw, inverter_kw=c.inverter_kw)
    return dataclasses.replace(here, sites=sites)


def _move_thresholds(study: Study, best: Coupled, labels: Labels, base: ProfileResult,
                     log: list[Iteration]) -> Coupled:
    """The plan with its thresholds moved one step (``THRESHOLD_STEP`` of the span,
    :func:`threshold_trials`) at a time while the network says it earns more (coordinate
    search; each trial a simulation, logged with rho = 0)."""
    if not best.alternative.sites:
        return best
    span = threshold_range(study)
    step = THRESHOLD_STEP * (span[1] - span[0])
    current = best
    for _ in range(THRESHOLD_ROUNDS):
        better = None
        for alt in threshold_trials(current.alternative, labels, span, step):
            ev = evaluate_or_none(study, alt, base)
            if ev is None:
                continue
            log.append(Iteration(0.0, False, math.nan, ev.recovered_mwh_per_year,
                                 math.nan, ev.net_benefit_eur_per_year, kind="threshold"))
            top_net = (better or current).evaluation.net_benefit_eur_per_year
            if ev.net_benefit_eur_per_year > top_net + GAIN_TOL_EUR:
                better = Coupled(alt, ev)
                log[-1].accepted = True
        if better is None:
            break
        current = better
    return current


def _settled(candidates: list[Coupled], best: Coupled) -> bool:
    """A candidate whose prediction agrees with its simulation is within ``CHOOSE_PCT``
    of the best simulated one."""
    pick = _choose(candidates)
    return pick is not None and pick.evaluation.net_benefit_eur_per_year >= \
        best.evaluation.net_benefit_eur_per_year - CHOOSE_PCT / 100 * abs(
            best.evaluation.net_benefit_eur_per_year)


def _choose(candidates: list[Coupled]) -> Coupled | None:
    """The candidate with the highest simulated net benefit among those whose prediction
    agrees with the simulation within ``AGREE_PCT`` (None if none does)."""
    agreeing = [c for c in candidates if c.agreement_pct <= AGREE_PCT]
    return max(agreeing, key=lambda c: c.evaluation.net_benefit_eur_per_year, default=None)
