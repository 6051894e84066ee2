"""Soak: many simulated grasps in one process, watching memory and throughput.

Runs ``--grasps`` grasps (default 200) one after another in this process, each with an object,
a mode, a table placement and a sensor-noise seed drawn from one fixed seed (``--seed``), and
every ``--every`` grasps prints, after a garbage collection:

- the resident set size, and the same after glibc's malloc_trim(0) has handed free heap pages back;
- the C/C++ heap in use (glibc's mallinfo2: bytes allocated by malloc, numpy's arrays, Bullet,
  the GP's matrices) and the number of live Python memory blocks (sys.getallocatedblocks());
- grasps per minute, overall and over the last reports' grasps, the successes, the largest GPIS.

The run exits with status 1 when, at any report after the first ``--warmup`` grasps (default 20),
memory exceeds its value after those grasps by more than ``--tolerance`` (default 5%). What counts
as memory is ``--check``: ``all`` (the default where glibc provides mallinfo2 and malloc_trim)
checks the trimmed resident set, the heap in use and the Python blocks; ``heap`` the last two, the
memory a leak would grow; ``rss`` the trimmed resident set alone. The untrimmed resident set is
printed but not checked: it swings by the freed pages the allocator has not yet handed back.

Run: ``python bench/soak.py`` (about 8 minutes on one loaded core), ``python bench/soak.py
--grasps 50 --every 5``.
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
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from gpis_grasp.grasp import MODES, GraspConfig, RecordConfig, run_grasp  # noqa: E402
from gpis_grasp.objects import OBJECTS  # noqa: E402
from gpis_grasp.scene import Placement  # noqa: E402

#: The placement ranges of experiment B's grid (gpis_grasp.scene.placement_grid), yaw in [0, pi/2).
X_RANGE = (0.42, 0.58)
Y_RANGE = (-0.12, 0.12)
MB = 1.0 / (1 << 20)


def resident_bytes() -> int:
    """This process's current resident set size: /proc/self/statm where there is one, else the
    peak from getrusage (kilobytes on Linux)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except OSError:
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


class _MallInfo2(ctypes.Structure):
    _fields_ = [
        (name, ctypes.c_size_t)
        for name in (
            "arena",
            "ordblks",
            "smblks",
            "hblks",
            "hblkhd",
            "usmblks",
            "fsmblks",
            "uordblks",
            "fordblks",
            "keepcost",
        )
    ]


def _glibc() -> Any | None:
    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name) if name else None
        if libc is None or not hasattr(libc, "malloc_trim") or not hasattr(libc, "mallinfo2"):
            return None
    except OSError:
        return None
    libc.mallinfo2.restype = _MallInfo2
    return libc


class MemoryProbe:
    """Readings of this process's memory; heap figures where glibc (>= 2.33) provides them."""

    def __init__(self) -> None:
        self._libc = _glibc()

    @property
    def has_heap(self) -> bool:
        return self._libc is not None

    def read(self) -> dict[str, float]:
        """rss and trimmed (MB), heap (MB in use by malloc) and blocks (live Python blocks)."""
        gc.collect()
        out = {"rss": resident_bytes() * MB, "blocks": float(sys.getallocatedblocks())}
        if self._libc is not None:
            self._libc.malloc_trim(0)
            m = self._libc.mallinfo2()
            out["heap"] = (m.uordblks + m.hblkhd) * MB
        out["trimmed"] = resident_bytes() * MB
        return out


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
                # as experiment B: no shape metric while the grasp runs
                record=RecordConfig(metric_every=1e9),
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
        help="allowed growth of memory over the reference (default 0.05: 5%%)",
    )
    p.add_argument(
        "--check",
        choices=("all", "heap", "rss"),
        default=None,
        help="memory checked: trimmed RSS, heap in use and Python blocks (all, the default with "
        "glibc), the last two (heap), or trimmed RSS alone (rss)",
    )
    args = p.parse_args(argv)
    if args.grasps < 1 or args.every < 1 or args.warmup < 1:
        p.error("--grasps, --every and --warmup must be >= 1")
    if not (math.isfinite(args.tolerance) and args.tolerance >= 0):
        p.error("--tolerance must be finite and >= 0")
    probe = MemoryProbe()
    check = args.check or ("all" if probe.has_heap else "rss")
    if check != "rss" and not probe.has_heap:
        p.error(f"--check {check} needs glibc's mallinfo2 and malloc_trim")
    keys = {"all": ("trimmed", "heap", "blocks"), "heap": ("heap", "blocks"), "rss": ("trimmed",)}[
        check
    ]

    configs = grasp_configs(args.grasps, args.seed)
    print(
        f"soak: {args.grasps} grasps, seed {args.seed}; resident memory at start "
        f"{resident_bytes() * MB:.1f} MB; checking {', '.join(keys)}"
    )
    print(
        f"{'grasps':>7} {'RSS MB':>8} {'trimmed':>8} {'heap MB':>8} {'Py blocks':>10} "
        f"{'grasps/min':>11} {'(last)':>8} {'successes':>10} {'largest GPIS':>13}"
    )
    reference: dict[str, float] = {}
    worst: dict[str, float] = {}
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
        m = probe.read()
        if i == args.warmup:
            reference = m
        elif i > args.warmup:
            worst = {k: max(worst.get(k, 0.0), v) for k, v in m.items()}
        if report:
            now = time.perf_counter()
            rate = 60.0 * i / (now - t0)
            last = 60.0 * (i - i_last) / (now - t_last)
            t_last, i_last = now, i
            heap = f"{m['heap']:8.1f}" if "heap" in m else f"{'-':>8}"
            print(
                f"{i:7d} {m['rss']:8.1f} {m['trimmed']:8.1f} {heap} {int(m['blocks']):10d} "
                f"{rate:11.1f} {last:8.1f} {successes:10d} {largest_gp:13d}",
                flush=True,
            )
    elapsed = time.perf_counter() - t0
    print(
        f"{args.grasps} grasps in {elapsed / 60:.1f} min ({60 * args.grasps / elapsed:.1f} "
        f"grasps/min), {successes} successes"
    )
    if not reference or not worst:
        print(f"fewer than {args.warmup + 1} grasps: no memory check")
        return 0
    failed = False
    for k in ("rss", "trimmed", "heap", "blocks"):
        if k not in reference:
            continue
        growth = worst[k] / reference[k] - 1.0
        checked = k in keys
        bad = checked and growth > args.tolerance
        failed |= bad
        unit = "" if k == "blocks" else " MB"
        verdict = ("FAIL" if bad else "ok") if checked else "(not checked)"
        print(
            f"{k:>8}: after {args.warmup} grasps {reference[k]:.1f}{unit}, largest later "
            f"{worst[k]:.1f}{unit}: {100 * growth:+.1f}% (limit {100 * args.tolerance:.0f}%) "
            f"{verdict}"
        )
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
