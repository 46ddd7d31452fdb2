"""Unit tests of the planners: 5/13 patterns, quadrant logic, C(n), Eq 7, params, bad input, pinned failures."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.sparse.csgraph import dijkstra

from spraypath.core.generators import random_map
from spraypath.core.grid import GridMap
from spraypath.core.results import path_metrics
from spraypath.core.planners import (
    PLANNERS,
    AdaptiveAStarParams,
    AStarParams,
    plan,
    plan_adaptive_astar,
    plan_fixed,
    plan_traditional_astar,
)
from spraypath.core.planners.adaptive_astar import (
    heading_penalty,
    quadrants_match,
    safety_distance,
    safety_violations,
    select_connectivity,
    stage_weight,
)
from spraypath.core.planners.graph import grid_graph, node_index
from spraypath.core.planners.neighbourhoods import (
    INNER_RING,
    KNIGHT,
    forward_five,
    is_legal_move,
    legality_masks,
    path_violations,
    pattern_moves,
    safety_masks,
    snap_heading,
)


def grid_from(rows: list[str]) -> GridMap:
    """Rows as written top-down in the test, but row i of the list is y = i ('#' = obstacle)."""
    return GridMap(np.array([[c == "#" for c in r] for r in rows], bool))


# ----------------------------------------------------------------------------- neighbourhood patterns
def test_snap_heading_8_directions_and_knights():
    for k, (dx, dy) in enumerate(INNER_RING):
        assert snap_heading(dx, dy) == k
        assert snap_heading(3 * dx, 3 * dy) == k
    assert snap_heading(2, 1) == 1 and snap_heading(1, 2) == 1  # 26.6 and 63.4 deg -> 45
    assert snap_heading(-2, 1) == 3 and snap_heading(2, -1) == 7
    assert snap_heading(10, 1) == 0 and snap_heading(0, 0) == 0


def test_kernel_snap_heading_agrees_with_python():
    from spraypath.core.planners import _kernel

    rng = np.random.default_rng(5)
    for dx, dy in rng.integers(-50, 51, size=(500, 2)).tolist() + [(0, 0), (-1, 0), (0, -1), (-3, 0)]:
        assert _kernel.snap_heading(dx, dy) == snap_heading(dx, dy), (dx, dy)


def test_fixed13_ring_steps_follow_the_snapped_last_move():
    g = random_map(60, 0.2, seed=4)
    r = plan_fixed(g, g.meta["start"], g.meta["goal"], connectivity=13)
    assert r.success
    steps = np.diff(r.path_cells, axis=0).tolist()
    assert any(tuple(s) in KNIGHT for s in steps)
    for a, b in zip(steps[:-1], steps[1:]):
        if tuple(b) in INNER_RING:
            assert INNER_RING.index(tuple(b)) in forward_five(snap_heading(*a))


def test_forward_five_is_within_90_degrees_of_heading():
    for k in range(8):
        five = forward_five(k)
        assert len(set(five)) == 5
        hx, hy = INNER_RING[k]
        for m in range(8):
            dx, dy = INNER_RING[m]
            angle = math.degrees(math.acos((hx * dx + hy * dy) / math.hypot(hx, hy) / math.hypot(dx, dy)))
            assert (m in five) == (angle <= 90 + 1e-9)


def test_pattern_sizes_and_13_is_16_minus_backward():
    for k in range(8):
        assert len(pattern_moves(5, k)) == 5 and len(pattern_moves(13, k)) == 13
        backward = set(range(8)) - set(pattern_moves(5, k))
        assert set(pattern_moves(13, k)) == set(range(16)) - backward
        assert pattern_moves(8, k) == tuple(range(8)) and pattern_moves(16, k) == tuple(range(16))
    # heading +x: forward five are (0,-1), (1,-1), (1,0), (1,1), (0,1)
    assert {INNER_RING[m] for m in pattern_moves(5, 0)} == {(0, -1), (1, -1), (1, 0), (1, 1), (0, 1)}
    with pytest.raises(ValueError):
        pattern_moves(6)


def test_fixed5_never_steps_backward_relative_to_its_last_move():
    g = random_map(40, 0.1, seed=3)
    r = plan_fixed(g, g.meta["start"], g.meta["goal"], connectivity=5)
    assert r.success
    p = r.path_cells
    steps = np.diff(p, axis=0)
    assert all(tuple(s) in INNER_RING for s in steps.tolist())
    for a, b in zip(steps[:-1], steps[1:]):
        assert np.dot(a, b) >= 0  # the next move is within 90 deg of the last


# ----------------------------------------------------------------------------- legality
def test_legality_rule():
    g = grid_from(["...", ".#.", "..."])  # obstacle at (1, 1)
    assert not is_legal_move(g, (0, 0), (1, 1))
    g = grid_from(["..", "#."])  # (0, 1) blocked: diagonal (0,0)->(1,1) passes one blocked cell
    assert not is_legal_move(g, (0, 0), (1, 1), corner_cutting=False)
    assert is_legal_move(g, (0, 0), (1, 1), corner_cutting=True)
    g = grid_from([".#", "#."])  # between two blocked cells: never
    assert not is_legal_move(g, (0, 0), (1, 1), corner_cutting=True)
    # knight (2, 1) needs (1, 0) and (1, 1) free, whatever the corner rule
    base = ["...", "..."]
    assert is_legal_move(grid_from(base), (0, 0), (2, 1))
    for blocked in [(1, 0), (1, 1)]:
        g = grid_from(base).with_obstacles([blocked])
        assert not is_legal_move(g, (0, 0), (2, 1), corner_cutting=True)
    g = grid_from(base).with_obstacles([(0, 1), (2, 0)])  # cells the segment does not cross
    assert is_legal_move(g, (0, 0), (2, 1))
    assert not is_legal_move(grid_from(base), (0, 0), (2, 0))  # not a move


def test_kernel_masks_agree_with_python_rule():
    rng = np.random.default_rng(0)
    for cc in (False, True):
        req, anyf = legality_masks(cc)
        for _ in range(200):
            occ = rng.random((5, 5)) < 0.4
            occ[2, 2] = False
            g = GridMap(occ)
            ring = sum(1 << j for j, (dx, dy) in enumerate(INNER_RING) if occ[2 + dy, 2 + dx])
            for m, (dx, dy) in enumerate(INNER_RING + KNIGHT):
                ok = (ring & req[m]) == 0 and (anyf[m] == 0 or (ring & anyf[m]) != anyf[m])
                ok = ok and not occ[2 + dy, 2 + dx]
                assert ok == is_legal_move(g, (2, 2), (2 + dx, 2 + dy), corner_cutting=cc)


# ----------------------------------------------------------------------------- Eq 3-7
def test_stage_weight():
    assert stage_weight(10.0, 10.0) == 2.0 and stage_weight(0.0, 10.0) == 1.0
    assert stage_weight(5.0, 10.0) == 1.5 and stage_weight(3.0, 0.0) == 1.0


def test_heading_penalty_is_sine_of_turn_and_1_past_90():
    assert heading_penalty((0, 0), (1, 0), (2, 0)) == 0.0
    assert heading_penalty((0, 0), (1, 0), (2, 1)) == pytest.approx(math.sin(math.radians(45)))
    assert heading_penalty((0, 0), (1, 0), (1, 1)) == pytest.approx(1.0)  # 90 deg
    assert heading_penalty((0, 0), (1, 0), (0, 1)) == 1.0  # 135 deg: sine would fall, clamp to 1
    assert heading_penalty((0, 0), (1, 0), (0, 0)) == 1.0  # reversal
    assert heading_penalty((0, 0), (1, 1), (3, 2)) == pytest.approx(math.sin(math.atan2(1, 2) - math.pi / 4) * -1)
    assert heading_penalty((0, 0), (0, 0), (1, 0)) == 0.0  # no grandparent
    # perpendicular distance from the line / step length, as the text defines it
    gp, p, c = (0, 0), (2, 1), (3, 3)
    dist = abs((p[0] - gp[0]) * (c[1] - gp[1]) - (p[1] - gp[1]) * (c[0] - gp[0])) / math.hypot(2, 1)
    assert heading_penalty(gp, p, c) == pytest.approx(dist / math.hypot(1, 2))


def test_quadrants_closed_and_connectivity_table():
    assert quadrants_match((1, 1), (3, 2)) and not quadrants_match((1, 1), (3, -2))
    assert quadrants_match((1, 0), (2, -5))  # zero component matches either side
    assert quadrants_match((0, 1), (-4, 3)) and not quadrants_match((0, 1), (1, -1))
    assert not quadrants_match((-1, 0), (1, 0))
    # Fig 6 (a)-(d): first quadrant movement, first / fourth quadrant target
    assert select_connectivity(False, (1, 1), (2, 3)) == 5
    assert select_connectivity(False, (1, 1), (2, -3)) == 8
    assert select_connectivity(True, (1, 1), (2, 3)) == 13
    assert select_connectivity(True, (1, 1), (2, -3)) == 16


def test_safety_distance_is_to_the_segment_not_the_line():
    assert safety_distance((1, 0), (0, 0), (1, 1)) == pytest.approx(math.sqrt(0.5))  # grazing a vertex
    assert safety_distance((1, 1), (0, 0), (1, 0)) == pytest.approx(1.0)  # alongside a wall
    assert safety_distance((0, 1), (0, 0), (2, 1)) == pytest.approx(2 / math.sqrt(5))  # knight squeeze
    # obstacle behind the parent: on the line (distance 0) but 1 cell from the segment
    assert safety_distance((-1, 0), (0, 0), (1, 0)) == pytest.approx(1.0)


def test_eq7_at_threshold_1_only_discards_knights_and_corner_cuts():
    forb = safety_masks(1.0)
    req, _ = legality_masks(False)
    for m in range(8):  # legal inner-ring moves (no corner cut) always keep distance >= 1
        assert forb[m] & ~req[m] == 0
    for m in range(8, 16):  # each knight move is discarded by exactly one inner-ring obstacle
        assert bin(int(forb[m] & ~req[m])).count("1") == 1
    req_cc, _ = legality_masks(True)
    assert forb[1] & ~req_cc[1] != 0  # a corner-cutting diagonal grazes at 0.707 < 1


# ----------------------------------------------------------------------------- parameters and input
@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"heading_weight": -1.0}, "heading_weight"),
        ({"heading_weight": math.nan}, "heading_weight"),
        ({"safety_threshold_cells": 2.0}, "safety_threshold_cells"),
        ({"safety_threshold_cells": -0.1}, "safety_threshold_cells"),
        ({"safety_threshold_cells": math.inf}, "safety_threshold_cells"),
        ({"safety_filter": 1}, "safety_filter"),
        ({"corner_cutting": "yes"}, "corner_cutting"),
    ],
)
def test_adaptive_params_validated(kwargs, field):
    with pytest.raises(ValueError, match=field):
        AdaptiveAStarParams(**kwargs)


def test_astar_params_validated_and_wrong_type_rejected():
    with pytest.raises(ValueError, match="corner_cutting"):
        AStarParams(corner_cutting=None)  # type: ignore[arg-type]
    g = grid_from(["...."])
    with pytest.raises(ValueError, match="AdaptiveAStarParams"):
        plan_adaptive_astar(g, (0, 0), (3, 0), params=AStarParams())  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="AStarParams"):
        plan_traditional_astar(g, (0, 0), (3, 0), params=AdaptiveAStarParams())  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="connectivity"):
        plan_fixed(g, (0, 0), (3, 0), connectivity=12)


@pytest.mark.parametrize("name", sorted(PLANNERS))
def test_bad_start_and_goal_raise_clear_value_errors(name):
    g = GridMap(grid_from(["....", ".#..", "...."]).occupancy, resolution=0.5, origin=(10.0, 20.0))
    with pytest.raises(ValueError, match=r"start \(9, 0\) is off the map"):
        plan(g, (9, 0), (3, 2), planner=name)
    with pytest.raises(ValueError, match=r"goal \(1, 1\) \(at 10.750, 20.750 m\) is an obstacle"):
        plan(g, (0, 0), (1, 1), planner=name)
    with pytest.raises(ValueError, match="integer"):
        plan(g, (0.5, 0), (3, 2), planner=name)
    with pytest.raises(ValueError, match="two integers"):
        plan(g, "a", (3, 2), planner=name)


def test_plan_dispatch_and_unknown_planner():
    g = grid_from(["....."])
    assert plan(g, (0, 0), (4, 0)).planner == "adaptive"
    for name in PLANNERS:
        r = plan(g, (0, 0), (4, 0), planner=name)
        assert r.planner == name and r.success and r.metrics.length_cells == 4.0
    with pytest.raises(ValueError, match="unknown planner 'dijkstra'.*traditional"):
        plan(g, (0, 0), (4, 0), planner="dijkstra")


@pytest.mark.parametrize("name", sorted(PLANNERS))
def test_start_equals_goal(name):
    g = grid_from(["..", ".."])
    r = plan(g, (1, 1), (1, 1), planner=name)
    assert r.success and r.path_cells.tolist() == [[1, 1]] and r.metrics.expanded == 0


def test_metrics_and_points_m():
    g = GridMap(np.zeros((3, 5), bool), resolution=0.2, origin=(1.0, 2.0))
    r = plan_traditional_astar(g, (0, 0), (4, 2))
    assert r.metrics.length_cells == pytest.approx(2 + 2 * math.sqrt(2))
    assert r.metrics.length_m == pytest.approx(0.2 * (2 + 2 * math.sqrt(2)))
    np.testing.assert_allclose(r.path_m, g.cell_to_grid_m(r.path_cells))
    d = r.to_dict()
    assert d["planner"] == "traditional" and d["success"] and d["cells"][0] == [0, 0]
    for k in ("length_cells", "path_nodes", "expanded", "time_s", "unsafe_nodes", "min_clearance_cells"):
        assert k in d["metrics"]


# ----------------------------------------------------------------------------- traces
@pytest.mark.parametrize("seed, density", [(0, 0.1), (1, 0.3), (2, 0.6)])
def test_inner_ring_entropy_matches_a_convolution_and_the_per_cell_form(seed, density):
    from scipy import ndimage

    g = random_map((41, 29), density, seed=seed)
    occ = np.pad(g.occupancy.astype(np.float64), 1, constant_values=1.0)  # off the map = obstacle
    ring = np.ones((3, 3))
    ring[1, 1] = 0.0
    p = ndimage.convolve(occ, ring, mode="constant", cval=1.0)[1:-1, 1:-1] / 8.0
    with np.errstate(divide="ignore", invalid="ignore"):
        ref = np.nan_to_num(-(p * np.log2(p) + (1 - p) * np.log2(1 - p)), nan=0.0)
    np.testing.assert_allclose(g.inner_ring_entropy, ref, rtol=1e-12, atol=0)
    cells = np.argwhere(np.ones(g.shape, bool))[:, ::-1]
    np.testing.assert_array_equal(g.inner_ring_entropy_at(cells), g.inner_ring_entropy[cells[:, 1], cells[:, 0]])
    assert (ref > 0).any() and (ref == 0).any()


def test_adaptive_trace_records_connectivity_and_entropy():
    g = random_map(60, 0.15, seed=2)
    s, t = g.meta["start"], g.meta["goal"]
    r = plan_adaptive_astar(g, s, t)
    assert r.success
    tr = r.trace
    n = r.metrics.expanded
    assert len(tr.expanded_cells) == len(tr.connectivity) == len(tr.entropy) == n
    assert tuple(tr.expanded_cells[0]) == s and tr.connectivity[0] in (5, 13)
    assert set(tr.connectivity.tolist()) <= {5, 8, 13, 16}
    np.testing.assert_array_equal(tr.entropy > 0, np.isin(tr.connectivity, (13, 16)))
    ent = g.inner_ring_entropy[tr.expanded_cells[:, 1], tr.expanded_cells[:, 0]]
    np.testing.assert_allclose(tr.entropy, ent, rtol=1e-6)
    assert len(np.unique(tr.expanded_cells, axis=0)) == n  # each cell expanded once
    assert len(tr.open_cells) > 0 and len(np.unique(tr.open_cells, axis=0)) == len(tr.open_cells)
    closed = {tuple(c) for c in tr.expanded_cells.tolist()}
    assert not closed & {tuple(c) for c in tr.open_cells.tolist()}
    off = plan_adaptive_astar(g, s, t, params=AdaptiveAStarParams(adaptive_connectivity=False))
    assert set(off.trace.connectivity.tolist()) == {8}
    fixed = plan_traditional_astar(g, s, t)
    assert len(fixed.trace.connectivity) == 0 and len(fixed.trace.expanded_cells) == fixed.metrics.expanded


def test_adaptive_expands_fewer_nodes_than_traditional_at_200_10pct():
    for seed in (1, 2, 3):
        g = random_map(200, 0.1, seed=seed)
        s, t = g.meta["start"], g.meta["goal"]
        a = plan_adaptive_astar(g, s, t)
        b = plan_traditional_astar(g, s, t, params=AStarParams(corner_cutting=True))
        assert a.success and b.success
        assert a.metrics.expanded < b.metrics.expanded


def test_adaptive_with_every_term_off_is_traditional():
    off = AdaptiveAStarParams(stage_weight=False, heading_penalty=False, adaptive_connectivity=False, safety_filter=False)
    for seed in range(4):
        g = random_map(40, 0.2, seed=seed)
        s, t = g.meta["start"], g.meta["goal"]
        a, b = plan_adaptive_astar(g, s, t, params=off), plan_traditional_astar(g, s, t)
        assert a.success == b.success
        assert a.metrics.length_cells == pytest.approx(b.metrics.length_cells, abs=1e-9)


def test_heading_penalty_reduces_turning():
    turns_on, turns_off = [], []
    for seed in range(1, 6):
        g = random_map(100, 0.1, seed=seed)
        s, t = g.meta["start"], g.meta["goal"]
        on = plan_adaptive_astar(g, s, t)
        off = plan_adaptive_astar(g, s, t, params=AdaptiveAStarParams(heading_penalty=False))
        turns_on.append(on.metrics.mean_turn_deg)
        turns_off.append(off.metrics.mean_turn_deg)
    assert np.mean(turns_on) < np.mean(turns_off)


# ----------------------------------------------------------------------------- pinned failures
def _scipy_reaches(g: GridMap, s, t, corner_cutting=False) -> bool:
    d = dijkstra(grid_graph(g, corner_cutting=corner_cutting), indices=node_index(g, s))
    return bool(np.isfinite(d[node_index(g, t)]))


POCKET = [  # start S=(3,1) faces the goal G=(6,1) through a wall; the way out is backward
    "#####...",
    "...S#.G.",
    ".####...",
    "........",
    "........",
]


def test_pocket_start_forward_patterns_fail_and_say_why():
    g = grid_from([r.replace("S", ".").replace("G", ".") for r in POCKET])
    s, t = (3, 1), (6, 1)
    assert _scipy_reaches(g, s, t)
    assert plan_traditional_astar(g, s, t).success
    assert plan_fixed(g, s, t, connectivity=16).success
    for c in (5, 13):
        r = plan_fixed(g, s, t, connectivity=c)
        assert not r.success
        assert "a path exists under 8-connectivity" in r.reason and "backward" in r.reason
    # the paper's pruned adaptive search fails here and says why ...
    r = plan_adaptive_astar(g, s, t, params=AdaptiveAStarParams(complete=False))
    assert not r.success
    assert "a path exists under 8-connectivity" in r.reason
    assert "connectivity restriction" in r.reason and "backward" in r.reason
    assert plan_adaptive_astar(g, s, t, params=AdaptiveAStarParams(adaptive_connectivity=False)).success
    # ... the complete one releases the deferred backward moves once the open list runs empty
    ok = plan_adaptive_astar(g, s, t)
    assert ok.success and ok.trace.released_pattern >= 1 and ok.trace.released_safety == 0
    assert tuple(ok.path_cells[0]) == s and tuple(ok.path_cells[-1]) == t
    assert not path_violations(g, ok.path_cells, corner_cutting=False)
    assert list(ok.path_cells[1]) == [2, 1], "the only way out of the pocket is the backward move"


GAP = [  # a wall at x = 3 with a 1-cell gap at (3, 2)
    "...#...",
    "...#...",
    ".......",
    "...#...",
    "...#...",
]


def test_safety_filter_above_1_closes_a_1_cell_gap_and_says_so():
    g = grid_from(GAP)
    s, t = (0, 0), (6, 4)
    assert _scipy_reaches(g, s, t)
    ok = plan_adaptive_astar(g, s, t)  # threshold 1: straight through the gap, alongside its sides
    assert ok.success and [3, 2] in ok.path_cells.tolist()
    assert ok.trace.released_pattern == ok.trace.released_safety == 0
    r = plan_adaptive_astar(g, s, t, params=AdaptiveAStarParams(safety_threshold_cells=1.2, complete=False))
    assert not r.success
    assert "a path exists under 8-connectivity" in r.reason
    assert "Eq 7 safety filter" in r.reason and "closed every gap" in r.reason and "threshold 1.2" in r.reason
    # complete: Eq 7's discarded moves are released last, only because no path keeps to it
    c = plan_adaptive_astar(g, s, t, params=AdaptiveAStarParams(safety_threshold_cells=1.2))
    assert c.success and c.trace.released_safety >= 1 and [3, 2] in c.path_cells.tolist()
    assert safety_violations(g, c.path_cells, 1.2), "the released path breaks Eq 7 at the gap"


def test_inclusive_eq7_closes_a_2_cell_corridor_strict_does_not():
    # a 2-cell-wide corridor: every straight move in it runs exactly 1 cell from a wall
    g = grid_from(["#########", ".........", ".........", "#########"])
    s, t = (0, 1), (8, 2)
    strict = plan_adaptive_astar(g, s, t, params=AdaptiveAStarParams(eq7="strict", complete=False))
    assert strict.success and not safety_violations(g, strict.path_cells, 1.0, eq7="strict")
    pruned = plan_adaptive_astar(g, s, t, params=AdaptiveAStarParams(eq7="inclusive", complete=False))
    assert not pruned.success and "inclusive" in pruned.reason
    full = plan_adaptive_astar(g, s, t, params=AdaptiveAStarParams(eq7="inclusive"))
    assert full.success and full.trace.released_safety >= 1
    assert safety_violations(g, full.path_cells, 1.0, eq7="inclusive")


def test_inclusive_eq7_keeps_paths_off_walls_where_it_can():
    # a 3-cell-wide corridor: the middle row keeps d > 1 from both walls
    g = grid_from(["##########", "..........", "..........", "..........", "##########"])
    s, t = (0, 1), (9, 3)
    r = plan_adaptive_astar(g, s, t, params=AdaptiveAStarParams(eq7="inclusive"))
    assert r.success and r.trace.released_safety == 0
    assert not safety_violations(g, r.path_cells, 1.0, eq7="inclusive")
    inner = r.path_cells[1:-1]
    assert np.all(inner[:, 1] == 2), "between the exempt ends the path keeps to the middle row"


def test_eq7_mode_is_checked():
    with pytest.raises(ValueError, match="eq7"):
        AdaptiveAStarParams(eq7="loose")
    with pytest.raises(ValueError, match="complete"):
        AdaptiveAStarParams(complete=1)


def test_safety_filter_closes_corner_cut_diagonal_gap():
    # (2, 2) and (3, 1) leave a diagonal gap between (2, 1) and (3, 2) that only a corner cut takes
    g = grid_from(["....", "..#.", "...#", "...."])
    cut = plan_traditional_astar(g, (2, 0), (3, 3), params=AStarParams(corner_cutting=True))
    assert cut.success
    grazes = [
        i for i in range(len(cut.path_cells) - 1)
        if not is_legal_move(g, cut.path_cells[i], cut.path_cells[i + 1], corner_cutting=False)
    ]
    assert grazes, "the corner-cutting optimum should graze an obstacle vertex here"
    safe = plan_adaptive_astar(g, (2, 0), (3, 3), params=AdaptiveAStarParams(corner_cutting=True))
    assert safe.success
    assert not path_violations(g, safe.path_cells, corner_cutting=False)
    assert not safety_violations(g, safe.path_cells, 1.0)


def test_disconnected_regions_reason():
    g = grid_from(["..#..", "..#..", "..#.."])
    for name in PLANNERS:
        r = plan(g, (0, 0), (4, 2), planner=name)
        assert not r.success and "no 8-connected path" in r.reason and "open list exhausted" in r.reason
        assert r.path_cells.shape == (0, 2) and r.metrics.path_nodes == 0
    # two regions touching only diagonally between two blocked cells: apart even cutting corners
    g = grid_from(["..#", ".#.", ".#."])
    for cc in (False, True):
        r = plan_traditional_astar(g, (0, 0), (2, 1), params=AStarParams(corner_cutting=cc))
        assert not r.success and "no 8-connected path" in r.reason


# ----------------------------------------------------------------------------- larger maps vs scipy
@pytest.mark.parametrize("connectivity, corner_cutting", [(8, False), (8, True), (16, False)])
def test_plain_kernel_matches_scipy_on_large_maps(movingai_dir, connectivity, corner_cutting):
    from spraypath.core.io.movingai import load_movingai_map

    rng = np.random.default_rng(11)
    grids = [random_map(300, 0.25, seed=3), load_movingai_map(movingai_dir / "den520d.map")]
    for g in grids:
        free = np.argwhere(~g.occupancy)[:, ::-1]  # [x, y]
        s = tuple(free[rng.integers(len(free))])
        dist = dijkstra(grid_graph(g, connectivity=connectivity, corner_cutting=corner_cutting), indices=node_index(g, s))
        for t in free[rng.integers(len(free), size=12)]:
            t = tuple(t)
            params = AStarParams(corner_cutting=corner_cutting)
            r = plan_fixed(g, s, t, connectivity=connectivity, params=params)
            best = dist[node_index(g, t)]
            assert r.success == bool(np.isfinite(best))
            if r.success:
                assert r.metrics.length_cells == pytest.approx(best, abs=1e-6)
                assert not path_violations(g, r.path_cells, corner_cutting=corner_cutting, allowed=(connectivity,))


def test_path_metrics_unsafe_counts_and_turns_by_hand():
    occ = np.zeros((5, 5), bool)
    occ[2, 2] = True  # obstacle at cell (2, 2)
    g = GridMap(occ)
    path = np.array([(0, 0), (1, 0), (1, 1), (2, 1), (3, 1), (4, 3)])
    # clearances: sqrt 8, sqrt 5, sqrt 2, 1, sqrt 2, sqrt 5; moves (1,0) (0,1) (1,0) (1,0) (1,2)
    m = path_metrics(g, path)
    assert (m.unsafe_le1, m.unsafe_le_sqrt2) == (1, 3)
    assert m.unsafe_nodes == m.unsafe_le1  # the paper profile's definition
    assert path_metrics(g, path, unsafe_clearance_cells=1.5).unsafe_nodes == 3
    turn = math.degrees(math.atan2(2, 1))
    assert m.turns_over_45 == 3
    assert m.max_turn_deg == pytest.approx(90.0)
    assert m.mean_turn_deg == pytest.approx((90 + 90 + 0 + turn) / 4)
    straight8 = path_metrics(g, np.array([(0, 4), (1, 4), (2, 3)]))  # one 45-deg turn: not "over 45"
    assert straight8.turns_over_45 == 0 and straight8.max_turn_deg == pytest.approx(45.0)


def test_cells_are_checked_with_named_errors_everywhere():
    """Off the map is OffMap wherever a cell is checked (planners, edits, unsafe-segment paths,
    a world's unknown cells); a blocked start/goal is StartBlocked/GoalBlocked."""
    from spraypath.core.control.world import World
    from spraypath.core.errors import GoalBlocked, OffMap, StartBlocked
    from spraypath.core.safety.segments import find_unsafe_segments

    g = GridMap(np.zeros((5, 6), bool)).with_obstacles([(2, 2)])
    for name in PLANNERS:
        with pytest.raises(OffMap, match=r"start \(6, 0\) is off the map"):
            plan(g, (6, 0), (0, 0), planner=name)
        with pytest.raises(StartBlocked):
            plan(g, (2, 2), (0, 0), planner=name)
        with pytest.raises(GoalBlocked):
            plan(g, (0, 0), (2, 2), planner=name)
    with pytest.raises(OffMap):
        g.with_obstacles([(9, 9)])
    with pytest.raises(OffMap):
        g.toggled((-1, 0))
    with pytest.raises(OffMap):
        find_unsafe_segments(g, np.array([[0, 0], [7, 0]]))
    with pytest.raises(OffMap):
        World(known=g, unknown_cells=np.array([[8, 8]]))


def test_each_kernel_is_warmed_on_its_own_first_use(monkeypatch):
    """A plain search (traditional A*) warms the plain kernel only, adaptive A* the other one: a first
    plan compiles what it runs and nothing else."""
    from spraypath.core.planners import _kernel

    monkeypatch.setattr(_kernel, "_warm", set())
    g = random_map(30, 0.1, seed=1)
    s, t = g.meta["start"], g.meta["goal"]
    plan_traditional_astar(g, s, t)
    assert _kernel._warm == {True}
    plan_adaptive_astar(g, s, t)
    assert _kernel._warm == {True, False}
    assert _kernel.is_plain(8) and _kernel.is_plain(16)
    assert not _kernel.is_plain(_kernel.MODE_ADAPTIVE) and not _kernel.is_plain(8, heading_weight=1.0)
    assert not _kernel.is_plain(8, safety_threshold_cells=1.0) and not _kernel.is_plain(5)
