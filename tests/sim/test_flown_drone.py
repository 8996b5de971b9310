"""The flown drone on MuJoCo against independent facts: momentum conservation computed by
Pinocchio on MuJoCo's motion, the hover loop's hold, and the gusts' Dryden spectrum."""

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from ama_pin.core.errors import ConfigError
from ama_pin.experiment.setup import make_plant
from ama_pin.experiment.scenario import load_scenario, scenario_hash, training_scenario
from ama_pin.model.aerial import mount_arm_on_drone
from ama_pin.model.robot import load_arm
from ama_pin.sim.flown_drone import DrydenGusts, FlownDroneSpec, GustSpec
from ama_pin.sim.mujoco_plant import MujocoPlant
from tests.toml_edit import edited_toml

mujoco = pytest.importorskip("mujoco")

Q0 = np.array([0.3, -0.6, 0.4])


@pytest.fixture(scope="module")
def arm():
    return load_arm()


def _pinocchio_state(plant: MujocoPlant):
    """MuJoCo's free-joint state in Pinocchio's free-flyer layout (xyz + quat xyzw; local v)."""
    qpos, qvel = plant.data.qpos, plant.data.qvel
    quat = pin.Quaternion(qpos[3], qpos[4], qpos[5], qpos[6])  # w, x, y, z
    rot = quat.matrix()
    q = np.concatenate([qpos[:3], [quat.x, quat.y, quat.z, quat.w], qpos[7:]])
    v = np.concatenate([rot.T @ qvel[:3], qvel[3:6], qvel[6:]])
    return q, v


def test_free_drone_conserves_the_momentum_the_arm_exchanges_with_it(arm):
    """Hover off, no gravity: the arm's motion moves the drone so that the whole body's centre
    of mass stays put and its momentum stays zero (Pinocchio's centre of mass and centroidal
    momentum of the same bodies, evaluated on MuJoCo's states)."""
    drone = FlownDroneSpec("flown", hover=False)
    plant = MujocoPlant(arm, 0.3, 1.15, drone=drone)
    plant.model.opt.gravity[:] = 0.0
    plant.reset(Q0)
    mounted = mount_arm_on_drone(arm.with_payload(0.3, 1.15))
    model, data = mounted.model, mounted.model.createData()
    q, _ = _pinocchio_state(plant)
    com0 = pin.centerOfMass(model, data, q).copy()
    start = plant.base_pose()[:3].copy()
    worst_com, worst_momentum = 0.0, 0.0
    for k in range(50):
        t = 0.01 * k
        plant.advance(0.4 * np.sin(2 * np.pi * np.array([1.3, 0.9, 1.7]) * t + 0.3), 0.01)
        q, v = _pinocchio_state(plant)
        worst_com = max(worst_com, np.linalg.norm(pin.centerOfMass(model, data, q) - com0))
        h = pin.computeCentroidalMomentum(model, data, q, v)
        worst_momentum = max(worst_momentum, np.linalg.norm(h.linear), np.linalg.norm(h.angular))
    moved = np.linalg.norm(plant.base_pose()[:3] - start)
    assert moved > 1e-3                     # the arm's reaction moved the drone …
    assert worst_com < 1e-7                 # … exactly as the momentum exchange says
    assert worst_momentum < 1e-6


def test_hover_loop_holds_the_drone_and_the_arm_reaction_moves_it(arm):
    """With gravity and the hover loop, no gusts: an arm held still leaves the drone at its
    hover point; a swing of the arm displaces it (two-way coupling) and the loop brings it
    back within a millimetre."""
    plant = MujocoPlant(arm, 0.3, 1.15, drone=FlownDroneSpec("flown"))
    before = plant.base_poses_at([-0.1, 0.0])         # a pose sensor polled before the start
    plant.reset(Q0)
    np.testing.assert_allclose(before, [plant.base_pose()] * 2, atol=1e-12)
    hold = plant.holding_torque(Q0)
    hover = plant.base_pose()[:3].copy()
    for _ in range(100):
        plant.advance(hold, 0.01)
    assert np.linalg.norm(plant.base_pose()[:3] - hover) < 1e-6
    worst = 0.0
    for k in range(400):
        q, dq = plant.state()
        target = Q0 + (np.array([0.4, -0.3, 0.3]) if k < 100 else 0.0)
        plant.advance(hold + 40.0 * (target - q) - 4.0 * dq, 0.01)
        worst = max(worst, np.linalg.norm(plant.base_pose()[:3] - hover))
    assert worst > 1e-3
    assert np.linalg.norm(plant.base_pose()[:3] - hover) < 1e-3
    # the sensor's truth is the integrated pose
    assert np.allclose(plant.base_poses_at([plant.t_s])[0], plant.base_pose(), atol=1e-12)


@pytest.mark.parametrize("seed", [0, 1])
def test_hover_loop_holds_the_drone_in_gusts_within_its_closed_form_compliance(arm, seed):
    """3 s in real-world's gusts (σ_u 0.75 m/s), the arm held at Q0: the drone strays from its
    hover point by no more than 1.5 × the position loop's static compliance, max|F| / (m ω_p²)
    per axis (the impulse response of a ζ = 0.7 loop integrates to 1.09 / ω_p²), and tilts by
    no more than 1.5 × the tilt that turns the weight into the largest lateral gust force,
    atan(max|F_xy| / (m g)); the gusts do move it (> 1 mm). A drone that falls, drifts or
    tumbles fails, whatever computes its wrench."""
    spec = FlownDroneSpec("flown", gusts=GustSpec(0.75, 1.0, 0.5))
    plant = MujocoPlant(arm, 0.3, 1.15, drone=spec, gust_seed=seed)
    plant.reset(Q0)
    hold, hover = plant.holding_torque(Q0), plant.base_pose()[:3].copy()
    mass = float(plant.model.body_subtreemass[plant.built.drone_body_id])
    worst_z = worst_xy = worst_tilt = 0.0
    for _ in range(300):
        q, dq = plant.state()
        plant.advance(hold + 40.0 * (Q0 - q) - 4.0 * dq, 0.01)
        pose = plant.base_pose()
        x, y = pose[3], pose[4]
        worst_tilt = max(worst_tilt, np.arccos(np.clip(1.0 - 2.0 * (x * x + y * y), -1, 1)))
        worst_z = max(worst_z, abs(pose[2] - hover[2]))
        worst_xy = max(worst_xy, np.linalg.norm(pose[:2] - hover[:2]))
    force = plant.gusts.force(np.linspace(0.0, plant.t_s, 3001))
    compliance = 1.0 / (mass * (2 * np.pi * spec.position_hz) ** 2)     # [m/N]
    lateral = np.linalg.norm(force[:, :2], axis=1).max()
    assert worst_z < 1.5 * np.abs(force[:, 2]).max() * compliance
    assert 1e-3 < worst_xy < 1.5 * lateral * compliance
    assert worst_tilt < 1.5 * np.arctan(lateral / (mass * arm.description.gravity_m_s2))


def test_gusts_have_the_stated_dryden_intensity_and_spectrum():
    """Over 2,000 time constants: the gust speed's σ is σ_u (±10 %), its autocorrelation at
    one time constant e⁻¹ (±0.08), its one-sided PSD at low frequency 4 σ_u² T_g (±35 %), and
    the force is the drag coefficient times the speed."""
    from scipy.signal import welch
    spec = GustSpec(sigma_m_s=1.5, time_constant_s=0.5, drag_n_s_m=0.4)
    gusts = DrydenGusts(spec, 1e-3, [7, 3])
    dt = 0.01
    t = np.arange(0.0, 1000.0, dt)
    u = gusts.speed(t)
    assert np.allclose(np.std(u, axis=0), 1.5, rtol=0.10)
    lag = int(round(0.5 / dt))
    for axis in range(3):
        x = u[:, axis] - u[:, axis].mean()
        rho = np.dot(x[:-lag], x[lag:]) / np.dot(x, x)
        assert abs(rho - np.exp(-1.0)) < 0.08
    f, psd = welch(u[:, 0], fs=1.0 / dt, nperseg=8192)
    low = (f > 0.01) & (f < 0.05)
    expected = 4 * 1.5 ** 2 * 0.5 / (1 + (2 * np.pi * f[low] * 0.5) ** 2)
    assert np.allclose(np.median(psd[low] / expected), 1.0, atol=0.35)
    assert np.allclose(gusts.force(t[:50]), 0.4 * u[:50], atol=1e-12)


def test_gusts_are_one_stream_whatever_times_are_asked():
    """The realisation depends on the seed, not on how the plant asks for it."""
    spec = GustSpec(1.0, 0.3)
    a, b = DrydenGusts(spec, 1e-3, 5), DrydenGusts(spec, 1e-3, 5)
    t = np.linspace(0.0, 9.0, 901)
    whole = a.speed(t)
    parts = np.vstack([b.speed(t[i:i + 100]) for i in range(0, 901, 100)])
    assert np.array_equal(whole, parts)


def _flown(scenario):
    return dataclasses.replace(scenario, sway=(), drone=FlownDroneSpec(
        "flown", gusts=GustSpec(1.0)), plant=dataclasses.replace(scenario.plant, engine="mujoco"))


def test_scenario_flown_drone_plant_and_training_key(arm, tmp_path):
    """A flown drone builds a MuJoCo plant whose base is flown; it is evaluation only: its
    training scenario is the prescribed one, whose key the flown scenario's training shares."""
    std = load_scenario("standard")
    flown = _flown(std)
    plant = make_plant(flown, 0, arm)
    assert plant.drone is not None and plant.gusts is not None
    assert "flown" in plant.info()["base"]
    trained = training_scenario(flown)
    assert trained.drone == FlownDroneSpec()
    assert scenario_hash(trained) == scenario_hash(training_scenario(
        dataclasses.replace(flown, drone=FlownDroneSpec())))
    assert scenario_hash(flown) != scenario_hash(dataclasses.replace(flown, drone=FlownDroneSpec()))


@pytest.mark.parametrize("drone, field", [
    ({"drone.model": "flown"}, "drone.model"),                    # needs MuJoCo
    ({"drone.model": "floating"}, "drone.model"),
    ({"drone.model": "flown", "drone.gusts.sigma_m_s": -1.0}, "drone.gusts.sigma_m_s"),
])
def test_scenario_refuses_bad_drone_tables(tmp_path, drone, field):
    """A bad [drone] names its field."""
    path = edited_toml("standard", {}, tmp_path / "s.toml", added=drone)
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        load_scenario(path)


def test_scenario_refuses_a_flown_drone_with_sway(tmp_path):
    """[[sway]] prescribes the drone: with model = "flown" it is an error naming drone.model."""
    path = edited_toml("standard", {}, tmp_path / "s.toml",
                       added={"plant.engine": "mujoco", "drone.model": "flown"})
    with pytest.raises(ConfigError, match=r"drone\.model.*sway"):
        load_scenario(path)
