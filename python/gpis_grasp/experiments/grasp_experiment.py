"""Experiment B (paper section IV-B): box, can and ball at a grid of table placements and yaws,
grasped in the simulation with perception noise on; success rate with a Wilson interval, time
to grasp, touches, the final shape metric. Mesh objects (convex hulls of trimesh-made meshes,
written as STL and read back; or concave objects simulated as their convex parts, ``--concave``)
run through the same pipeline.

Each (object, placement) is one runner task (seeded, resumable, on Dask, progress bar), so an
interrupted run continues where it stopped (``--resume``).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from gpis_grasp.experiments.runner import Task, add_cluster_arguments, run_tasks
from gpis_grasp.scene import Placement, placement_grid

__all__ = [
    "add_arguments",
    "grasp_config",
    "grasp_task",
    "make_tasks",
    "random_placement",
    "random_placements",
    "run",
    "summarise",
    "wilson_interval",
]

OBJECT_NAMES = ("box", "can", "ball")


def wilson_interval(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson score interval of a binomial proportion (successes of n trials)."""
    if not (0 <= successes <= n):
        raise ValueError(f"successes must be in [0, n] and n >= 0, got {successes} of {n}")
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return max(0.0, c - h), min(1.0, c + h)


def mesh_objects(directory: Path) -> dict[str, Any]:
    """Mesh objects made with trimesh, written as STL/OBJ and loaded back by MeshObject.load."""
    import trimesh

    from gpis_grasp.objects import MeshObject

    directory.mkdir(parents=True, exist_ok=True)
    meshes = {
        "capsule": (trimesh.creation.capsule(height=0.07, radius=0.032, count=[16, 16]), "stl"),
        "cone": (trimesh.creation.cone(radius=0.04, height=0.11, sections=24), "obj"),
        "hexprism": (trimesh.creation.cylinder(radius=0.038, height=0.1, sections=6), "stl"),
    }
    out = {}
    for name, (mesh, ext) in meshes.items():
        path = directory / f"{name}.{ext}"
        if not path.exists():
            mesh.export(path)
        out[name] = MeshObject.load(path, mass=0.12)
    return out


def grasp_config(key: str, params: dict, base_seed: int) -> Any:
    """The GraspConfig of one experiment B task (its object, placement, mode and seed)."""
    from gpis_grasp.experiments.runner import rng_for
    from gpis_grasp.grasp import GraspConfig, RecordConfig
    from gpis_grasp.objects import scaled
    from gpis_grasp.perception import PerceptionConfig

    obj: Any = params["object"]
    if params.get("mesh_dir"):
        obj = mesh_objects(Path(params["mesh_dir"]))[obj]
    elif params.get("concave"):
        from gpis_grasp.experiments.meshes import concave_objects

        obj = concave_objects(names=[obj])[obj]
    if params.get("scale", 1.0) != 1.0:
        obj = scaled(obj, params["scale"])
    seed = int(rng_for(base_seed, key).integers(2**31))
    cfg = GraspConfig(
        obj=obj,
        placement=Placement(params["x"], params["y"], params["yaw"]),
        mode=params["mode"],
        seed=seed,
        perception=PerceptionConfig(noise=params.get("noise", True)),
        record=RecordConfig(metric_every=1e9),
    )
    if "attempts" in params:
        cfg = cfg.with_parts(regrasp={"attempts": int(params["attempts"])})
    return cfg


def grasp_task(key: str, params: dict, base_seed: int) -> list[dict]:
    """One grasp; returns one result row."""
    from gpis_grasp.grasp import run_grasp

    s = run_grasp(grasp_config(key, params, base_seed)).summary
    keep = (
        "success",
        "failure",
        "attempts",
        "first_attempt_success",
        "attempt_failures",
        "attempt_clearance",
        "grasp_triggered",
        "time_to_grasp",
        "touches_used",
        "gpis_size",
        "drift",
        "hold_drift",
        "lift_height",
        "similarity_perceived",
        "similarity_final",
        "iou_final",
        "simulated_time",
        "wall_time",
    )

    def finite(v: Any) -> Any:  # JSON has no nan
        if isinstance(v, list):
            return [finite(x) for x in v]
        return None if isinstance(v, float) and not math.isfinite(v) else v

    row = {k: finite(s[k]) for k in keep}
    row.update(
        object=params["object"],
        mode=params["mode"],
        x=params["x"],
        y=params["y"],
        yaw=params["yaw"],
        scale=params.get("scale", 1.0),
    )
    return [row]


def make_tasks(
    objects: tuple[str, ...],
    placements: list[Placement],
    mode: str,
    noise: bool,
    mesh_dir: str | None = None,
    scales: list[float] | None = None,
    concave: bool = False,
    attempts: int | None = None,
) -> list[Task]:
    """One grasp per object and placement; scales (one per placement, or None: all 1) make the
    object that many times as large at that placement; attempts (None: the configuration's) the
    grasps at most per placement."""
    tasks = []
    for name in objects:
        for k, p in enumerate(placements):
            params = {
                "object": name,
                "x": p.x,
                "y": p.y,
                "yaw": p.yaw,
                "mode": mode,
                "noise": noise,
            }
            if mesh_dir:
                params["mesh_dir"] = mesh_dir
            if concave:
                params["concave"] = True
            if attempts is not None:
                params["attempts"] = int(attempts)
            if scales is not None and scales[k] != 1.0:
                params["scale"] = float(scales[k])
            tasks.append(Task(f"{mode}/{name}/{k:03d}", params))
    return tasks


def summarise(records: list[dict]) -> list[dict]:
    rows = [r for rec in records for r in rec["rows"]]
    table = []
    for mode, name in sorted({(r["mode"], r["object"]) for r in rows}):
        sel = [r for r in rows if r["object"] == name and r["mode"] == mode]
        k = sum(bool(r["success"]) for r in sel)
        first = sum(bool(r.get("first_attempt_success", r["success"])) for r in sel)
        lo, hi = wilson_interval(k, len(sel))
        ok = [r for r in sel if r["success"]]

        def med(key: str, src: list[dict]) -> float:
            v = [r[key] for r in src if r[key] is not None]
            return float(np.median(v)) if v else float("nan")

        table.append(
            {
                "mode": mode,
                "object": name,
                "n": len(sel),
                "successes": k,
                "rate": k / len(sel),
                "wilson_lo": lo,
                "wilson_hi": hi,
                #: successes of the first attempt alone (RegraspConfig.attempts 1)
                "first_attempt_successes": first,
                "time_to_grasp_median": med("time_to_grasp", ok),
                "touches_median": med("touches_used", sel),
                "similarity_perceived_median": med("similarity_perceived", sel),
                "similarity_final_median": med("similarity_final", sel),
                "iou_final_median": med("iou_final", sel),
                "touch_improved": _improved_share(sel),
            }
        )
    return table


def _improved_share(rows: list[dict]) -> float:
    """The share of grasps whose final estimate is more similar to the object than the
    perceived one (nan when no grasp has both)."""
    pairs = [
        (r["similarity_final"], r["similarity_perceived"])
        for r in rows
        if r["similarity_final"] is not None and r["similarity_perceived"] is not None
    ]
    return float(np.mean([f > p for f, p in pairs])) if pairs else float("nan")


def format_table(table: list[dict]) -> str:
    lines = [
        "| mode | object | n | success | 95% Wilson | first attempt | time to grasp (median, s) "
        "| touches (median) | similarity perceived / final (median) | IoU final (median) "
        "| final better |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]

    def num(x: float, fmt: str) -> str:  # a group without a success has no time to grasp
        return format(x, fmt) if math.isfinite(x) else "-"

    for t in table:
        lines.append(
            f"| {t['mode']} | {t['object']} | {t['n']} "
            f"| {t['successes']}/{t['n']} ({100 * t['rate']:.0f}%) "
            f"| [{100 * t['wilson_lo']:.0f}%, {100 * t['wilson_hi']:.0f}%] "
            f"| {t['first_attempt_successes']} "
            f"| {num(t['time_to_grasp_median'], '.2f')} | "
            f"{num(t['touches_median'], '.0f')} "
            f"| {num(t['similarity_perceived_median'], '.2f')} / "
            f"{num(t['similarity_final_median'], '.2f')} "
            f"| {num(t['iou_final_median'], '.2f')} "
            f"| {num(100 * t['touch_improved'], '.0f')}% |"
        )
    return "\n".join(lines)


def add_arguments(p: argparse.ArgumentParser) -> None:
    from gpis_grasp.demo import MODE_HELP, MODES

    p.add_argument(
        "--out",
        type=Path,
        default=Path("out/grasp-experiment"),
        help="output directory (results-MODE.jsonl, table-MODE.json and .md)",
    )
    p.add_argument("--mode", default="gpis", choices=MODES, help=MODE_HELP)
    p.add_argument(
        "--objects",
        default=",".join(OBJECT_NAMES),
        help=f"comma-separated subset of {', '.join(OBJECT_NAMES)}",
    )
    p.add_argument(
        "--meshes",
        action="store_true",
        help="grasp the mesh objects (capsule, cone, hexagonal prism) instead of --objects",
    )
    p.add_argument(
        "--concave",
        action="store_true",
        help="grasp the concave mesh objects (cup, bracket, ring, duck, bunny; simulated as their "
        "convex parts) instead of --objects",
    )
    p.add_argument("--nx", type=int, default=3, help="placements along the table's x")
    p.add_argument("--ny", type=int, default=3, help="placements along the table's y")
    p.add_argument(
        "--yaws", default="0,0.6,1.2", help="comma-separated yaw angles (rad) at each placement"
    )
    p.add_argument(
        "--random",
        type=int,
        default=0,
        metavar="N",
        help="instead of the grid, N placements drawn from --seed: x 0.43-0.57 m, y -0.13-0.13 "
        "m, any yaw (0: the grid)",
    )
    p.add_argument(
        "--size-spread",
        type=float,
        default=0.0,
        metavar="S",
        help="each grasp's object drawn 1-S to 1+S times as large (mass by the cube), e.g. 0.15",
    )
    p.add_argument(
        "--no-noise", action="store_true", help="perfect perception (no stereo depth noise)"
    )
    p.add_argument(
        "--attempts",
        type=int,
        default=None,
        metavar="K",
        help="grasps at most per placement: another after one the robot senses failed "
        "(RegraspConfig; default: the configuration's)",
    )
    p.add_argument(
        "--seed", type=int, default=2011, help="base seed; each grasp's seed derives from it"
    )
    add_cluster_arguments(
        p, "keep the finished grasps in OUT/results-MODE.jsonl and run only the rest"
    )


def random_placement(rng: np.random.Generator) -> Placement:
    """One placement over the table's reachable middle: x 0.43-0.57 m, y -0.13-0.13 m, any yaw."""
    return Placement(
        float(rng.uniform(0.43, 0.57)),
        float(rng.uniform(-0.13, 0.13)),
        float(rng.uniform(0.0, 2 * math.pi)),
    )


def random_placements(
    n: int, seed: int, size_spread: float = 0.0
) -> tuple[list[Placement], list[float]]:
    """n placements over the table's reachable middle (x 0.43-0.57 m, y -0.13-0.13 m, any yaw)
    and a size factor for each (uniform in 1 +- size_spread), drawn from seed."""
    rng = np.random.default_rng([seed, 1207])
    placements = [random_placement(rng) for _ in range(n)]
    scales = [float(rng.uniform(1 - size_spread, 1 + size_spread)) for _ in range(n)]
    return placements, scales


def run(args: argparse.Namespace) -> int:
    if args.random < 0:
        raise SystemExit("--random must be >= 0")
    if not (math.isfinite(args.size_spread) and 0 <= args.size_spread < 1):
        raise SystemExit("--size-spread must be in [0, 1)")
    scales = None
    if args.random:
        placements, scales = random_placements(args.random, args.seed, args.size_spread)
    else:
        yaws = tuple(float(a) for a in args.yaws.split(","))
        placements = placement_grid(args.nx, args.ny, yaws=yaws)
        if args.size_spread:
            rng = np.random.default_rng([args.seed, 1207])
            scales = [
                float(rng.uniform(1 - args.size_spread, 1 + args.size_spread)) for _ in placements
            ]
    args.out.mkdir(parents=True, exist_ok=True)
    mesh_dir = None
    if args.meshes and args.concave:
        raise SystemExit("--meshes and --concave are two object sets: give one")
    if args.meshes:
        mesh_dir = str((args.out / "meshes").resolve())
        objects = tuple(mesh_objects(Path(mesh_dir)))
    elif args.concave:
        from gpis_grasp.experiments.meshes import concave_objects

        objects = tuple(concave_objects())
    else:
        objects = tuple(args.objects.split(","))
    if args.attempts is not None and args.attempts < 1:
        raise SystemExit("--attempts must be >= 1")
    tasks = make_tasks(
        objects,
        placements,
        args.mode,
        not args.no_noise,
        mesh_dir,
        scales,
        args.concave,
        args.attempts,
    )
    meshes = "-meshes" if args.meshes else "-concave" if args.concave else ""
    tag = f"{args.mode}{meshes}{'-random' if args.random else ''}"
    tag += f"-sizes{args.size_spread:g}" if args.size_spread else ""
    tag += f"-attempts{args.attempts}" if args.attempts is not None else ""
    records = run_tasks(
        grasp_task,
        tasks,
        args.out / f"results-{tag}.jsonl",
        args.seed,
        meta={
            "experiment": "grasp-B",
            "mode": args.mode,
            "placements": len(placements),
            "random": args.random,
            "size_spread": args.size_spread,
            "objects": list(objects),
            "noise": not args.no_noise,
        },
        workers=args.workers,
        scheduler=args.scheduler,
        resume=args.resume,
        desc=f"grasps ({tag})",
    )
    table = summarise(records)
    (args.out / f"table-{tag}.json").write_text(json.dumps(table, indent=2))
    md = format_table(table)
    (args.out / f"table-{tag}.md").write_text(md + "\n")
    print(md)
    return 0
