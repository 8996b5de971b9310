"""Two-way coupling: the arm's reaction moves the drone, which its own hover loop holds.

With ``[plant] two_way_coupling = true`` the base is no longer prescribed: the whole floating-base
model (:mod:`ama_pin.model.aerial`, base block b, arm block a) is integrated,

    [M_bb M_ba] [a_b]   [h_b]   [f_b(t, q_b, v_b)]
    [M_ab M_aa] [q̈  ] + [h_a] = [τ + d − τ_f      ]      (Pinocchio's ABA on the 9-DOF model),

and the drone's wrench f_b (its local frame) comes from a simple hover loop that tracks the
prescribed sway q_d(t) (now the drone's *commanded* motion):

    f_b = RNEA_b(q_d, q_arm,0; v_d, 0; a_d, 0)                      (feed-forward, arm frozen at
                                                                      its start pose)
          + K_p e + K_d ė,   e = [Rᵀ (p_d − p); log(Rᵀ R_d)],  ė = v_d,local − v (local frame)

with K_p = diag(m ω_p², m ω_p², m ω_p², I ω_a²) and K_d = 2 ζ ω · (the same inertias), m and I
the diagonal of the composite base inertia M_bb at the start (drone + arm). Defaults: position
loop 1 Hz, attitude loop 5 Hz, ζ = 0.7 (a multicopter's outer and inner loops). The arm's
reaction wrench (the base rows of its motion) is what this loop does not anticipate: moving the
arm tilts and shifts the drone until the PD balances it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

__all__ = ["HoverLoopGains", "HoverLoop"]


@dataclass(frozen=True)
class HoverLoopGains:
    """The drone's hover loop (see the module docstring).

    Attributes:
        position_hz: natural frequency of the position loop [Hz].
        attitude_hz: natural frequency of the attitude loop [Hz].
        damping: damping ratio of both.
    """

    position_hz: float = 1.0
    attitude_hz: float = 5.0
    damping: float = 0.7


class HoverLoop:
    """The wrench f_b of the module docstring for a plant's floating model.

    Args:
        model, data: the plant's floating-base model (free flyer + arm) and a data for it.
        q_arm_start: the arm pose the feed-forward freezes [rad].
        gains: loop gains.
    """

    def __init__(self, model: pin.Model, q_arm_start: np.ndarray, base_q0: np.ndarray,
                 gains: HoverLoopGains = HoverLoopGains()):
        self.model, self.data = model, model.createData()
        self.q_arm = np.asarray(q_arm_start, float).copy()
        self.gains = gains
        m_bb = pin.crba(model, self.data, np.concatenate([base_q0, self.q_arm]))[:6, :6]
        inertia = np.diag(m_bb).copy()
        w = 2.0 * np.pi * np.array([gains.position_hz] * 3 + [gains.attitude_hz] * 3)
        self.kp = inertia * w**2
        self.kd = 2.0 * gains.damping * inertia * w
        self._zeros_arm = np.zeros(len(self.q_arm))

    def wrench(self, base_q: np.ndarray, base_v: np.ndarray, desired) -> np.ndarray:
        """f_b (6,) in the base's local frame [N, N·m]; ``desired``: a BaseState (q, v, a)."""
        z = self._zeros_arm
        ff = pin.rnea(self.model, self.data, np.concatenate([desired.q, self.q_arm]),
                      np.concatenate([desired.v, z]), np.concatenate([desired.a, z]))[:6]
        now = pin.XYZQUATToSE3(base_q)
        goal = pin.XYZQUATToSE3(desired.q)
        rot = now.rotation
        err = np.concatenate([rot.T @ (goal.translation - now.translation),
                              pin.log3(rot.T @ goal.rotation)])
        # the desired velocity seen in the actual base frame
        rel = rot.T @ goal.rotation
        v_des = np.concatenate([rel @ desired.v[:3], rel @ desired.v[3:]])
        return ff + self.kp * err + self.kd * (v_des - np.asarray(base_v, float))
