"""Closed-form IK: four solutions, residuals, branch labels; the closed-form Jacobian vs Pinocchio."""

import numpy as np
import pytest

from ama_pin.model.kinematics import (BRANCHES, beta, branch_of, gamma, position_jacobian,
                                      position_jacobian_closed_form,
                                      position_jacobian_drift_closed_form, wrist_position,
                                      wrist_position_closed_form)
from ama_pin.planning.ik.analytic import analytic_ik, branch_signs


def _random_q(rng, n, geom, margin=0.05):
    q = rng.uniform(-np.pi, np.pi, (n, 3))
    ok = (np.abs(beta(geom, q)) > margin * geom.d4) & (np.abs(gamma(geom, q)) > margin * geom.a2)
    return q[ok]


def test_four_solutions_reach_target_with_their_labels(geom, rng):
    """Each of the four closed-form solutions reaches the target (≤ 1e-12 m) on its own branch."""
    q = _random_q(rng, 2000, geom)
    p = wrist_position_closed_form(geom, q)
    sol = analytic_ik(geom, p)
    assert sol.reachable.all()
    for j, b in enumerate(sol.branches):
        res = np.linalg.norm(wrist_position_closed_form(geom, sol.q_rad[:, j]) - p, axis=1)
        assert res.max() < 1e-12
        assert np.all(branch_of(geom, sol.q_rad[:, j]) == b)
    # the original configuration is one of them (mod 2π)
    labels = branch_of(geom, q)
    idx = np.array([sol.branches.index(lab) for lab in labels])
    diff = np.angle(np.exp(1j * (sol.q_rad[np.arange(len(q)), idx] - q)))
    assert np.abs(diff).max() < 1e-9


def test_closed_form_solutions_match_pinocchio_fk(arm, rng):
    """The closed-form solutions reach the target on the Pinocchio model too."""
    q = _random_q(rng, 50, arm.geometry)
    for qi in q:
        p = wrist_position(arm, qi)
        for qs in analytic_ik(arm.geometry, p).q_rad[0]:
            assert np.linalg.norm(wrist_position(arm, qs) - p) < 1e-12


def test_branch_signs_are_four_distinct_pairs(geom):
    """The probed sign table gives four distinct (sign β, sign γ) pairs."""
    signs = branch_signs(geom)
    assert sorted(signs) == sorted(BRANCHES) and len(set(signs.values())) == 4


def test_unreachable_targets_are_nan(geom):
    """Targets inside the shoulder cylinder or beyond the reach are flagged and give NaN."""
    sol = analytic_ik(geom, np.array([[0.0, 0.1, 0.0], [1.0, 0.5, 0.0], [0.4, 0.3, -0.2]]))
    assert sol.reachable.tolist() == [False, False, True]
    assert np.isnan(sol.q_rad[:2]).all() and np.isfinite(sol.q_rad[2]).all()


def test_closed_form_jacobian_matches_pinocchio(arm, rng):
    """The vectorised closed-form Jacobian equals Pinocchio's, and J̇q̇ its finite difference."""
    q = rng.uniform(-np.pi, np.pi, (20, 3))
    jac = position_jacobian_closed_form(arm.geometry, q)
    for qi, ji in zip(q, jac):
        np.testing.assert_allclose(ji, position_jacobian(arm, qi), atol=1e-13)
    dq, h = rng.normal(size=(20, 3)), 1e-5
    p = lambda x: wrist_position_closed_form(arm.geometry, x)  # noqa: E731
    acc = (p(q + h * dq) - 2 * p(q) + p(q - h * dq)) / h**2      # = J̇ q̇ when q̈ = 0
    np.testing.assert_allclose(position_jacobian_drift_closed_form(arm.geometry, q, dq), acc,
                               atol=1e-4)
