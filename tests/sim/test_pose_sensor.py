"""The simulated pose sensor: rate, latency and noise as specified."""

import numpy as np
import pinocchio as pin

from ama_pin.sim.base_motion import SwayComponent, SwayingBase
from ama_pin.sim.pose_sensor import PoseSensorSpec, SimulatedPoseSensor, base_motion_poses


def test_rate_latency_and_noise():
    """Samples every 1/rate, arriving latency later, with the stated position/attitude σ."""
    motion = SwayingBase((SwayComponent("roll", 0.02, 0.6, 0.1), SwayComponent("y", 0.01, 0.4, 0.2)))
    spec = PoseSensorSpec(rate_hz=200.0, latency_s=0.005, position_sigma_m=1e-3,
                          attitude_sigma_rad=2e-3)
    sensor = SimulatedPoseSensor(base_motion_poses(motion), spec, seed=3, warmup_s=0.0)
    samples = []
    for t in np.arange(0.0, 10.0, 0.01):
        new = sensor.poll(t)
        assert all(s.t_arrival_s <= t + 1e-12 and s.t_arrival_s > t - 0.01 - 1e-12 for s in new)
        samples += new
    times = np.array([s.t_s for s in samples])
    np.testing.assert_allclose(np.diff(times), 1 / 200.0, atol=1e-12)
    np.testing.assert_allclose([s.t_arrival_s - s.t_s for s in samples], 0.005, atol=1e-12)
    truth = motion.at_many(times).q
    poses = np.array([s.pose for s in samples])
    assert abs(np.std(poses[:, :3] - truth[:, :3]) / 1e-3 - 1) < 0.05
    att = [pin.log3(pin.Quaternion(p[6], *p[3:6]).matrix()
                    @ pin.Quaternion(q[6], *q[3:6]).matrix().T) for p, q in zip(poses, truth)]
    assert abs(np.std(att) / 2e-3 - 1) < 0.05
    sensor.reset()
    np.testing.assert_array_equal(sensor.poll(0.02)[0].pose, samples[0].pose)
