"""The Backend protocol: what the control loop talks to, simulated or real.

The same loop (:func:`ama_pin.loop.run_closed_loop`) drives a :class:`SimBackend`
(``ama_pin.sim.backend``, Pinocchio plant) or a ``CanBackend`` (``ama_pin.hardware``, MIT-mode
motors over python-can). Nothing upstream knows which one runs.

Contract:

- ``start(q_start_rad, tau_hold_nm)`` brings the backend up (configure + activate on hardware)
  and returns the first measurement at t = 0. On hardware it checks that the arm is near
  ``q_start_rad``; ``tau_hold_nm`` is the torque the motors hold the pose with.
- ``step(tau_nm)`` applies the joint torque [N·m] for one control period (the backend clamps to
  its own limits once more, whatever the controller did) and returns the measurement at the next
  control instant. A fault raises :class:`ama_pin.errors.SafetyStop` *after* the backend has
  made itself safe.
- ``stop(reason)`` makes the arm safe (zero torque, motors disabled); idempotent; never raises.
- ``stats()`` returns JSON-able timing statistics (period jitter, deadline misses, latency).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np


@dataclass(frozen=True)
class Measurement:
    """What the backend measured at one control instant.

    Attributes:
        t_s: time since the start of the run [s].
        q_rad: measured joint positions (3,) [rad] (with encoder noise in simulation).
        dq_rad_s: measured joint velocities (3,) [rad/s].
        tau_nm: measured (or applied) joint torque (3,) [N·m], if the backend reports it.
        truth: simulation only — noise-free state and extras (e.g. ``{"q_rad": ..., "wrist_m": ...}``)
            for logging and metrics; never read by a controller.
    """

    t_s: float
    q_rad: np.ndarray
    dq_rad_s: np.ndarray
    tau_nm: np.ndarray | None = None
    truth: dict = field(default_factory=dict)


@runtime_checkable
class Backend(Protocol):
    """A simulated or real arm, stepped at the control period."""

    name: str
    control_period_s: float

    def start(self, q_start_rad: np.ndarray, tau_hold_nm: np.ndarray) -> Measurement:
        """Bring the arm up and return the measurement at t = 0."""

    def step(self, tau_nm: np.ndarray) -> Measurement:
        """Apply ``tau_nm`` for one control period; return the next measurement."""

    def stop(self, reason: str) -> None:
        """Make the arm safe (zero torque, disabled). Idempotent, never raises."""

    def stats(self) -> dict:
        """JSON-able timing statistics of the run so far."""
