"""The Newton refiner: its closed-form step, convergence, the branch guard, damping, one target."""

import numpy as np
import pytest

from ama_pin.core.errors import ConfigError
from ama_pin.model.kinematics import (beta, branch_of, gamma, joint_trig,
                                      position_jacobian_closed_form, wrist_position,
                                      wrist_position_closed_form)
from ama_pin.planning.ik.refine import RefineSettings, _step, refine_closed_form


def _random_q(rng, n, geom, margin=0.05):
    q = rng.uniform(-np.pi, np.pi, (n, 3))
    ok = (np.abs(beta(geom, q)) > margin * geom.d4) & (np.abs(gamma(geom, q)) > margin * geom.a2)
    return q[ok]


def _perturbed(rng, geom, n=500, scale=0.02):
    """(true q, its wrist targets, guesses on the same branch)."""
    q = _random_q(rng, n, geom, margin=0.2)
    q0 = q + rng.normal(scale=scale, size=q.shape)
    keep = branch_of(geom, q0) == branch_of(geom, q)
    return q[keep], wrist_position_closed_form(geom, q[keep]), q0[keep]


@pytest.mark.parametrize("damping", [0.0, 1e-2])
def test_closed_form_step_equals_generic_solve(geom, rng, damping):
    """The rotated closed-form step equals J⁻¹ e, and with damping (JᵀJ + λ² tr(JᵀJ)/3 I)⁻¹ Jᵀ e,
    with J the model layer's Jacobian, solved by numpy."""
    q = rng.uniform(-np.pi, np.pi, (500, 3))
    target = wrist_position_closed_form(geom, q + rng.normal(scale=1e-2, size=q.shape))
    err, jac = target - wrist_position_closed_form(geom, q), position_jacobian_closed_form(geom, q)
    if damping == 0.0:
        expected = np.linalg.solve(jac, err[..., None])[..., 0]
    else:
        jtj = np.swapaxes(jac, -1, -2) @ jac
        lam = damping * np.trace(jtj, axis1=-2, axis2=-1)[:, None, None] / 3.0 * np.eye(3)
        expected = np.linalg.solve(jtj + lam, (np.swapaxes(jac, -1, -2) @ err[..., None]))[..., 0]
    got = _step(geom, target.T, joint_trig(q), damping).T
    ok = np.abs(np.linalg.det(jac)) > 1e-3
    np.testing.assert_allclose(got[ok], expected[ok], atol=1e-9)


def test_refinement_reaches_target_and_keeps_branch(arm, rng):
    """From guesses 0.02 rad off, the residual is ≤ 1e-12 m on the closed-form FK and on
    Pinocchio's, and the branch is the guess's."""
    geom = arm.geometry
    q, p, q0 = _perturbed(rng, geom)
    qr, res = refine_closed_form(geom, q0, p)
    assert res.max() < 1e-12
    assert np.abs(wrist_position_closed_form(geom, qr) - p).max() < 1e-12
    assert np.all(branch_of(geom, qr) == branch_of(geom, q))
    for qi, pi in zip(qr[:20], p[:20]):
        assert np.linalg.norm(wrist_position(arm, qi) - pi) < 1e-12


def test_refinement_never_leaves_the_branch_of_the_guess(geom, rng):
    """Towards targets far from the guesses every guarded result keeps the guess's branch label;
    the same Newton without the guard leaves it for some."""
    q0 = _random_q(rng, 2000, geom)
    p = wrist_position_closed_form(geom, rng.permutation(q0))
    guarded, _ = refine_closed_form(geom, q0, p)
    free, _ = refine_closed_form(geom, q0, p, RefineSettings(keep_branch=False))
    assert np.all(branch_of(geom, guarded) == branch_of(geom, q0))
    assert np.mean(branch_of(geom, free) != branch_of(geom, q0)) > 0.05


def test_damped_refinement_converges_to_the_same_solution(geom, rng):
    """With Levenberg damping the refinement still reaches ≤ 1e-12 m, at the undamped solution."""
    _q, p, q0 = _perturbed(rng, geom)
    q_plain, _ = refine_closed_form(geom, q0, p)
    q_damped, res = refine_closed_form(geom, q0, p, RefineSettings(max_iterations=20, damping=1e-3))
    assert res.max() < 1e-12
    np.testing.assert_allclose(q_damped, q_plain, atol=1e-9)


def test_carried_trigonometry_stays_that_of_the_angles(geom, rng):
    """After unchecked steps only, the reported residual (from the sin/cos carried by angle
    addition) equals the FK residual of the returned angles within 1e-14 m."""
    _q, p, q0 = _perturbed(rng, geom, n=2000, scale=3e-4)
    settings = RefineSettings(max_iterations=2, unchecked_iterations=2, keep_branch=False)
    for guess in (q0, q0 + rng.normal(scale=1e-2, size=q0.shape)):  # small and large steps
        q, res = refine_closed_form(geom, guess, p, settings)
        fk_res = np.linalg.norm(wrist_position_closed_form(geom, q) - p, axis=1)
        np.testing.assert_allclose(res, fk_res, rtol=0, atol=1e-14)


def test_one_target_is_the_batch_of_one(geom, rng):
    """A single (3,) guess and target give row i of the batch, bit for bit, as (1, 3) and (1,)."""
    _q, p, q0 = _perturbed(rng, geom, n=50)
    q_all, res_all = refine_closed_form(geom, q0, p)
    for i in (0, len(p) // 2, len(p) - 1):
        qi, ri = refine_closed_form(geom, q0[i], p[i])
        assert qi.shape == (1, 3) and ri.shape == (1,)
        assert np.array_equal(qi[0], q_all[i]) and ri[0] == res_all[i]


def test_more_unchecked_than_total_iterations_is_rejected():
    """unchecked_iterations above max_iterations is a ConfigError naming the field."""
    with pytest.raises(ConfigError, match="unchecked_iterations"):
        RefineSettings(max_iterations=2, unchecked_iterations=3)
