"""Grids and zero level sets in 1D, 2D and 3D of shapes with known answers."""

from __future__ import annotations

import gpis_grasp as gg
import numpy as np
import pytest
from gpis_grasp.levelset import potential_values


def disc(radius, center=(0.0, 0.0)):
    c = np.asarray(center)
    return lambda x: np.linalg.norm(x - c, axis=1) - radius


BOX = [[-1.0, -1.0], [1.0, 1.0]]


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


def test_level_set_in_1d_interpolates_the_crossing_linearly():
    # f linear: the crossing between two grid points is exact, not snapped to the grid
    crossings = gg.zero_level_set(lambda x: x[:, 0] - 0.537, [[0.0], [1.0]], 11)
    np.testing.assert_allclose(crossings, [0.537], rtol=0, atol=1e-15)


def test_grid_points_in_c_order_with_a_resolution_per_axis():
    axes, pts = gg.grid_points([[0.0, -1.0], [1.0, 1.0]], (3, 5))
    np.testing.assert_allclose(axes[0], [0.0, 0.5, 1.0], rtol=0, atol=0)
    np.testing.assert_allclose(axes[1], [-1.0, -0.5, 0.0, 0.5, 1.0], rtol=0, atol=0)
    assert pts.shape == (15, 2)
    np.testing.assert_allclose(pts[:6], [[0, -1], [0, -0.5], [0, 0], [0, 0.5], [0, 1], [0.5, -1]])
    # the grid's values reshape to (r_1, r_2) with index [i, j] at (axes[0][i], axes[1][j])
    _, f = gg.evaluate_grid(lambda x: 10 * x[:, 0] + x[:, 1], [[0.0, -1.0], [1.0, 1.0]], (3, 5))
    assert f.shape == (3, 5)
    np.testing.assert_allclose(f[2, 1], 10 * 1.0 - 0.5, rtol=1e-15)


def test_potential_values_of_a_gpis_an_analytic_shape_and_a_callable_agree():
    ball = gg.SpherePotential([0.0, 0.0, 0.0], 0.5)
    pts = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [0.0, 1.0, 0.0]])
    analytic = potential_values(ball, pts)
    np.testing.assert_allclose(analytic, ball.evaluate(pts, gradient=False).value, rtol=0, atol=0)
    gp = gg.GPIS(gg.SquaredExponential(0.5)).add(pts, values=analytic, value_noise=1e-10)
    np.testing.assert_allclose(potential_values(gp, pts), analytic, atol=1e-6)
    np.testing.assert_allclose(potential_values(lambda x: x[:, 1], pts), [0.0, 0.0, 1.0])


def test_bad_bounds_and_resolution():
    with pytest.raises(ValueError, match="bounds"):
        gg.grid_points([[0, 0], [0, 1]], 10)
    with pytest.raises(ValueError, match="resolution"):
        gg.grid_points(BOX, 1)


def test_bad_bounds_shape_and_bad_potentials_are_named():
    with pytest.raises(ValueError, match=r"bounds has shape \(3, 2\)"):
        gg.grid_points([[0, 0], [1, 1], [2, 2]], 10)
    with pytest.raises(ValueError, match=r"potential returned shape \(1,\), expected \(4,\)"):
        gg.evaluate_grid(lambda x: np.zeros(1), BOX, 2)
    with pytest.raises(TypeError, match="potential must be"):
        potential_values(0.5, np.zeros((2, 2)))


# ---- grids refused by name ----
@pytest.mark.parametrize(
    ("bounds", "resolution", "match"),
    [
        (np.array(BOX) * 1j, 8, "bounds holds complex numbers"),
        (None, 8, "bounds is None"),
        (BOX, None, "resolution is None"),
        (BOX, 2.5, "resolution must be whole numbers"),
        (BOX, np.nan, "resolution must be whole numbers"),
        (BOX, (3, 4, 5), r"resolution has shape \(3,\): expected a number or \(2,\)"),
        (BOX, 3 + 0j, "resolution holds complex numbers"),
    ],
)
def test_grid_points_refuse_bad_bounds_and_resolutions(bounds, resolution, match) -> None:
    with pytest.raises(ValueError, match=match):
        gg.grid_points(bounds, resolution)
