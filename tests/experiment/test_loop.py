"""The loop's safety net: violations counted and clamped, every failure stops the backend first."""

import numpy as np
import pytest

from ama_pin.core.protocols import ControlOutput
from ama_pin.core.errors import RunFailed, SafetyStop
from ama_pin.experiment.loop import run_closed_loop
from ama_pin.model.robot import load_arm
import ama_pin.experiment.loop as loop_module
from ama_pin.core.protocols import JointReference
from ama_pin.sim.backend import SimBackend
from ama_pin.sim.plant import Plant

Q0 = np.array([0.3, -0.5, 0.8])
LIMITS = dict(torque_limit_nm=np.full(3, 10.0), slew_limit_nm=np.full(3, 0.05))


def _reference(n=20):
    t = np.arange(n) * 0.01
    q = np.tile(Q0, (n, 1))
    z = np.zeros((n, 3))
    return JointReference(t, q, z, z, z, "RD")


class _Scripted:
    """A controller returning scripted torques; raises ``fail`` at step ``fail_at``."""

    name = "scripted"

    def __init__(self, torques, fail_at=None, fail=None):
        self.torques, self.fail_at, self.fail = torques, fail_at, fail

    def reset(self, reference, meas, tau_prev_nm):
        self.tau_prev = np.array(tau_prev_nm)

    def step(self, k, meas):
        if k == self.fail_at:
            raise self.fail
        return ControlOutput(np.asarray(self.torques(k, self.tau_prev), float))


class _SpyBackend(SimBackend):
    def __init__(self, plant):
        super().__init__(plant, 0.01)
        self.stop_reasons, self.sent = [], []

    def step(self, tau_nm):
        self.sent.append(np.array(tau_nm))
        return super().step(tau_nm)

    def stop(self, reason):
        self.stop_reasons.append(reason)
        super().stop(reason)


@pytest.fixture()
def backend():
    return _SpyBackend(Plant(load_arm(), 0.3, 1.15))


def test_holding_controller_keeps_the_arm_still_and_logs_everything(backend):
    """Holding the true holding torque for 20 steps: q stays, log has 20 rows, backend stopped once."""
    hold = backend.plant.holding_torque(Q0)
    log = run_closed_loop(backend, _Scripted(lambda k, u: hold), _reference(), hold, **LIMITS)
    assert len(log) == 20 and log.status == "completed"
    np.testing.assert_allclose(log.q_true_rad, np.tile(Q0, (20, 1)), atol=1e-9)
    assert not log.violation.any()
    np.testing.assert_allclose(log.tau_start_nm, hold)
    assert log.wall_s > 0 and backend.stop_reasons == ["end of run"]


def test_violations_are_counted_and_clamped(backend):
    """A controller jumping by 1 N·m per step is flagged every step; the loop sends at most 0.05."""
    log = run_closed_loop(backend, _Scripted(lambda k, u: u + (k + 1) * 1.0), _reference(5),
                          np.zeros(3), **LIMITS)
    assert log.violation.all()
    sent = np.array(backend.sent)
    np.testing.assert_allclose(np.abs(np.diff(np.vstack([np.zeros(3), sent]), axis=0)), 0.05)
    np.testing.assert_allclose(log.tau_sent_nm, sent)


def test_violation_is_counted_on_the_controllers_own_command(backend):
    """A controller that clips its own 1 N·m jump into the limits: the loop clips nothing but
    counts a violation on every step (on ``tau_unclipped_nm``); clipped steps are counted apart."""

    class _ClipsItself(_Scripted):
        def step(self, k, meas):
            own = self.tau_prev + 1.0
            tau = np.clip(own, self.tau_prev - 0.05, self.tau_prev + 0.05)
            self.tau_prev = tau
            return ControlOutput(tau, tau_unclipped_nm=own)

    log = run_closed_loop(backend, _ClipsItself(None), _reference(5), np.zeros(3), **LIMITS)
    assert log.violation.all() and not log.clipped.any()
    np.testing.assert_allclose(log.tau_own_nm - log.tau_sent_nm, 0.95)
    log = run_closed_loop(backend, _Scripted(lambda k, u: u + (k + 1) * 1.0), _reference(5),
                          np.zeros(3), **LIMITS)
    assert log.clipped.all()
    hold = backend.plant.holding_torque(Q0)  # within 1e-6 N·m of a limit is not a violation
    log = run_closed_loop(backend, _Scripted(lambda k, u: hold + 0.05 + 0.9e-6 if k == 0 else
                                             hold + 0.05), _reference(3), hold, **LIMITS)
    assert not log.violation.any() and log.clipped[0]


def test_controller_exception_stops_backend_and_raises_run_failed(backend):
    """A bug in the controller at step 3: backend stopped, RunFailed with the 3 steps that ran."""
    ctrl = _Scripted(lambda k, u: u, fail_at=3, fail=ZeroDivisionError("bug"))
    with pytest.raises(RunFailed, match="ZeroDivisionError") as err:
        run_closed_loop(backend, ctrl, _reference(), np.zeros(3), **LIMITS)
    assert len(err.value.log) == 3 and err.value.log.status == "stopped"
    assert backend.stopped and len(backend.stop_reasons) == 1


def test_keyboard_interrupt_and_safety_stop_stop_the_backend(backend):
    """Ctrl-C becomes RunFailed; a SafetyStop passes through; the backend is stopped both times."""
    with pytest.raises(RunFailed, match="interrupted"):
        run_closed_loop(backend, _Scripted(lambda k, u: u, 2, KeyboardInterrupt()), _reference(),
                        np.zeros(3), **LIMITS)
    assert backend.stopped
    with pytest.raises(SafetyStop) as err:
        run_closed_loop(backend, _Scripted(lambda k, u: u, 4, SafetyStop("motor 2 silent", 0.04)),
                        _reference(), np.zeros(3), **LIMITS)
    assert backend.stopped and len(err.value.log) == 4


def test_non_finite_torque_is_a_failure(backend):
    """A NaN torque is never sent: the run fails and the backend is stopped."""
    with pytest.raises(RunFailed, match="non-finite"):
        run_closed_loop(backend, _Scripted(lambda k, u: u * np.nan), _reference(), np.zeros(3),
                        **LIMITS)
    assert backend.sent == [] and backend.stopped


def test_observer_sees_each_logged_row():
    """The observer is called once per step with the log's row k: the measurement the
    controller saw (its time and true angles) and the torque sent after the clamp."""
    seen = []
    backend = _SpyBackend(Plant(load_arm()))
    log = run_closed_loop(backend, _Scripted(lambda k, u: u + 1.0), _reference(), np.zeros(3),
                          **LIMITS, observer=lambda k, meas, tau: seen.append(
                              (k, meas.t_s, meas.truth["q_rad"].copy(), np.array(tau))))
    assert [s[0] for s in seen] == list(range(len(log)))
    np.testing.assert_array_equal([s[1] for s in seen], log.t_s)
    np.testing.assert_array_equal([s[2] for s in seen], log.q_true_rad)
    np.testing.assert_array_equal([s[3] for s in seen], log.tau_sent_nm)
    np.testing.assert_array_equal([s[3] for s in seen], backend.sent)  # what reached the arm


def test_scalar_checks_equal_numpys_clip_and_comparisons():
    """The loop's float clamp and limit check agree with numpy's clip and array comparisons on
    random commands around the limits (the numpy expressions the loop used to run)."""
    from ama_pin.experiment.loop import VIOLATION_TOL_NM, clamp, outside_limits
    rng = np.random.default_rng(7)
    u_max, du_max = np.array([3.0, 5.0, 2.0]), np.array([0.2, 0.5, 0.1])
    hits = 0
    for _ in range(2000):
        prev = np.clip(rng.normal(0, 2, 3), -u_max, u_max)
        tau = prev + rng.normal(0, 0.4, 3) * rng.choice([0.0, 1.0, 10.0])
        tau[rng.integers(3)] = prev[0] + rng.choice([1, -1]) * (du_max[0] + VIOLATION_TOL_NM * 0.5)
        expected = np.clip(np.clip(tau, prev - du_max, prev + du_max), -u_max, u_max)
        got = clamp(tau.tolist(), prev.tolist(), u_max.tolist(), du_max.tolist())
        np.testing.assert_array_equal(got, expected)
        broken = bool(np.any(np.abs(tau) > u_max + VIOLATION_TOL_NM)
                      or np.any(np.abs(tau - prev) > du_max + VIOLATION_TOL_NM))
        assert outside_limits(tau.tolist(), prev.tolist(), u_max.tolist(), du_max.tolist()) is broken
        assert outside_limits(tau, prev, u_max, du_max) is broken
        hits += broken
    assert 200 < hits < 1800                       # both answers were exercised


def test_info_is_stacked_only_for_keys_every_step_carries(backend, monkeypatch):
    """A numeric info key on every step is stacked row by row (its values in step order, also
    past the first allocation when the run is longer); one that is missing on some step, first
    appears late, or is not numeric, is not."""
    class _Info(_Scripted):
        def step(self, k, meas):
            info = {"k": k, "vec": np.full(2, float(k)), "text": "x"}
            if k != 5:
                info["gap"] = 1.0
            if k >= 3:
                info["late"] = 2.0
            if k % 2:                                  # the keys' order changes every step
                info = dict(reversed(list(info.items())))
            return ControlOutput(np.asarray(self.tau_prev, float), info=info)

    monkeypatch.setattr(loop_module, "_FIRST_CAPACITY", 4)   # the arrays grow during the run
    log = run_closed_loop(backend, _Info(None), _reference(12), np.zeros(3), **LIMITS)
    assert set(log.info) == {"k", "vec"}
    np.testing.assert_array_equal(log.info["k"], np.arange(12))
    np.testing.assert_array_equal(log.info["vec"], np.repeat(np.arange(12.0)[:, None], 2, 1))
    np.testing.assert_array_equal(log.t_s, np.arange(12) * 0.01)
