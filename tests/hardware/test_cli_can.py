"""``ama can scan`` against the emulator on the virtual bus."""

import json
import re

import pytest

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


@pytest.mark.parametrize("action", [None, "scan", "read-registers", "set-id", "set-timeout",
                                    "clear"])
def test_every_can_subcommand_has_a_complete_description(action, capsys):
    """``ama can [ACTION] --help`` shows a description of whole sentences (none cut off), that
    says the bus lock refuses it during a run; scan's keeps its safety warning."""
    argv = ["can"] + ([action] if action else []) + ["--help"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    after_usage = out.split("\n\n", 1)[1]
    description = " ".join(after_usage.split("\n\n")[0].split())
    assert not description.startswith(("options:", "positional arguments:")), out
    assert description.endswith("."), f"cut off: {description!r}"
    assert len(re.findall(r"\. ", description)) >= 1, description
    assert "Refused while a run holds the bus" in description
    if action == "scan":
        assert "never scan a bus whose arm is running" in description
        assert "disable frame" in description


def test_scan_reads_the_katz_firmwares_seven_byte_reply(kit, motors_file, capsys):
    """Three AK80-6 behind the open-firmware model (7-byte replies, D6 = bus voltage, all on
    master id 0): every motor answers, and the voltage reads back within half a step of the
    24 V supply (step 40/255 V)."""
    path, channel = motors_file(motors={j: {"profile": "AK80-6", "reply_id": 0x00}
                                        for j in (1, 2, 3)})
    from ama_pin.hardware.emulator import StaticPlant

    with kit.open_firmware().OpenFirmwareArm(load_motors(path), StaticPlant(), channel=channel):
        code = main(["can", "scan", "--motors", str(path), "--json"])
    assert code == 0
    motors = json.loads(capsys.readouterr().out)["motors"]
    assert [m["answered"] for m in motors] == [True] * 3
    assert all(abs(m["bus_voltage_v"] - 24.0) <= 0.5 * 40 / 255 + 1e-9 for m in motors)
