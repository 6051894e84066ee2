"""Exploration before the grasp and the ``gpis-grasp explore`` command: touches chosen by the
estimate make it better, the uncertainty knows what the camera saw, bad input is refused, an
interrupted run resumes to the same rows."""

from __future__ import annotations

import csv
import json
from dataclasses import replace

import gpis_grasp as gg
import numpy as np
import pytest
from gpis_grasp.cli import main
from gpis_grasp.grasp import ExploreConfig, GraspConfig, run_exploration, run_grasp
from gpis_grasp.grasp.episode import Episode
from gpis_grasp.grasp.exploration import curvature, uncertainty_model
from gpis_grasp.levelset import project_to_surface
from gpis_grasp.objects import yaw_rotation


@pytest.fixture(scope="module")
def explored():
    return run_exploration(GraspConfig(obj="can", seed=2, explore=ExploreConfig(touches=2)))


def test_two_chosen_touches_make_the_can_estimate_better(explored) -> None:
    s = explored.summary
    records = s["exploration"]
    assert [r["cycle"] for r in records] == [1, 2]
    touched = [r for r in records if r["status"] == "touched"]
    assert touched and all(r["fused"] for r in touched)
    assert all(r["error"] < 0.03 and r["object_displacement"] < 0.01 for r in touched)
    # the estimate refitted to the view and the touches is closer to the true can
    assert s["similarity_final"] > s["similarity_perceived"] + 0.05
    assert len(explored.observations["touches"]) >= len(touched)
    assert "explore" in explored.log["phase"]
    # the camera saw the can stand still until the pads read (noise of its looks: millimetres)
    assert all(r["moved_before_reading"] < 0.003 for r in touched)


def test_a_reading_after_the_finger_moved_the_object_unfelt_is_not_fused(monkeypatch) -> None:
    """Between the pre-touch pose and the contact the can is moved 12 mm away from the finger (as
    a push beside the pad moves it before the pad reads): the camera's two looks see it, the
    reading is dropped and the cycle is reported pushed."""
    import gpis_grasp.touch as touch_module

    real_touch = touch_module.TouchMotion.touch
    shift = []

    def touch(self, sim, target, normal, top, body, on_step=None, *rest):
        def step(phase, q_cmd, state):
            on_step(phase, q_cmd, state)  # the exploration's look comes first
            if phase == "approach" and not shift:
                away = -np.array([normal[0], normal[1], 0.0])
                shift.append(0.012 * away / np.linalg.norm(away))
                T = sim.body_pose(body).copy()
                T[:3, 3] += shift[0]
                sim.world.set_body_pose(body, T)

        return real_touch(self, sim, target, normal, top, body, step, *rest)

    monkeypatch.setattr(touch_module.TouchMotion, "touch", touch)
    r = run_exploration(GraspConfig(obj="can", seed=2, explore=ExploreConfig(touches=1)))
    (row,) = r.summary["exploration"]
    assert row["status"] == "pushed" and not row["fused"], row
    assert abs(row["moved_before_reading"] - 0.012) < 0.004
    assert "before the pad read" in row["reason"]
    assert len(r.observations["touches"]) == 0
    # the look after the touch follows the can to where it was moved
    (moved,) = [e for e in r.events if e["event"] == "object moved"]
    np.testing.assert_allclose(moved["offset"][:2], shift[0][:2], atol=0.004)


def test_an_object_knocked_off_the_table_ends_the_exploration_and_the_grasp(monkeypatch) -> None:
    """The camera finds the object nowhere after a touch: no more touches of empty space and no
    reach for it; the grasp fails as lost."""
    import gpis_grasp.grasp.episode as episode_module

    real_explore = episode_module.explore

    def knocked_off(ep, stereo):
        T = ep.scene.object_pose().copy()
        T[1, 3] += 2.0  # beside the table, out of the camera's view
        ep.sim.world.set_body_pose(ep.scene.body, T)
        return real_explore(ep, stereo)

    monkeypatch.setattr(episode_module, "explore", knocked_off)
    r = run_grasp(GraspConfig(obj="can", seed=2, explore=ExploreConfig(touches=4)))
    s = r.summary
    assert len(s["exploration"]) == 1 and s["exploration"][0]["status"] != "touched"
    assert s["failure"] == "lost in the exploration" and not s["success"]
    assert not s["grasp_triggered"] and "reach" not in r.log["phase"]
    assert any(e["event"].startswith("exploration stopped") for e in r.events)


def test_the_uncertainty_knows_what_the_camera_saw() -> None:
    ep = Episode(GraspConfig(obj="can", seed=2))
    stereo = ep.perceive()
    estimate, _ = ep.estimate(stereo)
    model = uncertainty_model(estimate, stereo, ep.cfg.perception.normal_scale)
    eye = ep.scene.camera.world_T_camera[:3, 3]
    centre = stereo.points.mean(axis=0)
    towards = (eye - centre) / np.linalg.norm(eye - centre)
    towards[2] = 0.0
    seen = centre + 0.035 * towards / np.linalg.norm(towards)  # the side the camera looks at
    unseen = centre - 0.035 * towards / np.linalg.norm(towards)
    v = np.asarray(model.predict(np.stack([seen, unseen]), gradient=False, variance=True).variance)
    assert v[0] < 0.5 * v[1]
    # the estimate itself is left as it was (the stereo points stay in its prior only)
    assert estimate.num_observations == 0


def test_explore_config_refuses_bad_input() -> None:
    with pytest.raises(ValueError, match="touches must be an int >= 0"):
        ExploreConfig(touches=-1)
    with pytest.raises(ValueError, match="unknown|expected one of"):
        ExploreConfig(strategy="closest")
    with pytest.raises(ValueError, match="search_sd"):
        ExploreConfig(search_sd=float("nan"))
    with pytest.raises(ValueError, match="max_overshoot"):
        ExploreConfig(max_overshoot=0.01)  # below the touch's own overshoot
    with pytest.raises(ValueError, match="push_tolerance"):
        ExploreConfig(push_tolerance=float("nan"))
    with pytest.raises(ValueError, match="push_tolerance"):
        ExploreConfig(push_tolerance=0.0)


def _rows(path) -> list[list[str]]:
    with open(path) as fh:
        return list(csv.reader(fh))


def test_explore_command_writes_its_table_and_resumes_to_the_same_rows(tmp_path) -> None:
    out = tmp_path / "explore"
    args = ["explore", "--objects", "can", "--strategies", "random", "--touches", "1"]
    args += ["--seeds", "1", "--workers", "0", "--no-replay", "--out", str(out)]
    assert main(args) == 0
    rows = _rows(out / "exploration.csv")
    assert rows[0] == ["strategy", "object", "seed", "touches", "similarity", "iou"]
    assert [r[:4] for r in rows[1:]] == [["random", "can", "0", "0"], ["random", "can", "0", "1"]]
    table = json.loads((out / "table.json").read_text())
    assert table["random"]["can"]["runs"] == 1
    assert (out / "exploration.png").stat().st_size > 0
    # resumed: nothing runs again, the same rows
    before = (out / "results.jsonl").read_text()
    assert main([*args, "--resume"]) == 0
    assert (out / "results.jsonl").read_text() == before
    assert _rows(out / "exploration.csv") == rows


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--touches", "-1"], "--touches must be >= 0"),
        (["--strategies", "active,closest"], "unknown closest"),
        (["--objects", "cup"], "unknown cup"),
        (["--seeds", "0"], "--seeds must be >= 1"),
    ],
)
def test_explore_command_refuses_bad_arguments(tmp_path, extra, message) -> None:
    with pytest.raises(SystemExit, match=message):
        main(["explore", "--workers", "0", "--out", str(tmp_path), *extra])


def test_the_refit_after_the_squeeze_leaves_out_grasp_touches_at_edges_of_the_explored_estimate():
    # An exploration that touched the box's faces (24 points of its true surface, 1.5 cm or more
    # from its edges; the estimate refitted to them); then two touches of the grasp: one at the
    # middle of a side face, one 2 mm from a vertical edge. The refit after the squeeze fits the
    # first and leaves the second out (the explored estimate curves tightly there); without the
    # radius it fits both.
    cfg = GraspConfig(obj="box", seed=2, explore=ExploreConfig(touches=1))
    assert cfg.explore.grasp_touch_min_radius == 0.03
    ep = Episode(cfg)
    stereo = ep.perceive()
    ep.start(stereo, ep.estimate(stereo)[0])
    box, pl = ep.obj, cfg.placement
    points, normals = box.sample_surface(pl, 400, np.random.default_rng(0))
    R = yaw_rotation(pl.yaw)
    centre = box.centre(pl)
    local = np.abs((points - centre) @ R)  # in the box's frame
    h = 0.5 * np.asarray(box.size)
    on_face = np.isclose(local, h)
    margin = np.where(on_face, np.inf, h - local).min(axis=1)
    explored = points[(margin > 0.015) & (normals[:, 2] > -0.5)][:24]
    face_middle = centre + R @ np.array([h[0], 0.0, 0.0])
    at_edge = centre + R @ np.array([h[0], h[1] - 0.002, 0.0])
    ep.fusion.used = ep.fusion.fused = explored
    ep.refit(stereo)
    ep.mark_explored()
    assert ep.explored is not None and ep.explored[1] == 24
    ep.fusion.used = ep.fusion.fused = np.vstack([explored, face_middle, at_edge])
    np.testing.assert_array_equal(ep.squeezed_touches(), np.vstack([explored, face_middle]))
    every = Episode(replace(cfg, explore=ExploreConfig(touches=1, grasp_touch_min_radius=None)))
    every.potential, every.fusion = ep.potential, ep.fusion
    every.mark_explored()
    assert every.explored is None
    np.testing.assert_array_equal(every.squeezed_touches(), ep.fusion.fused)
    for bad in (0.0, -0.01, float("nan"), True):
        with pytest.raises(ValueError, match="grasp_touch_min_radius"):
            ExploreConfig(grasp_touch_min_radius=bad)


def test_projection_to_the_surface_and_curvature_on_a_sphere() -> None:
    centre = np.array([0.5, 0.0, 0.8])
    ball = gg.SpherePotential(centre, 0.04, 0.1)
    rng = np.random.default_rng(3)
    u = rng.normal(size=(20, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    off = centre + (0.04 + rng.uniform(-0.004, 0.004, (20, 1))) * u
    foot = project_to_surface(ball, off)
    np.testing.assert_allclose(np.linalg.norm(foot - centre, axis=1), 0.04, atol=1e-6)
    np.testing.assert_allclose(foot, centre + 0.04 * u, atol=1e-6)  # along the normal
    np.testing.assert_allclose(curvature(ball, foot), 1 / 0.04, rtol=1e-3)
