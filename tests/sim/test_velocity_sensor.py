"""The differenced velocity: Δ of the 16-bit encoder reading over Δt, by an independent formula."""

import math

import numpy as np
import pytest

from ama_pin.sim.sensor import IdealSensor, MitSensor, MotorChannel
from ama_pin.sim.velocity_sensor import DifferencedVelocity

LO, HI = -12.5, 12.5
CHANNELS = [MotorChannel(1.0, 0.0, (LO, HI), (-45.0, 45.0), (-10.0, 10.0)) for _ in range(3)]
T = 0.01


def encoder(q):
    """The firmware's code (truncation of (q − lo)(2¹⁶ − 1)/(hi − lo)) decoded at its bin's centre."""
    step = (HI - LO) / 65535
    return np.array([LO + (math.floor((v - LO) / step) + 0.5) * step for v in q])


def test_difference_of_the_encoder_readings_over_the_period():
    """Position = the encoder reading, velocity = its backward difference over T; zero first."""
    sensor = DifferencedVelocity(IdealSensor(), CHANNELS)
    q0 = np.array([0.3, -0.5, 0.8])
    sensor.reset(0.0, q0, np.zeros(3), np.zeros(3))
    v = np.array([0.7, -1.3, 0.02])
    q_prev, dq_first = None, None
    for k in range(20):
        q_true = q0 + v * k * T
        q, dq, _ = sensor.measure(k * T, q_true, v, np.zeros(3))
        np.testing.assert_allclose(q, encoder(q_true), atol=1e-15)
        if q_prev is None:
            dq_first = dq
        else:
            np.testing.assert_allclose(dq, (encoder(q_true) - q_prev) / T, atol=1e-9)
        q_prev = encoder(q_true)
    np.testing.assert_array_equal(dq_first, 0.0)


def test_a_slow_joint_reads_whole_quanta_per_period():
    """At 0.01 rad/s (a quarter of one quantum per period) the differenced velocity is 0 or
    one quantum over T (0.038 rad/s), never between; its mean over 2 s is the true velocity."""
    sensor = DifferencedVelocity(IdealSensor(), CHANNELS)
    sensor.reset(0.0, np.zeros(3), np.zeros(3), np.zeros(3))
    readings = [sensor.measure(k * T, np.full(3, 0.1 + 0.01 * k * T), np.full(3, 0.01),
                               np.zeros(3))[1][0] for k in range(201)]
    step = (HI - LO) / 65535 / T
    assert set(np.round(np.array(readings[1:]) / step, 9)) <= {0.0, 1.0}
    assert np.mean(readings[1:]) == pytest.approx(0.01, rel=0.05)


def test_wrapping_the_mit_sensor_keeps_its_positions_and_torques():
    """On the MIT sensor the positions and torques are its own; only the velocity is replaced."""
    mit = MitSensor(CHANNELS, 200.0, 200.0)
    wrapped = DifferencedVelocity(MitSensor(CHANNELS, 200.0, 200.0), CHANNELS)
    for s in (mit, wrapped):
        s.reset(0.0, np.zeros(3), np.zeros(3), np.zeros(3))
    for k in range(1, 5):
        q, dq, tau = np.full(3, 0.05 * k), np.full(3, 5.0), np.full(3, 1.5)
        a, b = mit.measure(k * T, q, dq, tau), wrapped.measure(k * T, q, dq, tau)
        np.testing.assert_array_equal(a[0], b[0])
        np.testing.assert_array_equal(a[2], b[2])
    assert wrapped.name == "mit+difference"
    np.testing.assert_allclose(b[1], np.full(3, 0.05 / T), atol=(HI - LO) / 65535 / T)
