"""Metrics of one closed-loop run: the paper's Tables 5–6 and the limits' bookkeeping.

Errors are taken at the control instants, true state (simulation) minus reference sample k:

- ``rms_cartesian_m`` — √(mean_k ‖p_k − p_ref,k‖²), the RMS of the Euclidean wrist-centre error
  (paper Table 5); ``rms_axis_m`` — per axis x, y, z (paper Table 8).
- ``rms_joint_rad``, ``rms_joint_vel_rad_s`` — per joint, of q − q_ref and q̇ − q̇_ref (Table 6).
- ``rms_cartesian_last_1s_m`` — the Cartesian RMS over the last second (has a run recovered?);
  ``max_abs_joint_vel_rad_s`` — max_k |q̇| per joint (a run that diverges spins up).
- ``max_abs_torque_nm`` — max_k |u_k| per joint; ``max_abs_torque_step_nm`` — max_k |u_k − u_{k−1}|
  per joint, with u_{−1} the start torque.
- ``constraint_violations`` — steps where the controller's own command (before any clip inside
  the controller) broke either limit; ``clipped_steps`` — steps where the loop's last-line clamp
  changed the torque the controller returned; ``qp_failures`` — steps flagged by the controller.
- ``qp_steps`` — how the MPC's QP was solved, counted over the steps (present when the
  controller logs ``qp_solver``): ``shortcut`` (the unconstrained minimiser was feasible: no QP),
  ``active_set`` (the compiled step's warm active set), ``proxqp`` (ProxQP: every constrained step
  of the Python step, the compiled step's fallback when the warm active set did not converge),
  ``failures`` (of those, the steps whose QP failed).
- ``backend_torque_clamps`` — joint-steps whose torque the backend itself had to clamp to its
  (motors file) limit: with one set of limits this never happens, so each is a fault;
  ``faults`` — constraint violations + QP failures + backend clamps.
- ``dropped_replies`` — steps whose motor reply the backend lost, the controller given the
  previous measurement again (``[sensor] reply_drop`` in simulation; 0 when the backend does not
  count them).
- ``slew_saturation_fraction`` — fraction of joint-steps with |Δu| on its limit
  (|Δu| ≥ (1 − 10⁻⁴)·Δu_max); ``torque_saturation_fraction`` — the same for |u| on u_max;
  ``slew_limited_step_fraction``, ``torque_limited_step_fraction`` — fraction of *steps* with any
  joint on that limit (the limit was active on that step).
- ``rms_cartesian_world_m``, ``rms_axis_world_m``, ``max_cartesian_error_world_m`` — the same
  errors in the world: the true wrist centre in the world (the plant's true base pose through
  Pinocchio's frame placements on the floating model) minus the world-fixed path (a base-frame
  reference is mapped into the world through the hover pose); present when the log has the
  world wrist (simulation).
- ``status`` — the loop's ("completed" / "stopped"), or "lost" for a completed run whose
  last-second RMS is above 50 mm (:mod:`ama_pin.core.verdict`); ``nan_rows`` — per logged channel
  with a NaN, how many steps hold one (absent when none does).
- ``control_step_us`` — median, 99th percentile and max of the controller's step time [µs];
  ``wall_s`` — wall time of the whole loop [s].
"""

from __future__ import annotations

from dataclasses import fields

import numpy as np

from ama_pin.core.protocols import JointReference
from ama_pin.core.rms import rms
from ama_pin.control.kernels import SOLVER_ACTIVE_SET, SOLVER_NONE, SOLVER_PROXQP
from ama_pin.control.settings import AT_LIMIT
from ama_pin.core.verdict import nan_rows, tracking_status
from ama_pin.records.run_log import RunLog, wrist_trace_m



def compute_metrics(reference: JointReference, log: RunLog, geometry,
                    world_reference_m: np.ndarray | None = None) -> dict:
    """The metrics of ``log`` against ``reference`` (see the module docstring); JSON-able.

    ``geometry`` is the run's arm geometry (``Arm.geometry``), for the wrist trace of a log
    whose backend reported none (:func:`~ama_pin.records.run_log.wrist_trace_m`);
    ``world_reference_m`` (N, 3) the world-fixed wrist path [m] of the world-frame metrics.
    """
    n = len(log)
    if n == 0:
        raise ValueError("the log has no steps")
    if n > len(reference):
        raise ValueError(f"log has {n} steps, the reference only {len(reference)} samples")
    e_p = wrist_trace_m(log, geometry) - reference.wrist_m[:n]
    e_q = log.q_true_rad - reference.q_rad[:n]
    e_dq = log.dq_true_rad_s - reference.dq_rad_s[:n]
    u = np.asarray(log.tau_sent_nm, float)
    du = np.diff(np.vstack([np.asarray(log.tau_start_nm, float)[None, :], u]), axis=0)
    slew = np.asarray(log.slew_limit_nm, float)
    u_max = np.asarray(log.torque_limit_nm, float)
    step_us = np.asarray(log.step_time_s, float) * 1e6
    err_norm = np.linalg.norm(e_p, axis=1)
    dt = float(np.median(np.diff(log.t_s))) if n > 1 else 1.0
    last = err_norm[-max(1, int(round(1.0 / dt))):]
    rms_last = rms(last)
    out = {
        "n_steps": n,
        "status": tracking_status(log.status, rms_last),
        "rms_cartesian_m": rms(err_norm),
        "rms_axis_m": rms(e_p, axis=0).tolist(),
        "max_cartesian_error_m": float(np.max(err_norm)),
        "rms_cartesian_last_1s_m": rms_last,
        "rms_joint_rad": rms(e_q, axis=0).tolist(),
        "rms_joint_vel_rad_s": rms(e_dq, axis=0).tolist(),
        "max_abs_joint_vel_rad_s": np.max(np.abs(log.dq_true_rad_s), axis=0).tolist(),
        "max_abs_torque_nm": np.max(np.abs(u), axis=0).tolist(),
        "max_abs_torque_step_nm": np.max(np.abs(du), axis=0).tolist(),
        "constraint_violations": int(np.sum(log.violation)),
        "clipped_steps": int(np.sum(log.clipped)),
        "qp_failures": int(np.sum(log.qp_failed)),
        "backend_torque_clamps": int(log.backend_stats.get("torque_clamps", 0)),
        "dropped_replies": int(log.backend_stats.get("dropped_replies", 0)),
        "faults": int(np.sum(log.violation)) + int(np.sum(log.qp_failed))
        + int(log.backend_stats.get("torque_clamps", 0)),
        "slew_saturation_fraction": float(np.mean(np.abs(du) >= AT_LIMIT * slew)),
        "torque_saturation_fraction": float(np.mean(np.abs(u) >= AT_LIMIT * u_max)),
        "slew_limited_step_fraction": float(np.mean(np.any(np.abs(du) >= AT_LIMIT * slew,
                                                           axis=1))),
        "torque_limited_step_fraction": float(np.mean(np.any(np.abs(u) >= AT_LIMIT * u_max,
                                                             axis=1))),
        "control_step_us": {"median": float(np.median(step_us)),
                            "p99": float(np.percentile(step_us, 99)),
                            "max": float(np.max(step_us))},
        "wall_s": float(log.wall_s),
    }
    if "qp_solver" in log.info:
        out["qp_steps"] = qp_counts(log.info["qp_solver"], log.qp_failed)
    out.update(world_metrics(log, world_reference_m))
    nan = nan_rows({f.name: getattr(log, f.name) for f in fields(log)}
                   | {f"info_{k}": v for k, v in log.info.items()})
    if nan:
        out["nan_rows"] = nan
    return out


def qp_counts(solver, failed) -> dict:
    """Steps per way the QP was solved: ``solver`` (N,) the steps' ``qp_solver`` codes
    (:data:`~ama_pin.control.kernels.SOLVER_NONE` / ``_ACTIVE_SET`` / ``_PROXQP``), ``failed``
    (N,) the steps' QP-failure flags."""
    solver = np.asarray(solver).astype(int)
    return {"shortcut": int(np.count_nonzero(solver == SOLVER_NONE)),
            "active_set": int(np.count_nonzero(solver == SOLVER_ACTIVE_SET)),
            "proxqp": int(np.count_nonzero(solver == SOLVER_PROXQP)),
            "failures": int(np.count_nonzero(np.asarray(failed, bool)))}


def world_metrics(log: RunLog, world_reference_m: np.ndarray | None) -> dict:
    """The world-frame wrist errors (empty without a world wrist truth or reference)."""
    n = len(log)
    world = np.asarray(log.wrist_world_true_m, float)
    if world_reference_m is None or world.shape != (n, 3) or not np.all(np.isfinite(world)):
        return {}
    e_w = world - np.asarray(world_reference_m, float)[:n]
    norm = np.linalg.norm(e_w, axis=1)
    return {"rms_cartesian_world_m": rms(norm),
            "rms_axis_world_m": rms(e_w, axis=0).tolist(),
            "max_cartesian_error_world_m": float(np.max(norm))}
