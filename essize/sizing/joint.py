"""The substations' metered peaks in the network-consistent program: the sites' programs
joined into one.

A demand charge is paid on each substation's metered peak: the highest mean of the power
it draws at its AC side over a metering interval (``sizing.demand_interval_min``, 15 min
by default), as :func:`essize.results.metered_peaks_kw` measures it. Devices at several
sites lower the same substation's draw (or raise it: power taken from a powering train is
drawn again), so with a demand charge the sites' programs of the loop
(:class:`essize.sizing.SiteProgram` with the network's values,
:mod:`essize.sizing.coupling`) are solved as one, joined by a peak P_j per substation j
[MW]:

    minimise   sum_i objective_i + demand_charge x sum_j P_j
    subject to every site's constraints, and for every metering interval m of every window
               P_j >= mean_m(B_j) - mean_m(alpha_j A + delta_j G)

- B_jt: the power substation j draws at its AC side at step t in the network the values
  are measured against (no devices; ESS sites bonded) [MW];
- A_t = sum_i (c_it + x_it), G_t = sum_i d_it: what all sites absorb and discharge [MW];
- alpha_jt, delta_jt: substation j's part of the step's values, from the probe's fall in
  its draw dD_jt: dD_jt / A_t at a step that only absorbs, dD_jt / G_t at one that only
  discharges; at a step with both, the discharge gets the step's value delta_t in the
  share dD_jt / dD_t of the whole fall and the absorption the rest (as
  :func:`essize.sizing.probe.step_factors` splits dD_t).

Metering intervals start every quarter of an interval (the meter's clock is not known) and
wrap around a repeating window (:func:`essize.sizing.windows.interval_matrix`). Exact
reduction: an interval whose mean even with the largest change the probe's flows allow
(|alpha_j| A + |delta_j| G over it; the program's flows are at most the probe's) stays
below the substation's highest mean less its largest change cannot hold the peak, and is
left out. The predicted fall of the metered peaks is sum_j (max_m mean_m(B_j) - P_j) [MW],
signed (a plan that raises a peak pays for it), and is valued at the demand charge.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cvxpy as cp
import numpy as np
import scipy.sparse as sp

from essize.sizing.economics import Economics
from essize.sizing.program import Bounds, SiteProgram, solve_problem
from essize.sizing.solution import SiteSolution
from essize.sizing.windows import interval_matrix

FLOW_EPS_MW = 1e-5      # flows below this are no flow [MW] (as probe.FLOW_EPS_W)


@dataclass(frozen=True)
class MeterWindow:
    """One window of the substations' draws and their step values (see the module
    docstring), every array (steps x substations) in MW or per MW."""

    base_mw: np.ndarray
    alpha: np.ndarray
    delta: np.ndarray
    reach_mw: np.ndarray       # |alpha| A + |delta| G of the probe: the largest change
    dt_s: float
    periodic: bool


def meter_window(base_w: np.ndarray, probe_w: np.ndarray, absorbed_w: np.ndarray,
                 discharged_w: np.ndarray, delta_t: np.ndarray, dt_s: float,
                 periodic: bool) -> MeterWindow:
    """A window's meter data from the substations' AC power [W] (steps x substations)
    without devices (``base_w``) and with the probe (``probe_w``), the probe's absorbed
    and discharged power summed over its sites [W] and the step's discharge values
    ``delta_t`` [-] (:func:`essize.sizing.probe.step_factors`)."""
    d_sub = np.maximum(base_w, 0.0) - np.maximum(probe_w, 0.0)       # dD_jt [W]
    a, g = absorbed_w > FLOW_EPS_MW * 1e6, discharged_w > FLOW_EPS_MW * 1e6
    alpha, delta = np.zeros_like(d_sub), np.zeros_like(d_sub)
    only_a, only_g, both = a & ~g, g & ~a, a & g
    alpha[only_a] = d_sub[only_a] / absorbed_w[only_a, None]
    delta[only_g] = d_sub[only_g] / discharged_w[only_g, None]
    if both.any():
        fall = d_sub[both].sum(axis=1, keepdims=True)
        share = np.divide(d_sub[both], fall, out=np.zeros_like(d_sub[both]),
                          where=np.abs(fall) > FLOW_EPS_MW * 1e6)
        delta[both] = delta_t[both, None] * share
        alpha[both] = (d_sub[both] - delta[both] * discharged_w[both, None]) \
            / absorbed_w[both, None]
    reach = (np.abs(alpha) * absorbed_w[:, None] + np.abs(delta) * discharged_w[:, None])
    return MeterWindow(np.maximum(base_w, 0.0) / 1e6, alpha, delta, reach / 1e6, dt_s,
                       periodic)


def _rows(meters: Sequence[MeterWindow], interval_s: float
          ) -> tuple[list[tuple[int, int, sp.csr_matrix]], np.ndarray, np.ndarray,
                     np.ndarray]:
    """The intervals that can hold a peak: per (window, substation) its interval-mean
    matrix over the window's steps, and per row the baseline mean [MW] and the
    substation; the baseline metered peaks [MW]."""
    n_sub = meters[0].base_mw.shape[1]
    means = []
    for m in meters:
        n = max(1, round(interval_s / m.dt_s))
        mat = interval_matrix(len(m.base_mw), n, m.periodic)
        means.append((mat, mat @ m.base_mw, mat @ m.reach_mw))
    peak0 = np.max([b.max(axis=0) for _, b, _ in means], axis=0)
    floor = np.max([(b - r).max(axis=0) for _, b, r in means], axis=0)
    blocks, base, sub = [], [], []
    for w, (mat, b, r) in enumerate(means):
        for j in range(n_sub):
            keep = np.flatnonzero(b[:, j] + r[:, j] >= floor[j] - 1e-12)
            if len(keep):
                blocks.append((w, j, mat[keep]))
                base.append(b[keep, j])
                sub.append(np.full(len(keep), j))
    return blocks, np.concatenate(base), np.concatenate(sub), peak0


def _site_terms(program: SiteProgram, blocks: list[tuple[int, int, sp.csr_matrix]],
                meters: Sequence[MeterWindow], n_rows: int
                ) -> tuple[sp.csr_matrix, sp.csr_matrix]:
    """A site's (rows x absorbing steps) and (rows x discharging steps) matrices: each
    interval mean's fall per MW the site absorbs or discharges at its kept steps."""
    d = program.data
    i_s, i_d = program.steps.surplus_index, program.steps.demand_index
    n_s, n_d = program.shape
    parts: dict[str, list[tuple[np.ndarray, np.ndarray, np.ndarray]]] = {"a": [], "g": []}
    firsts, steps = d.windows["first"].to_numpy(), d.windows["steps"].to_numpy()
    offset = 0
    for w, j, mat in blocks:
        if steps[w]:
            k = np.arange(firsts[w], firsts[w] + steps[w])
            t = d.step_of[k]
            sur = d.surplus_kw[k] > 0
            for kind, mask, cols, factor in (("a", sur, i_s, meters[w].alpha),
                                             ("g", ~sur, i_d, meters[w].delta)):
                if not mask.any():
                    continue
                coef = mat[:, t[mask]] @ sp.diags(factor[t[mask], j])
                coo = coef.tocoo()
                keep = coo.data != 0.0
                parts[kind].append((coo.row[keep] + offset,
                                    np.searchsorted(cols, k[mask])[coo.col[keep]],
                                    coo.data[keep]))
        offset += mat.shape[0]

    def build(kind: str, n_cols: int) -> sp.csr_matrix:
        if not parts[kind]:
            return sp.csr_matrix((n_rows, n_cols))
        r, c, v = (np.concatenate([p[i] for p in parts[kind]]) for i in range(3))
        return sp.csr_matrix((v, (r, c)), shape=(n_rows, n_cols))

    return build("a", n_s), build("g", n_d)


@dataclass
class JointProgram:
    """The sites' programs joined by the substations' metered peaks (module docstring),
    built once; :meth:`solve` sets each site's parameters and bounds."""

    programs: list[SiteProgram]
    meters: Sequence[MeterWindow]
    interval_s: float

    def __post_init__(self) -> None:
        blocks, base, sub, peak0 = _rows(self.meters, self.interval_s)
        n_rows, n_sub = len(base), len(peak0)
        peak = cp.Variable(n_sub, nonneg=True, name="metered_peak")
        self._charge = cp.Parameter(nonneg=True, name="demand_charge")
        pick = sp.csr_matrix((np.ones(n_rows), (np.arange(n_rows), sub)),
                             shape=(n_rows, n_sub))
        fall = 0
        for p in self.programs:
            a_mat, g_mat = _site_terms(p, blocks, self.meters, n_rows)
            if a_mat.nnz:
                fall = fall + a_mat @ p.flows[0]
            if g_mat.nnz and p.flows[1] is not None:
                fall = fall + g_mat @ p.flows[1]
        cons = [c for p in self.programs for c in p.problem.constraints]
        cons.append(pick @ peak + fall >= base)
        objective = sum(p.problem.objective.expr for p in self.programs) \
            + self._charge * cp.sum(peak)
        self.problem = cp.Problem(cp.Minimize(objective), cons)
        self._peak, self._peak0 = peak, peak0

    def solve(self, econ: Economics, allow: Sequence[tuple[bool, bool]],
              bounds: Sequence[Bounds | None], solver: str, label: str
              ) -> tuple[dict[str, SiteSolution], float]:
        """Every site's solution and the predicted fall of the substations' metered peaks,
        summed [kW]; ``allow``: per site whether it may get an ESS and an inverter."""
        for p, (ess, inv), b in zip(self.programs, allow, bounds, strict=True):
            p.prepare(econ, ess, inv, b)
        self._charge.value = econ.demand_charge
        status, elapsed = solve_problem(self.problem, solver, label)
        sols = {p.data.site: p.solution(econ, status, elapsed, self.problem)
                for p in self.programs}
        fall_kw = 1e3 * float(np.sum(self._peak0 - self._peak.value))
        return sols, fall_kw


def solve_joint(programs: list[SiteProgram], meters: Sequence[MeterWindow],
                interval_s: float, econ: Economics, allow: Sequence[tuple[bool, bool]],
                bounds_sets: Sequence[Sequence[Bounds | None]], solver: str, label: str
                ) -> list[tuple[dict[str, SiteSolution], float]]:
    """The joint program built once and solved once per entry of ``bounds_sets`` (per site
    its bounds)."""
    joint = JointProgram(programs, meters, interval_s)
    return [joint.solve(econ, allow, bounds, solver, label) for bounds in bounds_sets]
