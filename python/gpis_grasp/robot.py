"""The robot: Schunk LWA3 arm + Schunk Dextrous Hand, kinematics from the project's own URDF.

``Robot`` wraps the C++ model (``_core.RobotModel``: urdfdom -> KDL tree -> flat kinematic pass).
Every query is batched: ``q`` is ``(n,)`` or ``(B, n)`` (n = 14 actuated joints: 7 arm, 7 hand),
``frames`` a sequence of F frame names (or one name, which drops the F axis). Results are in the
URDF root frame ``world`` (the floor under the pedestal, z up):

- ``frame_poses(q, frames)`` -> ``(B?, F?, 4, 4)`` world_T_frame
- ``frame_positions(q, frames)`` -> ``(B?, F?, 3)``
- ``point_positions(q, frames, points)`` / ``point_jacobians(q, frames, points)`` ->
  ``(B?, F?, 3)`` / ``(B?, F?, 3, n)`` for points fixed in the frames (frame coordinates)
- ``axis_directions(q, frames, axes)`` / ``axis_jacobians(q, frames, axes)`` -> the same for
  directions fixed in the frames (default: each frame's z axis)
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Union

import numpy as np

from gpis_grasp import _core
from gpis_grasp._arrays import real_array

DEFAULT_URDF = "lwa3_sdh.urdf"
DEFAULT_PADS = "sdh_tactile_pads.json"

#: Grasp-centre frame 0.15 m above the palm origin; its z axis is the hand's approach axis.
PALM_CENTRE = "palm_centre"
#: Pad frames (z along the pad normal at the pad centre) of the distal links, fingers 1, 2, thumb.
FINGERTIP_PADS = ("finger_13_pad", "finger_23_pad", "thumb_3_pad")
#: Pad frames of the proximal links, fingers 1, 2, thumb.
PROXIMAL_PADS = ("finger_12_pad", "finger_22_pad", "thumb_2_pad")
#: Fingertip contact frames: on the curved inner face near the distal end, z the surface normal.
FINGERTIPS = ("finger_1_tip", "finger_2_tip", "thumb_tip")
#: Ends of the distal links on their axes (z along the link).
FINGER_ENDS = ("finger_1_end", "finger_2_end", "thumb_end")
#: Order of the six tactile pads in the simulated world, in tactile readings and in the
#: controller's (6,) pressure vector.
PAD_ORDER: tuple[str, ...] = FINGERTIP_PADS + PROXIMAL_PADS


@dataclass(frozen=True)
class Finger:
    """One finger of the hand: its pads and its flexion joints."""

    name: str
    tip_pad: str  #: the distal link's pad
    proximal_pad: str
    flexion_joints: tuple[str, str]  #: proximal, distal

    @property
    def pad_indices(self) -> tuple[int, int]:
        """Indices of its (tip, proximal) pads in :data:`PAD_ORDER`."""
        return PAD_ORDER.index(self.tip_pad), PAD_ORDER.index(self.proximal_pad)


#: Fingers 1, 2 and the thumb.
FINGERS: tuple[Finger, ...] = (
    Finger("finger_1", "finger_13_pad", "finger_12_pad", ("finger_12", "finger_13")),
    Finger("finger_2", "finger_23_pad", "finger_22_pad", ("finger_22", "finger_23")),
    Finger("thumb", "thumb_3_pad", "thumb_2_pad", ("thumb_2", "thumb_3")),
)
#: The six flexion joints (every finger's proximal and distal joint), finger by finger.
HAND_FLEXION_JOINTS: tuple[str, ...] = tuple(j for f in FINGERS for j in f.flexion_joints)
#: The seven actuated hand joints, in the controller's posture-target order.
HAND_JOINTS: tuple[str, ...] = ("knuckle",) + HAND_FLEXION_JOINTS
#: Links drawn in figures and the replay: a polyline per chain (arm, finger 1, finger 2, thumb).
DRAW_CHAINS: tuple[tuple[str, ...], ...] = (
    (
        "pedestal_link",
        "arm_base_link",
        "arm_1_link",
        "arm_2_link",
        "arm_3_link",
        "arm_4_link",
        "arm_5_link",
        "arm_6_link",
        "arm_7_link",
        "palm_link",
    ),
    ("palm_link", "finger_11_link", "finger_12_link", "finger_13_link", "finger_1_end"),
    ("palm_link", "finger_21_link", "finger_22_link", "finger_23_link", "finger_2_end"),
    ("palm_link", "thumb_1_link", "thumb_2_link", "thumb_3_link", "thumb_end"),
)

#: Home posture: palm centre about (0.42, 0, 0.88) above the table in front (+x), approach axis
#: pointing down; hand pre-shaped spherical (knuckle pi/3), fingers half open.
HOME_POSTURE: dict[str, float] = {
    "arm_1": 0.0,
    "arm_2": -0.4,
    "arm_3": 0.0,
    "arm_4": -1.3,
    "arm_5": 0.0,
    "arm_6": -1.4,
    "arm_7": 0.0,
    "knuckle": math.pi / 3,
    "finger_12": -math.pi / 6,
    "finger_13": math.pi / 6,
    "finger_22": -math.pi / 6,
    "finger_23": math.pi / 6,
    "thumb_2": -math.pi / 6,
    "thumb_3": math.pi / 6,
}
#: Arm joints of the grasp's start posture: the home posture raised by 0.1 m (palm centre about
#: (0.40, 0, 0.98), approach axis 10 degrees from straight down), so the open fingers (lowest at
#: z ~ 0.90) clear the tallest object (0.82) wherever it stands.
START_ARM: dict[str, float] = {"arm_2": -0.2, "arm_4": -1.225, "arm_6": -1.55}

Frames = Union[str, Sequence[str]]


def default_urdf_dir() -> Path:
    """Folder of the robot description: installed ``gpis_grasp/urdf``, else the repo's ``urdf/``."""
    here = Path(__file__).resolve().parent
    for candidate in (here / "urdf", here.parent.parent / "urdf"):
        if (candidate / DEFAULT_URDF).is_file():
            return candidate
    raise FileNotFoundError(
        f"{DEFAULT_URDF} is neither installed in {here / 'urdf'} nor in a source checkout at "
        f"{here.parent.parent / 'urdf'}"
    )


def default_urdf_path() -> Path:
    """Path of the LWA3 + SDH URDF."""
    return default_urdf_dir() / DEFAULT_URDF


@dataclass(frozen=True)
class TactilePad:
    """One 6 x 14 SDH tactile pad; texels row-major (row 0 nearest the finger base)."""

    name: str
    finger: str
    link: str  #: link whose frame the texels are given in
    frame: str  #: the pad's named frame (z along the pad normal at its centre)
    rows: int
    cols: int
    positions: np.ndarray  #: (rows * cols, 3) texel centres in the link frame, m
    normals: np.ndarray  #: (rows * cols, 3) unit outward normals in the link frame
    active: np.ndarray  #: (rows * cols,) bool, texels that report pressure


def load_tactile_pads(path: str | Path | None = None) -> dict[str, TactilePad]:
    """Texel layouts of the six pads by name (``finger_12_pad`` ...), from the JSON file."""
    path = Path(path) if path is not None else default_urdf_dir() / DEFAULT_PADS
    if not path.is_file():
        raise FileNotFoundError(f"tactile pad file not found: {path}")
    data = json.loads(path.read_text())
    pads = {}
    for p in data["pads"]:
        pads[p["name"]] = TactilePad(
            name=p["name"],
            finger=p["finger"],
            link=p["link"],
            frame=p["frame"],
            rows=int(data["rows"]),
            cols=int(data["cols"]),
            positions=np.array(p["positions"], dtype=float),
            normals=np.array(p["normals"], dtype=float),
            active=np.array(p["active"], dtype=bool),
        )
    return pads


class Robot:
    """Immutable kinematic model with batched numpy queries. Build with ``Robot.from_urdf``."""

    def __init__(self, model: _core.RobotModel) -> None:
        self._model = model
        self._n = int(model.num_joints)
        self._joint_names = tuple(model.joint_names)
        self._frame_names = tuple(model.frame_names)
        self._frame_set = frozenset(self._frame_names)

    @classmethod
    def from_urdf(cls, path: str | Path) -> Robot:
        """Loads a URDF file: FileNotFoundError if it does not exist, ValueError if not a URDF."""
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"URDF file not found: {path}")
        return cls(_core.RobotModel.from_urdf_file(str(path)))

    @classmethod
    def from_urdf_string(cls, urdf_xml: str) -> Robot:
        """Loads URDF text; ValueError if it is not a URDF."""
        return cls(_core.RobotModel.from_urdf_string(urdf_xml))

    # ---- description ----
    @property
    def model(self) -> _core.RobotModel:
        """The C++ model (for the controller's hot path)."""
        return self._model

    @property
    def name(self) -> str:
        return str(self._model.name)

    @property
    def num_joints(self) -> int:
        return self._n

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Actuated joints in q order."""
        return self._joint_names

    @property
    def frame_names(self) -> tuple[str, ...]:
        """Every link of the URDF (frames), parent first."""
        return self._frame_names

    @property
    def lower_limits(self) -> np.ndarray:
        return np.array(self._model.lower_limits)

    @property
    def upper_limits(self) -> np.ndarray:
        return np.array(self._model.upper_limits)

    @property
    def velocity_limits(self) -> np.ndarray:
        return np.array(self._model.velocity_limits)

    @property
    def effort_limits(self) -> np.ndarray:
        return np.array(self._model.effort_limits)

    @property
    def coupling(self) -> np.ndarray:
        """C (n_tree, n): KDL tree joint positions q_tree = C q + tree_offset."""
        return np.array(self._model.coupling)

    def joint_index(self, joint: str) -> int:
        """Index of an actuated joint in q; ValueError for unknown or mimic joints."""
        return int(self._model.joint_index(joint))

    def frame_index(self, frame: str) -> int:
        return int(self._model.frame_index(frame))

    def home_posture(self) -> np.ndarray:
        """q0, shape (n,), from HOME_POSTURE (0 for joints it does not name), clipped to limits."""
        q = np.array([HOME_POSTURE.get(name, 0.0) for name in self._joint_names])
        return np.clip(q, self.lower_limits, self.upper_limits)

    def random_q(self, rng: np.random.Generator, size: int | None = None) -> np.ndarray:
        """Uniform joint vectors within the limits: (n,) or (size, n)."""
        shape = (self._n,) if size is None else (size, self._n)
        return rng.uniform(self.lower_limits, self.upper_limits, size=shape)

    # ---- batched queries ----
    def frame_poses(self, q: np.ndarray, frames: Frames) -> np.ndarray:
        """world_T_frame, shape (B?, F?, 4, 4)."""
        qs, batch = self._qs(q)
        names, single = self._frames(frames)
        out = np.asarray(self._model.frame_poses(qs, names)).reshape(qs.shape[0], len(names), 4, 4)
        return self._shape(out, batch, single)

    def frame_positions(self, q: np.ndarray, frames: Frames) -> np.ndarray:
        """Frame origins in world, shape (B?, F?, 3)."""
        return self.frame_poses(q, frames)[..., :3, 3]

    def point_positions(self, q: np.ndarray, frames: Frames, points: np.ndarray) -> np.ndarray:
        """World positions of points fixed in frames: points (F, 3) or (3,) -> (B?, F?, 3)."""
        qs, batch = self._qs(q)
        names, single = self._frames(frames)
        pts = self._vectors(points, len(names), "points")
        out = np.asarray(self._model.point_positions(qs, names, pts)).reshape(
            qs.shape[0], len(names), 3
        )
        return self._shape(out, batch, single)

    def point_jacobians(
        self, q: np.ndarray, frames: Frames, points: np.ndarray | None = None
    ) -> np.ndarray:
        """J_p_q of points fixed in frames (default: the frame origins): (B?, F?, 3, n)."""
        qs, batch = self._qs(q)
        names, single = self._frames(frames)
        pts = self._vectors(np.zeros(3) if points is None else points, len(names), "points")
        _, jac = self._model.point_jacobians(qs, names, pts)
        out = np.asarray(jac).reshape(qs.shape[0], len(names), 3, self._n)
        return self._shape(out, batch, single)

    def axis_directions(
        self, q: np.ndarray, frames: Frames, axes: np.ndarray | None = None
    ) -> np.ndarray:
        """World directions of axes fixed in frames (default: each frame's z): (B?, F?, 3)."""
        qs, batch = self._qs(q)
        names, single = self._frames(frames)
        ax = self._vectors(np.array([0.0, 0.0, 1.0]) if axes is None else axes, len(names), "axes")
        out = np.asarray(self._model.axis_directions(qs, names, ax)).reshape(
            qs.shape[0], len(names), 3
        )
        return self._shape(out, batch, single)

    def axis_jacobians(
        self, q: np.ndarray, frames: Frames, axes: np.ndarray | None = None
    ) -> np.ndarray:
        """J_d_q of axes fixed in frames (default: each frame's z): (B?, F?, 3, n)."""
        qs, batch = self._qs(q)
        names, single = self._frames(frames)
        ax = self._vectors(np.array([0.0, 0.0, 1.0]) if axes is None else axes, len(names), "axes")
        _, jac = self._model.axis_jacobians(qs, names, ax)
        out = np.asarray(jac).reshape(qs.shape[0], len(names), 3, self._n)
        return self._shape(out, batch, single)

    def texels(self, q: np.ndarray, pad: TactilePad) -> tuple[np.ndarray, np.ndarray]:
        """World positions and normals of a pad's texels: each (B?, rows * cols, 3)."""
        frames = [pad.link] * pad.positions.shape[0]
        return self.point_positions(q, frames, pad.positions), self.axis_directions(
            q, frames, pad.normals
        )

    # ---- argument handling ----
    def _qs(self, q: np.ndarray) -> tuple[np.ndarray, bool]:
        arr = real_array("q", q)
        if arr.ndim not in (1, 2) or arr.shape[-1] != self._n:
            raise ValueError(
                f"q has shape {arr.shape}, expected ({self._n},) or (B, {self._n}) for the "
                f"{self._n} actuated joints {self._joint_names}"
            )
        bad = ~np.isfinite(arr)
        if bad.any():
            idx = np.argwhere(bad)[0]
            raise ValueError(
                f"q has a non-finite entry at {tuple(int(i) for i in idx)} "
                f"(joint '{self._joint_names[int(idx[-1])]}')"
            )
        return np.ascontiguousarray(arr.reshape(-1, self._n)), arr.ndim == 2

    def _frames(self, frames: Frames) -> tuple[list[str], bool]:
        single = isinstance(frames, str)
        if not single and (
            frames is None or isinstance(frames, bytes) or not isinstance(frames, Iterable)
        ):
            raise ValueError(
                f"frames is {frames!r}: expected a frame name or a sequence of frame names"
            )
        names = [frames] if single else list(frames)
        for f in names:
            if not isinstance(f, str):
                raise ValueError(f"frames holds {f!r}: frame names are strings")
            if f not in self._frame_set:
                raise ValueError(f"unknown frame '{f}' (not a link of robot '{self.name}')")
        return [str(f) for f in names], single

    @staticmethod
    def _vectors(values: np.ndarray, count: int, what: str) -> np.ndarray:
        arr = real_array(what, values)
        if arr.shape == (3,):
            arr = np.broadcast_to(arr, (count, 3))
        if arr.shape != (count, 3):
            raise ValueError(
                f"{what} has shape {arr.shape}, expected (3,) or ({count}, 3) for {count} frames"
            )
        if not np.isfinite(arr).all():
            raise ValueError(f"{what} has non-finite entries")
        return np.ascontiguousarray(arr)

    @staticmethod
    def _shape(out: np.ndarray, batch: bool, single: bool) -> np.ndarray:
        if single:
            out = out[:, 0]
        if not batch:
            out = out[0]
        return out


def start_posture(robot: Robot | None = None) -> np.ndarray:
    """q0 (14,) of the grasp runs: the home posture with the arm raised (:data:`START_ARM`)."""
    robot = robot or load_default_robot()
    q = robot.home_posture()
    for name, value in START_ARM.items():
        q[robot.joint_index(name)] = value
    return q


def load_default_robot() -> Robot:
    """The LWA3 + SDH from the installed (or source-tree) ``urdf/lwa3_sdh.urdf``."""
    return Robot.from_urdf(default_urdf_path())
