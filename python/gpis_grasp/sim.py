"""The simulated world in Python: scene builders, tactile state, and the three sensors as GPIS
observation sources.

``SimWorld`` wraps ``_core.World`` (Bullet, double precision; the robot is a btMultiBody built from
the project's URDF). Frames are the URDF's ``world`` (the floor under the pedestal, z up).

Sensors (each returns an :class:`Observation` with its own noise model):

- :class:`StereoCamera` - ray casts through a pixel grid from a camera pose; the depth noise of a
  small-baseline stereo rig grows with the square of the depth, sigma_z = z^2 sigma_d / (f b)
  (f focal length in pixels, b baseline, sigma_d disparity noise in pixels), the lateral noise
  linearly, z sigma_px / f; no normals (stereo matching gives none reliably).
- :class:`LaserScanner` - ray casts over an azimuth/elevation raster, 1 mm range noise.
- :func:`touch_observations` - the pads' contacts: the point on the object and the object's outward
  normal, with small noise.

Every random draw comes from a numpy Generator passed in; the physics itself has no randomness.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Union

import numpy as np

from gpis_grasp import _core
from gpis_grasp.robot import (
    FINGERTIP_PADS,
    PROXIMAL_PADS,
    default_urdf_path,
    load_tactile_pads,
)
from gpis_grasp.scene import (
    DEFAULT_OBJECT,
    DEFAULT_PLACEMENT,
    OBJECTS,
    TABLE_CENTRE_XY,
    TABLE_SIZE,
    TABLE_TOP_Z,
    ObjectSpec,
    Placement,
)

__all__ = [
    "PAD_ORDER",
    "LaserScanner",
    "MeshObject",
    "Observation",
    "Scene",
    "SimWorld",
    "StereoCamera",
    "TactileState",
    "build_scene",
    "look_at",
    "pose",
    "start_posture",
    "touch_observations",
    "true_potential",
]

#: Order of the pads in the world, in tactile states and in the controller's pressure vector.
PAD_ORDER: tuple[str, ...] = tuple(FINGERTIP_PADS) + tuple(PROXIMAL_PADS)


def pose(position: np.ndarray | tuple[float, float, float], yaw: float = 0.0) -> np.ndarray:
    """world_T_body (4, 4) at a position with a rotation about z by yaw (radians)."""
    T = np.eye(4)
    c, s = math.cos(yaw), math.sin(yaw)
    T[:2, :2] = [[c, -s], [s, c]]
    T[:3, 3] = np.asarray(position, dtype=float)
    return T


def look_at(
    eye: np.ndarray, target: np.ndarray, up: tuple[float, float, float] = (0.0, 0.0, 1.0)
) -> np.ndarray:
    """world_T_camera (4, 4), camera z along the view direction, x to the right, y down."""
    eye = np.asarray(eye, dtype=float)
    z = np.asarray(target, dtype=float) - eye
    if not np.linalg.norm(z) > 1e-12:
        raise ValueError(f"eye and target coincide (or hold NaN): {eye}, {target}")
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, dtype=float))
    if not np.linalg.norm(x) > 1e-9:
        raise ValueError(f"eye, target and up are collinear (or up holds NaN): up {up}")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, eye
    return T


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


@dataclass
class MeshObject:
    """An object given by a triangle mesh (OBJ/STL/PLY ... via trimesh), simulated as its convex
    hull, or as a compound of convex parts when ``parts`` (list of vertex arrays) is given."""

    name: str
    vertices: np.ndarray  #: (V, 3) in the object frame, centred at the centre of mass
    faces: np.ndarray  #: (F, 3)
    mass: float = 0.15
    friction: float = 0.8
    parts: list[np.ndarray] | None = None

    @classmethod
    def load(
        cls, path: str | Path, scale: float = 1.0, mass: float = 0.15, friction: float = 0.8
    ) -> MeshObject:
        """Loads a mesh file with trimesh, scales it and moves its centre of mass to the origin."""
        import trimesh

        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"mesh file not found: {path}")
        mesh = trimesh.load(str(path), force="mesh")
        return cls.from_trimesh(mesh, path.stem, scale, mass, friction)

    @classmethod
    def from_trimesh(
        cls, mesh: Any, name: str, scale: float = 1.0, mass: float = 0.15, friction: float = 0.8
    ) -> MeshObject:
        v = np.asarray(mesh.vertices, dtype=float) * scale
        centre = np.asarray(mesh.center_mass) * scale if mesh.is_watertight else v.mean(axis=0)
        return cls(name, v - centre, np.asarray(mesh.faces, dtype=np.int64), mass, friction)

    @property
    def height(self) -> float:
        return float(np.ptp(self.vertices[:, 2]))

    @property
    def bottom(self) -> float:
        """z of the lowest vertex in the object frame."""
        return float(self.vertices[:, 2].min())


ObjectLike = Union[str, ObjectSpec, MeshObject]


class SimWorld:
    """The Bullet world with the LWA3 + SDH, its six tactile pads (:data:`PAD_ORDER`) and bodies."""

    def __init__(
        self,
        urdf_path: str | Path | None = None,
        time_step: float = 1e-3,
        solver_iterations: int = 50,
        pads: bool = True,
        **options: float,
    ) -> None:
        path = Path(urdf_path) if urdf_path is not None else default_urdf_path()
        if not path.is_file():
            raise FileNotFoundError(f"URDF file not found: {path}")
        opts = _core.WorldOptions(
            time_step=time_step, solver_iterations=solver_iterations, **options
        )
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
        self.world.set_joint_positions(np.asarray(q, dtype=float))

    def set_targets(self, q: np.ndarray) -> None:
        self.world.set_joint_targets(np.asarray(q, dtype=float))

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
        """An object standing upright on the table top at the placement."""
        if isinstance(obj, str):
            if obj not in OBJECTS:
                raise ValueError(f"unknown object '{obj}', expected one of {sorted(OBJECTS)}")
            obj = OBJECTS[obj]
        if isinstance(obj, MeshObject):
            centre = np.array([placement.x, placement.y, TABLE_TOP_Z - obj.bottom])
            T = pose(centre, placement.yaw)
            if obj.parts:
                verts = np.concatenate(obj.parts)
                part = np.concatenate([np.full(len(p), i) for i, p in enumerate(obj.parts)])
                return int(
                    self.world.add_convex_compound(
                        np.ascontiguousarray(verts),
                        part.astype(np.int32),
                        T,
                        obj.mass,
                        obj.friction,
                    )
                )
            return int(
                self.world.add_convex_hull(
                    np.ascontiguousarray(obj.vertices), T, obj.mass, obj.friction
                )
            )
        T = pose(placement.centre(obj), placement.yaw)
        if obj.kind == "ball":
            body = int(self.world.add_sphere(obj.dims[0], T, obj.mass, obj.friction))
            # A little rolling resistance, as a real ball on a table cloth has.
            self.world.set_body_rolling_friction(body, 1e-3, 1e-3)
            return body
        if obj.kind == "can":
            return int(self.world.add_cylinder(obj.dims[0], obj.dims[1], T, obj.mass, obj.friction))
        if obj.kind == "box":
            return int(
                self.world.add_box(np.array(obj.dims, dtype=float), T, obj.mass, obj.friction)
            )
        raise ValueError(f"unknown object kind '{obj.kind}'")

    def body_pose(self, body: int) -> np.ndarray:
        return np.asarray(self.world.body_pose(int(body)))

    def ray_cast(self, origins: np.ndarray, ends: np.ndarray) -> dict[str, np.ndarray]:
        """Closest hits of N rays, batched in C++: hit, fraction, body, link (N,), world_p,
        world_n (N, 3)."""
        o = np.ascontiguousarray(np.broadcast_to(np.asarray(origins, dtype=float), np.shape(ends)))
        e = np.ascontiguousarray(np.asarray(ends, dtype=float))
        if e.ndim != 2 or e.shape[1] != 3:
            raise ValueError(f"ends has shape {e.shape}, expected (N, 3)")
        return {k: np.asarray(v) for k, v in self.world.ray_cast(o, e).items()}


def _texel_pitch(positions: np.ndarray) -> float:
    d = np.linalg.norm(positions[:, None, :] - positions[None, :, :], axis=-1)
    d[d == 0] = np.inf
    return float(np.median(d.min(axis=1)))


# ---- true shapes (signed distances, for metrics) ----
def true_potential(obj: ObjectLike, placement: Placement) -> Callable[[np.ndarray], np.ndarray]:
    """Exact signed distance (m; < 0 inside) of the object standing at the placement, as a
    callable points (N, 3) -> (N,) (for the shape metrics; convex hull for meshes)."""
    if isinstance(obj, str):
        obj = OBJECTS[obj]
    c, s = math.cos(placement.yaw), math.sin(placement.yaw)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    if isinstance(obj, MeshObject):
        from scipy.spatial import ConvexHull

        hull = ConvexHull(obj.vertices)
        eq = hull.equations  # n . x + d <= 0 inside
        centre = np.array([placement.x, placement.y, TABLE_TOP_Z - obj.bottom])

        def mesh_f(p: np.ndarray) -> np.ndarray:
            local = (np.asarray(p) - centre) @ R
            return (local @ eq[:, :3].T + eq[:, 3]).max(axis=1)

        return mesh_f
    centre = placement.centre(obj)

    def f(p: np.ndarray) -> np.ndarray:
        local = (np.asarray(p, dtype=float) - centre) @ R
        if obj.kind == "ball":
            return np.linalg.norm(local, axis=1) - obj.dims[0]
        if obj.kind == "can":
            half = np.array([obj.dims[0], obj.dims[1] / 2])
            q = np.stack([np.linalg.norm(local[:, :2], axis=1), np.abs(local[:, 2])], axis=1) - half
        else:
            q = np.abs(local) - 0.5 * np.asarray(obj.dims)
        outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
        return outside + np.minimum(q.max(axis=1), 0.0)

    return f


# ---- observations and sensors ----
@dataclass
class Observation:
    """GPIS observations from one sensor: surface points with their position covariance and,
    for touch, the surface normals."""

    sensor: str
    points: np.ndarray  #: (N, 3) world
    covariance: np.ndarray  #: (N, 3, 3) position covariance (m^2)
    normals: np.ndarray | None = None  #: (N, 3) unit outward normals, or None
    normal_variance: float = 0.0  #: per-axis variance of the normals
    body: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))  #: (N,) body ids

    def __len__(self) -> int:
        return len(self.points)

    def subset(self, index: np.ndarray) -> Observation:
        return Observation(
            self.sensor,
            self.points[index],
            self.covariance[index],
            None if self.normals is None else self.normals[index],
            self.normal_variance,
            self.body[index] if len(self.body) else self.body,
        )

    def thinned(self, n: int, rng: np.random.Generator) -> Observation:
        """At most n of the points, chosen uniformly without replacement (order kept)."""
        if len(self) <= n:
            return self
        return self.subset(np.sort(rng.choice(len(self), size=n, replace=False)))

    def add_to(self, gp: Any, value_noise: float = 1e-6) -> Any:
        """Conditions a GPIS on these observations: f = 0 at each point, position uncertainty as
        point_covariance, normals (if any) with this observation's normal variance."""
        if len(self) == 0:
            return gp
        return gp.add(
            self.points,
            normals=self.normals,
            value_noise=value_noise,
            gradient_noise=max(self.normal_variance, 1e-6),
            point_covariance=self.covariance,
        )


def _ray_frame_covariance(d: np.ndarray, along: np.ndarray, lateral: np.ndarray) -> np.ndarray:
    """(N, 3, 3) covariance with variance along[i] in direction d[i] and lateral[i] across it."""
    outer = d[:, :, None] * d[:, None, :]
    eye = np.eye(3)[None]
    return along[:, None, None] * outer + lateral[:, None, None] * (eye - outer)


@dataclass
class StereoCamera:
    """A small-baseline stereo camera (Bumblebee-like) simulated by ray casts through its pixels.

    world_T_camera: camera z along the optical axis. Depth noise sigma_z = z^2 sigma_d / (f b),
    lateral noise z sigma_px / f; the noisy point moves along its ray by the depth error.
    """

    world_T_camera: np.ndarray
    width: int = 160
    height: int = 120
    fov_deg: float = 40.0  #: horizontal field of view
    baseline: float = 0.12  #: m
    disparity_sigma: float = 0.2  #: px
    pixel_sigma: float = 0.3  #: px, lateral localisation
    max_range: float = 3.0

    @property
    def focal_px(self) -> float:
        return 0.5 * self.width / math.tan(math.radians(0.5 * self.fov_deg))

    def rays(self) -> tuple[np.ndarray, np.ndarray]:
        """Origin (3,) and unit ray directions (H * W, 3) in world (cached per camera setting)."""
        key = (self.width, self.height, self.fov_deg, self.world_T_camera.tobytes())
        cached = getattr(self, "_rays", None)
        if cached is None or cached[0] != key:
            cached = (key, self._compute_rays())
            self._rays = cached
        origin, d = cached[1]
        return origin.copy(), d

    def _compute_rays(self) -> tuple[np.ndarray, np.ndarray]:
        f = self.focal_px
        u = np.arange(self.width) + 0.5 - 0.5 * self.width
        v = np.arange(self.height) + 0.5 - 0.5 * self.height
        uu, vv = np.meshgrid(u, v)
        d_cam = np.stack([uu.ravel() / f, vv.ravel() / f, np.ones(uu.size)], axis=1)
        d_cam /= np.linalg.norm(d_cam, axis=1, keepdims=True)
        R = self.world_T_camera[:3, :3]
        d = d_cam @ R.T
        d.flags.writeable = False  # shared by every call
        return self.world_T_camera[:3, 3].copy(), d

    def pixels_near(self, centre: np.ndarray, radius: float) -> np.ndarray:
        """Indices of the pixels whose rays pass within radius of centre (3,) in front of the
        camera: the region of interest around an object (cheap re-perception)."""
        c = np.asarray(centre, dtype=float).reshape(3)
        if not np.all(np.isfinite(c)) or not (radius > 0):
            raise ValueError(f"centre must be finite and radius positive, got {c}, {radius}")
        origin, d = self.rays()
        v = c - origin
        along = d @ v
        miss = np.sum(v * v) - along**2
        return np.flatnonzero((along > 0) & (miss <= radius * radius))

    def depth_sigma(self, z: np.ndarray) -> np.ndarray:
        return z**2 * self.disparity_sigma / (self.focal_px * self.baseline)

    def observe(
        self,
        world: SimWorld,
        rng: np.random.Generator | None,
        body: int | None = None,
        max_points: int | None = None,
        pixels: np.ndarray | None = None,
        max_range: float | None = None,
    ) -> Observation:
        """Noisy surface points of what the camera sees (only of `body` when given: the
        segmentation of the paper's uniformly coloured objects), thinned to max_points; only
        through the given pixel indices (a region of interest, :meth:`pixels_near`) and up to
        max_range (m; default the camera's) when given."""
        origin, d = self.rays()
        reach = self.max_range if max_range is None else float(max_range)
        if not reach > 0:
            raise ValueError(f"max_range must be positive, got {max_range}")
        if pixels is not None:
            pixels = np.asarray(pixels, dtype=np.intp).ravel()
            if pixels.size and (pixels.min() < 0 or pixels.max() >= len(d)):
                raise ValueError(
                    f"pixels must be indices in [0, {len(d)}), got {pixels.min()}..{pixels.max()}"
                )
            d = d[pixels]
        hits = world.ray_cast(origin, origin + reach * d)
        keep = hits["hit"] > 0.5
        if body is not None:
            keep &= hits["body"] == body
        p, d, ids = hits["world_p"][keep], d[keep], hits["body"][keep]
        z = (p - origin) @ self.world_T_camera[:3, 2]
        sz = self.depth_sigma(z)
        sl = z * self.pixel_sigma / self.focal_px
        r = np.linalg.norm(p - origin, axis=1)
        along = sz * r / np.maximum(z, 1e-9)  # depth error along the optical axis -> along the ray
        obs = Observation("stereo", p, _ray_frame_covariance(d, along**2, sl**2), body=ids)
        if rng is not None:
            obs.points = _noisy(p, d, along, sl, rng)
        return obs if max_points is None or rng is None else obs.thinned(max_points, rng)


@dataclass
class LaserScanner:
    """A laser scanner: ray casts over an azimuth x elevation raster around its z axis (the
    scanner's forward direction), range noise sigma (about 1 mm)."""

    world_T_scanner: np.ndarray
    azimuth_deg: float = 30.0  #: full horizontal span
    elevation_deg: float = 20.0  #: full vertical span
    columns: int = 120
    rows: int = 80
    sigma: float = 1e-3  #: m, range noise
    max_range: float = 4.0

    def rays(self) -> tuple[np.ndarray, np.ndarray]:
        az = np.radians(np.linspace(-0.5, 0.5, self.columns) * self.azimuth_deg)
        el = np.radians(np.linspace(-0.5, 0.5, self.rows) * self.elevation_deg)
        A, E = np.meshgrid(az, el)
        d_s = np.stack(
            [
                np.sin(A.ravel()) * np.cos(E.ravel()),
                np.sin(E.ravel()),
                np.cos(A.ravel()) * np.cos(E.ravel()),
            ],
            axis=1,
        )
        return self.world_T_scanner[:3, 3].copy(), d_s @ self.world_T_scanner[:3, :3].T

    def observe(
        self,
        world: SimWorld,
        rng: np.random.Generator | None,
        body: int | None = None,
        max_points: int | None = None,
    ) -> Observation:
        origin, d = self.rays()
        hits = world.ray_cast(origin, origin + self.max_range * d)
        keep = hits["hit"] > 0.5
        if body is not None:
            keep &= hits["body"] == body
        p, d, ids = hits["world_p"][keep], d[keep], hits["body"][keep]
        n = len(p)
        along = np.full(n, self.sigma)
        lateral = np.full(n, 1e-5)  # the beam's direction is known far better than its range
        obs = Observation("laser", p, _ray_frame_covariance(d, along**2, lateral**2), body=ids)
        if rng is not None:
            obs.points = _noisy(p, d, along, lateral, rng)
        return obs if max_points is None or rng is None else obs.thinned(max_points, rng)


def _noisy(
    p: np.ndarray, d: np.ndarray, along: np.ndarray, lateral: np.ndarray, rng: np.random.Generator
) -> np.ndarray:
    """Points moved by N(0, along^2) along their ray d and N(0, lateral^2) across it."""
    n = len(p)
    e = rng.normal(size=(n, 3))
    e_along = (e * d).sum(axis=1, keepdims=True)
    return p + along[:, None] * e_along * d + lateral[:, None] * (e - e_along * d)


def touch_observations(
    state: TactileState,
    rng: np.random.Generator | None,
    body: int | None = None,
    sigma_point: float = 5e-4,
    sigma_normal: float = 0.05,
    min_force: float = 0.05,
) -> Observation:
    """Touches of the pads as surface observations with normals (the object's outward normal,
    i.e. the negative of the pad's normal at the contact, paper Fig. 3), with small noise."""
    keep = state.touch_forces >= min_force
    if body is not None:
        keep &= state.touch_bodies == body
    p = state.touch_points[keep]
    n = state.touch_normals[keep]
    cov = np.broadcast_to(np.eye(3) * sigma_point**2, (len(p), 3, 3)).copy()
    if rng is not None and len(p):
        p = p + rng.normal(scale=sigma_point, size=p.shape)
        n = n + rng.normal(scale=sigma_normal, size=n.shape)
        n /= np.linalg.norm(n, axis=1, keepdims=True)
    return Observation("touch", p, cov, n, sigma_normal**2, state.touch_bodies[keep])


# ---- scenes ----
#: Arm joints of the start posture: the home posture (robot.HOME_POSTURE) raised by 0.1 m (palm
#: centre about (0.40, 0, 0.98), approach axis 10 degrees from straight down), so the open
#: fingers (lowest at z ~ 0.90) clear the tallest object (0.82) wherever it stands.
START_ARM = {"arm_2": -0.2, "arm_4": -1.225, "arm_6": -1.55}


def start_posture(robot: Any = None) -> np.ndarray:
    """q0 (14,) of the grasp runs: the home posture with the arm raised (START_ARM)."""
    from gpis_grasp.robot import load_default_robot

    robot = robot or load_default_robot()
    q = robot.home_posture()
    for name, value in START_ARM.items():
        q[robot.joint_index(name)] = value
    return q


#: The stereo camera of the default scene: in front of the table, looking at the placements.
DEFAULT_CAMERA_EYE = np.array([1.25, -0.45, 1.30])
DEFAULT_CAMERA_TARGET = np.array([0.50, 0.0, TABLE_TOP_Z + 0.05])


@dataclass
class Scene:
    """A world with floor, table, one object and the robot at its start posture."""

    sim: SimWorld
    body: int  #: the object's body id
    table: int
    obj: ObjectSpec | MeshObject
    placement: Placement
    camera: StereoCamera

    @property
    def true_shape(self) -> Callable[[np.ndarray], np.ndarray]:
        return true_potential(self.obj, self.placement)

    def object_pose(self) -> np.ndarray:
        return self.sim.body_pose(self.body)

    def bounds(self, margin: float = 0.04) -> np.ndarray:
        """(2, 3) box around the object at its placement, for shape metrics."""
        if isinstance(self.obj, MeshObject):
            r = float(np.linalg.norm(self.obj.vertices[:, :2], axis=1).max())
            lo = np.array([self.placement.x - r, self.placement.y - r, TABLE_TOP_Z])
            hi = np.array(
                [self.placement.x + r, self.placement.y + r, TABLE_TOP_Z + self.obj.height]
            )
        else:
            c = self.placement.centre(self.obj)
            if self.obj.kind == "ball":
                half = np.full(3, self.obj.dims[0])
            elif self.obj.kind == "can":
                half = np.array([self.obj.dims[0], self.obj.dims[0], self.obj.dims[1] / 2])
            else:  # any yaw: the half diagonal in x and y
                r = 0.5 * float(np.hypot(self.obj.dims[0], self.obj.dims[1]))
                half = np.array([r, r, self.obj.dims[2] / 2])
            lo, hi = c - half, c + half
        return np.stack([lo - margin, hi + margin])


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
    if isinstance(obj, str) and obj not in OBJECTS:
        raise ValueError(f"unknown object '{obj}', expected one of {sorted(OBJECTS)}")
    spec = OBJECTS[obj] if isinstance(obj, str) else obj
    body = sim.add_object(spec, placement)
    if q0 is None:
        q0 = start_posture()
    sim.set_q(q0)
    if settle_steps > 0:
        sim.step(settle_steps)
    cam = camera or StereoCamera(look_at(DEFAULT_CAMERA_EYE, DEFAULT_CAMERA_TARGET))
    return Scene(sim, body, table, spec, placement, cam)
