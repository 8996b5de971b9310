"""A sweep engine: many independent, seeded jobs, run serially, in processes or on Dask.

A *job* is a job function plus a spec (a picklable dataclass or dict, JSON-able once converted
with :func:`dataclasses.asdict`); the function maps the spec to a JSON-able result dict. Every
job is independent, so where it runs cannot change its result: a seeded job gives the same
result serially, in a local process pool (the default, ``spawn``-safe) and on a Dask cluster.

Results are appended to a JSONL file as they arrive, one line per job, keyed by a stable job id
(a hash of the function's name and the spec). A sweep that was interrupted keeps what finished;
running it again on the same file redoes only what is missing. A job that raises is recorded
with its reason (exception type, message and traceback) — never silently dropped.

The job function travels as a reference (module, name, source file), never as pickled code:
the executing process imports the module, or loads it from its file when the module is not on
its path (apps/ scripts, test files). Only :mod:`ama_pin.experiment.sweep` itself has to be importable on
the workers. On a remote Dask cluster the job function's file must exist at the same path on the
workers (a shared file system), or be part of an installed package.

Example::

    records = run_sweep(my_job, [Spec(seed=s) for s in range(100)], out_path="runs.jsonl")
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import hashlib
import importlib
import importlib.util
import json
import os
import pickle
import socket
import sys
import time
import traceback
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

from ama_pin.core.errors import ConfigError
from ama_pin.core.io import to_jsonable
from ama_pin.core.progress import progress

STATUS_OK = "ok"
STATUS_FAILED = "failed"


@dataclass(frozen=True)
class JobRef:
    """Where a job function lives, so that another process can find it.

    Attributes:
        module: the function's ``__module__``.
        qualname: the function's ``__qualname__`` (a module-level function).
        file: the module's source file, used when ``module`` cannot be imported.
    """

    module: str
    qualname: str
    file: str | None

    @classmethod
    def of(cls, fn: Callable) -> "JobRef":
        """The reference of a module-level function (not a lambda, not a nested function)."""
        qualname = getattr(fn, "__qualname__", "")
        if "<" in qualname or "." in qualname or not qualname:
            raise ConfigError("job_function", f"{fn!r} is not a module-level function; jobs run "
                              "in other processes and must be found there by name", "argument")
        module = sys.modules.get(fn.__module__)
        file = getattr(module, "__file__", None)
        return cls(fn.__module__, qualname, os.path.realpath(file) if file else None)

    def resolve(self) -> Callable:
        """The function, imported by module name or loaded from its file."""
        module = sys.modules.get(self.module)
        if module is None or self._is_other_file(module):
            try:
                module = importlib.import_module(self.module)
            except ImportError:
                module = None
            if module is None or self._is_other_file(module):
                module = self._load_from_file()
        return getattr(module, self.qualname)

    def _is_other_file(self, module) -> bool:
        file = getattr(module, "__file__", None)
        return self.file is not None and (file is None or os.path.realpath(file) != self.file)

    def _load_from_file(self):
        if self.file is None or not os.path.exists(self.file):
            raise ImportError(f"cannot import {self.module!r} and its file {self.file!r} is missing")
        spec = importlib.util.spec_from_file_location(self.module, self.file)
        module = importlib.util.module_from_spec(spec)
        sys.modules[self.module] = module  # so that pickled specs of this module resolve
        spec.loader.exec_module(module)
        return module


@dataclass(frozen=True)
class JobRecord:
    """One finished job, as written to (and read back from) the JSONL file.

    Attributes:
        job_id: stable id: hash of the job function's name and the spec.
        status: ``"ok"`` or ``"failed"``.
        spec: the spec as JSON.
        result: the job's result dict (``None`` when failed).
        error: why it failed: ``"Type: message"`` and the traceback (``None`` when ok).
        wall_s: wall time of the job in its worker [s].
        worker: ``host:pid`` of the process that ran it.
    """

    job_id: str
    status: str
    spec: dict
    result: dict | None
    error: str | None
    wall_s: float
    worker: str

    @property
    def ok(self) -> bool:
        """True when the job returned a result."""
        return self.status == STATUS_OK

    def to_json(self) -> str:
        """One JSON line (no newline)."""
        return json.dumps(to_jsonable(dataclasses.asdict(self)), sort_keys=True)


def spec_to_json(spec: Any) -> dict:
    """A spec (dataclass or dict) as a JSON-able dict."""
    if dataclasses.is_dataclass(spec) and not isinstance(spec, type):
        spec = dataclasses.asdict(spec)
    if not isinstance(spec, dict):
        raise ConfigError("spec", f"expected a dataclass or dict, got {type(spec).__name__}",
                          "argument")
    return to_jsonable(spec)


def job_id(fn: Callable, spec: Any) -> str:
    """Stable id of a job: the same function name and spec give the same id in any process."""
    text = json.dumps({"fn": fn.__qualname__, "spec": spec_to_json(spec)}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def execute_job(ref: JobRef, spec_bytes: bytes, jid: str) -> dict:
    """Run one job (in whatever process this is) and return its record as a dict.

    Every exception of the job is caught and recorded with its traceback; that is the point of
    the record. Interrupts (``KeyboardInterrupt``, ``SystemExit``) are not caught.
    """
    start = time.perf_counter()
    worker = f"{socket.gethostname()}:{os.getpid()}"
    spec_json: dict = {}
    try:
        fn = ref.resolve()
        spec = pickle.loads(spec_bytes)
        spec_json = spec_to_json(spec)
        result = fn(spec)
        if not isinstance(result, dict):
            raise TypeError(f"job function {ref.qualname} returned {type(result).__name__}, "
                            "expected a dict")
        status, result, error = STATUS_OK, to_jsonable(result), None
        json.dumps(result)  # fail here, recorded, if the result is not JSON-able
    except Exception as exc:  # noqa: BLE001 — recorded with its reason, never dropped
        status, result = STATUS_FAILED, None
        error = f"{type(exc).__name__}: {exc}\n{traceback.format_exc(limit=8)}"
    return dataclasses.asdict(JobRecord(jid, status, spec_json, result, error,
                                        time.perf_counter() - start, worker))


def read_records(path: str | Path) -> dict[str, JobRecord]:
    """The records of a JSONL file by job id (the last line of an id wins).

    A truncated last line (an interrupted write) is ignored; so are blank lines.
    """
    path = Path(path)
    records: dict[str, JobRecord] = {}
    if not path.exists():
        return records
    fields = {f.name for f in dataclasses.fields(JobRecord)}
    for line in path.read_text().splitlines():
        try:
            raw = json.loads(line)
        except json.JSONDecodeError:
            continue
        if isinstance(raw, dict) and fields <= raw.keys():
            records[raw["job_id"]] = JobRecord(**{k: raw[k] for k in fields})
    return records


@dataclass
class SweepSummary:
    """What a sweep did.

    Attributes:
        records: one record per spec, in the order of the specs.
        n_run: jobs run now; n_reused: jobs taken from the JSONL file; n_failed: failed records.
        wall_s: wall time of this call [s]; mode: "serial", "processes" or "dask"; workers.
    """

    records: list[JobRecord]
    n_run: int
    n_reused: int
    n_failed: int
    wall_s: float
    mode: str
    workers: int


def run_sweep(fn: Callable[[Any], dict], specs: Sequence[Any], *, out_path: str | Path | None = None,
              workers: int | None = None, scheduler: Any = None, resume: bool = True,
              retry_failed: bool = False, desc: str = "sweep", quiet: bool = False) -> SweepSummary:
    """Run ``fn(spec)`` for every spec and collect one record per spec.

    Args:
        fn: a module-level job function spec → JSON-able dict.
        specs: the job specs (dataclasses or dicts); duplicates run once.
        out_path: JSONL file the records are appended to as they arrive (None: keep in memory).
        workers: 0 → serially in this process; n ≥ 1 → a pool of n ``spawn`` processes;
            None → ``os.cpu_count()`` processes. Ignored with ``scheduler``.
        scheduler: a Dask scheduler address (``"tcp://host:8786"``) or a
            ``dask.distributed.Client``: run the jobs on that cluster.
        resume: reuse the records already in ``out_path`` (by job id) instead of rerunning them.
        retry_failed: with ``resume``, run again the jobs recorded as failed.
        desc: progress-bar label; quiet: no progress bar.

    Returns:
        The :class:`SweepSummary`; ``records`` follow the order of ``specs``.
    """
    start = time.perf_counter()
    ref = JobRef.of(fn)
    ids = [job_id(fn, s) for s in specs]
    wanted = set(ids)
    done: dict[str, JobRecord] = {}
    if out_path is not None and resume:
        done = {i: r for i, r in read_records(out_path).items()
                if i in wanted and (r.ok or not retry_failed)}
    todo: dict[str, bytes] = {}
    for jid, spec in zip(ids, specs):
        if jid not in done and jid not in todo:
            todo[jid] = pickle.dumps(spec)
    n_reused = len(wanted & done.keys())
    jobs = list(todo.items())
    if scheduler is not None:
        mode, n_workers = "dask", _dask_workers(scheduler)
        execute = functools.partial(_run_dask, scheduler=scheduler)
    elif workers == 0:
        mode, n_workers, execute = "serial", 1, _run_serial
    else:
        n_workers = workers if workers is not None else (os.cpu_count() or 1)
        if n_workers < 0:
            raise ConfigError("workers", f"expected ≥ 0, got {n_workers}", "argument")
        mode = "processes"
        execute = functools.partial(_run_processes, n_workers=max(1, min(n_workers, len(jobs))))
    out = _open_jsonl(out_path) if out_path is not None else None
    bar = progress(total=len(jobs), desc=desc, quiet=quiet)

    def on_record(raw: dict) -> None:
        rec = JobRecord(**raw)
        done[rec.job_id] = rec
        if out is not None:
            out.write(rec.to_json() + "\n")
            out.flush()
        bar.update(1)

    try:
        if jobs:
            execute(ref, jobs, on_record)
    finally:
        bar.close()
        if out is not None:
            out.close()
    records = [done[i] for i in ids]
    return SweepSummary(records, len(jobs), n_reused, sum(not r.ok for r in records),
                        time.perf_counter() - start, mode, n_workers)


def _open_jsonl(path: str | Path):
    """Open the results file for appending; end a line cut short by an interruption."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    cut_short = path.exists() and path.stat().st_size > 0 and not path.read_bytes().endswith(b"\n")
    out = open(path, "a", encoding="utf-8")
    if cut_short:
        out.write("\n")
    return out


def _run_serial(ref: JobRef, jobs: Iterable[tuple[str, bytes]], on_record) -> None:
    for jid, spec_bytes in jobs:
        on_record(execute_job(ref, spec_bytes, jid))


WORKER_ENVIRON = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
"""Environment of the worker processes: one BLAS thread each (n workers on n cores, no
oversubscription), as Dask's nanny sets for its workers.

Note on reproducibility: a seeded job gives the same result in every mode up to round-off.
Long floating-point computations (a closed-loop run) can differ in the last bits between two
processes — even two of the same mode — because SIMD reductions depend on memory alignment,
which differs from process to process; compare such results with a relative tolerance
(~1e-12), not bit for bit. The BLAS thread count changes summation orders too: a job that
must give the same result serially (in a process with several BLAS threads) should limit them
itself (e.g. ``ama_pin.core.threads.limit_blas_threads(1)``); an unstable computation amplifies
such differences far beyond round-off."""


@contextlib.contextmanager
def _environ(values: dict[str, str]):
    """Set environment variables (those not set already) for the duration of the block."""
    added = {k: v for k, v in values.items() if k not in os.environ}
    os.environ.update(added)
    try:
        yield
    finally:
        for key in added:
            os.environ.pop(key, None)


def _run_processes(ref: JobRef, jobs: list[tuple[str, bytes]], on_record, n_workers: int) -> None:
    import multiprocessing

    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=n_workers, mp_context=context) as pool:
        with _environ(WORKER_ENVIRON):  # children are spawned while the jobs are submitted
            pending = {pool.submit(execute_job, ref, spec_bytes, jid): jid
                       for jid, spec_bytes in jobs}
        try:
            # one waiter on all futures (``wait(pending)`` in a loop installs one on every
            # pending future per result: quadratic in the jobs, in the process that feeds the
            # workers)
            for future in as_completed(list(pending)):
                on_record(_record_of(future, pending.pop(future)))
        except BaseException:
            for future in pending:
                future.cancel()
            pool.shutdown(wait=True, cancel_futures=True)
            raise


def _record_of(future, jid: str) -> dict:
    """The record a future returned, or a failed record when its worker died."""
    exc = future.exception()
    if exc is None:
        return future.result()
    return dataclasses.asdict(JobRecord(jid, STATUS_FAILED, {}, None,
                                        f"worker failed: {type(exc).__name__}: {exc}", 0.0, ""))


def _dask_client(scheduler):
    from dask.distributed import Client

    return (scheduler, False) if isinstance(scheduler, Client) else (Client(scheduler), True)


def _dask_workers(scheduler) -> int:
    client, owned = _dask_client(scheduler)
    try:
        return sum(w.get("nthreads", 1) for w in client.scheduler_info()["workers"].values())
    finally:
        if owned:
            client.close()


def _run_dask(ref: JobRef, jobs: list[tuple[str, bytes]], on_record, scheduler) -> None:
    from dask.distributed import as_completed

    client, owned = _dask_client(scheduler)
    try:
        futures = {client.submit(execute_job, ref, spec_bytes, jid, pure=False): jid
                   for jid, spec_bytes in jobs}
        try:
            for future in as_completed(futures):
                on_record(_record_of(future, futures[future]))
        except BaseException:
            client.cancel(list(futures))
            raise
    finally:
        if owned:
            client.close()
