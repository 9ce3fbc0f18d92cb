"""Regenerate the command outputs that README.md and docs/*.md quote, from the current code.

A document marks each quoted output as

    <!-- figures:NAME -->
    ```
    $ essize ...
    (the output, or an excerpt of it)
    ```
    <!-- /figures:NAME -->

and this script runs each block's command (in-process, through typer's CliRunner, from the
repository's root, as the document writes it; a command quoted by several blocks runs
once) and rewrites what is between the markers, in every document that has them. Only
deterministic outputs are here, no timings (those are in docs/benchmarks.md, which the
bench/ scripts write). The ``slow`` blocks (the example's sizing with the network in the
loop) are run only with ``--slow``.

    python docs/readme_figures.py                   # rewrite the fast blocks of every document
    python docs/readme_figures.py --slow            # ... and the slow ones
    python docs/readme_figures.py --check [--slow]  # exit 1 naming the blocks that differ

The documents are README.md and every docs/*.md (:func:`documents`); a block's NAME is
the key of :data:`BLOCKS`, and every block must be quoted somewhere. An excerpt keeps the
table titles, header rows and chosen data rows of the sections it names; box-drawing border
lines are dropped, and whatever else is left out shows as ``...``. Tables are as rich draws
them on a pipe (150 characters wide, as ``essize`` does when its output is not a terminal):
the commands are run in a child process whose standard output is a pipe, whatever the
terminal this script is started from. tests/test_readme.py checks that every document
equals what :func:`generate` gives.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = ROOT / "docs"
BORDER = tuple("┏┡└┌├╭╰╞┗")
MARK = re.compile(r"(<!-- figures:(?P<name>[\w-]+) -->\n)(?P<body>.*?)"
                  r"(<!-- /figures:(?P=name) -->)", re.S)


@dataclass(frozen=True)
class Section:
    """Which part of one table (or line) of the output to keep: ``title`` matches the
    line that starts it; ``rows`` match the data rows kept (None: all); ``columns`` is how
    many leading columns to keep (None: all; the rest shows as ``...``); lines matching
    ``exclude`` are left out (e.g. a timing printed right after a kept line)."""

    title: str
    rows: tuple[str, ...] | None = None
    columns: int | None = None
    exclude: tuple[str, ...] = ()


@dataclass(frozen=True)
class Block:
    """A quoted block: the command (as the document shows it after ``$``), the sections of
    its output kept (empty: the whole output) and substitutions (regex, replacement)
    applied to the output (paths of this machine, long lists); ``slow``: run only on
    request (not in the test suite)."""

    command: str
    sections: tuple[Section, ...] = ()
    subs: tuple[tuple[str, str], ...] = ()
    exit_code: int = 0
    slow: bool = False


ROOT_SUB = (re.escape(str(ROOT)) + r"/(?:configs/)?", ".../")

PAPER = "essize paper"
PROFILE = "essize profile configs/example-metro.yaml"
SIZE = "essize size configs/example-metro.yaml"

# the blocks, by the document that quotes them (a document may quote any of them)
BLOCKS: dict[str, Block] = {
    # docs/cli.md: each command's output
    "regen": Block("essize regen"),
    "paper": Block(PAPER, (
        Section(r"^Fig\. 6 on the Section IV circuit", (
            r"powering: energy at the pantograph", r"braking: energy at the pantograph",
            r"lowest train voltage", r"energy burnt in the braking resistor")),)),
    "timetable": Block("essize timetable configs/example-metro.yaml --period am-peak", (
        Section(r"^Service periods", (r"^│ early ", r"^│ am-peak ")),
        Section(r"^Interstations, am-peak", ()),
        Section(r"^Stations, am-peak", (r"^│ Mill Lane ",)))),
    "profile-example": Block(PROFILE, (
        Section(r"^Network per period \(per hour of service\): scenario weekday$"),
        Section(r"^Network per period \(per hour of service\): scenario SS5 outage$",
                (r"^│ curtailed traction ", r"^│ lowest train voltage ")),
        Section(r"^Energy balance over an average service day"))),
    "profile-paper": Block("essize profile configs/paper-case.yaml", (
        Section(r"^warning: supply\.regen_max_voltage_v"),
        Section(r"^Network over the single run")),
        subs=((r"(no-load voltage of supply\.substations\.0 \([^)]*\)),.*", r"\1, ..."),)),
    "size-example": Block(SIZE, (
        Section(r"^Alternatives \(best"),
        Section(r"^Sizes per alternative and site", (r"^│ reversible ",)),
        Section(r"^Verification in the network", (r"^│ Recovered \(fall", r"^│ Net benefit ")),
        Section(r"^Sized with the network in the loop", exclude=(r"^solver ",))), slow=True),
    "evaluate": Block("essize evaluate configs/example-metro.yaml docs/examples/vendor-offer.yaml",
                      (Section(r"^Plan vendor-offer in the network", (
                          r"^│ capital ", r"^│ annual saving", r"^│ net annual benefit ",
                          r"^│ recovered: ", r"^│ returned by inverters ",
                          r"^│ fall in burnt energy ", r"^│ saved by bonding ",
                          r"^│ discounted payback ")),)),
    "bad-input": Block("essize regen --set train.mass_t=-1 --set train.mass_tt=3",
                       subs=(ROOT_SUB, (r"expected one of: .*", "expected one of: ...")),
                       exit_code=2),
    # docs/validation.md: the checks' figures
    "paper-table-iii": Block(PAPER, (
        Section(r"^Table III: regenerated share"),
        Section(r"^Published claims"))),
    "regen-closed-form": Block("essize regen", (Section(r"^numeric vs closed form"),)),
    "profile-balance": Block(PROFILE, (
        Section(r"^Energy balance over an average service day", (r"^│ residual, ",)),)),
    "profile-voltages": Block(PROFILE, (
        Section(r"^Network per period \(per hour of service\): scenario weekday$",
                (r"^│ curtailed traction ", r"^│ lowest train voltage ")),
        Section(r"^Network per period \(per hour of service\): scenario SS5 outage$",
                (r"^│ curtailed traction ", r"^│ lowest train voltage ")))),
    "size-verification": Block(SIZE, (
        Section(r"^Verification in the network"),
        Section(r"^Sized with the network in the loop", exclude=(r"^solver ",))), slow=True),
}


def _table_line(line: str) -> bool:
    return line.startswith(("┃", "│")) or line.startswith(BORDER)


def _cut(line: str, columns: int | None) -> str:
    """``line`` (a table row) with only its first ``columns`` cells, then ``...``."""
    if columns is None or not line.startswith(("┃", "│")):
        return line
    sep = line[0]
    cells = line[1:].split(sep)
    if len(cells) - 1 <= columns:          # the last split part is after the closing bar
        return line
    return sep + sep.join(cells[:columns]) + sep + " ... " + sep


def excerpt(output: str, sections: tuple[Section, ...]) -> str:
    """The lines of ``output`` the ``sections`` keep (see the module docstring)."""
    lines = [line.rstrip() for line in output.splitlines()]
    if not sections:
        return "\n".join(line for line in lines if line)
    kept: list[str] = []
    current: Section | None = None
    in_title = False
    for line in lines:
        if not line:
            continue
        table = _table_line(line)
        if not table and (current is None or not in_title):
            current = next((s for s in sections if re.search(s.title, line)), None)
            in_title = True
        elif table:
            in_title = False
        if line.startswith(BORDER):
            continue
        keep = current is not None and (
            not table or line.startswith("┃") or current.rows is None
            or any(re.search(r, line) for r in current.rows)) and not any(
            re.search(x, line) for x in current.exclude)
        if keep:
            kept.append(_cut(line, current.columns))
        elif not kept or kept[-1] != "...":
            kept.append("...")
    return "\n".join(kept)


def documents() -> list[Path]:
    """The documents whose blocks this script writes: README.md and every docs/*.md."""
    return [README, *sorted(DOCS.glob("*.md"))]


def _name(path: Path) -> str:
    return path.relative_to(ROOT).as_posix()


def _run_all(slow: bool) -> dict[str, str]:
    """Every block's text (the slow ones too if ``slow``), run in this process (whose
    stdout must not be a terminal); a command quoted by several blocks runs once."""
    sys.path.insert(0, str(ROOT))
    os.chdir(ROOT)
    import shlex

    from typer.testing import CliRunner

    from essize.cli import app

    runner = CliRunner()
    outputs: dict[str, str] = {}
    texts = {}
    for name, block in BLOCKS.items():
        if block.slow and not slow:
            continue
        if block.command not in outputs:
            res = runner.invoke(app, shlex.split(block.command)[1:])
            if res.exit_code != block.exit_code:
                raise SystemExit(f"{block.command}: exit {res.exit_code}, expected "
                                 f"{block.exit_code}\n{res.output}")
            outputs[block.command] = res.output
        out = outputs[block.command]
        for pattern, repl in block.subs:
            out = re.sub(pattern, repl, out)
        texts[name] = f"```\n$ {block.command}\n{excerpt(out, block.sections)}\n```\n"
    return texts


def generate(slow: bool = False) -> dict[str, str]:
    """The text of every block (name -> fenced block; the slow ones only if ``slow``),
    from a child process whose standard output is a pipe (so rich draws the tables as on
    a pipe)."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("FORCE_COLOR", "COLUMNS", "TTY_COMPATIBLE", "TTY_INTERACTIVE")}
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    env.setdefault("ESSIZE_WORKERS", "1")
    res = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--emit",
                          *(["--slow"] if slow else [])],
                         capture_output=True, text=True, cwd=ROOT, env=env, check=False)
    if res.returncode != 0:
        raise RuntimeError(f"docs/readme_figures.py --emit failed:\n{res.stdout}{res.stderr}")
    return json.loads(res.stdout)


def marked_blocks(text: str) -> dict[str, str]:
    """The marked blocks of a document's text (name -> text between the markers)."""
    return {m.group("name"): m.group("body") for m in MARK.finditer(text)}


def quoted() -> dict[Path, dict[str, str]]:
    """Every document's marked blocks (only the documents that have some)."""
    found = {path: marked_blocks(path.read_text(encoding="utf-8")) for path in documents()}
    return {path: blocks for path, blocks in found.items() if blocks}


def problems(made: dict[str, str]) -> list[str]:
    """What is wrong with the documents' blocks against ``made`` (from :func:`generate`):
    markers this script does not know, blocks no document quotes, and quoted blocks that
    differ from ``made`` (blocks missing from ``made``, e.g. slow ones, are not compared)."""
    out = []
    have = quoted()
    seen = set()
    for path, blocks in have.items():
        seen |= set(blocks)
        for name in sorted(set(blocks) - set(BLOCKS)):
            out.append(f"{_name(path)} has a marker this script does not know: {name}")
        for name in sorted(n for n in blocks if n in made and blocks[n] != made[n]):
            out.append(f"{_name(path)} block {name} differs from the current output")
    for name in sorted(set(BLOCKS) - seen):
        out.append(f"no document quotes the block {name}")
    return out


def rewrite(text: str, blocks: dict[str, str]) -> str:
    """``text`` with every marked block in ``blocks`` replaced by ``blocks[name]``."""
    def one(m: re.Match) -> str:
        return m.group(1) + blocks.get(m.group("name"), m.group("body")) + m.group(4)
    return MARK.sub(one, text)


def main(argv: list[str]) -> int:
    if argv and argv[0] == "--emit":
        json.dump(_run_all(slow="--slow" in argv), sys.stdout)
        return 0
    check, slow = "--check" in argv, "--slow" in argv
    if set(argv) - {"--check", "--slow"}:
        print(__doc__)
        return 2
    made = generate(slow)
    found = problems(made)
    if check:
        for problem in found:
            print(problem, file=sys.stderr)
        return 1 if found else 0
    unknown = [p for p in found if "does not know" in p]
    if unknown:
        print("\n".join(unknown), file=sys.stderr)
        return 1
    for path, blocks in quoted().items():
        text = path.read_text(encoding="utf-8")
        differ = sorted(n for n in blocks if n in made and blocks[n] != made[n])
        if differ:
            path.write_text(rewrite(text, made), encoding="utf-8")
        print(f"{_name(path)}: {len(differ)} of {len(blocks)} blocks rewritten")
    for problem in found:
        if problem.startswith("no document"):
            print(problem, file=sys.stderr)
    if not slow:
        print("slow blocks left as they were (--slow runs them)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
