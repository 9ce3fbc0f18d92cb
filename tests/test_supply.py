"""Supply fidelity (essize.network, essize.profiles): the example's supply against EN 50163,
N-1 outages, cross bonds, energy at the AC meter, the braking chopper's limit, and the
reference paper's single train on its Section IV circuit.

Hand calculations use the circuit of essize.network's module docstring: each track one loop
conductor of r Ohm/m, both tracks bonded at every bonded node (substation, ESS, cross bond);
a substation U_0 behind R_s with a diode, of which R_loss dissipates; a train a
constant-power load, or a source of |P| / V whose chopper burns the rest above U_max, never
more than the train regenerates.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from essize.cli import app
from essize.config import load_study, study_with, validate_study
from essize.errors import ConfigError
from essize.network import (
    KINK_V,
    NetworkModel,
    NetworkResult,
    chopper_voltage,
    rated_source,
    solve,
)
from essize.profiles import ProfileResult, profile
from essize.stage_checks import supply_warnings
from essize.timetable import run_fleet
from tests.helpers import PAPER, assert_usage_error, write
from tests.helpers_line import EXAMPLE, problem_at
from tests.helpers_network import R_TRACK_OHM_PER_M, conductance, two_substations

RTOL_SOLVE = 1e-9       # the solver's 1e-6 V tolerance, relative at 400-900 V
RTOL_BALANCE = 1e-9     # both energy balances' residuals on studies and hand cases
# On random networks a capped converter (an inverter at its rating) converges linearly (its
# slope in the iteration is a secant) and a step stops once its update is below the solver's
# 1e-6 V: its node's current balances to about 1e-6 V x the node's conductance, which left
# at most 2.8e-9 of the largest flow over 1,500 random networks (the bundled studies close
# to ~1e-12).
RTOL_RANDOM_BALANCE = 1e-8
RTOL_SUM = 1e-9         # identities after sums of MW-sized terms
EN50163_UMIN1_750_V = 500.0   # EN 50163 Table 1, 750 V systems
CURTAILED_AIM_PCT = 0.1       # the supply aim: curtailed traction below 0.1 % of traction

runner = CliRunner()


def cli(*args):
    return runner.invoke(app, [str(a) for a in args])


# --------------------------------------------------------------------------------------
# the example's supply: a test of the data


@pytest.fixture(scope="module")
def example() -> ProfileResult:
    return profile(load_study(EXAMPLE))


def _outages(prof: ProfileResult) -> dict[str, list[str]]:
    return {r.scenario: [o["substation"] for o in r.out_of_service]
            for r in prof.scenarios.itertuples()}


def test_example_normal_service_meets_en50163(example: ProfileResult) -> None:
    """In normal service (every substation in) the lowest train voltage stays at or above
    EN 50163 U_min1 = 500 V in every period and scenario, and curtailed traction is below
    0.1 % of traction energy: a later change cannot silently weaken the supply."""
    out = _outages(example)
    normal = example.periods[example.periods["scenario"].map(lambda s: not out[s])]
    assert len(normal) >= 10                                 # weekday and weekend, 5 each
    assert (normal["min_train_voltage_v"] >= EN50163_UMIN1_750_V).all(), \
        normal[["scenario", "period", "min_train_voltage_v"]]
    assert (normal["curtailed_pct"] < CURTAILED_AIM_PCT).all()
    # every period's train voltage stays below the regeneration limit's chopper droop too
    assert (normal["max_train_voltage_v"] <= 900.0 + 1.0).all()


def test_example_has_an_outage_scenario_that_lowers_the_voltage(example: ProfileResult
                                                                 ) -> None:
    """The N-1 scenario (SS5 Station Park out, its busbar still bonding the tracks) gives a
    lower minimum train voltage than the same weekday with every substation in, in every
    period; the substation out passes no current and is still a node."""
    out = _outages(example)
    assert out["SS5 outage"] == ["SS5 Station Park"]
    per = example.periods.set_index(["scenario", "period"])
    for period in example.periods["period"].unique():
        assert (per.loc[("SS5 outage", period), "min_train_voltage_v"]
                < per.loc[("weekday", period), "min_train_voltage_v"])
    run = example.runs["SS5 outage/am-peak"]
    k = run.model.names.index("SS5 Station Park")
    assert not run.model.in_service[k]
    assert run.model.bonded[k]
    np.testing.assert_array_equal(run.result.i_sub_a[:, k], 0.0)
    assert np.isfinite(run.result.v_sub_v[:, k]).all()


def test_both_energy_balances_close_on_the_example(example: ProfileResult) -> None:
    eb = example.energy_balance()
    assert abs(eb["residual_relative"]) <= RTOL_BALANCE
    assert abs(eb["residual_ac_relative"]) <= RTOL_BALANCE
    for name in example.scenarios["scenario"]:
        sb = example.scenario_balance(name)
        assert abs(sb["residual_relative"]) <= RTOL_BALANCE
        assert abs(sb["residual_ac_relative"]) <= RTOL_BALANCE
    # the AC side draws the DC side plus the substations' own losses (all forward here)
    assert eb["substation_losses_kwh"] > 0
    assert eb["substations_ac_kwh"] == pytest.approx(
        eb["substations_kwh"] + eb["substation_losses_kwh"], rel=RTOL_SUM)


def test_example_rectifiers_stay_within_duty_class_vi(example: ProfileResult) -> None:
    """IEC 60146-1-1 class VI: 300 % for one minute. No substation exceeds it over any
    minute, even in the outage (data/README.md, rating of the example's groups)."""
    assert (example.periods["max_substation_1min_load_pct"] < 300.0).all()


def test_profile_json_and_csv_carry_the_ac_energies(example: ProfileResult, tmp_path
                                                    ) -> None:
    from essize.report.terminal import write_profile_outputs

    d = example.to_dict()
    for key in ("substations_ac_kwh", "substation_losses_kwh", "returned_ac_kwh",
                "residual_ac_relative"):
        assert key in d["energy_balance"]
        assert key in d["scenarios"]["weekday"]["energy_balance"]
    assert d["scenarios"]["SS5 outage"]["out_of_service"] == [
        {"substation": "SS5 Station Park", "tracks_bonded": True}]
    json.dumps(d, allow_nan=False)
    written = write_profile_outputs(example, tmp_path / "out")
    import pandas as pd

    periods = pd.read_csv(tmp_path / "out" / "periods.csv")
    for col in ("substations_ac_kwh_per_h", "substation_losses_kwh_per_h",
                "returned_ac_kwh_per_h", "curtailed_pct", "max_substation_1min_load_pct"):
        assert col in periods.columns
    assert any(p.name.startswith("network_") for p in written)
    balance = pd.read_csv(tmp_path / "out" / "energy_balance.csv")
    both = balance[balance["term"].isin(["residual_relative", "residual_ac_relative"])]
    assert len(both) == 2 * (1 + len(example.scenarios))
    assert (both["kwh_per_day"].abs() <= RTOL_BALANCE).all()


# --------------------------------------------------------------------------------------
# sources from a rating plate


def test_rated_source_by_hand() -> None:
    """3 MW at 750 V, 6 % regulation, 98.5 %, 2 groups: I_dN = 4 kA, U_d0 = 750 / 0.94
    = 797.87 V, R_s = 47.87 V / 4 kA / 2 = 5.98 mOhm, R_loss = 45.69 kW / 16e6 A^2 / 2."""
    from essize.config import RectifierRating

    u0, r, r_loss = rated_source(RectifierRating(
        groups=2, group_rating_kw=3000, rated_voltage_v=750, regulation_pct=6.0,
        efficiency_pct=98.5))
    assert u0 == pytest.approx(797.8723404, rel=1e-9)
    assert r == pytest.approx((797.8723404 - 750.0) / 4000.0 / 2, rel=1e-8)
    assert r_loss == pytest.approx(3e6 * (1 / 0.985 - 1) / 4000.0**2 / 2, rel=1e-12)
    # at rated current the regulation is the drop: U_d0 - R_group I_dN = U_dN
    assert u0 - 2 * r * 4000.0 == pytest.approx(750.0, rel=1e-12)


def _one_sub_study(**sub) -> dict:
    from tests.helpers_line import three_station_data

    data = three_station_data()
    data["supply"] = {"regen_max_voltage_v": 900, "full_power_min_voltage_v": 500,
                      "conductors": {"positive_ohm_per_km": 0.013, "return_ohm_per_km": 0.015},
                      "substations": [{"name": "S1", "km": 0.5, **sub},
                                      {"name": "S2", "km": 2.0, "no_load_voltage_v": 800,
                                       "source_resistance_ohm": 0.01}]}
    return data


RATING = {"group_rating_kw": 3000, "rated_voltage_v": 750, "regulation_pct": 6.0}


@pytest.mark.parametrize(("sub", "phrase"), [
    ({"rectifier_rating": {**RATING, "efficiency_pct": 90.0}}, "implies load losses"),
    ({"rectifier_rating": RATING, "rating_kw": 5000}, "not both"),
    ({"rectifier_rating": RATING, "no_load_voltage_v": 800, "source_resistance_ohm": 0.01},
     "not both"),
    ({"no_load_voltage_v": 800, "source_resistance_ohm": 0.01, "loss_resistance_ohm": 0.02},
     "must not exceed"),
    ({"rectifier_rating": {**RATING, "duty_class": "IX"}}, "'I'"),
])
def test_bad_substation_sources_are_rejected(sub: dict, phrase: str) -> None:
    with pytest.raises(ConfigError) as info:
        validate_study(_one_sub_study(**sub))
    text = str(info.value)
    assert "supply.substations.0" in text
    assert phrase in text


# --------------------------------------------------------------------------------------
# energy at the AC meter, by hand


def test_ac_energy_of_one_train_by_hand() -> None:
    """1 MW mid-way between two substations (750 V behind 30 mOhm, 10 mOhm of which
    dissipates): each substation supplies I / 2; its AC side draws V_s I_s + I_s^2 R_loss
    = U_0 I_s - (R_s - R_loss) I_s^2; the losses are I_s^2 R_loss."""
    model = two_substations(r_loss_ohm=np.array([0.01, 0.01]))
    res = solve(model, np.array([[1.0]]), np.array([[0]]), np.array([[1e6]]))
    v = (750.0 + math.sqrt(750.0**2 - 4 * 0.03 * 1e6)) / 2       # R_th = 0.03 Ohm
    i_s = 1e6 / v / 2
    np.testing.assert_allclose(res.i_sub_a[0], i_s, rtol=RTOL_SOLVE)
    np.testing.assert_allclose(res.p_sub_ac_w[0], 750.0 * i_s - 0.02 * i_s**2,
                               rtol=RTOL_SOLVE)
    eb = res.energy_balance(3600.0)                             # one hour: kWh = kW
    assert eb["substation_losses_kwh"] == pytest.approx(2 * 0.01 * i_s**2 / 1e3,
                                                        rel=RTOL_SOLVE)
    assert abs(eb["residual_ac_relative"]) <= RTOL_BALANCE
    assert abs(eb["residual_relative"]) <= RTOL_BALANCE


def test_inverters_return_their_dc_power_times_their_efficiency() -> None:
    """A braking train drives both inverters (on above 800 V, 500 kW, 95 %): the AC side
    gets 95 % of their reverse DC power back, and the inverters' 5 % are substation
    losses; both balances close."""
    model = two_substations(inv_on_v=np.array([800.0, 800.0]),
                            inv_max_w=np.array([0.5e6, 0.5e6]),
                            inv_droop_ohm=np.array([0.01, 0.01]),
                            inv_eta=np.array([0.95, 0.95]))
    res = solve(model, np.array([[0.7]]), np.array([[0]]), np.array([[-2e6]]))
    assert np.all(res.p_sub_w < 0)
    np.testing.assert_allclose(res.p_sub_ac_w, 0.95 * res.p_sub_w, rtol=RTOL_SOLVE)
    eb = res.energy_balance(1.0)
    assert eb["returned_ac_kwh"] == pytest.approx(-0.95 * res.p_sub_w.sum() / 3.6e6,
                                                  rel=RTOL_SOLVE)
    assert eb["substation_losses_kwh"] == pytest.approx(-0.05 * res.p_sub_w.sum() / 3.6e6,
                                                        rel=RTOL_SOLVE)
    assert abs(eb["residual_ac_relative"]) <= RTOL_BALANCE


# --------------------------------------------------------------------------------------
# cross bonds and outages, against independent linear nodal solves


def _thevenin_v(g: np.ndarray, sources: dict[int, float], train: int, u0: float,
                p_w: float) -> tuple[float, np.ndarray]:
    """The train's voltage and every node voltage of a circuit with equal sources U_0
    behind R (node -> R), the conductor matrix ``g`` and one constant-power load P at node
    ``train``: V = (U_0 + sqrt(U_0^2 - 4 R_th P)) / 2 with R_th the passive circuit's
    driving-point impedance (sources shorted)."""
    y = g.copy()
    for node, r in sources.items():
        y[node, node] += 1.0 / r
    z = np.linalg.inv(y)
    r_th = z[train, train]
    v = (u0 + math.sqrt(u0**2 - 4 * r_th * p_w)) / 2
    return v, u0 - z[:, train] * p_w / v


@pytest.mark.parametrize(("bond_km", "train_km", "track"), [
    (1.2, 0.7, 0), (1.0, 1.4, 1), (0.3, 1.8, 0)])
def test_a_cross_bond_by_hand(bond_km: float, train_km: float, track: int) -> None:
    """A cross bond parallels both tracks at its chainage: the train's voltage is that of
    the circuit A, B, bond, train assembled section by section (helpers_network), and
    higher than without the bond."""
    plain = two_substations()
    bonded = dataclasses.replace(plain, cross_bond_x_m=np.array([bond_km * 1e3]))
    g = conductance(bonded.bond_x_m, np.array([train_km * 1e3]), np.array([track]),
                    R_TRACK_OHM_PER_M)
    v_ref, nodes = _thevenin_v(g, {0: 0.03, 1: 0.03}, 3, 750.0, 2e6)
    res = solve(bonded, np.array([[train_km]]), np.array([[track]]), np.array([[2e6]]))
    assert res.v_train_v[0, 0] == pytest.approx(v_ref, rel=RTOL_SOLVE)
    assert res.v_bond_v[0, 0] == pytest.approx(nodes[2], rel=RTOL_SOLVE)
    without = solve(plain, np.array([[train_km]]), np.array([[track]]), np.array([[2e6]]))
    assert res.v_train_v[0, 0] > without.v_train_v[0, 0]
    assert abs(res.energy_balance(1.0)["residual_relative"]) <= RTOL_BALANCE


def _three_substations(**changes) -> NetworkModel:
    return dataclasses.replace(
        two_substations(), names=("A", "M", "B"), x_m=np.array([0.0, 1500.0, 3000.0]),
        u0_v=np.full(3, 750.0), r_ohm=np.full(3, 0.03), inv_on_v=np.full(3, np.inf),
        inv_max_w=np.zeros(3), inv_droop_ohm=np.ones(3), r_loss_ohm=np.full(3, 0.03),
        inv_eta=np.ones(3), rating_w=np.full(3, np.nan),
        **{"in_service": np.ones(3, dtype=bool), "bonded": np.ones(3, dtype=bool), **changes})


@pytest.mark.parametrize("bonded", [True, False])
def test_a_substation_out_of_service_by_hand(bonded: bool) -> None:
    """Three substations, the middle one out: it passes no current; bonded (its busbar
    parallels the tracks) the train sees the circuit A, M (a junction), B; not bonded, the
    circuit A, B alone, and the middle substation has no voltage."""
    out = _three_substations(in_service=np.array([True, False, True]),
                             bonded=np.array([True, bonded, True]))
    km, track, p = 0.9, 0, 2.5e6
    res = solve(out, np.array([[km]]), np.array([[track]]), np.array([[p]]))
    assert res.i_sub_a[0, 1] == 0.0
    assert res.p_sub_w[0, 1] == 0.0
    assert res.p_sub_ac_w[0, 1] == 0.0
    bond_x = np.array([0.0, 1500.0, 3000.0]) if bonded else np.array([0.0, 3000.0])
    g = conductance(bond_x, np.array([km * 1e3]), np.array([track]), R_TRACK_OHM_PER_M)
    last = len(bond_x) - 1
    v_ref, nodes = _thevenin_v(g, {0: 0.03, last: 0.03}, len(bond_x), 750.0, p)
    assert res.v_train_v[0, 0] == pytest.approx(v_ref, rel=RTOL_SOLVE)
    if bonded:
        assert res.v_sub_v[0, 1] == pytest.approx(nodes[1], rel=RTOL_SOLVE)
    else:
        assert math.isnan(res.v_sub_v[0, 1])
    in_service = solve(_three_substations(), np.array([[km]]), np.array([[track]]),
                       np.array([[p]]))
    assert res.v_train_v[0, 0] < in_service.v_train_v[0, 0]


def test_outage_scenarios_are_validated(tmp_path) -> None:
    study = load_study(EXAMPLE)
    with pytest.raises(ConfigError) as info:
        study_with(study, {"scenarios": [{"name": "x", "days_per_year": 5,
                                          "out_of_service": ["SS5 Statoin Park"]}]})
    p = problem_at(info.value, "scenarios.0.out_of_service.0")
    assert "did you mean 'SS5 Station Park'?" in p.expected
    everything = [s.name for s in study.supply.substations]
    with pytest.raises(ConfigError) as info:
        study_with(study, {"scenarios": [{"name": "x", "days_per_year": 5,
                                          "out_of_service": everything}]})
    assert "at least one substation in service" in problem_at(
        info.value, "scenarios.0.out_of_service").expected
    # the CLI: exit 2, the key path and the file line
    text = EXAMPLE.read_text(encoding="utf-8").replace(
        "out_of_service: [SS5 Station Park]", "out_of_service: [SS55]")
    res = cli("validate", write(tmp_path, text))
    assert_usage_error(res, "scenarios.2.out_of_service.0", "SS55", "line ")


# --------------------------------------------------------------------------------------
# the braking chopper burns at most its own train's regeneration


@st.composite
def _networks(draw) -> tuple[NetworkModel, np.ndarray, np.ndarray, np.ndarray]:
    n_sub = draw(st.integers(2, 4))
    length = draw(st.floats(1000.0, 6000.0))
    x = np.sort(np.concatenate([[0.0, length], draw(st.lists(
        st.floats(100.0, length - 100.0), min_size=n_sub - 2, max_size=n_sub - 2))]))
    u0 = np.array(draw(st.lists(st.floats(600.0, 850.0), min_size=n_sub, max_size=n_sub)))
    r = np.array(draw(st.lists(st.floats(0.005, 0.05), min_size=n_sub, max_size=n_sub)))
    share = np.array(draw(st.lists(st.floats(0.0, 1.0), min_size=n_sub, max_size=n_sub)))
    in_service = np.array(draw(st.lists(st.booleans(), min_size=n_sub, max_size=n_sub)))
    in_service[draw(st.integers(0, n_sub - 1))] = True
    bonded = in_service | np.array(draw(st.lists(st.booleans(), min_size=n_sub,
                                                 max_size=n_sub)))
    reversible = np.array(draw(st.lists(st.booleans(), min_size=n_sub, max_size=n_sub)))
    # U_max anywhere from below the lowest no-load voltage (the paper's case) to well above
    u_max = draw(st.floats(float(u0.min()) - 60.0, float(u0.max()) + 150.0))
    bonds = np.array(draw(st.lists(st.floats(50.0, length - 50.0), max_size=2)))
    model = NetworkModel(
        names=tuple(f"S{k}" for k in range(n_sub)), x_m=x, u0_v=u0, r_ohm=r,
        inv_on_v=np.where(reversible, u0 + 20.0, np.inf),
        inv_max_w=np.where(reversible, 0.4e6, 0.0), inv_droop_ohm=np.full(n_sub, 0.02),
        r_track_ohm_per_m=draw(st.floats(1.5e-5, 5e-5)), u_regen_max_v=u_max,
        u_full_v=500.0, u_zero_v=400.0, r_loss_ohm=share * r,
        inv_eta=np.full(n_sub, 0.96), in_service=in_service, bonded=bonded,
        cross_bond_x_m=bonds)
    n_steps, n_tr = draw(st.integers(1, 6)), draw(st.integers(1, 4))
    km = np.array(draw(st.lists(st.floats(0.0, length / 1e3), min_size=n_steps * n_tr,
                                max_size=n_steps * n_tr))).reshape(n_steps, n_tr)
    track = np.array(draw(st.lists(st.integers(0, 1), min_size=n_steps * n_tr,
                                   max_size=n_steps * n_tr))).reshape(n_steps, n_tr)
    # a train exchanges nothing, or at least 1 kW (auxiliaries alone draw tens of kW):
    # sub-watt powers beside a converter's threshold make the iteration crawl on its
    # rounded corner (a ConvergenceError, not a wrong result; docs/network-model.md)
    power = st.one_of(st.just(0.0), st.floats(1e3, 2.5e6), st.floats(-4e6, -1e3))
    p = np.array(draw(st.lists(power, min_size=n_steps * n_tr,
                               max_size=n_steps * n_tr))).reshape(n_steps, n_tr)
    return model, km, track, p


def _balances_close(eb: dict[str, float]) -> None:
    """Both balances close to RTOL_RANDOM_BALANCE of their largest term, or to 1e-12 kWh
    where every term is round-off (no load, nothing flows)."""
    dc = (eb["substations_kwh"] + eb["ess_discharge_kwh"] - eb["trains_net_kwh"]
          - eb["losses_kwh"] - eb["resistor_kwh"] - eb["ess_charge_kwh"])
    ac = (eb["substations_ac_kwh"] - eb["returned_ac_kwh"] - eb["substations_kwh"]
          - eb["substation_losses_kwh"])
    scale = max(abs(v) for k, v in eb.items() if not k.startswith("residual"))
    assert abs(dc) <= RTOL_RANDOM_BALANCE * scale + 1e-12
    assert abs(ac) <= RTOL_RANDOM_BALANCE * scale + 1e-12


def _burns_at_most_its_own(res: NetworkResult, p: np.ndarray) -> None:
    regen = np.maximum(-p, 0.0)
    assert np.all(res.p_resistor_w >= 0.0)
    assert np.all(res.p_resistor_w <= regen * (1 + RTOL_SUM) + 1e-6)
    # a braking train never draws from the line
    assert np.all(res.p_train_w[p < 0] <= 1e-6)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_networks())
def test_the_chopper_never_burns_more_than_its_train_regenerates(case) -> None:
    """Over random networks (outages, bonds, inverters, U_max below or above U_0) and
    random positions and powers: every braking resistor burns between zero and its own
    train's regenerated power, and both energy balances close."""
    model, km, track, p = case
    res = solve(model, km, track, p)
    _burns_at_most_its_own(res, p)
    _balances_close(res.energy_balance(1.0))


def test_u_max_below_u0_a_lone_braking_train_burns_it_all() -> None:
    """The paper's case: the chopper regulates at 650 V, the substations' no-load voltage
    is 661.7 V. A lone braking train cannot return anything; it burns exactly what it
    regenerates (3 MW, not the 3.4 MW it burnt when its resistor took energy from the
    line), the substations pass nothing and the line floats at the diodes' no-load
    voltage."""
    model = two_substations(u0_v=661.7, rs_ohm=0.00455)
    model = dataclasses.replace(model, u_regen_max_v=650.0, u_full_v=400.0, u_zero_v=320.0)
    res = solve(model, np.array([[0.5]]), np.array([[0]]), np.array([[-3e6]]))
    assert res.p_resistor_w[0, 0] == pytest.approx(3e6, rel=RTOL_SUM)
    assert res.p_train_w[0, 0] == 0.0
    np.testing.assert_array_equal(res.i_sub_a, 0.0)
    assert res.v_train_v[0, 0] == pytest.approx(661.7 + KINK_V, rel=RTOL_SOLVE)


def test_a_floating_line_settles_at_the_chopper_voltage() -> None:
    """U_max above U_0 and one braking train: the chopper holds the line at V*, where
    |P| / V* = G_ch (V* - U_max)."""
    model = two_substations()
    res = solve(model, np.array([[1.3]]), np.array([[1]]), np.array([[-2e6]]))
    assert res.v_train_v[0, 0] == pytest.approx(float(chopper_voltage(900.0, 2e6)),
                                                rel=RTOL_SOLVE)
    assert res.p_resistor_w[0, 0] == pytest.approx(2e6, rel=RTOL_SUM)


def test_regen_limit_below_a_no_load_voltage_is_a_warning(tmp_path) -> None:
    """Accepted, with one warning naming both keys (on stderr; in validate --json)."""
    paper = load_study(PAPER)
    (text,) = supply_warnings(paper)
    assert "supply.regen_max_voltage_v = 650 V" in text
    assert "supply.substations.0 (Substation A: 661.7 V from rectifier)" in text
    assert "supply.substations.1" in text
    assert supply_warnings(load_study(EXAMPLE)) == []
    res = cli("validate", PAPER, "--json")
    assert res.exit_code == 0
    assert json.loads(res.stdout)["warnings"] == [text]
    res = cli("profile", PAPER, "--json")
    assert res.exit_code == 0, res.output
    assert "warning: supply.regen_max_voltage_v" in res.stderr
    assert json.loads(res.stdout)["warnings"] == [text]


# --------------------------------------------------------------------------------------
# the paper's single train on its Section IV circuit


@pytest.fixture(scope="module")
def paper_profile() -> ProfileResult:
    return profile(load_study(PAPER))


def test_paper_circuit_runs_the_single_train(paper_profile: ProfileResult) -> None:
    assert paper_profile.single_run
    assert list(paper_profile.periods["period"]) == ["run"]
    run = paper_profile.runs["run"]
    km = run.km[:, 0]
    assert km[0] == 0.0
    assert km[-1] == pytest.approx(0.66375, abs=1e-3)        # station 2 of 3
    assert np.all(np.diff(km) >= 0)
    eb = paper_profile.energy_balance()
    assert abs(eb["residual_relative"]) <= RTOL_BALANCE
    assert abs(eb["residual_ac_relative"]) <= RTOL_BALANCE
    # what the train regenerates (Table II, physical convention: 13.06 kWh) is all burnt
    assert eb["resistor_kwh"] == pytest.approx(13.06, abs=0.01)


@pytest.mark.parametrize(("t_s", "phase"), [(6.0, "powering"), (35.0, "coasting"),
                                            (40.0, "braking")])
def test_paper_circuit_by_hand(paper_profile: ProfileResult, t_s: float, phase: str
                               ) -> None:
    """The two-substation circuit at three instants, from the fleet's own position and
    power: powering and coasting, the Thevenin quadratic of the circuit A, B, train (both
    tracks bonded at A and B) and each substation's share; braking, nothing reaches the
    substations (V_ref 650 V below their no-load 661.7 V): all burnt on board."""
    run = paper_profile.runs["run"]
    fleet = run_fleet(paper_profile.study)
    k = int(np.searchsorted(run.t_s, t_s))
    x_m, p_w = fleet.km[k, 0] * 1e3, fleet.p_elec_kw[k, 0] * 1e3
    m = run.model
    res = run.result
    if phase == "braking":
        assert p_w < 0
        assert res.p_resistor_w[k, 0] == pytest.approx(-p_w, rel=RTOL_SUM)
        np.testing.assert_array_equal(res.i_sub_a[k], 0.0)
        assert res.v_train_v[k, 0] >= m.u0_v[0]
        return
    g = conductance(m.bond_x_m, np.array([x_m]), np.array([0]), m.r_track_ohm_per_m)
    v_ref, nodes = _thevenin_v(g, {0: m.r_ohm[0], 1: m.r_ohm[1]}, 2, m.u0_v[0], p_w)
    assert v_ref > m.u_full_v                      # full power: constant-power law holds
    # both diodes conduct beyond their rounded corner: the sources are linear (late in
    # coasting; earlier, substation B's small share leaves it within 0.5 V of U_0)
    assert np.all(nodes[:2] < m.u0_v - KINK_V)
    assert res.v_train_v[k, 0] == pytest.approx(v_ref, rel=RTOL_SOLVE)
    np.testing.assert_allclose(res.i_sub_a[k], (m.u0_v - nodes[:2]) / m.r_ohm,
                               rtol=RTOL_SOLVE)
    assert res.p_train_w[k, 0] == pytest.approx(p_w, rel=RTOL_SOLVE)


def test_profile_of_the_paper_case_on_the_command_line() -> None:
    res = cli("profile", PAPER, "--json")
    assert res.exit_code == 0, res.output
    d = json.loads(res.stdout)
    (row,) = d["periods"]
    assert row["period"] == "run"
    assert row["resistor_kwh_per_h"] * row["window_h"] == pytest.approx(13.06, abs=0.01)
    res = cli("profile", PAPER)
    assert "Network over the single run" in res.stdout


def test_paper_reproduction_compares_eq24_with_the_circuit() -> None:
    from essize.paper import reproduce

    rep = reproduce()
    c = rep.circuit.set_index("quantity")
    braking = c.loc["braking: energy at the pantograph"]
    assert braking["eq24"] == pytest.approx(-13.06, abs=0.01)
    assert braking["circuit"] == pytest.approx(0.0, abs=1e-9)
    assert not braking["agrees"]
    assert "paper-notes 11" in braking["note"]
    powering = c.loc["powering: energy at the pantograph"]
    assert not powering["agrees"]
    assert "paper-notes 6" in powering["note"]
    assert "curtailed" in powering["note"]
    assert c.loc["energy burnt in the braking resistor", "circuit"] == pytest.approx(
        13.06, abs=0.01)
    assert "fig06_circuit" in rep.figures
