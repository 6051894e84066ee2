"""Shape estimation benchmark on real object meshes and made shapes, 1 cm to 1 m.

Objects: scanned and modelled meshes that ship in the ``pybullet`` wheel (pybullet_data: bunny,
duck, teddy, torus, and some of its procedurally generated random objects), superquadrics and CSG
solids made here (manifold3d), each rotated at random, scaled to a size between 1 cm and 1 m and
placed away from the origin. Every object is in one of two sets: ``tune`` (used to choose the
defaults of ``gpis_grasp.fit_shape``) and ``report`` (the numbers in docs/shape_fitting.md).

Regimes: full view (area-uniform points with normals), sparse, one side (the first hits of rays
from one camera), dense; each also with sensor noise (2 mm along the view ray, 0.1 rad per
tangent axis on the normals). Methods: ``fit_shape``; the documented path (GPIS with a
squared-exponential kernel, bias 1, fit_hyperparameters()) under its default bounds and under
wide length-scale bounds [extent / 100, 10 extent]; the same GP at the length scale that
is best against the truth (an oracle); Open3D's screened Poisson reconstruction on the same points
(skipped with a message when open3d is not importable). Metrics: volume IoU and the paper's
similarity on a grid (truth by ray parity on the closed mesh), the symmetric Chamfer distance in
units of the object's size, the fit time, and the coverage of the 95 % band of the GP's f on true
surface points that were not observed.

Run: python bench/bench_shapes.py            (6 report objects, full view, sparse, one side:
                                              a few minutes on 2 cores)
     python bench/bench_shapes.py --full     (both sets, all 8 regimes; dense with fit_shape and
                                              Poisson only unless --methods says otherwise)
     python bench/bench_shapes.py --set report --regimes ... --methods ...
Needs the 'shapes' extra (open3d-cpu, manifold3d, pybullet).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gpis_grasp as gg
import numpy as np
from gpis_grasp.experiments.meshes import (
    chamfer_distance,
    load_mesh,
    sample_surface,
)
from gpis_grasp.experiments.runner import rng_for

SENSOR_SIGMA = 0.002  #: m, along the view ray
NORMAL_SIGMA = 0.1  #: rad, per tangent axis
CAMERA_DISTANCE = 3.0  #: in object sizes from its centre
PAD = 0.2  #: the grid box is the object's bounding box grown by this fraction of its size per side


# ---- objects ----
@dataclass
class ShapeObject:
    """A closed mesh in metres, placed; `group` is "tune" or "report"."""

    name: str
    group: str
    mesh: Any
    size: float
    kind: str


def _union_of_parts(mesh: Any) -> Any:
    """One closed surface for a mesh made of separate closed parts (convex decompositions)."""
    import manifold3d as mf
    import trimesh

    parts = mesh.split(only_watertight=False)
    if len(parts) == 1:
        return mesh
    solids = [
        mf.Manifold(
            mf.Mesh(
                vert_properties=np.asarray(p.vertices, np.float32),
                tri_verts=np.asarray(p.faces, np.uint32),
            )
        )
        for p in parts
    ]
    m = mf.Manifold.batch_boolean(solids, mf.OpType.Add).to_mesh()
    return trimesh.Trimesh(np.asarray(m.vert_properties[:, :3], np.float64), m.tri_verts)


def superquadric_mesh(axes: Sequence[float], e1: float, e2: float) -> Any:
    """A closed superquadric ((|x/a|^(2/e2) + |y/b|^(2/e2))^(e2/e1) + |z/c|^(2/e1) = 1): an
    icosphere's vertices moved radially onto it (it is star-shaped), largest extent 1."""
    import trimesh

    a = np.asarray(axes, dtype=np.float64)
    a = 0.5 * a / a.max()
    m = trimesh.creation.icosphere(subdivisions=4)
    u = np.asarray(m.vertices)
    F = (np.abs(u[:, 0] / a[0]) ** (2 / e2) + np.abs(u[:, 1] / a[1]) ** (2 / e2)) ** (
        e2 / e1
    ) + np.abs(u[:, 2] / a[2]) ** (2 / e1)
    m = trimesh.Trimesh(u * (F ** (-e1 / 2))[:, None], m.faces)
    m.apply_translation(-m.bounds.mean(axis=0))
    m.apply_scale(1.0 / float(np.max(m.extents)))
    return m


def csg_mesh(name: str) -> Any:
    """Solids made by constructive geometry (manifold3d), centred, largest extent 1."""
    import manifold3d as mf
    import trimesh

    box, cyl, ball = mf.Manifold.cube, mf.Manifold.cylinder, mf.Manifold.sphere
    if name == "drilled_block":  # a block with a through hole
        s = box((1.0, 0.6, 0.4), True) - cyl(0.6, 0.15, 0.15, 48, True).rotate((90, 0, 0))
    elif name == "l_bracket":
        s = box((1.0, 0.3, 0.2), True) + box((0.2, 0.3, 0.7), True).translate((0.4, 0.0, 0.25))
    elif name == "dumbbell":
        s = (
            ball(0.25, 48).translate((-0.35, 0, 0))
            + ball(0.25, 48).translate((0.35, 0, 0))
            + cyl(0.8, 0.08, 0.08, 32, True).rotate((0, 90, 0))
        )
    elif name == "mallet":
        s = cyl(0.9, 0.06, 0.06, 32, True) + cyl(0.45, 0.16, 0.16, 48, True).rotate(
            (0, 90, 0)
        ).translate((0, 0, 0.4))
    elif name == "cup":  # a closed-bottom cup with a handle
        body = cyl(0.8, 0.3, 0.3, 64, True) - cyl(0.8, 0.25, 0.25, 64, True).translate((0, 0, 0.1))
        handle = (
            mf.Manifold.revolve(mf.CrossSection.circle(0.05, 24).translate((0.2, 0.0)), 48)
            .rotate((90, 0, 0))
            .translate((0.3, 0, 0))
        )
        s = body + handle
    elif name == "cross":
        s = (
            box((1.0, 0.25, 0.25), True)
            + box((0.25, 1.0, 0.25), True)
            + box((0.25, 0.25, 0.6), True)
        )
    else:
        raise ValueError(f"unknown CSG shape {name!r}")
    m = s.to_mesh()
    mesh = trimesh.Trimesh(np.asarray(m.vert_properties[:, :3], np.float64), m.tri_verts)
    mesh.apply_translation(-mesh.bounds.mean(axis=0))
    mesh.apply_scale(1.0 / float(np.max(mesh.extents)))
    return mesh


PACKAGE_OBJECTS = {  # name: (file in pybullet_data, group)
    "bunny": ("bunny.obj", "tune"),
    "torus": ("torus/torus_textured.obj", "tune"),
    "random_000": ("random_urdfs/000/000.obj", "tune"),
    "random_003": ("random_urdfs/003/003.obj", "tune"),
    "random_008": ("random_urdfs/008/008.obj", "tune"),
    "duck": ("duck.obj", "report"),
    "teddy": ("teddy2_VHACD_CHs.obj", "report"),
    "random_004": ("random_urdfs/004/004.obj", "report"),
    "random_012": ("random_urdfs/012/012.obj", "report"),
    "random_017": ("random_urdfs/017/017.obj", "report"),
}
SUPERQUADRICS = {  # name: (axes, e1, e2, group)
    "sq_pill": ((1.0, 0.5, 0.45), 0.6, 1.0, "tune"),
    "sq_rounded_box": ((1.0, 0.7, 0.4), 0.3, 0.3, "tune"),
    "sq_lens": ((1.0, 1.0, 0.35), 1.4, 1.0, "tune"),
    "sq_can": ((0.6, 0.6, 1.0), 0.25, 1.0, "report"),
    "sq_bar": ((1.0, 0.25, 0.2), 0.4, 0.4, "report"),
    "sq_egg": ((0.7, 0.8, 1.0), 1.0, 1.0, "report"),
    "sq_star": ((1.0, 1.0, 0.5), 1.0, 1.8, "report"),
}
CSG = {
    "l_bracket": "tune",
    "dumbbell": "tune",
    "drilled_block": "report",
    "mallet": "report",
    "cup": "report",
    "cross": "report",
}
SIZES = (0.01, 0.03, 0.1, 0.3, 1.0)  #: m, assigned in turn in each set


def _placed(mesh: Any, size: float, rng: np.random.Generator) -> Any:
    from scipy.spatial.transform import Rotation

    m = mesh.copy()
    T = np.eye(4)
    T[:3, :3] = Rotation.random(random_state=rng).as_matrix() * size
    T[:3, 3] = rng.uniform(-1.0, 1.0, 3) * 0.5
    m.apply_transform(T)
    return m


def build_objects(groups: Sequence[str], names: Sequence[str] | None = None) -> list[ShapeObject]:
    """The objects of the given groups (pybullet_data's only when pybullet is installed), or
    those of them named."""
    unit: list[tuple[str, str, str, Any]] = []
    try:
        import pybullet_data

        root = Path(pybullet_data.getDataPath())
    except ImportError:
        root = None
        print("pybullet is not installed: the package meshes are left out", file=sys.stderr)
    for name, (rel, group) in PACKAGE_OBJECTS.items():
        if root is not None and group in groups:
            unit.append((name, group, "package mesh", _union_of_parts(load_mesh(root / rel))))
    for name, (axes, e1, e2, group) in SUPERQUADRICS.items():
        if group in groups:
            unit.append((name, group, "superquadric", superquadric_mesh(axes, e1, e2)))
    for name, group in CSG.items():
        if group in groups:
            unit.append((name, group, "CSG", csg_mesh(name)))
    out = []
    for group in groups:
        members = [u for u in unit if u[1] == group]
        for k, (name, grp, kind, mesh) in enumerate(members):
            if names is not None and name not in names:
                continue
            size = SIZES[k % len(SIZES)]  # by place in the whole set, whatever is selected
            rng = rng_for(1058390, "place", name)
            out.append(ShapeObject(name, grp, _placed(mesh, size, rng), size, kind))
    return out


# ---- observations ----
def corner_normals(mesh: Any, crease: float = np.radians(30.0)) -> np.ndarray:
    """Unit normals (F, 3, 3) at each face's corners: the area-weighted mean of the normals of
    the faces around the corner's vertex that are within `crease` of the face's own, so that
    flat faces keep their normal up to a sharp edge and smooth regions are shaded smoothly (a
    box's vertex normals would point diagonally across whole faces)."""
    fn = np.asarray(mesh.face_normals)
    area = np.asarray(mesh.area_faces)
    vf = np.asarray(mesh.vertex_faces)  # (V, max degree), -1 padded
    nb = vf[mesh.faces]  # (F, 3, deg)
    valid = nb >= 0
    nbn = fn[np.where(valid, nb, 0)]  # (F, 3, deg, 3)
    close = np.einsum("fkdx,fx->fkd", nbn, fn) > np.cos(crease)
    w = np.where(valid & close, area[np.where(valid, nb, 0)], 0.0)
    out = np.einsum("fkd,fkdx->fkx", w, nbn)
    norm = np.linalg.norm(out, axis=2, keepdims=True)
    # a degenerate face (no area) has no normal of its own: its corners take its neighbours'
    return np.where(norm > 0.0, out / np.where(norm > 0.0, norm, 1.0), fn[:, None, :])


def surface_samples(
    mesh: Any, n: int, rng: np.random.Generator, normals: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """n area-uniform points with unit normals interpolated from corner normals (F, 3, 3)."""
    cn = corner_normals(mesh) if normals is None else normals
    area = np.asarray(mesh.area_faces)
    face = rng.choice(len(area), size=n, p=area / area.sum())
    u, v = rng.uniform(size=(2, n))
    flip = u + v > 1.0
    u[flip], v[flip] = 1.0 - u[flip], 1.0 - v[flip]
    w = np.stack([1.0 - u - v, u, v], axis=1)
    pts = np.einsum("nk,nkd->nd", w, np.asarray(mesh.triangles)[face])
    nrm = np.einsum("nk,nkd->nd", w, cn[face])
    return pts, nrm / np.linalg.norm(nrm, axis=1, keepdims=True)


def _ray_hits(
    tri: np.ndarray, origin: np.ndarray, dirs: np.ndarray, chunk: int = 256
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """First hits of rays origin + t dirs (R, 3) on triangles (F, 3, 3) (Moeller-Trumbore):
    t (R,) (inf for a miss), face index (R,), barycentric (R, 2)."""
    v0, e1, e2 = tri[:, 0], tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    t_out = np.full(len(dirs), np.inf)
    f_out = np.zeros(len(dirs), dtype=np.int64)
    uv_out = np.zeros((len(dirs), 2))
    s = origin - v0
    for a in range(0, len(dirs), chunk):
        d = dirs[a : a + chunk]
        p = np.cross(d[:, None, :], e2[None])
        det = np.einsum("fd,rfd->rf", e1, p)
        ok = np.abs(det) > 1e-14
        inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
        u = np.einsum("fd,rfd->rf", s, p) * inv
        q = np.cross(s, e1)
        v = np.einsum("rd,fd->rf", d, q) * inv
        t = np.einsum("fd,fd->f", e2, q)[None] * inv
        hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 1e-12)
        t = np.where(hit, t, np.inf)
        k = np.argmin(t, axis=1)
        r = np.arange(len(d))
        t_out[a : a + chunk] = t[r, k]
        f_out[a : a + chunk] = k
        uv_out[a : a + chunk] = np.stack([u[r, k], v[r, k]], axis=1)
    return t_out, f_out, uv_out


def camera_view(
    mesh: Any, n: int, rng: np.random.Generator, view: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """n points a pinhole camera sees of the mesh from direction view (unit, camera towards the
    object) at CAMERA_DISTANCE sizes: points, interpolated unit normals, ray directions."""
    centre = mesh.bounds.mean(axis=0)
    radius = 0.5 * float(np.linalg.norm(mesh.extents))
    eye = centre - view * CAMERA_DISTANCE * float(np.max(mesh.extents))
    a = np.cross(view, [1.0, 0.0, 0.0] if abs(view[0]) < 0.9 else [0.0, 1.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(view, a)
    cn = corner_normals(mesh)
    pts, nrm, ray = [], [], []
    have = 0
    while have < n:
        m = 4 * (n - have) + 64
        r = radius * np.sqrt(rng.uniform(size=m))
        phi = rng.uniform(0.0, 2.0 * np.pi, m)
        aim = centre + (r * np.cos(phi))[:, None] * a + (r * np.sin(phi))[:, None] * b
        d = aim - eye
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        t, f, uv = _ray_hits(np.asarray(mesh.triangles), eye, d)
        hit = np.isfinite(t)
        w = np.column_stack([1.0 - uv[hit].sum(axis=1), uv[hit]])
        vn = np.einsum("nk,nkd->nd", w, cn[f[hit]])
        vn /= np.linalg.norm(vn, axis=1, keepdims=True)
        pts.append(eye + t[hit, None] * d[hit])
        nrm.append(vn)
        ray.append(d[hit])
        have += int(hit.sum())
    return np.vstack(pts)[:n], np.vstack(nrm)[:n], np.vstack(ray)[:n]


def all_round_view(
    mesh: Any, n: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """n area-uniform points with normals, each with the ray of one of six cameras (along the
    object's +-x, +-y, +-z) that faces it."""
    pts, nrm = surface_samples(mesh, n, rng)
    cams = np.vstack([np.eye(3), -np.eye(3)])
    facing = nrm @ cams.T > 0.0  # camera k sits at +cams[k], looking along -cams[k]
    pick = np.array([rng.choice(np.flatnonzero(row)) for row in facing])
    return pts, nrm, -cams[pick]


def add_sensor_noise(
    pts: np.ndarray, nrm: np.ndarray, rays: np.ndarray, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """SENSOR_SIGMA along each ray, NORMAL_SIGMA per tangent axis of each normal."""
    p = pts + rng.normal(scale=SENSOR_SIGMA, size=(len(pts), 1)) * rays
    t = rng.normal(scale=NORMAL_SIGMA, size=nrm.shape)
    t -= np.sum(t * nrm, axis=1, keepdims=True) * nrm
    n = nrm + t
    return p, n / np.linalg.norm(n, axis=1, keepdims=True)


@dataclass(frozen=True)
class Regime:
    name: str
    count: int
    view: str  # "all round" or "one side"
    noisy: bool


REGIMES = {
    r.name: r
    for base in (
        ("full", 300, "all round"),
        ("sparse", 50, "all round"),
        ("one_side", 300, "one side"),
        ("dense", 3000, "all round"),
    )
    for r in (Regime(base[0], base[1], base[2], False), Regime(base[0] + "+noise", *base[1:], True))
}


@dataclass
class Observations:
    points: np.ndarray
    normals: np.ndarray
    value_noise: float
    gradient_noise: float


def observe(obj: ShapeObject, regime: Regime, seed: int) -> Observations:
    rng = rng_for(seed, "observe", obj.name, regime.name)
    if regime.view == "one side":
        view = np.array([0.6, 0.0, -0.8]) @ np.linalg.qr(rng.normal(size=(3, 3)))[0]
        pts, nrm, rays = camera_view(obj.mesh, regime.count, rng, view / np.linalg.norm(view))
    else:
        pts, nrm, rays = all_round_view(obj.mesh, regime.count, rng)
    if regime.noisy:
        pts, nrm = add_sensor_noise(pts, nrm, rays, rng)
        return Observations(pts, nrm, SENSOR_SIGMA**2, NORMAL_SIGMA**2)
    return Observations(pts, nrm, (1e-3 * obj.size) ** 2, 1e-3)


# ---- truth and metrics ----
@dataclass
class Truth:
    bounds: np.ndarray
    resolution: int
    grid: np.ndarray
    inside: np.ndarray
    surface: np.ndarray  # reference surface samples for the Chamfer distance
    held_out: np.ndarray  # surface points never observed, for the calibration
    size: float


def inside_on_grid(mesh: Any, axes: Sequence[np.ndarray]) -> np.ndarray:
    """Inside mask (C order) of a closed mesh on the grid with these axes, by the parity of the
    crossings of each grid column along z (O(faces + grid points), where the winding number is
    O(faces x grid points))."""
    xs, ys, zs = axes
    tri = np.asarray(mesh.triangles)
    toggles = np.zeros((len(xs), len(ys), len(zs) + 1), dtype=np.int64)
    for t in tri:
        (x0, y0, z0), (x1, y1, z1), (x2, y2, z2) = t
        det = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0)
        if det == 0.0:
            continue
        i = np.arange(np.searchsorted(xs, min(x0, x1, x2)), np.searchsorted(xs, max(x0, x1, x2)))
        j = np.arange(np.searchsorted(ys, min(y0, y1, y2)), np.searchsorted(ys, max(y0, y1, y2)))
        if len(i) == 0 or len(j) == 0:
            continue
        X, Y = np.meshgrid(xs[i], ys[j], indexing="ij")
        u = ((X - x0) * (y2 - y0) - (x2 - x0) * (Y - y0)) / det
        v = ((x1 - x0) * (Y - y0) - (X - x0) * (y1 - y0)) / det
        hit = (u >= 0.0) & (v >= 0.0) & (u + v < 1.0)
        if not hit.any():
            continue
        z = z0 + u[hit] * (z1 - z0) + v[hit] * (z2 - z0)
        ii, jj = np.meshgrid(i, j, indexing="ij")
        np.add.at(toggles, (ii[hit], jj[hit], np.searchsorted(zs, z)), 1)
    return (np.cumsum(toggles, axis=2)[:, :, :-1] % 2 == 1).ravel()


def make_truth(obj: ShapeObject, resolution: int, seed: int) -> Truth:
    lo, hi = obj.mesh.bounds
    pad = PAD * obj.size
    bounds = np.array([lo - pad, hi + pad])
    axes, grid = gg.grid_points(bounds, resolution)
    inside = inside_on_grid(obj.mesh, axes)
    rng = rng_for(seed, "truth", obj.name)
    surface = sample_surface(obj.mesh, 4000, rng)[0]
    held_out = sample_surface(obj.mesh, 400, rng)[0]
    return Truth(bounds, resolution, grid, inside, surface, held_out, obj.size)


class _GridValues:
    """A potential that answers with values computed on the truth's grid (shape_similarity and
    volume_iou evaluate on that same grid)."""

    def __init__(self, values: np.ndarray) -> None:
        self.values = values

    def __call__(self, points: np.ndarray) -> np.ndarray:
        if points.shape[0] != self.values.shape[0]:
            raise ValueError("queried off the grid these values were computed on")
        return self.values


@dataclass
class Estimate:
    """What a method returns: f on the grid (< 0 inside), a surface, optionally the GP."""

    grid_values: np.ndarray
    surface: np.ndarray
    seconds: float
    gp: Any = None
    note: str = ""


def _surface_of_grid(values: np.ndarray, truth: Truth, seed: int) -> np.ndarray:
    import trimesh
    from skimage import measure

    f = values.reshape((truth.resolution,) * 3)
    if f.min() > 0.0 or f.max() < 0.0:
        return np.zeros((0, 3))
    step = (truth.bounds[1] - truth.bounds[0]) / (truth.resolution - 1)
    v, faces, _, _ = measure.marching_cubes(f, 0.0, spacing=tuple(step))
    m = trimesh.Trimesh(v + truth.bounds[0], faces, process=False)
    return sample_surface(m, 4000, np.random.default_rng(seed), smooth_normals=False)[0]


def gp_estimate(gp: Any, truth: Truth, seconds: float, note: str = "") -> Estimate:
    f = np.asarray(gp.predict(truth.grid, gradient=False, variance=False).mean)
    return Estimate(f, _surface_of_grid(f, truth, 7), seconds, gp, note)


def metrics(est: Estimate, truth: Truth) -> dict[str, float]:
    t = _GridValues(np.where(truth.inside, -1.0, 1.0))
    e = _GridValues(est.grid_values)
    out = {
        "iou": gg.volume_iou(t, e, truth.bounds, truth.resolution),
        "similarity": gg.shape_similarity(t, e, truth.bounds, truth.resolution),
        "chamfer": chamfer_distance(est.surface, truth.surface) / truth.size,
        "seconds": est.seconds,
    }
    if est.gp is not None:
        p = est.gp.predict(truth.held_out, gradient=False, variance=True)
        z = np.asarray(p.mean) / np.sqrt(np.maximum(np.asarray(p.variance), 1e-300))
        out["coverage95"] = float(np.mean(np.abs(z) < 1.959964))
        out["z_sd"] = float(np.std(z))
    return out


# ---- methods ----
def run_fit_shape(obs: Observations, truth: Truth) -> Estimate:
    t = time.perf_counter()
    gp = gg.fit_shape(
        obs.points, obs.normals, value_noise=obs.value_noise, gradient_noise=obs.gradient_noise
    )
    est = gp_estimate(gp, truth, time.perf_counter() - t)
    prior = gp.prior_mean.evaluate(truth.grid, gradient=False).value
    t = np.where(truth.inside, -1.0, 1.0)
    iou = gg.volume_iou(_GridValues(t), _GridValues(prior), truth.bounds, truth.resolution)
    h = gp.hyperparameters
    est.note = f"prior IoU {iou:.3f} l={h.length_scale / truth.size:.3f}"
    return est


def _documented(obs: Observations, truth: Truth, wide_bounds: bool) -> Estimate:
    t = time.perf_counter()
    gp = gg.GPIS(gg.SquaredExponential(0.05), 1.0)
    gp.add(
        obs.points,
        normals=obs.normals,
        value_noise=obs.value_noise,
        gradient_noise=obs.gradient_noise,
    )
    if wide_bounds:
        extent = float(np.max(np.ptp(obs.points, axis=0)))
        gp.fit_hyperparameters(length_scale_bounds=(extent / 100.0, extent * 10.0))
    else:
        gp.fit_hyperparameters()
    note = f"l = {gp.hyperparameters.length_scale / truth.size:.3g} size"
    return gp_estimate(gp, truth, time.perf_counter() - t, note)


def run_documented(obs: Observations, truth: Truth) -> Estimate:
    return _documented(obs, truth, wide_bounds=False)


def run_documented_wide(obs: Observations, truth: Truth) -> Estimate:
    return _documented(obs, truth, wide_bounds=True)


ORACLE_SCALES = (0.05, 0.1, 0.2, 0.3, 0.5, 0.8)  #: length scales in object sizes


def run_oracle(
    obs: Observations, truth: Truth, scales: Sequence[float] = ORACLE_SCALES
) -> Estimate:
    """The documented GP at each length scale; the one with the best IoU against the truth."""
    best, best_iou = None, -1.0
    for s in scales:
        t = time.perf_counter()
        gp = gg.GPIS(gg.SquaredExponential(s * truth.size), 1.0)
        gp.add(
            obs.points,
            normals=obs.normals,
            value_noise=obs.value_noise,
            gradient_noise=obs.gradient_noise,
        )
        est = gp_estimate(gp, truth, time.perf_counter() - t, f"l = {s} size")
        iou = metrics(Estimate(est.grid_values, np.zeros((1, 3)), 0.0), truth)["iou"]
        if iou > best_iou:
            best, best_iou = est, iou
    return best


POISSON_DEPTH = 8


def run_poisson(obs: Observations, truth: Truth, depth: int | None = None) -> Estimate:
    """Open3D's screened Poisson reconstruction; inside by ray parity on its mesh."""
    import open3d as o3d

    t = time.perf_counter()
    pcd = o3d.geometry.PointCloud()
    pcd.points = o3d.utility.Vector3dVector(obs.points)
    pcd.normals = o3d.utility.Vector3dVector(obs.normals)
    mesh, _ = o3d.geometry.TriangleMesh.create_from_point_cloud_poisson(
        pcd, depth=depth or POISSON_DEPTH
    )
    seconds = time.perf_counter() - t
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(mesh))
    occ = scene.compute_occupancy(o3d.core.Tensor(truth.grid.astype(np.float32))).numpy()
    import trimesh

    m = trimesh.Trimesh(np.asarray(mesh.vertices), np.asarray(mesh.triangles), process=False)
    surf = sample_surface(m, 4000, np.random.default_rng(7), smooth_normals=False)[0]
    return Estimate(np.where(occ > 0.5, -1.0, 1.0), surf, seconds)


METHODS: dict[str, Callable[[Observations, Truth], Estimate]] = {
    "fit_shape": run_fit_shape,
    "documented": run_documented,
    "documented_wide": run_documented_wide,
    "oracle_l": run_oracle,
    "poisson": run_poisson,
}


# ---- running and reporting ----
@dataclass
class Result:
    obj: str
    group: str
    size: float
    regime: str
    method: str
    values: dict[str, float] = field(default_factory=dict)
    note: str = ""


def run(
    objects: Sequence[ShapeObject],
    regimes: Sequence[str],
    methods: Sequence[str],
    resolution: int,
    seed: int,
    verbose: bool = True,
) -> list[Result]:
    results = []
    for obj in objects:
        truth = make_truth(obj, resolution, seed)
        for rname in regimes:
            obs = observe(obj, REGIMES[rname], seed)
            for mname in methods:
                est = METHODS[mname](obs, truth)
                r = Result(
                    obj.name, obj.group, obj.size, rname, mname, metrics(est, truth), est.note
                )
                results.append(r)
                if verbose:
                    v = r.values
                    cov = f" cov95 {v['coverage95']:.2f}" if "coverage95" in v else ""
                    print(
                        f"  {obj.name:15s} {obj.size:5.2f} m {rname:15s} {mname:19s} "
                        f"IoU {v['iou']:.3f} sim {v['similarity']:6.3f} "
                        f"CD {v['chamfer']:.4f} {v['seconds']:6.2f} s{cov} {r.note}",
                        flush=True,
                    )
    return results


def table(results: Sequence[Result], methods: Sequence[str], regimes: Sequence[str]) -> str:
    lines = [
        "median over objects: IoU / similarity / Chamfer (size = 1) / fit seconds "
        "[IoU / Poisson's IoU in the same run]",
        f"{'regime':15s} " + " ".join(f"{m:>33s}" for m in methods),
    ]
    for rname in regimes:
        cells = []
        pois = [r.values["iou"] for r in results if r.regime == rname and r.method == "poisson"]
        for m in methods:
            sel = [r.values for r in results if r.regime == rname and r.method == m]
            if not sel:
                cells.append(f"{'-':>33s}")
                continue
            med = {k: float(np.median([s[k] for s in sel])) for k in sel[0]}
            ratio = f"[{med['iou'] / np.median(pois):.2f}]" if pois and m != "poisson" else ""
            cells.append(
                f"{med['iou']:.3f}/{med['similarity']:.3f}/{med['chamfer']:.4f}/"
                f"{med['seconds']:5.2f}{ratio:>7s}".rjust(33)
            )
        lines.append(f"{rname:15s} " + " ".join(cells))
    cal = [r for r in results if "coverage95" in r.values]
    if cal:
        lines.append("")
        lines.append("95 % band coverage of f on held-out true surface points (median, min-max):")
        for m in methods:
            for rname in regimes:
                c = [r.values["coverage95"] for r in cal if r.method == m and r.regime == rname]
                if c:
                    lines.append(
                        f"  {m:19s} {rname:15s} {np.median(c):.2f} ({min(c):.2f}-{max(c):.2f})"
                    )
    return "\n".join(lines)


QUICK_OBJECTS = ("duck", "teddy", "random_012", "sq_can", "drilled_block", "cup")
QUICK_REGIMES = ("full", "sparse", "one_side")
#: the oracle and the documented paths refit 3000 points with normals many times (a 12000^2
#: system each): dense runs only fit_shape and Poisson unless asked
DENSE_METHODS = ("fit_shape", "poisson")


def main(argv: Sequence[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--full", action="store_true", help="every object of both sets, all regimes")
    ap.add_argument("--set", choices=["tune", "report", "both"], default=None)
    ap.add_argument("--objects", nargs="*", default=None, help="object names")
    ap.add_argument("--regimes", nargs="*", default=None, choices=sorted(REGIMES))
    ap.add_argument("--methods", nargs="*", default=None, choices=list(METHODS))
    ap.add_argument("--resolution", type=int, default=40, help="grid points per axis")
    ap.add_argument("--seed", type=int, default=2011)
    ap.add_argument("--quiet", action="store_true", help="print the table only")
    args = ap.parse_args(argv)
    groups = {"tune": ["tune"], "report": ["report"], "both": ["tune", "report"]}[
        args.set or ("both" if args.full else "report")
    ]
    names = args.objects or (None if (args.full or args.set) else list(QUICK_OBJECTS))
    regimes = args.regimes or (list(REGIMES) if args.full else list(QUICK_REGIMES))
    methods = args.methods or list(METHODS)
    if "poisson" in methods:
        try:
            import open3d  # noqa: F401
        except ImportError:
            print("open3d is not importable (pip install open3d-cpu): Poisson is skipped")
            methods = [m for m in methods if m != "poisson"]
    objects = build_objects(groups, names)
    t0 = time.perf_counter()
    results = []
    for rname in regimes:
        ms = methods
        if REGIMES[rname].count > 1000 and args.methods is None:
            ms = [m for m in methods if m in DENSE_METHODS]
        results += run(objects, [rname], ms, args.resolution, args.seed, not args.quiet)
    print(table(results, methods, regimes))
    sizes = ", ".join(f"{o.name} {o.size:g} m" for o in objects)
    print(
        f"{len(objects)} objects ({sizes}); grid {args.resolution}^3; "
        f"{time.perf_counter() - t0:.0f} s"
    )


if __name__ == "__main__":
    main()
