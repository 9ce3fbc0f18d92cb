"""The compiled per-step network kernel (essize.network.kernel, Solver(compiled=True))
against the batched NumPy iteration it replaces (Solver(compiled=False)), and the storage
paths (one ESS: storage.solve_storage_one; several: every state of charge followed step by
step) against the general storage solver: random stacks with every device, the example
metro's day, saturating storage, a cyclic state of charge (one ESS and four) and a long
low-voltage event that empties the storage part-way through.

The solver stops when a step's largest update is below 1e-6 V; both paths run the same
iteration (the same laws, decisions and warm starts), so their voltages agree to rounding:
compared to 1e-9 V. The storage paths solve the same steps from different starts, so they
agree to the solver's tolerance (1e-6 V; energies to 1e-9 of the capacity). Both paths
compute every device law by the same functions (essize.network.laws): checked on the
source of the package.
"""

from __future__ import annotations

import ast
import dataclasses
from pathlib import Path

import numpy as np
import pytest

from essize import network
from essize.config import load_study, study_with
from essize.errors import ConvergenceError
from essize.network import (
    NetworkModel,
    Solver,
    jit,
    kernel,
    laws,
    newton,
    simulate_fleet,
    solve,
    stacks,
    storage,
)
from essize.timetable import timetable
from tests.helpers_line import EXAMPLE
from tests.helpers_network import ess_model, two_substations

pytestmark = pytest.mark.skipif(not jit.AVAILABLE,
                                reason="numba is not installed: no compiled kernel")

V_SAME = 1e-9        # the same iteration: rounding only [V]
V_SOLVER = 1e-6      # the same solutions from different starts [V]


# (without numba the module is skipped, and no compiled Solver can be made)
COMPILED, REFERENCE = Solver(compiled=jit.AVAILABLE), Solver(compiled=False)


def both(fn):
    """``fn(solver)`` with the compiled kernel and with the NumPy reference."""
    return fn(COMPILED), fn(REFERENCE)


def _random_model(rng: np.random.Generator, n_sub: int, reversible: bool,
                  ess: bool) -> NetworkModel:
    x = np.sort(rng.uniform(0.0, 20000.0, n_sub))
    m = NetworkModel(
        names=tuple(f"S{i}" for i in range(n_sub)), x_m=x,
        u0_v=rng.uniform(780.0, 800.0, n_sub), r_ohm=rng.uniform(0.02, 0.05, n_sub),
        inv_on_v=np.where(rng.random(n_sub) < 0.5, 830.0, np.inf) if reversible
        else np.full(n_sub, np.inf),
        inv_max_w=np.full(n_sub, 1e6 if reversible else 0.0),
        inv_droop_ohm=np.full(n_sub, 0.1), r_track_ohm_per_m=3e-5, u_regen_max_v=900.0,
        u_full_v=500.0, u_zero_v=400.0, cross_bond_x_m=np.array([x[0] + 700.0]))
    if ess:
        m = dataclasses.replace(m, ess=ess_model([x[-1] - 1500.0, x[0]], p_max_w=1e6,
                                                 e_max_kwh=5.0, v_ch=840.0, v_dis=720.0))
    return m


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize(("reversible", "ess"), [(False, False), (True, False), (True, True)])
def test_kernel_equals_the_numpy_iteration_on_random_stacks(seed: int, reversible: bool,
                                                            ess: bool) -> None:
    """Random trains (some out of service, some exactly at a bonded node, some beyond the
    end substations) drawing up to 2 MW or braking up to 2 MW: every node voltage and the
    iteration counts equal the reference's; energy balances close on both."""
    rng = np.random.default_rng(seed)
    m = _random_model(rng, 4, reversible, ess)
    n_steps, n_tr = 300, 8
    x = rng.uniform(-800.0, 21000.0, (n_steps, n_tr))
    x[:, 0] = m.x_m[1]
    track = rng.integers(0, 3, (n_steps, n_tr))
    p = np.where(rng.random((n_steps, n_tr)) < 0.4, -rng.uniform(0, 2e6, (n_steps, n_tr)),
                 rng.uniform(0, 2e6, (n_steps, n_tr)))
    p[track == network.IDLE_TRACK] = 0.0
    p[:20] = np.minimum(p[:20], 0.0)          # steps that float or only brake
    caps = None
    if ess:
        caps = np.broadcast_to(np.array([[1e6, 1e6], [0.0, 5e5]]), (n_steps, 2, 2))

    def solve_(s, **kw):
        return stacks.solve_chunk(m, x, track, p, 1e-6, 100, 0, None, caps,
                                  compiled=s.compiled, **kw)
    fast, ref = both(solve_)
    np.testing.assert_allclose(fast.v_nodes, ref.v_nodes, rtol=0, atol=V_SAME)
    np.testing.assert_allclose(fast.p_loss_w, ref.p_loss_w, rtol=1e-9, atol=1e-3)
    np.testing.assert_allclose(fast.p_sub_w, ref.p_sub_w, rtol=1e-9, atol=1e-3)
    # a balance test at TOL_A can fall either side by rounding: one update more or less
    assert np.abs(fast.iterations - ref.iterations).max() <= 1
    assert np.mean(fast.iterations == ref.iterations) > 0.95
    # warm, with the chopper's limit, from those solutions
    warm_f, warm_r = both(lambda s: solve_(s, v0=ref.v_nodes, clip=True))
    np.testing.assert_allclose(warm_f.v_nodes, warm_r.v_nodes, rtol=0, atol=V_SAME)
    # cold with the limit (not a path the solver takes): where one fails, the other
    # fails at the same step; where it converges, to the same voltages
    outcomes = []
    for s in (REFERENCE, COMPILED):
        try:
            outcomes.append(solve_(s, clip=True).v_nodes)
        except ConvergenceError as err:
            outcomes.append(str(err))
    if isinstance(outcomes[0], str):
        assert outcomes[0] == outcomes[1]
    else:
        np.testing.assert_allclose(outcomes[1], outcomes[0], rtol=0, atol=V_SAME)
    # the warm starts of two_pass followed in one call
    x2, t2, p2 = (np.repeat(a, 4, axis=0) for a in (x, track, p))
    fast, ref = both(lambda s: stacks.two_pass(m, x2, t2, p2, 1e-6, 100, 0, None,
                                               compiled=s.compiled))
    np.testing.assert_allclose(fast.v_nodes, ref.v_nodes, rtol=0, atol=V_SAME)


@pytest.fixture(scope="module")
def metro_day():
    study = load_study(EXAMPLE)
    fleet = timetable(study_with(study, {"timetable.mode": "day"})).fleets["day"]
    return NetworkModel.from_study(study), fleet


def test_kernel_equals_the_numpy_iteration_on_the_example_day(metro_day) -> None:
    """Two hours of the example's service day (its first, sparse, and a busy one): the
    same voltages to 1e-9 V, and the same energy balance."""
    model, fleet = metro_day
    t0 = fleet.t_s[0]
    sel = (fleet.t_s < t0 + 1800.0) | ((fleet.t_s >= t0 + 3 * 3600.0)
                                       & (fleet.t_s < t0 + 3.5 * 3600.0))
    track = np.where(fleet.direction[sel] < 0, 1, 0)
    fast, ref = both(lambda s: solve(model, fleet.km[sel], track,
                                     fleet.p_elec_kw[sel] * 1e3, t_s=fleet.t_s[sel], solver=s))
    np.testing.assert_allclose(fast.v_nodes, ref.v_nodes, rtol=0, atol=V_SAME)
    eb_f, eb_r = fast.energy_balance(fleet.dt_s), ref.energy_balance(fleet.dt_s)
    for key in network.BALANCE_KEYS:
        assert eb_f[key] == pytest.approx(eb_r[key], rel=1e-9, abs=1e-9)
    assert abs(eb_f["residual_relative"]) <= 1e-12
    assert fast.iterations.sum() == pytest.approx(ref.iterations.sum(), rel=1e-3)


def test_kernel_names_the_step_that_does_not_converge() -> None:
    m = two_substations()
    p = np.full((5, 1), 2e6)
    with pytest.raises(ConvergenceError, match="time step 3"):
        stacks.solve_chunk(m, np.full((5, 1), 900.0), np.zeros((5, 1), dtype=int), p,
                           1e-30, 1, 3, None, None, compiled=True)


# --------------------------------------------------------------------------------------
# one ESS: the state of charge walked through the window


@pytest.fixture(scope="module")
def sat_model() -> NetworkModel:
    ess = ess_model([1000.0], p_max_w=2e6, e_max_kwh=0.5, soc_min=0.1, soc_max=0.9,
                    soc_initial=0.5, v_ch=780.0, v_dis=700.0)
    return dataclasses.replace(two_substations(), ess=ess)


def _assert_same_storage_run(fast, ref, e_max_j: float) -> None:
    np.testing.assert_allclose(fast.e_ess_j, ref.e_ess_j, rtol=0, atol=1e-9 * e_max_j)
    np.testing.assert_allclose(fast.v_ess_v, ref.v_ess_v, rtol=0, atol=V_SOLVER)
    np.testing.assert_allclose(fast.v_train_v, ref.v_train_v, rtol=0, atol=V_SOLVER)
    np.testing.assert_allclose(fast.p_ess_w, ref.p_ess_w, rtol=1e-7, atol=1e-2)


@pytest.mark.parametrize("start", ["full", "empty", "half"])
def test_one_ess_walk_equals_the_general_storage_solver(sat_model, start: str) -> None:
    """Drawing, braking, drawing lightly: the storage fills, empties and reopens; the walk
    (open solution, then only the steps it asks for) and the step-by-step kernel
    (storage.solve_storage_seq, what a run solved once takes) give the general solver's
    run."""
    n = 30
    p = np.concatenate([np.full(n, 2.5e6), np.full(n, -1e6), np.full(n, 0.3e6),
                        np.full(n, -1e6), np.full(n, 2.5e6), np.full(n, -0.2e6)])[:, None]
    km, track = np.full_like(p, 0.9), np.zeros_like(p, dtype=int)
    ess = sat_model.ess
    e0 = {"full": ess.e_max_j, "empty": ess.e_min_j, "half": ess.e0_j}[start]
    cache = network.StepCache(len(p))
    walk = storage.solve_storage_one(sat_model, km * 1e3, track, p, 0.1, 1e-6, 100, None,
                                     e0, cache, False)
    seq = solve(sat_model, km, track, p, dt_s=0.1, e0_j=e0)      # step by step
    ref = solve(sat_model, km, track, p, dt_s=0.1, e0_j=e0, solver=REFERENCE)
    for fast in (walk, seq):
        _assert_same_storage_run(fast, ref, float(ess.e_max_j[0]))
        assert fast.e_ess_j.max() >= ess.e_max_j[0] * (1 - 1e-9)
        assert fast.e_ess_j.min() <= ess.e_min_j[0] * (1 + 1e-9)
    # the open solution once, and only the steps at a bound or overfilling again
    assert cache.solved_steps < 1.6 * len(p)


def test_one_ess_with_trains_out_of_service(sat_model) -> None:
    n = 40
    p = np.stack([np.full(n, 2.5e6), np.zeros(n), np.r_[np.full(20, -1e6), np.zeros(20)]],
                 axis=1)
    km = np.stack([np.full(n, 0.9), np.full(n, np.nan), np.r_[np.full(20, 1.3),
                                                              np.full(20, np.nan)]], axis=1)
    track = np.zeros_like(p, dtype=int)
    fast, ref = both(lambda s: solve(sat_model, km, track, p, dt_s=0.1, solver=s))
    _assert_same_storage_run(fast, ref, float(sat_model.ess.e_max_j[0]))
    assert np.isnan(fast.v_train_v[:, 1]).all()


@pytest.fixture(scope="module")
def metro():
    study = load_study(EXAMPLE)
    return study, NetworkModel.from_study(study), timetable(study)


def _cyclic_gain(run) -> float:
    ess = run.model.ess
    p, e = run.result.p_ess_w[:, 0], run.result.e_ess_j[:, 0]
    end = e[-1] + (ess.eta_c[0] * p[-1] if p[-1] > 0 else p[-1] / ess.eta_d[0]) * run.dt_s
    return float(min(max(end, ess.e_min_j[0]), ess.e_max_j[0]) - e[0])


@pytest.mark.parametrize(("v_ch", "v_dis", "e_kwh"), [(800.0, 760.0, 0.5),
                                                      (795.0, 780.0, 0.2)])
def test_cyclic_state_of_charge_agrees_with_the_window_repeated(metro, v_ch: float,
                                                                v_dis: float,
                                                                e_kwh: float) -> None:
    """A steady-state window's cyclic state of charge ends where it starts (to 1e-9 of the
    capacity) and is the state a day-mode run of the same window repeated settles into: the
    window three times from an empty storage, whose last repetition gives the same run
    (a storage that fills or empties in every window forgets where it started)."""
    _study, model, tt = metro
    fleet = tt.fleets["am-peak"]
    m = dataclasses.replace(model, ess=ess_model([5600.0], p_max_w=2e6, e_max_kwh=e_kwh,
                                                 v_ch=v_ch, v_dis=v_dis))
    run = simulate_fleet(m, fleet)
    ess = m.ess
    assert abs(_cyclic_gain(run)) <= 1e-9 * ess.e_max_j[0]
    eb = run.energy_balance()
    assert abs(eb["residual_relative"]) <= 1e-9
    # the day-mode run: the window repeated, from empty, its stored energy carried over
    reps = 3
    track = np.where(fleet.direction < 0, 1, 0)
    day = solve(m, np.tile(fleet.km, (reps, 1)), np.tile(track, (reps, 1)),
                np.tile(fleet.p_elec_kw * 1e3, (reps, 1)), dt_s=fleet.dt_s,
                e0_j=ess.e_min_j)
    n = len(fleet.t_s)
    e_day = day.e_ess_j[(reps - 1) * n:, 0]
    touched = (run.result.e_ess_j.max() >= ess.e_max_j[0] * (1 - 1e-9)
               or run.result.e_ess_j.min() <= ess.e_min_j[0] + 1e-9 * ess.e_max_j[0])
    assert touched
    assert run.result.p_ess_w.max() > 1e5      # it charges
    assert run.result.p_ess_w.min() < -1e5     # and discharges
    np.testing.assert_allclose(e_day, run.result.e_ess_j[:, 0], rtol=0,
                               atol=1e-6 * ess.e_max_j[0])
    np.testing.assert_allclose(day.v_ess_v[(reps - 1) * n:], run.result.v_ess_v, rtol=0,
                               atol=1e-5)


@pytest.mark.parametrize(("v_ch", "v_dis", "e_kwh"), [(800.0, 760.0, 0.5),
                                                      (795.0, 780.0, 0.2),
                                                      (800.0, 700.0, 5.0)])
def test_laps_round_the_window_equal_the_walk_and_bisection(metro, monkeypatch, v_ch: float,
                                                            v_dis: float,
                                                            e_kwh: float) -> None:
    """A steady-state window solved by laps round it in one compiled call (each lap from
    where the one before ended, only the steps whose caps change solved again) gives the
    run that the walk and bisection on the solutions by caps pattern give (one lap, then
    the rounds): the same cyclic state of charge and the same voltages, to the solver's
    tolerance, and the laps solve few steps more than the window has."""
    _study, model, tt = metro
    fleet = tt.fleets["am-peak"]
    m = dataclasses.replace(model, ess=ess_model([5600.0], p_max_w=2e6, e_max_kwh=e_kwh,
                                                 v_ch=v_ch, v_dis=v_dis))
    caches = []
    init = network.StepCache.__init__

    def keep(self, period):
        init(self, period)
        caches.append(self)
    monkeypatch.setattr(network.StepCache, "__init__", keep)
    laps = simulate_fleet(m, fleet)
    assert caches[-1].solved_steps <= 1.5 * len(fleet.t_s)
    monkeypatch.setattr(storage, "STORAGE_LAPS", 1)
    walk = simulate_fleet(m, fleet)
    ess = m.ess
    for run in (laps, walk):
        assert abs(_cyclic_gain(run)) <= 1e-9 * ess.e_max_j[0]
    np.testing.assert_allclose(laps.result.e_ess_j, walk.result.e_ess_j, rtol=0,
                               atol=1e-6 * ess.e_max_j[0])
    np.testing.assert_allclose(laps.result.v_ess_v, walk.result.v_ess_v, rtol=0, atol=1e-5)
    np.testing.assert_allclose(laps.result.v_train_v, walk.result.v_train_v, rtol=0,
                               atol=1e-5)


def test_storage_emptying_in_a_long_low_voltage_event_is_cyclic(sat_model) -> None:
    """The jump case: a periodic window with a long heavy draw that empties the storage
    part-way through, and a short brake that refills part of it. The cyclic state exists
    (the walk's end rises continuously with the start) and is found, not stopped at the
    jump: no mean over repeated cycles."""
    from essize.timetable import Fleet

    n = 200
    p_train = np.concatenate([np.full(150, 2.5e6), np.full(50, -0.6e6)])
    z = np.zeros((n, 1))
    fleet = Fleet(name="event", t_s=np.arange(n) * 0.1, dt_s=0.1, trains=["T1"],
                  km=np.full((n, 1), 0.9), v_mps=z, mass_t=z + 300.0,
                  direction=np.ones((n, 1), dtype=int), p_mech_kw=z,
                  p_elec_kw=p_train[:, None] / 1e3, p_friction_kw=z, periodic=True)
    run = simulate_fleet(sat_model, fleet)
    ess = sat_model.ess
    e = run.result.e_ess_j[:, 0]
    assert abs(_cyclic_gain(run)) <= 1e-9 * ess.e_max_j[0]
    assert e.min() <= ess.e_min_j[0] + 1e-9 * ess.e_max_j[0]      # it ran empty
    empty = np.flatnonzero(e <= ess.e_min_j[0] + 1e-9 * ess.e_max_j[0])
    assert 0 < empty[0] < 150                                      # part-way through
    assert np.all(run.result.p_ess_w[empty[empty < 150], 0] == 0.0)
    # against the window repeated from full (a day of it): the same last cycle
    reps = 3
    day = solve(sat_model, np.tile(fleet.km, (reps, 1)), np.zeros((reps * n, 1), dtype=int),
                np.tile(p_train[:, None], (reps, 1)), dt_s=0.1, e0_j=ess.e_max_j)
    np.testing.assert_allclose(day.e_ess_j[(reps - 1) * n:, 0], e, rtol=0,
                               atol=1e-6 * ess.e_max_j[0])


def test_numba_is_set_up_without_scipy_linear_algebra() -> None:
    """jit._import_arraymath: numba's array functions and its registries (what
    the first call of a cached kernel loads) without importing scipy.linalg (0.3 s), and
    BLAS still found as numba finds it; SciPy's module imported afterwards is the real
    one, and the stand-in, asked for a name, answers with the real module's. In a fresh
    process (this one may have imported SciPy)."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    code = ("import sys\n"
            "from essize import network\n"
            "from numba.core.registry import cpu_target\n"
            "cpu_target.target_context.refresh()\n"
            "from numba.np import arraymath\n"
            "assert arraymath._HAVE_BLAS is True\n"
            "assert 'scipy.linalg' not in sys.modules, 'scipy.linalg'\n"
            "assert 'scipy.linalg.cython_blas' not in sys.modules\n"
            "from essize.network import jit\n"
            "stand_in = jit._BlasStandIn('scipy.linalg.cython_blas')\n"
            "sys.modules[stand_in.__name__] = stand_in\n"
            "assert isinstance(stand_in.__pyx_capi__, dict)\n"   # asked: the real one answers
            "import scipy.linalg.cython_blas as blas\n"
            "assert blas is not stand_in and hasattr(blas, '__pyx_capi__')\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=300, env={**os.environ, "PYTHONPATH": str(root)},
                          check=False)
    assert done.returncode == 0, done.stderr


# --------------------------------------------------------------------------------------
# several ESS: every state of charge followed step by step in the compiled kernel


@pytest.fixture(scope="module")
def three_ess_model() -> NetworkModel:
    """Three ESS of different ratings, capacities and windows along the two-substation
    line: one near each substation and one in the middle."""
    ess = ess_model([400.0, 1000.0, 1700.0], p_max_w=2e6, e_max_kwh=0.5, soc_min=0.1,
                    soc_max=0.9, soc_initial=0.5, v_ch=780.0, v_dis=700.0)
    cap = np.array([0.3, 0.5, 0.8]) * 3.6e6
    ess = dataclasses.replace(ess, p_max_w=np.array([0.8e6, 2e6, 1.2e6]),
                              e_min_j=np.array([0.1, 0.2, 0.0]) * cap,
                              e_max_j=np.array([0.9, 1.0, 0.7]) * cap,
                              e0_j=np.array([0.5, 0.2, 0.7]) * cap,
                              v_dis=np.array([700.0, 720.0, 730.0]))
    return dataclasses.replace(two_substations(), ess=ess)


def _drive(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Two trains, phases of ``n`` steps: drawing, braking, idle (the line floats),
    drawing lightly, braking (the second train out of service), drawing."""
    p1 = np.concatenate([np.full(n, 2.5e6), np.full(n, -1e6), np.zeros(n),
                         np.full(n, 0.3e6), np.full(n, -1.5e6), np.full(n, 2.5e6)])
    p2 = np.concatenate([np.full(n, -0.8e6), np.full(n, 1.5e6), np.zeros(n),
                         np.full(n, -0.2e6), np.zeros(n), np.full(n, -0.5e6)])
    km = np.stack([np.linspace(0.2, 1.8, 6 * n), np.full(6 * n, 1.1)], axis=1)
    km[4 * n:5 * n, 1] = np.nan
    p = np.stack([p1, np.where(np.isnan(km[:, 1]), 0.0, p2)], axis=1)
    return km, np.stack([np.zeros(6 * n, dtype=int), np.ones(6 * n, dtype=int)], axis=1), p


@pytest.mark.parametrize("start", ["initial", "full", "empty"])
def test_several_ess_step_by_step_equal_the_general_storage_solver(three_ess_model,
                                                                     start: str) -> None:
    """Three ESS followed through the steps in one compiled call (storage.solve_storage_seq)
    give the general solver's run (stacks by availability, the saturating step again with
    every ESS cut to its room): each ESS fills and empties; the line floats where no train
    draws and no ESS takes a current, and only there."""
    ess = three_ess_model.ess
    e0 = {"initial": ess.e0_j, "full": ess.e_max_j, "empty": ess.e_min_j}[start]
    km, track, p = _drive(30)
    fast, ref = both(lambda s: solve(three_ess_model, km, track, p, dt_s=0.3, e0_j=e0,
                                     solver=s))
    for k in range(3):
        np.testing.assert_allclose(fast.e_ess_j[:, k], ref.e_ess_j[:, k], rtol=0,
                                   atol=1e-9 * ess.e_max_j[k])
    np.testing.assert_allclose(fast.v_ess_v, ref.v_ess_v, rtol=0, atol=V_SOLVER)
    np.testing.assert_allclose(fast.v_train_v, ref.v_train_v, rtol=0, atol=V_SOLVER)
    np.testing.assert_allclose(fast.p_ess_w, ref.p_ess_w, rtol=1e-7, atol=1e-2)
    assert np.isnan(fast.v_train_v[120:150, 1]).all()
    # every ESS fills in the run, and at least two of them also empty
    assert np.all(fast.e_ess_j.max(axis=0) >= ess.e_max_j * (1 - 1e-9))
    assert (fast.e_ess_j.min(axis=0) <= ess.e_min_j + 1e-9 * ess.e_max_j).sum() >= 2
    eb = fast.energy_balance(0.3)
    assert abs(eb["residual_relative"]) <= 1e-9
    assert eb["ess_charge_kwh"] > 0
    assert eb["ess_discharge_kwh"] > 0


@pytest.mark.parametrize(("v_dis", "e_kwh"), [(800.0, 0.5), (760.0, 2.0)])
def test_several_ess_cyclic_state_of_charge_is_the_window_repeated(metro, v_dis: float,
                                                                    e_kwh: float) -> None:
    """Four ESS along the example metro in a steady-state window, their states of charge
    found by laps round the window in the kernel: every ESS ends where it starts (to
    1e-9 of its capacity), the balance closes, and the window repeated in day mode from
    that start reproduces the run in each repetition; from an empty storage the window
    repeated settles into it."""
    _study, model, tt = metro
    fleet = tt.fleets["am-peak"]
    ess = ess_model([1300.0, 5600.0, 10100.0, 15800.0], p_max_w=1e6, e_max_kwh=e_kwh,
                    v_ch=800.0, v_dis=v_dis)
    m = dataclasses.replace(model, ess=ess)
    run = simulate_fleet(m, fleet)
    res = run.result
    dt = fleet.dt_s
    p_last = res.p_ess_w[-1]
    end = np.clip(res.e_ess_j[-1] + np.where(p_last > 0, ess.eta_c * p_last,
                                            p_last / ess.eta_d) * dt, ess.e_min_j, ess.e_max_j)
    np.testing.assert_allclose(end, res.e_ess_j[0], rtol=0, atol=1e-9 * ess.e_max_j[0])
    assert abs(run.energy_balance()["residual_relative"]) <= 1e-9
    assert (res.p_ess_w.max(axis=0) > 1e4).sum() >= 2      # several ESS charge
    track = np.where(fleet.direction < 0, 1, 0)
    n = len(fleet.t_s)

    def repeated(reps: int, e0: np.ndarray):
        return solve(m, np.tile(fleet.km, (reps, 1)), np.tile(track, (reps, 1)),
                     np.tile(fleet.p_elec_kw * 1e3, (reps, 1)), dt_s=dt, e0_j=e0)

    day = repeated(2, res.e_ess_j[0])
    for r in range(2):
        np.testing.assert_allclose(day.e_ess_j[r * n:(r + 1) * n], res.e_ess_j, rtol=0,
                                   atol=1e-6 * ess.e_max_j[0])
        np.testing.assert_allclose(day.v_ess_v[r * n:(r + 1) * n], res.v_ess_v, rtol=0,
                                   atol=1e-5)
    settled = repeated(12, ess.e_min_j)
    np.testing.assert_allclose(settled.e_ess_j[11 * n:], res.e_ess_j, rtol=0,
                               atol=1e-6 * ess.e_max_j[0])


# --------------------------------------------------------------------------------------
# one law, compiled or not: the device laws are written once (essize.network.laws)

PACKAGE = Path(network.__file__).resolve().parent
# what a law computes, as it reads in the source: the soft corner's parabola, a current
# over a droop, a resistance or a voltage span, the chopper's droop, V* (a square root),
# an efficiency, and the 1 V floor of every power law's voltage
LAW_SIGNS = ("rounded corner", "law division", "chopper droop", "square root",
             "efficiency", "voltage floor")


def _law_formulas(path: Path) -> list[tuple[int, str, str]]:
    """The formulas of device laws in a module's source: (line, kind, text)."""
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        kind = None
        if isinstance(node, ast.BinOp):
            left, right = ast.unparse(node.left), ast.unparse(node.right)
            if (isinstance(node.op, ast.Div) and isinstance(node.right, ast.BinOp)
                    and isinstance(node.right.op, ast.Mult) and "4" in right):
                kind = "rounded corner"
            elif isinstance(node.op, ast.Div) and any(
                    s in right for s in ("droop", "r_ohm", "r_s", "eta_d", "u_full", "span")):
                kind = "law division"
            elif {left, right} & {"CHOPPER_S", "c[CHOP]"}:
                kind = "chopper droop"
            elif isinstance(node.op, ast.Mult) and any(
                    "eta" in s for s in (left, right)):
                kind = "efficiency"
        elif isinstance(node, ast.Call):
            func = ast.unparse(node.func)
            if func.endswith("sqrt"):
                kind = "square root"
            elif (func in ("max", "np.maximum") and len(node.args) == 2
                  and isinstance(node.args[1], ast.Constant)
                  and isinstance(node.args[1].value, float) and node.args[1].value == 1.0):
                kind = "voltage floor"
        if kind:
            found.append((node.lineno, kind, ast.unparse(node)))
    return found


def test_device_laws_are_written_once() -> None:
    """laws.py is the only module of the network that computes a device law: the compiled
    kernel, the NumPy iteration, the stacks, the storage rules and the fleet only call
    them (the substations' sources from their data are built once, in model.py)."""
    in_laws = {kind for _, kind, _ in _law_formulas(PACKAGE / "laws.py")}
    assert in_laws == set(LAW_SIGNS)          # the scan sees every kind of law
    for path in sorted(PACKAGE.glob("*.py")):
        if path.name in ("laws.py", "model.py"):
            continue
        assert _law_formulas(path) == [], path.name


def test_kernel_and_reference_call_the_same_law_functions() -> None:
    """The kernel and the NumPy reference take each law from laws.py (the same function
    objects; numba compiles the kernel's from them), and no other module registers a law."""
    names = [n for n, f in vars(laws).items()
             if callable(f) and getattr(f, "__module__", None) == laws.__name__]
    assert {"diode", "threshold_converter", "capped_sink", "traction", "regeneration",
            "chopper_voltage", "stored_step", "cut_caps"} <= set(names)
    for module in (kernel, newton, stacks, storage):
        for name in names:
            if hasattr(module, name):
                assert getattr(module, name) is getattr(laws, name), (module, name)
    for path in sorted(PACKAGE.glob("*.py")):
        if path.name in ("laws.py", "jit.py"):
            continue
        decorators = {ast.unparse(d) for node in ast.walk(ast.parse(path.read_text()))
                      if isinstance(node, ast.FunctionDef) for d in node.decorator_list}
        assert "law" not in decorators, path.name


def test_compiled_cache_is_keyed_by_every_compiled_source() -> None:
    """numba caches a compiled function by its own file; the kernel compiles laws and
    chain solves of other files, so its cache is keyed by all of them: every module that
    compiles code (``@jit``, ``@jit_inline``, ``@law``) is in jit.COMPILED_FROM."""
    compiled = set()
    for path in sorted(PACKAGE.glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.FunctionDef) and {
                    ast.unparse(d) for d in node.decorator_list} & {"jit", "jit_inline", "law"}:
                compiled.add(path.name)
    assert compiled <= set(jit.COMPILED_FROM)
    assert jit.sources_digest() == jit.SOURCES
    assert isinstance(kernel.solve_steps._cache, jit._SourcesCache)
    key = kernel.solve_steps._cache._index_key(
        (), kernel.solve_steps.targetctx.codegen())
    assert key[-1] == jit.SOURCES


def test_the_solver_path_is_an_argument() -> None:
    """No global switches the solver path: a frozen Solver passed in, compiled by default
    where numba is there."""
    assert Solver().compiled is jit.AVAILABLE
    with pytest.raises(dataclasses.FrozenInstanceError):
        Solver().compiled = False  # type: ignore[misc]
    for name in ("reference_path", "_use_kernel", "_KERNEL"):
        assert not hasattr(network, name)
