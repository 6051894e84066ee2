"""``gpis-grasp demo``, the main job: one simulated grasp of the default scene (the can at the
default table position), written out as a summary, figures and an HTML replay.

Outputs in ``--out`` (default ``out/demo``): ``summary.json`` (success or why the grasp failed,
times, touches, shape metric), ``scene.png`` (the scene at key moments: robot, object, current
shape estimate), ``potential.png`` (f at the palm and the fingertips over time),
``precisions.png`` (task precisions over time), ``palm_speed.png``, ``pressure.png`` and
``replay.html`` (self-contained: open it in a browser).
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from gpis_grasp.grasp.config import MODE_PRESETS
from gpis_grasp.objects import DEFAULT_OBJECT, OBJECTS
from gpis_grasp.scene import (
    DEFAULT_PLACEMENT,
    TABLE_CENTRE_XY,
    TABLE_SIZE,
    TABLE_TOP_Z,
    Placement,
)

__all__ = ["MODES", "MODE_HELP", "add_arguments", "outcome_lines", "run", "write_outputs"]

#: The modes of ``GraspConfig.mode``, and their help text (from the presets' descriptions).
MODES = tuple(MODE_PRESETS)
MODE_HELP = "the potential the controller follows. " + "; ".join(
    f"{name}: {preset.description}" for name, preset in MODE_PRESETS.items()
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", type=Path, default=Path("out/demo"), help="output directory")
    p.add_argument(
        "--object", default=DEFAULT_OBJECT, choices=sorted(OBJECTS), help="object to grasp"
    )
    p.add_argument("--x", type=float, default=DEFAULT_PLACEMENT.x, help="object x on the table (m)")
    p.add_argument("--y", type=float, default=DEFAULT_PLACEMENT.y, help="object y on the table (m)")
    p.add_argument("--yaw", type=float, default=DEFAULT_PLACEMENT.yaw, help="object yaw (rad)")
    p.add_argument(
        "--mode",
        default="gpis",
        choices=MODES,
        help=MODE_HELP,
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the sensor noise")
    p.add_argument(
        "--explore",
        type=int,
        default=0,
        metavar="K",
        help="K touches chosen by the estimate before the grasp (0: none, the paper's loop)",
    )
    p.add_argument(
        "--strategy",
        default="active",
        help="how the --explore touches are chosen: active (largest variance), "
        "expected-reduction or random",
    )
    p.add_argument(
        "--no-noise", action="store_true", help="perfect perception (no stereo depth noise)"
    )
    p.add_argument(
        "--attempts",
        type=int,
        default=None,
        metavar="K",
        help="grasps at most: another after one the robot senses failed (default: RegraspConfig's)",
    )
    p.add_argument(
        "--require-success",
        action="store_true",
        help="exit with status 1 when the grasp fails (without it: 0 once the files are written; "
        "the outcome is printed and in summary.json)",
    )


def _table_mesh() -> tuple[np.ndarray, np.ndarray]:
    sx, sy, th = TABLE_SIZE
    cx, cy = TABLE_CENTRE_XY
    z = TABLE_TOP_Z
    v = np.array(
        [
            [cx - sx / 2, cy - sy / 2, z],
            [cx + sx / 2, cy - sy / 2, z],
            [cx + sx / 2, cy + sy / 2, z],
            [cx - sx / 2, cy + sy / 2, z],
        ]
    )
    return v, np.array([[0, 1, 2], [0, 2, 3]])


def _scene_figure(result: Any, path: Path, title: str) -> None:
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    from gpis_grasp.replay import object_mesh
    from gpis_grasp.robot import DRAW_CHAINS

    wanted = ["start", "first touch", "grasp", "timeout", "lifted", "held"]
    snaps = [s for w in wanted for s in result.snapshots if s["tag"] == w][:4]
    ov, of = object_mesh(result.obj)
    fig = plt.figure(figsize=(4.2 * len(snaps), 4.6), layout="constrained")
    for k, s in enumerate(snaps):
        ax = fig.add_subplot(1, len(snaps), k + 1, projection="3d")
        T = np.asarray(s["object"])
        w = ov @ T[:3, :3].T + T[:3, 3]
        ax.plot_trisurf(
            w[:, 0], w[:, 1], w[:, 2], triangles=of, color="tab:blue", alpha=0.8, linewidth=0
        )
        est = [e for e in result.estimates if e["t"] <= s["t"] + 1e-9]
        if est and len(est[-1]["faces"]):
            e = est[-1]
            ax.plot_trisurf(
                e["verts"][:, 0],
                e["verts"][:, 1],
                e["verts"][:, 2],
                triangles=e["faces"],
                color="tab:green",
                alpha=0.3,
                linewidth=0,
            )
        for ci, chain in enumerate(DRAW_CHAINS):
            p = np.array([s["links"][n] for n in chain])
            ax.plot(
                p[:, 0],
                p[:, 1],
                p[:, 2],
                color="0.4" if ci == 0 else "tab:orange",
                lw=3 if ci == 0 else 2,
            )
        t = np.reshape(s["touches"], (-1, 3))
        if len(t):
            ax.scatter(t[:, 0], t[:, 1], t[:, 2], color="red", s=12)
        c = np.asarray(result.summary["object_start"])
        ax.set_xlim(c[0] - 0.2, c[0] + 0.2)
        ax.set_ylim(c[1] - 0.2, c[1] + 0.2)
        ax.set_zlim(TABLE_TOP_Z - 0.02, TABLE_TOP_Z + 0.38)
        xx, yy = np.meshgrid([c[0] - 0.2, c[0] + 0.2], [c[1] - 0.2, c[1] + 0.2])
        ax.plot_surface(xx, yy, np.full_like(xx, TABLE_TOP_Z), color="tan", alpha=0.4)
        ax.set_title(f"{s['tag']} (t = {s['t']:.2f} s)")
        ax.view_init(elev=22, azim=-60)
    fig.suptitle(title)
    key = [
        Patch(color="tab:blue", alpha=0.8, label="object"),
        Patch(color="tab:green", alpha=0.3, label="shape estimate at that moment"),
        Line2D([], [], color="0.4", lw=3, label="arm"),
        Line2D([], [], color="tab:orange", lw=2, label="fingers"),
        Line2D([], [], color="red", marker="o", ls="", ms=4, label="touches used"),
    ]
    fig.legend(handles=key, loc="outside lower center", ncols=len(key), frameon=False)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _task_style(k: int) -> tuple[Any, str]:
    """Colour and line style of the k-th task: the 20 colours of tab20, dark shades before light
    ones, and a line style that changes with every task, so neighbours differ in both."""
    import matplotlib

    colour = matplotlib.colormaps["tab20"]((2 * k) % 20 + (k // 10) % 2)
    return colour, ("-", "--", "-.", ":")[k % 4]


def _series_figures(result: Any, out: Path) -> list[Path]:
    import matplotlib.pyplot as plt

    log = result.log
    t = np.asarray(log["t"])
    reach = [i for i, ph in enumerate(log["phase"]) if ph == "reach"]
    tr = t[reach]
    entries = {k: v[reach] for k, v in log["tasks"].items()}
    paths = []
    events = [
        (e["t"], e["event"])
        for e in result.events
        if e["event"] in ("first touch", "grasp", "timeout", "lifted")
    ]

    def marks(ax: Any) -> None:
        """Dotted lines at the events inside the plotted time span, labelled in the margin
        above the plot (off the data); events closer than 2.5 % of the span share a label, and
        labels that would overlap stack in rows."""
        lo, hi = ax.get_xlim()
        groups: list[tuple[float, list[str]]] = []
        for te, name in events:
            if not lo <= te <= hi:
                continue
            ax.axvline(te, color="0.6", ls=":", lw=1)
            if groups and te - groups[-1][0] < 0.025 * (hi - lo):
                groups[-1][1].append(name)
            else:
                groups.append((te, [name]))
        ax.set_xlim(lo, hi)
        renderer = ax.figure.canvas.get_renderer()
        taken: list[tuple[float, float, int]] = []  # label extents (display x) and their row
        for te, names in groups:
            label = ax.annotate(
                ", ".join(names),
                (te, 1.0),
                xycoords=ax.get_xaxis_transform(),
                xytext=(0, 2),
                textcoords="offset points",
                fontsize=7,
                ha="center",
                va="bottom",
                color="0.3",
            )
            box = label.get_window_extent(renderer)
            row = 0
            while any(r == row and box.x0 < x1 + 3 and box.x1 > x0 - 3 for x0, x1, r in taken):
                row += 1
            label.xyann = (0, 2 + 9 * row)
            taken.append((box.x0, box.x1, row))
        if taken:
            rows = 1 + max(r for _, _, r in taken)
            ax.set_title(ax.get_title(), pad=4 + 9 * rows)

    fig, ax = plt.subplots(figsize=(7, 3.5))
    if entries:
        ax.plot(tr, entries["palm_f"], label="palm centre", lw=2)
        tips = entries["tip_f"]
        for k, name in enumerate(("finger 1 tip", "finger 2 tip", "thumb tip")):
            ax.plot(tr, tips[:, k], label=name)
    ax.axhline(0, color="k", lw=0.5)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("f")
    ax.set_title("potential f at the palm and the fingertips")
    ax.legend(fontsize=8)
    marks(ax)
    fig.tight_layout()
    paths.append(out / "potential.png")
    fig.savefig(paths[-1], dpi=100)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(9, 4.0), layout="constrained")
    if entries:
        names = sorted(k[:-4] for k in entries if k.endswith("/rho"))
        for k, name in enumerate(names):
            rho = entries[name + "/rho"].reshape(len(tr), -1).mean(axis=1)
            if np.any(rho > 0):
                colour, style = _task_style(k)
                ax.semilogy(tr, np.maximum(rho, 1e-3), label=name, color=colour, ls=style)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("precision rho (mean over rows)")
    ax.set_title("task precisions in the reach (shown at least 1e-3)")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0)
    marks(ax)
    paths.append(out / "precisions.png")
    fig.savefig(paths[-1], dpi=100)
    plt.close(fig)

    palm = np.asarray(log["palm_position"])
    speed = np.r_[0.0, np.linalg.norm(np.diff(palm, axis=0), axis=1) / np.maximum(np.diff(t), 1e-9)]
    fig, ax = plt.subplots(figsize=(7, 3.0))
    ax.plot(t, speed)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("m/s")
    ax.set_title("palm-centre speed")
    marks(ax)
    fig.tight_layout()
    paths.append(out / "palm_speed.png")
    fig.savefig(paths[-1], dpi=100)
    plt.close(fig)

    from gpis_grasp.robot import PAD_ORDER

    fig, ax = plt.subplots(figsize=(7, 3.0))
    pr = np.asarray(log["pressure"])
    for k, name in enumerate(PAD_ORDER):
        ax.plot(t, pr[:, k], label=name)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("pad total (fraction of full scale)")
    ax.set_title("tactile pads")
    ax.legend(fontsize=7, ncol=2)
    marks(ax)
    fig.tight_layout()
    paths.append(out / "pressure.png")
    fig.savefig(paths[-1], dpi=100)
    plt.close(fig)
    return paths


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (np.floating, float)):
        return None if not math.isfinite(float(x)) else float(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    return x


def _shape_figure(result: Any, path: Path, title: str) -> bool:
    """The estimate when perceived and at the end (its last metric) on a horizontal and a
    vertical plane through the object, inside shaded, with the true outline. False when no
    estimate was captured."""
    import matplotlib.pyplot as plt

    est = [e for e in result.estimates if "slices" in e]
    if not est:
        return False
    first, last = est[0], est[-1]
    fig, axes = plt.subplots(2, 2, figsize=(8, 7.5), layout="constrained")
    touches = np.reshape(result.observations.get("touches", np.zeros((0, 3))), (-1, 3))
    for col, e in enumerate((first, last)):
        for row, (plane, (a, b)) in enumerate({"xy": (0, 1), "xz": (0, 2)}.items()):
            ax = axes[row, col]
            u, v, f, true = e["slices"][plane]
            ax.contourf(u, v, f, levels=[-1e9, 0.0], colors=["tab:green"], alpha=0.35)
            ax.contour(u, v, f, levels=[0.0], colors=["tab:green"], linewidths=1.5)
            ax.contour(u, v, true, levels=[0.0], colors=["k"], linewidths=1.0)
            if col == 1 and len(touches):
                ax.scatter(touches[:, a], touches[:, b], color="red", s=10, zorder=3)
            ax.set_aspect("equal")
            ax.set_xlabel("x (m)")
            ax.set_ylabel("y (m)" if plane == "xy" else "z (m)")
            when = "perceived" if col == 0 else f"final ({e['tag']})"
            ax.set_title(
                f"{when}, {'horizontal' if plane == 'xy' else 'vertical'} slice: "
                f"similarity {e['similarity']:.2f}",
                fontsize=9,
            )
    fig.suptitle(f"{title}\nshape estimate (green, inside shaded) and the object (black)")
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return True


def write_outputs(result: Any, out: Path, title: str) -> dict[str, Path]:
    """summary.json, the PNG figures and replay.html of a grasp result into out (only
    summary.json when the grasp never started: the camera saw nothing of the object)."""
    import matplotlib

    matplotlib.use("Agg")
    from gpis_grasp.replay import write_replay
    from gpis_grasp.robot import DRAW_CHAINS

    out.mkdir(parents=True, exist_ok=True)
    files: dict[str, Path] = {}
    summary = dict(result.summary)
    summary["events"] = result.events
    summary["metrics"] = result.log["metrics"]
    files["summary"] = out / "summary.json"
    files["summary"].write_text(json.dumps(_jsonable(summary), indent=2))
    if not result.snapshots:
        return files
    files["scene"] = out / "scene.png"
    _scene_figure(result, files["scene"], title)
    if _shape_figure(result, out / "shape.png", title):
        files["shape"] = out / "shape.png"
    for p in _series_figures(result, out):
        files[p.stem] = p
    files["replay"] = write_replay(
        out / "replay.html",
        result.snapshots,
        result.obj,
        result.estimates,
        title,
        DRAW_CHAINS,
        _table_mesh(),
        np.asarray(result.summary["object_start"]) + [0.0, 0.0, 0.1],
    )
    return files


def _finite(x: Any) -> bool:
    return isinstance(x, (int, float, np.floating, np.integer)) and math.isfinite(float(x))


def outcome_lines(summary: Mapping[str, Any]) -> tuple[str, str]:
    """("SUCCESS" or "FAILED: <why>", the numbers that matter) of a grasp summary. What a failed
    grasp never measured (no grasp: no time to grasp, no lift) is left out rather than shown as
    nan; a failed grasp's lift and drift are shown against the limits they missed."""
    s = summary
    cfg = s.get("config") or {}
    ok = bool(s["success"])
    failure = s.get("failure")
    outcome = "SUCCESS" if ok else (f"FAILED: {failure}" if failure else "FAILED")
    parts = []
    failures = s.get("attempt_failures") or []
    if len(failures) > 1:
        earlier = "; ".join(f"{k + 1}: {f}" for k, f in enumerate(failures[:-1]))
        parts.append(f"attempt {len(failures)} (earlier {earlier})")
    if _finite(s.get("time_to_grasp")):
        parts.append(f"time to grasp {s['time_to_grasp']:.2f} s")
    elif not s.get("grasp_triggered") and _finite(cfg.get("reach", {}).get("timeout")):
        parts.append(f"no grasp within {cfg['reach']['timeout']:g} s")
    if not ok and not s.get("grasp_triggered"):
        first = s.get("time_to_first_touch")
        parts.append(f"first touch at {first:.2f} s" if _finite(first) else "no touch")
    if s.get("exploration"):
        parts.append(f"explored with {s['explore_touches']} of {len(s['exploration'])} touches")
    parts.append(f"touches used {s['touches_used']}")
    if _finite(s.get("lift_height")):
        need = cfg.get("lift", {}).get("min_height")
        limit = f" (needs >= {need:g} m)" if not ok and _finite(need) else ""
        parts.append(f"lift {s['lift_height']:.3f} m{limit}")
    if _finite(s.get("drift")):
        most = cfg.get("lift", {}).get("max_drift")
        limit = f" (at most {most:g} m)" if not ok and _finite(most) else ""
        parts.append(f"drift {s['drift']:.4f} m{limit}")
        if not ok and _finite(s.get("hold_drift")):
            parts.append(f"of it in the hold {s['hold_drift']:.4f} m")
    if _finite(s.get("similarity_perceived")) and _finite(s.get("similarity_final")):
        parts.append(
            f"shape similarity {s['similarity_perceived']:.2f} -> {s['similarity_final']:.2f}"
        )
    return outcome, ", ".join(parts)


def run(args: argparse.Namespace) -> int:
    from gpis_grasp.grasp import ExploreConfig, GraspConfig, RecordConfig, run_grasp
    from gpis_grasp.perception import PerceptionConfig

    try:
        explore = ExploreConfig(touches=args.explore, strategy=args.strategy)
    except ValueError as e:
        raise SystemExit(f"--explore/--strategy: {e}") from None
    cfg = GraspConfig(
        obj=args.object,
        placement=Placement(args.x, args.y, args.yaw),
        mode=args.mode,
        seed=args.seed,
        perception=PerceptionConfig(noise=not args.no_noise),
        explore=explore,
        record=RecordConfig(capture_estimates=True),
    )
    if args.attempts is not None:
        try:
            cfg = cfg.with_parts(regrasp={"attempts": args.attempts})
        except ValueError as e:
            raise SystemExit(f"--attempts: {e}") from None
    result = run_grasp(cfg)
    s = result.summary
    outcome, numbers = outcome_lines(s)
    title = (
        f"gpis-grasp demo: {args.object} at ({args.x:.2f}, {args.y:.2f}), mode {args.mode}: "
        + outcome
    )
    files = write_outputs(result, args.out, title)
    print(title)
    print(f"  {numbers}")
    print(f"  simulated {s['simulated_time']:.1f} s in {s['wall_time']:.1f} s wall")
    for name, path in files.items():
        print(f"  {name:11s} {path}")
    if "replay" in files:
        print(f"open {files['replay'].resolve()} in a browser to watch the replay")
    return 1 if args.require_success and not s["success"] else 0
