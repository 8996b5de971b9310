"""Write docs/architecture.md: the layers, what may import what, and every module of the library
in one line (from its docstring). Run from the repository root: ``python -m apps.architecture_doc``.
"""

from __future__ import annotations

import ast
import pathlib

HEAD = '''# Architecture

Data flows one way, and so do the imports (tests/test_layers.py checks every import of the
library, function-local ones included):

    core ──► model ──► planning ─┐
                   └─► control ──┴─► sim | hardware ──► records | learned ──► experiment ──► viz ──► bench ──► cli
                                                         (apps/ sits on top and is never imported)

| layer | what lives there | may import |
|---|---|---|
| `core/` | errors, strict TOML reading, the layer contracts (`JointReference`, `Measurement`, `Controller`, the `Backend` base class, pose sources), atomic files, where files live (package data, user cache, the built-in scenarios), the artifact cache and the one find-or-train policy of every learned part, progress bars, signals, RMS, BLAS threads, the RBF network | nothing of ama-pin |
| `model/` | arm description → URDF → Pinocchio; kinematics; full, nominal and identified dynamics; the drone with the arm beneath it; identification's regressor | core |
| `planning/` | the upper layer: Bézier paths, singular lines, IK (closed form, RBF modules, refinement, their store), joint references, world-fixed references, excitation trajectories | core, model |
| `control/` | the lower layer: MPC (Python and compiled steps), offset-free MPC, PID, RBF compensator, CTC, observers, base-pose estimation and feed-forward | core, model |
| `sim/`, `hardware/` | the backends: the Pinocchio plant under the drone, the shipped mock backend; the CAN motors (transport, routing, safety state machine, emulator) — neither imports what drives it | core, model, planning/control |
| `records/` | the record of a run (`RunLog`) and its file formats: the output folder, the MCAP log and its channels | all below |
| `learned/` | identification of the arm's dynamic parameters from logs | all below |
| `experiment/` | a run: the scenario, the `RunSetup` resolved once (`setup.py`, `assemble.py`), the plant and backend built from the scenario, the loop, the episode, metrics, pacing, sweeps, the compensator's store and training, excitation runs, the equal tuning of every controller and its store (`tuning.py`) | all below |
| `viz/` | meshcat scene (offline and live), figures, plot page | all below |
| `bench/` | the benchmarks of `ama bench` (IK, control, CAN loop, live viewer, peers, MuJoCo), beside the experiment code | all below |
| `cli/` | one module per `ama` command, loaded only when that command runs; the library's errors said as flags | all below |

`planning` and `control` are peers and never import each other (the joint reference they share is
a `core` protocol); so are `sim` and `hardware` (the motor emulator drives the plant it is handed),
and `records` and `learned`. Optional dependencies (python-can, meshcat, numba, crocoddyl, mcap,
Playwright) are imported inside the functions that need them, so the library imports without them.

A run is resolved once: `experiment.assemble.assemble(scenario, controller, seed, …)` finds or
trains the learned parts and `experiment.setup.resolve_setup` returns a frozen `RunSetup`
(settings, dynamics, reference, plant, backend, pose tracker, start torque, compensator, the
controller the loop runs);
`experiment.episode.run_episode(setup)` runs it. `ama run`, `ama excite`, the training, the
benchmarks and the apps all go through it. `python -m apps.trace_rooms` follows one `ama run`
call by call and counts its module hops, climbs back up a layer, returns and re-entries.

### Where the former runs/ modules went

The modules of the package `runs` that this layout replaced, and their homes now:

| before (runs/…) | now |
|---|---|
| scenario.py, loop.py, metrics.py, pacing.py, sweep.py, excite.py | `experiment/` (same names) |
| training.py, weights.py | `experiment/compensators.py` (the compensator as a learned part: key, store, training) |
| episode.py, build.py | `experiment/episode.py` (`run_episode(setup)`) and `experiment/setup.py` (`RunSetup` and the rules that fill it: settings, reference, plant, sensor, backend) |
| runner.py | `experiment/assemble.py` (`assemble`, `prepare_learned_parts`, `run_scenario`) |
| outputs.py, mcap_log.py, log_channels.py | `records/` (same names); `RunLog` and `wrist_trace_m` of the former loop → `records/run_log.py` |
| identify.py | `learned/identify.py` |
| bench_can.py, bench_control.py, bench_ik.py, bench_peers.py; viz's bench_live.py | `bench/can.py`, `bench/control.py`, `bench/ik.py`, `bench/peers.py`; `bench/live_viewer.py` |

## Modules

'''
def main() -> int:
    rows = []
    for p in sorted(pathlib.Path("ama_pin").rglob("*.py")):
        if p.name == "__init__.py" and p.parent.name != "ama_pin":
            continue
        doc = ast.get_docstring(ast.parse(p.read_text())) or ""
        first = " ".join(doc.strip().split("\n\n")[0].split())
        rows.append(f"| `{p.relative_to('ama_pin')}` | {len(p.read_text().splitlines())} | {first} |")
    out = HEAD + "| module | lines | what it is |\n|---|---|---|\n" + "\n".join(rows) + "\n\n(Generated from the modules' docstrings by `python -m apps.architecture_doc`.)\n"
    pathlib.Path("docs/architecture.md").write_text(out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
