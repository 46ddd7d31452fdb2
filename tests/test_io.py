"""core.io: load_map dispatch, ROS map_server YAML + PGM, images, native .npz, and their errors."""

from __future__ import annotations

import numpy as np
import pytest

from core.grid import GridMap
from core.io import MapFormatError, load_map, save_map


def test_load_map_smoke(ros_maps_dir, movingai_dir):
    assert load_map(str(ros_maps_dir / "depot.yaml")).shape == (307, 604)
    assert load_map(str(movingai_dir / "arena.map")).shape == (49, 49)
    g = load_map("random:50:0.1:1")
    assert g.meta["start"] == (3, 3) and g.meta["goal"] == (48, 45)


def test_invalid_image_yaml_names_the_image(ros_maps_dir):
    with pytest.raises(MapFormatError, match="invalid.png"):
        load_map(str(ros_maps_dir / "invalid_image.yaml"))


@pytest.mark.parametrize("suffix", [".yaml", ".npz", ".png", ".pgm"])
def test_round_trip_smoke(tmp_path, suffix):
    g = load_map("random:20x10:0.3:2:0.5")
    save_map(g, tmp_path / f"m{suffix}")
    h = load_map(str(tmp_path / f"m{suffix}"))
    assert np.array_equal(h.occupancy, g.occupancy) and h.resolution == g.resolution and h.origin == g.origin
