"""The prediction model and its condensed form against independent computations."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from scipy.linalg import expm

from ama_pin.control.linear_model import discretise, linearise, prediction_model
from ama_pin.control.mpc_problem import MPCProblem
from ama_pin.control.settings import LimitSettings, MPCSettings


class LinearArm:
    """A linear 'arm' M q̈ + D q̇ + K q + g = τ (Dynamics protocol), for exactness checks."""

    name = "linear"

    def __init__(self, rng):
        a = rng.standard_normal((3, 3))
        self.m = a @ a.T * 0.05 + 0.1 * np.eye(3)
        self.k = np.diag([2.0, -3.0, 1.0])
        self.d = np.diag([0.1, 0.2, 0.05])
        self.g = np.array([0.1, -0.4, 0.3])

    def mass_matrix(self, q):
        return self.m

    def nonlinear_effects(self, q, dq):
        return self.d @ dq + self.k @ q + self.g

    def gravity(self, q):
        return self.k @ q + self.g

    def coriolis_matrix(self, q, dq):
        return np.zeros((3, 3))

    def forward_dynamics(self, q, dq, tau):
        return np.linalg.solve(self.m, tau - self.nonlinear_effects(q, dq))

    def inverse_dynamics(self, q, dq, ddq):
        return self.m @ ddq + self.nonlinear_effects(q, dq)


def exact_step(arm: LinearArm, x, u, dt):
    """One zero-order-hold step of the linear arm by the matrix exponential of [[A, b], [0, 0]]."""
    minv = np.linalg.inv(arm.m)
    a = np.block([[np.zeros((3, 3)), np.eye(3)], [-minv @ arm.k, -minv @ arm.d]])
    b = np.concatenate([np.zeros(3), minv @ (u - arm.g)])
    big = np.zeros((7, 7))
    big[:6, :6], big[:6, 6] = a, b
    return (expm(big * dt) @ np.concatenate([x, [1.0]]))[:6]


def test_discretisation_matches_matrix_exponential(full_dyn, kit):
    """A_d and B_d of the power series equal scipy's expm of the augmented continuous system."""
    q, dq, tau = kit.Q0, np.array([0.3, -0.2, 0.5]), np.array([0.2, 3.0, 1.0])
    lin = linearise(full_dyn, q, dq, tau)
    model = discretise(lin, np.concatenate([q, dq]), tau, 0.01)
    ac = np.block([[np.zeros((3, 3)), np.eye(3)], [lin.ddq_dq, lin.ddq_dv]])
    big = np.zeros((9, 9))
    big[:6, :6], big[:6, 6:] = ac, np.vstack([np.zeros((3, 3)), lin.minv])
    e = expm(big * 0.01)
    np.testing.assert_allclose(model.ad, e[:6, :6], atol=1e-12)
    np.testing.assert_allclose(model.bd, e[:6, 6:], atol=1e-12)


def test_pinocchio_linearisation_matches_finite_differences(full_dyn, kit):
    """∂q̈/∂q, ∂q̈/∂q̇ and M⁻¹ from the ABA derivatives equal central differences of ABA."""
    q, dq, tau = kit.Q0, np.array([0.3, -0.2, 0.5]), np.array([0.2, 3.0, 1.0])
    lin = linearise(full_dyn, q, dq, tau)
    eps, data = 1e-6, full_dyn.model.createData()

    def fd(qq, vv):
        return pin.aba(full_dyn.model, data, qq, vv, tau)

    for j in range(3):
        e = np.eye(3)[j] * eps
        d_q = (fd(q + e, dq) - fd(q - e, dq)) / (2 * eps)
        d_v = (fd(q, dq + e) - fd(q, dq - e)) / (2 * eps)
        np.testing.assert_allclose(lin.ddq_dq[:, j], d_q, atol=1e-6)
        np.testing.assert_allclose(lin.ddq_dv[:, j], d_v, atol=1e-6)
    np.testing.assert_allclose(lin.minv, np.linalg.inv(full_dyn.mass_matrix(q)), atol=1e-9)


def test_nominal_linearisation_matches_finite_differences(nominal_dyn, kit):
    """The closed-form Jacobians of the nominal model equal finite differences of its forward dynamics."""
    q, dq, tau = kit.Q0, np.array([0.3, -0.2, 0.5]), np.array([0.2, 3.0, 1.0])
    lin = linearise(nominal_dyn, q, dq, tau)
    eps = 1e-6
    for j in range(3):
        e = np.eye(3)[j] * eps
        fd = nominal_dyn.forward_dynamics
        d_q = (fd(q + e, dq, tau) - fd(q - e, dq, tau)) / (2 * eps)
        np.testing.assert_allclose(lin.ddq_dq[:, j], d_q, atol=1e-6)


def test_incremental_model_is_exact_for_a_linear_plant():
    """With u(k) = u(k−1) + Δu(k) and u(k−1) in the model, the prediction of a linear plant is exact."""
    rng = np.random.default_rng(1)
    arm = LinearArm(rng)
    settings = MPCSettings(prediction_steps=12, move_blocks=(3, 3, 2, 4))
    problem = MPCProblem(settings, LimitSettings())
    x0 = rng.standard_normal(6) * 0.1
    u_prev = rng.standard_normal(3)
    model = prediction_model(arm, x0[:3], x0[3:], u_prev, np.zeros(3), settings.dt_s)
    pred = problem.condense(model)
    v = rng.uniform(-1, 1, problem.n_var)
    predicted = (x0 + pred.free).ravel() + pred.gamma @ v
    # step the true plant with the blocked moves
    moves = np.repeat(v.reshape(-1, 3), settings.move_blocks, axis=0) * 0.05
    x, u, stepped, torques = x0.copy(), u_prev.copy(), [], []
    for k in range(settings.prediction_steps):
        if k < len(moves):
            u = u + moves[k]
        torques.append(u.copy())
        x = exact_step(arm, x, u, settings.dt_s)
        stepped.append(x)
    np.testing.assert_allclose(predicted, np.concatenate(stepped), atol=1e-10)
    # the torque rows of the constraint matrix are the torques applied at every step
    np.testing.assert_allclose(u_prev + (problem.move_sum @ v).reshape(-1, 3), torques, atol=1e-12)


def test_condensed_prediction_equals_stepping_the_augmented_model(full_dyn, kit):
    """Γ v + free equals stepping z = [x; u(k−1)] with [[A_d, B_d], [0, I]] under the blocked moves."""
    rng = np.random.default_rng(2)
    settings = MPCSettings()
    problem = MPCProblem(settings, LimitSettings())
    q, dq = kit.Q0, np.array([0.2, 0.1, -0.3])
    u_prev = full_dyn.gravity(q) + 0.3
    m = prediction_model(full_dyn, q, dq, u_prev, np.array([0.1, -0.2, 0.05]), settings.dt_s)
    pred = problem.condense(m)
    v = rng.uniform(-1, 1, problem.n_var)
    a_aug = np.block([[m.ad, m.bd], [np.zeros((3, 6)), np.eye(3)]])
    b_aug = np.vstack([m.bd, np.eye(3)])
    c_aug = np.concatenate([m.drift, np.zeros(3)])
    moves = np.repeat(v.reshape(-1, 3), settings.move_blocks, axis=0) * 0.05
    z, out = np.zeros(9), []
    for k in range(settings.prediction_steps):
        du = moves[k] if k < len(moves) else np.zeros(3)
        z = a_aug @ z + b_aug @ du + c_aug
        out.append(m.x0 + z[:6])
    np.testing.assert_allclose((m.x0 + pred.free).ravel() + pred.gamma @ v, np.concatenate(out),
                               atol=1e-12)
