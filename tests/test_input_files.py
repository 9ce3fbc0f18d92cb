"""The files a user names as input (the study, --grid, --cases) must be regular files: a FIFO,
a device or a directory is a ConfigError naming the path (a FIFO read does not hang), and
read_user_text checks the size and the encoding."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from essize.cli import app
from essize.config import check_regular_file, load_study, read_user_text
from essize.errors import ConfigError
from tests.helpers import assert_usage_error, write

ROOT = Path(__file__).resolve().parent.parent


runner = CliRunner()


def test_fifo_study_refused(tmp_path: Path) -> None:
    fifo = tmp_path / "study.yaml"
    os.mkfifo(fifo)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    # in a subprocess with a timeout: a regression fails instead of hanging the suite
    done = subprocess.run([sys.executable, "-c", "from essize.cli import app; app()",
                           "validate", str(fifo)], capture_output=True, text=True,
                          timeout=20, env=env, cwd=tmp_path, check=False)
    assert done.returncode == 2, done.stderr
    assert "Traceback" not in done.stderr
    assert str(fifo) in done.stderr
    assert "it is a FIFO (named pipe), not a regular file" in done.stderr
    assert done.stdout == ""


@pytest.mark.parametrize(("path", "kind"), [("/dev/null", "a character device"),
                                            (None, "a directory")])
def test_device_and_directory_refused(tmp_path: Path, path: str | None, kind: str) -> None:
    target = Path(path) if path else tmp_path
    if not target.exists():
        pytest.skip(f"{target} does not exist here")
    for call in (lambda: load_study(target), lambda: check_regular_file(target, "--grid"),
                 lambda: read_user_text(target, "--cases")):
        with pytest.raises(ConfigError) as info:
            call()
        (problem,) = info.value.problems
        assert problem.value == str(target)
        assert problem.expected == f"cannot read the file: it is {kind}, not a regular file"
    assert_usage_error(runner.invoke(app, ["validate", str(target)]), str(target), kind)


def test_read_user_text(tmp_path: Path) -> None:
    file = write(tmp_path, "a: 1\n", "g.yaml")
    assert check_regular_file(file, "--grid") == file
    assert read_user_text(file, "--grid") == "a: 1\n"
    with pytest.raises(ConfigError) as info:
        read_user_text(file, "--grid", max_bytes=4)
    assert info.value.problems[0].path == "--grid"
    assert info.value.problems[0].expected.startswith("a file of at most 4 bytes")
    with pytest.raises(ConfigError) as info:
        read_user_text(tmp_path / "none.yaml", "--cases")
    assert info.value.problems[0].expected == "file not found"
    (tmp_path / "latin.yaml").write_bytes(b"name: caf\xe9\n")
    with pytest.raises(ConfigError) as info:
        read_user_text(tmp_path / "latin.yaml")
    assert "not utf-8 text" in info.value.problems[0].expected
    with pytest.raises(FileNotFoundError):
        check_regular_file(tmp_path / "none.yaml")


def test_fifo_grid_refused(tmp_path: Path) -> None:
    fifo = tmp_path / "grid.yaml"
    os.mkfifo(fifo)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run([sys.executable, "-c", "from essize.sweep import variants_from_grid;"
                           f"variants_from_grid({str(fifo)!r})"], capture_output=True,
                          text=True, timeout=20, env=env, cwd=tmp_path, check=False)
    assert done.returncode == 1          # the ConfigError, raised at once: no hang
    assert "it is a FIFO (named pipe), not a regular file" in done.stderr
