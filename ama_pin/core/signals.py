"""What a motor's firmware does to a signal: fixed-point packing and a first-order filter.

Shared by the MIT-mode codec (:mod:`ama_pin.hardware.mit_codec`), the motor emulator and the
simulator's motor sensor (:mod:`ama_pin.sim.sensor`), so that a simulation quantises and filters
exactly as the CAN path does.

Packing (the firmware's ``float_to_uint``): ``u = int((x − lo)·(2^bits − 1)/(hi − lo))``, i.e.
truncation; the firmware does not clamp, so a value beyond the range wraps modulo ``2^bits``.
A code ``u`` stands for the bin [lo + u·q, lo + (u + 1)·q) with q = (hi − lo)/(2^bits − 1):
decoding at the bottom of the bin (the firmware's ``uint_to_float``) is ½ q low on average, a
bias, not noise; :func:`code_to_centre` decodes at the bin centre (the top code, which only the
value ``hi`` itself packs to, decodes to ``hi``).
"""

from __future__ import annotations

import math

__all__ = ["pack_truncate", "code_to_bottom", "code_to_centre", "quantum", "first_order_hold"]


def quantum(lo: float, hi: float, bits: int) -> float:
    """The step q = (hi − lo)/(2^bits − 1) of a ``bits``-bit code over [lo, hi]."""
    return (hi - lo) / ((1 << bits) - 1)


def pack_truncate(x: float, lo: float, hi: float, bits: int, wrap: bool = False) -> int:
    """The firmware's packing of ``x`` over [lo, hi] by truncation.

    Args:
        wrap: False — clamp to [lo, hi] first (what a host must do before sending); True — do
            as the firmware does with an out-of-range value: keep the low ``bits`` bits (wraps).

    Raises:
        ValueError: ``x`` is not finite.
    """
    if not math.isfinite(x):
        raise ValueError(f"refusing to pack a non-finite value {x}")
    if not wrap:
        x = min(max(float(x), lo), hi)
    u = math.floor((float(x) - lo) * ((1 << bits) - 1) / (hi - lo))
    return u & ((1 << bits) - 1)


def code_to_bottom(u: int, lo: float, hi: float, bits: int) -> float:
    """The firmware's decoding: the bottom of the code's bin."""
    return u * quantum(lo, hi, bits) + lo


def code_to_centre(u: int, lo: float, hi: float, bits: int) -> float:
    """The centre of the code's bin (unbiased for truncated packing); the top code → ``hi``."""
    if u >= (1 << bits) - 1:
        return hi
    return (u + 0.5) * quantum(lo, hi, bits) + lo


def first_order_hold(y0: float, u0: float, u1: float, dt_s: float, bandwidth_hz: float) -> float:
    """A first-order low-pass filter ẏ = ω(u − y), ω = 2π·bandwidth, advanced exactly over
    ``dt_s`` with its input going linearly from ``u0`` to ``u1`` (first-order hold).

    Used for the filtered velocity and torque a Damiao motor reports: the filter is the same
    whatever the interval between two evaluations (the firmware runs it at 1 kHz; the host sees
    it only when a reply is packed). ``bandwidth_hz`` ≤ 0 or inf: no filter (returns ``u1``).
    """
    if not bandwidth_hz > 0 or math.isinf(bandwidth_hz):
        return u1
    if dt_s <= 0:
        return y0
    w_t = 2.0 * math.pi * bandwidth_hz * dt_s
    a = math.exp(-w_t)
    return a * y0 + (1.0 - a) * u0 + (u1 - u0) * (1.0 - (1.0 - a) / w_t)
