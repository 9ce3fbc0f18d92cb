"""Sizing (essize.sizing): hand-solvable programs, an independent LP formulation
(scipy.optimize.linprog with HiGHS), economics, monotonicity through the whole pipeline,
the verification in the network, and the error paths.

Hand case (``pulse``): one window, repeated W times a year, 1 s steps; a surplus pulse of
S kW for tau_s s, later a demand of Q kW for tau_q s. Storing p kW of the pulse costs
a_E E + a_P p with E = eta_c p tau_s / 3600 / (soc_max - soc_min) (the usable window holds
the charge; C-rate not binding) and earns W price eta_c eta_d p tau_s / 3600 (all of it is
discharged into the demand). Both are linear in p, so the optimum is p = S if the margin
per kW is positive and 0 otherwise.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.optimize as so
import scipy.sparse as sp
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from essize import session
from essize.config import Technology, study_with
from essize.sizing import Economics, SiteData, SiteProgram, crf
from essize.sizing.screen import screened

RTOL = 1e-6      # interior-point optimum against a closed form or a simplex optimum
W = 1e5          # window repetitions a year
S_KW, TAU_S = 1000.0, 10
Q_KW, TAU_Q = 1000.0, 20


def tech(**kw) -> Technology:
    base = {"name": "t", "energy_cost_eur_per_kwh": 0.0, "power_cost_eur_per_kw": 0.0,
            "charge_efficiency": 0.9, "discharge_efficiency": 0.9, "soc_min": 0.0,
            "soc_max": 1.0, "max_c_rate_per_h": 1e4, "calendar_life_years": 10.0,
            "cycle_life": 1e12}
    return Technology(**{**base, **kw})


def econ(techs, a_e=None, a_p=None, wear=None, price=0.1, export=0.0, a_inv=0.0,
         eta_inv=1.0) -> Economics:
    """Economics with annualised costs given directly [EUR/kWh/yr], [EUR/kW/yr]."""
    names = [t.name for t in techs]
    a_e = a_e or dict.fromkeys(names, 0.0)
    a_p = a_p or dict.fromkeys(names, 0.0)
    return Economics(price=price, export_price=export, eta_inv=eta_inv, a_e=a_e,
                     om_e=dict.fromkeys(names, 0.0), a_p=a_p,
                     a_inv=a_inv, wear=wear or dict.fromkeys(names, 0.0), demand_charge=0.0,
                     capex_e=dict.fromkeys(names, 0.0), capex_p=dict.fromkeys(names, 0.0),
                     capex_inv=0.0, om_share=dict.fromkeys(names, 0.0), om_inv=0.0)


def pulse(n_steps: int = 100, s_kw: float = S_KW, q_kw: float = Q_KW) -> SiteData:
    s = np.zeros(n_steps)
    q = np.zeros(n_steps)
    s[:TAU_S] = s_kw
    q[50:50 + TAU_Q] = q_kw
    return SiteData.from_windows("A", [{"scenario": "base", "period": "p", "weight": W,
                                        "dt_s": 1.0, "surplus_kw": s, "demand_kw": q}])


def solve(data, techs, e, allow_ess=True, allow_inv=False):
    return SiteProgram(data, tuple(techs), False).solve(e, allow_ess, allow_inv)


# --------------------------------------------------------------------------------------
# closed forms


def test_pulse_optimum_is_the_closed_form() -> None:
    t = tech()
    a_e, a_p = 1000.0, 10.0
    sol = solve(pulse(), [t], econ([t], {"t": a_e}, {"t": a_p}))
    e_star = 0.9 * S_KW * TAU_S / 3600                     # kWh, soc window 1
    assert sol.power_kw[0] == pytest.approx(S_KW, rel=RTOL)
    assert sol.energy_kwh[0] == pytest.approx(e_star, rel=RTOL)
    delivered = W * 0.81 * S_KW * TAU_S / 3600              # kWh/yr
    assert sol.recovered_kwh_per_year == pytest.approx(delivered, rel=RTOL)
    objective_eur = a_e * e_star + a_p * S_KW - 0.1 * delivered
    assert sol.objective_keur * 1e3 == pytest.approx(objective_eur, rel=RTOL)


def test_soc_window_and_c_rate_set_the_energy() -> None:
    # usable window 0.6: E = stored / 0.6
    t = tech(soc_min=0.2, soc_max=0.8)
    sol = solve(pulse(), [t], econ([t], {"t": 1000.0}, {"t": 1.0}))
    assert sol.energy_kwh[0] == pytest.approx(0.9 * S_KW * TAU_S / 3600 / 0.6, rel=RTOL)
    # C-rate 100 /h: P <= 100 E binds, E = P / 100 (margin per kW still positive:
    # 22.5 EUR earned against 1000 / 100 + 10 = 20 EUR)
    t = tech(max_c_rate_per_h=100.0)
    sol = solve(pulse(), [t], econ([t], {"t": 1000.0}, {"t": 10.0}))
    assert sol.power_kw[0] == pytest.approx(S_KW, rel=RTOL)
    assert sol.energy_kwh[0] == pytest.approx(S_KW / 100.0, rel=RTOL)


def test_storage_that_cannot_pay_is_not_built() -> None:
    t = tech()
    earned_per_kw = W * 0.1 * 0.81 * TAU_S / 3600            # 22.5 EUR/kW/yr
    for a_p in (earned_per_kw * 1.01, 1e6):                  # just above break-even, huge
        sol = solve(pulse(), [t], econ([t], {"t": 1.0}, {"t": a_p}))
        assert sol.power_kw[0] == 0.0
        assert sol.energy_kwh[0] == 0.0
        assert sol.recovered_kwh_per_year == 0.0


def test_zero_energy_price_builds_nothing() -> None:
    t = tech()
    sol = solve(pulse(), [t], econ([t], {"t": 1.0}, {"t": 1.0}, price=0.0))
    assert sol.energy_kwh[0] == 0.0
    assert sol.power_kw[0] == 0.0


def test_free_storage_captures_everything_up_to_its_losses() -> None:
    t = tech()
    sol = solve(pulse(), [t], econ([t]))
    assert sol.recovered_kwh_per_year == pytest.approx(W * 0.81 * S_KW * TAU_S / 3600,
                                                       rel=RTOL)
    # demand too small for all of it: what the demand takes
    sol = solve(pulse(q_kw=100.0), [t], econ([t]))
    assert sol.recovered_kwh_per_year == pytest.approx(W * 100.0 * TAU_Q / 3600, rel=RTOL)


def test_cycle_wear_replaces_the_calendar_cost_when_larger() -> None:
    # wear w per kWh discharged above the calendar term: energy part costs w x discharge
    t = tech()
    delivered_per_kw = W * 0.81 * TAU_S / 3600               # kWh/yr per kW stored
    wear = 0.05                                              # EUR/kWh
    a_p = 0.5                                                # EUR/kW/yr
    sol = solve(pulse(), [t], econ([t], {"t": 1.0}, {"t": a_p}, wear={"t": wear}))
    assert sol.power_kw[0] == pytest.approx(S_KW, rel=RTOL)
    expect = S_KW * (delivered_per_kw * (wear - 0.1) + a_p)
    assert sol.objective_keur * 1e3 == pytest.approx(expect, rel=RTOL)


def test_inverter_exports_the_surplus_at_its_efficiency() -> None:
    t = tech()
    e = econ([t], price=0.1, export=0.08, a_inv=1.0, eta_inv=0.97)
    sol = solve(pulse(), [t], e, allow_ess=False, allow_inv=True)
    assert sol.inverter_kw == pytest.approx(S_KW, rel=RTOL)
    assert sol.exported_kwh_per_year == pytest.approx(W * 0.97 * S_KW * TAU_S / 3600,
                                                      rel=RTOL)
    assert sol.energy_kwh[0] == 0.0


def test_netting_leaves_no_step_with_both_surplus_and_demand() -> None:
    s = np.array([5.0, 3.0, 0.0, 2.0])
    q = np.array([1.0, 3.0, 4.0, 0.0])
    data = SiteData.from_windows("A", [{"scenario": "b", "period": "p", "weight": 2.0,
                                        "dt_s": 3600.0, "surplus_kw": s, "demand_kw": q}])
    assert np.all(data.surplus_kw * data.demand_kw == 0.0)
    np.testing.assert_array_equal(data.surplus_kw, [4.0, 0.0, 2.0])   # idle step dropped
    np.testing.assert_array_equal(data.demand_kw, [0.0, 4.0, 0.0])
    assert data.netted_kwh_per_year == pytest.approx(2.0 * (1.0 + 3.0))


@pytest.mark.parametrize(("interval_s", "expected_kw"), [
    (900.0, 0.81 * 500.0 * 100.0 / 900.0),     # the whole window is one interval: 45 kW
    (300.0, 0.81 * 500.0 * 100.0 / 300.0),     # the demand fits in one interval: 135 kW
])
def test_demand_charge_acts_on_the_metered_interval_mean(interval_s: float,
                                                         expected_kw: float) -> None:
    """A 900 s window that repeats: 500 kW of surplus for 100 s, later 2,000 kW of demand
    for 100 s. Storage free, energy worth nothing, a demand charge of 100 EUR/kW/yr: all
    the surplus is stored and discharged into the demand, 0.81 x 500 kW x 100 s. The
    metered peak is the interval's mean, so it falls by that energy over the interval
    (900 s: 45 kW; 300 s: 135 kW), not by the 405 kW a 1 s peak would fall."""
    n = 900
    s, q = np.zeros(n), np.zeros(n)
    s[:100], q[200:300] = 500.0, 2000.0
    data = SiteData.from_windows("A", [{"scenario": "b", "period": "p", "weight": W,
                                        "dt_s": 1.0, "surplus_kw": s, "demand_kw": q}])
    t = tech()
    e = dataclasses.replace(econ([t], {"t": 1e-3}, price=0.0), demand_charge=100.0)
    sol = SiteProgram(data, (t,), True, interval_s).solve(e, True, False)
    assert sol.peak_reduction_kw == pytest.approx(expected_kw, rel=RTOL)
    assert sol.annual_saving_eur(e) == pytest.approx(100.0 * expected_kw, rel=RTOL)


def test_metering_intervals_of_a_day_and_of_a_repeating_window() -> None:
    """Intervals of 4 steps start every step (4 // INTERVAL_PHASES): a day of 6 steps has
    3 (the last ends at its end), a repeating window of 6 has 6 (they wrap); a window
    shorter than an interval is its own mean."""
    from essize.sizing.windows import INTERVAL_PHASES, interval_matrix

    assert INTERVAL_PHASES == 4
    p = np.arange(1.0, 7.0)
    np.testing.assert_allclose(interval_matrix(6, 4, False) @ p, [2.5, 3.5, 4.5])
    np.testing.assert_allclose(interval_matrix(6, 4, True) @ p,
                               [2.5, 3.5, 4.5, 4.0, 3.5, 3.0])
    np.testing.assert_allclose(interval_matrix(3, 4, True) @ p[:3], [2.0])


def test_capital_recovery_factor() -> None:
    # 7 %, 20 years: 0.0943929 (annuity tables); 0 %: 1 / n
    assert crf(0.07, 20) == pytest.approx(0.07 / (1 - 1.07**-20), rel=1e-12)
    assert crf(0.07, 20) == pytest.approx(0.0943929, abs=1e-7)
    assert crf(0.0, 25) == pytest.approx(0.04)


# --------------------------------------------------------------------------------------
# an independent formulation: scipy linprog (HiGHS) on the same programs


def linprog_optimum(data: SiteData, techs, e: Economics, allow_ess=True, allow_inv=True):
    """The program of essize.sizing written out as one sparse LP, in kW, kWh and EUR.

    Columns: per technology E, P, z (epigraph of the energy cost's max), then per step
    c_k, d_k, e_k; then P_inv, then x per step."""
    n, n_k = data.n_steps, len(techs)
    wh = data.weight * data.hours
    cols = {}
    idx = 0

    def add(name, size):
        nonlocal idx
        cols[name] = np.arange(idx, idx + size)
        idx += size

    for k in range(n_k):
        add(f"E{k}", 1)
        add(f"P{k}", 1)
        add(f"z{k}", 1)
        add(f"c{k}", n)
        add(f"d{k}", n)
        add(f"e{k}", n)
    add("inv", 1)
    add("x", n)
    cost = np.zeros(idx)
    eye_c = sp.eye(n, format="csr")
    blocks_ub, rhs_ub, blocks_eq, rhs_eq = [], [], [], []

    def block(parts, rhs, eq=False):
        m = sp.lil_matrix((len(rhs), idx))
        for cidx, mat in parts:
            m[:, cidx] = mat
        (blocks_eq if eq else blocks_ub).append(m.tocsr())
        (rhs_eq if eq else rhs_ub).append(np.asarray(rhs, dtype=float))

    ones = np.ones((n, 1))
    # surplus: sum_k c_k + x <= s ; demand: sum_k d_k <= q
    block([(cols[f"c{k}"], eye_c) for k in range(n_k)] + [(cols["x"], eye_c)],
          data.surplus_kw)
    block([(cols[f"d{k}"], eye_c) for k in range(n_k)], data.demand_kw)
    block([(cols["x"], eye_c), (cols["inv"], -ones)], np.zeros(n))
    nxt = sp.csr_matrix((np.ones(n), (np.arange(n), data.next_step)), shape=(n, n))
    for k, t in enumerate(techs):
        block([(cols[f"c{k}"], eye_c), (cols[f"P{k}"], -ones)], np.zeros(n))
        block([(cols[f"d{k}"], eye_c), (cols[f"P{k}"], -ones)], np.zeros(n))
        block([(cols[f"e{k}"], -eye_c), (cols[f"E{k}"], t.soc_min * ones)], np.zeros(n))
        block([(cols[f"e{k}"], eye_c), (cols[f"E{k}"], -t.soc_max * ones)], np.zeros(n))
        block([(cols[f"P{k}"], np.ones((1, 1))), (cols[f"E{k}"], -t.max_c_rate_per_h
                                                  * np.ones((1, 1)))], [0.0])
        # z >= A_j E + B_j x annual discharge, every plane j of the replacement cost
        for a_j, b_j in zip(*e.replacement(t.name), strict=True):
            block([(cols[f"z{k}"], -np.ones((1, 1))), (cols[f"E{k}"], a_j * np.ones((1, 1))),
                   (cols[f"d{k}"], b_j * wh[None, :])], [0.0])
        # e[next] - e - h (eta_c c - d / eta_d) = 0
        h = sp.diags(data.hours)
        block([(cols[f"e{k}"], nxt - eye_c), (cols[f"c{k}"], -t.charge_efficiency * h),
               (cols[f"d{k}"], h / t.discharge_efficiency)], np.zeros(n), eq=True)
        cost[cols[f"z{k}"]] = 1.0
        cost[cols[f"P{k}"]] = e.a_p[t.name]
        cost[cols[f"d{k}"]] = -e.price * wh
    cost[cols["inv"]] = e.a_inv
    cost[cols["x"]] = -e.export_price * e.eta_inv * wh
    bounds = [(0, None)] * idx
    if not allow_ess:
        for k in range(n_k):
            bounds[cols[f"E{k}"][0]] = (0, 0)
            bounds[cols[f"P{k}"][0]] = (0, 0)
    if not allow_inv:
        bounds[cols["inv"][0]] = (0, 0)
    res = so.linprog(cost, A_ub=sp.vstack(blocks_ub), b_ub=np.concatenate(rhs_ub),
                     A_eq=sp.vstack(blocks_eq), b_eq=np.concatenate(rhs_eq), bounds=bounds,
                     method="highs")
    assert res.status == 0, res.message
    return res.fun, res.x, cols


def random_site(rng: np.random.Generator, n_windows: int = 2, n_steps: int = 40) -> SiteData:
    windows = []
    for j in range(n_windows):
        s = np.where(rng.random(n_steps) < 0.25, rng.uniform(200, 2000, n_steps), 0.0)
        q = np.where(rng.random(n_steps) < 0.35, rng.uniform(200, 3000, n_steps), 0.0)
        windows.append({"scenario": "b", "period": f"p{j}", "weight": rng.uniform(2e4, 1e5),
                        "dt_s": float(rng.choice([1.0, 2.0])), "surplus_kw": s,
                        "demand_kw": q})
    return SiteData.from_windows("A", windows)


@pytest.mark.parametrize("seed", range(6))
def test_clarabel_optimum_equals_highs_linprog(seed: int) -> None:
    rng = np.random.default_rng(seed)
    techs = [tech(name="sc", charge_efficiency=0.95, discharge_efficiency=0.95,
                  soc_min=0.25, max_c_rate_per_h=500.0),
             tech(name="li", charge_efficiency=0.92, discharge_efficiency=0.92, soc_min=0.1,
                  soc_max=0.9, max_c_rate_per_h=2.0)][: 1 + seed % 2]
    e = econ(techs, a_e={"sc": rng.uniform(20, 200), "li": rng.uniform(2, 10)},
             a_p={"sc": rng.uniform(0.5, 4), "li": rng.uniform(0.5, 4)},
             wear={"sc": 0.001, "li": rng.uniform(0.0, 0.05)}, price=0.12, export=0.07,
             a_inv=rng.uniform(0.5, 4), eta_inv=0.97)
    data = random_site(rng)
    ours = SiteProgram(data, tuple(techs), False).solve(e, True, True)
    fun, _x, _cols = linprog_optimum(data, techs, e)
    assert fun < 0   # the random cases do invest (so the comparison is not 0 = 0)
    assert ours.objective_keur * 1e3 == pytest.approx(fun, rel=RTOL)


@pytest.mark.parametrize(("allow_ess", "allow_inv"), [(True, False), (False, True)])
def test_alternatives_equal_linprog_with_bounds(allow_ess: bool, allow_inv: bool) -> None:
    rng = np.random.default_rng(11)
    techs = [tech(name="sc", soc_min=0.25)]
    e = econ(techs, a_e={"sc": 50.0}, a_p={"sc": 1.0}, price=0.12, export=0.1,
             a_inv=1.0, eta_inv=0.97)
    data = random_site(rng)
    fun, _x, _cols = linprog_optimum(data, techs, e, allow_ess, allow_inv)
    # the full program with the other device excluded, and the program built without it
    for devices in ((True, True), (allow_ess, allow_inv)):
        ours = SiteProgram(data, tuple(techs), False, devices=devices).solve(
            e, allow_ess, allow_inv)
        assert ours.objective_keur * 1e3 == pytest.approx(fun, rel=RTOL)
        if not allow_ess:
            assert ours.energy_kwh[0] == 0.0
        if not allow_inv:
            assert ours.inverter_kw == 0.0


@pytest.mark.parametrize("network", [False, True])
@pytest.mark.parametrize("charge", [0.0, 60.0])
@pytest.mark.parametrize(("allow_ess", "allow_inv"), [(True, False), (False, True)])
def test_program_without_a_device_equals_the_full_one(allow_ess: bool, allow_inv: bool,
                                                      charge: float, network: bool) -> None:
    """A program built without the device an alternative excludes (its variables left
    out) has the full program's optimum with that device held at zero: the same
    capacities, flows and net benefit; with a demand charge, and with network-measured
    values per step (which the nearest-site LP of linprog_optimum does not cover)."""
    rng = np.random.default_rng(23)
    techs = (tech(name="sc", soc_min=0.25, max_c_rate_per_h=300.0),
             tech(name="li", soc_min=0.1, soc_max=0.9, max_c_rate_per_h=2.0))
    e = dataclasses.replace(
        econ(list(techs), a_e={"sc": 40.0, "li": 6.0}, a_p={"sc": 1.0, "li": 2.0},
             wear={"sc": 0.001, "li": 0.02}, price=0.12, export=0.1, a_inv=1.0,
             eta_inv=0.97), demand_charge=charge)
    data = random_site(rng)
    if network:
        n = data.n_steps
        data = dataclasses.replace(data, absorb_factor=rng.uniform(-0.3, 0.2, n),
                                   discharge_factor=rng.uniform(0.9, 1.3, n))
    full, alone = (SiteProgram(data, techs, True, devices=d).solve(e, allow_ess, allow_inv)
                   for d in ((True, True), (allow_ess, allow_inv)))
    assert full.energy_kwh.sum() + full.inverter_kw > 0   # it invests: not 0 = 0
    for name in ("energy_kwh", "power_kw", "inverter_kw", "discharged_kwh_per_year",
                 "exported_kwh_per_year", "taken_kwh_per_year", "peak_reduction_kw"):
        assert np.asarray(getattr(alone, name)) == pytest.approx(
            np.asarray(getattr(full, name)), rel=1e-5, abs=1e-3), name
    worth = [s.annual_saving_eur(e) - s.annualised_cost_eur(e) for s in (full, alone)]
    assert worth[1] == pytest.approx(worth[0], rel=1e-6)
    with pytest.raises(ValueError, match="built without"):
        SiteProgram(data, techs, False, devices=(allow_ess, allow_inv)).solve(e, True, True)


# --------------------------------------------------------------------------------------
# monotone in the pulse (hypothesis): more surplus never lowers the optimal energy


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(s_kw=st.floats(100.0, 3000.0), extra=st.floats(1.0, 2000.0),
       a_e=st.floats(10.0, 3000.0))
def test_more_surplus_never_lowers_the_optimal_energy(s_kw: float, extra: float,
                                                      a_e: float) -> None:
    t = tech(soc_min=0.25)
    e = econ([t], {"t": a_e}, {"t": 5.0})
    small = solve(pulse(s_kw=s_kw, q_kw=5000.0), [t], e)
    big = solve(pulse(s_kw=s_kw + extra, q_kw=5000.0), [t], e)
    assert big.energy_kwh[0] >= small.energy_kwh[0] * (1 - RTOL) - 1e-6


# --------------------------------------------------------------------------------------
# through the whole pipeline (timetable, network, profiles, sizing)


def small_line(load_factor: float, approach_permille: float):
    """A, B (1.2 km), C (2.5 km) with diode substations at A and C, one train in service at
    a time (a 900 s headway) and no electric-brake limit, supercapacitors at B only; the
    last 400 m into B at ``approach_permille`` (negative: downhill in the up direction).
    The regeneration limit is set low (820 V) so that a lone braking train burns."""
    from essize.config import validate_study

    return validate_study(small_line_data(load_factor, approach_permille))


def small_line_data(load_factor: float = 0.3, approach_permille: float = -10.0,
                    network: bool = False) -> dict:
    """The study of :func:`small_line` as a plain dict (as from YAML). ``network``: size
    with the network in the loop (:mod:`essize.sizing.coupling`); without it, the program of the
    nearest-site picture, which most of these tests examine."""
    from tests.helpers_line import lu_without_brake_limits, three_station_data

    d = three_station_data()
    d["train"] = lu_without_brake_limits()
    d["timetable"]["periods"][0].update(load_factor=load_factor, headway_s=900.0)
    d["line"]["gradients"] = [
        {"from_km": 0.0, "to_km": 0.8, "gradient_permille": 0.0},
        {"from_km": 0.8, "to_km": 1.2, "gradient_permille": approach_permille},
        {"from_km": 1.2, "to_km": 2.5, "gradient_permille": 0.0}]
    sub = {"no_load_voltage_v": 790.0, "source_resistance_ohm": 0.033}
    d["supply"] = {"nominal_voltage_v": 750.0, "regen_max_voltage_v": 820.0,
                   "full_power_min_voltage_v": 500.0,
                   "conductors": {"positive_ohm_per_km": 0.013, "return_ohm_per_km": 0.018},
                   "substations": [{"name": "S1", "km": 0.0, **sub},
                                   {"name": "S2", "km": 2.5, **sub}]}
    d["sizing"] = {"ess_sites": ["B"], "inverter_sites": [], "alternatives": ["none", "ess"],
                   "technologies": [{"preset": "supercapacitor",
                                     "energy_cost_eur_per_kwh": 1000.0,
                                     "power_cost_eur_per_kw": 30.0}],
                   "energy_price_eur_per_kwh": 0.15, "export_price_eur_per_kwh": 0.15,
                   "network_in_loop": ["ess", "reversible", "both"] if network else []}
    return d


def energy_at_b(study) -> float:
    from essize.sizing import size

    return float(size(study, verify=False).alternatives["ess"].sites["B"].energy_kwh.sum())


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(load=st.floats(0.0, 1.0), more_load=st.floats(0.0, 0.8),
       slope=st.floats(-30.0, -1.0), steeper=st.floats(0.0, 15.0))
def test_heavier_load_or_steeper_approach_never_lowers_the_energy_at_b(
        load: float, more_load: float, slope: float, steeper: float) -> None:
    """On a line where one train is in service at a time and all braking is electric, more
    mass or a steeper downhill approach means more energy burnt at B in each braking, so
    the optimal ESS there is never smaller.

    The converter's cost is set to zero here: with it in the trade-off, E and P move
    together and a higher, shorter pulse can make a smaller E optimal (measured: E fell
    from 11.42 to 11.24 kWh between load 0.02 and 0.047 at 30 EUR/kW, both Clarabel and
    HiGHS). The approach starts downhill (-1 permille): from level to -0.5 permille the
    train starts holding its speed with a brake application that splits the braking, and
    E fell by 0.08 %. With other trains in service or a brake envelope the property need
    not hold either (more absorbed by other trains, more friction braking)."""
    def energy(lf: float, grade: float) -> float:
        study = study_with(small_line(lf, grade),
                           {"sizing.technologies.0.power_cost_eur_per_kw": 0.0})
        return energy_at_b(study)

    base = energy(load, slope)
    assert base > 0.0                                     # the case does invest
    assert energy(min(load + more_load, 2.0), slope) >= base * (1 - RTOL)
    assert energy(load, slope - steeper) >= base * (1 - RTOL)


@pytest.fixture(scope="module")
def metro_sizing():
    from essize.config import load_study, study_with
    from essize.sizing import size
    from tests.helpers_line import EXAMPLE

    study = study_with(load_study(EXAMPLE), {
        "sizing.technologies": [{"preset": "supercapacitor",
                                 "energy_cost_eur_per_kwh": 1500.0}],
        "sizing.energy_price_eur_per_kwh": 0.15, "sizing.inverter.cost_eur_per_kw": 100.0,
        "sizing.network_in_loop": []})
    return size(study)


def test_verification_of_the_inverter_plan_on_the_example_line(metro_sizing) -> None:
    """Inverters in the network take burnt energy also from beyond their own catchment
    (that of a substation left without one), so the program's prediction is conservative:
    the simulated fall in burnt energy is never below 90 % of the predicted intake
    (measured: +4.5 % with inverters at 100 EUR/kW here, +33 % at the example's 340
    EUR/kW, where only the two end substations get one)."""
    r = metro_sizing
    assert r.best == "reversible"
    v = r.verification
    assert v["alternative"] == "reversible"
    assert v["burnt_reduction_mwh_per_year"] >= 0.9 * v["predicted_burnt_reduction_mwh_per_year"]
    assert v["predicted_burnt_reduction_mwh_per_year"] > 0


def _sites_of(result):
    from essize.sizing import sizing_sites

    return sizing_sites(result.study).attribution


def test_alternatives_report_and_best(metro_sizing) -> None:
    d = metro_sizing.to_dict()
    assert set(d["alternatives"]) == {"none", "ess", "reversible", "both"}
    alts = d["alternatives"]
    assert alts["none"]["recovered_mwh_per_year"] == 0.0
    assert alts["none"]["capital_cost"] == 0.0
    # the screening's both is its own joint program (its own attribution of the burnt
    # energy), never another alternative's plan put in its place
    assert not alts["both"]["note"]
    assert alts["both"]["sites"] != alts["ess"]["sites"]
    assert alts["both"]["sites"] != alts["reversible"]["sites"]
    best = max(alts, key=lambda a: alts[a]["net_annual_benefit"])
    assert d["best"] == best
    for alt in alts.values():
        for site in alt["sites"].values():
            assert set(site) >= {"energy_kwh", "power_kw", "inverter_kw",
                                 "recovered_mwh_per_year"}
        total = sum(s["recovered_mwh_per_year"] for s in alt["sites"].values())
        assert alt["recovered_mwh_per_year"] == pytest.approx(total, rel=1e-12, abs=1e-12)
        # nothing recovered beyond what was burnt (after the device's efficiency)
        assert alt["recovered_mwh_per_year"] <= metro_sizing.burnt_mwh_per_year
    s = d["solver"]
    assert s["name"] == "CLARABEL"
    assert s["status"] == "optimal"
    assert s["iterations"] > 0
    assert s["solve_time_s"] > 0
    v = d["verification"]
    assert set(v) >= {"predicted_mwh_per_year", "simulated_mwh_per_year", "difference_pct"}
    # every investing alternative verified in the network, each marked as a screening
    investing = {a for a, alt in alts.items() if alt["recovered_mwh_per_year"] > 0}
    assert investing == {"ess", "reversible", "both"}
    assert set(v["alternatives"]) == investing
    assert not any(row["network_in_loop"] for row in v["alternatives"].values())


# --------------------------------------------------------------------------------------
# essize size: output and error paths


def _write_small(tmp_path, change=None):
    import yaml

    d = small_line_data()
    if change:
        change(d)
    path = tmp_path / "small.yaml"
    path.write_text(yaml.safe_dump(d, sort_keys=False), encoding="utf-8")
    return path, path.read_text(encoding="utf-8")


def _size(*args):
    from typer.testing import CliRunner

    from essize.cli import app

    return CliRunner().invoke(app, ["size", *map(str, args)])


def test_size_cli_json_and_out(tmp_path) -> None:
    import json

    path, _ = _write_small(tmp_path)
    out = tmp_path / "out"
    res = _size(path, "--json", "--out", out)
    assert res.exit_code == 0, res.output
    d = json.loads(res.stdout)
    assert set(d["alternatives"]) == {"none", "ess"}
    b = d["alternatives"]["ess"]["sites"]["B"]
    assert b["energy_kwh"] > 0
    assert b["power_kw"] > 0
    assert d["alternatives"]["ess"]["payback_years"] > 0
    assert d["best"] in d["alternatives"]
    assert set(d["solver"]) >= {"name", "status", "iterations", "solve_time_s"}
    assert set(d["verification"]) >= {"predicted_mwh_per_year", "simulated_mwh_per_year",
                                      "difference_pct"}
    assert sorted(p.name for p in out.iterdir()) == ["alternatives.csv", "plans",
                                                    "sizes.csv", "sizing.json"]
    assert sorted(p.name for p in (out / "plans").iterdir()) == ["ess.yaml"]
    # the same through --solver HIGHS (another installed solver; no banner in the JSON)
    res = _size(path, "--json", "--solver", "highs")
    assert res.exit_code == 0, res.output
    again = json.loads(res.stdout)
    assert again["solver"]["name"] == "HIGHS"
    assert again["alternatives"]["ess"]["sites"]["B"]["energy_kwh"] == pytest.approx(
        b["energy_kwh"], rel=1e-5)


@pytest.mark.parametrize(("change", "needle", "parts"), [
    (lambda d: d["sizing"].update(ess_sites=["Bee"]), "Bee",
     ["sizing.ess_sites.0", "one of the stations or substations", "A, B, C, S1, S2"]),
    (lambda d: d["sizing"]["technologies"][0].update(preset="flywheel"), "flywheel",
     ["sizing.technologies.0.preset", "supercapacitor"]),
    (lambda d: d["sizing"]["technologies"][0].update(soc_min=1.0), "soc_min",
     ["sizing.technologies.0.soc_min", "1.0"]),
    (lambda d: d["sizing"].update(alternatives=["ess", "hydrogen"]), "hydrogen",
     ["sizing.alternatives.1", "hydrogen"]),
    (lambda d: d["sizing"].update(discount_rate=1.5), "discount_rate",
     ["sizing.discount_rate", "1.5"]),
])
def test_size_cli_bad_sizing_block(tmp_path, change, needle, parts) -> None:
    from tests.helpers import assert_usage_error, line_of

    path, text = _write_small(tmp_path, change)
    out = tmp_path / "out"
    res = _size(path, "--out", out)
    assert_usage_error(res, *parts, f"line {line_of(text, needle)}")
    assert not out.exists()


def test_size_cli_unknown_solver_and_missing_block(tmp_path) -> None:
    from tests.helpers import assert_usage_error

    path, _ = _write_small(tmp_path)
    assert_usage_error(_size(path, "--solver", "NOPE"), "--solver", "NOPE", "CLARABEL")
    path, _ = _write_small(tmp_path, lambda d: d.pop("sizing"))
    assert_usage_error(_size(path), "sizing", "a sizing: block")


def test_a_solution_that_is_not_optimal_is_an_error(tmp_path, monkeypatch) -> None:
    """Whatever status the solver ends with, only "optimal" is reported; anything else is
    exit code 1 with the study, site and alternative named, and nothing written."""
    import essize.sizing as sizing

    monkeypatch.setattr(sizing.program, "OK_STATUSES", ())   # even "optimal" is not accepted
    path, _ = _write_small(tmp_path)
    out = tmp_path / "out"
    res = _size(path, "--out", out)
    assert res.exit_code == 1, res.output
    assert "Traceback" not in res.output
    assert "site B, alternative ess" in res.stderr
    assert "not optimal" in res.stderr
    assert not out.exists()


def test_storage_that_accumulates_over_many_pulses_equals_linprog() -> None:
    """An hour of short pulses and demands (the benchmark's profile): the optimum stores
    over several pulses before it empties, so E exceeds any one pulse's energy; Clarabel
    and HiGHS agree (this caught a bound on E taken from one run's energy)."""
    rng = np.random.default_rng(0)
    n = 3600
    s, q = np.zeros(n), np.zeros(n)
    t = 0
    while t < n:
        pulse = int(rng.integers(10, 21))
        s[t:t + pulse] = rng.uniform(500, 2000)
        start = t + pulse + int(rng.integers(3, 10))
        q[start:start + int(rng.integers(20, 41))] = rng.uniform(1000, 3000)
        t += int(rng.integers(60, 121))
    q[s > 0] = 0.0
    data = SiteData.from_windows("A", [{"scenario": "b", "period": "p",
                                        "weight": 365 * 18.0, "dt_s": 1.0,
                                        "surplus_kw": s, "demand_kw": q}])
    t = tech(charge_efficiency=0.95, discharge_efficiency=0.95, soc_min=0.1, soc_max=0.95,
             max_c_rate_per_h=20.0)
    e = econ([t], {"t": 60.0}, {"t": 25.0}, price=0.15, export=0.08, a_inv=12.0,
             eta_inv=0.97)
    ours = SiteProgram(data, (t,), False).solve(e, True, True)
    fun, x, cols = linprog_optimum(data, [t], e)
    assert ours.objective_keur * 1e3 == pytest.approx(fun, rel=RTOL)
    assert ours.energy_kwh[0] == pytest.approx(x[cols["E0"]][0], rel=1e-4)
    assert ours.energy_kwh[0] > max(s) * 20 / 3600      # more than the largest pulse


# --------------------------------------------------------------------------------------
# the screen: no ESS pays, proved by a small relaxation (essize.sizing.screen.screened)


def _screen(data, techs, e, charge=False):
    return screened(data, tuple(techs), charge, e, "CLARABEL", "test")


def test_the_screen_is_exact_at_the_pulses_break_even() -> None:
    """The pulse's margin per kW is linear (module docstring): 1 % above break-even the
    screen proves that nothing pays (with the program's objective at no device), 1 %
    below it cannot, and the program does invest."""
    t = tech()
    a_e = 1.0                                                # EUR/kWh/yr
    e_per_kw = 0.9 * TAU_S / 3600                            # kWh stored per kW
    break_even = W * 0.1 * 0.81 * TAU_S / 3600 - a_e * e_per_kw   # EUR/kW/yr
    above = econ([t], {"t": a_e}, {"t": 1.01 * break_even})
    nothing = _screen(pulse(), [t], above)
    assert nothing is not None
    full = solve(pulse(), [t], above)
    assert full.power_kw[0] == 0.0
    assert nothing.power_kw[0] == 0.0
    assert nothing.energy_kwh[0] == 0.0
    assert nothing.recovered_kwh_per_year == 0.0
    assert nothing.objective_keur == pytest.approx(full.objective_keur, abs=1e-6)
    below = econ([t], {"t": a_e}, {"t": 0.99 * break_even})
    assert _screen(pulse(), [t], below) is None
    assert solve(pulse(), [t], below).power_kw[0] == pytest.approx(S_KW, rel=RTOL)


@pytest.mark.parametrize("seed", range(8))
def test_the_screen_agrees_with_the_program(seed: int) -> None:
    """Random sites and costs around break-even: without a demand charge the screen
    proves "nothing pays" exactly where the program builds nothing (it is exact for
    small sizes); with one, wherever it proves it the program builds nothing, at the
    objective it gives (the demand charge on the metered peak)."""
    rng = np.random.default_rng(100 + seed)
    techs = [tech(name="sc", charge_efficiency=0.95, discharge_efficiency=0.95,
                  soc_min=0.25, max_c_rate_per_h=500.0),
             tech(name="li", charge_efficiency=0.92, discharge_efficiency=0.92, soc_min=0.1,
                  soc_max=0.9, max_c_rate_per_h=2.0)][: 1 + seed % 2]
    data = random_site(rng)
    outcomes = set()
    for scale in (1.0, 30.0, 100.0, 300.0, 1000.0, 3000.0):
        e = econ(techs, a_e={"sc": scale * 60.0, "li": scale * 6.0},
                 a_p={"sc": scale * 2.0, "li": scale * 2.0},
                 wear={"sc": 0.001, "li": 0.02}, price=0.12)
        for charge in (0.0, 40.0):
            e = dataclasses.replace(e, demand_charge=charge)
            program = SiteProgram(data, tuple(techs), charge > 0, devices=(True, False))
            full = program.solve(e, True, False)
            builds = full.energy_kwh.sum() > 0 or full.power_kw.sum() > 0
            nothing = _screen(data, techs, e, charge > 0)
            if nothing is not None:
                assert not builds, (scale, charge, full.energy_kwh, full.power_kw)
                # the interior-point optimum of "nothing" is a few 1e-9 kEUR off zero
                assert nothing.objective_keur == pytest.approx(full.objective_keur,
                                                               rel=RTOL, abs=1e-6)
            elif charge == 0.0:
                assert builds, (scale, full.objective_keur)
            outcomes.add((charge, nothing is not None))
    # both verdicts occur without the demand charge, and the screen proves "nothing pays"
    # with it too, so no case is vacuous
    assert {(0.0, True), (0.0, False), (40.0, True)} <= outcomes


def test_a_screened_site_builds_no_program(monkeypatch) -> None:
    """solve_cached: where the screen proves nothing pays, no program is built (that is
    the time it saves), and the solution is the screen's; where it cannot, the program
    is built and solved."""
    from essize.sizing.program_cache import ProgramCache, solve_cached

    t = tech()
    key = ("screen-test", None)
    dear = econ([t], {"t": 1.0}, {"t": 1e6})
    cache = ProgramCache()
    sol, build_s = solve_cached(pulse(), key, "ess", ("A",), (t,), False, dear,
                                True, False, "CLARABEL", "test", cache=cache)
    assert sol.power_kw[0] == 0.0
    assert build_s == 0.0
    assert not cache.compiled
    cheap = econ([t], {"t": 1.0}, {"t": 1.0})
    sol, _ = solve_cached(pulse(), key, "ess", ("A",), (t,), False, cheap,
                          True, False, "CLARABEL", "test", cache=cache)
    assert sol.power_kw[0] == pytest.approx(S_KW, rel=RTOL)
    assert len(cache.compiled) == 1


def test_a_sweep_over_prices_re_solves_the_compiled_programs(monkeypatch) -> None:
    """Only the economics changed: the network is not simulated again and each site's
    compiled program is re-solved with new parameter values, with the same optimum as a
    program built afresh. (Each process keeps its own programs: in one process here.)"""
    import essize.sizing as sizing

    monkeypatch.setenv("ESSIZE_WORKERS", "1")
    study = small_line(0.3, -10.0)
    first = sizing.size(study, verify=False)
    programs = dict(sizing.current_programs().compiled)
    assert programs
    dearer = study_with(study, {"sizing.energy_price_eur_per_kwh": 0.25,
                                "sizing.technologies.0.charge_efficiency": 0.9})
    reused = sizing.size(dearer, verify=False)
    assert reused.profiles.runs is first.profiles.runs                # no new simulation
    kept = sizing.current_programs().compiled
    assert all(kept[k] is p for k, p in programs.items())                 # no new build
    sizing.current_programs().clear()
    session.current().profiles.clear()
    fresh = sizing.size(dearer, verify=False)
    a, b = reused.alternatives["ess"].sites["B"], fresh.alternatives["ess"].sites["B"]
    assert a.objective_keur == pytest.approx(b.objective_keur, rel=RTOL)
    assert a.energy_kwh[0] == pytest.approx(b.energy_kwh[0], rel=1e-4)
    assert a.energy_kwh[0] > first.alternatives["ess"].sites["B"].energy_kwh[0]


def test_npv_is_the_net_benefit_over_the_project_life(metro_sizing) -> None:
    """NPV = net annual benefit / CRF(r, project life): 7 %, 20 years on the example."""
    alt = metro_sizing.alternatives[metro_sizing.best]
    assert alt.npv_eur == pytest.approx(alt.net_benefit_eur / crf(0.07, 20.0), rel=1e-12)
    assert metro_sizing.to_dict()["alternatives"]["none"]["npv_eur"] == 0.0


def test_om_is_paid_on_top_of_cycle_wear() -> None:
    """O&M on the energy capital is paid whichever life (calendar or cycles) ends first:
    with wear above the calendar term, the energy part costs wear x discharge + O&M x E."""
    import dataclasses

    t = tech()
    delivered_per_kw = W * 0.81 * TAU_S / 3600
    wear, a_p, om = 0.05, 0.5, 40.0
    e = dataclasses.replace(econ([t], {"t": 1.0}, {"t": a_p}, wear={"t": wear}),
                            om_e={"t": om})
    sol = solve(pulse(), [t], e)
    e_star = 0.9 * S_KW * TAU_S / 3600
    assert sol.energy_kwh[0] == pytest.approx(e_star, rel=RTOL)
    expect = S_KW * (delivered_per_kw * (wear - 0.1) + a_p) + om * e_star
    assert sol.objective_keur * 1e3 == pytest.approx(expect, rel=RTOL)
    assert sol.annualised_cost_eur(e) == pytest.approx(
        wear * S_KW * delivered_per_kw + om * e_star + a_p * S_KW, rel=RTOL)


def test_economics_from_a_sizing_block() -> None:
    from essize.config import validate_study

    d = small_line_data()
    d["sizing"]["technologies"][0].update(om_cost_pct_per_year=2.0)
    d["sizing"].update(discount_rate=0.05, project_life_years=30.0)
    e = Economics.from_sizing(validate_study(d))
    # supercapacitor preset at 1000 EUR/kWh, 30 EUR/kW, 15 years, 1e6 cycles, window 0.75
    assert e.a_e["supercapacitor"] == pytest.approx(1000.0 * crf(0.05, 15.0), rel=1e-12)
    assert e.om_e["supercapacitor"] == pytest.approx(20.0, rel=1e-12)
    assert e.a_p["supercapacitor"] == pytest.approx(30.0 * (crf(0.05, 15.0) + 0.02))
    assert e.wear["supercapacitor"] == pytest.approx(1000.0 / (1e6 * 0.75))
    # the inverter's O&M defaults to 2.5 % of its capital a year (data/README.md)
    assert e.a_inv == pytest.approx(340.0 * (crf(0.05, 25.0) + 0.025))
    assert e.annuity_years == pytest.approx(1.0 / crf(0.05, 30.0))


# --------------------------------------------------------------------------------------
# discounted replacement


def test_discounted_replacement_by_hand() -> None:
    """Li-ion at 300 EUR/kWh, 15-year calendar life, 5,000 cycles of an 80 % window (4,000
    full cycles): 100 kWh discharging 100,000 kWh a year wear out in 4,000 x 100 / 100,000
    = 4 years, paid as 300 x 100 x CRF(7 %, 4) = 30,000 x 0.295228 = 8,856.8 EUR/yr (the
    undiscounted 30,000 / 4 = 7,500 is 15 % low); lightly used, the calendar life rules:
    30,000 x CRF(7 %, 15) = 3,293.8 EUR/yr."""
    from essize.config import validate_study

    d = small_line_data()
    d["sizing"]["technologies"] = [{"preset": "li-ion", "energy_cost_eur_per_kwh": 300.0}]
    e = Economics.from_sizing(study_with(validate_study(d), {}))
    assert e.energy_cost("li-ion", 100.0, 100_000.0) == pytest.approx(
        30_000 * 0.07 / (1 - 1.07**-4), rel=1e-12)
    assert e.energy_cost("li-ion", 100.0, 100_000.0) == pytest.approx(8856.8, abs=0.1)
    assert e.energy_cost("li-ion", 100.0, 1_000.0) == pytest.approx(
        30_000 * 0.07 / (1 - 1.07**-15), rel=1e-12)


@settings(max_examples=200, deadline=None)
@given(life=st.floats(1.0, 40.0), cycles=st.floats(100.0, 1e6), rate=st.floats(0.0, 0.15),
       e_kwh=st.floats(0.1, 1e4), per_year=st.floats(0.0, 20.0))
def test_replacement_planes_hold_the_exact_cost_from_below(life, cycles, rate, e_kwh,
                                                           per_year) -> None:
    """Every plane lies below c E CRF(r, min(L_c, N E / D)), and the highest is within
    0.25 % of it (replaced up to 20 times a year): the program sees the exact cost."""
    from essize.sizing import crf, replacement_planes

    a, b = replacement_planes(1.0, rate, life, cycles)
    d_kwh = per_year * cycles * e_kwh      # per_year replacements a year by cycling
    years = life if d_kwh <= 0 else min(life, cycles * e_kwh / d_kwh)
    exact = e_kwh * crf(rate, years)
    planes = a * e_kwh + b * d_kwh
    assert np.all(planes <= exact * (1 + 1e-9))
    assert planes.max() >= exact * (1 - 2.5e-3)


def test_the_program_with_discounted_planes_equals_linprog() -> None:
    """The planes of a 7 % discount rate in the program and in the independent LP."""
    from essize.sizing import replacement_planes

    rng = np.random.default_rng(3)
    techs = [tech(name="li", charge_efficiency=0.92, discharge_efficiency=0.92, soc_min=0.1,
                  soc_max=0.9, max_c_rate_per_h=2.0, cycle_life=3000.0)]
    e = econ(techs, a_p={"li": 2.0}, price=0.12, export=0.07, a_inv=1.0, eta_inv=0.97)
    e = dataclasses.replace(e, planes={"li": replacement_planes(3.0, 0.07, 10.0, 2400.0)})
    data = random_site(rng)
    ours = SiteProgram(data, tuple(techs), False).solve(e, True, True)
    fun, _x, _cols = linprog_optimum(data, techs, e)
    assert fun < 0
    assert ours.objective_keur * 1e3 == pytest.approx(fun, rel=RTOL)


@pytest.mark.parametrize("mode", ["steady_state", "day"])
def test_profile_windows_are_each_sites_rows_in_time_order(mode: str) -> None:
    """profile_windows (numpy over the profile table) gives per site, in the order of the
    blocks, the rows of each (scenario, period) block sorted by time, a day's periods
    joined without repeated steps: as the plain pandas selection of each block."""
    from essize.config import validate_study
    from essize.profiles import profile_cached
    from essize.sizing import profile_windows

    d = small_line_data(network=True)
    d["timetable"]["mode"] = mode
    prof = profile_cached(validate_study(d))
    got = profile_windows(prof)
    table = prof.profiles
    expected: dict[str, list] = {s: [] for s in prof.sites["site"]}
    for (scenario, run_key), rows in prof.periods.groupby(["scenario", "run"], sort=False):
        mine = table[table["scenario"] == scenario]
        blocks = ([mine[mine["period"] == p] for p in rows["period"]]
                  if prof.runs[run_key].periodic else
                  [mine[mine["period"].isin(rows["period"])].drop_duplicates(["site", "t_s"])])
        for block in blocks:
            for site, part in block.groupby("site", sort=False):
                part = part.sort_values("t_s")
                expected[str(site)].append((part["surplus_kw"].to_numpy(),
                                            part["demand_kw"].to_numpy()))
    assert got.keys() == expected.keys()
    assert sum(len(v) for v in got.values()) > 0
    for site, windows in expected.items():
        assert len(got[site]) == len(windows)
        for w, (s, q) in zip(got[site], windows, strict=True):
            np.testing.assert_array_equal(w["surplus_kw"], s)
            np.testing.assert_array_equal(w["demand_kw"], q)
            assert w["periodic"] is (mode == "steady_state")
