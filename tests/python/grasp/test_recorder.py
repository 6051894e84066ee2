"""The grasp's recorder on a real scene: the per-step log, events, replay frames and shape
metrics at their times; the shape metric itself."""

from __future__ import annotations

import math

import numpy as np
import pytest
from gpis_grasp.grasp import RecordConfig, Recorder, shape_metric
from gpis_grasp.grasp.recorder import LOG_KEYS
from gpis_grasp.robot import DRAW_CHAINS
from gpis_grasp.scene import Placement
from gpis_grasp.shapes import fitted_gpis
from gpis_grasp.sim import build_scene

PL = Placement(0.5, 0.02)
OFFSET = np.array([0.01, -0.02, 0.0])
TOUCHES = np.array([[0.5, 0.0, 0.75], [0.52, 0.02, 0.76]])


@pytest.fixture(scope="module")
def recorded():
    """Ten control periods of 10 ms on the ball scene, with a metric every 50 ms, a touch batch
    at the seventh and a replay frame every 30 ms."""
    scene = build_scene("ball", PL, settle_steps=10)
    gp = fitted_gpis(scene.obj, PL, count=30, rng=np.random.default_rng(1058390))
    cfg = RecordConfig(
        metric_every=0.05, metric_resolution=12, snapshot_every=0.03, capture_estimates=True
    )
    rec = Recorder(cfg, scene, gp, lambda: OFFSET.copy(), lambda: TOUCHES)
    rec.start()
    assert rec.t == 0.0
    rec.event("perceived", stereo_points=30)
    q = scene.sim.q()
    for k in range(10):
        q_cmd = q + 0.001 * k
        scene.sim.set_targets(q_cmd)
        scene.sim.step(10)
        rec.step("reach" if k < 8 else "squeeze", q_cmd, scene.sim.tactile(), {"k": k})
        rec.metric_due("reach", touched=(k == 6))
        rec.frame_due("reach")
    return scene, gp, rec


def test_the_log_has_one_entry_per_step(recorded) -> None:
    scene, gp, rec = recorded
    log = rec.arrays()
    assert set(log) == set(LOG_KEYS) | {"metrics"}
    np.testing.assert_allclose(log["t"], 0.01 * np.arange(1, 11), atol=1e-9)
    assert log["phase"] == ["reach"] * 8 + ["squeeze"] * 2
    assert list(log["tasks"]) == ["k"]
    np.testing.assert_array_equal(log["tasks"]["k"], np.arange(10.0))
    assert log["q"].shape == log["q_cmd"].shape == log["dq"].shape == (10, 14)
    assert log["pressure"].shape == log["pad_force"].shape == (10, 6)
    np.testing.assert_allclose(log["q_cmd"][3] - log["q_cmd"][0], 0.003, atol=1e-12)
    # the last entry is the world after the last step
    np.testing.assert_array_equal(log["q"][-1], scene.sim.q())
    np.testing.assert_array_equal(
        log["palm_position"][-1], scene.sim.link_pose("palm_centre")[:3, 3]
    )
    np.testing.assert_array_equal(log["object_position"][-1], scene.object_pose()[:3, 3])
    np.testing.assert_array_equal(log["gpis_size"], gp.num_observations)
    np.testing.assert_array_equal(log["touches_used"], len(TOUCHES))
    np.testing.assert_array_equal(log["object_offset"], np.tile(OFFSET, (10, 1)))
    assert log["contacts"].shape == (10,)


def test_metrics_come_at_their_interval_and_at_touch_batches(recorded) -> None:
    _, gp, rec = recorded
    # one at 50 ms; one at the touch batch (70 ms), which restarts the interval: none at 100 ms
    times = [m["t"] for m in rec.metrics]
    np.testing.assert_allclose(times, [0.05, 0.07], atol=1e-9)
    assert [m["tag"] for m in rec.metrics] == ["reach", "reach"]
    for m in rec.metrics:
        assert 0.0 <= m["similarity"] <= 1.0 and 0.0 <= m["iou"] <= 1.0
        assert m["gpis_size"] == gp.num_observations
    assert rec.metric_wall > 0.0
    # each metric kept the estimate's zero level set, drawn where the object is now
    assert len(rec.estimates) == 2
    e = rec.estimates[0]
    assert e["t"] == rec.metrics[0]["t"] and "30 obs" in e["label"]
    # marching cubes on a 28^3 grid over a 0.21 m box: vertices within a cell of the zero set
    f = gp.predict(e["verts"] - OFFSET, gradient=False, variance=False).mean
    assert np.abs(f).max() < 0.05


def test_replay_frames_come_every_snapshot_interval(recorded) -> None:
    scene, _, rec = recorded
    times = [s["t"] for s in rec.snapshots]
    np.testing.assert_allclose(times, [0.03, 0.06, 0.09], atol=1e-9)
    last = rec.snapshots[-1]
    assert last["tag"] == "reach"
    assert set(last["links"]) == {n for chain in DRAW_CHAINS for n in chain}
    np.testing.assert_allclose(last["touches"], TOUCHES + OFFSET)
    assert np.asarray(last["object"]).shape == (4, 4)
    rec.snapshot("now")
    now = rec.snapshots[-1]
    np.testing.assert_array_equal(now["object"], scene.object_pose())
    np.testing.assert_array_equal(
        now["links"]["palm_link"], scene.sim.link_pose("palm_link")[:3, 3]
    )
    rec.snapshots.pop()


def test_events_carry_their_time_and_fields(recorded) -> None:
    _, _, rec = recorded
    assert rec.events[0] == {"t": 0.0, "event": "perceived", "stereo_points": 30}


def test_metrics_off_while_reaching() -> None:
    scene = build_scene("ball", PL, settle_steps=0)
    rec = Recorder(
        RecordConfig(metric_every=math.inf),
        scene,
        scene.obj.potential(PL),
        lambda: np.zeros(3),
        lambda: np.zeros((0, 3)),
    )
    rec.start()
    for _ in range(3):
        scene.sim.step(10)
        rec.metric_due("reach", touched=True)
    assert rec.metrics == [] and rec.gpis_size() == 0  # an analytic potential has no size


def test_shape_metric_of_the_exact_shape_is_one_and_of_a_moved_one_less() -> None:
    scene = build_scene("box", Placement(0.5, 0.0, 0.4), settle_steps=0)
    exact = shape_metric(scene.obj.potential(scene.placement), scene, 16)
    # the object's own potential at its own placement: 1 up to the grid (corner rounding)
    assert exact["similarity"] > 0.95 and exact["iou"] > 0.9
    moved = shape_metric(scene.obj.potential(Placement(0.52, 0.0, 0.4)), scene, 16)
    assert moved["iou"] < exact["iou"] - 0.2 and moved["similarity"] < exact["similarity"]


@pytest.mark.parametrize(
    "field, value, match",
    [
        ("metric_every", 0.0, "metric_every and snapshot_every must be positive"),
        ("metric_every", math.nan, "metric_every and snapshot_every must be positive"),
        ("snapshot_every", -1.0, "metric_every and snapshot_every must be positive"),
        ("metric_resolution", 1, "metric_resolution must be >= 2"),
    ],
)
def test_record_config_names_a_bad_field(field: str, value, match: str) -> None:
    with pytest.raises(ValueError, match=f"RecordConfig.{match}"):
        RecordConfig(**{field: value})
