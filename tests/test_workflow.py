"""The planner's commands through typer's CliRunner: run (report folder, atomic
replacement), validate, init, compare, sensitivity; on the template study of essize init
(four stations, two periods, two scenarios: a few seconds a run)."""

from __future__ import annotations

import base64
import json
import re
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from essize.cli import app
from essize.init_study import TEMPLATE
from tests.helpers import assert_usage_error, line_of

PNG = b"\x89PNG\r\n\x1a\n"
runner = CliRunner()


def cli(*args):
    return runner.invoke(app, [str(a) for a in args])


@pytest.fixture(scope="module")
def study_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("study") / "study.yaml"
    res = cli("init", path)
    assert res.exit_code == 0, res.output
    return path


@pytest.fixture(scope="module")
def report(study_file: Path, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("run") / "report"
    res = cli("run", study_file, "--out", out)
    assert res.exit_code == 0, res.output
    return out


def test_init_writes_the_template_and_refuses_to_overwrite(study_file: Path) -> None:
    assert study_file.read_text(encoding="utf-8") == TEMPLATE
    assert_usage_error(cli("init", study_file), "PATH", "--force")
    assert "# " in TEMPLATE.splitlines()[0]                 # commented


def test_validate_good_and_bad(study_file: Path, tmp_path: Path) -> None:
    res = cli("validate", study_file, "--json")
    assert res.exit_code == 0, res.output
    d = json.loads(res.stdout)
    assert d["valid"] is True
    assert "sizing" in d["blocks"]
    assert "run" in d["commands"]
    bad_text = TEMPLATE.replace("headway_s: 300", "headway_s: -300")
    bad = tmp_path / "bad.yaml"
    bad.write_text(bad_text, encoding="utf-8")
    assert_usage_error(cli("validate", bad), "timetable.periods.1.headway_s", "-300",
                       f"line {line_of(bad_text, 'headway_s: -300')}")


def test_run_writes_a_complete_report(report: Path) -> None:
    names = {p.name for p in report.iterdir()}
    assert {"report.html", "report.md", "summary.json", "manifest.json",
            "study.resolved.yaml", "alternatives.csv", "sizes.csv", "profiles.csv",
            "periods.csv", "sites.csv", "energy_balance.csv"} <= names
    assert any(n.startswith("network_") and n.endswith(".csv") for n in names)
    man = json.loads((report / "manifest.json").read_text())
    assert set(man["versions"]) >= {"essize", "cvxpy", "clarabel"}
    assert len(man["resolved_study_sha256"]) == 64
    assert man["run_time_s"] > 0
    summary = json.loads((report / "summary.json").read_text())
    assert summary["sizing"]["best"] in summary["sizing"]["alternatives"]
    # the resolved study is a valid study that runs to the same key results
    from essize.config import validate_study
    from essize.pipeline import key_results

    again = key_results(validate_study(yaml.safe_load(
        (report / "study.resolved.yaml").read_text())))
    for key in ("regenerated_mwh_per_year", "burnt_mwh_per_year"):
        assert again[key] == pytest.approx(summary["key_results"][key], rel=1e-12)


def test_report_opens_and_embeds_its_plots(report: Path) -> None:
    from html.parser import HTMLParser

    class Images(HTMLParser):
        def __init__(self) -> None:
            super().__init__()
            self.src: list[str] = []
            self.tables = 0

        def handle_starttag(self, tag, attrs):
            if tag == "img":
                self.src.append(dict(attrs)["src"])
            if tag == "table":
                self.tables += 1

    page = Images()
    page.feed((report / "report.html").read_text(encoding="utf-8"))
    assert page.tables >= 4
    assert len(page.src) >= 4                          # trip, surplus x2, alternatives
    for src in page.src:
        assert src.startswith("data:image/png;base64,")  # self-contained
        assert base64.b64decode(src.split(",", 1)[1])[:8] == PNG
    md = (report / "report.md").read_text(encoding="utf-8")
    for target in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md):
        assert (report / target).read_bytes()[:8] == PNG


def test_a_failing_run_leaves_the_earlier_report_intact(study_file: Path, report: Path,
                                                        monkeypatch) -> None:
    before = {p.name: p.read_bytes() for p in report.iterdir()}
    # bad input: nothing runs
    assert_usage_error(cli("run", study_file, "--out", report, "--set",
                           "train.mass_t=-1"), "train.mass_t")
    # a failure while the new report is being written (after some files exist)
    import essize.report.document as rr

    def broken(*_args, **_kw):
        raise RuntimeError("disk full (simulated)")

    monkeypatch.setattr(rr, "_html", broken)
    res = cli("run", study_file, "--out", report)
    assert res.exit_code != 0
    after = {p.name: p.read_bytes() for p in report.iterdir()}
    assert after == before
    leftovers = [p for p in report.parent.iterdir() if p.name != report.name]
    assert leftovers == []


def test_run_json_has_the_summary(study_file: Path) -> None:
    res = cli("run", study_file, "--json")
    assert res.exit_code == 0, res.output
    d = json.loads(res.stdout)
    assert set(d) >= {"key_results", "profile", "sizing"}
    assert d["key_results"]["regenerated_mwh_per_year"] > 0


def test_compare_studies_and_run_folders(study_file: Path, report: Path, tmp_path: Path
                                         ) -> None:
    other = tmp_path / "short-headway.yaml"
    other.write_text(TEMPLATE.replace("headway_s: 150", "headway_s: 120"), encoding="utf-8")
    out = tmp_path / "cmp"
    res = cli("compare", report, other, "--json", "--out", out)
    assert res.exit_code == 0, res.output
    d = json.loads(res.stdout)["studies"]
    assert list(d) == ["report", "short-headway"]
    # a shorter peak headway runs more trains: more regenerated energy
    assert d["short-headway"]["regenerated_mwh_per_year"] > \
        d["report"]["regenerated_mwh_per_year"]
    assert (out / "compare.png").read_bytes()[:8] == PNG
    assert "delta_regenerated_mwh_per_year" in (out / "compare.csv").read_text()
    assert_usage_error(cli("compare", report), "at least two")
    assert_usage_error(cli("compare", report, tmp_path), "summary.json")


def test_sensitivity_ranks_and_draws(study_file: Path, tmp_path: Path) -> None:
    out = tmp_path / "sens"
    res = cli("sensitivity", study_file, "--vary", "train.mass_t=180:220",
              "--vary", "timetable.periods.0.headway_s=120:180", "--json", "--out", out)
    assert res.exit_code == 0, res.output
    d = json.loads(res.stdout)
    ranges = d["ranges"]
    assert [r["key"] for r in ranges] == sorted(
        [r["key"] for r in ranges],
        key=lambda k: -abs(next(r for r in ranges if r["key"] == k)
                           ["regenerated_mwh_per_year_swing"]))
    mass = next(r for r in ranges if r["key"] == "train.mass_t")
    assert mass["regenerated_mwh_per_year_high"] > mass["regenerated_mwh_per_year_low"]
    assert (out / "tornado.png").read_bytes()[:8] == PNG
    for bad, part in (("train.mass_t", "KEY=LOW:HIGH"), ("train.mass_t=a:b", "two numbers"),
                      ("train.mass_t=-5:10", "train.mass_t")):
        assert_usage_error(cli("sensitivity", study_file, "--vary", bad), part)


def test_sweep_cli_rows_errors_and_resume(study_file: Path, tmp_path: Path) -> None:
    import pandas as pd

    out = tmp_path / "sweep.csv"
    res = cli("sweep", study_file, "--set", "train.mass_t=180,-5,220", "--out", out, "--json")
    assert res.exit_code == 1, res.output     # a variant failed: exit 1, every row written
    assert "1 of 3 variants failed" in res.stderr
    rows = json.loads(res.stdout)["variants"]
    assert [r["status"] for r in rows] == ["ok", "error", "ok"]
    assert "train.mass_t" in rows[1]["error"]
    assert rows[2]["regenerated_mwh_per_year"] > rows[0]["regenerated_mwh_per_year"]
    first = pd.read_csv(out)
    assert len(first) == 3
    # again with one more value: the finished variants are not run again, their rows kept
    res = cli("sweep", study_file, "--set", "train.mass_t=180,-5,220,200", "--out", out)
    assert res.exit_code == 1, res.output     # the -5 variant fails again
    assert "1 of 4 variants failed" in res.stderr
    again = pd.read_csv(out)
    assert len(again) == 4
    pd.testing.assert_frame_equal(again.iloc[[0, 2]].reset_index(drop=True),
                                  first.iloc[[0, 2]].reset_index(drop=True))


def test_sweep_cli_rejects_bad_requests(study_file: Path, tmp_path: Path) -> None:
    assert_usage_error(cli("sweep", study_file), "exactly one way")
    grid = tmp_path / "grid.yaml"
    grid.write_text("train.mass_t: [180, 200]\n", encoding="utf-8")
    assert_usage_error(cli("sweep", study_file, "--grid", grid, "--set", "train.mass_t=1,2"),
                       "exactly one way")
    assert_usage_error(cli("sweep", study_file, "--grid", grid, "--workers", "2",
                           "--scheduler", "tcp://127.0.0.1:1"), "--workers / --scheduler")
    bad = tmp_path / "bad-grid.yaml"
    bad.write_text("train.mass_t: [180, 200]\ntimetable.turnaround_s: 120\n", encoding="utf-8")
    assert_usage_error(cli("sweep", study_file, "--grid", bad), "timetable.turnaround_s",
                       "line 2")
    cases = tmp_path / "cases.csv"
    cases.write_text("train.mass_t,timetable.turnaround_s\n180,120\n200\n", encoding="utf-8")
    assert_usage_error(cli("sweep", study_file, "--cases", cases), "line 3")


def test_sweep_cli_on_a_two_worker_dask_cluster_equals_in_process(study_file: Path,
                                                                  tmp_path: Path) -> None:
    import pandas as pd

    here, there = tmp_path / "here.csv", tmp_path / "there.csv"
    sets = ("--set", "train.mass_t=190,210")
    assert cli("sweep", study_file, *sets, "--out", here).exit_code == 0
    res = cli("sweep", study_file, *sets, "--workers", "2", "--out", there)
    assert res.exit_code == 0, res.output
    pd.testing.assert_frame_equal(pd.read_csv(here), pd.read_csv(there))


def test_report_shows_the_state_of_charge_of_a_chosen_ess(tmp_path: Path) -> None:
    from essize.config import validate_study
    from essize.pipeline import run_study
    from essize.report.document import write_run
    from tests.test_sizing import small_line_data

    result = run_study(validate_study(small_line_data()))
    assert result.sizing.best == "ess"
    write_run(result, tmp_path / "r")
    assert (tmp_path / "r" / "soc.png").read_bytes()[:8] == PNG
    page = (tmp_path / "r" / "report.html").read_text(encoding="utf-8")
    assert "State of charge of the chosen ESS" in page
