"""The backend of a run command's arguments (``--backend``, ``--interface``, ``--channel``,
``--motors``, ``--emulate``; built by :func:`ama_pin.cli._common.add_backend_arguments`), as the
library's :func:`~ama_pin.experiment.assemble.assemble` takes it: no backend (the simulator), or
a factory that builds the CAN backend once the run's plant and arm are resolved."""

from __future__ import annotations

from ama_pin.core.errors import ConfigError
from ama_pin.experiment.setup import BackendFactory
from ama_pin.hardware.factory import can_backend_factory

__all__ = ["backend_arg", "plant_arg"]


def backend_arg(args, scenario) -> BackendFactory | None:
    """None for ``--backend sim``; for ``--backend can`` a factory of the CAN backend
    (:func:`~ama_pin.hardware.factory.can_backend_factory`) on the motors file of ``--motors``
    (else beside the arm's description), with the motor emulator moving the run's plant under
    ``--emulate``.

    Raises:
        ConfigError: bus arguments given with ``--backend sim``.
    """
    if args.backend == "sim":
        if args.emulate or args.interface or args.channel or args.motors:
            raise ConfigError("--backend", "--interface/--channel/--motors/--emulate need "
                              "--backend can", "argument")
        return None
    noise = scenario.noise
    return can_backend_factory(args.motors or None, args.interface, args.channel,
                               scenario.control_period_s, args.emulate,
                               encoder_noise=(noise.q_sigma_rad, noise.dq_sigma_rad_s),
                               seed=args.seed)


def plant_arg(args) -> bool | None:
    """The ``plant`` argument of :func:`~ama_pin.experiment.assemble.assemble`: None (the
    scenario's plant, which the simulator or the motor emulator moves) or False (real motors
    need none)."""
    return None if args.backend == "sim" or args.emulate else False
