"""An on-disk cache of what a study's network runs start from: its timetable (the driving
runs of every interstation, the trips and the fleets), which depends only on the study
and takes far longer to compute than to read back.

Where: ``$ESSIZE_CACHE_DIR``, else ``$XDG_CACHE_HOME/essize``, else ``~/.cache/essize``.
``ESSIZE_CACHE=0`` (or ``essize --no-cache ...``) neither reads nor writes it.

An entry's key is the SHA-256 of its kind, essize's version, the source of the modules
that compute it (so an edited checkout never reads what older code wrote), the versions
of Python, NumPy and pandas (the pickle's formats), and its inputs (the JSON of exactly
the study's keys the result depends on, given by the caller). An entry is a pickle of
(:data:`MAGIC`, key, value), written to a temporary file in the folder and renamed over
its name, so that a reader sees a whole entry or none; one that cannot be read (corrupt,
truncated, written by something else) or holds another key is ignored, and the computed
result written over it. The folder holds at most :data:`MAX_BYTES`: beyond it, the
entries used least recently go first. Failing to read or write the folder (read-only,
full) only means computing again. A pickle runs code when read: the folder is the user's
own, as Python's and numba's caches are; do not point ``ESSIZE_CACHE_DIR`` at a folder
others can write.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import os
import pickle
import platform
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any, TypeVar

T = TypeVar("T")

MAGIC = "essize-cache-1"
MAX_BYTES = 512 * 2**20      # the folder's bound (a day-mode timetable is tens of MB)
SUFFIX = ".pickle"


def enabled() -> bool:
    """Whether the cache is used (``ESSIZE_CACHE`` unset, or not 0/false/no/off)."""
    return os.environ.get("ESSIZE_CACHE", "1").strip().lower() not in {"0", "false", "no",
                                                                       "off"}


def cache_dir() -> Path:
    """The cache folder (see the module docstring); not made here."""
    given = os.environ.get("ESSIZE_CACHE_DIR")
    if given:
        return Path(given)
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg) if xdg and Path(xdg).is_absolute() else Path.home() / ".cache"
    return base / "essize"


@functools.cache
def code_digest(modules: tuple[str, ...]) -> str:
    """SHA-256 of essize's version and of the source files of ``modules`` (names of
    essize's modules or packages, relative to the package: ``"timetable"``,
    ``"config"``)."""
    from essize import __version__

    root = Path(__file__).resolve().parent
    h = hashlib.sha256(__version__.encode())
    for name in modules:
        path = root / name
        files = sorted(path.rglob("*.py")) if path.is_dir() else [path.with_suffix(".py")]
        for f in files:
            h.update(str(f.relative_to(root)).encode())
            h.update(f.read_bytes())
    return h.hexdigest()


def key_of(kind: str, inputs: str, modules: Iterable[str]) -> str:
    """The key of an entry: its kind, the code (:func:`code_digest`), the pickle's
    libraries and its inputs (a string, e.g. sorted JSON)."""
    import numpy
    import pandas

    h = hashlib.sha256()
    for part in (MAGIC, kind, code_digest(tuple(modules)), platform.python_version(),
                 numpy.__version__, pandas.__version__, inputs):
        h.update(part.encode())
        h.update(b"\0")
    return h.hexdigest()


def _path(kind: str, key: str) -> Path:
    return cache_dir() / f"{kind}-{key}{SUFFIX}"


def load(kind: str, key: str) -> Any | None:
    """The value stored under ``key``, or None (no entry, unreadable, another key)."""
    path = _path(kind, key)
    try:
        with path.open("rb") as handle:
            magic, stored_key, value = pickle.load(handle)
    except Exception:                # absent, corrupt, truncated, foreign: not an entry
        return None
    if magic != MAGIC or stored_key != key:
        return None
    with contextlib.suppress(OSError):
        os.utime(path)               # used now (the bound drops the least recent)
    return value


def store(kind: str, key: str, value: Any) -> Path | None:
    """Write ``value`` under ``key`` as every output is written
    (:func:`essize.outputs.write_file_atomic`: a temporary file beside it, fsynced, renamed;
    those of killed writers swept away); the path, or None where the folder cannot be
    written."""
    from essize.errors import ConfigError
    from essize.outputs import write_file_atomic

    folder = cache_dir()

    def write(tmp: Path) -> None:
        with tmp.open("wb") as handle:
            pickle.dump((MAGIC, key, value), handle, protocol=pickle.HIGHEST_PROTOCOL)

    try:
        folder.mkdir(parents=True, exist_ok=True)
        path = write_file_atomic(_path(kind, key), write, option="cache")
    except (OSError, ConfigError, pickle.PicklingError, TypeError, AttributeError):
        return None
    _trim(folder)
    return path


def _trim(folder: Path, max_bytes: int = MAX_BYTES) -> None:
    """Drop the least recently used entries while the folder holds more than
    ``max_bytes``."""
    try:
        entries = sorted(((p.stat().st_mtime, p.stat().st_size, p)
                          for p in folder.glob(f"*{SUFFIX}")), key=lambda e: e[0])
    except OSError:
        return
    total = sum(size for _, size, _ in entries)
    for _, size, p in entries:
        if total <= max_bytes:
            break
        with contextlib.suppress(OSError):
            p.unlink()
            total -= size


def cached(kind: str, inputs: str, modules: Iterable[str], compute: Callable[[], T]) -> T:
    """``compute()``, read from the cache when an entry for ``inputs`` (and the code of
    ``modules``) is there, else computed and stored; without the cache
    (:func:`enabled`) just computed."""
    if not enabled():
        return compute()
    key = key_of(kind, inputs, modules)
    value = load(kind, key)
    if value is not None:
        return value
    value = compute()
    store(kind, key, value)
    return value
