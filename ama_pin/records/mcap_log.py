"""The run's log as an MCAP file: time series, CAN frames and the stop reason, typed channels.

Every run, simulated or on the motors, completed or stopped, writes ``run.mcap`` up to its last
control step (:func:`write_run_mcap`, called where the run's outputs are written). The channels
and their JSON schemas are :data:`ama_pin.records.log_channels.CHANNELS`: joint states, the joint
reference, the torques, the wrist position and its reference, every CAN frame sent, refused and
received (with its bus time stamp), and one final status message (status, reason, metrics,
backend statistics). Foxglove Studio and the ROS 2 MCAP tools open it; ``ama log show FILE``
summarises it (:func:`summarise_mcap`).

Times (``log_time``) are wall-clock ns: control instant k at t0 + k·T, with t0 the backend's
wall time of t = 0 (CAN: the activation; simulation: the start of the loop), and each CAN frame
at its own stamp. The ``mcap`` package is imported when a log is written or read.
"""

from __future__ import annotations

import io
import json
import math
import time
from pathlib import Path

import numpy as np

from ama_pin.core.io import to_jsonable, write_bytes_atomic
from ama_pin.records.log_channels import (CAN_FRAME, CHANNELS, JOINT_REFERENCE, JOINT_STATE,
                                       JOINT_TORQUE, MESSAGE_ENCODING, RUN_STATUS, SCHEMA_ENCODING,
                                       WRIST, timestamp)
from ama_pin.records.run_log import wrist_trace_m

__all__ = ["write_run_mcap", "summarise_mcap", "MCAP_NAME", "PROFILE"]

MCAP_NAME = "run.mcap"
PROFILE = ""  # plain JSON channels (no ROS 2 profile)
JOINT_NAMES = ["joint1", "joint2", "joint3"]


def _xyz(row) -> dict:
    return {"x": row[0], "y": row[1], "z": row[2]}


def _finite(x) -> bool:
    return x is not None and math.isfinite(x)


def _rows(a) -> list:
    """The rows of ``a`` (N, …) as lists of floats, non-finite values as None (JSON has no NaN):
    one conversion per array, not per message."""
    a = np.asarray(a, float)
    rows = a.reshape(len(a), -1).tolist()
    if not np.isfinite(a).all():
        rows = [[x if math.isfinite(x) else None for x in row] for row in rows]
    return rows


def write_run_mcap(path: str | Path, result, frames=None, t0_wall_s: float | None = None) -> Path:
    """Write the log of ``result`` (a :class:`~ama_pin.experiment.episode.RunResult`, complete or up to
    a stop) with the CAN ``frames`` (:class:`~ama_pin.hardware.transport.FrameRecord` tuples)
    to ``path`` atomically; returns the path."""
    from mcap.writer import Writer  # lazy: optional dependency

    log, ref = result.log, result.reference
    n = len(log)
    stats = log.backend_stats or {}
    if t0_wall_s is None:
        t0_wall_s = stats.get("t0_wall_s") or (time.time() - (log.wall_s if np.isfinite(
            log.wall_s) else 0.0))
    buf = io.BytesIO()
    writer = Writer(buf)
    writer.start(profile=PROFILE, library="ama-pin")
    ids = {}
    for ch in CHANNELS:
        schema_id = writer.register_schema(name=ch.schema_name, encoding=SCHEMA_ENCODING,
                                           data=json.dumps(ch.schema).encode())
        ids[ch.topic] = writer.register_channel(topic=ch.topic, message_encoding=MESSAGE_ENCODING,
                                                schema_id=schema_id)
    writer.add_metadata("run", {k: str(v) for k, v in {
        "scenario": result.scenario.name, "controller": result.controller, "seed": result.seed,
        "backend": stats.get("backend", ""), "status": log.status, "reason": log.reason,
        "control_period_s": result.scenario.control_period_s, "t0_wall_s": t0_wall_s}.items()})

    def put(channel, t_ns: int, msg: dict, seq: int, plain: bool = False) -> None:
        """``plain``: ``msg`` holds only JSON types already (no numpy, no NaN)."""
        msg = {"timestamp": timestamp(t_ns), **msg}
        writer.add_message(ids[channel.topic], log_time=t_ns, publish_time=t_ns,
                           data=json.dumps(msg if plain else to_jsonable(msg)).encode(),
                           sequence=seq)

    wrist = wrist_trace_m(log, result.arm.geometry) if n and result.arm is not None else None
    t0_ns = int(round(t0_wall_s * 1e9))
    if n:
        q_meas, dq_meas = _rows(log.q_meas_rad[:n]), _rows(log.dq_meas_rad_s[:n])
        q_true, dq_true = _rows(log.q_true_rad[:n]), _rows(log.dq_true_rad_s[:n])
        q_ref, dq_ref = _rows(ref.q_rad[:n]), _rows(ref.dq_rad_s[:n])
        ddq_ref = _rows(ref.ddq_rad_s2[:n])
        tau_cmd, tau_sent = _rows(log.tau_cmd_nm[:n]), _rows(log.tau_sent_nm[:n])
        qp_failed = np.asarray(log.qp_failed, bool).tolist()     # Python bools
        violation = np.asarray(log.violation, bool).tolist()
        t_list = np.asarray(log.t_s, float).tolist()
        if wrist is not None:
            wrist_rows, wref_rows = _rows(wrist[:n]), _rows(ref.wrist_m[:n])
            err = [float(np.linalg.norm(d)) for d in wrist[:n] - ref.wrist_m[:n]]
    for k in range(n):
        t_s = t_list[k]
        t_ns = t0_ns + int(round(t_s * 1e9))
        put(JOINT_STATE, t_ns, {"t_s": t_s, "name": JOINT_NAMES, "position_rad": q_meas[k],
                                "velocity_rad_s": dq_meas[k], "position_true_rad": q_true[k],
                                "velocity_true_rad_s": dq_true[k]}, k, plain=True)
        put(JOINT_REFERENCE, t_ns, {"t_s": t_s, "position_rad": q_ref[k],
                                    "velocity_rad_s": dq_ref[k],
                                    "acceleration_rad_s2": ddq_ref[k]}, k, plain=True)
        put(JOINT_TORQUE, t_ns, {"t_s": t_s, "commanded_nm": tau_cmd[k],
                                 "sent_nm": tau_sent[k], "qp_failed": qp_failed[k],
                                 "violation": violation[k]}, k, plain=True)
        if wrist is not None:
            put(WRIST, t_ns, {"t_s": t_s, "position_m": _xyz(wrist_rows[k]),
                              "reference_m": _xyz(wref_rows[k]), "error_m": err[k]}, k,
                plain=_finite(err[k]))
    last_ns = t0_ns + (int(round(float(log.t_s[-1]) * 1e9)) if n else 0)
    for seq, (t_wall, channel, direction, can_id, data, is_error) in enumerate(frames or ()):
        t_ns = int(round(t_wall * 1e9))
        last_ns = max(last_ns, t_ns)
        put(CAN_FRAME, t_ns, {"channel": channel, "direction": direction, "id": int(can_id),
                              "data_hex": bytes(data).hex(), "is_error_frame": bool(is_error)},
            seq)
    metrics = {k: v for k, v in result.metrics.items() if k != "backend_stats"}
    put(RUN_STATUS, last_ns, {"status": log.status, "completed": log.status == "completed",
                              "reason": log.reason, "n_steps": n, "metrics": metrics,
                              "backend_stats": stats}, 0)
    writer.finish()
    return write_bytes_atomic(path, buf.getvalue())


def summarise_mcap(path: str | Path) -> dict:
    """What a run's MCAP log holds: its metadata, messages per topic, time span, the final status
    (status, reason, headline metrics) and CAN frame counts — read with ``mcap``'s reader."""
    from mcap.reader import make_reader  # lazy: optional dependency

    counts: dict[str, int] = {}
    first_ns = last_ns = None
    status: dict = {}
    frames = {"tx": 0, "rx": 0, "tx-failed": 0, "error_frames": 0}
    with open(path, "rb") as f:
        reader = make_reader(f)
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        f.seek(0)
        reader = make_reader(f)
        for _, channel, message in reader.iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            first_ns = message.log_time if first_ns is None else min(first_ns, message.log_time)
            last_ns = message.log_time if last_ns is None else max(last_ns, message.log_time)
            if channel.topic == RUN_STATUS.topic:
                status = json.loads(message.data)
            elif channel.topic == CAN_FRAME.topic:
                frame = json.loads(message.data)
                frames[frame["direction"]] = frames.get(frame["direction"], 0) + 1
                frames["error_frames"] += bool(frame["is_error_frame"])
    metrics = status.get("metrics", {})
    return {"path": str(path), "metadata": meta.get("run", {}), "messages": counts,
            "duration_s": (last_ns - first_ns) / 1e9 if first_ns is not None else 0.0,
            "status": status.get("status"), "completed": status.get("completed"),
            "reason": status.get("reason"), "n_steps": status.get("n_steps"),
            "rms_cartesian_m": metrics.get("rms_cartesian_m"),
            "max_cartesian_error_m": metrics.get("max_cartesian_error_m"),
            "faults": metrics.get("faults"), "can_frames": frames}
