"""Seeded, resumable experiment runs on Dask distributed.

An experiment is a list of independent :class:`Task` s (a unique key and JSON parameters) and a
task function ``fn(key, params, base_seed) -> list[dict]`` of result rows, defined at module level
so that it pickles. The runner

- sends the tasks to a Dask cluster: a :class:`distributed.LocalCluster` with ``workers``
  processes by default, or a running scheduler (``scheduler="tcp://HOST:PORT"``); ``workers=0``
  runs them in this process without Dask (for debugging);
- stores each finished task's record as one JSON line, flushed and fsync'ed as it completes
  (:class:`ResultStore`), so an interrupted run resumes where it stopped: with ``resume=True``
  the tasks whose keys are stored are not run again;
- shows a tqdm progress bar with the tasks done, the elapsed and the remaining time.

Determinism: a task draws its random numbers only from :func:`rng_for` ``(base_seed, names...)``,
a :class:`numpy.random.SeedSequence` of the base seed and stable hashes of the names (never
Python's salted ``hash``, never worker state), and results are returned in task order, not in
completion order. So the same seed gives the same numbers whatever the number of workers.

Threads: the C++ core uses OpenMP and OpenBLAS threads, numpy its own OpenBLAS. The tasks are
many and small, so the parallelism comes from the workers and each task runs with ``threads=1``
BLAS/OpenMP thread by default (threadpoolctl inside the task, and OMP_NUM_THREADS,
OPENBLAS_NUM_THREADS, MKL_NUM_THREADS in the LocalCluster workers' environment, read when the
libraries load): on two cores, two workers with one thread each, and no oversubscription. A
fixed thread count per task also keeps floating-point reductions, and so results, identical
whatever the number of workers. :func:`default_threads` gives cores // workers for runs of few,
large tasks.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "ResultStore",
    "Task",
    "TaskFailed",
    "default_threads",
    "rng_for",
    "run_tasks",
    "seed_sequence",
]

TaskFn = Callable[[str, dict, int], list]


@dataclass(frozen=True)
class Task:
    """One independent unit of work: a unique key and JSON-serialisable parameters."""

    key: str
    params: dict = field(default_factory=dict)


def _describe_error(e: BaseException) -> str:
    """Type, message and where it was raised (the innermost frames), for a task's error report."""
    frames = traceback.extract_tb(e.__traceback__)[-3:]
    where = "; ".join(f"{Path(f.filename).name}:{f.lineno} in {f.name}" for f in frames)
    return f"{type(e).__name__}: {e}" + (f" (at {where})" if where else "")


class TaskFailed(RuntimeError):
    """Some tasks raised; the others' results are stored. ``errors`` maps key -> message."""

    def __init__(self, errors: dict[str, str]) -> None:
        self.errors = errors
        first = next(iter(errors.items()))
        super().__init__(f"{len(errors)} task(s) failed, first {first[0]}: {first[1]}")


def seed_sequence(base_seed: int, *names: Any) -> np.random.SeedSequence:
    """A SeedSequence from the base seed and names (str/int), stable across processes and runs."""
    words = [int(base_seed) & 0xFFFFFFFF, int(base_seed) >> 32 & 0xFFFFFFFF]
    for name in names:
        digest = hashlib.sha256(repr(name).encode()).digest()[:16]
        words.extend(int(w) for w in np.frombuffer(digest, dtype="<u4"))
    return np.random.SeedSequence(words)


def rng_for(base_seed: int, *names: Any) -> np.random.Generator:
    """The generator for (base_seed, names): e.g. ``rng_for(seed, "object", 17)``."""
    return np.random.default_rng(seed_sequence(base_seed, *names))


def default_threads(workers: int) -> int:
    """BLAS/OpenMP threads per worker so that workers x threads does not exceed the cores."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return max(1, int(cores or 1) // max(1, workers))


class ResultStore:
    """Append-only JSON-lines file: a first ``{"meta": ...}`` line, then one record per task.

    Each append is flushed and fsync'ed, so a record that was reported done survives a kill; a
    line cut short by a kill during the write is ignored (and overwritten) on the next open.
    """

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)

    def _lines(self) -> list[str]:
        if not self.path.exists():
            return []
        return self.path.read_text().split("\n")

    def read(self) -> tuple[dict | None, dict[str, dict]]:
        """(meta or None, key -> record) of all complete lines."""
        meta: dict | None = None
        records: dict[str, dict] = {}
        for line in self._lines():
            if not line.strip():
                continue
            try:
                obj = json.loads(line)
            except json.JSONDecodeError:
                continue  # a write cut short by a kill
            if "meta" in obj:
                meta = obj["meta"]
            elif "key" in obj:
                records[obj["key"]] = obj
        return meta, records

    def start(self, meta: dict, resume: bool) -> dict[str, dict]:
        """Begin a run: a fresh file (resume False), or continue one whose meta matches; returns
        the stored records. Rewrites the file without any partial trailing line."""
        old_meta, records = self.read() if resume else (None, {})
        if resume and old_meta is not None and old_meta != meta:
            raise ValueError(
                f"{self.path} holds a run with other settings ({old_meta}); "
                f"use another output directory or run without --resume"
            )
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_suffix(self.path.suffix + ".tmp")
        with open(tmp, "w") as f:
            f.write(json.dumps({"meta": meta}) + "\n")
            for rec in records.values():
                f.write(json.dumps(rec) + "\n")
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, self.path)
        return records

    def append(self, record: dict) -> None:
        with open(self.path, "a") as f:
            f.write(json.dumps(record) + "\n")
            f.flush()
            os.fsync(f.fileno())


def _execute(fn: TaskFn, key: str, params: dict, base_seed: int, threads: int) -> dict:
    """Runs on a worker: one task under a thread limit; returns its record."""
    from threadpoolctl import threadpool_limits

    t0 = time.perf_counter()
    with threadpool_limits(limits=threads):
        rows = fn(key, params, base_seed)
    return {"key": key, "rows": list(rows), "seconds": time.perf_counter() - t0}


def _progress(total: int, initial: int, desc: str, enabled: bool) -> Any:
    from tqdm.auto import tqdm

    return tqdm(
        total=total, initial=initial, desc=desc, unit="task", disable=not enabled, smoothing=0.1
    )


def _make_client(
    workers: int, scheduler: str | None, threads: int, processes: bool
) -> tuple[Any, Any]:
    """(client, cluster we started or None)."""
    from distributed import Client, LocalCluster

    if scheduler:
        return Client(scheduler), None
    env = {k: str(threads) for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}
    kwargs: dict[str, Any] = dict(
        n_workers=workers,
        threads_per_worker=1,
        processes=processes,
        dashboard_address=":0",
    )
    if processes:
        kwargs["env"] = env
    cluster = LocalCluster(**kwargs)
    return Client(cluster), cluster


def add_cluster_arguments(parser: argparse.ArgumentParser, resume_help: str) -> None:
    """The options every experiment's command shares: --workers and --scheduler (where
    run_tasks runs the tasks) and --resume (what run_tasks keeps; resume_help says which file)."""
    parser.add_argument(
        "--workers",
        type=int,
        default=2,
        help="LocalCluster worker processes, which share the cores' BLAS/OpenMP threads (0: run "
        "in this process without Dask)",
    )
    parser.add_argument(
        "--scheduler",
        default=None,
        help="address of a running Dask scheduler, e.g. tcp://HOST:8786 (default: a "
        "LocalCluster of --workers processes)",
    )
    parser.add_argument("--resume", action="store_true", help=resume_help)


def run_tasks(
    fn: TaskFn,
    tasks: Sequence[Task],
    store: ResultStore | str | os.PathLike,
    base_seed: int,
    *,
    meta: dict | None = None,
    workers: int = 2,
    scheduler: str | None = None,
    threads: int | None = None,
    processes: bool = True,
    resume: bool = False,
    progress: bool = True,
    desc: str = "tasks",
    client: Any = None,
) -> list[dict]:
    """Run the tasks not yet in the store and return every task's record, in task order.

    Each record is ``{"key", "rows", "seconds"}``. ``meta`` (JSON) describes the run; resuming a
    store whose meta differs raises ValueError. ``client`` reuses an existing Dask client (its
    cluster is left running). ``processes=False`` runs LocalCluster workers as threads (tests).
    Raises :class:`TaskFailed` after all other tasks finished and were stored if any task raised.
    """
    keys = [t.key for t in tasks]
    if len(set(keys)) != len(keys):
        raise ValueError("task keys must be unique")
    store = store if isinstance(store, ResultStore) else ResultStore(store)
    meta = dict(meta or {})
    meta["base_seed"] = int(base_seed)
    done = store.start(meta, resume)
    todo = [t for t in tasks if t.key not in done]
    n_threads = 1 if threads is None else int(threads)
    errors: dict[str, str] = {}
    bar = _progress(len(tasks), len(tasks) - len(todo), desc, progress)
    try:
        if todo and workers == 0 and scheduler is None and client is None:
            for t in todo:
                try:
                    rec = _execute(fn, t.key, t.params, base_seed, n_threads)
                except Exception as e:  # stored tasks stay; report all failures at the end
                    errors[t.key] = _describe_error(e)
                else:
                    store.append(rec)
                    done[t.key] = rec
                bar.update(1)
        elif todo:
            own = client is None
            cl, cluster = (
                _make_client(workers, scheduler, n_threads, processes) if own else (client, None)
            )
            try:
                _run_on_client(cl, fn, todo, base_seed, n_threads, store, done, errors, bar)
            finally:
                if own:
                    cl.close()
                    if cluster is not None:
                        cluster.close()
    finally:
        bar.close()
    if errors:
        raise TaskFailed(errors)
    return [done[k] for k in keys]


def _run_on_client(
    client: Any,
    fn: TaskFn,
    todo: Sequence[Task],
    base_seed: int,
    threads: int,
    store: ResultStore,
    done: dict[str, dict],
    errors: dict[str, str],
    bar: Any,
) -> None:
    from distributed import as_completed

    token = hashlib.sha256(f"{time.time_ns()}-{os.getpid()}".encode()).hexdigest()[:10]
    futures = [
        client.submit(
            _execute, fn, t.key, t.params, base_seed, threads, key=f"{t.key}-{token}", pure=False
        )
        for t in todo
    ]
    key_of = {fut.key: t.key for fut, t in zip(futures, todo)}
    try:
        for fut in as_completed(futures):
            key = key_of[fut.key]
            try:
                rec = fut.result()
            except Exception as e:  # keep collecting the others
                errors[key] = _describe_error(e)
            else:
                store.append(rec)
                done[key] = rec
            bar.update(1)
    except BaseException:
        client.cancel(futures)
        raise
