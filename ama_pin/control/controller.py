"""The Controller protocol: state + reference in, joint torque out."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from ama_pin.backend import Measurement
from ama_pin.planning.reference import JointReference


@dataclass
class ControlOutput:
    """One control step's result.

    Attributes:
        tau_nm: joint torque to apply (3,) [N·m]; must satisfy |u| ≤ u_max and
            |u − u_prev| ≤ Δu_max (the loop checks and counts violations).
        qp_failed: the QP did not return a usable solution this step (the torque is then a safe
            fallback, e.g. the previous torque held inside the limits).
        info: extras to log, e.g. ``{"f0_hat_nm": ..., "qp_iters": ...}`` (JSON-able or arrays).
    """

    tau_nm: np.ndarray
    qp_failed: bool = False
    info: dict = field(default_factory=dict)


@runtime_checkable
class Controller(Protocol):
    """A joint-torque controller. ``reset`` once per run, then ``step`` every control period."""

    name: str

    def reset(self, reference: JointReference, meas: Measurement, tau_prev_nm: np.ndarray) -> None:
        """Start a run on ``reference`` from measurement ``meas``; ``tau_prev_nm`` = u(−1) [N·m]."""

    def step(self, k: int, meas: Measurement) -> ControlOutput:
        """Torque for control step k (time k·dt) given the measurement at that instant."""
