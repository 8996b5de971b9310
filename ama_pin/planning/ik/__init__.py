"""Position IK of the wrist centre: the closed form, the multi-module RBF networks (features,
training, weights, online update), the Newton refinement, the batched four-branch path (and
its compiled kernels) and the one entry point ``solve.solve_ik``.

Imports nothing at package import; the modules are loaded on use."""

__all__ = ["analytic", "batch", "batch_kernels", "features", "online", "rbf_ik", "refine", "solve",
           "store", "training"]
