"""Every controller's own torque stays inside the torque limit on a run that pushes against it
(the loop clips again before sending, so the controllers' clips are checked here, not by the
run's metrics)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from ama_pin.control.factory import CONTROLLERS
from ama_pin.experiment.assemble import run_scenario
from ama_pin.experiment.setup import controller_settings, scenario_arm
from ama_pin.experiment.scenario import load_scenario


@pytest.fixture(scope="module")
def aggressive():
    s = load_scenario("aggressive")
    return replace(s, reference=replace(s.reference, duration_s=2.0))


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_returned_torque_never_exceeds_the_limit(aggressive, controller):
    u_max = controller_settings(aggressive, scenario_arm(aggressive)).limits.torque_limit_nm
    log = run_scenario(aggressive, controller, 0).log
    assert np.abs(log.tau_cmd_nm).max() <= u_max
    # the run reaches the limit: the PID's and CTC's own laws ask for more than it, the MPCs
    # (but plain MPC, which lags far behind) ride it
    reach = np.abs(log.tau_own_nm).max()
    if controller in ("pid", "ctc+rbf"):
        assert reach > 1.5 * u_max
    elif controller != "mpc":
        assert reach > 0.999 * u_max
