"""Offline harness for the grasp's perception: the shape metric of the stereo-only estimate and
after k touches on the true surface, for ball, can and box at several placements, with the
simulator's sensors (the stereo camera of the grasp scene, the robot at its start posture).

Touches are sampled the way fingers touch: on the object's sides and top (not the bottom face,
which stands on the table), on the visible and the hidden side alike, uniformly by area, with the
touch sensor's noise (0.5 mm, normals 0.05 per axis). They are added in the order drawn, one
:func:`gpis_grasp.perception.fuse_touches` call per touch, as in the loop.

``python -m gpis_grasp.experiments.fusion_in_the_loop [--variants a,b] [--out out/fusion_loop]``
prints a table per variant (median similarity and IoU over placements, stereo only and after k
touches) and writes the rows as CSV.
"""

from __future__ import annotations

import argparse
import csv
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gpis_grasp.objects import ObjectLike, resolve_object
from gpis_grasp.perception import CONSTANT_PRIOR, TRUSTED_PERCEPTION, Observation
from gpis_grasp.scene import TABLE_TOP_Z, Placement

__all__ = [
    "VARIANTS",
    "PLACEMENTS",
    "build_parser",
    "evaluate",
    "finger_touches",
    "main",
    "summarise",
]

#: Placements: the grid's corners and centre, two with yaw.
PLACEMENTS: tuple[Placement, ...] = (
    Placement(0.50, 0.00, 0.0),
    Placement(0.42, -0.12, 0.4),
    Placement(0.58, 0.12, 0.0),
    Placement(0.42, 0.12, 0.0),
    Placement(0.58, -0.12, 0.8),
)

#: Named perception settings (GraspConfig.with_parts overrides) compared by the harness.
VARIANTS: dict[str, dict[str, dict[str, Any]]] = {
    "default": {},  # the GPIS about the view superquadric, value-only touches
    "constant": CONSTANT_PRIOR,  # value-only stereo about the bias, touch normals
    "free": {"perception": dict(CONSTANT_PRIOR["perception"], free_space=True)},
    "free+table": {
        "perception": dict(CONSTANT_PRIOR["perception"], free_space=True, table_free_space=True)
    },
    "trusted": TRUSTED_PERCEPTION,
}


def finger_touches(
    obj: ObjectLike,
    placement: Placement,
    count: int,
    rng: np.random.Generator,
    sigma_point: float = 5e-4,
    sigma_normal: float = 0.05,
) -> Any:
    """count noisy touches (an Observation with normals) on the object's sides and top."""
    spec = resolve_object(obj)
    pts, nrm = np.zeros((0, 3)), np.zeros((0, 3))
    while len(pts) < count:
        p, n = spec.sample_surface(placement, 4 * count, rng)
        keep = (n[:, 2] > -0.5) & (p[:, 2] > TABLE_TOP_Z + 0.01)
        pts, nrm = np.vstack([pts, p[keep]]), np.vstack([nrm, n[keep]])
    pts, nrm = pts[:count], nrm[:count]
    pts = pts + rng.normal(scale=sigma_point, size=pts.shape)
    nrm = nrm + rng.normal(scale=sigma_normal, size=nrm.shape)
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    cov = np.broadcast_to(np.eye(3) * sigma_point**2, (count, 3, 3)).copy()
    return Observation("touch", pts, cov, nrm, sigma_normal**2)


def evaluate(
    overrides: dict[str, dict[str, Any]],
    objects: Sequence[str] = ("ball", "can", "box"),
    placements: Sequence[Placement] = PLACEMENTS,
    ks: Sequence[int] = (0, 3, 6, 12),
    seed: int = 2011,
    resolution: int = 24,
    mode: str = "gpis",
    check_potential: bool = False,
) -> list[dict]:
    """One row per (object, placement, k): similarity and IoU of the estimate after k touches
    (k = 0: stereo only). check_potential adds f at 10 cm from the surface and the fraction of
    grid points below the table estimated inside (phantom volume under the object)."""
    from gpis_grasp.grasp import GraspConfig, shape_metric
    from gpis_grasp.perception import estimate_shape, fuse_touches
    from gpis_grasp.robot import start_posture
    from gpis_grasp.sim import build_scene

    rows: list[dict] = []
    q0 = start_posture()
    for oi, obj in enumerate(objects):
        for pi, pl in enumerate(placements):
            rng = np.random.default_rng([seed, oi, pi])
            cfg = GraspConfig(obj=obj, placement=pl, mode=mode, seed=seed).with_parts(**overrides)
            per, fus = cfg.perception, cfg.fusion
            scene = build_scene(obj, pl, q0=q0, settle_steps=20)
            eye = scene.camera.world_T_camera[:3, 3]
            stereo = scene.camera.observe(scene.sim, rng, body=scene.body).thinned(
                per.stereo_points, rng
            )
            if cfg.preset.estimate is None:  # the exact shape
                pot, info = resolve_object(obj).potential(pl), {}
            else:
                pot, info = estimate_shape(
                    stereo,
                    eye,
                    per,
                    estimate=cfg.preset.estimate,
                    primitive=resolve_object(obj).primitive,
                    kernel_variance=cfg.kernel_variance(),
                    length_scale=cfg.length_scale(),
                )
            touches = finger_touches(obj, pl, max(ks), rng, fus.point_sigma, fus.normal_sigma)
            done = 0
            for k in sorted(ks):
                for j in range(done, k):
                    fuse_touches(pot, touches.subset(np.array([j])), fus, per.normal_scale)
                done = k
                m = shape_metric(pot, scene, resolution)
                row = {
                    "object": obj,
                    "x": pl.x,
                    "y": pl.y,
                    "yaw": pl.yaw,
                    "k": k,
                    **m,
                    "length_scale": info.get("fitted_length_scale", cfg.length_scale()),
                }
                if check_potential:
                    row.update(_potential_checks(pot, scene))
                rows.append(row)
    return rows


def _potential_checks(pot: Any, scene: Any) -> dict:
    """f 10 cm outside the true surface (over directions from the centre, median) and the
    fraction of points in a slab just below the table (under the object) estimated inside."""
    from gpis_grasp.levelset import potential_values

    b = scene.bounds(0.0)
    c = 0.5 * (b[0] + b[1])
    true = scene.true_shape
    u = np.random.default_rng(0).normal(size=(200, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    u = u[u[:, 2] > -0.2]
    # march from the centre to 10 cm outside the true surface along each direction
    t = np.linspace(0, 0.4, 401)
    far = []
    for d in u:
        ray = c + t[:, None] * d
        fr = true(ray)
        i = int(np.argmax(fr >= 0.10))
        far.append(ray[i])
    f_far = potential_values(pot, np.array(far))
    lo, hi = scene.bounds(0.04)
    xs, ys = np.linspace(lo[0], hi[0], 12), np.linspace(lo[1], hi[1], 12)
    X, Y = np.meshgrid(xs, ys)
    below = np.stack([X.ravel(), Y.ravel(), np.full(X.size, TABLE_TOP_Z - 0.015)], axis=1)
    return {
        "f_10cm": float(np.median(f_far)),
        "f_10cm_min": float(np.min(f_far)),
        "below_inside": float(np.mean(potential_values(pot, below) < 0)),
    }


def summarise(rows: list[dict]) -> list[dict]:
    """Median similarity and IoU per (object, k), and the mean over objects."""
    out = []
    objs = sorted({r["object"] for r in rows})
    ks = sorted({r["k"] for r in rows})
    for o in objs + ["all"]:
        for k in ks:
            sel = [r for r in rows if r["k"] == k and (o == "all" or r["object"] == o)]
            if not sel:
                continue
            e = {
                "object": o,
                "k": k,
                "n": len(sel),
                "similarity": float(np.median([r["similarity"] for r in sel])),
                "similarity_mean": float(np.mean([r["similarity"] for r in sel])),
                "similarity_min": float(np.min([r["similarity"] for r in sel])),
                "iou": float(np.median([r["iou"] for r in sel])),
            }
            for extra in ("f_10cm", "f_10cm_min", "below_inside"):
                if extra in sel[0]:
                    e[extra] = float(np.median([r[extra] for r in sel]))
            out.append(e)
    return out


def _print(name: str, summary: list[dict]) -> None:
    print(f"\n== {name}")
    for e in summary:
        extra = "".join(
            f" {k} {e[k]:.2f}" for k in ("f_10cm", "f_10cm_min", "below_inside") if k in e
        )
        print(
            f"{e['object']:5s} k={e['k']:2d} sim {e['similarity']:6.2f} "
            f"(mean {e['similarity_mean']:6.2f}, min {e['similarity_min']:6.2f}) "
            f"iou {e['iou']:.2f}{extra}"
        )


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``python -m gpis_grasp.experiments.fusion_in_the_loop``."""
    from gpis_grasp.cli import HelpFormatter
    from gpis_grasp.demo import MODE_HELP, MODES

    ap = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=HelpFormatter
    )
    ap.add_argument(
        "--variants",
        default=",".join(VARIANTS),
        help=f"comma-separated subset of {', '.join(VARIANTS)} (default: all)",
    )
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="NAME=PY",
        help="an extra variant: name=dict literal of GraspConfig.with_parts overrides, e.g. "
        "free={'perception': {'free_space': True}} (repeatable; default: none)",
    )
    ap.add_argument(
        "--objects", default="ball,can,box", help="comma-separated subset of ball, can, box"
    )
    ap.add_argument(
        "--ks", default="0,3,6,12", help="comma-separated touch counts k (0: stereo only)"
    )
    ap.add_argument(
        "--placements",
        type=int,
        default=len(PLACEMENTS),
        help="the first this many of the fixed placements",
    )
    ap.add_argument("--mode", default="gpis", choices=MODES, help=MODE_HELP)
    ap.add_argument(
        "--check", action="store_true", help="also f at 10 cm and volume below the table"
    )
    ap.add_argument(
        "--out",
        type=Path,
        default=None,
        help="directory for rows.csv, every row of every variant (default: print only)",
    )
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    ap = build_parser()
    a = ap.parse_args(argv)
    variants = {n: VARIANTS[n] for n in a.variants.split(",") if n}
    for s in a.set:
        name, _, lit = s.partition("=")
        variants[name] = eval(lit, {"math": math})  # noqa: S307 (developer harness)
    all_rows = []
    for name, ov in variants.items():
        rows = evaluate(
            ov,
            a.objects.split(","),
            PLACEMENTS[: a.placements],
            [int(k) for k in a.ks.split(",")],
            mode=a.mode,
            check_potential=a.check,
        )
        _print(name, summarise(rows))
        all_rows += [{"variant": name, **r} for r in rows]
    if a.out:
        a.out.mkdir(parents=True, exist_ok=True)
        with open(a.out / "rows.csv", "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(all_rows[0]))
            w.writeheader()
            w.writerows(all_rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
