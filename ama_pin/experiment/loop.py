"""The control loop: one loop for every backend, with the safety net around it.

Each control step: measurement → controller → check and clamp → backend. The loop never trusts
the controller: it counts a **violation** when the controller's *own* command (the QP's solution
or the law's output before any clip inside the controller, ``ControlOutput.tau_unclipped_nm``)
breaks |u| ≤ u_max or |u − u_prev| ≤ Δu_max by more than :data:`VIOLATION_TOL_NM`; then, as a
last line, it clamps the torque the controller returned and counts the steps where that clamp
changed it (``clipped``). Any exception (a controller
bug, a backend fault, Ctrl-C) stops the backend safely first and is re-raised as
:class:`~ama_pin.core.errors.RunFailed` carrying the log of the steps that ran.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from typing import Callable

import numpy as np

from ama_pin.core.errors import RunFailed, RunInterrupted, SafetyStop
from ama_pin.core.protocols import (Backend, Controller, JointReference, Measurement,
                                    MovingReference)
from ama_pin.records.recorder import Recorder
from ama_pin.records.run_log import RunLog


VIOLATION_TOL_NM = 1e-6
"""A command breaks a limit when it exceeds it by more than this [N·m]: 20 ppm of the slew limit,
above the QP solver's tolerance (eps_abs 1e-7 on the Δu/Δu_max-scaled problem, 5e-9 N·m)."""


def outside_limits(tau_nm, u_prev_nm, u_max_nm, du_max_nm, tol_nm: float = VIOLATION_TOL_NM
                   ) -> bool:
    """Whether ``tau_nm`` breaks |u| ≤ u_max or |u − u_prev| ≤ Δu_max by more than ``tol_nm``
    (sequences of one length: arrays, or the lists of floats the loop checks in)."""
    return any(abs(t) > m + tol_nm or abs(t - p) > d + tol_nm
               for t, p, m, d in zip(tau_nm, u_prev_nm, u_max_nm, du_max_nm))


def clamp(tau_nm: list, u_prev_nm: list, u_max_nm: list, du_max_nm: list) -> list:
    """``tau_nm`` clamped to the slew limit around ``u_prev_nm``, then to ±``u_max_nm`` (lists of
    floats [N·m]): ``np.clip(np.clip(tau, u_prev − Δu_max, u_prev + Δu_max), −u_max, u_max)``."""
    return [min(max(min(max(t, p - d), p + d), -m), m)
            for t, p, m, d in zip(tau_nm, u_prev_nm, u_max_nm, du_max_nm)]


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
    rec = Recorder(u_prev, u_max, du_max, len(reference))
    # the per-step checks and clamps on Python floats (3 joints: cheaper than numpy calls)
    u_max_l, du_max_l, prev = u_max.tolist(), du_max.tolist(), u_prev.tolist()
    isfinite = math.isfinite
    moving = isinstance(reference, MovingReference)
    try:
        if base_tracker is not None:
            base_tracker.reset()
            if moving:   # the start pose is the plan from the base as measured at t = 0
                reference.update(0, base_tracker.at(0.0))
        meas = backend.start(reference.q_rad[0], u_prev)
        controller.reset(reference, meas, u_prev.copy())
        # the fast path: a controller that writes its steps into the recorder's rows (only when
        # no measurement carries a base state: the controller's layout then holds every step)
        layout = getattr(controller, "row_layout", None)
        layout = layout() if layout is not None and base_tracker is None else None
        step_into = None if layout is None else controller.bind_rows(rec.hold_rows(layout))
        for k in range(len(reference)):
            if base_tracker is not None:
                meas = replace(meas, base=base_tracker.at(meas.t_s))
                if moving:
                    reference.update(k, meas.base)
            if step_into is not None:
                if k == rec.cap:                # the rows grow: the controller is bound again
                    rec.grow()
                    step_into = controller.bind_rows(rec.rows)
                t0 = time.perf_counter()
                step_into(k, meas)
                dt = time.perf_counter() - t0
                row = rec.rows.floats[k]
                cmd, own = row[0:3].tolist(), row[3:6].tolist()
                out = None
            else:
                t0 = time.perf_counter()
                out = controller.step(k, meas)
                dt = time.perf_counter() - t0
                tau_cmd = np.asarray(out.tau_nm, float)
                cmd = tau_cmd.tolist()
                tau_own = (tau_cmd if out.tau_unclipped_nm is None
                           else np.asarray(out.tau_unclipped_nm, float))
                own = cmd if out.tau_unclipped_nm is None else tau_own.tolist()
            if not all(map(isfinite, cmd)):
                raise RunFailed(f"controller returned a non-finite torque {cmd} at step {k}")
            violation = outside_limits(own, prev, u_max_l, du_max_l)
            sent = clamp(cmd, prev, u_max_l, du_max_l)
            tau_sent = np.array(sent)
            if out is None:
                rec.add_sent(meas, tau_sent, violation, dt, sent != cmd)
            else:
                rec.add(meas, tau_cmd, tau_sent, out.qp_failed, violation, dt, out.info,
                        tau_own, sent != cmd)
            rec_meas, meas = meas, backend.step(tau_sent)
            prev = sent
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
