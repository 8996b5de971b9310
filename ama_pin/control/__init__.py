"""Lower layer: MPC on the manipulator dynamics, RBF compensation, computed torque, the QP-failure
guard. Controllers follow :class:`ama_pin.core.protocols.Controller`."""

__all__ = ["bootstrap", "compensator", "ctc", "dob", "estimation", "factory", "guard", "kernels",
           "linear_model", "mpc", "mpc_problem", "mpc_qp", "settings"]
