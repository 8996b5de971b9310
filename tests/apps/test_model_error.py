"""Study Q1 helpers: the error split of the nominal model against independent facts."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from apps import _study_model_error as q1

from ama_pin.model.dynamics import FullDynamics, NominalDynamics
from ama_pin.model.robot import load_arm


def _models():
    arm = load_arm()
    return arm, FullDynamics(arm.with_payload(0.3, 1.15)), NominalDynamics.from_description(arm.description)


def test_terms_sum_to_rnea_minus_nominal():
    """The four terms add up to τ_RNEA − τ_nominal at random states (pin.rnea called directly)."""
    arm, full, nominal = _models()
    rng = np.random.default_rng(3)
    data = full.model.createData()
    for _ in range(20):
        q, dq, ddq = rng.uniform(-3, 3, 3), rng.uniform(-2, 2, 3), rng.uniform(-5, 5, 3)
        terms = q1.error_terms(full, nominal, q, dq, ddq)
        tau_rnea = pin.rnea(full.model, data, q, dq, ddq)
        total = sum(terms[t] for t in q1.TERMS)
        np.testing.assert_allclose(total, tau_rnea - nominal.inverse_dynamics(q, dq, ddq), atol=1e-10)
        np.testing.assert_allclose(terms["total"], total, atol=1e-10)


def test_coriolis_term_is_quadratic_in_velocity():
    """The Coriolis/centrifugal term scales with the square of the joint speed (C(q, λq̇)λq̇)."""
    _, full, nominal = _models()
    q, dq = np.array([0.1, 0.6, -0.4]), np.array([0.7, -0.5, 0.9])
    c1 = q1.error_terms(full, nominal, q, dq, np.zeros(3))["coriolis_centrifugal"]
    c3 = q1.error_terms(full, nominal, q, 3 * dq, np.zeros(3))["coriolis_centrifugal"]
    np.testing.assert_allclose(c3, 9 * c1, rtol=1e-9, atol=1e-12)


def test_gravity_error_at_rest_matches_potential_energy_gradient():
    """At rest τ_full = ∂V/∂q (finite differences of the potential energy), the error is
    ∂V/∂q − G0, and joint 1 (vertical axis) carries no error at all."""
    _, full, nominal = _models()
    grid = q1.grid_error(full, nominal, q1.MotionCondition("rest", (0, 0, 0), (0, 0, 0)), 7)
    assert np.max(np.abs(grid.terms["total"][:, :, 0])) < 1e-12
    i, j = 2, 5
    q = np.array([0.0, grid.theta2_rad[i], grid.theta3_rad[j]])
    h = 1e-6
    dv = [(full.potential_energy(q + h * e) - full.potential_energy(q - h * e)) / (2 * h)
          for e in np.eye(3)]
    np.testing.assert_allclose(grid.tau_full_nm[i, j], dv, atol=1e-6)
    np.testing.assert_allclose(grid.terms["total"][i, j], np.array(dv) - nominal.gravity(q), atol=1e-6)


def test_summary_picks_the_largest_term():
    """The dominant term of a joint is the one with the largest RMS; all-zero → 'none'."""
    terms = {t: np.zeros((4, 3)) for t in q1.TERMS}
    terms["inertia_coupling"][:, 1] = 2.0
    terms["gravity"][:, 1] = 1.0
    terms["total"] = sum(terms[t] for t in q1.TERMS)
    joints = q1.summarise(terms, np.ones((4, 3)))["joints"]
    assert joints[1]["dominant_term"] == "inertia_coupling"
    assert joints[0]["dominant_term"] == "none"
    assert abs(joints[1]["rms_error_nm"] - 3.0) < 1e-12
