"""The plant's RK4 stages in C++: one call per control period, Pinocchio's RNEA and CRBA inside.

The extension ``ama_pin.sim._plant_rk4`` (``_plant_rk4.cpp``, built at install by ``setup.py``
when a C++ compiler is there) rebuilds the plant's floating-base model from the arrays
:func:`model_arrays` reads off the ``pinocchio.Model`` (joint kinds, parents, placements,
inertias, armature, gravity) and runs classical RK4 over a control period: per stage
RNEA with the base's acceleration and q̈ = 0, CRBA, and a Cholesky solve of the arm block, the
arithmetic of :class:`~ama_pin.sim.plant.ReferencePlant` with no Python between the stages.
Pinocchio stays the engine: the algorithms are Pinocchio's, compiled from its headers.

Where the extension is not built (no compiler at install) the Python plant runs, after a
one-line note on stderr (once per process); a model with a joint it does not know
(:data:`JOINT_KINDS`) runs the Python plant without one.
"""

from __future__ import annotations

import sys

import numpy as np

__all__ = ["JOINT_KINDS", "CompiledStages", "compiled_stages", "extension", "model_arrays"]

JOINT_KINDS = {"JointModelFreeFlyer": 0, "JointModelRX": 1, "JointModelRY": 2,
               "JointModelRZ": 3, "JointModelPX": 4, "JointModelPY": 5, "JointModelPZ": 6,
               "JointModelRevoluteUnaligned": 7}
"""The joints the compiled plant knows, numbered as ``_plant_rk4.cpp``'s ``Kind``."""

try:
    from ama_pin.sim import _plant_rk4 as _EXTENSION
    _MISSING = ""
except ImportError as _exc:         # not built: the Python plant runs
    _EXTENSION, _MISSING = None, str(_exc)

_noted = False


def extension():
    """The compiled module, or None when it is not built (then a one-line note, once)."""
    global _noted
    if _EXTENSION is None and not _noted:
        _noted = True
        print(f"ama: the compiled plant is not built ({_MISSING}); the Python plant runs "
              "(slower; reinstall with a C++ compiler: pip install .)", file=sys.stderr,
              flush=True)
    return _EXTENSION


def model_arrays(model) -> dict | None:
    """The arrays ``_plant_rk4.ArmStages`` rebuilds ``model`` (a ``pinocchio.Model``) from, or
    None when a joint is not in :data:`JOINT_KINDS`. Inertias are each joint's (the bodies
    appended to it, combined), about its centre of mass."""
    joints = range(1, model.njoints)
    kinds = [JOINT_KINDS.get(model.joints[i].shortname()) for i in joints]
    if None in kinds:
        return None
    axes = np.zeros((len(kinds), 3))
    for row, i in enumerate(joints):
        if kinds[row] == JOINT_KINDS["JointModelRevoluteUnaligned"]:
            axes[row] = model.joints[i].extract().axis
    return {"kinds": np.array(kinds, float),
            "parents": np.array([model.parents[i] for i in joints], float),
            "axes": axes,
            "placements": np.array([model.jointPlacements[i].homogeneous for i in joints]),
            "masses": np.array([model.inertias[i].mass for i in joints]),
            "levers": np.array([model.inertias[i].lever for i in joints]),
            "inertias": np.array([model.inertias[i].inertia for i in joints]),
            "armature": np.array(model.armature, float),
            "gravity": np.array(model.gravity.linear, float)}


class CompiledStages:
    """The RK4 of one control period of a plant, in C++.

    Args:
        module: the compiled module (:func:`extension`).
        arrays: the model's arrays (:func:`model_arrays`).
        n_arm: the arm's joints: the last ``n_arm`` coordinates of the model.
    """

    def __init__(self, module, arrays: dict, n_arm: int):
        self._stages = module.ArmStages(**arrays, n_arm=n_arm)
        self.advance = self._stages.advance
        """``advance(q, dq, tau, base_q, base_v, base_a, wind, h, n_steps, b, c, eps)``: n_steps
        RK4 steps of h [s] from (q [rad], q̇ [rad/s]), updated in place; stage j at t0 + j h / 2
        has the base's pose, twist, acceleration and the wind torque of row j; the joint torque
        ``tau`` [N·m] is held; friction b q̇ + c tanh(q̇ / ε) [N·m]."""

    def dynamics(self, q, v, a) -> tuple[np.ndarray, np.ndarray]:
        """RNEA(q, v, a) (nv,) [N·m, N] and the symmetric CRBA(q) (nv, nv) of the rebuilt model."""
        return self._stages.dynamics(np.asarray(q, float), np.asarray(v, float),
                                     np.asarray(a, float))


def compiled_stages(model, n_arm: int) -> CompiledStages | None:
    """The compiled RK4 for ``model`` (a ``pinocchio.Model`` whose last ``n_arm`` coordinates are
    the arm's), or None: the extension is not built (noted once) or a joint is unknown."""
    module = extension()
    if module is None:
        return None
    arrays = model_arrays(model)
    return None if arrays is None else CompiledStages(module, arrays, n_arm)
