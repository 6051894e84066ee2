"""The view superquadric from one stereo view, with and without its taper, against the truth.

For each object at random placements and sizes (those of ``grasp-experiment --random N
--size-spread 0.15 --seed SEED``), the grasp scene's stereo camera sees it once (250 points), and
:func:`gpis_grasp.perception.view_superquadric` fits it twice: as it does by default (the taper
kept when it lowers the fit's cost to ``VIEW_TAPER_GAIN`` or less) and never tapered
(``taper_gain=0``). Each row has both similarities (the paper's metric, 24 points per axis), the
taper kept and the cost ratio of the tapered refinement to the untapered fit, which is what the
gain is compared with.

``python -m gpis_grasp.experiments.view_fit [--objects ...] [--placements 10] [--seed 77]
[--out out/view_fit]`` prints a line per object (median similarities, how often the taper was
kept, the lowest cost ratios) and writes the rows (``rows.csv``).
"""

from __future__ import annotations

import argparse
import csv
from collections.abc import Sequence
from pathlib import Path

import numpy as np

__all__ = ["OBJECTS", "build_parser", "evaluate", "main", "summarise"]

#: The objects it knows: the paper's three, the convex meshes and the concave ones.
OBJECTS = (
    "ball",
    "can",
    "box",
    "capsule",
    "cone",
    "hexprism",
    "cup",
    "bracket",
    "ring",
    "duck",
    "bunny",
)
CONCAVE = ("cup", "bracket", "ring", "duck", "bunny")


def _objects(names: Sequence[str], mesh_dir: Path) -> dict:
    from gpis_grasp.experiments.grasp_experiment import mesh_objects
    from gpis_grasp.experiments.meshes import concave_objects

    out = {n: n for n in names if n in ("ball", "can", "box")}
    if any(n in ("capsule", "cone", "hexprism") for n in names):
        out.update({k: v for k, v in mesh_objects(mesh_dir).items() if k in names})
    concave = [n for n in names if n in CONCAVE]
    if concave:
        out.update(concave_objects(concave))
    return out


def evaluate(names: Sequence[str], placements: int, seed: int, mesh_dir: Path) -> list[dict]:
    """One row per object and placement (see the module's docstring)."""
    from gpis_grasp.experiments.grasp_experiment import random_placements
    from gpis_grasp.grasp.recorder import shape_metric
    from gpis_grasp.objects import scaled
    from gpis_grasp.perception import view_superquadric
    from gpis_grasp.robot import start_posture
    from gpis_grasp.sim import build_scene

    objects = _objects(names, mesh_dir)
    pls, sizes = random_placements(placements, seed, 0.15)
    q0 = start_posture()
    rows = []
    for name in names:
        for i, (pl, size) in enumerate(zip(pls, sizes)):
            scene = build_scene(scaled(objects[name], size), pl, q0=q0, settle_steps=20)
            eye = scene.camera.world_T_camera[:3, 3]
            rng = np.random.default_rng([seed, i])
            stereo = scene.camera.observe(scene.sim, rng, body=scene.body).thinned(250, rng)
            costs: dict = {}
            fit = view_superquadric(stereo, eye, scale=10.0, saturate=True, info=costs)
            ratio = costs["tapered_cost"] / max(costs["cost"], 1e-300)
            plain = view_superquadric(stereo, eye, scale=10.0, saturate=True, taper_gain=0.0)
            rows.append(
                {
                    "object": name,
                    "placement": i,
                    "size": size,
                    "similarity": shape_metric(fit, scene)["similarity"],
                    "similarity_untapered": shape_metric(plain, scene)["similarity"],
                    "taper": fit.taper,
                    "cost_ratio": ratio,
                }
            )
    return rows


def summarise(rows: list[dict]) -> list[str]:
    """A line per object: median similarity by default and untapered, the share of placements
    where the taper was kept, and the three lowest cost ratios."""
    lines = []
    for name in dict.fromkeys(r["object"] for r in rows):
        sel = [r for r in rows if r["object"] == name]
        sim = np.median([r["similarity"] for r in sel])
        plain = np.median([r["similarity_untapered"] for r in sel])
        kept = sum(r["taper"] != 0.0 for r in sel)
        low = ", ".join(f"{c:.2f}" for c in sorted(r["cost_ratio"] for r in sel)[:3])
        lines.append(
            f"{name:9s} similarity {sim:6.3f} (untapered {plain:6.3f}); tapered at {kept} of "
            f"{len(sel)}; lowest cost ratios {low}"
        )
    return lines


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``python -m gpis_grasp.experiments.view_fit``."""
    from gpis_grasp.cli import HelpFormatter

    ap = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=HelpFormatter
    )
    ap.add_argument(
        "--objects", default=",".join(OBJECTS), help="comma-separated subset of the objects"
    )
    ap.add_argument("--placements", type=int, default=10, help="random placements per object")
    ap.add_argument("--seed", type=int, default=77, help="the random placements' seed")
    ap.add_argument("--out", type=Path, default=Path("out/view_fit"), help="directory")
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    names = [o for o in args.objects.split(",") if o]
    unknown = sorted(set(names) - set(OBJECTS))
    if unknown or not names:
        raise SystemExit(f"--objects: expected names from {', '.join(OBJECTS)}, got {unknown}")
    if args.placements < 1:
        raise SystemExit(f"--placements must be >= 1, got {args.placements}")
    args.out.mkdir(parents=True, exist_ok=True)
    rows = evaluate(names, args.placements, args.seed, args.out / "meshes")
    with open(args.out / "rows.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    print("\n".join(summarise(rows)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
