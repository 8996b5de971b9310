"""An approach move: from a measured joint pose to a path's first point at bounded speed and
acceleration.

The move is a straight line in joint space, q(t) = q0 + (q1 − q0)·s(t), with s the time-optimal
trapezoidal profile of a unit distance (accelerate at the largest rate, coast at the largest
speed, brake) under the tightest of the per-joint bounds scaled to each joint's distance::

    s̈_max = min_j a_max_j / |Δq_j|,   ṡ_max = min_j v_max_j / |Δq_j|

so every joint stays within |q̇_j| ≤ v_max_j and |q̈_j| ≤ a_max_j, and all joints arrive together.
With ṡ_max² ≥ s̈_max the profile is a triangle (never coasts): T = 2·√(1 / s̈_max); else
T = 1/ṡ_max + ṡ_max/s̈_max. Velocity is zero at both ends.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["ApproachMove", "plan_approach"]


@dataclass(frozen=True)
class ApproachMove:
    """A straight joint-space move with a trapezoidal time law (see the module docstring).

    Attributes:
        q_from_rad, q_to_rad: (n,) start and end poses [rad].
        duration_s: length of the move [s] (0 when the poses coincide).
        s_velocity: the profile's coast speed ṡ_max [1/s].
        s_acceleration: the profile's acceleration s̈_max [1/s²].
    """

    q_from_rad: np.ndarray
    q_to_rad: np.ndarray
    duration_s: float
    s_velocity: float
    s_acceleration: float

    def _s(self, t_s: float) -> tuple[float, float, float]:
        """(s, ṡ, s̈) of the unit profile at ``t_s`` [s] (held at the ends outside [0, T])."""
        T, v, a = self.duration_s, self.s_velocity, self.s_acceleration
        if T <= 0.0 or t_s >= T:
            return 1.0, 0.0, 0.0
        if t_s <= 0.0:
            return 0.0, 0.0, 0.0
        t_acc = v / a
        if t_s < t_acc:
            return 0.5 * a * t_s ** 2, a * t_s, a
        if t_s <= T - t_acc:
            return 0.5 * a * t_acc ** 2 + v * (t_s - t_acc), v, 0.0
        r = T - t_s
        return 1.0 - 0.5 * a * r ** 2, a * r, -a

    def at(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q [rad], q̇ [rad/s], q̈ [rad/s²]) of the move at ``t_s`` [s] since its start."""
        s, ds, dds = self._s(float(t_s))
        dq = self.q_to_rad - self.q_from_rad
        return self.q_from_rad + s * dq, ds * dq, dds * dq


def plan_approach(q_from_rad, q_to_rad, max_velocity_rad_s, max_acceleration_rad_s2
                  ) -> ApproachMove:
    """The fastest straight move from ``q_from_rad`` to ``q_to_rad`` [rad] within per-joint
    bounds ``max_velocity_rad_s`` [rad/s] and ``max_acceleration_rad_s2`` [rad/s²] (scalars or
    (n,)).

    Raises:
        ValueError: a bound that is not positive and finite, or poses of different shapes.
    """
    q0 = np.array(q_from_rad, float)
    q1 = np.array(q_to_rad, float)
    if q0.shape != q1.shape:
        raise ValueError(f"q_from_rad {q0.shape} and q_to_rad {q1.shape} differ in shape")
    v_max = np.broadcast_to(np.asarray(max_velocity_rad_s, float), q0.shape)
    a_max = np.broadcast_to(np.asarray(max_acceleration_rad_s2, float), q0.shape)
    for name, bound in (("max_velocity_rad_s", v_max), ("max_acceleration_rad_s2", a_max)):
        if not np.all(np.isfinite(bound) & (bound > 0)):
            raise ValueError(f"{name} must be positive and finite, got {bound.tolist()}")
    dist = np.abs(q1 - q0)
    moving = dist > 0
    q0.setflags(write=False)
    q1.setflags(write=False)
    if not np.any(moving):
        return ApproachMove(q0, q1, 0.0, 1.0, 1.0)
    v = float(np.min(v_max[moving] / dist[moving]))
    a = float(np.min(a_max[moving] / dist[moving]))
    if v * v >= a:   # never reaches the coast speed: a triangle
        v = float(np.sqrt(a))
        duration = 2.0 / v
    else:
        duration = 1.0 / v + v / a
    return ApproachMove(q0, q1, duration, v, a)
