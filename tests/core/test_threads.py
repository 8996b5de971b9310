"""limit_blas_threads: OpenBLAS on n threads inside the block, as before after it."""

import builtins
import sys
import types

import numpy as np

from ama_pin.core import threads


def test_the_block_sets_and_restores_openblas_threads():
    """Inside the block every OpenBLAS numpy loaded reports 1 thread; after it, what it
    reported before (the library found from the process's own maps)."""
    pairs = threads._openblas_libraries()
    if not pairs:                                   # numpy without OpenBLAS: nothing to do
        return
    before = [get() for get, _ in pairs]
    with threads.limit_blas_threads(1):
        assert [get() for get, _ in pairs] == [1] * len(pairs)
        np.ones((64, 64)) @ np.ones((64, 64))
    assert [get() for get, _ in pairs] == before


def test_the_maps_are_read_again_after_an_import_only(monkeypatch):
    """A second call with no import in between does not read /proc/self/maps again (the
    libraries found are the same); a module imported since makes the next call read them."""
    reads = []
    real_open = builtins.open

    def counting_open(path, *args, **kwargs):
        if path == "/proc/self/maps":
            reads.append(path)
        return real_open(path, *args, **kwargs)

    monkeypatch.setattr(builtins, "open", counting_open)
    first = threads._openblas_libraries()
    n = len(reads)
    assert threads._openblas_libraries() == first and len(reads) == n
    monkeypatch.setitem(sys.modules, "ama_pin_test_fresh_module", types.ModuleType("fresh"))
    assert threads._openblas_libraries() == first and len(reads) == n + 1
