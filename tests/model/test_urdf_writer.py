"""The URDF writer: the committed URDF is what the description generates; it loads in yourdfpy and
Pinocchio alike; the writer's MDH and standard-DH paths reproduce a third-party robot (the UR5 of
example-robot-data) exactly; files are written atomically."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from ama_pin.core.resources import DEFAULT_DESCRIPTION, DEFAULT_URDF
from ama_pin.model.description import load_arm_description
from ama_pin.model.urdf_writer import (joint_origins, matrix_to_rpy, rot_x, rot_z, trans,
                                       urdf_from_description)
from tests.toml_edit import edited_toml

DATA = Path(__file__).parent / "data"

# The UR5's published DH table (Universal Robots): (d_i, a_i, α_i), θ offsets 0.
UR5_DH = ((0.089159, 0.0, math.pi / 2), (0.0, -0.425, 0.0), (0.0, -0.39225, 0.0),
          (0.10915, 0.0, math.pi / 2), (0.09465, 0.0, -math.pi / 2), (0.0823, 0.0, 0.0))

# Frame offsets between the DH convention and the ROS-Industrial URDF (docs/model.md, "UR5
# cross-check"): the DH base frame 0 is the URDF's `base_link` turned by π about z (REP-103 puts
# x forward, Universal Robots' controller base frame has the arm's zero pose along −x), and the DH
# frame 6 (our `flange` / `link6`) is the URDF's `tool0`. So
#     T_base_link→tool0(q) = UR5_BASE · T_DH(q) · UR5_TOOL   for the same joint angles q.
UR5_BASE = rot_z(math.pi)
UR5_TOOL = np.eye(4)


def _ur5_urdf_path() -> Path:
    spec = importlib.util.find_spec("cmeel")
    if spec is None or not spec.submodule_search_locations:
        pytest.skip("example-robot-data (cmeel) is not installed")
    site = Path(list(spec.submodule_search_locations)[0]).parent
    path = site / "cmeel.prefix/share/example-robot-data/robots/ur_description/urdf/ur5_robot.urdf"
    if not path.exists():
        pytest.skip(f"example-robot-data's UR5 not found at {path}")
    return path


def _frame_pose(model, data, q, frame: str) -> np.ndarray:
    pin.framesForwardKinematics(model, data, q)
    return data.oMf[model.getFrameId(frame)].homogeneous.copy()


def _pose_error(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """(position error [m], rotation angle between them [rad])."""
    return (float(np.linalg.norm(a[:3, 3] - b[:3, 3])),
            float(np.linalg.norm(pin.log3(a[:3, :3].T @ b[:3, :3]))))


def test_committed_urdf_equals_regenerated_urdf_byte_for_byte(tmp_path):
    """`ama urdf` on the committed description reproduces urdf/ama.urdf exactly."""
    from ama_pin.cli import main

    out = tmp_path / "ama.urdf"
    assert main(["urdf", "--output", str(out)]) == 0
    assert out.read_bytes() == DEFAULT_URDF.read_bytes()


def test_urdf_loads_in_yourdfpy_and_pinocchio_with_the_same_joints_and_masses():
    """Both parsers see 6 revolute joints and the description's link masses."""
    yourdfpy = pytest.importorskip("yourdfpy")
    desc = load_arm_description()
    robot = yourdfpy.URDF.load(str(DEFAULT_URDF), build_scene_graph=False, load_meshes=False).robot
    model = pin.buildModelFromUrdf(str(DEFAULT_URDF))
    revolute = [j for j in robot.joints if j.type == "revolute"]
    assert len(revolute) == model.njoints - 1 == model.nq == desc.n_joints
    y_mass = {link.name: link.inertial.mass for link in robot.links if link.inertial is not None}
    for i in range(1, model.njoints):
        link = f"link{i}"
        assert math.isclose(model.inertias[i].mass, desc.link_mass_kg(i), rel_tol=1e-12)
        assert math.isclose(y_mass[link], desc.link_mass_kg(i), rel_tol=1e-12)
    assert math.isclose(y_mass["base_link"], desc.link_mass_kg(0), rel_tol=1e-12)
    assert all(v.geometry.mesh is None for link in robot.links for v in link.visuals)


def test_yourdfpy_and_pinocchio_agree_on_forward_kinematics():
    """The two parsers place every link at the same pose (to 1e-12 m) at random q."""
    yourdfpy = pytest.importorskip("yourdfpy")
    urdf = yourdfpy.URDF.load(str(DEFAULT_URDF), load_meshes=False)
    model = pin.buildModelFromUrdf(str(DEFAULT_URDF))
    data = model.createData()
    rng = np.random.default_rng(3)
    for q in rng.uniform(-math.pi, math.pi, (5, model.nq)):
        urdf.update_cfg(q)
        for i in range(1, 7):
            expected = urdf.get_transform(f"link{i}", "base_link")
            pos, rot = _pose_error(_frame_pose(model, data, q, f"link{i}"), expected)
            assert pos < 1e-12 and rot < 1e-12


def test_mdh_joint_origin_matches_the_urdf_formula_of_the_notes():
    """Craig MDH in URDF: origin xyz = (a, −sin α·d, cos α·d), rpy = (α, 0, 0) (NOTES.md)."""
    rows = load_arm_description().rows
    origins, flange = joint_origins(rows, "mdh")
    assert np.array_equal(flange, np.eye(4))
    for row, origin in zip(rows, origins):
        alpha, a, d = row.alpha_rad, row.a_m, row.d_m
        assert np.allclose(origin[:3, 3], (a, -math.sin(alpha) * d, math.cos(alpha) * d), atol=1e-15)
        assert np.allclose(matrix_to_rpy(origin[:3, :3]), (alpha, 0, 0), atol=1e-15)


def test_matrix_to_rpy_inverts_urdf_rpy():
    """R = Rz(yaw)·Ry(pitch)·Rx(roll) round-trips, also at the gimbal lock."""
    rng = np.random.default_rng(0)
    for roll, pitch, yaw in [*rng.uniform(-3, 3, (20, 3)), (0.3, math.pi / 2, -0.2)]:
        rot = pin.rpy.rpyToMatrix(roll, pitch, yaw)
        assert np.allclose(pin.rpy.rpyToMatrix(*matrix_to_rpy(rot)), rot, atol=1e-12)


def _dh_forward(q) -> np.ndarray:
    """Standard DH: T = Π RotZ(θ_i)·TransZ(d_i)·TransX(a_i)·RotX(α_i) (written out here, not the writer's)."""
    out = np.eye(4)
    for theta, (d, a, alpha) in zip(q, UR5_DH):
        out = out @ rot_z(theta) @ trans(0, 0, d) @ trans(a, 0, 0) @ rot_x(alpha)
    return out


@pytest.mark.parametrize("convention, end_frame", [("dh", "flange"), ("mdh", "link6")])
def test_ur5_from_its_dh_table_equals_example_robot_data_ur5(convention, end_frame):
    """UR5 URDF written from the DH table (standard and MDH form) = example-robot-data's
    ur5_robot.urdf at 200 random q: base_link→tool0 = UR5_BASE·T_ours(q)·UR5_TOOL to 1e-9 m / rad."""
    reference = pin.buildModelFromUrdf(str(_ur5_urdf_path()))
    ref_data = reference.createData()
    desc = load_arm_description(DATA / f"ur5_{convention}.toml")
    ours = pin.buildModelFromXML(urdf_from_description(desc))
    our_data = ours.createData()
    assert ours.nq == reference.nq == 6
    rng = np.random.default_rng(5)
    worst_pos = worst_rot = 0.0
    for q in rng.uniform(-math.pi, math.pi, (200, 6)):
        expected = _frame_pose(reference, ref_data, q, "tool0")
        ours_pose = UR5_BASE @ _frame_pose(ours, our_data, q, end_frame) @ UR5_TOOL
        pos, rot = _pose_error(ours_pose, expected)
        worst_pos, worst_rot = max(worst_pos, pos), max(worst_rot, rot)
    assert worst_pos < 1e-9 and worst_rot < 1e-9, (worst_pos, worst_rot)


def test_ur5_frame_offsets_are_the_urdfs_base_and_tool0_frames():
    """The derived constants agree with the URDF's own `base` frame (DH base) at q = 0 and the DH
    product written out by hand equals the reference (so the offsets are not fitted)."""
    reference = pin.buildModelFromUrdf(str(_ur5_urdf_path()))
    data = reference.createData()
    q = np.zeros(6)
    pos, rot = _pose_error(_frame_pose(reference, data, q, "base"), UR5_BASE)
    assert pos < 1e-12 and rot < 1e-10
    rng = np.random.default_rng(6)
    for q in rng.uniform(-math.pi, math.pi, (20, 6)):
        pos, rot = _pose_error(UR5_BASE @ _dh_forward(q) @ UR5_TOOL,
                               _frame_pose(reference, data, q, "tool0"))
        assert pos < 1e-9 and rot < 1e-9


def test_ur5_cross_check_fails_for_a_wrong_dh_table(tmp_path):
    """A wrong sign of α5 in the table is caught (the check is not vacuous)."""
    assert math.isclose(load_arm_description(DATA / "ur5_dh.toml").rows[4].alpha_rad, -math.pi / 2)
    path = edited_toml(DATA / "ur5_dh.toml", {"kinematics.table.4.0": 90.0},
                       tmp_path / "ur5_bad.toml")
    reference = pin.buildModelFromUrdf(str(_ur5_urdf_path()))
    ours = pin.buildModelFromXML(urdf_from_description(load_arm_description(path)))
    q = np.array([0.1, -0.5, 0.7, 0.2, 0.3, -0.4])
    pos, rot = _pose_error(UR5_BASE @ _frame_pose(ours, ours.createData(), q, "flange"),
                           _frame_pose(reference, reference.createData(), q, "tool0"))
    assert pos > 1e-3 or rot > 1e-3


def test_cli_urdf_bad_description_exits_2(tmp_path, capsys):
    """`ama urdf --description missing.toml` → exit 2 naming the file; nothing written."""
    from ama_pin.cli import main

    out = tmp_path / "x.urdf"
    assert main(["urdf", "--description", str(tmp_path / "missing.toml"), "--output", str(out)]) == 2
    assert "missing.toml" in capsys.readouterr().err
    assert not out.exists()


def test_cli_urdf_default_output_for_another_description(tmp_path, capsys):
    """With --description and no --output the URDF goes beside the description, not over ama.urdf."""
    from ama_pin.cli import main

    desc = tmp_path / "arm.toml"
    desc.write_text(DEFAULT_DESCRIPTION.read_text(encoding="utf-8"), encoding="utf-8")
    before = DEFAULT_URDF.read_bytes()
    assert main(["urdf", "--description", str(desc), "--json"]) == 0
    assert (tmp_path / "arm.urdf").exists() and DEFAULT_URDF.read_bytes() == before
    assert '"joints": 6' in capsys.readouterr().out


def test_link_inertials_equal_pinocchios_sum_of_the_bodies():
    """Each URDF link's inertial = Σ pin.Inertia of its bodies (Pinocchio's own parallel-axis sum)."""
    desc = load_arm_description()
    model = pin.buildModelFromUrdf(str(DEFAULT_URDF))
    for i in range(1, desc.n_joints + 1):
        total = pin.Inertia.Zero()
        for body in (b for b in desc.bodies if b.link == i):
            total += pin.Inertia(body.mass_kg, np.asarray(body.com_m), body.inertia_kg_m2)
        assert np.allclose(model.inertias[i].matrix(), total.matrix(), rtol=1e-12, atol=1e-15)


def test_names_with_markup_characters_survive_an_xml_parser():
    """Link and material names with &, <, >, quotes, tab and newline come back unchanged from
    an XML parser reading the written URDF."""
    import xml.etree.ElementTree as ET

    from ama_pin.model.urdf_writer import _xml_attribute

    for name in ['a&b<c>d"e\'f', "tab\there", "line\nbreak", "plain_link"]:
        element = ET.fromstring(f"<link name={_xml_attribute(name)}/>")
        assert element.get("name") == name
