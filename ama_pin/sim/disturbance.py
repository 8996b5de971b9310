"""External joint torques (wind on the arm): sums of sinusoids with per-joint phases."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SinusoidalTorques:
    """d_i(t) = Σ_k A_k · sin(2π f_k t + φ_ki) [N·m] on each joint i.

    Attributes:
        amplitudes_nm: (K,) amplitude of each component [N·m] (the same on every joint).
        frequencies_hz: (K,) [Hz].
        phases_rad: (K, n) phase of component k on joint i [rad].
    """

    amplitudes_nm: np.ndarray
    frequencies_hz: np.ndarray
    phases_rad: np.ndarray

    @classmethod
    def seeded(cls, amplitudes_nm, frequencies_hz, n_joints: int,
               rng: np.random.Generator) -> "SinusoidalTorques":
        """Phases drawn uniformly in [0, 2π) from ``rng``."""
        amps = np.asarray(amplitudes_nm, float)
        return cls(amps, np.asarray(frequencies_hz, float),
                   rng.uniform(0.0, 2.0 * np.pi, size=(len(amps), n_joints)))

    def __call__(self, t_s: float) -> np.ndarray:
        """The joint torques (n,) at ``t_s`` [N·m]."""
        arg = 2.0 * np.pi * self.frequencies_hz[:, None] * t_s + self.phases_rad
        return self.amplitudes_nm @ np.sin(arg)

    def many(self, t_s: np.ndarray) -> np.ndarray:
        """The joint torques (m, n) at the times ``t_s`` (m,) [N·m]."""
        t = np.asarray(t_s, float)
        arg = (2.0 * np.pi * self.frequencies_hz[:, None, None] * t[None, :, None]
               + self.phases_rad[:, None, :])
        return np.einsum("k,ktn->tn", self.amplitudes_nm, np.sin(arg))


@dataclass(frozen=True)
class JointFriction:
    """Joint friction τ_f = b·q̇ + c·tanh(q̇/ε) [N·m], opposing the motion.

    Attributes:
        viscous_nm_s_rad: b [N·m·s/rad].
        coulomb_nm: c [N·m].
        smoothing_rad_s: ε [rad/s] of the smooth (tanh) Coulomb term.
    """

    viscous_nm_s_rad: float = 0.0
    coulomb_nm: float = 0.0
    smoothing_rad_s: float = 0.01

    def __call__(self, dq_rad_s: np.ndarray) -> np.ndarray:
        """Friction torque (n,) [N·m] at joint velocities ``dq_rad_s``."""
        return (self.viscous_nm_s_rad * dq_rad_s
                + self.coulomb_nm * np.tanh(dq_rad_s / self.smoothing_rad_s))
