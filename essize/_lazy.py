"""A module imported on the first use of one of its names, and what loads the compiled
network kernel ahead of its first use (in a worker process, while the main one reads the
study and its timetable; :func:`essize.workers.prewarm`)."""

from __future__ import annotations

import importlib
import os
from types import ModuleType
from typing import Any


class LazyModule:
    """Stands for the module ``name`` and imports it when one of its attributes is first
    read: :mod:`essize.network` refers to its compiled kernel (:mod:`essize._netkernel`)
    this way, so that a process that never solves a network step here (one whose runs go
    to warm workers) does not import numba."""

    def __init__(self, name: str) -> None:
        self._name = name
        self._module: ModuleType | None = None

    def __getattr__(self, attr: str) -> Any:
        if attr.startswith("__") and attr.endswith("__"):
            raise AttributeError(attr)
        if self._module is None:
            self._module = importlib.import_module(self._name)
        return getattr(self._module, attr)


def warm_network_kernel() -> None:
    """Import the network and its compiled kernel and initialise numba's compiler
    context, as the first step solved in this process would: loading the first cached
    compiled function costs numba about 0.6-1 s however small the function (its
    registries, LLVM and SciPy's BLAS are set up once per process). Nothing when numba
    is absent or turned off (``ESSIZE_NUMBA=0``); never raises (a worker pool's
    initializer)."""
    try:
        import essize.network  # noqa: F401

        if os.environ.get("ESSIZE_NUMBA", "1") == "0":
            return
        kernel = importlib.import_module("essize._netkernel")
        if getattr(kernel, "AVAILABLE", False):
            _first_compiled()
    except Exception:       # a pool's initializer must not fail: the jobs
        return              # then load (or fail on) the kernel themselves


def _first_compiled() -> float:
    from essize import _numba_first  # a cached compiled function of its own (numba)

    return float(_numba_first.one(1.0))
