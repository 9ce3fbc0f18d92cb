"""essize.outputs: outputs written aside and moved into place, with the modes the umask gives
(tempfile makes 0600 files and 0700 folders whatever the umask)."""

from __future__ import annotations

import os
from pathlib import Path

import pandas as pd
import pytest

from essize.outputs import atomic_dir, current_umask, write_file_atomic


@pytest.fixture
def umask():
    old = os.umask(0o022)
    yield os.umask
    os.umask(old)


def modes(root: Path) -> dict[str, int]:
    return {str(p.relative_to(root)): p.stat().st_mode & 0o777 for p in root.rglob("*")}


def fill(tmp: Path) -> None:
    (tmp / "report.html").write_text("<html></html>", encoding="utf-8")
    (tmp / "plots").mkdir()
    (tmp / "plots" / "a.png").write_bytes(b"\x89PNG")
    write_file_atomic(tmp / "sizes.csv", lambda p: pd.DataFrame({"energy_kwh": [1.0]})
                      .to_csv(p, index=False))


@pytest.mark.parametrize(("mask", "dir_mode", "file_mode"), [(0o022, 0o755, 0o644),
                                                             (0o077, 0o700, 0o600)])
@pytest.mark.parametrize("replace", [True, False])
def test_report_folder_follows_the_umask(tmp_path: Path, umask, mask: int, dir_mode: int,
                                         file_mode: int, replace: bool) -> None:
    umask(mask)
    out = tmp_path / "report"
    with atomic_dir(out, replace=replace) as tmp:
        fill(tmp)
    assert out.stat().st_mode & 0o777 == dir_mode
    assert modes(out) == {"report.html": file_mode, "plots": dir_mode,
                          "plots/a.png": file_mode, "sizes.csv": file_mode}
    assert [p.name for p in tmp_path.iterdir()] == ["report"]    # nothing left aside


def test_replaced_report_folder_follows_the_umask(tmp_path: Path, umask) -> None:
    out = tmp_path / "report"
    umask(0o077)
    with atomic_dir(out, replace=True) as tmp:
        fill(tmp)
    umask(0o022)
    with atomic_dir(out, replace=True) as tmp:
        fill(tmp)
    assert out.stat().st_mode & 0o777 == 0o755
    assert set(modes(out).values()) == {0o755, 0o644}


def test_single_csv_is_0644_under_umask_022(tmp_path: Path, umask) -> None:
    path = tmp_path / "results.csv"
    write_file_atomic(path, lambda p: pd.DataFrame({"surplus_kw": [1.5]}).to_csv(p))
    assert path.stat().st_mode & 0o777 == 0o644
    assert path.read_text(encoding="utf-8").splitlines()[0] == ",surplus_kw"
    umask(0o027)
    write_file_atomic(path, lambda p: p.write_text("x", encoding="utf-8"))
    assert path.stat().st_mode & 0o777 == 0o640


def test_an_executable_keeps_its_x_bits_within_the_umask(tmp_path: Path, umask) -> None:
    out = tmp_path / "out"
    with atomic_dir(out) as tmp:
        script = tmp / "rerun.sh"
        script.write_text("#!/bin/sh\n", encoding="utf-8")
        script.chmod(0o700)
    assert (out / "rerun.sh").stat().st_mode & 0o777 == 0o755


def test_reading_the_umask_leaves_it_as_it_was(umask) -> None:
    umask(0o027)
    assert current_umask() == 0o027
    assert current_umask() == 0o027
    assert os.umask(0o022) == 0o027


def test_failed_write_leaves_no_file_and_the_old_one(tmp_path: Path, umask) -> None:
    path = tmp_path / "results.csv"
    path.write_text("old", encoding="utf-8")

    def fail(p: Path) -> None:
        p.write_text("half", encoding="utf-8")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        write_file_atomic(path, fail)
    assert path.read_text(encoding="utf-8") == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["results.csv"]
