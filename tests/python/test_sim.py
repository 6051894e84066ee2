"""The simulated world: physics against hand calculations, the KDL model, the tactile pads, the
scene."""

from __future__ import annotations

import numpy as np
import pytest
from gpis_grasp import load_default_robot
from gpis_grasp.objects import Box, MeshObject
from gpis_grasp.robot import PAD_ORDER
from gpis_grasp.scene import DEFAULT_CAMERA_EYE, TABLE_TOP_Z, Placement
from gpis_grasp.sensors import StereoCamera, look_at, pose
from gpis_grasp.sim import PhysicsConfig, SimWorld, build_scene

G = 9.81


@pytest.fixture(scope="module")
def robot():
    return load_default_robot()


def test_resting_box_contact_forces_sum_to_its_weight() -> None:
    sim = SimWorld(solver_iterations=50, pads=False)
    sim.add_table()
    m = 0.7
    box = int(
        sim.world.add_box(
            np.array([0.08, 0.06, 0.05]), pose((0.6, 0.0, TABLE_TOP_Z + 0.026)), m, 0.8
        )
    )
    sim.step(800)
    c = sim.world.contacts()
    on_box = (c["body_a"] == box) | (c["body_b"] == box)
    # At rest the normal impulses balance gravity up to the solver residual (well under 0.1 %).
    np.testing.assert_allclose(c["normal_force"][on_box].sum(), m * G, rtol=1e-3)
    np.testing.assert_allclose(sim.world.body_contact_force(box), [0, 0, m * G], atol=1e-2)


def test_bullet_link_poses_equal_the_kinematic_model(robot) -> None:
    sim = SimWorld(pads=False)
    rng = np.random.default_rng(1058390)
    frames = list(robot.frame_names)
    for _ in range(5):
        q = robot.random_q(rng)
        sim.set_q(q)
        bullet = sim.link_poses(frames)
        kdl = robot.frame_poses(q, frames)
        for k, name in enumerate(frames):
            # Same chain of transforms on both sides: rounding only.
            np.testing.assert_allclose(bullet[name], kdl[k], atol=1e-9, err_msg=name)


def test_motors_keep_velocity_and_position_limits(robot) -> None:
    sim = SimWorld(pads=False)
    q0 = robot.home_posture()
    sim.set_q(q0)
    target = q0.copy()
    target[robot.joint_index("thumb_2")] = 5.0  # far beyond pi/2
    target[robot.joint_index("arm_2")] += 0.8
    sim.set_targets(target)
    vmax = sim.world.velocity_limits
    peak = np.zeros(14)
    for _ in range(150):
        sim.step(10)
        peak = np.maximum(peak, np.abs(sim.dq()) / vmax)
    q = sim.q()
    assert peak.max() <= 1.05  # the set point moves at the limit; the motor lags a little
    assert q[robot.joint_index("thumb_2")] <= np.pi / 2 + 1e-3
    np.testing.assert_allclose(
        q[robot.joint_index("arm_2")], q0[robot.joint_index("arm_2")] + 0.8, atol=1e-2
    )
    # The mimic joint follows the knuckle (the only multibody joint beyond q).
    mb = np.asarray(sim.world.multibody_joint_positions())
    assert mb.size == 15
    assert np.isclose(mb, q[robot.joint_index("knuckle")], atol=1e-3).sum() == 2


def test_pressure_appears_on_the_touching_pad_only(robot) -> None:
    sim = SimWorld(gravity=0.0)
    q = robot.home_posture()
    sim.set_q(q)
    sim.step(1)
    assert sim.tactile().pressure.sum() == 0.0
    T = sim.link_pose("finger_22_link")
    cube = T.copy()
    cube[:3, 3] = T[:3, :3] @ np.array([0.0153 + 0.003 + 0.01, 0.0, 0.044]) + T[:3, 3]
    body = int(sim.world.add_box(np.full(3, 0.02), cube, 0.0, 0.5))
    q[robot.joint_index("finger_22")] += 0.4
    sim.set_targets(q)
    sim.step(500)
    sim.step(1)
    st = sim.tactile()
    pad = PAD_ORDER.index("finger_22_pad")
    assert st.totals[pad] > 0.01
    others = np.delete(st.totals, pad)
    np.testing.assert_array_equal(others, 0.0)
    assert np.all(st.touch_pads == pad) and np.all(st.touch_bodies == body)
    # The touched surface's outward normal opposes the pad's normal (paper Fig. 3).
    pad_normal = sim.link_pose("finger_22_link")[:3, 0]
    assert np.all(st.touch_normals @ pad_normal < -0.95)
    # Readings are fractions of full scale in [0, 1].
    assert st.pressure.min() >= 0.0 and st.pressure.max() <= 1.0


def test_same_seed_same_run_bit_for_bit(robot) -> None:
    def run() -> np.ndarray:
        sc = build_scene("ball", Placement(0.5, 0.05))
        q = sc.sim.q()
        for k in range(30):
            q = q + 0.003 * np.sin(np.arange(14) + k)
            sc.sim.set_targets(q)
            sc.sim.step(10)
        rng = np.random.default_rng(7)
        pts = sc.camera.observe(sc.sim, rng, body=sc.body, max_points=50).points
        return np.concatenate([sc.sim.q(), sc.object_pose().ravel(), pts.ravel()])

    np.testing.assert_array_equal(run(), run())


def test_mesh_objects_rest_on_the_table_as_convex_hulls() -> None:
    trimesh = pytest.importorskip("trimesh")
    mesh = trimesh.creation.capsule(height=0.06, radius=0.03, count=[12, 12])
    obj = MeshObject.from_trimesh(mesh, "capsule", mass=0.1)
    sc = build_scene(obj, Placement(0.55, 0.05), settle_steps=300)
    z = sc.object_pose()[2, 3]
    np.testing.assert_allclose(z, TABLE_TOP_Z - obj.bottom, atol=2e-3)  # stands on the table
    exact = sc.camera.observe(sc.sim, None, body=sc.body)
    assert len(exact) > 50
    # on the hull (0.5 mm margin, pose settling)
    assert np.abs(obj.signed_distance(exact.points, sc.placement)).max() < 2e-3


def test_bad_input_raises_value_error() -> None:
    sim = SimWorld(pads=False)
    with pytest.raises(ValueError, match="q_target"):
        sim.set_targets(np.zeros(3))
    with pytest.raises(ValueError, match="mass"):
        sim.world.add_sphere(0.1, np.eye(4), -1.0, 0.5)
    with pytest.raises(ValueError, match="world_T_body"):
        sim.world.add_sphere(0.1, np.full((4, 4), np.nan), 1.0, 0.5)
    with pytest.raises(ValueError, match="unknown object"):
        build_scene("teapot")
    with pytest.raises(FileNotFoundError):
        SimWorld("/no/such/robot.urdf")
    with pytest.raises(ValueError, match="time_step"):
        SimWorld(time_step=0.01)
    with pytest.raises(ValueError, match="rows"):
        sim.world.ray_cast(np.zeros((2, 3)), np.zeros((3, 3)))
    with pytest.raises(ValueError, match=r"ends has shape \(3,\)"):
        sim.ray_cast(np.zeros(3), np.ones(3))
    with pytest.raises(ValueError, match="unknown link 'no_link'"):
        sim.link_pose("no_link")
    with pytest.raises(ValueError, match="solver_iterations"):
        SimWorld(pads=False, **PhysicsConfig(solver_iterations=0).world_options())


def test_physics_config_sets_the_world() -> None:
    cfg = PhysicsConfig(time_step=5e-4, solver_iterations=10)
    sim = SimWorld(pads=False, **cfg.world_options())
    assert sim.time_step == 5e-4
    sim.step(20)
    assert sim.time == pytest.approx(0.01, abs=1e-12)


def test_scene_stands_the_object_at_its_placement() -> None:
    box = Box((0.08, 0.04, 0.06))
    pl = Placement(0.55, 0.05, 0.6)
    sc = build_scene(box, pl, settle_steps=100)
    assert sc.obj is box and sc.placement == pl
    T = sc.object_pose()
    # settled on the table where it was put (Bullet's contact slop: well under a millimetre)
    np.testing.assert_allclose(T[:3, 3], box.centre(pl), atol=1e-3)
    np.testing.assert_allclose(T[:3, :3], box.world_pose(pl)[:3, :3], atol=1e-3)
    rng = np.random.default_rng(1058390)
    p = rng.uniform(*sc.bounds(0.05), size=(50, 3))
    np.testing.assert_array_equal(sc.true_shape(p), box.signed_distance(p, pl))
    np.testing.assert_array_equal(sc.bounds(0.01), box.bounds(pl, 0.01))
    # the robot starts at the grasp's start posture; the default camera at its default place
    from gpis_grasp.robot import start_posture

    np.testing.assert_allclose(sc.sim.q(), start_posture(), atol=2e-3)
    np.testing.assert_array_equal(sc.camera.world_T_camera[:3, 3], DEFAULT_CAMERA_EYE)
    camera = StereoCamera(look_at(np.array([0.5, -0.8, 1.1]), box.centre(pl)), width=40, height=30)
    assert build_scene("ball", settle_steps=0, camera=camera).camera is camera


# ---- arguments refused by name ----
def test_joint_arrays_and_rays_refuse_complex_and_missing_input() -> None:
    sim = SimWorld(pads=False)
    q = sim.q()
    with pytest.raises(ValueError, match="q holds complex numbers"):
        sim.set_q(q.astype(complex))
    with pytest.raises(ValueError, match="q is None"):
        sim.set_targets(None)
    with pytest.raises(ValueError, match="ends holds complex numbers"):
        sim.ray_cast(np.zeros(3), np.ones((2, 3)) * 1j)
    with pytest.raises(ValueError, match="origins holds complex numbers"):
        sim.ray_cast(np.zeros(3, complex), np.ones((2, 3)))
    with pytest.raises(ValueError, match="origins has shape"):
        sim.ray_cast(np.zeros(2), np.ones((2, 3)))
    np.testing.assert_array_equal(sim.q(), q)


# ---- non-finite physics is refused ----
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("option", ["gravity", "setpoint_acceleration", "motor_velocity_gain"])
def test_non_finite_world_options_are_refused(option, bad) -> None:
    with pytest.raises(ValueError, match=f"options.{option} must be finite"):
        SimWorld(pads=False, **{option: bad})
