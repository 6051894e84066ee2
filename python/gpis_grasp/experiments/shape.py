"""Accuracy of the shape estimate against the number of observations (paper section IV-A, Fig. 6).

Each task is one random object from the GP shape prior (2D by default, 3D as an option) with
random surface points and their true normals, the synthetic tactile data of the paper. For each
variant (kernel, with or without normals) a GPIS is conditioned incrementally on the first
1, 2, ..., K points and compared with the true object on a grid: the paper's similarity
(V(E and T) - V(E and not T)) / V(T) and the volume IoU. All variants of an object see the same
object and the same points, so the curves compare like with like.

Object sizes vary as in the paper: each object has its own length scale, drawn log-uniformly from
``length_scale_range``; the estimating GP uses the object's length scale (the thin plate uses the
domain's diameter as its radius, its only scale).

Where the observations come from (``strategies``): "uniform" is the paper's setup above, the points
fixed in advance. Any strategy of :mod:`gpis_grasp.explore` ("active", "random", ...) instead
chooses each next observation among candidates on the *current estimate's* surface
(:func:`~gpis_grasp.explore.curve_candidates` in 2D, :func:`~gpis_grasp.explore.surface_candidates`
in 3D), and the observation made is a simulated touch aimed there (:func:`simulated_touch`). The
first observation of every strategy is the uniform one (the prior has no surface to choose on), as
is any later one while the estimate has no surface in the box (the points-only variant after one
touch); the ``source`` column of each row says where its latest observation came from.
"""

from __future__ import annotations

import argparse
import csv
import json
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy import ndimage

import gpis_grasp as gg
from gpis_grasp.experiments.runner import Task, add_cluster_arguments, rng_for, run_tasks
from gpis_grasp.explore import (
    STRATEGIES,
    Candidates,
    Strategy,
    curve_candidates,
    make_strategy,
    surface_candidates,
)
from gpis_grasp.levelset import project_to_surface

__all__ = [
    "SAMPLINGS",
    "SOURCES",
    "ShapeConfig",
    "VARIANTS",
    "accuracy_curve",
    "chosen_curve",
    "make_kernel",
    "metrics_from_masks",
    "plot_accuracy",
    "random_object",
    "run_shape_experiment",
    "shape_task",
    "simulated_touch",
    "summary_table",
    "surface_points",
]

#: variant -> (kernel name, observe normals)
VARIANTS: dict[str, tuple[str, bool]] = {
    "se-normals": ("se", True),
    "se-values": ("se", False),
    "thinplate-normals": ("thinplate", True),
    "matern52-normals": ("matern52", True),
    "se-scaled-normals": ("se", True),
}
#: variants whose normals assert |grad f| = 1 / length_scale (the prior's own gradient scale)
#: instead of the paper's 1; see docs/shape_experiment.md
SCALED_NORMALS = {"se-scaled-normals"}
STRATEGY_LABELS = {
    "uniform": "uniform points",
    "active": "active (max. variance)",
    "expected-reduction": "expected variance reduction",
    "random": "random on the estimate",
}
LABELS = {
    "se-normals": "squared exp., points + normals",
    "se-values": "squared exp., points only",
    "thinplate-normals": "thin plate, points + normals",
    "matern52-normals": "Matern 5/2, points + normals",
    "se-scaled-normals": "squared exp., points + normals x 1/l",
}
#: where the observations come from: fixed uniform points, or a strategy of gpis_grasp.explore
SAMPLINGS: tuple[str, ...] = ("uniform", *STRATEGIES)
#: where a row's latest observation came from: the uniform point of its count, a touch along the
#: chosen candidate's normal, the true surface point closest to the candidate, or either of these
#: landing on an earlier observation
SOURCES = ("uniform", "ray", "closest", "repeat")
#: estimate-surface candidates per axis (2D marching squares, 3D marching cubes over the box)
CANDIDATE_RESOLUTION = {2: 100, 3: 32}
#: steps along a touch's line per unit length when looking for the true surface
RAY_STEPS_PER_UNIT = 250
VALUE_NOISE = 1e-5  #: variance of f at an observed surface point (noise-free synthetic data)
GRADIENT_NOISE = 1e-3  #: per-axis variance of the observed unit normal
CSV_FIELDS = [
    "object",
    "variant",
    "strategy",
    "kernel",
    "normals",
    "dim",
    "length_scale",
    "volume_fraction",
    "components",
    "count",
    "similarity",
    "iou",
    "source",
]


@dataclass(frozen=True)
class ShapeConfig:
    """One run of the experiment; its fields (JSON) are the stored run's identity."""

    n_objects: int = 60
    max_obs: int = 20
    dim: int = 2
    resolution: int = 80
    variants: tuple[str, ...] = tuple(VARIANTS)
    length_scale_range: tuple[float, float] = (0.2, 0.5)
    seed: int = 20110509
    strategies: tuple[str, ...] = ("uniform",)

    def bounds(self) -> np.ndarray:
        return np.array([[-1.0] * self.dim, [1.0] * self.dim])

    def meta(self) -> dict:
        d = asdict(self)
        d["variants"] = list(self.variants)
        d["length_scale_range"] = list(self.length_scale_range)
        # the uniform-only run's identity leaves the field out, so that its stored results (and
        # their resume) are those of the experiment with fixed uniform points alone
        if self.strategies == ("uniform",):
            d.pop("strategies")
        else:
            d["strategies"] = list(self.strategies)
        d["experiment"] = "shape-accuracy"
        return d


def check_strategies(strategies: Sequence[str]) -> tuple[str, ...]:
    """The strategy names as a tuple; ValueError naming any unknown one (or an empty list)."""
    names = tuple(strategies)
    bad = [n for n in names if n not in SAMPLINGS]
    if bad:
        raise ValueError(
            f"unknown strategy {', '.join(repr(b) for b in bad)}: "
            f"choose from {', '.join(SAMPLINGS)}"
        )
    if not names or len(set(names)) != len(names):
        raise ValueError(f"strategies must be one or more distinct names, got {list(names)}")
    return names


def make_kernel(name: str, length_scale: float, bounds: np.ndarray) -> gg.Kernel:
    """The estimating kernel: SE or Matern 5/2 with the object's scale, or a thin plate whose
    radius is the domain's diameter (so that it is a valid covariance on the whole box)."""
    if name == "se":
        return gg.SquaredExponential(length_scale)
    if name == "matern52":
        return gg.Matern52(length_scale)
    if name == "thinplate":
        return gg.ThinPlate(float(np.linalg.norm(bounds[1] - bounds[0])) * 1.01)
    raise ValueError(f"unknown kernel {name!r}: expected se, matern52 or thinplate")


def random_object(
    rng: np.random.Generator,
    length_scale: float,
    bounds: np.ndarray,
    resolution: int,
    volume_range: tuple[float, float] = (0.03, 0.45),
    max_tries: int = 200,
) -> tuple[gg.GPIS, np.ndarray]:
    """A random object from the GP prior (SE, prior mean 1) that lies inside the box and fills a
    fraction within volume_range of it; returns (true potential, inside mask on the grid).

    The prior is sampled at points in the inner 60% of the box, enough of them to cover it at
    this length scale, so the potential returns to its positive bias towards the box's border
    and the object is closed inside the box.
    """
    d = bounds.shape[1]
    centre, half = bounds.mean(axis=0), 0.5 * (bounds[1] - bounds[0])
    inner = np.stack([centre - 0.6 * half, centre + 0.6 * half])
    cover = float(np.prod(inner[1] - inner[0])) / length_scale**d
    n_points = int(np.clip(round(0.6 * cover), 8, 60 if d == 2 else 150))
    kernel = gg.SquaredExponential(length_scale)
    _, grid = gg.grid_points(bounds, resolution)
    border = _border_mask(resolution, d)
    for _ in range(max_tries):
        true = gg.sample_prior_shape(kernel, inner, n_points, rng)
        f = true.predict(grid, gradient=False, variance=False).mean
        inside = f < 0.0
        frac = float(np.mean(inside))
        if volume_range[0] <= frac <= volume_range[1] and not np.any(inside[border]):
            return true, inside
    raise RuntimeError(f"no object with volume fraction in {volume_range} in {max_tries} tries")


def _border_mask(resolution: int, d: int) -> np.ndarray:
    idx = np.indices((resolution,) * d).reshape(d, -1)
    return np.any((idx == 0) | (idx == resolution - 1), axis=0)


def surface_points(
    true: gg.GPIS,
    n: int,
    rng: np.random.Generator,
    bounds: np.ndarray,
    resolution: int = 200,
) -> tuple[np.ndarray, np.ndarray]:
    """n points uniformly distributed over the true surface (by length in 2D, area in 3D), on it
    to Newton precision, with the true outward unit normals grad f / |grad f|."""
    d = bounds.shape[1]
    if d == 2:
        lines = gg.zero_level_set(true, bounds, resolution)
        a = np.concatenate([line[:-1] for line in lines])
        b = np.concatenate([line[1:] for line in lines])
        w = np.linalg.norm(b - a, axis=1)
        seg = rng.choice(len(a), size=n, p=w / w.sum())
        t = rng.uniform(size=(n, 1))
        pts = a[seg] + t * (b[seg] - a[seg])
    elif d == 3:
        verts, faces, _ = gg.zero_level_set(true, bounds, resolution)
        tri = verts[faces]
        area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
        face = rng.choice(len(faces), size=n, p=area / area.sum())
        u, v = rng.uniform(size=(2, n))
        flip = u + v > 1.0
        u[flip], v[flip] = 1.0 - u[flip], 1.0 - v[flip]
        t = tri[face]
        pts = t[:, 0] + u[:, None] * (t[:, 1] - t[:, 0]) + v[:, None] * (t[:, 2] - t[:, 0])
    else:
        raise ValueError(f"surface_points needs dimension 2 or 3, got {d}")
    pts = project_to_surface(true, pts)
    g = np.asarray(true.predict(pts, gradient=True, variance=False).gradient)
    return pts, g / np.linalg.norm(g, axis=1, keepdims=True)


def true_surface_vertices(true: Any, bounds: np.ndarray, resolution: int) -> np.ndarray:
    """Vertices (V, d) of the true surface (marching squares / cubes at `resolution`), the
    starting points for the closest-point search of :func:`simulated_touch`."""
    if bounds.shape[1] == 2:
        return np.concatenate(gg.zero_level_set(true, bounds, resolution))
    return np.asarray(gg.zero_level_set(true, bounds, resolution)[0])


def simulated_touch(
    true: Any,
    point: np.ndarray,
    normal: np.ndarray,
    bounds: np.ndarray,
    true_vertices: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, str]:
    """The touch aimed at `point` of the estimated surface along its estimated outward `normal`:
    (point on the true surface, its true outward unit normal, "ray" or "closest").

    The touch is a guarded move along the line point + t normal: a finger aimed at the estimate's
    surface, approaching it along -normal and stopping at the contact. The contact ("ray") is the
    crossing of the true surface on that line (inside the box) nearest to the aimed point among
    those where the true surface faces the finger (f rises along +normal there, so the true normal
    agrees in side with the estimated one): t > 0 where the estimate is too small there (the finger
    meets the object before the aimed point), t < 0 where it is too large (it passes the aimed
    point first). Nearest, and not the first crossing from the box's border, because the touch is
    aimed at this part of the surface, not at whatever lies in front of it further out; facing,
    because a finger cannot touch a surface from inside the object: the nearest crossing of any
    kind is, where the estimate is too small around a thin part, the already touched far side of
    that part, which teaches nothing (a variance strategy then chooses the same point forever).
    Where the line meets no facing true surface (the estimate has a spurious part there) the
    contact is the true surface point closest to the aimed point ("closest"), so every touch
    observes the object. Either way the point is refined onto f = 0 by Newton steps, so it lies on
    the true surface to rounding, and its normal is the true grad f / |grad f|.
    """
    c = np.asarray(point, dtype=np.float64)
    n = np.asarray(normal, dtype=np.float64)
    n = n / np.linalg.norm(n)
    diameter = float(np.linalg.norm(bounds[1] - bounds[0]))
    steps = int(np.ceil(RAY_STEPS_PER_UNIT * diameter))
    t = np.linspace(-diameter, diameter, 2 * steps + 1)
    x = c + t[:, None] * n
    inside_box = np.all((x >= bounds[0]) & (x <= bounds[1]), axis=1)
    t, x = t[inside_box], x[inside_box]
    how = "closest"
    target = None
    if len(t) >= 2:
        f = np.asarray(true.predict(x, gradient=False, variance=False).mean)
        s = np.signbit(f)
        k = np.flatnonzero(s[:-1] & ~s[1:])  # inside at t, outside at the next t: facing
        if len(k):
            j = int(k[np.argmin(np.minimum(np.abs(t[k]), np.abs(t[k + 1])))])
            lo, hi, flo = t[j], t[j + 1], f[j]
            for _ in range(60):  # bisection on the bracketing step, to rounding
                mid = 0.5 * (lo + hi)
                fm = float(
                    true.predict((c + mid * n)[None], gradient=False, variance=False).mean[0]
                )
                if np.signbit(fm) == np.signbit(flo):
                    lo, flo = mid, fm
                else:
                    hi = mid
                if hi - lo <= 1e-15 * diameter:
                    break
            target = c + 0.5 * (lo + hi) * n
            how = "ray"
    if target is None:
        target = true_vertices[np.argmin(np.sum((true_vertices - c) ** 2, axis=1))]
    p = project_to_surface(true, target[None])
    g = np.asarray(true.predict(p, gradient=True, variance=False).gradient)[0]
    return p[0], g / np.linalg.norm(g), how


def estimate_candidates(gp: Any, bounds: np.ndarray) -> Candidates:
    """Candidate touches on the estimate's surface in the box (2D curve or 3D surface)."""
    if bounds.shape[1] == 2:
        return curve_candidates(gp, bounds, CANDIDATE_RESOLUTION[2])
    return surface_candidates(gp, bounds, CANDIDATE_RESOLUTION[3])


def chosen_curve(
    kernel: gg.Kernel,
    true: Any,
    strategy: Strategy,
    rng: np.random.Generator,
    uniform_points: np.ndarray,
    uniform_normals: np.ndarray,
    use_normals: bool,
    grid: np.ndarray,
    true_inside: np.ndarray,
    bounds: np.ndarray,
    true_vertices: np.ndarray,
    exclusion_radius: float,
    normal_scale: float = 1.0,
) -> list[tuple[int, float, float, str]]:
    """(count, similarity, IoU, source) after 1..len(uniform_points) observations, each next one
    the simulated touch at the candidate `strategy` chooses on the current estimate's surface.
    The first one, and any taken while the estimate has no surface in the box, is the uniform
    point of that count (source "uniform").

    A touch that lands on an earlier observation (closer than 2% of `exclusion_radius`; source
    "repeat") teaches the estimate nothing, so it would be chosen again and again: where the
    estimate lies inside the object, the line from its surface's inner side meets the true surface
    only at the far side, already touched. Such an aim is remembered, and later choices are made
    among the candidates farther than `exclusion_radius` from every remembered aim (all of them if
    none is), the way a robot would not repeat a touch that found nothing new. The repeated touch
    still counts as an observation.
    """
    gp = gg.GPIS(kernel, normal_scale=normal_scale)
    observed: list[np.ndarray] = []
    futile: list[np.ndarray] = []  # aims whose touch repeated an earlier observation
    out = []
    for c in range(1, len(uniform_points) + 1):
        source = "uniform"
        p, nrm = uniform_points[c - 1], uniform_normals[c - 1]
        if c > 1:
            try:
                cand = estimate_candidates(gp, bounds)
            except ValueError:  # no surface to choose on yet
                cand = None
            if cand is not None:
                if futile:
                    gap = np.linalg.norm(cand.points[:, None] - np.array(futile)[None], axis=2)
                    keep = gap.min(axis=1) > exclusion_radius
                    if keep.any():
                        cand = Candidates(cand.points[keep], cand.normals[keep], cand.areas[keep])
                i = strategy.select(gp, cand, rng)
                p, nrm, source = simulated_touch(
                    true, cand.points[i], cand.normals[i], bounds, true_vertices
                )
                near = np.min(np.linalg.norm(np.array(observed) - p, axis=1))
                if near < 0.02 * exclusion_radius:
                    futile.append(cand.points[i])
                    source = "repeat"
        observed.append(p)
        gp.add(
            p[None],
            normals=nrm[None] if use_normals else None,
            value_noise=VALUE_NOISE,
            gradient_noise=GRADIENT_NOISE,
        )
        est = gp.predict(grid, gradient=False, variance=False).mean < 0.0
        s, iou = metrics_from_masks(true_inside, est)
        out.append((c, float(s), float(iou), source))
    return out


def metrics_from_masks(true_inside: np.ndarray, est_inside: np.ndarray) -> tuple[float, float]:
    """(paper similarity, volume IoU) from boolean inside masks on the same grid."""
    t, e = np.asarray(true_inside, bool), np.asarray(est_inside, bool)
    vt = np.count_nonzero(t)
    if vt == 0:
        raise ValueError("the true shape has no volume on the grid")
    shared = np.count_nonzero(t & e)
    union = np.count_nonzero(t | e)
    return (shared - np.count_nonzero(e & ~t)) / vt, shared / union


def accuracy_curve(
    kernel: gg.Kernel,
    points: np.ndarray,
    normals: np.ndarray | None,
    grid: np.ndarray,
    true_inside: np.ndarray,
    counts: Sequence[int],
    normal_scale: float = 1.0,
) -> list[tuple[int, float, float]]:
    """(count, similarity, IoU) of the GPIS estimate from the first `count` points, conditioning
    one incremental update per new point and one batched grid prediction per count."""
    gp = gg.GPIS(kernel, normal_scale=normal_scale)
    out = []
    have = 0
    for c in sorted(counts):
        sl = slice(have, c)
        gp.add(
            points[sl],
            normals=None if normals is None else normals[sl],
            value_noise=VALUE_NOISE,
            gradient_noise=GRADIENT_NOISE,
        )
        have = c
        est = gp.predict(grid, gradient=False, variance=False).mean < 0.0
        s, iou = metrics_from_masks(true_inside, est)
        out.append((c, float(s), float(iou)))
    return out


def shape_task(key: str, params: dict, base_seed: int) -> list[dict]:
    """One object: every variant's accuracy after 1..max_obs observations, for every strategy
    (runner task)."""
    cfg = ShapeConfig(
        **{
            **params,
            "variants": tuple(params["variants"]),
            "length_scale_range": tuple(params["length_scale_range"]),
            "strategies": tuple(params.get("strategies", ("uniform",))),
        }
    )
    check_strategies(cfg.strategies)
    obj = int(key.removeprefix("object-"))
    bounds = cfg.bounds()
    rng = rng_for(base_seed, "object", cfg.dim, obj)
    lo, hi = cfg.length_scale_range
    length_scale = float(np.exp(rng.uniform(np.log(lo), np.log(hi))))
    true, inside = random_object(rng, length_scale, bounds, cfg.resolution)
    touch_rng = rng_for(base_seed, "touches", cfg.dim, obj)
    surface_resolution = 200 if cfg.dim == 2 else 48
    pts, nrm = surface_points(true, cfg.max_obs, touch_rng, bounds, surface_resolution)
    _, grid = gg.grid_points(bounds, cfg.resolution)
    counts = list(range(1, cfg.max_obs + 1))
    # connected parts of the object on the metric grid (face neighbours): touches chosen on the
    # estimate's surface can only find a part the estimate already reaches
    components = int(ndimage.label(inside.reshape((cfg.resolution,) * cfg.dim))[1])
    true_vertices = None
    rows = []
    for variant in cfg.variants:
        kname, use_normals = VARIANTS[variant]
        kernel = make_kernel(kname, length_scale, bounds)
        scale = 1.0 / length_scale if variant in SCALED_NORMALS else 1.0
        for strategy in cfg.strategies:
            if strategy == "uniform":
                curve = [
                    (c, s, iou, "uniform")
                    for c, s, iou in accuracy_curve(
                        kernel,
                        pts,
                        nrm if use_normals else None,
                        grid,
                        inside,
                        counts,
                        normal_scale=scale,
                    )
                ]
            else:
                if true_vertices is None:
                    true_vertices = true_surface_vertices(true, bounds, surface_resolution)
                curve = chosen_curve(
                    kernel,
                    true,
                    make_strategy(strategy),
                    rng_for(base_seed, "strategy", strategy, cfg.dim, obj, variant),
                    pts,
                    nrm,
                    use_normals,
                    grid,
                    inside,
                    bounds,
                    true_vertices,
                    exclusion_radius=0.5 * length_scale,
                    normal_scale=scale,
                )
            for c, s, iou, source in curve:
                rows.append(
                    dict(
                        object=obj,
                        variant=variant,
                        strategy=strategy,
                        kernel=kname,
                        normals=int(use_normals),
                        dim=cfg.dim,
                        length_scale=length_scale,
                        volume_fraction=float(np.mean(inside)),
                        components=components,
                        count=c,
                        similarity=s,
                        iou=iou,
                        source=source,
                    )
                )
    return rows


def run_shape_experiment(
    cfg: ShapeConfig,
    out: Path,
    workers: int = 2,
    scheduler: str | None = None,
    resume: bool = False,
    progress: bool = True,
    processes: bool = True,
    client: Any = None,
) -> list[dict]:
    """Run (or resume) the experiment, store per-task results in out/results.jsonl, write
    out/accuracy.csv (every row, in object order) and return the rows."""
    check_strategies(cfg.strategies)
    out.mkdir(parents=True, exist_ok=True)
    params = cfg.meta()
    params.pop("experiment")
    params.pop("seed")
    tasks = [Task(f"object-{i:04d}", params) for i in range(cfg.n_objects)]
    records = run_tasks(
        shape_task,
        tasks,
        out / "results.jsonl",
        cfg.seed,
        meta=cfg.meta(),
        workers=workers,
        scheduler=scheduler,
        resume=resume,
        progress=progress,
        processes=processes,
        desc="objects",
        client=client,
    )
    rows = [_with_sampling(row) for rec in records for row in rec["rows"]]
    write_csv(rows, out / "accuracy.csv")
    return rows


def _with_sampling(row: dict) -> dict:
    """A row of a stored uniform-only run written without a strategy, source and component
    count: the first two filled in, the count left empty."""
    if "strategy" not in row:
        row = {"strategy": "uniform", "source": "uniform", "components": "", **row}
    return row


def write_csv(rows: Sequence[dict], path: Path) -> None:
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=CSV_FIELDS)
        w.writeheader()
        for r in rows:
            w.writerow(
                {k: (f"{r[k]:.6g}" if isinstance(r[k], float) else r[k]) for k in CSV_FIELDS}
            )


def read_csv(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    ints = {"object", "normals", "dim", "components", "count"}
    floats = {"length_scale", "volume_fraction", "similarity", "iou"}
    for r in rows:
        r.setdefault("strategy", "uniform")
        r.setdefault("source", "uniform")
        for k in ints:
            r[k] = int(r[k]) if r.get(k, "") != "" else None
        for k in floats:
            r[k] = float(r[k])
    return rows


def series_name(row: dict) -> str:
    """A curve's name: the variant for uniform observations, "variant+strategy" otherwise."""
    strategy = row.get("strategy", "uniform")
    return row["variant"] if strategy == "uniform" else f"{row['variant']}+{strategy}"


def series_label(name: str, several_strategies: bool) -> str:
    """The legend text of a curve; names the strategy when there are several or it is not
    uniform."""
    variant, _, strategy = name.partition("+")
    label = LABELS.get(variant, variant)
    if strategy:
        return f"{label}, {STRATEGY_LABELS.get(strategy, strategy)}"
    return f"{label}, {STRATEGY_LABELS['uniform']}" if several_strategies else label


def _several_strategies(rows: Sequence[dict]) -> bool:
    return len({r.get("strategy", "uniform") for r in rows}) > 1


def quantile_curves(rows: Sequence[dict], metric: str) -> dict[str, dict[str, np.ndarray]]:
    """series (:func:`series_name`) -> {"count", "median", "q05", "q95", "n"} over objects."""
    out: dict[str, dict[str, np.ndarray]] = {}
    for variant in dict.fromkeys(series_name(r) for r in rows):
        sel = [r for r in rows if series_name(r) == variant]
        counts = np.array(sorted({r["count"] for r in sel}))
        by = {c: [] for c in counts}
        for r in sel:
            by[r["count"]].append(r[metric])
        vals = [np.asarray(by[c]) for c in counts]
        out[variant] = {
            "count": counts,
            "median": np.array([np.median(v) for v in vals]),
            "q05": np.array([np.quantile(v, 0.05) for v in vals]),
            "q95": np.array([np.quantile(v, 0.95) for v in vals]),
            "n": np.array([len(v) for v in vals]),
        }
    return out


def summary_table(
    rows: Sequence[dict], counts: Sequence[int] = (1, 5, 10, 20), metric: str = "similarity"
) -> str:
    """A markdown table: median [5%, 95%] of the metric per variant (and strategy) at the given
    counts."""
    curves = quantile_curves(rows, metric)
    several = _several_strategies(rows)
    head = "| variant | " + " | ".join(f"{c} obs." for c in counts) + " |"
    lines = [head, "|---|" + "---|" * len(counts)]
    for variant, q in curves.items():
        cells = []
        for c in counts:
            i = np.nonzero(q["count"] == c)[0]
            cells.append(
                "-"
                if len(i) == 0
                else f"{q['median'][i[0]]:.3f} [{q['q05'][i[0]]:.3f}, {q['q95'][i[0]]:.3f}]"
            )
        lines.append(f"| {series_label(variant, several)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def paired_table(
    rows: Sequence[dict],
    counts: Sequence[int],
    metric: str = "similarity",
    baselines: Sequence[str] = ("random", "uniform"),
) -> str:
    """A markdown table comparing each strategy with each baseline on the same objects: the median
    over objects of (strategy - baseline) and the fraction of objects where the strategy is
    better / worse, per variant and count. Empty when there is nothing to compare."""
    value = {
        (r["variant"], r.get("strategy", "uniform"), r["object"], r["count"]): r[metric]
        for r in rows
    }
    variants = list(dict.fromkeys(r["variant"] for r in rows))
    strategies = list(dict.fromkeys(r.get("strategy", "uniform") for r in rows))
    head = "| variant | comparison | " + " | ".join(f"{c} obs." for c in counts) + " |"
    lines = [head, "|---|---|" + "---|" * len(counts)]
    for variant in variants:
        for base in baselines:
            for strategy in strategies:
                if strategy == base or base not in strategies:
                    continue
                if strategy in baselines and baselines.index(strategy) > baselines.index(base):
                    continue  # "random - uniform", not also "uniform - random"
                cells = []
                for c in counts:
                    d = np.array(
                        [
                            value[(variant, strategy, o, c)] - value[(variant, base, o, c)]
                            for (v, s, o, k) in value
                            if v == variant
                            and s == strategy
                            and k == c
                            and (variant, base, o, c) in value
                        ]
                    )
                    cells.append(
                        "-"
                        if len(d) == 0
                        else f"{np.median(d):+.3f} ({np.mean(d > 0):.0%} / {np.mean(d < 0):.0%})"
                    )
                lines.append(
                    f"| {LABELS.get(variant, variant)} | {strategy} - {base} | "
                    + " | ".join(cells)
                    + " |"
                )
    return "\n".join(lines) if len(lines) > 2 else ""


def plot_accuracy(rows: Sequence[dict], path_stem: Path, title: str = "") -> list[Path]:
    """Fig. 6: median and 5%/95% quantiles of similarity and IoU against the number of
    observations, one line per variant and strategy (coloured by strategy when there is one
    variant, by variant otherwise; a line style per strategy); writes <stem>.png and
    <stem>.svg."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colors = {
        "se-normals": "tab:blue",
        "se-values": "tab:red",
        "thinplate-normals": "tab:green",
        "matern52-normals": "tab:purple",
        "se-scaled-normals": "tab:orange",
    }
    strategy_colors = {
        "uniform": "0.2",
        "active": "tab:blue",
        "random": "tab:orange",
        "expected-reduction": "tab:green",
    }
    styles = {"uniform": "-", "active": "--", "random": "-.", "expected-reduction": (0, (5, 1))}
    several = _several_strategies(rows)
    by_strategy = several and len({r["variant"] for r in rows}) == 1
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharex=True)
    for ax, metric, name in zip(axes, ("similarity", "iou"), ("paper similarity", "volume IoU")):
        for series, q in quantile_curves(rows, metric).items():
            variant, _, strategy = series.partition("+")
            strategy = strategy or "uniform"
            c = strategy_colors.get(strategy) if by_strategy else colors.get(variant, None)
            ls = styles.get(strategy, "--") if several else "-"
            ax.plot(
                q["count"], q["median"], ls=ls, color=c, lw=1.8, label=series_label(series, several)
            )
            ax.fill_between(q["count"], q["q05"], q["q95"], color=c, alpha=0.12, lw=0)
            ax.plot(q["count"], q["q05"], ":", color=c, lw=0.9)
            ax.plot(q["count"], q["q95"], ":", color=c, lw=0.9)
        ax.set_xlabel("number of observations")
        ax.set_ylabel(name)
        ax.set_ylim(-1.05 if metric == "similarity" else -0.02, 1.02)
        ax.axhline(1.0, color="0.6", lw=0.6)
        ax.grid(alpha=0.3)
    n_obj = len({r["object"] for r in rows})
    axes[0].legend(loc="lower right", fontsize=8)
    fig.suptitle(title or f"shape accuracy, {n_obj} random objects: median and 5%/95% quantiles")
    fig.tight_layout()
    paths = [path_stem.with_suffix(".png"), path_stem.with_suffix(".svg")]
    fig.savefig(paths[0], dpi=120)
    fig.savefig(paths[1])
    plt.close(fig)
    return paths


# ---------------------------------------------------------------- command line


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--out",
        type=Path,
        default=Path("out/shape-experiment"),
        help="output directory (results.jsonl, accuracy.csv, summary.md, PNG, SVG)",
    )
    p.add_argument(
        "--objects",
        type=int,
        default=None,
        help="number of random objects (default 60; 300 with --full)",
    )
    p.add_argument(
        "--max-obs",
        type=int,
        default=None,
        help="largest number of observations K (default 20; 30 with --full)",
    )
    p.add_argument("--dim", type=int, choices=(2, 3), default=2, help="2D (paper) or 3D objects")
    p.add_argument(
        "--resolution",
        type=int,
        default=None,
        help="metric grid points per axis (default 2D: 80, 100 with --full; 3D: 32)",
    )
    p.add_argument(
        "--variants",
        default=",".join(VARIANTS),
        help=f"comma-separated subset of {', '.join(VARIANTS)} (default: all)",
    )
    p.add_argument(
        "--strategy",
        default="uniform",
        help="comma-separated ways to choose the observations, one curve each: uniform (points "
        "fixed in advance, the paper's) or a strategy of gpis_grasp.explore choosing each next "
        f"touch on the current estimate's surface; from {', '.join(SAMPLINGS)} (default: uniform)",
    )
    p.add_argument(
        "--full",
        action="store_true",
        help="the paper-sized run: 300 objects, K = 30, 100 x 100 grid",
    )
    p.add_argument("--seed", type=int, default=ShapeConfig.seed, help="base seed")
    add_cluster_arguments(p, "keep the finished tasks in OUT/results.jsonl and run only the rest")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def config_from_args(args: argparse.Namespace) -> ShapeConfig:
    variants = tuple(v for v in args.variants.split(",") if v)
    bad = [v for v in variants if v not in VARIANTS]
    if bad:
        raise SystemExit(f"unknown variants {bad}: choose from {list(VARIANTS)}")
    try:
        strategies = check_strategies(s for s in args.strategy.split(",") if s)
    except ValueError as e:
        raise SystemExit(f"--strategy: {e}") from None
    default_res = (100 if args.full else 80) if args.dim == 2 else 32
    return ShapeConfig(
        n_objects=args.objects if args.objects is not None else (300 if args.full else 60),
        max_obs=args.max_obs if args.max_obs is not None else (30 if args.full else 20),
        dim=args.dim,
        resolution=args.resolution or default_res,
        variants=variants,
        seed=args.seed,
        strategies=strategies,
    )


def run(args: argparse.Namespace) -> int:
    cfg = config_from_args(args)
    t0 = time.perf_counter()
    rows = run_shape_experiment(
        cfg,
        args.out,
        workers=args.workers,
        scheduler=args.scheduler,
        resume=args.resume,
        progress=not args.no_progress,
    )
    seconds = time.perf_counter() - t0
    paths = plot_accuracy(rows, args.out / "accuracy")
    # the strategies' comparison is reported at powers of two (docs/shape_experiment.md)
    table_counts = (1, 5, 10, 20, 30) if cfg.strategies == ("uniform",) else (1, 4, 8, 16, 20, 30)
    counts = [c for c in table_counts if c <= cfg.max_obs]
    text = (
        f"# Shape accuracy ({cfg.n_objects} objects, {cfg.dim}D, grid {cfg.resolution}, "
        f"seed {cfg.seed})\n\nPaper similarity, median [5%, 95%]:\n\n"
        + summary_table(rows, counts, "similarity")
        + "\n\nVolume IoU, median [5%, 95%]:\n\n"
        + summary_table(rows, counts, "iou")
        + "\n"
    )
    paired = paired_table(rows, counts, "similarity")
    if paired:
        text += (
            "\nPaper similarity, paired by object: median of the difference (objects better / "
            "worse):\n\n" + paired + "\n"
        )
    sources = {s: sum(r["source"] == s for r in rows) for s in SOURCES}
    if cfg.strategies != ("uniform",):
        text += (
            f"\nLatest observation of the {len(rows)} rows: "
            + ", ".join(f"{v} {k}" for k, v in sources.items())
            + "\n"
        )
    (args.out / "summary.md").write_text(text)
    (args.out / "run.json").write_text(
        json.dumps(
            {
                "config": cfg.meta(),
                "seconds": seconds,
                "workers": args.workers,
                "scheduler": args.scheduler,
            },
            indent=2,
        )
    )
    print(text)
    print(
        f"{len(rows)} rows in {seconds:.1f} s; wrote {args.out / 'accuracy.csv'}, "
        + ", ".join(str(p) for p in paths)
        + f", {args.out / 'summary.md'}"
    )
    return 0
