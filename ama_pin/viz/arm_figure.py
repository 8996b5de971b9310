"""A picture of the arm: its bodies placed by Pinocchio FK at a pose (matplotlib PNG for the docs)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from ama_pin.core.io import write_bytes_atomic
from ama_pin.model.kinematics import wrist_position

if TYPE_CHECKING:
    from ama_pin.model.robot import Arm

#: The pose of docs/figures/arm.png [rad].
SAMPLE_POSE_RAD = (0.5, -0.4, 0.3)


def link_poses(arm: "Arm", q_rad) -> list[np.ndarray]:
    """4×4 poses in the base frame of ``base_link``, ``link1`` … ``link6`` at (q, locked wrist)."""
    model = arm.model_full
    data = model.createData()
    q_full = np.concatenate([np.asarray(q_rad, float), arm.description.locked_joints_rad])
    pin.framesForwardKinematics(model, data, q_full)
    names = ["base_link"] + [f"link{i}" for i in range(1, arm.description.n_joints + 1)]
    return [data.oMf[model.getFrameId(n)].homogeneous.copy() for n in names]


def _segments(arm: "Arm", poses) -> list[tuple[str, np.ndarray, tuple]]:
    """(name, points (k, 3) in the base frame, colour) of every body: rods and cylinders as
    segments, spheres as single points."""
    out = []
    for body in arm.description.bodies:
        pose = poses[body.link]
        centre = np.asarray(body.com_m)
        if "length_m" in body.visual:
            half = 0.5 * body.visual["length_m"] * np.asarray(body.visual["axis"])
            local = np.stack([centre - half, centre + half])
        else:
            local = centre[None, :]
        out.append((body.name, local @ pose[:3, :3].T + pose[:3, 3], body.color[:3]))
    return out


def plot_arm(arm: "Arm", path: str | Path, q_rad=SAMPLE_POSE_RAD) -> Path:
    """Draw the arm at ``q_rad`` (3D view and side view, axes in m) and write a PNG atomically.

    Returns:
        The path written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    poses = link_poses(arm, q_rad)
    segments = _segments(arm, poses)
    wrist = wrist_position(arm, q_rad)
    chain = np.array([pose[:3, 3] for pose in poses])
    fig = plt.figure(figsize=(13, 4.6))
    ax3 = fig.add_subplot(1, 3, 1, projection="3d")
    views = [(fig.add_subplot(1, 3, 2), (0, 2), "side view (x–z), gravity −z"),
             (fig.add_subplot(1, 3, 3), (0, 1), "top view (x–y): shoulder offset d3")]
    for name, pts, color in segments:
        width = 4 if "tube" in name or "offset" in name else 9
        ax3.plot(*pts.T, "o-" if len(pts) == 1 else "-", color=color, lw=width, ms=9)
        for ax, (i, j), _ in views:
            ax.plot(pts[:, i], pts[:, j], "o-" if len(pts) == 1 else "-", color=color, lw=width, ms=9)
    ax3.plot(*chain.T, "--", color="tab:blue", lw=1, label="MDH frame origins")
    for k, pose in enumerate(poses[1:4], start=1):  # joint axes z1, z2, z3
        tip = pose[:3, 3] + 0.12 * pose[:3, 2]
        ax3.plot(*np.stack([pose[:3, 3], tip]).T, color="tab:red", lw=1.5)
        ax3.text(*tip, f"z{k}", color="tab:red")
    ax3.plot(*wrist, "x", color="tab:orange", ms=10, mew=2, label="wrist centre")
    angles = ", ".join(f"{float(v):.2f}" for v in q_rad)
    ax3.set(xlabel="x [m]", ylabel="y [m]", zlabel="z [m]", title=f"q = ({angles}) rad",
            xlim=(-0.1, 0.6), ylim=(-0.2, 0.5), zlim=(-0.5, 0.2))
    ax3.set_box_aspect((1, 1, 1))
    ax3.legend(loc="upper left", fontsize=8)
    for ax, (i, j), title in views:
        ax.plot(chain[:, i], chain[:, j], "--", color="tab:blue", lw=1)
        ax.plot(wrist[i], wrist[j], "x", color="tab:orange", ms=10, mew=2)
        ax.set(xlabel="xyz"[i] + " [m]", ylabel="xyz"[j] + " [m]", title=title, aspect="equal",
               xlim=(-0.1, 0.6), ylim=(-0.5, 0.2) if j == 2 else (-0.2, 0.5))
        ax.grid(alpha=0.3)
    fig.tight_layout()
    import io

    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110)
    plt.close(fig)
    return write_bytes_atomic(path, buffer.getvalue())
