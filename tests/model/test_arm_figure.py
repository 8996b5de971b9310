"""The arm figure: bodies are placed by Pinocchio FK (the wrist link sits on the closed-form wrist
centre) and the PNG is written."""

from __future__ import annotations

import numpy as np

from ama_pin.viz.arm_figure import link_poses, plot_arm
from ama_pin.model.kinematics import wrist_position_closed_form
from ama_pin.model.robot import load_arm


def test_link4_pose_is_the_closed_form_wrist_centre():
    """link_poses(q)[4] origin = NOTES.md wrist-centre formula at a sample q."""
    arm = load_arm()
    q = np.array([0.5, -0.4, 0.3])
    assert np.allclose(link_poses(arm, q)[4][:3, 3], wrist_position_closed_form(arm.geometry, q),
                       atol=1e-12)


def test_plot_arm_writes_a_png(tmp_path):
    """plot_arm writes a non-trivial PNG file."""
    path = plot_arm(load_arm(), tmp_path / "arm.png")
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
