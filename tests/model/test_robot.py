"""The arm built from a description file: once per file content, never stale."""

from __future__ import annotations

import pinocchio as pin

from ama_pin.core.resources import DEFAULT_DESCRIPTION
from ama_pin.model.robot import load_arm
from tests.toml_edit import edited_toml


def test_an_edited_description_is_built_anew_and_an_unchanged_one_is_shared(tmp_path):
    """The same file loaded twice is the same arm; rewritten in place with another link mass
    (same path), the next load has the new mass (Pinocchio's ``computeTotalMass``), not the
    cached arm of the old file."""
    path = tmp_path / "arm.toml"
    edited_toml(DEFAULT_DESCRIPTION, {}, path)
    first = load_arm(path)
    assert load_arm(path) is first
    mass = pin.computeTotalMass(first.model)
    edited_toml(DEFAULT_DESCRIPTION, {"bodies.forearm_tube.mass_kg": 0.5}, path)
    second = load_arm(path)
    assert second is not first
    assert abs(pin.computeTotalMass(second.model) - mass) > 1e-3
