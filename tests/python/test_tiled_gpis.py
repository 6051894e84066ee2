"""TiledGPIS: inside each tile the prediction is the SparseGPIS's of all observations, whether the
tiles are fitted here, kept or dropped between calls, updated by later adds, or fitted on Dask
workers; and bad input is refused naming the argument."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
from gpis_grasp import SparseGPIS, _core, fit
from gpis_grasp.fit import SuperquadricPotential, fit_shape
from gpis_grasp.tiled_gpis import TiledGPIS

SEMI_AXES = np.array([0.10, 0.07, 0.05])


def _ellipsoid(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    p = u * SEMI_AXES
    nrm = p / SEMI_AXES**2
    return p, nrm / np.linalg.norm(nrm, axis=1, keepdims=True)


PTS, NRM = _ellipsoid(2400, 3)
KERNEL = _core.Matern52(0.04, 0.01**2)


def _prior(kind: str):
    if kind == "bias":
        return 1.0
    return SuperquadricPotential(np.zeros(3), np.eye(3), 0.9 * SEMI_AXES, (0.8, 1.0))


def _two_adds(gp):
    """Points with normals, then points without (values only): two adds."""
    gp.add(PTS[:2000], NRM[:2000], value_noise=1e-6, gradient_noise=1e-3)
    gp.add(PTS[2000:], None, value_noise=1e-6)
    return gp


def _queries(tiled: TiledGPIS, seed: int = 4) -> np.ndarray:
    """Random points about the object and points on the tiles' faces."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(-1.3, 1.3, size=(600, 3)) * SEMI_AXES
    faces = []
    h, origin = tiled.cell_size, tiled._grid[3]
    for tile in tiled.tiles:
        for axis in range(3):
            if np.isfinite(tile.lo[axis]):
                f = rng.uniform(-1.1, 1.1, size=(10, 3)) * SEMI_AXES
                f[:, axis] = origin[axis] + tile.lo[axis] * h
                faces.append(f)
    return np.vstack([q, *faces])


def _assert_same(a, b) -> None:
    for k in ("mean", "gradient", "hessian", "variance"):
        x, y = getattr(a, k), getattr(b, k)
        if x is None:
            assert y is None, k
            continue
        scale = max(float(np.max(np.abs(x))), 1e-300)
        assert np.max(np.abs(x - y)) <= 1e-12 * scale, k


@pytest.mark.parametrize("prior", ["bias", "superquadric"])
def test_tiles_predict_what_the_sparse_gp_of_all_observations_predicts(prior: str) -> None:
    sparse = _two_adds(SparseGPIS(KERNEL, _prior(prior)))
    tiled = _two_adds(TiledGPIS(KERNEL, _prior(prior), tile_points=300))
    assert tiled.num_tiles >= 6
    assert tiled.cell_size == sparse.cell_size
    assert sparse.coarse_cell_size > 0.0  # the coarse level is in play
    assert tiled.coarse_cell_size == pytest.approx(sparse.coarse_cell_size, rel=1e-15)
    reads = tiled.tile_observations()
    assert reads.max() < len(PTS)  # no tile reads everything
    q = _queries(tiled)
    _assert_same(sparse.predict(q, True, True, True), tiled.predict(q, True, True, True))


def test_tiles_dropped_or_kept_and_later_adds_give_the_same_prediction() -> None:
    sparse = SparseGPIS(KERNEL, 1.0)
    kept = TiledGPIS(KERNEL, 1.0, tile_points=300)
    dropped = TiledGPIS(KERNEL, 1.0, tile_points=300, cache_bytes=0)
    for gp in (sparse, kept, dropped):
        gp.add(PTS[:2000], NRM[:2000], value_noise=1e-6, gradient_noise=1e-3)
    q = _queries(kept)
    _assert_same(sparse.predict(q), kept.predict(q))
    assert len(kept._cache) == kept.num_tiles and len(dropped._cache) == 0
    first = kept.tile_gp(0)
    assert kept.tile_gp(0) is first
    # Touch-like adds after the tiles were fitted: the kept tiles are updated incrementally.
    for i in range(2000, 2040, 8):
        for gp in (sparse, kept, dropped):
            gp.add(PTS[i : i + 8], NRM[i : i + 8], value_noise=1e-6, gradient_noise=1e-3)
    assert kept.tile_gp(0) is first
    a = sparse.predict(q)
    for gp in (kept, dropped):
        b = gp.predict(q)
        # An incremental Cholesky update against one fit of everything: equal to rounding.
        np.testing.assert_allclose(b.mean, a.mean, rtol=0, atol=1e-9)
        np.testing.assert_allclose(b.gradient, a.gradient, rtol=0, atol=1e-7)
        np.testing.assert_allclose(b.variance, a.variance, rtol=0, atol=1e-13)
    assert kept.num_observations == sparse.num_observations == 2040


def test_other_hyperparameters_refit_the_tiles() -> None:
    h = _core.Hyperparameters(0.06, 0.02**2, 2.0, 1.5, 1.0)
    sparse = _two_adds(SparseGPIS(KERNEL, _prior("superquadric")))
    tiled = _two_adds(TiledGPIS(KERNEL, _prior("superquadric"), tile_points=300))
    q = _queries(tiled)
    tiled.predict(q[:10])
    sparse.set_hyperparameters(h)
    tiled.set_hyperparameters(h)
    _assert_same(sparse.predict(q), tiled.predict(q))


def test_tiles_fitted_on_dask_workers_give_the_same_prediction() -> None:
    from distributed import Client, LocalCluster

    tiled = _two_adds(TiledGPIS(KERNEL, _prior("superquadric"), tile_points=600))
    q = _queries(tiled)
    here = tiled.predict(q, True, False, True)
    seen = []
    with (
        LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0"
        ) as cluster,
        Client(cluster) as client,
    ):
        there = tiled.predict(q, True, False, True, client=client, progress=seen.append)
    assert sum(seen) == len(q)
    assert there.hessian is None
    for k in ("mean", "gradient", "variance"):
        np.testing.assert_array_equal(getattr(there, k), getattr(here, k))


def test_pickled_and_empty() -> None:
    prior = _prior("superquadric")
    p = TiledGPIS(KERNEL, prior).predict(np.zeros((2, 3)))
    np.testing.assert_array_equal(p.mean, prior.evaluate_batch(np.zeros((2, 3)), False, False)[0])
    with pytest.raises(ValueError, match="add observations first"):
        TiledGPIS(KERNEL, 1.0).predict(np.zeros((2, 3)))  # as SparseGPIS: no dimension yet
    tiled = _two_adds(TiledGPIS(KERNEL, _prior("superquadric"), tile_points=600))
    q = _queries(tiled)[:300]
    a = tiled.predict(q)
    b = pickle.loads(pickle.dumps(tiled)).predict(q)
    np.testing.assert_array_equal(a.mean, b.mean)
    assert "TiledGPIS" in repr(tiled) and "2400 points" in repr(tiled)


def test_fit_shape_tiled_agrees_with_sparse(monkeypatch) -> None:
    pts, nrm = _ellipsoid(3000, 8)
    tiled = fit_shape(pts, nrm, method="tiled")
    assert tiled.num_observations == len(pts)
    # the sparse GP's own winding-number observations next to the points (fit.SIDE_NEAR),
    # which a TiledGPIS does not take, off: the same model on the same observations
    monkeypatch.setattr(fit, "SIDE_NEAR", (10.0, 10.5))
    sparse = fit_shape(pts, nrm, method="sparse")
    assert isinstance(tiled, TiledGPIS)
    q = np.random.default_rng(2).uniform(-1.2, 1.2, size=(500, 3)) * SEMI_AXES
    np.testing.assert_allclose(tiled.predict(q).mean, sparse.predict(q).mean, rtol=0, atol=1e-12)


def test_bad_input_is_refused_naming_the_argument() -> None:
    with pytest.raises(ValueError, match="tile_points"):
        TiledGPIS(KERNEL, 1.0, tile_points=10)
    with pytest.raises(ValueError, match="cache_bytes"):
        TiledGPIS(KERNEL, 1.0, cache_bytes=-1)
    tiled = TiledGPIS(KERNEL, 1.0, tile_points=300)
    bad = PTS[:10].copy()
    bad[3, 1] = np.nan
    with pytest.raises(ValueError, match="points row 3 holds NaN"):
        tiled.add(bad, NRM[:10])
    zero = NRM[:10].copy()
    zero[2] = 0.0
    with pytest.raises(ValueError, match="normals row 2"):
        tiled.add(PTS[:10], zero)
    with pytest.raises(ValueError, match="value_noise"):
        tiled.add(PTS[:10], NRM[:10], value_noise=-1.0)
    with pytest.raises(ValueError, match="3D"):
        tiled.add(PTS[:10, :2])
    assert tiled.num_observations == 0  # nothing was kept
    tiled.add(PTS, NRM)
    with pytest.raises(ValueError, match="point_covariance"):
        tiled.add(PTS[:5], None, point_covariance=np.full((5, 3), 1e-6))
    with pytest.raises(ValueError, match="queries"):
        tiled.predict(np.zeros((4, 2)))
    with pytest.raises(ValueError, match="tile 99"):
        tiled.tile_gp(99)
    assert tiled.num_observations == len(PTS)
