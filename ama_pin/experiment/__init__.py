"""Experiments: the scenario spec, the plant and backend built from it, the control loop, one
run of a scenario, its metrics, real-time pacing, sweeps, training of the compensator,
excitation runs, the identified model as a learned part and the equal tuning of every
controller."""

__all__ = ["assemble", "build", "episode", "excite", "identified", "loop", "metrics", "pacing",
           "scenario", "setup", "sweep", "training", "tuning", "weights"]
