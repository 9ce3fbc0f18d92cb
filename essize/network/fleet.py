"""A fleet on the network: every step of a :class:`~essize.timetable.Fleet` solved
(:func:`simulate_fleet`), with storage on a periodic (steady-state) window a cyclic state
of charge (a window that ends where it began), and the result kept with its fleet
(:class:`NetworkRun`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from essize.errors import ConvergenceError
from essize.network.model import NetworkModel
from essize.network.result import NetworkResult
from essize.network.solver import Solver, solve
from essize.network.storage import PERIODIC_TOL, StepCache, stored_after

PERIODIC_PASSES = 60  # bisection passes for a cyclic state of charge over a window
FIXED_POINT_PASSES = 4   # passes of the fixed point before bisection alone
MEAN_CYCLES = 20      # cycles averaged where no periodic state of charge exists


@dataclass(frozen=True)
class NetworkRun:
    """The network solved for one fleet (one period's headway, or a whole day)."""

    name: str
    model: NetworkModel
    t_s: np.ndarray
    dt_s: float
    km: np.ndarray
    result: NetworkResult
    periodic: bool

    def energy_balance(self) -> dict[str, float]:
        """See :meth:`NetworkResult.energy_balance`."""
        return self.result.energy_balance(self.dt_s)


def _cycle_mean(model: NetworkModel, fleet, track: np.ndarray, p: np.ndarray,
                e0_j: np.ndarray, cache: StepCache, solver: Solver) -> NetworkResult:
    """The periodic window repeated ``MEAN_CYCLES`` times from ``e0_j``, each step's
    quantities averaged over the cycles (per-step balances are linear in the powers, so
    they still close; the stored energy's drift over the mean window is at most the
    capacity over ``MEAN_CYCLES``)."""
    n = len(fleet.t_s)
    tile = (MEAN_CYCLES, *([1] * (fleet.km.ndim - 1)))
    res = solve(model, np.tile(fleet.km, tile), np.tile(track, tile), np.tile(p, tile),
                dt_s=fleet.dt_s, e0_j=e0_j, cache=cache, solver=solver)
    fields = {}
    for f in NetworkResult.__dataclass_fields__:
        a = getattr(res, f).reshape(MEAN_CYCLES, n, *getattr(res, f).shape[1:])
        fields[f] = a.max(axis=0) if f == "iterations" else a.mean(axis=0)
    return NetworkResult(**fields)


def simulate_fleet(model: NetworkModel, fleet, base: NetworkRun | None = None,
                   solver: Solver | None = None) -> NetworkRun:
    """Solve the network at every step of a :class:`~essize.timetable.Fleet`.

    ``base``: the same fleet simulated on a model that differs from this one in its
    inverters only (without storage): the steps it solves for this model too are taken
    from it (:func:`~essize.network.solver.solve`'s ``base``). ``solver``: how
    (:class:`~essize.network.solver.Solver`; default ``Solver()``).

    Trains are on the up track (0) when running up or standing at a terminal, on the down
    track (1) when running down; their demand is the fleet's pantograph power (interval
    averages, auxiliaries included), placed at their position at the start of the step.
    With storage on a periodic (steady-state) fleet, the starting state of charge is found
    so that the window ends where it began (a cyclic state of charge): fixed-point passes
    safeguarded by bisection (see the code).
    """
    track = np.where(fleet.direction < 0, 1, 0)
    p = fleet.p_elec_kw * 1e3
    # the window's steps by storage availability, shared by every pass below (and by the
    # window repeated, where no periodic state exists)
    cache = StepCache(len(fleet.t_s))
    cyclic = fleet.periodic and model.ess is not None and model.ess.cyclic
    shared = ((base.model, base.result) if base is not None and base.dt_s == fleet.dt_s
              and np.array_equal(base.t_s, fleet.t_s)
              and np.array_equal(base.km, fleet.km, equal_nan=True)
              and np.array_equal(base.result.p_demand_w,
                                 np.where(np.isfinite(fleet.km), p, 0.0)) else None)
    result = solve(model, fleet.km, track, p, dt_s=fleet.dt_s, t_s=fleet.t_s, cache=cache,
                   periodic=cyclic, base=shared, solver=solver)
    if cyclic:
        # a periodic window needs a periodic state of charge e0 = F(e0), F the energy the
        # window ends with; F rises with e0 (slope 1 while the storage never fills or
        # empties in the window, 0 once it does: from there on it forgets e0). So: where
        # the window touched a bound, start the next pass where this one ended (a step of
        # the fixed point, exact where F's slope is 0); where it touched none, shift the
        # start by the room to the bound it drifts to (the drift is the same every pass);
        # every pass also brackets the periodic start (lo, hi), and a proposal outside the
        # bracket is replaced by its middle (bisection), as is every proposal after
        # FIXED_POINT_PASSES: at most that many passes more than bisection alone
        ess = model.ess
        lo, hi = ess.e_min_j.copy(), ess.e_max_j.copy()
        tol = PERIODIC_TOL * ess.e_max_j
        slack = 1e-9 * ess.e_max_j
        for n_pass in range(PERIODIC_PASSES):
            start = result.e_ess_j[0]
            end = stored_after(ess, result.e_ess_j[-1], result.p_ess_w[-1:], fleet.dt_s)[-1]
            end = np.clip(end, ess.e_min_j, ess.e_max_j)
            gain = end - start
            # periodic, or bracketed to the tolerance (where the window's end jumps, as when
            # the storage runs empty or full in it)
            if np.all((np.abs(gain) <= tol) | (hi - lo <= tol)):
                break
            lo = np.where(gain > 0, start, lo)
            hi = np.where(gain < 0, start, hi)
            top, bottom = result.e_ess_j.max(axis=0), result.e_ess_j.min(axis=0)
            touched = (top >= ess.e_max_j - slack) | (bottom <= ess.e_min_j + slack)
            drift = np.where(gain > 0, ess.e_max_j - top, bottom - ess.e_min_j)
            nxt = np.where(touched, end, start + np.sign(gain) * drift)
            # after FIXED_POINT_PASSES, bisection alone (devices that interact can make
            # the fixed point creep)
            inside = (nxt >= lo) & (nxt <= hi) & (n_pass < FIXED_POINT_PASSES)
            nxt = np.where(inside | (np.abs(gain) <= tol), nxt, 0.5 * (lo + hi))
            result = solve(model, fleet.km, track, p, dt_s=fleet.dt_s, t_s=fleet.t_s,
                           e0_j=np.clip(nxt, ess.e_min_j, ess.e_max_j), cache=cache,
                           solver=solver)
        else:
            raise ConvergenceError(f"the ESS state of charge did not become periodic over "
                                   f"the {fleet.name} window in {PERIODIC_PASSES} passes")
        if np.any(np.abs(gain) > PERIODIC_TOL * ess.e_max_j):
            # no periodic state: the window's end jumps across the start (the storage runs
            # empty or full in it); follow the window repeated, as the line repeats it,
            # and take the mean over cycles
            result = _cycle_mean(model, fleet, track, p, 0.5 * (lo + hi), cache, solver)
    return NetworkRun(fleet.name, model, fleet.t_s, fleet.dt_s, fleet.km, result,
                      fleet.periodic)
