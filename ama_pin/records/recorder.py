"""The control loop's recorder: one row per control step, preallocated, handed out as a RunLog.

The loop writes each step's measurement, the torque it sent, its checks and the step's time
into arrays made once (:meth:`Recorder.add`). The controller's part of the row comes one of two
ways:

- from the :class:`~ama_pin.core.protocols.ControlOutput` the controller returned
  (:meth:`Recorder.add` with the output's torque, own command, failure flag and ``info``): its
  ``info`` keys are stacked while they stay those of the step before; a numeric key is kept only
  when every step carries it (missing once, or first seen after step 0, and it is dropped);
- or written by the controller itself into :attr:`Recorder.rows`
  (:class:`~ama_pin.core.protocols.StepRows`, allocated for the layout the controller declared):
  the compiled step writes there, so that no per-step object is made (:meth:`Recorder.add_sent`
  then records the rest of the row).
"""

from __future__ import annotations

import time

import numpy as np

from ama_pin.core.protocols import Measurement, StepRows
from ama_pin.records.run_log import RunLog

__all__ = ["Recorder", "FIRST_CAPACITY", "ROWS"]

ROWS = ("t_s", "q_meas_rad", "dq_meas_rad_s", "q_true_rad", "dq_true_rad_s", "wrist_true_m",
        "wrist_world_true_m", "base_pose_true", "base_pose_est", "tau_sent_nm", "violation",
        "step_time_s", "clipped", "tau_cmd_nm", "qp_failed", "tau_own_nm")
"""The log's time series, in the order :meth:`Recorder.add` writes them (the last three are the
controller's: in :attr:`Recorder.rows` when the controller writes its own)."""
_BOOL_ROWS = ("qp_failed", "violation", "clipped")
_NOT_STACKED = ("info", "status", "reason", "backend_stats", "tau_start_nm", "torque_limit_nm",
                "slew_limit_nm", "wall_s")
_NUMERIC = (int, float, np.ndarray, np.floating, bool)
FIRST_CAPACITY = 4096
"""Rows allocated at the first step (a longer run doubles them as it goes)."""
_NAN3 = np.full(3, np.nan)
_NAN3.setflags(write=False)
_NAN7 = np.full(7, np.nan)
_NAN7.setflags(write=False)


def _grown(arr: np.ndarray) -> np.ndarray:
    out = np.zeros((2 * len(arr),) + arr.shape[1:], dtype=arr.dtype)
    out[:len(arr)] = arr
    return out


class Recorder:
    """Collects one row per step into arrays preallocated for ``n_steps`` rows (at most
    :data:`FIRST_CAPACITY` at first, doubled when a run is longer) and hands them out as a
    :class:`RunLog`.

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
        self.cap = max(min(int(n_steps), FIRST_CAPACITY), 1)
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
        self._rows = [self.arrays[k] for k in ROWS if k in self.arrays]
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
        """Row n of the arrays of ``ROWS[:len(values)]`` (made at the first row)."""
        n = self.n
        if n == 0:
            for key, value in zip(ROWS, values):
                value = np.asarray(value, dtype=bool if key in _BOOL_ROWS else float)
                self.arrays[key] = np.zeros((self.cap,) + value.shape, dtype=value.dtype)
            self._rows = [self.arrays[k] for k in ROWS[:len(values)]]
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
        info = {k: v[:n].copy() for k, v in self.info.items() if v is not None}
        if self.rows is not None:
            info = self.rows.info(n)
        return RunLog(**arrays, info=info, status=status, reason=reason, backend_stats=stats,
                      **self.extras, wall_s=time.perf_counter() - self.t0)
