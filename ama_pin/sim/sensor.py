"""The simulator's sensor: ideal, or the joint motors' own (MIT-mode CAN replies).

A run on the CAN motors measures what the motors report: the position, velocity and torque
packed into 16/12/12-bit codes by truncation (wrapping beyond a range), the velocity and the
torque through the firmware's first-order filters (Damiao V_BW), decoded by the host at the bin
centre; and the motors apply the torque their firmware decodes from a 12-bit code. The
:class:`MitSensor` does the same in simulation, with the same fixed-point helpers as the codec
(:mod:`ama_pin.core.signals`), so that a simulation predicts a CAN run. The ranges come from a
motors file (the runner reads it; this module knows no motors file).

Joint ↔ motor: ``q_motor = offset + scale · q_joint`` (``scale`` = direction · gear ratio),
``τ_motor = τ_joint / scale``; the sensor quantises on the motor side.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ama_pin.core.signals import code_to_bottom, code_to_centre, first_order_hold, pack_truncate

__all__ = ["MotorChannel", "IdealSensor", "MitSensor", "encoder_reading"]

POSITION_BITS, VELOCITY_BITS, TORQUE_BITS = 16, 12, 12


@dataclass(frozen=True)
class MotorChannel:
    """One joint's motor as its sensor.

    Attributes:
        scale: direction · gear ratio (q_motor = offset + scale · q_joint).
        offset_rad: motor position at joint zero [rad].
        position_range_rad, velocity_range_rad_s, torque_range_nm: the MIT ranges (motor side).
    """

    scale: float
    offset_rad: float
    position_range_rad: tuple[float, float]
    velocity_range_rad_s: tuple[float, float]
    torque_range_nm: tuple[float, float]


def encoder_reading(channel: MotorChannel, q_rad: float) -> float:
    """The joint angle [rad] a motor's 16-bit position code reports for joint angle ``q_rad``:
    packed by truncation over the motor's range (wrapping beyond it), decoded at the bin centre."""
    c = channel
    q_m = c.offset_rad + c.scale * float(q_rad)
    q_r = code_to_centre(pack_truncate(q_m, *c.position_range_rad, POSITION_BITS, True),
                         *c.position_range_rad, POSITION_BITS)
    return (q_r - c.offset_rad) / c.scale


class IdealSensor:
    """The true state (plus the backend's encoder noise), the torque applied as commanded."""

    name = "ideal"

    def reset(self, t_s, q_rad, dq_rad_s, tau_nm) -> None:
        """Nothing to reset."""

    def measure(self, t_s, q_rad, dq_rad_s, tau_nm):
        """(q, q̇, τ) as given."""
        return np.asarray(q_rad, float), np.asarray(dq_rad_s, float), np.asarray(tau_nm, float)

    def command(self, tau_nm) -> np.ndarray:
        """The torque applied: the one commanded."""
        return np.asarray(tau_nm, float)


class MitSensor:
    """What MIT-mode motors report and apply (see the module docstring).

    Args:
        channels: one :class:`MotorChannel` per joint.
        velocity_filter_hz: bandwidth of the reported velocity's first-order filter (V_BW)
            [Hz]; 0 = unfiltered.
        torque_filter_hz: the same for the reported torque [Hz].
    """

    name = "mit"

    def __init__(self, channels, velocity_filter_hz: float = 0.0, torque_filter_hz: float = 0.0):
        self.channels = tuple(channels)
        self.velocity_filter_hz = float(velocity_filter_hz)
        self.torque_filter_hz = float(torque_filter_hz)
        n = len(self.channels)
        self._t = None
        self._dq_in, self._dq_out = np.zeros(n), np.zeros(n)
        self._tau_in, self._tau_out = np.zeros(n), np.zeros(n)

    def reset(self, t_s, q_rad, dq_rad_s, tau_nm) -> None:
        """Start the filters settled at this state."""
        self._t = None
        self._filter(t_s, dq_rad_s, tau_nm)

    def _filter(self, t_s, dq_rad_s, tau_nm):
        dq_m = np.array([c.scale * v for c, v in zip(self.channels, dq_rad_s)])
        tau_m = np.array([t / c.scale for c, t in zip(self.channels, tau_nm)])
        if self._t is None:
            self._dq_in, self._dq_out = dq_m.copy(), dq_m.copy()
            self._tau_in, self._tau_out = tau_m.copy(), tau_m.copy()
        else:
            dt = t_s - self._t
            for j in range(len(self.channels)):
                self._dq_out[j] = first_order_hold(self._dq_out[j], self._dq_in[j], dq_m[j], dt,
                                                   self.velocity_filter_hz)
                self._tau_out[j] = first_order_hold(self._tau_out[j], self._tau_in[j], tau_m[j],
                                                    dt, self.torque_filter_hz)
            self._dq_in, self._tau_in = dq_m, tau_m
        self._t = t_s
        return self._dq_out, self._tau_out

    def measure(self, t_s, q_rad, dq_rad_s, tau_nm):
        """The joint readings (q [rad], q̇ [rad/s], τ [N·m]) the host decodes at time ``t_s``."""
        dq_m, tau_m = self._filter(t_s, dq_rad_s, tau_nm)
        q_out, dq_out, tau_out = [], [], []
        for c, q, v, t in zip(self.channels, q_rad, dq_m, tau_m):
            q_out.append(encoder_reading(c, q))
            v_r = code_to_centre(pack_truncate(v, *c.velocity_range_rad_s, VELOCITY_BITS, True),
                                 *c.velocity_range_rad_s, VELOCITY_BITS)
            t_r = code_to_centre(pack_truncate(t, *c.torque_range_nm, TORQUE_BITS, True),
                                 *c.torque_range_nm, TORQUE_BITS)
            dq_out.append(v_r / c.scale)
            tau_out.append(t_r * c.scale)
        return np.array(q_out), np.array(dq_out), np.array(tau_out)

    def command(self, tau_nm) -> np.ndarray:
        """The joint torque the motors apply for a command (12-bit code, the firmware's decode)."""
        out = []
        for c, t in zip(self.channels, tau_nm):
            lo, hi = c.torque_range_nm
            u = pack_truncate(float(t) / c.scale, lo, hi, TORQUE_BITS)
            out.append(code_to_bottom(u, lo, hi, TORQUE_BITS) * c.scale)
        return np.array(out)
