"""Perception: the shape estimate from one stereo view (free space on the stereo rays, the table,
the completion prior, the sphere prior, primitive fits), touches as observations, and their
fusion into the estimate."""

from __future__ import annotations

import math
from dataclasses import replace

import gpis_grasp as gg
import numpy as np
import pytest
from gpis_grasp.grasp import MODE_PRESETS, shape_metric
from gpis_grasp.objects import OBJECTS
from gpis_grasp.perception import (
    TRUSTED_PERCEPTION,
    FusionConfig,
    Observation,
    PerceptionConfig,
    TouchFusion,
    estimate_shape,
    fit_primitive,
    free_space_observations,
    fuse_touches,
    register_touches,
    select_new_touches,
    smooth_points,
    table_observations,
    touch_consistent,
    touch_forces,
    touch_observations,
    touch_position_variance,
    view_superquadric,
)
from gpis_grasp.robot import load_default_robot
from gpis_grasp.scene import DEFAULT_CAMERA_EYE, TABLE_TOP_Z, Placement
from gpis_grasp.sensors import RayReading, pose
from gpis_grasp.sim import SimWorld, TactileState, build_scene

PL = Placement(0.50, 0.0)
#: the estimate that measures best offline (perception.TRUSTED_PERCEPTION), and its touch fusion
TRUSTED = PerceptionConfig(**TRUSTED_PERCEPTION["perception"])
TRUSTED_FUSION = FusionConfig(**TRUSTED_PERCEPTION["fusion"])
NORMAL_SCALE = TRUSTED.normal_scale


def _estimate(stereo: RayReading, eye: np.ndarray, cfg: PerceptionConfig = TRUSTED, **kw):
    return estimate_shape(stereo, eye, cfg, primitive="ball", **kw)


@pytest.fixture(scope="module")
def ball_stereo():
    scene = build_scene("ball", PL, settle_steps=10)
    rng = np.random.default_rng(7)
    eye = scene.camera.world_T_camera[:3, 3]
    stereo = scene.camera.observe(scene.sim, rng, body=scene.body).thinned(250, rng)
    return scene, stereo, eye


def _finger_touches(placement: Placement, count: int, seed: int) -> Observation:
    from gpis_grasp.experiments.fusion_in_the_loop import finger_touches

    return finger_touches("ball", placement, count, np.random.default_rng(seed))


# ---- the estimate from one view ----
def _view(obj: str, placement: Placement, seed: int = 7):
    scene = build_scene(obj, placement, settle_steps=10)
    rng = np.random.default_rng(seed)
    eye = scene.camera.world_T_camera[:3, 3]
    stereo = scene.camera.observe(scene.sim, rng, body=scene.body).thinned(250, rng)
    return scene, stereo, eye


@pytest.mark.parametrize(
    ("obj", "placement", "exponents"),
    [
        ("ball", Placement(0.5, 0.0), "round"),
        ("can", Placement(0.42, -0.12), "cylinder"),
        ("box", Placement(0.58, 0.12, 0.6), "box"),
    ],
)
def test_view_superquadric_recovers_each_shape_from_one_side(obj, placement, exponents):
    # One noisy view (the far side unseen): the centre within 1 cm of the object's axis, the
    # footprint within 25% of its size, and the exponents of the right family.
    scene, stereo, eye = _view(obj, placement)
    sq = view_superquadric(stereo, eye, scale=10.0)
    spec = OBJECTS[obj]
    centre = spec.centre(placement)
    assert np.linalg.norm(sq.centre[:2] - centre[:2]) < 0.01
    assert sq.centre[2] - sq.semi_axes[2] == pytest.approx(TABLE_TOP_Z)  # it stands on the table
    lo, hi = spec.bounds(placement, 0.0)
    assert 2 * sq.semi_axes[2] == pytest.approx(hi[2] - lo[2], rel=0.1)
    half_width = spec.size[0] / 2 if obj == "box" else spec.radius
    np.testing.assert_allclose(sq.semi_axes[:2], half_width, rtol=0.25)
    e1, e2 = sq.exponents
    if exponents == "round":
        assert e1 > 0.7 and e2 > 0.7, sq.exponents
    elif exponents == "cylinder":  # flat top and bottom, round across
        assert e1 < 0.4 and e2 > 0.6, sq.exponents
    else:
        assert e1 < 0.4 and e2 < 0.4, sq.exponents
    assert shape_metric(sq, scene, 24)["similarity"] > 0.7
    assert sq.taper == 0.0  # a taper would lower the cost by too little to be kept
    # f = 0 on the surface with slope `scale`; bounded by +-1 when saturated
    sat = view_superquadric(stereo, eye, scale=10.0, saturate=True)
    far = centre + np.array([[0.0, 0.0, 0.5], [0.5, 0.0, 0.0]])
    assert np.all(sat.evaluate(far).value < 1.0) and np.all(sq.evaluate(far).value > 2.0)
    np.testing.assert_array_equal(
        np.sign(sat.evaluate(stereo.points).value), np.sign(sq.evaluate(stereo.points).value)
    )


def test_view_superquadric_tapers_to_a_cone(tmp_path):
    """A cone (trimesh's, 4 cm radius, 11 cm tall) seen from one side at four placements: the
    fit narrows to the top each time, and the tapered estimate is the more similar one, by 0.1
    or more in the median."""
    from gpis_grasp.experiments.grasp_experiment import mesh_objects

    cone = mesh_objects(tmp_path)["cone"]
    tapered, plain = [], []
    for pl in [
        Placement(0.5, 0.0, 0.0),
        Placement(0.5, 0.05, 0.3),
        Placement(0.45, -0.08, 1.0),
        Placement(0.55, 0.1, 2.0),
    ]:
        scene, stereo, eye = _view(cone, pl)
        sq = view_superquadric(stereo, eye, scale=10.0, saturate=True)
        assert sq.taper < -0.3
        tapered.append(shape_metric(sq, scene, 24)["similarity"])
        sq0 = view_superquadric(stereo, eye, scale=10.0, saturate=True, taper_gain=0.0)
        assert sq0.taper == 0.0
        plain.append(shape_metric(sq0, scene, 24)["similarity"])
    assert np.median(tapered) > np.median(plain) + 0.1


def test_view_superquadric_keeps_free_points_out():
    # A fingertip's path that met nothing, through the back half of the view's superquadric:
    # refitted with it, the superquadric draws back from those points (a hinge like the rays'
    # free space, weighed against the stereo points) and shrinks.
    _, stereo, eye = _view("box", Placement(0.58, 0.12, 0.6))
    sq0 = view_superquadric(stereo, eye, scale=10.0)
    away = sq0.centre - eye
    away[2] = 0.0
    away /= np.linalg.norm(away)
    across = np.array([-away[1], away[0], 0.0])
    mid = sq0.centre + 0.5 * sq0.semi_axes.min() * away
    free = mid[None] + np.linspace(-0.02, 0.02, 9)[:, None] * across[None]
    before = sq0.radial_distance(free)
    assert np.all(before < -0.005)  # well inside
    sq1 = view_superquadric(stereo, eye, scale=10.0, free=free)
    after = sq1.radial_distance(free)
    assert np.all(after > before) and np.mean(after - before) > 0.005
    assert np.prod(sq1.semi_axes) < 0.9 * np.prod(sq0.semi_axes)


@pytest.mark.parametrize("gain", [-0.1, 1.5, float("nan")])
def test_view_superquadric_refuses_a_taper_gain_outside_0_1(ball_stereo, gain):
    _, stereo, eye = ball_stereo
    with pytest.raises(ValueError, match=r"taper_gain must be in \[0, 1\]"):
        view_superquadric(stereo, eye, taper_gain=gain)
    with pytest.raises(ValueError, match="PerceptionConfig.view_taper_gain"):
        PerceptionConfig(view_taper_gain=gain)


def test_view_superquadric_refuses_too_few_points(ball_stereo):
    _, stereo, eye = ball_stereo
    with pytest.raises(ValueError, match="stereo has 4 points"):
        view_superquadric(stereo.subset(np.arange(4)), eye)


def test_the_default_estimate_is_closed_and_close_to_the_object(ball_stereo):
    # The superquadric holds the view; the GPIS about it holds no observation until touched,
    # negative through the whole object (closed at the back) and positive outside.
    scene, stereo, eye = ball_stereo
    gp, info = _estimate(stereo, eye, PerceptionConfig(), kernel_variance=0.03, length_scale=0.03)
    assert gp.num_observations == 0 and "superquadric" in info
    m = shape_metric(gp, scene, 24)
    assert m["similarity"] > 0.75 and m["iou"] > 0.75
    centre = OBJECTS["ball"].centre(PL)
    back = centre + 0.8 * OBJECTS["ball"].radius * (centre - eye) / np.linalg.norm(centre - eye)
    f = gp.predict(np.array([centre, back, centre + [0.0, 0.0, 0.1]]), gradient=False).mean
    assert f[0] < -0.2 and f[1] < 0 and f[2] > 0.5


def test_registration_recovers_a_push_and_keeps_a_size_error():
    # A ball estimate 0.5 m from the origin; touches of the same ball pushed 8 mm across the
    # table: the registration finds the push. Touches of a ball 4 mm larger, all around: no
    # translation explains them, the registration stays near 0.
    ball = gg.SpherePotential([0.5, 0.0, 0.745], 0.045, 0.1)
    gp = gg.GPIS(gg.SquaredExponential(0.03, 0.03), prior_mean=ball, normal_scale=10.0)
    a = np.linspace(0, 2 * np.pi, 5, endpoint=False)
    ring = np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], axis=1)
    push = np.array([0.006, -0.0053, 0.0])
    moved = np.array([0.5, 0.0, 0.745]) + 0.045 * ring + push
    t = register_touches(gp, moved, np.zeros(3), 0.02)
    np.testing.assert_allclose(t, push, atol=5e-4)
    assert t[2] == 0.0  # horizontal only
    larger = np.array([0.5, 0.0, 0.745]) + 0.049 * ring
    assert np.linalg.norm(register_touches(gp, larger, np.zeros(3), 0.02)) < 5e-4
    # one touch: the prior keeps the shift along its normal a little short of its distance
    one = register_touches(gp, moved[:1], np.zeros(3), 0.02)
    assert 0.0058 < one[0] < 0.0063 and abs(one[1]) < 1e-3


def test_touch_fusion_registers_touches_of_a_pushed_object():
    ball = gg.SpherePotential([0.5, 0.0, 0.78], 0.045, 0.1)
    gp = gg.GPIS(gg.SquaredExponential(0.03, 0.03), prior_mean=ball, normal_scale=10.0)
    fusion = TouchFusion(gp, FusionConfig(), NORMAL_SCALE, BODY, None)
    push = np.array([0.007, 0.0, 0.0])
    # two opposite touches of the ball pushed 7 mm along x, normals as felt
    st = _tactile(np.array([[0.545, 0.0, 0.78], [0.455, 0.0, 0.78]]) + push)
    st.touch_normals[:] = [[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]]
    assert fusion.fuse(st) == 2
    np.testing.assert_allclose(fusion.shift, push, atol=5e-4)
    np.testing.assert_allclose(fusion.used, [[0.545, 0.0, 0.78], [0.455, 0.0, 0.78]], atol=5e-4)


@pytest.mark.parametrize("register", [True, False])
def test_a_registered_touch_carries_the_registrations_error(register: bool):
    # A touch on the prior's surface (no shift to find) is fused with the value noise of its
    # position std, and with the registration's too when it was registered: the posterior
    # variance there is that of a GPIS given the same point at that noise.
    centre = np.array([0.5, 0.0, 0.78])
    ball = gg.SpherePotential(centre, 0.045, 0.1)

    def gpis() -> gg.GPIS:
        return gg.GPIS(gg.SquaredExponential(0.03, 1e-3), prior_mean=ball, normal_scale=10.0)

    cfg = FusionConfig(register=register)
    gp = gpis()
    touch = centre + np.array([0.045, 0.0, 0.0])
    assert TouchFusion(gp, cfg, NORMAL_SCALE, BODY, None).fuse(_tactile(touch)) == 1
    sigma2 = cfg.point_sigma**2 + (cfg.register_touch_sigma**2 if register else 0.0)
    ref = gpis().add(touch[None], value_noise=cfg.value_noise + NORMAL_SCALE**2 * sigma2)
    q = touch[None] + np.array([[0.0, 0.0, 0.0], [0.01, 0.005, 0.0]])
    np.testing.assert_allclose(
        gp.predict(q, variance=True).variance, ref.predict(q, variance=True).variance, rtol=1e-9
    )


def test_the_gate_allows_a_registered_touch_the_registrations_error():
    # A confident ball estimate (touches all round it); a touch 4 mm outside it, 0.039 in f, lies
    # beyond 1.5 sd with the pads' 0.5 mm alone (0.032), within it with the registration's 3 mm
    # too (0.055).
    centre = np.array([0.5, 0.0, 0.78])
    ball = gg.SpherePotential(centre, 0.045, 0.1)
    gp = gg.GPIS(gg.SquaredExponential(0.03, 0.03), prior_mean=ball, normal_scale=10.0)
    a = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    gp.add(centre + 0.045 * np.stack([np.cos(a), np.sin(a), 0 * a], axis=1), value_noise=1e-6)
    touch = _tactile(centre + np.array([0.049, 0.0, 0.0]))
    cfg = FusionConfig(gate=1.5, gate_floor=0.0)
    obs = touch_observations(touch, None, body=BODY)
    assert not touch_consistent(gp, obs, cfg, NORMAL_SCALE)[0]
    assert touch_consistent(gp, obs, cfg, NORMAL_SCALE, registered=True)[0]
    assert touch_position_variance(cfg, True) == pytest.approx(0.0005**2 + 0.003**2)


def test_touch_fusion_keeps_the_gated_touches_apart_from_the_fused_ones():
    # A confident ball estimate (touches all round it): a touch on it passes the gate, one 3 cm
    # outside it does not. Both are read (used: the spacing is kept from them), only the first
    # conditions the estimate (fused: what a refit uses).
    centre = np.array([0.5, 0.0, 0.78])
    ball = gg.SpherePotential(centre, 0.045, 0.1)
    gp = gg.GPIS(gg.SquaredExponential(0.03, 0.03), prior_mean=ball, normal_scale=10.0)
    a = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    ring = np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], axis=1)
    gp.add(centre + 0.045 * ring, value_noise=1e-6)
    fusion = TouchFusion(gp, FusionConfig(register=False, gate=2.0), NORMAL_SCALE, BODY, None)
    on = centre + 0.045 * np.array([0.0, 0.0, 1.0])
    off = centre + 0.075 * np.array([-np.sqrt(0.5), np.sqrt(0.5), 0.0])
    assert fusion.fuse(_tactile(np.array([on, off]))) == 1
    np.testing.assert_allclose(fusion.used, [on, off])
    np.testing.assert_allclose(fusion.fused, [on])
    assert gp.num_observations == 13


def test_free_space_keeps_f_positive_on_the_camera_side(ball_stereo):
    scene, stereo, eye = ball_stereo
    gp, info = _estimate(stereo, eye)
    assert info["free_space_points"] > 0
    u = stereo.points - eye
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    probe = stereo.points[::5] - 0.03 * u[::5]  # 3 cm in front of the hits, towards the camera
    assert np.all(gp.predict(probe, gradient=False).mean > 0.05)
    # without free space (value-only stereo about the constant prior) the same probes are much
    # less clearly outside
    plain, _ = _estimate(stereo, eye, PerceptionConfig(prior_mean="constant"))
    assert np.median(gp.predict(probe, gradient=False).mean) > np.median(
        plain.predict(probe, gradient=False).mean
    )
    p, v, n = free_space_observations(stereo, eye, TRUSTED)
    assert len(p) == len(v) == len(n) and np.all(v > 0) and np.all(v < 1)
    # every free_every-th ray, at every free distance, towards the camera
    per_distance = len(range(0, len(stereo), TRUSTED.free_every))
    assert len(p) == per_distance * len(TRUSTED.free_distances)
    hits = stereo.points[:: TRUSTED.free_every]
    for k, d in enumerate(TRUSTED.free_distances):
        block = p[k * per_distance : (k + 1) * per_distance]
        np.testing.assert_allclose(np.linalg.norm(hits - block, axis=1), d, rtol=1e-12)
        assert np.all(np.linalg.norm(block - eye, axis=1) < np.linalg.norm(hits - eye, axis=1))


def test_table_constraint_removes_volume_below_the_table(ball_stereo):
    scene, stereo, eye = ball_stereo
    cfg = replace(TRUSTED, interior=False)
    lo, hi = scene.bounds(0.04)
    xs, ys = np.linspace(lo[0], hi[0], 15), np.linspace(lo[1], hi[1], 15)
    X, Y = np.meshgrid(xs, ys)
    below = np.stack([X.ravel(), Y.ravel(), np.full(X.size, TABLE_TOP_Z - 0.015)], axis=1)
    with_table, info = _estimate(stereo, eye, cfg)
    without, _ = _estimate(stereo, eye, replace(cfg, table_free_space=False))
    f_with = with_table.predict(below, gradient=False).mean
    f_without = without.predict(below, gradient=False).mean
    assert np.all(f_with > 0)  # no estimated volume below the table top
    # near the stereo points' footprint the layer holds f at about normal_scale * table_depth
    centre = np.abs(below[:, :2] - [PL.x, PL.y]).max(axis=1) < 0.03
    layer = cfg.normal_scale * cfg.table_depth
    assert np.all(np.abs(f_with[centre] - layer) < 0.15)
    # ... far more evenly than the estimate without the layer (whose f there is set by the ball's
    # seen side alone: 0.13 to 0.34)
    assert np.abs(f_with[centre] - layer).max() < 0.5 * np.abs(f_without[centre] - layer).max()
    pts, vals, _ = table_observations(stereo, cfg)
    assert info["table_points"] == len(pts)
    np.testing.assert_allclose(pts[:, 2], TABLE_TOP_Z - cfg.table_depth)
    np.testing.assert_allclose(vals, cfg.normal_scale * cfg.table_depth)
    # the grid covers the footprint grown by the margin
    lo_xy = stereo.points[:, :2].min(axis=0) - cfg.table_margin
    hi_xy = stereo.points[:, :2].max(axis=0) + cfg.table_margin
    assert np.all(pts[:, :2].min(axis=0) <= lo_xy + 1e-12)
    assert np.all(pts[:, :2].max(axis=0) >= hi_xy - cfg.table_spacing)


def test_interior_points_lie_inside_the_ball(ball_stereo):
    scene, stereo, eye = ball_stereo
    from gpis_grasp.perception import interior_observations

    pts, vals, _ = interior_observations(stereo, eye, TRUSTED)
    assert len(pts) >= 2 and np.all(vals < 0)
    # on the guessed axis, inside the true ball (the silhouette's half-width behind the front)
    assert np.all(scene.true_shape(pts) < 0)


def test_sphere_prior_gives_the_far_field_a_slope(ball_stereo):
    scene, stereo, eye = ball_stereo
    flat, _ = _estimate(stereo, eye, replace(TRUSTED, prior_mean="constant"))
    sphere, _ = _estimate(stereo, eye, replace(TRUSTED, prior_mean="sphere"))
    far = np.array([[0.5, 0.35, TABLE_TOP_Z + 0.05]])  # 35 cm from the ball: beyond the data
    g_flat = flat.evaluate(far, True, False).gradient[0]
    g_sphere = sphere.evaluate(far, True, False).gradient[0]
    # rising away from the ball, where the constant prior is flat
    assert g_sphere[1] > 0.0 and np.linalg.norm(g_sphere) > 10 * np.linalg.norm(g_flat)


def test_primitive_estimates_build(ball_stereo):
    scene, stereo, eye = ball_stereo
    prim, info = _estimate(stereo, eye, estimate="primitive")
    assert info["primitive"]["kind"] == "ball"
    assert not isinstance(prim, gg.GPIS)
    kv = MODE_PRESETS["gpis+primitive"].kernel_variance
    gp, _ = _estimate(stereo, eye, estimate="gpis+primitive", kernel_variance=kv)
    assert isinstance(gp, gg.GPIS) and gp.kernel.variance == kv
    assert shape_metric(gp, scene, 16)["similarity"] > 0.3
    # the configuration's kernel variance wins over the argument
    gp2, _ = _estimate(stereo, eye, replace(TRUSTED, kernel_variance=0.5), kernel_variance=kv)
    assert gp2.kernel.variance == 0.5
    with pytest.raises(ValueError, match="estimate is 'nope'"):
        _estimate(stereo, eye, estimate="nope")


def test_no_stereo_points_is_a_clear_error(ball_stereo):
    scene, stereo, eye = ball_stereo
    empty = stereo.subset(np.zeros(0, dtype=int))
    with pytest.raises(ValueError, match="sees none of the object"):
        _estimate(empty, eye)
    with pytest.raises(ValueError, match="too few"):
        _estimate(empty, eye, estimate="primitive")


def test_smooth_points_removes_depth_scatter_and_keeps_a_plane():
    rng = np.random.default_rng(3)
    xy = rng.uniform(-0.05, 0.05, size=(300, 2))
    flat = np.c_[xy, np.full(300, 0.8)]
    cov = np.tile(np.eye(3) * 1e-6, (300, 1, 1))
    exact = RayReading("stereo", flat, cov)
    np.testing.assert_allclose(smooth_points(exact, 12).points, flat, atol=1e-12)
    noisy = RayReading("stereo", flat + [0.0, 0.0, 1.0] * rng.normal(0, 0.003, (300, 1)), cov)
    out = smooth_points(noisy, 12)
    assert out.points.shape == flat.shape and out.covariance is noisy.covariance
    before = np.std(noisy.points[:, 2] - 0.8)
    after = np.std(out.points[:, 2] - 0.8)
    assert after < 0.5 * before
    assert smooth_points(noisy, 0) is noisy  # off


@pytest.mark.parametrize("name", ["ball", "can", "box"])
def test_primitive_fit_recovers_the_object(name: str) -> None:
    obj = OBJECTS[name]
    pl = Placement(0.52, -0.04, 0.3)
    rng = np.random.default_rng(5)
    pts, nrm = obj.sample_surface(pl, 600, rng)
    pts = pts[np.einsum("ij,ij->i", nrm, DEFAULT_CAMERA_EYE - pts) > 0]  # the faces it sees
    fit, fpl = fit_primitive(name, pts + rng.normal(scale=0.002, size=pts.shape))
    assert fit.kind == name
    # 2 mm noise on half the surface: centre and dimensions to a few millimetres.
    np.testing.assert_allclose([fpl.x, fpl.y], [pl.x, pl.y], atol=6e-3)
    np.testing.assert_allclose(fit.dims, obj.dims, atol=6e-3)
    if name == "box":  # a box's yaw up to its quarter-turn symmetry
        assert abs(math.remainder(fpl.yaw - pl.yaw, math.pi / 2)) < 0.05


def test_primitive_fit_rejects_bad_input() -> None:
    pts = np.random.default_rng(5).normal(size=(20, 3))
    with pytest.raises(ValueError, match="kind is 'cone'"):
        fit_primitive("cone", pts)
    with pytest.raises(ValueError, match="points has 4 rows: too few to fit a can"):
        fit_primitive("can", pts[:4])


# ---- configurations ----
@pytest.mark.parametrize(
    "field, value, match",
    [
        ("length_scale", math.nan, "PerceptionConfig.length_scale is nan"),
        ("free_distances", (0.02, math.nan), "PerceptionConfig.free_distances is nan"),
        ("surface_offset", math.inf, "PerceptionConfig.surface_offset is inf"),
        ("length_scale", 0.0, "PerceptionConfig.length_scale must be positive"),
        ("normal_scale", -1.0, "PerceptionConfig.normal_scale must be positive"),
        ("stereo_points", 0, "PerceptionConfig.stereo_points must be >= 1"),
        ("prior_mean", "cone", "PerceptionConfig.prior_mean is 'cone'"),
    ],
)
def test_perception_config_names_a_bad_field(field: str, value, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        PerceptionConfig(**{field: value})


@pytest.mark.parametrize(
    "field", ["point_sigma", "spacing", "gate", "free_distance", "register_touch_sigma"]
)
def test_fusion_config_names_a_non_finite_field(field: str) -> None:
    with pytest.raises(ValueError, match=f"FusionConfig.{field} is nan"):
        FusionConfig(**{field: math.nan})


# ---- touches ----
def test_touch_observations_give_surface_points_and_outward_normals() -> None:
    robot = load_default_robot()
    sim = SimWorld(gravity=0.0)
    q = robot.home_posture()
    sim.set_q(q)
    T = sim.link_pose("thumb_2_link")
    centre = T[:3, :3] @ np.array([0.0153 + 0.003 + 0.03, 0.0, 0.05]) + T[:3, 3]
    ball = int(sim.world.add_sphere(0.03, pose(centre), 0.0, 0.8))
    q[robot.joint_index("thumb_2")] += 0.4
    sim.set_targets(q)
    sim.step(400)
    st = sim.tactile()
    obs = touch_observations(st, None, body=ball)
    assert len(obs) >= 1 and obs.sensor == "touch"
    np.testing.assert_array_equal(obs.body, ball)

    def f(p: np.ndarray) -> np.ndarray:
        return np.linalg.norm(p - centre, axis=1) - 0.03

    np.testing.assert_allclose(f(obs.points), 0.0, atol=2e-4)  # contact points sit on the sphere
    expected = (obs.points - centre) / np.linalg.norm(obs.points - centre, axis=1, keepdims=True)
    np.testing.assert_allclose(obs.normals, expected, atol=1e-3)
    noisy = touch_observations(st, np.random.default_rng(1), body=ball)
    # 0.5 mm per axis: within 5 sd of the 3-d norm
    assert np.abs(f(noisy.points)).max() < 5 * 5e-4 * np.sqrt(3)
    np.testing.assert_allclose(np.linalg.norm(noisy.normals, axis=1), 1.0, atol=1e-12)
    forces = touch_forces(st, ball)
    assert forces.shape == (len(obs),) and np.all(forces >= 0.05)
    assert len(touch_observations(st, None, body=ball + 100)) == 0


def test_observation_from_a_reading_conditions_a_gpis(ball_stereo):
    _, stereo, _ = ball_stereo
    obs = Observation.from_reading(stereo)
    assert obs.sensor == "stereo" and obs.normals is None and len(obs) == len(stereo)
    np.testing.assert_array_equal(obs.body, stereo.body)
    gp = gg.GPIS(gg.SquaredExponential(0.05), prior_mean=1.0)
    assert obs.subset(np.zeros(0, dtype=int)).add_to(gp) is gp and gp.num_observations == 0
    obs.subset(np.arange(20)).add_to(gp)
    assert gp.num_observations == 20
    # value-zero observations: the mean is about 0 at them (their depth noise is a few mm)
    assert np.abs(gp.predict(stereo.points[:20], gradient=False).mean).max() < 0.05


def test_touches_improve_the_metric_on_a_ball(ball_stereo):
    scene, stereo, eye = ball_stereo
    gp, _ = _estimate(stereo, eye)
    m0 = shape_metric(gp, scene, 20)
    touches = _finger_touches(PL, 8, 3)
    added = sum(
        fuse_touches(gp, touches.subset(np.array([i])), TRUSTED_FUSION, NORMAL_SCALE)
        for i in range(len(touches))
    )
    assert added == 8
    m1 = shape_metric(gp, scene, 20)
    assert m1["similarity"] > m0["similarity"] + 0.1
    assert m1["similarity"] > 0.7 and m1["iou"] > 0.7


def test_value_only_stereo_with_nominal_touch_noise_falls_behind_the_trusted_estimate(
    ball_stereo,
):
    """Value-only stereo about the constant prior with touch normals at their nominal noise, at
    normal_scale 10: touches cost it similarity; the trusted estimate gains it."""
    scene, stereo, eye = ball_stereo
    paper = PerceptionConfig(prior_mean="constant")
    gp, _ = _estimate(stereo, eye, paper)
    touches = _finger_touches(PL, 8, 3)
    fuse_touches(gp, touches, FusionConfig(normals=True), paper.normal_scale)
    gp_trusted, _ = _estimate(stereo, eye)
    fuse_touches(gp_trusted, touches, TRUSTED_FUSION, NORMAL_SCALE)
    assert (
        shape_metric(gp_trusted, scene, 20)["similarity"]
        > shape_metric(gp, scene, 20)["similarity"] + 0.3
    )


def test_gate_rejects_touches_of_a_moved_object(ball_stereo):
    scene, stereo, eye = ball_stereo
    gp, _ = _estimate(stereo, eye)
    to_cam = (eye - scene.obj.centre(PL))[:2]
    to_cam /= np.linalg.norm(to_cam)
    moved = Placement(PL.x + 0.03 * to_cam[0], PL.y + 0.03 * to_cam[1])  # 3 cm towards the camera
    t = _finger_touches(moved, 40, 4)
    seen = t.subset(np.flatnonzero(t.normals[:, :2] @ to_cam > 0.5))  # on the side the camera saw
    assert len(seen) >= 5
    ok = touch_consistent(gp, seen, TRUSTED_FUSION, NORMAL_SCALE)
    assert np.mean(ok) < 0.3
    # touches of the unmoved ball pass
    good = _finger_touches(PL, 20, 5)
    assert np.mean(touch_consistent(gp, good, TRUSTED_FUSION, NORMAL_SCALE)) > 0.9
    # the gate drops them in fuse_touches; without it they all come in
    n0 = gp.num_observations
    assert fuse_touches(gp, seen, TRUSTED_FUSION, NORMAL_SCALE) == int(ok.sum())
    n1 = gp.num_observations
    ungated = replace(TRUSTED_FUSION, gate=None)
    assert fuse_touches(gp, seen, ungated, NORMAL_SCALE) == len(seen)
    assert (n1 - n0, gp.num_observations - n1) == (int(ok.sum()), len(seen))


def test_fuse_touches_without_normals_and_with_free_space(ball_stereo):
    _, stereo, eye = ball_stereo
    touches = _finger_touches(PL, 5, 6)
    gp, _ = _estimate(stereo, eye)
    n0 = gp.num_unknowns
    assert fuse_touches(gp, touches, FusionConfig(normals=False), NORMAL_SCALE) == 5
    assert gp.num_unknowns - n0 == 5  # values only
    n1 = gp.num_unknowns
    assert fuse_touches(gp, touches, FusionConfig(normals=True, free_space=True), NORMAL_SCALE) == 5
    # a value and a 3-d gradient per touch, and a free-space value outside each
    assert gp.num_unknowns - n1 == 5 * 4 + 5
    ball = OBJECTS["ball"].potential(PL)
    assert fuse_touches(ball, touches, FusionConfig(), NORMAL_SCALE) == 0  # not a GPIS


def test_select_new_touches_spacing():
    pts = np.array([[0.0, 0, 0], [0.004, 0, 0], [0.02, 0, 0], [0.5, 0, 0]])
    obs = Observation("touch", pts, np.zeros((4, 3, 3)), np.tile([1.0, 0, 0], (4, 1)), 0.0)
    sub = select_new_touches(
        obs, np.array([1.0, 2.0, 0.5, 0.1]), np.array([[0.5, 0.0, 0.001]]), 0.008
    )
    # strongest first: index 1, then 0 is too close to it, 2 is new, 3 is near a used touch
    assert sub.points.tolist() == [pts[1].tolist(), pts[2].tolist()]


# ---- touch fusion as the grasp runs it ----
BODY = 7


def _tactile(points: np.ndarray, bodies: list[int] | None = None) -> TactileState:
    """A tactile reading with a touch at each point, normal +x, force 1 N, on the first pad."""
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    n = len(points)
    return TactileState(
        pressure=np.zeros((6, 84)),
        force=np.zeros(6),
        touch_points=points,
        touch_normals=np.tile([1.0, 0.0, 0.0], (n, 1)),
        touch_pads=np.zeros(n, dtype=int),
        touch_bodies=np.array([BODY] * n if bodies is None else bodies),
        touch_forces=np.ones(n),
    )


def _gpis() -> gg.GPIS:
    gp = gg.GPIS(gg.SquaredExponential(0.05), prior_mean=1.0, normal_scale=NORMAL_SCALE)
    return gp.add(np.array([[0.5, 0.0, 0.8]]), value_noise=1e-4)


def test_touch_fusion_adds_only_touches_beyond_the_spacing():
    gp = _gpis()
    fusion = TouchFusion(gp, FusionConfig(spacing=0.008, register=False), NORMAL_SCALE, BODY, None)
    a, b = [0.45, 0.0, 0.78], [0.45, 0.03, 0.78]
    assert fusion.fuse(_tactile([a, b])) == 2
    n = gp.num_observations
    assert fusion.fuse(_tactile([a, b])) == 0  # the same touches again
    near = [0.45, 0.005, 0.78]  # 5 mm from a used touch
    assert fusion.fuse(_tactile([near])) == 0
    assert gp.num_observations == n
    far = [0.45, -0.02, 0.78]
    assert fusion.fuse(_tactile([far, near])) == 1
    np.testing.assert_array_equal(fusion.used, [a, b, far])
    assert fusion.fuse(_tactile([[0.45, 0.06, 0.78]], bodies=[BODY + 1])) == 0  # another body
    assert fusion.fuse(_tactile(np.zeros((0, 3)))) == 0


def test_touch_fusion_works_in_the_estimates_frame():
    gp = _gpis()
    offset = np.array([0.03, -0.01, 0.0])
    fusion = TouchFusion(
        gp,
        FusionConfig(register=False),
        NORMAL_SCALE,
        BODY,
        None,
        to_estimate_frame=lambda p: p - offset,
    )
    world = np.array([[0.48, 0.0, 0.78]])
    assert fusion.fuse(_tactile(world)) == 1
    np.testing.assert_allclose(fusion.used, world - offset)
    # the GPIS has the touch where the object was perceived
    assert abs(gp.predict(world - offset, gradient=False).mean[0]) < 1e-2


def test_touch_fusion_of_a_non_gpis_takes_nothing_and_draws_nothing():
    state = _tactile([[0.45, 0.0, 0.78]])
    rng = np.random.default_rng(1058390)
    before = rng.bit_generator.state
    fusion = TouchFusion(OBJECTS["ball"].potential(PL), FusionConfig(), NORMAL_SCALE, BODY, rng)
    assert fusion.fuse(state) == 0
    assert rng.bit_generator.state == before
    assert len(fusion.used) == 0
    # a GPIS draws the touch's noise from the same generator
    gp_fusion = TouchFusion(_gpis(), FusionConfig(), NORMAL_SCALE, BODY, rng)
    assert gp_fusion.fuse(state) == 1
    assert rng.bit_generator.state != before


def test_a_complex_camera_eye_is_refused() -> None:
    from gpis_grasp.perception import stereo_normals

    obs = RayReading("stereo", np.array([[0.5, 0.0, 0.8]]), np.zeros((1, 3, 3)))
    with pytest.raises(ValueError, match="eye holds complex numbers"):
        stereo_normals(obs, DEFAULT_CAMERA_EYE + 0j)


def test_touches_are_fused_into_a_sparse_gpis_too():
    # fit_shape's scalable GP takes touches in the loop as the exact one does
    ball = gg.SpherePotential([0.5, 0.0, 0.78], 0.045, 0.1)
    sparse = gg.SparseGPIS(gg.SquaredExponential(0.03, 0.03), prior_mean=ball)
    fusion = TouchFusion(sparse, FusionConfig(register=False), NORMAL_SCALE, BODY, None)
    assert fusion.fuse(_tactile([[0.55, 0.0, 0.78]])) == 1
    assert sparse.num_observations == 1
    assert abs(sparse.predict(np.array([[0.55, 0.0, 0.78]]), gradient=False).mean[0]) < 0.01
