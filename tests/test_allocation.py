"""What a study may allocate is stated (``limits``), computed before anything is
allocated, enforced by ``validate`` and by the stage that would allocate it,
named by the key that drives it with the figure, and raised only on purpose."""

from __future__ import annotations

import re
import tracemalloc
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

import essize.timetable
from essize.cli import app
from essize.config import load_study, study_with, validate_study
from essize.config.allocation import budget_problems, count
from essize.config.limits import DEFAULT_LIMITS, Limits
from essize.errors import ConfigError
from tests.helpers import PAPER, assert_usage_error, write
from tests.helpers_line import EXAMPLE, problem_at, three_station_data

runner = CliRunner()


def validate(study: Path, *sets: str):
    args = ["validate", str(study)]
    for s in sets:
        args += ["--set", s]
    return runner.invoke(app, args)


def peak_bytes(fn) -> int:
    """Peak Python allocation while ``fn`` runs [bytes]."""
    tracemalloc.start()
    try:
        fn()
    finally:
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    return peak


def refused(path: Path, *sets: str) -> ConfigError:
    with pytest.raises(ConfigError) as info:
        load_study(path, list(sets))
    return info.value


# --------------------------------------------------------------------------------------
# studies that would allocate gigabytes, each refused by validate with its key and figure


@pytest.mark.parametrize(("override", "path", "figure"), [
    ("timetable.periods.0.headway_s=1e9", "timetable.periods.0.headway_s",
     "1,000,000,000 steps"),
    ("timetable.periods.0.headway_s=1e300", "timetable.periods.0.headway_s", "1e+300 steps"),
    ("timetable.time_step_s=1e-6", "timetable.time_step_s", "300,000,000 steps"),
    ("driving.position_step_m=1e-4", "driving.position_step_m", "positions per run"),
])
def test_oversized_timetable_refused_by_validate(override: str, path: str,
                                                 figure: str) -> None:
    result = validate(EXAMPLE, override)
    assert_usage_error(result, path, figure, "limits.max_")
    assert "--set limits.max_" in result.stderr    # how to raise it on purpose


@pytest.mark.parametrize(("override", "path", "figure"), [
    ("run.t_s_s=1e6", "run.t_s_s", "100,000,000 steps"),
    ("run.time_step_s=1e-6", "run.time_step_s", "51,000,000 steps"),
])
def test_oversized_run_refused_by_validate(override: str, path: str, figure: str) -> None:
    assert_usage_error(validate(PAPER, override), path, figure, "limits.max_time_steps")


def test_oversized_study_refused_before_anything_is_allocated() -> None:
    # each of these allocated 6-7.5 GB before the fix; the check is O(1)
    for override in ("timetable.periods.0.headway_s=1e9", "timetable.time_step_s=1e-6",
                     "driving.position_step_m=1e-4"):
        assert peak_bytes(lambda o=override: refused(EXAMPLE, o)) < 20 * 2**20


def test_stations_10000_km_apart_refused_naming_the_line() -> None:
    data = three_station_data()
    data["line"]["stations"] = [{"name": "A", "km": 0.0}, {"name": "B", "km": 5000.0},
                                {"name": "C", "km": 10000.0}]
    with pytest.raises(ConfigError) as info:
        validate_study(data)
    problem = problem_at(info.value, "line.stations")   # the default step would not help
    assert "3 stations over 10,000.000 km" in str(problem.value)
    assert "at most 100,000 positions per run" in problem.expected
    assert "the longest interstation, 5,000,000 m, every 5 m gives 1,000,001" in (
        problem.expected)
    assert "a shorter interstation" in problem.expected
    # all runs together: 40 periods x 2 directions x 2 interstations of 20 km at 5 m
    data["line"]["stations"] = [{"name": "A", "km": 0.0}, {"name": "B", "km": 20.0},
                                {"name": "C", "km": 40.0}]
    period = data["timetable"]["periods"][0]
    data["timetable"]["periods"] = [
        {**period, "name": f"p{k}", "start_hhmm": f"{k // 2:02d}:{30 * (k % 2):02d}",
         "end_hhmm": f"{(k + 1) // 2:02d}:{30 * ((k + 1) % 2):02d}"} for k in range(40)]
    validate_study(data)   # 160 runs x 4,001 positions = 640,160: within the default
    data["limits"] = {"max_positions": 600_000}
    with pytest.raises(ConfigError) as info:
        validate_study(data)
    problem = problem_at(info.value, "line.stations")   # 5 m already: the line's extent
    assert ("160 runs (periods x 2 directions x interstations) x 4,001 positions per run "
            "(the longest interstation, 20,000 m, every 5 m) = 640,160") in problem.expected
    data["limits"] = {"max_positions": 1_000_000}
    data["driving"] = {"position_step_m": 2.0}
    with pytest.raises(ConfigError) as info:
        validate_study(data)
    problem = problem_at(info.value, "driving.position_step_m")   # 5 m would do
    assert "x 10,001 positions per run" in problem.expected
    assert "a longer position step" in problem.expected


def test_validate_runs_the_cheap_stages_and_refuses_what_they_refuse(tmp_path: Path) -> None:
    # validate said "valid" and timetable then refused the headway: now validate refuses it
    result = validate(EXAMPLE, "timetable.periods.1.headway_s=20")
    assert_usage_error(result, "timetable.periods.1.headway_s", "the shortest headway")
    result = validate(EXAMPLE, "train.mass_t=1.0e+308")
    assert_usage_error(result, "train", "not: an input is too large")
    result = validate(PAPER, "train.mass_t=1.0e+308")
    assert_usage_error(result, "run", "not finite numbers")


# --------------------------------------------------------------------------------------
# the limits, their figures and raising them on purpose


def test_the_bundled_studies_are_well_within_the_default_limits() -> None:
    for path in (EXAMPLE, PAPER):
        assert budget_problems(load_study(path)) == []
    day = load_study(EXAMPLE, ["timetable.mode=day"])
    essize.timetable.plan(day)   # 70,179 steps x 55 trains x 63 nodes = 2.4e8 < 1e9 cells


def test_a_limit_lowered_refuses_and_raised_accepts() -> None:
    # at the default step 0.01 s the run itself is too long: its duration is named
    p = problem_at(refused(PAPER, "limits.max_time_steps=5000"), "run.t_s_s")
    assert "51 s / 0.01 s = 5,100 steps" in p.expected
    assert load_study(PAPER, ["limits.max_time_steps=5100"]).limit.max_time_steps == 5100
    # a finer step than the default, which would do, names the step
    p = problem_at(refused(PAPER, "run.time_step_s=0.005", "limits.max_time_steps=6000"),
                   "run.time_step_s")
    assert "51 s / 0.005 s = 10,200 steps" in p.expected
    ok = load_study(EXAMPLE, ["timetable.time_step_s=1e-4", "limits.max_time_steps=3e6"])
    assert ok.limit.max_time_steps == 3_000_000


def test_limits_are_counts_at_their_key() -> None:
    for bad, expected in (("0", ">= 1"), ("1.5", "whole number"), ("many", "whole number"),
                          ("-3", ">= 1")):
        p = problem_at(refused(PAPER, f"limits.max_cells={bad}"), "limits.max_cells")
        assert expected in p.expected, p.expected
    p = problem_at(refused(PAPER, "limits.max_steps=3"), "limits.max_steps")
    assert "max_time_steps" in p.expected   # an unknown key lists the known ones


def test_stations_and_periods_counted(tmp_path: Path) -> None:
    p = problem_at(refused(EXAMPLE, "limits.max_stations=15"), "line.stations")
    assert p.value == "16 stations"
    assert "at most 15 stations" in p.expected
    p = problem_at(refused(EXAMPLE, "limits.max_periods=4"), "timetable.periods")
    assert p.value == "5 periods"
    # from the file too, with its line
    text = EXAMPLE.read_text(encoding="utf-8") + "limits:\n  max_stations: 15\n"
    result = validate(write(tmp_path, text))
    assert_usage_error(result, "line.stations", "line 13", "at most 15 stations")


def test_trains_and_cells_are_checked_before_the_fleet_is_allocated(
        monkeypatch: pytest.MonkeyPatch) -> None:
    def no_fleet(*_a, **_k):
        raise AssertionError("a fleet was allocated")

    monkeypatch.setattr(essize.timetable, "_fleet", no_fleet)
    study = load_study(EXAMPLE, ["limits.max_trains=30"])
    with pytest.raises(ConfigError) as info:
        essize.timetable.timetable(study)
    p = problem_at(info.value, "timetable.periods.1.headway_s")
    assert p.value == 109.0
    assert "'am-peak' needs 38" in p.expected
    # cells: steps x trains x (trains + 8 substations + 0 ESS sites); am-peak 109 x 38 x 46
    study = load_study(EXAMPLE, ["limits.max_cells=190000"])
    with pytest.raises(ConfigError) as info:
        essize.timetable.timetable(study)
    (p,) = info.value.problems
    assert p.path == "timetable.time_step_s"
    assert "'am-peak' has 109 x 38 x 46 = 190,532" in p.expected
    day = load_study(EXAMPLE, ["timetable.mode=day", "limits.max_cells=1e8"])
    with pytest.raises(ConfigError, match=r"'the day' has 70,179 x 55 x 63 = 243,170,235"):
        essize.timetable.timetable(day)
    # and validate refuses what the timetable would
    assert_usage_error(validate(EXAMPLE, "timetable.mode=day", "limits.max_cells=1e8"),
                       "limits.max_cells", "243,170,235")


def test_study_with_keeps_the_budget() -> None:
    study = load_study(EXAMPLE)
    with pytest.raises(ConfigError, match=r"limits\.max_time_steps"):
        study_with(study, {"timetable.time_step_s": 1e-6})
    raised = study_with(study, {"limits.max_time_steps": 10**9, "timetable.time_step_s": 1e-3})
    assert raised.timetable.time_step_s == 1e-3


def test_limits_are_left_out_of_a_dumped_study_unless_given() -> None:
    assert "limits" not in load_study(EXAMPLE).model_dump(exclude_none=True)
    given = load_study(EXAMPLE, ["limits.max_trains=500"]).model_dump(exclude_none=True)
    assert yaml.safe_load(yaml.safe_dump(given))["limits"]["max_trains"] == 500


def test_count_formats_huge_figures() -> None:
    assert count(1234567.0) == "1,234,567"
    assert count(1e300) == "1e+300"


def _documented_limits() -> dict[str, tuple[str, str]]:
    text = (Path(__file__).resolve().parents[1] / "docs" / "cli.md").read_text(encoding="utf-8")
    rows = re.findall(r"^\| `limits\.(\w+)` \| ([\d,]+) \| [^|]+ \| ([^|]+) \|$", text, re.M)
    return {key: (default, example.strip()) for key, default, example in rows}


def test_the_readme_states_every_limit_with_its_default() -> None:
    rows = _documented_limits()
    assert set(rows) == set(Limits.model_fields)
    for key, (default, _) in rows.items():
        assert int(default.replace(",", "")) == getattr(DEFAULT_LIMITS, key), key


def test_the_readme_figures_of_the_example_are_its_own() -> None:
    rows = {k: v[1] for k, v in _documented_limits().items()}
    study = load_study(EXAMPLE)
    pl = essize.timetable.plan(study)
    steps = max(round(p.headway_s / study.timetable.time_step_s) for p in study.timetable.periods)
    trains = max(r["trains_in_service"] for r in pl.period_rows)
    per_run = pl.runs.s_m.shape[1]
    assert rows["max_stations"] == f"{len(study.line.stations):,}"
    assert rows["max_periods"] == f"{len(study.timetable.periods):,}"
    assert rows["max_positions_per_run"] == f"{per_run:,}"
    assert rows["max_positions"] == f"{pl.runs.s_m.size:,}"
    assert rows["max_time_steps"] == f"{steps:,}"
    assert rows["max_trains"] == f"{trains:,}"
    subs = len(study.supply.substations) + len(study.supply.ess)
    day = essize.timetable.plan(load_study(EXAMPLE, ["timetable.mode=day"]))
    day_steps, day_cols = essize.timetable._day_shape(
        load_study(EXAMPLE, ["timetable.mode=day"]), day.trips, day.duties)
    cells = max(round(p.headway_s / study.timetable.time_step_s) * r["trains_in_service"]
                * (r["trains_in_service"] + subs)
                for p, r in zip(study.timetable.periods, pl.period_rows, strict=True))
    assert rows["max_cells"] == (f"{cells:,} "
                                 f"({day_steps * day_cols * (day_cols + subs):,} in `day` mode)")
    text = EXAMPLE.read_text(encoding="utf-8")
    digits = max(len(str(abs(v))) for v in _leaves(yaml.safe_load(text))
                 if isinstance(v, int) and not isinstance(v, bool))
    assert rows["max_int_digits"] == f"{digits}"
    assert len(text.encode()) < 10_000
    assert rows["max_file_bytes"] == "< 10 kB"
    depth = _depth(yaml.safe_load(text))
    assert rows["max_yaml_depth"] == f"{depth}"


def _depth(node: object) -> int:
    """YAML levels as essize counts them: the document mapping 1, each key and item one
    more."""
    if isinstance(node, dict):
        return 1 + max((_depth(v) for v in node.values()), default=0)
    if isinstance(node, list):
        return 1 + max((_depth(v) for v in node), default=0)
    return 1


def _leaves(node: object) -> list:
    if isinstance(node, dict):
        return [x for v in node.values() for x in _leaves(v)]
    if isinstance(node, list):
        return [x for v in node for x in _leaves(v)]
    return [node]
