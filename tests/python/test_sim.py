"""The simulated world: physics against hand calculations, the KDL model, and the sensors against
the true surfaces."""

from __future__ import annotations

import numpy as np
import pytest
from gpis_grasp import load_default_robot
from gpis_grasp.scene import OBJECTS, TABLE_TOP_Z, Placement
from gpis_grasp.sim import (
    PAD_ORDER,
    LaserScanner,
    MeshObject,
    SimWorld,
    build_scene,
    look_at,
    pose,
    touch_observations,
    true_potential,
)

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


@pytest.mark.parametrize("name", ["ball", "can", "box"])
def test_stereo_points_lie_on_the_surface_within_their_noise(name: str) -> None:
    sc = build_scene(name, Placement(0.5, -0.05, 0.3), settle_steps=50)
    f = sc.true_shape
    exact = sc.camera.observe(sc.sim, None, body=sc.body)
    assert len(exact) > 100
    # Without noise the hits are on the surface (faces: to 1e-4 m), except that Bullet rounds the
    # edges by its collision margin (0.1 x the smallest half extent, <= 3.5 mm), which grazing rays
    # at a rim see: a few per cent of the points, up to about the margin.
    err = np.abs(f(exact.points))
    assert np.median(err) < 1e-4
    assert np.percentile(err, 95) < 1.5e-3
    assert err.max() < 8e-3
    rng = np.random.default_rng(1058390)
    noisy = sc.camera.observe(sc.sim, rng, body=sc.body)
    # The noise matches its stated covariance: d^T Sigma^-1 d is chi-squared with 3 dof.
    d = noisy.points - exact.points
    chi2 = np.einsum("ni,nij,nj->n", d, np.linalg.inv(noisy.covariance), d)
    # 3 degrees of freedom: mean 3; with > 100 points the mean is within 3 +- 0.8 (about 5 sigma).
    assert abs(chi2.mean() - 3.0) < 0.8
    # Depth noise of a small-baseline rig at ~1 m: a few mm.
    sigma = np.sqrt(np.linalg.eigvalsh(noisy.covariance)[:, -1])
    assert 1e-3 < sigma.mean() < 1e-2
    thinned = sc.camera.observe(sc.sim, rng, body=sc.body, max_points=60)
    assert len(thinned) == 60


def test_laser_points_lie_on_the_surface_within_a_millimetre() -> None:
    sc = build_scene("box", Placement(0.5, 0.0, 0.4), settle_steps=50)
    scanner = LaserScanner(look_at(np.array([0.5, -0.8, 1.1]), sc.placement.centre(sc.obj)))
    rng = np.random.default_rng(3)
    obs = scanner.observe(sc.sim, rng, body=sc.body)
    assert len(obs) > 200
    r = sc.true_shape(obs.points)
    # RMS distance to the surface ~ 1 mm range noise (rays hit at an angle: <= 1 mm); the edge
    # rounding adds a little at the edges.
    assert 3e-4 < np.sqrt(np.mean(r**2)) < 1.3e-3
    assert np.abs(r).max() < 6e-3


def test_look_at_frames_the_target_and_rejects_degenerate_views() -> None:
    eye, target = np.array([0.5, -0.8, 1.1]), np.array([0.5, 0.0, 0.75])
    T = look_at(eye, target)
    R = T[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) > 0.0
    np.testing.assert_allclose(T[:3, 3], eye)
    d = (target - eye) / np.linalg.norm(target - eye)
    np.testing.assert_allclose(R[:, 2], d, atol=1e-12)  # z looks at the target
    assert R[2, 1] < 0.0  # image y points down
    with pytest.raises(ValueError, match="coincide"):
        look_at(eye, eye)
    with pytest.raises(ValueError, match="coincide"):
        look_at(eye, np.array([np.nan, 0.0, 0.0]))
    with pytest.raises(ValueError, match="collinear"):
        look_at(eye, eye + np.array([0.0, 0.0, -1.0]))
    with pytest.raises(ValueError, match="up holds NaN"):
        look_at(eye, target, up=(0.0, float("nan"), 1.0))


def test_touch_observations_give_surface_points_and_outward_normals(robot) -> None:
    sim = SimWorld(gravity=0.0)
    q = robot.home_posture()
    sim.set_q(q)
    T = sim.link_pose("thumb_2_link")
    centre = T[:3, :3] @ np.array([0.0153 + 0.003 + 0.03, 0.0, 0.05]) + T[:3, 3]
    ball = int(sim.world.add_sphere(0.03, pose(centre), 0.0, 0.8))
    q[robot.joint_index("thumb_2")] += 0.4
    sim.set_targets(q)
    sim.step(400)
    st = sim.tactile()
    obs = touch_observations(st, None, body=ball)
    assert len(obs) >= 1
    f = true_potential_sphere(centre, 0.03)
    np.testing.assert_allclose(f(obs.points), 0.0, atol=2e-4)  # contact points sit on the sphere
    expected = (obs.points - centre) / np.linalg.norm(obs.points - centre, axis=1, keepdims=True)
    np.testing.assert_allclose(obs.normals, expected, atol=1e-3)
    noisy = touch_observations(st, np.random.default_rng(1), body=ball)
    assert np.abs(f(noisy.points)).max() < 5 * 5e-4 * np.sqrt(3)


def true_potential_sphere(c: np.ndarray, r: float):
    return lambda p: np.linalg.norm(p - c, axis=1) - r


def test_mesh_objects_rest_on_the_table_as_convex_hulls() -> None:
    trimesh = pytest.importorskip("trimesh")
    mesh = trimesh.creation.capsule(height=0.06, radius=0.03, count=[12, 12])
    obj = MeshObject.from_trimesh(mesh, "capsule", mass=0.1)
    sc = build_scene(obj, Placement(0.55, 0.05), settle_steps=300)
    z = sc.object_pose()[2, 3]
    np.testing.assert_allclose(z, TABLE_TOP_Z - obj.bottom, atol=2e-3)  # stands on the table
    exact = sc.camera.observe(sc.sim, None, body=sc.body)
    assert len(exact) > 50
    f = true_potential(obj, sc.placement)
    assert np.abs(f(exact.points)).max() < 2e-3  # on the hull (0.5 mm margin, pose settling)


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
    assert OBJECTS["can"].kind == "can"
