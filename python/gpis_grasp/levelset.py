"""Grids and zero level sets of any potential (a GPIS, an analytic shape, a Python Potential)."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from gpis_grasp._arrays import real_array

__all__ = [
    "evaluate_grid",
    "grid_points",
    "potential_values",
    "project_to_surface",
    "zero_level_set",
]


def _bounds(bounds: ArrayLike) -> np.ndarray:
    b = real_array("bounds", bounds)
    if b.ndim != 2 or b.shape[0] != 2 or b.shape[1] not in (1, 2, 3):
        raise ValueError(f"bounds has shape {b.shape}: expected (2, d) with d in {{1, 2, 3}}")
    if not np.all(np.isfinite(b)) or not np.all(b[1] > b[0]):
        raise ValueError("bounds must be finite with hi > lo on every axis")
    return b


def _resolution(resolution: int | ArrayLike, d: int) -> np.ndarray:
    a = real_array("resolution", resolution)
    if not (np.all(a == np.round(a)) and np.all(np.abs(a) < 2**31)):
        raise ValueError(f"resolution must be whole numbers of grid points, got {resolution!r}")
    if a.shape not in ((), (d,)):
        raise ValueError(f"resolution has shape {a.shape}: expected a number or ({d},)")
    r = np.broadcast_to(a.astype(np.int64), (d,)).copy()
    if np.any(r < 2):
        raise ValueError(f"resolution must be at least 2 per axis, got {resolution}")
    return r


def grid_points(
    bounds: ArrayLike, resolution: int | ArrayLike
) -> tuple[list[np.ndarray], np.ndarray]:
    """Axes of a regular grid over the box and its points (prod(resolution), d) in C order."""
    b = _bounds(bounds)
    d = b.shape[1]
    r = _resolution(resolution, d)
    axes = [np.linspace(b[0, k], b[1, k], int(r[k])) for k in range(d)]
    mesh = np.meshgrid(*axes, indexing="ij")
    return axes, np.stack([m.ravel() for m in mesh], axis=1)


def potential_values(potential: Any, points: np.ndarray) -> np.ndarray:
    """f at points (N, d) for a GPIS (posterior mean), a Potential, or a callable points -> (N,)."""
    if hasattr(potential, "predict") and hasattr(potential, "num_observations"):
        return np.asarray(potential.predict(points, gradient=False, variance=False).mean)
    if hasattr(potential, "evaluate"):
        return np.asarray(potential.evaluate(points, gradient=False).value)
    if callable(potential):
        v = np.asarray(potential(points), dtype=np.float64)
        if v.shape != (len(points),):
            raise ValueError(f"potential returned shape {v.shape}, expected ({len(points)},)")
        return v
    raise TypeError("potential must be a GPIS, a Potential or a callable")


def evaluate_grid(
    potential: Any, bounds: ArrayLike, resolution: int | ArrayLike
) -> tuple[list[np.ndarray], np.ndarray]:
    """Grid axes and f on the grid, shaped (r_1, ..., r_d), in one batched call."""
    axes, pts = grid_points(bounds, resolution)
    values = potential_values(potential, pts).reshape([len(a) for a in axes])
    return axes, values


def zero_level_set(potential: Any, bounds: ArrayLike, resolution: int | ArrayLike = 64) -> Any:
    """The surface f = 0 on a grid: in 1D the crossing points (K,); in 2D a list of polylines, each
    (K, 2) in world coordinates (marching squares); in 3D (vertices (V, 3), faces (F, 3), normals
    (V, 3)) by marching cubes, normals pointing outwards (along grad f)."""
    from skimage import measure

    axes, values = evaluate_grid(potential, bounds, resolution)
    d = len(axes)
    if d == 1:
        x, f = axes[0], values
        s = np.signbit(f)
        idx = np.nonzero(s[1:] != s[:-1])[0]
        t = f[idx] / (f[idx] - f[idx + 1])
        return x[idx] + t * (x[idx + 1] - x[idx])
    step = np.array([a[1] - a[0] for a in axes])
    origin = np.array([a[0] for a in axes])
    if d == 2:
        lines = measure.find_contours(values, 0.0)
        return [origin + line * step for line in lines]
    if values.min() > 0.0 or values.max() < 0.0:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64), np.zeros((0, 3))
    verts, faces, normals, _ = measure.marching_cubes(values, 0.0, spacing=tuple(step))
    # skimage's normals point towards decreasing values (into the object here); flip them outwards.
    return verts + origin, faces.astype(np.int64), -normals


def project_to_surface(potential: Any, points: ArrayLike, iterations: int = 4) -> np.ndarray:
    """(N, d) points (N, d) moved onto the potential's zero level set by Newton steps
    x <- x - f grad f / |grad f|^2, batched (points within a few mm of it land within microns)."""
    x = np.array(points, dtype=np.float64)
    for _ in range(iterations):
        p = potential.evaluate(x, gradient=True)
        g = np.asarray(p.gradient)
        x = x - (np.asarray(p.value) / np.maximum(np.sum(g * g, axis=1), 1e-12))[:, None] * g
    return x
