"""The arm description: the default file loads with the issue's masses; every kind of bad input is a
ConfigError that names the offending field."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ama_pin.core.errors import ConfigError
from ama_pin.core.resources import DEFAULT_DESCRIPTION
from ama_pin.model.description import check_inertia, load_arm_description
from tests.toml_edit import edited_toml


def _variant(tmp_path, edits=None, added=None):
    """The default description with ``edits`` of its keys and ``added`` keys, written as data
    (:func:`tests.toml_edit.edited_toml`)."""
    return edited_toml(DEFAULT_DESCRIPTION, edits, tmp_path / "arm.toml", added=added)


def _with_custom_body(tmp_path, inertia_kg_m2):
    """The default description with a tenth body, ``custom_part`` on link 3 (0.1 kg, the given
    inertia [ixx, iyy, izz, ixy, ixz, iyz] [kg·m²])."""
    part = {"name": "custom_part", "link": 3, "shape": "custom", "mass_kg": 0.1,
            "center_m": [0.0, 0.1, 0.0], "inertia_kg_m2": inertia_kg_m2}
    return _variant(tmp_path, added={"bodies.9": part})


def _field_of(path) -> str:
    with pytest.raises(ConfigError) as info:
        load_arm_description(path)
    assert info.value.source == str(path)
    return info.value.field


def test_default_description_has_the_issue_masses():
    """Motors 0.30 kg at base/shoulder/elbow, tubes 0.20 / 0.15 kg, wrist + tool 0.25 kg at the wrist."""
    desc = load_arm_description()
    assert desc.convention == "mdh" and desc.n_joints == 6 and desc.actuated_joints == 3
    masses = {b.name: b.mass_kg for b in desc.bodies}
    assert masses["motor1"] == masses["motor2"] == masses["motor3"] == 0.30
    assert masses["upper_arm_tube"] == 0.20 and masses["forearm_tube"] == 0.15
    assert math.isclose(sum(desc.link_mass_kg(k) for k in (4, 5, 6)), 0.25)
    assert np.allclose(desc.locked_joints_rad, (0.0, math.pi / 4, 0.0))
    assert all(t == 10.0 for t in desc.limits.torque_nm)
    assert len(desc.sha256) == 64


def test_table_rows_are_read_as_craig_mdh_in_radians_and_metres():
    """Row 4 is (α3, a3, d4) = (−90°, 0.0203 m, 0.4318 m) as in NOTES.md."""
    row = load_arm_description().rows[3]
    assert math.isclose(row.alpha_rad, -math.pi / 2) and row.a_m == 0.0203 and row.d_m == 0.4318


def test_rod_inertia_is_a_thin_rod_about_its_centre():
    """Upper-arm tube along x: I_yy = I_zz = m L²/12, I_xx = 0, COM at the middle."""
    tube = next(b for b in load_arm_description().bodies if b.name == "upper_arm_tube")
    expected = 0.20 * 0.4318**2 / 12
    assert np.allclose(np.diag(tube.inertia_kg_m2), (0.0, expected, expected), rtol=0, atol=1e-15)
    assert np.allclose(tube.com_m, (0.2159, 0.0, 0.0))


def test_cylinder_inertia_follows_the_solid_cylinder_formula():
    """Motor 2 (axis y): I_yy = m r²/2, I_xx = I_zz = m (3r² + L²)/12."""
    motor = next(b for b in load_arm_description().bodies if b.name == "motor2")
    m, r, length = 0.30, 0.0265, 0.04
    axial, transverse = m * r**2 / 2, m * (3 * r**2 + length**2) / 12
    assert np.allclose(np.diag(motor.inertia_kg_m2), (transverse, axial, transverse), rtol=1e-12)


def test_missing_key_names_the_field(tmp_path):
    """Removing gravity_m_s2 → arm.gravity_m_s2."""
    assert _field_of(_variant(tmp_path, {"arm.gravity_m_s2": None})) == "arm.gravity_m_s2"


def test_misspelt_key_names_the_field(tmp_path):
    """A misspelt optional key is not silently ignored: colour → bodies[0].colour."""
    path = _variant(tmp_path, {"bodies.0.color": None},
                    added={"bodies.0.colour": [0.15, 0.15, 0.18, 1.0]})
    assert _field_of(path) == "bodies[0].colour"


def test_misspelt_required_key_names_the_expected_field(tmp_path):
    """velocity_rad_s spelt velocity_rads → limits.velocity_rad_s is reported missing."""
    path = _variant(tmp_path, {"limits.velocity_rad_s": None},
                    added={"limits.velocity_rads": [10.0] * 6})
    assert _field_of(path) == "limits.velocity_rad_s"


def test_unknown_top_level_table_is_an_error(tmp_path):
    """An extra table [extras] → extras."""
    path = _variant(tmp_path, added={"extras.foo": 1})
    assert _field_of(path) == "extras"


def test_unknown_key_in_a_table_is_an_error(tmp_path):
    """An unsupported key in [arm] → arm.colour."""
    path = _variant(tmp_path, added={"arm.colour": "red"})
    assert _field_of(path) == "arm.colour"


def test_wrong_row_length_names_the_row(tmp_path):
    """A table row of 3 numbers → kinematics.table[2]."""
    path = _variant(tmp_path, {"kinematics.table.2": [0.0, 0.4318, 0.15]})
    assert _field_of(path) == "kinematics.table[2]"


def test_wrong_limit_vector_length_names_the_vector(tmp_path):
    """Five torque limits for six joints → limits.torque_nm."""
    path = _variant(tmp_path, {"limits.torque_nm": [10.0] * 5})
    assert _field_of(path) == "limits.torque_nm"


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_non_finite_number_names_the_entry(tmp_path, value):
    """nan / ±inf in the table → kinematics.table[2][1]."""
    path = _variant(tmp_path, {"kinematics.table.2.1": value})
    assert _field_of(path) == "kinematics.table[2][1]"


def test_non_finite_mass_names_the_field(tmp_path):
    """mass_kg = inf → bodies[0].mass_kg."""
    assert _field_of(_variant(tmp_path, {"bodies.0.mass_kg": math.inf})) == "bodies[0].mass_kg"


def test_wrong_type_names_the_field(tmp_path):
    """A string where a number belongs → arm.gravity_m_s2."""
    path = _variant(tmp_path, {"arm.gravity_m_s2": "9.81"})
    assert _field_of(path) == "arm.gravity_m_s2"


def test_negative_mass_names_the_field(tmp_path):
    """mass_kg = −0.3 → bodies[0].mass_kg."""
    assert _field_of(_variant(tmp_path, {"bodies.0.mass_kg": -0.30})) == "bodies[0].mass_kg"


def test_inertia_not_positive_definite_names_the_field(tmp_path):
    """A custom inertia with a negative principal moment → bodies[9].inertia_kg_m2."""
    path = _with_custom_body(tmp_path, [1e-4, 1e-4, -1e-4, 0, 0, 0])
    assert _field_of(path) == "bodies[9].inertia_kg_m2"


def test_inertia_with_large_products_is_not_positive_definite(tmp_path):
    """Positive diagonal but ixy larger than the diagonal → indefinite → bodies[9].inertia_kg_m2."""
    path = _with_custom_body(tmp_path, [1e-4, 1e-4, 1e-4, 3e-4, 0, 0])
    assert _field_of(path) == "bodies[9].inertia_kg_m2"


def test_inertia_violating_triangle_inequality_names_the_field(tmp_path):
    """Principal moments (1, 1, 3)·1e-4: positive definite, but I1 + I2 < I3 → error."""
    path = _with_custom_body(tmp_path, [1e-4, 1e-4, 3e-4, 0, 0, 0])
    with pytest.raises(ConfigError, match="triangle") as info:
        load_arm_description(path)
    assert info.value.field == "bodies[9].inertia_kg_m2"


def test_valid_custom_inertia_is_accepted(tmp_path):
    """A physical custom inertia loads and keeps its products of inertia."""
    path = _with_custom_body(tmp_path, [2e-4, 3e-4, 4e-4, 1e-5, 0, 0])
    body = load_arm_description(path).bodies[9]
    assert body.inertia_kg_m2[0, 1] == body.inertia_kg_m2[1, 0] == 1e-5


def test_check_inertia_rejects_inertia_on_a_massless_body():
    """Zero mass with a non-zero tensor is not physical."""
    with pytest.raises(ConfigError):
        check_inertia(np.eye(3) * 1e-4, "x", None, 0.0)


def test_bad_convention_names_the_choices(tmp_path):
    """convention = "craig" → arm.convention, listing mdh and dh."""
    path = _variant(tmp_path, {"arm.convention": "craig"})
    with pytest.raises(ConfigError, match="mdh, dh") as info:
        load_arm_description(path)
    assert info.value.field == "arm.convention"


def test_locked_angles_must_match_the_locked_joints(tmp_path):
    """Two locked angles for three locked joints → arm.locked_joints_deg."""
    path = _variant(tmp_path, {"arm.locked_joints_deg": [0.0, 45.0]})
    assert _field_of(path) == "arm.locked_joints_deg"


def test_lower_limit_above_upper_limit_is_an_error(tmp_path):
    """position_lower_rad[0] ≥ position_upper_rad[0] → limits.position_upper_rad[0]."""
    path = _variant(tmp_path, {"limits.position_lower_rad.0": 7.0})
    assert _field_of(path) == "limits.position_upper_rad[0]"


def test_body_on_a_nonexistent_link_is_an_error(tmp_path):
    """link = 7 on a 6-joint arm → bodies[0].link."""
    assert _field_of(_variant(tmp_path, {"bodies.0.link": 7})) == "bodies[0].link"


def test_duplicate_body_name_is_an_error(tmp_path):
    """Two bodies called motor1 → bodies[1].name."""
    assert _field_of(_variant(tmp_path, {"bodies.motor2.name": "motor1"})) == "bodies[1].name"


def test_color_out_of_range_is_an_error(tmp_path):
    """An RGBA component above 1 → bodies[0].color."""
    path = _variant(tmp_path, {"bodies.0.color.2": 1.8})
    assert _field_of(path) == "bodies[0].color"


def test_missing_file_and_bad_toml_are_config_errors(tmp_path):
    """A missing file or a TOML syntax error → field "file"."""
    assert _field_of(tmp_path / "nope.toml") == "file"
    bad = tmp_path / "bad.toml"
    bad.write_text("[arm\nname = 1\n", encoding="utf-8")
    assert _field_of(bad) == "file"
