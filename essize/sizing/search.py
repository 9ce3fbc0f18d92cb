"""Local search around the network-consistent plan: the plan no perturbation improves.

The trust-region loop of :mod:`essize.sizing.coupling` steps by the linearised network's
model, which is exact only near its probe, and with storage in the loop its path depends
on how the probes fall: on the example's supercapacitor case it settled on a dozen ESS
of 8 kW where runs of other days had found plans that earn twice as much. So the plan it
settles on is polished by the network itself, with no model: a pattern search (compass
search; T. G. Kolda, R. M. Lewis, V. Torczon, "Optimization by direct search: new
perspectives on some classical and modern methods", SIAM Review 45(3), 2003, sec. 3)
over the plan's sizes and sites, every trial simulated as built
(:func:`essize.plans.evaluate`: cyclic state of charge, the plan's thresholds).

A round's trials, each from the current plan with one change of relative size f:

- each ESS: energy and power together x (1 + f) and x (1 - f), energy alone x (1 + f)
  and x (1 - f), and the ESS removed;
- each inverter: x (1 + f), x (1 - f), removed;
- at each candidate site without one: an ESS of f x the plan's largest ESS power (at
  least ``MIN_PROBE_KW``) with the plan's median energy-to-power ratio (none:
  ``PROBE_SECONDS``), and an inverter of f x the plan's largest (at least
  ``MIN_PROBE_KW``);
- each controller threshold the plan's devices use moved up and down by
  ``THRESHOLD_STEP`` x (f / ``SEARCH_STEP``) of the span from U_0 to U_max
  (:func:`essize.sizing.thresholds.threshold_trials`).

The round's trials are simulated together on the local cores
(:func:`essize.workers.map_runs`), and then the plan with every site's best improving
change at once (where changes at several sites improve it). The best of these replaces
the plan if its simulated net benefit is higher by more than ``GAIN_TOL`` of it (at least
``GAIN_TOL_EUR``), and f doubles (up to ``SEARCH_MAX_STEP``); else f halves. A plan
already simulated in the search (a device removed, tried again after a round that did not
gain) is not simulated again.

**Screening.** In a study of several load scenarios, a round's trials are first
simulated in its scenario of most days alone (:func:`screening_study`; on the example the
weekday, 248 of 365 days and a third of the runs). A trial's gain there is estimated as
k dS - dC: its change of annual saving in the screening, scaled by k, the plan's saving
over the year over its saving in the screening, less its change of annualised cost. (On
the example's supercapacitor ESS plan these estimates correlate with the year's gains at
0.996, the unscaled screened net benefit at 0.65: the costs are the year's, the saving
a part's.) Only the ``SCREEN_KEEP`` trials with the largest estimated gain (and a
positive one), and the plan with every site's best of those changes at once, are
simulated in every scenario, and only those full figures move the plan. A round is a
screened one while it gains; the round that would end the search (no full trial gains
and f is about to fall below ``SEARCH_MIN_STEP``) simulates every trial in every
scenario instead, and if one gains the search goes on from it. (In full rounds the
example's supercapacitor case took 1,287 trials for ``ess``, 0.1 s of one core each.)

The search has converged when f falls below ``SEARCH_MIN_STEP``: at its last step (the
least at or above ``SEARCH_MIN_STEP``) no size changed, no device removed or added and
no threshold moved gains more than the tolerance, every trial simulated in every
scenario; at the steps between the last gain and that one, none gained in the screening.
``SEARCH_ROUNDS`` only bounds the time: a search stopped there says so
(:class:`SearchEnd`, in the verification and the report), since its plan's
neighbourhood may still hold a better one. (A cap of 10 rounds stopped the example's
supercapacitor ESS plan right after a round that gained, and removing one of its ESS
then earned 1.1 % more.) Its result has no prediction of its own: the loop steps once
more from it and values the plan it chooses in the linearisation around it as built
(:func:`essize.sizing.coupling.couple`).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from essize.config import Study, Technology, study_with
from essize.plans import PlanEvaluation, plan_of
from essize.profiles import candidate_sites
from essize.progress import NO_PROGRESS, Progress
from essize.sizing.alternative import AlternativeResult
from essize.sizing.probe import MIN_PROBE_KW, PROBE_SECONDS, Labels
from essize.sizing.solution import no_investment
from essize.sizing.thresholds import THRESHOLD_STEP, threshold_range, threshold_trials
from essize.sizing.trials import GAIN_TOL, GAIN_TOL_EUR, Coupled, Iteration, evaluate_or_none
from essize.workers import map_runs

SEARCH_STEP = 0.25        # the first relative change of a size [-]
SEARCH_MAX_STEP = 0.5     # ... doubled after a round that gains, up to this [-]
SEARCH_MIN_STEP = 0.06    # the search ends when the change falls below this [-]
SEARCH_ROUNDS = 40        # rounds of trials at most: a bound on the time, not a criterion
SCREEN_KEEP = 8           # trials of a screened round simulated in every scenario


def neighbours(alt: AlternativeResult, labels: Labels, f: float,
               techs: tuple[Technology, ...]) -> list[AlternativeResult]:
    """The trial plans of a round around ``alt`` (an
    :class:`essize.sizing.AlternativeResult`) with relative change ``f`` (the module
    docstring), each an alternative with one site's solution changed (its prediction
    stale: only its capacities are meant)."""
    sites = alt.sites
    ess_p = [float(s.power_kw.sum()) for s in sites.values() if s.energy_kwh.sum() > 0]
    ratios = [float(s.energy_kwh.sum() / s.power_kw.sum()) for s in sites.values()
              if s.energy_kwh.sum() > 0 and s.power_kw.sum() > 0]
    inv = [float(s.inverter_kw) for s in sites.values() if s.inverter_kw > 0]
    add_p = f * max(max(ess_p, default=0.0), MIN_PROBE_KW)
    add_h = float(np.median(ratios)) if ratios else PROBE_SECONDS / 3600.0
    add_inv = f * max(max(inv, default=0.0), MIN_PROBE_KW)
    first = np.zeros(len(techs))
    if len(techs):
        first[0] = 1.0

    def changed(site: str, **sizes: Any) -> AlternativeResult:
        sol = sites.get(site) or no_investment(site, techs)
        return dataclasses.replace(alt, sites={**sites,
                                               site: dataclasses.replace(sol, **sizes)})

    trials = []
    for site, (sub, ess_site) in labels.items():
        sol = sites.get(site) or no_investment(site, techs)
        if ess_site is not None:
            e, p = sol.energy_kwh, sol.power_kw
            if e.sum() > 0 and p.sum() > 0:
                for k in (1.0 + f, 1.0 - f):
                    trials.append(changed(site, energy_kwh=e * k, power_kw=p * k))
                    trials.append(changed(site, energy_kwh=e * k))
                trials.append(changed(site, energy_kwh=e * 0.0, power_kw=p * 0.0))
            else:
                trials.append(changed(site, energy_kwh=first * add_p * add_h,
                                      power_kw=first * add_p))
        if sub is not None:
            if sol.inverter_kw > 0:
                for k in (1.0 + f, 1.0 - f, 0.0):
                    trials.append(changed(site, inverter_kw=float(sol.inverter_kw) * k))
            else:
                trials.append(changed(site, inverter_kw=add_inv))
    return trials


def _trial(study: Study, alt: AlternativeResult, near: AlternativeResult | None = None
           ) -> PlanEvaluation | None:
    """The simulated evaluation of a trial plan (None where the network cannot solve
    it), against the study's own network without devices and without per-site profiles
    (the figures do not depend on them): a job for the local cores. ``near``: the plan
    the trial perturbs, whose steps an inverter trial shares where they solve it too
    (:func:`essize.plans.evaluate`)."""
    return evaluate_or_none(study, alt, None, sites=candidate_sites(study).iloc[:0],
                            near=near)


def screening_study(study: Study) -> Study | None:
    """The study with its scenario of most days alone (the first of those), on which a
    round's trials are screened (the module docstring); None for a study of one
    scenario (its trials are simulated in full at once)."""
    scenarios = study.scenario_list
    if len(scenarios) < 2:
        return None
    top = max(scenarios, key=lambda sc: sc.days_per_year)
    return study_with(study, {"scenarios": [top.model_dump(exclude_none=True)]})


def combined(alt: AlternativeResult, better: list[AlternativeResult]
             ) -> AlternativeResult | None:
    """``alt`` with the changes of every trial in ``better`` (best first) that changes a
    site no earlier one changed: the improving directions of a round taken at once."""
    sites = dict(alt.sites)
    done: set[str] = set()
    for trial in better:
        diff = [s for s, sol in trial.sites.items() if sol is not alt.sites.get(s)]
        if len(diff) == 1 and diff[0] not in done:
            sites[diff[0]] = trial.sites[diff[0]]
            done.add(diff[0])
    return dataclasses.replace(alt, sites=sites) if len(done) > 1 else None


@dataclasses.dataclass(frozen=True)
class SearchEnd:
    """How a local search ended: ``rounds`` run (``gains`` of them improving the plan),
    ``converged`` (the step fell below ``SEARCH_MIN_STEP``: no trial of the last rounds
    gained) or stopped at ``SEARCH_ROUNDS``, the relative step ``step`` it ended at, the
    plans it simulated in every scenario (``trials``) and in the screening alone
    (``screened``)."""

    rounds: int
    gains: int
    converged: bool
    step: float
    trials: int
    screened: int = 0

    def to_dict(self) -> dict[str, Any]:
        return {"rounds": self.rounds, "gains": self.gains, "converged": self.converged,
                "final_step": self.step, "trials": self.trials,
                "screened_trials": self.screened, "round_cap": SEARCH_ROUNDS}


def describe(end: dict[str, Any]) -> str:
    """One sentence for the report on how a search ended (:meth:`SearchEnd.to_dict`)."""
    def rounds(n: int) -> str:
        return f"{n} round{'' if n == 1 else 's'}"

    if end["converged"]:
        return (f"the local search converged in {rounds(end['rounds'])} ({end['gains']} "
                f"improved the plan): at its last step, "
                f"{200 * end['final_step']:.3g} % of a size, no size changed, no device "
                f"removed or added and no threshold moved gains more than "
                f"{100 * GAIN_TOL:.3g} % (and {GAIN_TOL_EUR:,.0f} EUR/yr), every trial "
                f"simulated in every load scenario")
    return (f"the local search stopped at its cap of {rounds(end['round_cap'])} while still "
            f"finding gains (step {100 * end['final_step']:.0f} %): a better plan may lie "
            f"near this one")


@dataclasses.dataclass
class _Trials:
    """The plans a search has simulated, by key: in every scenario (``seen``) and in the
    screening study alone (``screened``; None: unsolved), each simulated once."""

    study: Study
    screen: Study | None
    seen: dict[str, PlanEvaluation | None] = dataclasses.field(default_factory=dict)
    screened: dict[str, PlanEvaluation | None] = dataclasses.field(default_factory=dict)

    def key(self, alt: AlternativeResult) -> str:
        return plan_of(self.study, alt).model_dump_json(exclude_none=True)

    def evaluated(self, alts: list[AlternativeResult], near: AlternativeResult,
                  screening: bool = False) -> list[PlanEvaluation | None]:
        """The plans' evaluations (in the screening study alone if ``screening``), those
        not yet simulated simulated together on the local cores."""
        on, store = (self.screen, self.screened) if screening else (self.study, self.seen)
        keys = [self.key(alt) for alt in alts]
        todo = {k: alt for k, alt in zip(keys, alts, strict=True) if k not in store}
        done = map_runs(_trial, [(on, alt, near) for alt in todo.values()])
        store.update(zip(todo, done, strict=True))
        return [store[k] for k in keys]

    def shortlist(self, current: Coupled, trials: list[AlternativeResult]
                  ) -> list[AlternativeResult]:
        """The trials whose screened gain is largest (and positive), ``SCREEN_KEEP`` at
        most, and the plan with every site's best of those changes at once (the module
        docstring)."""
        alt = current.alternative
        here = self.evaluated([alt], alt, screening=True)[0]
        evs = self.evaluated(trials, alt, screening=True)
        full_saving = current.evaluation.annual_saving_eur_per_year
        if here is None or here.annual_saving_eur_per_year <= 0 or full_saving <= 0:
            return trials
        # the screening's saving scaled to the year's at the plan (the costs are the
        # year's already): gain ~ k dS - dC
        k = full_saving / here.annual_saving_eur_per_year
        gains = sorted(((k * (ev.annual_saving_eur_per_year - here.annual_saving_eur_per_year)
                         - (ev.annualised_cost_eur_per_year
                            - here.annualised_cost_eur_per_year), j)
                        for j, ev in enumerate(evs) if ev is not None), reverse=True)
        gains = [(g, j) for g, j in gains if g > 0]
        keep = [trials[j] for _, j in gains[:SCREEN_KEEP]]
        several = combined(alt, [trials[j] for _, j in gains])
        return keep + ([several] if several is not None else [])

    def best_of(self, current: Coupled, trials: list[AlternativeResult], tol: float
                ) -> Coupled | None:
        """The best of the trials simulated in every scenario, and of the plan with every
        site's best improving change (by more than ``tol``) at once; None if none solves."""
        alt = current.alternative
        evs = self.evaluated(trials, alt)
        scored = sorted(((ev.net_benefit_eur_per_year, k) for k, ev in enumerate(evs)
                         if ev is not None), reverse=True)
        pick = Coupled(trials[scored[0][1]], evs[scored[0][1]]) if scored else None
        top = current.evaluation.net_benefit_eur_per_year
        both = combined(alt, [trials[k] for v, k in scored if v > top + tol])
        if both is not None:
            ev = self.evaluated([both], alt)[0]
            if ev is not None and (pick is None or ev.net_benefit_eur_per_year
                                   > pick.evaluation.net_benefit_eur_per_year):
                pick = Coupled(both, ev)
        return pick


def local_search(study: Study, best: Coupled, labels: Labels, log: list[Iteration],
                 progress: Progress = NO_PROGRESS) -> tuple[Coupled, SearchEnd]:
    """The plan of ``best`` polished by the pattern search of the module docstring: the
    best plan found (``best`` itself if no trial beats it) and how the search ended. Each
    round is logged with rho = 0 and no prediction (the round's best plan, accepted or
    not)."""
    techs = tuple(study.sizing.technologies)
    span = threshold_range(study)
    done = _Trials(study, screening_study(study))
    current, f = best, SEARCH_STEP
    done.seen[done.key(current.alternative)] = current.evaluation
    rounds = gains = 0
    converged = False
    full = done.screen is None
    while rounds < SEARCH_ROUNDS:
        rounds += 1
        progress.advance()
        trials = neighbours(current.alternative, labels, f, techs)
        trials += threshold_trials(current.alternative, labels, span,
                                   THRESHOLD_STEP * (span[1] - span[0]) * f / SEARCH_STEP)
        if not trials:
            converged = True
            break
        if not full:
            trials = done.shortlist(current, trials)
        top = current.evaluation.net_benefit_eur_per_year
        tol = max(GAIN_TOL * abs(top), GAIN_TOL_EUR)
        pick = done.best_of(current, trials, tol)
        better = pick is not None and pick.evaluation.net_benefit_eur_per_year > top + tol
        if pick is not None:
            log.append(Iteration(0.0, better, math.nan, pick.evaluation.recovered_mwh_per_year,
                                 math.nan, pick.evaluation.net_benefit_eur_per_year,
                                 kind="search"))
        if better:
            current, gains = pick, gains + 1
            f = min(2.0 * f, SEARCH_MAX_STEP)
            full = done.screen is None
            continue
        if 0.5 * f < SEARCH_MIN_STEP and not full:
            full = True     # the last step: every trial in every scenario, at this step
            continue
        f *= 0.5
        if f < SEARCH_MIN_STEP:
            converged = True
            break
    if current is not best and not current.evaluation.plan.ess:
        # the plan found, simulated afresh: its trial shared steps with the plan before
        # it (equal to the solver's tolerance; a plan with storage shares none), its
        # evaluation must not depend on that
        fresh = _trial(study, current.alternative)
        if fresh is not None:
            current = Coupled(current.alternative, fresh)
    return current, SearchEnd(rounds, gains, converged, f, len(done.seen) - 1,
                              len(done.screened))
