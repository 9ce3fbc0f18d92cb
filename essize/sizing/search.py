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
  and x (1 - f), and the ESS removed (the combined moves below also change the power
  alone);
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

**Combined moves.** The response of a plan with storage is rugged: on the tests' small
line no single change gained 1 % at a plan that a search of two or three changes at once
improved by 6 % (and on the example's supercapacitor case the issue's search gained 4 %
in moves of less than 1 % each). So once the compass search has converged, batches of
``COMBINED_BATCH`` combined moves (:func:`combined_moves`: two or three of its single
changes at once, of sites or thresholds apart, each at a step drawn from
``COMBINED_STEPS``, seeded by the study and the alternative, so the same study gives the
same plan) are simulated (screened as above, the ``COMBINED_KEEP`` best in every
scenario), the best taken when it earns ``COMBINED_GAIN`` more, until
``COMBINED_PATIENCE`` batches in a row gain nothing or ``COMBINED_TRIALS`` moves are
tried; a phase that gains is followed by the compass search again, up to
``COMBINED_PHASES`` times. A search whose last phase still gained is reported as not
converged.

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
import zlib
from typing import Any

import numpy as np

from essize.config import Study, Technology, study_with
from essize.plans import PlanEvaluation
from essize.progress import NO_PROGRESS, Progress
from essize.sizing.alternative import AlternativeResult
from essize.sizing.probe import MIN_PROBE_KW, PROBE_SECONDS, Labels
from essize.sizing.solution import no_investment
from essize.sizing.thresholds import THRESHOLD_STEP, threshold_range, threshold_trials
from essize.sizing.trials import (
    GAIN_TOL,
    GAIN_TOL_EUR,
    Coupled,
    Iteration,
    TrialMemo,
    evaluate_trial,
)

SEARCH_STEP = 0.25        # the first relative change of a size [-]
SEARCH_MAX_STEP = 0.5     # ... doubled after a round that gains, up to this [-]
SEARCH_MIN_STEP = 0.06    # the search ends when the change falls below this [-]
SEARCH_ROUNDS = 40        # rounds of trials at most: a bound on the time, not a criterion
SCREEN_KEEP = 8           # trials of a screened round simulated in every scenario
# the combined moves after the compass search (the module docstring)
COMBINED_STEPS = (0.0625, 0.125, 0.25, 0.5)   # the relative changes a combined move draws
COMBINED_BATCH = 8        # combined moves simulated together (screened: twice as many)
COMBINED_KEEP = 3         # ... of which, screened, simulated in every scenario
COMBINED_PATIENCE = 10    # batches in a row without a gain end the phase
COMBINED_TRIALS = 800     # combined moves at most: a bound on the time
COMBINED_GAIN = 1e-4      # a combined move gains when it earns this share more [-]
COMBINED_PHASES = 2       # compass search and combined moves in turn, at most


def neighbours(alt: AlternativeResult, labels: Labels, f: float,
               techs: tuple[Technology, ...], power_alone: bool = False
               ) -> list[AlternativeResult]:
    """The trial plans of a round around ``alt`` (an
    :class:`essize.sizing.AlternativeResult`) with relative change ``f`` (the module
    docstring), each an alternative with one site's solution changed (its prediction
    stale: only its capacities are meant). ``power_alone``: an ESS's power alone changed
    too (the combined moves' changes)."""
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
                    if power_alone:
                        trials.append(changed(site, power_kw=p * k))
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


def merged(alt: AlternativeResult, trials: list[AlternativeResult]) -> AlternativeResult:
    """``alt`` with the changes of every trial at once (each trial's changed sites and
    thresholds; a later trial's change of the same site or threshold wins)."""
    sites = dict(alt.sites)
    thr = list(alt.thresholds) if alt.thresholds is not None else None
    for trial in trials:
        sites.update({s: sol for s, sol in trial.sites.items() if sol is not alt.sites.get(s)})
        if thr is not None and trial.thresholds is not None:
            for k, (a, b) in enumerate(zip(alt.thresholds, trial.thresholds, strict=True)):
                if a != b:
                    thr[k] = b
    if thr is not None and thr[1] > thr[0] - 1.0:   # a discharge below its charge threshold
        thr[1] = thr[0] - 1.0
    return dataclasses.replace(alt, sites=sites,
                               thresholds=tuple(thr) if thr is not None else None)


def combined_moves(alt: AlternativeResult, labels: Labels, techs: tuple[Technology, ...],
                   span: tuple[float, float], rng: np.random.Generator, n: int
                   ) -> list[AlternativeResult]:
    """``n`` combined moves around ``alt``: each two or three of the compass search's
    single changes (:func:`neighbours`, :func:`threshold_trials`) at once, of sites or
    thresholds apart, each at a relative step drawn from ``COMBINED_STEPS``."""
    singles = {f: [(t, _changes(alt, t)) for t in
                   neighbours(alt, labels, f, techs, power_alone=True) + threshold_trials(
                       alt, labels, span, THRESHOLD_STEP * (span[1] - span[0]) * f
                       / SEARCH_STEP)]
               for f in COMBINED_STEPS}
    out = []
    for _ in range(n):
        picks: list[AlternativeResult] = []
        touched: set[str] = set()
        for _ in range(int(rng.integers(2, 4))):
            f = float(rng.choice(COMBINED_STEPS))
            free = [(t, changes) for t, changes in singles[f] if not changes & touched]
            if not free:
                break
            pick, changes = free[int(rng.integers(len(free)))]
            touched |= changes
            picks.append(pick)
        if len(picks) >= 2:
            out.append(merged(alt, picks))
    return out


def _changes(alt: AlternativeResult, trial: AlternativeResult) -> set[str]:
    """What a trial changes: its sites, and "threshold k" for each threshold it moves."""
    out = {s for s, sol in trial.sites.items() if sol is not alt.sites.get(s)}
    if alt.thresholds is not None and trial.thresholds is not None:
        out |= {f"threshold {k}" for k, (a, b) in enumerate(
            zip(alt.thresholds, trial.thresholds, strict=True)) if a != b}
    return out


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
    combined: int = 0

    def to_dict(self) -> dict[str, Any]:
        return {"rounds": self.rounds, "gains": self.gains, "converged": self.converged,
                "final_step": self.step, "trials": self.trials,
                "screened_trials": self.screened, "combined_moves": self.combined,
                "round_cap": SEARCH_ROUNDS}


def describe(end: dict[str, Any]) -> str:
    """One sentence for the report on how a search ended (:meth:`SearchEnd.to_dict`)."""
    def rounds(n: int) -> str:
        return f"{n} round{'' if n == 1 else 's'}"

    combined = end.get("combined_moves", 0)
    if end["converged"]:
        return (f"the local search converged in {rounds(end['rounds'])} ({end['gains']} "
                f"improved the plan): at its last step, "
                f"{200 * end['final_step']:.3g} % of a size, no size changed, no device "
                f"removed or added and no threshold moved gains more than "
                f"{100 * GAIN_TOL:.3g} % (and {GAIN_TOL_EUR:,.0f} EUR/yr), every trial "
                f"simulated in every load scenario, and the last {COMBINED_PATIENCE} "
                f"batches of combined moves (two or three changes at once; {combined:,} "
                f"in all) gained nothing")
    return (f"the local search stopped at its budget ({rounds(end['rounds'])} of "
            f"{end['round_cap']}, {combined:,} combined moves) while still finding gains: "
            f"a better plan may lie near this one")


@dataclasses.dataclass
class _Trials:
    """The plans a search simulates (each once, kept in ``memo``), and how many it
    simulated itself (``simulated``, ``simulated_screened``)."""

    study: Study
    screen: Study | None
    memo: TrialMemo = dataclasses.field(default_factory=TrialMemo)
    simulated: int = 0
    simulated_screened: int = 0

    @property
    def seen(self) -> dict[str, PlanEvaluation | None]:
        return self.memo.seen

    @property
    def screened(self) -> dict[str, PlanEvaluation | None]:
        return self.memo.screened

    @property
    def days_ratio(self) -> float:
        """The year's service days over the screened scenario's [-]."""
        days = [sc.days_per_year for sc in self.study.scenario_list]
        return sum(days) / max(days)

    def key(self, alt: AlternativeResult) -> str:
        return self.memo.key(self.study, alt)

    def evaluated(self, alts: list[AlternativeResult], near: AlternativeResult,
                  screening: bool = False) -> list[PlanEvaluation | None]:
        """The plans' evaluations (in the screening study alone if ``screening``), those
        not yet simulated simulated together on the local cores."""
        on, store = (self.screen, self.screened) if screening else (self.study, self.seen)
        evs, new = self.memo.evaluated(self.study, alts, store, on, near)
        if screening:
            self.simulated_screened += new
        else:
            self.simulated += new
        return evs

    def shortlist(self, current: Coupled, trials: list[AlternativeResult],
                  keep: int = SCREEN_KEEP) -> list[AlternativeResult]:
        """The trials whose screened gain is largest (and positive), ``keep`` at most, and
        the plan with every site's best of those changes at once (the module
        docstring)."""
        alt = current.alternative
        here = self.evaluated([alt], alt, screening=True)[0]
        evs = self.evaluated(trials, alt, screening=True)
        if here is None:
            return trials
        full_saving = current.evaluation.annual_saving_eur_per_year
        # the screening's saving scaled to the year's at the plan (the costs are the
        # year's already): gain ~ k dS - dC; at a plan that saves nothing (no device), the
        # year's days over the screened scenario's
        k = (full_saving / here.annual_saving_eur_per_year
             if here.annual_saving_eur_per_year > 0 and full_saving > 0 else self.days_ratio)
        gains = sorted(((k * (ev.annual_saving_eur_per_year - here.annual_saving_eur_per_year)
                         - (ev.annualised_cost_eur_per_year
                            - here.annualised_cost_eur_per_year), j)
                        for j, ev in enumerate(evs) if ev is not None), reverse=True)
        gains = [(g, j) for g, j in gains if g > 0]
        kept = [trials[j] for _, j in gains[:keep]]
        several = combined(alt, [trials[j] for _, j in gains])
        return kept + ([several] if several is not None else [])

    def best_of(self, current: Coupled, trials: list[AlternativeResult]) -> Coupled | None:
        """The best of the trials simulated in every scenario, and of the plan with every
        site's best improving change at once; None if none solves."""
        alt = current.alternative
        evs = self.evaluated(trials, alt)
        scored = sorted(((ev.net_benefit_eur_per_year, k) for k, ev in enumerate(evs)
                         if ev is not None), reverse=True)
        pick = Coupled(trials[scored[0][1]], evs[scored[0][1]]) if scored else None
        top = current.evaluation.net_benefit_eur_per_year
        # every improving change, even one below the tolerance: on a rugged response small
        # gains at several sites add up (on the tests' small line two of 0.1 % made 0.8 %)
        both = combined(alt, [trials[k] for v, k in scored if v > top])
        if both is not None:
            ev = self.evaluated([both], alt)[0]
            if ev is not None and (pick is None or ev.net_benefit_eur_per_year
                                   > pick.evaluation.net_benefit_eur_per_year):
                pick = Coupled(both, ev)
        return pick


def local_search(study: Study, best: Coupled, labels: Labels, log: list[Iteration],
                 progress: Progress = NO_PROGRESS, memo: TrialMemo | None = None
                 ) -> tuple[Coupled, SearchEnd]:
    """The plan of ``best`` polished by the search of the module docstring: the compass
    search, then combined moves, in turn while the combined moves gain (at most
    ``COMBINED_PHASES`` times); the best plan found (``best`` itself if no trial beats it)
    and how the search ended. Each round of the compass search and each batch of
    combined moves that gains is logged with rho = 0 and no prediction. ``memo``: the plans
    simulated already for this study (:class:`TrialMemo`), not simulated again."""
    techs = tuple(study.sizing.technologies)
    span = threshold_range(study)
    done = _Trials(study, screening_study(study), memo if memo is not None else TrialMemo())
    done.seen[done.key(best.alternative)] = best.evaluation
    # the combined moves' draws: the same for the same study and alternative
    rng = np.random.default_rng(zlib.crc32(repr((study.name, sorted(labels))).encode()))
    current = best
    rounds = gains = moves = 0
    converged = False
    f = SEARCH_STEP
    for _ in range(COMBINED_PHASES):
        current, end = _compass(done, current, labels, techs, span, log, progress,
                                SEARCH_ROUNDS - rounds)
        rounds, gains, f = rounds + end.rounds, gains + end.gains, end.step
        converged = end.converged
        if not converged:
            break
        moved, tried = _combined_phase(done, current, labels, techs, span, rng, log)
        moves += tried
        if moved is current:
            break
        current, gains, converged = moved, gains + 1, False
    if current is not best and not current.evaluation.plan.ess:
        # the plan found, simulated afresh: its trial shared steps with the plan before
        # it (equal to the solver's tolerance; a plan with storage shares none), its
        # evaluation must not depend on that
        fresh = evaluate_trial(study, current.alternative)
        if fresh is not None:
            current = Coupled(current.alternative, fresh)
    return current, SearchEnd(rounds, gains, converged, f, done.simulated,
                              done.simulated_screened, moves)


def _compass(done: _Trials, best: Coupled, labels: Labels, techs: tuple[Technology, ...],
             span: tuple[float, float], log: list[Iteration], progress: Progress,
             max_rounds: int) -> tuple[Coupled, SearchEnd]:
    """The compass search from ``best`` (the module docstring), at most ``max_rounds``
    rounds: its plan and how it ended (trials not counted here)."""
    current, f = best, SEARCH_STEP
    rounds = gains = 0
    converged = False
    full = done.screen is None
    while rounds < max_rounds:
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
        pick = done.best_of(current, trials)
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
    return current, SearchEnd(rounds, gains, converged, f, 0)


def _combined_phase(done: _Trials, best: Coupled, labels: Labels,
                    techs: tuple[Technology, ...], span: tuple[float, float],
                    rng: np.random.Generator, log: list[Iteration]) -> tuple[Coupled, int]:
    """Batches of combined moves from ``best`` (:func:`combined_moves`, the module
    docstring), the best of a batch taken when it earns ``COMBINED_GAIN`` more (at least
    1 EUR/yr), until ``COMBINED_PATIENCE`` batches in a row gain nothing or
    ``COMBINED_TRIALS`` moves are tried: the plan and the moves tried."""
    current, tried, misses = best, 0, 0
    while tried < COMBINED_TRIALS and misses < COMBINED_PATIENCE:
        n = COMBINED_BATCH * (1 if done.screen is None else 2)
        trials = combined_moves(current.alternative, labels, techs, span, rng, n)
        if not trials:
            break
        tried += len(trials)
        if done.screen is not None:
            trials = done.shortlist(current, trials, COMBINED_KEEP)
        evs = done.evaluated(trials, current.alternative)
        scored = [(ev.net_benefit_eur_per_year, k) for k, ev in enumerate(evs)
                  if ev is not None]
        top = current.evaluation.net_benefit_eur_per_year
        value, k = max(scored, default=(-math.inf, -1))
        if value > top + max(COMBINED_GAIN * abs(top), 1.0):
            current, misses = Coupled(trials[k], evs[k]), 0
            log.append(Iteration(0.0, True, math.nan, evs[k].recovered_mwh_per_year,
                                 math.nan, value, kind="search"))
        else:
            misses += 1
    return current, tried
