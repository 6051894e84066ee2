"""The grasp's configuration: the parts, the presets, with_parts, describe; and what the gpis
preset's tilt of the approach does."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from gpis_grasp.controller import GAIN_NAMES, PARAMETER_NAMES, ReachGraspController, rollout
from gpis_grasp.grasp import (
    CONSTANT_PRIOR_GAINS,
    MODE_PRESETS,
    MODES,
    GraspConfig,
    LiftConfig,
    ReachConfig,
)
from gpis_grasp.objects import Box
from gpis_grasp.perception import (
    CONSTANT_PRIOR,
    ESTIMATES,
    TRUSTED_PERCEPTION,
    FusionConfig,
    PerceptionConfig,
    estimate_shape,
)
from gpis_grasp.robot import PALM_CENTRE, load_default_robot, start_posture
from gpis_grasp.scene import Placement
from gpis_grasp.sim import PhysicsConfig, build_scene


@pytest.fixture(scope="module")
def robot():
    return load_default_robot()


# ---- presets ----
def test_every_mode_has_a_preset_the_controller_takes(robot) -> None:
    assert MODES == ("gpis", "primitive", "gpis+primitive", "true-shape")
    assert tuple(MODE_PRESETS) == MODES
    box = Box((0.06, 0.06, 0.11)).potential(Placement(0.5, 0.0))
    for mode, preset in MODE_PRESETS.items():
        assert preset.estimate in (*ESTIMATES, None), mode
        assert preset.kernel_variance > 0 and preset.description
        assert set(preset.controller_gains) <= set(GAIN_NAMES) | set(PARAMETER_NAMES), mode
        # the gains are ones the controller accepts (names, ranges)
        ReachGraspController(robot, box, **GraspConfig(mode=mode).gains())
    assert MODE_PRESETS["true-shape"].estimate is None


def test_gains_are_the_preset_overridden_key_by_key() -> None:
    preset = dict(MODE_PRESETS["gpis"].controller_gains)
    cfg = GraspConfig(mode="gpis", controller_gains={"hand_axis_up": 1.0, "palm_step": 0.5})
    gains = cfg.gains()
    assert gains["hand_axis_up"] == 1.0 and gains["palm_step"] == 0.5
    assert {k: v for k, v in gains.items() if k not in ("hand_axis_up", "palm_step")} == {
        k: v for k, v in preset.items() if k != "hand_axis_up"
    }
    assert MODE_PRESETS["gpis"].controller_gains == preset  # the preset is not changed
    assert GraspConfig(mode="primitive").gains() == MODE_PRESETS["primitive"].controller_gains


def test_kernel_variance_is_the_presets_unless_perception_sets_it() -> None:
    assert GraspConfig(mode="gpis+primitive").kernel_variance() == 1e-3
    assert GraspConfig(mode="gpis").kernel_variance() == 0.03
    assert GraspConfig(mode="primitive").kernel_variance() == 1.0
    cfg = GraspConfig(mode="gpis+primitive", perception=PerceptionConfig(kernel_variance=0.2))
    assert cfg.kernel_variance() == 0.2


def test_length_scale_is_the_presets_unless_perception_sets_it() -> None:
    assert GraspConfig(mode="gpis").length_scale() == 0.03
    assert GraspConfig(mode="gpis+primitive").length_scale() == 0.05
    cfg = GraspConfig(mode="gpis", perception=PerceptionConfig(length_scale=0.07))
    assert cfg.length_scale() == 0.07
    with pytest.raises(ValueError, match="PerceptionConfig.length_scale must be positive"):
        PerceptionConfig(length_scale=0.0)


def test_the_hand_axis_tilt_brings_the_approach_on_one_view_closer_to_straight_down(robot) -> None:
    # The gradient of a GPIS of one view about the constant prior faces the camera: with the
    # paper's hand-axis alignment (hand_axis_up 0) the palm turns towards the camera as it nears
    # the can; a tilt (m = n + 3 e_z, normalised) keeps it nearer vertical. Kinematic rollouts
    # from the grasp's start posture on the middle row of placements, with the gains that grasp
    # on that estimate. One seed of the chaotic loop: per placement either can come out more
    # upright; the mean over the row favours the tilt (for every one of 16 seeds checked, here by
    # about 11 degrees).
    gains = dict(CONSTANT_PRIOR_GAINS)
    angles = {True: [], False: []}
    for x in (0.42, 0.50, 0.58):
        scene = build_scene("can", Placement(x, 0.0), settle_steps=10)
        rng = np.random.default_rng(1058390)
        eye = scene.camera.world_T_camera[:3, 3]
        stereo = scene.camera.observe(scene.sim, rng, body=scene.body).thinned(250, rng)
        paper = PerceptionConfig(**CONSTANT_PRIOR["perception"])
        gp, _ = estimate_shape(stereo, eye, paper, "gpis")
        for tilt in (True, False):
            log = rollout(
                robot,
                gp,
                q0=start_posture(robot),
                steps=600,
                **{**gains, "hand_axis_up": gains["hand_axis_up"] if tilt else 0.0},
            )
            axis = robot.axis_directions(log["q"][1:], PALM_CENTRE)
            from_down = np.degrees(np.arccos(np.clip(-axis[:, 2], -1.0, 1.0)))
            near = log["palm_f"] < 0.5  # the approach from half-way to the estimated surface on
            assert near.sum() > 100
            angles[tilt].append(float(from_down[near].mean()))
    assert np.mean(angles[True]) < np.mean(angles[False]) - 5.0, angles


# ---- the configuration ----
@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(mode="magic"), "GraspConfig.mode is 'magic'"),
        (dict(obj=3), "GraspConfig.obj must be an object name or a SceneObject"),
        (dict(placement=Placement(0.5, float("nan"))), "placement must be finite"),
        (dict(placement=Placement(0.5, 0.0, math.inf)), "placement must be finite"),
        (dict(perception=FusionConfig()), "GraspConfig.perception must be a PerceptionConfig"),
        (dict(lift={"hold_time": 1.0}), "GraspConfig.lift must be a LiftConfig, got dict"),
        (dict(controller_gains=[("tip_press", 0.1)]), "controller_gains must be a dict"),
        (
            dict(reach=ReachConfig(control_dt=0.0105)),
            r"reach.control_dt \(0.0105\) must be a whole multiple of physics.time_step",
        ),
        (
            dict(physics=PhysicsConfig(time_step=0.004)),
            "must be a whole multiple of physics.time_step",
        ),
    ],
)
def test_a_bad_grasp_config_names_its_field(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        GraspConfig(**kwargs)


def test_with_parts_replaces_fields_of_parts() -> None:
    cfg = GraspConfig(obj="box", seed=4)
    new = cfg.with_parts(lift={"hold_time": 1.0, "lift_time": 0.5}, tracking={"every": math.inf})
    assert new.lift == LiftConfig(hold_time=1.0, lift_time=0.5)
    assert not new.tracking.enabled
    assert (new.obj, new.seed, new.perception) == ("box", 4, cfg.perception)
    assert cfg.lift == LiftConfig() and cfg.tracking.enabled  # a copy: the original stays
    trusted = cfg.with_parts(**TRUSTED_PERCEPTION)
    assert trusted.perception.free_space and trusted.perception.interior
    assert trusted.fusion.gate == TRUSTED_PERCEPTION["fusion"]["gate"]
    # the parts check their new values
    with pytest.raises(ValueError, match="LiftConfig.hold_time must be finite and >= 0"):
        cfg.with_parts(lift={"hold_time": -1.0})


def test_with_parts_rejects_unknown_parts_and_fields() -> None:
    cfg = GraspConfig()
    with pytest.raises(ValueError, match=r"unknown configuration parts \['lifting'\]"):
        cfg.with_parts(lifting={"hold_time": 1.0})
    with pytest.raises(ValueError, match=r"LiftConfig has no fields \['hold'\]"):
        cfg.with_parts(lift={"hold": 1.0})
    with pytest.raises(ValueError, match=r"PhysicsConfig has no fields \['dt'\]"):
        cfg.with_parts(physics={"dt": 1e-3})


def test_describe_is_json_with_every_part() -> None:
    cfg = GraspConfig(
        obj="ball", placement=Placement(0.45, -0.05, 0.3), mode="primitive", seed=9
    ).with_parts(lift={"hold_time": 0.5})
    d = cfg.describe()
    again = json.loads(json.dumps(d, allow_nan=False))  # strict JSON: no NaN or inf by default
    assert again["obj"] == "ball" and again["mode"] == "primitive" and again["seed"] == 9
    assert again["placement"] == {"x": 0.45, "y": -0.05, "yaw": 0.3}
    assert again["lift"]["hold_time"] == 0.5
    parts = ("perception", "fusion", "tracking", "reach", "trigger", "lift", "physics", "record")
    for part in parts:
        # every field of every part, by name
        assert set(again[part]) == set(getattr(cfg, part).__dataclass_fields__), part
    assert again["perception"]["free_distances"] == list(cfg.perception.free_distances)
    # an object given as an object is described by its name
    # an object given as one is described with its dimensions (a custom box is not the default)
    box = {"kind": "box", "dims": [0.05, 0.05, 0.1], "mass": 0.15}
    assert GraspConfig(obj=Box((0.05, 0.05, 0.1))).describe()["obj"] == box
    # infinite settings (off) are JSON's Infinity
    off = GraspConfig().with_parts(tracking={"every": math.inf}).describe()
    assert json.loads(json.dumps(off))["tracking"]["every"] == math.inf
