"""Sensor fusion in 2D: the simulated stereo, laser and touch sensors, noisy points linearised
about a pilot fit, the fused estimate better than each sensor alone, the figure's files."""

from __future__ import annotations

from pathlib import Path

import gpis_grasp as gg
import numpy as np
from gpis_grasp.experiments import fusion


def test_sensor_fusion() -> None:
    true, sensors = fusion.simulate_sensors(5)
    cam = np.array([-0.05, -0.45])
    st = sensors["stereo"]
    assert len(st.points) == 60 and st.normals is None
    # the camera sees only the side that faces it; noise is about 5 mm along the ray
    exact, hit = fusion.cast_rays(true, cam, st.points - cam)
    assert hit.mean() > 0.9  # a few noisy points lie beside the object's silhouette
    n = true.gradient(exact)
    assert np.all(np.sum(n * (cam - exact), axis=1) > 0.0)
    assert 1e-3 < np.sqrt(np.mean(np.sum((st.points[hit] - exact) ** 2, axis=1))) < 1e-2
    touch = sensors["touch"]
    assert np.max(np.abs(true(touch.points))) < 0.05  # 0.5 mm on a ~5 cm object
    res = fusion.fusion_experiment(5, resolution=60)
    c = res["cases"]
    assert c["fused"]["mean_sd_on_surface"] < min(
        c[s]["mean_sd_on_surface"] for s in fusion.SENSORS
    )
    assert c["fused"]["n_points"] == sum(c[s]["n_points"] for s in fusion.SENSORS)
    assert c["fused"]["iou"] > max(c["stereo"]["iou"], c["laser"]["iou"])


def test_noisy_points_on_an_empty_gp_are_linearised_about_a_pilot() -> None:
    _, sensors = fusion.simulate_sensors(5)
    kernel = gg.SquaredExponential(fusion.LENGTH_SCALE)
    gp = fusion.add_noisy_points(gg.GPIS(kernel), kernel, sensors["laser"])
    noise = np.asarray(gp.observations["value_noise"])
    # first order: floor + g^T Sigma g, Sigma in GP units (dm^2), g of a pilot fit
    pts = sensors["laser"].points / fusion.UNIT
    cov = sensors["laser"].covariance / fusion.UNIT**2
    pilot = gg.GPIS(kernel).add(pts, value_noise=1e-6 + np.trace(cov, axis1=1, axis2=2) / 2)
    g = pilot.predict(pts).gradient
    expected = 1e-6 + np.einsum("ni,nij,nj->n", g, cov, g)
    np.testing.assert_allclose(noise, expected, rtol=1e-10)
    assert np.all(noise > 1.2e-6)  # the point noise was not dropped
    # once the GP holds data, the core's point_covariance does the same with the posterior g
    before = gp.predict(sensors["stereo"].points / fusion.UNIT).gradient
    fusion.add_noisy_points(gp, kernel, sensors["stereo"])
    c = sensors["stereo"].covariance / fusion.UNIT**2
    np.testing.assert_allclose(
        np.asarray(gp.observations["input_noise"])[-60:],
        np.einsum("ni,nij,nj->n", before, c, before),
        rtol=1e-8,
    )


def test_fusion_figure_files(tmp_path: Path) -> None:
    res = fusion.fusion_figure(tmp_path, resolution=40, n_seeds=2)
    assert set(res["median_over_seeds"]) == {"stereo", "laser", "touch", "fused"}
    assert all(Path(p).stat().st_size > 0 for p in res["paths"])
