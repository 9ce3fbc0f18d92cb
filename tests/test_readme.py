"""README.md and docs/*.md are true: their commands run as written, the files, tests and
modules they name exist, their Python runs, and the command outputs they quote are those
the current code prints.

Commands. Every fenced block of a document is read in order. In a ``bash`` block each line
is a command (comments dropped, ``a && b`` split); in any other block a line ``$ essize
...`` is one (its shown output follows it). ``essize ...`` commands run in-process through
typer's CliRunner (the working tree's essize), a document's commands all in one temporary
folder of their own, in the document's order, so that files made by an earlier command
(``essize init my-line.yaml``, a run folder, ``sweep.csv``) are there for the later ones; a
heredoc ``cat > NAME <<'EOF'`` writes its file as the shell would. A command must exit
with 0, or with 2 where the document shows its output starting with ``error:``. Commands
that are not essize's are listed in :data:`NOT_RUN` (installing, the test suite, linting,
benchmarks, the figures' and images' scripts, starting a Dask cluster); any other command
fails the test, so a new kind of command in a document is seen.

Small work. The folder holds a copy of ``configs/`` (the bundled studies, under the names
the documents use) and of ``docs/examples/``. The studies are made smaller in the folder,
not on the command line (``essize sweep`` reads every ``--set`` as a variant, and
``compare`` of run folders takes none): :func:`shrink` gives
``configs/example-metro.yaml`` and the ``my-line.yaml`` that ``essize init`` writes one
load scenario (the weekday, 365 days) instead of three, one storage technology and no
network in the sizing's loop (``sizing.network_in_loop: []``; the coupled sizing of the
example is the slow part, ``python bench/coupled.py`` times it), and the example only its
am-peak period and two candidate sites of each kind. ``essize run`` without a STUDY (the
bundled example) is pointed at that copy (``essize.config.default_run_study_path``), and
``ESSIZE_WORKERS=1`` keeps the runs in one process. The Dask command's placeholder
``tcp://HEAD:8786`` runs as written: by then ``sweep.csv`` holds every variant of
``grid.yaml``, so the sweep resumes them all and contacts no cluster (a real cluster is
tested in tests/test_workflow.py).

Figures. The outputs the documents quote between ``<!-- figures:NAME -->`` markers equal
what ``docs/readme_figures.py`` generates from the current code (``python
docs/readme_figures.py`` rewrites them), all but its slow blocks (the example's sizing
with the network in the loop: ``python docs/readme_figures.py --check --slow``). The
picture README.md shows is made by ``docs/make_images.py``; docs/benchmarks.md is the
table the bench/ scripts write (``bench/common.py``'s ``record``).
"""

from __future__ import annotations

import ast
import importlib
import importlib.util
import re
import shlex
import shutil
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from essize.cli import app

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = [README, *sorted((ROOT / "docs").glob("*.md"))]
TEXTS = {path: path.read_text(encoding="utf-8") for path in DOCS}
TEXT = TEXTS[README]
CLI = ROOT / "docs" / "cli.md"
VALIDATION = ROOT / "docs" / "validation.md"
# commands of the documents that are not essize's, by their first words
NOT_RUN = ("pip install", "python -m pytest", "python bench/", "python docs/",
           "ruff check", "dask scheduler", "dask worker")
FENCE = re.compile(r"^```(?P<lang>[\w+-]*)\n(?P<body>.*?)^```$", re.M | re.S)
HEREDOC = re.compile(r"^cat > (?P<name>\S+) <<'(?P<end>\w+)'$")
runner = CliRunner()


def _name(path: Path) -> str:
    return path.relative_to(ROOT).as_posix()


@dataclass
class Step:
    """One step of a document: a command (``argv``, its expected exit code) or a file a
    heredoc writes (``name``, ``content``); ``line`` is where it is in the document."""

    line: int
    text: str
    argv: list[str] | None = None
    exit_code: int = 0
    name: str | None = None
    content: str | None = None


def doc_steps(text: str) -> list[Step]:
    """The steps of a document's fenced blocks, in order (see the module docstring)."""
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


# what each document's commands leave behind, checked after they ran
def _left_by_the_readme(folder: Path) -> None:
    assert (folder / "report" / "report.html").is_file()
    assert (folder / "my-line-report" / "report.html").is_file()
    assert (folder / "sz" / "sizes.csv").is_file()
    assert (folder / "sens").is_dir()
    import pandas as pd

    sweep = pd.read_csv(folder / "sweep.csv")
    assert sorted(sweep["train.mass_t"]) == [180, 200, 220]
    assert set(sweep["status"]) == {"ok"}


def _left_by_the_reference(folder: Path) -> None:
    assert (folder / "my-line-report" / "report.html").is_file()
    assert (folder / "my-line-2030" / "report.html").is_file()
    assert (folder / "sizing" / "sizes.csv").is_file()
    assert (folder / "sens").is_dir()
    assert (folder / "cmp").is_dir()
    import pandas as pd

    sweep = pd.read_csv(folder / "sweep.csv")
    assert len(sweep) == 6
    assert set(sweep["status"]) == {"ok"}
    assert sorted(zip(sweep["train.mass_t"], sweep["sizing.energy_price_eur_per_kwh"],
                      strict=True)) == [(m, p) for m in (180, 200, 220) for p in (0.08, 0.15)]


LEFT_BEHIND = {README: _left_by_the_readme, CLI: _left_by_the_reference}
# the documents whose fenced blocks hold essize commands
RUNNABLE = [path for path in DOCS if any(s.argv and s.argv[0] == "essize"
                                         for s in doc_steps(TEXTS[path]))]


def test_the_documents_list_the_steps_this_test_knows() -> None:
    assert set(RUNNABLE) == {README, CLI, VALIDATION}
    for path in DOCS:
        steps = doc_steps(TEXTS[path])
        others = [s.text for s in steps if s.argv and s.argv[0] != "essize"]
        unknown = [t for t in others if not t.startswith(NOT_RUN)]
        assert unknown == [], f"{_name(path)}: commands this test neither runs nor lists"
    readme = doc_steps(TEXT)
    assert [s.text for s in readme[:4]] == [
        "pip install .", "essize run --out report", 'pip install .[test]', "python -m pytest"]
    assert len([s for s in readme if s.argv and s.argv[0] == "essize"]) >= 10
    cli = doc_steps(TEXTS[CLI])
    runs = [s for s in cli if s.argv and s.argv[0] == "essize"]
    assert {s.name for s in cli if s.name} == {"grid.yaml", "cases.csv"}
    assert len(runs) >= 18
    assert [s.text for s in runs if s.exit_code == 2] == [
        "essize regen --set train.mass_t=-1 --set train.mass_tt=3"]
    commands = {s.argv[1] for s in runs}
    documented = set(re.findall(r"^## `essize (\w+)", TEXTS[CLI], re.M))
    assert commands == documented == {
        "init", "validate", "run", "regen", "paper", "timetable", "profile", "size",
        "evaluate", "sweep", "compare", "sensitivity"}


def test_the_quick_start_is_as_it_was() -> None:
    """The two commands a new user types first, verbatim."""
    block = next(b.group("body") for b in FENCE.finditer(TEXT) if b.group("lang") == "bash")
    assert block == ('pip install . && essize run --out report\n'
                     'pip install ".[test]" && python -m pytest\n')


@pytest.mark.parametrize("doc", RUNNABLE, ids=_name)
def test_every_command_runs_as_written(doc: Path, tmp_path: Path, monkeypatch) -> None:
    shutil.copytree(ROOT / "configs", tmp_path / "configs")
    shutil.copytree(ROOT / "docs" / "examples", tmp_path / "docs" / "examples")
    example = tmp_path / "configs" / "example-metro.yaml"
    shrink(example)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("ESSIZE_WORKERS", "1")
    import essize.config

    monkeypatch.setattr(essize.config, "default_run_study_path", lambda: example)
    failures, times = [], []
    for step in doc_steps(TEXTS[doc]):
        if step.name is not None:
            (tmp_path / step.name).write_text(step.content, encoding="utf-8")
            continue
        if step.argv[0] != "essize":
            continue
        start = time.perf_counter()
        res = runner.invoke(app, step.argv[1:])
        times.append(f"{time.perf_counter() - start:6.1f} s  {step.text}")
        if res.exit_code != step.exit_code:
            failures.append(f"{_name(doc)} line {step.line}: {step.text}\n  exit "
                            f"{res.exit_code} (expected {step.exit_code}):\n"
                            f"{res.output[-1500:]}")
        if step.argv[1] == "init" and res.exit_code == 0:
            shrink(tmp_path / step.argv[2])
    print("\n".join(times))
    assert not failures, "\n".join(failures)
    if doc in LEFT_BEHIND:
        LEFT_BEHIND[doc](tmp_path)


# paths the documents name inside the repository: folders and files under these tops
PATH = re.compile(r"(?<![\w./-])((?:configs|data|docs|bench|essize|tests|\.ci)/[\w./*<>-]*)")
LINK = re.compile(r"\]\((?!https?:)(?P<target>[^)#\s]+)(?:#[^)]*)?\)")
TEST_REF = re.compile(r"\b(tests/[\w/]+\.py)::(\w+)")
DOTTED = re.compile(r"\bessize(?:\.[A-Za-z_]\w*)+")


@pytest.mark.parametrize("doc", DOCS, ids=_name)
def test_every_file_a_document_names_exists(doc: Path) -> None:
    text = TEXTS[doc]
    named = sorted({m.group(1).rstrip(".") for m in PATH.finditer(text)})
    missing = [p for p in named
               if not (list(ROOT.glob(p)) if "*" in p else (ROOT / p).exists())]
    assert missing == []
    links = sorted({m.group("target") for m in LINK.finditer(text)})
    assert [t for t in links if not (doc.parent / t).exists()] == []


@pytest.mark.parametrize("doc", DOCS, ids=_name)
def test_every_test_a_document_cites_exists(doc: Path) -> None:
    cited = sorted(set(TEST_REF.findall(TEXTS[doc])))
    missing = [f"{f}::{t}" for f, t in cited
               if not (ROOT / f).is_file()
               or not re.search(rf"^def {t}\(", (ROOT / f).read_text(encoding="utf-8"), re.M)]
    assert missing == []


def _resolves(dotted: str) -> bool:
    """Whether ``essize.a.b.c`` is a module, or an attribute of the longest module in it."""
    parts = dotted.split(".")
    for k in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:k]))
        except ImportError:
            continue
        for attr in parts[k:]:
            if not hasattr(obj, attr):
                return False
            obj = getattr(obj, attr)
        return True
    return False


@pytest.mark.parametrize("doc", DOCS, ids=_name)
def test_every_module_a_document_names_exists(doc: Path) -> None:
    """Modules are named as dotted names (``essize.network``, ``essize.report.document``),
    which hold while files move; each must import (or be an attribute of one that does)."""
    names = sorted(set(DOTTED.findall(TEXTS[doc])))
    assert [n for n in names if not _resolves(n)] == []


def test_the_docs_name_modules_not_files() -> None:
    """README.md, docs/cli.md, sizing.md and validation.md name essize's modules by
    their dotted names, not their files (the files move as the package grows)."""
    for path in (README, CLI, ROOT / "docs" / "sizing.md", VALIDATION):
        assert re.findall(r"essize/\w+\.py", TEXTS[path]) == [], _name(path)


def _python_blocks() -> list[tuple[Path, str]]:
    return [(path, b.group("body")) for path in DOCS for b in FENCE.finditer(TEXTS[path])
            if b.group("lang") == "python"]


SHOWN = re.compile(r"^(?P<code>[^#]+?)\s+#\s*(?P<shown>-?\d[\d.]*|\([\d, ]+\))(?::|\s*$)")


def test_the_python_of_the_documents_runs_and_shows_what_it_gives() -> None:
    """Each Python block runs from the repository's root; a line that is an expression
    with a number (or a tuple of them) as its comment gives that number, to the digits
    shown."""
    import os

    blocks = _python_blocks()
    assert blocks
    checked = 0
    for path, code in blocks:
        here = os.getcwd()
        os.chdir(ROOT)
        try:
            scope: dict = {}
            exec(compile(code, f"{_name(path)} (python)", "exec"), scope)
            for line in code.splitlines():
                m = SHOWN.match(line)
                if not m or not isinstance(ast.parse(m.group("code").strip()).body[0],
                                           ast.Expr):
                    continue
                value = eval(m.group("code").strip(), scope)
                shown = ast.literal_eval(m.group("shown"))
                if isinstance(shown, tuple):
                    assert tuple(value) == shown, line
                else:
                    digits = len(m.group("shown").partition(".")[2])
                    assert round(float(value), digits) == shown, line
                checked += 1
        finally:
            os.chdir(here)
    assert checked >= 2


def _load(name: str, path: Path):
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module          # its dataclasses look themselves up
    spec.loader.exec_module(module)
    return module


def _figures():
    return _load("readme_figures", ROOT / "docs" / "readme_figures.py")


def test_the_quoted_outputs_are_what_the_code_prints() -> None:
    figures = _figures()
    assert figures.documents() == DOCS
    made = figures.generate()           # all but the slow ones (the example's sizing)
    assert sorted(made) == sorted(n for n, b in figures.BLOCKS.items() if not b.slow)
    problems = figures.problems(made)
    assert problems == [], ("documents' blocks differ from the current output (python "
                            "docs/readme_figures.py rewrites them):\n" + "\n".join(problems))


def test_the_figures_excerpt_keeps_what_it_is_told() -> None:
    figures = _figures()
    out = ("Title one\n┏━━━┳━━━┓\n┃ a ┃ b ┃\n┡━━━╇━━━┩\n│ 1 │ 2 │\n│ 3 │ 4 │\n└───┴───┘\n"
           "Title two\n┏━━━┓\n┃ c ┃\n┡━━━┩\n│ 5 │\n└───┘\nfooter\n")
    sections = (figures.Section(r"^Title one", (r"│ 3 ",), 1),)
    assert figures.excerpt(out, sections) == "Title one\n┃ a ┃ ... ┃\n...\n│ 3 │ ... │\n..."
    tail = figures.Section(r"^footer", exclude=(r"^timing",))
    assert figures.excerpt(out + "more footer\ntiming 1.2 s\n", (tail,)) == (
        "...\nfooter\nmore footer\n...")


def test_the_readme_is_a_front_door() -> None:
    """One screen or so, without timings or dates (those are in docs/benchmarks.md)."""
    assert len(TEXT.splitlines()) <= 250
    assert "UTC" not in TEXT
    assert re.findall(r"\b\d{4}-\d{2}-\d{2}\b", TEXT) == []
    assert re.findall(r"\b\d+(?:\.\d+)?\s?(?:ms|s|min|minutes|seconds)\b", TEXT) == []
    assert "pip install" in TEXT
    assert "pytest" in TEXT


def test_the_images_are_made_by_their_script() -> None:
    script = ROOT / "docs" / "make_images.py"
    images = _load("make_images", script).IMAGES
    assert images
    source = script.read_text(encoding="utf-8")
    for name in images:
        assert name in source.split('"""', 2)[1]          # its docstring names it
        assert (ROOT / "docs" / "images" / name).is_file()
        assert f"docs/images/{name}" in TEXT              # and README.md shows it


def _bench_common():
    return _load("bench_common", ROOT / "bench" / "common.py")


def test_the_benchmark_table_is_generated() -> None:
    """docs/benchmarks.md is exactly what bench/common.py renders from its rows: sorted,
    every row from a bench script that exists, with a machine and a UTC date."""
    common = _bench_common()
    table = ROOT / "docs" / "benchmarks.md"
    text = table.read_text(encoding="utf-8")
    rows = common._rows(text)
    assert rows
    assert text == common.render(rows)
    assert "do not edit by hand" in text.lower()
    for bench, _figure, value, _unit, _peer, machine, date in rows:
        script = bench.strip("`").split()[0]
        assert (ROOT / "bench" / f"{script}.py").is_file(), bench
        assert "record(" in (ROOT / "bench" / f"{script}.py").read_text(encoding="utf-8")
        assert value, bench
        assert "cores" in machine, bench
        assert re.fullmatch(r"\d{4}-\d{2}-\d{2}", date), bench


def test_record_rewrites_only_its_own_bench(tmp_path: Path) -> None:
    common = _bench_common()
    table = tmp_path / "benchmarks.md"
    common.record("alpha", "old figure", 1.0, "s", table=table, machine="M, 2 cores",
                  date="2026-01-01")
    common.record("beta", "b figure", 1234.5, "kW", "peer 2x", table=table)
    common._started.discard((table, "alpha"))          # a new process of bench alpha
    common.record("alpha", "z figure", 0.000012, "V", table=table)
    common.record("alpha", "a figure", 0.5, "s", table=table)
    common.record("alpha", "a figure", 0.25, "s", table=table)      # the last value kept
    rows = common._rows(table.read_text(encoding="utf-8"))
    assert [(r[0], r[1], r[2], r[3], r[4]) for r in rows] == [
        ("`alpha`", "a figure", "0.250", "s", ""),
        ("`alpha`", "z figure", "1.2e-05", "V", ""),
        ("`beta`", "b figure", "1,234", "kW", "peer 2x")]
    assert all(r[5] == common.machine_short() for r in rows)
    assert table.read_text(encoding="utf-8") == common.render(rows)
