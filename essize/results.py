"""Results: the figures of simulated network runs over a year, computed once.

A study's network runs (:class:`essize.profiles.ProfileResult`: every load scenario and
service period) are windows of a year. Each run's steps count ``year_weight`` times a year
(:func:`year_weights`):

    w_run = d_s x sum_p scale_p   (steady state: a window repeated over the periods p it
                                   serves, scale_p = the period's hours / the window's)
    w_run = d_s                   (day mode: one run covers the scenario's service day)

with d_s the scenario's days a year [d/yr]. Every annual figure is a sum over the runs of
w_run x (the run's steps x dt), here and nowhere else (pandapower's ``_extract_results``:
results written once, read by everyone):

- :func:`per_year_mwh`: any per-step power [W] over a year [MWh/yr], and
  :func:`network_energies`, :func:`discharge_by_site_mwh` built on it;
- :class:`AnnualResults` (``ProfileResult.annual``, made once per profile result): the energy
  balance over a year (:attr:`AnnualResults.balance_mwh`), the regenerated and burnt energy,
  the surplus per site, the substations' loads;
- :func:`metered_peaks_kw`, :func:`voltage_envelope`, :func:`en50163_limits`: the peaks a
  demand charge is paid on, and the train voltages along the line against EN 50163.

Plots, the report, ``compare``, ``sweep`` and the sizing read these; none re-sums. Units:
energies in MWh/yr (``*_mwh_per_year``) or kWh per average service day (the balance of
:meth:`essize.profiles.ProfileResult.energy_balance`), powers in kW at the interface, W
inside (the network's units).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

if TYPE_CHECKING:
    from essize.network import NetworkRun
    from essize.profiles import ProfileResult

#: EN 50163:2004 + A1:2007, Table 1 (DC systems): U_min2 (= U_min1 for DC), U_min1, U_n,
#: U_max1, U_max2 [V] per nominal voltage
EN50163_DC_V = {600.0: (400.0, 400.0, 600.0, 720.0, 800.0),
                750.0: (500.0, 500.0, 750.0, 900.0, 1000.0),
                1500.0: (1000.0, 1000.0, 1500.0, 1800.0, 1950.0),
                3000.0: (2000.0, 2000.0, 3000.0, 3600.0, 3900.0)}

J_PER_MWH = 3.6e9


def days_per_year(prof: ProfileResult) -> float:
    """Service days a year of all load scenarios together [d/yr]."""
    return float(prof.scenarios["days_per_year"].sum())


def window_weights(prof: ProfileResult) -> dict[tuple[str, str], list[tuple[str, float]]]:
    """The windows each run stands for and how often each recurs a year [1/yr], by
    (scenario, run key) in the order of ``prof.periods``: a steady-state run is one window
    per period it serves, ``(period, d_s x scale_p)``; a whole-day run is one window,
    ``("day", d_s)``. The sizing program's windows (:func:`essize.sizing.profile_windows`)
    and the network-in-the-loop probe weigh their steps with these."""
    out: dict[tuple[str, str], list[tuple[str, float]]] = {}
    for (scenario, run_key), rows in prof.periods.groupby(["scenario", "run"], sort=False):
        days = float(rows["days_per_year"].iloc[0])
        out[(str(scenario), str(run_key))] = (
            [(str(row.period), days * row.scale) for row in rows.itertuples()]
            if prof.runs[run_key].periodic else [("day", days)])
    return out


def year_weights(prof: ProfileResult) -> dict[str, float]:
    """How many times a year each run's steps recur [1/yr], by run key, in the order the
    runs first appear: d_s x the summed period scales of a steady-state window (the sum of
    its windows' weights, :func:`window_weights`, factored), d_s for a whole-day run."""
    per = prof.periods
    days: dict[str, float] = {}
    scales: dict[str, float] = {}
    for key, d, sc in zip(per["run"].tolist(), per["days_per_year"].tolist(),
                          per["scale"].tolist(), strict=True):
        days.setdefault(key, float(d))
        scales[key] = scales.get(key, 0.0) + float(sc)
    return {key: d * (scales[key] if prof.runs[key].periodic else 1.0)
            for key, d in days.items()}


def per_year_mwh(prof: ProfileResult, values: dict[str, Callable[[NetworkRun], np.ndarray]]
                 ) -> dict[str, float]:
    """Sums over every run's steps of per-step powers [W] (each a function of a
    :class:`~essize.network.NetworkRun`), each run weighted by :func:`year_weights`:
    sum_runs w_run sum_t P_t dt / 3.6e9 [MWh/yr]."""
    out = dict.fromkeys(values, 0.0)
    for run_key, weight in year_weights(prof).items():
        run = prof.runs[run_key]
        k = run.dt_s / J_PER_MWH * weight
        for name, f in values.items():
            out[name] += float(np.sum(f(run))) * k
    return out


def network_energies(prof: ProfileResult) -> dict[str, float]:
    """What a network simulation draws, returns, burns and loses over a year [MWh/yr]:
    ``drawn`` and ``returned`` at the substations' AC side, ``dc_forward`` their DC output,
    ``burnt`` in braking resistors, conductor ``losses``, ``substation_losses`` (AC - DC),
    ``curtailed`` traction and ``ess_discharge``."""
    return per_year_mwh(prof, {
        "drawn": lambda r: np.maximum(r.result.p_sub_ac_w, 0.0),
        "dc_forward": lambda r: np.maximum(r.result.p_sub_w, 0.0),
        "returned": lambda r: np.maximum(-r.result.p_sub_ac_w, 0.0),
        "burnt": lambda r: r.result.p_resistor_w,
        "losses": lambda r: r.result.p_loss_w,
        "substation_losses": lambda r: r.result.p_sub_ac_w - r.result.p_sub_w,
        "curtailed": lambda r: r.result.p_curtailed_w,
        "ess_discharge": lambda r: np.maximum(-r.result.p_ess_w, 0.0)})


def discharge_by_site_mwh(prof: ProfileResult) -> dict[str, float]:
    """ESS discharge per site [MWh/yr] (ESS names are ``ESS SITE``); empty without ESS."""
    runs = list(prof.runs.values())
    if not runs or runs[0].model.ess is None:
        return {}
    names = runs[0].model.ess.names
    return per_year_mwh(prof, {n.removeprefix("ESS "): (lambda r, k=k: np.maximum(
        -r.result.p_ess_w[:, k], 0.0)) for k, n in enumerate(names)})


def metered_peaks_kw(prof: ProfileResult, interval_s: float) -> np.ndarray:
    """Each substation's highest mean power drawn at its AC side over a metering interval
    [kW], over every scenario and period (a steady-state window repeats, so an interval
    may wrap around its end; a window shorter than the interval is its own mean)."""
    peaks = None
    for run in prof.runs.values():
        p = np.maximum(run.result.p_sub_ac_w, 0.0)
        n = max(1, min(len(p), round(interval_s / run.dt_s)))
        ext = np.concatenate([p, p[:n - 1]]) if run.periodic else p
        c = np.concatenate([np.zeros((1, p.shape[1])), np.cumsum(ext, axis=0)])
        top = ((c[n:] - c[:-n]) / n).max(axis=0) / 1e3
        peaks = top if peaks is None else np.maximum(peaks, top)
    return np.zeros(0) if peaks is None else peaks


def rolling_peak_w(p: np.ndarray, n: int, periodic: bool) -> np.ndarray:
    """Highest mean over ``n`` consecutive steps, per column [W] (wrapping a periodic
    window)."""
    if n <= 1 or len(p) < 2:
        return p.max(axis=0)
    x = np.concatenate([p, p[: n - 1]]) if periodic else p
    if len(x) < n:
        return x.mean(axis=0)
    c = np.cumsum(np.vstack([np.zeros((1, p.shape[1])), x]), axis=0)
    return ((c[n:] - c[:-n]) / n).max(axis=0)


def regenerated_kwh_per_day(prof: ProfileResult, scenario: str) -> float:
    """Energy the trains regenerate at their pantographs (before any resistor) over one
    scenario's service day [kWh/day], counted as
    :meth:`essize.profiles.ProfileResult.scenario_balance` counts the runs (a steady-state
    window scaled to its period's hours, a whole-day run once)."""
    total, whole = 0.0, set()
    for row in prof.periods[prof.periods["scenario"] == scenario].itertuples():
        run = prof.runs[row.run]
        if not run.periodic:
            if row.run in whole:
                continue
            whole.add(row.run)
        kwh = float(-np.minimum(run.result.p_demand_w, 0.0).sum()) * run.dt_s / 3.6e6
        total += kwh * (row.scale if run.periodic else 1.0)
    return total


def period_steps(run: NetworkRun, row: Any) -> np.ndarray:
    """Steps of a run that belong to a period row of ``ProfileResult.periods`` (all of them
    in steady state; in day mode those in [start_s, end_s))."""
    if run.periodic:
        return np.ones(len(run.t_s), dtype=bool)
    return (run.t_s >= row.start_s) & (run.t_s < row.end_s)


def burnt_regenerated_j_per_day(prof: ProfileResult, scenario: str) -> tuple[float, float]:
    """Energy burnt in braking resistors and regenerated at the pantographs over one
    scenario's service day [J/day] (each period's steps scaled to its hours), for
    :meth:`essize.profiles.ProfileResult.burnt_share_pct`."""
    burnt = regenerated = 0.0
    for row in prof.periods[prof.periods["scenario"] == scenario].itertuples():
        run = prof.runs[row.run]
        res, sel = run.result, period_steps(run, row)
        burnt += res.p_resistor_w[sel].sum() * run.dt_s * row.scale
        regenerated += -np.minimum(res.p_demand_w[sel], 0.0).sum() * run.dt_s * row.scale
    return burnt, regenerated


def voltage_envelope(run: NetworkRun, edges_km: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lowest and highest train voltage [V] in each chainage bin (``edges_km`` [km]) over
    every step of a network run; NaN where no train passed."""
    km, v = run.km, run.result.v_train_v
    ok = np.isfinite(km) & np.isfinite(v)
    idx = np.clip(np.searchsorted(edges_km, km[ok], side="right") - 1, 0, len(edges_km) - 2)
    lo = np.full(len(edges_km) - 1, np.inf)
    hi = np.full(len(edges_km) - 1, -np.inf)
    np.minimum.at(lo, idx, v[ok])
    np.maximum.at(hi, idx, v[ok])
    lo[~np.isfinite(lo)] = np.nan
    hi[~np.isfinite(hi)] = np.nan
    return lo, hi


def en50163_limits(nominal_v: float | None) -> dict[str, float]:
    """EN 50163 Table 1 (DC) voltages for a nominal voltage [V]: ``u_min1_v``, ``u_n_v``,
    ``u_max1_v``, ``u_max2_v`` (U_min2 = U_min1 for DC); empty for a nominal voltage the
    table does not list."""
    if nominal_v is None or float(nominal_v) not in EN50163_DC_V:
        return {}
    _, u_min1, u_n, u_max1, u_max2 = EN50163_DC_V[float(nominal_v)]
    return {"u_min1_v": u_min1, "u_n_v": u_n, "u_max1_v": u_max1, "u_max2_v": u_max2}


class AnnualResults:
    """The annual figures of one profile result, each computed on first use and then kept
    (``ProfileResult.annual`` makes one per result; the result is frozen, so they hold).
    Each access returns a copy (a caller may add to it without changing what others read).

    Parameters
    ----------
    prof : the simulated runs of a study and their periods and scenarios.
    """

    def __init__(self, prof: ProfileResult) -> None:
        self.prof = prof

    @property
    def days_per_year(self) -> float:
        """Service days a year [d/yr]."""
        return days_per_year(self.prof)

    @property
    def day_balance_kwh(self) -> dict[str, float]:
        """The network's energy balance over an average service day [kWh/day]
        (:meth:`essize.profiles.ProfileResult.energy_balance`)."""
        return dict(self._day_balance_kwh)

    @functools.cached_property
    def _day_balance_kwh(self) -> dict[str, float]:
        return self.prof.energy_balance()

    @property
    def network_energies(self) -> dict[str, float]:
        """:func:`network_energies` [MWh/yr]."""
        return dict(self._network_energies)

    @functools.cached_property
    def _network_energies(self) -> dict[str, float]:
        return network_energies(self.prof)

    @property
    def regenerated_kwh_per_day(self) -> float:
        """Regenerated at the pantographs over an average service day [kWh/day] (the
        scenarios weighted by their days, :func:`regenerated_kwh_per_day`)."""
        return self._regenerated_kwh_per_day

    @functools.cached_property
    def _regenerated_kwh_per_day(self) -> float:
        return sum(float(w) * regenerated_kwh_per_day(self.prof, str(sc))
                   for sc, w in self.prof.weights.items())

    @property
    def regenerated_mwh_per_year(self) -> float:
        """Regenerated at the pantographs over a year, from the periods' per-hour figures
        (each period's regenerated kWh/h x its hours x its scenario's share of the days,
        x the days a year) [MWh/yr]."""
        return self._regenerated_mwh_per_year

    @functools.cached_property
    def _regenerated_mwh_per_year(self) -> float:
        prof = self.prof
        kwh = sum(float(row.regenerated_kwh_per_h) * float(row.hours)
                  * float(prof.weights[row.scenario]) for row in prof.periods.itertuples())
        return kwh * self.days_per_year / 1e3

    @property
    def balance_mwh(self) -> dict[str, float]:
        """The energy balance over a year [MWh/yr], as where the energy comes from (the grid
        at the substations' AC side, braking trains, an ESS's net discharge) and where it goes
        (traction delivered, conductor losses, substation and inverter losses, braking
        resistors, an ESS's net losses, inverters' export): the average service day x the
        days a year. The two sums agree to the balance's residual. Also the substations' DC
        output (``substations_mwh_per_year``) and ``recovered_mwh_per_year``: regenerated
        energy not burnt (taken by other trains, ESS or inverters)."""
        return dict(self._balance_mwh)

    @functools.cached_property
    def _balance_mwh(self) -> dict[str, float]:
        eb = self.day_balance_kwh
        regen_day = self.regenerated_kwh_per_day
        k = self.days_per_year / 1e3
        ess_net = eb["ess_charge_kwh"] - eb["ess_discharge_kwh"]
        regen = regen_day * k
        return {"grid_ac_mwh_per_year": eb["substations_ac_kwh"] * k,
                "regenerated_mwh_per_year": regen,
                "ess_net_discharge_mwh_per_year": max(-ess_net, 0.0) * k,
                "traction_mwh_per_year": (eb["trains_net_kwh"] + regen_day) * k,
                "conductor_losses_mwh_per_year": eb["losses_kwh"] * k,
                "substation_losses_mwh_per_year": eb["substation_losses_kwh"] * k,
                "burnt_mwh_per_year": eb["resistor_kwh"] * k,
                "ess_losses_mwh_per_year": max(ess_net, 0.0) * k,
                "returned_ac_mwh_per_year": eb["returned_ac_kwh"] * k,
                "recovered_mwh_per_year": regen - eb["resistor_kwh"] * k,
                "substations_mwh_per_year": eb["substations_kwh"] * k}

    @property
    def burnt_mwh_per_year(self) -> float:
        """Burnt in braking resistors over a year [MWh/yr]: without devices, the ceiling of
        what any alternative can recover."""
        return self.balance_mwh["burnt_mwh_per_year"]

    @property
    def site_surplus_mwh_per_year(self) -> pd.Series:
        """Surplus a receptive device at each site would absorb over a year [MWh/yr]: per
        load scenario and period its surplus per hour [kWh/h] x the period's hours [h/day]
        x the scenario's days [d/yr], summed; indexed by site (the attribution's sites)."""
        return self._site_surplus_mwh_per_year.copy()

    @functools.cached_property
    def _site_surplus_mwh_per_year(self) -> pd.Series:
        prof = self.prof
        summ = prof.summary()
        per = prof.periods[["scenario", "period", "hours", "days_per_year"]].drop_duplicates(
            ["scenario", "period"])
        m = summ.merge(per, on=["scenario", "period"])
        m["mwh"] = m["surplus_kwh_per_h"] * m["hours"] * m["days_per_year"] / 1e3
        return m.groupby("site", sort=False)["mwh"].sum()

    @property
    def substation_loads(self) -> pd.DataFrame:
        """Per load scenario and substation: the highest DC output over one step
        (``peak_kw``) and over one minute (``peak_1min_kw``), the mean over the service day
        (``mean_kw``, the periods weighted by their hours) and the rating (``rating_kw``,
        NaN where not given) [kW]; ``in_service``."""
        return self._substation_loads.copy()

    @functools.cached_property
    def _substation_loads(self) -> pd.DataFrame:
        prof = self.prof
        rows = []
        for scenario in prof.scenarios["scenario"]:
            periods = prof.periods[prof.periods["scenario"] == scenario]
            peak = peak1 = energy = hours = None
            model = None
            for r in periods.itertuples():
                run = prof.runs[r.run]
                model = run.model
                sel = period_steps(run, r)
                p = run.result.p_sub_w[sel]
                if len(p) == 0:
                    continue
                n = max(1, round(60.0 / run.dt_s))
                pk, pk1 = p.max(axis=0), rolling_peak_w(p, n, run.periodic)
                peak = pk if peak is None else np.maximum(peak, pk)
                peak1 = pk1 if peak1 is None else np.maximum(peak1, pk1)
                energy = (0.0 if energy is None else energy) + p.mean(axis=0) * r.hours
                hours = (0.0 if hours is None else hours) + r.hours
            if model is None or peak is None:
                continue
            for k, name in enumerate(model.names):
                rows.append({"scenario": str(scenario), "substation": name,
                             "peak_kw": float(peak[k]) / 1e3,
                             "peak_1min_kw": float(peak1[k]) / 1e3,
                             "mean_kw": float(energy[k] / hours) / 1e3,
                             "rating_kw": float(model.rating_w[k]) / 1e3,
                             "in_service": bool(model.in_service[k])})
        return pd.DataFrame(rows)
