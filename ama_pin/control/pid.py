"""PID with gravity compensation (``pid``): the classical baseline beside the MPC family.

    τ = G0(q) + K_p e + K_i ∫e dt + K_d (q̇_d − q̇_f),      e = q_d − q,

G0 the gravity of the controller's model, q̇_f the measured velocity through a first-order filter.
Gains by a rule on the model (no run looked at): per joint, J = M0_ii at the start pose and a
triple closed-loop pole at −ω on the double integrator J q̈ = τ − G0: K_p = 3 J ω², K_d = 3 J ω,
K_i = J ω³ (:class:`~ama_pin.control.settings.PIDSettings`).

The law knows no limits. Its output (``ControlOutput.tau_unclipped_nm``: what the loop checks) is
clipped to the slew band u(k−1) ± Δu_max and then to ±u_max, like the CTC's. Anti-windup by
conditional integration: on a joint whose output was clipped, the error is not integrated when it
would push further into the clip; the integral term is also bounded to ±u_max. Bumpless start:
the integrator starts at u(−1) − G0(q0), so the first command equals the torque held.
"""

from __future__ import annotations

import numpy as np

from ama_pin.control.mpc import ControlStats
from ama_pin.control.settings import AT_LIMIT, ControllerSettings, first_order_gain
from ama_pin.core.protocols import ControlOutput, JointReference, Measurement
from ama_pin.model.dynamics import Dynamics

__all__ = ["PIDController", "pid_gains"]


def pid_gains(inertia_kg_m2: np.ndarray, bandwidth_rad_s: float
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(K_p [N·m/rad], K_i [N·m/(rad·s)], K_d [N·m·s/rad]) per joint for a triple pole at −ω."""
    j, w = np.asarray(inertia_kg_m2, float), float(bandwidth_rad_s)
    return 3.0 * j * w**2, j * w**3, 3.0 * j * w


class PIDController:
    """PID + gravity compensation on a :class:`Dynamics` (its G0 and, for the gains, its M0).

    Args:
        dynamics: the controller's model.
        settings: ω, the velocity filter and the limits.
        name: the controller's name in logs.
    """

    def __init__(self, dynamics: Dynamics, settings: ControllerSettings | None = None,
                 name: str = "pid"):
        self.settings = settings or ControllerSettings()
        self.dynamics, self.name = dynamics, name
        self._u_max = self.settings.limits.torque_limit_nm
        self._du_max = self.settings.limits.slew_limit_nm
        self._dt = self.settings.mpc.dt_s
        self._vel_gain = first_order_gain(self.settings.pid.velocity_filter_hz, self._dt)
        self.stats = ControlStats()

    def reset(self, reference: JointReference, meas: Measurement, tau_prev_nm: np.ndarray) -> None:
        """Start a run: gains from M0 at the start pose, integrator for a bumpless start."""
        self._reference = reference
        q0 = np.asarray(meas.q_rad, float)
        inertia = np.diag(self.dynamics.mass_matrix(q0))
        self.kp, self.ki, self.kd = pid_gains(inertia, self.settings.pid.bandwidth_rad_s)
        self._u_prev = np.clip(np.asarray(tau_prev_nm, float), -self._u_max, self._u_max)
        self._integral_nm = np.clip(self._u_prev - self.dynamics.gravity(q0),
                                    -self._u_max, self._u_max)  # K_i ∫e, in N·m
        self._dq_filt = np.asarray(meas.dq_rad_s, float).copy()
        self.stats = ControlStats()

    def step(self, k: int, meas: Measurement) -> ControlOutput:
        """Torque for step k."""
        q = np.asarray(meas.q_rad, float)
        self._dq_filt += self._vel_gain * (np.asarray(meas.dq_rad_s, float) - self._dq_filt)
        ref = self._reference
        i = min(k, len(ref) - 1)
        e = ref.q_rad[i] - q
        de = ref.dq_rad_s[i] - self._dq_filt
        tau_raw = self.dynamics.gravity(q) + self.kp * e + self._integral_nm + self.kd * de
        tau = np.clip(tau_raw, self._u_prev - self._du_max, self._u_prev + self._du_max)
        tau = np.clip(tau, -self._u_max, self._u_max)
        pushing = np.sign(tau_raw - tau) * np.sign(e) > 0   # integrating would wind up
        grow = np.where(pushing, 0.0, self.ki * e * self._dt)
        self._integral_nm = np.clip(self._integral_nm + grow, -self._u_max, self._u_max)
        du_at = np.abs(tau - self._u_prev) >= AT_LIMIT * self._du_max
        u_at = np.abs(tau) >= AT_LIMIT * self._u_max
        self.stats.count(du_at, u_at, False)
        info = {"du_at_limit": du_at, "u_at_limit": u_at, "qp_iters": 0,
                "limited_steps": self.stats.limited_steps, "pid_integral_nm": self._integral_nm.copy()}
        self._u_prev = tau
        return ControlOutput(tau, info=info, tau_unclipped_nm=tau_raw)
