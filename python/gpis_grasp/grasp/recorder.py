"""What a grasp records: a log per control step, events, replay frames and the shape metrics.

Recording is evaluation, not part of the robot's loop: nothing here changes what the robot does.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

import gpis_grasp as gg
from gpis_grasp.perception import is_gpis
from gpis_grasp.robot import DRAW_CHAINS

__all__ = ["LOG_KEYS", "RecordConfig", "Recorder", "shape_metric"]

#: The per-control-step log's keys (GraspResult.log).
LOG_KEYS = (
    "t",
    "phase",
    "q",
    "q_cmd",
    "dq",
    "pressure",
    "pad_force",
    "palm_position",
    "object_position",
    "contacts",
    "gpis_size",
    "touches_used",
    "object_offset",
    "tasks",
)


@dataclass(frozen=True)
class RecordConfig:
    """What the recorder keeps besides the per-step log."""

    #: s between shape-metric evaluations while reaching, and at every touch batch; math.inf:
    #: only when perceived and at the grasp
    metric_every: float = 1.0
    metric_resolution: int = 24  #: grid points per axis of the shape metric
    snapshot_every: float = 0.25  #: s between replay frames
    capture_estimates: bool = False  #: keep the estimate's zero level set at each metric moment

    def __post_init__(self) -> None:
        if not (self.metric_every > 0 and self.snapshot_every > 0):
            raise ValueError(
                "RecordConfig.metric_every and snapshot_every must be positive (inf: never), got "
                f"{self.metric_every!r}, {self.snapshot_every!r}"
            )
        if self.metric_resolution < 2:
            raise ValueError(
                f"RecordConfig.metric_resolution must be >= 2, got {self.metric_resolution!r}"
            )


def shape_metric(potential: Any, scene: Any, resolution: int = 24) -> dict:
    """The paper's similarity and the volume IoU of the estimate against the true shape at its
    placement (grid over the object's box with a margin)."""
    b = scene.bounds()
    true = scene.true_shape
    return {
        "similarity": float(gg.shape_similarity(true, potential, b, resolution)),
        "iou": float(gg.volume_iou(true, potential, b, resolution)),
    }


class Recorder:
    """One grasp's record. Times are s since :meth:`start` (the end of perception).

    potential: the shape estimate (its size and the metrics); offset: the tracker's current
    estimate of how far the object moved since it was perceived (touches and estimates are drawn
    where the controller sees the object); touches: the touches used so far (estimate frame)."""

    def __init__(
        self,
        cfg: RecordConfig,
        scene: Any,
        potential: Any,
        offset: Callable[[], np.ndarray],
        touches: Callable[[], np.ndarray],
    ) -> None:
        self.cfg = cfg
        self.scene = scene
        self.sim = scene.sim
        self.potential = potential
        self.is_gpis = is_gpis(potential)
        self.offset = offset
        self.touches = touches
        self.log: dict[str, list] = {k: [] for k in LOG_KEYS if k != "tasks"}
        # The controller's entries as one flat row per step (None where it did not run): a few
        # hundred numbers a step, kept compact so that long grasps stay small in memory.
        self.task_rows: list[np.ndarray | None] = []
        self.task_layout: list[tuple[str, tuple[int, ...]]] | None = None
        self.events: list[dict] = []
        self.snapshots: list[dict] = []
        self.metrics: list[dict] = []
        self.estimates: list[dict] = []
        self.metric_wall = 0.0  #: s of wall time spent on metrics since the last reset
        self.t_start = 0.0
        self.next_metric = cfg.metric_every
        self.next_snapshot = cfg.snapshot_every
        # a metric at every touch batch, unless metrics are off while reaching
        self.metric_on_touch = math.isfinite(cfg.metric_every) and cfg.metric_every < 1e6
        #: False: :meth:`metric` records nothing (a later attempt's estimate, Episode.restart)
        self.measuring = True

    def start(self) -> None:
        """Time zero: the controller takes over."""
        self.t_start = self.sim.time

    @property
    def t(self) -> float:
        return self.sim.time - self.t_start

    def gpis_size(self) -> int:
        return int(self.potential.num_observations) if self.is_gpis else 0

    def event(self, name: str, **fields: Any) -> None:
        self.events.append({"t": self.t, "event": name, **fields})

    def snapshot(self, tag: str) -> None:
        """A replay frame: the drawn links, the object's pose, the touches."""
        poses = self.sim.link_poses()
        self.snapshots.append(
            {
                "t": self.t,
                "tag": tag,
                "links": {n: poses[n][:3, 3].tolist() for chain in DRAW_CHAINS for n in chain},
                "object": self.scene.object_pose().tolist(),
                "touches": (self.touches() + self.offset()).tolist(),
            }
        )

    def metric(self, tag: str) -> None:
        """The shape metric of the current estimate (and its zero level set when captured)."""
        if not self.measuring:
            return
        w0 = time.perf_counter()
        m = shape_metric(self.potential, self.scene, self.cfg.metric_resolution)
        m.update(t=self.t, tag=tag, gpis_size=self.gpis_size())
        self.metrics.append(m)
        if self.cfg.capture_estimates:
            v, f, _ = gg.zero_level_set(self.potential, self.scene.bounds(0.06), 28)
            self.estimates.append(
                {
                    "t": m["t"],
                    "tag": tag,
                    "similarity": m["similarity"],
                    "label": f"{tag}, {m['gpis_size']} obs, similarity {m['similarity']:.2f}",
                    "verts": v + self.offset(),
                    "faces": f,
                    "slices": self.slices(),
                }
            )
        self.metric_wall += time.perf_counter() - w0

    def slices(self, n: int = 64) -> dict:
        """The estimate and the true shape on two planes through the object's centre where it
        was placed: horizontal ('xy', at mid-height) and vertical ('xz'); each (u, v, f_estimate,
        f_true) with f (n, n) on the grid of u (n,) and v (n,)."""
        from gpis_grasp.levelset import potential_values

        lo, hi = self.scene.bounds(0.03)
        c = 0.5 * (lo + hi)
        out = {}
        for name, (a, b) in {"xy": (0, 1), "xz": (0, 2)}.items():
            u, v = np.linspace(lo[a], hi[a], n), np.linspace(lo[b], hi[b], n)
            U, V = np.meshgrid(u, v)
            pts = np.tile(c, (U.size, 1))
            pts[:, a], pts[:, b] = U.ravel(), V.ravel()
            est = potential_values(self.potential, pts).reshape(n, n)
            true = np.asarray(self.scene.true_shape(pts)).reshape(n, n)
            out[name] = (u, v, est, true)
        return out

    def step(self, phase: str, q_cmd: np.ndarray, state: Any, tasks: dict | None = None) -> None:
        """One control step's log entry (state: the tactile reading after the step)."""
        sim, log = self.sim, self.log
        log["t"].append(self.t)
        log["phase"].append(phase)
        log["q"].append(sim.q())
        log["q_cmd"].append(np.asarray(q_cmd, dtype=float))
        log["dq"].append(sim.dq())
        log["pressure"].append(state.totals)
        log["pad_force"].append(state.force)
        log["palm_position"].append(sim.link_pose("palm_centre")[:3, 3])
        log["object_position"].append(self.scene.object_pose()[:3, 3])
        log["contacts"].append(int(len(state.touch_pads)))
        log["gpis_size"].append(self.gpis_size())
        log["touches_used"].append(len(self.touches()))
        log["object_offset"].append(self.offset())
        self.task_rows.append(None if tasks is None else self._task_row(tasks))

    def _task_row(self, tasks: dict) -> np.ndarray:
        values = [np.asarray(v, dtype=float) for v in tasks.values()]
        layout = [(k, v.shape) for k, v in zip(tasks, values)]
        if self.task_layout is None:
            self.task_layout = layout
        elif layout != self.task_layout:
            raise ValueError("every step's tasks entry must have the same keys and shapes")
        return np.concatenate([v.ravel() for v in values])

    def frame_due(self, tag: str) -> None:
        """A replay frame when snapshot_every has passed since the last."""
        if self.t >= self.next_snapshot:
            self.snapshot(tag)
            self.next_snapshot += self.cfg.snapshot_every

    def metric_due(self, tag: str, touched: bool) -> None:
        """A metric when metric_every has passed since the last, or at a touch batch."""
        if self.t >= self.next_metric or (touched and self.metric_on_touch):
            self.metric(tag)
            self.next_metric = self.t + self.cfg.metric_every

    def arrays(self) -> dict:
        """The log as arrays over control steps ('phase' stays a list of names), with the
        metrics. 'tasks' maps each controller log key (ReachGraspController.log_entry) to an array
        (steps, ...), NaN at the steps where the controller did not run."""
        out: dict[str, Any] = {k: (np.array(v) if k != "phase" else v) for k, v in self.log.items()}
        out["tasks"] = self._task_arrays()
        out["metrics"] = self.metrics
        return out

    def _task_arrays(self) -> dict[str, np.ndarray]:
        if self.task_layout is None:
            return {}
        width = sum(int(np.prod(shape)) for _, shape in self.task_layout)
        table = np.full((len(self.task_rows), width), np.nan)
        for i, row in enumerate(self.task_rows):
            if row is not None:
                table[i] = row
        out, start = {}, 0
        for key, shape in self.task_layout:
            size = int(np.prod(shape))
            out[key] = table[:, start : start + size].reshape((len(self.task_rows), *shape))
            start += size
        return out
