"""README.md is true: its commands run as written, the files it names exist, its Python
runs, and the command outputs it quotes are those the current code prints.

Commands. Every fenced block of README.md is read in order. In a ``bash`` block each line
is a command (comments dropped, ``a && b`` split); in any other block a line ``$ essize
...`` is one (its shown output follows it). ``essize ...`` commands run in-process
through typer's CliRunner (the working tree's essize), all in one temporary folder, in
README order, so that files made by an earlier command (``essize init my-line.yaml``, a
run folder, ``sweep.csv``) are there for the later ones; a heredoc ``cat > NAME <<'EOF'``
writes its file as the shell would. A command must exit with 0, or with 2 where the README
shows its output starting with ``error:``. Commands that are not essize's are listed in
:data:`NOT_RUN` (installing, the test suite, benchmarks, starting a Dask cluster); any
other command fails the test, so a new kind of command in the README is seen.

Small work. The folder holds a copy of ``configs/`` (the bundled studies, under the
names the README uses). The studies are made smaller in the folder, not on the command
line (``essize sweep`` reads every ``--set`` as a variant, and ``compare`` of run folders
takes none): :func:`shrink` gives ``configs/example-metro.yaml`` and the ``my-line.yaml``
that ``essize init`` writes one load scenario (the weekday, 365 days) instead of three,
one storage technology and no network in the sizing's loop (``sizing.network_in_loop:
[]``; the coupled sizing of the example takes minutes, ``python bench/coupled.py`` times
it), and the example only its am-peak period and two candidate sites of each kind.
``essize run`` without a STUDY (the bundled example) is pointed at that copy
(``essize.config.default_run_study_path``), and ``ESSIZE_WORKERS=1`` keeps the runs in
one process. The Dask command's placeholder
``tcp://HEAD:8786`` runs as written: by then ``sweep.csv`` holds every variant of
``grid.yaml``, so the sweep resumes them all and contacts no cluster (a real cluster is
tested in tests/test_workflow.py).

Figures. The outputs README.md quotes between ``<!-- figures:NAME -->`` markers equal what
``docs/readme_figures.py`` generates from the current code (``python
docs/readme_figures.py`` rewrites them), all but its slow blocks (the example's sizing
with the network in the loop, minutes: ``python docs/readme_figures.py --check --slow``).
"""

from __future__ import annotations

import importlib.util
import re
import shlex
import shutil
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import yaml
from typer.testing import CliRunner

from essize.cli import app

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
TEXT = README.read_text(encoding="utf-8")
# commands of the README that are not essize's, by their first words
NOT_RUN = ("pip install", "python -m pytest", "python bench/", "dask scheduler",
           "dask worker")
FENCE = re.compile(r"^```(?P<lang>[\w+-]*)\n(?P<body>.*?)^```$", re.M | re.S)
HEREDOC = re.compile(r"^cat > (?P<name>\S+) <<'(?P<end>\w+)'$")
runner = CliRunner()


@dataclass
class Step:
    """One step of the README: a command (``argv``, its expected exit code) or a file a
    heredoc writes (``name``, ``content``); ``line`` is where it is in README.md."""

    line: int
    text: str
    argv: list[str] | None = None
    exit_code: int = 0
    name: str | None = None
    content: str | None = None


def readme_steps(text: str = TEXT) -> list[Step]:
    """The steps of README.md's fenced blocks, in order (see the module docstring)."""
    steps = []
    for block in FENCE.finditer(text):
        first = text.count("\n", 0, block.start("body")) + 1
        lines = block.group("body").splitlines()
        bash = block.group("lang") == "bash"
        k = 0
        while k < len(lines):
            line, number = lines[k].strip(), first + k
            k += 1
            if bash and (heredoc := HEREDOC.match(line)):
                end = lines.index(heredoc.group("end"), k)
                steps.append(Step(number, line, name=heredoc.group("name"),
                                  content="\n".join(lines[k:end]) + "\n"))
                k = end + 1
                continue
            if not bash:
                if not line.startswith("$ essize"):
                    continue
                shown = lines[k].strip() if k < len(lines) else ""
                steps.append(Step(number, line[2:], shlex.split(line[2:]),
                                  2 if shown.startswith("error:") else 0))
                continue
            for part in line.split("&&"):
                argv = shlex.split(part, comments=True)
                if argv:
                    steps.append(Step(number, " ".join(argv), argv))
    return steps


def shrink(path: Path) -> None:
    """Make the study at ``path`` smaller, in place: its first load scenario only (on
    365 days), the sizing with its first technology only and without the network in the
    loop; for a study with an ``am-peak`` period (the example), that period only and two
    candidate sites of each kind (the first and the last station and substation)."""
    data = yaml.safe_load(path.read_text(encoding="utf-8"))
    if data.get("scenarios"):
        data["scenarios"] = [{**data["scenarios"][0], "days_per_year": 365}]
    sizing = data["sizing"]
    sizing["technologies"] = sizing["technologies"][:1]
    sizing["network_in_loop"] = []
    periods = data["timetable"]["periods"]
    if any(p["name"] == "am-peak" for p in periods):
        data["timetable"]["periods"] = [p for p in periods if p["name"] == "am-peak"]
        stations, substations = data["line"]["stations"], data["supply"]["substations"]
        sizing["ess_sites"] = [stations[0]["name"], stations[-1]["name"]]
        sizing["inverter_sites"] = [substations[0]["name"], substations[-1]["name"]]
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")


def test_the_readme_lists_the_steps_this_test_knows() -> None:
    steps = readme_steps()
    runs = [s for s in steps if s.argv and s.argv[0] == "essize"]
    others = [s.text for s in steps if s.argv and s.argv[0] != "essize"]
    assert {s.name for s in steps if s.name} == {"grid.yaml", "cases.csv"}
    assert len(runs) >= 15
    assert [s.text for s in runs if s.exit_code == 2] == [
        "essize regen --set train.mass_t=-1 --set train.mass_tt=3"]
    unknown = [t for t in others if not t.startswith(NOT_RUN)]
    assert unknown == [], "README commands this test neither runs nor lists in NOT_RUN"
    assert sorted({t.split()[0] for t in others}) == ["dask", "pip", "python"]


def test_every_readme_command_runs_as_written(tmp_path: Path, monkeypatch) -> None:
    shutil.copytree(ROOT / "configs", tmp_path / "configs")
    example = tmp_path / "configs" / "example-metro.yaml"
    shrink(example)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("ESSIZE_WORKERS", "1")
    import essize.config

    monkeypatch.setattr(essize.config, "default_run_study_path", lambda: example)
    failures, times = [], []
    for step in readme_steps():
        if step.name is not None:
            (tmp_path / step.name).write_text(step.content, encoding="utf-8")
            continue
        if step.argv[0] != "essize":
            continue
        start = time.perf_counter()
        res = runner.invoke(app, step.argv[1:])
        times.append(f"{time.perf_counter() - start:6.1f} s  {step.text}")
        if res.exit_code != step.exit_code:
            failures.append(f"README.md line {step.line}: {step.text}\n  exit {res.exit_code}"
                            f" (expected {step.exit_code}):\n{res.output[-1500:]}")
        if step.argv[1] == "init" and res.exit_code == 0:
            shrink(tmp_path / step.argv[2])
    print("\n".join(times))
    assert not failures, "\n".join(failures)
    # what the tour's commands left behind
    assert (tmp_path / "my-line-report" / "report.html").is_file()
    assert (tmp_path / "report" / "report.html").is_file()
    assert (tmp_path / "sens").is_dir()
    assert (tmp_path / "cmp").is_dir()
    import pandas as pd

    sweep = pd.read_csv(tmp_path / "sweep.csv")
    assert len(sweep) == 6
    assert set(sweep["status"]) == {"ok"}
    assert sorted(zip(sweep["train.mass_t"], sweep["sizing.energy_price_eur_per_kwh"],
                      strict=True)) == [(m, p) for m in (180, 200, 220) for p in (0.08, 0.15)]


# paths the README names inside the repository: folders and files under these tops
PATH = re.compile(r"(?<![\w./-])((?:configs|data|docs|bench|essize|tests|\.ci)/[\w./*<>-]*)")


def test_every_file_the_readme_names_exists() -> None:
    named = sorted({m.group(1).rstrip(".") for m in PATH.finditer(TEXT)})
    assert "configs/example-metro.yaml" in named
    assert "bench/coupled.py" in named
    missing = [p for p in named
               if not (list(ROOT.glob(p)) if "*" in p else (ROOT / p).exists())]
    assert missing == []
    # the Layout block's module names, e.g. "config.py (studies)" under essize/
    layout = TEXT.split("## Layout", 1)[1]
    modules = re.findall(r"\b(\w+\.py)\b", layout.split("tests/", 1)[0])
    assert len(modules) >= 20
    assert [m for m in modules if not list((ROOT / "essize").rglob(m))] == []


def test_the_readme_python_runs() -> None:
    import os

    code = next(b.group("body") for b in FENCE.finditer(TEXT) if b.group("lang") == "python")
    here = os.getcwd()
    os.chdir(ROOT)
    try:
        scope: dict = {}
        exec(compile(code, "README.md (From Python)", "exec"), scope)
    finally:
        os.chdir(here)
    shown = float(re.search(r'energy_kwh +# (-?[\d.]+)', code).group(1))
    assert round(scope["r"].phases["braking"].energy_kwh, 2) == shown == -13.06
    assert scope["e"].braking.shape == (50, 9)
    assert scope["e"].regen_share_pct().shape == (50, 9)


def _figures():
    spec = importlib.util.spec_from_file_location("readme_figures",
                                                  ROOT / "docs" / "readme_figures.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["readme_figures"] = module          # its dataclasses look themselves up
    spec.loader.exec_module(module)
    return module


def test_the_quoted_outputs_are_what_the_code_prints() -> None:
    figures = _figures()
    have = figures.marked_blocks(TEXT)
    assert sorted(have) == sorted(figures.BLOCKS)
    made = figures.generate()           # all but the slow ones (the example's sizing)
    assert sorted(made) == sorted(n for n, b in figures.BLOCKS.items() if not b.slow)
    differ = [name for name in made if have[name] != made[name]]
    assert differ == [], ("README.md blocks differ from the current output (python "
                          "docs/readme_figures.py rewrites them): "
                          + "; ".join(f"{n}:\n{made[n]}" for n in differ))


def test_the_figures_excerpt_keeps_what_it_is_told() -> None:
    figures = _figures()
    out = ("Title one\n┏━━━┳━━━┓\n┃ a ┃ b ┃\n┡━━━╇━━━┩\n│ 1 │ 2 │\n│ 3 │ 4 │\n└───┴───┘\n"
           "Title two\n┏━━━┓\n┃ c ┃\n┡━━━┩\n│ 5 │\n└───┘\nfooter\n")
    sections = (figures.Section(r"^Title one", (r"│ 3 ",), 1),)
    assert figures.excerpt(out, sections) == "Title one\n┃ a ┃ ... ┃\n...\n│ 3 │ ... │\n..."
    tail = figures.Section(r"^footer", exclude=(r"^timing",))
    assert figures.excerpt(out + "more footer\ntiming 1.2 s\n", (tail,)) == (
        "...\nfooter\nmore footer\n...")
