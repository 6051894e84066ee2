"""The objects: exact signed distances against hand calculations, bounds, surface samples against
the distance's gradient, the analytic potentials on the surface, meshes, bad dimensions."""

from __future__ import annotations

import math

import numpy as np
import pytest
from gpis_grasp.objects import (
    OBJECTS,
    PRIMITIVES,
    Ball,
    Box,
    Can,
    MeshObject,
    Primitive,
    resolve_object,
)
from gpis_grasp.scene import TABLE_TOP_Z, Placement

# Every primitive at a yawed placement, and a convex mesh (an icosphere: its hull is itself).
YAWED = Placement(0.52, -0.07, 0.7)


def _mesh_objects() -> list[MeshObject]:
    trimesh = pytest.importorskip("trimesh")
    return [
        MeshObject.from_trimesh(trimesh.creation.icosphere(2, 0.04), "icosphere"),
        MeshObject.from_trimesh(trimesh.creation.box(extents=(0.08, 0.05, 0.1)), "box mesh"),
    ]


def _all_objects() -> list:
    return [*OBJECTS.values(), Box((0.10, 0.04, 0.06)), Can(0.03, 0.10), *_mesh_objects()]


def _ids(obj) -> str:
    return f"{obj.name}{getattr(obj, 'dims', '')}"


def _at(obj, placement: Placement, local: np.ndarray) -> np.ndarray:
    """World points (N, 3) of object-frame points (N, 3) at the placement."""
    T = obj.world_pose(placement)
    return np.asarray(local, dtype=float) @ T[:3, :3].T + T[:3, 3]


# ---- signed distance against hand calculations ----
def test_ball_signed_distance() -> None:
    ball, pl = Ball(0.045), Placement(0.5, 0.0, 2.0)
    c = ball.centre(pl)
    np.testing.assert_allclose(c, [0.5, 0.0, TABLE_TOP_Z + 0.045])
    p = c + np.array([[0.03, 0.04, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, -0.02]])
    # |p - c| - r: 0.05 - 0.045, the centre at -r, 2 cm below it -(0.045 - 0.02)
    np.testing.assert_allclose(ball.signed_distance(p, pl), [0.005, -0.045, -0.025], atol=1e-15)


def test_can_signed_distance_and_yaw_symmetry() -> None:
    can = Can(0.03, 0.10)
    pl = Placement(0.4, -0.1, 1.0)
    c = can.centre(pl)
    np.testing.assert_allclose(c[2], TABLE_TOP_Z + 0.05)
    a = 0.3
    p = c + np.array(
        [
            [0.05 * math.cos(a), 0.05 * math.sin(a), 0.0],  # beside the side: 0.05 - r
            [0.01, 0.0, 0.08],  # above the top cap: 0.08 - h / 2
            [0.06, 0.0, 0.09],  # off the rim: hypot(0.06 - r, 0.09 - h / 2)
            [0.0, 0.0, 0.0],  # the centre: -min(r, h / 2)
            [0.0, 0.0, 0.04],  # inside, 1 cm below the top cap
            [0.0, 0.025, -0.02],  # inside, 5 mm from the side
        ]
    )
    expected = [0.02, 0.03, 0.05, -0.03, -0.01, -0.005]
    np.testing.assert_allclose(can.signed_distance(p, pl), expected, atol=1e-15)
    # an upright cylinder turned about its axis is the same cylinder
    np.testing.assert_allclose(
        can.signed_distance(p, Placement(pl.x, pl.y, 0.0)), expected, atol=1e-15
    )


def test_box_signed_distance_with_yaw() -> None:
    box = Box((0.10, 0.04, 0.06))
    pl = Placement(0.5, 0.1, math.pi / 2)  # the box's x along world y, its y along world -x
    c = box.centre(pl)
    np.testing.assert_allclose(c, [0.5, 0.1, TABLE_TOP_Z + 0.03])
    p = c + np.array(
        [
            [0.0, 0.06, 0.0],  # local x 0.06: 0.06 - 0.05
            [0.03, 0.0, 0.0],  # local y -0.03: 0.03 - 0.02
            [0.0, 0.0, 0.05],  # local z 0.05: 0.05 - 0.03
            [0.05, 0.09, 0.15],  # off a corner: excesses (0.04, 0.03, 0.12)
            [0.0, 0.08, 0.07],  # off an edge: excesses (0.03, -, 0.04)
            [0.0, 0.0, 0.0],  # the centre: -(smallest half extent)
            [0.0, 0.045, 0.0],  # inside, 5 mm from the local +x face
        ]
    )
    expected = [0.01, 0.01, 0.02, 0.13, 0.05, -0.02, -0.005]
    np.testing.assert_allclose(box.signed_distance(p, pl), expected, atol=1e-15)
    # without the yaw the first point is 4 cm out and the second 2 cm inside (their axes swap)
    np.testing.assert_allclose(
        box.signed_distance(p[:2], Placement(pl.x, pl.y)), [0.04, -0.02], atol=1e-15
    )
    # a yaw without the quarter turn's symmetry: 6 cm along the box's x turned by 30 degrees is
    # 1 cm out; with the box turned the other way the point is at 60 degrees in its frame:
    # 3 cm along x (inside the slab), 5.2 cm along y (3.2 cm beyond the face)
    a = math.pi / 6
    pl = Placement(0.5, 0.1, a)
    p = box.centre(pl) + 0.06 * np.array([[math.cos(a), math.sin(a), 0.0]])
    np.testing.assert_allclose(box.signed_distance(p, pl), [0.01], atol=1e-15)
    wrong_way = 0.06 * math.sin(2 * a) - 0.02
    np.testing.assert_allclose(
        box.signed_distance(p, Placement(0.5, 0.1, -a)), [wrong_way], atol=1e-15
    )


def test_mesh_signed_distance_is_the_box_distance() -> None:
    trimesh = pytest.importorskip("trimesh")
    size = (0.08, 0.05, 0.1)
    mesh = MeshObject.from_trimesh(trimesh.creation.box(extents=size), "box mesh")
    box = Box(size)
    np.testing.assert_allclose(mesh.height, 0.1, atol=1e-15)
    np.testing.assert_allclose(mesh.bottom, -0.05, atol=1e-15)
    np.testing.assert_allclose(mesh.centre(YAWED), box.centre(YAWED), atol=1e-15)
    rng = np.random.default_rng(1058390)
    local = rng.uniform(-0.1, 0.1, size=(2000, 3))
    p = _at(box, YAWED, local)
    # inside, off faces, off edges and off corners alike (concave meshes: test_mesh_objects.py)
    out = np.abs(local) > 0.5 * np.asarray(size)
    assert (out.sum(axis=1) == 0).sum() > 50 and (out.sum(axis=1) >= 2).sum() > 200
    np.testing.assert_allclose(
        mesh.signed_distance(p, YAWED), box.signed_distance(p, YAWED), atol=1e-12
    )


# ---- bounds, surface samples, potentials, meshes ----
@pytest.mark.parametrize("obj", _all_objects(), ids=_ids)
@pytest.mark.parametrize("yaw", [0.0, 0.7, 2.5])
def test_bounds_contain_the_surface(obj, yaw: float) -> None:
    pl = Placement(0.45, 0.05, yaw)
    pts, _ = obj.sample_surface(pl, 500, np.random.default_rng(1058390))
    v, _ = obj.mesh()
    pts = np.vstack([pts, _at(obj, pl, v)])
    lo, hi = obj.bounds(pl, margin=0.0)
    assert np.all(pts >= lo - 1e-12) and np.all(pts <= hi + 1e-12)
    lo2, hi2 = obj.bounds(pl, margin=0.03)
    np.testing.assert_allclose([lo - lo2, hi2 - hi], 0.03, atol=1e-15)
    assert lo[2] == pytest.approx(TABLE_TOP_Z, abs=1e-12)  # it stands on the table top


@pytest.mark.parametrize("obj", _all_objects(), ids=_ids)
def test_surface_samples_lie_on_the_surface_with_the_distance_gradient_as_normal(obj) -> None:
    pts, nrm = obj.sample_surface(YAWED, 300, np.random.default_rng(1058390))
    assert pts.shape == nrm.shape == (300, 3)
    # on the surface to rounding (coordinates ~1 m)
    np.testing.assert_allclose(obj.signed_distance(pts, YAWED), 0.0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(nrm, axis=1), 1.0, atol=1e-12)
    # Central differences of the distance: exact on flat faces, O(h^2 / r^2) on curved ones;
    # rounding ~1e-16 / h = 1e-10. A point within h of an edge would differ by O(1).
    h = 1e-6
    grad = np.stack(
        [
            (obj.signed_distance(pts + h * e, YAWED) - obj.signed_distance(pts - h * e, YAWED))
            / (2 * h)
            for e in np.eye(3)
        ],
        axis=1,
    )
    np.testing.assert_allclose(nrm, grad, atol=1e-6)


def test_surface_samples_are_uniform_by_area() -> None:
    # A box's faces get samples in proportion to their areas: 600 of 1000 on the two large faces
    # (binomial sd 15), none on an edge.
    box = Box((0.1, 0.05, 0.02))
    _, nrm = box.sample_surface(Placement(0.5, 0.0), 4000, np.random.default_rng(1058390))
    areas = np.array([0.05 * 0.02, 0.1 * 0.02, 0.1 * 0.05])
    share = np.array([np.mean(np.abs(nrm[:, k]) > 0.5) for k in range(3)])
    np.testing.assert_allclose(share, areas / areas.sum(), atol=0.03)
    # the two opposite faces of each pair equally often
    assert abs(np.mean(nrm[:, 2] > 0.5) - np.mean(nrm[:, 2] < -0.5)) < 0.04


@pytest.mark.parametrize("name", list(OBJECTS))
def test_potential_is_zero_on_the_surface_negative_inside_one_far(name: str) -> None:
    obj, pl = OBJECTS[name], Placement(0.45, -0.1, 0.5)
    pot = obj.potential(pl)
    pts, _ = obj.sample_surface(pl, 200, np.random.default_rng(1058390))
    f = pot.evaluate(pts).value
    # Exact on the sphere and on flat faces; corners are rounded by smoothing log 3 = 5.5 mm and
    # the profile's slope is 1 / scale = 10, so |f| <= 0.055 anywhere on the true surface.
    assert np.abs(f).max() < 0.06
    assert np.median(np.abs(f)) < 0.01  # most samples lie within a few roundings of an edge
    centre = obj.centre(pl)
    assert np.all(pot.evaluate(centre + 0.8 * (pts - centre)).value < 0)
    assert pot.evaluate(centre[None]).value[0] < -0.2
    assert pot.evaluate(centre[None] + 5.0).value[0] > 1 - 1e-9
    np.testing.assert_allclose(pot.centre, centre, atol=1e-15)


def test_potential_follows_the_yaw_of_a_box() -> None:
    box = Box((0.12, 0.04, 0.06))
    pl = Placement(0.5, 0.0, math.pi / 2)
    # 5 cm off the centre along world y is inside when the long side lies along y, not at yaw 0
    p = box.centre(pl)[None] + [0.0, 0.05, 0.0]
    assert box.potential(pl).evaluate(p).value[0] < 0.0
    assert box.potential(Placement(0.5, 0.0)).evaluate(p).value[0] > 0.0


def test_a_mesh_object_has_no_analytic_potential() -> None:
    (ico, _) = _mesh_objects()
    with pytest.raises(ValueError, match="mesh object has no analytic potential"):
        ico.potential(YAWED)


@pytest.mark.parametrize("obj", _all_objects(), ids=_ids)
def test_mesh_vertices_lie_on_the_surface_with_outward_faces(obj) -> None:
    v, f = obj.mesh(segments=16)
    assert v.ndim == 2 and v.shape[1] == 3 and f.ndim == 2 and f.shape[1] == 3
    assert f.min() >= 0 and f.max() < len(v)
    np.testing.assert_allclose(obj.signed_distance(_at(obj, YAWED, v), YAWED), 0.0, atol=1e-12)
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    n = np.cross(b - a, c - a)
    real = np.linalg.norm(n, axis=1) > 1e-12  # the UV sphere's pole rows are degenerate
    # convex shapes about their centre: every face's normal points away from it
    assert np.all(np.einsum("ij,ij->i", n[real], (a + b + c)[real] / 3) > 0)


def test_mesh_object_from_trimesh_is_centred_on_its_centre_of_mass() -> None:
    trimesh = pytest.importorskip("trimesh")
    mesh = trimesh.creation.capsule(height=0.06, radius=0.03, count=[12, 12])
    mesh.apply_translation([0.2, -0.1, 0.3])
    obj = MeshObject.from_trimesh(mesh, "capsule", scale=0.5, mass=0.1)
    assert obj.name == "capsule" and obj.mass == 0.1 and obj.primitive == "can"
    np.testing.assert_allclose(obj.vertices.mean(axis=0), 0.0, atol=1e-3)  # symmetric mesh
    np.testing.assert_allclose(obj.height, 0.5 * (0.06 + 2 * 0.03), atol=1e-12)
    np.testing.assert_allclose(obj.bottom, -0.5 * obj.height, atol=1e-12)
    assert obj.describe() == {"kind": "mesh", "name": "capsule", "vertices": len(obj.vertices)}


def test_world_pose_stands_the_object_on_the_table() -> None:
    for obj in _all_objects():
        T = obj.world_pose(YAWED)
        np.testing.assert_allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-15)
        np.testing.assert_allclose(T[:3, 3], obj.centre(YAWED), atol=1e-15)
        # the lowest vertex of the placed object is on the table top
        v, _ = obj.mesh()
        assert _at(obj, YAWED, v)[:, 2].min() == pytest.approx(TABLE_TOP_Z, abs=1e-12)


def test_describe_and_primitive_registry() -> None:
    assert Box((0.06, 0.06, 0.11), 0.15).describe() == {
        "kind": "box",
        "dims": [0.06, 0.06, 0.11],
        "mass": 0.15,
    }
    assert Can(0.035, 0.12).dims == (0.035, 0.12) and Ball(0.045).dims == (0.045,)
    for kind, shape in PRIMITIVES.items():
        assert shape.kind == kind and shape.primitive == kind and issubclass(shape, Primitive)
    assert {o.kind for o in OBJECTS.values()} == set(OBJECTS)


# ---- bad input ----
@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: Ball(0.0), "Ball.radius must be positive"),
        (lambda: Ball(-0.04), "Ball.radius must be positive"),
        (lambda: Ball(float("nan")), "Ball.radius must be positive and finite"),
        (lambda: Ball(0.04, mass=0.0), "Ball.mass must be positive"),
        (lambda: Can(0.03, 0.0), "Can.height must be positive"),
        (lambda: Can(float("inf"), 0.1), "Can.radius must be positive and finite"),
        (lambda: Box((0.1, 0.0, 0.1)), "Box.size_y must be positive"),
        (lambda: Box((0.1, 0.1, float("nan"))), "Box.size_z must be positive"),
        (lambda: Box((0.1, 0.1)), r"Box.size must have 3 entries"),
        (lambda: Box((0.1, 0.1, 0.1), mass=-1.0), "Box.mass must be positive"),
        (lambda: MeshObject("m", np.zeros((3, 3)), np.zeros((1, 3))), r"vertices must be \(V, 3\)"),
        (lambda: MeshObject("m", np.zeros((5, 2)), np.zeros((1, 3))), r"vertices must be \(V, 3\)"),
        (lambda: MeshObject("m", np.full((5, 3), np.nan), np.zeros((1, 3))), "non-finite"),
        (lambda: MeshObject("m", np.eye(4, 3), np.zeros((1, 3)), mass=0.0), "MeshObject.mass"),
    ],
)
def test_bad_dimensions_raise_value_error_naming_the_field(make, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        make()


def test_bad_sample_count_raises_value_error() -> None:
    for obj in _all_objects():
        with pytest.raises(ValueError, match="count must be >= 1"):
            obj.sample_surface(YAWED, 0, np.random.default_rng(1058390))


def test_missing_mesh_file_raises_file_not_found(tmp_path) -> None:
    pytest.importorskip("trimesh")
    with pytest.raises(FileNotFoundError, match="nope.obj"):
        MeshObject.load(tmp_path / "nope.obj")


def test_resolve_object() -> None:
    assert resolve_object("can") is OBJECTS["can"]
    box = Box((0.1, 0.1, 0.1))
    assert resolve_object(box) is box
    with pytest.raises(ValueError, match=r"unknown object 'teapot', expected one of \['ball'"):
        resolve_object("teapot")
    with pytest.raises(ValueError, match="unknown object 3"):
        resolve_object(3)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="unknown object"):
        resolve_object(Box)  # type: ignore[arg-type]  # the type, not an object


# ---- points refused by name ----
@pytest.mark.parametrize("name", sorted(OBJECTS))
@pytest.mark.parametrize(
    ("points", "match"),
    [
        (None, "points is None"),
        (np.zeros((2, 3), complex), "points holds complex numbers"),
        (np.zeros(3), r"points has shape \(3,\), expected \(N, 3\)"),
        (np.zeros((2, 2)), r"points has shape \(2, 2\)"),
        (np.array([[0.0, np.nan, 0.0]]), "non-finite"),
        (np.array([[1e151, 0.0, 0.0]]), "above 1e\\+150 m"),
    ],
)
def test_signed_distance_refuses_bad_points(name, points, match) -> None:
    with pytest.raises(ValueError, match=match):
        OBJECTS[name].signed_distance(points, YAWED)


def test_signed_distance_far_away_is_finite() -> None:
    # 1e150 m: the squared distance (1e300) is still a double
    d = OBJECTS["box"].signed_distance(np.array([[1e150, 0.0, 0.0], [0.0, 0.0, 0.0]]), YAWED)
    assert np.isfinite(d).all() and d[0] == pytest.approx(1e150, rel=1e-12)


@pytest.mark.parametrize("count", [2.5, None, True, "3"])
def test_sample_surface_refuses_a_count_that_is_not_an_integer(count) -> None:
    with pytest.raises(ValueError, match="count must be an integer"):
        OBJECTS["ball"].sample_surface(YAWED, count, np.random.default_rng(1058390))
