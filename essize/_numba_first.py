"""One trivial compiled function (numba, cached beside the module): calling it sets up
numba's compiler context in a process, as the first cached kernel function would, so that
:func:`essize._lazy.warm_network_kernel` can do it before the first network step."""

from __future__ import annotations

import numba


@numba.njit(cache=True)
def one(x: float) -> float:
    return x + 1.0
