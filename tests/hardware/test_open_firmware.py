"""The open-firmware motor model itself (tests/hardware/open_firmware.py): behaviour taken
from the open drivers that no safety test exercises on its own."""

import time

from ama_pin.hardware import mit_codec as mc


def test_open_katz_firmware_zeroes_its_commands_after_can_timeout(kit, motors_file):
    """The open model's Katz motor (its CAN_TIMEOUT at 50 ms): a 2 N·m command shows in the next
    answer (each answer is packed before its frame is parsed); 0.2 s without an MIT command —
    special frames do not count — and the answer shows 0 N·m, while without a CAN_TIMEOUT the
    2 N·m stay."""
    import can

    from ama_pin.hardware.emulator import StaticPlant
    from ama_pin.hardware.motors import load_motors

    path, channel = motors_file(motors={j: {"profile": "AK80-6", "reply_id": 0x00}
                                        for j in (1, 2, 3)})
    config = load_motors(path)
    m = config.motors[0]
    command = mc.encode_command(mc.MitCommand(torque_nm=2.0), m.ranges)

    def torque_after_silence(timeout_s: float) -> float:
        with kit.open_firmware().OpenFirmwareArm(config, StaticPlant(), channel=channel,
                                                 katz_can_timeout_s=timeout_s):
            bus = can.Bus(interface="virtual", channel=channel)

            def exchange(data):
                bus.send(can.Message(arbitration_id=m.can_id, data=data, is_extended_id=False))
                msg = bus.recv(timeout=1.0)
                return mc.decode_reply(bytes(msg.data), m.ranges, "katz").torque_nm

            exchange(mc.ENTER_MOTOR_MODE)
            exchange(command)
            assert abs(exchange(mc.ENTER_MOTOR_MODE) - 2.0) < 24 / 4095
            time.sleep(0.2)
            torque = exchange(mc.ENTER_MOTOR_MODE)
            bus.shutdown()
        return torque

    assert abs(torque_after_silence(0.05)) < 24 / 4095
    assert abs(torque_after_silence(0.0) - 2.0) < 24 / 4095


def test_packing_wraps_and_decoding_is_the_bin_bottom(kit):
    """The firmware's float_to_uint has no clamp: +10.5 N·m on ±10 N·m (12 bits) is
    (int)(20.5 · 4095/20) = (int)4197.375 = 4197, whose low 12 bits are 4197 − 4096 = 101 —
    about −9.5 N·m; uint_to_float of 101 is 101 · 20/4095 − 10 (the bottom of the bin)."""
    fw = kit.open_firmware()
    assert fw.firmware_float_to_uint(10.5, -10.0, 10.0, 12) == 101
    assert fw.firmware_uint_to_float(101, -10.0, 10.0, 12) == 101 * 20 / 4095 - 10
    assert abs(fw.firmware_uint_to_float(101, -10.0, 10.0, 12) + 9.5) < 0.01
    assert fw.firmware_float_to_uint(-10.0, -10.0, 10.0, 12) == 0
