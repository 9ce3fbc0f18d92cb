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


# --------------------------------------------------------------------------------------
# leftovers of killed writers are removed (by their lock, not their age); writers
# of one folder do not race on the rename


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


def test_temporary_folder_of_a_killed_writer_is_removed_by_the_next_write(tmp_path: Path) -> None:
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


def test_temporary_folder_of_a_live_writer_is_kept(tmp_path: Path) -> None:
    from essize.outputs import atomic_dir, remove_stale

    out = tmp_path / "rep"
    with atomic_dir(out, replace=True) as tmp:
        (tmp / "report.md").write_text("new", encoding="utf-8")
        assert remove_stale(out) == []                   # its writer is alive: this one
        assert tmp.is_dir()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rep"]


def test_old_report_in_a_read_only_folder_is_replaced(tmp_path: Path) -> None:
    from essize.outputs import atomic_dir

    out = tmp_path / "rep"
    with atomic_dir(out, replace=True) as tmp:
        (tmp / "report.md").write_text("old", encoding="utf-8")
    out.chmod(0o555)
    with atomic_dir(out, replace=True) as tmp:
        (tmp / "report.md").write_text("new", encoding="utf-8")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rep"]
    assert (out / "report.md").read_text(encoding="utf-8") == "new"


def test_concurrent_writers_of_one_folder_all_finish(tmp_path: Path) -> None:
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
