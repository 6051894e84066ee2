"""A random 2D object from the GP prior, estimated from 1, 3, 10 and 30 touches (paper Fig. 5)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

import gpis_grasp as gg


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", type=Path, default=Path("out/shape-demo"), help="output directory")
    p.add_argument("--seed", type=int, default=3, help="random seed of the object and the touches")
    p.add_argument(
        "--length-scale",
        type=float,
        default=0.35,
        help="length scale of the squared-exponential kernel, of the random object's prior and "
        "the estimate's (the box is [-1, 1]^2)",
    )


def surface_touches(true: gg.GPIS, n: int, rng: np.random.Generator, bounds: np.ndarray):
    """n random points on the true zero level set, with the true normals."""
    lines = gg.zero_level_set(true, bounds, 200)
    pts = np.concatenate(lines)
    pick = pts[rng.choice(len(pts), size=n, replace=False)]
    g = true.predict(pick).gradient
    return pick, g / np.linalg.norm(g, axis=1, keepdims=True)


def run(args: argparse.Namespace) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    rng = np.random.default_rng(args.seed)
    bounds = np.array([[-1.0, -1.0], [1.0, 1.0]])
    kernel = gg.SquaredExponential(args.length_scale)
    for _ in range(100):
        true = gg.sample_prior_shape(kernel, bounds, 20, rng)
        _, f = gg.evaluate_grid(true, bounds, 60)
        if 0.05 < np.mean(f < 0) < 0.5:
            break
    counts = [1, 3, 10, 30]
    pts, nrm = surface_touches(true, counts[-1], rng, bounds)
    fig, axes = plt.subplots(
        1, len(counts) + 1, figsize=(3.2 * (len(counts) + 1), 3.9), layout="constrained"
    )
    (ax0, *rest) = axes
    axes_xy, ftrue = gg.evaluate_grid(true, bounds, 150)
    ext = [-1, 1, -1, 1]
    ax0.imshow(ftrue.T < 0, origin="lower", extent=ext, cmap="Greys")
    ax0.set_title("random object")
    summary = {"seed": args.seed, "similarity": {}}
    for ax, k in zip(rest, counts):
        est = gg.GPIS(kernel).add(pts[:k], normals=nrm[:k], value_noise=1e-4, gradient_noise=1e-3)
        _, fe = gg.evaluate_grid(est, bounds, 150)
        ax.imshow(fe.T < 0, origin="lower", extent=ext, cmap="Greys")
        for line in gg.zero_level_set(true, bounds, 150):
            ax.plot(line[:, 0], line[:, 1], "r-", lw=0.8)
        ax.plot(pts[:k, 0], pts[:k, 1], "o", color="tab:blue", ms=3)
        s = gg.shape_similarity(true, est, bounds, 150)
        summary["similarity"][k] = s
        ax.set_title(f"{k} touch{'es' if k != 1 else ''}: similarity {s:.2f}")
    for ax in axes:
        ax.set_xticks([])
        ax.set_yticks([])
    key = [
        Patch(color="black", label="inside (f < 0): the object, then the estimate"),
        Line2D([], [], color="r", lw=0.8, label="true surface"),
        Line2D([], [], color="tab:blue", marker="o", ls="", ms=3, label="touches (with normals)"),
    ]
    fig.legend(handles=key, loc="outside lower center", ncols=len(key), frameon=False)
    args.out.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out / "shape_estimate.png", dpi=110)
    (args.out / "summary.json").write_text(json.dumps(summary, indent=2))
    print(
        f"shape demo: similarity after {counts} touches: "
        + ", ".join(f"{summary['similarity'][k]:.2f}" for k in counts)
    )
    print(f"wrote {args.out / 'shape_estimate.png'} and {args.out / 'summary.json'}")
    return 0
