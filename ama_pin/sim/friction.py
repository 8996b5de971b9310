"""Stribeck friction with stiction: a breakaway level above the sliding (Coulomb) level.

    τ_f(q̇) = [c + (s − c) exp(−(q̇/v_s)²)] · tanh(q̇/ε) + b q̇

with c the Coulomb (sliding) level, s ≥ c the static (breakaway) level, v_s the Stribeck
velocity, b the viscous coefficient and ε the smoothing of the sign. At rest the law gives
zero, and within |q̇| ≲ ε it is a steep damper of slope s/ε: on the Pinocchio plant stiction is
that smooth approximation. The MuJoCo plant sticks truly: its ``frictionloss`` is set to the
static level s (a constraint that holds the joint up to s) and the drop to c at speed is
applied as a force (:meth:`StribeckFriction.relief`, :mod:`ama_pin.sim.mujoco_plant`). The
smooth tanh law (:class:`~ama_pin.sim.disturbance.JointFriction`) stays the default.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["StribeckFriction"]


@dataclass(frozen=True)
class StribeckFriction:
    """Stribeck + Coulomb + viscous joint friction, opposing the motion (module docstring).

    Attributes:
        viscous_nm_s_rad: b [N·m·s/rad].
        coulomb_nm: c, the sliding level [N·m].
        static_nm: s ≥ c, the breakaway level [N·m].
        stribeck_velocity_rad_s: v_s > 0 [rad/s].
        smoothing_rad_s: ε > 0 of the smooth sign [rad/s].
    """

    viscous_nm_s_rad: float = 0.0
    coulomb_nm: float = 0.0
    static_nm: float = 0.0
    stribeck_velocity_rad_s: float = 0.1
    smoothing_rad_s: float = 0.01

    def __post_init__(self):
        if not (self.static_nm >= self.coulomb_nm >= 0 and self.stribeck_velocity_rad_s > 0
                and self.smoothing_rad_s > 0 and self.viscous_nm_s_rad >= 0):
            raise ValueError(f"expected s ≥ c ≥ 0, v_s > 0, ε > 0, b ≥ 0; got {self}")

    def level(self, dq_rad_s) -> np.ndarray:
        """The dry-friction level c + (s − c) exp(−(q̇/v_s)²) [N·m] at ``dq_rad_s``."""
        x = np.asarray(dq_rad_s, float) / self.stribeck_velocity_rad_s
        return self.coulomb_nm + (self.static_nm - self.coulomb_nm) * np.exp(-x * x)

    def __call__(self, dq_rad_s) -> np.ndarray:
        """Friction torque (n,) [N·m] at joint velocities ``dq_rad_s`` (the smooth law)."""
        dq = np.asarray(dq_rad_s, float)
        return self.level(dq) * np.tanh(dq / self.smoothing_rad_s) + self.viscous_nm_s_rad * dq

    def relief(self, dq_rad_s) -> np.ndarray:
        """The torque (n,) [N·m] that lowers a dry friction of constant level s to
        :meth:`level` while sliding: (s − level(q̇))·sign(q̇), along the motion."""
        dq = np.asarray(dq_rad_s, float)
        return (self.static_nm - self.level(dq)) * np.sign(dq)
