"""Benchmarks beside the library (``ama bench``): IK, control, CAN loop, live viewer, peers,
cold start."""

__all__ = ["can", "cold_start", "control", "ik", "live_viewer", "machine", "peer_crocoddyl",
           "peer_problem", "peers"]
