"""The drone base's motion fed forward: the torque it exerts on the arm, from Pinocchio.

The controllers' models describe the arm on a still, level base. Beneath a moving drone the arm
rows of the floating-base dynamics (:mod:`ama_pin.model.aerial`, as the plant) add

    τ_b(q, q̇; base) = RNEA_a(q_b, q; v_b, q̇; [a_b; 0]) − RNEA_a(q_hover, q; 0, q̇; 0)

(gravity seen in the tilted base, the inertial forces of the base's acceleration, the Coriolis and
centrifugal terms of its rotation), which the motors must supply on top of what the model asks
for. :class:`BaseFeedForward` computes it on the controller's *nominal* arm (no payload: the
controller does not know it; the estimator and the observer take what is left) from the
measured base state (:class:`~ama_pin.core.protocols.BaseEstimate`). The controllers add −τ_b
to their model's known torque and learn from u − τ_b, so the compensator and the disturbance
observer see only the residual.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ama_pin.core.protocols import BaseEstimate
from ama_pin.model.aerial import DEFAULT_BASE_POSE, mount_arm_on_drone

__all__ = ["BaseFeedForward"]


class BaseFeedForward:
    """τ_b of the module docstring for one arm model.

    Args:
        arm_model: the controller's (nominal) fixed-base arm model, not changed.
    """

    def __init__(self, arm_model: pin.Model):
        self.mounted = mount_arm_on_drone(arm_model)
        self.model = self.mounted.model
        self.data = self.model.createData()
        self._nb = self.mounted.base_nv
        self._qf = np.concatenate([DEFAULT_BASE_POSE, np.zeros(self.mounted.n_arm)])
        self._vf = np.zeros(self.model.nv)
        self._af = np.zeros(self.model.nv)
        self._nqb = self.mounted.base_nq

    def _arm_rnea(self, pose, q, v_base, dq, a_base) -> np.ndarray:
        qf, vf, af, nqb, nb = self._qf, self._vf, self._af, self._nqb, self._nb
        qf[:nqb], qf[nqb:] = pose, q
        vf[:nb], vf[nb:] = v_base, dq
        af[:nb] = a_base
        return pin.rnea(self.model, self.data, qf, vf, af)[nb:].copy()

    def torque(self, q_rad: np.ndarray, dq_rad_s: np.ndarray, base: BaseEstimate) -> np.ndarray:
        """τ_b (3,) [N·m] at the arm state (q, q̇) with the base in state ``base``."""
        q, dq = np.asarray(q_rad, float), np.asarray(dq_rad_s, float)
        zero = np.zeros(self._nb)
        moving = self._arm_rnea(base.pose, q, base.velocity, dq, base.acceleration)
        still = self._arm_rnea(DEFAULT_BASE_POSE, q, zero, dq, zero)
        return moving - still
