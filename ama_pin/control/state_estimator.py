"""The joint-state estimator in front of the controllers: a Kalman filter per joint.

The joint motors report a quantised, filtered state (:class:`~ama_pin.sim.sensor.MitSensor`, the
CAN replies): a 12-bit velocity over ±30 rad/s has a step of 60/4095 ≈ 0.0147 rad/s, so the
finite difference (q̇_k − q̇_{k−1})/T that the compensators, the DOB and the offset-free MPC's
observer learn from carries ≈ 0.6 rad/s² of quantisation noise at 100 Hz (1.5 rad/s² per
step where the code changes). The estimator fuses that measurement with what the controller's
own model predicts.

Per joint the state is x = [q, q̇, d] with d [rad/s²] the acceleration the controller's model
misses. Over one period T, with a the model acceleration of the torque held,

    a = M_eff⁻¹ (u(k−1) + τ_x(k−1) − n0(q̂, q̇̂)),     M_eff = M0 − Θ,

(τ_x the torque the controller added to its model at that step: its compensation f̂ less the
drone base's known share; Θ the compensator's inertia offset, :mod:`ama_pin.control.estimation`),
the prediction is the constant-acceleration model driven by a + d,

    x⁻ = F x̂ + G a,   F = [[1, T, T²/2], [0, 1, T], [0, 0, 1]],   G = [T²/2, T, 0],

with white jerk on d of density ``jerk_psd`` (Q of :func:`white_jerk_noise`). The measurement is
the decoded position and the reported velocity; the reported velocity went through the motor's
first-order filter (bandwidth f_v, time constant τ_v = 1/(2π f_v)), which lags a ramp by τ_v:

    z = [q_m, q̇_m + τ_v a],   H = [[1, 0, 0], [0, 1, −τ_v]],

and the noise of each is the quantisation (step²/12 of a uniform error) plus the encoder noise:
R = diag(Δq²/12 + σ_q², Δq̇²/12 + σ_q̇²) (:class:`SensorNoise`, from the scenario's sensor or
the motors file). F, H, Q and R are constant, so the gain is the steady-state Kalman gain
(:func:`steady_state_gain`, the Riccati recursion iterated to its fixed point): a fixed linear
observer, x̂ = x⁻ + K (z − H x⁻). The filter starts at the first measurement with d = 0.

Every controller gets the estimate (q̂, q̇̂) in place of the measurement
(:class:`StateEstimatingController`), so the residual the compensators learn from is
M0 (q̇̂_k − q̇̂_{k−1})/T + …: the model's prediction plus the gain-weighted innovation, not the
raw difference. The Python update is the oracle; ``kernel = "compiled"`` runs the same update as
a numba kernel (:class:`~ama_pin.control.kernels.CompiledStateEstimator`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ama_pin.control.base_estimator import (constant_acceleration_transition, steady_state_gain,
                                            white_jerk_noise)
from ama_pin.control.kinematic_filter import KinematicStateEstimator
from ama_pin.control.kernels import CompiledStateEstimator, use_compiled
from ama_pin.control.settings import STATE_ESTIMATORS, StateEstimatorSettings
from ama_pin.core.errors import ConfigError
from ama_pin.core.protocols import ControlOutput, JointReference, Measurement
from ama_pin.model.dynamics import Dynamics

__all__ = ["SensorNoise", "steady_state_gain", "JointStateEstimator",
           "StateEstimatingController", "model_torque", "with_state_estimator"]


@dataclass(frozen=True)
class SensorNoise:
    """What the estimator knows of the joint sensor.

    Attributes:
        position_sigma_rad: σ of the measured q per joint [rad] (quantisation and noise).
        velocity_sigma_rad_s: σ of the measured q̇ per joint [rad/s].
        velocity_lag_s: time constant of the reported velocity's first-order filter [s]
            (1/(2π f_v); 0 = unfiltered).
    """

    position_sigma_rad: tuple[float, ...]
    velocity_sigma_rad_s: tuple[float, ...]
    velocity_lag_s: float = 0.0

    def __post_init__(self):
        for name in ("position_sigma_rad", "velocity_sigma_rad_s"):
            values = getattr(self, name)
            if len(values) != 3 or not all(np.isfinite(v) and v > 0 for v in values):
                raise ConfigError(f"state_estimator.{name}", f"expected 3 values > 0, got "
                                  f"{values} (a sensor without noise needs no estimator)")
        if not (np.isfinite(self.velocity_lag_s) and self.velocity_lag_s >= 0):
            raise ConfigError("state_estimator.velocity_lag_s",
                              f"expected ≥ 0 s, got {self.velocity_lag_s}")

    @classmethod
    def of_sensor(cls, position_steps_rad, velocity_steps_rad_s, q_sigma_rad: float,
                  dq_sigma_rad_s: float, velocity_filter_hz: float = 0.0) -> "SensorNoise":
        """From the quantisation steps per joint (0 = not quantised), the encoder noise and the
        velocity filter's bandwidth [Hz] (0 = none): σ² = step²/12 + σ_noise²."""
        def sigma(steps, noise):
            return tuple(float(np.sqrt(s * s / 12.0 + noise * noise)) for s in steps)

        lag = 1.0 / (2.0 * np.pi * velocity_filter_hz) if velocity_filter_hz > 0 else 0.0
        return cls(sigma(position_steps_rad, q_sigma_rad),
                   sigma(velocity_steps_rad_s, dq_sigma_rad_s), lag)


def model_torque(info: dict) -> np.ndarray:
    """τ_x: the torque the controller added to its model at a step (its f̂ less the drone base's
    known share), from the step's info; 0 for a controller without an estimate."""
    extra = np.zeros(3)
    if "f0_hat_nm" in info:
        extra += info["f0_hat_nm"]
    if "tau_base_ff_nm" in info:
        extra -= info["tau_base_ff_nm"]
    return extra


class JointStateEstimator:
    """The per-joint Kalman filter of the module docstring (the Python step, the oracle).

    Args:
        dynamics: the controller's model (M0, n0).
        dt_s: control period T [s].
        noise: the sensor's noise and velocity lag.
        settings: the process noise.
        mass_offset: Θ (3, 3) [kg·m²] of the controller's compensator, or None.
    """

    def __init__(self, dynamics: Dynamics, dt_s: float, noise: SensorNoise,
                 settings: StateEstimatorSettings = StateEstimatorSettings(),
                 mass_offset: np.ndarray | None = None):
        if not (np.isfinite(settings.jerk_psd) and settings.jerk_psd > 0):
            raise ConfigError("controller.settings.state_estimator.jerk_psd",
                              f"expected > 0, got {settings.jerk_psd}")
        self.dynamics, self.dt_s, self.noise, self.settings = dynamics, float(dt_s), noise, settings
        self.mass_offset = None if mass_offset is None else np.asarray(mass_offset, float)
        t = self.dt_s
        self.f = constant_acceleration_transition(t)
        self.g = np.array([0.5 * t * t, t, 0.0])
        self.h = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, -noise.velocity_lag_s]])
        q_proc = white_jerk_noise(settings.jerk_psd, t)
        gains = []
        for sq, sv in zip(noise.position_sigma_rad, noise.velocity_sigma_rad_s):
            k, _ = steady_state_gain(self.f, self.h, q_proc, np.diag([sq * sq, sv * sv]))
            gains.append(k)
        self.gain = np.array(gains)                 # (3 joints, 3 states, 2 measurements)
        self.x = np.zeros((3, 3))                   # rows: joints; columns q, q̇, d

    def reset(self, q_rad, dq_rad_s) -> None:
        """Start at the measurement, d = 0."""
        self.x = np.zeros((3, 3))
        self.x[:, 0], self.x[:, 1] = q_rad, dq_rad_s

    def model_acceleration(self, tau_held_nm, tau_model_nm) -> np.ndarray:
        """a = M_eff⁻¹ (u + τ_x − n0(q̂, q̇̂)) at the current estimate [rad/s²]."""
        q, dq = self.x[:, 0], self.x[:, 1]
        mass = self.dynamics.mass_matrix(q)
        if self.mass_offset is not None:
            mass = mass - self.mass_offset
        rhs = (np.asarray(tau_held_nm, float) + tau_model_nm
               - self.dynamics.nonlinear_effects(q, dq))
        return np.linalg.solve(mass, rhs)

    def update(self, q_meas, dq_meas, tau_held_nm, tau_model_nm) -> tuple[np.ndarray, np.ndarray]:
        """One period: predict with the torque held over it (and the model torque τ_x of the
        step that chose it), correct with the measurement; returns (q̂, q̇̂) (copies)."""
        acc = self.model_acceleration(tau_held_nm, tau_model_nm)
        prior = self.x @ self.f.T + acc[:, None] * self.g[None, :]
        innov = np.empty((3, 2))
        innov[:, 0] = np.asarray(q_meas, float) - prior[:, 0]
        innov[:, 1] = (np.asarray(dq_meas, float) + self.noise.velocity_lag_s * acc
                       - (prior[:, 1] - self.noise.velocity_lag_s * prior[:, 2]))
        self.x = prior + np.einsum("jsm,jm->js", self.gain, innov)
        return self.x[:, 0].copy(), self.x[:, 1].copy()


class StateEstimatingController:
    """A controller fed the estimated joint state in place of the measurement.

    Args:
        controller: the wrapped controller (any of the family; its ``dynamics`` and, when it has
            one, its compensator's Θ make the model acceleration).
        estimator: the filter (:class:`JointStateEstimator` or its compiled twin).

    Each step's info gains "q_est_rad" and "dq_est_rad_s"; the measurement's other fields (time,
    torque, truth, base) pass through. Other attributes are the wrapped controller's.
    """

    def __init__(self, controller, estimator):
        self.controller, self.state_estimator = controller, estimator
        self.name = controller.name
        self._u_prev = np.zeros(3)
        self._extra = np.zeros(3)

    def __getattr__(self, name):
        if name in ("controller", "state_estimator"):
            raise AttributeError(name)
        return getattr(self.controller, name)

    def _estimated(self, meas: Measurement, q, dq) -> Measurement:
        return replace(meas, q_rad=q, dq_rad_s=dq)

    def reset(self, reference: JointReference, meas: Measurement, tau_prev_nm) -> None:
        """Start the filter at the measurement, then the controller."""
        self.state_estimator.reset(meas.q_rad, meas.dq_rad_s)
        self._u_prev = np.asarray(tau_prev_nm, float).copy()
        self._extra = np.zeros(3)
        self.controller.reset(reference, meas, tau_prev_nm)

    def step(self, k: int, meas: Measurement) -> ControlOutput:
        """Estimate the state from this measurement, then the controller's step on it."""
        q, dq = self.state_estimator.update(meas.q_rad, meas.dq_rad_s, self._u_prev, self._extra)
        out = self.controller.step(k, self._estimated(meas, q, dq))
        self._u_prev = np.asarray(out.tau_nm, float).copy()
        self._extra = model_torque(out.info)
        out.info["q_est_rad"], out.info["dq_est_rad_s"] = q, dq
        return out


def with_state_estimator(controller, settings, noise: SensorNoise | None):
    """``controller`` behind the estimator ``settings.state_estimator`` asks for (itself with
    "none"); with the compiled kernel (``settings.kernel``) the Kalman filter's update is the
    compiled one (the kinematic filter's is always Python: the controller's step stays compiled).

    Raises:
        ConfigError: an unknown kind, or a filter without the sensor's noise.
    """
    spec = settings.state_estimator
    if spec.kind not in STATE_ESTIMATORS:
        raise ConfigError("controller.state_estimator", f"expected one of "
                          f"{', '.join(STATE_ESTIMATORS)}, got {spec.kind!r}", "scenario")
    if spec.kind == "none":
        return controller
    if noise is None:
        raise ConfigError("controller.state_estimator", f"the {spec.kind} filter needs the "
                          "sensor's noise (the scenario's [sensor] and [noise], or the motors "
                          "file)",
                          "scenario")
    if spec.kind == "kinematic":  # model-free, Python only (a 3 × 3 linear update per joint)
        return StateEstimatingController(controller, KinematicStateEstimator(
            settings.mpc.dt_s, noise, spec.jerk_sigma_rad_s3))
    inner_est = getattr(controller, "estimator", None)
    theta = None if inner_est is None else inner_est.mass_offset
    est = JointStateEstimator(controller.dynamics, settings.mpc.dt_s, noise, spec, theta)
    if use_compiled(settings.kernel):
        est = CompiledStateEstimator(est)
    return StateEstimatingController(controller, est)
