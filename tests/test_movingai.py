"""MovingAI loaders, and traditional A* against every optimal length in two benchmark scenario sets."""

from __future__ import annotations

import math

import numpy as np
import pytest

from spraypath.core.io.errors import MapFormatError
from spraypath.core.io.movingai import load_movingai_map, load_movingai_scen
from spraypath.core.planners import AStarParams, plan_traditional_astar


def _write(tmp_path, name, text, newline="\n"):
    p = tmp_path / name
    p.write_bytes(text.replace("\n", newline).encode("ascii"))
    return p


# ----------------------------------------------------------------------------- .map reader
def test_map_rows_are_y_and_all_blocked_chars(tmp_path):
    p = _write(tmp_path, "m.map", "type octile\nheight 3\nwidth 4\nmap\n.G@O\nTSW.\n....\n")
    g = load_movingai_map(p)
    assert g.shape == (3, 4) and g.resolution == 1.0 and g.origin == (0.0, 0.0)
    expect = np.array([[0, 0, 1, 1], [1, 1, 1, 0], [0, 0, 0, 0]], bool)
    np.testing.assert_array_equal(g.occupancy, expect)
    assert g.is_free((1, 0)) and not g.is_free((2, 0))  # (x, y) = column, file row


@pytest.mark.parametrize("newline", ["\n", "\r\n"])
def test_crlf_and_width_height_order(tmp_path, newline):
    p = _write(tmp_path, "m.map", "type octile\nwidth 2\nheight 1\nmap\n.@\n", newline)
    g = load_movingai_map(p)
    assert g.shape == (1, 2) and g.occupancy.tolist() == [[False, True]]


@pytest.mark.parametrize(
    "text, words",
    [
        ("type octile\nheight 2\nwidth 2\nmap\n..\n.x\n", ["line 6", "column 2", "'x'"]),
        ("type hex\nheight 1\nwidth 1\nmap\n.\n", ["line 1", "hex"]),
        ("type octile\nheight two\nwidth 1\nmap\n.\n", ["line 2", "height", "two"]),
        ("type octile\nheight 1\nmap\n.\n", ["line 3"]),
        ("type octile\nheight 2\nwidth 2\nmap\n..\n", ["height 2", "1 map rows"]),
        ("type octile\nheight 1\nwidth 3\nmap\n..\n", ["line 5", "2 characters", "width 3"]),
        ("", ["line 1", "empty"]),
    ],
)
def test_bad_map_names_file_and_problem(tmp_path, text, words):
    p = _write(tmp_path, "bad.map", text)
    with pytest.raises(MapFormatError) as e:
        load_movingai_map(p)
    msg = str(e.value)
    assert "bad.map" in msg
    for w in words:
        assert w in msg
    assert isinstance(e.value, ValueError)


def test_missing_map_is_oserror(tmp_path):
    with pytest.raises(OSError):
        load_movingai_map(tmp_path / "nope.map")


# ----------------------------------------------------------------------------- .scen reader
def test_scen_fields(tmp_path):
    p = _write(tmp_path, "s.scen", "version 1\n3\tmaps/a.map\t49\t50\t1\t2\t3\t4\t5.65685425\n")
    (s,) = load_movingai_scen(p)
    assert (s.bucket, s.map_name, s.width, s.height) == (3, "maps/a.map", 49, 50)
    assert s.start == (1, 2) and s.goal == (3, 4) and s.optimal_length == pytest.approx(5.65685425)


@pytest.mark.parametrize(
    "text, words",
    [
        ("version 2\n", ["line 1", "version 1"]),
        ("version 1\n0\ta.map\t4\t4\t1\t1\t2\n", ["line 2", "9 fields"]),
        ("version 1\n0\ta.map\t4\t4\t1\tx\t2\t2\t1\n", ["line 2", "integers"]),
        ("version 1\n0\ta.map\t4\t4\t1\t1\t2\t2\tnan\n", ["line 2", "length"]),
        ("version 1\n0\ta.map\t4\t4\t9\t1\t2\t2\t1\n", ["line 2", "start (9, 1)"]),
    ],
)
def test_bad_scen(tmp_path, text, words):
    p = _write(tmp_path, "bad.scen", text)
    with pytest.raises(MapFormatError) as e:
        load_movingai_scen(p)
    for w in ["bad.scen"] + words:
        assert w in str(e.value)


# ----------------------------------------------------------------------------- conformance
@pytest.mark.parametrize(
    "map_name, scen_name, count",
    [("arena.map", "arena.map.scen", 160), ("random-32-32-20.map", "random-32-32-20-random-1.scen", 409)],
)
def test_traditional_astar_matches_every_movingai_optimum(movingai_dir, map_name, scen_name, count):
    grid = load_movingai_map(movingai_dir / map_name)
    scens = load_movingai_scen(movingai_dir / scen_name)
    assert len(scens) == count
    bad = []
    for s in scens:
        assert (s.width, s.height) == (grid.width, grid.height)
        r = plan_traditional_astar(grid, s.start, s.goal, params=AStarParams(corner_cutting=False))
        if not r.success or not math.isclose(r.metrics.length_cells, s.optimal_length, abs_tol=1e-4):
            bad.append((s.start, s.goal, s.optimal_length, r.metrics.length_cells, r.reason))
    assert not bad, f"{len(bad)} of {len(scens)} scenarios differ, e.g. {bad[:3]}"


def test_corner_cutting_never_longer_on_arena(movingai_dir):
    grid = load_movingai_map(movingai_dir / "arena.map")
    for s in load_movingai_scen(movingai_dir / "arena.map.scen")[::8]:
        cut = plan_traditional_astar(grid, s.start, s.goal, params=AStarParams(corner_cutting=True))
        assert cut.success and cut.metrics.length_cells <= s.optimal_length + 1e-4
