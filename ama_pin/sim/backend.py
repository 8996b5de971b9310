"""SimBackend: the :class:`~ama_pin.core.protocols.Backend` protocol on the simulated plant."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ama_pin.core.protocols import Backend, Measurement
from ama_pin.sim.actuator import Actuator
from ama_pin.sim.plant import Plant
from ama_pin.sim.sensor import IdealSensor


NOISE_BLOCK = 1024
"""Measurements whose encoder noise is drawn in one call (the same numbers as one call per
measurement: numpy's generator fills arrays from its stream in order)."""


@dataclass(frozen=True)
class EncoderNoise:
    """Gaussian, white encoder noise on the measured state.

    Attributes:
        q_sigma_rad: standard deviation on q [rad].
        dq_sigma_rad_s: standard deviation on q̇ [rad/s].
    """

    q_sigma_rad: float = 0.0
    dq_sigma_rad_s: float = 0.0


def _clamp(tau_nm: list, limits: tuple[list, list]) -> tuple[int, list]:
    """(how many of ``tau_nm`` exceed their limit by more than 1e-9 N·m, ``tau_nm`` clamped to
    ±limit) on Python floats; ``limits`` = (limit, limit + 1e-9) [N·m]. The numbers of
    ``np.sum(np.abs(tau) > limit + 1e-9)`` and ``np.clip(tau, -limit, limit)`` (a NaN stays
    NaN and is not counted)."""
    over, out = 0, []
    for t, m, m_tol in zip(tau_nm, *limits):
        if abs(t) > m_tol:
            over += 1
        t = -m if -m > t else t          # max(t, −m)
        out.append(m if m < t else t)    # min(t, m)
    return over, out


class SimBackend(Backend):
    """The simulated arm, stepped at the control period.

    Args:
        plant: the plant (reset by :meth:`start`).
        dt_s: control period [s].
        noise: encoder noise on the measurement (default: none).
        seed: seed of the noise generator.
        torque_limit_nm: the "motor" clamps torques to ±this (3,) [N·m] (default: the arm's).
        actuator: input delay and torque gain between the clamped command and the joints
            (default: none, the command reaches the joints at once and exactly).
        sensor: what measures and actuates (:mod:`ama_pin.sim.sensor`): ideal (default) or
            the MIT-mode motors' quantised, filtered replies and quantised torque.
        reply_drop: probability per step that the motors' reply is lost, 0 ≤ p < 1 (default
            0): the step then returns the previous measurement's q, q̇ and τ again (its time and
            truth are the step's own); the sensor still runs (its filters are the motors').
        drop_seed: seed of the drop draws (a generator of its own, one uniform per step, so the
            drops leave the encoder noise unchanged; any ``numpy.random.default_rng`` seed).

    Attributes:
        start_velocity_rad_s: the joint velocity the plant starts with at :meth:`start` (None:
            at rest). A world-fixed run sets it to its reference's q̇(0): the arm was holding
            its start point in the world, as the drone sways, before the run began.
    """

    name = "sim"
    qp_failure_limit = None  # a simulated run records QP failures and goes on

    def __init__(self, plant: Plant, dt_s: float, noise: EncoderNoise | None = None,
                 seed: int = 0, torque_limit_nm=None, actuator: Actuator | None = None,
                 sensor=None, reply_drop: float = 0.0, drop_seed=0):
        if dt_s <= 0:
            raise ValueError(f"dt_s must be > 0, got {dt_s}")
        if not 0.0 <= reply_drop < 1.0:
            raise ValueError(f"reply_drop must be in [0, 1), got {reply_drop}")
        self.reply_drop, self.drop_seed = float(reply_drop), drop_seed
        self._drop_rng = np.random.default_rng(drop_seed)
        self._dropped = 0
        self._last: tuple | None = None
        self.plant = plant
        self.control_period_s = float(dt_s)
        self.noise = noise or EncoderNoise()
        self.seed = seed
        self.torque_limit_nm = (plant.arm.torque_limit_nm if torque_limit_nm is None
                                else torque_limit_nm)
        self.sensor = sensor or IdealSensor()
        self._rng = np.random.default_rng(seed)
        self._noise_block = np.zeros((0, 2, plant.n))
        self._noise_i = 0
        self._k = 0
        self._stopped = True
        self._stop_reason = ""
        self._plant_wall_s = 0.0
        self._clamps = 0
        self._tau = np.zeros(plant.n)
        self.actuator = actuator or Actuator(self.control_period_s)
        self.start_velocity_rad_s: np.ndarray | None = None

    @property
    def torque_limit_nm(self) -> np.ndarray:
        """The motor's torque limit (n,) [N·m]: :meth:`step` clamps to ±this."""
        return self._torque_limit_nm

    @torque_limit_nm.setter
    def torque_limit_nm(self, value) -> None:
        limit = np.array(value, float)
        limit.setflags(write=False)
        self._torque_limit_nm = limit
        # the per-step clamp on Python floats (cheaper than numpy calls on n = 3)
        self._limit_lists = (limit.tolist(), (limit + 1e-9).tolist())

    def _noise(self) -> np.ndarray:
        """The next measurement's encoder noise (2, n): σ_q and σ_q̇ times the generator's
        standard-normal stream in order (q then q̇, step by step), drawn and scaled
        :data:`NOISE_BLOCK` measurements at a time (each number the product σ·z it would be
        one measurement at a time)."""
        if self._noise_i >= len(self._noise_block):
            sigma = np.array([self.noise.q_sigma_rad, self.noise.dq_sigma_rad_s])
            self._noise_block = (self._rng.standard_normal((NOISE_BLOCK, 2, self.plant.n))
                                 * sigma[None, :, None])
            self._noise_i = 0
        self._noise_i += 1
        return self._noise_block[self._noise_i - 1]

    def _measure(self) -> Measurement:
        q, dq = self.plant.state()
        z = self._noise()
        q_meas = q + z[0]
        dq_meas = dq + z[1]
        t_s = self._k * self.control_period_s
        q_meas, dq_meas, tau_meas = self.sensor.measure(t_s, q_meas, dq_meas, self._tau)
        if self.reply_drop:  # no draw and no copy on the control path without drops
            if self._last is not None and self._drop_rng.random() < self.reply_drop:
                self._dropped += 1
                q_meas, dq_meas, tau_meas = (a.copy() for a in self._last)
            else:
                self._last = (np.array(q_meas, float), np.array(dq_meas, float),
                              np.array(tau_meas, float))
        wrist, wrist_world = self.plant.wrist_positions()
        truth = {"q_rad": q, "dq_rad_s": dq, "wrist_m": wrist, "wrist_world_m": wrist_world,
                 "base_pose": self.plant.base_pose()}
        return Measurement(t_s, q_meas, dq_meas, tau_meas, truth)

    def start(self, q_start_rad, tau_hold_nm) -> Measurement:
        """Reset the plant at ``q_start_rad`` (t = 0; at rest, or at ``start_velocity_rad_s``)
        and return the first measurement."""
        self.plant.reset(q_start_rad, self.start_velocity_rad_s)
        self._rng = np.random.default_rng(self.seed)
        self._noise_block = np.zeros((0, 2, self.plant.n))
        self._noise_i = 0
        self._k = 0
        self._drop_rng = np.random.default_rng(self.drop_seed)
        self._dropped = 0
        self._last = None
        self._tau = self.sensor.command(np.clip(np.asarray(tau_hold_nm, float),
                                                -self.torque_limit_nm, self.torque_limit_nm))
        self.sensor.reset(0.0, np.asarray(q_start_rad, float), np.zeros(self.plant.n), self._tau)
        self._stopped = False
        self._stop_reason = ""
        self._plant_wall_s = 0.0
        self._clamps = 0
        self.actuator.reset(self._tau)
        return self._measure()

    def step(self, tau_nm) -> Measurement:
        """Hold ``tau_nm`` (clamped to the motor limit) for one control period."""
        if self._stopped:
            raise RuntimeError(f"SimBackend.step after stop ({self._stop_reason or 'not started'})")
        clamps, clamped = _clamp(np.asarray(tau_nm, float).tolist(), self._limit_lists)
        self._clamps += clamps
        self._tau = self.sensor.command(np.array(clamped))
        t0 = time.perf_counter()
        q_now = self.plant.state()[0] if self.actuator.ripple_fraction else None
        for tau, duration_s in self.actuator.segments(self._tau, q_now):
            self.plant.advance(tau, duration_s)
        self._plant_wall_s += time.perf_counter() - t0
        self._k += 1
        return self._measure()

    def stop(self, reason: str) -> None:
        """Zero torque; idempotent; never raises."""
        if not self._stopped:
            self._stopped = True
            self._stop_reason = reason
            self._tau = np.zeros(self.plant.n)

    @property
    def stopped(self) -> bool:
        """Whether :meth:`stop` was called since the last :meth:`start`."""
        return self._stopped

    def stats(self) -> dict:
        """Steps run, plant integration wall time [s], sensor, torque clamps, dropped replies,
        stop reason."""
        return {"backend": self.name, "control_steps": self._k,
                "plant_steps_per_control_step": int(np.ceil(self.control_period_s
                                                             / self.plant.step_s - 1e-9)),
                "plant_wall_s": self._plant_wall_s, "sensor": self.sensor.name,
                "torque_clamps": self._clamps, "dropped_replies": self._dropped,
                "stop_reason": self._stop_reason}
