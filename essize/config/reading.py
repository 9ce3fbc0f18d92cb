"""YAML read safely: bounded nesting and alias expansion, YAML 1.2 floats, finite numbers,
regular files of bounded size only, and the line of every key path."""

from __future__ import annotations

import os
import re
import stat
from collections.abc import Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from pathlib import Path
from typing import Any

import yaml

from essize.errors import MISSING, ConfigError, Problem

# --------------------------------------------------------------------------------------
# YAML read safely: bounded nesting and alias expansion, YAML 1.2 floats, finite numbers

MAX_YAML_DEPTH = 64
"""Deepest nesting of mappings and lists a YAML study, plan, preset or ``--set`` value may
have [levels], aliases expanded (``train: [[[...]]]`` 65 levels deep is refused before
the tree is built; keys count as a level, the bundled studies need 7)."""

MAX_YAML_NODES = 100_000
"""Most YAML nodes (keys, values, list items) a document may expand to once every alias
(``*name``) is replaced by its anchor's content [-]: a guard against alias bombs
(``&a1 [*a0, *a0, ...]`` nested a few levels expands to billions). The bundled studies
have fewer than 1,000."""

MAX_INT_DIGITS = 30
"""Most digits an integer in a YAML file or a ``--set`` value may have [-] (Python refuses
to read more than 4,300; no quantity of a study needs more than a few)."""

MAX_FILE_BYTES = 16 * 1024 * 1024
"""Largest YAML file (study, plan, preset) read [bytes]; the bundled studies are < 10 kB."""

_OVERRIDDEN: ContextVar[dict[str, int] | None] = ContextVar("essize_yaml_limits", default=None)


def current_limit(key: str) -> int:
    """The YAML limit ``key`` (``max_yaml_depth``, ``max_yaml_nodes``, ``max_int_digits``,
    ``max_file_bytes``) in force: set by :func:`yaml_limits`, else the module's constant."""
    given = _OVERRIDDEN.get()
    if given is not None and key in given:
        return given[key]
    return {"max_yaml_depth": MAX_YAML_DEPTH, "max_yaml_nodes": MAX_YAML_NODES,
            "max_int_digits": MAX_INT_DIGITS, "max_file_bytes": MAX_FILE_BYTES}[key]


@contextmanager
def yaml_limits(**given: int) -> Iterator[None]:
    """YAML limits for the files and values read inside the block (``--set
    limits.max_yaml_nodes=N`` reads the study under them); others keep their value.
    Per thread and task (a context variable), so concurrent readers do not interfere."""
    known = ("max_yaml_depth", "max_yaml_nodes", "max_int_digits", "max_file_bytes")
    unknown = sorted(set(given) - set(known))
    if unknown:
        raise TypeError(f"unknown YAML limits {unknown}; known: {list(known)}")
    token = _OVERRIDDEN.set({**(_OVERRIDDEN.get() or {}), **given})
    try:
        yield
    finally:
        _OVERRIDDEN.reset(token)


# YAML 1.2 (core schema) floats that YAML 1.1 reads as text: 1e3, 1e-9, -2.5E+4, 1.0e3
_YAML12_FLOAT = re.compile(
    r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9][0-9_]*)[eE][-+]?[0-9]+$")
NON_FINITE_TEXT = frozenset({"nan", "inf", "+inf", "-inf", "infinity", "+infinity",
                              "-infinity", "+.inf", "-.inf", ".inf", ".nan"})
NOT_FINITE = ("not a finite number (inf or nan; a number beyond about 1.8e308 is read as "
               "inf); expected a finite number")
ASCII_INDEX = re.compile(r"[0-9]{1,18}")
_FLOAT_TAG = "tag:yaml.org,2002:float"
_INT_TAG = "tag:yaml.org,2002:int"
_MERGE_TAGS = frozenset({"tag:yaml.org,2002:merge", "tag:yaml.org,2002:value"})
_SURROGATE = re.compile("[\ud800-\udfff]")


class YamlLimitError(yaml.YAMLError):
    """A YAML document beyond :data:`MAX_YAML_DEPTH` or :data:`MAX_YAML_NODES`, found while
    it is composed (before any tree is built). ``path`` is the key path where it was found,
    ``line`` its 1-based line."""

    def __init__(self, problem: str, path: tuple[str, ...], mark: Any) -> None:
        self.problem = problem
        self.path = path
        self.line = mark.line + 1 if mark is not None else None
        super().__init__(problem)


class StudyLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` with limits, counted while the document is composed.

    Nesting deeper than ``max_depth`` levels, an alias that refers to its own anchor (a
    recursive structure) or more than ``max_nodes`` nodes once aliases are expanded raise
    :class:`YamlLimitError` at the node that exceeds the limit; the composed tree itself
    never holds an expanded alias, so the check costs memory in proportion to the text.
    Floats in YAML 1.2 form (``1e3``, ``1e-9``, ``-2.5E+4``), which YAML 1.1 reads as
    text, are read as floats. :func:`load_yaml_text` and :func:`parse_yaml_value` take
    the limits from the module's constants when called (a notebook or a server may raise
    them for a block of code: ``with yaml_limits(max_yaml_nodes=1_000_000): ...``, or for the
    process: ``essize.config.reading.MAX_YAML_NODES = 1_000_000``).
    """

    max_depth: int = MAX_YAML_DEPTH
    max_nodes: int = MAX_YAML_NODES

    def __init__(self, stream: Any) -> None:
        super().__init__(stream)
        self._cost: dict[int, tuple[int, int]] = {}   # id(node) -> (expanded nodes, height)
        self._expanded = 0
        self._path: list[str] = []
        self.aliases = 0
        self.alias_lines: dict[tuple[str, ...], int] = {}   # key path of an alias -> its line

    def _limit(self, problem: str, mark: Any) -> YamlLimitError:
        path = tuple(self._path[:4]) + (("...",) if len(self._path) > 4 else ())
        return YamlLimitError(problem, path, mark)

    def compose_node(self, parent: Any, index: Any) -> Any:
        event = self.peek_event()
        if isinstance(parent, yaml.SequenceNode):
            part = str(index)
        elif isinstance(parent, yaml.MappingNode):
            part = str(index.value)[:40] if isinstance(index, yaml.ScalarNode) else "<key>"
        else:
            part = None
        if part is not None:
            self._path.append(part)
        depth = len(self._path) + 1
        if depth > self.max_depth:
            raise self._limit(f"YAML nested deeper than {self.max_depth} levels "
                              "(limits.max_yaml_depth; "
                              "raise it with --set limits.max_yaml_depth=N)", event.start_mark)
        node = super().compose_node(parent, index)
        if isinstance(event, yaml.AliasEvent):
            self.aliases += 1
            self.alias_lines[tuple(self._path)] = event.start_mark.line + 1
            cost = self._cost.get(id(node))
            if cost is None:
                raise self._limit(f"the alias *{event.anchor} refers to its own anchor "
                                  "(a recursive structure)", event.start_mark)
            size, height = cost
            if depth - 1 + height > self.max_depth:
                raise self._limit(f"YAML nested deeper than {self.max_depth} levels once "
                                  f"the alias *{event.anchor} is expanded "
                                  "(limits.max_yaml_depth; "
                              "raise it with --set limits.max_yaml_depth=N)", event.start_mark)
            self._expanded += size
        else:
            if isinstance(node, yaml.ScalarNode):
                size, height = 1, 1
            else:
                children = (node.value if isinstance(node, yaml.SequenceNode)
                            else [n for pair in node.value for n in pair])
                costs = [self._cost[id(c)] for c in children]
                size = 1 + sum(c[0] for c in costs)
                height = 1 + max((c[1] for c in costs), default=0)
            self._cost[id(node)] = (size, height)
            self._expanded += 1
        if self._expanded > self.max_nodes:
            raise self._limit(f"YAML expands to more than {self.max_nodes:,} nodes once its "
                              "aliases are expanded (limits.max_yaml_nodes; "
                              "raise it with --set limits.max_yaml_nodes=N)",
                              event.start_mark)
        if part is not None:
            self._path.pop()
        return node


StudyLoader.add_implicit_resolver(_FLOAT_TAG, _YAML12_FLOAT, list("-+0123456789."))


def _int_digits(text: str) -> int:
    """Digits of an integer as YAML writes it (sign, ``_``, ``:`` and base prefix dropped)."""
    body = text.strip().lstrip("+-").replace("_", "").replace(":", "").lower()
    if body[:2] in ("0x", "0o", "0b"):
        body = body[2:]
    return len(body)


def shown(text: str) -> str:
    """A scalar as shown in a message: long ones shortened, with their length."""
    text = text.encode("utf-8", "backslashreplace").decode("utf-8")   # lone surrogates
    return text if len(text) <= 40 else f"{text[:20]}...({len(text):,} characters)"


def _scalar_problem(loader: StudyLoader, node: yaml.ScalarNode) -> str | None:
    """Why a scalar cannot be read (too many digits, a bad date, a lone surrogate), or None.

    Constructs the scalar (cached by the loader for :meth:`construct_document`)."""
    text = str(node.value)
    most = current_limit("max_int_digits")
    if node.tag == _INT_TAG and _int_digits(text) > most:
        return (f"expected a number of at most {most} digits (limits.max_int_digits); "
                f"this one has {_int_digits(text):,}")
    if node.tag in _MERGE_TAGS:   # ``<<: *base``: the constructor merges it
        return None
    try:
        value = loader.construct_object(node)
    except (ValueError, OverflowError, TypeError) as exc:
        return f"cannot read the value ({exc})"
    if isinstance(value, str):
        bad = _SURROGATE.search(value)
        if bad is not None:
            return (f"a text that can be written as UTF-8 (it holds the lone surrogate "
                    f"\\u{ord(bad.group()):04x})")
    return None


def _scan(loader: StudyLoader, node: yaml.Node, path: tuple[str, ...], lines: dict,
          problems: list[Problem], seen: set[int]) -> None:
    """Walk a composed tree once (an aliased node is entered at its first occurrence only):
    the 1-based line of every key path, duplicate keys and unusable scalars."""
    lines.setdefault(path, node.start_mark.line + 1)
    if id(node) in seen:
        return
    seen.add(id(node))
    if isinstance(node, yaml.ScalarNode):
        why = _scalar_problem(loader, node)
        if why is not None:
            problems.append(Problem(".".join(path), shown(str(node.value)), why,
                                    node.start_mark.line + 1))
    elif isinstance(node, yaml.MappingNode):
        keys: set[str] = set()
        for key_node, value_node in node.value:
            key = str(key_node.value) if isinstance(key_node, yaml.ScalarNode) else "<key>"
            if isinstance(key_node, yaml.ScalarNode):
                why = _scalar_problem(loader, key_node)
                if why is not None:
                    problems.append(Problem(".".join((*path, shown(key))), MISSING,
                                            f"a key that can be read: {why}",
                                            key_node.start_mark.line + 1))
                    continue
            if key in keys:
                problems.append(Problem(".".join((*path, key)), MISSING,
                                        "duplicate key (each key may appear once)",
                                        key_node.start_mark.line + 1))
            keys.add(key)
            lines[(*path, key)] = key_node.start_mark.line + 1
            _scan(loader, value_node, (*path, key), lines, problems, seen)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            _scan(loader, item, (*path, str(i)), lines, problems, seen)


def _unshare(value: Any) -> Any:
    """A copy of constructed YAML data in which no two places hold the same dict or list
    (an alias is constructed as the anchor's object; ``--set`` must change one place)."""
    if isinstance(value, dict):
        return {k: _unshare(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_unshare(v) for v in value]
    return value


def _load(text: str, base: tuple[str, ...] = ()
          ) -> tuple[Any, dict[tuple[str, ...], int], list[Problem]]:
    """Compose, check and construct one YAML document with :class:`StudyLoader`.

    Returns (data, lines, problems), data None for an empty document; ``problems``
    (duplicate keys, unusable scalars) empty means ``data`` is usable. Raises
    ``yaml.YAMLError`` (and its :class:`YamlLimitError`) for syntax errors and limits."""
    loader = StudyLoader(text)
    loader.max_depth = current_limit("max_yaml_depth")   # as set now
    loader.max_nodes = current_limit("max_yaml_nodes")
    loader._path = list(base)   # a --set value nests below its key
    try:
        node = loader.get_single_node()
        if node is None:
            return None, {}, []
        lines: dict[tuple[str, ...], int] = {}
        problems: list[Problem] = []
        _scan(loader, node, base, lines, problems, set())
        lines.update(loader.alias_lines)
        if problems:
            return None, lines, problems
        try:
            data = loader.construct_document(node)
        except (ValueError, OverflowError, TypeError) as exc:
            mark = node.start_mark
            return None, lines, [Problem(".".join(base), MISSING,
                                                f"cannot read the value ({exc})",
                                                mark.line + 1)]
        return (_unshare(data) if loader.aliases else data), lines, []
    finally:
        loader.dispose()


def check_regular_file(path: str | Path, option: str = "") -> Path:
    """Refuse at once a path that is not a regular file (a FIFO, device, socket or
    directory: reading one would block or never end).

    ``option`` is the key the path was given for (``--grid``, ``--cases``; empty for the
    study itself). Raises :class:`ConfigError` naming the path; a missing path raises
    ``FileNotFoundError`` so callers keep their own "not found" message.
    """
    path = Path(path)
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        raise
    except OSError as exc:
        raise ConfigError([Problem(option, str(path), f"cannot read the file ({exc.strerror})")]
                          ) from None
    if not stat.S_ISREG(mode):
        raise ConfigError([Problem(option, str(path), "cannot read the file: it is "
                                   f"{_file_kind(mode)}, not a regular file")]) from None
    return path


def _file_kind(mode: int) -> str:
    kinds = ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
             (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
             (stat.S_ISSOCK, "a socket"))
    return next((name for test, name in kinds if test(mode)), "not a regular file")


def read_user_text(path: str | Path, option: str = "", *, encoding: str = "utf-8",
                   max_bytes: int | None = None) -> str:
    """The text of a file the user named, read safely: a FIFO, device or directory is
    refused before it is opened and again after (opened non-blocking, then checked, so a
    path swapped in between cannot block), a file over ``max_bytes`` (default
    :data:`MAX_FILE_BYTES`) is refused.

    Raises :class:`ConfigError` with ``option`` as key and the path as value: "file not
    found", "cannot read the file (...)".
    """
    path = Path(path)
    max_bytes = current_limit("max_file_bytes") if max_bytes is None else max_bytes
    try:
        check_regular_file(path, option)
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except FileNotFoundError:
        raise ConfigError([Problem(option, str(path), "file not found")]) from None
    except OSError as exc:
        raise ConfigError([Problem(option, str(path),
                                   f"cannot read the file ({exc.strerror})")]) from None
    with os.fdopen(fd, "rb") as handle:
        try:
            info = os.fstat(handle.fileno())
            if not stat.S_ISREG(info.st_mode):
                raise ConfigError([Problem(option, str(path), "cannot read the file: it is "
                                           f"{_file_kind(info.st_mode)}, not a regular file")])
            raw = handle.read(min(info.st_size, max_bytes) + 1)
            while len(raw) <= max_bytes:                # a file that grew since fstat
                more = handle.read(1 << 16)
                if not more:
                    break
                raw += more
        except OSError as exc:
            raise ConfigError([Problem(option, str(path),
                                       f"cannot read the file ({exc.strerror})")]) from None
    if len(raw) > max_bytes:
        raise ConfigError([Problem(option, str(path), f"a file of at most {max_bytes:,} bytes "
                                   "(limits.max_file_bytes; raise it with --set "
                                   "limits.max_file_bytes=N)")])
    try:
        return raw.decode(encoding)
    except UnicodeDecodeError as exc:
        raise ConfigError([Problem(option, str(path),
                                   f"cannot read the file (not {encoding} text: {exc.reason} "
                                   f"at byte {exc.start})")]) from None


def load_yaml_text(text: str, name: str, what: str = "study",
                   blocks: str = "train:, environment:, run:, ...",
                   ) -> tuple[dict, dict[tuple[str, ...], int]]:
    """A YAML mapping read from ``text`` with :class:`StudyLoader`, and the 1-based line of
    every key path (``lines[("train", "mass_t")]``; list items by index, ``("a", "0")``).

    Raises :class:`ConfigError` (each problem with its line, ``name`` as source) for YAML
    syntax errors, the limits (:data:`MAX_YAML_DEPTH`, :data:`MAX_YAML_NODES`,
    :data:`MAX_INT_DIGITS`), non-finite numbers, duplicate keys, or a document that is not
    a mapping. ``what`` names the document in messages (study, plan, grid).
    """
    try:
        data, lines, problems = _load(text)
    except YamlLimitError as exc:
        raise ConfigError([Problem(".".join(exc.path), MISSING, exc.problem, exc.line, name)],
                          study=name, what=what) from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = mark.line + 1 if mark is not None else None
        problem = getattr(exc, "problem", None) or str(exc)
        raise ConfigError([Problem("", MISSING, f"YAML syntax error: {problem}", line, name)],
                          study=name, what=what) from None
    if problems:
        raise ConfigError([Problem(p.path, p.value, p.expected, p.line, name)
                           for p in problems], study=name, what=what)
    if not isinstance(data, dict):
        raise ConfigError([Problem("", type(data).__name__,
                                   f"the {what} must be a YAML mapping of blocks "
                                   f"({blocks})", 1, name)], study=name, what=what)
    return data, lines


def parse_yaml_value(raw: str, key: str, source: str = "--set") -> Any:
    """One value given on the command line (``--set KEY=RAW``, a sweep's cell), read as
    YAML with :class:`StudyLoader`: ``1e3`` is 1000.0, an empty text is None.

    Raises :class:`ConfigError` keyed ``key`` from ``source`` for a value that is not
    YAML, nests deeper than :data:`MAX_YAML_DEPTH` with the key, expands past
    :data:`MAX_YAML_NODES`, or holds an integer over :data:`MAX_INT_DIGITS` digits or a
    non-finite number.
    """
    if not raw.strip():
        return None
    base = tuple(key.split("."))
    try:
        value, _, problems = _load(raw, base)
    except YamlLimitError as exc:
        raise ConfigError([Problem(".".join(exc.path), shown(raw), exc.problem,
                                   source=source)]) from None
    except yaml.YAMLError as exc:
        raise ConfigError([Problem(key, raw, f"a YAML value ({exc.__class__.__name__})",
                                   source=source)]) from None
    if problems:
        raise ConfigError([Problem(p.path, p.value, p.expected, source=source)
                           for p in problems])
    return value


def read_yaml(path: str | Path, what: str = "study",
              blocks: str = "train:, environment:, run:, ..."
              ) -> tuple[dict, dict[tuple[str, ...], int]]:
    """Read a YAML mapping safely (:func:`read_user_text`, :func:`load_yaml_text`), and the
    line of every key path.

    Raises :class:`ConfigError` for a missing or unreadable file, a FIFO, device or
    directory, YAML syntax errors, the limits (nesting, alias expansion, integer digits),
    non-finite numbers, duplicate keys, or a document that is not a mapping.
    """
    text = read_user_text(path)
    return load_yaml_text(text, str(path), what, blocks)
