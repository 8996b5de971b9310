"""The motors between the command and the joints: an input delay and a torque-constant error.

The torque commanded at the control instant t_j = j·T reaches the joints at t_j + δ and is
held until the next command arrives; before the first command arrives the motors hold u(−1).
The joints receive g × the commanded torque (g = ``torque_gain``: the motors' torque constant off
by that factor). Over the control period [t_k, t_k + T), with δ = m T + r (0 ≤ r < T), the
joints therefore see command k − m − 1 for r and command k − m for T − r:
:meth:`Actuator.segments` returns those pieces for the plant to integrate one after the other.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

__all__ = ["Actuator"]


class Actuator:
    """Input delay δ and torque gain g of the simulated motors.

    Args:
        control_period_s: T [s].
        input_delay_s: δ ≥ 0 [s].
        torque_gain: g > 0.
    """

    def __init__(self, control_period_s: float, input_delay_s: float = 0.0,
                 torque_gain: float = 1.0):
        if control_period_s <= 0 or input_delay_s < 0 or torque_gain <= 0:
            raise ValueError(f"expected T > 0, delay ≥ 0, gain > 0; got {control_period_s}, "
                             f"{input_delay_s}, {torque_gain}")
        self.period_s, self.delay_s, self.gain = control_period_s, input_delay_s, torque_gain
        ratio = input_delay_s / control_period_s
        self._whole = int(math.floor(ratio + 1e-9))            # m
        self._rest_s = max(0.0, input_delay_s - self._whole * control_period_s)
        if self._rest_s < 1e-12 * control_period_s:
            self._rest_s = 0.0
        self._queue: deque = deque()

    def reset(self, tau_hold_nm: np.ndarray) -> None:
        """Start with the motors holding ``tau_hold_nm`` (the commands before the first)."""
        hold = np.array(tau_hold_nm, float)
        self._queue = deque([hold.copy() for _ in range(self._whole + 1)])

    def segments(self, tau_cmd_nm: np.ndarray) -> list[tuple[np.ndarray, float]]:
        """The torques the joints see over the period that starts with command ``tau_cmd_nm``,
        as (torque (3,) [N·m], duration [s]) pieces in time order."""
        self._queue.append(np.array(tau_cmd_nm, float))
        current = self._queue[-1 - self._whole]                   # command k − m
        previous = self._queue[-2 - self._whole]                  # command k − m − 1
        while len(self._queue) > self._whole + 2:
            self._queue.popleft()
        if self._rest_s == 0.0:
            return [(self.gain * current, self.period_s)]
        return [(self.gain * previous, self._rest_s),
                (self.gain * current, self.period_s - self._rest_s)]
