"""The model layer: arm description → URDF → Pinocchio model; kinematics; dynamics (full and
nominal); the drone with the arm beneath it."""

__all__ = ["aerial", "description", "dynamics", "gravity", "kinematics", "robot", "urdf_writer"]
