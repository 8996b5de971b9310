"""One bus per motor: each motor's frames travel on its own channel, and the run completes."""

import numpy as np

from ama_pin.hardware.factory import make_can_backend
from ama_pin.hardware.motors import load_motors
from ama_pin.model.dynamics import FullDynamics
from ama_pin.model.robot import load_arm
from ama_pin.experiment.loop import run_closed_loop
from ama_pin.sim.plant import Plant
from tests.toml_edit import edited_toml


def test_each_motor_on_its_own_bus(kit, motors_file):
    """Motors 1–3 on channels <c>-a/b/c: a PD+gravity run completes; a sniffer on each channel
    sees only its motor's commands and replies, and the backend reports the three channels."""
    path, channel = motors_file()
    path = edited_toml(path, {}, path,
                       added={f"motors.{j - 1}.channel": f"{channel}-{j}" for j in (1, 2, 3)})
    config = load_motors(path)
    assert config.channels == tuple(f"{channel}-{j}" for j in (1, 2, 3))
    sniffers = [kit.Sniffer(c) for c in config.channels]

    def check():
        plant = Plant(load_arm())
        backend = make_can_backend(path, "virtual", None, 0.01, emulate=True, plant=plant,
                                   stale_after_periods=3.0, reply_timeout_s=0.004)
        ref = kit.sine_reference(0.3, 0.01)
        log = run_closed_loop(backend, kit.PDGravity(), ref,
                              FullDynamics(load_arm().model).gravity(ref.q_rad[0]),
                              np.full(3, 10.0), np.full(3, 10.0))
        assert log.status == "completed"
        assert backend.stats()["channels"] == list(config.channels)

    kit.retry(check)
    for m, sniffer in zip(config.motors, sniffers):
        sniffer.close()
        ids = {f.arbitration_id for f in sniffer.frames}
        assert m.can_id in ids and m.reply_id in ids
        others = {o.can_id for o in config.motors if o is not m} | {
            o.reply_id for o in config.motors if o is not m}
        assert not ids & others, (m.joint, ids)
