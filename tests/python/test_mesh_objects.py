"""Concave mesh objects: the exact signed distance against a hand calculation on a notched box
and against brute force, clear errors for open meshes and bad parts, the stored convex parts
against their meshes' volumes, and a compound of parts in the simulator (its hollow stays empty)."""

from __future__ import annotations

import numpy as np
import pytest
from gpis_grasp.objects import (
    PACKAGED_PARTS,
    MeshObject,
    _closest_on_triangles,
    convex_decomposition,
    decomposition_key,
)
from gpis_grasp.scene import TABLE_TOP_Z, Placement

trimesh = pytest.importorskip("trimesh")

YAWED = Placement(0.52, -0.07, 0.7)


def _notched_box() -> MeshObject:
    """A box 8 x 6 x 10 cm ([0, 8] x [0, 6] x [0, 10] cm) with a slot 2 cm wide and 4 cm deep
    cut through it from the top ([3, 5] x [0, 6] x [6, 10] cm): a U seen along y. The object
    frame is that box's corner frame, in metres."""
    # the U in the x-z plane, counter-clockwise, and a triangulation of it
    u = 0.01 * np.array([[0, 0], [8, 0], [8, 10], [5, 10], [5, 6], [3, 6], [3, 10], [0, 10]])
    tri = np.array([[0, 1, 4], [0, 4, 5], [1, 2, 3], [1, 3, 4], [0, 5, 6], [0, 6, 7]])
    mesh = trimesh.creation.extrude_triangulation(u, tri, 0.06)  # along z: (x, z_U, y)
    # (x, z_U, y) -> (x, y, z_U): y = extrusion, z = the U's second axis; a reflection, so the
    # faces turn over
    v = np.asarray(mesh.vertices)[:, [0, 2, 1]]
    f = np.asarray(mesh.faces)[:, ::-1]
    return MeshObject("notched box", v, f)


def _local_to_world(obj: MeshObject, placement: Placement, local: np.ndarray) -> np.ndarray:
    T = obj.world_pose(placement)
    return np.asarray(local, dtype=float) @ T[:3, :3].T + T[:3, 3]


def test_signed_distance_of_a_notched_box_against_a_hand_calculation() -> None:
    obj = _notched_box()
    cm = 0.01
    points = cm * np.array(
        [
            [4, 3, 8],  # in the slot: 1 cm from both walls (the hull says 2 cm inside)
            [4, 3, 6.5],  # in the slot, 5 mm above its floor
            [4, 3, 5],  # in the solid under the slot: 1 cm below the slot's floor
            [1.5, 3, 8],  # in the left prong: 1.5 cm from its two sides
            [4, 3, 12],  # above the slot: to the prongs' inner top edges, hypot(1, 2) cm
            [9, 3, 8],  # beside the right face: 1 cm
            [3, 3, 6],  # the slot's inner corner, on the surface
            [7, 5, 1],  # in the solid, 1 cm from three faces
            [4, 7, 8],  # off the back face, level with the slot: to the slot's edges x = 3, 5
        ]
    )
    expected = cm * np.array([1, 0.5, -1, -1.5, np.sqrt(5), 1, 0, -1, np.sqrt(2)])
    d = obj.signed_distance(_local_to_world(obj, YAWED, points), YAWED)
    np.testing.assert_allclose(d, expected, atol=1e-12)


def test_signed_distance_matches_brute_force_and_the_winding_number() -> None:
    from gpis_grasp.experiments.meshes import winding_number

    obj = _notched_box()
    rng = np.random.default_rng(1058390)
    local = rng.uniform([-0.02, -0.02, -0.02], [0.10, 0.08, 0.12], size=(400, 3))
    d = obj.signed_distance(_local_to_world(obj, YAWED, local), YAWED)
    v, f = obj.vertices, obj.faces
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    n = len(f)
    q, _ = _closest_on_triangles(
        np.repeat(local, n, axis=0), np.tile(a, (400, 1)), np.tile(b - a, (400, 1)),
        np.tile(c - a, (400, 1)),
    )  # fmt: skip
    brute = np.linalg.norm(q - np.repeat(local, n, axis=0), axis=1).reshape(400, n).min(axis=1)
    np.testing.assert_allclose(np.abs(d), brute, atol=1e-12)
    inside = winding_number(trimesh.Trimesh(v, f, process=False), local) > 0.5
    assert inside.sum() > 50 and (~inside).sum() > 50
    np.testing.assert_array_equal(d < 0, inside)


def test_signed_distance_refuses_open_and_inward_meshes() -> None:
    box = trimesh.creation.box(extents=(0.05, 0.05, 0.05))
    open_box = MeshObject("open box", box.vertices, box.faces[:-1])  # the hole has 3 edges
    with pytest.raises(ValueError, match="'open box' is not watertight: 3 of its 18 edges"):
        open_box.signed_distance(np.zeros((1, 3)), YAWED)
    inward = MeshObject("inward box", box.vertices, box.faces[:, ::-1])
    with pytest.raises(ValueError, match="'inward box' has inward-facing triangles"):
        inward.signed_distance(np.zeros((1, 3)), YAWED)
    mixed = box.faces.copy()
    mixed[0] = mixed[0, ::-1]
    with pytest.raises(ValueError, match="inconsistently oriented"):
        MeshObject("mixed", box.vertices, mixed).signed_distance(np.zeros((1, 3)), YAWED)


@pytest.mark.parametrize(
    ("parts", "match"),
    [
        ([], "parts is empty"),
        (np.zeros((8, 3)), "parts must be a list"),
        ([np.zeros((3, 3))], r"parts\[0\] must be \(k, 3\) with k >= 4"),
        ([np.eye(4, 3), np.full((4, 3), np.nan)], r"parts\[1\] has non-finite"),
        ([np.c_[np.random.default_rng(1).uniform(size=(6, 2)), np.zeros(6)]], "flat"),
    ],
)
def test_bad_parts_raise_value_error(parts, match: str) -> None:
    box = trimesh.creation.box(extents=(0.05, 0.05, 0.05))
    with pytest.raises(ValueError, match=match):
        MeshObject("box", box.vertices, box.faces, parts=parts)


def _inside_parts(parts: list[np.ndarray], points: np.ndarray) -> np.ndarray:
    from scipy.spatial import ConvexHull

    inside = np.zeros(len(points), dtype=bool)
    for p in parts:
        eq = ConvexHull(p).equations
        inside |= (points @ eq[:, :3].T + eq[:, 3] <= 0).all(axis=1)
    return inside


@pytest.fixture(scope="module")
def concave() -> dict[str, MeshObject]:
    from gpis_grasp.experiments.meshes import CONCAVE_OBJECTS, concave_objects

    objects = concave_objects()
    assert {"cup", "bracket", "ring"} <= set(objects) <= set(CONCAVE_OBJECTS)
    return objects


def test_every_concave_object_has_stored_parts(concave) -> None:
    # stored with the package, so neither a test nor an experiment runs coacd
    for obj in concave.values():
        key = decomposition_key(obj.vertices, obj.faces)
        assert (PACKAGED_PARTS / f"{key}.npz").is_file(), obj.name
        assert obj.describe()["parts"] == len(obj.parts) >= 2


def test_parts_fill_the_mesh_and_leave_its_hollows(concave) -> None:
    # On a grid of cell centres over each object's box: the union of the parts against the
    # mesh's inside (exact signed distance); the single hull for comparison.
    for name, obj in concave.items():
        lo, hi = obj.vertices.min(axis=0), obj.vertices.max(axis=0)
        axes = [lo[k] + (np.arange(24) + 0.5) * (hi[k] - lo[k]) / 24 for k in range(3)]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        pl = Placement(0.0, 0.0)
        inside = obj.signed_distance(grid + obj.centre(pl), pl) < 0
        parts = _inside_parts(obj.parts, grid)
        hull = _inside_parts([obj.vertices], grid)
        iou = np.count_nonzero(inside & parts) / np.count_nonzero(inside | parts)
        assert iou > 0.9, (name, iou)
        assert abs(parts.sum() / inside.sum() - 1) < 0.1, name
        assert hull.sum() > 1.25 * inside.sum(), name  # each is far from convex
    # the cup's hollow: 2 cm above its floor on the axis, inside the hull, outside every part
    cup = concave["cup"]
    p = np.array([[0.0, 0.0, cup.bottom + 0.026]])
    assert _inside_parts([cup.vertices], p)[0] and not _inside_parts(cup.parts, p)[0]


def test_decomposition_is_computed_once_then_read_from_the_cache(tmp_path) -> None:
    pytest.importorskip("coacd")
    from gpis_grasp.experiments.meshes import concave_meshes

    obj = MeshObject.from_trimesh(concave_meshes(["bracket"])["bracket"], "bracket")
    v = obj.vertices + [0.001, 0.0, 0.0]  # another mesh than the stored one
    parts = convex_decomposition(v, obj.faces, cache_dir=tmp_path)
    key = decomposition_key(v, obj.faces)
    assert [p.name for p in tmp_path.iterdir()] == [f"{key}.npz"]
    # an L is two boxes: the parts' volumes add up to the mesh's (0.18 l)
    from scipy.spatial import ConvexHull

    assert sum(ConvexHull(p).volume for p in parts) == pytest.approx(180e-6, rel=0.02)
    again = convex_decomposition(v, obj.faces, cache_dir=tmp_path)
    assert len(again) == len(parts)
    for p, q in zip(parts, again):
        np.testing.assert_array_equal(p, q)
    with pytest.raises(ValueError, match="convex_decomposition.threshold must be positive"):
        convex_decomposition(v, obj.faces, threshold=0.0, cache_dir=tmp_path)


def test_a_cup_of_parts_rests_on_the_table_and_its_hollow_is_empty(concave) -> None:
    from gpis_grasp.sim import build_scene

    cup = concave["cup"]
    pl = Placement(0.5, 0.05, 0.3)
    sc = build_scene(cup, pl, settle_steps=300)
    T = sc.object_pose()
    np.testing.assert_allclose(T[:3, 3], cup.centre(pl), atol=2e-3)  # stands where placed
    assert T[2, 2] > np.cos(0.02)  # upright
    # a ray down the cup's axis ends on its floor (6 mm thick), not on the rim's hull
    top = TABLE_TOP_Z + cup.height
    hit = sc.sim.ray_cast(np.array([[pl.x, pl.y, top + 0.05]]), np.array([[pl.x, pl.y, 0.5]]))
    assert hit["hit"][0] and hit["body"][0] == sc.body
    assert hit["world_p"][0, 2] == pytest.approx(TABLE_TOP_Z + 0.006, abs=3e-3)


def test_scaled_scales_the_parts_with_the_mesh(concave) -> None:
    from gpis_grasp.objects import scaled

    cup = concave["cup"]
    big = scaled(cup, 1.1)
    assert big.mass == pytest.approx(cup.mass * 1.1**3)
    assert len(big.parts) == len(cup.parts)
    for p, q in zip(cup.parts, big.parts):
        np.testing.assert_allclose(q, 1.1 * p, rtol=1e-15)
    # the distance scales too: 1.1 times the cup's at 1.1 times the point
    pl = Placement(0.0, 0.0)
    local = np.array([[0.0, 0.0, 0.01], [0.05, 0.0, 0.0], [0.0, 0.034, 0.02]])
    d = cup.signed_distance(local + cup.centre(pl), pl)
    np.testing.assert_allclose(
        big.signed_distance(1.1 * local + big.centre(pl), pl), 1.1 * d, atol=1e-12
    )
