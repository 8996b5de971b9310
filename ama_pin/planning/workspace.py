"""The reachable workspace of the wrist centre and the distance to its singular surfaces.

On one branch the singular surfaces in the workspace are the two β = 0 spheres
(|p| = ``reach_min_m`` folded elbow, ``reach_max_m`` stretched arm) and the γ = 0 cylinder
ρ = √(px² + py²) = d3 around z0. They are also the workspace boundary.
"""

from __future__ import annotations

import numpy as np

from ama_pin.model.kinematics import Geometry


def singular_clearance_m(geom: Geometry, p_m: np.ndarray) -> np.ndarray:
    """Signed distance (N,) [m] of targets (N, 3) to the nearest singular surface (< 0: outside)."""
    p = np.atleast_2d(np.asarray(p_m, dtype=float))
    norm = np.linalg.norm(p, axis=1)
    rho = np.hypot(p[:, 0], p[:, 1])
    return np.minimum.reduce([norm - geom.reach_min_m, geom.reach_max_m - norm, rho - geom.d3])


def sample_workspace(geom: Geometry, n: int, rng: np.random.Generator,
                     clearance_m: float = 0.0) -> np.ndarray:
    """n targets (n, 3) [m] uniform in the workspace volume with a clearance to singular surfaces."""
    out, have = [], 0
    r = geom.reach_max_m
    while have < n:
        p = rng.uniform(-r, r, (2 * n + 64, 3))
        ok = singular_clearance_m(geom, p) >= clearance_m
        out.append(p[ok])
        have += int(ok.sum())
    return np.concatenate(out)[:n]
