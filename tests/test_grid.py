"""GridMap's derived fields against independent computations."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import ndimage

from spraypath.core.grid import GridMap


def _fresh_edt(occ: np.ndarray) -> np.ndarray:
    """The oracle: scipy's exact Euclidean distance transform of the edited map, from scratch."""
    if not occ.any():
        return np.full(occ.shape, np.inf)
    return ndimage.distance_transform_edt(~occ)


@st.composite
def _grid_and_edits(draw):
    h = draw(st.integers(1, 24))
    w = draw(st.integers(1, 24))
    density = draw(st.sampled_from([0.0, 0.02, 0.1, 0.3, 0.7]))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    occ = rng.random((h, w)) < density
    edits = []
    for _ in range(draw(st.integers(1, 3))):
        # up to 64 cells takes the windowed update, more a full recompute; repeats and cells that
        # are already obstacles are allowed
        n = draw(st.sampled_from([1, 2, 5, 64, 65, 150]))
        edits.append(np.stack([rng.integers(0, w, n), rng.integers(0, h, n)], axis=1))
    return occ, edits


@settings(max_examples=150, deadline=None)
@given(_grid_and_edits())
def test_incremental_clearance_after_adding_obstacles_equals_a_fresh_distance_transform(case):
    occ, edits = case
    g = GridMap(occ)
    np.testing.assert_array_equal(g.clearance_cells, _fresh_edt(occ))
    for cells in edits:
        new = g.with_obstacles(cells)
        # the edit carried the field over (the incremental update), it was not left to be recomputed
        assert "clearance_cells" in new.__dict__
        expect = _fresh_edt(new.occupancy)
        got = new.clearance_cells
        assert got.shape == expect.shape and not got.flags.writeable
        np.testing.assert_allclose(got, expect, rtol=0.0, atol=1e-12)
        # the grid itself changed only where asked
        ref = g.occupancy.copy()
        ref[cells[:, 1], cells[:, 0]] = True
        np.testing.assert_array_equal(new.occupancy, ref)
        g = new  # chain: the next edit updates this incremental field again


def test_free_edit_recomputes_clearance():
    g = GridMap(np.eye(6, dtype=bool))
    _ = g.clearance_cells
    new = g.with_free([(2, 2)])
    assert "clearance_cells" not in new.__dict__  # removing obstacles raises distances: recomputed
    np.testing.assert_array_equal(new.clearance_cells, _fresh_edt(new.occupancy))
