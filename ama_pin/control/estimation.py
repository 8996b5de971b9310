"""The lumped-uncertainty estimate shared by the compensated controllers.

Sign convention (docs/controllers.md): with the controller's model M0, n0 = C0 q̇ + G0,

    M0 q̈ + n0(q, q̇) = τ + f0      ⇔      f0 = M0 q̈ + n0(q, q̇) − τ,

so f0 is the torque the model misses (payload gravity, friction, wind, …; for a plant
M q̈ + n = τ + d it is f0 = (M0 − M) q̈ + (n0 − n) + d, the paper's Eq. 26 with Δ = nominal −
true). A positive f0 helps the motors. The estimate has three parts:

    f̂0 = Θ q̈ + Ŵᵀ h(q, q̇) + d̂,

- Θ (3×3, symmetric, pre-trained, fixed online): the inertia error ΔM = M0 − M as a constant
  matrix. It enters the controllers' model as an inertia, M_eff = M0 − Θ (not as a torque: q̈ is
  what the controller chooses).
- Ŵᵀ h: the RBF compensator (state-dependent: gravity, payload, friction, Coriolis), pre-trained
  and updated online.
- d̂: the disturbance observer (time-dependent: wind, sway), optional.

Each step k, from the measurements at k−1 and k and the torque held in between, the measured
residual over that period is

    f0_meas = M0 (q̇_k − q̇_{k−1}) / T + n0(x̄) − τ_{k−1},   x̄ = (x_{k−1} + x_k) / 2,

(the mean acceleration over the period is what the held torque produced). The RBF learns
f0_meas − Θ q̈ at x̄; the observer tracks what is left, f0_meas − Θ q̈ − Ŵᵀh(x̄). The torque the
controllers add at step k is f̂ = Ŵᵀh(x_k) + d̂_k, with M_eff in their model.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ama_pin.model.dynamics import Dynamics

if TYPE_CHECKING:
    from ama_pin.control.compensator import Compensator
    from ama_pin.control.dob import DisturbanceObserver


def measured_residual(dynamics: Dynamics, x_prev: np.ndarray, x_now: np.ndarray,
                      tau_prev: np.ndarray, dt_s: float
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x̄ (6,), q̈ (3,), f0_meas (3,) [N·m]) over one period; x = [q; q̇] [rad, rad/s]."""
    x_bar = 0.5 * (x_prev + x_now)
    n = len(tau_prev)
    ddq = (x_now[n:] - x_prev[n:]) / dt_s
    f0 = dynamics.inverse_dynamics(x_bar[:n], x_bar[n:], ddq) - tau_prev
    return x_bar, ddq, f0


class UncertaintyEstimator:
    """f̂ = Ŵᵀh(x) + d̂ and M_eff = M0 − Θ: compensator and/or observer, updated each step.

    Args:
        dynamics: the controller's model (defines f0).
        dt_s: control period T [s].
        compensator: the RBF compensator (None: no RBF term, Θ = 0).
        observer: the disturbance observer (None: no DOB term).
        total_limit_nm: |f̂_i| ≤ this [N·m] (the sum is clipped).
    """

    def __init__(self, dynamics: Dynamics, dt_s: float, compensator: "Compensator | None" = None,
                 observer: "DisturbanceObserver | None" = None, total_limit_nm: float = 10.0):
        self.dynamics, self.dt_s = dynamics, dt_s
        self.compensator, self.observer = compensator, observer
        self.total_limit_nm = total_limit_nm
        self._x_prev: np.ndarray | None = None

    @property
    def mass_offset(self) -> np.ndarray | None:
        """Θ (3, 3) [kg·m²]: the controller's model uses M0 − Θ (None when Θ = 0)."""
        return None if self.compensator is None else self.compensator.mass_offset

    def reset(self, q: np.ndarray, dq: np.ndarray, tau_prev: np.ndarray) -> None:
        """Start a run (pre-trained weights restored, observer state zeroed)."""
        self._x_prev = np.concatenate([q, dq]).astype(float)
        if self.compensator is not None:
            self.compensator.reset()
        if self.observer is not None:
            self.observer.reset()

    def update(self, q: np.ndarray, dq: np.ndarray,
               tau_prev: np.ndarray) -> tuple[np.ndarray, dict]:
        """Learn from the last period (torque ``tau_prev`` held) and estimate f0 at (q, q̇).

        Returns:
            (f̂ (3,) [N·m], info with "f0_hat_nm", "f0_rbf_nm", "f0_dob_nm", "f0_meas_nm").
        """
        n = len(q)
        x_now = np.empty(2 * n)
        x_now[:n], x_now[n:] = q, dq
        x_bar, ddq, f0_meas = measured_residual(self.dynamics, self._x_prev, x_now, tau_prev,
                                                self.dt_s)
        self._x_prev = x_now
        target = f0_meas
        if self.compensator is not None:
            theta = self.compensator.mass_offset
            if theta is not None:
                target = f0_meas - theta.dot(ddq)
            rbf_bar, rbf_now = self.compensator.learn_and_predict(x_bar, target, x_now)
        else:
            rbf_bar = rbf_now = np.zeros(n)
        dob = self.observer.update(target - rbf_bar) if self.observer is not None else np.zeros(n)
        total = rbf_now + dob
        np.clip(total, -self.total_limit_nm, self.total_limit_nm, out=total)
        return total, {"f0_hat_nm": total, "f0_rbf_nm": rbf_now, "f0_dob_nm": dob,
                       "f0_meas_nm": f0_meas}
