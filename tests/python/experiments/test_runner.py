"""The experiment runner: seeds derived from names, a store that survives a kill, resume without
rerunning finished tasks, failures reported after the others are stored, the same numbers on Dask
(two workers, a running scheduler) as in one process."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from gpis_grasp.experiments import shape
from gpis_grasp.experiments.runner import (
    ResultStore,
    Task,
    TaskFailed,
    rng_for,
    run_tasks,
    seed_sequence,
)

SMALL = shape.ShapeConfig(n_objects=3, max_obs=4, resolution=28, seed=1058390)


def _params(cfg: shape.ShapeConfig) -> dict:
    p = cfg.meta()
    p.pop("experiment")
    p.pop("seed")
    return p


def _tasks(cfg: shape.ShapeConfig, n: int | None = None) -> list[Task]:
    return [Task(f"object-{i:04d}", _params(cfg)) for i in range(cfg.n_objects if n is None else n)]


def test_seeds_depend_only_on_base_seed_and_names() -> None:
    a = rng_for(7, "object", 2, 3).normal(size=4)
    np.testing.assert_allclose(rng_for(7, "object", 2, 3).normal(size=4), a, rtol=0, atol=0)
    assert not np.allclose(rng_for(8, "object", 2, 3).normal(size=4), a)
    assert not np.allclose(rng_for(7, "object", 2, 4).normal(size=4), a)
    assert not np.allclose(rng_for(7, "object", 3, 2).normal(size=4), a)
    # the same entropy words in every process: no salted hash() involved
    assert seed_sequence(7, "x").entropy == seed_sequence(7, "x").entropy


def _counting_task(key: str, params: dict, base_seed: int) -> list[dict]:
    if key in params.get("interrupt_at", []):
        raise KeyboardInterrupt  # as if the user pressed Ctrl-C while this task ran
    if key in params.get("fail", []):
        raise RuntimeError("simulated failure")
    return [{"key": key, "x": float(rng_for(base_seed, key).normal())}]


def test_store_ignores_a_line_cut_short_by_a_kill(tmp_path: Path) -> None:
    path = tmp_path / "r.jsonl"
    tasks = [Task(f"t{i}") for i in range(3)]
    full = run_tasks(_counting_task, tasks, path, 3, workers=0, progress=False)
    with open(path, "a") as f:
        f.write('{"key": "t9", "rows": [{"x": 1.')  # killed during the write
    meta, records = ResultStore(path).read()
    assert meta == {"base_seed": 3}
    assert sorted(records) == ["t0", "t1", "t2"]
    again = run_tasks(_counting_task, tasks, path, 3, workers=0, progress=False, resume=True)
    assert [r["rows"] for r in again] == [r["rows"] for r in full]
    assert all(json.loads(line) for line in path.read_text().splitlines())  # partial line gone


def test_interrupted_run_resumes_without_rerunning_finished_tasks(tmp_path: Path) -> None:
    path = tmp_path / "r.jsonl"
    tasks = [Task(f"t{i}", {"interrupt_at": ["t3"]}) for i in range(6)]
    with pytest.raises(KeyboardInterrupt):
        run_tasks(_counting_task, tasks, path, 11, workers=0, progress=False)
    _, stored = ResultStore(path).read()
    assert sorted(stored) == ["t0", "t1", "t2"]
    first_seconds = {k: v["seconds"] for k, v in stored.items()}
    resumed_tasks = [Task(t.key, {}) for t in tasks]
    with pytest.raises(ValueError, match="other settings"):
        run_tasks(_counting_task, resumed_tasks, path, 12, workers=0, progress=False, resume=True)
    resumed = run_tasks(
        _counting_task, resumed_tasks, path, 11, workers=0, progress=False, resume=True
    )
    fresh = run_tasks(
        _counting_task, resumed_tasks, tmp_path / "fresh.jsonl", 11, workers=0, progress=False
    )
    assert [r["rows"] for r in resumed] == [r["rows"] for r in fresh]
    # the three stored tasks were not run again: their records are the stored ones
    assert {r["key"]: r["seconds"] for r in resumed[:3]} == first_seconds


def test_failed_tasks_are_reported_after_the_others_are_stored(tmp_path: Path) -> None:
    path = tmp_path / "r.jsonl"
    tasks = [Task(f"t{i}", {"fail": ["t1"]}) for i in range(4)]
    with pytest.raises(TaskFailed) as info:
        run_tasks(_counting_task, tasks, path, 5, workers=0, progress=False)
    assert list(info.value.errors) == ["t1"]
    # the report says where it was raised, not only the message
    assert "_counting_task" in info.value.errors["t1"]
    assert sorted(ResultStore(path).read()[1]) == ["t0", "t2", "t3"]


def test_dask_two_workers_give_the_serial_numbers(tmp_path: Path) -> None:
    serial = shape.run_shape_experiment(SMALL, tmp_path / "serial", workers=0, progress=False)
    dask2 = shape.run_shape_experiment(
        SMALL, tmp_path / "dask", workers=2, processes=False, progress=False
    )
    assert dask2 == serial
    assert (tmp_path / "dask" / "accuracy.csv").read_text() == (
        tmp_path / "serial" / "accuracy.csv"
    ).read_text()


def test_running_scheduler_address_and_resume_of_a_partial_run(tmp_path: Path) -> None:
    from distributed import LocalCluster

    out = tmp_path / "run"
    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=False, dashboard_address=":0"
    ) as cluster:
        part = run_tasks(
            shape.shape_task,
            _tasks(SMALL, 2),
            out / "results.jsonl",
            SMALL.seed,
            meta=SMALL.meta(),
            scheduler=cluster.scheduler_address,
            progress=False,
        )
        assert len(part) == 2
        rows = shape.run_shape_experiment(
            SMALL, out, scheduler=cluster.scheduler_address, resume=True, progress=False
        )
    fresh = shape.run_shape_experiment(SMALL, tmp_path / "fresh", workers=0, progress=False)
    assert rows == fresh
