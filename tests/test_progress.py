"""essize.progress: the protocol the library reports its stages to, its rich rendering on a
(forced) terminal, and the stages run_study and the network-consistent sizing report."""

from __future__ import annotations

import re
from io import StringIO

import pytest
from rich.console import Console

from essize import session
from essize.progress import (
    NO_PROGRESS,
    Progress,
    Recorder,
    RichProgress,
    as_progress,
    prefixed,
)
from essize.session import Session

ELAPSED = re.compile(r"\d+:\d\d:\d\d")


def terminal() -> tuple[Console, StringIO]:
    buffer = StringIO()
    return Console(force_terminal=True, file=buffer, width=100, color_system=None), buffer


def test_rich_progress_on_a_terminal_shows_stages_counts_and_elapsed_time() -> None:
    console, buffer = terminal()
    with RichProgress(console) as bar:
        bar.stage("timetable and fleets")
        bar.stage("network and profiles", total=4)
        bar.advance(3)
        bar.advance()
        bar.stage("ess: network-consistent sizing, iterations", total=8)
        bar.advance()
    text = buffer.getvalue()
    final = text.split("\x1b[2K")[-1]     # the last redraw: every stage, one line each
    lines = [ln.strip() for ln in final.replace("\x1b[?25h", "").splitlines() if ln.strip()]
    assert [re.split(r"\s{2,}| ━", ln)[0] for ln in lines] == [
        "timetable and fleets", "network and profiles",
        "ess: network-consistent sizing, iterations"]
    assert "4/4" in lines[1]
    assert "1/8" in lines[2]
    assert all(ELAPSED.search(ln) for ln in lines), lines
    assert "0/4" in text
    assert "3/4" in text


def test_rich_progress_on_a_file_prints_only_the_final_state() -> None:
    buffer = StringIO()
    with RichProgress(Console(file=buffer, width=100)) as bar:
        bar.stage("sweep: variants", total=2)
        bar.advance()
        bar.advance()
    text = buffer.getvalue()
    assert text.count("sweep: variants") == 1
    assert "2/2" in text
    assert "1/2" not in text
    assert "\x1b[" not in text


def test_rich_progress_starts_no_thread() -> None:
    """A second thread would keep the network simulations off the worker pool."""
    import threading

    before = threading.active_count()
    console, _ = terminal()
    with RichProgress(console) as bar:
        bar.stage("network and profiles", total=1)
        assert threading.active_count() == before
        bar.advance()


def test_as_progress() -> None:
    assert as_progress(None) is NO_PROGRESS
    rec = Recorder()
    assert as_progress(rec) is rec
    names: list[str] = []
    p = as_progress(names.append)               # the earlier interface: stage names
    p.stage("sizing", total=3)
    p.advance(2)
    assert names == ["sizing"]
    assert isinstance(p, Progress)
    with pytest.raises(TypeError, match="progress must be"):
        as_progress(3)


def test_prefixed_and_recorder() -> None:
    rec = Recorder()
    step = prefixed(rec, "[2/3] mass = 40")
    step.stage("network and profiles", total=2)
    step.advance()
    step.advance()
    rec.stage("done")
    assert rec.events == [("stage", "[2/3] mass = 40: network and profiles", 2),
                          ("advance", 1), ("advance", 1), ("stage", "done", None)]
    assert rec.advances("[2/3] mass = 40: network and profiles") == 2
    assert rec.advances("done") == 0
    assert prefixed(None, "x") is NO_PROGRESS


@pytest.fixture(scope="module")
def recorded():
    """run_study of the sizing tests' small line, ESS with the network in the loop, with
    this process's profiles forgotten (a test run earlier in the same process may have
    profiled the same line: the stage would then be "network and profiles (reused)")."""

    from essize.config import validate_study
    from essize.pipeline import run_study
    from tests.test_sizing import small_line_data

    rec = Recorder()
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(session.current(), "profiles", Session().profiles)
        result = run_study(validate_study(small_line_data(network=True)), progress=rec)
    return rec, result


def test_run_study_reports_its_stages_in_order(recorded) -> None:
    rec, _ = recorded
    assert rec.stages[:4] == ["timetable and fleets", "network and profiles",
                              "sizing: the sites' programs",
                              "ess: network-consistent sizing, iterations"]
    assert rec.stages[-1] == "verification in the network"
    assert "ess: controller thresholds" in rec.stages
    totals = {e[1]: e[2] for e in rec.events if e[0] == "stage"}
    assert totals["network and profiles"] == 1                # 1 scenario x 1 period
    assert totals["sizing: the sites' programs"] == 2         # none, ess
    assert rec.advances("network and profiles") == 1
    assert rec.advances("sizing: the sites' programs") == 2


def test_the_coupling_loop_reports_its_iterations(recorded) -> None:
    from essize.sizing.coupling import MAX_ITERATIONS

    rec, result = recorded
    stage = "ess: network-consistent sizing, iterations"
    assert ("stage", stage, MAX_ITERATIONS) in rec.events
    done = rec.advances(stage)
    # one advance as each iteration starts: every iteration of the first loop logs one
    # entry (rho > 0) except one that stops it early (no gain in reach)
    log = result.sizing.coupled["ess"].iterations
    first_loop = next((k for k, it in enumerate(log) if it.rho == 0.0), len(log))
    assert first_loop <= done <= min(first_loop + 1, MAX_ITERATIONS)
    assert done >= 1


def test_run_study_with_a_callable_hears_the_stage_names(monkeypatch) -> None:
    """(This process's profiles forgotten, as in ``recorded``: after test_sizing.py in
    the same process the stage was "network and profiles (reused)".)"""

    from essize.config import validate_study
    from essize.pipeline import run_study
    from tests.test_sizing import small_line_data

    monkeypatch.setattr(session.current(), "profiles", Session().profiles)
    d = small_line_data()
    del d["sizing"]
    names: list[str] = []
    run_study(validate_study(d), progress=names.append)
    assert names == ["timetable and fleets", "network and profiles"]


def test_compare_names_each_run_with_its_count(tmp_path) -> None:
    import json

    from essize.compare import compare

    folders = []
    for name, mwh in (("base", 10.0), ("heavier", 12.5)):
        folder = tmp_path / name
        folder.mkdir()
        (folder / "summary.json").write_text(json.dumps(
            {"key_results": {"regenerated_mwh_per_year": mwh}}), encoding="utf-8")
        folders.append(folder)
    rec = Recorder()
    frame = compare(folders, [], progress=rec)
    assert rec.stages == ["[1/2] base: read from its run folder",
                          "[2/2] heavier: read from its run folder"]
    assert frame["regenerated_mwh_per_year"].tolist() == [10.0, 12.5]


def test_sweep_reports_each_finished_variant() -> None:
    from essize.config import load_study
    from essize.sweep import run_sweep

    rec = Recorder()
    frame = run_sweep(load_study("configs/paper-case.yaml"),
                      [{"train.mass_t": 200.0}, {"train.mass_t": -5}, {"train.mass_t": 260.0}],
                      progress=rec, evaluate=_double_mass)
    assert rec.events == [("stage", "sweep: variants", 3), ("advance", 1), ("advance", 1),
                          ("advance", 1)]
    assert frame["status"].tolist() == ["ok", "error", "ok"]


def _double_mass(study) -> dict:
    return {"double_mass_t": 2.0 * study.train.mass_t}


def test_sensitivity_names_each_run_with_its_count(monkeypatch) -> None:
    import essize.pipeline
    from essize.config import load_study
    from essize.sensitivity import sensitivity

    def fake(study, solver="CLARABEL", verify=False, progress=None):
        as_progress(progress).stage("sizing")
        return {"regenerated_mwh_per_year": study.train.mass_t / 10.0}

    monkeypatch.setattr(essize.pipeline, "key_results", fake)
    rec = Recorder()
    result = sensitivity(load_study("configs/paper-case.yaml"), {"train.mass_t": (200, 260)},
                         progress=rec)
    assert rec.stages == ["[1/3] base case: sizing", "[2/3] train.mass_t = 200: sizing",
                          "[3/3] train.mass_t = 260: sizing"]
    assert result.rows["regenerated_mwh_per_year_swing"].tolist() == [6.0]
