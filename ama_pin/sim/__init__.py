"""Simulation backend: the Pinocchio plant (arm under the drone, prescribed base motion),
disturbances and :class:`~ama_pin.sim.backend.SimBackend`. Never imports what drives it."""

__all__ = ["actuator", "backend", "base_motion", "compiled_plant", "coupling", "disturbance",
           "flown_drone", "friction", "mock", "mujoco_model", "mujoco_plant", "plant", "plant_comparison",
           "pose_sensor", "sensor", "velocity_sensor"]
