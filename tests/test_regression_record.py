"""The golden record of the commands' ``--json`` outputs (tests/data/regression/): the
quick, deterministic cases run here on every suite, the whole record (sizing, sweeps,
sensitivity: minutes) by ``python tests/data/regression/record.py``. A change that moves a
figure on purpose records again (``--record``) and says so in its commit."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent / "data" / "regression"
_spec = importlib.util.spec_from_file_location("regression_record", HERE / "record.py")
record = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(record)

QUICK = ("regen-metro", "regen-paper", "timetable-metro", "timetable-paper", "profile-metro",
         "profile-paper", "validate-metro", "validate-paper", "paper")


@pytest.mark.parametrize("name", QUICK)
def test_command_json_is_the_recorded_one(name: str, tmp_path: Path) -> None:
    argv = dict(record.cases(tmp_path))[name]
    want = json.loads((HERE / f"{name}.json").read_text())
    got = record.run_case(argv)
    assert record.differences(want, got) == []


def test_the_comparison_sees_a_change_beyond_1e_9() -> None:
    want = {"a": [1.0, {"b": 2.0}], "elapsed_s": 1.0}
    assert record.differences(want, {"a": [1.0, {"b": 2.0 * (1 + 5e-10)}], "elapsed_s": 9.0}) \
        == []
    assert record.differences(want, {"a": [1.0, {"b": 2.0 * (1 + 2e-9)}], "elapsed_s": 1.0}) \
        == [f"$.a[1].b: 2.0 != {2.0 * (1 + 2e-9)!r}"]
    assert record.differences(want, {"a": [1.0], "elapsed_s": 1.0}) == ["$.a: length 2 != 1"]
