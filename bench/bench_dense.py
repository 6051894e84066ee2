"""Dense point clouds: SparseGPIS (local exact GPs, blended) against Open3D's screened Poisson
reconstruction and against the exact GPIS, on real scanned meshes from pybullet_data.

Sections (all by default, or --sections ...):
  quality    30 000 scanned points per object (first hits of rays from 32 viewpoints all
             round, the hit faces' normals; --ray-noise adds noise along the rays): fit_shape (its
             default method, SparseGPIS at this size) and its mean on a 48^3 grid against Poisson
             (depth 8) on the same points, in this run: times, volume IoU, ratios.
  hyperparameters  30 000 points per object: fit_shape's hyperparameter fit (warm start from
             100 points, numpy's and scipy's BLAS on one thread) against one fit on 300 points
             from the default start with those BLAS pools free, alternately, in this run: times,
             likelihood steps, log likelihood on the 300 points.
  scale      10^5 points in a child process: fit time and peak memory, one touch (a point with
             its normal) added to the estimate, one controller-style evaluation (value, gradient
             and Hessian at one point).
  accuracy   1000 and 2000 points: the sparse and the exact GP with the same prior mean and
             hyperparameters: IoU against the truth and |mean difference| at held-out true surface
             points, in units of the object's size.
  crossover  time to condition on N points (hyperparameters given) and predict a 48^3 grid, exact
             against sparse, for growing N.

Run: PYTHONPATH=python GPIS_GRASP_CORE_DIR=build-dev/gpis_grasp_core python bench/bench_dense.py
Needs open3d (Poisson), manifold3d and pybullet (the meshes), as bench_shapes.py does.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import resource
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_shapes as bs  # noqa: E402
import gpis_grasp as gg  # noqa: E402
from gpis_grasp.experiments.meshes import scan_surface  # noqa: E402

OBJECTS = ("bunny", "duck", "teddy")  #: scanned meshes of pybullet_data
RESOLUTION = 48
SEED = 2011
SCAN_VIEWS = 32  #: viewpoints of the scanned clouds


#: More report objects (pybullet_data meshes that bench_shapes.py does not use), sized 1 cm to
#: 1 m in turn and placed as bench_shapes places its objects.
EXTRA_OBJECTS = {
    "random_020": "random_urdfs/020/020.obj",
    "random_040": "random_urdfs/040/040.obj",
    "random_060": "random_urdfs/060/060.obj",
    "random_080": "random_urdfs/080/080.obj",
    "random_100": "random_urdfs/100/100.obj",
    "panda_link3": "franka_panda/meshes/collision/link3.obj",
    "concave_box": "toys/concave_box.obj",
    "shape_sorter": "toys/shape_sorter.obj",
    "soccerball": "soccerball.obj",
}


def _objects(names: tuple[str, ...] = OBJECTS) -> list[Any]:
    out = bs.build_objects(["tune", "report"], [n for n in names if n not in EXTRA_OBJECTS])
    if any(n in EXTRA_OBJECTS for n in names):
        import pybullet_data
        from gpis_grasp.experiments.meshes import load_mesh

        root = Path(pybullet_data.getDataPath())
        for k, (name, rel) in enumerate(EXTRA_OBJECTS.items()):
            if name in names:
                size = bs.SIZES[k % len(bs.SIZES)]
                mesh = bs._union_of_parts(load_mesh(root / rel))
                placed = bs._placed(mesh, size, bs.rng_for(1058390, "place", name))
                out.append(bs.ShapeObject(name, "report", placed, size, "package mesh"))
    return out


def _observe(obj: Any, n: int, seed: int = SEED) -> bs.Observations:
    """n area-uniform points with normals (every section but quality) and the noise bench_shapes
    tells the GPs for noiseless points."""
    rng = bs.rng_for(seed, "dense", obj.name, n)
    pts, nrm = bs.surface_samples(obj.mesh, n, rng)
    return bs.Observations(pts, nrm, (1e-3 * obj.size) ** 2, 1e-3)


def scanned(obj: Any, n: int, ray_noise: float = 0.0, seed: int = SEED) -> bs.Observations:
    """n points with normals that a scanner sees from outside (gpis_grasp.experiments.meshes.
    scan_surface: first hits of rays from SCAN_VIEWS viewpoints all round at 3 sizes, the normal
    of the face hit), each moved along its ray by Gaussian noise of sd ray_noise sizes. The GP
    is told the noise: value variance (max(ray_noise, 1e-3) size)^2, gradient noise 1e-3. The
    touching walls of pybullet_data's convex-piece meshes (teddy, random objects), which
    area-uniform samples would cover too, are hidden from every ray."""
    rng = bs.rng_for(seed, "scan", obj.name, n)
    scan = scan_surface(obj.mesh, n, rng, views=SCAN_VIEWS)
    pts = scan.points
    if ray_noise > 0.0:
        pts = pts + rng.normal(scale=ray_noise * obj.size, size=(n, 1)) * scan.rays
    sigma = max(ray_noise, 1e-3) * obj.size
    return bs.Observations(pts, scan.normals, sigma**2, 1e-3)


def _near_data(obs: bs.Observations, truth: bs.Truth) -> np.ndarray:
    """Grid points within 1.5 voxels of an observed point."""
    from scipy.spatial import cKDTree

    voxel = float(np.max(truth.bounds[1] - truth.bounds[0])) / (truth.resolution - 1)
    return cKDTree(obs.points).query(truth.grid, distance_upper_bound=1.5 * voxel)[0] < np.inf


def _wrong(values: np.ndarray, truth: bs.Truth, near: np.ndarray) -> str:
    """Grid points on the wrong side, near the points / farther."""
    bad = (values < 0.0) != truth.inside
    return f"{np.count_nonzero(bad & near)} / {np.count_nonzero(bad & ~near)}"


def _iou(values: np.ndarray, truth: bs.Truth) -> float:
    t = bs._GridValues(np.where(truth.inside, -1.0, 1.0))
    return gg.volume_iou(t, bs._GridValues(values), truth.bounds, truth.resolution)


def _fit(obs: bs.Observations, method: str) -> Any:
    return gg.fit_shape(
        obs.points,
        obs.normals,
        value_noise=obs.value_noise,
        gradient_noise=obs.gradient_noise,
        method=method,
    )


def quality(n: int = 30_000, names: tuple[str, ...] = OBJECTS, ray_noise: float = 0.0) -> None:
    noise = f", noise {ray_noise:g} sizes along the rays" if ray_noise > 0.0 else ""
    print(
        f"== quality: {n} scanned points ({SCAN_VIEWS} viewpoints{noise}), grid {RESOLUTION}^3, "
        f"Poisson depth {bs.POISSON_DEPTH}"
    )
    rows = []
    for obj in _objects(names):
        truth = bs.make_truth(obj, RESOLUTION, SEED)
        obs = scanned(obj, n, ray_noise)
        pois = bs.run_poisson(obs, truth)
        t0 = time.perf_counter()
        gp = _fit(obs, "auto")
        t1 = time.perf_counter()
        f = np.asarray(gp.predict(truth.grid, gradient=False, variance=False).mean)
        t2 = time.perf_counter()
        near = _near_data(obs, truth)
        r = dict(
            obj=obj.name,
            size=obj.size,
            poisson_s=pois.seconds,
            poisson_iou=_iou(pois.grid_values, truth),
            fit_s=t1 - t0,
            grid_s=t2 - t1,
            iou=_iou(f, truth),
            cells=gp.num_cells,
            coarse=gp.num_coarse_cells,
            max_cell=gp.max_cell_observations,
        )
        rows.append(r)
        wrong = {k: _wrong(v, truth, near) for k, v in (("fit", f), ("poisson", pois.grid_values))}
        print(
            f"  {obj.name:10s} {obj.size:5.2f} m  Poisson {r['poisson_s']:5.2f} s IoU "
            f"{r['poisson_iou']:.4f} | fit_shape {r['fit_s']:5.2f} s + grid {r['grid_s']:5.2f} s"
            f" IoU {r['iou']:.4f} ({r['cells']} + {r['coarse']} cells, <= {r['max_cell']} "
            f"points) | time ratio {(r['fit_s'] + r['grid_s']) / r['poisson_s']:.2f}, IoU ratio "
            f"{r['iou'] / r['poisson_iou']:.4f} | wrong voxels near / far from the points: "
            f"fit_shape {wrong['fit']}, Poisson {wrong['poisson']}",
            flush=True,
        )
    t = np.median([(r["fit_s"] + r["grid_s"]) / r["poisson_s"] for r in rows])
    q = np.median([r["iou"] / r["poisson_iou"] for r in rows])
    print(f"  median time ratio (fit + grid) / Poisson {t:.2f} (goal <= 2), IoU ratio {q:.4f}")


def hyperparameters(n: int = 30_000, names: tuple[str, ...] = OBJECTS, rounds: int = 2) -> None:
    from gpis_grasp import fit
    from gpis_grasp import gpis as gpis_module

    print(
        f"== hyperparameters: {n} points; fit_shape's fit against one on {fit.HYPER_POINTS} "
        f"points from the default start with numpy's and scipy's BLAS pools free (median of "
        f"{rounds}, alternately)"
    )
    ratios = []
    for obj in _objects(names):
        obs = _observe(obj, n)
        E = float(np.max(np.ptp(obs.points, axis=0)))
        prior = fit.fit_superquadric(obs.points, obs.normals)
        sub = np.unique(np.linspace(0, n - 1, fit.HYPER_POINTS).astype(int))
        options = fit._hyperparameter_options(E, prior)
        kernel = gg.Matern52(1.0).with_parameters(0.2 * E, (0.05 * E) ** 2)

        def conditioned(index: np.ndarray, h: Any) -> Any:
            gp = gg.GPIS(kernel, prior)
            if h is not None:
                gp.set_hyperparameters(h)
            return gp.add(
                obs.points[index],
                obs.normals[index],
                value_noise=obs.value_noise,
                gradient_noise=obs.gradient_noise,
            )

        def run(warm: bool) -> tuple[float, Any, list[int]]:
            sizes: list[int] = []  # observations of each likelihood gradient evaluated
            original = gg.GPIS.log_marginal_likelihood_gradient

            def counted(self: Any) -> Any:
                sizes.append(self.num_observations)
                return original(self)

            pools = contextlib.ExitStack()
            if not warm:
                free = contextlib.nullcontext
                pools.enter_context(_patched(gpis_module, "_numpy_scipy_blas_on_one_thread", free))
            with pools, _patched(gg.GPIS, "log_marginal_likelihood_gradient", counted):
                t = time.perf_counter()
                gp = fit._fitted_hyperparameters(conditioned, sub, n, options, warm)
                seconds = time.perf_counter() - t
            return seconds, gp, sizes

        times: dict[bool, list[float]] = {False: [], True: []}
        last: dict[bool, tuple[Any, list[int]]] = {}
        for _ in range(rounds):
            for warm in (False, True):
                seconds, gp, sizes = run(warm)
                times[warm].append(seconds)
                last[warm] = (gp, sizes)
        parts = []
        for warm in (False, True):
            gp, sizes = last[warm]
            h = gp.hyperparameters
            lml = conditioned(sub, h).log_marginal_likelihood()
            full = sum(s == len(sub) for s in sizes)
            few = f" after {len(sizes) - full} on {fit.WARM_START_POINTS}" if warm else ""
            parts.append(
                f"{'fit_shape' if warm else 'default'} {np.median(times[warm]):5.2f} s "
                f"({full} steps on {len(sub)}{few}; l {h.length_scale / E:.3f} E, gradient "
                f"noise x {h.gradient_noise_scale:.1f}, log likelihood {lml:.2f})"
            )
        ratio = np.median(times[False]) / np.median(times[True])
        ratios.append(ratio)
        print(f"  {obj.name:10s} " + "; ".join(parts) + f"; {ratio:.1f} x faster", flush=True)
    print(f"  median {np.median(ratios):.1f} x faster")


@contextlib.contextmanager
def _patched(module: Any, name: str, value: Any) -> Any:
    old = getattr(module, name)
    setattr(module, name, value)
    try:
        yield
    finally:
        setattr(module, name, old)


def _peak_rss_gb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20


def scale_child(n: int) -> dict[str, float]:
    """Runs in a child process, so that the peak memory is this fit's."""
    import gc

    obj = _objects(("bunny",))[0]
    obs = _observe(obj, n)
    gc.collect()
    before = _peak_rss_gb()
    t0 = time.perf_counter()
    gp = _fit(obs, "sparse")
    fit_s = time.perf_counter() - t0
    peak = _peak_rss_gb()
    rng = np.random.default_rng(5)
    touch, touch_n = bs.surface_samples(obj.mesh, 40, rng)
    times = []
    for p, nr in zip(touch, touch_n):
        t = time.perf_counter()
        gp.add(p[None], nr[None], value_noise=obs.value_noise, gradient_noise=obs.gradient_noise)
        times.append(time.perf_counter() - t)
    # The controller's call: value, gradient and Hessian at one point near the surface, through
    # the Potential interface; fit_shape's prior mean is a Python superquadric, so the same
    # observations are also fitted under a constant prior mean (all C++).
    x = np.ascontiguousarray(touch[:1] + 0.01 * obj.size)
    ev = []
    for _ in range(300):
        t = time.perf_counter()
        gp.evaluate(x, True, True)
        ev.append(time.perf_counter() - t)
    h = gp.hyperparameters
    plain = gg.SparseGPIS(gp.kernel, 1.0)
    plain.set_hyperparameters(h)
    plain.add(obs.points, obs.normals, value_noise=obs.value_noise, gradient_noise=1e-3)
    ev_plain = []
    for _ in range(2000):
        t = time.perf_counter()
        plain.evaluate(x, True, True)
        ev_plain.append(time.perf_counter() - t)
    return dict(
        n=n,
        fit_s=fit_s,
        peak_gb=peak,
        rss_before_gb=before,
        model_gb=gp.memory_bytes / 2**30,
        cells=gp.num_cells,
        max_cell=gp.max_cell_observations,
        touch_ms_median=1e3 * float(np.median(times)),
        touch_ms_max=1e3 * float(np.max(times)),
        eval_us_python_prior=1e6 * float(np.median(ev)),
        eval_us_constant_prior=1e6 * float(np.median(ev_plain)),
    )


def scale(n: int = 100_000) -> None:
    print(f"== scale: {n} points (bunny), child process")
    out = subprocess.run(
        [sys.executable, __file__, "--scale-child", str(n)],
        capture_output=True,
        text=True,
        check=True,
    )
    r = json.loads(out.stdout.strip().splitlines()[-1])
    print(
        f"  fit_shape(method='sparse') {r['fit_s']:.2f} s (goal <= 10); peak RSS "
        f"{r['peak_gb']:.2f} GB (goal <= 4; {r['rss_before_gb']:.2f} GB before the fit, experts "
        f"hold {r['model_gb']:.2f} GB); {r['cells']} cells, <= {r['max_cell']} points each"
    )
    print(
        f"  one touch added: median {r['touch_ms_median']:.2f} ms, max {r['touch_ms_max']:.2f} ms"
        " (goal <= 10)"
    )
    print(
        f"  evaluate(value, gradient, Hessian) at one point: {r['eval_us_constant_prior']:.1f} us "
        f"under a constant prior mean (goal <= 100), {r['eval_us_python_prior']:.1f} us under "
        "fit_shape's Python superquadric prior"
    )


def accuracy(counts: tuple[int, ...] = (1000, 2000), names: tuple[str, ...] = OBJECTS) -> None:
    print("== accuracy: sparse against exact, same prior mean and hyperparameters")
    for obj in _objects(names):
        truth = bs.make_truth(obj, RESOLUTION, SEED)
        for n in counts:
            obs = _observe(obj, n)
            ex = _fit(obs, "exact")
            sp = gg.SparseGPIS(ex.kernel, ex.prior_mean)
            sp.set_hyperparameters(ex.hyperparameters)
            sp.add(obs.points, obs.normals, value_noise=obs.value_noise, gradient_noise=1e-3)
            fe = np.asarray(ex.predict(truth.grid, gradient=False, variance=False).mean)
            fs = np.asarray(sp.predict(truth.grid, gradient=False, variance=False).mean)
            pe = ex.predict(truth.held_out, variance=True)
            ps = sp.predict(truth.held_out, variance=True)
            dm = np.abs(pe.mean - ps.mean) / obj.size
            dg = np.linalg.norm(pe.gradient - ps.gradient, axis=1)
            print(
                f"  {obj.name:8s} N {n:5d}: IoU exact {_iou(fe, truth):.4f} sparse "
                f"{_iou(fs, truth):.4f} (diff {abs(_iou(fe, truth) - _iou(fs, truth)):.4f}, goal"
                f" <= 0.01); |mean diff| / size at the surface median {np.median(dm):.1e} max "
                f"{dm.max():.1e} (goal <= 1e-3); |grad diff| max {dg.max():.1e}; sd ratio "
                f"median {np.median(np.sqrt(ps.variance / pe.variance)):.3f}; "
                f"grid sign differences {int(np.sum((fe < 0) != (fs < 0)))}",
                flush=True,
            )


def crossover(counts: tuple[int, ...] = (250, 500, 1000, 1500, 2000, 3000)) -> None:
    print("== crossover: condition on N points + 48^3 grid mean, hyperparameters given (duck)")
    obj = _objects(("duck",))[0]
    truth = bs.make_truth(obj, RESOLUTION, SEED)
    obs = _observe(obj, 300)
    h0 = _fit(obs, "exact")
    for n in counts:
        obs = _observe(obj, n)
        times = {}
        for name, cls in (("exact", gg.GPIS), ("sparse", gg.SparseGPIS)):
            t = time.perf_counter()
            gp = cls(h0.kernel, h0.prior_mean)
            gp.set_hyperparameters(h0.hyperparameters)
            gp.add(obs.points, obs.normals, value_noise=obs.value_noise, gradient_noise=1e-3)
            gp.predict(truth.grid, gradient=False, variance=False)
            times[name] = time.perf_counter() - t
        print(
            f"  N {n:5d}: exact {times['exact']:6.2f} s, sparse {times['sparse']:6.2f} s, "
            f"exact / sparse {times['exact'] / times['sparse']:.2f}",
            flush=True,
        )


SECTIONS = {
    "quality": quality,
    "hyperparameters": hyperparameters,
    "scale": scale,
    "accuracy": accuracy,
    "crossover": crossover,
}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--sections", nargs="*", choices=list(SECTIONS), default=list(SECTIONS))
    ap.add_argument("--objects", nargs="*", default=list(OBJECTS), help="for quality, accuracy")
    ap.add_argument(
        "--ray-noise", type=float, default=0.0, help="quality: noise along the rays, in sizes"
    )
    ap.add_argument("--scale-child", type=int, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.scale_child:
        print(json.dumps(scale_child(args.scale_child)))
        return
    t0 = time.perf_counter()
    for s in args.sections:
        if s == "quality":
            quality(names=tuple(args.objects), ray_noise=args.ray_noise)
        elif s in ("accuracy", "hyperparameters"):
            SECTIONS[s](names=tuple(args.objects))
        else:
            SECTIONS[s]()
    print(f"total {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
