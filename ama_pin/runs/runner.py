"""One closed-loop run of a scenario: reference, plant, backend, controller, loop, metrics.

    result = run_scenario(load_scenario("standard"), controller="mpc+rbf", seed=0)
    result.metrics["rms_cartesian_m"]

The seed sets the wind and sway phases and the encoder noise (:mod:`ama_pin.runs.build`).
Compensated controllers use the pre-trained weights named by the scenario
(``[controller] compensator``), trained on other seeds (``ama train-comp``).
"""

from __future__ import annotations

from dataclasses import dataclass, fields, is_dataclass, replace
from functools import lru_cache
from typing import Callable

import numpy as np

from ama_pin.control.factory import COMPENSATED, CONTROLLERS, default_settings, make_controller
from ama_pin.control.guard import QpFailureGuard
from ama_pin.core.errors import ConfigError
from ama_pin.core.protocols import Backend, JointReference
from ama_pin.core.threads import limit_blas_threads
from ama_pin.model.dynamics import Dynamics, FullDynamics, NominalDynamics
from ama_pin.model.robot import Arm, load_arm
from ama_pin.planning.reference import make_joint_reference
from ama_pin.runs.build import make_plant, make_sim_backend
from ama_pin.runs.loop import RunLog, run_closed_loop
from ama_pin.runs.metrics import compute_metrics
from ama_pin.runs.scenario import Scenario
from ama_pin.runs.weights import load_compensator
from ama_pin.sim.plant import Plant

QP_FAILURE_LIMIT_DEFAULT = 3
"""Consecutive failed QPs that stop a run on a backend that does not declare its own
``qp_failure_limit`` (any backend but the simulator is treated as real hardware)."""


@dataclass
class RunResult:
    """Everything one run produced.

    Attributes:
        scenario: the scenario run.
        reference: the joint reference tracked.
        log: the loop's time series.
        metrics: :func:`ama_pin.runs.metrics.compute_metrics` of the run (plus controller, seed).
        base_poses: (N, 7) drone base pose at each control instant (xyz + quat xyzw, world), or
            None when no simulated plant ran.
        controller: the controller's name.
        seed: the disturbance seed.
        arm: the arm the run used (its geometry for the wrist trace, its limits for figures).
    """

    scenario: Scenario
    reference: JointReference
    log: RunLog
    metrics: dict
    base_poses: np.ndarray | None
    controller: str = ""
    seed: int = 0
    arm: Arm | None = None


@lru_cache(maxsize=8)
def _reference_cached(points, duration_s, dt_s, branch, arm_key) -> JointReference:

    arm = load_arm(arm_key)
    return make_joint_reference(np.array(points), duration_s, dt_s,
                                branch=None if branch == "auto" else branch, arm=arm)


def make_reference(scenario: Scenario, arm: Arm | None = None) -> JointReference:
    """The scenario's joint reference (the planner's ``make_joint_reference``; cached, read-only arrays)."""
    arm_key = None if arm is None else arm.description.source
    ref = scenario.reference
    return _reference_cached(ref.control_points_m, ref.duration_s, scenario.control_period_s,
                             ref.branch, arm_key)


def controller_dynamics(scenario: Scenario, arm: Arm) -> Dynamics:
    """The controllers' model: the paper's nominal model, the full model of the nominal arm, or
    the full model of the identified arm description (which must share the arm's kinematics)."""
    if scenario.controller.model == "full":
        return FullDynamics(arm.model, name="full")
    if scenario.controller.model == "identified":
        identified = load_arm(scenario.controller.identified_description)
        if identified.geometry != arm.geometry or (identified.description.locked_joints_rad
                                                   != arm.description.locked_joints_rad):
            raise ConfigError("controller.identified_description", "the identified description's "
                              "kinematics differ from the run's arm", scenario.source or "scenario")
        return FullDynamics(identified.model, name="identified")
    return NominalDynamics.from_description(arm.description)


def controller_settings(scenario: Scenario, arm: Arm):
    """the default settings with the scenario's ``[controller.settings]`` overrides applied."""

    settings = default_settings(arm)
    settings = replace(settings, mpc=replace(settings.mpc, dt_s=scenario.control_period_s))
    for key, value in scenario.controller.settings:
        settings = _replace_dotted(settings, key.split("."), value, key)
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


def start_torque(scenario: Scenario, plant: Plant | None, dynamics: Dynamics,
                 q0: np.ndarray) -> np.ndarray:
    """u(−1): the true holding torque of the loaded plant, or the controller model's gravity
    (asked for by the scenario, or on real motors, where no plant model is the truth)."""
    if scenario.controller.start_torque == "nominal-gravity" or plant is None:
        return np.asarray(dynamics.gravity(q0), float)
    return plant.holding_torque(q0)


def run_scenario(scenario: Scenario, controller: str = "mpc+rbf", seed: int = 0,
                 backend: Backend | None = None, on_step: Callable[[int], None] | None = None,
                 *, plant: Plant | None = None, arm: Arm | None = None, compensator=None,
                 settings=None, reference: JointReference | None = None) -> RunResult:
    """Run ``controller`` on ``scenario`` with disturbance seed ``seed``.

    Args:
        scenario: the scenario (:func:`~ama_pin.runs.scenario.load_scenario`).
        controller: "mpc", "mpc+rbf", "ctc+rbf" or "mpc+rbf+dob".
        seed: wind/sway phases and encoder noise.
        backend: another backend (e.g. CAN); default: the simulated one of the scenario.
        on_step: called with k after each control step.
        plant: the plant the backend moves (default: built from the scenario and seed when no
            backend is given). With a backend and no plant (real motors) the start torque is
            the controller model's gravity and ``base_poses`` is None.
        arm: the arm (default: the package's).
        compensator: a compensator in place of the scenario's pre-trained weights.
        settings: controller settings in place of the scenario's.
        reference: a joint reference in place of the scenario's path (e.g. an excitation
            trajectory, ``ama excite``).

    Raises:
        ConfigError: unknown controller, bad settings, missing/mismatched weights
            (``WeightsMismatch``), unreachable reference.
        RunFailed: the run stopped (``exc.log`` holds what ran); the backend was stopped first.
    """

    if controller not in CONTROLLERS:
        raise ConfigError("controller", f"unknown controller {controller!r}; expected one of "
                          f"{', '.join(CONTROLLERS)}", "argument")
    arm = arm or load_arm()
    reference = reference if reference is not None else make_reference(scenario, arm)
    if backend is None:
        plant = plant or make_plant(scenario, seed, arm)
        backend = make_sim_backend(scenario, plant, seed)
    dynamics = controller_dynamics(scenario, arm)
    settings = settings or controller_settings(scenario, arm)
    if controller in COMPENSATED and compensator is None:
        compensator = load_compensator(scenario.controller.compensator, arm)
    with limit_blas_threads(1):  # also while building the controller: same bits every run
        ctrl = make_controller(controller, dynamics, arm, settings,
                               compensator if controller in COMPENSATED else None)
        qp_limit = getattr(backend, "qp_failure_limit", QP_FAILURE_LIMIT_DEFAULT)
        if qp_limit is not None:  # on hardware, repeated QP failures stop the arm
            ctrl = QpFailureGuard(ctrl, qp_limit)
        u_start = start_torque(scenario, plant, dynamics, reference.q_rad[0])
        limits = settings.limits
        log = run_closed_loop(backend, ctrl, reference, u_start,
                              np.full(3, limits.torque_limit_nm), np.full(3, limits.slew_limit_nm),
                              on_step)
    base_poses = plant.base_motion.at_many(log.t_s).q if plant is not None and len(log) else None
    metrics = compute_metrics(reference, log, arm.geometry)
    metrics.update({"scenario": scenario.name, "controller": controller, "seed": int(seed),
                    "backend": backend.name, "backend_stats": log.backend_stats})
    return RunResult(scenario, reference, log, metrics, base_poses, controller, int(seed), arm)
