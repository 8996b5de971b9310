"""The model layer: arm description → URDF → Pinocchio model; kinematics; dynamics (full and
nominal); the drone with the arm beneath it."""

__all__ = ["aerial", "consistent_fit", "description", "description_writer", "dynamics", "gravity", "identification",
           "kinematics", "robot", "urdf_writer"]
