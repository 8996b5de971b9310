"""A model-free joint-state estimator: a kinematic Kalman filter per joint on the position alone.

For a sensor whose velocity is the difference of the encoder's positions (Δq/T,
:class:`~ama_pin.sim.velocity_sensor.DifferencedVelocity`) the reported velocity carries no
information the positions do not: it is a fixed linear function of the last two readings, so
its noise is the position noise amplified by √2/T (σ_q = 0.23 mrad at 100 Hz gives 0.033 rad/s)
and correlated from one period to the next. This filter ignores it and estimates (q, q̇) from
the positions alone, with no model of the arm, so what it returns does not lean on the
controller's model or its compensation (unlike :mod:`ama_pin.control.state_estimator`, whose
prediction is the model's acceleration).

Per joint the state is x = [q, q̇, q̈] (rad, rad/s, rad/s²), the constant-acceleration model
over one control period T [s] driven by a jerk held constant over the period (the "discrete
white-noise jerk" model of tracking filters),

    x_{k+1} = F x_k + g j_k,   F = [[1, T, T²/2], [0, 1, T], [0, 0, 1]],   g = [T³/6, T²/2, T],

j_k white with σ_j = ``jerk_sigma_rad_s3`` [rad/s³]: Q = σ_j² g gᵀ. The measurement is the
decoded position, z = q + v, σ_v the sensor's position σ (quantisation step²/12 plus the encoder
noise, :class:`~ama_pin.control.state_estimator.SensorNoise`). F, Q, H = [1, 0, 0] and R are
constant, so the gain is the steady-state Kalman gain (the α-β-γ filter): the update is the
fixed linear observer x̂ = x⁻ + K (q_m − q⁻), x⁻ = F x̂.

Properties (tests/control/test_kinematic_filter.py): a position that is a polynomial of degree
≤ 2 in time is followed with no steady-state error in q or q̇ (F is exact for it), so the
velocity estimate has no lag on a ramp or a constant acceleration; a jerk leaves a constant
error, smaller the larger σ_j, which trades it against the noise passed through. σ_j is chosen
against the true state on training seeds (docs/controllers.md), not against tracking.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ama_pin.control.base_estimator import constant_acceleration_transition, steady_state_gain
from ama_pin.core.errors import ConfigError

if TYPE_CHECKING:
    from ama_pin.control.state_estimator import SensorNoise

__all__ = ["piecewise_jerk_noise", "KinematicStateEstimator"]


def piecewise_jerk_noise(sigma_jerk: float, dt_s: float) -> np.ndarray:
    """Q = σ_j² g gᵀ, g = [T³/6, T²/2, T], of the constant-acceleration model over ``dt_s`` [s]
    with a jerk of σ ``sigma_jerk`` [rad/s³] held over each period."""
    t = float(dt_s)
    g = np.array([t ** 3 / 6.0, t * t / 2.0, t])
    return sigma_jerk ** 2 * np.outer(g, g)


class KinematicStateEstimator:
    """The per-joint position-only filter of the module docstring.

    Args:
        dt_s: control period T [s].
        noise: the sensor's noise (its ``position_sigma_rad`` per joint is R; the velocity's is
            not used).
        jerk_sigma_rad_s3: σ_j of the jerk held over a period [rad/s³] (> 0).

    Same interface as :class:`~ama_pin.control.state_estimator.JointStateEstimator`
    (``reset``, ``update``), so :class:`~ama_pin.control.state_estimator.StateEstimatingController`
    runs either; ``update`` ignores the measured velocity and the torques.
    """

    def __init__(self, dt_s: float, noise: SensorNoise, jerk_sigma_rad_s3: float):
        if not (np.isfinite(jerk_sigma_rad_s3) and jerk_sigma_rad_s3 > 0):
            raise ConfigError("controller.settings.state_estimator.jerk_sigma_rad_s3",
                              f"expected > 0 rad/s³, got {jerk_sigma_rad_s3}")
        if not (np.isfinite(dt_s) and dt_s > 0):
            raise ConfigError("control_period_s", f"expected > 0 s, got {dt_s}")
        self.dt_s, self.noise = float(dt_s), noise
        self.jerk_sigma_rad_s3 = float(jerk_sigma_rad_s3)
        self.f = constant_acceleration_transition(self.dt_s)
        self.h = np.array([[1.0, 0.0, 0.0]])
        q_proc = piecewise_jerk_noise(self.jerk_sigma_rad_s3, self.dt_s)
        self.gain = np.array([steady_state_gain(self.f, self.h, q_proc, np.array([[s * s]]))[0][:, 0]
                              for s in noise.position_sigma_rad])    # (3 joints, 3 states)
        self.x = np.zeros((3, 3))                   # rows: joints; columns q, q̇, q̈

    def reset(self, q_rad, dq_rad_s) -> None:
        """Start at the measured position and velocity, q̈ = 0."""
        self.x = np.zeros((3, 3))
        self.x[:, 0], self.x[:, 1] = q_rad, dq_rad_s

    def update(self, q_meas, dq_meas=None, tau_held_nm=None, tau_model_nm=None):
        """One period: predict by F, correct with the measured position; returns (q̂ [rad],
        q̇̂ [rad/s]) (copies). The other arguments are the model-based filter's, unused."""
        prior = self.x @ self.f.T
        innov = np.asarray(q_meas, float) - prior[:, 0]
        self.x = prior + self.gain * innov[:, None]
        return self.x[:, 0].copy(), self.x[:, 1].copy()
