"""The grasp's phases: their configurations, the trigger, the outcome's test, and the squeeze's
bound on how far a blocked finger follows the object."""

from __future__ import annotations

import math

import numpy as np
import pytest
from gpis_grasp.grasp import (
    CONSTANT_PRIOR_GAINS,
    FAILURES,
    GraspConfig,
    LiftConfig,
    ReachConfig,
    RegraspConfig,
    TriggerConfig,
    run_grasp,
)
from gpis_grasp.grasp.phases import LiftOutcome, failure_reason
from gpis_grasp.perception import CONSTANT_PRIOR
from gpis_grasp.robot import HAND_FLEXION_JOINTS, PAD_ORDER, load_default_robot
from gpis_grasp.scene import TABLE_TOP_Z, Placement

NAN = float("nan")


# ---- configurations ----
@pytest.mark.parametrize(
    "part, field, value, match",
    [
        (ReachConfig, "timeout", 0.0, "ReachConfig.timeout must be positive"),
        (ReachConfig, "control_dt", -0.01, "ReachConfig.control_dt must be positive"),
        (ReachConfig, "control_dt", NAN, "ReachConfig.control_dt must be positive and finite"),
        (ReachConfig, "close_rate", -1.0, "ReachConfig.close_rate must be finite and >= 0"),
        (ReachConfig, "close_max", math.inf, "ReachConfig.close_max must be finite"),
        (ReachConfig, "stall_time", -1.0, "ReachConfig.stall_time must be finite and >= 0"),
        (ReachConfig, "stall_drop", NAN, "ReachConfig.stall_drop must be finite"),
        (TriggerConfig, "pressure_threshold", 0.0, "pressure_threshold must be positive"),
        (TriggerConfig, "pressure_threshold", NAN, "pressure_threshold must be positive"),
        (TriggerConfig, "share", -0.1, "TriggerConfig.share must be finite and >= 0"),
        (TriggerConfig, "palm_near", NAN, "TriggerConfig.palm_near is NaN"),
        (LiftConfig, "squeeze", -0.1, "LiftConfig.squeeze must be finite and >= 0"),
        (LiftConfig, "lift_time", NAN, "LiftConfig.lift_time must be finite"),
        (LiftConfig, "hold_time", -1.0, "LiftConfig.hold_time must be finite and >= 0"),
        (LiftConfig, "max_drift", math.inf, "LiftConfig.max_drift must be finite"),
        (LiftConfig, "squeeze_follow", -0.1, "LiftConfig.squeeze_follow must be >= 0"),
        (LiftConfig, "squeeze_follow", NAN, "LiftConfig.squeeze_follow must be >= 0"),
        (RegraspConfig, "attempts", 0, "RegraspConfig.attempts must be an int >= 1"),
        (RegraspConfig, "attempts", 1.5, "RegraspConfig.attempts must be an int >= 1"),
        (RegraspConfig, "attempts", True, "RegraspConfig.attempts must be an int >= 1"),
        (RegraspConfig, "held_clearance", 0.0, "RegraspConfig.held_clearance must be positive"),
        (RegraspConfig, "return_time", NAN, "RegraspConfig.return_time must be positive"),
        (RegraspConfig, "rise", -0.1, "RegraspConfig.rise must be finite and >= 0"),
        (RegraspConfig, "settle_time", math.inf, "RegraspConfig.settle_time must be finite"),
    ],
)
def test_a_bad_phase_setting_names_its_field(part, field: str, value, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        part(**{field: value})


def test_infinite_settings_that_mean_off_are_accepted() -> None:
    assert math.isinf(LiftConfig(squeeze_follow=math.inf).squeeze_follow)
    assert TriggerConfig(palm_near=-math.inf).palm_near == -math.inf


def test_the_palm_stalls_when_f_at_it_stays_above_stall_f_without_falling_stall_drop() -> None:
    cfg = ReachConfig(stall_time=0.05, stall_drop=0.01, stall_f=0.1, control_dt=0.01)
    assert not cfg.stalled([0.5] * 5)  # not yet stall_time of steps to compare
    assert cfg.stalled([0.5] * 6)
    assert cfg.stalled([0.5, 0.5, 0.5, 0.5, 0.5, 0.491])  # fell 0.009 in 0.05 s
    assert not cfg.stalled([0.5, 0.5, 0.5, 0.5, 0.5, 0.489])
    assert not cfg.stalled([0.09] * 10)  # at the surface: it waits for contact, not the palm
    assert not ReachConfig(stall_time=0.0).stalled([0.5] * 1000)


# ---- the trigger ----
def _pads(**totals: float) -> np.ndarray:
    p = np.zeros(6)
    for pad, v in totals.items():
        p[PAD_ORDER.index(pad)] = v
    return p


def test_the_object_is_held_when_its_lowest_seen_points_clear_the_table() -> None:
    cfg = RegraspConfig()
    rng = np.random.default_rng(0)
    # a view of an object standing on the table: heights from the table top to 10 cm above
    on_table = np.c_[rng.uniform(-0.03, 0.03, (200, 2)), TABLE_TOP_Z + rng.uniform(0, 0.1, 200)]
    assert cfg.clearance(on_table) == pytest.approx(np.percentile(on_table[:, 2], 5) - TABLE_TOP_Z)
    assert cfg.clearance(on_table) < 0.01 and not cfg.holds(on_table)
    # the same object lifted 12 cm with the hand; a few points on a part still below (5% of
    # the view) do not make it a drop
    lifted = on_table + [0.0, 0.0, 0.12]
    assert cfg.holds(lifted)
    lifted[:5, 2] = TABLE_TOP_Z
    assert cfg.holds(lifted)
    assert not RegraspConfig(held_clearance=0.2).holds(lifted)
    # nothing of it in view (in the hand behind the fingers): held, not tried again
    assert cfg.clearance(np.zeros((0, 3))) == math.inf and cfg.holds(np.zeros((0, 3)))


def test_trigger_needs_thumb_and_a_finger_or_the_palm_at_the_surface() -> None:
    trigger = TriggerConfig(pressure_threshold=0.04, share=0.25, palm_near=0.1)
    thumb = _pads(thumb_3_pad=0.1)
    assert not trigger.ready(thumb, palm_f=0.5)  # the thumb tip alone
    # ... unless the palm centre is at the estimated surface (the hand is around the object)
    assert trigger.ready(thumb, palm_f=0.05)
    assert not trigger.ready(thumb, palm_f=0.15)
    assert not trigger.ready(0.1 * thumb, palm_f=0.0)  # the total is too low
    assert TriggerConfig(share=0.0).ready(thumb, palm_f=0.5)  # the total alone (the paper)
    assert trigger.ready(thumb + _pads(finger_13_pad=0.02), palm_f=0.5)  # and finger 1's tip
    # each finger's proximal pad counts for it; a share below 0.25 x 0.04 does not
    assert trigger.ready(thumb + _pads(finger_22_pad=0.01), palm_f=0.5)
    assert not trigger.ready(thumb + _pads(finger_22_pad=0.009), palm_f=0.5)
    assert trigger.ready(_pads(thumb_2_pad=0.05, finger_12_pad=0.05), palm_f=0.5)
    # two fingers without the thumb are not a grasp
    assert not trigger.ready(_pads(finger_13_pad=0.05, finger_23_pad=0.05), palm_f=0.5)
    assert not TriggerConfig(palm_near=-math.inf).ready(thumb, palm_f=-1.0)


# ---- the outcome ----
OK = dict(drift=0.01, lift_drift=0.005, hold_drift=0.005, height=0.14)


@pytest.mark.parametrize(
    "triggered, outcome, reason",
    [
        (True, OK, None),
        (False, OK, "timeout before the grasp formed"),
        (True, {**OK, "height": 0.02, "lift_drift": 0.08}, "dropped in the lift"),
        (True, {**OK, "height": 0.05, "hold_drift": 0.06}, "dropped in the hold"),
        (True, {**OK, "height": 0.08}, "lifted too little"),
        (True, {**OK, "drift": 0.03, "lift_drift": 0.025}, "shifted in the lift"),
        (True, {**OK, "drift": 0.03, "hold_drift": 0.025}, "drifted in the hold"),
        # the criteria's edges are successes: at most max_drift, at least min_height
        (True, {**OK, "drift": 0.02, "height": 0.10}, None),
        # a pose that became non-finite fails
        (True, {**OK, "height": NAN}, "lifted too little"),
        (True, {**OK, "drift": NAN}, "drifted in the hold"),
        (True, {k: NAN for k in OK}, "dropped in the lift"),
    ],
)
def test_failure_reason(triggered: bool, outcome: dict, reason: str | None) -> None:
    assert failure_reason(triggered, LiftOutcome(**outcome), LiftConfig()) == reason


def test_every_failure_has_its_outcome() -> None:
    # failure_reason gives each of FAILURES but the stereo and the lost cases (the episode's:
    # test_episode, test_exploration)
    cases = [
        (False, OK),
        (True, {**OK, "height": 0.02, "lift_drift": 0.08}),
        (True, {**OK, "height": 0.05, "hold_drift": 0.06}),
        (True, {**OK, "height": 0.08}),
        (True, {**OK, "drift": 0.03, "lift_drift": 0.025}),
        (True, {**OK, "drift": 0.03, "hold_drift": 0.025}),
    ]
    reasons = {failure_reason(t, LiftOutcome(**o), LiftConfig()) for t, o in cases}
    assert reasons | {"no stereo points", "lost in the exploration"} == set(FAILURES)
    assert len(FAILURES) == len(set(FAILURES))
    assert failure_reason(True, LiftOutcome.missing(), LiftConfig()) == "dropped in the lift"


def test_lift_outcome_from_poses() -> None:
    def at(x: float, y: float, z: float) -> np.ndarray:
        T = np.eye(4)
        T[:3, 3] = [x, y, z]
        return T

    # the object in the palm frame: 3 mm along x in the lift, then 4 mm along y in the hold
    out = LiftOutcome.from_poses((at(0, 0, 0.1), at(0.003, 0, 0.1), at(0.003, 0.004, 0.1)), 0.12)
    assert out.lift_drift == pytest.approx(0.003, abs=1e-15)
    assert out.hold_drift == pytest.approx(0.004, abs=1e-15)
    assert out.drift == pytest.approx(0.005, abs=1e-15)
    assert out.height == 0.12


# ---- the squeeze ----
def test_blocked_fingers_follow_the_object_at_most_squeeze_follow() -> None:
    # A box turned by 1.2 rad grasped on the GPIS about the constant prior, the thumb free to
    # rise (thumb_height 0): fingers end the squeeze blocked on the box. How far a blocked
    # finger then closes in the lift is the chaotic loop's (docs/grasp_loop.md); what the bound
    # does is not: the two runs are the same until the squeeze ends, then the lift's targets
    # stand at most squeeze_follow beyond the joints, below the squeeze's targets for a blocked
    # finger, and the joints never close further than the bound and the motors' lag.
    idx = [load_default_robot().joint_index(j) for j in HAND_FLEXION_JOINTS]
    base = GraspConfig(
        obj="box",
        placement=Placement(0.5, 0.0, 1.2),
        seed=1767119888,
        lift=LiftConfig(hold_time=0.5),
        controller_gains={**CONSTANT_PRIOR_GAINS, "thumb_height": 0.0},
    ).with_parts(**CONSTANT_PRIOR)
    runs = {f: run_grasp(base.with_parts(lift={"squeeze_follow": f})) for f in (0.08, math.inf)}
    starts = []
    for f, r in runs.items():
        assert r.summary["grasp_triggered"]
        phase = np.asarray(r.log["phase"])
        q, q_cmd = r.log["q"][:, idx], r.log["q_cmd"][:, idx]
        start = np.flatnonzero(phase == "lift")[0]
        starts.append(start)
        q0 = q[start - 1]  # where the fingers stood when the squeeze ended
        if math.isfinite(f):  # the lift's targets: at most f beyond that ...
            assert np.all(q_cmd[start:] <= q0 + f + 1e-12)
            # ... which holds a blocked finger back from the squeeze's targets
            assert np.max(q_cmd[start - 1] - q_cmd[start]) > 0.05
            # the motors' lag behind their targets: < 0.01 rad
            assert float((q[start:] - q0).max()) <= f + 0.01
        else:  # the squeeze's targets throughout
            np.testing.assert_array_equal(
                q_cmd[start:], np.broadcast_to(q_cmd[start - 1], q_cmd[start:].shape)
            )
    assert starts[0] == starts[1]
    a, b = (r.log["q"][: starts[0]] for r in runs.values())
    np.testing.assert_array_equal(a, b)
