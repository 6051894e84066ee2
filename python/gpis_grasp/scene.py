"""The default scene shared by the controller, the simulation and the experiments.

World frame = the robot URDF's ``world``: the floor under the arm's pedestal, z up, the table
towards +x. Lengths in metres, masses in kilograms. Objects stand upright on the table top; a
placement gives the object's centre in x, y and its yaw about z.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "DEFAULT_OBJECT",
    "DEFAULT_PLACEMENT",
    "OBJECTS",
    "TABLE_SIZE",
    "TABLE_TOP_Z",
    "TABLE_CENTRE_XY",
    "ObjectSpec",
    "Placement",
    "placement_grid",
]

#: Height of the table top above the floor (the arm's pedestal is 0.70 m tall, beside the table).
TABLE_TOP_Z = 0.70
#: Table top centre (x, y) and its size (x, y, thickness).
TABLE_CENTRE_XY = (0.70, 0.0)
TABLE_SIZE = (0.80, 1.20, 0.04)


@dataclass(frozen=True)
class ObjectSpec:
    """An object of the paper's section IV-B: kind 'ball' (dims = (radius,)), 'can'
    (dims = (radius, height)) or 'box' (dims = (size_x, size_y, size_z))."""

    kind: str
    dims: tuple[float, ...]
    mass: float
    friction: float = 0.8

    @property
    def height(self) -> float:
        """Extent along z when standing on the table."""
        if self.kind == "ball":
            return 2.0 * self.dims[0]
        if self.kind == "can":
            return self.dims[1]
        return self.dims[2]


#: The paper's three objects, sized for the Schunk hand (aperture about 0.2 m).
OBJECTS = {
    "ball": ObjectSpec("ball", (0.045,), 0.12),
    "can": ObjectSpec("can", (0.035, 0.12), 0.20),
    "box": ObjectSpec("box", (0.06, 0.06, 0.11), 0.15),
}
DEFAULT_OBJECT = "can"


@dataclass(frozen=True)
class Placement:
    """Where an object stands: centre (x, y) on the table and yaw about z (radians)."""

    x: float
    y: float
    yaw: float = 0.0

    def centre(self, spec: ObjectSpec) -> np.ndarray:
        """World position of the object's centre when standing on the table top."""
        return np.array([self.x, self.y, TABLE_TOP_Z + 0.5 * spec.height])


DEFAULT_PLACEMENT = Placement(0.50, 0.0, 0.0)


def placement_grid(
    nx: int = 3,
    ny: int = 3,
    x_range: tuple[float, float] = (0.42, 0.58),
    y_range: tuple[float, float] = (-0.12, 0.12),
    yaws: tuple[float, ...] = (0.0,),
) -> list[Placement]:
    """A grid of table placements within the arm's reach (nx * ny * len(yaws) of them)."""
    xs = np.linspace(*x_range, nx) if nx > 1 else [0.5 * sum(x_range)]
    ys = np.linspace(*y_range, ny) if ny > 1 else [0.5 * sum(y_range)]
    return [Placement(float(x), float(y), float(a)) for x in xs for y in ys for a in yaws]
