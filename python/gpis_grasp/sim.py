"""The simulated world: Bullet physics with the LWA3 + SDH, its tactile pads, and the scene.

``SimWorld`` wraps ``_core.World`` (Bullet, double precision; the robot is a btMultiBody built from
the project's URDF, the same description the kinematic model reads). Frames are the URDF's
``world`` (the floor under the pedestal, z up). ``build_scene`` makes the default scene: floor,
table, one object (:mod:`gpis_grasp.objects`) and the robot at its start posture, seen by the
stereo camera (:mod:`gpis_grasp.sensors`). The physics itself has no randomness.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from gpis_grasp import _core
from gpis_grasp._arrays import real_array
from gpis_grasp.objects import DEFAULT_OBJECT, ObjectLike, SceneObject, resolve_object
from gpis_grasp.robot import PAD_ORDER, default_urdf_path, load_tactile_pads, start_posture
from gpis_grasp.scene import (
    DEFAULT_CAMERA_EYE,
    DEFAULT_CAMERA_TARGET,
    DEFAULT_PLACEMENT,
    TABLE_CENTRE_XY,
    TABLE_SIZE,
    TABLE_TOP_Z,
    Placement,
)
from gpis_grasp.sensors import StereoCamera, look_at, pose

__all__ = [
    "PhysicsConfig",
    "Scene",
    "SimWorld",
    "TactileState",
    "build_scene",
]


#: The C++ world's defaults (``_core.WorldOptions``): the one place the physics defaults live.
_WORLD = _core.WorldOptions()


@dataclass(frozen=True)
class PhysicsConfig:
    """The physics of a simulated grasp (Bullet's solver; passed to :class:`SimWorld`)."""

    time_step: float = _WORLD.time_step  #: s per physics step (1 kHz)
    solver_iterations: int = _WORLD.solver_iterations
    setpoint_acceleration: float = _WORLD.setpoint_acceleration  #: rad/s^2 of the joint motors

    def __post_init__(self) -> None:
        if not (math.isfinite(self.time_step) and 0 < self.time_step <= 0.01):
            raise ValueError(
                f"PhysicsConfig.time_step must be in (0, 0.01] s, got {self.time_step!r}"
            )
        if not (isinstance(self.solver_iterations, int) and self.solver_iterations >= 1):
            raise ValueError(
                "PhysicsConfig.solver_iterations must be an integer >= 1, got "
                f"{self.solver_iterations!r}"
            )
        if not (math.isfinite(self.setpoint_acceleration) and self.setpoint_acceleration > 0):
            raise ValueError(
                "PhysicsConfig.setpoint_acceleration must be positive and finite, got "
                f"{self.setpoint_acceleration!r}"
            )

    def world_options(self) -> dict[str, Any]:
        return {
            "time_step": self.time_step,
            "solver_iterations": self.solver_iterations,
            "setpoint_acceleration": self.setpoint_acceleration,
        }


@dataclass
class TactileState:
    """Tactile reading, pads in :data:`PAD_ORDER`; the mean over the last ``step`` call."""

    pressure: np.ndarray  #: (6, 84) texel readings in [0, 1] (fraction of full scale)
    force: np.ndarray  #: (6,) normal force (N) registered per pad
    touch_points: np.ndarray  #: (K, 3) contact points on the touched surface, world
    touch_normals: np.ndarray  #: (K, 3) unit outward normals of the touched surface
    touch_pads: np.ndarray  #: (K,) pad index of each touch
    touch_bodies: np.ndarray  #: (K,) body id touched (-1: not a body)
    touch_forces: np.ndarray  #: (K,) N

    @property
    def totals(self) -> np.ndarray:
        """(6,) per-pad sums of the texel readings: the controller's pressure input."""
        return self.pressure.sum(axis=1)


class SimWorld:
    """The Bullet world with the LWA3 + SDH, its six tactile pads (:data:`PAD_ORDER`) and bodies."""

    def __init__(
        self,
        urdf_path: str | Path | None = None,
        pads: bool = True,
        **options: float,
    ) -> None:
        """options: fields of ``_core.WorldOptions`` (time_step, solver_iterations, gravity, ...);
        what is not given keeps the world's default (:class:`PhysicsConfig`'s)."""
        path = Path(urdf_path) if urdf_path is not None else default_urdf_path()
        if not path.is_file():
            raise FileNotFoundError(f"URDF file not found: {path}")
        opts = _core.WorldOptions(**options)
        self.world = _core.World.from_urdf_file(str(path), opts)
        self.joint_names: tuple[str, ...] = tuple(self.world.joint_names)
        self.pads = load_tactile_pads(path.parent / "sdh_tactile_pads.json") if pads else {}
        if pads:
            specs = []
            for name in PAD_ORDER:
                p = self.pads[name]
                pitch = _texel_pitch(p.positions)
                specs.append(
                    _core.TactilePadSpec(
                        name,
                        p.link,
                        p.positions,
                        p.normals,
                        p.active.astype(float),
                        texel_area=pitch * pitch,
                    )
                )
            self.world.set_tactile_pads(specs)
        self._link_index = {n: i for i, n in enumerate(self.world.link_names)}

    # ---- robot ----
    @property
    def time(self) -> float:
        return float(self.world.time)

    @property
    def time_step(self) -> float:
        return float(self.world.time_step)

    def q(self) -> np.ndarray:
        return np.asarray(self.world.joint_positions())

    def dq(self) -> np.ndarray:
        return np.asarray(self.world.joint_velocities())

    def set_q(self, q: np.ndarray) -> None:
        self.world.set_joint_positions(real_array("q", q))

    def set_targets(self, q: np.ndarray) -> None:
        self.world.set_joint_targets(real_array("q", q))

    def step(self, n: int = 1) -> None:
        self.world.step(int(n))

    def link_pose(self, link: str) -> np.ndarray:
        if link not in self._link_index:
            raise ValueError(f"unknown link '{link}'")
        return np.asarray(self.world.link_pose(self._link_index[link]))

    def link_poses(self, links: list[str] | None = None) -> dict[str, np.ndarray]:
        names = list(self.world.link_names) if links is None else links
        idx = [self._link_index[n] for n in names]
        flat = np.asarray(self.world.link_poses(idx)).reshape(-1, 4, 4)
        return dict(zip(names, flat))

    def tactile(self) -> TactileState:
        r = self.world.tactile()
        t = r["touches"]
        return TactileState(
            pressure=np.asarray(r["pressure"]).reshape(len(PAD_ORDER), -1),
            force=np.asarray(r["force"]),
            touch_points=np.asarray(t["world_p"]).reshape(-1, 3),
            touch_normals=np.asarray(t["world_n"]).reshape(-1, 3),
            touch_pads=np.asarray(t["pad"]),
            touch_bodies=np.asarray(t["body"]),
            touch_forces=np.asarray(t["normal_force"]),
        )

    # ---- bodies ----
    def add_floor(self, friction: float = 0.8) -> int:
        return int(self.world.add_ground_plane(0.0, friction))

    def add_table(self, friction: float = 0.8) -> int:
        sx, sy, th = TABLE_SIZE
        centre = (TABLE_CENTRE_XY[0], TABLE_CENTRE_XY[1], TABLE_TOP_Z - 0.5 * th)
        return int(self.world.add_box(np.array([sx, sy, th]), pose(centre), 0.0, friction))

    def add_object(self, obj: ObjectLike, placement: Placement) -> int:
        """An object standing upright on the table top at the placement; returns its body id."""
        obj = resolve_object(obj)
        return obj.add_body(self.world, pose(obj.centre(placement), placement.yaw))

    def body_pose(self, body: int) -> np.ndarray:
        return np.asarray(self.world.body_pose(int(body)))

    def ray_cast(self, origins: np.ndarray, ends: np.ndarray) -> dict[str, np.ndarray]:
        """Closest hits of N rays, batched in C++: hit, fraction, body, link (N,), world_p,
        world_n (N, 3)."""
        e = np.ascontiguousarray(real_array("ends", ends))
        if e.ndim != 2 or e.shape[1] != 3:
            raise ValueError(f"ends has shape {e.shape}, expected (N, 3)")
        o = real_array("origins", origins)
        try:
            o = np.ascontiguousarray(np.broadcast_to(o, e.shape))
        except ValueError:
            raise ValueError(
                f"origins has shape {o.shape}, expected (3,) or ends' shape {e.shape}"
            ) from None
        return {k: np.asarray(v) for k, v in self.world.ray_cast(o, e).items()}


def _texel_pitch(positions: np.ndarray) -> float:
    d = np.linalg.norm(positions[:, None, :] - positions[None, :, :], axis=-1)
    d[d == 0] = np.inf
    return float(np.median(d.min(axis=1)))


# ---- scenes ----
@dataclass
class Scene:
    """A world with floor, table, one object and the robot at its start posture."""

    sim: SimWorld
    body: int  #: the object's body id
    table: int
    obj: SceneObject
    placement: Placement
    camera: StereoCamera

    @property
    def true_shape(self) -> Callable[[np.ndarray], np.ndarray]:
        """The object's exact signed distance at its placement: points (N, 3) -> (N,) m."""
        return lambda points: self.obj.signed_distance(points, self.placement)

    def object_pose(self) -> np.ndarray:
        return self.sim.body_pose(self.body)

    def bounds(self, margin: float = 0.04) -> np.ndarray:
        """(2, 3) box around the object at its placement, for shape metrics."""
        return self.obj.bounds(self.placement, margin)


def build_scene(
    obj: ObjectLike = DEFAULT_OBJECT,
    placement: Placement = DEFAULT_PLACEMENT,
    q0: np.ndarray | None = None,
    settle_steps: int = 200,
    camera: StereoCamera | None = None,
    **world_options: Any,
) -> Scene:
    """Floor, table, the object standing at the placement and the robot at q0 (default:
    :func:`start_posture`), settled for settle_steps physics steps."""
    sim = SimWorld(**world_options)
    sim.add_floor()
    table = sim.add_table()
    spec = resolve_object(obj)
    body = sim.add_object(spec, placement)
    if q0 is None:
        q0 = start_posture()
    sim.set_q(q0)
    if settle_steps > 0:
        sim.step(settle_steps)
    cam = camera or StereoCamera(look_at(DEFAULT_CAMERA_EYE, DEFAULT_CAMERA_TARGET))
    return Scene(sim, body, table, spec, placement, cam)
