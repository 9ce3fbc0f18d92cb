"""The controllers' tolerance: what a plan earns when its controllers measure the voltage
wrong, and the thresholds that earn most in the worst case.

A controller acts on the voltage its transducer reads. With a measurement error e [V]
(``sizing.threshold_tolerance_v``, :func:`essize.sizing.thresholds.threshold_tolerance`)
an inverter set to switch on at U_on acts at the true voltage U_on - e, an ESS set to
charge above U_c at U_c - e, and so on. The net benefit of a plan is rugged in its
thresholds (near U_0 an inverter returns the rectifiers' own power; an ESS's state of
charge follows its thresholds over the whole day), so a plan tuned to 1 V is not the plan
that is built. essize's criterion is the **worst case over the band's edges**: the least
of the net benefit at the thresholds as set and with every threshold offset together by
-e and by +e (a measurement bias common to the plan's controllers: the same transducers,
the same calibration). :func:`robust_thresholds` moves the thresholds (sizes held) to
raise that worst case; :func:`band_of` gives a plan's three figures for the verification
and the report.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from essize.config import Study
from essize.sizing.alternative import AlternativeResult
from essize.sizing.thresholds import (
    controller_thresholds,
    offset_thresholds,
    threshold_range,
    threshold_tolerance,
    threshold_trials,
)
from essize.sizing.trials import GAIN_TOL_EUR, Coupled, Iteration, TrialMemo, evaluate_trial
from essize.workers import map_runs

if TYPE_CHECKING:
    from essize.sizing.probe import Labels

BAND_MIN_STEP = 0.25      # the thresholds' search ends below this share of the tolerance [-]
BAND_ROUNDS = 8           # rounds of threshold moves at most: a bound on the time

CRITERION = ("the worst of the net benefit at the thresholds as set and with every "
             "threshold offset together by -tolerance and +tolerance")


@dataclass(frozen=True)
class Band:
    """A plan's net benefit at its thresholds as set (``nominal``) and with every
    threshold offset together by ``-tolerance_v`` (``minus``) and ``+tolerance_v``
    (``plus``) [EUR/yr]; an edge the network cannot solve is None (the worst case is then
    unknown: minus infinity)."""

    tolerance_v: float
    nominal: float
    minus: float | None
    plus: float | None

    @property
    def worst(self) -> float:
        edges = [v if v is not None else -math.inf for v in (self.minus, self.plus)]
        return min([self.nominal, *edges])

    def to_dict(self) -> dict[str, Any]:
        return {"tolerance_v": self.tolerance_v, "criterion": CRITERION,
                "net_benefit_eur_per_year": self.nominal,
                "minus_edge_net_benefit_eur_per_year": self.minus,
                "plus_edge_net_benefit_eur_per_year": self.plus,
                "worst_net_benefit_eur_per_year": (self.worst if math.isfinite(self.worst)
                                                   else None)}


def _edge(study: Study, alt: AlternativeResult, offset_v: float) -> float | None:
    """The net benefit [EUR/yr] of ``alt`` with every threshold offset by ``offset_v``
    (below U_0 accepted: that is what a controller reading high does), None where the
    network cannot solve it: a job for the local cores."""
    span = threshold_range(study)
    thresholds = alt.thresholds or controller_thresholds(study)
    moved = dataclasses.replace(alt, thresholds=offset_thresholds(thresholds, -offset_v,
                                                                  span))
    ev = evaluate_trial(study, moved, allow_below_no_load=True)
    return None if ev is None else ev.net_benefit_eur_per_year


def _edges(study: Study, alts: list[AlternativeResult], offsets: tuple[float, ...],
           memo: TrialMemo | None) -> list[float | None]:
    """The net benefit of every plan at every offset (plan by plan), those not in
    ``memo`` simulated together on the local cores."""
    memo = memo if memo is not None else TrialMemo()
    keys = [(memo.key(study, alt), off) for alt in alts for off in offsets]
    jobs = {k: (study, alt, off) for k, (alt, off) in zip(
        keys, [(alt, off) for alt in alts for off in offsets], strict=True)
        if k not in memo.edges}
    memo.edges.update(zip(jobs, map_runs(_edge, list(jobs.values())), strict=True))
    return [memo.edges[k] for k in keys]


def band_of(study: Study, alt: AlternativeResult, nominal: float,
            memo: TrialMemo | None = None) -> Band:
    """The band of ``alt`` (whose net benefit at its thresholds as set is ``nominal``);
    ``memo``: the plans simulated already (:class:`essize.sizing.trials.TrialMemo`)."""
    tol = threshold_tolerance(study)
    if tol <= 0:
        return Band(0.0, nominal, nominal, nominal)
    minus, plus = _edges(study, [alt], (-tol, tol), memo)
    return Band(tol, nominal, minus, plus)


def robust_thresholds(study: Study, best: Coupled, labels: Labels, log: list[Iteration],
                      memo: TrialMemo | None = None) -> tuple[Coupled, Band | None]:
    """``best`` with its thresholds moved (its sizes held) while the worst case over the
    band (the module docstring) rises by more than ``GAIN_TOL_EUR``: a compass search of
    each threshold up and down, from a step of the tolerance, halving to
    ``BAND_MIN_STEP`` of it (each trial simulated three times: as set and at the band's
    edges; logged as kind "threshold", rho 0; ``memo``: the plans simulated already, not
    simulated again). The plan and its band; ``best`` itself and None when the tolerance
    is 0 or the plan has no device."""
    tol = threshold_tolerance(study)
    alt = best.alternative
    if tol <= 0 or not any(s.inverter_kw > 0 or s.energy_kwh.sum() > 0
                           for s in alt.sites.values()):
        return best, None
    span = threshold_range(study)
    memo = memo if memo is not None else TrialMemo()
    current = best
    band = band_of(study, alt, best.evaluation.net_benefit_eur_per_year, memo)
    step = tol
    for _ in range(BAND_ROUNDS):
        trials = threshold_trials(current.alternative, labels, span, step)
        if not trials:
            break
        evs, _ = memo.evaluated(study, trials)
        edges = _edges(study, trials, (-tol, tol), memo)
        bands = [Band(tol, ev.net_benefit_eur_per_year, edges[2 * k], edges[2 * k + 1])
                 if ev is not None else None for k, ev in enumerate(evs)]
        scored = [(b.worst, k) for k, b in enumerate(bands) if b is not None]
        top, k = max(scored, default=(-math.inf, -1))
        if top > band.worst + GAIN_TOL_EUR:
            current, band = Coupled(trials[k], evs[k]), bands[k]
            log.append(Iteration(0.0, True, math.nan, evs[k].recovered_mwh_per_year,
                                 math.nan, evs[k].net_benefit_eur_per_year,
                                 kind="threshold"))
            continue
        step *= 0.5
        if step < BAND_MIN_STEP * tol:
            break
    return current, band
