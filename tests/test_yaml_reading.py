"""The study's YAML read safely: nesting deeper than the limit, more nodes than the limit once
aliases are expanded (alias bombs), recursive aliases, integers of too many digits, lone
surrogates, YAML 1.2 number forms and non-finite numbers. Each bad input is a ConfigError
naming the key (exit 2 on the command line, no traceback); the limits hold before a tree is
built (checked by memory, not by time). The batch inputs (grids, cases, --set lists, --vary
ranges) are read as the study is.
"""

from __future__ import annotations

import math
import tracemalloc
from pathlib import Path

import pytest
from typer.testing import CliRunner

from essize import config
from essize.cli import app
from essize.config import (
    MAX_INT_DIGITS,
    MAX_YAML_DEPTH,
    MAX_YAML_NODES,
    apply_overrides,
    load_study,
    load_yaml_text,
    parse_override,
    parse_yaml_value,
    reading,
)
from essize.config.reading import yaml_limits
from essize.errors import ConfigError
from tests.helpers import BASE, PAPER, assert_usage_error, edited, line_of, write

runner = CliRunner()

def yaml_error(text: str) -> ConfigError:
    with pytest.raises(ConfigError) as info:
        load_yaml_text(text, "s.yaml")
    return info.value


def bomb(levels: int) -> str:
    """An alias bomb ("billion laughs"): level k is a list of ten aliases of level k-1."""
    lines = ["a0: &a0 [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]"]
    lines += [f"a{k}: &a{k} [" + ", ".join([f"*a{k - 1}"] * 10) + "]"
              for k in range(1, levels + 1)]
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------------------
# nesting deeper than the limit is refused at the key where it goes too deep


def test_deep_nesting_is_a_keyed_error(tmp_path: Path) -> None:
    study = write(tmp_path, edited("  cars: 10\n", "  cars: " + "[" * 500 + "]" * 500 + "\n"))
    with pytest.raises(ConfigError) as info:
        load_study(study)
    (problem,) = info.value.problems
    assert problem.path == "train.cars.0.0...."
    assert problem.line == line_of(BASE, "  cars: 10")
    assert f"deeper than {MAX_YAML_DEPTH} levels" in problem.expected
    assert_usage_error(runner.invoke(app, ["validate", str(study)]), "train.cars",
                       "deeper than 64 levels", f"line {problem.line}")


def test_nesting_at_the_depth_limit_is_read() -> None:
    # the root mapping is level 1, its key's value level 2: 62 lists more make 64 levels
    data, _ = load_yaml_text("a: " + "[" * 62 + "1" + "]" * 62, "s.yaml")
    inner = data["a"]
    for _ in range(61):
        inner = inner[0]
    assert inner == [1]
    problem = yaml_error("a: " + "[" * 63 + "1" + "]" * 63).problems[0]
    assert "deeper than 64 levels" in problem.expected


def test_nesting_too_deep_once_an_alias_is_expanded_is_refused() -> None:
    text = "a: &a " + "[" * 40 + "]" * 40 + "\nb: " + "[" * 30 + "*a" + "]" * 30 + "\n"
    (problem,) = yaml_error(text).problems
    assert "once the alias *a is expanded" in problem.expected
    assert problem.line == 2


def test_deep_set_value_and_long_set_key_are_refused() -> None:
    with pytest.raises(ConfigError) as info:
        parse_override("train.cars=" + "[" * 500 + "]" * 500)
    assert info.value.problems[0].path == "train.cars.0.0...."
    assert info.value.problems[0].source == "--set"
    with pytest.raises(ConfigError) as info:
        parse_override(".".join(["a"] * 500) + "=1")
    assert "a key of at most 64 parts" in info.value.problems[0].expected


# --------------------------------------------------------------------------------------
# an alias bomb is refused at the alias that passes the node limit, in little memory;
# aliases within the limit are read, each a copy of its own


@pytest.mark.parametrize("levels", [7, 9])
def test_alias_bomb_is_refused_in_little_memory(tmp_path: Path, levels: int) -> None:
    study = write(tmp_path, BASE + bomb(levels))
    tracemalloc.start()
    try:
        with pytest.raises(ConfigError) as info:
            load_study(study)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    (problem,) = info.value.problems
    assert f"more than {MAX_YAML_NODES:,} nodes" in problem.expected
    # the study and levels 0-3 make about 12,500 nodes and each alias in level 4 adds
    # 11,111 (level 3's expanded size): the eighth (a4.7) passes 100,000
    assert problem.path == "a4.7"
    assert problem.line == BASE.count("\n") + 5
    assert peak < 5 * 2**20, f"{peak:,} bytes"   # GBs before the fix


def test_alias_bomb_in_a_study_or_a_set_value_is_refused(tmp_path: Path) -> None:
    study = write(tmp_path, BASE + bomb(8))
    assert_usage_error(runner.invoke(app, ["validate", str(study)]), "a4.7",
                       "100,000 nodes", "--set limits.max_yaml_nodes=N")
    levels = ["&x0 [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]"]
    levels += [f"&x{k} [" + ", ".join([f"*x{k - 1}"] * 10) + "]" for k in range(1, 8)]
    value = "[" + ", ".join(levels) + "]"
    with pytest.raises(ConfigError) as info:
        parse_override("train.cars=" + value)
    assert "100,000 nodes" in info.value.problems[0].expected


def test_yaml_limits_can_be_raised_or_lowered(monkeypatch: pytest.MonkeyPatch) -> None:
    text = "a: &a [1, 2, 3]\nb: [*a, *a]\n"    # 16 nodes once expanded; 14 after b.1
    assert load_yaml_text(text, "s.yaml")[0]["b"] == [[1, 2, 3], [1, 2, 3]]
    with yaml_limits(max_yaml_nodes=13):
        (problem,) = yaml_error(text).problems
    assert problem.expected.startswith("YAML expands to more than 13 nodes")
    assert problem.path == "b.1"
    assert load_yaml_text(text, "s.yaml")[0]["a"] == [1, 2, 3]   # the block ended
    monkeypatch.setattr(reading, "MAX_YAML_NODES", 16)     # for the process
    monkeypatch.setattr(reading, "MAX_YAML_DEPTH", 4)      # the mapping, b, b.0, b.0.0
    assert load_yaml_text(text, "s.yaml")[0]["a"] == [1, 2, 3]
    with pytest.raises(ConfigError) as info:
        parse_yaml_value("[[1]]", "b.c")             # the key's two parts count
    assert info.value.problems[0].expected.startswith("YAML nested deeper than 4 levels")
    assert parse_yaml_value("[1]", "b.c") == [1]
    with pytest.raises(TypeError, match="unknown YAML limits"), yaml_limits(max_nodes=3):
        pass


def test_set_raises_the_yaml_limits_the_study_is_read_under(tmp_path: Path) -> None:
    text = BASE + "".join(f"x_{line}\n" for line in bomb(4).splitlines())
    study = write(tmp_path, text)
    assert_usage_error(runner.invoke(app, ["validate", str(study)]), "100,000 nodes",
                       "--set limits.max_yaml_nodes=N")
    raised = runner.invoke(app, ["validate", str(study), "--set", "limits.max_yaml_nodes=2e5"])
    # read under the raised limit: what is left is the unknown keys, not the YAML limit
    assert_usage_error(raised, "x_a0", "unknown key")
    assert "nodes" not in raised.stderr
    # a limit that is not a count is reported at its key, and the default applies
    assert_usage_error(runner.invoke(app, ["validate", str(study), "--set",
                                           "limits.max_yaml_nodes=0"]), "100,000 nodes")
    low = runner.invoke(app, ["validate", str(PAPER), "--set", "limits.max_file_bytes=10"])
    assert_usage_error(low, "a file of at most 10 bytes", "limits.max_file_bytes")


def test_recursive_alias_is_refused() -> None:
    (problem,) = yaml_error("a: &x [1, *x]\n").problems
    assert problem.path == "a.1"
    assert "refers to its own anchor" in problem.expected


def test_aliases_within_the_limit_are_read_and_unshared() -> None:
    data, lines = load_yaml_text("a: &s {name: A, km: 0}\nb: [*s, *s]\n", "s.yaml")
    assert data == {"a": {"name": "A", "km": 0},
                    "b": [{"name": "A", "km": 0}, {"name": "A", "km": 0}]}
    changed, _ = apply_overrides(data, ["b.1.name=B"])   # one place, not every alias
    assert [s["name"] for s in changed["b"]] == ["A", "B"]
    assert changed["a"]["name"] == "A"
    assert lines[("a", "name")] == 1
    assert lines[("b", "1")] == 2


def test_merge_keys_still_read() -> None:
    data, _ = load_yaml_text("b: &b {x: 1, y: 1}\nc: {<<: *b, y: 2}\n", "s.yaml")
    assert data["c"] == {"x": 1, "y": 2}


def test_lone_surrogate_refused_at_the_key() -> None:
    (problem,) = yaml_error('name: "a\\ud800"\n').problems
    assert problem.path == "name"
    assert problem.expected == ("a text that can be written as UTF-8 (it holds the lone "
                                "surrogate \\ud800)")
    (problem,) = yaml_error('a: {"\\udcff": 1}\n').problems
    assert problem.path == "a.\\udcff"


# --------------------------------------------------------------------------------------
# an integer of more digits than the limit is refused before Python converts it


def test_huge_integer_is_refused_at_its_key(tmp_path: Path) -> None:
    study = write(tmp_path, edited("  mass_t: 380\n", "  mass_t: " + "9" * 5000 + "\n"))
    with pytest.raises(ConfigError) as info:
        load_study(study)
    (problem,) = info.value.problems
    assert problem.path == "train.mass_t"
    assert problem.line == line_of(BASE, "mass_t:")
    assert problem.expected.startswith(f"expected a number of at most {MAX_INT_DIGITS} digits")
    assert "5,000" in problem.expected
    assert_usage_error(runner.invoke(app, ["validate", str(study)]), "train.mass_t",
                       "at most 30 digits")
    result = runner.invoke(app, ["validate", str(PAPER), "--set", "train.mass_t=" + "9" * 5000])
    assert_usage_error(result, "train.mass_t", "(--set)", "at most 30 digits")


def test_integer_limit_counts_digits_only() -> None:
    assert parse_yaml_value("-" + "1" * MAX_INT_DIGITS, "k") == -int("1" * MAX_INT_DIGITS)
    assert parse_yaml_value("1_000_000", "k") == 1_000_000
    with pytest.raises(ConfigError) as info:
        parse_yaml_value("1" * (MAX_INT_DIGITS + 1), "k")
    assert "at most 30 digits" in info.value.problems[0].expected
    problem = yaml_error("a:\n  ? " + "9" * 5000 + "\n  : 1\n").problems[0]    # as a key, too
    assert "at most 30 digits" in problem.expected
    problem = yaml_error("a: 2026-13-45\n").problems[0]               # a date that is none
    assert problem.path == "a"
    assert problem.expected == "cannot read the value (month must be in 1..12)"


# --------------------------------------------------------------------------------------
# YAML 1.2 number forms (1e3) are numbers; non-finite numbers are refused with why


def test_yaml12_float_forms_are_read_as_numbers(tmp_path: Path) -> None:
    data, _ = load_yaml_text("x: [1e3, 1e-9, -2.5E+4, 1.0e3, 2E2, .5e1, 1.5, 12, 1_000, "
                             "'1e3', 1e, e3]\n", "s.yaml")
    assert data["x"] == [1000.0, 1e-9, -25000.0, 1000.0, 200.0, 5.0, 1.5, 12, 1000,
                         "1e3", "1e", "e3"]
    assert [type(v) for v in data["x"][:6]] == [float] * 6
    study = load_study(write(tmp_path, edited("  mass_t: 380\n", "  mass_t: 3.9e2\n")),
                       ["train.gear_ratio=6e0"])
    assert study.train.mass_t == 390.0
    assert study.train.gear_ratio == 6.0


@pytest.mark.parametrize(("text", "shown"), [("1e999", math.inf), (".inf", math.inf),
                                             ("-.inf", -math.inf), ("nan", "nan"),
                                             ("NaN", "NaN")])
def test_non_finite_numbers_are_refused_with_the_reason(
        tmp_path: Path, text: str, shown: object) -> None:
    study = write(tmp_path, edited("  mass_t: 380\n", f"  mass_t: {text}\n"))
    with pytest.raises(ConfigError) as info:
        load_study(study)
    (problem,) = info.value.problems
    assert problem.path == "train.mass_t"
    assert problem.value == shown
    assert problem.line == line_of(BASE, "mass_t:")
    assert problem.expected.startswith("not a finite number")
    result = runner.invoke(app, ["validate", str(PAPER), "--set", f"train.mass_t={text}"])
    assert_usage_error(result, "train.mass_t", "(--set)", "not a finite number")


def test_nan_as_a_name_stays_text(tmp_path: Path) -> None:
    study = load_study(PAPER, ["name=nan"])
    assert study.name == "nan"


# --------------------------------------------------------------------------------------
# the batch inputs read as the study is: grids, cases, --set lists, --vary ranges


def test_batch_inputs_read_yaml12_float_forms(tmp_path: Path) -> None:
    from essize.sensitivity import parse_vary
    from essize.sweep import variants_from_cases, variants_from_grid, variants_from_sets

    grid = tmp_path / "grid.yaml"
    grid.write_text("train.mass_t: [1e2, 2.5E+2]\n", encoding="utf-8")
    assert variants_from_grid(grid) == [{"train.mass_t": 100.0}, {"train.mass_t": 250.0}]
    cases = tmp_path / "cases.csv"
    cases.write_text("train.mass_t\n1e2\n", encoding="utf-8")
    assert variants_from_cases(cases) == [{"train.mass_t": 100.0}]
    assert variants_from_sets(["train.mass_t=1e2,2e2"]) == [{"train.mass_t": 100.0},
                                                           {"train.mass_t": 200.0}]
    assert parse_vary(["train.mass_t=1.8e2:2.2e2"]) == {"train.mass_t": (180.0, 220.0)}
    # a non-finite value is read (inf), and its variant fails at validation, with the reason
    cases.write_text("train.mass_t\n1e2\n1e999\n", encoding="utf-8")
    inf = variants_from_cases(cases)[1]["train.mass_t"]
    assert math.isinf(inf)
    with pytest.raises(ConfigError, match="not a finite number"):
        config.study_with(config.load_study(PAPER), {"train.mass_t": inf})


def test_grid_file_is_read_under_the_yaml_limits(tmp_path: Path) -> None:
    from essize.sweep import variants_from_grid

    grid = tmp_path / "grid.yaml"
    grid.write_text("train.mass_t: " + "[" * 500 + "]" * 500 + "\n", encoding="utf-8")
    with pytest.raises(ConfigError, match="nest"):
        variants_from_grid(grid)
