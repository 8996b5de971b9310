"""Regenerate every shipped weights file from the current code and its defaults: one command.

    python -m apps.ship_weights              # retrain, write ama_pin/data/ik_weights.npz and
                                             # every ama_pin/data/compensator_<name>.npz
    python -m apps.ship_weights --check      # retrain into a temporary folder and compare byte
                                             # for byte with the shipped files (exit 1 on a difference)
    python -m apps.ship_weights --only ik,standard --out /tmp/w   # some files, elsewhere

What it trains, in this order, each file in a fresh process of its own and with single-threaded
BLAS throughout (``limit_blas_threads(1)``), so that the bytes depend only on the code, the
seeds, the defaults and the platform:

1. the IK networks: ``train_rbf_ik(arm, TrainSettings())`` — the ``ama train-ik`` defaults
   ((ρ, z) input, sample seed 0) — written first, so that the compensators' episodes plan their
   references with them;
2. for every built-in scenario whose ``[controller] compensator`` names itself (the others borrow
   a compensator: ``stress`` uses ``standard``'s): ``train_compensator`` with the
   ``ama train-comp`` defaults (training seeds 100–109, :data:`DEFAULT_ROUNDS` rounds from plain
   MPC, fit window :data:`DEFAULT_WINDOW`); then the same for the rate variants of
   :data:`RATE_VARIANTS` (the scenario at another control period, its settings carried there by
   ``for_control_period``: ``compensator_standard-500hz.npz``, ``compensator_standard-1000hz.npz``,
   the files the bench's 500 Hz and 1 kHz runs find);
3. a validation of each compensator on the selection seeds 50–59 (MPC + RBF on its scenario),
   written into its metadata beside the seed plan (training, selection, measured and held-out
   seeds, disjoint). Nothing here runs a measured (0–2) or held-out (200–219) seed.

Each file's metadata also record the platform it was built on (:func:`arithmetic_platform`:
CPU and SIMD flags, numpy's dispatch, the bundled OpenBLAS builds, library versions): on an
equal platform a rebuild gives the same bytes; on another, ``--check`` says so beside a
difference, which is then one of rounding (the tolerance in docs/simulation.md).

The library never writes into the package on its own (``ama train-ik`` / ``ama train-comp`` write
to the user cache unless told otherwise); this app is the deliberate retraining of the shipped
files. Timing fields (training wall time) are left out of the metadata, so that two runs of the
command give the same bytes. Exit status: 0 done / identical, 1 a difference (``--check``),
2 bad arguments.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.metadata
import os
import platform
import sys
import tempfile
from pathlib import Path

import numpy as np

from ama_pin.bench.machine import cpuinfo, numpy_simd
from ama_pin.control.factory import default_settings
from ama_pin.control.kernel_module import KERNELS_DIR_ENV
from ama_pin.core.cache import save_learned
from ama_pin.core.errors import AmaError, ConfigError
from ama_pin.core.progress import progress
from ama_pin.core.resources import PACKAGE_DATA, cache_subdir, shipped_weights_path
from ama_pin.core.threads import limit_blas_threads
from ama_pin.model.robot import load_arm
from ama_pin.planning.ik.store import ik_key
from ama_pin.planning.ik.training import TrainSettings, train_rbf_ik
from ama_pin.experiment.assemble import run_scenario
from ama_pin.experiment.scenario import builtin_scenarios, load_scenario
from ama_pin.experiment.setup import resolve_settings
from ama_pin.experiment.compensators import compensator_key, compensator_path
from ama_pin.experiment.compensators import (
    DEFAULT_ROUNDS,
    DEFAULT_TRAINING_SEEDS,
    DEFAULT_WINDOW,
    HELD_OUT_SEEDS,
    MEASURED_SEEDS,
    SELECTION_SEEDS,
    train_compensator,
)

IK_FILE = "ik_weights.npz"
GENERATED_BY = "python -m apps.ship_weights"
SEED_PLAN = {"training": DEFAULT_TRAINING_SEEDS, "selection": SELECTION_SEEDS,
             "measured": MEASURED_SEEDS, "held_out": HELD_OUT_SEEDS}
"""The seeds of every stage, disjoint (checked at import), written into the metadata."""
VALIDATION_CONTROLLER = "mpc+rbf"

_all = [s for seeds in SEED_PLAN.values() for s in seeds]
if len(_all) != len(set(_all)):  # pragma: no cover - a constant, checked once
    raise RuntimeError(f"the seed plan overlaps: {SEED_PLAN}")


@dataclasses.dataclass(frozen=True)
class ShipConfig:
    """What the command trains (the defaults: the shipped files).

    Attributes:
        ik_settings: settings of the IK training.
        training_seeds, rounds, window: the compensator recipe.
        selection_seeds: validation seeds of each compensator.
        duration_s: shorten every scenario to this duration (None: as built in; tests only).
    """

    ik_settings: TrainSettings = TrainSettings()
    training_seeds: tuple[int, ...] = DEFAULT_TRAINING_SEEDS
    rounds: int = DEFAULT_ROUNDS
    window: int | None = DEFAULT_WINDOW
    selection_seeds: tuple[int, ...] = SELECTION_SEEDS
    duration_s: float | None = None


RATE_VARIANTS = {"standard": (0.002, 0.001)}
"""Built-in scenarios whose compensator also ships at other control periods [s] (500 Hz and
1 kHz: the bench's rate runs; without them a fresh cache trains them first, ~10–30 min)."""


def compensator_scenarios() -> list[str]:
    """Built-in scenarios that own their compensator (``[controller] compensator`` = own name):
    the files this command regenerates, every shipped compensator (the other built-ins borrow
    one of them)."""
    return [n for n in builtin_scenarios() if load_scenario(n).controller.compensator == n]


def variant_name(name: str, control_period_s: float) -> str:
    """The part name of built-in ``name``'s compensator at another control period [s] (its
    file's stem after ``compensator_``: ``standard-500hz``)."""
    return compensator_path(name, control_period_s).stem.removeprefix("compensator_")


def compensator_parts() -> dict[str, tuple[str, float | None]]:
    """{part name: (built-in scenario, control period [s] or None for its own)} of every
    shipped compensator, the scenarios' own first, then the rate variants."""
    own = {n: (n, None) for n in compensator_scenarios()}
    return {**own, **{variant_name(n, p): (n, p) for n, periods in RATE_VARIANTS.items()
                      for p in periods if n in own}}


def shipped_files() -> list[str]:
    """File names of every shipped weights file this command regenerates."""
    return [IK_FILE] + [compensator_path(*spec).name for spec in compensator_parts().values()]


ARITHMETIC_LIBRARIES = ("numpy", "scipy", "pin", "proxsuite", "numba", "llvmlite")
"""Distributions whose version decides the last bits of a training (absent ones are named so)."""
ARITHMETIC_ENV = ("OPENBLAS_CORETYPE", "NPY_DISABLE_CPU_FEATURES", "NPY_ENABLE_CPU_FEATURES")
"""Environment variables that change which SIMD kernels numpy and OpenBLAS run."""


def arithmetic_platform() -> dict:
    """What the bytes of a training depend on besides the code, the seeds and the settings: the
    CPU (its model and SIMD flags choose OpenBLAS's kernels, numpy's dispatch and the compiled
    control step's vector width), numpy's SIMD dispatch, the Python and library versions and
    the environment variables that override the kernel choice (JSON-able; no load, no time).

    Two trainings on equal platforms give the same bytes (tests/apps/test_ship_weights.py);
    on different ones, the tolerance of docs/simulation.md applies."""
    versions = {}
    for dist in ARITHMETIC_LIBRARIES:
        try:
            versions[dist] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            versions[dist] = None
    return {"python": platform.python_version(), "machine": platform.machine(),
            "cpu": cpuinfo(), "numpy_simd": numpy_simd().get("found", []),
            "versions": versions, "blas": _blas_builds(),
            "env": {k: os.environ[k] for k in ARITHMETIC_ENV if k in os.environ}}


def _blas_builds() -> dict:
    """The BLAS that numpy and scipy were built with (their wheels each bundle an OpenBLAS)."""
    import scipy

    out = {}
    for name, module in (("numpy", np), ("scipy", scipy)):
        try:
            blas = module.show_config(mode="dicts")["Build Dependencies"]["blas"]
        except (TypeError, KeyError):       # an old release without the dict mode
            blas = {}
        out[name] = blas.get("openblas configuration") or blas.get("name")
    return out


def _without_timing(obj):
    """``obj`` without its wall-time fields (``seconds``): they differ from run to run."""
    if isinstance(obj, dict):
        return {k: _without_timing(v) for k, v in obj.items() if k != "seconds"}
    return obj


def _scenario(part: str, config: ShipConfig):
    name, period = compensator_parts()[part]
    scenario = load_scenario(name)
    if period is not None:
        scenario = dataclasses.replace(scenario, control_period_s=period)
    if config.duration_s is not None:
        scenario = dataclasses.replace(scenario, reference=dataclasses.replace(
            scenario.reference, duration_s=config.duration_s))
    return scenario


def train_ik(path: Path, config: ShipConfig) -> Path:
    """Train the IK networks with ``config.ik_settings`` and write them to ``path``."""
    arm = load_arm()
    ik, _ = train_rbf_ik(arm, config.ik_settings)
    ik.meta = {**_without_timing(ik.meta), "generated_by": GENERATED_BY,
               "platform": arithmetic_platform()}
    return save_learned(path, ik_key(arm.description), ik.save)


def train_shipped_compensator(part: str, path: Path, config: ShipConfig, on_episode=None) -> Path:
    """Train the compensator ``part`` (a built-in scenario's name or a rate variant,
    :func:`compensator_parts`) by the recipe, validate it on the selection seeds, write it (with
    the seed plan in its metadata) to ``path``."""
    arm = load_arm()
    scenario = _scenario(part, config)
    rounds = config.rounds
    comp, report = train_compensator(scenario.name, config.training_seeds, rounds, save=False,
                                     arm=arm, on_episode=on_episode, scenario=scenario,
                                     window=config.window)
    rms = [run_scenario(scenario, VALIDATION_CONTROLLER, seed, arm=arm,
                        compensator=comp).metrics["rms_cartesian_m"]
           for seed in config.selection_seeds]
    meta = {**comp.meta, "generated_by": GENERATED_BY, "platform": arithmetic_platform(),
            "seed_plan": {k: list(v) for k, v in SEED_PLAN.items()},
            "recipe": {"training_seeds": list(config.training_seeds), "rounds": rounds,
                       "window": config.window, "bootstrap": False,
                       "start": "plain MPC (round 1), MPC + RBF with the previous weights after",
                       "compensator_settings": dataclasses.asdict(
                           default_settings(arm).compensator)},
            "validation": {"controller": VALIDATION_CONTROLLER,
                           "seeds": list(config.selection_seeds),
                           "rms_cartesian_m": [float(r) for r in rms],
                           "rms_cartesian_m_mean": float(np.mean(rms)),
                           "rms_cartesian_m_worst": float(np.max(rms))},
            "episodes": [{k: ep[k] for k in ("round", "seed", "controller", "rms_cartesian_m")}
                         for ep in report.episodes]}
    return save_learned(path, compensator_key(scenario, arm, resolve_settings(scenario, arm)),
                        lambda tmp: comp.save(tmp, meta))


def build(out_dir: Path, config: ShipConfig = ShipConfig(), only=None, quiet: bool = False,
          fresh_process: bool = True) -> list[Path]:
    """Train every shipped file (or those named in ``only``: "ik" or scenario names) into
    ``out_dir``, the IK first; returns the paths written.

    With ``fresh_process`` each file is trained in a fresh interpreter of its own (one at a
    time) with a fixed memory layout — address-space randomisation off (Linux's
    ``ADDR_NO_RANDOMIZE``), ``PYTHONHASHSEED=0``, BLAS loaded single-threaded, a fixed short
    environment, pipes as its streams, its own output folder — so that its bytes depend on the code, the
    settings and the platform only. Measured (the shortened standard recipe of the tests, 4 + 4
    fresh processes): with randomisation on, two different results (3 : 1, ~1e-11 apart); off,
    4 of 4 identical. The addresses decide the arrays' alignment, and some vectorised sum on the
    run path follows it in its last bits. ``fresh_process=False`` trains in this process."""
    names = list(compensator_parts())
    wanted = set(only) if only else {"ik", *names}
    unknown = wanted - {"ik", *names}
    if unknown:
        raise ConfigError("--only", f"unknown {sorted(unknown)}; expected ik or one of "
                          f"{', '.join(names)}", "argument")
    parts = (["ik"] if "ik" in wanted else []) + [n for n in names if n in wanted]
    out_dir = Path(out_dir)
    train = build_part if not fresh_process else _build_part_in_fresh_process
    # in order: the compensators plan on the IK written before them
    return [train(part, out_dir, config, quiet) for part in parts]


_KEPT_ENV = ("PATH", "HOME", "TMPDIR", "LANG", "LC_ALL", *ARITHMETIC_ENV)
"""The only variables a training process inherits, besides the compiled kernels' folder (its
environment is part of its memory layout: the same command from a caller with a longer
environment gave other last bits, ~1.5e-11; a test's private cache folder, 2.3e-10). The user
cache is not among them: the shipped files' trainings read the package's IK and write nothing
there."""
_CHILD_ENV = {"PYTHONHASHSEED": "0", "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
              "MKL_NUM_THREADS": "1"}
"""A training process's fixed environment: the hash seed, and BLAS loaded single-threaded (the
thread count a library is loaded with changes the memory layout, even when the training then
runs on one thread: 2 threads at load gave other last bits)."""
ADDR_NO_RANDOMIZE = 0x0040000
"""Linux personality flag: no address-space layout randomisation (kept across ``exec``)."""


def _no_address_randomisation() -> None:
    """In a child before ``exec``: turn address randomisation off where Linux allows it (else,
    e.g. on another system, nothing: the layout then varies and so may the last bits)."""
    import ctypes

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        current = libc.personality(0xFFFFFFFF)
        if current != -1:
            libc.personality(current | ADDR_NO_RANDOMIZE)
    except (OSError, AttributeError):
        pass


_PART_MAIN = ("import pickle, sys, tempfile\n"
              "from apps.ship_weights import build_part, ship_config\n"
              "part, config, quiet = pickle.load(sys.stdin.buffer)\n"
              "out = tempfile.mkdtemp(prefix='ama-ship-part-')\n"
              "print(build_part(part, out, ship_config(config), quiet))")


def ship_config(fields: dict) -> ShipConfig:
    """A :class:`ShipConfig` from ``dataclasses.asdict`` of one (how it reaches a training
    process: plain values, whatever module the caller's class was defined in)."""
    return ShipConfig(**{**fields, "ik_settings": TrainSettings(**fields["ik_settings"])})


def _build_part_in_fresh_process(part: str, out_dir: Path, config: ShipConfig,
                                 quiet: bool) -> Path:
    """:func:`build_part` in a fresh interpreter with a fixed memory layout (see :func:`build`;
    its progress on this process's stderr)."""
    import pickle
    import subprocess

    import shutil

    root = Path(__file__).resolve().parents[1]
    env = {**{k: os.environ[k] for k in _KEPT_ENV if k in os.environ}, **_CHILD_ENV,
           "PYTHONPATH": str(root),
           KERNELS_DIR_ENV: os.environ.get(KERNELS_DIR_ENV) or str(cache_subdir("kernels"))}
    # nothing of the caller's (its folders, its cache) reaches the process before it has
    # trained: it writes into a temporary folder of its own, moved into out_dir here
    # its three streams are pipes whoever calls (a terminal, a file or a test's capture would
    # give its buffers other sizes); its messages are passed on as they come
    child = subprocess.Popen([sys.executable, "-c", _PART_MAIN], env=env, cwd=root,
                             stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, preexec_fn=_no_address_randomisation)
    child.stdin.write(pickle.dumps((part, dataclasses.asdict(config), quiet)))
    child.stdin.close()
    for chunk in iter(lambda: child.stderr.read1(4096), b""):
        sys.stderr.write(chunk.decode(errors="replace"))
        sys.stderr.flush()
    out = child.stdout.read().decode()
    if child.wait() != 0:
        raise RuntimeError(f"training {part!r} failed in its process (exit {child.returncode}; "
                           "its messages are above)")
    made = Path(out.strip().splitlines()[-1])
    out_dir.mkdir(parents=True, exist_ok=True)
    target = Path(shutil.move(str(made), str(Path(out_dir) / made.name)))
    shutil.rmtree(made.parent, ignore_errors=True)
    if not quiet:
        print(f"moved to {target}", file=sys.stderr)
    return target


def build_part(part: str, out_dir: Path, config: ShipConfig, quiet: bool = False) -> Path:
    """Train one file ("ik" or a scenario's compensator) into ``out_dir`` in this process,
    BLAS single-threaded; returns its path."""
    n_episodes = len(config.training_seeds) * config.rounds + len(config.selection_seeds)
    with limit_blas_threads(1):
        if part == "ik":
            path = train_ik(Path(out_dir) / IK_FILE, config)
        else:
            with progress(total=len(config.training_seeds) * config.rounds,
                          desc=f"compensator {part} (+{len(config.selection_seeds)} validation "
                          f"runs; {n_episodes} in all)", quiet=quiet) as bar:
                name = compensator_path(*compensator_parts()[part]).name
                path = train_shipped_compensator(part, Path(out_dir) / name, config,
                                                 on_episode=lambda ep: bar.update(1))
    if not quiet:
        print(f"wrote {path}", file=sys.stderr)
    return path


def compare(new_dir: Path, old_dir: Path, names) -> dict[str, str]:
    """{file: "identical" | "differs: …" | "missing"} of ``names`` in the two folders."""
    out = {}
    for name in names:
        new, old = Path(new_dir) / name, Path(old_dir) / name
        if not old.is_file() or not new.is_file():
            out[name] = "missing"
        elif new.read_bytes() == old.read_bytes():
            out[name] = "identical"
        else:
            out[name] = "differs: " + _difference(new, old)
    return out


def _difference(new: Path, old: Path) -> str:
    """Which arrays of two npz files differ (and by how much)."""
    with np.load(new) as a, np.load(old) as b:
        keys = sorted(set(a.files) | set(b.files))
        parts = []
        for k in keys:
            if k not in a.files or k not in b.files:
                parts.append(f"{k} only in one")
            elif a[k].dtype.kind == "f" and a[k].shape == b[k].shape:
                d = float(np.max(np.abs(a[k] - b[k]))) if a[k].size else 0.0
                if d or a[k].tobytes() != b[k].tobytes():
                    parts.append(f"{k} max |Δ| {d:.3g}")
            elif a[k].shape != b[k].shape or a[k].tobytes() != b[k].tobytes():
                parts.append(f"{k}")
    return ", ".join(parts) or "archive bytes only"


def recorded_platform(path: Path) -> dict | None:
    """The platform recorded in a weights file's metadata (None: not recorded)."""
    import json

    with np.load(path, allow_pickle=False) as data:
        key = "meta_json" if "meta_json" in data.files else "meta"
        return json.loads(str(data[key])).get("platform") if key in data.files else None


def platform_note(shipped: Path, verdict: str) -> str:
    """For a file that differs: whether the ``shipped`` one was built on this platform (then
    the code changed: its arithmetic, or the allocations before a QP solve, whose memory layout
    moves ProxQP's last bits) or on another (then rounding differences are expected)."""
    if not verdict.startswith("differs"):
        return ""
    recorded = recorded_platform(shipped)
    if recorded is None:
        return " (no platform recorded in the shipped file: the code's or the platform's)"
    if recorded == arithmetic_platform():
        return (" (built on this platform: the code changed its arithmetic, or the heap layout "
                "that ProxQP's last bits follow, docs/simulation.md)")
    return (" (built on another platform or library versions: rounding differences are "
            "expected, docs/simulation.md)")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--check", action="store_true",
                        help="retrain into a temporary folder and compare byte for byte with "
                        "the shipped files; write nothing")
    parser.add_argument("--only", default="", help="comma-separated: ik and/or scenario names")
    parser.add_argument("--out", default=None,
                        help=f"folder to write into (default the package's {PACKAGE_DATA})")
    parser.add_argument("--quiet", action="store_true", help="no progress bars")
    args = parser.parse_args(argv)
    only = [s for s in args.only.split(",") if s] or None
    try:
        if args.check:
            with tempfile.TemporaryDirectory(prefix="ama-ship-weights-") as tmp:
                written = build(Path(tmp), only=only, quiet=args.quiet)
                result = compare(Path(tmp), shipped_weights_path(IK_FILE).parent,
                                 [p.name for p in written])
            for name, verdict in result.items():
                print(f"{name}: {verdict}"
                      f"{platform_note(shipped_weights_path(name), verdict)}")
            return 0 if all(v == "identical" for v in result.values()) else 1
        out = Path(args.out) if args.out else PACKAGE_DATA
        build(out, only=only, quiet=args.quiet)
    except AmaError as exc:
        print(f"ship_weights: {exc}", file=sys.stderr)
        return 2 if isinstance(exc, ValueError) else 1
    return 0


__all__ = ["ShipConfig", "SEED_PLAN", "RATE_VARIANTS", "arithmetic_platform", "build",
           "build_part", "compare", "compensator_parts", "compensator_scenarios", "variant_name", "platform_note", "recorded_platform", "shipped_files", "main"]

if __name__ == "__main__":
    sys.exit(main())
