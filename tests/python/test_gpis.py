"""The GPIS from Python: closed forms, dense references, incremental updates, bad input."""

from __future__ import annotations

import copy
import pickle
import warnings

import gpis_grasp as gg
import numpy as np
import pytest
from gpis_grasp.gpis import GPISWarning
from hypothesis import given, settings
from hypothesis import strategies as st

# The thin plate is a covariance only for points closer than its radius: 4 covers every test box.
KERNELS = [gg.SquaredExponential(0.25), gg.ThinPlate(4.0), gg.Matern52(0.3)]


def sphere(n: int, rng: np.random.Generator, radius: float = 0.3, dim: int = 3):
    p = rng.normal(size=(n, dim))
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    return radius * p, p


def dense_reference(kernel, points, normals, queries, value_noise, gradient_noise, bias=1.0):
    """Mean and variance by a dense solve over the joint covariance (all points with normals)."""
    n, d = points.shape
    K = kernel.joint_covariance(points, True)
    noise = np.tile(np.r_[value_noise, np.full(d, gradient_noise)], n)
    y = np.concatenate([np.r_[-bias, nrm] for nrm in normals])
    both = np.vstack([points, queries])
    Kall = kernel.joint_covariance(both, True)
    per = 1 + d
    obs_idx = np.arange(n * per)
    q_idx = n * per + np.arange(len(queries)) * per  # value entries of the queries
    Kq = Kall[np.ix_(q_idx, obs_idx)]
    A = K + np.diag(noise)
    mean = bias + Kq @ np.linalg.solve(A, y)
    var = kernel.variance - np.einsum("ij,ji->i", Kq, np.linalg.solve(A, Kq.T))
    return mean, var


@pytest.mark.parametrize("kernel", KERNELS, ids=lambda k: k.name)
def test_predict_equals_dense_solve(kernel):
    rng = np.random.default_rng(1058390)
    pts, nrm = sphere(12, rng)
    q = rng.uniform(-0.5, 0.5, size=(9, 3))
    gp = gg.GPIS(kernel).add(pts, normals=nrm, value_noise=1e-4, gradient_noise=1e-2)
    p = gp.predict(q)
    mean, var = dense_reference(kernel, pts, nrm, q, 1e-4, 1e-2)
    np.testing.assert_allclose(p.mean, mean, rtol=0, atol=1e-9)
    np.testing.assert_allclose(p.variance, np.maximum(var, 0), rtol=0, atol=1e-9)
    assert p.hessian is None


@pytest.mark.parametrize("kernel", KERNELS, ids=lambda k: k.name)
def test_gradient_and_hessian_match_central_differences(kernel):
    rng = np.random.default_rng(1058390)
    pts, nrm = sphere(25, rng)
    gp = gg.GPIS(kernel).add(pts, normals=nrm)
    q = rng.uniform(-0.4, 0.4, size=(5, 3))
    p = gp.predict(q, hessian=True)
    h = 1e-5  # central differences: truncation h^2 |f'''| ~ 1e-8, rounding eps / h ~ 1e-11
    for a in range(3):
        e = np.zeros(3)
        e[a] = h
        plus, minus = gp.predict(q + e), gp.predict(q - e)
        np.testing.assert_allclose(p.gradient[:, a], (plus.mean - minus.mean) / (2 * h), atol=1e-7)
        np.testing.assert_allclose(
            p.hessian[:, :, a], (plus.gradient - minus.gradient) / (2 * h), atol=1e-6
        )
    np.testing.assert_allclose(p.hessian, np.swapaxes(p.hessian, 1, 2), atol=1e-12)


def test_noise_free_gp_reproduces_its_data():
    rng = np.random.default_rng(1058390)
    x = rng.uniform(-1, 1, size=(15, 2))
    y = rng.normal(size=15)
    gp = gg.GPIS(gg.SquaredExponential(0.5), prior_mean=0.0).add(x, values=y, value_noise=1e-12)
    p = gp.predict(x)
    np.testing.assert_allclose(p.mean, y, atol=1e-5)
    assert np.all(p.variance < 1e-6)


def test_incremental_add_equals_refit():
    rng = np.random.default_rng(1058390)
    pts, nrm = sphere(80, rng)
    once = gg.GPIS(gg.SquaredExponential(0.3)).add(pts, normals=nrm)
    inc = gg.GPIS(gg.SquaredExponential(0.3))
    for chunk in np.array_split(np.arange(80), [30, 31, 50, 79]):
        inc.add(pts[chunk], normals=nrm[chunk])
    np.testing.assert_allclose(inc.alpha, once.alpha, rtol=1e-9, atol=1e-9)
    q = rng.uniform(-0.5, 0.5, size=(50, 3))
    np.testing.assert_allclose(inc.predict(q).mean, once.predict(q).mean, rtol=1e-9, atol=1e-12)


def test_papers_one_dimensional_example():
    # Paper Fig. 2: the object is the segment [2, 3]; bias 1; both ends observed with normals.
    gp = gg.GPIS(gg.SquaredExponential(0.5), prior_mean=1.0)
    gp.add([[2.0], [3.0]], normals=[[-1.0], [1.0]], value_noise=1e-8, gradient_noise=1e-8)
    p = gp.predict(np.array([[2.0], [3.0], [2.5], [1.0], [4.0]]))
    np.testing.assert_allclose(p.mean[:2], 0.0, atol=1e-6)
    assert p.mean[2] < 0 and p.mean[3] > 0 and p.mean[4] > 0
    np.testing.assert_allclose(p.gradient[:2, 0], [-1.0, 1.0], atol=1e-6)
    # After one observation (the paper's left panel) the far end is still believed empty.
    one = gg.GPIS(gg.SquaredExponential(0.5)).add([2.0], normals=[-1.0], value_noise=1e-8)
    assert one.predict([[3.0]]).mean[0] > 0


@pytest.mark.parametrize("dim", [2, 3])
def test_circle_and_sphere_reconstruction(dim):
    rng = np.random.default_rng(1058390)
    pts, nrm = sphere(150 if dim == 3 else 40, rng, dim=dim)
    gp = gg.GPIS(gg.SquaredExponential(0.3)).add(pts, normals=nrm)
    test_pts, test_nrm = sphere(60, rng, dim=dim)
    p = gp.predict(test_pts)
    np.testing.assert_allclose(p.mean, 0.0, atol=0.02)
    g = p.gradient / np.linalg.norm(p.gradient, axis=1, keepdims=True)
    assert np.min(np.sum(g * test_nrm, axis=1)) > 0.98
    inside = gp.predict(0.2 * test_pts).mean
    outside = gp.predict(2.0 * test_pts).mean
    assert np.all(inside < 0) and np.all(outside > 0)


def test_value_only_observations_and_off_surface_values():
    rng = np.random.default_rng(1058390)
    pts, _ = sphere(100, rng, dim=2)
    gp = gg.GPIS(gg.SquaredExponential(0.3)).add(pts)
    gp.add([[0.0, 0.0]], values=[-0.5])  # a known inside point
    assert gp.num_observations == 101 and gp.num_unknowns == 101
    assert gp.predict([[0.0, 0.0]]).mean[0] == pytest.approx(-0.5, abs=1e-2)
    assert gp.predict([[0.0, 0.9]]).mean[0] > 0


def test_per_axis_gradient_noise_and_point_covariance_shapes():
    rng = np.random.default_rng(1058390)
    pts, nrm = sphere(20, rng)
    gp = gg.GPIS(gg.SquaredExponential(0.3))
    gp.add(pts, normals=nrm, value_noise=np.full(20, 1e-4), gradient_noise=np.full((20, 3), 1e-2))
    cov = np.tile(np.diag([1e-4, 1e-6, 1e-6]), (5, 1, 1))
    x = 0.31 * nrm[:5] / 0.3
    g = gp.predict(x).gradient  # without a normal, g is the posterior gradient before the add
    gp.add(x, point_covariance=cov)
    expected = np.einsum("ni,nij,nj->n", g, cov, g)
    np.testing.assert_allclose(gp.observations["input_noise"][20:], expected, rtol=1e-12)
    # the diagonal form means the same
    c2 = gg.GPIS(gg.SquaredExponential(0.3)).add(pts, normals=nrm)
    c2.add(x, point_covariance=np.tile([1e-4, 1e-6, 1e-6], (5, 1)))
    np.testing.assert_allclose(c2.observations["input_noise"][20:], expected, rtol=1e-12)


def test_duplicate_points_without_noise_warn_and_stay_finite():
    gp = gg.GPIS(gg.SquaredExponential(0.2))
    with pytest.warns(GPISWarning) as record:
        gp.add([[0.1, 0.0], [0.1, 0.0]], values=[0.0, 0.3], value_noise=0.0)
    messages = [str(w.message) for w in record]
    assert any("jitter" in m for m in messages), messages
    # The two values at one point contradict each other, and the warning says by how much.
    assert any("values from 0 to 0.3 (0.3 apart" in m for m in messages), messages
    assert 0 < gp.jitter <= 1e-4
    p = gp.predict([[0.1, 0.0], [0.5, 0.5]], hessian=True)
    assert np.all(np.isfinite(p.mean)) and np.all(np.isfinite(p.hessian))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"points": np.zeros((3, 4))}, "points"),
        ({"points": [[0.0, np.nan, 0.0]]}, "points row 0"),
        ({"points": [[0.0, 0.0, np.inf]]}, "points row 0"),
        ({"points": np.zeros((2, 3)), "normals": np.zeros((3, 3))}, "normals"),
        ({"points": np.zeros((1, 3)), "normals": np.zeros((1, 3))}, "zero length"),
        ({"points": np.zeros((2, 3)), "values": [0.0]}, "values"),
        ({"points": np.zeros((2, 3)), "value_noise": -1.0}, "value_noise"),
        ({"points": np.zeros((2, 3)), "gradient_noise": np.ones((2, 2))}, "gradient_noise"),
        ({"points": np.zeros((2, 3)), "point_covariance": np.ones((2, 4))}, "point_covariance"),
        ({"points": np.zeros((2, 2))}, "dimension 2"),
    ],
)
def test_bad_input_raises_and_keeps_state(kwargs, match):
    rng = np.random.default_rng(1058390)
    pts, nrm = sphere(10, rng)
    gp = gg.GPIS(gg.SquaredExponential(0.3)).add(pts, normals=nrm)
    alpha = gp.alpha.copy()
    with pytest.raises(ValueError, match=match):
        gp.add(**kwargs)
    assert gp.num_observations == 10
    np.testing.assert_array_equal(gp.alpha, alpha)


def test_bad_queries_and_empty_gp():
    with pytest.raises(ValueError, match="dimension is unknown"):
        gg.GPIS(gg.SquaredExponential(0.3)).predict([[0.0, 0.0]])
    gp = gg.GPIS(gg.SquaredExponential(0.3)).add([[0.0, 0.0]])
    with pytest.raises(ValueError, match="queries"):
        gp.predict(np.zeros((4, 3)))
    with pytest.raises(ValueError, match="queries row 1"):
        gp.predict([[0.0, 0.0], [np.nan, 0.0]])


def test_a_flat_array_is_one_point_once_the_dimension_is_known():
    rng = np.random.default_rng(1058390)
    pts, nrm = sphere(10, rng)
    x, n = 1.05 * pts[0], nrm[0]
    flat = gg.GPIS(gg.SquaredExponential(0.3)).add(pts, normals=nrm)
    flat.add(np.array(x), normals=np.array(n), gradient_noise=[1e-2, 1e-2, 1e-3])
    rows = gg.GPIS(gg.SquaredExponential(0.3)).add(pts, normals=nrm)
    rows.add(x[None, :], normals=n[None, :], gradient_noise=[[1e-2, 1e-2, 1e-3]])
    assert flat.num_observations == 11 and flat.num_unknowns == 11 * 4  # one touch, not three
    np.testing.assert_array_equal(flat.alpha, rows.alpha)
    p_flat, p_rows = flat.predict(np.array(x)), flat.predict(x[None, :])
    assert p_flat.mean.shape == (1,) and p_flat.gradient.shape == (1, 3)
    np.testing.assert_array_equal(p_flat.mean, p_rows.mean)
    # A prior-mean potential fixes the dimension before any data: the first flat add is one point.
    prior = gg.GPIS(gg.SquaredExponential(0.3), prior_mean=gg.ConstantPotential(3, 1.0))
    prior.add(np.array(x), normals=np.array(n), point_covariance=np.full(3, 1e-6))
    assert prior.num_observations == 1 and prior.observations["has_normal"].tolist() == [True]
    # A 1D GPIS reads a flat array as that many points.
    line = gg.GPIS(gg.SquaredExponential(0.5)).add([[2.0]])
    line.add([3.0, 4.0])
    assert line.num_observations == 3 and line.predict([2.5, 3.5, 5.0]).mean.shape == (3,)
    with pytest.raises(ValueError, match=r"points has shape \(2,\): expected \(N, 3\)"):
        flat.add(np.array([0.1, 0.2]))


def test_an_empty_gpis_refuses_a_flat_array_and_says_how_to_shape_it():
    gp = gg.GPIS(gg.SquaredExponential(0.3))
    with pytest.raises(ValueError, match=r"points has shape \(3,\).*reshape\(1, -1\)"):
        gp.add(np.array([0.1, 0.2, 0.3]), normals=np.array([1.0, 0.0, 0.0]))
    with pytest.raises(ValueError, match=r"queries has shape \(3,\).*reshape\(-1, 1\)"):
        gp.predict(np.array([0.1, 0.2, 0.3]))
    assert gp.num_observations == 0 and gp.dim == 0
    # rows fix the dimension, so the normal of that one point may be flat
    gp.add([[0.1, 0.2, 0.3]], normals=np.array([1.0, 0.0, 0.0]))
    assert gp.num_observations == 1 and gp.dim == 3
    # a single number is one 1D point either way
    assert gg.GPIS(gg.SquaredExponential(0.3)).add([2.0]).dim == 1


def test_reprs_name_kernel_hyperparameters_prior_and_observations():
    assert repr(gg.SquaredExponential(0.05)) == "SquaredExponential(length_scale=0.05, variance=1)"
    assert repr(gg.ThinPlate(4.0, 2.5)) == "ThinPlate(radius=4, variance=2.5)"
    assert repr(gg.Matern52(0.125)) == "Matern52(length_scale=0.125, variance=1)"
    rng = np.random.default_rng(1058390)
    pts, nrm = sphere(30, rng)
    gp = gg.GPIS(gg.SquaredExponential(0.05))
    assert repr(gp) == (
        "GPIS(SquaredExponential(length_scale=0.05, variance=1), prior_mean=1.0, 0 points, "
        "dim unknown)"
    )
    gp.add(pts, normals=nrm).add(0.5 * pts[:4])
    assert repr(gp) == (
        "GPIS(SquaredExponential(length_scale=0.05, variance=1), prior_mean=1.0, "
        "34 points (30 with normals), dim=3)"
    )
    assert repr(gp.hyperparameters) == (
        "Hyperparameters(length_scale=0.05, variance=1, value_noise_scale=1, "
        "gradient_noise_scale=1, normal_scale=1)"
    )
    scaled = gg.GPIS(gg.Matern52(0.2), prior_mean=gg.ConstantPotential(2, 0.5), normal_scale=20)
    assert repr(scaled) == (
        "GPIS(Matern52(length_scale=0.2, variance=1), prior_mean=ConstantPotential(dim=2, "
        "value=0.5), normal_scale=20, 0 points, dim=2)"
    )


def test_prior_mean_potential_is_refined_by_data():
    prior = gg.ConstantPotential(3, 0.5)
    gp = gg.GPIS(gg.SquaredExponential(0.3), prior_mean=prior)
    assert gp.dim == 3
    np.testing.assert_allclose(gp.predict([[1.0, 2.0, 3.0]]).mean, 0.5)
    gp.add([[0.0, 0.0, 0.0]], value_noise=1e-10)
    assert abs(gp.predict([[0.0, 0.0, 0.0]]).mean[0]) < 1e-6
    # A GPIS is itself a potential: one GP can be the prior mean of another.
    second = gg.GPIS(gg.SquaredExponential(0.3), prior_mean=gp)
    np.testing.assert_allclose(
        second.predict([[0.1, 0.0, 0.0]]).mean, gp.predict([[0.1, 0, 0]]).mean
    )


def test_python_potential_as_prior_mean():
    class Plane(gg.Potential):
        def dim(self) -> int:
            return 2

        def evaluate_batch(self, points, gradient, hessian):
            g = np.tile([0.0, 1.0], (len(points), 1))
            return points[:, 1], g if gradient else None, np.zeros((len(points), 2, 2))

    gp = gg.GPIS(gg.SquaredExponential(0.3), prior_mean=Plane())
    p = gp.predict([[0.3, 0.7]])
    np.testing.assert_allclose(p.mean, [0.7])
    np.testing.assert_allclose(p.gradient, [[0.0, 1.0]])


def test_log_marginal_likelihood_gradient_matches_finite_differences():
    rng = np.random.default_rng(1058390)
    pts, nrm = sphere(15, rng)
    gp = gg.GPIS(gg.Matern52(0.3)).add(pts, normals=nrm, value_noise=1e-3, gradient_noise=1e-2)
    # normal_scale away from 1, so that a missing factor in its derivative would show
    gp.set_hyperparameters(gg.Hyperparameters(0.3, 1.0, 1.0, 1.0, 2.5))
    g = np.asarray(gp.log_marginal_likelihood_gradient())
    h0 = gp.hyperparameters
    fields = [
        "length_scale",
        "variance",
        "value_noise_scale",
        "gradient_noise_scale",
        "normal_scale",
    ]
    eps = 1e-5
    for k, name in enumerate(fields):
        vals = []
        for s in (eps, -eps):
            c = gp.copy()
            hh = gg.Hyperparameters(h0.length_scale, h0.variance, 1.0, 1.0, 2.5)
            setattr(hh, name, getattr(hh, name) * np.exp(s))
            c.set_hyperparameters(hh)
            vals.append(c.log_marginal_likelihood())
        # LML ~ 1e2; central differences good to ~1e-6 relative here.
        assert g[k] == pytest.approx((vals[0] - vals[1]) / (2 * eps), rel=1e-5, abs=1e-4)


def rounded_box(n, rng, half):
    """n points with normals on the superellipsoid |x/a|^4 + |y/b|^4 + |z/c|^4 = 1, and its
    potential (a scaled distance, negative inside)."""
    half = np.asarray(half)
    p = rng.normal(size=(n, 3))
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    x = p * (np.sum(np.abs(p / half) ** 4, axis=1) ** -0.25)[:, None]
    nrm = np.sign(x) * np.abs(x / half) ** 3 / half
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)

    def truth(q):
        return np.sum(np.abs(q / half) ** 4, axis=1) ** 0.25 - 1.0

    return x, nrm, truth


@pytest.mark.parametrize("size", [0.05, 0.12, 0.25])
@pytest.mark.parametrize("start", [0.01, 1.0])
def test_fit_hyperparameters_gives_good_shapes_in_metres(size, start):
    # A rounded box of size x 0.7 size x 0.5 size metres, 200 points with normals, 1 mm noise.
    rng = np.random.default_rng(1058390)
    half = 0.5 * size * np.array([1.0, 0.7, 0.5])
    x, nrm, truth = rounded_box(200, rng, half)
    x += rng.normal(scale=1e-3, size=x.shape)
    gp = gg.GPIS(gg.SquaredExponential(start)).add(
        x, normals=nrm, value_noise=1e-6, gradient_noise=1e-2
    )
    before = gp.log_marginal_likelihood()
    res = gp.fit_hyperparameters()
    assert gp.log_marginal_likelihood() >= before
    assert res.hyperparameters.length_scale == gp.hyperparameters.length_scale
    box = [-1.5 * half, 1.5 * half]
    assert gg.shape_similarity(truth, gp, box, 40) > 0.9


def test_copy_is_independent():
    gp = gg.GPIS(gg.SquaredExponential(0.3)).add([[0.0, 0.0]])
    c = copy.deepcopy(gp)
    c.add([[0.5, 0.5]])
    assert gp.num_observations == 1 and c.num_observations == 2
    assert isinstance(c, gg.GPIS)


def test_gpis_pickles_exactly():
    rng = np.random.default_rng(1058390)
    pts, nrm = sphere(20, rng)
    gp = gg.GPIS(gg.Matern52(0.3), prior_mean=0.8, normal_scale=1.5)
    gp.add(pts[:10], normals=nrm[:10], gradient_noise=np.full((10, 3), 1e-2))
    gp.add(pts[10:] * 1.1, point_covariance=np.tile([1e-4, 1e-4, 1e-3], (10, 1)))
    back = pickle.loads(pickle.dumps(gp))
    assert isinstance(back, gg.GPIS) and back.kernel.name == "Matern52"
    assert back.prior_mean == 0.8 and back.hyperparameters.normal_scale == 1.5
    q = rng.uniform(-0.5, 0.5, size=(30, 3))
    a, b = gp.predict(q, hessian=True), back.predict(q, hessian=True)
    for name in ("mean", "gradient", "hessian", "variance"):
        np.testing.assert_allclose(getattr(b, name), getattr(a, name), rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(back.observations["input_noise"], gp.observations["input_noise"])
    empty = pickle.loads(pickle.dumps(gg.GPIS(gg.SquaredExponential(0.2))))
    assert empty.num_observations == 0


def test_kernels_pickle():
    for k in KERNELS:
        k2 = pickle.loads(pickle.dumps(k))
        assert (k2.name, k2.length_scale, k2.variance) == (k.name, k.length_scale, k.variance)


def test_sample_prior_shape_is_deterministic_for_a_seed():
    a = gg.sample_prior_shape(gg.SquaredExponential(0.3), [[-1, -1], [1, 1]], 15, rng=7)
    b = gg.sample_prior_shape(gg.SquaredExponential(0.3), [[-1, -1], [1, 1]], 15, rng=7)
    q = np.random.default_rng(1).uniform(-1, 1, size=(20, 2))
    np.testing.assert_array_equal(a.predict(q).mean, b.predict(q).mean)
    assert a.num_observations == 15


def test_sample_prior_shape_has_the_prior_spread():
    # The sequentially drawn values are an exact prior sample: their spread matches the kernel.
    vals = np.concatenate(
        [
            gg.sample_prior_shape(
                gg.SquaredExponential(0.2), [[0, 0], [1, 1]], 5, rng=s
            ).observations["values"]
            for s in range(200)
        ]
    )
    assert np.mean(vals) == pytest.approx(1.0, abs=0.1)
    assert np.std(vals) == pytest.approx(1.0, abs=0.1)


coords = st.floats(-1.0, 1.0, allow_nan=False)


@settings(max_examples=30, deadline=None)
@given(
    pts=st.lists(st.tuples(coords, coords, coords), min_size=1, max_size=6),
    kind=st.sampled_from(range(3)),
)
def test_joint_covariance_is_symmetric_psd(pts, kind):
    k = KERNELS[kind]
    K = k.joint_covariance(np.array(pts), True)
    np.testing.assert_allclose(K, K.T, atol=1e-12)
    assert np.linalg.eigvalsh(K).min() >= -1e-8 * max(1.0, np.abs(K).max())


@settings(max_examples=25, deadline=None)
@given(shift=st.tuples(coords, coords, coords), seed=st.integers(0, 2**32 - 1))
def test_predictions_are_translation_invariant(shift, seed):
    rng = np.random.default_rng(seed)
    pts, nrm = sphere(8, rng)
    q = rng.uniform(-0.5, 0.5, size=(4, 3))
    s = np.array(shift)
    a = gg.GPIS(gg.SquaredExponential(0.3)).add(pts, normals=nrm).predict(q)
    b = gg.GPIS(gg.SquaredExponential(0.3)).add(pts + s, normals=nrm).predict(q + s)
    np.testing.assert_allclose(a.mean, b.mean, atol=1e-8)
    np.testing.assert_allclose(a.gradient, b.gradient, atol=1e-7)
    np.testing.assert_allclose(a.variance, b.variance, atol=1e-8)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), kind=st.sampled_from(range(3)))
def test_variance_lies_between_zero_and_prior(seed, kind):
    rng = np.random.default_rng(seed)
    k = KERNELS[kind]
    pts, nrm = sphere(10, rng)
    v = gg.GPIS(k).add(pts, normals=nrm).predict(rng.uniform(-1, 1, size=(30, 3))).variance
    assert np.all(v >= 0) and np.all(v <= k.variance)


def test_strided_queries_give_the_same_prediction():
    # Every other row of a larger array: rows with an outer stride, mapped without a copy by the
    # bindings and made dense inside; also through the Potential interface.
    rng = np.random.default_rng(1058390)
    pts, nrm = sphere(20, rng)
    gp = gg.GPIS(gg.SquaredExponential(0.3)).add(pts, normals=nrm)
    big = rng.uniform(-0.5, 0.5, size=(40, 3))
    strided, dense = big[::2], np.ascontiguousarray(big[::2])
    a, b = gp.predict(strided, hessian=True), gp.predict(dense, hessian=True)
    np.testing.assert_array_equal(a.mean, b.mean)
    np.testing.assert_array_equal(a.hessian, b.hessian)
    np.testing.assert_array_equal(gp.evaluate(strided).gradient, b.gradient)


def test_evaluation_does_not_depend_on_where_the_scratch_lands() -> None:
    # The per-thread scratch is reallocated when a larger GPIS is evaluated; the sums must not
    # change with its address (Eigen's vectorised sums peel off an alignment-dependent head).
    rng = np.random.default_rng(0)
    u = rng.normal(size=(250, 3))
    u /= np.linalg.norm(u, axis=1)[:, None]
    gp = gg.GPIS(gg.SquaredExponential(0.05, 1.0), prior_mean=1.0, normal_scale=10.0)
    gp.add(0.05 * u[:125], value_noise=1e-3)
    gp.add(0.05 * u[125:], normals=u[125:], value_noise=1e-6, gradient_noise=0.1)
    q = rng.uniform(-0.08, 0.08, (4, 3))
    ref = gp.evaluate(q, True, True)
    for n in (300, 500, 800, 1200, 1800, 2400):
        big = gg.GPIS(gg.SquaredExponential(0.05, 1.0), prior_mean=1.0)
        big.add(rng.uniform(-1.0, 1.0, (n, 3)), value_noise=1e-2)
        big.evaluate(q[:1], True, True)  # grows this thread's scratch: a new buffer
        again = gp.evaluate(q, True, True)
        np.testing.assert_array_equal(again.value, ref.value)
        np.testing.assert_array_equal(again.gradient, ref.gradient)
        np.testing.assert_array_equal(again.hessian, ref.hessian)


# ---- input the GP refuses at the Python edge ----
@pytest.mark.parametrize(
    ("argument", "call"),
    [
        ("points", lambda gp: gp.add(np.ones((2, 3)) + 0.5j)),
        ("normals", lambda gp: gp.add(np.ones((1, 3)), normals=np.ones((1, 3), complex))),
        ("values", lambda gp: gp.add(np.ones((2, 3)), values=np.ones(2, complex))),
        ("value_noise", lambda gp: gp.add(np.ones((1, 3)), value_noise=1e-4 + 0j)),
        ("gradient_noise", lambda gp: gp.add(np.ones((1, 3)), gradient_noise=[1j, 1, 1])),
        ("point_covariance", lambda gp: gp.add(np.ones((1, 3)), point_covariance=np.eye(3) * 1j)),
        ("queries", lambda gp: gp.predict(np.zeros((2, 3), complex))),
        ("queries", lambda gp: gp.predict([[0.0, 0.0, 1j]])),
    ],
)
def test_complex_input_is_refused_and_keeps_the_gp(argument, call) -> None:
    gp = gg.GPIS(gg.SquaredExponential(0.3)).add(*sphere(6, np.random.default_rng(1058390)))
    before = gp.predict(np.zeros((1, 3))).mean.copy()
    with pytest.raises(ValueError, match=f"{argument} holds complex numbers"):
        call(gp)
    assert gp.num_observations == 6
    np.testing.assert_array_equal(gp.predict(np.zeros((1, 3))).mean, before)


@pytest.mark.parametrize("argument", ["points", "queries"])
def test_none_and_text_are_refused_by_name(argument) -> None:
    gp = gg.GPIS(gg.SquaredExponential(0.3)).add(np.zeros((1, 3)))
    call = gp.add if argument == "points" else gp.predict
    with pytest.raises(ValueError, match=f"{argument} is None"):
        call(None)
    with pytest.raises(ValueError, match=f"{argument} must hold real numbers"):
        call([["a", "b", "c"]])


def test_prior_mean_and_normal_scale_must_be_real_numbers() -> None:
    with pytest.raises(ValueError, match="prior_mean holds complex"):
        gg.GPIS(gg.SquaredExponential(0.3), prior_mean=1 + 1j)
    with pytest.raises(ValueError, match="prior_mean is None"):
        gg.GPIS(gg.SquaredExponential(0.3), prior_mean=None)
    with pytest.raises(ValueError, match="normal_scale has shape"):
        gg.GPIS(gg.SquaredExponential(0.3), normal_scale=[1.0, 2.0])


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"length_scale_bounds": (-1, 1)}, r"length_scale_bounds is \(-1.0, 1.0\)"),
        ({"length_scale_bounds": (0.5, 0.1)}, "0 < lo <= hi"),
        ({"length_scale_bounds": (0.1, np.inf)}, "finite"),
        ({"length_scale_bounds": (0.1, 0.2, 0.3)}, r"shape \(3,\)"),
        ({"variance_bounds": (0.0, 1.0)}, "variance_bounds"),
        ({"noise_scale_bounds": (np.nan, 1.0)}, "noise_scale_bounds"),
        ({"normal_scale_bounds": (1j, 2.0)}, "normal_scale_bounds holds complex"),
        ({"maxiter": -1}, "maxiter must be an integer >= 1, got -1"),
        ({"maxiter": 0}, "maxiter"),
        ({"maxiter": 2.5}, "maxiter"),
        ({"maxiter": True}, "maxiter"),
        ({"ftol": 0.0}, "ftol must be positive and finite"),
        ({"ftol": np.nan}, "ftol"),
        ({"ftol": "1e-5"}, "ftol"),
    ],
)
def test_fit_hyperparameters_refuses_bad_bounds_and_iterations(kwargs, match) -> None:
    gp = gg.GPIS(gg.SquaredExponential(0.3)).add(*sphere(8, np.random.default_rng(1058390)))
    h = gp.hyperparameters
    with pytest.raises(ValueError, match=match):
        gp.fit_hyperparameters(**kwargs)
    assert gp.hyperparameters.length_scale == h.length_scale  # nothing was tried


# ---- no silent non-finite output ----
@pytest.mark.parametrize("r2", [np.nan, -1.0, np.inf])
def test_kernel_radial_refuses_what_is_not_a_squared_distance(r2) -> None:
    for k in (gg.SquaredExponential(0.3), gg.Matern52(0.3), gg.ThinPlate(1.0)):
        with pytest.raises(ValueError, match="r2 must be a finite squared distance >= 0"):
            k.radial(r2)
        with pytest.raises(ValueError, match="r2 must be"):
            k.radial_dlog_length_scale(r2)
    with pytest.raises(ValueError, match="ThinPlate kernel's r"):
        gg.ThinPlate(1.0).radial(1e300)


@pytest.mark.parametrize("kernel", [gg.SquaredExponential(0.05), gg.Matern52(0.05)])
def test_far_queries_give_the_prior_with_zero_gradient_and_hessian(kernel) -> None:
    rng = np.random.default_rng(1058390)
    pts, nrm = sphere(30, rng)
    gp = gg.GPIS(kernel, prior_mean=0.5).add(pts, normals=nrm, value_noise=1e-4)
    far = np.array([[1e154, 0.0, 0.0], [0.0, -1e300, 0.0], [1e300, 1e300, 1e300], [1e3, 0, 0]])
    p = gp.predict(far, hessian=True)
    np.testing.assert_array_equal(p.mean, 0.5)
    np.testing.assert_array_equal(p.gradient, 0.0)
    np.testing.assert_array_equal(p.hessian, 0.0)
    np.testing.assert_array_equal(p.variance, kernel.variance)


def test_thin_plate_refuses_queries_beyond_its_range() -> None:
    rng = np.random.default_rng(1058390)
    pts, nrm = sphere(30, rng)
    gp = gg.GPIS(gg.ThinPlate(1.0)).add(pts, normals=nrm, value_noise=1e-4)
    p = gp.predict([[1e30, 0.0, 0.0]], hessian=True)
    assert np.all(np.isfinite(p.mean)) and np.all(np.isfinite(p.variance))
    with pytest.raises(ValueError, match=r"queries holds a coordinate of magnitude 1e\+300"):
        gp.predict([[1e300, 0.0, 0.0]])


def test_coordinates_values_and_bias_beyond_1e150_are_refused() -> None:
    rng = np.random.default_rng(1058390)
    pts, nrm = sphere(20, rng)
    gp = gg.GPIS(gg.SquaredExponential(0.3)).add(pts, normals=nrm, value_noise=1e-4)
    alpha = gp.alpha.copy()
    with pytest.raises(ValueError, match=r"points holds a magnitude above 1e150 \(largest"):
        gp.add(pts * 1e300)
    with pytest.raises(ValueError, match="values holds a magnitude above 1e150"):
        gp.add(pts[:2] * 0.5, values=[0.0, 1e200])
    np.testing.assert_array_equal(gp.alpha, alpha)
    with pytest.raises(ValueError, match=r"prior_mean \(bias\) 1e\+308 is beyond \+-1e150"):
        gg.GPIS(gg.SquaredExponential(0.3), prior_mean=1e308)
    edge = gg.GPIS(gg.SquaredExponential(0.3), prior_mean=1e150).add(pts, normals=nrm)
    p = edge.predict(pts * 1.1, hessian=True)
    assert np.all(np.isfinite(p.gradient)) and np.all(np.isfinite(p.hessian))


def test_point_covariance_must_be_positive_semidefinite() -> None:
    gp = gg.GPIS(gg.SquaredExponential(0.3))
    # Symmetric with a positive diagonal, but its eigenvalues are 3, 1 and -1 (x 1e-4).
    bad = np.array([[[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]]]) * 1e-4
    with pytest.raises(ValueError, match="point_covariance row 0 is not positive semi-definite"):
        gp.add([[0.1, 0.0, 0.0]], normals=[[1.0, 0.0, 0.0]], point_covariance=bad)
    assert gp.num_observations == 0


def test_incremental_zero_noise_copies_warn_when_they_raise_the_jitter() -> None:
    rng = np.random.default_rng(1058390)
    pts = rng.uniform(-0.3, 0.3, (20, 3))
    gp = gg.GPIS(gg.SquaredExponential(0.2)).add(pts, value_noise=0.0)
    assert gp.jitter == 0.0
    raised = 0
    for i in range(200):
        before = gp.jitter
        with warnings.catch_warnings(record=True) as record:
            warnings.simplefilter("always")
            gp.add(pts[i % 20 : i % 20 + 1], value_noise=0.0)
        messages = [str(w.message) for w in record if issubclass(w.category, GPISWarning)]
        if gp.jitter > before:
            raised += 1
            assert len(messages) == 1 and "added diagonal jitter" in messages[0], messages
        else:
            assert messages == []
    assert raised >= 1 and gp.jitter > 0.0


def test_contradicting_values_at_one_point_are_reported_with_their_spread() -> None:
    gp = gg.GPIS(gg.SquaredExponential(0.2))
    with pytest.warns(GPISWarning) as record:
        gp.add(np.tile([0.1, -0.2, 0.3], (50, 1)), values=np.arange(50.0), value_noise=1e-4)
    messages = [str(w.message) for w in record]
    assert any(
        "50 observations at (0.1, -0.2, 0.3) have values from 0 to 49 (49 apart" in m
        for m in messages
    ), messages
    assert gp.predict([[0.1, -0.2, 0.3]]).mean[0] == pytest.approx(24.5, abs=0.5)


def test_adds_beyond_the_available_memory_raise_memory_error_and_keep_the_state() -> None:
    # 200,000 points with normals need a 4.7 TiB factor: refused before it is allocated, so the
    # test itself needs a few megabytes.
    rng = np.random.default_rng(1058390)
    pts = rng.uniform(-1.0, 1.0, (200_000, 3))
    empty = gg.GPIS(gg.SquaredExponential(0.1))
    with pytest.raises(
        MemoryError,
        match=r"^200000 observations with normals need 800000 unknowns: the Gram factor needs "
        r"4768\.4 GiB, more than the [0-9.]+ [GM]iB available; use fewer points or a sparse GPIS$",
    ):
        empty.add(pts, normals=pts)
    assert empty.num_observations == 0

    x, nrm = sphere(10, rng)
    gp = gg.GPIS(gg.SquaredExponential(0.3)).add(x, normals=nrm)
    alpha = gp.alpha.copy()
    with pytest.raises(MemoryError, match=r"200010 observations \(10 with normals\) need 200040"):
        gp.add(pts)
    assert gp.num_observations == 10
    np.testing.assert_array_equal(gp.alpha, alpha)
    np.testing.assert_allclose(gp.predict(x).mean, 0.0, atol=1e-2)


def test_a_freed_large_factor_is_kept_for_the_next_fit_until_released() -> None:
    rng = np.random.default_rng(1058393)
    x, nrm = sphere(420, rng)  # 1680 unknowns: a 35 MB factor storage
    gg.release_recycled_memory()
    first = gg.GPIS(gg.SquaredExponential(0.25)).add(x, normals=nrm)
    mean = first.predict(x[:5]).mean
    del first
    kept = gg.recycled_memory_bytes()
    assert kept >= 32 << 20
    second = gg.GPIS(gg.SquaredExponential(0.25)).add(x, normals=nrm)
    assert gg.recycled_memory_bytes() == 0  # the second fit writes into it
    np.testing.assert_array_equal(second.predict(x[:5]).mean, mean)
    del second
    assert gg.release_recycled_memory() == kept
    assert gg.recycled_memory_bytes() == 0
    small = gg.GPIS(gg.SquaredExponential(0.25)).add(x[:50], normals=nrm[:50])
    del small
    assert gg.recycled_memory_bytes() == 0  # small factors are not kept


def test_fit_hyperparameters_runs_numpy_and_scipy_blas_on_one_thread_and_restores_them() -> None:
    import scipy.optimize  # noqa: F401 - loads scipy's BLAS
    from gpis_grasp.gpis import _numpy_scipy_blas_on_one_thread
    from threadpoolctl import threadpool_info

    def theirs() -> dict[str, int]:
        roots = ("numpy", "scipy")
        return {
            i["filepath"]: i["num_threads"]
            for i in threadpool_info()
            if i["user_api"] == "blas" and any(f"/{r}" in i["filepath"] for r in roots)
        }

    before = theirs()
    with _numpy_scipy_blas_on_one_thread():
        inside = theirs()
    assert set(inside) == set(before)
    assert all(n == 1 for n in inside.values())
    assert theirs() == before
    # The fit itself finds the same hyperparameters with either ftol on an easy problem.
    rng = np.random.default_rng(1058390)
    gp = gg.GPIS(gg.SquaredExponential(0.3)).add(*sphere(30, rng))
    loose = gp.copy()
    gp.fit_hyperparameters()
    loose.fit_hyperparameters(ftol=1e-5)
    assert loose.hyperparameters.length_scale == pytest.approx(
        gp.hyperparameters.length_scale, 1e-2
    )
