"""What the viewer and the figures need from a run, read once from a run result.

A run result (``ama_pin.experiment.episode.RunResult``, or anything with the same fields) has
``.reference`` (:class:`~ama_pin.planning.reference.JointReference`), ``.log``
(:class:`~ama_pin.records.run_log.RunLog`), ``.base_poses`` ((N, 7) or None), ``.scenario`` (with a
``name``) and ``.metrics`` (dict). :class:`RunView` aligns reference and log sample by sample
(a stopped run is shorter than its reference) and fills the wrist trace from the joint angles
where the backend did not report it (hardware). A run with NaN in its log is still read: the
figures leave gaps, the scene holds the last finite configuration.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ama_pin.model.kinematics import branch_of
from ama_pin.model.robot import Arm, load_arm
from ama_pin.records.run_log import wrist_trace_m

# Where a scenario may keep the Bézier control points of its path (first match wins).
_CONTROL_POINT_ATTRS = (("reference", "control_points_m"), ("control_points_m",))


@dataclass(frozen=True)
class RunView:
    """One run, aligned for display (N samples, arrays (N, 3) unless noted).

    Attributes:
        name: scenario name (and controller, when known).
        t_s: (N,) sample times [s].
        q_ref_rad, dq_ref_rad_s: the reference joint angles [rad] and rates [rad/s].
        q_rad, dq_rad_s: the true (simulation) or measured (hardware) joint angles and rates.
        wrist_ref_m, wrist_m: reference and actual wrist centre in the arm base frame [m].
        tau_cmd_nm, tau_sent_nm: controller output and the torque sent after the clamp [N·m].
        branch: the reference's IK branch ("LU", "LD", "RU", "RD").
        branch_actual: (N,) branch label of each actual configuration.
        base_poses: (N, 7) drone base pose (xyz [m] + quat xyzw) per sample, or None (hover)
            when the run has none for some sample (a backend without ground truth logs NaN).
        control_points_m: (K, 3) Bézier control points of the path, or None if unknown.
        torque_limit_nm: (3,) |u| limit [N·m].
        metrics: the run's metrics.
        status: "completed" or "stopped".
        world_ref_m, wrist_world_m: the world-fixed wrist path and the true wrist centre in
            the world [m] (simulation), or None.
    """

    name: str
    t_s: np.ndarray
    q_ref_rad: np.ndarray
    dq_ref_rad_s: np.ndarray
    q_rad: np.ndarray
    dq_rad_s: np.ndarray
    wrist_ref_m: np.ndarray
    wrist_m: np.ndarray
    tau_cmd_nm: np.ndarray
    tau_sent_nm: np.ndarray
    branch: str
    branch_actual: np.ndarray
    base_poses: np.ndarray | None
    control_points_m: np.ndarray | None
    torque_limit_nm: np.ndarray
    metrics: dict = field(default_factory=dict)
    status: str = "completed"
    world_ref_m: np.ndarray | None = None
    wrist_world_m: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.t_s)

    def sample_at(self, t_s: float) -> int:
        """Index of the last sample at or before ``t_s`` [s] (clipped to the run)."""
        k = int(np.searchsorted(self.t_s, t_s + 1e-9, side="right")) - 1
        return min(max(k, 0), len(self.t_s) - 1)


def control_points_of(scenario: Any) -> np.ndarray | None:
    """The Bézier control points (K, 3) [m] a scenario carries, or None."""
    for chain in _CONTROL_POINT_ATTRS:
        obj = scenario
        for attr in chain:
            obj = getattr(obj, attr, None)
            if obj is None:
                break
        if obj is not None:
            points = np.asarray(obj, dtype=float)
            if points.ndim == 2 and points.shape[1] == 3:
                return points
    return None


def run_view(result: Any, arm: Arm | None = None, control_points_m=None) -> RunView:
    """Read a run result into a :class:`RunView`.

    Args:
        result: a run result (see the module docstring).
        arm: the arm (default: the run's ``result.arm``, else ``load_arm()``), for the wrist
            trace of logs without one.
        control_points_m: (K, 3) Bézier control points [m]; default: from ``result.scenario``.

    Raises:
        ValueError: the log has no samples (a run stopped before its first step).
    """
    arm = arm if arm is not None else getattr(result, "arm", None) or load_arm()
    ref, log = result.reference, result.log
    n = min(len(log.t_s), len(ref.t_s))
    if n == 0:
        raise ValueError(f"the run has no control steps to show (status {log.status!r}: "
                         f"{log.reason or 'no reason given'})")
    q = np.asarray(log.q_true_rad, float)[:n]
    wrist = wrist_trace_m(log, arm.geometry)[:n]
    base = getattr(result, "base_poses", None)
    base = None if base is None else np.asarray(base, float)[:n]
    if base is not None and (len(base) < n or not np.all(np.isfinite(base))):
        base = None  # no drone pose for every sample (e.g. CAN motors): drawn at hover
    scenario = getattr(result, "scenario", None)
    name = str(getattr(scenario, "name", "run"))
    controller = getattr(result, "controller", None)
    if controller:
        name = f"{name} · {controller}"
    points = control_points_m if control_points_m is not None else control_points_of(scenario)
    world_ref = getattr(result, "world_reference_m", None)
    world = np.asarray(getattr(log, "wrist_world_true_m", np.zeros((0, 3))), float)[:n]
    if world_ref is None or len(world) < n or not np.all(np.isfinite(world)):
        world_ref, world = None, None
    else:
        world_ref = np.asarray(world_ref, float)[:n]
    return RunView(
        name=name, t_s=np.asarray(log.t_s, float)[:n],
        q_ref_rad=np.asarray(ref.q_rad, float)[:n],
        dq_ref_rad_s=np.asarray(ref.dq_rad_s, float)[:n],
        q_rad=q, dq_rad_s=np.asarray(log.dq_true_rad_s, float)[:n],
        wrist_ref_m=np.asarray(ref.wrist_m, float)[:n], wrist_m=wrist,
        tau_cmd_nm=np.asarray(log.tau_cmd_nm, float)[:n],
        tau_sent_nm=np.asarray(log.tau_sent_nm, float)[:n],
        branch=str(ref.branch), branch_actual=np.asarray(branch_of(arm.geometry, q)).reshape(-1),
        base_poses=base, control_points_m=None if points is None else np.asarray(points, float),
        torque_limit_nm=arm.torque_limit_nm, metrics=dict(getattr(result, "metrics", {}) or {}),
        status=str(getattr(log, "status", "completed")), world_ref_m=world_ref,
        wrist_world_m=world)
