"""The objects the robot grasps: the paper's ball, can and box, and objects given by a mesh.

Each object type owns what is known about its shape: its dimensions, its height and bounding box
when standing on the table, its exact signed distance (for the shape metrics), its analytic
potential (the paper's parametric ISP, section IV-B), uniform samples of its surface, its mesh
(for figures, the replay and export) and the Bullet body that simulates it. Lengths in metres,
masses in kilograms; an object's frame is its centre of mass, z up; a :class:`Placement` says
where on the table it stands.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Union

import numpy as np

from gpis_grasp import _core
from gpis_grasp._arrays import real_array
from gpis_grasp.scene import TABLE_TOP_Z, Placement

__all__ = [
    "DEFAULT_OBJECT",
    "OBJECTS",
    "PRIMITIVES",
    "Ball",
    "Box",
    "Can",
    "MeshObject",
    "ObjectLike",
    "Placement",
    "Primitive",
    "SceneObject",
    "resolve_object",
    "scaled",
    "convex_decomposition",
    "decomposition_key",
    "parts_cache_dir",
    "yaw_rotation",
]

#: Length (m) mapping distance to the analytic potential's profile: f = 0.82 at 0.1 m, 0.39 at
#: 0.03 m from the surface.
DEFAULT_SCALE = 0.1
#: Largest coordinate magnitude (m) a signed distance accepts: squared distances stay finite (the
#: GP's observations have the same bound).
MAX_COORDINATE = 1e150


def yaw_rotation(yaw: float) -> np.ndarray:
    """world_R_object (3, 3) for a rotation by yaw (rad) about world z."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _check_positive(owner: str, **values: float) -> None:
    for name, v in values.items():
        if isinstance(v, bool) or not isinstance(v, numbers.Real):
            raise ValueError(f"{owner}.{name} must be a number, got {v!r}")
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"{owner}.{name} must be positive and finite, got {v!r}")


class SceneObject:
    """What every object offers; the subclasses fill in the shape."""

    kind: ClassVar[str]
    #: The primitive the paper's robot mode fits to this object's stereo points.
    primitive: ClassVar[str]
    name: str  #: what figures, tables and summaries call it
    height: float  #: extent along z when standing on the table (m)
    mass: float
    friction: float

    @property
    def bottom(self) -> float:
        """z of the lowest point in the object frame."""
        return -(0.5 * self.height)

    def centre(self, placement: Placement) -> np.ndarray:
        """(3,) world position of the object frame when standing on the table at the placement."""
        return np.array([placement.x, placement.y, TABLE_TOP_Z - self.bottom])

    def world_pose(self, placement: Placement) -> np.ndarray:
        """world_T_object (4, 4) standing on the table at the placement."""
        T = np.eye(4)
        c, s = math.cos(placement.yaw), math.sin(placement.yaw)
        T[:2, :2] = [[c, -s], [s, c]]
        T[:3, 3] = self.centre(placement)
        return T

    def _local(self, points: np.ndarray, placement: Placement) -> np.ndarray:
        """World points (N, 3) in the object frame at the placement."""
        p = real_array("points", points)
        if p.ndim != 2 or p.shape[1] != 3:
            raise ValueError(f"points has shape {p.shape}, expected (N, 3)")
        if not np.isfinite(p).all():
            raise ValueError("points has non-finite entries")
        if p.size and np.abs(p).max() > MAX_COORDINATE:
            raise ValueError(
                f"points holds a coordinate of magnitude {np.abs(p).max():.3g}, above "
                f"{MAX_COORDINATE:g} m (distances would overflow)"
            )
        return (p - self.centre(placement)) @ yaw_rotation(placement.yaw)

    def signed_distance(self, points: np.ndarray, placement: Placement) -> np.ndarray:
        """Exact signed distance (N,) in m of world points (N, 3), < 0 inside."""
        raise NotImplementedError

    def bounds(self, placement: Placement, margin: float = 0.04) -> np.ndarray:
        """(2, 3) world box around the object at the placement, grown by margin."""
        raise NotImplementedError

    def potential(self, placement: Placement, scale: float = DEFAULT_SCALE) -> _core.Potential:
        """The analytic potential (0 on the surface, < 0 inside, towards 1 far away)."""
        raise ValueError(f"a {self.kind} object has no analytic potential")

    def sample_surface(
        self, placement: Placement, count: int, rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray]:
        """Points (count, 3) uniformly by area on the surface, and their outward normals."""
        raise NotImplementedError

    def mesh(self, segments: int = 24) -> tuple[np.ndarray, np.ndarray]:
        """Vertices (V, 3) in the object frame and triangles (F, 3)."""
        raise NotImplementedError

    def add_body(self, world: _core.World, world_T_object: np.ndarray) -> int:
        """Adds the object's Bullet body to a world; returns the body id."""
        raise NotImplementedError

    def describe(self) -> dict:
        """JSON-ready description (kind, dimensions, mass, friction)."""
        raise NotImplementedError


class Primitive(SceneObject):
    """A ball, an upright can or a box: the shapes the paper's robot mode fits."""

    @property
    def name(self) -> str:
        return self.kind

    @property
    def dims(self) -> tuple[float, ...]:
        raise NotImplementedError

    def describe(self) -> dict:
        return {"kind": self.kind, "dims": list(self.dims), "mass": self.mass}

    def _inside_box_distance(self, q: np.ndarray) -> np.ndarray:
        """Signed distance from per-axis excess q (N, k) over a box's half extents."""
        outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
        return outside + np.minimum(q.max(axis=1), 0.0)

    # Least-squares fit of the primitive to surface points (perception.fit_primitive): the
    # parameters are x, y of the placement, then the dimensions, then (box) the yaw.
    fit_dims: ClassVar[int]

    @classmethod
    def fit_start(cls, points: np.ndarray, centre: np.ndarray, height: float) -> list[float]:
        raise NotImplementedError

    @classmethod
    def from_fit(cls, x: np.ndarray) -> tuple[Primitive, Placement]:
        raise NotImplementedError


@dataclass(frozen=True)
class Ball(Primitive):
    """A ball of the given radius."""

    radius: float
    mass: float = 0.12
    friction: float = 0.8

    kind: ClassVar[str] = "ball"
    primitive: ClassVar[str] = "ball"
    fit_dims: ClassVar[int] = 1

    def __post_init__(self) -> None:
        _check_positive("Ball", radius=self.radius, mass=self.mass)

    @property
    def dims(self) -> tuple[float, ...]:
        return (self.radius,)

    @property
    def height(self) -> float:
        return 2.0 * self.radius

    def signed_distance(self, points: np.ndarray, placement: Placement) -> np.ndarray:
        return np.linalg.norm(self._local(points, placement), axis=1) - self.radius

    def bounds(self, placement: Placement, margin: float = 0.04) -> np.ndarray:
        c = self.centre(placement)
        half = np.full(3, self.radius)
        return np.stack([c - half - margin, c + half + margin])

    def potential(self, placement: Placement, scale: float = DEFAULT_SCALE) -> _core.Potential:
        return _core.SpherePotential(self.centre(placement), self.radius, scale)

    def sample_surface(
        self, placement: Placement, count: int, rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray]:
        _check_count(count)
        n = rng.normal(size=(count, 3))
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        return self.centre(placement) + self.radius * n, n

    def mesh(self, segments: int = 24) -> tuple[np.ndarray, np.ndarray]:
        """A UV sphere."""
        r = self.radius
        th = np.linspace(0, np.pi, segments // 2 + 1)
        ph = np.linspace(0, 2 * np.pi, segments, endpoint=False)
        v = np.array(
            [
                [r * np.sin(t) * np.cos(p), r * np.sin(t) * np.sin(p), r * np.cos(t)]
                for t in th
                for p in ph
            ]
        )
        f = []
        for i in range(len(th) - 1):
            for j in range(segments):
                a0, a1 = i * segments + j, i * segments + (j + 1) % segments
                b0, b1 = a0 + segments, a1 + segments
                f += [[a0, b0, b1], [a0, b1, a1]]
        return v, np.array(f)

    def add_body(self, world: _core.World, world_T_object: np.ndarray) -> int:
        body = int(world.add_sphere(self.radius, world_T_object, self.mass, self.friction))
        # A little rolling resistance, as a real ball on a table cloth has.
        world.set_body_rolling_friction(body, 1e-3, 1e-3)
        return body

    @classmethod
    def fit_start(cls, points: np.ndarray, centre: np.ndarray, height: float) -> list[float]:
        return [centre[0], centre[1], 0.5 * height]

    @classmethod
    def from_fit(cls, x: np.ndarray) -> tuple[Primitive, Placement]:
        return cls(abs(x[2]), 0.1), Placement(x[0], x[1])


@dataclass(frozen=True)
class Can(Primitive):
    """An upright cylinder (a can) of the given radius and height."""

    radius: float
    height: float
    mass: float = 0.2
    friction: float = 0.8

    kind: ClassVar[str] = "can"
    primitive: ClassVar[str] = "can"
    fit_dims: ClassVar[int] = 2

    def __post_init__(self) -> None:
        _check_positive("Can", radius=self.radius, height=self.height, mass=self.mass)

    @property
    def dims(self) -> tuple[float, ...]:
        return (self.radius, self.height)

    def signed_distance(self, points: np.ndarray, placement: Placement) -> np.ndarray:
        local = self._local(points, placement)
        half = np.array([self.radius, self.height / 2])
        q = np.stack([np.linalg.norm(local[:, :2], axis=1), np.abs(local[:, 2])], axis=1) - half
        return self._inside_box_distance(q)

    def bounds(self, placement: Placement, margin: float = 0.04) -> np.ndarray:
        c = self.centre(placement)
        half = np.array([self.radius, self.radius, self.height / 2])
        return np.stack([c - half - margin, c + half + margin])

    def potential(self, placement: Placement, scale: float = DEFAULT_SCALE) -> _core.Potential:
        return _core.CylinderPotential(self.centre(placement), self.radius, self.height, scale)

    def sample_surface(
        self, placement: Placement, count: int, rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray]:
        _check_count(count)
        r, h = self.radius, self.height
        side, cap = 2 * math.pi * r * h, math.pi * r * r
        part = rng.choice(3, size=count, p=np.array([side, cap, cap]) / (side + 2 * cap))
        phi = rng.uniform(0, 2 * math.pi, count)
        rad = r * np.sqrt(rng.uniform(0, 1, count))
        pts = np.empty((count, 3))
        nrm = np.zeros((count, 3))
        s = part == 0
        pts[s] = np.c_[r * np.cos(phi[s]), r * np.sin(phi[s]), rng.uniform(-h / 2, h / 2, s.sum())]
        nrm[s] = np.c_[np.cos(phi[s]), np.sin(phi[s]), np.zeros(s.sum())]
        for k, sign in ((1, 1.0), (2, -1.0)):
            s = part == k
            pts[s] = np.c_[
                rad[s] * np.cos(phi[s]), rad[s] * np.sin(phi[s]), np.full(s.sum(), sign * h / 2)
            ]
            nrm[s, 2] = sign
        return self.centre(placement) + pts, nrm

    def mesh(self, segments: int = 24) -> tuple[np.ndarray, np.ndarray]:
        r, h = self.radius, self.height
        a = np.linspace(0, 2 * np.pi, segments, endpoint=False)
        ring = np.c_[r * np.cos(a), r * np.sin(a)]
        v = np.vstack(
            [
                np.c_[ring, np.full(segments, -h / 2)],
                np.c_[ring, np.full(segments, h / 2)],
                [[0, 0, -h / 2], [0, 0, h / 2]],
            ]
        )
        f = []
        for i in range(segments):
            j = (i + 1) % segments
            f += [
                [i, j, segments + j],
                [i, segments + j, segments + i],
                [2 * segments, j, i],
                [2 * segments + 1, segments + i, segments + j],
            ]
        return v, np.array(f)

    def add_body(self, world: _core.World, world_T_object: np.ndarray) -> int:
        return int(
            world.add_cylinder(self.radius, self.height, world_T_object, self.mass, self.friction)
        )

    @classmethod
    def fit_start(cls, points: np.ndarray, centre: np.ndarray, height: float) -> list[float]:
        return [centre[0], centre[1], 0.03, height]

    @classmethod
    def from_fit(cls, x: np.ndarray) -> tuple[Primitive, Placement]:
        return cls(abs(x[2]), abs(x[3]), 0.1), Placement(x[0], x[1])


@dataclass(frozen=True)
class Box(Primitive):
    """A box of the given size (x, y, z) in its own frame."""

    size: tuple[float, float, float]
    mass: float = 0.15
    friction: float = 0.8

    kind: ClassVar[str] = "box"
    primitive: ClassVar[str] = "box"
    fit_dims: ClassVar[int] = 3

    def __post_init__(self) -> None:
        if len(self.size) != 3:
            raise ValueError(f"Box.size must have 3 entries (x, y, z), got {self.size!r}")
        object.__setattr__(self, "size", tuple(float(v) for v in self.size))
        sx, sy, sz = self.size
        _check_positive("Box", size_x=sx, size_y=sy, size_z=sz, mass=self.mass)

    @property
    def dims(self) -> tuple[float, ...]:
        return self.size

    @property
    def height(self) -> float:
        return self.size[2]

    def signed_distance(self, points: np.ndarray, placement: Placement) -> np.ndarray:
        q = np.abs(self._local(points, placement)) - 0.5 * np.asarray(self.size)
        return self._inside_box_distance(q)

    def bounds(self, placement: Placement, margin: float = 0.04) -> np.ndarray:
        c = self.centre(placement)
        r = 0.5 * float(np.hypot(self.size[0], self.size[1]))  # any yaw: the half diagonal
        half = np.array([r, r, self.size[2] / 2])
        return np.stack([c - half - margin, c + half + margin])

    def potential(self, placement: Placement, scale: float = DEFAULT_SCALE) -> _core.Potential:
        return _core.BoxPotential(
            self.centre(placement),
            np.array(self.size, dtype=float),
            yaw_rotation(placement.yaw),
            scale,
        )

    def sample_surface(
        self, placement: Placement, count: int, rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray]:
        _check_count(count)
        size = np.array(self.size, dtype=float)
        areas = np.array([size[1] * size[2], size[0] * size[2], size[0] * size[1]])
        axis = rng.choice(3, size=count, p=areas / areas.sum())
        sign = rng.choice([-1.0, 1.0], size=count)
        local = rng.uniform(-0.5, 0.5, (count, 3)) * size
        local[np.arange(count), axis] = 0.5 * sign * size[axis]
        nrm = np.zeros((count, 3))
        nrm[np.arange(count), axis] = sign
        R = yaw_rotation(placement.yaw)
        return self.centre(placement) + local @ R.T, nrm @ R.T

    def mesh(self, segments: int = 24) -> tuple[np.ndarray, np.ndarray]:
        h = 0.5 * np.asarray(self.size)
        v = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * h
        f = np.array(
            [
                [0, 1, 3],
                [0, 3, 2],
                [4, 6, 7],
                [4, 7, 5],
                [0, 4, 5],
                [0, 5, 1],
                [2, 3, 7],
                [2, 7, 6],
                [0, 2, 6],
                [0, 6, 4],
                [1, 5, 7],
                [1, 7, 3],
            ]
        )
        return v, f

    def add_body(self, world: _core.World, world_T_object: np.ndarray) -> int:
        size = np.array(self.size, dtype=float)
        return int(world.add_box(size, world_T_object, self.mass, self.friction))

    @classmethod
    def fit_start(cls, points: np.ndarray, centre: np.ndarray, height: float) -> list[float]:
        xy = points[:, :2] - centre[:2]
        _, v = np.linalg.eigh(xy.T @ xy)
        yaw0 = math.atan2(v[1, -1], v[0, -1])
        return [centre[0], centre[1], 0.05, 0.05, height, yaw0]

    @classmethod
    def from_fit(cls, x: np.ndarray) -> tuple[Primitive, Placement]:
        return cls((abs(x[2]), abs(x[3]), abs(x[4])), 0.1), Placement(x[0], x[1], x[5])


@dataclass
class MeshObject(SceneObject):
    """An object given by a closed triangle mesh (OBJ/STL/PLY ... via trimesh), simulated as its
    convex hull, or as a compound of convex parts when ``parts`` (a list of vertex arrays, e.g.
    from :func:`convex_decomposition`) is given: a concave object (a cup's hollow, a bracket's
    inner corner) needs the parts, its hull would fill them."""

    name: str
    vertices: np.ndarray  #: (V, 3) in the object frame, centred at the centre of mass
    faces: np.ndarray  #: (F, 3)
    mass: float = 0.15
    friction: float = 0.8
    parts: list[np.ndarray] | None = None
    _distance: _MeshDistance | None = field(default=None, init=False, repr=False, compare=False)

    kind: ClassVar[str] = "mesh"
    #: A mesh is approximated by the closest primitive the paper had: the upright cylinder.
    primitive: ClassVar[str] = "can"

    def __post_init__(self) -> None:
        self.vertices = np.asarray(self.vertices, dtype=float)
        if self.vertices.ndim != 2 or self.vertices.shape[1] != 3 or len(self.vertices) < 4:
            raise ValueError(
                f"MeshObject.vertices must be (V, 3) with V >= 4, got {self.vertices.shape}"
            )
        if not np.isfinite(self.vertices).all():
            raise ValueError("MeshObject.vertices has non-finite entries")
        self.faces = np.asarray(self.faces, dtype=np.int64)
        if self.faces.ndim != 2 or self.faces.shape[1] != 3 or not len(self.faces):
            raise ValueError(f"MeshObject.faces must be (F, 3) with F >= 1, got {self.faces.shape}")
        if self.faces.min() < 0 or self.faces.max() >= len(self.vertices):
            raise ValueError(
                f"MeshObject.faces index vertices outside [0, {len(self.vertices)}): "
                f"{self.faces.min()}..{self.faces.max()}"
            )
        _check_positive("MeshObject", mass=self.mass)
        if self.parts is not None:
            self.parts = _checked_parts(self.parts)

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
    def height(self) -> float:  # type: ignore[override]
        return float(np.ptp(self.vertices[:, 2]))

    @property
    def bottom(self) -> float:
        return float(self.vertices[:, 2].min())

    def signed_distance(self, points: np.ndarray, placement: Placement) -> np.ndarray:
        """Exact signed distance to the mesh, concave or not; raises ValueError unless the mesh
        is watertight with outward, consistently oriented triangles."""
        local = self._local(points, placement)
        if self._distance is None:
            self._distance = _MeshDistance(self.vertices, self.faces, self.name)
        return self._distance(local)

    def bounds(self, placement: Placement, margin: float = 0.04) -> np.ndarray:
        r = float(np.linalg.norm(self.vertices[:, :2], axis=1).max())
        lo = np.array([placement.x - r, placement.y - r, TABLE_TOP_Z])
        hi = np.array([placement.x + r, placement.y + r, TABLE_TOP_Z + self.height])
        return np.stack([lo - margin, hi + margin])

    def sample_surface(
        self, placement: Placement, count: int, rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray]:
        """Points uniformly by area on the mesh's triangles, with the triangles' normals."""
        _check_count(count)
        v, f = self.vertices, np.asarray(self.faces)
        a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
        cross = np.cross(b - a, c - a)
        area = 0.5 * np.linalg.norm(cross, axis=1)
        tri = rng.choice(len(f), size=count, p=area / area.sum())
        u, w = rng.uniform(size=(2, count))
        flip = u + w > 1
        u[flip], w[flip] = 1 - u[flip], 1 - w[flip]
        local = a[tri] + u[:, None] * (b - a)[tri] + w[:, None] * (c - a)[tri]
        nrm = cross[tri] / np.linalg.norm(cross[tri], axis=1, keepdims=True)
        R = yaw_rotation(placement.yaw)
        return self.centre(placement) + local @ R.T, nrm @ R.T

    def mesh(self, segments: int = 24) -> tuple[np.ndarray, np.ndarray]:
        return self.vertices, self.faces

    def add_body(self, world: _core.World, world_T_object: np.ndarray) -> int:
        if self.parts is not None:
            verts = np.concatenate(self.parts)
            part = np.concatenate([np.full(len(p), i) for i, p in enumerate(self.parts)])
            return int(
                world.add_convex_compound(
                    np.ascontiguousarray(verts),
                    part.astype(np.int32),
                    world_T_object,
                    self.mass,
                    self.friction,
                )
            )
        return int(
            world.add_convex_hull(
                np.ascontiguousarray(self.vertices), world_T_object, self.mass, self.friction
            )
        )

    def describe(self) -> dict:
        out = {"kind": "mesh", "name": self.name, "vertices": len(self.vertices)}
        if self.parts is not None:
            out["parts"] = len(self.parts)
        return out


class _MeshDistance:
    """Exact signed distance to a closed, consistently oriented triangle mesh: the distance to the
    nearest triangle (Ericson's closest point on a triangle), signed by the angle-weighted
    pseudo-normal of the nearest feature (face, edge or vertex; Baerentzen and Aanaes 2005), which
    is exact for a watertight mesh. Triangles are pruned by bounding spheres against an upper
    bound from the nearest of dense surface samples, so each point meets only nearby triangles."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, name: str) -> None:
        from scipy.spatial import cKDTree

        v, f = vertices, faces
        a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
        cross = np.cross(b - a, c - a)
        double_area = np.linalg.norm(cross, axis=1)
        if not (double_area > 0).all():
            raise ValueError(
                f"MeshObject {name!r} has {int(np.sum(double_area <= 0))} triangles of zero area: "
                "its signed distance needs a closed mesh of real triangles"
            )
        _check_closed(f, name)
        # Outward orientation: the divergence theorem gives a positive volume.
        volume = float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)
        if volume <= 0:
            raise ValueError(
                f"MeshObject {name!r} has inward-facing triangles (volume {volume:.3g} m^3): its "
                "signed distance needs outward faces"
            )
        self.a, self.ab, self.ac = a, b - a, c - a
        self.face_normal = cross / double_area[:, None]
        # Pseudo-normals of the three edges (ab, ac, bc) of each face: the sum of the normals of
        # the two faces that share the edge.
        edges = np.concatenate([f[:, [0, 1]], f[:, [0, 2]], f[:, [1, 2]]])
        _, inverse = np.unique(np.sort(edges, axis=1), axis=0, return_inverse=True)
        inverse = inverse.ravel()
        edge_sum = np.zeros((int(inverse.max()) + 1, 3))
        np.add.at(edge_sum, inverse, np.tile(self.face_normal, (3, 1)))
        self.edge_normal = edge_sum[inverse].reshape(3, len(f), 3).transpose(1, 0, 2)
        # Angle-weighted vertex pseudo-normals.
        vertex_sum = np.zeros((len(v), 3))
        corners = ((a, b, c), (b, c, a), (c, a, b))
        for k, (p, q, r) in enumerate(corners):
            e1, e2 = q - p, r - p
            cos = np.einsum("ij,ij->i", e1, e2) / (
                np.linalg.norm(e1, axis=1) * np.linalg.norm(e2, axis=1)
            )
            angle = np.arccos(np.clip(cos, -1.0, 1.0))
            np.add.at(vertex_sum, f[:, k], angle[:, None] * self.face_normal)
        self.vertex_normal = vertex_sum[f]  # (F, 3 corners, 3)
        centroid = (a + b + c) / 3.0
        self.centroid = centroid
        self.radius = np.sqrt(
            np.max([np.sum((x - centroid) ** 2, axis=1) for x in (a, b, c)], axis=0)
        )
        # Dense surface samples (vertices, centroids, uniform by area): the nearest one bounds the
        # distance to the surface from above.
        rng = np.random.default_rng(0)
        n = 20000
        tri = rng.choice(len(f), size=n, p=double_area / double_area.sum())
        u, w = rng.uniform(size=(2, n))
        flip = u + w > 1
        u[flip], w[flip] = 1 - u[flip], 1 - w[flip]
        samples = a[tri] + u[:, None] * self.ab[tri] + w[:, None] * self.ac[tri]
        self.tree = cKDTree(np.concatenate([v, centroid, samples]))

    def __call__(self, points: np.ndarray, chunk: int = 512) -> np.ndarray:
        from scipy.spatial.distance import cdist

        upper, _ = self.tree.query(points)
        out = np.empty(len(points))
        for s in range(0, len(points), chunk):
            p = points[s : s + chunk]
            bound = upper[s : s + chunk, None] * (1 + 1e-9) + 1e-12
            i, j = np.nonzero(cdist(p, self.centroid) - self.radius <= bound)
            q, feature = _closest_on_triangles(p[i], self.a[j], self.ab[j], self.ac[j])
            d2 = np.sum((p[i] - q) ** 2, axis=1)
            # the nearest triangle of each point (every point has one within its bound)
            order = np.lexsort((d2, i))
            first = order[np.searchsorted(i[order], np.arange(len(p)))]
            k, fj = feature[first], j[first]
            normal = np.where(
                (k == 0)[:, None],
                self.face_normal[fj],
                np.where(
                    (k <= 3)[:, None],
                    self.vertex_normal[fj, np.clip(k - 1, 0, 2)],
                    self.edge_normal[fj, np.clip(k - 4, 0, 2)],
                ),
            )
            sign = np.where(np.einsum("ij,ij->i", p - q[first], normal) < 0, -1.0, 1.0)
            out[s : s + chunk] = sign * np.sqrt(d2[first])
        return out


def _check_closed(faces: np.ndarray, name: str) -> None:
    """Raises ValueError unless every edge is shared by exactly two faces, in opposite
    directions (a watertight, consistently oriented mesh)."""
    directed = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    undirected, count = np.unique(np.sort(directed, axis=1), axis=0, return_counts=True)
    if (count != 2).any():
        raise ValueError(
            f"MeshObject {name!r} is not watertight: {int(np.sum(count != 2))} of its "
            f"{len(undirected)} edges are not shared by exactly two triangles (its signed "
            "distance needs a closed mesh)"
        )
    if len(np.unique(directed, axis=0)) != len(directed):
        raise ValueError(
            f"MeshObject {name!r} has inconsistently oriented triangles: its signed distance "
            "needs every edge traversed once in each direction"
        )


def _closest_on_triangles(
    p: np.ndarray, a: np.ndarray, ab: np.ndarray, ac: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Closest points (N, 3) on triangles (a, a + ab, a + ac) to points p (N, 3), row by row,
    and the feature they lie on: 0 the face, 1-3 the vertices a, b, c, 4-6 the edges ab, ac, bc
    (Ericson, Real-Time Collision Detection, 5.1.5)."""

    def dot(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return np.einsum("ij,ij->i", x, y)

    ap = p - a
    d1, d2 = dot(ab, ap), dot(ac, ap)
    bp = ap - ab
    d3, d4 = dot(ab, bp), dot(ac, bp)
    cp = ap - ac
    d5, d6 = dot(ab, cp), dot(ac, cp)
    vc = d1 * d4 - d3 * d2
    vb = d5 * d2 - d1 * d6
    va = d3 * d6 - d5 * d4
    with np.errstate(divide="ignore", invalid="ignore"):
        t_ab = d1 / (d1 - d3)
        t_ac = d2 / (d2 - d6)
        t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        denom = va + vb + vc
        v_in, w_in = vb / denom, vc / denom
    conditions = [
        (d1 <= 0) & (d2 <= 0),
        (d3 >= 0) & (d4 <= d3),
        (d6 >= 0) & (d5 <= d6),
        (vc <= 0) & (d1 >= 0) & (d3 <= 0),
        (vb <= 0) & (d2 >= 0) & (d6 <= 0),
        (va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0),
    ]
    feature = np.select(conditions, [1, 2, 3, 4, 5, 6], default=0)
    # barycentric weights of b and c per feature
    v = np.select(conditions[:5], [0.0, 1.0, 0.0, t_ab, 0.0], default=0.0)
    w = np.select(conditions[:5], [0.0, 0.0, 1.0, 0.0, t_ac], default=0.0)
    bc = feature == 6
    v[bc], w[bc] = 1.0 - t_bc[bc], t_bc[bc]
    face = feature == 0
    v[face], w[face] = v_in[face], w_in[face]
    return a + v[:, None] * ab + w[:, None] * ac, feature


def _checked_parts(parts: Any) -> list[np.ndarray]:
    """The convex parts as float arrays (k, 3), k >= 4, each spanning a volume."""
    if isinstance(parts, np.ndarray) or not isinstance(parts, (list, tuple)):
        raise ValueError(f"MeshObject.parts must be a list of (k, 3) arrays, got {type(parts)}")
    if not parts:
        raise ValueError("MeshObject.parts is empty: give at least one convex part, or None")
    out = []
    for k, part in enumerate(parts):
        a = np.asarray(part, dtype=float)
        if a.ndim != 2 or a.shape[1] != 3 or len(a) < 4:
            raise ValueError(f"MeshObject.parts[{k}] must be (k, 3) with k >= 4, got {a.shape}")
        if not np.isfinite(a).all():
            raise ValueError(f"MeshObject.parts[{k}] has non-finite entries")
        if np.linalg.matrix_rank(a[1:] - a[0], tol=1e-9) < 3:
            raise ValueError(f"MeshObject.parts[{k}] is flat: its vertices span no volume")
        out.append(a)
    return out


#: Parts computed for the project's own objects, shipped with the package.
PACKAGED_PARTS = Path(__file__).parent / "data" / "parts"
#: coacd's concavity threshold (its own default): parts deviate from the mesh by at most about
#: this share of the mesh's size.
DECOMPOSITION_THRESHOLD = 0.05
#: Vertices of a part at most (coacd decimates larger hulls): Bullet's convex-hull collision
#: cost grows with them.
PART_VERTICES = 64


def parts_cache_dir() -> Path:
    """Where computed convex parts are kept: $GPIS_GRASP_CACHE/parts, else
    ~/.cache/gpis_grasp/parts."""
    import os

    root = os.environ.get("GPIS_GRASP_CACHE")
    return (Path(root) if root else Path.home() / ".cache" / "gpis_grasp") / "parts"


def decomposition_key(
    vertices: np.ndarray, faces: np.ndarray, threshold: float = DECOMPOSITION_THRESHOLD
) -> str:
    """The cache key of a mesh's convex decomposition: a hash of its vertices (to 0.1 um, so
    that rounding in how the mesh was built does not matter), faces and the threshold."""
    import hashlib

    h = hashlib.sha256()
    h.update(np.round(np.asarray(vertices, dtype=float), 7).astype("<f8").tobytes())
    h.update(np.asarray(faces, dtype="<i8").tobytes())
    h.update(f"coacd threshold {threshold:.6g} vertices {PART_VERTICES}".encode())
    return h.hexdigest()[:20]


def convex_decomposition(
    vertices: np.ndarray,
    faces: np.ndarray,
    threshold: float = DECOMPOSITION_THRESHOLD,
    cache_dir: str | Path | None = None,
) -> list[np.ndarray]:
    """Convex parts (a list of vertex arrays (k, 3)) of a closed mesh, by coacd (approximate
    convex decomposition; the ``meshes`` extra). Computed once per mesh: looked up by
    :func:`decomposition_key` in the parts shipped with the package, then in cache_dir (default
    :func:`parts_cache_dir`), where a computed decomposition is stored."""
    v = np.asarray(vertices, dtype=float)
    f = np.asarray(faces, dtype=np.int64)
    if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3 or not len(f):
        raise ValueError(f"vertices (V, 3) and faces (F, 3) expected, got {v.shape}, {f.shape}")
    _check_positive("convex_decomposition", threshold=threshold)
    key = decomposition_key(v, f, threshold)
    cache = Path(cache_dir) if cache_dir is not None else parts_cache_dir()
    for directory in (PACKAGED_PARTS, cache):
        path = directory / f"{key}.npz"
        if path.is_file():
            with np.load(path) as data:
                points, index = data["vertices"], data["part"]
            return [points[index == k] for k in range(int(index.max()) + 1)]
    try:
        import coacd
    except ImportError:
        raise ImportError(
            "convex_decomposition needs coacd for a mesh without stored parts "
            f"(key {key}): pip install 'gpis-grasp[meshes]'"
        ) from None
    coacd.set_log_level("error")
    from scipy.spatial import ConvexHull

    result = coacd.run_coacd(
        coacd.Mesh(v, f),
        threshold=threshold,
        decimate=True,
        max_ch_vertex=PART_VERTICES,
        seed=0,
    )
    # each part as the vertices of its hull: all that the simulator's hull needs
    parts = [np.asarray(p, dtype=float) for p, _ in result]
    parts = [p[ConvexHull(p).vertices] for p in parts]
    cache.mkdir(parents=True, exist_ok=True)
    tmp = cache / f"{key}.tmp.npz"
    np.savez_compressed(
        tmp,
        vertices=np.concatenate(parts),
        part=np.concatenate([np.full(len(p), k) for k, p in enumerate(parts)]).astype(np.int32),
    )
    tmp.replace(cache / f"{key}.npz")
    return parts


def _check_count(count: int) -> None:
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)):
        raise ValueError(f"count must be an integer, got {count!r}")
    if count < 1:
        raise ValueError(f"count must be >= 1, got {count}")


#: The paper's three objects, sized for the Schunk hand (aperture about 0.2 m).
OBJECTS: dict[str, Primitive] = {
    "ball": Ball(0.045, 0.12),
    "can": Can(0.035, 0.12, 0.20),
    "box": Box((0.06, 0.06, 0.11), 0.15),
}
DEFAULT_OBJECT = "can"
#: The primitive types by kind (perception.fit_primitive).
PRIMITIVES: dict[str, type[Primitive]] = {"ball": Ball, "can": Can, "box": Box}

ObjectLike = Union[str, SceneObject]


def resolve_object(obj: ObjectLike) -> SceneObject:
    """An object by name (a key of :data:`OBJECTS`) or the object itself."""
    if isinstance(obj, SceneObject):
        return obj
    if isinstance(obj, str) and obj in OBJECTS:
        return OBJECTS[obj]
    raise ValueError(f"unknown object {obj!r}, expected one of {sorted(OBJECTS)} or a SceneObject")


def scaled(obj: ObjectLike, factor: float) -> SceneObject:
    """The object made `factor` times as large in every direction, its mass by factor^3 (the same
    density); its friction stays."""
    import dataclasses

    factor = float(factor)
    if not (math.isfinite(factor) and factor > 0):
        raise ValueError(f"factor must be positive and finite, got {factor!r}")
    spec = resolve_object(obj)
    mass = spec.mass * factor**3
    if isinstance(spec, Ball):
        return dataclasses.replace(spec, radius=spec.radius * factor, mass=mass)
    if isinstance(spec, Can):
        return dataclasses.replace(
            spec, radius=spec.radius * factor, height=spec.height * factor, mass=mass
        )
    if isinstance(spec, Box):
        return dataclasses.replace(spec, size=tuple(v * factor for v in spec.size), mass=mass)
    if isinstance(spec, MeshObject):
        parts = None if spec.parts is None else [p * factor for p in spec.parts]
        return dataclasses.replace(spec, vertices=spec.vertices * factor, mass=mass, parts=parts)
    raise ValueError(f"cannot scale a {type(spec).__name__}")
