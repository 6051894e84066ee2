"""The paper's shape similarity and volume IoU on shapes with known answers."""

from __future__ import annotations

import gpis_grasp as gg
import numpy as np
import pytest
from gpis_grasp.metrics import inside_masks


def disc(radius, center=(0.0, 0.0)):
    c = np.asarray(center)
    return lambda x: np.linalg.norm(x - c, axis=1) - radius


BOX = [[-1.0, -1.0], [1.0, 1.0]]


def test_similarity_is_one_for_a_perfect_estimate():
    assert gg.shape_similarity(disc(0.5), disc(0.5), BOX, 100) == 1.0
    assert gg.volume_iou(disc(0.5), disc(0.5), BOX, 100) == 1.0


def test_similarity_of_nested_discs_matches_the_area_ratio():
    # Estimate = disc of radius 0.25 inside the true disc of 0.5: shared 1/4, nothing false.
    s = gg.shape_similarity(disc(0.5), disc(0.25), BOX, 400)
    assert s == pytest.approx(0.25, abs=0.01)
    # Estimate larger than the truth: shared = V(T), false = V(E) - V(T) = 3 V(T) -> 1 - 3 = -2.
    assert gg.shape_similarity(disc(0.25), disc(0.5), BOX, 400) == pytest.approx(-2.0, abs=0.05)
    assert gg.volume_iou(disc(0.5), disc(0.25), BOX, 400) == pytest.approx(0.25, abs=0.01)


def test_similarity_needs_a_true_volume():
    with pytest.raises(ValueError, match="no volume"):
        gg.shape_similarity(lambda x: np.ones(len(x)), disc(0.5), BOX, 20)


def test_metrics_count_grid_cells_exactly():
    # 1D grid x = 0, 0.1, ..., 1.0 (11 points). True inside: x < 0.45 (5 points, 0 to 0.4);
    # estimate inside: x < 0.65 (7 points). Shared 5, false 2, union 7.
    true = lambda x: x[:, 0] - 0.45  # noqa: E731
    est = lambda x: x[:, 0] - 0.65  # noqa: E731
    t, e = inside_masks(true, est, [[0.0], [1.0]], 11)
    assert t.tolist() == [True] * 5 + [False] * 6
    assert e.tolist() == [True] * 7 + [False] * 4
    assert gg.shape_similarity(true, est, [[0.0], [1.0]], 11) == (5 - 2) / 5
    assert gg.volume_iou(true, est, [[0.0], [1.0]], 11) == 5 / 7
    # missed volume only: the estimate is the first 3 points
    short = lambda x: x[:, 0] - 0.25  # noqa: E731
    assert gg.shape_similarity(true, short, [[0.0], [1.0]], 11) == 3 / 5
    assert gg.volume_iou(true, short, [[0.0], [1.0]], 11) == 3 / 5


def test_iou_of_two_empty_shapes_is_one_and_of_disjoint_shapes_zero():
    empty = lambda x: np.ones(len(x))  # noqa: E731
    assert gg.volume_iou(empty, empty, BOX, 20) == 1.0
    assert gg.volume_iou(disc(0.3, (-0.5, 0.0)), disc(0.3, (0.5, 0.0)), BOX, 60) == 0.0
    # disjoint: nothing shared, all of the estimate false, the same volume -> 0 - 1
    s = gg.shape_similarity(disc(0.3, (-0.5, 0.0)), disc(0.3, (0.5, 0.0)), BOX, 60)
    assert s == pytest.approx(-1.0, abs=1e-12)
