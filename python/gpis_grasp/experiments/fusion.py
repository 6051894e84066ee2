"""Sensor fusion (paper sections I and II-A): one object seen by a stereo camera, a laser and touch.

The scene is 2D and in metres: a rounded box (superellipse, 16 x 10 cm, turned by 20 degrees).

- stereo: many points of the side the camera sees (ray casting), about 5 mm noise along the
  viewing ray and 1 mm across it, no normals; the along-ray uncertainty enters through
  ``point_covariance`` (first order: extra value noise g^T Sigma g with g the posterior gradient);
- laser: fewer points from another viewpoint, about 1 mm noise, no normals;
- touch: a few points anywhere on the object, about 0.5 mm noise, with normals (3 degrees noise).

Each sensor alone and all fused condition their own GPIS; for each the estimate, the posterior
standard deviation and the paper's similarity and IoU are reported. The GP works in decimetres
(1 unit = 10 cm) so that the object is about one unit wide and the unit normals (grad f = n) are
on the scale of the prior's bias of 1.

Core gap worked around here: with no observations yet (constant prior mean) the core's posterior
gradient is 0 and a point covariance adds nothing, so a sensor without normals conditioning an
empty GPIS is first linearised about a pilot fit of its own points (isotropic noise), and the
resulting first-order value noise g^T Sigma g is passed explicitly (:func:`add_noisy_points`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

import gpis_grasp as gg
from gpis_grasp.experiments.runner import rng_for

__all__ = [
    "SENSORS",
    "SensorData",
    "SuperEllipse",
    "add_noisy_points",
    "cast_rays",
    "fuse",
    "fusion_experiment",
    "fusion_figure",
    "fusion_statistics",
    "simulate_sensors",
]

UNIT = 0.1  #: metres per GP unit
BOUNDS_M = np.array([[-0.15, -0.15], [0.15, 0.15]])
LENGTH_SCALE = 0.6  #: GP length scale in units (6 cm)
SENSORS = ("stereo", "laser", "touch")


class SuperEllipse:
    """f(x) = (|u/a|^p + |v/b|^p)^(1/p) - 1 in the box's frame (u, v): < 0 inside, metres."""

    def __init__(
        self,
        a: float = 0.08,
        b: float = 0.05,
        p: float = 4.0,
        angle: float = 20.0,
        centre: tuple[float, float] = (0.0, 0.0),
    ) -> None:
        self.a, self.b, self.p = a, b, p
        t = np.deg2rad(angle)
        self.R = np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]])  # world_R_box
        self.c = np.asarray(centre, dtype=np.float64)

    def _uv(self, x: np.ndarray) -> np.ndarray:
        return (np.asarray(x, dtype=np.float64) - self.c) @ self.R

    def __call__(self, x: np.ndarray) -> np.ndarray:
        uv = np.abs(self._uv(x)) / [self.a, self.b]
        return np.sum(uv**self.p, axis=1) ** (1.0 / self.p) - 1.0

    def gradient(self, x: np.ndarray) -> np.ndarray:
        uv = self._uv(x)
        s = np.abs(uv) / [self.a, self.b]
        r = np.maximum(np.sum(s**self.p, axis=1), 1e-300)
        g_uv = (
            r[:, None] ** (1.0 / self.p - 1.0)
            * s ** (self.p - 1.0)
            * np.sign(uv)
            / [self.a, self.b]
        )
        return g_uv @ self.R.T


def cast_rays(
    f: Any, origin: np.ndarray, directions: np.ndarray, far: float = 1.0, steps: int = 400
) -> tuple[np.ndarray, np.ndarray]:
    """First crossings f = 0 along rays origin + t d (batched march, then bisection): (hit
    points (M, 2), mask of the rays that hit (N,))."""
    d = directions / np.linalg.norm(directions, axis=1, keepdims=True)
    t = np.linspace(0.0, far, steps)
    pts = origin[None, None, :] + t[None, :, None] * d[:, None, :]
    vals = f(pts.reshape(-1, 2)).reshape(len(d), steps)
    neg = vals < 0.0
    hit = neg.any(axis=1)
    first = np.argmax(neg, axis=1)
    lo, hi = t[np.maximum(first - 1, 0)], t[first]
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        inside = f(origin + mid[:, None] * d) < 0.0
        hi = np.where(inside, mid, hi)
        lo = np.where(inside, lo, mid)
    x = origin + hi[:, None] * d
    return x[hit], hit


@dataclass
class SensorData:
    """One sensor's observations in metres: points (N, 2), normals or None, covariances (N, 2, 2)
    of the point positions, normal noise variance, the sensor's origin (or None for touch)."""

    points: np.ndarray
    normals: np.ndarray | None
    covariance: np.ndarray
    gradient_noise: float
    origin: np.ndarray | None


def _ray_sensor(
    true: SuperEllipse,
    origin: np.ndarray,
    n: int,
    sd_along: float,
    sd_across: float,
    rng: np.random.Generator,
) -> SensorData:
    to_c = true.c - origin
    base = np.arctan2(to_c[1], to_c[0])
    half = np.arcsin(min(0.99, 0.1 / np.linalg.norm(to_c)))
    ang = base + rng.uniform(-half, half, size=4 * n)
    x, _ = cast_rays(true, origin, np.stack([np.cos(ang), np.sin(ang)], axis=1))
    x = x[:n]
    r = (x - origin) / np.linalg.norm(x - origin, axis=1, keepdims=True)
    perp = np.stack([-r[:, 1], r[:, 0]], axis=1)
    cov = (
        sd_along**2 * r[:, :, None] * r[:, None, :]
        + sd_across**2 * perp[:, :, None] * perp[:, None, :]
    )
    noise = (
        rng.normal(size=(len(x), 1)) * sd_along * r
        + rng.normal(size=(len(x), 1)) * sd_across * perp
    )
    return SensorData(x + noise, None, cov, 0.0, origin)


def simulate_sensors(
    seed: int = 5, n_stereo: int = 60, n_laser: int = 15, n_touch: int = 4
) -> tuple[SuperEllipse, dict[str, SensorData]]:
    """The object and each sensor's noisy observations (metres), all from (seed, sensor name)."""
    true = SuperEllipse()
    stereo = _ray_sensor(
        true, np.array([-0.05, -0.45]), n_stereo, 5e-3, 1e-3, rng_for(seed, "fusion", "stereo")
    )
    laser = _ray_sensor(
        true, np.array([0.40, 0.25]), n_laser, 1e-3, 1e-3, rng_for(seed, "fusion", "laser")
    )
    rng = rng_for(seed, "fusion", "touch")
    ang = rng.uniform(0, 2 * np.pi, size=n_touch)
    # touches: from outside towards the centre, so any side of the object can be touched
    starts = true.c + 0.3 * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    hits = np.array([cast_rays(true, s, (true.c - s)[None, :])[0][0] for s in starts])
    g = true.gradient(hits)
    n = g / np.linalg.norm(g, axis=1, keepdims=True)
    sd_t, sd_n = 5e-4, np.deg2rad(3.0)
    phi = rng.normal(size=n_touch) * sd_n
    c, s = np.cos(phi), np.sin(phi)
    n_noisy = np.stack([c * n[:, 0] - s * n[:, 1], s * n[:, 0] + c * n[:, 1]], axis=1)
    cov = np.repeat((sd_t**2 * np.eye(2))[None], n_touch, axis=0)
    touch = SensorData(hits + rng.normal(size=hits.shape) * sd_t, n_noisy, cov, sd_n**2, None)
    return true, {"stereo": stereo, "laser": laser, "touch": touch}


def add_noisy_points(gp: gg.GPIS, kernel: gg.Kernel, data: SensorData) -> gg.GPIS:
    """Condition gp on one sensor's data (converted to GP units) with its own noise.

    With normals the point covariance enters through the normal (the core's point_covariance).
    Without normals it needs the posterior gradient: the core computes it when the GP already
    holds data; an empty GP is first linearised about a pilot fit of the same points."""
    pts = data.points / UNIT
    cov = data.covariance / UNIT**2
    floor = 1e-6
    if data.normals is not None or gp.num_observations > 0:
        return gp.add(
            pts,
            normals=data.normals,
            value_noise=floor,
            gradient_noise=max(data.gradient_noise, 1e-6),
            point_covariance=cov,
        )
    iso = np.trace(cov, axis1=1, axis2=2) / 2.0
    pilot = gg.GPIS(kernel).add(pts, value_noise=floor + iso)
    g = np.asarray(pilot.predict(pts, gradient=True, variance=False).gradient)
    extra = np.einsum("ni,nij,nj->n", g, cov, g)
    return gp.add(pts, value_noise=floor + extra)


def fuse(sensors: dict[str, SensorData], names: tuple[str, ...]) -> gg.GPIS:
    """A GPIS conditioned on the named sensors, most precise first (touch, laser, stereo) so the
    less precise ones are linearised about the best estimate so far."""
    kernel = gg.SquaredExponential(LENGTH_SCALE)
    gp = gg.GPIS(kernel)
    for name in ("touch", "laser", "stereo"):
        if name in names:
            add_noisy_points(gp, kernel, sensors[name])
    return gp


class _InMetres:
    """The GP (in units) as a potential of points in metres, for the metrics."""

    def __init__(self, gp: gg.GPIS) -> None:
        self.gp = gp

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return np.asarray(
            self.gp.predict(np.asarray(x) / UNIT, gradient=False, variance=False).mean
        )


def fusion_experiment(seed: int = 5, resolution: int = 120) -> dict[str, Any]:
    """Each sensor alone and all fused: similarity, IoU, mean sd on the true surface, and the
    grids for the figure."""
    true, sensors = simulate_sensors(seed)
    cases = {"stereo": ("stereo",), "laser": ("laser",), "touch": ("touch",), "fused": SENSORS}
    axes, grid = gg.grid_points(BOUNDS_M, resolution)
    ftrue = true(grid)
    # points on the true surface, for the posterior sd there
    ang = np.linspace(0, 2 * np.pi, 90, endpoint=False)
    starts = 0.3 * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    surf = np.array([cast_rays(true, s, (-s)[None, :])[0][0] for s in starts])
    out: dict[str, Any] = {
        "cases": {},
        "grid_axes": axes,
        "true": ftrue,
        "sensors": sensors,
        "object": true,
    }
    for case, names in cases.items():
        gp = fuse(sensors, names)
        p = gp.predict(grid / UNIT, gradient=False)
        sd_surf = np.sqrt(np.maximum(gp.predict(surf / UNIT, gradient=False).variance, 0.0))
        est = _InMetres(gp)
        out["cases"][case] = {
            "sensors": list(names),
            "n_points": int(sum(len(sensors[n].points) for n in names)),
            "similarity": float(gg.shape_similarity(true, est, BOUNDS_M, resolution)),
            "iou": float(gg.volume_iou(true, est, BOUNDS_M, resolution)),
            "mean_sd_on_surface": float(np.mean(sd_surf)),
            "mean": np.asarray(p.mean),
            "sd": np.sqrt(np.maximum(np.asarray(p.variance), 0.0)),
        }
    return out


def fusion_figure(
    out_dir: Path, seed: int = 5, resolution: int = 120, n_seeds: int = 10
) -> dict[str, Any]:
    """Writes fusion.png/.svg and fusion.csv for one seed, fusion_seeds.csv for n_seeds seeds;
    returns the metrics per case and their medians over the seeds."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    res = fusion_experiment(seed, resolution)
    r = resolution
    ax_x, ax_y = (a * 100 for a in res["grid_axes"])  # cm for the plot
    ext = [ax_x[0], ax_x[-1], ax_y[0], ax_y[-1]]
    ftrue = res["true"].reshape(r, r)
    colors = {"stereo": "tab:orange", "laser": "tab:green", "touch": "tab:red"}
    cases = list(res["cases"])
    fig, axes = plt.subplots(
        2, len(cases) + 1, figsize=(2.9 * (len(cases) + 1), 6.0), layout="constrained"
    )
    a0 = axes[0, 0]
    a0.contour(ax_x, ax_y, ftrue.T, [0.0], colors="k", linewidths=1.0)
    for name, d in res["sensors"].items():
        a0.plot(
            d.points[:, 0] * 100, d.points[:, 1] * 100, ".", color=colors[name], ms=3, label=name
        )
        if d.normals is not None:
            a0.quiver(
                d.points[:, 0] * 100,
                d.points[:, 1] * 100,
                d.normals[:, 0],
                d.normals[:, 1],
                color=colors[name],
                scale=12,
                width=0.008,
            )
    a0.set_title("object and observations", fontsize=9)
    a0.legend(fontsize=7, loc="upper left")
    a0.set_aspect("equal")
    a0.set_xlim(ext[:2])
    a0.set_ylim(ext[2:])
    axes[1, 0].axis("off")
    for j, case in enumerate(cases, start=1):
        c = res["cases"][case]
        f = c["mean"].reshape(r, r)
        ax = axes[0, j]
        ax.imshow((f < 0).T, origin="lower", extent=ext, cmap="Greys", vmin=0, vmax=1.4)
        ax.contour(ax_x, ax_y, ftrue.T, [0.0], colors="tab:blue", linewidths=0.8, linestyles="--")
        for name in c["sensors"]:
            d = res["sensors"][name]
            ax.plot(d.points[:, 0] * 100, d.points[:, 1] * 100, ".", color=colors[name], ms=3)
        ax.set_title(f"{case}: sim. {c['similarity']:.2f}, IoU {c['iou']:.2f}", fontsize=9)
        ax2 = axes[1, j]
        im = ax2.imshow(
            c["sd"].reshape(r, r).T, origin="lower", extent=ext, cmap="viridis", vmin=0, vmax=1
        )
        ax2.contour(ax_x, ax_y, ftrue.T, [0.0], colors="w", linewidths=0.6, linestyles="--")
        ax2.set_title(f"sd, on the surface {c['mean_sd_on_surface']:.3f}", fontsize=9)
    for ax in axes.ravel():
        ax.tick_params(labelsize=7)
    fig.colorbar(im, ax=axes[1, 1:].tolist(), shrink=0.8, label="posterior sd of f")
    fig.suptitle(
        "Stereo (5 mm along ray), laser (1 mm), touch (0.5 mm, normals): alone and fused "
        "(axes in cm; dashed: true surface)",
        fontsize=10,
    )
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [out_dir / "fusion.png", out_dir / "fusion.svg"]
    fig.savefig(paths[0], dpi=120)
    fig.savefig(paths[1])
    plt.close(fig)
    with open(out_dir / "fusion.csv", "w") as fh:
        fh.write("case,sensors,n_points,similarity,iou,mean_sd_on_surface\n")
        for case, c in res["cases"].items():
            fh.write(
                f"{case},{'+'.join(c['sensors'])},{c['n_points']},{c['similarity']:.6g},"
                f"{c['iou']:.6g},{c['mean_sd_on_surface']:.6g}\n"
            )
    metrics = {
        case: {k: v for k, v in c.items() if k not in ("mean", "sd")}
        for case, c in res["cases"].items()
    }
    stats = fusion_statistics(range(seed, seed + n_seeds), resolution=80)
    with open(out_dir / "fusion_seeds.csv", "w") as fh:
        fh.write("seed,case,similarity,iou,mean_sd_on_surface\n")
        for row in stats["rows"]:
            fh.write(
                f"{row['seed']},{row['case']},{row['similarity']:.6g},{row['iou']:.6g},"
                f"{row['mean_sd_on_surface']:.6g}\n"
            )
    return {
        "paths": [str(p) for p in paths]
        + [str(out_dir / "fusion.csv"), str(out_dir / "fusion_seeds.csv")],
        "cases": metrics,
        "median_over_seeds": stats["median"],
    }


def fusion_statistics(seeds: Any, resolution: int = 80) -> dict[str, Any]:
    """The metrics of every case for several seeds (new sensor noise and touch places each) and
    their medians per case: one seed's figure can be lucky or unlucky."""
    rows = []
    for s in seeds:
        res = fusion_experiment(int(s), resolution)
        for case, c in res["cases"].items():
            rows.append(
                {
                    "seed": int(s),
                    "case": case,
                    "similarity": c["similarity"],
                    "iou": c["iou"],
                    "mean_sd_on_surface": c["mean_sd_on_surface"],
                }
            )
    median = {}
    for case in dict.fromkeys(r["case"] for r in rows):
        sel = [r for r in rows if r["case"] == case]
        median[case] = {
            k: float(np.median([r[k] for r in sel]))
            for k in ("similarity", "iou", "mean_sd_on_surface")
        }
    return {"rows": rows, "median": median}
