"""The robot's ray sensors in the simulated world: a stereo camera and a laser scanner.

Each returns a :class:`RayReading`: the surface points it saw, with the position covariance of its
noise model and the body each ray hit (the segmentation of the paper's uniformly coloured objects).
Perception (:mod:`gpis_grasp.perception`) turns readings into GP observations.

- :class:`StereoCamera`: ray casts through a pixel grid from a camera pose; the depth noise of a
  small-baseline stereo rig grows with the square of the depth, sigma_z = z^2 sigma_d / (f b)
  (f focal length in pixels, b baseline, sigma_d disparity noise in pixels), the lateral noise
  linearly, z sigma_px / f; no normals (stereo matching gives none reliably).
- :class:`LaserScanner`: ray casts over an azimuth/elevation raster, 1 mm range noise.

Every random draw comes from a numpy Generator passed in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from gpis_grasp._arrays import real_array

if TYPE_CHECKING:
    from gpis_grasp.sim import SimWorld

__all__ = ["LaserScanner", "RayReading", "StereoCamera", "look_at", "pose"]


def pose(position: np.ndarray | tuple[float, float, float], yaw: float = 0.0) -> np.ndarray:
    """world_T_body (4, 4) at a position with a rotation about z by yaw (radians)."""
    T = np.eye(4)
    c, s = math.cos(yaw), math.sin(yaw)
    T[:2, :2] = [[c, -s], [s, c]]
    T[:3, 3] = real_array("position", position)
    return T


def look_at(
    eye: np.ndarray, target: np.ndarray, up: tuple[float, float, float] = (0.0, 0.0, 1.0)
) -> np.ndarray:
    """world_T_camera (4, 4), camera z along the view direction, x to the right, y down."""
    eye = real_array("eye", eye)
    z = real_array("target", target) - eye
    if not np.linalg.norm(z) > 1e-12:
        raise ValueError(f"eye and target coincide (or hold NaN): {eye}, {target}")
    z /= np.linalg.norm(z)
    x = np.cross(z, real_array("up", up))
    if not np.linalg.norm(x) > 1e-9:
        raise ValueError(f"eye, target and up are collinear (or up holds NaN): up {up}")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, eye
    return T


@dataclass
class RayReading:
    """What a ray sensor saw: surface points, their position covariance, the bodies hit."""

    sensor: str
    points: np.ndarray  #: (N, 3) world
    covariance: np.ndarray  #: (N, 3, 3) position covariance (m^2)
    body: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))  #: (N,) body ids

    def __len__(self) -> int:
        return len(self.points)

    def subset(self, index: np.ndarray) -> RayReading:
        return RayReading(
            self.sensor,
            self.points[index],
            self.covariance[index],
            self.body[index] if len(self.body) else self.body,
        )

    def thinned(self, n: int, rng: np.random.Generator) -> RayReading:
        """At most n of the points, chosen uniformly without replacement (order kept)."""
        if len(self) <= n:
            return self
        return self.subset(np.sort(rng.choice(len(self), size=n, replace=False)))


def _ray_frame_covariance(d: np.ndarray, along: np.ndarray, lateral: np.ndarray) -> np.ndarray:
    """(N, 3, 3) covariance with variance along[i] in direction d[i] and lateral[i] across it."""
    outer = d[:, :, None] * d[:, None, :]
    eye = np.eye(3)[None]
    return along[:, None, None] * outer + lateral[:, None, None] * (eye - outer)


@dataclass
class StereoCamera:
    """A small-baseline stereo camera (Bumblebee-like) simulated by ray casts through its pixels.

    world_T_camera: camera z along the optical axis. Depth noise sigma_z = z^2 sigma_d / (f b),
    lateral noise z sigma_px / f; the noisy point moves along its ray by the depth error.
    """

    world_T_camera: np.ndarray
    width: int = 160
    height: int = 120
    fov_deg: float = 40.0  #: horizontal field of view
    baseline: float = 0.12  #: m
    disparity_sigma: float = 0.2  #: px
    pixel_sigma: float = 0.3  #: px, lateral localisation
    max_range: float = 3.0

    @property
    def focal_px(self) -> float:
        return 0.5 * self.width / math.tan(math.radians(0.5 * self.fov_deg))

    def rays(self) -> tuple[np.ndarray, np.ndarray]:
        """Origin (3,) and unit ray directions (H * W, 3) in world (cached per camera setting)."""
        key = (self.width, self.height, self.fov_deg, self.world_T_camera.tobytes())
        cached = getattr(self, "_rays", None)
        if cached is None or cached[0] != key:
            cached = (key, self._compute_rays())
            self._rays = cached
        origin, d = cached[1]
        return origin.copy(), d

    def _compute_rays(self) -> tuple[np.ndarray, np.ndarray]:
        f = self.focal_px
        u = np.arange(self.width) + 0.5 - 0.5 * self.width
        v = np.arange(self.height) + 0.5 - 0.5 * self.height
        uu, vv = np.meshgrid(u, v)
        d_cam = np.stack([uu.ravel() / f, vv.ravel() / f, np.ones(uu.size)], axis=1)
        d_cam /= np.linalg.norm(d_cam, axis=1, keepdims=True)
        R = self.world_T_camera[:3, :3]
        d = d_cam @ R.T
        d.flags.writeable = False  # shared by every call
        return self.world_T_camera[:3, 3].copy(), d

    def pixels_near(self, centre: np.ndarray, radius: float) -> np.ndarray:
        """Indices of the pixels whose rays pass within radius of centre (3,) in front of the
        camera: the region of interest around an object (cheap re-perception)."""
        c = real_array("centre", centre).reshape(3)
        if not np.all(np.isfinite(c)) or not (radius > 0):
            raise ValueError(f"centre must be finite and radius positive, got {c}, {radius}")
        origin, d = self.rays()
        v = c - origin
        along = d @ v
        miss = np.sum(v * v) - along**2
        return np.flatnonzero((along > 0) & (miss <= radius * radius))

    def depth_sigma(self, z: np.ndarray) -> np.ndarray:
        return z**2 * self.disparity_sigma / (self.focal_px * self.baseline)

    def observe(
        self,
        world: SimWorld,
        rng: np.random.Generator | None,
        body: int | None = None,
        max_points: int | None = None,
        pixels: np.ndarray | None = None,
        max_range: float | None = None,
    ) -> RayReading:
        """Noisy surface points of what the camera sees (only of `body` when given: the
        segmentation of the paper's uniformly coloured objects), thinned to max_points; only
        through the given pixel indices (a region of interest, :meth:`pixels_near`) and up to
        max_range (m; default the camera's) when given."""
        origin, d = self.rays()
        reach = self.max_range if max_range is None else float(max_range)
        if not reach > 0:
            raise ValueError(f"max_range must be positive, got {max_range}")
        if pixels is not None:
            idx = np.asarray(pixels)
            if idx.dtype.kind not in "iu":
                idx = real_array("pixels", idx)
                if not np.all(idx == np.round(idx)):
                    raise ValueError("pixels must be whole pixel indices")
            pixels = idx.astype(np.intp, copy=False).ravel()
            if pixels.size and (pixels.min() < 0 or pixels.max() >= len(d)):
                raise ValueError(
                    f"pixels must be indices in [0, {len(d)}), got {pixels.min()}..{pixels.max()}"
                )
            d = d[pixels]
        hits = world.ray_cast(origin, origin + reach * d)
        keep = hits["hit"] > 0.5
        if body is not None:
            keep &= hits["body"] == body
        p, d, ids = hits["world_p"][keep], d[keep], hits["body"][keep]
        z = (p - origin) @ self.world_T_camera[:3, 2]
        sz = self.depth_sigma(z)
        sl = z * self.pixel_sigma / self.focal_px
        r = np.linalg.norm(p - origin, axis=1)
        along = sz * r / np.maximum(z, 1e-9)  # depth error along the optical axis -> along the ray
        obs = RayReading("stereo", p, _ray_frame_covariance(d, along**2, sl**2), body=ids)
        if rng is not None:
            obs.points = _noisy(p, d, along, sl, rng)
        return obs if max_points is None or rng is None else obs.thinned(max_points, rng)


@dataclass
class LaserScanner:
    """A laser scanner: ray casts over an azimuth x elevation raster around its z axis (the
    scanner's forward direction), range noise sigma (about 1 mm)."""

    world_T_scanner: np.ndarray
    azimuth_deg: float = 30.0  #: full horizontal span
    elevation_deg: float = 20.0  #: full vertical span
    columns: int = 120
    rows: int = 80
    sigma: float = 1e-3  #: m, range noise
    max_range: float = 4.0

    def rays(self) -> tuple[np.ndarray, np.ndarray]:
        az = np.radians(np.linspace(-0.5, 0.5, self.columns) * self.azimuth_deg)
        el = np.radians(np.linspace(-0.5, 0.5, self.rows) * self.elevation_deg)
        A, E = np.meshgrid(az, el)
        d_s = np.stack(
            [
                np.sin(A.ravel()) * np.cos(E.ravel()),
                np.sin(E.ravel()),
                np.cos(A.ravel()) * np.cos(E.ravel()),
            ],
            axis=1,
        )
        return self.world_T_scanner[:3, 3].copy(), d_s @ self.world_T_scanner[:3, :3].T

    def observe(
        self,
        world: SimWorld,
        rng: np.random.Generator | None,
        body: int | None = None,
        max_points: int | None = None,
    ) -> RayReading:
        origin, d = self.rays()
        hits = world.ray_cast(origin, origin + self.max_range * d)
        keep = hits["hit"] > 0.5
        if body is not None:
            keep &= hits["body"] == body
        p, d, ids = hits["world_p"][keep], d[keep], hits["body"][keep]
        n = len(p)
        along = np.full(n, self.sigma)
        lateral = np.full(n, 1e-5)  # the beam's direction is known far better than its range
        obs = RayReading("laser", p, _ray_frame_covariance(d, along**2, lateral**2), body=ids)
        if rng is not None:
            obs.points = _noisy(p, d, along, lateral, rng)
        return obs if max_points is None or rng is None else obs.thinned(max_points, rng)


def _noisy(
    p: np.ndarray, d: np.ndarray, along: np.ndarray, lateral: np.ndarray, rng: np.random.Generator
) -> np.ndarray:
    """Points moved by N(0, along^2) along their ray d and N(0, lateral^2) across it."""
    n = len(p)
    e = rng.normal(size=(n, 3))
    e_along = (e * d).sum(axis=1, keepdims=True)
    return p + along[:, None] * e_along * d + lateral[:, None] * (e - e_along * d)
