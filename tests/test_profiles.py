"""Per-site profiles of surplus and demand (essize.profiles) on the example metro and on a
small line: the attribution of each train's burnt and drawn power to its nearest candidate
site, the per-period energies, the JSON form, and how headway and passenger load move the
regenerated and burnt energy.

The model under test (module docstring of essize.profiles): every step, the power a train
burns in its braking resistor goes to the candidate site (stations, then substations)
nearest to it by chainage, a tie to the site listed first, and so does the traction power
it draws; energies per hour are the headway's energy x 3600 / headway in steady state.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from essize.config import Study, load_study, study_with, validate_study
from essize.network import NetworkModel, NetworkRun, solve
from essize.profiles import ProfileResult, attribute, candidate_sites, profile, reattribute
from tests.helpers_line import EXAMPLE, three_station_data

# identities that hold by construction, after sums of up to ~1e5 terms of both signs
RTOL_SUM = 1e-9
# p_resistor_w is a difference of MW-sized numbers; float rounding leaves up to ~1e-9 W at
# trains that burn nothing, so sums over sites are compared with this absolute slack [W]
P_ROUND_W = 1e-6
PERIODS = ["early", "am-peak", "inter-peak", "pm-peak", "evening"]


@pytest.fixture(scope="module")
def study() -> Study:
    """The example metro as one kind of day (its scenarios block removed)."""
    return study_with(load_study(EXAMPLE), {"scenarios": None})


@pytest.fixture(scope="module")
def prof(study: Study) -> ProfileResult:
    return profile(study)


def with_periods(study: Study, change) -> Study:
    """The study with every period's dict passed through ``change(k, period_dict)``."""
    periods = [p.model_dump(exclude_none=True) for p in study.timetable.periods]
    for k, per in enumerate(periods):
        change(k, per)
    return study_with(study, {"timetable.periods": periods})


def period(result: ProfileResult, name: str) -> pd.Series:
    rows = result.periods[result.periods["period"] == name]
    assert len(rows) == 1
    return rows.iloc[0]


# --------------------------------------------------------------------------------------
# candidate sites and the attribution


def test_candidate_sites_are_the_stations_then_the_substations(prof: ProfileResult,
                                                               study: Study) -> None:
    sites = prof.sites
    assert list(sites["kind"]) == ["station"] * 16 + ["substation"] * 8
    assert list(sites["site"][:16]) == [s.name for s in study.line.stations]
    assert list(sites["site"][16:]) == [s.name for s in study.supply.substations]
    np.testing.assert_allclose(sites["km"][16:], [0.6, 3.4, 6.2, 8.9, 11.9, 14.6, 17.6, 20.4])


def test_site_surplus_adds_up_to_what_was_burnt(prof: ProfileResult) -> None:
    """Step by step, the sites' surplus is exactly what the trains burnt (no site gets more
    than was burnt), and the sites' demand is the traction the trains were delivered."""
    for name, run in prof.runs.items():
        res = run.result
        surplus, demand = attribute(run, prof.sites)
        burnt = res.p_resistor_w.sum(axis=1)
        np.testing.assert_allclose(surplus.sum(axis=1), burnt, rtol=RTOL_SUM,
                                   atol=P_ROUND_W, err_msg=name)
        assert np.all(surplus >= 0.0)
        assert np.all(surplus <= burnt[:, None] * (1 + RTOL_SUM) + P_ROUND_W)
        delivered = np.where(res.p_demand_w > 0, res.p_train_w, 0.0).sum(axis=1)
        np.testing.assert_allclose(demand.sum(axis=1), delivered, rtol=RTOL_SUM, err_msg=name)
        assert burnt.sum() > 0   # the check is not vacuous


def test_tidy_profiles_are_the_attribution(prof: ProfileResult) -> None:
    """The profiles table holds, per period, site and step, the attributed power in kW."""
    for name in PERIODS:
        run = prof.runs[name]
        surplus, _demand = attribute(run, prof.sites)
        rows = prof.profiles[prof.profiles["period"] == name]
        assert len(rows) == len(run.t_s) * len(prof.sites)
        table = rows.pivot(index="t_s", columns="site", values="surplus_kw")
        table = table.loc[run.t_s, list(prof.sites["site"])]
        np.testing.assert_allclose(table.to_numpy() * 1e3, surplus, rtol=1e-12, atol=1e-9)
        total = rows.groupby("t_s")["surplus_kw"].sum().loc[run.t_s].to_numpy() * 1e3
        np.testing.assert_allclose(total, run.result.p_resistor_w.sum(axis=1),
                                   rtol=RTOL_SUM, atol=P_ROUND_W)


@pytest.fixture(scope="module")
def small() -> tuple[Study, NetworkModel]:
    """Stations A 0, B 1.25, C 2.5 km; substations 'A' at 0 km (named like the station) and
    'SS2' at 2.5 km. Chainages are binary fractions, so the ties below are exact."""
    data = three_station_data()
    data["line"]["stations"][1]["km"] = 1.25
    data["supply"] = {
        "regen_max_voltage_v": 900, "full_power_min_voltage_v": 500,
        "conductors": {"positive_ohm_per_km": 0.013, "return_ohm_per_km": 0.018},
        "substations": [
            {"name": "A", "km": 0.0, "no_load_voltage_v": 790, "source_resistance_ohm": 0.03},
            {"name": "SS2", "km": 2.5, "no_load_voltage_v": 790,
             "source_resistance_ohm": 0.03}]}
    study = validate_study(data)
    return study, NetworkModel.from_study(study)


def test_a_substation_named_like_a_station_is_told_apart(small) -> None:
    study, _ = small
    sites = candidate_sites(study)
    assert list(sites["site"]) == ["A", "B", "C", "A (substation)", "SS2"]
    assert list(sites["kind"]) == ["station"] * 3 + ["substation"] * 2
    np.testing.assert_allclose(sites["km"], [0.0, 1.25, 2.5, 0.0, 2.5])


def test_attribution_goes_to_the_nearest_site(small) -> None:
    """Five braking trains (nothing to absorb their power, so each burns most of it) and
    one train out of service, then the same places drawing power:
      0.0 km  -> A (tie with 'A (substation)': the station is listed first)
      0.5 km  -> A (0.5 km from A, 0.75 from B)
      0.75 km -> B (0.75 from A, 0.5 from B)
      1.875 km-> B (0.625 from B and from C: the tie goes to B, listed first)
      2.4 km  -> C (tie with SS2 at the same chainage: C)
    """
    study, m = small
    sites = candidate_sites(study)
    km = np.array([[0.0, 0.5, 0.75, 1.875, 2.4, np.nan]] * 2)
    p = np.array([[-1e6, -1.5e6, -2e6, -2.5e6, -3e6, -1e6],
                  [0.4e6, 0.5e6, 0.6e6, 0.7e6, 0.8e6, 1e6]])
    res = solve(m, km, np.array([[0, 1, 0, 1, 0, 0]] * 2), p)
    run = NetworkRun("test", m, np.array([0.0, 1.0]), 1.0, km, res, False)
    surplus, demand = attribute(run, sites)
    nearest = [0, 0, 1, 1, 2]          # A, A, B, B, C
    want_s = np.zeros(5)
    want_d = np.zeros(5)
    for j, s in enumerate(nearest):
        want_s[s] += res.p_resistor_w[0, j]
        want_d[s] += res.p_train_w[1, j]
    assert np.all(res.p_resistor_w[0, :5] > 0)     # each of them burnt something
    np.testing.assert_allclose(surplus[0], want_s, rtol=1e-12)
    np.testing.assert_allclose(demand[1], want_d, rtol=1e-12)
    assert np.all(surplus[1] == 0.0)
    assert np.all(demand[0] == 0.0)
    assert surplus[0, 3] == 0.0
    assert surplus[0, 4] == 0.0


# --------------------------------------------------------------------------------------
# energies per period and the JSON form


def test_summary_energy_is_the_integral_of_the_profile(prof: ProfileResult) -> None:
    """surplus_kwh_per_h x window = the integral of the site's attributed power."""
    summ = prof.summary()
    for name in PERIODS:
        run = prof.runs[name]
        row = period(prof, name)
        surplus, demand = attribute(run, prof.sites)
        for k, site in enumerate(prof.sites["site"]):
            s = summ[(summ["site"] == site) & (summ["period"] == name)].iloc[0]
            e_kwh = surplus[:, k].sum() * run.dt_s / 3.6e6
            assert s["surplus_kwh_per_h"] * row["window_h"] == pytest.approx(
                e_kwh, rel=RTOL_SUM, abs=1e-12)
            d_kwh = demand[:, k].sum() * run.dt_s / 3.6e6
            assert s["demand_kwh_per_h"] * row["window_h"] == pytest.approx(
                d_kwh, rel=RTOL_SUM, abs=1e-12)
            assert s["peak_surplus_kw"] == pytest.approx(surplus[:, k].max() / 1e3,
                                                         rel=1e-12, abs=1e-12)
        # sites together: the period's resistor energy per hour
        per = summ[summ["period"] == name]
        assert per["surplus_kwh_per_h"].sum() == pytest.approx(row["resistor_kwh_per_h"],
                                                               rel=RTOL_SUM)


def test_steady_state_windows_are_one_headway(prof: ProfileResult, study: Study) -> None:
    for p in study.timetable.periods:
        row = period(prof, p.name)
        # window = headway / 3600 h; the period's hours are the window repeated `scale` times
        assert row["window_h"] == pytest.approx(p.headway_s / 3600, rel=1e-12)
        assert row["scale"] * row["window_h"] == pytest.approx(p.duration_h, rel=1e-12)
        run = prof.runs[p.name]
        assert len(run.t_s) * run.dt_s == pytest.approx(p.headway_s, rel=1e-12)


def test_energy_balance_closes_over_the_day(prof: ProfileResult) -> None:
    eb = prof.energy_balance()
    assert abs(eb["residual_relative"]) <= RTOL_SUM
    for run in prof.runs.values():
        assert abs(run.energy_balance()["residual_relative"]) <= RTOL_SUM
    # the day's totals are the periods' per-hour energies times their hours
    sub = sum(period(prof, n)["substations_kwh_per_h"] * period(prof, n)["hours"]
              for n in PERIODS)
    assert eb["substations_kwh"] == pytest.approx(sub, rel=RTOL_SUM)
    res_kwh = sum(period(prof, n)["resistor_kwh_per_h"] * period(prof, n)["hours"]
                  for n in PERIODS)
    assert eb["resistor_kwh"] == pytest.approx(res_kwh, rel=RTOL_SUM)


def test_burnt_share_is_burnt_over_regenerated(prof: ProfileResult) -> None:
    burnt = sum(period(prof, n)["resistor_kwh_per_h"] * period(prof, n)["hours"]
                for n in PERIODS)
    regen = sum(period(prof, n)["regenerated_kwh_per_h"] * period(prof, n)["hours"]
                for n in PERIODS)
    assert prof.burnt_share_pct() == pytest.approx(100 * burnt / regen, rel=RTOL_SUM)
    for n in PERIODS:
        row = period(prof, n)
        assert row["burnt_share_pct"] == pytest.approx(
            100 * row["resistor_kwh_per_h"] / row["regenerated_kwh_per_h"], rel=RTOL_SUM)


def test_json_has_the_documented_keys(prof: ProfileResult) -> None:
    d = json.loads(json.dumps(prof.to_dict(), allow_nan=False))   # plain JSON
    assert set(d) >= {"sites", "energy_balance", "burnt_share_pct", "periods"}
    assert set(d["sites"]) == set(prof.sites["site"])
    for site, info in d["sites"].items():
        assert set(info["surplus_kwh_per_hour"]) == set(PERIODS), site
        assert set(info["demand_kwh_per_hour"]) == set(PERIODS), site
        assert info["kind"] in ("station", "substation")
        assert isinstance(info["km"], float)
        assert info["peak_surplus_kw"] >= 0.0
        assert all(v >= 0.0 for v in info["surplus_kwh_per_hour"].values())
    central = d["sites"]["Central"]
    summ = prof.summary()
    s = summ[(summ["site"] == "Central") & (summ["period"] == "am-peak")].iloc[0]
    assert central["surplus_kwh_per_hour"]["am-peak"] == pytest.approx(s["surplus_kwh_per_h"],
                                                                       rel=1e-12)
    eb = d["energy_balance"]
    assert set(eb) >= {"substations_kwh", "trains_net_kwh", "losses_kwh", "resistor_kwh",
                       "residual_relative"}
    assert abs(eb["residual_relative"]) <= 1e-6
    assert 0.0 <= d["burnt_share_pct"] <= 100.0
    assert [p["period"] for p in d["periods"]] == PERIODS


# --------------------------------------------------------------------------------------
# headway and load


@pytest.fixture(scope="module")
def by_headway(study: Study) -> dict[float, ProfileResult]:
    def inter_peak(h: float):
        def change(k: int, per: dict) -> None:
            if per["name"] == "inter-peak":
                per["headway_s"] = h
        return change
    return {h: profile(with_periods(study, inter_peak(h))) for h in (300.0, 180.0, 120.0)}


def test_a_shorter_headway_lowers_the_burnt_share(by_headway) -> None:
    """More trains on the line at once: a braking train more often finds another one
    powering near it to take its energy, so a smaller share is burnt.

    300 s -> 180 s: 14 -> 23 trains in service. At 120 s the share rises again (13 % against
    2.2 % at 180 s in the model): 120 s is about one interstation run plus dwell, so every
    train is at the same point of its interstation and the down trains brake together while
    the up trains dwell (a synchronisation, not a lack of trains); so 120 s is checked
    against 300 s only."""
    share = {h: period(r, "inter-peak")["burnt_share_pct"] for h, r in by_headway.items()}
    assert share[180.0] < share[300.0]
    assert share[120.0] < share[300.0]
    # the other periods are untouched
    for name in ("early", "am-peak"):
        assert period(by_headway[300.0], name)["burnt_share_pct"] == pytest.approx(
            period(by_headway[120.0], name)["burnt_share_pct"], rel=1e-12)


def test_a_shorter_headway_reuses_more_energy_per_hour(by_headway) -> None:
    """Regenerated minus burnt (the energy other trains take) per hour rises with the number
    of trains, at every headway step."""
    reused = {h: period(r, "inter-peak")["regenerated_kwh_per_h"]
              - period(r, "inter-peak")["resistor_kwh_per_h"] for h, r in by_headway.items()}
    assert reused[300.0] < reused[180.0] < reused[120.0]
    # regenerated energy per hour scales with trains per hour: same trips, 3600 / h of them
    regen = {h: period(r, "inter-peak")["regenerated_kwh_per_h"] for h, r in by_headway.items()}
    assert regen[180.0] / regen[300.0] == pytest.approx(300 / 180, rel=1e-6)
    assert regen[120.0] / regen[300.0] == pytest.approx(300 / 120, rel=1e-6)


def test_more_passengers_do_not_lower_the_regenerated_energy(study: Study) -> None:
    """Load factors 0.15 and 0.6 in every period: the heavier trains carry more kinetic
    energy into each stop, so each period's regenerated energy per hour does not fall."""
    def uniform(lf: float):
        def change(k: int, per: dict) -> None:
            per.pop("load_factors", None)
            per["load_factor"] = lf
        return change
    light = profile(with_periods(study, uniform(0.15)))
    heavy = profile(with_periods(study, uniform(0.6)))
    for name in PERIODS:
        r_light = period(light, name)["regenerated_kwh_per_h"]
        r_heavy = period(heavy, name)["regenerated_kwh_per_h"]
        assert r_heavy >= r_light, name
        assert math.isfinite(r_heavy)


# --------------------------------------------------------------------------------------
# storage in the loop


def test_profile_with_storage_in_the_loop(study: Study, prof: ProfileResult) -> None:
    """The verification stage: the study with a 2 MW, 20 kWh ESS at Central (charging above
    850 V, discharging below 780 V, which accelerating trains reach on the example's supply
    of 797.9 V at no load) is profiled like any other; its balance closes with the ESS
    terms and less is burnt than without it. (Discharging only below 700 V, which this
    supply never reaches at Central, the periodic state is full all the time: nothing
    charged.)"""
    ess = [{"site": "Central", "power_kw": 2000, "energy_kwh": 20, "charge_above_v": 850,
            "discharge_below_v": 780}]
    with_ess = profile(study_with(study, {"supply.ess": ess}))
    eb = with_ess.energy_balance()
    assert abs(eb["residual_relative"]) <= RTOL_SUM
    assert eb["ess_charge_kwh"] > 0
    assert eb["resistor_kwh"] < prof.energy_balance()["resistor_kwh"]


# --------------------------------------------------------------------------------------
# load scenarios


@pytest.fixture(scope="module")
def two_scenarios(study: Study) -> ProfileResult:
    return profile(study_with(study, {"scenarios": [
        {"name": "average", "days_per_year": 250.0},
        {"name": "busy", "days_per_year": 50.0, "load_factor_scale": 1.5}]}))


def test_a_scenario_at_scale_one_is_the_study_as_given(prof: ProfileResult,
                                                       two_scenarios: ProfileResult) -> None:
    avg = two_scenarios.profiles[two_scenarios.profiles["scenario"] == "average"]
    base = prof.profiles
    np.testing.assert_array_equal(avg["surplus_kw"].to_numpy(), base["surplus_kw"].to_numpy())
    assert set(two_scenarios.runs) == {f"{s}/{p}" for s in ("average", "busy")
                                       for p in PERIODS}
    assert list(prof.profiles["scenario"].unique()) == ["base"]


def test_a_scenario_study_is_built_once_per_study(study: Study) -> None:
    """A study's scenario studies are built once (its check builds them, its simulation
    needs them again): the same study and scenario give the same frozen object; an equal
    study that is another object gets its own, equal to it."""
    from essize.config import scenario_study

    two = study_with(study, {"scenarios": [
        {"name": "average", "days_per_year": 250.0},
        {"name": "busy", "days_per_year": 50.0, "load_factor_scale": 1.5}]})
    busy = two.scenarios[1]
    first = scenario_study(two, busy)
    assert scenario_study(two, busy) is first
    assert first.timetable.periods[0].load_factor == pytest.approx(
        1.5 * two.timetable.periods[0].load_factor, rel=1e-12)
    other = study_with(two, {})
    again = scenario_study(other, other.scenarios[1])
    assert again is not first
    assert again == first
    assert scenario_study(two, two.scenarios[0]) is not first


def test_no_sites_give_no_rows_every_time(prof: ProfileResult) -> None:
    """Profiles attributed to no sites have no rows, and so again the next time (the
    empty rows are not shared: a caller inserts columns into what it gets)."""
    empty = prof.sites.iloc[:0]
    for _ in range(2):
        again = reattribute(prof, empty)
        assert len(again.profiles) == 0
        assert "scenario" in again.profiles.columns


def test_heavier_load_scenario_regenerates_more(two_scenarios: ProfileResult) -> None:
    per = two_scenarios.periods.set_index(["scenario", "period"])
    for p in PERIODS:
        if per.loc[("average", p), "regenerated_kwh_per_h"] > 0:
            assert per.loc[("busy", p), "regenerated_kwh_per_h"] > \
                per.loc[("average", p), "regenerated_kwh_per_h"]


def test_scenarios_are_weighted_by_their_days(two_scenarios: ProfileResult) -> None:
    d = two_scenarios.to_dict()
    w = {"average": 250 / 300, "busy": 50 / 300}
    for site, info in d["sites"].items():
        for p, value in info["surplus_kwh_per_hour"].items():
            expect = sum(w[s] * d["scenarios"][s]["surplus_kwh_per_hour"][site][p] for s in w)
            assert value == pytest.approx(expect, rel=RTOL_SUM, abs=1e-12)
    for key in ("substations_kwh", "resistor_kwh", "losses_kwh"):
        expect = sum(w[s] * d["scenarios"][s]["energy_balance"][key] for s in w)
        assert d["energy_balance"][key] == pytest.approx(expect, rel=RTOL_SUM)
    assert abs(d["energy_balance"]["residual_relative"]) < 1e-6
    shares = [d["scenarios"][s]["burnt_share_pct"] for s in w]
    assert min(shares) <= d["burnt_share_pct"] <= max(shares)


@pytest.mark.parametrize(("scenarios", "path", "expected"), [
    ([{"name": "a", "days_per_year": 200.0}, {"name": "a", "days_per_year": 100.0}],
     "scenarios.1.name", "a name not used before"),
    ([{"name": "a", "days_per_year": 300.0}, {"name": "b", "days_per_year": 100.0}],
     "scenarios", "at most 366 days"),
    ([{"name": "crush", "days_per_year": 10.0, "load_factor_scale": 4.0}],
     "scenarios.0.load_factor_scale", "would be"),
    ([{"name": "steep", "days_per_year": 10.0, "changes": {"train.mass_t": -1.0}}],
     "scenarios.0.changes.train.mass_t", "> 0"),
    ([{"name": "loop", "days_per_year": 10.0, "changes": {"scenarios": None}}],
     "scenarios.0.changes", "outside the scenarios block"),
])
def test_bad_scenarios_are_rejected_at_their_key(study: Study, scenarios, path, expected
                                                 ) -> None:
    from essize.errors import ConfigError

    with pytest.raises(ConfigError) as err:
        study_with(study, {"scenarios": scenarios})
    paths = [p.path for p in err.value.problems]
    assert path in paths
    assert expected in str(err.value)


# --------------------------------------------------------------------------------------
# essize profile


def _small_study_text(scenarios: str = "") -> str:
    """The example metro, morning only (one short period), with ``scenarios`` appended."""
    import yaml

    data = yaml.safe_load(EXAMPLE.read_text(encoding="utf-8"))
    data["timetable"]["periods"] = data["timetable"]["periods"][:1]
    data.pop("scenarios", None)
    return yaml.safe_dump(data, sort_keys=False) + scenarios


def test_profile_cli_json_has_the_documented_keys(tmp_path) -> None:
    from typer.testing import CliRunner

    from essize.cli import app
    from tests.helpers import write

    path = write(tmp_path, _small_study_text(
        "scenarios:\n  - {name: average, days_per_year: 300.0}\n"
        "  - {name: busy, days_per_year: 50.0, load_factor_scale: 1.5}\n"))
    out = tmp_path / "out"
    res = CliRunner().invoke(app, ["profile", str(path), "--json", "--out", str(out)])
    assert res.exit_code == 0, res.output
    d = json.loads(res.stdout)
    assert set(d["energy_balance"]) >= {"substations_kwh", "trains_net_kwh", "losses_kwh",
                                        "resistor_kwh", "residual_relative"}
    assert set(d["scenarios"]) == {"average", "busy"}
    site = next(iter(d["sites"].values()))
    assert set(site["surplus_kwh_per_hour"]) == {"early"}
    assert isinstance(site["peak_surplus_kw"], float)
    assert 0.0 <= d["burnt_share_pct"] <= 100.0
    frame = pd.read_csv(out / "profiles.csv")
    assert list(frame.columns) == ["scenario", "site", "period", "t_s", "surplus_kw",
                                   "demand_kw"]
    assert (out / "network_busy_early.png").read_bytes()[:4] == b"\x89PNG"


def test_profile_cli_bad_scenario_names_key_and_line(tmp_path) -> None:
    from typer.testing import CliRunner

    from essize.cli import app
    from tests.helpers import assert_usage_error, line_of, write

    text = _small_study_text("scenarios:\n  - name: crush\n    days_per_year: 20.0\n"
                             "    load_factor_scale: 20.0\n")
    path = write(tmp_path, text)
    out = tmp_path / "out"
    res = CliRunner().invoke(app, ["profile", str(path), "--out", str(out)])
    assert_usage_error(res, "scenarios.0.load_factor_scale", "20.0",
                       f"line {line_of(text, 'load_factor_scale: 20.0')}")
    assert not out.exists()


def test_peak_substation_load_against_its_rating(study: Study) -> None:
    """max_substation_kw is the highest step power of any substation; with ratings the
    load is reported against them (NaN without)."""
    one = study_with(study, {"timetable.periods": [study.timetable.periods[1].model_dump(
        exclude_none=True)]})
    grouped = profile(one)              # rated by its rectifier groups: 2 x 3 MW
    row = grouped.periods.iloc[0]
    run = grouped.runs[row["run"]]
    assert row["max_substation_kw"] == pytest.approx(run.result.p_sub_w.max() / 1e3)
    assert row["max_substation_load_pct"] == pytest.approx(
        100.0 * row["max_substation_kw"] / 6000.0, rel=1e-9)
    # the same sources given directly, without a rating: NaN; with one: against it
    model = run.model
    direct = [{"name": s.name, "km": s.km, "no_load_voltage_v": float(u0),
               "source_resistance_ohm": float(r)}
              for s, u0, r in zip(one.supply.substations, model.u0_v, model.r_ohm,
                                  strict=True)]
    bare = profile(study_with(one, {"supply.substations": direct})).periods.iloc[0]
    assert bare["max_substation_kw"] == pytest.approx(row["max_substation_kw"], rel=1e-9)
    assert math.isnan(bare["max_substation_load_pct"])
    assert math.isnan(bare["max_substation_1min_load_pct"])
    rated = profile(study_with(one, {"supply.substations": [
        {**d, "rating_kw": 2000.0} for d in direct]})).periods.iloc[0]
    assert rated["max_substation_load_pct"] == pytest.approx(
        100.0 * row["max_substation_kw"] / 2000.0, rel=1e-9)
    # the one-minute mean is below the one-second peak
    assert rated["max_substation_1min_load_pct"] < rated["max_substation_load_pct"]
