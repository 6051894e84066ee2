"""Figures (matplotlib, Agg). Each function takes logs or arrays and returns the Figure it drew."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

__all__ = ["plot_grasp_rollout"]

#: Tasks whose precisions the rollout figure shows, in this order.
ROLLOUT_PRECISIONS = (
    "palm_position",
    "hand_axis",
    "opposition",
    "tip_surface",
    "tip_alignment",
    "proximal_alignment",
)


def plot_grasp_rollout(
    log: Mapping[str, np.ndarray], title: str = "", path: str | Path | None = None
):
    """Three panels over time for a ``controller.rollout`` log: f at the palm and the three tips,
    the precisions rho of the f-blended tasks (first row of each, log scale), and the palm speed
    (m/s, it must fall as f(palm) does). Saved to ``path`` when given."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.asarray(log["t"])
    fig, axes = plt.subplots(3, 1, figsize=(7.0, 8.0), sharex=True)
    ax = axes[0]
    ax.plot(t, log["palm_f"], color="k", label="palm centre")
    tip_f = np.asarray(log["tip_f"])
    for k, name in enumerate(("finger 1 tip", "finger 2 tip", "thumb tip")):
        ax.plot(t, tip_f[:, k], label=name)
    ax.axhline(0.0, color="0.6", lw=0.8)
    ax.set_ylabel("f")
    ax.legend(loc="upper right", fontsize=8)
    ax = axes[1]
    for name in ROLLOUT_PRECISIONS:
        key = f"{name}/rho"
        if key in log:
            ax.plot(t, np.maximum(np.asarray(log[key])[:, 0], 1e-3), label=name)
    ax.set_yscale("log")
    ax.set_ylabel("precision rho (first row)")
    ax.legend(loc="center right", fontsize=8, ncol=2)
    ax = axes[2]
    ax.plot(t, log["palm_speed"], color="k")
    ax.set_ylabel("palm speed (m/s)")
    ax.set_xlabel("time (s)")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=120)
    return fig
