"""The touch attribution: one experiment B grasp's estimates (perceived, final, with the touches
made exact, refitted) and the table over grasps."""

from __future__ import annotations

import math

import numpy as np
import pytest
from gpis_grasp.experiments import touch_attribution as ta
from gpis_grasp.experiments.grasp_experiment import grasp_task, make_tasks
from gpis_grasp.scene import placement_grid


@pytest.fixture(scope="module")
def ball_rows() -> tuple[dict, dict]:
    (task,) = make_tasks(("ball",), placement_grid(3, 3, yaws=(0.0,))[:1], "gpis", True)
    (row,) = ta.attribution_task(task.key, task.params, 2011)
    (grasp,) = grasp_task(task.key, task.params, 2011)
    return row, grasp


def test_a_row_is_the_experiment_b_grasp_with_its_touches_made_exact(ball_rows) -> None:
    row, grasp = ball_rows
    # the same grasp as experiment B's task, and the perceived estimate rebuilt bit for bit
    assert row["final"] == grasp["similarity_final"]
    assert row["perceived"] == row["perceived_in_grasp"] == grasp["similarity_perceived"]
    assert row["touches"] == grasp["touches_used"] > 0
    # the touches moved onto the true surface lie on it; the felt ones off it by their error
    assert row["exact_residual_max"] < 1e-9
    assert 0 < row["touch_error_median"] <= row["touch_error_max"] < 0.05
    for v in ta.VARIANTS:
        assert -10 < row[v] <= 1.0, v


def test_the_table_counts_better_and_worse_against_the_perceived_estimate() -> None:
    def row(name: str, **sim: float) -> dict:
        base = dict.fromkeys(ta.VARIANTS, 0.5)
        base.update(sim)
        return dict(base, object=name, touches=3, touch_error_median=0.002)

    rows = [
        row("box", final=0.6, exact=0.7, refit=0.4, refit_exact=0.5),
        row("box", final=0.4, exact=0.7, refit=0.6, refit_exact=0.5),
        row("can", final=0.9),
    ]
    box, can = ta.summarise(rows)
    assert (box["object"], box["n"], can["n"]) == ("box", 2, 1)
    assert box["final_better"] == box["final_worse"] == 0.5
    assert (box["exact_better"], box["exact_worse"]) == (1.0, 0.0)
    assert (box["refit_exact_better"], box["refit_exact_worse"]) == (0.0, 0.0)  # ties
    assert box["exact"] == pytest.approx(0.7) and box["final"] == pytest.approx(0.5)
    assert box["touch_error_median"] == 0.002 and not math.isnan(can["touch_error_median"])
    md = ta.format_table([box, can])
    assert md.count("\n") == 3 and "| box | 2 | 3 | 2.0 | 0.50 | 0.50 (50% / 50%)" in md


def test_bad_arguments_are_refused_by_name() -> None:
    with pytest.raises(SystemExit, match="--objects"):
        ta.main(["--objects", "teapot", "--workers", "0"])
    with pytest.raises(SystemExit, match="--placements"):
        ta.main(["--placements", "0", "--workers", "0"])


@pytest.mark.parametrize("name", ["box", "can", "ball"])
def test_onto_surface_moves_points_to_their_nearest_surface_point(name: str) -> None:
    from gpis_grasp.objects import resolve_object
    from gpis_grasp.scene import Placement

    obj, pl = resolve_object(name), Placement(0.5, 0.05, 0.6)
    rng = np.random.default_rng(3)
    # around the object, inside and out, edges and corners included
    points = np.array([0.5, 0.05, 0.78]) + 0.04 * rng.normal(size=(500, 3))
    on = ta.onto_surface(obj, pl, points)
    np.testing.assert_allclose(obj.signed_distance(on, pl), 0.0, atol=1e-9)
    # the nearest point: moved by exactly the distance (an exact signed distance's property)
    moved = np.linalg.norm(on - points, axis=1)
    np.testing.assert_allclose(moved, np.abs(obj.signed_distance(points, pl)), atol=1e-9)
