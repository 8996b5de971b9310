"""Upper layer: Bézier paths, singular trajectory lines, multi-module RBF IK, joint references.

Imports nothing at package import; the modules are loaded on use."""

__all__ = ["approach", "base_prediction", "bezier", "excitation", "ik", "reference", "singular",
           "workspace", "world_reference"]
