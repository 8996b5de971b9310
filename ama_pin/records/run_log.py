"""The record of one run: its time series (:class:`RunLog`) and the wrist trace read from it."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ama_pin.model.kinematics import wrist_position_closed_form


@dataclass
class RunLog:
    """Time series of one run, N control steps (arrays are (N, 3) unless noted).

    Attributes:
        t_s: (N,) control instants [s].
        q_meas_rad, dq_meas_rad_s: what the controller saw.
        q_true_rad, dq_true_rad_s: the true state (simulation) or the measurement (hardware).
        wrist_true_m: true wrist-centre position [m], when the backend reports it (else NaN).
        tau_cmd_nm: torque the controller returned; tau_sent_nm: after the loop's clamp [N·m].
        tau_own_nm: the controller's own command before its internal clip [N·m].
        qp_failed: (N,) bool; violation: (N,) bool (the controller's own command outside a
            limit); clipped: (N,) bool (the loop's clamp changed the returned torque).
        step_time_s: (N,) wall time of the controller's step [s].
        info: per-step controller extras stacked (e.g. ``f0_hat_nm``).
        status: "completed" or "stopped"; reason: why it stopped.
        backend_stats: the backend's timing statistics.
        tau_start_nm: u(−1), the torque held before the first step (3,) [N·m].
        torque_limit_nm, slew_limit_nm: the limits the loop checked (3,) [N·m].
        wall_s: wall time of the whole loop (start to stop) [s].
        wrist_world_true_m: true wrist centre in the world (simulation; else NaN) [m].
        base_pose_true: (N, 7) true drone base pose (simulation; else NaN), xyz + quat xyzw.
        base_pose_est: (N, 7) the estimated base pose the controller got (NaN without a
            pose source).
    """

    t_s: np.ndarray
    q_meas_rad: np.ndarray
    dq_meas_rad_s: np.ndarray
    q_true_rad: np.ndarray
    dq_true_rad_s: np.ndarray
    wrist_true_m: np.ndarray
    tau_cmd_nm: np.ndarray
    tau_sent_nm: np.ndarray
    qp_failed: np.ndarray
    violation: np.ndarray
    step_time_s: np.ndarray
    tau_own_nm: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    clipped: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    info: dict = field(default_factory=dict)
    status: str = "completed"
    reason: str = ""
    backend_stats: dict = field(default_factory=dict)
    tau_start_nm: np.ndarray = field(default_factory=lambda: np.zeros(3))
    torque_limit_nm: np.ndarray = field(default_factory=lambda: np.full(3, np.inf))
    slew_limit_nm: np.ndarray = field(default_factory=lambda: np.full(3, np.inf))
    wall_s: float = float("nan")
    wrist_world_true_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    base_pose_true: np.ndarray = field(default_factory=lambda: np.zeros((0, 7)))
    base_pose_est: np.ndarray = field(default_factory=lambda: np.zeros((0, 7)))

    def __len__(self) -> int:
        return len(self.t_s)


def wrist_trace_m(log: RunLog, geometry) -> np.ndarray:
    """The true wrist positions of ``log`` (N, 3) [m]; where the backend reported none (hardware),
    the closed-form FK of the logged joint angles on ``geometry`` (the run's arm)."""
    wrist = np.asarray(log.wrist_true_m, float)
    missing = ~np.all(np.isfinite(wrist), axis=1) if len(wrist) else np.zeros(0, bool)
    if np.any(missing):
        wrist = wrist.copy()
        wrist[missing] = wrist_position_closed_form(geometry, np.asarray(log.q_true_rad,
                                                                          float)[missing])
    return wrist
