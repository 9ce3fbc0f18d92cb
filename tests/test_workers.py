"""essize.workers: the pool only for enough work, its first job in this process."""

from __future__ import annotations

import os
import types

import numpy as np
import pytest

from essize import workers


def _job(scale: float, fleet: types.SimpleNamespace) -> tuple[int, float]:
    return os.getpid(), float(fleet.km.sum()) * scale


def _items(sizes: list[int]) -> list[tuple]:
    """Jobs as the network's: (model, fleet), the fleet's work its ``km.size``."""
    return [(2.0, types.SimpleNamespace(km=np.ones(n))) for n in sizes]


@pytest.fixture
def two_workers(monkeypatch):
    """Two workers, and no pool left by an earlier test (nor by this one)."""
    monkeypatch.setenv("ESSIZE_WORKERS", "2")
    workers._shutdown()
    yield
    workers._shutdown()


def test_small_work_stays_in_process(two_workers):
    items = _items([10, 20, 30])
    done = workers.map_runs(_job, items, min_work=1000)
    assert [pid for pid, _ in done] == [os.getpid()] * 3
    assert [v for _, v in done] == [20.0, 40.0, 60.0]
    assert workers._POOL is None


@pytest.mark.skipif("fork" not in __import__("multiprocessing").get_all_start_methods(),
                    reason="no fork here")
def test_enough_work_uses_the_pool_largest_job_here_first(two_workers):
    if workers._foreign_threads():
        pytest.skip("a thread in this process: no fork")
    items = _items([300, 1000, 200, 500])
    done = workers.map_runs(_job, items, min_work=1000)
    assert [v for _, v in done] == [600.0, 2000.0, 400.0, 1000.0]     # in order
    pids = [pid for pid, _ in done]
    assert pids[1] == os.getpid()                   # the largest, before the fork
    assert all(p != os.getpid() for i, p in enumerate(pids) if i != 1)
    # the pool is reused: every job in a worker now
    again = workers.map_runs(_job, items, min_work=1000)
    assert [v for _, v in again] == [v for _, v in done]
    assert all(pid != os.getpid() for pid, _ in again)
