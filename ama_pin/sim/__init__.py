"""Simulation backend: the Pinocchio plant (arm under the drone, prescribed base motion),
disturbances and :class:`~ama_pin.sim.backend.SimBackend`. Never imports what drives it."""

__all__ = ["actuator", "mock", "backend", "base_motion", "disturbance", "plant"]
