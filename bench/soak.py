"""Soak: many simulated grasps in one process, watching resident memory and throughput.

Runs ``--grasps`` grasps (default 200) one after another in this process, each with an object,
a mode, a table placement and a sensor-noise seed drawn from one fixed seed (``--seed``), and
prints the resident set size and the grasps per minute every ``--every`` grasps. Memory is
expected to rise while the first grasps warm caches and allocator pools and to stay flat after:
the run exits with status 1 when the resident set at any later report exceeds the one after
``--warmup`` grasps (default 20) by more than ``--tolerance`` (default 5%). Before each reading
the garbage collector runs and, on glibc, malloc_trim(0) hands freed heap pages back, so the
check reads memory in use rather than the allocator's high-water mark; both are printed.

Run: ``python bench/soak.py`` (about 4-5 minutes on one core), ``python bench/soak.py --grasps 50``.
"""

from __future__ import annotations

import argparse
import ctypes
import ctypes.util
import gc
import math
import os
import resource
import sys
import time
from typing import Callable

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


def _malloc_trim() -> Callable[[], None] | None:
    """glibc's malloc_trim(0), or None elsewhere."""
    name = ctypes.util.find_library("c")
    try:
        trim = ctypes.CDLL(name).malloc_trim if name else None
    except (OSError, AttributeError):
        return None
    return None if trim is None else lambda: trim(0)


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
    if args.grasps < 1 or args.every < 1 or args.warmup < 1:
        p.error("--grasps, --every and --warmup must be >= 1")
    if not (math.isfinite(args.tolerance) and args.tolerance >= 0):
        p.error("--tolerance must be finite and >= 0")

    configs = grasp_configs(args.grasps, args.seed)
    trim = _malloc_trim()
    mb = 1.0 / (1 << 20)
    print(
        f"soak: {args.grasps} grasps, seed {args.seed}; resident memory at start "
        f"{resident_bytes() * mb:.1f} MB"
    )
    # Freed heap pages stay resident until the allocator returns them (glibc keeps the peak of
    # the largest Gram matrix so far): with malloc_trim the check reads the memory still in use.
    checked = "after trim" if trim else "RSS"
    print(
        f"{'grasps':>7} {'RSS MB':>8} {'trimmed':>8} {'grasps/min':>11} {'(last)':>8} "
        f"{'successes':>10} {'largest GPIS':>13}"
    )
    reference: int | None = None
    worst = 0
    successes = 0
    largest_gp = 0  # observations in the largest GPIS so far
    t0 = time.perf_counter()
    t_last, i_last = t0, 0
    for i, cfg in enumerate(configs, start=1):
        summary = run_grasp(cfg).summary
        successes += bool(summary["success"])
        largest_gp = max(largest_gp, int(summary.get("gpis_size") or 0))
        report = i % args.every == 0 or i == args.grasps
        if not (report or i == args.warmup):
            continue
        gc.collect()
        rss = resident_bytes()
        if trim:
            trim()
        live = resident_bytes()
        if i == args.warmup:
            reference = live
        elif i > args.warmup:
            worst = max(worst, live)
        if report:
            now = time.perf_counter()
            rate = 60.0 * i / (now - t0)
            last = 60.0 * (i - i_last) / (now - t_last)
            t_last, i_last = now, i
            trimmed = f"{live * mb:8.1f}" if trim else f"{'-':>8}"
            print(
                f"{i:7d} {rss * mb:8.1f} {trimmed} {rate:11.1f} {last:8.1f} {successes:10d} "
                f"{largest_gp:13d}"
            )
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
        f"memory ({checked}) after {args.warmup} grasps {reference * mb:.1f} MB, largest later "
        f"{worst * mb:.1f} MB: {100 * growth:+.1f}% (limit {100 * args.tolerance:.0f}%) {verdict}"
    )
    return 0 if growth <= args.tolerance else 1

if __name__ == "__main__":
    sys.exit(main())
