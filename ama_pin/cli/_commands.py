"""The subcommands of ``ama``: name → (module of this package, one-line help).

The table lets ``ama`` import only the module of the command it runs (``ama --help`` imports
none): a new command is a new module plus one line here. Each module's ``register`` takes its
help from this table, and a test checks that every module is listed.
"""

from __future__ import annotations

COMMANDS: dict[str, tuple[str, str]] = {
    "bench": ("bench", "measure IK, control-step and CAN-loop timings and accuracies"),
    "cache": ("cache", "the user cache of learned parts (IK networks, compensators): list, path, "
              "clear"),
    "can": ("can", "CAN bus tools for the joint motors (scan, registers, ids, watchdog, clear)"),
    "compare-plants": ("compare_plants", "the Pinocchio and the MuJoCo plant under one open-loop "
                       "torque profile: how far apart they get"),
    "dynamics": ("dynamics", "mass matrix, nonlinear effects and gravity at a state"),
    "excite": ("excite", "run an identification excitation in closed loop and log it"),
    "fk": ("fk", "forward kinematics of the wrist centre"),
    "ik": ("ik", "inverse kinematics of the wrist centre (multi-module RBF, refined, closed "
           "form)"),
    "identify": ("identify", "identify inertial parameters, payload and friction from logs "
                 "→ an arm description"),
    "info": ("info", "the arm: DH table, masses, limits, worst-case gravity torques"),
    "log": ("log", "summarise a run's MCAP log (ama log show out/run.mcap)"),
    "run": ("run", "run a scenario in closed loop (default: the standard scenario, MPC + RBF)"),
    "singular": ("singular", "singular trajectory lines and branch regions (paper Figs 5 and 8)"),
    "train-comp": ("train_comp", "pre-train the RBF compensator of an arm and scenario "
                   "(episodes with seeds ≠ 0, 1, 2; into the user cache)"),
    "train-ik": ("train_ik", "train the multi-module RBF IK of an arm (into the user cache)"),
    "tune": ("tune", "tune a controller's own settings (the same search, budget and objective "
             "for every controller; into the user cache)"),
    "urdf": ("urdf", "write the URDF of the arm description"),
}


def command_help(name: str) -> str:
    """The one-line help of command ``name``."""
    return COMMANDS[name][1]
