"""The whole pipeline of a study: timetable, network and profiles, sizing, verification.

``run_study`` returns every stage's result (for reports); ``key_results`` flattens the
figures a planner compares across variants into one row (for sweeps, comparisons and
sensitivity).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from essize.config import Study
from essize.errors import MISSING, ConfigError, Problem
from essize.progress import ProgressLike, as_progress

if TYPE_CHECKING:
    from essize.profiles import ProfileResult
    from essize.regen import RegenResult
    from essize.sizing.study import SizingResult
    from essize.timetable import TimetableResult


@dataclass(frozen=True)
class RunResult:
    """Every stage of one study (``sizing`` is None for a study without a sizing block)."""

    study: Study
    timetable: TimetableResult = field(repr=False)
    profiles: ProfileResult = field(repr=False)
    sizing: SizingResult | None = field(repr=False)
    regen: RegenResult | None = field(repr=False, default=None)
    elapsed_s: float = 0.0

    def key_results(self) -> dict[str, Any]:
        """The figures of :func:`key_results`."""
        return _key_results(self)


def run_study(study: Study, *, solver: str = "CLARABEL", verify: bool = True,
              progress: ProgressLike = None, fast: bool = False) -> RunResult:
    """Timetable, network, profiles, sizing and verification of a study with ``line:``,
    ``timetable:`` and ``supply:`` blocks (``sizing:`` optional; without it the run ends
    with the profiles). ``progress`` (:mod:`essize.progress`; or a callable told each
    stage's name) hears the stages: the timetable, the network simulations (a count of
    scenarios x periods), the sizing's programs (a count of alternatives), each
    network-consistent alternative's iterations, the verification. ``fast``: the sizing's
    screening (:func:`essize.sizing.size`)."""
    from essize.profiles import profile_cached, timetable_cached
    from essize.regen import regen
    from essize.sizing import size, sizing_sites

    p = as_progress(progress)
    missing = [b for b in ("line", "timetable", "supply") if getattr(study, b) is None]
    if missing:
        raise ConfigError([Problem(b, MISSING, "a block of that name (the pipeline needs "
                                   "line:, timetable: and supply:)") for b in missing],
                          study=study.name or "<study>")
    t0 = time.perf_counter()
    run = regen(study) if study.run is not None else None
    p.stage("timetable and fleets")
    tt = timetable_cached(study)
    sites = sizing_sites(study).attribution if study.sizing is not None else None
    prof = profile_cached(study, sites, tt=tt if not study.scenarios else None, progress=p)
    sized = None
    if study.sizing is not None:
        sized = size(study, solver=solver, verify=verify, prof=prof, progress=p, fast=fast)
    return RunResult(study, tt, prof, sized, run, time.perf_counter() - t0)


def key_results(study: Study, *, solver: str = "CLARABEL", verify: bool = False,
                progress: ProgressLike = None) -> dict[str, Any]:
    """One flat row of the study's key results (see :func:`_key_results`); ``progress``
    as in :func:`run_study`."""
    return run_study(study, solver=solver, verify=verify, progress=progress).key_results()


def _key_results(r: RunResult) -> dict[str, Any]:
    """Regenerated, burnt and substation energy per year (DC output, AC side and the
    substations' losses; conductor losses); per alternative its recovered
    energy, capital, net benefit and payback, and the total E, P and P_inv; the best."""
    year = r.profiles.annual.balance_mwh
    row: dict[str, Any] = {
        "regenerated_mwh_per_year": r.profiles.annual.regenerated_mwh_per_year,
        "burnt_mwh_per_year": year["burnt_mwh_per_year"],
        "burnt_share_pct": r.profiles.burnt_share_pct(),
        "substations_mwh_per_year": year["substations_mwh_per_year"],
        "substations_ac_mwh_per_year": year["grid_ac_mwh_per_year"],
        "substation_losses_mwh_per_year": year["substation_losses_mwh_per_year"],
        "losses_mwh_per_year": year["conductor_losses_mwh_per_year"],
    }
    if r.regen is not None:
        row["run_regen_share_pct"] = r.regen.regen_share_pct
    if r.sizing is not None:
        d = r.sizing.to_dict()
        row["best"] = d["best"]
        for name, alt in d["alternatives"].items():
            sites = alt["sites"].values()
            row[f"{name}_energy_kwh"] = sum(s["energy_kwh"] for s in sites)
            row[f"{name}_power_kw"] = sum(s["power_kw"] for s in sites)
            row[f"{name}_inverter_kw"] = sum(s["inverter_kw"] for s in sites)
            row[f"{name}_recovered_mwh_per_year"] = alt["recovered_mwh_per_year"]
            row[f"{name}_capital_eur"] = alt["capital_cost"]
            row[f"{name}_net_benefit_eur_per_year"] = alt["net_annual_benefit"]
            row[f"{name}_npv_eur"] = alt["npv_eur"]
            pay = alt["payback_years"]
            row[f"{name}_payback_years"] = math.inf if pay is None else pay   # never
        v = d["verification"]
        if v is not None:
            row["verification_difference_pct"] = v["difference_pct"]
    # plain floats throughout (sums of no sites are the integer 0, some are NumPy's)
    return {k: v if isinstance(v, str) else float(v) for k, v in row.items()}
