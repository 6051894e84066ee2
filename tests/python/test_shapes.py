"""Analytic shape potentials from Python (derivatives, bad input, as a GPIS prior mean) and
fitted_gpis."""

from __future__ import annotations

import gpis_grasp
import numpy as np
import pytest
from gpis_grasp.objects import OBJECTS
from gpis_grasp.scene import Placement
from gpis_grasp.shapes import fitted_gpis

RNG_SEED = 1058390


@pytest.mark.parametrize("kind", ["ball", "can", "box"])
def test_gradient_and_hessian_match_central_differences(kind: str) -> None:
    pot = OBJECTS[kind].potential(Placement(0.5, 0.05, 0.3))
    rng = np.random.default_rng(RNG_SEED)
    x = pot.centre + rng.uniform(-0.12, 0.12, size=(30, 3))
    v = pot.evaluate(x, True, True)
    h = 1e-6
    for k in range(3):
        e = np.zeros(3)
        e[k] = h
        vp, vm = pot.evaluate(x + e, True), pot.evaluate(x - e, True)
        # Central differences: O(h^2 f''') truncation, well below these tolerances at h = 1e-6 m.
        np.testing.assert_allclose(v.gradient[:, k], (vp.value - vm.value) / (2 * h), atol=1e-5)
        np.testing.assert_allclose(
            v.hessian[:, :, k], (vp.gradient - vm.gradient) / (2 * h), rtol=1e-4, atol=1e-3
        )


def test_bad_arguments_raise_value_error_naming_them() -> None:
    with pytest.raises(ValueError, match="radius"):
        gpis_grasp.SpherePotential(np.zeros(3), 0.0)
    with pytest.raises(ValueError, match="centre"):
        gpis_grasp.SpherePotential(np.array([np.nan, 0, 0]), 0.1)
    with pytest.raises(ValueError, match="height"):
        gpis_grasp.CylinderPotential(np.zeros(3), 0.03, -1.0)
    with pytest.raises(ValueError, match="size"):
        gpis_grasp.BoxPotential(np.zeros(3), np.array([0.1, 0.0, 0.1]))
    with pytest.raises(ValueError, match="world_R_box"):
        gpis_grasp.BoxPotential(np.zeros(3), np.ones(3), 2 * np.eye(3))


def test_shape_is_a_potential_usable_as_gpis_prior_mean() -> None:
    ball = gpis_grasp.SpherePotential(np.array([0.5, 0.0, 0.75]), 0.045)
    assert isinstance(ball, gpis_grasp.Potential)
    gp = gpis_grasp.GPIS(gpis_grasp.SquaredExponential(0.05), prior_mean=ball)
    x = np.array([[0.5, 0.0, 0.9], [0.6, 0.1, 0.75]])
    # No observations: the posterior mean is the prior mean.
    np.testing.assert_allclose(gp.predict(x).mean, ball.evaluate(x).value, rtol=0, atol=1e-12)


def test_fitted_gpis_is_near_zero_on_the_true_surface() -> None:
    obj, pl = OBJECTS["can"], Placement(0.5, 0.0)
    gp = fitted_gpis(obj, pl, count=100, rng=np.random.default_rng(RNG_SEED))
    assert gp.num_observations == 100
    pts, _ = obj.sample_surface(pl, 50, np.random.default_rng(7))
    # 2 mm point noise at a surface slope of about 1: |f| of the order of the noise.
    assert np.abs(gp.predict(pts, variance=False).mean).max() < 0.02
    assert gp.predict(obj.centre(pl)[None] + np.array([[0.0, 0.0, 0.3]])).mean[0] > 0.9
    # the default generator is seeded: the same fit twice
    a, b = fitted_gpis(obj, pl, count=30), fitted_gpis(obj, pl, count=30)
    np.testing.assert_array_equal(a.observations["points"], b.observations["points"])
