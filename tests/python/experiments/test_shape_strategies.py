"""The shape experiment with observations chosen by a strategy on the current estimate: the
simulated touch lands on the true surface, the command runs and resumes, names bad strategies,
and leaves the uniform rows as they are without a strategy."""

from __future__ import annotations

from pathlib import Path

import gpis_grasp as gg
import numpy as np
import pytest
from gpis_grasp.cli import main
from gpis_grasp.experiments import shape
from gpis_grasp.experiments.runner import rng_for
from gpis_grasp.explore import make_strategy

BOUNDS = np.array([[-1.0, -1.0], [1.0, 1.0]])


def _object() -> tuple[gg.GPIS, np.ndarray, float]:
    length_scale = 0.3
    true, inside = shape.random_object(rng_for(5, "o"), length_scale, BOUNDS, 60)
    return true, inside, length_scale


def _on_true_surface(true: gg.GPIS, p: np.ndarray, n: np.ndarray) -> None:
    pred = true.predict(p[None])
    np.testing.assert_allclose(pred.mean, 0.0, atol=1e-9)  # f = 0 to Newton precision
    g = pred.gradient[0] / np.linalg.norm(pred.gradient[0])
    np.testing.assert_allclose(n, g, atol=1e-9)  # the true outward unit normal


def test_the_chosen_observation_lies_on_the_true_surface() -> None:
    true, _, length_scale = _object()
    vertices = shape.true_surface_vertices(true, BOUNDS, 200)
    pts, nrm = shape.surface_points(true, 2, rng_for(5, "t"), BOUNDS)
    gp = gg.GPIS(gg.SquaredExponential(length_scale)).add(
        pts, normals=nrm, value_noise=shape.VALUE_NOISE, gradient_noise=shape.GRADIENT_NOISE
    )
    cand = shape.estimate_candidates(gp, BOUNDS)
    rng = np.random.default_rng(0)
    for name in ("active", "random", "expected-reduction"):
        i = make_strategy(name).select(gp, cand, rng)
        c, m = cand.points[i], cand.normals[i]
        p, n, how = shape.simulated_touch(true, c, m, BOUNDS, vertices)
        assert how == "ray", name
        _on_true_surface(true, p, n)
        # on the line through the candidate along its estimated normal, facing the same side
        off = (p - c) - np.dot(p - c, m) * m
        assert np.linalg.norm(off) < 1e-9 and np.dot(n, m) > 0
        # and the nearest such crossing: a dense scan of the line finds none closer
        t = np.linspace(-3.0, 3.0, 60001)
        x = c + t[:, None] * m
        ok = np.all(np.abs(x) <= 1.0, axis=1)
        f = true.predict(x[ok], gradient=False).mean
        s, tt = np.signbit(f), t[ok]
        k = np.flatnonzero(s[:-1] & ~s[1:])
        assert np.dot(p - c, m) == pytest.approx(tt[k[np.argmin(np.abs(tt[k]))]], abs=2e-4)


def test_a_touch_whose_line_misses_the_object_takes_the_closest_surface_point() -> None:
    true, _, _ = _object()
    vertices = shape.true_surface_vertices(true, BOUNDS, 200)
    # a point near the box's corner aimed along the border: its line stays outside the object
    c, m = np.array([-0.98, -0.97]), np.array([0.0, 1.0])
    line = np.stack([np.full(2001, c[0]), np.linspace(-1.0, 1.0, 2001)], axis=1)
    assert true.predict(line, gradient=False).mean.min() > 0.1
    p, n, how = shape.simulated_touch(true, c, m, BOUNDS, vertices)
    assert how == "closest"
    _on_true_surface(true, p, n)
    d = np.linalg.norm(vertices - c, axis=1)
    assert np.linalg.norm(p - c) == pytest.approx(d.min(), abs=0.01)  # about a vertex spacing


def _argv(out: Path, *extra: str) -> list[str]:
    return [
        "shape-experiment",
        "--objects",
        "2",
        "--max-obs",
        "4",
        "--resolution",
        "24",
        "--variants",
        "se-normals,se-values",
        "--workers",
        "0",
        "--no-progress",
        "--seed",
        "11",
        "--out",
        str(out),
        *extra,
    ]


def test_the_strategy_option_runs_resumes_and_keeps_the_uniform_rows(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "chosen"
    assert main(_argv(out, "--strategy", "uniform,active,random")) == 0
    rows = shape.read_csv(out / "accuracy.csv")
    assert len(rows) == 2 * 2 * 3 * 4
    assert {r["strategy"] for r in rows} == {"uniform", "active", "random"}
    for r in rows:
        if r["strategy"] == "uniform" or r["count"] == 1:
            assert r["source"] == "uniform"  # the first touch of every strategy is uniform
        else:
            # with normals the estimate has a surface after one touch: every later touch is
            # chosen on it; points alone may have none yet and fall back to the uniform point
            assert r["source"] in (shape.SOURCES[1:] if r["normals"] else shape.SOURCES), r
    assert any(r["source"] == "ray" for r in rows)
    assert all(r["components"] >= 1 for r in rows)
    # one curve per variant and strategy, named in the summary
    assert set(shape.quantile_curves(rows, "iou")) == {
        f"{v}{s}" for v in ("se-normals", "se-values") for s in ("", "+active", "+random")
    }
    assert "active (max. variance)" in (out / "summary.md").read_text()
    for name in ("accuracy.png", "accuracy.svg"):
        assert (out / name).stat().st_size > 0
    # the uniform rows are those of the run without --strategy, to the last digit
    plain = tmp_path / "plain"
    assert main(_argv(plain)) == 0
    uniform = [r for r in rows if r["strategy"] == "uniform"]
    assert uniform == shape.read_csv(plain / "accuracy.csv")
    # resume: a run cut after its first object continues to the same table
    first = (out / "accuracy.csv").read_text()
    lines = (out / "results.jsonl").read_text().splitlines()
    (out / "results.jsonl").write_text("\n".join(lines[:2]) + "\n")
    assert main(_argv(out, "--strategy", "uniform,active,random", "--resume")) == 0
    assert (out / "accuracy.csv").read_text() == first
    # resuming with other strategies is another run: refused
    assert main(_argv(out, "--strategy", "active", "--resume")) == 2
    assert "other settings" in capsys.readouterr().err


def test_an_unknown_strategy_is_named(tmp_path: Path) -> None:
    with pytest.raises(SystemExit, match="unknown strategy 'closest'"):
        main(_argv(tmp_path, "--strategy", "active,closest"))
    with pytest.raises(SystemExit, match="distinct"):
        main(_argv(tmp_path, "--strategy", "active,active"))
    cfg = shape.ShapeConfig(n_objects=1, max_obs=2, resolution=20, strategies=("nearest",))
    with pytest.raises(ValueError, match="unknown strategy 'nearest'"):
        shape.run_shape_experiment(cfg, tmp_path, workers=0, progress=False)


def test_3d_objects_take_chosen_touches_on_the_estimated_surface() -> None:
    cfg = shape.ShapeConfig(
        n_objects=1,
        max_obs=3,
        dim=3,
        resolution=12,
        variants=("se-normals",),
        strategies=("active",),
        seed=4,
    )
    params = cfg.meta()
    params.pop("experiment")
    params.pop("seed")
    rows = shape.shape_task("object-0000", params, cfg.seed)
    assert [(r["count"], r["strategy"]) for r in rows] == [(c, "active") for c in (1, 2, 3)]
    assert [r["source"] for r in rows][0] == "uniform"
    assert all(r["source"] in shape.SOURCES[1:] for r in rows[1:])
    assert all(0.0 <= r["iou"] <= 1.0 for r in rows)
