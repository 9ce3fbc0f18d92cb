"""The DC traction network (essize.network): substation sources from rectifier data, the
nodal solution against closed forms and independent nodal solves, diodes, braking choppers,
traction curtailment, reversible substations, wayside storage, energy balances, and the
supply's configuration checks.

The circuit under test (module docstring of essize.network): each track is one loop
conductor of r Ohm/m, both tracks bonded at every substation; a substation is U_0 behind
R_s with a diode; a train draws constant power above U_full, a current falling linearly to
zero at U_zero below it, and regenerates |P| / V up to U_max, above which its chopper
burns the rest with a droop of CHOPPER_S.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import yaml

from essize.config import Study, load_study, study_with, validate_study
from essize.errors import ConfigError, ConvergenceError
from essize.network import (
    CHOPPER_S,
    NetworkModel,
    NetworkResult,
    Solver,
    rectifier_source,
    shared_steps,
    simulate_fleet,
    solve,
    stacks,
)
from essize.timetable import TimetableResult, timetable
from tests.helpers import PAPER, write
from tests.helpers_line import EXAMPLE, problem_at, three_station_data
from tests.helpers_network import (
    R_TRACK_OHM_PER_M,
    RS_OHM,
    U0_V,
    U_FULL_V,
    U_MAX_V,
    U_ZERO_V,
    conductance,
    ess_model,
    one_train_impedance,
    section_losses_w,
    two_substations,
)

# The solver stops when a step's largest Newton update is below tol_v = 1e-6 V; the
# iteration converges quadratically there, so the voltages are exact to far below 1e-6 V,
# i.e. to < 1e-9 relative at 400-900 V. Closed forms and independent solves are compared
# with this relative tolerance.
RTOL_SOLVE = 1e-9
TOL_V = 1e-6          # the solver's voltage tolerance, for inequality checks [V]
# Identities that hold by construction (power balances, p_curtailed + p_train = demand),
# after sums of a few hundred terms of MW size: float rounding is ~1e-16 relative per term.
RTOL_SUM = 1e-9
# p_resistor and p_curtailed are differences p_train - p of MW-sized numbers with
# p_train = (P / V) V; float rounding leaves up to ~1e-9 W where nothing is burnt or
# curtailed. Anything above 1 uW counts as burnt or curtailed.
P_ROUND_W = 1e-6
# At no load a node sits at U_0 to within the 0.5 V over which the diode's corner is rounded
# (essize.network module docstring, KINK_V)
NO_LOAD_TOL_V = 0.5 + TOL_V


def one_step(model: NetworkModel, km: list[float], track: list[int], p_w: list[float],
             **kw) -> NetworkResult:
    """Solve a single time step."""
    return solve(model, np.array([km], dtype=float), np.array([track]),
                 np.array([p_w], dtype=float), **kw)


def balance_residual_w(res: NetworkResult) -> np.ndarray:
    """Per step: substations + ESS discharge - (trains drawn - trains returned) - losses -
    ESS charge [W]; zero when the nodal equations hold (Tellegen)."""
    return (res.p_sub_w.sum(axis=1) - res.p_train_w.sum(axis=1) - res.p_loss_w
            - res.p_ess_w.sum(axis=1))


def balance_scale_w(res: NetworkResult) -> np.ndarray:
    """Per step: the gross power handled (demands, substations, ESS, losses) [W]. The
    nodal equations hold to the solver's tolerance, and v^T G v is summed over conductances
    up to 1 / (r x 1 m) = 3e4 S at 900 V, so the balance closes to ~1e-9 of this, not of
    the net flows (a lone braking train returns almost nothing net)."""
    return (np.abs(res.p_demand_w).sum(axis=1) + np.abs(res.p_sub_w).sum(axis=1)
            + np.abs(res.p_ess_w).sum(axis=1) + np.abs(res.p_loss_w) + 1.0)


@pytest.fixture(scope="module")
def model() -> NetworkModel:
    return two_substations()


@pytest.fixture(scope="module")
def paper_study() -> Study:
    return load_study(PAPER)


@pytest.fixture(scope="module")
def metro_study() -> Study:
    return load_study(EXAMPLE)


@pytest.fixture(scope="module")
def metro_model(metro_study: Study) -> NetworkModel:
    return NetworkModel.from_study(metro_study)


@pytest.fixture(scope="module")
def metro_tt(metro_study: Study) -> TimetableResult:
    return timetable(metro_study)


# --------------------------------------------------------------------------------------
# sources and models from the study


def test_rectifier_source_is_the_bridge_formula(paper_study: Study) -> None:
    rect = paper_study.supply.substations[0].rectifier
    # U_d0 = 3 sqrt(2) / pi x 490 V = 1.350474 x 490 = 661.7325 V
    u0_hand = 3 * math.sqrt(2) / math.pi * 490.0
    # per bridge: 3 omega L_s / pi + 2 R_w = 6 f L_s + 2 R_w
    #   = 6 x 60 x 9.19e-6 + 2 x 0.0029 = 3.3084e-3 + 5.8e-3 = 9.1084e-3 Ohm; 2 bridges:
    r_hand = (3 * 2 * math.pi * 60 * 9.19e-6 / math.pi + 2 * 0.0029) / 2   # 4.5542e-3 Ohm
    assert u0_hand == pytest.approx(661.7325, abs=1e-4)
    assert r_hand == pytest.approx(4.5542e-3, rel=1e-12)
    u0, r = rectifier_source(rect)
    assert u0 == pytest.approx(u0_hand, rel=1e-12)
    assert r == pytest.approx(r_hand, rel=1e-12)


def test_paper_case_network_model(paper_study: Study) -> None:
    m = NetworkModel.from_study(paper_study)
    assert m.names == ("Substation A", "Substation B")
    np.testing.assert_allclose(m.x_m, [0.0, 1327.5], rtol=1e-12)
    np.testing.assert_allclose(m.u0_v, [661.732492375473] * 2, rtol=1e-12)
    np.testing.assert_allclose(m.r_ohm, [4.5542e-3] * 2, rtol=1e-12)
    # the windings' 2 R_w per bridge dissipate; the commutation drop 3 omega L_s / pi does not
    np.testing.assert_allclose(m.r_loss_ohm, [2 * 0.0029 / 2] * 2, rtol=1e-12)
    assert m.r_track_ohm_per_m == pytest.approx((0.013 + 0.035) / 1e3, rel=1e-12)
    assert (m.u_regen_max_v, m.u_full_v) == (650.0, 400.0)
    assert m.u_zero_v == pytest.approx(0.8 * 400.0, rel=1e-12)   # 320 V
    assert np.all(np.isinf(m.inv_on_v))
    assert np.all(m.inv_max_w == 0.0)
    assert m.ess is None


def test_example_metro_network_model(metro_model: NetworkModel) -> None:
    assert len(metro_model.names) == 8
    np.testing.assert_allclose(metro_model.x_m,
                               [600, 3400, 6200, 8900, 11900, 14600, 17600, 20400], rtol=1e-12)
    # two 3 MW groups at 750 V, 6 % regulation, 98.5 % efficient, by hand:
    # U_d0 = 750 / 0.94, R_s = (U_d0 - 750 V) / 4 kA / 2, R_loss = 3 MW (1/0.985 - 1) / 4 kA^2 / 2
    u0 = 750.0 / 0.94
    np.testing.assert_allclose(metro_model.u0_v, u0, rtol=1e-12)
    np.testing.assert_allclose(metro_model.r_ohm, (u0 - 750.0) / 4000.0 / 2, rtol=1e-12)
    np.testing.assert_allclose(metro_model.r_loss_ohm, 3e6 * (1 / 0.985 - 1) / 4000.0**2 / 2,
                               rtol=1e-12)
    np.testing.assert_allclose(metro_model.rating_w, 6e6, rtol=1e-12)
    assert metro_model.r_track_ohm_per_m == pytest.approx(2.8e-5, rel=1e-12)
    assert (metro_model.u_regen_max_v, metro_model.u_full_v) == (900.0, 500.0)


# --------------------------------------------------------------------------------------
# one train between two substations: the Thevenin quadratic


def test_one_train_at_mid_line_by_hand(model: NetworkModel) -> None:
    # train at 1000 m of a 2000 m section: by symmetry no current in track 1 and each side
    # carries I / 2, so R_th = (R_s + r a) / 2 = (0.03 + 3e-5 x 1000) / 2 = 0.03 Ohm;
    # P = 1 MW: V = (750 + sqrt(750^2 - 4 x 0.03 x 1e6)) / 2
    #             = (750 + sqrt(442500)) / 2 = (750 + 665.20673) / 2 = 707.60337 V
    v_hand = (750.0 + math.sqrt(750.0**2 - 4 * 0.03 * 1e6)) / 2
    assert v_hand == pytest.approx(707.60337, abs=1e-5)
    i_hand = 1e6 / v_hand                      # 1413.2211 A, 706.6105 A per substation
    res = one_step(model, [1.0], [0], [1e6])
    assert res.v_train_v[0, 0] == pytest.approx(v_hand, rel=RTOL_SOLVE)
    np.testing.assert_allclose(res.i_sub_a[0], [i_hand / 2] * 2, rtol=RTOL_SOLVE)
    # each substation's terminal: U_0 - R_s I / 2 = 750 - 0.03 x 706.6105 = 728.8017 V
    np.testing.assert_allclose(res.v_sub_v[0], [750.0 - 0.03 * i_hand / 2] * 2,
                               rtol=RTOL_SOLVE)
    assert res.p_train_w[0, 0] == pytest.approx(1e6, rel=RTOL_SOLVE)
    assert res.p_curtailed_w[0, 0] <= P_ROUND_W


@pytest.mark.parametrize("a_m", [100.0, 700.0, 1000.0, 1900.0])
@pytest.mark.parametrize("p_w", [0.5e6, 1.5e6, 3.0e6])
def test_one_train_matches_the_thevenin_quadratic(model: NetworkModel, a_m: float,
                                                  p_w: float) -> None:
    """Equal no-load voltages: the train sees U_0 behind R_th = Z[train, train] of the
    passive circuit (an independent 3-node inversion), V = (U0 + sqrt(U0^2 - 4 R_th P)) / 2;
    substation s supplies Z[s, train] I / R_s of the train's current I = P / V."""
    z = one_train_impedance(a_m)
    r_th = z[2, 2]
    v_ref = (U0_V + math.sqrt(U0_V**2 - 4 * r_th * p_w)) / 2
    assert v_ref > U_FULL_V  # full power: the constant-power law holds
    i_ref = p_w / v_ref
    # both diodes conduct beyond their rounded corner (U_0 - 0.5 V): the sources are linear
    assert np.all(U0_V - z[:2, 2] * i_ref < U0_V - NO_LOAD_TOL_V)
    res = one_step(model, [a_m / 1e3], [0], [p_w])
    assert res.v_train_v[0, 0] == pytest.approx(v_ref, rel=RTOL_SOLVE)
    np.testing.assert_allclose(res.i_sub_a[0], z[:2, 2] * i_ref / RS_OHM, rtol=RTOL_SOLVE)
    np.testing.assert_allclose(res.v_sub_v[0], U0_V - z[:2, 2] * i_ref, rtol=RTOL_SOLVE)
    assert res.p_train_w[0, 0] == pytest.approx(p_w, rel=RTOL_SOLVE)


def test_train_on_track_1_sees_the_same_circuit(model: NetworkModel) -> None:
    """The two tracks are equivalent: a train on track 1 at the same place gives the same
    voltage as on track 0."""
    res = solve(model, np.array([[0.7], [0.7]]), np.array([[0], [1]]),
                np.array([[2e6], [2e6]]))
    assert res.v_train_v[1, 0] == pytest.approx(res.v_train_v[0, 0], rel=RTOL_SOLVE)
    np.testing.assert_allclose(res.i_sub_a[1], res.i_sub_a[0], rtol=RTOL_SOLVE)


# --------------------------------------------------------------------------------------
# regeneration and the braking chopper


def test_a_regenerating_train_alone_burns_everything(model: NetworkModel) -> None:
    """No other load: the line floats up, both diodes block, the chopper holds the train
    at U_max (within its droop) and burns all it regenerates."""
    rng = np.random.default_rng(11)
    n = 40
    km = rng.uniform(0.01, 1.99, (n, 1))
    track = rng.integers(0, 2, (n, 1))
    p = -rng.uniform(0.2e6, 4e6, (n, 1))
    res = solve(model, km, track, p)
    assert np.all(res.i_sub_a >= 0.0)
    np.testing.assert_allclose(res.i_sub_a, 0.0, atol=1e-9)
    np.testing.assert_allclose(res.p_resistor_w, -p, rtol=RTOL_SUM)
    i_burnt = res.p_resistor_w / res.v_train_v
    assert np.all(np.abs(res.v_train_v - U_MAX_V) <= i_burnt / CHOPPER_S + TOL_V)
    # and the droop is the documented 0.5 V at 5 kA at most
    assert np.all(res.v_train_v - U_MAX_V <= 5e3 / CHOPPER_S + TOL_V)


def test_regenerating_trains_never_drive_a_diode_backwards(model: NetworkModel) -> None:
    """Several regenerating trains and no load: the network can only lose power in its
    conductors and the resistors; no substation current is negative, and everything
    regenerated is burnt except the conductor losses between the trains."""
    rng = np.random.default_rng(12)
    n, k = 60, 3
    km = rng.uniform(0.0, 2.0, (n, k))
    track = rng.integers(0, 2, (n, k))
    p = -rng.uniform(0.1e6, 4e6, (n, k))
    res = solve(model, km, track, p)
    assert np.all(res.i_sub_a >= 0.0)
    np.testing.assert_allclose(res.p_sub_w, 0.0, atol=1e-6)
    # sum p_resistor = sum |P| + sum p_train = sum |P| - losses (p_sub = 0)
    np.testing.assert_allclose(res.p_resistor_w.sum(axis=1),
                               -p.sum(axis=1) - res.p_loss_w, rtol=RTOL_SUM)


def test_voltages_within_limits_whenever_curtailment_is_active() -> None:
    """A weak section (4 km, 50 mOhm sources) under random demands from -3 to +4 MW: the
    chopper burns only at U_max (up to its droop), traction is curtailed only below U_full,
    and conversely."""
    weak = two_substations(length_m=4000.0, rs_ohm=0.05)
    rng = np.random.default_rng(2024)
    n, k = 200, 3
    km = rng.uniform(0.0, 4.0, (n, k))
    track = rng.integers(0, 2, (n, k))
    p = rng.uniform(-3e6, 4e6, (n, k))
    res = solve(weak, km, track, p)
    v = res.v_train_v
    burnt = res.p_resistor_w > P_ROUND_W
    curtailed = res.p_curtailed_w > P_ROUND_W
    assert burnt.any()
    assert curtailed.any()
    i_burnt = res.p_resistor_w / v
    assert np.all(v[burnt] >= U_MAX_V - TOL_V)
    # a chopper regulates within its droop, unless it burns all its train regenerates
    # (then another train may hold the line higher: it never burns the line's energy)
    everything = np.isclose(res.p_resistor_w, -p, rtol=RTOL_SUM)
    regulating = v <= U_MAX_V + i_burnt / CHOPPER_S + TOL_V
    assert np.all((regulating | everything)[burnt])
    assert np.all(res.p_resistor_w <= np.maximum(-p, 0.0) * (1 + RTOL_SUM))
    assert np.all(v[curtailed] < U_FULL_V)
    assert np.all(v[curtailed] >= U_ZERO_V - TOL_V)
    assert np.all(res.p_curtailed_w[v > U_FULL_V + TOL_V] <= P_ROUND_W)
    assert np.all(res.p_resistor_w[v < U_MAX_V - TOL_V] <= P_ROUND_W)
    # traction: delivered + curtailed = asked; regeneration: returned + burnt = generated
    load = p > 0
    np.testing.assert_allclose((res.p_curtailed_w + res.p_train_w)[load], p[load],
                               rtol=RTOL_SUM, atol=P_ROUND_W)
    np.testing.assert_allclose((res.p_train_w - res.p_resistor_w)[~load], p[~load],
                               rtol=RTOL_SUM, atol=P_ROUND_W)
    assert np.all(res.p_train_w[load] <= p[load] * (1 + RTOL_SUM))
    # (a chopper switched in may burn more than its own train regenerates: it takes the
    # surplus of the line at the train, module docstring)
    assert np.all(res.p_curtailed_w[~load] == 0.0)
    assert np.all(res.p_resistor_w[load] == 0.0)


def test_curtailed_trains_reach_the_linear_solution() -> None:
    """Three trains asking for 9.2 MW on a weak 4 km section are all curtailed: below
    U_full the current is linear, I = P / U_full x (V - U_zero) / (U_full - U_zero), and so
    is the whole circuit with both diodes conducting. The independent linear nodal solve:
    (G + diag(1 / R_s, k_i)) V = (U_0 / R_s, k_i U_zero) with k_i = P_i / (U_full (U_full -
    U_zero)); its states are checked to be the assumed ones."""
    weak = two_substations(length_m=4000.0, rs_ohm=0.05)
    km = np.array([3.67, 2.52, 2.06])
    track = np.array([0, 1, 0])
    p = np.array([3.1e6, 3.9e6, 2.2e6])
    g = conductance(weak.x_m, km * 1e3, track, R_TRACK_OHM_PER_M)
    k = p / (U_FULL_V * (U_FULL_V - U_ZERO_V))
    a = g + np.diag(np.concatenate([1 / weak.r_ohm, k]))
    rhs = np.concatenate([weak.u0_v / weak.r_ohm, k * U_ZERO_V])
    v_ref = np.linalg.solve(a, rhs)
    assert np.all(v_ref[:2] < U0_V - 1.0)                           # diodes conducting
    assert np.all((v_ref[2:] > U_ZERO_V) & (v_ref[2:] < U_FULL_V))  # all curtailed
    res = solve(weak, km[None], track[None], p[None])
    np.testing.assert_allclose(res.v_sub_v[0], v_ref[:2], rtol=RTOL_SOLVE)
    np.testing.assert_allclose(res.v_train_v[0], v_ref[2:], rtol=RTOL_SOLVE)
    np.testing.assert_allclose(res.p_train_w[0], k * (v_ref[2:] - U_ZERO_V) * v_ref[2:],
                               rtol=RTOL_SOLVE)


def test_floating_line_with_one_braking_train_converges(metro_model: NetworkModel) -> None:
    """A step of the example metro's day (05:43): three trains on the up track, the middle
    one braking 0.9 MW, the others drawing 0.41 MW. The loads cannot take all of it, so the
    line floats above 790 V (every diode blocked) and the braking train's chopper holds
    U_max = 900 V. Reference: Newton on the smooth equations with those states (substation
    nodes inject nothing; loads -P / V; the braking train |P| / V - G_ch (V - U_max)) on an
    independently assembled conductance matrix, started at 880 V."""
    km = np.array([8.22309636, 5.58142399, 1.73005199])
    p = np.array([408328.81025332, -899521.14455315, 408328.81025331])
    track = np.zeros(3, dtype=int)
    g = conductance(metro_model.x_m, km * 1e3, track, metro_model.r_track_ohm_per_m)
    n_s = len(metro_model.x_m)
    u_max = metro_model.u_regen_max_v
    v = np.full(n_s + 3, 880.0)
    for _ in range(50):
        vt = v[n_s:]
        inj = np.where(p > 0, -p / vt, -p / vt - CHOPPER_S * (vt - u_max))
        d_inj = np.where(p > 0, p / vt**2, p / vt**2 - CHOPPER_S)
        f = g @ v - np.concatenate([np.zeros(n_s), inj])
        jac = g - np.diag(np.concatenate([np.zeros(n_s), d_inj]))
        dv = np.linalg.solve(jac, -f)
        v += dv
        if np.abs(dv).max() < 1e-10:
            break
    assert np.all(v[:n_s] > metro_model.u0_v)        # the assumed states hold
    assert v[n_s + 1] > u_max
    assert np.all(v[[n_s, n_s + 2]] > metro_model.u_full_v)
    res = one_step(metro_model, list(km), list(track), list(p))
    np.testing.assert_allclose(res.v_sub_v[0], v[:n_s], rtol=RTOL_SOLVE)
    np.testing.assert_allclose(res.v_train_v[0], v[n_s:], rtol=RTOL_SOLVE)
    assert np.all(res.i_sub_a == 0.0)


def test_the_papers_infeasible_demand_is_curtailed(paper_study: Study) -> None:
    """A 10-car train at 1.5 m/s^2 asks for ~13 MW from the paper's 650 V supply; at
    mid-line it gets what the curtailed current law and the Thevenin source allow."""
    m = NetworkModel.from_study(paper_study)
    u0, rs = m.u0_v[0], m.r_ohm[0]
    a = 663.75
    # by symmetry R_th = (R_s + r a) / 2 = (4.5542e-3 + 4.8e-5 x 663.75) / 2
    #                  = (4.5542e-3 + 3.1860e-2) / 2 = 1.82071e-2 Ohm
    r_th = (rs + m.r_track_ohm_per_m * a) / 2
    assert r_th == pytest.approx(one_train_impedance(a, 1327.5, rs, 4.8e-5)[2, 2],
                                 rel=1e-12)
    # U0^2 / (4 R_th) = 661.73^2 / 0.0728 = 6.01 MW < 13 MW: infeasible at full power.
    # Curtailed: I = k (V - U_zero), k = 13e6 / (400 x 80) = 406.25 S, and V = U0 - R_th I:
    # V = (U0 + R_th k U_zero) / (1 + R_th k) = (661.73 + 7.39663 x 320) / 8.39663 = 360.70 V
    k = 13e6 / (m.u_full_v * (m.u_full_v - m.u_zero_v))
    v_hand = (u0 + r_th * k * m.u_zero_v) / (1 + r_th * k)
    assert v_hand == pytest.approx(360.6987, abs=1e-4)
    res = one_step(m, [a / 1e3], [0], [13e6])
    v = res.v_train_v[0, 0]
    assert np.isfinite(v)
    assert m.u_zero_v < v < m.u_full_v
    assert v == pytest.approx(v_hand, rel=RTOL_SOLVE)
    assert res.p_curtailed_w[0, 0] + res.p_train_w[0, 0] == pytest.approx(13e6, rel=RTOL_SUM)
    assert res.p_train_w[0, 0] == pytest.approx(k * (v_hand - m.u_zero_v) * v_hand,
                                                rel=RTOL_SOLVE)
    for f in dataclasses.fields(NetworkResult):
        assert np.all(np.isfinite(getattr(res, f.name))), f.name


# --------------------------------------------------------------------------------------
# trains exchanging power, balances and losses


def test_a_braking_train_feeds_an_accelerating_one(model: NetworkModel) -> None:
    """-1 MW braking at 0.9 km beside +2 MW accelerating at 1.1 km: the braking train
    returns its power, the accelerating one draws its demand in full, the substations
    supply less than the traction demand by the regenerated power less the extra losses,
    and nothing is burnt."""
    pair = one_step(model, [0.9, 1.1], [0, 0], [-1e6, 2e6])
    solo = one_step(model, [1.1], [0], [2e6])
    assert pair.p_train_w[0, 0] == pytest.approx(-1e6, rel=RTOL_SOLVE)   # returned
    assert pair.p_train_w[0, 1] == pytest.approx(2e6, rel=RTOL_SOLVE)    # drawn in full
    assert np.all(pair.p_resistor_w <= P_ROUND_W)
    assert np.all(pair.p_curtailed_w <= P_ROUND_W)
    sub_pair, sub_solo = pair.p_sub_w.sum(), solo.p_sub_w.sum()
    assert sub_pair < 2e6
    # substations = traction - regenerated + losses
    assert sub_pair == pytest.approx(2e6 - 1e6 + pair.p_loss_w[0], rel=RTOL_SUM)
    saving = sub_solo - sub_pair
    extra_loss = pair.p_loss_w[0] - solo.p_loss_w[0]
    assert saving == pytest.approx(1e6 - extra_loss, rel=RTOL_SUM)
    assert saving > 0.9e6   # 200 m apart: almost all of it is used


def test_energy_balance_closes_on_random_stacks(model: NetworkModel) -> None:
    rng = np.random.default_rng(5)
    n, k = 300, 4
    km = rng.uniform(0.0, 2.0, (n, k))
    km[rng.random((n, k)) < 0.1] = np.nan        # some trains out of service
    track = rng.integers(0, 2, (n, k))
    p = rng.uniform(-3e6, 4e6, (n, k))
    res = solve(model, km, track, p)
    out = np.isnan(km)
    assert np.all(res.p_train_w[out] == 0.0)
    assert np.all(res.p_demand_w[out] == 0.0)
    np.testing.assert_array_equal(res.p_demand_w[~out], p[~out])
    p = np.where(out, 0.0, p)                    # out of service: no demand
    np.testing.assert_array_less(np.abs(balance_residual_w(res)),
                                 RTOL_SUM * balance_scale_w(res))
    dt = 1.0
    eb = res.energy_balance(dt)
    assert abs(eb["residual_relative"]) <= RTOL_SUM
    k_wh = dt / 3.6e6
    # the method's terms, recomputed
    trains_net = (np.where(p > 0, res.p_train_w, 0.0).sum()
                  + np.where(p < 0, p, 0.0).sum()) * k_wh
    assert eb["trains_net_kwh"] == pytest.approx(trains_net, rel=RTOL_SUM)
    assert eb["substations_kwh"] == pytest.approx(res.p_sub_w.sum() * k_wh, rel=RTOL_SUM)
    assert eb["resistor_kwh"] == pytest.approx(res.p_resistor_w.sum() * k_wh, rel=RTOL_SUM)
    assert eb["substations_kwh"] == pytest.approx(
        eb["trains_net_kwh"] + eb["losses_kwh"] + eb["resistor_kwh"], rel=RTOL_SUM)


def test_losses_at_mid_line_by_hand(model: NetworkModel) -> None:
    # 1 MW at 1000 m (test_one_train_at_mid_line_by_hand): I = 1413.2211 A, I / 2 per side
    # through r a = 0.03 Ohm each, none in track 1:
    # losses = 2 x 0.03 x 706.6105^2 = 29957.91 W
    v = (750.0 + math.sqrt(750.0**2 - 4 * 0.03 * 1e6)) / 2
    loss_hand = 2 * 0.03 * (1e6 / v / 2) ** 2
    assert loss_hand == pytest.approx(29957.91, abs=0.01)
    res = one_step(model, [1.0], [0], [1e6])
    assert res.p_loss_w[0] == pytest.approx(loss_hand, rel=RTOL_SOLVE)


def test_losses_are_the_sum_over_sections_of_r_i_squared(model: NetworkModel) -> None:
    """Two trains on different tracks: sections A-0.5 km-B on track 0 and A-1.6 km-B on
    track 1; sum of (dV)^2 / R over the four sections from the solved node voltages."""
    km, track = [0.5, 1.6], [0, 1]
    res = one_step(model, km, track, [2.5e6, 1.2e6])
    hand = section_losses_w(model.x_m, res.v_sub_v[0], np.array(km) * 1e3, np.array(track),
                            res.v_train_v[0], R_TRACK_OHM_PER_M)
    assert res.p_loss_w[0] == pytest.approx(hand, rel=RTOL_SOLVE)
    # written out: track 0: A -> T0 over 500 m, T0 -> B over 1500 m; track 1: A -> T1 over
    # 1600 m, T1 -> B over 400 m
    va, vb = res.v_sub_v[0]
    t0, t1 = res.v_train_v[0]
    r = R_TRACK_OHM_PER_M
    by_hand = ((va - t0) ** 2 / (r * 500) + (t0 - vb) ** 2 / (r * 1500)
               + (va - t1) ** 2 / (r * 1600) + (t1 - vb) ** 2 / (r * 400))
    assert hand == pytest.approx(by_hand, rel=1e-12)


# --------------------------------------------------------------------------------------
# reversible substations


def test_a_reversible_substation_returns_power(model: NetworkModel) -> None:
    """Inverters above 800 V (between U_0 = 750 V and U_max = 900 V), 500 kW each: a 2 MW
    braking train with no load drives both into reverse at their rating; the train burns
    the rest, less than without them."""
    rev = dataclasses.replace(model, inv_on_v=np.array([800.0, 800.0]),
                              inv_max_w=np.array([0.5e6, 0.5e6]),
                              inv_droop_ohm=np.array([0.01, 0.01]))
    res = one_step(rev, [0.7], [0], [-2e6])
    plain = one_step(model, [0.7], [0], [-2e6])
    assert np.all(res.i_sub_a < 0.0)
    assert np.all(res.p_sub_w < 0.0)
    assert np.all(-res.p_sub_w <= 0.5e6 * (1 + RTOL_SUM))
    assert res.p_resistor_w[0, 0] < plain.p_resistor_w[0, 0]
    # burnt = regenerated - returned - losses
    assert res.p_resistor_w[0, 0] == pytest.approx(
        2e6 + res.p_sub_w.sum() - res.p_loss_w[0], rel=RTOL_SUM)


def test_a_capped_inverter_keeps_the_iteration_quadratic(model: NetworkModel) -> None:
    """Inverters at their power cap are constant-power sinks: with their exact slope once
    the iteration is local, three cold steps with both capped converge in 9, 7 and 9
    Newton iterations (12, 9 and 12 with the admittance slope they had before, the
    updates then shrinking by a constant factor) and return exactly their caps."""
    for cap in (0.3e6, 0.5e6):
        rev = dataclasses.replace(model, inv_on_v=np.array([800.0, 800.0]),
                                  inv_max_w=np.array([cap, cap]),
                                  inv_droop_ohm=np.array([0.01, 0.01]))
        res = solve(rev, np.array([[0.3, 0.7], [0.5, 1.2], [0.2, 1.6]]),
                    np.zeros((3, 2), dtype=int),
                    np.array([[-2e6, 5e5], [-3e6, -1e6], [-1.5e6, 2e5]]))
        np.testing.assert_allclose(-res.p_sub_w, cap, rtol=1e-9)
        assert res.iterations.max() <= 9, res.iterations


def test_an_unsaturated_inverter_follows_its_droop(model: NetworkModel) -> None:
    """A 5 MW inverter per substation takes the whole 2 MW: nothing is burnt and each
    substation's reverse current is (V - U_on) / R_d."""
    rev = dataclasses.replace(model, inv_on_v=np.array([800.0, 800.0]),
                              inv_max_w=np.array([5e6, 5e6]),
                              inv_droop_ohm=np.array([0.01, 0.01]))
    res = one_step(rev, [0.7], [0], [-2e6])
    assert res.p_resistor_w[0, 0] <= P_ROUND_W
    assert res.v_train_v[0, 0] < U_MAX_V
    np.testing.assert_allclose(-res.i_sub_a[0], (res.v_sub_v[0] - 800.0) / 0.01,
                               rtol=RTOL_SOLVE)
    assert -res.p_sub_w.sum() == pytest.approx(2e6 - res.p_loss_w[0], rel=RTOL_SUM)


# --------------------------------------------------------------------------------------
# wayside storage


def _metro_site_positions_m(study: Study) -> np.ndarray:
    kms = [s.km for s in study.line.stations] + [s.km for s in study.supply.substations]
    return np.unique(np.array(kms)) * 1e3


def test_large_storage_everywhere_absorbs_all_regeneration(metro_study: Study,
                                                           metro_model: NetworkModel,
                                                           metro_tt: TimetableResult) -> None:
    """ESS of 10 MW and 1 MWh at every station and substation position of the example
    metro, charging above 820 V (below U_max = 900 V) with a stiff 1 mOhm droop: in the
    early period (the most burnt, 16 %) no train burns anything."""
    fleet = metro_tt.fleets["early"]
    track = np.where(fleet.direction < 0, 1, 0)
    p = fleet.p_elec_kw * 1e3
    bare = solve(metro_model, fleet.km, track, p)
    assert bare.p_resistor_w.sum() > 0.1 * -np.minimum(p, 0).sum()   # without: > 10 % burnt
    ess = ess_model(_metro_site_positions_m(metro_study), p_max_w=10e6, e_max_kwh=1000.0,
                    v_ch=820.0, v_dis=700.0, droop_ohm=0.001)
    res = solve(dataclasses.replace(metro_model, ess=ess), fleet.km, track, p,
                dt_s=fleet.dt_s)
    assert np.all(res.p_resistor_w <= P_ROUND_W)
    assert np.all(res.v_train_v[np.isfinite(fleet.km)] < U_MAX_V)
    eb = res.energy_balance(fleet.dt_s)
    assert abs(eb["residual_relative"]) <= RTOL_SUM
    assert eb["ess_charge_kwh"] > 0
    np.testing.assert_array_less(np.abs(balance_residual_w(res)),
                                 RTOL_SUM * balance_scale_w(res))


@pytest.fixture(scope="module")
def sat_model() -> NetworkModel:
    """One ESS of 0.5 kWh (soc 0.1-0.9, starting at 0.5, 2 MW, charging above 780 V,
    discharging below 700 V) at 1 km of the reference section."""
    ess = ess_model([1000.0], p_max_w=2e6, e_max_kwh=0.5, soc_min=0.1, soc_max=0.9,
                    soc_initial=0.5, v_ch=780.0, v_dis=700.0)
    return dataclasses.replace(two_substations(), ess=ess)


@pytest.fixture(scope="module")
def saturating(sat_model: NetworkModel
               ) -> tuple[NetworkModel, NetworkResult, np.ndarray, float]:
    """A train at 0.9 km braking 1 MW for 4 s, then drawing 2.5 MW for 4 s, steps of 0.1 s:
    the 0.72 MJ of room fills in ~0.76 s of charging at ~1 MW x 0.95; the 1.44 MJ stored
    empties in ~0.7 s of discharging at 2 MW / 0.95."""
    n = 40
    p = np.concatenate([np.full(n, -1e6), np.full(n, 2.5e6)])[:, None]
    km = np.full_like(p, 0.9)
    dt = 0.1
    res = solve(sat_model, km, np.zeros_like(p, dtype=int), p, dt_s=dt)
    return sat_model, res, p, dt


def test_storage_state_of_charge_stays_in_its_window(saturating) -> None:
    m, res, _p, dt = saturating
    ess = m.ess
    slack = 1e-9 * ess.e_max_j
    e = res.e_ess_j[:, 0]
    # the stored energy follows the powers: +eta_c P dt charging, P dt / eta_d discharging
    p_e = res.p_ess_w[:, 0]
    de = np.where(p_e > 0, ess.eta_c[0] * p_e, p_e / ess.eta_d[0]) * dt
    np.testing.assert_allclose(e[1:], e[:-1] + de[:-1], rtol=1e-12, atol=1e-6)
    e_end = e[-1] + de[-1]
    assert e[0] == pytest.approx(ess.e0_j[0], rel=1e-12)
    assert np.all(np.concatenate([e, [e_end]]) >= ess.e_min_j[0] - slack)
    assert np.all(np.concatenate([e, [e_end]]) <= ess.e_max_j[0] + slack)
    # it saturated at both ends
    assert e.max() == pytest.approx(ess.e_max_j[0], rel=1e-9)
    assert e_end == pytest.approx(ess.e_min_j[0], abs=1e-9 * ess.e_max_j[0])


def test_saturated_storage_stops_and_the_chopper_takes_over(saturating) -> None:
    m, res, p, dt = saturating
    ess = m.ess
    e = res.e_ess_j[:, 0]
    p_e = res.p_ess_w[:, 0]
    braking = p[:, 0] < 0
    full = np.flatnonzero(braking & (e >= ess.e_max_j[0] * (1 - 1e-9)))
    assert len(full) > 10                         # saturated for most of the braking
    assert np.all(p_e[full] == 0.0)               # no charging once full
    assert np.all(res.p_resistor_w[full, 0] > 0)  # the chopper burns instead
    before = np.flatnonzero(braking)[: full[0]]
    assert np.all(p_e[before] > 0)                # it charged until then
    # it charged as long as it had room, the last step cut to the room left
    room = ess.e_max_j[0] - e[before[-1]]
    assert ess.eta_c[0] * p_e[before[-1]] * dt <= room * (1 + 1e-9)
    empty = np.flatnonzero(~braking & (e <= ess.e_min_j[0] * (1 + 1e-9)))
    assert len(empty) > 10
    assert np.all(p_e[empty] == 0.0)              # no discharging once empty
    assert np.all(p_e[~braking][: empty[0] - len(p) // 2] < 0)   # discharged until then


def test_storage_that_ran_empty_discharges_again_once_recharged(sat_model) -> None:
    """Regression: a storage that ran empty (or full) kept that side closed for the rest of
    the stack of steps solved together (up to STORAGE_WINDOW), so once recharged it did
    not discharge again below its threshold. Drawing 2.5 MW empties it, braking 1 MW
    refills it, and drawing again must find it discharging at once, within one stack."""
    n = 20
    p = np.concatenate([np.full(n, 2.5e6), np.full(n, -1e6), np.full(n, 2.5e6),
                        np.full(n, -1e6), np.full(n, 2.5e6)])[:, None]
    km = np.full_like(p, 0.9)
    res = solve(sat_model, km, np.zeros_like(p, dtype=int), p, dt_s=0.1)
    p_e, v = res.p_ess_w[:, 0], res.v_ess_v[:, 0]
    e = res.e_ess_j[:, 0]
    ess = sat_model.ess
    for block in (2, 4):               # the drawing blocks after a refill
        first = block * n
        assert e[first] > ess.e_min_j[0] + 0.5 * (ess.e_max_j[0] - ess.e_min_j[0])
        assert v[first] < ess.v_dis[0]          # below its threshold, with energy:
        assert p_e[first] < -1e5                # it discharges
    assert np.sum(p_e < -1e5) >= 3 * 5          # in each of the three drawing blocks


def test_storage_steps_reused_by_availability_equal_steps_solved_one_by_one(sat_model
                                                                          ) -> None:
    """The storage solver takes a step's solution from the steps solved already with the
    same availability, or with every side open where the closed side is idle
    (network.StepCache); stepping one step at a time, each solved afresh from the stored
    energy the last one left, must give the same run (to the solver's tolerance)."""
    n = 30
    p = np.concatenate([np.full(n, 2.5e6), np.full(n, -1e6), np.full(n, 0.3e6),
                        np.full(n, -1e6), np.full(n, 2.5e6)])[:, None]
    km, track, dt = np.full_like(p, 0.9), np.zeros_like(p, dtype=int), 0.1
    ess = sat_model.ess
    res = solve(sat_model, km, track, p, dt_s=dt, e0_j=ess.e_max_j)   # starting full
    slack = 1e-9 * ess.e_max_j
    e = ess.e_max_j.copy()
    for t in range(len(p)):
        # the step with each side open while there is room (energy), as the solver does,
        # again with its power cut to the room where it would overfill (overdraw)
        caps = np.stack([np.where(e < ess.e_max_j - slack, ess.p_max_w, 0.0),
                         np.where(e > ess.e_min_j + slack, ess.p_max_w, 0.0)], axis=-1)
        args = (sat_model, km[t:t + 1] * 1e3, track[t:t + 1], p[t:t + 1], 1e-6, 100, t,
                None)
        one = stacks.solve_chunk(*args, caps[None], compiled=Solver().compiled)
        pe = one.p_ess_w[0]
        after = e + np.where(pe > 0, ess.eta_c * pe, pe / ess.eta_d) * dt
        if np.any((after > ess.e_max_j + slack) | (after < ess.e_min_j - slack)):
            room_c = np.maximum(ess.e_max_j - e, 0.0) / (ess.eta_c * dt)
            room_d = np.maximum(e - ess.e_min_j, 0.0) * ess.eta_d / dt
            cut = np.stack([np.minimum(ess.p_max_w, room_c), np.minimum(ess.p_max_w, room_d)],
                           axis=-1)
            one = stacks.solve_chunk(*args, cut[None], compiled=Solver().compiled)
        assert res.e_ess_j[t, 0] == pytest.approx(e[0], rel=1e-9, abs=1e-3)
        np.testing.assert_allclose(res.v_train_v[t], one.v_train_v[0], atol=1e-5)
        np.testing.assert_allclose(res.p_ess_w[t], one.p_ess_w[0], rtol=1e-7, atol=1e-2)
        pe = one.p_ess_w[0]
        e = np.clip(e + np.where(pe > 0, ess.eta_c * pe, pe / ess.eta_d) * dt,
                    ess.e_min_j, ess.e_max_j)
    # the run saturated both ways and reopened, so every path of the reuse was taken
    assert res.e_ess_j[:, 0].max() >= ess.e_max_j[0] * (1 - 1e-9)
    assert res.e_ess_j[:, 0].min() <= ess.e_min_j[0] * (1 + 1e-9)


def test_storage_saturating_beside_a_train_out_of_service_has_no_nan(sat_model) -> None:
    """Regression: a saturating step is solved again alone from its stack's solution,
    where a train out of service has no voltage (NaN); that NaN started the iteration and
    the whole step (and every stored energy after it) came out NaN, as in a day-mode run."""
    n = 30
    p = np.stack([np.full(n, 2.5e6), np.zeros(n)], axis=1)
    km = np.stack([np.full(n, 0.9), np.full(n, np.nan)], axis=1)
    res = solve(sat_model, km, np.zeros_like(p, dtype=int), p, dt_s=0.1)
    ess = sat_model.ess
    assert res.e_ess_j[:, 0].min() <= ess.e_min_j[0] * (1 + 1e-9)    # it ran empty
    for f in ("v_sub_v", "p_sub_w", "p_ess_w", "e_ess_j", "p_loss_w", "p_sub_ac_w"):
        assert np.isfinite(getattr(res, f)).all(), f
    assert np.isfinite(res.v_train_v[:, 0]).all()
    assert np.isnan(res.v_train_v[:, 1]).all()
    np.testing.assert_array_less(np.abs(balance_residual_w(res)),
                                 RTOL_SUM * balance_scale_w(res))


def test_energy_balance_closes_with_storage(saturating) -> None:
    _m, res, _p, dt = saturating
    np.testing.assert_array_less(np.abs(balance_residual_w(res)),
                                 RTOL_SUM * balance_scale_w(res))
    eb = res.energy_balance(dt)
    assert abs(eb["residual_relative"]) <= RTOL_SUM
    assert eb["ess_charge_kwh"] > 0
    assert eb["ess_discharge_kwh"] > 0


def test_solve_with_storage_needs_the_time_step(sat_model: NetworkModel) -> None:
    with pytest.raises(ValueError, match="dt_s"):
        one_step(sat_model, [0.9], [0], [1e6])


def test_simulate_fleet_with_storage_in_the_loop(metro_study: Study,
                                                 metro_model: NetworkModel,
                                                 metro_tt: TimetableResult) -> None:
    """The verification stage puts a fleet on a network with storage: the fleet's time step
    must reach the state-of-charge bookkeeping, and the state of charge is periodic over
    the window (it stores what it gives out, after its efficiencies)."""
    ess = ess_model([5600.0], p_max_w=2e6, e_max_kwh=20.0, v_ch=850.0, v_dis=700.0)
    for name in ("early", "am-peak"):
        fleet = metro_tt.fleets[name]
        run = simulate_fleet(dataclasses.replace(metro_model, ess=ess), fleet)
        eb = run.energy_balance()
        assert abs(eb["residual_relative"]) <= RTOL_SUM
        p, e = run.result.p_ess_w[:, 0], run.result.e_ess_j[:, 0]
        stored = np.sum(np.where(p > 0, ess.eta_c[0] * p, p / ess.eta_d[0])) * fleet.dt_s
        assert abs(stored) <= 1e-6 * ess.e_max_j[0]
        assert ess.e_min_j[0] <= e.min()
        assert e.max() <= ess.e_max_j[0] * (1 + 1e-9)


# --------------------------------------------------------------------------------------
# the example metro: a day's first hour


@pytest.fixture(scope="module")
def day_start(metro_study: Study, metro_model: NetworkModel):
    """The first hour of the example metro's service day (05:30-06:30, day mode): trains
    entering service one by one, long stretches with a single braking train."""
    tt = timetable(study_with(metro_study, {"timetable.mode": "day"}))
    fleet = tt.fleets["day"]
    sel = fleet.t_s < fleet.t_s[0] + 3600.0
    track = np.where(fleet.direction[sel] < 0, 1, 0)
    res = solve(metro_model, fleet.km[sel], track, fleet.p_elec_kw[sel] * 1e3,
                t_s=fleet.t_s[sel])
    return fleet, sel, res


def test_energy_balance_closes_over_the_first_hour_of_the_day(day_start) -> None:
    fleet, _sel, res = day_start
    np.testing.assert_array_less(np.abs(balance_residual_w(res)),
                                 RTOL_SUM * balance_scale_w(res))
    eb = res.energy_balance(fleet.dt_s)
    assert abs(eb["residual_relative"]) <= RTOL_SUM
    assert eb["resistor_kwh"] > 0   # the sparse early service burns


def test_losses_recomputed_on_example_metro_steps(day_start, metro_model: NetworkModel
                                                  ) -> None:
    fleet, sel, res = day_start
    km = fleet.km[sel]
    track = np.where(fleet.direction[sel] < 0, 1, 0)
    busiest = np.argsort(np.isfinite(km).sum(axis=1))[-3:]
    for k in busiest:
        on = np.isfinite(km[k])
        hand = section_losses_w(metro_model.x_m, res.v_sub_v[k], km[k, on] * 1e3, track[k, on],
                                res.v_train_v[k, on], metro_model.r_track_ohm_per_m)
        # out-of-service trains stand at the first substation without current
        assert res.p_loss_w[k] == pytest.approx(hand, rel=RTOL_SOLVE)


# --------------------------------------------------------------------------------------
# symmetry and solver errors


@pytest.mark.parametrize("tracks", [(0, 0), (0, 1)])
def test_a_symmetric_line_gives_symmetric_results(model: NetworkModel, tracks) -> None:
    """Substations at 0 and 2 km, two trains at 0.6 and 1.4 km with the same demand (on
    the same or on different tracks, which are equivalent)."""
    res = one_step(model, [0.6, 1.4], list(tracks), [1.5e6, 1.5e6])
    assert res.v_train_v[0, 0] == pytest.approx(res.v_train_v[0, 1], rel=RTOL_SOLVE)
    assert res.v_sub_v[0, 0] == pytest.approx(res.v_sub_v[0, 1], rel=RTOL_SOLVE)
    assert res.i_sub_a[0, 0] == pytest.approx(res.i_sub_a[0, 1], rel=RTOL_SOLVE)
    # and the substations supply everything: 2 x 1.5 MW + losses
    assert res.p_sub_w.sum() == pytest.approx(3e6 + res.p_loss_w[0], rel=RTOL_SUM)


def test_idle_steps_and_idle_trains_converge(model: NetworkModel) -> None:
    """Steps without any train in service, or with a train that draws nothing standing at a
    substation (the situation at the ends of a service day, and of the padding of steps with
    fewer trains than others), solve like the others: at no load every node sits at U_0
    (within the 0.5 V over which the diode's corner is rounded, module docstring)."""
    km = np.array([[np.nan, np.nan], [0.0, np.nan], [0.0005, 1.0], [1.0, np.nan],
                   [1.0, 1.2]])
    p = np.array([[0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [1e6, 0.0]])
    res = solve(model, km, np.zeros_like(km, dtype=int), p)
    idle = slice(0, 4)
    assert np.all(np.abs(res.v_sub_v[idle] - U0_V) <= NO_LOAD_TOL_V)
    on = np.isfinite(km[idle])
    assert np.all(np.abs(res.v_train_v[idle][on] - U0_V) <= NO_LOAD_TOL_V)
    assert np.all(np.isnan(res.v_train_v[idle][~on]))
    np.testing.assert_allclose(res.p_sub_w[idle], 0.0, atol=1e-3)
    # the loaded step is the one-train solution at mid-line
    v_hand = (750.0 + math.sqrt(750.0**2 - 4 * 0.03 * 1e6)) / 2
    assert res.v_train_v[4, 0] == pytest.approx(v_hand, rel=RTOL_SOLVE)


def test_convergence_error_names_the_time_step(model: NetworkModel) -> None:
    # two loaded steps, the one that needs fewer Newton iterations first; with max_iter set
    # to that number the second step is the first that fails
    km = np.array([[1.0], [1.9]])
    track = np.zeros((2, 1), dtype=int)
    for second in (3.5e6, 4.5e6, 2e6, 0.2e6, 5e6):  # a pair needing different iterations
        p = np.array([[1e6], [second]])
        its = solve(model, km, track, p).iterations
        if its[0] != its[1]:
            break
    assert its[0] != its[1]
    order = np.argsort(its)
    km, p = km[order], p[order]
    with pytest.raises(ConvergenceError, match=r"time step 1 \(t = 3601 s\)"):
        solve(model, km, track, p, max_iter=int(its.min()), t_s=np.array([3600.0, 3601.0]))
    with pytest.raises(ConvergenceError, match="time step 0"):
        solve(model, km[1:], track[1:], p[1:], max_iter=1)


# --------------------------------------------------------------------------------------
# configuration


def _supply(**changes) -> dict:
    """A study dict (stations A 0, B 1.2, C 2.5 km) with a network-ready supply."""
    data = three_station_data()
    supply = {"regen_max_voltage_v": 900, "full_power_min_voltage_v": 500,
              "conductors": {"positive_ohm_per_km": 0.013, "return_ohm_per_km": 0.018},
              "substations": [{"name": "S1", "km": 0.5, "no_load_voltage_v": 790,
                               "source_resistance_ohm": 0.03}]}
    supply.update(changes)
    data["supply"] = supply
    return data


ESS = {"site": "B", "power_kw": 1000, "energy_kwh": 10, "charge_above_v": 850,
       "discharge_below_v": 700}
RECT = {"secondary_voltage_v": 490, "leakage_inductance_mh": 0.00919}


@pytest.mark.parametrize(("supply", "path", "phrase"), [
    ({"substations": [{"name": "S1", "km": 0.5, "no_load_voltage_v": 790,
                       "source_resistance_ohm": 0.03, "rectifier": RECT}]},
     "supply.substations.0", "not both"),
    ({"substations": [{"name": "S1", "km": 0.5, "no_load_voltage_v": 790}]},
     "supply.substations.0", "give both no_load_voltage_v and source_resistance_ohm"),
    ({"substations": [{"name": "S1", "km": 0.5, "source_resistance_ohm": 0.03}]},
     "supply.substations.0", "give both no_load_voltage_v and source_resistance_ohm"),
    ({"ess": [{**ESS, "site": "Bb"}]}, "supply.ess.0.site", "did you mean 'B'?"),
    ({"ess": [{**ESS, "site": "S11"}]}, "supply.ess.0.site", "did you mean 'S1'?"),
    ({"ess": [{**ESS, "soc_min": 0.2, "soc_max": 0.8, "soc_initial": 0.9}]},
     "supply.ess.0", "soc_initial must lie in [soc_min, soc_max]"),
    ({"ess": [{**ESS, "soc_min": 0.2, "soc_max": 0.8, "soc_initial": 0.1}]},
     "supply.ess.0", "soc_initial must lie in [soc_min, soc_max]"),
    ({"ess": [{**ESS, "discharge_below_v": 850}]},
     "supply.ess.0", "discharge_below_v must be below charge_above_v"),
    ({"ess": [{**ESS, "discharge_below_v": 900}]},
     "supply.ess.0", "discharge_below_v must be below charge_above_v"),
])
def test_supply_config_errors(supply: dict, path: str, phrase: str) -> None:
    with pytest.raises(ConfigError) as info:
        validate_study(_supply(**supply))
    assert phrase in problem_at(info.value, path).expected


def test_valid_supply_with_storage_builds_its_model() -> None:
    study = validate_study(_supply(ess=[ESS, {**ESS, "site": "S1", "soc_initial": 0.2}]))
    m = NetworkModel.from_study(study)
    assert m.ess.names == ("ESS B", "ESS S1")
    np.testing.assert_allclose(m.ess.x_m, [1200.0, 500.0], rtol=1e-12)
    # 10 kWh = 36 MJ; soc 0..1; initial 0.5 and 0.2
    np.testing.assert_allclose(m.ess.e_max_j, [36e6, 36e6], rtol=1e-12)
    np.testing.assert_allclose(m.ess.e0_j, [18e6, 7.2e6], rtol=1e-12)
    np.testing.assert_allclose(m.ess.p_max_w, [1e6, 1e6], rtol=1e-12)
    np.testing.assert_allclose(m.bond_x_m, [500.0, 1200.0, 500.0], rtol=1e-12)


def test_supply_errors_from_a_yaml_file(tmp_path) -> None:
    data = _supply(ess=[{**ESS, "site": "Bb"}])
    path = write(tmp_path, yaml.safe_dump(data, sort_keys=False))
    with pytest.raises(ConfigError) as info:
        load_study(path)
    problem = problem_at(info.value, "supply.ess.0.site")
    assert problem.value == "Bb"
    assert "did you mean 'B'?" in problem.expected
    assert problem.line is not None
    assert "site: Bb" in path.read_text().splitlines()[problem.line - 1]


@pytest.mark.parametrize("missing", ["regen_max_voltage_v", "conductors",
                                     "full_power_min_voltage_v"])
def test_network_needs_the_supply_limits(missing: str) -> None:
    data = _supply()
    del data["supply"][missing]
    study = validate_study(data)   # fine for the timetable stage
    with pytest.raises(ConfigError) as info:
        NetworkModel.from_study(study)
    assert [p.path for p in info.value.problems] == [f"supply.{missing}"]


def test_network_names_every_missing_key_at_once() -> None:
    data = _supply(substations=[{"name": "S1", "km": 0.5}])
    del data["supply"]["regen_max_voltage_v"]
    del data["supply"]["conductors"]
    with pytest.raises(ConfigError) as info:
        NetworkModel.from_study(validate_study(data))
    paths = {p.path for p in info.value.problems}
    assert paths == {"supply.regen_max_voltage_v", "supply.conductors",
                     "supply.substations.0"}


def test_network_needs_a_supply_block() -> None:
    study = validate_study(three_station_data())
    with pytest.raises(ConfigError) as info:
        NetworkModel.from_study(study)
    assert [p.path for p in info.value.problems] == ["supply"]


def test_zero_power_voltage_defaults_to_four_fifths_of_full_power() -> None:
    m = NetworkModel.from_study(validate_study(_supply()))
    assert m.u_zero_v == pytest.approx(0.8 * 500.0, rel=1e-12)   # 400 V


def test_zero_power_voltage_is_configurable() -> None:
    """The module docstring names U_zero's key: ``supply.zero_power_voltage_v``."""
    m = NetworkModel.from_study(validate_study(_supply(zero_power_voltage_v=350)))
    assert m.u_zero_v == pytest.approx(350.0, rel=1e-12)


def _with_inverters(model: NetworkModel, inverters: dict[int, tuple[float, float]]
                    ) -> NetworkModel:
    """The model with an inverter (rating [kW], on-voltage [V]) at the given substations
    (by index), at the example's droop and efficiency."""
    n = len(model.x_m)
    on, cap = np.full(n, np.inf), np.zeros(n)
    droop, eta = np.full(n, 0.01), np.ones(n)
    for k, (kw, volts) in inverters.items():
        on[k], cap[k], eta[k] = volts, kw * 1e3, 0.97
    return dataclasses.replace(model, inv_on_v=on, inv_max_w=cap, inv_droop_ohm=droop,
                               inv_eta=eta)


@pytest.mark.parametrize("change", ["larger", "removed", "added", "threshold"])
def test_a_run_beside_a_plan_shares_the_steps_its_solution_solves(
        metro_model: NetworkModel, metro_tt: TimetableResult, change: str) -> None:
    """A network that differs from a solved one in its inverters only (a local search's
    trial) takes the steps whose solution solves it too from that run, and solves the
    rest: every result equals a fresh simulation to well within the solver's tolerance
    (1e-6 V; here 1e-10 V), the taken steps are the base's, and some steps are taken and
    some solved again (so neither path is vacuous)."""
    plan = {0: (900.0, 800.0), 7: (700.0, 800.0)}
    trial = {"larger": {0: (1100.0, 800.0), 7: (700.0, 800.0)},
             "removed": {0: (900.0, 800.0)},
             "added": {**plan, 3: (300.0, 800.0)},
             "threshold": {0: (900.0, 805.0), 7: (700.0, 805.0)}}[change]
    base_model = _with_inverters(metro_model, plan)
    model = _with_inverters(metro_model, trial)
    fleet = metro_tt.fleets["am-peak"]
    base = simulate_fleet(base_model, fleet)
    fresh = simulate_fleet(model, fleet)
    shared = simulate_fleet(model, fleet, base=base)
    taken = shared_steps(model, base_model, base.result)
    assert 0 < taken.sum() < len(taken)
    np.testing.assert_array_equal(shared.result.v_nodes[taken], base.result.v_nodes[taken])
    np.testing.assert_allclose(shared.result.v_nodes, fresh.result.v_nodes, rtol=0,
                               atol=1e-6, equal_nan=True)
    for name in ("p_sub_w", "p_sub_ac_w", "p_resistor_w", "p_loss_w"):
        a, b = getattr(shared.result, name).sum(), getattr(fresh.result, name).sum()
        assert a == pytest.approx(b, rel=1e-9, abs=1e-3), name
    assert abs(shared.energy_balance()["residual_relative"]) < 1e-9


def test_a_network_that_differs_in_more_than_its_inverters_shares_nothing(
        metro_model: NetworkModel, metro_tt: TimetableResult) -> None:
    """Another rail resistance (or anything but the inverters) changes every step's
    solution: no step is taken from the base, and the run is the fresh one, bit for
    bit."""
    base_model = _with_inverters(metro_model, {0: (900.0, 800.0)})
    model = dataclasses.replace(_with_inverters(metro_model, {0: (1000.0, 800.0)}),
                                r_track_ohm_per_m=1.01 * metro_model.r_track_ohm_per_m)
    fleet = metro_tt.fleets["am-peak"]
    base = simulate_fleet(base_model, fleet)
    assert not shared_steps(model, base_model, base.result).any()
    shared = simulate_fleet(model, fleet, base=base)
    fresh = simulate_fleet(model, fleet)
    np.testing.assert_array_equal(shared.result.v_nodes, fresh.result.v_nodes)


@pytest.mark.parametrize(("inverters", "load_scale"), [
    (dict.fromkeys(range(8), 800.0), 1.0),   # every substation reversible: corners at U_on
    ({0: 64.7}, 0.65),                     # one small inverter, light load: warm starts
])                                         # that cycle are solved again cold
def test_reversible_substations_on_the_example_converge_and_balance(
        metro_study: Study, inverters: dict[int, float], load_scale: float) -> None:
    subs = [s.model_dump(exclude_none=True) for s in metro_study.supply.substations]
    for k, kw in inverters.items():
        subs[k]["reversible"] = {"inverter_kw": kw, "on_voltage_v": 817.5}
    study = study_with(metro_study, {"supply.substations": subs, "scenarios": None,
                                     "sizing": None})
    periods = [{**p.model_dump(exclude_none=True), "load_factor": p.load_factor * load_scale}
               for p in study.timetable.periods if p.load_factors is None]
    study = study_with(study, {"timetable.periods": periods})
    model = NetworkModel.from_study(study)
    for fleet in timetable(study).fleets.values():
        run = simulate_fleet(model, fleet)
        eb = run.energy_balance()
        assert abs(eb["residual_relative"]) < 1e-6          # the bound over a day
        reverse = -np.minimum(run.result.p_sub_w, 0.0)
        diodes = [k for k in range(8) if k not in inverters]
        if diodes:
            assert reverse[:, diodes].max() <= 1e-6
        assert reverse.max() <= max(inverters.values()) * 1e3 * (1 + 1e-9)
