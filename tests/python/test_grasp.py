"""End-to-end grasps in the simulation: short, seeded, deterministic."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from gpis_grasp.grasp import (
    _HAND_FLEXION,
    GraspConfig,
    _grasp_ready,
    fit_primitive,
    physics_gains,
    run_grasp,
)
from gpis_grasp.robot import load_default_robot
from gpis_grasp.scene import OBJECTS, Placement
from gpis_grasp.shapes import sample_surface


@pytest.fixture(scope="module")
def ball_run():
    # The paper's robot mode on the ball: a fitted sphere as the potential.
    return run_grasp(GraspConfig(obj="ball", mode="primitive", seed=3, reach_timeout=8.0))


def test_ball_is_grasped_lifted_and_held(ball_run) -> None:
    s = ball_run.summary
    assert s["grasp_triggered"]
    assert s["success"], s
    assert s["lift_height"] >= 0.10  # the criterion
    assert s["drift"] <= 0.02
    assert 0.0 <= s["hold_drift"] <= 0.005  # and still while held (measured 0.2 mm)
    # The log covers every control step of every phase at 100 Hz.
    t = ball_run.log["t"]
    np.testing.assert_allclose(np.diff(t), 0.01, atol=1e-9)
    assert {"reach", "squeeze", "lift", "hold"} <= set(ball_run.log["phase"])
    assert ball_run.log["q"].shape == (len(t), 14)
    assert ball_run.log["pressure"].shape == (len(t), 6)
    assert len(ball_run.log["tasks"][0]) > 5


def test_same_seed_gives_the_same_grasp(ball_run) -> None:
    again = run_grasp(GraspConfig(obj="ball", mode="primitive", seed=3, reach_timeout=8.0))
    np.testing.assert_array_equal(again.log["q"], ball_run.log["q"])
    np.testing.assert_array_equal(again.log["object_position"], ball_run.log["object_position"])


def test_gpis_mode_adds_touches_incrementally() -> None:
    r = run_grasp(
        GraspConfig(obj="can", mode="gpis", seed=0, reach_timeout=8.0, lift_time=0.5, hold_time=0.2)
    )
    size = r.log["gpis_size"]
    s = r.summary
    # stereo points plus the perception's free-space, table and completion observations
    assert size[0] == s["stereo_points"] + sum(
        s.get(k, 0) for k in ("free_space_points", "table_points", "interior_points")
    )
    assert np.all(np.diff(size) >= 0)  # observations only ever come in
    assert size[-1] > size[0]  # touches were fused
    # ... during the reach and the squeeze, while the object stands where the camera saw it, and
    # not once it moves with the hand
    phase = np.asarray(r.log["phase"])
    grew = np.flatnonzero(np.diff(size) > 0) + 1
    assert set(phase[grew]) <= {"reach", "squeeze"}
    assert size[phase == "lift"].min() == size[-1]
    assert 0 < size[-1] - size[0] <= s["touches_used"]  # the gate may drop some of the touches used


@pytest.mark.parametrize("name", ["ball", "can", "box"])
def test_primitive_fit_recovers_the_object(name: str) -> None:
    spec = OBJECTS[name]
    pl = Placement(0.52, -0.04, 0.3)
    rng = np.random.default_rng(5)
    pts, nrm = sample_surface(spec, pl, 600, rng)
    eye = np.array([1.25, -0.45, 1.30])  # the default camera: keep the faces it sees
    pts = pts[np.einsum("ij,ij->i", nrm, eye - pts) > 0]
    fit, fpl = fit_primitive(name, pts + rng.normal(scale=0.002, size=pts.shape))
    # 2 mm noise on half the surface: centre and dimensions to a few millimetres.
    np.testing.assert_allclose([fpl.x, fpl.y], [pl.x, pl.y], atol=6e-3)
    np.testing.assert_allclose(fit.dims, spec.dims, atol=6e-3)


def test_lift_trigger_needs_thumb_and_a_finger_or_the_palm_at_the_surface() -> None:
    cfg = GraspConfig(pressure_threshold=0.04, trigger_palm_near=0.1)
    p = np.zeros(6)
    p[2] = 0.1  # thumb tip alone
    assert not _grasp_ready(p, cfg, palm_f=0.5)
    # ... unless the palm centre is at the estimated surface (the hand is around the object)
    assert _grasp_ready(p, cfg, palm_f=0.05)
    assert not _grasp_ready(p, cfg, palm_f=0.15)
    assert not _grasp_ready(0.1 * p, cfg, palm_f=0.0)  # the total is too low
    assert _grasp_ready(p, replace(cfg, trigger_share=0.0), palm_f=0.5)  # the total alone (paper)
    p[0] = 0.02  # and finger 1's tip
    assert _grasp_ready(p, cfg, palm_f=0.5)
    with pytest.raises(ValueError, match="mode"):
        run_grasp(GraspConfig(mode="magic"))


@pytest.mark.parametrize(
    "field, value, match",
    [
        ("pressure_threshold", float("nan"), "pressure_threshold is NaN"),
        ("trigger_palm_near", float("nan"), "trigger_palm_near is NaN"),
        ("stereo_free_distances", (0.02, float("nan")), "stereo_free_distances is NaN"),
        ("pressure_threshold", 0.0, "pressure_threshold must be positive"),
        ("control_dt", -0.01, "control_dt must be positive"),
        ("squeeze_follow", -0.1, "squeeze_follow must be >= 0"),
    ],
)
def test_a_bad_grasp_config_names_its_field(field: str, value, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        GraspConfig(**{field: value})
    with pytest.raises(ValueError, match="placement must be finite"):
        GraspConfig(placement=Placement(0.5, float("nan")))


_SHORT_GPIS_RUN = """
import hashlib, numpy as np
from gpis_grasp.grasp import GraspConfig, run_grasp
r = run_grasp(GraspConfig(obj="can", mode="gpis", seed=0, reach_timeout=4.0, lift_time=0.2,
                          hold_time=0.1, metric_every=1.0))
print(hashlib.sha256(np.ascontiguousarray(r.log["q"]).tobytes()).hexdigest())
"""


def test_gpis_grasp_is_the_same_in_another_process() -> None:
    # Another process has other heap addresses and hash seeds: a sum whose order depends on either
    # (or on the thread count) makes the chaotic closed loop diverge within a few steps.
    import os
    import subprocess
    import sys

    def run(hash_seed: str) -> str:
        env = {**os.environ, "PYTHONHASHSEED": hash_seed}
        out = subprocess.run(
            [sys.executable, "-c", _SHORT_GPIS_RUN], env=env, capture_output=True, text=True
        )
        assert out.returncode == 0, out.stderr
        return out.stdout.strip()

    assert run("1") == run("9")


def test_gpis_modes_approach_from_above() -> None:
    # The estimate of one view faces the camera: both GPIS modes tilt the hand axis upwards;
    # the analytic shapes use the paper's alignment with the normal.
    for mode in ("gpis", "gpis+primitive"):
        assert physics_gains(mode)["hand_axis_up"] == 3.0
    for mode in ("primitive", "true-shape"):
        assert "hand_axis_up" not in physics_gains(mode)
    assert physics_gains("gpis")["object_margin"] == 0.15
    assert "object_margin" not in physics_gains("gpis+primitive")


def test_blocked_fingers_follow_the_object_at_most_squeeze_follow() -> None:
    # Experiment B's gpis box 14 (seed 2011): with the squeeze's whole offset left, finger 1 and
    # the thumb, blocked on the box at their torque limits, pushed it through the grasp during the
    # lift (their proximal joints closed 0.17 rad, the box turned 37 degrees in the hand).
    idx = [load_default_robot().joint_index(j) for j in _HAND_FLEXION]
    base = GraspConfig(
        obj="box", placement=Placement(0.5, 0.0, 1.2), seed=1767119888, hold_time=0.5
    )
    runs = {f: run_grasp(replace(base, squeeze_follow=f)) for f in (0.08, math.inf)}
    closed = {}
    for f, r in runs.items():
        assert r.summary["grasp_triggered"]
        phase = np.asarray(r.log["phase"])
        q, q_cmd = r.log["q"][:, idx], r.log["q_cmd"][:, idx]
        start = np.flatnonzero(phase == "lift")[0]
        q0 = q[start - 1]  # where the fingers stood when the squeeze ended
        if math.isfinite(f):  # the lift's targets: at most f beyond that
            assert np.all(q_cmd[start:] <= q0 + f + 1e-12)
        else:  # the squeeze's targets throughout
            np.testing.assert_array_equal(
                q_cmd[start:], np.broadcast_to(q_cmd[start - 1], q_cmd[start:].shape)
            )
        closed[f] = float((q[start:] - q0).max())  # the farthest a flexion joint closed
    assert closed[0.08] <= 0.08 + 0.01
    assert closed[math.inf] > 0.12
    assert runs[0.08].summary["drift"] < 0.5 * runs[math.inf].summary["drift"]
