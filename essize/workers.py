"""Network simulations (and the sizing's site programs) on the local cores.

The runs of one study (every load scenario and period) are independent, and the
network-consistent sizing simulates them many times (and solves its sites' programs,
also independent, at every step): :func:`map_runs` spreads them over a
pool of forked worker processes, made once per process and reused. A fork is safe only
from a process with one thread (a fork copies no other thread, and a lock another thread
held stays locked in the child), so a process with more threads (a Dask worker, a
notebook's kernel with background threads) runs them in-process; so does a process
whose main module a spawned child would run again (``spawn`` is not used). Inside a Dask
worker the sweep already uses the cores. ``ESSIZE_WORKERS`` sets the pool's size
(default: the cores this process may use; 1: no pool).

The pool pays only for enough work: a caller gives the least total work worth it
(``min_work``, in the units of :func:`_size`), and less runs in-process (a small profile
simulates faster in one process than a worker forked before the compiled network kernel
was loaded takes to load it). When the pool is first made, the largest job runs here
first: whatever the jobs share and load on first use (the kernel's machine code) is then
loaded before the fork, and the workers inherit it.

:func:`submit_runs` starts work on the pool and returns at once (the sizing's programs
of the alternatives outside the network loop, solved while the loop runs); until its
results are collected, :func:`map_runs` runs in this process, beside it, instead of
waiting behind it on the pool.
"""

from __future__ import annotations

import atexit
import concurrent.futures
import concurrent.futures.process
import multiprocessing
import os
import sys
import threading
from collections.abc import Callable, Sequence
from typing import Any


class PoolState:
    """The process's pool of forked workers and the work given to it, in one object
    (:data:`POOL`): ``executor`` (None until first needed), its ``size``, the ``pending``
    work of :func:`submit_runs` not yet collected, and ``in_worker``, set in the pool's
    workers (a worker inherits the parent's state at the fork, but not its threads, so
    work it maps itself runs in it). :meth:`shutdown` stops the pool."""

    def __init__(self) -> None:
        self.executor: concurrent.futures.ProcessPoolExecutor | None = None
        self.size = 0
        self.pending: set[Pending] = set()
        self.in_worker = False

    def make(self, n: int) -> concurrent.futures.ProcessPoolExecutor:
        """A new pool of ``n`` forked workers (the old one shut down)."""
        if self.executor is not None:
            self.executor.shutdown(wait=False, cancel_futures=True)
        self.executor = concurrent.futures.ProcessPoolExecutor(
            max_workers=n, mp_context=multiprocessing.get_context("fork"),
            initializer=_mark_worker)
        self.size = n
        return self.executor

    def busy(self) -> bool:
        """Whether work given to :func:`submit_runs` is still running on the pool."""
        return any(pending.running() for pending in list(self.pending))

    def shutdown(self) -> None:
        """Stop the pool (waiting for its work) and forget it."""
        if self.executor is not None:
            self.executor.shutdown(wait=True, cancel_futures=True)
            self.executor = None


#: this process's pool (made on first use by :func:`map_runs` or :func:`submit_runs`)
POOL = PoolState()


def _mark_worker() -> None:
    """The pool's initializer: this process is one of its workers."""
    POOL.in_worker = True


def workers() -> int:
    """How many processes the runs may use (one in a worker of the pool: its work
    runs in it, never on a pool of its own)."""
    if POOL.in_worker:
        return 1
    env = os.environ.get("ESSIZE_WORKERS")
    if env is not None:
        try:
            return max(1, int(env))
        except ValueError:
            return 1
    # a Dask worker (the sweep spreads the variants) has imported distributed already;
    # a process that has not is none, and need not pay its import
    dask = sys.modules.get("distributed")
    if dask is not None:
        try:
            dask.get_worker()
            return 1
        except (AttributeError, ValueError):
            pass
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (
        os.cpu_count() or 1)


# the least work (train-steps of the runs' fleets, :func:`_size`) worth the pool for
# network runs: a fraction of a second of the compiled kernel's work in one process
RUN_POOL_MIN_WORK = 300_000


def map_runs(fn: Callable[..., Any], items: Sequence[tuple], min_work: int = 0
             ) -> list[Any]:
    """``[fn(*item) for item in items]``, on the pool when there is more than one item,
    more than one worker and at least ``min_work`` of work in all (:func:`_size`);
    results in order, a worker's exception raised here. While work given to
    :func:`submit_runs` is still running on the pool, this runs in-process (beside it),
    so that it does not wait behind that work."""
    n = min(workers(), len(items))
    if (n <= 1 or (min_work > 0 and sum(_size(item) for item in items) < min_work)
            or POOL.busy() or not _can_fork()):
        return [fn(*item) for item in items]
    # the longest first, so that the last ones to finish are short
    order = sorted(range(len(items)), key=lambda i: -_size(items[i]))
    done: dict[int, Any] = {}
    pool = POOL.executor
    if pool is None or n > POOL.size:
        # the largest job here, before the fork: what it loads, the workers inherit
        first = order.pop(0)
        done[first] = fn(*items[first])
        if _foreign_threads():          # the job started a thread: no fork now
            done.update({i: fn(*items[i]) for i in order})
            return [done[i] for i in range(len(items))]
        pool = POOL.make(n)
    futures = {i: pool.submit(fn, *items[i]) for i in order}
    done.update({i: f.result() for i, f in futures.items()})
    return [done[i] for i in range(len(items))]


class Pending:
    """Work started by :func:`submit_runs`: :meth:`result` waits for it (results in
    order; a worker's exception raised there), :meth:`cancel` drops what has not
    started. While it runs, :func:`map_runs` runs its work in-process.

    The work goes to the pool in one batch per worker but one (the longest job first,
    each to the batch with the least work so far), so that a core is left to this
    process: what it runs meanwhile (the network loop) does not share a core with
    two workers."""

    def __init__(self, fn: Callable[..., Any], items: Sequence[tuple]) -> None:
        self._fn, self._items = fn, items
        self._futures: list[tuple[list[int], concurrent.futures.Future]] = []
        self._out: list[Any] | None = None
        n = min(workers(), len(items) + 1)
        if n > 1 and items and _can_fork():
            pool = POOL.executor
            if pool is None or workers() > POOL.size:
                pool = POOL.make(workers())
            batches: list[list[int]] = [[] for _ in range(n - 1)]
            load = [0] * len(batches)
            for i in sorted(range(len(items)), key=lambda i: -_size(items[i])):
                k = load.index(min(load))
                batches[k].append(i)
                load[k] += max(_size(items[i]), 1)
            self._futures = [(b, pool.submit(_run_batch, fn, [items[i] for i in b]))
                             for b in batches if b]
            POOL.pending.add(self)

    def running(self) -> bool:
        """Whether some of the work has not finished yet."""
        return any(not f.done() for _, f in self._futures)

    def _close(self) -> None:
        POOL.pending.discard(self)

    def cancel(self) -> None:
        for _, f in self._futures:
            f.cancel()
        self._close()

    def result(self) -> list[Any]:
        if self._out is None:
            if not self._futures:               # no pool: the work runs here, now
                self._out = [self._fn(*item) for item in self._items]
            else:
                done: dict[int, Any] = {}
                try:
                    for batch, f in self._futures:
                        done.update(zip(batch, f.result(), strict=True))
                except BaseException:
                    self.cancel()
                    raise
                self._close()
                self._out = [done[i] for i in range(len(self._items))]
        return self._out


def _run_batch(fn: Callable[..., Any], items: Sequence[tuple]) -> list[Any]:
    """A batch of :class:`Pending` work, in a worker."""
    return [fn(*item) for item in items]


def submit_runs(fn: Callable[..., Any], items: Sequence[tuple]) -> Pending:
    """Start ``[fn(*item) for item in items]`` on the pool and return at once (a
    :class:`Pending`). Meanwhile :func:`map_runs` runs its work in this process, beside
    it. Where the pool cannot be used (one worker, threads, no fork) the work runs when
    its results are asked for."""
    return Pending(fn, items)


def _can_fork() -> bool:
    return not _foreign_threads() and "fork" in multiprocessing.get_all_start_methods()


def _foreign_threads() -> int:
    """Threads of this process other than the main one and the pool's own (its manager
    and queue feeder, which are there once it has run)."""
    own = concurrent.futures.process._ExecutorManagerThread
    return sum(1 for t in threading.enumerate()
               if t is not threading.main_thread() and not isinstance(t, own)
               and t.name != "QueueFeederThread")


# the pool stops before the interpreter tears its modules down (else its manager thread's
# callback can fail noisily at exit)
atexit.register(POOL.shutdown)


def _size(item: tuple) -> int:
    """A job's work: the steps x trains of a run's fleet (its second argument), or the
    steps of a site's program (its first, :class:`essize.sizing.SiteData`)."""
    fleet = item[1] if len(item) > 1 else None
    km = getattr(fleet, "km", None)
    if km is not None:
        return int(km.size)
    return int(getattr(item[0], "n_steps", 0)) if item else 0
