"""The sparse GPIS cut into tiles that are fitted apart: clouds of 10^6 points and more, on a
Dask cluster or here in bounded memory.

A :class:`SparseGPIS` evaluated at a point reads only the experts of the cells around it, and an
expert reads only the observations in its cell's data box (plus, on the coarse level, one
observation per voxel). So space is cut into boxes of whole fine cells (tiles) and each tile gets
its own SparseGPIS on the observations those cells can read: the observations within
``(1.5 + overlap + margin)`` fine cells of its box, and the coarse level's thinned observations
within 3 coarse cells. Inside its box a tile's GP is then the SparseGPIS of all observations (the
same grid, cells, members and arithmetic), so a query is answered by the tile that holds it. The
tiles hold about ``tile_points`` observations each plus their margins, and no process ever holds
all of them: tiles are fitted when a prediction needs them, kept while they fit in
``cache_bytes``, or fitted and evaluated on the workers of a Dask cluster (``predict(...,
client=...)``). See docs/sparse_gpis.md.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from gpis_grasp import _core
from gpis_grasp._arrays import real_scalar
from gpis_grasp.sparse_gpis import SparseGPIS

__all__ = ["TiledGPIS"]

#: Observations a tile owns (before its margins) at most, when the tiles are cut: a SparseGPIS of
#: 10^5 surface points with normals fits in about 4 s and 2.6 GB here (bench/bench_dense.py, scale).
TILE_POINTS = 100_000
#: Tiles kept fitted between predictions, by default: at most this many bytes of experts.
CACHE_BYTES = 4 << 30
# A tile reads the observations within these many cells of its box: the cells whose weights reach
# into the box (one cell out) and their data boxes (overlap + margin further), with half a cell to
# spare; on the coarse level its cells' data boxes (1 + 0.25 + 0.5 cells) and every voxel (a third
# of a cell) that reaches into them.
_FINE_REACH = 1.5
_COARSE_REACH = 3.0
_BIAS = 1 << 20


@dataclass
class _Batch:
    """One add()'s arguments as SparseGPIS.add takes them, one row per observation."""

    points: np.ndarray
    normals: np.ndarray | None
    values: np.ndarray | None
    value_noise: np.ndarray
    gradient_noise: np.ndarray
    point_covariance: np.ndarray | None
    first: np.ndarray  # bool: the first observation (over all adds) in its coarse voxel

    def rows(self, index: np.ndarray) -> dict[str, Any]:
        def take(a: np.ndarray | None) -> np.ndarray | None:
            return None if a is None else np.ascontiguousarray(a[index])

        return dict(
            points=take(self.points),
            normals=take(self.normals),
            values=take(self.values),
            value_noise=take(self.value_noise),
            gradient_noise=take(self.gradient_noise),
            point_covariance=take(self.point_covariance),
        )


@dataclass(frozen=True)
class Tile:
    """A box of whole fine cells: cell indices lo <= i < hi per axis (+-inf at the ends)."""

    lo: np.ndarray
    hi: np.ndarray

    def holds(self, cells: np.ndarray) -> np.ndarray:
        return np.all((cells >= self.lo) & (cells < self.hi), axis=1)


def _fit_tile(spec: dict[str, Any]) -> SparseGPIS:
    """The SparseGPIS of one tile: the global GP's grid and hyperparameters, its observations
    added in the global order, one add per add of the global GP."""
    h, overlap, margin, origin = spec["grid"]
    gp = SparseGPIS(
        spec["kernel"],
        spec["prior_mean"],
        cell_size=h,
        overlap=overlap,
        margin=margin,
        origin=origin,
    )
    gp.set_hyperparameters(_core.Hyperparameters(*spec["hyperparameters"]))
    for rows in spec["adds"]:
        if len(rows["points"]):
            gp.add(**rows)
    return gp


def _fit_and_predict(spec: dict[str, Any], queries: np.ndarray, flags: tuple) -> dict:
    """A tile fitted and asked (on a Dask worker); the tile is dropped afterwards."""
    p = _fit_tile(spec).predict(queries, *flags)
    return {k: getattr(p, k) for k in ("mean", "gradient", "hessian", "variance")}


class TiledGPIS:
    """A :class:`SparseGPIS` over more observations than one process holds, cut into tiles.

    ``TiledGPIS(kernel, prior_mean=1.0, normal_scale=1.0, tile_points=100000, cell_size=None,
    overlap=0.25, margin=None, origin=None, cache_bytes=4 GiB)``: the model and the grid
    arguments as for SparseGPIS, whose grid the first :meth:`add` chooses the same way. That add
    also cuts space into tiles of at most ``tile_points`` of its observations (boxes of whole
    cells, by halving the fullest box at its median cell). Inside each tile the prediction equals
    the SparseGPIS's of all observations added the same way (tested to 1e-12). Tiles are fitted
    when a :meth:`predict` first needs them; up to ``cache_bytes`` of fitted tiles are kept
    here, and with a Dask ``client`` the tiles are fitted and evaluated on its workers instead
    (sent their observations, dropped after). Changing the hyperparameters or adding observations
    refits only what they change.
    """

    def __init__(
        self,
        kernel: _core.Kernel,
        prior_mean: float | _core.Potential = 1.0,
        normal_scale: float = 1.0,
        tile_points: int = TILE_POINTS,
        cell_size: float | None = None,
        overlap: float = 0.25,
        margin: float | None = None,
        origin: ArrayLike | None = None,
        cache_bytes: int = CACHE_BYTES,
    ) -> None:
        if not isinstance(tile_points, (int, np.integer)) or tile_points < 64:
            raise ValueError(f"tile_points must be an integer >= 64, got {tile_points!r}")
        cache = real_scalar("cache_bytes", cache_bytes)
        if not (np.isfinite(cache) and cache >= 0):
            raise ValueError(f"cache_bytes must be finite and >= 0, got {cache_bytes!r}")
        # An empty SparseGPIS checks the arguments and holds the model: kernel, prior, grid.
        self._template = SparseGPIS(
            kernel, prior_mean, normal_scale, cell_size, overlap, margin, origin
        )
        self.tile_points = int(tile_points)
        self.cache_bytes = int(cache)
        self._batches: list[_Batch] = []
        self._grid: tuple | None = None  # (cell_size, overlap, margin, origin) once fixed
        self._tiles: list[Tile] = []
        self._members: list[list[np.ndarray]] | None = None  # [tile][batch] row indices
        self._voxels = np.zeros(0, np.int64)  # occupied coarse voxels, sorted
        self._voxel = 0.0
        self._cache: OrderedDict[int, SparseGPIS] = OrderedDict()

    # --- the model ------------------------------------------------------------------------

    @property
    def kernel(self) -> _core.Kernel:
        return self._template.kernel

    @property
    def prior_mean(self) -> Any:
        return self._template.prior_mean

    @property
    def hyperparameters(self) -> _core.Hyperparameters:
        return self._template.hyperparameters

    def set_hyperparameters(self, hyperparameters: _core.Hyperparameters) -> None:
        """Other hyperparameters: every tile is refitted when next needed."""
        self._template.set_hyperparameters(hyperparameters)
        self._cache.clear()
        self._members = None  # the coarse level's cell follows the length scale
        self._voxel = 0.0
        self._voxels = np.zeros(0, np.int64)

    @property
    def dim(self) -> int:
        return 3

    @property
    def num_observations(self) -> int:
        return sum(len(b.points) for b in self._batches)

    @property
    def tiles(self) -> list[Tile]:
        return list(self._tiles)

    @property
    def num_tiles(self) -> int:
        return len(self._tiles)

    @property
    def cell_size(self) -> float:
        return 0.0 if self._grid is None else float(self._grid[0])

    @property
    def coarse_cell_size(self) -> float:
        return 3.0 * self._coarse_voxel() if self._grid is not None else 0.0

    def tile_observations(self) -> np.ndarray:
        """Observations each tile's GP conditions on (its own and its margins')."""
        members = self._tile_members()
        return np.array([sum(len(m) for m in tm) for tm in members], dtype=np.int64)

    def __repr__(self) -> str:
        return (
            f"TiledGPIS({self.kernel!r}, {self.num_observations} points, "
            f"{self.num_tiles} tiles, cells of {self.cell_size:.4g})"
        )

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_cache"] = OrderedDict()
        return state

    # --- adding ---------------------------------------------------------------------------

    def add(
        self,
        points: ArrayLike,
        normals: ArrayLike | None = None,
        values: ArrayLike | None = None,
        value_noise: ArrayLike = 1e-4,
        gradient_noise: ArrayLike = 1e-2,
        point_covariance: ArrayLike | None = None,
    ) -> TiledGPIS:
        """Condition on N more observations (arguments as :meth:`SparseGPIS.add`) and return
        self. The first add fixes the grid and the tiles. Tiles already fitted get the
        observations they read by an incremental add; the others are fitted when needed.
        Raises ValueError naming the argument on bad input and keeps the earlier state."""
        pts, nrm, vals, vn, gn, cov = self._template._add_arguments(
            points, normals, values, value_noise, gradient_noise, point_covariance
        )
        n = len(pts)
        if n == 0:
            return self
        if pts.shape[1] != 3:
            raise ValueError(f"points has shape {pts.shape}: TiledGPIS is for 3D points")
        _core._check_add(pts, nrm, vals, vn, gn, cov)
        if cov is not None and nrm is None and self._batches:
            # The core turns such a covariance into value noise with the posterior's gradient at
            # the point, which a tile holds only inside its box.
            raise ValueError(
                "point_covariance without normals is taken by a TiledGPIS's first add only: "
                "pass normals, or fold the covariance into value_noise"
            )
        batch = _Batch(pts, nrm, vals, vn, gn, cov, np.zeros(n, bool))
        if self._grid is None:
            self._grid = self._template._chosen_grid(pts)
            self._tiles = self._cut(pts)
        self._batches.append(batch)
        if self._members is None:
            return self  # the tiles' rows are found when a prediction needs them
        self._mark_first(batch)
        for t, tm in enumerate(self._members):
            rows = self._rows_of(self._tiles[t], batch)
            tm.append(rows)
            gp = self._cache.get(t)
            if gp is not None and len(rows):
                gp.add(**batch.rows(rows))
        return self

    def _mark_first(self, batch: _Batch) -> None:
        """Marks the batch's observations that open a coarse voxel (the coarse level's
        thinning: the first observation in index order of each voxel)."""
        voxel = self._coarse_voxel()
        if voxel == 0.0:
            return
        keys = self._voxel_keys(batch.points, voxel)
        uniq, first = np.unique(keys, return_index=True)
        fresh = ~np.isin(uniq, self._voxels, assume_unique=True)
        batch.first[:] = False
        batch.first[first[fresh]] = True
        self._voxels = np.union1d(self._voxels, uniq[fresh])

    def _coarse_voxel(self) -> float:
        if self._voxel == 0.0 and self._grid is not None:
            h, overlap, margin, origin = self._grid
            g = SparseGPIS(
                self.kernel, 1.0, cell_size=h, overlap=overlap, margin=margin, origin=origin
            )
            g.set_hyperparameters(self.hyperparameters)
            coarse = g._coarse_grid()[0]
            self._voxel = coarse / 3.0 if coarse > 0.0 else -1.0
        return max(self._voxel, 0.0)

    def _voxel_keys(self, points: np.ndarray, voxel: float) -> np.ndarray:
        origin = self._grid[3]
        idx = np.floor((points - origin) / voxel).astype(np.int64) + _BIAS
        return (idx[:, 0] << 42) | (idx[:, 1] << 21) | idx[:, 2]

    def _cells(self, points: np.ndarray) -> np.ndarray:
        h, origin = self._grid[0], self._grid[3]
        return np.floor((points - origin) / h)

    def _cut(self, points: np.ndarray) -> list[Tile]:
        """Boxes of whole cells holding at most tile_points of the points: the fullest box
        halved at the median cell of its longest side, until none is too full (or one cell)."""
        cells = self._cells(points)
        boxes = [(np.full(3, -np.inf), np.full(3, np.inf), np.arange(len(points)))]
        while True:
            k = max(range(len(boxes)), key=lambda i: len(boxes[i][2]))
            lo, hi, idx = boxes[k]
            if len(idx) <= self.tile_points:
                break
            c = cells[idx]
            span = c.max(axis=0) - c.min(axis=0)
            axis = int(np.argmax(span))
            if span[axis] == 0:
                break  # one cell: nothing to cut
            cut = float(np.median(c[:, axis]))
            cut = float(np.clip(np.ceil(cut), c[:, axis].min() + 1, c[:, axis].max()))
            left = c[:, axis] < cut
            lhi, rlo = hi.copy(), lo.copy()
            lhi[axis] = rlo[axis] = cut
            boxes[k] = (lo, lhi, idx[left])
            boxes.append((rlo, hi, idx[~left]))
        return [Tile(lo, hi) for lo, hi, _ in boxes]

    def _rows_of(self, tile: Tile, batch: _Batch) -> np.ndarray:
        """Rows of the batch the tile's GP reads, ascending."""
        h, overlap, margin, origin = self._grid
        p = batch.points
        lo, hi = origin + tile.lo * h, origin + tile.hi * h
        reach = (_FINE_REACH + overlap + margin) * h
        take = np.all((p >= lo - reach) & (p <= hi + reach), axis=1)
        voxel = self._coarse_voxel()
        if voxel > 0.0:
            creach = _COARSE_REACH * 3.0 * voxel
            take |= batch.first & np.all((p >= lo - creach) & (p <= hi + creach), axis=1)
        return np.flatnonzero(take)

    def _tile_members(self) -> list[list[np.ndarray]]:
        if self._members is None:
            # The thinning follows the coarse cell, hence the length scale: marked afresh.
            self._voxels = np.zeros(0, np.int64)
            for b in self._batches:
                self._mark_first(b)
            self._members = [[self._rows_of(t, b) for b in self._batches] for t in self._tiles]
        return self._members

    def _spec(self, t: int) -> dict[str, Any]:
        members = self._tile_members()[t]
        h = self.hyperparameters
        return dict(
            kernel=self.kernel,
            prior_mean=self.prior_mean,
            hyperparameters=(
                h.length_scale,
                h.variance,
                h.value_noise_scale,
                h.gradient_noise_scale,
                h.normal_scale,
            ),
            grid=self._grid,
            adds=[b.rows(rows) for b, rows in zip(self._batches, members)],
        )

    def tile_gp(self, t: int) -> SparseGPIS:
        """Tile t's SparseGPIS, fitted here (kept while the cache has room)."""
        if not 0 <= t < len(self._tiles):
            raise ValueError(f"tile {t} does not exist: there are {len(self._tiles)}")
        gp = self._cache.get(t)
        if gp is not None:
            self._cache.move_to_end(t)
            return gp
        gp = _fit_tile(self._spec(t))
        self._cache[t] = gp
        while self._cache and sum(g.memory_bytes for g in self._cache.values()) > self.cache_bytes:
            oldest = next(iter(self._cache))
            if oldest == t:
                break
            self._cache.pop(oldest)
        if gp.memory_bytes > self.cache_bytes:
            self._cache.pop(t)
        return gp

    # --- predicting -----------------------------------------------------------------------

    def predict(
        self,
        queries: ArrayLike,
        gradient: bool = True,
        hessian: bool = False,
        variance: bool = True,
        client: Any = None,
        progress: Callable[[int], None] | None = None,
    ) -> SimpleNamespace:
        """Posterior at queries (M, 3), as :meth:`SparseGPIS.predict` (``.mean``,
        ``.gradient``, ``.hessian``, ``.variance``; what was not asked for is None). With a
        Dask ``client`` each tile with queries is fitted and evaluated on a worker. progress,
        if given, is called with the number of queries each finished tile answered."""
        q = self._template._queries(queries)
        if q.shape[1] != 3:
            raise ValueError(f"queries has shape {q.shape}: expected (M, 3)")
        m = len(q)
        out = SimpleNamespace(
            mean=np.empty(m),
            gradient=np.empty((m, 3)) if gradient else None,
            hessian=np.empty((m, 3, 3)) if hessian else None,
            variance=np.empty(m) if variance else None,
        )
        if self._grid is None:  # the prior
            p = self._template.predict(q, gradient, hessian, variance)
            return SimpleNamespace(**{k: getattr(p, k) for k in vars(out)})
        cells = self._cells(q)
        groups = []
        for t, tile in enumerate(self._tiles):
            idx = np.flatnonzero(tile.holds(cells))
            if len(idx):
                groups.append((t, idx))
        flags = (gradient, hessian, variance)

        def put(idx: np.ndarray, p: Any) -> None:
            for k in vars(out):
                if getattr(out, k) is not None:
                    getattr(out, k)[idx] = p[k] if isinstance(p, dict) else getattr(p, k)
            if progress is not None:
                progress(len(idx))

        if client is None:
            for t, idx in groups:
                put(idx, self.tile_gp(t).predict(q[idx], *flags))
            return out
        from distributed import as_completed

        # Each tile's observations go to the cluster as data, not inside the task graph (a list:
        # scatter names the futures of a dict by its keys, the same for every tile).
        futures = [
            client.submit(
                _fit_and_predict,
                client.scatter([self._spec(t)], hash=False)[0],
                q[idx],
                flags,
                pure=False,
            )
            for t, idx in groups
        ]
        where = {f.key: idx for f, (_, idx) in zip(futures, groups)}
        for fut in as_completed(futures):
            put(where[fut.key], fut.result())
        return out
