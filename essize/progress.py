"""Progress of long work: a small protocol the library reports to, and its renderings.

Library functions that take a while (:func:`essize.pipeline.run_study`,
:func:`essize.profiles.profile`, :func:`essize.sizing.size`, :func:`essize.plans.evaluate`,
:func:`essize.compare.compare`, :func:`essize.sensitivity.sensitivity`,
:func:`essize.sweep.run_sweep`) take ``progress=None`` and tell it

- ``stage(name, total=None)``: a stage starts (the previous one is over); ``total``: how
  many steps it has, when that is known (network simulations, sizing iterations, variants);
- ``advance(n=1)``: ``n`` steps of the current stage are done.

The library never prints: ``None`` is :data:`NO_PROGRESS` (nothing happens), a plain
callable ``f(name)`` is told the stage names (the earlier interface), :class:`Recorder`
keeps the events (for a notebook or a test), :class:`RichProgress` draws them on a terminal
(one line a stage with its name, a bar and ``done/total`` where the stage has a count, and
its elapsed time). The CLI uses :class:`RichProgress` only when stderr is a terminal and
``--json`` is not given.

:class:`RichProgress` redraws at each event, from the calling thread, rather than from a
refresh thread of its own: a process with a second thread runs the network simulations
without its pool of forked workers (:mod:`essize.workers`), so a display thread would slow
the work it shows. Elapsed times are therefore as of the latest event.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable


@runtime_checkable
class Progress(Protocol):
    """What long work reports to (see the module docstring)."""

    def stage(self, name: str, total: int | None = None) -> None:
        """A stage named ``name`` starts; ``total``: its number of steps, if known."""

    def advance(self, n: int = 1) -> None:
        """``n`` steps of the current stage are done."""


class _NoProgress:
    """Progress that goes nowhere (the library's default)."""

    def stage(self, name: str, total: int | None = None) -> None:
        return None

    def advance(self, n: int = 1) -> None:
        return None

    def __repr__(self) -> str:
        return "NO_PROGRESS"


NO_PROGRESS: Progress = _NoProgress()

ProgressLike = Progress | Callable[[str], None] | None


@dataclass(frozen=True)
class _Named:
    """A callable ``f(stage_name)`` as a :class:`Progress` (counts are dropped)."""

    say: Callable[[str], None]

    def stage(self, name: str, total: int | None = None) -> None:
        self.say(name)

    def advance(self, n: int = 1) -> None:
        return None


def as_progress(progress: ProgressLike) -> Progress:
    """``progress`` as a :class:`Progress`: None -> :data:`NO_PROGRESS`; an object with
    ``stage`` and ``advance`` as it is; a callable is told the names of the stages."""
    if progress is None:
        return NO_PROGRESS
    if isinstance(progress, Progress):
        return progress
    if callable(progress):
        return _Named(progress)
    raise TypeError(f"progress must be None, a Progress or a callable, not "
                    f"{type(progress).__name__}")


@dataclass(frozen=True)
class _Prefixed:
    inner: Progress
    prefix: str

    def stage(self, name: str, total: int | None = None) -> None:
        self.inner.stage(f"{self.prefix}: {name}", total)

    def advance(self, n: int = 1) -> None:
        self.inner.advance(n)


def prefixed(progress: ProgressLike, prefix: str) -> Progress:
    """``progress`` with every stage name preceded by ``prefix: `` (the stages of one run
    among several, e.g. ``[2/5] mass = 40: sizing``)."""
    p = as_progress(progress)
    return NO_PROGRESS if p is NO_PROGRESS else _Prefixed(p, prefix)


@dataclass
class Recorder:
    """Keeps every event: ``events`` holds ``("stage", name, total)`` and
    ``("advance", n)`` tuples in order."""

    events: list[tuple[Any, ...]] = field(default_factory=list)

    def stage(self, name: str, total: int | None = None) -> None:
        self.events.append(("stage", name, total))

    def advance(self, n: int = 1) -> None:
        self.events.append(("advance", n))

    @property
    def stages(self) -> list[str]:
        """The stage names, in order."""
        return [e[1] for e in self.events if e[0] == "stage"]

    def advances(self, name: str) -> int:
        """The steps reported done in the (last) stage called ``name``."""
        current, done = None, 0
        for e in self.events:
            if e[0] == "stage":
                current = e[1]
                if current == name:
                    done = 0
            elif current == name:
                done += e[1]
        return done


class RichProgress:
    """A :class:`Progress` drawn with ``rich.progress`` on ``console`` (default: stderr):
    one line a stage, kept when the next starts, with its name, a bar and ``done/total``
    when it has a count, and its elapsed time (h:mm:ss). Use it as a context manager
    (the display starts and stops with it); thread-safe."""

    def __init__(self, console: Any = None) -> None:
        from rich.console import Console
        from rich.progress import BarColumn, TextColumn, TimeElapsedColumn
        from rich.progress import Progress as _Bar

        self.console = console if console is not None else Console(stderr=True)
        self._lock = threading.RLock()
        self._bar = _Bar(
            TextColumn("{task.description}"),
            BarColumn(bar_width=30),
            TextColumn("{task.fields[count]}"),
            TimeElapsedColumn(),
            console=self.console, auto_refresh=False, transient=False,
            redirect_stdout=False, redirect_stderr=False)
        self._task: Any = None

    def __enter__(self) -> RichProgress:
        self._bar.start()
        return self

    def __exit__(self, *exc: object) -> None:
        with self._lock:
            self._close_task()
            self._bar.refresh()
            self._bar.stop()

    def _close_task(self) -> None:
        if self._task is not None:
            task = self._bar.tasks[-1]
            if task.total is None:       # a stage without a count: a full bar when over
                self._bar.update(self._task, total=1, completed=1, count="")
            self._bar.stop_task(self._task)   # its clock stops
            self._task = None

    def stage(self, name: str, total: int | None = None) -> None:
        with self._lock:
            self._close_task()
            self._task = self._bar.add_task(
                name, total=total, count="" if total is None else f"0/{total}")
            self._bar.refresh()

    def advance(self, n: int = 1) -> None:
        with self._lock:
            if self._task is None:
                return
            self._bar.advance(self._task, n)
            task = self._bar.tasks[-1]
            if task.total is not None:
                self._bar.update(self._task, count=f"{int(task.completed)}/{int(task.total)}")
            self._bar.refresh()
