"""RealtimeBackend: step k's measurement comes back at t_start + k·dt on the wall clock."""

import numpy as np

from ama_pin.model.robot import load_arm
from ama_pin.experiment.pacing import RealtimeBackend
from ama_pin.sim.backend import SimBackend
from ama_pin.sim.plant import Plant


class _Clock:
    """A fake wall clock: each reading advances by ``work_s``; sleeping jumps to the deadline."""

    def __init__(self, work_s):
        self.now, self.work_s, self.woke = 100.0, work_s, []

    def __call__(self):
        self.now += self.work_s
        return self.now

    def sleep_until(self, deadline):
        self.now = max(self.now, deadline)
        self.woke.append(self.now)
        return self.now


def test_steps_wait_for_absolute_deadlines_and_count_late_ones():
    """Deadlines are t0 + k·dt (not the previous wake-up + dt); a step asked for after its
    deadline is counted late and not delayed further; the rest is the wrapped backend."""
    plant = Plant(load_arm())
    clock = _Clock(work_s=0.002)
    paced = RealtimeBackend(SimBackend(plant, 0.01), clock=clock, sleep_until=clock.sleep_until)
    q0 = np.array([0.3, -0.5, 0.8])
    paced.start(q0, plant.holding_torque(q0))
    t0 = clock.now
    for _ in range(3):
        paced.step(np.zeros(3))
    np.testing.assert_allclose(clock.woke, [t0 + 0.01, t0 + 0.02, t0 + 0.03])
    clock.now += 0.05  # a long pause: the next deadline has passed
    paced.step(np.zeros(3))
    assert paced.late_steps == 1 and clock.woke[-1] > t0 + 0.04
    assert paced.stats()["realtime_late_steps"] == 1 and paced.stats()["control_steps"] == 4
    assert paced.control_period_s == 0.01 and paced.name == "sim"
