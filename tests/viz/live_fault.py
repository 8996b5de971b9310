"""Helper process of the live-viewer exit tests: ``ama ARGS...`` with the simulated backend made
to fault (a SafetyStop) at step ``AMA_TEST_FAULT_STEP`` (not a test module)."""

import os
import sys

from ama_pin.cli import main
from ama_pin.core.errors import SafetyStop
from ama_pin.sim.backend import SimBackend

FAULT_STEP = int(os.environ["AMA_TEST_FAULT_STEP"])
_step = SimBackend.step


def faulty_step(self, tau_nm):
    if self._k == FAULT_STEP:
        raise SafetyStop(f"injected fault at step {FAULT_STEP}")
    return _step(self, tau_nm)


SimBackend.step = faulty_step

if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
