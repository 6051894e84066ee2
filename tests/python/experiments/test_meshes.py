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
