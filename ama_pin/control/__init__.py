"""Lower layer: MPC on the manipulator dynamics (plain and offset-free), RBF compensation, computed
torque, PID, the QP-failure
guard. Controllers follow :class:`ama_pin.core.protocols.Controller`."""

__all__ = ["base_estimator", "base_feedforward", "bootstrap", "compensator", "ctc", "dob",
           "estimation", "factory", "guard", "kernel_module", "kernels", "kinematic_filter",
           "linear_model", "mpc", "mpc_problem", "mpc_qp", "ofmpc", "pid", "settings",
           "state_estimator"]
