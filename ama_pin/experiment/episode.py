"""One closed-loop episode of a resolved run: the loop, the metrics.

:func:`run_episode` takes one :class:`~ama_pin.experiment.setup.RunSetup` (from
:func:`~ama_pin.experiment.assemble.assemble`, which finds or trains the learned parts first, or
from :func:`~ama_pin.experiment.setup.resolve_setup`, as the compensator training does with its
own compensator) and derives nothing from the scenario itself.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from ama_pin.core.errors import RunFailed
from ama_pin.core.protocols import JointReference, MovingReference
from ama_pin.core.threads import limit_blas_threads
from ama_pin.experiment.loop import run_closed_loop
from ama_pin.experiment.metrics import compute_metrics
from ama_pin.experiment.scenario import Scenario
from ama_pin.experiment.setup import RunSetup
from ama_pin.model.robot import Arm
from ama_pin.planning.world_reference import world_path_from_base
from ama_pin.records.run_log import RunLog

__all__ = ["RunResult", "run_episode"]


@dataclass
class RunResult:
    """Everything one run produced.

    Attributes:
        scenario: the scenario run.
        reference: the joint reference tracked.
        log: the loop's time series.
        metrics: :func:`ama_pin.experiment.metrics.compute_metrics` of the run (plus controller, seed).
        base_poses: (N, 7) drone base pose at each control instant (xyz + quat xyzw, world), or
            None when no simulated plant ran.
        controller: the controller's name.
        seed: the disturbance seed.
        arm: the arm the run used (its geometry for the wrist trace, its limits for figures).
        world_reference_m: (N, 3) the world-fixed wrist path of the world-frame metrics [m]
            (a base-frame reference mapped through the hover pose).
    """

    scenario: Scenario
    reference: JointReference
    log: RunLog
    metrics: dict
    base_poses: np.ndarray | None
    controller: str = ""
    seed: int = 0
    arm: Arm | None = None
    world_reference_m: np.ndarray | None = None


def run_episode(setup: RunSetup, on_step: Callable[[int], None] | None = None, *,
                observer=None) -> RunResult:
    """Run the resolved ``setup``: its controller in the loop on its backend, the metrics
    computed.

    Args:
        setup: the run (:func:`~ama_pin.experiment.assemble.assemble`).
        on_step: called with k after each control step.
        observer: called with (k, measurement, torque sent) after each step
            (:func:`~ama_pin.experiment.loop.run_closed_loop`; a live viewer's feed).

    Raises:
        RunFailed: the run stopped (``exc.log`` holds what ran, ``exc.result`` its
            :class:`RunResult` marked ``completed: false``); the backend was stopped first.
    """
    backend, settings = setup.backend, setup.settings
    with limit_blas_threads(1):  # the same bits every run
        limits = settings.limits
        try:
            log = run_closed_loop(backend, setup.controller_object, setup.reference,
                                  setup.tau_start_nm,
                                  np.full(3, limits.torque_limit_nm),
                                  np.full(3, limits.slew_limit_nm), on_step,
                                  observer=observer, base_tracker=setup.tracker)
        except RunFailed as exc:  # what ran up to the stop, for the outputs (exc.result)
            log = getattr(exc, "log", None)
            exc.result = _result(setup, log) if log is not None else None
            raise
    return _result(setup, log)


def _result(setup: RunSetup, log: RunLog) -> RunResult:
    """The result of ``log`` (completed or not: ``metrics["completed"]`` and the reason)."""
    reference, plant = setup.reference, setup.plant
    base_poses = log.base_pose_true if plant is not None and len(log) else None
    if isinstance(reference, MovingReference):
        world_ref = reference.world_m
        reference = reference.snapshot()
    else:
        world_ref = world_path_from_base(reference.wrist_m)
    # a run stopped before its first step (at configure) has its reason and CAN frames only
    metrics = (compute_metrics(reference, log, setup.arm.geometry, world_ref) if len(log)
               else {"n_steps": 0, "status": log.status, "faults": 0})
    metrics.update({"completed": log.status == "completed", "reason": log.reason,
                    "scenario": setup.scenario.name, "controller": setup.controller,
                    "seed": setup.seed, "backend": setup.backend.name,
                    "backend_stats": log.backend_stats,
                    "plant": plant.info() if plant is not None else None})
    return RunResult(setup.scenario, reference, log, metrics, base_poses, setup.controller,
                     setup.seed, setup.arm, world_ref)
