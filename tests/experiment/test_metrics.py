"""compute_metrics on hand-made logs whose metrics are computable by hand."""

import numpy as np
import pytest

from ama_pin.records.run_log import RunLog
from ama_pin.model.robot import load_arm
from ama_pin.experiment.metrics import compute_metrics
from ama_pin.core.protocols import JointReference

GEOMETRY = load_arm().geometry

N = 4


def _reference():
    t = np.arange(N) * 0.01
    z = np.zeros((N, 3))
    return JointReference(t, z.copy(), z.copy(), z.copy(), z.copy(), "RD")


def _log(**over):
    z = np.zeros((N, 3))
    fields = dict(t_s=np.arange(N) * 0.01, q_meas_rad=z, dq_meas_rad_s=z, q_true_rad=z,
                  dq_true_rad_s=z, wrist_true_m=z, tau_cmd_nm=z, tau_sent_nm=z,
                  qp_failed=np.zeros(N, bool), violation=np.zeros(N, bool),
                  step_time_s=np.full(N, 1e-4), tau_start_nm=np.zeros(3),
                  torque_limit_nm=np.full(3, 10.0), slew_limit_nm=np.full(3, 0.05), wall_s=0.5)
    fields.update(over)
    return RunLog(**fields)


def test_cartesian_rms_is_the_rms_of_the_euclidean_error():
    """Wrist errors of length 3, 4, 0, 0 m (a 3-4-5 split) → RMS √((9+16)/4) = 2.5 m; per axis too."""
    wrist = np.array([[3.0, 0, 0], [0, 4.0, 0], [0, 0, 0], [0, 0, 0]])
    m = compute_metrics(_reference(), _log(wrist_true_m=wrist), GEOMETRY)
    assert m["rms_cartesian_m"] == pytest.approx(2.5)
    assert m["rms_axis_m"] == pytest.approx([1.5, 2.0, 0.0])
    assert m["max_cartesian_error_m"] == pytest.approx(4.0)
    # the last second holds all 4 samples (dt = 0.01 s): the same RMS
    assert m["rms_cartesian_last_1s_m"] == pytest.approx(2.5)


def test_joint_rms_per_joint():
    """q error (1, 1, −1, −1) on joint 1 → RMS 1; q̇ error 2 on joint 3 at one of 4 steps → 1."""
    q = np.zeros((N, 3))
    q[:, 0] = [1, 1, -1, -1]
    dq = np.zeros((N, 3))
    dq[1, 2] = 2.0
    m = compute_metrics(_reference(), _log(q_true_rad=q, dq_true_rad_s=dq), GEOMETRY)
    assert m["rms_joint_rad"] == pytest.approx([1.0, 0.0, 0.0])
    assert m["rms_joint_vel_rad_s"] == pytest.approx([0.0, 0.0, 1.0])
    assert m["max_abs_joint_vel_rad_s"] == pytest.approx([0.0, 0.0, 2.0])


def test_torque_maxima_steps_and_saturation():
    """Torques ramping by the slew limit from u(−1) = 1 on joint 1: max |u|, |Δu| and saturation 1/3."""
    u = np.zeros((N, 3))
    u[:, 0] = 1.0 + 0.05 * np.arange(1, N + 1)  # every step on the limit (joint 1 only)
    u[:, 1] = -10.0                              # on the torque limit (first step jumps: -10)
    m = compute_metrics(_reference(), _log(tau_sent_nm=u, tau_start_nm=np.array([1.0, -10.0, 0.0])), GEOMETRY)
    assert m["max_abs_torque_nm"] == pytest.approx([1.2, 10.0, 0.0])
    assert m["max_abs_torque_step_nm"] == pytest.approx([0.05, 0.0, 0.0])
    assert m["slew_saturation_fraction"] == pytest.approx(1 / 3)
    assert m["torque_saturation_fraction"] == pytest.approx(1 / 3)
    assert m["slew_limited_step_fraction"] == pytest.approx(1.0)   # joint 1 on it every step
    assert m["torque_limited_step_fraction"] == pytest.approx(1.0)  # joint 2 on it every step


def test_limited_step_fractions_count_steps_with_any_joint_on_the_limit():
    """From u(−1) = 0: step 0 Δu₃ = 0.05 (slew-limited); step 1 Δu₃ = 0.05 (1 − 2e-4), below the
    threshold; step 2 u₁ jumps to 10 (1 − 2e-4) (slew-limited, torque just below); step 3 u₁ = 10
    (torque-limited, Δu = 0.002): 2 of 4 steps slew-limited, 1 of 4 torque-limited."""
    u = np.zeros((N, 3))
    u[:, 2] = 0.05
    u[1:, 2] += 0.05 * (1 - 2e-4)
    u[2, 0], u[3, 0] = 10.0 * (1 - 2e-4), 10.0
    m = compute_metrics(_reference(), _log(tau_sent_nm=u), GEOMETRY)
    assert m["slew_limited_step_fraction"] == pytest.approx(2 / 4)
    assert m["torque_limited_step_fraction"] == pytest.approx(1 / 4)


def test_counts_and_timing():
    """Violations and QP failures are counted; step-time statistics are in µs."""
    m = compute_metrics(_reference(), _log(
        violation=np.array([True, False, True, False]), qp_failed=np.array([False, True, False, False]),
        step_time_s=np.array([1e-4, 2e-4, 3e-4, 1e-3])), GEOMETRY)
    assert (m["constraint_violations"], m["qp_failures"]) == (2, 1)
    assert m["faults"] == 3                    # violations + QP failures + backend clamps (0)
    assert m["clipped_steps"] == 0
    assert m["control_step_us"]["median"] == pytest.approx(250.0)
    assert m["control_step_us"]["max"] == pytest.approx(1000.0)
    assert 300.0 < m["control_step_us"]["p99"] <= 1000.0
    assert m["wall_s"] == 0.5


def test_clipped_steps_are_counted_apart_from_violations():
    """Three steps clipped by the loop, one violation of the own command: 3 and 1."""
    m = compute_metrics(_reference(), _log(clipped=np.array([True, True, False, True]),
                                           violation=np.array([False, False, True, False])),
                        GEOMETRY)
    assert (m["clipped_steps"], m["constraint_violations"]) == (3, 1)


def test_missing_wrist_truth_falls_back_to_forward_kinematics():
    """Without a wrist truth (hardware), the wrist comes from FK of q: zero error at q = q_ref."""
    from ama_pin.model.kinematics import wrist_position_closed_form
    from ama_pin.model.robot import load_arm

    ref = _reference()
    p = wrist_position_closed_form(load_arm().geometry, ref.q_rad)
    ref = JointReference(ref.t_s, ref.q_rad, ref.dq_rad_s, ref.ddq_rad_s2, p, "RD")
    m = compute_metrics(ref, _log(wrist_true_m=np.full((N, 3), np.nan)), GEOMETRY)
    assert m["rms_cartesian_m"] == pytest.approx(0.0, abs=1e-12)


def test_errors_are_true_minus_reference():
    """Reference q = 0.3, q̇ = −0.2 on joint 1; true q = 0.5, q̇ = −0.2: joint RMS 0.2, 0."""
    ref = _reference()
    q_ref, dq_ref = np.zeros((N, 3)), np.zeros((N, 3))
    q_ref[:, 0], dq_ref[:, 0] = 0.3, -0.2
    ref = JointReference(ref.t_s, q_ref, dq_ref, ref.ddq_rad_s2, ref.wrist_m, "RD")
    q, dq = q_ref.copy(), dq_ref.copy()
    q[:, 0] = 0.5
    m = compute_metrics(ref, _log(q_true_rad=q, dq_true_rad_s=dq), GEOMETRY)
    assert m["rms_joint_rad"] == pytest.approx([0.2, 0.0, 0.0])
    assert m["rms_joint_vel_rad_s"] == pytest.approx([0.0, 0.0, 0.0])


def test_report_keys_and_bad_logs():
    """n_steps and status reported; an empty log or one longer than the reference is refused
    with a message saying which."""
    m = compute_metrics(_reference(), _log(status="stopped"), GEOMETRY)
    assert (m["n_steps"], m["status"]) == (N, "stopped")
    empty = {k: np.zeros((0, 3)) for k in ("q_meas_rad", "dq_meas_rad_s", "q_true_rad",
                                            "dq_true_rad_s", "wrist_true_m", "tau_cmd_nm",
                                            "tau_sent_nm")}
    empty.update(t_s=np.zeros(0), qp_failed=np.zeros(0, bool), violation=np.zeros(0, bool),
                 step_time_s=np.zeros(0))
    with pytest.raises(ValueError, match="^the log has no steps$"):
        compute_metrics(_reference(), _log(**empty), GEOMETRY)
    z = np.zeros((N + 1, 3))
    longer = dict(t_s=np.arange(N + 1) * 0.01, q_meas_rad=z, dq_meas_rad_s=z, q_true_rad=z,
                  dq_true_rad_s=z, wrist_true_m=z, tau_cmd_nm=z, tau_sent_nm=z,
                  qp_failed=np.zeros(N + 1, bool), violation=np.zeros(N + 1, bool),
                  step_time_s=np.full(N + 1, 1e-4))
    with pytest.raises(ValueError, match="^log has 5 steps, the reference only 4 samples$"):
        compute_metrics(_reference(), _log(**longer), GEOMETRY)


def test_single_step_log_and_the_last_second_window():
    """One step: the last-second RMS is that step's error. 300 steps at 10 ms: the last second is
    the last 100 steps (errors 0 before, 2 m in them → 2 m; overall √(100·4/300))."""
    one = {k: v[:1] for k, v in _log().__dict__.items() if isinstance(v, np.ndarray) and
           v.ndim >= 1 and len(v) == N}
    wrist = np.array([[0.0, 3.0, 0.0]])
    m = compute_metrics(_reference(), _log(**{**one, "wrist_true_m": wrist}), GEOMETRY)
    assert m["n_steps"] == 1 and m["rms_cartesian_last_1s_m"] == pytest.approx(3.0)
    n = 300
    t = np.arange(n) * 0.01
    z = np.zeros((n, 3))
    ref = JointReference(t, z, z, z, z, "RD")
    wrist = np.zeros((n, 3))
    wrist[-100:, 0] = 2.0
    wrist[-101, 0] = 7.0  # just outside the last second
    log = _log(t_s=t, q_meas_rad=z, dq_meas_rad_s=z, q_true_rad=z, dq_true_rad_s=z,
               wrist_true_m=wrist, tau_cmd_nm=z, tau_sent_nm=z, qp_failed=np.zeros(n, bool),
               violation=np.zeros(n, bool), step_time_s=np.arange(1, n + 1) * 1e-6)
    m = compute_metrics(ref, log, GEOMETRY)
    assert m["rms_cartesian_last_1s_m"] == pytest.approx(2.0)
    assert m["control_step_us"]["p99"] == pytest.approx(np.percentile(np.arange(1, n + 1), 99))
    assert m["control_step_us"]["median"] == pytest.approx(150.5, rel=1e-12)


def test_saturation_thresholds_are_inclusive():
    """|Δu| and |u| exactly on (1 − 1e-4) of their limit count as on it (≥, not >)."""
    from ama_pin.control.settings import AT_LIMIT

    u = np.zeros((N, 3))
    u[0, 0] = AT_LIMIT * 0.05           # Δu exactly at the threshold
    u[1:, 0] = u[0, 0]
    u[:, 1] = AT_LIMIT * 10.0           # |u| exactly at the threshold, held from u(−1)
    start = np.array([0.0, AT_LIMIT * 10.0, 0.0])
    m = compute_metrics(_reference(), _log(tau_sent_nm=u, tau_start_nm=start), GEOMETRY)
    assert m["slew_saturation_fraction"] == pytest.approx(1 / 12)
    assert m["torque_saturation_fraction"] == pytest.approx(4 / 12)
    assert m["slew_limited_step_fraction"] == pytest.approx(1 / 4)
    assert m["torque_limited_step_fraction"] == pytest.approx(1.0)


def test_last_second_window_of_short_and_coarse_logs():
    """Two steps 10 ms apart: both are in the last second (RMS of 3 and 4 → √12.5); two steps 1 s
    apart: only the last one is (4)."""
    for dt, expected in ((0.01, np.sqrt(12.5)), (1.0, 4.0)):
        t = np.array([0.0, dt])
        z = np.zeros((2, 3))
        ref = JointReference(t, z, z, z, z, "RD")
        wrist = np.array([[3.0, 0, 0], [4.0, 0, 0]])
        log = _log(t_s=t, q_meas_rad=z, dq_meas_rad_s=z, q_true_rad=z, dq_true_rad_s=z,
                   wrist_true_m=wrist, tau_cmd_nm=z, tau_sent_nm=z, qp_failed=np.zeros(2, bool),
                   violation=np.zeros(2, bool), step_time_s=np.full(2, 1e-4))
        assert compute_metrics(ref, log, GEOMETRY)["rms_cartesian_last_1s_m"] == \
            pytest.approx(expected)


def test_nan_channels_are_named_with_their_row_count():
    """A backend without ground truth: true wrist NaN on every row, drone pose NaN on 2 of 4
    rows → both named with their counts; the Cartesian RMS falls back to the FK (finite)."""
    base = np.zeros((N, 7))
    base[[1, 2], 3] = np.nan
    m = compute_metrics(_reference(), _log(wrist_true_m=np.full((N, 3), np.nan),
                                           base_pose_true=base), GEOMETRY)
    assert m["nan_rows"] == {"wrist_true_m": N, "base_pose_true": 2}
    assert np.isfinite(m["rms_cartesian_m"])
    assert "nan_rows" not in compute_metrics(_reference(), _log(), GEOMETRY)


def test_completed_run_above_50_mm_over_the_last_second_is_lost():
    """Wrist error 51 mm on every step → "lost"; 49 mm → "completed"; a stopped run stays
    "stopped" whatever its error."""
    def wrist(e_m):
        w = np.zeros((N, 3))
        w[:, 0] = e_m
        return w

    assert compute_metrics(_reference(), _log(wrist_true_m=wrist(0.051)), GEOMETRY)["status"] \
        == "lost"
    assert compute_metrics(_reference(), _log(wrist_true_m=wrist(0.049)), GEOMETRY)["status"] \
        == "completed"
    assert compute_metrics(_reference(), _log(wrist_true_m=wrist(0.5), status="stopped"),
                           GEOMETRY)["status"] == "stopped"


def test_backend_clamps_are_counted_and_are_faults():
    """The backend reports 4 clamped joint-steps: backend_torque_clamps 4, faults 2 + 1 + 4 with
    2 violations and 1 QP failure; a backend that reports none counts 0."""
    violation = np.array([True, False, True, False])
    qp_failed = np.array([False, True, False, False])
    m = compute_metrics(_reference(), _log(violation=violation, qp_failed=qp_failed,
                                           backend_stats={"torque_clamps": 4, "other": 9}),
                        GEOMETRY)
    assert (m["backend_torque_clamps"], m["faults"]) == (4, 7)
    m = compute_metrics(_reference(), _log(backend_stats={"other": 9}), GEOMETRY)
    assert (m["backend_torque_clamps"], m["faults"]) == (0, 0)


def test_world_metrics_from_the_world_wrist_and_path():
    """World errors (0, 0, 0.3), (0.4, 0, 0), 0, 0 m (a 3-4-5 split) → RMS 0.25 m, per axis
    (0.2, 0, 0.15), max 0.4 m; no world truth (NaN, or too short) or no path → no world keys."""
    path = np.tile([0.1, 0.2, 1.5], (N + 2, 1))   # longer than the log: its first N rows
    world = path[:N].copy()
    world[0, 2] += 0.3
    world[1, 0] += 0.4
    m = compute_metrics(_reference(), _log(wrist_world_true_m=world), GEOMETRY, path)
    assert m["rms_cartesian_world_m"] == pytest.approx(0.25, abs=1e-15)
    assert m["rms_axis_world_m"] == pytest.approx([0.2, 0.0, 0.15], abs=1e-15)
    assert m["max_cartesian_error_world_m"] == pytest.approx(0.4, abs=1e-15)
    keys = {"rms_cartesian_world_m", "rms_axis_world_m", "max_cartesian_error_world_m"}
    nan = world.copy()
    nan[2, 1] = np.nan
    for log, ref in ((_log(wrist_world_true_m=world), None),
                     (_log(wrist_world_true_m=nan), path),
                     (_log(wrist_world_true_m=world[:N - 1]), path),
                     (_log(), path)):
        assert not keys & set(compute_metrics(_reference(), log, GEOMETRY, ref))


def test_qp_steps_count_how_each_qp_was_solved():
    """qp_solver codes (0 shortcut, 1 warm active set, 2 ProxQP) = (0, 2, 1, 2) with the last
    step failed: 1 shortcut, 1 active set, 2 ProxQP, 1 failure; absent without qp_solver."""
    log = _log(qp_failed=np.array([False, False, False, True]))
    assert "qp_steps" not in compute_metrics(_reference(), log, GEOMETRY)
    log.info["qp_solver"] = np.array([0, 2, 1, 2])
    m = compute_metrics(_reference(), log, GEOMETRY)
    assert m["qp_steps"] == {"shortcut": 1, "active_set": 1, "proxqp": 2, "failures": 1}


def test_dropped_replies_are_counted_and_are_not_faults():
    """The backend reports 3 dropped replies: dropped_replies 3, faults 0; none reported → 0."""
    m = compute_metrics(_reference(), _log(backend_stats={"dropped_replies": 3}), GEOMETRY)
    assert (m["dropped_replies"], m["faults"]) == (3, 0)
    m = compute_metrics(_reference(), _log(backend_stats={"other": 9}), GEOMETRY)
    assert m["dropped_replies"] == 0
