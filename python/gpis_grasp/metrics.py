"""Shape metrics: the paper's similarity (section IV-A) and volume IoU, on a grid."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from gpis_grasp.levelset import grid_points, potential_values

__all__ = ["inside_masks", "shape_similarity", "volume_iou"]


def inside_masks(
    true: Any, estimate: Any, bounds: ArrayLike, resolution: int | ArrayLike
) -> tuple[np.ndarray, np.ndarray]:
    """Boolean masks f < 0 of the true and estimated shapes on the same grid."""
    _, pts = grid_points(bounds, resolution)
    return potential_values(true, pts) < 0.0, potential_values(estimate, pts) < 0.0


def shape_similarity(
    true: Any, estimate: Any, bounds: ArrayLike, resolution: int | ArrayLike = 64
) -> float:
    """(V(E and T) - V(E and not T)) / V(T), the paper's measure: 1 for a perfect estimate, lower
    for missed volume and for falsely estimated volume, negative when the false volume exceeds the
    shared. Raises ValueError when the true shape has no volume on the grid."""
    t, e = inside_masks(true, estimate, bounds, resolution)
    vt = np.count_nonzero(t)
    if vt == 0:
        raise ValueError("the true shape has no volume inside bounds at this resolution")
    return (np.count_nonzero(e & t) - np.count_nonzero(e & ~t)) / vt


def volume_iou(
    true: Any, estimate: Any, bounds: ArrayLike, resolution: int | ArrayLike = 64
) -> float:
    """V(E and T) / V(E or T); 1 when both are empty."""
    t, e = inside_masks(true, estimate, bounds, resolution)
    union = np.count_nonzero(t | e)
    return 1.0 if union == 0 else np.count_nonzero(t & e) / union
