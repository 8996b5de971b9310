"""A minimal plant and references for the controller tests (independent of ama_pin.sim).

The plant integrates the FullDynamics of a Pinocchio model with RK4 at 1 kHz, the torque held over
each 10 ms control period, plus an optional external joint torque d(t) and encoder noise.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
import pytest

from ama_pin.core.protocols import Backend, Measurement
from ama_pin.experiment.loop import run_closed_loop
from ama_pin.model.dynamics import FullDynamics, NominalDynamics
from ama_pin.model.robot import load_arm
from ama_pin.core.protocols import JointReference

DT_S = 0.01
Q0 = np.array([0.4, -0.6, 0.9])


class QuickBackend(Backend):
    """Backend protocol over an RK4 integration of ``dynamics`` (1 kHz, torque held)."""

    name = "quick"
    control_period_s = DT_S

    def __init__(self, dynamics, disturbance=None, noise=(0.0, 0.0), seed=0, substeps=10):
        self.dyn, self.disturbance = dynamics, disturbance
        self.noise = noise
        self.rng = np.random.default_rng(seed)
        self.substeps = substeps

    def _meas(self):
        q = self.q + self.noise[0] * self.rng.standard_normal(3)
        dq = self.dq + self.noise[1] * self.rng.standard_normal(3)
        truth = {"q_rad": self.q.copy(), "dq_rad_s": self.dq.copy()}
        return Measurement(self.t, q, dq, truth=truth)

    def start(self, q_start_rad, tau_hold_nm):
        self.q, self.dq, self.t = np.array(q_start_rad, float), np.zeros(3), 0.0
        return self._meas()

    def _acc(self, t, q, dq, tau):
        d = self.disturbance(t) if self.disturbance is not None else 0.0
        return self.dyn.forward_dynamics(q, dq, tau + d)

    def step(self, tau_nm):
        h = DT_S / self.substeps
        for _ in range(self.substeps):
            t, q, dq = self.t, self.q, self.dq
            k1q, k1v = dq, self._acc(t, q, dq, tau_nm)
            k2q = dq + h / 2 * k1v
            k2v = self._acc(t + h / 2, q + h / 2 * k1q, dq + h / 2 * k1v, tau_nm)
            k3q = dq + h / 2 * k2v
            k3v = self._acc(t + h / 2, q + h / 2 * k2q, dq + h / 2 * k2v, tau_nm)
            k4q, k4v = dq + h * k3v, self._acc(t + h, q + h * k3q, dq + h * k3v, tau_nm)
            self.q = q + h / 6 * (k1q + 2 * k2q + 2 * k3q + k4q)
            self.dq = dq + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
            self.t = t + h
        return self._meas()

    def stop(self, reason):
        pass

    def stats(self):
        return {}


def quintic_reference(q0, q1, duration_s, hold_s=0.3, dt_s=DT_S) -> JointReference:
    """Rest-to-rest quintic from q0 to q1 over ``duration_s``, then held for ``hold_s``."""
    t = np.arange(0.0, duration_s + hold_s + 1e-9, dt_s)
    s = np.clip(t / duration_s, 0.0, 1.0)[:, None]
    dq_total = (np.asarray(q1) - np.asarray(q0))[None, :]
    pos = 10 * s**3 - 15 * s**4 + 6 * s**5
    vel = (30 * s**2 - 60 * s**3 + 30 * s**4) / duration_s
    acc = (60 * s - 180 * s**2 + 120 * s**3) / duration_s**2
    return JointReference(t, q0 + pos * dq_total, vel * dq_total, acc * dq_total,
                          np.full((len(t), 3), np.nan), "LU")


def run(controller, backend, reference, tau0, limits=(10.0, 0.05)):
    """Closed loop through ama_pin.experiment.loop."""
    return run_closed_loop(backend, controller, reference, tau0, np.full(3, limits[0]),
                           np.full(3, limits[1]))


@dataclass(frozen=True)
class ControlKit:
    """The helpers of this file, typed (tests cannot import conftest in importlib mode)."""

    Q0: np.ndarray
    DT_S: float
    QuickBackend: type
    quintic_reference: Callable[..., JointReference]
    run: Callable[..., object]
    wind: Callable[..., Callable]


@pytest.fixture(scope="session")
def kit() -> ControlKit:
    """The quick plant and reference helpers."""
    return ControlKit(Q0, DT_S, QuickBackend, quintic_reference, run, wind)


@pytest.fixture(scope="session")
def arm():
    return load_arm()


@pytest.fixture(scope="session")
def full_dyn(arm):
    return FullDynamics(arm.model)


@pytest.fixture(scope="session")
def nominal_dyn(arm):
    return NominalDynamics.from_description(arm.description)


@pytest.fixture(scope="session")
def loaded_dyn(arm):
    return FullDynamics(arm.with_payload(0.3, 1.15))


def wind(t):
    """A sinusoidal joint disturbance torque [N·m]."""
    return 0.1 * np.sin(2 * np.pi * 0.5 * t + np.array([0.3, 1.1, 2.0])) \
        + 0.05 * np.sin(2 * np.pi * 1.3 * t + np.array([0.7, 0.1, 1.5]))
