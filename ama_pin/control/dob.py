"""A disturbance observer for what the RBF compensator on (q, q̇) cannot represent.

Wind and drone sway depend on time, not on the arm's state, so an RBF on (q, q̇) averages them
out. The observer estimates the remaining residual r = f0 − f̂_RBF as a first-order lag:

    d̂_k = d̂_{k−1} + λ (r_meas,k − d̂_{k−1}),   λ = 1 − e^{−2π f_c T},

with r_meas from the finite-differenced q̇ (:mod:`ama_pin.control.estimation`). For the
nominal model (constant M0, C0 = 0) this is the discrete generalised-momentum observer
r = K (p − ∫ (τ − n0 + f̂_RBF + r) dt), p = M0 q̇, with K = −ln(1 − λ)/T: the momentum form
differentiates nothing, and its discrete update over one period is exactly the filter above.
The estimate is clipped to |d̂_i| ≤ ``output_limit_nm``.
"""

from __future__ import annotations

import numpy as np

from ama_pin.control.settings import DOBSettings, first_order_gain


class DisturbanceObserver:
    """First-order (generalised-momentum) observer of the residual torque [N·m].

    Args:
        settings: bandwidth and bound.
        dt_s: control period T [s].
    """

    def __init__(self, settings: DOBSettings, dt_s: float):
        self.settings = settings
        self.gain = first_order_gain(settings.bandwidth_hz, dt_s)
        self.estimate = np.zeros(3)

    def reset(self) -> None:
        """Zero the estimate (start of a run)."""
        self.estimate = np.zeros(3)

    def update(self, residual_nm: np.ndarray) -> np.ndarray:
        """Feed one measured residual; returns the new estimate d̂ (3,) [N·m]."""
        self.estimate = self.estimate + self.gain * (np.asarray(residual_nm, float) - self.estimate)
        lim = self.settings.output_limit_nm
        np.clip(self.estimate, -lim, lim, out=self.estimate)
        return self.estimate.copy()
