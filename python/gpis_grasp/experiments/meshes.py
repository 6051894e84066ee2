"""Shape estimation of real object meshes from sampled surface points with normals (3D).

Meshes: the Stanford bunny, the duck and the torus that ship as data in the ``pybullet`` wheel
(``pybullet_data``; used when pybullet is installed), and the paper's three objects (box, can,
ball) that the project builds with trimesh and writes as STL, PLY and OBJ, so that every format
goes through the loader. Each mesh is centred and scaled to a largest extent of 1; for growing
numbers of points (area-uniform, with the interpolated vertex normals) a 3D GPIS is fitted and
compared with the mesh on a grid: volume IoU, the paper's similarity (inside of the mesh by the
generalised winding number, so no ray library is needed) and the symmetric Chamfer distance
(mean of both directions' nearest-neighbour distances between surface samples, in the unit of
the largest extent). The estimated surfaces are exported as PLY and OBJ.

Each mesh is one runner task (seeded, resumable, on Dask like the other experiments).

:func:`concave_objects` gives the grasp experiment's concave objects (``grasp-experiment
--concave``): pybullet_data's duck and bunny and a cup, an L-bracket and a ring the project
builds, at graspable sizes, each simulated as a compound of its convex parts (coacd, stored with
the package).

:func:`scan_surface` gives what a scanner sees of a closed mesh (first hits of rays from
viewpoints all round, :func:`first_hits`): faces no ray reaches from outside, such as the walls
where a convex decomposition's parts touch, give no points (``bench/bench_dense.py`` uses it).
"""

from __future__ import annotations

import csv
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

import gpis_grasp as gg
from gpis_grasp.experiments.runner import Task, rng_for, run_tasks

__all__ = [
    "CONCAVE_OBJECTS",
    "SurfaceScan",
    "builtin_meshes",
    "chamfer_distance",
    "concave_meshes",
    "concave_objects",
    "first_hits",
    "load_mesh",
    "mesh_sources",
    "mesh_task",
    "run_mesh_study",
    "sample_surface",
    "scan_surface",
    "scan_viewpoints",
    "winding_number",
]

PACKAGE_MESHES = {"bunny": "bunny.obj", "duck": "duck.obj", "torus": "torus/torus_textured.obj"}
HALF_BOX = 0.7  #: the grid box is [-0.7, 0.7]^3 around the unit-extent mesh
LENGTH_SCALE = 0.3
COUNTS = (10, 25, 50, 100, 200)


def builtin_meshes(directory: Path) -> dict[str, Path]:
    """The paper's objects as mesh files written by the project: box.stl, can.ply, ball.obj."""
    import trimesh

    directory.mkdir(parents=True, exist_ok=True)
    meshes = {
        "box": (trimesh.creation.box(extents=(0.16, 0.10, 0.07)), "stl"),
        "can": (trimesh.creation.cylinder(radius=0.035, height=0.12, sections=48), "ply"),
        "ball": (trimesh.creation.icosphere(subdivisions=3, radius=0.045), "obj"),
    }
    out = {}
    for name, (mesh, ext) in meshes.items():
        path = directory / f"{name}.{ext}"
        mesh.export(path)
        out[name] = path
    return out


def mesh_sources(directory: Path) -> dict[str, Path]:
    """name -> mesh file: the project's own meshes, and pybullet_data's if pybullet is there."""
    sources = builtin_meshes(directory)
    try:
        import pybullet_data
    except ImportError:
        return sources
    root = Path(pybullet_data.getDataPath())
    for name, rel in PACKAGE_MESHES.items():
        if (root / rel).exists():
            sources[name] = root / rel
    return sources


def load_mesh(path: str | Path) -> Any:
    """A trimesh.Trimesh from OBJ/STL/PLY, vertices merged across texture seams, centred on its
    bounding box and scaled to a largest extent of 1."""
    import trimesh

    mesh = trimesh.load(str(path), force="mesh", process=True)
    mesh.merge_vertices(merge_tex=True, merge_norm=True)
    trimesh.repair.fix_normals(mesh)
    mesh.apply_translation(-mesh.bounds.mean(axis=0))
    mesh.apply_scale(1.0 / float(np.max(mesh.extents)))
    return mesh


def sample_surface(
    mesh: Any, n: int, rng: np.random.Generator, smooth_normals: bool = True
) -> tuple[np.ndarray, np.ndarray]:
    """n area-uniform points on the mesh with unit outward normals (barycentric interpolation of
    the vertex normals, or the face normals)."""
    tri = mesh.triangles
    area = mesh.area_faces
    face = rng.choice(len(tri), size=n, p=area / area.sum())
    u, v = rng.uniform(size=(2, n))
    flip = u + v > 1.0
    u[flip], v[flip] = 1.0 - u[flip], 1.0 - v[flip]
    w = np.stack([1.0 - u - v, u, v], axis=1)
    pts = np.einsum("nk,nkd->nd", w, tri[face])
    if smooth_normals:
        vn = mesh.vertex_normals[mesh.faces[face]]
        nrm = np.einsum("nk,nkd->nd", w, vn)
    else:
        nrm = mesh.face_normals[face]
    return pts, nrm / np.linalg.norm(nrm, axis=1, keepdims=True)


def winding_number(mesh: Any, points: np.ndarray, chunk: int = 4096) -> np.ndarray:
    """Generalised winding number of a triangle mesh at points (N, 3) (van Oosterom-Strackee
    solid angles, batched in chunks): about 1 inside a closed outward-oriented mesh, 0 outside."""
    tri = np.asarray(mesh.triangles)
    out = np.empty(len(points))
    for s in range(0, len(points), chunk):
        p = points[s : s + chunk]
        a, b, c = (tri[None, :, k, :] - p[:, None, :] for k in range(3))
        la, lb, lc = (np.linalg.norm(x, axis=2) for x in (a, b, c))
        det = np.einsum("nfd,nfd->nf", a, np.cross(b, c))
        den = (
            la * lb * lc
            + np.einsum("nfd,nfd->nf", a, b) * lc
            + np.einsum("nfd,nfd->nf", b, c) * la
            + np.einsum("nfd,nfd->nf", c, a) * lb
        )
        out[s : s + chunk] = np.sum(np.arctan2(det, den), axis=1) / (2.0 * np.pi)
    return out


def first_hits(
    triangles: np.ndarray, eye: np.ndarray, directions: np.ndarray, rays_per_tile: int = 16
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """First hits of rays eye + t d (d: directions (R, 3), unit) on triangles (F, 3, 3), by
    Moeller-Trumbore: t (R,) (inf for a miss), the face hit (R,) (-1 for a miss) and its
    barycentric coordinates (R, 2). The rays share their origin: rays and triangles are binned
    by their central projection onto a plane facing the rays' mean direction (a grid of tiles of
    about rays_per_tile rays), and each ray is tested against the triangles whose projection
    overlaps its tile (those reaching behind the eye: against every ray). Raises ValueError when
    the rays do not lie within 85 degrees of their mean direction."""
    tri = np.asarray(triangles, dtype=np.float64)
    d = np.asarray(directions, dtype=np.float64)
    eye = np.asarray(eye, dtype=np.float64).reshape(3)
    w = d.mean(axis=0)
    w /= max(float(np.linalg.norm(w)), 1e-300)
    dw = d @ w
    if np.any(dw < np.cos(np.radians(85.0))):
        raise ValueError("directions must lie within 85 degrees of their mean direction")
    a = np.cross(w, [1.0, 0.0, 0.0] if abs(w[0]) < 0.9 else [0.0, 1.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(w, a)
    ray_uv = np.column_stack([d @ a, d @ b]) / dw[:, None]
    q = tri - eye
    depth = q @ w  # (F, 3)
    front = np.all(depth > 1e-12 * max(float(np.max(np.abs(q))), 1e-300), axis=1)
    tri_uv = np.stack([q @ a, q @ b], axis=-1) / np.where(front[:, None], depth, 1.0)[..., None]
    lo, hi = ray_uv.min(axis=0), ray_uv.max(axis=0)
    tiles = max(1, int(np.sqrt(len(d) / max(rays_per_tile, 1))))
    step = np.maximum((hi - lo) / tiles, 1e-300)

    def cell(uv: np.ndarray) -> np.ndarray:
        return np.clip(np.floor((uv - lo) / step).astype(np.int64), 0, tiles - 1)

    ray_tile = cell(ray_uv) @ [tiles, 1]
    # each front triangle's tiles: those overlapping the bounding box of its projection
    tlo, thi = tri_uv.min(axis=1), tri_uv.max(axis=1)
    seen = front & np.all(thi >= lo, axis=1) & np.all(tlo <= hi, axis=1)
    f_seen = np.flatnonzero(seen)
    c0, c1 = cell(tlo[f_seen]), cell(thi[f_seen])
    ni, nj = c1[:, 0] - c0[:, 0] + 1, c1[:, 1] - c0[:, 1] + 1
    count = ni * nj
    owner = np.repeat(np.arange(len(f_seen)), count)
    k = np.arange(int(count.sum())) - np.repeat(np.cumsum(count) - count, count)
    pair_tile = (c0[owner, 0] + k // nj[owner]) * tiles + c0[owner, 1] + k % nj[owner]
    order = np.argsort(pair_tile, kind="stable")
    pair_tile, pair_face = pair_tile[order], f_seen[owner[order]]
    behind = np.flatnonzero(~front)  # tested against every ray
    ray_order = np.argsort(ray_tile, kind="stable")
    t_out = np.full(len(d), np.inf)
    f_out = np.full(len(d), -1, dtype=np.int64)
    uv_out = np.zeros((len(d), 2))
    starts = np.searchsorted(ray_tile[ray_order], np.arange(tiles * tiles + 1))
    pstarts = np.searchsorted(pair_tile, np.arange(tiles * tiles + 1))
    v0, e1, e2 = tri[:, 0], tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    s_all = eye - v0
    q_all = np.cross(s_all, e1)
    for c in range(tiles * tiles):
        rays = ray_order[starts[c] : starts[c + 1]]
        faces = np.concatenate([pair_face[pstarts[c] : pstarts[c + 1]], behind])
        if len(rays) == 0 or len(faces) == 0:
            continue
        dr = d[rays]
        p = np.cross(dr[:, None, :], e2[faces][None])  # (r, f, 3)
        det = np.einsum("fd,rfd->rf", e1[faces], p)
        ok = np.abs(det) > 1e-300
        inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
        u = np.einsum("fd,rfd->rf", s_all[faces], p) * inv
        v = np.einsum("rd,fd->rf", dr, q_all[faces]) * inv
        t = np.einsum("fd,fd->f", e2[faces], q_all[faces])[None] * inv
        hit = ok & (u >= 0.0) & (v >= 0.0) & (u + v <= 1.0) & (t > 0.0)
        t = np.where(hit, t, np.inf)
        best = np.argmin(t, axis=1)
        r = np.arange(len(rays))
        tb = t[r, best]
        got = np.isfinite(tb)
        t_out[rays[got]] = tb[got]
        f_out[rays[got]] = faces[best[got]]
        uv_out[rays[got]] = np.column_stack([u[r, best], v[r, best]])[got]
    return t_out, f_out, uv_out


@dataclass
class SurfaceScan:
    """Points a scanner sees: points (N, 3) on the mesh, unit normals (N, 3), the unit direction
    of the ray that hit each (N, 3), the viewpoint it came from (N, 3) and the face hit (N,)."""

    points: np.ndarray
    normals: np.ndarray
    rays: np.ndarray
    eyes: np.ndarray
    faces: np.ndarray


def scan_viewpoints(views: int, rng: np.random.Generator) -> np.ndarray:
    """views unit directions spread evenly over the sphere (a Fibonacci lattice), turned by a
    random rotation."""
    if views < 1:
        raise ValueError(f"views must be at least 1, got {views}")
    k = np.arange(views) + 0.5
    z = 1.0 - 2.0 * k / views
    phi = np.pi * (1.0 + np.sqrt(5.0)) * k
    r = np.sqrt(1.0 - z * z)
    u = np.column_stack([r * np.cos(phi), r * np.sin(phi), z])
    Q, R = np.linalg.qr(rng.normal(size=(3, 3)))
    Q = Q * np.sign(np.diag(R))
    return u @ Q.T


def scan_surface(
    mesh: Any,
    n: int,
    rng: np.random.Generator,
    views: int = 32,
    distance: float = 3.0,
    corner_normals: np.ndarray | None = None,
) -> SurfaceScan:
    """n points a scanner sees of a closed, outward-oriented mesh: pinhole viewpoints at
    `distance` largest extents from the mesh's bounding-box centre in `views` directions
    (scan_viewpoints), each casting rays aimed uniformly over the disc of the bounding sphere
    facing it, in rounds until there are at least n first hits; then n of the hits drawn at
    random (in random order). Surfaces no ray reaches from outside (the faces where separate
    closed parts touch, the inner walls of closed cavities) give no points. Normals: the hit
    face's outward normal, or the barycentric blend of corner_normals (F, 3, 3) at the hit,
    normalised."""
    if n < 1:
        raise ValueError(f"n must be at least 1, got {n}")
    if not distance > 0.0:
        raise ValueError(f"distance must be positive, got {distance}")
    tri = np.asarray(mesh.triangles, dtype=np.float64)
    centre = np.asarray(mesh.bounds, dtype=np.float64).mean(axis=0)
    extent = float(np.max(mesh.extents))
    radius = 0.5 * float(np.linalg.norm(mesh.extents))
    if distance * extent <= radius:
        raise ValueError("distance must put the viewpoints outside the mesh's bounding sphere")
    dirs = scan_viewpoints(views, rng)
    frames = []
    for v in dirs:
        a = np.cross(v, [1.0, 0.0, 0.0] if abs(v[0]) < 0.9 else [0.0, 1.0, 0.0])
        a /= np.linalg.norm(a)
        frames.append((centre + v * distance * extent, a, np.cross(v, a)))
    parts: list[tuple[np.ndarray, ...]] = []
    have = 0
    while have < n:
        m = int(np.ceil(1.5 * (n - have) / views)) + 16  # rays per view this round
        for eye, a, b in frames:
            r = radius * np.sqrt(rng.uniform(size=m))
            phi = rng.uniform(0.0, 2.0 * np.pi, m)
            aim = centre + (r * np.cos(phi))[:, None] * a + (r * np.sin(phi))[:, None] * b
            d = aim - eye
            d /= np.linalg.norm(d, axis=1, keepdims=True)
            t, f, uv = first_hits(tri, eye, d)
            hit = np.isfinite(t)
            parts.append(
                (eye + t[hit, None] * d[hit], d[hit], np.tile(eye, (hit.sum(), 1)), f[hit], uv[hit])
            )
            have += int(hit.sum())
    pts, rays, eyes, faces, uv = (np.concatenate([p[i] for p in parts]) for i in range(5))
    pick = rng.choice(len(pts), size=n, replace=False)
    pts, rays, eyes, faces, uv = pts[pick], rays[pick], eyes[pick], faces[pick], uv[pick]
    if corner_normals is None:
        nrm = np.asarray(mesh.face_normals, dtype=np.float64)[faces]
    else:
        w = np.column_stack([1.0 - uv.sum(axis=1), uv])
        nrm = np.einsum("nk,nkd->nd", w, np.asarray(corner_normals)[faces])
        nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    return SurfaceScan(pts, nrm, rays, eyes, faces)


def chamfer_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Symmetric Chamfer distance: mean nearest distance a -> b plus b -> a, halved."""
    from scipy.spatial import cKDTree

    if len(a) == 0 or len(b) == 0:
        return float("inf")
    da, _ = cKDTree(b).query(a)
    db, _ = cKDTree(a).query(b)
    return 0.5 * (float(np.mean(da)) + float(np.mean(db)))


def _marching_cubes(f: np.ndarray, bounds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The zero level set of grid values f (r, r, r) over bounds: (vertices, faces)."""
    from skimage import measure

    if f.min() > 0.0 or f.max() < 0.0:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)
    step = (bounds[1] - bounds[0]) / (np.array(f.shape) - 1)
    verts, faces, _, _ = measure.marching_cubes(f, 0.0, spacing=tuple(step))
    return verts + bounds[0], faces.astype(np.int64)


def _surface_samples(
    verts: np.ndarray, faces: np.ndarray, n: int, rng: np.random.Generator
) -> np.ndarray:
    import trimesh

    if len(faces) == 0:
        return np.zeros((0, 3))
    m = trimesh.Trimesh(verts, faces, process=False)
    return sample_surface(m, n, rng, smooth_normals=False)[0]


def mesh_task(key: str, params: dict, base_seed: int) -> list[dict]:
    """One mesh: metrics for each count of observed points; exports the estimated surfaces."""
    import trimesh

    name = key.removeprefix("mesh-")
    mesh = load_mesh(params["path"])
    res = int(params["resolution"])
    bounds = np.array([[-HALF_BOX] * 3, [HALF_BOX] * 3])
    _, grid = gg.grid_points(bounds, res)
    true_inside = winding_number(mesh, grid) > 0.5
    ref = sample_surface(mesh, 4000, rng_for(base_seed, "mesh-reference", name))[0]
    counts = sorted(int(c) for c in params["counts"])
    pts, nrm = sample_surface(mesh, counts[-1], rng_for(base_seed, "mesh-points", name))
    export = Path(params["export_dir"]) if params.get("export_dir") else None
    gp = gg.GPIS(gg.SquaredExponential(float(params["length_scale"])))
    rows, have = [], 0
    for c in counts:
        gp.add(pts[have:c], normals=nrm[have:c], value_noise=1e-4, gradient_noise=1e-2)
        have = c
        f = gp.predict(grid, gradient=False, variance=False).mean.reshape((res,) * 3)
        est_inside = f.ravel() < 0.0
        t, e = true_inside, est_inside
        vt = np.count_nonzero(t)
        sim = (np.count_nonzero(t & e) - np.count_nonzero(e & ~t)) / vt
        iou = np.count_nonzero(t & e) / max(np.count_nonzero(t | e), 1)
        verts, faces = _marching_cubes(f, bounds)
        est = _surface_samples(verts, faces, 4000, rng_for(base_seed, "mesh-est", name, c))
        row = dict(
            mesh=name,
            source=Path(params["path"]).name,
            faces=len(mesh.faces),
            watertight=int(mesh.is_watertight),
            count=c,
            similarity=float(sim),
            iou=float(iou),
            chamfer=chamfer_distance(est, ref),
        )
        if export is not None and len(faces):
            export.mkdir(parents=True, exist_ok=True)
            surf = trimesh.Trimesh(verts, faces, process=False)
            for ext in ("ply", "obj"):
                surf.export(export / f"{name}_{c:03d}.{ext}")
            row["exported"] = f"{name}_{c:03d}.ply"
        rows.append(row)
    return rows


def run_mesh_study(
    out: Path,
    seed: int = 5,
    resolution: int = 32,
    counts: Sequence[int] = COUNTS,
    names: Sequence[str] | None = None,
    workers: int = 2,
    scheduler: str | None = None,
    resume: bool = False,
    progress: bool = True,
    processes: bool = True,
    export: bool = True,
) -> dict[str, Any]:
    """Every mesh as one task; writes out/meshes.csv and the exported surfaces in out/estimates."""
    out.mkdir(parents=True, exist_ok=True)
    sources = mesh_sources(out / "source")
    if names is not None:
        sources = {k: v for k, v in sources.items() if k in names}
    params = {
        "resolution": resolution,
        "counts": list(counts),
        "length_scale": LENGTH_SCALE,
        "export_dir": str(out / "estimates") if export else "",
    }
    tasks = [Task(f"mesh-{n}", {**params, "path": str(p)}) for n, p in sources.items()]
    records = run_tasks(
        mesh_task,
        tasks,
        out / "results.jsonl",
        seed,
        meta={"experiment": "meshes", **params, "meshes": sorted(sources)},
        workers=workers,
        scheduler=scheduler,
        resume=resume,
        progress=progress,
        processes=processes,
        desc="meshes",
    )
    rows = [r for rec in records for r in rec["rows"]]
    fields = [
        "mesh",
        "source",
        "faces",
        "watertight",
        "count",
        "similarity",
        "iou",
        "chamfer",
        "exported",
    ]
    with open(out / "meshes.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        for r in rows:
            w.writerow(
                {
                    k: (f"{r[k]:.6g}" if isinstance(r.get(k), float) else r.get(k, ""))
                    for k in fields
                }
            )
    paths = [str(out / "meshes.csv")] + _plot(rows, out / "meshes")
    return {
        "paths": paths,
        "rows": rows,
        "package_meshes": "pybullet_data"
        if any(n in sources for n in PACKAGE_MESHES)
        else "none (pybullet not installed)",
    }


def _plot(rows: Sequence[dict], stem: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6))
    for name in dict.fromkeys(r["mesh"] for r in rows):
        sel = [r for r in rows if r["mesh"] == name]
        c = [r["count"] for r in sel]
        for ax, k in zip(axes, ("iou", "similarity", "chamfer")):
            ax.plot(c, [r[k] for r in sel], "o-", ms=3, label=name)
    for ax, k in zip(axes, ("volume IoU", "paper similarity", "Chamfer distance (extent = 1)")):
        ax.set_xscale("log")
        ax.set_xlabel("observed points (with normals)")
        ax.set_title(k, fontsize=10)
        ax.grid(alpha=0.3)
    axes[2].set_yscale("log")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    paths = [stem.with_suffix(".png"), stem.with_suffix(".svg")]
    fig.savefig(paths[0], dpi=120)
    fig.savefig(paths[1])
    plt.close(fig)
    return [str(p) for p in paths]


# ---- concave objects for the grasp experiment ----
#: name -> (what it is, mass in kg); sizes in :func:`concave_meshes`.
CONCAVE_OBJECTS = {
    "cup": ("an open cup, 7.2 cm across, 9 cm tall, 5 mm wall", 0.12),
    "bracket": ("an upright L-bracket, legs 6 cm by 2 cm, 9 cm tall", 0.12),
    "ring": ("a ring lying flat, 9 cm across, 5.6 cm hole, 5 cm tall", 0.12),
    "duck": ("pybullet_data's duck, 9 cm long", 0.10),
    "bunny": ("pybullet_data's bunny, 10 cm long", 0.10),
}


def _upright(mesh: Any, length: float) -> Any:
    """A y-up mesh (pybullet_data's) turned z-up and scaled to the given largest extent."""
    import trimesh

    mesh = mesh.copy()
    mesh.merge_vertices(merge_tex=True, merge_norm=True)
    trimesh.repair.fix_normals(mesh)
    mesh.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    mesh.apply_scale(length / float(np.max(mesh.extents)))
    return mesh


def concave_meshes(names: Sequence[str] | None = None) -> dict[str, Any]:
    """name -> closed trimesh.Trimesh of each concave object, or of those named (the duck and
    the bunny only where pybullet_data is installed)."""
    import trimesh

    if names is not None and set(names) - set(CONCAVE_OBJECTS):
        raise ValueError(
            f"names has {sorted(set(names) - set(CONCAVE_OBJECTS))}, expected some of "
            f"{list(CONCAVE_OBJECTS)}"
        )
    want = list(CONCAVE_OBJECTS) if names is None else list(names)

    r, h, wall, base = 0.036, 0.09, 0.005, 0.006
    cup = trimesh.creation.revolve(
        np.array([[0, 0], [r, 0], [r, h], [r - wall, h], [r - wall, base], [0, base], [0, 0]]),
        sections=48,
    )
    leg, thick = 0.06, 0.02
    outline = np.array([[0, 0], [leg, 0], [leg, thick], [thick, thick], [thick, leg], [0, leg]])
    # a fan from the inner corner (index 3), which sees the whole L
    fan = np.array([[3, 4, 5], [3, 5, 0], [3, 0, 1], [3, 1, 2]])
    bracket = trimesh.creation.extrude_triangulation(outline, fan, 0.09)
    ring = trimesh.creation.annulus(r_min=0.028, r_max=0.045, height=0.05, sections=48)
    out = {k: m for k, m in (("cup", cup), ("bracket", bracket), ("ring", ring)) if k in want}
    try:
        import pybullet_data
    except ImportError:
        return out
    root = Path(pybullet_data.getDataPath())
    for name, rel, length in (("duck", "duck.obj", 0.09), ("bunny", "bunny.obj", 0.10)):
        if name in want and (root / rel).is_file():
            out[name] = _upright(trimesh.load(str(root / rel), force="mesh"), length)
    return out


def concave_objects(
    names: Sequence[str] | None = None, cache_dir: str | Path | None = None
) -> dict[str, Any]:
    """name -> MeshObject of each of :data:`CONCAVE_OBJECTS` (or of those named) that can be
    built here, its physics
    a compound of its convex parts (:func:`gpis_grasp.objects.convex_decomposition`: the parts
    that ship with the package, else computed once by coacd into cache_dir)."""
    from gpis_grasp.objects import MeshObject, convex_decomposition

    out = {}
    for name, mesh in concave_meshes(names).items():
        obj = MeshObject.from_trimesh(mesh, name, mass=CONCAVE_OBJECTS[name][1])
        parts = convex_decomposition(obj.vertices, obj.faces, cache_dir=cache_dir)
        out[name] = MeshObject(name, obj.vertices, obj.faces, obj.mass, obj.friction, parts)
    return out
