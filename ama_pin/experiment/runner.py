"""One closed-loop run of a scenario, with every learned part found or trained first.

    from ama_pin.model.robot import load_arm
    from ama_pin.experiment.scenario import load_scenario
    result = run_scenario(load_scenario("my_path.toml"), "mpc+rbf", seed=0,
                          arm=load_arm("my_arm.toml"))
    result.metrics["rms_cartesian_m"]

The arm is the one given, else the one the scenario names (``[arm] description``), else the
package's. The learned parts follow it: the IK networks of its kinematics
(:func:`~ama_pin.planning.ik.store.ik_networks`) and, for the compensated controllers, the
compensator of (arm, scenario, settings) (:func:`~ama_pin.experiment.training.ensure_compensator`):
the shipped weights for the default arm and a built-in scenario, else the user cache, else
trained now (a one-line note on stderr, a progress bar) and cached; ``train=False`` makes a
missing part a :class:`~ama_pin.core.errors.ConfigError` naming the command that trains it.
The seed sets the wind and sway phases and the encoder noise (:mod:`ama_pin.experiment.build`).
"""

from __future__ import annotations

from typing import Callable

from ama_pin.control.factory import COMPENSATED
from ama_pin.core.protocols import Backend, JointReference, PoseSource
from ama_pin.model.robot import Arm
from ama_pin.experiment.build import make_plant, make_sim_backend
from ama_pin.experiment.episode import (
    QP_FAILURE_LIMIT_DEFAULT,
    RunResult,
    check_controller,
    controller_dynamics,
    controller_settings,
    make_reference,
    run_episode,
    scenario_arm,
    start_torque,
)
from ama_pin.experiment.scenario import Scenario
from ama_pin.experiment.training import ensure_compensator
from ama_pin.sim.plant import Plant

__all__ = ["run_scenario", "RunResult", "QP_FAILURE_LIMIT_DEFAULT", "make_reference",
           "controller_dynamics", "controller_settings", "start_torque", "scenario_arm",
           "prepare_learned_parts", "make_plant", "make_sim_backend"]


def prepare_learned_parts(scenario: Scenario, controller: str, arm: Arm, settings=None, *,
                          train: bool = True, quiet: bool = False):
    """Find or train what the run of ``controller`` needs on ``arm``: the IK networks (always)
    and the compensator (compensated controllers); returns the compensator or None."""
    check_controller(controller)
    make_reference(scenario, arm, train=train, quiet=quiet)
    if controller not in COMPENSATED:
        return None
    return ensure_compensator(scenario, arm, settings, train=train, quiet=quiet)


def run_scenario(scenario: Scenario, controller: str = "mpc+rbf", seed: int = 0,
                 backend: Backend | None = None, on_step: Callable[[int], None] | None = None,
                 *, observer=None, plant: Plant | None = None, arm: Arm | None = None,
                 compensator=None, settings=None, train: bool = True, quiet: bool = False,
                 pose_source: PoseSource | None = None,
                 reference: JointReference | None = None,
                 controller_object=None) -> RunResult:
    """Run ``controller`` on ``scenario`` with disturbance seed ``seed``: the learned parts found
    (or trained), then :func:`~ama_pin.experiment.episode.run_episode`, whose arguments these are,
    with two of its own:

    Args:
        compensator: a compensator in place of the stored one (None: the scenario's, found in
            the shipped weights or the cache, or trained now when ``train``).
        quiet: no progress bars while training.

    Raises:
        ConfigError: unknown controller, bad settings, missing (with ``train=False``) or
            mismatched weights (``WeightsMismatch``), unreachable reference.
        RunFailed: the run stopped (``exc.log`` holds what ran, ``exc.result`` its
            :class:`RunResult` marked ``completed: false``); the backend was stopped first.
            :class:`~ama_pin.core.errors.RunInterrupted` when Ctrl-C / SIGTERM stopped it.
    """
    arm = arm or scenario_arm(scenario)
    if compensator is None and controller_object is None:
        compensator = prepare_learned_parts(scenario, controller, arm, settings, train=train,
                                            quiet=quiet)
    return run_episode(scenario, controller, seed, backend, on_step, observer=observer,
                       plant=plant, arm=arm, compensator=compensator, settings=settings,
                       train=train, pose_source=pose_source, reference=reference,
                       controller_object=controller_object)
