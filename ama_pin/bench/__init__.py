"""Benchmarks beside the library (``ama bench``): IK, control, CAN loop, live viewer, peers."""

__all__ = ["can", "control", "ik", "live_viewer", "machine", "peer_crocoddyl", "peer_problem",
           "peers"]
