"""Source of the compiled four-branch IK batch (plain Python on arrays and floats).

Nothing here imports numba: :mod:`ama_pin.planning.ik.batch_kernels` compiles these functions
with ``numba.njit`` on first use, together with the helpers they call — the Newton step, the
residual and the angle-addition carry of :mod:`ama_pin.planning.ik.refine` and the closed-form
FK of :mod:`ama_pin.model.kinematics` (each one home, compiled as written there). The numpy
path of :mod:`ama_pin.planning.ik.batch` stays the oracle: the two agree to rounding.

- :func:`local_rbf` — the truncated RBF sums of :class:`~ama_pin.planning.ik.batch.LocalTables`
  in float32, one target and module at a time over its cell's kept centres
  (:func:`module_sums`: exponent, ``exp``, the three weighted sums in one vectorised pass, no
  (n, K) intermediate).
- :func:`exp_nonpositive` — e^x in float32 for x ≤ 0 by range reduction, a polynomial and
  2^k from the exponent bits: pure arithmetic, so the compiler vectorises it on any x86-64
  (8 lanes on AVX2; libm's scalar ``exp`` costs ~5 ns a value).
- :func:`refine` — the batch's Newton (:data:`~ama_pin.planning.ik.batch.BATCH_REFINE`: a fixed
  number of steps on every entry with the trigonometry carried by angle addition, then steps on
  the entries still above the tolerance), one entry at a time; the trigonometry at the guesses
  comes from :func:`sincos` in one vectorised pass (:func:`joint_trig_rows`), that of the later
  (few) exact recomputations from libm.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np

from ama_pin.planning.ik.refine import SMALL_STEP_RAD, advance_trig, newton_step, residual_norm

Lengths = namedtuple("Lengths", "a2 a3 d3 d4")
"""The arm lengths [m] as the compiled code reads them (a :class:`Geometry`'s fields)."""

F32 = np.float32

EXP_LOWEST = F32(-87.0)
"""Exponents below this give e^−87 ≈ 1.6e-38 instead of their (smaller) value: an error of at
most 1.6e-38 × |w| per term."""

_LOG2E = F32(1.4426950408889634)
_LN2_HI = F32(0.693359375)                   # ln 2 = _LN2_HI − _LN2_LO (Cody–Waite: k·_LN2_HI
_LN2_LO = F32(2.12194440e-4)                 # is exact in float32 for |k| ≤ 127)
_C = tuple(F32(1.0 / f) for f in (1, 1, 2, 6, 24, 120, 720))


def pow2i(k):
    """2^k as float32 for an integer −126 ≤ k ≤ 127 (compiled: the exponent bits set directly)."""
    return F32(2.0) ** k


def exp_nonpositive(x):
    """e^x in float32 for x ≤ 0 (relative error ≤ 3e-7, about 2.5 float32 ulp).

    e^x = 2^k e^r with k = round(x / ln 2), r = x − k ln 2 ∈ [−ln 2/2, ln 2/2] (ln 2 in two
    parts), e^r by its Taylor series to r⁶ (truncation 1.3e-7), 2^k from the exponent bits
    (:func:`pow2i`); x is clipped at :data:`EXP_LOWEST` so that 2^k stays a normal number.
    """
    x = max(x, EXP_LOWEST)
    k = np.int32(x * _LOG2E - F32(0.5))      # truncation toward 0 of a value ≤ 0.5: the rounding
    kf = F32(k)
    r = x - kf * _LN2_HI + kf * _LN2_LO
    e = _C[0] + r * (_C[1] + r * (_C[2] + r * (_C[3] + r * (_C[4] + r * (_C[5] + r * _C[6])))))
    return e * pow2i(k)


def local_rbf(d, groups, tables, splits, packed, out):
    """The truncated RBF sums (without the bias) of every module at inputs sorted by cell.

    Args:
        d: (n, 2) inputs minus their cell's centre, (δρ, δz) [m], sorted by cell.
        groups: (G + 1,) first row of each cell's run of inputs (and n).
        tables: (G,) the table of each run (≥ 0: runs without a table are not passed).
        splits: (n_tables, B + 1) first kept centre of each module of each table, counted over
            all tables side by side.
        packed: (8 K,) per table and module (centres a..b) the block packed[8a:8b], row-major
            (8, b − a): the exponent coefficients c0…c4 (the exponent of centre j is
            [δρ², δz², δρ, δz, 1] · c_j) and the three output weights w0…w2 [rad].
        out: (n, B, 3) the sums, written [rad].
    """
    nb = splits.shape[1] - 1
    for g in range(tables.shape[0]):
        t = tables[g]
        for k in range(nb):
            a, b = splits[t, k], splits[t, k + 1]
            block = packed[8 * a:8 * b]
            for i in range(groups[g], groups[g + 1]):
                s0, s1, s2 = module_sums(block, b - a, d[i, 0], d[i, 1])
                out[i, k, 0] = s0
                out[i, k, 1] = s1
                out[i, k, 2] = s2


def module_sums(block, m, x, z):
    """Σ_j w_j e^(h_j) for one input (x, z) = (δρ, δz) [m] over one module's m kept centres
    (``block``: :func:`local_rbf`'s (8, m) rows, flat), h_j = c0_j x² + c1_j z² + c2_j x +
    c3_j z + c4_j; returns the three sums [rad].

    A function of its own on one contiguous block: compiled apart, its loop vectorises (inlined
    into :func:`local_rbf`'s loops it does not, ~4× slower).
    """
    xx = x * x
    zz = z * z
    s0 = F32(0.0)
    s1 = F32(0.0)
    s2 = F32(0.0)
    for j in range(m):
        e = exp_nonpositive(block[j] * xx + block[m + j] * zz + block[2 * m + j] * x
                            + block[3 * m + j] * z + block[4 * m + j])
        s0 += e * block[5 * m + j]
        s1 += e * block[6 * m + j]
        s2 += e * block[7 * m + j]
    return s0, s1, s2


_PIO2_HI = 1.57079632673412561417e+00       # π/2 = _PIO2_HI + _PIO2_LO (fdlibm's split: the
_PIO2_LO = 6.07710050650619224932e-11       # first 33 bits, so n·_PIO2_HI is exact for |n| < 2^20)
_S = (-1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04,
      2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10)
_K = (4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05,
      -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11)
"""fdlibm's minimax coefficients of sin and cos on [−π/4, π/4] (its ``__kernel_sin`` and
``__kernel_cos``)."""


def sincos(x):
    """(sin x, cos x) in float64 for |x| ≲ 1e5 [rad], without branches (so a loop of them
    vectorises; libm's are scalar calls): x = n π/2 + r, |r| ≤ π/4, the polynomials of r, the
    quadrant n mod 4 choosing and signing them. Error ≤ ~2 ulp (tested against ``math``)."""
    n = math.floor(x * (2.0 / math.pi) + 0.5)
    r = (x - n * _PIO2_HI) - n * _PIO2_LO
    r2 = r * r
    sr = r + r * r2 * (_S[0] + r2 * (_S[1] + r2 * (_S[2] + r2 * (_S[3] + r2 * (_S[4]
                                                                          + r2 * _S[5])))))
    cr = 1.0 - 0.5 * r2 + r2 * r2 * (_K[0] + r2 * (_K[1] + r2 * (_K[2] + r2 * (_K[3] + r2 * (
        _K[4] + r2 * _K[5])))))
    k = int(n) & 3
    swap = (k & 1) == 1
    sin_abs = cr if swap else sr
    cos_abs = sr if swap else cr
    return (sin_abs * (1.0 - 2.0 * ((k >> 1) & 1)),
            cos_abs * (1.0 - 2.0 * (((k + 1) >> 1) & 1)))


def joint_trig_rows(q, trig):
    """The six terms (c1, s1, c2, s2, c23, s23) of every row of q (M, 3) [rad] into trig (M, 6)
    by :func:`sincos` (a loop that vectorises)."""
    for i in range(q.shape[0]):
        s1, c1 = sincos(q[i, 0])
        s2, c2 = sincos(q[i, 1])
        s23, c23 = sincos(q[i, 1] + q[i, 2])
        trig[i, 0] = c1
        trig[i, 1] = s1
        trig[i, 2] = c2
        trig[i, 3] = s2
        trig[i, 4] = c23
        trig[i, 5] = s23


def _trig(q1, q2, q3):
    """(c1, s1, c2, s2, c23, s23) of one configuration [rad] (``joint_trig`` on floats)."""
    q23 = q2 + q3
    return (math.cos(q1), math.sin(q1), math.cos(q2), math.sin(q2), math.cos(q23),
            math.sin(q23))


def refine(q, target, lengths, unchecked, max_iterations, tolerance_m, res):
    """Newton steps in place on q (M, 3) [rad] towards targets (M, 3) [m]; residuals → res (M,).

    ``unchecked`` steps on every entry (the trigonometry carried by angle addition unless a step
    exceeds :data:`~ama_pin.planning.ik.refine.SMALL_STEP_RAD`), the residual of the carried
    trigonometry, then up to ``max_iterations − unchecked`` steps while it is above
    ``tolerance_m`` (exact sin/cos) — the numpy ``refine_closed_form`` with
    ``keep_branch=False`` and no damping.

    Args:
        lengths: (4,) a2, a3, d3, d4 [m].
    """
    geom = Lengths(lengths[0], lengths[1], lengths[2], lengths[3])
    start = np.empty((q.shape[0], 6))
    joint_trig_rows(q, start)                   # at the guesses, vectorised
    for i in range(q.shape[0]):
        p = (target[i, 0], target[i, 1], target[i, 2])
        q1 = q[i, 0]
        q2 = q[i, 1]
        q3 = q[i, 2]
        trig = (start[i, 0], start[i, 1], start[i, 2], start[i, 3], start[i, 4], start[i, 5])
        for _ in range(unchecked):
            d1, d2, d3 = newton_step(geom, p, trig)
            q1 += d1
            q2 += d2
            q3 += d3
            big = max(abs(d1), abs(d2), abs(d2 + d3)) > SMALL_STEP_RAD
            if big:
                trig = _trig(q1, q2, q3)
            else:
                trig = advance_trig(trig, d1, d2, d3)
        r = residual_norm(geom, p, trig)
        for _ in range(max_iterations - unchecked):
            if not r > tolerance_m:
                break
            d1, d2, d3 = newton_step(geom, p, trig)
            q1 += d1
            q2 += d2
            q3 += d3
            trig = _trig(q1, q2, q3)
            r = residual_norm(geom, p, trig)
        q[i, 0] = q1
        q[i, 1] = q2
        q[i, 2] = q3
        res[i] = r
