"""Bézier paths of any order (paper Eq. 9, Bernstein form) and the time law that drives them.

    P(s) = Σ_{i=0}^{k} C(k, i) (1 − s)^{k−i} s^i P_i,        s ∈ [0, 1]

The derivative of a Bézier curve of order k is a Bézier curve of order k − 1 on the forward
differences k (P_{i+1} − P_i), so every derivative is exact (no finite differences).

The time law s(t) over a duration T is a smoothstep polynomial: the quintic
s = 10τ³ − 15τ⁴ + 6τ⁵ (τ = t/T) has ṡ = s̈ = 0 at both ends, the septic
s = 35τ⁴ − 84τ⁵ + 70τ⁶ − 20τ⁷ also has zero jerk there. The paper's principles (no joint impact,
smooth velocity and acceleration) need the first; the second is offered.
"""

from __future__ import annotations

from dataclasses import dataclass
from math import comb

import numpy as np

from ama_pin.core.errors import ConfigError

_SMOOTHSTEP = {  # coefficients of s(τ) in increasing powers of τ
    "quintic": np.array([0.0, 0.0, 0.0, 10.0, -15.0, 6.0]),
    "septic": np.array([0.0, 0.0, 0.0, 0.0, 35.0, -84.0, 70.0, -20.0]),
}


def validate_control_points(control_points_m, field: str = "control_points_m") -> np.ndarray:
    """Control points as a float (k + 1, 3) array, k ≥ 1, all finite; else :class:`ConfigError`."""
    try:
        pts = np.array(control_points_m, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(field, "expected a list of 3-D points [m]", "argument") from None
    if pts.ndim != 2 or pts.shape[1] != 3 or pts.shape[0] < 2:
        raise ConfigError(field, f"expected at least two 3-D points, got shape {pts.shape}",
                          "argument")
    bad = np.flatnonzero(~np.all(np.isfinite(pts), axis=1))
    if bad.size:
        raise ConfigError(f"{field}[{bad[0]}]", f"not finite: {pts[bad[0]].tolist()}", "argument")
    return pts


class BezierCurve:
    """A Bézier curve of order k = len(control_points) − 1 in Cartesian space.

    Args:
        control_points_m: (k + 1, 3) control points P_0 … P_k [m], finite, k ≥ 1.
    """

    def __init__(self, control_points_m):
        self.control_points_m = validate_control_points(control_points_m)
        self.control_points_m.setflags(write=False)
        # forward-difference control points of each derivative order (up to k)
        self._diff = [self.control_points_m]
        for _ in range(self.order):
            prev = self._diff[-1]
            self._diff.append((prev.shape[0] - 1) * np.diff(prev, axis=0))

    @property
    def order(self) -> int:
        """The order k of the curve."""
        return self.control_points_m.shape[0] - 1

    @staticmethod
    def bernstein(k: int, s: np.ndarray) -> np.ndarray:
        """Bernstein basis B_{i,k}(s) (N, k + 1) for parameters s (N,)."""
        s = np.asarray(s, dtype=float)[:, None]
        i = np.arange(k + 1)[None, :]
        coeff = np.array([comb(k, j) for j in range(k + 1)], dtype=float)[None, :]
        return coeff * (1.0 - s) ** (k - i) * s**i

    def derivative(self, s, order: int = 1) -> np.ndarray:
        """d^order P / ds^order at s (scalar → (3,), array (N,) → (N, 3)) [m]."""
        if order < 0:
            raise ConfigError("order", f"expected a derivative order ≥ 0, got {order}", "argument")
        s_arr = np.atleast_1d(np.asarray(s, dtype=float))
        if order > self.order:
            out = np.zeros((s_arr.size, 3))
        else:
            pts = self._diff[order]
            out = self.bernstein(pts.shape[0] - 1, s_arr) @ pts
        return out[0] if np.ndim(s) == 0 else out

    def position(self, s) -> np.ndarray:
        """P(s) [m] (scalar → (3,), array (N,) → (N, 3))."""
        return self.derivative(s, 0)

    def de_casteljau(self, s: float) -> np.ndarray:
        """P(s) by de Casteljau's algorithm (a second, independent evaluation) [m]."""
        pts = np.array(self.control_points_m)
        while pts.shape[0] > 1:
            pts = (1.0 - s) * pts[:-1] + s * pts[1:]
        return pts[0]


@dataclass(frozen=True)
class TimeLaw:
    """s(t) over [0, T]: a smoothstep polynomial with ṡ = s̈ = 0 at t = 0 and t = T.

    Attributes:
        duration_s: T [s], > 0.
        kind: "quintic" (zero velocity and acceleration at the ends) or "septic" (also zero jerk).
    """

    duration_s: float
    kind: str = "quintic"

    def __post_init__(self):
        if not (np.isfinite(self.duration_s) and self.duration_s > 0):
            raise ConfigError("duration_s", f"expected a finite duration > 0 s, got "
                              f"{self.duration_s}", "argument")
        if self.kind not in _SMOOTHSTEP:
            raise ConfigError("time_law", f"expected one of {sorted(_SMOOTHSTEP)}, got "
                              f"{self.kind!r}", "argument")

    def evaluate(self, t_s) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(s, ṡ [1/s], s̈ [1/s²]) at times t_s (clipped to [0, T])."""
        T = self.duration_s
        tau = np.clip(np.asarray(t_s, dtype=float) / T, 0.0, 1.0)
        c = _SMOOTHSTEP[self.kind]
        p = np.polynomial.Polynomial(c)
        dp, ddp = p.deriv(1), p.deriv(2)
        return p(tau), dp(tau) / T, ddp(tau) / T**2


@dataclass(frozen=True)
class CartesianSamples:
    """A timed Cartesian path sampled at a fixed step.

    Attributes:
        t_s: (N,) sample times [s]; p_m, v_m_s, a_m_s2: (N, 3) position, velocity, acceleration.
    """

    t_s: np.ndarray
    p_m: np.ndarray
    v_m_s: np.ndarray
    a_m_s2: np.ndarray


def sample_path(curve: BezierCurve, law: TimeLaw, dt_s: float) -> CartesianSamples:
    """Sample P(s(t)) and its exact time derivatives at t = 0, dt, …, T.

    ṗ = P'(s) ṡ and p̈ = P''(s) ṡ² + P'(s) s̈ (chain rule). T must be a multiple of dt (to 1e-9).
    """
    if not (np.isfinite(dt_s) and dt_s > 0):
        raise ConfigError("dt_s", f"expected a finite step > 0 s, got {dt_s}", "argument")
    n_steps = law.duration_s / dt_s
    if abs(n_steps - round(n_steps)) > 1e-9 * max(1.0, n_steps) or round(n_steps) < 2:
        raise ConfigError("dt_s", f"duration {law.duration_s} s is not a multiple (≥ 2) of the "
                          f"step {dt_s} s", "argument")
    t = np.arange(round(n_steps) + 1) * dt_s
    s, ds, dds = law.evaluate(t)
    d1, d2 = curve.derivative(s, 1), curve.derivative(s, 2)
    return CartesianSamples(t, curve.position(s), d1 * ds[:, None],
                            d2 * (ds**2)[:, None] + d1 * dds[:, None])
