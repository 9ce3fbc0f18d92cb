"""The structured linear solve (essize.network.linsolve) against a dense solve of the same
matrix."""

import numpy as np
import pytest

from essize import network as net
from essize.network import stacks
from essize.network.linsolve import Chains, conductance_matrix, subset

RTOL = 1e-10  # both are direct solves of a well-conditioned system: rounding only


def _model(n_sub: int, rng: np.random.Generator) -> net.NetworkModel:
    return net.NetworkModel(
        names=tuple(f"S{i}" for i in range(n_sub)), x_m=np.sort(rng.uniform(0, 27000, n_sub)),
        u0_v=np.full(n_sub, 790.0), r_ohm=np.full(n_sub, 0.033),
        inv_on_v=np.full(n_sub, np.inf), inv_max_w=np.zeros(n_sub),
        inv_droop_ohm=np.ones(n_sub), r_track_ohm_per_m=0.048e-3, u_regen_max_v=900.0,
        u_full_v=500.0, u_zero_v=400.0)


@pytest.mark.parametrize("n_sub", [1, 2, 10])
@pytest.mark.parametrize("seed", [0, 1])
def test_chain_solve_equals_dense_solve(n_sub: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    n_steps, n_tr = 50, 30
    m = _model(n_sub, rng)
    x = rng.uniform(-500, 27500, (n_steps, n_tr))
    x[:, :3] = m.x_m[0]                                 # trains exactly at a bonded node
    track = rng.integers(0, 3, (n_steps, n_tr))         # 2 = out of service
    g = conductance_matrix(m, x, track)
    n = n_sub + n_tr
    d = rng.uniform(0.1, 50.0, (n_steps, n))
    rhs = rng.normal(0.0, 100.0, (n_steps, n))
    jac = g.copy()
    jac[:, np.arange(n), np.arange(n)] += d
    dense = np.linalg.solve(jac, rhs[:, :, None])[:, :, 0]
    chains = Chains.build(m.bond_x_m, x, track, m.r_track_ohm_per_m, net.MIN_SPACING_M,
                          net.IDLE_TRACK)
    np.testing.assert_allclose(chains.solve(d, rhs), dense, rtol=RTOL,
                               atol=RTOL * np.abs(dense).max())
    rows = np.arange(0, n_steps, 3)
    np.testing.assert_allclose(subset(chains, rows).solve(d[rows], rhs[rows]), dense[rows],
                               rtol=RTOL, atol=RTOL * np.abs(dense).max())
    # L V and the losses sum g dV^2 from the paths, against the dense G
    v = rng.normal(750.0, 40.0, (n_steps, n))
    lv = np.einsum("tij,tj->ti", g, v)
    np.testing.assert_allclose(chains.matvec(v), lv, rtol=RTOL,
                               atol=RTOL * np.abs(g).max() * np.abs(v).max())
    dvv = v[:, :, None] - v[:, None, :]
    np.testing.assert_allclose(chains.losses(v), -0.5 * np.einsum("tij,tij->t", g, dvv**2),
                               rtol=RTOL)
    np.testing.assert_allclose(chains.train_diag, np.einsum("tii->ti", g)[:, n_sub:],
                               rtol=RTOL)


def test_dense_and_chain_newton_agree() -> None:
    """The Newton iteration gives the same network with either linear solver (the example
    metro's early service, steps at 1 s)."""
    from essize.config import load_study
    from essize.timetable import timetable
    from tests.helpers import PAPER

    study = load_study(PAPER.parent / "example-metro.yaml")
    model = net.NetworkModel.from_study(study)
    fleet = timetable(study).fleets["early"]
    on = np.isfinite(fleet.km)
    x = np.where(on, fleet.km * 1e3, model.x_m[0])[:120]
    track = np.where(on, np.where(fleet.direction < 0, 1, 0), net.IDLE_TRACK)[:120]
    p = np.where(on, fleet.p_elec_kw * 1e3, 0.0)[:120]
    fast = stacks.solve_chunk(model, x, track, p, 1e-6, 100, 0, None, None,
                              compiled=net.Solver().compiled)
    slow = stacks.solve_chunk(model, x, track, p, 1e-6, 100, 0, None, None, compiled=False,
                              dense=True)
    np.testing.assert_allclose(fast.v_train_v, slow.v_train_v, rtol=1e-9)
    np.testing.assert_allclose(fast.p_sub_w, slow.p_sub_w, rtol=1e-6, atol=1e-3)
