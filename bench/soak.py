"""Soak: many simulated grasps in one process, watching resident memory and throughput.

Runs ``--grasps`` grasps (default 200) one after another in this process, each with an object,
a mode, a table placement and a sensor-noise seed drawn from one fixed seed (``--seed``), and
prints the resident set size and the grasps per minute every ``--every`` grasps. Memory is
expected to rise while the first grasps warm caches and allocator pools and to stay flat after:
the run exits with status 1 when the resident set at any later report exceeds the one after
``--warmup`` grasps (default 20) by more than ``--tolerance`` (default 5%).

Run: ``python bench/soak.py`` (about 4-5 minutes on one core), ``python bench/soak.py --grasps 50``.
"""

from __future__ import annotations

import argparse
import gc
import math
import os
import resource
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from gpis_grasp.grasp import MODES, GraspConfig, RecordConfig, run_grasp  # noqa: E402
from gpis_grasp.objects import OBJECTS  # noqa: E402
from gpis_grasp.scene import Placement  # noqa: E402

#: The placement ranges of experiment B's grid (gpis_grasp.scene.placement_grid), yaw in [0, pi/2).
X_RANGE = (0.42, 0.58)
Y_RANGE = (-0.12, 0.12)


def resident_bytes() -> int:
    """This process's current resident set size: /proc/self/statm where there is one, else the
    peak from getrusage (kilobytes on Linux)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except OSError:
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def grasp_configs(count: int, seed: int) -> list[GraspConfig]:
    """count grasps with object, mode, placement and noise seed drawn from one generator."""
    rng = np.random.default_rng(seed)
    objects = sorted(OBJECTS)
    configs = []
    for _ in range(count):
        configs.append(
            GraspConfig(
                obj=objects[int(rng.integers(len(objects)))],
                placement=Placement(
                    float(rng.uniform(*X_RANGE)),
                    float(rng.uniform(*Y_RANGE)),
                    float(rng.uniform(0.0, 0.5 * math.pi)),
                ),
                mode=MODES[int(rng.integers(len(MODES)))],
                seed=int(rng.integers(2**31)),
                record=RecordConfig(metric_every=1e9),  # as experiment B: no shape metric in the loop
            )
        )
    return configs


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--grasps", type=int, default=200, help="grasps to run (default 200)")
    p.add_argument("--seed", type=int, default=1058390, help="seed of the grasps drawn")
    p.add_argument("--every", type=int, default=10, help="grasps between reports (default 10)")
    p.add_argument(
        "--warmup", type=int, default=20, help="grasps before the memory reference (default 20)"
    )
    p.add_argument(
        "--tolerance",
        type=float,
        default=0.05,
        help="allowed growth of resident memory over the reference (default 0.05: 5%%)",
    )
    args = p.parse_args(argv)
    if args.grasps < 1 or args.every < 1 or args.warmup < 0:
        p.error("--grasps and --every must be >= 1 and --warmup >= 0")
    if not (math.isfinite(args.tolerance) and args.tolerance >= 0):
        p.error("--tolerance must be finite and >= 0")

    configs = grasp_configs(args.grasps, args.seed)
    mb = 1.0 / (1 << 20)
    rss0 = resident_bytes()
    print(f"soak: {args.grasps} grasps, seed {args.seed}; resident memory at start {rss0 * mb:.1f} MB")
    print(f"{'grasps':>7} {'RSS MB':>8} {'grasps/min':>11} {'(last)':>8} {'successes':>10}")
    reference: int | None = rss0 if args.warmup == 0 else None
    worst = 0
    successes = 0
    t0 = time.perf_counter()
    t_last = t0
    for i, cfg in enumerate(configs, start=1):
        successes += bool(run_grasp(cfg).summary["success"])
        report = i % args.every == 0 or i == args.grasps
        if not (report or i == args.warmup):
            continue
        gc.collect()
        rss = resident_bytes()
        if i == args.warmup:
            reference = rss
        elif reference is not None and i > args.warmup:
            worst = max(worst, rss)
        if report:
            now = time.perf_counter()
            done = i - (i - 1) // args.every * args.every if i == args.grasps else args.every
            rate = 60.0 * i / (now - t0)
            last = 60.0 * done / (now - t_last)
            t_last = now
            print(f"{i:7d} {rss * mb:8.1f} {rate:11.1f} {last:8.1f} {successes:10d}")
    elapsed = time.perf_counter() - t0
    print(
        f"{args.grasps} grasps in {elapsed / 60:.1f} min ({60 * args.grasps / elapsed:.1f} "
        f"grasps/min), {successes} successes"
    )
    if reference is None or worst == 0:
        print(f"fewer than {args.warmup + 1} grasps: no memory check")
        return 0
    growth = worst / reference - 1.0
    verdict = "ok" if growth <= args.tolerance else "FAIL"
    print(
        f"memory after {args.warmup} grasps {reference * mb:.1f} MB, largest later "
        f"{worst * mb:.1f} MB: {100 * growth:+.1f}% (limit {100 * args.tolerance:.0f}%) {verdict}"
    )
    return 0 if growth <= args.tolerance else 1


if __name__ == "__main__":
    sys.exit(main())
