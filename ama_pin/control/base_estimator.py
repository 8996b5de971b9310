"""The drone-base state estimator: pose, velocity and acceleration at the control instants.

A constant-acceleration Kalman filter on the base's pose samples (a motion-capture class sensor or
the flight controller's pose, :class:`~ama_pin.core.protocols.PoseSource`), predicted across the
sensor's latency to each control instant.

- Translation: per world axis the state [p, ṗ, p̈] with white jerk of spectral density
  ``jerk_psd_translation`` [(m/s³)²·s]: F = [[1, h, h²/2], [0, 1, h], [0, 0, 1]],
  Q = q [[h⁵/20, h⁴/8, h³/6], [h⁴/8, h³/3, h²/2], [h³/6, h²/2, h]], H = [1, 0, 0], R = σ_p².
- Attitude: multiplicative (error-state) form with R̂ (world ← base), the world angular velocity ω
  and acceleration ω̇ as the constant-acceleration state; the innovation of a measured attitude
  R_m is log(R_m R̂ᵀ) (world frame, Pinocchio's ``log3``), the correction R̂ ← exp(K_θ z) R̂; the
  prediction R̂ ← exp(ω h + ω̇ h²/2) R̂. Same matrices as the translation with σ_θ and
  ``jerk_psd_rotation`` [(rad/s³)²·s].

The three axes of each part share F, Q, H and R, so they share one 3 × 3 covariance: the filter
is six scalar Kalman filters run as two (3, 3) state arrays (cheap at 200 Hz). The output is a
:class:`~ama_pin.core.protocols.BaseEstimate` in Pinocchio's free-flyer convention.

The constant-acceleration building blocks (:func:`constant_acceleration_transition`,
:func:`white_jerk_noise`, :func:`steady_state_gain`) serve the joint-state filters too
(:mod:`ama_pin.control.state_estimator`, :mod:`ama_pin.control.kinematic_filter`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ama_pin.core.errors import ConfigError
from ama_pin.core.protocols import BaseEstimate, PoseSample, PoseSource

__all__ = ["BaseEstimatorSettings", "BaseStateEstimator", "BaseTracker",
           "constant_acceleration_transition", "white_jerk_noise", "steady_state_gain"]


@dataclass(frozen=True)
class BaseEstimatorSettings:
    """Noise model of the filter.

    Attributes:
        position_sigma_m: σ of a position sample [m] (the sensor's).
        attitude_sigma_rad: σ of an attitude sample, per axis [rad] (the sensor's).
        jerk_psd_translation: white-jerk spectral density of the base translation [(m/s³)²·s].
        jerk_psd_rotation: the same for the attitude [(rad/s³)²·s].
        initial_velocity_sigma: prior σ of the rates at the first sample ([m/s], [rad/s]).
        initial_acceleration_sigma: prior σ of the accelerations ([m/s²], [rad/s²]).

    The defaults of the jerk densities were chosen against the true base motion, not against
    tracking runs: on the standard sway (seed 100) with the default sensor, q = 0.005 / 0.2 gave
    smaller pose, rate and acceleration errors than 10× and 100× larger densities
    (docs/world-frame.md). For scale: a sinusoid A sin(2π f t) has jerk amplitude A (2π f)³,
    1.2 rad/s³ for 1.5° at 0.6 Hz, 0.16 m/s³ for 1 cm at 0.4 Hz.
    """

    position_sigma_m: float = 5e-4
    attitude_sigma_rad: float = float(np.radians(0.05))
    jerk_psd_translation: float = 0.005
    jerk_psd_rotation: float = 0.2
    initial_velocity_sigma: float = 0.1
    initial_acceleration_sigma: float = 1.0

    def __post_init__(self):
        for name in ("position_sigma_m", "attitude_sigma_rad", "jerk_psd_translation",
                     "jerk_psd_rotation", "initial_velocity_sigma", "initial_acceleration_sigma"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ConfigError(f"pose_sensor.{name}", f"must be > 0, got {value}")


def constant_acceleration_transition(h: float) -> np.ndarray:
    """F of the constant-acceleration model [p, ṗ, p̈] over ``h`` [s]."""
    return np.array([[1.0, h, 0.5 * h * h], [0.0, 1.0, h], [0.0, 0.0, 1.0]])


def white_jerk_noise(q: float, h: float) -> np.ndarray:
    """Q of the constant-acceleration model over ``h`` [s] with white jerk of density ``q``."""
    h2, h3 = h * h, h * h * h
    return q * np.array([[h2 * h3 / 20, h2 * h2 / 8, h3 / 6], [h2 * h2 / 8, h3 / 3, h2 / 2],
                         [h3 / 6, h2 / 2, h]])


class BaseStateEstimator:
    """Constant-acceleration Kalman filter of the drone base pose (see the module docstring).

    Args:
        settings: noise model.
    """

    def __init__(self, settings: BaseEstimatorSettings = BaseEstimatorSettings()):
        self.settings = settings
        self.reset()

    def reset(self) -> None:
        """Forget everything (no sample yet)."""
        self.t_s: float | None = None
        self._trans = np.zeros((3, 3))         # rows x, y, z; columns p, ṗ, p̈ (world)
        self._rot = np.eye(3)                  # R̂ (world ← base)
        self._rates = np.zeros((3, 2))         # ω, ω̇ (world)
        s = self.settings
        prior = np.diag([0.0, s.initial_velocity_sigma**2, s.initial_acceleration_sigma**2])
        self._p_trans = prior + np.diag([s.position_sigma_m**2, 0.0, 0.0])
        self._p_rot = prior + np.diag([s.attitude_sigma_rad**2, 0.0, 0.0])

    @property
    def ready(self) -> bool:
        """Whether a sample has been received."""
        return self.t_s is not None

    # -- filter ---------------------------------------------------------------------------
    def _predict(self, h: float) -> None:
        if h <= 0:
            return
        f = constant_acceleration_transition(h)
        s = self.settings
        self._trans = self._trans @ f.T
        self._p_trans = f @ self._p_trans @ f.T + white_jerk_noise(s.jerk_psd_translation, h)
        omega, domega = self._rates[:, 0], self._rates[:, 1]
        self._rot = pin.exp3(omega * h + 0.5 * h * h * domega) @ self._rot
        self._rates = np.stack([omega + h * domega, domega], axis=1)
        self._p_rot = f @ self._p_rot @ f.T + white_jerk_noise(s.jerk_psd_rotation, h)

    @staticmethod
    def _gain(cov: np.ndarray, r: float) -> tuple[np.ndarray, np.ndarray]:
        gain = cov[:, 0] / (cov[0, 0] + r)
        return gain, cov - np.outer(gain, cov[0])

    def add(self, sample: PoseSample) -> None:
        """Fuse one pose sample (its timestamp ``t_s``; samples older than the filter are
        fused as of the filter's time — they arrive in order from a :class:`PoseSource`)."""
        pose = np.asarray(sample.pose, float)
        rot_meas = pin.Quaternion(pose[6], pose[3], pose[4], pose[5]).normalized().matrix()
        if self.t_s is None:
            self._trans[:, 0] = pose[:3]
            self._rot = rot_meas
            self.t_s = float(sample.t_s)
            return
        self._predict(float(sample.t_s) - self.t_s)
        self.t_s = max(self.t_s, float(sample.t_s))
        s = self.settings
        gain, self._p_trans = self._gain(self._p_trans, s.position_sigma_m**2)
        self._trans += np.outer(pose[:3] - self._trans[:, 0], gain)
        gain, self._p_rot = self._gain(self._p_rot, s.attitude_sigma_rad**2)
        z = pin.log3(rot_meas @ self._rot.T)
        self._rot = pin.exp3(gain[0] * z) @ self._rot
        self._rates += np.outer(z, gain[1:])

    def estimate(self, t_s: float) -> BaseEstimate:
        """The base state predicted to run time ``t_s`` [s] (the filter itself is not moved).

        Raises:
            RuntimeError: no sample yet.
        """
        if self.t_s is None:
            raise RuntimeError("BaseStateEstimator.estimate before the first pose sample")
        h = float(t_s) - self.t_s
        p, dp, ddp = (self._trans @ constant_acceleration_transition(h).T).T
        omega_w = self._rates[:, 0] + h * self._rates[:, 1]
        domega_w = self._rates[:, 1]
        rot = pin.exp3(self._rates[:, 0] * h + 0.5 * h * h * domega_w) @ self._rot
        quat = pin.Quaternion(rot).coeffs()                       # x, y, z, w
        v_lin, omega = rot.T @ dp, rot.T @ omega_w
        a_lin = rot.T @ ddp - np.cross(omega, v_lin)
        return BaseEstimate(float(t_s), np.concatenate([p, quat]), np.concatenate([v_lin, omega]),
                            np.concatenate([a_lin, rot.T @ domega_w]))


class BaseTracker:
    """A :class:`~ama_pin.core.protocols.PoseSource` and the filter behind it: the base state at
    the control instants.

    Args:
        source: where the poses come from.
        estimator: the filter (default settings when None).
    """

    def __init__(self, source: PoseSource, estimator: BaseStateEstimator | None = None):
        self.source = source
        self.estimator = estimator or BaseStateEstimator()

    def reset(self) -> None:
        """Start a run: the source restarts, the filter forgets."""
        self.source.reset()
        self.estimator.reset()

    def at(self, t_s: float) -> BaseEstimate:
        """Fuse what arrived by ``t_s`` and predict the base state to ``t_s``.

        Raises:
            RuntimeError: no pose has arrived yet (a source must be streaming before a run).
        """
        for sample in self.source.poll(t_s):
            self.estimator.add(sample)
        return self.estimator.estimate(t_s)


def steady_state_gain(f: np.ndarray, h: np.ndarray, q: np.ndarray, r: np.ndarray,
                      tol: float = 1e-13, max_iter: int = 100_000) -> tuple[np.ndarray, np.ndarray]:
    """(K, P⁻): the steady-state Kalman gain and prior covariance of x⁺ = F x + w, z = H x + v
    (cov w = Q, cov v = R), by iterating P⁻ ← F (P⁻ − P⁻Hᵀ S⁻¹ H P⁻) Fᵀ + Q to a fixed point.

    Raises:
        ValueError: no convergence within ``max_iter`` (an undetectable or unstable model).
    """
    p = np.array(q, float) + np.eye(len(q))
    for _ in range(max_iter):
        s = h @ p @ h.T + r
        k = np.linalg.solve(s, h @ p).T
        p_post = p - k @ h @ p
        p_new = f @ p_post @ f.T + q
        p_new = 0.5 * (p_new + p_new.T)
        if np.max(np.abs(p_new - p)) <= tol * max(1.0, np.max(np.abs(p))):
            p = p_new
            return np.linalg.solve(h @ p @ h.T + r, h @ p).T, p
        p = p_new
    raise ValueError("the Riccati recursion did not converge")
