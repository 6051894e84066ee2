"""The belief figures: the 1D belief (paper Fig. 2), prior samples (Fig. 4), snapshots (Fig. 5)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from gpis_grasp.experiments import figures


def test_fig2_one_dimensional_belief(tmp_path: Path) -> None:
    b = figures.belief_1d(1.0, np.array([0.5, 2.0, 2.5, 3.0, 4.8]))
    # noise 1e-6 on the values: the mean interpolates them to about 1e-3
    np.testing.assert_allclose(b["mean1"][1], 0.0, atol=1e-3)
    np.testing.assert_allclose(b["mean2"][[1, 3]], 0.0, atol=1e-3)
    assert b["mean2"][2] < 0.0 < b["mean2"][0] and b["mean2"][4] > 0.0
    assert b["sd2"][1] < 0.01 and b["sd2"][3] < 0.01 and b["sd2"][0] > 0.1
    assert np.all(b["sd2"] <= b["sd1"] + 1e-12)  # one more observation never adds variance
    res = figures.fig2_belief_1d(tmp_path)
    np.testing.assert_allclose(res["estimated_segment"], [2.0, 3.0], atol=0.02)
    assert all(Path(p).stat().st_size > 0 for p in res["paths"])


def test_fig4_prior_samples() -> None:
    ps = figures.prior_samples((0.2, 0.6), series=1, resolution=30, seed=1)
    assert ps["f"].shape == (1, 2, 30, 30)
    again = figures.prior_samples((0.2, 0.6), series=1, resolution=30, seed=1)
    # outside the runner BLAS/OpenMP may use several threads, whose reduction order moves the
    # last bits: equal to 1e-9, far below anything a sign of f depends on here
    np.testing.assert_allclose(again["f"], ps["f"], rtol=0, atol=1e-9)
    # more wiggles at the shorter length scale: more sign changes along grid lines
    changes = [np.count_nonzero(np.diff(np.signbit(ps["f"][0, j]), axis=0)) for j in range(2)]
    assert changes[0] > changes[1]


def test_fig5_snapshots(tmp_path: Path) -> None:
    res = figures.fig5_snapshots(tmp_path, counts=(1, 3, 10), resolution=50)
    assert res["similarity"][-1] > res["similarity"][0]
    assert res["similarity"][-1] > 0.8
    assert res["mean_sd"][0] > res["mean_sd"][1] > res["mean_sd"][2]
    assert all(Path(p).stat().st_size > 0 for p in res["paths"])
