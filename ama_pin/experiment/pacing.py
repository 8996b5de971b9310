"""Wall-clock pacing of a simulated run: what is seen live is what would happen on the arm.

:class:`RealtimeBackend` wraps any backend and returns the measurement of step k + 1 no earlier
than ``t_start + (k + 1)·dt`` on the wall clock (absolute deadlines, so a slow step does not
shift the ones after it). A CAN backend paces itself; the simulator goes as fast as it can
unless wrapped.
"""

from __future__ import annotations

import time
from typing import Callable

from ama_pin.core.protocols import Backend, Measurement
from ama_pin.hardware.timing import wait_until

__all__ = ["RealtimeBackend"]


class RealtimeBackend(Backend):
    """``backend`` paced to the wall clock (every other member of the contract is the wrapped
    backend's).

    Args:
        backend: the backend to pace (normally :class:`~ama_pin.sim.backend.SimBackend`).
        clock: the wall clock [s] (default ``time.perf_counter``).
        sleep_until: sleeps until a clock time and returns the wake-up time (default
            :func:`~ama_pin.hardware.timing.wait_until`).
    """

    def __init__(self, backend: Backend, clock: Callable[[], float] = time.perf_counter,
                 sleep_until: Callable[[float], float] = wait_until):
        self.inner = backend
        self._clock, self._sleep_until = clock, sleep_until
        self._t0_s = 0.0
        self._k = 0
        self.late_steps = 0  # steps whose deadline had passed when they were asked for

    @property
    def name(self) -> str:
        """The wrapped backend's name."""
        return self.inner.name

    @property
    def control_period_s(self) -> float:
        """The wrapped backend's control period [s]."""
        return self.inner.control_period_s

    @property
    def qp_failure_limit(self) -> int | None:
        """The wrapped backend's limit of consecutive failed QPs."""
        return self.inner.qp_failure_limit

    @property
    def torque_limit_nm(self):
        """The wrapped backend's torque limits [N·m] (or None)."""
        return self.inner.torque_limit_nm

    @property
    def motors(self):
        """The wrapped backend's motors (or None)."""
        return self.inner.motors

    @property
    def limits_source(self) -> str:
        """Where the wrapped backend's limits come from."""
        return self.inner.limits_source

    def set_gravity_model(self, gravity_nm, name: str = "") -> None:
        """Hand g(q) to the wrapped backend."""
        self.inner.set_gravity_model(gravity_nm, name)

    def set_run_limits(self, reference_q_rad, lower_rad, upper_rad, velocity_rad_s) -> None:
        """Hand the run's reference and limits to the wrapped backend."""
        self.inner.set_run_limits(reference_q_rad, lower_rad, upper_rad, velocity_rad_s)

    def frame_records(self):
        """The wrapped backend's CAN frames (or None)."""
        return self.inner.frame_records()

    def stop(self, reason: str) -> None:
        """Stop the wrapped backend."""
        self.inner.stop(reason)

    def start(self, q_start_rad, tau_hold_nm) -> Measurement:
        """Start the wrapped backend; the wall clock of step 0 starts now."""
        meas = self.inner.start(q_start_rad, tau_hold_nm)
        self._t0_s, self._k = self._clock(), 0
        return meas

    def step(self, tau_nm) -> Measurement:
        """Step the wrapped backend, then wait for the step's deadline on the wall clock."""
        meas = self.inner.step(tau_nm)
        self._k += 1
        deadline = self._t0_s + self._k * self.inner.control_period_s
        if self._clock() > deadline:
            self.late_steps += 1
        self._sleep_until(deadline)
        return meas

    def stats(self) -> dict:
        """The wrapped backend's statistics plus ``realtime_late_steps``."""
        return {**self.inner.stats(), "realtime_late_steps": self.late_steps}
