"""Prescribed motions of the drone base: pose, velocity and acceleration at any time.

The plant takes the base motion as an *input* of the floating-base dynamics: at each evaluation it
asks :meth:`BaseMotion.at` for the base configuration (xyz + quaternion xyzw, Pinocchio's
free-flyer layout), its spatial velocity and its spatial acceleration, both in the base's local
frame (Pinocchio's free-flyer convention: v = [Rᵀ ṗ, ω_local], a = dv/dt, so
a_lin = Rᵀ p̈ − ω × v_lin).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import pinocchio as pin

AXES = ("roll", "pitch", "yaw", "x", "y", "z")
ROTATION_AXES = AXES[:3]
HOVER_POSITION_M = (0.0, 0.0, 1.5)  # world position of the iris base link at rest [m]


@dataclass(frozen=True)
class BaseState:
    """The base at one instant.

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

    def at(self, t_s: float) -> BaseState:
        """The base state at time ``t_s`` [s]."""


def _cross(a, b) -> np.ndarray:
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


def _state_from_world(p, dp, ddp, rot, omega_local, domega_local) -> BaseState:
    """Assemble a :class:`BaseState` from world-frame translation and local angular terms."""
    v_lin = rot.T @ dp
    a_lin = rot.T @ ddp - _cross(omega_local, v_lin)
    quat = pin.Quaternion(rot).coeffs()  # xyzw
    return BaseState(np.concatenate([p, quat]), np.concatenate([v_lin, omega_local]),
                     np.concatenate([a_lin, domega_local]))


@dataclass(frozen=True)
class StaticBase:
    """The base held at a fixed pose (hover without sway)."""

    position_m: tuple[float, float, float] = HOVER_POSITION_M

    def at(self, t_s: float) -> BaseState:
        z = np.zeros(3)
        return _state_from_world(np.asarray(self.position_m, float), z, z, np.eye(3), z, z)


@dataclass(frozen=True)
class ConstantAccelerationBase:
    """Pure translation with constant world acceleration from rest (a test motion).

    Attributes:
        acceleration_m_s2: world-frame acceleration (3,) [m/s²].
        position_m: position at t = 0 [m].
    """

    acceleration_m_s2: tuple[float, float, float]
    position_m: tuple[float, float, float] = HOVER_POSITION_M

    def at(self, t_s: float) -> BaseState:
        acc = np.asarray(self.acceleration_m_s2, float)
        p = np.asarray(self.position_m, float) + 0.5 * acc * t_s**2
        z = np.zeros(3)
        return _state_from_world(p, acc * t_s, acc, np.eye(3), z, z)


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
class SwayingBase:
    """Sum of sinusoids on roll/pitch/yaw (ZYX Euler: R = Rz(yaw)·Ry(pitch)·Rx(roll)) and x/y/z
    translation about the hover position (sways of the standard scenario: roll, pitch, lateral y)."""

    components: tuple[SwayComponent, ...]
    position_m: tuple[float, float, float] = HOVER_POSITION_M

    def _signals(self, t_s: float) -> tuple[list[float], list[float], list[float]]:
        """Value, first and second derivative of each axis (roll … z) at ``t_s``."""
        val, d1, d2 = [0.0] * 6, [0.0] * 6, [0.0] * 6
        for c in self.components:
            w = 2.0 * math.pi * c.frequency_hz
            s, co = math.sin(w * t_s + c.phase_rad), math.cos(w * t_s + c.phase_rad)
            j = AXES.index(c.axis)
            val[j] += c.amplitude * s
            d1[j] += c.amplitude * w * co
            d2[j] -= c.amplitude * w * w * s
        return val, d1, d2

    def at(self, t_s: float) -> BaseState:
        val, d1, d2 = self._signals(t_s)
        (r, p, y), (dr, dp, dy), (ddr, ddp, ddy) = val[:3], d1[:3], d2[:3]
        rot = pin.rpy.rpyToMatrix(r, p, y)  # Rz(y) Ry(p) Rx(r)
        sr, cr, sp, cp = math.sin(r), math.cos(r), math.sin(p), math.cos(p)
        omega = np.array([dr - dy * sp, dp * cr + dy * cp * sr, -dp * sr + dy * cp * cr])
        domega = np.array([
            ddr - ddy * sp - dy * dp * cp,
            ddp * cr - dp * dr * sr + ddy * cp * sr - dy * dp * sp * sr + dy * dr * cp * cr,
            -ddp * sr - dp * dr * cr + ddy * cp * cr - dy * dp * sp * cr - dy * dr * cp * sr,
        ])
        pos = np.asarray(self.position_m, float) + val[3:]
        return _state_from_world(pos, np.array(d1[3:]), np.array(d2[3:]), rot, omega, domega)
