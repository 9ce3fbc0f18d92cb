"""Parameter sweeps: many variants of one study, one row of key results each.

A *variant* is a mapping of dotted-key changes (``{"train.mass_t": 220.0}``) applied to a
base study with :func:`essize.config.study_with`. Variants come from a grid file
(:func:`variants_from_grid`: the cartesian product of lists of values), a cases file
(:func:`variants_from_cases`: one variant per CSV row) or ``--set`` options
(:func:`variants_from_sets`). :func:`run_sweep` evaluates them in this process or on a
``dask.distributed`` cluster and returns (and optionally writes) one row per variant.

A variant that cannot be built or evaluated gets its error in its row (``status`` =
``"error"``) and the others still run. With ``out``, the CSV is rewritten atomically after
every finished variant, and a later run with the same ``out`` skips the variants already
finished there (resume).
"""

from __future__ import annotations

import csv
import dataclasses
import gc
import hashlib
import io
import itertools
import json
import logging
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from contextlib import ExitStack, contextmanager
from pathlib import Path
from typing import Any

import pandas as pd
import yaml

from essize.config import Study, StudyLoader, parse_yaml_value, read_user_text, study_with
from essize.errors import MISSING, ConfigError, Problem
from essize.outputs import check_output, write_file_atomic
from essize.pipeline import key_results
from essize.progress import Progress, ProgressLike, RichProgress, as_progress

Variant = dict[str, Any]
Row = dict[str, Any]
Evaluate = Callable[[Study], Mapping[str, Any]]

#: The columns every sweep row starts with (the varied keys come between them and status).
HEAD = ("variant_id", "status", "error")
#: Seconds to wait for a Dask scheduler given by address before giving up.
CONNECT_TIMEOUT_S = 10.0

_SET_EXAMPLE = "e.g. --set train.mass_t=200,220,240"
_GRID_EXAMPLE = "e.g. train.mass_t: [200, 220, 240]"


# --------------------------------------------------------------------------------------
# variants and their ids


def variant_id(variant: Mapping[str, Any]) -> str:
    """A stable short id of a variant: the first 12 hex digits of the SHA-256 of its JSON
    (sorted keys, so the order of the changes does not matter; ``760`` and ``760.0`` are
    different variants)."""
    text = json.dumps(dict(variant), sort_keys=True, separators=(",", ":"), default=str,
                      ensure_ascii=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:12]


def _same(a: Any, b: Any) -> bool:
    """Two values are the same change (by their JSON, so 1 and True differ)."""
    return variant_id({"v": a}) == variant_id({"v": b})


def _bad_key(key: str) -> bool:
    return not key or any(not part.strip() or part != part.strip() for part in key.split("."))


def _product(keys: Sequence[str], values: Sequence[Sequence[Any]]) -> list[Variant]:
    """The cartesian product, the last key varying fastest."""
    return [dict(zip(keys, combo, strict=True)) for combo in itertools.product(*values)]


# --------------------------------------------------------------------------------------
# a grid file: {dotted.key: [v1, v2, ...]}


def _read_text(path: Path, option: str) -> str:
    """A grid or cases file, read as the study is (:func:`essize.config.read_user_text`:
    a FIFO, device or folder refused at once, the size bounded)."""
    return read_user_text(path, option, encoding="utf-8-sig")


def _compose(text: str, name: str) -> yaml.Node | None:
    try:
        return yaml.compose(text, Loader=StudyLoader)   # depth and aliases bounded
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = getattr(exc, "line", None) or (mark.line + 1 if mark is not None else None)
        what = getattr(exc, "problem", None) or str(exc)
        raise ConfigError([Problem("--grid", MISSING, f"valid YAML: syntax error: {what}",
                                   line, name)]) from None


def _construct(node: yaml.Node) -> Any:
    """The Python value of one composed node, with ``yaml.safe_load`` semantics."""
    return StudyLoader("").construct_document(node)


def _grid_entry(key_node: yaml.Node, value_node: yaml.Node, name: str
                ) -> tuple[str, list[Any] | None, list[Problem]]:
    """One ``key: [values]`` entry of a grid: the key, its values (None if unusable) and
    its problems."""
    line = key_node.start_mark.line + 1
    if not isinstance(key_node, yaml.ScalarNode) or _bad_key(str(key_node.value)):
        shown = key_node.value if isinstance(key_node, yaml.ScalarNode) else "<complex key>"
        return "", None, [Problem(str(shown), MISSING, "a dotted key such as train.mass_t",
                                  line, name)]
    key = str(key_node.value)
    value = _construct(value_node)
    if not isinstance(value, list) or not value:
        return key, None, [Problem(key, value, "a non-empty list of values, "
                                   f"{_GRID_EXAMPLE} (keys are dotted, not nested)",
                                   line, name)]
    problems = []
    for j, item_node in enumerate(value_node.value):
        if any(_same(value[j], value[i]) for i in range(j)):
            problems.append(Problem(key, value[j], "distinct values (this one is listed "
                                    "twice)", item_node.start_mark.line + 1, name))
    return key, value, problems


def variants_from_grid(path: str | Path) -> list[Variant]:
    """The variants of a grid file: a YAML mapping ``{dotted.key: [v1, v2, ...]}``, read
    with ``yaml.safe_load`` semantics, expanded to the cartesian product of its lists (in
    file order, the last key varying fastest).

    Raises
    ------
    ConfigError : a missing or unreadable file, YAML syntax errors, an empty file, a
        document that is not a mapping, a key that is not a dotted key or appears twice, a
        value that is not a non-empty list, a value listed twice under one key; each with
        the key path, the value and its line in the file
    """
    path = Path(path)
    name = str(path)
    node = _compose(_read_text(path, "--grid"), name)
    if node is None:
        raise ConfigError([Problem("--grid", name, f"a YAML mapping of dotted keys to lists "
                                   f"of values, {_GRID_EXAMPLE} (the file is empty)", 1,
                                   name)])
    if not isinstance(node, yaml.MappingNode) or not node.value:
        data = _construct(node)
        what = " with at least one key" if data == {} else ""
        raise ConfigError([Problem("--grid", type(data).__name__, "a YAML mapping of dotted "
                                   f"keys to lists of values{what}, {_GRID_EXAMPLE}",
                                   node.start_mark.line + 1, name)])
    keys: list[str] = []
    values: list[list[Any]] = []
    problems: list[Problem] = []
    seen: dict[str, int] = {}
    for key_node, value_node in node.value:
        key, items, found = _grid_entry(key_node, value_node, name)
        problems += found
        line = key_node.start_mark.line + 1
        if key in seen:
            problems.append(Problem(key, MISSING, "a key that appears once (also on line "
                                    f"{seen[key]})", line, name))
            continue
        if key:
            seen[key] = line
        if items is not None:
            keys.append(key)
            values.append(items)
    if problems:
        raise ConfigError(problems)
    return _product(keys, values)


# --------------------------------------------------------------------------------------
# a cases file: CSV, header = dotted keys, one variant per row


def _records(text: str, name: str) -> Iterator[tuple[int, list[str]]]:
    """The non-blank CSV records of ``text`` with the line each starts on."""
    reader = csv.reader(io.StringIO(text, newline=""))
    end = 0
    while True:
        try:
            record = next(reader)
        except StopIteration:
            return
        except csv.Error as exc:
            raise ConfigError([Problem("--cases", MISSING, f"valid CSV ({exc})",
                                       reader.line_num, name)]) from None
        start, end = end + 1, reader.line_num
        # a blank line is skipped; a row of empty cells is a variant that changes nothing
        if len(record) > 1 or (record and record[0].strip()):
            yield start, record


def _header(cells: list[str], line: int, name: str) -> list[Problem]:
    problems = []
    seen: dict[str, int] = {}
    for j, raw in enumerate(cells, 1):
        key = raw.strip()
        if not key:
            problems.append(Problem("--cases", f"column {j}", "a dotted key in every header "
                                    "cell (this one is empty)", line, name))
        elif _bad_key(key):
            problems.append(Problem(key, MISSING, "a dotted key such as train.mass_t", line,
                                    name))
        elif key in seen:
            problems.append(Problem(key, MISSING, "a column name that appears once (columns "
                                    f"{seen[key]} and {j})", line, name))
        else:
            seen[key] = j
    return problems


def _case(keys: list[str], cells: list[str], line: int, name: str
          ) -> tuple[Variant, list[Problem]]:
    """The variant of one CSV row (empty cells change nothing) and its problems."""
    if len(cells) != len(keys):
        return {}, [Problem("--cases", f"{len(cells)} cells", f"{len(keys)} cells, one per "
                            "header column (quote a cell that contains a comma, e.g. "
                            "\"[1, 2]\")", line, name)]
    variant: Variant = {}
    problems = []
    for key, cell in zip(keys, cells, strict=True):
        if not cell.strip():
            continue
        try:
            variant[key] = parse_yaml_value(cell, key, "--cases")
        except ConfigError as exc:
            problems += [dataclasses.replace(p, line=line, source=name) for p in exc.problems]
    return variant, problems


def variants_from_cases(path: str | Path) -> list[Variant]:
    """The variants of a cases file: a CSV whose header names dotted keys, one variant per
    row. Each cell is read with ``yaml.safe_load`` (``760``, ``0.3``, ``true``,
    ``"[1, 2]"``); an empty cell leaves its key unchanged in that row.

    Raises
    ------
    ConfigError : a missing, unreadable or empty file, a header without rows, an empty,
        malformed or repeated column name, a row with the wrong number of cells, a cell
        that is not YAML, two rows with the same changes; each with its line in the file
    """
    path = Path(path)
    name = str(path)
    records = list(_records(_read_text(path, "--cases"), name))
    if not records:
        raise ConfigError([Problem("--cases", name, "a CSV with a header row of dotted keys "
                                   "and one row per variant (the file is empty)", 1, name)])
    header_line, header = records[0]
    problems = _header(header, header_line, name)
    if problems:
        raise ConfigError(problems)
    if len(records) == 1:
        raise ConfigError([Problem("--cases", name, "at least one row of values below the "
                                   "header", header_line, name)])
    keys = [cell.strip() for cell in header]
    variants: list[Variant] = []
    first_line: dict[str, int] = {}
    for line, cells in records[1:]:
        variant, found = _case(keys, cells, line, name)
        problems += found
        if found:
            continue
        vid = variant_id(variant)
        if vid in first_line:
            problems.append(Problem("--cases", MISSING, "rows with different changes (this "
                                    f"row repeats line {first_line[vid]})", line, name))
            continue
        first_line[vid] = line
        variants.append(variant)
    if problems:
        raise ConfigError(problems)
    return variants


# --------------------------------------------------------------------------------------
# --set key=v1,v2,...


def _split_values(raw: str) -> list[str]:
    """Split at commas outside brackets, braces and quotes."""
    parts, depth, quote, start = [], 0, "", 0
    for i, ch in enumerate(raw):
        if quote:
            quote = "" if ch == quote else quote
        elif ch in "'\"":
            quote = ch
        elif ch in "[{(":
            depth += 1
        elif ch in "]})":
            depth = max(depth - 1, 0)
        elif ch == "," and depth == 0:
            parts.append(raw[start:i])
            start = i + 1
    parts.append(raw[start:])
    return parts


def _one_set(text: str) -> tuple[str, list[Any], list[Problem]]:
    """The key, values and problems of one ``key=v1,v2,...``."""
    key, sep, raw = text.partition("=")
    key = key.strip()
    if not sep or _bad_key(key):
        return key, [], [Problem(key or text, text, "dotted.key=v1,v2,... "
                                 f"({_SET_EXAMPLE})", source="--set")]
    if not raw.strip():
        return key, [], [Problem(key, raw, f"at least one value after '=' ({_SET_EXAMPLE})",
                                 source="--set")]
    values, problems = [], []
    for item in _split_values(raw):
        if not item.strip():
            problems.append(Problem(key, raw, "values separated by single commas (one is "
                                    "empty)", source="--set"))
            continue
        try:
            value = parse_yaml_value(item, key, "--set")
        except ConfigError as exc:
            problems += exc.problems
            continue
        if any(_same(value, v) for v in values):
            problems.append(Problem(key, value, "distinct values (this one is given twice)",
                                    source="--set"))
            continue
        values.append(value)
    return key, values, problems


def variants_from_sets(sets: Iterable[str]) -> list[Variant]:
    """The variants of ``--set key=v1,v2,...`` options: the cartesian product over the
    options (in the order given, the last varying fastest). Values are read with
    ``yaml.safe_load``; commas inside ``[]``, ``{}``, ``()`` or quotes do not split
    (``--set sizing.alternatives=[none,ess],[none]`` gives two values).

    Raises
    ------
    ConfigError : a missing ``=``, an empty or malformed key, a key given twice, an empty
        value list or value, a value that is not YAML, a value given twice
    """
    keys: list[str] = []
    values: list[list[Any]] = []
    problems: list[Problem] = []
    for text in sets:
        key, items, found = _one_set(text)
        problems += found
        if key in keys:
            problems.append(Problem(key, text, "each key in one --set only (give all its "
                                    "values there, separated by commas)", source="--set"))
        elif not found:
            keys.append(key)
            values.append(items)
    if problems:
        raise ConfigError(problems)
    if not keys:
        raise ConfigError([Problem("--set", MISSING, f"at least one key=v1,v2,... "
                                   f"({_SET_EXAMPLE})", source="--set")])
    return _product(keys, values)


# --------------------------------------------------------------------------------------
# evaluating one variant (runs in this process or on a Dask worker)


def _cell(value: Any) -> Any:
    """A changed value as it goes into its column: lists and mappings as JSON text (which
    is also YAML flow, so it can be pasted into a cases file)."""
    if isinstance(value, list | tuple | dict):
        return json.dumps(value, default=str, ensure_ascii=False)
    return value


def _message(exc: BaseException) -> str:
    if isinstance(exc, ConfigError):
        return str(exc)
    text = str(exc)
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _row_head(variant: Mapping[str, Any]) -> Row:
    return {"variant_id": variant_id(variant), **{k: _cell(v) for k, v in variant.items()}}


def _error_row(variant: Mapping[str, Any], exc: BaseException) -> Row:
    return {**_row_head(variant), "status": "error", "error": _message(exc)}


def evaluate_variant(study: Study, variant: Mapping[str, Any], solver: str = "CLARABEL",
                     evaluate: Evaluate | None = None) -> Row:
    """The sweep row of one variant: ``variant_id``, the changed values, ``status``,
    ``error`` and the key results. Never raises (an ``Exception`` becomes an error row).

    ``evaluate`` (default: :func:`essize.pipeline.key_results` with ``solver``, without
    verification) turns the changed study into a flat mapping of results; for a Dask run
    it must be picklable (a module-level function).
    """
    head = _row_head(variant)
    try:
        changed = study_with(study, dict(variant)) if variant else study
        if evaluate is None:
            results = key_results(changed, solver=solver, verify=False)
        else:
            results = evaluate(changed)
        if not isinstance(results, Mapping):
            raise TypeError(f"evaluate returned {type(results).__name__}, not a mapping")
        clash = [k for k in results if k in head or k in HEAD]
        if clash:
            raise ValueError(f"evaluate returned columns the sweep uses itself: {clash}")
        return {**head, "status": "ok", "error": "", **results}
    except Exception as exc:
        return _error_row(variant, exc)


# --------------------------------------------------------------------------------------
# tables: every frame goes through the CSV form, so that a returned frame is exactly what
# reading its file gives, however it was computed (in process, on Dask, resumed)


#: Columns that hold text whatever they look like: a hex id such as ``11731e008270`` (or
#: ``123456789012``) would otherwise be read back as a number (``inf``, ``1.2e11``).
TEXT_COLUMNS = ("variant_id", "status", "error", "study_hash", "best")


def _read_csv(source: Any) -> pd.DataFrame:
    frame = pd.read_csv(source, dtype=dict.fromkeys(TEXT_COLUMNS, str),
                        keep_default_na=False, na_values=[""])
    if "error" in frame.columns:
        frame["error"] = frame["error"].fillna("")
    return frame


def _frame(rows: Sequence[Row], keys: Sequence[str]) -> pd.DataFrame:
    """The rows as a table: variant_id, the varied keys, status, error, then every other
    column in the order it first appears; as read back from its CSV."""
    head = ["variant_id", *keys, "status", "error"]
    rest = dict.fromkeys(k for row in rows for k in row if k not in head)
    raw = pd.DataFrame(list(rows), columns=[*head, *rest])
    buffer = io.StringIO()
    raw.to_csv(buffer, index=False)
    buffer.seek(0)
    return _read_csv(buffer)


def _previous(out: Path) -> list[Row]:
    """The rows of an earlier sweep written to ``out`` (none if there is no such file)."""
    if not out.exists():
        return []
    problem = None
    try:
        frame = _read_csv(out)
    except pd.errors.EmptyDataError:
        return []
    except (OSError, UnicodeDecodeError, pd.errors.ParserError, ValueError) as exc:
        problem = f"cannot read it as CSV: {exc}"
    else:
        if not {"variant_id", "status"} <= set(frame.columns):
            problem = "it has no variant_id and status columns"
    if problem is not None:
        raise ConfigError([Problem("--out", str(out), "a new file or a CSV written by a sweep "
                                   f"(to resume it); {problem}: move it or choose another "
                                   "--out")])
    return [{k: v for k, v in rec.items() if not _missing(v)}
            for rec in frame.to_dict("records")]


def _missing(value: Any) -> bool:
    try:
        return bool(pd.isna(value))
    except (TypeError, ValueError):
        return False


def _write(out: Path, frame: pd.DataFrame) -> None:
    write_file_atomic(out, lambda tmp: frame.to_csv(tmp, index=False), option="--out")


# --------------------------------------------------------------------------------------
# checks of the arguments


def _check_variants(variants: Sequence[Mapping[str, Any]]) -> list[str]:
    """The ids of the variants; ConfigError for malformed or repeated variants."""
    problems, ids, first = [], [], {}
    for k, variant in enumerate(variants):
        if not isinstance(variant, Mapping):
            problems.append(Problem(f"variants.{k}", variant, "a mapping of dotted keys to "
                                    "values"))
            ids.append("")
            continue
        for key in variant:
            if not isinstance(key, str) or _bad_key(key) or key in HEAD:
                problems.append(Problem(f"variants.{k}", key, "dotted keys of the study "
                                        f"(not {', '.join(HEAD)})"))
        vid = variant_id(variant)
        if vid in first:
            problems.append(Problem(f"variants.{k}", dict(variant), "distinct variants (the "
                                    f"same as variant {first[vid]})"))
        first.setdefault(vid, k)
        ids.append(vid)
    if problems:
        raise ConfigError(problems)
    return ids


def _check_execution(workers: int | None, scheduler: str | None, out: Path | None) -> None:
    problems = []
    if workers is not None and scheduler is not None:
        problems.append(Problem("--workers", workers, "either --workers or --scheduler, "
                                "not both"))
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or workers < 1):
        problems.append(Problem("--workers", workers, "a whole number of workers >= 1"))
    if scheduler is not None and (not isinstance(scheduler, str) or not scheduler.strip()):
        problems.append(Problem("--scheduler", scheduler, "the address of a running Dask "
                                "scheduler, e.g. tcp://127.0.0.1:8786"))
    if out is not None:
        try:
            check_output(out, "--out")
        except ConfigError as exc:
            problems += exc.problems
    if problems:
        raise ConfigError(problems)


# --------------------------------------------------------------------------------------
# execution


Finish = Callable[[Row], None]


def _run_here(tasks: list[Mapping[str, Any]], study: Study, solver: str,
              evaluate: Evaluate | None, finish: Finish) -> None:
    for variant in tasks:
        finish(evaluate_variant(study, variant, solver, evaluate))


def _connect(client_class: Any, scheduler: str) -> Any:
    """A client connected to the scheduler at ``scheduler``; ConfigError if there is none."""
    failure = None
    try:
        return client_class(scheduler, timeout=CONNECT_TIMEOUT_S)
    except (OSError, ValueError, TypeError) as exc:
        failure = _message(exc)
    # The half-built client sits in a reference cycle; collect it now, while Dask's event
    # loop still runs, rather than in its __del__ at exit (where closing it times out).
    gc.collect()
    raise ConfigError([Problem("--scheduler", scheduler, "the address of a running Dask "
                               f"scheduler, e.g. tcp://127.0.0.1:8786 ({failure})")])


@contextmanager
def _client(workers: int | None, scheduler: str | None) -> Iterator[Any]:
    """A Dask client on a new local cluster of ``workers`` processes (one thread each) or on
    the scheduler at ``scheduler``; closed (and the local cluster shut down) on exit."""
    from dask.distributed import Client, LocalCluster

    with ExitStack() as stack:
        if scheduler is not None:
            stack.enter_context(client := _connect(Client, scheduler))
        else:
            # the dashboard on a free port (None means Dask's 8787: a second sweep, or
            # anything else there, would make it warn or fail)
            cluster = stack.enter_context(LocalCluster(
                n_workers=workers, threads_per_worker=1, processes=True,
                dashboard_address=":0", silence_logs=logging.ERROR))
            client = stack.enter_context(Client(cluster))
        yield client


def _run_dask(tasks: list[Mapping[str, Any]], study: Study, solver: str,
              evaluate: Evaluate | None, finish: Finish, workers: int | None,
              scheduler: str | None) -> None:
    from dask.distributed import as_completed

    with _client(workers, scheduler) as client:
        shared = client.scatter(study, broadcast=True)
        futures = {client.submit(evaluate_variant, shared, variant, solver, evaluate,
                                 pure=False): variant for variant in tasks}
        for future in as_completed(futures):
            variant = futures.pop(future)
            try:
                row = future.result()
            except Exception as exc:  # the task itself failed (a worker died, unpicklable)
                row = _error_row(variant, exc)
            future.release()
            finish(row)


@contextmanager
def _progress(progress: bool | ProgressLike) -> Iterator[Progress]:
    """``progress`` as a :class:`essize.progress.Progress`: True -> a rich display on
    stderr (for the span of the sweep), False -> none."""
    if progress is True:
        with RichProgress() as bar:
            yield bar
        return
    yield as_progress(None if progress is False else progress)


def study_hash(study: Study) -> str:
    """12 hex characters of the sha256 of the base study (every default filled in): a
    resumed sweep re-runs the rows of another base study."""
    text = json.dumps(study.model_dump(mode="json"), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def run_sweep(study: Study, variants: Sequence[Mapping[str, Any]], *,
              out: str | Path | None = None, workers: int | None = None,
              scheduler: str | None = None, progress: bool | ProgressLike = False,
              solver: str = "CLARABEL", evaluate: Evaluate | None = None) -> pd.DataFrame:
    """Evaluate every variant of ``study``; one row per variant, in the order of
    ``variants``.

    Columns: ``variant_id``, one per varied dotted key (its value; lists as JSON text),
    ``status`` (``"ok"`` or ``"error"``), ``error`` (the message, ``""`` when ok), then the
    key results (:func:`essize.pipeline.key_results`, or ``evaluate``'s mapping). A variant
    that fails (an impossible value, a solver error, any exception) gets its error in its
    row and the sweep goes on. The frame is the one its CSV reads back as (same columns,
    values and dtypes however it was run).

    Parameters
    ----------
    out : a CSV to write, atomically, after every finished variant. If it exists (from an
        earlier, perhaps interrupted sweep), variants already there with status ok and the
        same base study (column ``study_hash``) are not run again and their rows are kept;
        error rows and rows of another base study are run again. Rows of other variants
        in the file are kept, after this sweep's.
    workers : run on a new local Dask cluster of this many worker processes (one thread
        each); default: sequentially in this process
    scheduler : run on the running Dask cluster at this address (``tcp://host:port``); its
        workers need the same essize installed
    progress : True: a progress bar on stderr; or an :class:`essize.progress.Progress`
        (the stage ``sweep: variants``, advanced as each variant finishes)
    solver : the convex solver of the sizing
    evaluate : changed study -> mapping of results, instead of ``key_results``; picklable
        (module-level) for a Dask run

    Raises
    ------
    ConfigError : malformed or repeated variants, bad ``workers``/``scheduler``/``out``, an
        ``out`` file that is not a sweep's CSV, a scheduler that cannot be reached
    """
    out = Path(out) if out is not None else None
    _check_execution(workers, scheduler, out)
    ids = _check_variants(variants)
    keys = list(dict.fromkeys(k for v in variants for k in v))
    current = set(ids)
    earlier = _previous(out) if out is not None else []
    done: dict[str, Row] = {}
    stale: dict[str, Row] = {}
    base = study_hash(study)
    for row in earlier:
        vid = str(row.get("variant_id", ""))
        if vid in current:
            # a row of the same variant of another base study is run again
            ok = row.get("status") == "ok" and str(row.get("study_hash", base)) == base
            target = done if ok else stale
            target.setdefault(vid, row)
    others = [row for row in earlier if str(row.get("variant_id", "")) not in current]
    tasks = [v for v, vid in zip(variants, ids, strict=True) if vid not in done]

    def rows(with_stale: bool = False) -> list[Row]:
        found = [done.get(vid) or (stale.get(vid) if with_stale else None) for vid in ids]
        return [row for row in found if row is not None]

    with _progress(progress) as bar:
        bar.stage("sweep: variants", total=len(tasks))

        def finish(row: Row) -> None:
            row = {**row, "study_hash": base}
            done[row["variant_id"]] = row
            if out is not None:
                _write(out, _frame(rows(with_stale=True) + others, keys))
            bar.advance()

        if tasks and workers is None and scheduler is None:
            _run_here(tasks, study, solver, evaluate, finish)
        elif tasks:  # no cluster is started (or contacted) when everything is resumed
            n = None if workers is None else min(workers, len(tasks))
            _run_dask(tasks, study, solver, evaluate, finish, n, scheduler)
    if out is not None:
        _write(out, _frame(rows() + others, keys))
    return _frame(rows(), keys)
