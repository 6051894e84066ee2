"""One fingertip touches one point of an object: the robot's exploratory touch.

A touch of a target point p with estimated outward normal n (both in world) by one fingertip:

1. **transit** to the pre-touch point p + standoff n, turning the contact face to -n: straight
   there when that line keeps ``direct_clearance`` from the estimate, or else up to a safe height
   (``clearance`` above the estimate's top), over the pre-touch point and down to it;
2. **approach** along -n until a pad reads ``contact_force``, at most ``overshoot`` beyond p (no
   contact by then: the touch *missed*; a pad contact already in transit: *blocked*, no
   approach): at ``lead_speed`` while the tip is farther than ``slow_from`` from p (the caller's
   margin for the surface's error there, by default the whole standoff), then at
   ``approach_speed``;
3. **retract** the way the hand came: the commands it followed, backwards, out along the
   approach and back along the straight transit or up the descent.

Every control step is one solve of the task-variable controller's step (the C++
:class:`~gpis_grasp._core.StepSolver`, the same per-step solve as Algorithm 1) for the task
variables of a touch: the tip's position on its path, its contact normal, the other fingers and the
palm kept off the estimated surface (a hinge on f, as the reach controller keeps its palm off),
every hand point above the table, the joint limits, the other fingers opened out of the way. The
whole motion is first run kinematically (:meth:`TouchMotion.plan`): a finger that cannot follow
the path within ``tolerance`` is not used, and a target no finger reaches is *unreachable* (a
:class:`TouchResult` says so; nothing moves).

The simulation then runs the same commands on the physics at the control rate, and stops the
approach at the first pad contact. The touch is what the pads read then, before the finger's push
can have moved the object: the pressure-weighted centre of the most pressed texels, moved out to
the skin (:data:`SKIN_DEPTH`). :class:`TouchResult` reports what happened: that contact point,
its distance from the target, how far the object moved (measured in the simulation, for
evaluation: the robot does not know it) and the simulated time. Why each choice:
docs/exploration.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from gpis_grasp import _core
from gpis_grasp.robot import FINGERS, FINGERTIP_PADS, PAD_ORDER, Robot, load_tactile_pads
from gpis_grasp.sim import SimWorld, TactileState

__all__ = ["TOUCH_STATUSES", "TouchConfig", "TouchMotion", "TouchPlan", "TouchResult"]

#: The distal links of fingers 1, 2 and the thumb, and on each the touching point: on the rounded
#: fingertip, where its surface normal is 10 degrees from the flat face's towards the tip, with
#: that normal (link coordinates, urdf/lwa3_sdh.urdf). The finger stands off the surface, so its
#: other links keep clear of the object, and the pad's full six texel columns lie next to it, so a
#: flat face met by the fingertip's side edge (an estimated normal a few degrees off) is felt:
#: docs/exploration.md.
_DISTAL_LINKS = ("finger_13_link", "finger_23_link", "thumb_3_link")
_TIP_ANGLE = math.radians(10.0)
FACE_AXIS = np.array([math.cos(_TIP_ANGLE), 0.0, math.sin(_TIP_ANGLE)])
FACE_POINT = np.array([0.0005, 0.0, 0.054]) + 0.0145 * FACE_AXIS
#: m from a distal pad's texel centres (urdf/sdh_tactile_pads.json) along their normals out to
#: the fingertip's collision surface, where the object is: on the rounded tip the texels lie
#: 3-4 mm under it (touches of analytic shapes at known points read 3.9-4.0 mm short without it)
SKIN_DEPTH = 0.004
#: What a touch ended as (TouchResult.status).
TOUCH_STATUSES = ("touched", "missed", "blocked", "unreachable")


@dataclass(frozen=True)
class TouchConfig:
    """The geometry and speeds of a touch (module docstring)."""

    standoff: float = 0.02  #: m, the pre-touch point's distance from the target along n
    clearance: float = 0.04  #: m, the transit's height above the estimate's top
    transit_speed: float = 0.4  #: m/s of the fingertip in transit
    #: m/s along -n: the pads read contact within a control step, so the tip presses at most
    #: a few tenths of a millimetre further before it stops
    approach_speed: float = 0.03
    #: m/s along -n while the tip is farther from the target than the caller's margin for the
    #: surface's error (``slow_from``): a contact there (a surface well outside the estimate)
    #: stops the approach as at approach_speed, the tip at most 0.8 mm further in
    lead_speed: float = 0.08
    overshoot: float = 0.02  #: m past the target before the touch counts as missed
    contact_force: float = 0.05  #: N read by any pad: contact, the approach stops
    settle_time: float = 0.3  #: s at most waited at the pre-touch pose for the joints to arrive
    settle_tolerance: float = 0.01  #: rad: the joints have arrived
    #: f kept at the palm, the finger bases and the other fingers (the estimate's units: the
    #: GPIS and the analytic shapes give f = 10 per metre near the surface, so 2 cm)
    hand_margin: float = 0.2
    #: f kept at the touching finger's proximal pad and the base of its distal link (1 cm)
    own_margin: float = 0.1
    table_margin: float = 0.01  #: m every hand point keeps above the table top
    tolerance: float = 0.004  #: m: a planned approach farther than this from its line fails
    transit_tolerance: float = 0.02  #: m: the same for the transit's path
    control_dt: float = 0.01  #: s per control step (physics steps per step: control_dt / dt)
    iterations: int = 3  #: solver iterations per control step (each from the last)
    max_joint_step: float = 0.03  #: rad per iteration
    #: rad, the other fingers' proximal joints while one touches (negative: bent back, open)
    open_angle: float = -1.3
    #: f the touching face keeps on a straight transit to the pre-touch point (f 0.1: 1 cm); a
    #: line that comes closer to the estimate goes over its top instead (None: always over)
    direct_clearance: float | None = 0.1

    def __post_init__(self) -> None:
        for name in (
            "standoff",
            "transit_speed",
            "approach_speed",
            "lead_speed",
            "overshoot",
            "contact_force",
            "settle_time",
            "settle_tolerance",
            "tolerance",
            "transit_tolerance",
            "control_dt",
            "max_joint_step",
        ):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"TouchConfig.{name} must be positive and finite, got {v!r}")
        for name in ("clearance", "hand_margin", "own_margin", "table_margin"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"TouchConfig.{name} must be finite and >= 0, got {v!r}")
        if self.iterations < 1:
            raise ValueError(f"TouchConfig.iterations must be >= 1, got {self.iterations!r}")
        v = self.direct_clearance
        if v is not None and not (math.isfinite(v) and v >= 0):
            raise ValueError(f"TouchConfig.direct_clearance must be >= 0 or None, got {v!r}")


@dataclass
class TouchPlan:
    """A touch's motion, run kinematically: the finger, and per phase the commanded q per
    control step (transit and approach; the retract is solved when it starts)."""

    finger: int  #: index into FINGERS
    target: np.ndarray  #: (3,) world
    normal: np.ndarray  #: (3,) unit, the estimated outward normal
    transit: np.ndarray  #: (T, n) commands
    approach: np.ndarray  #: (A, n) commands
    error: float  #: m, the largest distance of the planned tip from its path
    #: index in transit where the descent to the pre-touch point begins (0: a straight transit)
    descent: int = 0


@dataclass
class TouchResult:
    """What one touch did."""

    #: one of TOUCH_STATUSES (the exploration marks a touch read on an object the finger had
    #: moved "pushed": gpis_grasp.grasp.exploration.CYCLE_STATUSES)
    status: str
    target: np.ndarray  #: (3,) world
    normal: np.ndarray  #: (3,)
    finger: str | None = None  #: the finger that touched (None: unreachable)
    #: (3,) world, the mean of the contact points the pads read on the object (NaN: none)
    contact: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    error: float = math.nan  #: m, |contact - target|
    #: m, how far the object's origin moved during the touch (the simulation's truth)
    object_displacement: float = math.nan
    duration: float = 0.0  #: s of simulated time
    reason: str = ""  #: why it was unreachable or missed

    def as_row(self) -> dict:
        return {
            "status": self.status,
            "finger": self.finger,
            "target": self.target.tolist(),
            "normal": self.normal.tolist(),
            "contact": self.contact.tolist(),
            "error": self.error,
            "object_displacement": self.object_displacement,
            "duration": self.duration,
            "reason": self.reason,
        }


def _unit(v: np.ndarray) -> np.ndarray:
    return v / max(float(np.linalg.norm(v)), 1e-300)


def _slerp(a: np.ndarray, b: np.ndarray, s: float) -> np.ndarray:
    """Unit vector s of the way from unit a to unit b along the great circle."""
    c = float(np.clip(a @ b, -1.0, 1.0))
    angle = math.acos(c)
    if angle < 1e-9:
        return b.copy()
    if math.pi - angle < 1e-6:  # opposite: turn about any perpendicular axis
        perp = _unit(np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0]))
        b = math.cos(1e-3) * b + math.sin(1e-3) * perp
        c = float(np.clip(a @ _unit(b), -1.0, 1.0))
        angle = math.acos(c)
    return (math.sin((1 - s) * angle) * a + math.sin(s * angle) * b) / math.sin(angle)


@dataclass(frozen=True)
class _Segment:
    """A straight path of the tip from a to b with smooth (cubic) timing; its contact normal
    turns from za to zb on the way."""

    a: np.ndarray
    b: np.ndarray
    za: np.ndarray
    zb: np.ndarray
    steps: int

    @classmethod
    def between(
        cls,
        a: np.ndarray,
        b: np.ndarray,
        za: np.ndarray,
        zb: np.ndarray,
        speed: float,
        dt: float,
    ) -> _Segment:
        length = float(np.linalg.norm(b - a))
        turn = math.acos(float(np.clip(za @ zb, -1.0, 1.0)))
        # the cubic's peak speed is 1.5x its mean; a turn takes 1 s per 2 rad at least
        duration = max(1.5 * length / speed, turn / 2.0, dt)
        return cls(a, b, za, zb, max(1, int(math.ceil(duration / dt))))

    def at(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """The tip's point and its normal at step k."""
        s = (k + 1) / self.steps
        s = 3 * s * s - 2 * s * s * s
        return self.a + s * (self.b - self.a), _slerp(self.za, self.zb, s)


class TouchMotion:
    """Plans and runs touches for one robot on one shape estimate (module docstring).

    potential: the estimate (any potential: ``evaluate(points, gradient=True)``), what the hand
    keeps clear of; table_z: the table top height (m)."""

    def __init__(
        self,
        robot: Robot,
        potential: Any,
        table_z: float,
        config: TouchConfig | None = None,
    ) -> None:
        self.robot = robot
        self.potential = potential
        self.table_z = float(table_z)
        self.cfg = config or TouchConfig()
        n = robot.num_joints
        self.n = n
        self.solver = _core.StepSolver(n)
        self.pads = load_tactile_pads()
        margin = 0.05
        self.lo = robot.lower_limits + margin
        self.hi = robot.upper_limits - margin
        #: rad per control step: 80% of each joint's velocity limit
        self.max_step = 0.8 * robot.velocity_limits * self.cfg.control_dt
        tips = list(FINGERTIP_PADS)
        self._face_links = [_DISTAL_LINKS[k] for k in range(len(FINGERS))]
        # per finger: the hand points it keeps off the object (the palm face, the finger bases,
        # the other fingers' tips and ends) and above the table (those and its own distal link)
        palm = [
            ("palm_link", (0.047, 0.061, 0.074)),
            ("palm_link", (0.047, -0.061, 0.074)),
            ("palm_link", (-0.066, 0.061, 0.074)),
            ("palm_link", (-0.066, -0.061, 0.074)),
            ("palm_link", (-0.0095, 0.0, 0.074)),
            ("finger_11_link", (0.0, 0.0, 0.0165)),
            ("finger_21_link", (0.0, 0.0, 0.0165)),
            ("thumb_1_link", (0.0, 0.0, 0.0165)),
        ]
        ends = [("finger_1_end", 0), ("finger_2_end", 1), ("thumb_end", 2)]
        self._clear: list[tuple[list[str], np.ndarray]] = []
        self._table: list[tuple[list[str], np.ndarray]] = []
        #: per finger, the f each clearance point keeps
        self._margin: list[np.ndarray] = []
        cfg_hand, cfg_own = self.cfg.hand_margin, self.cfg.own_margin
        cfg_end = min(cfg_own, 0.03)
        for k in range(len(FINGERS)):
            pts = list(palm)
            for j, tip in enumerate(tips):
                if j != k:
                    pts.append((tip, (0.0, 0.0, 0.0)))
            for end, j in ends:
                if j != k:
                    pts.append((end, (0.0, 0.0, 0.0)))
            for j, f in enumerate(FINGERS):  # the other fingers' proximal links, along their axes
                if j != k:
                    link = f.proximal_pad.replace("_pad", "_link")
                    pts += [(link, (0.0, 0.0, z)) for z in (0.043, 0.1)]
            # its own proximal link (its joint kept as far as the palm, its pad and the base of
            # its distal link closer: they stand beside the surface when the face touches it)
            proximal = FINGERS[k].proximal_pad.replace("_pad", "_link")
            pts.append((proximal, (0.0, 0.0, 0.0)))
            first_own = len(pts)
            pts += [(proximal, (0.016, 0.0, z)) for z in (0.02, 0.044, 0.068)]  # its inner face
            pts.append((_DISTAL_LINKS[k], (0.0, 0.0, 0.0)))
            first_end = len(pts)
            # the proximal link's box ends 1.35 cm past the distal joint: its corners there
            pts += [(proximal, (x, 0.0, 0.1)) for x in (-0.014, 0.0, 0.0153)]
            self._clear.append(([f for f, _ in pts], np.array([p for _, p in pts], dtype=float)))
            own = np.full(len(pts), cfg_hand, dtype=float)
            own[first_own:first_end] = cfg_own
            own[first_end:] = cfg_end
            self._margin.append(own)
            table = pts + [(tips[k], (0.0, 0.0, 0.0)), (ends[k][0], (0.0, 0.0, 0.0))]
            table.append((_DISTAL_LINKS[k], tuple(FACE_POINT)))
            self._table.append(
                ([f for f, _ in table], np.array([p for _, p in table], dtype=float))
            )
        # the hand joints that do not move the touching finger stay near where they started
        self._rest = []
        for k in range(len(FINGERS)):
            joints = ["knuckle"] + [
                j for i, f in enumerate(FINGERS) if i != k for j in f.flexion_joints
            ]
            self._rest.append(np.array([robot.joint_index(j) for j in joints]))

    def rest_posture(self, q: np.ndarray, finger: int) -> np.ndarray:
        """q with the other fingers opened out of the way (proximal joints bent back to
        cfg.open_angle, distal straight): what the posture task holds them at."""
        out = q.copy()
        for i, f in enumerate(FINGERS):
            if i != finger:
                prox, dist = (self.robot.joint_index(j) for j in f.flexion_joints)
                out[prox], out[dist] = self.cfg.open_angle, 0.0
        return np.clip(out, self.lo, self.hi)

    def face(self, q: np.ndarray, finger: int) -> tuple[np.ndarray, np.ndarray]:
        """The touching face's centre (3,) and outward normal (3,) in world for finger (index
        into FINGERS) at joints q."""
        link = self._face_links[finger]
        return (
            self.robot.point_positions(q, link, FACE_POINT),
            self.robot.axis_directions(q, link, FACE_AXIS),
        )

    # ---- one control step ----
    def _tasks(
        self,
        q: np.ndarray,
        finger: int,
        p: np.ndarray,
        z: np.ndarray,
        q_rest: np.ndarray,
        clear: bool = True,
    ) -> tuple[list[Any], float]:
        r, cfg = self.robot, self.cfg
        link = self._face_links[finger]
        x = r.point_positions(q, link, FACE_POINT)
        zt = r.axis_directions(q, link, FACE_AXIS)
        tasks = [
            _core.TaskVariable(
                "tip_position", x, p, np.full(3, 1e4), r.point_jacobians(q, link, FACE_POINT)
            ),
            _core.TaskVariable(
                "tip_normal", zt, z, np.full(3, 1e2), r.axis_jacobians(q, link, FACE_AXIS)
            ),
        ]
        frames, local = self._clear[finger]
        hp = r.point_positions(q, frames, local)
        v = self.potential.evaluate(hp, gradient=True)
        f = np.asarray(v.value)
        margin = self._margin[finger]
        near = (f < margin) & clear
        if near.any():
            Jp = r.point_jacobians(q, [frames[i] for i in np.flatnonzero(near)], local[near])
            g = np.asarray(v.gradient)[near]
            J = np.einsum("kj,kjn->kn", g, Jp)
            tasks.append(
                _core.TaskVariable(
                    "hand_clearance",
                    f[near],
                    margin[near],
                    np.full(near.sum(), 1e4),
                    J,
                )
            )
        frames, local = self._table[finger]
        zp = r.point_positions(q, frames, local)[:, 2]
        floor = self.table_z + cfg.table_margin
        low = zp < floor
        if low.any():
            Jp = r.point_jacobians(q, [frames[i] for i in np.flatnonzero(low)], local[low])
            tasks.append(
                _core.TaskVariable(
                    "table",
                    zp[low],
                    np.full(low.sum(), floor),
                    np.full(low.sum(), 1e4),
                    Jp[:, 2, :],
                )
            )
        rest = self._rest[finger]
        tasks.append(
            _core.TaskVariable(
                "posture", q[rest], q_rest[rest], np.full(len(rest), 10.0), np.eye(self.n)[rest]
            )
        )
        return tasks, float(np.linalg.norm(p - x))

    def _step(
        self,
        q: np.ndarray,
        finger: int,
        p: np.ndarray,
        z: np.ndarray,
        q_rest: np.ndarray,
        clear: bool = True,
        limit_speed: bool = True,
    ) -> tuple[np.ndarray, float]:
        """cfg.iterations solves towards tip position p and normal z from q; returns the new
        commands and the tip's distance from p after them."""
        cfg = self.cfg
        q0 = q
        # a joint's step costs more as it nears a limit (within 0.15 rad)
        for _ in range(cfg.iterations):
            tasks, _ = self._tasks(q, finger, p, z, q_rest, clear)
            room = np.minimum(q - self.lo, self.hi - q)
            W = 1e-1 + 1e3 * np.clip(1.0 - room / 0.15, 0.0, 1.0) ** 2
            dq = self.solver.solve(tasks, W)
            dq *= min(1.0, cfg.max_joint_step / max(float(np.abs(dq).max()), 1e-12))
            q = np.clip(q + dq, self.lo, self.hi)
        if limit_speed:  # no joint commanded faster than its motor follows
            q = q0 + np.clip(q - q0, -self.max_step, self.max_step)
        err = float(np.linalg.norm(p - self.face(q, finger)[0]))
        return q, err

    def _run(
        self,
        q: np.ndarray,
        finger: int,
        segments: list[_Segment],
        q_rest: np.ndarray,
        clear: bool = True,
        wait_each: bool = True,
    ) -> tuple[np.ndarray, float]:
        """Commands (T, n) that follow the segments kinematically from q, and the largest
        tracking error at the segments' ends (clear: with the hand kept off the estimate;
        wait_each: every segment's end waits for joints still on their way, else only the
        last's, the segments run as one path)."""
        out, worst = [], 0.0
        for i, seg in enumerate(segments):
            for k in range(seg.steps):
                p, z = seg.at(k)
                q, err = self._step(q, finger, p, z, q_rest, clear)
                out.append(q)
            if not wait_each and i + 1 < len(segments):
                continue
            # a segment's end waits for joints still on their way (at most 0.2 s)
            for _ in range(int(round(0.2 / self.cfg.control_dt))):
                if err < 0.5 * self.cfg.tolerance:
                    break
                q, err = self._step(q, finger, p, z, q_rest, clear)
                out.append(q)
            worst = max(worst, err)
        return np.array(out).reshape(-1, self.n), worst

    def _inside(self, qs: np.ndarray, finger: int) -> float:
        """The lowest f at the hand's clearance points along the commands qs (T, n), every 5th
        (below 0: the planned hand enters the estimate)."""
        frames, local = self._clear[finger]
        pts = self.robot.point_positions(qs[::5], frames, local).reshape(-1, 3)
        return float(np.asarray(self.potential.evaluate(pts).value).min())

    # ---- planning ----
    def _line_clear(self, a: np.ndarray, b: np.ndarray) -> bool:
        """Whether the straight line from a to b (3,) keeps f >= cfg.direct_clearance all the
        way (every 5 mm)."""
        if self.cfg.direct_clearance is None:
            return False
        n = max(2, int(math.ceil(float(np.linalg.norm(b - a)) / 0.005)) + 1)
        line = a[None] + np.linspace(0.0, 1.0, n)[:, None] * (b - a)[None]
        f = np.asarray(self.potential.evaluate(line).value)
        return bool(f.min() >= self.cfg.direct_clearance)

    def _transit(
        self,
        q: np.ndarray,
        finger: int,
        over: list[_Segment],
        down: list[_Segment],
        q_rest: np.ndarray,
    ) -> tuple[np.ndarray, float, int] | str:
        """The transit's commands (T, n) from q along the legs over (up and over the top, or
        none) and down (to the pre-touch point), their largest tracking error and the index
        where down begins; or why the finger cannot take it (off its path, or the hand inside
        the estimate)."""
        q_over, err_over = self._run(q, finger, over, q_rest)
        q_down, err_down = self._run(q_over[-1] if len(q_over) else q, finger, down, q_rest)
        qt, err = np.vstack([q_over, q_down]), max(err_over, err_down)
        name = FINGERS[finger].name
        if err > self.cfg.transit_tolerance:
            return f"{name} {1000 * err:.0f} mm off in transit"
        if self._inside(qt, finger) < 0.0:
            return f"{name}'s hand enters the estimate in transit"
        return qt, err, len(q_over)

    def _overshoot(self, overshoot: float | None) -> float:
        """m the approach goes past the target: overshoot, or by default cfg.overshoot."""
        v = self.cfg.overshoot if overshoot is None else float(overshoot)
        if not (math.isfinite(v) and v > 0.0):
            raise ValueError(f"overshoot must be positive and finite, got {overshoot!r}")
        return v

    def _slow_from(self, slow_from: float | None) -> float:
        """m before the target the approach slows to cfg.approach_speed: slow_from, at most the
        standoff, or by default the whole standoff."""
        if slow_from is None:
            return self.cfg.standoff
        v = float(slow_from)
        if not (math.isfinite(v) and v >= 0.0):
            raise ValueError(f"slow_from must be finite and >= 0, got {slow_from!r}")
        return min(v, self.cfg.standoff)

    def _waypoints(
        self,
        q: np.ndarray,
        finger: int,
        target: np.ndarray,
        normal: np.ndarray,
        top: float,
        overshoot: float,
        slow_from: float,
    ) -> tuple[list[_Segment], list[_Segment], list[_Segment]]:
        """The transit over the top (up, over, down), the straight one (empty when its line
        comes closer to the estimate than cfg.direct_clearance) and the approach."""
        cfg = self.cfg
        x0, z0 = self.face(q, finger)
        pre = target + cfg.standoff * normal
        h = max(top, pre[2]) + cfg.clearance
        w1 = np.array([x0[0], x0[1], max(h, x0[2])])
        w2 = np.array([pre[0], pre[1], max(h, x0[2])])
        zt = -normal
        sp, dt = cfg.transit_speed, cfg.control_dt
        transit = [
            _Segment.between(x0, w1, z0, z0, sp, dt),
            _Segment.between(w1, w2, z0, zt, sp, dt),
            _Segment.between(w2, pre, zt, zt, sp, dt),
        ]
        direct = [_Segment.between(x0, pre, z0, zt, sp, dt)] if self._line_clear(x0, pre) else []
        end = target - overshoot * normal
        slow = target + slow_from * normal
        step = cfg.approach_speed * dt  # linear timing: constant speed
        lead = cfg.standoff - slow_from  # 0: slow is the pre-touch point, no lead
        approach = []
        if lead > 0.0:
            steps = int(math.ceil(lead / (cfg.lead_speed * dt)))
            approach.append(_Segment(pre, slow, zt, zt, steps))
        approach += [
            _Segment(slow, target, zt, zt, max(1, int(math.ceil(slow_from / step)))),
            _Segment(target, end, zt, zt, max(1, int(math.ceil(overshoot / step)))),
        ]
        return transit, direct, approach

    def plan(
        self,
        q: np.ndarray,
        target: np.ndarray,
        normal: np.ndarray,
        top: float,
        overshoot: float | None = None,
        slow_from: float | None = None,
    ) -> TouchPlan | str:
        """The motion that touches target (3,) with estimated outward normal (3,) from joints q
        (n,), the transit above height top (m; the estimate's highest point), the approach going
        on overshoot (m; default cfg.overshoot) past the target, at cfg.approach_speed from
        slow_from (m; default the standoff) before it: the plan of the
        first finger (the one whose pre-touch pose is closest in joint space) that follows its
        path within cfg.transit_tolerance and reaches the target within cfg.tolerance; or, when
        none can, the reason (a str)."""
        target = np.asarray(target, dtype=float).reshape(3)
        normal = _unit(np.asarray(normal, dtype=float).reshape(3))
        if not (np.all(np.isfinite(target)) and np.all(np.isfinite(normal))):
            raise ValueError(f"target and normal must be finite, got {target}, {normal}")
        q = np.clip(np.asarray(q, dtype=float), self.lo, self.hi)
        cfg = self.cfg
        overshoot = self._overshoot(overshoot)
        slow_from = self._slow_from(slow_from)
        pre = target + cfg.standoff * normal
        # rank the fingers by how far the joints move to put each at the pre-touch pose
        ranked = []
        for k in range(len(FINGERS)):
            q_rest = self.rest_posture(q, k)
            qk = q.copy()
            for _ in range(40):
                qk, err = self._step(qk, k, pre, -normal, q_rest, limit_speed=False)
            ranked.append((err > cfg.tolerance, float(np.abs(qk - q).sum()), k))
        reasons = []
        for _, _, k in sorted(ranked):
            name = FINGERS[k].name
            q_rest = self.rest_posture(q, k)
            transit, direct, approach = self._waypoints(
                q, k, target, normal, top, overshoot, slow_from
            )
            # straight when the line is clear, else (or when that plan fails) over the top
            legs = ([([], direct)] if direct else []) + [(transit[:2], transit[2:])]
            for over, down in legs:
                found = self._transit(q, k, over, down, q_rest)
                if not isinstance(found, str):
                    break
                reasons.append(found)
            else:
                continue
            qt, err_t, descent = found
            qa, err_a = self._run(qt[-1], k, approach[:-1], q_rest, wait_each=False)
            if err_a > cfg.tolerance:
                reasons.append(f"{name} {1000 * err_a:.0f} mm off at the target")
                continue
            # past the target, inside the estimate: the tip's line only (a contact stops it)
            qo, _ = self._run(qa[-1], k, approach[-1:], q_rest, clear=False)
            return TouchPlan(k, target, normal, qt, np.vstack([qa, qo]), max(err_t, err_a), descent)
        return "no finger reaches it: " + "; ".join(reasons)

    # ---- running it in the simulation ----
    def touch(
        self,
        sim: SimWorld,
        target: np.ndarray,
        normal: np.ndarray,
        top: float,
        body: int,
        on_step: Callable[[str, np.ndarray, TactileState], None] | None = None,
        on_touch: Callable[[TactileState], None] | None = None,
        overshoot: float | None = None,
        slow_from: float | None = None,
    ) -> TouchResult:
        """Plans and runs one touch of target with estimated normal on the object `body` in the
        simulation, from the joints where they stand, the approach going on overshoot (m; default
        cfg.overshoot) past the target before the touch counts as missed, at cfg.approach_speed
        from slow_from (m; default the standoff) before the target and at cfg.lead_speed until
        then. on_step(phase, q_cmd, tactile) is called after every control step (phase
        "transit", "approach" or "retract"),
        e.g. to record; on_touch(reading) once with the touch the pads read (one touch point: the
        pressure-weighted centre of the pad that read most, the object's normal opposite the
        pad's), e.g. to fuse it. The hand ends at the safe height above the pre-touch point."""
        cfg = self.cfg
        target = np.asarray(target, dtype=float).reshape(3)
        normal = _unit(np.asarray(normal, dtype=float).reshape(3))
        n_sub = max(1, int(round(cfg.control_dt / sim.time_step)))
        t0 = sim.time
        overshoot = self._overshoot(overshoot)
        plan = self.plan(sim.q(), target, normal, top, overshoot, slow_from)
        if isinstance(plan, str):
            return TouchResult("unreachable", target, normal, reason=plan)
        finger = FINGERS[plan.finger]
        pose0 = sim.body_pose(body)
        st = None

        def run(phase: str, q_cmd: np.ndarray) -> TactileState:
            sim.set_targets(q_cmd)
            sim.step(n_sub)
            state = sim.tactile()
            if on_step is not None:
                on_step(phase, q_cmd, state)
            return state

        sent_index = [0, 0]  # the last transit and approach commands sent
        for i, q_cmd in enumerate(plan.transit):
            sent_index[0] = i
            st = run("transit", q_cmd)
            if float(st.force.max()) >= cfg.contact_force:
                break  # the hand met something on the way: no approach from here
        blocked = float(st.force.max()) >= cfg.contact_force
        # the arm lags its commands: wait at the pre-touch pose until it stands there (not when
        # blocked: that pose lies beyond what the hand met)
        for _ in range(0 if blocked else int(round(cfg.settle_time / cfg.control_dt))):
            if float(np.abs(sim.q() - plan.transit[-1]).max()) < cfg.settle_tolerance:
                break
            st = run("transit", plan.transit[-1])
        # the touch as the pads read it at the first contact: per pad, the pressure-weighted
        # centre of its most pressed texels, moved out to the skin
        weight = np.zeros(len(PAD_ORDER))
        where = np.zeros((len(PAD_ORDER), 3))
        facing = np.zeros((len(PAD_ORDER), 3))

        def read(state: TactileState) -> None:
            q_now = sim.q()
            for i in np.flatnonzero(state.totals > 0):
                pos, nrm = self.robot.texels(q_now, self.pads[PAD_ORDER[i]])
                w = state.pressure[i]
                weight[i] += w.sum()
                # the pressure-weighted centre of the most pressed texel and its neighbours,
                # moved out from the sensing layer to the skin
                j = int(np.argmax(w))
                near = np.linalg.norm(pos - pos[j], axis=1) < 0.0045
                wn = w * near
                c = wn @ pos / wn.sum()
                m = _unit(wn @ nrm)
                where[i] += w.sum() * (c + SKIN_DEPTH * m)
                facing[i] += w.sum() * m

        for i, q_cmd in enumerate([] if blocked else plan.approach):
            sent_index[1] = i
            st = run("approach", q_cmd)
            if float(st.force.max()) >= cfg.contact_force:
                # the first reading, before the finger's push can have moved the object
                read(st)
                break
        touched = weight > 0
        contact = pad_normal = None
        if blocked:
            touched[:] = False  # a collision on the way, not the touch aimed at
        if touched.any():
            pad = int(np.argmax(weight))
            contact = where[pad] / weight[pad]
            pad_normal = _unit(facing[pad])
            reading = TactileState(
                pressure=np.zeros((len(PAD_ORDER), 0)),
                force=np.zeros(len(PAD_ORDER)),
                touch_points=contact[None],
                touch_normals=-pad_normal[None],  # the object's outward normal
                touch_pads=np.array([pad]),
                touch_bodies=np.array([body]),
                touch_forces=np.array([np.inf]),
            )
            if on_touch is not None:
                on_touch(reading)
        # retract: the way the hand came, backwards (commands it has followed, clear of the
        # object): out along the approach and up the descent to the safe height (back along a
        # straight transit to where it began); blocked in transit, back to where that leg began
        if blocked:
            back = plan.transit[sent_index[0] :: -1]
            start = plan.descent if sent_index[0] >= plan.descent else 0
            back = back[: sent_index[0] - start + 1]
        else:
            back = np.vstack(
                [
                    # away from the surface: the approach 3x and the descent 2x as fast
                    plan.approach[sent_index[1] :: -3],
                    plan.transit[: plan.descent - 1 if plan.descent else None : -2],
                ]
            )
        for q_cmd in back:
            st = run("retract", q_cmd)
        moved = float(np.linalg.norm(sim.body_pose(body)[:3, 3] - pose0[:3, 3]))
        duration = sim.time - t0
        if blocked:
            return TouchResult(
                "blocked",
                target,
                normal,
                finger.name,
                object_displacement=moved,
                duration=duration,
                reason="a pad met something on the way to the pre-touch pose",
            )
        if contact is None:
            return TouchResult(
                "missed",
                target,
                normal,
                finger.name,
                object_displacement=moved,
                duration=duration,
                reason=f"no contact within {1000 * overshoot:.0f} mm past the target",
            )
        return TouchResult(
            "touched",
            target,
            normal,
            finger.name,
            contact,
            float(np.linalg.norm(contact - target)),
            moved,
            duration,
        )
