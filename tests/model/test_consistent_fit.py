"""The consistent fit: the pseudo-inertia against closed forms, any log-Cholesky θ consistent,
an arm outside the description's family recovered, the prior holding what the data do not see,
the unexcited base parameter named."""

from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

from ama_pin.model.consistent_fit import (fit_consistent, log_cholesky_parameters,
                                          parameters_of_log_cholesky, pseudo_inertia)
from ama_pin.model.identification import (Regressor, base_parameters, friction_columns,
                                          inertial_parameters, physically_consistent,
                                          unexcited_parameters, weighted_least_squares)
from ama_pin.model.robot import build_arm, load_arm


@pytest.fixture(scope="module")
def arm():
    return load_arm()


def outside_family(arm, motor2_kg=0.30):
    """The description's arm with a heavier forearm tube (0.15 → 0.25 kg), a heavier elbow
    motor (0.30 → 0.40 kg) whose centre of mass sits 3 cm off its axis, and 0.3 kg more at the
    tool: not one scale on every body plus a wrist payload (and the shoulder motor of
    ``motor2_kg``)."""
    def heavier(b, mass_kg, **more):  # the same shape: the inertia scales with the mass
        return replace(b, mass_kg=mass_kg, inertia_kg_m2=b.inertia_kg_m2 * mass_kg / b.mass_kg,
                       **more)

    def change(b):
        if b.name == "motor2":
            return heavier(b, motor2_kg)
        if b.name == "motor3":
            return heavier(b, 0.40, com_m=(b.com_m[0] + 0.03, b.com_m[1], b.com_m[2]))
        if b.name == "forearm_tube":
            return heavier(b, 0.25)
        if b.name == "tool":
            return heavier(b, b.mass_kg + 0.3)
        return b
    d = arm.description
    return build_arm(replace(d, bodies=tuple(change(b) for b in d.bodies)))


def multisine(rng, t, q0, amplitude_rad=0.15, joints=(0, 1, 2)):
    """q(t) = q0 + Σ_h a sin(2π 0.1 h t + φ), h = 1…5, on ``joints``, with exact q̇, q̈."""
    w = 2 * np.pi * 0.1 * np.arange(1, 6)
    a = rng.uniform(-amplitude_rad, amplitude_rad, (3, 5))
    a[[j for j in range(3) if j not in joints]] = 0.0
    ph = rng.uniform(0, 2 * np.pi, (3, 5))
    arg = w[None, None, :] * t[:, None, None] + ph[None]
    q = q0 + np.einsum("jh,tjh->tj", a, np.sin(arg))
    dq = np.einsum("jh,tjh->tj", a * w, np.cos(arg))
    ddq = -np.einsum("jh,tjh->tj", a * w ** 2, np.sin(arg))
    return q, dq, ddq


def symmetric(m):
    return np.triu(m) + np.triu(m, 1).T


def with_parameters(model, pi):
    out = pin.Model(model)
    for j in range(1, out.njoints):
        out.inertias[j] = pin.Inertia.FromDynamicParameters(pi[10 * (j - 1):10 * j])
    return out


def test_pseudo_inertia_of_point_masses_is_the_second_moment():
    """J of point masses m_k at c_k is Σ m_k [c_k; 1][c_k; 1]ᵀ (the definition ∫ [r;1][r;1]ᵀ dm),
    built from Pinocchio's own inertias of the masses."""
    rng = np.random.default_rng(1)
    masses, points = rng.uniform(0.1, 1.0, 4), rng.standard_normal((4, 3))
    total = pin.Inertia.Zero()
    expected = np.zeros((4, 4))
    for m, c in zip(masses, points):
        total += pin.Inertia(m, c, np.zeros((3, 3)))
        v = np.append(c, 1.0)
        expected += m * np.outer(v, v)
    np.testing.assert_allclose(pseudo_inertia(total.toDynamicParameters()), expected, atol=1e-12)


def test_any_log_cholesky_parameters_give_a_consistent_body():
    """2,000 random θ (wide: log-scales ±3): every body has a positive mass, a positive-definite
    inertia about its COM with the triangle inequality; θ → π → θ is the identity."""
    rng = np.random.default_rng(2)
    theta = rng.uniform(-3, 3, (2000, 10))
    for t in theta:
        pi = parameters_of_log_cholesky(t)
        assert physically_consistent(pi, tol=0.0) == []
        assert np.linalg.eigvalsh(pseudo_inertia(pi))[0] > 0
    np.testing.assert_allclose(log_cholesky_parameters(parameters_of_log_cholesky(theta[0])),
                               theta[0], atol=1e-9)


def test_arm_outside_the_family_recovered_from_noisy_torques(arm):
    """20 s of a multisine at 100 Hz on the arm outside the family (torques from Pinocchio's
    rnea of that arm, friction, 0.01 N·m white noise), the description as the prior: every
    fitted body consistent, the friction within 10 %, and on the visited configurations G(q)
    within 3 % and M(q) within 10 % (norms) of Pinocchio's of the true arm, where the
    description is off by more than 30 %."""
    rng = np.random.default_rng(3)
    true = outside_family(arm).model
    t = np.arange(0.0, 20.0, 0.01)
    q, dq, ddq = multisine(rng, t, np.array([0.0, -0.6, 1.0]))
    data = true.createData()
    b, c = np.array([0.05, 0.04, 0.03]), np.array([0.1, 0.12, 0.08])
    tau = np.array([pin.rnea(true, data, q[k], dq[k], ddq[k]) for k in range(len(t))])
    tau += b * dq + c * np.tanh(dq / 0.01) + 0.01 * rng.standard_normal(tau.shape)
    y = Regressor(arm.model).stacked(q, dq, ddq)
    fit = fit_consistent(y, friction_columns(dq, 0.01), tau.reshape(-1),
                         inertial_parameters(arm.model))
    assert physically_consistent(fit.pi) == []
    assert all(np.linalg.eigvalsh(pseudo_inertia(p))[0] > 0 for p in fit.pi.reshape(3, 10))
    np.testing.assert_allclose(fit.viscous_nm_s_rad, b, rtol=0.1)
    np.testing.assert_allclose(fit.coulomb_nm, c, rtol=0.1)
    fitted = with_parameters(arm.model, fit.pi)
    fd, dd = fitted.createData(), arm.model.createData()
    worst = {"g": 0.0, "m": 0.0, "g_desc": 0.0, "m_desc": 0.0}
    for qk in q[::20]:
        g_true = pin.computeGeneralizedGravity(true, data, qk)
        m_true = symmetric(pin.crba(true, data, qk))
        worst["g"] = max(worst["g"], np.linalg.norm(
            pin.computeGeneralizedGravity(fitted, fd, qk) - g_true) / np.linalg.norm(g_true))
        worst["m"] = max(worst["m"], np.linalg.norm(
            symmetric(pin.crba(fitted, fd, qk)) - m_true) / np.linalg.norm(m_true))
        worst["g_desc"] = max(worst["g_desc"], np.linalg.norm(
            pin.computeGeneralizedGravity(arm.model, dd, qk) - g_true) / np.linalg.norm(g_true))
        worst["m_desc"] = max(worst["m_desc"], np.linalg.norm(
            symmetric(pin.crba(arm.model, dd, qk)) - m_true) / np.linalg.norm(m_true))
    assert worst["g_desc"] > 0.3 and worst["m_desc"] > 0.3, worst
    assert worst["g"] < 0.03 and worst["m"] < 0.10, worst


def test_the_prior_holds_what_the_excitation_does_not_see_and_it_is_reported(arm):
    """Joint 1 held still, on a true arm whose shoulder motor is 50 % heavier: the two base
    parameters that lump Izz1 (the terms of M11, which only q̈1 and q̇1 multiply) are named as
    unexcited by the prior-free fit's standard deviation; the consistent fit leaves Izz1 itself
    at the prior's value (within 1 %; the truth is 50 % off), while the lumps, whose other
    parameters the data of joints 2 and 3 do see, move at least half-way to the truth. With
    joint 1 moving, neither is named."""
    rng = np.random.default_rng(4)
    true = outside_family(arm, motor2_kg=0.45).model
    t = np.arange(0.0, 20.0, 0.01)
    basis = base_parameters(arm.model)
    pi_prior, pi_true = inertial_parameters(arm.model), inertial_parameters(true)
    izz1 = basis.names.index("Izz1")
    assert pi_true[izz1] == pytest.approx(1.5 * pi_prior[izz1], rel=1e-9)
    lumps = [i for i, e in enumerate(basis.expressions()) if "Izz1" in e]
    assert len(lumps) == 2
    named = {}
    for joints in ((1, 2), (0, 1, 2)):
        q, dq, ddq = multisine(rng, t, np.array([0.0, -0.6, 1.0]), joints=joints)
        data = true.createData()
        tau = np.array([pin.rnea(true, data, q[k], dq[k], ddq[k]) for k in range(len(t))])
        tau += 0.01 * rng.standard_normal(tau.shape)
        y = Regressor(arm.model).stacked(q, dq, ddq)
        base_fit = weighted_least_squares(y[:, basis.independent], tau.reshape(-1))
        named[joints] = {u["expression"]
                         for u in unexcited_parameters(basis, base_fit.std, pi_prior)}
        if joints == (1, 2):
            fit = fit_consistent(y, None, tau.reshape(-1), pi_prior)
            assert fit.pi[izz1] == pytest.approx(pi_prior[izz1], rel=0.01)
            prior, fitted = basis.of(pi_prior)[lumps], basis.of(fit.pi)[lumps]
            truth = basis.of(pi_true)[lumps]
            assert np.all(np.abs(fitted - truth) < 0.5 * np.abs(prior - truth)), (fitted, truth)
    expressions = basis.expressions()
    assert {expressions[i] for i in lumps} <= named[(1, 2)]
    assert not {expressions[i] for i in lumps} & named[(0, 1, 2)]


def test_prior_weight_must_be_positive(arm):
    """ρ ≤ 0 is refused, naming the setting."""
    y = Regressor(arm.model).stacked(np.zeros((3, 3)), np.zeros((3, 3)), np.zeros((3, 3)))
    with pytest.raises(ValueError, match="prior_relative_std"):
        fit_consistent(y, None, np.zeros(9), inertial_parameters(arm.model), 0.0)
