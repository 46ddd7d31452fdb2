"""A pickled grid (what a planning child receives) stays immutable, caches included."""

import copy
import pickle

import numpy as np

from spraypath.core.generators import random_map


def test_a_pickled_grid_and_its_cached_fields_stay_read_only():
    g = random_map(40, 0.15, seed=3)
    g.square_clearance_cells, g.clearance_m, g.footprint_free(0.3)
    for h in (pickle.loads(pickle.dumps(g)), copy.deepcopy(g)):
        assert np.array_equal(h.occupancy, g.occupancy)
        assert np.array_equal(h.square_clearance_cells, g.square_clearance_cells)
        for a in (h.occupancy, h.square_clearance_cells, h.clearance_m, h.footprint_free(0.3)):
            assert not a.flags.writeable
        assert np.array_equal(h.footprint_free(0.3), g.footprint_free(0.3))
