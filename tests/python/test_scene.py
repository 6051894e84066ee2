"""The scene's placements: the grid the experiments stand objects on."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from gpis_grasp.scene import (
    DEFAULT_PLACEMENT,
    TABLE_CENTRE_XY,
    TABLE_SIZE,
    Placement,
    placement_grid,
)


def test_placement_grid_spans_its_ranges_in_order() -> None:
    grid = placement_grid(3, 2, (0.4, 0.6), (-0.1, 0.1), yaws=(0.0, 1.0))
    assert len(grid) == 3 * 2 * 2
    assert len(set(grid)) == len(grid)  # no placement twice
    # x slowest, then y, then the yaw
    assert grid[:4] == [
        Placement(0.4, -0.1, 0.0),
        Placement(0.4, -0.1, 1.0),
        Placement(0.4, 0.1, 0.0),
        Placement(0.4, 0.1, 1.0),
    ]
    assert grid[-1] == Placement(0.6, 0.1, 1.0)
    np.testing.assert_allclose(sorted({p.x for p in grid}), [0.4, 0.5, 0.6], atol=1e-15)
    assert all(isinstance(v, float) for p in grid for v in (p.x, p.y, p.yaw))


def test_a_single_row_or_column_stands_in_the_middle_of_its_range() -> None:
    assert placement_grid(1, 1, (0.4, 0.6), (-0.2, 0.0)) == [Placement(0.5, -0.1, 0.0)]
    assert [p.y for p in placement_grid(1, 3, (0.4, 0.6), (-0.2, 0.2))] == pytest.approx(
        [-0.2, 0.0, 0.2]
    )


def test_the_default_grid_and_placement_are_on_the_table() -> None:
    grid = placement_grid()
    assert len(grid) == 9 and DEFAULT_PLACEMENT in grid
    (cx, cy), (sx, sy, _) = TABLE_CENTRE_XY, TABLE_SIZE
    for p in grid:
        assert abs(p.x - cx) < 0.5 * sx - 0.1 and abs(p.y - cy) < 0.5 * sy - 0.1


def test_a_placement_is_immutable() -> None:
    with pytest.raises(dataclasses.FrozenInstanceError):
        DEFAULT_PLACEMENT.x = 0.0  # type: ignore[misc]
