"""The lumped-uncertainty estimate shared by the compensated controllers.

Sign convention (docs/controllers.md): with the controller's model M0, n0 = C0 q̇ + G0,

    M0 q̈ + n0(q, q̇) = τ + f0      ⇔      f0 = M0 q̈ + n0(q, q̇) − τ,

so f0 is the torque the model misses (payload gravity, friction, wind, …) and a positive f0
helps the motors. The MPC adds the estimate f̂ to its model as a known torque; the CTC law
subtracts it (Eq. 27: τ = … − f̂0).

Each step k, from the measurements at k−1 and k and the torque held in between, the measured
residual over that period is

    f0_meas = M0 (q̇_k − q̇_{k−1}) / T + n0(x̄) − τ_{k−1},   x̄ = (x_{k−1} + x_k) / 2,

(the mean acceleration over the period is what the held torque produced). The RBF compensator
learns f0(x̄) from it online; the disturbance observer estimates what the RBF leaves
(f0_meas − f̂_RBF(x̄)). The estimate used at step k is f̂ = f̂_RBF(x_k) + d̂_k.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ama_pin.model.dynamics import Dynamics

if TYPE_CHECKING:
    from ama_pin.control.compensator import Compensator
    from ama_pin.control.dob import DisturbanceObserver


def measured_residual(dynamics: Dynamics, x_prev: np.ndarray, x_now: np.ndarray,
                      tau_prev: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(x̄ (6,), f0_meas (3,) [N·m]) over one period; x = [q; q̇] [rad, rad/s]."""
    x_bar = 0.5 * (x_prev + x_now)
    n = len(tau_prev)
    ddq = (x_now[n:] - x_prev[n:]) / dt_s
    q_bar, dq_bar = x_bar[:n], x_bar[n:]
    f0 = dynamics.inverse_dynamics(q_bar, dq_bar, ddq) - tau_prev
    return x_bar, f0


class UncertaintyEstimator:
    """f̂ = f̂_RBF(x) + d̂: compensator and/or disturbance observer, updated each step.

    Args:
        dynamics: the controller's model (defines f0).
        dt_s: control period T [s].
        compensator: the RBF compensator (None: no RBF term).
        observer: the disturbance observer (None: no DOB term).
        total_limit_nm: |f̂_i| ≤ this [N·m] (the sum is clipped).
    """

    def __init__(self, dynamics: Dynamics, dt_s: float, compensator: "Compensator | None" = None,
                 observer: "DisturbanceObserver | None" = None, total_limit_nm: float = 10.0):
        self.dynamics, self.dt_s = dynamics, dt_s
        self.compensator, self.observer = compensator, observer
        self.total_limit_nm = total_limit_nm
        self._x_prev: np.ndarray | None = None

    def reset(self, q: np.ndarray, dq: np.ndarray, tau_prev: np.ndarray) -> None:
        """Start a run (pre-trained weights restored, observer state zeroed)."""
        self._x_prev = np.concatenate([q, dq]).astype(float)
        if self.compensator is not None:
            self.compensator.reset()
        if self.observer is not None:
            self.observer.reset()

    def update(self, q: np.ndarray, dq: np.ndarray, tau_prev: np.ndarray) -> tuple[np.ndarray, dict]:
        """Learn from the last period (torque ``tau_prev`` held) and estimate f0 at (q, q̇).

        Returns:
            (f̂ (3,) [N·m], info with "f0_hat_nm", "f0_rbf_nm", "f0_dob_nm", "f0_meas_nm").
        """
        x_now = np.concatenate([q, dq]).astype(float)
        x_bar, f0_meas = measured_residual(self.dynamics, self._x_prev, x_now, tau_prev, self.dt_s)
        self._x_prev = x_now
        rbf_now = np.zeros(3)
        dob = np.zeros(3)
        rbf_bar = np.zeros(3)
        if self.compensator is not None:
            rbf_bar = self.compensator.learn(x_bar, f0_meas)
            rbf_now = self.compensator.predict(x_now)
        if self.observer is not None:
            dob = self.observer.update(f0_meas - rbf_bar)
        total = np.clip(rbf_now + dob, -self.total_limit_nm, self.total_limit_nm)
        return total, {"f0_hat_nm": total, "f0_rbf_nm": rbf_now, "f0_dob_nm": dob,
                       "f0_meas_nm": f0_meas}
