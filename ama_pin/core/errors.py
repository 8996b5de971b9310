"""The exception tree of ama-pin.

Errors are sorted by what the user must do about them:

- :class:`ConfigError` — bad input (a file, an argument): fix the input. CLI exit status 2.
  The field is the library's own name (an argument such as ``out_dir``, a setting such as
  ``[controller] model``); the command line translates argument names into its flags.
  :class:`MissingLearnedPart` (a ConfigError) — a learned part is stored nowhere and training
  was not allowed (``train=False``); :class:`MissingTunedSettings` (a MissingLearnedPart) — the
  same for tuned controller settings.
- :class:`RunFailed` — a run that started and was stopped (safety stop, solver failure, fault).
  CLI exit status 1; :class:`RunInterrupted` (a RunFailed) — stopped by Ctrl-C / SIGTERM, exit
  status 130 (:data:`ama_pin.core.interrupts.INTERRUPT_EXIT_STATUS`).
"""

from __future__ import annotations


class AmaError(Exception):
    """Base class of every error raised on purpose by ama-pin."""


class ConfigError(AmaError, ValueError):
    """Bad input: names the field, what was found and what was expected.

    Args:
        field: dotted path of the offending field, e.g. ``"joints[2].limits.torque_nm"``.
        message: what is wrong and what was expected.
        source: the file (or ``"argument"``) the field came from, if known.
    """

    def __init__(self, field: str, message: str, source: str | None = None):
        self.field = field
        self.message = message
        self.source = source
        where = f"{source}: " if source else ""
        super().__init__(f"{where}{field}: {message}")


class MissingLearnedPart(ConfigError):
    """A learned part (IK networks, a compensator) is neither shipped nor cached, and the caller
    did not allow training it now (``train=False``).

    Args:
        part: ``"ik"`` or ``"compensator"``.
        what: which one is missing (its key, the scenario, the arm).
        remedy: how to get it, in the library's terms (a function to call).
        scenario: the scenario it belongs to: a built-in's name or a file (None for IK).
        description: the arm description file it belongs to (None: the scenario's arm).
    """

    def __init__(self, part: str, what: str, remedy: str, *, scenario: str | None = None,
                 description: str | None = None):
        self.part, self.what, self.remedy = part, what, remedy
        self.scenario, self.description = scenario, description
        super().__init__(part, f"{what}: {remedy}", "cache")


class MissingTunedSettings(MissingLearnedPart):
    """No tuned settings of (arm, scenario, controller, budget) are stored and the caller did not
    allow tuning now; ``controller``, ``trials`` and ``model`` (the controllers' model, a name or
    an identified description's path) name the search that makes them."""

    def __init__(self, what: str, remedy: str, *, controller: str, trials: int,
                 scenario: str | None = None, description: str | None = None,
                 model: str | None = None):
        self.controller, self.trials, self.model = controller, trials, model
        super().__init__("tuned", what, remedy, scenario=scenario, description=description)


class WeightsMismatch(ConfigError):
    """Shipped trained weights do not belong to the current arm description or scenario."""


class UnreachableTarget(ConfigError):
    """A Cartesian target lies outside the workspace (or on a singular surface)."""


class RunFailed(AmaError, RuntimeError):
    """A run that started was stopped before its end (the reason says why). Exit status 1."""


class RunInterrupted(RunFailed):
    """A run stopped by Ctrl-C or SIGTERM (the backend was stopped first). Exit status 130."""


class SafetyStop(RunFailed):
    """A backend detected a fault and brought the arm to a safe stop (zero torque, disabled).

    Args:
        reason: human-readable cause, e.g. ``"motor 2 silent for 3 periods"``.
        t_s: time of the fault since the start of the run [s], if known.
    """

    def __init__(self, reason: str, t_s: float | None = None):
        self.reason = reason
        self.t_s = t_s
        at = f" at t = {t_s:.3f} s" if t_s is not None else ""
        super().__init__(f"safety stop{at}: {reason}")
