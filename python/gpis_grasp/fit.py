"""One-call shape estimation: a GPIS whose prior mean is a superquadric fitted to the data.

A constant prior mean (the paper's bias) is positive everywhere, so the inside of an estimate is
negative only within about a length scale of the surface data, and the likelihood of surface data
prefers short length scales: estimates become shells. Here the prior mean is a primitive fitted
to the points and normals, about a signed distance (negative inside, slope 1 at the surface), and
the GP models the object's difference from it; hyperparameters are fitted in units of the
points' extent, so the estimate does not depend on the unit or the size.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from gpis_grasp import _core
from gpis_grasp.gpis import GPIS
from gpis_grasp.levelset import grid_points
from gpis_grasp.sparse_gpis import SparseGPIS
from gpis_grasp.tiled_gpis import TiledGPIS

__all__ = ["SuperquadricPotential", "fit_shape", "fit_superquadric"]

_TINY = 1e-300
# F (and G) below this are taken as this: its negative powers stay finite, so terms that vanish
# at the centre or on an axis come out 0 rather than 0 * inf.
_FLOOR = 1e-24


def _superquadric_F(u: np.ndarray, e1: float, e2: float, order: int) -> tuple:
    """F(u) = (|u1|^(2/e2) + |u2|^(2/e2))^(e2/e1) + |u3|^(2/e1) at u (N, 3) and, for order >= 1,
    2, its gradient (N, 3) and Hessian (N, 3, 3) in u."""
    p, q, k = 2.0 / e2, 2.0 / e1, e2 / e1
    a = np.abs(u)
    s = np.sign(u)
    t1, t2 = a[:, 0] ** p, a[:, 1] ** p
    G = np.maximum(t1 + t2, _FLOOR)
    Gk = G**k
    F = Gk + a[:, 2] ** q
    if order == 0:
        return F, None, None
    Gk1 = Gk / G
    d1 = p * a[:, :2] ** (p - 1.0) * s[:, :2]  # dG/du1, dG/du2
    grad = np.empty_like(u)
    grad[:, :2] = k * Gk1[:, None] * d1
    grad[:, 2] = q * a[:, 2] ** (q - 1.0) * s[:, 2]
    if order == 1:
        return F, grad, None
    H = np.zeros((len(u), 3, 3))
    Gk2 = Gk1 / G
    dd = p * (p - 1.0) * a[:, :2] ** (p - 2.0)
    H[:, :2, :2] = k * (k - 1.0) * Gk2[:, None, None] * d1[:, :, None] * d1[:, None, :]
    H[:, 0, 0] += k * Gk1 * dd[:, 0]
    H[:, 1, 1] += k * Gk1 * dd[:, 1]
    H[:, 2, 2] = q * (q - 1.0) * a[:, 2] ** (q - 2.0)
    return F, grad, H


def taper_profile(v: np.ndarray | float) -> np.ndarray | float:
    """h(v) = v (1 + v^8)^(-1/8): a superquadric's linear taper coordinate, about v within the
    shape (|v| <= 1; 0.917 at its ends) and bounded by 1 beyond it."""
    return v * (1.0 + v**8) ** (-0.125)


class SuperquadricPotential(_core.Potential):
    """A superquadric as a prior-mean potential, about a signed distance: 0 on the surface, < 0
    inside, growing about like the distance far away; smooth everywhere (analytic gradient and
    Hessian).

    Frame: z = rotation^T (x - centre), u = z / semi_axes; the surface is F(u) = 1 with
    F = (|u1|^(2/e2) + |u2|^(2/e2))^(e2/e1) + |u3|^(2/e1), exponents (e1, e2) in (0, 1] (1 round,
    small boxy; the surface is convex). r = F^(e1/2) is homogeneous of degree 1, so |z| / r is
    the distance from the centre to the surface along the ray through x (Jaklic, Leonardis,
    Solina 2000). With A = sqrt(|z|^2 + (delta a_g)^2), B = sqrt(r^2 + delta^2),
    B1 = sqrt(1 + delta^2) (a_g the semi-axes' geometric mean, delta = 0.5) the potential is
    scale B1 (A - B1 A / B): zero where r = 1, slope `scale` on a sphere's surface, about
    scale B1 (|z| - B1 |z| / r) far away, and smooth through the centre, where it is about
    -scale a_g. With saturate, tanh of that: the same zero set and slope at it, bounded by +-1
    like the analytic shape potentials (whose scale the controller's gains are set for).

    taper in (-1, 1) narrows the cross-section along the third axis (a cone, a bottle's
    shoulder: Jaklic et al.'s linear tapering, smoothly bounded beyond the ends so that the
    potential stays finite everywhere): z1 and z2 are divided by f = 1 + taper h(z3 / a3) before
    F, h = taper_profile (about v within the shape, 0.917 at its ends, bounded by 1), so
    a negative taper makes the top the narrow end. 0 (the default) is the plain superquadric.
    Tapered, r is no longer homogeneous: the zero set is exact, and radial_distance is a
    distance only near the surface.
    """

    def __init__(
        self,
        centre: ArrayLike,
        rotation: ArrayLike,
        semi_axes: ArrayLike,
        exponents: ArrayLike = (1.0, 1.0),
        scale: float = 1.0,
        saturate: bool = False,
        taper: float = 0.0,
    ) -> None:
        super().__init__()
        self.scale = float(scale)
        self.saturate = bool(saturate)
        if not (np.isfinite(self.scale) and self.scale > 0.0):
            raise ValueError(f"scale must be positive and finite, got {scale!r}")
        self.centre = np.asarray(centre, dtype=np.float64).reshape(3).copy()
        self.rotation = np.asarray(rotation, dtype=np.float64).reshape(3, 3).copy()
        self.semi_axes = np.asarray(semi_axes, dtype=np.float64).reshape(3).copy()
        self.exponents = np.asarray(exponents, dtype=np.float64).reshape(2).copy()
        if not (np.all(np.isfinite(self.semi_axes)) and np.all(self.semi_axes > 0.0)):
            raise ValueError(f"semi_axes must be positive and finite, got {self.semi_axes}")
        if not np.all((self.exponents > 0.0) & (self.exponents <= 1.0)):
            raise ValueError(f"exponents must be in (0, 1], got {self.exponents}")
        self.taper = float(taper)
        if not (np.isfinite(self.taper) and abs(self.taper) < 1.0):
            raise ValueError(f"taper must be in (-1, 1), got {taper!r}")
        self._delta = 0.5
        self._kappa = self._delta * float(np.prod(self.semi_axes) ** (1.0 / 3.0))

    def dim(self) -> int:
        return 3

    def evaluate_batch(self, points: np.ndarray, gradient: bool, hessian: bool) -> tuple:
        v, g, h = self._unscaled(points, gradient, hessian)
        k = self.scale
        if not self.saturate:
            if k == 1.0:
                return v, g, h
            return k * v, None if g is None else k * g, None if h is None else k * h
        t = np.tanh(k * v)
        dt = k * (1.0 - t * t)  # d tanh(k v) / d v
        grad = None if g is None else dt[:, None] * g
        hess = None
        if h is not None:
            hess = dt[:, None, None] * h - (2.0 * k * t * dt)[:, None, None] * (
                g[:, :, None] * g[:, None, :]
            )
        return t, grad, hess

    def _unscaled(self, points: np.ndarray, gradient: bool, hessian: bool) -> tuple:
        e1, e2 = self.exponents
        R = self.rotation
        z = (np.asarray(points) - self.centre) @ R
        inv_a = 1.0 / self.semi_axes
        order = 2 if hessian else (1 if gradient else 0)
        u, J, Hu = self._frame(z, order)
        F, dF, HF = _superquadric_F(u, e1, e2, order)
        F = np.maximum(F, _FLOOR)
        s = F**e1  # r^2 (homogeneous of degree 2 in z when untapered)
        d2 = self._delta**2
        B1 = np.sqrt(1.0 + d2)
        B = np.sqrt(s + d2)
        A = np.sqrt(np.einsum("nd,nd->n", z, z) + self._kappa**2)
        P = A / B
        value = B1 * (A - B1 * P)
        if order == 0:
            return value, None, None
        sF = e1 * s / F  # ds/dF
        ds_du = sF[:, None] * dF
        ds = ds_du * inv_a if J is None else np.einsum("nk,nkj->nj", ds_du, J)
        dA = z / A[:, None]
        dB = ds / (2.0 * B[:, None])
        dP = dA / B[:, None] - (A / B**2)[:, None] * dB
        grad = (B1 * (dA - B1 * dP)) @ R.T
        if order == 1:
            return value, grad, None

        def outer(x: np.ndarray, y: np.ndarray) -> np.ndarray:
            return x[:, :, None] * y[:, None, :]

        sFF = e1 * (e1 - 1.0) * s / F**2
        Hs_u = sF[:, None, None] * HF + sFF[:, None, None] * outer(dF, dF)
        if J is None:
            Hs = Hs_u * np.outer(inv_a, inv_a)
        else:
            Hs = np.einsum("nki,nkl,nlj->nij", J, Hs_u, J) + np.einsum("nk,nkij->nij", ds_du, Hu)
        HB = Hs / (2.0 * B[:, None, None]) - outer(ds, ds) / (4.0 * B**3)[:, None, None]
        HA = (np.eye(3)[None] - outer(dA, dA)) / A[:, None, None]
        HP = (
            HA / B[:, None, None]
            - (outer(dA, dB) + outer(dB, dA)) / (B**2)[:, None, None]
            - (A / B**2)[:, None, None] * HB
            + (2.0 * A / B**3)[:, None, None] * outer(dB, dB)
        )
        H = np.einsum("ij,njk,lk->nil", R, B1 * (HA - B1 * HP), R)
        return value, grad, H

    def _frame(self, z: np.ndarray, order: int) -> tuple:
        """The shape's coordinates u (N, 3) at z (N, 3) in its frame and, when tapered, their
        Jacobian du/dz (N, 3, 3) (order >= 1) and second derivatives (N, 3, 3, 3) (order 2);
        untapered u = z / semi_axes and both are None (diagonal and zero)."""
        a = self.semi_axes
        if self.taper == 0.0:
            return z * (1.0 / a), None, None
        t = self.taper
        v = z[:, 2] / a[2]
        q = 1.0 + v**8
        f = 1.0 + t * taper_profile(v)
        g = 1.0 / f
        u = np.column_stack([z[:, 0] * g / a[0], z[:, 1] * g / a[1], v])
        if order == 0:
            return u, None, None
        dh = q ** (-1.125)  # dh/dv
        df = t * dh / a[2]
        dg = -df * g * g
        n = len(z)
        J = np.zeros((n, 3, 3))
        J[:, 0, 0] = g / a[0]
        J[:, 1, 1] = g / a[1]
        J[:, 0, 2] = z[:, 0] * dg / a[0]
        J[:, 1, 2] = z[:, 1] * dg / a[1]
        J[:, 2, 2] = 1.0 / a[2]
        if order == 1:
            return u, J, None
        d2h = -9.0 * v**7 * q ** (-2.125)
        d2f = t * d2h / a[2] ** 2
        d2g = (2.0 * df * df * g - d2f) * g * g
        Hu = np.zeros((n, 3, 3, 3))
        for k in (0, 1):
            Hu[:, k, k, 2] = Hu[:, k, 2, k] = dg / a[k]
            Hu[:, k, 2, 2] = z[:, k] * d2g / a[k]
        return u, J, Hu

    def radial_distance(self, points: np.ndarray) -> np.ndarray:
        e1, e2 = self.exponents
        z = (np.asarray(points) - self.centre) @ self.rotation
        u = z / self.semi_axes if self.taper == 0.0 else self._frame(z, 0)[0]
        F = np.maximum(_superquadric_F(u, e1, e2, 0)[0], _TINY)
        r = F ** (0.5 * e1)
        return (r - 1.0) * np.linalg.norm(z, axis=1) / r

    def __reduce__(self) -> tuple:
        return (
            type(self),
            (
                self.centre,
                self.rotation,
                self.semi_axes,
                self.exponents,
                self.scale,
                self.saturate,
                self.taper,
            ),
        )

    def __repr__(self) -> str:
        scale = "" if self.scale == 1.0 else f", scale={self.scale:g}"
        scale += ", saturate=True" if self.saturate else ""
        scale += f", taper={self.taper:.3g}" if self.taper else ""
        return (
            f"SuperquadricPotential(centre={np.round(self.centre, 6).tolist()}, "
            f"semi_axes={np.round(self.semi_axes, 6).tolist()}, "
            f"exponents={np.round(self.exponents, 3).tolist()}{scale})"
        )


def _rotvec_matrix(w: np.ndarray) -> np.ndarray:
    """Rodrigues' formula: the rotation by |w| about w / |w|."""
    t = float(np.linalg.norm(w))
    if t < 1e-12:
        return np.eye(3)
    k = w / t
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + np.sin(t) * K + (1.0 - np.cos(t)) * (K @ K)


def _matrix_rotvec(R: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(R).as_rotvec()


EXPONENT_BOUNDS = (0.25, 1.0)
#: starts of the exponents (e1, e2), each from the best ellipsoid
EXPONENT_STARTS = ((1.0, 1.0), (0.5, 0.5), (0.5, 1.0), (1.0, 0.5))
HYPER_POINTS = 300  #: hyperparameters are fitted to at most this many of the points
#: With more points than HYPER_POINTS, the fit on HYPER_POINTS starts from the hyperparameters
#: fitted to this many of them (1/27 of the cost per step) and stops once a step gains less than
#: HYPER_FTOL of the likelihood: on the tuning objects with 30 000 points, 8-15 steps on 300
#: points instead of 24-31, within 0.2 nats of the optimum (bench/bench_dense.py, quality).
WARM_START_POINTS = 100
HYPER_FTOL = 1e-5
FIT_POINTS = 200  #: the primitive is fitted to at most this many of the points (evenly chosen)


def fit_superquadric(
    points: np.ndarray, normals: np.ndarray | None, exponents: bool = True
) -> SuperquadricPotential:
    """The superquadric nearest the points (radial distance) and normals (direction of grad F):
    an ellipsoid from two starts, then, if exponents, the exponents freed from four."""
    from scipy.optimize import least_squares

    c0 = 0.5 * (points.min(axis=0) + points.max(axis=0))
    E = float(np.max(np.ptp(points, axis=0)))
    keep = np.unique(np.linspace(0, len(points) - 1, min(len(points), FIT_POINTS)).astype(int))
    x = (points[keep] - c0) / E
    nrm = None if normals is None else normals[keep]
    if nrm is not None:  # the sphere whose normals fit best: x_i - R n_i = c
        A = np.zeros((3 * len(x), 4))
        A[:, :3] = np.tile(np.eye(3), (len(x), 1))
        A[:, 3] = nrm.ravel()
        sol = np.linalg.lstsq(A, x.ravel(), rcond=None)[0]
        c_init, r_init = sol[:3], abs(sol[3])
    else:
        c_init = x.mean(axis=0)
        r_init = float(np.mean(np.linalg.norm(x - c_init, axis=1)))
    r_init = float(np.clip(r_init, 0.05, 1.0))
    w, V = np.linalg.eigh(np.cov((x - c_init).T))
    if np.linalg.det(V) < 0:
        V[:, 0] *= -1
    rv = _matrix_rotvec(V)
    wn = 0.3  # normal residuals (unitless) against distances (in extents)

    def resid(th: np.ndarray, e: np.ndarray) -> np.ndarray:
        c, R, a = th[:3], _rotvec_matrix(th[3:6]), np.exp(th[6:9])
        z = (x - c) @ R
        F, dF, _ = _superquadric_F(z / a, e[0], e[1], 1 if nrm is not None else 0)
        F = np.maximum(F, _TINY)
        r = F ** (0.5 * e[0])
        d = (r - 1.0) * np.linalg.norm(z, axis=1) / r
        if nrm is None:
            return d
        g = (dF / a) @ R.T
        g /= np.maximum(np.linalg.norm(g, axis=1, keepdims=True), _TINY)
        return np.concatenate([d, wn * (g - nrm).ravel()])

    def solve(th0: np.ndarray, free_exponents: bool) -> Any:
        opts = dict(loss="soft_l1", f_scale=0.05, max_nfev=60)
        if not free_exponents:
            return least_squares(lambda t: resid(t, np.ones(2)), th0[:9], **opts), np.ones(2)
        lo = np.r_[np.full(9, -np.inf), np.full(2, EXPONENT_BOUNDS[0])]
        hi = np.r_[np.full(9, np.inf), np.full(2, EXPONENT_BOUNDS[1])]
        th0 = np.clip(th0, lo + 1e-9, hi - 1e-9)
        res = least_squares(lambda t: resid(t[:9], t[9:]), th0, bounds=(lo, hi), **opts)
        return res, res.x[9:]

    best = None
    for ax in (np.full(3, r_init), np.sqrt(3 * np.maximum(w, 1e-6))):
        res, e = solve(np.r_[c_init, rv, np.log(ax)], False)
        if best is None or res.cost < best[0].cost:
            best = (res, e)
    if exponents:
        th = best[0].x[:9]
        for e0 in EXPONENT_STARTS:
            res, e = solve(np.r_[th, e0], True)
            if res.cost < best[0].cost:
                best = (res, e)
    th, e = best[0].x[:9], best[1]
    return SuperquadricPotential(c0 + E * th[:3], _rotvec_matrix(th[3:6]), E * np.exp(th[6:9]), e)


#: Length scales are fitted within these bounds, in extents of the points. Longer ones let the
#: residual swing far from the primitive where no data are (a rounded box, 300 points: IoU 0.70 at
#: 1 extent, 0.99 at 0.5, for 31 nats of likelihood).
LENGTH_SCALE_BOUNDS = (0.03, 0.5)
#: ... and at most this many of the fitted superquadric's smallest semi-axis: a longer residual
#: spills past the sides of a thin object (a 1 x 0.25 x 0.2 bar: IoU 0.29 at 0.4 extents, 0.99 at
#: this cap, 0.2).
THICKNESS_LENGTH_SCALES = 2.0
#: Multipliers on the given noises are fitted within these: at least 1, since the sensor's noise
#: is there whatever the model; below it the likelihood can interpolate noisy points and discount
#: the normals (a 1 cm duck, 2 mm noise: value noise x 0.001, IoU 0.32 against Poisson's 0.74).
NOISE_SCALE_BOUNDS = (1.0, 1e3)
#: The kernel's standard deviation is fitted within these bounds, in extents.
SIGMA_BOUNDS = (1e-2, 1.0)
#: method="auto" conditions on all points with the exact GP up to this many points and with
#: SparseGPIS above, where the sparse one is faster (bench/bench_dense.py, crossover: conditioning
#: and a 48^3 grid take 0.6-0.7 x the exact GP's time at 500 points, 1.8-2.2 x less at 1000,
#: 4.2-4.3 x less at 2000) and its mean within 3e-4 of the object's size of the exact one on the
#: surface.
SPARSE_ABOVE = 1000
#: ... and with a TiledGPIS above this many, which no process holds whole: one SparseGPIS of
#: 10^5 surface points with normals holds 3.5 GB of experts (bench/bench_dense.py, scale).
TILED_ABOVE = 200_000
#: Above SPARSE_ABOVE points the SparseGPIS on all points takes as its prior mean the exact GP
#: on the hyperparameter points (whose residual reaches about three length scales off its data,
#: where the sparse one's reaches a coarse cell or two: concave regions far from the data then
#: follow the exact GP, not the convex superquadric), and this fraction of the fitted length
#: scale (the fit on HYPER_POINTS points sees no detail at the spacing of many more), or less
#: where the points lie closer: DENSE_SPACINGS times the ratio of their spacing to that of the
#: HYPER_POINTS (sqrt(HYPER_POINTS / N) for N points on a surface): 0.7 up to 5500 points, 0.52
#: at 10^4, 0.3 at 30 000. On the tuning objects (bench/bench_dense.py, quality): with 30 000
#: scanned points 0.3 gave a higher volume IoU than 0.5 and than 0.7 on nine of ten; with 10^4
#: 0.52 at least 0.7's on all ten; with 1500 0.7 higher than 0.3 on five, lower on three
#: (docs/sparse_gpis.md). A TiledGPIS keeps DENSE_LENGTH_SCALE: at 10^6 points (0.05 of the
#: length scale) its resolution-128 mesh of the duck had an edge of four faces.
DENSE_LENGTH_SCALE = 0.7
DENSE_SPACINGS = 3.0
#: Above SPARSE_ABOVE points with normals, the dense fit is told which side of the surface it is
#: on where it is wrong, by the points' generalised winding number (_core.winding_numbers of
#: SIDE_SOURCES of them, each standing for its share of the area; > 0.8 inside, < 0.2 outside):
#: at grid points (SIDE_FAR_GRID or SIDE_NEAR_GRID along the longest side) whose mean is on the
#: other side, or shallower than SIDE_DEPTH of the distance to the nearest point, a value
#: observation of that distance with the winding number's sign (sd a quarter of it). First the
#: prior GP, at grid points farther than SIDE_FAR extents from every point (at most SIDE_FAR_MAX
#: of them): its convex superquadric fills hollows, and where its inside is shallow the sparse
#: GP's coarse level lifts it above zero. Then a SparseGPIS itself (not a TiledGPIS, whose tiles
#: are fitted where a prediction needs them), at grid points SIDE_NEAR extents from the points:
#: there its length scale merges the two faces of a thin wall. Neither comes closer to the
#: points than twice their spacing (a grid point there may be on the surface between them); with
#: fit_shape(winding=False), neither runs. With 30 000 scanned points
#: (bench/bench_dense.py, quality) the tuning set's L-bracket went from 0.877 to 0.997 and the
#: other nine tuning objects stayed within 0.0001 or rose; the report set's thin concave box
#: from 0.275 to 0.994 (docs/sparse_gpis.md)
SIDE_SOURCES = 4000
SIDE_DEPTH = 0.5
SIDE_FAR_GRID = 32
SIDE_FAR = 0.03
SIDE_FAR_MAX = 1000
SIDE_NEAR_GRID = 64
SIDE_NEAR = (0.015, 0.05)
#: the far grid points' distance is taken to at most this many of the points (long by about
#: their spacing, a few thousandths of the extent)
SIDE_NEAREST = 20_000


def _dense_length_fraction(surface_points: int) -> float:
    """The dense GP's length scale over the fitted one for this many surface points."""
    spacing = math.sqrt(HYPER_POINTS / max(surface_points, 1))
    return min(DENSE_LENGTH_SCALE, DENSE_SPACINGS * spacing)


def _side_observations(
    gp: Any,
    pts: np.ndarray,
    nrm: np.ndarray,
    extent: float,
    resolution: int,
    band: tuple[float, float],
    most: int | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """The value observations (points, values, value noise; docstring of SIDE_SOURCES) at the
    points of a grid of `resolution` along the longest side of the box of surface points pts
    (N, 3) (outward normals nrm) and 0.05 extents around, whose distance to the points lies in
    band (extents, the upper end inf or not; the lower one at least twice the points' spacing, so
    that no grid point lies on the surface between them), where gp's mean is on the wrong side
    or shallow: at most `most` of them. None when there are none."""
    from scipy.spatial import cKDTree

    if most is not None and most <= 0:
        return None
    tree = cKDTree(pts)
    n = len(pts)
    rng = np.random.default_rng(0)
    src = np.arange(n)
    if n > SIDE_SOURCES:
        src = np.sort(rng.choice(n, SIDE_SOURCES, replace=False))
    # the area about a source: a disc out to its 8th neighbour holds 8 points; each of the
    # sources, drawn uniformly, stands for n / len(src) points
    area = math.pi * tree.query(pts[src], k=min(9, n))[0][:, -1] ** 2 / 8.0
    near = max(band[0] * extent, 2.0 * math.sqrt(float(np.median(area))))
    far = band[1] * extent
    if not near < far:
        return None
    box = np.stack([pts.min(axis=0) - 0.05 * extent, pts.max(axis=0) + 0.05 * extent])
    sides = box[1] - box[0]
    counts = np.maximum(2, np.round(resolution * sides / sides.max())).astype(int)
    grid = grid_points(box, counts)[1]
    # a search bounded by the distance is fast; an unbounded one from far inside a dense cloud
    # visits much of it (20 s for a 32^3 grid in 10^6 points on a sphere)
    if math.isfinite(far):
        dist = tree.query(grid, distance_upper_bound=far)[0]
        keep = np.isfinite(dist) & (dist > near)
        probes, dist = grid[keep], dist[keep]
    else:
        probes = grid[~np.isfinite(tree.query(grid, distance_upper_bound=near)[0])]
        few = pts if n <= SIDE_NEAREST else pts[rng.choice(n, SIDE_NEAREST, replace=False)]
        dist = cKDTree(few).query(probes)[0]
    if not len(probes):
        return None
    w = _core.winding_numbers(pts[src], nrm[src], area * (n / len(src)), probes)
    mean = np.asarray(gp.predict(probes, gradient=False, variance=False).mean)
    # +1 outside, -1 inside where the winding number is clear; the mean should be about the
    # distance there, with that sign
    side = np.where(w < 0.2, 1.0, np.where(w > 0.8, -1.0, 0.0))
    wrong = np.flatnonzero((side != 0.0) & (side * mean < SIDE_DEPTH * dist))
    if not len(wrong):
        return None
    if most is not None and len(wrong) > most:
        wrong = np.sort(rng.choice(wrong, most, replace=False))
    d = dist[wrong]
    return probes[wrong], side[wrong] * d, (0.25 * d) ** 2


def _hyperparameter_options(extent: float, prior_mean: Any) -> dict[str, Any]:
    """fit_hyperparameters' arguments for fit_shape: the bounds in units of the extent."""
    lo, hi = LENGTH_SCALE_BOUNDS
    hi = hi * extent
    if isinstance(prior_mean, SuperquadricPotential):
        hi = min(hi, THICKNESS_LENGTH_SCALES * float(np.min(prior_mean.semi_axes)))
    slo, shi = SIGMA_BOUNDS
    return dict(
        fit_variance=True,
        fit_noise=True,
        noise_scale_bounds=NOISE_SCALE_BOUNDS,
        maxiter=30,
        length_scale_bounds=(lo * extent, max(hi, 2.0 * lo * extent)),
        variance_bounds=((slo * extent) ** 2, (shi * extent) ** 2),
    )


def _fitted_hyperparameters(
    conditioned: Any, sub: np.ndarray, n: int, options: dict[str, Any], warm_start: bool = True
) -> GPIS:
    """The exact GP on points `sub` (of n) with its hyperparameters fitted; conditioned(index,
    hyperparameters or None) makes a GPIS on points `index`. With n > HYPER_POINTS (and
    warm_start) the fit starts from one on WARM_START_POINTS of them."""
    start = None
    if warm_start and n > HYPER_POINTS:
        few = sub[np.unique(np.linspace(0, len(sub) - 1, WARM_START_POINTS).astype(int))]
        warm = conditioned(few, None)
        warm.fit_hyperparameters(**options)
        start = warm.hyperparameters
    gp = conditioned(sub, start)
    gp.fit_hyperparameters(**options, ftol=None if start is None else HYPER_FTOL)
    return gp


def _checked(name: str, x: ArrayLike, shape: tuple[int | None, ...]) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim != len(shape) or any(s is not None and s != t for s, t in zip(shape, a.shape)):
        dims = ["N" if s is None else str(s) for s in shape]
        want = f"({dims[0]},)" if len(dims) == 1 else "(" + ", ".join(dims) + ")"
        raise ValueError(f"{name} has shape {a.shape}: expected {want}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} holds NaN or inf")
    return a


def _noise(name: str, x: ArrayLike, n: int, per_axis: bool) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    ok = a.ndim == 0 or a.shape == (n,) or (per_axis and a.shape == (n, 3))
    if not ok:
        extra = f" or ({n}, 3)" if per_axis else ""
        raise ValueError(f"{name} has shape {a.shape}: expected a scalar, ({n},){extra}")
    if not np.all(np.isfinite(a)) or np.any(a < 0.0):
        raise ValueError(f"{name} must be finite and non-negative (variances)")
    return a


def fit_shape(
    points: ArrayLike,
    normals: ArrayLike | None = None,
    values: ArrayLike | None = None,
    value_noise: ArrayLike | None = None,
    gradient_noise: ArrayLike = 1e-2,
    prior: str | _core.Potential = "auto",
    kernel: _core.Kernel | None = None,
    method: str = "auto",
    winding: bool = True,
) -> GPIS | SparseGPIS | TiledGPIS:
    """A solid, closed shape estimate from 3D surface points, with its hyperparameters chosen.

    points (N, 3), N >= 3, in any unit (metres for the rest of the project); normals (N, 3)
    outward, any length (normalised), or None; values (N,) observed f (0 on the surface, the
    default; off-surface values read as signed distances) or None. value_noise: variance of f at
    each point, scalar or (N,) (default (1e-3 extent)^2, extent = the points' largest bounding-box
    side); gradient_noise: variance of each normal's components, scalar, (N,) or (N, 3) (0.01 is
    about 0.1 rad). prior: "auto" or "superquadric" (a superquadric fitted to the points and
    normals), "ellipsoid" (its exponents fixed at 1), or any Potential that is negative inside.
    kernel: the covariance's kind (default Matern52); its hyperparameters are refitted.
    method: "exact" conditions on all points with a GPIS, "sparse" with a SparseGPIS (local
    exact GPs blended smoothly: same model, memory and time linear in N), "tiled" with a
    TiledGPIS (the SparseGPIS cut into tiles fitted when a prediction needs them, here or on a
    Dask cluster), "auto" (the default) with the exact one up to SPARSE_ABOVE points, the sparse
    one up to TILED_ABOVE and the tiled one above. The hyperparameters are fitted with the exact
    GP on at most 300 of the points either way. Above SPARSE_ABOVE points the sparse or tiled
    GP's prior mean is that exact GP on the 300 points (so its reach decides far from the data),
    and its length scale DENSE_LENGTH_SCALE of theirs, the sparse one's shorter where the points
    lie closer (DENSE_SPACINGS). With normals and `winding`, both are then
    told the side of the surface by the points' winding number where they are wrong or shallow
    off the surface (SIDE_SOURCES): the returned GP holds those value observations after the
    points. The winding number needs every normal pointing out: pass winding=False for normals
    whose orientation may flip (estimated ones on thin parts).

    The returned GPIS has the prior as its mean, so f is negative inside far from the data too,
    and f reads as a signed distance near the surface (slope 1 along the normals). The length
    scale, the kernel's variance and multipliers (at least 1) on both noises maximise the marginal
    likelihood (on at most 300 of the points) within LENGTH_SCALE_BOUNDS (and twice the
    superquadric's smallest semi-axis) and SIGMA_BOUNDS, in extents, so the result does not
    depend on the unit or the size. Its variance is the GP's belief about f:
    see docs/shape_fitting.md for how well calibrated it is. Raises ValueError naming the argument
    for NaN or inf, mismatched shapes, fewer than 3 points, or points that are all the same.
    """
    if method not in ("auto", "exact", "sparse", "tiled"):
        raise ValueError(f"method must be 'auto', 'exact', 'sparse' or 'tiled', got {method!r}")
    pts = _checked("points", points, (None, 3))
    n = len(pts)
    if n < 3:
        raise ValueError(f"points has {n} rows: fit_shape needs at least 3 points")
    E = float(np.max(np.ptp(pts, axis=0)))
    if not E > 0.0:
        raise ValueError("points are all the same point: there is no shape to fit")
    nrm = None
    if normals is not None:
        nrm = _checked("normals", normals, (n, 3))
        length = np.linalg.norm(nrm, axis=1)
        if np.any(length == 0.0):
            raise ValueError(f"normals has {int(np.sum(length == 0.0))} zero vectors")
        nrm = nrm / length[:, None]
    vals = None if values is None else _checked("values", values, (n,))
    vn = (1e-3 * E) ** 2 if value_noise is None else value_noise
    vn = np.broadcast_to(_noise("value_noise", vn, n, False), (n,))
    gn = _noise("gradient_noise", gradient_noise, n, True)
    if isinstance(prior, _core.Potential):
        prior_mean = prior
    elif prior in ("auto", "superquadric", "ellipsoid"):
        on_surface = np.ones(n, bool) if vals is None else vals == 0.0
        if np.count_nonzero(on_surface) < 3:
            on_surface[:] = True
        prior_mean = fit_superquadric(
            pts[on_surface],
            None if nrm is None else nrm[on_surface],
            exponents=prior != "ellipsoid",
        )
    else:
        raise ValueError(
            f"prior must be 'auto', 'superquadric', 'ellipsoid' or a Potential, got {prior!r}"
        )
    if kernel is not None and not isinstance(kernel, _core.Kernel):
        raise ValueError(f"kernel must be a Kernel such as Matern52(0.05), got {kernel!r}")
    k = (kernel or _core.Matern52(1.0)).with_parameters(0.2 * E, (0.05 * E) ** 2)
    sub = np.unique(np.linspace(0, n - 1, min(n, HYPER_POINTS)).astype(int))

    kind = method  # of the GP conditioned on all points
    if method == "auto":
        kind = "exact" if n <= SPARSE_ABOVE else "sparse" if n <= TILED_ABOVE else "tiled"

    def conditioned(
        index: np.ndarray,
        kern: _core.Kernel,
        h: _core.Hyperparameters | None = None,
        final: bool = False,
        prior_of_final: _core.Potential | None = None,
    ) -> GPIS | SparseGPIS | TiledGPIS:
        model = {"exact": GPIS, "sparse": SparseGPIS, "tiled": TiledGPIS}[
            kind if final else "exact"
        ]
        gp = model(kern, prior_mean if prior_of_final is None else prior_of_final)
        if h is not None:  # before the points, so that they are factorised once
            gp.set_hyperparameters(h)
        g = gn if gn.ndim == 0 else gn[index]
        gp.add(
            pts[index],
            normals=None if nrm is None else nrm[index],
            values=None if vals is None else vals[index],
            value_noise=vn[index],
            gradient_noise=g,
        )
        return gp

    gp = _fitted_hyperparameters(
        lambda index, h: conditioned(index, k, h), sub, n, _hyperparameter_options(E, prior_mean)
    )
    if len(sub) < n or method in ("sparse", "tiled"):
        h = gp.hyperparameters
        if kind != "exact" and n > SPARSE_ABOVE:  # dense: on the exact GP of the 300 points
            on = np.ones(n, bool) if vals is None else vals == 0.0  # surface points
            n_on = int(np.count_nonzero(on))
            sided = winding and nrm is not None and n_on >= 3
            # A TiledGPIS does not take the side observations next to the points (below), which
            # keep thin parts' faces apart at the shorter length scales: it keeps 0.7.
            fraction = _dense_length_fraction(n_on) if kind == "sparse" else DENSE_LENGTH_SCALE
            d = _core.Hyperparameters(
                fraction * h.length_scale,
                h.variance,
                h.value_noise_scale,
                h.gradient_noise_scale,
                h.normal_scale,
            )
            kern = k.with_parameters(d.length_scale, d.variance)
            if sided:
                far = (SIDE_FAR, math.inf)
                side = _side_observations(gp, pts[on], nrm[on], E, SIDE_FAR_GRID, far, SIDE_FAR_MAX)
                if side is not None:
                    gp.add(side[0], values=side[1], value_noise=side[2])
            final = conditioned(np.arange(n), kern, d, final=True, prior_of_final=gp)
            if sided and kind == "sparse":
                # next to the points, where the sparse GP merges close faces (not a TiledGPIS:
                # reading its mean there would fit every tile in this process)
                side = _side_observations(
                    final, pts[on], nrm[on], E, SIDE_NEAR_GRID, SIDE_NEAR, None
                )
                if side is not None:
                    final.add(side[0], values=side[1], value_noise=side[2])
            return final
        gp = conditioned(np.arange(n), k.with_parameters(h.length_scale, h.variance), h, final=True)
    return gp
