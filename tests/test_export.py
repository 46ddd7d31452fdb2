"""core.export: every format parses back to the same metres, headings are right, bad input fails."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from spraypath.core.export import (
    PATH_CSV_COLUMNS,
    metrics_to_json,
    path_to_csv,
    path_to_json,
    path_to_ros_yaml,
    path_yaws_rad,
    read_path_csv,
    read_path_json,
    read_path_ros_yaml,
)
from spraypath.core.grid import GridMap
from spraypath.core.results import PlanResult

coords = st.floats(min_value=-1e4, max_value=1e4, allow_nan=False, allow_infinity=False)
paths = st.lists(st.tuples(coords, coords), min_size=0, max_size=40).map(lambda v: np.array(v, dtype=float).reshape(-1, 2))


@settings(max_examples=60, deadline=None)
@given(paths)
def test_all_formats_round_trip(p):
    for write, read in ((path_to_csv, read_path_csv), (path_to_json, read_path_json), (path_to_ros_yaml, read_path_ros_yaml)):
        back = read(write(p))
        assert back.shape == p.shape
        np.testing.assert_allclose(back, p, atol=2e-6)


def test_yaw_points_along_travel_and_quaternion_is_unit():
    p = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [1.0, 1.0], [0.0, 1.0]])
    yaw = path_yaws_rad(p)
    np.testing.assert_allclose(yaw, [0.0, math.pi / 2, math.pi / 2, math.pi, math.pi])
    doc = yaml.safe_load(path_to_ros_yaml(p, frame_id="map", stamp_s=12.25))
    assert doc["header"]["frame_id"] == "map"
    assert doc["header"]["stamp"] == {"sec": 12, "nanosec": 250000000}
    for ps, th in zip(doc["poses"], yaw):
        q = ps["pose"]["orientation"]
        assert math.isclose(q["x"] ** 2 + q["y"] ** 2 + q["z"] ** 2 + q["w"] ** 2, 1.0, rel_tol=1e-6)
        assert math.isclose(2 * math.atan2(q["z"], q["w"]) % (2 * math.pi), th % (2 * math.pi), abs_tol=1e-6)


def test_csv_has_header_and_arc_length():
    p = np.array([[0.0, 0.0], [3.0, 4.0], [3.0, 5.0]])
    text = path_to_csv(p)
    lines = text.strip().splitlines()
    assert tuple(lines[0].split(",")) == PATH_CSV_COLUMNS
    assert [float(ln.split(",")[4]) for ln in lines[1:]] == [0.0, 5.0, 6.0]


def test_json_carries_plan_result_metrics_in_metres():
    g = GridMap(np.zeros((5, 8), bool), resolution=0.25, origin=(10.0, -2.0))
    r = PlanResult.from_path("traditional", g, (0, 0), (3, 0), np.array([[0, 0], [1, 0], [2, 0], [3, 0]]), expanded=4, time_s=0.01)
    doc = json.loads(path_to_json(r.path_m, cells=r.path_cells, planner=r.planner, metrics=r.metrics))
    assert doc["frame_id"] == "map" and doc["units"] == "m"
    assert doc["points_m"][0] == [10.125, -1.875]  # map-frame centre of cell (0, 0)
    assert math.isclose(doc["length_m"], 0.75)
    assert doc["metrics"]["length_m"] == pytest.approx(0.75)
    assert doc["metrics"]["min_clearance_m"] is None  # inf -> null, valid JSON
    m = json.loads(metrics_to_json(r.metrics, extra={"planner": "traditional"}))
    assert m["planner"] == "traditional" and m["metrics"]["path_nodes"] == 4
    many = json.loads(metrics_to_json([r.metrics, r.metrics]))
    assert len(many) == 2


def test_empty_path_is_valid_everywhere():
    e = np.zeros((0, 2))
    assert read_path_csv(path_to_csv(e)).shape == (0, 2)
    assert read_path_json(path_to_json(e)).shape == (0, 2)
    assert yaml.safe_load(path_to_ros_yaml(e))["poses"] == []


@pytest.mark.parametrize("bad", [np.zeros((3, 3)), np.array([[0.0, np.nan]]), np.array([1.0, 2.0, 3.0])])
def test_bad_points_raise(bad):
    with pytest.raises(ValueError):
        path_to_csv(bad)


def test_bad_stamp_and_bad_text_raise():
    with pytest.raises(ValueError, match="stamp_s"):
        path_to_ros_yaml(np.zeros((1, 2)), stamp_s=-1)
    with pytest.raises(ValueError):
        read_path_ros_yaml("a: 1\n")
    with pytest.raises(ValueError):
        read_path_json("{}")
    with pytest.raises(ValueError):
        read_path_csv("a,b\n1,2\n")
