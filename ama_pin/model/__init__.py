"""The model layer: arm description → URDF → Pinocchio model; kinematics; dynamics (full and nominal)."""
