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
                   └─► control ──┴─► sim | hardware ──► runs ──► viz ──► cli
                                                         (apps/ sits on top and is never imported)

| layer | what lives there | may import |
|---|---|---|
| `core/` | errors, strict TOML reading, the layer contracts (`JointReference`, `Measurement`, `Controller`, `Backend`, pose sources), atomic files, where files live (package data, user cache), the artifact cache, progress bars, signals, BLAS threads, the RBF network | nothing of ama-pin |
| `model/` | arm description → URDF → Pinocchio; kinematics; full, nominal and identified dynamics; the drone with the arm beneath it; identification | core |
| `planning/` | the upper layer: Bézier paths, singular lines, IK (closed form, RBF modules, refinement), joint references, world-fixed references, excitation trajectories | core, model |
| `control/` | the lower layer: MPC (Python and compiled steps), offset-free MPC, PID, RBF compensator, CTC, observers, base-pose estimation and feed-forward | core, model |
| `sim/`, `hardware/` | the two backends: the Pinocchio plant under the drone; the CAN motors (transport, routing, safety state machine, emulator) — neither imports what drives it | core, model, planning/control |
| `runs/` | experiments: scenarios, the loop, the runner that takes any backend, metrics, outputs, weights store, training, identification, sweeps, benchmarks, logs | all below |
| `viz/` | meshcat scene (offline and live), figures, plot page | all below |
| `cli/` | one module per `ama` command, loaded only when that command runs | all below |

`planning` and `control` are peers and never import each other (the joint reference they share is
a `core` protocol); so are `sim` and `hardware` (the motor emulator drives the plant it is handed).
Optional dependencies (python-can, meshcat, numba, crocoddyl, mcap, Playwright) are imported
inside the functions that need them, so the library imports without them.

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
