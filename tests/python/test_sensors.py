"""The ray sensors: readings against the true surfaces, the stereo noise model, regions of
interest, camera frames."""

from __future__ import annotations

import math

import numpy as np
import pytest
from gpis_grasp.scene import Placement
from gpis_grasp.sensors import LaserScanner, RayReading, StereoCamera, look_at, pose
from gpis_grasp.sim import SimWorld, build_scene


@pytest.fixture(scope="module")
def ball_scene():
    return build_scene("ball", Placement(0.5, 0.0), settle_steps=10)


# ---- readings ----
def test_subset_and_thinned_keep_order_covariances_and_bodies(ball_scene) -> None:
    sc = ball_scene
    full = sc.camera.observe(sc.sim, np.random.default_rng(1058390))
    assert len(full) > 500 and len(set(full.body.tolist())) > 1  # the ball, the table, the floor
    thin = full.thinned(200, np.random.default_rng(5))
    assert len(thin) == 200 and thin.sensor == "stereo"
    # each thinned point is one of the reading's, in the reading's order, with its own
    # covariance and body
    index = np.array([np.flatnonzero((full.points == p).all(axis=1))[0] for p in thin.points])
    assert np.all(np.diff(index) > 0)
    np.testing.assert_array_equal(thin.covariance, full.covariance[index])
    np.testing.assert_array_equal(thin.body, full.body[index])
    # the generator decides which: the same seed, the same points
    again = full.thinned(200, np.random.default_rng(5))
    np.testing.assert_array_equal(again.points, thin.points)
    assert full.thinned(len(full), np.random.default_rng(5)) is full  # nothing to drop
    sub = full.subset(np.array([7, 2, 9]))
    np.testing.assert_array_equal(sub.points, full.points[[7, 2, 9]])
    np.testing.assert_array_equal(sub.covariance, full.covariance[[7, 2, 9]])
    np.testing.assert_array_equal(sub.body, full.body[[7, 2, 9]])
    # a reading without bodies keeps none
    bare = RayReading("laser", full.points[:5], full.covariance[:5])
    assert len(bare.subset(np.array([0, 3])).body) == 0


@pytest.mark.parametrize("name", ["ball", "can", "box"])
def test_stereo_points_lie_on_the_surface_within_their_noise(name: str) -> None:
    sc = build_scene(name, Placement(0.5, -0.05, 0.3), settle_steps=50)
    f = sc.true_shape
    exact = sc.camera.observe(sc.sim, None, body=sc.body)
    assert len(exact) > 100
    assert np.all(exact.body == sc.body)
    # Without noise the hits are on the surface (faces: to 1e-4 m), except that Bullet rounds the
    # edges by its collision margin (0.1 x the smallest half extent, <= 3.5 mm), which grazing rays
    # at a rim see: a few per cent of the points, up to about the margin.
    err = np.abs(f(exact.points))
    assert np.median(err) < 1e-4
    assert np.percentile(err, 95) < 1.5e-3
    assert err.max() < 8e-3
    rng = np.random.default_rng(1058390)
    noisy = sc.camera.observe(sc.sim, rng, body=sc.body)
    # The noise matches its stated covariance: d^T Sigma^-1 d is chi-squared with 3 dof.
    d = noisy.points - exact.points
    chi2 = np.einsum("ni,nij,nj->n", d, np.linalg.inv(noisy.covariance), d)
    # 3 degrees of freedom: mean 3; with > 100 points the mean is within 3 +- 0.8 (about 5 sigma).
    assert abs(chi2.mean() - 3.0) < 0.8
    # Depth noise of a small-baseline rig at ~1 m: a few mm.
    sigma = np.sqrt(np.linalg.eigvalsh(noisy.covariance)[:, -1])
    assert 1e-3 < sigma.mean() < 1e-2
    thinned = sc.camera.observe(sc.sim, rng, body=sc.body, max_points=60)
    assert len(thinned) == 60


def test_stereo_depth_noise_grows_with_the_square_of_the_depth() -> None:
    # A wall square to the optical axis, seen from 0.5 m and from 1.0 m: every point of a view
    # has the same depth z, and the depth error (along the optical axis) has sd
    # z^2 sigma_d / (f b). The lateral noise adds sl sin(angle off axis) to it, at most 0.3 of
    # sigma_z at 0.5 m in the image corners (about 1 % of the sd on average).
    sim = SimWorld(pads=False)
    sim.world.add_box(np.array([0.1, 4.0, 4.0]), pose((3.05, 0.0, 1.0)), 0.0, 0.8)
    sd = {}
    for z in (0.5, 1.0):
        eye = np.array([3.0 - z, 0.0, 1.0])
        cam = StereoCamera(look_at(eye, eye + [1.0, 0.0, 0.0]))
        exact = cam.observe(sim, None)
        noisy = cam.observe(sim, np.random.default_rng(1058390))
        assert len(exact) == cam.width * cam.height  # the wall fills the view
        np.testing.assert_allclose(exact.points[:, 0], 3.0, atol=1e-9)
        depth_error = noisy.points[:, 0] - exact.points[:, 0]
        sd[z] = float(np.std(depth_error))
        # 19200 points: the sd is estimated to 0.5 %
        np.testing.assert_allclose(sd[z], cam.depth_sigma(np.array(z)), rtol=0.03)
    np.testing.assert_allclose(sd[1.0] / sd[0.5], 4.0, rtol=0.04)


def test_laser_points_lie_on_the_surface_within_a_millimetre() -> None:
    sc = build_scene("box", Placement(0.5, 0.0, 0.4), settle_steps=50)
    scanner = LaserScanner(look_at(np.array([0.5, -0.8, 1.1]), sc.obj.centre(sc.placement)))
    rng = np.random.default_rng(3)
    obs = scanner.observe(sc.sim, rng, body=sc.body)
    assert len(obs) > 200 and obs.sensor == "laser"
    r = sc.true_shape(obs.points)
    # RMS distance to the surface ~ 1 mm range noise (rays hit at an angle: <= 1 mm); the edge
    # rounding adds a little at the edges.
    assert 3e-4 < np.sqrt(np.mean(r**2)) < 1.3e-3
    assert np.abs(r).max() < 6e-3
    assert len(scanner.observe(sc.sim, rng, body=sc.body, max_points=40)) == 40


# ---- regions of interest ----
def test_region_of_interest_sees_the_same_object_points() -> None:
    scene = build_scene("can", Placement(0.5, 0.0), settle_steps=10)
    cam = scene.camera
    full = cam.observe(scene.sim, None, body=scene.body)
    c = full.points.mean(axis=0)
    pix = cam.pixels_near(c, float(np.linalg.norm(full.points - c, axis=1).max()) + 0.01)
    assert 0 < len(pix) < 0.2 * cam.width * cam.height
    roi = cam.observe(scene.sim, None, body=scene.body, pixels=pix)
    assert len(roi) == len(full)
    np.testing.assert_allclose(np.sort(roi.points, axis=0), np.sort(full.points, axis=0))
    # rays only as long as needed: a range short of the can sees nothing of it
    eye = cam.world_T_camera[:3, 3]
    near = float(np.linalg.norm(full.points - eye, axis=1).min())
    assert len(cam.observe(scene.sim, None, body=scene.body, max_range=0.9 * near)) == 0
    with pytest.raises(ValueError, match="pixels must be indices"):
        cam.observe(scene.sim, None, pixels=np.array([-1]))
    with pytest.raises(ValueError, match="max_range must be positive"):
        cam.observe(scene.sim, None, max_range=0.0)
    with pytest.raises(ValueError, match="radius positive"):
        cam.pixels_near(c, 0.0)
    with pytest.raises(ValueError, match="centre must be finite"):
        cam.pixels_near(np.array([np.nan, 0.0, 0.0]), 0.1)


def test_rays_follow_a_camera_moved_in_place() -> None:
    eye = np.array([1.0, 0.0, 1.0])
    cam = StereoCamera(look_at(eye, np.array([0.0, 0.0, 1.0])), width=8, height=6)
    origin, d = cam.rays()
    assert d.shape == (48, 3)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(
        d.mean(axis=0) / np.linalg.norm(d.mean(axis=0)), [-1, 0, 0], atol=1e-12
    )
    cam.world_T_camera[:3, 3] += [0.0, 0.5, 0.0]  # the cached rays must not outlive the pose
    origin2, d2 = cam.rays()
    np.testing.assert_allclose(origin2, origin + [0.0, 0.5, 0.0])
    np.testing.assert_array_equal(d2, d)
    cam.world_T_camera[:] = look_at(eye, np.array([1.0, 1.0, 1.0]))
    _, d3 = cam.rays()
    np.testing.assert_allclose(
        d3.mean(axis=0) / np.linalg.norm(d3.mean(axis=0)), [0, 1, 0], atol=1e-12
    )


# ---- frames ----
def test_look_at_frames_the_target_and_rejects_degenerate_views() -> None:
    eye, target = np.array([0.5, -0.8, 1.1]), np.array([0.5, 0.0, 0.75])
    T = look_at(eye, target)
    R = T[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) > 0.0
    np.testing.assert_allclose(T[:3, 3], eye)
    d = (target - eye) / np.linalg.norm(target - eye)
    np.testing.assert_allclose(R[:, 2], d, atol=1e-12)  # z looks at the target
    assert R[2, 1] < 0.0  # image y points down
    with pytest.raises(ValueError, match="coincide"):
        look_at(eye, eye)
    with pytest.raises(ValueError, match="coincide"):
        look_at(eye, np.array([np.nan, 0.0, 0.0]))
    with pytest.raises(ValueError, match="collinear"):
        look_at(eye, eye + np.array([0.0, 0.0, -1.0]))
    with pytest.raises(ValueError, match="up holds NaN"):
        look_at(eye, target, up=(0.0, float("nan"), 1.0))


def test_pose_turns_about_z_and_places_the_origin() -> None:
    T = pose((0.1, 0.2, 0.3), math.pi / 2)
    np.testing.assert_allclose(T[:3, :3] @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(T[:3, 3], [0.1, 0.2, 0.3])
    np.testing.assert_array_equal(T[3], [0.0, 0.0, 0.0, 1.0])


# ---- arguments refused by name ----
def test_poses_refuse_complex_and_missing_positions() -> None:
    with pytest.raises(ValueError, match="position holds complex numbers"):
        pose(np.ones(3) * 1j)
    with pytest.raises(ValueError, match="eye holds complex numbers"):
        look_at(np.ones(3, complex), np.zeros(3))
    with pytest.raises(ValueError, match="target is None"):
        look_at(np.ones(3), None)
    with pytest.raises(ValueError, match="up holds complex numbers"):
        look_at(np.ones(3), np.zeros(3), up=(0, 0, 1j))
    cam = StereoCamera(look_at(np.ones(3), np.zeros(3)))
    with pytest.raises(ValueError, match="centre holds complex numbers"):
        cam.pixels_near(np.zeros(3, complex), 0.1)


def test_observe_refuses_pixels_that_are_not_indices(ball_scene) -> None:
    sc = ball_scene
    for pixels, match in (([0.5, 1.0], "whole pixel indices"), ([1j], "pixels holds complex")):
        with pytest.raises(ValueError, match=match):
            sc.camera.observe(sc.sim, None, pixels=pixels)
    whole = sc.camera.observe(sc.sim, None, pixels=np.array([7.0, 9.0]))
    same = sc.camera.observe(sc.sim, None, pixels=np.array([7, 9]))
    np.testing.assert_array_equal(whole.points, same.points)
