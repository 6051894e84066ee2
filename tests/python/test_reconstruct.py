"""``gpis-grasp reconstruct``: cloud readers, normal estimation, the command end to end and its
refusals of bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from gpis_grasp.cli import main
from gpis_grasp.reconstruct import (
    Cloud,
    _ply_vertex_property,
    estimate_normals,
    read_cloud,
    write_cloud,
)

RADIUS = 0.05


def _sphere(n: int, seed: int = 1058390) -> tuple[np.ndarray, np.ndarray]:
    """n points on a sphere of RADIUS about (0.1, -0.2, 0.3), and their outward normals."""
    rng = np.random.default_rng(seed)
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return np.array([0.1, -0.2, 0.3]) + RADIUS * u, u


def _files(directory: Path) -> set[str]:
    return {p.name for p in directory.iterdir()}


@pytest.mark.parametrize(
    ("name", "binary", "with_normals", "with_noise"),
    [
        ("c.ply", True, True, True),
        ("c.ply", False, True, True),
        ("c.ply", True, False, False),
        ("c.pcd", True, True, False),
        ("c.pcd", False, True, True),
        ("c.pcd", False, False, False),
        ("c.xyz", False, False, False),
        ("c.txt", False, True, True),
        ("c.npy", False, True, False),
        ("c.npy", False, False, False),
    ],
)
def test_readers_round_trip(
    tmp_path: Path, name: str, binary: bool, with_normals: bool, with_noise: bool
) -> None:
    pts, nrm = _sphere(40)
    noise = np.linspace(1e-4, 2e-3, 40)
    cloud = Cloud(pts, nrm if with_normals else None, noise if with_noise else None)
    write_cloud(tmp_path / name, cloud, binary=binary)
    back = read_cloud(tmp_path / name)
    # Written with 17 significant digits or as doubles: exact.
    np.testing.assert_array_equal(back.points, pts)
    assert (back.normals is None) == (not with_normals)
    assert (back.noise is None) == (not with_noise)
    if with_normals:
        np.testing.assert_array_equal(back.normals, nrm)
    if with_noise:
        np.testing.assert_array_equal(back.noise, noise)


def test_ply_reader_reads_float_vertices_before_faces(tmp_path: Path) -> None:
    """A mesh PLY as other tools write it: float vertices, extra properties, a face list."""
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype="<f4")
    head = (
        "ply\nformat binary_little_endian 1.0\ncomment made by hand\nelement vertex 4\n"
        "property float x\nproperty float y\nproperty float z\nproperty uchar red\n"
        "element face 1\nproperty list uchar int vertex_indices\nend_header\n"
    )
    rec = np.zeros(4, dtype=[("p", "<f4", (3,)), ("r", "u1")])
    rec["p"], rec["r"] = v, 7
    face = np.array([3, 0, 0, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0], dtype="u1").tobytes()
    path = tmp_path / "m.ply"
    path.write_bytes(head.encode() + rec.tobytes() + face)
    assert _ply_vertex_property(path, "red").tolist() == [7.0] * 4
    np.testing.assert_array_equal(_ply_vertex_property(path, "z"), v[:, 2])


def test_estimated_normals_point_out_of_a_sphere() -> None:
    pts, true = _sphere(800)
    n = estimate_normals(pts)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, rtol=1e-12)
    cos = np.einsum("ij,ij->i", n, true)
    assert np.degrees(np.arccos(np.clip(cos.min(), -1, 1))) < 20.0


def test_estimated_normals_follow_a_torus_round_its_hole() -> None:
    """On a torus's inner side the outward normal points towards the centroid: orienting "away
    from the centroid" flips it there; propagation along the spanning tree does not."""
    rng = np.random.default_rng(1058390)
    big, small = 0.05, 0.02
    u, v = rng.uniform(0.0, 2.0 * np.pi, size=(2, 3000))
    ring = np.stack([np.cos(u), np.sin(u), np.zeros_like(u)], axis=1)
    true = np.cos(v)[:, None] * ring + np.sin(v)[:, None] * np.array([0.0, 0.0, 1.0])
    pts = big * ring + small * true
    inner = np.einsum("ij,ij->i", true, pts - pts.mean(axis=0)) < 0.0
    assert inner.mean() > 0.2  # where the centroid rule would be wrong
    n = estimate_normals(pts)
    cos = np.einsum("ij,ij->i", n, true)
    assert cos.min() > np.cos(np.radians(20.0))


def test_command_end_to_end_on_a_sphere(tmp_path: Path, capsys) -> None:
    import trimesh

    pts, _ = _sphere(500)
    cloud = tmp_path / "sphere.xyz"
    write_cloud(cloud, Cloud(pts))
    mesh = tmp_path / "sphere.ply"
    assert (
        main(["reconstruct", str(cloud), "-o", str(mesh), "--resolution", "40", "--no-progress"])
        == 0
    )
    assert "watertight" in capsys.readouterr().out
    m = trimesh.load(mesh)
    assert m.is_watertight
    r = np.linalg.norm(m.vertices - np.array([0.1, -0.2, 0.3]), axis=1)
    # Marching cubes on voxels of 0.12 radius cuts chords about 1e-3 R inside; the fit is to
    # exact points: within 2 mm.
    assert np.abs(r - RADIUS).max() < 2e-3
    std = _ply_vertex_property(mesh, "std")
    assert std.shape == (len(m.vertices),)
    assert np.all(np.isfinite(std)) and np.all(std >= 0.0)
    assert (tmp_path / "sphere.png").stat().st_size > 0
    assert _files(tmp_path) == {"sphere.xyz", "sphere.ply", "sphere.png"}  # no temporaries


def test_command_writes_obj_with_a_std_sidecar(tmp_path: Path) -> None:
    import trimesh

    pts, nrm = _sphere(200)
    write_cloud(tmp_path / "s.npy", Cloud(pts, nrm))
    out = tmp_path / "s.obj"
    preview = tmp_path / "view.png"
    argv = ["reconstruct", str(tmp_path / "s.npy"), "-o", str(out), "--resolution", "24"]
    assert main([*argv, "--preview", str(preview), "--no-progress"]) == 0
    m = trimesh.load(out)
    std = np.load(tmp_path / "s.obj.std.npy")
    assert m.is_watertight and std.shape == (len(m.vertices),) and np.all(std >= 0.0)
    assert preview.exists() and not (tmp_path / "s.png").exists()


def _bad(tmp_path: Path, capsys, cloud: str, out: str = "out.ply") -> str:
    before = _files(tmp_path)
    code = main(["reconstruct", str(tmp_path / cloud), "-o", str(tmp_path / out), "--no-progress"])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1
    assert _files(tmp_path) == before  # nothing written, not even a temporary file
    return err


def test_nan_rows_are_refused_with_their_count(tmp_path: Path, capsys) -> None:
    pts, _ = _sphere(50)
    pts[[3, 17, 20]] = np.nan
    write_cloud(tmp_path / "nan.xyz", Cloud(pts))
    err = _bad(tmp_path, capsys, "nan.xyz")
    assert "nan.xyz" in err and "3 of 50 rows hold NaN" in err


def test_unknown_extensions_are_refused(tmp_path: Path, capsys) -> None:
    pts, _ = _sphere(50)
    write_cloud(tmp_path / "c.xyz", Cloud(pts))
    (tmp_path / "c.las").write_bytes(b"LASF")
    err = _bad(tmp_path, capsys, "c.las")
    assert "c.las" in err and "unknown point-cloud extension" in err
    err = _bad(tmp_path, capsys, "c.xyz", out="mesh.stl")
    assert "mesh.stl" in err and "unknown mesh extension" in err


def test_missing_file_is_refused(tmp_path: Path, capsys) -> None:
    err = _bad(tmp_path, capsys, "nowhere.ply")
    assert "nowhere.ply" in err and "no such file" in err


def test_too_few_points_and_bad_normals_are_refused(tmp_path: Path, capsys) -> None:
    pts, nrm = _sphere(9)
    write_cloud(tmp_path / "few.ply", Cloud(pts))
    assert "9 points" in _bad(tmp_path, capsys, "few.ply")
    np.save(tmp_path / "five.npy", np.hstack([pts, nrm[:, :2]]))
    err = _bad(tmp_path, capsys, "five.npy")
    assert "five.npy" in err and "(9, 5)" in err
    pts, nrm = _sphere(30)
    nrm[4] = 0.0
    write_cloud(tmp_path / "zero.pcd", Cloud(pts, nrm))
    assert "1 normals have zero length" in _bad(tmp_path, capsys, "zero.pcd")
    head = "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
    head += "property float z\nproperty float nx\nend_header\n0 0 0 1\n"
    (tmp_path / "half.ply").write_text(head)
    assert "normals need three components" in _bad(tmp_path, capsys, "half.ply")


def test_grid_chunks_on_dask_equal_the_in_process_evaluation() -> None:
    """The fitted potential survives pickling (as it is sent to workers) and a Dask client
    returns the chunks in order."""
    import pickle

    from distributed import Client, LocalCluster
    from gpis_grasp.fit import fit_shape
    from gpis_grasp.reconstruct import CHUNK, _evaluate

    pts, nrm = _sphere(100)
    gp = fit_shape(pts, nrm)
    copy = pickle.loads(pickle.dumps(gp))
    rng = np.random.default_rng(5)
    queries = pts.mean(axis=0) + rng.uniform(-0.08, 0.08, size=(2 * CHUNK + 17, 3))
    here = _evaluate(gp, queries, False, None, "grid", False)
    np.testing.assert_array_equal(_evaluate(copy, queries, False, None, "grid", False), here)
    with (
        LocalCluster(
            n_workers=1, threads_per_worker=2, processes=False, dashboard_address=":0"
        ) as cluster,
        Client(cluster) as client,
    ):
        there = _evaluate(gp, queries, False, client, "grid", False)
    np.testing.assert_array_equal(there, here)


def test_malformed_files_are_refused_naming_them(tmp_path: Path, capsys) -> None:
    (tmp_path / "bad.ply").write_text("ply\nformat ascii 1.0\nelement vertex many\nend_header\n")
    assert "bad.ply: malformed PLY file" in _bad(tmp_path, capsys, "bad.ply")
    (tmp_path / "bad.npy").write_bytes(b"\x93NUMPY")
    assert "bad.npy" in _bad(tmp_path, capsys, "bad.npy")
    (tmp_path / "bad.txt").write_text("1 2 3\n4 5 six\n" * 10)
    assert "bad.txt: not a table of numbers" in _bad(tmp_path, capsys, "bad.txt")
    pts, nrm = _sphere(30)
    write_cloud(tmp_path / "short.pcd", Cloud(pts, nrm))
    data = (tmp_path / "short.pcd").read_bytes()
    (tmp_path / "short.pcd").write_bytes(data[:-100])
    assert "short.pcd: PCD file ends early" in _bad(tmp_path, capsys, "short.pcd")


def test_tiled_method_writes_the_sparse_methods_mesh(tmp_path: Path) -> None:
    """--method tiled evaluates the grid and the std tile by tile: the same mesh and std as the
    sparse GP of all points."""
    import trimesh

    pts, nrm = _sphere(1500)
    write_cloud(tmp_path / "s.npy", Cloud(pts, nrm))
    for method in ("sparse", "tiled"):
        assert (
            main(
                [
                    "reconstruct",
                    str(tmp_path / "s.npy"),
                    "-o",
                    str(tmp_path / f"{method}.ply"),
                    "--method",
                    method,
                    "--resolution",
                    "24",
                    "--no-progress",
                ]
            )
            == 0
        )
    a, b = (trimesh.load(tmp_path / f"{m}.ply") for m in ("sparse", "tiled"))
    np.testing.assert_array_equal(a.vertices, b.vertices)
    np.testing.assert_allclose(
        _ply_vertex_property(tmp_path / "tiled.ply", "std"),
        _ply_vertex_property(tmp_path / "sparse.ply", "std"),
        rtol=1e-12,
    )
