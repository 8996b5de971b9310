"""``ama can scan`` against the emulator on the virtual bus."""

import json

from ama_pin.cli import main
from ama_pin.hardware.emulator import MotorEmulator
from ama_pin.hardware.motors import load_motors


def test_scan_lists_motors_with_status_and_temperatures(kit, motors_file, capsys):
    """Three emulated motors answer: ids, status (one over-temperature), temperatures, positions."""
    path, channel = motors_file()
    cfg = load_motors(path)
    with MotorEmulator(cfg, channel=channel) as emu:
        emu.plant.reset(kit.Q0)
        emu.motors[1].status = 0xB
        emu.motors[1].temperature_mos_c = 91.0
        code = main(["can", "scan", "--motors", str(path), "--json"])
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    motors = out["motors"]
    assert [(m["joint"], m["can_id"], m["reply_id"]) for m in motors] == [(1, 1, 17), (2, 2, 18),
                                                                          (3, 3, 19)]
    assert all(m["answered"] for m in motors)
    assert [m["status"] for m in motors] == ["disabled", "mos_over_temperature", "disabled"]
    assert motors[1]["temperature_mos_c"] == 91.0 and motors[0]["temperature_rotor_c"] == 30.0
    assert [round(m["position_rad"], 3) for m in motors] == [round(q, 3) for q in kit.Q0]


def test_scan_missing_motor_exit_1(motors_file, capsys):
    """No motor on the bus: every joint reported missing, exit status 1."""
    path, _ = motors_file()
    assert main(["can", "scan", "--motors", str(path), "--timeout", "0.02"]) == 1
    assert capsys.readouterr().out.count("NO ANSWER") == 3


def test_scan_emulate_needs_virtual(motors_file):
    """--emulate on socketcan is bad input (exit 2), before any bus is opened."""
    path, _ = motors_file()
    assert main(["can", "scan", "--motors", str(path), "--interface", "socketcan",
                 "--emulate"]) == 2
