"""core.io.plan_file.read_plan_path: a plan document read back in the grid frame, or refused."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from spraypath.core import GridMap, load_map
from spraypath.core.export import document_to_json, followed_path_m
from spraypath.core.io.plan_file import read_plan_path
from spraypath.core.safety import run_pipeline
from spraypath.core.safety.profile import default_endpoints


def _rotated_tunnel() -> GridMap:
    base = load_map("tunnel:7")
    return GridMap(base.occupancy, resolution=base.resolution, origin=(-3.0, 4.0), meta=base.meta, yaw_rad=0.7)


def test_a_plan_document_reads_back_in_the_grid_frame(tmp_path):
    g = _rotated_tunnel()
    s, t = default_endpoints(g)
    doc = run_pipeline(g, s, t).to_dict()
    p = tmp_path / "plan.json"
    p.write_text(document_to_json(doc))
    back = read_plan_path(p, g)
    want = g.from_map_frame(np.asarray(followed_path_m(json.loads(p.read_text()))))
    assert np.allclose(back, want)
    # grid frame: the first point is the start cell's centre, before any rotation
    assert math.dist(back[0], g.cell_to_grid_m(s)) < 1e-9


def test_a_plan_for_another_frame_or_off_the_map_is_refused(tmp_path):
    g = _rotated_tunnel()
    s, t = default_endpoints(g)
    doc = run_pipeline(g, s, t).to_dict()
    p = tmp_path / "plan.json"
    p.write_text(document_to_json(doc))
    other = GridMap(g.occupancy, resolution=g.resolution, origin=g.origin, yaw_rad=0.0)
    with pytest.raises(ValueError, match="map frame"):
        read_plan_path(p, other, what="--plan x")
    doc["frame"] = None
    doc["smoothed_m"] = [[1e6, 1e6]]
    p.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match="off the map"):
        read_plan_path(p, g)
    p.write_text("[1, 2]")
    with pytest.raises(ValueError, match="JSON object"):
        read_plan_path(p, g)
    with pytest.raises(ValueError, match="no such file"):
        read_plan_path(tmp_path / "missing.json", g)
