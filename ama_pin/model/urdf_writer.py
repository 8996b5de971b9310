"""URDF from a DH table: modified (Craig) or standard DH, with inertials and primitive visuals.

Frames:

- ``convention = "mdh"``: the URDF link ``link{i}`` *is* Craig's frame i. Joint i's origin is
  ``RotX(α_{i-1}) · TransX(a_{i-1}) · RotZ(θoff_i) · TransZ(d_i)``, axis z.
- ``convention = "dh"``: a URDF joint turns about its parent frame's z, but standard DH puts
  joint i on the z axis of frame i−1. So ``link{i}`` is frame i−1 turned by θ_i (not DH frame i):
  joint i's origin is ``C_{i-1} · RotZ(θoff_i)`` with ``C_k = TransZ(d_k) · TransX(a_k) · RotX(α_k)``
  (C_0 = I), and a fixed joint ``flange_joint`` adds ``C_n`` so that link ``flange`` is DH frame n.
  Bodies of a "dh" description are given in the URDF link frames.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ama_pin.model.description import ArmDescription, Body, DHRow


_XML_ESCAPES = (("&", "&amp;"), ("<", "&lt;"), (">", "&gt;"), ('"', "&quot;"), ("\n", "&#10;"),
                ("\r", "&#13;"), ("\t", "&#9;"))


def _xml_attribute(value: str) -> str:
    """``value`` as a double-quoted XML attribute value (``&``, ``<``, ``>``, ``"`` and the
    whitespace an attribute would normalise escaped). Not ``xml.sax.saxutils.quoteattr``: that
    module imports ``urllib.request`` (with http, email and ssl: ~30 ms), on every run's path."""
    for char, entity in _XML_ESCAPES:
        value = value.replace(char, entity)
    return f'"{value}"'


def rot_x(angle: float) -> np.ndarray:
    """Homogeneous rotation about x by ``angle`` [rad]."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def rot_z(angle: float) -> np.ndarray:
    """Homogeneous rotation about z by ``angle`` [rad]."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def trans(x: float, y: float, z: float) -> np.ndarray:
    """Homogeneous translation [m]."""
    out = np.eye(4)
    out[:3, 3] = (x, y, z)
    return out


def joint_origins(rows: tuple[DHRow, ...], convention: str) -> tuple[list[np.ndarray], np.ndarray]:
    """Joint origins (parent link → joint frame at q = 0) and the flange transform.

    Returns:
        (origins, flange): one 4×4 per joint, and the fixed transform from the last link to the
        DH end frame (identity for "mdh").
    """
    if convention == "mdh":
        origins = [rot_x(r.alpha_rad) @ trans(r.a_m, 0, 0) @ rot_z(r.theta_offset_rad)
                   @ trans(0, 0, r.d_m) for r in rows]
        return origins, np.eye(4)
    if convention == "dh":
        const = [trans(0, 0, r.d_m) @ trans(r.a_m, 0, 0) @ rot_x(r.alpha_rad) for r in rows]
        origins = [(np.eye(4) if i == 0 else const[i - 1]) @ rot_z(r.theta_offset_rad)
                   for i, r in enumerate(rows)]
        return origins, const[-1]
    raise ValueError(f"convention: expected 'mdh' or 'dh', got {convention!r}")


def matrix_to_rpy(rot: np.ndarray) -> tuple[float, float, float]:
    """URDF roll-pitch-yaw (R = Rz(yaw)·Ry(pitch)·Rx(roll)) of a rotation matrix [rad]."""
    pitch = math.atan2(-rot[2, 0], math.hypot(rot[0, 0], rot[1, 0]))
    if abs(math.cos(pitch)) < 1e-10:  # gimbal lock: put everything in yaw
        return 0.0, pitch, math.atan2(-rot[0, 1], rot[1, 1])
    return math.atan2(rot[2, 1], rot[2, 2]), pitch, math.atan2(rot[1, 0], rot[0, 0])


def _num(x: float) -> str:
    x = float(x)
    if abs(x) < 5e-16:
        x = 0.0
    return f"{x:.15g}"


def _origin(transform: np.ndarray) -> str:
    xyz = " ".join(_num(v) for v in transform[:3, 3])
    rpy = " ".join(_num(v) for v in matrix_to_rpy(transform[:3, :3]))
    return f'<origin xyz="{xyz}" rpy="{rpy}"/>'


def _axis_frame(center, axis) -> np.ndarray:
    """A frame at ``center`` whose z axis is ``axis`` (for URDF cylinders)."""
    z = np.asarray(axis, float) / np.linalg.norm(axis)
    helper = np.array([1.0, 0, 0]) if abs(z[0]) < 0.9 else np.array([0, 1.0, 0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    out = np.eye(4)
    out[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    out[:3, 3] = center
    return out


def combine_inertials(bodies: list[Body]) -> tuple[float, np.ndarray, np.ndarray]:
    """Mass [kg], COM [m] and inertia about the COM [kg·m²] of rigidly joined bodies."""
    mass = sum(b.mass_kg for b in bodies)
    if mass <= 0:
        return 0.0, np.zeros(3), np.zeros((3, 3))
    com = sum(b.mass_kg * np.asarray(b.com_m) for b in bodies) / mass
    inertia = np.zeros((3, 3))
    for b in bodies:
        r = np.asarray(b.com_m) - com
        inertia += b.inertia_kg_m2 + b.mass_kg * (r @ r * np.eye(3) - np.outer(r, r))
    return mass, com, inertia


def _link_xml(name: str, bodies: list[Body]) -> list[str]:
    lines = [f"  <link name={_xml_attribute(name)}>"]
    mass, com, inertia = combine_inertials(bodies)
    if mass > 0:
        lines += [
            "    <inertial>",
            f'      <origin xyz="{" ".join(_num(v) for v in com)}" rpy="0 0 0"/>',
            f'      <mass value="{_num(mass)}"/>',
            f'      <inertia ixx="{_num(inertia[0, 0])}" ixy="{_num(inertia[0, 1])}" '
            f'ixz="{_num(inertia[0, 2])}" iyy="{_num(inertia[1, 1])}" iyz="{_num(inertia[1, 2])}" '
            f'izz="{_num(inertia[2, 2])}"/>',
            "    </inertial>",
        ]
    for b in bodies:
        if "length_m" in b.visual:
            frame = _axis_frame(b.com_m, b.visual["axis"])
            geom = f'<cylinder radius="{_num(b.visual["radius_m"])}" length="{_num(b.visual["length_m"])}"/>'
        else:
            frame = trans(*b.com_m)
            geom = f'<sphere radius="{_num(b.visual["radius_m"])}"/>'
        rgba = " ".join(_num(c) for c in b.color)
        lines += [
            f"    <visual name={_xml_attribute(b.name)}>",
            f"      {_origin(frame)}",
            f"      <geometry>{geom}</geometry>",
            f'      <material name={_xml_attribute(b.name + "_material")}>'
            f'<color rgba="{rgba}"/></material>',
            "    </visual>",
        ]
    lines.append("  </link>")
    return lines


def urdf_from_description(desc: ArmDescription) -> str:
    """The URDF text of an arm description (deterministic: same input, same bytes)."""
    origins, flange = joint_origins(desc.rows, desc.convention)
    lim = desc.limits
    lines = [
        '<?xml version="1.0"?>',
        f"<!-- Generated by `ama urdf` from {Path(desc.source).name} (sha256 {desc.sha256[:16]}). "
        "Do not edit: edit the description and regenerate. -->",
        f"<robot name={_xml_attribute(desc.name)}>",
    ]
    links = ["base_link"] + [f"link{i}" for i in range(1, desc.n_joints + 1)]
    for index, link in enumerate(links):
        lines += _link_xml(link, [b for b in desc.bodies if b.link == index])
    for i, origin in enumerate(origins):
        lines += [
            f'  <joint name="joint{i + 1}" type="revolute">',
            f'    <parent link="{links[i]}"/>',
            f'    <child link="{links[i + 1]}"/>',
            f"    {_origin(origin)}",
            '    <axis xyz="0 0 1"/>',
            f'    <limit lower="{_num(lim.position_lower_rad[i])}" upper="{_num(lim.position_upper_rad[i])}" '
            f'velocity="{_num(lim.velocity_rad_s[i])}" effort="{_num(lim.torque_nm[i])}"/>',
            "  </joint>",
        ]
    if desc.convention == "dh":
        lines += ['  <link name="flange"/>',
                  '  <joint name="flange_joint" type="fixed">',
                  f'    <parent link="{links[-1]}"/>', '    <child link="flange"/>',
                  f"    {_origin(flange)}", "  </joint>"]
    lines.append("</robot>")
    return "\n".join(lines) + "\n"
