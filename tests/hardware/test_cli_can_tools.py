"""``ama can read-registers | set-id | set-timeout | clear`` against the emulator, the --yes
guard, and the refusal while a run holds the bus (its lock file)."""

import json
import re
import time

import pytest

from ama_pin.cli import main
from ama_pin.hardware.buslock import BusBusy, BusLock


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    monkeypatch.setenv("AMA_CACHE_DIR", str(tmp_path / "cache"))


def _bus(channel):
    return ["--interface", "virtual", "--channel", channel, "--emulate"]


def test_read_registers_shows_factory_timeout_off(capsys):
    """The emulated motors: MIT mode, the file's ranges, TIMEOUT 0 (the factory: watchdog off)."""
    assert main(["can", "read-registers", *_bus("tools-1"), "--json"]) == 0
    motors = json.loads(capsys.readouterr().out)["motors"]
    assert [m["joint"] for m in motors] == [1, 2, 3]
    regs = motors[1]["registers"]
    assert (regs["ESC_ID"], regs["MST_ID"], regs["CTRL_MODE"], regs["TIMEOUT"]) == (2, 0x12, 1, 0)
    assert (regs["PMAX"], regs["VMAX"], regs["TMAX"]) == (12.5, 30.0, 10.0)
    assert motors[1]["problems"] == []


def test_changing_tools_need_yes(capsys):
    """set-timeout, set-id and clear without --yes: exit 2, nothing sent."""
    assert main(["can", "set-timeout", *_bus("tools-2"), "--timeout-s", "0.02"]) == 2
    assert main(["can", "set-id", *_bus("tools-2"), "--joint", "1", "--esc-id", "4",
                 "--master-id", "0x14"]) == 2
    assert main(["can", "clear", *_bus("tools-2")]) == 2
    assert "--yes" in capsys.readouterr().err


def test_set_timeout_reads_back_and_set_id_refuses_aliasing_ids(capsys):
    """TIMEOUT 20 ms = 400 × 50 µs on every motor (read back); an ESC id 0x11 is refused."""
    assert main(["can", "set-timeout", *_bus("tools-3"), "--timeout-s", "0.02", "--yes",
                 "--json"]) == 0
    assert [m["timeout"] for m in json.loads(capsys.readouterr().out)["motors"]] == [400] * 3
    assert main(["can", "set-id", *_bus("tools-3"), "--joint", "1", "--esc-id", "0x11",
                 "--master-id", "0x21", "--yes"]) == 2
    assert "1…15" in capsys.readouterr().err
    assert main(["can", "set-id", *_bus("tools-3"), "--joint", "2", "--esc-id", "5",
                 "--master-id", "0x15", "--yes", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["esc_id"] == 5
    assert main(["can", "clear", *_bus("tools-3"), "--yes"]) == 0


def test_tools_refuse_while_a_run_holds_the_bus(capsys):
    """With the channel's lock held (as a run holds it), every tool exits 1 naming the holder."""
    with BusLock("virtual", ["tools-4"]):
        for argv in (["can", "read-registers"], ["can", "scan"],
                     ["can", "clear", "--yes"],
                     ["can", "set-timeout", "--timeout-s", "0.02", "--yes"]):
            assert main([*argv, *_bus("tools-4")]) == 1, argv
            assert "held by another process" in capsys.readouterr().err
        with pytest.raises(BusBusy):
            BusLock("virtual", ["tools-4"]).acquire()
    assert main(["can", "read-registers", *_bus("tools-4")]) == 0


def _open_motors(kit, channel, **options):
    """The shipped motors on ``channel`` behind the open-firmware model (no --emulate)."""
    from dataclasses import replace

    from ama_pin.hardware.emulator import StaticPlant
    from ama_pin.hardware.motors import load_motors

    config = load_motors()
    config = replace(config, bus=replace(config.bus, interface="virtual", channel=channel))
    return kit.open_firmware().OpenFirmwareArm(config, StaticPlant(), channel=channel, **options)


def test_store_disables_first_expects_no_echo_and_confirms_by_reading_back(kit, capsys):
    """Against the open-firmware model (no answer to a store; a store while enabled is ignored):
    motors left enabled, ``set-timeout --store`` exits 0, every motor stored once and none
    refused a store (each was disabled first), and flash holds 400 (20 ms)."""
    import can

    with _open_motors(kit, "tools-open-1") as device:
        bus = can.Bus(interface="virtual", channel="tools-open-1")
        for can_id in (1, 2, 3):
            bus.send(can.Message(arbitration_id=can_id, data=bytes([0xFF] * 7 + [0xFC]),
                                 is_extended_id=False))
        time.sleep(0.05)
        bus.shutdown()
        assert all(st.enabled for st in device.motors)
        code = main(["can", "set-timeout", "--interface", "virtual", "--channel", "tools-open-1",
                     "--timeout-s", "0.02", "--store", "--yes", "--json"])
        captured = capsys.readouterr()
        assert code == 0, captured.err
        assert [m["timeout"] for m in json.loads(captured.out)["motors"]] == [400] * 3
        assert [st.stores for st in device.motors] == [1, 1, 1]
        assert [st.stores_refused for st in device.motors] == [0, 0, 0]
        assert [st.flash[9] for st in device.motors] == [400] * 3


def test_store_that_does_not_take_is_refused(kit, capsys):
    """A firmware that answers a TIMEOUT write without taking it: the read-back after the store
    names the register and both values, exit 1."""
    with _open_motors(kit, "tools-open-2", ignore_writes={9}):
        code = main(["can", "set-timeout", "--interface", "virtual", "--channel", "tools-open-2",
                     "--timeout-s", "0.02", "--store", "--yes"])
    err = capsys.readouterr().err
    assert code == 1 and re.search(r"TIMEOUT \(9\) reads back 0 after storing 400", err), err


def test_set_id_store_is_confirmed_under_the_new_ids(kit, capsys):
    """``set-id --store`` on the open firmware: the motor answers under its new ids and its
    flash holds them."""
    with _open_motors(kit, "tools-open-3") as device:
        code = main(["can", "set-id", "--interface", "virtual", "--channel", "tools-open-3",
                     "--joint", "2", "--esc-id", "5", "--master-id", "0x15", "--store", "--yes"])
        assert code == 0, capsys.readouterr().err
        st = device.motors[1]
        assert (st.flash[8], st.flash[7], st.stores) == (5, 0x15, 1)
