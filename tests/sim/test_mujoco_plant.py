"""The MuJoCo plant against independent facts: the Pinocchio plant, energy, gravity equivalence,
dry friction's stiction, and a true arm apart from the controllers'."""

import dataclasses

import numpy as np
import pytest

from ama_pin.core.errors import ConfigError
from ama_pin.core.resources import DEFAULT_DESCRIPTION
from ama_pin.model.robot import load_arm
from ama_pin.experiment.setup import make_base_motion, make_plant
from ama_pin.experiment.scenario import load_scenario
from ama_pin.sim.actuator import Actuator
from ama_pin.sim.backend import SimBackend
from ama_pin.sim.base_motion import ConstantAccelerationBase, StaticBase
from ama_pin.sim.disturbance import JointFriction, SinusoidalTorques
from ama_pin.sim.mujoco_plant import MujocoPlant
from ama_pin.sim.plant import Plant
from ama_pin.sim.plant_comparison import compare_plants
from tests.toml_edit import edited_toml

mujoco = pytest.importorskip("mujoco")

Q = np.array([0.3, -0.5, 0.8])


@pytest.fixture(scope="module")
def arm():
    return load_arm()


def _run(plant, q0, torque, periods, dt=0.01):
    plant.reset(q0)
    out = []
    for k in range(periods):
        plant.advance(torque(k * dt), dt)
        out.append(np.concatenate(plant.state()))
    return np.array(out)


def test_model_lumps_the_locked_wrist_with_the_payload_and_scale(arm):
    """MuJoCo's arm bodies carry the description's masses × 1.15, the locked links and the
    payload in link 3 (the sum over the description's bodies by hand: 0.3, 0.5, 0.15 + 0.25)."""
    plant = MujocoPlant(arm, payload_kg=0.3, mass_scale=1.15)
    masses = {plant.model.body(i).name: plant.model.body_mass[i]
              for i in range(plant.model.nbody)}
    assert masses["arm/link1"] == pytest.approx(0.3 * 1.15)
    assert masses["arm/link2"] == pytest.approx(0.5 * 1.15)
    assert masses["arm/link3"] == pytest.approx((0.15 + 0.15 + 0.05 + 0.05) * 1.15 + 0.3)
    assert plant.model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    assert (plant.model.nq, plant.model.nv) == (10, 9)


@pytest.mark.parametrize("swaying", [False, True])
def test_both_engines_agree_open_loop(arm, swaying):
    """Pinocchio's RK4 plant and MuJoCo's, same torques for 1 s: within 1e-5 rad (measured
    ~2e-11 rad, the base's finite armature), static and with the standard sway."""
    motion = make_base_motion(load_scenario("standard"), 3) if swaying else None
    r = compare_plants(arm, base_motion=motion, payload_kg=0.3, mass_scale=1.15)
    assert r.max_joint_diff_rad < 1e-5 and r.max_joint_velocity_diff_rad_s < 1e-5
    assert r.max_joint_diff_rad < 1e-8  # far tighter than the target: a real agreement
    assert r.max_wrist_diff_m < 1e-8


def test_both_engines_agree_with_wind_and_viscous_friction(arm):
    """Wind (joint torques at the stage times) and viscous friction (MuJoCo's damping) are the
    same physics on both engines: within 1e-8 rad over 1 s."""
    wind = SinusoidalTorques(np.array([0.1, 0.05]), np.array([0.5, 1.3]),
                             np.array([[0.1, 0.7, 2.0], [1.0, 3.0, 5.0]]))
    friction = JointFriction(viscous_nm_s_rad=0.05)
    plants = [P(arm, 0.3, 1.15, friction, wind) for P in (Plant, MujocoPlant)]
    hold = plants[0].holding_torque(Q)
    runs = [_run(p, Q, lambda t: hold + 0.4 * np.sin(3.0 * t), 100) for p in plants]
    assert np.max(np.abs(runs[0] - runs[1])) < 1e-8


def test_both_engines_see_the_same_torque_ripple(arm):
    """A rippled actuator (a = 0.1, n = 36) before either engine: the two trajectories agree
    within 1e-8 rad over 0.5 s, and the ripple moved both away from the unrippled run."""
    runs = []
    for P, a in ((Plant, 0.1), (MujocoPlant, 0.1), (Plant, 0.0)):
        plant = P(arm, 0.3, 1.15)
        hold = plant.holding_torque(Q)
        backend = SimBackend(plant, 0.01, actuator=Actuator(0.01, ripple_fraction=a,
                                                            ripple_periods_per_rev=36.0))
        backend.start(Q, hold)
        runs.append(np.array([backend.step(hold + 0.4 * np.sin(0.3 * k)).truth["q_rad"]
                              for k in range(50)]))
    assert np.max(np.abs(runs[0] - runs[1])) < 1e-8
    assert np.max(np.abs(runs[0] - runs[2])) > 1e-4


def test_the_mujoco_swing_conserves_energy(arm):
    """No friction, static base, zero torque: the arm swings freely and MuJoCo's T + V of the
    whole model stays within 1e-6 J over 2 s (the swing moves ~1 J between T and V)."""
    plant = MujocoPlant(arm, 0.3, 1.0)
    plant.model.opt.enableflags |= int(mujoco.mjtEnableBit.mjENBL_ENERGY)
    plant.reset(Q)
    mujoco.mj_forward(plant.model, plant.data)
    e0, kinetic = sum(plant.data.energy), []
    for _ in range(200):
        plant.advance(np.zeros(3), 0.01)
        mujoco.mj_forward(plant.model, plant.data)
        kinetic.append(plant.data.energy[1])
        assert abs(sum(plant.data.energy) - e0) < 1e-6
    assert max(kinetic) > 0.5


def test_a_constant_base_acceleration_is_gravity_minus_that_acceleration(arm):
    """Equivalence principle: the arm on a base accelerating by a feels gravity g − a. The
    MuJoCo plant on that base equals the MuJoCo plant on a static base with gravity g − a."""
    accel = np.array([0.8, -0.5, 1.2])
    moving = MujocoPlant(arm, 0.2, 1.0, base_motion=ConstantAccelerationBase(tuple(accel)))
    static = MujocoPlant(arm, 0.2, 1.0, base_motion=StaticBase())
    static.model.opt.gravity[:] = np.array([0.0, 0.0, -9.81]) - accel
    torque = lambda t: np.array([0.2, -3.0, -0.5])
    a, b = _run(moving, Q, torque, 50), _run(static, Q, torque, 50)
    assert np.max(np.abs(a - b)) < 1e-8
    assert np.max(np.abs(a[-1, :3] - Q)) > 0.05  # it did move


def test_the_holding_torque_holds_and_dry_friction_sticks(arm):
    """The holding torque keeps the arm still (friction on); with frictionloss c, a torque
    below c on the vertical joint 1 (no gravity load on a level base) barely creeps, one above
    accelerates it, while the smooth tanh law of the Pinocchio plant lets it slide."""
    friction = JointFriction(0.0, 0.1, 0.01)
    mj, pin_plant = MujocoPlant(arm, 0.3, 1.15, friction), Plant(arm, 0.3, 1.15, friction)
    hold = mj.holding_torque(Q)
    np.testing.assert_allclose(hold, pin_plant.holding_torque(Q), atol=1e-10)
    held = _run(mj, Q, lambda t: hold, 50)
    assert np.max(np.abs(held[:, :3] - Q)) < 1e-9
    push = hold + np.array([0.05, 0.0, 0.0])
    below_mj, below_pin = _run(mj, Q, lambda t: push, 50), _run(pin_plant, Q, lambda t: push, 50)
    assert abs(below_mj[-1, 0] - Q[0]) < 1e-3 < abs(below_pin[-1, 0] - Q[0])
    above = _run(mj, Q, lambda t: hold + np.array([0.3, 0.0, 0.0]), 50)
    assert above[-1, 0] - Q[0] > 10 * abs(below_mj[-1, 0] - Q[0])


def test_a_true_arm_apart_from_the_controllers_arm_on_both_engines(tmp_path, arm):
    """[plant] description: a forearm three times heavier. Both engines hold the true arm with
    its own gravity (Pinocchio's fixed-base RNEA on the true arm's model), not the controllers'."""
    true_file = edited_toml(DEFAULT_DESCRIPTION, {"bodies.forearm_tube.mass_kg": 0.45},
                            tmp_path / "true.toml")
    true_arm = load_arm(true_file)
    import pinocchio as pin
    model = true_arm.with_payload(0.3, 1.15)
    expected = pin.rnea(model, model.createData(), Q, np.zeros(3), np.zeros(3))
    base = load_scenario("standard")
    scenario = dataclasses.replace(base, sway=(), plant=dataclasses.replace(
        base.plant, description=str(true_file)))
    for engine in ("pinocchio", "mujoco"):
        plant = make_plant(dataclasses.replace(
            scenario, plant=dataclasses.replace(scenario.plant, engine=engine)), 0, arm)
        assert plant.engine == engine
        np.testing.assert_allclose(plant.holding_torque(Q), expected, atol=1e-9)
        assert abs(plant.holding_torque(Q)[1] - make_plant(base, 0, arm).holding_torque(Q)[1]) > 0.1


def test_mujoco_refuses_two_way_coupling(arm):
    """The MuJoCo base is prescribed: two-way coupling is a ConfigError naming the key."""
    base = load_scenario("standard")
    scenario = dataclasses.replace(base, plant=dataclasses.replace(
        base.plant, engine="mujoco", two_way_coupling=True))
    with pytest.raises(ConfigError, match="plant.two_way_coupling"):
        make_plant(scenario, 0, arm)


def test_the_mujoco_plant_imports_no_dynamics_of_ours():
    """Independence by construction: the MuJoCo plant's modules import neither Pinocchio nor
    the Pinocchio plant, its coupling or the model layer's dynamics (the arm comes in as its
    URDF text and description)."""
    import ast
    import importlib.util
    forbidden = {"pinocchio", "ama_pin.sim.plant", "ama_pin.sim.coupling", "ama_pin.model.dynamics",
                 "ama_pin.model.kinematics", "ama_pin.model.identification"}
    for name in ("ama_pin.sim.mujoco_plant", "ama_pin.sim.mujoco_model"):
        tree = ast.parse(open(importlib.util.find_spec(name).origin).read())
        imported = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
        imported |= {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
        assert not imported & forbidden, (name, imported & forbidden)


def test_the_engines_accelerations_agree_on_a_swaying_base(arm):
    """q̈(t, q, q̇, τ) with the drone swaying, wind on, no friction: MuJoCo's forward dynamics
    equals the Pinocchio plant's (1e-8 rad/s²) at several states and times."""
    wind = SinusoidalTorques(np.array([0.1]), np.array([0.5]), np.array([[0.1, 0.7, 2.0]]))
    motion = make_base_motion(load_scenario("standard"), 5)
    plants = [P(arm, 0.3, 1.15, None, wind, motion) for P in (Plant, MujocoPlant)]
    rng = np.random.default_rng(7)
    for t in (0.0, 0.37, 1.9):
        q, dq, tau = rng.uniform(-1, 1, 3), rng.uniform(-2, 2, 3), rng.uniform(-3, 3, 3)
        a, b = (p.acceleration(t, q, dq, tau) for p in plants)
        np.testing.assert_allclose(b, a, atol=1e-8)
        assert np.max(np.abs(a)) > 0.1


def test_a_diverged_mujoco_run_never_restarts_silently(arm):
    """A torque far beyond any motor's (1e12 N·m) blows the integration up. MuJoCo's default
    would reset the state to the model's home pose and go on from t = 0 with finite numbers; the
    plant instead keeps the divergence: its state is non-finite afterwards, its clock went on, and
    the next period does not raise (as the Pinocchio plant's NaN, for the run's verdict)."""
    plant = MujocoPlant(arm)
    q0 = np.array([0.3, -0.6, 0.9])
    plant.reset(q0)
    plant.advance(np.array([1e12, -1e12, 1e12]), 0.01)
    q, dq = plant.state()
    assert not np.all(np.isfinite(np.concatenate([q, dq])))
    assert plant.t_s == pytest.approx(0.01)
    plant.advance(np.zeros(3), 0.01)
    assert plant.t_s == pytest.approx(0.02)
    assert not np.all(np.isfinite(plant.state()[0]))
