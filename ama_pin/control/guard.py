"""The QP-failure policy for runs on hardware: N consecutive failed QPs stop the arm.

A controller whose QP fails returns a safe fallback torque (``ControlOutput.qp_failed``); one
failure is tolerated, but a controller that keeps failing is flying blind. Wrap it::

    controller = QpFailureGuard(make_controller("mpc", ...), max_consecutive=3)

and ``run_closed_loop`` turns the :class:`~ama_pin.core.errors.SafetyStop` it raises into a safe stop.
"""

from __future__ import annotations

from ama_pin.core.protocols import ControlOutput
from ama_pin.core.errors import SafetyStop


class QpFailureGuard:
    """A controller wrapper that raises SafetyStop after ``max_consecutive`` failed QPs in a row.

    Args:
        controller: the wrapped controller.
        max_consecutive: consecutive ``qp_failed`` steps that stop the run (≥ 1).
    """

    def __init__(self, controller, max_consecutive: int = 3):
        if max_consecutive < 1:
            raise ValueError(f"max_consecutive must be ≥ 1, got {max_consecutive}")
        self.controller = controller
        self.max_consecutive = max_consecutive
        self.name = controller.name
        self._failed_in_a_row = 0

    def reset(self, reference, meas, tau_prev_nm) -> None:
        self._failed_in_a_row = 0
        self.controller.reset(reference, meas, tau_prev_nm)

    def step(self, k: int, meas) -> ControlOutput:
        out = self.controller.step(k, meas)
        self._failed_in_a_row = self._failed_in_a_row + 1 if out.qp_failed else 0
        if self._failed_in_a_row >= self.max_consecutive:
            raise SafetyStop(f"QP failed {self._failed_in_a_row} control steps in a row "
                             f"(step {k}, controller {self.name})", meas.t_s)
        return out
