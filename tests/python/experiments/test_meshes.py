"""The real-mesh study: winding number and Chamfer distance against known answers, the study's
formats and exported estimates, meshes shipped in a package."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from gpis_grasp.experiments import meshes
from gpis_grasp.experiments.runner import rng_for


def test_winding_number_and_chamfer() -> None:
    import trimesh

    box = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    q = np.array([[0.0, 0.0, 0.0], [0.4, -0.3, 0.2], [0.6, 0.0, 0.0], [2.0, 2.0, 2.0]])
    np.testing.assert_allclose(meshes.winding_number(box, q), [1, 1, 0, 0], atol=1e-9)
    a = rng_for(1, "c").uniform(size=(50, 3))
    assert meshes.chamfer_distance(a, a) == 0.0
    np.testing.assert_allclose(meshes.chamfer_distance(a, a + [1e-3, 0, 0]), 1e-3, rtol=1e-9)


def test_mesh_study_loads_formats_and_exports_estimates(tmp_path: Path) -> None:
    res = meshes.run_mesh_study(
        tmp_path, resolution=16, counts=(10, 60), names=("ball", "box"), workers=0, progress=False
    )
    rows = {(r["mesh"], r["count"]): r for r in res["rows"]}
    assert set(rows) == {("ball", 10), ("ball", 60), ("box", 10), ("box", 60)}
    assert rows[("ball", 60)]["iou"] > rows[("ball", 10)]["iou"]
    assert rows[("ball", 60)]["chamfer"] < rows[("ball", 10)]["chamfer"]
    import trimesh

    for ext in ("ply", "obj"):
        est = trimesh.load(tmp_path / "estimates" / f"ball_060.{ext}", force="mesh")
        assert len(est.faces) > 0
    assert {p.suffix for p in (tmp_path / "source").iterdir()} == {".stl", ".ply", ".obj"}


def test_meshes_shipped_in_a_package_are_found(tmp_path: Path) -> None:
    pytest.importorskip("pybullet_data")
    sources = meshes.mesh_sources(tmp_path)
    assert {"bunny", "duck", "torus"} <= set(sources)
    bunny = meshes.load_mesh(sources["bunny"])
    assert bunny.is_watertight
    np.testing.assert_allclose(np.max(bunny.extents), 1.0, rtol=1e-12)


def _slab_entry(lo: np.ndarray, hi: np.ndarray, eye: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Distance along each ray (unit d (R, 3)) from eye (outside) to where it enters the box
    [lo, hi], inf for a miss: the slab method."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = (lo - eye) / d, (hi - eye) / d
    near = np.max(np.minimum(t1, t2), axis=1)
    far = np.min(np.maximum(t1, t2), axis=1)
    return np.where((near <= far) & (near > 0.0), near, np.inf)


def test_first_hits_equal_the_slab_method_on_a_box() -> None:
    import trimesh

    box = trimesh.creation.box(extents=(1.0, 0.6, 0.4))
    rng = rng_for(3, "first-hits")
    eye = np.array([1.5, -2.0, 1.0])
    aim = rng.uniform(-0.7, 0.7, size=(2000, 3))
    d = aim - eye
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    t, face, uv = meshes.first_hits(np.asarray(box.triangles), eye, d)
    ref = _slab_entry(-0.5 * box.extents, 0.5 * box.extents, eye, d)
    assert 200 < np.count_nonzero(np.isfinite(ref)) < 1900  # both hits and misses
    np.testing.assert_array_equal(np.isfinite(t), np.isfinite(ref))
    hit = np.isfinite(t)
    np.testing.assert_allclose(t[hit], ref[hit], rtol=0, atol=1e-12)
    assert np.all(face[~hit] == -1) and np.all(face[hit] >= 0)
    # the barycentric coordinates give the hit point on the face hit
    tri = np.asarray(box.triangles)[face[hit]]
    w = np.column_stack([1.0 - uv[hit].sum(axis=1), uv[hit]])
    p = np.einsum("nk,nkd->nd", w, tri)
    np.testing.assert_allclose(p, eye + t[hit, None] * d[hit], atol=1e-12)
    with pytest.raises(ValueError, match="directions"):
        meshes.first_hits(np.asarray(box.triangles), eye, np.array([[1.0, 0, 0], [-1.0, 0, 0]]))


def _two_touching_boxes_with_a_cavity() -> object:
    """Two closed unit cubes that share the face x = 0 (as a convex decomposition's parts do),
    the first hollowed by a closed inner box turned inside out."""
    import trimesh

    a = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    a.apply_translation((-0.5, 0.0, 0.0))
    b = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    b.apply_translation((0.5, 0.0, 0.0))
    cavity = trimesh.creation.box(extents=(0.4, 0.4, 0.4))
    cavity.apply_translation((-0.5, 0.0, 0.0))
    cavity.invert()
    return trimesh.util.concatenate([a, b, cavity])


def test_a_scan_sees_only_the_outside_with_outward_normals() -> None:
    mesh = _two_touching_boxes_with_a_cavity()
    n = 3000
    scan = meshes.scan_surface(mesh, n, rng_for(4, "scan"), views=12)
    p, nrm = scan.points, scan.normals
    assert p.shape == nrm.shape == scan.rays.shape == scan.eyes.shape == (n, 3)
    # on the outer walls of [-1, 1] x [-0.5, 0.5]^2: each point on one of them, within it
    half = np.array([1.0, 0.5, 0.5])
    gap = np.abs(np.abs(p) - half)
    assert np.all(np.min(gap, axis=1) < 1e-12)
    assert np.all(np.abs(p) <= half + 1e-12)
    # none on the shared wall x = 0 nor on the cavity's walls, which no ray reaches from outside
    assert not np.any((np.abs(p[:, 0]) < 1e-9) & np.all(np.abs(p[:, 1:]) < 0.5 - 1e-9, axis=1))
    assert not np.any(np.all(np.abs(p - [-0.5, 0.0, 0.0]) <= 0.2 + 1e-9, axis=1))
    # normals: the wall's outward unit normal; just outside along it is outside the solid
    axis = np.argmin(gap, axis=1)
    want = np.zeros((n, 3))
    want[np.arange(n), axis] = np.sign(p[np.arange(n), axis])
    np.testing.assert_allclose(nrm, want, atol=1e-12)
    outside = meshes.winding_number(mesh, p + 1e-3 * nrm)
    inside = meshes.winding_number(mesh, p - 1e-3 * nrm)
    np.testing.assert_allclose(outside, 0.0, atol=1e-6)
    np.testing.assert_allclose(inside, 1.0, atol=1e-6)
    # each point is where its ray from its viewpoint first meets the mesh
    np.testing.assert_allclose(np.linalg.norm(scan.rays, axis=1), 1.0, rtol=1e-12)
    assert np.all(np.sum(nrm * scan.rays, axis=1) < 0.0)
    along = np.einsum("nd,nd->n", p - scan.eyes, scan.rays)
    np.testing.assert_allclose(scan.eyes + along[:, None] * scan.rays, p, atol=1e-12)
    # every viewpoint sees part of it, and the walls all round are covered
    assert len(np.unique(scan.eyes, axis=0)) == 12
    assert set(zip(axis, np.sign(p[np.arange(n), axis]))) == {
        (k, s) for k in range(3) for s in (-1.0, 1.0)
    }


def test_a_scan_is_fixed_by_its_seed_and_checks_its_arguments() -> None:
    import trimesh

    ball = trimesh.creation.icosphere(subdivisions=2)
    one = meshes.scan_surface(ball, 500, rng_for(5, "scan"), views=8)
    two = meshes.scan_surface(ball, 500, rng_for(5, "scan"), views=8)
    other = meshes.scan_surface(ball, 500, rng_for(6, "scan"), views=8)
    np.testing.assert_array_equal(one.points, two.points)
    np.testing.assert_array_equal(one.normals, two.normals)
    assert not np.array_equal(one.points, other.points)
    # corner normals blended at the hit: a sphere's radial direction, to the facets' accuracy
    corner = np.asarray(ball.vertex_normals)[ball.faces]
    smooth = meshes.scan_surface(ball, 500, rng_for(5, "scan"), views=8, corner_normals=corner)
    np.testing.assert_array_equal(smooth.points, one.points)
    radial = smooth.points / np.linalg.norm(smooth.points, axis=1, keepdims=True)
    assert np.min(np.sum(smooth.normals * radial, axis=1)) > 0.999
    dirs = meshes.scan_viewpoints(20, rng_for(5, "views"))
    np.testing.assert_allclose(np.linalg.norm(dirs, axis=1), 1.0, rtol=1e-12)
    assert np.linalg.norm(dirs.mean(axis=0)) < 0.05  # spread all round
    for kwargs, match in (
        (dict(n=0), "n must"),
        (dict(views=0), "views must"),
        (dict(distance=0.5), "bounding sphere"),
        (dict(distance=-1.0), "distance must be positive"),
    ):
        args = dict(n=10, views=4, distance=3.0) | kwargs
        with pytest.raises(ValueError, match=match):
            meshes.scan_surface(ball, rng=rng_for(5, "scan"), **args)
