"""Benchmarks beside the library (``ama bench``): IK, control, CAN loop, live viewer, peers,
MuJoCo."""

__all__ = ["can", "control", "ik", "live_viewer", "machine", "mujoco", "peer_crocoddyl",
           "peer_problem", "peers"]
