"""Inputs and outputs of the RBF IK modules: workspace features and wrapped joint offsets.

Two input kinds:

- ``"rhoz"``: (ρ, z), ρ = √(px² + py²). The arm is symmetric about z0: subtracting the azimuth
  α = atan2(py, px) from θ1 leaves outputs that depend on (ρ, z) only.
- ``"xyz"``: the paper's (px, py, pz).

Outputs are offsets around a branch centre c (a fixed (3,) vector per module), wrapped to
[−π, π): y = wrap(θ − c) with θ1 replaced by θ1 − α for ``"rhoz"``. The centre sits opposite the
largest gap of the training angles, so no training output lies near the wrap. With ``"xyz"`` θ1
covers the whole circle on every branch (there is no gap), so it is output as (cos θ1, sin θ1)
and recovered by atan2: four outputs instead of three.
"""

from __future__ import annotations

import numpy as np

from ama_pin.core.errors import ConfigError
from ama_pin.planning.ik.analytic import wrap_angle

INPUT_KINDS = ("rhoz", "xyz")


def check_input_kind(kind: str) -> str:
    """``kind`` if it is "rhoz" or "xyz", else :class:`ConfigError`."""
    if kind not in INPUT_KINDS:
        raise ConfigError("input", f"expected one of {list(INPUT_KINDS)}, got {kind!r}", "argument")
    return kind


def features(p_m: np.ndarray, kind: str) -> np.ndarray:
    """Network inputs (N, 2 or 3) of wrist-centre targets (N, 3) [m]."""
    p = np.atleast_2d(np.asarray(p_m, dtype=float))
    if kind == "rhoz":
        return np.stack([np.hypot(p[:, 0], p[:, 1]), p[:, 2]], axis=1)
    return p


def azimuth(p_m: np.ndarray) -> np.ndarray:
    """α = atan2(py, px) (N,) [rad]."""
    p = np.atleast_2d(p_m)
    return np.arctan2(p[:, 1], p[:, 0])


def circular_centre(angles_rad: np.ndarray) -> float:
    """The angle opposite the middle of the largest gap between the given angles [rad]."""
    a = np.sort(wrap_angle(np.asarray(angles_rad, dtype=float)))
    gaps = np.diff(np.concatenate([a, [a[0] + 2 * np.pi]]))
    k = int(np.argmax(gaps))
    return float(wrap_angle(a[k] + 0.5 * gaps[k] + np.pi))


def to_offsets(q_rad: np.ndarray, p_m: np.ndarray, centre_rad: np.ndarray, kind: str) -> np.ndarray:
    """Joint angles (N, 3) → wrapped offsets (N, 3) around ``centre_rad``."""
    q = np.array(np.atleast_2d(q_rad), dtype=float)
    if kind == "rhoz":
        q[:, 0] -= azimuth(p_m)
        return wrap_angle(q - centre_rad)
    off = wrap_angle(q[:, 1:] - centre_rad[1:])
    return np.column_stack([np.cos(q[:, 0]), np.sin(q[:, 0]), off])


def from_offsets(y: np.ndarray, p_m: np.ndarray, centre_rad: np.ndarray, kind: str) -> np.ndarray:
    """Wrapped offsets (N, 3) → joint angles (N, 3) [rad], θ1 wrapped to [−π, π)."""
    y = np.array(np.atleast_2d(y), dtype=float)
    if kind == "rhoz":
        q = y + centre_rad
        q[:, 0] += azimuth(p_m)
    else:
        q = np.column_stack([np.arctan2(y[:, 1], y[:, 0]), y[:, 2:] + centre_rad[1:]])
    q[:, 0] = wrap_angle(q[:, 0])
    return q
