"""Experiments: the scenario spec, the plant and backend built from it, the control loop, one
run of a scenario, its metrics, real-time pacing, sweeps, training of the compensator and
excitation runs."""

__all__ = ["assemble", "build", "episode", "excite", "loop", "metrics", "pacing", "scenario",
           "setup", "sweep", "training", "weights"]
