"""Per-site profiles of surplus regenerated power and local demand: the input of sizing.

Candidate sites are the line's stations and the supply's substations. For every period the
fleet is put on the network (:mod:`essize.network`); at every step, the power each train
burns in its braking resistor is attributed to the candidate site nearest to the train
(by chainage; a tie goes to the site listed first, stations before substations), and so is
the traction power it draws. A receptive device at a site would absorb the surplus of the
trains braking in its catchment (the stretch of line nearer to it than to any other site)
and could serve the demand of the trains powering there.

By construction the surplus of all sites adds up, step by step, to what was really burnt,
so no site gets more than was burnt. It is an attribution, not a second simulation: a device
at one site changes the voltages and so what is burnt elsewhere, which the verification
stage (the network with the chosen ESS in the loop) measures.

Energies per hour: in ``steady_state`` mode a period is one headway repeated, so energy per
hour = energy over the headway x 3600 / headway; in ``day`` mode the period's clock window
is used.

Load scenarios (``scenarios:``, each a kind of day recurring ``days_per_year`` times) are
simulated one by one; every table has a ``scenario`` column. Figures "per average service
day" and the per-site ``surplus_kwh_per_hour`` of the JSON are weighted by the scenarios'
days.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from essize import disk_cache, results, session
from essize.config import Study, scenario_study
from essize.network import (
    BALANCE_KEYS,
    NetworkModel,
    NetworkRun,
    close_balance,
    simulate_fleet,
)
from essize.progress import ProgressLike, as_progress
from essize.stage_checks import supply_warnings
from essize.timetable import Fleet, TimetableResult, run_fleet, timetable
from essize.workers import RUN_POOL_MIN_WORK, map_runs


@dataclass(frozen=True)
class ProfileResult:
    """Sites, tidy profiles (scenario, site, period, t_s, surplus_kw, demand_kw), network
    runs and per-period energies of a study, for every load scenario.

    ``runs`` are keyed by fleet name (``"am-peak"``, or ``"day"``) with one scenario, and
    by ``"SCENARIO/FLEET"`` with several; ``periods.run`` gives the key of each row.
    ``timetable`` is the first scenario's (None for a study without a timetable: the
    paper's single train on its ``run:``, one period ``run``, :attr:`single_run`).
    """

    study: Study
    sites: pd.DataFrame
    profiles: pd.DataFrame
    periods: pd.DataFrame
    runs: dict[str, NetworkRun] = field(repr=False)
    timetable: TimetableResult | None = field(repr=False)
    scenarios: pd.DataFrame = field(repr=False, default_factory=pd.DataFrame)

    @property
    def single_run(self) -> bool:
        """True for the paper's single train on its run (no timetable)."""
        return self.study.timetable is None

    @property
    def weights(self) -> pd.Series:
        """Share of the service days of each scenario [-], indexed by name."""
        days = self.scenarios.set_index("scenario")["days_per_year"]
        return days / days.sum()

    def summary(self) -> pd.DataFrame:
        """Per scenario, site and period: surplus energy per hour [kWh/h], peak surplus
        [kW], demand energy per hour [kWh/h] (a copy: made once per result)."""
        return self._summary.copy()

    @functools.cached_property
    def _summary(self) -> pd.DataFrame:
        keys = ["scenario", "period"]
        prof = self.profiles.merge(self.periods[[*keys, "window_h", "dt_s"]], on=keys)
        prof["surplus_kwh"] = prof["surplus_kw"] * prof["dt_s"] / 3600
        prof["demand_kwh"] = prof["demand_kw"] * prof["dt_s"] / 3600
        g = prof.groupby(["scenario", "site", "period"], sort=False)
        per = g.agg(surplus_kwh=("surplus_kwh", "sum"), demand_kwh=("demand_kwh", "sum"),
                    window_h=("window_h", "first"), peak_surplus_kw=("surplus_kw", "max"))
        per["surplus_kwh_per_h"] = per["surplus_kwh"] / per["window_h"]
        per["demand_kwh_per_h"] = per["demand_kwh"] / per["window_h"]
        return per.reset_index()

    def site_summary(self) -> pd.DataFrame:
        """Per site and period, weighted over the scenarios by their days: surplus and
        demand per hour [kWh/h]; the peak surplus is the highest of any scenario [kW]."""
        summ = self.summary()
        w = summ["scenario"].map(self.weights)
        summ["surplus_kwh_per_h"] *= w
        summ["demand_kwh_per_h"] *= w
        return summ.groupby(["site", "period"], sort=False).agg(
            surplus_kwh_per_h=("surplus_kwh_per_h", "sum"),
            demand_kwh_per_h=("demand_kwh_per_h", "sum"),
            peak_surplus_kw=("peak_surplus_kw", "max")).reset_index()

    def scenario_balance(self, scenario: str) -> dict[str, float]:
        """One scenario's network energy balance over its service day [kWh/day] (each
        period's window scaled to the period's hours) and its relative residual."""
        total = dict.fromkeys(BALANCE_KEYS, 0.0)
        whole: set[str] = set()
        for row in self.periods[self.periods["scenario"] == scenario].itertuples():
            run = self.runs[row.run]
            if not run.periodic:          # one run covers the whole day: count it once
                if row.run in whole:
                    continue
                whole.add(row.run)
            eb = run.energy_balance()
            for k in BALANCE_KEYS:
                total[k] += eb[k] * (row.scale if run.periodic else 1.0)
        return close_balance(total)

    @functools.cached_property
    def annual(self) -> results.AnnualResults:
        """The annual figures of these runs (:mod:`essize.results`), each computed once."""
        return results.AnnualResults(self)

    def energy_balance(self) -> dict[str, float]:
        """The network's energy balance over an average service day [kWh/day] (the
        scenarios weighted by their days) and its relative residual."""
        total = dict.fromkeys(BALANCE_KEYS, 0.0)
        for name, w in self.weights.items():
            eb = self.scenario_balance(str(name))
            for k in BALANCE_KEYS:
                total[k] += w * eb[k]
        return close_balance(total)

    def burnt_share_pct(self, scenario: str | None = None) -> float:
        """Energy burnt in braking resistors over all energy regenerated at the
        pantographs [%], over the day of one scenario, or over the year (all scenarios
        weighted by their days)."""
        names = [scenario] if scenario is not None else list(self.weights.index)
        burnt = regenerated = 0.0
        for name in names:
            b, r = results.burnt_regenerated_j_per_day(self, str(name))
            burnt += self.weights[name] * b
            regenerated += self.weights[name] * r
        return 100.0 * burnt / regenerated if regenerated > 0 else 0.0

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form (``essize profile --json``)."""
        info = self.sites.set_index("site")
        sites: dict[str, Any] = {}
        for site, block in self.site_summary().groupby("site", sort=False):
            sites[str(site)] = {
                "kind": str(info.loc[site, "kind"]), "km": float(info.loc[site, "km"]),
                "surplus_kwh_per_hour": {str(r.period): float(r.surplus_kwh_per_h)
                                         for r in block.itertuples()},
                "demand_kwh_per_hour": {str(r.period): float(r.demand_kwh_per_h)
                                        for r in block.itertuples()},
                "peak_surplus_kw": float(block["peak_surplus_kw"].max())}
        summ = self.summary()
        scenarios = {}
        for sc in self.scenarios.itertuples():
            mine = summ[summ["scenario"] == sc.scenario]
            scenarios[str(sc.scenario)] = {
                "days_per_year": float(sc.days_per_year),
                "load_factor_scale": float(sc.load_factor_scale),
                "out_of_service": list(sc.out_of_service),
                "surplus_kwh_per_hour": {
                    str(site): {str(r.period): float(r.surplus_kwh_per_h)
                                for r in b.itertuples()}
                    for site, b in mine.groupby("site", sort=False)},
                "energy_balance": self.scenario_balance(str(sc.scenario)),
                "burnt_share_pct": self.burnt_share_pct(str(sc.scenario))}
        periods = [{k: _json_value(v) for k, v in row.items()}
                   for row in self.periods.drop(columns=["run"]).to_dict(orient="records")]
        return {"sites": sites, "energy_balance": self.energy_balance(),
                "burnt_share_pct": self.burnt_share_pct(), "scenarios": scenarios,
                "periods": periods, "warnings": supply_warnings(self.study)}


def _json_value(v: Any) -> Any:
    """A plain JSON value: NumPy scalars as Python numbers, NaN (no rating, no
    regeneration) as null."""
    v = v.item() if hasattr(v, "item") else v
    return None if isinstance(v, float) and not math.isfinite(v) else v


def candidate_sites(study: Study) -> pd.DataFrame:
    """Stations, then substations: name, kind, chainage [km]."""
    rows = [{"site": s.name, "kind": "station", "km": s.km} for s in study.line.stations]
    if study.supply is not None:
        names = {r["site"] for r in rows}
        rows += [{"site": s.name if s.name not in names else f"{s.name} (substation)",
                  "kind": "substation", "km": s.km} for s in study.supply.substations]
    return pd.DataFrame(rows)


def attribute(run: NetworkRun, sites: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """Surplus (burnt) and demand (drawn) power per step and site [W], each train's power
    given to the site nearest to it (no sites: empty arrays)."""
    site_km = sites["km"].to_numpy()
    km = run.km
    if not len(site_km):
        return np.zeros((len(km), 0)), np.zeros((len(km), 0))
    nearest = np.argmin(np.abs(np.where(np.isfinite(km), km, np.inf)[:, :, None]
                               - site_km[None, None, :]), axis=2)
    res = run.result
    surplus = np.zeros((len(km), len(site_km)))
    demand = np.zeros_like(surplus)
    rows = np.broadcast_to(np.arange(len(km))[:, None], km.shape)
    np.add.at(surplus, (rows, nearest), res.p_resistor_w)
    np.add.at(demand, (rows, nearest), np.maximum(res.p_train_w, 0.0)
              * (res.p_demand_w > 0))
    return surplus, demand


_PHYSICS_EXCLUDED = frozenset({"name", "description", "sizing"})
_TIMETABLE_EXCLUDED = frozenset({"name", "description", "sizing", "supply", "scenarios"})


def _key_text(study: Study, exclude: frozenset) -> tuple[str, str]:
    """The study without the fields ``exclude`` as sorted JSON, and its SHA-256 (hex);
    the same study object gives them again without a dump (kept in the session's
    ``key_texts``: a plan's evaluation asks for its scenarios' keys twice)."""
    kept = session.current().key_texts
    key = (id(study), exclude)
    hit = kept.get(key)
    if hit is not None and hit[0] is study:
        return hit[1], hit[2]
    text = json.dumps(study.model_dump(mode="json", exclude=set(exclude)), sort_keys=True)
    digest = hashlib.sha256(text.encode()).hexdigest()
    kept.put(key, (study, text, digest))
    return text, digest


def physics_key(study: Study, sites: pd.DataFrame | None = None) -> tuple:
    """What a study's profiles depend on: everything but its name, description and
    sizing block (the economics), and the candidate sites."""
    names = tuple(sites["site"]) if sites is not None else None
    return _key_text(study, _PHYSICS_EXCLUDED)[1], names


# the modules (and packages) of essize a timetable is computed by: their source is part
# of its key in the on-disk cache (essize.disk_cache)
TIMETABLE_MODULES = ("__init__", "config", "driving", "dynamics", "effort", "errors", "line",
                     "timetable")


def timetable_cached(study: Study) -> TimetableResult:
    """:func:`essize.timetable.timetable`, reused while everything but the supply (and the
    names, the sizing and the scenarios block) is the same: the trains' runs do not depend
    on the supply (the network meets or curtails their demand), so the plans the sizing
    simulates reuse the study's timetable, and so does a scenario that changes only the
    supply (an outage). A scenario's own changes are already in its study. Kept in this
    process and, across processes, in the on-disk cache (:mod:`essize.disk_cache`: the same
    inputs, and the source of :data:`TIMETABLE_MODULES`); returned with this study."""
    text, key = _key_text(study, _TIMETABLE_EXCLUDED)
    kept = session.current().timetables
    result = kept.get(key)
    if result is None:
        result = disk_cache.cached("timetable", text, TIMETABLE_MODULES, lambda: timetable(study))
        kept.put(key, result)
    # computed for (or read from the disk for) another study with the same inputs
    return result if result.study is study else dataclasses.replace(result, study=study)


def profile_cached(study: Study, sites: pd.DataFrame | None = None,
                   tt: TimetableResult | None = None, progress: ProgressLike = None,
                   base: ProfileResult | None = None) -> ProfileResult:
    """:func:`profile`, reused when only the economics (or the name) changed since a
    recent call in this session (:mod:`essize.session`): a sweep over prices and costs
    then re-solves the sizing without simulating the network again. ``progress``: as in
    :func:`profile` (a reused result is the stage ``network and profiles (reused)``).
    ``base``: as in :func:`profile`; a profile computed from one is not kept (a later call simulates
    afresh), so that a plan's evaluation never depends on what was simulated before it,
    and the cache keeps the profiles such calls share (the network without devices, the
    plan perturbed)."""
    key = physics_key(study, sites)
    kept = session.current().profiles
    hit = kept.get(key)
    if hit is not None:
        as_progress(progress).stage("network and profiles (reused)")
        return dataclasses.replace(hit, study=study)
    if base is not None:
        return profile(study, tt=tt, sites=sites, progress=progress, base=base)
    result = profile(study, tt=tt, sites=sites, progress=progress)
    kept.put(key, result)
    return result


def profile(study: Study, tt: TimetableResult | None = None,
            sites: pd.DataFrame | None = None, progress: ProgressLike = None,
            base: ProfileResult | None = None) -> ProfileResult:
    """Timetable, network and per-site profiles of a study, for each of its load
    scenarios (see the module docstring). ``tt``: the timetable of the study as given
    (used when it has no scenarios block); ``sites``: the candidate sites to attribute to
    (rows of :func:`candidate_sites`; default all of them); ``progress``
    (:mod:`essize.progress`): the stage ``network and profiles``, counted in scenarios x
    periods, advanced as each scenario's simulations finish. ``base``: the profile of a
    study whose network differs from this one's in its inverters only (a plan beside
    this one): each run takes the steps whose solution is also this network's from the
    base's run of the same fleet (:func:`essize.network.simulate_fleet`), equal to a
    fresh simulation to the solver's tolerance."""
    scenarios = study.scenario_list
    n_periods = len(study.timetable.periods) if study.timetable is not None else 1
    bar = as_progress(progress)
    bar.stage("network and profiles", total=len(scenarios) * n_periods)
    sites = candidate_sites(study) if sites is None else sites.reset_index(drop=True)
    several = len(scenarios) > 1
    frames, period_rows, runs = [], [], {}
    first_tt = None
    for sc in scenarios:
        variant = scenario_study(study, sc) if study.scenarios else study
        if study.timetable is None:       # the paper's single train on its run
            fleets = {"run": run_fleet(variant)}
        else:
            sc_tt = tt if (tt is not None and not study.scenarios) else timetable_cached(variant)
            first_tt = first_tt or sc_tt
            fleets = sc_tt.fleets
        key = {name: f"{sc.name}/{name}" if several else name for name in fleets}
        base_runs = {name: base.runs.get(k) for name, k in key.items()} if base else {}
        prof, rows, sc_runs = _profile_scenario(variant, fleets, sites, base_runs)
        bar.advance(n_periods)
        runs.update({key[name]: run for name, run in sc_runs.items()})
        if len(sites):
            prof.insert(0, "scenario", sc.name)
            frames.append(prof)
        period_rows += [{"scenario": sc.name, "days_per_year": sc.days_per_year,
                         **row, "run": key[row["run"]]} for row in rows]
    table = pd.DataFrame([{"scenario": sc.name, "days_per_year": sc.days_per_year,
                           "load_factor_scale": sc.load_factor_scale,
                           "out_of_service": outages(study, sc.out_of_service),
                           "changes": dict(sc.changes)} for sc in scenarios])
    # one frame for all the rows (a trial of the sizing's search wants only the figures
    # of a network without sites: no tidy rows, few pandas calls)
    profiles = (pd.concat(frames, ignore_index=True) if frames
                else _NO_ROWS.copy().assign(scenario=pd.Series(dtype=object))
                [["scenario", *_NO_ROWS.columns]])
    return ProfileResult(study, sites, profiles, pd.DataFrame(period_rows), runs, first_tt,
                         table)


def outages(study: Study, names: list[str]) -> list[dict[str, Any]]:
    """The substations out of service in a scenario and whether each one's busbar still
    parallels the tracks (``bonds_tracks_when_out``)."""
    subs = {s.name: s for s in study.supply.substations} if study.supply else {}
    return [{"substation": n, "tracks_bonded": bool(subs[n].bonds_tracks_when_out)}
            for n in names if n in subs]


_NO_ROWS = pd.DataFrame({"site": pd.Series(dtype=object), "period": pd.Series(dtype=object),
                         "t_s": pd.Series(dtype=float), "surplus_kw": pd.Series(dtype=float),
                         "demand_kw": pd.Series(dtype=float)})


def _tidy(run: NetworkRun, attributed: tuple[np.ndarray, np.ndarray], sel: np.ndarray,
          sites: pd.DataFrame, period: str) -> pd.DataFrame:
    """The tidy rows (site, period, t_s, surplus_kw, demand_kw) of a period's steps."""
    surplus, demand = attributed
    t = run.t_s[sel]
    n_t, n_s = len(t), len(sites)
    if n_s == 0:       # no sites (a caller that wants only the network's figures)
        return _NO_ROWS.copy()     # callers insert columns into what they get
    return pd.DataFrame({
        "site": np.tile(sites["site"].to_numpy(), n_t), "period": period,
        "t_s": np.repeat(t, n_s), "surplus_kw": surplus[sel].ravel() / 1e3,
        "demand_kw": demand[sel].ravel() / 1e3})


def _peak_load_pct(model: NetworkModel, p_sub_w: np.ndarray) -> float:
    """Highest step power of any substation over its rating [%] (NaN where no substation
    has a rating): above 100 % the supply is overloaded at that step (the network does
    not limit it; the engineer must), to be read against the rectifiers' duty class
    (EN 50328, e.g. class VI: 150 % for 2 h, 300 % for 1 min)."""
    if not len(p_sub_w) or np.all(np.isnan(model.rating_w)):
        return float("nan")
    return float(np.nanmax(100.0 * p_sub_w.max(axis=0) / model.rating_w))


def _peak_minute_pct(model: NetworkModel, run: NetworkRun, sel: np.ndarray) -> float:
    """Highest one-minute mean power of any substation over its rating [%] (NaN where
    none is rated): the load to compare with a duty class's one-minute overload. A
    steady-state window repeats, so its minute may wrap around its end."""
    p = run.result.p_sub_w[sel]
    if not len(p) or np.all(np.isnan(model.rating_w)):
        return float("nan")
    n = max(1, min(len(p), round(60.0 / run.dt_s)))
    ext = np.concatenate([p, p[:n - 1]]) if run.periodic else p
    c = np.concatenate([np.zeros((1, p.shape[1])), np.cumsum(ext, axis=0)])
    mean = (c[n:] - c[:-n]) / n
    return float(np.nanmax(100.0 * mean.max(axis=0) / model.rating_w))


def reattribute(prof: ProfileResult, sites: pd.DataFrame) -> ProfileResult:
    """The same network runs attributed to other candidate sites (no new simulation):
    each sizing alternative splits the burnt energy among its own candidate devices."""
    sites = sites.reset_index(drop=True)
    cache: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    frames = []
    for row in prof.periods.itertuples():
        run = prof.runs[row.run]
        if row.run not in cache:
            cache[row.run] = attribute(run, sites)
        frame = _tidy(run, cache[row.run], results.period_steps(run, row), sites, row.period)
        frame.insert(0, "scenario", row.scenario)
        frames.append(frame)
    return dataclasses.replace(prof, sites=sites,
                               profiles=pd.concat(frames, ignore_index=True))


@dataclass(frozen=True)
class _RunPeriod:
    """The single run of a study without a timetable, as a period of its own."""

    name: str
    start_s: float
    end_s: float

    @property
    def duration_h(self) -> float:
        return (self.end_s - self.start_s) / 3600.0


def _profile_scenario(study: Study, fleets: dict[str, Fleet], sites: pd.DataFrame,
                      base_runs: dict[str, NetworkRun | None] | None = None
                      ) -> tuple[pd.DataFrame | None, list[dict[str, Any]],
                                 dict[str, NetworkRun]]:
    """One scenario's profiles (None without sites), period rows (the columns of
    ``ProfileResult.periods`` but the scenario's) and network runs (``base_runs``: per
    fleet, a run whose steps it may share, :func:`profile`)."""
    model = NetworkModel.from_study(study)
    base_runs = base_runs or {}
    done = map_runs(simulate_fleet, [(model, fleet, base_runs.get(name))
                                     for name, fleet in fleets.items()],
                    min_work=RUN_POOL_MIN_WORK)
    runs = dict(zip(fleets, done, strict=True))
    attributed = ({name: attribute(run, sites) for name, run in runs.items()}  # once a run
                  if len(sites) else {})
    period_rows, frames = [], []
    periods_of = (study.timetable.periods if study.timetable is not None else
                  [_RunPeriod("run", float(runs["run"].t_s[0]),
                              float(runs["run"].t_s[-1] + runs["run"].dt_s))])
    for p in periods_of:
        run_name = p.name if p.name in runs else "day"
        run = runs[run_name]
        sel = results.period_steps(run, p)
        window_h = (p.headway_s if run.periodic else (p.end_s - p.start_s)) / 3600
        if len(sites):
            frames.append(_tidy(run, attributed[run_name], sel, sites, p.name))
        res = run.result
        k = run.dt_s / 3.6e6 / window_h
        ac = res.p_sub_ac_w[sel]
        period_rows.append({
            "period": p.name, "run": run_name, "start_s": p.start_s, "end_s": p.end_s,
            "hours": p.duration_h, "window_h": window_h, "dt_s": run.dt_s,
            "scale": p.duration_h / window_h if run.periodic else 1.0,
            "substations_kwh_per_h": res.p_sub_w[sel].sum() * k,
            "substations_ac_kwh_per_h": np.maximum(ac, 0.0).sum() * k,
            "returned_ac_kwh_per_h": np.maximum(-ac, 0.0).sum() * k,
            "substation_losses_kwh_per_h": (ac - res.p_sub_w[sel]).sum() * k,
            "losses_kwh_per_h": res.p_loss_w[sel].sum() * k,
            "resistor_kwh_per_h": res.p_resistor_w[sel].sum() * k,
            "regenerated_kwh_per_h": -np.minimum(res.p_demand_w[sel], 0).sum() * k,
            "traction_kwh_per_h": np.maximum(res.p_demand_w[sel], 0).sum() * k,
            "curtailed_kwh_per_h": res.p_curtailed_w[sel].sum() * k,
            "max_substation_kw": float(res.p_sub_w[sel].max()) / 1e3 if sel.any() else 0.0,
            "max_substation_load_pct": _peak_load_pct(model, res.p_sub_w[sel]),
            "max_substation_1min_load_pct": _peak_minute_pct(model, run, sel),
            "min_train_voltage_v": float(np.nanmin(np.where(np.isfinite(run.km[sel]),
                                                            res.v_train_v[sel], np.nan)))
            if sel.any() else np.nan,
            "max_train_voltage_v": float(np.nanmax(np.where(np.isfinite(run.km[sel]),
                                                            res.v_train_v[sel], np.nan)))
            if sel.any() else np.nan})
    for row in period_rows:
        row["burnt_share_pct"] = _pct(row["resistor_kwh_per_h"], row["regenerated_kwh_per_h"])
        row["curtailed_pct"] = _pct(row["curtailed_kwh_per_h"], row["traction_kwh_per_h"])
    return (pd.concat(frames, ignore_index=True) if frames else None), period_rows, runs


def _pct(part: float, whole: float) -> float:
    """100 part / whole [%], NaN where whole is not positive."""
    return 100.0 * part / whole if whole > 0 else math.nan
