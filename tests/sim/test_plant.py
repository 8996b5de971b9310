"""The plant against independent facts: Pinocchio's fixed-base ABA, energy, gravity equivalence."""

import importlib.util
from dataclasses import replace as dc_replace

import numpy as np
import pinocchio as pin
import pytest

from ama_pin.model.dynamics import FullDynamics
from ama_pin.model.robot import load_arm
from ama_pin.sim.base_motion import (ConstantAccelerationBase, StaticBase, SwayComponent,
                                     SwayingBase)
from ama_pin.sim.disturbance import JointFriction, SinusoidalTorques
from ama_pin.model.aerial import iris_urdf_path, mount_arm_on_drone
from ama_pin.experiment.setup import make_plant
from ama_pin.experiment.assemble import run_scenario
from ama_pin.experiment.setup import controller_settings
from ama_pin.experiment.scenario import load_scenario
from ama_pin.sim.coupling import HoverLoopGains
from ama_pin.sim.plant import Plant, ReferencePlant

Q = np.array([0.3, -0.5, 0.8])
DQ = np.array([0.5, -0.2, 1.0])
TAU = np.array([0.3, -1.0, 2.0])


@pytest.fixture(scope="module")
def arm():
    return load_arm()


def test_iris_found_through_the_installed_distribution():
    """The iris URDF is located in the installed example-robot-data and loads as 1.5 kg + rotors."""
    model = pin.buildModelFromUrdf(str(iris_urdf_path()))
    assert 1.5 < sum(i.mass for i in model.inertias) < 1.6


def test_mounted_model_hangs_the_arm_below_the_drone(arm):
    """The floating model is free flyer (nq 7, nv 6) + 3 arm joints, arm base 7 cm below the iris."""
    mounted = mount_arm_on_drone(arm.model)
    assert (mounted.model.nq, mounted.model.nv) == (10, 9)
    data = mounted.model.createData()
    q = pin.neutral(mounted.model)
    pin.framesForwardKinematics(mounted.model, data, q)
    offset = data.oMf[mounted.arm_base_frame_id].translation - data.oMf[mounted.base_frame_id].translation
    np.testing.assert_allclose(offset, [0, 0, -0.07], atol=1e-12)


def test_fixed_base_accelerations_equal_fixed_base_aba(arm):
    """With the base static, the floating-base plant's q̈ equals ABA of the loaded fixed-base arm."""
    plant = Plant(arm, payload_kg=0.3, mass_scale=1.15, base_motion=StaticBase())
    expected = pin.aba(arm.with_payload(0.3, 1.15), arm.with_payload(0.3, 1.15).createData(), Q, DQ, TAU)
    np.testing.assert_allclose(plant.acceleration(0.0, Q, DQ, TAU), expected, rtol=1e-10, atol=1e-10)


def test_constant_base_acceleration_acts_like_gravity_minus_a(arm):
    """A base translating with constant acceleration a gives the fixed-base dynamics under g − a."""
    acc = np.array([1.0, -2.0, 3.0])
    plant = Plant(arm, 0.3, 1.15, base_motion=ConstantAccelerationBase(tuple(acc)))
    model = arm.with_payload(0.3, 1.15)
    model.gravity.linear[:] = np.array([0, 0, -arm.description.gravity_m_s2]) - acc
    expected = FullDynamics(model).forward_dynamics(Q, DQ, TAU)
    np.testing.assert_allclose(plant.acceleration(0.7, Q, DQ, TAU), expected, rtol=1e-10, atol=1e-10)


def test_holding_torque_holds(arm):
    """At the holding torque the plant (tilted static base, friction on) stays at rest."""
    base = SwayingBase((SwayComponent("roll", 0.05, 0.0, np.pi / 2),
                        SwayComponent("pitch", -0.03, 0.0, np.pi / 2)))  # constant tilt
    plant = Plant(arm, 0.3, 1.15, JointFriction(0.05, 0.1), base_motion=base)
    tau = plant.holding_torque(Q)
    np.testing.assert_allclose(plant.acceleration(0.0, Q, np.zeros(3), tau), 0, atol=1e-10)
    plant.reset(Q)
    plant.advance(tau, 0.5)
    q, dq = plant.state()
    np.testing.assert_allclose(q, Q, atol=1e-9)
    # and it differs from the level-base gravity: the tilt is really seen
    level = FullDynamics(arm.with_payload(0.3, 1.15)).gravity(Q)
    assert np.max(np.abs(tau - level)) > 1e-2


def test_energy_is_conserved_without_friction_or_base_motion(arm):
    """The passive plant (τ = 0, no friction/wind, static base) conserves T + V over 2 s (RK4)."""
    plant = Plant(arm, 0.3, 1.15)
    dyn = FullDynamics(arm.with_payload(0.3, 1.15))
    plant.reset(Q, DQ)
    e0 = dyn.kinetic_energy(Q, DQ) + dyn.potential_energy(Q)
    plant.advance(np.zeros(3), 2.0)
    q, dq = plant.state()
    e1 = dyn.kinetic_energy(q, dq) + dyn.potential_energy(q)
    assert dyn.kinetic_energy(q, dq) > 0.1  # it really swung: energy was exchanged
    assert abs(e1 - e0) < 1e-5  # [J], RK4 at 1 ms


def test_friction_dissipates_energy(arm):
    """With friction on, the passive plant's energy decreases."""
    plant = Plant(arm, 0.3, 1.15, JointFriction(0.05, 0.1))
    dyn = FullDynamics(arm.with_payload(0.3, 1.15))
    plant.reset(Q, DQ)
    e0 = dyn.kinetic_energy(Q, DQ) + dyn.potential_energy(Q)
    plant.advance(np.zeros(3), 0.5)
    q, dq = plant.state()
    assert dyn.kinetic_energy(q, dq) + dyn.potential_energy(q) < e0 - 1e-3


def test_wind_enters_as_a_joint_torque(arm):
    """The wind adds M⁻¹ d(t) to q̈ (compared with applying d(t) as a motor torque)."""
    wind = SinusoidalTorques.seeded([0.1, 0.05], [0.5, 1.3], 3, np.random.default_rng(0))
    plant = Plant(arm, 0.3, 1.15, wind=wind)
    bare = Plant(arm, 0.3, 1.15)
    t = 0.37
    np.testing.assert_allclose(plant.acceleration(t, Q, DQ, TAU),
                               bare.acceleration(t, Q, DQ, TAU + wind(t)), atol=1e-12)
    assert np.all(np.abs(wind(t)) <= 0.15)


def test_sway_velocity_and_acceleration_are_derivatives_of_the_pose():
    """The sway's local velocity matches the finite difference of its pose, its acceleration that of v."""
    sway = SwayingBase((SwayComponent("roll", 0.1, 0.6, 0.3), SwayComponent("pitch", 0.07, 0.9, 1.0),
                        SwayComponent("yaw", 0.05, 0.3, 2.0), SwayComponent("y", 0.01, 0.4, 0.5)))
    ff = pin.Model()
    ff.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "ff")
    t, h = 0.37, 1e-5
    s0, sp, sm = sway.at(t), sway.at(t + h), sway.at(t - h)
    np.testing.assert_allclose(pin.difference(ff, sm.q, sp.q) / (2 * h), s0.v, atol=1e-8)
    np.testing.assert_allclose((sp.v - sm.v) / (2 * h), s0.a, atol=1e-6)


def test_rk4_converges_to_a_fine_solution_at_fourth_order(arm):
    """Halving the step cuts the error after 0.2 s by about 16 (RK4), against a fine solution."""
    sway = SwayingBase((SwayComponent("roll", 0.03, 0.6, 0.3), SwayComponent("y", 0.01, 0.4, 0.5)))

    def final(step):
        plant = Plant(arm, 0.3, 1.15, base_motion=sway, step_s=step)
        plant.reset(Q, DQ)
        plant.advance(TAU, 0.2)
        return plant.state()[0]

    ref = final(1e-4)
    e1, e2 = np.linalg.norm(final(4e-3) - ref), np.linalg.norm(final(2e-3) - ref)
    assert 10 < e1 / e2 < 22


def test_wrist_position_is_in_the_arm_base_frame(arm):
    """wrist_position() is the fixed-base FK; the world position adds the drone's pose and mount."""
    plant = Plant(arm, 0.3, 1.15, base_motion=SwayingBase((SwayComponent("roll", 0.1, 0.0, np.pi / 2),)))
    plant.reset(Q)
    p_base = plant.wrist_position()
    pose = plant.base_pose()
    rot = pin.Quaternion(pose[6], *pose[3:6]).toRotationMatrix()
    expected_world = pose[:3] + rot @ (np.array([0, 0, -0.07]) + p_base)
    np.testing.assert_allclose(plant.wrist_position_world(), expected_world, atol=1e-12)
    assert np.linalg.norm(plant.wrist_position_world() - pose[:3] - p_base) > 1e-3


@pytest.mark.parametrize("base", ["static", "swaying", "coupled"])
def test_one_kinematics_gives_both_wrist_truths(arm, base):
    """``wrist_positions()`` (one forward kinematics) is (``wrist_position()``,
    ``wrist_position_world()``) to 1e-12 m along a run: on a static base, a base swaying in
    roll, pitch, yaw and x, y, z, and a base the hover loop flies (two-way coupling); the world
    point is far from the arm-frame one (the pose is applied)."""
    sway = SwayingBase(tuple(SwayComponent(axis, amp, f, ph) for axis, amp, f, ph in (
        ("roll", 0.2, 0.6, 0.3), ("pitch", 0.15, 0.9, 1.0), ("yaw", 0.4, 0.3, 2.0),
        ("x", 0.05, 0.5, 0.1), ("y", 0.04, 0.4, 0.7), ("z", 0.03, 0.7, 1.3))))
    plant = Plant(arm, 0.3, 1.15, JointFriction(0.05, 0.1, 0.01), None,
                  None if base == "static" else sway,
                  coupling=HoverLoopGains() if base == "coupled" else None)
    plant.reset(Q, DQ)
    for k in range(60):
        plant.advance(TAU * np.cos(0.05 * k), 0.01)
        p_arm, p_world = plant.wrist_positions()
        np.testing.assert_allclose(p_arm, plant.wrist_position(), rtol=0, atol=1e-12)
        np.testing.assert_allclose(p_world, plant.wrist_position_world(), rtol=0, atol=1e-12)
        assert np.linalg.norm(p_world - p_arm) > 1.0


def test_sway_pose_matches_pinocchio_rpy():
    """The sway's quaternion is Pinocchio's rpyToMatrix(roll, pitch, yaw) of its angle signals."""
    comps = (SwayComponent("roll", 0.1, 0.6, 0.3), SwayComponent("pitch", 0.07, 0.9, 1.0),
             SwayComponent("yaw", 0.05, 0.3, 2.0))
    sway = SwayingBase(comps)
    for t in (0.0, 0.37, 1.9):
        angles = [c.amplitude * np.sin(2 * np.pi * c.frequency_hz * t + c.phase_rad) for c in comps]
        q = sway.at(t).q
        rot = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
        np.testing.assert_allclose(rot, pin.rpy.rpyToMatrix(*angles), atol=1e-12)
        np.testing.assert_allclose(q[:3], [0, 0, 1.5], atol=1e-15)


def test_lean_plant_equals_the_reference_plant_on_the_standard_run(arm):
    """The lean RK4 (base motion and wind sampled ahead, float glue) and the first implementation
    (per-period sampling, numpy on every stage): the same wrist trace to 1e-12 m over the whole
    standard closed-loop run (sway, wind, friction, noise), and the same base poses."""
    scenario = load_scenario("standard")
    settings = controller_settings(scenario, arm)
    settings = dc_replace(settings, kernel="compiled" if _has_numba() else "python")
    runs = {}
    for cls in (Plant, ReferencePlant):
        plant = make_plant(scenario, 0, arm)
        plant.__class__ = cls
        runs[cls] = run_scenario(scenario, "mpc+rbf", 0, plant=plant, settings=settings)
    lean, ref = runs[Plant].log, runs[ReferencePlant].log
    assert len(lean) == scenario.n_steps
    np.testing.assert_allclose(lean.wrist_true_m, ref.wrist_true_m, rtol=0, atol=1e-12)
    np.testing.assert_allclose(lean.dq_true_rad_s, ref.dq_true_rad_s, rtol=0, atol=1e-10)
    np.testing.assert_allclose(lean.wrist_world_true_m, ref.wrist_world_true_m, rtol=0, atol=1e-12)
    np.testing.assert_allclose(lean.base_pose_true, ref.base_pose_true, rtol=0, atol=1e-12)
    # the pose each plant reports (read from its stage samples) is the prescribed motion at t_k
    motion = make_plant(scenario, 0, arm).base_motion
    truth = motion.at_many(np.arange(len(lean)) * scenario.control_period_s).q
    for log in (lean, ref):
        np.testing.assert_allclose(log.base_pose_true, truth, rtol=0, atol=1e-12)


def test_both_plants_integrate_two_way_coupling_alike(arm):
    """With the hover loop coupled in, the lean plant takes the general floating-base RK4 as the
    reference plant does: the same arm and base states; the arm's reaction moves the drone off
    its commanded pose, and the world wrist is the forward kinematics at the integrated base."""
    base = SwayingBase((SwayComponent("roll", 0.05, 0.6, 0.3),))
    plants = [cls(arm, 0.3, 1.15, JointFriction(0.05, 0.1, 0.01), None, base,
                  coupling=HoverLoopGains()) for cls in (Plant, ReferencePlant)]
    for p in plants:
        p.reset(Q)
        for k in range(40):
            p.advance(TAU * np.cos(0.05 * k), 0.01)
    lean, ref = plants
    np.testing.assert_array_equal(lean.state()[0], ref.state()[0])
    np.testing.assert_array_equal(lean.base_pose(), ref.base_pose())
    assert np.linalg.norm(lean.base_pose()[:3] - base.at(lean.t_s).q[:3]) > 1e-5
    m = mount_arm_on_drone(lean.arm_model)
    data = m.model.createData()
    pin.framesForwardKinematics(m.model, data, np.concatenate([lean.base_pose(), lean.state()[0]]))
    np.testing.assert_allclose(lean.wrist_position_world(), data.oMf[m.wrist_frame_id].translation,
                               rtol=0, atol=1e-12)


def test_lean_plant_step_matches_the_reference_open_loop(arm):
    """Open loop, a varying torque over periods that are not whole RK4 steps (7.5 ms) and a
    restart: the lean plant's states are the reference plant's."""
    base = SwayingBase((SwayComponent("roll", 0.05, 0.6, 0.3), SwayComponent("y", 0.02, 0.4, 1.0)))
    wind = SinusoidalTorques(np.array([0.2]), np.array([1.1]), np.array([[0.0, 1.0, 2.0]]))
    friction = JointFriction(0.05, 0.1, 0.01)
    plants = [Plant(arm, 0.3, 1.15, friction, wind, base, rk4="python"),   # the Python oracle
              ReferencePlant(arm, 0.3, 1.15, friction, wind, base)]          # (compiled: its own test)
    for p in plants:
        for run in range(2):
            p.reset(Q, DQ)
            for k in range(120):
                p.advance(TAU * np.cos(0.05 * k), 0.0075)
    (q1, v1), (q2, v2) = plants[0].state(), plants[1].state()
    np.testing.assert_allclose(q1, q2, rtol=0, atol=1e-12)
    np.testing.assert_allclose(v1, v2, rtol=0, atol=1e-11)
    assert plants[0].t_s == pytest.approx(plants[1].t_s, abs=1e-12)


def _has_numba() -> bool:
    return importlib.util.find_spec("numba") is not None


@pytest.mark.parametrize("coupled, rk4", [(False, "auto"), (False, "python"), (True, "auto")])
def test_rk4_converges_at_fourth_order(arm, coupled, rk4):
    """Halving the integration step shrinks the change of the state after 0.2 s by ~2⁴ = 16
    (classical RK4), with the drone prescribed and with two-way coupling: an independent check
    of each integrator's stages (the two plants share the coupled one; ``auto`` is the compiled
    prescribed RK4 where it is built, ``python`` the lean Python one). Viscous friction only:
    the tanh Coulomb term is too stiff at rest for these steps to be in RK4's asymptotic range."""
    base = SwayingBase((SwayComponent("roll", 0.05, 0.6, 0.3),))
    finals = []
    for step in (0.002, 0.001, 0.0005):
        p = Plant(arm, 0.3, 1.15, JointFriction(0.05), None, base, step_s=step,   # smooth
                  coupling=HoverLoopGains() if coupled else None, rk4=rk4)
        p.reset(Q)
        p.advance(TAU, 0.2)
        q, dq = p.state()
        finals.append(np.concatenate([q, dq, p.base_pose() if coupled else []]))
    ratio = np.linalg.norm(finals[0] - finals[1]) / np.linalg.norm(finals[1] - finals[2])
    assert 13.0 < ratio < 20.0       # a second-order stage gives ~4 (the coupled one did: 5.5)
