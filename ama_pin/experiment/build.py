"""Build the plant and the simulated backend of a scenario for one seed.

The seed fixes the wind phases (``numpy.random.default_rng([seed, 1])``), the sway phases
(``default_rng([seed, 2])``), a flown drone's gusts (``default_rng([seed, 3])``) and the
encoder-noise samples (the backend's ``default_rng(seed)``):
separate streams, so changing one effect of a scenario does not reshuffle the others.
"""

from __future__ import annotations

import numpy as np

from ama_pin.control.state_estimator import SensorNoise
from ama_pin.core.errors import ConfigError
from ama_pin.core.resources import DEFAULT_MOTORS
from ama_pin.core.signals import quantum
from ama_pin.hardware.motors import load_motors
from ama_pin.model.robot import Arm, load_arm
from ama_pin.experiment.scenario import Scenario
from ama_pin.sim.actuator import Actuator
from ama_pin.sim.backend import EncoderNoise, SimBackend
from ama_pin.sim.sensor import (POSITION_BITS, VELOCITY_BITS, IdealSensor, MitSensor,
                                MotorChannel)
from ama_pin.sim.base_motion import StaticBase, SwayComponent, SwayingBase
from ama_pin.sim.coupling import HoverLoopGains
from ama_pin.sim.disturbance import JointFriction, SinusoidalTorques
from ama_pin.sim.friction import StribeckFriction
from ama_pin.sim.mujoco_plant import make_mujoco_plant
from ama_pin.sim.plant import Plant
from ama_pin.sim.velocity_sensor import DifferencedVelocity

WIND_STREAM, SWAY_STREAM, GUST_STREAM = 1, 2, 3


def _rng(seed: int, stream: int) -> np.random.Generator:
    return np.random.default_rng([int(seed), stream])


def make_wind(scenario: Scenario, seed: int, n_joints: int = 3) -> SinusoidalTorques | None:
    """The scenario's joint wind torques with phases from ``seed`` (None without wind)."""
    if not scenario.wind:
        return None
    return SinusoidalTorques.seeded([w.amplitude_nm for w in scenario.wind],
                                    [w.frequency_hz for w in scenario.wind], n_joints,
                                    _rng(seed, WIND_STREAM))


def make_base_motion(scenario: Scenario, seed: int):
    """The scenario's drone sway with phases from ``seed`` (a static base without sway)."""
    if not scenario.sway:
        return StaticBase()
    phases = _rng(seed, SWAY_STREAM).uniform(0.0, 2.0 * np.pi, size=len(scenario.sway))
    return SwayingBase(tuple(SwayComponent(s.axis, s.amplitude, s.frequency_hz, float(p))
                             for s, p in zip(scenario.sway, phases)))


def make_plant(scenario: Scenario, seed: int, arm: Arm | None = None) -> Plant:
    """The plant of ``scenario`` (engine, true arm, payload, masses, friction, wind, sway) for
    ``seed``; ``arm`` is the controllers' arm, the plant's unless ``[plant] description``."""
    spec = scenario.plant
    if scenario.drone.flown and spec.engine != "mujoco":
        raise ConfigError("drone.model", '"flown" needs [plant] engine = "mujoco"', "scenario")
    arm = load_arm(spec.description) if spec.description else (arm or load_arm())
    fs = spec.friction
    friction = (JointFriction(fs.viscous_nm_s_rad, fs.coulomb_nm, fs.coulomb_smoothing_rad_s)
                if fs.model == "tanh" else
                StribeckFriction(fs.viscous_nm_s_rad, fs.coulomb_nm, fs.static_nm,
                                 fs.stribeck_velocity_rad_s, fs.coulomb_smoothing_rad_s))
    if spec.engine == "mujoco":
        return make_mujoco_plant(arm, spec, friction, make_wind(scenario, seed, arm.model.nv),
                                 make_base_motion(scenario, seed), scenario.drone,
                                 [int(seed), GUST_STREAM])
    return Plant(arm, spec.payload_kg, spec.link_mass_scale, friction,
                 make_wind(scenario, seed, arm.model.nv), make_base_motion(scenario, seed),
                 spec.step_s, HoverLoopGains() if spec.two_way_coupling else None)


def make_sensor(scenario: Scenario):
    """The scenario's simulated sensor: ideal, or the MIT-mode motors of its motors file; with
    ``velocity = "difference"`` its velocity is Δq/T of the encoder."""
    spec = scenario.sensor
    if spec.model == "ideal" and spec.velocity == "measured":
        return IdealSensor()
    config = load_motors(spec.motors or DEFAULT_MOTORS)
    channels = [MotorChannel(m.direction * m.gear_ratio, m.zero_offset_rad, m.ranges.position_rad,
                             m.ranges.velocity_rad_s, m.ranges.torque_nm) for m in config.motors]
    sensor = (IdealSensor() if spec.model == "ideal"
              else MitSensor(channels, spec.velocity_filter_hz, spec.torque_filter_hz))
    return DifferencedVelocity(sensor, channels) if spec.velocity == "difference" else sensor


def sensor_noise(scenario: Scenario, backend=None) -> SensorNoise | None:
    """What the joint-state estimator knows of the sensor: the quantisation steps of the motors
    (the backend's motors file on CAN, else the scenario's ``[sensor]``; none for the ideal
    sensor), the scenario's ``[noise]`` and the velocity filter's bandwidth; None when nothing
    is quantised and there is no noise (the estimator then refuses: it has nothing to filter)."""
    spec, noise = scenario.sensor, scenario.noise
    motors = None if backend is None else backend.motors
    if motors is None and (spec.model == "mit" or spec.velocity == "difference"):
        motors = load_motors(spec.motors or DEFAULT_MOTORS).motors
    if motors is not None:
        q_steps = [quantum(*m.ranges.position_rad, POSITION_BITS) / m.gear_ratio for m in motors]
        v_steps = [quantum(*m.ranges.velocity_rad_s, VELOCITY_BITS) / m.gear_ratio
                   for m in motors]
    else:
        q_steps = v_steps = [0.0, 0.0, 0.0]
    if spec.velocity == "difference":
        return differenced_velocity_noise(q_steps, noise.q_sigma_rad, scenario.control_period_s)
    if min(q_steps) == 0.0 and noise.q_sigma_rad == 0.0 or (min(v_steps) == 0.0
                                                          and noise.dq_sigma_rad_s == 0.0):
        return None
    return SensorNoise.of_sensor(q_steps, v_steps, noise.q_sigma_rad, noise.dq_sigma_rad_s,
                                 spec.velocity_filter_hz)


def differenced_velocity_noise(q_steps_rad, q_sigma_rad: float, dt_s: float) -> SensorNoise:
    """What the estimator knows of a Δq/T velocity: the position's σ² = Δq²/12 + σ_q² per joint
    (quantum Δq [rad], encoder noise σ_q [rad]) and the difference's σ_v = √2 σ_q,total / T
    [rad/s] (two independent position errors over one period T [s]; the correlation of
    successive differences is not modelled, which over-weights the velocity slightly)."""
    q_sigma = [float(np.sqrt(s * s / 12.0 + q_sigma_rad ** 2)) for s in q_steps_rad]
    return SensorNoise(tuple(q_sigma), tuple(np.sqrt(2.0) * s / dt_s for s in q_sigma))


def make_sim_backend(scenario: Scenario, plant: Plant, seed: int) -> SimBackend:
    """The simulated backend on ``plant`` with the scenario's encoder noise, input delay, torque
    gain, current-loop lag and sensor."""
    noise = EncoderNoise(scenario.noise.q_sigma_rad, scenario.noise.dq_sigma_rad_s)
    actuator = Actuator(scenario.control_period_s, scenario.plant.input_delay_s,
                        scenario.plant.torque_gain, scenario.plant.actuator_lag_s,
                        scenario.plant.step_s)
    return SimBackend(plant, scenario.control_period_s, noise, seed=int(seed), actuator=actuator,
                      sensor=make_sensor(scenario))
