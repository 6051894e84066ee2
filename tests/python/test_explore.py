from __future__ import annotations

import gpis_grasp as gg
import numpy as np
import pytest
from gpis_grasp.explore import (
    STRATEGIES,
    ExpectedReduction,
    MaxVariance,
    RandomSurface,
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
