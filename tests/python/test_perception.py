"""Perception: free space on the stereo rays, the table, the completion prior, touch fusion."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from gpis_grasp.grasp import GraspConfig, shape_metric
from gpis_grasp.perception import (
    TRUSTED_PERCEPTION,
    free_space_observations,
    fuse_touches,
    initial_potential,
    select_new_touches,
    smooth_points,
    table_observations,
    touch_consistent,
)
from gpis_grasp.scene import TABLE_TOP_Z, Placement
from gpis_grasp.sim import Observation, build_scene

PL = Placement(0.50, 0.0)


def _cfg(**kw: object) -> GraspConfig:
    return replace(GraspConfig(obj="ball", placement=PL), **{**TRUSTED_PERCEPTION, **kw})


@pytest.fixture(scope="module")
def ball_stereo():
    scene = build_scene("ball", PL, settle_steps=10)
    rng = np.random.default_rng(7)
    eye = scene.camera.world_T_camera[:3, 3]
    stereo = scene.camera.observe(scene.sim, rng, body=scene.body).thinned(250, rng)
    return scene, stereo, eye


def test_free_space_keeps_f_positive_on_the_camera_side(ball_stereo):
    scene, stereo, eye = ball_stereo
    cfg = _cfg()
    gp, info = initial_potential(cfg, stereo, eye)
    assert info["free_space_points"] > 0
    u = stereo.points - eye
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    probe = stereo.points[::5] - 0.03 * u[::5]  # 3 cm in front of the hits, towards the camera
    assert np.all(gp.predict(probe, gradient=False).mean > 0.05)
    # without free space (the old construction) the same probes are much less clearly outside
    old, _ = initial_potential(
        replace(cfg, stereo_free_space=False, stereo_interior=False, table_free_space=False),
        stereo,
        eye,
    )
    assert np.median(gp.predict(probe, gradient=False).mean) > np.median(
        old.predict(probe, gradient=False).mean
    )
    p, v, n = free_space_observations(stereo, eye, cfg)
    assert len(p) == len(v) == len(n) and np.all(v > 0) and np.all(v < 1)


def test_table_constraint_removes_volume_below_the_table(ball_stereo):
    scene, stereo, eye = ball_stereo
    cfg = _cfg(stereo_interior=False)
    lo, hi = scene.bounds(0.04)
    xs, ys = np.linspace(lo[0], hi[0], 15), np.linspace(lo[1], hi[1], 15)
    X, Y = np.meshgrid(xs, ys)
    below = np.stack([X.ravel(), Y.ravel(), np.full(X.size, TABLE_TOP_Z - 0.015)], axis=1)
    with_table, _ = initial_potential(cfg, stereo, eye)
    without, _ = initial_potential(replace(cfg, table_free_space=False), stereo, eye)
    f_with = with_table.predict(below, gradient=False).mean
    f_without = without.predict(below, gradient=False).mean
    assert np.all(f_with > 0)  # no estimated volume below the table top
    # near the stereo points' footprint the layer holds f at about normal_scale * table_depth
    centre = np.abs(below[:, :2] - [PL.x, PL.y]).max(axis=1) < 0.03
    assert np.all(np.abs(f_with[centre] - cfg.normal_scale * cfg.table_depth) < 0.15)
    assert f_without.shape == f_with.shape
    pts, vals, _ = table_observations(stereo, cfg)
    assert np.all(pts[:, 2] < TABLE_TOP_Z) and np.all(vals > 0)


def test_touches_improve_the_metric_on_a_ball(ball_stereo):
    from gpis_grasp.experiments.fusion_in_the_loop import finger_touches

    scene, stereo, eye = ball_stereo
    cfg = _cfg()
    gp, _ = initial_potential(cfg, stereo, eye)
    m0 = shape_metric(gp, scene, 20)
    touches = finger_touches("ball", PL, 8, np.random.default_rng(3))
    added = sum(fuse_touches(gp, touches.subset(np.array([i])), cfg) for i in range(len(touches)))
    assert added == 8
    m1 = shape_metric(gp, scene, 20)
    assert m1["similarity"] > m0["similarity"] + 0.1
    assert m1["similarity"] > 0.7 and m1["iou"] > 0.7


def test_old_construction_gets_worse_with_touches(ball_stereo):
    """The regression this module fixes: value-only stereo + touch normals with their nominal
    noise at normal_scale 10 lose similarity as touches come in."""
    from gpis_grasp.experiments.fusion_in_the_loop import finger_touches

    scene, stereo, eye = ball_stereo
    cfg = GraspConfig(obj="ball", placement=PL)  # the default: the old construction
    gp, _ = initial_potential(cfg, stereo, eye)
    touches = finger_touches("ball", PL, 8, np.random.default_rng(3))
    fuse_touches(gp, touches, cfg)
    new_cfg = _cfg()
    gp_new, _ = initial_potential(new_cfg, stereo, eye)
    fuse_touches(gp_new, touches, new_cfg)
    assert (
        shape_metric(gp_new, scene, 20)["similarity"]
        > shape_metric(gp, scene, 20)["similarity"] + 0.3
    )


def test_gate_rejects_touches_of_a_moved_object(ball_stereo):
    from gpis_grasp.experiments.fusion_in_the_loop import finger_touches

    scene, stereo, eye = ball_stereo
    cfg = _cfg()
    gp, _ = initial_potential(cfg, stereo, eye)
    to_cam = (eye - PL.centre(scene.obj))[:2]
    to_cam /= np.linalg.norm(to_cam)
    moved = Placement(
        PL.x + 0.03 * to_cam[0], PL.y + 0.03 * to_cam[1]
    )  # pushed 3 cm towards the camera
    t = finger_touches("ball", moved, 40, np.random.default_rng(4))
    seen = t.subset(np.flatnonzero(t.normals[:, :2] @ to_cam > 0.5))  # on the side the camera saw
    assert len(seen) >= 5
    ok = touch_consistent(gp, seen, cfg)
    assert np.mean(ok) < 0.3
    # touches of the unmoved ball pass
    good = finger_touches("ball", PL, 20, np.random.default_rng(5))
    assert np.mean(touch_consistent(gp, good, cfg)) > 0.9
    n0 = gp.num_observations
    assert (
        fuse_touches(gp, seen, replace(cfg, touch_gate=None)) == len(seen)
        and gp.num_observations > n0
    )


def test_select_new_touches_spacing():
    pts = np.array([[0.0, 0, 0], [0.004, 0, 0], [0.02, 0, 0], [0.5, 0, 0]])
    obs = Observation("touch", pts, np.zeros((4, 3, 3)), np.tile([1.0, 0, 0], (4, 1)), 0.0)
    sub = select_new_touches(
        obs, np.array([1.0, 2.0, 0.5, 0.1]), np.array([[0.5, 0.0, 0.001]]), 0.008
    )
    # strongest first: index 1, then 0 is too close to it, 2 is new, 3 is near a used touch
    assert sub.points.tolist() == [pts[1].tolist(), pts[2].tolist()]


def test_primitive_modes_still_build(ball_stereo):
    scene, stereo, eye = ball_stereo
    prim, info = initial_potential(_cfg(mode="primitive"), stereo, eye)
    assert info["primitive"]["kind"] == "ball"
    gp, _ = initial_potential(_cfg(mode="gpis+primitive"), stereo, eye)
    assert shape_metric(gp, scene, 16)["similarity"] > 0.3
    with pytest.raises(ValueError, match="mode"):
        initial_potential(_cfg(mode="nope"), stereo, eye)


def test_sphere_prior_gives_the_far_field_a_slope(ball_stereo):
    scene, stereo, eye = ball_stereo
    flat, _ = initial_potential(_cfg(prior_mean="constant"), stereo, eye)
    sphere, _ = initial_potential(_cfg(prior_mean="sphere"), stereo, eye)
    far = np.array([[0.5, 0.35, TABLE_TOP_Z + 0.05]])  # 35 cm from the ball: beyond the data
    g_flat = flat.evaluate(far, True, False).gradient[0]
    g_sphere = sphere.evaluate(far, True, False).gradient[0]
    # rising away from the ball, where the constant prior is flat
    assert g_sphere[1] > 0.0 and np.linalg.norm(g_sphere) > 10 * np.linalg.norm(g_flat)
    with pytest.raises(ValueError, match="prior_mean"):
        initial_potential(_cfg(prior_mean="nope"), stereo, eye)


def test_true_shape_mode_is_the_exact_shape(ball_stereo):
    scene, stereo, eye = ball_stereo
    pot, _ = initial_potential(_cfg(mode="true-shape"), stereo, eye)
    # the scene's own object at its own placement: similarity 1 up to the grid
    assert shape_metric(pot, scene, 16)["similarity"] > 0.95
    c = scene.placement.centre(scene.obj)
    f = pot.evaluate(np.stack([c, c + [0.0, 0.0, 0.2]]), False).value
    assert f[0] < 0.0 < f[1]


def test_smooth_points_removes_depth_scatter_and_keeps_a_plane():
    rng = np.random.default_rng(3)
    xy = rng.uniform(-0.05, 0.05, size=(300, 2))
    flat = np.c_[xy, np.full(300, 0.8)]
    cov = np.tile(np.eye(3) * 1e-6, (300, 1, 1))
    exact = Observation("stereo", flat, cov)
    np.testing.assert_allclose(smooth_points(exact, 12).points, flat, atol=1e-12)
    noisy = Observation("stereo", flat + [0.0, 0.0, 1.0] * rng.normal(0, 0.003, (300, 1)), cov)
    out = smooth_points(noisy, 12)
    assert out.points.shape == flat.shape and out.covariance is noisy.covariance
    before = np.std(noisy.points[:, 2] - 0.8)
    after = np.std(out.points[:, 2] - 0.8)
    assert after < 0.5 * before
    assert smooth_points(noisy, 0) is noisy  # off


def test_no_stereo_points_is_a_clear_error(ball_stereo):
    scene, stereo, eye = ball_stereo
    empty = stereo.subset(np.zeros(0, dtype=int))
    with pytest.raises(ValueError, match="sees none of the object"):
        initial_potential(_cfg(mode="gpis"), empty, eye)
    with pytest.raises(ValueError, match="too few"):
        initial_potential(_cfg(mode="primitive"), empty, eye)
