"""Follow one ``ama run`` call by call and count how often it changes rooms.

    python -m apps.trace_rooms [--scenario standard] [--controller mpc+rbf] [--json]

Every Python call and return inside ``ama_pin`` is seen through :func:`sys.setprofile`. The
stack of library modules (consecutive frames of one module collapsed) changes when a call enters
another module or a return leaves one; each distinct change (the module stack before and after)
is counted once (calls made while a module is being imported are left out), so the thousands of identical control steps count as one pass through the loop
while a value derived twice along two different paths counts twice. Over those changes:

- **hops**: calls into another module;
- **climbs**: returns from a module of a lower layer into one of a higher layer (the layers of
  tests/test_layers.py; modules of one package share a layer);
- **returns**: entries (by call or by return) into a module that the run had already entered and
  left before;
- **entries** per module: how often the run came into it;
- **re-entries**: calls into a module that the run had entered and then left for good (it was
  no longer on the stack): a part derived, put down, and derived again;
- **zigzags**: climbs followed at once by a call down again from the module climbed into.

With ``--packages`` a room is a package (``ama_pin.control``) rather than a module. With
``--top`` only the top of the house is followed (the modules of the layers above ``sim/`` and
``hardware/``: the run's own machinery); calls into the lower layers are not rooms then.

The run writes its outputs (no figures) into a temporary folder and ends with ``metrics.json``.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import sys
import tempfile
from collections import Counter
from pathlib import Path

import ama_pin

PACKAGE = Path(ama_pin.__file__).resolve().parent

# Layer of each package (lowest first; tests/test_layers.py); the package itself sits on top.
LAYERS = {"core": 0, "model": 1, "planning": 2, "control": 2, "sim": 3, "hardware": 3,
          "records": 4, "learned": 4, "experiment": 5, "viz": 6, "bench": 7, "cli": 8}

# The modules of the former ``runs/`` package, on the floor of the room each one moved to, so that
# a tree from before the move is counted on the same floors as one after it.
FORMER_RUNS = {"outputs": "records", "mcap_log": "records", "log_channels": "records",
               "identify": "learned", "bench_can": "bench", "bench_control": "bench",
               "bench_ik": "bench", "bench_peers": "bench"}

TOP_LAYER = 4
"""The lowest layer of the top of the house (records, learned, experiment, viz, bench, cli)."""


def module_of(filename: str) -> str | None:
    """The ``ama_pin`` module a code object's file belongs to (None outside the library)."""
    if not filename.startswith(str(PACKAGE)) or not filename.endswith(".py"):
        return None
    rel = Path(filename).relative_to(PACKAGE.parent)
    parts = list(rel.with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def layer_of(module: str) -> int:
    """The layer of a module (its package's; the top level above all)."""
    parts = module.split(".")
    if len(parts) < 2:
        return max(LAYERS.values()) + 1
    if parts[1] == "runs":
        return LAYERS[FORMER_RUNS.get(parts[2] if len(parts) > 2 else "", "experiment")]
    return LAYERS.get(parts[1], max(LAYERS.values()) + 1)


class RoomTracer:
    """Collects the distinct changes of the library's module stack (see the module docstring)."""

    def __init__(self, packages: bool = False, top: bool = False) -> None:
        self.packages = packages  # rooms are packages (``ama_pin.runs``), not modules
        self.top = top  # only the top of the house is seen (the layers above sim/hardware)
        self.stack: list[str] = []  # one entry per library frame (modules, uncollapsed)
        self.seen: set[tuple[tuple[str, ...], tuple[str, ...]]] = set()
        self.hops = 0
        self.climbs = 0
        self.returns = 0
        self.entries: Counter[str] = Counter()
        self.left: set[str] = set()
        self.current: str | None = None
        self.path: list[str] = []
        self.importing = 0  # depth of module bodies being executed (imports are not counted)
        self.reentries = 0
        self.zigzags = 0
        self.visited: set[str] = set()
        self._climbed_into: str | None = None

    @staticmethod
    def _collapsed(stack: list[str]) -> tuple[str, ...]:
        out: list[str] = []
        for m in stack:
            if not out or out[-1] != m:
                out.append(m)
        return tuple(out)

    def _moved(self, before: tuple[str, ...], after: tuple[str, ...], is_call: bool) -> None:
        old = before[-1] if before else None
        new = after[-1] if after else None
        if old == new or new is None:
            return
        key = (before, after)
        if key in self.seen:
            return
        self.seen.add(key)
        if old is not None:
            self.left.add(old)
        if is_call:
            self.hops += 1
            if new in self.visited and new not in before:
                self.reentries += 1   # entered, left for good, and called into again
            if old is not None and old == self._climbed_into:
                self.zigzags += 1     # climbed back up to this module, now down again
            self._climbed_into = None
        elif old is not None and layer_of(new) > layer_of(old):
            self.climbs += 1
            self._climbed_into = new
        else:
            self._climbed_into = None
        self.visited.add(new)
        if new in self.left:
            self.returns += 1
        self.entries[new] += 1
        self.path.append(new)

    def __call__(self, frame, event, arg):
        if event not in ("call", "return"):
            return
        if frame.f_code.co_name == "<module>":  # a module being imported: not the run's calls
            self.importing += 1 if event == "call" else -1
            return
        module = module_of(frame.f_code.co_filename)
        if module is None or self.importing or (self.top and layer_of(module) < TOP_LAYER):
            return
        if self.packages:
            module = ".".join(module.split(".")[:2])
        before = self._collapsed(self.stack)
        if event == "call":
            self.stack.append(module)
            self._moved(before, self._collapsed(self.stack), True)
        elif self.stack:
            self.stack.pop()
            self._moved(before, self._collapsed(self.stack), False)

    def summary(self) -> dict:
        """The counts as a plain dict."""
        return {"modules": len(self.entries), "hops": self.hops, "climbs": self.climbs,
                "returns": self.returns, "reentries": self.reentries, "zigzags": self.zigzags,
                "entries": dict(self.entries.most_common())}


def trace_run(argv: list[str], packages: bool = False, top: bool = False) -> dict:
    """Trace ``ama run`` with ``argv`` (outputs into a temporary folder, no figures); rooms are
    modules, or packages when ``packages``; only the top of the house when ``top``."""
    from ama_pin.cli import main

    with tempfile.TemporaryDirectory() as tmp:
        tracer = RoomTracer(packages, top)
        with contextlib.redirect_stdout(io.StringIO()):
            sys.setprofile(tracer)
            try:
                status = main(["run", *argv, "--no-figures", "--json", "--out", f"{tmp}/out"])
            finally:
                sys.setprofile(None)
        if status != 0 or not Path(tmp, "out", "metrics.json").is_file():
            raise SystemExit(f"ama run failed (exit {status})")
    return tracer.summary()


def main(argv: list[str] | None = None) -> int:
    """Parse the arguments, trace the run, print the counts."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="standard")
    parser.add_argument("--controller", default="mpc+rbf")
    parser.add_argument("--packages", action="store_true", help="rooms are packages, not modules")
    parser.add_argument("--top", action="store_true",
                        help="follow only the top of the house (layers above sim/hardware)")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    out = trace_run(["--scenario", args.scenario, "--controller", args.controller],
                    args.packages, args.top)
    if args.json:
        print(json.dumps(out, indent=1))
    else:
        print(f"modules {out['modules']}, hops {out['hops']}, climbs {out['climbs']}, "
              f"returns to modules already left {out['returns']}, re-entries "
              f"{out['reentries']}, zigzags {out['zigzags']}")
        for module, n in list(out["entries"].items())[:12]:
            print(f"  {n:4d}  {module}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
