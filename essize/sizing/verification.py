"""Verification: a plan in the network simulation beside the program's prediction (the
controller thresholds a plan uses by default: :mod:`essize.sizing.thresholds`)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from essize.config import Study
from essize.plans import PlanEvaluation, evaluate, plan_of
from essize.profiles import ProfileResult
from essize.sizing.band import band_of

if TYPE_CHECKING:
    import pandas as pd

    from essize.sizing.alternative import AlternativeResult
    from essize.sizing.trials import Coupled


def supply_energy(prof: ProfileResult) -> tuple[float, float, float]:
    """Energy the substations draw at their AC side [MWh/yr] (their DC output plus
    their own losses), energy the inverters return to it (after their losses) and the
    substations' forward DC output [MWh/yr], each window weighted as in the program."""
    e = prof.annual.network_energies
    return e["drawn"], e["returned"], e["dc_forward"]


def verify_sizing(study: Study, alts: dict[str, AlternativeResult], best: str,
                  sites: pd.DataFrame, baseline: ProfileResult, keep: bool = False
                  ) -> dict[str, Any] | tuple[dict[str, Any], ProfileResult | None]:
    """Put the chosen sizes into the network and compare what the network then saves with
    the program's prediction. The best alternative is checked, or, when it is to invest
    nothing, the investment alternative that recovers most (so that the check says
    something). The plan is simulated and valued by :func:`essize.plans.evaluate`, so
    ``essize evaluate`` of the written plan gives the same figures.

    ``simulated_mwh_per_year`` is the net effect at the AC side: the fall in energy drawn
    from the substations against the network without the devices, plus the energy the
    inverters return. It is what the energy bill sees, and it also holds what the program
    does not model: lower conductor losses (a discharging ESS props up the voltage at
    the trains; an ESS node also bonds both tracks at its site) and energy a device takes
    from other trains (which the substations then supply). ``delivered_mwh_per_year`` (ESS
    discharge plus inverter export) and the fall in burnt and lost energy are given beside
    it; ``simulated_net_benefit_eur_per_year`` values the simulated saving with the plan's
    costs (replacement from the simulated discharge). ``keep``: also return the network
    run with the devices (None when nothing was simulated).
    """
    which = best
    if alts[best].recovered_mwh_per_year <= 0:
        candidates = [a for a in alts if alts[a].recovered_mwh_per_year > 0]
        if not candidates:
            nothing = {"alternative": best, "predicted_mwh_per_year": 0.0,
                       "simulated_mwh_per_year": 0.0, "difference_pct": 0.0,
                       "note": "no alternative invests anything: nothing to simulate"}
            return (nothing, None) if keep else nothing
        which = max(candidates, key=lambda a: alts[a].recovered_mwh_per_year)
    ev = evaluate(study, plan_of(study, alts[which]), baseline, keep=True)
    out = _verification_row(which, alts[which], ev)
    return (out, ev.simulated) if keep else out


def verify_coupled(study: Study, alts: dict[str, AlternativeResult],
                   coupled: dict[str, Coupled], best: str, prof: ProfileResult
                   ) -> tuple[dict[str, Any], ProfileResult | None]:
    """The verification of a sizing, per investing alternative (``alternatives``): its
    prediction beside its simulation. An alternative sized with the network in the loop
    (in ``coupled``) brings its simulation and its iterations; any other (the
    nearest-site picture: ``network_in_loop`` without it, or ``essize size --fast``) is
    simulated here. At the top level the best one (or, when it invests nothing, the
    investing one that saves most), with the run of its plan kept for the report."""
    per: dict[str, dict[str, Any]] = {}
    runs: dict[str, PlanEvaluation] = {}
    for a, alt in alts.items():
        if alt.recovered_mwh_per_year <= 0:
            continue
        if a in coupled:
            c = coupled[a]
            band = c.band or band_of(study, alt, c.evaluation.net_benefit_eur_per_year)
            per[a] = _verification_row(a, alt, c.evaluation) | {
                "iterations": len(c.iterations), "network_in_loop": True,
                "iteration_log": [it.to_dict() for it in c.iterations],
                "local_search": c.search.to_dict() if c.search is not None else None,
                "threshold_band": band.to_dict()}
        else:
            # sized in the nearest-site picture: its plan in the network
            runs[a] = evaluate(study, plan_of(study, alt), prof, keep=True)
            band = band_of(study, alt, runs[a].net_benefit_eur_per_year)
            per[a] = _verification_row(a, alt, runs[a]) | {
                "iterations": 0, "network_in_loop": False, "iteration_log": [],
                "threshold_band": band.to_dict()}
    if not per:
        return {"alternative": best, "predicted_mwh_per_year": 0.0,
                "simulated_mwh_per_year": 0.0, "difference_pct": 0.0,
                "note": "no alternative invests anything: nothing to simulate",
                "alternatives": {}}, None
    which = best if best in per else max(per, key=lambda a: per[a]["simulated_mwh_per_year"])
    # the run with the plan for the report (simulated once more for a coupled plan, unless
    # it is still in the profile cache)
    ev = runs.get(which) or evaluate(study, plan_of(study, alts[which]), prof, keep=True)
    return {**per[which], "alternatives": per}, ev.simulated


def _verification_row(which: str, alt: AlternativeResult, ev: PlanEvaluation
                      ) -> dict[str, Any]:
    """Predicted against simulated for one alternative's plan (MWh/yr, EUR/yr, %)."""
    predicted, simulated = alt.recovered_mwh_per_year, ev.recovered_mwh_per_year
    net_p, net_s = alt.net_benefit_eur, ev.net_benefit_eur_per_year
    return {"alternative": which, "predicted_mwh_per_year": predicted,
            "simulated_mwh_per_year": simulated,
            "difference_pct": (100.0 * (simulated - predicted) / predicted
                               if predicted else None),
            "predicted_net_benefit_eur_per_year": net_p,
            "simulated_net_benefit_eur_per_year": net_s,
            "net_benefit_difference_pct": (100.0 * (net_s - net_p) / abs(net_p)
                                           if net_p else None),
            "delivered_mwh_per_year": ev.delivered_mwh_per_year,
            "predicted_burnt_reduction_mwh_per_year": alt.taken_mwh_per_year,
            "burnt_reduction_mwh_per_year": ev.burnt_reduction_mwh_per_year,
            "losses_reduction_mwh_per_year": ev.losses_reduction_mwh_per_year,
            "substation_losses_reduction_mwh_per_year":
                ev.substation_losses_reduction_mwh_per_year,
            "curtailed_reduction_mwh_per_year": ev.curtailed_reduction_mwh_per_year,
            "drawn_reduction_mwh_per_year": ev.drawn_reduction_mwh_per_year,
            "returned_mwh_per_year": ev.returned_mwh_per_year,
            # the demand charge's base: the fall of the metered peaks (0 without a charge)
            "predicted_peak_reduction_kw": (alt.peak_reduction_kw + sum(
                s.peak_reduction_kw for s in alt.sites.values())
                if alt.econ.demand_charge > 0 else 0.0),
            "metered_peak_reduction_kw": ev.metered_peak_reduction_kw}

