"""Plans (essize.plans): what ``essize size --out`` writes to plans/, ``essize evaluate`` of
any plan in the network, and its valuation against hand calculations and the sizing's own
verification."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from essize import session
from essize.cli import app
from essize.config import validate_study
from essize.errors import ConfigError
from essize.plans import EssPlan, InverterPlan, Plan, evaluate, plan_of
from essize.results import metered_peaks_kw
from essize.session import Session
from tests.helpers import assert_usage_error, line_of, write
from tests.helpers_line import problem_at
from tests.test_sizing import small_line_data

RTOL = 1e-9        # the same simulation valued twice: equal up to float rounding
runner = CliRunner()


def cli(*args):
    return runner.invoke(app, [str(a) for a in args])


@pytest.fixture(scope="module")
def small():
    """The sizing tests' small line (ESS at B; S1 and S2 may also get inverters here)."""
    d = small_line_data()
    d["sizing"]["inverter_sites"] = ["S1", "S2"]
    d["sizing"]["alternatives"] = ["none", "ess", "reversible"]
    return validate_study(d)


@pytest.fixture(scope="module")
def sized(small):
    from essize.sizing import size

    return size(small)


def test_evaluate_of_the_chosen_plan_equals_the_verification(small, sized) -> None:
    """``evaluate`` of the plan ``size`` chose gives the verification's figures."""
    v = sized.verification
    assert v["alternative"] in ("ess", "reversible")
    ev = evaluate(small, plan_of(small, sized.alternatives[v["alternative"]]))
    assert ev.recovered_mwh_per_year == pytest.approx(v["simulated_mwh_per_year"], rel=RTOL)
    assert ev.net_benefit_eur_per_year == pytest.approx(
        v["simulated_net_benefit_eur_per_year"], rel=RTOL)
    assert ev.burnt_reduction_mwh_per_year == pytest.approx(
        v["burnt_reduction_mwh_per_year"], rel=RTOL)
    assert v["predicted_net_benefit_eur_per_year"] == pytest.approx(
        sized.alternatives[v["alternative"]].net_benefit_eur, rel=RTOL)


def test_an_empty_plan_changes_nothing(small) -> None:
    ev = evaluate(small, Plan())
    for key in ("capital_eur", "annual_saving_eur_per_year", "net_benefit_eur_per_year",
                "recovered_mwh_per_year", "burnt_reduction_mwh_per_year"):
        assert getattr(ev, key) == 0.0
    assert ev.payback_years == 0.0


def test_an_inverter_plan_by_hand(small) -> None:
    """The economics of a 300 kW inverter at S1, from the simulated energies: capital =
    cost x kW; annualised = (CRF(7 %, 25 yr) + O&M 2.5 %) x capital; saving = price x
    (fall in energy drawn) + export price x returned; NPV = net x 1 / CRF(7 %, 20 yr)."""
    from essize.sizing import crf

    ev = evaluate(small, Plan(inverters=[InverterPlan(site="S1", power_kw=300.0)]))
    assert ev.capital_eur == pytest.approx(340.0 * 300.0, rel=1e-12)
    assert ev.annualised_cost_eur_per_year == pytest.approx(
        340.0 * 300.0 * (crf(0.07, 25) + 0.025), rel=1e-12)
    assert ev.om_eur_per_year == pytest.approx(340.0 * 300.0 * 0.025, rel=1e-12)
    saving = 0.15 * 1e3 * (ev.drawn_reduction_mwh_per_year + ev.returned_mwh_per_year)
    assert ev.annual_saving_eur_per_year == pytest.approx(saving, rel=1e-12)
    assert ev.returned_mwh_per_year > 0                   # it does return energy
    assert ev.recovered_mwh_per_year == pytest.approx(
        ev.drawn_reduction_mwh_per_year + ev.returned_mwh_per_year, rel=1e-12)
    net = ev.annual_saving_eur_per_year - ev.annualised_cost_eur_per_year
    assert ev.net_benefit_eur_per_year == pytest.approx(net, rel=1e-12)
    assert ev.npv_eur == pytest.approx(net / crf(0.07, 20), rel=1e-12)


def test_an_ess_is_worn_by_its_simulated_discharge(small) -> None:
    """Storage's annualised energy cost is the larger of calendar replacement and cycle
    wear of the discharge the simulation shows (the sizing's cost model)."""
    from essize.sizing import Economics

    plan = Plan(ess=[EssPlan(site="B", technology="supercapacitor", energy_kwh=2.0,
                             power_kw=600.0)])
    ev = evaluate(small, plan)
    e = Economics.from_sizing(small)
    dis_kwh = ev.discharged_mwh_per_year["B"] * 1e3
    assert dis_kwh > 0
    t = "supercapacitor"
    expected = (max(e.a_e[t] * 2.0, e.wear[t] * dis_kwh) + e.om_e[t] * 2.0
                + e.a_p[t] * 600.0)
    assert ev.annualised_cost_eur_per_year == pytest.approx(expected, rel=1e-12)
    assert ev.capital_eur == pytest.approx(1000.0 * 2.0 + 30.0 * 600.0, rel=1e-12)


def test_evaluating_ess_plans_in_turn_simulates_only_the_plans(small, monkeypatch) -> None:
    """An ESS plan's evaluation uses three profiles (the network, the network bonded at
    its ESS sites, the plan): all three stay in the profile cache, so that a second plan
    with its ESS at the same sites simulates only itself (two entries evicted in turn,
    and each evaluation simulated the bonded network again)."""

    from essize import profiles

    monkeypatch.setattr(session.current(), "profiles", Session().profiles)
    simulated: list = []
    real = profiles.profile

    def counting(study, *args, **kwargs):
        simulated.append(study)
        return real(study, *args, **kwargs)

    monkeypatch.setattr(profiles, "profile", counting)

    def plan(kw: float) -> Plan:
        return Plan(ess=[EssPlan(site="B", technology="supercapacitor", energy_kwh=2.0,
                                 power_kw=kw)])

    first = evaluate(small, plan(600.0))
    assert len(simulated) == 3          # the network, bonded at B, with the plan
    second = evaluate(small, plan(500.0))
    assert len(simulated) == 4          # only the new plan
    assert evaluate(small, plan(600.0)).net_benefit_eur_per_year == \
        first.net_benefit_eur_per_year
    assert len(simulated) == 4          # the first plan again: all from the cache
    assert second.net_benefit_eur_per_year != first.net_benefit_eur_per_year


def test_metered_peaks_by_hand() -> None:
    """A substation drawing 1 MW for 5 min and 4 MW for 5 min of a 30 min window, nothing
    else: its 15-min metered peak is (5 x 4 + 5 x 1) / 15 = 1.667 MW; over 5 min, 4 MW."""
    from types import SimpleNamespace

    p = np.zeros((1800, 1))
    p[:300] = 1e6
    p[300:600] = 4e6
    run = SimpleNamespace(result=SimpleNamespace(p_sub_ac_w=p), dt_s=1.0, periodic=False)
    prof = SimpleNamespace(runs={"day": run})
    assert metered_peaks_kw(prof, 900.0)[0] == pytest.approx(25e3 / 15, rel=1e-12)
    assert metered_peaks_kw(prof, 300.0)[0] == pytest.approx(4e3, rel=1e-12)
    # a steady-state window repeats: the interval wraps around its end
    run.periodic = True
    p[:] = 0.0
    p[-300:] = 3e6
    p[:300] = 3e6
    assert metered_peaks_kw(prof, 600.0)[0] == pytest.approx(3e3, rel=1e-12)


def test_size_out_writes_plans_that_evaluate_back(tmp_path) -> None:
    d = small_line_data()
    path = write(tmp_path, yaml.safe_dump(d, sort_keys=False))
    out = tmp_path / "out"
    res = cli("size", path, "--json", "--out", out)
    assert res.exit_code == 0, res.output
    sizing = json.loads(res.stdout)
    assert (out / "plans" / "ess.yaml").is_file()
    assert not (out / "plans" / "none.yaml").exists()       # invests nothing
    res = cli("evaluate", path, out / "plans" / "ess.yaml", "--json", "--out",
              tmp_path / "ev")
    assert res.exit_code == 0, res.output
    ev = json.loads(res.stdout)
    v = sizing["verification"]
    assert ev["recovered_mwh_per_year"] == pytest.approx(v["simulated_mwh_per_year"], rel=RTOL)
    assert ev["net_benefit_eur_per_year"] == pytest.approx(
        v["simulated_net_benefit_eur_per_year"], rel=RTOL)
    assert sorted(p.name for p in (tmp_path / "ev").iterdir()) == [
        "evaluation.csv", "evaluation.json", "plan.yaml"]


BAD_PLAN = """\
inverters:
  - {site: S3, power_kw: 500}
ess:
  - site: B
    technology: flywheel
    energy_kwh: 2
    power_kw: 500
    charge_above_v: 700
    discharge_below_v: 750
"""


def test_a_bad_plan_is_rejected_at_its_key_and_line(tmp_path) -> None:
    study = write(tmp_path, yaml.safe_dump(small_line_data(), sort_keys=False))
    plan = write(tmp_path, BAD_PLAN, "plan.yaml")
    res = cli("evaluate", study, plan)
    assert_usage_error(res, "invalid plan", "inverters.0.site", "'S3'", "S1, S2",
                       f"line {line_of(BAD_PLAN, 'site: S3')}", "ess.0.technology",
                       "flywheel", "supercapacitor", "ess.0.discharge_below_v",
                       "below charge_above_v = 700")
    for text, parts in (("inverters: [{site: S1, power_kw: -5, foo: 1}]\n",
                         ["inverters.0.power_kw", "> 0", "inverters.0.foo", "unknown key"]),
                        ("- just a list\n", ["the plan must be a YAML mapping"])):
        res = cli("evaluate", study, write(tmp_path, text, "plan2.yaml"))
        assert_usage_error(res, *parts)


def test_check_plan_names_the_duplicate_inverter(small) -> None:
    from essize.plans import validate_plan

    with pytest.raises(ConfigError) as info:
        validate_plan({"inverters": [{"site": "S1", "power_kw": 100},
                                     {"site": "S1", "power_kw": 200}]}, small)
    assert "one inverter each" in problem_at(info.value, "inverters.1.site").expected
