"""The network linearised around a plan: a probe simulated, each step's values.

Step 1 and 2 of the network-consistent sizing (:mod:`essize.sizing.coupling`, whose
docstring gives the method): the current plan with every candidate site given a little
more of its device (:func:`probe_study`, :func:`site_scales`) is simulated in every load
scenario and period (:func:`simulate_runs`), and each step's fall in energy drawn at the
substations' AC side is shared among the flows it saw (:func:`step_factors`): the data of
the sites' programs (:func:`probe_windows`) and of the substations' meters
(:mod:`essize.sizing.joint`).
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Any

import numpy as np

from essize import results
from essize.config import Study, scenario_study, study_with
from essize.network import NetworkModel, NetworkRun, simulate_fleet
from essize.profiles import ProfileResult, timetable_cached
from essize.sizing.joint import MeterWindow, meter_window
from essize.sizing.thresholds import controller_thresholds
from essize.timetable import Fleet, run_fleet
from essize.workers import RUN_POOL_MIN_WORK, map_runs

if TYPE_CHECKING:
    from essize.sizing.solution import SiteSolution

PROBE_ENERGY_KWH = 1e5     # an unlimited probe's storage (probe_study without energies) [kWh]
MIN_PROBE_KW = 200.0       # the least probe power at a site [kW]
PROBE_SECONDS = 30.0       # the energy step of the probe and trust region: S_E = S x this [s]
FLOW_EPS_W = 10.0          # flows below this are no flow [W]
# the values one step's flows can take [-]: outside, the share of dD is round-off of
# steps where absorption and discharge meet
ALPHA_RANGE = (-1.5, 0.5)
DELTA_RANGE = (0.0, 2.0)

# every candidate site of an alternative -> (the substation that may get an inverter, the
# site that may get an ESS), either None
Labels = dict[str, tuple[str | None, str | None]]


# --------------------------------------------------------------------------------------
# Simulation of a set of devices (the timetable reused)


def simulate_runs(study: Study, cyclic: bool = True) -> dict[str, NetworkRun]:
    """The network runs of a study with devices in its supply block, keyed as
    :attr:`essize.profiles.ProfileResult.runs` (``cyclic=False``: the storage starts at
    its initial state of charge, no periodic state is sought)."""
    scenarios = study.scenario_list
    several = len(scenarios) > 1
    jobs: list[tuple[str, NetworkModel, Fleet]] = []
    for sc in scenarios:
        variant = scenario_study(study, sc) if study.scenarios else study
        fleets = ({"run": run_fleet(variant)} if study.timetable is None
                  else timetable_cached(variant).fleets)
        model = NetworkModel.from_study(variant)
        if not cyclic and model.ess is not None:
            model = dataclasses.replace(model, ess=dataclasses.replace(model.ess,
                                                                       cyclic=False))
        jobs += [(f"{sc.name}/{name}" if several else name, model, fleet)
                 for name, fleet in fleets.items()]
    done = map_runs(simulate_fleet, [(model, fleet) for _, model, fleet in jobs],
                    min_work=RUN_POOL_MIN_WORK)
    return {key: run for (key, _, _), run in zip(jobs, done, strict=True)}


def probe_study(study: Study, inverters: dict[str, float], ess: dict[str, float],
                thresholds: tuple[float, float, float] | None = None,
                energies: dict[str, float] | None = None) -> Study:
    """The study with a probe: an inverter of the given rating [kW] at each substation of
    ``inverters`` and an ESS of the given power [kW] at each site of ``ess``, all at the
    given controller thresholds (ESS charge, ESS discharge, inverter on [V]; default the
    sizing's). An ESS has the energy of ``energies`` [kWh] with the first technology's
    state-of-charge window, or (not given) unlimited energy."""
    charge, discharge, on_v = thresholds or controller_thresholds(study)
    subs = [s.model_dump(exclude_none=True) for s in study.supply.substations]
    for sub in subs:
        if inverters.get(sub["name"], 0.0) > 0:
            sub["reversible"] = {"inverter_kw": inverters[sub["name"]], "on_voltage_v": on_v,
                                 "efficiency": study.sizing.inverter.efficiency}
    tech = study.sizing.technologies[0]
    def window(site: str) -> dict[str, float]:
        if energies is None:
            return {"energy_kwh": PROBE_ENERGY_KWH, "soc_min": 0.0, "soc_max": 1.0,
                    "soc_initial": 0.5}
        return {"energy_kwh": energies[site], "soc_min": tech.soc_min,
                "soc_max": tech.soc_max, "soc_initial": 0.5 * (tech.soc_min + tech.soc_max)}

    devices = [{"site": site, "power_kw": p, **window(site),
                "charge_efficiency": tech.charge_efficiency,
                "discharge_efficiency": tech.discharge_efficiency,
                "charge_above_v": charge, "discharge_below_v": discharge}
               for site, p in ess.items() if p > 0]
    return study_with(study, {"supply.ess": devices or None, "supply.substations": subs,
                              "sizing": None})


# --------------------------------------------------------------------------------------
# The linearisation


def step_factors(d_drawn_w: np.ndarray, absorbed_w: np.ndarray, discharged_w: np.ndarray,
                 ac_per_dc: float) -> tuple[np.ndarray, np.ndarray]:
    """Each step's values (alpha, delta) [-] of the flows it saw: the fall in energy drawn
    at the AC side, dD [W], per W absorbed and per W discharged by all devices
    (``absorbed_w``, ``discharged_w``: their sums per step). A step with one kind of
    flow gives its own ratio; one with both gives the discharge the network's mean
    value ``ac_per_dc`` and the absorption the rest; a step without a kind of flow gives
    it the neutral value (alpha 0, delta ``ac_per_dc``). Clipped to ``ALPHA_RANGE`` and
    ``DELTA_RANGE``."""
    a, g = absorbed_w > FLOW_EPS_W, discharged_w > FLOW_EPS_W
    alpha = np.zeros_like(d_drawn_w)
    delta = np.full_like(d_drawn_w, ac_per_dc)
    only_d = g & ~a
    delta[only_d] = d_drawn_w[only_d] / discharged_w[only_d]
    alpha[a] = (d_drawn_w[a] - np.where(g[a], ac_per_dc * discharged_w[a], 0.0)) \
        / absorbed_w[a]
    return np.clip(alpha, *ALPHA_RANGE), np.clip(delta, *DELTA_RANGE)


def _drawn_w(run: NetworkRun) -> np.ndarray:
    return np.maximum(run.result.p_sub_ac_w, 0.0).sum(axis=1)


def probe_windows(study: Study, base: ProfileResult, runs: dict[str, NetworkRun],
                  labels: Labels, ac_per_dc: float
                  ) -> tuple[dict[str, list[dict[str, Any]]], list[MeterWindow]]:
    """Every candidate site's windows from a probe's runs, in the form of
    :func:`essize.sizing.profile_windows`: absorbed power as ``surplus_kw``, discharged
    power as ``demand_kw`` and the step values ``absorb_factor``, ``discharge_factor``;
    and the substations' draws and values of the same windows, in the same order
    (:mod:`essize.sizing.joint`). ``labels``: site label -> (the substation of its
    inverter, the site of its ESS), either None."""
    subs = [s.name for s in study.supply.substations]
    out: dict[str, list[dict[str, Any]]] = {label: [] for label in labels}
    meters: list[MeterWindow] = []
    for (scenario, run_key), weights in results.window_weights(base).items():
        b, q = base.runs[run_key], runs[run_key]
        res = q.result
        names = q.model.ess.names if q.model.ess is not None else ()
        flows: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        for label, (sub, ess_site) in labels.items():
            a_w, g_w = np.zeros(len(q.t_s)), np.zeros(len(q.t_s))
            if sub is not None:
                a_w = a_w + np.maximum(-res.p_sub_w[:, subs.index(sub)], 0.0)
            if ess_site is not None and f"ESS {ess_site}" in names:
                p = res.p_ess_w[:, names.index(f"ESS {ess_site}")]
                a_w, g_w = a_w + np.maximum(p, 0.0), g_w + np.maximum(-p, 0.0)
            flows[label] = (a_w, g_w)
        absorbed = sum(f[0] for f in flows.values())
        discharged = sum(f[1] for f in flows.values())
        alpha, delta = step_factors(_drawn_w(b) - _drawn_w(q), absorbed, discharged,
                                    ac_per_dc)
        flows = {k: (np.where(a > FLOW_EPS_W, a, 0.0), np.where(g > FLOW_EPS_W, g, 0.0))
                 for k, (a, g) in flows.items()}
        meter = meter_window(b.result.p_sub_ac_w, res.p_sub_ac_w,
                             sum(f[0] for f in flows.values()),
                             sum(f[1] for f in flows.values()), delta, q.dt_s, q.periodic)
        for period, weight in weights:
            meters.append(meter)
            for label, (a_w, g_w) in flows.items():
                out[label].append({"scenario": scenario, "period": period,
                                   "weight": weight, "dt_s": q.dt_s, "periodic": q.periodic,
                                   "surplus_kw": a_w / 1e3, "demand_kw": g_w / 1e3,
                                   "absorb_factor": alpha, "discharge_factor": delta})
    return out, meters


def probe_scale(sites: dict[str, SiteSolution]) -> float:
    """The probe's power step S [kW]: the largest device of the plan, at least
    ``MIN_PROBE_KW``."""
    top = [float(s.power_kw.sum()) for s in sites.values()] + \
        [float(s.inverter_kw) for s in sites.values()]
    return max([MIN_PROBE_KW, *top])


def site_scales(sites: dict[str, SiteSolution], labels: Labels,
                floor: float = MIN_PROBE_KW) -> dict[str, float]:
    """Each candidate site's probe and trust-region power step S_i [kW]: its own largest
    device (ESS power or inverter rating), at least ``floor``; a site without a
    device gets the plan's :func:`probe_scale`. (One scale for every site, the largest
    device's, let a small device at one site move by the largest one's step: on the
    example's supercapacitor case, ``both`` then settled at a plan earning a quarter of
    the one found with each site on its own scale.)"""
    scale = probe_scale(sites) if sites else MIN_PROBE_KW
    out = {}
    for site in labels:
        sol = sites.get(site)
        own = max(float(sol.power_kw.sum()), float(sol.inverter_kw)) if sol else 0.0
        out[site] = max(floor, own) if own > 0 else scale
    return out
