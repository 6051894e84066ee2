"""``gpis-grasp shape-demo``: touches on a random object's zero level set with its normals, and the
command's figure and summary."""

from __future__ import annotations

import json
from pathlib import Path

import gpis_grasp as gg
import numpy as np
from gpis_grasp.cli import main
from gpis_grasp.shape_demo import surface_touches

BOUNDS = np.array([[-1.0, -1.0], [1.0, 1.0]])


def test_surface_touches_lie_on_the_zero_level_set_with_the_normals() -> None:
    rng = np.random.default_rng(1058390)
    true = gg.sample_prior_shape(gg.SquaredExponential(0.35), BOUNDS, 20, rng)
    pts, nrm = surface_touches(true, 12, rng, BOUNDS)
    assert pts.shape == nrm.shape == (12, 2)
    assert len(np.unique(pts, axis=0)) == 12  # drawn without replacement
    p = true.predict(pts)
    # marching squares on a 200 grid interpolates f linearly within a cell (0.01 wide): the
    # error is of the order of the curvature of f times the cell squared
    np.testing.assert_allclose(p.mean, 0.0, atol=1e-3)
    g = p.gradient / np.linalg.norm(p.gradient, axis=1, keepdims=True)
    np.testing.assert_allclose(nrm, g, rtol=0, atol=1e-12)


def test_command_writes_its_figure_and_summary(tmp_path: Path, capsys) -> None:
    import matplotlib.image as mpimg

    assert main(["shape-demo", "--out", str(tmp_path), "--seed", "3"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["shape_estimate.png", "summary.json"]
    img = mpimg.imread(tmp_path / "shape_estimate.png")
    assert img.shape[:2] == (round(3.9 * 110), round(5 * 3.2 * 110))  # five panels at 110 dpi
    assert img[..., :3].std() > 0.05  # not blank
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["seed"] == 3 and list(s["similarity"]) == ["1", "3", "10", "30"]
    sim = [s["similarity"][k] for k in ("1", "3", "10", "30")]
    assert sim[3] > sim[0] and sim[3] > 0.8  # 30 touches recover the object
    out = capsys.readouterr().out
    assert f"{sim[3]:.2f}" in out and "shape_estimate.png" in out
