"""gpis-grasp: Gaussian-process implicit surfaces for shape estimation and grasping.

Dragiev, Toussaint, Gienger (ICRA 2011). The C++ core lives in ``gpis_grasp._core``; this package
re-exports it with a numpy-flavoured layer on top.
"""

from __future__ import annotations

import os as _os

# Developer builds (plain CMake, see CONTRIBUTING.md) put the extension outside the package folder.
_core_dir = _os.environ.get("GPIS_GRASP_CORE_DIR")
if _core_dir:
    __path__.append(_core_dir)  # noqa: F821 - the package's own __path__

from gpis_grasp._core import (  # noqa: E402
    ConstantPotential,
    Hyperparameters,
    Kernel,
    Matern52,
    Potential,
    SquaredExponential,
    ThinPlate,
    TranslatedPotential,
    recycled_memory_bytes,
    release_recycled_memory,
    winding_numbers,
)
from gpis_grasp.controller import ReachGraspController, rollout  # noqa: E402
from gpis_grasp.fit import fit_shape  # noqa: E402
from gpis_grasp.gpis import GPIS, sample_prior_shape  # noqa: E402
from gpis_grasp.levelset import evaluate_grid, grid_points, zero_level_set  # noqa: E402
from gpis_grasp.metrics import shape_similarity, volume_iou  # noqa: E402
from gpis_grasp.objects import OBJECTS, Ball, Box, Can, MeshObject, Placement  # noqa: E402
from gpis_grasp.robot import Robot, load_default_robot  # noqa: E402
from gpis_grasp.shapes import BoxPotential, CylinderPotential, SpherePotential  # noqa: E402
from gpis_grasp.sparse_gpis import SparseGPIS  # noqa: E402
from gpis_grasp.tiled_gpis import TiledGPIS  # noqa: E402

__all__ = [
    "GPIS",
    "OBJECTS",
    "Ball",
    "Box",
    "BoxPotential",
    "Can",
    "CylinderPotential",
    "MeshObject",
    "Placement",
    "ReachGraspController",
    "SparseGPIS",
    "TiledGPIS",
    "SpherePotential",
    "rollout",
    "ConstantPotential",
    "Hyperparameters",
    "Kernel",
    "Matern52",
    "Potential",
    "Robot",
    "SquaredExponential",
    "ThinPlate",
    "TranslatedPotential",
    "evaluate_grid",
    "fit_shape",
    "grid_points",
    "load_default_robot",
    "sample_prior_shape",
    "shape_similarity",
    "volume_iou",
    "recycled_memory_bytes",
    "release_recycled_memory",
    "winding_numbers",
    "zero_level_set",
]

__version__ = "0.1.0"
