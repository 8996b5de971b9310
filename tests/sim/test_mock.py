"""The shipped mock backend: the whole Backend contract, the inertia's motion and its fault."""

import numpy as np
import pytest

from ama_pin.core.errors import SafetyStop
from ama_pin.core.protocols import Backend
from ama_pin.sim.mock import MockBackend


def test_mock_declares_the_whole_contract():
    """The mock is a Backend with every member's default (no probing needed by callers)."""
    b = MockBackend()
    assert isinstance(b, Backend)
    assert b.motors is None and b.limits_source == "" and b.frame_records() is None
    b.set_gravity_model(lambda q: np.zeros(3))  # accepted and ignored


def test_mock_step_matches_a_fine_euler_integration():
    """One held-torque period of q̈ = τ − c·q̇ agrees with 200 000 explicit Euler substeps."""
    b = MockBackend(control_period_s=0.02, damping_1_s=3.0)
    b.start(np.array([0.1, -0.2, 0.3]), np.zeros(3))
    b.step(np.array([1.0, 0.0, -2.0]))              # leave rest first
    m0 = b._measure()
    tau = np.array([0.5, -1.5, 2.0])
    m1 = b.step(tau)
    q, dq, n = m0.q_rad.copy(), m0.dq_rad_s.copy(), 200_000
    h = 0.02 / n
    for _ in range(n):
        q, dq = q + h * dq, dq + h * (tau - 3.0 * dq)
    assert np.allclose(m1.q_rad, q, atol=1e-8) and np.allclose(m1.dq_rad_s, dq, atol=1e-6)


def test_mock_clamps_and_faults_after_stopping():
    """Torques beyond the limit are clamped; at the fault step it stops itself, then raises."""
    b = MockBackend(torque_limit_nm=1.0, fault_at_step=3)
    b.start(np.zeros(3), np.zeros(3))
    b.step(np.array([5.0, -5.0, 0.5]))
    assert np.allclose(b.torques_nm[0], [1.0, -1.0, 0.5])
    b.step(np.zeros(3))
    with pytest.raises(SafetyStop):
        b.step(np.zeros(3))
    assert b.stop_reasons == ["mock fault"] and len(b.torques_nm) == 2
