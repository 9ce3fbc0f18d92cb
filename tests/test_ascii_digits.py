"""List indices in ``--set`` keys and clock times are read in the digits 0-9 only: a Unicode
digit (², ٣), a sign or an index thousands of digits long is a ConfigError with a short
message, not what Python's int() makes of it."""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from essize.cli import app
from essize.config import apply_overrides, parse_hhmm
from essize.errors import ConfigError
from tests.helpers import assert_usage_error

ROOT = Path(__file__).resolve().parent.parent
runner = CliRunner()

@pytest.mark.parametrize("index", ["²", "٣", "1²", "-1", "9" * 5000])
def test_list_index_not_in_digits_0_9_is_refused(index: str) -> None:
    data = {"line": {"stations": [{"name": "A"}, {"name": "B"}]}}
    with pytest.raises(ConfigError) as info:
        apply_overrides(data, [f"line.stations.{index}.name=X"])
    (problem,) = info.value.problems
    assert problem.expected == "a list index from 0 to 1, in digits 0-9"
    assert problem.source == "--set"
    assert len(str(problem)) < 200


def test_list_index_in_unicode_digits_is_refused_on_the_command_line() -> None:
    example = ROOT / "configs" / "example-metro.yaml"
    result = runner.invoke(app, ["validate", str(example), "--set", "line.stations.².name=X"])
    assert_usage_error(result, "line.stations.²", "(--set)", "a list index from 0 to")
    data = {"line": {"stations": [{"name": "A"}, {"name": "B"}]}}
    changed, _ = apply_overrides(data, ["line.stations.1.name=X"])
    assert changed["line"]["stations"][1] == {"name": "X"}


def test_clock_time_in_unicode_digits_is_refused() -> None:
    with pytest.raises(ValueError, match="expected a clock time 'HH:MM', got '0²:30'"):
        parse_hhmm("0²:30")
    with pytest.raises(ValueError, match="expected a clock time 'HH:MM'"):
        parse_hhmm("9" * 5000 + ":00")
    assert parse_hhmm("07:30") == 27000.0
