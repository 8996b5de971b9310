"""Build a controller by name: "mpc", "ofmpc", "pid", "mpc+rbf", "ctc+rbf", "mpc+rbf+dob"."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ama_pin.control.base_feedforward import BaseFeedForward
from ama_pin.control.ctc import CTCController
from ama_pin.control.dob import DisturbanceObserver
from ama_pin.control.estimation import UncertaintyEstimator
from ama_pin.control.kernels import CompiledEstimator, use_compiled
from ama_pin.control.mpc import MPCController
from ama_pin.control.ofmpc import make_offset_free_mpc
from ama_pin.control.pid import PIDController
from ama_pin.control.settings import ControllerSettings, run_settings
from ama_pin.control.state_estimator import SensorNoise, with_state_estimator
from ama_pin.core.errors import ConfigError
from ama_pin.core.protocols import Controller
from ama_pin.model.dynamics import Dynamics

CONTROLLERS = ("mpc", "ofmpc", "pid", "mpc+rbf", "ctc+rbf", "mpc+rbf+dob")
"""Every controller of the family, by name (the CLI's choices come from here)."""
COMPENSATED = ("mpc+rbf", "ctc+rbf", "mpc+rbf+dob")
"""The controllers that need a pre-trained RBF compensator."""


def default_settings(arm=None) -> ControllerSettings:
    """The documented defaults, with the torque limit taken from the arm when given."""
    settings = ControllerSettings()
    if arm is not None:
        limit = float(np.min(arm.torque_limit_nm))
        settings = replace(settings, limits=replace(settings.limits, torque_limit_nm=limit))
    return settings


def make_controller(name: str, dynamics: Dynamics, arm=None,
                    settings: ControllerSettings | None = None, compensator=None,
                    sensor_noise: SensorNoise | None = None) -> Controller:
    """A controller of the family, behind the joint-state estimator its settings ask for
    (``settings.state_estimator``, :mod:`ama_pin.control.state_estimator`).

    Args:
        name: one of :data:`CONTROLLERS`.
        dynamics: the controller's model (e.g. the paper's nominal model).
        arm: the arm (its torque limit is used when ``settings`` is None).
        settings: controller settings (default: :func:`default_settings`).
        compensator: the pre-trained RBF compensator (required by the "+rbf" controllers; it is
            copied, so runs never share online-updated weights).
        sensor_noise: the joint sensor's noise (needed by ``state_estimator.kind = "kalman"``).

    Raises:
        ConfigError: unknown name, a compensated controller without a compensator, or a
            Kalman state estimator without the sensor's noise.
    """
    settings = settings or default_settings(arm)
    return with_state_estimator(_make_controller(name, dynamics, arm, settings, compensator),
                                settings, sensor_noise)


def _make_controller(name: str, dynamics: Dynamics, arm, settings: ControllerSettings,
                     compensator) -> Controller:
    if name not in CONTROLLERS:
        raise ConfigError("controller", f"unknown controller {name!r}; expected one of "
                          f"{', '.join(CONTROLLERS)}", "argument")
    settings = run_settings(settings, name)  # its own run settings (ofmpc, the compensated)
    # the drone base's torque on the arm, on the nominal arm's Pinocchio model (MPC family)
    feedforward = (BaseFeedForward(arm.model) if arm is not None and settings.base_feedforward
                   else None)
    if name == "ofmpc":
        return make_offset_free_mpc(dynamics, settings, name, feedforward)
    if name == "pid":
        return PIDController(dynamics, settings, name)
    if name not in COMPENSATED:
        return MPCController(dynamics, settings, None, name, feedforward)
    if compensator is None:
        raise ConfigError("controller", f"{name!r} needs a pre-trained compensator "
                          "(run `ama train-comp`)", "argument")
    comp = compensator.configured(settings.compensator)
    observer = None
    if name == "mpc+rbf+dob":
        observer = DisturbanceObserver(settings.dob, settings.mpc.dt_s)
    estimator = UncertaintyEstimator(dynamics, settings.mpc.dt_s, comp, observer)
    if use_compiled(settings.kernel):
        estimator = CompiledEstimator(estimator)
    if name == "ctc+rbf":
        return CTCController(dynamics, settings, estimator, name)
    return MPCController(dynamics, settings, estimator, name, feedforward)
