"""The network's Newton iteration compiled per time step (numba), the fast path of
:func:`essize.network._solve_chunk`; the batched NumPy code there stays the reference the
tests compare against (``network.reference_path()``).

Why compiled, and why numba: one step of a 40-node two-chain network is a few hundred
floating-point operations per Newton iteration (the device laws, L V, a Thomas sweep along
each path of trains, a tridiagonal solve on the bonded nodes), so a batched NumPy iteration
spends its time in array dispatch, padding and masks, not in the arithmetic, and that cost
does not grow with the number of trains. A loop over the steps in compiled code does only
the arithmetic of each step, its chains unpadded. numba compiles that loop from Python
source (no C toolchain on the user's machine, wheels for Python 3.11 on PyPI), is widely
used in scientific Python, and caches the machine code on disk (``cache=True``): the first
call in a fresh environment compiles for about 40 s on a 2-core machine (README, benchmark
section), later processes load it in about 1.2 s. Every array is passed C-contiguous and
writeable, so that one compiled variant serves every call.

The iteration is the one of :func:`essize.network._solve_chunk`, law by law and decision by
decision (same device laws and slopes, the same trust region, corner stops, balance test,
warm-start fallback and two chopper passes), so its results equal the reference's to
rounding (the tests compare to 1e-9 V). What differs is only how the linear system
(L + diag(d)) dv = r is solved: the trains of each path between two consecutive bonded
nodes are eliminated by the Thomas algorithm (as :mod:`essize.chains` does), and the
reduced system on the bonded nodes, which couples only neighbours in chainage order (each
path joins two consecutive bonded nodes), is tridiagonal in that order and solved by a
second Thomas sweep instead of a dense LU (G. H. Golub, C. F. Van Loan, "Matrix
Computations", 4th ed., 2013, sec. 4.3.6, tridiagonal systems; block elimination, sec.
3.2.11). Units: SI throughout (m, S, V, A, W).

Without numba (not installed, or ``ESSIZE_NUMBA=0``), :data:`AVAILABLE` is False and the
network runs the NumPy reference.
"""

from __future__ import annotations

import importlib
import math
import os
import sys
import types

import numpy as np


class _BlasStandIn(types.ModuleType):
    """Stands for ``scipy.linalg.cython_blas`` while numba's array functions are imported
    (:func:`_import_arraymath`); should anything ask it for a name, the real module is
    imported and answers."""

    def __getattr__(self, attr: str) -> object:
        if sys.modules.get(self.__name__) is self:
            del sys.modules[self.__name__]
        return getattr(importlib.import_module(self.__name__), attr)


def _import_arraymath() -> None:
    """Import numba's array functions (``numba.np.arraymath``) without SciPy's linear
    algebra.

    At its import, ``numba.np.arraymath`` asks whether BLAS is there by importing
    ``scipy.linalg.cython_blas``, and that imports all of ``scipy.linalg`` (0.3 s on the
    2-core benchmark machine, in every process on the first call of a cached compiled
    function, which loads numba's registries); the kernel uses no BLAS. For that one
    import a stand-in for ``scipy.linalg.cython_blas`` is in ``sys.modules``: numba still
    imports ``scipy`` and checks the BLAS integer width in ``scipy.__config__``, and finds
    BLAS where SciPy is installed (every SciPy numba supports has cython_blas), as
    without the stand-in; the real module is imported where numba uses BLAS (np.dot and
    np.linalg in compiled code ask again when they compile). Nothing is done where
    numba's array functions or SciPy's linear algebra are imported already."""
    name = "scipy.linalg.cython_blas"
    if any(m in sys.modules for m in ("numba.np.arraymath", "scipy.linalg", name)):
        return
    stand_in = _BlasStandIn(name)
    sys.modules[name] = stand_in
    try:
        import numba.np.arraymath  # noqa: F401
    finally:
        if sys.modules.get(name) is stand_in:
            del sys.modules[name]


try:  # pragma: no cover - exercised by whichever environment runs the tests
    if os.environ.get("ESSIZE_NUMBA", "1") == "0":
        raise ImportError("disabled by ESSIZE_NUMBA=0")
    import numba

    _import_arraymath()
    AVAILABLE = True
    _jit = numba.njit(cache=True, nogil=True, error_model="numpy")
    _inline = numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
except ImportError:  # the NumPy reference path only
    AVAILABLE = False

    def _jit(f):
        return f

    _inline = _jit


# the constants of essize.network, passed in by the caller (kept here in one tuple so that
# the kernel is compiled once for all of them)
KINK, REG, LOCAL, TOLA, CHOP, MAXSTEP, MINSP, G_STUB = range(8)

OK, FAILED = 0, 1

# the columns of solve_steps' ``ess_q`` (one row per ESS followed through the steps)
QP, QLO, QHI, QEC, QED, QSL, QE0, QTOL, QEND = range(9)


@_inline
def _soft_relu(x, w):
    """max(x, 0) with its corner rounded over [-w, w] by a parabola: value and slope
    (network._soft_relu)."""
    if x >= w:
        return x, 1.0
    if abs(x) < w:
        return (x + w) ** 2 / (4 * w), (x + w) / (2 * w)
    return 0.0, 0.0


@_inline
def _threshold(v, on_v, droop, cap, sign, kink):
    """Current [A] and slope [S] of a converter beyond a threshold
    (network._threshold_device): sign min(relu(sign (V_on - V)) / R_d, P_cap / V)."""
    ramp, d_ramp = _soft_relu(sign * (on_v - v), kink)
    i_lin = ramp / droop
    vs = max(v, 1.0)
    i_cap = cap / vs
    if i_lin > i_cap:
        return sign * i_cap, -cap / vs**2
    return sign * i_lin, -d_ramp / droop


@_inline
def _capped_sink(v, on_v, droop, cap, kink):
    """P_cap / V^2 [S] where a converter taking power above its threshold is at its cap,
    else 0 (network._capped_sink)."""
    ramp, _ = _soft_relu(v - on_v, kink)
    vs = max(v, 1.0)
    return cap / vs**2 if ramp / droop > cap / vs else 0.0


@_inline
def _currents(v, p, caps, n_s, n_e, n_b, u0, r_s, inv_on, inv_max, inv_droop, e_ch, e_dis,
              e_droop, u_max, u_full, u_zero, g_diag, use_slopes, near, clip, c, i_out,
              d_out):
    """Injected currents I(V) [A] and the slopes dI/dV [S] of every node
    (network._device_currents, law by law; a converter at its cap taking power from the
    line is a candidate for the exact slope as a constant-power load is)."""
    kink = c[KINK]
    g_ground = 0.0
    g_cand = 0.0
    exact_ok = use_slopes and near
    for s in range(n_s):
        ramp, d_ramp = _soft_relu(u0[s] - v[s], kink)
        i_out[s] = ramp / r_s[s]
        d_diode = -d_ramp / r_s[s]
        if inv_on[s] < np.inf:   # an inverter (none: it would add -0.0, changing nothing)
            i_inv, d_inv = _threshold(v[s], inv_on[s], inv_droop[s], inv_max[s], -1.0, kink)
            i_out[s] += i_inv
            sink = _capped_sink(v[s], inv_on[s], inv_droop[s], inv_max[s], kink) \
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
        i_c, d_c = _threshold(v[k], e_ch[e], e_droop[e], caps[e, 0], -1.0, kink)
        i_d, d_d = _threshold(v[k], e_dis[e], e_droop[e], caps[e, 1], 1.0, kink)
        i_out[k] = i_c + i_d
        d_out[k] = d_c + d_d
        if exact_ok:
            g_cand += _capped_sink(v[k], e_ch[e], e_droop[e], caps[e, 0], kink)
    for k in range(n_s + n_e, n_b):
        i_out[k] = 0.0
        d_out[k] = 0.0
    n_tr = len(p)
    span = u_full - u_zero
    for j in range(n_tr):
        k = n_b + j
        vt = v[k]
        pj = p[j]
        vs = max(vt, 1.0)
        load = pj > 0
        if load:
            if vt >= u_full:
                i_out[k] = -pj / vs
                ex = pj / vs**2
                if use_slopes and near and ex < 0.5 * g_diag[j]:
                    g_cand += ex      # a candidate for the exact (negative) slope
                d_out[k] = -ex        # the admittance slope, unless kept exact below
            else:
                frac = min(max((vt - u_zero) / span, 0.0), 1.0)
                i_lim = pj / u_full
                i_out[k] = -i_lim * frac
                d_out[k] = -i_lim / span if vt > u_zero else 0.0
        else:
            chop = pj < 0 and vt > u_max
            i_chop = -pj / vs - c[CHOP] * (vt - u_max)
            silent = chop and i_chop <= 0.0 and clip
            if silent:
                i_out[k] = 0.0
                d_out[k] = 0.0
            elif chop:
                i_out[k] = i_chop
                d_out[k] = pj / vs**2 - c[CHOP]
            else:
                i_out[k] = -pj / vs
                d_out[k] = pj / vs**2
            g_ground += max(-d_out[k], 0.0)
    if g_cand > 0.0 and g_ground > 2.0 * g_cand:
        for s in range(n_s):
            if inv_on[s] < np.inf:
                sink = _capped_sink(v[s], inv_on[s], inv_droop[s], inv_max[s], kink)
                if sink > 0.0:
                    ramp, d_ramp = _soft_relu(u0[s] - v[s], kink)
                    d_out[s] = -d_ramp / r_s[s] + sink
        for e in range(n_e):
            k = n_s + e
            sink = _capped_sink(v[k], e_ch[e], e_droop[e], caps[e, 0], kink)
            if sink > 0.0:
                d_out[k] = sink + _threshold(v[k], e_dis[e], e_droop[e], caps[e, 1], 1.0,
                                             kink)[1]
        for j in range(n_tr):
            k = n_b + j
            pj = p[j]
            vt = v[k]
            if pj > 0 and vt >= u_full:
                vs = max(vt, 1.0)
                ex = pj / vs**2
                if ex < 0.5 * g_diag[j]:
                    d_out[k] = ex


@_jit
def _setup(x, track, xb, order_b, n_b, r_track, c, st, sg, cnt, g_l, g_r, g_dir, sec_a,
           sec_b, sec_g, idle):
    """The chains of one step: per track the trains in chainage order (``st``), their
    segment (``sg``: the number of bonded nodes at or before them), the conductances of
    the sections left and right of each train (``g_l``, ``g_r``; 0 at a dead end), of the
    segments without trains (``g_dir``), and every section as (node, node, conductance)
    for L V and the losses. Returns the number of sections and of idle trains.
    Conductance of a section 1 / (r max(dx, MIN_SPACING_M)) [S]."""
    n_tr = len(x)
    n_sec = 0
    n_idle = 0
    for t in range(2):
        m = 0
        for j in range(n_tr):
            if track[j] == t:
                # insertion by chainage, ties by column (a stable sort)
                q = m
                while q > 0 and x[st[t, q - 1]] > x[j]:
                    st[t, q] = st[t, q - 1]
                    q -= 1
                st[t, q] = j
                m += 1
        cnt[t] = m
        b = 0
        for q in range(m):
            xj = x[st[t, q]]
            while b < n_b and xb[b] <= xj:
                b += 1
            sg[t, q] = b
        for s in range(n_b + 1):
            g_dir[t, s] = 0.0
        q = 0
        for s in range(n_b + 1):
            q2 = q
            while q2 < m and sg[t, q2] == s:
                q2 += 1
            if q2 == q:
                if 0 < s < n_b:
                    g = 1.0 / (r_track * max(xb[s] - xb[s - 1], c[MINSP]))
                    g_dir[t, s] = g
                    sec_a[n_sec], sec_b[n_sec], sec_g[n_sec] = order_b[s - 1], order_b[s], g
                    n_sec += 1
            else:
                for k in range(q, q2):
                    j = st[t, k]
                    if k > q:
                        g_l[j] = g_r[st[t, k - 1]]
                    elif s > 0:
                        g = 1.0 / (r_track * max(x[j] - xb[s - 1], c[MINSP]))
                        g_l[j] = g
                        sec_a[n_sec], sec_b[n_sec], sec_g[n_sec] = order_b[s - 1], n_b + j, g
                        n_sec += 1
                    else:
                        g_l[j] = 0.0
                    if k < q2 - 1:
                        jn = st[t, k + 1]
                        g = 1.0 / (r_track * max(x[jn] - x[j], c[MINSP]))
                        sec_a[n_sec], sec_b[n_sec], sec_g[n_sec] = n_b + j, n_b + jn, g
                        n_sec += 1
                    elif s < n_b:
                        g = 1.0 / (r_track * max(xb[s] - x[j], c[MINSP]))
                        sec_a[n_sec], sec_b[n_sec], sec_g[n_sec] = n_b + j, order_b[s], g
                        n_sec += 1
                    else:
                        g = 0.0
                    g_r[j] = g
            q = q2
    for j in range(n_tr):
        if track[j] != 0 and track[j] != 1:
            idle[n_idle] = j
            n_idle += 1
    return n_sec, n_idle


@_inline
def _matvec(v, n_sec, sec_a, sec_b, sec_g, order_b, idle, n_idle, n_b, g_stub, out):
    """L V [A] (chains.Chains.matvec): what each node sends into the conductors."""
    out[:] = 0.0
    for q in range(n_sec):
        a = sec_a[q]
        b = sec_b[q]
        flow = sec_g[q] * (v[a] - v[b])
        out[a] += flow
        out[b] -= flow
    for q in range(n_idle):
        k = n_b + idle[q]
        stub = g_stub * (v[k] - v[0])
        out[k] += stub
        out[0] -= stub


@_jit
def _losses(v, n_sec, sec_a, sec_b, sec_g, order_b, idle, n_idle, n_b, g_stub):
    """Conductor losses sum g dV^2 [W] (chains.Chains.losses)."""
    total = 0.0
    for q in range(n_sec):
        dv = v[sec_a[q]] - v[sec_b[q]]
        total += sec_g[q] * dv * dv
    stubs = 0.0
    for q in range(n_idle):
        dv = v[n_b + idle[q]] - v[0]
        stubs += dv * dv
    return total + g_stub * stubs


@_inline
def _lin_solve(d, rhs, n_b, order_b, rank0, st, sg, cnt, g_l, g_r, g_dir, idle, n_idle,
               g_stub, y, cp, rd, ru, rl, rr, out):
    """Solve (L + diag(d)) out = rhs: the trains eliminated along each path (Thomas, three
    right-hand sides: its own, unit voltages at its left and right ends), then the
    tridiagonal reduced system on the bonded nodes in chainage order (chains.Chains.solve
    with a tridiagonal instead of a dense reduced solve)."""
    for i in range(n_b):
        k = order_b[i]
        rd[i] = d[k]
        rr[i] = rhs[k]
        ru[i] = 0.0
        rl[i] = 0.0
    for t in range(2):
        m = cnt[t]
        q = 0
        for s in range(n_b + 1):
            q2 = q
            while q2 < m and sg[t, q2] == s:
                q2 += 1
            has_l = s > 0
            has_r = s < n_b
            if q2 == q:
                if has_l and has_r:
                    g = g_dir[t, s]
                    rd[s - 1] += g
                    rd[s] += g
                    ru[s - 1] -= g
                    rl[s - 1] -= g
                continue
            # Thomas along the path q..q2-1 (place k - q), right-hand sides y[j, 0:3]
            for k in range(q, q2):
                j = st[t, k]
                kn = n_b + j
                diag = g_l[j] + g_r[j] + d[kn]
                b0 = rhs[kn]
                b1 = g_l[j] if (k == q and has_l) else 0.0
                b2 = g_r[j] if (k == q2 - 1 and has_r) else 0.0
                off = -g_r[j]               # between this place and the next
                if k > q:
                    jp = st[t, k - 1]
                    offp = -g_r[jp]
                    inv = 1.0 / (diag - offp * cp[jp])
                    cp[j] = off * inv
                    y[j, 0] = (b0 - offp * y[jp, 0]) * inv
                    y[j, 1] = (b1 - offp * y[jp, 1]) * inv
                    y[j, 2] = (b2 - offp * y[jp, 2]) * inv
                else:
                    cp[j] = off / diag
                    y[j, 0] = b0 / diag
                    y[j, 1] = b1 / diag
                    y[j, 2] = b2 / diag
            for k in range(q2 - 2, q - 1, -1):
                j = st[t, k]
                jn = st[t, k + 1]
                y[j, 0] -= cp[j] * y[jn, 0]
                y[j, 1] -= cp[j] * y[jn, 1]
                y[j, 2] -= cp[j] * y[jn, 2]
            jf = st[t, q]
            jl = st[t, q2 - 1]
            if has_l:
                gl = g_l[jf]
                rd[s - 1] += gl - gl * y[jf, 1]
                rr[s - 1] += gl * y[jf, 0]
            if has_r:
                gr = g_r[jl]
                rd[s] += gr - gr * y[jl, 2]
                rr[s] += gr * y[jl, 0]
            if has_l and has_r:
                ru[s - 1] += -g_l[jf] * y[jf, 2]
                rl[s - 1] += -g_r[jl] * y[jl, 1]
            q = q2
    # trains out of service: stubs on bonded node 0
    stub_d = 0.0
    stub_r = 0.0
    for q in range(n_idle):
        kn = n_b + idle[q]
        den = g_stub + d[kn]
        stub_d += g_stub - g_stub * g_stub / den
        stub_r += g_stub * rhs[kn] / den
    rd[rank0] += stub_d
    rr[rank0] += stub_r
    # the reduced tridiagonal system (Thomas; cp reused from index n_tr on)
    for i in range(n_b):
        if i == 0:
            ru[0] = ru[0] / rd[0]
            rr[0] = rr[0] / rd[0]
        else:
            den = rd[i] - rl[i - 1] * ru[i - 1]
            ru[i] = ru[i] / den
            rr[i] = (rr[i] - rl[i - 1] * rr[i - 1]) / den
    for i in range(n_b - 2, -1, -1):
        rr[i] -= ru[i] * rr[i + 1]
    for i in range(n_b):
        out[order_b[i]] = rr[i]
    # back to the trains
    for t in range(2):
        m = cnt[t]
        for k in range(m):
            j = st[t, k]
            s = sg[t, k]
            lv = rr[s - 1] if s > 0 else 0.0
            rv = rr[s] if s < n_b else 0.0
            out[n_b + j] = y[j, 0] + y[j, 1] * lv + y[j, 2] * rv
    for q in range(n_idle):
        kn = n_b + idle[q]
        out[kn] = (rhs[kn] + g_stub * out[0]) / (g_stub + d[kn])


@_inline
def _corner(frac, a_v, dv, theta, width):
    """network._corner_fraction for one node and threshold."""
    a = a_v - theta
    b = (a_v + dv) - theta
    if (a < -width and b > width) or (a > width and b < -width):
        return min(frac, -a / dv)
    return frac


@_jit
def _newton(v, warm, clip, p, caps, tol_v, max_iter, n_s, n_e, n_b, u0, r_s, inv_on,
            inv_max, inv_droop, e_ch, e_dis, e_droop, u_max, u_full, u_zero, c, g_diag,
            v_star, wk):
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
        _matvec(v, n_sec, sec_a, sec_b, sec_g, order_b, idle, n_idle, n_b, g_stub, f)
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
        _lin_solve(dneg, f, n_b, order_b, rank0, st, sg, cnt, g_l, g_r, g_dir, idle,
                   n_idle, g_stub, y, cp, rd, ru, rl, rr, dv)
        # trust region (network._trust_region)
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
        # corner stops (network._stop_at_corners)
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


@_jit
def _drew(v, p, n_b, u_max, chop_s):
    """A chopper burns energy from the line (network._solve_chunk's second pass)."""
    for j in range(len(p)):
        vt = v[n_b + j]
        if p[j] < 0 and vt > u_max and -p[j] / max(vt, 1.0) - chop_s * (vt - u_max) < 0.0:
            return True
    return False


@_inline
def _step_results(t, vt, it, pt, cols, w, n_s, n_e, n_b, u0, r_s, r_loss, inv_eta, kink,
                  mask, trk, out_tr, out_s, out_e, out_b):
    """Every quantity of step t from its node voltages ``vt`` [V] and the devices' currents
    there ``it`` [A], written to the trains' own columns (``cols``): network._results,
    formula by formula (trains' power -I V drawn > 0; resistor p_train - p where braking;
    curtailed p - p_train where drawing; ESS -I V charging > 0; AC side of a substation
    V I_rect + I_rect^2 R_loss + eta_inv V I_inv, with I_rect = relu(U_0 - V) / R)."""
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
        p_train = -it[k] * v
        if not mask or trk[q] == 0 or trk[q] == 1:
            out_tr[0, t, j] = v
        out_tr[1, t, j] = p_train
        out_tr[2, t, j] = max(p_train - pj if pj < 0 else 0.0, 0.0)
        out_tr[3, t, j] = max(pj - p_train if pj > 0 else 0.0, 0.0)
    for s in range(n_s):
        vs = vt[s]
        i_s = it[s]
        i_rect = _soft_relu(u0[s] - vs, kink)[0] / r_s[s]
        i_inv = i_s - i_rect
        out_s[0, t, s] = vs
        out_s[1, t, s] = i_s
        out_s[2, t, s] = vs * i_s
        out_s[3, t, s] = vs * i_rect + i_rect**2 * r_loss[s] + inv_eta[s] * vs * i_inv
    for e in range(n_e):
        out_e[0, t, e] = vt[n_s + e]
        out_e[1, t, e] = -it[n_s + e] * vt[n_s + e]
    for b in range(n_b - n_s - n_e):
        out_b[t, b] = vt[n_s + n_e + b]


@_jit
def solve_steps(x, track, p, width, v, order, src, warm, level, caps, clip, cold, xb,
                order_b, rank0, n_s, n_e, u0, r_s, inv_on, inv_max, inv_droop, e_ch, e_dis,
                e_droop, r_track, u_max, u_full, u_zero, c, tol_v, max_iter, iterations,
                status, losses, seq, ess_q, e_out, r_loss, inv_eta, mask, out_tr, out_s,
                out_e, out_b):
    """Every step of a stack (rows of x, track, p (T, n_trains) [m, -, W]; level (T, 4)
    the floating level where the step floats, else NaN; caps (T, n_e, 2) [W]) as
    network._solve_chunk does it: the Newton iteration from ``v`` (where ``warm``) or
    cold (``cold``), a warm start that fails again cold, then, unless ``clip``, the steps
    whose chopper burnt energy from the line again from there with the limit. Steps are
    taken in the order ``order``; a step with sources ``src`` (two earlier steps, else
    -1) starts from their mean (network._two_pass). ``level`` (T, 4): by caps pattern,
    2 (charging open) + (discharging open).

    A step with ``width[t]`` below the number of trains is solved with only that many
    train nodes (network._solve_compact): its trains in service first, then those out of
    service, each in column order; ``v`` (T, n_bond + max width) [V] holds each step's
    node voltages in that order (the start where ``warm``, overwritten by the solution).
    Fills ``iterations``, ``status`` (OK or FAILED), ``losses`` [W] and every result of
    network._results (:func:`_step_results`) in the trains' own columns: ``out_tr``
    (4, T, n_trains) train voltage (NaN out of service where ``mask``), power drawn,
    resistor, curtailed [V, W]; ``out_s`` (4, T, n_s) substation voltage, current, DC
    and AC power; ``out_e`` (2, T, n_e) ESS voltage and power; ``out_b`` cross bonds' V.

    ``seq[0]`` = 1: every ESS followed through the steps in order
    (network._solve_storage_seq), ``seq[1]`` the step dt [s]; ``ess_q`` (n_e, 9) per ESS:
    P_max [W], E_min, E_max [J], eta_c, eta_d, slack [J], E_0 [J], the lap tolerance [J]
    and (written back) the energy at the end [J] (columns QP .. QEND). Each step's caps
    from the energies at its start (a side open while there is room beyond the slack),
    written to ``caps``; a step where an ESS would overfill (overdraw) is solved again,
    from its solution, with every ESS's powers cut to the room it has left and the
    energies clipped to their bounds (network._solve_with_storage); ``e_out`` (T, n_e)
    the energies at each step's start [J]. With several ESS a step floats at
    ``level[t, 0]`` (its level with every ESS closed) where no ESS takes a current there
    with its caps. ``seq[2]``: the most laps round the window (a periodic window), each
    from where the one before ended, until one ends where it began (every ESS to its lap
    tolerance); a later lap solves a step again (from its solution) only where its caps
    differ from the lap before's and an ESS's current at that solution differs under
    them (:func:`_ess_current`, beyond TOL_A); after a lap in which an ESS touched
    neither bound, the next starts it shifted past the room left to the bound it drifts
    to. Written back: ``seq[3]`` the steps solved in later laps."""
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
            # saturates there and forgets it (as network.simulate_fleet's fixed point)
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
                if (e[i] >= ess_q[i, QHI] - ess_q[i, QSL]
                        or e[i] <= ess_q[i, QLO] + ess_q[i, QSL]):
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
                    cc[i], cd[i] = _open_caps(e[i], ess_q[i])
                    if not was_cut[t] and (cc[i] != caps[t, i, 0] or cd[i] != caps[t, i, 1]):
                        # the same solution where the ESS passes the same current under
                        # both caps (within the solver's balance TOL_A: it solves both)
                        ve = out_e[0, t, i]
                        if abs(_ess_current(ve, cc[i], cd[i], e_ch[i], e_dis[i], e_droop[i],
                                            c[KINK])
                               - _ess_current(ve, caps[t, i, 0], caps[t, i, 1], e_ch[i],
                                              e_dis[i], e_droop[i], c[KINK])) <= c[TOLA]:
                            caps[t, i, 0] = cc[i]
                            caps[t, i, 1] = cd[i]
                    if cc[i] != caps[t, i, 0] or cd[i] != caps[t, i, 1]:
                        same = False
                if same:
                    over_any = False
                    for i in range(n_q):
                        after[i] = _stored_after(e[i], out_e[1, t, i], ess_q[i], dt)
                        over[i] = _outside(after[i], ess_q[i])
                        over_any = over_any or over[i]
                    if not over_any:
                        for i in range(n_q):
                            e[i] = after[i]
                            e_next[t, i] = e[i]
                        continue
                    _cut_caps(caps[t], e, ess_q, n_q, dt)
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
                    caps[t, i, 0], caps[t, i, 1] = _open_caps(e[i], ess_q[i])
            n_sec, n_idle = _setup(xt, trt, xb, order_b, n_b, r_track, c, st, sg, cnt,
                                   g_l, g_r, g_dir, sec_a, sec_b, sec_g, idle)
            geo[0], geo[1], geo[2] = n_sec, n_idle, rank0
            for j in range(w):
                tj = trt[j]
                g_diag[j] = g_l[j] + g_r[j] if (tj == 0 or tj == 1) else g_stub
                pj = pt[j]
                v_star[j] = (0.5 * (u_max + math.sqrt(u_max**2 + 4.0 * max(-pj, 0.0) / c[CHOP]))
                             if pj < 0 else np.inf)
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
                    # closed, it would (level[t, 0], network._floating) only if no ESS
                    # takes a current there with its caps now
                    lv = level[t, 0]
                    for i in range(n_q):
                        if np.isfinite(lv) and abs(_ess_current(
                                lv, ct[i, 0], ct[i, 1], e_ch[i], e_dis[i], e_droop[i],
                                c[KINK])) > c[TOLA]:
                            lv = np.nan
                    lev4[:] = lv
                    levels = lev4
                its, ok_t = _one_step(vt, warm[t] or attempt > 0 or lap > 0, clip, levels,
                                      ct, pt, cold[:n], n_b, u_max, c, args)
                status[t] = OK if ok_t else FAILED
                iterations[t] = its
                losses[t] = _losses(vt, n_sec, sec_a, sec_b, sec_g, order_b, idle, n_idle, n_b,
                                    g_stub)
                _currents(vt, pt, ct, n_s, n_e, n_b, u0, r_s, inv_on, inv_max, inv_droop, e_ch,
                          e_dis, e_droop, u_max, u_full, u_zero, g_diag, False, False, True, c,
                          it, di)
                if n_q == 0 or not ok_t:
                    break
                over_any = False
                for i in range(n_q):
                    after[i] = _stored_after(e[i], -it[n_s + i] * vt[n_s + i], ess_q[i], dt)
                    if attempt == 0:
                        over[i] = _outside(after[i], ess_q[i])
                        over_any = over_any or over[i]
                if over_any:
                    # overfilling (overdrawing): the step again, every ESS's powers cut to
                    # the room it has left (network._solve_with_storage)
                    _cut_caps(ct, e, ess_q, n_q, dt)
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
                          c[KINK], mask, trt, out_tr, out_s, out_e, out_b)
    for i in range(n_q):
        ess_q[i, QEND] = e[i]
    seq[3] = n_later


@_jit
def _one_step(vt, warm, clip, levels, ct, pt, cold, n_b, u_max, c, args):
    """One step from ``vt`` (in place), as network._solve_chunk: (iterations, converged)."""
    pattern = (2 if ct[0, 0] > 0 else 0) + (1 if ct[0, 1] > 0 else 0) if ct.shape[0] else 3
    lev = levels[pattern]
    its = 0
    ok_t = True
    if np.isfinite(lev):
        vt[:] = lev
    else:
        # the Newton iteration from the start given; a warm start that fails again cold
        # (with its own chopper pass, network._solve_chunk's again()); then, unless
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
                if _drew(vt, pt, n_b, u_max, c[CHOP]):
                    again = True
                    break
            if not again:
                break
            cur_warm, cur_clip = True, True
    return its, ok_t


@_inline
def _open_caps(e, q):
    """One ESS's caps at stored energy ``e`` [J] (``q``: its row of solve_steps' ``ess_q``):
    each side open at P_max while there is room (energy) beyond the slack, else 0 [W]."""
    return (q[QP] if e < q[QHI] - q[QSL] else 0.0, q[QP] if e > q[QLO] + q[QSL] else 0.0)


@_inline
def _stored_after(e, pe, q, dt):
    """The energy after a step [J] of ESS power ``pe`` [W] (> 0 charging): eta_c P dt
    stored charging, P dt / eta_d drawn discharging (network._stored_after)."""
    return e + (q[QEC] * pe if pe > 0 else pe / q[QED]) * dt


@_inline
def _outside(after, q):
    """Whether an energy [J] overfills or overdraws the ESS beyond its slack."""
    return after > q[QHI] + q[QSL] or after < q[QLO] - q[QSL]


@_inline
def _cut_caps(ct, e, ess_q, n_q, dt):
    """Every ESS's caps cut to the room it has left (network._solve_with_storage): charge
    min(P_max, (E_max - E) / (eta_c dt)), discharge min(P_max, (E - E_min) eta_d / dt) [W]."""
    for i in range(n_q):
        ct[i, 0] = min(ess_q[i, QP], max(ess_q[i, QHI] - e[i], 0.0) / (ess_q[i, QEC] * dt))
        ct[i, 1] = min(ess_q[i, QP], max(e[i] - ess_q[i, QLO], 0.0) * ess_q[i, QED] / dt)


@_inline
def _ess_current(v, cc, cd, v_ch, v_dis, droop, kink):
    """The ESS's current at voltage ``v`` [V] with charge and discharge caps cc, cd [W]
    (network._device_currents: its two converters, :func:`_threshold`) [A]."""
    return (_threshold(v, v_ch, droop, cc, -1.0, kink)[0]
            + _threshold(v, v_dis, droop, cd, 1.0, kink)[0])


@_jit
def soc_walk(e0, known, known_de, known_ve, cut_caps, p_max, e_min, e_max, eta_c, eta_d,
             dt, slack, v_ch, v_dis, droop, kink, tol_a, caps_out, kind_out, src_out, e_out,
             need_out):
    """The state of charge of one ESS through a window from ``e0`` [J], as
    network._solve_with_storage keeps it, from the solutions of its steps known so far.

    Each step's caps follow from the energy at its start: a side open (at ``p_max`` [W])
    while there is room (energy) beyond ``slack`` [J]: pattern 2 (charging open) +
    (discharging open). A step that would overfill or overdraw the storage is solved with
    both powers cut to the room left (kind 4, caps ``cut_caps``; the energy then lands on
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
        oc = e < e_max - slack
        od = e > e_min + slack
        pat = (2 if oc else 0) + (1 if od else 0)
        cc = p_max if oc else 0.0
        cd = p_max if od else 0.0
        src = -1
        if known[t, pat]:
            src = pat
        else:
            for q in (3, 2, 1, 0):
                if q != pat and known[t, q]:
                    ve = known_ve[t, q]
                    qc = p_max if q >= 2 else 0.0
                    qd = p_max if q % 2 == 1 else 0.0
                    if abs(_ess_current(ve, cc, cd, v_ch, v_dis, droop, kink)
                           - _ess_current(ve, qc, qd, v_ch, v_dis, droop, kink)) <= tol_a:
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
        if after > e_max + slack or after < e_min - slack:
            kind = 4
            cc = min(p_max, max(e_max - e, 0.0) / (eta_c * dt))
            cd = min(p_max, max(e - e_min, 0.0) * eta_d / dt)
            if (known[t, 4] and abs(cut_caps[t, 0] - cc) <= tol
                    and abs(cut_caps[t, 1] - cd) <= tol):
                de = known_de[t, 4]
                src = 4
            else:
                de = eta_c * cc * dt if de > 0 else -cd * dt / eta_d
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


@_jit
def periodic_start(known, known_de, known_ve, cut_caps, p_max, e_min, e_max, eta_c, eta_d,
                   dt, slack, v_ch, v_dis, droop, kink, tol_a, tol, passes):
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
        gain = soc_walk(mid, known, known_de, known_ve, cut_caps, p_max, e_min, e_max,
                        eta_c, eta_d, dt, slack, v_ch, v_dis, droop, kink, tol_a, caps, kind,
                        src, e_s, need) - mid
        if abs(gain) <= tol:
            return mid
        if gain > 0:
            lo = mid
        else:
            hi = mid
    return mid
