"""The exploration experiment: how fast chosen touches make the shape right (the paper's Fig. 6
in the grasp loop, touches chosen by the estimate).

For each strategy, object and seed: the object at a random placement (x 0.43-0.57 m, y
-0.13-0.13 m, any yaw; the same for every strategy), one noisy stereo view, the gpis mode's
estimate, then K touch cycles chosen by the strategy (:mod:`gpis_grasp.grasp.exploration`), the
paper's similarity and the volume IoU of the estimate after each. With ``--grasp`` the robot
then grasps the object on the refined estimate (Algorithm 1, lift, hold) and the outcome is kept.

Writes to OUT:

- ``exploration.csv``: one row per (strategy, object, seed, touches): ``strategy, object, seed,
  touches, similarity, iou`` (touches 0: the stereo estimate; an exploration that stopped early,
  after a touch pushed the object more than 2 cm, keeps its last estimate);
- ``touches.csv``: one row per touch cycle: its status, finger, the contact's distance from the
  target, the object's displacement (the simulation's truth), how far the camera saw the object
  move before the pads read, simulated time, selection wall time;
- ``grasps.csv`` (``--grasp``): the grasp after exploring: success, failure, final shape;
- ``table.md`` / ``table.json``: per strategy and object the median similarity with its 5-95%
  band at a few touch counts, the touch statistics and the grasp success (Wilson interval);
- ``exploration.png`` / ``.svg``: similarity against touches per strategy, median and 5-95% band;
- ``replay/``: the first object's first seed explored (and grasped) with the first strategy:
  ``replay.html`` (the replay, the estimate at every touch) and the demo's figures.

Each (strategy, object, seed) is one runner task (:mod:`gpis_grasp.experiments.runner`): seeded,
resumable (``--resume`` gives the same rows), on Dask (``--workers``, ``--scheduler``).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from gpis_grasp.experiments.runner import Task, add_cluster_arguments, run_tasks
from gpis_grasp.grasp.exploration import CYCLE_STATUSES

__all__ = ["add_arguments", "exploration_task", "make_tasks", "padded", "run", "summarise"]

OBJECT_NAMES = ("ball", "can", "box")
#: touch counts the table reports (those <= K)
TABLE_TOUCHES = (0, 2, 4, 8, 16)
#: grid points per axis of the similarity and IoU. On 24 (7 mm apart on a box's bounds) a box's
#: faces stand at a fixed fraction of the spacing and a 2 mm error of its position costs 0.12
#: similarity; on the tuning sets' estimates after 8 touches (base seeds 7 and 11, 20 boxes
#: each) the median similarity on 24 / 64 / 96 points was 0.87 / 0.91 / 0.90 and 0.88 / 0.90 /
#: 0.90 (docs/exploration.md)
METRIC_RESOLUTION = 64
#: what a record keeps of each touch cycle (with its number and whether it was fused)
CYCLE_FIELDS = (
    "status",
    "finger",
    "error",
    "object_displacement",
    "moved_before_reading",
    "duration",
    "select_wall_time",
)
#: touch-cycle outcomes the table gives the shares of
SHARE_STATUSES = tuple(s for s in CYCLE_STATUSES if s != "no candidate left")


def _placement(base_seed: int, obj: str, seed: int) -> tuple[Any, int]:
    """The placement and the sensor-noise seed of (object, seed): shared by every strategy."""
    from gpis_grasp.experiments.grasp_experiment import random_placement
    from gpis_grasp.experiments.runner import rng_for

    rng = rng_for(base_seed, "scene", obj, seed)
    placement = random_placement(rng)
    return placement, int(rng.integers(2**31))


def _config(params: dict, base_seed: int, capture: bool = False) -> Any:
    from gpis_grasp.grasp import ExploreConfig, GraspConfig, RecordConfig

    obj: Any = params["object"]
    if params.get("mesh_dir"):
        from gpis_grasp.experiments.grasp_experiment import mesh_objects

        obj = mesh_objects(Path(params["mesh_dir"]))[obj]
    placement, noise_seed = _placement(base_seed, params["object"], params["seed"])
    return GraspConfig(
        obj=obj,
        placement=placement,
        mode="gpis",
        seed=noise_seed,
        explore=ExploreConfig(touches=params["touches"], strategy=params["strategy"]),
        record=RecordConfig(
            metric_every=1e9, metric_resolution=METRIC_RESOLUTION, capture_estimates=capture
        ),
    )


def _finite(x: Any) -> Any:
    return None if isinstance(x, float) and not math.isfinite(x) else x


def exploration_task(key: str, params: dict, base_seed: int) -> list[dict]:
    """One exploration (and the grasp after it with params["grasp"]); returns one record with
    the curve (similarity and IoU after 0..K touches), the touch cycles and the grasp."""
    from gpis_grasp.grasp import run_exploration, run_grasp

    cfg = _config(params, base_seed)
    result = run_grasp(cfg) if params.get("grasp") else run_exploration(cfg)
    s = result.summary
    cycles = s["exploration"]
    curve = [(0, s["similarity_perceived"], result.log["metrics"][0]["iou"])]
    curve += [(r["cycle"], r["similarity"], r["iou"]) for r in cycles]
    record = {
        "strategy": params["strategy"],
        "object": params["object"],
        "seed": params["seed"],
        "placement": cfg.placement.__dict__,
        "curve": [{"touches": k, "similarity": sim, "iou": iou} for k, sim, iou in curve],
        "cycles": [
            {
                **{k: _finite(r.get(k)) for k in CYCLE_FIELDS},
                "fused": r["fused"],
                "cycle": r["cycle"],
            }
            for r in cycles
        ],
        "wall_time": s["wall_time"],
    }
    if params.get("grasp"):
        record["grasp"] = {
            k: _finite(s[k])
            for k in ("success", "failure", "similarity_final", "iou_final", "time_to_grasp")
        }
    return [record]


def padded(record: dict, touches: int) -> dict:
    """The record with its curve carried on to `touches` cycles: an exploration that stopped
    early (a touch pushed the object, no candidate left) keeps the estimate it had."""
    curve = list(record["curve"])
    while len(curve) <= touches:
        curve.append({**curve[-1], "touches": len(curve)})
    return {**record, "curve": curve}


def make_tasks(
    strategies: tuple[str, ...],
    objects: tuple[str, ...],
    seeds: int,
    touches: int,
    grasp: bool,
    mesh_dir: str | None = None,
) -> list[Task]:
    """One task per (strategy, object, seed)."""
    return [
        Task(
            f"{strategy}/{obj}/{seed}",
            {
                "strategy": strategy,
                "object": obj,
                "seed": seed,
                "touches": touches,
                "grasp": grasp,
                "mesh_dir": mesh_dir,
            },
        )
        for strategy in strategies
        for obj in objects
        for seed in range(seeds)
    ]


def _band(values: list[float]) -> dict:
    v = np.asarray([x for x in values if x is not None], dtype=float)
    if not len(v):
        return {"median": None, "p5": None, "p95": None, "n": 0}
    p5, med, p95 = np.percentile(v, [5, 50, 95])
    return {"median": float(med), "p5": float(p5), "p95": float(p95), "n": int(len(v))}


def summarise(records: list[dict]) -> dict:
    """Per strategy and object: similarity and IoU bands at TABLE_TOUCHES, touch statistics,
    grasp success."""
    from gpis_grasp.experiments.grasp_experiment import wilson_interval

    out: dict[str, Any] = {}
    for r in records:
        out.setdefault(r["strategy"], {}).setdefault(r["object"], []).append(r)
    table: dict[str, Any] = {}
    for strategy, by_obj in out.items():
        for obj, rs in by_obj.items():
            K = max(len(r["curve"]) - 1 for r in rs)
            row: dict[str, Any] = {"runs": len(rs), "touches": K}
            for k in (t for t in TABLE_TOUCHES if t <= K):
                row[f"similarity@{k}"] = _band(
                    [r["curve"][k]["similarity"] for r in rs if len(r["curve"]) > k]
                )
                row[f"iou@{k}"] = _band([r["curve"][k]["iou"] for r in rs if len(r["curve"]) > k])
            cycles = [c for r in rs for c in r["cycles"]]
            n = max(len(cycles), 1)
            for status in SHARE_STATUSES:
                row[f"share_{status}"] = sum(c["status"] == status for c in cycles) / n
            row["share_fused"] = sum(bool(c["fused"]) for c in cycles) / n
            touched = [c for c in cycles if c["status"] == "touched"]
            row["contact_error"] = _band([c["error"] for c in touched])
            row["object_displacement"] = _band([c["object_displacement"] for c in cycles])
            row["cycle_time"] = _band([c["duration"] for c in cycles])
            row["select_wall_time"] = _band([c["select_wall_time"] for c in cycles])
            grasps = [r["grasp"] for r in rs if "grasp" in r]
            if grasps:
                ok = sum(bool(g["success"]) for g in grasps)
                lo, hi = wilson_interval(ok, len(grasps))
                row["grasp"] = {
                    "successes": ok,
                    "n": len(grasps),
                    "wilson95": [lo, hi],
                    "similarity_final": _band([g["similarity_final"] for g in grasps]),
                    "failures": sorted({g["failure"] for g in grasps if g["failure"]}),
                }
            table.setdefault(strategy, {})[obj] = row
    return table


def format_table(table: dict) -> str:
    """A markdown table of summarise()'s result."""
    ks = sorted(
        {
            int(k.split("@")[1])
            for s in table.values()
            for r in s.values()
            for k in r
            if k.startswith("similarity@")
        }
    )
    head = ["strategy", "object", "runs"] + [f"similarity @{k}" for k in ks]
    head += [" / ".join(SHARE_STATUSES), "contact error mm", "moved mm", "cycle s"]
    grasp = any("grasp" in r for s in table.values() for r in s.values())
    if grasp:
        head += ["grasp success", "final similarity"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]

    def band(b: dict, scale: float = 1.0, digits: int = 2) -> str:
        if b["median"] is None:
            return "-"
        return (
            f"{scale * b['median']:.{digits}f} [{scale * b['p5']:.{digits}f}, "
            f"{scale * b['p95']:.{digits}f}]"
        )

    for strategy, by_obj in table.items():
        for obj, r in by_obj.items():
            cells = [strategy, obj, str(r["runs"])]
            cells += [band(r[f"similarity@{k}"]) if f"similarity@{k}" in r else "-" for k in ks]
            cells.append(" / ".join(f"{100 * r[f'share_{s}']:.0f}%" for s in SHARE_STATUSES))
            cells.append(
                f"{1000 * r['contact_error']['median']:.1f}"
                if r["contact_error"]["median"] is not None
                else "-"
            )
            cells.append(
                f"{1000 * r['object_displacement']['median']:.1f}"
                if r["object_displacement"]["median"] is not None
                else "-"
            )
            cells.append(band(r["cycle_time"], digits=1))
            if grasp:
                g = r.get("grasp")
                if g:
                    lo, hi = g["wilson95"]
                    cells.append(f"{g['successes']}/{g['n']} [{100 * lo:.0f}, {100 * hi:.0f}]%")
                    cells.append(band(g["similarity_final"]))
                else:
                    cells += ["-", "-"]
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def write_csvs(records: list[dict], out: Path) -> None:
    """exploration.csv, touches.csv and (with grasps) grasps.csv."""
    order = sorted(records, key=lambda r: (r["strategy"], r["object"], r["seed"]))
    with open(out / "exploration.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["strategy", "object", "seed", "touches", "similarity", "iou"])
        for r in order:
            for c in r["curve"]:
                w.writerow(
                    [r["strategy"], r["object"], r["seed"], c["touches"], c["similarity"], c["iou"]]
                )
    cols = ["cycle", "fused", *CYCLE_FIELDS]
    with open(out / "touches.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["strategy", "object", "seed", *cols])
        for r in order:
            for c in r["cycles"]:
                w.writerow([r["strategy"], r["object"], r["seed"], *(c.get(k) for k in cols)])
    if any("grasp" in r for r in order):
        cols = ["success", "failure", "similarity_final", "iou_final", "time_to_grasp"]
        with open(out / "grasps.csv", "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["strategy", "object", "seed", *cols])
            for r in order:
                if "grasp" in r:
                    w.writerow(
                        [r["strategy"], r["object"], r["seed"], *(r["grasp"].get(k) for k in cols)]
                    )


def figure(records: list[dict], path: Path) -> list[Path]:
    """Similarity against touches, one panel per object, one curve per strategy: the median and
    the 5-95% band over seeds. Writes path (.png) and its .svg."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    objects = sorted({r["object"] for r in records})
    strategies = sorted({r["strategy"] for r in records})
    fig, axes = plt.subplots(1, len(objects), figsize=(4.2 * len(objects), 3.4), squeeze=False)
    for ax, obj in zip(axes[0], objects):
        for strategy in strategies:
            rs = [r for r in records if r["object"] == obj and r["strategy"] == strategy]
            if not rs:
                continue
            K = min(len(r["curve"]) for r in rs)
            sims = np.array([[c["similarity"] for c in r["curve"][:K]] for r in rs], dtype=float)
            ks = np.arange(K)
            p5, med, p95 = np.nanpercentile(sims, [5, 50, 95], axis=0)
            (line,) = ax.plot(ks, med, marker="o", ms=3, label=f"{strategy} (n={len(rs)})")
            ax.fill_between(ks, p5, p95, color=line.get_color(), alpha=0.2)
        ax.set_title(obj)
        ax.set_xlabel("touches")
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_ylim(0.0, 1.0)
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("similarity (median, 5-95%)")
    axes[0][-1].legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    paths = [path, path.with_suffix(".svg")]
    for p in paths:
        fig.savefig(p, dpi=120)
    plt.close(fig)
    return paths


def write_replay(params: dict, base_seed: int, out: Path) -> dict[str, Path]:
    """Explores (and grasps, with params["grasp"]) one task again in this process with the
    estimate captured at every touch; writes the demo's summary, figures and replay.html."""
    from gpis_grasp.demo import write_outputs
    from gpis_grasp.grasp import run_exploration, run_grasp

    cfg = _config(params, base_seed, capture=True)
    result = run_grasp(cfg) if params.get("grasp") else run_exploration(cfg)
    title = f"{params['object']}: {params['touches']} {params['strategy']} touches" + (
        ", then the grasp" if params.get("grasp") else ""
    )
    return write_outputs(result, out, title)


def add_arguments(p: argparse.ArgumentParser) -> None:
    from gpis_grasp.explore import STRATEGIES

    p.add_argument("--out", type=Path, default=Path("out/explore"), help="output directory")
    p.add_argument(
        "--objects",
        default=",".join(OBJECT_NAMES),
        help=f"comma-separated subset of {', '.join(OBJECT_NAMES)}",
    )
    p.add_argument(
        "--meshes",
        action="store_true",
        help="explore the mesh objects of grasp-experiment --meshes instead of --objects",
    )
    p.add_argument(
        "--strategies",
        default="active,random",
        help=f"comma-separated strategies of {', '.join(STRATEGIES)}",
    )
    p.add_argument("--touches", type=int, default=8, metavar="K", help="touch cycles per run")
    p.add_argument(
        "--seeds", type=int, default=10, metavar="S", help="runs per object and strategy"
    )
    p.add_argument(
        "--grasp", action="store_true", help="grasp the object after exploring (grasps.csv)"
    )
    p.add_argument("--no-replay", action="store_true", help="skip replay/ (one run again)")
    p.add_argument("--seed", type=int, default=2018, help="base seed of placements and noise")
    add_cluster_arguments(p, "keep the finished runs in OUT/results.jsonl and run only the rest")


def _names(option: str, text: str, allowed: tuple[str, ...]) -> tuple[str, ...]:
    """The comma-separated names of an option, each one of allowed (SystemExit otherwise)."""
    names = tuple(n for n in text.split(",") if n)
    unknown = [n for n in names if n not in allowed]
    if unknown or not names:
        raise SystemExit(
            f"{option}: unknown {', '.join(unknown) or '(none given)'}; "
            f"expected some of {', '.join(allowed)}"
        )
    return names


def run(args: argparse.Namespace) -> int:
    from gpis_grasp.explore import STRATEGIES

    if args.touches < 0:
        raise SystemExit(f"--touches must be >= 0, got {args.touches}")
    if args.seeds < 1:
        raise SystemExit(f"--seeds must be >= 1, got {args.seeds}")
    strategies = _names("--strategies", args.strategies, tuple(STRATEGIES))
    if args.meshes:
        from gpis_grasp.experiments.grasp_experiment import mesh_objects

        args.out.mkdir(parents=True, exist_ok=True)
        mesh_dir = str((args.out / "meshes").resolve())
        objects = tuple(mesh_objects(Path(mesh_dir)))
    else:
        mesh_dir = None
        objects = _names("--objects", args.objects, OBJECT_NAMES)
    args.out.mkdir(parents=True, exist_ok=True)
    tasks = make_tasks(strategies, objects, args.seeds, args.touches, args.grasp, mesh_dir)
    stored = run_tasks(
        exploration_task,
        tasks,
        args.out / "results.jsonl",
        args.seed,
        meta={
            "experiment": "exploration",
            "touches": args.touches,
            "grasp": args.grasp,
            "meshes": args.meshes,
        },
        workers=args.workers,
        scheduler=args.scheduler,
        resume=args.resume,
        desc="explorations",
    )
    records = [padded(row, args.touches) for rec in stored for row in rec["rows"]]
    write_csvs(records, args.out)
    table = summarise(records)
    (args.out / "table.json").write_text(json.dumps(table, indent=2))
    md = format_table(table)
    (args.out / "table.md").write_text(md + "\n")
    figure(records, args.out / "exploration.png")
    if not args.no_replay:
        write_replay(tasks[0].params, args.seed, args.out / "replay")
    print(md)
    return 0
