"""The smallest complete backend, for tests and examples: three unit inertias.

:class:`MockBackend` implements the whole :class:`~ama_pin.core.protocols.Backend` contract
without a plant model: each joint is a unit inertia with viscous damping, q̈ = τ − c·q̇
[rad/s² per N·m], stepped by the exact zero-order-hold solution over the control period. It
records every torque it was given, clamps to its own limits, and can fault at a given step
(stopping itself first, then raising :class:`~ama_pin.core.errors.SafetyStop`), like a motor
that goes silent.
"""

from __future__ import annotations

import numpy as np

from ama_pin.core.errors import SafetyStop
from ama_pin.core.protocols import Backend, Measurement

__all__ = ["MockBackend"]


class MockBackend(Backend):
    """Three unit-inertia joints with damping ``damping_1_s`` [1/s].

    Args:
        control_period_s: the control period [s].
        torque_limit_nm: the backend's own joint torque limits (3,) [N·m] (None: none).
        damping_1_s: viscous damping c [1/s] (> 0).
        fault_at_step: raise SafetyStop when asked for this step (1-based; None: never).
        qp_failure_limit: consecutive failed QPs that stop the run (None: never).

    Attributes:
        torques_nm: every torque applied, after the clamp (list of (3,) arrays) [N·m].
        stop_reasons: the reasons :meth:`stop` was called with.
    """

    name = "mock"

    def __init__(self, control_period_s: float = 1e-3, torque_limit_nm=None,
                 damping_1_s: float = 1.0, fault_at_step: int | None = None,
                 qp_failure_limit: int | None = None):
        if control_period_s <= 0:
            raise ValueError(f"control_period_s must be > 0, got {control_period_s}")
        if damping_1_s <= 0:
            raise ValueError(f"damping_1_s must be > 0, got {damping_1_s}")
        self.control_period_s = float(control_period_s)
        self.torque_limit_nm = (None if torque_limit_nm is None
                                else np.broadcast_to(np.asarray(torque_limit_nm, float), 3).copy())
        self.damping_1_s = float(damping_1_s)
        self.fault_at_step = fault_at_step
        self.qp_failure_limit = qp_failure_limit
        self.torques_nm: list[np.ndarray] = []
        self.stop_reasons: list[str] = []
        self._q = np.zeros(3)
        self._dq = np.zeros(3)
        self._k = 0

    def _measure(self) -> Measurement:
        truth = {"q_rad": self._q.copy(), "dq_rad_s": self._dq.copy()}
        return Measurement(self._k * self.control_period_s, self._q.copy(), self._dq.copy(),
                           truth=truth)

    def start(self, q_start_rad, tau_hold_nm) -> Measurement:
        """At rest at ``q_start_rad`` (t = 0); ``tau_hold_nm`` is not needed by an inertia."""
        self._q, self._dq, self._k = np.array(q_start_rad, float), np.zeros(3), 0
        self.torques_nm, self.stop_reasons = [], []
        return self._measure()

    def step(self, tau_nm) -> Measurement:
        """Hold ``tau_nm`` (clamped) over one period: for c > 0 and a = τ/c,
        q̇(T) = a + (q̇₀ − a)·e^{−cT}, q(T) = q₀ + a·T + (q̇₀ − a)(1 − e^{−cT})/c."""
        if self.fault_at_step is not None and self._k + 1 >= self.fault_at_step:
            self.stop("mock fault")
            raise SafetyStop("mock fault", self._k * self.control_period_s)
        tau = np.array(tau_nm, float)
        if self.torque_limit_nm is not None:
            tau = np.clip(tau, -self.torque_limit_nm, self.torque_limit_nm)
        self.torques_nm.append(tau)
        c, t = self.damping_1_s, self.control_period_s
        a = tau / c
        decay = np.exp(-c * t)
        self._q = self._q + a * t + (self._dq - a) * (1.0 - decay) / c
        self._dq = a + (self._dq - a) * decay
        self._k += 1
        return self._measure()

    def stop(self, reason: str) -> None:
        """Record the reason (the mock has no torque to zero)."""
        self.stop_reasons.append(reason)

    def stats(self) -> dict:
        """The number of steps taken."""
        return {"steps": self._k}
