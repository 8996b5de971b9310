"""Dynamics against independent facts: symmetry and definiteness of M, skew-symmetry of Ṁ − 2C
(finite differences), the equation of motion, energy conservation of passive motion, G = ∇V, the
payload as a point mass (Jacobian transpose), and the paper's nominal model (Eq. 8)."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from ama_pin.core.errors import ConfigError
from ama_pin.model import kinematics as kin
from ama_pin.model.description import load_arm_description
from ama_pin.model.dynamics import (Dynamics, FullDynamics, NominalDynamics, NominalParameters,
                                    VerticalNominalDynamics)
from ama_pin.model.robot import load_arm, lock_joints

G = 9.81


@pytest.fixture(scope="module")
def arm():
    return load_arm()


@pytest.fixture(scope="module")
def full(arm):
    return FullDynamics(arm.model)


@pytest.fixture(scope="module")
def states():
    rng = np.random.default_rng(7)
    return [(rng.uniform(-math.pi, math.pi, 3), rng.uniform(-3, 3, 3), rng.uniform(-10, 10, 3))
            for _ in range(30)]


def _inertia_snapshot(model: pin.Model):
    return [(model.inertias[i].mass, model.inertias[i].lever.copy(), model.inertias[i].inertia.copy())
            for i in range(model.njoints)]


def _same_inertias(a, b) -> bool:
    return len(a) == len(b) and all(ma == mb and np.array_equal(la, lb) and np.array_equal(ia, ib)
                                    for (ma, la, ia), (mb, lb, ib) in zip(a, b))


def test_both_models_satisfy_the_protocol(arm, full):
    """FullDynamics and NominalDynamics are Dynamics."""
    assert isinstance(full, Dynamics)
    assert isinstance(NominalDynamics.from_description(arm.description), Dynamics)


def test_mass_matrix_is_symmetric_positive_definite(full, states):
    """M(q) = M(q)ᵀ with all eigenvalues > 0 at random q."""
    for q, _, _ in states:
        m = full.mass_matrix(q)
        assert np.array_equal(m, m.T)
        assert np.linalg.eigvalsh(m).min() > 1e-4


def test_mass_matrix_equals_twice_kinetic_energy_form(full, states):
    """q̇ᵀ M q̇ / 2 = Pinocchio's kinetic energy (computed from the link velocities)."""
    for q, dq, _ in states:
        assert math.isclose(0.5 * dq @ full.mass_matrix(q) @ dq, full.kinetic_energy(q, dq),
                            rel_tol=1e-12)


def test_mdot_minus_2c_is_skew_symmetric(full, states):
    """Ṁ − 2C is skew-symmetric, Ṁ by central differences of M along q̇ (h = 1e-6) to 1e-8."""
    h = 1e-6
    for q, dq, _ in states:
        mdot = (full.mass_matrix(q + h * dq) - full.mass_matrix(q - h * dq)) / (2 * h)
        n = mdot - 2 * full.coriolis_matrix(q, dq)
        assert np.abs(n + n.T).max() < 1e-8


def test_rnea_equals_m_ddq_plus_c_dq_plus_g(full, states):
    """RNEA(q, q̇, q̈) = M q̈ + C q̇ + G and nonLinearEffects = C q̇ + G, to 1e-12 N·m."""
    for q, dq, ddq in states:
        c, g, m = full.coriolis_matrix(q, dq), full.gravity(q), full.mass_matrix(q)
        assert np.allclose(full.inverse_dynamics(q, dq, ddq), m @ ddq + c @ dq + g, rtol=0, atol=1e-12)
        assert np.allclose(full.nonlinear_effects(q, dq), c @ dq + g, rtol=0, atol=1e-12)


def test_forward_dynamics_inverts_inverse_dynamics(full, states):
    """ABA(q, q̇, RNEA(q, q̇, q̈)) = q̈."""
    for q, dq, ddq in states:
        assert np.allclose(full.forward_dynamics(q, dq, full.inverse_dynamics(q, dq, ddq)), ddq,
                           rtol=0, atol=1e-9)


def test_gravity_is_the_gradient_of_potential_energy(full, states):
    """G(q) = ∂V/∂q by central differences of Pinocchio's potential energy (h = 1e-6) to 1e-8."""
    h = 1e-6
    for q, _, _ in states:
        grad = [(full.potential_energy(q + h * e) - full.potential_energy(q - h * e)) / (2 * h)
                for e in np.eye(3)]
        assert np.allclose(full.gravity(q), grad, rtol=0, atol=1e-8)


def _rk4_energy_drift(dyn: FullDynamics, q, dq, dt_s: float, duration_s: float) -> float:
    """max |E(t) − E(0)| / max T(t) of passive motion (τ = 0) integrated by classical RK4."""
    tau = np.zeros(3)

    def energy(q, dq):
        return dyn.kinetic_energy(q, dq) + dyn.potential_energy(q)

    e0, worst, t_max = energy(q, dq), 0.0, dyn.kinetic_energy(q, dq)
    for _ in range(int(round(duration_s / dt_s))):
        a1 = dyn.forward_dynamics(q, dq, tau)
        v2 = dq + 0.5 * dt_s * a1
        a2 = dyn.forward_dynamics(q + 0.5 * dt_s * dq, v2, tau)
        v3 = dq + 0.5 * dt_s * a2
        a3 = dyn.forward_dynamics(q + 0.5 * dt_s * v2, v3, tau)
        v4 = dq + dt_s * a3
        a4 = dyn.forward_dynamics(q + dt_s * v3, v4, tau)
        q = q + dt_s / 6 * (dq + 2 * v2 + 2 * v3 + v4)
        dq = dq + dt_s / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
        worst = max(worst, abs(energy(q, dq) - e0))
        t_max = max(t_max, dyn.kinetic_energy(q, dq))
    return worst / t_max


@pytest.mark.parametrize("payload_kg, dt_s", [(0.0, 5e-4), (0.3, 2.5e-4)])
def test_passive_motion_conserves_energy(arm, payload_kg, dt_s):
    """τ = 0, no friction, RK4 (0.5 ms; 0.25 ms with a 0.3 kg payload) for 5 s: energy drift < 1e-6
    relative to the largest kinetic energy of the motion."""
    dyn = FullDynamics(arm.with_payload(payload_kg))
    drift = _rk4_energy_drift(dyn, np.array([0.3, -0.8, 1.2]), np.array([1.5, -2.0, 2.5]), dt_s, 5.0)
    assert drift < 1e-6


def test_with_payload_adds_a_point_mass_at_the_wrist(arm, states):
    """G_payload − G = Jᵀ·(0, 0, m g)·… i.e. m g ∂p_z/∂q, and total mass = 1.15·m + 0.3."""
    base, loaded = FullDynamics(arm.model), FullDynamics(arm.with_payload(0.3, 1.15))
    scaled = FullDynamics(arm.with_payload(0.0, 1.15))
    mass = sum(arm.model.inertias[i].mass for i in range(1, arm.model.njoints))
    total = sum(loaded.model.inertias[i].mass for i in range(1, loaded.model.njoints))
    assert math.isclose(total, 1.15 * mass + 0.3, rel_tol=1e-12)
    for q, _, _ in states:
        jac = kin.position_jacobian(arm, q)
        assert np.allclose(loaded.gravity(q) - scaled.gravity(q), 0.3 * G * jac[2], atol=1e-12)
        assert np.allclose(scaled.gravity(q), 1.15 * base.gravity(q), atol=1e-12)


def test_with_payload_does_not_mutate_the_arm_model(arm):
    """with_payload returns a new model; arm.model's inertias are unchanged."""
    before = _inertia_snapshot(arm.model)
    new = arm.with_payload(0.3, 1.15)
    assert new is not arm.model
    assert _same_inertias(before, _inertia_snapshot(arm.model))
    assert not _same_inertias(before, _inertia_snapshot(new))


@pytest.mark.parametrize("payload, scale", [(-0.1, 1.0), (float("nan"), 1.0), (0.1, 0.0)])
def test_with_payload_rejects_non_physical_arguments(arm, payload, scale):
    """Negative / non-finite payload or a mass scale ≤ 0 → ConfigError."""
    with pytest.raises(ConfigError):
        arm.with_payload(payload, scale)


def test_locking_joints_does_not_mutate_the_callers_model(arm):
    """lock_joints leaves the 6-DOF model it is given unchanged and locks at (0, π/4, 0)."""
    full = pin.Model(arm.model_full)
    before = (_inertia_snapshot(full), [p.homogeneous.copy() for p in full.jointPlacements], full.nq)
    reduced = lock_joints(full, 3, (0.0, math.pi / 4, 0.0))
    after = (_inertia_snapshot(full), [p.homogeneous.copy() for p in full.jointPlacements], full.nq)
    assert before[2] == after[2] == 6 and reduced.nq == 3
    assert _same_inertias(before[0], after[0])
    assert all(np.array_equal(a, b) for a, b in zip(before[1], after[1]))
    # the reduced model's gravity = the full model's at the locked angles (first three joints)
    q = np.array([0.2, -0.4, 0.9])
    q_full = np.concatenate([q, (0.0, math.pi / 4, 0.0)])
    g_full = pin.computeGeneralizedGravity(full, full.createData(), q_full)[:3]
    assert np.allclose(FullDynamics(reduced).gravity(q), g_full, atol=1e-12)


def test_full_dynamics_does_not_recreate_data(full):
    """Every call reuses one pin.Data (the MPC calls these every 10 ms)."""
    data = full.data
    q, dq = np.array([0.1, 0.2, 0.3]), np.array([0.3, 0.2, 0.1])
    full.mass_matrix(q), full.nonlinear_effects(q, dq), full.gravity(q)
    full.coriolis_matrix(q, dq), full.forward_dynamics(q, dq, dq), full.inverse_dynamics(q, dq, dq)
    assert full.data is data


def test_results_are_copies_not_views_of_data(full):
    """A returned M is not overwritten by the next call."""
    m1 = full.mass_matrix(np.array([0.1, 0.2, 0.3]))
    keep = m1.copy()
    full.mass_matrix(np.array([1.0, -1.0, 2.0]))
    assert np.array_equal(m1, keep)


# -- the paper's nominal model (Eq. 8) --------------------------------------------------------------


def test_nominal_parameters_are_derived_from_the_description():
    """m = (0.30, 0.50, 0.40) kg (motor 2 | tube + motor 3 | forearm + wrist), r_i = COM distance
    from axis i computed here by hand, a = (0, r2, r3)."""
    p = NominalParameters.from_description(load_arm_description())
    assert np.allclose(p.mass_kg, (0.30, 0.50, 0.40), rtol=1e-12)
    r2 = (0.20 * 0.2159 + 0.30 * 0.4318) / 0.50  # along x2 (z component 0.09 m is along axis 2)
    r3 = math.hypot(0.0203, (0.15 * 0.2159 + 0.25 * 0.4318) / 0.40)
    assert np.allclose(p.radius_m, (0.0, r2, r3), rtol=1e-12, atol=1e-15)
    assert np.allclose(p.lever_m, (0.0, r2, r3), rtol=1e-12, atol=1e-15)
    assert p.gravity_m_s2 == G


def test_nominal_model_is_diagonal_constant_without_coupling(arm, states):
    """M0 constant diagonal (Σ_{j≥i} m_j r_j²), C0 = 0, G0_i = −m_i g a_i sin q_i."""
    nominal = NominalDynamics.from_description(arm.description)
    p = nominal.params
    mr2 = np.array(p.mass_kg) * np.array(p.radius_m) ** 2
    expected_m = np.diag([mr2.sum(), mr2[1:].sum(), mr2[2]])
    for q, dq, ddq in states:
        assert np.allclose(nominal.mass_matrix(q), expected_m, rtol=1e-14)
        assert not np.any(nominal.coriolis_matrix(q, dq))
        g0 = -np.array(p.mass_kg) * G * np.array(p.lever_m) * np.sin(q)
        assert np.allclose(nominal.gravity(q), g0, rtol=1e-14)
        assert np.allclose(nominal.nonlinear_effects(q, dq), g0, rtol=1e-14)
        assert np.allclose(nominal.inverse_dynamics(q, dq, ddq), expected_m @ ddq + g0)
        assert np.allclose(nominal.forward_dynamics(q, dq, expected_m @ ddq + g0), ddq)


def test_nominal_mass_matrix_is_not_shared_state(arm):
    """Changing a returned M0 does not change the model."""
    nominal = NominalDynamics.from_description(arm.description)
    m = nominal.mass_matrix(np.zeros(3))
    m[0, 0] = 99.0
    assert nominal.mass_matrix(np.zeros(3))[0, 0] != 99.0


def test_vertical_nominal_model_is_each_lump_as_a_pendulum_from_the_vertical(arm):
    """The paper's angle convention: G0_3 equals Pinocchio's joint-3 gravity (lump 3 is all that
    joint 3 carries) and G0_2 the gravity of lump 2 alone (−∂/∂q2 of m2 g z_com2, the COM height
    from Pinocchio's placement of link 2), at random q; M0 as the literal model's."""
    vert = VerticalNominalDynamics.from_description(arm.description)
    full = FullDynamics(arm.model)
    model, data = arm.model, arm.model.createData()
    m2 = model.inertias[2].mass
    lever = model.inertias[2].lever

    def potential_2(q):
        pin.forwardKinematics(model, data, q)
        return m2 * arm.description.gravity_m_s2 * (data.oMi[2].act(lever))[2]

    rng = np.random.default_rng(10)
    for _ in range(5):
        q = rng.uniform(-math.pi, math.pi, 3)
        assert vert.gravity(q)[2] == pytest.approx(full.gravity(q)[2], abs=1e-9)
        h = 1e-6
        dv = (potential_2(q + [0, h, 0]) - potential_2(q - [0, h, 0])) / (2 * h)
        assert vert.gravity(q)[1] == pytest.approx(dv, abs=1e-6)
        assert vert.gravity(q)[0] == 0.0
        np.testing.assert_allclose(vert.mass_matrix(q),
                                   NominalDynamics.from_description(arm.description).mass_matrix(q))
    assert isinstance(vert, Dynamics)
