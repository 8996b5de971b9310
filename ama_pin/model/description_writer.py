"""Write an :class:`~ama_pin.model.description.ArmDescription` back as a description TOML file
(the format :func:`~ama_pin.model.description.load_arm_description` reads): used for the
identified arm, whose bodies are the description's with new masses plus a payload."""

from __future__ import annotations

import math

import numpy as np

from ama_pin.model.description import ArmDescription, Body, Friction

__all__ = ["description_toml"]


def _num(x: float) -> str:
    return repr(float(x))


def _vec(values) -> str:
    return "[" + ", ".join(_num(v) for v in values) + "]"


def _body_lines(b: Body) -> list[str]:
    lines = ["[[bodies]]", f"name = {_quote(b.name)}", f"link = {b.link}",
             f"shape = {_quote(b.shape)}", f"mass_kg = {_num(b.mass_kg)}"]
    center = np.asarray(b.com_m, float)
    if b.shape == "cylinder":
        lines += [f"center_m = {_vec(center)}", f"axis = {_vec(b.visual['axis'])}",
                  f"radius_m = {_num(b.visual['radius_m'])}",
                  f"length_m = {_num(b.visual['length_m'])}"]
    elif b.shape == "rod":
        half = 0.5 * b.visual["length_m"] * np.asarray(b.visual["axis"], float)
        lines += [f"from_m = {_vec(center - half)}", f"to_m = {_vec(center + half)}",
                  f"radius_m = {_num(b.visual['radius_m'])}"]
    elif b.shape == "sphere":
        lines += [f"center_m = {_vec(center)}", f"radius_m = {_num(b.visual['radius_m'])}"]
    else:
        i = b.inertia_kg_m2
        lines += [f"center_m = {_vec(center)}",
                  f"inertia_kg_m2 = {_vec([i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2]])}",
                  f"radius_m = {_num(b.visual['radius_m'])}"]
    lines.append(f"color = {_vec(b.color)}")
    return lines


def _quote(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def description_toml(desc: ArmDescription, bodies: tuple[Body, ...] | None = None,
                     friction: Friction | None = None, header: str = "") -> str:
    """The TOML text of ``desc`` with ``bodies`` and ``friction`` in place of its own.

    Args:
        desc: the description (arm, kinematics and limits are written unchanged).
        bodies: the bodies to write (default: the description's).
        friction: the ``[friction]`` table (default: the description's, if any).
        header: comment lines put at the top (each prefixed with ``#``).
    """
    bodies = desc.bodies if bodies is None else bodies
    friction = desc.friction if friction is None else friction
    lim = desc.limits
    lines = [f"# {line}" if line else "#" for line in header.splitlines()]
    lines += ["", "[arm]", f"name = {_quote(desc.name)}", f"convention = {_quote(desc.convention)}",
              f"gravity_m_s2 = {_num(desc.gravity_m_s2)}",
              f"actuated_joints = {desc.actuated_joints}",
              f"locked_joints_deg = {_vec(math.degrees(a) for a in desc.locked_joints_rad)}",
              "", "[kinematics]", "table = ["]
    lines += [f"    {_vec([math.degrees(r.alpha_rad), r.a_m, r.d_m, math.degrees(r.theta_offset_rad)])},"
              for r in desc.rows]
    lines += ["]", "", "[limits]",
              f"position_lower_rad = {_vec(lim.position_lower_rad)}",
              f"position_upper_rad = {_vec(lim.position_upper_rad)}",
              f"velocity_rad_s = {_vec(lim.velocity_rad_s)}",
              f"torque_nm = {_vec(lim.torque_nm)}"]
    if friction is not None:
        lines += ["", "[friction]", f"viscous_nm_s_rad = {_vec(friction.viscous_nm_s_rad)}",
                  f"coulomb_nm = {_vec(friction.coulomb_nm)}",
                  f"coulomb_smoothing_rad_s = {_num(friction.smoothing_rad_s)}"]
    for b in bodies:
        lines += [""] + _body_lines(b)
    return "\n".join(lines) + "\n"
