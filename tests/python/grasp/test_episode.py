"""End-to-end grasps in the simulation: short, seeded, deterministic."""

from __future__ import annotations

import itertools
import math
import os
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest
from gpis_grasp.grasp import (
    FAILURES,
    Episode,
    GraspConfig,
    LiftConfig,
    ReachConfig,
    RecordConfig,
    RegraspConfig,
    run_grasp,
    shape_metric,
)
from gpis_grasp.grasp.recorder import LOG_KEYS
from gpis_grasp.objects import MeshObject
from gpis_grasp.robot import load_default_robot, start_posture
from gpis_grasp.scene import Placement

#: What every grasp's summary holds (a primitive fit adds "primitive", perception extras their
#: counts).
SUMMARY_KEYS = {
    "success",
    "failure",
    "grasp_triggered",
    "time_to_grasp",
    "time_to_first_touch",
    "touches_used",
    "attempts",
    "attempt_failures",
    "first_attempt_success",
    "attempt_clearance",
    "gpis_size",
    "stereo_points",
    "explore_touches",
    "exploration",
    "track_moves",
    "track_offset",
    "drift",
    "hold_drift",
    "lift_height",
    "similarity_perceived",
    "similarity_final",
    "iou_final",
    "simulated_time",
    "object_start",
    "wall_time",
    "loop_wall_time",
    "config",
}
SHORT_LIFT = LiftConfig(lift_time=0.5, hold_time=0.2)
GPIS_CAN = GraspConfig(
    obj="can", mode="gpis", seed=0, reach=ReachConfig(timeout=8.0), lift=SHORT_LIFT
)


#: The paper's robot mode on the ball: a fitted sphere as the potential; the full lift and hold.
#: The loop is chaotic, so one seed is one grasp; this mode holds the ball on each of seeds 0-7
#: (hold drift <= 0.4 mm), so the checks below are not a lucky seed's.
BALL = GraspConfig(obj="ball", mode="primitive", seed=3, reach=ReachConfig(timeout=8.0))


@pytest.fixture(scope="module")
def ball_run():
    return run_grasp(BALL)


@pytest.fixture(scope="module")
def gpis_run():
    # any grasp whose fingers touch the can before the lift (seeds 0-3 each fuse 2 to 4 touches)
    return run_grasp(GPIS_CAN)


def test_ball_is_grasped_lifted_and_held(ball_run) -> None:
    s = ball_run.summary
    assert s["grasp_triggered"]
    assert s["success"], s
    assert s["failure"] is None
    assert s["lift_height"] >= 0.10  # the success criteria
    assert s["drift"] <= 0.02
    assert 0.0 <= s["hold_drift"] <= 0.005  # and still while held (0.2 mm in this run)
    assert set(s) == SUMMARY_KEYS | {"primitive"}
    assert s["primitive"]["kind"] == "ball"
    # The log covers every control step of every phase at 100 Hz.
    log = ball_run.log
    t = log["t"]
    assert set(log) == set(LOG_KEYS) | {"metrics"}
    np.testing.assert_allclose(np.diff(t), 0.01, atol=1e-9)
    assert s["simulated_time"] == pytest.approx(t[-1], abs=1e-9)
    phases = list(dict.fromkeys(log["phase"]))
    assert phases == ["reach", "squeeze", "lift", "hold"]
    n = {p: log["phase"].count(p) for p in phases}
    # the squeeze 0.4 s, the lift 1.5 s, the hold 2 s (LiftConfig's defaults)
    assert (n["squeeze"], n["lift"], n["hold"]) == (40, 150, 200)
    assert s["time_to_grasp"] == pytest.approx(0.01 * n["reach"], abs=1e-9)
    assert log["q"].shape == (len(t), 14)
    assert log["pressure"].shape == (len(t), 6)
    # the controller's entries while reaching only, NaN after
    tasks = log["tasks"]
    assert len(tasks) > 5 and all(len(v) == len(t) for v in tasks.values())
    reaching = np.array(log["phase"]) == "reach"
    assert (
        np.isfinite(tasks["palm_f"][reaching]).all() and np.isnan(tasks["palm_f"][~reaching]).all()
    )
    assert tasks["tip_f"].shape == (len(t), 3)
    events = [e["event"] for e in ball_run.events]
    assert events[0] == "perceived" and events[-2:] == ["lifted", "held"]
    assert events.index("first touch") < events.index("grasp")
    assert ball_run.obj.kind == "ball" and ball_run.scene is None
    assert (
        s["config"]
        == GraspConfig(
            obj="ball", mode="primitive", seed=3, reach=ReachConfig(timeout=8.0)
        ).describe()
    )


def test_gpis_mode_adds_touches_incrementally(gpis_run) -> None:
    r = gpis_run
    s = r.summary
    assert s["success"] == (s["failure"] is None)
    assert s["failure"] is None or s["failure"] in FAILURES
    assert set(s) == SUMMARY_KEYS | {"superquadric"}
    size = r.log["gpis_size"]
    # the default estimate: the stereo points are in the superquadric fitted to them, the prior
    # mean; the GPIS holds the touches alone
    assert size[0] == 0 and s["stereo_points"] > 100
    assert set(s["superquadric"]) == {"centre", "semi_axes", "exponents", "taper"}
    assert s["superquadric"]["taper"] == 0.0  # a can's fit is not tapered
    assert np.all(np.diff(size) >= 0)  # observations only ever come in
    assert size[-1] > size[0]  # touches were fused
    # ... during the reach and the squeeze, while the object stands where the camera saw it, and
    # not once it moves with the hand
    phase = np.asarray(r.log["phase"])
    grew = np.flatnonzero(np.diff(size) > 0) + 1
    assert set(phase[grew]) <= {"reach", "squeeze"}
    assert size[phase == "lift"].min() == size[-1]
    # the gate (off by default) would drop some; here every touch used is in the GPIS
    assert size[-1] - size[0] == s["touches_used"] == len(r.observations["touches"])
    assert r.potential.num_observations == size[-1]
    assert len(r.observations["stereo"]) == s["stereo_points"]
    # a metric when perceived, on the reach's interval, at the grasp, after the squeeze's touches
    tags = [m["tag"] for m in r.log["metrics"]]
    assert tags[0] == "perceived" and "grasp" in tags and tags[-1] == "squeezed"
    assert s["similarity_perceived"] == r.log["metrics"][0]["similarity"]


def test_same_seed_gives_the_same_grasp(gpis_run) -> None:
    again = run_grasp(GPIS_CAN)
    np.testing.assert_array_equal(again.log["q"], gpis_run.log["q"])
    np.testing.assert_array_equal(again.log["object_position"], gpis_run.log["object_position"])
    np.testing.assert_array_equal(again.observations["touches"], gpis_run.observations["touches"])


_SHORT_GPIS_RUN = """
import hashlib, numpy as np
from gpis_grasp.grasp import GraspConfig, LiftConfig, ReachConfig, RecordConfig, run_grasp
r = run_grasp(GraspConfig(obj="can", mode="gpis", seed=0, reach=ReachConfig(timeout=4.0),
                          lift=LiftConfig(lift_time=0.2, hold_time=0.1),
                          record=RecordConfig(metric_every=1.0)))
print(hashlib.sha256(np.ascontiguousarray(r.log["q"]).tobytes()).hexdigest())
"""


def test_gpis_grasp_is_the_same_in_another_process() -> None:
    # Another process has other heap addresses and hash seeds: a sum whose order depends on either
    # (or on the thread count) makes the chaotic closed loop diverge within a few steps.
    def run(hash_seed: str) -> str:
        env = {**os.environ, "PYTHONHASHSEED": hash_seed}
        out = subprocess.run(
            [sys.executable, "-c", _SHORT_GPIS_RUN], env=env, capture_output=True, text=True
        )
        assert out.returncode == 0, out.stderr
        return out.stdout.strip()

    assert run("1") == run("9")


def test_an_object_the_camera_cannot_see_is_a_failure_not_an_error() -> None:
    # on the table in front of the camera's foot, below its field of view
    cfg = GraspConfig(obj="can", placement=Placement(1.0, -0.3), mode="gpis")
    r = run_grasp(cfg, keep_scene=True)
    s = r.summary
    assert s["failure"] == "no stereo points" and not s["success"]
    assert set(s) == SUMMARY_KEYS
    assert s["stereo_points"] == 0 and not s["grasp_triggered"]
    assert math.isnan(s["drift"]) and math.isnan(s["similarity_final"])
    assert r.events == [{"t": 0.0, "event": "no stereo points"}]
    # the can stands where it was put, out of view
    np.testing.assert_allclose(r.scene.object_pose()[:2, 3], [1.0, -0.3], atol=1e-3)
    assert len(r.scene.camera.observe(r.scene.sim, None, body=r.scene.body)) == 0
    # the exact shape needs no view: that mode reaches for it
    ep = Episode(GraspConfig(obj="can", placement=Placement(1.0, -0.3), mode="true-shape"))
    assert len(ep.perceive()) == 0
    pot, info = ep.estimate(ep.perceive())
    assert info == {} and pot.evaluate(ep.obj.centre(ep.cfg.placement)[None]).value[0] < 0


def test_true_shape_mode_follows_the_exact_shape() -> None:
    ep = Episode(GraspConfig(obj="ball", placement=Placement(0.5, 0.0), mode="true-shape"))
    pot, _ = ep.estimate(ep.perceive())
    # the scene's own object at its own placement: similarity 1 up to the grid
    assert shape_metric(pot, ep.scene, 16)["similarity"] > 0.95
    c = ep.obj.centre(ep.scene.placement)
    f = pot.evaluate(np.stack([c, c + [0.0, 0.0, 0.2]]), False).value
    assert f[0] < 0.0 < f[1]
    trimesh = pytest.importorskip("trimesh")
    mesh = MeshObject.from_trimesh(trimesh.creation.icosphere(2, 0.04), "icosphere")
    ep = Episode(GraspConfig(obj=mesh, mode="true-shape"))
    with pytest.raises(ValueError, match="mode 'true-shape' needs a box, can or ball"):
        ep.estimate(ep.perceive())


def test_a_reach_timeout_fails_and_tracking_switches_off() -> None:
    cfg = GraspConfig(
        obj="ball",
        placement=Placement(0.5, 0.0),
        reach=ReachConfig(timeout=0.3),
        regrasp=RegraspConfig(attempts=1),
        record=RecordConfig(metric_every=math.inf),
    )
    on = run_grasp(cfg)
    assert on.summary["failure"] == "timeout before the grasp formed"
    assert not on.summary["success"] and math.isnan(on.summary["time_to_grasp"])
    assert set(on.log["phase"]) == {"reach"}
    assert on.log["t"][-1] == pytest.approx(0.3, abs=0.011)
    assert "timeout" in [e["event"] for e in on.events]
    assert np.asarray(on.log["object_offset"]).shape == (len(on.log["t"]), 3)
    # metrics off while reaching: at perception and at the timeout only
    assert [m["tag"] for m in on.log["metrics"]] == ["perceived", "grasp"]
    off = run_grasp(cfg.with_parts(tracking={"every": math.inf}))
    assert off.summary["track_moves"] == 0
    np.testing.assert_array_equal(np.asarray(off.log["object_offset"]), 0.0)
    # the ball was not touched in 0.3 s and the tracker did not move the estimate: both runs
    # command the same joints (tracking draws from its own generator)
    assert on.summary["track_moves"] == 0
    np.testing.assert_array_equal(np.asarray(on.log["q_cmd"]), np.asarray(off.log["q_cmd"]))


#: A regrasp quick to run: the hand opens in 0.1 s, the palm rises for 0.2 s, the arm goes
#: back for 0.6 s and waits 0.3 s
QUICK_REGRASP = RegraspConfig(
    attempts=2, open_time=0.1, rise_time=0.2, return_time=0.6, settle_time=0.3
)


def test_a_failed_attempt_retreats_looks_again_and_tries_again() -> None:
    cfg = GraspConfig(
        obj="ball",
        placement=Placement(0.5, 0.0),
        reach=ReachConfig(timeout=0.3),  # no grasp forms in 0.3 s
        regrasp=QUICK_REGRASP,
        record=RecordConfig(metric_every=math.inf),
    )
    r = run_grasp(cfg)
    s = r.summary
    assert s["attempts"] == 2 and not s["success"] and not s["first_attempt_success"]
    assert s["attempt_failures"] == ["timeout before the grasp formed"] * 2
    assert s["failure"] == "timeout before the grasp formed"
    assert len(s["attempt_clearance"]) == 2 and all(math.isnan(c) for c in s["attempt_clearance"])
    assert [e["event"] for e in r.events] == [
        "perceived",
        "timeout",
        "retreated",
        "perceived again",
        "timeout",
    ]
    # reach, the retreat's four moves, reach again: steps of 10 ms
    runs = [(k, len(list(g))) for k, g in itertools.groupby(r.log["phase"])]
    assert runs == [("reach", 30), ("retreat", 10 + 20 + 60 + 30), ("reach", 30)]
    assert s["simulated_time"] == pytest.approx(0.3 + 1.2 + 0.3, abs=0.011)
    # the camera looked again with the arm back at the start posture
    q_looked = r.log["q"][30 + 120 - 1]
    np.testing.assert_allclose(q_looked, start_posture(load_default_robot()), atol=0.02)
    # the shape metrics are the first attempt's: a later estimate is of the object where it lies
    assert [m["tag"] for m in r.log["metrics"]] == ["perceived", "grasp"]
    # one attempt: the reach alone, as before there were more
    one = run_grasp(cfg.with_parts(regrasp={"attempts": 1}))
    assert one.summary["attempts"] == 1 and set(one.log["phase"]) == {"reach"}
    np.testing.assert_array_equal(one.log["q_cmd"], r.log["q_cmd"][:30])


def test_a_grasp_that_lifts_the_object_is_not_tried_again(ball_run) -> None:
    again = run_grasp(replace(BALL, regrasp=QUICK_REGRASP))
    s = again.summary
    assert s["success"] and s["first_attempt_success"] and s["attempts"] == 1
    assert s["attempt_failures"] == [None]
    # the camera saw the ball well above the table (or not at all, hidden in the hand)
    (clearance,) = s["attempt_clearance"]
    assert clearance >= QUICK_REGRASP.held_clearance
    assert ball_run.summary["attempt_clearance"] == [clearance]
    np.testing.assert_array_equal(again.log["q_cmd"], ball_run.log["q_cmd"])


def test_no_further_attempt_when_the_camera_does_not_see_the_object() -> None:
    # the exact shape needs no view to reach for an object out of the camera's view; after the
    # first attempt times out the view has nothing to reach for
    cfg = GraspConfig(
        obj="can",
        placement=Placement(1.0, -0.3),
        mode="true-shape",
        reach=ReachConfig(timeout=0.2),
        regrasp=replace(QUICK_REGRASP, attempts=3),
        record=RecordConfig(metric_every=math.inf),
    ).with_parts(tracking={"every": math.inf})  # nothing seen to track
    r = run_grasp(cfg)
    s = r.summary
    assert s["attempts"] == 1 and s["failure"] == "timeout before the grasp formed"
    assert [e["event"] for e in r.events][-2:] == [
        "retreated",
        "not seen on the table: no further attempt",
    ]
