"""Exploration before the grasp: K touches chosen by the estimate, fused as they happen (the
paper's closing idea, sensing where the GPIS is least certain).

Each touch cycle: candidates on the current estimate's surface
(:func:`~gpis_grasp.explore.surface_candidates`: above the table, not facing it, away from
estimated edges), one chosen by the strategy (:mod:`gpis_grasp.explore`) from the variance of
the estimate conditioned on the stereo view too (:func:`uncertainty_model`), touched by one
fingertip (:class:`~gpis_grasp.touch.TouchMotion`), the touch the pads read fused into the
estimate (the grasp's :class:`~gpis_grasp.perception.TouchFusion`: its noise, the tracker's
frame; registration off) and the estimate refitted to the view and every touch
(:meth:`~gpis_grasp.grasp.episode.Episode.refit`); then the camera looks again (the tracker
follows an object the touch moved). A target no finger reaches is reported and the next
candidate tried, its neighbourhood excluded; a touch that missed or was blocked counts as a
cycle (the hand moved) and its neighbourhood is excluded too, and so does one whose pads read
after the camera saw the object move (``pushed``: the finger met it beside its pad first; the
reading is not fused); a touch that pushed the object
more than ``stop_moved`` ends the exploration, and so does one after which the camera finds the
object nowhere in its view (knocked off the table: the episode is ``lost``, no grasp follows).
Then the arm returns to the start posture and Algorithm 1 runs on the refined estimate; after its
squeeze the estimate is refitted once more with the grasp's touches where the explored estimate
is smooth (``grasp_touch_min_radius``). Why each choice: docs/exploration.md.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from gpis_grasp.explore import STRATEGIES, Candidates, make_strategy, surface_candidates
from gpis_grasp.grasp.phases import drive
from gpis_grasp.scene import TABLE_TOP_Z
from gpis_grasp.touch import TOUCH_STATUSES, TouchConfig, TouchMotion

if TYPE_CHECKING:
    from gpis_grasp.grasp.episode import Episode

__all__ = [
    "CYCLE_STATUSES",
    "ExploreConfig",
    "curvature",
    "explore",
    "return_to_start",
    "uncertainty_model",
]

#: What a touch cycle ended as: a touch's status (gpis_grasp.touch.TOUCH_STATUSES), "pushed" (the
#: pads read, but the camera saw the object move before they did: not fused) or "no candidate
#: left".
CYCLE_STATUSES = TOUCH_STATUSES[:1] + ("pushed",) + TOUCH_STATUSES[1:] + ("no candidate left",)


@dataclass(frozen=True)
class ExploreConfig:
    """How many touches before the grasp, and how they are chosen."""

    touches: int = 0  #: K touch cycles before the grasp (0: none, the paper's loop)
    strategy: str = "active"  #: a key of gpis_grasp.explore.STRATEGIES
    resolution: int = 24  #: marching-cubes points per axis of the candidates' box
    max_candidates: int = 300
    margin: float = 0.05  #: m around the stereo points' extent: the candidates' box
    min_height: float = 0.03  #: m above the table top a candidate keeps (the fingertip below it)
    #: candidates whose estimated normal points further down than this (its z) are skipped: a
    #: fingertip cannot reach under the object, and on the way down to the lower half of a ball
    #: it passes the widest part at the standoff from the estimate, which a one-view estimate
    #: may put too far in. On the tuning sets (base seeds 7 and 11, 10 balls each, 8 active
    #: touches, then the grasp) -0.3 grasped 17 of 20 balls (two were met by the descending
    #: fingertip and rolled off the table), -0.1 all 20 (docs/exploration.md)
    min_normal_z: float = -0.1
    #: m: candidates where the estimate curves tighter than this (its largest principal
    #: curvature) are skipped: at an edge the estimated normal is least reliable and a fingertip
    #: meets the object with its side, unfelt, and pushes it
    min_radius: float = 0.012
    #: m: ... and those this close to such an edge (the pad's half width and a margin for the
    #: edge's error: a corner of the object then meets the pad, not the finger's side)
    edge_clearance: float = 0.015
    attempts: int = 5  #: candidates tried per cycle before it is given up
    #: m around a target no longer chosen: one unreachable or missed, or touched farther than
    #: this from where the contact was read (another part of the hand met the object first)
    exclusion: float = 0.02
    return_time: float = 1.5  #: s to move back to the start posture after the last touch
    #: the exploration's touches fused with their normals (the pad's at the contact), or value only
    normals: bool = False
    #: ... and not registered to the estimate: one light touch cannot tell a shape error from a
    #: moved object (the tracker follows a moved one)
    register: bool = False
    #: after every touch the estimate is fitted anew to the stereo view and all touches (the
    #: view superquadric pinned by them): a touch then corrects the shape's size and pose, not
    #: only the surface within a length scale of it; and so after the grasp's squeeze, with the
    #: grasp's touches too (GraspConfig.refit_after_squeeze)
    refit: bool = True
    #: m: the camera's look after a touch follows the object once it finds it this far from
    #: where it was tracked (finer than the reach's looks: the hand is out of the way)
    moved_deadband: float = 0.008
    #: m: a cycle after which the camera finds the object this much further away ends the
    #: exploration (a touch that pushes that far may next tip the object over)
    stop_moved: float = 0.02
    #: m: the camera also looks when the fingertip stands at the pre-touch pose and at the touch's
    #: first contact; a reading taken when the object had moved farther than this between the
    #: two is not fused (the cycle is ``pushed``): the finger met the object beside its pad and
    #: pushed it, unfelt, before the pad read (a tall box tips and falls back upright when the
    #: finger retracts, so the look after the touch finds it where it was). math.inf: no looks.
    #: On the tuning sets (base seeds 7 and 11, 20 boxes each, 8 active touches) the camera's
    #: measure of the motion was within 3.1 mm of the simulation's for pushes of 7-15 mm, and
    #: at most 6.6 mm for the objects that moved less than 1 mm (docs/exploration.md)
    push_tolerance: float = 0.005
    #: the approach goes on past the target for this many posterior standard deviations of the
    #: surface's position there (the uncertainty model's, in m: sd of f over the normal scale),
    #: at least touch.overshoot and at most max_overshoot (m): where the estimate is unsure, the
    #: object may lie deeper than the estimated surface (0: always touch.overshoot). On the
    #: tuning set (base seed 7, 12 boxes, 8 active touches) 2 cut the misses from 28% to 16% and
    #: raised the 5% tail of the similarity from 0.29 to 0.69 (docs/exploration.md)
    search_sd: float = 2.0
    max_overshoot: float = 0.06
    #: m: the approach slows to touch.approach_speed search_sd standard deviations before the
    #: target, and at least this far before it (closer in at touch.lead_speed)
    min_slow: float = 0.005
    #: a missed touch's path (the touching point's, from the pre-touch point to as deep as it
    #: went) is kept outside the refitted view superquadric when the camera's look after it
    #: finds the object where it was: nothing was there. On two tuning sets of 12 boxes (base
    #: seeds 7 and 11, 8 active touches) the median similarity stayed (0.86, 0.84) and the 5%
    #: tail rose (0.69 -> 0.70, 0.52 -> 0.64; docs/exploration.md)
    misses_as_free_space: bool = True
    #: m: the refit after the grasp's squeeze fits a touch of the grasp only where the explored
    #: estimate curves less tightly than this (its largest principal curvature at the touch's
    #: foot on its surface; None: every touch). The fingers close on a box near its edges, and a
    #: value-only touch there pulls the smooth estimate out over a length scale (the reason the
    #: exploration's candidates avoid edges, min_radius). The grasp is the same either way: the
    #: controller does not follow the estimate after the squeeze. On the tuning sets (base
    #: seeds 7 and 11, 8 active touches, 88 grasps of a box, can or ball) 0.03 raised the final
    #: similarity in 32 and lowered it in 15 (mean +0.006; 0.02: 24 and 14, +0.005;
    #: docs/exploration.md)
    grasp_touch_min_radius: float | None = 0.03
    touch: TouchConfig = field(default_factory=TouchConfig)

    def __post_init__(self) -> None:
        if not isinstance(self.touches, int) or isinstance(self.touches, bool) or self.touches < 0:
            raise ValueError(f"ExploreConfig.touches must be an int >= 0, got {self.touches!r}")
        if self.strategy not in STRATEGIES:
            raise ValueError(
                f"ExploreConfig.strategy is {self.strategy!r}, expected one of "
                f"{', '.join(STRATEGIES)}"
            )
        if not (math.isfinite(self.min_radius) and self.min_radius > 0):
            raise ValueError(f"ExploreConfig.min_radius must be positive, got {self.min_radius!r}")
        if self.attempts < 1 or self.resolution < 4 or self.max_candidates < 1:
            raise ValueError(
                "ExploreConfig.attempts must be >= 1, resolution >= 4, max_candidates >= 1"
            )
        for name in (
            "margin",
            "min_height",
            "exclusion",
            "return_time",
            "moved_deadband",
            "edge_clearance",
            "stop_moved",
            "search_sd",
            "min_slow",
        ):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"ExploreConfig.{name} must be finite and >= 0, got {v!r}")
        if not self.push_tolerance > 0:
            raise ValueError(
                f"ExploreConfig.push_tolerance must be > 0 (inf: no looks), got "
                f"{self.push_tolerance!r}"
            )
        if not (math.isfinite(self.max_overshoot) and self.max_overshoot >= self.touch.overshoot):
            raise ValueError(
                f"ExploreConfig.max_overshoot must be finite and >= touch.overshoot "
                f"({self.touch.overshoot}), got {self.max_overshoot!r}"
            )
        r = self.grasp_touch_min_radius
        if r is not None and (
            isinstance(r, bool) or not (isinstance(r, (int, float)) and math.isfinite(r) and r > 0)
        ):
            raise ValueError(
                f"ExploreConfig.grasp_touch_min_radius must be positive and finite or None, "
                f"got {r!r}"
            )
        if not isinstance(self.touch, TouchConfig):
            raise ValueError("ExploreConfig.touch must be a TouchConfig")

    def describe(self) -> dict:
        return asdict(self)


def _box(stereo_points: np.ndarray, margin: float) -> np.ndarray:
    """(2, 3) the candidates' box: the stereo points' extent and margin, down to the table."""
    lo = stereo_points.min(axis=0) - margin
    hi = stereo_points.max(axis=0) + margin
    lo[2] = TABLE_TOP_Z
    return np.stack([lo, hi])


def curvature(potential: Any, points: np.ndarray) -> np.ndarray:
    """(K,) the largest absolute principal curvature (1/m) of the potential's level set at points
    (K, 3): the shape operator (I - n n^T) H (I - n n^T) / |grad f|, n = grad f / |grad f|."""
    v = potential.evaluate(points, gradient=True, hessian=True)
    g = np.asarray(v.gradient)
    H = np.asarray(v.hessian).reshape(-1, 3, 3)
    norm = np.maximum(np.linalg.norm(g, axis=1), 1e-12)
    n = g / norm[:, None]
    P = np.eye(3)[None] - n[:, :, None] * n[:, None, :]
    S = P @ H @ P / norm[:, None, None]
    return np.abs(np.linalg.eigvalsh(0.5 * (S + S.transpose(0, 2, 1)))).max(axis=1)


def uncertainty_model(estimate: Any, stereo: Any, normal_scale: float) -> Any:
    """The GP whose posterior variance the strategies read: a copy of the estimate (its prior,
    its touches) conditioned on the stereo points too, each with its depth noise as value noise
    (through the slope normal_scale of f at the surface). A GP's variance depends on where it
    was observed and how noisily, not on the values: this one knows what the camera saw, even
    where the estimate's mean left the stereo points to its prior (the view superquadric)."""
    model = estimate.copy()
    if len(stereo):
        sigma = np.sqrt(np.linalg.eigvalsh(stereo.covariance)[:, -1])
        model.add(stereo.points, value_noise=(normal_scale * sigma) ** 2 + 1e-6)
    return model


class _PushCheck:
    """A touch's callbacks (on_step, on_touch: passed on) with the camera's looks at the
    pre-touch pose (the first approach step) and at the first contact (the reading): how far the
    object moved in between, by the tracker's fit of its translation. No looks without a
    tracker or with look False."""

    def __init__(
        self,
        ep: Episode,
        rng: np.random.Generator | None,
        on_step: Any,
        on_touch: Any,
        look: bool,
    ) -> None:
        self.ep, self.rng = ep, rng
        self.forward_step, self.forward_touch = on_step, on_touch
        self.look = look and ep.tracker is not None
        self.before: np.ndarray | None = None
        self.after: np.ndarray | None = None
        self.looked = False

    def on_step(self, phase: str, q_cmd: np.ndarray, state: Any) -> None:
        if self.look and phase == "approach" and not self.looked:
            self.looked = True
            self.before = self.ep.tracker.measure(self.ep.sim, self.rng)
        self.forward_step(phase, q_cmd, state)

    def on_touch(self, reading: Any) -> None:
        if self.look:
            self.after = self.ep.tracker.measure(self.ep.sim, self.rng)
        self.forward_touch(reading)

    @property
    def moved(self) -> float | None:
        """m the object moved between the looks, or None."""
        if self.before is None or self.after is None:
            return None
        return float(np.linalg.norm(self.after - self.before))


def explore(ep: Episode, stereo: Any) -> list[dict]:
    """Runs ep.cfg.explore.touches touch cycles on the running episode (after Episode.start) from
    its stereo reading;
    returns one record per cycle: the touch's result (gpis_grasp.touch.TouchResult.as_row), the
    candidates tried, the selection's wall time, the shape metric after it (when the recorder
    keeps metrics) and the skipped targets. Raises ValueError when the estimate has no surface
    in reach."""
    cfg = ep.cfg.explore
    rec = ep.recorder
    estimate = ep.potential  # the estimate's frame (where it was perceived)
    world = ep.tracker.potential if ep.tracker is not None else estimate
    motion = TouchMotion(ep.robot, world, TABLE_TOP_Z, cfg.touch)
    strategy = make_strategy(cfg.strategy)
    rng = np.random.default_rng([ep.cfg.seed, 2])  # its own stream: the touches' noise unchanged
    box = _box(np.asarray(stereo.points), cfg.margin)

    def on_step(phase: str, q_cmd: np.ndarray, state: Any) -> None:
        ep.note_first_touch(state)
        rec.step("explore", q_cmd, state)
        rec.frame_due("explore")

    fusion_cfg = ep.fusion.cfg
    ep.fusion.cfg = replace(fusion_cfg, normals=cfg.normals, register=cfg.register)
    # the looks for pushes: their own noise stream, the other looks' noise unchanged
    look_rng = np.random.default_rng([ep.cfg.seed, 3]) if ep.cfg.perception.noise else None
    try:
        return _explore(ep, stereo, motion, strategy, rng, box, on_step, look_rng)
    finally:
        ep.fusion.cfg = fusion_cfg


def _explore(
    ep: Episode,
    stereo: Any,
    motion: TouchMotion,
    strategy: Any,
    rng: np.random.Generator,
    box: np.ndarray,
    on_step: Any,
    look_rng: np.random.Generator | None,
) -> list[dict]:
    cfg = ep.cfg.explore
    rec, sim = ep.recorder, ep.sim
    excluded = np.zeros((0, 3))
    records: list[dict] = []
    for cycle in range(cfg.touches):
        estimate = ep.potential  # the estimate's frame (refitted after every touch)
        motion.potential = ep.tracker.potential if ep.tracker is not None else estimate
        skipped: list[dict] = []
        result = None
        missed_path = None
        moved_before_reading = None  # m, the camera's measure, when it saw both times
        readings: list[Any] = []
        w0 = time.perf_counter()
        cands = surface_candidates(
            estimate,
            box,
            cfg.resolution,
            min_z=TABLE_TOP_Z + cfg.min_height,
            max_count=cfg.max_candidates,
            rng=rng,
        )
        keep = cands.normals[:, 2] >= cfg.min_normal_z
        edge = curvature(estimate, cands.points) > 1.0 / cfg.min_radius
        if edge.any():
            d = np.linalg.norm(cands.points[:, None] - cands.points[edge][None], axis=2)
            keep &= d.min(axis=1) > cfg.edge_clearance
        model = uncertainty_model(estimate, stereo, ep.cfg.perception.normal_scale)
        select_wall = time.perf_counter() - w0
        for _ in range(cfg.attempts):
            if len(excluded):
                d = np.linalg.norm(cands.points[:, None, :] - excluded[None], axis=2).min(axis=1)
                keep &= d > cfg.exclusion
            if not keep.any():
                break
            idx = np.flatnonzero(keep)
            sub = Candidates(cands.points[idx], cands.normals[idx], cands.areas[idx])
            w1 = time.perf_counter()
            i = idx[strategy.select(model, sub, rng)]
            select_wall += time.perf_counter() - w1
            depth, slow_from = cfg.touch.overshoot, None
            if cfg.search_sd > 0.0:
                var = float(model.predict(cands.points[i][None], False, False, True).variance[0])
                sd = math.sqrt(max(var, 0.0)) / ep.cfg.perception.normal_scale
                depth = float(np.clip(cfg.search_sd * sd, cfg.touch.overshoot, cfg.max_overshoot))
                slow_from = max(cfg.search_sd * sd, cfg.min_slow)
            offset = ep.offset()
            target = cands.points[i] + offset
            top = float(cands.points[:, 2].max() + offset[2])
            check = _PushCheck(
                ep, look_rng, on_step, readings.append, math.isfinite(cfg.push_tolerance)
            )
            result = motion.touch(
                sim,
                target,
                cands.normals[i],
                top,
                ep.scene.body,
                check.on_step,
                check.on_touch,
                depth,
                slow_from,
            )
            moved_before_reading = check.moved
            if (
                result.status == "touched"
                and moved_before_reading is not None
                and moved_before_reading > cfg.push_tolerance
            ):
                readings.clear()  # read on an object the finger had moved
                result = replace(
                    result,
                    status="pushed",
                    reason=f"the camera saw the object move {1000 * moved_before_reading:.0f} mm "
                    "before the pad read",
                )
            if result.status == "touched":
                if result.error > cfg.exclusion:
                    excluded = np.vstack([excluded, cands.points[i]])
                break
            excluded = np.vstack([excluded, cands.points[i]])
            if result.status == "missed":
                p, n = cands.points[i], cands.normals[i]
                along = np.arange(-cfg.touch.standoff, depth + 1e-9, 0.005)
                missed_path = p[None] - along[:, None] * n[None]
            skipped.append(result.as_row())
            rec.event(f"touch {result.status}", target=target.tolist(), reason=result.reason)
            if result.status in ("missed", "blocked", "pushed"):
                break  # the hand moved: the cycle is spent
        # the touch was read at its first contact, before the finger could push the object: it
        # is fused where the object stood then; then the camera looks again, and the next touches
        # aim at where the object is
        fused = sum(ep.fuse(r) for r in readings) > 0
        before = ep.offset()
        moved = ep.tracker is not None and ep.tracker.look(sim, ep.track_rng, cfg.moved_deadband)
        lost = False
        if ep.tracker is not None and ep.tracker.seen < ep.tracker.config.min_points:
            # out of the region of interest: rolled away, or off the table
            lost = not ep.tracker.find(sim, ep.track_rng)
            moved = bool(np.any(ep.offset() != before))
        if moved:
            rec.event("object moved", offset=ep.tracker.offset.tolist())
        pushed_away = float(np.linalg.norm(ep.offset() - before)) > cfg.stop_moved
        row: dict[str, Any] = {
            "cycle": cycle + 1,
            "candidates": len(cands),
            "select_wall_time": select_wall,
            "skipped": skipped,
            **(result.as_row() if result is not None else {"status": "no candidate left"}),
            "fused": False,
            "moved_before_reading": moved_before_reading,
        }
        refit = False
        if cfg.misses_as_free_space and missed_path is not None and not moved:
            ep.free_space = np.vstack([ep.free_space, missed_path])
            refit = cfg.refit
        if result is not None and result.status == "touched":
            rec.event("touched", point=result.contact.tolist(), error=result.error)
            row["fused"] = fused
            refit |= fused and cfg.refit
        if refit:
            ep.refit(stereo)
        rec.metric(f"explored {cycle + 1}")
        row["similarity"] = rec.metrics[-1]["similarity"]
        row["iou"] = rec.metrics[-1]["iou"]
        records.append(row)
        if lost:
            ep.lost = True
            rec.event("exploration stopped: the object is out of the camera's view")
            break
        if pushed_away:
            rec.event("exploration stopped: a touch pushed the object", offset=ep.offset().tolist())
            break
    return records


def return_to_start(ep: Episode, q_start: np.ndarray) -> None:
    """Moves every joint from where it stands to q_start in cfg.explore.return_time (a smooth
    joint-space path from the safe height the last touch ended at)."""
    q0 = ep.sim.q()
    steps = max(1, int(round(ep.cfg.explore.return_time / ep.cfg.reach.control_dt)))
    drive(ep, steps, lambda s: q0 + s * (q_start - q0), "explore", q0)
