"""The fixed geometry of the default scene, shared by the controller, the simulation and the
experiments: the table, the camera, where objects may stand.

World frame = the robot URDF's ``world``: the floor under the arm's pedestal, z up, the table
towards +x. Lengths in metres. Objects (:mod:`gpis_grasp.objects`) stand upright on the table top;
a placement gives the object's centre in x, y and its yaw about z.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "DEFAULT_CAMERA_EYE",
    "DEFAULT_CAMERA_TARGET",
    "DEFAULT_PLACEMENT",
    "TABLE_SIZE",
    "TABLE_TOP_Z",
    "TABLE_CENTRE_XY",
    "Placement",
    "placement_grid",
]

#: Height of the table top above the floor (the arm's pedestal is 0.70 m tall, beside the table).
TABLE_TOP_Z = 0.70
#: Table top centre (x, y) and its size (x, y, thickness).
TABLE_CENTRE_XY = (0.70, 0.0)
TABLE_SIZE = (0.80, 1.20, 0.04)
#: The stereo camera of the default scene: in front of the table, looking at the placements.
DEFAULT_CAMERA_EYE = np.array([1.25, -0.45, 1.30])
DEFAULT_CAMERA_TARGET = np.array([0.50, 0.0, TABLE_TOP_Z + 0.05])


@dataclass(frozen=True)
class Placement:
    """Where an object stands: centre (x, y) on the table and yaw about z (radians)."""

    x: float
    y: float
    yaw: float = 0.0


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
