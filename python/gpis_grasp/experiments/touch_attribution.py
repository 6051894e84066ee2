"""What a grasp's touches give the shape estimate, and what they would give if they were exact.

For each grasp of experiment B (the same tasks and seeds as ``gpis-grasp grasp-experiment``), the
similarity of the estimate to the object where it was placed:

- ``perceived``: the stereo view alone; ``final``: after the touches the loop fused (as in
  experiment B's table);
- ``exact``: the perceived estimate conditioned on the same touches moved onto the true surface
  (each to its nearest point there), so with no error of position or registration;
  ``exact_normals``: the same with the true surface normals too, at 5 times the touch normals'
  nominal noise (``FusionConfig(normals=True, normal_noise_factor=5)``: with the nominal noise
  each normal is a stiff tangent plane over a length scale, docs/perception.md);
- ``refit``: the view superquadric fitted again to the stereo points and the touches, a GPIS
  about it on them (the estimate ``FusionConfig.refit_after_squeeze`` makes);
  ``refit_exact``: the same with the exact touches;
- ``local``: the perceived estimate corrected by the grasp's touches (value-only, with the noise of
  a registered touch) through a residual GPIS of length scale LOCAL_LENGTH_SCALE whose prior
  mean is the perceived estimate: each touch moves the surface within about a centimetre of it,
  where the estimate's own GP moves it over its 5 cm length scale; ``exact_local``: the same
  with the exact touches at the pads' noise.

The gap between ``final`` and ``exact`` is what the touches' errors cost (the object pushed or
turned in the hand, the registration's translation); the gap between ``exact`` and ``refit_exact``
is what fusing a touch into the GP residual alone, instead of the shape's size and pose too,
leaves out.

``python -m gpis_grasp.experiments.touch_attribution [--objects box,can,ball] [--seed 2011]
[--workers 2] [--out out/touch_attribution]`` prints the table and writes the rows
(``rows.jsonl``, resumable with ``--resume``) and the table (``table.md``, ``table.json``).
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "LOCAL_LENGTH_SCALE",
    "VARIANTS",
    "attribution_task",
    "build_parser",
    "format_table",
    "main",
    "onto_surface",
    "summarise",
]

#: The estimates compared, in the table's order.
VARIANTS: tuple[str, ...] = (
    "perceived",
    "final",
    "exact",
    "exact_normals",
    "refit",
    "refit_exact",
    "local",
    "exact_local",
)

#: The residual GPIS's length scale (m) of the ``local`` variants: of 1, 2 and 3 cm, the one whose
#: exact touches improved the box's estimate in most grasps of experiment B's grid at seed 2012
#: (89%, 48%, 41%; similarity on 48 points per axis).
LOCAL_LENGTH_SCALE = 0.01


def onto_surface(obj: Any, placement: Any, points: np.ndarray, iterations: int = 6) -> np.ndarray:
    """Points (N, 3) moved to the nearest point of obj's surface at placement: steps along the
    exact signed distance's gradient (central differences), one of which lands on a face; the
    analytic potentials' Newton steps stall at a box's and a can's edges."""
    x = np.array(points, dtype=float).reshape(-1, 3)
    h = 1e-6
    for _ in range(iterations):
        d = obj.signed_distance(x, placement)
        if not len(x) or np.max(np.abs(d)) < 1e-12:
            break
        g = np.stack(
            [
                obj.signed_distance(x + h * e, placement)
                - obj.signed_distance(x - h * e, placement)
                for e in np.eye(3)
            ],
            axis=1,
        )
        x -= d[:, None] * g / np.maximum(np.linalg.norm(g, axis=1), 1e-12)[:, None]
    return x


def attribution_task(key: str, params: dict, base_seed: int) -> list[dict]:
    """One experiment B grasp (key, params and base_seed as experiment B's tasks) and the
    similarity of each of VARIANTS' estimates; returns one row."""
    from threadpoolctl import threadpool_limits

    from gpis_grasp.experiments.grasp_experiment import grasp_config

    cfg = grasp_config(key, params, base_seed)
    if cfg.preset.estimate != "gpis":
        raise ValueError(f"touch attribution needs the gpis mode, got mode {cfg.mode!r}")
    with threadpool_limits(limits=1):  # run_grasp's: the same bits as in the grasp
        return _attribution(cfg, params)


def _attribution(cfg: Any, params: dict) -> list[dict]:
    from dataclasses import replace

    import gpis_grasp as gg
    from gpis_grasp.grasp import run_grasp
    from gpis_grasp.grasp.episode import Episode
    from gpis_grasp.grasp.recorder import shape_metric
    from gpis_grasp.perception import Observation, fuse_touches, touch_position_variance

    result = run_grasp(cfg)
    # The perceived estimate again: perception is deterministic for the grasp's seed.
    ep = Episode(cfg)
    stereo = ep.perceive()
    perceived, _ = ep.estimate(stereo)
    touches = np.asarray(result.observations["touches"], dtype=float).reshape(-1, 3)
    truth = ep.obj.potential(cfg.placement)
    exact = onto_surface(ep.obj, cfg.placement, touches)

    def value_noise(registered: bool) -> float:
        """A value-only touch's noise: its position variance through the slope normal_scale."""
        s = cfg.perception.normal_scale
        return cfg.fusion.value_noise + s**2 * touch_position_variance(cfg.fusion, registered)

    noise = value_noise(False)

    def conditioned(points: np.ndarray) -> Any:
        pot = perceived.copy()
        if len(points):
            pot.add(points, value_noise=noise)
        return pot

    def with_normals(points: np.ndarray) -> Any:
        pot = perceived.copy()
        if len(points):
            g = np.asarray(truth.evaluate(points).gradient)
            cov = np.broadcast_to(cfg.fusion.point_sigma**2 * np.eye(3), (len(points), 3, 3))
            felt = Observation("touch", points, cov.copy(), g / np.linalg.norm(g, axis=1)[:, None])
            fusion = replace(cfg.fusion, normals=True, normal_noise_factor=5.0, gate=None)
            fuse_touches(pot, felt, fusion, cfg.perception.normal_scale)
        return pot

    def local(points: np.ndarray, variance: float) -> Any:
        if not len(points):
            return perceived
        residual = gg.GPIS(gg.SquaredExponential(LOCAL_LENGTH_SCALE), prior_mean=perceived)
        return residual.add(points, value_noise=variance)

    def refitted(points: np.ndarray) -> Any:
        return ep.estimate(stereo, points)[0] if len(points) else perceived

    def similarity(pot: Any) -> float:
        return shape_metric(pot, ep.scene)["similarity"]

    error = np.abs(ep.obj.signed_distance(touches, cfg.placement)) if len(touches) else touches
    s = result.summary
    return [
        {
            "object": params["object"],
            "x": params["x"],
            "y": params["y"],
            "yaw": params["yaw"],
            "success": bool(s["success"]),
            "touches": int(len(touches)),
            "touch_error_median": float(np.median(error)) if len(touches) else None,
            "touch_error_max": float(np.max(error)) if len(touches) else None,
            "exact_residual_max": (
                float(np.max(np.abs(ep.obj.signed_distance(exact, cfg.placement))))
                if len(touches)
                else None
            ),
            "perceived_in_grasp": s["similarity_perceived"],
            "perceived": similarity(perceived),
            "final": s["similarity_final"],
            "exact": similarity(conditioned(exact)),
            "exact_normals": similarity(with_normals(exact)),
            "refit": similarity(refitted(touches)),
            "refit_exact": similarity(refitted(exact)),
            "local": similarity(local(touches, value_noise(cfg.fusion.register))),
            "exact_local": similarity(local(exact, noise)),
        }
    ]


def summarise(rows: list[dict]) -> list[dict]:
    """Per object: the median similarity of each estimate, the share of grasps whose estimate is
    more similar than the perceived one ("better") and less similar ("worse"), and the median
    touch error."""
    table = []
    for name in sorted({r["object"] for r in rows}):
        sel = [r for r in rows if r["object"] == name]
        p = np.array([r["perceived"] for r in sel], dtype=float)
        entry: dict[str, Any] = {"object": name, "n": len(sel)}
        for v in VARIANTS:
            q = np.array([r[v] for r in sel], dtype=float)
            entry[v] = float(np.median(q))
            if v != "perceived":
                entry[f"{v}_better"] = float(np.mean(q > p))
                entry[f"{v}_worse"] = float(np.mean(q < p))
        err = [r["touch_error_median"] for r in sel if r["touch_error_median"] is not None]
        entry["touch_error_median"] = float(np.median(err)) if err else math.nan
        entry["touches_median"] = float(np.median([r["touches"] for r in sel]))
        table.append(entry)
    return table


def format_table(table: list[dict]) -> str:
    """Markdown: per object and estimate, the median similarity and the shares better / worse
    than the perceived estimate."""
    head = "| object | grasps | touches (median) | touch error (median, mm) | " + " | ".join(
        VARIANTS
    )
    lines = [head + " |", "|---" * (4 + len(VARIANTS)) + "|"]
    for e in table:
        cells = [f"{e['perceived']:.2f}"] + [
            f"{e[v]:.2f} ({e[f'{v}_better']:.0%} / {e[f'{v}_worse']:.0%})" for v in VARIANTS[1:]
        ]
        lines.append(
            f"| {e['object']} | {e['n']} | {e['touches_median']:g} | "
            f"{1000 * e['touch_error_median']:.1f} | " + " | ".join(cells) + " |"
        )
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``python -m gpis_grasp.experiments.touch_attribution``."""
    from gpis_grasp.cli import HelpFormatter
    from gpis_grasp.experiments.runner import add_cluster_arguments

    ap = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=HelpFormatter
    )
    ap.add_argument(
        "--objects", default="box,can,ball", help="comma-separated subset of box, can, ball"
    )
    ap.add_argument("--seed", type=int, default=2011, help="experiment B's base seed")
    ap.add_argument(
        "--placements",
        type=int,
        default=27,
        help="the first this many of experiment B's 27 grid placements",
    )
    ap.add_argument("--out", type=Path, default=Path("out/touch_attribution"), help="directory")
    add_cluster_arguments(ap, "keep the finished grasps in OUT/rows.jsonl and run only the rest")
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    from gpis_grasp.experiments.grasp_experiment import OBJECT_NAMES, make_tasks
    from gpis_grasp.experiments.runner import run_tasks
    from gpis_grasp.scene import placement_grid

    args = build_parser().parse_args(argv)
    objects = tuple(o for o in args.objects.split(",") if o)
    unknown = sorted(set(objects) - set(OBJECT_NAMES))
    if unknown or not objects:
        raise SystemExit(f"--objects: expected names from {', '.join(OBJECT_NAMES)}, got {unknown}")
    if not 1 <= args.placements <= 27:
        raise SystemExit(f"--placements must be 1-27, got {args.placements}")
    placements = placement_grid(3, 3, yaws=(0.0, 0.6, 1.2))[: args.placements]
    tasks = make_tasks(objects, placements, "gpis", True)
    args.out.mkdir(parents=True, exist_ok=True)
    records = run_tasks(
        attribution_task,
        tasks,
        args.out / "rows.jsonl",
        args.seed,
        meta={"experiment": "touch-attribution", "objects": list(objects)},
        workers=args.workers,
        scheduler=args.scheduler,
        resume=args.resume,
        desc="grasps",
    )
    table = summarise([r for rec in records for r in rec["rows"]])
    md = format_table(table)
    (args.out / "table.md").write_text(md + "\n")
    (args.out / "table.json").write_text(json.dumps(table, indent=2))
    print(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
