"""The sweep engine: same results serially, in processes and on Dask; resume; failures kept."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass

import numpy as np
import pytest

from ama_pin.core.errors import ConfigError
from ama_pin.experiment.sweep import job_id, read_records, run_sweep


@dataclass(frozen=True)
class ToySpec:
    """A seeded toy job: the mean and max of ``n`` standard normal draws."""

    seed: int
    n: int = 1000
    fail: bool = False


def toy_job(spec: ToySpec) -> dict:
    """Seeded statistics; raises on request (to test failure records)."""
    if spec.fail:
        raise ValueError(f"requested failure for seed {spec.seed}")
    x = np.random.default_rng(spec.seed).standard_normal(spec.n)
    return {"seed": spec.seed, "mean": float(x.mean()), "max": float(x.max())}


def _expected(spec: ToySpec) -> dict:
    x = np.random.default_rng(spec.seed).standard_normal(spec.n)
    return {"seed": spec.seed, "mean": float(x.mean()), "max": float(x.max())}


SPECS = [ToySpec(seed=s) for s in range(6)]


def test_serial_results_match_direct_computation(tmp_path):
    """Each serial record holds exactly what the job function computes for its spec."""
    summary = run_sweep(toy_job, SPECS, out_path=tmp_path / "r.jsonl", workers=0, quiet=True)
    assert summary.mode == "serial" and summary.n_run == len(SPECS)
    assert [r.result for r in summary.records] == [_expected(s) for s in SPECS]
    assert len((tmp_path / "r.jsonl").read_text().splitlines()) == len(SPECS)


def test_process_pool_equals_serial_run_by_run(tmp_path):
    """Two spawn processes give the serial results, run by run, computed outside this process."""
    serial = run_sweep(toy_job, SPECS, workers=0, quiet=True)
    pooled = run_sweep(toy_job, SPECS, out_path=tmp_path / "p.jsonl", workers=2, quiet=True)
    assert [r.result for r in pooled.records] == [r.result for r in serial.records]
    assert [r.job_id for r in pooled.records] == [r.job_id for r in serial.records]
    assert all(int(r.worker.split(":")[1]) != os.getpid() for r in pooled.records)


def test_dask_local_cluster_equals_serial_run_by_run(tmp_path):
    """A LocalCluster (2 worker processes on loopback) gives the serial results, run by run."""
    distributed = pytest.importorskip("dask.distributed")
    serial = run_sweep(toy_job, SPECS, workers=0, quiet=True)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as cluster:
        dask = run_sweep(toy_job, SPECS, out_path=tmp_path / "d.jsonl",
                         scheduler=cluster.scheduler_address, quiet=True)
    assert dask.mode == "dask" and dask.workers == 2
    assert [r.result for r in dask.records] == [r.result for r in serial.records]
    assert all(int(r.worker.split(":")[1]) != os.getpid() for r in dask.records)


def test_resume_after_interruption_redoes_nothing(tmp_path):
    """With a partial JSONL (3 finished lines + a truncated one), only the missing jobs run."""
    path = tmp_path / "r.jsonl"
    run_sweep(toy_job, SPECS[:3], out_path=path, workers=0, quiet=True)
    with open(path, "a") as fh:
        fh.write('{"job_id": "trunc')  # a write cut short by the interruption
    summary = run_sweep(toy_job, SPECS, out_path=path, workers=0, quiet=True)
    assert summary.n_reused == 3 and summary.n_run == 3
    again = run_sweep(toy_job, SPECS, out_path=path, workers=0, quiet=True)
    assert again.n_run == 0 and again.n_reused == len(SPECS)
    assert [r.result for r in again.records] == [_expected(s) for s in SPECS]
    assert set(read_records(path)) == {job_id(toy_job, s) for s in SPECS}


def test_failing_job_is_recorded_with_its_reason(tmp_path):
    """A job that raises is kept as a failed record with its exception text; others still run."""
    specs = [ToySpec(seed=1), ToySpec(seed=2, fail=True), ToySpec(seed=3)]
    path = tmp_path / "f.jsonl"
    summary = run_sweep(toy_job, specs, out_path=path, workers=2, quiet=True)
    assert summary.n_failed == 1
    bad = summary.records[1]
    assert bad.status == "failed" and bad.result is None
    assert "ValueError: requested failure for seed 2" in bad.error
    lines = [json.loads(line) for line in path.read_text().splitlines()]
    assert sorted(line["status"] for line in lines) == ["failed", "ok", "ok"]
    rerun = run_sweep(toy_job, specs, out_path=path, workers=0, quiet=True, retry_failed=True)
    assert rerun.n_run == 1 and rerun.n_failed == 1


def test_job_id_is_stable_and_spec_sensitive():
    """Equal specs give equal ids; any change of the spec changes the id."""
    assert job_id(toy_job, ToySpec(seed=1)) == job_id(toy_job, ToySpec(seed=1))
    assert job_id(toy_job, ToySpec(seed=1)) != job_id(toy_job, ToySpec(seed=1, n=999))


def test_nested_function_is_rejected():
    """A job function that other processes cannot find by name is refused up front."""
    def local(spec):
        return {}

    with pytest.raises(ConfigError, match="module-level"):
        run_sweep(local, SPECS, workers=0, quiet=True)


def blas_env_job(spec: ToySpec) -> dict:
    """The worker's BLAS thread settings."""
    return {k: os.environ.get(k) for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS")}


def test_pool_workers_run_single_threaded_blas():
    """Pool workers get one BLAS thread each (like Dask's nanny); this process is unchanged."""
    before = dict(os.environ)
    summary = run_sweep(blas_env_job, [ToySpec(seed=s) for s in range(3)], workers=2, quiet=True)
    assert all(r.result == {"OMP_NUM_THREADS": before.get("OMP_NUM_THREADS", "1"),
                            "OPENBLAS_NUM_THREADS": before.get("OPENBLAS_NUM_THREADS", "1")}
               for r in summary.records)
    assert dict(os.environ) == before
