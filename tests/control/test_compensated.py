"""MPC + RBF end to end on the quick plant: pre-trained on other disturbance phases, it beats MPC."""

from __future__ import annotations

import numpy as np
import pytest

from ama_pin.control.bootstrap import bootstrap_settings
from ama_pin.control.compensator import Compensator, fit_compensator
from ama_pin.core.protocols import Controller
from ama_pin.control.factory import CONTROLLERS, make_controller
from ama_pin.core.errors import ConfigError


def wind(phase):
    return lambda t: 0.1 * np.sin(2 * np.pi * 0.5 * t + phase + np.array([0.0, 1.0, 2.0]))


def rms_joint(log, ref):
    return float(np.sqrt(np.mean((log.q_true_rad - ref.q_rad) ** 2)))


@pytest.fixture(scope="module")
def trained(kit, nominal_dyn, loaded_dyn):
    """A compensator fitted on two bootstrap runs of the loaded plant (wind phases 1 and 2)."""
    ref = kit.quintic_reference(kit.Q0, kit.Q0 + np.array([0.3, -0.3, 0.3]), 2.0, hold_s=0.5)
    tau0 = loaded_dyn.gravity(kit.Q0)
    logs = []
    for phase in (1.0, 2.0):
        ctl = make_controller("mpc+rbf+dob", nominal_dyn, None, bootstrap_settings(),
                              Compensator.empty())
        logs.append(kit.run(ctl, kit.QuickBackend(loaded_dyn, wind(phase)), ref, tau0))
    return ref, tau0, fit_compensator(logs, [ref], nominal_dyn)


def test_pretrained_compensator_beats_plain_mpc(kit, trained, nominal_dyn, loaded_dyn):
    """Nominal model, payload plant, unseen wind phase: MPC + RBF ≥ 3× better than MPC, limits kept."""
    ref, tau0, comp = trained
    err = {}
    for name in ("mpc", "mpc+rbf", "mpc+rbf+dob", "ctc+rbf"):
        ctl = make_controller(name, nominal_dyn, None, None, comp)
        log = kit.run(ctl, kit.QuickBackend(loaded_dyn, wind(0.0)), ref, tau0)
        assert not log.qp_failed.any() and not log.clipped.any()
        if name != "ctc+rbf":  # the CTC law knows no limits: its own command may break them
            assert not log.violation.any()
        err[name] = rms_joint(log, ref)
        if name != "mpc":
            assert log.info["f0_hat_nm"].shape == (len(ref), 3)
    assert err["mpc+rbf"] < err["mpc"] / 3
    assert err["mpc+rbf+dob"] < err["mpc"] / 3
    assert err["mpc+rbf"] < 3e-3 and err["mpc+rbf+dob"] < 2e-3 and err["ctc+rbf"] < 3e-3


def test_factory_names_and_errors(nominal_dyn, arm):
    """Every listed name builds a Controller; unknown names and missing weights are ConfigErrors."""
    for name in CONTROLLERS:
        ctl = make_controller(name, nominal_dyn, arm, None, Compensator.empty())
        assert isinstance(ctl, Controller)
    with pytest.raises(ConfigError, match="unknown controller"):
        make_controller("lqr", nominal_dyn, arm)
    with pytest.raises(ConfigError, match="train-comp"):
        make_controller("mpc+rbf", nominal_dyn, arm)
