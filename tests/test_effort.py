"""Tractive- and braking-effort tables (``essize.effort``,
``essize.config.effort_tables``): hand calculations of runs under a table, a table sampled
from an envelope against the envelope, monotonic properties (hypothesis), energy
conservation, and bad tables rejected with their key path and point index (exit 2 through
the CLI).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from essize import effort
from essize.cli import app
from essize.config import Study, effort_tables, load_study, study_with, validate_study
from essize.driving import Lane, Runs, drive
from essize.errors import ConfigError, ModelError
from essize.line import DOWN, UP, LineGeometry
from essize.regen import closed_form, regen
from essize.timetable import timetable
from tests.helpers import PAPER, assert_usage_error, edited, line_of, write
from tests.helpers_line import (
    IDEAL_TRAIN,
    LU_PRESET,
    line_study,
    problem_at,
    three_station_data,
    two_station_line,
)

RTOL_EXACT = 1e-12
RTOL_SUM = 1e-9
HYPOTHESIS = settings(max_examples=15, deadline=None)
KMH = 1 / 3.6
# the LU 2009 Stock envelopes (data/trains/lu-2009-stock.yaml)
LU_TRACTION = (380.0, 1800.0)
LU_BRAKE = (258.4, 4307.0)
LU_MAX_KMH = 80.0


def run_lanes(study: Study, lanes: list[Lane], step_m: float = 5.0) -> Runs:
    return drive(study.train, study.environment, LineGeometry.from_line(study.line), lanes,
                 step_m)


def points(*rows: tuple[float, float], beyond: str | None = None) -> list[dict]:
    out = [{"speed_kmh": v, "force_kn": f} for v, f in rows]
    if beyond is not None:
        out[-1]["beyond"] = beyond
    return out


def lu_with(**keys: object) -> dict:
    """LU 2009 Stock (the preset) with some keys given by the study."""
    return {**LU_PRESET, **keys}


HILLY = two_station_line(2.0, gradients=[
    {"from_km": 0.0, "to_km": 1.0, "gradient_permille": 10.0},
    {"from_km": 1.0, "to_km": 2.0, "gradient_permille": -10.0}])


# --------------------------------------------------------------------------------------
# interpolation


def test_table_interpolates_linearly_in_si() -> None:
    table = effort.EffortTable.from_points(
        [effort_tables.EffortPoint(speed_kmh=0, force_kn=300),
         effort_tables.EffortPoint(speed_kmh=36, force_kn=100)])
    # 36 km/h = 10 m/s; halfway 5 m/s: 200 kN; beyond the covered table: the last force
    np.testing.assert_allclose(table.force([0.0, 5.0, 10.0, 20.0]),
                               [300e3, 200e3, 100e3, 100e3], rtol=RTOL_EXACT)


@pytest.mark.parametrize(("beyond", "expected"), [("constant_power", 100e3 * 10 / 25),
                                                   ("zero", 0.0)])
def test_rule_beyond_the_last_point(beyond: str, expected: float) -> None:
    table = effort.EffortTable.from_points(
        [effort_tables.EffortPoint(speed_kmh=0, force_kn=300),
         effort_tables.EffortPoint(speed_kmh=36, force_kn=100, beyond=beyond)])
    # at 25 m/s: constant power of the last point F_n v_n / v = 100 kN x 10 / 25 = 40 kN
    assert table.force(25.0) == pytest.approx(expected, rel=RTOL_EXACT, abs=0)
    assert table.force(10.0) == pytest.approx(100e3, rel=RTOL_EXACT)


def test_envelope_force_is_force_then_power() -> None:
    # 380 kN up to the base speed 1800 / 380 = 4.737 m/s, then 1.8 MW / v
    np.testing.assert_allclose(effort.envelope_force([0.0, 2.0, 10.0], 380e3, 1800e3),
                               [380e3, 380e3, 180e3], rtol=RTOL_EXACT)


# --------------------------------------------------------------------------------------
# runs by hand


def test_two_point_table_matches_hand_calculation() -> None:
    """No resistance, loss-free, 100 t, no acceleration limit: F(v) = F0 + k v from
    (0 km/h, 200 kN) to (72 km/h = 20 m/s, 100 kN), k = -5000 N/(m/s). With m dv/dt = F(v):
    t(v) = (m / k) ln(F(v) / F0) and s(v) = (m / k) (v - (F0 / k) ln(F(v) / F0)), so
    20 m/s is reached after t = 20 ln 2 = 13.863 s and s = -20 (20 - 40 ln 2) = 154.518 m;
    braking at 1 m/s^2 takes 20 s and 200 m, and the 2 km run is
    13.863 + (2000 - 154.518 - 200) / 20 + 20 = 116.137 s."""
    train = {k: v for k, v in IDEAL_TRAIN.items() if k != "max_acceleration_mps2"}
    train |= {"max_speed_kmh": 72.0, "tractive_effort_curve": points((0, 200), (72, 100))}
    study = line_study(train, two_station_line(2.0))
    m, f0, k, v_top = 1e5, 2e5, -5e3, 20.0

    def s_of_v(v: np.ndarray) -> np.ndarray:
        return m / k * (v - f0 / k * np.log((f0 + k * v) / f0))

    t_hand = m / k * math.log(0.5) + (2000 - float(s_of_v(np.array(v_top))) - 200) / v_top + 20
    assert t_hand == pytest.approx(116.13705638880108, rel=RTOL_EXACT)
    runs = run_lanes(study, [Lane(0.0, 2000.0, UP)], step_m=1.0)
    # the arrival at the top speed is on the 1 m grid (155 m, not 154.518 m): 0.7 ms
    assert runs.run_time_s[0] == pytest.approx(t_hand, abs=2e-3)
    # the speed along the acceleration: where the formula puts each grid speed, to 2 % of
    # the step (Heun's method; most of the error is the first step, from standstill, where
    # a(v) is not smooth in v^2)
    accel = (runs.v_mps[0] < v_top - 1e-9) & (runs.s_m[0] < 1000.0)
    accel[0] = False
    assert accel.sum() == 154
    np.testing.assert_allclose(s_of_v(runs.v_mps[0, accel]), runs.s_m[0, accel], atol=0.02)
    # the force per step never exceeds the table at the step's start speed
    f_table = effort.traction_force_n(study.train, runs.v_mps[0, :-1])
    assert np.all(runs.force_n[0] <= f_table * (1 + RTOL_SUM))
    # wheel work in traction = 1/2 m v^2 (no resistance); braking returns it all
    assert runs.e_mech_j[0][runs.e_mech_j[0] > 0].sum() == pytest.approx(0.5 * m * v_top**2,
                                                                          rel=RTOL_SUM)


def test_table_equal_to_an_envelope_gives_its_run() -> None:
    """A table that is the envelope: 200 kN flat to the base speed 36 km/h, then constant
    power 200 kN x 10 m/s = 2 MW beyond; the envelope 200 kN / 2000 kW."""
    table = line_study(lu_with(tractive_effort_curve=points(
        (0, 200), (36, 200), beyond="constant_power")), HILLY)
    env = line_study(lu_with(max_traction_force_kn=200.0, max_traction_power_kw=2000.0),
                     HILLY)
    lanes = [Lane(0.0, 2000.0, UP, 0.5), Lane(2000.0, 0.0, DOWN, 1.0)]
    a, b = run_lanes(table, lanes), run_lanes(env, lanes)
    np.testing.assert_allclose(a.v_mps, b.v_mps, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(a.e_elec_j, b.e_elec_j, rtol=1e-9, atol=1e-3)


@pytest.mark.parametrize("step_m", [5.0, 2.0])
def test_table_sampled_from_the_envelope_gives_its_run_within_the_step(step_m: float) -> None:
    """LU 2009 Stock's envelope (380 kN, 1800 kW) sampled every 1 km/h: the chords lie
    just above the convex P / v, so the table's run is at most as long and shorter by less
    than one position step at top speed."""
    env = line_study(LU_PRESET, HILLY)
    table = line_study(lu_with(tractive_effort_curve=effort.sample_envelope(
        *LU_TRACTION, LU_MAX_KMH)), HILLY)
    assert table.train.max_traction_force_kn is None  # the table replaced the preset's
    lanes = [Lane(0.0, 2000.0, UP, 0.0), Lane(2000.0, 0.0, DOWN, 1.0)]
    a, b = run_lanes(table, lanes, step_m), run_lanes(env, lanes, step_m)
    step_time = step_m / b.v_mps.max(axis=1)
    assert np.all(a.run_time_s <= b.run_time_s + 1e-9)
    assert np.all(b.run_time_s - a.run_time_s < step_time)
    np.testing.assert_allclose(a.summary().traction_kwh, b.summary().traction_kwh, rtol=1e-3)


def test_brake_table_sampled_from_the_envelope_returns_its_energy() -> None:
    env = line_study(LU_PRESET, HILLY)
    table = line_study(lu_with(electric_brake_effort_curve=effort.sample_envelope(
        *LU_BRAKE, LU_MAX_KMH)), HILLY)
    assert table.train.max_electric_brake_force_kn is None
    lanes = [Lane(0.0, 2000.0, UP, 1.0), Lane(2000.0, 0.0, DOWN, 1.0)]
    a, b = run_lanes(table, lanes), run_lanes(env, lanes)
    np.testing.assert_allclose(a.v_mps, b.v_mps, rtol=RTOL_EXACT)  # the brake rate decides
    assert (a.e_fric_j < 0).any()                                  # the limit binds
    np.testing.assert_allclose(a.summary().braking_kwh, b.summary().braking_kwh, rtol=2e-3)


def test_zero_beyond_the_table_caps_the_speed() -> None:
    """Traction zero above 40 km/h on level track with resistance: the train never runs
    faster than 40 km/h, whatever the line allows."""
    study = line_study(lu_with(tractive_effort_curve=points((0, 380), (40, 300),
                                                           beyond="zero")),
                       two_station_line(3.0))
    runs = run_lanes(study, [Lane(0.0, 3000.0, UP)])
    assert runs.v_mps.max() <= 40 * KMH + 1e-9
    assert runs.v_mps.max() > 39 * KMH


# --------------------------------------------------------------------------------------
# monotonic properties


forces = st.lists(st.floats(120.0, 400.0), min_size=2, max_size=6)
shares = st.lists(st.floats(0.4, 1.0), min_size=6, max_size=6)


def table_of(f_kn: list[float], top_kmh: float = LU_MAX_KMH) -> list[dict]:
    speeds = np.linspace(0.0, top_kmh, len(f_kn))
    return points(*zip(speeds.tolist(), f_kn, strict=True))


@HYPOTHESIS
@given(f=forces, u=shares, load=st.floats(0.0, 1.5))
def test_weaker_tractive_table_never_runs_faster(f: list[float], u: list[float],
                                                 load: float) -> None:
    strong = table_of(f)
    weak = table_of([fi * ui for fi, ui in zip(f, u, strict=False)])
    lanes = [Lane(0.0, 2000.0, UP, load), Lane(2000.0, 0.0, DOWN, load)]
    t = [run_lanes(line_study(lu_with(tractive_effort_curve=c), HILLY), lanes).run_time_s
         for c in (strong, weak)]
    assert np.all(t[1] >= t[0] - 1e-6)


@HYPOTHESIS
@given(f=st.lists(st.floats(0.0, 400.0), min_size=2, max_size=6), u=shares,
       load=st.floats(0.0, 1.5))
def test_weaker_electric_brake_never_returns_more_energy(f: list[float], u: list[float],
                                                         load: float) -> None:
    strong = table_of(f)
    weak = table_of([fi * ui for fi, ui in zip(f, u, strict=False)])
    lanes = [Lane(0.0, 2000.0, UP, load), Lane(2000.0, 0.0, DOWN, load)]
    kwh = [run_lanes(line_study(lu_with(electric_brake_effort_curve=c), HILLY), lanes)
           .summary()["braking_kwh"].to_numpy() for c in (strong, weak)]
    assert np.all(kwh[1] >= kwh[0])   # braking energy is negative: less returned


# --------------------------------------------------------------------------------------
# energy conservation with both tables


def test_energy_conservation_with_tables() -> None:
    study = line_study(lu_with(
        tractive_effort_curve=points((0, 350), (20, 340), (50, 150), (80, 80)),
        electric_brake_effort_curve=points((0, 0), (5, 200), (60, 200), (80, 150))), HILLY)
    runs = run_lanes(study, [Lane(0.0, 2000.0, UP, 0.7), Lane(2000.0, 0.0, DOWN, 0.2)])
    assert np.all(runs.v_mps[:, [0, -1]] == 0.0)
    resist = runs.extras["resistance_j"]
    m_i = runs.inertial_mass_kg[:, None]
    d_kin = 0.5 * m_i * np.diff(runs.v_mps**2, axis=1)
    scale = np.abs(runs.e_mech_j).max()
    np.testing.assert_allclose(runs.e_mech_j, d_kin + resist, atol=RTOL_SUM * scale)
    ds = np.diff(runs.s_m, axis=1)
    np.testing.assert_allclose(runs.e_mech_j, runs.f_elec_n * ds + runs.e_fric_j,
                               atol=RTOL_SUM * scale)
    # traction within the table at the step's start speed; the electric brake within its
    # table at the step's mean speed, the rest friction
    motoring = runs.force_n > 0
    f_trac = effort.traction_force_n(study.train, runs.v_mps[:, :-1])
    assert np.all(runs.force_n[motoring] <= f_trac[motoring] * (1 + RTOL_SUM))
    braking = runs.force_n < 0
    v_mid = 0.5 * (runs.v_mps[:, :-1] + runs.v_mps[:, 1:])
    f_eb = effort.electric_brake_force_n(study.train, v_mid)
    assert np.all(-runs.f_elec_n[braking] <= f_eb[braking] * (1 + RTOL_SUM))
    assert np.all(runs.f_elec_n[braking] >= runs.force_n[braking])
    assert runs.e_fric_j.min() < 0.0
    assert study.train.has_brake_limit


# --------------------------------------------------------------------------------------
# the fleet and the paper's run


def test_timetable_with_tables() -> None:
    data = three_station_data()
    data["train"] = lu_with(tractive_effort_curve=effort.sample_envelope(*LU_TRACTION,
                                                                          LU_MAX_KMH),
                            electric_brake_effort_curve=effort.sample_envelope(*LU_BRAKE,
                                                                                LU_MAX_KMH))
    with_tables = timetable(validate_study(data))
    envelope = timetable(validate_study(three_station_data()))
    a, b = with_tables.runs, envelope.runs
    np.testing.assert_allclose(a.run_time_s, b.run_time_s, rtol=1e-3)
    np.testing.assert_allclose(a.summary().braking_kwh, b.summary().braking_kwh, rtol=2e-3)


def test_regen_brake_table_equal_to_a_force_limit() -> None:
    """The paper case's trapezoid with a flat 200 kN electric-brake table (constant power
    beyond 100 km/h, above the run's 64.8 km/h) is the 200 kN force limit."""
    paper = load_study(PAPER)
    table = study_with(paper, {"train.electric_brake_effort_curve": points(
        (0, 200), (100, 200), beyond="constant_power")})
    limit = study_with(paper, {"train.max_electric_brake_force_kn": 200.0})
    a, b = regen(table, "physical"), regen(limit, "physical")
    assert a.regenerated_kwh == pytest.approx(b.regenerated_kwh, rel=RTOL_SUM)
    assert a.friction_kwh == pytest.approx(b.friction_kwh, rel=RTOL_SUM)
    assert a.regenerated_kwh < regen(paper, "physical").regenerated_kwh
    assert a.closed_form_kwh is None
    with pytest.raises(ModelError, match="electric-brake limit"):
        closed_form(table.train, table.environment, table.run)


# --------------------------------------------------------------------------------------
# validation


GOOD = points((0, 300), (40, 250), (80, 120))


@pytest.mark.parametrize(
    ("curve", "path", "needle"),
    [
        (points((5, 300), (80, 100)), "train.tractive_effort_curve.0.speed_kmh",
         "starts at standstill"),
        (points((0, 300), (40, 200), (40, 150), (80, 100)),
         "train.tractive_effort_curve.2.speed_kmh", "above the previous point's 40 km/h"),
        (points((0, 300), (50, 200), (30, 150), (80, 100)),
         "train.tractive_effort_curve.2.speed_kmh", "strictly rising"),
        (points((0, 300), (40, -1), (80, 100)), "train.tractive_effort_curve.1.force_kn",
         ">= 0"),
        (points((0, 0), (80, 100)), "train.tractive_effort_curve.0.force_kn",
         "starting force > 0"),
        (points((0, 300), (60, 100)), "train.tractive_effort_curve.1.speed_kmh",
         "maximum speed 80 km/h"),
        ([{"speed_kmh": 0, "force_kn": 300, "beyond": "zero"}, {"speed_kmh": 80,
                                                                 "force_kn": 100}],
         "train.tractive_effort_curve.0.beyond", "only the last point"),
        (points((0, 300), (80, 100), beyond="constant_torque"),
         "train.tractive_effort_curve.1.beyond", "constant_power"),
        ([{"speed_kmh": 0, "force_kn": 300}, {"speed_kmh": 80, "force_kw": 100}],
         "train.tractive_effort_curve.1.force_kw", "did you mean 'force_kn'"),
        (points((0, 300)), "train.tractive_effort_curve", "at least 2"),
    ],
    ids=["first-not-zero", "repeated-speed", "falling-speed", "negative-force",
         "no-starting-force", "short-of-max-speed", "beyond-not-last", "unknown-rule",
         "unknown-key", "one-point"],
)
def test_bad_tractive_table_is_rejected_with_its_index(curve: list, path: str,
                                                       needle: str) -> None:
    with pytest.raises(ConfigError) as info:
        line_study(lu_with(tractive_effort_curve=curve), HILLY)
    assert needle in problem_at(info.value, path).expected


def test_brake_table_may_start_at_zero_force_and_is_checked_the_same() -> None:
    study = line_study(lu_with(electric_brake_effort_curve=points((0, 0), (80, 200))), HILLY)
    assert study.train.has_brake_limit
    with pytest.raises(ConfigError) as info:
        line_study(lu_with(electric_brake_effort_curve=points((0, 0), (8, 200), (8, 200))),
                   HILLY)
    problem_at(info.value, "train.electric_brake_effort_curve.2.speed_kmh")


def test_train_without_max_speed_needs_the_rule_beyond() -> None:
    train = {k: v for k, v in IDEAL_TRAIN.items() if k != "max_acceleration_mps2"}
    with pytest.raises(ConfigError) as info:
        line_study({**train, "tractive_effort_curve": points((0, 200), (72, 100))},
                   two_station_line(2.0))
    assert "no max_speed_kmh" in problem_at(info.value,
                                            "train.tractive_effort_curve.1.speed_kmh").expected
    line_study({**train, "tractive_effort_curve": points((0, 200), (72, 100), beyond="zero")},
               two_station_line(2.0))


@pytest.mark.parametrize(("key", "envelope"), [
    ("tractive_effort_curve", "max_traction_force_kn"),
    ("electric_brake_effort_curve", "max_electric_brake_power_kw")])
def test_table_and_envelope_both_given_is_an_error_naming_both(key: str, envelope: str
                                                               ) -> None:
    train = {k: v for k, v in IDEAL_TRAIN.items() if k != "max_acceleration_mps2"}
    with pytest.raises(ConfigError) as info:
        line_study({**train, "max_speed_kmh": 80, key: GOOD, envelope: 100.0},
                   two_station_line(2.0))
    expected = problem_at(info.value, f"train.{key}").expected
    assert key in expected
    assert envelope in expected
    assert "not both" in expected


def test_table_set_by_a_change_replaces_the_envelope_not_the_other_way() -> None:
    """A table given by --set or a change replaces the envelope keys of a resolved study
    (as a study's table replaces a preset's); an envelope key set over a table is the
    error naming both, since one envelope key is not a whole curve."""
    base = line_study(LU_PRESET, HILLY)
    assert base.train.max_traction_force_kn == 380
    tabled = study_with(base, {"train.tractive_effort_curve": GOOD})
    assert tabled.train.max_traction_force_kn is None
    assert tabled.train.max_traction_power_kw is None
    assert tabled.train.max_electric_brake_force_kn == 258.4   # the brake's untouched
    with pytest.raises(ConfigError) as info:
        study_with(tabled, {"train.max_traction_force_kn": 300.0})
    assert "not both" in problem_at(info.value, "train.tractive_effort_curve").expected
    # null removes the table alone; the envelope then comes back by a change of its own
    back = study_with(tabled, {"train.tractive_effort_curve": None,
                               "train.max_traction_force_kn": 380.0,
                               "train.max_traction_power_kw": 1800.0})
    assert back.train == base.train
    assert study_with(base, {"train.tractive_effort_curve": None}).train == base.train
    merged = effort_tables.drop_replaced({"tractive_effort_curve": GOOD, "max_traction_force_kn": 1,
                                   "max_traction_power_kw": 2}, ["tractive_effort_curve"])
    assert set(merged) == {"tractive_effort_curve"}
    kept = effort_tables.drop_replaced({"tractive_effort_curve": GOOD, "max_traction_force_kn": 1},
                                ["max_traction_force_kn"])
    assert set(kept) == {"tractive_effort_curve", "max_traction_force_kn"}


def test_bad_table_through_the_cli_is_exit_2_with_key_path_and_line(tmp_path) -> None:
    curve = ("  electric_brake_effort_curve:\n"
             "    - {speed_kmh: 0, force_kn: 0}\n"
             "    - {speed_kmh: 30, force_kn: 200}\n"
             "    - {speed_kmh: 20, force_kn: 200, beyond: constant_power}\n")
    text = edited("  mass_t: 380\n", "  mass_t: 380\n" + curve)
    study = write(tmp_path, text)
    result = CliRunner().invoke(app, ["regen", str(study)])
    assert_usage_error(result, "train.electric_brake_effort_curve.2.speed_kmh = 20",
                       f"line {line_of(text, 'speed_kmh: 20')}", "above the previous point's "
                       "30 km/h")
    good = write(tmp_path, text.replace("speed_kmh: 20", "speed_kmh: 70"), "good.yaml")
    ok = CliRunner().invoke(app, ["regen", str(good)])
    assert ok.exit_code == 0, ok.output


def test_every_problem_of_a_table_at_once() -> None:
    """A bad point does not hide the table's other problems: the order of the usable
    speeds is checked as well."""
    curve = [{"speed_kmh": 3, "force_kn": 300}, {"speed_kmh": 40, "force_kn": -5},
             {"speed_kmh": 30, "force_kn": 100, "beyond": "zero"},
             {"speed_kmh": 80, "force_kn": "strong"}]
    with pytest.raises(ConfigError) as info:
        line_study(lu_with(tractive_effort_curve=curve), HILLY)
    paths = {p.path for p in info.value.problems}
    assert paths == {f"train.tractive_effort_curve.{k}" for k in
                     ("0.speed_kmh", "1.force_kn", "2.speed_kmh", "2.beyond", "3.force_kn")}
