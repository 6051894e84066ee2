"""One simulated grasp as the paper's section IV-B runs it on the robot:

1. **perceive**: the stereo camera sees the object (segmented by body, as the paper's hue
   threshold does), thinned to a few hundred points;
2. **estimate**: the potential the controller follows, per mode (:data:`MODE_PRESETS`): a GPIS
   of the points, the fitted primitive, a GPIS about that primitive, or the exact shape;
3. **reach and grasp** (:func:`~gpis_grasp.grasp.phases.reach`): Algorithm 1 in closed loop with
   the physics (control at 100 Hz on the measured joints, physics at 1 kHz, the pads' pressure fed
   back); every new touch is fused into the GPIS as it happens (the controller sees the refined
   estimate at its next step) and the camera looks again now and then, so the potential follows
   an object a finger pushed;
4. **squeeze**, 5. **lift** 0.15 m by differential IK on the arm, 6. **hold** 2 s;
7. **evaluate**: success when the object moved with the hand (at most 2 cm relative to the palm)
   and rose at least 0.10 m; otherwise the reason (:data:`~gpis_grasp.grasp.phases.FAILURES`).

When the robot senses that an attempt failed (a timeout, or the camera seeing the object still
on the table after the hold) it backs off to the start posture, looks again and repeats 2-6 on
the new view, up to ``cfg.regrasp.attempts`` times
(:class:`~gpis_grasp.grasp.phases.RegraspConfig`).

The :class:`~gpis_grasp.grasp.recorder.Recorder` logs every control step (q, commanded q, every
task's y, y* and rho, the pads, contacts, the GPIS size) and keeps events, replay frames and the
estimate's shape metric against the true shape at a few moments.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gpis_grasp.controller import ReachGraspController
from gpis_grasp.grasp import phases
from gpis_grasp.grasp.config import GraspConfig
from gpis_grasp.grasp.exploration import curvature, explore, return_to_start
from gpis_grasp.grasp.phases import LiftOutcome
from gpis_grasp.grasp.recorder import Recorder
from gpis_grasp.levelset import project_to_surface
from gpis_grasp.objects import Primitive, SceneObject, resolve_object
from gpis_grasp.perception import TouchFusion, estimate_shape, is_gpis
from gpis_grasp.robot import FINGERS, Robot, load_default_robot, start_posture
from gpis_grasp.scene import TABLE_TOP_Z
from gpis_grasp.sensors import RayReading
from gpis_grasp.sim import Scene, build_scene
from gpis_grasp.tracking import ObjectTracker

__all__ = ["Episode", "GraspResult", "run_exploration", "run_grasp"]


@dataclass
class GraspResult:
    """Outcome, log (arrays over control steps), snapshots and metrics of a grasp run."""

    summary: dict
    log: dict
    snapshots: list
    events: list
    #: the first attempt's (as the shape metrics and the estimates): "stereo" (N, 3) points
    #: seen, "touches" (K, 3) touches fused
    observations: dict
    estimates: list = field(default_factory=list)
    potential: Any = None  #: the estimate the controller followed (refined by the touches)
    scene: Scene | None = None
    obj: Any = None  #: the object grasped


class Episode:
    """The running grasp: the world, the robot, the estimate, the controller, the recorder.

    Built by :meth:`perceive` and :meth:`estimate`; the phases
    (:mod:`gpis_grasp.grasp.phases`) then run on it."""

    def __init__(self, cfg: GraspConfig) -> None:
        self.cfg = cfg
        self.rng = np.random.default_rng(cfg.seed)
        self.robot: Robot = load_default_robot()
        self.obj: SceneObject = resolve_object(cfg.obj)
        self.scene = build_scene(
            self.obj,
            cfg.placement,
            q0=start_posture(self.robot),
            settle_steps=200,
            **cfg.physics.world_options(),
        )
        self.sim = self.scene.sim
        self.n_sub = int(round(cfg.reach.control_dt / cfg.physics.time_step))
        self.object_start = self.scene.object_pose()
        self.q_start = start_posture(self.robot)
        #: per finger, the indices in q of its flexion joints (proximal, distal)
        self.finger_joints = [
            np.array([self.robot.joint_index(j) for j in f.flexion_joints]) for f in FINGERS
        ]
        self.flexion_joints = np.concatenate(self.finger_joints)
        self.first_touch: float | None = None
        self.tracker: ObjectTracker | None = None
        #: the camera lost sight of the object during the exploration (off the table)
        self.lost = False
        #: (M, 3) the estimate's frame: points the exploration's missed touches found free,
        #: kept outside every refit of the view superquadric
        self.free_space = np.zeros((0, 3))
        self.track_rng: np.random.Generator | None = None
        #: the estimate after the exploration (a copy) and how many touches it had
        #: (:meth:`mark_explored`)
        self.explored: tuple[Any, int] | None = None
        #: (K, 3) the touches fused in each attempt before this one (:meth:`restart`)
        self.earlier_touches: list[np.ndarray] = []

    @property
    def noise_rng(self) -> np.random.Generator | None:
        """The sensors' noise stream (None: perfect perception)."""
        return self.rng if self.cfg.perception.noise else None

    # ---- 1-2: perceive and estimate ----
    def perceive(self) -> RayReading:
        """The stereo camera's reading of the object, thinned."""
        camera = self.scene.camera
        stereo = camera.observe(self.sim, self.noise_rng, body=self.scene.body)
        return stereo.thinned(self.cfg.perception.stereo_points, self.rng)

    def estimate(
        self,
        stereo: RayReading,
        touches: np.ndarray | None = None,
        free: np.ndarray | None = None,
    ) -> tuple[Any, dict]:
        """The potential of the mode from the stereo reading (and the touches (K, 3) felt so
        far and points (M, 3) known outside the object, in the estimate's frame), and what was
        fitted."""
        cfg = self.cfg
        if cfg.preset.estimate is None:  # the exact shape: not perception
            if not isinstance(self.obj, Primitive):
                raise ValueError(
                    f"mode 'true-shape' needs a box, can or ball, got a {self.obj.kind} object"
                )
            return self.obj.potential(cfg.placement), {}
        eye = self.scene.camera.world_T_camera[:3, 3]
        return estimate_shape(
            stereo,
            eye,
            cfg.perception,
            estimate=cfg.preset.estimate,
            primitive=self.obj.primitive,
            kernel_variance=cfg.kernel_variance(),
            length_scale=cfg.length_scale(),
            touches=touches,
            touch_noise=cfg.fusion.value_noise
            + (cfg.perception.normal_scale * cfg.fusion.point_sigma) ** 2,
            free=free,
        )

    def refit(self, stereo: RayReading, touches: np.ndarray | None = None) -> None:
        """The estimate fitted anew to the stereo reading and the touches (K, 3) (by default
        every touch fused so far; the view superquadric pinned by them and kept off free_space,
        the GPIS conditioned on them), in place of the one the controller, the touch fusion, the
        tracker and the recorder follow. Only the gpis mode's estimate about the view
        superquadric is refitted; others stay as they are."""
        if self.cfg.preset.estimate != "gpis" or self.cfg.perception.prior_mean != "superquadric":
            return  # only the view superquadric is fitted to touches
        free = self.free_space if len(self.free_space) else None
        potential, _ = self.estimate(stereo, self.touches() if touches is None else touches, free)
        self.potential = potential
        self.fusion.potential = potential
        self.recorder.potential = potential
        if self.tracker is not None:
            self.tracker.set_estimate(potential)
            self.controller.set_potential(self.tracker.potential)
        else:
            self.controller.set_potential(potential)

    def start(self, stereo: RayReading, potential: Any) -> None:
        """Tracker, controller, touch fusion and recorder on the estimate; time zero."""
        self._follow(stereo, potential)
        self.recorder = Recorder(self.cfg.record, self.scene, potential, self.offset, self.touches)
        self.recorder.start()
        self.recorder.event("perceived", stereo_points=len(stereo))
        self.recorder.snapshot("start")
        self.recorder.metric("perceived")

    def restart(self, stereo: RayReading, potential: Any) -> None:
        """Another attempt: tracker, controller and touch fusion anew on the estimate of a new
        view; the recorder and its clock run on. The shape metrics stay the first attempt's (the
        recorder stops measuring): a later estimate is of the object where it lies then, which
        the metric's true shape at the placement is not."""
        self.earlier_touches.append(self.touches().copy())
        self._follow(stereo, potential)
        rec = self.recorder
        rec.potential, rec.is_gpis = potential, is_gpis(potential)
        rec.measuring = False
        rec.event("perceived again", stereo_points=len(stereo))
        rec.snapshot("perceived again")

    def _follow(self, stereo: RayReading, potential: Any) -> None:
        cfg = self.cfg
        self.potential = potential
        self.stereo = stereo
        if cfg.tracking.enabled:
            self.tracker = ObjectTracker(
                potential, self.scene.camera, self.scene.body, stereo.points, cfg.tracking
            )
            # its own noise stream: tracking on or off leaves the touches' noise as it was
            self.track_rng = np.random.default_rng([cfg.seed, 1]) if cfg.perception.noise else None
        self.controller = ReachGraspController(
            self.robot,
            self.tracker.potential if self.tracker else potential,
            TABLE_TOP_Z,
            dt=cfg.reach.control_dt,
            **cfg.gains(),
        )
        self.fusion = TouchFusion(
            potential,
            cfg.fusion,
            cfg.perception.normal_scale,
            self.scene.body,
            self.noise_rng,
            self.tracker.to_estimate_frame if self.tracker else None,
        )

    # ---- what the phases share ----
    def offset(self) -> np.ndarray:
        """(3,) the tracker's estimate of how far the object moved since it was perceived."""
        return self.tracker.offset if self.tracker is not None else np.zeros(3)

    def touches(self) -> np.ndarray:
        """(K, 3) the touches fused so far, in the estimate's frame."""
        return self.fusion.fused

    def mark_explored(self) -> None:
        """Keeps the estimate the exploration left (a copy) and its touches: the refit after the
        squeeze checks the grasp's touches against it (cfg.explore.grasp_touch_min_radius)."""
        if self.cfg.explore.grasp_touch_min_radius is not None and is_gpis(self.potential):
            self.explored = (self.potential.copy(), len(self.touches()))

    def squeezed_touches(self) -> np.ndarray:
        """(K, 3) the touches the refit after the squeeze fits: every touch fused, but after an
        exploration (cfg.explore.grasp_touch_min_radius) the grasp's only where the explored
        estimate is smooth: the fingers close on a box near its edges, and a value-only touch
        at an edge pulls the smooth estimate out over a length scale."""
        touches = self.touches()
        if self.explored is None:
            return touches
        explored, n = self.explored
        grasp = touches[n:]
        if not len(grasp):
            return touches
        k = curvature(explored, project_to_surface(explored, grasp, iterations=3))
        keep = k <= 1.0 / self.cfg.explore.grasp_touch_min_radius
        return np.vstack([touches[:n], grasp[keep]])

    def fuse(self, state: Any) -> int:
        """Fuses the new touches of a tactile reading; returns how many were added."""
        added = self.fusion.fuse(state)
        if added:
            self.recorder.event(
                "touches added", count=added, gpis_size=int(self.potential.num_observations)
            )
        return added

    def note_first_touch(self, state: Any) -> None:
        """The first contact on a pad (a touch point, or pressure on a texel) is an event."""
        if self.first_touch is None and (len(state.touch_pads) or float(state.totals.sum()) > 0.0):
            self.first_touch = self.recorder.t
            self.recorder.event("first touch")
            self.recorder.snapshot("first touch")

    def result(self, summary: dict, stereo: RayReading, keep_scene: bool) -> GraspResult:
        """The run's result: the summary with the recorder's log, frames and events, what the
        first attempt observed (stereo: its view), the estimate followed at the end (refitted by
        the touches) and the scene."""
        rec = self.recorder
        touches = self.earlier_touches[0] if self.earlier_touches else self.touches()
        return GraspResult(
            summary,
            rec.arrays(),
            rec.snapshots,
            rec.events,
            {"stereo": stereo.points, "touches": touches},
            rec.estimates,
            self.potential,
            self.scene if keep_scene else None,
            self.obj,
        )

    def palm_T_obj(self) -> np.ndarray:
        """(4, 4) the object's pose in the palm centre's frame (the drift measure)."""
        return np.linalg.inv(self.sim.link_pose("palm_centre")) @ self.scene.object_pose()


def run_grasp(cfg: GraspConfig | None = None, keep_scene: bool = False) -> GraspResult:
    """One grasp: perceive, estimate, reach and grasp with touch fusion, squeeze, lift, hold,
    evaluate (module docstring).

    Runs with BLAS and OpenMP limited to one thread: the closed loop is chaotic (a last-bit
    difference in a sum changes a grasp), and multi-threaded sums depend on the thread count.
    One thread makes a seed give the same grasp on every machine; the loop's GPIS is small (a
    few hundred observations), so little speed is lost."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1):
        return _run(cfg or GraspConfig(), keep_scene)


def _run(cfg: GraspConfig, keep_scene: bool) -> GraspResult:
    wall0 = time.perf_counter()
    ep = Episode(cfg)
    stereo = ep.perceive()
    if len(stereo) == 0 and cfg.preset.estimate is not None:
        return _no_stereo_result(ep, wall0, keep_scene)
    potential, info = ep.estimate(stereo)
    ep.start(stereo, potential)
    rec = ep.recorder
    loop_wall0 = time.perf_counter()
    rec.metric_wall = 0.0  # the metric at perception is setup, not loop
    exploration: list[dict] = []
    if cfg.explore.touches > 0 and cfg.preset.estimate is not None:
        exploration = explore(ep, stereo)
        return_to_start(ep, ep.q_start)
        ep.mark_explored()
        rec.event("explored", touches=len(exploration))
        rec.snapshot("explored")
        rec.metric("explored")

    t_reach = rec.t
    #: each attempt's outcome by the success test (None: success), and its grasp's time
    failures: list[str | None] = []
    #: m, the object seen above the table at each attempt's end (nan: no grasp formed)
    clearance: list[float] = []
    triggered, outcome, t_trigger = False, LiftOutcome.missing(), float("nan")
    for attempt in range(cfg.regrasp.attempts):
        if attempt and not _look_again(ep):
            break
        triggered, outcome, t_trigger = _attempt(ep)
        failures.append(phases.failure_reason(triggered, outcome, cfg.lift))
        if attempt == 0:
            perceived, final = rec.metrics[0], rec.metrics[-1]
        if ep.lost:
            break  # nothing to reach for
        if not triggered:
            clearance.append(float("nan"))
            continue
        view = ep.scene.camera.observe(ep.sim, ep.noise_rng, body=ep.scene.body).points
        clearance.append(cfg.regrasp.clearance(view))
        if cfg.regrasp.holds(view):
            break  # the object is up with the hand
    t_grasp = t_trigger - t_reach if triggered else float("nan")
    loop_wall = time.perf_counter() - loop_wall0 - rec.metric_wall

    lift_cfg = cfg.lift
    success = bool(
        triggered and outcome.drift <= lift_cfg.max_drift and outcome.height >= lift_cfg.min_height
    )
    tracker = ep.tracker
    summary = {
        "success": success,
        #: None, or why the grasp failed (phases.FAILURES)
        "failure": "lost in the exploration"
        if ep.lost
        else phases.failure_reason(triggered, outcome, lift_cfg),
        "grasp_triggered": triggered,
        #: s from the first reach's start to the grasp of the last attempt (earlier ones too)
        "time_to_grasp": t_grasp,
        "time_to_first_touch": ep.first_touch if ep.first_touch is not None else float("nan"),
        "touches_used": sum(map(len, ep.earlier_touches)) + int(len(ep.touches())),
        #: grasps tried (cfg.regrasp), and each one's failure by the success test (None: success)
        "attempts": len(failures),
        "attempt_failures": failures,
        "first_attempt_success": bool(failures) and failures[0] is None,
        "attempt_clearance": clearance,
        #: touch cycles before the grasp (cfg.explore) that touched, and their records
        "explore_touches": sum(r["status"] == "touched" for r in exploration),
        "exploration": exploration,
        "gpis_size": rec.gpis_size(),
        "stereo_points": len(stereo),
        #: looks that moved the estimate, and its final offset (m; object tracking)
        "track_moves": tracker.moves if tracker else 0,
        "track_offset": tracker.offset.tolist() if tracker else [0.0, 0.0, 0.0],
        #: m, the object's displacement relative to the palm from the start of the lift to the end
        #: of the hold (the success criterion), and during the hold alone
        "drift": outcome.drift,
        "hold_drift": outcome.hold_drift,
        "lift_height": outcome.height,
        #: the first attempt's estimate when perceived and after its touches
        "similarity_perceived": perceived["similarity"],
        "similarity_final": final["similarity"],
        "iou_final": final["iou"],
        "simulated_time": rec.t,
        "object_start": ep.object_start[:3, 3].tolist(),
        "wall_time": time.perf_counter() - wall0,
        #: wall time of the closed loop (reach, squeeze, lift, hold: physics, control, touch
        #: fusion, logging), without setup, perception and the shape metrics
        "loop_wall_time": loop_wall,
        "config": cfg.describe(),
        **info,
    }
    assert success == (summary["failure"] is None)
    return ep.result(summary, stereo, keep_scene)


def _attempt(ep: Episode) -> tuple[bool, LiftOutcome, float]:
    """One reach and grasp, and when it forms, the squeeze, the lift and the hold. Returns
    whether the grasp formed, how the object moved, and the time it formed (nan: never)."""
    rec = ep.recorder
    if ep.lost:  # nothing to reach for
        return False, LiftOutcome.missing(), float("nan")
    triggered = phases.reach(ep)
    t_trigger = rec.t if triggered else float("nan")
    rec.event("grasp" if triggered else "timeout")
    rec.snapshot("grasp" if triggered else "timeout")
    rec.metric("grasp")
    if not triggered:
        return False, LiftOutcome.missing(), t_trigger
    q_hold, q_hand = phases.squeeze(ep)
    at_start = ep.palm_T_obj()
    q_ref = phases.lift(ep, q_hold, q_hand)
    lifted = ep.palm_T_obj()
    phases.hold(ep, q_ref)
    height = float(ep.scene.object_pose()[2, 3] - ep.object_start[2, 3])
    return True, LiftOutcome.from_poses((at_start, lifted, ep.palm_T_obj()), height), t_trigger


def _look_again(ep: Episode) -> bool:
    """After a failed attempt: back to the start posture, a new view, an estimate of it, and
    the episode on it. False when the camera sees nothing of the object on the table."""
    phases.retreat(ep)
    stereo = ep.perceive()
    if len(stereo) == 0 or float(np.median(stereo.points[:, 2])) < TABLE_TOP_Z:
        ep.recorder.event("not seen on the table: no further attempt")
        return False
    potential, _ = ep.estimate(stereo)
    ep.restart(stereo, potential)
    return True


def run_exploration(cfg: GraspConfig, keep_scene: bool = False) -> GraspResult:
    """Perceive, estimate, then cfg.explore.touches touch cycles and no grasp (the exploration
    experiment). The summary holds the exploration's records (one per cycle), the shape metric
    perceived and after the last touch, the simulated and wall time; ``success`` is None.
    Single-threaded like :func:`run_grasp`."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1):
        wall0 = time.perf_counter()
        ep = Episode(cfg)
        stereo = ep.perceive()
        if len(stereo) == 0 or cfg.preset.estimate is None:
            raise ValueError(
                "exploration needs a perceived estimate: mode "
                f"{cfg.mode!r} with {len(stereo)} stereo points"
            )
        potential, info = ep.estimate(stereo)
        ep.start(stereo, potential)
        records = explore(ep, stereo)
        rec = ep.recorder
        rec.snapshot("explored")
        summary = {
            "success": None,
            "exploration": records,
            "explore_touches": sum(r["status"] == "touched" for r in records),
            "similarity_perceived": rec.metrics[0]["similarity"],
            "iou_perceived": rec.metrics[0]["iou"],
            "similarity_final": rec.metrics[-1]["similarity"],
            "iou_final": rec.metrics[-1]["iou"],
            "stereo_points": len(stereo),
            "simulated_time": rec.t,
            "object_start": ep.object_start[:3, 3].tolist(),
            "wall_time": time.perf_counter() - wall0,
            "config": cfg.describe(),
            **info,
        }
        return ep.result(summary, stereo, keep_scene)


def _no_stereo_result(ep: Episode, wall0: float, keep_scene: bool) -> GraspResult:
    """The camera saw nothing of the object: no estimate, no reach; a failed result."""
    nan = float("nan")
    summary = {
        "success": False,
        "failure": "no stereo points",
        "grasp_triggered": False,
        "time_to_grasp": nan,
        "time_to_first_touch": nan,
        "touches_used": 0,
        "attempts": 0,
        "attempt_failures": [],
        "first_attempt_success": False,
        "attempt_clearance": [],
        "explore_touches": 0,
        "exploration": [],
        "gpis_size": 0,
        "stereo_points": 0,
        "track_moves": 0,
        "track_offset": [0.0, 0.0, 0.0],
        "drift": nan,
        "hold_drift": nan,
        "lift_height": nan,
        "similarity_perceived": nan,
        "similarity_final": nan,
        "iou_final": nan,
        "simulated_time": 0.0,
        "object_start": ep.object_start[:3, 3].tolist(),
        "wall_time": time.perf_counter() - wall0,
        "loop_wall_time": 0.0,
        "config": ep.cfg.describe(),
    }
    log: dict[str, Any] = {"metrics": []}
    return GraspResult(
        summary,
        log,
        [],
        [{"t": 0.0, "event": "no stereo points"}],
        {"stereo": np.zeros((0, 3)), "touches": np.zeros((0, 3))},
        [],
        None,
        ep.scene if keep_scene else None,
        ep.obj,
    )
