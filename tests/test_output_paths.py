"""Output paths are checked before anything is computed: a path that cannot be written (in
/proc, under a file, in a missing folder, a device, a symbolic link, a folder where a file is
wanted, a name too long) is refused with its option and the reason, exit 2; a folder that
holds other files is not replaced by a report; compare writes beside the other files of its
folder; safe_name makes one path component of any text."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from essize.init_study import TEMPLATE
from tests.helpers_cli import GOOD, invoke, no_traceback, run_folder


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
def test_regen_csv_that_cannot_be_written_is_refused_before_computing(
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
def test_every_command_checks_its_out_before_computing(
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


def test_run_out_in_proc_is_refused(no_regen: list[Any]) -> None:
    result = invoke("run", "--out", "/proc/x")
    assert result.exit_code == 2, result.output
    no_traceback(result)
    assert "cannot create a file in /proc" in result.output


# --------------------------------------------------------------------------------------
# a report folder is replaced whole: only an earlier report (or nothing) is replaced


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
# names made from text (period and scenario names) are one safe path component


def test_safe_name_makes_one_component_of_any_text() -> None:
    from essize.outputs import safe_name

    assert safe_name("peak/off-peak") == "peak_off-peak"
    assert safe_name("..") == "_."
    assert safe_name("a\\b\x00c") == "a_b_c"
    assert safe_name("") == "_"
    long = safe_name("é" * 300)
    assert len(long.encode("utf-8")) == 200
    assert long == "é" * 100
