"""GPIS benchmark: the C++ core against a plain numpy/scipy implementation of the same math, in the
same process, on surface points with normals of a 3D object.

Run: python bench/bench_gpis.py [--sizes 100 500 1000 2000]
Prints times and ratios (numpy / ours); checks both agree numerically.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import gpis_grasp as gg  # noqa: E402
from gpis_grasp import _core  # noqa: E402
from numpy_gpis import NumpyGPIS  # noqa: E402

LENGTH_SCALE, VALUE_NOISE, GRADIENT_NOISE = 0.05, 1e-5, 1e-3


def best_of(fn, repeat: int = 3) -> float:
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def surface(n: int, rng: np.random.Generator):
    """Points and normals on a 12 x 8 x 6 cm superellipsoid (a rounded box), in metres."""
    a = np.array([0.06, 0.04, 0.03])
    p = rng.normal(size=(n, 3))
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    e = 4.0
    scale = np.sum(np.abs(p / a) ** e, axis=1) ** (-1.0 / e)
    x = p * scale[:, None]
    nrm = np.sign(x) * np.abs(x / a) ** (e - 1) / a
    return x, nrm / np.linalg.norm(nrm, axis=1, keepdims=True)


def row(name: str, ours: float, base: float, unit: str = "s") -> None:
    times = f"ours {ours:9.4f} {unit}   numpy {base:9.4f} {unit}"
    print(f"  {name:<34} {times}   ratio {base / ours:7.1f}x")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="+", default=[100, 500, 1000, 2000])
    ap.add_argument("--queries", type=int, default=10_000)
    ap.add_argument("--grid", type=int, default=64)
    args = ap.parse_args()
    rng = np.random.default_rng(1058390)

    # The machine's dense rate, measured now: numpy's dgemm on 4000 x 4000.
    A = rng.normal(size=(4000, 4000))
    B = rng.normal(size=(4000, 4000))
    t_gemm = best_of(lambda: A @ B, 2)
    gemm_rate = 2 * 4000**3 / t_gemm / 1e9
    S = A @ A.T + 4000 * np.eye(4000)
    t_chol = best_of(lambda: _core._cholesky_lower_inplace(np.asfortranarray(S)), 2)
    t_copy = best_of(lambda: np.asfortranarray(S), 2)
    chol_rate = 4000**3 / 3 / max(t_chol - t_copy, 1e-9) / 1e9
    print(
        f"numpy dgemm 4000^2: {gemm_rate:.1f} GFLOP/s; our Cholesky 4000^2: {chol_rate:.1f} "
        f"GFLOP/s = {100 * chol_rate / gemm_rate:.0f}% of dgemm"
    )
    A = B = S = None  # free 384 MB before the GP runs

    grid_axes = np.linspace(-0.1, 0.1, args.grid)
    grid = np.stack(np.meshgrid(grid_axes, grid_axes, grid_axes, indexing="ij"), -1).reshape(-1, 3)
    queries = rng.uniform(-0.1, 0.1, size=(args.queries, 3))
    for n in args.sizes:
        x, nrm = surface(n, rng)
        print(f"N = {n} points with normals ({4 * n} unknowns)")
        kern = gg.SquaredExponential(LENGTH_SCALE)

        def fit_ours():
            return gg.GPIS(kern).add(
                x, normals=nrm, value_noise=VALUE_NOISE, gradient_noise=GRADIENT_NOISE
            )

        def fit_numpy():
            return NumpyGPIS(LENGTH_SCALE).fit(x, nrm, VALUE_NOISE, GRADIENT_NOISE)

        t_ours = best_of(fit_ours, 2)
        t_np = best_of(fit_numpy, 2)
        row("fit", t_ours, t_np)
        gp, ref = fit_ours(), fit_numpy()

        pq = gp.predict(queries, variance=False)
        mq, gq = ref.mean_gradient(queries)
        err = max(np.abs(pq.mean - mq).max(), np.abs(pq.gradient - gq).max())
        row(
            f"mean+gradient, {args.queries} points",
            best_of(lambda: gp.predict(queries, variance=False)),
            best_of(lambda: ref.mean_gradient(queries), 1),
        )
        row(
            f"mean+gradient, {args.grid}^3 grid",
            best_of(lambda: gp.predict(grid, variance=False), 1),
            best_of(lambda: ref.mean_gradient(grid), 1),
        )
        vq = gp.predict(queries, gradient=False).variance
        err_v = np.abs(vq - ref.variance(queries)).max()
        row(
            f"variance, {args.queries} points",
            best_of(lambda: gp.predict(queries, gradient=False), 1),
            best_of(lambda: ref.variance(queries), 1),
        )
        print(f"  agreement: max |mean, gradient diff| {err:.1e}, max |variance diff| {err_v:.1e}")
        if err > 1e-6 or err_v > 1e-6:
            raise SystemExit("ours and numpy disagree")

        if n == 1000 or n == args.sizes[-1]:
            touch_x, touch_n = surface(1, rng)
            base = fit_ours()

            def one_touch():
                g = base.copy()
                t = time.perf_counter()
                g.add(
                    touch_x, normals=touch_n, value_noise=VALUE_NOISE, gradient_noise=GRADIENT_NOISE
                )
                return time.perf_counter() - t

            t_inc = min(one_touch() for _ in range(5))
            print(
                f"  one-touch incremental add at N={n}: {1e3 * t_inc:.2f} ms, refit "
                f"{1e3 * t_ours:.1f} ms: {t_ours / t_inc:.0f}x faster than a refit "
                f"({t_np / t_inc:.0f}x faster than the numpy fit)"
            )


if __name__ == "__main__":
    main()
