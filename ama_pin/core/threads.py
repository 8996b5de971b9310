"""Keep OpenBLAS single-threaded during closed-loop runs.

The MPC's small matrix products (≈ 100 × 100) make OpenBLAS wake its worker threads, which then
spin and take the second core from the plant integration: on the 2-core target a 5 s run took
2.9 s wall with the default threading and 1.0 s single-threaded (measured, docs/simulation.md).
Environment variables are read when OpenBLAS loads — too late once numpy is imported — so this
calls OpenBLAS's own ``*_set_num_threads`` on every OpenBLAS the process has loaded (found in
/proc/self/maps). Where that is not possible it does nothing.
"""

from __future__ import annotations

import ctypes
import sys
from contextlib import contextmanager
from functools import lru_cache

_SETTERS = ("scipy_openblas_set_num_threads64_", "scipy_openblas_set_num_threads",
            "openblas_set_num_threads64_", "openblas_set_num_threads")
_GETTERS = ("scipy_openblas_get_num_threads64_", "scipy_openblas_get_num_threads",
            "openblas_get_num_threads64_", "openblas_get_num_threads")


def _openblas_libraries() -> tuple:
    """(get, set) function pairs of the OpenBLAS libraries loaded now. The maps (~1 ms to read)
    are read again whenever a module was imported since the last call: a library loaded later —
    scipy's own OpenBLAS, imported where training needs it — comes with an import and is found
    by the next call."""
    modules = len(sys.modules)
    if _found and _found[0] == modules:
        return _found[1]
    try:
        with open("/proc/self/maps", encoding="utf-8") as fh:
            paths = sorted({line.split()[-1] for line in fh if "openblas" in line.lower()
                            and line.split()[-1].startswith("/")})
    except OSError:
        return ()
    pairs = tuple(p for p in map(_library_pair, paths) if p is not None)
    _found[:] = [modules, pairs]
    return pairs


_found: list = []
"""[len(sys.modules), pairs] of the last reading of the maps (:func:`_openblas_libraries`)."""


@lru_cache(maxsize=None)
def _library_pair(path: str):
    """(get, set) of the OpenBLAS at ``path``, or None."""
    try:
        lib = ctypes.CDLL(path)
    except OSError:
        return None
    get = next((getattr(lib, n) for n in _GETTERS if hasattr(lib, n)), None)
    set_ = next((getattr(lib, n) for n in _SETTERS if hasattr(lib, n)), None)
    if get is None or set_ is None:
        return None
    get.restype = ctypes.c_int
    return get, set_


@contextmanager
def limit_blas_threads(n_threads: int = 1):
    """Within the block, every OpenBLAS loaded when it starts uses at most ``n_threads``
    threads (one loaded inside the block is not limited: import what the block needs first)."""
    import numpy  # noqa: F401  (make sure numpy's OpenBLAS is loaded before looking)

    pairs = _openblas_libraries()
    before = [get() for get, _ in pairs]
    for _, set_ in pairs:
        set_(ctypes.c_int(n_threads))
    try:
        yield
    finally:
        for (_, set_), n in zip(pairs, before):
            set_(ctypes.c_int(n))
