"""A stack of steps without a state of charge between them, by either path: the
compiled per-step kernel (:mod:`essize.network.kernel`) or the batched NumPy iteration
(:func:`essize.network.newton.newton_steps`), chosen by the caller (``compiled``, from
:class:`essize.network.solver.Solver`), never by a global.

:func:`solve_chunk` solves a stack from given starts; :func:`two_pass` with the warm starts
of every other step (:func:`warm_plan`); :func:`solve_compact` with as many train nodes
as the stack has trains in service at once; :func:`solve_plain_compiled` every step of a
run without storage in one compiled call. :func:`solve_chunk_compiled` hands the kernel
its arrays (:func:`kernel_model`, the floating levels :func:`step_levels`).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from essize.network import kernel
from essize.network.laws import CHOPPER_S, KINK_V, section_conductance
from essize.network.model import MIN_SPACING_M, NetworkModel
from essize.network.newton import (
    LOCAL_V,
    MAX_STEP_V,
    REGULARISE_S,
    TOL_A,
    cold_start,
    floating,
    floating_each,
    newton_steps,
    not_converged,
)
from essize.network.result import TRAIN_FIELDS, NetworkResult, masked

CHUNK_STEPS = 4096
WARM_START_MIN_STEPS = 32  # below this many steps, no further halving for warm starts


def solve_chunk(model: NetworkModel, x: np.ndarray, track: np.ndarray, p: np.ndarray,
                tol_v: float, max_iter: int, offset: int | np.ndarray, t_s: np.ndarray | None,
                caps: np.ndarray | None, *, compiled: bool, dense: bool = False,
                v0: np.ndarray | None = None, clip: bool = False) -> NetworkResult:
    """Newton-Raphson on a stack of steps (:func:`essize.network.newton.newton_steps`, its
    arguments): ``compiled``, by the per-step kernel (:func:`solve_chunk_compiled`, the
    same iteration, the same results to rounding), unless ``dense`` (the dense baseline,
    NumPy only)."""
    if compiled and not dense:
        return solve_chunk_compiled(model, x, track, p, tol_v, max_iter, offset, t_s, caps,
                                    v0, clip)
    return newton_steps(model, x, track, p, tol_v, max_iter, offset, t_s, caps, dense, v0,
                        clip)


def solve_compact(model: NetworkModel, x: np.ndarray, track: np.ndarray, p: np.ndarray,
                  on: np.ndarray, tol_v: float, max_iter: int, offset: int | np.ndarray,
                  t_s: np.ndarray | None, caps: np.ndarray | None = None,
                  v0: np.ndarray | None = None, plan: bool = False, *,
                  compiled: bool) -> NetworkResult:
    """Solve a chunk with only as many train nodes as the chunk has trains in service at
    once: each step's trains in service come first, the rest are dropped (they draw
    nothing); results are put back in the trains' own columns (NaN voltage, zero power
    for trains out of service). ``caps``: every ESS's charge and discharge caps (ESS, 2)
    [W], the same at every step (default their ratings); ``v0``: node voltages to start
    from (steps, nodes) [V] (NaN for a train out of service). Without either, the warm
    starts of :func:`two_pass`; with storage (``caps``), cold or from ``v0``."""
    n_steps, n_tr = x.shape
    width = int(on.sum(axis=1).max()) if n_tr else 0
    if compiled and (v0 is None or width == n_tr):
        # the kernel takes each step's trains in service itself (``width``)
        steps = np.asarray(offset) if np.ndim(offset) else offset + np.arange(n_steps)
        stacked = None if caps is None else np.broadcast_to(caps, (n_steps, *caps.shape))
        use_plan = (caps is None and v0 is None) or (plan and v0 is None)
        return solve_chunk_compiled(
            model, x, track, p, tol_v, max_iter, steps, t_s, stacked,
            None if v0 is None else np.where(np.isfinite(v0), v0,
                                             0.98 * float(np.min(model.u0_v))),
            False, plan=warm_plan(n_steps) if use_plan else None,
            width=np.full(n_steps, width, dtype=np.int64))

    def run(x: np.ndarray, track: np.ndarray, p: np.ndarray,
            start: np.ndarray | None) -> NetworkResult:
        if start is None and caps is None:
            return two_pass(model, x, track, p, tol_v, max_iter, offset, t_s, compiled=compiled)
        stacked = None if caps is None else np.broadcast_to(caps, (n_steps, *caps.shape))
        if plan and start is None and compiled:   # the warm starts of two_pass
            steps = np.asarray(offset) if np.ndim(offset) else offset + np.arange(n_steps)
            return solve_chunk_compiled(model, x, track, p, tol_v, max_iter, steps, t_s,
                                        stacked, None, False, plan=warm_plan(n_steps))
        if start is not None:
            start = np.where(np.isfinite(start), start, 0.98 * float(np.min(model.u0_v)))
        return solve_chunk(model, x, track, p, tol_v, max_iter, offset, t_s, stacked,
                           compiled=compiled, v0=start)

    if width == n_tr:
        return masked(run(x, track, p, v0), on)
    order = np.argsort(~on, axis=1, kind="stable")[:, :width]
    x, track, p = (np.take_along_axis(a, order, axis=1) for a in (x, track, p))
    if v0 is not None:
        n_b = model.n_bond
        v0 = np.concatenate([v0[:, :n_b], np.take_along_axis(v0[:, n_b:], order, axis=1)],
                            axis=1)
    res = run(x, track, p, v0)
    fields = {f: getattr(res, f) for f in NetworkResult.__dataclass_fields__}
    rows = np.arange(n_steps)[:, None]
    for f in TRAIN_FIELDS:
        full = np.full((n_steps, n_tr), np.nan if f == "v_train_v" else 0.0)
        full[rows, order] = fields[f]
        fields[f] = full
    fields["v_train_v"] = np.where(on, fields["v_train_v"], np.nan)
    return NetworkResult(**fields)


def solve_plain_compiled(model: NetworkModel, x: np.ndarray, track: np.ndarray,
                         p: np.ndarray, on: np.ndarray, tol_v: float, max_iter: int,
                         t_s: np.ndarray | None) -> NetworkResult:
    """Every step of a run without storage in one call of the kernel: the chunks of
    ``CHUNK_STEPS`` of :func:`essize.network.solver.solve`, each with its own number of
    train nodes (the most trains in service at once in it, :func:`solve_compact`) and the
    warm starts of :func:`two_pass` within it (:func:`warm_plan`), the same iteration step
    by step."""
    n_steps, n_tr = x.shape
    counts = on.sum(axis=1)
    width = np.zeros(n_steps, dtype=np.int64)
    orders, srcs = [], []
    for s in range(0, n_steps, CHUNK_STEPS):
        e = min(s + CHUNK_STEPS, n_steps)
        width[s:e] = counts[s:e].max() if n_tr else 0
        order, src = warm_plan(e - s)
        orders.append(order + s)
        srcs.append(np.where(src >= 0, src + s, -1))
    plan = ((np.concatenate(orders), np.concatenate(srcs)) if orders
            else (np.zeros(0, dtype=np.int64), np.zeros((0, 2), dtype=np.int64)))
    return solve_chunk_compiled(model, x, track, p, tol_v, max_iter, 0, t_s, None, None,
                                False, plan=plan, width=width)


def two_pass(model: NetworkModel, x: np.ndarray, track: np.ndarray, p: np.ndarray,
             tol_v: float, max_iter: int, offset: int | np.ndarray,
             t_s: np.ndarray | None, *, compiled: bool) -> NetworkResult:
    """Solve every other step, then the steps in between starting from the mean of their
    neighbours' solutions (consecutive steps differ little, so these converge in fewer
    iterations); the every-other steps are solved the same way, recursively. Compiled:
    the same order and starts in one call (:func:`warm_plan`)."""
    n_steps = len(x)
    steps = np.asarray(offset) if np.ndim(offset) else offset + np.arange(n_steps)
    if compiled:
        return solve_chunk_compiled(model, x, track, p, tol_v, max_iter, steps, t_s, None,
                                    None, False, plan=warm_plan(n_steps))
    if n_steps < WARM_START_MIN_STEPS:
        return newton_steps(model, x, track, p, tol_v, max_iter, steps, t_s, None)
    ev, od = slice(0, None, 2), slice(1, None, 2)
    # the even steps the same way, recursively (every 4th first, then every 2nd, ...)
    first = two_pass(model, x[ev], track[ev], p[ev], tol_v, max_iter, steps[ev], t_s,
                     compiled=False)
    v_even = first.v_nodes
    n_odd = len(range(1, n_steps, 2))
    nxt = np.minimum(np.arange(n_odd) + 1, len(v_even) - 1)
    v0 = 0.5 * (v_even[:n_odd] + v_even[nxt])
    v0 = np.where(np.isfinite(v0), v0, 0.98 * float(np.min(model.u0_v)))
    second = newton_steps(model, x[od], track[od], p[od], tol_v, max_iter, steps[od], t_s,
                          None, v0=v0)
    fields = {}
    for f in NetworkResult.__dataclass_fields__:
        a, b = getattr(first, f), getattr(second, f)
        out = np.empty((n_steps, *a.shape[1:]), dtype=a.dtype)
        out[ev], out[od] = a, b
        fields[f] = out
    return NetworkResult(**fields)


@lru_cache(maxsize=16)
def warm_plan(n_steps: int) -> tuple[np.ndarray, np.ndarray]:
    """The order in which :func:`two_pass` solves a stack's steps and the two steps
    whose mean each starts from (-1, -1: cold), for the kernel to follow in one call
    (kept per length, read-only)."""
    if n_steps < WARM_START_MIN_STEPS:
        order, src = np.arange(n_steps), np.full((n_steps, 2), -1, dtype=np.int64)
        order.flags.writeable = src.flags.writeable = False
        return order, src
    even = np.arange(0, n_steps, 2)
    order_e, src_e = warm_plan(len(even))
    odd = np.arange(1, n_steps, 2)
    nxt = np.minimum(np.arange(len(odd)) + 1, len(even) - 1)
    src = np.full((n_steps, 2), -1, dtype=np.int64)
    src[even] = np.where(src_e >= 0, even[np.maximum(src_e, 0)], -1)
    src[odd, 0] = even[:len(odd)]
    src[odd, 1] = even[nxt]
    order = np.concatenate([even[order_e], odd])
    order.flags.writeable = src.flags.writeable = False
    return order, src


def kernel_model(model: NetworkModel) -> tuple:
    """The model's arrays and constants as the kernel takes them (:mod:`essize.network.kernel`),
    computed once per model (kept on it: a frozen model's arrays are not changed)."""
    known = model.__dict__.get("_kernel_args")
    if known is not None:
        return known
    bond_x = model.bond_x_m
    order_b = np.argsort(bond_x, kind="stable")
    ess = model.ess
    empty = np.zeros(0)
    e_ch, e_dis, e_droop = ((empty,) * 3 if ess is None
                            else (ess.v_ch.astype(float), ess.v_dis.astype(float),
                                  ess.droop_ohm.astype(float)))
    consts = np.array([KINK_V, REGULARISE_S, LOCAL_V, TOL_A, CHOPPER_S, MAX_STEP_V,
                       MIN_SPACING_M, section_conductance(MIN_SPACING_M, model.r_track_ohm_per_m,
                                                          MIN_SPACING_M)])

    def f(a: np.ndarray, dtype: type = float) -> np.ndarray:
        return np.require(np.array(a, dtype=dtype), dtype, ["C", "W"])

    args = (f(bond_x[order_b], dtype=float), f(order_b, dtype=np.int64),
            int(np.flatnonzero(order_b == 0)[0]), len(model.x_m), model.n_ess,
            f(model.u0_v, dtype=float), f(model.r_ohm, dtype=float),
            f(model.inv_on_v, dtype=float), f(model.inv_max_w, dtype=float),
            f(model.inv_droop_ohm, dtype=float), f(e_ch), f(e_dis), f(e_droop),
            float(model.r_track_ohm_per_m), float(model.u_regen_max_v),
            float(model.u_full_v), float(model.u_zero_v), consts,
            f(model.r_loss_ohm, dtype=float), f(model.inv_eta, dtype=float))
    object.__setattr__(model, "_kernel_args", args)
    return args


def step_levels(model: NetworkModel, p: np.ndarray, caps: np.ndarray | None,
                followed: bool) -> np.ndarray:
    """The floating levels of the steps as :func:`essize.network.kernel.solve_steps` takes
    them (T, 4) [V], NaN where a step does not float
    (:func:`~essize.network.newton.floating`): with the caps ``caps`` of every step;
    ``followed`` (each step's caps found in the kernel): with one ESS by caps pattern,
    2 (charging open) + (discharging open); with several, in column 0 the level with every
    ESS closed (the kernel checks each ESS's current there under the caps it gives the
    step)."""
    n_steps, n_e = len(p), model.n_ess
    lev = np.full((n_steps, 4), np.nan)
    if not followed:
        floats, level = floating(model, p, caps)
        lev[floats] = level[:, None]
    elif n_e == 1:
        p_max = model.ess.p_max_w
        patterns = [np.stack([p_max * a, p_max * b], axis=-1)
                    for a, b in ((0.0, 0.0), (0.0, 1.0), (1.0, 0.0), (1.0, 1.0))]
        for k, (floats, level) in enumerate(floating_each(model, p, patterns)):
            lev[floats, k] = level
    else:
        floats, level = floating(model, p, np.zeros((n_steps, n_e, 2)))
        lev[floats, 0] = level
    return lev


def solve_chunk_compiled(model: NetworkModel, x: np.ndarray, track: np.ndarray,
                         p: np.ndarray, tol_v: float, max_iter: int, offset: int | np.ndarray,
                         t_s: np.ndarray | None, caps: np.ndarray | None,
                         v0: np.ndarray | None, clip: bool,
                         plan: tuple[np.ndarray, np.ndarray] | None = None,
                         seq: tuple | None = None, width: np.ndarray | None = None,
                         lev: np.ndarray | None = None) -> NetworkResult:
    """:func:`~essize.network.newton.newton_steps` by the compiled per-step kernel
    (:func:`essize.network.kernel.solve_steps`): the same iteration step by step, the same
    results to rounding. ``plan``: the order of the steps and each one's two source steps
    whose mean it starts from (-1: cold), the warm starts of :func:`two_pass` in one call
    (``v0`` then unused). ``seq``: every ESS followed step by step
    (:func:`essize.network.storage.solve_storage_seq`), as (dt_s, e0_j (n_ess,), laps,
    info, lap_tol_j (n_ess,)): ``laps`` above 1, the window again from where it ended
    (only the steps whose caps differ solved again) until a lap ends where it began (each
    ESS to its ``lap_tol_j``), ``info`` (n_ess + 1,) None or filled with each ESS's energy
    at the end [J] and the number of steps solved again. ``width``: each step's number of
    train nodes, its trains in service first (:func:`solve_compact`; the results in the
    trains' own columns, NaN voltage out of service; ``v0`` then in that order); default
    every train, in column order. ``lev``: the floating levels of the steps (T, 4) [V] if
    known (:func:`step_levels`)."""
    n_steps, n_tr = x.shape
    n_b = model.n_bond
    n_e = model.n_ess
    xb, order_b, rank0, n_s, n_e, *rest, consts, r_loss, inv_eta = kernel_model(model)
    if lev is None:
        lev = step_levels(model, p, caps, seq is not None)
    mask = width is not None
    if width is None:
        width = np.full(n_steps, n_tr, dtype=np.int64)
    n = n_b + (int(width.max()) if n_steps else 0)
    if plan is not None:
        order, src = plan
        v = np.empty((n_steps, n))
        warm = src[:, 0] >= 0
    else:
        order, src = np.arange(n_steps), np.full((n_steps, 2), -1, dtype=np.int64)
        v = (np.empty((n_steps, n)) if v0 is None
             else np.array(v0, dtype=float, order="C", copy=True))
        warm = np.full(n_steps, v0 is not None)
    if caps is None:
        caps_k = np.zeros((n_steps, n_e, 2))
        if n_e:
            caps_k[:] = model.ess.p_max_w[None, :, None]
    elif seq is not None:   # the caller's array: each step's caps written there
        caps_k = caps
    else:
        caps_k = np.array(np.broadcast_to(caps, (n_steps, n_e, 2)), dtype=float, order="C")
    iterations = np.zeros(n_steps, dtype=np.int64)
    status = np.zeros(n_steps, dtype=np.int64)
    losses = np.empty(n_steps)
    e_out = np.zeros((n_steps, max(n_e, 1)))
    seq_k = np.zeros(4)
    ess_q = np.zeros((max(n_e, 1), 9))
    if seq is not None:
        ess, (dt_s, e0, laps, info, lap_tol) = model.ess, seq
        seq_k[:3] = (1.0, dt_s, laps)
        # per ESS (the kernel's columns QP .. QEND)
        ess_q[:, :8] = np.stack([ess.p_max_w, ess.e_min_j, ess.e_max_j, ess.eta_c,
                                 ess.eta_d, 1e-9 * ess.e_max_j, e0, lap_tol], axis=1)
        # every step cold, as the stacked solver's stacks: a start from the step before
        # can land a step whose solution is not unique (a chopper at its limit) elsewhere
        src = np.full((n_steps, 2), -1, dtype=np.int64)
        warm = np.zeros(n_steps, dtype=bool)
    cold = cold_start(model, 1, n)[0]
    out_tr = np.empty((4, n_steps, n_tr))
    out_s = np.empty((4, n_steps, n_s))
    out_e = np.empty((2, n_steps, n_e))
    out_b = np.empty((n_steps, n_b - n_s - n_e))
    # writeable C arrays throughout: numba compiles a variant per layout and read-only flag
    p = np.require(p, float, ["C", "W"])
    kernel.solve_steps(np.require(x, float, ["C", "W"]),
                       np.require(track, np.int64, ["C", "W"]), p,
                       np.require(width, np.int64, ["C", "W"]), v,
                       np.require(order, np.int64, ["C", "W"]),
                       np.require(src, np.int64, ["C", "W"]),
                       np.require(warm, np.bool_, ["C", "W"]), lev, caps_k, bool(clip),
                       cold, xb, order_b, rank0, n_s, n_e, *rest, consts, float(tol_v),
                       int(max_iter), iterations, status, losses, seq_k, ess_q, e_out, r_loss,
                       inv_eta, mask, out_tr, out_s, out_e, out_b)
    failed = np.flatnonzero(status != 0)
    if len(failed):
        rank = np.empty(n_steps, dtype=int)
        rank[order] = np.arange(n_steps)
        row = int(failed[np.argmin(rank[failed])])     # the first one solved
        not_converged(offset, row, t_s, max_iter)
    if seq is not None and info is not None:
        info[:n_e] = ess_q[:, 8]    # the energies at the end [J]
        info[n_e] = seq_k[3]        # the steps solved again
    e_ess = e_out if seq is not None else np.zeros((n_steps, n_e))
    return NetworkResult(out_tr[0], out_s[0], out_s[1], out_s[2], p, out_tr[1], out_tr[2],
                         out_tr[3], losses, iterations, out_e[0], out_e[1], e_ess, out_b,
                         out_s[3])
