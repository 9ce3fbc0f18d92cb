"""A site's data for its program: the profiles' windows, netted and compressed, and the
metering intervals of its demand charge.

A window j (a period's repeating headway in steady state, or a whole service day) repeats
w_j times a year (scenario days x period hours / window hours); its steps t last h_t hours.
Before its program is built (:mod:`essize.sizing.program`), each site's surplus s and demand
q are netted step by step (s' = max(s - q, 0), q' = max(q - s, 0)) and the steps with
s' = q' = 0 dropped (:class:`SiteData`); the kept steps of one kind (surplus or demand) in a
window form runs (:func:`step_runs`), in which the state of charge moves one way. A demand
charge's metered peak is the highest mean power over a metering interval
(:func:`interval_matrix`, :func:`window_intervals`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd
import scipy.sparse as sp

from essize import results

if TYPE_CHECKING:
    from essize.profiles import ProfileResult

DEMAND_INTERVAL_S = 900.0  # the demand charge's metering interval by default [s]
INTERVAL_PHASES = 4        # metering intervals start every this share of one [-]


@dataclass(frozen=True)
class SiteData:
    """A site's netted profile over all windows, idle steps dropped.

    surplus_kw, demand_kw, hours, weight : per kept step [kW], [kW], [h], [1/yr]
    next_step : index of the following step within the same window (cyclic)
    windows : (scenario, period, first kept step, kept steps, all steps, weight, dt_s,
        periodic: the window repeats, so that a metering interval may wrap around its end)
    netted_kwh_per_year : energy of min(surplus, demand) removed by netting [kWh/yr]
    absorb_factor, discharge_factor : per kept step, the fall in energy drawn from the
        grid at the substations' AC side per kWh the device absorbs or discharges there
        [-], measured in the network (:mod:`essize.sizing.coupling`); None: the nearest-site
        picture (a discharged kWh saves ``ac_per_dc``, an absorbed one nothing)
    """

    site: str
    surplus_kw: np.ndarray
    demand_kw: np.ndarray
    hours: np.ndarray
    weight: np.ndarray
    next_step: np.ndarray
    windows: pd.DataFrame
    netted_kwh_per_year: float
    surplus_kwh_per_year: float
    demand_kwh_per_year: float
    absorb_factor: np.ndarray | None = None
    discharge_factor: np.ndarray | None = None
    step_of: np.ndarray | None = None     # each kept step's index in its window

    @property
    def n_steps(self) -> int:
        return len(self.surplus_kw)

    @classmethod
    def from_windows(cls, site: str, windows: list[dict[str, Any]], storage: bool = True
                     ) -> SiteData:
        """``windows``: dicts with scenario, period, weight [1/yr], dt_s [s], surplus_kw and
        demand_kw arrays, optionally absorb_factor and discharge_factor (network-measured
        values, see the class). ``storage=False`` (a site that can only get an inverter):
        the demand is of no use there, so nothing is netted and all the surplus is
        offered."""
        parts, rows, start = [], [], 0
        factors = any("absorb_factor" in w for w in windows)
        netted = total_s = total_q = 0.0
        for w in windows:
            s = np.asarray(w["surplus_kw"], dtype=float)
            q = np.asarray(w["demand_kw"], dtype=float)
            if not storage:
                q = np.zeros_like(q)
            h = w["dt_s"] / 3600.0
            both = np.minimum(s, q)
            netted += w["weight"] * h * both.sum()
            total_s += w["weight"] * h * s.sum()
            total_q += w["weight"] * h * q.sum()
            s_net, q_net = s - both, q - both
            keep = (s_net > 0) | (q_net > 0)
            n = int(keep.sum())
            rows.append({"scenario": w["scenario"], "period": w["period"], "first": start,
                         "steps": n, "all_steps": len(s), "weight": w["weight"],
                         "dt_s": w["dt_s"], "periodic": bool(w.get("periodic", True))})
            if n:
                nxt = start + (np.arange(1, n + 1) % n)
                f_a = np.asarray(w.get("absorb_factor", np.zeros(len(s))), dtype=float)
                f_d = np.asarray(w.get("discharge_factor", np.ones(len(s))), dtype=float)
                parts.append((s_net[keep], q_net[keep], np.full(n, h),
                              np.full(n, float(w["weight"])), nxt, f_a[keep], f_d[keep],
                              np.flatnonzero(keep)))
            start += n
        cat = [np.concatenate([p[i] for p in parts]) if parts else np.zeros(0)
               for i in range(8)]
        return cls(site, cat[0], cat[1], cat[2], cat[3], cat[4].astype(int),
                   pd.DataFrame(rows), netted, total_s, total_q,
                   cat[5] if factors else None, cat[6] if factors else None,
                   cat[7].astype(int))


def profile_windows(prof: ProfileResult) -> dict[str, list[dict[str, Any]]]:
    """Every site's windows (one per scenario and period in steady state, one per scenario
    in day mode) with their weights [repetitions per year]."""
    out: dict[str, list[dict[str, Any]]] = {s: [] for s in prof.sites["site"]}
    table = prof.profiles
    blocks = table.groupby(["scenario", "period"], sort=False).indices
    weights = results.window_weights(prof)
    for (scenario, run_key), rows in prof.periods.groupby(["scenario", "run"], sort=False):
        run = prof.runs[run_key]
        windows = weights[(str(scenario), str(run_key))]
        if run.periodic:
            for period, weight in windows:
                at = blocks.get((scenario, period), np.zeros(0, dtype=int))
                _add_windows(out, table.iloc[at], scenario, period, weight, run.dt_s, True)
        else:   # a day run: the whole day is one window (it empties overnight anyway)
            mine = table[table["scenario"] == scenario]
            block = mine[mine["period"].isin(rows["period"])].drop_duplicates(["site", "t_s"])
            ((_, weight),) = windows
            _add_windows(out, block, scenario, "day", weight, run.dt_s, False)
    return out


def _add_windows(out: dict, block: pd.DataFrame, scenario: str, period: str, weight: float,
                 dt_s: float, periodic: bool) -> None:
    """Each site's window of ``block`` (its rows in time order), the sites in the order
    they first appear."""
    codes, sites = pd.factorize(block["site"].to_numpy())
    order = np.lexsort((block["t_s"].to_numpy(), codes))
    cuts = np.flatnonzero(np.diff(codes[order])) + 1
    surplus = np.split(block["surplus_kw"].to_numpy()[order], cuts)
    demand = np.split(block["demand_kw"].to_numpy()[order], cuts)
    for k, site in enumerate(sites if len(codes) else []):
        out[str(site)].append({"scenario": scenario, "period": period, "weight": weight,
                               "dt_s": dt_s, "periodic": periodic,
                               "surplus_kw": surplus[k], "demand_kw": demand[k]})


def interval_matrix(n_all: int, n: int, periodic: bool) -> sp.csr_matrix:
    """The (intervals x steps) matrix whose rows take the mean power of a window's metering
    intervals of ``n`` steps [-]. The meter's clock is not known, so the intervals start
    every 1 / ``INTERVAL_PHASES`` of an interval; a periodic window's intervals wrap
    around its end (it repeats), a day's do not (its last interval ends at its end); a
    window shorter than an interval is its own mean (as :func:`essize.results.metered_peaks_kw`
    measures it)."""
    if n_all <= n:
        return sp.csr_matrix(np.full((1, max(n_all, 1)), 1.0 / max(n_all, 1))[:, :n_all])
    stride = max(1, n // INTERVAL_PHASES)
    starts = np.arange(0, n_all if periodic else n_all - n + 1, stride)
    if not periodic and starts[-1] != n_all - n:
        starts = np.append(starts, n_all - n)
    cols = (starts[:, None] + np.arange(n)[None, :]).ravel() % n_all
    rows = np.repeat(np.arange(len(starts)), n)
    return sp.csr_matrix((np.full(len(cols), 1.0 / n), (rows, cols)),
                         shape=(len(starts), n_all))


def window_intervals(d: SiteData, interval_s: float) -> sp.csr_matrix:
    """The metering intervals of every window of a site, over its kept steps: an
    (intervals x kept steps) matrix of interval means (:func:`interval_matrix`; a dropped
    step has no flow and adds nothing to a mean). Intervals without a kept step are left
    out."""
    offset = 0
    rows_all, cols_all, vals_all = [], [], []
    for w in d.windows.itertuples():
        if not w.steps:
            continue
        n = max(1, round(interval_s / w.dt_s))
        m = interval_matrix(int(w.all_steps), n, bool(w.periodic))
        m = m[:, d.step_of[w.first:w.first + w.steps]].tocoo()
        rows_all.append(m.row + offset)
        cols_all.append(m.col + w.first)
        vals_all.append(m.data)
        offset += m.shape[0]
    if not rows_all:
        return sp.csr_matrix((0, d.n_steps))
    out = sp.csr_matrix((np.concatenate(vals_all), (np.concatenate(rows_all),
                                                    np.concatenate(cols_all))),
                        shape=(offset, d.n_steps))
    return out[np.flatnonzero(out.getnnz(axis=1))]


# --------------------------------------------------------------------------------------
# Runs: consecutive kept steps of one kind in a window


def step_runs(d: SiteData, sur: np.ndarray) -> np.ndarray:
    """Run index of every kept step: a new run where the kind (surplus or demand) changes
    or a window starts."""
    if not d.n_steps:
        return np.zeros(0, dtype=int)
    new = np.ones(d.n_steps, dtype=bool)
    new[1:] = sur[1:] != sur[:-1]
    new[d.windows["first"].to_numpy()[d.windows["steps"].to_numpy() > 0]] = True
    return np.cumsum(new) - 1


def run_sum(run_of: np.ndarray, weight: np.ndarray, n_runs: int, n_cols: int
            ) -> sp.csr_matrix:
    """Sparse (runs x steps) matrix adding each step's weight into its run."""
    return sp.csr_matrix((weight, (run_of, np.arange(len(run_of)))), shape=(n_runs, n_cols))


def next_run(d: SiteData, runs: np.ndarray, n_runs: int) -> np.ndarray:
    """The run after each run within its window (cyclic: the last goes to the first)."""
    nxt = np.arange(1, n_runs + 1)
    for w in d.windows.itertuples():
        if w.steps:
            first, last = runs[w.first], runs[w.first + w.steps - 1]
            nxt[last] = first
    return np.minimum(nxt, n_runs - 1) if not d.n_steps else nxt
