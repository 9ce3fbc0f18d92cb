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

The search has converged when f falls below ``SEARCH_MIN_STEP``: at its last steps (f
halving from the last gain down to the least at or above ``SEARCH_MIN_STEP``) no size
changed, no device removed or added and no threshold moved gains more than the
tolerance. Every round that gains is followed by another, so a plan the search returns
after converging has had its whole neighbourhood tried at those steps.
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

from essize.config import Study, Technology
from essize.plans import PlanEvaluation, plan_of, plan_yaml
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
    gained) or stopped at ``SEARCH_ROUNDS``, the relative step ``step`` it ended at and the
    plans it simulated (``trials``)."""

    rounds: int
    gains: int
    converged: bool
    step: float
    trials: int

    def to_dict(self) -> dict[str, Any]:
        return {"rounds": self.rounds, "gains": self.gains, "converged": self.converged,
                "final_step": self.step, "trials": self.trials,
                "round_cap": SEARCH_ROUNDS}


def describe(end: dict[str, Any]) -> str:
    """One sentence for the report on how a search ended (:meth:`SearchEnd.to_dict`)."""
    def rounds(n: int) -> str:
        return f"{n} round{'' if n == 1 else 's'}"

    if end["converged"]:
        return (f"the local search converged in {rounds(end['rounds'])} ({end['gains']} "
                f"improved the plan): at its last steps, down to "
                f"{200 * end['final_step']:.3g} % of a size, no size changed, no device "
                f"removed or added and no threshold moved gains more than "
                f"{100 * GAIN_TOL:.3g} % (and {GAIN_TOL_EUR:,.0f} EUR/yr)")
    return (f"the local search stopped at its cap of {rounds(end['round_cap'])} while still "
            f"finding gains (step {100 * end['final_step']:.0f} %): a better plan may lie "
            f"near this one")


def local_search(study: Study, best: Coupled, labels: Labels, log: list[Iteration],
                 progress: Progress = NO_PROGRESS) -> tuple[Coupled, SearchEnd]:
    """The plan of ``best`` polished by the pattern search of the module docstring: the
    best plan found (``best`` itself if no trial beats it) and how the search ended. Each
    round is logged with rho = 0 and no prediction (the round's best plan, accepted or
    not)."""
    techs = tuple(study.sizing.technologies)
    span = threshold_range(study)
    current, f = best, SEARCH_STEP
    # a plan's YAML -> its evaluation (None: unsolved)
    seen: dict[str, PlanEvaluation | None] = {}

    def key(alt: AlternativeResult) -> str:
        return plan_yaml(plan_of(study, alt))

    def evaluated(alts: list[AlternativeResult]) -> list[PlanEvaluation | None]:
        keys = [key(alt) for alt in alts]
        todo = {k: alt for k, alt in zip(keys, alts, strict=True) if k not in seen}
        done = map_runs(_trial, [(study, alt, current.alternative) for alt in todo.values()])
        seen.update(zip(todo, done, strict=True))
        return [seen[k] for k in keys]

    seen[key(current.alternative)] = current.evaluation
    rounds = gains = 0
    converged = False
    while rounds < SEARCH_ROUNDS:
        rounds += 1
        progress.advance()
        trials = neighbours(current.alternative, labels, f, techs)
        trials += threshold_trials(current.alternative, labels, span,
                                   THRESHOLD_STEP * (span[1] - span[0]) * f / SEARCH_STEP)
        if not trials:
            converged = True
            break
        top = current.evaluation.net_benefit_eur_per_year
        tol = max(GAIN_TOL * abs(top), GAIN_TOL_EUR)
        evs = evaluated(trials)
        scored = sorted(((ev.net_benefit_eur_per_year, k) for k, ev in enumerate(evs)
                         if ev is not None), reverse=True)
        pick = Coupled(trials[scored[0][1]], evs[scored[0][1]]) if scored else None
        # the improving changes of several sites at once: one trial more
        both = combined(current.alternative, [trials[k] for v, k in scored if v > top + tol])
        if both is not None:
            ev = evaluated([both])[0]
            if ev is not None and (pick is None or ev.net_benefit_eur_per_year
                                   > pick.evaluation.net_benefit_eur_per_year):
                pick = Coupled(both, ev)
        better = pick is not None and pick.evaluation.net_benefit_eur_per_year > top + tol
        if pick is not None:
            log.append(Iteration(0.0, better, math.nan, pick.evaluation.recovered_mwh_per_year,
                                 math.nan, pick.evaluation.net_benefit_eur_per_year,
                                 kind="search"))
        if better:
            current, gains = pick, gains + 1
            f = min(2.0 * f, SEARCH_MAX_STEP)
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
    return current, SearchEnd(rounds, gains, converged, f, len(seen) - 1)
