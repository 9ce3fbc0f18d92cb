"""The structured linear solves of the network's Newton systems, batched over steps (NumPy)
and per step (compiled), and the dense baseline: two conductor chains (one per track)
through bonded nodes (substations, ESS, cross bonds), with trains in between.

The iteration matrix is J = L + diag(d): L the Laplacian of the conductor sections, d the
devices' slopes. A train node touches only its two neighbours on its chain, so the trains
between two consecutive bonded nodes form a path whose unknowns follow from the two end
voltages by a tridiagonal solve (Thomas algorithm). Eliminating every path leaves a system
on the bonded nodes only (block Gaussian elimination, i.e. the Schur complement):

    x_k = y0_k + yL_k x_L + yR_k x_R          for the trains of a path from L to R,

with y0, yL, yR the path's responses to its own right-hand side and to unit voltages at
its ends (G. H. Golub, C. F. Van Loan, "Matrix Computations", 4th ed., 2013, sec. 4.3.6,
tridiagonal systems; block elimination, sec. 3.2.11). Trains out of service hang off the
first bonded node on a stub and are eliminated the same way. Units: SI (m, S, V, A, W).

- Batched (:class:`Chains`, the NumPy reference): all paths of all steps solved together,
  padded to the longest path; the reduced systems (one per step, as many unknowns as
  bonded nodes) are solved densely. Everything that depends only on the trains'
  positions (the paths, their conductances, the scatter patterns) is prepared once per
  stack of steps in :meth:`Chains.build`, as arrays with the step first, so that the steps
  still iterating are a row selection (:func:`subset`). The same structure gives L V
  (:meth:`Chains.matvec`) and the conductor losses sum g dV^2 (:meth:`Chains.losses`)
  without forming L. The result equals ``np.linalg.solve`` on the dense J (checked in the
  tests).
- Per step (:func:`chain_setup`, :func:`chain_matvec`, :func:`chain_losses`,
  :func:`chain_solve`, compiled for :mod:`essize.network.kernel`): the trains of each
  track sorted along their chain and eliminated path by path, unpadded; the reduced system
  on the bonded nodes, which couples only neighbours in chainage order (each path joins
  two consecutive bonded nodes), is tridiagonal in that order and solved by a second
  Thomas sweep instead of a dense LU.
- Dense (:class:`DenseOps`, :func:`conductance_matrix`): the full G per step and
  ``np.linalg.solve``, the benchmark's baseline and a reference of the tests.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import TYPE_CHECKING

import numpy as np

from essize.network.jit import jit, jit_inline
from essize.network.laws import section_conductance
from essize.network.model import IDLE_TRACK, MIN_SPACING_M

if TYPE_CHECKING:
    from essize.network.model import NetworkModel


@dataclass(frozen=True)
class Chains:
    """The structure of a stack of steps (fixed over the Newton iterations).

    Paths: track * (B + 1) + segment, for 2 (B + 1) paths, plus one dummy path (index
    2 (B + 1)) that trains out of service point to. Arrays with a leading step axis (T)
    are sliced by :func:`subset`; the others are shared.
    """

    n_bond: int
    g_stub: float               # conductance of an idle train's stub [S]
    left: np.ndarray            # (P + 1,) bonded node at a path's left end, -1 for none
    right: np.ndarray           # (P + 1,) bonded node at its right end, -1 for none
    scatter: tuple              # 0/1 matrices (4 (P + 1), B^2), (2 (P + 1), B): the ends
    # per step
    seg: np.ndarray             # (T, n_tr) path of each train (dummy when idle)
    pos: np.ndarray             # (T, n_tr) place of the train in its path (0 when idle)
    idle: np.ndarray            # (T, n_tr) trains out of service
    g_path: np.ndarray          # (T, P + 1, M + 1) conductances along each path [S]
    nodes: np.ndarray           # (T, P + 1, M + 2) node index along each path (0: none)
    last: np.ndarray            # (T, P + 1) place of a path's last train (0 when empty)
    last_section: np.ndarray    # (T, P + 1) its last section (the number of its trains)
    g_l: np.ndarray             # (T, P + 1) conductance of a path's first section [S]
    g_r: np.ndarray             # (T, P + 1) conductance of its last section [S]
    g_l_full: np.ndarray        # (T, P + 1) g_l where the path has trains, else 0
    g_r_full: np.ndarray        # (T, P + 1) g_r where the path has trains, else 0
    direct: np.ndarray          # (T, P + 1) g_l where it has none (one section), else 0
    base_diag: np.ndarray       # (M, T, P + 1) L's diagonal at the trains (1 as padding)
    off: np.ndarray             # (M, T, P + 1) L between places k and k + 1 (0 padding)
    ends: np.ndarray            # (M, 2, T, P + 1) right-hand sides of unit end voltages
    l_node: np.ndarray          # (T, n_tr) bonded node left of each train (0 if none)
    r_node: np.ndarray          # (T, n_tr) and right of it
    l_has: np.ndarray           # (T, n_tr) there is one
    r_has: np.ndarray

    @classmethod
    def build(cls, bond_x: np.ndarray, x: np.ndarray, track: np.ndarray,
              r_ohm_per_m: float, min_spacing_m: float, idle_track: int) -> Chains:
        """The paths of every step. ``x`` [m] and ``track`` (0, 1, or ``idle_track``) per
        step and train; sections shorter than ``min_spacing_m`` count as that long."""
        n_steps, n_tr = x.shape
        n_b = len(bond_x)
        n_paths = 2 * (n_b + 1)
        order_b = np.argsort(bond_x, kind="stable")
        xb = bond_x[order_b]
        idle = track == idle_track
        segment = np.searchsorted(xb, x, side="right")                 # 0 .. B
        seg = np.where(idle, n_paths, track * (n_b + 1) + segment)
        # place within the path: rank by position among trains of the same path
        key = seg * 1e9 + np.where(idle, 0.0, x)
        order = np.argsort(key, axis=1, kind="stable")
        sorted_seg = np.take_along_axis(seg, order, axis=1)
        start = np.ones_like(sorted_seg, dtype=bool)
        start[:, 1:] = sorted_seg[:, 1:] != sorted_seg[:, :-1]
        idx = np.broadcast_to(np.arange(n_tr), (n_steps, n_tr))
        first = np.maximum.accumulate(np.where(start, idx, 0), axis=1)
        pos = np.empty_like(idx)
        np.put_along_axis(pos, order, idx - first, axis=1)
        pos = np.where(idle, 0, pos)
        rows = np.arange(n_steps)[:, None]
        length = np.zeros((n_steps, n_paths + 1), dtype=int)
        np.add.at(length, (np.broadcast_to(rows, seg.shape), seg), 1)
        length[:, n_paths] = 0
        m = max(int(length.max()) if n_tr else 0, 1)
        # the ends of each path
        left = np.full(n_paths + 1, -1)
        right = np.full(n_paths + 1, -1)
        xl = np.full(n_paths + 1, np.nan)
        xr = np.full(n_paths + 1, np.nan)
        for tr in (0, 1):
            for s in range(n_b + 1):
                p = tr * (n_b + 1) + s
                if s > 0:
                    left[p], xl[p] = order_b[s - 1], xb[s - 1]
                if s < n_b:
                    right[p], xr[p] = order_b[s], xb[s]
        # positions and nodes along each path: its left end, the trains, its right end
        px = np.full((n_steps, n_paths + 1, m + 2), np.nan)
        nodes = np.zeros((n_steps, n_paths + 1, m + 2), dtype=int)
        px[:, :, 0] = xl
        nodes[:, :, 0] = np.maximum(left, 0)
        on = ~idle
        tt, jj = np.nonzero(on)
        px[tt, seg[tt, jj], pos[tt, jj] + 1] = x[tt, jj]
        nodes[tt, seg[tt, jj], pos[tt, jj] + 1] = n_b + jj
        paths = np.arange(n_paths + 1)[None, :]
        px[rows, paths, length + 1] = xr[None, :]
        nodes[rows, paths, length + 1] = np.maximum(right, 0)[None, :]
        with np.errstate(invalid="ignore"):
            dx = np.diff(px, axis=2)
        g_path = np.where(np.isfinite(dx), section_conductance(
            np.nan_to_num(dx, nan=1.0), r_ohm_per_m, min_spacing_m), 0.0)
        # the tridiagonal systems of the paths, padded with identity rows; the place
        # along the path first, so that the Thomas sweep runs over contiguous slices
        g_k = np.moveaxis(g_path, 2, 0)                              # (M + 1, T, P + 1)
        inside = np.arange(m)[:, None, None] < length[None]
        base_diag = np.where(inside, g_k[:m] + g_k[1:m + 1], 1.0)
        off = np.zeros((m, n_steps, n_paths + 1))
        if m > 1:
            off[:-1] = np.where(inside[1:], -g_k[1:m], 0.0)
        full = length > 0
        last = np.maximum(length - 1, 0)
        g_l = g_path[:, :, 0]
        g_r = np.take_along_axis(g_path, length[:, :, None], axis=2)[:, :, 0]
        ends = np.zeros((m, 2, n_steps, n_paths + 1))
        ends[0, 0] = np.where(full, g_l, 0.0)
        ends[last, 1, rows, paths] = np.where(full, g_r, 0.0)
        # which reduced-system entries each path's ends feed
        a, c = left, right
        a0, c0 = np.maximum(a, 0), np.maximum(c, 0)
        both = (a >= 0) & (c >= 0)
        scatter = (np.concatenate([_scatter(a0 * n_b + a0, n_b * n_b) * (a >= 0)[:, None],
                                   _scatter(c0 * n_b + c0, n_b * n_b) * (c >= 0)[:, None],
                                   _scatter(a0 * n_b + c0, n_b * n_b) * both[:, None],
                                   _scatter(c0 * n_b + a0, n_b * n_b) * both[:, None]]),
                   np.concatenate([_scatter(a0, n_b) * (a >= 0)[:, None],
                                   _scatter(c0, n_b) * (c >= 0)[:, None]]))
        return cls(n_b, section_conductance(min_spacing_m, r_ohm_per_m, min_spacing_m),
                   left, right, scatter,
                   seg, pos, idle, g_path, nodes, last, length[:, :n_paths + 1], g_l, g_r,
                   np.where(full, g_l, 0.0), np.where(full, g_r, 0.0),
                   np.where(full, 0.0, g_l), base_diag, off,
                   ends, np.maximum(left[seg], 0), np.maximum(right[seg], 0),
                   left[seg] >= 0, right[seg] >= 0)

    @property
    def train_diag(self) -> np.ndarray:
        """L's diagonal at the trains (T, n_tr) [S]: the conductances of the two sections
        each train joins (its stub when idle)."""
        g = np.take_along_axis(self.g_path.reshape(len(self.seg), -1),
                               self.seg * self.g_path.shape[2] + self.pos, axis=1)
        g2 = np.take_along_axis(self.g_path.reshape(len(self.seg), -1),
                                self.seg * self.g_path.shape[2] + self.pos + 1, axis=1)
        return np.where(self.idle, self.g_stub, g + g2)

    def matvec(self, v: np.ndarray) -> np.ndarray:
        """L V (T, n) [A]: the current each node sends into the conductors at voltages V."""
        n_steps = len(v)
        vp = np.take_along_axis(v, self.nodes.reshape(n_steps, -1), axis=1).reshape(
            self.nodes.shape)
        flow = self.g_path * (vp[:, :, :-1] - vp[:, :, 1:])   # from place k to k + 1 [A]
        width = flow.shape[2]
        flat = flow.reshape(n_steps, -1)
        here = self.seg * width + self.pos
        # a train sends flow[k + 1] to the right and -flow[k] to the left (none if idle:
        # its dummy path carries no flow)
        trains = (np.take_along_axis(flat, here + 1, axis=1)
                  - np.take_along_axis(flat, here, axis=1))
        ends = np.concatenate([flow[:, :, 0], -np.take_along_axis(
            flow, self.last_section[:, :, None], axis=2)[:, :, 0]], axis=1)
        bonded = ends @ self.scatter[1]
        stub = np.where(self.idle, self.g_stub * (v[:, self.n_bond:] - v[:, :1]), 0.0)
        bonded[:, 0] -= stub.sum(axis=1)
        return np.concatenate([bonded, trains + stub], axis=1)

    def losses(self, v: np.ndarray) -> np.ndarray:
        """Conductor losses sum g dV^2 (T,) [W], from the voltage differences."""
        n_steps = len(v)
        vp = np.take_along_axis(v, self.nodes.reshape(n_steps, -1), axis=1).reshape(
            self.nodes.shape)
        dv = vp[:, :, :-1] - vp[:, :, 1:]
        stub = np.where(self.idle, v[:, self.n_bond:] - v[:, :1], 0.0)
        return (self.g_path * dv * dv).sum(axis=(1, 2)) + self.g_stub * (stub * stub).sum(1)

    def solve(self, d: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        """Solve (L + diag(d)) x = rhs for every step; d, rhs (T, B + n_tr)."""
        n_steps = d.shape[0]
        n_b = self.n_bond
        rows = np.arange(n_steps)[:, None]
        db, rb = d[:, :n_b], rhs[:, :n_b]
        dt, rt = d[:, n_b:], rhs[:, n_b:]
        on = ~self.idle
        m, _, n_p = self.base_diag.shape
        diag = self.base_diag.copy()
        diag[self.pos, rows, self.seg] += np.where(on, dt, 0.0)
        b = np.empty((m, 3, n_steps, n_p))
        b[:, 1:] = self.ends
        b[:, 0] = 0.0
        b[self.pos, 0, rows, self.seg] = np.where(on, rt, 0.0)
        y = _thomas(diag.reshape(m, -1), self.off.reshape(m, -1),
                    b.reshape(m, 3, -1)).reshape(m, 3, n_steps, n_p)
        # reduced system on the bonded nodes: each path adds its end sections to the
        # diagonal and, eliminated, its responses (a path without trains is one section)
        first = y[0]                                                         # (3, T, P + 1)
        lastv = y[self.last, :, rows, np.arange(n_p)[None, :]]               # (T, P + 1, 3)
        g_l, g_r = self.g_l_full, self.g_r_full        # zero where the path has no trains
        direct = self.direct
        s_red, s_rhs = self.scatter
        coef = np.concatenate([self.g_l - g_l * first[1], self.g_r - g_r * lastv[..., 2],
                               -direct - g_l * first[2], -direct - g_r * lastv[..., 1]],
                              axis=1)
        red = coef @ s_red
        bi = np.arange(n_b)
        red[:, bi * n_b + bi] += db
        rr = rb + np.concatenate([g_l * first[0], g_r * lastv[..., 0]], axis=1) @ s_rhs
        red = red.reshape(n_steps, n_b, n_b)
        # trains out of service: stubs on bonded node 0
        gs = self.g_stub
        den = np.where(self.idle, gs + dt, 1.0)
        red[:, 0, 0] += np.where(self.idle, gs - gs * gs / den, 0.0).sum(axis=1)
        rr[:, 0] += np.where(self.idle, gs * rt / den, 0.0).sum(axis=1)
        xb = np.linalg.solve(red, rr[:, :, None])[:, :, 0]
        # back to the trains
        yy = y[self.pos, :, rows, self.seg]                                  # (T, n_tr, 3)
        lv = np.where(self.l_has, np.take_along_axis(xb, self.l_node, axis=1), 0.0)
        rv = np.where(self.r_has, np.take_along_axis(xb, self.r_node, axis=1), 0.0)
        xt = yy[..., 0] + yy[..., 1] * lv + yy[..., 2] * rv
        xt = np.where(self.idle, (rt + gs * xb[:, :1]) / den, xt)
        return np.concatenate([xb, xt], axis=1)


_SHARED = ("n_bond", "g_stub", "left", "right", "scatter")
_STEP_AXIS = {"base_diag": 1, "off": 1, "ends": 2}     # the others have steps first


def _scatter(index: np.ndarray, size: int) -> np.ndarray:
    """0/1 matrix (len(index), size) that adds entry k into column index[k]."""
    out = np.zeros((len(index), size))
    out[np.arange(len(index)), index] = 1.0
    return out


def _thomas(diag: np.ndarray, off: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """Symmetric tridiagonal solves (Thomas algorithm) along the first axis: diag (M, N),
    off (M, N) (off[k] between places k and k + 1), rhs (M, R, N) with R right-hand sides;
    N independent systems (contiguous rows, so each elimination step is one vector op)."""
    m = diag.shape[0]
    cp = np.empty_like(diag)
    dp = np.empty_like(rhs)
    cp[0] = off[0] / diag[0]
    dp[0] = rhs[0] / diag[0]
    for k in range(1, m):
        inv = 1.0 / (diag[k] - off[k - 1] * cp[k - 1])
        cp[k] = off[k] * inv
        dp[k] = (rhs[k] - off[k - 1] * dp[k - 1]) * inv
    for k in range(m - 2, -1, -1):
        dp[k] -= cp[k] * dp[k + 1]
    return dp


def subset(chains: Chains | DenseOps, rows: np.ndarray) -> Chains | DenseOps:
    """The structure of some of the steps (row indices or a boolean mask)."""
    if isinstance(chains, DenseOps):
        return DenseOps(chains.g[rows], chains.n_bond)
    out = {}
    for f in fields(Chains):
        a = getattr(chains, f.name)
        out[f.name] = (a if f.name in _SHARED
                       else np.compress(rows, a, axis=_STEP_AXIS.get(f.name, 0))
                       if rows.dtype == bool
                       else np.take(a, rows, axis=_STEP_AXIS.get(f.name, 0)))
    return Chains(**out)


@dataclass(frozen=True)
class DenseOps:
    """The conductor Laplacian as dense matrices G (T, n, n): the baseline of the
    benchmark and the reference of the tests, with the interface of
    :class:`Chains`."""

    g: np.ndarray
    n_bond: int

    @property
    def train_diag(self) -> np.ndarray:
        """G's diagonal at the trains (T, n_tr) [S]."""
        return np.einsum("tii->ti", self.g)[:, self.n_bond:]

    def matvec(self, v: np.ndarray) -> np.ndarray:
        return np.einsum("tij,tj->ti", self.g, v)

    def losses(self, v: np.ndarray) -> np.ndarray:
        dvv = v[:, :, None] - v[:, None, :]
        return -0.5 * np.einsum("tij,tij->t", self.g, dvv * dvv)

    def solve(self, d: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        n = self.g.shape[1]
        jac = self.g.copy()
        jac[:, np.arange(n), np.arange(n)] += d
        return np.linalg.solve(jac, rhs[:, :, None])[:, :, 0]


def conductance_matrix(model: NetworkModel, x: np.ndarray, track: np.ndarray) -> np.ndarray:
    """G (steps, n, n): conductor chains of both tracks through the substation nodes."""
    n_steps, n_tr = x.shape
    n_sub = model.n_bond
    n = n_sub + n_tr
    g_mat = np.zeros((n_steps, n * n))
    rows = np.arange(n_steps)[:, None]
    for tr in (0, 1):
        pos = np.concatenate([np.broadcast_to(model.bond_x_m, (n_steps, n_sub)),
                              np.where(track == tr, x, np.inf)], axis=1)  # idle: on none
        order = np.argsort(pos, axis=1, kind="stable")
        sorted_pos = np.take_along_axis(pos, order, axis=1)
        a, b = order[:, :-1], order[:, 1:]
        with np.errstate(invalid="ignore"):  # inf - inf: nodes not on this track
            dx = np.diff(sorted_pos, axis=1)
        valid = np.isfinite(dx)
        g = np.where(valid, section_conductance(np.where(valid, dx, 1.0),
                                                model.r_track_ohm_per_m, MIN_SPACING_M), 0.0)
        for i, j, sign in ((a, a, 1.0), (b, b, 1.0), (a, b, -1.0), (b, a, -1.0)):
            np.add.at(g_mat, (np.broadcast_to(rows, i.shape), i * n + j), sign * g)
    # trains out of service (track IDLE_TRACK) hang off the first substation on a stub of
    # MIN_SPACING_M: they carry no current and do not sit in series in a chain
    g_stub = section_conductance(MIN_SPACING_M, model.r_track_ohm_per_m, MIN_SPACING_M)
    idle = np.where(track == IDLE_TRACK, g_stub, 0.0)
    k = n_sub + np.arange(n_tr)
    g_mat[:, k * n + k] += idle
    g_mat[:, 0] += idle.sum(axis=1)
    g_mat[:, k] -= idle
    g_mat[:, k * n] -= idle
    return g_mat.reshape(n_steps, n, n)


# --------------------------------------------------------------------------------------
# per step, compiled (essize.network.kernel)


@jit
def chain_setup(  # noqa: C901 - one pass over the chains, kept whole for the compiler
        x, track, xb, order_b, n_b, r_track, min_m, st, sg, cnt, g_l, g_r, g_dir, sec_a,
        sec_b, sec_g, idle):
    """The chains of one step: per track the trains in chainage order (``st``), their
    segment (``sg``: the number of bonded nodes at or before them), the conductances of
    the sections left and right of each train (``g_l``, ``g_r``; 0 at a dead end), of the
    segments without trains (``g_dir``), and every section as (node, node, conductance)
    for L V and the losses. Returns the number of sections and of idle trains.
    Conductance of a section: :func:`~essize.network.laws.section_conductance` [S]."""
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
                    g = section_conductance(xb[s] - xb[s - 1], r_track, min_m)
                    g_dir[t, s] = g
                    sec_a[n_sec], sec_b[n_sec], sec_g[n_sec] = order_b[s - 1], order_b[s], g
                    n_sec += 1
            else:
                for k in range(q, q2):
                    j = st[t, k]
                    if k > q:
                        g_l[j] = g_r[st[t, k - 1]]
                    elif s > 0:
                        g = section_conductance(x[j] - xb[s - 1], r_track, min_m)
                        g_l[j] = g
                        sec_a[n_sec], sec_b[n_sec], sec_g[n_sec] = order_b[s - 1], n_b + j, g
                        n_sec += 1
                    else:
                        g_l[j] = 0.0
                    if k < q2 - 1:
                        jn = st[t, k + 1]
                        g = section_conductance(x[jn] - x[j], r_track, min_m)
                        sec_a[n_sec], sec_b[n_sec], sec_g[n_sec] = n_b + j, n_b + jn, g
                        n_sec += 1
                    elif s < n_b:
                        g = section_conductance(xb[s] - x[j], r_track, min_m)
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


@jit_inline
def chain_matvec(v, n_sec, sec_a, sec_b, sec_g, order_b, idle, n_idle, n_b, g_stub, out):
    """L V [A] (:meth:`Chains.matvec`): what each node sends into the conductors."""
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


@jit
def chain_losses(v, n_sec, sec_a, sec_b, sec_g, order_b, idle, n_idle, n_b, g_stub):
    """Conductor losses sum g dV^2 [W] (:meth:`Chains.losses`)."""
    total = 0.0
    for q in range(n_sec):
        dv = v[sec_a[q]] - v[sec_b[q]]
        total += sec_g[q] * dv * dv
    stubs = 0.0
    for q in range(n_idle):
        dv = v[n_b + idle[q]] - v[0]
        stubs += dv * dv
    return total + g_stub * stubs


@jit_inline
def chain_solve(  # noqa: C901 - the elimination of one step, kept whole for the compiler
        d, rhs, n_b, order_b, rank0, st, sg, cnt, g_l, g_r, g_dir, idle, n_idle, g_stub, y,
        cp, rd, ru, rl, rr, out):
    """Solve (L + diag(d)) out = rhs: the trains eliminated along each path (Thomas, three
    right-hand sides: its own, unit voltages at its left and right ends), then the
    tridiagonal reduced system on the bonded nodes in chainage order (:meth:`Chains.solve`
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
