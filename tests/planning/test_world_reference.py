"""The world-fixed reference: the world → arm-base mapping against Pinocchio's frame placements."""

import numpy as np
import pinocchio as pin
import pytest

from ama_pin.core.protocols import BaseEstimate
from ama_pin.model.aerial import DEFAULT_BASE_POSE, mount_arm_on_drone
from ama_pin.model.kinematics import wrist_position_closed_form
from ama_pin.model.robot import load_arm
from ama_pin.planning.ik.rbf_ik import load_rbf_ik
from ama_pin.planning.world_reference import WorldFixedReference, world_path_from_base
from ama_pin.sim.base_motion import SwayComponent, SwayingBase

POINTS = [[0.45, 0.20, -0.30], [0.60, 0.45, -0.10], [0.30, 0.55, -0.05], [0.20, 0.40, -0.40]]


@pytest.fixture(scope="module")
def setup():
    arm = load_arm()
    ref = WorldFixedReference(arm, world_path_from_base(np.array(POINTS)), 1.0, 0.01, "RD",
                              load_rbf_ik(arm), horizon_steps=11)
    return arm, ref, mount_arm_on_drone(arm.model)


def _sway():
    return SwayingBase((SwayComponent("roll", np.radians(3.0), 0.6, 0.3),
                        SwayComponent("pitch", np.radians(2.0), 0.9, 1.1),
                        SwayComponent("yaw", np.radians(4.0), 0.5, 2.0),
                        SwayComponent("y", 0.02, 0.4, 0.7), SwayComponent("z", 0.01, 0.7, 0.1)))


def test_hover_mapping_is_pinocchio_arm_base_placement(setup):
    """world_path_from_base = the arm base frame's placement at hover (Pinocchio oMf) applied."""
    arm, _, mounted = setup
    qf = np.concatenate([DEFAULT_BASE_POSE, np.zeros(3)])
    data = mounted.model.createData()
    pin.framesForwardKinematics(mounted.model, data, qf)
    o_m_a = data.oMf[mounted.arm_base_frame_id]
    p = np.array(POINTS)
    np.testing.assert_allclose(world_path_from_base(p), [o_m_a.act(x) for x in p], atol=1e-12)


def test_targets_equal_pinocchio_frame_placement_of_the_tilted_base(setup):
    """At the measured instant the arm-base target is oMf(arm base)⁻¹ · p_world, and the planned
    q puts the wrist (Pinocchio, floating model) on the world point."""
    arm, ref, mounted = setup
    motion = _sway()
    data = mounted.model.createData()
    for t in (0.13, 0.52):
        s = motion.at(t)
        k = int(round(t / 0.01))
        ref.update(k, BaseEstimate(t, s.q, s.v, s.a))
        p, _, _ = ref.arm_base_targets(np.array([k]), BaseEstimate(t, s.q, s.v, s.a))
        pin.framesForwardKinematics(mounted.model, data, np.concatenate([s.q, ref.q_rad[k]]))
        expected = data.oMf[mounted.arm_base_frame_id].actInv(ref.world_m[k])
        np.testing.assert_allclose(p[0], expected, atol=1e-12)
        np.testing.assert_allclose(data.oMf[mounted.wrist_frame_id].translation, ref.world_m[k],
                                   atol=1e-9)
        np.testing.assert_allclose(wrist_position_closed_form(arm.geometry, ref.q_rad[k:k + 1])[0],
                                   p[0], atol=1e-9)


def test_target_velocity_is_the_derivative_of_the_placement(setup):
    """ṗ_A at the measured instant = finite difference of oMf(arm base)⁻¹ p_w(t) along the motion."""
    _, ref, mounted = setup
    motion = _sway()
    data = mounted.model.createData()
    k, h = 40, 1e-6
    t = ref.t_s[k]

    def p_arm(tt):
        s = motion.at(tt)
        pin.framesForwardKinematics(mounted.model, data, np.concatenate([s.q, np.zeros(3)]))
        # the world point moves along the path: evaluate it at tt to first order
        pw = ref.world_m[k] + ref.world_v_m_s[k] * (tt - t)
        return data.oMf[mounted.arm_base_frame_id].actInv(pw)

    s = motion.at(t)
    _, v, _ = ref.arm_base_targets(np.array([k]), BaseEstimate(t, s.q, s.v, s.a))
    np.testing.assert_allclose(v[0], (p_arm(t + h) - p_arm(t - h)) / (2 * h), atol=1e-7)


def test_without_base_rates_the_pose_is_held(setup):
    """base_rates=False: every row uses the measured pose, rates of a still base."""
    arm, _, _ = setup
    ref = WorldFixedReference(arm, world_path_from_base(np.array(POINTS)), 1.0, 0.01, "RD",
                              load_rbf_ik(arm), horizon_steps=5, base_rates=False)
    s = _sway().at(0.3)
    p, v, _ = ref.arm_base_targets(np.arange(30, 35), BaseEstimate(0.3, s.q, s.v, s.a))
    pose = pin.XYZQUATToSE3(s.q) * pin.SE3(np.eye(3), np.array([0, 0, -0.07]))
    np.testing.assert_allclose(p, [pose.actInv(x) for x in ref.world_m[30:35]], atol=1e-12)
    np.testing.assert_allclose(v, ref.world_v_m_s[30:35] @ pose.rotation, atol=1e-12)
