"""Small versions of the experiments: outputs, invariants, determinism, resume, Dask."""

from __future__ import annotations

import json
from pathlib import Path

import gpis_grasp as gg
import numpy as np
import pytest
from gpis_grasp.cli import main
from gpis_grasp.experiments import figures, fusion, meshes, shape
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


# ---------------------------------------------------------------- runner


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


# ---------------------------------------------------------------- shape accuracy (Fig. 6)


def test_metrics_are_one_for_a_perfect_estimate_and_match_the_library() -> None:
    bounds = SMALL.bounds()
    true, inside = shape.random_object(rng_for(1, "o"), 0.35, bounds, 40)
    np.testing.assert_allclose(shape.metrics_from_masks(inside, inside), (1.0, 1.0), atol=0)
    assert gg.shape_similarity(true, true, bounds, 40) == 1.0
    est = gg.GPIS(gg.SquaredExponential(0.35)).add(
        *shape.surface_points(true, 5, rng_for(1, "p"), bounds)
    )
    _, grid = gg.grid_points(bounds, 40)
    e = est.predict(grid, gradient=False).mean < 0
    s, iou = shape.metrics_from_masks(inside, e)
    np.testing.assert_allclose(s, gg.shape_similarity(true, est, bounds, 40), rtol=1e-12)
    np.testing.assert_allclose(iou, gg.volume_iou(true, est, bounds, 40), rtol=1e-12)
    assert s < 1.0


@pytest.mark.parametrize("dim", [2, 3])
def test_random_objects_are_closed_and_touches_lie_on_them(dim: int) -> None:
    bounds = np.array([[-1.0] * dim, [1.0] * dim])
    res = 40 if dim == 2 else 16
    true, inside = shape.random_object(rng_for(2, "o", dim), 0.4, bounds, res)
    assert 0.03 <= inside.mean() <= 0.45
    assert not inside.reshape((res,) * dim)[0].any()  # the object does not touch the box
    pts, nrm = shape.surface_points(true, 12, rng_for(2, "t", dim), bounds, 60 if dim == 2 else 24)
    p = true.predict(pts)
    # Newton-projected: zero to near machine precision (the potential is O(1))
    np.testing.assert_allclose(p.mean, 0.0, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(nrm, axis=1), 1.0, rtol=1e-12)
    g = p.gradient / np.linalg.norm(p.gradient, axis=1, keepdims=True)
    np.testing.assert_allclose(np.sum(g * nrm, axis=1), 1.0, rtol=1e-9)


def test_accuracy_rises_with_observations_on_average(tmp_path: Path) -> None:
    cfg = shape.ShapeConfig(
        n_objects=10, max_obs=12, resolution=40, variants=("se-normals", "se-values"), seed=3
    )
    rows = shape.run_shape_experiment(cfg, tmp_path, workers=0, progress=False)
    assert len(rows) == 10 * 2 * 12
    q = shape.quantile_curves(rows, "similarity")
    med = q["se-normals"]["median"]
    assert med[11] > med[4] > med[0]
    assert med[11] > 0.8
    assert np.all(q["se-normals"]["q05"] <= med) and np.all(med <= q["se-normals"]["q95"])
    mean = {
        c: np.mean([r["iou"] for r in rows if r["variant"] == "se-normals" and r["count"] == c])
        for c in (1, 6, 12)
    }
    assert mean[12] > mean[6] > mean[1]
    # the value of normals: after one touch a point alone encloses nothing
    one = [r for r in rows if r["variant"] == "se-values" and r["count"] == 1]
    np.testing.assert_allclose([r["iou"] for r in one], 0.0, atol=0.02)


def test_3d_objects_run() -> None:
    cfg = shape.ShapeConfig(
        n_objects=1, max_obs=6, dim=3, resolution=16, variants=("se-normals",), seed=4
    )
    rows = shape.shape_task("object-0000", _params(cfg), cfg.seed)
    assert [r["count"] for r in rows] == list(range(1, 7))
    assert all(r["dim"] == 3 and 0 <= r["iou"] <= 1 for r in rows)
    for r in rows:
        # With a shared, b falsely estimated and c missed cells, similarity (a - b) / (a + c) is at
        # most IoU a / (a + b + c) (cross-multiplied the difference is -b (b + c) <= 0), and at
        # least 1 - 1 / volume fraction (every cell outside the object estimated inside).
        assert 1.0 - 1.0 / r["volume_fraction"] <= r["similarity"] <= r["iou"] + 1e-12
    assert rows[-1]["iou"] > rows[0]["iou"]
    # Known answer: the last row is the library's metric (gpis_grasp.metrics, written separately
    # from the task's mask arithmetic) of a GPIS conditioned on the same six touches in one add.
    # The task adds them one at a time, which changes the mean only by rounding; that flips no
    # cell unless a grid point lies within rounding of the zero level. Exact, as a one-cell
    # tolerance would pass a formula that forgets the one falsely estimated cell of this case.
    bounds = cfg.bounds()
    rng = rng_for(cfg.seed, "object", 3, 0)
    lo, hi = cfg.length_scale_range
    length_scale = float(np.exp(rng.uniform(np.log(lo), np.log(hi))))
    assert length_scale == pytest.approx(rows[-1]["length_scale"], rel=0)
    true, inside = shape.random_object(rng, length_scale, bounds, cfg.resolution)
    pts, nrm = shape.surface_points(true, 6, rng_for(cfg.seed, "touches", 3, 0), bounds, 48)
    est = gg.GPIS(gg.SquaredExponential(length_scale)).add(
        pts, normals=nrm, value_noise=shape.VALUE_NOISE, gradient_noise=shape.GRADIENT_NOISE
    )
    assert np.count_nonzero(inside) == round(rows[-1]["volume_fraction"] * inside.size)
    expected = gg.shape_similarity(true, est, bounds, cfg.resolution)
    assert rows[-1]["similarity"] == pytest.approx(expected, rel=1e-12)
    assert rows[-1]["iou"] == pytest.approx(gg.volume_iou(true, est, bounds, cfg.resolution))
    assert rows[-1]["similarity"] < rows[-1]["iou"]  # this case has false volume: not vacuous


def test_shape_experiment_command_writes_csv_png_svg(tmp_path: Path) -> None:
    out = tmp_path / "exp"
    argv = [
        "shape-experiment",
        "--objects",
        "3",
        "--max-obs",
        "3",
        "--resolution",
        "24",
        "--workers",
        "0",
        "--out",
        str(out),
        "--no-progress",
        "--seed",
        "9",
    ]
    assert main(argv) == 0
    for name in ("accuracy.csv", "accuracy.png", "accuracy.svg", "summary.md", "results.jsonl"):
        assert (out / name).stat().st_size > 0
    rows = shape.read_csv(out / "accuracy.csv")
    assert len(rows) == 3 * len(shape.VARIANTS) * 3
    assert {r["variant"] for r in rows} == set(shape.VARIANTS)
    first = (out / "accuracy.csv").read_text()
    assert main(argv + ["--resume"]) == 0  # nothing left to run: same table
    assert (out / "accuracy.csv").read_text() == first
    with pytest.raises(SystemExit):
        main(["shape-experiment", "--variants", "nope", "--out", str(out)])


# ---------------------------------------------------------------- figures


def test_fig2_one_dimensional_belief(tmp_path: Path) -> None:
    b = figures.belief_1d(1.0, np.array([0.5, 2.0, 2.5, 3.0, 4.8]))
    # noise 1e-6 on the values: the mean interpolates them to about 1e-3
    np.testing.assert_allclose(b["mean1"][1], 0.0, atol=1e-3)
    np.testing.assert_allclose(b["mean2"][[1, 3]], 0.0, atol=1e-3)
    assert b["mean2"][2] < 0.0 < b["mean2"][0] and b["mean2"][4] > 0.0
    assert b["sd2"][1] < 0.01 and b["sd2"][3] < 0.01 and b["sd2"][0] > 0.1
    assert np.all(b["sd2"] <= b["sd1"] + 1e-12)  # one more observation never adds variance
    res = figures.fig2_belief_1d(tmp_path)
    np.testing.assert_allclose(res["estimated_segment"], [2.0, 3.0], atol=0.02)
    assert all(Path(p).stat().st_size > 0 for p in res["paths"])


def test_fig4_prior_samples() -> None:
    ps = figures.prior_samples((0.2, 0.6), series=1, resolution=30, seed=1)
    assert ps["f"].shape == (1, 2, 30, 30)
    again = figures.prior_samples((0.2, 0.6), series=1, resolution=30, seed=1)
    # outside the runner BLAS/OpenMP may use several threads, whose reduction order moves the
    # last bits: equal to 1e-9, far below anything a sign of f depends on here
    np.testing.assert_allclose(again["f"], ps["f"], rtol=0, atol=1e-9)
    # more wiggles at the shorter length scale: more sign changes along grid lines
    changes = [np.count_nonzero(np.diff(np.signbit(ps["f"][0, j]), axis=0)) for j in range(2)]
    assert changes[0] > changes[1]


def test_fig5_snapshots(tmp_path: Path) -> None:
    res = figures.fig5_snapshots(tmp_path, counts=(1, 3, 10), resolution=50)
    assert res["similarity"][-1] > res["similarity"][0]
    assert res["similarity"][-1] > 0.8
    assert res["mean_sd"][0] > res["mean_sd"][1] > res["mean_sd"][2]
    assert all(Path(p).stat().st_size > 0 for p in res["paths"])


def test_sensor_fusion() -> None:
    true, sensors = fusion.simulate_sensors(5)
    cam = np.array([-0.05, -0.45])
    st = sensors["stereo"]
    assert len(st.points) == 60 and st.normals is None
    # the camera sees only the side that faces it; noise is about 5 mm along the ray
    exact, hit = fusion.cast_rays(true, cam, st.points - cam)
    assert hit.mean() > 0.9  # a few noisy points lie beside the object's silhouette
    n = true.gradient(exact)
    assert np.all(np.sum(n * (cam - exact), axis=1) > 0.0)
    assert 1e-3 < np.sqrt(np.mean(np.sum((st.points[hit] - exact) ** 2, axis=1))) < 1e-2
    touch = sensors["touch"]
    assert np.max(np.abs(true(touch.points))) < 0.05  # 0.5 mm on a ~5 cm object
    res = fusion.fusion_experiment(5, resolution=60)
    c = res["cases"]
    assert c["fused"]["mean_sd_on_surface"] < min(
        c[s]["mean_sd_on_surface"] for s in fusion.SENSORS
    )
    assert c["fused"]["n_points"] == sum(c[s]["n_points"] for s in fusion.SENSORS)
    assert c["fused"]["iou"] > max(c["stereo"]["iou"], c["laser"]["iou"])


def test_noisy_points_on_an_empty_gp_are_linearised_about_a_pilot() -> None:
    _, sensors = fusion.simulate_sensors(5)
    kernel = gg.SquaredExponential(fusion.LENGTH_SCALE)
    gp = fusion.add_noisy_points(gg.GPIS(kernel), kernel, sensors["laser"])
    noise = np.asarray(gp.observations["value_noise"])
    # first order: floor + g^T Sigma g, Sigma in GP units (dm^2), g of a pilot fit
    pts = sensors["laser"].points / fusion.UNIT
    cov = sensors["laser"].covariance / fusion.UNIT**2
    pilot = gg.GPIS(kernel).add(pts, value_noise=1e-6 + np.trace(cov, axis1=1, axis2=2) / 2)
    g = pilot.predict(pts).gradient
    expected = 1e-6 + np.einsum("ni,nij,nj->n", g, cov, g)
    np.testing.assert_allclose(noise, expected, rtol=1e-10)
    assert np.all(noise > 1.2e-6)  # the point noise was not dropped
    # once the GP holds data, the core's point_covariance does the same with the posterior g
    before = gp.predict(sensors["stereo"].points / fusion.UNIT).gradient
    fusion.add_noisy_points(gp, kernel, sensors["stereo"])
    c = sensors["stereo"].covariance / fusion.UNIT**2
    np.testing.assert_allclose(
        np.asarray(gp.observations["input_noise"])[-60:],
        np.einsum("ni,nij,nj->n", before, c, before),
        rtol=1e-8,
    )


def test_fusion_figure_files(tmp_path: Path) -> None:
    res = fusion.fusion_figure(tmp_path, resolution=40, n_seeds=2)
    assert set(res["median_over_seeds"]) == {"stereo", "laser", "touch", "fused"}
    assert all(Path(p).stat().st_size > 0 for p in res["paths"])


# ---------------------------------------------------------------- meshes


def test_winding_number_and_chamfer() -> None:
    import trimesh

    box = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    q = np.array([[0.0, 0.0, 0.0], [0.4, -0.3, 0.2], [0.6, 0.0, 0.0], [2.0, 2.0, 2.0]])
    np.testing.assert_allclose(meshes.winding_number(box, q), [1, 1, 0, 0], atol=1e-9)
    a = rng_for(1, "c").uniform(size=(50, 3))
    assert meshes.chamfer_distance(a, a) == 0.0
    np.testing.assert_allclose(meshes.chamfer_distance(a, a + [1e-3, 0, 0]), 1e-3, rtol=1e-9)


def test_mesh_study_loads_formats_and_exports_estimates(tmp_path: Path) -> None:
    res = meshes.run_mesh_study(
        tmp_path, resolution=16, counts=(10, 60), names=("ball", "box"), workers=0, progress=False
    )
    rows = {(r["mesh"], r["count"]): r for r in res["rows"]}
    assert set(rows) == {("ball", 10), ("ball", 60), ("box", 10), ("box", 60)}
    assert rows[("ball", 60)]["iou"] > rows[("ball", 10)]["iou"]
    assert rows[("ball", 60)]["chamfer"] < rows[("ball", 10)]["chamfer"]
    import trimesh

    for ext in ("ply", "obj"):
        est = trimesh.load(tmp_path / "estimates" / f"ball_060.{ext}", force="mesh")
        assert len(est.faces) > 0
    assert {p.suffix for p in (tmp_path / "source").iterdir()} == {".stl", ".ply", ".obj"}


def test_meshes_shipped_in_a_package_are_found(tmp_path: Path) -> None:
    pytest.importorskip("pybullet_data")
    sources = meshes.mesh_sources(tmp_path)
    assert {"bunny", "duck", "torus"} <= set(sources)
    bunny = meshes.load_mesh(sources["bunny"])
    assert bunny.is_watertight
    np.testing.assert_allclose(np.max(bunny.extents), 1.0, rtol=1e-12)
