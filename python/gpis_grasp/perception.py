"""Perception for the grasp: sensor readings become GP observations, the shape estimate the
controller follows, and its refinement by touch.

:func:`estimate_shape` builds the controller's potential from one stereo reading (the segmented,
thinned points of the visible side), per estimate kind:

- ``"gpis"``: a GPIS (prior mean 1, or a sphere guessed from the silhouette) conditioned on
  - the stereo points as value-zero observations, their depth noise entering as value noise
    through the slope of f at the surface (``normal_scale``), since the GP has no gradient yet;
  - optionally, **free space along the stereo rays** (``free_space``): the segment between the
    camera and each hit is empty, so a few points at known distances d before the hit get
    f = normal_scale * d * ``free_cos`` (capped below the bias), with noise that covers the hit's
    own depth error and the unknown incidence angle (Steinke et al., Williams & Fitzgibbon use
    off-surface points the same way);
  - optionally, **the table** (``table_free_space``): the object stands on the table, so a layer
    of points ``table_depth`` below the table top, under and around the points' footprint, gets
    f = normal_scale * table_depth (the signed distance to a bottom face on the table);
  - optionally, **an interior axis** (``interior``): a completion prior for the unseen side.
- ``"primitive"``: the paper's real-robot mode, a primitive (ball, upright can or box) fitted to
  the points by least squares (:func:`fit_primitive`);
- ``"gpis+primitive"``: a GPIS whose prior mean is that primitive, with the same observations.

Touch (:class:`TouchFusion`): each tactile reading's contacts become observations with normals
(:func:`touch_observations`); those farther than ``spacing`` from every touch used are added to the
GPIS as they happen (:func:`fuse_touches`: point + normal, about 0.5 mm), registered to the
estimate first (:func:`register_touches`), and then with the registration's error (3 mm) too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any, Callable

import numpy as np

import gpis_grasp as gg
from gpis_grasp import _core
from gpis_grasp._arrays import real_array
from gpis_grasp.objects import PRIMITIVES, Placement, Primitive
from gpis_grasp.scene import TABLE_TOP_Z
from gpis_grasp.sensors import RayReading

if TYPE_CHECKING:
    from gpis_grasp.sim import TactileState

__all__ = [
    "ESTIMATES",
    "FusionConfig",
    "Observation",
    "PerceptionConfig",
    "CONSTANT_PRIOR",
    "TRUSTED_PERCEPTION",
    "TouchFusion",
    "estimate_shape",
    "fit_primitive",
    "free_space_observations",
    "fuse_touches",
    "is_gpis",
    "interior_observations",
    "select_new_touches",
    "smooth_points",
    "sphere_prior",
    "stereo_normals",
    "table_observations",
    "touch_consistent",
    "touch_position_variance",
    "touch_observations",
    "register_touches",
    "view_superquadric",
]

#: The view superquadric's taper (fit.SuperquadricPotential) is refined from the untapered fit and
#: kept only when it lowers the fit's cost to this fraction or less: the extra degree of freedom
#: lowers any fit's cost a little. At 20 random placements and sizes (tuning seeds 77 and 78) the
#: cone's costs fell to 0.53-0.79, those of ball, can, box, capsule, hexagonal prism, cup,
#: bracket, ring, duck and bunny to 0.88 or more (docs/perception.md).
VIEW_TAPER_GAIN = 0.8
#: The taper's bound: 0.9 leaves the narrow end a tenth of the wide one's width.
VIEW_TAPER_BOUND = 0.9

#: The shape estimates :func:`estimate_shape` builds from a stereo reading.
ESTIMATES = ("gpis", "primitive", "gpis+primitive")


@dataclass(frozen=True)
class PerceptionConfig:
    """How the stereo reading becomes the controller's potential (:func:`estimate_shape`)."""

    noise: bool = True  #: sensor noise on (False: perfect stereo and touch)
    stereo_points: int = 250  #: the reading is thinned to this many points
    #: GPIS kernel length scale (m); None: the mode's preset (3 cm about the view superquadric,
    #: whose residual only touches correct, locally; 5 cm otherwise)
    length_scale: float | None = None
    #: GPIS kernel signal variance (f^2), the scale of the residual about the prior mean; None:
    #: the mode's preset (1 about the constant bias; 1e-3 about a fitted primitive, whose residual
    #: is a few mm: with 1, the stereo points' depth scatter, all at f = 0, cancels the
    #: primitive's slope at the surface)
    kernel_variance: float | None = None
    normal_scale: float = 10.0  #: grad f = normal_scale * n: f rises ~1 over 10 cm, as the bias
    #: std of weak "faces the camera" normals for the stereo points, or None for value-only points
    stereo_normal_sigma: float | None = None
    #: the prior mean of a "gpis" estimate: "superquadric" (:func:`view_superquadric`, fitted to
    #: the view), "sphere" (:func:`sphere_prior`) or "constant" (1, the paper's bias)
    prior_mean: str = "superquadric"
    #: project each stereo point onto the plane of its this many nearest points
    #: (:func:`smooth_points`; 0: off)
    smoothing: int = 0
    surface_offset: float = 0.0  #: m: stereo points get f = normal_scale * this
    free_space: bool = False  #: free-space observations along the stereo rays
    free_distances: tuple[float, ...] = (0.02, 0.04, 0.08)  #: m before each hit
    free_cos: float = 0.7  #: f = normal_scale * d * this (the unknown incidence angle)
    free_cap: float = 0.9  #: free-space values stay below the bias 1
    free_rel: float = 0.3  #: free-space value std: normal_scale * (depth sigma + rel * d)
    free_every: int = 2  #: every n-th stereo ray gets free-space points
    table_free_space: bool = False  #: a layer of free-space points below the table top
    table_depth: float = 0.02  #: m below the table top
    table_margin: float = 0.06  #: m around the stereo points' footprint
    table_spacing: float = 0.02  #: m grid spacing
    table_sigma: float = 0.005  #: m, as a distance (value std normal_scale * this)
    interior: bool = False  #: completion prior: inside points on the object's guessed axis
    interior_depth: float = 0.5  #: their value: -normal_scale * this * the silhouette half-width
    interior_sigma: float = 0.01  #: m, as a distance (value std normal_scale * this)
    fit_length_scale: bool = False  #: fit the length scale to the stereo data (likelihood)
    #: condition the GPIS on the stereo points (and the off-surface observations); False leaves
    #: them to the prior mean they were fitted into; None: False about the view superquadric,
    #: True otherwise (docs/perception.md: the points' depth scatter, all at f = 0, costs the
    #: superquadric's shape more than it adds)
    stereo_observations: bool | None = None
    length_scale_bounds: tuple[float, float] = (0.02, 0.15)
    #: the view superquadric's taper is kept when it lowers the fit's cost to this fraction or
    #: less (:data:`VIEW_TAPER_GAIN`; 0: never tapered)
    view_taper_gain: float = VIEW_TAPER_GAIN

    def __post_init__(self) -> None:
        _check_finite_fields(self)
        if not 0.0 <= self.view_taper_gain <= 1.0:
            raise ValueError(
                f"PerceptionConfig.view_taper_gain must be in [0, 1], got {self.view_taper_gain!r}"
            )
        if self.prior_mean not in PRIOR_MEANS:
            raise ValueError(
                f"PerceptionConfig.prior_mean is {self.prior_mean!r}, expected one of "
                f"{', '.join(PRIOR_MEANS)}"
            )
        if self.stereo_points < 1:
            raise ValueError(
                f"PerceptionConfig.stereo_points must be >= 1, got {self.stereo_points!r}"
            )
        _check_range(self, positive=("normal_scale", "table_spacing"))
        if self.length_scale is not None and not self.length_scale > 0:
            raise ValueError(
                f"PerceptionConfig.length_scale must be positive or None, got {self.length_scale!r}"
            )
        _check_range(self, non_negative=("smoothing", "table_depth", "table_margin", "table_sigma"))
        _check_range(self, non_negative=("free_rel", "interior_sigma", "surface_offset"))
        if self.free_every < 1:
            raise ValueError(f"PerceptionConfig.free_every must be >= 1, got {self.free_every!r}")
        lo, hi = self.length_scale_bounds
        if not 0 < lo < hi:
            raise ValueError(
                "PerceptionConfig.length_scale_bounds must be (low, high) with 0 < low < high, got "
                f"{self.length_scale_bounds!r}"
            )


@dataclass(frozen=True)
class FusionConfig:
    """How touches are fused into a GPIS estimate (:class:`TouchFusion`)."""

    point_sigma: float = 5e-4  #: m, a touch's position noise
    normal_sigma: float = 0.05  #: per-axis std of a touch's unit normal
    spacing: float = 0.008  #: a touch is new when this far (m) from every touch used
    value_noise: float = 1e-6  #: value variance of a touch besides its position covariance
    #: False: touches as value-zero points only. Their normals cost the shape in the loop (median
    #: final similarity on the box 0.73 with, 0.78 without: docs/perception.md)
    normals: bool = False
    normal_noise_factor: float = 1.0  #: inflates the touch normals' std (model mismatch)
    free_space: bool = False  #: the pad's volume outside each touch is free space
    free_distance: float = 0.01  #: m along the normal
    gate: float | None = None  #: drop touches with |f| > this many posterior sd (moved object)
    gate_floor: float = 0.05  #: ... but always accept |f| below this
    #: register each reading's touches to the estimate (a translation, :func:`register_touches`)
    #: before fusing them: the squeeze pushes the object, and the camera cannot see it then
    register: bool = True
    register_sigma: float = 0.02  #: m, prior std of the object's motion since it was perceived
    register_min_touches: int = 1  #: fewer touches in a reading: no registration (the last shift)
    #: m, the position std of a registered touch: its error after the registration (touches as
    #: fused lay a median 1.6-2.6 mm off the true surface, docs/perception.md), assumed by the
    #: registration's least squares and added to the touch's noise when it is fused
    register_touch_sigma: float = 0.003
    #: fuse the touches of the squeeze too (the fingers close on an object they push)
    squeeze_touches: bool = True
    #: after the squeeze, fit the estimate anew to the stereo view and all the grasp's touches
    #: (the view superquadric pinned by them; the controller does not follow the estimate
    #: after the squeeze, so the grasp is the same): a touch corrects the shape's size and pose,
    #: not only the surface within a length scale of it
    refit_after_squeeze: bool = False

    def __post_init__(self) -> None:
        _check_finite_fields(self)
        _check_range(self, positive=("register_sigma", "register_touch_sigma"))
        if self.register_min_touches < 1:
            raise ValueError(
                f"FusionConfig.register_min_touches must be >= 1, got {self.register_min_touches!r}"
            )
        _check_range(self, non_negative=("point_sigma", "normal_sigma", "spacing", "value_noise"))
        _check_range(self, non_negative=("free_distance", "gate_floor"))
        _check_range(self, positive=("normal_noise_factor",))
        if self.gate is not None and not self.gate > 0:
            raise ValueError(f"FusionConfig.gate must be positive or None, got {self.gate!r}")


def _check_range(
    cfg: Any, positive: tuple[str, ...] = (), non_negative: tuple[str, ...] = ()
) -> None:
    """Raise ValueError naming the first field out of its range."""
    for name in positive:
        if not getattr(cfg, name) > 0:
            raise ValueError(
                f"{type(cfg).__name__}.{name} must be positive, got {getattr(cfg, name)!r}"
            )
    for name in non_negative:
        if not getattr(cfg, name) >= 0:
            raise ValueError(
                f"{type(cfg).__name__}.{name} must be >= 0, got {getattr(cfg, name)!r}"
            )


def _check_finite_fields(cfg: Any) -> None:
    """A NaN or inf in a configuration would run something that means nothing; name the field."""
    for name in cfg.__dataclass_fields__:
        v = getattr(cfg, name)
        for x in v if isinstance(v, tuple) else (v,):
            if isinstance(x, float) and not math.isfinite(x):
                raise ValueError(f"{type(cfg).__name__}.{name} is {x!r}, expected a finite value")


#: Overrides (per configuration part) for the paper's GPIS: the stereo points conditioning a GPIS
#: about the constant prior mean 1 (value-only, length scale 5 cm, kernel variance 1), touches
#: with their normals fused where they are felt. Grasp with it through
#: ``gpis_grasp.grasp.CONSTANT_PRIOR_GAINS``.
CONSTANT_PRIOR: dict[str, dict[str, Any]] = {
    "perception": dict(prior_mean="constant", length_scale=0.05, kernel_variance=1.0),
    "fusion": dict(normals=True, register=False),
}

#: Overrides (per configuration part) for the best estimate about the paper's constant prior
#: mean (docs/perception.md): the stereo points conditioning a GPIS about 1 (length scale 5 cm),
#: with free space on the stereo rays, the table layer, the axis completion prior, touch
#: normals with 5x their nominal noise and the touch gate, touches fused where they are felt.
#: Use ``cfg.with_parts(**TRUSTED_PERCEPTION)``.
TRUSTED_PERCEPTION: dict[str, dict[str, Any]] = {
    "perception": dict(
        prior_mean="constant",
        length_scale=0.05,
        free_space=True,
        table_free_space=True,
        interior=True,
    ),
    "fusion": dict(normals=True, register=False, normal_noise_factor=5.0, gate=2.0),
}


#: PerceptionConfig.prior_mean's choices.
PRIOR_MEANS = ("constant", "sphere", "superquadric")


# ---- observations ----
@dataclass
class Observation:
    """GPIS observations from one sensor: surface points with their position covariance and,
    for touch, the surface normals."""

    sensor: str
    points: np.ndarray  #: (N, 3) world
    covariance: np.ndarray  #: (N, 3, 3) position covariance (m^2)
    normals: np.ndarray | None = None  #: (N, 3) unit outward normals, or None
    normal_variance: float = 0.0  #: per-axis variance of the normals
    body: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))  #: (N,) body ids

    @classmethod
    def from_reading(cls, reading: RayReading) -> Observation:
        """The surface points of a ray sensor's reading (no normals)."""
        return cls(reading.sensor, reading.points, reading.covariance, body=reading.body)

    def __len__(self) -> int:
        return len(self.points)

    def subset(self, index: np.ndarray) -> Observation:
        return Observation(
            self.sensor,
            self.points[index],
            self.covariance[index],
            None if self.normals is None else self.normals[index],
            self.normal_variance,
            self.body[index] if len(self.body) else self.body,
        )

    def add_to(self, gp: Any, value_noise: float = 1e-6) -> Any:
        """Conditions a GPIS on these observations: f = 0 at each point, position uncertainty as
        point_covariance, normals (if any) with this observation's normal variance."""
        if len(self) == 0:
            return gp
        return gp.add(
            self.points,
            normals=self.normals,
            value_noise=value_noise,
            gradient_noise=max(self.normal_variance, 1e-6),
            point_covariance=self.covariance,
        )


#: Contacts weaker than this (N) are not touches.
TOUCH_MIN_FORCE = 0.05


def touch_observations(
    state: TactileState,
    rng: np.random.Generator | None,
    body: int | None = None,
    sigma_point: float = 5e-4,
    sigma_normal: float = 0.05,
    min_force: float = TOUCH_MIN_FORCE,
) -> Observation:
    """Touches of the pads as surface observations with normals (the object's outward normal,
    i.e. the negative of the pad's normal at the contact, paper Fig. 3), with small noise."""
    keep = state.touch_forces >= min_force
    if body is not None:
        keep &= state.touch_bodies == body
    p = state.touch_points[keep]
    n = state.touch_normals[keep]
    cov = np.broadcast_to(np.eye(3) * sigma_point**2, (len(p), 3, 3)).copy()
    if rng is not None and len(p):
        p = p + rng.normal(scale=sigma_point, size=p.shape)
        n = n + rng.normal(scale=sigma_normal, size=n.shape)
        n /= np.linalg.norm(n, axis=1, keepdims=True)
    return Observation("touch", p, cov, n, sigma_normal**2, state.touch_bodies[keep])


def touch_forces(state: TactileState, body: int, min_force: float = TOUCH_MIN_FORCE) -> np.ndarray:
    """Forces (N) of the touches on `body`, in :func:`touch_observations`' order."""
    keep = (state.touch_forces >= min_force) & (state.touch_bodies == body)
    return state.touch_forces[keep]


def stereo_normals(obs: RayReading | Observation, eye: np.ndarray) -> np.ndarray:
    """Weak normal observations for stereo points: the surface seen faces the camera."""
    d = real_array("eye", eye)[None, :] - obs.points
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def smooth_points(obs: RayReading, neighbours: int) -> RayReading:
    """The points projected onto the plane fitted (least squares) to each one's `neighbours`
    nearest points: a local-plane (moving least squares, degree 1) filter of the stereo depth
    noise. The covariances are kept (a conservative bound on the remaining error).

    Why: each stereo point enters the GPIS as f = 0 at its measured position. Depth noise scatters
    the points of one surface patch through a shell a few mm thick, and the GP, shown f = 0 at many
    depths within a length scale, infers a flat f across the shell: the slope at the surface (and
    with a prior mean, the prior's slope) is lost. Projecting the points onto local planes removes
    most of that scatter before the fit."""
    if neighbours < 3 or len(obs) < neighbours:
        return obs
    from scipy.spatial import cKDTree

    p = obs.points
    _, idx = cKDTree(p).query(p, k=neighbours)
    q = p[idx]  # (N, k, 3)
    m = q.mean(axis=1)
    d = q - m[:, None, :]
    _, v = np.linalg.eigh(np.einsum("nki,nkj->nij", d, d))
    n = v[:, :, 0]  # smallest-eigenvalue direction: the local plane's normal
    moved = p - np.einsum("ni,ni->n", p - m, n)[:, None] * n
    return replace(obs, points=moved)


def _along_sigma(obs: RayReading) -> np.ndarray:
    """Largest position standard deviation of each point (the stereo's along-ray depth error)."""
    if len(obs) == 0:
        return np.zeros(0)
    return np.sqrt(np.linalg.eigvalsh(obs.covariance)[:, -1])


def free_space_observations(
    stereo: RayReading, eye: np.ndarray, cfg: PerceptionConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Off-surface observations on the stereo rays: points (M, 3), values (M,), value noise (M,).

    For each stereo hit p seen from eye and each d in ``cfg.free_distances``, the point
    p - d u (u the unit ray direction) lies in free space. Its signed distance to the surface is
    between d cos(theta) (theta the unknown incidence angle) and d; the value is
    normal_scale * d * cfg.free_cos, capped at cfg.free_cap (below the bias 1), with
    a standard deviation of normal_scale * (depth sigma of the hit + cfg.free_rel * d).
    Only every cfg.free_every-th ray contributes (rays are dense; a few hundred
    observations suffice)."""
    if len(stereo) == 0 or not cfg.free_distances:
        z = np.zeros(0)
        return np.zeros((0, 3)), z, z
    s = cfg.normal_scale
    idx = np.arange(0, len(stereo), max(int(cfg.free_every), 1))
    p = stereo.points[idx]
    sig = _along_sigma(stereo)[idx]
    u = p - real_array("eye", eye)[None, :]
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    pts, vals, noise = [], [], []
    for d in cfg.free_distances:
        pts.append(p - d * u)
        vals.append(np.full(len(p), min(s * d * cfg.free_cos, cfg.free_cap)))
        noise.append((s * (sig + cfg.free_rel * d)) ** 2)
    return np.vstack(pts), np.concatenate(vals), np.concatenate(noise)


def table_observations(
    stereo: RayReading, cfg: PerceptionConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Free space below the table top: points (M, 3), values (M,), value noise (M,).

    A square grid with spacing cfg.table_spacing at z = TABLE_TOP_Z - cfg.table_depth over the
    segmented points' footprint (x, y bounding box) grown by cfg.table_margin, each with
    f = normal_scale * table_depth: the object stands on the table, so its bottom face is (at
    most) at the table top and everything below is outside. Nothing is said about the space just
    above the table (next to the base it is inside the object)."""
    if len(stereo) == 0 or not cfg.table_free_space:
        z = np.zeros(0)
        return np.zeros((0, 3)), z, z
    lo = stereo.points[:, :2].min(axis=0) - cfg.table_margin
    hi = stereo.points[:, :2].max(axis=0) + cfg.table_margin
    h = cfg.table_spacing
    xs = np.arange(lo[0], hi[0] + 0.5 * h, h)
    ys = np.arange(lo[1], hi[1] + 0.5 * h, h)
    X, Y = np.meshgrid(xs, ys)
    pts = np.stack([X.ravel(), Y.ravel(), np.full(X.size, TABLE_TOP_Z - cfg.table_depth)], axis=1)
    s = cfg.normal_scale
    vals = np.full(len(pts), min(s * cfg.table_depth, 0.9))
    noise = np.full(len(pts), (s * cfg.table_sigma) ** 2)
    return pts, vals, noise


def interior_observations(
    stereo: RayReading, eye: np.ndarray, cfg: PerceptionConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A completion prior for the unseen side: points (M, 3), values (M,), value noise (M,).

    The camera sees one side; a GPIS with a constant prior mean puts nothing behind it (a thin
    shell). For the convex, roughly symmetric objects of section IV-B standing on the table, the
    object's vertical axis lies about half the silhouette's width r behind the point nearest the
    camera (in x, y, along the viewing direction). A few points on that axis, over the middle of
    the seen height, get f = -normal_scale * cfg.interior_depth * r (inside), with a loose value
    std normal_scale * cfg.interior_sigma: touches override it where they disagree."""
    if len(stereo) < 5 or not cfg.interior:
        z = np.zeros(0)
        return np.zeros((0, 3)), z, z
    p = stereo.points
    v = p[:, :2].mean(axis=0) - real_array("eye", eye)[:2]
    v /= np.linalg.norm(v)
    w = np.array([-v[1], v[0]])
    lat = p[:, :2] @ w
    lo, hi = np.percentile(lat, [2, 98])
    r = 0.5 * float(hi - lo)
    depth = float(np.percentile(p[:, :2] @ v, 2))
    c_xy = 0.5 * (lo + hi) * w + (depth + r) * v
    top = float(np.percentile(p[:, 2], 98))
    h = max(top - TABLE_TOP_Z, 0.01)
    n = max(2, int(round(0.4 * h / 0.02)) + 1)
    zs = np.linspace(TABLE_TOP_Z + 0.3 * h, top - 0.3 * h, n)
    pts = np.column_stack([np.full(n, c_xy[0]), np.full(n, c_xy[1]), zs])
    s = cfg.normal_scale
    return pts, np.full(n, -s * cfg.interior_depth * r), np.full(n, (s * cfg.interior_sigma) ** 2)


def sphere_prior(stereo: RayReading, eye: np.ndarray, cfg: PerceptionConfig) -> Any:
    """A shape-agnostic prior mean for the GPIS: a sphere (f = normal_scale * signed distance)
    centred on the object's guessed vertical axis (as :func:`interior_observations`: half the
    silhouette's width r behind the point nearest the camera) at mid seen height, radius r.

    With the constant prior mean 1, f is flat (no gradient) farther than a few length scales from
    the stereo points, so a hand starting there gets no pull towards the object, and the unseen
    far side is open. The sphere gives the far field a slope towards the object and closes the
    back; near the data the GP's residual follows the stereo points and the touches."""
    from gpis_grasp.shapes import SpherePotential

    p = stereo.points
    v = p[:, :2].mean(axis=0) - real_array("eye", eye)[:2]
    v /= np.linalg.norm(v)
    w = np.array([-v[1], v[0]])
    lat = p[:, :2] @ w
    lo, hi = np.percentile(lat, [2, 98])
    r = max(0.5 * float(hi - lo), 0.01)
    depth = float(np.percentile(p[:, :2] @ v, 2))
    c_xy = 0.5 * (lo + hi) * w + (depth + r) * v
    top = float(np.percentile(p[:, 2], 98))
    z = 0.5 * (TABLE_TOP_Z + top)
    return SpherePotential(np.array([c_xy[0], c_xy[1], z]), r, 1.0 / cfg.normal_scale)


#: Exponent bounds and starts of the view superquadric: (1, 1) an ellipsoid, (0.2, 1) a
#: cylinder, (0.2, 0.2) a box.
VIEW_EXPONENT_BOUNDS = (0.15, 1.0)
VIEW_EXPONENT_STARTS = ((1.0, 1.0), (0.2, 1.0), (0.2, 0.2))
#: Weight (per sqrt point) of the pull towards a footprint as deep as it is wide: what one view
#: does not see is guessed by symmetry.
VIEW_ISOTROPY = 0.005
#: m before each stereo hit, on its ray, where the view superquadric must not be inside.
VIEW_FREE_DISTANCES = (0.01, 0.02, 0.04)


#: A touch's weight in the view superquadric's fit, relative to a stereo point's (its residual
#: is multiplied by this). On the exploration's tuning sets (base seeds 7 and 11, 20 scenes each,
#: 8 active touches) 4 took the box's median similarity after 8 touches from 0.85 / 0.84 (3) to
#: 0.87 / 0.88, the ball's from 0.89 to 0.90, the can's from 0.94 / 0.93 to 0.93 / 0.94
#: (docs/exploration.md)
VIEW_TOUCH_WEIGHT = 4.0


def view_superquadric(
    stereo: RayReading,
    eye: np.ndarray,
    table_z: float = TABLE_TOP_Z,
    scale: float = 1.0,
    saturate: bool = False,
    touches: np.ndarray | None = None,
    free: np.ndarray | None = None,
    taper_gain: float = VIEW_TAPER_GAIN,
    info: dict | None = None,
) -> Any:
    """An upright superquadric standing on the table fitted to one view of an object: stereo
    points (N >= 5) seen from eye (3,), and touches (K, 3) of its surface if any. Shape-agnostic
    (a ball, a can and a box are each one of its shapes), it closes the unseen back by the
    shape's symmetry; touches (a fingertip's, accurate to a millimetre) pin it where they are,
    each weighted as VIEW_TOUCH_WEIGHT**2 stereo points. free (M, 3): points known outside the
    object (a fingertip's path that met nothing), kept outside as the rays' free space is.

    Least squares (soft L1, 5 mm) on the points' radial distances, with the silhouette's width
    across the view as two strong residuals, hinges that keep the rays' free space before each
    hit outside, a pull towards a footprint as deep as it is wide and a weak pull towards small
    semi-axes (from one side the far extent is otherwise free). Starts: an ellipsoid, a cylinder
    and a box of the silhouette's width; the best fit wins, then is refined with a taper, kept
    when it lowers the cost to taper_gain or less (0: never; docs/perception.md). Returns a
    :class:`gpis_grasp.SuperquadricPotential` whose slope at the surface is `scale` (bounded by
    +-1 with saturate). info, when given, gets the fits' costs: "cost" (the best untapered one's)
    and "tapered_cost" (the tapered refinement's; absent when taper_gain is 0)."""
    from scipy.optimize import least_squares

    from gpis_grasp.fit import SuperquadricPotential, taper_profile

    pts = stereo.points
    if len(pts) < 5:
        raise ValueError(f"stereo has {len(pts)} points: too few to fit a superquadric")
    if not 0.0 <= taper_gain <= 1.0:  # NaN too
        raise ValueError(f"taper_gain must be in [0, 1], got {taper_gain!r}")
    eye = real_array("eye", eye).reshape(3)
    keep = np.unique(np.linspace(0, len(pts) - 1, min(len(pts), 150)).astype(int))
    x = pts[keep]
    ray = eye - x
    ray /= np.linalg.norm(ray, axis=1, keepdims=True)
    outside = [x + d * ray for d in VIEW_FREE_DISTANCES]  # before each stereo point
    if free is not None:
        outside.append(real_array("free", free).reshape(-1, 3))
    free = np.concatenate(outside)
    weight = 0.02 * math.sqrt(len(x))
    iso_weight = VIEW_ISOTROPY * math.sqrt(len(x))
    # The silhouette's extent across the view (horizontal, perpendicular to it): the noisy arc of
    # a round object's front pins its radius poorly, its width well.
    v = x[:, :2].mean(axis=0) - eye[:2]
    v /= np.linalg.norm(v)
    across = np.array([-v[1], v[0]])
    side_lo, side_hi = np.percentile(pts[:, :2] @ across, [2, 98])
    side_weight = math.sqrt(len(x))
    touched = np.zeros((0, 3)) if touches is None else real_array("touches", touches).reshape(-1, 3)

    def shape(th: np.ndarray) -> SuperquadricPotential:
        cx, cy, yaw = th[:3]
        a = np.exp(th[3:6])
        c, s_ = math.cos(yaw), math.sin(yaw)
        R = np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]])
        taper = float(th[8]) if len(th) > 8 else 0.0
        return SuperquadricPotential([cx, cy, table_z + a[2]], R, a, th[6:8], taper=taper)

    def half_width(th: np.ndarray) -> float:
        """The footprint's support function across the view: (|a1 w1|^q + |a2 w2|^q)^(1/q),
        q = 2 / (2 - e2), w the direction in the superquadric's frame; of the widest
        cross-section when tapered (at most 1 + |taper| h(1) times the middle one's)."""
        yaw, a, e2 = th[2], np.exp(th[3:5]), th[7]
        c, s_ = math.cos(yaw), math.sin(yaw)
        w = np.array([c * across[0] + s_ * across[1], -s_ * across[0] + c * across[1]])
        q = 2.0 / (2.0 - e2)
        widest = 1.0 + abs(float(th[8])) * taper_profile(1.0) if len(th) > 8 else 1.0
        return widest * float(np.sum(np.abs(a * w) ** q) ** (1.0 / q))

    def residual(th: np.ndarray) -> np.ndarray:
        sq = shape(th)
        mid, h = float(th[:2] @ across), half_width(th)
        return np.concatenate(
            [
                sq.radial_distance(x),
                np.maximum(0.0, -sq.radial_distance(free)),
                weight * np.exp(th[3:6]),
                [iso_weight * (th[3] - th[4])],
                side_weight * np.array([mid - h - side_lo, mid + h - side_hi]),
                VIEW_TOUCH_WEIGHT * sq.radial_distance(touched),
            ]
        )

    # Start: the sphere prior's guess of the axis and width, the seen height.
    guess = sphere_prior(stereo, eye, PerceptionConfig(normal_scale=1.0))
    half_height = max(0.5 * (float(np.percentile(pts[:, 2], 98)) - table_z), 0.005)
    r = float(guess.radius)
    lo = np.r_[guess.centre[0] - 0.15, guess.centre[1] - 0.15, -np.inf, np.log(np.full(3, 0.004))]
    hi = np.r_[guess.centre[0] + 0.15, guess.centre[1] + 0.15, np.inf, np.log(np.full(3, 0.4))]
    lo = np.r_[lo, np.full(2, VIEW_EXPONENT_BOUNDS[0])]
    hi = np.r_[hi, np.full(2, VIEW_EXPONENT_BOUNDS[1])]
    best = None
    for e0 in VIEW_EXPONENT_STARTS:
        for yaw0 in (0.0, math.pi / 4):
            th0 = np.r_[guess.centre[:2], yaw0, np.log([r, r, half_height]), e0]
            th0 = np.clip(th0, lo + 1e-9, hi - 1e-9)
            res = least_squares(
                residual, th0, loss="soft_l1", f_scale=0.005, bounds=(lo, hi), max_nfev=80
            )
            if best is None or res.cost < best.cost:
                best = res
    # The taper, refined from the best untapered fit, narrowing upwards and downwards.
    tapered = None
    for t0 in (-0.5, 0.5) if taper_gain > 0.0 else ():
        th0 = np.clip(np.r_[best.x, t0], np.r_[lo, -VIEW_TAPER_BOUND], np.r_[hi, VIEW_TAPER_BOUND])
        res = least_squares(
            residual,
            th0,
            loss="soft_l1",
            f_scale=0.005,
            bounds=(np.r_[lo, -VIEW_TAPER_BOUND], np.r_[hi, VIEW_TAPER_BOUND]),
            max_nfev=80,
        )
        if tapered is None or res.cost < tapered.cost:
            tapered = res
    if info is not None:
        info["cost"] = float(best.cost)
        if tapered is not None:
            info["tapered_cost"] = float(tapered.cost)
    if tapered is not None and tapered.cost <= taper_gain * best.cost:
        best = tapered
    sq = shape(best.x)
    return SuperquadricPotential(
        sq.centre, sq.rotation, sq.semi_axes, sq.exponents, scale, saturate, sq.taper
    )


# ---- the estimate ----
def fit_primitive(
    kind: str, points: np.ndarray, table_z: float = TABLE_TOP_Z
) -> tuple[Primitive, Placement]:
    """The paper's real-robot mode: a primitive of the given kind ("ball", "can", "box")
    standing on the table, fitted to segmented surface points (N, 3) by least squares on the
    exact signed distance."""
    from scipy.optimize import least_squares

    if kind not in PRIMITIVES:
        raise ValueError(f"kind is {kind!r}, expected one of {sorted(PRIMITIVES)}")
    if len(points) < 5:
        raise ValueError(f"points has {len(points)} rows: too few to fit a {kind}")
    shape = PRIMITIVES[kind]
    c = points.mean(axis=0)
    top = float(points[:, 2].max())
    x0 = shape.fit_start(points, c, max(top - table_z, 0.02))
    n_dims = shape.fit_dims
    # A weak pull towards small dimensions: from one viewpoint the far side is unseen, and without
    # it a box could grow away from the camera at no cost; the seen faces pin the rest.
    weight = 0.02 * math.sqrt(len(points))

    def residual(x: np.ndarray) -> np.ndarray:
        obj, pl = shape.from_fit(x)
        return np.concatenate([obj.signed_distance(points, pl), weight * np.abs(x[2 : 2 + n_dims])])

    lo = np.r_[c[0] - 0.15, c[1] - 0.15, np.full(n_dims, 0.005)]
    hi = np.r_[c[0] + 0.15, c[1] + 0.15, np.full(n_dims, 0.4)]
    if len(x0) > 2 + n_dims:  # the box's yaw
        lo, hi = np.r_[lo, -10.0], np.r_[hi, 10.0]
    x0 = np.clip(np.array(x0, dtype=float), lo + 1e-9, hi - 1e-9)
    sol = least_squares(residual, x0, loss="soft_l1", f_scale=0.005, bounds=(lo, hi))
    return shape.from_fit(sol.x)


def _new_gpis(cfg: PerceptionConfig, prior: Any, variance: float, length_scale: float) -> gg.GPIS:
    return gg.GPIS(
        gg.SquaredExponential(length_scale, variance),
        prior_mean=prior,
        normal_scale=cfg.normal_scale,
    )


def estimate_shape(
    stereo: RayReading,
    eye: np.ndarray,
    cfg: PerceptionConfig,
    estimate: str = "gpis",
    primitive: str = "can",
    kernel_variance: float = 1.0,
    length_scale: float = 0.05,
    touches: np.ndarray | None = None,
    touch_noise: float = 1e-4,
    free: np.ndarray | None = None,
) -> tuple[Any, dict]:
    """The controller's potential from a stereo reading seen from eye (3,) (module docstring).

    estimate: one of :data:`ESTIMATES`; primitive: the kind fitted for "primitive" and
    "gpis+primitive"; kernel_variance and length_scale: the GPIS kernel's, unless cfg sets them.
    touches (K, 3): surface points felt so far (the estimate refitted with them): the view
    superquadric is fitted to them too, and a GPIS conditioned on them (value 0, value noise
    touch_noise); free (M, 3): points known outside the object, kept outside the view
    superquadric. Returns the potential and info: the fitted primitive (if any) and observation
    counts. ValueError when a GPIS about a constant prior mean gets no stereo point (nothing to
    fit)."""
    info: dict = {}
    if cfg.kernel_variance is not None:
        kernel_variance = cfg.kernel_variance
    if cfg.length_scale is not None:
        length_scale = cfg.length_scale
    kernel = (kernel_variance, length_scale)
    about_view = False
    if estimate in ("primitive", "gpis+primitive"):
        spec, pl = fit_primitive(primitive, stereo.points)
        info["primitive"] = {
            "kind": spec.kind,
            "dims": list(spec.dims),
            "x": pl.x,
            "y": pl.y,
            "yaw": pl.yaw,
        }
        prim = spec.potential(pl)
        if estimate == "primitive":
            return prim, info
        gp = _new_gpis(cfg, prim, *kernel)
    elif estimate == "gpis":
        if cfg.prior_mean == "sphere" and len(stereo) >= 5:
            gp = _new_gpis(cfg, sphere_prior(stereo, eye, cfg), *kernel)
        elif cfg.prior_mean == "superquadric" and len(stereo) >= 5:
            prior = view_superquadric(
                stereo,
                eye,
                scale=cfg.normal_scale,
                saturate=True,
                touches=touches,
                free=free,
                taper_gain=cfg.view_taper_gain,
            )
            info["superquadric"] = {
                "centre": prior.centre.tolist(),
                "semi_axes": prior.semi_axes.tolist(),
                "exponents": prior.exponents.tolist(),
                "taper": prior.taper,
            }
            gp = _new_gpis(cfg, prior, *kernel)
            about_view = True
        else:
            gp = _new_gpis(cfg, 1.0, *kernel)
    else:
        raise ValueError(f"estimate is {estimate!r}, expected one of {ESTIMATES}")
    if len(stereo) == 0:
        if gp.dim == 0:  # a constant prior mean and no data: no potential for the controller
            raise ValueError(
                "stereo has no points: the camera sees none of the object (occluded or out of "
                "view), so there is nothing to fit the GPIS to"
            )
        return gp, info
    stereo_observations = cfg.stereo_observations
    if stereo_observations is None:
        stereo_observations = not about_view
    if stereo_observations:
        _condition_on_stereo(gp, smooth_points(stereo, cfg.smoothing), eye, cfg, info)
    if touches is not None and len(touches):
        gp.add(real_array("touches", touches).reshape(-1, 3), value_noise=touch_noise)
    return gp, info


def _condition_on_stereo(
    gp: gg.GPIS, stereo: RayReading, eye: np.ndarray, cfg: PerceptionConfig, info: dict
) -> None:
    """Adds the stereo points (and the optional off-surface observations) to the GPIS."""
    s = cfg.normal_scale
    sigma = _along_sigma(stereo)
    if cfg.stereo_normal_sigma is not None:
        gp.add(
            stereo.points,
            normals=stereo_normals(stereo, eye),
            value_noise=(s * sigma) ** 2,
            gradient_noise=(s * cfg.stereo_normal_sigma) ** 2,
        )
    else:
        # Value-only (stereo gives no reliable normals): the depth noise enters as value noise
        # through the slope of f at the surface, about normal_scale (the empty GP has no gradient
        # for point_covariance to use).
        gp.add(
            stereo.points,
            values=np.full(len(stereo), s * cfg.surface_offset),
            value_noise=(s * sigma) ** 2 + 1e-6,
        )
    extra = []
    if cfg.free_space:
        extra.append(("free_space", free_space_observations(stereo, eye, cfg)))
    if cfg.table_free_space:
        extra.append(("table", table_observations(stereo, cfg)))
    if cfg.interior:
        extra.append(("interior", interior_observations(stereo, eye, cfg)))
    for name, (p, v, n) in extra:
        if len(p):
            gp.add(p, values=v, value_noise=n)
        info[f"{name}_points"] = int(len(p))
    if cfg.fit_length_scale:
        lo, hi = cfg.length_scale_bounds
        res = gp.fit_hyperparameters(length_scale_bounds=(lo, hi))
        info["fitted_length_scale"] = float(res.hyperparameters.length_scale)


# ---- touch ----
def is_gpis(potential: Any) -> bool:
    """Whether potential is a GP estimate that takes observations: a GPIS or a SparseGPIS."""
    return isinstance(potential, (_core.GPIS, _core.SparseGPIS))


def select_new_touches(
    touches: Observation, forces: np.ndarray, used: np.ndarray, spacing: float
) -> Observation:
    """The touches (strongest first) farther than `spacing` from every used touch (used (K, 3))
    and from each other; forces (N,) in the touches' order."""
    new: list[int] = []
    for i in np.argsort(-np.asarray(forces)):
        if i >= len(touches):
            continue
        p = touches.points[i]
        pool = np.vstack([np.asarray(used).reshape(-1, 3)] + [touches.points[j][None] for j in new])
        if len(pool) == 0 or np.min(np.linalg.norm(pool - p, axis=1)) > spacing:
            new.append(int(i))
    return touches.subset(np.array(new, dtype=int))


def touch_position_variance(cfg: FusionConfig, registered: bool) -> float:
    """A touch's position variance (m^2) as fused and gated: the pads' cfg.point_sigma, and the
    registration's cfg.register_touch_sigma when it was registered."""
    return cfg.point_sigma**2 + (cfg.register_touch_sigma**2 if registered else 0.0)


def touch_consistent(
    potential: Any,
    touches: Observation,
    cfg: FusionConfig,
    normal_scale: float,
    registered: bool = False,
) -> np.ndarray:
    """Gate (N,) bool: a touch is consistent with the current estimate when its f is within
    cfg.gate standard deviations of 0 (posterior variance plus the touch's own noise
    through the slope normal_scale), and beyond cfg.gate_floor in value. Touches on an
    object that has been pushed away from where the camera saw it fail the gate (the GPIS assumes
    a static object), as do those far inside the estimate."""
    pr = potential.predict(touches.points, gradient=False, variance=True)
    noise = normal_scale**2 * touch_position_variance(cfg, registered)
    sd = np.sqrt(np.maximum(pr.variance, 0.0) + noise)
    return np.abs(pr.mean) <= np.maximum(cfg.gate * sd, cfg.gate_floor)


def fuse_touches(
    potential: Any, touches: Observation, cfg: FusionConfig, normal_scale: float
) -> int:
    """Adds touches (points with outward normals) to a GPIS potential in place; returns the
    number of touches added (0 for a potential that is not a GPIS, or no touches).

    Each touch: f = 0 (value noise cfg.value_noise plus the position covariance through the
    normal) and grad f = normal_scale * n (per-axis std normal_scale * cfg.normal_sigma *
    cfg.normal_noise_factor). With cfg.free_space, the point touch_free_distance
    outside along n (inside the pad) also gets f = normal_scale * touch_free_distance."""
    if len(touches) == 0 or not is_gpis(potential):
        return 0
    return _condition_on_touches(
        potential, _gated(potential, touches, cfg, normal_scale), cfg, normal_scale
    )


def _gated(
    potential: Any,
    touches: Observation,
    cfg: FusionConfig,
    normal_scale: float,
    registered: bool = False,
) -> Observation:
    """The touches that pass cfg.gate (all of them without a gate or observations to gate on)."""
    if cfg.gate is None or not potential.num_observations or len(touches) == 0:
        return touches
    ok = touch_consistent(potential, touches, cfg, normal_scale, registered)
    return touches.subset(np.flatnonzero(ok))


def _condition_on_touches(
    potential: Any,
    touches: Observation,
    cfg: FusionConfig,
    normal_scale: float,
    registered: bool = False,
) -> int:
    """fuse_touches without the gate; registered touches carry the registration's error too
    (cfg.register_touch_sigma, as a distance: touch_position_variance, summed here term by term
    as the loop's measured grasps were)."""
    if len(touches) == 0:
        return 0
    s = normal_scale
    extra = (s * cfg.register_touch_sigma) ** 2 if registered else 0.0
    if touches.normals is None or not cfg.normals:
        potential.add(
            touches.points, value_noise=cfg.value_noise + (s * cfg.point_sigma) ** 2 + extra
        )
    else:
        potential.add(
            touches.points,
            normals=touches.normals,
            value_noise=cfg.value_noise + extra,
            gradient_noise=(s * cfg.normal_sigma * cfg.normal_noise_factor) ** 2,
            point_covariance=touches.covariance,
        )
    if cfg.free_space and touches.normals is not None:
        d = cfg.free_distance
        potential.add(
            touches.points + d * touches.normals,
            values=np.full(len(touches), s * d),
            value_noise=(s * (cfg.point_sigma + 0.3 * d)) ** 2,
        )
    return int(len(touches))


def register_touches(
    potential: Any,
    points: np.ndarray,
    start: np.ndarray,
    sigma_motion: float,
    sigma_touch: float = 0.003,
    iterations: int = 8,
) -> np.ndarray:
    """The horizontal translation t (3,), t_z = 0, that best moves touches (N, 3) onto the
    estimate's surface: least squares on the distances f(p - t) / |grad f| (each with std
    sigma_touch), with the prior t ~ N(0, sigma_motion^2 I), by Gauss-Newton from start (3,). An
    object pushed on the table slides or rolls; fingers that close from above would otherwise
    explain any error of the estimate's size by lifting it.

    Touches from opposite sides pin a translation without explaining away a shape error (a too
    small estimate leaves same-signed distances on both sides, which no translation reduces); in
    the directions no touch normal constrains, the prior keeps t near 0."""
    t = np.asarray(start, dtype=float).reshape(3).copy()
    t[2] = 0.0
    lam = (sigma_touch / sigma_motion) ** 2
    for _ in range(iterations):
        p = potential.predict(points - t, gradient=True, variance=False)
        g = np.asarray(p.gradient)
        norm = np.maximum(np.linalg.norm(g, axis=1), 1e-9)
        r = np.asarray(p.mean) / norm
        J = -g[:, :2] / norm[:, None]  # d r / d (t_x, t_y), to first order in the unit normal
        A = J.T @ J + lam * np.eye(2)
        step = -np.linalg.solve(A, J.T @ r + lam * t[:2])
        t[:2] += step
        if np.linalg.norm(step) < 1e-5:
            break
    return t


class TouchFusion:
    """Fuses the touches of the grasp into a GPIS estimate as they happen.

    Each tactile reading's touches on the object (:func:`touch_observations`, with the sensor
    noise of cfg when rng is given) are moved into the estimate's frame (``to_estimate_frame``,
    e.g. the tracker's: where the object was perceived), and those farther than cfg.spacing from
    every touch used so far are added (:func:`fuse_touches`). A potential that is not a GPIS
    takes no touches (and no random draw)."""

    def __init__(
        self,
        potential: Any,
        cfg: FusionConfig,
        normal_scale: float,
        body: int,
        rng: np.random.Generator | None,
        to_estimate_frame: Callable[[np.ndarray], np.ndarray] | None = None,
    ) -> None:
        self.potential = potential
        self.cfg = cfg
        self.normal_scale = normal_scale
        self.body = int(body)
        self.rng = rng
        self.to_estimate_frame = to_estimate_frame
        self.is_gpis = is_gpis(potential)
        #: (K, 3) the touches read so far (new ones are cfg.spacing from these), in the
        #: estimate's frame
        self.used = np.zeros((0, 3))
        #: (J, 3) those of them the estimate is conditioned on (all but the ones cfg.gate dropped)
        self.fused = np.zeros((0, 3))
        #: (3,) the registration's estimate of how far the object moved (cfg.register)
        self.shift = np.zeros(3)

    def fuse(self, state: TactileState) -> int:
        """Fuses the new touches of one tactile reading; returns how many were added."""
        if not self.is_gpis or not len(state.touch_pads):
            return 0
        cfg = self.cfg
        obs = touch_observations(
            state,
            self.rng,
            body=self.body,
            sigma_point=cfg.point_sigma,
            sigma_normal=cfg.normal_sigma,
        )
        if self.to_estimate_frame is not None:
            obs.points = self.to_estimate_frame(obs.points)
        if cfg.register:
            if len(obs) >= cfg.register_min_touches:
                self.shift = register_touches(
                    self.potential,
                    obs.points,
                    self.shift,
                    cfg.register_sigma,
                    sigma_touch=cfg.register_touch_sigma,
                )
            obs.points = obs.points - self.shift
        new = select_new_touches(obs, touch_forces(state, self.body), self.used, cfg.spacing)
        if not len(new):
            return 0
        self.used = np.vstack([self.used, new.points])
        new = _gated(self.potential, new, cfg, self.normal_scale, registered=cfg.register)
        added = _condition_on_touches(
            self.potential, new, cfg, self.normal_scale, registered=cfg.register
        )
        self.fused = np.vstack([self.fused, new.points])
        return added
