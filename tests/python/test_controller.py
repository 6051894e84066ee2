"""The reach-and-grasp controller: the step's contract, the proof that it grasps
(kinematic closed-loop rollouts from the home posture, 6 s at 100 Hz), and the palm lifter."""

from __future__ import annotations

import gpis_grasp
import numpy as np
import pytest
from gpis_grasp import _core
from gpis_grasp.controller import (
    GAIN_NAMES,
    PARAMETER_NAMES,
    PalmLifter,
    ReachGraspController,
    grasp_criteria,
    rollout,
)
from gpis_grasp.experiments.kinematic_grasp import run_case
from gpis_grasp.objects import OBJECTS
from gpis_grasp.robot import PAD_ORDER, PALM_CENTRE, start_posture
from gpis_grasp.scene import DEFAULT_PLACEMENT, Placement, placement_grid
from gpis_grasp.shapes import fitted_gpis


@pytest.fixture(scope="module")
def robot() -> gpis_grasp.Robot:
    return gpis_grasp.load_default_robot()


@pytest.fixture()
def ball() -> gpis_grasp.SpherePotential:
    return OBJECTS["ball"].potential(DEFAULT_PLACEMENT)


# ---- the proof: every analytic case of the 3 x 3 grid, the GPIS on the grid's middle row ----

GRID = placement_grid()
MIDDLE_ROW = [p for p in GRID if abs(p.y) < 1e-12]


@pytest.mark.parametrize("obj", list(OBJECTS))
@pytest.mark.parametrize("placement", GRID, ids=lambda p: f"x{p.x:.2f}_y{p.y:+.2f}")
def test_grasps_the_analytic_shape(robot: gpis_grasp.Robot, obj: str, placement: Placement) -> None:
    crit, _ = run_case(robot, obj, placement, "analytic")
    assert crit["finite"] and crit["in_limits"] and crit["above_table"], crit
    assert np.abs(crit["final_tip_f"]).max() < 0.02, crit
    assert crit["final_opposition"] < 0.3, crit
    assert crit["success"]
    # Analytic f is a scaled distance: tips within 2 mm of the true surface.
    assert np.abs(crit["tip_distance_mm"]).max() < 2.0


@pytest.mark.parametrize("obj", list(OBJECTS))
@pytest.mark.parametrize("placement", MIDDLE_ROW, ids=lambda p: f"x{p.x:.2f}")
def test_grasps_a_gpis_of_100_noisy_points(
    robot: gpis_grasp.Robot, obj: str, placement: Placement
) -> None:
    crit, _ = run_case(robot, obj, placement, "gpis", points=100)
    assert crit["success"], crit
    # The GPIS is flat near its zero set, so |f| < 0.02 allows tips up to ~2 cm off the truth.
    assert np.abs(crit["tip_distance_mm"]).max() < 25.0


def test_palm_slows_down_near_the_object(robot: gpis_grasp.Robot, ball) -> None:
    log = rollout(robot, ball, steps=600)
    speed, f = log["palm_speed"], log["palm_f"]
    far = f > 0.5
    assert far.any()
    # Fast while far, nearly still once the fingers close (the last two seconds).
    assert speed[far].mean() > 5 * speed[-200:].mean()
    assert speed[-200:].max() < 0.02


# ---- the step's contract ----


def test_step_returns_joint_targets_within_clamp_and_limits(robot, ball) -> None:
    ctrl = ReachGraspController(robot, ball)
    q = robot.home_posture()
    q_next = ctrl.step(q)
    assert q_next.shape == (14,)
    assert np.abs(q_next - q).max() <= 0.01 + 1e-12
    assert ctrl.dt == pytest.approx(0.01)
    assert 0.0 < ctrl.palm_f < 1.0
    assert ctrl.tip_f.shape == (3,)
    assert ctrl.opposition >= 0.0
    np.testing.assert_allclose(ctrl.tasks["tip_surface"].y, ctrl.tip_f, rtol=0, atol=0)


def test_tasks_and_log_entry_cover_every_task(robot, ball) -> None:
    ctrl = ReachGraspController(robot, ball)
    ctrl.step(robot.home_posture())
    names = {
        "palm_position",
        "hand_axis",
        "thumb_height",
        "tip_surface",
        "opposition",
        "tip_alignment",
        "proximal_alignment",
        "joint_limits",
        "table_collision",
        "object_collision",
        "finger_collision",
        "posture",
        "tactile",
    }
    assert set(ctrl.tasks) == names
    entry = ctrl.log_entry()
    for n in names:
        t = ctrl.tasks[n]
        assert t.y.shape == t.y_target.shape == t.rho.shape
        np.testing.assert_array_equal(entry[f"{n}/rho"], t.rho)
    # Algorithm 1: palm precision prop. to f(palm), tip precisions prop. to 1 - f(tip).
    np.testing.assert_allclose(ctrl.tasks["palm_position"].rho, 1e3 * ctrl.palm_f, rtol=1e-12)
    np.testing.assert_allclose(ctrl.tasks["tip_surface"].rho, 4e2 * (1 - ctrl.tip_f), rtol=1e-12)


def test_pressure_as_dict_or_array_drives_the_tactile_task(robot) -> None:
    pot = OBJECTS["ball"].potential(DEFAULT_PLACEMENT)
    log = rollout(robot, pot, steps=300)
    q = log["q"][-1]  # fingers on the surface: tactile precision active
    ctrl = ReachGraspController(robot, pot)
    ctrl.step(q)
    assert not ctrl.tasks["tactile"].rho.any()  # no pressure given
    a = ctrl.step(q, pressure={"finger_13_pad": 0.0, "thumb_3_pad": 0.5})
    y = ctrl.tasks["tactile"].y
    np.testing.assert_array_equal(y, [0.0, 0.0, 0.5, 0.0, 0.0, 0.0])
    assert ctrl.tasks["tactile"].rho[:3].min() > 0
    b = ctrl.step(q, pressure=np.array([0.0, 0.0, 0.5, 0.0, 0.0, 0.0]))
    np.testing.assert_allclose(a, b, rtol=0, atol=0)
    c = ctrl.step(q, pressure=np.zeros(6))
    assert not np.allclose(b, c)  # too much pressure on the thumb tip moves it back
    # the array's order is the robot's pad order: the same reading as a dict
    d = ctrl.step(q, pressure=dict(zip(PAD_ORDER, [0.0, 0.2, 0.0, 0.1, 0.0, 0.3])))
    e = ctrl.step(q, pressure=np.array([0.0, 0.2, 0.0, 0.1, 0.0, 0.3]))
    np.testing.assert_array_equal(d, e)


def test_bad_input_raises_value_error(robot, ball) -> None:
    ctrl = ReachGraspController(robot, ball)
    q = robot.home_posture()
    with pytest.raises(ValueError, match="q"):
        ctrl.step(q[:5])
    bad = q.copy()
    bad[2] = np.nan
    with pytest.raises(ValueError, match="q"):
        ctrl.step(bad)
    with pytest.raises(ValueError, match="pressure"):
        ctrl.step(q, pressure=np.zeros(5))
    with pytest.raises(ValueError, match="pads"):
        ctrl.step(q, pressure={"no_pad": 1.0})
    with pytest.raises(ValueError, match="unknown gains"):
        ReachGraspController(robot, ball, palm_gain=3.0)
    with pytest.raises(ValueError, match="palm_position"):
        ReachGraspController(robot, ball, palm_position=-1.0)
    with pytest.raises(ValueError, match="potential"):
        ReachGraspController(robot, "ball")


def test_gain_names_are_the_cores_fields_and_each_is_accepted(robot, ball) -> None:
    def fields(cls: type) -> tuple[str, ...]:
        return tuple(n for n, v in vars(cls).items() if isinstance(v, property))

    assert GAIN_NAMES == fields(_core.ReachGraspGains)
    assert PARAMETER_NAMES == fields(_core.TaskParameters)
    hand = robot.home_posture()[7:]
    special = {"palm_depth": -0.05, "dynamic": True, "W": np.full(14, 0.5), "posture_target": hand}
    for name in GAIN_NAMES + PARAMETER_NAMES:
        core = _core.ReachGraspGains() if name in GAIN_NAMES else _core.TaskParameters()
        default = getattr(core, name)
        value = special.get(name, 0.5 * default if np.ndim(default) == 0 and default else 0.05)
        ReachGraspController(robot, ball, **{name: value}).step(robot.home_posture())


def test_gpis_mutated_in_place_is_seen_by_the_next_step(robot) -> None:
    spec, pl = OBJECTS["can"], DEFAULT_PLACEMENT
    gp = fitted_gpis(spec, pl, count=20, rng=np.random.default_rng(1058390))
    ctrl = ReachGraspController(robot, gp)
    q = robot.home_posture()
    ctrl.step(q)
    before = ctrl.palm_f
    palm = ctrl.tasks["palm_position"].y
    more = fitted_gpis(spec, pl, count=80, rng=np.random.default_rng(5)).observations
    gp.add(more["points"], more["normals"])
    ctrl.step(q)
    assert ctrl.palm_f != before
    np.testing.assert_allclose(
        ctrl.palm_f, gp.predict(palm[None], variance=False).mean[0], atol=1e-12
    )


def test_set_potential_swaps_the_shape(robot, ball) -> None:
    ctrl = ReachGraspController(robot, ball)
    q = robot.home_posture()
    ctrl.step(q)
    far = gpis_grasp.SpherePotential(np.array([0.5, 0.3, 0.745]), 0.045)
    ctrl.set_potential(far)
    ctrl.step(q)
    np.testing.assert_allclose(
        ctrl.palm_f, far.evaluate(ctrl.tasks["palm_position"].y[None]).value[0], atol=1e-12
    )


def test_set_gains_changes_the_named_gains_from_the_next_step(robot, ball) -> None:
    ctrl = ReachGraspController(robot, ball, tip_palm_near=0.01)  # the tips wait for the palm
    q = robot.home_posture()
    q1 = ctrl.step(q)
    assert ctrl.palm_f > 0.01 and not ctrl.tasks["tip_surface"].rho.any()
    before = ctrl.gains
    ctrl.set_gains(tip_palm_near=0.0)
    after = ctrl.gains
    assert after["tip_palm_near"] == 0.0
    for name in GAIN_NAMES:
        if name != "tip_palm_near":
            np.testing.assert_array_equal(after[name], before[name], err_msg=name)
    # the next step is the one a controller built with those gains takes (tip_palm_near 0 is
    # the default)
    np.testing.assert_array_equal(ctrl.step(q1), ReachGraspController(robot, ball).step(q1))
    assert ctrl.tasks["tip_surface"].rho.all()
    with pytest.raises(ValueError, match="tip_surface must be finite and >= 0"):
        ctrl.set_gains(tip_surface=-1.0)
    with pytest.raises(ValueError, match="W must have 14"):
        ctrl.set_gains(W=np.ones(3))
    with pytest.raises(ValueError, match="unknown gains"):
        ctrl.set_gains(tip_push=1.0)
    with pytest.raises(ValueError, match="task geometry, fixed at construction"):
        ctrl.set_gains(posture_target=robot.home_posture()[7:])
    with pytest.raises(ValueError, match="max_step holds complex"):
        ctrl.set_gains(max_step=0.01 + 0j)
    for name in GAIN_NAMES:  # every refusal left the gains as they were
        np.testing.assert_array_equal(ctrl.gains[name], after[name], err_msg=name)


def test_dynamic_form_also_grasps(robot, ball) -> None:
    log = rollout(robot, ball, steps=600, dynamic=True)
    assert grasp_criteria(robot, log)["success"]


def test_rollout_log_and_plot(robot, ball, tmp_path) -> None:
    from gpis_grasp.plots import plot_grasp_rollout

    log = rollout(robot, ball, steps=50)
    assert log["q"].shape == (51, 14)
    assert log["tip_f"].shape == (50, 3)
    assert log["palm_position/rho"].shape == (50, 3)
    path = tmp_path / "rollout.png"
    plot_grasp_rollout(log, "ball", path)
    assert path.stat().st_size > 10_000


def test_tip_press_moves_tip_targets_inside_until_pressure(robot) -> None:
    pot = OBJECTS["ball"].potential(DEFAULT_PLACEMENT)
    q = rollout(robot, pot, steps=300)["q"][-1]  # tips at the surface
    plain = ReachGraspController(robot, pot)
    plain.step(q, pressure=np.zeros(6))
    assert not plain.tasks["tip_surface"].y_target.any()  # default: on the estimated surface
    ctrl = ReachGraspController(robot, pot, tip_press=0.1, tip_press_near=1e9)
    ctrl.step(q, pressure=np.zeros(6))
    np.testing.assert_allclose(ctrl.tasks["tip_surface"].y_target, -0.1, rtol=1e-6)
    ctrl.step(q, pressure={"thumb_3_pad": 0.5})  # the thumb feels its contact: no press there
    y = ctrl.tasks["tip_surface"].y_target
    assert y[2] == 0.0 and y[0] < -0.09 and y[1] < -0.09


def test_palm_depth_and_tip_gate_reach_the_core(robot) -> None:
    pot = OBJECTS["ball"].potential(DEFAULT_PLACEMENT)
    q = robot.home_posture()
    ctrl = ReachGraspController(robot, pot, palm_depth=-0.2, tip_palm_near=2.0)
    ctrl.step(q)
    f_palm = ctrl.palm_f
    np.testing.assert_allclose(ctrl.tasks["palm_position"].rho, 1e3 * (f_palm + 0.2))
    gate = max(1.0 - f_palm / 2.0, 0.0)
    np.testing.assert_allclose(ctrl.tasks["tip_surface"].rho, 4e2 * gate * (1.0 - ctrl.tip_f))
    with pytest.raises(ValueError, match="palm_depth"):
        ReachGraspController(robot, pot, palm_depth=0.1)


def test_thumb_opposition_reaches_the_core(robot) -> None:
    # The opposition value is |z_tip1 + z_tip2 + w z_thumb|^2 with the tips' z axes (their normals).
    pot = OBJECTS["box"].potential(Placement(0.5, 0.0, 0.0))
    q = robot.home_posture()
    tips = robot.frame_poses(q, ["finger_1_tip", "finger_2_tip", "thumb_tip"])[:, :3, 2]
    for w in (1.0, 2.0):
        ctrl = ReachGraspController(robot, pot, thumb_opposition=w)
        ctrl.step(q)
        expected = float(np.sum((tips[0] + tips[1] + w * tips[2]) ** 2))
        assert ctrl.tasks["opposition"].y[0] == pytest.approx(expected, abs=1e-12)
    with pytest.raises(ValueError, match="thumb_opposition"):
        ReachGraspController(robot, pot, thumb_opposition=float("nan"))


def test_hand_axis_up_reaches_the_core(robot) -> None:
    # A ball beside the palm: with the tilt, the hand axis value is <z_palm, m>, m = (n + up e_z)
    # normalised, so it differs from the paper's <z_palm, n>; the precision is the same.
    pot = OBJECTS["ball"].potential(Placement(0.5, 0.25, 0.0))
    q = robot.home_posture()
    plain = ReachGraspController(robot, pot)
    up = ReachGraspController(robot, pot, hand_axis_up=3.0)
    plain.step(q)
    up.step(q)
    y0, y1 = plain.tasks["hand_axis"].y[0], up.tasks["hand_axis"].y[0]
    assert abs(y1 - y0) > 1e-3
    assert -1.0 <= y1 <= 1.0
    np.testing.assert_array_equal(plain.tasks["hand_axis"].rho, up.tasks["hand_axis"].rho)
    with pytest.raises(ValueError, match="hand_axis_up"):
        ReachGraspController(robot, pot, hand_axis_up=-1.0)


# ---- the palm lifter ----
def test_palm_lifter_raises_the_palm_keeping_its_orientation(robot) -> None:
    # From where a grasp closed (a kinematic grasp of the ball), the lift's path: 0.15 m over
    # 150 calls with a smooth start and stop, each call starting from the last one's targets.
    q0 = rollout(robot, OBJECTS["ball"].potential(DEFAULT_PLACEMENT), steps=400)["q"][-1]
    lifter = PalmLifter(robot, q0)
    T0 = robot.frame_poses(q0, PALM_CENTRE)
    q, steps, worst = q0.copy(), 150, 0.0
    for k in range(steps):
        s = (k + 1) / steps
        dz = 0.15 * (3 * s**2 - 2 * s**3)
        q_next = lifter.target(q, dz)
        assert np.abs(q_next - q).max() <= lifter.max_step + 1e-12
        q = q_next
        p = robot.frame_positions(q, PALM_CENTRE)
        worst = max(worst, float(np.linalg.norm(p - T0[:3, 3] - [0.0, 0.0, dz])))
    # one damped Gauss-Newton step per call on a path of <= 1.5 mm per call: it lags by well
    # under a millimetre (0.06 mm), and ends where asked
    assert worst < 1e-3
    T = robot.frame_poses(q, PALM_CENTRE)
    np.testing.assert_allclose(T[:3, 3] - T0[:3, 3], [0.0, 0.0, 0.15], atol=1e-4)
    turned = np.degrees(np.arccos(np.clip((np.trace(T0[:3, :3].T @ T[:3, :3]) - 1) / 2, -1, 1)))
    assert turned < 0.1
    np.testing.assert_array_equal(q[7:], q0[7:])  # the hand is not the lifter's


def test_palm_lifter_keeps_the_arm_off_its_limits(robot) -> None:
    # From the start posture the lift drives the wrist (arm_6) towards its lower limit: the step
    # cost rising within 0.15 rad of the limit minus the margin holds it off the clip, trading
    # orientation (weighted 0.1) for a palm that still rises about as asked.
    q0 = start_posture(robot)
    margin = 0.05
    lifter = PalmLifter(robot, q0, limit_margin=margin)
    lo, hi = robot.lower_limits[:7], robot.upper_limits[:7]
    q = q0.copy()
    for k in range(150):
        s = (k + 1) / 150
        q = lifter.target(q, 0.15 * (3 * s**2 - 2 * s**3))
        assert np.all(q[:7] >= lo + margin - 1e-12) and np.all(q[:7] <= hi - margin + 1e-12)
    wrist = robot.joint_index("arm_6")
    room = q[wrist] - lo[wrist] - margin
    assert 0.05 < room < 0.15  # in the cost band, not at the clip (there the palm overshoots)
    rise = robot.frame_positions(q, PALM_CENTRE)[2] - robot.frame_positions(q0, PALM_CENTRE)[2]
    assert 0.14 < rise < 0.15 + 1e-9


# ---- arguments refused by name ----
@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"q": "complex"}, "q holds complex numbers"),
        ({"q": None}, "q is None"),
        ({"dq": np.zeros(14, complex)}, "dq holds complex numbers"),
        ({"pressure": np.ones(6) * 1j}, "pressure holds complex numbers"),
        ({"pressure": {"finger_13_pad": 1j}}, r"pressure\['finger_13_pad'\] holds complex"),
        ({"pressure": {"finger_13_pad": None}}, r"pressure\['finger_13_pad'\] is None"),
    ],
)
def test_step_refuses_complex_and_missing_input(robot, ball, kwargs, match) -> None:
    q = robot.home_posture()
    reference = ReachGraspController(robot, ball)
    reference.step(q)
    ctrl = ReachGraspController(robot, ball)
    ctrl.step(q)
    args = {"q": q, **kwargs}
    if isinstance(args["q"], str):
        args["q"] = q.astype(complex)
    with pytest.raises(ValueError, match=match):
        ctrl.step(**args)
    # the refused call left no trace: the next step is the one of a controller never refused
    np.testing.assert_array_equal(ctrl.step(q), reference.step(q))


def test_gains_must_be_real_numbers(robot, ball) -> None:
    with pytest.raises(ValueError, match="dt holds complex"):
        ReachGraspController(robot, ball, dt=0.01 + 0j)
    with pytest.raises(ValueError, match="posture_target holds complex"):
        ReachGraspController(robot, ball, posture_target=np.zeros(7, complex))
    with pytest.raises(ValueError, match="table_z is None"):
        ReachGraspController(robot, ball, table_z=None)
    with pytest.raises(ValueError, match="q0 holds complex"):
        rollout(robot, ball, q0=robot.home_posture().astype(complex), steps=1)


# ---- no silent non-finite output ----
def test_step_refuses_an_absurd_finite_q_naming_the_joint(robot, ball) -> None:
    q = robot.home_posture()
    q[0] = 1e308
    with pytest.raises(ValueError, match=r"q\[0\] \(joint 'arm_1'\) is 1e\+308, beyond \+-1e6"):
        ReachGraspController(robot, ball).step(q)


@pytest.mark.parametrize(
    ("broken", "bad", "match"),
    [
        ("value", np.nan, r"non-finite value \(nan\) at \("),
        ("gradient", np.inf, r"non-finite gradient \(inf\) at \("),
        ("hessian", -np.inf, r"non-finite Hessian \(-inf\) at \("),
    ],
)
def test_a_python_potential_returning_non_finite_output_is_named(robot, broken, bad, match):
    centre, radius = np.array([0.5, 0.0, 0.745]), 0.045

    class Ball(gpis_grasp.Potential):
        def dim(self) -> int:
            return 3

        def evaluate_batch(self, points, gradient, hessian):
            d = points - centre
            n = np.linalg.norm(d, axis=1)
            value = n - radius
            grad = d / n[:, None] if gradient else None
            hess = np.zeros((len(points), 3, 3)) if hessian else None
            if broken == "value":
                value[-1] = bad
            elif broken == "gradient" and grad is not None:
                grad[0, 1] = bad
            elif broken == "hessian" and hess is not None:
                hess[0, 1, 1] = bad
            return value, grad, hess

    with pytest.raises(RuntimeError, match=match + r".*, a point of frame '"):
        ReachGraspController(robot, Ball()).step(robot.home_posture())
