"""Faults of issue #13 (hardening), one regression test per defect, named after it:
D1 (sweep resume on a hash that looks like a number), D6 (a non-finite regen result),
D8 (unwritable outputs, checked before computing), D9-D11 (the atomic writes), D12
(compare on a corrupt run folder), the top-level OSError guard of the CLI, and D5's out of
memory as a message (found by tests/test_fuzz.py)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pandas as pd
import pytest
from typer.testing import CliRunner

import essize.sweep as sweep_module
from essize.cli import app
from essize.init_study import TEMPLATE
from essize.outputs import write_file_atomic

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
    from essize.report.document import read_summary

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


# --------------------------------------------------------------------------------------
# D6: a non-finite regen result: a ModelError before anything is written


@pytest.mark.parametrize("override", ["train.mass_t=1.0e+308", "run.v_max_mps=1.0e+200"])
def test_d6_regen_with_an_overflowing_input_writes_nothing(tmp_path: Path,
                                                           override: str) -> None:
    csv = tmp_path / "s.csv"
    result = invoke("regen", "--set", override, "--csv", csv)
    assert result.exit_code == 2, result.output
    no_traceback(result)
    assert "not finite numbers" in result.output
    assert "RuntimeWarning" not in result.output
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("override", ["train.inverter_efficiency=5e-324",
                                      "train.motor_efficiency=1e-320"])
def test_d6_regen_with_a_vanishing_efficiency_names_the_efficiencies(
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


def test_d6_regen_library_raises_model_error() -> None:
    from essize.config import default_study_path, load_study
    from essize.errors import ModelError
    from essize.regen import regen

    with pytest.raises(ModelError, match="regenerated_kwh"):
        regen(load_study(default_study_path(), ["train.mass_t=1.0e+308"]))


# --------------------------------------------------------------------------------------
# D8 (and D11): outputs that cannot be written are refused before anything is computed


@pytest.fixture
def no_regen(monkeypatch: pytest.MonkeyPatch) -> list[Any]:
    """regen replaced by a spy: a refused output must be refused before it is called."""
    import essize.regen

    calls: list[Any] = []
    monkeypatch.setattr(essize.regen, "regen", lambda *a, **k: calls.append(a))
    return calls


def _paths(tmp_path: Path) -> dict[str, tuple[str, str]]:
    (tmp_path / "file.txt").write_text("x", encoding="utf-8")
    (tmp_path / "target.csv").write_text("keep", encoding="utf-8")
    (tmp_path / "link.csv").symlink_to(tmp_path / "target.csv")
    return {
        "proc": ("/proc/x", "cannot create a file in /proc"),
        "under a file": (str(tmp_path / "file.txt" / "out.csv"), "is a file, not a folder"),
        "no folder": (str(tmp_path / "nodir" / "s.csv"), "does not exist"),
        "device": ("/dev/full", "this is a character device"),
        "symlink": (str(tmp_path / "link.csv"), "not a symbolic link"),
        "folder": (str(tmp_path), "a file path, not a folder"),
        "long name": (str(tmp_path / ("a" * 300 + ".csv")), "at most 255 bytes"),
    }


@pytest.mark.parametrize("case", ["proc", "under a file", "no folder", "device", "symlink",
                                  "folder", "long name"])
def test_d8_regen_csv_that_cannot_be_written_is_refused_first(
        tmp_path: Path, no_regen: list[Any], case: str) -> None:
    path, words = _paths(tmp_path)[case]
    before = sorted(p.name for p in tmp_path.iterdir())
    result = invoke("regen", "--csv", path)
    assert result.exit_code == 2, result.output
    no_traceback(result)
    flat = " ".join(result.output.split())
    assert f"--csv = '{path}'" in flat, flat
    assert words in flat, flat
    assert no_regen == []                                  # nothing computed
    assert sorted(p.name for p in tmp_path.iterdir()) == before
    assert (tmp_path / "target.csv").read_text(encoding="utf-8") == "keep"
    assert Path("/dev/full").is_char_device()


@pytest.mark.parametrize(("command", "option"), [
    (("run",), "--out"), (("sweep", "STUDY", "--set", "train.mass_t=1,2"), "--out"),
    (("compare", "STUDY", "STUDY"), "--out"), (("paper",), "--out"),
    (("timetable", "STUDY"), "--out"), (("profile", "STUDY"), "--out"),
    (("size", "STUDY"), "--out"), (("sensitivity", "STUDY", "--vary", "train.mass_t=1:2"),
                                   "--out"),
])
def test_d8_every_command_checks_its_out_before_computing(
        tmp_path: Path, command: tuple[str, ...], option: str) -> None:
    study = tmp_path / "t.yaml"
    study.write_text(TEMPLATE, encoding="utf-8")
    (tmp_path / "file.txt").write_text("x", encoding="utf-8")
    target = tmp_path / "file.txt" / "out"
    args = [str(study) if a == "STUDY" else a for a in command]
    result = invoke(*args, option, target)
    assert result.exit_code == 2, result.output
    no_traceback(result)
    flat = " ".join(result.output.split())
    assert f"{option} = '{target}'" in flat, flat
    assert "is a file, not a folder" in flat, flat


def test_d8_run_out_in_proc_is_refused(no_regen: list[Any]) -> None:
    result = invoke("run", "--out", "/proc/x")
    assert result.exit_code == 2, result.output
    no_traceback(result)
    assert "cannot create a file in /proc" in result.output


# --------------------------------------------------------------------------------------
# the class: any OSError becomes "cannot OPERATION PATH: REASON", exit 2 for the user's
# path, 1 otherwise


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


def test_safe_name_makes_one_component_of_any_text() -> None:
    from essize.outputs import safe_name

    assert safe_name("peak/off-peak") == "peak_off-peak"
    assert safe_name("..") == "_."
    assert safe_name("a\\b\x00c") == "a_b_c"
    assert safe_name("") == "_"
    long = safe_name("é" * 300)
    assert len(long.encode("utf-8")) == 200
    assert long == "é" * 100


# --------------------------------------------------------------------------------------
# D10: leftovers of killed writers are removed (by their lock, not their age); D9: two
# writers on one folder do not race on the rename


def _killed_writer(target: Path) -> None:
    """A child process that starts writing ``target`` (a folder, replace=True) and is
    killed with SIGKILL in the middle (its temporary folder left behind)."""
    import os
    import signal
    import subprocess
    import sys

    code = ("import sys, time\nfrom essize.outputs import atomic_dir\n"
            f"with atomic_dir({str(target)!r}, replace=True) as tmp:\n"
            "    (tmp / 'report.md').write_text('half')\n"
            "    print('writing', flush=True)\n"
            "    time.sleep(60)\n")
    child = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True,
                             cwd=Path(__file__).resolve().parents[1])
    assert child.stdout is not None
    assert child.stdout.readline().strip() == "writing"
    os.kill(child.pid, signal.SIGKILL)
    child.wait()
    child.stdout.close()


def test_d10_temporary_folder_of_a_killed_run_is_removed(tmp_path: Path) -> None:
    from essize.outputs import atomic_dir

    out = tmp_path / "rep"
    _killed_writer(out)
    left = [p.name for p in tmp_path.iterdir()]
    assert len(left) == 1
    assert left[0].startswith(".rep.")
    assert left[0].endswith(".tmp")
    (tmp_path / ".rep.old-999999").mkdir()               # a swap that did not finish
    (tmp_path / ".rep.old-999999" / "report.md").write_text("old", encoding="utf-8")
    with atomic_dir(out, replace=True) as tmp:
        (tmp / "report.md").write_text("new", encoding="utf-8")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rep"]
    assert (out / "report.md").read_text(encoding="utf-8") == "new"


def test_d10_temporary_folder_of_a_live_writer_is_kept(tmp_path: Path) -> None:
    from essize.outputs import atomic_dir, remove_stale

    out = tmp_path / "rep"
    with atomic_dir(out, replace=True) as tmp:
        (tmp / "report.md").write_text("new", encoding="utf-8")
        assert remove_stale(out) == []                   # its writer is alive: this one
        assert tmp.is_dir()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rep"]


def test_d10_old_report_in_a_read_only_folder_is_removed(tmp_path: Path) -> None:
    from essize.outputs import atomic_dir

    out = tmp_path / "rep"
    with atomic_dir(out, replace=True) as tmp:
        (tmp / "report.md").write_text("old", encoding="utf-8")
    out.chmod(0o555)
    with atomic_dir(out, replace=True) as tmp:
        (tmp / "report.md").write_text("new", encoding="utf-8")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rep"]
    assert (out / "report.md").read_text(encoding="utf-8") == "new"


def test_d9_two_writers_of_one_folder_both_finish(tmp_path: Path) -> None:
    """Many threads swapping reports into one folder: every swap succeeds (the folder lock
    serialises the renames), the last report stands whole, nothing is left aside."""
    import threading

    from essize.outputs import atomic_dir

    out = tmp_path / "rep"
    errors: list[BaseException] = []

    def write(k: int) -> None:
        try:
            for _ in range(10):
                with atomic_dir(out, replace=True) as tmp:
                    (tmp / "report.md").write_text(f"report {k}", encoding="utf-8")
        except BaseException as exc:   # collected for the assert
            errors.append(exc)

    threads = [threading.Thread(target=write, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rep"]
    assert (out / "report.md").read_text(encoding="utf-8") in {f"report {k}" for k in range(4)}


def test_compare_out_keeps_the_other_files_of_the_folder(tmp_path: Path) -> None:
    good = run_folder(tmp_path / "a", GOOD)
    other = run_folder(tmp_path / "b", GOOD.replace("10.0", "12.5"))
    out = tmp_path / "work"
    out.mkdir()
    (out / "notes.txt").write_text("mine", encoding="utf-8")
    result = invoke("compare", good, other, "--out", out)
    assert result.exit_code == 0, result.output
    assert sorted(p.name for p in out.iterdir()) == ["compare.csv", "compare.png", "notes.txt"]
    assert (out / "notes.txt").read_text(encoding="utf-8") == "mine"


# --------------------------------------------------------------------------------------
# a report folder replaced whole: only an earlier report (or nothing) is replaced


@pytest.mark.parametrize(("command", "marker"), [("run", "manifest.json"),
                                                 ("sensitivity", "sensitivity.csv")])
def test_out_folder_with_other_files_is_not_replaced(tmp_path: Path, no_regen: list[Any],
                                                     command: str, marker: str) -> None:
    """``run --out ~`` would have replaced the home folder with a report: a folder holding
    other files is refused before anything is computed, and keeps its files."""
    home = tmp_path / "home"
    home.mkdir()
    (home / "thesis.tex").write_text("mine", encoding="utf-8")
    args = [command, "--out", str(home)]
    if command == "sensitivity":
        study = Path(__file__).resolve().parents[1] / "configs" / "paper-case.yaml"
        args = [command, str(study), "--vary", "train.mass_t=180:220", "--out", str(home)]
    result = invoke(*args)
    assert result.exit_code == 2, result.output
    no_traceback(result)
    assert "thesis.tex" in result.output
    assert marker in result.output
    assert (home / "thesis.tex").read_text(encoding="utf-8") == "mine"
    assert no_regen == []


def test_check_replaceable_accepts_new_empty_and_earlier_reports(tmp_path: Path) -> None:
    from essize.errors import ConfigError
    from essize.outputs import check_replaceable

    assert check_replaceable(tmp_path / "new", "--out", "manifest.json") == tmp_path / "new"
    (tmp_path / "empty").mkdir()
    check_replaceable(tmp_path / "empty", "--out", "manifest.json")
    earlier = tmp_path / "earlier"
    earlier.mkdir()
    (earlier / "manifest.json").write_text("{}", encoding="utf-8")
    (earlier / "report.html").write_text("", encoding="utf-8")
    check_replaceable(earlier, "--out", "manifest.json")
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "a.txt").write_text("", encoding="utf-8")
    with pytest.raises(ConfigError, match="1 other entry"):
        check_replaceable(tmp_path / "other", "--out", "manifest.json")


# --------------------------------------------------------------------------------------
# D5 (found by the fuzz test): a study too large for the process (timetable.time_step_s =
# 1e-6, run.t_s_s = 1e9, ...) ran into numpy's MemoryError, printed as a traceback; now
# "error: out of memory ...", exit 1, nothing written (validate's limits are the other half)


def _numpy_memory_error(*_a: Any, **_k: Any) -> None:
    import numpy as np

    np.zeros(1 << 55)                      # numpy: "Unable to allocate 256. PiB ..."


@pytest.mark.parametrize(("module", "name", "command"), [
    ("essize.regen", "regen", ("regen", "--csv", "OUT/s.csv")),
    ("essize.timetable", "timetable", ("timetable", "STUDY", "--out", "OUT/tt")),
])
def test_d5_out_of_memory_is_a_message_not_a_traceback(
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


def test_d5_out_of_memory_with_debug_keeps_the_traceback(
        monkeypatch: pytest.MonkeyPatch) -> None:
    import essize.regen

    monkeypatch.setattr(essize.regen, "regen", _numpy_memory_error)
    result = invoke("--debug", "regen")
    assert isinstance(result.exception, MemoryError), result.output
