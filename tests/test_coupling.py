"""The network in the sizing loop (essize.sizing.coupling): the linearisation's step values
against hand calculations, and on a small line the consistency of prediction and
simulation, the local optimality of the chosen plan, ``both`` against ``ess`` and
``reversible``, and a reach that nearest-site attribution cannot see."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from essize.config import validate_study
from essize.plans import EssPlan, InverterPlan, Plan, evaluate, plan_of, plan_yaml
from essize.sizing import search
from essize.sizing.probe import (
    ALPHA_RANGE,
    MIN_PROBE_KW,
    probe_study,
    simulate_runs,
    site_scales,
    step_factors,
)
from tests.test_sizing import small_line_data

CONSISTENT_PCT = 5.0      # the bound on predicted against simulated [%]
LOCAL_PCT = 1.0           # no perturbed plan is better by more than this [%]


def test_step_values_by_hand() -> None:
    """Absorption alone: alpha = dD / A; discharge alone: delta = dD / G; both at once:
    the discharge at the mean value, the rest to the absorption; no flow: neutral."""
    d_drawn = np.array([-400.0, 900.0, 350.0, 0.0, -5000.0])
    absorbed = np.array([1000.0, 0.0, 200.0, 0.0, 1000.0])
    discharged = np.array([0.0, 1000.0, 300.0, 0.0, 0.0])
    alpha, delta = step_factors(d_drawn, absorbed, discharged, ac_per_dc=1.02)
    np.testing.assert_allclose(alpha, [-0.4, 0.0, (350.0 - 1.02 * 300.0) / 200.0, 0.0,
                                       ALPHA_RANGE[0]])
    np.testing.assert_allclose(delta, [1.02, 0.9, 1.02, 1.02, 1.02])


def coupled_line_data() -> dict:
    """The sizing tests' small line (a plain dict), with inverters allowed at both
    substations, every alternative and the network in the loop, valued on the nominal net
    benefit alone (tolerance 0), which the local optimality tests perturb (the
    controllers' tolerance band: tests/test_band.py)."""
    d = small_line_data(network=True)
    d["sizing"]["inverter_sites"] = ["S1", "S2"]
    d["sizing"]["inverter"] = {"cost_eur_per_kw": 30.0}   # so that inverters pay here
    d["sizing"]["alternatives"] = ["none", "ess", "reversible", "both"]
    d["sizing"]["threshold_tolerance_v"] = 0.0
    return d


@pytest.fixture(scope="module")
def line():
    """The sizing tests' small line, with inverters allowed at both substations and the
    network in the loop."""
    return validate_study(coupled_line_data())


@pytest.fixture(scope="module")
def sized(line):
    from essize.sizing import size

    return size(line)


@pytest.mark.parametrize("name", ["reversible", "ess", "both"])
def test_prediction_agrees_with_the_network(sized, name: str) -> None:
    """For an alternative that invests, the program's saving and net benefit agree with
    the network simulation of its plan within 5 %, and the verification says so with
    its keys and iterations."""
    per = sized.verification["alternatives"]
    assert name in per, f"the small line invests in {name}"
    v = per[name]
    for key in ("predicted_mwh_per_year", "simulated_mwh_per_year", "difference_pct",
                "predicted_net_benefit_eur_per_year", "simulated_net_benefit_eur_per_year",
                "net_benefit_difference_pct", "iterations"):
        assert key in v, key
    assert v["iterations"] >= 1
    assert abs(v["difference_pct"]) <= CONSISTENT_PCT, v
    assert abs(v["net_benefit_difference_pct"]) <= CONSISTENT_PCT, v


def test_the_chosen_plan_is_predicted_as_built(line, sized, monkeypatch) -> None:
    """The chosen plan's prediction is the last of its log (kind "prediction") and comes
    from a probe with devices only where the plan has them, valued against the network
    bonded at the plan's own ESS sites: its figures are the verification's predicted
    ones, and a probe of the loop's kind (devices at every candidate site) is not used."""
    import dataclasses

    from essize.sizing import coupling

    for name, v in sized.verification["alternatives"].items():
        last = v["iteration_log"][-1]
        assert last["kind"] == "prediction", name
        assert last["predicted_mwh_per_year"] == pytest.approx(
            v["predicted_mwh_per_year"], rel=1e-12)
        assert last["predicted_net_benefit_eur_per_year"] == pytest.approx(
            v["predicted_net_benefit_eur_per_year"], rel=1e-12)
    # the probe of a prediction, recorded: only the plan's devices, each a little larger
    # (the reversible plan among both's candidate sites: no probe ESS at B)
    alt = sized.alternatives["reversible"]
    probes: list = []
    real = coupling.probe_study

    def recording(study, inverters, ess, thresholds=None, energies=None):
        probes.append((dict(inverters), dict(ess)))
        return real(study, inverters, ess, thresholds, energies)

    monkeypatch.setattr(coupling, "probe_study", recording)
    from essize.profiles import profile_cached
    from essize.sizing import controller_thresholds, sizing_sites

    sites, _, _ = sizing_sites(line)
    base = profile_cached(line, sites)
    ev = evaluate(line, plan_of(line, alt), base)
    labels = {"B": (None, "B"), "S1": ("S1", None), "S2": ("S2", None)}  # the line's sites
    assert set(alt.sites) <= set(labels)
    stats = {"iterations": 0, "solve_time_s": 0.0, "problems": 0}
    loop = coupling._Loop(line, "both", labels, base, base, alt.econ, "CLARABEL", stats,
                          [], [])
    centre = coupling.Coupled(dataclasses.replace(
        alt, thresholds=alt.thresholds or controller_thresholds(line)), ev)
    out = loop.predict(centre, coupling.PREDICT_RHO)
    assert out is not centre
    assert len(probes) == 1
    inverters, ess = probes[0]
    have_inv = {s.removesuffix(" (substation)") for s, sol in alt.sites.items()
                if sol.inverter_kw > 0}
    have_ess = {s for s, sol in alt.sites.items() if sol.energy_kwh.sum() > 0}
    assert have_inv == {"S1", "S2"}
    assert set(inverters) == have_inv
    assert set(ess) == have_ess
    for s, sol in alt.sites.items():
        if sol.energy_kwh.sum() > 0:
            assert ess[s] == pytest.approx(sol.power_kw.sum() * (1 + coupling.PREDICT_RHO))


def test_the_sizing_with_its_iterations_is_plain_json(sized) -> None:
    """The iteration log holds figures that were not computed (a threshold trial has no
    prediction): they are null in the JSON, which stays strict (no NaN)."""
    text = json.dumps(sized.to_dict(), allow_nan=False)
    logs = [v["iteration_log"] for v in json.loads(text)["verification"]["alternatives"]
            .values()]
    assert any(it["rho"] == 0.0 and it["predicted_mwh_per_year"] is None
               for log in logs for it in log)          # a threshold trial is in the log


def test_evaluate_of_the_chosen_plan_is_the_verification(line, sized) -> None:
    """``essize evaluate`` of a chosen plan gives the verification's simulated figures."""
    for name, v in sized.verification["alternatives"].items():
        ev = evaluate(line, plan_of(line, sized.alternatives[name]))
        assert ev.recovered_mwh_per_year == pytest.approx(v["simulated_mwh_per_year"],
                                                          rel=1e-9)
        assert ev.net_benefit_eur_per_year == pytest.approx(
            v["simulated_net_benefit_eur_per_year"], rel=1e-9)


def test_a_trial_beside_its_plan_is_valued_as_simulated_afresh(line, sized) -> None:
    """The local search's trials share the steps of the plan they perturb
    (``evaluate(..., near=plan)``): each trial's figures equal its evaluation afresh to
    1e-9, and the evaluation afresh is not taken from one that shared steps."""
    chosen = plan_of(line, sized.alternatives["reversible"])
    assert chosen.inverters
    first = chosen.inverters[0]
    trials = [chosen.model_copy(update={"inverters": [
                  first.model_copy(update={"power_kw": first.power_kw * f}),
                  *chosen.inverters[1:]]}) for f in (0.8, 1.2)]
    trials.append(chosen.model_copy(update={"inverters": [
        i.model_copy(update={"on_voltage_v": i.on_voltage_v + 3.0})
        for i in chosen.inverters]}))
    for trial in trials:
        beside = evaluate(line, trial, near=chosen)
        afresh = evaluate(line, trial)
        for key in ("net_benefit_eur_per_year", "recovered_mwh_per_year",
                    "burnt_reduction_mwh_per_year", "losses_reduction_mwh_per_year"):
            assert getattr(beside, key) == pytest.approx(getattr(afresh, key), rel=1e-9,
                                                         abs=1e-9), key


def test_both_is_never_below_ess_or_reversible(sized) -> None:
    """``both`` contains every plan of ``ess`` and of ``reversible``: in the network its
    net benefit is at least theirs (it starts from the better one and keeps it unless
    it finds better), with no substitution note."""
    per = sized.verification["alternatives"]
    worth = {a: per[a]["simulated_net_benefit_eur_per_year"] if a in per else 0.0
             for a in ("ess", "reversible", "both")}
    assert worth["both"] >= max(worth["ess"], worth["reversible"]) - 1e-6
    assert "better than" not in sized.alternatives["both"].note


def test_no_nearby_plan_is_better(line, sized) -> None:
    """A local search around the chosen reversible plan: each site's inverter 20 % up or
    down, an inverter added at the other substation, the on-voltage moved 5 V up or down
    where that stays in the range the sizing allows. None is better in the network by
    more than 1 %."""
    chosen = plan_of(line, sized.alternatives["reversible"])
    assert chosen.inverters, "the reversible alternative invests on this line"
    best = evaluate(line, chosen).net_benefit_eur_per_year
    on_v = chosen.inverters[0].on_voltage_v
    sites = {i.site: i.power_kw for i in chosen.inverters}
    trials = []
    for site, p in sites.items():
        for f in (0.8, 1.2):
            trials.append(({**sites, site: p * f}, on_v))
    for other in ("S1", "S2"):
        if other not in sites:
            trials.append(({**sites, other: 0.2 * max(sites.values())}, on_v))
    # the on-voltage within the range the sizing allows: above the substations' no-load
    # voltage (below it an inverter returns the rectifiers' own power), below U_max
    u0, top = 790.0, 820.0
    trials += [(sites, v) for v in (on_v + 5.0, on_v - 5.0) if u0 + 1.0 <= v <= top - 1.0]
    for trial, volts in trials:
        plan = Plan(inverters=[InverterPlan(site=s, power_kw=p, on_voltage_v=volts)
                               for s, p in trial.items()])
        value = evaluate(line, plan).net_benefit_eur_per_year
        assert value <= best + LOCAL_PCT / 100 * abs(best) + 1.0, (trial, volts, value, best)


def test_no_nearby_storage_plan_is_better(line, sized) -> None:
    """A local search around the chosen ESS plan: its energy and power together 20 % up or
    down, the energy alone 20 % up or down, the power alone 20 % up or down, the charge
    and discharge thresholds 5 V up or down where they stay in the sizing's range. None
    is better in the network by more than 1 %."""
    chosen = plan_of(line, sized.alternatives["ess"])
    assert len(chosen.ess) == 1, "the ess alternative invests at B on this line"
    best = evaluate(line, chosen).net_benefit_eur_per_year
    e = chosen.ess[0]
    trials = [{"energy_kwh": e.energy_kwh * f, "power_kw": e.power_kw * f}
              for f in (0.8, 1.2)]
    trials += [{"energy_kwh": e.energy_kwh * f} for f in (0.8, 1.2)]
    trials += [{"power_kw": e.power_kw * f} for f in (0.8, 1.2)]
    u0, top = 790.0, 820.0
    for dv in (5.0, -5.0):
        if u0 + 1.0 <= e.charge_above_v + dv <= top - 1.0:
            trials.append({"charge_above_v": e.charge_above_v + dv})
        if e.discharge_below_v + dv <= e.charge_above_v - 1.0:
            trials.append({"discharge_below_v": e.discharge_below_v + dv})
    for change in trials:
        plan = Plan(ess=[EssPlan(**{**e.model_dump(), **change})])
        value = evaluate(line, plan).net_benefit_eur_per_year
        assert value <= best + LOCAL_PCT / 100 * abs(best) + 1.0, (change, value, best)


def test_the_local_search_takes_what_a_trial_gains(line, sized, monkeypatch) -> None:
    """essize.sizing.search by itself: from the chosen ESS plan with its energy and
    power halved, the search's plan earns at least the chosen plan's within 1 %, and more
    than the halved plan by more than the search's tolerance; each round is logged."""
    import dataclasses

    from essize.plans import evaluate as ev_plan
    from essize.sizing.trials import Coupled

    alt = sized.alternatives["ess"]
    chosen = ev_plan(line, plan_of(line, alt)).net_benefit_eur_per_year
    sol = alt.sites["B"]
    halved = dataclasses.replace(alt, sites={**alt.sites, "B": dataclasses.replace(
        sol, energy_kwh=sol.energy_kwh * 0.5, power_kw=sol.power_kw * 0.5)})
    start = Coupled(halved, ev_plan(line, plan_of(line, halved)))
    log: list = []
    simulated: list[str] = []

    def recording_map(fn, jobs, **kw):          # in this process, each plan remembered
        simulated.extend(plan_yaml(plan_of(line, alt)) for _, alt, *_ in jobs)
        return [fn(*job) for job in jobs]

    from essize.sizing import trials

    monkeypatch.setattr(trials, "map_runs", recording_map)   # where the search's trials run
    found, end = search.local_search(line, start, {"B": (None, "B")}, log)
    value = found.evaluation.net_benefit_eur_per_year
    assert value > start.evaluation.net_benefit_eur_per_year + 50.0
    assert value >= chosen - LOCAL_PCT / 100 * abs(chosen)
    assert log
    assert all(it.kind == "search" for it in log)
    assert end.gains == sum(it.accepted for it in log) > 0
    # converged: its step fell below the least, after rounds that gained nothing
    assert end.converged
    assert end.step < search.SEARCH_MIN_STEP
    assert end.rounds == len(log) < search.SEARCH_ROUNDS
    assert not log[-1].accepted
    # no plan simulated twice (a removal comes up again in every round that does not gain)
    assert len(simulated) == len(set(simulated)) == end.trials


def test_a_search_stopped_by_its_cap_says_so(line, sized, monkeypatch) -> None:
    """A search that reaches ``SEARCH_ROUNDS`` while gaining reports that it did not
    converge, and the report's sentence says a better plan may lie near."""
    import dataclasses

    from essize.plans import evaluate as ev_plan
    from essize.sizing.trials import Coupled

    alt = sized.alternatives["ess"]
    sol = alt.sites["B"]
    halved = dataclasses.replace(alt, sites={**alt.sites, "B": dataclasses.replace(
        sol, energy_kwh=sol.energy_kwh * 0.5, power_kw=sol.power_kw * 0.5)})
    start = Coupled(halved, ev_plan(line, plan_of(line, halved)))
    monkeypatch.setattr(search, "SEARCH_ROUNDS", 1)
    found, end = search.local_search(line, start, {"B": (None, "B")}, [])
    assert found is not start                     # its one round gained
    assert (end.rounds, end.gains, end.converged) == (1, 1, False)
    text = search.describe(end.to_dict())
    assert "stopped at its budget (1 round of 1, 0 combined moves) while" in text
    assert "may lie near" in text
    assert "converged" in search.describe({**end.to_dict(), "converged": True})


def test_one_inverter_takes_from_both_sides(line) -> None:
    """Reach: an inverter at S2 (2.5 km) alone takes power from trains braking into B
    (1.2 km, 1.3 km away) as well as into C (at S2): the network carries the surplus to
    it, which nearest-site attribution (B's surplus to B) cannot see."""
    runs = simulate_runs(probe_study(line, {"S2": 5000.0}, {}), cyclic=False)
    near_b = near_c = 0.0
    for run in runs.values():
        taken = np.maximum(-run.result.p_sub_w[:, 1], 0.0)     # S2's inverter intake [W]
        braking = run.result.p_demand_w < 0
        km = np.where(braking, run.km, np.nan)
        at_b = np.any(np.abs(km - 1.2) < 0.5, axis=1)
        at_c = np.any(np.abs(km - 2.5) < 0.5, axis=1)
        near_b += float(taken[at_b & ~at_c].sum())
        near_c += float(taken[at_c & ~at_b].sum())
    assert near_b > 0.0
    assert near_c > 0.0


@settings(max_examples=3, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(energy_cost=st.floats(300.0, 3000.0), power_cost=st.floats(10.0, 100.0),
       inverter_cost=st.floats(15.0, 150.0), price=st.floats(0.05, 0.25))
# found by this test: both's thresholds moved for the tolerance band's worst case had left
# it below the ess plan it started from
@example(energy_cost=300.0, power_cost=10.0, inverter_cost=81.04276387830397, price=0.125)
def test_both_is_never_below_ess_or_reversible_whatever_the_costs(
        energy_cost: float, power_cost: float, inverter_cost: float, price: float) -> None:
    """Over the costs and prices (hypothesis): ``both``, with the network in the loop, is
    worth at least the better of ``ess`` and ``reversible`` in the network, with no
    substitution (its program holds both kinds of device, and it starts from the better
    plan)."""
    from essize.sizing import size

    d = small_line_data(network=True)
    d["sizing"].update(inverter_sites=["S1", "S2"], alternatives=["none", "ess",
                                                                  "reversible", "both"],
                       inverter={"cost_eur_per_kw": inverter_cost},
                       energy_price_eur_per_kwh=price, export_price_eur_per_kwh=price)
    d["sizing"]["technologies"][0].update(energy_cost_eur_per_kwh=energy_cost,
                                          power_cost_eur_per_kw=power_cost)
    result = size(validate_study(d))
    per = result.verification["alternatives"] if result.verification else {}
    worth = {a: per[a]["simulated_net_benefit_eur_per_year"] if a in per else
             result.alternatives[a].net_benefit_eur for a in ("ess", "reversible", "both")}
    assert worth["both"] >= max(worth["ess"], worth["reversible"]) - 1e-6
    assert "better than" not in result.alternatives["both"].note


def test_joint_program_lowers_each_substations_metered_peak_by_hand() -> None:
    """The joint program (essize.sizing.joint) by hand: a 900 s window that repeats, two
    substations drawing 2,000 and 1,000 kW throughout; one site absorbs 500 kW for 100 s
    (from braking that would be burnt: nothing drawn changes) and may discharge 2,000 kW
    for 100 s, of which the probe saw 60 % fall on the first substation's draw and 30 %
    on the second's (the rest is lower losses). Storage free, energy worth nothing, a
    demand charge of 100 EUR/kW/yr: all that is stored, 0.81 x 500 kW x 100 s, is
    discharged, and the 15-min metered peaks fall by 0.6 and 0.3 of it over 900 s:
    27 + 13.5 = 40.5 kW."""
    import dataclasses

    from essize.sizing import SiteData, SiteProgram
    from essize.sizing.joint import meter_window, solve_joint
    from tests.test_sizing import econ, tech

    n = 900
    absorbed, discharged = np.zeros(n), np.zeros(n)
    absorbed[:100], discharged[200:300] = 500e3, 2000e3
    base = np.tile([2000e3, 1000e3], (n, 1))
    probe = base.copy()
    probe[200:300] -= np.array([0.6, 0.3]) * 2000e3
    delta = np.where(discharged > 0, 0.9, 0.0)
    meter = meter_window(base, probe, absorbed, discharged, delta, 1.0, True)
    data = SiteData.from_windows("A", [{
        "scenario": "b", "period": "p", "weight": 1e5, "dt_s": 1.0,
        "surplus_kw": absorbed / 1e3, "demand_kw": discharged / 1e3,
        "absorb_factor": np.zeros(n), "discharge_factor": delta}])
    t = tech()
    e = dataclasses.replace(econ([t], {"t": 1e-3}, price=0.0), demand_charge=100.0)
    [(sols, fall_kw)] = solve_joint([SiteProgram(data, (t,), False)], [meter], 900.0, e,
                                    [(True, False)], [[None]], "CLARABEL", "hand")
    assert fall_kw == pytest.approx(0.9 * 0.81 * 500.0 * 100.0 / 900.0, rel=1e-6)
    assert sols["A"].peak_reduction_kw == 0.0          # the substations carry the peaks
    assert float(sols["A"].discharged_kwh_per_year[0]) == pytest.approx(
        1e5 * 0.81 * 500.0 * 100.0 / 3600.0, rel=1e-6)


@pytest.fixture(scope="module")
def sized_with_demand_charge(line):
    from essize.config import study_with
    from essize.sizing import size

    return size(study_with(line, {"sizing.demand_charge_eur_per_kw_year": 100.0}))


@pytest.mark.parametrize("name", ["ess", "both"])
def test_demand_charge_prediction_agrees_with_the_network(sized, sized_with_demand_charge,
                                                          name: str) -> None:
    """With a demand charge on the substations' 15-min metered peaks, the joint program's
    prediction of the peaks' fall, the saving and the net benefit agree with the network
    within 5 %; the charge makes the storage worth more (larger, and discharging more)."""
    v = sized_with_demand_charge.verification["alternatives"][name]
    assert v["metered_peak_reduction_kw"] > 0.0
    assert v["predicted_peak_reduction_kw"] == pytest.approx(
        v["metered_peak_reduction_kw"], rel=CONSISTENT_PCT / 100)
    assert abs(v["difference_pct"]) <= CONSISTENT_PCT, v
    assert abs(v["net_benefit_difference_pct"]) <= CONSISTENT_PCT, v
    with_charge = sized_with_demand_charge.alternatives[name].sites["B"]
    without = sized.alternatives[name].sites["B"]
    assert float(with_charge.energy_kwh.sum()) > float(without.energy_kwh.sum())


def test_an_inverter_in_the_loop_takes_what_its_controller_takes() -> None:
    """An inverter takes all it is offered up to its rating, even where that is worth less
    than nothing (here every kWh: taken from powering trains, alpha = -1, exported at
    half the price). Offered 100, 300 and 500 kW in a trust region of 200-400 kW, the
    program's intake is floored at the secant of min(a, P): all of 100 kW, P of 500 kW,
    and 0.5 P + 100 kW of 300 kW. The cheapest rating, 200 kW, then takes 100 + 200 +
    200 kW (without the floor it would take nothing)."""
    from essize.sizing import Bounds, SiteData, SiteProgram
    from tests.test_sizing import econ, tech

    a = np.array([100.0, 300.0, 500.0])
    data = SiteData.from_windows("S1", [{
        "scenario": "b", "period": "p", "weight": 3600.0, "dt_s": 1.0, "surplus_kw": a,
        "demand_kw": np.zeros(3), "absorb_factor": np.full(3, -1.0),
        "discharge_factor": np.ones(3)}], storage=False)
    t = tech()
    e = econ([t], price=0.1, export=0.05)
    zero = np.zeros(1)
    sol = SiteProgram(data, (t,), False).solve(
        e, False, True, bounds=Bounds(zero, zero, zero, zero, 200.0, 400.0))
    assert sol.inverter_kw == pytest.approx(200.0, rel=1e-6)
    assert sol.taken_kwh_per_year == pytest.approx(100.0 + 200.0 + 200.0, rel=1e-6)


def test_each_site_steps_by_its_own_device() -> None:
    """The trust region's power step per site (hand values): a 31.2 kW ESS steps by the
    floor of 200 kW, not by the 650 kW inverter elsewhere; the inverter by its own 650 kW;
    a site without a device by the plan's largest device."""
    from types import SimpleNamespace

    def sol(p_kw: float, inv_kw: float) -> SimpleNamespace:
        return SimpleNamespace(power_kw=np.array([p_kw]), inverter_kw=inv_kw)

    sites = {"A": sol(31.2, 0.0), "B": sol(0.0, 650.0), "C": sol(0.0, 0.0)}
    scales = site_scales(sites, ["A", "B", "C", "D"])
    assert scales == {"A": MIN_PROBE_KW, "B": 650.0, "C": 650.0, "D": 650.0}
    assert site_scales({}, ["A"]) == {"A": MIN_PROBE_KW}


def test_alternatives_outside_the_loop_solved_beside_it_are_the_nearest_site_ones(
        line, sized) -> None:
    """With only ``reversible`` in the loop, the ``ess`` and ``both`` programs are solved
    on the pool while the loop runs (essize.workers.submit_runs): their sizes are those of
    a sizing with nothing in the loop, the loop's plan is the one it gives beside the
    other loops, and the progress names the stage."""
    from essize.config import study_with
    from essize.progress import Recorder
    from essize.sizing import size

    rec = Recorder()
    beside = size(study_with(line, {"sizing.network_in_loop": ["reversible"]}),
                  verify=False, progress=rec)
    near = size(study_with(line, {"sizing.network_in_loop": []}), verify=False)
    # the same programs; equal to the solver's round-off (in one fresh-clone run 2e-14
    # apart, likely a program built for an earlier test re-solved from its compiled form)
    for alt in ("ess", "both"):
        assert beside.alternatives[alt].sites.keys() == near.alternatives[alt].sites.keys()
        for site, sol in near.alternatives[alt].sites.items():
            other = beside.alternatives[alt].sites[site]
            np.testing.assert_allclose(other.energy_kwh, sol.energy_kwh, rtol=1e-9)
            np.testing.assert_allclose(other.power_kw, sol.power_kw, rtol=1e-9)
            assert other.inverter_kw == pytest.approx(sol.inverter_kw, rel=1e-9)
    assert any(s.energy_kwh.sum() > 0 for s in near.alternatives["ess"].sites.values())
    ours, loop = beside.alternatives["reversible"], sized.alternatives["reversible"]
    assert {s: o.inverter_kw for s, o in ours.sites.items()} == pytest.approx(
        {s: o.inverter_kw for s, o in loop.sites.items()}, rel=1e-9)
    assert rec.stages[rec.stages.index("sizing: the sites' programs") + 1] \
        == "reversible: network-consistent sizing, iterations"
    assert "sizing: the sites' programs of ess, both (solved beside the loop)" in rec.stages
    assert list(beside.alternatives) == ["none", "ess", "reversible", "both"]


def test_a_loaded_inverter_program_equals_one_built_for_its_data() -> None:
    """The coupling loop's inverter programs are built once per site and capacity, and
    each probe's data loaded into them (essize.sizing.program_cache.ProgramCache.loaded):
    solved for a second data set (fewer surplus steps than the first, in the same capacity), the
    loaded program gives the sizes and flows of a program built for those data; data
    beyond its capacity are refused."""
    from essize.sizing import Bounds, ProgramCache, SiteData, SiteProgram
    from tests.test_sizing import econ, tech

    rng = np.random.default_rng(5)

    def site(n_on: int) -> SiteData:
        a = np.zeros(60)
        a[rng.choice(60, n_on, replace=False)] = rng.uniform(100.0, 900.0, n_on)
        return SiteData.from_windows("S1", [{
            "scenario": "b", "period": "p", "weight": 3.6e5, "dt_s": 1.0,
            "surplus_kw": a, "demand_kw": np.zeros(60),
            "absorb_factor": rng.uniform(-0.4, 0.1, 60),
            "discharge_factor": np.ones(60)}], storage=False)

    t = tech()
    e = econ([t], price=0.1, export=0.08, a_inv=120.0, eta_inv=0.97)
    zero = np.zeros(1)
    region = Bounds(zero, zero, zero, zero, 150.0, 700.0)
    cache = ProgramCache()
    first, second = site(30), site(26)
    program = cache.loaded(first, (t,), False)
    assert program.capacity >= 30
    program.solve(e, False, True, bounds=region)
    assert cache.loaded(second, (t,), False) is program        # the same, data loaded
    loaded = program.solve(e, False, True, bounds=region)
    built = SiteProgram(second, (t,), False, devices=(False, True)).solve(
        e, False, True, bounds=region)
    assert 150.0 < built.inverter_kw < 700.0      # inside the region: not a bound's value
    for name in ("inverter_kw", "taken_kwh_per_year", "exported_kwh_per_year",
                 "drawn_fall_kwh_per_year"):
        assert getattr(loaded, name) == pytest.approx(getattr(built, name), rel=1e-6), name
    with pytest.raises(ValueError, match="do not fit"):
        program.load(site(program.capacity + 1))
