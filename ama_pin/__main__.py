"""``python -m ama_pin`` = ``ama``."""

import sys

from ama_pin.cli import main

sys.exit(main())
