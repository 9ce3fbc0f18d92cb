"""A plan tried in the network: what the network-consistent sizing keeps of each.

Both the trust-region loop (:mod:`essize.sizing.coupling`) and the local search
(:mod:`essize.sizing.search`) try plans by simulating them as built
(:func:`essize.plans.evaluate`, :func:`evaluate_or_none`): a plan beside its simulation is
a :class:`Coupled`, each step of theirs is logged as an :class:`Iteration`, and a step
gains only by more than ``GAIN_TOL`` of the net benefit (at least ``GAIN_TOL_EUR``).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from essize.config import Study
from essize.errors import ConvergenceError
from essize.plans import PlanEvaluation, evaluate, plan_of
from essize.profiles import candidate_sites
from essize.sizing.alternative import AlternativeResult
from essize.workers import map_runs

if TYPE_CHECKING:
    import pandas as pd

    from essize.profiles import ProfileResult
    from essize.sizing.band import Band
    from essize.sizing.search import SearchEnd
    from essize.sizing.windows import SiteData

GAIN_TOL = 0.002           # a step the model says gains less than this share is none [-]
GAIN_TOL_EUR = 50.0        # ... or less than this [EUR/yr]


@dataclass
class Iteration:
    """One step of the loop (MWh/yr, EUR/yr). ``kind``: "step" (the trust-region loop),
    "threshold" (a threshold trial), "search" (a round of the local search,
    :mod:`essize.sizing.search`: its best trial) or "prediction" (the chosen plan valued
    in the linearisation around it as built, :meth:`essize.sizing.coupling._Loop.predict`)."""

    rho: float
    accepted: bool
    predicted_mwh_per_year: float
    simulated_mwh_per_year: float
    predicted_net_benefit_eur_per_year: float
    simulated_net_benefit_eur_per_year: float
    kind: str = "step"

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON: a figure not computed (a threshold trial's prediction, a step the
        solver or the network could not complete) is None."""
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else
                    float(v) if isinstance(v, float) else v)
                for k, v in dataclasses.asdict(self).items()}


@dataclass
class Coupled:
    """An alternative sized with the network in the loop: its plan (with the program's
    prediction) beside the plan's simulation, the steps that led there, the site data of
    its last linearisation, how its local search ended and its net benefit across the
    controllers' tolerance (:mod:`essize.sizing.band`)."""

    alternative: AlternativeResult
    evaluation: PlanEvaluation
    iterations: list[Iteration] = field(default_factory=list)
    site_data: dict[str, SiteData] = field(default_factory=dict)
    search: SearchEnd | None = None
    band: Band | None = None      # the net benefit across the controllers' tolerance

    @property
    def agreement_pct(self) -> float:
        """The larger disagreement of saving and net benefit [%]."""
        return max(_pct(self.alternative.recovered_mwh_per_year,
                        self.evaluation.recovered_mwh_per_year),
                   _pct(self.alternative.net_benefit_eur,
                        self.evaluation.net_benefit_eur_per_year))


def _pct(predicted: float, simulated: float) -> float:
    if simulated == predicted:
        return 0.0
    return 100.0 * abs(simulated - predicted) / max(abs(simulated), abs(predicted))


def evaluate_or_none(study: Study, alt: AlternativeResult, base: ProfileResult | None,
                     sites: pd.DataFrame | None = None,
                     near: AlternativeResult | None = None,
                     allow_below_no_load: bool = False) -> PlanEvaluation | None:
    """The simulated evaluation of an alternative's plan (:func:`essize.plans.evaluate`,
    ``base``, ``sites`` and ``allow_below_no_load`` as there; ``near``: an alternative
    whose plan is evaluate's ``near``), None where the network cannot solve it."""
    try:
        return evaluate(study, plan_of(study, alt), base, sites=sites,
                        near=None if near is None else plan_of(study, near),
                        allow_below_no_load=allow_below_no_load)
    except ConvergenceError:
        return None


def evaluate_trial(study: Study, alt: AlternativeResult,
                   near: AlternativeResult | None = None,
                   allow_below_no_load: bool = False) -> PlanEvaluation | None:
    """The simulated evaluation of a trial plan (None where the network cannot solve
    it), against the study's own network without devices and without per-site profiles
    (the figures do not depend on them): a job for the local cores. ``near``: the plan
    the trial perturbs, whose steps an inverter trial shares where they solve it too
    (:func:`essize.plans.evaluate`); ``allow_below_no_load`` as there."""
    return evaluate_or_none(study, alt, None, sites=candidate_sites(study).iloc[:0],
                            near=near, allow_below_no_load=allow_below_no_load)


@dataclass
class TrialMemo:
    """The plans simulated for one study, by key (the plan's devices and thresholds,
    whatever alternative tried it): in every scenario (``seen``) and in the screening
    study alone (``screened``; None: unsolved). The searches of a sizing's alternatives
    share it: ``both`` starts from another alternative's plan, whose neighbourhood that
    alternative's search has simulated already."""

    seen: dict[str, PlanEvaluation | None] = field(default_factory=dict)
    screened: dict[str, PlanEvaluation | None] = field(default_factory=dict)
    # a plan's key and a threshold offset [V] -> its net benefit (essize.sizing.band)
    edges: dict[tuple[str, float], float | None] = field(default_factory=dict)

    def key(self, study: Study, alt: AlternativeResult) -> str:
        """The key of an alternative's plan: its devices and thresholds, not its name."""
        return plan_of(study, alt).model_dump_json(exclude_none=True, exclude={"name"})

    def evaluated(self, study: Study, alts: list[AlternativeResult],
                  store: dict[str, PlanEvaluation | None] | None = None,
                  on: Study | None = None, near: AlternativeResult | None = None
                  ) -> tuple[list[PlanEvaluation | None], int]:
        """The plans' evaluations in ``on`` (default ``study``), kept in ``store``
        (default ``seen``), those not kept yet simulated together on the local cores
        (:func:`evaluate_trial`, ``near`` as there); and how many were simulated."""
        store = self.seen if store is None else store
        keys = [self.key(study, alt) for alt in alts]
        todo = {k: alt for k, alt in zip(keys, alts, strict=True) if k not in store}
        done = map_runs(evaluate_trial, [(on or study, alt, near) for alt in todo.values()])
        store.update(zip(todo, done, strict=True))
        return [store[k] for k in keys], len(todo)
