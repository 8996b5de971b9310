"""Benchmark the multi-module RBF IK and write docs/results/ik_benchmark.json.

    python -m apps.ik_benchmark [--targets 10000] [--seed 0] [--out docs/results/ik_benchmark.json]

Also runs the geometric-error demonstration (online RLS update on a perturbed arm).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

# one BLAS thread (set before numpy loads): on the shared 2-core machine a second BLAS thread per
# process only contends with the other sessions' work; the timings are of the single-threaded path
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from ama_pin.core.io import to_jsonable
from ama_pin.model.robot import load_arm
from ama_pin.core.io import write_text_atomic
from ama_pin.bench.ik import benchmark_ik
from ama_pin.planning.ik.online import geometric_error_demo
from ama_pin.planning.ik.rbf_ik import load_rbf_ik

ROOT = Path(__file__).resolve().parent.parent


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--targets", type=int, default=10000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default=str(ROOT / "docs" / "results" / "ik_benchmark.json"))
    args = parser.parse_args(argv)
    arm = load_arm()
    ik = load_rbf_ik(arm)
    load_before = os.getloadavg()
    result = benchmark_ik(args.targets, args.seed, arm=arm, ik=ik)
    result["machine"] = {"cpus": os.cpu_count(), "load_average_1min_before_after":
                         [load_before[0], os.getloadavg()[0]],
                         "OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS")}
    result["geometric_error_demo"] = geometric_error_demo(ik, arm.geometry, seed=args.seed)
    result["weights_table4"] = ik.meta.get("table4")
    text = json.dumps(to_jsonable(result), indent=2) + "\n"
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(Path(args.out), text)
    sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
