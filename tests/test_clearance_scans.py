"""The capped point/edge clearance scans against brute force over every obstacle square, long
edges included, and the field-guided scans against the plain ones."""

from __future__ import annotations

import numpy as np
import pytest

from spraypath.core.clearance import square_clearance_cells
from spraypath.core.clearance.squares import (
    edge_clearance_cells,
    edge_clearance_cells_field,
    point_box_distance,
    point_clearance_cells,
    point_clearance_cells_field,
    segment_box_distance,
)


def brute_edges(occ, pts, cap):
    ys, xs = np.nonzero(occ)
    return np.array([min([segment_box_distance(a[0], a[1], b[0], b[1], x - .5, y - .5, x + .5, y + .5)
                          for y, x in zip(ys, xs)] + [cap]) for a, b in zip(pts[:-1], pts[1:])])


def brute_points(occ, pts, cap):
    ys, xs = np.nonzero(occ)
    return np.array([min([point_box_distance(p[0], p[1], x - .5, y - .5, x + .5, y + .5)
                          for y, x in zip(ys, xs)] + [cap]) for p in pts])


@pytest.mark.parametrize("step", [0.5, 2.0, 6.0, 40.0])
def test_scans_equal_brute_force_for_short_and_long_edges(step):
    rng = np.random.default_rng(int(step * 10))
    for _ in range(25):
        h, w = rng.integers(3, 30, 2)
        occ = rng.random((h, w)) < rng.uniform(0.0, 0.4)
        field = np.asarray(square_clearance_cells(occ), np.float64)
        pts = np.cumsum(np.vstack([rng.uniform(0, max(h, w), (1, 2)), rng.normal(0, step, (12, 2))]), axis=0)
        for cap in (0.5, 2.0, 7.3, 1e3):
            want = brute_edges(occ, pts, cap)
            assert np.allclose(edge_clearance_cells(occ, pts, cap), want, atol=1e-9)
            assert np.allclose(edge_clearance_cells_field(occ, field, pts, cap), want, atol=1e-9)
            want = brute_points(occ, pts, cap)
            assert np.allclose(point_clearance_cells(occ, pts, cap), want, atol=1e-9)
            assert np.allclose(point_clearance_cells_field(occ, field, pts, cap), want, atol=1e-9)
