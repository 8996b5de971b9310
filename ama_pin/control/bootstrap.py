"""Settings for collecting the compensator's first training data without any trained weights.

The paper pre-trains its RBF on data from MPC runs. With the paper's nominal model (a point-mass
model 2–3× lighter than the arm, gravity of the wrong shape) a plain MPC run strays far from the
reference (hundreds of mm), so its data say little about the states the compensated controllers
will visit. A *bootstrap* run is still an MPC run, but with an estimate of f0 built online from
nothing — the empty compensator (an online bias) plus the disturbance observer — and weights
that stay stable with the model's wrong inertia:

    make_controller("mpc+rbf+dob", nominal, arm, bootstrap_settings(), Compensator.empty())

Its runs track to ~10 mm and excite the dynamics around the reference, which is what
:func:`~ama_pin.control.compensator.fit_compensator` needs to identify Θ and the RBF (measured in
docs/controllers.md). Later rounds may use the fitted compensator with the default settings.
"""

from __future__ import annotations

from dataclasses import replace

from ama_pin.control.settings import ControllerSettings, shared_run_settings


def bootstrap_settings(base: ControllerSettings | None = None) -> ControllerSettings:
    """``base`` (default settings) with a gentler MPC (Q_q = 1e4, Q_q̇ = 1e3), online gain 0.2
    and a DOB allowed the whole torque range (it carries all of f0 at first), in the shared
    settings and as the compensated controllers' run settings
    (:func:`~ama_pin.control.settings.shared_run_settings`)."""
    base = base or ControllerSettings()
    return shared_run_settings(replace(
        base,
        mpc=replace(base.mpc, weight_q=(1e4,) * 3, weight_dq=(1e3,) * 3),
        compensator=replace(base.compensator, online_gain=0.2),
        dob=replace(base.dob, output_limit_nm=base.limits.torque_limit_nm),
    ))
