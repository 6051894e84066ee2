"""The phases of a grasp after perception (paper section IV-B): reach and grasp with touch
fusion until the grasp forms, squeeze, lift, hold, and the test of the outcome.

Each phase takes the running :class:`~gpis_grasp.grasp.episode.Episode` (the world, the
controller, the estimate, the recorder) and returns what the next phase needs. Why each default
is what it is: docs/grasp_loop.md.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable

import numpy as np

from gpis_grasp.controller import PalmLifter
from gpis_grasp.robot import FINGERS
from gpis_grasp.scene import TABLE_TOP_Z

if TYPE_CHECKING:
    from gpis_grasp.grasp.episode import Episode

__all__ = [
    "FAILURES",
    "LiftConfig",
    "LiftOutcome",
    "ReachConfig",
    "RegraspConfig",
    "TriggerConfig",
    "drive",
    "failure_reason",
    "hold",
    "lift",
    "reach",
    "retreat",
    "squeeze",
]


def _check_positive(cfg: object, *names: str) -> None:
    for name in names:
        v = getattr(cfg, name)
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"{type(cfg).__name__}.{name} must be positive and finite, got {v!r}")


def _check_non_negative(cfg: object, *names: str) -> None:
    for name in names:
        v = getattr(cfg, name)
        if not (math.isfinite(v) and v >= 0):
            raise ValueError(f"{type(cfg).__name__}.{name} must be finite and >= 0, got {v!r}")


@dataclass(frozen=True)
class ReachConfig:
    """The closed loop of Algorithm 1 with the physics, until the grasp forms."""

    timeout: float = 15.0  #: s of controller time from the reach's start before giving up
    control_dt: float = 0.01  #: s per control step (100 Hz); a whole number of physics steps
    #: Pressure control on the position-controlled hand: once every tip is within f < close_near
    #: of the surface, each finger whose pads read less than close_pressure gets its flexion
    #: targets moved further closed at close_rate (rad/s), up to close_max. 0: off
    close_rate: float = 0.0
    close_near: float = 0.06
    close_pressure: float = 0.02
    close_max: float = 0.6
    #: s: when f at the palm centre, still above stall_f, has fallen by less than stall_drop over
    #: this long, the palm is blocked (the fingers on the table beside a low object, or the palm
    #: on a part the estimate puts in its way) and the fingertips stop waiting for it
    #: (tip_palm_near 0) for the rest of the reach; 0: they wait until the timeout
    stall_time: float = 1.0
    stall_drop: float = 0.01
    stall_f: float = 0.1

    def __post_init__(self) -> None:
        _check_positive(self, "timeout", "control_dt")
        _check_non_negative(self, "close_rate", "close_near", "close_pressure", "close_max")
        _check_non_negative(self, "stall_time", "stall_drop", "stall_f")

    def stalled(self, palm_f: list[float]) -> bool:
        """Whether f at the palm over the reach's steps so far (one per control period) says the
        palm is blocked (stall_time)."""
        back = int(round(self.stall_time / self.control_dt))
        if self.stall_time <= 0 or len(palm_f) <= back or palm_f[-1] <= self.stall_f:
            return False
        return palm_f[-1 - back] - palm_f[-1] < self.stall_drop


@dataclass(frozen=True)
class TriggerConfig:
    """When the grasp has formed and the hand closes for the lift (:meth:`ready`)."""

    pressure_threshold: float = 0.04  #: total of the six pads' readings
    #: ... with the thumb and one finger each reading at least this share of it (0: the total
    #: alone, the paper's trigger)
    share: float = 0.25
    #: ... or, whatever the share, once f at the palm centre is below this (-inf: never): the hand
    #: is around the object and the squeeze closes the fingers that do not touch yet
    palm_near: float = 0.1

    def __post_init__(self) -> None:
        _check_positive(self, "pressure_threshold")
        _check_non_negative(self, "share")
        if math.isnan(self.palm_near):
            raise ValueError("TriggerConfig.palm_near is NaN")

    def ready(self, totals: np.ndarray, palm_f: float) -> bool:
        """Whether the pads' totals (6,) and f at the palm centre say the grasp has formed."""
        threshold = self.pressure_threshold
        if totals.sum() < threshold:
            return False
        if palm_f < self.palm_near:
            return True
        f1, f2, thumb = (totals[list(f.pad_indices)].sum() for f in FINGERS)
        q = self.share * threshold
        return bool(thumb >= q and max(f1, f2) >= q)


@dataclass(frozen=True)
class LiftConfig:
    """The squeeze, the lift, the hold and the success test."""

    squeeze: float = 0.2  #: rad added to the flexion joints' targets: closes the free fingers
    squeeze_time: float = 0.4  #: s
    #: rad: after the squeeze, each flexion joint's target is held at most this far beyond where
    #: the joint stands (math.inf: the squeeze's whole offset stays): a blocked finger still
    #: presses at its motor's limit but follows an object moving in the hand only this far
    squeeze_follow: float = 0.08
    lift_height: float = 0.15  #: m, the palm centre along world z
    lift_time: float = 1.5  #: s
    hold_time: float = 2.0  #: s
    max_drift: float = 0.02  #: m, the object's displacement relative to the palm
    min_height: float = 0.10  #: m the object must rise

    def __post_init__(self) -> None:
        _check_non_negative(self, "squeeze", "squeeze_time", "lift_height", "lift_time")
        _check_non_negative(self, "hold_time", "max_drift", "min_height")
        if not self.squeeze_follow >= 0:
            raise ValueError(
                f"LiftConfig.squeeze_follow must be >= 0 (inf: off), got {self.squeeze_follow!r}"
            )


@dataclass(frozen=True)
class RegraspConfig:
    """Another attempt when the robot itself senses that one failed: the reach timed out, or at
    the hold's end the camera sees the object still on the table (:meth:`holds`). The hand then
    opens, the palm rises, the arm goes back to the start posture and the camera looks again:
    the next attempt reaches for the object where it now lies, on an estimate of the new view.
    Whether the lifted object slipped in the hand (the success test's drift) is not sensed: a
    grasp that lifted the object is never retried. The pads are no test of a hold: of the 25
    boxes held on experiment B's grid at seed 2012, 4 read nothing on any pad at the hold's end
    (finger links outside the pads' texels carried them)."""

    attempts: int = 3  #: grasps at most; 1: the paper's single attempt
    #: m: the object is up with the hand when its lowest seen points (the 5th percentile of the
    #: view's heights) are this far above the table top, or when the camera sees none of it. A
    #: lifted object that passes the success test has risen 0.10 m or more; over experiment B's
    #: sets (docs/grasp_loop.md) the dropped ones lay at 0.04 m at most, the held at 0.137 or more
    held_clearance: float = 0.08
    open_time: float = 0.5  #: s to open the hand to the start posture's flexion
    rise: float = 0.10  #: m the palm centre rises, the hand open, before the arm goes back
    rise_time: float = 1.0  #: s
    return_time: float = 1.5  #: s to move every joint back to the start posture
    settle_time: float = 0.5  #: s at the start posture before the camera looks

    def __post_init__(self) -> None:
        a = self.attempts
        if isinstance(a, bool) or not isinstance(a, numbers.Integral) or a < 1:
            raise ValueError(f"RegraspConfig.attempts must be an int >= 1, got {self.attempts!r}")
        _check_positive(self, "held_clearance", "return_time")
        _check_non_negative(self, "open_time", "rise", "rise_time", "settle_time")

    def clearance(self, points: np.ndarray) -> float:
        """m: the object's lowest seen points (the 5th percentile of the heights of the view's
        points (N, 3)) above the table top; inf when the camera sees none of it."""
        if not len(points):
            return math.inf
        return float(np.percentile(points[:, 2], 5.0)) - TABLE_TOP_Z

    def holds(self, points: np.ndarray) -> bool:
        """Whether the camera's view of the object (N, 3) at an attempt's end says it is up
        with the hand."""
        return self.clearance(points) >= self.held_clearance


def drive(
    ep: Episode,
    steps: int,
    target: Callable[[float], np.ndarray],
    phase: str,
    q: np.ndarray,
) -> np.ndarray:
    """steps control periods of joint targets target(s) (n,), s rising smoothly (a cubic with
    zero slope at both ends) from 1 / steps to 1, each step logged as phase. Returns the last
    targets sent (q when steps is 0)."""
    sim, rec = ep.sim, ep.recorder
    for k in range(steps):
        s = (k + 1) / steps
        q = target(3 * s * s - 2 * s * s * s)
        sim.set_targets(q)
        sim.step(ep.n_sub)
        rec.step(phase, q, sim.tactile())
        rec.frame_due(phase)
    return q


def retreat(ep: Episode) -> None:
    """After a failed attempt: opens the hand to the start posture's flexion, raises the palm
    (the arm by :class:`~gpis_grasp.controller.PalmLifter`), moves every joint back to the start
    posture and waits there (RegraspConfig)."""
    cfg, dt = ep.cfg.regrasp, ep.cfg.reach.control_dt
    q_start = ep.q_start

    def steps(duration: float) -> int:
        return max(1, round(duration / dt))

    q0 = ep.sim.q()
    q_open = q0.copy()
    q_open[ep.flexion_joints] = q_start[ep.flexion_joints]
    drive(ep, steps(cfg.open_time), lambda s: q0 + s * (q_open - q0), "retreat", q0)
    lifter = PalmLifter(ep.robot, q_open)
    q_ref = q_open.copy()

    def up(s: float) -> np.ndarray:  # the palm s * rise above where it stands, the hand open
        nonlocal q_ref
        q_ref = lifter.target(q_ref, cfg.rise * s)
        q_ref[ep.flexion_joints] = q_start[ep.flexion_joints]
        return q_ref

    q1 = drive(ep, steps(cfg.rise_time), up, "retreat", q_open).copy()
    drive(ep, steps(cfg.return_time), lambda s: q1 + s * (q_start - q1), "retreat", q1)
    drive(ep, steps(cfg.settle_time), lambda s: q_start, "retreat", q_start)
    ep.recorder.event("retreated")


def reach(ep: Episode) -> bool:
    """Algorithm 1 in closed loop with the physics: control on the measured joints, the pads'
    pressure fed back, every new touch fused into the estimate as it happens, the object
    tracked. Returns whether the grasp formed before the timeout."""
    cfg, sim, rec, ctrl = ep.cfg.reach, ep.sim, ep.recorder, ep.controller
    trigger, tracking = ep.cfg.trigger, ep.cfg.tracking
    closing = np.zeros(len(FINGERS))  # rad added to each finger's flexion targets
    next_look = tracking.every
    st = sim.tactile()
    palm_f: list[float] = []
    waiting = ctrl.gains["tip_palm_near"] > 0
    # steps counted, not time: after an exploration or an earlier attempt the clock's sum of
    # steps is not a whole multiple of control_dt
    for _ in range(math.ceil(cfg.timeout / cfg.control_dt - 1e-9)):
        q_cmd = ctrl.step(sim.q(), sim.dq(), st.totals)
        palm_f.append(ctrl.palm_f)
        if waiting and cfg.stalled(palm_f):
            ctrl.set_gains(tip_palm_near=0.0)  # from the next step on
            waiting = False
            rec.event("palm stalled: the fingertips go on alone", palm_f=palm_f[-1])
        if cfg.close_rate > 0 and float(np.max(ctrl.tip_f)) < cfg.close_near:
            for k, finger in enumerate(FINGERS):
                if st.totals[list(finger.pad_indices)].sum() < cfg.close_pressure:
                    closing[k] = min(closing[k] + cfg.close_rate * cfg.control_dt, cfg.close_max)
        for k, idx_k in enumerate(ep.finger_joints):
            q_cmd[idx_k] += closing[k]
        entry = ctrl.log_entry()
        sim.set_targets(q_cmd)
        sim.step(ep.n_sub)
        st = sim.tactile()
        if ep.tracker is not None and rec.t >= next_look:
            next_look += tracking.every
            if ep.tracker.look(sim, ep.track_rng):
                rec.event("object moved", offset=ep.tracker.offset.tolist())
        added = ep.fuse(st)
        ep.note_first_touch(st)
        rec.step("reach", q_cmd, st, entry)
        rec.metric_due("reach", bool(added))
        rec.frame_due("reach")
        if trigger.ready(st.totals, ctrl.palm_f):
            return True
    return False


def squeeze(ep: Episode) -> tuple[np.ndarray, np.ndarray]:
    """Closes every flexion joint by cfg.squeeze for cfg.squeeze_time (the object still stands
    where it was seen: its touches are fused), then bounds how far a blocked finger may follow.
    Returns the joints where the squeeze began (n,) and the hand's targets for the lift (n,)."""
    cfg, sim, rec = ep.cfg.lift, ep.sim, ep.recorder
    q_hold = sim.q()
    idx = ep.flexion_joints
    q_sq = q_hold.copy()
    q_sq[idx] += cfg.squeeze
    sim.set_targets(q_sq)
    touches = 0
    for _ in range(int(round(cfg.squeeze_time / ep.cfg.reach.control_dt))):
        sim.step(ep.n_sub)
        st = sim.tactile()
        if ep.cfg.fusion.squeeze_touches:
            touches += ep.fuse(st)
        ep.note_first_touch(st)
        rec.step("squeeze", q_sq.copy(), st)
    if ep.cfg.refit_after_squeeze and len(ep.touches()):
        ep.refit(ep.stereo, ep.squeezed_touches())
        touches += 1  # a new estimate to measure
    if touches and math.isfinite(ep.cfg.record.metric_every):
        rec.metric("squeezed")
    # a blocked finger keeps pressing but follows the object at most squeeze_follow (sent here
    # too, not only by the lift's steps: with lift_time 0 the hold starts at once)
    q_sq[idx] = np.minimum(q_sq[idx], sim.q()[idx] + cfg.squeeze_follow)
    sim.set_targets(q_sq)
    return q_hold, q_sq


def lift(ep: Episode, q_hold: np.ndarray, q_hand: np.ndarray) -> np.ndarray:
    """Lifts the palm centre cfg.lift_height along world z over cfg.lift_time (a smooth start and
    stop) by differential IK on the arm from q_hold, the hand at its targets q_hand. Returns the
    last joint targets."""
    cfg, sim, rec = ep.cfg.lift, ep.sim, ep.recorder
    idx = ep.flexion_joints
    lifter = PalmLifter(ep.robot, q_hold)
    q_ref = q_hand.copy()
    steps = int(round(cfg.lift_time / ep.cfg.reach.control_dt))
    for k in range(steps):
        s = (k + 1) / steps
        dz = cfg.lift_height * (3 * s**2 - 2 * s**3)
        q_ref = lifter.target(q_ref, dz)
        q_ref[idx] = q_hand[idx]
        sim.set_targets(q_ref)
        sim.step(ep.n_sub)
        rec.step("lift", q_ref, sim.tactile())
        rec.frame_due("lift")
    rec.event("lifted")
    rec.snapshot("lifted")
    return q_ref


def hold(ep: Episode, q_ref: np.ndarray) -> None:
    """Holds the lifted object at the targets q_ref for cfg.hold_time."""
    sim, rec = ep.sim, ep.recorder
    for _ in range(int(round(ep.cfg.lift.hold_time / ep.cfg.reach.control_dt))):
        sim.step(ep.n_sub)
        rec.step("hold", q_ref, sim.tactile())
        rec.frame_due("hold")
    rec.event("held")
    rec.snapshot("held")


#: Why a grasp fails (GraspResult.summary["failure"]).
FAILURES = (
    "no stereo points",
    "lost in the exploration",
    "timeout before the grasp formed",
    "dropped in the lift",
    "dropped in the hold",
    "lifted too little",
    "shifted in the lift",
    "drifted in the hold",
)


@dataclass(frozen=True)
class LiftOutcome:
    """How the object moved relative to the palm centre (m) and how far it rose."""

    drift: float  #: from the start of the lift to the end of the hold (the success criterion)
    lift_drift: float  #: during the lift
    hold_drift: float  #: during the hold
    height: float  #: the object's rise

    @classmethod
    def from_poses(
        cls, palm_T_obj: tuple[np.ndarray, np.ndarray, np.ndarray], height: float
    ) -> LiftOutcome:
        """From the object's pose in the palm frame at the lift's start, its end, the hold's
        end."""
        p0, p1, p2 = (T[:3, 3] for T in palm_T_obj)
        return cls(
            drift=float(np.linalg.norm(p2 - p0)),
            lift_drift=float(np.linalg.norm(p1 - p0)),
            hold_drift=float(np.linalg.norm(p2 - p1)),
            height=height,
        )

    @classmethod
    def missing(cls) -> LiftOutcome:
        nan = float("nan")
        return cls(nan, nan, nan, nan)


def failure_reason(triggered: bool, outcome: LiftOutcome, cfg: LiftConfig) -> str | None:
    """None for a success, else one of :data:`FAILURES` (the stereo case is the caller's)."""
    if not triggered:
        return "timeout before the grasp formed"
    # written so that a NaN (a pose that became non-finite) fails
    if not outcome.height >= cfg.min_height:
        if not outcome.lift_drift <= cfg.max_drift:
            return "dropped in the lift"
        if not outcome.hold_drift <= cfg.max_drift:
            return "dropped in the hold"
        return "lifted too little"
    if not outcome.drift <= cfg.max_drift:
        if not outcome.lift_drift <= cfg.max_drift:
            return "shifted in the lift"
        return "drifted in the hold"
    return None
