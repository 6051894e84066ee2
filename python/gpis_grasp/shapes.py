"""Analytic implicit shape potentials (the paper's "parametric ISP", section IV-B) and GPIS fits.

``SpherePotential``, ``CylinderPotential`` and ``BoxPotential`` are C++ potentials
(``cpp/gpis/shapes.hpp``): phi(d / scale) = 1 - exp(0.5 - 0.5 (d / scale + 1)^2) on a smooth signed
distance-like d, 0 on the surface, negative inside, rising to 1 far away. ``potential_for`` builds
the one for a scene object at a placement; ``fitted_gpis`` a GPIS from noisy surface samples.
"""

from __future__ import annotations

import math

import numpy as np

from gpis_grasp import _core
from gpis_grasp._core import BoxPotential, CylinderPotential, ShapePotential, SpherePotential
from gpis_grasp.scene import ObjectSpec, Placement

__all__ = [
    "BoxPotential",
    "CylinderPotential",
    "ShapePotential",
    "SpherePotential",
    "fitted_gpis",
    "potential_for",
    "sample_surface",
    "yaw_rotation",
]

#: Default length (m) mapping distance to the profile argument: f = 0.82 at 0.1 m, 0.39 at 0.03 m.
DEFAULT_SCALE = 0.1


def yaw_rotation(yaw: float) -> np.ndarray:
    """world_R_object (3, 3) for a rotation by yaw (rad) about world z."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def potential_for(
    spec: ObjectSpec, placement: Placement, scale: float = DEFAULT_SCALE
) -> ShapePotential:
    """The analytic potential of a scene object standing on the table at a placement."""
    if spec.kind not in ("ball", "can", "box"):
        raise ValueError(f"spec.kind is {spec.kind!r}, expected 'ball', 'can' or 'box'")
    centre = placement.centre(spec)
    if spec.kind == "ball":
        return SpherePotential(centre, spec.dims[0], scale)
    if spec.kind == "can":
        return CylinderPotential(centre, spec.dims[0], spec.dims[1], scale)
    if spec.kind == "box":
        return BoxPotential(
            centre, np.array(spec.dims, dtype=float), yaw_rotation(placement.yaw), scale
        )
    raise ValueError(f"spec.kind is {spec.kind!r}, expected 'ball', 'can' or 'box'")


def sample_surface(
    spec: ObjectSpec, placement: Placement, count: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Points (count, 3) uniformly by area on the exact surface, and their outward normals."""
    if count < 1:
        raise ValueError(f"count must be >= 1, got {count}")
    centre = placement.centre(spec)
    if spec.kind == "ball":
        n = rng.normal(size=(count, 3))
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        return centre + spec.dims[0] * n, n
    if spec.kind == "can":
        r, h = spec.dims
        side, cap = 2 * math.pi * r * h, math.pi * r * r
        kind = rng.choice(3, size=count, p=np.array([side, cap, cap]) / (side + 2 * cap))
        phi = rng.uniform(0, 2 * math.pi, count)
        rad = r * np.sqrt(rng.uniform(0, 1, count))
        pts = np.empty((count, 3))
        nrm = np.zeros((count, 3))
        s = kind == 0
        pts[s] = np.c_[r * np.cos(phi[s]), r * np.sin(phi[s]), rng.uniform(-h / 2, h / 2, s.sum())]
        nrm[s] = np.c_[np.cos(phi[s]), np.sin(phi[s]), np.zeros(s.sum())]
        for k, sign in ((1, 1.0), (2, -1.0)):
            s = kind == k
            pts[s] = np.c_[
                rad[s] * np.cos(phi[s]), rad[s] * np.sin(phi[s]), np.full(s.sum(), sign * h / 2)
            ]
            nrm[s, 2] = sign
        return centre + pts, nrm
    if spec.kind == "box":
        size = np.array(spec.dims, dtype=float)
        areas = np.array([size[1] * size[2], size[0] * size[2], size[0] * size[1]])
        axis = rng.choice(3, size=count, p=areas / areas.sum())
        sign = rng.choice([-1.0, 1.0], size=count)
        local = rng.uniform(-0.5, 0.5, (count, 3)) * size
        local[np.arange(count), axis] = 0.5 * sign * size[axis]
        nrm = np.zeros((count, 3))
        nrm[np.arange(count), axis] = sign
        R = yaw_rotation(placement.yaw)
        return centre + local @ R.T, nrm @ R.T
    raise ValueError(f"spec.kind is {spec.kind!r}, expected 'ball', 'can' or 'box'")


def fitted_gpis(
    spec: ObjectSpec,
    placement: Placement,
    count: int = 100,
    noise: float = 0.002,
    rng: np.random.Generator | None = None,
    length_scale: float = 0.05,
    normal_noise: float = 0.05,
    gradient_noise: float = 1.0,
) -> _core.GPIS:
    """A GPIS (prior mean 1, squared-exponential kernel) from ``count`` surface points with Gaussian
    position noise of std ``noise`` (m) and normals perturbed by std ``normal_noise``.

    The GPIS takes normals as unit gradients, while the bias 1 is reached within about one length
    scale (a slope near 1 / length_scale = 20): unit gradients observed tightly flatten f near the
    surface and leave spurious low regions outside, so they enter with variance ``gradient_noise``
    (default 1) and mainly orient the field."""
    from gpis_grasp.gpis import GPIS  # local: gpis.py imports nothing of this module

    rng = np.random.default_rng(1058390) if rng is None else rng
    pts, nrm = sample_surface(spec, placement, count, rng)
    pts = pts + rng.normal(scale=noise, size=pts.shape)
    nrm = nrm + rng.normal(scale=normal_noise, size=nrm.shape)
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    gp = GPIS(_core.SquaredExponential(length_scale, 1.0), prior_mean=1.0)
    gp.add(pts, nrm, value_noise=max(noise, 1e-3) ** 2, gradient_noise=gradient_noise)
    return gp
