"""Compiled or not: the decorators of the network's compiled code, chosen once per process.

With numba installed (a dependency) and ``ESSIZE_NUMBA`` not "0", :data:`AVAILABLE` is True
and :func:`jit` compiles a function to machine code cached on disk (``cache=True``), as
the per-step kernel (:mod:`essize.network.kernel`) and the state-of-charge walk
(:mod:`essize.network.storage`) are. Without it, ``jit`` returns the function as it is
and only the batched NumPy iteration runs.

The device laws (:mod:`essize.network.laws`) are written once, for both paths, as in
pvlib's ``spa.py`` (``jcompile = jit`` or a no-op): :func:`law` leaves a function a plain
Python function, which the NumPy reference calls on arrays, and registers it with numba
(``numba.extending.register_jitable``), so that compiled code that calls it compiles that
same function, on scalars (once per signature, as a small function the compiler inlines
into its callers; inlined into numba's IR at every call instead, the laws would be typed
again at each, which costs the first compilation far more). A law branches by
:func:`select`: ``np.where`` on arrays, ``a if cond else b`` on scalars in compiled code
(numba's own ``np.where`` on scalars returns a 0-d array, which would allocate in the hot
loop).

numba caches a compiled function by the source file it is defined in; the compiled
functions here call laws and solvers of other files of this package, whose changes it
would not see (an edited law would still run as it was compiled before). Their cache
index is therefore also keyed by the text of every file the compiled code is made of
(:data:`COMPILED_FROM`).
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib
import os
import sys
import types
from pathlib import Path

import numpy as np

# the files of this package whose functions are compiled (the kernel's cache key)
COMPILED_FROM = ("jit.py", "laws.py", "linsolve.py", "kernel.py", "storage.py")


def select(cond, a, b):
    """``a`` where ``cond``, else ``b``: ``np.where`` on arrays; on scalars in compiled code,
    the one chosen (both are evaluated, as arguments are)."""
    return np.where(cond, a, b)


class _BlasStandIn(types.ModuleType):
    """Stands for ``scipy.linalg.cython_blas`` while numba's array functions are imported
    (:func:`_import_arraymath`); should anything ask it for a name, the real module is
    imported and answers."""

    def __getattr__(self, attr: str) -> object:
        if sys.modules.get(self.__name__) is self:
            del sys.modules[self.__name__]
        return getattr(importlib.import_module(self.__name__), attr)


def _import_arraymath() -> None:
    """Import numba's array functions (``numba.np.arraymath``) without SciPy's linear
    algebra.

    At its import, ``numba.np.arraymath`` asks whether BLAS is there by importing
    ``scipy.linalg.cython_blas``, and that imports all of ``scipy.linalg`` (in every process,
    on the first call of a cached compiled function, which loads numba's registries); the
    kernel uses no BLAS. For that one import a stand-in for ``scipy.linalg.cython_blas`` is
    in ``sys.modules``: numba still imports ``scipy`` and checks the BLAS integer width in
    ``scipy.__config__``, and finds BLAS where SciPy is installed (every SciPy numba
    supports has cython_blas), as without the stand-in; the real module is imported where
    numba uses BLAS (np.dot and np.linalg in compiled code ask again when they compile).
    Nothing is done where numba's array functions or SciPy's linear algebra are imported
    already."""
    name = "scipy.linalg.cython_blas"
    if any(m in sys.modules for m in ("numba.np.arraymath", "scipy.linalg", name)):
        return
    stand_in = _BlasStandIn(name)
    sys.modules[name] = stand_in
    try:
        import numba.np.arraymath  # noqa: F401
    finally:
        if sys.modules.get(name) is stand_in:
            del sys.modules[name]


def sources_digest() -> str:
    """SHA-256 of the text of the files the compiled code is made of
    (:data:`COMPILED_FROM`)."""
    here = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for name in COMPILED_FROM:
        h.update(name.encode())
        h.update((here / name).read_bytes())
    return h.hexdigest()


try:  # pragma: no cover - exercised by whichever environment runs the tests
    if os.environ.get("ESSIZE_NUMBA", "1") == "0":
        raise ImportError("disabled by ESSIZE_NUMBA=0")
    import numba
    from numba.core.caching import FunctionCache
    from numba.extending import overload, register_jitable

    _import_arraymath()
    AVAILABLE = True
except ImportError:  # the NumPy reference path only
    AVAILABLE = False

if AVAILABLE:  # pragma: no branch
    SOURCES = sources_digest()

    class _SourcesCache(FunctionCache):
        """numba's on-disk cache of one compiled function, its index keyed by the text of
        every file the compiled code is made of (:data:`SOURCES`) as well as by the
        function's own file and bytecode."""

        def _index_key(self, sig, codegen):
            return (*super()._index_key(sig, codegen), SOURCES)

    def _cached(dispatcher):
        # numba's own cache (keyed by the function's file only) where its internals differ
        with contextlib.suppress(AttributeError, TypeError):
            dispatcher._cache = _SourcesCache(dispatcher.py_func)
        return dispatcher

    def jit(f):
        """Compile ``f`` (nopython, no GIL, NumPy's floating-point errors: inf and NaN, no
        exceptions), its machine code cached on disk."""
        return _cached(numba.njit(cache=True, nogil=True, error_model="numpy")(f))

    def jit_inline(f):
        """:func:`jit`, inlined into the compiled functions that call it."""
        return _cached(numba.njit(cache=True, nogil=True, error_model="numpy",
                                  inline="always")(f))

    def law(f):
        """``f`` as it is, registered for compiled callers: they compile ``f`` itself (one
        law, compiled or not), with NumPy's floating-point errors as :func:`jit`."""
        return register_jitable(error_model="numpy")(f)

    @overload(select, jit_options={"error_model": "numpy"})
    def _select_scalar(cond, a, b):
        if isinstance(cond, numba.types.Boolean):
            def impl(cond, a, b):
                if cond:
                    return a
                return b
            return impl
        return None
else:
    SOURCES = ""

    def jit(f):
        return f

    jit_inline = law = jit
