"""The control loop: one loop for every backend, with the safety net around it.

Each control step: measurement → controller → check and clamp → backend. The loop never trusts
the controller: it counts any output outside |u| ≤ u_max or |u − u_prev| ≤ Δu_max as a
constraint violation, then clamps it before it reaches the backend. Any exception (a controller
bug, a backend fault, Ctrl-C) stops the backend safely first and is re-raised as
:class:`~ama_pin.core.errors.RunFailed` carrying the log of the steps that ran.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np

from ama_pin.core.errors import RunFailed, RunInterrupted, SafetyStop
from ama_pin.core.protocols import (Backend, Controller, JointReference, Measurement,
                                    MovingReference)
from ama_pin.model.kinematics import wrist_position_closed_form


@dataclass
class RunLog:
    """Time series of one run, N control steps (arrays are (N, 3) unless noted).

    Attributes:
        t_s: (N,) control instants [s].
        q_meas_rad, dq_meas_rad_s: what the controller saw.
        q_true_rad, dq_true_rad_s: the true state (simulation) or the measurement (hardware).
        wrist_true_m: true wrist-centre position [m], when the backend reports it (else NaN).
        tau_cmd_nm: torque the controller asked for; tau_sent_nm: after the loop's clamp [N·m].
        qp_failed: (N,) bool; violation: (N,) bool (controller output outside a limit).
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


_NOT_STACKED = ("info", "status", "reason", "backend_stats", "tau_start_nm", "torque_limit_nm",
                "slew_limit_nm", "wall_s")


class _Recorder:
    """Collects one row per step and stacks them into a :class:`RunLog`."""

    def __init__(self, tau_start_nm=None, torque_limit_nm=None, slew_limit_nm=None):
        self.rows: dict[str, list] = {}
        self.info: dict[str, list] = {}
        self.extras = {"tau_start_nm": tau_start_nm, "torque_limit_nm": torque_limit_nm,
                       "slew_limit_nm": slew_limit_nm}
        self.extras = {k: np.array(v, float) for k, v in self.extras.items() if v is not None}
        self.t0 = time.perf_counter()

    def add(self, meas: Measurement, tau_cmd, tau_sent, qp_failed, violation, dt, info) -> None:
        truth = meas.truth
        row = {
            "t_s": meas.t_s, "q_meas_rad": meas.q_rad, "dq_meas_rad_s": meas.dq_rad_s,
            "q_true_rad": truth.get("q_rad", meas.q_rad),
            "dq_true_rad_s": truth.get("dq_rad_s", meas.dq_rad_s),
            "wrist_true_m": truth.get("wrist_m", np.full(3, np.nan)),
            "wrist_world_true_m": truth.get("wrist_world_m", np.full(3, np.nan)),
            "base_pose_true": truth.get("base_pose", np.full(7, np.nan)),
            "base_pose_est": np.full(7, np.nan) if meas.base is None else meas.base.pose,
            "tau_cmd_nm": tau_cmd, "tau_sent_nm": tau_sent, "qp_failed": qp_failed,
            "violation": violation, "step_time_s": dt,
        }
        for key, value in row.items():
            self.rows.setdefault(key, []).append(np.array(value, dtype=float if key not in
                                                          ("qp_failed", "violation") else bool))
        for key, value in info.items():
            if isinstance(value, (int, float, np.ndarray, np.floating, bool)):
                self.info.setdefault(key, []).append(np.asarray(value))

    def log(self, status: str, reason: str, stats: dict) -> RunLog:
        empty = {"t_s": (0,), "qp_failed": (0,), "violation": (0,), "step_time_s": (0,)}
        arrays = {}
        for key in RunLog.__dataclass_fields__:
            if key in _NOT_STACKED:
                continue
            if key in self.rows:
                arrays[key] = np.stack(self.rows[key])
            else:
                arrays[key] = np.zeros(empty.get(key, (0, 3)),
                                       dtype=bool if key in ("qp_failed", "violation") else float)
        n = len(arrays["t_s"])
        info = {k: np.stack(v) for k, v in self.info.items() if len(v) == n}
        return RunLog(**arrays, info=info, status=status, reason=reason, backend_stats=stats,
                      **self.extras, wall_s=time.perf_counter() - self.t0)


def run_closed_loop(
    backend: Backend,
    controller: Controller,
    reference: JointReference,
    tau_prev_nm: np.ndarray,
    torque_limit_nm: np.ndarray,
    slew_limit_nm: np.ndarray,
    on_step: Callable[[int], None] | None = None,
    observer: Callable[[int, Measurement, np.ndarray], None] | None = None,
    base_tracker=None,
) -> RunLog:
    """Run ``controller`` on ``backend`` along ``reference`` (one step per reference sample).

    Args:
        backend: simulated or real arm.
        controller: the torque controller.
        reference: joint reference; its sample period must equal the backend's control period.
        tau_prev_nm: u(−1), the torque the motors held the start pose with [N·m].
        torque_limit_nm: |u| ≤ this (3,) [N·m].
        slew_limit_nm: |u(k) − u(k−1)| ≤ this (3,) [N·m per control step].
        on_step: called with k after each step (progress bars).
        observer: called after each step with (k, the measurement the controller saw, the
            torque sent [N·m]) — the log's row k; it must not block (a live viewer drops
            frames instead).
        base_tracker: where the drone base's state comes from (``at(t_s)`` → BaseEstimate,
            ``reset()``; :class:`~ama_pin.control.base_estimator.BaseTracker`): each
            measurement then carries it (``Measurement.base``), and a
            :class:`~ama_pin.core.protocols.MovingReference` is re-planned from it before the
            controller's step.

    Returns:
        The run's log (``status == "completed"``).

    Raises:
        RunFailed: the run was stopped (``exc.log`` holds the steps that ran); the backend has
            been stopped safely before this is raised.
    """
    if abs(reference.dt_s - backend.control_period_s) > 1e-9:
        raise ValueError(f"reference period {reference.dt_s} s ≠ backend control period "
                         f"{backend.control_period_s} s")
    u_max = np.asarray(torque_limit_nm, float)
    du_max = np.asarray(slew_limit_nm, float)
    u_prev = np.clip(np.asarray(tau_prev_nm, float), -u_max, u_max)
    rec = _Recorder(u_prev, u_max, du_max)
    moving = isinstance(reference, MovingReference)
    try:
        if base_tracker is not None:
            base_tracker.reset()
            if moving:   # the start pose is the plan from the base as measured at t = 0
                reference.update(0, base_tracker.at(0.0))
        meas = backend.start(reference.q_rad[0], u_prev)
        controller.reset(reference, meas, u_prev.copy())
        for k in range(len(reference)):
            if base_tracker is not None:
                meas = replace(meas, base=base_tracker.at(meas.t_s))
                if moving:
                    reference.update(k, meas.base)
            t0 = time.perf_counter()
            out = controller.step(k, meas)
            dt = time.perf_counter() - t0
            tau_cmd = np.asarray(out.tau_nm, float)
            if not np.all(np.isfinite(tau_cmd)):
                raise RunFailed(f"controller returned a non-finite torque {tau_cmd} at step {k}")
            tol = 1e-9
            violation = bool(np.any(np.abs(tau_cmd) > u_max + tol)
                             or np.any(np.abs(tau_cmd - u_prev) > du_max + tol))
            tau_sent = np.clip(np.clip(tau_cmd, u_prev - du_max, u_prev + du_max), -u_max, u_max)
            rec.add(meas, tau_cmd, tau_sent, out.qp_failed, violation, dt, out.info)
            rec_meas, meas = meas, backend.step(tau_sent)
            u_prev = tau_sent
            if observer is not None:
                observer(k, rec_meas, tau_sent)
            if on_step is not None:
                on_step(k)
    except SafetyStop as exc:
        backend.stop(exc.reason)
        exc.log = rec.log("stopped", exc.reason, backend.stats())
        raise
    except KeyboardInterrupt:
        reason = "interrupted (Ctrl-C / SIGTERM)"
        backend.stop(reason)
        failed = RunInterrupted(reason)
        failed.log = rec.log("stopped", reason, backend.stats())
        raise failed from None
    except Exception as exc:  # any bug or fault: make the arm safe first, then report it
        reason = f"{type(exc).__name__}: {exc}"
        backend.stop(reason)
        failed = exc if isinstance(exc, RunFailed) else RunFailed(reason)
        failed.log = rec.log("stopped", reason, backend.stats())
        if failed is exc:
            raise
        raise failed from exc
    backend.stop("end of run")
    return rec.log("completed", "end of run", backend.stats())
