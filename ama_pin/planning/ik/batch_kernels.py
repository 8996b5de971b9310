"""The compiled four-branch IK batch: :mod:`ama_pin.planning.ik._batch_src` under numba.

Compiled once per process on first use (3–7 s; :func:`load_batch_kernels`), with explicit
signatures and the fastmath flags that let the RBF sums vectorise (reassociation and
contraction: results change by rounding only). The kernels call helpers of two other modules
(the Newton step of :mod:`ama_pin.planning.ik.refine`, the FK of
:mod:`ama_pin.model.kinematics`); numba's on-disk cache tracks only the kernels' own file, so
nothing is cached on disk: an edited helper can never run stale. Only the batch path
(:func:`ama_pin.planning.ik.batch.solve_all_branches`, the bench) loads it; ``ama run`` never does.
"""

from __future__ import annotations

import importlib.util
import logging
import types
from functools import lru_cache

from ama_pin.core.errors import ConfigError
from ama_pin.planning.ik import _batch_src, refine

__all__ = ["numba_available", "load_batch_kernels", "batch_kernels_or_none", "JIT_OPTIONS"]

log = logging.getLogger(__name__)

JIT_OPTIONS = dict(nogil=True, error_model="numpy", fastmath={"reassoc", "contract", "nsz"})
"""numba options of the kernels and their helpers (no nnan/ninf: NaN of unreachable targets
propagates as in numpy)."""

_REFINE_HELPERS = ("arm_plane_terms", "wrist_from_arm_plane", "_rotate", "position_error",
                   "residual_norm", "newton_step", "advance_trig")
"""Globals of :mod:`ama_pin.planning.ik.refine` the kernels reach, callees first."""

_SIGNATURES = {
    "local_rbf": "void(f4[:, ::1], i8[::1], i8[::1], i8[:, ::1], f4[::1], f4[:, :, ::1])",
    "refine": "void(f8[:, ::1], f8[:, ::1], f8[::1], i8, i8, f8, f8[::1])",
}


def numba_available() -> bool:
    """Whether numba can be imported (without importing it)."""
    return importlib.util.find_spec("numba") is not None


@lru_cache(maxsize=1)
def load_batch_kernels() -> types.SimpleNamespace:
    """The compiled ``local_rbf`` and ``refine`` (:mod:`~ama_pin.planning.ik._batch_src`).

    The helpers are compiled first and put, for the time of the kernels' compilation, into the
    globals of the modules that call them (numba resolves a kernel's callees there); the
    modules' Python functions are restored afterwards, so the numpy path is untouched.

    Raises:
        ConfigError: numba is not installed.
    """
    try:
        import numba
    except ImportError as exc:
        raise ConfigError("compiled", "the compiled IK batch needs numba (pip install numba); "
                          f"use compiled=False without it ({exc})", "argument") from exc
    saved = {mod: {} for mod in (refine, _batch_src)}

    def patch(mod, name, jitted):
        saved[mod].setdefault(name, getattr(mod, name))
        setattr(mod, name, jitted)

    try:
        for name in _REFINE_HELPERS:
            jitted = numba.njit(inline="always", **JIT_OPTIONS)(getattr(refine, name))
            patch(refine, name, jitted)
        patch(_batch_src, "newton_step", refine.newton_step)
        patch(_batch_src, "residual_norm", refine.residual_norm)
        patch(_batch_src, "advance_trig", refine.advance_trig)
        patch(_batch_src, "pow2i", _pow2i_intrinsic(numba))
        for name in ("exp_nonpositive", "_trig", "sincos"):
            patch(_batch_src, name, numba.njit(inline="always", **JIT_OPTIONS)(
                getattr(_batch_src, name)))
        # not inlined: compiled apart, its loop over the centres vectorises
        patch(_batch_src, "module_sums", numba.njit(**JIT_OPTIONS)(_batch_src.module_sums))
        patch(_batch_src, "joint_trig_rows", numba.njit(**JIT_OPTIONS)(
            _batch_src.joint_trig_rows))
        kernels = {name: numba.njit(sig, **JIT_OPTIONS)(getattr(_batch_src, name))
                   for name, sig in _SIGNATURES.items()}
    finally:
        for mod, names in saved.items():
            for name, func in names.items():
                setattr(mod, name, func)
    return types.SimpleNamespace(**kernels)


@lru_cache(maxsize=1)
def batch_kernels_or_none() -> types.SimpleNamespace | None:
    """:func:`load_batch_kernels`, or None (with one warning naming the reason) when numba is
    missing or cannot compile them here: the caller then runs the numpy path."""
    if not numba_available():
        return None
    try:
        return load_batch_kernels()
    except Exception as exc:  # noqa: BLE001 — any compile failure: the numpy path runs instead
        log.warning("the compiled IK batch could not be compiled (%s: %s); using numpy",
                    type(exc).__name__, exc)
        return None


def _pow2i_intrinsic(numba):
    """:func:`~ama_pin.planning.ik._batch_src.pow2i` compiled: 2^k as float32 from the bits
    (k + 127) << 23 (sign 0, biased exponent k + 127, mantissa 0); vectorises."""
    from llvmlite import ir
    from numba.core import types as nt

    @numba.extending.intrinsic
    def pow2i(typingctx, k):
        def codegen(context, builder, signature, args):
            i32 = ir.IntType(32)
            bits = builder.shl(builder.add(args[0], ir.Constant(i32, 127)), ir.Constant(i32, 23))
            return builder.bitcast(bits, ir.FloatType())
        return nt.float32(nt.int32), codegen

    return pow2i
