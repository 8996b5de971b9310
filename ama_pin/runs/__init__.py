"""Experiments: the scenario spec, the control loop, the runner that takes any backend, metrics,
outputs, the weights store, training, sweeps and benchmarks."""

__all__ = ["bench_can", "bench_control", "bench_ik", "build", "episode", "excite", "loop", "identify", "metrics", "outputs",
           "runner", "scenario", "sweep", "training", "weights"]
