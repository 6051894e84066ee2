"""Object tracking by re-perception: TranslatedPotential, the translation fit, the tracker following
an object moved in the Bullet world, its configuration."""

from __future__ import annotations

import math

import gpis_grasp as gg
import numpy as np
import pytest
from gpis_grasp import _core
from gpis_grasp.perception import PerceptionConfig, estimate_shape
from gpis_grasp.scene import Placement
from gpis_grasp.sensors import pose
from gpis_grasp.sim import build_scene
from gpis_grasp.tracking import ObjectTracker, TrackerConfig, estimate_translation

CENTRE = np.array([0.5, 0.0, 0.77])


def _sphere_points(n: int, rng: np.random.Generator, r: float = 0.045) -> np.ndarray:
    d = rng.normal(size=(n, 3))
    d[:, 0] = -np.abs(d[:, 0])  # the side facing a camera at -x
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return CENTRE + r * d


def test_translated_potential_is_the_inner_one_moved():
    inner = _core.SpherePotential(CENTRE, 0.045)
    moved = _core.TranslatedPotential(inner, np.array([0.02, -0.01, 0.0]))
    x = np.random.default_rng(0).uniform(-0.1, 0.1, size=(200, 3)) + CENTRE
    a, b = moved.evaluate(x, hessian=True), inner.evaluate(x - [0.02, -0.01, 0.0], hessian=True)
    np.testing.assert_array_equal(a.value, b.value)
    np.testing.assert_array_equal(a.gradient, b.gradient)
    np.testing.assert_array_equal(a.hessian, b.hessian)
    moved.offset = np.zeros(3)
    np.testing.assert_array_equal(moved.evaluate(x).value, inner.evaluate(x).value)
    with pytest.raises(ValueError, match="offset has 2 entries, expected 3"):
        moved.offset = np.zeros(2)
    with pytest.raises(ValueError, match="offset holds NaN"):
        moved.offset = np.array([0.0, math.nan, 0.0])
    np.testing.assert_array_equal(moved.offset, np.zeros(3))  # a rejected offset changes nothing


def test_translated_gpis_sees_later_observations():
    rng = np.random.default_rng(1)
    gp = gg.GPIS(gg.SquaredExponential(0.05)).add(_sphere_points(40, rng), value_noise=1e-6)
    moved = _core.TranslatedPotential(gp, np.array([0.03, 0.0, 0.0]))
    p = np.array([[0.6, 0.0, 0.77]])
    before = float(moved.evaluate(p).value[0])
    gp.add(p - [0.03, 0.0, 0.0], value_noise=1e-6)  # a touch, added in the estimate's frame
    assert abs(float(moved.evaluate(p).value[0])) < 1e-3 < abs(before)


@pytest.mark.parametrize("noise", [0.0, 0.002])
def test_estimate_translation_recovers_a_push(noise):
    rng = np.random.default_rng(2)
    est = _core.SpherePotential(CENTRE, 0.045)
    push = np.array([0.025, -0.015])
    pts = _sphere_points(150, rng) + [push[0], push[1], 0.0]
    pts += noise * rng.normal(size=pts.shape)
    t, _ = estimate_translation(est, pts, np.zeros(2))  # to 1 mm steps: within 1 mm
    assert np.linalg.norm(t - push) < 1e-3 + noise
    t, rms = estimate_translation(est, pts, np.zeros(2), tolerance=1e-6)
    assert np.linalg.norm(t - push) < 1e-4 + noise
    assert rms < 10.0 * noise + 1e-4  # f rises about 10 per metre at the surface


def test_estimate_translation_does_not_slide_along_a_lone_face():
    """Points of one box face constrain only the translation along its normal."""
    rng = np.random.default_rng(3)
    box = _core.BoxPotential(CENTRE, np.array([0.06, 0.06, 0.11]))
    face = np.column_stack(
        [
            np.full(100, CENTRE[0] - 0.03 + 0.01),
            rng.uniform(-0.02, 0.02, 100) + CENTRE[1],
            rng.uniform(-0.04, 0.04, 100) + CENTRE[2],
        ]
    )  # the -x face, pushed 1 cm along +x
    t, _ = estimate_translation(box, face, np.zeros(2))
    assert abs(t[0] - 0.01) < 1e-3 and abs(t[1]) < 1e-3


def test_estimate_translation_rejects_bad_points():
    est = _core.SpherePotential(CENTRE, 0.045)
    with pytest.raises(ValueError, match=r"points must be \(N, 3\)"):
        estimate_translation(est, np.zeros((4, 2)), np.zeros(2))
    with pytest.raises(ValueError, match="NaN"):
        estimate_translation(est, np.full((4, 3), math.nan), np.zeros(2))


@pytest.mark.parametrize("mode", ["gpis", "primitive"])
def test_tracker_follows_an_object_moved_in_the_world(mode):
    """Perceive the can, fit the estimate, move the can 3 cm in Bullet: the tracker's next look
    moves the controller's potential by that translation; without a move it stays put."""
    pl = Placement(0.5, 0.0)
    scene = build_scene("can", pl, settle_steps=50)
    rng = np.random.default_rng(4)
    cam = scene.camera
    stereo = cam.observe(scene.sim, rng, body=scene.body).thinned(250, rng)
    eye = cam.world_T_camera[:3, 3]
    est, _ = estimate_shape(stereo, eye, PerceptionConfig(), estimate=mode, primitive="can")
    tracker = ObjectTracker(est, cam, scene.body, stereo.points)
    assert not tracker.look(scene.sim, rng)  # nothing moved: noise stays inside the deadband
    np.testing.assert_array_equal(tracker.offset, np.zeros(3))
    T = scene.object_pose()
    scene.sim.world.set_body_pose(scene.body, pose(T[:3, 3] + [0.03, 0.02, 0.0]))
    assert tracker.look(scene.sim, rng)
    assert np.linalg.norm(tracker.offset - [0.03, 0.02, 0.0]) < 0.006
    # the controller's potential now has the can's visible surface where the can is
    seen = cam.observe(scene.sim, None, body=scene.body).points
    moved_f = np.abs(tracker.potential.evaluate(seen).value)
    still_f = np.abs(est.evaluate(seen).value)
    assert np.median(moved_f) < 0.03 and np.median(moved_f) < 0.3 * np.median(still_f)
    # the same points taken back to the estimate's frame (where touches are fused) lie on it
    assert np.median(np.abs(est.evaluate(tracker.to_estimate_frame(seen)).value)) < 0.03
    # out of the region of interest (knocked off the table): no points, no move, no error
    before = tracker.offset.copy()
    scene.sim.world.set_body_pose(scene.body, pose(T[:3, 3] + [0.0, 2.0, 0.0]))
    assert not tracker.look(scene.sim, rng)
    np.testing.assert_array_equal(tracker.offset, before)
    assert tracker.seen == 0
    assert not tracker.find(scene.sim, rng)  # nowhere in the camera's view: lost
    np.testing.assert_array_equal(tracker.offset, before)


def test_tracker_finds_an_object_rolled_out_of_its_region_of_interest():
    """A push rolls the can 20 cm: the region of interest around the estimate sees nothing of
    it, the camera's whole view finds it and the potential follows it there."""
    scene = build_scene("can", Placement(0.5, -0.05), settle_steps=50)
    rng = np.random.default_rng(5)
    cam = scene.camera
    stereo = cam.observe(scene.sim, rng, body=scene.body).thinned(250, rng)
    eye = cam.world_T_camera[:3, 3]
    est, _ = estimate_shape(stereo, eye, PerceptionConfig(), estimate="gpis", primitive="can")
    tracker = ObjectTracker(est, cam, scene.body, stereo.points)
    T = scene.object_pose()
    scene.sim.world.set_body_pose(scene.body, pose(T[:3, 3] + [0.0, 0.2, 0.0]))
    assert not tracker.look(scene.sim, rng) and tracker.seen < tracker.config.min_points
    assert tracker.find(scene.sim, rng)
    assert np.linalg.norm(tracker.offset - [0.0, 0.2, 0.0]) < 0.006, tracker.offset
    assert tracker.seen >= tracker.config.min_points


def test_tracker_counts_its_looks_and_moves():
    scene = build_scene("ball", Placement(0.5, 0.0), settle_steps=10)
    cam = scene.camera
    stereo = cam.observe(scene.sim, None, body=scene.body)
    est = _core.SpherePotential(scene.obj.centre(scene.placement), 0.045)
    cfg = TrackerConfig(min_points=10_000)  # more than the camera can see of the ball
    tracker = ObjectTracker(est, cam, scene.body, stereo.points, cfg)
    T = scene.object_pose()
    scene.sim.world.set_body_pose(scene.body, pose(T[:3, 3] + [0.03, 0.0, 0.0]))
    assert not tracker.look(scene.sim, None)  # too few points: no update
    assert tracker.looks == 1 and tracker.moves == 0
    tracker.config = TrackerConfig()
    assert tracker.look(scene.sim, None) and tracker.looks == 2 and tracker.moves == 1
    with pytest.raises(ValueError, match=r"first_points must be \(N, 3\)"):
        ObjectTracker(est, cam, scene.body, np.zeros((0, 3)))


@pytest.mark.parametrize(
    "field, value, match",
    [
        ("every", 0.0, "TrackerConfig.every must be positive"),
        ("every", math.nan, "TrackerConfig.every must be positive"),
        ("deadband", -0.01, "TrackerConfig.deadband must be finite and >= 0"),
        ("margin", math.nan, "TrackerConfig.margin must be finite and >= 0"),
        ("points", 0, "TrackerConfig.points must be >= 1"),
        ("min_points", -1, "min_points >= 0"),
    ],
)
def test_tracker_config_rejects_bad_settings(field, value, match):
    with pytest.raises(ValueError, match=match):
        TrackerConfig(**{field: value})


def test_tracking_is_off_at_infinite_intervals():
    assert TrackerConfig().enabled
    assert not TrackerConfig(every=math.inf).enabled
