"""Command-line interface: typer only. Each command parses, calls the library, prints.

Errors: :class:`~essize.errors.ConfigError` -> one clear message, exit code 2;
:class:`~essize.errors.SolverError` -> exit code 1; a traceback only with ``--debug``.
Long commands show their stages and a progress bar with elapsed time on stderr
(:mod:`essize.progress`) when stderr is a terminal and ``--json`` is not given.
"""

from __future__ import annotations

import atexit
import difflib
import errno
import gc
import json
import os
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.markup import escape
from typer.core import TyperCommand, TyperGroup

from essize import __version__, blas_threads  # noqa: F401  (before NumPy: one BLAS thread)
from essize.config import (
    Convention,
    Study,
    default_study_path,
    load_study,
)
from essize.errors import MISSING, ConfigError, EssizeError, ModelError, Problem, SolverError
from essize.outputs import check_replaceable
from essize.progress import NO_PROGRESS, Progress, RichProgress
from essize.stage_checks import check_stages, supply_warnings

EXIT_CODES = ("Exit codes: 0 done; 1 failure (a solver or the network could not give a "
              "trustworthy result); 2 bad input (study, option or file).")
SWEEP_EXIT_CODES = ("Exit codes: 0 every variant done; 1 a variant failed (every row is "
                    "written first, the failures counted on stderr) or a failure of the "
                    "sweep itself; 2 bad input (study, option or file).")
SUGGEST_CUTOFF = 0.75   # difflib ratio a mistyped option or command must reach to be named


def _near(word: str, choices: Any) -> list[str]:
    """The choices close to ``word`` (difflib ratio >= SUGGEST_CUTOFF): only these are
    suggested (click's own cutoff, 0.6, suggests ``--out`` for ``--bogus``)."""
    return difflib.get_close_matches(word, list(choices or []), n=3, cutoff=SUGGEST_CUTOFF)


class _Conventions:
    """What every essize command and the app share: boolean flags shown without a type
    placeholder (typer's rich help gives every flag, ``--help`` too, a ``<bool>``), and
    suggestions only for near matches."""

    def get_params(self, ctx: Any) -> list[Any]:
        params = super().get_params(ctx)          # type: ignore[misc]
        for param in params:
            if getattr(param, "is_flag", False) and not getattr(param, "count", False):
                param.metavar = ""                # rich help: no "<bool>" after a flag
        return params

    def parse_args(self, ctx: Any, args: list[str]) -> list[str]:
        try:
            return super().parse_args(ctx, args)  # type: ignore[misc]
        except Exception as exc:
            # typer vendors click (typer._click, private): its NoSuchOption by name
            if type(exc).__name__ == "NoSuchOption":
                opts = [o for p in super().get_params(ctx)   # type: ignore[misc]
                        for o in (*p.opts, *p.secondary_opts) if o.startswith("--")]
                exc.possibilities = _near(exc.option_name, opts)  # type: ignore[attr-defined]
            raise


class EssizeCommand(_Conventions, TyperCommand):
    """A command of essize (see :class:`_Conventions`)."""


class EssizeGroup(_Conventions, TyperGroup):
    """The essize app (see :class:`_Conventions`); a mistyped command is answered with
    the near commands only."""

    def resolve_command(self, ctx: Any, args: list[str]) -> Any:
        try:
            return self._click_resolve_command(ctx, args)
        except Exception as exc:
            if type(exc).__name__ == "UsageError" and args:
                near = _near(args[0], self.commands)
                if near:
                    exc.message = (exc.message.rstrip(".") + ". Did you mean "  # type: ignore
                                   + ", ".join(repr(m) for m in near) + "?")
            raise


app = typer.Typer(
    name="essize",
    help="Size wayside energy storage and reversible substations for DC rail.",
    epilog=EXIT_CODES,
    no_args_is_help=True,
    context_settings={"help_option_names": ["-h", "--help"]},
    cls=EssizeGroup,
    suggest_commands=False,
    pretty_exceptions_enable=False,
)


def command(name: str, epilog: str = EXIT_CODES) -> Callable[[Callable], Callable]:
    """``app.command(name)`` with essize's conventions and the exit codes in its help."""
    return app.command(name, cls=EssizeCommand, epilog=epilog)


class GlobalOptions:
    """The options given before the command (``essize --debug ...``), for the command's
    error handling."""

    debug: bool = False


OPTIONS = GlobalOptions()
# at exit (after the handlers registered later, the worker pool's among them), leave the
# objects of a finished command out of the interpreter's last garbage collections: with
# NumPy, pandas and numba's compiler loaded that saves a noticeable part of a short command
atexit.register(gc.freeze)

GC_FIRST = 1_000_000
"""Objects the collector tracks (allocated, not yet freed) before the process's first
garbage collection, against Python's 700; Python's thresholds after it. A command's
imports (pandas, numba) and numba's set-up on its first compiled call make some 260,000
objects that live to the end, and the collector's hundreds of passes over them were a
noticeable part of ``essize profile configs/example-metro.yaml``; a longer command collects
as before once past the first one."""


def _collect_late(first: int = GC_FIRST) -> None:
    """The first garbage collection after ``first`` objects, then Python's thresholds
    again (restored as it starts; the callback stays, idle, so that no other callback of
    that collection is skipped)."""
    thresholds = gc.get_threshold()
    done = []

    def restore(phase: str, info: dict) -> None:
        if phase == "start" and not done:
            done.append(True)
            gc.set_threshold(*thresholds)

    gc.callbacks.append(restore)
    gc.set_threshold(first, *thresholds[1:])


_collect_late()

# wide tables when piped or captured (rich would assume 80 columns); a terminal sets its own
out = Console(highlight=False, width=None if sys.stdout.isatty() else 150)
err = Console(stderr=True, highlight=False, soft_wrap=True)

StudyArg = Annotated[Path | None, typer.Argument(
    help="Study YAML file; default: the bundled paper case.", show_default=False)]
SetOpt = Annotated[list[str] | None, typer.Option(
    "--set", help="Override a study key: dotted.key=value (repeatable).",
    metavar="KEY=VALUE", show_default=False)]
JsonOpt = Annotated[bool, typer.Option("--json", help="Print one JSON object instead of tables.")]
FastOpt = Annotated[bool, typer.Option(
    "--fast", help="Screening: size every alternative in the nearest-site picture alone "
    "(sizing.network_in_loop empty) and verify it after; seconds, not the network's "
    "optimum, not for a decision.")]


def _version(value: bool) -> None:
    if value:
        typer.echo(f"essize {__version__}")
        raise typer.Exit()


@app.callback()
def main(
    debug: Annotated[bool, typer.Option("--debug", help="Show tracebacks on errors.")] = False,
    version: Annotated[bool, typer.Option("--version", callback=_version, is_eager=True,
                                          help="Print the version and exit.")] = False,
    no_cache: Annotated[bool, typer.Option(
        "--no-cache", help="Neither read nor write the on-disk cache of timetables "
        "(as ESSIZE_CACHE=0).")] = False,
) -> None:
    """essize: regenerative energy, DC networks and ESS sizing for DC rail."""
    OPTIONS.debug = debug
    if no_cache:
        os.environ["ESSIZE_CACHE"] = "0"      # this process and the workers it forks


def _given(name: str | None, given: tuple[Path | None, ...]) -> bool:
    """Whether ``name`` is (in, or a temporary sibling of) a path the user gave."""
    if not name:
        return False
    target = Path(os.path.abspath(name))
    for path in given:
        if path is None:
            continue
        mine = Path(os.path.abspath(path))
        if target == mine or mine in target.parents:
            return True
        if target.parent == mine.parent and target.name.startswith(f".{mine.name[:200]}."):
            return True
    return False


def os_error_message(exc: OSError) -> str:
    """``cannot OPERATION PATH: REASON`` for an OSError (the operation as the library
    named it with :func:`essize.outputs.doing`, else read from the error)."""
    path = exc.filename if exc.filename is not None else getattr(exc, "essize_path", None)
    op = getattr(exc, "essize_operation", None)
    if op is None:
        op = "rename" if exc.filename2 is not None else "access"
    where = f" {os.fsdecode(path)}" if path is not None else ""
    if exc.filename2 is not None:
        where += f" to {os.fsdecode(exc.filename2)}"
    reason = exc.strerror or str(exc) or type(exc).__name__
    code = errno.errorcode.get(exc.errno, "") if exc.errno else ""
    return f"cannot {op}{where}: {reason}" + (f" ({code})" if code else "")


@contextmanager
def errors_to_exit(*given: Path | None) -> Iterator[None]:
    """Map essize errors to a one-line (or one-list) message and an exit code; any
    ``OSError`` to ``cannot OPERATION PATH: REASON``, exit 2 when the path is one of
    ``given`` (the paths the user named) and 1 otherwise; a ``MemoryError`` to ``out of
    memory``, exit 1."""
    try:
        yield
    except OSError as exc:
        if OPTIONS.debug:
            raise
        names = (exc.filename, exc.filename2, getattr(exc, "essize_path", None))
        mine = any(_given(n if n is None else os.fsdecode(n), given) for n in names)
        err.print(f"[bold red]error:[/] {escape(os_error_message(exc))}")
        raise typer.Exit(2 if mine else 1) from None
    except (ConfigError, ModelError) as exc:
        if OPTIONS.debug:
            raise
        err.print(f"[bold red]error:[/] {escape(str(exc))}")
        raise typer.Exit(2) from None
    except SolverError as exc:
        if OPTIONS.debug:
            raise
        err.print(f"[bold red]solver error:[/] {escape(str(exc))}")
        raise typer.Exit(1) from None
    except MemoryError as exc:
        # a study too large for this process (numpy: "Unable to allocate 745. GiB for an
        # array ..."): a message, not a traceback
        if OPTIONS.debug:
            raise
        detail = f": {exc}" if str(exc) else ""
        err.print(f"[bold red]error:[/] out of memory{escape(detail)} (the study needs more "
                  "memory than this process may use: check its steps, headways, times and "
                  "distances)")
        raise typer.Exit(1) from None
    except EssizeError as exc:  # pragma: no cover - every error has a subclass above
        if OPTIONS.debug:
            raise
        err.print(f"[bold red]error:[/] {escape(str(exc))}")
        raise typer.Exit(1) from None


def _check_outputs(*outputs: tuple[str, Path | None, bool]) -> None:
    """Check every output location (option, path, is a folder) before anything is
    computed (:func:`essize.outputs.check_output`): a bad one is a ConfigError, exit 2."""
    from essize.outputs import check_output

    for option, path, folder in outputs:
        if path is not None:
            check_output(path, option, folder=folder)


def _load(study: Path | None, overrides: list[str] | None, warn: bool = False) -> Study:
    """The study (default: the bundled paper case); ``warn``: print its supply warnings
    (commands that put it on the network)."""
    s = load_study(study if study is not None else default_study_path(), overrides or [])
    return _warned(s) if warn else s


def _warned(study: Study) -> Study:
    """Print what the study implies that its user should know (on stderr, so that
    ``--json`` output stays one object), and pass it on."""
    for text in supply_warnings(study):
        err.print(f"[bold yellow]warning:[/] {escape(text)}")
    return study


def show_progress(as_json: bool) -> bool:
    """Whether to draw progress: only on a terminal (stderr a tty, not a pipe or a file,
    whatever FORCE_COLOR says) and never with ``--json``."""
    isatty = getattr(sys.stderr, "isatty", None)
    return not as_json and bool(isatty and isatty()) and err.is_terminal


@contextmanager
def progress_for(as_json: bool) -> Iterator[Progress]:
    """A :class:`essize.progress.RichProgress` on stderr for the span of a command when
    :func:`show_progress`, else :data:`essize.progress.NO_PROGRESS`."""
    if not show_progress(as_json):
        yield NO_PROGRESS
        return
    with RichProgress(err) as bar:
        yield bar


def _print_json(obj: object) -> None:
    sys.stdout.write(json.dumps(obj, indent=2, allow_nan=False) + "\n")


def _emit(payload: dict | Callable[[], dict], tables: Callable[[], list],
          written: list[Path], out_dir: Path | None, as_json: bool) -> None:
    """Print a command's result: one JSON object (with the files written), or its tables
    and a line saying what was written. ``payload``: the JSON object, or what makes it
    (called only for ``--json``: the tables do not need it)."""
    if as_json:
        obj = payload() if callable(payload) else payload
        _print_json({**obj, "written": [str(p) for p in written]})
        return
    for table in tables():
        out.print(table)
    if written:
        out.print(f"wrote {len(written)} file{'s' if len(written) > 1 else ''} to {out_dir}")


@command("regen")
def regen_cli(
    study: StudyArg = None,
    convention: Annotated[Convention | None, typer.Option(
        "--convention", help="Efficiency convention (default: the study's run.convention, "
        "physical unless set).", show_default=False)] = None,
    overrides: SetOpt = None,
    as_json: JsonOpt = False,
    csv: Annotated[Path | None, typer.Option(
        "--csv", help="Write the time series (t_s, v_mps, force_n, p_mech_kw, p_elec_kw, ...) "
        "to this CSV file.", show_default=False)] = None,
) -> None:
    """Phase energies and regenerated share of one run (paper eq. 17-25, Table III)."""
    from essize.regen import regen
    from essize.report.terminal import regen_table, write_series_csv

    with errors_to_exit(study, csv):
        _check_outputs(("--csv", csv, False))
        s = _load(study, overrides)
        result = regen(s, convention)
        if csv is not None:
            write_series_csv(result.series, csv)
        if as_json:
            _print_json(result.to_dict())
        else:
            out.print(regen_table(result, s.name or (study.stem if study else "paper-case")))


@command("timetable")
def timetable_cli(
    study: Annotated[Path, typer.Argument(help="Study YAML file with line: and timetable:.")],
    overrides: SetOpt = None,
    period: Annotated[str | None, typer.Option(
        "--period", help="Period whose interstations and stations are shown (default: the "
        "first).", show_default=False)] = None,
    as_json: JsonOpt = False,
    out_dir: Annotated[Path | None, typer.Option(
        "--out", help="Write the fleet time series, tables (CSV) and a trip plot here.",
        show_default=False)] = None,
) -> None:
    """Runs, trips and fleet of a line: run times, energies, regeneration per station."""
    from essize.report.terminal import timetable_tables, write_timetable_outputs
    from essize.timetable import timetable

    with errors_to_exit(study, out_dir):
        _check_outputs(("--out", out_dir, True))
        s = _load(study, overrides)
        names = [p.name for p in s.timetable.periods] if s.timetable else []
        if period is not None and period not in names:
            raise ConfigError([Problem("--period", period, "one of " + ", ".join(names))])
        result = timetable(s)
        written = write_timetable_outputs(result, out_dir) if out_dir is not None else []
        _emit(result.to_dict, lambda: timetable_tables(result, period or names[0]),
              written, out_dir, as_json)


@command("profile")
def profile_cli(
    study: Annotated[Path, typer.Argument(
        help="Study YAML with line:, timetable:, supply: (or run:, line:, supply: for a "
        "single run, as the paper's case).")],
    overrides: SetOpt = None,
    as_json: JsonOpt = False,
    out_dir: Annotated[Path | None, typer.Option(
        "--out", help="Write profiles, network time series (CSV) and plots here.",
        show_default=False)] = None,
) -> None:
    """Network of the fleet and per-site profiles of surplus regenerated power."""
    from essize.profiles import profile
    from essize.report.terminal import profile_tables, write_profile_outputs

    with errors_to_exit(study, out_dir):
        _check_outputs(("--out", out_dir, True))
        s = _load(study, overrides, warn=True)
        with progress_for(as_json) as bar:
            result = profile(s, progress=bar)
            if out_dir is not None:
                bar.stage("writing the outputs")
            written = write_profile_outputs(result, out_dir) if out_dir is not None else []
        _emit(result.to_dict, lambda: profile_tables(result), written, out_dir, as_json)


@command("size")
def size_cli(
    study: Annotated[Path, typer.Argument(help="Study YAML with line:, timetable:, supply: "
                                          "and sizing:.")],
    overrides: SetOpt = None,
    solver: Annotated[str, typer.Option(
        "--solver", help="CVXPY solver (an installed one, e.g. CLARABEL, HIGHS, SCS).")
    ] = "CLARABEL",
    as_json: JsonOpt = False,
    out_dir: Annotated[Path | None, typer.Option(
        "--out", help="Write the sizes per alternative and site (CSV), the verification "
        "and the optimal state of charge here.", show_default=False)] = None,
    fast: FastOpt = False,
) -> None:
    """Size ESS and reversible substations: alternatives, costs, payback, verification."""
    from essize.report.terminal import sizing_tables, write_sizing_outputs
    from essize.sizing import size

    with errors_to_exit(study, out_dir):
        _check_outputs(("--out", out_dir, True))
        s = _load(study, overrides, warn=True)
        with progress_for(as_json) as bar:
            result = size(s, solver=solver, progress=bar, fast=fast)
            if out_dir is not None:
                bar.stage("writing the outputs")
            written = write_sizing_outputs(result, out_dir) if out_dir is not None else []
        _emit(result.to_dict, lambda: sizing_tables(result), written, out_dir, as_json)


@command("evaluate")
def evaluate_cli(
    study: Annotated[Path, typer.Argument(help="Study YAML with line:, timetable:, supply: "
                                          "and sizing: (the costs and technologies).")],
    plan: Annotated[Path, typer.Argument(
        help="Plan YAML: inverters: [{site, power_kw, on_voltage_v}], ess: [{site, "
        "technology, energy_kwh, power_kw, charge_above_v, discharge_below_v}] (as "
        "written by essize size --out DIR to DIR/plans/).")],
    overrides: SetOpt = None,
    as_json: JsonOpt = False,
    out_dir: Annotated[Path | None, typer.Option(
        "--out", help="Write evaluation.json, evaluation.csv and plan.yaml here.",
        show_default=False)] = None,
    allow_below_no_load: Annotated[bool, typer.Option(
        "--allow-below-no-load", help="Accept an inverter's on-voltage or an ESS's charge "
        "threshold below the substations' no-load voltage U_0 (the device then takes the "
        "rectifiers' own power; a warning says so).")] = False,
) -> None:
    """Simulate a given plan in the network and value it: capital, annualised cost,
    recovered energy at the AC side, losses and curtailment, net benefit, NPV, payback.
    Thresholds outside [U_0, U_max] are refused (below U_0 only with
    --allow-below-no-load)."""
    from essize.plans import evaluate, load_plan, plan_warnings
    from essize.report.terminal import evaluation_table, write_evaluation

    with errors_to_exit(study, plan, out_dir):
        _check_outputs(("--out", out_dir, True))
        s = _load(study, overrides, warn=True)
        if s.sizing is None:
            raise ConfigError([Problem("sizing", MISSING, "a sizing: block (the plan's "
                                       "costs and technologies)")], study=str(study))
        p = load_plan(plan, s, allow_below_no_load)
        for text in plan_warnings(s, p):
            err.print(f"[bold yellow]warning:[/] {escape(text)}")
        with progress_for(as_json) as bar:
            ev = evaluate(s, p, progress=bar, allow_below_no_load=allow_below_no_load)
        written = write_evaluation(ev, out_dir) if out_dir is not None else []
        _emit(ev.to_dict, lambda: [evaluation_table(ev, p.name or plan.stem)], written,
              out_dir, as_json)


SolverOpt = Annotated[str, typer.Option(
    "--solver", help="CVXPY solver (an installed one, e.g. CLARABEL, HIGHS, SCS).")]




@command("run")
def run_cli(
    study: Annotated[Path | None, typer.Argument(
        help="Study YAML; default: the bundled example metro.", show_default=False)] = None,
    overrides: SetOpt = None,
    solver: SolverOpt = "CLARABEL",
    as_json: JsonOpt = False,
    out_dir: Annotated[Path | None, typer.Option(
        "--out", help="Write report.html, report.md, tables, time series, the resolved "
        "study and a manifest here (replaced only when complete).",
        show_default=False)] = None,
    fast: FastOpt = False,
) -> None:
    """The whole pipeline: timetable, network, profiles, sizing and verification."""
    from essize.config import default_run_study_path
    from essize.pipeline import run_study
    from essize.report.document import summary, write_run
    from essize.report.terminal import profile_tables, sizing_tables

    with errors_to_exit(study, out_dir):
        _check_outputs(("--out", out_dir, True))
        if out_dir is not None:      # replaced whole: only an earlier report, before computing
            check_replaceable(out_dir, "--out", "manifest.json")
        path = study if study is not None else default_run_study_path()
        s = _warned(load_study(path, overrides or []))
        with progress_for(as_json) as bar:
            result = run_study(s, solver=solver, progress=bar, fast=fast)
            if out_dir is not None:
                bar.stage("writing the report")
            written = (write_run(result, out_dir, source=path, solver=solver,
                                 overrides=overrides or [])
                       if out_dir is not None else [])

        def tables() -> list:
            out_tables = profile_tables(result.profiles)[1:]
            if result.sizing is not None:
                out_tables += sizing_tables(result.sizing)
            return out_tables

        _emit(_clean(summary(result)), tables, written, out_dir, as_json)


def _clean(obj):
    from essize.report.document import clean_json as clean

    return clean(obj)


@command("validate")
def validate_cli(
    study: Annotated[Path, typer.Argument(help="Study YAML file to check.")],
    overrides: SetOpt = None,
    as_json: JsonOpt = False,
) -> None:
    """Check a study (keys, types, values, cross-key consistency, the limits) and run its
    cheap stages (the runs and trips, the trains each period needs, the paper's single run)
    without the network or the sizing: what it accepts, the commands accept.

    With --json: {"valid": true, "study", "blocks", "commands", "warnings"}, or on an
    invalid study {"valid": false, "study", "problems": [{"path", "value", "expected",
    "line", "source"}]} and exit code 2.
    """
    with errors_to_exit(study):
        try:
            s = _load(study, overrides)
            check_stages(s)
            if not as_json:
                _warned(s)
        except ConfigError as exc:
            if not as_json:
                raise
            _print_json(invalid_json(exc, study))
            raise typer.Exit(2) from None
        blocks = [b for b in ("run", "line", "timetable", "supply", "scenarios", "sizing")
                  if getattr(s, b) is not None]
        stages = (["regen"] if s.run is not None else []) + (
            ["timetable"] if s.line is not None and s.timetable is not None else []) + (
            ["profile"] if s.supply is not None and (
                s.timetable is not None or (s.run is not None and s.line is not None))
            else []) + (
            ["size", "run"] if s.sizing is not None else [])
        if as_json:
            _print_json({"valid": True, "study": s.name, "blocks": blocks,
                         "commands": stages, "warnings": supply_warnings(s)})
        else:
            out.print(f"{study}: valid ({', '.join(blocks)}); it can run: "
                      f"{', '.join('essize ' + c for c in stages) or 'nothing yet'}")


def invalid_json(exc: ConfigError, study: Path | None = None) -> dict[str, Any]:
    """The JSON of ``validate --json`` for an invalid study: every problem with its
    ``path`` (dotted key), ``value`` (as written; null when missing), ``expected``,
    ``line`` (1-based, null when unknown) and ``source`` (file or ``--set``)."""
    def value(v: object) -> object:
        if v is MISSING:
            return None
        try:
            json.dumps(v, allow_nan=False)
            return v
        except (TypeError, ValueError):
            return str(v)

    return {"valid": False, "study": str(study) if study is not None else exc.study,
            "problems": [{"path": p.path, "value": value(p.value), "expected": p.expected,
                          "line": p.line, "source": p.source} for p in exc.problems]}


@command("init")
def init_cli(
    path: Annotated[Path, typer.Argument(help="Where to write the template study.")] = Path(
        "study.yaml"),
    force: Annotated[bool, typer.Option("--force", help="Overwrite an existing file.")] = False,
) -> None:
    """Write a commented template study (a small line, every block) to PATH."""
    from essize.init_study import TEMPLATE
    from essize.outputs import write_file_atomic

    with errors_to_exit(path):
        if path.exists() and not force:
            raise ConfigError([Problem("PATH", str(path), "a file that does not exist yet "
                                       "(or --force to overwrite it)")])
        write_file_atomic(path, lambda tmp: tmp.write_text(TEMPLATE, encoding="utf-8"), "PATH")
        out.print(f"wrote {path}; check it with: essize validate {path}")


@command("compare")
def compare_cli(
    studies: Annotated[list[Path], typer.Argument(
        help="Study YAML files, or folders written by essize run --out.")],
    overrides: SetOpt = None,
    solver: SolverOpt = "CLARABEL",
    as_json: JsonOpt = False,
    out_dir: Annotated[Path | None, typer.Option(
        "--out", help="Write compare.csv and compare.png here.", show_default=False)] = None,
) -> None:
    """Key results of several studies side by side, with the deltas to the first."""
    from essize.compare import compare, compare_table, write_compare

    with errors_to_exit(*studies, out_dir):
        _check_outputs(("--out", out_dir, True))
        with progress_for(as_json) as bar:
            frame = compare(studies, overrides or [], solver=solver, progress=bar)
        written = write_compare(frame, out_dir) if out_dir is not None else []
        _emit({"studies": _clean(frame.to_dict(orient="index"))},
              lambda: [compare_table(frame)], written, out_dir, as_json)


@command("sensitivity")
def sensitivity_cli(
    study: Annotated[Path, typer.Argument(help="Study YAML file (the base case).")],
    vary: Annotated[list[str], typer.Option(
        "--vary", help="KEY=LOW:HIGH, a one-at-a-time range around the base (repeatable).",
        metavar="KEY=LOW:HIGH")],
    overrides: SetOpt = None,
    solver: SolverOpt = "CLARABEL",
    as_json: JsonOpt = False,
    out_dir: Annotated[Path | None, typer.Option(
        "--out", help="Write sensitivity.csv and a tornado plot here.",
        show_default=False)] = None,
) -> None:
    """One-at-a-time sensitivity: the effect of each range on regenerated energy and on
    the optimal sizes, ranked, with a tornado plot."""
    from essize.sensitivity import parse_vary, sensitivity, sensitivity_table, write_tornado

    with errors_to_exit(study, out_dir):
        _check_outputs(("--out", out_dir, True))
        if out_dir is not None:      # replaced whole: only an earlier one, before computing
            check_replaceable(out_dir, "--out", "sensitivity.csv")
        base = _load(study, overrides, warn=True)
        ranges = parse_vary(vary)
        with progress_for(as_json) as bar:
            result = sensitivity(base, ranges, solver=solver, progress=bar)
        written = write_tornado(result, out_dir) if out_dir is not None else []
        _emit(_clean(result.to_dict()), lambda: sensitivity_table(result), written, out_dir,
              as_json)


@command("sweep", epilog=SWEEP_EXIT_CODES)
def sweep_cli(
    study: Annotated[Path, typer.Argument(help="Study YAML file (the base of every variant).")],
    grid: Annotated[Path | None, typer.Option(
        "--grid", help="YAML mapping of dotted keys to lists of values (a cartesian grid).",
        show_default=False)] = None,
    cases: Annotated[Path | None, typer.Option(
        "--cases", help="CSV with one variant a row; the columns are dotted keys.",
        show_default=False)] = None,
    values: Annotated[list[str] | None, typer.Option(
        "--set", help="KEY=V1,V2,... (repeatable; a grid over all of them).",
        metavar="KEY=V1,V2,...", show_default=False)] = None,
    workers: Annotated[int | None, typer.Option(
        "--workers", help="Run on a local Dask cluster with this many worker processes.",
        show_default=False)] = None,
    scheduler: Annotated[str | None, typer.Option(
        "--scheduler", help="Run on an existing Dask cluster (e.g. tcp://10.0.0.5:8786).",
        show_default=False)] = None,
    solver: SolverOpt = "CLARABEL",
    out_file: Annotated[Path | None, typer.Option(
        "--out", help="Results CSV; variants already in it are skipped (resume).",
        show_default=False)] = None,
    as_json: JsonOpt = False,
) -> None:
    """Batch study: one result row per variant (inputs varied, key results); a failing
    variant gets its error in its row and the batch goes on; the exit code is then 1, once
    every row is written."""
    from essize.sweep import (
        run_sweep,
        variants_from_cases,
        variants_from_grid,
        variants_from_sets,
    )

    with errors_to_exit(study, grid, cases, out_file):
        _check_outputs(("--out", out_file, False))
        given = [o for o, v in (("--grid", grid), ("--cases", cases), ("--set", values))
                 if v]
        if len(given) != 1:
            raise ConfigError([Problem("--grid / --cases / --set", given or MISSING,
                                       "exactly one way of giving the variants")])
        if workers is not None and scheduler is not None:
            raise ConfigError([Problem("--workers / --scheduler", [workers, scheduler],
                                       "one of them (a local cluster or an existing one)")])
        base = _load(study, [], warn=True)
        variants = (variants_from_grid(grid) if grid else variants_from_cases(cases)
                    if cases else variants_from_sets(values or []))
        with progress_for(as_json) as bar:
            frame = run_sweep(base, variants, out=out_file, workers=workers,
                              scheduler=scheduler, progress=bar, solver=solver)
        written = [out_file] if out_file is not None else []
        ok = int((frame["status"] == "ok").sum())
        failed = len(frame) - ok

        def tables() -> list:
            import pandas as pd
            from rich.table import Table
            from rich.text import Text

            from essize import fmt

            t = Table(title=f"Sweep: {len(frame)} variants, {ok} ok, {len(frame) - ok} "
                      "failed", title_justify="left")
            shown = [c for c in frame.columns if c in {"variant_id", "status", "error"}
                     or c in variants[0] or c in {"regenerated_mwh_per_year",
                                                  "burnt_mwh_per_year", "best",
                                                  "both_net_benefit_eur_per_year"}]
            cells = {}
            for c in shown:
                numeric = pd.api.types.is_numeric_dtype(frame[c])
                cells[c] = (fmt.column(frame[c].tolist(), c.rsplit(".", 1)[-1]) if numeric
                            else [fmt.MISSING if fmt.is_missing(v) else str(v)
                                  for v in frame[c]])
                t.add_column(Text(c if c in variants[0] else fmt.label(c)),
                             justify="right" if numeric else "left", overflow="fold")
            for i in range(len(frame)):
                t.add_row(*(Text(cells[c][i]) for c in shown))
            return [t]

        _emit({"variants": _clean(frame.to_dict(orient="records")), "failed": failed},
              tables, [p for p in written if p is not None], out_file, as_json)
    if failed:
        where = f" (in {out_file})" if out_file is not None else ""
        err.print(f"[bold red]error:[/] {failed} of {len(frame)} variant"
                  f"{'s' if len(frame) > 1 else ''} failed; their errors are in their rows"
                  f"{escape(where)}")
        raise typer.Exit(1)


@command("paper")
def paper_cli(
    out_dir: Annotated[Path | None, typer.Option(
        "--out", help="Write the data behind Figs. 6-13 (CSV) and plots (PNG) here.",
        show_default=False)] = None,
    overrides: SetOpt = None,
    as_json: JsonOpt = False,
) -> None:
    """Reproduce the reference paper: Table III and the published claims beside ours.

    Runs on the bundled paper case; --set changes it (e.g. --set train.rotating_mass_factor=1.08)
    to see how the paper's conclusions move.
    """
    from essize.paper import reproduce, write_outputs
    from essize.report.terminal import paper_tables

    with errors_to_exit(out_dir):
        _check_outputs(("--out", out_dir, True))
        rep = reproduce(_load(None, overrides))
        written = write_outputs(rep, out_dir) if out_dir is not None else []
        _emit(rep.to_dict, lambda: paper_tables(rep), written, out_dir, as_json)


if __name__ == "__main__":  # pragma: no cover
    app()
