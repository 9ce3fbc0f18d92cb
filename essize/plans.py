"""Plans: a set of devices (ESS and reversible-substation inverters) to build, and their
evaluation in the network simulation.

A plan is what a planner signs: per site the technology, its energy and power, an
inverter rating, and the controllers' voltage thresholds. It comes from the sizing
(:func:`plan_of`, written by ``essize size --out`` as ``plans/ALTERNATIVE.yaml``) or from
anyone else (a vendor's offer), as YAML:

```yaml
inverters: [{site: SS1 Northgate, power_kw: 610, on_voltage_v: 823}]
ess: [{site: Mill Lane, technology: supercapacitor, energy_kwh: 3.3, power_kw: 830,
       charge_above_v: 823, discharge_below_v: 750}]
```

Thresholds are optional: the sizing's controller defaults
(:func:`essize.sizing.thresholds.controller_thresholds`) apply. :func:`evaluate` puts the
plan in the study's network (every load scenario and period), and values what changes
against the network without it, at the substations' AC side: energy drawn from the grid
(at the energy price) and returned by inverters (at the export price), with the plan's
capital, its annualised cost (the sizing's cost model: capital recovery, replacement at
calendar or cycle life from the *simulated* discharge, O&M) and the resulting net annual
benefit, NPV and payback, in the keys of ``essize size``. With a demand charge, the fall in each
substation's metered peak (the highest mean over ``sizing.demand_interval_min``, 15 min by
default, of its AC power) is valued too, signed (a peak the plan raises costs).
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from essize import results
from essize.config import (
    Study,
    problems_from_validation,
    read_yaml,
    study_with,
)
from essize.errors import MISSING, ConfigError, Problem
from essize.profiles import ProfileResult, candidate_sites, profile_cached
from essize.progress import ProgressLike, prefixed
from essize.sizing.economics import Economics, convention_dict
from essize.sizing.thresholds import (
    below_no_load_warning,
    controller_thresholds,
    sizing_threshold_problems,
    sizing_thresholds,
    threshold_problem,
    threshold_range,
)

if TYPE_CHECKING:
    import pandas as pd

    from essize.sizing.alternative import AlternativeResult

Positive = Annotated[float, Field(gt=0.0)]


class _PlanModel(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)


class InverterPlan(_PlanModel):
    """A reversible substation's inverter."""

    site: Annotated[str, Field(min_length=1)] = Field(description="substation name")
    power_kw: Positive = Field(description="inverter rating [kW]")
    on_voltage_v: Positive | None = Field(
        None, description="DC voltage above which it returns power [V] (default: sizing)")


class EssPlan(_PlanModel):
    """A wayside energy storage of one technology at one site."""

    site: Annotated[str, Field(min_length=1)] = Field(description="station or substation")
    technology: Annotated[str, Field(min_length=1)] = Field(
        description="one of the study's sizing.technologies (by name)")
    energy_kwh: Positive = Field(description="energy capacity [kWh]")
    power_kw: Positive = Field(description="power rating [kW]")
    charge_above_v: Positive | None = Field(None, description="charges above [V]")
    discharge_below_v: Positive | None = Field(None, description="discharges below [V]")


class Plan(_PlanModel):
    """Devices to build (either list may be empty)."""

    name: str | None = Field(None, description="a short name for reports")
    inverters: list[InverterPlan] = Field(default_factory=list)
    ess: list[EssPlan] = Field(default_factory=list)

    @property
    def is_empty(self) -> bool:
        return not self.inverters and not self.ess


# --------------------------------------------------------------------------------------
# Reading and checking


def check_plan(study: Study, plan: Plan, allow_below_no_load: bool = False
               ) -> list[Problem]:
    """Sites that exist, technologies the study defines, one inverter per substation,
    thresholds in order and within [U_0, U_max] (the study's own thresholds too, which a
    plan's devices take where it gives none: :func:`essize.sizing.thresholds.threshold_problem`;
    below U_0 only with ``allow_below_no_load``); every problem with its key path."""
    problems: list[Problem] = []
    if study.sizing is None or study.supply is None or study.line is None:
        return [Problem("", MISSING, "a study with line:, supply: and sizing: blocks "
                        "(the plan's costs and technologies come from sizing:)")]
    subs = [s.name for s in study.supply.substations]
    sites = [s.name for s in study.line.stations] + subs
    techs = [t.name for t in study.sizing.technologies or []]

    def one_of(path: str, value: str, allowed: list[str], what: str) -> None:
        if value not in allowed:
            close = difflib.get_close_matches(value, allowed, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            problems.append(Problem(path, value, f"one of the {what}{hint}: "
                                    + (", ".join(allowed) or "there are none")))

    for k, inv in enumerate(plan.inverters):
        one_of(f"inverters.{k}.site", inv.site, subs, "substations")
        if [i.site for i in plan.inverters].index(inv.site) != k:
            problems.append(Problem(f"inverters.{k}.site", inv.site,
                                    "a substation not listed before (one inverter each)"))
    for k, ess in enumerate(plan.ess):
        one_of(f"ess.{k}.site", ess.site, sites, "stations and substations")
        one_of(f"ess.{k}.technology", ess.technology, techs, "study's sizing.technologies")
        ch, dis = ess.charge_above_v, ess.discharge_below_v
        if ch is not None and dis is not None and not dis < ch:
            problems.append(Problem(f"ess.{k}.discharge_below_v", dis,
                                    f"below charge_above_v = {ch:g}"))
    if not study.supply.substations:
        return problems
    span = threshold_range(study)
    for path, value, upper in plan_thresholds(plan):
        found = threshold_problem(path, value, span, allow_below_no_load, upper_only=upper)
        problems += [found] if found is not None else []
    return problems + sizing_threshold_problems(study, allow_below_no_load)


def plan_thresholds(plan: Plan) -> list[tuple[str, float | None, bool]]:
    """The plan's controller thresholds as (key path, value [V], upper_only), as
    :func:`essize.sizing.thresholds.sizing_thresholds` gives the study's: each inverter's
    ``on_voltage_v``, each ESS's ``charge_above_v`` and ``discharge_below_v`` (held to
    U_max only)."""
    out: list[tuple[str, float | None, bool]] = [
        (f"inverters.{k}.on_voltage_v", inv.on_voltage_v, False)
        for k, inv in enumerate(plan.inverters)]
    for k, ess in enumerate(plan.ess):
        out += [(f"ess.{k}.charge_above_v", ess.charge_above_v, False),
                (f"ess.{k}.discharge_below_v", ess.discharge_below_v, True)]
    return out


def plan_warnings(study: Study, plan: Plan) -> list[str]:
    """One warning for each threshold of the plan (or of the study, which its devices take
    where the plan gives none) below the highest substation no-load voltage U_0, which
    ``allow_below_no_load`` accepted (a discharge threshold is below U_0 by design)."""
    if study.supply is None or not study.supply.substations:
        return []
    u0 = threshold_range(study)[0]
    return [below_no_load_warning(path, value, u0)
            for path, value, upper in plan_thresholds(plan) + sizing_thresholds(study)
            if not upper and value is not None and value < u0]


def validate_plan(data: Any, study: Study, source: str = "<dict>",
                  lines: dict[tuple[str, ...], int] | None = None,
                  allow_below_no_load: bool = False) -> Plan:
    """A plan from a plain mapping, checked against the study (:func:`check_plan`);
    ConfigError otherwise."""
    if not isinstance(data, dict):
        raise ConfigError([Problem("", type(data).__name__, "a plan: a mapping with "
                                   "inverters: and ess: lists", 1, source)], study=source,
                          what="plan")
    try:
        plan = Plan.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(problems_from_validation(exc, lines or {}, set(), source,
                                                    root=Plan), study=source,
                          what="plan") from None
    problems = check_plan(study, plan, allow_below_no_load)
    if problems:
        where = lines or {}
        raise ConfigError([Problem(p.path, p.value, p.expected,
                                   _line(where, p.path), source) for p in problems],
                          study=source, what="plan")
    return plan


def _line(lines: dict[tuple[str, ...], int], path: str) -> int | None:
    loc = tuple(path.split(".")) if path else ()
    return next((lines[loc[:i]] for i in range(len(loc), 0, -1) if loc[:i] in lines), None)


def load_plan(path: str | Path, study: Study, allow_below_no_load: bool = False) -> Plan:
    """Read and check a plan file (YAML), every problem with its key path and line."""
    data, lines = read_yaml(path, "plan", "inverters:, ess:")
    return validate_plan(data, study, str(path), lines, allow_below_no_load)


def plan_yaml(plan: Plan) -> str:
    """The plan as YAML (what ``essize size --out`` writes to ``plans/``)."""
    return yaml.safe_dump(plan.model_dump(mode="json", exclude_none=True), sort_keys=False)


# --------------------------------------------------------------------------------------
# A plan in the network


def study_with_plan(study: Study, plan: Plan) -> Study:
    """The study with the plan's devices in its supply block: each inverter on its
    substation, each site's ESS as one device (technologies at one site share a converter
    and a controller: their energies and powers add, their efficiencies and state-of-charge
    window are weighted by energy; it starts a window empty, at its soc_min)."""
    charge, discharge, on_v = controller_thresholds(study)
    techs = {t.name: t for t in study.sizing.technologies}
    subs = [s.model_dump(exclude_none=True) for s in study.supply.substations]
    for inv in plan.inverters:
        for sub in subs:
            if sub["name"] == inv.site:
                sub["reversible"] = {"inverter_kw": inv.power_kw,
                                     "on_voltage_v": inv.on_voltage_v or on_v,
                                     "efficiency": study.sizing.inverter.efficiency}
    ess = []
    for site in dict.fromkeys(e.site for e in plan.ess):
        mine = [e for e in plan.ess if e.site == site]
        energy = np.array([e.energy_kwh for e in mine])
        w = energy / energy.sum()
        tk = [techs[e.technology] for e in mine]
        ch = next((e.charge_above_v for e in mine if e.charge_above_v), charge)
        dis = next((e.discharge_below_v for e in mine if e.discharge_below_v), discharge)
        soc_min = float(w @ [t.soc_min for t in tk])
        ess.append({"site": site, "energy_kwh": float(energy.sum()),
                    "power_kw": float(sum(e.power_kw for e in mine)),
                    "charge_efficiency": float(w @ [t.charge_efficiency for t in tk]),
                    "discharge_efficiency": float(w @ [t.discharge_efficiency for t in tk]),
                    "soc_min": soc_min, "soc_max": float(w @ [t.soc_max for t in tk]),
                    "soc_initial": soc_min, "charge_above_v": ch,
                    "discharge_below_v": min(dis, ch - 1.0)})
    return study_with(study, {"supply.ess": ess or None, "supply.substations": subs,
                              "sizing": None})


def plan_of(study: Study, alternative: AlternativeResult) -> Plan:
    """The plan of a sizing alternative (:class:`essize.sizing.AlternativeResult`): every
    technology with energy at a site, every inverter, at the alternative's thresholds
    (chosen by the network-consistent sizing) or the sizing's defaults."""
    charge, discharge, on_v = alternative.thresholds or controller_thresholds(study)
    stations = {s.name for s in study.line.stations}
    inverters, ess = [], []
    for site, sol in alternative.sites.items():
        name = site.removesuffix(" (substation)")
        for tech, e, p in zip(sol.techs, sol.energy_kwh, sol.power_kw, strict=True):
            if e > 0 and p > 0:
                ess.append(EssPlan(site=name, technology=tech, energy_kwh=float(e),
                                   power_kw=float(p), charge_above_v=charge,
                                   discharge_below_v=discharge))
        if sol.inverter_kw > 0:
            sub = name if site.endswith(" (substation)") or site not in stations else site
            inverters.append(InverterPlan(site=sub, power_kw=float(sol.inverter_kw),
                                          on_voltage_v=on_v))
    return Plan(name=alternative.name, inverters=inverters, ess=ess)


@dataclass(frozen=True)
class PlanEvaluation:
    """A plan simulated in the network and valued (EUR, kWh, kW, MWh/yr, EUR/yr).

    ``recovered_mwh_per_year`` is the energy saved at the substations' AC side: the fall in
    energy drawn from the grid plus the energy the inverters return (what the meter sees);
    ``burnt_reduction_mwh_per_year``, ``losses_reduction_mwh_per_year`` (conductors),
    ``substation_losses_reduction_mwh_per_year`` and ``curtailed_reduction_mwh_per_year``
    say where it comes from; ``delivered_mwh_per_year`` is what the devices give out (ESS
    discharge at DC, inverter export at AC), which exceeds the saving where a device takes
    energy other trains would have used. All of them are against the network with the
    plan's ESS sites bonded (:func:`bonded_study`); ``bonding_mwh_per_year`` is what that
    bonding alone saves in energy drawn (a cross bond gets it without storage).
    ``metered_peak_reduction_kw`` is the fall of the substations' metered peaks, summed
    (0 without a demand charge; negative where the plan raises them).
    """

    plan: Plan
    capital_eur: float
    annualised_cost_eur_per_year: float
    om_eur_per_year: float
    annual_saving_eur_per_year: float
    net_benefit_eur_per_year: float
    npv_eur: float
    payback_years: float | None
    recovered_mwh_per_year: float
    drawn_reduction_mwh_per_year: float
    returned_mwh_per_year: float
    delivered_mwh_per_year: float
    burnt_reduction_mwh_per_year: float
    losses_reduction_mwh_per_year: float
    substation_losses_reduction_mwh_per_year: float
    curtailed_reduction_mwh_per_year: float
    bonding_mwh_per_year: float
    discharged_mwh_per_year: dict[str, float]
    metered_peak_reduction_kw: float = 0.0
    # the economic convention the figures follow (essize.sizing.economics.convention_dict)
    economics: dict[str, Any] = field(default_factory=dict)
    simulated: ProfileResult | None = field(repr=False, default=None)

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form (``essize evaluate --json``)."""
        out = {k: getattr(self, k) for k in self.__dataclass_fields__
               if k not in {"plan", "simulated"}}
        out["plan"] = self.plan.model_dump(mode="json", exclude_none=True)
        return out


def evaluate(study: Study, plan: Plan, baseline: ProfileResult | None = None,
             keep: bool = False, progress: ProgressLike = None,
             sites: pd.DataFrame | None = None, near: Plan | None = None,
             allow_below_no_load: bool = False) -> PlanEvaluation:
    """Simulate the plan in the study's network and value it against the network without
    it (``baseline``: that network's profile, simulated when not given). ``keep``: also
    keep the simulation with the plan (``simulated``). ``progress``
    (:mod:`essize.progress`): the network's stages, named for the network without the
    plan, with it, and with the ESS sites bonded. ``sites``: the candidate sites the
    profiles attribute to (default all, :func:`essize.profiles.candidate_sites`); the
    figures do not depend on them (they come from the network runs), so a caller that
    only wants the figures may give none (an empty frame) and skip the per-site
    profiles. ``near``: a plan of inverters only (a local search's current plan) beside
    this one, also of inverters only: the steps whose solution in the network with it
    also solves the network with this plan are taken from it
    (:func:`essize.network.simulate_fleet`), the figures equal to a simulation afresh to
    the solver's tolerance (the network with ``near`` is simulated afresh, or reused
    from this process's cache). ``allow_below_no_load``: accept thresholds below U_0
    (:func:`check_plan`)."""
    problems = check_plan(study, plan, allow_below_no_load)
    if problems:
        raise ConfigError(problems, study=study.name or "<study>")
    sites = candidate_sites(study) if sites is None else sites
    base = baseline or profile_cached(study, sites,
                                      progress=prefixed(progress, "without the plan"))
    shared = None
    if near is not None and not near.ess and not plan.ess and not plan.is_empty:
        shared = (profile_cached(study_with_plan(study, near), sites)
                  if not near.is_empty else base)
    with_plan = profile_cached(study_with_plan(study, plan), sites,
                               progress=prefixed(progress, "with the plan"), base=shared) \
        if not plan.is_empty else base
    econ = Economics.from_sizing(study)
    # an ESS node bonds both tracks at its site (its feeders reach both conductor rails):
    # that alone lowers the conductor losses, as a cross bond would without storage, so
    # the plan is valued against the network with its ESS sites bonded, and the bonding
    # is reported apart
    bonded = bonded_study(study, [e.site for e in plan.ess])
    if bonded is not study:
        e_base = base.annual.network_energies
        base = profile_cached(bonded, sites,
                              progress=prefixed(progress, "without the plan, ESS sites bonded"))
        bonding = e_base["drawn"] - base.annual.network_energies["drawn"]
    else:
        bonding = 0.0
    e0, e1 = base.annual.network_energies, with_plan.annual.network_energies
    drawn_fall = e0["drawn"] - e1["drawn"]
    returned = e1["returned"] - e0["returned"]
    saving = (econ.price * drawn_fall + econ.export_price * returned) * 1e3   # EUR/yr
    discharged = results.discharge_by_site_mwh(with_plan) if not plan.is_empty else {}
    techs = {t.name: t for t in study.sizing.technologies}
    capital = om = annualised = 0.0
    outlays = []
    for inv in plan.inverters:
        capital += econ.capex_inv * inv.power_kw
        om += econ.om_inv * econ.capex_inv * inv.power_kw
        annualised += econ.a_inv * inv.power_kw
        outlays += econ.outlays(inv.power_kw, [])
    site_energy = {}
    for e in plan.ess:
        site_energy[e.site] = site_energy.get(e.site, 0.0) + e.energy_kwh
    for e in plan.ess:
        t = techs[e.technology].name
        cap = econ.capex_e[t] * e.energy_kwh + econ.capex_p[t] * e.power_kw
        capital += cap
        om += econ.om_share[t] * cap
        # the site's simulated discharge, shared by its technologies by energy
        dis_kwh = discharged.get(e.site, 0.0) * 1e3 * e.energy_kwh / site_energy[e.site]
        annualised += (econ.energy_cost(t, e.energy_kwh, dis_kwh)
                       + econ.om_e[t] * e.energy_kwh + econ.a_p[t] * e.power_kw)
        outlays += econ.outlays(0.0, [(t, e.energy_kwh, e.power_kw, dis_kwh)])
    demand = peak_fall = 0.0
    if econ.demand_charge > 0:
        # the metered peak of each substation, signed: a plan that raises a substation's
        # peak (power taken from powering trains is drawn again) pays for it
        interval = study.sizing.demand_interval_min * 60.0
        peak0 = results.metered_peaks_kw(base, interval)
        peak1 = results.metered_peaks_kw(with_plan, interval)
        peak_fall = float(np.sum(peak0 - peak1))
        demand = econ.demand_charge * peak_fall
    saving += demand
    net = saving - annualised
    payback = econ.payback_years(outlays, saving, om)
    return PlanEvaluation(
        plan=plan, capital_eur=capital, annualised_cost_eur_per_year=annualised,
        om_eur_per_year=om, annual_saving_eur_per_year=saving,
        net_benefit_eur_per_year=net, npv_eur=net * econ.annuity_years,
        payback_years=payback, recovered_mwh_per_year=drawn_fall + returned,
        drawn_reduction_mwh_per_year=drawn_fall, returned_mwh_per_year=returned,
        delivered_mwh_per_year=e1["ess_discharge"] + e1["returned"],
        burnt_reduction_mwh_per_year=e0["burnt"] - e1["burnt"],
        losses_reduction_mwh_per_year=e0["losses"] - e1["losses"],
        substation_losses_reduction_mwh_per_year=(e0["substation_losses"]
                                                  - e1["substation_losses"]),
        curtailed_reduction_mwh_per_year=e0["curtailed"] - e1["curtailed"],
        bonding_mwh_per_year=bonding,
        discharged_mwh_per_year=discharged, metered_peak_reduction_kw=peak_fall,
        economics=convention_dict(study), simulated=with_plan if keep else None)


def bonded_study(study: Study, ess_sites: list[str]) -> Study:
    """The study with a cross bond at every given ESS site that does not bond the tracks
    already (a substation's busbar or a listed cross bond); the study itself if none."""
    where = {s.name: s.km for s in study.supply.substations}
    where.update({s.name: s.km for s in study.line.stations})
    have = set(study.supply.cross_bonds_km)
    have |= {s.km for s in study.supply.substations if s.in_service or
             s.bonds_tracks_when_out}
    new = sorted({where[site] for site in ess_sites} - have)
    if not new:
        return study
    return study_with(study, {"supply.cross_bonds_km":
                              sorted([*study.supply.cross_bonds_km, *new])})
