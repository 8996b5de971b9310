"""Singular trajectory lines in the (θ2, θ3) plane, the nine regions they cut, the four branches.

Closed forms (docs/model.md, docs/upper-layer.md; det J = a2·β·γ):

- β = d4 c3 + a3 s3 = 0: two horizontal lines θ3 = atan2(d4, −a3) (1.6178 rad, elbow folded)
  and θ3 = atan2(d4, −a3) − π (−1.5238 rad, elbow stretched).
- γ = a2 c2 + a3 c23 − d4 s23 = 0: with R = √(a3² + d4²), φ = atan2(a3, d4),
  κ = arcsin(a2 cos θ2 / R): θ3 = κ + φ − θ2 and θ3 = π − κ + φ − θ2 (mod 2π). For a fixed θ3 the
  same curves cut the row at θ2 = ψ ± π/2, γ = M cos(θ2 − ψ), M e^{iψ} = (a2 + a3 c3 − d4 s3) − iβ.

The regions are the connected pieces of constant (sign β, sign γ) inside [−π, π]², numbered
①…⑨ row by row from the top-left (rows = the three θ3 bands cut by β = 0, top = largest θ3;
columns by increasing θ2), as in the paper's Figure 5. Pieces with the same signs join into one
closed region by 2π shifts (paper Table 3). Besides the nine, the square's edges cut two slivers
(≈ 0.05 rad wide) off the regions next to the folded-elbow line, where a2 ≈ R makes the γ = 0
curves run almost along β = 0; they are attached to the region they join across the edge.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
import pinocchio as pin

from ama_pin.model.kinematics import Geometry, beta, branch_of, gamma

TABLE3_LABELS = {1: "LD", 3: "LD", 7: "LD", 9: "LD", 2: "RU", 8: "RU", 4: "LU", 6: "LU", 5: "RD"}
"""The paper's Table 3: region number → inverse-solution type (independent of ``branch_of``)."""

TABLE3_SHIFTS = {1: (1, 0), 3: (0, 0), 7: (1, 1), 9: (0, 1), 2: (0, 0), 8: (0, 1), 4: (1, 0),
                 6: (0, 0), 5: (0, 0)}
"""The paper's Table 3: region → (θ2 + 2π?, θ3 + 2π?) that merges it into its branch."""


def beta_zero_theta3(geom: Geometry) -> tuple[float, float]:
    """(stretched, folded) θ3 [rad] of the two β = 0 lines: atan2(d4, −a3) − π and atan2(d4, −a3)."""
    folded = float(np.arctan2(geom.d4, -geom.a3))
    return folded - np.pi, folded


def gamma_zero_theta3(geom: Geometry, theta2_rad: np.ndarray) -> np.ndarray:
    """The two θ3 (N, 2) [rad], wrapped to [−π, π), where γ = 0 for each θ2 (N,)."""
    t2 = np.asarray(theta2_rad, dtype=float)
    r = np.hypot(geom.a3, geom.d4)
    phi = np.arctan2(geom.a3, geom.d4)
    kappa = np.arcsin(geom.a2 * np.cos(t2) / r)
    both = np.stack([kappa + phi - t2, np.pi - kappa + phi - t2], axis=-1)
    return (both + np.pi) % (2 * np.pi) - np.pi


def gamma_zero_theta2(geom: Geometry, theta3_rad: np.ndarray) -> np.ndarray:
    """The two θ2 (N, 2) [rad], wrapped and sorted, where γ = 0 for each θ3 (N,)."""
    t3 = np.asarray(theta3_rad, dtype=float)
    a = geom.a2 + geom.a3 * np.cos(t3) - geom.d4 * np.sin(t3)
    b = -(geom.d4 * np.cos(t3) + geom.a3 * np.sin(t3))
    psi = np.arctan2(b, a)
    both = np.stack([psi - np.pi / 2, psi + np.pi / 2], axis=-1)
    return np.sort((both + np.pi) % (2 * np.pi) - np.pi, axis=-1)


@dataclass(frozen=True)
class Region:
    """One of the nine regions of Figure 5.

    Attributes:
        number: 1…9, row by row from the top-left.
        sign_beta, sign_gamma: the signs of β and γ inside.
        label: ``branch_of`` of its points; ``table3_label``: the paper's Table 3 entry.
        shift: (Δθ2, Δθ3) [rad] ∈ {0, 2π}² that merges it into its branch's closed region.
        centroid_rad: (θ2, θ3) centroid of the piece in [−π, π]².
        area_fraction: its share of the square.
    """

    number: int
    sign_beta: int
    sign_gamma: int
    label: str
    table3_label: str
    shift: tuple[float, float]
    centroid_rad: tuple[float, float]
    area_fraction: float


@dataclass(frozen=True)
class RegionMap:
    """The nine regions on a grid over [−π, π]² (rows θ3, columns θ2).

    Attributes:
        theta_rad: (n,) grid coordinates used for both axes.
        region: (n, n) region number 1…9 of each cell (slivers: their region across the edge).
        regions: the nine :class:`Region` records.
        n_pieces: connected constant-sign pieces inside the square before attaching slivers.
        n_merged: closed regions after 2π shifts (on the torus): 4 if Table 3 holds.
    """

    theta_rad: np.ndarray
    region: np.ndarray
    regions: tuple[Region, ...]
    n_pieces: int
    n_merged: int
    meta: dict = field(default_factory=dict)

    def region_of(self, q_rad: np.ndarray) -> np.ndarray:
        """Region number (N,) of configurations q (N, 3) (θ2, θ3 wrapped), by the nearest cell."""
        q = np.atleast_2d(q_rad)
        n = len(self.theta_rad)
        step = self.theta_rad[1] - self.theta_rad[0]
        wrap = lambda x: (x + np.pi) % (2 * np.pi) - np.pi  # noqa: E731
        i3 = np.clip(np.rint((wrap(q[:, 2]) + np.pi) / step).astype(int), 0, n - 1)
        i2 = np.clip(np.rint((wrap(q[:, 1]) + np.pi) / step).astype(int), 0, n - 1)
        return self.region[i3, i2]


def _sign_code(geom: Geometry, t: np.ndarray) -> np.ndarray:
    t2, t3 = np.meshgrid(t, t)
    q = np.stack([np.zeros_like(t2), t2, t3], axis=-1)
    return (beta(geom, q) > 0).astype(int) * 2 + (gamma(geom, q) > 0).astype(int)


def _components(code: np.ndarray) -> tuple[np.ndarray, int]:
    comp = np.zeros(code.shape, dtype=int)
    count = 0
    from scipy import ndimage  # the singular-line map only: kept off the run path's imports

    for k in range(4):
        lab, n = ndimage.label(code == k)
        comp[lab > 0] = lab[lab > 0] + count
        count += n
    return comp, count


def _torus_classes(comp: np.ndarray, count: int) -> np.ndarray:
    """Union of pieces that touch across the square's edges (the same signs on both sides)."""
    parent = np.arange(count + 1)

    def find(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for a, b in ((comp[:, 0], comp[:, -1]), (comp[0, :], comp[-1, :])):
        for i, j in zip(a, b):
            parent[find(i)] = find(j)
    return np.array([find(i) for i in range(count + 1)])


@lru_cache(maxsize=4)
def region_map(geom: Geometry, n: int = 721) -> RegionMap:
    """Label the regions of the (θ2, θ3) square on an n×n grid (endpoints ±π included)."""
    t = np.linspace(-np.pi, np.pi, n)
    code = _sign_code(geom, t)
    comp, count = _components(code)
    sizes = np.bincount(comp.ravel(), minlength=count + 1)
    classes = _torus_classes(comp, count)
    n_merged = len({classes[i] for i in range(1, count + 1)})
    big = [i for i in np.argsort(-sizes) if i > 0][:9]
    t2g, t3g = np.meshgrid(t, t)
    cent = {i: (float(t2g[comp == i].mean()), float(t3g[comp == i].mean())) for i in big}
    b_lo, b_hi = beta_zero_theta3(geom)
    row = {i: 0 if cent[i][1] > b_hi else (1 if cent[i][1] > b_lo else 2) for i in big}
    ordered = sorted(big, key=lambda i: (row[i], cent[i][0]))
    number = {piece: k + 1 for k, piece in enumerate(ordered)}
    # slivers: the big piece of their torus class that touches them across an edge
    for i in range(1, count + 1):
        if i not in number:
            partners = [j for j in big if classes[j] == classes[i]]
            number[i] = number[min(partners, key=lambda j: np.hypot(*np.subtract(cent[j], (
                float(t2g[comp == i].mean()), float(t3g[comp == i].mean())))))]
    lut = np.zeros(count + 1, dtype=int)
    for i, k in number.items():
        lut[i] = k
    region = lut[comp]
    col = {piece: sum(1 for j in ordered if row[j] == row[piece] and cent[j][0] < cent[piece][0])
           for piece in ordered}
    regions = []
    for piece in ordered:
        k = number[piece]
        cls = [j for j in ordered if classes[j] == classes[piece]]
        anchor = min(cls, key=lambda j: (row[j], -col[j]))  # highest row, then rightmost
        shift = (2 * np.pi if col[piece] < col[anchor] else 0.0,
                 2 * np.pi if row[piece] > row[anchor] else 0.0)
        c = code[comp == piece][0]
        q_c = np.array([0.0, *cent[piece]])
        regions.append(Region(k, 1 if c >= 2 else -1, 1 if c % 2 else -1,
                              str(branch_of(geom, _inside_point(geom, comp, piece, t))),
                              TABLE3_LABELS[k], shift, tuple(q_c[1:]),
                              float((region == k).mean())))
    return RegionMap(t, region, tuple(regions), count, n_merged)


def _inside_point(geom, comp, piece, t) -> np.ndarray:
    """A grid point of the piece far from its boundary (largest |β·γ|)."""
    i3, i2 = np.nonzero(comp == piece)
    q = np.stack([np.zeros(len(i2)), t[i2], t[i3]], axis=-1)
    k = int(np.argmax(np.abs(beta(geom, q) * gamma(geom, q))))
    return q[k]


def branch_region_samples(geom: Geometry, branch: str, n: int, rng: np.random.Generator,
                          margin_m: float = 0.0) -> np.ndarray:
    """n configurations (n, 3) [rad] uniform over one branch's joint region, θ1 ∈ (−π, π).

    Rejection sampling on the signs of (β, γ) (as defined by ``branch_of``); with
    ``margin_m`` > 0 both |β| and |γ| (lengths, [m]) must exceed it.
    """
    out, have = [], 0
    while have < n:
        q = rng.uniform(-np.pi, np.pi, (2 * n + 64, 3))
        ok = np.asarray(branch_of(geom, q)) == branch
        if margin_m > 0:
            ok &= (np.abs(beta(geom, q)) > margin_m) & (np.abs(gamma(geom, q)) > margin_m)
        out.append(q[ok])
        have += int(ok.sum())
    return np.concatenate(out)[:n]


def physical_configuration(arm, q_rad: np.ndarray) -> tuple[str, str]:
    """("left"/"right", "up"/"down") of configuration q read from the Pinocchio model.

    Shoulder side: viewed from above (along −z0), the upper arm's offset d3 lies left or right of
    the line from the z0 axis to the wrist centre. Elbow: the elbow (origin of frame 3) lies above
    or below the shoulder–wrist line (larger z0 than the line at the elbow). z0 is "up": the
    model's gravity is −z0.
    """
    model, data = arm.model, arm.model.createData()
    pin.forwardKinematics(model, data, np.asarray(q_rad, dtype=float))
    pin.updateFramePlacements(model, data)
    shoulder = data.oMi[model.getJointId("joint2")].translation
    elbow = data.oMi[model.getJointId("joint3")].translation
    wrist = data.oMf[arm.wrist_frame_id].translation
    # the shoulder offset d3 runs along z2 (horizontal); the arm plane is spanned by x1 and z0
    offset = data.oMi[model.getJointId("joint2")].rotation[:, 2] * arm.geometry.d3
    w_xy = wrist[:2] - shoulder[:2]
    side = "left" if (w_xy[0] * offset[1] - w_xy[1] * offset[0]) > 0 else "right"
    x1 = data.oMi[model.getJointId("joint1")].rotation[:, 0]

    def plane(p):  # (horizontal along x1, height) in the arm plane
        return np.array([(p - shoulder) @ x1, p[2] - shoulder[2]])

    e, w = plane(elbow), plane(wrist)
    if abs(w[0]) < 1e-12:
        return side, "undefined"
    elbow_word = "up" if e[1] > w[1] * e[0] / w[0] else "down"
    return side, elbow_word
