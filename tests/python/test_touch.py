"""One fingertip touching one point: the task-variable step (the bound C++ solver) against its
closed form, touches of an analytic object landing where they were aimed, and the refusals."""

from __future__ import annotations

import math

import numpy as np
import pytest
from gpis_grasp import _core
from gpis_grasp.objects import resolve_object
from gpis_grasp.robot import load_default_robot, start_posture
from gpis_grasp.scene import DEFAULT_PLACEMENT, TABLE_TOP_Z
from gpis_grasp.sensors import pose
from gpis_grasp.sim import build_scene
from gpis_grasp.touch import TouchConfig, TouchMotion


def test_step_solver_matches_the_closed_form() -> None:
    rng = np.random.default_rng(5)
    n = 6
    tasks, A, b = [], np.diag(np.full(n, 0.3)), np.zeros(n)
    for d in (3, 2):
        y, ys, rho, J = (
            rng.normal(size=d),
            rng.normal(size=d),
            rng.uniform(0, 5, d),
            rng.normal(size=(d, n)),
        )
        tasks.append(_core.TaskVariable("t", y, ys, rho, J))
        A += J.T @ np.diag(rho) @ J
        b += J.T @ (rho * (ys - y))
    W = np.full(n, 0.3)
    np.testing.assert_allclose(_core.StepSolver(n).solve(tasks, W), np.linalg.solve(A, b))
    # the dynamic form: + (delta - delta_prev)^T H (delta - delta_prev)
    H, prev = rng.uniform(0, 2, n), rng.normal(size=n)
    expected = np.linalg.solve(A + np.diag(H), b + H * prev)
    np.testing.assert_allclose(_core.StepSolver(n).solve(tasks, W, H, prev), expected)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("a", np.zeros(2), np.zeros(3), np.ones(2), np.eye(2, 4)), "must agree"),
        (("a", np.zeros(2), np.zeros(2), -np.ones(2), np.eye(2, 4)), "rho must be >= 0"),
        (("a", np.full(2, np.nan), np.zeros(2), np.ones(2), np.eye(2, 4)), "finite"),
    ],
)
def test_task_variable_refuses_bad_input(args: tuple, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        _core.TaskVariable(*args)


def test_step_solver_refuses_bad_weights_and_sizes() -> None:
    t = _core.TaskVariable("a", np.zeros(1), np.ones(1), np.ones(1), np.ones((1, 4)))
    s = _core.StepSolver(4)
    with pytest.raises(ValueError, match="W must be finite and > 0"):
        s.solve([t], np.zeros(4))
    with pytest.raises(ValueError, match="entries"):
        s.solve([t], np.ones(3))
    with pytest.raises(ValueError, match="columns"):
        _core.StepSolver(5).solve([t], np.ones(5))


@pytest.fixture(scope="module")
def robot():
    return load_default_robot()


def _can_scene(robot):
    obj = resolve_object("can")
    scene = build_scene(obj, DEFAULT_PLACEMENT, q0=start_posture(robot), settle_steps=200)
    return scene, obj.potential(DEFAULT_PLACEMENT), obj.bounds(DEFAULT_PLACEMENT, 0.0)


@pytest.mark.parametrize(
    ("name", "normal", "tolerance"),
    # on the curved side the reading is within half a millimetre; on the flat top the contact
    # spreads over texels 3.4 mm apart
    [
        ("side", (0.0, 1.0, 0.0), 0.002),
        ("front", (-1.0, 0.0, 0.0), 0.002),
        ("top", (0.0, 0.0, 1.0), 0.006),
    ],
)
def test_a_touch_of_an_analytic_can_lands_on_its_target(robot, name, normal, tolerance) -> None:
    scene, potential, b = _can_scene(robot)
    c = b.mean(axis=0)
    n = np.array(normal)
    radius = 0.5 * (b[1, 0] - b[0, 0])
    target = c + radius * n if name != "top" else np.array([c[0] + 0.01, c[1], b[1, 2]])
    if name != "top":
        target[2] = c[2]
    motion = TouchMotion(robot, potential, TABLE_TOP_Z)
    seen = []
    result = motion.touch(scene.sim, target, n, b[1, 2], scene.body, on_touch=seen.append)
    assert result.status == "touched", result.reason
    assert result.error < tolerance, result  # where the pads read the contact: at the aim
    assert result.object_displacement < 0.002  # light: the can stays put
    assert result.duration < 4.0
    # the reading handed over: one point on the surface, the object's outward normal
    (reading,) = seen
    p = reading.touch_points[0]
    assert abs(float(potential.evaluate(p[None]).value[0])) < 0.05  # f = 10 per metre: 5 mm
    assert float(reading.touch_normals[0] @ n) > 0.9


def test_a_target_in_free_space_is_missed_and_one_out_of_reach_is_unreachable(robot) -> None:
    scene, potential, b = _can_scene(robot)
    motion = TouchMotion(robot, potential, TABLE_TOP_Z)
    # 6 cm in front of the can, facing the robot: the finger passes through air
    air = np.array([b[0, 0] - 0.06, 0.0, 0.76])
    result = motion.touch(scene.sim, air, np.array([-1.0, 0.0, 0.0]), b[1, 2], scene.body)
    assert result.status == "missed"
    assert "no contact" in result.reason and math.isnan(result.error)
    t0 = scene.sim.time
    far = np.array([1.6, 0.0, 0.76])
    result = motion.touch(scene.sim, far, np.array([1.0, 0.0, 0.0]), b[1, 2], scene.body)
    assert result.status == "unreachable" and "no finger reaches it" in result.reason
    assert scene.sim.time == t0  # nothing moved


def test_a_touch_blocked_in_transit_goes_no_further(robot) -> None:
    """A fixed block stands on the fingertip's way to the pre-touch point: the pad meets it, the
    touch is blocked and retracts from there (the hand is not driven on to the pre-touch pose
    through the block), and the can is not touched."""
    scene, potential, b = _can_scene(robot)
    c, radius = b.mean(axis=0), 0.5 * (b[1, 0] - b[0, 0])
    n = np.array([0.0, 1.0, 0.0])
    target = c + radius * n
    motion = TouchMotion(robot, potential, TABLE_TOP_Z)
    plan = motion.plan(scene.sim.q(), target, n, b[1, 2])
    tips = np.array([motion.face(q, plan.finger)[0] for q in plan.transit])
    scene.sim.world.add_box(np.full(3, 0.03), pose(tips[int(0.6 * len(tips))]), 0.0, 0.8)
    steps = []
    result = motion.touch(
        scene.sim,
        target,
        n,
        b[1, 2],
        scene.body,
        on_step=lambda phase, q, st: steps.append((phase, float(st.force.max()))),
    )
    assert result.status == "blocked", result.reason
    first = next(i for i, (_, f) in enumerate(steps) if f >= motion.cfg.contact_force)
    assert all(phase == "retract" for phase, _ in steps[first + 1 :])
    assert result.object_displacement < 0.001


def test_a_deeper_search_finds_a_surface_beyond_the_default_overshoot(robot) -> None:
    # The estimated surface 3 cm in front of the can's: the default 2 cm past the target stop
    # short, 5 cm find it.
    scene, potential, b = _can_scene(robot)
    c = b.mean(axis=0)
    n = np.array([0.0, 1.0, 0.0])
    target = np.array([c[0], b[1, 1] + 0.03, c[2]])
    motion = TouchMotion(robot, potential, TABLE_TOP_Z)
    short = motion.touch(scene.sim, target, n, b[1, 2], scene.body)
    assert short.status == "missed" and "20 mm" in short.reason
    deep = motion.touch(scene.sim, target, n, b[1, 2], scene.body, overshoot=0.05)
    assert deep.status == "touched", deep.reason
    assert abs(deep.error - 0.03) < 0.004  # read on the true surface, 3 cm beyond the target


def test_the_transit_goes_straight_past_a_clear_line_and_over_the_top_past_the_object(robot):
    scene, potential, b = _can_scene(robot)
    c, radius = b.mean(axis=0), 0.5 * (b[1, 0] - b[0, 0])
    motion = TouchMotion(robot, potential, TABLE_TOP_Z)
    q = scene.sim.q()
    plans = {}
    for name, n in (("front", (-1.0, 0.0, 0.0)), ("side", (0.0, 1.0, 0.0)), ("back", (1.0, 0, 0))):
        n = np.array(n)
        target = c + radius * n
        plans[name] = motion.plan(q, target, n, b[1, 2])
        assert not isinstance(plans[name], str), plans[name]

    def tip_path(plan):
        return np.array([motion.face(qk, plan.finger)[0] for qk in plan.transit])

    # the hand faces the can's front and sides: straight to the pre-touch point, 1 cm clear
    for name in ("front", "side"):
        plan = plans[name]
        assert plan.descent == 0, name
        f = np.asarray(potential.evaluate(tip_path(plan)).value)
        assert f.min() > 0.08, (name, f.min())
    # the back lies behind the can: over its top (clearance 4 cm), then down
    back = plans["back"]
    assert back.descent > 0
    assert tip_path(back)[:, 2].max() > b[1, 2] + 0.035


def test_the_approach_slows_only_near_the_target(robot) -> None:
    # the same touch with the default (slow over the whole 2 cm standoff) and slowing 5 mm
    # before the target: the second is shorter and reads the same point, the can unmoved
    scene, potential, b = _can_scene(robot)
    c, radius = b.mean(axis=0), 0.5 * (b[1, 0] - b[0, 0])
    n = np.array([0.0, 1.0, 0.0])
    target = c + radius * n
    motion = TouchMotion(robot, potential, TABLE_TOP_Z)
    slow = motion.touch(scene.sim, target, n, b[1, 2], scene.body)
    fast = motion.touch(scene.sim, target, n, b[1, 2], scene.body, slow_from=0.005)
    assert slow.status == fast.status == "touched", (slow.reason, fast.reason)
    plan_slow = motion.plan(scene.sim.q(), target, n, b[1, 2])
    plan_fast = motion.plan(scene.sim.q(), target, n, b[1, 2], slow_from=0.005)
    # 2 cm at 3 cm/s against 1.5 cm at 8 cm/s and 5 mm at 3 cm/s (control steps of 10 ms)
    assert len(plan_slow.approach) - len(plan_fast.approach) > 30
    assert fast.duration < slow.duration - 0.2
    assert fast.error < 0.002 and fast.object_displacement < 0.002
    assert np.linalg.norm(fast.contact - slow.contact) < 0.001


def test_touch_refuses_bad_input(robot) -> None:
    scene, potential, b = _can_scene(robot)
    motion = TouchMotion(robot, potential, TABLE_TOP_Z)
    with pytest.raises(ValueError, match="finite"):
        motion.touch(scene.sim, np.array([np.nan, 0, 0.8]), np.array([0, 0, 1.0]), 0.8, 2)
    with pytest.raises(ValueError, match="overshoot"):
        motion.touch(scene.sim, b.mean(axis=0), np.array([0, 0, 1.0]), 0.8, 2, overshoot=-0.01)
    with pytest.raises(ValueError, match="overshoot"):
        motion.plan(scene.sim.q(), b.mean(axis=0), np.array([0, 0, 1.0]), 0.8, overshoot=np.nan)
    with pytest.raises(ValueError, match="slow_from"):
        motion.touch(scene.sim, b.mean(axis=0), np.array([0, 0, 1.0]), 0.8, 2, slow_from=-0.01)
    with pytest.raises(ValueError, match="approach_speed"):
        TouchConfig(approach_speed=0.0)
    with pytest.raises(ValueError, match="lead_speed"):
        TouchConfig(lead_speed=float("inf"))
    with pytest.raises(ValueError, match="direct_clearance"):
        TouchConfig(direct_clearance=-0.1)
    with pytest.raises(ValueError, match="hand_margin"):
        TouchConfig(hand_margin=float("nan"))
