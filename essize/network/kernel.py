"""The network's Newton iteration compiled per time step (numba): the fast path of
:func:`essize.network.stacks.solve_chunk` (``Solver(compiled=True)``, the default where
numba is installed); the batched NumPy iteration (:mod:`essize.network.newton`) stays the
reference the tests compare against (``Solver(compiled=False)``).

Why compiled, and why numba: one step of a 40-node two-chain network is a few hundred
floating-point operations per Newton iteration (the device laws, L V, a Thomas sweep along
each path of trains, a tridiagonal solve on the bonded nodes), so a batched NumPy iteration
spends its time in array dispatch, padding and masks, not in the arithmetic, and that cost
does not grow with the number of trains. A loop over the steps in compiled code does only
the arithmetic of each step, its chains unpadded. numba compiles that loop from Python
source (no C toolchain on the user's machine, wheels on PyPI), is widely used in scientific
Python, and caches the machine code on disk (``cache=True``, :mod:`essize.network.jit`):
the first call in a fresh environment compiles it, later processes load it. Every array is
passed C-contiguous and writeable, so that one compiled variant serves every call.

The iteration is the one of :func:`essize.network.newton.newton_steps`, decision by
decision (the same trust region, corner stops, balance test, warm-start fallback and two
chopper passes), and every device law is the same function
(:mod:`essize.network.laws`, compiled where called here; this module writes none), so its
results equal the reference's to rounding (the tests compare to 1e-9 V). What differs is
how the linear system (L + diag(d)) dv = r is solved: per step along the chains
(:func:`essize.network.linsolve.chain_solve`). Units: SI throughout (m, S, V, A, W).
"""

from __future__ import annotations

import numpy as np

from essize.network.jit import AVAILABLE, jit, jit_inline
from essize.network.laws import (
    capped_sink,
    chopper_draws_from_line,
    chopper_voltage,
    constant_power_slope,
    cut_caps,
    diode,
    drawn_power,
    ess_current,
    open_caps,
    outside_window,
    regeneration,
    sides_open,
    stored_step,
    substation_ac_power,
    threshold_converter,
    traction,
    train_powers,
)
from essize.network.linsolve import chain_losses, chain_matvec, chain_setup, chain_solve

__all__ = ["AVAILABLE", "solve_steps"]

# the constants of the solver (essize.network.newton), passed in by the caller in one array
# (so that the kernel is compiled once for all of them)
KINK, REG, LOCAL, TOLA, CHOP, MAXSTEP, MINSP, G_STUB = range(8)

OK, FAILED = 0, 1

# the columns of solve_steps' ``ess_q`` (one row per ESS followed through the steps)
QP, QLO, QHI, QEC, QED, QSL, QE0, QTOL, QEND = range(9)


@jit_inline
def _currents(  # noqa: C901 - the laws of every node, kept whole for the compiler
        v, p, caps, n_s, n_e, n_b, u0, r_s, inv_on, inv_max, inv_droop, e_ch, e_dis, e_droop,
        u_max, u_full, u_zero, g_diag, use_slopes, near, clip, c, i_out, d_out):
    """Injected currents I(V) [A] and the slopes dI/dV [S] of every node, law by law
    (:mod:`essize.network.laws`), and the choice of exact slopes of
    :func:`essize.network.newton.device_currents` (a converter at its cap taking power
    from the line a candidate for the exact slope as a constant-power load is)."""
    g_ground = 0.0
    g_cand = 0.0
    exact_ok = use_slopes and near
    for s in range(n_s):
        i_diode, d_diode = diode(v[s], u0[s], r_s[s])
        i_out[s] = i_diode
        if inv_on[s] < np.inf:   # an inverter (none: it would add -0.0, changing nothing)
            i_inv, d_inv = threshold_converter(v[s], inv_on[s], inv_droop[s], inv_max[s],
                                               -1.0)
            i_out[s] += i_inv
            sink = capped_sink(v[s], inv_on[s], inv_droop[s], inv_max[s]) \
                if exact_ok else 0.0
            if sink > 0.0:
                g_cand += sink
                g_ground += max(-d_diode, 0.0)     # the ground without it
            else:
                g_ground += max(-(d_diode + d_inv), 0.0)
            d_out[s] = d_diode + d_inv
        else:
            d_out[s] = d_diode
            g_ground += max(-d_diode, 0.0)
    for e in range(n_e):
        k = n_s + e
        i_c, d_c = threshold_converter(v[k], e_ch[e], e_droop[e], caps[e, 0], -1.0)
        i_d, d_d = threshold_converter(v[k], e_dis[e], e_droop[e], caps[e, 1], 1.0)
        i_out[k] = i_c + i_d
        d_out[k] = d_c + d_d
        if exact_ok:
            g_cand += capped_sink(v[k], e_ch[e], e_droop[e], caps[e, 0])
    for k in range(n_s + n_e, n_b):
        i_out[k] = 0.0
        d_out[k] = 0.0
    n_tr = len(p)
    for j in range(n_tr):
        k = n_b + j
        vt = v[k]
        pj = p[j]
        if pj > 0:
            # the admittance slope, unless kept exact below
            i_t, d_t = traction(vt, pj, u_full, u_zero)
            i_out[k] = i_t
            d_out[k] = d_t
            if use_slopes and near and vt >= u_full:
                ex = constant_power_slope(vt, pj)
                if ex < 0.5 * g_diag[j]:
                    g_cand += ex      # a candidate for the exact (negative) slope
        else:
            i_t, d_t = regeneration(vt, pj, u_max, clip)
            i_out[k] = i_t
            d_out[k] = d_t
            g_ground += max(-d_t, 0.0)
    if g_cand > 0.0 and g_ground > 2.0 * g_cand:
        for s in range(n_s):
            if inv_on[s] < np.inf:
                sink = capped_sink(v[s], inv_on[s], inv_droop[s], inv_max[s])
                if sink > 0.0:
                    d_out[s] = diode(v[s], u0[s], r_s[s])[1] + sink
        for e in range(n_e):
            k = n_s + e
            sink = capped_sink(v[k], e_ch[e], e_droop[e], caps[e, 0])
            if sink > 0.0:
                d_out[k] = sink + threshold_converter(v[k], e_dis[e], e_droop[e],
                                                      caps[e, 1], 1.0)[1]
        for j in range(n_tr):
            k = n_b + j
            pj = p[j]
            vt = v[k]
            if pj > 0 and vt >= u_full:
                ex = constant_power_slope(vt, pj)
                if ex < 0.5 * g_diag[j]:
                    d_out[k] = ex


@jit_inline
def _corner(frac, a_v, dv, theta, width):
    """:func:`essize.network.newton.corner_fraction` for one node and threshold."""
    a = a_v - theta
    b = (a_v + dv) - theta
    if (a < -width and b > width) or (a > width and b < -width):
        return min(frac, -a / dv)
    return frac


@jit
def _newton(  # noqa: C901 - one Newton iteration, kept whole for the compiler
        v, warm, clip, p, caps, tol_v, max_iter, n_s, n_e, n_b, u0, r_s, inv_on, inv_max,
        inv_droop, e_ch, e_dis, e_droop, u_max, u_full, u_zero, c, g_diag, v_star, wk):
    """The Newton iteration of one step from ``v`` (in place): (converged, iterations)."""
    (i_dev, di, f, dv, prev, dneg, st, sg, cnt, g_l, g_r, g_dir, sec_a, sec_b, sec_g, idle,
     y, cp, rd, ru, rl, rr, order_b, geo) = wk
    n_sec, n_idle, rank0, g_stub = geo[0], geo[1], geo[2], c[G_STUB]
    n = len(v)
    last = 0.5 * c[LOCAL] if warm else np.inf
    radius = c[MAXSTEP]
    prev[:] = 0.0
    its = 0
    for it in range(max_iter + 1):
        # (after max_iter updates, only the balance test: the last may have balanced it)
        _currents(v, p, caps, n_s, n_e, n_b, u0, r_s, inv_on, inv_max, inv_droop, e_ch,
                  e_dis, e_droop, u_max, u_full, u_zero, g_diag, True, last < c[LOCAL], clip,
                  c, i_dev, di)
        chain_matvec(v, n_sec, sec_a, sec_b, sec_g, order_b, idle, n_idle, n_b, g_stub, f)
        fmax = 0.0
        for k in range(n):
            f[k] -= i_dev[k]
            fmax = max(fmax, abs(f[k]))
        if fmax <= c[TOLA]:
            return True, its
        if it == max_iter:
            return False, its
        for k in range(n):
            if k < n_b and di[k] == 0.0:
                di[k] = -c[REG]
            dneg[k] = -di[k]
            f[k] = -f[k]
        chain_solve(dneg, f, n_b, order_b, rank0, st, sg, cnt, g_l, g_r, g_dir, idle,
                    n_idle, g_stub, y, cp, rd, ru, rl, rr, dv)
        # trust region (newton.trust_region)
        dot = 0.0
        pmax = 0.0
        big = 0.0
        for k in range(n):
            dot += dv[k] * prev[k]
            pmax = max(pmax, abs(prev[k]))
            big = max(big, abs(dv[k]))
        radius = 0.5 * min(radius, pmax) if dot < 0 else min(2 * radius, c[MAXSTEP])
        scale = min(1.0, radius / max(big, 1e-300))
        ratio = 1.0
        for k in range(n):
            dv[k] = dv[k] * scale
            if v[k] + dv[k] < 1.0:
                ratio = min(ratio, 0.5 * (v[k] - 1.0) / max(-dv[k], 1e-12))
        if ratio < 1.0:
            for k in range(n):
                dv[k] *= ratio
        # corner stops (newton.stop_at_corners)
        frac = 1.0
        for e in range(n_e):
            frac = _corner(frac, v[n_s + e], dv[n_s + e], e_ch[e], c[KINK])
            frac = _corner(frac, v[n_s + e], dv[n_s + e], e_dis[e], c[KINK])
        for s in range(n_s):
            if np.isfinite(inv_on[s]):
                frac = _corner(frac, v[s], dv[s], inv_on[s], c[KINK])
        if clip:
            for j in range(len(p)):
                if p[j] < 0:
                    frac = _corner(frac, v[n_b + j], dv[n_b + j], v_star[j], 0.0)
        frac = min(max(frac, 1e-3), 1.0)
        last = 0.0
        for k in range(n):
            dv[k] *= frac
            v[k] += dv[k]
            prev[k] = dv[k]
            last = max(last, abs(dv[k]))
        its += 1
        if last <= tol_v:
            return True, its
    return False, its


@jit
def _drew(v, p, n_b, u_max):
    """A chopper burns energy from the line (the second pass of
    :func:`essize.network.newton.newton_steps`)."""
    for j in range(len(p)):  # noqa: SIM110 - a loop, compiled (no generators)
        if chopper_draws_from_line(v[n_b + j], p[j], u_max):
            return True
    return False


@jit_inline
def _step_results(t, vt, it, pt, cols, w, n_s, n_e, n_b, u0, r_s, r_loss, inv_eta, mask,
                  trk, out_tr, out_s, out_e, out_b):
    """Every quantity of step t from its node voltages ``vt`` [V] and the devices' currents
    there ``it`` [A], written to the trains' own columns (``cols``): those of
    :func:`essize.network.newton.results`, by the same laws (:func:`~essize.network.laws.
    train_powers`, :func:`~essize.network.laws.substation_ac_power`,
    :func:`~essize.network.laws.drawn_power`)."""
    for q in range(out_tr.shape[2]):
        out_tr[0, t, q] = np.nan
        out_tr[1, t, q] = 0.0
        out_tr[2, t, q] = 0.0
        out_tr[3, t, q] = 0.0
    for q in range(w):
        j = cols[q]
        k = n_b + q
        v = vt[k]
        pj = pt[q]
        if not mask or trk[q] == 0 or trk[q] == 1:
            out_tr[0, t, j] = v
        out_tr[1, t, j], out_tr[2, t, j], out_tr[3, t, j] = train_powers(v, it[k], pj)
    for s in range(n_s):
        vs = vt[s]
        i_s = it[s]
        out_s[0, t, s] = vs
        out_s[1, t, s] = i_s
        out_s[2, t, s] = vs * i_s
        out_s[3, t, s] = substation_ac_power(vs, i_s, u0[s], r_s[s], r_loss[s], inv_eta[s])
    for e in range(n_e):
        out_e[0, t, e] = vt[n_s + e]
        out_e[1, t, e] = drawn_power(vt[n_s + e], it[n_s + e])
    for b in range(n_b - n_s - n_e):
        out_b[t, b] = vt[n_s + n_e + b]


@jit
def solve_steps(  # noqa: C901 - one loop nest per step, kept whole for the compiler
        x, track, p, width, v, order, src, warm, level, caps, clip, cold, xb, order_b, rank0,
        n_s, n_e, u0, r_s, inv_on, inv_max, inv_droop, e_ch, e_dis, e_droop, r_track, u_max,
        u_full, u_zero, c, tol_v, max_iter, iterations, status, losses, seq, ess_q, e_out,
        r_loss, inv_eta, mask, out_tr, out_s, out_e, out_b):
    """Every step of a stack (rows of x, track, p (T, n_trains) [m, -, W]; level (T, 4)
    the floating level where the step floats, else NaN; caps (T, n_e, 2) [W]) as
    :func:`essize.network.newton.newton_steps` does it: the Newton iteration from ``v``
    (where ``warm``) or cold (``cold``), a warm start that fails again cold, then, unless
    ``clip``, the steps whose chopper burnt energy from the line again from there with the
    limit. Steps are taken in the order ``order``; a step with sources ``src`` (two
    earlier steps, else -1) starts from their mean (:func:`essize.network.stacks.two_pass`).
    ``level`` (T, 4): by caps pattern, 2 (charging open) + (discharging open).

    A step with ``width[t]`` below the number of trains is solved with only that many
    train nodes (:func:`essize.network.stacks.solve_compact`): its trains in service first,
    then those out of service, each in column order; ``v`` (T, n_bond + max width) [V]
    holds each step's node voltages in that order (the start where ``warm``, overwritten
    by the solution). Fills ``iterations``, ``status`` (OK or FAILED), ``losses`` [W] and
    every result of :func:`essize.network.newton.results` (:func:`_step_results`) in the
    trains' own columns: ``out_tr`` (4, T, n_trains) train voltage (NaN out of service
    where ``mask``), power drawn, resistor, curtailed [V, W]; ``out_s`` (4, T, n_s)
    substation voltage, current, DC and AC power; ``out_e`` (2, T, n_e) ESS voltage and
    power; ``out_b`` cross bonds' V.

    ``seq[0]`` = 1: every ESS followed through the steps in order
    (:func:`essize.network.storage.solve_storage_seq`), ``seq[1]`` the step dt [s];
    ``ess_q`` (n_e, 9) per ESS: P_max [W], E_min, E_max [J], eta_c, eta_d, slack [J],
    E_0 [J], the lap tolerance [J] and (written back) the energy at the end [J] (columns
    QP .. QEND). Each step's caps from the energies at its start (a side open while there
    is room beyond the slack), written to ``caps``; a step where an ESS would overfill
    (overdraw) is solved again, from its solution, with every ESS's powers cut to the room
    it has left and the energies clipped to their bounds
    (:func:`essize.network.storage.solve_with_storage`); ``e_out`` (T, n_e) the energies at
    each step's start [J]. With several ESS a step floats at ``level[t, 0]`` (its level
    with every ESS closed) where no ESS takes a current there with its caps. ``seq[2]``:
    the most laps round the window (a periodic window), each from where the one before
    ended, until one ends where it began (every ESS to its lap tolerance); a later lap
    solves a step again (from its solution) only where its caps differ from the lap
    before's and an ESS's current at that solution differs under them
    (:func:`~essize.network.laws.ess_current`, beyond TOL_A); after a lap in which an ESS
    touched neither bound, the next starts it shifted past the room left to the bound it
    drifts to. Written back: ``seq[3]`` the steps solved in later laps."""
    n_full = x.shape[1]
    n_tr = v.shape[1] - len(xb)
    n_b = len(xb)
    g_stub = c[G_STUB]
    nmax = n_b + n_tr
    i_dev = np.empty(nmax)
    di = np.empty(nmax)
    f = np.empty(nmax)
    dv = np.empty(nmax)
    prev = np.empty(nmax)
    dneg = np.empty(nmax)
    i_fin = np.empty(nmax)
    st = np.zeros((2, max(n_tr, 1)), dtype=np.int64)
    sg = np.zeros((2, max(n_tr, 1)), dtype=np.int64)
    cnt = np.zeros(2, dtype=np.int64)
    g_l = np.zeros(max(n_tr, 1))
    g_r = np.zeros(max(n_tr, 1))
    g_dir = np.zeros((2, n_b + 1))
    n_max = 2 * (n_b + 1 + n_tr)
    sec_a = np.zeros(n_max, dtype=np.int64)
    sec_b = np.zeros(n_max, dtype=np.int64)
    sec_g = np.zeros(n_max)
    idle = np.zeros(max(n_tr, 1), dtype=np.int64)
    y = np.zeros((max(n_tr, 1), 3))
    cp = np.zeros(max(n_tr, 1))
    rd = np.zeros(n_b)
    ru = np.zeros(n_b)
    rl = np.zeros(n_b)
    rr = np.zeros(n_b)
    geo = np.zeros(3, dtype=np.int64)
    g_diag = np.zeros(max(n_tr, 1))
    v_star = np.zeros(max(n_tr, 1))
    cols = np.zeros(max(n_full, 1), dtype=np.int64)
    xc = np.zeros(max(n_tr, 1))
    tc = np.zeros(max(n_tr, 1), dtype=np.int64)
    pc = np.zeros(max(n_tr, 1))
    # the ESS followed through the steps (seq[0] = 1), their energies now [J]
    n_q = n_e if seq[0] > 0 else 0
    dt = seq[1]
    laps = int(seq[2]) if n_q else 1
    e = np.zeros(max(n_q, 1))
    for i in range(n_q):
        e[i] = ess_q[i, QE0]
    n_steps = len(width)
    was_cut = np.zeros(n_steps, dtype=np.bool_)
    e_next = np.zeros((n_steps, max(n_q, 1)))
    e_lap = e.copy()
    touched = np.zeros(max(n_q, 1), dtype=np.bool_)
    top = np.full(max(n_q, 1), -np.inf)
    bottom = np.full(max(n_q, 1), np.inf)
    after = np.zeros(max(n_q, 1))
    over = np.zeros(max(n_q, 1), dtype=np.bool_)
    cc = np.zeros(max(n_q, 1))
    cd = np.zeros(max(n_q, 1))
    lev4 = np.empty(4)
    n_later = 0
    for lap in range(laps):
        if lap > 0:
            # laps round a periodic window, each from where the one before ended, until
            # one ends where it began (every ESS); after a lap in which an ESS touched
            # neither bound (its end then moves with its start: slope 1), its start
            # shifted past the room left to the bound it drifts to, so that the next lap
            # saturates there and forgets it (as fleet.simulate_fleet's fixed point)
            done = True
            for i in range(n_q):
                top[i] = max(top[i], e[i])
                bottom[i] = min(bottom[i], e[i])
                if abs(e[i] - e_lap[i]) > ess_q[i, QTOL]:
                    done = False
            if done:
                break
            for i in range(n_q):
                if not touched[i] and abs(e[i] - e_lap[i]) > ess_q[i, QTOL]:
                    e[i] = (e[i] + (ess_q[i, QHI] - top[i]) if e[i] > e_lap[i]
                            else e[i] - (bottom[i] - ess_q[i, QLO]))
                e_lap[i] = e[i]
        for i in range(n_q):
            touched[i] = False
            top[i] = -np.inf
            bottom[i] = np.inf
        for t in order:
            a0 = 0
            for i in range(n_q):
                top[i] = max(top[i], e[i])
                bottom[i] = min(bottom[i], e[i])
                can_c, can_d = sides_open(e[i], ess_q[i, QLO], ess_q[i, QHI], ess_q[i, QSL])
                if not (can_c and can_d):
                    touched[i] = True
            if lap > 0:
                # the window again from where it ended: a step is solved again only where
                # its caps differ from the lap before's (a solution depends on the caps only)
                same_e = True
                for i in range(n_q):
                    if e[i] != e_out[t, i]:
                        same_e = False
                if same_e:
                    for i in range(n_q):
                        e[i] = e_next[t, i]
                    continue
                same = not was_cut[t]
                for i in range(n_q):
                    e_out[t, i] = e[i]
                    cc[i], cd[i] = _caps_now(e[i], ess_q[i])
                    if not was_cut[t] and (cc[i] != caps[t, i, 0] or cd[i] != caps[t, i, 1]):
                        # the same solution where the ESS passes the same current under
                        # both caps (within the solver's balance TOL_A: it solves both)
                        ve = out_e[0, t, i]
                        if abs(ess_current(ve, cc[i], cd[i], e_ch[i], e_dis[i], e_droop[i])
                               - ess_current(ve, caps[t, i, 0], caps[t, i, 1], e_ch[i],
                                             e_dis[i], e_droop[i])) <= c[TOLA]:
                            caps[t, i, 0] = cc[i]
                            caps[t, i, 1] = cd[i]
                    if cc[i] != caps[t, i, 0] or cd[i] != caps[t, i, 1]:
                        same = False
                if same:
                    over_any = False
                    for i in range(n_q):
                        after[i] = _after(e[i], out_e[1, t, i], ess_q[i], dt)
                        over[i] = _over(after[i], ess_q[i])
                        over_any = over_any or over[i]
                    if not over_any:
                        for i in range(n_q):
                            e[i] = after[i]
                            e_next[t, i] = e[i]
                        continue
                    _cut_all(caps[t], e, ess_q, n_q, dt)
                    a0 = 1
                else:
                    for i in range(n_q):
                        caps[t, i, 0] = cc[i]
                        caps[t, i, 1] = cd[i]
                n_later += 1
            w = width[t]
            n = n_b + w
            # the step's train columns: all in order, or (fewer) those in service first
            if w < n_full:
                m = 0
                for j in range(n_full):
                    if track[t, j] == 0 or track[t, j] == 1:
                        cols[m] = j
                        m += 1
                for j in range(n_full):
                    if m >= w:
                        break
                    if not (track[t, j] == 0 or track[t, j] == 1):
                        cols[m] = j
                        m += 1
            else:
                for j in range(w):
                    cols[j] = j
            for q in range(w):
                xc[q] = x[t, cols[q]]
                tc[q] = track[t, cols[q]]
                pc[q] = p[t, cols[q]]
            xt = xc[:w]
            trt = tc[:w]
            pt = pc[:w]
            vt = v[t, :n]
            if lap > 0:
                pass    # from its solution with the lap before's caps
            elif src[t, 0] >= 0:
                for k in range(n):
                    vt[k] = 0.5 * (v[src[t, 0], k] + v[src[t, 1], k])
            elif not warm[t]:
                vt[:] = cold[:n]
            if n_q and lap == 0:
                for i in range(n_q):
                    e_out[t, i] = e[i]
                    caps[t, i, 0], caps[t, i, 1] = _caps_now(e[i], ess_q[i])
            n_sec, n_idle = chain_setup(xt, trt, xb, order_b, n_b, r_track, c[MINSP], st, sg, cnt,
                                        g_l, g_r, g_dir, sec_a, sec_b, sec_g, idle)
            geo[0], geo[1], geo[2] = n_sec, n_idle, rank0
            for j in range(w):
                tj = trt[j]
                g_diag[j] = g_l[j] + g_r[j] if (tj == 0 or tj == 1) else g_stub
                pj = pt[j]
                v_star[j] = chopper_voltage(u_max, max(-pj, 0.0)) if pj < 0 else np.inf
            wk = (i_dev[:n], di[:n], f[:n], dv[:n], prev[:n], dneg[:n], st, sg, cnt, g_l, g_r,
                  g_dir, sec_a, sec_b, sec_g, idle, y, cp, rd, ru, rl, rr, order_b, geo)
            ct = caps[t]
            it = i_fin[:n]
            args = (pt, ct, tol_v, max_iter, n_s, n_e, n_b, u0, r_s, inv_on, inv_max, inv_droop,
                    e_ch, e_dis, e_droop, u_max, u_full, u_zero, c, g_diag, v_star, wk)
            cut_now = a0 > 0
            for attempt in range(a0, 2):
                levels = level[t]
                if n_q > 1:
                    # several ESS: the step floats at the level where, with every ESS
                    # closed, it would (level[t, 0], newton.floating) only if no ESS
                    # takes a current there with its caps now
                    lv = level[t, 0]
                    for i in range(n_q):
                        if np.isfinite(lv) and abs(ess_current(
                                lv, ct[i, 0], ct[i, 1], e_ch[i], e_dis[i],
                                e_droop[i])) > c[TOLA]:
                            lv = np.nan
                    lev4[:] = lv
                    levels = lev4
                its, ok_t = _one_step(vt, warm[t] or attempt > 0 or lap > 0, clip, levels,
                                      ct, pt, cold[:n], n_b, u_max, c, args)
                status[t] = OK if ok_t else FAILED
                iterations[t] = its
                losses[t] = chain_losses(vt, n_sec, sec_a, sec_b, sec_g, order_b, idle, n_idle, n_b,
                                         g_stub)
                _currents(vt, pt, ct, n_s, n_e, n_b, u0, r_s, inv_on, inv_max, inv_droop, e_ch,
                          e_dis, e_droop, u_max, u_full, u_zero, g_diag, False, False, True, c,
                          it, di)
                if n_q == 0 or not ok_t:
                    break
                over_any = False
                for i in range(n_q):
                    after[i] = _after(e[i], drawn_power(vt[n_s + i], it[n_s + i]), ess_q[i], dt)
                    if attempt == 0:
                        over[i] = _over(after[i], ess_q[i])
                        over_any = over_any or over[i]
                if over_any:
                    # overfilling (overdrawing): the step again, every ESS's powers cut to
                    # the room it has left (storage.solve_with_storage)
                    _cut_all(ct, e, ess_q, n_q, dt)
                    cut_now = True
                    continue
                for i in range(n_q):
                    e[i] = (min(max(after[i], ess_q[i, QLO]), ess_q[i, QHI]) if attempt > 0
                            else after[i])
                break
            was_cut[t] = cut_now
            for i in range(n_q):
                touched[i] = touched[i] or (cut_now and over[i])
                e_next[t, i] = e[i]
            _step_results(t, vt, it, pt, cols, w, n_s, n_e, n_b, u0, r_s, r_loss, inv_eta,
                          mask, trt, out_tr, out_s, out_e, out_b)
    for i in range(n_q):
        ess_q[i, QEND] = e[i]
    seq[3] = n_later


@jit
def _one_step(vt, warm, clip, levels, ct, pt, cold, n_b, u_max, c, args):
    """One step from ``vt`` (in place), as :func:`essize.network.newton.newton_steps` solves
    it: (iterations, converged)."""
    pattern = (2 if ct[0, 0] > 0 else 0) + (1 if ct[0, 1] > 0 else 0) if ct.shape[0] else 3
    lev = levels[pattern]
    its = 0
    ok_t = True
    if np.isfinite(lev):
        vt[:] = lev
    else:
        # the Newton iteration from the start given; a warm start that fails again cold
        # (with its own chopper pass, newton_steps's again()); then, unless
        # clip, the chopper passes due: each, where a chopper burnt energy from the
        # line, the step again from its solution with the limit (cold if that fails)
        cur_warm, cur_clip = warm, clip
        due = 0 if clip else 1
        while True:
            ok, k = _newton(vt, cur_warm, cur_clip, *args)
            its += k
            if not ok:
                if not cur_warm:
                    ok_t = False
                    break
                vt[:] = cold
                cur_warm = False
                if not cur_clip:
                    due += 1
                continue
            again = False
            while due > 0:
                due -= 1
                if _drew(vt, pt, n_b, u_max):
                    again = True
                    break
            if not again:
                break
            cur_warm, cur_clip = True, True
    return its, ok_t


@jit_inline
def _caps_now(e, q):
    """One ESS's caps [W] at stored energy ``e`` [J] (``q``: its row of solve_steps'
    ``ess_q``): :func:`~essize.network.laws.open_caps`."""
    return open_caps(e, q[QP], q[QLO], q[QHI], q[QSL])


@jit_inline
def _after(e, pe, q, dt):
    """The energy after a step [J] of ESS power ``pe`` [W] (> 0 charging):
    :func:`~essize.network.laws.stored_step`."""
    return e + stored_step(pe, q[QEC], q[QED], dt)


@jit_inline
def _over(after, q):
    """Whether an energy [J] overfills or overdraws the ESS beyond its slack
    (:func:`~essize.network.laws.outside_window`)."""
    return outside_window(after, q[QLO], q[QHI], q[QSL])


@jit_inline
def _cut_all(ct, e, ess_q, n_q, dt):
    """Every ESS's caps cut to the room it has left (:func:`~essize.network.laws.cut_caps`;
    :func:`essize.network.storage.solve_with_storage`)."""
    for i in range(n_q):
        q = ess_q[i]
        ct[i, 0], ct[i, 1] = cut_caps(e[i], q[QP], q[QLO], q[QHI], q[QEC], q[QED], dt)
