"""The alternatives of a study: each sized by its site programs
(:mod:`essize.sizing.program`), those in ``sizing.network_in_loop`` with the network in
the loop (:mod:`essize.sizing.coupling`), compared, the best chosen and verified
(:mod:`essize.sizing.verification`)."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import cvxpy as cp
import pandas as pd

from essize.config import ALTERNATIVES, Study, study_with
from essize.errors import MISSING, ConfigError, Problem
from essize.profiles import (
    ProfileResult,
    candidate_sites,
    physics_key,
    profile_cached,
    reattribute,
)
from essize.progress import Progress, ProgressLike, as_progress
from essize.sizing.alternative import AlternativeResult
from essize.sizing.coupling import couple
from essize.sizing.economics import Economics, convention_dict
from essize.sizing.program import DEFAULT_SOLVER
from essize.sizing.program_cache import solve_cached
from essize.sizing.solution import ZERO_KW, ZERO_KWH, SiteSolution, no_investment
from essize.sizing.thresholds import controller_thresholds, sizing_threshold_problems
from essize.sizing.trials import Coupled, TrialMemo
from essize.sizing.verification import supply_energy, verify_coupled
from essize.sizing.windows import SiteData, profile_windows
from essize.workers import Pending, map_runs, submit_runs

BEST_TIE_EUR = 1.0   # alternatives within this of each other a year are a tie [EUR/yr]


# --------------------------------------------------------------------------------------
# The study: alternatives, report, verification


#: the columns of :meth:`SizingResult.devices`
DEVICE_COLUMNS = ["site", "km", "device", "technology", "energy_kwh", "power_kw",
                  "inverter_kw", "charge_above_v", "discharge_below_v", "inverter_on_v"]


@dataclass(frozen=True)
class SizingResult:
    study: Study
    alternatives: dict[str, AlternativeResult]
    best: str
    solver: dict[str, Any]
    verification: dict[str, Any] | None
    site_data: dict[str, dict[str, SiteData]] = field(repr=False)   # alternative -> site
    profiles: ProfileResult = field(repr=False)
    verified: ProfileResult | None = field(repr=False, default=None)  # with the devices
    coupled: dict[str, Coupled] | None = field(repr=False, default=None)   # sizing.coupling

    def devices(self, alternative: str | None = None) -> pd.DataFrame:
        """The devices of an alternative (default the best): one row per site and device,
        ``site``, ``km``, ``device`` ("ESS" or "inverter"), ``technology``, ``energy_kwh``,
        ``power_kw``, ``inverter_kw`` and the controller thresholds of the plan
        (``charge_above_v``, ``discharge_below_v``, ``inverter_on_v``) [V]. Sizes below
        :data:`ZERO_KWH` / :data:`ZERO_KW` (the program's numerical noise) are no device.
        Empty for an alternative that invests in nothing."""
        alt = self.alternatives[alternative or self.best]
        km = candidate_sites(self.study).set_index("site")["km"]
        charge, discharge, on_v = alt.thresholds or controller_thresholds(self.study)
        rows = []
        for site, sol in alt.sites.items():
            for tech, e, p in zip(sol.techs, sol.energy_kwh, sol.power_kw, strict=True):
                if e >= ZERO_KWH or p >= ZERO_KW:
                    rows.append({"site": site, "km": float(km[site]), "device": "ESS",
                                 "technology": tech, "energy_kwh": float(e),
                                 "power_kw": float(p), "inverter_kw": 0.0,
                                 "charge_above_v": charge, "discharge_below_v": discharge,
                                 "inverter_on_v": float("nan")})
            if sol.inverter_kw >= ZERO_KW:
                rows.append({"site": site, "km": float(km[site]), "device": "inverter",
                             "technology": "inverter", "energy_kwh": 0.0, "power_kw": 0.0,
                             "inverter_kw": float(sol.inverter_kw),
                             "charge_above_v": float("nan"), "discharge_below_v": float("nan"),
                             "inverter_on_v": on_v})
        return pd.DataFrame(rows, columns=DEVICE_COLUMNS)

    def table(self) -> pd.DataFrame:
        """One row per alternative and site (and a total row per alternative)."""
        rows = []
        for name, alt in self.alternatives.items():
            for site, sol in alt.sites.items():
                rows.append({"alternative": name, "site": site,
                             "energy_kwh": float(sol.energy_kwh.sum()),
                             "power_kw": float(sol.power_kw.sum()),
                             "inverter_kw": sol.inverter_kw,
                             "recovered_mwh_per_year": sol.recovered_kwh_per_year / 1e3,
                             "capital_eur": sol.capital_eur(alt.econ),
                             "annualised_cost_eur": sol.annualised_cost_eur(alt.econ),
                             "annual_saving_eur": sol.annual_saving_eur(alt.econ)})
        return pd.DataFrame(rows)

    def to_dict(self) -> dict[str, Any]:
        alts = {}
        for name, alt in self.alternatives.items():
            sites = {}
            for site, sol in alt.sites.items():
                sites[site] = {
                    "energy_kwh": float(sol.energy_kwh.sum()),
                    "power_kw": float(sol.power_kw.sum()),
                    "inverter_kw": sol.inverter_kw,
                    "recovered_mwh_per_year": sol.recovered_kwh_per_year / 1e3,
                    "technologies": {t: {"energy_kwh": float(e), "power_kw": float(p)}
                                     for t, e, p in zip(sol.techs, sol.energy_kwh,
                                                        sol.power_kw, strict=True)},
                    "capital_cost": sol.capital_eur(alt.econ),
                    "annual_saving": sol.annual_saving_eur(alt.econ)}
            alts[name] = {"sites": sites, "capital_cost": alt.capital_eur,
                          "annualised_cost": alt.annualised_cost_eur,
                          "annual_saving": alt.annual_saving_eur,
                          "net_annual_benefit": alt.net_benefit_eur,
                          "recovered_mwh_per_year": alt.recovered_mwh_per_year,
                          "payback_years": alt.payback_years,
                          "npv_eur": alt.npv_eur, "note": alt.note,
                          "thresholds": _thresholds_dict(self.study, alt)}
        for name, data in self.site_data.items():
            alts[name]["netted_mwh_per_year"] = sum(d.netted_kwh_per_year
                                                    for d in data.values()) / 1e3
        burnt = self.profiles.burnt_share_pct()
        return {"alternatives": alts, "best": self.best, "solver": self.solver,
                "verification": self.verification, "currency": "EUR",
                "economics": convention_dict(self.study),
                "burnt_mwh_per_year": self.burnt_mwh_per_year, "burnt_share_pct": burnt}

    @property
    def burnt_mwh_per_year(self) -> float:
        """Energy burnt in braking resistors without any device [MWh/yr]: the ceiling of
        what any alternative can recover."""
        return self.profiles.annual.burnt_mwh_per_year


def _thresholds_dict(study: Study, alt: AlternativeResult) -> dict[str, float]:
    """The controller thresholds of an alternative's plan [V]."""
    charge, discharge, on_v = alt.thresholds or controller_thresholds(study)
    return {"ess_charge_above_v": charge, "ess_discharge_below_v": discharge,
            "inverter_on_voltage_v": on_v}


class SizingSites(NamedTuple):
    """Where a study's sizing may place devices: the candidate sites the profiles
    attribute to (rows of :func:`essize.profiles.candidate_sites`), the ESS sites and the
    inverter sites (a substation sharing a station's name as "NAME (substation)")."""

    attribution: pd.DataFrame
    ess: list[str]
    inverters: list[str]


def sizing_sites(study: Study) -> SizingSites:
    """Candidate sites for the attribution, ESS sites and inverter sites
    (``sizing.ess_sites``, default every station; ``sizing.inverter_sites``, default every
    substation)."""
    sz = study.sizing
    all_sites = candidate_sites(study)
    stations = [s.name for s in study.line.stations]
    subs = [s.name for s in study.supply.substations]
    ess = list(sz.ess_sites) if sz.ess_sites is not None else stations
    inv = list(sz.inverter_sites) if sz.inverter_sites is not None else subs
    label = {row.site: row.site for row in all_sites.itertuples()}
    # a substation sharing a station's name is listed as "NAME (substation)"
    inv_labels = [n if n not in stations else f"{n} (substation)" for n in inv]
    wanted = list(dict.fromkeys([*ess, *inv_labels]))
    chosen = all_sites[all_sites["site"].isin(wanted)]
    return SizingSites(chosen, [label[s] for s in ess], inv_labels)


def size(study: Study, solver: str = DEFAULT_SOLVER, verify: bool = True,
         prof: ProfileResult | None = None, progress: ProgressLike = None,
         fast: bool = False) -> SizingResult:
    """Size ESS and inverters for every alternative of ``study.sizing``; verify each
    investing alternative in the network simulation (see the module docstring).

    By default every alternative is sized with the network in the loop
    (``sizing.network_in_loop``, :mod:`essize.sizing.coupling`). ``fast``: a screening,
    every alternative sized in the nearest-site picture alone (``network_in_loop`` empty)
    and verified after: seconds instead of tens of seconds, but its plans are not the
    network's optimum (storage's least: a catchment's burnt power is not what an ESS
    takes in the network) and not for a decision.

    Each alternative attributes the burnt energy to its own candidate devices (the ESS
    sites for ``ess``, the inverter sites for ``reversible``, both for ``both``), nearest
    first, from the same network runs (:func:`essize.profiles.reattribute`).

    ``progress`` (:mod:`essize.progress`) hears the stages: the network (when ``prof`` is
    not given), the sites' programs (counted in alternatives), each network-consistent
    alternative's iterations (:func:`essize.sizing.coupling.couple`), the verification.
    """
    name = study.name or "<study>"
    bar = as_progress(progress)
    if study.sizing is None:
        raise ConfigError([Problem("sizing", MISSING, "a sizing: block")], study=name)
    if fast:
        study = study_with(study, {"sizing.network_in_loop": []})
    if solver.upper() not in cp.installed_solvers():
        raise ConfigError([Problem("--solver", solver, "one of the installed solvers: "
                                   + ", ".join(cp.installed_solvers()))], study=name)
    solver = solver.upper()
    problems = sizing_threshold_problems(study)
    if problems:
        raise ConfigError(problems, study=name)
    sites, ess_sites, inv_sites = sizing_sites(study)
    prof = prof or profile_cached(study, sites, progress=bar)
    forward_ac, _, forward_dc = supply_energy(prof)
    econ = dataclasses.replace(Economics.from_sizing(study),
                               ac_per_dc=forward_ac / forward_dc if forward_dc > 0 else 1.0)
    stats = {"name": solver, "status": cp.OPTIMAL, "iterations": 0, "solve_time_s": 0.0,
             "problems": 0, "build_time_s": 0.0}
    programs = _SitePrograms(study, solver, prof, sites, ess_sites, inv_sites,
                             physics_key(study, sites), econ, stats)
    # the sites' programs are independent: on the local cores (each process keeps its
    # compiled programs for the next study with the same profiles). With the network in
    # the loop, the alternatives the loops do not start from are solved on the pool
    # while the loops run (their simulations and small programs run in this process)
    in_loop = [a for a in study.sizing.network_in_loop if a in study.sizing.alternatives]
    first = [a for a in study.sizing.alternatives if a in in_loop or a == "none"] \
        if in_loop else list(study.sizing.alternatives)
    rest = [a for a in study.sizing.alternatives if a not in first]
    bar.stage("sizing: the sites' programs", total=len(first))
    for alt in first:
        programs.solve(alt)
        bar.advance()
    later = [(alt, programs.submit(alt)) for alt in rest]
    results, site_data = programs.results, programs.site_data
    alts = {a: AlternativeResult(a, results[a], econ) for a in first}
    if in_loop:
        try:
            coupled = _couple_all(study, alts, in_loop, ess_sites, inv_sites, prof, econ,
                                  solver, stats, bar)
        except BaseException:
            for _, pending in later:       # the loop's error is the one reported
                pending.cancel()
            raise
        if later:
            bar.stage("sizing: the sites' programs of " + ", ".join(rest)
                      + " (solved beside the loop)", total=len(later))
        for _, pending in later:
            pending.result()
            bar.advance()
        alts.update({a: AlternativeResult(a, results[a], econ) for a in rest})
        alts = {a: alts[a] for a in study.sizing.alternatives}
        alts.update({a: c.alternative for a, c in coupled.items()})
        site_data.update({a: c.site_data for a, c in coupled.items()})
        # the best earns most: in the network where simulated, else as predicted
        worth = {a: coupled[a].evaluation.net_benefit_eur_per_year if a in coupled
                 else alts[a].net_benefit_eur for a in alts}
        best = _best(worth)
        _verifying(bar, verify)
        verification, checked = (verify_coupled(study, alts, coupled, best, prof)
                                 if verify else (None, None))
        return SizingResult(study, alts, best, stats, verification, site_data, prof,
                            checked, coupled)
    best = _best({a: alts[a].net_benefit_eur for a in alts})
    _verifying(bar, verify)
    verification, checked = (verify_coupled(study, alts, {}, best, prof)
                             if verify else (None, None))
    return SizingResult(study, alts, best, stats, verification, site_data, prof, checked)


@dataclass
class _SitePrograms:
    """The nearest-site programs of a study's alternatives (every candidate site's, on the
    local cores: :func:`essize.sizing.program_cache.solve_cached`); the solutions and site data
    gathered in ``results`` and ``site_data`` per alternative, the solver's statistics in
    ``stats``."""

    study: Study
    solver: str
    prof: ProfileResult
    sites: pd.DataFrame
    ess_sites: list[str]
    inv_sites: list[str]
    key: tuple
    econ: Economics
    stats: dict[str, Any]
    results: dict[str, dict[str, SiteSolution]] = field(default_factory=dict)
    site_data: dict[str, dict[str, SiteData]] = field(default_factory=dict)

    def solve(self, alt: str) -> None:
        """Solve an alternative's programs now."""
        collect, jobs = self._jobs(alt)
        collect(map_runs(solve_cached, jobs))

    def submit(self, alt: str) -> _Later:
        """Start an alternative's programs on the pool (:func:`essize.workers.submit_runs`)
        and return at once."""
        collect, jobs = self._jobs(alt)
        return _Later(submit_runs(solve_cached, jobs), collect)

    def _jobs(self, alt: str
              ) -> tuple[Callable[[list[tuple[SiteSolution, float]]], None], list[tuple]]:
        """An alternative's programs as jobs, and the function that gathers their
        results."""
        study, techs = self.study, tuple(self.study.sizing.technologies)
        own = {"none": [], "ess": self.ess_sites, "reversible": self.inv_sites,
               "both": list(dict.fromkeys([*self.ess_sites, *self.inv_sites]))}[alt]
        chosen = self.sites[self.sites["site"].isin(own)]
        windows = profile_windows(reattribute(self.prof, chosen)) if own else {}
        sols, datas, jobs = {}, {}, []
        name = study.name or "<study>"
        for site in chosen["site"]:
            allow_ess = site in self.ess_sites and alt != "reversible"
            allow_inv = site in self.inv_sites and alt != "ess"
            data = datas[site] = SiteData.from_windows(site, windows[site], allow_ess)
            if data.n_steps == 0:
                sols[site] = no_investment(site, techs)
                continue
            jobs.append((data, self.key, alt, tuple(own), techs,
                         study.sizing.demand_charge_eur_per_kw_year > 0, self.econ,
                         allow_ess, allow_inv, self.solver,
                         f"study {name}, site {site}, alternative {alt}",
                         study.sizing.demand_interval_min * 60.0))

        def collect(done: list[tuple[SiteSolution, float]]) -> None:
            for (data, *_), (sol, build_s) in zip(jobs, done, strict=True):
                sols[data.site] = sol
                self.stats["build_time_s"] += build_s
                self.stats["iterations"] += sol.iterations
                self.stats["solve_time_s"] += sol.solve_time_s
                self.stats["problems"] += 1
            self.results[alt] = {s: sols[s] for s in chosen["site"]}
            self.site_data[alt] = datas

        return collect, jobs


@dataclass
class _Later:
    """Programs started on the pool: :meth:`result` waits for them and gathers them into
    their :class:`_SitePrograms`; :meth:`cancel` drops them."""

    pending: Pending
    collect: Callable[[list[tuple[SiteSolution, float]]], None]

    def result(self) -> None:
        self.collect(self.pending.result())

    def cancel(self) -> None:
        self.pending.cancel()


def _verifying(progress: Progress, verify: bool) -> None:
    if verify:
        progress.stage("verification in the network")


def _best(worth: dict[str, float]) -> str:
    """The alternative that earns most; within BEST_TIE_EUR a year the simpler one (listed
    first in ALTERNATIVES) wins: round-off must not pick an investment."""
    top = max(worth.values())
    return min((a for a in worth if worth[a] >= top - BEST_TIE_EUR), key=ALTERNATIVES.index)


def _couple_all(study: Study, alts: dict[str, AlternativeResult], in_loop: list[str],
                ess_sites: list[str], inv_sites: list[str], prof: ProfileResult,
                econ: Economics, solver: str, stats: dict[str, Any],
                progress: ProgressLike = None) -> dict[str, Coupled]:
    """The alternatives ``in_loop`` sized with the network in the loop
    (:func:`essize.sizing.coupling.couple`), from their nearest-site optimum; ``both`` from the
    better of the ``ess`` and ``reversible`` plans (so it is never below either)."""
    def labels(ess: bool, inv: bool) -> dict[str, tuple[str | None, str | None]]:
        own = [*(ess_sites if ess else []), *(inv_sites if inv else [])]
        return {s: (s.removesuffix(" (substation)") if inv and s in inv_sites else None,
                    s.removesuffix(" (substation)") if ess and s in ess_sites else None)
                for s in dict.fromkeys(own)}

    out: dict[str, Coupled] = {}
    memo = TrialMemo()          # the plans simulated, shared by the alternatives' searches
    for alt, ess, inv in (("ess", True, False), ("reversible", False, True)):
        if alt in in_loop:
            out[alt] = couple(study, alt, alts[alt], labels(ess, inv), prof, econ, solver,
                              stats, progress=progress, memo=memo)
    if "both" in in_loop:
        done = [out[a] for a in ("ess", "reversible") if a in out]
        start = max(done, key=lambda c: c.evaluation.net_benefit_eur_per_year) if done \
            else None
        out["both"] = couple(study, "both", start.alternative if start else alts["both"],
                             labels(True, True), prof, econ, solver, stats,
                             start_evaluation=start.evaluation if start else None,
                             progress=progress, memo=memo)
    return out


