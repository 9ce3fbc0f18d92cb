"""Fuzz test of the command line: the bundled studies, mutated (keys deleted, wrong types,
extreme and non-finite numbers, unicode and very long names and keys, duplicate and
reordered list items such as stations, overlapping ranges, lists for maps and maps for
lists, unknown keys), run through ``essize validate`` and a cheap command in a forked
child under a memory and a time cap (tests/fuzz_strategies.py).

The property, for every mutated study:

* no traceback and no exception escapes the CLI, no Python warning leaks, no command runs
  past its time cap or its memory cap;
* exit 0 with finite outputs (the JSON printed, the CSV written), or exit 2 with a keyed
  message (``validate --json``: every problem has a key path or the study file as its
  source; a command: ``error:`` naming the study file or a key), or exit 1 only as a
  ``solver error:``;
* nothing written on a failure (the folder holds only the study);
* whatever ``validate`` accepts for a command it lists, that command does not refuse as bad
  input (exit 2): "whatever a command would reject as bad input, validate rejects too".

A bounded number of examples in the normal suite (derandomized, the same every run);
``ESSIZE_FUZZ_EXAMPLES=2000`` runs that many per study (random, with hypothesis' database
for replay). ``ESSIZE_FUZZ_COLLECT=FILE`` records each failing example as a JSON line in
FILE and goes on instead of failing (to gather the distinct failures of a long run).
The extreme and scaled values of the keys that size a command's work (SIZE_KEYS: steps,
headways, times, distances) are drawn once validate refuses the SIZE_PROBES (the
allocation limits), or with ``ESSIZE_FUZZ_SIZES=1`` (``0``: never); before the limits, those make a
command allocate past its memory cap.
"""

from __future__ import annotations

import csv
import json
import math
import os
import re
import tempfile
import time
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from tests.fuzz_strategies import (
    Mutation,
    Outcome,
    apply,
    bundled_studies,
    draw_mutation,
    dump,
    load_plain,
    run_capped,
)

EXAMPLES_ENV = "ESSIZE_FUZZ_EXAMPLES"
COLLECT_ENV = "ESSIZE_FUZZ_COLLECT"
SIZES_ENV = "ESSIZE_FUZZ_SIZES"
STUDY_FILE = "study.yaml"
VALIDATE_CAP_S = 20.0
COMMAND_CAP_S = 30.0
MAX_MUTATIONS = 3

# study -> (the cheap command with its outputs, the files it may write, default examples);
# the defaults keep this file at about 20 s on 2 cores (the whole suite must stay under 10
# minutes; ESSIZE_FUZZ_EXAMPLES runs more)
CASES: dict[str, tuple[list[str], set[str], int]] = {
    "paper-case": (["regen", STUDY_FILE, "--json", "--csv", "series.csv"], {"series.csv"}, 16),
    "init-template": (["timetable", STUDY_FILE, "--json"], set(), 8),
    "example-metro": (["timetable", STUDY_FILE, "--json"], set(), 4),
}
BLOCKS = ("name", "description", "train", "environment", "run", "line", "timetable",
          "supply", "scenarios", "sizing", "network", "report", "study")
TEXTS = bundled_studies()

# the keys that size a command's arrays and loops (steps, headways, times,
# distances, speeds and masses); far out, validate accepts them and a command allocates
# past its memory cap or runs past its time cap. Their extreme and scaled values are drawn
# once validate has their limits (found by the probes below) or with ESSIZE_FUZZ_SIZES=1
SIZE_KEYS = frozenset({"time_step_s", "position_step_m", "headway_s", "turnaround_s",
                       "dwell_s", "t_o_s", "t_c_s", "t_d_s", "t_s_s", "km", "from_km",
                       "to_km", "v_max_mps", "v_max_kmh", "mass_t"})
SIZE_PROBES = (("init-template", "timetable.time_step_s=1e-6"),
               ("init-template", "driving.position_step_m=1e-6"),
               ("init-template", "timetable.periods.0.headway_s=1e9"),
               ("init-template", "timetable.turnaround_s=1e9"),
               ("init-template", "line.dwell_s=1e9"),
               ("paper-case", "run.t_s_s=1e9"),
               ("paper-case", "run.v_max_mps=1e300"))


def _examples(default: int) -> int:
    raw = os.environ.get(EXAMPLES_ENV, "").strip()
    return int(raw) if raw else default


def _settings(default: int) -> settings:
    scaled = bool(os.environ.get(EXAMPLES_ENV, "").strip())
    return settings(max_examples=_examples(default), deadline=None, derandomize=not scaled,
                    database=settings.default.database if scaled else None,
                    suppress_health_check=list(HealthCheck), print_blob=scaled,
                    # no shrinking: a failing example is already 1-3 printed mutations,
                    # and shrinking one that runs commands takes minutes
                    phases=[Phase.explicit, Phase.reuse, Phase.generate])


# --------------------------------------------------------------------------------------
# the checks: each returns the broken parts of the property (an empty list: it holds


def _non_finite(value: Any, where: str = "") -> list[str]:
    if isinstance(value, float) and not math.isfinite(value):
        return [f"{where or '<value>'} = {value}"]
    if isinstance(value, dict):
        return [p for k, v in value.items() for p in _non_finite(v, f"{where}.{k}".lstrip("."))]
    if isinstance(value, list):
        return [p for i, v in enumerate(value) for p in _non_finite(v, f"{where}[{i}]")]
    return []


def _parse_json(text: str) -> tuple[Any, list[str]]:
    bad: list[str] = []

    def constant(name: str) -> float:
        bad.append(f"JSON holds {name}")
        return math.nan

    try:
        return json.loads(text, parse_constant=constant), bad
    except ValueError as exc:
        return None, [f"stdout is not one JSON object: {exc}; {text[:200]!r}"]


def _csv_non_finite(path: Path) -> list[str]:
    with path.open(newline="", encoding="utf-8") as handle:
        for row_no, row in enumerate(csv.reader(handle), 1):
            for cell in row:
                try:
                    number = float(cell)
                except ValueError:
                    continue
                if not math.isfinite(number):
                    return [f"{path.name} row {row_no} holds {cell!r}"]
    return []


def _files(folder: Path) -> set[str]:
    return {str(p.relative_to(folder)) for p in folder.rglob("*")}


def _common(outcome: Outcome) -> list[str]:
    if outcome.killed:
        return [f"runaway: {outcome.brief()}"]
    broken = []
    if outcome.exception:
        broken.append(f"exception escaped: {outcome.brief()}")
    elif "Traceback" in outcome.stdout + outcome.stderr:
        broken.append("traceback printed")
    if outcome.warnings:
        broken.append(f"warnings leaked: {outcome.warnings}")
    return broken


def _keyed_error(stderr: str) -> bool:
    """``error:`` naming the study file or a key path (a block, or dotted)."""
    if not stderr.lstrip().startswith("error:"):
        return False
    if STUDY_FILE in stderr:
        return True
    return any(re.search(rf"\b{block}(\.[^\s:=]+)?( = |:)", stderr) for block in BLOCKS)


def check_validate(outcome: Outcome) -> tuple[list[str], list[str] | None]:
    """The broken parts, and the commands validate accepts the study for (None: invalid)."""
    broken = _common(outcome)
    if broken:
        return broken, None
    data, bad = _parse_json(outcome.stdout)
    if bad or not isinstance(data, dict):
        return bad or [f"validate --json printed {data!r}"], None
    if outcome.exit_code == 0 and data.get("valid") is True:
        return [], list(data.get("commands", []))
    if outcome.exit_code == 2 and data.get("valid") is False:
        problems = data.get("problems") or []
        if not problems:
            return ["validate: invalid without a problem"], None
        unkeyed = [p for p in problems if not p.get("path") and p.get("source") != STUDY_FILE]
        if unkeyed:
            return [f"validate: problem without a key path or the file: {unkeyed[:2]}"], None
        return [], None
    return [f"validate: exit {outcome.exit_code} with valid={data.get('valid')!r}"], None


def check_command(outcome: Outcome, folder: Path, may_write: set[str],
                  accepted: list[str] | None) -> list[str]:
    broken = _common(outcome)
    if broken:
        return broken
    files = _files(folder) - {STUDY_FILE}
    name = outcome.args[0]
    if outcome.exit_code == 0:
        data, bad = _parse_json(outcome.stdout)
        broken += bad + _non_finite(data)
        broken += [f"wrote {f}, not an output of the command" for f in files - may_write]
        for output in may_write:
            if not (folder / output).is_file():
                broken.append(f"exit 0 without its output {output}")
            else:
                broken += _csv_non_finite(folder / output)
        return broken
    if files:
        broken.append(f"exit {outcome.exit_code} and wrote {sorted(files)}")
    if outcome.exit_code == 2:
        if not _keyed_error(outcome.stderr):
            broken.append(f"exit 2 without a keyed message: {outcome.stderr.strip()[:300]!r}")
        if accepted is not None and name in accepted:   # validate runs the cheap stages
            broken.append(f"validate accepted the study for {name}, {name} refused it: "
                          f"{outcome.stderr.strip()[:300]!r}")
    elif outcome.exit_code == 1:
        if not outcome.stderr.lstrip().startswith("solver error:"):
            broken.append(f"exit 1 that is not a solver error: {outcome.stderr.strip()[:300]!r}")
    else:
        broken.append(f"exit {outcome.exit_code}")
    return broken


# --------------------------------------------------------------------------------------
# the test


def _collect(study: str, mutations: list[Mutation], stage: str, broken: list[str],
             outcome: Outcome) -> None:
    with open(os.environ[COLLECT_ENV], "a", encoding="utf-8") as handle:
        handle.write(json.dumps({
            "study": study, "mutations": [repr(m) for m in mutations], "stage": stage,
            "args": outcome.args, "broken": broken, "brief": outcome.brief(),
            "traceback": outcome.traceback[-1500:]}, ensure_ascii=False) + "\n")


def fuzz_one(study: str, mutations: list[Mutation], doc: Any) -> None:
    command, may_write, _ = CASES[study]
    with tempfile.TemporaryDirectory(prefix="essize-fuzz-") as tmp:
        folder = Path(tmp)
        (folder / STUDY_FILE).write_text(dump(doc), encoding="utf-8")
        validated = run_capped(["validate", STUDY_FILE, "--json"], folder, VALIDATE_CAP_S)
        broken, accepted = check_validate(validated)
        if not broken and _files(folder) != {STUDY_FILE}:
            broken = [f"validate wrote {sorted(_files(folder) - {STUDY_FILE})}"]
        stage, outcome = "validate", validated
        if not broken:
            outcome = run_capped(command, folder, COMMAND_CAP_S)
            broken, stage = check_command(outcome, folder, may_write, accepted), command[0]
        if broken and os.environ.get(COLLECT_ENV):
            _collect(study, mutations, stage, broken, outcome)
            return
        assert not broken, (f"{stage} of {study} mutated by {mutations}: {broken}\n"
                            f"{outcome.brief()}\n{outcome.traceback}")


@pytest.fixture(scope="module")
def warm() -> bool:
    """Every case run once in pytest's process: the modules and presets a command loads on
    first use are then in each forked child already (a cold child takes seconds). Returns
    whether the size keys are drawn (:func:`draw_sizes`)."""
    from typer.testing import CliRunner

    from essize.cli import app

    here = os.getcwd()
    with tempfile.TemporaryDirectory(prefix="essize-fuzz-warm-") as tmp:
        try:
            os.chdir(tmp)
            for study, (command, _, _) in CASES.items():
                Path(STUDY_FILE).write_text(TEXTS[study], encoding="utf-8")
                for args in (["validate", STUDY_FILE, "--json"], command):
                    CliRunner().invoke(app, args)
        finally:
            os.chdir(here)
    return draw_sizes()


def _validate_has_size_limits() -> bool:
    """Whether validate refuses every SIZE_PROBES override (the allocation limits are in)."""
    from typer.testing import CliRunner

    from essize.cli import app

    with tempfile.TemporaryDirectory(prefix="essize-fuzz-probe-") as tmp:
        for study, override in SIZE_PROBES:
            path = Path(tmp) / f"{study}.yaml"
            path.write_text(TEXTS[study], encoding="utf-8")
            if CliRunner().invoke(app, ["validate", str(path), "--set", override]).exit_code != 2:
                return False
    return True


def draw_sizes() -> bool:
    raw = os.environ.get(SIZES_ENV, "").strip()
    return raw not in ("0", "") if raw else _validate_has_size_limits()


def _spare_sizes(kind: str, path: tuple[Any, ...]) -> bool:
    return kind in ("extreme_number", "scale_number") and bool(path) and path[-1] in SIZE_KEYS


def _make_test(study: str):
    @_settings(CASES[study][2])
    @given(data=st.data())
    def test(warm: bool, data: st.DataObject) -> None:
        doc = load_plain(TEXTS[study])
        mutations = []
        spare = None if warm else _spare_sizes
        for _ in range(data.draw(st.integers(1, MAX_MUTATIONS), label="how many")):
            mutation = data.draw(draw_mutation(doc, spare=spare))
            mutations.append(mutation)
            doc = apply(doc, mutation)
        fuzz_one(study, mutations, doc)

    test.__name__ = f"test_fuzz_{study.replace('-', '_')}"
    return test


test_fuzz_paper_case = _make_test("paper-case")
test_fuzz_init_template = _make_test("init-template")
test_fuzz_example_metro = _make_test("example-metro")


def test_the_bundled_studies_hold_the_property(warm: bool) -> None:
    """Unmutated, every case passes (the fuzz starts from good studies)."""
    for study in CASES:
        fuzz_one(study, [], load_plain(TEXTS[study]))


def test_the_property_can_fail(tmp_path: Path) -> None:
    """The checks flag a traceback, a runaway, a file left behind and an unkeyed error."""
    folder = tmp_path
    (folder / STUDY_FILE).write_text("x: 1\n", encoding="utf-8")
    crash = Outcome(args=["regen"], exit_code=1, exception="ZeroDivisionError()")
    assert check_command(crash, folder, set(), None)
    assert check_command(Outcome(args=["regen"], killed="time cap"), folder, set(), None)
    (folder / "series.csv").write_text("t\nnan\n", encoding="utf-8")
    assert check_command(Outcome(args=["regen"], exit_code=2, stderr="error: study.yaml"),
                         folder, {"series.csv"}, None)
    assert check_command(Outcome(args=["regen"], exit_code=0, stdout="{}"),
                         folder, {"series.csv"}, None)
    (folder / "series.csv").unlink()
    assert check_command(Outcome(args=["regen"], exit_code=2, stderr="error: boom"),
                         folder, set(), None)
    assert check_command(Outcome(args=["regen"], exit_code=2, stderr="error: study.yaml"),
                         folder, set(), ["regen"])
    assert not check_command(Outcome(args=["regen"], exit_code=2, stderr="error: study.yaml"),
                             folder, set(), [])
    assert check_validate(Outcome(args=["validate"], exit_code=0, stdout="[NaN]"))[0]


def test_the_caps_stop_a_runaway_and_a_memory_hog(tmp_path: Path,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    """The child (forked after the monkeypatch) is killed at its time cap, and an
    allocation past its memory cap fails there (a MemoryError), not in pytest."""
    import essize.regen

    monkeypatch.setattr(essize.regen, "regen", lambda *a, **k: time.sleep(60))
    slow = run_capped(["regen", "--json"], tmp_path, 2.0)
    assert slow.killed == "time cap"
    assert check_command(slow, tmp_path, set(), None)
    monkeypatch.setattr(essize.regen, "regen", lambda *a, **k: bytearray(3 * 1024 ** 3))
    hog = run_capped(["regen", "--json"], tmp_path, COMMAND_CAP_S)
    assert hog.exit_code == 1, hog.brief()                # the CLI's out-of-memory message
    assert "error: out of memory" in hog.stderr, hog.brief()
    assert check_command(hog, tmp_path, set(), None)      # and still a broken property
