"""Experiments: the scenario spec, a run resolved from it (plant, backend, controller), the
control loop, one run of a scenario, its metrics, real-time pacing, sweeps, the compensator as a
learned part (key, store, training), excitation runs, the identified model as a learned part and
the equal tuning of every controller."""

__all__ = ["assemble", "compensators", "episode", "excite", "identified", "loop", "metrics",
           "pacing", "scenario", "setup", "sweep", "tuning"]
