"""Unsafe segments (Sec 2.3.2): maximal runs of nodes with clearance <= threshold, with their
sub-start and sub-goal, on hand-built paths for every edge case, and as a property."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spraypath.core import GridMap
from spraypath.core.safety import UnsafeSegment, find_unsafe_segments


def _grid(w: int, h: int, obstacles, resolution: float = 1.0) -> GridMap:
    occ = np.zeros((h, w), bool)
    for x, y in obstacles:
        occ[y, x] = True
    return GridMap(occ, resolution=resolution)


def _row(x0: int, x1: int, y: int) -> np.ndarray:
    return np.array([[x, y] for x in range(x0, x1 + 1)])


def _brute_clearance(grid: GridMap, cell) -> float:
    """Oracle: distance from the cell centre to the nearest obstacle centre, by brute force."""
    ys, xs = np.nonzero(grid.occupancy)
    return float(np.min(np.hypot(xs - cell[0], ys - cell[1]))) if len(xs) else math.inf


def test_no_unsafe_node_gives_empty_tuple():
    g = _grid(20, 11, [(10, 10)])
    assert find_unsafe_segments(g, _row(0, 19, 2)) == ()


def test_empty_path_gives_empty_tuple():
    assert find_unsafe_segments(_grid(5, 5, [(0, 0)]), np.zeros((0, 2), int)) == ()


def test_run_in_the_middle_has_safe_neighbours_as_sub_start_and_goal():
    g = _grid(20, 11, [(10, 7)])
    path = _row(0, 19, 5)
    # (10, 5) is 2 from the obstacle: unsafe ("<= 2 grid units"); (9, 5) and (11, 5) are sqrt(5).
    (seg,) = find_unsafe_segments(g, path)
    assert (seg.first_index, seg.last_index) == (10, 10)
    assert (seg.sub_start_index, seg.sub_goal_index) == (9, 11)
    assert seg.sub_start == (9, 5) and seg.sub_goal == (11, 5)
    assert seg.cells.tolist() == [[10, 5]]
    assert seg.min_clearance_cells == pytest.approx(2.0)
    assert not seg.touches_start and not seg.touches_goal
    assert seg.n_unsafe == 1


def test_longer_run_with_threshold():
    g = _grid(20, 11, [(8, 6), (9, 6), (10, 6)])
    path = _row(0, 19, 5)
    (seg,) = find_unsafe_segments(g, path)  # x = 7..11 within 2 of the wall piece (x = 6 is sqrt 5)
    assert (seg.first_index, seg.last_index) == (7, 11)
    assert seg.min_clearance_cells == pytest.approx(1.0)
    # A tighter threshold keeps only the nodes beside the wall.
    (tight,) = find_unsafe_segments(g, path, threshold_cells=1.0)
    assert (tight.first_index, tight.last_index) == (8, 10)
    assert (tight.sub_start_index, tight.sub_goal_index) == (7, 11)


def test_run_touching_the_start_uses_the_start_itself():
    g = _grid(20, 11, [(0, 6)])
    path = _row(0, 19, 5)
    (seg,) = find_unsafe_segments(g, path)
    assert seg.touches_start and not seg.touches_goal
    assert seg.first_index == 0 and seg.sub_start_index == 0
    assert seg.sub_start == (0, 5)  # the start: it cannot move
    assert seg.last_index == 1 and seg.sub_goal_index == 2


def test_run_touching_the_goal_uses_the_goal_itself():
    g = _grid(20, 11, [(19, 4)])
    path = _row(0, 19, 5)
    (seg,) = find_unsafe_segments(g, path)
    assert seg.touches_goal and not seg.touches_start
    assert seg.last_index == 19 and seg.sub_goal_index == 19
    assert seg.sub_goal == (19, 5)
    assert seg.first_index == 18 and seg.sub_start_index == 17


def test_whole_path_unsafe_is_one_segment_from_start_to_goal():
    g = _grid(20, 11, [(x, 6) for x in range(20)])
    path = _row(0, 19, 5)
    (seg,) = find_unsafe_segments(g, path)
    assert seg.touches_start and seg.touches_goal
    assert (seg.first_index, seg.last_index) == (0, 19)
    assert (seg.sub_start_index, seg.sub_goal_index) == (0, 19)
    assert seg.cells.shape == (20, 2)


def test_two_runs_one_safe_node_apart_are_separate_segments_sharing_it():
    g = _grid(20, 11, [(5, 7), (7, 7)])
    path = _row(0, 19, 5)
    # (5, 5) and (7, 5) are 2 from an obstacle; (6, 5) is sqrt(5) from both: safe.
    a, b = find_unsafe_segments(g, path)
    assert (a.first_index, a.last_index) == (5, 5)
    assert (b.first_index, b.last_index) == (7, 7)
    assert a.sub_goal_index == 6 == b.sub_start_index
    assert a.sub_goal == b.sub_start == (6, 5)


def test_threshold_in_metres_overrides_cells():
    g = _grid(20, 11, [(10, 7)], resolution=0.5)
    path = _row(0, 19, 5)
    in_m = find_unsafe_segments(g, path, threshold_m=1.0)  # 2 cells
    in_cells = find_unsafe_segments(g, path, threshold_cells=2.0)
    assert [(s.first_index, s.last_index) for s in in_m] == [(s.first_index, s.last_index) for s in in_cells]
    assert find_unsafe_segments(g, path, threshold_m=0.5) == ()  # 1 cell: nothing that close


def test_segment_is_frozen_and_cells_read_only():
    g = _grid(20, 11, [(10, 7)])
    (seg,) = find_unsafe_segments(g, _row(0, 19, 5))
    with pytest.raises(AttributeError):
        seg.first_index = 3  # type: ignore[misc]
    with pytest.raises(ValueError):
        seg.cells[0, 0] = 1
    d = seg.to_dict()
    assert d["sub_start"] == [9, 5] and d["cells"] == [[10, 5]]


@pytest.mark.parametrize("bad", [math.nan, -1.0, math.inf, "2"])
def test_bad_threshold_raises(bad):
    g = _grid(5, 5, [(0, 0)])
    with pytest.raises(ValueError, match="threshold_cells"):
        find_unsafe_segments(g, _row(1, 3, 3), threshold_cells=bad)


@pytest.mark.parametrize("bad", [math.nan, -0.1, math.inf])
def test_bad_threshold_m_raises(bad):
    g = _grid(5, 5, [(0, 0)])
    with pytest.raises(ValueError, match="threshold_m"):
        find_unsafe_segments(g, _row(1, 3, 3), threshold_m=bad)


@pytest.mark.parametrize(
    "path, match",
    [
        (np.array([[0, 0], [9, 0]]), "off the map"),
        (np.array([[0.5, 0.0], [1.0, 0.0]]), "integer"),
        (np.array([1, 2, 3]), r"\(N, 2\)"),
    ],
)
def test_bad_path_raises(path, match):
    with pytest.raises(ValueError, match=match):
        find_unsafe_segments(_grid(5, 5, [(4, 4)]), path)


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    n=st.integers(1, 40),
    density=st.floats(0.0, 0.4),
    threshold=st.floats(0.0, 3.0),
)
def test_segments_partition_exactly_the_unsafe_nodes(seed, n, density, threshold):
    rng = np.random.default_rng(seed)
    occ = rng.random((12, 12)) < density
    occ[0, 0] = True  # at least one obstacle
    g = GridMap(occ)
    path = rng.integers(0, 12, size=(n, 2))  # any node sequence: segments only read clearances
    segs = find_unsafe_segments(g, path, threshold_cells=threshold)
    unsafe = np.array([_brute_clearance(g, c) <= threshold + 1e-9 for c in path])
    covered = np.zeros(n, bool)
    prev_last = -2
    for s in segs:
        assert isinstance(s, UnsafeSegment)
        assert s.first_index > prev_last + 1  # maximal: runs never touch
        prev_last = s.last_index
        covered[s.first_index : s.last_index + 1] = True
        assert unsafe[s.first_index : s.last_index + 1].all()
        assert s.sub_start_index == (s.first_index - 1 if s.first_index > 0 else 0)
        assert s.sub_goal_index == (s.last_index + 1 if s.last_index < n - 1 else n - 1)
        if not s.touches_start:
            assert not unsafe[s.sub_start_index]
        if not s.touches_goal:
            assert not unsafe[s.sub_goal_index]
        assert s.sub_start == tuple(path[s.sub_start_index]) and s.sub_goal == tuple(path[s.sub_goal_index])
        assert s.min_clearance_cells == pytest.approx(min(_brute_clearance(g, c) for c in s.cells))
    assert np.array_equal(covered, unsafe)
