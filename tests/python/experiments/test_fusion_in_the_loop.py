"""The fusion harness: finger touches on the true surface within the touch sensor's noise, never
on the bottom face; rows of the shape metric after k touches; the summary over placements."""

from __future__ import annotations

import math

import numpy as np
import pytest
from gpis_grasp.experiments import fusion_in_the_loop as fl
from gpis_grasp.objects import OBJECTS
from gpis_grasp.scene import TABLE_TOP_Z

SIGMA_POINT = 5e-4
SIGMA_NORMAL = 0.05


@pytest.mark.parametrize("obj", list(OBJECTS))
def test_touches_lie_on_the_true_surface_within_their_noise(obj: str) -> None:
    pl = fl.PLACEMENTS[1]  # a yawed placement: the box's faces are not the world's axes
    spec = OBJECTS[obj]
    n = 400
    # The same seed draws the same surface samples first, then the noise: noise-free touches
    # are the points the noisy ones scatter about.
    exact = fl.finger_touches(obj, pl, n, np.random.default_rng(11), 0.0, 0.0)
    noisy = fl.finger_touches(obj, pl, n, np.random.default_rng(11), SIGMA_POINT, SIGMA_NORMAL)
    assert noisy.sensor == "touch" and len(noisy.points) == n
    np.testing.assert_allclose(spec.signed_distance(exact.points, pl), 0.0, atol=1e-12)
    # sides and top only: nothing on the face that stands on the table
    assert np.all(exact.normals[:, 2] > -0.5)
    assert np.all(exact.points[:, 2] > TABLE_TOP_Z + 0.01)
    # the point noise: N(0, sigma^2) per axis (400 x 3 draws: the std within 10 %)
    err = noisy.points - exact.points
    assert np.std(err) == pytest.approx(SIGMA_POINT, rel=0.1)
    assert np.abs(np.mean(err, axis=0)).max() < 4 * SIGMA_POINT / math.sqrt(n)
    # a distance is 1-Lipschitz: off the surface by at most the noise's length
    d = spec.signed_distance(noisy.points, pl)
    assert np.all(np.abs(d) <= np.linalg.norm(err, axis=1) + 1e-12)
    assert np.std(d) == pytest.approx(SIGMA_POINT, rel=0.2)
    # unit normals scattered about the true ones by about sigma_normal per axis
    np.testing.assert_allclose(np.linalg.norm(noisy.normals, axis=1), 1.0, rtol=1e-12)
    assert np.std(noisy.normals - exact.normals) == pytest.approx(SIGMA_NORMAL, rel=0.25)
    np.testing.assert_allclose(
        noisy.covariance, np.broadcast_to(np.eye(3) * SIGMA_POINT**2, (n, 3, 3)), rtol=1e-12
    )
    assert noisy.normal_variance == pytest.approx(SIGMA_NORMAL**2)


def test_evaluate_rows_after_0_and_3_touches() -> None:
    rows = fl.evaluate(
        fl.VARIANTS["default"], ("ball",), fl.PLACEMENTS[:1], ks=(0, 3), check_potential=True
    )
    assert [r["k"] for r in rows] == [0, 3]
    keys = {"object", "x", "y", "yaw", "k", "similarity", "iou", "length_scale"}
    keys |= {"f_10cm", "f_10cm_min", "below_inside"}
    for r in rows:
        assert set(r) == keys
        assert (r["object"], r["x"], r["y"], r["yaw"]) == ("ball", 0.5, 0.0, 0.0)
        assert all(math.isfinite(r[k]) for k in keys - {"object"})
        assert 0.0 <= r["iou"] <= 1.0 and 0.0 <= r["below_inside"] <= 1.0
        # similarity (a - b) / (a + c) is at most IoU a / (a + b + c)
        assert r["similarity"] <= r["iou"] + 1e-12
        assert r["f_10cm_min"] <= r["f_10cm"]
    # three touches on the side the camera does not see add what stereo alone missed
    assert rows[1]["similarity"] > rows[0]["similarity"]


def test_evaluate_of_the_exact_shape_is_perfect_and_touches_leave_it() -> None:
    rows = fl.evaluate({}, ("ball",), fl.PLACEMENTS[:1], ks=(0, 3), mode="true-shape")
    # the ball's analytic potential has the exact zero set: the same cells inside
    assert [(r["similarity"], r["iou"]) for r in rows] == [(1.0, 1.0), (1.0, 1.0)]
    assert rows[0]["length_scale"] == rows[1]["length_scale"]


def test_summarise_takes_medians_per_object_and_over_all() -> None:
    def row(obj: str, k: int, s: float) -> dict:
        return {"object": obj, "k": k, "similarity": s, "iou": s + 0.1}

    rows = [row("ball", 0, 0.2), row("ball", 0, 0.4), row("ball", 0, 0.9), row("can", 0, 0.1)]
    rows += [row("ball", 3, 0.8)]
    out = {(e["object"], e["k"]): e for e in fl.summarise(rows)}
    assert sorted(out) == [("all", 0), ("all", 3), ("ball", 0), ("ball", 3), ("can", 0)]
    b = out[("ball", 0)]
    assert (b["n"], b["similarity"], b["similarity_min"]) == (3, 0.4, 0.2)
    assert b["similarity_mean"] == pytest.approx(0.5)
    assert b["iou"] == pytest.approx(0.5)
    a = out[("all", 0)]
    assert a["n"] == 4 and a["similarity"] == pytest.approx(0.3)  # median of 0.1, 0.2, 0.4, 0.9
    assert "f_10cm" not in a  # only when the rows carry it
