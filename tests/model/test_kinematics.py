"""Kinematics of the 3-DOF arm against independent facts: the paper's closed-form FK (NOTES.md),
central finite differences, det J = a2·β·γ, the singular surfaces and the branch convention."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ama_pin.model import kinematics as kin
from ama_pin.model.robot import load_arm


@pytest.fixture(scope="module")
def arm():
    return load_arm()


@pytest.fixture(scope="module")
def configurations():
    return np.random.default_rng(11).uniform(-math.pi, math.pi, (200, 3))


def _paper_fk(a2, a3, d3, d4, q):
    """NOTES.md, written out independently of the library."""
    c1, s1 = math.cos(q[0]), math.sin(q[0])
    c2, s2 = math.cos(q[1]), math.sin(q[1])
    c23, s23 = math.cos(q[1] + q[2]), math.sin(q[1] + q[2])
    r = a2 * c2 + a3 * c23 - d4 * s23
    return np.array([c1 * r - d3 * s1, s1 * r + d3 * c1, -a3 * s23 - a2 * s2 - d4 * c23])


def test_geometry_is_the_puma_table_of_the_notes(arm):
    """a2 = 0.4318, a3 = 0.0203, d3 = 0.15, d4 = 0.4318 m."""
    g = arm.geometry
    assert (g.a2, g.a3, g.d3, g.d4) == (0.4318, 0.0203, 0.15, 0.4318)


def test_pinocchio_fk_equals_the_papers_closed_form(arm, configurations):
    """Pinocchio's wrist centre = the NOTES.md closed form to 1e-12 m at 200 random q."""
    g = arm.geometry
    err = max(np.abs(kin.wrist_position(arm, q) - _paper_fk(g.a2, g.a3, g.d3, g.d4, q)).max()
              for q in configurations)
    assert err < 1e-12


def test_vectorised_closed_form_equals_the_scalar_formula(arm, configurations):
    """wrist_position_closed_form over a batch = the written-out formula, row by row."""
    g = arm.geometry
    batch = kin.wrist_position_closed_form(g, configurations)
    assert batch.shape == (200, 3)
    for q, p in zip(configurations[:20], batch[:20]):
        assert np.allclose(p, _paper_fk(g.a2, g.a3, g.d3, g.d4, q), rtol=0, atol=1e-15)


def test_full_model_wrist_frame_ignores_the_locked_wrist_angles(arm):
    """In the 6-DOF model the wrist centre (link4 origin) does not move with θ4..θ6."""
    import pinocchio as pin

    model, data = arm.model_full, arm.model_full.createData()
    frame = model.getFrameId("link4")
    q = np.array([0.3, -0.7, 1.1, 0.0, 0.0, 0.0])
    pin.framesForwardKinematics(model, data, q)
    p0 = data.oMf[frame].translation.copy()
    q[3:] = (1.0, -2.0, 0.5)
    pin.framesForwardKinematics(model, data, q)
    assert np.allclose(data.oMf[frame].translation, p0, atol=1e-15)
    assert np.allclose(p0, kin.wrist_position(arm, q[:3]), atol=1e-15)


def test_position_jacobian_equals_central_finite_differences(arm, configurations):
    """Pinocchio's 3×3 Jacobian = central differences of Pinocchio FK (h = 1e-6) to 1e-8."""
    h = 1e-6
    worst = 0.0
    for q in configurations[:50]:
        jac = kin.position_jacobian(arm, q)
        fd = np.column_stack([(kin.wrist_position(arm, q + h * e) - kin.wrist_position(arm, q - h * e))
                              / (2 * h) for e in np.eye(3)])
        worst = max(worst, np.abs(jac - fd).max())
    assert worst < 1e-8


def test_det_j_equals_a2_beta_gamma(arm, configurations):
    """det of Pinocchio's Jacobian = a2·β·γ (paper Eq. 4) to 1e-12 m³."""
    g = arm.geometry
    det = np.array([np.linalg.det(kin.position_jacobian(arm, q)) for q in configurations])
    assert np.allclose(det, kin.det_j_closed_form(g, configurations), rtol=0, atol=1e-12)
    t3 = configurations[:, 2]
    assert np.allclose(kin.beta(g, configurations), g.d4 * np.cos(t3) + g.a3 * np.sin(t3), atol=1e-15)


def test_beta_zero_at_the_notes_angles_and_on_the_reach_spheres(arm):
    """β = 0 at θ3 = 1.6178 and −1.5238 rad; there |p| = reach_min / reach_max."""
    g = arm.geometry
    for t3 in (math.atan2(g.d4, -g.a3), math.atan2(g.d4, -g.a3) - math.pi):
        q = np.array([0.4, -0.3, t3])
        assert abs(kin.beta(g, q)) < 1e-15
        radius = np.linalg.norm(kin.wrist_position(arm, q))
        assert min(abs(radius - g.reach_min_m), abs(radius - g.reach_max_m)) < 1e-12
    assert math.isclose(math.atan2(g.d4, -g.a3), 1.6178, abs_tol=5e-5)
    assert math.isclose(math.atan2(g.d4, -g.a3) - math.pi, -1.5238, abs_tol=5e-5)


def test_gamma_zero_puts_the_wrist_on_the_d3_cylinder(arm):
    """γ = 0 (θ3 = κ + φ − θ2) ⇔ px² + py² = d3² (shoulder singularity)."""
    g = arm.geometry
    for t2 in np.linspace(-2.5, 2.5, 7):
        kappa = math.asin(g.a2 * math.cos(t2) / math.hypot(g.a3, g.d4))
        t3 = kappa + math.atan2(g.a3, g.d4) - t2
        q = np.array([0.7, t2, t3])
        assert abs(kin.gamma(g, q)) < 1e-14
        p = kin.wrist_position(arm, q)
        assert math.isclose(math.hypot(p[0], p[1]), g.d3, abs_tol=1e-12)


def test_branch_labels_follow_the_documented_sign_convention(arm):
    """R ⇔ γ > 0, D ⇔ β·γ > 0 (docs/model.md); scalar in → str out, batch in → array out."""
    g = arm.geometry
    q = np.random.default_rng(2).uniform(-math.pi, math.pi, (500, 3))
    labels = kin.branch_of(g, q)
    b, c = kin.beta(g, q), kin.gamma(g, q)
    expected = np.where(c > 0, "R", "L").astype(object) + np.where(b * c > 0, "D", "U").astype(object)
    assert list(labels) == list(expected)
    assert set(labels) == set(kin.BRANCHES)
    assert isinstance(kin.branch_of(g, q[0]), str)


def test_four_ik_solutions_of_one_point_have_four_branch_labels(arm):
    """The four closed-form IK solutions (NOTES.md) of one point reach it and carry LU, LD, RU, RD."""
    g = arm.geometry
    p = np.array([0.35, 0.25, -0.3])
    solutions = []
    for s1 in (1, -1):
        t1 = math.atan2(p[1], p[0]) - math.atan2(g.d3, s1 * math.sqrt(p[0] ** 2 + p[1] ** 2 - g.d3**2))
        k = (p @ p - g.a2**2 - g.a3**2 - g.d3**2 - g.d4**2) / (2 * g.a2)
        for s3 in (1, -1):
            t3 = math.atan2(g.a3, g.d4) - math.atan2(k, s3 * math.sqrt(g.a3**2 + g.d4**2 - k**2))
            c1, sn1, c3, sn3 = math.cos(t1), math.sin(t1), math.cos(t3), math.sin(t3)
            u = c1 * p[0] + sn1 * p[1]
            t23 = math.atan2((-g.a3 - g.a2 * c3) * p[2] - u * (g.d4 - g.a2 * sn3),
                             (g.a2 * sn3 - g.d4) * p[2] + (g.a3 + g.a2 * c3) * u)
            solutions.append(np.array([t1, t23 - t3, t3]))
    for q in solutions:
        assert np.allclose(kin.wrist_position(arm, q), p, atol=1e-12)
    assert sorted(kin.branch_of(g, np.array(solutions))) == sorted(kin.BRANCHES)


def test_branch_flags_have_a_fixed_geometric_meaning(arm):
    """In the z-up base frame (Pinocchio placements of elbow and wrist): "D" ⇔ the elbow lies above
    the shoulder–wrist chord in the arm plane; "R" ⇔ the wrist is in front of the shoulder along
    x1 (the d3 offset then points to the left of the reach, seen from above). docs/model.md."""
    import pinocchio as pin

    model, data = arm.model, arm.model.createData()
    q_all = np.random.default_rng(9).uniform(-math.pi, math.pi, (400, 3))
    labels = kin.branch_of(arm.geometry, q_all)
    for q, label in zip(q_all, labels):
        pin.forwardKinematics(model, data, q)
        elbow = data.oMi[3].translation
        wrist = kin.wrist_position(arm, q)
        u = np.array([math.cos(q[0]), math.sin(q[0]), 0.0])  # x1: the arm plane's horizontal axis
        eu, ez, wu, wz = elbow @ u, elbow[2], wrist @ u, wrist[2]
        above = (wu * ez - wz * eu) * np.sign(wu) > 0
        assert (label[1] == "D") == above
        assert (label[0] == "R") == (wu > 0)


def test_default_workspace_is_one_data_per_thread(arm):
    """arm.data is reused within a thread and distinct across threads (no shared-Data races)."""
    import threading

    seen = []
    thread = threading.Thread(target=lambda: seen.append(arm.data))
    thread.start()
    thread.join()
    assert arm.data is arm.data and seen[0] is not arm.data
