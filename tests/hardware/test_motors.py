"""The motors file: strict reading, id and range checks before any bus is opened."""

import numpy as np
import pytest

from ama_pin.core.errors import ConfigError
from ama_pin.core.resources import DEFAULT_MOTORS
from ama_pin.hardware.factory import make_can_backend
from ama_pin.hardware.motors import load_motors
from tests.toml_edit import edited_toml

def _write(tmp_path, edits=None, motors=None, added=None):
    """The shipped motors file with ``edits`` of its keys (dotted,
    :func:`tests.toml_edit.edited_toml`), ``motors`` ({joint: {key: value or None}}, keys it has)
    and ``added`` keys, built as data."""
    edits = dict(edits or {})
    for joint, changes in (motors or {}).items():
        edits.update({f"motors.{joint - 1}.{k}": v for k, v in changes.items()})
    return edited_toml(DEFAULT_MOTORS, edits, tmp_path / "motors.toml", added=added)


AK80_6 = {"profile": "AK80-6", "reply_id": 0x00}


def test_default_file_reads():
    """The shipped file maps joints 1..3 to DM-J4310 ids 1..3 replying on 0x11..0x13."""
    cfg = load_motors()
    assert [m.joint for m in cfg.motors] == [1, 2, 3]
    assert [(m.can_id, m.reply_id) for m in cfg.motors] == [(1, 0x11), (2, 0x12), (3, 0x13)]
    assert all(m.profile == "DM-J4310" and m.protocol == "damiao" for m in cfg.motors)
    assert cfg.bus.bitrate == 1_000_000


def test_duplicate_can_id_rejected(tmp_path):
    """Two motors with the same command id → ConfigError naming the id."""
    with pytest.raises(ConfigError, match="duplicate can_id 2"):
        load_motors(_write(tmp_path, motors={3: {"can_id": 0x02}}))


def test_duplicate_reply_route_rejected(tmp_path):
    """Two AK80-6 (Katz) motors whose replies share reply id 0 and D0 byte 0x02 (command ids
    0x002 and 0x102, no other clash) → the ConfigError of the duplicate route, naming joint 3
    and joint 2."""
    motors = {j: {**AK80_6, "can_id": cmd} for j, cmd in ((1, 0x01), (2, 0x02), (3, 0x102))}
    with pytest.raises(ConfigError, match=r"duplicate reply id \+ D0 id \(0, 2\) .*\(also joint 2\)"):
        load_motors(_write(tmp_path, motors=motors))


def test_damiao_ids_above_15_rejected(tmp_path):
    """A Damiao ESC id 0x22 would alias the status nibble (D0 = id | status << 4): refused."""
    with pytest.raises(ConfigError, match=r"can_id.*1…15, got 0x22"):
        load_motors(_write(tmp_path, motors={3: {"can_id": 0x22, "reply_id": 0x12}}))


def test_torque_limit_above_motor_range_rejected(tmp_path):
    """A 12 N·m joint limit on a ±10 N·m DM-J4310 → ConfigError (it would wrap)."""
    with pytest.raises(ConfigError, match="torque range"):
        load_motors(_write(tmp_path, motors={1: {"torque_limit_nm": 12.0}}))


def test_gear_ratio_scales_torque_check(tmp_path):
    """With a 2:1 reduction, 18 N·m at the joint is 9 N·m at the motor: accepted."""
    cfg = load_motors(_write(tmp_path, motors={1: {"gear_ratio": 2.0, "torque_limit_nm": 18.0,
                                                   "position_limits_rad": [-6.0, 6.0]}}))
    assert cfg.motors[0].joint_to_motor_torque(18.0) == pytest.approx(9.0)


def test_position_limits_beyond_encoder_range_rejected(tmp_path):
    """Joint limits mapping outside the ±12.5 rad position field → ConfigError."""
    with pytest.raises(ConfigError, match="position range"):   # ±1.5708 rad → ±14.1 rad
        load_motors(_write(tmp_path, motors={1: {"gear_ratio": 9.0}}))


def test_missing_joint_and_unknown_key_rejected(tmp_path):
    """A joint without a motor, or a misspelt key, → ConfigError."""
    with pytest.raises(ConfigError, match="one motor per joint"):
        load_motors(_write(tmp_path, motors={3: {"joint": 2}}))
    with pytest.raises(ConfigError, match="unknown key"):
        load_motors(_write(tmp_path, motors={1: {"gear_ratio": None}},
                           added={"motors.0.gear_ration": 1.0}))
    with pytest.raises(ConfigError, match="11-bit"):
        load_motors(_write(tmp_path, motors={1: {"can_id": 0x801}}))


def test_joint_motor_mapping_roundtrip(tmp_path):
    """direction −1, offset 0.3, gear 2: q_m = 0.3 − 2 q; the reply maps back to q, q̇, τ."""
    m = load_motors(_write(tmp_path, motors={1: {
        "direction": -1, "zero_offset_rad": 0.3, "gear_ratio": 2.0,
        "position_limits_rad": [-3.0, 3.0]}})).motors[0]
    assert m.joint_to_motor_position(0.5) == pytest.approx(0.3 - 1.0)
    q, dq, tau = m.motor_to_joint(0.3 - 1.0, -2.0 * 0.7, m.joint_to_motor_torque(4.0))
    assert (q, dq, tau) == pytest.approx((0.5, 0.7, 4.0))


def test_route_by_reply_id_and_d0(tmp_path):
    """Damiao: D0 low nibble (status in the high one); Katz: the whole D0 — ids 1 and 17 differ."""
    cfg = load_motors()
    assert cfg.route(0x12, 0x12) == 1          # status 1 (enabled), id 2
    assert cfg.route(0x12, 0xA2) == 1          # status A (over-current), id 2
    assert cfg.route(0x12, 0x13) is None       # id 3 on motor 2's reply id: wrong id
    assert cfg.route(0x00, 0x02) is None       # nobody replies on 0
    katz = load_motors(_write(tmp_path, motors={j: {**AK80_6, "can_id": can_id}
                                                for j, can_id in ((1, 0x01), (2, 0x11), (3, 0x03))}))
    assert [m.can_id for m in katz.motors] == [1, 17, 3]
    assert katz.route(0x00, 17) == 1 and katz.route(0x00, 1) == 0 and katz.route(0x00, 0x21) is None


def test_emulate_widens_windows_only_for_the_emulator(tmp_path):
    """--emulate: 4 ms reply window and 3-period staleness; a real bus keeps the file's values."""
    path = _write(tmp_path, {"bus.interface": "virtual"})
    emulated = make_can_backend(path, "virtual", "unused", 0.01, emulate=True, plant=object())
    real = make_can_backend(path, "virtual", "unused", 0.01, emulate=False)
    assert (emulated.reply_timeout_s, emulated.stale_after_periods) == (0.004, 3.0)
    assert (real.reply_timeout_s, real.stale_after_periods) == (0.0015, 2.0)
    assert real.transactions_per_cycle == 2
    assert make_can_backend(path, "virtual", "unused", 0.002).transactions_per_cycle == 1


@pytest.mark.parametrize("profile,ranges,peak_nm", [
    # the vendor's parameter table (PMAX rad, VMAX rad/s, TMAX N·m; peak torque N·m)
    ("DM-J4310", (12.5, 30.0, 10.0), 7.0),
    ("DM-J4340", (12.5, 8.0, 28.0), 27.0),
    ("DM-J8009", (12.5, 45.0, 54.0), 40.0),
])
def test_damiao_profiles_and_the_default_torque_limit_is_the_datasheet_peak(tmp_path, profile,
                                                                             ranges, peak_nm):
    """A motor without torque_limit_nm gets the datasheet peak × gear_ratio (2 here), not the
    codec range; the ranges are the vendor's factory PMAX/VMAX/TMAX."""
    from ama_pin.hardware.profiles import PROFILES

    cfg = load_motors(_write(tmp_path, motors={j: {"profile": profile, "torque_limit_nm": None,
                                                   "gear_ratio": 2.0} for j in (1, 2, 3)}))
    p = PROFILES[profile].ranges
    assert (p.position_rad[1], p.velocity_rad_s[1], p.torque_nm[1]) == ranges
    assert [m.torque_limit_nm for m in cfg.motors] == [2.0 * peak_nm] * 3


def test_builtin_scenarios_run_inside_the_shipped_joint_limits():
    """Every built-in scenario's joint reference stays 0.3 rad inside the shipped motors file's
    position limits (this arm's range) and below the description's velocity limits."""
    from ama_pin.core.resources import SCENARIO_DIR
    from ama_pin.experiment.setup import make_reference, scenario_arm
    from ama_pin.experiment.scenario import load_scenario

    motors = load_motors(DEFAULT_MOTORS).motors
    lo = np.array([m.position_limits_rad[0] for m in motors])
    hi = np.array([m.position_limits_rad[1] for m in motors])
    names = sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))
    assert len(names) >= 6
    for name in names:
        scenario = load_scenario(name)
        arm = scenario_arm(scenario)
        ref = make_reference(scenario, arm, train=False)
        assert np.all(ref.q_rad.min(axis=0) >= lo + 0.3), name
        assert np.all(ref.q_rad.max(axis=0) <= hi - 0.3), name
        assert np.all(np.abs(ref.dq_rad_s).max(axis=0) < arm.velocity_limit_rad_s), name
