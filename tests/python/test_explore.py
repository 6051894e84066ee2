from __future__ import annotations

import gpis_grasp as gg
import numpy as np
import pytest
from gpis_grasp.explore import (
    STRATEGIES,
    ExpectedReduction,
    MaxVariance,
    RandomSurface,
    curve_candidates,
    make_strategy,
    surface_candidates,
)

CENTRE = np.array([0.5, 0.0, 0.8])
RADIUS = 0.05
BOUNDS = np.array([CENTRE - 0.08, CENTRE + 0.08])


def _seen_on_one_side() -> gg.GPIS:
    """A GPIS about a sphere prior, touched 30 times on its +x half only."""
    prior = gg.SpherePotential(CENTRE, RADIUS, 0.1)
    gp = gg.GPIS(gg.SquaredExponential(0.03, 0.03), prior_mean=prior, normal_scale=10.0)
    rng = np.random.default_rng(3)
    u = rng.normal(size=(200, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    u = u[u[:, 0] > 0.3][:30]
    gp.add(CENTRE + RADIUS * u, value_noise=1e-6)
    return gp


def test_candidates_lie_on_the_surface_with_outward_normals_above_min_z():
    gp = _seen_on_one_side()
    c = surface_candidates(gp, BOUNDS, resolution=32, min_z=CENTRE[2] - 0.02)
    r = np.linalg.norm(c.points - CENTRE, axis=1)
    assert len(c) > 50 and np.abs(r - RADIUS).max() < 0.004  # about a grid step
    radial = (c.points - CENTRE) / r[:, None]
    assert np.min(np.sum(radial * c.normals, axis=1)) > 0.9
    assert c.points[:, 2].min() > CENTRE[2] - 0.02
    # the areas add up to the kept part of the sphere (a cap above z = centre - 2 cm)
    cap = 2 * np.pi * RADIUS * (RADIUS + 0.02)
    assert c.areas.sum() == pytest.approx(cap, rel=0.1)
    few = surface_candidates(gp, BOUNDS, max_count=20, rng=np.random.default_rng(0))
    assert len(few) == 20 and few.areas.sum() == pytest.approx(4 * np.pi * RADIUS**2, rel=0.1)


def test_the_active_strategies_choose_the_side_no_touch_has_seen():
    gp = _seen_on_one_side()
    c = surface_candidates(gp, BOUNDS, resolution=32)
    rng = np.random.default_rng(0)
    for strategy in (MaxVariance(), ExpectedReduction()):
        i = strategy.select(gp, c, rng)
        assert c.points[i, 0] < CENTRE[0] - 0.01, strategy.name  # on the unseen -x half
    # the fantasised touch it picks lowers the summed variance more than random picks do
    i = ExpectedReduction().select(gp, c, rng)

    def after(k: int) -> float:
        g = gp.copy()
        g.add(c.points[k : k + 1], value_noise=1e-6)
        v = g.predict(c.points, gradient=False).variance
        return float(np.sum(c.areas * v))

    random = [after(int(k)) for k in rng.choice(len(c), size=10, replace=False)]
    assert after(i) < min(random)


def test_random_surface_draws_by_area():
    gp = _seen_on_one_side()
    c = surface_candidates(gp, BOUNDS, resolution=24)
    rng = np.random.default_rng(1)
    picks = np.array([RandomSurface().select(gp, c, rng) for _ in range(3000)])
    # uniform over the sphere: the picks' mean is near its centre, both halves drawn alike
    assert np.linalg.norm(c.points[picks].mean(axis=0) - CENTRE) < 0.005
    assert abs(np.mean(c.points[picks, 0] < CENTRE[0]) - 0.5) < 0.05


def test_bad_requests_are_refused_by_name():
    gp = _seen_on_one_side()
    with pytest.raises(ValueError, match="unknown strategy 'closest'"):
        make_strategy("closest")
    assert sorted(STRATEGIES) == ["active", "expected-reduction", "random"]
    assert make_strategy("random").name == "random"
    far = BOUNDS + 1.0  # a box away from the object
    with pytest.raises(ValueError, match="no surface inside bounds"):
        surface_candidates(gp, far)
    with pytest.raises(ValueError, match="no surface above z"):
        surface_candidates(gp, BOUNDS, min_z=CENTRE[2] + 0.2)
    with pytest.raises(ValueError, match="bounds must be finite"):
        surface_candidates(gp, BOUNDS[::-1])


# ------------------------------------------------------------------ 2D candidates (curves)

CENTRE_2D = np.array([0.3, -0.2])
RADIUS_2D = 0.4
BOUNDS_2D = np.array([[-0.5, -1.0], [1.0, 0.5]])


def _circle(x: np.ndarray) -> np.ndarray:
    """A signed distance: any potential (here a callable) has candidates."""
    return np.linalg.norm(x - CENTRE_2D, axis=1) - RADIUS_2D


def test_curve_candidates_lie_on_the_curve_with_outward_normals_and_lengths() -> None:
    c = curve_candidates(_circle, BOUNDS_2D, resolution=80)
    r = np.linalg.norm(c.points - CENTRE_2D, axis=1)
    assert c.points.shape[1] == 2 and len(c) > 100
    assert np.abs(r - RADIUS_2D).max() < 2e-3  # marching squares, a fraction of a grid step
    radial = (c.points - CENTRE_2D) / r[:, None]
    np.testing.assert_allclose(np.sum(radial * c.normals, axis=1), 1.0, atol=1e-6)
    # the lengths add up to the polygon's perimeter, a little under the circle's
    assert c.areas.sum() == pytest.approx(2 * np.pi * RADIUS_2D, rel=2e-3)
    few = curve_candidates(_circle, BOUNDS_2D, resolution=80, max_count=25)
    # a subset stands for the whole curve: its lengths scaled up by how many it stands for
    assert len(few) == 25 and few.areas.sum() == pytest.approx(c.areas.sum(), rel=0.05)
    drawn = curve_candidates(_circle, BOUNDS_2D, 80, max_count=25, rng=np.random.default_rng(0))
    assert len(drawn) == 25 and not np.array_equal(drawn.points, few.points)


def test_curve_candidates_of_an_open_curve_weigh_its_ends_by_half_a_segment() -> None:
    # a line x = 0.25 across the box: one open polyline, its length the box's height
    c = curve_candidates(lambda x: x[:, 0] - 0.25, BOUNDS_2D, resolution=31)
    assert c.areas.sum() == pytest.approx(1.5, rel=1e-12)
    np.testing.assert_allclose(c.normals, np.tile([1.0, 0.0], (len(c), 1)), atol=1e-9)


def test_the_active_strategies_choose_the_unseen_side_in_2d() -> None:
    gp = gg.GPIS(gg.SquaredExponential(0.3))
    a = np.linspace(-1.2, 1.2, 9)  # touches on the +x side of the circle only
    u = np.stack([np.cos(a), np.sin(a)], axis=1)
    touches = CENTRE_2D + RADIUS_2D * u
    gp.add(touches, normals=u, value_noise=1e-6, gradient_noise=1e-4)
    c = curve_candidates(gp, BOUNDS_2D, resolution=60)
    near = np.linalg.norm(c.points[:, None] - touches[None], axis=2).min(axis=1)
    assert near.min() < 0.02  # the estimate passes through the touches ...
    rng = np.random.default_rng(0)
    for strategy in (MaxVariance(), ExpectedReduction()):
        i = strategy.select(gp, c, rng)
        # ... and the choice is on its far, unseen side, about the farthest from every touch
        assert near[i] > 0.9 * near.max() and c.points[i, 0] < 0.4, strategy.name
    assert 0 <= RandomSurface().select(gp, c, rng) < len(c)


def test_curve_candidates_refuse_bad_requests_by_name() -> None:
    with pytest.raises(ValueError, match="no surface inside bounds"):
        curve_candidates(_circle, BOUNDS_2D + 5.0)
    with pytest.raises(ValueError, match=r"bounds must be finite \(2, 2\)"):
        curve_candidates(_circle, BOUNDS_2D[::-1])
    with pytest.raises(ValueError, match=r"bounds must be finite \(2, 2\)"):
        curve_candidates(_circle, BOUNDS)  # a 3D box: surface_candidates' job
    with pytest.raises(ValueError, match="resolution must be >= 4"):
        curve_candidates(_circle, BOUNDS_2D, resolution=3)
