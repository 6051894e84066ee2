"""Level sets and the paper's shape metric on shapes with known answers."""

from __future__ import annotations

import gpis_grasp as gg
import numpy as np
import pytest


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


def test_level_set_in_2d_is_the_circle():
    lines = gg.zero_level_set(disc(0.5, (0.1, 0.0)), BOX, 101)
    assert len(lines) == 1
    r = np.linalg.norm(lines[0] - [0.1, 0.0], axis=1)
    np.testing.assert_allclose(r, 0.5, atol=2e-3)


def test_level_set_in_3d_of_a_gpis_sphere():
    rng = np.random.default_rng(1058390)
    p = rng.normal(size=(200, 3))
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    gp = gg.GPIS(gg.SquaredExponential(0.2)).add(0.1 * p, normals=p)
    verts, faces, normals = gg.zero_level_set(gp, [[-0.2] * 3, [0.2] * 3], 41)
    assert faces.shape[1] == 3 and len(verts) > 100
    np.testing.assert_allclose(np.linalg.norm(verts, axis=1), 0.1, atol=3e-3)
    # normals point outwards
    assert np.mean(np.sum(normals * verts, axis=1) > 0) > 0.99


def test_level_set_in_1d_and_empty_3d():
    gp = gg.GPIS(gg.SquaredExponential(0.5)).add(
        [[2.0], [3.0]], normals=[[-1.0], [1.0]], value_noise=1e-8
    )
    np.testing.assert_allclose(gg.zero_level_set(gp, [[0.0], [5.0]], 501), [2.0, 3.0], atol=1e-3)
    v, f, n = gg.zero_level_set(lambda x: np.ones(len(x)), [[0, 0, 0], [1, 1, 1]], 5)
    assert len(v) == 0 and len(f) == 0


def test_bad_bounds_and_resolution():
    with pytest.raises(ValueError, match="bounds"):
        gg.grid_points([[0, 0], [0, 1]], 10)
    with pytest.raises(ValueError, match="resolution"):
        gg.grid_points(BOX, 1)
