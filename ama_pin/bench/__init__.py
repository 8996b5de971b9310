"""Benchmarks beside the library (``ama bench``): IK, control, CAN loop, live viewer, peers,
MuJoCo, cold start."""

__all__ = ["can", "cold_start", "control", "ik", "live_viewer", "machine", "mujoco",
           "peer_crocoddyl", "peer_problem", "peers", "qp_replay"]
