"""Following a pushed object by re-perceiving it: the shape estimate moves, it is not refitted.

The GPIS (or primitive) is built once, in the frame the object was perceived in. When a finger
pushes the object over the table, the estimate no longer matches it: the controller closes on
empty space and the touches that follow land far from the estimate. :class:`ObjectTracker` looks
again with the stereo camera (a region of interest around the estimate, segmented by body as the
first view), finds the translation in the table plane that puts the new points on the estimate's
zero set (:func:`estimate_translation`, robust Gauss-Newton on f), and moves the controller's
potential, a :class:`~gpis_grasp._core.TranslatedPotential` over the estimate, by it. Touches are
fused in the estimate's frame (the world point minus the offset), so the estimate keeps one frame.

Only translations in the table plane are tracked: a ball rolls and a box or can slides; a box
turned about z by a push is followed by its translation only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from gpis_grasp import _core

__all__ = ["ObjectTracker", "TrackerConfig", "estimate_translation"]


def estimate_translation(
    potential: Any,
    points: np.ndarray,
    start: np.ndarray,
    iterations: int = 12,
    max_step: float = 0.02,
    tolerance: float = 1e-3,
) -> tuple[np.ndarray, float]:
    """The translation t = (tx, ty) in the table plane for which f(p - t) = 0 fits the points
    (N, 3) best, by Gauss-Newton from start (2,), with Huber weights (scale 1.5 x the median |f|)
    and steps capped at max_step (m), until a step is below tolerance (m); returns t and the
    weighted rms of f at the last linearisation."""
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or not len(p):
        raise ValueError(f"points must be (N, 3) with N > 0, got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError("points hold NaN or inf")
    t = np.asarray(start, dtype=float).reshape(2).copy()
    rms = float("inf")
    for _ in range(iterations):
        shift = np.array([t[0], t[1], 0.0])
        v = potential.evaluate(p - shift, gradient=True)
        r = np.asarray(v.value)
        J = -np.asarray(v.gradient)[:, :2]  # d f(p - t) / dt
        scale = max(1.5 * float(np.median(np.abs(r))), 1e-6)
        w = np.minimum(1.0, scale / np.maximum(np.abs(r), 1e-12))
        rms = float(np.sqrt(np.sum(w * r * r) / np.sum(w)))
        H = (J * w[:, None]).T @ J
        # damped: a direction the points do not constrain (one face of a box seen) stays put
        H += (1e-2 * np.trace(H) + 1e-9) * np.eye(2)
        step = -np.linalg.solve(H, (J * w[:, None]).T @ r)
        n = float(np.linalg.norm(step))
        if n > max_step:
            step *= max_step / n
        t += step
        if n < tolerance:
            break
    return t, rms


@dataclass(frozen=True)
class TrackerConfig:
    """When and how the tracker looks (the grasp loop looks every ``every`` s of its reach)."""

    #: s between looks while reaching; math.inf: no tracking. 0.2 s gives the same grasps as
    #: 0.1 s at half the cost (docs/grasp_loop.md)
    every: float = 0.2
    points: int = 100  #: stereo points used per look (thinned)
    min_points: int = 30  #: fewer visible points (the hand in front): no update
    deadband: float = 0.02  #: m: smaller changes of the offset are not followed (module doc)
    margin: float = 0.04  #: m around the first view's extent: the region of interest

    def __post_init__(self) -> None:
        if not self.every > 0:
            raise ValueError(f"TrackerConfig.every must be positive (inf: off), got {self.every!r}")
        if not (self.points >= 1 and self.min_points >= 0):
            raise ValueError(
                f"TrackerConfig.points must be >= 1 and min_points >= 0, got {self.points!r}, "
                f"{self.min_points!r}"
            )
        for name in ("deadband", "margin"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"TrackerConfig.{name} must be finite and >= 0, got {v!r}")

    @property
    def enabled(self) -> bool:
        return math.isfinite(self.every)


class ObjectTracker:
    """Keeps the controller's potential on a pushed object (module docstring).

    estimate: the shape estimate in the perceived frame (a GPIS keeps growing with touches);
    first_points: the first view's segmented points (the region of interest's centre and size).
    """

    def __init__(
        self,
        estimate: Any,
        camera: Any,
        body: int,
        first_points: np.ndarray,
        config: TrackerConfig | None = None,
    ) -> None:
        self.estimate = estimate
        self.camera = camera
        self.body = int(body)
        self.config = config or TrackerConfig()
        pts = np.asarray(first_points, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 3 or not len(pts):
            raise ValueError(f"first_points must be (N, 3) with N > 0, got shape {pts.shape}")
        self.centre = pts.mean(axis=0)
        self.radius = float(np.linalg.norm(pts - self.centre, axis=1).max()) + self.config.margin
        self.potential = _core.TranslatedPotential(estimate, np.zeros(3))
        self.looks = 0
        self.moves = 0
        self.seen = len(pts)  #: points of the object the last look saw

    def set_estimate(self, estimate: Any) -> None:
        """Follows another estimate (in the same frame, e.g. refitted), keeping the offset."""
        self.estimate = estimate
        self.potential = _core.TranslatedPotential(estimate, self.offset)

    @property
    def offset(self) -> np.ndarray:
        """(3,) world translation of the object since it was perceived (z = 0)."""
        return np.asarray(self.potential.offset)

    def measure(self, sim: Any, rng: np.random.Generator | None) -> np.ndarray | None:
        """Re-perceives the object without following it: the fitted translation (2,) in the
        table plane, or None when fewer than config.min_points of it are in sight (the hand in
        front)."""
        cfg = self.config
        offset = self.offset
        centre = self.centre + offset
        pixels = self.camera.pixels_near(centre, self.radius)
        # a few rays per point wanted (the rest miss the object), each only as long as needed
        stride = max(1, len(pixels) // (4 * cfg.points))
        eye = self.camera.world_T_camera[:3, 3]
        reach = float(np.linalg.norm(centre - eye)) + self.radius
        obs = self.camera.observe(
            sim, rng, body=self.body, pixels=pixels[::stride], max_range=reach
        )
        self.looks += 1
        self.seen = len(obs)
        if len(obs) < cfg.min_points:
            return None
        return self._translation(obs.points, rng, offset[:2])

    def look(
        self, sim: Any, rng: np.random.Generator | None, deadband: float | None = None
    ) -> bool:
        """Re-perceives the object; moves the potential when the fitted translation differs from
        the current one by more than the deadband (config.deadband unless given). Returns whether
        it moved."""
        deadband = self.config.deadband if deadband is None else float(deadband)
        t = self.measure(sim, rng)
        return t is not None and self._move_to(t, deadband)

    def find(self, sim: Any, rng: np.random.Generator | None) -> bool:
        """Looks for the object in the camera's whole view (a push may have rolled it out of the
        region of interest) and follows it there; returns False when fewer than
        config.min_points of it are in sight (it has left the table or the view: lost)."""
        obs = self.camera.observe(sim, rng, body=self.body)
        self.looks += 1
        self.seen = len(obs)
        if len(obs) < self.config.min_points:
            return False
        # from where the points' centre moved: a roll of decimetres is beyond Gauss-Newton's
        # reach from the last offset
        shift = obs.points.mean(axis=0) - self.centre
        self._follow(obs.points, rng, shift[:2], self.config.deadband)
        return True

    def _translation(
        self, pts: np.ndarray, rng: np.random.Generator | None, start: np.ndarray
    ) -> np.ndarray:
        """The translation (2,) fitted to the points (N, 3) (thinned to config.points) from
        start (2,)."""
        cfg = self.config
        if rng is not None and len(pts) > cfg.points:
            pts = pts[rng.choice(len(pts), cfg.points, replace=False)]
        return estimate_translation(self.estimate, pts, start)[0]

    def _follow(
        self, pts: np.ndarray, rng: np.random.Generator | None, start: np.ndarray, deadband: float
    ) -> bool:
        """Fits the translation to the points (N, 3) from start (2,); moves the potential when it
        differs from the current offset by more than deadband. Returns whether it moved."""
        return self._move_to(self._translation(pts, rng, start), deadband)

    def _move_to(self, t: np.ndarray, deadband: float) -> bool:
        """Moves the potential to the translation t (2,) when it differs from the current offset
        by more than deadband. Returns whether it moved."""
        if float(np.linalg.norm(t - self.offset[:2])) <= deadband:
            return False
        self.potential.offset = np.array([t[0], t[1], 0.0])
        self.moves += 1
        return True

    def to_estimate_frame(self, points: np.ndarray) -> np.ndarray:
        """World points (N, 3) -> the estimate's (perceived) frame."""
        return np.asarray(points, dtype=float) - self.offset
