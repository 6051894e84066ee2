"""Kinematic reach-and-grasp rollouts (Algorithm 1, q <- q_next, no physics) over the table grid.

For the ball, the can and the box at every ``placement_grid()`` placement, with the analytic
potential and with a GPIS fitted to noisy surface points, runs 6 s at 100 Hz from the home posture
and checks ``controller.grasp_criteria``. Prints the success table; ``--figures DIR`` writes the
rollout figures (f, precisions, palm speed) of the default placement.

    python -m gpis_grasp.experiments.kinematic_grasp [--points 100] [--figures out/]
    gpis-grasp kinematic-grasp ...
"""

from __future__ import annotations

import argparse
import inspect
import math
import sys
import textwrap
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gpis_grasp.controller import grasp_criteria, rollout
from gpis_grasp.objects import OBJECTS
from gpis_grasp.robot import Robot, load_default_robot
from gpis_grasp.scene import DEFAULT_PLACEMENT, Placement, placement_grid
from gpis_grasp.shapes import fitted_gpis

__all__ = ["add_arguments", "run", "run_case", "run_grid"]


def run_case(
    robot: Robot,
    obj: str,
    placement: Placement,
    model: str = "analytic",
    points: int = 100,
    steps: int = 600,
    seed: int = 1058390,
    **gains: Any,
) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """One rollout: returns (criteria with 'tip_distance_mm', the analytic potential's smooth
    distance of each final tip to the true surface, within a few % of the Euclidean one, log)."""
    spec = OBJECTS[obj]
    truth = spec.potential(placement)
    if model == "analytic":
        potential = truth
    elif model == "gpis":
        potential = fitted_gpis(spec, placement, count=points, rng=np.random.default_rng(seed))
    else:
        raise ValueError(f"model is {model!r}, expected 'analytic' or 'gpis'")
    log = rollout(robot, potential, steps=steps, **gains)
    crit = grasp_criteria(robot, log)
    # Distance of the final tips to the true surface (for the GPIS: f ~ 0 is not d ~ 0 inside).
    tips = np.asarray(log["points"])[-1, 1:4]
    crit["tip_distance_mm"] = 1e3 * np.asarray(truth.distances(tips))
    return crit, log


def run_grid(
    robot: Robot, models: Sequence[str] = ("analytic", "gpis"), points: int = 100, **gains: Any
) -> list[dict[str, Any]]:
    """Every object x placement x model; one row per rollout."""
    rows = []
    for obj in OBJECTS:
        for pl in placement_grid():
            for model in models:
                crit, _ = run_case(robot, obj, pl, model, points, **gains)
                rows.append({"object": obj, "placement": pl, "model": model, **crit})
    return rows


def _criterion_default(name: str) -> float:
    return inspect.signature(grasp_criteria).parameters[name].default


def format_table(rows: Sequence[dict[str, Any]]) -> str:
    """One line per rollout, a total per model and a legend of the columns."""
    head = (
        f"{'object':6s} {'model':8s} {'x':>5s} {'y':>6s}  {'ok':3s} {'max|f_tip|':>10s} "
        f"{'opposition':>10s} {'tip d (mm)':>18s} {'t_grasp':>7s}  notes"
    )
    lines = [head, "-" * len(head)]
    for r in rows:
        notes = [k for k in ("finite", "in_limits", "above_table") if not r[k]]
        if not r["tips_on_surface"]:
            notes.append("tips off surface")
        if not r["opposed"]:
            notes.append("not opposed")
        d = " ".join(f"{v:+5.1f}" for v in r["tip_distance_mm"])
        t_grasp = (
            f"{r['time_to_grasp']:7.2f}" if math.isfinite(r["time_to_grasp"]) else f"{'-':>7s}"
        )
        lines.append(
            f"{r['object']:6s} {r['model']:8s} {r['placement'].x:5.2f} {r['placement'].y:+6.2f}  "
            f"{'yes' if r['success'] else 'NO':3s} {np.abs(r['final_tip_f']).max():10.4f} "
            f"{r['final_opposition']:10.3f} {d:>18s} {t_grasp}  {', '.join(notes)}"
        )
    for model in sorted({r["model"] for r in rows}):
        sel = [r for r in rows if r["model"] == model]
        lines.append(f"{model}: {sum(r['success'] for r in sel)} / {len(sel)} grasped")
    tip_tol = _criterion_default("tip_tolerance")
    opp_tol = _criterion_default("opposition_tolerance")
    legend = [
        "model: analytic = the object's exact potential, gpis = a GPIS fitted to noisy surface "
        "points; x, y: placement (m)",
        f"ok: grasped at the end (every tip |f| < {tip_tol:g}, opposition < {opp_tol:g}, all "
        "finite, joints in limits, nothing below the table top)",
        "max|f_tip|: largest |f| of the three fingertips at the last step (potential units)",
        "opposition: |sum of the three fingertip normals| at the last step (the paper's y_o; "
        "0: the fingers oppose)",
        "tip d (mm): signed distance of finger 1, finger 2 and thumb tip to the true surface "
        "(negative: inside)",
        "t_grasp: s from which the tip and opposition criteria hold to the end (-: never)",
        "notes: the criteria that failed",
    ]
    lines.append("")
    lines += [textwrap.fill(e, 100, subsequent_indent="    ") for e in legend]
    return "\n".join(lines)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--points", type=int, default=100, help="noisy surface points each GPIS is fitted to"
    )
    parser.add_argument(
        "--models",
        default="analytic,gpis",
        help="comma-separated potentials to roll out: analytic (the exact shape), gpis (a GPIS "
        "fitted to --points surface points)",
    )
    parser.add_argument(
        "--figures",
        type=Path,
        default=None,
        help="directory for the rollout figures (f, precisions, palm speed) of the default "
        "placement (default: no figures)",
    )


def run(args: argparse.Namespace) -> int:
    robot = load_default_robot()
    models = [m.strip() for m in args.models.split(",") if m.strip()]
    t0 = time.perf_counter()
    rows = run_grid(robot, models, args.points)
    print(format_table(rows))
    print(f"({len(rows)} rollouts of 600 steps in {time.perf_counter() - t0:.1f} s)")
    if args.figures is not None:
        from gpis_grasp.plots import plot_grasp_rollout

        args.figures.mkdir(parents=True, exist_ok=True)
        for obj in OBJECTS:
            for model in models:
                _, log = run_case(robot, obj, DEFAULT_PLACEMENT, model, args.points)
                path = args.figures / f"kinematic_grasp_{obj}_{model}.png"
                plot_grasp_rollout(log, f"{obj}, {model} potential, placement (0.50, 0.00)", path)
                print(f"wrote {path}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    from gpis_grasp.cli import HelpFormatter

    parser = argparse.ArgumentParser(
        description=__doc__.splitlines()[0], formatter_class=HelpFormatter
    )
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
