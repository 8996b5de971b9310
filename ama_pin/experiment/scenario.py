"""Scenarios: typed TOML files that say everything a closed-loop run depends on.

A scenario fixes the reference (Bézier control points, duration, branch), the controllers' model,
the plant's model error (payload, link-mass scale), friction, wind, drone sway, encoder noise and
the start torque u(−1). Only the *phases* of the wind and sway and the noise samples come from the
run's seed. Built-ins live in ``ama_pin/data/scenarios/<name>.toml`` (``standard``, ``full-model``,
``stress``); docs/simulation.md writes them out in full.

Every value is checked (:class:`ama_pin.core.config.Fields`): a bad or unknown key raises
:class:`~ama_pin.core.errors.ConfigError` naming the field (CLI exit 2).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field, replace
from pathlib import Path

from ama_pin.control.settings import STATE_ESTIMATORS
from ama_pin.core.cache import file_sha256, sha256_of
from ama_pin.core.config import Fields, load_toml
from ama_pin.core.errors import ConfigError
from ama_pin.core.resources import SCENARIO_DIR, builtin_scenarios, resolve_relative
from ama_pin.model.kinematics import BRANCHES
from ama_pin.sim.base_motion import AXES, ROTATION_AXES
from ama_pin.sim.flown_drone import DRONE_MODELS, FlownDroneSpec, GustSpec
from ama_pin.sim.pose_sensor import PoseSensorSpec

BRANCH_CHOICES = ("auto", *BRANCHES)
MODEL_NAMES = ("nominal", "nominal-vertical", "full")
"""The controllers' models chosen by name; an identified description is chosen by its path."""
CONTROLLER_MODELS = (*MODEL_NAMES, "identified")
START_TORQUES = ("holding", "nominal-gravity")
SENSOR_MODELS = ("ideal", "mit")
SENSOR_VELOCITIES = ("measured", "difference")
REFERENCE_FRAMES = ("base", "world")
PLANT_ENGINES = ("pinocchio", "mujoco")
FRICTION_MODELS = ("tanh", "stribeck")



@dataclass(frozen=True)
class ReferenceSpec:
    """The wrist-centre path and its timing.

    Attributes:
        control_points_m: Bézier control points P0…Pn in the arm base frame [m].
        duration_s: duration of the path [s].
        branch: IK branch "LU"/"LD"/"RU"/"RD", or "auto" (elbow-up IK of P0, documented
            shoulder side: ``make_joint_reference(branch=None)``).
        frame: "base" — the path is fixed in the arm's base frame (the paper); "world" — the
            path is fixed in the world (the control points are the arm-base coordinates at
            hover) and re-planned each step from the measured drone pose
            (:mod:`ama_pin.planning.world_reference`).
        base_rates: world frame only: feed the base's measured velocity and acceleration
            forward into the reference's q̇, q̈ (false: its pose only).
        base_rate_filter_hz: world frame only: cut-off of a first-order low-pass on the
            measured base rates that start the horizon's prediction [Hz]; 0 = off (the
            default). With two-way coupling the arm's own reaction reaches those rates: the
            filter keeps that loop below the arm's bandwidth (docs/world-frame.md).
    """

    control_points_m: tuple[tuple[float, float, float], ...]
    duration_s: float
    branch: str = "auto"
    frame: str = "base"
    base_rates: bool = True
    base_rate_filter_hz: float = 0.0


@dataclass(frozen=True)
class ControllerSpec:
    """What the controllers know.

    Attributes:
        model: "nominal" (the paper's Eq. 8 with the description's nominal parameters, read
            literally on the joint angles), "nominal-vertical" (the same model in the paper's
            angle convention: each lump's angle from the vertical, docs/assumptions.md),
            "full" (Pinocchio model of the nominal arm: no payload, masses × 1) or
            "identified" (Pinocchio model of the arm description written by ``ama identify``).
        compensator: name of the pre-trained compensator weights
            (``ama_pin/data/compensator_<name>.npz``, trained on the built-in scenario ``<name>``).
        start_torque: u(−1): "holding" (the torque that truly holds the loaded plant at q0) or
            "nominal-gravity" (the controller model's gravity at q0).
        settings: overrides of the controller settings as (dotted field, value) pairs, e.g.
            ``("mpc.weight_du", (100.0, 100.0, 100.0))`` from ``[controller.settings.mpc]``.
        online_learning: False freezes the compensator's pre-trained weights (no online
            update); the disturbance observers still run.
        identified_description: with ``model = "identified"``, the identified arm description
            (``identified_description`` in the file, relative to the scenario file), else "".
        state_estimator: the joint-state estimator in front of the controllers: "none" (they
            see the measurement), "kalman" (:mod:`ama_pin.control.state_estimator`) or
            "kinematic" (:mod:`ama_pin.control.kinematic_filter`); their process noise in
            ``[controller.settings.state_estimator]``.
    """

    model: str = "nominal"
    compensator: str = "standard"
    start_torque: str = "holding"
    settings: tuple[tuple[str, object], ...] = ()
    online_learning: bool = True
    identified_description: str = ""
    state_estimator: str = "none"


@dataclass(frozen=True)
class FrictionSpec:
    """Joint friction of the plant, τ_f = b q̇ + c tanh(q̇/ε), or with ``model = "stribeck"``
    τ_f = b q̇ + [c + (s − c) exp(−(q̇/v_s)²)] tanh(q̇/ε) (:mod:`ama_pin.sim.friction`).

    Attributes:
        viscous_nm_s_rad: b [N·m·s/rad].
        coulomb_nm: c [N·m].
        coulomb_smoothing_rad_s: ε [rad/s].
        model: "tanh" (the default) or "stribeck".
        static_nm: s ≥ c, the breakaway level (stribeck only) [N·m].
        stribeck_velocity_rad_s: v_s > 0 (stribeck only) [rad/s].
    """

    viscous_nm_s_rad: float = 0.0
    coulomb_nm: float = 0.0
    coulomb_smoothing_rad_s: float = 0.01
    model: str = "tanh"
    static_nm: float = 0.0
    stribeck_velocity_rad_s: float = 0.1


@dataclass(frozen=True)
class PlantSpec:
    """The simulated arm.

    Attributes:
        payload_kg: point mass at the wrist centre [kg].
        link_mass_scale: factor on every link mass and inertia.
        friction: joint friction.
        step_s: integration step (RK4) [s].
        input_delay_s: the torque commanded at t reaches the joints at t + delay [s] (a
            transport/computation delay; the motors hold u(−1) until the first command arrives).
        torque_gain: the joints receive ``torque_gain`` × the commanded torque (an error of the
            motors' torque constant; 1 = exact).
        two_way_coupling: the arm's reaction wrench moves the drone, held by the drone's own
            pose loop (:mod:`ama_pin.sim.coupling`); false: the base motion is prescribed.
        engine: what integrates the plant: "pinocchio" (:mod:`ama_pin.sim.plant`) or "mujoco"
            (:mod:`ama_pin.sim.mujoco_plant`, an independent world). Evaluation only: a
            compensator is trained on the Pinocchio plant.
        description: the true arm's description file (resolved; relative to the scenario in
            the file), "" = the controllers' arm.
        actuator_lag_s: time constant of the motors' first-order current loop [s]
            (``[plant.actuator] lag_s``; 0 = none; evaluation only, like the input delay).
        actuator_ripple_fraction: relative amplitude a of the motors' position-dependent torque
            ripple, τ·(1 + a·sin(n·q)) (``[plant.actuator] ripple_fraction``; 0 = none;
            evaluation only).
        actuator_ripple_periods_per_rev: n, the ripple's periods per joint revolution, after
            the gear (``[plant.actuator] ripple_periods_per_rev``; k per rotor revolution
            behind a gear of ratio r is n = k·r).
    """

    payload_kg: float = 0.0
    link_mass_scale: float = 1.0
    friction: FrictionSpec = field(default_factory=FrictionSpec)
    step_s: float = 0.001
    two_way_coupling: bool = False
    input_delay_s: float = 0.0
    torque_gain: float = 1.0
    engine: str = "pinocchio"
    description: str = ""
    actuator_lag_s: float = 0.0
    actuator_ripple_fraction: float = 0.0
    actuator_ripple_periods_per_rev: float = 0.0


@dataclass(frozen=True)
class WindComponent:
    """One sinusoid of the joint wind torque, A·sin(2π f t + φ_i) on every joint i (φ_i seeded).

    Attributes:
        amplitude_nm: A [N·m].
        frequency_hz: f [Hz].
    """

    amplitude_nm: float
    frequency_hz: float


@dataclass(frozen=True)
class SwaySpec:
    """One sinusoid of the drone base motion, A·sin(2π f t + φ) (φ seeded).

    Attributes:
        axis: "roll", "pitch", "yaw" (base frame, ZYX Euler) or "x", "y", "z" (world).
        amplitude: A, [rad] for rotations, [m] for translations (the TOML gives
            ``amplitude_deg`` or ``amplitude_m``).
        frequency_hz: f [Hz].
    """

    axis: str
    amplitude: float
    frequency_hz: float


@dataclass(frozen=True)
class NoiseSpec:
    """Encoder noise (white, Gaussian).

    Attributes:
        q_sigma_rad: σ on q [rad].
        dq_sigma_rad_s: σ on q̇ [rad/s].
    """

    q_sigma_rad: float = 0.0
    dq_sigma_rad_s: float = 0.0


@dataclass(frozen=True)
class SensorSpec:
    """What measures the joints in simulation (and applies the torque).

    Attributes:
        model: "ideal" (the true state plus the encoder noise) or "mit" (the joint motors'
            MIT-mode replies: 16/12/12-bit codes over the motors file's ranges, truncated and
            wrapped by the firmware, decoded at the bin centre; the velocity and torque through
            first-order filters; the commanded torque through the 12-bit code), so that a
            simulation predicts a CAN run.
        motors: the motors file whose ranges the "mit" sensor uses (a path relative to the
            scenario file, stored resolved; "" = the shipped one).
        velocity_filter_hz: bandwidth of the reported velocity's filter (Damiao V_BW) [Hz].
        torque_filter_hz: bandwidth of the reported torque's filter [Hz].
        velocity: "measured" (the model's velocity) or "difference" (Δq/T of the 16-bit
            encoder over the motors file's position range, :mod:`ama_pin.sim.velocity_sensor`).
        reply_drop: probability per control step that the motors' reply is lost (0 ≤ p < 1;
            the controller then gets the previous measurement again; drawn from the seed's
            own stream).
    """

    model: str = "ideal"
    motors: str = ""
    velocity_filter_hz: float = 0.0
    torque_filter_hz: float = 0.0
    velocity: str = "measured"
    reply_drop: float = 0.0


@dataclass(frozen=True)
class Scenario:
    """A complete closed-loop scenario (see the module docstring).

    Attributes:
        name: short name (the built-in's file stem).
        description: one line for humans.
        control_period_s: controller period T [s].
        reference, controller, plant, noise: see their types.
        wind: sinusoids of the joint wind torque.
        sway: sinusoids of the drone base motion.
        pose_sensor: the drone-pose sensor (``[pose_sensor]``; None: the drone is not measured,
            except that a world-frame reference gets the default sensor).
        source: the file it was read from ("" if built in code).
        arm_description: the arm description the scenario names (``[arm] description``, a
            path relative to the scenario file, stored resolved); "" = the default arm (or the
            one the command is given).
        sensor: the simulated joint sensor (``[sensor]``; default ideal).
        drone: the drone (``[drone]``; default prescribed: the base follows ``sway``; "flown":
            a free body under its hover loop and gusts, MuJoCo only, :mod:`ama_pin.sim.flown_drone`).
    """

    name: str
    description: str
    control_period_s: float
    reference: ReferenceSpec
    controller: ControllerSpec = field(default_factory=ControllerSpec)
    plant: PlantSpec = field(default_factory=PlantSpec)
    wind: tuple[WindComponent, ...] = ()
    sway: tuple[SwaySpec, ...] = ()
    noise: NoiseSpec = field(default_factory=NoiseSpec)
    source: str = ""
    pose_sensor: PoseSensorSpec | None = None
    arm_description: str = ""
    sensor: SensorSpec = field(default_factory=SensorSpec)
    drone: FlownDroneSpec = field(default_factory=FlownDroneSpec)

    @property
    def n_steps(self) -> int:
        """Number of control steps (samples of the reference)."""
        return int(round(self.reference.duration_s / self.control_period_s)) + 1


_HASH_OMITTED_AT_DEFAULT = (
    "sensor.velocity", "sensor.reply_drop", "sensor", "pose_sensor", "reference.frame", "reference.base_rate_filter_hz",
    "controller.online_learning", "controller.identified_description",
    "controller.state_estimator",
    "plant.input_delay_s", "plant.torque_gain", "plant.two_way_coupling", "plant.engine",
    "plant.description", "plant.actuator_lag_s", "plant.actuator_ripple_fraction",
    "plant.actuator_ripple_periods_per_rev", "plant.friction.model",
    "plant.friction.static_nm", "plant.friction.stribeck_velocity_rad_s", "drone")
"""Keys added after weights were shipped (dotted paths into the scenario): left out of the hash
at their default value, so a scenario that does not use them hashes as before and its weights
stay valid. A new key goes into the hash, or here."""

_HASH_OMITTED_WITH = {"reference.frame": ("base_rates",)}
"""Keys of the same table that go with one above: ``base_rates`` only means something in a
world-frame reference (the reader refuses it with ``frame = "base"``)."""


def _field_default(obj, name: str):
    """The dataclass default of field ``name`` of ``obj``."""
    field_ = {f.name: f for f in dataclasses.fields(obj)}[name]
    return field_.default_factory() if field_.default is dataclasses.MISSING else field_.default


def training_scenario(scenario: Scenario) -> Scenario:
    """``scenario`` with the evaluation-only keys at their defaults: the input delay, the torque
    gain, the current-loop lag, the torque ripple, the dropped replies, the plant's engine and
    ``online_learning`` say how a trained
    controller is *evaluated*; its compensator is the one trained (and keyed) without them, so a
    margin, a frozen-weights or a MuJoCo run uses the same weights as the nominal run (a flown
    drone, MuJoCo's alone, is trained as a static hover)."""
    return dataclasses.replace(
        scenario, drone=FlownDroneSpec(), plant=dataclasses.replace(scenario.plant, input_delay_s=0.0, torque_gain=1.0,
                                            engine="pinocchio", actuator_lag_s=0.0,
                                            actuator_ripple_fraction=0.0,
                                            actuator_ripple_periods_per_rev=0.0),
        sensor=dataclasses.replace(scenario.sensor, reply_drop=0.0),
        controller=dataclasses.replace(scenario.controller, online_learning=True))


def scenario_hash(scenario: Scenario) -> str:
    """SHA-256 of all that shapes the dynamics and the data (not name, description, source,
    nor the arm's path: learned parts key the arm by its content separately)."""
    data = dataclasses.asdict(scenario)
    for key in ("name", "description", "source", "arm_description"):
        data.pop(key)
    if scenario.plant.description:  # the true arm by its content, not its path
        data["plant"]["description"] = file_sha256(scenario.plant.description)
    for path in _HASH_OMITTED_AT_DEFAULT:
        *parents, key = path.split(".")
        obj, table = scenario, data
        for name in parents:
            obj, table = getattr(obj, name), table[name]
        if getattr(obj, key) == _field_default(obj, key):
            for name in (key, *_HASH_OMITTED_WITH.get(path, ())):
                table.pop(name)
    if scenario.controller.identified_description:  # the file's content, not where it lies
        data["controller"]["identified_description"] = file_sha256(
            scenario.controller.identified_description)
    return sha256_of(data)


def resolve_scenario_path(name_or_path: str | Path) -> Path:
    """The file of a built-in name or a path; neither → :class:`ConfigError`."""
    text = str(name_or_path)
    builtin = SCENARIO_DIR / f"{text}.toml"
    if "/" not in text and not text.endswith(".toml") and builtin.is_file():
        return builtin
    path = Path(text)
    if path.is_file():
        return path
    raise ConfigError("scenario", f"{text!r} is neither a built-in scenario "
                      f"({', '.join(builtin_scenarios())}) nor a file", "argument")


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Read and validate a scenario (a built-in name or a TOML file)."""
    path = resolve_scenario_path(name_or_path)
    src = str(path)
    with Fields(load_toml(path), "", src) as top:
        with top.sub("scenario") as f:
            name = f.str("name", path.stem)
            description = f.str("description", "")
            period = f.float("control_period_s", positive=True)
        reference = _read_reference(top, src, period)
        controller = _read_controller(top, path)
        plant = _read_plant(top, period, path)
        wind = tuple(_read_wind(t, f"wind[{i}]", src) for i, t in enumerate(top.tables("wind", [])))
        sway = tuple(_read_sway(t, f"sway[{i}]", src) for i, t in enumerate(top.tables("sway", [])))
        with top.sub("noise") as f:
            noise = NoiseSpec(f.float("q_sigma_rad", 0.0, nonnegative=True),
                              f.float("dq_sigma_rad_s", 0.0, nonnegative=True))
        pose_sensor = _read_pose_sensor(top) if top.has("pose_sensor") else None
        with top.sub("arm", {}) as f:
            arm_path = f.str("description", "")
        with top.sub("sensor", {}) as f:
            sensor = SensorSpec(f.str("model", "ideal", choices=SENSOR_MODELS),
                                f.str("motors", ""),
                                f.float("velocity_filter_hz", 0.0, nonnegative=True),
                                f.float("torque_filter_hz", 0.0, nonnegative=True),
                                f.str("velocity", "measured", choices=SENSOR_VELOCITIES),
                                _read_reply_drop(f))
        drone = _read_drone(top, plant, sway)
    if pose_sensor is None and reference.frame == "world":
        pose_sensor = PoseSensorSpec()
    if sensor.motors:  # relative to the scenario file, stored resolved
        sensor = dataclasses.replace(sensor, motors=str(resolve_relative(sensor.motors, path)))
    if arm_path:
        resolved = resolve_relative(arm_path, path)
        if not resolved.is_file():
            raise ConfigError("arm.description", f"no arm description file {str(resolved)!r} "
                              "(a path relative to the scenario file)", src)
        arm_path = str(resolved)
    return Scenario(name, description, period, reference, controller, plant, wind, sway, noise,
                    src, pose_sensor=pose_sensor, arm_description=arm_path, sensor=sensor,
                    drone=drone)


def _read_drone(top: Fields, plant: PlantSpec, sway) -> FlownDroneSpec:
    """``[drone]`` and ``[drone.gusts]``; a flown drone needs the MuJoCo engine and no sway."""
    d, g = FlownDroneSpec(), GustSpec()
    with top.sub("drone", {}) as f:
        model = f.str("model", d.model, choices=DRONE_MODELS)
        position = f.float("position_hz", d.position_hz, positive=True)
        attitude = f.float("attitude_hz", d.attitude_hz, positive=True)
        damping = f.float("damping", d.damping, positive=True)
        hover = f.bool("hover", d.hover)
        with f.sub("gusts", {}) as fg:
            gusts = GustSpec(fg.float("sigma_m_s", g.sigma_m_s, nonnegative=True),
                             fg.float("time_constant_s", g.time_constant_s, positive=True),
                             fg.float("drag_n_s_m", g.drag_n_s_m, nonnegative=True))
        if model == "flown" and plant.engine != "mujoco":
            raise f.error("model", '"flown" needs [plant] engine = "mujoco" (on the Pinocchio '
                          "plant: [plant] two_way_coupling)")
        if model == "flown" and sway:
            raise f.error("model", '"flown" moves the drone by its gusts and the arm, not by '
                          '[[sway]]: remove the [[sway]] tables, or model = "prescribed"')
    return FlownDroneSpec(model, position, attitude, damping, hover, gusts)


def _read_pose_sensor(top: Fields) -> PoseSensorSpec:
    default = PoseSensorSpec()
    with top.sub("pose_sensor") as f:
        return PoseSensorSpec(
            f.float("rate_hz", default.rate_hz, positive=True),
            f.float("latency_s", default.latency_s, nonnegative=True),
            f.float("position_sigma_m", default.position_sigma_m, positive=True),
            math.radians(f.float("attitude_sigma_deg", math.degrees(default.attitude_sigma_rad),
                                 positive=True)))


def _read_reference(top: Fields, src: str, period: float) -> ReferenceSpec:
    with top.sub("reference") as f:
        points = f.matrix("control_points_m", 3)
        if len(points) < 2:
            raise f.error("control_points_m",
                          f"expected at least 2 control points, got {len(points)}")
        duration = f.float("duration_s", positive=True)
        steps = duration / period
        if abs(steps - round(steps)) > 1e-6 or round(steps) < 1:
            raise f.error("duration_s", f"must be a whole number (≥ 1) of control periods "
                          f"({period} s), got {duration} s")
        branch = f.str("branch", "auto", choices=BRANCH_CHOICES)
        frame = f.str("frame", "base", choices=REFERENCE_FRAMES)
        base_rates = f.bool("base_rates", True)
        if frame == "base" and not base_rates:
            raise f.error("base_rates", "applies to frame = \"world\" only")
        rate_filter_hz = f.float("base_rate_filter_hz", 0.0)
        if not (rate_filter_hz >= 0.0 and math.isfinite(rate_filter_hz)):
            raise f.error("base_rate_filter_hz", f"expected a cut-off ≥ 0 Hz (0 = off), got "
                          f"{rate_filter_hz}")
        if frame == "base" and rate_filter_hz:
            raise f.error("base_rate_filter_hz", "applies to frame = \"world\" only")
    return ReferenceSpec(points, duration, branch, frame, base_rates, rate_filter_hz)


def controller_model_choice(choice: str, relative_to: str | Path | None = None,
                            field: str = "model") -> tuple[str, str]:
    """(``ControllerSpec.model``, ``identified_description``) of a controller-model choice: a
    name of :data:`MODEL_NAMES`, or the path of an identified arm description (``*.toml``, as
    ``ama identify`` writes it; relative to the file ``relative_to``, else to the working
    folder), which must exist.

    Raises:
        ConfigError: neither a name nor an existing ``.toml`` file (naming ``field``).
    """
    text = str(choice).strip()
    if text in MODEL_NAMES:
        return text, ""
    if not text.endswith(".toml"):
        raise ConfigError(field, f"expected {', '.join(MODEL_NAMES)} or the path of an identified "
                          f"arm description (FILE.toml), got {text!r}", "argument")
    path = (resolve_relative(text, relative_to) if relative_to is not None
            else Path(text).expanduser().resolve())
    if not path.is_file():
        raise ConfigError(field, f"no such file: {path} (an identified arm description, "
                          "written by ama identify)", "argument")
    return "identified", str(path)


def with_controller_model(scenario: Scenario, choice: str | None,
                          field: str = "model") -> Scenario:
    """``scenario`` with the controllers' model of ``choice`` (:func:`controller_model_choice`,
    a path relative to the working folder); None keeps the scenario's."""
    if choice is None:
        return scenario
    model, identified = controller_model_choice(choice, None, field)
    return replace(scenario, controller=replace(scenario.controller, model=model,
                                                identified_description=identified))


def _read_controller(top: Fields, path: Path) -> ControllerSpec:
    with top.sub("controller") as f:
        model_text = f.str("model", "nominal")
        compensator = f.str("compensator", "standard")
        start = f.str("start_torque", "holding", choices=START_TORQUES)
        settings_table = f.raw("settings", {}, expected="a table")
        if not isinstance(settings_table, dict):
            raise f.error("settings", "expected a table of controller settings")
        online = f.bool("online_learning", True)
        state_estimator = f.str("state_estimator", "none", choices=STATE_ESTIMATORS)
        identified = f.str("identified_description", "")
        try:
            if model_text == "identified":  # the older spelling: the file in its own key
                if not identified:
                    raise f.error("identified_description", 'expected the identified arm '
                                  'description (written by identification) with model = '
                                  '"identified" (or write model = "FILE.toml")')
                model, identified = controller_model_choice(identified, path,
                                                            "identified_description")
            elif identified:
                raise f.error("identified_description", 'only with model = "identified" (or '
                              'write model = "FILE.toml")')
            else:
                model, identified = controller_model_choice(model_text, path)
        except ConfigError as exc:
            if exc.field.startswith("controller."):
                raise
            raise f.error(exc.field, exc.message) from None
    return ControllerSpec(model, compensator, start, tuple(sorted(_flatten(settings_table))),
                          online_learning=online, identified_description=identified,
                          state_estimator=state_estimator)


def _flatten(table: dict, prefix: str = "") -> list[tuple[str, object]]:
    """Nested tables → (dotted key, value) pairs, lists → tuples (hashable, frozen)."""
    out = []
    for key, value in table.items():
        if isinstance(value, dict):
            out += _flatten(value, f"{prefix}{key}.")
        else:
            out.append((f"{prefix}{key}", _freeze(value)))
    return out


def _freeze(value):
    return tuple(_freeze(v) for v in value) if isinstance(value, list) else value


def _read_plant(top: Fields, period: float, path: Path) -> PlantSpec:
    with top.sub("plant") as f:
        engine = f.str("engine", "pinocchio", choices=PLANT_ENGINES)
        description = f.str("description", "")
        if description:
            description = str(resolve_relative(description, path))
            if not Path(description).is_file():
                raise f.error("description", f"no arm description file {description!r} (a path "
                              "relative to the scenario file)")
        payload = f.float("payload_kg", 0.0, nonnegative=True)
        scale = f.float("link_mass_scale", 1.0, positive=True)
        step = f.float("step_s", 0.001, positive=True)
        coupling = f.bool("two_way_coupling", False)
        if step > period + 1e-12:
            raise f.error("step_s", f"must not exceed the control period ({period} s), got {step}")
        delay = f.float("input_delay_s", 0.0, nonnegative=True)
        gain = f.float("torque_gain", 1.0, positive=True)
        with f.sub("friction") as g:
            friction = _read_friction(g)
        with f.sub("actuator", {}) as g:
            lag = g.float("lag_s", 0.0, nonnegative=True)
            ripple = g.float("ripple_fraction", 0.0, nonnegative=True)
            periods = g.float("ripple_periods_per_rev", 0.0, nonnegative=True)
            if ripple > 0 and periods == 0:
                raise g.error("ripple_periods_per_rev", "expected > 0 with a ripple_fraction "
                              f"(a ripple of {ripple} needs its periods per joint revolution)")
        if engine == "mujoco" and coupling:
            raise f.error("two_way_coupling", 'not available with engine = "mujoco" (its drone '
                          "base is prescribed); use engine = \"pinocchio\"")
    return PlantSpec(payload, scale, friction, step, coupling, delay, gain, engine, description,
                     lag, ripple, periods)


def _read_reply_drop(f: Fields) -> float:
    p = f.float("reply_drop", 0.0, nonnegative=True)
    if p >= 1.0:
        raise f.error("reply_drop", f"expected a probability per step in [0, 1), got {p}")
    return p


def _read_friction(g: Fields) -> FrictionSpec:
    viscous = g.float("viscous_nm_s_rad", 0.0, nonnegative=True)
    coulomb = g.float("coulomb_nm", 0.0, nonnegative=True)
    smoothing = g.float("coulomb_smoothing_rad_s", 0.01, positive=True)
    model = g.str("model", "tanh", choices=FRICTION_MODELS)
    if model == "tanh":
        for key in ("static_nm", "stribeck_velocity_rad_s"):
            if g.has(key):
                raise g.error(key, 'only with model = "stribeck"')
        return FrictionSpec(viscous, coulomb, smoothing)
    static = g.float("static_nm", nonnegative=True)
    if static < coulomb:
        raise g.error("static_nm", f"expected the breakaway level ≥ coulomb_nm ({coulomb} N·m), "
                      f"got {static}")
    return FrictionSpec(viscous, coulomb, smoothing, model, static,
                        g.float("stribeck_velocity_rad_s", 0.1, positive=True))


def _read_wind(table, prefix: str, src: str) -> WindComponent:
    with Fields(table, prefix, src) as f:
        return WindComponent(f.float("amplitude_nm", nonnegative=True),
                             f.float("frequency_hz", nonnegative=True))


def _read_sway(table, prefix: str, src: str) -> SwaySpec:
    with Fields(table, prefix, src) as f:
        axis = f.str("axis", choices=AXES)
        if axis in ROTATION_AXES:
            amplitude = math.radians(f.float("amplitude_deg", nonnegative=True))
        else:
            amplitude = f.float("amplitude_m", nonnegative=True)
        return SwaySpec(axis, amplitude, f.float("frequency_hz", nonnegative=True))
