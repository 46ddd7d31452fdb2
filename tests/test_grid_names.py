"""Cell centres in the grid frame and in the map frame, and the old name ``cell_to_world``."""

from __future__ import annotations

import math

import numpy as np
import pytest

from spraypath.core.grid import GridMap


def _grid(yaw: float) -> GridMap:
    return GridMap(np.zeros((6, 9), bool), resolution=0.5, origin=(3.0, -1.0), yaw_rad=yaw)


@pytest.mark.parametrize("yaw", [0.0, 0.9, -2.4])
def test_cell_to_map_m_is_the_centre_turned_by_the_origin_yaw(yaw):
    g = _grid(yaw)
    cells = np.array([[0, 0], [8, 5], [3, 2]])
    c, s = math.cos(yaw), math.sin(yaw)
    want = []
    for x, y in cells:  # by hand: centre in the grid frame, then map_server's rotation about the origin
        gx, gy = 3.0 + (x + 0.5) * 0.5, -1.0 + (y + 0.5) * 0.5
        dx, dy = gx - 3.0, gy + 1.0
        want.append((3.0 + c * dx - s * dy, -1.0 + s * dx + c * dy))
    np.testing.assert_allclose(g.cell_to_map_m(cells), want, atol=1e-12)
    np.testing.assert_allclose(g.cell_to_map_m((8, 5)), want[1], atol=1e-12)
    assert np.array_equal(g.map_to_cell(g.cell_to_map_m(cells)), cells)  # and back to the cells


def test_cell_to_world_is_a_deprecated_alias_of_cell_to_grid_m():
    if "cell_to_world" in GridMap.__dict__:
        pytest.skip("before the rename: cell_to_world is still GridMap's own method")
    g = _grid(0.9)
    with pytest.warns(DeprecationWarning, match="cell_to_grid_m"):
        old = g.cell_to_world((3, 4))
    np.testing.assert_array_equal(old, g.cell_to_grid_m((3, 4)))
    np.testing.assert_allclose(g.cell_to_grid_m((3, 4)), (3.0 + 3.5 * 0.5, -1.0 + 4.5 * 0.5))  # grid frame
