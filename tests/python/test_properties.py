"""Property tests over the public API: every generated input, of any shape and dtype, with NaN,
inf, empty axes, extreme magnitudes and duplicates, is either refused with a clear error
(ValueError, or FileNotFoundError for paths; a RuntimeError naming the value and the point when a
Potential the caller supplied returns non-finite numbers) or gives finite output of the documented
shape, and a refused call leaves the object as it was (a GP's observations and predictions bit
for bit).

The hypothesis profile (registered in conftest.py) sets the number of examples: a few
derandomized ones by default, many more with GPIS_GRASP_HYPOTHESIS_PROFILE=nightly.
"""

from __future__ import annotations

import warnings
from typing import Any

import gpis_grasp as gg
import numpy as np
import pytest
from gpis_grasp.gpis import GPISWarning
from gpis_grasp.metrics import shape_similarity, volume_iou
from gpis_grasp.robot import PAD_ORDER, load_default_robot
from hypothesis import assume, example, given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

#: What a refusal may raise.
REFUSED = (ValueError, FileNotFoundError)

#: Entries of generated arrays: ordinary, tiny, large, signed zeros, NaN and inf.
POOL = [0.0, -0.0, 1.0, -1.0, 0.3, -0.25, 1e-8, 1e-300, 1e6, -1e6, np.nan, np.inf, -np.inf]
entries = st.one_of(st.sampled_from(POOL), st.floats(-2.0, 2.0))
#: dtypes a caller might hand over; complex must be refused, the others read as float64.
DTYPES = (np.float64, np.float32, np.int64, np.bool_, np.complex128)
any_shape = hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=4)


@st.composite
def array_inputs(
    draw: Any, shapes: Any = any_shape, dtypes: tuple = DTYPES, arrays_only: bool = False
) -> Any:
    """An array argument: an ndarray of a drawn shape and dtype, the same as nested lists, None,
    or text (with arrays_only: ndarrays and lists alone)."""
    kinds = ["array", "array", "array", "list"] + ([] if arrays_only else ["none", "text"])
    kind = draw(st.sampled_from(kinds))
    if kind == "none":
        return None
    if kind == "text":
        return draw(st.sampled_from(["abc", "1.5", ["x", "y", "z"]]))
    a = draw(hnp.arrays(np.float64, draw(shapes), elements=entries))
    if a.ndim >= 1 and len(a) and draw(st.booleans()):
        a = np.concatenate([a, a[:1]])  # a duplicate of the first row
    dtype = draw(st.sampled_from(dtypes))
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # NaN cast to int: any integer will do
        a = a + 0.5j if dtype is np.complex128 else a.astype(dtype)
    return a.tolist() if kind == "list" else a


def is_finite(x: Any) -> bool:
    return bool(np.isfinite(np.asarray(x, dtype=np.float64)).all())


def no_gpis_warnings() -> warnings.catch_warnings:
    """GPISWarning (jitter added) is the GP handling duplicates itself; every other warning stays
    an error (pytest runs with -W error)."""
    w = warnings.catch_warnings()
    w.__enter__()
    warnings.simplefilter("ignore", GPISWarning)
    return w


# ---- GPIS ----
KERNELS = {
    "squared_exponential": lambda: gg.SquaredExponential(0.3, 1.0),
    "matern52": lambda: gg.Matern52(0.3, 1.0),
    "thin_plate": lambda: gg.ThinPlate(3.0, 1.0),
}
kernel_names = st.sampled_from(sorted(KERNELS))
_PROBES = {d: np.random.default_rng(1058390).uniform(-0.5, 0.5, size=(5, d)) for d in (1, 2, 3)}


def base_gp(kernel: str, dim: int) -> gg.GPIS:
    """A GP on six points of a circle (sphere, line) of radius 0.3 with normals; empty if dim 0."""
    gp = gg.GPIS(KERNELS[kernel]())
    if dim:
        rng = np.random.default_rng(1058390)
        n = rng.normal(size=(6, dim))
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        gp.add(0.3 * n, normals=n)
    return gp


def gp_state(gp: gg.GPIS) -> tuple:
    """Everything a refused call must leave as it was, as bytes."""
    obs = tuple((k, np.asarray(v).tobytes()) for k, v in sorted(gp.observations.items()))
    h = gp.hyperparameters
    hyper = (h.length_scale, h.variance, h.value_noise_scale, h.gradient_noise_scale)
    pred: tuple = ()
    if gp.dim:
        p = gp.predict(_PROBES[gp.dim], hessian=True)
        pred = tuple(np.asarray(a).tobytes() for a in (p.mean, p.gradient, p.hessian, p.variance))
    return gp.num_observations, gp.dim, obs, hyper, pred


def check_prediction(p: Any, m: int, d: int) -> None:
    assert np.shape(p.mean) == (m,) and is_finite(p.mean)
    if p.gradient is not None:
        assert np.shape(p.gradient) == (m, d) and is_finite(p.gradient)
    if p.hessian is not None:
        assert np.shape(p.hessian) == (m, d, d) and is_finite(p.hessian)
    if p.variance is not None:
        assert np.shape(p.variance) == (m,) and is_finite(p.variance)
        assert (np.asarray(p.variance) >= 0).all()


@given(kernel=kernel_names, dim=st.sampled_from([0, 1, 2, 3]), data=st.data())
def test_add_is_refused_whole_or_keeps_the_gp_finite(kernel: str, dim: int, data: Any) -> None:
    gp = base_gp(kernel, dim)
    d = dim or data.draw(st.sampled_from([1, 2, 3]), label="d")
    n = data.draw(st.integers(0, 4), label="n")
    rows = st.one_of(st.just((n, d)), st.just((d,)), any_shape)
    points = data.draw(array_inputs(rows), label="points")
    normals = data.draw(st.one_of(st.none(), array_inputs(rows)), label="normals")
    values = data.draw(
        st.one_of(st.none(), array_inputs(st.one_of(st.just((n,)), any_shape))), label="values"
    )
    value_noise = data.draw(
        st.one_of(st.just(1e-4), array_inputs(st.sampled_from([(), (n,)]))), label="value_noise"
    )
    gradient_noise = data.draw(
        st.one_of(st.just(1e-2), array_inputs(st.sampled_from([(), (n,), (n, d)]))),
        label="gradient_noise",
    )
    before = gp_state(gp)
    w = no_gpis_warnings()
    try:
        gp.add(points, normals, values, value_noise, gradient_noise)
    except REFUSED:
        assert gp_state(gp) == before
        return
    except RuntimeError:
        if kernel != "thin_plate":
            raise
        # beyond the thin plate's radius: test_thin_plate_points_beyond_the_radius_are_refused...
        assert gp_state(gp) == before
        assume(False)
    finally:
        w.__exit__(None, None, None)
    assert gp.num_observations >= before[0]
    if gp.dim:
        check_prediction(gp.predict(_PROBES[gp.dim], hessian=True), 5, gp.dim)


@given(kernel=kernel_names, dim=st.sampled_from([1, 2, 3]), data=st.data())
def test_predict_refuses_or_gives_finite_values(kernel: str, dim: int, data: Any) -> None:
    gp = base_gp(kernel, dim)
    m = data.draw(st.integers(0, 4), label="m")
    queries = data.draw(array_inputs(st.one_of(st.just((m, dim)), st.just((dim,)), any_shape)))
    flags = data.draw(st.tuples(st.booleans(), st.booleans(), st.booleans()), label="flags")
    before = gp_state(gp)
    try:
        p = gp.predict(queries, *flags)
    except REFUSED:
        assert gp_state(gp) == before
        return
    q = np.asarray(queries, dtype=np.float64)
    m = 1 if q.ndim == 1 and dim > 1 else len(q)
    if m == 0:
        return  # an empty batch: test_empty_batches_give_empty_arrays
    check_prediction(p, m, dim)
    assert gp_state(gp) == before


@given(
    kernel=kernel_names,
    covariance=array_inputs(st.sampled_from([(1, 3), (1, 3, 3), (3,), (3, 3), (2, 3)])),
)
def test_point_covariance_is_refused_whole_or_accepted(kernel: str, covariance: Any) -> None:
    gp = base_gp(kernel, 3)
    before = gp_state(gp)
    w = no_gpis_warnings()
    try:
        gp.add([[0.1, 0.2, 0.3]], point_covariance=covariance)
    except REFUSED:
        assert gp_state(gp) == before
        return
    finally:
        w.__exit__(None, None, None)
    check_prediction(gp.predict(_PROBES[3], hessian=True), 5, 3)


bound_pairs = st.one_of(
    st.none(),
    st.tuples(st.sampled_from(POOL), st.sampled_from(POOL)),
    array_inputs(st.sampled_from([(2,), (3,), ()])),
)


@given(
    length_scale_bounds=bound_pairs,
    maxiter=st.one_of(st.integers(-2, 3), st.sampled_from([None, 1.5, True, "3"])),
)
def test_fit_hyperparameters_refuses_bad_bounds_and_iterations(
    length_scale_bounds: Any, maxiter: Any
) -> None:
    gp = base_gp("squared_exponential", 3)
    before = gp_state(gp)
    w = no_gpis_warnings()
    try:
        result = gp.fit_hyperparameters(length_scale_bounds=length_scale_bounds, maxiter=maxiter)
    except REFUSED:
        assert gp_state(gp) == before
        return
    finally:
        w.__exit__(None, None, None)
    lo, hi = (0.0, np.inf) if length_scale_bounds is None else np.asarray(length_scale_bounds)
    assert lo * (1 - 1e-12) <= result.hyperparameters.length_scale <= hi * (1 + 1e-12)
    check_prediction(gp.predict(_PROBES[3], hessian=True), 5, 3)


# ---- the robot ----
ROBOT = load_default_robot()
N_JOINTS = ROBOT.num_joints
frame_args = st.one_of(
    st.sampled_from(["palm_centre", "world", "thumb_tip"]),
    st.lists(st.sampled_from(["palm_centre", "finger_1_tip", "arm_3_link"]), max_size=3),
    st.sampled_from([None, 3, [None], "no_such_frame", b"palm_link", ["palm_centre", 1.0]]),
)


@given(
    method=st.sampled_from(
        [
            "frame_poses",
            "frame_positions",
            "point_positions",
            "point_jacobians",
            "axis_directions",
            "axis_jacobians",
        ]
    ),
    frames=frame_args,
    data=st.data(),
)
def test_robot_queries_refuse_or_give_finite_batches(method: str, frames: Any, data: Any) -> None:
    b = data.draw(st.integers(0, 3), label="B")
    q = data.draw(array_inputs(st.one_of(st.just((N_JOINTS,)), st.just((b, N_JOINTS)), any_shape)))
    args: list = [q, frames]
    if method != "frame_poses" and method != "frame_positions":
        f = 1 if isinstance(frames, str) else len(frames) if isinstance(frames, list) else 1
        vectors = array_inputs(st.sampled_from([(3,), (f, 3), (f + 1, 3)]))
        extra = data.draw(vectors if method == "point_positions" else st.one_of(st.none(), vectors))
        args.append(extra)
    home = ROBOT.frame_poses(ROBOT.home_posture(), ROBOT.frame_names)
    try:
        out = getattr(ROBOT, method)(*args)
    except REFUSED:
        np.testing.assert_array_equal(
            ROBOT.frame_poses(ROBOT.home_posture(), ROBOT.frame_names), home
        )
        return
    qa = np.asarray(q, dtype=np.float64)
    lead = (() if qa.ndim == 1 else (len(qa),)) + (
        () if isinstance(frames, str) else (len(frames),)
    )
    tail = {
        "frame_poses": (4, 4),
        "point_jacobians": (3, N_JOINTS),
        "axis_jacobians": (3, N_JOINTS),
    }
    assert out.shape == lead + tail.get(method, (3,))
    assert is_finite(out)


# ---- the controller ----
SPHERE = gg.SpherePotential(np.array([0.5, 0.0, 0.78]), 0.05, 0.1)


def fresh_controller(potential: gg.Potential = SPHERE) -> gg.ReachGraspController:
    ctrl = gg.ReachGraspController(ROBOT, potential)
    ctrl.step(ROBOT.home_posture())
    return ctrl


def controller_state(ctrl: gg.ReachGraspController) -> tuple:
    return tuple((k, np.asarray(v).tobytes()) for k, v in sorted(ctrl.log_entry().items()))


pressures = st.one_of(
    st.none(),
    array_inputs(st.sampled_from([(6,), (5,), (6, 1), ()])),
    st.dictionaries(st.sampled_from(PAD_ORDER + ("palm",)), st.sampled_from(POOL), max_size=3),
)


@given(
    q=array_inputs(st.one_of(st.just((N_JOINTS,)), any_shape)),
    dq=st.one_of(st.none(), array_inputs(st.sampled_from([(N_JOINTS,), (3,)]))),
    pressure=pressures,
)
def test_controller_step_refuses_or_gives_finite_targets(q: Any, dq: Any, pressure: Any) -> None:
    ctrl = fresh_controller()
    before = controller_state(ctrl)
    try:
        out = ctrl.step(q, dq, pressure)
    except REFUSED:
        assert controller_state(ctrl) == before
        return
    assert out.shape == (N_JOINTS,) and is_finite(out)


# ---- analytic potentials and objects ----
PLACEMENT = gg.Placement(0.5, 0.0, 0.4)
POTENTIALS = {name: obj.potential(PLACEMENT) for name, obj in gg.OBJECTS.items()}
#: The C++ potentials are called directly: pybind11 itself refuses a complex array, None or text
#: there with a TypeError, before any of the project's code runs, so they get real arrays.
REAL_DTYPES = (np.float64, np.float32, np.int64, np.bool_)
point_rows = st.one_of(st.integers(0, 4).map(lambda n: (n, 3)), any_shape)
#: pybind11 maps 2D arrays to the C++ potentials' (m, n) points; other ranks it refuses itself.
matrix_rows = st.one_of(
    st.integers(0, 4).map(lambda n: (n, 3)), hnp.array_shapes(min_dims=2, max_dims=2, max_side=4)
)


@given(
    name=st.sampled_from(sorted(POTENTIALS)),
    points=array_inputs(matrix_rows, REAL_DTYPES, arrays_only=True),
    hessian=st.booleans(),
)
def test_analytic_potentials_refuse_or_give_finite_values(
    name: str, points: Any, hessian: bool
) -> None:
    try:
        v = POTENTIALS[name].evaluate(points, True, hessian)
    except REFUSED:
        return
    m = len(np.asarray(points, dtype=np.float64))
    if m == 0:
        return  # an empty batch: test_empty_batches_give_empty_arrays
    assert np.shape(v.value) == (m,) and is_finite(v.value)
    assert np.shape(v.gradient) == (m, 3) and is_finite(v.gradient)
    if hessian:
        assert np.shape(v.hessian) == (m, 3, 3) and is_finite(v.hessian)


@given(name=st.sampled_from(sorted(gg.OBJECTS)), points=array_inputs(point_rows))
def test_signed_distances_refuse_or_are_finite(name: str, points: Any) -> None:
    try:
        d = gg.OBJECTS[name].signed_distance(points, PLACEMENT)
    except REFUSED:
        return
    assert d.shape == (len(np.asarray(points, dtype=np.float64)),) and is_finite(d)


@given(
    name=st.sampled_from(sorted(gg.OBJECTS)),
    count=st.one_of(st.integers(-1, 5), st.sampled_from([2.5, None, True, "3"])),
    seed=st.integers(0, 2**32 - 1),
)
def test_surface_samples_refuse_or_lie_on_the_surface(name: str, count: Any, seed: int) -> None:
    obj = gg.OBJECTS[name]
    try:
        pts, nrm = obj.sample_surface(PLACEMENT, count, np.random.default_rng(seed))
    except REFUSED:
        return
    assert pts.shape == nrm.shape == (count, 3) and is_finite(pts) and is_finite(nrm)
    np.testing.assert_allclose(np.linalg.norm(nrm, axis=1), 1.0, rtol=1e-12)
    # on the surface up to rounding of the placement's transform
    np.testing.assert_allclose(obj.signed_distance(pts, PLACEMENT), 0.0, atol=1e-12)


@given(
    true=st.sampled_from(sorted(gg.OBJECTS)),
    estimate=st.sampled_from(sorted(gg.OBJECTS)),
    bounds=st.one_of(
        st.just(gg.OBJECTS["can"].bounds(PLACEMENT)),
        array_inputs(st.sampled_from([(2, 3), (3, 2)])),
    ),
    resolution=st.one_of(st.integers(-1, 6), st.sampled_from([None, 2.5, "4", (3, 4, 5), (3, 4)])),
    metric=st.sampled_from([shape_similarity, volume_iou]),
)
def test_shape_metrics_refuse_or_lie_in_range(
    true: str, estimate: str, bounds: Any, resolution: Any, metric: Any
) -> None:
    try:
        s = metric(POTENTIALS[true], POTENTIALS[estimate], bounds, resolution)
    except REFUSED:
        return
    assert np.isfinite(s) and s <= 1.0
    if metric is volume_iou:
        assert s >= 0.0


# ---- extreme magnitudes, non-finite potentials, empty batches ----
FAR = [1e154, 1e200, 1e300, 1.7e308]
#: Kernels whose support covers the spread points below.
SPREAD_KERNELS = {
    "squared_exponential": lambda: gg.SquaredExponential(0.5, 1.0),
    "matern52": lambda: gg.Matern52(0.5, 1.0),
    "thin_plate": lambda: gg.ThinPlate(10.0, 1.0),
}


def spread_gp(kernel: str, scale: float = 1.0) -> gg.GPIS:
    """A GP on six points of a standard normal cloud (scaled), normals pointing outwards."""
    p = np.random.default_rng(0).normal(size=(6, 3))
    gp = gg.GPIS(SPREAD_KERNELS[kernel]())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GPISWarning)
        gp.add(p * scale, normals=p / np.linalg.norm(p, axis=1, keepdims=True))
    return gp


@pytest.mark.parametrize("kernel", sorted(SPREAD_KERNELS))
@given(magnitude=st.sampled_from(FAR), direction=st.sampled_from([0, 1, 2]))
@example(magnitude=1.7e308, direction=0)
def test_far_queries_are_finite_or_refused(kernel: str, magnitude: float, direction: int) -> None:
    gp = spread_gp(kernel)
    q = np.zeros((1, 3))
    q[0, direction] = magnitude
    try:
        p = gp.predict(q, hessian=True)
    except REFUSED:
        return
    check_prediction(p, 1, 3)


@pytest.mark.parametrize("kernel", sorted(SPREAD_KERNELS))
@pytest.mark.parametrize("magnitude", [1e154, 1e300])
def test_far_observations_are_refused_or_finite(kernel: str, magnitude: float) -> None:
    try:
        gp = spread_gp(kernel, magnitude)
    except REFUSED:
        return
    q = gp.observations["points"][:2]
    check_prediction(gp.predict(q, hessian=True), 2, 3)


@given(prior_mean=st.sampled_from([1e300, 1e308, -1e308]))
@example(prior_mean=1e308)
def test_extreme_prior_means_are_refused_or_finite(prior_mean: float) -> None:
    try:
        gp = gg.GPIS(gg.SquaredExponential(0.3), prior_mean=prior_mean)
        gp.add(_PROBES[3], values=np.zeros(5))
    except REFUSED:
        return
    check_prediction(gp.predict(_PROBES[3][::-1], hessian=True), 5, 3)


@given(off=st.floats(0.0, 10.0))
@example(off=2.0)
def test_point_covariances_that_are_not_psd_are_refused(off: float) -> None:
    cov = np.array([[1.0, off, 0.0], [off, 1.0, 0.0], [0.0, 0.0, 1.0]])
    gp = base_gp("squared_exponential", 3)
    before = gp_state(gp)
    if np.linalg.eigvalsh(cov).min() >= 0:
        gp.add([[0.1, 0.2, 0.3]], point_covariance=cov[None])
        return
    with pytest.raises(ValueError, match="point_covariance"):
        gp.add([[0.1, 0.2, 0.3]], point_covariance=cov[None])
    assert gp_state(gp) == before


@pytest.mark.parametrize("kernel", sorted(KERNELS))
@pytest.mark.parametrize("r", [np.nan, -1.0, np.inf])
def test_kernel_radial_refuses_impossible_distances(kernel: str, r: float) -> None:
    try:
        values = KERNELS[kernel]().radial(r)
    except REFUSED:
        return
    assert r == np.inf and is_finite(values)


@pytest.mark.parametrize("name", sorted(POTENTIALS))
@pytest.mark.parametrize("magnitude", FAR)
def test_analytic_potentials_far_away_are_finite_or_refused(name: str, magnitude: float) -> None:
    try:
        v = POTENTIALS[name].evaluate(np.array([[magnitude, 0.1, 0.2]]), True, True)
    except REFUSED:
        return
    assert is_finite(v.value) and is_finite(v.gradient) and is_finite(v.hessian)


@given(joint=st.integers(0, N_JOINTS - 1), magnitude=st.sampled_from([1e200, 1e300, 1.7e308]))
@example(joint=0, magnitude=1.7e308)
def test_controller_step_at_absurd_q_is_refused_or_finite(joint: int, magnitude: float) -> None:
    ctrl = fresh_controller()
    q = ROBOT.home_posture()
    q[joint] = magnitude
    try:
        out = ctrl.step(q)
    except REFUSED:
        return
    assert is_finite(out)


class _PoolPotential(gg.Potential):
    """A sphere's distance whose value, gradient and Hessian are replaced by drawn numbers."""

    def __init__(self, value: float, gradient: float, hessian: float) -> None:
        super().__init__()
        self.numbers = (value, gradient, hessian)

    def dim(self) -> int:
        return 3

    def evaluate_batch(self, points: np.ndarray, gradient: bool, hessian: bool) -> tuple:
        v, g, h = self.numbers
        n = len(points)
        return (
            np.full(n, v),
            np.full((n, 3), g) if gradient else None,
            np.full((n, 3, 3), h) if hessian else None,
        )


@given(numbers=st.tuples(*[st.sampled_from([0.2, np.nan, np.inf, -np.inf])] * 3))
@example(numbers=(np.nan, 0.2, 0.2))
def test_controller_step_on_a_non_finite_potential_is_refused(numbers: tuple) -> None:
    # The potential, not an argument of step(), misbehaves: a RuntimeError that names the
    # non-finite quantity and the point where it came back.
    ctrl = fresh_controller(_PoolPotential(0.2, 0.2, 0.2))
    ctrl.set_potential(_PoolPotential(*numbers))
    before = controller_state(ctrl)
    try:
        out = ctrl.step(ROBOT.home_posture())
    except RuntimeError as e:
        assert "non-finite" in str(e) and " at (" in str(e)
        assert controller_state(ctrl) == before
        return
    assert is_finite(out)


@pytest.mark.parametrize(
    "call",
    [
        pytest.param(
            lambda: base_gp("squared_exponential", 3).predict(np.zeros((0, 3)), hessian=True),
            id="predict",
        ),
        pytest.param(lambda: SPHERE.evaluate(np.zeros((0, 3)), True, True), id="evaluate"),
    ],
)
def test_empty_batches_give_empty_arrays(call: Any) -> None:
    out = call()
    first = out.mean if hasattr(out, "mean") else out.value
    assert np.shape(first) == (0,)
    assert np.shape(out.gradient) == (0, 3)
    assert np.shape(out.hessian) == (0, 3, 3)


def test_fit_with_no_factorisable_point_in_the_bounds_is_refused_and_keeps_the_gp() -> None:
    gp = base_gp("squared_exponential", 3)
    before = gp_state(gp)
    with pytest.raises(ValueError, match="no hyperparameters with a positive definite Gram"):
        gp.fit_hyperparameters(length_scale_bounds=(1e-300, 1e-300), maxiter=1)
    assert gp_state(gp) == before


def test_thin_plate_points_beyond_the_radius_are_refused_by_name() -> None:
    gp = base_gp("thin_plate", 1)
    before = gp_state(gp)
    with pytest.raises(ValueError):
        gp.add([1e6])
    assert gp_state(gp) == before
