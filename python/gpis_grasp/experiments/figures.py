"""The paper's belief figures (Fig. 2, 4, 5) and the ``figures`` command, which also runs the
sensor-fusion and real-mesh studies (:mod:`.fusion`, :mod:`.meshes`).

Every function returns the numbers it drew, so tests check the content, not only the files.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

import gpis_grasp as gg
from gpis_grasp.experiments.runner import rng_for
from gpis_grasp.experiments.shape import random_object, surface_points

__all__ = ["belief_1d", "fig2_belief_1d", "fig4_prior_samples", "fig5_snapshots", "prior_samples"]

FIGURES = ("fig2", "fig4", "fig5", "fusion", "meshes")


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, stem: Path) -> list[Path]:
    stem.parent.mkdir(parents=True, exist_ok=True)
    paths = [stem.with_suffix(".png"), stem.with_suffix(".svg")]
    fig.savefig(paths[0], dpi=120)
    fig.savefig(paths[1])
    _plt().close(fig)
    return paths


# ---------------------------------------------------------------- Fig. 2


def belief_1d(length_scale: float = 1.0, x: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """The paper's 1D example: the object is [2, 3]; a surface point with its normal at x = 2
    (normal -1), then at x = 3 (normal +1). Returns x and mean/sd after one and two."""
    x = np.linspace(0.0, 5.0, 501) if x is None else np.asarray(x, dtype=np.float64)
    gp = gg.GPIS(gg.SquaredExponential(length_scale))
    out: dict[str, np.ndarray] = {"x": x}
    for k, (p, n) in enumerate([(2.0, -1.0), (3.0, 1.0)], start=1):
        gp.add([[p]], normals=[[n]], value_noise=1e-6, gradient_noise=1e-4)
        pred = gp.predict(x[:, None], gradient=False)
        out[f"mean{k}"] = np.asarray(pred.mean)
        out[f"sd{k}"] = np.sqrt(np.maximum(np.asarray(pred.variance), 0.0))
    return out


def fig2_belief_1d(out: Path, length_scale: float = 1.0) -> dict[str, Any]:
    b = belief_1d(length_scale)
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.2), sharey=True)
    for k, ax in enumerate(axes, start=1):
        m, s = b[f"mean{k}"], b[f"sd{k}"]
        ax.fill_between(
            b["x"], m - 2 * s, m + 2 * s, color="tab:blue", alpha=0.2, lw=0, label="mean +- 2 sd"
        )
        ax.plot(b["x"], m, "tab:blue", lw=1.8, label="posterior mean")
        ax.axhline(1.0, color="0.5", ls=":", lw=0.8, label="prior mean")
        ax.axhline(0.0, color="k", lw=0.6)
        ax.axvspan(2.0, 3.0, color="0.85", zorder=0, label="object [2, 3]")
        obs = [2.0, 3.0][:k]
        ax.plot(obs, [0.0] * k, "ko", ms=5, label="observations")
        ax.set_title(f"after {k} observation{'s' if k > 1 else ''} (point + normal)")
        ax.set_xlabel("x")
    axes[0].set_ylabel("f(x)")
    axes[0].legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    paths = _save(fig, out / "fig2_belief_1d")
    inside = b["x"][b["mean2"] < 0.0]
    return {
        "paths": [str(p) for p in paths],
        "estimated_segment": [float(inside.min()), float(inside.max())] if len(inside) else None,
    }


# ---------------------------------------------------------------- Fig. 4


def prior_samples(
    length_scales: tuple[float, ...] = (0.1, 0.2, 0.35, 0.6, 1.0),
    series: int = 2,
    resolution: int = 120,
    seed: int = 4,
) -> dict[str, Any]:
    """Random functions of the 2D GP prior (SE, prior mean 1) on [-1, 1]^2 for increasing
    length scales, each sampled at enough points to cover the box: list of (series, ls, f grid)."""
    bounds = np.array([[-1.0, -1.0], [1.0, 1.0]])
    grids = np.empty((series, len(length_scales), resolution, resolution))
    for s in range(series):
        for j, ls in enumerate(length_scales):
            rng = rng_for(seed, "prior-sample", s, j)
            n = int(np.clip(round(1.5 * (2.0 / ls) ** 2), 10, 400))
            gp = gg.sample_prior_shape(gg.SquaredExponential(ls), bounds, n, rng)
            grids[s, j] = gg.evaluate_grid(gp, bounds, resolution)[1]
    return {"length_scales": length_scales, "f": grids, "bounds": bounds}


def fig4_prior_samples(out: Path, seed: int = 4) -> dict[str, Any]:
    ps = prior_samples(seed=seed)
    plt = _plt()
    series, n = ps["f"].shape[:2]
    fig, axes = plt.subplots(series, n, figsize=(2.3 * n, 2.3 * series + 0.4))
    for s in range(series):
        for j, ls in enumerate(ps["length_scales"]):
            ax = axes[s, j]
            ax.imshow(
                (ps["f"][s, j] < 0).T,
                origin="lower",
                extent=[-1, 1, -1, 1],
                cmap="Greys",
                vmin=0,
                vmax=1.4,
            )
            ax.set_xticks([])
            ax.set_yticks([])
            if s == 0:
                ax.set_title(f"sigma_w = {ls:g}")
    fig.suptitle(
        "Samples of the GP shape prior (dark: f < 0, inside); length scale rises to the right"
    )
    fig.tight_layout()
    paths = _save(fig, out / "fig4_prior_samples")
    frac = (ps["f"] < 0).mean(axis=(2, 3))
    return {"paths": [str(p) for p in paths], "inside_fraction": frac.tolist()}


# ---------------------------------------------------------------- Fig. 5


def fig5_snapshots(
    out: Path,
    counts: tuple[int, ...] = (1, 2, 5, 10, 20),
    seed: int = 5,
    length_scale: float = 0.35,
    resolution: int = 120,
) -> dict[str, Any]:
    """A random object and the belief after `counts` observations: the estimate (f < 0) with
    observed points, and the posterior standard deviation."""
    bounds = np.array([[-1.0, -1.0], [1.0, 1.0]])
    true, _ = random_object(rng_for(seed, "fig5-object"), length_scale, bounds, 60)
    pts, nrm = surface_points(true, max(counts), rng_for(seed, "fig5-touches"), bounds)
    _, grid = gg.grid_points(bounds, resolution)
    ftrue = true.predict(grid, gradient=False, variance=False).mean.reshape(resolution, resolution)
    plt = _plt()
    ncol = len(counts) + 1
    fig, axes = plt.subplots(2, ncol, figsize=(2.5 * ncol, 5.3), layout="constrained")
    ext = [-1, 1, -1, 1]
    axes[0, 0].imshow((ftrue < 0).T, origin="lower", extent=ext, cmap="Greys", vmin=0, vmax=1.4)
    axes[0, 0].set_title("random object")
    axes[1, 0].axis("off")
    gp = gg.GPIS(gg.SquaredExponential(length_scale))
    have = 0
    result: dict[str, Any] = {"counts": list(counts), "similarity": [], "mean_sd": []}
    for j, c in enumerate(counts, start=1):
        gp.add(pts[have:c], normals=nrm[have:c], value_noise=1e-5, gradient_noise=1e-3)
        have = c
        p = gp.predict(grid, gradient=False)
        f = p.mean.reshape(resolution, resolution)
        sd = np.sqrt(np.maximum(p.variance, 0.0)).reshape(resolution, resolution)
        ax = axes[0, j]
        ax.imshow((f < 0).T, origin="lower", extent=ext, cmap="Greys", vmin=0, vmax=1.4)
        ax.contour(
            np.linspace(-1, 1, resolution),
            np.linspace(-1, 1, resolution),
            ftrue.T,
            [0.0],
            colors="tab:red",
            linewidths=0.8,
            linestyles="--",
        )
        ax.plot(pts[:c, 0], pts[:c, 1], "k.", ms=5)
        sim = gg.shape_similarity(true, gp, bounds, resolution)
        result["similarity"].append(float(sim))
        ax.set_title(f"{c} obs.: similarity {sim:.2f}", fontsize=9)
        ax2 = axes[1, j]
        im = ax2.imshow(sd.T, origin="lower", extent=ext, cmap="viridis", vmin=0.0, vmax=1.0)
        ax2.contour(
            np.linspace(-1, 1, resolution),
            np.linspace(-1, 1, resolution),
            f.T,
            [0.0],
            colors="w",
            linewidths=0.8,
        )
        ax2.plot(pts[:c, 0], pts[:c, 1], "k.", ms=4)
        ax2.set_title("posterior sd", fontsize=9)
        result["mean_sd"].append(float(np.mean(sd)))
    for ax in axes.ravel():
        ax.set_xticks([])
        ax.set_yticks([])
    fig.colorbar(im, ax=axes[1, 1:].tolist(), shrink=0.8, label="sd of f")
    fig.suptitle(
        "Belief after more observations (black dots); red dashed: true surface, "
        "white: estimated surface"
    )
    result["paths"] = [str(p) for p in _save(fig, out / "fig5_snapshots")]
    return result


# ---------------------------------------------------------------- command line


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--which",
        default=",".join(FIGURES),
        help=f"comma-separated subset of {', '.join(FIGURES)} (default: all)",
    )
    p.add_argument("--out", type=Path, default=Path("out/figures"), help="output directory")
    p.add_argument("--seed", type=int, default=5, help="seed of the random objects and points")
    p.add_argument(
        "--workers",
        type=int,
        default=2,
        help="Dask LocalCluster workers for the mesh study (0: in this process)",
    )
    p.add_argument(
        "--scheduler",
        default=None,
        help="address of a running Dask scheduler for the mesh study (default: a LocalCluster "
        "of --workers processes)",
    )
    p.add_argument(
        "--mesh-resolution",
        type=int,
        default=32,
        help="grid points per axis of the mesh study's metric and surface grid",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    which = [w for w in args.which.split(",") if w]
    bad = [w for w in which if w not in FIGURES]
    if bad:
        raise SystemExit(f"unknown figures {bad}: choose from {list(FIGURES)}")
    args.out.mkdir(parents=True, exist_ok=True)
    summary: dict[str, Any] = {}
    for w in which:
        t0 = time.perf_counter()
        if w == "fig2":
            summary[w] = fig2_belief_1d(args.out)
        elif w == "fig4":
            summary[w] = fig4_prior_samples(args.out, seed=args.seed)
        elif w == "fig5":
            summary[w] = fig5_snapshots(args.out, seed=args.seed)
        elif w == "fusion":
            from gpis_grasp.experiments.fusion import fusion_figure

            summary[w] = fusion_figure(args.out, seed=args.seed)
        elif w == "meshes":
            from gpis_grasp.experiments.meshes import run_mesh_study

            summary[w] = run_mesh_study(
                args.out / "meshes",
                seed=args.seed,
                resolution=args.mesh_resolution,
                workers=args.workers,
                scheduler=args.scheduler,
                progress=not args.no_progress,
            )
        summary[w]["seconds"] = time.perf_counter() - t0
        print(f"{w}: done in {summary[w]['seconds']:.1f} s")
    (args.out / "figures.json").write_text(json.dumps(summary, indent=2, default=float))
    print(f"wrote {args.out / 'figures.json'}")
    return 0
