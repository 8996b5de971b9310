"""Joint references: the upper layer's output, the lower layer's input."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class JointReference:
    """A joint-space reference sampled at the control period.

    Attributes:
        t_s: sample times (N,) [s], t_s[0] = 0, uniform step ``dt_s``.
        q_rad: joint positions (N, 3) [rad], continuous (no 2π jumps) on one branch.
        dq_rad_s: joint velocities (N, 3) [rad/s].
        ddq_rad_s2: joint accelerations (N, 3) [rad/s²].
        wrist_m: the Cartesian wrist-centre reference (N, 3) [m] in the arm base frame.
        branch: the IK branch the reference stays on: "LU", "LD", "RU" or "RD".
    """

    t_s: np.ndarray
    q_rad: np.ndarray
    dq_rad_s: np.ndarray
    ddq_rad_s2: np.ndarray
    wrist_m: np.ndarray
    branch: str

    @property
    def dt_s(self) -> float:
        """The sample period [s]."""
        return float(self.t_s[1] - self.t_s[0])

    def __len__(self) -> int:
        return len(self.t_s)

    def window(self, k: int, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Samples k+1 … k+n of (q, dq, ddq), the last sample repeated past the end.

        This is what a predictive controller needs at step k for a horizon of n steps.
        """
        idx = np.minimum(np.arange(k + 1, k + 1 + n), len(self.t_s) - 1)
        return self.q_rad[idx], self.dq_rad_s[idx], self.ddq_rad_s2[idx]
