"""The shape-accuracy experiment (paper Fig. 6) in small: metrics of masks against the library's,
random objects closed with touches on them, accuracy rising with observations, 3D, the command."""

from __future__ import annotations

from pathlib import Path

import gpis_grasp as gg
import numpy as np
import pytest
from gpis_grasp.cli import main
from gpis_grasp.experiments import shape
from gpis_grasp.experiments.runner import rng_for

SMALL = shape.ShapeConfig(n_objects=3, max_obs=4, resolution=28, seed=1058390)


def _params(cfg: shape.ShapeConfig) -> dict:
    p = cfg.meta()
    p.pop("experiment")
    p.pop("seed")
    return p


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
