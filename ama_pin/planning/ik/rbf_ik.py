"""The multi-module RBF inverse kinematics: one network per branch (paper §3.2.3).

Each module maps a wrist-centre target to wrapped joint offsets around its branch centre
(``ama_pin.planning.ik.features``). The trained set ships as ``ama_pin/data/ik_weights.npz``
with the hash of the kinematic part of the arm description it was trained for; a mismatch raises
:class:`~ama_pin.core.errors.WeightsMismatch` telling the user to run ``ama train-ik``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ama_pin.core.cache import META_MEMBER
from ama_pin.core.errors import ConfigError, WeightsMismatch
from ama_pin.core.io import save_npz_atomic
from ama_pin.core.resources import shipped_weights_path
from ama_pin.core.rbf import RBFNetwork
from ama_pin.model.kinematics import BRANCHES
from ama_pin.model.robot import load_arm
from ama_pin.planning.ik.features import features, from_offsets

WEIGHTS_PATH = shipped_weights_path("ik_weights.npz")


@dataclass
class RBFIK:
    """Four RBF modules (or fewer) with their output centres.

    Attributes:
        modules: {branch: RBFNetwork}.
        centres_rad: {branch: (3,) output centre}.
        input_kind: "rhoz" or "xyz".
        meta: provenance (hashes, training record), JSON-able.
    """

    modules: dict[str, RBFNetwork]
    centres_rad: dict[str, np.ndarray]
    input_kind: str
    meta: dict = field(default_factory=dict)

    def predict(self, p_m: np.ndarray, branch: str) -> np.ndarray:
        """Raw network IK (N, 3) [rad] of targets (N, 3) [m] on ``branch``."""
        if branch not in self.modules:
            raise ConfigError("branch", f"no RBF module for {branch!r}; have {sorted(self.modules)}",
                              "argument")
        p = np.atleast_2d(np.asarray(p_m, dtype=float))
        y = self.modules[branch].predict(features(p, self.input_kind))
        return from_offsets(np.atleast_2d(y), p, self.centres_rad[branch], self.input_kind)

    def save(self, path: str | Path) -> Path:
        """Write an ``.npz`` (atomically) with the modules, centres and meta."""
        arrays = {"input_kind": np.array(self.input_kind),
                  META_MEMBER: np.array(json.dumps(self.meta))}
        for b, net in self.modules.items():
            arrays.update(net.to_arrays(f"{b}_"))
            arrays[f"{b}_output_centre"] = self.centres_rad[b]
        return save_npz_atomic(path, arrays)

    @classmethod
    def load(cls, path: str | Path, expected_kinematics_sha256: str | None = None) -> "RBFIK":
        """Read weights; a different kinematics hash raises :class:`WeightsMismatch`."""
        path = Path(path)
        if not path.exists():
            raise WeightsMismatch("ik_weights", f"{path} does not exist: run `ama train-ik`", str(path))
        with np.load(path, allow_pickle=False) as z:
            if META_MEMBER not in z.files:
                raise WeightsMismatch("ik_weights", f"{path} has no {META_MEMBER!r}: not in the "
                                      "format of the learned parts (written before it?); "
                                      "remove it (`ama cache clear ik`) and run again", str(path))
            meta = json.loads(str(z[META_MEMBER]))
            kind = str(z["input_kind"])
            branches = [b for b in BRANCHES if f"{b}_centres" in z.files]
            modules = {b: RBFNetwork.from_arrays(z, f"{b}_") for b in branches}
            centres = {b: np.array(z[f"{b}_output_centre"]) for b in branches}
        found = meta.get("kinematics_sha256")
        if expected_kinematics_sha256 is not None and found != expected_kinematics_sha256:
            raise WeightsMismatch("ik_weights", f"{path.name} was trained for arm kinematics "
                                  f"{str(found)[:12]}…, the current arm description has "
                                  f"{expected_kinematics_sha256[:12]}…: run `ama train-ik`", str(path))
        return cls(modules, centres, kind, meta)


def load_rbf_ik(arm=None, path: str | Path | None = None) -> RBFIK:
    """The shipped (or given) RBF IK, checked against ``arm``'s description (default arm)."""
    arm = arm if arm is not None else load_arm()
    return _load_cached(str(path or WEIGHTS_PATH), arm.description.kinematics_sha256)


_CACHE: dict[tuple[str, str, float], RBFIK] = {}


def _load_cached(path: str, sha: str) -> RBFIK:
    p = Path(path)
    key = (path, sha, p.stat().st_mtime if p.exists() else 0.0)
    if key not in _CACHE:
        _CACHE[key] = RBFIK.load(p, sha)
    return _CACHE[key]
