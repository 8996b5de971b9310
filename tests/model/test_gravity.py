"""Worst-case gravity torque: equals the closed form of a planar two-link chain (joint 2 and 3 axes
parallel and horizontal, joint 1 vertical) and stays under the 10 N·m limit with margin."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from ama_pin.model.dynamics import FullDynamics
from ama_pin.model.gravity import SIZING_CASES, worst_case_gravity_torque
from ama_pin.model.robot import load_arm


@pytest.fixture(scope="module")
def arm():
    return load_arm()


def _closed_form_worst(model: pin.Model, g: float) -> np.ndarray:
    """max |G_i| from the first moments of mass about the (parallel, horizontal) axes 2 and 3.

    With m_k, c_k the mass and COM of body k in its joint frame and o3 the origin of frame 3 in
    frame 2 (joint 3 turns about z3 ∥ z2): the first moment of everything beyond joint 2,
    projected on the plane ⟂ z2, is A + m3·Rz(q3)·c3⊥ with A = m2·c2⊥ + m3·o3⊥. Its largest norm
    over q3 is |A| + m3·|c3⊥|, and q2 turns it freely about the horizontal axis, so
    max |G2| = g·(|A| + m3|c3⊥|), max |G3| = g·m3·|c3⊥|, G1 ≡ 0 (axis 1 ∥ gravity).
    """
    m2, c2 = model.inertias[2].mass, model.inertias[2].lever
    m3, c3 = model.inertias[3].mass, model.inertias[3].lever
    o3 = model.jointPlacements[3].translation
    r3 = model.jointPlacements[3].rotation
    assert np.allclose(r3[:, 2], (0, 0, 1))  # z3 ∥ z2
    moment = m2 * c2[:2] + m3 * o3[:2]
    return np.array([0.0, g * (np.linalg.norm(moment) + m3 * np.linalg.norm(c3[:2])),
                     g * m3 * np.linalg.norm(c3[:2])])


@pytest.mark.parametrize("payload_kg, mass_scale", SIZING_CASES)
def test_worst_case_equals_the_closed_form(arm, payload_kg, mass_scale):
    """The search finds max |G_i| of the closed form to 1e-9 N·m, and G there is what it says."""
    worst = worst_case_gravity_torque(arm, payload_kg, mass_scale)
    model = arm.with_payload(payload_kg, mass_scale)
    expected = _closed_form_worst(model, arm.description.gravity_m_s2)
    assert np.allclose(worst.torque_nm, expected, rtol=0, atol=1e-9)
    dyn = FullDynamics(model)
    for i in range(3):
        assert abs(abs(dyn.gravity(worst.q_rad[i])[i]) - worst.torque_nm[i]) < 1e-12


def test_no_configuration_exceeds_the_worst_case(arm):
    """|G_i(q)| ≤ worst-case at 2000 random q (with the heaviest case)."""
    worst = worst_case_gravity_torque(arm, 0.3, 1.15)
    dyn = FullDynamics(arm.with_payload(0.3, 1.15))
    rng = np.random.default_rng(4)
    peak = np.max([np.abs(dyn.gravity(q)) for q in rng.uniform(-np.pi, np.pi, (2000, 3))], axis=0)
    assert np.all(peak <= worst.torque_nm + 1e-12)
    assert np.all(peak[1:] > 0.95 * worst.torque_nm[1:])  # random sampling gets close


def test_gravity_torque_stays_under_the_limit_with_margin(arm):
    """Even with 0.3 kg at the wrist and masses × 1.15, max |G| ≤ 85 % of the 10 N·m limit."""
    for payload_kg, mass_scale in SIZING_CASES:
        worst = worst_case_gravity_torque(arm, payload_kg, mass_scale)
        assert np.all(worst.torque_nm <= 0.85 * arm.torque_limit_nm)
        assert np.all(worst.margin_nm >= 1.5)


def test_worst_case_does_not_change_the_arm(arm):
    """The sizing search leaves the arm's model as it was."""
    before = [arm.model.inertias[i].mass for i in range(arm.model.njoints)]
    worst_case_gravity_torque(arm, 0.3, 1.15)
    assert before == [arm.model.inertias[i].mass for i in range(arm.model.njoints)]
