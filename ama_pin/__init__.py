"""ama-pin: hierarchical trajectory-tracking control of an aerial manipulator arm.

Upper layer (``ama_pin.planning``): Bézier paths → multi-module RBF inverse kinematics → joint
references. Lower layer (``ama_pin.control``): MPC on the manipulator dynamics + RBF compensation.
The model (``ama_pin.model``) comes from one arm description → URDF → Pinocchio.
"""

__version__ = "0.1.0"
