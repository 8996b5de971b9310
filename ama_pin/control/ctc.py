"""Computed-torque control with the RBF compensator (paper Eq. 27), limited like the MPC.

    τ = M0 (q̈_d − k_v ė − k_p e) + C0(q, q̇) q̇ + G0 − f̂0,   e = q − q_d,
    k_p = α² I, k_v = 2α I   (critically damped error dynamics ë + k_v ė + k_p e = 0),

with f̂0 = Θ v + Ŵᵀh(x) + d̂ (:mod:`ama_pin.control.estimation`), v the commanded acceleration,
i.e. τ = (M0 − Θ) v + C0 q̇ + G0 − Ŵᵀh − d̂
(the printed "C0(q, q̈)" is a typo for C0(q, q̇)). The law has no notion of the actuator limits,
so its torque is clipped: first to the slew band u(k−1) ± Δu_max, then to ±u_max (the band always
intersects the box because u(k−1) is inside it). Steps where a clip acted are reported.
"""

from __future__ import annotations

import numpy as np

from ama_pin.core.protocols import Measurement
from ama_pin.core.protocols import ControlOutput
from ama_pin.control.estimation import UncertaintyEstimator
from ama_pin.control.mpc import ControlStats
from ama_pin.control.settings import ControllerSettings, first_order_gain
from ama_pin.model.dynamics import Dynamics
from ama_pin.core.protocols import JointReference


class CTCController:
    """CTC + RBF (Eq. 27).

    Args:
        dynamics: the controller's model (M0, C0 q̇ + G0).
        settings: α and the limits.
        estimator: the f0 estimate (None: plain CTC on the model).
        name: the controller's name in logs.
    """

    def __init__(self, dynamics: Dynamics, settings: ControllerSettings | None = None,
                 estimator: UncertaintyEstimator | None = None, name: str = "ctc+rbf"):
        self.settings = settings or ControllerSettings()
        self.dynamics, self.estimator, self.name = dynamics, estimator, name
        alpha = self.settings.ctc_alpha_rad_s
        self.kp, self.kv = alpha**2, 2.0 * alpha
        self._u_max = self.settings.limits.torque_limit_nm
        self._du_max = self.settings.limits.slew_limit_nm
        self.stats = ControlStats()
        dt_s = self.settings.mpc.dt_s
        self._vel_gain = first_order_gain(self.settings.ctc_velocity_filter_hz, dt_s)
        self._est_gain = first_order_gain(self.settings.ctc_estimate_filter_hz, dt_s)
        self._fb_gain = first_order_gain(self.settings.ctc_feedback_filter_hz, dt_s)

    def reset(self, reference: JointReference, meas: Measurement, tau_prev_nm: np.ndarray) -> None:
        """Start a run; ``tau_prev_nm`` = u(−1)."""
        self._reference = reference
        self._u_prev = np.clip(np.asarray(tau_prev_nm, float), -self._u_max, self._u_max)
        self.stats = ControlStats()
        self._dq_filt = np.asarray(meas.dq_rad_s, float).copy()
        self._f0_filt: np.ndarray | None = None
        self._fb_filt: np.ndarray | None = None
        if self.estimator is not None:
            self.estimator.reset(meas.q_rad, meas.dq_rad_s, self._u_prev)

    def law(self, q, dq, q_d, dq_d, ddq_d, f0_hat) -> np.ndarray:
        """The unconstrained Eq. 27 torque [N·m] (f0_hat: the torque part Ŵᵀh + d̂)."""
        feedforward, feedback = self.law_parts(q, dq, q_d, dq_d, ddq_d, f0_hat)
        return feedforward + feedback

    def law_parts(self, q, dq, q_d, dq_d, ddq_d, f0_hat) -> tuple[np.ndarray, np.ndarray]:
        """Eq. 27 split into the reference feed-forward (M0 − Θ) q̈_d + C0 q̇ + G0 and the part
        the noise drives, (M0 − Θ)(−k_v ė − k_p e) − f̂ [N·m]; their sum is :meth:`law`."""
        e, de = q - q_d, dq - dq_d
        lim_e, lim_de = self.settings.ctc_error_limit_rad, self.settings.ctc_rate_error_limit_rad_s
        if lim_e > 0:
            e = np.clip(e, -lim_e, lim_e)
        if lim_de > 0:
            de = np.clip(de, -lim_de, lim_de)
        v = ddq_d - self.kv * de - self.kp * e
        feedforward = self.dynamics.inverse_dynamics(q, dq, ddq_d)
        feedback = self.dynamics.inverse_dynamics(q, dq, v) - feedforward - f0_hat
        theta = None if self.estimator is None else self.estimator.mass_offset
        if theta is not None:
            feedforward = feedforward - theta @ ddq_d
            feedback = feedback - theta @ (v - ddq_d)
        return feedforward, feedback

    def step(self, k: int, meas: Measurement) -> ControlOutput:
        """Torque for step k."""
        q, dq = np.asarray(meas.q_rad, float), np.asarray(meas.dq_rad_s, float)
        info: dict = {}
        f0_hat = np.zeros(3)
        if self.estimator is not None:
            f0_hat, info = self.estimator.update(q, dq, self._u_prev)
            if self._est_gain < 1.0:
                if self._f0_filt is None:
                    self._f0_filt = f0_hat.copy()
                self._f0_filt += self._est_gain * (f0_hat - self._f0_filt)
                f0_hat = self._f0_filt.copy()
        self._dq_filt += self._vel_gain * (dq - self._dq_filt)
        dq = self._dq_filt
        ref = self._reference
        i = min(k, len(ref) - 1)
        feedforward, feedback = self.law_parts(q, dq, ref.q_rad[i], ref.dq_rad_s[i],
                                               ref.ddq_rad_s2[i], f0_hat)
        if self._fb_gain < 1.0:
            if self._fb_filt is None:
                self._fb_filt = feedback.copy()
            self._fb_filt += self._fb_gain * (feedback - self._fb_filt)
            feedback = self._fb_filt.copy()
        tau_raw = feedforward + feedback
        tau = np.clip(tau_raw, self._u_prev - self._du_max, self._u_prev + self._du_max)
        tau = np.clip(tau, -self._u_max, self._u_max)
        du_at = np.abs(tau - self._u_prev) >= self._du_max * (1.0 - 1e-9)
        u_at = np.abs(tau) >= self._u_max * (1.0 - 1e-9)
        self.stats.count(du_at, u_at, False)
        info.update({"du_at_limit": du_at, "u_at_limit": u_at, "qp_iters": 0,
                     "tau_unclipped_nm": tau_raw, "limited_steps": self.stats.limited_steps})
        self._u_prev = tau
        return ControlOutput(tau, info=info, tau_unclipped_nm=tau_raw)
