"""Storage couples the steps through its state of charge: the rules by which each ESS's
availability follows its stored energy, and the routes that solve a run by them.

A step's solution depends only on its trains and on each ESS's power caps, not on the
stored energy itself. The caps follow from the energy at the step's start: each side open
at its rating while there is room (energy) beyond a slack, a step that would overfill
(overdraw) solved again with the powers cut to the room left
(:mod:`essize.network.laws`: ``open_caps``, ``stored_step``, ``cut_caps``). Routes:

- :func:`solve_with_storage` (any number of ESS, either path): stacks of steps with the
  availability of the stack's start, the steps' solutions kept by availability in a
  :class:`StepCache` that the passes for a cyclic state of charge share;
- :func:`solve_storage_seq` (compiled): every ESS followed step by step in one call, a
  periodic window by laps round it;
- :func:`solve_storage_one` (one ESS, compiled, a periodic window): the window solved once,
  then the state of charge walked through the known solutions (:func:`soc_walk`, compiled)
  and its cyclic start found by bisection on the walk (:func:`periodic_start`);
- :func:`solve_storage` picks among them (docs/network-model.md, "States and solver").
"""

from __future__ import annotations

import numpy as np

from essize.network.jit import jit
from essize.network.laws import (
    cut_caps,
    ess_current,
    open_caps,
    outside_window,
    sides_open,
    stored_step,
)
from essize.network.model import IDLE_TRACK, EssModel, NetworkModel
from essize.network.newton import TOL_A
from essize.network.result import NetworkResult, join, masked, slice_steps, with_stored
from essize.network.stacks import CHUNK_STEPS, solve_chunk, solve_chunk_compiled, solve_compact

STORAGE_WINDOW = 256  # steps solved together while no state of charge saturates
STORAGE_FILL_STEPS = 1024  # steps of one availability solved together (StepCache)
PERIODIC_TOL = 1e-6   # of the capacity: a state of charge this close is periodic
STORAGE_ROUNDS = 20   # rounds of solving the steps a state-of-charge walk asks for
STORAGE_LAPS = 6      # laps round a periodic window solved step by step (solve_storage_one)


def solve_storage(model: NetworkModel, x: np.ndarray, track: np.ndarray, p: np.ndarray,
                  on: np.ndarray, dt_s: float, tol_v: float, max_iter: int,
                  t_s: np.ndarray | None, e0_j: np.ndarray | None, cache: StepCache | None,
                  periodic: bool, *, compiled: bool) -> NetworkResult:
    """A run with storage (positions ``x`` [m], tracks with ``IDLE_TRACK`` for trains out of
    service ``on`` False, demands ``p`` [W]; the arguments of
    :func:`essize.network.solver.solve`) by the route that fits: compiled, with one ESS a
    run solved once step by step (:func:`solve_storage_seq`) or a window whose passes share
    ``cache`` (:func:`solve_storage_one`), with several step by step (a periodic window up
    to ``STORAGE_LAPS`` laps round it, whose last lap
    :func:`essize.network.fleet.simulate_fleet` checks and, where it has not closed,
    follows by its passes); otherwise, and where the walk does not settle, the stacks of
    :func:`solve_with_storage`."""
    if model.n_ess == 1 and compiled:
        if (cache is None or (not periodic and cache.known is None)
                or len(x) != cache.period):
            # a run solved once (a day, a window repeated): step by step
            res = solve_storage_seq(model, x, track, p, dt_s, tol_v, max_iter, t_s, e0_j)
            if cache is not None:
                cache.solved_steps += len(x)
            return res
        res = solve_storage_one(model, x, track, p, dt_s, tol_v, max_iter, t_s, e0_j,
                                cache, periodic)
        if res is not None:
            return res
    elif compiled:
        info = np.zeros(model.n_ess + 1)
        res = solve_storage_seq(model, x, track, p, dt_s, tol_v, max_iter, t_s, e0_j,
                                laps=STORAGE_LAPS if periodic else 1, info=info)
        if cache is not None:
            cache.solved_steps += len(x) + int(info[-1])
        return res
    cache = cache or StepCache(len(x))
    res = solve_with_storage(model, x, track, p, dt_s, tol_v, max_iter, t_s, e0_j, cache,
                             compiled=compiled)
    return masked(res, on)


def stored_after(ess: EssModel, e_j: np.ndarray, p_ess_w: np.ndarray, dt_s: float
                 ) -> np.ndarray:
    """Stored energy after each step [J] from ``e_j`` [J] and the ESS powers (steps, ESS)
    [W] (> 0 charging): :func:`~essize.network.laws.stored_step` summed."""
    return e_j + np.cumsum(stored_step(p_ess_w, ess.eta_c, ess.eta_d, dt_s), axis=0)


class StepCache:
    """Solutions of the steps of one window with storage, by step and storage
    availability.

    A step's solution depends only on its trains (positions, tracks, powers) and on each
    ESS's power caps, not on the stored energy itself
    (:func:`essize.network.newton.device_currents`). The
    availabilities of the stacks (each ESS side open at its rating, or closed) are
    patterns; each is solved once for every step it is asked for, in blocks of
    ``STORAGE_FILL_STEPS`` (a steady-state window is one block: ``period`` steps; in a
    window repeated, step k and k + period are the same), in one batch as the network
    without storage is (:func:`~essize.network.stacks.solve_compact`), and the stacks of
    every pass take their
    rows from there. Opening or closing a side changes nothing where it is idle: a
    pattern's step whose solution under a pattern solved already has the same ESS
    currents under both (within ``TOL_A``, the solver's own balance test; the solution is
    unique) is taken from there, so a pattern after the first costs only the steps where
    it differs. A saturating step's cut caps are kept by their exact value (:meth:`step`).
    """

    def __init__(self, period: int) -> None:
        self.period = max(int(period), 1)
        # pattern -> (every field for every step of the period, which steps are solved)
        self._stacks: dict[bytes, tuple[dict[str, np.ndarray], np.ndarray]] = {}
        self._steps: dict[tuple[int, bytes], NetworkResult] = {}
        self.solved_steps = 0     # steps the solver was asked for (statistics)
        self.borrowed_steps = 0   # steps taken from another pattern's solution
        # one ESS (solve_storage_one): the steps' solutions by caps pattern
        # (their stored energy, ESS voltage, cut caps and the batches that solved them)
        self.known: dict | None = None

    def stack(self, model: NetworkModel, x: np.ndarray, track: np.ndarray, p: np.ndarray,
              tol_v: float, max_iter: int, t_s: np.ndarray | None, k: int, end: int,
              caps: np.ndarray, *, compiled: bool) -> NetworkResult:
        """Steps k..end-1 with the caps ``caps`` (ESS, 2) [W] at every step."""
        base = np.arange(k, end) % self.period
        key = caps.tobytes()
        entry = self._stacks.get(key)
        if entry is None or not entry[1][base].all():
            blocks = np.unique(base // STORAGE_FILL_STEPS)
            rows = np.concatenate([np.arange(b * STORAGE_FILL_STEPS,
                                             min((b + 1) * STORAGE_FILL_STEPS, self.period))
                                   for b in blocks])
            entry = self._fill(model, x, track, p, tol_v, max_iter, t_s, caps, rows,
                               compiled=compiled)
        return NetworkResult(**{f: a[base] for f, a in entry[0].items()})

    def _fill(self, model: NetworkModel, x: np.ndarray, track: np.ndarray, p: np.ndarray,
              tol_v: float, max_iter: int, t_s: np.ndarray | None, caps: np.ndarray,
              rows: np.ndarray, *, compiled: bool) -> tuple[dict[str, np.ndarray], np.ndarray]:
        """Steps ``rows`` of the window with the caps ``caps``: taken from a pattern solved
        there already where its solution holds for these caps too, the rest solved."""
        ess = model.ess
        key = caps.tobytes()
        entry = self._stacks.get(key)
        todo = rows if entry is None else rows[~entry[1][rows]]
        takes: list[tuple[np.ndarray, dict[str, np.ndarray]]] = []
        warm: dict[str, np.ndarray] | None = None      # a solution at every step to solve
        for other, (known, done) in self._stacks.items():
            if other == key or not len(todo):
                continue
            have = todo[done[todo]]
            ve = known["v_ess_v"][have]
            old = np.frombuffer(other, dtype=caps.dtype).reshape(caps.shape)

            def current(c: np.ndarray, ve: np.ndarray = ve) -> np.ndarray:
                return ess_current(ve, c[:, 0], c[:, 1], ess.v_ch, ess.v_dis, ess.droop_ohm)
            same = np.all(np.abs(current(caps) - current(old)) <= TOL_A, axis=1)
            if len(have) == len(todo) and warm is None:
                warm = known
            if same.any():
                takes.append((have[same], known))
                todo = np.setdiff1d(todo, have[same], assume_unique=True)
                self.borrowed_steps += int(same.sum())
        res = None
        if len(todo):
            # a pattern's steps start from the solution of another where there is one (the
            # Newton iteration is then local from the first step), else cold
            start = None if warm is None else NetworkResult(
                **{f: a[todo] for f, a in warm.items()}).v_nodes
            on = track[todo] != IDLE_TRACK
            parts = [solve_compact(model, x[todo[s:s + CHUNK_STEPS]],
                                   track[todo[s:s + CHUNK_STEPS]],
                                   p[todo[s:s + CHUNK_STEPS]], on[s:s + CHUNK_STEPS],
                                   tol_v, max_iter, todo[s:s + CHUNK_STEPS], t_s, caps,
                                   None if start is None else start[s:s + CHUNK_STEPS],
                                   compiled=compiled)
                     for s in range(0, len(todo), CHUNK_STEPS)]
            res = join(parts)
            self.solved_steps += len(todo)
        if entry is None:
            like = res if res is not None else NetworkResult(**takes[0][1])
            entry = ({f: np.zeros((self.period, *getattr(like, f).shape[1:]),
                                  dtype=getattr(like, f).dtype)
                      for f in NetworkResult.__dataclass_fields__},
                     np.zeros(self.period, dtype=bool))
            self._stacks[key] = entry
        fields, done = entry
        for taken, known in takes:
            for f, a in fields.items():
                a[taken] = known[f][taken]
            done[taken] = True
        if res is not None:
            for f, a in fields.items():
                a[todo] = getattr(res, f)
            done[todo] = True
        return entry

    def step(self, model: NetworkModel, x: np.ndarray, track: np.ndarray, p: np.ndarray,
             tol_v: float, max_iter: int, t_s: np.ndarray | None, k: int,
             caps: np.ndarray, v0: np.ndarray | None = None, *,
             compiled: bool) -> NetworkResult:
        """Step k alone with the caps ``caps`` (ESS, 2) [W], from the node voltages
        ``v0`` (1, nodes) [V] (its solution with the stack's caps: close to this one)."""
        key = (k % self.period, caps.tobytes())
        res = self._steps.get(key)
        if res is None:
            if v0 is not None:   # a train out of service has no voltage (NaN)
                v0 = np.where(np.isfinite(v0), v0, 0.98 * float(np.min(model.u0_v)))
            # one step alone: the compiled kernel, else the dense solve, which costs less
            # per iteration than the chain elimination's set-up (the same Newton
            # iteration, the same solutions to rounding)
            res = self._steps[key] = solve_chunk(model, x[k:k + 1], track[k:k + 1],
                                                 p[k:k + 1], tol_v, max_iter, k, t_s,
                                                 caps[None], compiled=compiled,
                                                 dense=not compiled, v0=v0)
            self.solved_steps += 1
        return res


def solve_with_storage(model: NetworkModel, x: np.ndarray, track: np.ndarray,
                       p: np.ndarray, dt_s: float, tol_v: float, max_iter: int,
                       t_s: np.ndarray | None, e0_j: np.ndarray | None,
                       cache: StepCache, *, compiled: bool) -> NetworkResult:
    """Steps solved in stacks of ``STORAGE_WINDOW`` with each ESS's availability as at
    the stack's start (see :func:`essize.network.solver.solve`): where a state of charge
    would leave its window, the steps before are kept, the step that saturates is solved
    again with the ESS's power cut to what fits, and the next stack starts after it; every
    step's solution is taken from ``cache`` where it was solved already with the same
    availability."""
    ess = model.ess
    e = ess.e0_j.copy() if e0_j is None else np.asarray(e0_j, dtype=float).copy()
    slack = 1e-9 * ess.e_max_j
    parts: list[NetworkResult] = []
    k, n_steps = 0, len(x)
    while k < n_steps:
        end = min(k + STORAGE_WINDOW, n_steps)
        caps = np.stack(open_caps(e, ess.p_max_w, ess.e_min_j, ess.e_max_j, slack), axis=-1)
        res = cache.stack(model, x, track, p, tol_v, max_iter, t_s, k, end, caps,
                          compiled=compiled)
        after = stored_after(ess, e, res.p_ess_w, dt_s)
        bad = np.flatnonzero(outside_window(after, ess.e_min_j, ess.e_max_j, slack)
                             .any(axis=1))
        # a storage that started the stack full (or empty) has its charging (discharging)
        # closed for the whole stack: once it has left that bound, the rest of the stack
        # is solved again with it open
        closed_c, closed_d = caps[:, 0] == 0.0, caps[:, 1] == 0.0
        can_c, can_d = sides_open(after, ess.e_min_j, ess.e_max_j, slack)
        reopen = np.flatnonzero(((closed_c & can_c) | (closed_d & can_d)).any(axis=1))
        if len(reopen) and (not len(bad) or reopen[0] < bad[0]):
            j = int(reopen[0]) + 1
            parts.append(with_stored(slice_steps(res, 0, j), np.vstack([e, after[:j - 1]])))
            e = after[j - 1]
            k += j
            continue
        j = int(bad[0]) if len(bad) else end - k
        if j:
            parts.append(with_stored(slice_steps(res, 0, j), np.vstack([e, after[:j - 1]])))
            e = after[j - 1]
        if not len(bad):
            k = end
            continue
        # the saturating step again, its power cut to what fits in the window
        cap1 = np.stack(cut_caps(e, ess.p_max_w, ess.e_min_j, ess.e_max_j, ess.eta_c,
                                 ess.eta_d, dt_s), axis=-1)
        one = cache.step(model, x, track, p, tol_v, max_iter, t_s, k + j, cap1,
                         v0=res.v_nodes[j:j + 1], compiled=compiled)
        parts.append(with_stored(one, e[None]))
        e = np.clip(stored_after(ess, e, one.p_ess_w, dt_s)[-1], ess.e_min_j, ess.e_max_j)
        k += j + 1
    return join(parts)


def solve_storage_one(model: NetworkModel, x: np.ndarray, track: np.ndarray,
                      p: np.ndarray, dt_s: float, tol_v: float, max_iter: int,
                      t_s: np.ndarray | None, e0_j: np.ndarray | None, cache: StepCache,
                      periodic: bool) -> NetworkResult | None:
    """A window with one ESS, as :func:`solve_with_storage` keeps it, from few solves
    (compiled): the window is first solved step by step from ``e0_j`` (:func:`solve_storage_seq`,
    one compiled call, each step once with the caps its stored energy gives; periodic:
    up to ``STORAGE_LAPS`` laps round the window, each from where the one before ended,
    a step solved again only where its caps differ from the lap before's and its ESS
    current with them too, a lap that touched neither bound followed by one started
    past the room to the bound it drifts to; done where a lap ends where it began, to
    1e-9 of the capacity). Those solutions are kept by caps pattern (each side open or
    closed, or cut to the room left) in ``cache``. The state of charge is then walked
    through the window
    (:func:`soc_walk`), and only the steps where the walk meets caps
    whose solution is not known (nor equal to a known one: the same ESS current under
    both caps) are solved, the walk repeated with their energies until it asks for no
    new step. A step's solution depends on the caps only, not on the stored energy
    (:class:`StepCache`), so this is the same run. ``periodic``: start from the energy e0
    the window ends with (bisection on the walk, whose end rises with e0 at a slope of at
    most 1, :func:`periodic_start`), exact where the walk is: the
    storage's own solutions of every step it needs are solved (and the result checked by
    :func:`essize.network.fleet.simulate_fleet`). None where the walk does not settle (then
    the general path)."""
    ess = model.ess
    n = len(x)
    p_max = float(ess.p_max_w[0])
    scal = (p_max, float(ess.e_min_j[0]), float(ess.e_max_j[0]), float(ess.eta_c[0]),
            float(ess.eta_d[0]), float(dt_s), float(1e-9 * ess.e_max_j[0]),
            float(ess.v_ch[0]), float(ess.v_dis[0]), float(ess.droop_ohm[0]), TOL_A)
    e0 = float(ess.e0_j[0] if e0_j is None else np.asarray(e0_j, dtype=float).reshape(-1)[0])
    on = track != IDLE_TRACK
    known = cache.known
    if known is None:
        # by pattern 2 (charging open) + (discharging open), and 4 (cut to the room left)
        known = cache.known = {"mask": np.zeros((n, 5), dtype=bool), "de": np.zeros((n, 5)),
                               "ve": np.zeros((n, 5)), "cut": np.zeros((n, 2)), "batches": []}
        # periodic: twice round the window, the second lap from where the first ended
        # (only the steps whose caps differ solved again): where the storage forgets its
        # start (it fills or empties), the second lap ends where it began
        info = np.zeros(2)
        res, caps = solve_storage_seq(model, x, track, p, dt_s, tol_v, max_iter, t_s,
                                      np.array([e0]), caps_out=True,
                                      laps=STORAGE_LAPS if periodic else 1, info=info)
        cache.solved_steps += n + int(info[1])
        e = res.e_ess_j[:, 0]
        if periodic and abs(info[0] - e[0]) <= 1e-3 * PERIODIC_TOL * scal[2]:
            cache.known = None     # a later pass (another start) solves the window again
            return res
        slack = scal[6]
        pat_c, pat_d = open_caps(e, p_max, scal[1], scal[2], slack)
        cut = (caps[:, 0] != pat_c) | (caps[:, 1] != pat_d)
        slot = np.where(cut, 4, 2 * (pat_c > 0) + (pat_d > 0))
        _keep_solutions(known, ess, dt_s, np.arange(n), slot, caps, res)
    caps = np.empty((n, 2))
    kind = np.empty(n, dtype=np.int64)
    src = np.empty(n, dtype=np.int64)
    e_s = np.empty(n)
    need = np.empty(n, dtype=bool)
    args = (known["mask"], known["de"], known["ve"], known["cut"], *scal)
    for _ in range(STORAGE_ROUNDS):
        if periodic:
            e0 = float(periodic_start(*args, 1e-3 * PERIODIC_TOL * scal[2], 200))
        soc_walk(e0, *args, caps, kind, src, e_s, need)
        rows = np.flatnonzero(need)
        if not len(rows):
            break
        # from a solution of the step known already (the Newton iteration then local)
        v0 = _known_nodes(known, rows)
        v0 = np.where(np.isfinite(v0), v0, 0.98 * float(np.min(model.u0_v)))
        solved = masked(solve_chunk(model, x[rows], track[rows], p[rows], tol_v, max_iter,
                                    rows, t_s, caps[rows][:, None, :], compiled=True, v0=v0),
                        on[rows])
        cache.solved_steps += len(rows)
        _keep_solutions(known, ess, dt_s, rows, kind[rows], caps[rows], solved)
    else:
        return None
    # every step's result from the batch that solved the slot it takes (the last, for a cut)
    batches = known["batches"]
    out = {f: getattr(batches[0][2], f).copy() for f in NetworkResult.__dataclass_fields__}
    for rows, slot, res in batches[1:]:
        take = src[rows] == slot
        if take.any():
            for f, a in out.items():
                a[rows[take]] = getattr(res, f)[take]
    cache.borrowed_steps += int((src != kind).sum())
    out["e_ess_j"] = e_s[:, None].copy()
    return NetworkResult(**out)


def _known_nodes(known: dict, rows: np.ndarray) -> np.ndarray:
    """Node voltages (rows, nodes) [V] of a solution known at each of the steps ``rows``
    (the last batch's that solved the step)."""
    v0 = np.full((len(rows), known["batches"][0][2].v_nodes.shape[1]), np.nan)
    where = np.full(known["mask"].shape[0], -1)
    where[rows] = np.arange(len(rows))
    for b_rows, _slot, res in known["batches"]:
        at = where[b_rows]
        hit = at >= 0
        if hit.any():
            v0[at[hit]] = res.v_nodes[hit]
    return v0


def _keep_solutions(known: dict, ess: EssModel, dt_s: float, rows: np.ndarray,
                    slot: np.ndarray, caps: np.ndarray, res: NetworkResult) -> None:
    """Keep the solutions ``res`` of steps ``rows`` in their slots of ``known`` (caps
    pattern 0-3, or 4 cut with ``caps`` [W]): the energy each stores in a step
    (:func:`~essize.network.laws.stored_step`) [J], the ESS voltage
    [V] and the batch itself (its fields, taken at the end)."""
    known["de"][rows, slot] = stored_step(res.p_ess_w[:, 0], ess.eta_c[0], ess.eta_d[0], dt_s)
    known["ve"][rows, slot] = res.v_ess_v[:, 0]
    known["mask"][rows, slot] = True
    cut = slot == 4
    known["cut"][rows[cut]] = caps[cut]
    known["batches"].append((rows, slot, res))


def solve_storage_seq(model: NetworkModel, x: np.ndarray, track: np.ndarray, p: np.ndarray,
                      dt_s: float, tol_v: float, max_iter: int, t_s: np.ndarray | None,
                      e0_j: np.ndarray | None, caps_out: bool = False, laps: int = 1,
                      info: np.ndarray | None = None
                      ) -> NetworkResult | tuple[NetworkResult, np.ndarray]:
    """A run with storage followed step by step in one compiled call: each step solved
    once with the caps every ESS's stored energy gives (a side open while there is room),
    from a cold start, and a step where an ESS would overfill (overdraw) solved again,
    from there, with every ESS's powers cut to the room it has left: the rule of
    :func:`solve_with_storage`, one step at a time (a day-mode run, or a window solved
    once; with one ESS, a periodic window's cyclic start is found by
    :func:`solve_storage_one`, whose cache its passes share). ``laps``, ``info``: see
    :func:`~essize.network.stacks.solve_chunk_compiled` (``info`` (n_ess + 1,); a lap ends
    where it began to 1e-3 ``PERIODIC_TOL`` of each capacity); ``caps_out``: the caps of
    each step (T, 2) [W] too (one ESS)."""
    n_e = model.n_ess
    e0 = np.array(model.ess.e0_j if e0_j is None else np.asarray(e0_j, dtype=float)
                  .reshape(-1), dtype=float) * np.ones(n_e)
    caps = np.zeros((len(x), n_e, 2))
    on = track != IDLE_TRACK
    lap_tol = 1e-3 * PERIODIC_TOL * model.ess.e_max_j
    res = solve_chunk_compiled(model, x, track, p, tol_v, max_iter, 0, t_s, caps, None,
                               False, seq=(float(dt_s), e0, laps, info, lap_tol))
    return (masked(res, on), caps[:, 0]) if caps_out else masked(res, on)


# --------------------------------------------------------------------------------------
# one ESS: the state of charge walked through the known solutions (compiled)


@jit
def soc_walk(  # noqa: C901 - one pass through the window, kept whole for the compiler
        e0, known, known_de, known_ve, known_cut, p_max, e_min, e_max, eta_c, eta_d, dt,
        slack, v_ch, v_dis, droop, tol_a, caps_out, kind_out, src_out, e_out, need_out):
    """The state of charge of one ESS through a window from ``e0`` [J], as
    :func:`solve_with_storage` keeps it, from the solutions of its steps known so far.

    Each step's caps follow from the energy at its start: a side open (at ``p_max`` [W])
    while there is room (energy) beyond ``slack`` [J]: pattern 2 (charging open) +
    (discharging open). A step that would overfill or overdraw the storage is solved with
    both powers cut to the room left (kind 4, caps ``known_cut``; the energy then lands on
    the bound, E = clip(E + dE)). ``known`` (T, 5): the solutions known by pattern (0-3)
    and cut (4), each with the energy it stores ``known_de`` [J] and the ESS voltage
    ``known_ve`` [V]. A pattern's solution is taken from another pattern's where the
    ESS's current there is the same under both caps (within ``tol_a``, the solver's own
    balance: that solution then solves this pattern's equations too; the open one
    first). A step needing a solution not known (``need_out``) counts, when not cut, as
    storing what a known solution of the step stores, limited to the sides open (nothing
    when closed), and as filling (emptying) to its bound when cut, which is what its
    solution gives (a capped converter passes its cap). Returns the energy at the
    window's end [J]; fills the caps [W], kinds (pattern 0-3 or 4), the solution taken
    (``src_out``: 0-4, -1 where needed) and the energies at the start of each step [J]."""
    n = len(known)
    e = e0
    tol = 1e-9 * p_max
    for t in range(n):
        e_out[t] = e
        oc, od = sides_open(e, e_min, e_max, slack)
        pat = (2 if oc else 0) + (1 if od else 0)
        cc, cd = open_caps(e, p_max, e_min, e_max, slack)
        src = -1
        if known[t, pat]:
            src = pat
        else:
            for q in (3, 2, 1, 0):
                if q != pat and known[t, q]:
                    ve = known_ve[t, q]
                    qc = p_max if q >= 2 else 0.0
                    qd = p_max if q % 2 == 1 else 0.0
                    if abs(ess_current(ve, cc, cd, v_ch, v_dis, droop)
                           - ess_current(ve, qc, qd, v_ch, v_dis, droop)) <= tol_a:
                        src = q
                        break
        if src >= 0:
            de = known_de[t, src]
        else:
            de = 0.0
            for q in (3, 2, 1, 0, 4):
                if known[t, q]:
                    de = known_de[t, q]
                    break
            if not oc:
                de = min(de, 0.0)
            if not od:
                de = max(de, 0.0)
        kind = pat
        after = e + de
        if outside_window(after, e_min, e_max, slack):
            kind = 4
            cc, cd = cut_caps(e, p_max, e_min, e_max, eta_c, eta_d, dt)
            if (known[t, 4] and abs(known_cut[t, 0] - cc) <= tol
                    and abs(known_cut[t, 1] - cd) <= tol):
                de = known_de[t, 4]
                src = 4
            else:
                # a capped converter passes its cap
                de = stored_step(cc if de > 0 else -cd, eta_c, eta_d, dt)
                src = -1
            e = min(max(e + de, e_min), e_max)
        else:
            e = after
        caps_out[t, 0] = cc
        caps_out[t, 1] = cd
        kind_out[t] = kind
        src_out[t] = src
        need_out[t] = src < 0
    return e


@jit
def periodic_start(known, known_de, known_ve, known_cut, p_max, e_min, e_max, eta_c, eta_d,
                   dt, slack, v_ch, v_dis, droop, tol_a, tol, passes):
    """The start e0 [J] from which :func:`soc_walk` ends where it began, by bisection on
    F(e0) - e0 (F, the energy at the end, is continuous and rises with e0 at a slope of
    at most 1, so F(e0) - e0 falls: one root interval)."""
    n = len(known)
    caps = np.empty((n, 2))
    kind = np.empty(n, dtype=np.int64)
    src = np.empty(n, dtype=np.int64)
    e_s = np.empty(n)
    need = np.empty(n, dtype=np.bool_)
    lo = e_min
    hi = e_max
    mid = 0.5 * (lo + hi)
    for _ in range(passes):
        mid = 0.5 * (lo + hi)
        gain = soc_walk(mid, known, known_de, known_ve, known_cut, p_max, e_min, e_max,
                        eta_c, eta_d, dt, slack, v_ch, v_dis, droop, tol_a, caps, kind,
                        src, e_s, need) - mid
        if abs(gain) <= tol:
            return mid
        if gain > 0:
            lo = mid
        else:
            hi = mid
    return mid
