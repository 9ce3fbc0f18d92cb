"""Mutations of the bundled studies and a capped child process to run the CLI in, for
tests/test_fuzz.py.

A mutation is a small, printable record ``(kind, path, detail)`` applied to a plain copy
of a study (a ``dict`` read from YAML); hypothesis draws them one after another with
:func:`draw_mutation`, each on a path picked from the tree as it is after the ones before,
so a failing example prints as a short list a person can replay by hand.

:func:`run_capped` runs one CLI invocation in a forked child (typer's ``CliRunner``,
in-process, no fresh interpreter) under an address-space cap (``RLIMIT_AS``,
``MEMORY_CAP_BYTES`` beyond what it inherits) and a wall-clock cap (the parent kills the
child); the result comes back through a pipe.
"""

from __future__ import annotations

import contextlib
import copy
import json
import math
import os
import pickle
import resource
import select
import signal
import time
import traceback
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from hypothesis import strategies as st

ROOT = Path(__file__).resolve().parent.parent
MEMORY_CAP_BYTES = 2 * 1024 ** 3          # what the child may map beyond what it inherits
Path_ = tuple[Any, ...]                   # a path in the tree: dict keys and list indices


# --------------------------------------------------------------------------------------
# the studies


def load_plain(text: str) -> Any:
    """The study as plain data: YAML anchors unshared (a mutation stays where it is)."""
    return json.loads(json.dumps(yaml.safe_load(text)))


def bundled_studies() -> dict[str, str]:
    """Name -> YAML text of the bundled studies (configs/*.yaml) and of ``essize init``."""
    from essize.init_study import TEMPLATE

    texts = {p.stem: p.read_text(encoding="utf-8")
             for p in sorted((ROOT / "configs").glob("*.yaml"))}
    texts["init-template"] = TEMPLATE
    return texts


def dump(doc: Any) -> str:
    return yaml.safe_dump(doc, allow_unicode=True, sort_keys=False, width=10 ** 6)


# --------------------------------------------------------------------------------------
# the tree


def all_paths(doc: Any, prefix: Path_ = ()) -> list[Path_]:
    """Every node's path, the root's (``()``) first."""
    out = [prefix]
    if isinstance(doc, dict):
        for key, value in doc.items():
            out += all_paths(value, (*prefix, key))
    elif isinstance(doc, list):
        for index, value in enumerate(doc):
            out += all_paths(value, (*prefix, index))
    return out


def get(doc: Any, path: Path_) -> Any:
    for part in path:
        doc = doc[part]
    return doc


def put(doc: Any, path: Path_, value: Any) -> Any:
    """``doc`` with the node at ``path`` replaced (the root too)."""
    if not path:
        return value
    get(doc, path[:-1])[path[-1]] = value
    return doc


def dotted(path: Path_) -> str:
    return ".".join(str(p) for p in path) or "<root>"


def is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


# --------------------------------------------------------------------------------------
# the mutations

KINDS = ("delete", "wrong_type", "extreme_number", "scale_number", "text", "rename_key",
         "duplicate", "reorder", "overlap", "sites", "list_for_map", "unknown_key")

# numbers at and past the edges: zero, signs, subnormal, the float limits, ints past 64
# bits and past a float (10**400 has no float), and the non-finite ones
EXTREME_NUMBERS = (0, 0.0, -0.0, -1, -1e-9, 5e-324, 1e-300, 1e-12, 1e12, 1e300, 1e308,
                   1.7976931348623157e308, -1e308, 2 ** 63, -(2 ** 63) - 1, 10 ** 30,
                   10 ** 400, math.nan, math.inf, -math.inf)

_TEXT = st.text(st.characters(blacklist_categories=("Cs",)), min_size=0, max_size=40)
_LONG_NAMES = ("x" * 300, "Ω" * 5000, "a/../b", "../../etc/passwd", "CON", " ", "",
               "\t\n", "名前-駅", "😀🚆", "\u202eevil", "a\x00b", "x" * 200_000)
WRONG_VALUES = st.one_of(
    st.none(), st.booleans(), st.integers(-5, 5), st.sampled_from(["12 km", "abc", "", "1e3"]),
    st.just([]), st.just({}), st.just([1, 2, 3]), st.just({"x": 1}), st.just([{"a": None}]),
    st.just("2026-01-01"), st.just("07:00"))


@dataclass
class Mutation:
    kind: str
    path: Path_
    detail: Any = None

    def __repr__(self) -> str:
        detail = self.detail
        if isinstance(detail, str) and len(detail) > 60:
            detail = f"{detail[:20]!r}...({len(detail)} chars)"
        else:
            detail = repr(detail)
        return f"{self.kind}({dotted(self.path)}, {detail})"


def _range_lists(doc: Any) -> list[Path_]:
    """Paths of lists whose items are ranges (from_km/to_km)."""
    return [p for p in all_paths(doc)
            if isinstance(get(doc, p), list) and len(get(doc, p)) >= 1
            and all(isinstance(i, dict) and "from_km" in i and "to_km" in i
                    for i in get(doc, p))]


def _site_lists(doc: Any) -> list[Path_]:
    """Paths of lists of named places (stations, substations: name and km)."""
    return [p for p in all_paths(doc)
            if isinstance(get(doc, p), list) and len(get(doc, p)) >= 2
            and all(isinstance(i, dict) and "name" in i and "km" in i for i in get(doc, p))]


def targets(doc: Any, kind: str) -> list[Path_]:
    """The paths a mutation of ``kind`` can act on in ``doc``."""
    paths = all_paths(doc)
    nodes = [p for p in paths if p]                       # everything but the root
    leaves = [p for p in nodes if not isinstance(get(doc, p), dict | list)]
    found = {
        "delete": lambda: nodes, "wrong_type": lambda: nodes,
        "extreme_number": lambda: leaves,
        "scale_number": lambda: [p for p in leaves if is_number(get(doc, p))],
        "text": lambda: leaves,
        "rename_key": lambda: [p for p in nodes if isinstance(get(doc, p[:-1]), dict)],
        "duplicate": lambda: [p for p in nodes if isinstance(get(doc, p), list) and get(doc, p)],
        "overlap": lambda: [(*p, i) for p in _range_lists(doc) for i in range(len(get(doc, p)))],
        "sites": lambda: _site_lists(doc),
        "list_for_map": lambda: [p for p in nodes if isinstance(get(doc, p), dict | list)],
        "unknown_key": lambda: [p for p in paths if isinstance(get(doc, p), dict)],
    }
    found["reorder"] = found["duplicate"]
    return found[kind]()


def _detail(kind: str, node: Any) -> st.SearchStrategy[Any]:
    """What a mutation of ``kind`` on ``node`` writes (or how it acts)."""
    if kind == "wrong_type":
        return WRONG_VALUES
    if kind == "extreme_number":
        return st.one_of(st.sampled_from(EXTREME_NUMBERS),
                         st.floats(allow_nan=True, allow_infinity=True))
    if kind == "scale_number":
        return st.sampled_from((-1, 1e-6, 1e-3, 0.5, 2, 10, 1e3, 1e6))
    if kind in ("text", "rename_key"):
        return st.one_of(_TEXT, st.sampled_from(_LONG_NAMES))
    if kind == "duplicate":
        return st.integers(0, len(node) - 1)
    if kind == "reorder":
        return st.permutations(range(len(node))).map(list)
    if kind == "overlap":
        return st.sampled_from(("past_next", "reversed", "empty", "same_as_next",
                                "before_start", "past_end"))
    if kind == "sites":
        index = st.integers(0, len(node) - 1)
        return st.tuples(st.sampled_from(("same_km", "same_name", "swap_km", "between")),
                         index, index)
    if kind == "list_for_map":
        return st.sampled_from(("values", "wrapped", "items"))
    if kind == "unknown_key":
        return st.one_of(_TEXT, st.sampled_from(("dwel_s", "km", "name")))
    return st.none()


@st.composite
def draw_mutation(draw: Any, doc: Any, kinds: tuple[str, ...] = KINDS,
                  spare: Any = None) -> Mutation:
    """One mutation applicable to ``doc`` as it is now; ``spare(kind, path)`` true: that
    path is left out of that kind (the budget keys, until validate has their limits)."""
    kind = draw(st.sampled_from(kinds))
    paths = [p for p in targets(doc, kind) if spare is None or not spare(kind, p)]
    if not paths:                     # nothing to act on here: delete something instead
        kind, paths = "delete", targets(doc, "delete")
    if not paths:
        return Mutation("wrong_type", (), None)
    path = draw(st.sampled_from(paths))
    return Mutation(kind, path, draw(_detail(kind, get(doc, path))))


def _delete(doc: Any, path: Path_, _detail: Any) -> Any:
    del get(doc, path[:-1])[path[-1]]
    return doc


def _replace(doc: Any, path: Path_, detail: Any) -> Any:
    return put(doc, path, copy.deepcopy(detail))


def _scale(doc: Any, path: Path_, detail: Any) -> Any:
    return put(doc, path, get(doc, path) * detail)


def _rename_key(doc: Any, path: Path_, detail: Any) -> Any:
    parent = get(doc, path[:-1])
    items = [(detail if k == path[-1] else k, v) for k, v in parent.items()]
    parent.clear()
    parent.update(items)
    return doc


def _duplicate(doc: Any, path: Path_, detail: Any) -> Any:
    items = get(doc, path)
    items.insert(detail + 1, copy.deepcopy(items[detail]))
    return doc


def _reorder(doc: Any, path: Path_, detail: Any) -> Any:
    items = get(doc, path)
    items[:] = [items[i] for i in detail]
    return doc


def _overlap(doc: Any, path: Path_, detail: Any) -> Any:
    items, index = get(doc, path[:-1]), path[-1]
    item = items[index]
    nxt = items[index + 1] if index + 1 < len(items) else None
    lo, hi = item.get("from_km"), item.get("to_km")
    if not (is_number(lo) and is_number(hi)):
        return doc
    if detail == "past_next" and nxt is not None and is_number(nxt.get("to_km")):
        item["to_km"] = nxt["to_km"] + 0.1
    elif detail == "same_as_next" and nxt is not None:
        items.insert(index + 1, dict(item))
    elif detail == "reversed":
        item["from_km"], item["to_km"] = hi, lo
    elif detail == "empty":
        item["to_km"] = lo
    elif detail == "before_start":
        item["from_km"] = lo - 5.0
    else:                                                  # past_end
        item["to_km"] = hi + 100.0
    return doc


def _sites(doc: Any, path: Path_, detail: Any) -> Any:
    """Two places at one km, with one name, swapped, or one put midway to another."""
    how, i, j = detail
    items = get(doc, path)
    a, b = items[i], items[j]
    if how == "same_km":
        a["km"] = b["km"]
    elif how == "same_name":
        a["name"] = b["name"]
    elif how == "swap_km":
        a["km"], b["km"] = b["km"], a["km"]
    elif is_number(a["km"]) and is_number(b["km"]):
        a["km"] = (a["km"] + b["km"]) / 2 + 1e-9
    return doc


def _list_for_map(doc: Any, path: Path_, detail: Any) -> Any:
    node = get(doc, path)
    if isinstance(node, dict):
        new: Any = (list(node.values()) if detail == "values" else
                    [node] if detail == "wrapped" else [[k, v] for k, v in node.items()])
    else:
        new = ({str(i): v for i, v in enumerate(node)} if detail != "wrapped"
               else {"items": node})
    return put(doc, path, new)


def _unknown_key(doc: Any, path: Path_, detail: Any) -> Any:
    get(doc, path)[detail] = 1
    return doc


_APPLY = {"delete": _delete, "wrong_type": _replace, "extreme_number": _replace,
          "text": _replace, "scale_number": _scale, "rename_key": _rename_key,
          "duplicate": _duplicate, "reorder": _reorder, "overlap": _overlap, "sites": _sites,
          "list_for_map": _list_for_map, "unknown_key": _unknown_key}


def apply(doc: Any, mutation: Mutation) -> Any:
    """``doc`` with ``mutation`` applied (``doc`` may be changed in place)."""
    return _APPLY[mutation.kind](doc, mutation.path, mutation.detail)


# --------------------------------------------------------------------------------------
# the capped child


@dataclass
class Outcome:
    """What one CLI invocation did, as the parent sees it."""

    args: list[str]
    exit_code: int | None = None          # None: killed (time cap) or died
    stdout: str = ""
    stderr: str = ""
    exception: str | None = None          # repr of an exception that escaped the CLI
    traceback: str = ""
    warnings: list[str] = field(default_factory=list)
    seconds: float = 0.0
    killed: str | None = None             # "time cap" or "signal N"

    def brief(self) -> str:
        if self.killed:
            return f"killed ({self.killed}) after {self.seconds:.1f} s"
        if self.exception:
            last = self.traceback.strip().splitlines()[-3:]
            return f"exit {self.exit_code}, exception {self.exception}: {' | '.join(last)}"
        text = (self.stderr or self.stdout).strip().replace("\n", " | ")
        return f"exit {self.exit_code}: {text[:300]}"


def _inherited_bytes() -> int:
    """The address space this process has mapped already [B] (``/proc/self/statm``'s
    first field, in pages; 0 where there is no /proc). A forked child inherits its
    parent's: a pytest worker that has loaded numba's LLVM maps more than 2 GiB before the
    command allocates anything, so the cap is counted from there."""
    try:
        pages = int(Path("/proc/self/statm").read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return 0
    return pages * os.sysconf("SC_PAGE_SIZE")


def _child(args: list[str], cwd: Path, write_fd: int) -> None:
    """In the forked child: cap, run, send the Outcome, exit without pytest's cleanup."""
    code = 0
    try:
        os.setpgid(0, 0)              # its own group: the parent kills it and any children
        os.environ["ESSIZE_WORKERS"] = "1"   # no worker pool (see essize.workers)
        os.chdir(cwd)
        cap = _inherited_bytes() + MEMORY_CAP_BYTES
        resource.setrlimit(resource.RLIMIT_AS, (cap, cap))
        from typer.testing import CliRunner

        from essize.cli import app

        outcome = Outcome(args=args)
        start = time.monotonic()
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            result = CliRunner().invoke(app, args, catch_exceptions=True)
        outcome.seconds = time.monotonic() - start
        outcome.exit_code = result.exit_code
        outcome.stdout = result.stdout
        outcome.stderr = result.stderr
        if result.exception is not None and not isinstance(result.exception, SystemExit):
            outcome.exception = repr(result.exception)[:500]
            outcome.traceback = "".join(traceback.format_exception(*result.exc_info))[-4000:]
        outcome.warnings = sorted({f"{w.category.__name__}: {w.message}" for w in caught})
        data = pickle.dumps(outcome)
        with os.fdopen(write_fd, "wb") as pipe:          # its length first: a process the
            pipe.write(len(data).to_bytes(8, "little"))  # child forked holds the pipe open
            pipe.write(data)
    except BaseException:                                  # report it all
        code = 3
        with contextlib.suppress(BaseException):
            os.write(2, traceback.format_exc().encode())
    finally:
        os._exit(code)


def run_capped(args: list[str], cwd: Path, seconds: float) -> Outcome:
    """``essize ARGS`` in a forked child in ``cwd``, at most ``seconds`` of wall clock and
    MEMORY_CAP_BYTES of address space."""
    read_fd, write_fd = os.pipe()
    start = time.monotonic()
    pid = os.fork()
    if pid == 0:                                           # pragma: no cover - the child
        os.close(read_fd)
        _child(args, cwd, write_fd)
    os.close(write_fd)
    buffer = b""
    killed = None
    with os.fdopen(read_fd, "rb") as pipe:
        while len(buffer) < 8 or len(buffer) < 8 + int.from_bytes(buffer[:8], "little"):
            left = seconds - (time.monotonic() - start)
            if left <= 0:
                killed = "time cap"
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(pid, signal.SIGKILL)
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGKILL)
                break
            ready, _, _ = select.select([pipe], [], [], left)
            if ready:
                chunk = os.read(pipe.fileno(), 1 << 20)
                if not chunk:
                    break
                buffer += chunk
    os.waitid(os.P_PID, pid, os.WEXITED | os.WNOWAIT)    # exited, its pid still held:
    with contextlib.suppress(ProcessLookupError):        # then what it left running in
        os.killpg(pid, signal.SIGKILL)                   # its group, then reap it
    _, status = os.waitpid(pid, 0)
    elapsed = time.monotonic() - start
    if killed is None and os.WIFSIGNALED(status):
        killed = f"signal {os.WTERMSIG(status)}"
    if killed is None and len(buffer) > 8:
        try:
            outcome = pickle.loads(buffer[8:])
            outcome.seconds = elapsed
            return outcome
        except Exception:                                  # a torn pipe
            killed = "no result from the child"
    if killed is None:
        killed = f"child exited {os.waitstatus_to_exitcode(status)} without a result"
    return Outcome(args=args, seconds=elapsed, killed=killed)
