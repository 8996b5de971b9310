"""Simulation backend: the Pinocchio plant (arm under the drone, prescribed base motion),
disturbances and :class:`~ama_pin.sim.backend.SimBackend`. Never imports what drives it."""

__all__ = ["actuator", "backend", "base_motion", "compiled_plant", "coupling", "disturbance",
           "mock", "plant", "pose_sensor", "sensor"]
