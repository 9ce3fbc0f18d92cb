"""Controller thresholds within [U_0, U_max] (essize.sizing.thresholds): an inverter's
on-voltage and an ESS's charge threshold at least the highest substation no-load voltage
U_0 and every threshold at most the trains' regeneration limit U_max, refused otherwise by
``evaluate``, ``validate`` and ``size`` with the key named; below U_0 only with
``--allow-below-no-load``, and a warning."""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from essize.cli import app
from essize.config import load_study, study_with
from essize.errors import ConfigError
from essize.plans import Plan, check_plan, plan_warnings
from essize.sizing import size
from essize.sizing.thresholds import threshold_problem, threshold_range
from tests.helpers import assert_usage_error, write

EXAMPLE = Path(__file__).resolve().parents[1] / "configs" / "example-metro.yaml"
# the example's substations from their rating plate: U_d0 = 750 V / (1 - 6 %) (data/README.md)
U0_V = 750.0 / 0.94
runner = CliRunner()


@pytest.fixture(scope="module")
def metro():
    return load_study(EXAMPLE)


def test_the_span_is_the_highest_no_load_voltage_to_the_regeneration_limit(metro) -> None:
    u0, top = threshold_range(metro)
    assert u0 == pytest.approx(U0_V, rel=1e-12)      # 797.87 V
    assert top == 900.0                               # supply.regen_max_voltage_v


@pytest.mark.parametrize(("value", "upper_only", "allowed", "refused"), [
    (797.0, False, False, True),      # the 797 V against 797.9 V
    (797.0, False, True, False),      # allowed below U_0
    (750.0, True, False, False),      # a discharge threshold sits below U_0
    (U0_V, False, False, False),      # at U_0 exactly
    (900.0, False, False, False),     # at U_max exactly
    (900.5, False, True, True),       # above U_max, whatever the flag
    (900.5, True, False, True),
])
def test_a_threshold_is_refused_outside_its_span(value, upper_only, allowed, refused) -> None:
    problem = threshold_problem("k", value, (U0_V, 900.0), allowed, upper_only=upper_only)
    assert (problem is not None) is refused
    if refused:
        assert problem.path == "k"
        assert problem.value == value


def test_a_plan_below_the_no_load_voltage_is_refused_naming_its_key(metro) -> None:
    plan = Plan.model_validate({
        "inverters": [{"site": "SS1 Northgate", "power_kw": 500, "on_voltage_v": 797}],
        "ess": [{"site": "Mill Lane", "technology": metro.sizing.technologies[0].name,
                 "energy_kwh": 3, "power_kw": 300, "charge_above_v": 901,
                 "discharge_below_v": 750}]})
    problems = {p.path: p for p in check_plan(metro, plan)}
    assert set(problems) == {"inverters.0.on_voltage_v", "ess.0.charge_above_v"}
    assert "797.9 V" in problems["inverters.0.on_voltage_v"].expected
    assert "900 V" in problems["ess.0.charge_above_v"].expected
    allowed = {p.path for p in check_plan(metro, plan, allow_below_no_load=True)}
    assert allowed == {"ess.0.charge_above_v"}       # U_max holds whatever the flag
    (warning,) = plan_warnings(metro, plan)
    assert warning.startswith("inverters.0.on_voltage_v = 797 V is below")


def test_the_studys_own_thresholds_are_held_too(metro) -> None:
    low = study_with(metro, {"sizing.inverter_on_voltage_v": 790.0})
    problems = check_plan(low, Plan.model_validate({"inverters": [], "ess": []}))
    assert [p.path for p in problems] == ["sizing.inverter_on_voltage_v"]
    with pytest.raises(ConfigError, match=r"sizing\.inverter_on_voltage_v"):
        size(low, verify=False)


def test_evaluate_refuses_and_allows_with_a_warning(tmp_path: Path) -> None:
    plan = write(tmp_path, "inverters:\n"
                 "  - {site: SS1 Northgate, power_kw: 500, on_voltage_v: 797}\n", "plan.yaml")
    assert_usage_error(runner.invoke(app, ["evaluate", str(EXAMPLE), str(plan)]),
                       "inverters.0.on_voltage_v", "797.9 V", "--allow-below-no-load")
    out = runner.invoke(app, ["evaluate", str(EXAMPLE), str(plan), "--json",
                              "--allow-below-no-load"])
    assert out.exit_code == 0, out.output
    assert "warning: inverters.0.on_voltage_v = 797 V is below" in out.stderr


def test_validate_refuses_a_study_threshold_above_the_regeneration_limit() -> None:
    res = runner.invoke(app, ["validate", str(EXAMPLE), "--set",
                              "sizing.ess_discharge_below_v=950"])
    assert_usage_error(res, "sizing.ess_discharge_below_v", "900 V")
