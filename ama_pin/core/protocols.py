"""The contracts between the layers: what flows from the planner to the controller to the backend.

- :class:`JointReference` — the upper layer's output, the lower layer's input.
- :class:`Measurement` — what a backend measured at one control instant.
- :class:`Controller` / :class:`ControlOutput` — state + reference in, joint torque out;
  :class:`StepRows` — the recorder's arrays that a controller may write its steps into instead.
- :class:`Backend` — what the control loop talks to, simulated or real.
- :class:`BaseEstimate` — the drone base's pose, velocity and acceleration at a control instant (the
  estimate the controller and a moving reference use; ``Measurement.base``).
- :class:`PoseSample` / :class:`PoseSource` — timestamped drone-pose measurements (a simulated
  motion-capture sensor, a recorded file or stream; a flight-controller link implements the same).
- :class:`MovingReference` — a joint reference re-planned at every control step from the
  measurement (a world-fixed path seen from the moving base).

The Backend contract:

The same loop (:func:`ama_pin.experiment.loop.run_closed_loop`) drives a :class:`SimBackend`
(``ama_pin.sim.backend``, Pinocchio plant) or a ``CanBackend`` (``ama_pin.hardware``, MIT-mode
motors over python-can). Nothing upstream knows which one runs.

Contract:

- ``start(q_start_rad, tau_hold_nm)`` brings the backend up (configure + activate on hardware)
  and returns the first measurement at t = 0. On hardware it checks that the arm is near
  ``q_start_rad``; ``tau_hold_nm`` is the torque the motors hold the pose with.
- ``step(tau_nm)`` applies the joint torque [N·m] for one control period (the backend clamps to
  its own limits once more, whatever the controller did) and returns the measurement at the next
  control instant. A fault raises :class:`ama_pin.core.errors.SafetyStop` *after* the backend has
  made itself safe.
- ``stop(reason)`` makes the arm safe (zero torque, motors disabled); idempotent; never raises.
- ``stats()`` returns JSON-able timing statistics (period jitter, deadline misses, latency).
- the other members (:class:`Backend`'s attributes and ``set_gravity_model``,
  ``set_run_limits``, ``frame_records``) have defaults: a backend overrides what it has. A backend without its own
  ``qp_failure_limit`` counts as hardware. :class:`ama_pin.sim.mock.MockBackend` is the smallest
  one, for tests and examples.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from abc import ABC, abstractmethod
from typing import Callable, Protocol, runtime_checkable

import numpy as np

__all__ = ["JointReference", "Measurement", "ControlOutput", "Controller", "Backend",
           "QP_FAILURE_LIMIT_HARDWARE", "BaseEstimate", "PoseSample", "PoseSource",
           "MovingReference", "StepRows", "ROW_FLOATS", "ROW_FLAGS"]


@dataclass(frozen=True)
class BaseEstimate:
    """The drone base (iris base link) at one instant, in Pinocchio's free-flyer convention.

    Attributes:
        t_s: the instant [s] (run time).
        pose: (7,) position in the world [m] + quaternion xyzw (world ← base).
        velocity: (6,) spatial velocity in the base's local frame: linear Rᵀ ṗ [m/s], angular
            ω [rad/s].
        acceleration: (6,) its time derivative in the local frame: Rᵀ p̈ − ω × Rᵀ ṗ [m/s²],
            ω̇ [rad/s²].
    """

    t_s: float
    pose: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray


@dataclass(frozen=True)
class PoseSample:
    """One drone-pose measurement.

    Attributes:
        t_s: the instant the pose was taken (the sensor's timestamp, run time) [s].
        pose: (7,) position [m] + quaternion xyzw (world ← base), with the sensor's noise.
        t_arrival_s: when the sample reached the computer [s] (t_s + the sensor's latency).
    """

    t_s: float
    pose: np.ndarray
    t_arrival_s: float


@runtime_checkable
class PoseSource(Protocol):
    """Where drone poses come from: a simulated mocap, a recorded file, a live stream.

    ``reset()`` once per run, then ``poll(t_s)`` at each control instant returns the samples that
    arrived since the last poll, oldest first (the estimator predicts across their latency).
    """

    def reset(self) -> None:
        """Start a run (t = 0)."""

    def poll(self, t_s: float) -> list[PoseSample]:
        """The samples that arrived up to run time ``t_s`` [s] and were not returned before."""


@dataclass(frozen=True)
class Measurement:
    """What the backend measured at one control instant.

    Attributes:
        t_s: time since the start of the run [s].
        q_rad: measured joint positions (3,) [rad] (with encoder noise in simulation).
        dq_rad_s: measured joint velocities (3,) [rad/s].
        tau_nm: measured (or applied) joint torque (3,) [N·m], if the backend reports it.
        truth: simulation only — noise-free state and extras (e.g. ``{"q_rad": ..., "wrist_m": ...}``)
            for logging and metrics; never read by a controller.
        base: the estimated drone-base state at ``t_s`` (from a :class:`PoseSource` through the
            loop's estimator), or None when the run does not measure the drone.
    """

    t_s: float
    q_rad: np.ndarray
    dq_rad_s: np.ndarray
    tau_nm: np.ndarray | None = None
    truth: dict = field(default_factory=dict)
    base: BaseEstimate | None = None


QP_FAILURE_LIMIT_HARDWARE = 3
"""Consecutive failed QPs that stop a run on a backend that does not set its own
:attr:`Backend.qp_failure_limit` (any backend but the simulator is treated as real hardware)."""


class Backend(ABC):
    """A simulated or real arm, stepped at the control period.

    Subclasses implement :meth:`start`, :meth:`step`, :meth:`stop` and :meth:`stats`, and set
    ``name`` and ``control_period_s``; every other member has a default that a backend
    overrides when it has the thing (own torque limits, motors, a CAN log, a damped stop).

    Attributes:
        name: the backend's name in the metrics ("sim", "can", …).
        control_period_s: the control period [s].
        qp_failure_limit: consecutive failed QPs after which the run stops (None: never, as in
            simulation; default :data:`QP_FAILURE_LIMIT_HARDWARE`).
        torque_limit_nm: the backend's own joint torque limits (3,) [N·m] (None: none of its
            own; the run then plans within the controllers' limit).
        motors: the motors' configurations (their ranges quantise the measurement; None on a
            backend without motors files).
        limits_source: the file the backend's limits come from, for error messages ("": none).
    """

    name: str = "backend"
    control_period_s: float
    qp_failure_limit: int | None = QP_FAILURE_LIMIT_HARDWARE
    torque_limit_nm: np.ndarray | None = None
    motors: tuple | None = None
    limits_source: str = ""

    @abstractmethod
    def start(self, q_start_rad: np.ndarray, tau_hold_nm: np.ndarray) -> Measurement:
        """Bring the arm up and return the measurement at t = 0."""

    @abstractmethod
    def step(self, tau_nm: np.ndarray) -> Measurement:
        """Apply ``tau_nm`` for one control period; return the next measurement."""

    @abstractmethod
    def stop(self, reason: str) -> None:
        """Make the arm safe (zero torque, disabled). Idempotent, never raises."""

    @abstractmethod
    def stats(self) -> dict:
        """JSON-able timing statistics of the run so far."""

    def set_gravity_model(self, gravity_nm: Callable[[np.ndarray], np.ndarray],
                          name: str = "") -> None:
        """Give the backend the gravity torque g(q) [N·m] it holds the arm with, and the
        model's name (the start's hold and a damped stop's feed-forward on motors); the default
        ignores it."""

    def set_run_limits(self, reference_q_rad: np.ndarray, lower_rad, upper_rad,
                       velocity_rad_s) -> None:
        """Give the backend the run's joint reference (N, n) [rad] and the arm's position
        [rad] and velocity [rad/s] limits (host-side guards on motors); the default ignores
        them."""

    def frame_records(self) -> list | None:
        """The CAN frames sent and received so far, for the run's log (None: no bus)."""
        return None


@dataclass(frozen=True)
class JointReference:
    """A joint-space reference sampled at the control period.

    Attributes:
        t_s: sample times (N,) [s], t_s[0] = 0, uniform step ``dt_s``.
        q_rad: joint positions (N, 3) [rad], continuous (no 2π jumps) on one branch.
        dq_rad_s: joint velocities (N, 3) [rad/s].
        ddq_rad_s2: joint accelerations (N, 3) [rad/s²].
        wrist_m: the Cartesian wrist-centre reference (N, 3) [m] in the arm base frame.
        branch: the IK branch the reference stays on: "LU", "LD", "RU" or "RD".
    """

    t_s: np.ndarray
    q_rad: np.ndarray
    dq_rad_s: np.ndarray
    ddq_rad_s2: np.ndarray
    wrist_m: np.ndarray
    branch: str

    @property
    def dt_s(self) -> float:
        """The sample period [s]."""
        return float(self.t_s[1] - self.t_s[0])

    def __len__(self) -> int:
        return len(self.t_s)


@dataclass
class ControlOutput:
    """One control step's result.

    Attributes:
        tau_nm: joint torque to apply (3,) [N·m], after any clip inside the controller.
        tau_unclipped_nm: the controller's own command before any clip inside it (3,) [N·m]:
            the QP's solution u(k−1) + Δu*(0), or a control law's output. The loop counts a
            *violation* when this breaks |u| ≤ u_max or |u − u_prev| ≤ Δu_max (None: the same
            as ``tau_nm``); the loop's own clip of ``tau_nm`` is counted separately.
        qp_failed: the QP did not return a usable solution this step (the torque is then a safe
            fallback, e.g. the previous torque held inside the limits).
        info: extras to log, e.g. ``{"f0_hat_nm": ..., "qp_iters": ...}`` (JSON-able or arrays).
            Valid until the controller's next step: a controller may hand out the same dict and
            arrays every step, rewritten in place (the compiled MPC step does); whoever keeps
            values across steps copies them (the loop's recorder copies each into its rows).
    """

    tau_nm: np.ndarray
    qp_failed: bool = False
    info: dict = field(default_factory=dict)
    tau_unclipped_nm: np.ndarray | None = None


ROW_FLOATS = ("tau_cmd_nm", "tau_own_nm")
"""The leading columns of :attr:`StepRows.floats`, three each: the torque the controller returned
and its own command before its internal clip (``ControlOutput.tau_nm`` / ``tau_unclipped_nm``)."""
ROW_FLAGS = ("qp_failed",)
"""The leading column of :attr:`StepRows.flags` (``ControlOutput.qp_failed``)."""


@dataclass(frozen=True)
class StepRows:
    """The recorder's preallocated arrays that a controller writes each step into, row k for
    step k, in place of returning a :class:`ControlOutput` (``Controller.bind_rows``): three
    blocks, one per element type, and where each info key lies in them.

    Attributes:
        floats: (N, F) float64: columns 0–2 the torque returned, 3–5 the controller's own
            command [N·m] (:data:`ROW_FLOATS`), then the float info keys.
        flags: (N, B) bool: column 0 ``qp_failed`` (:data:`ROW_FLAGS`), then the bool info keys.
        counts: (N, I) int64: the integer info keys.
        columns: {info key: (block name "floats" | "flags" | "counts", first column, shape of
            one row's value: () or (w,))}, in the controller's order.
    """

    floats: np.ndarray
    flags: np.ndarray
    counts: np.ndarray
    columns: dict

    @classmethod
    def allocate(cls, n_rows: int, layout: dict) -> "StepRows":
        """Zeroed blocks of ``n_rows`` rows for ``layout`` ({info key: (dtype float | bool |
        int, shape () or (w,))}, in order: each key's columns follow the previous key's of its
        type)."""
        width = {"floats": 3 * len(ROW_FLOATS), "flags": len(ROW_FLAGS), "counts": 0}
        block_of = {float: "floats", bool: "flags", int: "counts"}
        columns = {}
        for key, (dtype, shape) in layout.items():
            block = block_of[dtype]
            columns[key] = (block, width[block], tuple(shape))
            width[block] += int(np.prod(shape, dtype=int))
        return cls(np.zeros((n_rows, width["floats"])), np.zeros((n_rows, width["flags"]), bool),
                   np.zeros((n_rows, width["counts"]), np.int64), columns)

    def info(self, n: int) -> dict:
        """Each info key's first ``n`` rows (copies: (n,) or (n, w))."""
        out = {}
        for key, (block, first, shape) in self.columns.items():
            arr = getattr(self, block)
            out[key] = (arr[:n, first] if not shape else arr[:n, first:first + shape[0]]).copy()
        return out


@runtime_checkable
class Controller(Protocol):
    """A joint-torque controller. ``reset`` once per run, then ``step`` every control period."""

    name: str

    def reset(self, reference: JointReference, meas: Measurement, tau_prev_nm: np.ndarray) -> None:
        """Start a run on ``reference`` from measurement ``meas``; ``tau_prev_nm`` = u(−1) [N·m]."""

    def step(self, k: int, meas: Measurement) -> ControlOutput:
        """Torque for control step k (time k·dt) given the measurement at that instant."""

    # Optional, for the loop's fast path (a controller without them is stepped by ``step``):
    #   row_layout() -> dict | None: after ``reset``, the info layout of :meth:`StepRows.allocate`
    #       when this run's every step can be written into rows, else None;
    #   bind_rows(rows: StepRows) -> Callable[[int, Measurement], None]: the function that
    #       writes step k's torque, own command, failure flag and info into row k of ``rows``
    #       (the same numbers ``step`` would return), valid until the next ``reset`` or bind.


@runtime_checkable
class MovingReference(Protocol):
    """A joint reference re-planned every control step (e.g. a world-fixed path seen from the
    moving drone base).

    It offers what a controller reads from a :class:`JointReference` — ``t_s``, ``q_rad``,
    ``dq_rad_s``, ``ddq_rad_s2``, ``wrist_m`` (N, 3) arrays, ``branch``, ``dt_s``, ``len`` — and
    the loop calls :meth:`update` with each measured base state *before* the controller's step: rows
    k … k + horizon then hold the plan made at step k (rows < k keep what was planned at their own
    step: the base-frame reference that was tracked).
    """

    t_s: np.ndarray
    q_rad: np.ndarray
    dq_rad_s: np.ndarray
    ddq_rad_s2: np.ndarray
    wrist_m: np.ndarray
    branch: str

    @property
    def dt_s(self) -> float:
        """The sample period [s]."""

    def __len__(self) -> int:
        """Number of samples N."""

    def update(self, k: int, base: BaseEstimate) -> None:
        """Re-plan rows k … k + horizon from the base state measured at step k."""
