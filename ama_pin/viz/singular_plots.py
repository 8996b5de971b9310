"""The paper's Figures 5 and 8: branch regions in the (θ2, θ3) plane and their workspaces.

matplotlib with the Agg backend (no display needed); every figure is written to a file.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ama_pin.model.kinematics import BRANCHES, Geometry, wrist_position_closed_form
from ama_pin.planning.singular import (
    beta_zero_theta3,
    branch_region_samples,
    gamma_zero_theta3,
    region_map,
)

BRANCH_COLOURS = {"LU": "#4e79a7", "LD": "#f28e2b", "RU": "#59a14f", "RD": "#e15759"}
_CIRCLED = "①②③④⑤⑥⑦⑧⑨"


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _broken(x: np.ndarray, y: np.ndarray, jump: float = np.pi) -> tuple[np.ndarray, np.ndarray]:
    """Insert NaN where a wrapped curve jumps, so it is not drawn across the square."""
    cut = np.flatnonzero(np.abs(np.diff(y)) > jump) + 1
    return np.insert(x, cut, np.nan), np.insert(y, cut, np.nan)


def plot_regions(geom: Geometry, path: str | Path, n: int = 721) -> Path:
    """Figure 5: regions ①…⑨ coloured by branch, the β = 0 lines and γ = 0 curves on top."""
    from matplotlib.colors import ListedColormap

    plt = _pyplot()
    rmap = region_map(geom, n)
    label_of = {r.number: r.label for r in rmap.regions}
    idx = np.vectorize(lambda k: BRANCHES.index(label_of[k]))(rmap.region)
    fig, ax = plt.subplots(figsize=(6.4, 5.6), dpi=120)
    t = rmap.theta_rad
    ax.pcolormesh(t, t, idx, cmap=ListedColormap([BRANCH_COLOURS[b] for b in BRANCHES]),
                  vmin=-0.5, vmax=3.5, shading="auto", alpha=0.55, rasterized=True)
    for th3 in beta_zero_theta3(geom):
        ax.axhline(th3, color="k", lw=1.8)
    t2 = np.linspace(-np.pi, np.pi, 4001)
    curves = gamma_zero_theta3(geom, t2)
    for j in range(2):
        ax.plot(*_broken(t2, curves[:, j]), color="k", lw=1.8, ls="--")
    for r in rmap.regions:
        ax.text(*r.centroid_rad, f"{_CIRCLED[r.number - 1]}\n{r.label}", ha="center",
                va="center", fontsize=11, weight="bold")
    handles = [plt.Rectangle((0, 0), 1, 1, color=BRANCH_COLOURS[b], alpha=0.55) for b in BRANCHES]
    handles += [plt.Line2D([], [], color="k", lw=1.8), plt.Line2D([], [], color="k", ls="--")]
    ax.legend(handles, [*BRANCHES, "β = 0", "γ = 0"], loc="upper left", fontsize=8,
              bbox_to_anchor=(1.01, 1.0))
    ax.set(xlim=(-np.pi, np.pi), ylim=(-np.pi, np.pi), xlabel="θ2 [rad]", ylabel="θ3 [rad]",
           title="Singular trajectory lines and single-solution regions")
    fig.tight_layout()
    return _save(fig, path)


def plot_workspaces(geom: Geometry, path: str | Path, n_per_branch: int = 4000,
                    seed: int = 0) -> Path:
    """Figure 8: each branch's joint region (θ1 ∈ (−π, π)) mapped through FK onto the workspace."""

    plt = _pyplot()
    rng = np.random.default_rng(seed)
    fig = plt.figure(figsize=(9.0, 8.0), dpi=110)
    order = ("LD", "LU", "RU", "RD")  # the paper's panel order (a)–(d)
    for k, b in enumerate(order):
        q = branch_region_samples(geom, b, n_per_branch, rng)
        p = wrist_position_closed_form(geom, q)
        ax = fig.add_subplot(2, 2, k + 1, projection="3d")
        ax.scatter(p[:, 0], p[:, 1], p[:, 2], s=0.6, color=BRANCH_COLOURS[b], alpha=0.5)
        ax.set(title=f"({'abcd'[k]}) {b}", xlabel="x [m]", ylabel="y [m]", zlabel="z [m]")
        r = geom.reach_max_m
        ax.set(xlim=(-r, r), ylim=(-r, r), zlim=(-r, r))
    fig.suptitle("Joint regions of the four branches mapped onto the same workspace")
    fig.tight_layout()
    return _save(fig, path)


def plot_training(histories: dict[str, dict[str, list[float]]], path: str | Path) -> Path:
    """Figure 9: train / validation RMS per iteration of each module (log scale)."""
    plt = _pyplot()
    order = [b for b in ("LD", "LU", "RD", "RU") if b in histories]
    fig, axes = plt.subplots(2, 2, figsize=(9.0, 6.5), dpi=110, squeeze=False)
    for k, b in enumerate(order):
        ax = axes.flat[k]
        h = histories[b]
        for key, style in (("train", "-"), ("val", "--"), ("xyz_val", ":")):
            if h.get(key):
                ax.semilogy(np.arange(len(h[key])), h[key], style, label=key.replace("_", " "))
        if "best" in h:
            ax.axvline(h["best"], color="0.5", lw=0.8)
        ax.set(title=f"({'abcd'[k]}) RBF module {b}", xlabel="iteration", ylabel="RMS [rad]")
        ax.legend(fontsize=8)
    fig.tight_layout()
    return _save(fig, path)


def _save(fig, path: str | Path) -> Path:
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path
