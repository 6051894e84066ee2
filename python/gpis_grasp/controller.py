"""The reach-and-grasp controller of the paper's Algorithm 1 (C++ core in ``cpp/controller``).

``ReachGraspController(robot, potential, table_z=TABLE_TOP_Z, **gains)``: each ``step(q, dq,
pressure)`` evaluates every task variable, blends the precisions by the potential f at the palm and
the tips, solves the per-step operational-space problem in closed form and returns the joint targets
for the next control period (``ctrl.dt``, 0.01 s). The C++ side holds a shared reference to the
potential: a GPIS that is refined in place with ``add()`` takes effect at the next step.

``rollout(robot, potential, ...)`` runs the closed loop kinematically (q <- q_next) and logs it;
``grasp_criteria(robot, log)`` checks the kinematic success criteria on such a log.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Union

import numpy as np

from gpis_grasp import _core
from gpis_grasp._arrays import real_array, real_scalar
from gpis_grasp.robot import HAND_JOINTS, PAD_ORDER, Robot
from gpis_grasp.scene import TABLE_TOP_Z

__all__ = [
    "GAIN_NAMES",
    "PARAMETER_NAMES",
    "PalmLifter",
    "ReachGraspController",
    "TaskState",
    "grasp_criteria",
    "rollout",
]

#: Keyword gains of ReachGraspController that set precisions and step parameters (the fields of
#: the C++ ReachGraspGains, in declaration order).
GAIN_NAMES: tuple[str, ...] = tuple(_core.REACH_GRASP_GAIN_NAMES)
#: Keyword gains that set the geometry of the task variables (the fields of TaskParameters).
PARAMETER_NAMES: tuple[str, ...] = tuple(_core.TASK_PARAMETER_NAMES)

Pressure = Union[Mapping[str, float], Sequence[float], np.ndarray, None]


def _gain_value(name: str, value: Any) -> Any:
    """A keyword gain's value as the core takes it (arrays, a bool, or a real scalar)."""
    if name in ("W", "posture_target"):
        return real_array(name, value)
    if name == "dynamic":
        return bool(value)
    return real_scalar(name, value)


@dataclass(frozen=True)
class TaskState:
    """One task variable's current value y (d,), target y_target (d,) and precision rho (d,)."""

    y: np.ndarray
    y_target: np.ndarray
    rho: np.ndarray


class ReachGraspController:
    """Algorithm 1 for ``robot`` on ``potential`` (any ``gpis_grasp.Potential`` on R^3).

    Keyword gains: any of ``GAIN_NAMES`` (precisions, ``dt``, ``max_step``, ``dynamic``, ``W``) and
    ``PARAMETER_NAMES`` (margins, tactile stiffness, ``posture_target`` for the 7 hand joints; the
    default is the hand part of ``robot.home_posture()``). Unknown names raise ValueError.
    """

    def __init__(
        self,
        robot: Robot,
        potential: _core.Potential,
        table_z: float = TABLE_TOP_Z,
        **gains: Any,
    ) -> None:
        if not isinstance(potential, _core.Potential):
            raise ValueError(
                f"potential must be a gpis_grasp.Potential, got {type(potential).__name__}"
            )
        unknown = sorted(set(gains) - set(GAIN_NAMES) - set(PARAMETER_NAMES))
        if unknown:
            raise ValueError(
                f"unknown gains {unknown}; known: {sorted(GAIN_NAMES + PARAMETER_NAMES)}"
            )
        g = _core.ReachGraspGains()
        p = _core.TaskParameters()
        home = robot.home_posture()
        p.posture_target = np.array([home[robot.joint_index(j)] for j in HAND_JOINTS], dtype=float)
        for name, value in gains.items():
            setattr(g if name in GAIN_NAMES else p, name, _gain_value(name, value))
        self._robot = robot
        self._potential = potential
        self._core = _core.ReachGraspController(
            robot.model, potential, real_scalar("table_z", table_z), g, p
        )
        self._names = [t.name for t in self._core.tasks]

    # ---- the control step ----
    def step(
        self, q: np.ndarray, dq: np.ndarray | None = None, pressure: Pressure = None
    ) -> np.ndarray:
        """Joint targets (n,) for the next control period from q (n,), optionally dq (n,) rad/s and
        pressure: a dict pad name -> total pressure, or (6,) in the order of
        ``gpis_grasp.robot.PAD_ORDER``."""
        q = self._vector(q, "q")
        dq = None if dq is None else self._vector(dq, "dq")
        return np.asarray(self._core.step(q, dq, self._pressure(pressure)))

    @property
    def gains(self) -> dict[str, Any]:
        """name -> value of every ``GAIN_NAMES`` gain (a copy; ``set_gains`` changes them)."""
        g = self._core.gains  # the core's copy: W views it, not the controller's own gains
        return {name: getattr(g, name) for name in GAIN_NAMES}

    def set_gains(self, **gains: Any) -> None:
        """Changes some of the ``GAIN_NAMES`` gains from the next step on; the others, and the
        last steps' state, stay. The task geometry (``PARAMETER_NAMES``) is fixed at
        construction. ValueError for an unknown name or a bad value, the gains then unchanged."""
        unknown = sorted(set(gains) - set(GAIN_NAMES))
        if unknown:
            fixed = sorted(set(unknown) & set(PARAMETER_NAMES))
            if fixed:
                raise ValueError(f"{fixed} set the task geometry, fixed at construction")
            raise ValueError(f"unknown gains {unknown}; known: {sorted(GAIN_NAMES)}")
        g = _core.ReachGraspGains()
        for name, value in self.gains.items():
            setattr(g, name, value)
        for name, value in gains.items():
            setattr(g, name, _gain_value(name, value))
        self._core.set_gains(g)

    def set_potential(self, potential: _core.Potential) -> None:
        """Swap the potential (the next step uses it)."""
        if not isinstance(potential, _core.Potential):
            raise ValueError(
                f"potential must be a gpis_grasp.Potential, got {type(potential).__name__}"
            )
        self._core.set_potential(potential)
        self._potential = potential

    # ---- state after the last step ----
    @property
    def potential(self) -> _core.Potential:
        return self._potential

    @property
    def robot(self) -> Robot:
        return self._robot

    @property
    def dt(self) -> float:
        """Control period, s."""
        return float(self._core.dt)

    @property
    def table_z(self) -> float:
        return float(self._core.table_z)

    @property
    def task_names(self) -> list[str]:
        return list(self._names)

    @property
    def tasks(self) -> dict[str, TaskState]:
        """name -> TaskState(y, y_target, rho) after the last step."""
        return {
            t.name: TaskState(np.asarray(t.y), np.asarray(t.y_target), np.asarray(t.rho))
            for t in self._core.tasks
        }

    def jacobians(self) -> dict[str, np.ndarray]:
        """name -> J_y_q (d, n) after the last step."""
        return {t.name: np.asarray(t.J) for t in self._core.tasks}

    @property
    def palm_f(self) -> float:
        """f at the palm centre."""
        return float(self._core.palm_f)

    @property
    def tip_f(self) -> np.ndarray:
        """f at the three fingertip contact frames (fingers 1, 2, thumb), (3,)."""
        return np.asarray(self._core.tip_f)

    @property
    def opposition(self) -> float:
        """|sum of the tip normals| (the paper's y_o; 0 when the fingers oppose)."""
        return float(self._core.opposition)

    @property
    def points(self) -> np.ndarray:
        """(P, 3) world positions of every task point after the last step."""
        return np.asarray(self._core.points)

    def log_entry(self) -> dict[str, np.ndarray]:
        """Flat record of the last step: '<task>/y', '<task>/y_target', '<task>/rho' per task, and
        'palm_f', 'tip_f', 'opposition', 'palm_position'."""
        out: dict[str, np.ndarray] = {}
        for t in self._core.tasks:
            out[f"{t.name}/y"] = np.asarray(t.y)
            out[f"{t.name}/y_target"] = np.asarray(t.y_target)
            out[f"{t.name}/rho"] = np.asarray(t.rho)
        out["palm_f"] = np.asarray(self.palm_f)
        out["tip_f"] = self.tip_f
        out["opposition"] = np.asarray(self.opposition)
        out["palm_position"] = out["palm_position/y"]
        return out

    # ---- argument handling ----
    def _vector(self, v: np.ndarray, name: str) -> np.ndarray:
        a = real_array(name, v)
        n = self._robot.num_joints
        if a.shape != (n,):
            raise ValueError(f"{name} has shape {a.shape}, expected ({n},)")
        if not np.isfinite(a).all():
            raise ValueError(f"{name} holds NaN or inf")
        return a

    @staticmethod
    def _pressure(pressure: Pressure) -> np.ndarray | None:
        if pressure is None:
            return None
        if isinstance(pressure, Mapping):
            unknown = sorted(set(pressure) - set(PAD_ORDER))
            if unknown:
                raise ValueError(f"pressure names unknown pads {unknown}; pads: {PAD_ORDER}")
            a = np.array(
                [real_scalar(f"pressure['{name}']", pressure.get(name, 0.0)) for name in PAD_ORDER]
            )
        else:
            a = real_array("pressure", pressure)
            if a.shape != (6,):
                raise ValueError(
                    f"pressure has shape {a.shape}, expected (6,) in the order {PAD_ORDER}"
                )
        if not np.isfinite(a).all():
            raise ValueError("pressure holds NaN or inf")
        return a


#: Frames checked against the table top in grasp_criteria: every moving link from the elbow on.
_TABLE_CHECK_SKIP = ("world", "pedestal_link", "arm_base_link", "arm_1_link", "arm_2_link")


def rollout(
    robot: Robot,
    potential: _core.Potential,
    q0: np.ndarray | None = None,
    steps: int = 600,
    table_z: float = TABLE_TOP_Z,
    **gains: Any,
) -> dict[str, np.ndarray]:
    """Closed-loop kinematic rollout q <- q_next from q0 (default: the home posture).

    Returns arrays over the T = steps control steps: 't' (T,) s, 'q' (T + 1, n), 'palm_f' (T,),
    'tip_f' (T, 3), 'opposition' (T,), 'palm_position' (T, 3), 'palm_speed' (T,) m/s, 'points'
    (T, P, 3) task points, and per task '<name>/y', '<name>/y_target', '<name>/rho' (T, d).
    Stops early (shorter arrays) if q becomes non-finite; 'finite' tells whether it stayed finite.
    """
    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    ctrl = ReachGraspController(robot, potential, table_z, **gains)
    q = robot.home_posture() if q0 is None else real_array("q0", q0).copy()
    qs = [q]
    entries: list[dict[str, np.ndarray]] = []
    points = []
    finite = True
    for _ in range(steps):
        q_next = ctrl.step(q)
        entries.append(ctrl.log_entry())
        points.append(ctrl.points)
        if not np.isfinite(q_next).all():
            finite = False
            break
        q = q_next
        qs.append(q)
    log: dict[str, np.ndarray] = {k: np.array([e[k] for e in entries]) for k in entries[0]}
    T = len(entries)
    log["t"] = ctrl.dt * np.arange(1, T + 1)
    log["q"] = np.array(qs)
    log["points"] = np.array(points)
    speed = np.linalg.norm(np.diff(log["palm_position"], axis=0), axis=1) / ctrl.dt
    log["palm_speed"] = np.concatenate([[0.0], speed]) if T > 0 else np.zeros(0)
    log["finite"] = np.asarray(finite)
    log["dt"] = np.asarray(ctrl.dt)
    log["table_z"] = np.asarray(table_z)
    return log


def grasp_criteria(
    robot: Robot,
    log: Mapping[str, np.ndarray],
    tip_tolerance: float = 0.02,
    opposition_tolerance: float = 0.3,
    horizon: float = 6.0,
) -> dict[str, Any]:
    """The kinematic success criteria on a rollout log.

    At the last step within ``horizon`` seconds every fingertip has |f| < tip_tolerance and the
    opposition |sum of tip normals| < opposition_tolerance; over the whole run no joint leaves its
    limits, nothing is NaN, and no link frame from the elbow on and no task point (palm face, finger
    joints, tips, ends) is below the table top. Returns the flags, 'success' (all of them), the
    final values and 'time_to_grasp' (s, first step from which both grasp criteria hold to the end;
    NaN if never).
    """
    t = np.asarray(log["t"])
    within = t <= horizon + 1e-9
    tip_f = np.asarray(log["tip_f"])[within]
    opp = np.asarray(log["opposition"])[within]
    q = np.asarray(log["q"])
    table_z = float(log["table_z"])
    finite = bool(log["finite"]) and bool(np.isfinite(q).all()) and bool(np.isfinite(tip_f).all())
    lo, hi = robot.lower_limits, robot.upper_limits
    in_limits = bool(((q >= lo - 1e-12) & (q <= hi + 1e-12)).all())
    frames = [f for f in robot.frame_names if f not in _TABLE_CHECK_SKIP]
    link_z = robot.frame_positions(q, frames)[..., 2]
    point_z = np.asarray(log["points"])[..., 2]
    lowest = float(min(link_z.min(), point_z.min()))
    above_table = lowest >= table_z
    ok = (np.abs(tip_f) < tip_tolerance).all(axis=1) & (opp < opposition_tolerance)
    grasped = bool(ok[-1]) if ok.size else False
    if grasped:
        bad = np.flatnonzero(~ok)
        first = 0 if bad.size == 0 else int(bad[-1]) + 1
        time_to_grasp = float(t[within][first])
    else:
        time_to_grasp = float("nan")
    return {
        "success": grasped and finite and in_limits and above_table,
        "tips_on_surface": bool((np.abs(tip_f[-1]) < tip_tolerance).all()) if tip_f.size else False,
        "opposed": bool(opp[-1] < opposition_tolerance) if opp.size else False,
        "finite": finite,
        "in_limits": in_limits,
        "above_table": above_table,
        "final_tip_f": tip_f[-1] if tip_f.size else np.full(3, np.nan),
        "final_opposition": float(opp[-1]) if opp.size else float("nan"),
        "lowest_z": lowest,
        "time_to_grasp": time_to_grasp,
    }


def _orientation_error(R: np.ndarray, R0: np.ndarray) -> np.ndarray:
    """Rotation vector (3,) taking R to R0 (world frame), small-angle accurate."""
    E = R0 @ R.T
    return 0.5 * np.array([E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]])


def _skew(a: np.ndarray) -> np.ndarray:
    """(K, 3, 3) cross-product matrices of the rows of a (K, 3)."""
    S = np.zeros((len(a), 3, 3))
    S[:, 0, 1], S[:, 0, 2], S[:, 1, 2] = -a[:, 2], a[:, 1], -a[:, 0]
    return S - S.transpose(0, 2, 1)


class PalmLifter:
    """Differential IK on the arm joints: the palm centre up along world z from where it stood
    at ``q``, its orientation kept loosely (the lift after a grasp).

    One weighted damped least-squares step per call: position rows weighted 1, orientation rows
    ``orientation_weight`` (a small tilt of a held object costs nothing, a joint driven into its
    limit loses the object); the step cost of each arm joint grows as it nears a limit, and the
    result is clipped to the limits minus ``limit_margin``, so the commanded palm path is one the
    arm can follow. One step per control period tracks a smooth lift path (<= 1.5 mm per step);
    the next call starts from the previous solution."""

    def __init__(
        self,
        robot: Robot,
        q: np.ndarray,
        orientation_weight: float = 0.1,
        limit_margin: float = 0.05,
        max_step: float = 0.01,
    ) -> None:
        self.robot = robot
        T = robot.frame_poses(q, "palm_centre")
        self.p0, self.R0 = T[:3, 3].copy(), T[:3, :3].copy()
        self.arm = np.arange(7)
        self.w = np.r_[np.ones(3), np.full(3, orientation_weight)]
        lo, hi = robot.lower_limits[self.arm], robot.upper_limits[self.arm]
        self.lo, self.hi = lo + limit_margin, hi - limit_margin
        self.max_step = max_step  #: rad per call

    def target(self, q_ref: np.ndarray, dz: float) -> np.ndarray:
        """Joint targets (n,) from q_ref that move the palm centre towards p0 + dz e_z."""
        r = self.robot
        q = q_ref.copy()
        T = r.frame_poses(q, "palm_centre")
        e = np.concatenate(
            [self.p0 + np.array([0, 0, dz]) - T[:3, 3], _orientation_error(T[:3, :3], self.R0)]
        )
        Jp = r.point_jacobians(q, "palm_centre")[:, self.arm]
        # Angular Jacobian from the axis Jacobians: omega x a_k = dA_k / dq (x, y, z axes).
        Ja = r.axis_jacobians(q, ["palm_centre"] * 3, np.eye(3))[:, :, self.arm]
        A = T[:3, :3].T  # rows: the frame's axes in world
        Jw = 0.5 * np.einsum("kij,kjn->in", _skew(A), Ja)  # 0.5 sum_k a_k x dA_k/dq
        J = np.vstack([Jp, Jw])
        qa = q[self.arm]
        # Step cost rising smoothly within 0.15 rad of a limit (margin excluded).
        room = np.minimum(qa - self.lo, self.hi - qa)
        cost = 1e-3 + 10.0 * np.clip(1.0 - room / 0.15, 0.0, 1.0) ** 2
        Jw_ = J * self.w[:, None]
        dq = np.linalg.solve(Jw_.T @ Jw_ + np.diag(cost), Jw_.T @ (self.w * e))
        dq *= min(1.0, self.max_step / max(float(np.abs(dq).max()), 1e-12))  # no null-space jumps
        q[self.arm] = np.clip(qa + dq, self.lo, self.hi)
        return q
