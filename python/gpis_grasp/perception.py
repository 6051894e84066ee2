"""Perception for the grasp: the potential built from the stereo camera and refined by touch.

:func:`initial_potential` builds the controller's potential from one stereo observation (the
segmented, thinned points of the visible side), per ``cfg.mode``:

- ``"gpis"``: a GPIS (prior mean 1) conditioned on
  - the stereo points as value-zero observations, their depth noise entering as value noise
    through the slope of f at the surface (``normal_scale``), since the GP has no gradient yet;
  - **free space along the stereo rays** (``stereo_free_space``): the segment between the camera
    and each hit is empty, so a few points at known distances d before the hit get
    f = normal_scale * d * ``stereo_free_cos`` (capped below the bias), with noise that covers
    the hit's own depth error and the unknown incidence angle (Steinke et al., Williams &
    Fitzgibbon use off-surface points the same way);
  - **the table** (``table_free_space``): the object stands on the table, so a layer of points
    ``table_depth`` below the table top, under and around the segmented points' footprint, gets
    f = normal_scale * table_depth (the signed distance to a bottom face on the table).
- ``"primitive"``: the paper's real-robot mode, a primitive fitted to the points;
- ``"gpis+primitive"``: a GPIS whose prior mean is that primitive, with the same observations and
  a small kernel variance (1e-3: the residual about a fitted shape is a few mm; with the bias's 1,
  the stereo points' depth scatter, all at f = 0, cancels the primitive's slope at the surface);
- ``"true-shape"``: not perception but its upper bound, the exact analytic shape (box, can, ball) at
  its placement: what the controller and the physics achieve when the shape is known.

:func:`select_new_touches` keeps the touches of one tactile reading that are farther than
``cfg.touch_spacing`` from every touch used, and :func:`fuse_touches` adds them (point + normal,
about 0.5 mm; plus, when ``touch_free_space`` is set, the pad's own volume just outside the
contact as free space).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

import gpis_grasp as gg
from gpis_grasp import _core
from gpis_grasp.scene import OBJECTS, TABLE_TOP_Z, ObjectSpec
from gpis_grasp.sim import MeshObject, Observation

__all__ = [
    "TRUSTED_PERCEPTION",
    "free_space_observations",
    "fuse_touches",
    "initial_potential",
    "interior_observations",
    "kind_of",
    "select_new_touches",
    "smooth_points",
    "sphere_prior",
    "stereo_normals",
    "touch_consistent",
    "table_observations",
]


#: GraspConfig overrides for the estimate measured best in docs/experiments.md ("Perception in the
#: grasp loop"): free space on the stereo rays, the table layer, the axis completion prior, touch
#: normals with 5x their nominal noise, the touch gate. Not the GraspConfig default: in experiment B
#: on this tree it raised the final similarity (medians -0.42/-1.33/-0.18 -> 0.45/0.39/0.64 for
#: ball/box/can) but lowered grasp success (36/81 -> 19/81; with the palm-near lift trigger
#: 62/81 -> 26/81) with the controller as tuned today.
#: Use ``dataclasses.replace(cfg, **TRUSTED_PERCEPTION)``.
TRUSTED_PERCEPTION: dict[str, Any] = dict(
    stereo_free_space=True,
    table_free_space=True,
    stereo_interior=True,
    touch_normal_noise_factor=5.0,
    touch_gate=2.0,
)


def kind_of(obj: Any) -> str:
    """The primitive kind fitted for an object (meshes: the upright cylinder)."""
    if isinstance(obj, ObjectSpec):
        return obj.kind
    if isinstance(obj, MeshObject):
        return (
            "can"  # a mesh is approximated by the closest primitive the paper had: upright cylinder
        )
    return OBJECTS[obj].kind


def stereo_normals(obs: Observation, eye: np.ndarray) -> np.ndarray:
    """Weak normal observations for stereo points: the surface seen faces the camera."""
    d = np.asarray(eye)[None, :] - obs.points
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def smooth_points(obs: Observation, neighbours: int) -> Observation:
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


def _along_sigma(obs: Observation) -> np.ndarray:
    """Largest position standard deviation of each point (the stereo's along-ray depth error)."""
    if len(obs) == 0:
        return np.zeros(0)
    return np.sqrt(np.linalg.eigvalsh(obs.covariance)[:, -1])


def free_space_observations(
    stereo: Observation, eye: np.ndarray, cfg: Any
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Off-surface observations on the stereo rays: points (M, 3), values (M,), value noise (M,).

    For each stereo hit p seen from eye and each d in ``cfg.stereo_free_distances``, the point
    p - d u (u the unit ray direction) lies in free space. Its signed distance to the surface is
    between d cos(theta) (theta the unknown incidence angle) and d; the value is
    normal_scale * d * cfg.stereo_free_cos, capped at cfg.stereo_free_cap (below the bias 1), with
    a standard deviation of normal_scale * (depth sigma of the hit + cfg.stereo_free_rel * d).
    Only every cfg.stereo_free_every-th ray contributes (rays are dense; a few hundred
    observations suffice)."""
    if len(stereo) == 0 or not cfg.stereo_free_distances:
        z = np.zeros(0)
        return np.zeros((0, 3)), z, z
    s = cfg.normal_scale
    idx = np.arange(0, len(stereo), max(int(cfg.stereo_free_every), 1))
    p = stereo.points[idx]
    sig = _along_sigma(stereo)[idx]
    u = p - np.asarray(eye)[None, :]
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    pts, vals, noise = [], [], []
    for d in cfg.stereo_free_distances:
        pts.append(p - d * u)
        vals.append(np.full(len(p), min(s * d * cfg.stereo_free_cos, cfg.stereo_free_cap)))
        noise.append((s * (sig + cfg.stereo_free_rel * d)) ** 2)
    return np.vstack(pts), np.concatenate(vals), np.concatenate(noise)


def table_observations(stereo: Observation, cfg: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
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
    stereo: Observation, eye: np.ndarray, cfg: Any
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A completion prior for the unseen side: points (M, 3), values (M,), value noise (M,).

    The camera sees one side; a GPIS with a constant prior mean puts nothing behind it (a thin
    shell). For the convex, roughly symmetric objects of section IV-B standing on the table, the
    object's vertical axis lies about half the silhouette's width r behind the point nearest the
    camera (in x, y, along the viewing direction). A few points on that axis, over the middle of
    the seen height, get f = -normal_scale * cfg.interior_depth * r (inside), with a loose value
    std normal_scale * cfg.interior_sigma: touches override it where they disagree."""
    if len(stereo) < 5 or not cfg.stereo_interior:
        z = np.zeros(0)
        return np.zeros((0, 3)), z, z
    p = stereo.points
    v = p[:, :2].mean(axis=0) - np.asarray(eye)[:2]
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


def sphere_prior(stereo: Observation, eye: np.ndarray, cfg: Any) -> Any:
    """A shape-agnostic prior mean for the GPIS: a sphere (f = normal_scale * signed distance)
    centred on the object's guessed vertical axis (as :func:`interior_observations`: half the
    silhouette's width r behind the point nearest the camera) at mid seen height, radius r.

    With the constant prior mean 1, f is flat (no gradient) farther than a few length scales from
    the stereo points, so a hand starting there gets no pull towards the object, and the unseen
    far side is open. The sphere gives the far field a slope towards the object and closes the
    back; near the data the GP's residual follows the stereo points and the touches."""
    from gpis_grasp.shapes import SpherePotential

    p = stereo.points
    v = p[:, :2].mean(axis=0) - np.asarray(eye)[:2]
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


def _new_gpis(cfg: Any, prior: Any = 1.0, variance: float = 1.0) -> gg.GPIS:
    """A GPIS for the grasp; cfg.kernel_variance (when set) overrides the mode's `variance`."""
    if getattr(cfg, "kernel_variance", None) is not None:
        variance = cfg.kernel_variance
    return gg.GPIS(
        gg.SquaredExponential(cfg.length_scale, variance),
        prior_mean=prior,
        normal_scale=cfg.normal_scale,
    )


def initial_potential(cfg: Any, stereo: Observation, eye: np.ndarray) -> tuple[Any, dict]:
    """The potential for the controller from the stereo observation, per cfg.mode (see module
    docstring); info holds the fitted primitive (if any) and observation counts."""
    from gpis_grasp.grasp import fit_primitive

    info: dict = {}
    if cfg.mode == "true-shape":
        from gpis_grasp.shapes import potential_for

        if isinstance(cfg.obj, MeshObject):
            raise ValueError("mode 'true-shape' needs a box, can or ball, got a mesh object")
        spec = OBJECTS[cfg.obj] if isinstance(cfg.obj, str) else cfg.obj
        return potential_for(spec, cfg.placement), info
    if cfg.mode in ("primitive", "gpis+primitive"):
        spec, pl = fit_primitive(kind_of(cfg.obj), stereo.points)
        info["primitive"] = {
            "kind": spec.kind,
            "dims": list(spec.dims),
            "x": pl.x,
            "y": pl.y,
            "yaw": pl.yaw,
        }
        from gpis_grasp.shapes import potential_for

        prim = potential_for(spec, pl)
        if cfg.mode == "primitive":
            return prim, info
        gp = _new_gpis(cfg, prim, variance=1e-3)  # the residual about a fitted shape is small
    elif cfg.mode == "gpis":
        prior_mean = getattr(cfg, "prior_mean", "constant")
        if prior_mean == "sphere" and len(stereo) >= 5:
            gp = _new_gpis(cfg, sphere_prior(stereo, eye, cfg))
        elif prior_mean in ("constant", "sphere"):
            gp = _new_gpis(cfg)
        else:
            raise ValueError(f"prior_mean is {prior_mean!r}, expected 'constant' or 'sphere'")
    else:
        raise ValueError(
            f"mode is {cfg.mode!r}, expected 'gpis', 'primitive', 'gpis+primitive' or 'true-shape'"
        )
    if len(stereo) == 0:
        if gp.dim == 0:  # a constant prior mean and no data: no potential for the controller
            raise ValueError(
                "stereo has no points: the camera sees none of the object (occluded or out of "
                "view), so there is nothing to fit the GPIS to"
            )
        return gp, info
    stereo = smooth_points(stereo, getattr(cfg, "stereo_smoothing", 0))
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
            values=np.full(len(stereo), s * cfg.stereo_surface_offset),
            value_noise=(s * sigma) ** 2 + 1e-6,
        )
    extra = []
    if cfg.stereo_free_space:
        extra.append(("free_space", free_space_observations(stereo, eye, cfg)))
    if cfg.table_free_space:
        extra.append(("table", table_observations(stereo, cfg)))
    if cfg.stereo_interior:
        extra.append(("interior", interior_observations(stereo, eye, cfg)))
    for name, (p, v, n) in extra:
        if len(p):
            gp.add(p, values=v, value_noise=n)
        info[f"{name}_points"] = int(len(p))
    if cfg.fit_length_scale:
        lo, hi = cfg.length_scale_bounds
        res = gp.fit_hyperparameters(length_scale_bounds=(lo, hi))
        info["fitted_length_scale"] = float(res.hyperparameters.length_scale)
    return gp, info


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


def touch_consistent(potential: Any, touches: Observation, cfg: Any) -> np.ndarray:
    """Gate (N,) bool: a touch is consistent with the current estimate when its f is within
    cfg.touch_gate standard deviations of 0 (posterior variance plus the touch's own noise
    through the slope normal_scale), and beyond cfg.touch_gate_floor in value. Touches on an
    object that has been pushed away from where the camera saw it fail the gate (the GPIS assumes
    a static object), as do those far inside the estimate."""
    pr = potential.predict(touches.points, gradient=False, variance=True)
    sd = np.sqrt(np.maximum(pr.variance, 0.0) + (cfg.normal_scale * cfg.touch_sigma) ** 2)
    return np.abs(pr.mean) <= np.maximum(cfg.touch_gate * sd, cfg.touch_gate_floor)


def fuse_touches(potential: Any, touches: Observation, cfg: Any) -> int:
    """Adds touches (points with outward normals) to a GPIS potential in place; returns the
    number of touches added (0 for a potential that is not a GPIS, or no touches).

    Each touch: f = 0 (value noise cfg.touch_value_noise plus the position covariance through the
    normal) and grad f = normal_scale * n (per-axis std normal_scale * cfg.touch_normal_sigma *
    cfg.touch_normal_noise_factor). With cfg.touch_free_space, the point touch_free_distance
    outside along n (inside the pad) also gets f = normal_scale * touch_free_distance."""
    if len(touches) == 0 or not isinstance(potential, _core.GPIS):
        return 0
    s = cfg.normal_scale
    if cfg.touch_gate is not None and potential.num_observations:
        touches = touches.subset(np.flatnonzero(touch_consistent(potential, touches, cfg)))
        if len(touches) == 0:
            return 0
    if touches.normals is None or not cfg.touch_normals:
        potential.add(
            touches.points, value_noise=cfg.touch_value_noise + (s * cfg.touch_sigma) ** 2
        )
    else:
        potential.add(
            touches.points,
            normals=touches.normals,
            value_noise=cfg.touch_value_noise,
            gradient_noise=(s * cfg.touch_normal_sigma * cfg.touch_normal_noise_factor) ** 2,
            point_covariance=touches.covariance,
        )
    if cfg.touch_free_space and touches.normals is not None:
        d = cfg.touch_free_distance
        potential.add(
            touches.points + d * touches.normals,
            values=np.full(len(touches), s * d),
            value_noise=(s * (cfg.touch_sigma + 0.3 * d)) ** 2,
        )
    return int(len(touches))
