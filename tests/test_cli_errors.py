"""A command that fails says so in one message, with an exit code, no traceback and nothing
written: a regen result that is not finite (a ModelError naming what to check), any OSError
("cannot OPERATION PATH: REASON", exit 2 for the user's path, 1 otherwise), and running out
of memory (exit 1; --debug keeps the traceback)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from essize.init_study import TEMPLATE
from essize.outputs import write_file_atomic
from tests.helpers_cli import invoke, no_traceback

# --------------------------------------------------------------------------------------
# a regen result that is not finite is a ModelError before anything is written


@pytest.mark.parametrize("override", ["train.mass_t=1.0e+308", "run.v_max_mps=1.0e+200"])
def test_regen_with_an_overflowing_input_is_refused_and_writes_nothing(
        tmp_path: Path, override: str) -> None:
    csv = tmp_path / "s.csv"
    result = invoke("regen", "--set", override, "--csv", csv)
    assert result.exit_code == 2, result.output
    no_traceback(result)
    assert "not finite numbers" in result.output
    assert "RuntimeWarning" not in result.output
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("override", ["train.inverter_efficiency=5e-324",
                                      "train.motor_efficiency=1e-320"])
def test_regen_with_a_vanishing_efficiency_names_the_efficiencies(
        tmp_path: Path, override: str) -> None:
    """Found by the fuzz test: the message blamed only mass, speed and times. Either
    validate's limits refuse the efficiency by its key, or the model error names it."""
    csv = tmp_path / "s.csv"
    result = invoke("regen", "--set", override, "--csv", csv)
    assert result.exit_code == 2, result.output
    no_traceback(result)
    flat = " ".join(result.output.split())
    key = override.split("=")[0]
    assert f"{key} = " in flat or "the train's efficiencies" in flat, flat
    assert list(tmp_path.iterdir()) == []


def test_regen_with_a_non_finite_result_raises_model_error() -> None:
    from essize.config import default_study_path, load_study
    from essize.errors import ModelError
    from essize.regen import regen

    with pytest.raises(ModelError, match="regenerated_kwh"):
        regen(load_study(default_study_path(), ["train.mass_t=1.0e+308"]))


# --------------------------------------------------------------------------------------
# any OSError becomes "cannot OPERATION PATH: REASON", exit 2 for the user's path,
# 1 otherwise


def test_oserror_on_the_users_output_is_exit_2(tmp_path: Path,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    import errno

    import essize.report.terminal

    def full(_frame: Any, path: Any, *_a: Any, **_k: Any) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    csv = tmp_path / "s.csv"
    monkeypatch.setattr(essize.report.terminal, "write_series_csv",
                        lambda series, path: write_file_atomic(
                            path, lambda tmp: full(series, tmp), "--csv"))
    result = invoke("regen", "--csv", csv)
    assert result.exit_code == 2, result.output
    no_traceback(result)
    flat = " ".join(result.output.split())
    assert f"cannot write {csv}: No space left on device (ENOSPC)" in flat, flat
    assert list(tmp_path.iterdir()) == []                  # no temporary file left


def test_oserror_elsewhere_is_exit_1(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import errno

    import essize.regen

    def broken(*_a: Any, **_k: Any) -> None:
        raise PermissionError(errno.EACCES, "Permission denied", "/usr/share/essize/data.csv")

    monkeypatch.setattr(essize.regen, "regen", broken)
    result = invoke("regen")
    assert result.exit_code == 1, result.output
    no_traceback(result)
    flat = " ".join(result.output.split())
    assert "cannot access /usr/share/essize/data.csv: Permission denied (EACCES)" in flat


# --------------------------------------------------------------------------------------
# a study too large for the process (timetable.time_step_s = 1e-6, run.t_s_s = 1e9,
# ...) that runs into numpy's MemoryError is "error: out of memory ...", exit 1,
# nothing written (validate's limits, tests/test_allocation.py, are the other half)


def _numpy_memory_error(*_a: Any, **_k: Any) -> None:
    import numpy as np

    np.zeros(1 << 55)                      # numpy: "Unable to allocate 256. PiB ..."


@pytest.mark.parametrize(("module", "name", "command"), [
    ("essize.regen", "regen", ("regen", "--csv", "OUT/s.csv")),
    ("essize.timetable", "timetable", ("timetable", "STUDY", "--out", "OUT/tt")),
])
def test_out_of_memory_is_a_message_not_a_traceback(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, module: str, name: str,
        command: tuple[str, ...]) -> None:
    import importlib

    study = tmp_path / "t.yaml"
    study.write_text(TEMPLATE, encoding="utf-8")
    out = tmp_path / "out"
    out.mkdir()
    monkeypatch.setattr(importlib.import_module(module), name, _numpy_memory_error)
    args = [str(study) if a == "STUDY" else a.replace("OUT", str(out)) for a in command]
    result = invoke(*args)
    assert result.exit_code == 1, result.output
    no_traceback(result)
    flat = " ".join(result.output.split())
    assert "error: out of memory: Unable to allocate" in flat, flat
    assert "check its steps, headways, times and distances" in flat, flat
    assert list(out.iterdir()) == []


def test_out_of_memory_with_debug_keeps_the_traceback(
        monkeypatch: pytest.MonkeyPatch) -> None:
    import essize.regen

    monkeypatch.setattr(essize.regen, "regen", _numpy_memory_error)
    result = invoke("--debug", "regen")
    assert isinstance(result.exception, MemoryError), result.output
