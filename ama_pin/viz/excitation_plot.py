"""The figure of an excitation log: joint angles, velocities and torques over time."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from ama_pin.core.io import write_bytes_atomic

__all__ = ["plot_excitation"]


def plot_excitation(log_path: str | Path, png_path: str | Path) -> Path:
    """Draw q − q0 (reference and measured), q̇ and the torque sent of an ``ama excite`` log."""
    from matplotlib.figure import Figure

    with np.load(log_path) as d:
        t, q, q_ref = d["t_s"], d["q_meas_rad"], d["q_ref_rad"]
        dq_ref, tau = d["dq_ref_rad_s"], d["tau_sent_nm"]
    fig = Figure(figsize=(7.5, 6.5), constrained_layout=True)
    axes = fig.subplots(3, 1, sharex=True)
    for j in range(3):
        colour = f"C{j}"
        axes[0].plot(t, q_ref[:, j] - q_ref[0, j], color=colour, lw=1.2, label=f"joint {j + 1}")
        axes[0].plot(t, q[:, j] - q_ref[0, j], color="k", lw=0.4, alpha=0.5)
        axes[1].plot(t, dq_ref[:, j], color=colour, lw=1.2)
        axes[2].plot(t, tau[:, j], color=colour, lw=1.0)
    axes[0].set_ylabel("q − q0 [rad]")
    axes[1].set_ylabel("q̇ reference [rad/s]")
    axes[2].set_ylabel("torque sent [N·m]")
    axes[2].set_xlabel("t [s]")
    axes[0].legend(fontsize=8, ncol=3)
    axes[0].set_title("Excitation: Fourier series per joint, then the friction sweep "
                      "(black: measured)", fontsize=9)
    for ax in axes:
        ax.grid(alpha=0.3)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    return write_bytes_atomic(png_path, buf.getvalue())
