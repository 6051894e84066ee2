"""SparseGPIS from Python: against the exact GPIS, finite differences, incremental adds, pickling,
the prior far away, bad input, and fit_shape's choice of method."""

from __future__ import annotations

import copy
import pickle

import gpis_grasp as gg
import numpy as np
import pytest
from gpis_grasp import fit

KERNEL = gg.Matern52(0.15, 0.01)
NOISE = {"value_noise": 1e-6, "gradient_noise": 1e-3}


def sphere(n: int, rng: np.random.Generator, radius: float = 0.3):
    p = rng.normal(size=(n, 3))
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    return radius * p, p


def shell(n: int, rng: np.random.Generator, lo: float, hi: float, radius: float = 0.3):
    q, _ = sphere(n, rng, radius)
    return q * rng.uniform(lo, hi, size=(n, 1))


def test_one_cell_is_the_exact_gp():
    rng = np.random.default_rng(1058390)
    pts, nrm = sphere(80, rng)
    exact = gg.GPIS(KERNEL).add(pts, nrm, **NOISE)
    # Cell [-1, 1]^3 holds every point and has weight 1 within 0.5 of the origin.
    sparse = gg.SparseGPIS(KERNEL, cell_size=2.0, origin=[-1.0, -1.0, -1.0]).add(pts, nrm, **NOISE)
    q = shell(30, rng, 0.5, 1.5)
    a, b = exact.predict(q, hessian=True), sparse.predict(q, hessian=True)
    np.testing.assert_allclose(b.mean, a.mean, rtol=0, atol=1e-10)
    np.testing.assert_allclose(b.gradient, a.gradient, rtol=0, atol=1e-9)
    np.testing.assert_allclose(b.hessian, a.hessian, rtol=0, atol=1e-7)
    np.testing.assert_allclose(b.variance, a.variance, rtol=0, atol=1e-12)


def test_many_cells_stay_close_to_the_exact_gp_on_and_off_the_surface():
    rng = np.random.default_rng(1058390)
    pts, nrm = sphere(500, rng)
    exact = gg.GPIS(KERNEL).add(pts, nrm, **NOISE)
    sparse = gg.SparseGPIS(KERNEL, cell_size=0.25, margin=0.5).add(pts, nrm, **NOISE)
    assert sparse.num_cells > 20
    on, _ = sphere(200, rng)
    off = shell(200, rng, 0.8, 1.2)
    for q, mean_tol, grad_tol, var_tol in ((on, 1e-4, 1e-2, 1e-6), (off, 2e-3, 5e-2, 1e-4)):
        a, b = exact.predict(q), sparse.predict(q)
        np.testing.assert_allclose(b.mean, a.mean, rtol=0, atol=mean_tol)
        np.testing.assert_allclose(b.gradient, a.gradient, rtol=0, atol=grad_tol)
        np.testing.assert_allclose(b.variance, a.variance, rtol=0, atol=var_tol)
        # Each expert conditions on a subset of the data: its variance is not below the exact.
        assert np.all(b.variance >= a.variance - 1e-12)


def test_gradient_and_hessian_match_central_differences_across_levels():
    rng = np.random.default_rng(1058390)
    pts, nrm = sphere(300, rng)
    # Cells of 0.05 under a length scale of 0.2: a coarse level carries the residual off the
    # surface, so the blend of both levels is differentiated too.
    sparse = gg.SparseGPIS(gg.Matern52(0.2, 0.01), cell_size=0.05, margin=0.0)
    sparse.add(pts, nrm, **NOISE)
    assert sparse.coarse_cell_size > 0 and sparse.num_coarse_cells > 0
    q = shell(40, rng, 0.8, 1.2)
    p = sparse.predict(q, hessian=True, variance=False)
    # The weights change over 0.025; the blend's third derivatives reach ~1e5, so central
    # differences with step 1e-6 err by ~2e-8 (gradient) and ~1e-5 (Hessian).
    e = 1e-6
    for a in range(3):
        d = np.zeros(3)
        d[a] = e
        pp = sparse.predict(q + d, variance=False)
        pm = sparse.predict(q - d, variance=False)
        np.testing.assert_allclose((pp.mean - pm.mean) / (2 * e), p.gradient[:, a], atol=1e-6)
        np.testing.assert_allclose(
            (pp.gradient - pm.gradient) / (2 * e), p.hessian[:, a, :], rtol=2e-4, atol=2e-4
        )


def test_touches_one_at_a_time_equal_one_add():
    rng = np.random.default_rng(1058390)
    pts, nrm = sphere(260, rng)
    once = gg.SparseGPIS(KERNEL, cell_size=0.06, margin=0.25).add(pts, nrm, **NOISE)
    steps = gg.SparseGPIS(KERNEL, cell_size=0.06, margin=0.25).add(pts[:200], nrm[:200], **NOISE)
    for p, n in zip(pts[200:], nrm[200:]):
        steps.add(p, n, **NOISE)
    assert steps.num_cells == once.num_cells
    assert steps.num_coarse_cells == once.num_coarse_cells
    q = shell(50, rng, 0.9, 1.1)
    a, b = once.predict(q, hessian=True), steps.predict(q, hessian=True)
    # A Cholesky update and a refit differ by rounding only.
    np.testing.assert_allclose(b.mean, a.mean, rtol=0, atol=1e-9)
    np.testing.assert_allclose(b.gradient, a.gradient, rtol=0, atol=1e-7)
    np.testing.assert_allclose(b.hessian, a.hessian, rtol=0, atol=1e-5)
    np.testing.assert_allclose(b.variance, a.variance, rtol=0, atol=1e-11)


def test_pickle_and_copy_round_trip_bit_for_bit():
    rng = np.random.default_rng(1058390)
    pts, nrm = sphere(300, rng)
    gp = gg.SparseGPIS(KERNEL, prior_mean=0.5, normal_scale=2.0, cell_size=0.07)
    gp.add(pts, nrm, value_noise=rng.uniform(1e-6, 1e-4, 300), gradient_noise=1e-3)
    q = shell(40, rng, 0.8, 1.2)
    p = gp.predict(q, hessian=True)
    for other in (pickle.loads(pickle.dumps(gp)), gp.copy(), copy.deepcopy(gp)):
        assert type(other) is gg.SparseGPIS
        assert (other.cell_size, other.margin, other.overlap) == (
            gp.cell_size,
            gp.margin,
            gp.overlap,
        )
        np.testing.assert_array_equal(other.origin, gp.origin)
        r = other.predict(q, hessian=True)
        for name in ("mean", "gradient", "hessian", "variance"):
            np.testing.assert_array_equal(getattr(r, name), getattr(p, name))
    other = gp.copy().add(pts[:1] * 1.01, nrm[:1], **NOISE)
    assert other.num_observations == gp.num_observations + 1
    np.testing.assert_array_equal(gp.predict(q).mean, p.mean)


def test_far_from_the_data_is_the_prior_mean():
    rng = np.random.default_rng(1058390)
    pts, nrm = sphere(100, rng)
    prior = gg.SpherePotential([0.01, 0.0, 0.0], 0.28)
    gp = gg.SparseGPIS(KERNEL, prior_mean=prior, cell_size=0.1).add(pts, nrm, **NOISE)
    far = np.array([[2.0, 0.0, 0.0], [0.0, -1.5, 0.7], [1e6, 1e6, 1e6]])
    p = gp.predict(far, hessian=True)
    m = prior.evaluate(far, True, True)
    np.testing.assert_array_equal(p.mean, m.value)
    np.testing.assert_array_equal(p.gradient, m.gradient)
    np.testing.assert_array_equal(p.hessian, m.hessian)
    np.testing.assert_array_equal(p.variance, np.full(3, KERNEL.variance))


def test_potential_interface_and_translation():
    rng = np.random.default_rng(1058390)
    pts, nrm = sphere(200, rng)
    gp = gg.SparseGPIS(KERNEL, cell_size=0.1).add(pts, nrm, **NOISE)
    q = shell(5, rng, 0.9, 1.1)
    v = gp.evaluate(q, True, True)
    p = gp.predict(q, hessian=True, variance=False)
    np.testing.assert_array_equal(v.value, p.mean)
    np.testing.assert_array_equal(v.hessian, p.hessian)
    moved = gg.TranslatedPotential(gp, np.array([0.1, 0.0, 0.0]))
    np.testing.assert_allclose(moved.evaluate(q + [0.1, 0, 0]).value, p.mean, rtol=0, atol=1e-15)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"points": [[0.0, 0.0, np.nan]]}, "points row 0 holds NaN"),
        ({"normals": [[1.0, 0.0]]}, "normals has shape"),
        ({"normals": [[0.0, 0.0, 0.0]]}, "normals row 0 has zero length"),
        ({"value_noise": [-1.0]}, "value_noise holds a negative variance"),
        ({"values": [1.0, 2.0]}, "values has shape"),
        ({"point_covariance": np.ones((1, 2))}, "point_covariance has shape"),
    ],
)
def test_bad_input_raises_naming_the_argument_and_keeps_the_state(kwargs, match):
    rng = np.random.default_rng(1058390)
    pts, nrm = sphere(50, rng)
    gp = gg.SparseGPIS(KERNEL, cell_size=0.1).add(pts, nrm, **NOISE)
    before = gp.predict(pts[:5]).mean
    args = {"points": [[0.3, 0.0, 0.0]], "normals": [[1.0, 0.0, 0.0]]} | kwargs
    with pytest.raises(ValueError, match=match):
        gp.add(**args)
    assert gp.num_observations == 50
    np.testing.assert_array_equal(gp.predict(pts[:5]).mean, before)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"cell_size": 0.0}, "cell_size must be positive"),
        ({"cell_size": np.inf}, "cell_size must be positive"),
        ({"overlap": 0.5}, "overlap must be in"),
        ({"margin": -0.1}, "margin must be finite"),
        ({"cell_size": "a"}, "cell_size"),
    ],
)
def test_bad_grids_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gg.SparseGPIS(KERNEL, **kwargs)


def test_the_grid_is_chosen_by_the_first_add_and_shown():
    rng = np.random.default_rng(1058390)
    pts, nrm = sphere(2000, rng)
    gp = gg.SparseGPIS(KERNEL)
    assert gp.cell_size == 0 and gp.origin is None and "0 points" in repr(gp)
    gp.add(pts, nrm, **NOISE)
    assert 0 < gp.cell_size < 0.6 and gp.margin == 0.5
    occupied = {tuple(k) for k in np.floor((pts - gp.origin) / gp.cell_size).astype(int)}
    assert 8 < len(pts) / len(occupied) < 40  # about 16 points per occupied cell
    assert "SparseGPIS(Matern52" in repr(gp) and "2000 points" in repr(gp)
    few = gg.SparseGPIS(KERNEL).add(pts[:50], nrm[:50], **NOISE)
    assert few.max_cell_observations == 50  # one cell around them: the exact GP


def test_fit_shape_chooses_the_method_by_size(monkeypatch):
    rng = np.random.default_rng(1058390)
    pts, nrm = sphere(400, rng, radius=0.05)
    monkeypatch.setattr(fit, "HYPER_POINTS", 60)
    assert type(gg.fit_shape(pts, nrm)) is gg.GPIS
    monkeypatch.setattr(fit, "SPARSE_ABOVE", 300)
    auto = gg.fit_shape(pts, nrm)
    assert type(auto) is gg.SparseGPIS
    exact = gg.fit_shape(pts, nrm, method="exact")
    assert type(exact) is gg.GPIS
    sparse = gg.fit_shape(pts[:200], nrm[:200], method="sparse")
    assert type(sparse) is gg.SparseGPIS and sparse.num_observations == 200
    assert type(sparse.prior_mean) is fit.SuperquadricPotential
    # Above SPARSE_ABOVE: on the exact GP of the hyperparameter points (and the winding
    # number's values far from them), a shorter length scale; both interpolate the points.
    assert type(auto.prior_mean) is gg.GPIS
    has_normal = auto.prior_mean.observations["has_normal"]
    assert np.count_nonzero(has_normal) == 60 and np.all(has_normal[:60])
    assert auto.hyperparameters.length_scale == pytest.approx(
        fit.DENSE_LENGTH_SCALE * auto.prior_mean.hyperparameters.length_scale, rel=1e-12
    )
    # Points closer than DENSE_SPACINGS of the hyperparameter points' spacing: shorter still.
    monkeypatch.setattr(fit, "DENSE_SPACINGS", 1.0)
    closer = gg.fit_shape(pts, nrm)
    assert closer.hyperparameters.length_scale == pytest.approx(
        np.sqrt(60 / 400) * closer.prior_mean.hyperparameters.length_scale, rel=1e-12
    )
    np.testing.assert_allclose(auto.predict(pts).mean, exact.predict(pts).mean, atol=1e-5)
    with pytest.raises(ValueError, match="method must be"):
        gg.fit_shape(pts, nrm, method="dense")


def test_the_reach_grasp_controller_steps_on_it_as_on_the_exact_gp():
    from gpis_grasp.controller import ReachGraspController

    robot = gg.load_default_robot()
    rng = np.random.default_rng(1058390)
    pts, nrm = sphere(300, rng, radius=0.05)
    pts += [0.55, 0.0, 0.12]  # in front of the robot, as in the controller's tests
    kernel = gg.Matern52(0.05, 0.01)
    exact = gg.GPIS(kernel).add(pts, nrm, **NOISE)
    # One 2 m cell whose weight is 1 over the ball and the hand: the exact GP there, through the
    # Potential interface the controller calls every step.
    one = gg.SparseGPIS(kernel, cell_size=2.0, origin=[-0.45, -1.0, -0.45]).add(pts, nrm, **NOISE)
    # Small cells: far from all data the mean is exactly the prior (bias 1, no gradient), where
    # the exact GP still pulls a little; the controller runs on it all the same.
    small = gg.SparseGPIS(kernel, cell_size=0.04).add(pts, nrm, **NOISE)
    q = robot.home_posture()
    for _ in range(3):
        a = ReachGraspController(robot, exact).step(q)
        np.testing.assert_allclose(ReachGraspController(robot, one).step(q), a, rtol=0, atol=1e-9)
        assert np.all(np.isfinite(ReachGraspController(robot, small).step(q)))
        q = a


def test_an_empty_batch_of_queries_gives_empty_arrays_as_the_exact_gp_does():
    x = np.random.default_rng(3).normal(size=(50, 3)) * 0.05
    for model in (gg.GPIS, gg.SparseGPIS):
        p = model(gg.Matern52(0.05)).add(x).predict(np.zeros((0, 3)), hessian=True)
        assert p.mean.shape == (0,) and p.variance.shape == (0,), model
        assert p.gradient.shape == (0, 3) and p.hessian.shape == (0, 3, 3), model
        assert (
            model(gg.Matern52(0.05)).add(x).predict(np.zeros((0, 3)), variance=False).variance
            is None
        )
