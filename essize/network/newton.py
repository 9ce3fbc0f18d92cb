"""The Newton iteration of a stack of steps, batched over the steps in NumPy: the reference
the compiled kernel (:mod:`essize.network.kernel`) is tested against.

The nodal equations F(V) = G V - I(V) = 0 are solved by Newton-Raphson, every device law
(:mod:`essize.network.laws`) evaluated in the state its current voltage gives (diode
conducting or blocked, converter on or off, traction curtailed, chopper on): the currents
and slopes of every node (:func:`device_currents`), the trust region
(:func:`trust_region`), the corner stops (:func:`stop_at_corners`), the steps where the
line floats with no current anywhere (:func:`floating`), and every quantity from the node
voltages (:func:`results`). The linear systems are solved along the conductor chains
(:class:`essize.network.linsolve.Chains`). Units: SI (m, S, V, A, W).
"""

from __future__ import annotations

import numpy as np

from essize.errors import ConvergenceError
from essize.network.laws import (
    KINK_V,
    capped_sink,
    chopper_draws_from_line,
    chopper_voltage,
    constant_power_slope,
    diode,
    drawn_power,
    substation_ac_power,
    threshold_converter,
    train,
    train_powers,
)
from essize.network.linsolve import Chains, DenseOps, conductance_matrix, subset
from essize.network.model import IDLE_TRACK, MIN_SPACING_M, NetworkModel
from essize.network.result import NetworkResult

REGULARISE_S = 1e-6   # Jacobian conductance at a blocked diode or idle converter [S]
LOCAL_V = 20.0        # below this last update, the exact (negative) slopes are used [V]
TOL_A = 1e-9          # a node balances when its net current is below this [A]
MAX_STEP_V = 100.0    # largest Newton voltage update per iteration [V]


def device_currents(model: NetworkModel, v: np.ndarray, p: np.ndarray, n_sub: int,
                    g_diag: np.ndarray | None = None, caps: np.ndarray | None = None,
                    local: np.ndarray | None = None, clip: bool = True
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Injected current I(V) [A] and the slope dI/dV [S] used in the iteration matrix
    (exact, except for constant-power loads and capped converters, see below) of every
    node: substations, ESS (``caps``: charge and discharge power caps per step [W]), trains,
    by the laws of :mod:`essize.network.laws`. ``clip=False``: the chopper's law without its
    limit (it may then burn energy from the line), the solver's first pass (see
    :func:`newton_steps`).
    """
    n_s = len(model.x_m)
    vs, vt = v[:, :n_s], v[:, n_sub:]
    # substations: diode, then an inverter above its on-voltage
    i_s, d_diode = diode(vs, model.u0_v, model.r_ohm)
    i_inv, d_inv = threshold_converter(vs, model.inv_on_v, model.inv_droop_ohm,
                                       model.inv_max_w, -1.0)
    i_s = i_s + i_inv
    # trains: traction (curtailed below U_full), regeneration and the chopper
    i_t, d_t = train(vt, p, model.u_full_v, model.u_zero_v, model.u_regen_max_v, clip)
    load = p > 0
    # For the Jacobian a constant-power load is taken as the conductance P / V^2 (the
    # "admittance" iteration, the slope of laws.traction): positive, so the iteration
    # matrix stays positive definite and an infeasible demand drives the voltage down into
    # the curtailment range instead of away from it; regeneration keeps its exact
    # derivative -|P| / V^2 (also positive). Where the load's negative conductance is
    # small beside the node's conductor conductance (``g_diag``), the exact derivative is
    # kept for quadratic convergence.
    # Exact (negative) slopes only once the iteration is local (its last update was small):
    # far from the solution, and beyond a maximum-power point, they can make it cycle.
    # And only while the devices that ground the network (conducting diodes, inverters,
    # choppers) hold at least twice the negative conductance kept: with every diode
    # blocked and the choppers silent, a few weak ones could make the iteration matrix
    # indefinite (its common mode) and send the iteration the wrong way.
    # A converter at its power cap taking power from the line (an inverter, a charging
    # ESS) is a constant-power sink too: its slope is taken the same way (admittance, or
    # exact where kept), else the iteration converges only linearly while it is capped
    # (by about 2 P_cap / V^2 over its node's conductance an iteration: 0.085 for the
    # example's 921 kW inverter, 5-10 iterations more a step).
    near = np.zeros((len(v), 1), dtype=bool) if local is None else local[:, None]
    n_e = model.n_ess
    ve = v[:, n_s:n_s + n_e]
    if model.ess is not None:
        ess = model.ess
        cap_c, cap_d = (caps[..., 0], caps[..., 1]) if caps is not None else (ess.p_max_w,) * 2
    keep_e, sink_e = None, None
    if g_diag is not None:
        exact = constant_power_slope(vt, p)
        cand = load & (vt >= model.u_full_v) & (exact < 0.5 * g_diag) & near
        sink_s = capped_sink(vs, model.inv_on_v, model.inv_droop_ohm, model.inv_max_w)
        cand_s = (sink_s > 0.0) & near
        sink_e = (capped_sink(ve, ess.v_ch, ess.droop_ohm, cap_c) if model.ess is not None
                  else np.zeros((len(v), 0)))
        cand_e = (sink_e > 0.0) & near
        # the ground: conducting diodes, inverters (but those that are candidates), and
        # regenerating trains and choppers
        g_ground = (np.maximum(-(d_diode + np.where(cand_s, 0.0, d_inv)), 0.0).sum(axis=1)
                    + np.maximum(-np.where(load, 0.0, d_t), 0.0).sum(axis=1))
        negative = (np.where(cand_s, sink_s, 0.0).sum(axis=1)
                    + np.where(cand_e, sink_e, 0.0).sum(axis=1)
                    + np.where(cand, exact, 0.0).sum(axis=1))
        grounded = (g_ground > 2.0 * negative)[:, None]
        keep, keep_s, keep_e = cand & grounded, cand_s & grounded, cand_e & grounded
        d_inv = np.where(keep_s, sink_s, d_inv)
        d_t = np.where(keep, exact, d_t)
    d_s = d_diode + d_inv
    # cross bonds: plain junctions
    bonds = np.zeros((len(v), n_sub - n_s - n_e))
    if model.ess is None:
        return (np.concatenate([i_s, bonds, i_t], axis=1),
                np.concatenate([d_s, bonds, d_t], axis=1))
    i_c, d_c = threshold_converter(ve, ess.v_ch, ess.droop_ohm, cap_c, -1.0)
    i_d, d_d = threshold_converter(ve, ess.v_dis, ess.droop_ohm, cap_d, +1.0)
    if keep_e is not None:
        d_c = np.where(keep_e, sink_e, d_c)
    return (np.concatenate([i_s, i_c + i_d, bonds, i_t], axis=1),
            np.concatenate([d_s, d_c + d_d, bonds, d_t], axis=1))


def newton_steps(model: NetworkModel, x: np.ndarray, track: np.ndarray, p: np.ndarray,
                 tol_v: float, max_iter: int, offset: int | np.ndarray,
                 t_s: np.ndarray | None, caps: np.ndarray | None, dense: bool = False,
                 v0: np.ndarray | None = None, clip: bool = False) -> NetworkResult:
    """Newton-Raphson on a stack of steps, every law evaluated in its current state.

    Two passes for the braking choppers: the first solves with their law unlimited
    (``clip=False``: a chopper regulating at U_max may then burn energy from the line),
    which keeps every step's solution unique and the iteration quick; the steps where a
    chopper did burn energy from the line (the line held above its V* by a substation
    whose no-load voltage exceeds U_max, or by another braking train) are solved again,
    from there, with the limit (``clip=True``: it burns at most its train's own
    regenerated power; the update stopped at each train's V* corner).

    ``offset``: the global index of the first step, or an array of every step's global
    index (for messages); ``v0``: initial node voltages (default just below U_0).

    The linear systems are solved by eliminating the trains along the conductor chains
    (:class:`~essize.network.linsolve.Chains`); ``dense=True`` uses ``np.linalg.solve`` on
    the full matrix instead (:class:`~essize.network.linsolve.DenseOps`, the benchmark's
    baseline).

    A blocked diode or idle ESS leaves its node without a path to ground, so the Jacobian
    (not the residual) gets a conductance ``REGULARISE_S`` there to stay invertible; the
    update is limited to a trust radius (at most ``MAX_STEP_V``, halved whenever an update
    reverses the previous one) and keeps voltages positive. Converged when the largest
    update of a step is below ``tol_v``, or every node's current balances to ``TOL_A``.
    """
    n_steps, n_tr = x.shape
    n_sub = model.n_bond
    n = n_sub + n_tr
    ops = (DenseOps(conductance_matrix(model, x, track), n_sub) if dense
           else Chains.build(model.bond_x_m, x, track, model.r_track_ohm_per_m,
                             MIN_SPACING_M, IDLE_TRACK))
    v = cold_start(model, n_steps, n) if v0 is None else np.array(v0, dtype=float)
    iterations = np.zeros(n_steps, dtype=int)
    g_diag = ops.train_diag
    floats, level = floating(model, p, caps)     # solved as they are: no current flows
    v[floats] = level[:, None]
    active = np.setdiff1d(np.arange(n_steps), floats)
    # a warm start (from the neighbouring steps) is taken as local from the first iteration
    last = np.full(n_steps, np.inf if v0 is None else 0.5 * LOCAL_V)
    radius = np.full(n_steps, MAX_STEP_V)
    dv_prev = np.zeros((n_steps, n))
    cur_ops, cur_active = ops, np.arange(n_steps)   # the operators of the steps iterating
    for _ in range(max_iter):
        if not len(active):
            break
        every = len(active) == n_steps
        if len(active) != len(cur_active):   # fewer steps: narrow the last selection
            cur_ops = subset(cur_ops, np.searchsorted(cur_active, active))
            cur_active = active
        ga = cur_ops
        va, pa = (v, p) if every else (v[active], p[active])
        ca = caps if (every or caps is None) else caps[active]
        i_dev, di = device_currents(model, va, pa, n_sub,
                                    g_diag if every else g_diag[active], ca,
                                    last[active] < LOCAL_V, clip)
        f = ga.matvec(va) - i_dev
        # a step whose every node balances to TOL_A has converged (this also ends the slow,
        # linear approach to a rounded corner, as at no load)
        balanced = np.abs(f).max(axis=1) <= TOL_A
        if balanced.any():
            keep = ~balanced
            active, va, pa, f, i_dev, di = (active[keep], va[keep], pa[keep], f[keep],
                                            i_dev[keep], di[keep])
            ga = cur_ops = subset(ga, keep)
            cur_active = active
            ca = None if ca is None else ca[keep]
            if not len(active):
                break
        di[:, :n_sub] = np.where(di[:, :n_sub] == 0.0, -REGULARISE_S, di[:, :n_sub])
        dv, radius[active] = trust_region(ga.solve(-di, -f), va, dv_prev[active],
                                          radius[active])
        dv *= stop_at_corners(model, va, dv, pa, clip)[:, None]
        v[active] = va + dv
        dv_prev[active] = dv
        iterations[active] += 1
        last[active] = np.abs(dv).max(axis=1)
        active = active[last[active] > tol_v]
        if not len(active):
            break
    else:
        # the last update may have balanced the remaining steps: check before failing
        i_dev, _ = device_currents(model, v[active], p[active], n_sub, None,
                                   None if caps is None else caps[active], None, clip)
        f = subset(ops, active).matvec(v[active]) - i_dev
        active = active[np.abs(f).max(axis=1) > TOL_A]

    def again(rows: np.ndarray, start: np.ndarray | None, limit: bool) -> None:
        """Solve some steps again (in place), from ``start`` (None: cold)."""
        steps = np.asarray(offset).reshape(-1)[rows] if np.ndim(offset) else offset + rows
        res = newton_steps(model, x[rows], track[rows], p[rows], tol_v, max_iter, steps,
                           t_s, None if caps is None else caps[rows], dense, v0=start,
                           clip=limit)
        v[rows] = res.v_nodes
        iterations[rows] += res.iterations

    if len(active) and v0 is not None:
        # a warm start (exact slopes from the first iteration) can cycle where the state
        # of a device changes between neighbouring steps: those steps again, cold
        again(active, None, clip)
        active = active[:0]
    if len(active):
        not_converged(offset, int(active[0]), t_s, max_iter)
    if not clip:   # the steps where a chopper burnt energy from the line, with the limit
        drew = np.flatnonzero(chopper_draws_from_line(v[:, n_sub:], p, model.u_regen_max_v)
                              .any(axis=1))
        if len(drew):
            again(drew, v[drew], True)
    return results(model, ops, v, p, iterations, caps)


def cold_start(model: NetworkModel, n_steps: int, n: int) -> np.ndarray:
    """A cold start: every node just below the substations' no-load voltages [V]."""
    v = np.full((n_steps, n), 0.98 * float(np.min(model.u0_v)))
    v[:, :len(model.x_m)] = 0.98 * model.u0_v
    return v


def not_converged(offset: int | np.ndarray, row: int, t_s: np.ndarray | None,
                  max_iter: int) -> None:
    """Raise :class:`~essize.errors.ConvergenceError` naming the step (and its time)."""
    step = int(np.asarray(offset).reshape(-1)[row] if np.ndim(offset) else offset + row)
    when = f" (t = {t_s[step]:.0f} s)" if t_s is not None else ""
    raise ConvergenceError(f"the network did not converge at time step {step}{when} "
                           f"after {max_iter} Newton iterations")


def trust_region(dv: np.ndarray, v: np.ndarray, prev: np.ndarray, radius: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Newton updates limited per step, and the new radii: an update that reverses the
    previous one (the iteration bouncing across a corner of a law) halves the radius, a
    steady one widens it (at most ``MAX_STEP_V``); no voltage may fall below 1 V."""
    reverse = np.einsum("ti,ti->t", dv, prev) < 0
    radius = np.where(reverse, 0.5 * np.minimum(radius, np.abs(prev).max(axis=1)),
                      np.minimum(2 * radius, MAX_STEP_V))
    big = np.abs(dv).max(axis=1, keepdims=True)
    dv = dv * np.minimum(1.0, radius[:, None] / np.maximum(big, 1e-300))
    neg = v + dv < 1.0
    if neg.any():
        ratio = np.where(neg, 0.5 * (v - 1.0) / np.maximum(-dv, 1e-12), 1.0)
        dv *= np.minimum(1.0, ratio.min(axis=1, keepdims=True))
    return dv, radius


def stop_at_corners(model: NetworkModel, v: np.ndarray, dv: np.ndarray, p: np.ndarray,
                    clip: bool) -> np.ndarray:
    """Fraction of each step's update (:func:`corner_fraction`) that stops it where an
    ESS or an inverter jumps across one of its thresholds, and (``clip``) where a braking
    train's chopper reaches all its train regenerates (V*, where its stiff slope ends)."""
    n_s, n_e, n_b = len(model.x_m), model.n_ess, model.n_bond
    frac = np.ones(len(v))
    if model.ess is not None:
        frac = np.minimum(frac, corner_fraction(
            v[:, n_s:n_s + n_e], dv[:, n_s:n_s + n_e],
            np.stack([model.ess.v_ch, model.ess.v_dis])))
    reversible = np.isfinite(model.inv_on_v)
    if reversible.any():
        frac = np.minimum(frac, corner_fraction(
            v[:, :n_s], dv[:, :n_s], np.where(reversible, model.inv_on_v, np.inf)[None]))
    if clip:
        v_star = np.where(p < 0, chopper_voltage(model.u_regen_max_v, np.maximum(-p, 0.0)),
                          np.inf)
        frac = np.minimum(frac, corner_fraction(v[:, n_b:], dv[:, n_b:], v_star[None], 0.0))
    return frac


def corner_fraction(v: np.ndarray, dv: np.ndarray, thresholds: np.ndarray,
                    width: float = KINK_V) -> np.ndarray:
    """Fraction of an update that brings the first node jumping right across the corner
    at one of its thresholds (from beyond -width to beyond +width or back; ``width`` the
    rounding, KINK_V for converters, 0 for a chopper's V*) onto the threshold itself, so
    that the next iteration sees the corner's slope; 1 where no node does. A stiff law
    (a converter's small droop, a chopper) otherwise makes the iteration cycle across its
    corner."""
    frac = np.ones(len(v))
    for theta in thresholds:
        a, b = v - theta, v + dv - theta
        jump = ((a < -width) & (b > width)) | ((a > width) & (b < -width))
        with np.errstate(divide="ignore", invalid="ignore"):
            f = np.where(jump, -a / dv, 1.0)
        frac = np.minimum(frac, f.min(axis=1))
    return np.clip(frac, 1e-3, 1.0)


def results(model: NetworkModel, ops: Chains | DenseOps, v: np.ndarray,
            p: np.ndarray, iterations: np.ndarray, caps: np.ndarray | None,
            i_dev: np.ndarray | None = None) -> NetworkResult:
    """Every quantity of the steps from their node voltages ``v`` [V] (``i_dev``: the
    devices' currents there [A], if known already)."""
    n_s, n_e, n_bond = len(model.x_m), model.n_ess, model.n_bond
    if i_dev is None:
        i_dev, _ = device_currents(model, v, p, n_bond, None, caps)
    vs, vt = v[:, :n_s], v[:, n_bond:]
    ve, vb = v[:, n_s:n_s + n_e], v[:, n_s + n_e:n_bond]
    i_s, i_t = i_dev[:, :n_s], i_dev[:, n_bond:]
    p_train, p_resistor, p_curtailed = train_powers(vt, i_t, p)
    # sum over the conductor sections of g dV^2, from the voltage differences (the
    # quadratic form v^T G v would lose digits to cancellation on short, stiff sections)
    p_loss = ops.losses(v)
    p_ess = drawn_power(ve, i_dev[:, n_s:n_s + n_e])          # charging > 0
    with np.errstate(invalid="ignore", divide="ignore"):     # R_s = inf: out of service
        p_ac = substation_ac_power(vs, i_s, model.u0_v, model.r_ohm, model.r_loss_ohm,
                                   model.inv_eta)
    return NetworkResult(vt, vs, i_s, vs * i_s, p, p_train, p_resistor, p_curtailed, p_loss,
                         iterations, ve, p_ess, np.zeros_like(p_ess), vb, p_ac)


def floating_each(model: NetworkModel, p: np.ndarray, patterns: list[np.ndarray]
                   ) -> list[tuple[np.ndarray, np.ndarray]]:
    """:func:`floating` for each of several caps (ESS, 2) [W] the same at every step,
    the steps where no train draws and their levels found once."""
    idle, level, trial = _float_trial(model, p)
    out = []
    for caps in patterns:
        if not len(idle):
            out.append((idle, level))
            continue
        i_q, _ = device_currents(model, trial, p[idle], model.n_bond, None,
                                 np.broadcast_to(caps, (len(idle), *caps.shape)))
        ok = np.all(np.abs(i_q) <= TOL_A, axis=1)
        out.append((idle[ok], level[ok]))
    return out


def _float_trial(model: NetworkModel, p: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The steps where no train draws, the level each would float at [V] and every node
    at that level (:func:`floating`)."""
    idle = np.flatnonzero(np.all(p <= TOL_A * float(np.max(model.u0_v)), axis=1))
    floor = float(np.max(model.u0_v)) + KINK_V
    braking = p[idle] < 0.0
    held = np.where(braking, chopper_voltage(model.u_regen_max_v, np.maximum(-p[idle], 0.0)),
                    0.0).max(axis=1, initial=0.0)
    level = np.maximum(floor, held * (1.0 + 1e-12))
    trial = np.broadcast_to(level[:, None], (len(idle), model.n_bond + p.shape[1]))
    return idle, level, trial


def floating(model: NetworkModel, p: np.ndarray, caps: np.ndarray | None
              ) -> tuple[np.ndarray, np.ndarray]:
    """The steps whose line floats with no current anywhere, and the level it floats at
    [V]. Where no train draws, every diode blocks and no converter takes anything, what a
    braking train returns has nowhere to go but its own resistor, so no current flows and
    every voltage from a lowest level up balances: the Newton iteration would stop anywhere
    in that set, or crawl towards it on the regularising slopes. The line really floats at
    the set's lowest point: the top of the diodes' rounded corners, max U_0 + ``KINK_V``,
    or higher where a braking train's chopper holds it at V* (its regenerated |P| / V*
    equal to G_ch (V* - U_max), :func:`chopper_voltage`). A step is such a step when every
    device passes no current with every node at that level (then KCL holds trivially);
    no current is below ``TOL_A``, the solver's own balance."""
    # only steps where no train draws (more than TOL_A at the lowest possible level)
    idle, level, trial = _float_trial(model, p)
    if not len(idle):
        return idle, np.zeros(0)
    i_q, _ = device_currents(model, trial, p[idle], model.n_bond, None,
                             None if caps is None else caps[idle])
    ok = np.all(np.abs(i_q) <= TOL_A, axis=1)
    return idle[ok], level[ok]
