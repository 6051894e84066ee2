"""GPIS benchmark, in one process: the C++ core against a plain numpy/scipy implementation of the
same math; the fit against LAPACK's Cholesky of the same matrix; and a mixed-precision solve
(float32 Cholesky as a preconditioner, conjugate gradients in double) against the double one. On
surface points with normals of a 3D object (N points, 4N unknowns).

Run: python bench/bench_gpis.py [--sizes 100 500 1000 2000] [--sections numpy cholesky mixed]
Prints times and ratios measured in the same run; checks that the compared results agree.
"""

from __future__ import annotations

import argparse
import mmap
import sys
import time
from pathlib import Path

import numpy as np
from scipy.linalg import blas, lapack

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


class Timer:
    """Best wall and process CPU time over the `with` blocks it timed."""

    def __init__(self) -> None:
        self.wall = self.cpu = np.inf

    def __enter__(self) -> Timer:
        self._wall, self._cpu = time.perf_counter(), time.process_time()
        return self

    def __exit__(self, *exc: object) -> None:
        self.wall = min(self.wall, time.perf_counter() - self._wall)
        self.cpu = min(self.cpu, time.process_time() - self._cpu)


def settle() -> None:
    """Lets the other BLAS's threads go to sleep. The core's OpenBLAS and scipy's are separate
    libraries with a thread pool each; a pool keeps spinning for about 0.1 s after a call, and on a
    machine with few cores a call into the other library meanwhile runs several times slower."""
    time.sleep(0.3)


def fresh_mapping(nbytes: int) -> tuple[mmap.mmap, int]:
    """Fresh memory for nbytes mapped as the GP maps a factor storage: 2 MiB aligned and advised
    to transparent huge pages. Returns the mapping and the offset of the aligned start in it."""
    huge = 2 << 20
    mem = mmap.mmap(-1, nbytes + huge, flags=mmap.MAP_PRIVATE | mmap.MAP_ANONYMOUS)
    start = -np.frombuffer(mem, dtype=np.uint8, count=1).ctypes.data % huge
    if hasattr(mmap, "MADV_HUGEPAGE"):
        mem.madvise(mmap.MADV_HUGEPAGE, start, nbytes // mmap.PAGESIZE * mmap.PAGESIZE)
    return mem, start


def fresh_cholesky(K: np.ndarray) -> tuple[mmap.mmap, np.ndarray]:
    """dpotrf of a copy of K in fresh memory (fresh_mapping): what a first factorisation of the
    matrix in a process does (scipy's cho_factor copies too). Returns the mapping and the factor,
    to be freed after the timing."""
    mem, start = fresh_mapping(K.nbytes)
    A = np.ndarray(K.shape, dtype=np.float64, buffer=mem, offset=start, order="F")
    A[...] = K
    _core._cholesky_lower_inplace(A)
    return mem, A


def fault_in(unknowns: int) -> mmap.mmap:
    """A fresh mapping of the fit's factor storage (fresh_mapping; unknowns plus the headroom for
    incremental adds, max(64, unknowns / 4), squared) with one byte written in each 4 KiB page of
    what the fit's lower triangle spans (its first unknowns columns): the pages a first fit
    faults in, and the kernel zeroes, before it can factorise. Returns the mapping, to be freed
    after the timing."""
    cap = unknowns + max(64, unknowns // 4)
    mem, start = fresh_mapping(8 * cap * cap)
    buf = np.frombuffer(mem, dtype=np.uint8)
    span = 8 * ((unknowns - 1) * cap + unknowns)
    buf[start : start + span : mmap.PAGESIZE] = 1
    del buf
    return mem


def gram_matrix(kern, x: np.ndarray) -> np.ndarray:
    """The GP's noisy Gram matrix of points x with normals, Fortran-ordered: what the fit builds."""
    K = kern.joint_covariance(x, True)
    K[np.diag_indices_from(K)] += np.tile(np.r_[VALUE_NOISE, np.full(3, GRADIENT_NOISE)], len(x))
    return np.asfortranarray(K)


def targets(nrm: np.ndarray, bias: float = 1.0) -> np.ndarray:
    """y - m(X) per unknown for surface points (value 0) with normals under a constant prior."""
    return np.concatenate([np.full((len(nrm), 1), -bias), nrm], axis=1).ravel()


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


def numpy_section(args: argparse.Namespace, rng: np.random.Generator) -> None:
    """The core against NumpyGPIS: fit, mean and gradient, variance, one incremental add."""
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


def cholesky_section(sizes: list[int], rng: np.random.Generator, repeat: int) -> None:
    """The fit against dpotrf of its own Gram matrix in place, on memory already written: the
    factorisation alone, which the fit (assembly, factorisation, two triangular solves) cannot go
    below. The fit three times: into fresh memory (the first fit of a process, which faults in
    every page it writes), advised to transparent huge pages as the GP maps it and, the baseline
    for that choice, on 4 KiB pages; and into the storage a freed GP of the same size left (any
    later fit of a factor of 32 MiB or more). Then a refit of the same GP (set_hyperparameters,
    as fit_hyperparameters() calls it, here to the same hyperparameters, so the same matrix) in
    the storage it holds. And the fresh fit's baseline in its own memory state: dpotrf of a copy
    of the matrix in fresh memory (fresh_cholesky). Last, the fit into recycled storage with the
    Gram matrix assembled from the kernel's scalar radial functions, as small factors are: the
    vectorised assembly's baseline. And the fresh fit's floor: faulting in fresh memory the
    pages its factor spans, alone (fault_in). `repeat` rounds, each the eight in turn
    (interleaved, so that a change of the machine's load hits them all); the ratios are the
    medians over the rounds of each / its baseline within a round, with quartiles, in wall and in
    process CPU time (all threads, which a machine busy with other work disturbs less). The fits
    and the factorisation start after settle(): OpenBLAS's worker keeps spinning for about 0.1 s
    after a call and would take a core from the fit's assembly, which a fit meets only right
    after other BLAS work, and a worker still spinning starts a factorisation sooner than one
    asleep, so both start with it asleep.
    The refit runs right after the factorisation, the worker spinning, as in the hyperparameter
    search. The GPs are freed outside the timings, as the factorised matrix is."""
    print(f"fit and refit / Cholesky of the same matrix alone (dpotrf in place, {repeat} rounds):")
    for n in sizes:
        x, nrm = surface(n, rng)
        kern = gg.SquaredExponential(LENGTH_SCALE)
        K = gram_matrix(kern, x)
        # Each row: its name, its column and its baseline's (dpotrf in place, or into fresh memory).
        rows = [
            ("fit, fresh memory", 0, 2),
            ("  on 4 KiB pages", 4, 2),
            ("fit, recycled storage", 1, 2),
            ("refit in place", 3, 2),
            ("fit, fresh memory", 0, 5),
            ("fit, recycled, scalar kernel", 6, 2),
            ("vectorised / scalar kernel", 1, 6),
            ("fault-in of its pages alone", 7, 2),
        ]
        # (fresh fit, recycled fit, dpotrf, refit, fresh 4 KiB, fresh dpotrf, recycled fit with
        # the scalar kernel, the fresh fit's fault-in alone) per round
        wall, cpu = [], []

        def fit(timer: Timer) -> gg.GPIS:
            settle()
            with timer:
                return gg.GPIS(kern).add(
                    x, normals=nrm, value_noise=VALUE_NOISE, gradient_noise=GRADIENT_NOISE
                )

        for _ in range(repeat):
            timers = [Timer() for _ in range(8)]
            gg.release_recycled_memory()
            _core._set_huge_page_storage(False)
            fit(timers[4])
            gg.release_recycled_memory()
            settle()
            with timers[7]:  # in the memory state the fresh fit meets, which follows
                held = fault_in(4 * n)
            del held
            _core._set_huge_page_storage(True)
            fit(timers[0])
            gp = fit(timers[1])  # into the storage the last one left
            A = np.array(K, order="F")
            settle()
            with timers[2]:
                _core._cholesky_lower_inplace(A)
            settle()
            with timers[5]:
                held = fresh_cholesky(K)
            del held
            h = gp.hyperparameters
            with timers[3]:
                gp.set_hyperparameters(h)
            del gp, A
            _core._set_vector_radial_assembly(False)
            fit(timers[6])  # into the storage the last one left, freed after its timing
            _core._set_vector_radial_assembly(True)
            wall.append([t.wall for t in timers])
            cpu.append([t.cpu for t in timers])
        w, c = np.array(wall), np.array(cpu)
        dpotrf = 1e3 * np.median(w[:, 2])
        print(
            f"  N = {n:4d} ({4 * n} unknowns): dpotrf {dpotrf:7.1f} ms, into fresh memory "
            f"(a copy of the matrix, then dpotrf) {1e3 * np.median(w[:, 5]):.1f} ms (medians)"
        )
        for name, col, base in rows:
            rw, rc = w[:, col] / w[:, base], c[:, col] / c[:, base]
            q = np.percentile(rw, [25, 50, 75])
            over = {2: "dpotrf", 5: "fresh dpotrf", 6: "scalar"}[base]
            print(
                f"    {name:<28} {1e3 * np.median(w[:, col]):7.1f} ms; / {over} {q[1]:.3f} "
                f"(quartiles {q[0]:.3f}-{q[2]:.3f}; CPU time {np.median(rc):.3f})",
                flush=True,
            )
    gg.release_recycled_memory()


def pcg(K: np.ndarray, R: np.ndarray, precondition, tol: np.ndarray, max_iter: int):
    """Conjugate gradients in double for K X = R (one independent CG per column of R), stopped per
    column at |R - K X| <= tol; returns X and the iterations taken."""
    X = np.zeros_like(R)
    res = R.copy()
    Z = precondition(res)
    P = Z.copy()
    rz = np.einsum("ij,ij->j", res, Z)
    for it in range(1, max_iter + 1):
        AP = blas.dsymm(1.0, K, P, lower=1)
        a = rz / np.einsum("ij,ij->j", P, AP)
        X += a * P
        res -= a * AP
        if np.all(np.linalg.norm(res, axis=0) <= tol):
            return X, it
        Z = precondition(res)
        rz_new = np.einsum("ij,ij->j", res, Z)
        P = Z + (rz_new / rz) * P
        rz = rz_new
    return X, max_iter


def mixed_section(sizes: list[int], rng: np.random.Generator, queries: int = 64) -> None:
    """Mixed precision against double, both through scipy's LAPACK: alpha = K^-1 r by dpotrf and
    dpotrs, against a float32 Cholesky of the equilibrated matrix (with the smallest diagonal
    shift, from 0 up in factors of 10, that lets it succeed) as the preconditioner of conjugate
    gradients in double, run until their residual is as small as the double solve's (equal
    accuracy); then the variance at random queries, from each factor and by the same CG."""
    print("mixed precision (float32 Cholesky + CG in double) against double, scipy's LAPACK:")
    for n in sizes:
        x, nrm = surface(n, rng)
        kern = gg.SquaredExponential(LENGTH_SCALE)
        K = gram_matrix(kern, x)
        r = targets(nrm)
        settle()
        A = np.array(K, order="F")
        t = time.perf_counter()
        L, _ = lapack.dpotrf(A, lower=1, clean=0, overwrite_a=1)
        alpha, _ = lapack.dpotrs(L, r, lower=1)
        t_double = time.perf_counter() - t
        rcond, _ = lapack.dpocon(L, np.abs(K).sum(axis=0).max(), uplo="L")
        res_double = np.linalg.norm(r - blas.dsymv(1.0, K, alpha, lower=1))

        # float32 factor of D^-1/2 K D^-1/2 (unit diagonal), D = diag(K): gradient and value
        # unknowns have prior variances 400 apart here.
        s = 1.0 / np.sqrt(np.diag(K))
        t_tries = 0.0
        for shift in [0.0] + [10.0**k for k in range(-7, 0)]:
            t = time.perf_counter()
            F = np.asfortranarray(K * s[:, None] * s[None, :], dtype=np.float32)
            F[np.diag_indices_from(F)] += np.float32(shift)
            F, info = lapack.spotrf(F, lower=1, clean=0, overwrite_a=1)
            t_float = time.perf_counter() - t
            t_tries += t_float
            if info == 0:
                break

        def precondition(V: np.ndarray) -> np.ndarray:
            W = (s[:, None] * V).astype(np.float32)
            return s[:, None] * lapack.spotrs(F, W, lower=1)[0].astype(np.float64)

        t = time.perf_counter()
        X, its = pcg(K, r[:, None], precondition, np.array([res_double]), 2000)
        t_cg = time.perf_counter() - t
        err = np.linalg.norm(X[:, 0] - alpha) / np.linalg.norm(alpha)
        print(
            f"  N = {n:4d}: K cond ~{1 / rcond:.0e}; double {1e3 * t_double:.0f} ms; float32 "
            f"Cholesky needs shift {shift:g} x diag, {1e3 * t_float:.0f} ms "
            f"({1e3 * t_tries:.0f} with the failed tries); CG {its} iterations "
            f"{1e3 * t_cg:.0f} ms; mixed / double {(t_float + t_cg) / t_double:.2f}; "
            f"|alpha_mixed - alpha| / |alpha| {err:.0e} (cond x 1e-16 ~{1e-16 / rcond:.0e})"
        )

        # The variance needs L^-1 k_* per query; from the float factor it is off by its rounding.
        Q = rng.uniform(-0.1, 0.1, size=(queries, 3))
        D = Q[:, None, :] - x[None, :, :]
        k, g1, _ = NumpyGPIS(LENGTH_SCALE)._radial(np.einsum("ijd,ijd->ij", D, D))
        Ks = np.concatenate([k[..., None], -g1[..., None] * D], axis=2).reshape(queries, -1).T
        t = time.perf_counter()
        V = blas.dtrsm(1.0, L, Ks, lower=1)
        var_double = kern.variance - np.einsum("ij,ij->j", V, V)
        t_var = time.perf_counter() - t
        Vf = blas.strsm(1.0, F, (s[:, None] * Ks).astype(np.float32), lower=1).astype(np.float64)
        var_float = kern.variance - np.einsum("ij,ij->j", Vf, Vf)
        res_cols = np.linalg.norm(
            Ks - blas.dsymm(1.0, K, lapack.dpotrs(L, Ks, lower=1)[0], lower=1), axis=0
        )
        t = time.perf_counter()
        Z, its_v = pcg(K, Ks, precondition, res_cols, 2000)
        var_cg = kern.variance - np.einsum("ij,ij->j", Ks, Z)
        t_var_cg = time.perf_counter() - t
        print(
            f"    variance at {queries} queries: from the float32 factor off by up to "
            f"{np.abs(var_float - var_double).max():.0e} (values up to {var_double.max():.2f}); "
            f"by CG {its_v} iterations {1e3 * t_var_cg:.0f} ms, off by "
            f"{np.abs(var_cg - var_double).max():.0e}, against {1e3 * t_var:.0f} ms from the "
            "double factor"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="+", default=[100, 500, 1000, 2000])
    ap.add_argument("--queries", type=int, default=10_000)
    ap.add_argument("--grid", type=int, default=64)
    ap.add_argument(
        "--sections",
        nargs="+",
        default=["numpy", "cholesky", "mixed"],
        choices=["numpy", "cholesky", "mixed"],
    )
    ap.add_argument("--cholesky-sizes", type=int, nargs="+", default=[500, 1000, 2000])
    ap.add_argument("--mixed-sizes", type=int, nargs="+", default=[500, 1000, 2000])
    ap.add_argument("--repeat", type=int, default=9, help="pairs per size (cholesky section)")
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

    # Each section draws its own points, the same whichever sections run.
    if "numpy" in args.sections:
        numpy_section(args, np.random.default_rng(1058390))
    if "cholesky" in args.sections:
        cholesky_section(args.cholesky_sizes, np.random.default_rng(1058391), args.repeat)
    if "mixed" in args.sections:
        mixed_section(args.mixed_sizes, np.random.default_rng(1058392))


if __name__ == "__main__":
    main()
