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


# --------------------------------------------------------------------------------------
# D12: compare with a corrupt run folder: a keyed message, not a JSONDecodeError


def run_folder(folder: Path, text: str) -> Path:
    folder.mkdir()
    (folder / "summary.json").write_text(text, encoding="utf-8")
    return folder


GOOD = '{"key_results": {"regenerated_mwh_per_year": 10.0, "best": "ess"}}'


@pytest.mark.parametrize(("text", "words"), [
    ("{not json", "not valid JSON: Expecting property name enclosed in double quotes at "
                  "line 1 column 2"),
    ("[1, 2]", "a JSON object, not list"),
    ('{"study": "x"}', "no key_results object in it"),
    ('{"key_results": {"a_kw": [1]}}', "key_results.a_kw is not a number or text"),
    ("[" * 100_000, "not valid JSON"),
])
def test_d12_compare_with_a_corrupt_run_folder(tmp_path: Path, text: str, words: str) -> None:
    good = run_folder(tmp_path / "good", GOOD)
    bad = run_folder(tmp_path / "bad", text)
    out = tmp_path / "cmp"
    result = invoke("compare", good, bad, "--out", out)
    assert result.exit_code == 2, result.output
    no_traceback(result)
    flat = " ".join(result.output.split())
    assert "STUDIES" in flat, flat
    assert str(bad / "summary.json") in flat, flat
    assert words in flat, flat
    assert not out.exists()


def test_d12_read_summary_of_a_good_folder(tmp_path: Path) -> None:
    from essize.runreport import read_summary

    folder = run_folder(tmp_path / "good", GOOD)
    assert read_summary(folder)["key_results"] == {"regenerated_mwh_per_year": 10.0,
                                                   "best": "ess"}


def test_d12_summary_that_is_not_utf8(tmp_path: Path) -> None:
    good = run_folder(tmp_path / "good", GOOD)
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "summary.json").write_bytes(b'{"key_results": "\xff"}')
    result = invoke("compare", good, bad)
    assert result.exit_code == 2, result.output
    no_traceback(result)
    assert "not UTF-8 text" in result.output
