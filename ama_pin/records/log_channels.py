"""The channels of a run's log: topic, schema name and JSON schema of each, in one place.

The MCAP log (:mod:`ama_pin.records.mcap_log`) writes them; a live publisher (Foxglove, ROS 2
bridge) should publish the same topics with the same schemas, so that a recorded run and a live
one look alike in the tools. Every message is JSON (``message_encoding = "json"``) with a
``timestamp`` ({sec, nsec}, the Foxglove/ROS convention) and SI units named in the field names.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Channel", "CHANNELS", "JOINT_STATE", "JOINT_REFERENCE", "JOINT_TORQUE", "WRIST",
           "CAN_FRAME", "RUN_STATUS", "SCHEMA_ENCODING", "MESSAGE_ENCODING", "timestamp"]

SCHEMA_ENCODING = "jsonschema"
MESSAGE_ENCODING = "json"

_TIME = {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}}


def _vector(description: str) -> dict:
    return {"type": "array", "items": {"type": "number"}, "description": description}


def _point(description: str) -> dict:
    return {"type": "object", "description": description,
            "properties": {k: {"type": "number"} for k in ("x", "y", "z")}}


@dataclass(frozen=True)
class Channel:
    """One channel: its topic, schema name and JSON schema."""

    topic: str
    schema_name: str
    schema: dict


JOINT_STATE = Channel("/ama/joint_states", "ama_pin.JointState", {
    "type": "object", "title": "ama_pin.JointState",
    "description": "the joints at one control instant: what the controller saw (measured) and, "
                   "in simulation, the truth",
    "properties": {"timestamp": _TIME, "t_s": {"type": "number"},
                   "name": {"type": "array", "items": {"type": "string"}},
                   "position_rad": _vector("measured joint positions [rad]"),
                   "velocity_rad_s": _vector("measured joint velocities [rad/s]"),
                   "position_true_rad": _vector("true joint positions [rad] (= measured on hardware)"),
                   "velocity_true_rad_s": _vector("true joint velocities [rad/s]")}})

JOINT_REFERENCE = Channel("/ama/joint_reference", "ama_pin.JointReference", {
    "type": "object", "title": "ama_pin.JointReference",
    "properties": {"timestamp": _TIME, "t_s": {"type": "number"},
                   "position_rad": _vector("reference joint positions [rad]"),
                   "velocity_rad_s": _vector("reference joint velocities [rad/s]"),
                   "acceleration_rad_s2": _vector("reference joint accelerations [rad/s²]")}})

JOINT_TORQUE = Channel("/ama/joint_torques", "ama_pin.JointTorque", {
    "type": "object", "title": "ama_pin.JointTorque",
    "properties": {"timestamp": _TIME, "t_s": {"type": "number"},
                   "commanded_nm": _vector("the controller's torque [N·m]"),
                   "sent_nm": _vector("after the loop's limits, sent to the backend [N·m]"),
                   "qp_failed": {"type": "boolean"}, "violation": {"type": "boolean"}}})

WRIST = Channel("/ama/wrist", "ama_pin.WristPosition", {
    "type": "object", "title": "ama_pin.WristPosition",
    "description": "wrist-centre position in the arm base frame",
    "properties": {"timestamp": _TIME, "t_s": {"type": "number"},
                   "position_m": _point("the true (simulation) or forward-kinematics (hardware) "
                                        "wrist centre [m]"),
                   "reference_m": _point("the reference wrist centre [m]"),
                   "error_m": {"type": "number", "description": "Euclidean error [m]"}}})

CAN_FRAME = Channel("/ama/can/frames", "ama_pin.CanFrame", {
    "type": "object", "title": "ama_pin.CanFrame",
    "description": "one CAN frame the host sent, had refused, or received",
    "properties": {"timestamp": _TIME, "channel": {"type": "string"},
                   "direction": {"type": "string", "enum": ["tx", "rx", "tx-failed"]},
                   "id": {"type": "integer"}, "data_hex": {"type": "string"},
                   "is_error_frame": {"type": "boolean"}}})

RUN_STATUS = Channel("/ama/run/status", "ama_pin.RunStatus", {
    "type": "object", "title": "ama_pin.RunStatus",
    "description": "written once, at the end of the log: how the run ended, and its metrics",
    "properties": {"timestamp": _TIME, "status": {"type": "string"},
                   "completed": {"type": "boolean"}, "reason": {"type": "string"},
                   "n_steps": {"type": "integer"}, "metrics": {"type": "object"},
                   "backend_stats": {"type": "object"}}})

CHANNELS = (JOINT_STATE, JOINT_REFERENCE, JOINT_TORQUE, WRIST, CAN_FRAME, RUN_STATUS)


def timestamp(t_ns: int) -> dict:
    """{sec, nsec} of a time in ns."""
    return {"sec": int(t_ns // 1_000_000_000), "nsec": int(t_ns % 1_000_000_000)}
