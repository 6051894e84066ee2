"""Touch selection's wall time on an estimate of N observations: the candidates (marching cubes
of the estimate's zero set) and each strategy's choice among them, against the random choice
(no variance) in the same run.

    python bench/bench_explore.py [--observations 500] [--repeat 7]

The estimate: a GPIS (squared exponential, length scale 3 cm) about a sphere of radius 4 cm,
conditioned on N points of its surface, as the exploration's uncertainty model is after a stereo
view (a few hundred points) and some touches. Prints the median over repeats.
"""

from __future__ import annotations

import argparse
import statistics
import time

import gpis_grasp as gg
import numpy as np
from gpis_grasp.explore import make_strategy, surface_candidates
from threadpoolctl import threadpool_limits


def estimate(n: int, rng: np.random.Generator) -> gg.GPIS:
    gp = gg.GPIS(gg.SquaredExponential(0.03, 0.03), prior_mean=gg.SpherePotential([0, 0, 0], 0.04))
    d = rng.normal(size=(n, 3))
    gp.add(0.04 * d / np.linalg.norm(d, axis=1, keepdims=True), value_noise=1e-4)
    return gp


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--observations", type=int, default=500)
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--resolution", type=int, default=24)
    ap.add_argument("--candidates", type=int, default=300)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    gp = estimate(args.observations, rng)
    box = np.array([[-0.06] * 3, [0.06] * 3])
    times: dict[str, list[float]] = {"candidates": []}
    names = ("random", "active", "expected-reduction")
    for name in names:
        times[name] = []
    with threadpool_limits(limits=1):  # as the grasp loop runs
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            cands = surface_candidates(gp, box, args.resolution, max_count=args.candidates, rng=rng)
            times["candidates"].append(time.perf_counter() - t0)
            for name in names:
                s = make_strategy(name)
                t0 = time.perf_counter()
                s.select(gp, cands, rng)
                times[name].append(time.perf_counter() - t0)
    med = {k: statistics.median(v) for k, v in times.items()}
    print(f"estimate: {gp.num_observations} observations, {len(cands)} candidates")
    print(f"{'step':22s} {'ms (median)':>12s} {'x random':>9s}")
    for k in ("candidates", *names):
        print(f"{k:22s} {1000 * med[k]:12.1f} {med[k] / med['random']:9.1f}")
    for name in ("active", "expected-reduction"):
        total = med["candidates"] + med[name]
        print(f"selection with {name}: {1000 * total:.1f} ms (candidates + choice)")


if __name__ == "__main__":
    main()
