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
from contextlib import contextmanager, suppress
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


#: The longest file name most file systems take (ext4, XFS, APFS, NTFS: 255 bytes).
NAME_MAX_BYTES = 255

_KINDS = ((stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
          (stat.S_ISFIFO, "a FIFO"), (stat.S_ISSOCK, "a socket"), (stat.S_ISDIR, "a folder"),
          (stat.S_ISREG, "a file"))


def _kind(mode: int) -> str:
    return next((name for test, name in _KINDS if test(mode)), "not a regular file")


def _probe(folder: Path, option: str, path: Path) -> None:
    """ConfigError unless a file can be created in ``folder`` (a real try, removed at once:
    the only test that holds for root, read-only file systems and /proc alike)."""
    try:
        fd, tmp = tempfile.mkstemp(prefix=".essize-probe.", suffix=".tmp", dir=folder)
    except OSError as exc:
        raise ConfigError([Problem(option, str(path), f"a path in a writable folder (cannot "
                                   f"create a file in {folder}: {exc.strerror or exc})")]
                          ) from None
    os.close(fd)
    os.unlink(tmp)


def _check_name(path: Path, option: str) -> None:
    if len(os.fsencode(path.name)) > NAME_MAX_BYTES:
        raise ConfigError([Problem(option, str(path), f"a file name of at most "
                                   f"{NAME_MAX_BYTES} bytes (this one has "
                                   f"{len(os.fsencode(path.name))})")])


def _check_parent_folder(path: Path, option: str) -> Path:
    parent = path.parent
    if not parent.exists():
        raise ConfigError([Problem(option, str(path), f"a path in an existing folder "
                                   f"({parent} does not exist)")])
    if not parent.is_dir():
        raise ConfigError([Problem(option, str(path), f"a path in a folder ({parent} is "
                                   f"{_kind(parent.stat().st_mode)}, not a folder)")])
    return parent


def _normal(path: str | Path) -> Path:
    """``path``, absolute when its last part is empty, ``.`` or ``..`` (so that its parent
    and its name are the real ones)."""
    path = Path(path)
    if not path.name or path.name in {".", ".."}:
        path = Path(os.path.abspath(path))
    return path


def check_replaceable(path: str | Path, option: str, marker: str) -> Path:
    """Check that a report folder ``path`` may be replaced whole: it does not exist, is
    empty, or holds ``marker`` (the file every report of that kind has, e.g. a run's
    ``manifest.json``): an earlier report. Any other folder (``--out ~``, a project
    folder) is refused, since replacing it would delete its files. Returns ``path``;
    raises ConfigError (key ``option``)."""
    path = _normal(path)
    if not path.is_dir() or (path / marker).exists():
        return path
    try:
        entries = sorted(p.name for p in path.iterdir())
    except OSError as exc:
        raise ConfigError([Problem(option, str(path), f"a folder that can be listed "
                                   f"({exc.strerror or exc})")]) from None
    if not entries:
        return path
    shown = ", ".join(entries[:3]) + (", ..." if len(entries) > 3 else "")
    raise ConfigError([Problem(option, str(path), f"a new or empty folder, or an earlier "
                               f"report (one with {marker}): this folder holds "
                               f"{len(entries)} other entr{'y' if len(entries) == 1 else 'ies'}"
                               f" ({shown}) that replacing it would delete")])


def check_output(path: str | Path, option: str = "output", *, folder: bool = False,
                 replace_special: bool = False) -> Path:
    """Check, before anything is computed, that ``path`` can be written: its folder exists,
    is a folder and a file can be created in it; its name fits (255 bytes); what is there
    already is of the right kind: for a file (``folder=False``) a regular file, not a
    folder, a device (``/dev/full``), a FIFO, a socket or a symbolic link (these only with
    ``replace_special=True``: the atomic rename would replace the device or the link with
    a file); for a folder (``folder=True``) a folder, in which files can be created.

    Returns ``path``. Raises ConfigError (key ``option``, the path as value) saying what
    is wrong.
    """
    path = _normal(path)
    _check_name(path, option)
    parent = _check_parent_folder(path, option)
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        st = None
    except OSError as exc:
        raise ConfigError([Problem(option, str(path), f"a path that can be checked "
                                   f"({exc.strerror or exc})")]) from None
    if folder:
        mode = os.stat(path).st_mode if st is not None else None
        if mode is not None and not stat.S_ISDIR(mode):
            what = "" if stat.S_ISREG(mode) else f" (this is {_kind(mode)})"
            raise ConfigError([Problem(option, str(path), f"a folder path, not a file{what}")])
        if st is not None:
            _probe(path, option, path)
    elif st is not None:
        if stat.S_ISLNK(st.st_mode) and not replace_special:
            raise ConfigError([Problem(option, str(path), "a path that is not a symbolic "
                                       "link (writing would replace the link with a file; "
                                       f"give its target {os.path.realpath(path)} instead)")])
        mode = os.stat(path).st_mode if stat.S_ISLNK(st.st_mode) else st.st_mode
        if stat.S_ISDIR(mode):
            raise ConfigError([Problem(option, str(path), "a file path, not a folder")])
        if not stat.S_ISREG(mode) and not replace_special:
            raise ConfigError([Problem(option, str(path), f"a regular file or a new path "
                                       f"(this is {_kind(mode)}, which writing would "
                                       "replace with a file)")])
    _probe(parent, option, path)
    return path


def safe_name(text: str, max_bytes: int = 200) -> str:
    """``text`` (a name the user wrote: a period, a site, a scenario) as one file-name
    component: path separators, NUL and other control characters as ``_``, a leading dot
    as ``_`` (no hidden file, no ``..``), cut to ``max_bytes`` bytes of UTF-8 (default
    200, leaving room for a prefix and an extension within 255) at a character boundary;
    an empty result is ``_``."""
    cleaned = "".join("_" if ch in "/\\" or ord(ch) < 32 or ord(ch) == 127 else ch
                      for ch in str(text))
    if cleaned.startswith("."):
        cleaned = "_" + cleaned[1:]
    raw = cleaned.encode("utf-8", "surrogatepass")
    if len(raw) > max_bytes:
        cleaned = raw[:max_bytes].decode("utf-8", "ignore")
    return cleaned or "_"


def _check_parent(path: Path, option: str) -> None:
    check_output(path, option)


@contextmanager
def doing(operation: str, path: str | Path) -> Iterator[None]:
    """Name the operation of an ``OSError`` raised inside (``essize_operation``, e.g.
    ``"write"``; ``essize_path``, the output it was for, when the error has no file name),
    for the CLI's message; the error itself goes on unchanged."""
    try:
        yield
    except OSError as exc:
        if getattr(exc, "essize_operation", None) is None:
            exc.essize_operation = operation  # type: ignore[attr-defined]
            exc.essize_path = str(path)  # type: ignore[attr-defined]
        raise


def _fsync(path: Path) -> None:
    """Flush a written file to the disk (so that the rename publishes complete data)."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


class WritingFolders:
    """The temporary folders this process is writing, by real path (it holds their writer
    locks: taking their folder lock too would wait for itself)."""

    def __init__(self) -> None:
        self.paths: set[str] = set()

    def __contains__(self, path: object) -> bool:
        return path in self.paths


#: this process's temporary folders being written (:func:`atomic_dir`)
WRITING = WritingFolders()


@contextmanager
def _folder_lock(folder: Path) -> Iterator[None]:
    """Hold an exclusive ``flock`` on ``folder`` itself (no lock file is left behind): the
    short sections that create temporary outputs, swap them into place and sweep away
    those of dead writers are serialised between processes (two ``essize run --out rep``
    cannot interleave their renames). Without ``fcntl`` (Windows) nothing is locked."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield
        return
    if os.path.realpath(folder) in WRITING:    # a temporary folder this process writes
        yield
        return
    fd = os.open(folder, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)            # releases the lock


def _lock_fd(fd: int) -> bool:
    """Take an exclusive ``flock`` on ``fd`` without waiting; False if another process
    holds it (its writer is alive)."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return False
    return True


def _alive(lock: Path) -> bool:
    """Whether a live writer holds a ``flock`` on ``lock`` (a temporary file or folder;
    one that cannot be opened counts as held: it is left alone)."""
    try:
        fd = os.open(lock, os.O_RDONLY)
    except FileNotFoundError:
        return False
    except OSError:
        return True
    try:
        return not _lock_fd(fd)
    finally:
        os.close(fd)


def _remove_tree(path: Path) -> None:
    """Remove a folder essize wrote, also when its folders were made read-only (mode 555
    keeps a non-root user from deleting what is in them): write access is given back to
    each folder, then the removal tried again."""
    shutil.rmtree(path, ignore_errors=True)
    if not os.path.lexists(path):
        return
    for dirpath, _dirnames, _filenames in os.walk(path):
        with suppress(OSError):
            os.chmod(dirpath, 0o700)
    shutil.rmtree(path, ignore_errors=True)


def remove_stale(path: str | Path) -> list[Path]:
    """Remove what killed writers of ``path`` left beside it: temporary folders and files
    ``.NAME.XXXXXXXX.tmp`` on which no live process holds a ``flock`` (their writer holds
    one for as long as it writes; the kernel drops it when the writer dies, even by
    SIGKILL, so a reused PID or an old date cannot mislead), and ``.NAME.old-PID``
    (an earlier report set aside during a swap that did not finish). Call it holding the
    folder lock (:func:`_folder_lock`). Returns what was removed."""
    import re

    path = Path(path)
    name = re.escape(path.name[:200])
    temp = re.compile(rf"^\.{name}\.[A-Za-z0-9_]{{8}}\.tmp$")
    old = re.compile(rf"^\.{re.escape(path.name)}\.old-[0-9]+$")
    removed = []
    try:
        entries = list(os.scandir(path.parent))
    except OSError:
        return []
    for entry in entries:
        item = Path(entry.path)
        if entry.is_symlink():
            continue
        if temp.match(entry.name) and entry.is_dir():
            if _alive(item):
                continue
            _remove_tree(item)
        elif temp.match(entry.name) and entry.is_file():
            if _alive(item):
                continue
            item.unlink(missing_ok=True)
        elif old.match(entry.name) and entry.is_dir():
            _remove_tree(item)
        else:
            continue
        removed.append(item)
    return removed


def write_file_atomic(path: str | Path, write: Callable[[Path], None], option: str = "output"
                      ) -> Path:
    """Call ``write(tmp_path)`` and move the result to ``path`` only if it succeeded (its
    mode the umask's, as a plain ``open`` would give: 0644 under umask 022)."""
    path = check_output(path, option)
    umask = current_umask()
    with doing("create a temporary file beside", path), _folder_lock(path.parent):
        remove_stale(path)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name[:200]}.", suffix=".tmp",
                                   dir=path.parent)
        _lock_fd(fd)            # held while writing: the file is not stale
    tmp_path = Path(tmp)
    try:
        with doing("write", path):
            write(tmp_path)
            _fsync(tmp_path)
            os.chmod(tmp_path, _file_mode(umask))
        with doing("move into place", path), _folder_lock(path.parent):
            check_output(path, option)      # nothing special put there meanwhile
            os.replace(tmp_path, path)
    finally:
        os.close(fd)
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
    path = _normal(path)
    _check_name(path, option)
    _check_parent_folder(path, option)
    umask = current_umask()
    with doing("create a temporary folder beside", path), _folder_lock(path.parent):
        # checked under the lock: another writer's swap cannot be half done meanwhile
        check_output(path, option, folder=True)
        remove_stale(path)
        tmp = Path(tempfile.mkdtemp(prefix=f".{path.name[:200]}.", suffix=".tmp",
                                    dir=path.parent))
        lock = os.open(tmp, os.O_RDONLY)
        _lock_fd(lock)          # held while writing: the folder is not stale
    own = os.path.realpath(tmp)
    WRITING.paths.add(own)
    try:
        with doing("write into", path):
            yield tmp
            _chmod_tree(tmp, umask)
        with doing("move into place", path), _folder_lock(path.parent):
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
                _remove_tree(old)
    finally:
        WRITING.paths.discard(own)
        os.close(lock)
        if tmp.exists():
            _remove_tree(tmp)
