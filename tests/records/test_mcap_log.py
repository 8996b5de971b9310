"""The run's MCAP log against the run it records: every time series message carries the log's
values (non-finite ones as JSON null), one message per step and topic, in order."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from ama_pin.records.log_channels import JOINT_REFERENCE, JOINT_STATE, JOINT_TORQUE, WRIST
from ama_pin.records.mcap_log import write_run_mcap
from ama_pin.experiment.assemble import run_scenario
from ama_pin.experiment.scenario import load_scenario

pytest.importorskip("mcap")


def test_messages_carry_the_logged_values(tmp_path):
    from mcap.reader import make_reader

    scenario = load_scenario("standard")
    scenario = replace(scenario, reference=replace(scenario.reference, duration_s=0.5))
    result = run_scenario(scenario, "mpc+rbf", 0)
    log, ref = result.log, result.reference
    log.q_true_rad[3, 1] = np.nan                       # a missing reading
    path = write_run_mcap(tmp_path / "run.mcap", result, t0_wall_s=100.0)
    topics: dict[str, list] = {}
    with open(path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages():
            topics.setdefault(channel.topic, []).append((message.log_time, json.loads(message.data)))
    for topic in (JOINT_STATE.topic, JOINT_REFERENCE.topic, JOINT_TORQUE.topic, WRIST.topic):
        assert [m["t_s"] for _, m in topics[topic]] == pytest.approx(list(log.t_s)), topic
        assert [t for t, _ in topics[topic]] == [round(1e11 + 1e9 * t) for t in log.t_s]
    state = [m for _, m in topics[JOINT_STATE.topic]]
    assert state[3]["position_true_rad"] == [log.q_true_rad[3, 0], None, log.q_true_rad[3, 2]]
    k = len(log) // 2
    assert state[k]["position_rad"] == list(log.q_meas_rad[k])
    assert state[k]["velocity_true_rad_s"] == list(log.dq_true_rad_s[k])
    torque = topics[JOINT_TORQUE.topic][k][1]
    assert torque["commanded_nm"] == list(log.tau_cmd_nm[k])
    assert torque["sent_nm"] == list(log.tau_sent_nm[k])
    assert topics[JOINT_REFERENCE.topic][k][1]["acceleration_rad_s2"] == list(ref.ddq_rad_s2[k])
    wrist = topics[WRIST.topic][k][1]
    assert [wrist["reference_m"][a] for a in "xyz"] == list(ref.wrist_m[k])
    position = np.array([wrist["position_m"][a] for a in "xyz"])
    assert wrist["error_m"] == pytest.approx(np.linalg.norm(position - ref.wrist_m[k]), abs=1e-15)
