"""Where to touch next: candidate touches on a shape estimate's surface and the strategies that
choose among them (the paper's closing idea: sense where the GPIS is least certain).

- :func:`surface_candidates`: points on the estimate's zero level set (marching cubes over a box),
  with their outward normals, above a table height when one is given;
  :func:`curve_candidates`: the same in 2D (marching squares over a rectangle).
- Strategies are objects with ``select(gp, candidates, rng) -> index`` (:class:`Strategy`):
  :class:`MaxVariance` (the candidate of largest posterior variance), :class:`ExpectedReduction`
  (the candidate whose fantasised touch lowers the variance summed over all candidates most; the
  incremental add makes each fantasy one cheap update of a copy) and :class:`RandomSurface`
  (uniform over the estimated surface by area, the baseline). :data:`STRATEGIES` names them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike

from gpis_grasp._arrays import real_array

__all__ = [
    "STRATEGIES",
    "Candidates",
    "ExpectedReduction",
    "MaxVariance",
    "RandomSurface",
    "Strategy",
    "curve_candidates",
    "make_strategy",
    "surface_candidates",
]


@dataclass(frozen=True)
class Candidates:
    """Candidate touches: points (K, d) on the estimated surface, outward unit normals (K, d) and
    the surface area each stands for (K,), m^2; d = 3 (:func:`surface_candidates`), or d = 2
    (:func:`curve_candidates`) where the "area" is the length of curve each stands for."""

    points: np.ndarray
    normals: np.ndarray
    areas: np.ndarray

    def __len__(self) -> int:
        return len(self.points)


def _check_box(bounds: ArrayLike, dim: int, resolution: int, max_count: int) -> np.ndarray:
    """bounds as a finite (2, dim) array with low < high; resolution >= 4, max_count >= 1."""
    b = real_array("bounds", bounds)
    if b.shape != (2, dim) or not np.all(np.isfinite(b)) or not np.all(b[1] > b[0]):
        raise ValueError(f"bounds must be finite (2, {dim}) with low < high, got {b.tolist()}")
    if int(resolution) < 4 or int(max_count) < 1:
        raise ValueError(
            f"resolution must be >= 4 and max_count >= 1, got {resolution!r}, {max_count!r}"
        )
    return b


def _at_most(idx: np.ndarray, count: int, rng: np.random.Generator | None) -> np.ndarray:
    """At most count of the indices: drawn uniformly (rng), or evenly spaced without one."""
    if len(idx) <= count:
        return idx
    if rng is None:
        return idx[np.linspace(0, len(idx) - 1, count).astype(int)]
    return np.sort(rng.choice(idx, size=count, replace=False))


def surface_candidates(
    gp: Any,
    bounds: ArrayLike,
    resolution: int = 32,
    min_z: float | None = None,
    max_count: int = 400,
    rng: np.random.Generator | None = None,
) -> Candidates:
    """Candidate touches on the zero level set of gp (any potential) inside bounds (2, 3): the
    marching-cubes vertices at `resolution` points per axis, those above min_z (e.g. the table
    top plus a pad's clearance) kept, at most max_count of them chosen uniformly (rng; the first
    ones without). Raises ValueError when the estimate has no surface in the box (above min_z)."""
    from gpis_grasp.levelset import zero_level_set

    b = _check_box(bounds, 3, resolution, max_count)
    verts, faces, normals = zero_level_set(gp, b, int(resolution))
    if len(faces) == 0:
        raise ValueError("the estimate has no surface inside bounds: nothing to touch")
    tri = verts[faces]
    face_area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    area = np.zeros(len(verts))
    for k in range(3):  # a third of each face's area to each of its corners
        np.add.at(area, faces[:, k], face_area / 3.0)
    keep = area > 0
    if min_z is not None:
        keep &= verts[:, 2] > float(min_z)
    idx = np.flatnonzero(keep)
    if len(idx) == 0:
        raise ValueError(f"the estimate has no surface above z = {min_z}: nothing to touch")
    idx = _at_most(idx, max_count, rng)
    n = normals[idx]
    n = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    return Candidates(verts[idx].copy(), n, area[idx] * (keep.sum() / len(idx)))


def curve_candidates(
    gp: Any,
    bounds: ArrayLike,
    resolution: int = 100,
    max_count: int = 400,
    rng: np.random.Generator | None = None,
) -> Candidates:
    """Candidate touches on the zero level set of gp (any potential) inside bounds (2, 2), the 2D
    counterpart of :func:`surface_candidates`: the marching-squares vertices at `resolution` points
    per axis, each standing for half of its two segments' length, with the outward unit normals
    grad f / |grad f| (central differences of the potential, so any potential will do); at most
    max_count of them, chosen uniformly (rng; evenly spaced without). Raises ValueError when the
    estimate has no curve in the box."""
    from gpis_grasp.levelset import potential_values, zero_level_set

    b = _check_box(bounds, 2, resolution, max_count)
    points, lengths = [], []
    for line in zero_level_set(gp, b, int(resolution)):
        closed = len(line) > 2 and np.array_equal(line[0], line[-1])
        v = line[:-1] if closed else line  # a closed contour repeats its first vertex
        if len(v) < 2:
            continue
        seg = np.linalg.norm(np.diff(line, axis=0), axis=1)  # segment k joins line[k], line[k+1]
        half = np.zeros(len(v))
        if closed:
            half += 0.5 * seg + 0.5 * np.roll(seg, 1)
        else:
            half[:-1] += 0.5 * seg
            half[1:] += 0.5 * seg
        points.append(v)
        lengths.append(half)
    if not points:
        raise ValueError("the estimate has no surface inside bounds: nothing to touch")
    pts, length = np.concatenate(points), np.concatenate(lengths)
    keep = np.flatnonzero(length > 0)
    if len(keep) == 0:
        raise ValueError("the estimate has no surface inside bounds: nothing to touch")
    idx = _at_most(keep, max_count, rng)
    p = pts[idx]
    h = 1e-6 * float(np.linalg.norm(b[1] - b[0]))
    grad = np.empty_like(p)
    for k in range(2):
        e = np.zeros(2)
        e[k] = h
        grad[:, k] = (potential_values(gp, p + e) - potential_values(gp, p - e)) / (2 * h)
    n = grad / np.maximum(np.linalg.norm(grad, axis=1, keepdims=True), 1e-300)
    return Candidates(p.copy(), n, length[idx] * (len(keep) / len(idx)))


class Strategy(Protocol):
    """Chooses one candidate touch: ``select(gp, candidates, rng) -> index into candidates``."""

    name: str

    def select(self, gp: Any, candidates: Candidates, rng: np.random.Generator) -> int: ...


def _variance(gp: Any, points: np.ndarray) -> np.ndarray:
    return np.asarray(gp.predict(points, gradient=False, variance=True).variance)


@dataclass(frozen=True)
class MaxVariance:
    """The candidate where the posterior variance of f is largest."""

    name: str = "active"

    def select(self, gp: Any, candidates: Candidates, rng: np.random.Generator) -> int:
        return int(np.argmax(_variance(gp, candidates.points)))


@dataclass(frozen=True)
class ExpectedReduction:
    """The candidate whose touch (fantasised: f = 0 there, value noise `value_noise`) lowers the
    posterior variance summed over all candidates, weighted by their areas, the most. Only the
    `shortlist` candidates of largest variance are fantasised (each one incremental add to a copy
    of gp)."""

    name: str = "expected-reduction"
    value_noise: float = 1e-6
    shortlist: int = 16

    def select(self, gp: Any, candidates: Candidates, rng: np.random.Generator) -> int:
        var = _variance(gp, candidates.points)
        order = np.argsort(-var)[: max(1, self.shortlist)]
        w = candidates.areas
        best, best_total = int(order[0]), np.inf
        for i in order:
            fantasy = gp.copy()
            fantasy.add(candidates.points[i : i + 1], value_noise=self.value_noise)
            total = float(np.sum(w * _variance(fantasy, candidates.points)))
            if total < best_total:
                best, best_total = int(i), total
        return best


@dataclass(frozen=True)
class RandomSurface:
    """A candidate drawn with probability proportional to the surface area it stands for."""

    name: str = "random"

    def select(self, gp: Any, candidates: Candidates, rng: np.random.Generator) -> int:
        p = candidates.areas / candidates.areas.sum()
        return int(rng.choice(len(candidates), p=p))


#: The strategies by name.
STRATEGIES: dict[str, type] = {
    "active": MaxVariance,
    "expected-reduction": ExpectedReduction,
    "random": RandomSurface,
}


def make_strategy(name: str) -> Strategy:
    """A strategy by its name (a key of :data:`STRATEGIES`)."""
    if name not in STRATEGIES:
        raise ValueError(f"unknown strategy {name!r}, expected one of {', '.join(STRATEGIES)}")
    return STRATEGIES[name]()
