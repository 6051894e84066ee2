"""The GPIS for many observations: local exact GPs on a grid of cells, blended smoothly.

Same model and API as :class:`gpis_grasp.GPIS` (see docs/sparse_gpis.md for the method and how
close it is to the exact GP).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from gpis_grasp import _core
from gpis_grasp._arrays import real_array, real_scalar
from gpis_grasp.gpis import _Estimate, _prior_mean_repr

__all__ = ["SparseGPIS"]


class SparseGPIS(_Estimate, _core.SparseGPIS):
    """A Gaussian-process implicit surface for 10^4-10^6 observations.

    ``SparseGPIS(kernel, prior_mean=1.0, normal_scale=1.0, cell_size=None, overlap=0.25,
    margin=None, origin=None)``: kernel, prior mean and normal scale as for :class:`GPIS`. Space
    is cut into cubic cells of edge ``cell_size``; each cell holding observations in its box grown
    by ``overlap + margin`` cells per side is an exact GP on those, and the cells' posterior means
    are blended by weights that sum to 1 and change smoothly (C^2) within ``overlap`` cells of
    each face, so the mean, gradient and Hessian are exact for the blend; far from all data the
    mean is the prior mean. When the cells are smaller than twice the kernel's length scale, a
    coarse level (cells of about a length scale, on one observation per voxel of a third of its
    cell) carries the residual where the fine cells hold no data. ``cell_size=None`` chooses it at
    the first :meth:`add` (about 16 points per occupied cell on a surface; one cell for fewer than
    64 points): pass it when the observations arrive a few at a time. ``margin=None`` is 0.5 cells
    up to 4000 points in the first add, 0.25 up to 16000, 0 above. Adding observations refits
    only the cells they fall in, by an incremental Cholesky update. See docs/sparse_gpis.md.
    """

    def __init__(
        self,
        kernel: _core.Kernel,
        prior_mean: float | _core.Potential = 1.0,
        normal_scale: float = 1.0,
        cell_size: float | None = None,
        overlap: float = 0.25,
        margin: float | None = None,
        origin: ArrayLike | None = None,
    ) -> None:
        h = 0.0 if cell_size is None else real_scalar("cell_size", cell_size)
        if cell_size is not None and not (np.isfinite(h) and h > 0.0):
            raise ValueError(f"cell_size must be positive and finite, got {cell_size!r}")
        o = None
        if origin is not None:
            o = real_array("origin", origin).ravel().copy()
        overlap = real_scalar("overlap", overlap)
        if margin is None:
            margin = -1.0  # chosen by the first add
        else:
            margin = real_scalar("margin", margin)
            if not (np.isfinite(margin) and margin >= 0.0):
                raise ValueError(f"margin must be finite and >= 0 cells (or None), got {margin!r}")
        if isinstance(prior_mean, _core.Potential):
            super().__init__(kernel, prior_mean, h, overlap, margin, o)
        else:
            super().__init__(kernel, real_scalar("prior_mean", prior_mean), h, overlap, margin, o)
        # The prior mean's Python object, held so that prior_mean returns it (a GPIS with its
        # Python methods and pickling) rather than a new bare core object once the caller's
        # reference is gone.
        self._prior_object = prior_mean
        normal_scale = real_scalar("normal_scale", normal_scale)
        if normal_scale != 1.0:
            self.set_hyperparameters(
                _core.Hyperparameters(kernel.length_scale, kernel.variance, 1.0, 1.0, normal_scale)
            )

    def add(
        self,
        points: ArrayLike,
        normals: ArrayLike | None = None,
        values: ArrayLike | None = None,
        value_noise: ArrayLike = 1e-4,
        gradient_noise: ArrayLike = 1e-2,
        point_covariance: ArrayLike | None = None,
    ) -> SparseGPIS:
        """Condition on N more observations and return self; arguments as :meth:`GPIS.add`.
        Raises ValueError naming the argument on bad input and keeps the earlier state."""
        args = self._add_arguments(
            points, normals, values, value_noise, gradient_noise, point_covariance
        )
        try:
            self._add(*args)
        finally:
            self._emit_warnings()
        return self

    def predict(  # type: ignore[override]
        self,
        queries: ArrayLike,
        gradient: bool = True,
        hessian: bool = False,
        variance: bool = True,
    ) -> Any:
        """Posterior at queries (M, d) (a single query as (d,)): ``.mean`` (M,), ``.gradient``
        (M, d), ``.hessian`` (M, d, d), ``.variance`` (M,) (the cells' variances blended by their
        weights: at least the exact GP's); what was not asked for is None."""
        return super().predict(self._queries(queries), gradient, hessian, variance)

    def __repr__(self) -> str:
        n = self.num_observations
        if n:
            with_normals = int(np.count_nonzero(self.observations["has_normal"]))
            size = f"{n} point{'s' if n != 1 else ''} ({with_normals} with normals)"
        else:
            size = "0 points"
        cells = f", {self.num_cells} cells of {self.cell_size:.4g}" if self.num_cells else ""
        return (
            f"{type(self).__name__}({self.kernel!r}, "
            f"prior_mean={_prior_mean_repr(self.prior_mean)}, {size}{cells})"
        )

    def copy(self) -> SparseGPIS:
        """An independent copy (the experts' factors are copied, not recomputed)."""
        new = type(self).__new__(type(self))
        _core.SparseGPIS.__init__(new, self)
        new._prior_object = self._prior_object
        return new

    def __reduce__(self) -> tuple:
        # As GPIS: kernel, prior mean, hyperparameters, the grid and the observations as held;
        # refitted on loading (in one add, as a GP built by one add was).
        hyper = self._hyperparameter_tuple()
        margin = self.margin if self.margin >= 0.0 else None
        grid = (self.cell_size or None, self.overlap, margin, self.origin)
        obs = {k: np.asarray(v) for k, v in self.observations.items()}
        return (_restore_sparse, (type(self), self.kernel, self.prior_mean, hyper, grid, obs))


def _restore_sparse(
    cls: type, kernel: _core.Kernel, prior_mean: Any, hyper: tuple, grid: tuple, obs: dict
) -> SparseGPIS:
    cell_size, overlap, margin, origin = grid
    gp = cls(kernel, prior_mean, cell_size=cell_size, overlap=overlap, margin=margin, origin=origin)
    gp.set_hyperparameters(_core.Hyperparameters(*hyper))
    if len(obs["points"]):
        gp._add_observations(
            np.ascontiguousarray(obs["points"]),
            np.ascontiguousarray(obs["normals"]),
            np.asarray(obs["has_normal"], dtype=np.int32),
            obs["values"],
            obs["value_noise"],
            np.ascontiguousarray(obs["gradient_noise"]),
            obs["input_noise"],
        )
        gp._emit_warnings()
    return gp
