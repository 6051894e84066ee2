"""The robot model against an independent numpy forward kinematics read from the URDF XML."""

from __future__ import annotations

import importlib.util
import json
import math
import shutil
import subprocess
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from gpis_grasp import Robot, _core, load_default_robot
from gpis_grasp.robot import (
    DRAW_CHAINS,
    FINGER_ENDS,
    FINGERS,
    FINGERTIP_PADS,
    FINGERTIPS,
    HAND_FLEXION_JOINTS,
    HAND_JOINTS,
    PAD_ORDER,
    PALM_CENTRE,
    PROXIMAL_PADS,
    START_ARM,
    default_urdf_path,
    load_tactile_pads,
    start_posture,
)

HOT_FRAMES = [PALM_CENTRE, *FINGERTIP_PADS, *PROXIMAL_PADS, *FINGERTIPS]


# ---- independent forward kinematics: products of the URDF's joint transforms ----
@dataclass
class XmlJoint:
    name: str
    kind: str
    parent: str
    child: str
    origin: np.ndarray  # parent_T_joint at q = 0, (4, 4)
    axis: np.ndarray
    mimic: tuple[str, float, float] | None


def rpy_matrix(r: float, p: float, y: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * (k @ k)


def parse_joints(path: Path) -> dict[str, XmlJoint]:
    """Joints by child link name."""
    out = {}
    for j in ET.parse(path).getroot().findall("joint"):
        o = j.find("origin")
        xyz = (
            np.array([float(v) for v in o.get("xyz", "0 0 0").split()])
            if o is not None
            else np.zeros(3)
        )
        rpy = [float(v) for v in o.get("rpy", "0 0 0").split()] if o is not None else [0.0] * 3
        t = np.eye(4)
        t[:3, :3] = rpy_matrix(*rpy)
        t[:3, 3] = xyz
        a = j.find("axis")
        axis = (
            np.array([float(v) for v in a.get("xyz").split()])
            if a is not None
            else np.array([1.0, 0, 0])
        )
        m = j.find("mimic")
        mimic = (
            (m.get("joint"), float(m.get("multiplier", "1")), float(m.get("offset", "0")))
            if m is not None
            else None
        )
        child = j.find("child").get("link")
        out[child] = XmlJoint(
            j.get("name"), j.get("type"), j.find("parent").get("link"), child, t, axis, mimic
        )
    return out


def numpy_pose(
    joints: dict[str, XmlJoint], names: tuple[str, ...], q: np.ndarray, link: str
) -> np.ndarray:
    """world_T_link as the product of the joint transforms from the root down to `link`."""
    value = dict(zip(names, q))
    chain = []
    while link in joints:
        chain.append(joints[link])
        link = joints[link].parent
    world_T = np.eye(4)
    for j in reversed(chain):
        motion = np.eye(4)
        if j.kind in ("revolute", "continuous", "prismatic"):
            theta = (
                value[j.name] if j.mimic is None else j.mimic[1] * value[j.mimic[0]] + j.mimic[2]
            )
            if j.kind == "prismatic":
                motion[:3, 3] = theta * j.axis
            else:
                motion[:3, :3] = axis_angle(j.axis / np.linalg.norm(j.axis), theta)
        world_T = world_T @ j.origin @ motion
    return world_T


@pytest.fixture(scope="module")
def robot() -> Robot:
    return load_default_robot()


@pytest.fixture(scope="module")
def xml_joints() -> dict[str, XmlJoint]:
    return parse_joints(default_urdf_path())


@pytest.fixture()
def rng() -> np.random.Generator:
    return np.random.default_rng(1058390)


# ---- description ----
def test_fourteen_actuated_joints_in_order(robot: Robot) -> None:
    assert robot.joint_names == (
        *(f"arm_{i}" for i in range(1, 8)),
        "knuckle",
        "finger_12",
        "finger_13",
        "finger_22",
        "finger_23",
        "thumb_2",
        "thumb_3",
    )
    assert robot.num_joints == 14
    np.testing.assert_allclose(robot.upper_limits[:7], [6.25, 1.97, 6.25, 1.97, 6.25, 1.97, 6.25])
    np.testing.assert_allclose(robot.lower_limits[7], 0.0)
    np.testing.assert_allclose(robot.upper_limits[7], math.pi / 2)
    np.testing.assert_allclose(robot.effort_limits[:7], [370, 370, 176, 176, 41.6, 20.1, 9.6])
    for frame in HOT_FRAMES + list(FINGER_ENDS):
        assert frame in robot.frame_names


def test_urdf_passes_check_urdf() -> None:
    tool = shutil.which("check_urdf")
    if tool is None:
        pytest.skip("check_urdf (liburdfdom-tools) not installed")
    result = subprocess.run(
        [tool, str(default_urdf_path())], capture_output=True, text=True, check=False
    )
    assert result.returncode == 0, result.stdout + result.stderr


def test_committed_urdf_is_what_the_generator_writes() -> None:
    generator = Path(__file__).resolve().parents[2] / "urdf" / "generate_lwa3_sdh.py"
    if not generator.is_file():
        pytest.skip("not in a source checkout")
    spec = importlib.util.spec_from_file_location("generate_lwa3_sdh", generator)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert (generator.parent / "lwa3_sdh.urdf").read_text() == module.build()
    assert json.loads((generator.parent / "sdh_tactile_pads.json").read_text()) == module.pads()


# ---- forward kinematics ----
def test_frame_poses_match_numpy_products_of_joint_transforms(
    robot: Robot, xml_joints: dict[str, XmlJoint], rng: np.random.Generator
) -> None:
    qs = robot.random_q(rng, size=40)
    frames = list(robot.frame_names)
    poses = robot.frame_poses(qs, frames)
    assert poses.shape == (40, len(frames), 4, 4)
    expected = np.array(
        [[numpy_pose(xml_joints, robot.joint_names, q, f) for f in frames] for q in qs]
    )
    # Same transforms multiplied in another order of operations: agreement to rounding.
    np.testing.assert_allclose(poses, expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(
        robot.frame_positions(qs, frames), expected[..., :3, 3], rtol=0, atol=1e-12
    )
    np.testing.assert_allclose(
        robot.axis_directions(qs, frames), expected[..., :3, 2], rtol=0, atol=1e-12
    )


def test_points_and_axes_fixed_in_frames(robot: Robot, rng: np.random.Generator) -> None:
    q = robot.random_q(rng)
    points = rng.normal(size=(len(HOT_FRAMES), 3)) * 0.05
    axes = rng.normal(size=(len(HOT_FRAMES), 3))
    world_T = robot.frame_poses(q, HOT_FRAMES)
    np.testing.assert_allclose(
        robot.point_positions(q, HOT_FRAMES, points),
        np.einsum("fij,fj->fi", world_T[:, :3, :3], points) + world_T[:, :3, 3],
        rtol=0,
        atol=1e-14,
    )
    np.testing.assert_allclose(
        robot.axis_directions(q, HOT_FRAMES, axes),
        np.einsum("fij,fj->fi", world_T[:, :3, :3], axes),
        rtol=0,
        atol=1e-14,
    )


def test_upright_at_zero_and_home_posture_points_down(robot: Robot) -> None:
    world_T_flange = robot.frame_poses(np.zeros(14), "arm_7_link")
    np.testing.assert_allclose(
        world_T_flange[:3, 3], [0, 0, 0.70 + 0.30 + 0.328 + 0.2765 + 0.237448], atol=1e-12
    )
    np.testing.assert_allclose(
        robot.axis_directions(np.zeros(14), PALM_CENTRE), [0, 0, 1], atol=1e-12
    )
    q0 = robot.home_posture()
    assert np.all(q0 >= robot.lower_limits) and np.all(q0 <= robot.upper_limits)
    assert robot.axis_directions(q0, PALM_CENTRE)[2] < -0.99
    assert robot.frame_positions(q0, PALM_CENTRE)[0] > 0.3  # over the table, in front (+x)


# ---- Jacobians against central differences ----
def central_difference(f, q: np.ndarray, h: float) -> np.ndarray:
    cols = []
    for j in range(q.size):
        dq = np.zeros_like(q)
        dq[j] = h
        cols.append((f(q + dq) - f(q - dq)) / (2 * h))
    return np.stack(cols, axis=-1)


# Truncation error h^2/6 |d^3 y| ~ 2e-13 for lengths about 1 m; rounding eps |y| / h ~ 2e-10.
# atol 1e-8 bounds both with margin while a wrong column (magnitude ~0.1-1) fails by far.
H, JAC_ATOL = 1e-6, 1e-8


def test_point_jacobians_match_central_differences(robot: Robot, rng: np.random.Generator) -> None:
    points = rng.normal(size=(len(HOT_FRAMES), 3)) * 0.03
    for q in robot.random_q(rng, size=5):
        J = robot.point_jacobians(q, HOT_FRAMES, points)
        assert J.shape == (len(HOT_FRAMES), 3, 14)
        fd = central_difference(lambda x: robot.point_positions(x, HOT_FRAMES, points), q, H)
        np.testing.assert_allclose(J, fd, rtol=0, atol=JAC_ATOL)
        # Default point: the frame origin.
        fd0 = central_difference(lambda x: robot.frame_positions(x, HOT_FRAMES), q, H)
        np.testing.assert_allclose(robot.point_jacobians(q, HOT_FRAMES), fd0, rtol=0, atol=JAC_ATOL)


def test_axis_jacobians_match_central_differences(robot: Robot, rng: np.random.Generator) -> None:
    axes = rng.normal(size=(len(HOT_FRAMES), 3))
    for q in robot.random_q(rng, size=5):
        fd = central_difference(lambda x: robot.axis_directions(x, HOT_FRAMES, axes), q, H)
        np.testing.assert_allclose(
            robot.axis_jacobians(q, HOT_FRAMES, axes), fd, rtol=0, atol=JAC_ATOL
        )
        fd_z = central_difference(lambda x: robot.axis_directions(x, HOT_FRAMES), q, H)
        np.testing.assert_allclose(robot.axis_jacobians(q, HOT_FRAMES), fd_z, rtol=0, atol=JAC_ATOL)


def test_batched_jacobians_equal_one_by_one(robot: Robot, rng: np.random.Generator) -> None:
    qs = robot.random_q(rng, size=4)
    batched = robot.point_jacobians(qs, HOT_FRAMES)
    assert batched.shape == (4, len(HOT_FRAMES), 3, 14)
    for b, q in enumerate(qs):
        np.testing.assert_array_equal(batched[b], robot.point_jacobians(q, HOT_FRAMES))
    assert robot.axis_jacobians(qs, "thumb_tip").shape == (4, 3, 14)


# ---- mimic coupling ----
def test_knuckle_turns_both_finger_bases_mirrored(robot: Robot, rng: np.random.Generator) -> None:
    assert "finger_21" not in robot.joint_names
    q = robot.random_q(rng)
    k = robot.joint_index("knuckle")
    for angle in (0.0, math.pi / 3, math.pi / 2, 0.37):
        q[k] = angle
        palm, f1, f2 = robot.frame_poses(q, ["palm_link", "finger_11_link", "finger_21_link"])
        rz = lambda a: axis_angle(np.array([0.0, 0.0, 1.0]), a)  # noqa: E731
        np.testing.assert_allclose(palm[:3, :3].T @ f1[:3, :3], rz(math.pi + angle), atol=1e-12)
        np.testing.assert_allclose(palm[:3, :3].T @ f2[:3, :3], rz(math.pi - angle), atol=1e-12)
    # The knuckle column moves finger 1 and finger 2 (through the mimic), not the thumb.
    J = robot.point_jacobians(q, ["finger_1_tip", "finger_2_tip", "thumb_tip"])
    assert np.linalg.norm(J[0, :, k]) > 1e-3 and np.linalg.norm(J[1, :, k]) > 1e-3
    np.testing.assert_array_equal(J[2, :, k], 0.0)
    C = robot.coupling
    assert C.shape == (15, 14)
    assert C[robot.model.tree_joint_index("finger_21"), k] == 1.0


def test_knuckle_angles_select_grasp_types(robot: Robot) -> None:
    q = np.zeros(14)
    k = robot.joint_index("knuckle")
    frames = [f"{s}_pad" for s in ("finger_12", "finger_22", "thumb_2")]
    # 0: fingers 1 and 2 parallel, both opposing the thumb.
    n1, n2, nt = robot.axis_directions(q, frames)
    np.testing.assert_allclose(n1, n2, atol=1e-12)
    np.testing.assert_allclose(n1, -nt, atol=1e-12)
    # pi/3: all three pad normals point at the palm axis (they sum to zero).
    q[k] = math.pi / 3
    np.testing.assert_allclose(robot.axis_directions(q, frames).sum(axis=0), 0.0, atol=1e-12)
    # pi/2: fingers 1 and 2 face each other.
    q[k] = math.pi / 2
    n1, n2, _ = robot.axis_directions(q, frames)
    np.testing.assert_allclose(n1, -n2, atol=1e-12)


# ---- hand geometry from the model ----
def test_hand_geometry_matches_driver_constants(robot: Robot, rng: np.random.Generator) -> None:
    for q in robot.random_q(rng, size=5):
        b1, b2, bt = robot.frame_positions(q, ["finger_11_link", "finger_21_link", "thumb_1_link"])
        for a, b in ((b1, b2), (b2, bt), (bt, b1)):
            assert np.linalg.norm(a - b) == pytest.approx(0.066, abs=1e-4)
        for prox, dist, end in (
            ("finger_12_link", "finger_13_link", "finger_1_end"),
            ("finger_22_link", "finger_23_link", "finger_2_end"),
            ("thumb_2_link", "thumb_3_link", "thumb_end"),
        ):
            p, d, e = robot.frame_positions(q, [prox, dist, end])
            assert np.linalg.norm(d - p) == pytest.approx(0.0865, abs=1e-12)
            assert np.linalg.norm(e - d) == pytest.approx(0.0685, abs=1e-12)
        palm, centre = robot.frame_poses(q, ["palm_link", PALM_CENTRE])
        np.testing.assert_allclose(centre[:3, 3], palm[:3, 3] + 0.15 * palm[:3, 2], atol=1e-12)


def test_positive_flexion_closes_fingers(robot: Robot) -> None:
    """Positive proximal angles move each tip towards its inner (tactile) side."""
    q = robot.home_posture()
    before = robot.frame_positions(q, FINGERTIPS)
    inner = robot.axis_directions(q, PROXIMAL_PADS)
    for j in ("finger_12", "finger_22", "thumb_2"):
        q[robot.joint_index(j)] += 0.1
    moved = robot.frame_positions(q, FINGERTIPS) - before
    assert np.all(np.einsum("fi,fi->f", moved, inner) > 0.01)


# ---- tactile pads ----
def test_tactile_pad_layouts(robot: Robot) -> None:
    pads = load_tactile_pads()
    assert sorted(pads) == sorted([*FINGERTIP_PADS, *PROXIMAL_PADS])
    for name, pad in pads.items():
        assert pad.positions.shape == (84, 3) and pad.normals.shape == (84, 3)
        np.testing.assert_allclose(np.linalg.norm(pad.normals, axis=1), 1.0, atol=1e-9)
        assert pad.frame == name and pad.link in robot.frame_names
        grid = pad.positions.reshape(14, 6, 3)
        np.testing.assert_allclose(grid[0, :, 1], [-0.010, -0.006, -0.002, 0.002, 0.006, 0.010])
        pitch = np.linalg.norm(np.diff(grid[:, 0, [0, 2]], axis=0), axis=1)
        assert np.all((pitch > 0.0034) & (pitch < 0.0039))
        # The pad frame's z is the pad normal near its centre, in the link frame.
        link_T_pad = np.linalg.inv(robot.frame_poses(np.zeros(14), pad.link)) @ robot.frame_poses(
            np.zeros(14), name
        )
        middle = pad.normals.reshape(14, 6, 3)[6:8, 0].mean(axis=0)
        assert link_T_pad[:3, 2] @ middle / np.linalg.norm(middle) > 0.995
    proximal, distal = pads["finger_12_pad"], pads["finger_13_pad"]
    assert proximal.active.sum() == 84 and distal.active.sum() == 68
    np.testing.assert_allclose(proximal.positions[:, 0], 0.0155)
    np.testing.assert_allclose(proximal.positions[[0, -1], 2], [0.0202, 0.0676])
    np.testing.assert_allclose(distal.positions[[0, -1], 2], [0.0188, 0.066], atol=1e-9)
    np.testing.assert_allclose(distal.normals[-1], [0.848, 0.0, 0.530], atol=1e-3)
    positions, normals = robot.texels(robot.home_posture(), distal)
    assert positions.shape == (84, 3) and normals.shape == (84, 3)


# ---- the hand's facts ----
def test_fingers_name_their_own_pads_and_joints(
    robot: Robot, xml_joints: dict[str, XmlJoint]
) -> None:
    pads = load_tactile_pads()
    assert PAD_ORDER == FINGERTIP_PADS + PROXIMAL_PADS and len(set(PAD_ORDER)) == 6
    assert [f.name for f in FINGERS] == ["finger_1", "finger_2", "thumb"]
    for k, finger in enumerate(FINGERS):
        tip, proximal = finger.pad_indices
        assert PAD_ORDER[tip] == finger.tip_pad == FINGERTIP_PADS[k]
        assert PAD_ORDER[proximal] == finger.proximal_pad == PROXIMAL_PADS[k]
        # the pads sit on the links the finger's joints move: proximal joint -> proximal link
        by_joint = {j.name: j.child for j in xml_joints.values()}
        assert pads[finger.proximal_pad].link == by_joint[finger.flexion_joints[0]]
        assert pads[finger.tip_pad].link == by_joint[finger.flexion_joints[1]]
    assert HAND_FLEXION_JOINTS == tuple(j for f in FINGERS for j in f.flexion_joints)
    # the seven hand joints are the last seven of q, in q order
    assert HAND_JOINTS == robot.joint_names[7:]


def test_draw_chains_are_parent_to_child_links(xml_joints: dict[str, XmlJoint]) -> None:
    for chain in DRAW_CHAINS:
        for parent, child in zip(chain, chain[1:]):
            assert xml_joints[child].parent == parent, (parent, child)
    # the arm from the pedestal to the palm, then one chain per finger from the palm
    assert DRAW_CHAINS[0][0] == "pedestal_link" and DRAW_CHAINS[0][-1] == "palm_link"
    ends = {chain[-1] for chain in DRAW_CHAINS[1:]}
    assert ends == set(FINGER_ENDS) and all(c[0] == "palm_link" for c in DRAW_CHAINS[1:])


def test_start_posture_raises_the_home_posture_clear_of_the_objects(robot: Robot) -> None:
    q = start_posture(robot)
    home = robot.home_posture()
    changed = {robot.joint_names[i] for i in np.flatnonzero(q != home)}
    assert changed == set(START_ARM)
    assert np.all(q >= robot.lower_limits) and np.all(q <= robot.upper_limits)
    # palm centre about (0.40, 0, 0.98), 0.1 m above the home posture's, approach axis about
    # 10 degrees from straight down (START_ARM's doc)
    palm = robot.frame_positions(q, PALM_CENTRE)
    np.testing.assert_allclose(palm, [0.40, 0.0, 0.98], atol=0.01)
    np.testing.assert_allclose(
        palm[2] - robot.frame_positions(home, PALM_CENTRE)[2], 0.1, atol=0.01
    )
    down = -robot.axis_directions(q, PALM_CENTRE)[2]
    assert math.degrees(math.acos(down)) == pytest.approx(10.0, abs=2.0)
    # the open fingers clear the tallest object (the can's top at 0.82 m)
    lowest = robot.frame_positions(q, [c[-1] for c in DRAW_CHAINS[1:]])[:, 2].min()
    assert lowest > 0.70 + 0.12 + 0.05
    np.testing.assert_array_equal(start_posture(), q)  # the default robot's


# ---- bad input ----
def test_missing_urdf_raises_file_not_found(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="nope.urdf"):
        Robot.from_urdf(tmp_path / "nope.urdf")
    with pytest.raises(FileNotFoundError, match="nope.urdf"):
        _core.RobotModel.from_urdf_file(str(tmp_path / "nope.urdf"))


def test_malformed_urdf_raises_value_error(tmp_path: Path) -> None:
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'>")
    with pytest.raises(ValueError, match="not a valid URDF"):
        Robot.from_urdf(bad)
    with pytest.raises(ValueError, match="empty"):
        Robot.from_urdf_string("")


def test_unknown_names_raise_value_error(robot: Robot) -> None:
    q = np.zeros(14)
    with pytest.raises(ValueError, match="no_such_frame"):
        robot.frame_poses(q, ["palm_centre", "no_such_frame"])
    with pytest.raises(ValueError, match="no_such_frame"):
        robot.model.frame_poses(q.reshape(1, 14), ["no_such_frame"])
    with pytest.raises(ValueError, match="no_such_joint"):
        robot.joint_index("no_such_joint")
    with pytest.raises(ValueError, match="mimic"):
        robot.joint_index("finger_21")


def test_bad_q_raises_value_error(robot: Robot) -> None:
    with pytest.raises(ValueError, match=r"\(13,\)"):
        robot.frame_poses(np.zeros(13), PALM_CENTRE)
    with pytest.raises(ValueError, match="13 entries|expected"):
        robot.model.frame_poses(np.zeros((1, 13)), [PALM_CENTRE])
    q = np.zeros(14)
    q[4] = np.nan
    with pytest.raises(ValueError, match="arm_5"):
        robot.point_jacobians(q, PALM_CENTRE)
    with pytest.raises(ValueError, match="arm_5"):
        robot.model.frame_poses(q.reshape(1, 14), [PALM_CENTRE])
    with pytest.raises(ValueError, match="points has shape"):
        robot.point_positions(np.zeros(14), [PALM_CENTRE, "thumb_tip"], np.zeros((3, 3)))
    with pytest.raises(ValueError, match="points has 3 rows"):
        robot.model.point_positions(np.zeros((1, 14)), [PALM_CENTRE, "thumb_tip"], np.zeros((3, 3)))


# ---- arguments refused by name ----
@pytest.mark.parametrize(
    ("frames", "match"),
    [
        (None, "frames is None: expected a frame name or a sequence of frame names"),
        (3, "frames is 3"),
        (b"palm_link", "frames is b'palm_link'"),
        ([None], "frames holds None: frame names are strings"),
        (["palm_centre", 1.0], "frames holds 1.0"),
    ],
)
def test_frames_that_are_not_names_are_refused(robot, frames, match) -> None:
    with pytest.raises(ValueError, match=match):
        robot.frame_positions(robot.home_posture(), frames)


@pytest.mark.parametrize(
    ("call", "argument"),
    [
        (lambda r, q: r.frame_poses(q.astype(complex), "palm_centre"), "q"),
        (lambda r, q: r.frame_positions(None, "palm_centre"), "q"),
        (lambda r, q: r.point_positions(q, "palm_centre", np.zeros(3, complex)), "points"),
        (lambda r, q: r.point_jacobians(q, ["palm_centre"], [[0, 0, 1j]]), "points"),
        (lambda r, q: r.axis_directions(q, "palm_centre", np.ones(3) * 1j), "axes"),
        (lambda r, q: r.axis_jacobians(q, "palm_centre", [1j, 0, 0]), "axes"),
    ],
)
def test_complex_or_missing_arrays_are_refused_by_name(robot, call, argument) -> None:
    with pytest.raises(ValueError, match=rf"^{argument} (holds complex numbers|is None)"):
        call(robot, robot.home_posture())


@pytest.mark.parametrize(
    ("urdf", "match"),
    [
        ("<robot name='x'><link/></robot>", "robot 'x' has a link without a name"),
        ("<robot name='x'><link name='a'/></robot>", "robot 'x' has no actuated joints"),
    ],
)
def test_urdfs_without_joints_or_link_names_are_refused(urdf, match) -> None:
    with pytest.raises(ValueError, match=match):
        Robot.from_urdf_string(urdf)
