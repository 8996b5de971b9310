"""Helper process of the browser tests: play the synthetic run live (not a test module).

Usage: python live_player.py WAIT_FOR_BROWSER_S|none HOLD_S — prints the viewer URL line, then
one JSON line with play_live's result.
"""

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from conftest import make_synthetic_result  # noqa: E402

from ama_pin.viz.scene import play_live  # noqa: E402


def main() -> int:
    wait = None if sys.argv[1] == "none" else float(sys.argv[1])
    info = play_live(make_synthetic_result(elbow_flip=(80, 120)), wait_for_browser_s=wait,
                     hold_s=float(sys.argv[2]),
                     out=lambda text: print(text, flush=True))
    print(json.dumps(info), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
