"""A run resolved once: :class:`RunSetup`, and the rules that derive its parts from a scenario.

Every part a run needs — the arm, the controller settings and model, the joint reference, the
plant and the backend, the drone-pose tracker, the start torque and the learned parts — is
decided here, once, by :func:`resolve_setup` (the learned parts given) or
:func:`ama_pin.experiment.assemble.assemble` (the learned parts found or trained first). The loop
(:func:`ama_pin.experiment.episode.run_episode`), the metrics, the records and the CLI read the
:class:`RunSetup` and never re-derive it.

The seed fixes, on separate streams so that changing one effect of a scenario does not reshuffle
the others: the wind phases (``numpy.random.default_rng([seed, 1])``), the sway phases
(``[seed, 2]``), the simulated pose sensor's noise (``[seed, 3]``), a flown drone's gusts
(``[seed, 4]``), the motors' dropped replies (``[seed, 5]``) and the encoder-noise samples (the backend's ``default_rng(seed)``).
"""

from __future__ import annotations

from dataclasses import dataclass, fields, is_dataclass, replace
from typing import Callable, Union

import numpy as np

from ama_pin.control.base_estimator import BaseEstimatorSettings, BaseStateEstimator, BaseTracker
from ama_pin.control.compensator import Compensator
from ama_pin.control.factory import COMPENSATED, CONTROLLERS, default_settings, make_controller
from ama_pin.control.guard import QpFailureGuard
from ama_pin.control.settings import ControllerSettings, for_control_period, run_settings
from ama_pin.control.state_estimator import SensorNoise
from ama_pin.core.errors import ConfigError
from ama_pin.core.protocols import Backend, Controller, JointReference, PoseSource
from ama_pin.core.resources import DEFAULT_MOTORS
from ama_pin.core.signals import quantum
from ama_pin.core.threads import limit_blas_threads
from ama_pin.experiment.pacing import RealtimeBackend
from ama_pin.experiment.scenario import Scenario
from ama_pin.hardware.motors import load_motors
from ama_pin.model.dynamics import Dynamics, FullDynamics, NominalDynamics, VerticalNominalDynamics
from ama_pin.model.robot import Arm, load_arm
from ama_pin.planning.base_prediction import FittedOscillatorPrediction
from ama_pin.planning.ik.rbf_ik import RBFIK
from ama_pin.planning.ik.store import ik_networks
from ama_pin.planning.reference import DEFAULT_BRANCH, make_joint_reference, sample_checked_path
from ama_pin.planning.world_reference import WorldFixedReference, world_path_from_base
from ama_pin.sim.actuator import Actuator
from ama_pin.sim.backend import EncoderNoise, SimBackend
from ama_pin.sim.base_motion import StaticBase, SwayComponent, SwayingBase
from ama_pin.sim.coupling import HoverLoopGains
from ama_pin.sim.disturbance import JointFriction, SinusoidalTorques
from ama_pin.sim.friction import StribeckFriction
from ama_pin.sim.mujoco_plant import make_mujoco_plant
from ama_pin.sim.plant import Plant
from ama_pin.sim.pose_sensor import SimulatedPoseSensor
from ama_pin.sim.sensor import POSITION_BITS, VELOCITY_BITS, IdealSensor, MitSensor, MotorChannel
from ama_pin.sim.velocity_sensor import DifferencedVelocity

__all__ = ["RunSetup", "BackendFactory", "make_wind", "make_base_motion", "make_plant",
           "make_sensor", "sensor_noise", "differenced_velocity_noise", "make_sim_backend",
           "resolve_setup", "resolve_settings", "scenario_arm", "check_path", "make_reference",
           "make_world_reference", "make_base_tracker", "controller_dynamics",
           "controller_settings", "hold_dynamics", "start_torque", "planning_torque_limit_nm",
           "check_holding_torque", "check_controller"]

WIND_STREAM, SWAY_STREAM, POSE_SENSOR_STREAM, GUST_STREAM, REPLY_DROP_STREAM = 1, 2, 3, 4, 5
"""Seed streams of the wind phases, the sway phases, the pose sensor's noise, the gusts and the
dropped replies."""


BackendFactory = Callable[[Union[Plant, None], Arm], Backend]
"""Builds a run's backend from the plant the run resolved (None on real motors) and its arm:
how a caller hands over a backend that needs the simulated plant (the motor emulator's)."""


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
    gain, current-loop lag, torque ripple, sensor and dropped replies."""
    noise = EncoderNoise(scenario.noise.q_sigma_rad, scenario.noise.dq_sigma_rad_s)
    spec = scenario.plant
    actuator = Actuator(scenario.control_period_s, spec.input_delay_s, spec.torque_gain,
                        spec.actuator_lag_s, spec.step_s, spec.actuator_ripple_fraction,
                        spec.actuator_ripple_periods_per_rev)
    return SimBackend(plant, scenario.control_period_s, noise, seed=int(seed), actuator=actuator,
                      sensor=make_sensor(scenario), reply_drop=scenario.sensor.reply_drop,
                      drop_seed=[int(seed), REPLY_DROP_STREAM])


@dataclass(frozen=True)
class RunSetup:
    """Everything one run needs, resolved once (:func:`resolve_setup`).

    Attributes:
        scenario: the scenario run.
        controller: the controller's name (a peer's own name when ``controller_object`` runs).
        seed: the disturbance seed (wind and sway phases, encoder noise).
        arm: the arm (its geometry for the wrist trace, its limits for the figures).
        settings: the controller settings, their torque limit already the smaller of the
            controllers' and the backend's.
        dynamics: the controllers' model.
        reference: the joint reference tracked (a world-fixed one is re-planned every step).
        plant: the simulated plant the backend moves (None on real motors).
        backend: what the loop talks to, told the run's hold model and limits.
        simulated: whether the backend is the scenario's own simulator on ``plant``.
        tracker: the drone-pose measurement (None when the run measures no pose).
        tau_start_nm: u(−1), the torque held before the first step (3,) [N·m].
        hold_dynamics: the gravity model the backend holds the arm with (the start's hold on
            motors, the damped stop, the guards; :func:`hold_dynamics`, or the scenario's plant
            model for an emulated arm).
        sensor_noise: what the joint-state estimator knows of the sensor (None: nothing to
            filter; :func:`sensor_noise`).
        compensator: the learned compensator of a compensated controller (else None).
        controller_object: the controller the loop runs: the named one built on ``dynamics``,
            ``settings``, ``compensator`` and ``sensor_noise`` (behind the QP-failure guard on
            a backend that asks for one), or the ready one the caller gave. Like the backend it
            holds a run's state: a setup is run once.
    """

    scenario: Scenario
    controller: str
    seed: int
    arm: Arm
    settings: ControllerSettings
    dynamics: Dynamics
    reference: JointReference
    plant: Plant | None
    backend: Backend
    simulated: bool
    tracker: BaseTracker | None
    tau_start_nm: np.ndarray
    hold_dynamics: Dynamics | None = None
    sensor_noise: SensorNoise | None = None
    compensator: Compensator | None = None
    controller_object: Controller | None = None


def resolve_setup(scenario: Scenario, controller: str, seed: int, arm: Arm,
                  settings: ControllerSettings, compensator: Compensator | None = None, *,
                  backend: Backend | BackendFactory | None = None,
                  plant: Plant | None | bool = None,
                  wrap_backend: Callable[[Backend], Backend] | None = None,
                  realtime: bool = False,
                  pose_source: PoseSource | None = None,
                  reference: JointReference | None = None,
                  controller_object: Controller | None = None,
                  train: bool = True, quiet: bool = False, ik: RBFIK | None = None) -> RunSetup:
    """The :class:`RunSetup` of ``controller`` on ``scenario`` with the learned parts given.

    Args:
        scenario: the scenario (:func:`~ama_pin.experiment.scenario.load_scenario`).
        controller: a name of :data:`~ama_pin.control.factory.CONTROLLERS`.
        seed: wind/sway phases and encoder noise.
        arm: the arm.
        settings: the controller settings (:func:`resolve_settings`).
        compensator: the compensator of a compensated controller.
        backend: None (the scenario's simulator on the plant), a backend (e.g. real CAN
            motors), or a :data:`BackendFactory` called with the plant (the motor emulator's).
        plant: the plant (None: built from the scenario and seed when the run is simulated or
            the backend is a factory; False: none, real motors). With a backend and no plant
            the start torque is the controller model's gravity.
        wrap_backend: wraps the backend before the run (e.g. a stand-in sensor).
        realtime: pace the backend to the wall clock
            (:class:`~ama_pin.experiment.pacing.RealtimeBackend`; what is seen live is what
            would happen on the arm).
        pose_source: where the drone poses come from (default: the scenario's simulated
            ``[pose_sensor]`` on the plant, if it has one).
        reference: a joint reference in place of the scenario's path (an excitation; base
            frame).
        controller_object: a ready controller run in place of the named one (a peer in a
            benchmark; its ``name``, if it has one, names the run); ``settings`` still give
            the loop's limits.
        ik: the arm's IK networks (None: found now, :func:`~ama_pin.planning.ik.store.ik_networks`).
        train: train the arm's IK networks if none are given or stored (else a ConfigError).
        quiet: no progress bar while training them.

    Raises:
        ConfigError: unknown controller, no compensator for a compensated controller, a
            world-fixed reference without a pose, an unreachable reference, a start pose whose
            holding torque exceeds a limit, settings the controller refuses.
    """
    check_controller(controller)
    simulated = backend is None
    if plant is False:
        plant = None
    elif plant is None and (simulated or (callable(backend) and not isinstance(backend, Backend))):
        plant = make_plant(scenario, seed, arm)
    if simulated:
        backend = make_sim_backend(scenario, plant, seed)
    elif not isinstance(backend, Backend):
        backend = backend(plant, arm)
    dynamics = controller_dynamics(scenario, arm)
    tracker = make_base_tracker(scenario, plant, seed, pose_source)
    if reference is None and scenario.reference.frame == "world":
        if tracker is None:
            raise ConfigError("reference.frame", "a world-fixed reference needs the drone's pose "
                              "(a [pose_sensor] on a simulated plant, or a pose source)", "scenario")
        horizon = run_settings(settings, controller).mpc.prediction_steps
        reference = make_world_reference(scenario, arm, horizon + 1,
                                         ik or ik_networks(arm, train=train, quiet=quiet))
        tracker.reset()
        reference.update(0, tracker.at(0.0))   # the start pose: the plan from the pose at t = 0
        if simulated:   # the arm was holding its start point in the world before t = 0
            backend.start_velocity_rad_s = reference.dq_rad_s[0].copy()
    elif reference is None:
        reference = make_reference(scenario, arm, ik=ik, train=train, quiet=quiet)
    if wrap_backend is not None:
        backend = wrap_backend(backend)
    if realtime:
        backend = RealtimeBackend(backend)
    limit_nm = planning_torque_limit_nm(settings, backend)  # decided at load, planned within
    holding = hold_dynamics(scenario, arm, dynamics)
    u_start = start_torque(scenario, plant, dynamics if plant is not None else holding,
                           reference.q_rad[0])
    check_holding_torque(u_start, limit_nm, settings, backend)
    if limit_nm < settings.limits.torque_limit_nm:
        settings = replace(settings, limits=replace(settings.limits, torque_limit_nm=limit_nm))
    if plant is not None and not simulated:  # an emulated arm: its model is the scenario's plant
        spec = scenario.plant
        holding = FullDynamics(arm.with_payload(spec.payload_kg, spec.link_mass_scale),
                               name="the scenario's plant model (emulated arm)")
    if controller in COMPENSATED and compensator is None and controller_object is None:
        raise ConfigError("compensator", f"{controller} needs a compensator (assemble finds "
                          "or trains it)", "argument")
    # the backend told its run: the start's hold, the damped stop and the host-side guards
    backend.set_gravity_model(holding.gravity, holding.name)
    backend.set_run_limits(reference.q_rad, *arm.position_limits_rad, arm.velocity_limit_rad_s)
    noise = sensor_noise(scenario, backend)
    if controller_object is not None:
        controller = getattr(controller_object, "name", controller)
    else:
        with limit_blas_threads(1):  # the controller's matrices: the same bits every run
            controller_object = make_controller(controller, dynamics, arm, settings,
                                                compensator, noise)
        if backend.qp_failure_limit is not None:  # on hardware, repeated QP failures stop it
            controller_object = QpFailureGuard(controller_object, backend.qp_failure_limit)
    u_start = np.array(u_start, float)
    u_start.setflags(write=False)
    return RunSetup(scenario, controller, int(seed), arm, settings, dynamics, reference, plant,
                    backend, simulated, tracker, u_start, holding, noise,
                    compensator if controller in COMPENSATED else None, controller_object)


def scenario_arm(scenario: Scenario) -> Arm:
    """The arm a scenario names (``[arm] description``), else the package's default arm."""
    return load_arm(scenario.arm_description or None)


def check_path(scenario: Scenario, arm: Arm) -> None:
    """Refuse a path the arm cannot follow (its geometry: reach, clearance), before anything is
    trained for it.

    Raises:
        ConfigError: an unreachable or obstructed path.
    """
    ref = scenario.reference
    sample_checked_path(np.array(ref.control_points_m), ref.duration_s, scenario.control_period_s,
                        arm.geometry)


_REFERENCES: dict[tuple, tuple[RBFIK, JointReference]] = {}
"""The joint references made (by path, timing, branch and arm file), with the IK they used."""


def make_reference(scenario: Scenario, arm: Arm | None = None, *, ik: RBFIK | None = None,
                   train: bool = True, quiet: bool = False) -> JointReference:
    """The scenario's joint reference on ``arm`` (default: the scenario's): the planner's
    ``make_joint_reference`` with the arm's IK networks ``ik`` (None: the path checked first,
    :func:`check_path`, then the networks found or trained now, unless ``train`` is False: then
    a missing training is a ConfigError); made once per path, timing and arm, read-only
    arrays."""
    arm = arm or scenario_arm(scenario)
    if ik is None:
        check_path(scenario, arm)   # geometry first: before any training
        ik = ik_networks(arm, train=train, quiet=quiet)
    ref = scenario.reference
    key = (ref.control_points_m, ref.duration_s, scenario.control_period_s, ref.branch,
           str(arm.description.source))
    made = _REFERENCES.get(key)
    if made is None or made[0] is not ik:
        if len(_REFERENCES) >= 8:
            _REFERENCES.pop(next(iter(_REFERENCES)))
        with limit_blas_threads(1):  # the IK's sums in one order: the same bits every run
            made = _REFERENCES[key] = (ik, make_joint_reference(
                np.array(ref.control_points_m), ref.duration_s, scenario.control_period_s,
                branch=None if ref.branch == "auto" else ref.branch, arm=arm, modules=ik))
    return made[1]


def make_world_reference(scenario: Scenario, arm: Arm, horizon_steps: int,
                         ik: RBFIK) -> WorldFixedReference:
    """The scenario's path fixed in the world (its control points are the arm-base coordinates
    at hover), re-planned from the measured base over ``horizon_steps`` rows per step with the
    arm's IK networks ``ik``."""
    ref = scenario.reference
    branch = DEFAULT_BRANCH if ref.branch == "auto" else ref.branch
    points = world_path_from_base(np.array(ref.control_points_m))
    prediction = FittedOscillatorPrediction(rate_filter_hz=ref.base_rate_filter_hz)
    return WorldFixedReference(arm, points, ref.duration_s, scenario.control_period_s, branch,
                               ik, horizon_steps, prediction=prediction,
                               base_rates=ref.base_rates)


def make_base_tracker(scenario: Scenario, plant: Plant | None, seed: int,
                      source: PoseSource | None = None) -> BaseTracker | None:
    """The drone-pose measurement of a run: ``source`` (hardware, a file) or the scenario's
    simulated sensor on the plant's true base; None when the scenario measures no pose."""
    spec = scenario.pose_sensor
    if source is None:
        if spec is None or plant is None:
            return None
        source = SimulatedPoseSensor(plant.base_poses_at, spec,
                                     seed=np.random.SeedSequence([int(seed), POSE_SENSOR_STREAM])
                                     .generate_state(1)[0])
    settings = BaseEstimatorSettings() if spec is None else BaseEstimatorSettings(
        position_sigma_m=spec.position_sigma_m, attitude_sigma_rad=spec.attitude_sigma_rad)
    return BaseTracker(source, BaseStateEstimator(settings))


def controller_dynamics(scenario: Scenario, arm: Arm) -> Dynamics:
    """The controllers' model of the scenario's ``[controller] model`` (:func:`model_dynamics`)."""
    return model_dynamics(scenario.controller.model, arm,
                          scenario.controller.identified_description,
                          scenario.source or "scenario")


def model_dynamics(model: str, arm: Arm, identified_description: str = "",
                   source: str = "argument") -> Dynamics:
    """The one rule from a model choice to the controllers' dynamics: the paper's nominal
    model (either reading of its angles), the full model of the nominal arm, or the full model
    of an identified arm description (which must share the arm's kinematics).

    Args:
        model: "nominal", "nominal-vertical", "full" or "identified"
            (:func:`~ama_pin.experiment.scenario.controller_model_choice` maps a path to it).
        identified_description: the description's file, with ``model = "identified"``.

    Raises:
        ConfigError: an identified description of other kinematics.
    """
    if model == "full":
        return FullDynamics(arm.model, name="full")
    if model == "nominal-vertical":
        return VerticalNominalDynamics.from_description(arm.description)
    if model == "identified":
        identified = load_arm(identified_description)
        if identified.geometry != arm.geometry or (identified.description.locked_joints_rad
                                                   != arm.description.locked_joints_rad):
            raise ConfigError("controller.identified_description", "the identified description's "
                              "kinematics differ from the run's arm", source)
        return FullDynamics(identified.model, name="identified")
    return NominalDynamics.from_description(arm.description)


def resolve_settings(scenario: Scenario, arm: Arm, settings: ControllerSettings | None = None,
                     kernel: str | None = None) -> ControllerSettings:
    """The controller settings of a run, resolved once: ``settings`` (the caller's, e.g. tuned)
    or the scenario's on ``arm`` (:func:`controller_settings`), with the control step ``kernel``
    ("python", "compiled", "auto") in place of theirs when given. Every part of the library
    that needs a run's settings gets them here or from its :class:`RunSetup`."""
    settings = settings if settings is not None else controller_settings(scenario, arm)
    return settings if kernel is None else replace(settings, kernel=kernel)


def controller_settings(scenario: Scenario, arm: Arm) -> ControllerSettings:
    """The default settings carried to the scenario's control period
    (:func:`~ama_pin.control.settings.for_control_period`: horizon and blocks in time, slew
    limit as a rate, Q and R per second, NLMS gain per second), with the scenario's
    ``[controller.settings]`` overrides applied (in the scenario's own steps), and the online
    gain 0 (the shared one and every own one) when ``[controller] online_learning = false``, and
    the joint-state estimator of ``[controller] state_estimator``."""

    settings = for_control_period(default_settings(arm), scenario.control_period_s)
    if scenario.controller.state_estimator != "none":
        settings = replace(settings, state_estimator=replace(
            settings.state_estimator, kind=scenario.controller.state_estimator))
    for key, value in scenario.controller.settings:
        settings = _replace_dotted(settings, key.split("."), value, key)
    if not scenario.controller.online_learning:  # pre-trained weights frozen
        settings = replace(settings, compensator=replace(settings.compensator, online_gain=0.0),
                           **{name: replace(getattr(settings, name), online_gain=0.0)
                              for name in ("mpc_rbf", "mpc_rbf_dob", "ctc_rbf")})
    return settings


def _replace_dotted(obj, path: list[str], value, key: str):
    """``obj`` with the field at ``path`` set to ``value`` (nested dataclasses rebuilt)."""
    field = f"controller.settings.{key}"
    names = {f.name for f in fields(obj)} if is_dataclass(obj) else set()
    if path[0] not in names:
        raise ConfigError(field, f"unknown setting (expected one of: {', '.join(sorted(names))})",
                          "scenario")
    current = getattr(obj, path[0])
    if len(path) > 1:
        return replace(obj, **{path[0]: _replace_dotted(current, path[1:], value, key)})
    return replace(obj, **{path[0]: _coerce(current, value, field)})


def _coerce(current, value, field: str):
    """``value`` in the type of the default ``current`` (int → float, lists of numbers)."""
    def number(x):
        return isinstance(x, (int, float)) and not isinstance(x, bool)

    if isinstance(current, float) and number(value):
        return float(value)
    if isinstance(current, tuple) and isinstance(value, tuple) and all(map(number, value)):
        return tuple(float(v) if any(isinstance(c, float) for c in current) else v for v in value)
    if type(value) is type(current) and not is_dataclass(current):
        return value
    raise ConfigError(field, f"expected a value like {current!r}, got {value!r}", "scenario")


def hold_dynamics(scenario: Scenario, arm: Arm, dynamics: Dynamics) -> Dynamics:
    """The gravity model that holds real motors at the start: the controller's model when it
    is the identified arm (or the full one), or when the scenario asks for the controller
    model's gravity by name (``start_torque = "nominal-gravity"``), else the full model of the
    arm description — never the paper's nominal model by default. (An emulated arm is held
    with the scenario's plant model, which is its truth.)"""
    if scenario.controller.model in ("identified", "full") or (
            scenario.controller.start_torque == "nominal-gravity"):
        return dynamics
    return FullDynamics(arm.model, name="full model of the arm description")


def start_torque(scenario: Scenario, plant: Plant | None, dynamics: Dynamics,
                 q0: np.ndarray) -> np.ndarray:
    """u(−1): the true holding torque of the loaded plant, or the gravity of ``dynamics``
    (asked for by the scenario; on real motors ``dynamics`` is :func:`hold_dynamics`)."""
    if scenario.controller.start_torque == "nominal-gravity" or plant is None:
        return np.asarray(dynamics.gravity(q0), float)
    return plant.holding_torque(q0)


def planning_torque_limit_nm(settings, backend: Backend) -> float:
    """One set of limits: the smaller of the controllers' (the arm's) torque limit and the
    backend's (the motors file's joint limits, which already include the gear ratio) [N·m]."""
    limit = float(settings.limits.torque_limit_nm)
    if backend.torque_limit_nm is not None:
        limit = min(limit, float(np.min(np.asarray(backend.torque_limit_nm, float))))
    return limit


def check_holding_torque(u_start: np.ndarray, limit_nm: float, settings, backend: Backend) -> None:
    """Refuse a run whose holding torque at the start pose already exceeds a limit.

    Raises:
        ConfigError: naming the joint, the torque and both limits (exit 2).
    """
    over = np.abs(u_start) > limit_nm + 1e-9
    if not np.any(over):
        return
    j = int(np.argmax(over))
    backend_limit = backend.torque_limit_nm
    motors = (f", motors file {float(np.asarray(backend_limit)[j]):g} N·m"
              if backend_limit is not None else "")
    raise ConfigError("torque_limit_nm",
                      f"joint {j + 1} needs {abs(u_start[j]):.3f} N·m to hold the start pose, "
                      f"above the torque limit {limit_nm:g} N·m (arm/controller "
                      f"{float(settings.limits.torque_limit_nm):g} N·m{motors}): the run would "
                      "saturate from the first step", backend.limits_source or "scenario")


def check_controller(controller: str) -> str:
    """``controller`` if it is one of :data:`~ama_pin.control.factory.CONTROLLERS`."""
    if controller not in CONTROLLERS:
        raise ConfigError("controller", f"unknown controller {controller!r}; expected one of "
                          f"{', '.join(CONTROLLERS)}", "argument")
    return controller
