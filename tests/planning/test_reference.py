"""Joint references from Bézier paths: continuity, branch, derivatives, validation."""

import numpy as np
import pytest

from ama_pin.core.errors import ConfigError, UnreachableTarget
from ama_pin.model.kinematics import (branch_of, position_jacobian_closed_form,
                                      wrist_position_closed_form)
from ama_pin.planning.reference import DEFAULT_BRANCH, build_joint_reference, make_joint_reference


@pytest.mark.parametrize("branch", [None, "LU", "LD", "RU", "RD"])
def test_standard_reference_tracks_path_on_one_branch(arm, standard_points, branch):
    """q_ref reaches the Bézier path, stays on one branch and never jumps between samples."""
    ref = make_joint_reference(standard_points, 5.0, 0.01, branch=branch, arm=arm, method="analytic")
    geom = arm.geometry
    assert len(ref) == 501 and abs(ref.dt_s - 0.01) < 1e-12
    assert ref.branch == (branch or DEFAULT_BRANCH)
    assert np.all(branch_of(geom, ref.q_rad) == ref.branch)
    assert np.abs(np.diff(ref.q_rad, axis=0)).max() < 0.05
    np.testing.assert_allclose(wrist_position_closed_form(geom, ref.q_rad), ref.wrist_m, atol=1e-12)
    np.testing.assert_allclose(ref.wrist_m[[0, -1]], standard_points[[0, -1]], atol=1e-15)


def test_numeric_derivatives_agree_with_jacobian(arm, standard_points):
    """Numerical q̇, q̈ satisfy J q̇ = ṗ and J q̈ + J̇ q̇ = p̈ to finite-difference accuracy."""
    b = build_joint_reference(standard_points, 5.0, 0.01, arm=arm, method="analytic")
    jac = position_jacobian_closed_form(arm.geometry, b.reference.q_rad)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", jac, b.dq_analytic_rad_s), b.v_m_s, atol=1e-12)
    err = b.derivative_error()
    ev = np.abs(b.dq_numeric_rad_s - b.dq_analytic_rad_s)
    assert err["dq_max_abs_rad_s"] == ev.max() and err["dq_peak_rad_s"] > 0.1
    assert err["dq_max_abs_rad_s"] < 1e-3 * err["dq_peak_rad_s"]
    assert err["ddq_rms_rad_s2"] < 1e-2 * err["ddq_peak_rad_s2"]
    np.testing.assert_allclose(b.dq_analytic_rad_s[[0, -1]], 0.0, atol=1e-12)


def test_analytic_derivatives_option(arm, standard_points):
    """derivatives="analytic" returns J⁻¹ṗ and exact zero rates at the ends."""
    ref = make_joint_reference(standard_points, 5.0, 0.01, arm=arm, method="analytic",
                               derivatives="analytic")
    np.testing.assert_allclose(ref.dq_rad_s[[0, -1]], 0.0, atol=1e-12)
    np.testing.assert_allclose(ref.ddq_rad_s2[[0, -1]], 0.0, atol=1e-9)


@pytest.mark.parametrize("points, words", [
    ([(0.45, 0.2, -0.3), (0.9, 0.5, 0.2)], "outside the workspace"),
    ([(0.45, 0.2, -0.3), (-0.45, -0.2, -0.3)], "cylinder"),
    ([(0.45, 0.2, -0.3), (0.05, 0.05, 0.05)], "sphere"),
])
def test_path_leaving_workspace_is_rejected_with_time_and_point(arm, points, words):
    """A path out of the workspace or through a singular surface names the time and the point."""
    with pytest.raises(UnreachableTarget) as info:
        make_joint_reference(points, 2.0, 0.01, arm=arm, method="analytic")
    msg = str(info.value)
    assert "t = " in msg and "point [" in msg and words in msg


def test_bad_branch_is_config_error(arm, standard_points):
    """An unknown branch label is a ConfigError."""
    with pytest.raises(ConfigError):
        make_joint_reference(standard_points, 5.0, 0.01, branch="XX", arm=arm, method="analytic")
