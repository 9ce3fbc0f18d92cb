"""Helpers for the tests that run the command line in-process: ``invoke``, the check that a
failure is a message and not a traceback, and run folders that hold only a summary."""

from __future__ import annotations

from pathlib import Path

from typer.testing import CliRunner

from essize.cli import app

runner = CliRunner()


def invoke(*args: str):
    """Run the CLI in-process; stdout and stderr together in ``.output``."""
    return runner.invoke(app, [str(a) for a in args])


def no_traceback(result) -> None:
    assert "Traceback" not in result.output, result.output
    assert result.exception is None or isinstance(result.exception, SystemExit), (
        repr(result.exception))


def run_folder(folder: Path, text: str) -> Path:
    folder.mkdir()
    (folder / "summary.json").write_text(text, encoding="utf-8")
    return folder


GOOD = '{"key_results": {"regenerated_mwh_per_year": 10.0, "best": "ess"}}'
