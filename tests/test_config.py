"""Library-level tests of the study configuration (``essize.config``).

Bad studies are built under ``tmp_path`` by editing the bundled paper case one line at a
time; every error test checks the key path, the offending value and the file line of the
problem, not just that *some* error was raised.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from pydantic import ValidationError

from essize.config import (
    Study,
    load_study,
    parse_override,
    read_yaml,
    study_with,
    validate_study,
)
from essize.errors import MISSING, ConfigError, Problem
from tests.helpers import BASE, PAPER, edited, line_of, write

# --------------------------------------------------------------------------------------
# helpers








def load_error(path: Path, overrides: tuple[str, ...] = ()) -> ConfigError:
    with pytest.raises(ConfigError) as info:
        load_study(path, overrides)
    return info.value


def problem_at(exc: ConfigError, path: str) -> Problem:
    found = [p for p in exc.problems if p.path == path]
    assert found, f"no problem at {path!r}; got {[p.path for p in exc.problems]}"
    assert len(found) == 1, found
    return found[0]


def same_value(actual: object, expected: object) -> bool:
    if expected is MISSING:
        return actual is MISSING
    if isinstance(expected, float) and math.isnan(expected):
        return isinstance(actual, float) and math.isnan(actual)
    return type(actual) is type(expected) and actual == expected


# --------------------------------------------------------------------------------------
# the paper case and its SI properties


@pytest.fixture(scope="module")
def paper() -> Study:
    return load_study(PAPER)


def test_paper_case_loads(paper: Study) -> None:
    assert isinstance(paper, Study)
    assert paper.name == "paper-case"
    assert paper.train.cars == 10
    assert paper.train.mass_t == 380.0
    assert paper.run is not None
    assert paper.run.v_max_mps == 18.0
    assert (paper.run.t_o_s, paper.run.t_c_s, paper.run.t_d_s, paper.run.t_s_s) == (
        0.5, 12.5, 35.75, 51.0)
    assert paper.run.convention == "physical"


def test_paper_case_si_properties(paper: Study) -> None:
    assert paper.train.mass_kg == 380000
    assert paper.run.gradient_rad == 0
    assert paper.train.drive_efficiency == pytest.approx(0.96 * 0.9 * 0.9, rel=1e-15)
    assert paper.train.auxiliary_power_w == 0
    assert paper.train.max_electric_brake_force_n == math.inf
    assert paper.train.max_electric_brake_power_w == math.inf
    assert paper.train.has_brake_limit is False
    assert paper.environment.gravity_mps2 == 9.81


def test_gradient_permille_is_converted_to_radians(tmp_path: Path) -> None:
    path = write(tmp_path, edited("  gradient_deg: 0\n", "  gradient_permille: 20\n"))
    study = load_study(path)
    assert study.run.gradient_deg is None
    assert study.run.gradient_permille == 20.0
    assert study.run.gradient_rad == pytest.approx(math.atan(0.02), rel=1e-12)


def test_gradient_deg_is_converted_to_radians(tmp_path: Path) -> None:
    study = load_study(write(tmp_path, edited("  gradient_deg: 0\n", "  gradient_deg: -1.5\n")))
    assert study.run.gradient_rad == pytest.approx(math.radians(-1.5), rel=1e-12)


def test_brake_limits_in_si(tmp_path: Path) -> None:
    text = edited("  auxiliary_power_kw: 0\n", "  auxiliary_power_kw: 12\n"
                  "  max_electric_brake_force_kn: 150\n  max_electric_brake_power_kw: 4000\n")
    train = load_study(write(tmp_path, text)).train
    assert train.auxiliary_power_w == 12000
    assert train.max_electric_brake_force_n == 150000
    assert train.max_electric_brake_power_w == 4000000
    assert train.has_brake_limit is True


def test_models_are_frozen(paper: Study) -> None:
    with pytest.raises(ValidationError, match="frozen"):
        paper.train.mass_t = 1.0  # type: ignore[misc]
    assert paper.train.mass_t == 380.0


# --------------------------------------------------------------------------------------
# values that must be accepted at the edge of their range


@pytest.mark.parametrize(
    ("old", "new", "check"),
    [
        ("  gearbox_efficiency: 0.96\n", "  gearbox_efficiency: 1.0\n",
         lambda s: s.train.gearbox_efficiency == 1.0),
        ("  inverter_efficiency: 0.90\n", "  inverter_efficiency: 1\n",
         lambda s: s.train.inverter_efficiency == 1.0),
        ("  t_d_s: 35.75\n", "  t_d_s: 12.5\n",
         lambda s: s.run.t_c_s == s.run.t_d_s == 12.5),
        ("  t_o_s: 0.5\n", "  t_o_s: 0\n", lambda s: s.run.t_o_s == 0.0),
        ("  mass_t: 380\n", "  mass_t: 380.5\n", lambda s: s.train.mass_kg == 380500.0),
    ],
    ids=["efficiency-1.0", "efficiency-int-1", "t_c-equals-t_d", "t_o-zero", "float-mass"],
)
def test_edge_values_accepted(tmp_path: Path, old: str, new: str, check) -> None:
    assert check(load_study(write(tmp_path, edited(old, new))))


# --------------------------------------------------------------------------------------
# one bad value -> one problem with path, value, expectation and line

# id, old line, new line(s), problem path, offending value, key part of the expectation,
# text of the line the problem must point at
VALUE_ERRORS = [
    ("unknown-key", "  mass_t: 380\n", "  mass_tt: 380\n", "train.mass_tt", 380,
     "did you mean 'mass_t'?", "mass_tt:"),
    ("unknown-top-block", "train:\n", "trian:\n", "trian", MISSING,
     "did you mean 'train'?", "trian:"),
    ("wrong-type-text", "  mass_t: 380\n", "  mass_t: heavy\n", "train.mass_t", "heavy",
     "expected a number", "mass_t:"),
    ("quoted-number", "  mass_t: 380\n", '  mass_t: "380"\n', "train.mass_t", "380",
     "expected a number", "mass_t:"),
    ("bool-as-number", "  mass_t: 380\n", "  mass_t: true\n", "train.mass_t", True,
     "expected a number", "mass_t:"),
    ("mass-zero", "  mass_t: 380\n", "  mass_t: 0\n", "train.mass_t", 0,
     "> 0", "mass_t:"),
    ("mass-negative", "  mass_t: 380\n", "  mass_t: -380\n", "train.mass_t", -380,
     "> 0", "mass_t:"),
    ("mass-nan", "  mass_t: 380\n", "  mass_t: .nan\n", "train.mass_t", math.nan,
     "finite", "mass_t:"),
    ("v_max-inf", "  v_max_mps: 18\n", "  v_max_mps: .inf\n", "run.v_max_mps", math.inf,
     "finite", "v_max_mps:"),
    ("cars-fraction", "  cars: 10\n", "  cars: 2.5\n", "train.cars", 2.5,
     "whole number", "cars:"),
    ("cars-zero", "  cars: 10\n", "  cars: 0\n", "train.cars", 0, ">= 1", "cars:"),
    ("efficiency-zero", "  gearbox_efficiency: 0.96\n", "  gearbox_efficiency: 0\n",
     "train.gearbox_efficiency", 0, "> 0", "gearbox_efficiency:"),
    ("efficiency-above-one", "  motor_efficiency: 0.90\n", "  motor_efficiency: 1.01\n",
     "train.motor_efficiency", 1.01, "<= 1", "motor_efficiency:"),
    ("v_max-zero", "  v_max_mps: 18\n", "  v_max_mps: 0\n", "run.v_max_mps", 0,
     "> 0", "v_max_mps:"),
    ("v_max-negative", "  v_max_mps: 18\n", "  v_max_mps: -18\n", "run.v_max_mps", -18,
     "> 0", "v_max_mps:"),
    ("t_c-after-t_d", "  t_c_s: 12.5\n", "  t_c_s: 40\n", "run", MISSING,
     "t_o_s < t_c_s <= t_d_s < t_s_s; got t_o_s=0.5, t_c_s=40.0", "run:"),
    ("t_o-equals-t_c", "  t_o_s: 0.5\n", "  t_o_s: 12.5\n", "run", MISSING,
     "t_o_s=12.5, t_c_s=12.5", "run:"),
    ("t_d-equals-t_s", "  t_d_s: 35.75\n", "  t_d_s: 51\n", "run", MISSING,
     "t_d_s=51.0, t_s_s=51.0", "run:"),
    ("both-gradients", "  gradient_deg: 0\n", "  gradient_deg: 0\n  gradient_permille: 20\n",
     "run", MISSING, "gradient_deg or gradient_permille, not both", "run:"),
    ("gradient-too-steep", "  gradient_deg: 0\n", "  gradient_deg: 60\n", "run.gradient_deg",
     60, "< 45", "gradient_deg:"),
    ("bad-convention", "  t_s_s: 51\n", "  t_s_s: 51\n  convention: papper\n",
     "run.convention", "papper", "'physical'", "convention:"),
    ("block-not-mapping", "environment:\n  air_density_kgpm3: 1.225\n  gravity_mps2: 9.81\n",
     "environment: 5\n", "environment", 5, "mapping", "environment:"),
]


@pytest.mark.parametrize(
    ("old", "new", "path", "value", "expected", "needle"),
    [case[1:] for case in VALUE_ERRORS],
    ids=[case[0] for case in VALUE_ERRORS],
)
def test_bad_value_reported_with_path_value_and_line(
    tmp_path: Path, old: str, new: str, path: str, value: object, expected: str, needle: str
) -> None:
    text = edited(old, new)
    study_file = write(tmp_path, text)
    exc = load_error(study_file)
    problem = problem_at(exc, path)
    assert same_value(problem.value, value), problem
    assert expected in problem.expected
    assert problem.line == line_of(text, needle)
    assert problem.source == str(study_file)
    # the rendered message carries the same facts
    message = str(exc)
    assert path in message
    assert f"line {problem.line}" in message
    assert expected in message
    if value is not MISSING:
        assert f"= {value!r}" in message
    assert exc.study == str(study_file)


def test_unknown_key_also_reports_the_missing_real_key(tmp_path: Path) -> None:
    text = edited("  mass_t: 380\n", "  mass_tt: 380\n")
    exc = load_error(write(tmp_path, text))
    assert {p.path for p in exc.problems} == {"train.mass_t", "train.mass_tt"}
    missing = problem_at(exc, "train.mass_t")
    assert missing.expected == "required key is missing"
    assert missing.line == line_of(text, "train:")
    unknown = problem_at(exc, "train.mass_tt")
    assert "expected one of: " in unknown.expected
    assert "mass_t, " in unknown.expected


def test_unknown_key_without_near_miss_has_no_suggestion(tmp_path: Path) -> None:
    text = edited("  cars: 10\n", "  cars: 10\n  zzzzzz: 1\n")
    problem = problem_at(load_error(write(tmp_path, text)), "train.zzzzzz")
    assert "did you mean" not in problem.expected
    assert problem.expected.startswith("unknown key")
    assert problem.line == line_of(text, "zzzzzz:")


@pytest.mark.parametrize("key", ["float", "none"])
def test_unknown_key_named_like_a_type_keeps_its_path(tmp_path: Path, key: str) -> None:
    # the key path must name the key the user wrote, whatever its name
    text = edited("  cars: 10\n", f"  cars: 10\n  {key}: 1\n")
    exc = load_error(write(tmp_path, text))
    problem = problem_at(exc, f"train.{key}")
    assert problem.expected.startswith("unknown key")
    assert problem.line == line_of(text, f"{key}:")


def test_several_problems_reported_together(tmp_path: Path) -> None:
    text = BASE
    for old, new in [("  mass_t: 380\n", "  mass_t: -1\n"),
                     ("  gearbox_efficiency: 0.96\n", "  gearbox_efficiency: 1.5\n"),
                     ("  v_max_mps: 18\n", "  v_max_mps: fast\n"),
                     ("  gravity_mps2: 9.81\n", "  gravity_mps2: .nan\n"),
                     ("  drag_coefficient: 0.5\n", "  drag_coefficient: 0.5\n  colour: red\n")]:
        assert text.count(old) == 1
        text = text.replace(old, new)
    exc = load_error(write(tmp_path, text))
    assert len(exc.problems) == 5
    assert {p.path for p in exc.problems} == {
        "train.mass_t", "train.gearbox_efficiency", "run.v_max_mps",
        "environment.gravity_mps2", "train.colour"}
    for p in exc.problems:
        key = p.path.rsplit(".", 1)[-1]
        assert p.line == line_of(text, f"{key}:"), p
    message = str(exc)
    assert "5 problems" in message
    assert message.count("\n  - ") == 5


# --------------------------------------------------------------------------------------
# file-level problems


def test_missing_file(tmp_path: Path) -> None:
    missing = tmp_path / "nope.yaml"
    exc = load_error(missing)
    assert len(exc.problems) == 1
    problem = exc.problems[0]
    assert problem.path == ""
    assert problem.value == str(missing)
    assert problem.expected == "file not found"
    assert problem.line is None
    assert "nope.yaml" in str(exc)
    assert "file not found" in str(exc)


def test_folder_instead_of_file(tmp_path: Path) -> None:
    exc = load_error(tmp_path)
    assert exc.problems[0].value == str(tmp_path)
    assert "cannot read" in exc.problems[0].expected


@pytest.mark.parametrize(
    ("text", "line", "what"),
    [
        ("name: x\ntrain:\n  cars: 10\n   mass_t: 380\n", 4, "mapping values are not allowed"),
        ("name: x\n\tdescription: y\n", 2, "cannot start any token"),
        ("name: x\ntrain: {cars: 10\n", 3, "expected ',' or '}'"),
        ('name: !!python/object/apply:os.system ["echo hi"]\n', 1, "constructor"),
    ],
    ids=["bad-indent", "tab", "unclosed-flow", "python-tag"],
)
def test_yaml_syntax_error_with_line(tmp_path: Path, text: str, line: int, what: str) -> None:
    study_file = write(tmp_path, text)
    exc = load_error(study_file)
    assert len(exc.problems) == 1
    problem = exc.problems[0]
    assert problem.path == ""
    assert problem.line == line
    assert problem.source == str(study_file)
    assert "YAML syntax error" in problem.expected
    assert what in problem.expected
    assert f"line {line}" in str(exc)


def test_duplicate_key_with_line(tmp_path: Path) -> None:
    text = edited("  mass_t: 380\n", "  mass_t: 380\n  mass_t: 381\n")
    study_file = write(tmp_path, text)
    exc = load_error(study_file)
    assert len(exc.problems) == 1
    problem = exc.problems[0]
    assert problem.path == "train.mass_t"
    assert "duplicate key" in problem.expected
    assert problem.line == line_of(text, "mass_t:", occurrence=2)
    assert problem.source == str(study_file)
    assert f"train.mass_t ({study_file}, line {problem.line})" in str(exc)


def test_duplicate_top_level_block(tmp_path: Path) -> None:
    text = BASE + "environment:\n  gravity_mps2: 9.8\n"
    exc = load_error(write(tmp_path, text))
    problem = problem_at(exc, "environment")
    assert "duplicate key" in problem.expected
    assert problem.line == line_of(text, "environment:", occurrence=2)


@pytest.mark.parametrize(
    ("text", "type_name"),
    [("- train\n- run\n", "list"), ("just some text\n", "str"), ("42\n", "int"),
     ("", "NoneType"), ("# only a comment\n", "NoneType")],
    ids=["list", "text", "number", "empty", "comment-only"],
)
def test_top_level_not_a_mapping(tmp_path: Path, text: str, type_name: str) -> None:
    study_file = write(tmp_path, text)
    exc = load_error(study_file)
    assert len(exc.problems) == 1
    problem = exc.problems[0]
    assert problem.path == ""
    assert problem.value == type_name
    assert problem.line == 1
    assert "YAML mapping" in problem.expected
    assert "line 1): the study must be a YAML mapping" in str(exc)


def test_read_yaml_records_key_lines(tmp_path: Path) -> None:
    data, lines = read_yaml(write(tmp_path, BASE))
    assert data["train"]["mass_t"] == 380
    assert lines[("train", "mass_t")] == line_of(BASE, "mass_t:")
    assert lines[("run",)] == line_of(BASE, "run:")


# --------------------------------------------------------------------------------------
# --set overrides


def test_override_applies(tmp_path: Path) -> None:
    study = load_study(PAPER, ["train.mass_t=760"])
    assert study.train.mass_t == 760.0
    assert study.train.mass_kg == 760000.0
    assert load_study(PAPER).train.mass_t == 380.0  # the file is untouched


def test_later_override_wins_and_several_apply() -> None:
    study = load_study(PAPER, ["train.mass_t=500", "train.mass_t=760", "run.convention=paper",
                               "environment.gravity_mps2=9.80665"])
    assert study.train.mass_t == 760.0
    assert study.run.convention == "paper"
    assert study.environment.gravity_mps2 == 9.80665


@pytest.mark.parametrize(
    "overrides",
    [["run.gradient_permille=20"], ["run.gradient_deg=null", "run.gradient_permille=20"],
     ["run.gradient_deg=3", "run.gradient_permille=20"]],
    ids=["replaces-deg", "clear-then-set", "last-spelling-wins"],
)
def test_override_can_replace_gradient_form(overrides: list[str]) -> None:
    # an override of one spelling of the gradient replaces the other spelling
    study = load_study(PAPER, overrides)
    assert study.run.gradient_deg is None
    assert study.run.gradient_permille == 20.0
    assert study.run.gradient_rad == pytest.approx(math.atan(0.02), rel=1e-12)


def test_override_replacing_permille_with_degrees(tmp_path: Path) -> None:
    text = edited("  gradient_deg: 0\n", "  gradient_permille: 20\n")
    study = load_study(write(tmp_path, text), ["run.gradient_deg=1"])
    assert study.run.gradient_permille is None
    assert study.run.gradient_rad == pytest.approx(math.radians(1.0), rel=1e-12)


def test_file_with_both_gradients_still_rejected_with_unrelated_override(
        tmp_path: Path) -> None:
    text = edited("  gradient_deg: 0\n", "  gradient_deg: 0\n  gradient_permille: 20\n")
    exc = load_error(write(tmp_path, text), ("train.mass_t=760",))
    problem = problem_at(exc, "run")
    assert "not both" in problem.expected
    assert problem.line == line_of(text, "run:")


def test_unknown_override_key_has_source_set() -> None:
    exc = load_error(PAPER, ("train.mass_tt=760",))
    problem = problem_at(exc, "train.mass_tt")
    assert problem.source == "--set"
    assert problem.line is None
    assert "did you mean 'mass_t'?" in problem.expected
    assert "train.mass_tt = 760 (--set)" in str(exc)


@pytest.mark.parametrize(
    ("text", "path"),
    [("train.mass_t", "train.mass_t"), ("=5", "=5"), ("a..b=1", "a..b"), (".a=1", ".a"),
     ("a.=1", "a."), ("", "")],
    ids=["no-equals", "no-key", "empty-part", "leading-dot", "trailing-dot", "empty"],
)
def test_bad_override_syntax(text: str, path: str) -> None:
    with pytest.raises(ConfigError, match=r"dotted\.key=value") as info:
        parse_override(text)
    problem = info.value.problems[0]
    assert problem.source == "--set"
    assert problem.path == path
    # and the same through load_study, which also names the study
    exc = load_error(PAPER, (text,))
    assert exc.problems[0].source == "--set"
    assert "dotted.key=value" in str(exc)
    assert exc.study == str(PAPER)


def test_override_value_not_yaml() -> None:
    with pytest.raises(ConfigError) as info:
        parse_override("train.mass_t=[380")
    problem = info.value.problems[0]
    assert problem.path == "train.mass_t"
    assert problem.value == "[380"
    assert problem.source == "--set"
    assert "YAML value" in problem.expected


@pytest.mark.parametrize(
    ("text", "expected"),
    [("train.mass_t=760", (("train", "mass_t"), 760)),
     (" run.convention = paper ", (("run", "convention"), "paper")),
     ("name=a=b", (("name",), "a=b")),
     ("run.gradient_deg=", (("run", "gradient_deg"), None)),
     ("train.mass_t='760'", (("train", "mass_t"), "760"))],
    ids=["number", "spaces", "equals-in-value", "empty-value", "quoted"],
)
def test_parse_override(text: str, expected: tuple) -> None:
    assert parse_override(text) == expected


def test_override_into_scalar() -> None:
    exc = load_error(PAPER, ("train.mass_t.x=1",))
    assert len(exc.problems) == 1
    problem = exc.problems[0]
    assert problem.path == "train.mass_t"
    assert problem.value == 380
    assert problem.source == "--set"
    assert "mapping" in problem.expected


@pytest.mark.parametrize(
    ("text", "path", "value", "expected"),
    [("train.cars=2.5", "train.cars", 2.5, "whole number"),
     ("train.mass_t=heavy", "train.mass_t", "heavy", "expected a number"),
     ('train.mass_t="380"', "train.mass_t", "380", "expected a number"),
     ("train.mass_t=.nan", "train.mass_t", math.nan, "finite"),
     ("train.mass_t=0", "train.mass_t", 0, "> 0"),
     ("train.inverter_efficiency=1.01", "train.inverter_efficiency", 1.01, "<= 1"),
     ("run.t_c_s=40", "run", MISSING, "t_c_s=40.0"),
     ("run.gradient_permille=1000", "run.gradient_permille", 1000, "< 1000")],
    ids=["fraction-cars", "text", "quoted", "nan", "zero", "efficiency", "times",
         "permille-range"],
)
def test_override_value_validated(text: str, path: str, value: object, expected: str) -> None:
    exc = load_error(PAPER, (text,))
    problem = problem_at(exc, path)
    assert same_value(problem.value, value), problem
    assert expected in problem.expected
    if path == "run":  # a cross-key check the override broke: the file's block, with --set
        assert problem.source.endswith("paper-case.yaml with --set")
        assert problem.line is not None
    else:
        assert problem.source == "--set"
        assert problem.line is None
    assert f"{path}" in str(exc)
    assert "--set" in str(exc)


def test_file_and_override_problems_reported_together(tmp_path: Path) -> None:
    text = edited("  mass_t: 380\n", "  mass_t: -1\n")
    exc = load_error(write(tmp_path, text), ("train.cars=2.5",))
    assert len(exc.problems) == 2
    file_problem = problem_at(exc, "train.mass_t")
    assert file_problem.line == line_of(text, "mass_t:")
    assert file_problem.source.endswith("study.yaml")
    set_problem = problem_at(exc, "train.cars")
    assert set_problem.source == "--set"


def test_all_bad_overrides_reported_together() -> None:
    exc = load_error(PAPER, ("train.mass_t", "a..b=1", "train.mass_t.x=1"))
    assert len(exc.problems) == 3
    assert all(p.source == "--set" for p in exc.problems)


def test_validate_study_does_not_mutate_input(tmp_path: Path) -> None:
    data, lines = read_yaml(write(tmp_path, BASE))
    study = validate_study(data, overrides=["train.mass_t=760"], lines=lines)
    assert study.train.mass_t == 760.0
    assert data["train"]["mass_t"] == 380


def test_validate_study_reports_dict_source() -> None:
    with pytest.raises(ConfigError, match=r"invalid study <dict>: train = 'x'") as info:
        validate_study({"train": "x"})
    assert info.value.problems[0].source == "<dict>"


def test_override_can_add_a_missing_block(tmp_path: Path) -> None:
    text = BASE[: BASE.index("run:\n")]
    study_file = write(tmp_path, text)
    assert load_study(study_file).run is None
    exc = load_error(study_file, ("run.v_max_mps=18",))
    # the new run block lacks its times: reported as missing keys
    assert {"run.t_o_s", "run.t_c_s", "run.t_d_s", "run.t_s_s"} <= {p.path
                                                                     for p in exc.problems}


# --------------------------------------------------------------------------------------
# study_with


def test_study_with_returns_validated_copy(paper: Study) -> None:
    variant = study_with(paper, {"train.mass_t": 760, "run.v_max_mps": 22.0})
    assert isinstance(variant, Study)
    assert variant is not paper
    assert variant.train.mass_kg == 760000.0
    assert variant.run.v_max_mps == 22.0
    assert paper.train.mass_t == 380.0
    assert paper.run.v_max_mps == 18.0
    # everything else is carried over
    assert variant.train.gear_ratio == paper.train.gear_ratio
    assert variant.name == paper.name
    assert variant.environment == paper.environment


@pytest.mark.parametrize("changes", [
    {"supply.ess": [{"site": "Museum", "energy_kwh": 5.0, "power_kw": 500.0,
                     "charge_above_v": 810.0, "discharge_below_v": 780.0}],
     "sizing": None},
    {"train.mass_t": 300.0},
    {"train.preset": "lu-2009-stock"},
    {"sizing.technologies": [{"preset": "li-ion"}]},
    {"timetable.mode": "day", "scenarios": None},
])
def test_study_with_validates_what_it_changes_as_a_whole_study_would(changes) -> None:
    """study_with validates again only the top-level blocks its changes touch and hands
    the others to the validation as the models they are: the result equals the study
    validated whole from its dump with the changes applied, and an untouched block is
    the very same object (a list block: the same entries)."""
    from essize.config.overrides import set_path
    from essize.config.presets import resolve_presets

    metro = load_study(Path(__file__).parents[1] / "configs" / "example-metro.yaml")
    variant = study_with(metro, changes)
    data = metro.model_dump(exclude_none=True)
    if "train.preset" in changes:
        data["train"] = {}
    for key, value in changes.items():
        assert set_path(data, tuple(key.split(".")), value, source="change") is None
    whole = Study.model_validate(resolve_presets(data))
    assert variant == whole
    assert variant.model_dump() == whole.model_dump()
    touched = {key.split(".")[0] for key in changes}
    for name in ("line", "train", "timetable", "supply", "sizing", "scenarios"):
        if name not in touched:
            mine, theirs = getattr(variant, name), getattr(metro, name)
            if isinstance(theirs, list):    # a new list of the same models
                assert all(a is b for a, b in zip(mine, theirs, strict=True)), name
            else:
                assert mine is theirs, name


def test_study_with_no_changes_is_equal(paper: Study) -> None:
    assert study_with(paper, {}) == paper


def test_study_with_none_clears_a_key(paper: Study) -> None:
    variant = study_with(paper, {"run.gradient_deg": None})
    assert variant.run.gradient_deg is None
    assert variant.run.gradient_rad == 0.0


def test_study_with_other_gradient_spelling(paper: Study) -> None:
    variant = study_with(paper, {"run.gradient_permille": 20})
    assert variant.run.gradient_deg is None
    assert variant.run.gradient_rad == pytest.approx(math.atan(0.02), rel=1e-12)
    assert paper.run.gradient_deg == 0.0


@pytest.mark.parametrize(
    ("value", "check"),
    [("yes", "yes"), ("123", "123"), ("a: b", "a: b"), ("x #c", "x #c"), ("", "")],
    ids=["yes", "digits", "colon", "hash", "empty"],
)
def test_study_with_keeps_text_as_text(paper: Study, value: str, check: str) -> None:
    assert study_with(paper, {"name": value}).name == check


def test_study_with_numpy_scalar(paper: Study) -> None:
    # sweeps naturally iterate over numpy arrays; a numpy float is a float
    for mass in np.linspace(350.0, 760.0, 3):
        assert study_with(paper, {"train.mass_t": mass}).train.mass_t == float(mass)


@pytest.mark.parametrize(
    ("changes", "path", "expected"),
    [({"train.mass_t": -1}, "train.mass_t", "> 0"),
     ({"train.mass_t": math.nan}, "train.mass_t", "finite"),
     ({"train.gearbox_efficiency": 1.5}, "train.gearbox_efficiency", "<= 1"),
     ({"train.cars": 2.5}, "train.cars", "whole number"),
     ({"train.mass_tt": 1}, "train.mass_tt", "did you mean 'mass_t'?"),
     ({"run.t_s_s": 30.0}, "run", "t_o_s < t_c_s <= t_d_s < t_s_s"),
     ({"run.gradient_deg": 45.0}, "run.gradient_deg", "< 45"),
     ({"train.mass_t.x": 1}, "train.mass_t", "mapping")],
    ids=["negative-mass", "nan", "efficiency", "fraction", "unknown", "times", "steep",
         "into-scalar"],
)
def test_study_with_rejects_impossible(paper: Study, changes: dict, path: str,
                                       expected: str) -> None:
    with pytest.raises(ConfigError) as info:
        study_with(paper, changes)
    problem = problem_at(info.value, path)
    assert expected in problem.expected
    assert "paper-case" in str(info.value)


def test_file_error_with_unrelated_override_keeps_its_line(tmp_path: Path) -> None:
    text = PAPER.read_text().replace("t_c_s: 12.5", "t_c_s: 40")
    study_file = write(tmp_path, text)
    exc = load_error(study_file, ("run.convention=paper",))
    problem = problem_at(exc, "run")
    assert problem.line == line_of(text, "run:")
    assert problem.source == f"{study_file} with --set"


def test_changing_the_train_preset_switches_the_whole_train() -> None:
    """study_with(..., {"train.preset": X}) starts the train from preset X (the study's
    resolved keys of the old preset do not stay)."""
    from essize.config import study_with
    from tests.helpers_line import three_station_data

    data = three_station_data()
    data["train"] = {"preset": "lu-2009-stock", "mass_t": 150.0}
    study = validate_study(data)
    assert study.train.mass_t == 150.0
    again = study_with(study, {"train.preset": "lu-2009-stock"})
    assert again.train.mass_t == 197.3                    # the preset's tare, not 150
    heavier = study_with(study, {"train.preset": "lu-2009-stock", "train.mass_t": 210.0})
    assert heavier.train.mass_t == 210.0
