"""The machine a benchmark ran on: CPU model, ISA flags, cores, load, numpy's SIMD dispatch.

Recorded in every ``ama bench`` report, because the numbers depend on it: numpy's float64
``exp`` is vectorised with AVX-512 only, so the IK batch's float64 path is ~3× slower on an
AVX2 machine; the load says how far wall times are from a quiet machine's.
"""

from __future__ import annotations

import os
import platform
from pathlib import Path

import numpy as np

ISA_FLAGS = ("sse4_2", "avx", "avx2", "fma", "avx512f", "avx512dq", "avx512bw", "avx512vl",
             "avx512_vnni", "amx_tile")
"""The /proc/cpuinfo flags recorded (those that decide which SIMD kernels run)."""


def cpuinfo(text: str | None = None) -> dict:
    """CPU model and the :data:`ISA_FLAGS` present, from /proc/cpuinfo (or ``text``).

    Returns ``{"model": str, "isa_flags": [str], "all_flags_count": int}``; on a system without
    /proc/cpuinfo the model is ``platform.processor()`` and the flags are empty.
    """
    if text is None:
        path = Path("/proc/cpuinfo")
        text = path.read_text(errors="replace") if path.is_file() else ""
    model, flags = "", set()
    for line in text.splitlines():
        key, _, value = line.partition(":")
        key = key.strip()
        if key == "model name" and not model:
            model = value.strip()
        elif key in ("flags", "Features") and not flags:
            flags = set(value.split())
    return {"model": model or platform.processor() or platform.machine(),
            "isa_flags": [f for f in ISA_FLAGS if f in flags], "all_flags_count": len(flags)}


def numpy_simd() -> dict:
    """numpy's SIMD baseline and the extensions it dispatches to on this CPU."""
    try:
        config = np.show_config(mode="dicts")
    except TypeError:                      # numpy < 1.25: no dict mode
        return {}
    simd = config.get("SIMD Extensions", {}) if isinstance(config, dict) else {}
    return {"baseline": list(simd.get("baseline", [])), "found": list(simd.get("found", [])),
            "not_found": list(simd.get("not found", []))}


def machine_record() -> dict:
    """What a benchmark report says about the machine (JSON-able)."""
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    return {"python": platform.python_version(), "machine": platform.machine(),
            "cpu": cpuinfo(), "cpus": os.cpu_count(), "numpy": np.__version__,
            "numpy_simd": numpy_simd(),
            "numpy_disabled_cpu_features": os.environ.get("NPY_DISABLE_CPU_FEATURES", ""),
            "load_average_1_5_15min": [float(x) for x in load]}
