"""A simulated drone-pose sensor (motion-capture class): the true base pose sampled, noised, delayed.

Samples are taken at t_i = i / rate_hz (i may be negative: the sensor has been running for
``warmup_s`` before the run starts, as a mocap system has, so the estimator is settled at t = 0),
with white Gaussian noise on the position (σ_p per world axis) and on the attitude (a rotation
exp(δθ) applied on the world side, δθ ~ N(0, σ_θ² I)), and reach the computer at t_i + latency.
It implements :class:`~ama_pin.core.protocols.PoseSource`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ama_pin.core.protocols import PoseSample
from ama_pin.sim.base_motion import BaseMotion

__all__ = ["PoseSensorSpec", "SimulatedPoseSensor"]


@dataclass(frozen=True)
class PoseSensorSpec:
    """The sensor's characteristics (defaults: a motion-capture system).

    Attributes:
        rate_hz: sample rate [Hz].
        latency_s: delay from the sample's instant to its arrival [s].
        position_sigma_m: σ of the position noise per axis [m].
        attitude_sigma_rad: σ of the attitude noise per axis [rad].
    """

    rate_hz: float = 200.0
    latency_s: float = 0.005
    position_sigma_m: float = 5e-4
    attitude_sigma_rad: float = float(np.radians(0.05))


class SimulatedPoseSensor:
    """The pose of a :class:`~ama_pin.sim.base_motion.BaseMotion` (or of a coupled plant's base,
    through ``truth``) as a sensor reports it.

    Args:
        truth: callable t (n,) [s] → poses (n, 7) (xyz + quat xyzw), e.g. ``base_motion_poses``.
        spec: the sensor.
        seed: seed of the noise (its own stream).
        warmup_s: how long the sensor ran before t = 0 [s].
    """

    def __init__(self, truth, spec: PoseSensorSpec = PoseSensorSpec(), seed: int = 0,
                 warmup_s: float = 0.5):
        if spec.rate_hz <= 0 or spec.latency_s < 0:
            raise ValueError(f"pose sensor needs rate_hz > 0 and latency_s ≥ 0, got {spec}")
        self.truth, self.spec, self.seed, self.warmup_s = truth, spec, int(seed), float(warmup_s)
        self.reset()

    def reset(self) -> None:
        """Restart at t = 0 (same noise samples for the same seed)."""
        self._rng = np.random.default_rng(self.seed)
        self._next = -int(np.floor(self.warmup_s * self.spec.rate_hz))

    def poll(self, t_s: float) -> list[PoseSample]:
        """Samples with t_i + latency ≤ t_s not yet returned, oldest first."""
        spec = self.spec
        last = int(np.floor((float(t_s) - spec.latency_s) * spec.rate_hz + 1e-9))
        if last < self._next:
            return []
        idx = np.arange(self._next, last + 1)
        self._next = last + 1
        times = idx / spec.rate_hz
        poses = np.array(self.truth(times), float).reshape(len(idx), 7)
        draws = self._rng.standard_normal((len(idx), 6))   # 6 per sample: batching-independent
        poses[:, :3] += spec.position_sigma_m * draws[:, :3]
        noise = spec.attitude_sigma_rad * draws[:, 3:]
        out = []
        for t, pose, d in zip(times, poses, noise):
            rot = pin.exp3(d) @ pin.Quaternion(pose[6], *pose[3:6]).normalized().matrix()
            pose[3:] = pin.Quaternion(rot).coeffs()
            out.append(PoseSample(float(t), pose, float(t) + spec.latency_s))
        return out


def base_motion_poses(motion: BaseMotion):
    """The truth callable of a prescribed base motion: t (n,) → poses (n, 7)."""
    return lambda t_s: motion.at_many(np.asarray(t_s, float)).q
