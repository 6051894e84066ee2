"""TiledGPIS: the sparse GPIS in tiles fitted apart, for clouds no single process holds.

Sections (all by default, or --sections ...):
  equal    2 x 10^5 points with normals (the duck of pybullet_data): the same model, prior mean
           and hyperparameters as one SparseGPIS and as a TiledGPIS of 5 x 10^4-point tiles that
           keeps none (cache_bytes=0), each in a child process: fit + 48^3 grid mean times, peak
           RSS, the largest difference of the two means on the grid.
  million  10^6 points with normals (the duck) on a Dask LocalCluster of 2 single-threaded
           worker processes: fit_shape(method="tiled") and its 48^3 grid mean, the tiles
           fitted and evaluated on the workers; time, the workers' and this process's peak RSS,
           volume IoU against the truth; Open3D's screened Poisson (depth 8) on the same points
           in this run: time, IoU.

Run: PYTHONPATH=python python bench/bench_tiled.py (a Python with open3d, manifold3d, pybullet
and distributed, as bench_dense.py).
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_dense as bd  # noqa: E402
import bench_shapes as bs  # noqa: E402
import gpis_grasp as gg  # noqa: E402
from gpis_grasp.tiled_gpis import TiledGPIS  # noqa: E402

OBJECT = "duck"


def _peak_gb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20


def _model(n: int) -> tuple[Any, Any, bs.Truth]:
    """fit_shape's hyperparameters for n points of the duck (the tiles not yet fitted)."""
    obj = bd._objects((OBJECT,))[0]
    obs = bd._observe(obj, n)
    tiled = gg.fit_shape(
        obs.points,
        obs.normals,
        value_noise=obs.value_noise,
        gradient_noise=obs.gradient_noise,
        method="tiled",
    )
    return obs, tiled, bs.make_truth(obj, bd.RESOLUTION, bd.SEED)


def equal_child(kind: str, n: int, out: str) -> dict[str, float]:
    obs, tiled, truth = _model(n)
    t0 = time.perf_counter()
    if kind == "sparse":
        gp = gg.SparseGPIS(tiled.kernel, tiled.prior_mean)
        gp.set_hyperparameters(tiled.hyperparameters)
        gp.add(
            obs.points, obs.normals, value_noise=obs.value_noise, gradient_noise=obs.gradient_noise
        )
        extra = dict(cells=gp.num_cells, model_gb=gp.memory_bytes / 2**30)
    else:
        gp = TiledGPIS(tiled.kernel, tiled.prior_mean, tile_points=n // 4, cache_bytes=0)
        gp.set_hyperparameters(tiled.hyperparameters)
        gp.add(
            obs.points, obs.normals, value_noise=obs.value_noise, gradient_noise=obs.gradient_noise
        )
        reads = gp.tile_observations()
        extra = dict(tiles=gp.num_tiles, reads=float(reads.sum()) / n, most=float(reads.max()))
    f = np.asarray(gp.predict(truth.grid, gradient=False, variance=False).mean)
    seconds = time.perf_counter() - t0
    np.save(out, f)
    return dict(seconds=seconds, peak_gb=_peak_gb(), iou=bd._iou(f, truth), **extra)


def equal(n: int = 200_000) -> None:
    print(f"== equal: {n} points ({OBJECT}), SparseGPIS against TiledGPIS, child processes")
    rows = {}
    with tempfile.TemporaryDirectory() as tmp:
        for kind in ("sparse", "tiled"):
            path = str(Path(tmp) / f"{kind}.npy")
            run = subprocess.run(
                [sys.executable, __file__, "--child", kind, str(n), path],
                capture_output=True,
                text=True,
                check=True,
            )
            rows[kind] = json.loads(run.stdout.strip().splitlines()[-1])
            rows[kind]["mean"] = np.load(path)
    s, t = rows["sparse"], rows["tiled"]
    diff = float(np.max(np.abs(s["mean"] - t["mean"])))
    print(
        f"  sparse: fit + grid {s['seconds']:.1f} s, peak RSS {s['peak_gb']:.2f} GB (experts "
        f"{s['model_gb']:.2f} GB), IoU {s['iou']:.4f}"
    )
    print(
        f"  tiled:  fit + grid {t['seconds']:.1f} s, peak RSS {t['peak_gb']:.2f} GB, IoU "
        f"{t['iou']:.4f}; {t['tiles']} tiles reading {t['reads']:.2f} x the points in all, at "
        f"most {t['most']:.0f} each"
    )
    print(
        f"  time tiled / sparse {t['seconds'] / s['seconds']:.2f}, peak RSS ratio "
        f"{t['peak_gb'] / s['peak_gb']:.2f}, max |mean difference| on the grid {diff:.2e}"
    )


def million(n: int = 1_000_000, workers: int = 2) -> None:
    from distributed import Client, LocalCluster

    print(f"== million: {n} points ({OBJECT}), LocalCluster of {workers} worker processes")
    t0 = time.perf_counter()
    obj = bd._objects((OBJECT,))[0]
    truth = bs.make_truth(obj, bd.RESOLUTION, bd.SEED)
    obs = bd._observe(obj, n)
    print(f"  sampling {time.perf_counter() - t0:.1f} s", flush=True)
    pois = bs.run_poisson(obs, truth)
    print(
        f"  Poisson: {pois.seconds:.1f} s, IoU {bd._iou(pois.grid_values, truth):.4f}", flush=True
    )
    with (
        LocalCluster(
            n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0"
        ) as cluster,
        Client(cluster) as client,
    ):
        t0 = time.perf_counter()
        gp = gg.fit_shape(
            obs.points,
            obs.normals,
            value_noise=obs.value_noise,
            gradient_noise=obs.gradient_noise,
        )
        t1 = time.perf_counter()
        f = np.asarray(gp.predict(truth.grid, gradient=False, variance=False, client=client).mean)
        t2 = time.perf_counter()
        peaks = client.run(_peak_gb)
    reads = gp.tile_observations()
    print(
        f"  TiledGPIS: fit_shape {t1 - t0:.1f} s (superquadric and hyperparameters), tiles + "
        f"grid on the workers {t2 - t1:.1f} s, total {t2 - t0:.1f} s; IoU {bd._iou(f, truth):.4f}"
    )
    print(
        f"  {gp.num_tiles} tiles reading {reads.sum() / n:.2f} x the points, at most "
        f"{reads.max()} each; peak RSS per worker "
        f"{', '.join(f'{v:.2f}' for v in peaks.values())} GB, this process {_peak_gb():.2f} GB"
    )
    print(f"  time TiledGPIS / Poisson {(t2 - t0) / pois.seconds:.2f}")


SECTIONS = {"equal": equal, "million": million}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--sections", nargs="*", choices=list(SECTIONS), default=list(SECTIONS))
    ap.add_argument("--points", type=int, default=None, help="points (default per section)")
    ap.add_argument("--child", nargs=3, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        kind, n, out = args.child
        print(json.dumps(equal_child(kind, int(n), out)))
        return
    t0 = time.perf_counter()
    for s in args.sections:
        if args.points:
            SECTIONS[s](args.points)
        else:
            SECTIONS[s]()
    print(f"total {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
