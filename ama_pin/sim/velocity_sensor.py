"""Joint velocity by differencing the encoder: q̇_k = (q_k − q_{k−1}) / (t_k − t_{k−1}).

What a controller sees when its motors report no velocity it trusts: the position of each joint
as its 16-bit encoder code reports it (:func:`~ama_pin.sim.sensor.encoder_reading`, over the
motor's position range), and the velocity as the backward difference of two successive
readings at the control rate. One quantum of the encoder in one period is a velocity step of
q/T (25 rad / 65535 / 0.01 s ≈ 0.038 rad/s over the shipped motors' ±12.5 rad): the differenced
velocity is that coarse and lags by half a period.

:class:`DifferencedVelocity` wraps another sensor (ideal or MIT): the torque path and the
position quantisation of an MIT sensor are the wrapped sensor's, its velocity is replaced.
"""

from __future__ import annotations

import numpy as np

from ama_pin.sim.sensor import encoder_reading

__all__ = ["DifferencedVelocity"]


class DifferencedVelocity:
    """A sensor whose velocity is the difference of its quantised positions.

    Args:
        sensor: the wrapped sensor (``IdealSensor`` or ``MitSensor``).
        channels: one :class:`~ama_pin.sim.sensor.MotorChannel` per joint (the encoders'
            ranges; an ideal wrapped sensor's positions are quantised through them).
    """

    def __init__(self, sensor, channels):
        self.sensor = sensor
        self.channels = tuple(channels)
        self.name = f"{sensor.name}+difference"
        self._quantised = sensor.name == "mit"  # the MIT sensor already reports encoder codes
        self._t = None
        self._q = None

    def _encoder(self, q_rad) -> np.ndarray:
        q = np.asarray(q_rad, float)
        if self._quantised:
            return q
        return np.array([encoder_reading(c, v) for c, v in zip(self.channels, q)])

    def reset(self, t_s, q_rad, dq_rad_s, tau_nm) -> None:
        """Reset the wrapped sensor; the first difference is taken from the next reading."""
        self.sensor.reset(t_s, q_rad, dq_rad_s, tau_nm)
        self._t, self._q = None, None

    def measure(self, t_s, q_rad, dq_rad_s, tau_nm):
        """(encoder q [rad], Δq/Δt [rad/s], τ [N·m]) at time ``t_s`` [s]; the velocity of the
        first reading (nothing to difference yet) is zero: the arm starts at rest."""
        q_w, _, tau = self.sensor.measure(t_s, q_rad, dq_rad_s, tau_nm)
        q = self._encoder(q_w)
        if self._q is None or t_s <= self._t:
            dq = np.zeros_like(q)
        else:
            dq = (q - self._q) / (t_s - self._t)
        self._t, self._q = t_s, q
        return q, dq, tau

    def command(self, tau_nm) -> np.ndarray:
        """The torque applied: the wrapped sensor's."""
        return self.sensor.command(tau_nm)


