"""The motors between the command and the joints: an input delay, a torque-constant error and a
first-order current loop.

The torque commanded at the control instant t_j = j·T reaches the joints at t_j + δ and is
held until the next command arrives; before the first command arrives the motors hold u(−1).
The joints receive g × the commanded torque (g = ``torque_gain``: the motors' torque constant off
by that factor). Over the control period [t_k, t_k + T), with δ = m T + r (0 ≤ r < T), the
joints therefore see command k − m − 1 for r and command k − m for T − r:
:meth:`Actuator.segments` returns those pieces for the plant to integrate one after the other.

With a current-loop lag λ > 0 the joint torque τ follows its target g·u through
λ τ̇ = g·u − τ: each piece is cut into sub-pieces of at most ``substep_s`` (the plant's step),
and each sub-piece of length d holds the exact mean of τ over it,
g·u + (τ₀ − g·u)(λ/d)(1 − e^(−d/λ)), so the impulse the joints receive is exact; τ₀ is carried
from piece to piece (at the start the motors hold g·u(−1), settled).
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

__all__ = ["Actuator"]


class Actuator:
    """Input delay δ, torque gain g, current-loop lag λ and torque ripple of the simulated motors.

    Args:
        control_period_s: T [s].
        input_delay_s: δ ≥ 0 [s].
        torque_gain: g > 0.
        lag_s: λ ≥ 0, time constant of the first-order current loop [s] (0: none).
        substep_s: the longest piece of constant torque handed to the plant with a lag [s].
        ripple_fraction: a ≥ 0, the ripple's amplitude relative to the torque (0: none).
        ripple_periods_per_rev: n ≥ 0, the ripple's periods per joint revolution (after the
            gear; see the module docstring).
    """

    def __init__(self, control_period_s: float, input_delay_s: float = 0.0,
                 torque_gain: float = 1.0, lag_s: float = 0.0, substep_s: float = 1e-3,
                 ripple_fraction: float = 0.0, ripple_periods_per_rev: float = 0.0):
        if (control_period_s <= 0 or input_delay_s < 0 or torque_gain <= 0 or lag_s < 0
                or substep_s <= 0 or not ripple_fraction >= 0 or not ripple_periods_per_rev >= 0):
            raise ValueError(f"expected T > 0, delay ≥ 0, gain > 0, lag ≥ 0, substep > 0, "
                             f"ripple ≥ 0, ripple periods ≥ 0; got {control_period_s}, "
                             f"{input_delay_s}, {torque_gain}, {lag_s}, {substep_s}, "
                             f"{ripple_fraction}, {ripple_periods_per_rev}")
        self.ripple_fraction = float(ripple_fraction)
        self.ripple_periods_per_rev = float(ripple_periods_per_rev)
        self.lag_s, self.substep_s = float(lag_s), float(substep_s)
        self._tau_now = None
        self.period_s, self.delay_s, self.gain = control_period_s, input_delay_s, torque_gain
        ratio = input_delay_s / control_period_s
        self._whole = int(math.floor(ratio + 1e-9))            # m
        self._rest_s = max(0.0, input_delay_s - self._whole * control_period_s)
        if self._rest_s < 1e-12 * control_period_s:
            self._rest_s = 0.0
        self._queue: deque = deque()
        self._direct = (self._whole == 0 and self._rest_s == 0.0 and self.lag_s == 0.0
                        and self.ripple_fraction == 0.0)

    def reset(self, tau_hold_nm: np.ndarray) -> None:
        """Start with the motors holding ``tau_hold_nm`` (the commands before the first)."""
        hold = np.array(tau_hold_nm, float)
        self._queue = deque([hold.copy() for _ in range(self._whole + 1)])
        self._tau_now = self.gain * hold

    def segments(self, tau_cmd_nm: np.ndarray, q_rad=None) -> list[tuple[np.ndarray, float]]:
        """The torques the joints see over the period that starts with command ``tau_cmd_nm``,
        as (torque (3,) [N·m], duration [s]) pieces in time order; ``q_rad`` (3,) [rad], the
        joint angles at the start of the period, sets the ripple (needed only with one)."""
        if self._direct:            # no delay, no lag, no ripple: the command, scaled
            tau = np.array(tau_cmd_nm, float)
            return [(tau if self.gain == 1.0 else self.gain * tau, self.period_s)]
        pieces = self._pieces(tau_cmd_nm)
        if self.ripple_fraction == 0.0:
            return pieces
        if q_rad is None:
            raise ValueError("a torque ripple needs the joint angles q_rad")
        factor = self.ripple_factor(q_rad)
        return [(tau * factor, d) for tau, d in pieces]

    def ripple_factor(self, q_rad) -> np.ndarray:
        """1 + a·sin(n·q) per joint at joint angles ``q_rad`` [rad]."""
        return 1.0 + self.ripple_fraction * np.sin(self.ripple_periods_per_rev
                                                   * np.asarray(q_rad, float))

    def _pieces(self, tau_cmd_nm) -> list[tuple[np.ndarray, float]]:
        """The delayed, scaled and lagged pieces, before the ripple."""
        self._queue.append(np.array(tau_cmd_nm, float))
        current = self._queue[-1 - self._whole]                   # command k − m
        previous = self._queue[-2 - self._whole]                  # command k − m − 1
        while len(self._queue) > self._whole + 2:
            self._queue.popleft()
        if self._rest_s == 0.0:
            pieces = [(self.gain * current, self.period_s)]
        else:
            pieces = [(self.gain * previous, self._rest_s),
                      (self.gain * current, self.period_s - self._rest_s)]
        return pieces if self.lag_s == 0.0 else self._lagged(pieces)

    def _lagged(self, pieces) -> list[tuple[np.ndarray, float]]:
        """The pieces through the current loop (see the module docstring)."""
        out = []
        for target, duration in pieces:
            n = max(1, int(math.ceil(duration / self.substep_s - 1e-9)))
            d = duration / n
            decay = math.exp(-d / self.lag_s)
            mean_factor = self.lag_s / d * (1.0 - decay)
            for _ in range(n):
                gap = self._tau_now - target
                out.append((target + gap * mean_factor, d))
                self._tau_now = target + gap * decay
        return out
