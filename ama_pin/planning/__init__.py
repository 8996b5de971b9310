"""Upper layer: Bézier paths, singular trajectory lines, multi-module RBF IK, joint references."""
