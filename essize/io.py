"""Writing outputs safely: nothing half-written, nothing overwritten by a failed run.

Files are written to a temporary name beside their destination and renamed into place
(``os.replace`` is atomic on one file system); folders are built in a temporary sibling
folder and swapped in only when complete.

Permissions follow the umask as ``open`` and ``mkdir`` would give them (files 0644 and
folders 0755 under umask 022, 0600 and 0700 under 077): ``tempfile`` creates its files
0600 and its folders 0700 whatever the umask, so they are set before being moved into
place.
"""

from __future__ import annotations

import os
import shutil
import stat
import tempfile
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from essize.errors import ConfigError, Problem

_UMASK_LOCK = threading.Lock()


def current_umask() -> int:
    """The process's umask. POSIX can only read it by setting it, so it is set and put
    back at once, under a lock (no other essize thread sees the interim value; a thread
    creating files outside essize in that instant could, which is why this is done once a
    write, not per file)."""
    with _UMASK_LOCK:
        old = os.umask(0o077)
        os.umask(old)
    return old


def _file_mode(umask: int) -> int:
    return 0o666 & ~umask


def _dir_mode(umask: int) -> int:
    return 0o777 & ~umask


def _chmod_tree(root: Path, umask: int) -> None:
    """Folders (``root`` too) and files under ``root`` given the umask's modes (files
    keep an executable bit they were given, within the umask)."""
    os.chmod(root, _dir_mode(umask))
    for dirpath, dirnames, filenames in os.walk(root):
        for d in dirnames:
            os.chmod(os.path.join(dirpath, d), _dir_mode(umask))
        for f in filenames:
            full = os.path.join(dirpath, f)
            if os.path.islink(full):
                continue
            mode = _file_mode(umask)
            if os.stat(full).st_mode & stat.S_IXUSR:
                mode |= 0o111 & ~umask
            os.chmod(full, mode)


def _check_parent(path: Path, option: str) -> None:
    parent = path.parent
    if not parent.is_dir():
        raise ConfigError([Problem(option, str(path),
                                   f"an output path in an existing folder ({parent} does not "
                                   "exist)")])
    if path.is_dir():
        raise ConfigError([Problem(option, str(path), "a file path, not a folder")])


def write_file_atomic(path: str | Path, write: Callable[[Path], None], option: str = "output"
                      ) -> Path:
    """Call ``write(tmp_path)`` and move the result to ``path`` only if it succeeded (its
    mode the umask's, as a plain ``open`` would give: 0644 under umask 022)."""
    path = Path(path)
    _check_parent(path, option)
    umask = current_umask()
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        write(tmp_path)
        os.chmod(tmp_path, _file_mode(umask))
        os.replace(tmp_path, path)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()
    return path


@contextmanager
def atomic_dir(path: str | Path, option: str = "--out", *, replace: bool = False
               ) -> Iterator[Path]:
    """Yield a temporary folder to write into; on failure it is removed and ``path`` is left
    exactly as it was (an earlier good output survives a failed run).

    On success, with ``replace=True`` the temporary folder replaces ``path`` whole (for
    folders essize owns, such as a run's report); otherwise its files are moved into
    ``path`` (created if needed), one atomic rename each, and other files there are kept.
    Either way the folders and files written get the umask's modes (0755 and 0644 under
    umask 022) before they are moved.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ConfigError([Problem(option, str(path), "a folder path, not a file")])
    if not path.parent.is_dir():
        raise ConfigError([Problem(option, str(path),
                                   f"a folder whose parent exists ({path.parent} does not)")])
    umask = current_umask()
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent))
    try:
        yield tmp
        _chmod_tree(tmp, umask)
        if not replace:
            path.mkdir(exist_ok=True)
            for item in sorted(tmp.rglob("*")):
                target = path / item.relative_to(tmp)
                if item.is_dir():
                    target.mkdir(exist_ok=True)
                else:
                    os.replace(item, target)
            return
        old = None
        if path.exists():
            old = path.with_name(f".{path.name}.old-{os.getpid()}")
            os.replace(path, old)
        os.replace(tmp, path)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
