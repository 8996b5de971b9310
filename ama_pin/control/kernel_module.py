"""The compiled kernels as one extension module in the user cache, compiled ahead of time.

:mod:`ama_pin.control._kernel_src`'s functions are compiled once per machine by ``numba.pycc``
(numba's ahead-of-time compiler, for this CPU, with the fastmath flags of the JIT path) into
``<user cache>/kernels/<key>/ama_pin_kernels*.so``. Importing that module takes well under a
millisecond and needs neither numba nor llvmlite, so a process that runs the compiled step pays
nothing for it at start-up (numba's own import and cache load are ~0.3–0.45 s). The key is a hash
of the kernels' source and signatures, the Python, numpy and numba versions and the CPU's model
and flags: a new version of any of them builds a new module beside the old one.

The build needs numba and a C compiler (``cc``, for the module's small C wrapper; numba compiles
the kernels themselves). It takes ~10–30 s; concurrent processes (sweep workers) wait on one
file lock and build it once. :func:`load_module` returns None when the module is not built and
cannot be (no numba, no compiler); the caller then uses numba's JIT (:mod:`ama_pin.control.kernels`).
A new build deletes the modules of the other keys (:func:`prune_modules`): the folder holds one
module, not one per past version of the kernels.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import importlib.util
import os
import platform
import shutil
import sys
import tempfile
import types
from functools import lru_cache
from pathlib import Path

from ama_pin.control import _kernel_src
from ama_pin.core.resources import cache_subdir

__all__ = ["MODULE_NAME", "KERNELS_DIR_ENV", "SIGNATURES", "JIT_OPTIONS", "module_key", "module_dir", "find_module",
           "load_module", "build_module", "prune_modules"]

MODULE_NAME = "ama_pin_kernels"
"""The extension module's name."""

JIT_OPTIONS = dict(nogil=True, error_model="numpy", fastmath={"reassoc", "contract", "nsz"})
"""numba options of every kernel: reassociation lets the sums vectorise (results change by
rounding only; no nnan/ninf), numpy's error model (no Python exceptions on a division)."""

_V, _M, _T, _I, _B = "f8[::1]", "f8[:,::1]", "f8[:,:,::1]", "i8[::1]", "b1[::1]"
_BM, _IM = "b1[:,::1]", "i8[:,::1]"
_EST = (f"{_V}, {_V}, f8, {_M}, b1, b1, {_M}, {_V}, {_V}, {_V}, b1, {_M}, {_V}, {_V}, {_M}")
_MPC_TAIL = (f"{_M}, i8, {_V}, {_V}, {_I}, {_I}, {_M}, i8, f8, f8, f8, {_T}, {_T}, {_T}, "
             f"{_M}, {_M}, {_V}, {_V}, {_V}, {_M}, {_V}, {_V}, {_V}, {_B}, {_B}, "
             f"{_V}, {_I}, {_M}, {_I}, {_V}, f8, i8")
_MPC_TAIL_NO_START = _MPC_TAIL.split(", ", 2)[2]     # x_ref and the window's start left out
SIGNATURES = {
    "estimate": (f"void({_V}, {_V}, {_V}, {_V}, b1, {_V}, {_V}, f8, {_M}, b1, b1, {_M}, "
                 f"{_V}, {_V}, {_V}, b1, {_M}, {_V}, {_V}, {_M})"),
    "mpc_step": (f"i8({_V}, {_V}, {_V}, {_V}, b1, b1, b1, {_V}, {_V}, {_M}, {_V}, {_M}, {_M}, "
                 f"{_M}, f8, {_MPC_TAIL})"),
    "control_step": (f"i8({_V}, {_V}, f8, {_V}, {_V}, b1, {_EST}, b1, b1, {_V}, {_V}, "
                     f"{_M}, {_M}, f8, {_MPC_TAIL})"),
    "record_step": (f"void(i8, b1, i8, i8, b1, {_V}, {_V}, {_B}, {_B}, {_M}, {_V}, {_M}, "
                    f"{_BM}, {_IM}, {_I})"),
    "control_step_into": (f"i8(i8, {_V}, {_V}, i8, f8, {_V}, {_V}, b1, {_EST}, b1, b1, {_V}, "
                          f"{_V}, {_M}, {_M}, f8, {_M}, {_MPC_TAIL_NO_START}, {_M}, {_BM}, "
                          f"{_IM}, {_I})"),
    "polish": (f"i8({_M}, {_V}, {_M}, {_V}, {_V}, {_V}, f8, f8, i8, {_V}, {_I}, {_M}, {_I}, "
               f"{_V}, {_V})"),
    "finish": f"void({_V}, b1, {_V}, f8, f8, f8, {_V}, {_V}, {_B}, {_B})",
    "state_estimate": (f"void({_M}, {_T}, f8, f8, {_V}, {_V}, {_V}, {_V}, b1, {_V}, {_M}, "
                       f"{_V}, {_M})"),
}
"""numba signatures of the exported kernels (C-contiguous float64 arrays, int64 indices)."""

HELPERS = ("clip3", "rbf_hidden", "finish", "cholesky_into", "lower_solve", "upper_solve",
           "collect_active", "schur_solve", "w_back", "round_checks_out",
           "active_set_schur", "active_set_lu", "active_set",
           "gram_tile", "gram_vec", "estimate",
           "mpc_step", "control_step", "record_step")
"""Kernels that other kernels call: compiled first, so that the callers resolve them as compiled
functions from the source module's globals."""


@lru_cache(maxsize=1)
def _cpu_id() -> str:
    """The CPU's model name and feature flags (Linux), else what the platform says (read once
    per process)."""
    try:
        lines = Path("/proc/cpuinfo").read_text().splitlines()
    except OSError:
        return platform.processor() or platform.machine()
    want = [ln for ln in lines if ln.startswith(("model name", "flags", "Features"))]
    return "\n".join(dict.fromkeys(want))          # the first core's lines (all cores alike)


@lru_cache(maxsize=None)
def _version(dist: str) -> str:
    """The installed version of distribution ``dist`` ("none"), looked up once per process
    (importlib.metadata scans the path: 0.3 ms warm, tens of ms cold)."""
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return "none"


def module_key() -> str:
    """The hash naming the module: source, signatures, options, versions and CPU (16 hex; the
    versions and the CPU are read once per process, the source on every call)."""
    h = hashlib.sha256()
    for part in (Path(_kernel_src.__file__).read_bytes(), repr(SIGNATURES).encode(),
                 repr({k: sorted(v) if isinstance(v, set) else v
                       for k, v in sorted(JIT_OPTIONS.items())}).encode(), sys.version.encode(),
                 platform.machine().encode(), _version("numpy").encode(),
                 _version("numba").encode(), _cpu_id().encode()):
        h.update(part)
        h.update(b"\0")
    return h.hexdigest()[:16]


KERNELS_DIR_ENV = "AMA_KERNELS_DIR"
"""Environment variable naming another folder for the modules than ``<user cache>/kernels``
(the tests keep their learned parts in a private cache but share the compiled kernels: a module
is named by everything it depends on)."""


def module_dir() -> Path:
    """``<user cache>/kernels/<key>`` (or ``$AMA_KERNELS_DIR/<key>``): this machine's module."""
    override = os.environ.get(KERNELS_DIR_ENV)
    root = Path(override).expanduser() if override else cache_subdir("kernels")
    return root / module_key()


def find_module() -> Path | None:
    """The built module's file, or None."""
    folder = module_dir()
    if not folder.is_dir():
        return None
    found = sorted(p for p in folder.glob(f"{MODULE_NAME}*") if p.suffix in (".so", ".pyd"))
    return found[0] if found else None


def _import(path: Path) -> types.ModuleType:
    spec = importlib.util.spec_from_file_location(MODULE_NAME, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def load_module(build: bool = True) -> types.ModuleType | None:
    """The compiled kernels' module: imported from the cache, built first when missing and
    ``build`` (a note on stderr says so); None when it is missing and cannot be built."""
    path = find_module()
    if path is None and build:
        path = build_module()
    if path is None:
        return None
    try:
        return _import(path)
    except (ImportError, OSError) as exc:      # a damaged file: numba's JIT instead
        print(f"ama: could not import the compiled control step {path} ({exc}); using numba's "
              "JIT (delete the file to rebuild it)", file=sys.stderr, flush=True)
        return None


def _can_build() -> bool:
    return (importlib.util.find_spec("numba") is not None
            and any(shutil.which(c) for c in (os.environ.get("CC", "cc"), "cc", "gcc", "clang")))


def build_module() -> Path | None:
    """Compile the module into :func:`module_dir` (once: a file lock serialises concurrent
    builds, the file appears by an atomic rename); None when numba or a C compiler is missing
    or the build fails (the reason on stderr)."""
    if not _can_build():
        return None
    import fcntl
    folder = module_dir()
    folder.parent.mkdir(parents=True, exist_ok=True)
    with open(folder.parent / f"{folder.name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        found = find_module()
        if found is not None:                      # another process built it meanwhile
            return found
        print(f"ama: compiling the control step once for this machine into {folder} "
              "(~10–30 s)", file=sys.stderr, flush=True)
        try:
            with tempfile.TemporaryDirectory(dir=folder.parent) as tmp:
                built = _compile(Path(tmp))
                folder.mkdir(exist_ok=True)
                target = folder / built.name
                os.replace(built, target)
        except Exception as exc:   # noqa: BLE001 — any build failure: the JIT path runs instead
            print(f"ama: could not compile the control step ahead of time ({exc}); using "
                  "numba's JIT", file=sys.stderr, flush=True)
            return None
    prune_modules()
    return target


def prune_modules() -> list[Path]:
    """Delete the modules of other keys beside :func:`module_dir` (older kernels' source, numba
    or numpy versions: never imported again) with their lock files; the current one stays.
    A module being built meanwhile (its lock held) is left alone. Returns the folders deleted."""
    import fcntl
    current = module_dir()
    removed = []
    for old in sorted(current.parent.iterdir()):
        if old == current or not old.is_dir() or len(old.name) != len(current.name):
            continue
        lock_path = current.parent / f"{old.name}.lock"
        with open(lock_path, "a") as lock:
            try:
                fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:                        # another process is building that key
                continue
            shutil.rmtree(old, ignore_errors=True)
            lock_path.unlink(missing_ok=True)
        removed.append(old)
    return removed


def _compile(out_dir: Path) -> Path:
    """numba.pycc on the kernels: thin exported wrappers around the kernels compiled with
    :data:`JIT_OPTIONS` (pycc's own flags have no fastmath)."""
    import warnings

    import numba
    with warnings.catch_warnings():         # pycc is "pending deprecation" (the JIT stays)
        warnings.simplefilter("ignore", numba.NumbaPendingDeprecationWarning)
        from numba.pycc import CC
    src = _kernel_src
    compiled = {}
    for name in HELPERS:
        func = getattr(src, name)
        func = getattr(func, "py_func", func)
        compiled[name] = numba.njit(**JIT_OPTIONS)(func)
    saved = {name: getattr(src, name) for name in HELPERS}
    try:
        for name, jitted in compiled.items():
            setattr(src, name, jitted)
        cc = CC(MODULE_NAME)
        cc.output_dir = str(out_dir)
        cc.target_cpu = "host"
        cc.verbose = False
        for name, sig in SIGNATURES.items():
            impl = compiled.get(name) or numba.njit(**JIT_OPTIONS)(getattr(src, name))
            cc.export(name, sig)(_wrapper(name, impl))
        cc.compile()
    finally:
        for name, func in saved.items():
            setattr(src, name, func)
    return next(p for p in out_dir.iterdir() if p.name.startswith(MODULE_NAME))


def _wrapper(name: str, impl) -> types.FunctionType:
    """``def name(a0, …, an): return impl(a0, …, an)`` with the kernel's own arity."""
    import inspect
    args = ", ".join(inspect.signature(impl.py_func).parameters)
    scope = {"impl": impl}
    exec(f"def {name}({args}):\n    return impl({args})\n", scope)   # noqa: S102 — fixed text
    return scope[name]
