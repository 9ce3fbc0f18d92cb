"""The command-line interface (``essize regen`` and ``essize paper``) through typer's
CliRunner: exit codes, what is printed where, and that a failed run writes nothing.

Bad input must give exit code 2 and one clear message naming the key path and value,
never a traceback; output files appear only when the run succeeds.
"""

from __future__ import annotations

import csv
import json
import math
from importlib.metadata import version
from pathlib import Path

import pytest
from click.testing import Result
from typer.testing import CliRunner

from essize import __version__
from essize.cli import app
from essize.errors import ConfigError
from tests.helpers import BASE, assert_usage_error, edited, line_of, write

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
FIGURES = ("fig06_eq24_vs_model", "fig06_circuit", "fig07_gradient", "fig08_gradient_pm1",
           "fig09_frontal_area", "fig10_mass", "fig11_v_max", "fig12_inverter_efficiency",
           "fig13_decel_time_v_max")

runner = CliRunner()


# --------------------------------------------------------------------------------------
# helpers


def run(*args: str | Path) -> Result:
    return runner.invoke(app, [str(a) for a in args])








def files_in(folder: Path) -> set[str]:
    return {p.name for p in folder.iterdir()}


# --------------------------------------------------------------------------------------
# regen on the default study


def test_regen_default_study() -> None:
    result = run("regen")
    assert result.exit_code == 0, result.output
    assert result.exception is None
    out = result.stdout
    for phase in ("powering", "coasting", "braking"):
        assert phase in out
    assert "physical convention" in out
    assert "35.68 %" in out
    assert "-6,161.1" in out
    assert result.stderr == ""


def test_regen_paper_convention() -> None:
    result = run("regen", "--convention", "paper")
    assert result.exit_code == 0, result.output
    assert "paper convention" in result.stdout
    assert "45.86 %" in result.stdout
    assert "35.68" not in result.stdout


def test_regen_explicit_study_file_matches_default(tmp_path: Path) -> None:
    study = write(tmp_path, BASE, "my-case.yaml")
    result = run("regen", study, "--json")
    assert result.exit_code == 0, result.output
    default = json.loads(run("regen", "--json").stdout)
    assert json.loads(result.stdout) == default


def test_regen_study_convention_is_used(tmp_path: Path) -> None:
    study = write(tmp_path, edited("  t_s_s: 51\n", "  t_s_s: 51\n  convention: paper\n"))
    data = json.loads(run("regen", study, "--json").stdout)
    assert data["convention"] == "paper"
    assert data["regen_share_pct"] == pytest.approx(45.86, abs=0.005)
    # the command-line option wins over the study
    data = json.loads(run("regen", study, "--json", "--convention", "physical").stdout)
    assert data["convention"] == "physical"


def test_regen_bad_convention_option() -> None:
    result = run("regen", "--convention", "nope")
    assert result.exit_code == 2
    assert "--convention" in result.output
    assert "Traceback" not in result.output


@pytest.fixture(scope="module")
def regen_json() -> dict:
    result = run("regen", "--json")
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout)


def test_regen_json_structure(regen_json: dict) -> None:
    assert regen_json["convention"] == "physical"
    assert set(regen_json["phases"]) == {"powering", "coasting", "braking"}
    for phase in regen_json["phases"].values():
        assert {"energy_kwh", "peak_power_kw"} <= set(phase)
        assert all(math.isfinite(phase[k]) for k in ("energy_kwh", "peak_power_kw"))
    assert regen_json["regen_share_pct"] == pytest.approx(35.68, abs=0.005)


def test_regen_json_signs_and_values(regen_json: dict) -> None:
    phases = regen_json["phases"]
    assert phases["powering"]["energy_kwh"] > 0
    assert phases["powering"]["peak_power_kw"] > 0
    assert phases["braking"]["energy_kwh"] < 0
    assert phases["braking"]["peak_power_kw"] < 0
    assert phases["braking"]["peak_power_kw"] == pytest.approx(-6161.0, rel=1e-3)
    # the share is the braking magnitude over the sum of the magnitudes
    mags = [abs(p["energy_kwh"]) for p in phases.values()]
    assert regen_json["regen_share_pct"] == pytest.approx(
        100 * abs(phases["braking"]["energy_kwh"]) / sum(mags), rel=1e-9)


def test_regen_json_paper_convention() -> None:
    data = json.loads(run("regen", "--json", "--convention", "paper").stdout)
    assert data["convention"] == "paper"
    assert data["regen_share_pct"] == pytest.approx(45.86, abs=0.005)


def test_regen_json_stdout_is_only_json(regen_json: dict) -> None:
    result = run("regen", "--json")
    assert result.stdout.lstrip().startswith("{")
    assert json.loads(result.stdout) == regen_json
    assert result.stderr == ""


# --------------------------------------------------------------------------------------
# regen --csv


def test_regen_csv_written(tmp_path: Path) -> None:
    target = tmp_path / "series.csv"
    result = run("regen", "--csv", target)
    assert result.exit_code == 0, result.output
    assert "35.68 %" in result.stdout
    assert target.is_file()
    with target.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    header = list(rows[0])
    for col in ("t_s", "v_mps", "force_n", "p_mech_kw", "p_elec_kw"):
        assert col in header
    assert header[0] == "t_s"
    assert len(rows) > 1000  # 51 s at the default 0.01 s step
    t = [float(r["t_s"]) for r in rows]
    assert t == sorted(t)
    assert t[-1] == pytest.approx(51.0, abs=0.02)
    assert max(float(r["v_mps"]) for r in rows) == pytest.approx(18.0, rel=1e-6)
    assert min(float(r["p_elec_kw"]) for r in rows) == pytest.approx(-6161.0, rel=1e-3)
    # only the file itself: no temporary left beside it
    assert files_in(tmp_path) == {"series.csv"}


def test_regen_csv_with_json(tmp_path: Path) -> None:
    target = tmp_path / "series.csv"
    result = run("regen", "--json", "--csv", target)
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout)["convention"] == "physical"
    assert target.is_file()


def test_regen_csv_overwrites_existing_file(tmp_path: Path) -> None:
    target = tmp_path / "series.csv"
    target.write_text("old\n")
    assert run("regen", "--csv", target).exit_code == 0
    assert target.read_text().startswith("t_s,")


def test_regen_bad_study_writes_no_csv(tmp_path: Path) -> None:
    study = write(tmp_path, edited("  mass_t: 380\n", "  mass_t: heavy\n"))
    target = tmp_path / "series.csv"
    result = run("regen", study, "--csv", target)
    assert_usage_error(result, "train.mass_t", "'heavy'")
    assert not target.exists()
    assert files_in(tmp_path) == {"study.yaml"}


def test_regen_bad_study_keeps_existing_csv(tmp_path: Path) -> None:
    study = write(tmp_path, edited("  mass_t: 380\n", "  mass_t: -1\n"))
    target = tmp_path / "series.csv"
    target.write_text("earlier good output\n")
    assert_usage_error(run("regen", study, "--csv", target), "train.mass_t")
    assert target.read_text() == "earlier good output\n"
    assert files_in(tmp_path) == {"study.yaml", "series.csv"}


def test_regen_csv_into_missing_folder(tmp_path: Path) -> None:
    target = tmp_path / "no" / "such" / "series.csv"
    result = run("regen", "--csv", target)
    assert_usage_error(result, "--csv", str(target), "does not exist")
    assert not (tmp_path / "no").exists()
    assert files_in(tmp_path) == set()


def test_regen_csv_onto_folder(tmp_path: Path) -> None:
    result = run("regen", "--csv", tmp_path)
    assert_usage_error(result, "--csv", "not a folder")
    assert files_in(tmp_path) == set()


# --------------------------------------------------------------------------------------
# every config error through the CLI: exit 2, path and value named, nothing written

# id, old line, new line(s), key path, value as printed (or None), key part of the
# expectation, text of the line the message must point at
VALUE_ERRORS = [
    ("unknown-key", "  mass_t: 380\n", "  mass_tt: 380\n", "train.mass_tt", None,
     "did you mean 'mass_t'?", "mass_tt:"),
    ("wrong-type", "  mass_t: 380\n", "  mass_t: heavy\n", "train.mass_t", "'heavy'",
     "expected a number", "mass_t:"),
    ("quoted-number", "  mass_t: 380\n", '  mass_t: "380"\n', "train.mass_t", "'380'",
     "expected a number", "mass_t:"),
    ("mass-zero", "  mass_t: 380\n", "  mass_t: 0\n", "train.mass_t", "0", "> 0", "mass_t:"),
    ("mass-negative", "  mass_t: 380\n", "  mass_t: -5\n", "train.mass_t", "-5", "> 0",
     "mass_t:"),
    ("efficiency-zero", "  gearbox_efficiency: 0.96\n", "  gearbox_efficiency: 0\n",
     "train.gearbox_efficiency", "0", "> 0", "gearbox_efficiency:"),
    ("efficiency-above-one", "  inverter_efficiency: 0.90\n", "  inverter_efficiency: 1.01\n",
     "train.inverter_efficiency", "1.01", "<= 1", "inverter_efficiency:"),
    ("phase-order", "  t_c_s: 12.5\n", "  t_c_s: 40\n", "run", None,
     "t_o_s < t_c_s <= t_d_s < t_s_s; got t_o_s=0.5, t_c_s=40.0", "run:"),
    ("v_max-zero", "  v_max_mps: 18\n", "  v_max_mps: 0\n", "run.v_max_mps", "0", "> 0",
     "v_max_mps:"),
    ("both-gradients", "  gradient_deg: 0\n", "  gradient_deg: 0\n  gradient_permille: 20\n",
     "run", None, "not both", "run:"),
    ("nan", "  mass_t: 380\n", "  mass_t: .nan\n", "train.mass_t", "nan", "finite",
     "mass_t:"),
    ("cars-fraction", "  cars: 10\n", "  cars: 2.5\n", "train.cars", "2.5", "whole number",
     "cars:"),
]


@pytest.mark.parametrize(
    ("old", "new", "path", "value", "expected", "needle"),
    [case[1:] for case in VALUE_ERRORS],
    ids=[case[0] for case in VALUE_ERRORS],
)
def test_regen_config_error(tmp_path: Path, old: str, new: str, path: str, value: str | None,
                            expected: str, needle: str) -> None:
    text = edited(old, new)
    study = write(tmp_path, text)
    target = tmp_path / "series.csv"
    result = run("regen", study, "--csv", target)
    parts = [path, expected, f"line {line_of(text, needle)}", str(study)]
    if value is not None:
        parts.append(f"{path} = {value} (")
    assert_usage_error(result, *parts)
    assert not target.exists()
    assert files_in(tmp_path) == {"study.yaml"}


def test_regen_several_problems_listed(tmp_path: Path) -> None:
    text = edited("  mass_t: 380\n", "  mass_t: -1\n").replace("  v_max_mps: 18\n",
                                                                "  v_max_mps: fast\n")
    result = run("regen", write(tmp_path, text), "--json")
    assert_usage_error(result, "2 problems", "train.mass_t = -1", "run.v_max_mps = 'fast'")
    assert result.stderr.count("\n  - ") == 2


@pytest.mark.parametrize(
    ("text", "parts"),
    [("name: x\ntrain:\n  cars: 10\n   mass_t: 380\n",
      ("YAML syntax error", "mapping values are not allowed", "line 4")),
     ("- train\n- run\n", ("must be a YAML mapping", "'list'", "line 1")),
     ("", ("must be a YAML mapping", "line 1")),
     (BASE + "train:\n  cars: 3\n", ("train", "duplicate key",
                                     f"line {len(BASE.splitlines()) + 1}"))],
    ids=["syntax", "list", "empty", "duplicate-block"],
)
def test_regen_file_level_errors(tmp_path: Path, text: str, parts: tuple[str, ...]) -> None:
    study = write(tmp_path, text)
    target = tmp_path / "series.csv"
    assert_usage_error(run("regen", study, "--csv", target), str(study), *parts)
    assert files_in(tmp_path) == {"study.yaml"}


def test_regen_duplicate_key(tmp_path: Path) -> None:
    text = edited("  cars: 10\n", "  cars: 10\n  cars: 12\n")
    result = run("regen", write(tmp_path, text))
    assert_usage_error(result, "train.cars", "duplicate key",
                       f"line {line_of(text, 'cars:', occurrence=2)}")


def test_regen_missing_study_file(tmp_path: Path) -> None:
    missing = tmp_path / "nope.yaml"
    target = tmp_path / "series.csv"
    assert_usage_error(run("regen", missing, "--csv", target), str(missing), "file not found")
    assert files_in(tmp_path) == set()


# --------------------------------------------------------------------------------------
# --set through the CLI


def test_regen_set_applies() -> None:
    base = json.loads(run("regen", "--json").stdout)
    result = run("regen", "--json", "--set", "train.mass_t=760")
    assert result.exit_code == 0, result.output
    heavy = json.loads(result.stdout)
    # twice the mass: about twice the braking energy, the same share to a few percent
    ratio = heavy["phases"]["braking"]["energy_kwh"] / base["phases"]["braking"]["energy_kwh"]
    assert ratio == pytest.approx(2.0, rel=0.02)
    assert heavy["regen_share_pct"] == pytest.approx(base["regen_share_pct"], abs=0.5)


def test_regen_set_unknown_key(tmp_path: Path) -> None:
    target = tmp_path / "series.csv"
    result = run("regen", "--set", "train.mass_tt=760", "--csv", target)
    assert_usage_error(result, "train.mass_tt", "--set", "did you mean 'mass_t'?")
    assert files_in(tmp_path) == set()


@pytest.mark.parametrize(
    ("override", "parts"),
    [("train.mass_t", ("train.mass_t", "--set", "dotted.key=value")),
     ("=5", ("=5", "--set", "dotted.key=value")),
     ("a..b=1", ("a..b", "--set", "dotted.key=value")),
     ("train.mass_t.x=1", ("train.mass_t = 380", "--set", "mapping")),
     ("train.cars=2.5", ("train.cars = 2.5", "--set", "whole number")),
     ("train.mass_t=.nan", ("train.mass_t = nan", "--set", "finite")),
     ("train.mass_t=[380", ("train.mass_t = '[380'", "--set", "YAML value")),
     ("run.t_s_s=20", ("run", "--set", "t_o_s < t_c_s <= t_d_s < t_s_s"))],
    ids=["no-equals", "no-key", "empty-part", "into-scalar", "fraction", "nan", "bad-yaml",
         "phase-order"],
)
def test_regen_bad_set(tmp_path: Path, override: str, parts: tuple[str, ...]) -> None:
    target = tmp_path / "series.csv"
    assert_usage_error(run("regen", "--set", override, "--csv", target), *parts)
    assert files_in(tmp_path) == set()


# --------------------------------------------------------------------------------------
# user text is printed as written (not read as rich markup)


def test_error_message_keeps_brackets_in_file_name(tmp_path: Path) -> None:
    study = write(tmp_path, edited("  mass_t: 380\n", "  mass_t: heavy\n"), "case[final].yaml")
    assert_usage_error(run("regen", study), "case[final].yaml", "train.mass_t")


def test_error_message_with_bracket_key_is_no_crash() -> None:
    result = run("regen", "--set", "train.[/x]=1")
    assert_usage_error(result, "train.[/x]", "--set")


# --------------------------------------------------------------------------------------
# --version and --debug


def test_version() -> None:
    result = run("--version")
    assert result.exit_code == 0
    assert result.stdout.strip() == f"essize {__version__}"
    assert __version__ == version("essize")


def test_no_arguments_shows_help() -> None:
    result = run()
    assert "Usage" in result.output
    assert "regen" in result.output
    assert "paper" in result.output


def test_debug_reraises_config_error(tmp_path: Path) -> None:
    study = write(tmp_path, edited("  mass_t: 380\n", "  mass_t: heavy\n"))
    result = run("--debug", "regen", study)
    assert result.exit_code != 0
    assert isinstance(result.exception, ConfigError)
    assert result.exception.problems[0].path == "train.mass_t"
    assert result.exception.problems[0].value == "heavy"
    # --debug does not stick to later invocations
    assert_usage_error(run("regen", study), "train.mass_t")


# --------------------------------------------------------------------------------------
# paper


@pytest.fixture(scope="module")
def paper_out(tmp_path_factory: pytest.TempPathFactory) -> tuple[Result, Path]:
    out_dir = tmp_path_factory.mktemp("paper") / "out"
    return run("paper", "--out", out_dir), out_dir


def test_paper_out_succeeds(paper_out: tuple[Result, Path]) -> None:
    result, out_dir = paper_out
    assert result.exit_code == 0, result.output
    assert result.exception is None
    assert f"wrote 21 files to {out_dir}" in result.stdout


def test_paper_out_files(paper_out: tuple[Result, Path]) -> None:
    _, out_dir = paper_out
    expected = {"table_iii.csv", "claims.csv", "circuit.csv"}
    expected |= {f"{name}.{ext}" for name in FIGURES for ext in ("csv", "png")}
    assert files_in(out_dir) == expected  # and no temporary files left
    assert not [p for p in out_dir.parent.iterdir() if p.name.startswith(".")]
    for name in FIGURES:
        png = out_dir / f"{name}.png"
        assert png.read_bytes()[:8] == PNG_MAGIC, name
        assert png.stat().st_size > 5000, name
        with (out_dir / f"{name}.csv").open(newline="") as fh:
            rows = list(csv.reader(fh))
        assert len(rows) > 2, name
    with (out_dir / "table_iii.csv").open(newline="") as fh:
        table = list(csv.DictReader(fh))
    assert len(table) == 4
    assert {"parameter", "published", "agrees"} <= set(table[0])


def test_paper_out_verdicts(paper_out: tuple[Result, Path]) -> None:
    result, _ = paper_out
    assert "Table III" in result.stdout
    assert "DIFFERS" in result.stdout  # the paper has known errors
    assert "agrees" in result.stdout


def test_paper_json() -> None:
    result = run("paper", "--json")
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert {"table_iii", "claims", "figures", "written"} <= set(data)
    assert data["written"] == []
    assert sorted(data["figures"]) == sorted(FIGURES)
    assert len(data["table_iii"]) == 4
    assert any(row["agrees"] is False for row in data["table_iii"] + data["claims"])
    assert any(row["agrees"] is True for row in data["table_iii"] + data["claims"])


def test_paper_out_onto_file(tmp_path: Path) -> None:
    target = tmp_path / "out"
    target.write_text("not a folder\n")
    assert_usage_error(run("paper", "--out", target), "--out", "not a file")
    assert target.read_text() == "not a folder\n"
    assert files_in(tmp_path) == {"out"}


def test_paper_out_missing_parent(tmp_path: Path) -> None:
    target = tmp_path / "no" / "out"
    assert_usage_error(run("paper", "--out", target), "--out", "does not")
    assert files_in(tmp_path) == set()


# --------------------------------------------------------------------------------------
# conventions: -h, completion, flags, suggestions, exit codes, validate --json, sweep


COMMANDS = ("regen", "timetable", "profile", "size", "evaluate", "run", "validate", "init",
            "compare", "sensitivity", "sweep", "paper")


def test_commands_listed_here_are_the_apps() -> None:
    assert {c.name for c in app.registered_commands} == set(COMMANDS)


@pytest.mark.parametrize("flag", ["-h", "--help"])
def test_help_on_the_app_names_the_exit_codes(flag: str) -> None:
    result = run(flag)
    assert result.exit_code == 0, result.output
    assert "Usage:" in result.stdout
    assert "Commands" in result.stdout
    assert "Exit codes: 0 done; 1 failure" in " ".join(result.stdout.split())
    assert "2 bad input" in " ".join(result.stdout.split())


@pytest.mark.parametrize("name", COMMANDS)
def test_short_and_long_help_on_every_command(name: str) -> None:
    short, long = run(name, "-h"), run(name, "--help")
    assert short.exit_code == 0, short.output
    assert short.stdout == long.stdout
    text = " ".join(short.stdout.split())
    assert f"{name} [OPTIONS]" in text
    assert "Exit codes: 0" in text
    assert "2 bad input" in text


def test_sweep_help_says_a_failed_variant_exits_1() -> None:
    text = " ".join(run("sweep", "-h").stdout.split())
    assert "1 a variant failed (every row is written first" in text


def _help_line(name: str, option: str) -> str:
    lines = [ln for ln in run(name, "--help").stdout.splitlines()
             if f" {option} " in f"{ln} "]
    assert len(lines) == 1, lines
    return lines[0]


@pytest.mark.parametrize(("name", "option"), [("run", "--json"), ("run", "--help"),
                                              ("init", "--force"), ("regen", "--json"),
                                              ("sweep", "--json")])
def test_boolean_flags_show_no_placeholder(name: str, option: str) -> None:
    line = _help_line(name, option)
    for placeholder in ("<bool>", "BOOLEAN", "<boolean>"):
        assert placeholder not in line, line


def test_options_with_values_keep_their_placeholder() -> None:
    assert "<path>" in _help_line("run", "--out")
    assert "KEY=VALUE" in _help_line("run", "--set")


def test_shell_completion_is_available(monkeypatch: pytest.MonkeyPatch) -> None:
    text = run("--help").stdout
    assert "--install-completion" in text
    assert "--show-completion" in text
    # the shell named, not detected: typer otherwise detects it from the process tree
    # (shellingham), which a CI job or a detached process may not have
    monkeypatch.setenv("_TYPER_COMPLETE_TEST_DISABLE_SHELL_DETECTION", "1")
    result = run("--show-completion", "bash")
    assert result.exit_code == 0, result.output
    assert "_ESSIZE_COMPLETE" in result.stdout or "complete" in result.stdout


def test_far_option_gets_no_suggestion() -> None:
    result = run("run", "--bogus")
    assert result.exit_code == 2
    assert "No such option: --bogus" in result.output
    assert "Possible options" not in result.output
    assert "Did you mean" not in result.output
    assert "--out" not in result.output.split("No such option")[1]


def test_near_option_is_suggested() -> None:
    result = run("run", "--ot")
    assert result.exit_code == 2
    assert "No such option: --ot (Possible options: --out)" in result.output


def test_near_command_is_suggested_a_far_one_not() -> None:
    near, far = run("rn"), run("bogus")
    assert near.exit_code == far.exit_code == 2
    assert "Did you mean 'run'?" in near.output
    assert "No such command 'bogus'." in far.output
    assert "Did you mean" not in far.output


def test_validate_json_on_an_invalid_study(tmp_path: Path) -> None:
    text = edited("  mass_t: 380", "  mass_t: -380").replace("  cars: ", "  # cars: ")
    study = write(tmp_path, text)
    result = run("validate", study, "--json")
    assert result.exit_code == 2, result.output
    d = json.loads(result.stdout)             # stdout is one JSON object
    assert d["valid"] is False
    assert d["study"] == str(study)
    by_path = {p["path"]: p for p in d["problems"]}
    assert set(by_path) == {"train.mass_t", "train.cars"}
    assert by_path["train.mass_t"] == {"path": "train.mass_t", "value": -380,
                                       "expected": "expected a number > 0.0",
                                       "line": line_of(text, "mass_t: -380"),
                                       "source": str(study)}
    assert by_path["train.cars"]["value"] is None             # missing
    assert by_path["train.cars"]["expected"] == "required key is missing"
    assert isinstance(by_path["train.cars"]["line"], int)
    assert result.stderr == ""


def test_validate_json_on_a_valid_study(tmp_path: Path) -> None:
    result = run("validate", write(tmp_path, BASE), "--json")
    assert result.exit_code == 0, result.output
    d = json.loads(result.stdout)
    assert d["valid"] is True
    assert d["blocks"] == ["run", "line", "supply"]


def test_validate_without_json_on_an_invalid_study_is_a_message(tmp_path: Path) -> None:
    study = write(tmp_path, edited("  mass_t: 380", "  mass_t: -380"))
    assert_usage_error(run("validate", study), "train.mass_t", "-380")


def _doubled_mass(study, **_kwargs) -> dict:
    return {"double_mass_t": 2.0 * study.train.mass_t}


def test_sweep_with_a_failing_variant_writes_every_row_and_exits_1(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import essize.sweep as sweep_module

    monkeypatch.setattr(sweep_module, "key_results", _doubled_mass)
    out = tmp_path / "sweep.csv"
    result = run("sweep", write(tmp_path, BASE), "--set", "train.mass_t=300,-5,200",
                 "--out", out)
    assert result.exit_code == 1, result.output
    assert "1 of 3 variants failed" in result.stderr
    assert str(out) in " ".join(result.stderr.split())
    with out.open(encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    assert [r["train.mass_t"] for r in rows] == ["300", "-5", "200"]
    assert [r["status"] for r in rows] == ["ok", "error", "ok"]
    assert [r["double_mass_t"] for r in rows] == ["600.0", "", "400.0"]
    assert "train.mass_t" in rows[1]["error"]


def test_sweep_json_with_a_failing_variant_is_one_object_and_exit_1(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import essize.sweep as sweep_module

    monkeypatch.setattr(sweep_module, "key_results", _doubled_mass)
    result = run("sweep", write(tmp_path, BASE), "--set", "train.mass_t=300,-5", "--json")
    assert result.exit_code == 1, result.output
    d = json.loads(result.stdout)
    assert d["failed"] == 1
    assert [v["status"] for v in d["variants"]] == ["ok", "error"]
    assert "1 of 2 variants failed" in result.stderr


def test_sweep_without_failures_exits_0(tmp_path: Path,
                                       monkeypatch: pytest.MonkeyPatch) -> None:
    import essize.sweep as sweep_module

    monkeypatch.setattr(sweep_module, "key_results", _doubled_mass)
    result = run("sweep", write(tmp_path, BASE), "--set", "train.mass_t=300,200", "--json")
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout)["failed"] == 0
    assert "failed" not in result.stderr


# --------------------------------------------------------------------------------------
# progress: nothing when stderr is not a terminal (CliRunner, a pipe) or with --json

STAGE_WORDS = ("network and profiles", "0:00:0", "\x1b[")


def test_profile_on_a_pipe_shows_no_progress() -> None:
    result = run("profile", "configs/paper-case.yaml")
    assert result.exit_code == 0, result.output
    for word in STAGE_WORDS:
        assert word not in result.stderr
    assert "Station 1" in result.stdout


def test_profile_json_is_one_object_and_no_progress() -> None:
    result = run("profile", "configs/paper-case.yaml", "--json")
    assert result.exit_code == 0, result.output
    d = json.loads(result.stdout)
    assert "Station 1" in d["sites"]
    for word in STAGE_WORDS:
        assert word not in result.stderr


def test_progress_only_on_a_terminal_and_never_with_json(
        monkeypatch: pytest.MonkeyPatch) -> None:
    import io

    from essize import cli
    from essize.progress import NO_PROGRESS, RichProgress

    class Tty(io.StringIO):
        def isatty(self) -> bool:
            return True

    monkeypatch.setattr(cli.sys, "stderr", Tty())
    monkeypatch.setattr(cli.err, "_force_terminal", True)
    assert cli.show_progress(as_json=False) is True
    assert cli.show_progress(as_json=True) is False
    with cli.progress_for(as_json=False) as bar:
        assert isinstance(bar, RichProgress)
    with cli.progress_for(as_json=True) as bar:
        assert bar is NO_PROGRESS
    monkeypatch.setattr(cli.sys, "stderr", io.StringIO())      # a pipe, FORCE_COLOR or not
    assert cli.show_progress(as_json=False) is False


# --------------------------------------------------------------------------------------
# outputs respect the umask


@pytest.fixture
def umask():
    import os

    old = os.umask(0o022)

    def set_to(mask: int) -> None:
        os.umask(mask)

    yield set_to
    os.umask(old)


@pytest.mark.parametrize(("mask", "dir_mode", "file_mode"), [(0o022, 0o755, 0o644),
                                                             (0o077, 0o700, 0o600),
                                                             (0o002, 0o775, 0o664)])
def test_profile_out_and_csv_follow_the_umask(tmp_path: Path, umask, mask: int,
                                              dir_mode: int, file_mode: int) -> None:
    umask(mask)
    out = tmp_path / "profile"
    csv_file = tmp_path / "series.csv"
    assert run("profile", "configs/paper-case.yaml", "--out", out).exit_code == 0
    assert run("regen", "--csv", csv_file).exit_code == 0
    assert out.stat().st_mode & 0o777 == dir_mode
    files = [p for p in out.rglob("*") if p.is_file()]
    assert len(files) >= 3
    assert {p.stat().st_mode & 0o777 for p in files} == {file_mode}
    assert {p.stat().st_mode & 0o777 for p in out.rglob("*") if p.is_dir()} <= {dir_mode}
    assert csv_file.stat().st_mode & 0o777 == file_mode


# --------------------------------------------------------------------------------------
# what a command costs before its work: the modules it imports, the garbage collector


def test_profile_imports_neither_the_sizing_nor_the_plots(tmp_path: Path) -> None:
    """``essize profile`` (tables or --json) imports no CVXPY (the sizing), Matplotlib
    (the plots), Dask's distributed or SciPy's linear algebra: each costs 0.3-1 s of a
    command that imports it. In a fresh process (this one has imported them all); the
    NumPy network (ESSIZE_NUMBA=0) so that no kernel is compiled here, numba's own imports
    are tested in tests/test_network_kernel.py."""
    import os
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[1]
    seen = tmp_path / "modules.json"
    code = ("import atexit, json, sys\n"
            f"atexit.register(lambda: open({str(seen)!r}, 'w').write(json.dumps("
            "sorted(sys.modules))))\n"
            "from essize.cli import app\n"
            "app()\n")
    env = {**os.environ, "PYTHONPATH": str(root), "ESSIZE_NUMBA": "0", "ESSIZE_WORKERS": "1"}
    for args in ((), ("--json",)):
        done = subprocess.run([sys.executable, "-c", code, "profile",
                               str(root / "configs" / "paper-case.yaml"), *args],
                              capture_output=True, text=True, timeout=300, env=env,
                              cwd=tmp_path, check=False)
        assert done.returncode == 0, done.stderr
        modules = set(json.loads(seen.read_text()))
        assert "essize.profiles" in modules
        for heavy in ("cvxpy", "matplotlib", "distributed", "scipy.linalg", "numba"):
            assert heavy not in modules, (heavy, args)


def test_the_first_garbage_collection_comes_late_then_the_defaults() -> None:
    """cli._collect_late: no collection before ``first`` objects; Python's thresholds
    again from the first collection on (the CLI sets it at import: a command's imports
    and numba's set-up make objects that live to the end)."""
    import gc

    from essize import cli

    thresholds, callbacks = gc.get_threshold(), list(gc.callbacks)
    try:
        gc.set_threshold(700, 10, 10)
        cli._collect_late(50_000)
        assert gc.get_threshold() == (50_000, 10, 10)
        gc.collect()
        assert gc.get_threshold() == (700, 10, 10)
        gc.set_threshold(900, 10, 10)
        gc.collect()                       # the callback stays, idle
        assert gc.get_threshold() == (900, 10, 10)
    finally:
        gc.callbacks[:] = callbacks
        gc.set_threshold(*thresholds)
