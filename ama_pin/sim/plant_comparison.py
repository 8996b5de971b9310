"""Sim-to-sim check: the Pinocchio plant and the MuJoCo plant under one open-loop torque profile.

Both plants start at rest at the same pose and receive the same torque, held for each control
period (zero-order hold): the holding torque of the start pose plus one sinusoid per joint,
τ_i(t) = τ_hold,i + A sin(2π f_i t) with f = (0.7, 1.1, 1.9) Hz. Friction, noise, wind are off;
the drone is either static or swaying (the caller's base motion). Whatever differs is the
engines' integration and model building: the comparison reports the largest joint and joint
velocity differences at the control instants.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ama_pin.model.robot import Arm
from ama_pin.sim.base_motion import BaseMotion, StaticBase
from ama_pin.sim.mujoco_plant import MujocoPlant
from ama_pin.sim.plant import Plant

__all__ = ["PROFILE_FREQUENCIES_HZ", "START_POSE_RAD", "PlantComparison", "compare_plants"]

START_POSE_RAD = (0.3, -0.6, 0.4)
"""The comparison's default start pose [rad] (away from the singular lines, the forearm tilted)."""

PROFILE_FREQUENCIES_HZ = (0.7, 1.1, 1.9)
"""Frequencies of the open-loop torque profile on joints 1, 2, 3 [Hz]."""


@dataclass(frozen=True)
class PlantComparison:
    """Largest differences between the two plants' trajectories.

    Attributes:
        max_joint_diff_rad: max over instants and joints of |q_pin − q_mj| [rad].
        max_joint_velocity_diff_rad_s: the same for q̇ [rad/s].
        max_wrist_diff_m: the same for the wrist centre in the world [m].
        wall_s: integration wall time of each plant, {"pinocchio": s, "mujoco": s}.
    """

    max_joint_diff_rad: float
    max_joint_velocity_diff_rad_s: float
    max_wrist_diff_m: float
    wall_s: dict

    def as_dict(self) -> dict:
        """JSON-able."""
        return {"max_joint_diff_rad": self.max_joint_diff_rad,
                "max_joint_velocity_diff_rad_s": self.max_joint_velocity_diff_rad_s,
                "max_wrist_diff_m": self.max_wrist_diff_m, "wall_s": dict(self.wall_s)}


def compare_plants(arm: Arm, q_start_rad=START_POSE_RAD, base_motion: BaseMotion | None = None, *,
                   payload_kg: float = 0.0, mass_scale: float = 1.0, duration_s: float = 1.0,
                   control_period_s: float = 0.01, step_s: float = 1e-3,
                   amplitude_nm: float = 0.5) -> PlantComparison:
    """Run both plants open loop under the profile of the module docstring and compare them.

    Args:
        arm: the arm of both plants.
        q_start_rad: start pose (3,) [rad], at rest.
        base_motion: the drone's motion (default: static hover).
        payload_kg, mass_scale: the plants' model error (the same in both).
        duration_s: length of the profile [s].
        control_period_s: how long each torque is held [s].
        step_s: both plants' integration step [s].
        amplitude_nm: A of the sinusoids [N·m].
    """
    base_motion = base_motion or StaticBase()
    plants = {"pinocchio": Plant(arm, payload_kg, mass_scale, base_motion=base_motion,
                                 step_s=step_s),
              "mujoco": MujocoPlant(arm, payload_kg, mass_scale, base_motion=base_motion,
                                    step_s=step_s)}
    q0 = np.asarray(q_start_rad, float)
    for plant in plants.values():
        plant.reset(q0)
    hold = plants["pinocchio"].holding_torque(q0)
    freqs = 2.0 * np.pi * np.asarray(PROFILE_FREQUENCIES_HZ)
    n = int(round(duration_s / control_period_s))
    wall = dict.fromkeys(plants, 0.0)
    dq_max = dv_max = dw_max = 0.0
    for k in range(n):
        tau = hold + amplitude_nm * np.sin(freqs * k * control_period_s)
        for name, plant in plants.items():
            t0 = time.perf_counter()
            plant.advance(tau, control_period_s)
            wall[name] += time.perf_counter() - t0
        (qa, va), (qb, vb) = plants["pinocchio"].state(), plants["mujoco"].state()
        dq_max = max(dq_max, float(np.max(np.abs(qa - qb))))
        dv_max = max(dv_max, float(np.max(np.abs(va - vb))))
        dw = plants["pinocchio"].wrist_position_world() - plants["mujoco"].wrist_position_world()
        dw_max = max(dw_max, float(np.max(np.abs(dw))))
    return PlantComparison(dq_max, dv_max, dw_max, wall)
