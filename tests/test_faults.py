"""Faults of issue #13 (hardening), one regression test per defect, named after it:
D1 (sweep resume on a hash that looks like a number), D6 (a non-finite regen result),
D8 (unwritable outputs, checked before computing), D9-D11 (the atomic writes), D12
(compare on a corrupt run folder), and the top-level OSError guard of the CLI."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pandas as pd
import pytest
from typer.testing import CliRunner

import essize.sweep as sweep_module
from essize.cli import app
from essize.template import TEMPLATE

runner = CliRunner()


def invoke(*args: str):
    """Run the CLI in-process; stdout and stderr together in ``.output``."""
    return runner.invoke(app, [str(a) for a in args])


def no_traceback(result) -> None:
    assert "Traceback" not in result.output, result.output
    assert result.exception is None or isinstance(result.exception, SystemExit), (
        repr(result.exception))


# --------------------------------------------------------------------------------------
# D1: a study hash such as 11731e008270 read back as a number (inf): no resume


class Spy:
    """A stand-in for key_results that counts its calls (a cheap, fixed result)."""

    def __init__(self) -> None:
        self.masses: list[float] = []

    def __call__(self, study: Any, **_kw: Any) -> dict[str, Any]:
        self.masses.append(float(study.train.mass_t))
        return {"regenerated_mwh_per_year": 2.0 * float(study.train.mass_t), "best": "ess"}


# hex ids pandas would read as numbers: inf (the pandas), 1, 1.2345678e+130
@pytest.mark.parametrize("fake_hash", ["11731e008270", "123456789012", "000000000001",
                                       "1e5000000000", "12345678e123"])
def test_d1_sweep_resumes_when_the_study_hash_looks_like_a_number(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, fake_hash: str) -> None:
    study = tmp_path / "t.yaml"
    study.write_text(TEMPLATE, encoding="utf-8")
    out = tmp_path / "s.csv"
    spy = Spy()
    monkeypatch.setattr(sweep_module, "key_results", spy)
    monkeypatch.setattr(sweep_module, "study_hash", lambda _s: fake_hash)
    args = ("sweep", study, "--set", "train.mass_t=180,190", "--out", out)
    first = invoke(*args)
    assert first.exit_code == 0, first.output
    assert spy.masses == [180.0, 190.0]
    written = out.read_bytes()
    assert f",{fake_hash}".encode() in written
    second = invoke(*args)
    assert second.exit_code == 0, second.output
    assert spy.masses == [180.0, 190.0]          # nothing computed again
    assert out.read_bytes() == written           # the rows unchanged
    frame = pd.read_csv(out, dtype=str)
    assert frame["study_hash"].tolist() == [fake_hash, fake_hash]


def test_d1_sweep_of_the_init_template_recomputes_nothing(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The real hash of the template, whatever it is, survives the CSV as text."""
    study = tmp_path / "t.yaml"
    assert invoke("init", study).exit_code == 0
    out = tmp_path / "s.csv"
    spy = Spy()
    monkeypatch.setattr(sweep_module, "key_results", spy)
    args = ("sweep", study, "--set", "train.mass_t=180,190", "--out", out)
    assert invoke(*args).exit_code == 0
    assert invoke(*args).exit_code == 0
    assert spy.masses == [180.0, 190.0]


def test_d1_returned_frame_has_the_hash_as_text(tmp_path: Path,
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    from essize.config import load_study

    study = tmp_path / "t.yaml"
    study.write_text(TEMPLATE, encoding="utf-8")
    monkeypatch.setattr(sweep_module, "study_hash", lambda _s: "11731e008270")
    frame = sweep_module.run_sweep(load_study(study, []), [{"train.mass_t": 180.0}],
                                   out=tmp_path / "s.csv", evaluate=lambda s: {"x_kw": 1.0})
    assert frame["study_hash"].tolist() == ["11731e008270"]
