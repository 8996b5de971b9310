"""Prescribed motions of the drone base: pose, velocity and acceleration at any time.

The plant takes the base motion as an *input* of the floating-base dynamics: it asks
:meth:`BaseMotion.at_many` for the base configuration (xyz + quaternion xyzw, Pinocchio's
free-flyer layout), its spatial velocity and its spatial acceleration at the RK4 stage times, both
in the base's local frame (Pinocchio's free-flyer convention: v = [Rᵀ ṗ, ω_local], a = dv/dt,
so a_lin = Rᵀ p̈ − ω × v_lin). Evaluations are vectorised over the times of one control period.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from ama_pin.model.aerial import HOVER_POSITION_M

AXES = ("roll", "pitch", "yaw", "x", "y", "z")
ROTATION_AXES = AXES[:3]


@dataclass(frozen=True)
class BaseState:
    """The base at one instant (or at n instants: arrays with a leading axis of n).

    Attributes:
        q: configuration (7,): position [m] + quaternion xyzw, in the world.
        v: spatial velocity (6,) in the local frame: linear [m/s], angular [rad/s].
        a: spatial acceleration (6,) in the local frame: [m/s²], [rad/s²].
    """

    q: np.ndarray
    v: np.ndarray
    a: np.ndarray


class BaseMotion(Protocol):
    """A prescribed base trajectory."""

    def at_many(self, t_s: np.ndarray) -> BaseState:
        """The base states at the times ``t_s`` (n,) [s]: q (n, 7), v (n, 6), a (n, 6)."""

    def at(self, t_s: float) -> BaseState:
        """The base state at time ``t_s`` [s]."""


class _Motion:
    """``at`` from ``at_many``."""

    def at(self, t_s: float) -> BaseState:
        s = self.at_many(np.array([float(t_s)]))
        return BaseState(s.q[0], s.v[0], s.a[0])


def _zyx(r, p, y):
    """Rotation matrices (n, 3, 3) R = Rz(y) Ry(p) Rx(r), quaternions (n, 4) xyzw, and
    (cos r, sin r, cos p, sin p) (n,) each."""
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    rot = np.empty((len(cr), 3, 3))         # filled in place: the values of a stack of rows
    rot[:, 0, 0], rot[:, 0, 1] = cy * cp, cy * sp * sr - sy * cr
    rot[:, 0, 2] = cy * sp * cr + sy * sr
    rot[:, 1, 0], rot[:, 1, 1] = sy * cp, sy * sp * sr + cy * cr
    rot[:, 1, 2] = sy * sp * cr - cy * sr
    rot[:, 2, 0], rot[:, 2, 1], rot[:, 2, 2] = -sp, cp * sr, cp * cr
    hr, hp, hy = 0.5 * r, 0.5 * p, 0.5 * y
    c1, s1, c2, s2, c3, s3 = np.cos(hr), np.sin(hr), np.cos(hp), np.sin(hp), np.cos(hy), np.sin(hy)
    quat = _columns([s1 * c2 * c3 - c1 * s2 * s3, c1 * s2 * c3 + s1 * c2 * s3,
                     c1 * c2 * s3 - s1 * s2 * c3, c1 * c2 * c3 + s1 * s2 * s3])
    return rot, quat, (cr, sr, cp, sp)


def _columns(parts) -> np.ndarray:
    """The (n,) or (n, k) ``parts`` side by side in one (n, Σk) array (= ``np.column_stack``,
    written into one preallocated array)."""
    parts = [np.asarray(x) for x in parts]
    widths = [1 if x.ndim == 1 else x.shape[1] for x in parts]
    out = np.empty((len(parts[0]), sum(widths)))
    j = 0
    for x, w in zip(parts, widths):
        if x.ndim == 1:
            out[:, j] = x
        else:
            out[:, j:j + w] = x
        j += w
    return out


def _states(p, dp, ddp, rot, quat, omega, domega) -> BaseState:
    """Local-frame free-flyer states from world translation terms (n, 3) and local ω, ω̇ (n, 3)."""
    v_lin = np.einsum("nji,nj->ni", rot, dp)
    a_lin = np.einsum("nji,nj->ni", rot, ddp) - np.cross(omega, v_lin)
    return BaseState(_columns([p, quat]), _columns([v_lin, omega]), _columns([a_lin, domega]))


@dataclass(frozen=True)
class StaticBase(_Motion):
    """The base held at a fixed pose (hover without sway)."""

    position_m: tuple[float, float, float] = HOVER_POSITION_M

    def at_many(self, t_s) -> BaseState:
        n = len(np.atleast_1d(t_s))
        z = np.zeros((n, 3))
        quat = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
        return _states(np.tile(self.position_m, (n, 1)), z, z, np.tile(np.eye(3), (n, 1, 1)),
                       quat, z, z)


@dataclass(frozen=True)
class ConstantAccelerationBase(_Motion):
    """Pure translation with constant world acceleration from rest (a test motion).

    Attributes:
        acceleration_m_s2: world-frame acceleration (3,) [m/s²].
        position_m: position at t = 0 [m].
    """

    acceleration_m_s2: tuple[float, float, float]
    position_m: tuple[float, float, float] = HOVER_POSITION_M

    def at_many(self, t_s) -> BaseState:
        t = np.atleast_1d(np.asarray(t_s, float))[:, None]
        acc = np.asarray(self.acceleration_m_s2, float)[None, :]
        z = np.zeros((len(t), 3))
        quat = np.tile([0.0, 0.0, 0.0, 1.0], (len(t), 1))
        return _states(np.asarray(self.position_m) + 0.5 * acc * t**2, acc * t,
                       np.repeat(acc, len(t), 0), np.tile(np.eye(3), (len(t), 1, 1)), quat, z, z)


@dataclass(frozen=True)
class SwayComponent:
    """One sinusoid of the sway: value(t) = amplitude · sin(2π f t + phase).

    Attributes:
        axis: "roll", "pitch", "yaw" (amplitude [rad]) or "x", "y", "z" (amplitude [m], world).
        amplitude: [rad] or [m].
        frequency_hz: [Hz].
        phase_rad: [rad].
    """

    axis: str
    amplitude: float
    frequency_hz: float
    phase_rad: float


@dataclass(frozen=True)
class SwayingBase(_Motion):
    """Sum of sinusoids on roll/pitch/yaw (ZYX Euler: R = Rz(yaw)·Ry(pitch)·Rx(roll)) and x/y/z
    translation about the hover position (the standard scenario sways in roll, pitch, lateral y).
    """

    components: tuple[SwayComponent, ...]
    position_m: tuple[float, float, float] = HOVER_POSITION_M

    def _signals(self, t: np.ndarray) -> np.ndarray:
        """(3, n, 6): value, first and second derivative of each axis (roll … z) at times t."""
        out = np.zeros((3, len(t), len(AXES)))
        for c in self.components:
            w = 2.0 * np.pi * c.frequency_hz
            arg = w * t + c.phase_rad
            s, co = np.sin(arg), np.cos(arg)
            j = AXES.index(c.axis)
            out[0, :, j] += c.amplitude * s
            out[1, :, j] += c.amplitude * w * co
            out[2, :, j] -= c.amplitude * w * w * s
        return out

    def at_many(self, t_s) -> BaseState:
        t = np.atleast_1d(np.asarray(t_s, float))
        val, d1, d2 = self._signals(t)
        r, p, y = val[:, 0], val[:, 1], val[:, 2]
        dr, dp, dy = d1[:, 0], d1[:, 1], d1[:, 2]
        ddr, ddp, ddy = d2[:, 0], d2[:, 1], d2[:, 2]
        rot, quat, (cr, sr, cp, sp) = _zyx(r, p, y)
        omega = _columns([dr - dy * sp, dp * cr + dy * cp * sr, -dp * sr + dy * cp * cr])
        domega = _columns([
            ddr - ddy * sp - dy * dp * cp,
            ddp * cr - dp * dr * sr + ddy * cp * sr - dy * dp * sp * sr + dy * dr * cp * cr,
            -ddp * sr - dp * dr * cr + ddy * cp * cr - dy * dp * sp * cr - dy * dr * cp * sr,
        ])
        pos = np.asarray(self.position_m, float) + val[:, 3:]
        return _states(pos, d1[:, 3:], d2[:, 3:], rot, quat, omega, domega)
