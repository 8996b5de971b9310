"""``python -m ama_pin`` = ``ama``.

The interrupt handlers go in before anything heavy is imported: a Ctrl-C or SIGTERM at any
moment, even while numpy or Pinocchio load (or while the handlers themselves are installed),
ends the command with exit status 130 and one line on stderr, never a traceback.
"""

import sys

from ama_pin.core.interrupts import INTERRUPT_EXIT_STATUS, sigterm_as_interrupt

try:
    with sigterm_as_interrupt():
        from ama_pin.cli import main

        status = main()
except KeyboardInterrupt:
    print("ama: interrupted", file=sys.stderr)
    status = INTERRUPT_EXIT_STATUS
sys.exit(status)
