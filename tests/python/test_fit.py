"""fit_shape against shapes with known answers, at 1 cm and 1 m; its superquadric prior mean; the
calibration of its variance; fit_hyperparameters' default bounds under a constant prior mean."""

from __future__ import annotations

import math
import pickle

import gpis_grasp as gg
import numpy as np
import pytest
from gpis_grasp.fit import SuperquadricPotential, fit_superquadric

CENTRE = np.array([0.3, -0.2, 0.5])


def superquadric_surface(
    n: int, rng: np.random.Generator, half: np.ndarray, e1: float, e2: float
) -> tuple[np.ndarray, np.ndarray]:
    """n points (angle-uniform, not area-uniform) on an axis-aligned superquadric about the
    origin with semi-axes half, and their outward unit normals (grad F)."""
    u = rng.normal(size=(n, 3))
    F = (np.abs(u[:, 0] / half[0]) ** (2 / e2) + np.abs(u[:, 1] / half[1]) ** (2 / e2)) ** (
        e2 / e1
    ) + np.abs(u[:, 2] / half[2]) ** (2 / e1)
    x = u * (F ** (-e1 / 2))[:, None]
    p = SuperquadricPotential(np.zeros(3), np.eye(3), half, (e1, e2))
    g = p.evaluate(x).gradient
    return x, g / np.linalg.norm(g, axis=1, keepdims=True)


def box_surface(
    n: int, rng: np.random.Generator, half: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """n area-uniform points on an axis-aligned box about the origin, with face normals."""
    areas = np.array([half[1] * half[2], half[0] * half[2], half[0] * half[1]] * 2)
    face = rng.choice(6, size=n, p=areas / areas.sum())
    axis, sign = face % 3, np.where(face < 3, 1.0, -1.0)
    x = rng.uniform(-half, half, size=(n, 3))
    x[np.arange(n), axis] = sign * half[axis]
    nrm = np.zeros((n, 3))
    nrm[np.arange(n), axis] = sign
    return x, nrm


def box_distance(x: np.ndarray, half: np.ndarray) -> np.ndarray:
    q = np.abs(x) - half
    return np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)


def l_surface(
    rng: np.random.Generator, per_box: int, base_half, post_centre, post_half, scale: float
) -> tuple[np.ndarray, np.ndarray]:
    """Points with normals on an L: a base box about the origin and a post box, each box's
    faces outside the other (per_box drawn on each before that), in random order; sizes times
    scale."""
    boxes = [(np.zeros(3), np.asarray(base_half) * scale)]
    boxes.append((np.asarray(post_centre) * scale, np.asarray(post_half) * scale))
    pts, nrm = [], []
    for i, (c, h) in enumerate(boxes):
        x, n = box_surface(per_box, rng, h)
        oc, oh = boxes[1 - i]
        keep = box_distance(x + c - oc, oh) > -1e-12
        pts.append(x[keep] + c)
        nrm.append(n[keep])
    perm = rng.permutation(sum(len(p) for p in pts))
    return np.vstack(pts)[perm], np.vstack(nrm)[perm]


def iou(truth, estimate, half: np.ndarray) -> float:
    """Volume IoU on a 32^3 grid over the shape's box grown by 30 %: voxels of 1/20 of the
    smallest dimension or finer, so discretisation alone costs a few per cent at most."""
    box = np.array([CENTRE - 1.3 * half, CENTRE + 1.3 * half])
    return gg.volume_iou(truth, estimate, box, 32)


@pytest.mark.parametrize("size", [0.01, 1.0])
def test_sphere_is_recovered_at_1_cm_and_1_m(size):
    # A sphere is in the prior's family: the fit is exact up to the grid (IoU > 0.97).
    rng = np.random.default_rng(1058390)
    r = 0.5 * size
    nrm = rng.normal(size=(80, 3))
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    gp = gg.fit_shape(CENTRE + r * nrm, nrm)
    truth = lambda x: np.linalg.norm(x - CENTRE, axis=1) - r  # noqa: E731
    assert iou(truth, gp, np.full(3, r)) > 0.97
    # f reads as a signed distance: about -r at the centre, slope 1 at the surface
    p = gp.predict(CENTRE + np.array([[0.0, 0.0, 0.0], [r, 0.0, 0.0]]))
    assert p.mean[0] < -0.5 * r
    np.testing.assert_allclose(p.gradient[1], [1.0, 0.0, 0.0], atol=0.05)


@pytest.mark.parametrize("size", [0.01, 1.0])
def test_box_is_solid_and_close_at_1_cm_and_1_m(size):
    # A box is outside the family (its edges are sharp; exponents stop at 0.25): the estimate is
    # its rounded version, IoU > 0.9 (a superquadric with exponents 0.25 has IoU 0.96 with it).
    rng = np.random.default_rng(1058390)
    half = 0.5 * size * np.array([1.0, 0.6, 0.4])
    x, nrm = box_surface(80, rng, half)
    gp = gg.fit_shape(CENTRE + x, nrm)
    assert iou(lambda q: box_distance(q - CENTRE, half), gp, half) > 0.9
    assert gp.predict(CENTRE[None]).mean[0] < 0.0


def test_superquadric_is_recovered_and_the_estimate_scales_with_the_object():
    rng = np.random.default_rng(1058390)
    half = np.array([0.5, 0.35, 0.25])
    x, nrm = superquadric_surface(80, rng, half, 0.5, 0.8)
    truth = SuperquadricPotential(CENTRE, np.eye(3), half, (0.5, 0.8))
    big = gg.fit_shape(CENTRE + x, nrm)
    assert iou(truth, big, half) > 0.95
    # the same points in centimetres give the same shape, scaled
    small = gg.fit_shape(CENTRE + 0.01 * x, nrm)
    q = rng.uniform(-1.2, 1.2, size=(500, 3)) * half
    f_big = big.predict(CENTRE + q, gradient=False, variance=False).mean
    f_small = small.predict(CENTRE + 0.01 * q, gradient=False, variance=False).mean
    np.testing.assert_allclose(0.01 * f_big, f_small, atol=2e-3 * 0.01)


def test_prior_is_fitted_from_one_side():
    # The points a camera above sees of an ellipsoid (normals up): the fit completes the bottom.
    rng = np.random.default_rng(1058390)
    half = np.array([0.06, 0.04, 0.03])
    x, nrm = superquadric_surface(400, rng, half, 1.0, 1.0)
    top = nrm[:, 2] > 0.2
    p = fit_superquadric(CENTRE + x[top], nrm[top])
    np.testing.assert_allclose(p.centre, CENTRE, atol=2e-3)
    np.testing.assert_allclose(np.sort(p.semi_axes), np.sort(half), rtol=0.05)


def test_variance_is_calibrated_on_a_sphere():
    # Noisy points (1 mm along the normal, 0.1 rad normals) on a 10 cm sphere; on true surface
    # points not used for the fit, |mean| / sd < 1.96 for 85-99 % of them.
    rng = np.random.default_rng(1058390)
    r = 0.05
    nrm = rng.normal(size=(100, 3))
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    x = CENTRE + (r + rng.normal(scale=1e-3, size=(100, 1))) * nrm
    noisy = nrm + rng.normal(scale=0.1, size=nrm.shape)
    gp = gg.fit_shape(x, noisy, value_noise=1e-6, gradient_noise=0.01)
    u = rng.normal(size=(400, 3))
    held_out = CENTRE + r * u / np.linalg.norm(u, axis=1, keepdims=True)
    p = gp.predict(held_out, gradient=False)
    z = p.mean / np.sqrt(p.variance)
    assert 0.85 <= np.mean(np.abs(z) < 1.96) <= 0.99


@pytest.mark.parametrize(
    ("scale", "saturate", "taper"),
    [(1.0, False, 0.0), (10.0, False, 0.0), (3.0, True, 0.0), (1.0, False, -0.8), (3.0, True, 0.6)],
)
def test_superquadric_potential_derivatives_match_finite_differences(scale, saturate, taper):
    rng = np.random.default_rng(1058390)
    R = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    for e in [(1.0, 1.0), (0.5, 0.8), (0.25, 0.25)]:
        p = SuperquadricPotential(CENTRE, R, [0.3, 0.2, 0.1], e, scale, saturate, taper)
        x = CENTRE + rng.normal(scale=0.3, size=(50, 3))
        v = p.evaluate(x, gradient=True, hessian=True)
        h = 1e-6  # central differences: error ~ h^2 |f'''| ~ 1e-10, rounding ~ 1e-16 / h
        eye = np.eye(3)
        g_fd = np.stack(
            [
                (p.evaluate(x + h * eye[k]).value - p.evaluate(x - h * eye[k]).value) / (2 * h)
                for k in range(3)
            ],
            axis=1,
        )
        H_fd = np.stack(
            [
                (p.evaluate(x + h * eye[k]).gradient - p.evaluate(x - h * eye[k]).gradient)
                / (2 * h)
                for k in range(3)
            ],
            axis=2,
        )
        np.testing.assert_allclose(v.gradient, g_fd, atol=1e-7)
        np.testing.assert_allclose(v.hessian, H_fd, atol=1e-5 * max(1.0, np.abs(H_fd).max()))
        # finite (and smooth) through the centre and on the frame's axes
        c = p.evaluate(
            CENTRE + np.array([[0.0, 0, 0], [0, 0, 1e-9], [1e-9, 0, 0]]) @ R.T, hessian=True
        )
        assert np.all(np.isfinite(c.value)) and np.all(np.isfinite(c.hessian))
        assert np.all(c.value < 0.0)
        if saturate:  # tanh of the scaled potential: bounded, the same zero set
            plain = SuperquadricPotential(CENTRE, R, [0.3, 0.2, 0.1], e, scale, taper=taper)
            np.testing.assert_allclose(v.value, np.tanh(plain.evaluate(x).value), atol=1e-15)
        p2 = pickle.loads(pickle.dumps(p))
        np.testing.assert_array_equal(p2.evaluate(x, hessian=True).hessian, v.hessian)


@pytest.mark.parametrize("taper", [-0.7, 0.4])
def test_a_tapered_superquadric_is_the_cross_section_scaled_along_its_axis(taper):
    """On a tapered ellipsoid's surface (the untapered one's points, x and y times f(z)) f = 0;
    the cross-section at height z is the middle one times f(z) = 1 + taper h(z / a3): narrower at
    the top for a negative taper; far outside f stays finite and positive."""
    rng = np.random.default_rng(5)
    a = np.array([0.04, 0.03, 0.06])
    u = rng.normal(size=(300, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)  # the unit sphere: F(u) = 1 for e = (1, 1)
    v = u[:, 2]
    f = 1.0 + taper * v * (1.0 + v**8) ** -0.125
    z = np.column_stack([a[0] * u[:, 0] * f, a[1] * u[:, 1] * f, a[2] * v])
    p = SuperquadricPotential(CENTRE, np.eye(3), a, (1.0, 1.0), taper=taper)
    np.testing.assert_allclose(p.evaluate(CENTRE + z).value, 0.0, atol=1e-12)
    np.testing.assert_allclose(p.radial_distance(CENTRE + z), 0.0, atol=1e-12)
    assert np.all(p.evaluate(CENTRE + 0.97 * z).value < 0.0)
    # 10% beyond the untapered ellipsoid's cross-section at heights +-0.8 a3: outside at the
    # narrow end, inside at the wide one
    w = 1.1 * a[0] * math.sqrt(1.0 - 0.8**2)
    top_bottom = p.evaluate(CENTRE + np.array([[w, 0.0, 0.8 * a[2]], [w, 0.0, -0.8 * a[2]]]))
    outside = top_bottom.value > 0.0
    assert outside[0] == (taper < 0.0) and outside[1] == (taper > 0.0)
    far = CENTRE + rng.normal(size=(50, 3)) * 10.0
    assert np.all(np.isfinite(p.evaluate(far, hessian=True).hessian))
    assert np.all(p.evaluate(far).value > 0.0)
    back = pickle.loads(pickle.dumps(p))
    assert back.taper == taper and "taper" in repr(back)


def test_fit_shape_pickles_and_keeps_its_prior():
    rng = np.random.default_rng(1058390)
    x, nrm = box_surface(30, rng, np.array([0.05, 0.03, 0.02]))
    gp = gg.fit_shape(CENTRE + x, nrm)
    back = pickle.loads(pickle.dumps(gp))
    q = CENTRE + rng.uniform(-0.06, 0.06, size=(20, 3))
    np.testing.assert_allclose(back.predict(q).mean, gp.predict(q).mean, rtol=1e-10, atol=1e-12)
    assert isinstance(back.prior_mean, SuperquadricPotential)


def cube_surface(n: int, rng: np.random.Generator, half: float):
    return box_surface(n, rng, np.full(3, half))


def test_fit_hyperparameters_defaults_do_not_choose_a_shell():
    # A 1 m cube, 120 points with face normals: the likelihood alone prefers a length scale of
    # about 0.2 of the cube, and the centre returns to the bias (f > 0, a shell). With a constant
    # prior mean the default bounds keep it at least one extent, and the centre is inside.
    rng = np.random.default_rng(1058390)
    x, nrm = cube_surface(120, rng, 0.5)

    def fitted(**kw):
        gp = gg.GPIS(gg.SquaredExponential(0.05), 1.0)
        gp.add(CENTRE + x, normals=nrm, value_noise=1e-6, gradient_noise=1e-3)
        gp.fit_hyperparameters(**kw)
        return gp

    short = fitted(length_scale_bounds=(0.01, 10.0))
    assert short.predict(CENTRE[None], gradient=False).mean[0] > 0.0  # the shell, as measured
    gp = fitted()
    assert gp.hyperparameters.length_scale >= 1.0 - 1e-9
    assert gp.predict(CENTRE[None], gradient=False).mean[0] < 0.0


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (dict(points=np.zeros((2, 3))), "points has 2 rows"),
        (dict(points=np.zeros((10, 3))), "all the same point"),
        (dict(points=[[0, 0, 0], [1, 0, 0], [0, np.nan, 0]]), "points holds NaN"),
        (dict(points=[[0, 0, 0], [1, 0, 0], [0, np.inf, 0]]), "points holds NaN or inf"),
        (dict(points=np.eye(3), normals=np.eye(3)[:2]), r"normals has shape \(2, 3\)"),
        (dict(points=np.eye(3), normals=[[1, 0, 0], [0, 1, 0], [0, 0, np.nan]]), "normals holds"),
        (dict(points=np.eye(3), normals=[[1, 0, 0], [0, 1, 0], [0, 0, 0]]), "zero vectors"),
        (dict(points=np.eye(3)[:, :2]), r"points has shape \(3, 2\)"),
        (dict(points=np.eye(3), values=[0.0, 0.0]), r"values has shape \(2,\)"),
        (dict(points=np.eye(3), value_noise=-1.0), "value_noise must be"),
        (dict(points=np.eye(3), gradient_noise=[1.0, 2.0]), "gradient_noise has shape"),
        (dict(points=np.eye(3), prior="cube"), "prior must be"),
        (dict(points=np.eye(3), kernel=0.05), "kernel must be a Kernel"),
    ],
)
def test_bad_input_is_refused_naming_the_argument(kwargs, message):
    with pytest.raises(ValueError, match=message):
        gg.fit_shape(**kwargs)


@pytest.mark.parametrize(
    ("semi_axes", "exponents", "message"),
    [
        ([0.1, 0.0, 0.1], (1.0, 1.0), "semi_axes must be positive"),
        ([0.1, np.nan, 0.1], (1.0, 1.0), "semi_axes must be positive"),
        ([0.1, 0.1, 0.1], (1.5, 1.0), r"exponents must be in \(0, 1\]"),
        ([0.1, 0.1, 0.1], (0.5, 0.0), r"exponents must be in \(0, 1\]"),
    ],
)
def test_superquadric_potential_refuses_bad_parameters(semi_axes, exponents, message):
    with pytest.raises(ValueError, match=message):
        SuperquadricPotential(CENTRE, np.eye(3), semi_axes, exponents)


@pytest.mark.parametrize("taper", [1.0, -1.0, np.nan, np.inf])
def test_superquadric_potential_refuses_a_taper_outside_the_open_interval(taper):
    with pytest.raises(ValueError, match=r"taper must be in \(-1, 1\)"):
        SuperquadricPotential(CENTRE, np.eye(3), [0.1, 0.1, 0.1], taper=taper)


def test_dense_hyperparameters_start_from_fewer_points_and_reach_the_same_fit():
    """Above HYPER_POINTS the fit on 300 points starts from one on 100 of them: the likelihood on
    the 300 points ends within a fraction of a nat of the fit from the default start."""
    from gpis_grasp import fit

    rng = np.random.default_rng(1058391)
    half = np.array([0.05, 0.03, 0.02])
    x, nrm = superquadric_surface(900, rng, half, 0.6, 0.8)
    x = x + CENTRE
    prior = fit_superquadric(x, nrm)
    E = float(np.max(np.ptp(x, axis=0)))
    sub = np.unique(np.linspace(0, len(x) - 1, fit.HYPER_POINTS).astype(int))
    kernel = gg.Matern52(0.2 * E, (0.05 * E) ** 2)

    def conditioned(index, h):
        gp = gg.GPIS(kernel, prior)
        if h is not None:
            gp.set_hyperparameters(h)
        return gp.add(x[index], nrm[index], value_noise=(1e-3 * E) ** 2, gradient_noise=1e-3)

    options = fit._hyperparameter_options(E, prior)
    steps = []
    original = gg.GPIS.log_marginal_likelihood_gradient

    def counted(self):
        steps.append(self.num_observations)
        return original(self)

    gg.GPIS.log_marginal_likelihood_gradient = counted
    try:
        warm = fit._fitted_hyperparameters(conditioned, sub, len(x), options)
        warm_steps = list(steps)
        steps.clear()
        cold = fit._fitted_hyperparameters(conditioned, sub, len(x), options, warm_start=False)
    finally:
        gg.GPIS.log_marginal_likelihood_gradient = original
    assert set(warm_steps) == {fit.WARM_START_POINTS, len(sub)}
    assert set(steps) == {len(sub)}
    lml_warm = conditioned(sub, warm.hyperparameters).log_marginal_likelihood()
    lml_cold = conditioned(sub, cold.hyperparameters).log_marginal_likelihood()
    assert lml_warm > lml_cold - 0.5
    assert warm.hyperparameters.length_scale == pytest.approx(
        cold.hyperparameters.length_scale, 0.05
    )


def test_dense_fit_follows_a_concave_corner_beyond_the_sparse_reach():
    """Above SPARSE_ABOVE points the sparse GP's prior mean is the exact GP of the hyperparameter
    points: in an L's inner corner, where the convex superquadric is inside and the sparse GP's
    residual does not reach, the estimate is outside."""
    from gpis_grasp import fit

    s = 0.1
    x, n = l_surface(
        np.random.default_rng(7), 2000, [0.5, 0.15, 0.1], [0.4, 0.0, 0.25], [0.1, 0.15, 0.35], s
    )
    assert len(x) > fit.SPARSE_ABOVE
    gp = gg.fit_shape(x, n)
    assert type(gp) is gg.SparseGPIS and type(gp.prior_mean) is gg.GPIS
    corner = (
        np.array(
            [
                [a, b, c]
                for a in np.linspace(-0.3, 0.2, 11)
                for b in (-0.1, 0.0, 0.1)
                for c in np.linspace(0.15, 0.5, 8)
            ]
        )
        * s
    )
    outside = np.mean(gp.predict(corner, variance=False).mean > 0.0)
    superquadric = gp.prior_mean.prior_mean
    assert np.all(superquadric.evaluate(corner).value < 0.0)
    alone = gg.SparseGPIS(gp.prior_mean.kernel, superquadric)
    alone.set_hyperparameters(gp.prior_mean.hyperparameters)
    alone.add(x, n, value_noise=(1e-3 * np.max(np.ptp(x, axis=0))) ** 2, gradient_noise=1e-2)
    outside_alone = np.mean(alone.predict(corner, variance=False).mean > 0.0)
    assert outside > 0.85 and outside_alone < 0.75, (outside, outside_alone)
    again = pickle.loads(pickle.dumps(gp))  # the prior GPIS goes with it
    assert type(again.prior_mean) is gg.GPIS
    f = gp.predict(corner, variance=False).mean
    np.testing.assert_allclose(again.predict(corner, variance=False).mean, f, rtol=1e-9, atol=0)


def test_dense_fit_takes_the_side_the_winding_number_gives_far_from_the_points():
    """An L with long thin arms: far out in its inner corner the exact GP of the hyperparameter
    points (over the convex superquadric) stays inside in places; the points' winding number
    says outside, and the fit follows it there."""
    from gpis_grasp import fit

    s = 0.1
    x, n = l_surface(
        np.random.default_rng(3), 3000, [0.5, 0.15, 0.05], [0.45, 0.0, 0.55], [0.05, 0.15, 0.5], s
    )
    axes = np.linspace(-0.4, 0.3, 8), np.array([-0.1, 0.0, 0.1]), np.linspace(0.15, 0.9, 8)
    corner = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3) * s
    gp = gg.fit_shape(x, n)
    assert gp.prior_mean.num_observations > fit.HYPER_POINTS  # the winding number's values
    assert np.all(gp.predict(corner, variance=False).mean > 0.0)
    plain = gg.fit_shape(x, n, winding=False)
    assert plain.prior_mean.num_observations == fit.HYPER_POINTS
    assert np.mean(plain.predict(corner, variance=False).mean > 0.0) < 0.95


def test_winding_numbers_of_a_sampled_sphere_and_bad_input_by_name():
    rng = np.random.default_rng(0)
    v = rng.normal(size=(5000, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    areas = np.full(len(v), 4.0 * np.pi / len(v))
    w = gg.winding_numbers(v, v, areas, np.array([[0.0, 0.0, 0.0], [0.5, 0.3, 0.0], [1.5, 0, 0]]))
    np.testing.assert_allclose(w, [1.0, 1.0, 0.0], atol=0.02)
    with pytest.raises(ValueError, match="queries row 1 holds NaN"):
        gg.winding_numbers(v, v, areas, np.array([[0.0, 0, 0], [np.nan, 0, 0]]))
    with pytest.raises(ValueError, match="areas 4999 entries"):
        gg.winding_numbers(v, v, areas[1:], np.zeros((1, 3)))
    with pytest.raises(ValueError, match="areas must be finite and non-negative"):
        gg.winding_numbers(v, v, -areas, np.zeros((1, 3)))


def test_dense_fit_keeps_a_thin_plate_thin(monkeypatch):
    """A plate 8 % of its length thick: at the dense length scale the sparse GP merges its two
    faces and swells it; told the side by the winding number next to the faces, much less."""
    from gpis_grasp import fit

    rng = np.random.default_rng(5)
    half = np.array([0.5, 0.4, 0.04]) * 0.1
    x, n = box_surface(6000, rng, half)
    q = rng.uniform(-1.2 * half, 1.2 * half, size=(20000, 3))
    q[:, 2] = rng.uniform(-3.0 * half[2], 3.0 * half[2], 20000)
    inside = box_distance(q, half) < 0.0
    gp = gg.fit_shape(x, n)
    assert gp.num_observations > len(x)  # the winding number's values after the points
    np.testing.assert_array_equal(gp.observations["points"][: len(x)], x)
    wrong = np.mean((gp.predict(q, variance=False).mean < 0.0) != inside)
    monkeypatch.setattr(fit, "SIDE_NEAR", (10.0, 10.5))  # no grid point that far: off
    plain = gg.fit_shape(x, n)
    assert plain.num_observations == len(x)
    wrong_plain = np.mean((plain.predict(q, variance=False).mean < 0.0) != inside)
    assert wrong < 0.08 and wrong_plain > 0.12, (wrong, wrong_plain)
