"""Build a CAN backend from a motors file, optionally with the motor emulator on the same bus."""

from __future__ import annotations

from pathlib import Path

from ama_pin.core.protocols import Backend
from ama_pin.core.errors import ConfigError
from ama_pin.core.resources import motors_path_for
from ama_pin.hardware.can_backend import CanBackend
from ama_pin.hardware.emulator import EmulatorFault, MotorEmulator
from ama_pin.hardware.motors import load_motors

EMULATOR_REPLY_TIMEOUT_S = 4e-3
EMULATOR_STALE_PERIODS = 3.0
EMULATOR_MOTOR_TIMEOUT_S = 0.25


def can_backend_factory(motors_path: str | Path | None, interface: str | None,
                        channel: str | None, control_period_s: float, emulate: bool = False, *,
                        encoder_noise: tuple[float, float] = (0.0, 0.0), seed: int = 0):
    """A factory ``(plant, arm) → CanBackend``: :func:`make_can_backend` once a run has resolved
    its plant (the one the emulator moves with ``emulate``) and its arm (whose description
    names the motors file beside it when ``motors_path`` is None)."""
    def make(plant, arm) -> Backend:
        path = motors_path or motors_path_for(arm.description.source)
        return make_can_backend(path, interface, channel, control_period_s, emulate,
                                plant if emulate else None, encoder_noise=encoder_noise,
                                seed=seed)
    return make


def make_can_backend(motors_path: str | Path | None = None, interface: str | None = None,
                     channel: str | None = None, control_period_s: float = 0.01,
                     emulate: bool = False, plant=None, *, latency_s: float = 2e-4,
                     faults: tuple[EmulatorFault, ...] = (), watchdog_s: float | None = None,
                     encoder_noise: tuple[float, float] = (0.0, 0.0), seed: int = 0,
                     emulator_options: dict | None = None, **backend_options) -> Backend:
    """A :class:`CanBackend` for the motors in ``motors_path`` (default ``urdf/motors.toml``).

    Args:
        motors_path: the motors file; validated before any bus is opened.
        interface: python-can interface, overriding the file's ("socketcan", "virtual").
        channel: CAN channel, overriding the file's.
        control_period_s: control period [s].
        emulate: run the motor emulator on the same (virtual) channel, driven by ``plant``; the
            reply window widens to min(4 ms, 0.8 period / transactions), the staleness
            threshold to 3 periods and the motors' watchdog (TIMEOUT) to 0.25 s (unless given):
            the emulator is a thread of this process.
        plant: the emulated arm (``reset``/``advance``/``state``, e.g. ``ama_pin.sim.plant.Plant``);
            required with ``emulate``.
        latency_s: emulator reply latency [s].
        faults: emulator faults to inject (tests).
        watchdog_s: a fixed watchdog of the emulated motors [s] instead of their TIMEOUT
            register (which the backend writes at configure; None: the register).
        encoder_noise: (σ_q [rad], σ_q̇ [rad/s]) noise the emulated encoders add (the scenario's
            ``noise`` table), and ``seed`` its generator's seed.
        emulator_options: more :class:`MotorEmulator` options (``firmware``, ``registers``,
            ``bus_timing``, filters …).
        **backend_options: passed to :class:`CanBackend` (``spin_s``, ``install_sigterm``,
            ``bus_wrapper`` …).

    Raises:
        ConfigError: a bad motors file, ``emulate`` on a real interface, or no plant to emulate.
    """
    config = load_motors(motors_path)
    interface = interface or config.bus.interface
    emulator = None
    if emulate:
        if interface != "virtual":
            raise ConfigError("emulate", f"the emulator runs on the virtual bus only, not on "
                              f"{interface!r} (use interface='virtual')", "argument")
        if plant is None:
            raise ConfigError("plant", "emulate=True needs a plant to drive the emulated motors",
                              "argument")
        # the emulated motors are a thread of this process, not firmware: on a busy machine they
        # answer late far more often than motors do, so give them a wider reply window and one
        # more period before they count as stale (stats() shows the values used)
        period_s = float(control_period_s)
        tx = config.loop.resolve(period_s)
        backend_options.setdefault("reply_timeout_s", max(config.safety.reply_timeout_s,
                                                          min(EMULATOR_REPLY_TIMEOUT_S,
                                                              0.8 * period_s / tx)))
        backend_options.setdefault("stale_after_periods",
                                   max(config.safety.stale_after_periods, EMULATOR_STALE_PERIODS))
        if config.safety.motor_timeout(period_s) > 0:  # the emulated watchdog, as wide
            backend_options.setdefault("motor_timeout_s",
                                       max(config.safety.motor_timeout(period_s),
                                           EMULATOR_MOTOR_TIMEOUT_S))
        emulator = MotorEmulator(config, plant, channel=channel or config.bus.channel,
                                 interface=interface, latency_s=latency_s, faults=faults,
                                 watchdog_s=watchdog_s, encoder_noise=encoder_noise, seed=seed,
                                 **(emulator_options or {}))
    return CanBackend(config, control_period_s, interface=interface, channel=channel,
                      emulator=emulator, **backend_options)
