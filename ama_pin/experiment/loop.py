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
                                    MovingReference, StepRows)
from ama_pin.records.run_log import RunLog


VIOLATION_TOL_NM = 1e-6
"""A command breaks a limit when it exceeds it by more than this [N·m]: 20 ppm of the slew limit,
above the QP solver's tolerance (eps_abs 1e-7 on the Δu/Δu_max-scaled problem, 5e-9 N·m)."""


def outside_limits(tau_nm, u_prev_nm, u_max_nm, du_max_nm, tol_nm: float = VIOLATION_TOL_NM
                   ) -> bool:
    """Whether ``tau_nm`` breaks |u| ≤ u_max or |u − u_prev| ≤ Δu_max by more than ``tol_nm``
    (sequences of one length: arrays, or the lists of floats the loop checks in)."""
    for t, p, m, d in zip(tau_nm, u_prev_nm, u_max_nm, du_max_nm):
        if abs(t) > m + tol_nm or abs(t - p) > d + tol_nm:
            return True
    return False


def clamp(tau_nm: list, u_prev_nm: list, u_max_nm: list, du_max_nm: list) -> list:
    """``tau_nm`` clamped to the slew limit around ``u_prev_nm``, then to ±``u_max_nm`` (lists of
    floats [N·m]): ``np.clip(np.clip(tau, u_prev − Δu_max, u_prev + Δu_max), −u_max, u_max)``
    (each bound as ``min``/``max`` would take it, in conditional expressions: 3× cheaper)."""
    out = []
    for t, p, m, d in zip(tau_nm, u_prev_nm, u_max_nm, du_max_nm):
        lo, hi = p - d, p + d
        t = lo if lo > t else t          # max(t, lo)
        t = hi if hi < t else t          # min(t, hi)
        t = -m if -m > t else t          # max(t, −m)
        out.append(m if m < t else t)    # min(t, m)
    return out


_ROWS = ("t_s", "q_meas_rad", "dq_meas_rad_s", "q_true_rad", "dq_true_rad_s", "wrist_true_m",
         "wrist_world_true_m", "base_pose_true", "base_pose_est", "tau_sent_nm", "violation",
         "step_time_s", "clipped", "tau_cmd_nm", "qp_failed", "tau_own_nm")
"""The log's time series, in the order :meth:`_Recorder.add` writes them (the last three are the
controller's: in :attr:`_Recorder.rows` when the controller writes its own)."""
_BOOL_ROWS = ("qp_failed", "violation", "clipped")
_NOT_STACKED = ("info", "status", "reason", "backend_stats", "tau_start_nm", "torque_limit_nm",
                "slew_limit_nm", "wall_s")
_NUMERIC = (int, float, np.ndarray, np.floating, bool)
_FIRST_CAPACITY = 4096
"""Rows allocated at the first step (a longer run doubles them as it goes)."""
_NAN3 = np.full(3, np.nan)
_NAN3.setflags(write=False)
_NAN7 = np.full(7, np.nan)
_NAN7.setflags(write=False)


def _grown(arr: np.ndarray) -> np.ndarray:
    out = np.zeros((2 * len(arr),) + arr.shape[1:], dtype=arr.dtype)
    out[:len(arr)] = arr
    return out


class _Recorder:
    """Collects one row per step into arrays preallocated for ``n_steps`` rows (at most
    :data:`_FIRST_CAPACITY` at first, doubled when a run is longer) and hands them out as a
    :class:`RunLog`.

    The loop writes each step's measurement, the torque it sent, its checks and the step's
    time. The controller's part of the row comes one of two ways: from the
    :class:`~ama_pin.core.protocols.ControlOutput` it returned (:meth:`add`; its ``info`` keys
    are stacked while they stay those of the step before; a numeric key is kept only when every
    step carries it: missing once, or first seen after step 0, and it is dropped); or written
    by the controller itself into :attr:`rows` (:class:`~ama_pin.core.protocols.StepRows`,
    allocated for the layout it declared, :meth:`hold_rows`): the compiled step writes there, so
    that no per-step object is made (:meth:`add_sent` records the rest of the row).

    Args:
        tau_start_nm, torque_limit_nm, slew_limit_nm: u(−1) and the limits the loop checks
            (3,) [N·m] (stored beside the rows).
        n_steps: the run's expected number of steps.

    Attributes:
        rows: the controller's blocks (:class:`StepRows`, :meth:`hold_rows`), or None (its part
            comes with :meth:`add`); replaced when they grow (:attr:`cap`: the rows allocated).
    """

    def __init__(self, tau_start_nm=None, torque_limit_nm=None, slew_limit_nm=None,
                 n_steps: int = 0):
        self.extras = {"tau_start_nm": tau_start_nm, "torque_limit_nm": torque_limit_nm,
                       "slew_limit_nm": slew_limit_nm}
        self.extras = {k: np.array(v, float) for k, v in self.extras.items() if v is not None}
        self.cap = max(min(int(n_steps), _FIRST_CAPACITY), 1)
        self.n = 0
        self.arrays: dict[str, np.ndarray] = {}
        self.info: dict[str, np.ndarray | None] = {}
        self._rows: list[np.ndarray] = []
        self._info_keys: tuple = ()
        self._info_rows: list[np.ndarray | None] = []
        self.rows: StepRows | None = None
        self.t0 = time.perf_counter()

    def hold_rows(self, layout: dict) -> StepRows:
        """Allocate :attr:`rows` for the controller's info ``layout`` (``Controller.row_layout``;
        before the first row): from now on the controller writes its part of each row there."""
        if self.n:
            raise RuntimeError("the controller's rows are allocated before the first row")
        self.rows = StepRows.allocate(self.cap, layout)
        return self.rows

    def grow(self) -> None:
        """Twice the rows for every array (the controller's blocks too: bind them again)."""
        self.cap *= 2
        self.arrays = {k: _grown(a) for k, a in self.arrays.items()}
        self.info = {k: None if a is None else _grown(a) for k, a in self.info.items()}
        self._rows = [self.arrays[k] for k in _ROWS if k in self.arrays]
        self._info_rows = [self.info.get(k) for k in self._info_keys]
        if self.rows is not None:
            r = self.rows
            self.rows = StepRows(_grown(r.floats), _grown(r.flags), _grown(r.counts), r.columns)

    def _add_info(self, info: dict) -> None:
        """The general path: keys new, missing or reordered since the step before."""
        n, store = self.n, self.info
        for key, value in info.items():
            if not isinstance(value, _NUMERIC) or (key in store and store[key] is None):
                continue
            if key not in store:
                if n:                          # appeared late: not stacked
                    store[key] = None
                    continue
                value = np.asarray(value)
                store[key] = np.zeros((self.cap,) + value.shape, dtype=value.dtype)
            store[key][n] = value
        for key, arr in store.items():         # a key missing on this step is not stacked
            if arr is not None and key not in info:
                store[key] = None
        self._info_keys = tuple(info)
        self._info_rows = [store.get(k) for k in self._info_keys]

    def _write(self, values: tuple) -> None:
        """Row n of the arrays of ``_ROWS[:len(values)]`` (made at the first row)."""
        n = self.n
        if n == 0:
            for key, value in zip(_ROWS, values):
                value = np.asarray(value, dtype=bool if key in _BOOL_ROWS else float)
                self.arrays[key] = np.zeros((self.cap,) + value.shape, dtype=value.dtype)
            self._rows = [self.arrays[k] for k in _ROWS[:len(values)]]
        elif n >= self.cap:
            self.grow()
        for arr, value in zip(self._rows, values):
            arr[n] = value

    @staticmethod
    def _measured(meas: Measurement, tau_sent, violation, dt, clipped) -> tuple:
        truth = meas.truth
        return (meas.t_s, meas.q_rad, meas.dq_rad_s, truth.get("q_rad", meas.q_rad),
                truth.get("dq_rad_s", meas.dq_rad_s), truth.get("wrist_m", _NAN3),
                truth.get("wrist_world_m", _NAN3), truth.get("base_pose", _NAN7),
                _NAN7 if meas.base is None else meas.base.pose, tau_sent, violation, dt,
                clipped)

    def add_sent(self, meas: Measurement, tau_sent, violation, dt, clipped=False) -> None:
        """The loop's part of the row of a step whose controller wrote its own into
        :attr:`rows`: the measurement the controller saw, the torque sent, the checks, the
        step's time [s]."""
        self._write(self._measured(meas, tau_sent, violation, dt, clipped))
        self.n += 1

    def add(self, meas: Measurement, tau_cmd, tau_sent, qp_failed, violation, dt, info,
            tau_own=None, clipped=False) -> None:
        """A whole row: the loop's part (as :meth:`add_sent`) and the controller's output (its
        torque, failure flag, ``info`` and own command, default the torque)."""
        self._write(self._measured(meas, tau_sent, violation, dt, clipped)
                    + (tau_cmd, qp_failed, tau_cmd if tau_own is None else tau_own))
        n = self.n
        if n and tuple(info) == self._info_keys:
            for arr, value in zip(self._info_rows, info.values()):
                if arr is not None and isinstance(value, _NUMERIC):
                    arr[n] = value
        else:
            self._add_info(info)
        self.n = n + 1

    def log(self, status: str, reason: str, stats: dict) -> RunLog:
        """The rows so far as a :class:`RunLog` (copies)."""
        empty = {"t_s": (0,), "step_time_s": (0,), **{k: (0,) for k in _BOOL_ROWS},
                 "base_pose_true": (0, 7), "base_pose_est": (0, 7)}
        n = self.n
        arrays = {}
        own = {}
        if self.rows is not None:
            own = {"tau_cmd_nm": self.rows.floats[:n, 0:3], "tau_own_nm": self.rows.floats[:n, 3:6],
                   "qp_failed": self.rows.flags[:n, 0]}
        for key in RunLog.__dataclass_fields__:
            if key in _NOT_STACKED:
                continue
            if key in own:
                arrays[key] = own[key].copy()
            elif key in self.arrays:
                arrays[key] = self.arrays[key][:n].copy()
            else:
                arrays[key] = np.zeros(empty.get(key, (0, 3)),
                                       dtype=bool if key in _BOOL_ROWS else float)
        info = (self.rows.info(n) if self.rows is not None else
                {k: v[:n].copy() for k, v in self.info.items() if v is not None})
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
    rec = _Recorder(u_prev, u_max, du_max, len(reference))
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
        # no measurement carries a base state: the controller's layout then holds every step).
        # Its class's own method only: a wrapper that hands other attributes on to the
        # controller inside (a state estimator, an observer) steps through ``step``
        layout = getattr(type(controller), "row_layout", None)
        layout = layout(controller) if layout is not None and base_tracker is None else None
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
                row = rec.rows.floats[k, :6].tolist()
                cmd, own = row[:3], row[3:]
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
