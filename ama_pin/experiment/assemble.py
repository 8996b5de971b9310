"""A run resolved once, with every learned part found or trained first; and one call that runs it.

    from ama_pin.experiment.assemble import assemble, run_scenario
    from ama_pin.experiment.episode import run_episode
    setup = assemble(load_scenario("my_path.toml"), "mpc+rbf", seed=0,
                     arm=load_arm("my_arm.toml"))
    result = run_episode(setup)          # or: run_scenario(scenario, "mpc+rbf", 0, ...)
    result.metrics["rms_cartesian_m"]

The arm is the one given, else the one the scenario names (``[arm] description``), else the
package's. The learned parts follow it: the IK networks of its kinematics
(:func:`~ama_pin.planning.ik.store.ik_networks`) and, for the compensated controllers, the
compensator of (arm, scenario, settings) (:func:`~ama_pin.experiment.compensators.ensure_compensator`):
the shipped weights for the default arm and a built-in scenario, else the user cache, else
trained now (a one-line note on stderr, a progress bar) and cached; ``train=False`` makes a
missing part a :class:`~ama_pin.core.errors.ConfigError` naming the command that trains it.
Everything else is :func:`~ama_pin.experiment.setup.resolve_setup`'s.
"""

from __future__ import annotations

from typing import Callable

from ama_pin.control.compensator import Compensator
from ama_pin.control.factory import COMPENSATED
from ama_pin.control.settings import ControllerSettings
from ama_pin.core.protocols import Backend, Controller, JointReference, PoseSource
from ama_pin.experiment.episode import RunResult, run_episode
from ama_pin.experiment.scenario import Scenario, with_controller_model
from ama_pin.experiment.setup import (BackendFactory, RunSetup, check_controller, check_path,
                                      resolve_settings, resolve_setup, scenario_arm)
from ama_pin.experiment.compensators import ensure_compensator
from ama_pin.model.robot import Arm
from ama_pin.planning.ik.rbf_ik import RBFIK
from ama_pin.planning.ik.store import ik_networks
from ama_pin.sim.plant import Plant

__all__ = ["assemble", "prepare_learned_parts", "run_scenario"]


def assemble(scenario: Scenario, controller: str = "mpc+rbf", seed: int = 0, *,
             arm: Arm | None = None, backend: Backend | BackendFactory | None = None,
             plant: Plant | None | bool = None,
             wrap_backend: Callable[[Backend], Backend] | None = None, realtime: bool = False,
             settings: ControllerSettings | None = None, kernel: str | None = None,
             compensator: Compensator | None = None, train: bool = True, quiet: bool = False,
             pose_source: PoseSource | None = None, reference: JointReference | None = None,
             controller_object: Controller | None = None, model: str | None = None) -> RunSetup:
    """The :class:`~ama_pin.experiment.setup.RunSetup` of ``controller`` on ``scenario`` with
    disturbance seed ``seed``: the arm and the settings resolved, the learned parts found (or
    trained), then :func:`~ama_pin.experiment.setup.resolve_setup` (whose arguments the others
    are).

    Args:
        arm: the arm (default: the scenario's, else the package's).
        settings: controller settings in place of the scenario's
            (:func:`~ama_pin.experiment.setup.resolve_settings`).
        kernel: the control step, "python" or "compiled", in place of the settings' ``kernel``.
        compensator: a compensator in place of the stored one (None: the scenario's, found in
            the shipped weights or the cache, or trained now when ``train``).
        train: train missing learned parts now (else a ConfigError naming the command).
        model: the controllers' model in place of the scenario's ``[controller] model``: a
            name or the path of an identified description
            (:func:`~ama_pin.experiment.scenario.with_controller_model`; the stored identified
            model is :func:`~ama_pin.experiment.identified.resolve_model`'s, called first).
        quiet: no progress bars while training.

    Raises:
        ConfigError: unknown controller, bad settings, missing (with ``train=False``) or
            mismatched weights (``WeightsMismatch``), unreachable reference.
    """
    check_controller(controller)
    scenario = with_controller_model(scenario, model)
    arm = arm or scenario_arm(scenario)
    own = resolve_settings(scenario, arm)   # the scenario's own settings, once
    settings = resolve_settings(scenario, arm, settings or own, kernel)
    ik, found = _learned_parts(scenario, controller if compensator is None
                               and controller_object is None else None, arm, settings, own,
                               train, quiet)
    return resolve_setup(scenario, controller, seed, arm, settings, compensator or found,
                         backend=backend, plant=plant, wrap_backend=wrap_backend,
                         realtime=realtime, pose_source=pose_source, reference=reference,
                         controller_object=controller_object, train=train, quiet=quiet, ik=ik)


def prepare_learned_parts(scenario: Scenario, controller: str, arm: Arm,
                          settings: ControllerSettings | None = None, *, train: bool = True,
                          quiet: bool = False) -> Compensator | None:
    """Find or train what the run of ``controller`` needs on ``arm``: the IK networks (always)
    and the compensator (compensated controllers; of ``settings``, default the scenario's);
    returns the compensator or None. :func:`assemble` does the same; a sweep calls it once
    before its jobs (which then find everything stored)."""
    check_controller(controller)
    own = resolve_settings(scenario, arm)
    return _learned_parts(scenario, controller, arm, settings or own, own, train, quiet)[1]


def _learned_parts(scenario: Scenario, controller: str | None, arm: Arm,
                   settings: ControllerSettings, own: ControllerSettings, train: bool,
                   quiet: bool) -> tuple[RBFIK, Compensator | None]:
    """The IK networks of ``arm`` (the path checked first: nothing is trained for a path the
    arm cannot follow) and the compensator of ``controller`` (None: not looked up, or not a
    compensated controller)."""
    check_path(scenario, arm)
    ik = ik_networks(arm, train=train, quiet=quiet)
    if controller not in COMPENSATED:
        return ik, None
    return ik, ensure_compensator(scenario, arm, settings, scenario_settings=own, train=train,
                                  quiet=quiet)


def run_scenario(scenario: Scenario, controller: str = "mpc+rbf", seed: int = 0,
                 backend: Backend | BackendFactory | None = None,
                 on_step: Callable[[int], None] | None = None, *, observer=None,
                 **parts) -> RunResult:
    """:func:`assemble` the run (``parts`` are its keyword arguments), then run it
    (:func:`~ama_pin.experiment.episode.run_episode` with ``on_step`` and ``observer``).

    Raises:
        ConfigError: as :func:`assemble`.
        RunFailed: the run stopped (``exc.log`` holds what ran, ``exc.result`` its
            :class:`RunResult` marked ``completed: false``); the backend was stopped first.
            :class:`~ama_pin.core.errors.RunInterrupted` when Ctrl-C / SIGTERM stopped it.
    """
    setup = assemble(scenario, controller, seed, backend=backend, **parts)
    return run_episode(setup, on_step, observer=observer)
