"""Lower layer: MPC on the manipulator dynamics, RBF compensation, computed torque."""
