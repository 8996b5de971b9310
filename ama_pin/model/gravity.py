"""Worst-case static gravity torque per joint over the joint space (sizing check of the motors).

The holding torque of joint i is G_i(q); its worst case is max_q |G_i(q)|. For the AMA, joint 1
turns about the base z axis, which is parallel to gravity, so G does not depend on q1 and the search
runs over (q2, q3) only (checked from the model, not assumed: otherwise q1 is searched as well).
A grid search (step 5°) is refined by Nelder–Mead from the best grid point of each joint.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

if TYPE_CHECKING:
    from ama_pin.model.robot import Arm


@dataclass(frozen=True)
class WorstCaseGravity:
    """Worst-case gravity torques of the actuated joints.

    Attributes:
        torque_nm: max over q of |G_i(q)|, per joint (n,) [N·m].
        q_rad: row i is a configuration where |G_i| peaks (n, n) [rad].
        payload_kg: point mass at the wrist centre [kg].
        mass_scale: factor on every link mass and inertia.
        torque_limit_nm: the joints' torque limits (n,) [N·m].
    """

    torque_nm: np.ndarray
    q_rad: np.ndarray
    payload_kg: float
    mass_scale: float
    torque_limit_nm: np.ndarray

    @property
    def margin_nm(self) -> np.ndarray:
        """Torque limit minus worst-case gravity torque, per joint [N·m]."""
        return self.torque_limit_nm - self.torque_nm

    def as_dict(self) -> dict:
        """JSON-able summary."""
        return {"payload_kg": self.payload_kg, "mass_scale": self.mass_scale,
                "torque_nm": self.torque_nm.tolist(), "q_rad": self.q_rad.tolist(),
                "margin_nm": self.margin_nm.tolist()}


def _gravity_depends_on_q1(model: pin.Model) -> bool:
    axis = model.joints[1].extract().shortname() if model.njoints > 1 else ""
    z1 = model.jointPlacements[1].rotation[:, 2]
    g = model.gravity.linear
    vertical = np.linalg.norm(np.cross(z1, g)) <= 1e-12 * max(np.linalg.norm(g), 1.0)
    # only a revolute joint about its z axis, whose axis is parallel to gravity, leaves G unchanged
    return not (vertical and axis.endswith("RZ"))


def worst_case_gravity_torque(arm: "Arm", payload_kg: float = 0.0, mass_scale: float = 1.0,
                              grid_step_deg: float = 5.0) -> WorstCaseGravity:
    """max_q |G_i(q)| per actuated joint, for a payload at the wrist and scaled link masses.

    Args:
        arm: the arm (its 3-DOF model is not changed).
        payload_kg: point mass at the wrist centre [kg].
        mass_scale: factor on link masses and inertias (e.g. 1.15 for +15 %).
        grid_step_deg: grid spacing of the global search [deg].

    Returns:
        The worst-case torques and where they occur.
    """
    from scipy.optimize import minimize

    model = arm.with_payload(payload_kg, mass_scale) if (payload_kg or mass_scale != 1.0) \
        else arm.model
    data = model.createData()
    n = model.nv

    def gravity(q: np.ndarray) -> np.ndarray:
        return pin.computeGeneralizedGravity(model, data, q)

    axis = np.radians(np.arange(-180.0, 180.0, grid_step_deg))
    grids = [axis if (i > 0 or _gravity_depends_on_q1(model)) else np.zeros(1) for i in range(n)]
    points = np.stack(np.meshgrid(*grids, indexing="ij"), axis=-1).reshape(-1, n)
    values = np.array([np.abs(gravity(q)) for q in points])
    torque, where = np.zeros(n), np.zeros((n, n))
    for i in range(n):
        start = points[int(np.argmax(values[:, i]))]
        free = np.array([len(g) > 1 for g in grids])

        def cost(x: np.ndarray, i: int = i, start: np.ndarray = start) -> float:
            q = start.copy()
            q[free] = x
            return -abs(float(gravity(q)[i]))

        best = minimize(cost, start[free], method="Nelder-Mead",
                        options={"xatol": 1e-9, "fatol": 1e-12, "maxiter": 2000})
        q = start.copy()
        q[free] = best.x if best.fun <= cost(start[free]) else start[free]
        torque[i], where[i] = abs(float(gravity(q)[i])), np.mod(q + np.pi, 2 * np.pi) - np.pi
    return WorstCaseGravity(torque, where, float(payload_kg), float(mass_scale),
                            arm.torque_limit_nm.copy())


#: The sizing cases documented in docs/model.md: (payload [kg], mass scale).
SIZING_CASES = ((0.0, 1.0), (0.3, 1.0), (0.3, 1.15))
