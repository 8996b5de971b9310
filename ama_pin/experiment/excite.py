"""``ama excite``: run an identification excitation through the normal closed loop, log it.

The excitation (:mod:`ama_pin.planning.excitation`) is a :class:`JointReference` like any
path's: :func:`ama_pin.experiment.assemble.run_scenario` tracks it with the scenario's controller on the
simulated plant or on any backend (CAN: every safety rule of the hardware layer applies). The
log (:func:`excitation_log_arrays`) holds what identification needs — time, measured joint
angles, the torque sent — and, from a simulated plant, the drone base's pose, velocity and
acceleration at the control instants and the true state (for checks only).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ama_pin.core.io import save_npz_atomic
from ama_pin.model.robot import Arm
from ama_pin.planning.excitation import (Excitation, ExcitationSettings, check_duration, design,
                                         excitation_reference)
from ama_pin.experiment.assemble import assemble
from ama_pin.experiment.episode import RunResult, run_episode
from ama_pin.experiment.scenario import Scenario
from ama_pin.experiment.setup import RunSetup, make_reference, scenario_arm
from ama_pin.records.outputs import timeseries_arrays
from ama_pin.sim.plant import Plant

__all__ = ["ExcitationRun", "prepare_excitation", "excitation_setup", "run_excitation", "excitation_log_arrays", "write_excitation_log",
           "EXCITATION_CONTROLLER", "LOG_NAME"]

EXCITATION_CONTROLLER = "mpc+rbf+dob"
"""The controller that tracks the excitation by default: the disturbance observer gives the
integral action a trajectory far from the compensator's training path needs."""
LOG_NAME = "excitation.npz"


@dataclass
class ExcitationRun:
    """One excitation run.

    Attributes:
        result: the closed-loop run (its reference is the excitation).
        excitation: the Fourier series and the friction sweep.
        plant: the simulated plant (None on real motors).
    """

    result: RunResult
    excitation: Excitation
    plant: Plant | None


def prepare_excitation(scenario: Scenario, duration_s: float = 20.0,
                       settings: ExcitationSettings | None = None, *, arm: Arm | None = None,
                       q_start_rad=None):
    """Design the excitation at ``q_start_rad`` (default: the start of the scenario's path) for
    ``duration_s`` (a whole number of periods plus ``settings.sweep_s`` of friction sweep);
    returns (the excitation, its joint reference at the scenario's control period).

    Raises:
        ConfigError: bad duration or settings, a start pose outside the excitation's bounds.
    """
    arm = arm or scenario_arm(scenario)
    settings = settings or ExcitationSettings()
    check_duration(duration_s, settings.period_s, scenario.control_period_s,
                   settings.sweep_s)  # before the design
    q0 = (make_reference(scenario, arm).q_rad[0] if q_start_rad is None
          else np.asarray(q_start_rad, float))
    excitation = design(arm, q0, duration_s, scenario.control_period_s, settings)
    return excitation, excitation_reference(arm, excitation, duration_s,
                                            scenario.control_period_s)


def excitation_setup(scenario: Scenario, reference, seed: int = 0,
                     controller: str = EXCITATION_CONTROLLER, **parts) -> RunSetup:
    """The run of the excitation ``reference`` (:func:`prepare_excitation`'s second value):
    :func:`~ama_pin.experiment.assemble.assemble` with ``parts`` (arm, backend, plant, train, …);
    the scenario itself (its path included) keys the IK networks and the compensator."""
    return assemble(scenario, controller, seed, reference=reference, quiet=True, **parts)


def run_excitation(scenario: Scenario, duration_s: float = 20.0, seed: int = 0,
                   controller: str = EXCITATION_CONTROLLER,
                   settings: ExcitationSettings | None = None, *, backend=None,
                   plant: Plant | None = None, arm: Arm | None = None, q_start_rad=None,
                   on_step=None, train: bool = True, prepared=None,
                   observer=None, setup: RunSetup | None = None) -> ExcitationRun:
    """Design the excitation (:func:`prepare_excitation`, unless ``prepared`` gives its result)
    and run it with disturbance seed ``seed`` (:func:`excitation_setup`, unless ``setup`` is
    that already); ``observer`` is the loop's per-step hook (a live viewer's feed).

    Raises:
        ConfigError: bad duration or settings, a start pose outside the excitation's bounds.
        RunFailed / SafetyStop: as :func:`~ama_pin.experiment.assemble.run_scenario`.
    """
    arm = arm or scenario_arm(scenario)
    excitation, reference = prepared or prepare_excitation(scenario, duration_s, settings,
                                                           arm=arm, q_start_rad=q_start_rad)
    setup = setup or excitation_setup(scenario, reference, seed, controller, arm=arm,
                                      backend=backend, plant=plant, train=train)
    result = run_episode(setup, on_step, observer=observer)
    return ExcitationRun(result, excitation, setup.plant)


def excitation_log_arrays(run: ExcitationRun) -> dict[str, np.ndarray]:
    """The log of an excitation run: the run's time series (:func:`timeseries_arrays`), the
    excitation's coefficients and, with a simulated plant, the base's velocity and acceleration
    (free-flyer convention, local frame) at the control instants."""
    arrays = timeseries_arrays(run.result)
    exc = run.excitation
    sweep = exc.sweep
    arrays.update({"excitation_q0_rad": exc.q0_rad, "excitation_period_s": np.array(exc.period_s),
                   "excitation_sin_coef_rad": exc.fourier.sin_coef_rad,
                   "excitation_cos_coef_rad": exc.fourier.cos_coef_rad,
                   "excitation_fourier_s": np.array(exc.fourier_s),
                   "sweep_amplitude_rad": (sweep.amplitude_rad if sweep else np.zeros(0)),
                   "sweep_pass_durations_s": (sweep.pass_durations_s if sweep else np.zeros(0)),
                   "sweep_ramp_s": np.array(sweep.ramp_s if sweep else 0.0),
                   "description_sha256": np.array(run.result.arm.description.sha256)})
    if run.plant is not None and len(run.result.log):
        base = run.plant.base_motion.at_many(run.result.log.t_s)
        arrays.update({"base_pose_xyz_quat": base.q, "base_velocity": base.v,
                       "base_acceleration": base.a})
    return arrays


def write_excitation_log(run: ExcitationRun, out_dir: str | Path) -> Path:
    """Write ``DIR/excitation.npz`` atomically; returns its path."""
    return save_npz_atomic(Path(out_dir) / LOG_NAME, excitation_log_arrays(run))
