"""Sweeps (essize.sweep): the three variant parsers and their errors (key path, value and
file line each), variant ids, sweeps of the small line study in this process, error rows,
resume from an earlier CSV, and the same sweep on a real two-worker Dask cluster and on a
cluster given by its scheduler address."""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import pandas as pd
import pandas.testing as pdt
import pytest

import essize.sweep as sweep_module
from essize.config import Study, validate_study
from essize.errors import MISSING, ConfigError, Problem
from essize.init_study import TEMPLATE
from essize.pipeline import key_results
from essize.sweep import (
    evaluate_variant,
    run_sweep,
    variant_id,
    variants_from_cases,
    variants_from_grid,
    variants_from_sets,
)
from tests.helpers_cli import invoke
from tests.test_sizing import small_line_data

# a lighter and a heavier train, and one that cannot exist
LIGHT, IMPOSSIBLE, HEAVY = {"train.mass_t": 200.0}, {"train.mass_t": -5}, {"train.mass_t": 260.0}
VARIANTS = [LIGHT, IMPOSSIBLE, HEAVY]


def write(folder: Path, name: str, text: str) -> Path:
    path = folder / name
    path.write_text(text, encoding="utf-8")
    return path


def error_of(call, *args) -> ConfigError:
    with pytest.raises(ConfigError) as info:
        call(*args)
    return info.value


def only(exc: ConfigError) -> Problem:
    assert len(exc.problems) == 1, [str(p) for p in exc.problems]
    return exc.problems[0]


def check(p: Problem, path: str, value: Any, line: int | None, source: str | None,
          *words: str) -> None:
    """The problem's key path, value, line and source, and words of its expectation; the
    message shows the line as well."""
    assert (p.path, p.line, p.source) == (path, line, source), str(p)
    assert p.value is MISSING if value is MISSING else p.value == value, str(p)
    for word in words:
        assert word in p.expected, str(p)
    if line is not None:
        assert f"line {line}" in str(p)


# --------------------------------------------------------------------------------------
# grid files


def test_grid_is_the_product_in_file_order_last_key_fastest(tmp_path: Path) -> None:
    path = write(tmp_path, "grid.yaml", "# two keys\ntrain.mass_t: [200, 260.5]\n"
                 "sizing.alternatives:\n  - [none, ess]\n  - [none]\nflag: [true]\n")
    assert variants_from_grid(path) == [
        {"train.mass_t": 200, "sizing.alternatives": ["none", "ess"], "flag": True},
        {"train.mass_t": 200, "sizing.alternatives": ["none"], "flag": True},
        {"train.mass_t": 260.5, "sizing.alternatives": ["none", "ess"], "flag": True},
        {"train.mass_t": 260.5, "sizing.alternatives": ["none"], "flag": True},
    ]


@pytest.mark.parametrize(("text", "path", "value", "line", "words"), [
    ("a.b: [1]\ntrain.mass_t: 200\n", "train.mass_t", 200, 2, ("non-empty list",)),
    ("train.mass_t: []\n", "train.mass_t", [], 1, ("non-empty list",)),
    ("train:\n  mass_t: [1, 2]\n", "train", {"mass_t": [1, 2]}, 1, ("not nested",)),
    ("train.mass_t: [1]\nx.y: [2]\ntrain.mass_t: [3]\n", "train.mass_t", MISSING, 3,
     ("appears once", "line 1")),
    ("train.mass_t:\n  - 200\n  - 260\n  - 200\n", "train.mass_t", 200, 4, ("distinct",)),
    ("train..mass_t: [1]\n", "train..mass_t", MISSING, 1, ("dotted key",)),
    ("- train.mass_t\n- [1, 2]\n", "--grid", "list", 1, ("YAML mapping",)),
    ("# nothing but a comment\n", "--grid", "{grid}", 1, ("file is empty",)),
    ("{}\n", "--grid", "dict", 1, ("at least one key",)),
    ("a.b: [1]\ntrain.mass_t: [200, 260\nc.d: [1]\n", "--grid", MISSING, 3,
     ("syntax error",)),
])
def test_grid_errors_name_the_key_value_and_line(tmp_path: Path, text: str, path: str,
                                                 value: Any, line: int, words) -> None:
    grid = write(tmp_path, "grid.yaml", text)
    value = str(grid) if value == "{grid}" else value
    check(only(error_of(variants_from_grid, grid)), path, value, line, str(grid), *words)


def test_grid_reports_every_problem_at_once(tmp_path: Path) -> None:
    grid = write(tmp_path, "grid.yaml", "a.b: 1\nc.d: []\ne.f: [1]\n")
    exc = error_of(variants_from_grid, grid)
    assert [(p.path, p.line) for p in exc.problems] == [("a.b", 1), ("c.d", 2)]


def test_missing_grid_file(tmp_path: Path) -> None:
    missing = tmp_path / "nope.yaml"
    check(only(error_of(variants_from_grid, missing)), "--grid", str(missing), None, None,
          "not found")


# --------------------------------------------------------------------------------------
# cases files


def test_cases_one_variant_per_row_empty_cells_unchanged(tmp_path: Path) -> None:
    path = write(tmp_path, "cases.csv",
                 "train.mass_t, sizing.alternatives ,flag\n"
                 "760,\"[none, ess]\",true\n"
                 "\n"                                   # a blank line is skipped
                 "0.3,,\n"
                 ",,\n")                                # nothing changed: the base study
    assert variants_from_cases(path) == [
        {"train.mass_t": 760, "sizing.alternatives": ["none", "ess"], "flag": True},
        {"train.mass_t": 0.3},
        {},
    ]


@pytest.mark.parametrize(("text", "path", "value", "line", "words"), [
    ("", "--cases", "{cases}", 1, ("file is empty",)),
    ("\n\n", "--cases", "{cases}", 1, ("file is empty",)),
    ("train.mass_t,x.y\n", "--cases", "{cases}", 1, ("at least one row",)),
    ("train.mass_t,,x.y\n1,2,3\n", "--cases", "column 2", 1, ("empty",)),
    ("a.b,train.mass_t,a.b\n1,2,3\n", "a.b", MISSING, 1, ("appears once", "1 and 3")),
    ("a.b,c.d\n1,2\n1,[1, 2]\n", "--cases", "3 cells", 3, ("2 cells", "quote")),
    ("a.b,c.d\n1,2\n3\n", "--cases", "1 cells", 3, ("2 cells",)),
    ("a.b,c.d\n1,\"[1,\n 2]\"\n1,2,3\n", "--cases", "3 cells", 4, ("2 cells",)),
    ("a.b,c.d\n1,2\n1,\"[1,\n 2]\",3\n", "--cases", "3 cells", 3, ("2 cells",)),
    ("a.b,c.d\n1,2\n1,\"[1\"\n", "c.d", "[1", 3, ("YAML value",)),
    ("a.b,c.d\n1,2\n\n1,2.0\n1,2\n", "--cases", MISSING, 5, ("repeats line 2",)),
])
def test_cases_errors_name_the_key_value_and_line(tmp_path: Path, text: str, path: str,
                                                  value: Any, line: int, words) -> None:
    cases = write(tmp_path, "cases.csv", text)
    value = str(cases) if value == "{cases}" else value
    check(only(error_of(variants_from_cases, cases)), path, value, line, str(cases), *words)


# --------------------------------------------------------------------------------------
# --set key=v1,v2,...


def test_sets_product_with_commas_inside_brackets_and_quotes() -> None:
    variants = variants_from_sets(["train.mass_t=200, 260",
                                   "sizing.alternatives=[none, ess],[none]",
                                   "name='a,b'"])
    assert variants == [
        {"train.mass_t": m, "sizing.alternatives": alts, "name": "a,b"}
        for m in (200, 260) for alts in (["none", "ess"], ["none"])
    ]
    assert variants_from_sets(["sizing.x={a: 1, b: 2}"]) == [{"sizing.x": {"a": 1, "b": 2}}]


@pytest.mark.parametrize(("sets", "path", "value", "words"), [
    (["train.mass_t"], "train.mass_t", "train.mass_t", ("key=v1,v2",)),
    (["=1,2"], "=1,2", "=1,2", ("key=v1,v2",)),
    (["train.mass_t=  "], "train.mass_t", "  ", ("at least one value",)),
    (["train.mass_t=1,,2"], "train.mass_t", "1,,2", ("one is empty",)),
    (["train.mass_t=1,[2"], "train.mass_t", "[2", ("YAML value",)),
    (["train.mass_t=1,2,1"], "train.mass_t", 1, ("distinct",)),
    (["train.mass_t=1", "a.b=2", "train.mass_t=3"], "train.mass_t", "train.mass_t=3",
     ("one --set",)),
    ([], "--set", MISSING, ("at least one",)),
])
def test_set_errors_name_the_key_and_value(sets: list[str], path: str, value: Any,
                                           words) -> None:
    check(only(error_of(variants_from_sets, sets)), path, value, None, "--set", *words)


# --------------------------------------------------------------------------------------
# variant ids


def test_variant_id_is_stable_short_and_order_free() -> None:
    # fixed values: an id must not change between versions, or resumed sweeps re-run
    assert variant_id({"train.mass_t": 200.0}) == "c8a9183d27d0"
    assert variant_id({}) == "44136fa355b3"
    two = {"train.mass_t": 200.0, "sizing.alternatives": ["none", "ess"]}
    assert variant_id(two) == variant_id(dict(reversed(two.items())))
    ids = {variant_id(v) for v in ({"a": 1}, {"a": 1.0}, {"a": True}, {"a": "1"}, {"b": 1})}
    assert len(ids) == 5
    assert all(len(i) == 12 and set(i) <= set("0123456789abcdef") for i in ids)


# --------------------------------------------------------------------------------------
# sweeps in this process


@pytest.fixture(scope="module")
def base() -> Study:
    return validate_study(small_line_data())


@pytest.fixture(scope="module")
def in_process(base: Study) -> pd.DataFrame:
    return run_sweep(base, VARIANTS)


def test_sweep_rows_columns_and_results(in_process: pd.DataFrame) -> None:
    df = in_process
    assert list(df.columns[:4]) == ["variant_id", "train.mass_t", "status", "error"]
    assert list(df["variant_id"]) == [variant_id(v) for v in VARIANTS]
    assert list(df["train.mass_t"]) == [200.0, -5.0, 260.0]
    assert list(df["status"]) == ["ok", "error", "ok"]
    light, heavy = df.iloc[0], df.iloc[2]
    assert light["error"] == heavy["error"] == ""
    for col in ("regenerated_mwh_per_year", "burnt_mwh_per_year", "best",
                "ess_energy_kwh", "ess_payback_years"):
        assert col in df.columns
    # a heavier train brakes with more energy: more regenerated, a larger ESS at B
    assert heavy["regenerated_mwh_per_year"] > light["regenerated_mwh_per_year"] * 1.1
    assert heavy["ess_energy_kwh"] > light["ess_energy_kwh"]
    assert light["best"] == "ess"


def test_failing_variant_gets_its_error_and_the_others_run(in_process: pd.DataFrame) -> None:
    bad = in_process.iloc[1]
    assert bad["status"] == "error"
    assert "train.mass_t = -5" in bad["error"]
    assert "> 0" in bad["error"]
    assert math.isnan(bad["regenerated_mwh_per_year"])
    assert (in_process["status"] == "ok").sum() == 2


def double_mass(study: Study) -> dict[str, Any]:
    return {"double_mass_t": 2 * study.train.mass_t}


class Counting:
    """An evaluate that records the masses it was called with (and can fail on one)."""

    def __init__(self, fail_on: float | None = None, error: type[BaseException] = RuntimeError
                 ) -> None:
        self.calls: list[float] = []
        self.fail_on, self.error = fail_on, error

    def __call__(self, study: Study) -> dict[str, Any]:
        self.calls.append(study.train.mass_t)
        if study.train.mass_t == self.fail_on:
            raise self.error("solver went away")
        return double_mass(study)


def test_any_exception_is_an_error_row(base: Study) -> None:
    evaluate = Counting(fail_on=200.0)
    df = run_sweep(base, [LIGHT, HEAVY], evaluate=evaluate)
    assert evaluate.calls == [200.0, 260.0]
    assert list(df["status"]) == ["error", "ok"]
    assert df["error"].iloc[0] == "RuntimeError: solver went away"
    assert df["double_mass_t"].iloc[1] == 520.0
    row = evaluate_variant(base, LIGHT, evaluate=lambda _s: [1, 2])
    assert (row["status"], row["error"]) == ("error", "TypeError: evaluate returned list, "
                                             "not a mapping")


def test_list_values_as_text_and_keys_in_first_appearance_order(base: Study) -> None:
    variants = [{"sizing.alternatives": ["none", "ess"]},
                {"train.mass_t": 210.0, "sizing.alternatives": ["none"]}]
    df = run_sweep(base, variants, evaluate=double_mass)
    assert list(df.columns) == ["variant_id", "sizing.alternatives", "train.mass_t",
                                "status", "error", "double_mass_t", "study_hash"]
    assert list(df["sizing.alternatives"]) == ['["none", "ess"]', '["none"]']
    assert math.isnan(df["train.mass_t"].iloc[0])             # not changed in that variant
    assert list(df["double_mass_t"]) == [2 * base.train.mass_t, 420.0]


def test_the_out_file_reads_back_as_the_returned_frame(base: Study, tmp_path: Path,
                                                       in_process: pd.DataFrame) -> None:
    out = tmp_path / "sweep.csv"
    named = [{"name": "west"}, {"name": 7}]   # a text and a number in one column
    first = run_sweep(base, [LIGHT, IMPOSSIBLE, *named], out=out, evaluate=double_mass)
    assert list(first["status"]) == ["ok", "error", "ok", "error"]
    pdt.assert_frame_equal(first, sweep_module._read_csv(out))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sweep.csv"]   # no temp files
    # and the real key results survive the CSV exactly (the returned frame is the CSV's)
    full = tmp_path / "full.csv"
    in_process.to_csv(full, index=False)
    pdt.assert_frame_equal(sweep_module._read_csv(full), in_process)


# --------------------------------------------------------------------------------------
# resume


def test_resume_skips_finished_variants(base: Study, tmp_path: Path) -> None:
    out = tmp_path / "sweep.csv"
    first = run_sweep(base, [LIGHT, HEAVY], out=out, evaluate=double_mass)
    evaluate = Counting()
    again = run_sweep(base, [LIGHT, HEAVY], out=out, evaluate=evaluate)
    assert evaluate.calls == []
    pdt.assert_frame_equal(again, first)
    more = {"train.mass_t": 300.0}
    grown = run_sweep(base, [LIGHT, more, HEAVY], out=out, evaluate=evaluate)
    assert evaluate.calls == [300.0]
    assert list(grown["double_mass_t"]) == [400.0, 600.0, 520.0]


def test_resume_keeps_ok_rows_untouched_and_reruns_errors(base: Study, tmp_path: Path
                                                          ) -> None:
    out = tmp_path / "sweep.csv"
    light, heavy = variant_id(LIGHT), variant_id(HEAVY)
    write(tmp_path, "sweep.csv",
          "variant_id,train.mass_t,status,error,double_mass_t\n"
          f"{light},200.0,ok,,12345.0\n"                      # not what evaluate gives
          f"{heavy},260.0,error,RuntimeError: solver went away,\n"
          "0123456789ab,1.0,ok,,2.0\n")                       # another sweep's row
    evaluate = Counting()
    df = run_sweep(base, [LIGHT, HEAVY], out=out, evaluate=evaluate)
    assert evaluate.calls == [260.0]
    assert list(df["variant_id"]) == [light, heavy]
    assert list(df["double_mass_t"]) == [12345.0, 520.0]
    assert list(df["status"]) == ["ok", "ok"]
    on_file = sweep_module._read_csv(out)
    assert list(on_file["variant_id"]) == [light, heavy, "0123456789ab"]   # kept, at the end
    assert on_file["double_mass_t"].iloc[2] == 2.0


def test_an_interrupted_sweep_keeps_what_it_finished(base: Study, tmp_path: Path) -> None:
    out = tmp_path / "sweep.csv"
    variants = [LIGHT, HEAVY, {"train.mass_t": 300.0}]
    with pytest.raises(KeyboardInterrupt):
        run_sweep(base, variants, out=out, evaluate=Counting(fail_on=260.0,
                                                              error=KeyboardInterrupt))
    on_file = sweep_module._read_csv(out)
    assert list(on_file["variant_id"]) == [variant_id(LIGHT)]
    evaluate = Counting()
    df = run_sweep(base, variants, out=out, evaluate=evaluate)
    assert evaluate.calls == [260.0, 300.0]
    assert list(df["double_mass_t"]) == [400.0, 520.0, 600.0]


def test_out_that_is_not_a_sweep_is_refused_and_left_alone(base: Study, tmp_path: Path
                                                           ) -> None:
    out = write(tmp_path, "results.csv", "station,energy\nA,1\n")
    p = only(error_of(lambda: run_sweep(base, [LIGHT], out=out, evaluate=double_mass)))
    check(p, "--out", str(out), None, None, "variant_id and status", "another --out")
    assert out.read_text(encoding="utf-8") == "station,energy\nA,1\n"


@pytest.mark.parametrize(("kwargs", "path", "words"), [
    ({"workers": 0}, "--workers", (">= 1",)),
    ({"workers": 2, "scheduler": "tcp://127.0.0.1:8786"}, "--workers", ("not both",)),
    ({"scheduler": ""}, "--scheduler", ("Dask scheduler",)),
    ({"out": "{tmp}/missing/sweep.csv"}, "--out", ("does not exist",)),
    ({"out": "{tmp}"}, "--out", ("not a folder",)),
])
def test_bad_execution_arguments(base: Study, tmp_path: Path, kwargs: dict, path: str,
                                 words) -> None:
    kwargs = {k: v.replace("{tmp}", str(tmp_path)) if isinstance(v, str) and k == "out"
              else v for k, v in kwargs.items()}
    exc = error_of(lambda: run_sweep(base, [LIGHT], evaluate=double_mass, **kwargs))
    assert exc.problems[0].path == path
    for word in words:
        assert word in exc.problems[0].expected


def test_repeated_or_malformed_variants_are_refused(base: Study) -> None:
    exc = error_of(lambda: run_sweep(base, [LIGHT, HEAVY, dict(LIGHT)], evaluate=double_mass))
    check(only(exc), "variants.2", LIGHT, None, None, "same as variant 0")
    exc = error_of(lambda: run_sweep(base, [{"status": 1}], evaluate=double_mass))
    check(only(exc), "variants.0", "status", None, None, "dotted keys")


def test_unreachable_scheduler_is_a_config_error(base: Study,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(sweep_module, "CONNECT_TIMEOUT_S", 0.5)
    for address, words in (("tcp://127.0.0.1:1", "Timed out"),
                           ("nonsense://host:1", "unknown address scheme")):
        exc = error_of(lambda a=address: run_sweep(base, [LIGHT], scheduler=a,
                                                   evaluate=double_mass))
        check(only(exc), "--scheduler", address, None, None, words)


def test_progress_bar_on_stderr(base: Study, capsys: pytest.CaptureFixture[str]) -> None:
    run_sweep(base, [LIGHT, HEAVY], progress=True, evaluate=double_mass)
    captured = capsys.readouterr()
    assert captured.out == ""
    assert "2/2" in captured.err


# --------------------------------------------------------------------------------------
# Dask


def results_and_pid(study: Study) -> dict[str, Any]:
    return {"pid": os.getpid(), **key_results(study, solver="CLARABEL", verify=False)}


def test_two_worker_local_cluster_gives_the_same_frame_from_worker_processes(
        base: Study, in_process: pd.DataFrame) -> None:
    # one cluster for both properties (each start costs seconds): the rows are computed
    # in the workers, not here, and equal the in-process sweep's
    on_dask = run_sweep(base, VARIANTS, workers=2, evaluate=results_and_pid)
    pids = on_dask.loc[on_dask["status"] == "ok", "pid"]
    assert len(pids) == 2                      # LIGHT and HEAVY; IMPOSSIBLE is an error row
    assert os.getpid() not in set(pids)
    pdt.assert_frame_equal(on_dask.drop(columns="pid"), in_process)


def test_existing_cluster_by_scheduler_address(base: Study, in_process: pd.DataFrame,
                                               tmp_path: Path) -> None:
    from dask.distributed import LocalCluster

    out = tmp_path / "sweep.csv"
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                      dashboard_address=":0") as cluster:
        df = run_sweep(base, VARIANTS, scheduler=cluster.scheduler_address, out=out)
    pdt.assert_frame_equal(df, in_process)
    pdt.assert_frame_equal(sweep_module._read_csv(out), in_process)


def test_resume_reruns_rows_of_another_base_study(tmp_path) -> None:
    """The rows of a CSV are reused only for the same base study (its hash is stored)."""
    from essize.config import study_with
    from essize.sweep import run_sweep, study_hash

    calls = []

    def count(study):
        calls.append(study.train.mass_t)
        return {"mass": study.train.mass_t}

    study = validate_study(small_line_data())
    out = tmp_path / "s.csv"
    variants = [{"train.mass_t": 200.0}]
    first = run_sweep(study, variants, out=out, evaluate=count)
    assert first["study_hash"].iloc[0] == study_hash(study)
    run_sweep(study, variants, out=out, evaluate=count)
    assert len(calls) == 1                                  # same base: reused
    other = study_with(study, {"timetable.turnaround_s": 150.0})
    again = run_sweep(other, variants, out=out, evaluate=count)
    assert len(calls) == 2                                  # another base: run again
    assert again["study_hash"].iloc[0] == study_hash(other)


def test_local_cluster_dashboard_takes_a_free_port() -> None:
    """The sweep's local cluster puts its dashboard on a free port: with Dask's default
    8787 taken (another sweep, or anything else; here a socket of this test) it starts
    without a warning (the suite turns warnings into errors; it failed in two xdist
    workers starting a cluster at once)."""
    import contextlib
    import socket
    import warnings

    taken = socket.socket()
    with contextlib.suppress(OSError):      # taken already: the case itself
        taken.bind(("127.0.0.1", 8787))
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            with sweep_module._client(1, None) as client:
                link = client.dashboard_link
        assert ":8787/" not in link
    finally:
        taken.close()


# --------------------------------------------------------------------------------------
# resume when the study hash looks like a number: a hash such as 11731e008270 is
# read back from the CSV as text (pandas would read it as inf), so nothing is
# computed again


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
def test_sweep_resumes_when_the_study_hash_looks_like_a_number(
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


def test_resumed_sweep_of_the_init_template_recomputes_nothing(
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


def test_sweep_frame_holds_the_study_hash_as_text(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from essize.config import load_study

    study = tmp_path / "t.yaml"
    study.write_text(TEMPLATE, encoding="utf-8")
    monkeypatch.setattr(sweep_module, "study_hash", lambda _s: "11731e008270")
    frame = sweep_module.run_sweep(load_study(study, []), [{"train.mass_t": 180.0}],
                                   out=tmp_path / "s.csv", evaluate=lambda s: {"x_kw": 1.0})
    assert frame["study_hash"].tolist() == ["11731e008270"]
