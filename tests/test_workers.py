"""essize.workers: the pool only for enough work, its first job in this process."""

from __future__ import annotations

import os
import sys
import types
from pathlib import Path

import numpy as np
import pytest

from essize import workers

ROOT = Path(__file__).resolve().parent.parent


def _job(scale: float, fleet: types.SimpleNamespace) -> tuple[int, float]:
    return os.getpid(), float(fleet.km.sum()) * scale


def _items(sizes: list[int]) -> list[tuple]:
    """Jobs as the network's: (model, fleet), the fleet's work its ``km.size``."""
    return [(2.0, types.SimpleNamespace(km=np.ones(n))) for n in sizes]


@pytest.fixture
def two_workers(monkeypatch):
    """Two workers, and no pool left by an earlier test (nor by this one)."""
    monkeypatch.setenv("ESSIZE_WORKERS", "2")
    workers.POOL.shutdown()
    yield
    workers.POOL.shutdown()


def test_small_work_stays_in_process(two_workers):
    items = _items([10, 20, 30])
    done = workers.map_runs(_job, items, min_work=1000)
    assert [pid for pid, _ in done] == [os.getpid()] * 3
    assert [v for _, v in done] == [20.0, 40.0, 60.0]
    assert workers.POOL.executor is None


def _run_fresh(script: Path, source: str) -> dict:
    """``source`` run as a script in a fresh one-thread process with two workers (a test
    process may hold other threads, and then the runs stay in it): its last line, JSON."""
    import json
    import subprocess

    script.write_text(source, encoding="utf-8")
    env = {**os.environ, "ESSIZE_WORKERS": "2",
           "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT),
                                                       os.environ.get("PYTHONPATH")]))}
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                         env=env, timeout=120, check=False)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


_POOL_SCRIPT = """
import json, os, sys, types
import numpy as np
from essize import workers

def job(scale, fleet):
    return os.getpid(), float(fleet.km.sum()) * scale

if __name__ == "__main__":
    items = [(2.0, types.SimpleNamespace(km=np.ones(n))) for n in (300, 1000, 200, 500)]
    first = workers.map_runs(job, items, min_work=1000)
    again = workers.map_runs(job, items, min_work=1000)
    print(json.dumps({"pid": os.getpid(), "first": first, "again": again}))
"""


@pytest.mark.skipif("fork" not in __import__("multiprocessing").get_all_start_methods(),
                    reason="no fork here")
def test_enough_work_uses_the_pool_largest_job_here_first(tmp_path):
    """In a fresh process (one thread, as the command line is: a test process may hold
    other threads, and then the runs stay in it), two workers."""
    res = _run_fresh(tmp_path / "pool.py", _POOL_SCRIPT)
    done, again, me = res["first"], res["again"], res["pid"]
    assert [v for _, v in done] == [600.0, 2000.0, 400.0, 1000.0]     # in order
    pids = [pid for pid, _ in done]
    assert pids[1] == me                            # the largest, before the fork
    assert all(p != me for i, p in enumerate(pids) if i != 1)
    # the pool is reused: every job in a worker now
    assert [v for _, v in again] == [v for _, v in done]
    assert all(pid != me for pid, _ in again)


_NESTED_SCRIPT = """
import json, os, sys, types
import numpy as np
from essize import workers

def job(scale, fleet):
    return os.getpid(), float(fleet.km.sum()) * scale

def outer(scale, fleet):
    inner = workers.map_runs(job, [(scale, fleet), (scale, fleet)], min_work=1)
    return os.getpid(), workers.workers(), inner

if __name__ == "__main__":
    items = [(1.0, types.SimpleNamespace(km=np.ones(n))) for n in (300, 1000, 200, 500)]
    print(json.dumps({"pid": os.getpid(), "done": workers.map_runs(outer, items)}))
"""


@pytest.mark.skipif("fork" not in __import__("multiprocessing").get_all_start_methods(),
                    reason="no fork here")
def test_a_job_that_maps_work_in_a_worker_runs_it_there(tmp_path):
    """A job on the pool that maps work of its own (an evaluation that maps its network
    runs) runs that work in its worker: a worker inherits the parent's pool object at the
    fork but not its threads, and submitting to it there would never return."""
    res = _run_fresh(tmp_path / "nested.py", _NESTED_SCRIPT)
    in_worker = [d for d in res["done"] if d[0] != res["pid"]]
    assert in_worker, "some jobs ran in the workers"
    for pid, n_workers, inner in in_worker:
        assert n_workers == 1
        assert [p for p, _ in inner] == [pid, pid]
    assert [v for _, _, inner in res["done"] for _, v in inner] == [
        300.0, 300.0, 1000.0, 1000.0, 200.0, 200.0, 500.0, 500.0]


def test_a_dask_worker_runs_in_process_and_others_do_not_import_distributed(monkeypatch):
    """workers(): 1 inside a Dask worker (the sweep spreads the variants there); elsewhere
    the cores, found without importing distributed when nothing has (its import costs
    about 1 s of every command)."""
    monkeypatch.delenv("ESSIZE_WORKERS", raising=False)
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (
        os.cpu_count() or 1)

    def inside():
        return object()

    def outside():
        raise ValueError("No worker found")

    monkeypatch.setitem(sys.modules, "distributed", types.SimpleNamespace(get_worker=inside))
    assert workers.workers() == 1
    monkeypatch.setitem(sys.modules, "distributed", types.SimpleNamespace(get_worker=outside))
    assert workers.workers() == cores
    monkeypatch.delitem(sys.modules, "distributed")
    assert workers.workers() == cores
    assert "distributed" not in sys.modules


_SUBMIT_SCRIPT = """
import json, os, sys, time, types
import numpy as np
from essize import workers

def job(scale, fleet):
    return os.getpid(), float(fleet.km.sum()) * scale

def slow(scale, fleet):
    time.sleep(1.0)
    return job(scale, fleet)

def fails(scale, fleet):
    raise ValueError(f"job {scale}")

if __name__ == "__main__":
    items = [(2.0, types.SimpleNamespace(km=np.ones(n))) for n in (300, 1000, 200)]
    pending = workers.submit_runs(slow, items)
    beside = workers.map_runs(job, items)         # while it runs: in this process
    during = workers.POOL.busy()
    done = pending.result()
    finished = workers.POOL.busy()
    again = pending.result()
    after = workers.map_runs(job, items)          # collected: the pool again
    bad = workers.submit_runs(fails, items)
    try:
        bad.result()
        raised = ""
    except ValueError as exc:
        raised = str(exc)
    dropped = workers.submit_runs(job, items)
    dropped.cancel()
    print(json.dumps({"pid": os.getpid(), "beside": beside, "during": during, "done": done,
                      "again": again, "after": after, "raised": raised, "finished": finished,
                      "left": len(workers.POOL.pending)}))
"""


@pytest.mark.skipif("fork" not in __import__("multiprocessing").get_all_start_methods(),
                    reason="no fork here")
def test_submitted_work_runs_on_the_pool_while_map_runs_stays_in_process(tmp_path):
    """submit_runs starts work on the pool and returns at once; map_runs meanwhile runs
    its own work in this process (it would wait behind the pool's) while that work
    runs, and on the pool again once it has finished; the results come in
    order, once; a worker's exception is raised at result(); cancel() and a collected
    result leave nothing pending (a fresh one-thread process, as in the test above)."""
    res = _run_fresh(tmp_path / "submit.py", _SUBMIT_SCRIPT)
    me = res["pid"]
    assert [v for _, v in res["done"]] == [600.0, 2000.0, 400.0]     # in order
    assert all(pid != me for pid, _ in res["done"])                  # on the pool
    assert res["again"] == res["done"]
    assert res["during"] is True
    assert res["finished"] is False
    assert [pid for pid, _ in res["beside"]] == [me] * 3             # beside it, here
    assert [v for _, v in res["beside"]] == [600.0, 2000.0, 400.0]
    assert all(pid != me for pid, _ in res["after"])                 # the pool again
    assert res["raised"].startswith("job ")
    assert res["left"] == 0


def test_submitted_work_without_a_pool_runs_when_asked_for(monkeypatch):
    monkeypatch.setenv("ESSIZE_WORKERS", "1")
    calls: list[int] = []

    def job(k: int) -> int:
        calls.append(k)
        return 10 * k

    pending = workers.submit_runs(job, [(1,), (2,), (3,)])
    assert calls == []                      # nothing yet
    assert not workers.POOL.busy()              # and map_runs is not held to this process
    assert pending.result() == [10, 20, 30]
    assert pending.result() == [10, 20, 30]
    assert calls == [1, 2, 3]               # once
