"""Analytic implicit shape potentials (the paper's "parametric ISP", section IV-B) and GPIS fits.

``SpherePotential``, ``CylinderPotential`` and ``BoxPotential`` are C++ potentials
(``cpp/gpis/shapes.hpp``): phi(d / scale) = 1 - exp(0.5 - 0.5 (d / scale + 1)^2) on a smooth signed
distance-like d, 0 on the surface, negative inside, rising to 1 far away. A scene object's own is
``obj.potential(placement)`` (:mod:`gpis_grasp.objects`); :func:`fitted_gpis` is a GPIS from noisy
samples of its surface.
"""

from __future__ import annotations

import numpy as np

from gpis_grasp import _core
from gpis_grasp._core import BoxPotential, CylinderPotential, ShapePotential, SpherePotential
from gpis_grasp.objects import SceneObject
from gpis_grasp.scene import Placement

__all__ = [
    "BoxPotential",
    "CylinderPotential",
    "ShapePotential",
    "SpherePotential",
    "fitted_gpis",
]


def fitted_gpis(
    obj: SceneObject,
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
    pts, nrm = obj.sample_surface(placement, count, rng)
    pts = pts + rng.normal(scale=noise, size=pts.shape)
    nrm = nrm + rng.normal(scale=normal_noise, size=nrm.shape)
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    gp = GPIS(_core.SquaredExponential(length_scale, 1.0), prior_mean=1.0)
    gp.add(pts, nrm, value_noise=max(noise, 1e-3) ** 2, gradient_noise=gradient_noise)
    return gp
