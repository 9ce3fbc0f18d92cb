"""Solving the network at every time step: :func:`solve`, and the options of how
(:class:`Solver`: the compiled per-step kernel or the batched NumPy reference), passed in,
never switched by a global.

Without storage all steps are independent and solved together in chunks
(:mod:`essize.network.stacks`); with storage the state of charge couples them
(:mod:`essize.network.storage`). A model that differs from one solved already in its
inverters only takes the steps whose solution solves it too (:func:`shared_steps`).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from essize.network.jit import AVAILABLE
from essize.network.laws import threshold_converter
from essize.network.model import IDLE_TRACK, NetworkModel, node_view
from essize.network.newton import TOL_A
from essize.network.result import NetworkResult, expand, join
from essize.network.stacks import CHUNK_STEPS, solve_compact, solve_plain_compiled
from essize.network.storage import StepCache, solve_storage


@dataclass(frozen=True)
class Solver:
    """How the network is solved. ``compiled``: the Newton iteration compiled per step
    (numba, :mod:`essize.network.kernel`), else the batched NumPy iteration
    (:mod:`essize.network.newton`, the reference the kernel is tested against; the same
    results to rounding). Default: compiled where numba is installed and ``ESSIZE_NUMBA``
    is not "0" (:data:`essize.network.jit.AVAILABLE`)."""

    compiled: bool = AVAILABLE

    def __post_init__(self) -> None:
        if self.compiled and not AVAILABLE:
            raise ValueError("Solver(compiled=True) needs numba: install it, or unset "
                             "ESSIZE_NUMBA=0")


# the parameters in which two models without storage may differ and still share the
# solutions of steps (solve's ``base``): the inverters'
INVERTER_FIELDS = frozenset({"inv_on_v", "inv_max_w", "inv_droop_ohm", "inv_eta"})


def _same_but_inverters(a: NetworkModel, b: NetworkModel) -> bool:
    """Whether two models without storage differ in their inverters only (the conductors,
    substations, trains' limits and everything else the same)."""
    if a.ess is not None or b.ess is not None:
        return False
    for f in fields(NetworkModel):
        if f.name in INVERTER_FIELDS:
            continue
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
            if not (isinstance(x, np.ndarray) and isinstance(y, np.ndarray)
                    and x.shape == y.shape and np.array_equal(
                        x, y, equal_nan=x.dtype.kind == "f" and y.dtype.kind == "f")):
                return False
        elif x != y:
            return False
    return True


def shared_steps(model: NetworkModel, base_model: NetworkModel, base: NetworkResult
                 ) -> np.ndarray:
    """The steps (bool per step) whose solution under ``base_model`` (``base``) also
    solves ``model``, a model that differs from it in its inverters only
    (:func:`_same_but_inverters`): where every inverter passes the same current (within
    ``TOL_A``, the solver's own balance test) at the base's substation voltages under both
    models' laws (:func:`~essize.network.laws.threshold_converter`; an inverter that is
    off under both, or
    passes less than either power cap, sees no change), the node balances of the step
    are those of the base's solution, residual for residual; and where an inverter's
    efficiency differs (one added or removed) it passes no current (within ``TOL_A``), so
    that the AC powers are the base's too. None of them where the models differ in
    more."""
    if not _same_but_inverters(model, base_model):
        return np.zeros(len(base.p_loss_w), dtype=bool)
    return _shared(model, base_model, base)


def _shared(model: NetworkModel, base_model: NetworkModel, base: NetworkResult
            ) -> np.ndarray:
    """:func:`shared_steps` for models known to differ in their inverters only."""
    view, keep = node_view(model)
    base_view, _ = node_view(base_model)
    vs = base.v_sub_v[:, keep]
    i_new, _ = threshold_converter(vs, view.inv_on_v, view.inv_droop_ohm, view.inv_max_w,
                                   -1.0)
    i_old, _ = threshold_converter(vs, base_view.inv_on_v, base_view.inv_droop_ohm,
                                   base_view.inv_max_w, -1.0)
    idle = np.abs(i_old) <= TOL_A
    other_eta = view.inv_eta != base_view.inv_eta
    return np.all((np.abs(i_new - i_old) <= TOL_A) & (idle | ~other_eta), axis=1)


def _solve_from_base(model: NetworkModel, km: np.ndarray, track: np.ndarray,
                     p_demand_w: np.ndarray, base: tuple[NetworkModel, NetworkResult],
                     tol_v: float, max_iter: int, t_s: np.ndarray | None, solver: Solver
                     ) -> NetworkResult | None:
    """:func:`solve` for a model without storage that differs from ``base``'s model in
    its inverters only (None otherwise): the steps whose solution the base's also is
    (:func:`shared_steps`) taken from it, the others solved. Equal to a fresh solve to the
    solver's tolerance: each taken step's balances are those the base converged to, which
    a fresh solve would reach to within ``tol_v``."""
    base_model, base_res = base
    if len(base_res.p_loss_w) != len(km) or not _same_but_inverters(model, base_model):
        return None
    rows = np.flatnonzero(~_shared(model, base_model, base_res))
    parts = {f: getattr(base_res, f) for f in NetworkResult.__dataclass_fields__}
    if len(rows):
        sub = solve(model, km[rows], track[rows] if np.ndim(track) else track,
                    p_demand_w[rows], tol_v=tol_v, max_iter=max_iter,
                    t_s=None if t_s is None else t_s[rows], solver=solver)
        for f in parts:
            merged = parts[f].copy()
            merged[rows] = getattr(sub, f)
            parts[f] = merged
    return NetworkResult(**parts)


def solve(model: NetworkModel, km: np.ndarray, track: np.ndarray, p_demand_w: np.ndarray,
          *, dt_s: float | None = None, tol_v: float = 1e-6, max_iter: int = 100,
          t_s: np.ndarray | None = None, e0_j: np.ndarray | None = None,
          cache: StepCache | None = None, periodic: bool = False,
          base: tuple[NetworkModel, NetworkResult] | None = None,
          solver: Solver | None = None) -> NetworkResult:
    """Solve the network at every time step.

    km : train chainages [km] (steps, trains), NaN when out of service;
    track : 0 (up) or 1 (down) per train and step; p_demand_w : pantograph demand [W]
    (> 0 traction, < 0 regeneration before the resistor); dt_s : the step [s], needed with
    storage (its state of charge couples the steps); t_s : times, for messages;
    e0_j : stored energy of each ESS at the start [J] (default its soc_initial);
    cache : a :class:`StepCache` of these same inputs, kept across calls that differ only
    in ``e0_j`` (as the passes for a cyclic state of charge do); periodic : with the
    compiled kernel, seek the start the window ends with: with one ESS exactly
    (:func:`~essize.network.storage.solve_storage_one`), with several by laps round the
    window from ``e0_j`` (:func:`~essize.network.storage.solve_storage_seq`; the caller
    checks the last lap's end); solver : how (:class:`Solver`; default ``Solver()``).

    Without storage all steps are independent and solved together in chunks. With storage,
    windows of steps are solved together with each ESS's availability (room to charge,
    energy to discharge) as at the window's start; where a state of charge would leave its
    window, the steps before are kept, the step that saturates is solved again with the
    ESS's power cut to what fits, and the next window starts after it. With the compiled
    kernel, the same rule by a cheaper route: a run solved step by step in one call
    (every ESS followed), and with one ESS a window whose passes share ``cache`` by a walk
    of the state of charge (:func:`essize.network.storage.solve_storage`).

    ``base`` (model, result): the same steps solved for a model that differs from this
    one in its inverters only (a plan beside the plan perturbed): its steps' solutions
    are taken where they solve this model too, and only the others solved
    (:func:`_solve_from_base`); ignored for any other model.
    """
    solver = solver or Solver()
    if base is not None and model.ess is None:
        reused = _solve_from_base(model, km, track, p_demand_w, base, tol_v, max_iter, t_s,
                                  solver)
        if reused is not None:
            return reused
    full, (model, keep) = model, node_view(model)
    km = np.asarray(km, dtype=float)
    p = np.where(np.isfinite(km), np.asarray(p_demand_w, dtype=float), 0.0)
    x = np.where(np.isfinite(km), km * 1e3, model.x_m[0])
    on = np.isfinite(km)
    track = np.where(on, np.asarray(track, dtype=int) * np.ones_like(km, dtype=int),
                     IDLE_TRACK)
    if model.ess is None and solver.compiled:
        return expand(solve_plain_compiled(model, x, track, p, on, tol_v, max_iter, t_s),
                      full, keep)
    if model.ess is None:
        parts = [solve_compact(model, x[s:s + CHUNK_STEPS], track[s:s + CHUNK_STEPS],
                               p[s:s + CHUNK_STEPS], on[s:s + CHUNK_STEPS], tol_v, max_iter,
                               s, t_s, compiled=False)
                 for s in range(0, len(x), CHUNK_STEPS)]
        return expand(join(parts), full, keep)
    if dt_s is None:
        raise ValueError("dt_s is needed to follow the ESS state of charge")
    return expand(solve_storage(model, x, track, p, on, dt_s, tol_v, max_iter, t_s, e0_j,
                                cache, periodic, compiled=solver.compiled), full, keep)
