"""Property tests (hypothesis) of every planner on random grids, against a scipy.sparse.csgraph oracle.

The oracle graph is built here, cell by cell from the rule as stated (not from the planners'
tables), so a shared mistake cannot hide.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy import sparse
from scipy.sparse.csgraph import dijkstra

from core.grid import GridMap
from core.planners import PLANNERS, AdaptiveAStarParams, AStarParams, plan
from core.planners.graph import grid_graph

RING = [(1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1)]
KNIGHTS = [(2, 1), (1, 2), (-1, 2), (-2, 1), (-2, -1), (-1, -2), (1, -2), (2, -1)]
SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def free(occ: np.ndarray, x: int, y: int) -> bool:
    h, w = occ.shape
    return 0 <= x < w and 0 <= y < h and not occ[y, x]


def legal(occ: np.ndarray, a, b, corner_cutting: bool) -> bool:
    """The legality rule, written out: free ends; diagonals not between two blocked cells (and with
    no corner cutting, not past one); knight moves with both crossed cells free."""
    (ax, ay), (bx, by) = a, b
    dx, dy = bx - ax, by - ay
    if not (free(occ, ax, ay) and free(occ, bx, by)):
        return False
    if (dx, dy) in RING:
        if dx and dy:
            o1, o2 = free(occ, ax + dx, ay), free(occ, ax, ay + dy)
            return (o1 and o2) if not corner_cutting else (o1 or o2)
        return True
    if (dx, dy) in KNIGHTS:
        sx, sy = int(math.copysign(1, dx)), int(math.copysign(1, dy))
        if abs(dx) == 2:
            return free(occ, ax + sx, ay) and free(occ, ax + sx, ay + sy)
        return free(occ, ax, ay + sy) and free(occ, ax + sx, ay + sy)
    return False


def oracle_graph(occ: np.ndarray, moves, corner_cutting: bool) -> sparse.csr_matrix:
    h, w = occ.shape
    rows, cols, vals = [], [], []
    for y in range(h):
        for x in range(w):
            for dx, dy in moves:
                if legal(occ, (x, y), (x + dx, y + dy), corner_cutting):
                    rows.append(y * w + x)
                    cols.append((y + dy) * w + x + dx)
                    vals.append(math.hypot(dx, dy))
    return sparse.csr_matrix((vals, (rows, cols)), shape=(h * w, h * w))


def oracle_length(occ, start, goal, moves, corner_cutting) -> float:
    w = occ.shape[1]
    d = dijkstra(oracle_graph(occ, moves, corner_cutting), indices=start[1] * w + start[0])
    return float(d[goal[1] * w + goal[0]])


@st.composite
def problems(draw, max_side: int = 16):
    w = draw(st.integers(1, max_side))
    h = draw(st.integers(1, max_side))
    density = draw(st.sampled_from([0.0, 0.1, 0.2, 0.3, 0.45]))
    seed = draw(st.integers(0, 2**32 - 1))
    occ = np.random.default_rng(seed).random((h, w)) < density
    cells = [(x, y) for y in range(h) for x in range(w)]
    start = draw(st.sampled_from(cells))
    goal = draw(st.sampled_from(cells))
    occ[start[1], start[0]] = False
    occ[goal[1], goal[0]] = False
    return occ, start, goal


def check_path(occ, r, start, goal, corner_cutting, knights_allowed):
    p = r.path_cells.tolist()
    assert tuple(p[0]) == start and tuple(p[-1]) == goal
    assert len({tuple(c) for c in p}) == len(p), "a path never revisits a cell"
    for a, b in zip(p[:-1], p[1:]):
        d = (b[0] - a[0], b[1] - a[1])
        assert d in RING or (knights_allowed and d in KNIGHTS), f"step {a}->{b} outside the move set"
        assert legal(occ, a, b, corner_cutting), f"illegal step {a}->{b}"
    assert math.isclose(r.metrics.length_cells, sum(math.dist(a, b) for a, b in zip(p[:-1], p[1:])), abs_tol=1e-9)
    assert r.metrics.path_nodes == len(p)


@SETTINGS
@given(problems(), st.booleans())
def test_traditional_length_equals_scipy(problem, corner_cutting):
    occ, s, g = problem
    grid = GridMap(occ)
    r = plan(grid, s, g, planner="traditional", params=AStarParams(corner_cutting=corner_cutting))
    best = oracle_length(occ, s, g, RING, corner_cutting)
    if math.isfinite(best):
        assert r.success, r.reason
        assert math.isclose(r.metrics.length_cells, best, abs_tol=1e-9)
        check_path(occ, r, s, g, corner_cutting, knights_allowed=False)
    else:
        assert not r.success and "no 8-connected path" in r.reason
    r8 = plan(grid, s, g, planner="fixed8", params=AStarParams(corner_cutting=corner_cutting))
    assert r8.success == r.success and math.isclose(r8.metrics.length_cells, r.metrics.length_cells, abs_tol=1e-9)


@SETTINGS
@given(problems(), st.booleans())
def test_fixed16_length_equals_scipy_on_16_graph(problem, corner_cutting):
    occ, s, g = problem
    r = plan(GridMap(occ), s, g, planner="fixed16", params=AStarParams(corner_cutting=corner_cutting))
    best = oracle_length(occ, s, g, RING + KNIGHTS, corner_cutting)
    assert r.success == math.isfinite(best)
    if r.success:
        assert math.isclose(r.metrics.length_cells, best, abs_tol=1e-9)
        check_path(occ, r, s, g, corner_cutting, knights_allowed=True)


@SETTINGS
@given(problems(), st.booleans())
def test_graph_module_matches_oracle_graph(problem, corner_cutting):
    occ, _, _ = problem
    grid = GridMap(occ)
    for moves, n in ((RING, 8), (RING + KNIGHTS, 16)):
        a = grid_graph(grid, connectivity=n, corner_cutting=corner_cutting)
        b = oracle_graph(occ, moves, corner_cutting)
        assert (a != b).nnz == 0


@SETTINGS
@given(
    problems(),
    st.sampled_from(sorted(PLANNERS)),
    st.booleans(),
    st.sampled_from([0.5, 1.0, 1.2]),
)
def test_every_planner_path_is_legal_and_failures_explained(problem, name, corner_cutting, threshold):
    occ, s, g = problem
    grid = GridMap(occ)
    if name == "adaptive":
        params = AdaptiveAStarParams(corner_cutting=corner_cutting, safety_threshold_cells=threshold)
    else:
        params = AStarParams(corner_cutting=corner_cutting)
    r = plan(grid, s, g, planner=name, params=params)
    reachable = math.isfinite(oracle_length(occ, s, g, RING, corner_cutting))
    if r.success:
        assert reachable
        check_path(occ, r, s, g, corner_cutting, knights_allowed=name in ("adaptive", "fixed13", "fixed16"))
        if name == "adaptive":
            assert_eq7_holds(occ, r.path_cells.tolist(), threshold)
    elif reachable:
        # scipy finds a path and the planner does not: it must say which restriction closed it
        assert name in ("adaptive", "fixed5", "fixed13"), f"{name} missed a path: {r.reason}"
        assert "a path exists under 8-connectivity" in r.reason
        assert any(k in r.reason for k in ("safety filter", "connectivity restriction", "backward"))
    else:
        assert "no 8-connected path" in r.reason
    assert r.metrics.expanded == len(r.trace.expanded_cells) <= occ.size


def assert_eq7_holds(occ, path, threshold):
    """Eq 7 on each step: every inner-ring obstacle (off-map included) of the parent keeps at least
    ``threshold`` cells from the segment parent -> child."""
    h, w = occ.shape
    for (ax, ay), (bx, by) in zip(path[:-1], path[1:]):
        vx, vy = bx - ax, by - ay
        for cx, cy in RING:
            ox, oy = ax + cx, ay + cy
            if free(occ, ox, oy):
                continue
            t = max(0.0, min(1.0, (cx * vx + cy * vy) / (vx * vx + vy * vy)))
            d = math.hypot(cx - t * vx, cy - t * vy)
            assert d >= threshold - 1e-9, f"step ({ax},{ay})->({bx},{by}) passes {d:.3f} from obstacle ({ox},{oy})"


@SETTINGS
@given(problems(max_side=24), st.booleans(), st.booleans(), st.booleans(), st.booleans())
def test_adaptive_switches_keep_paths_legal_and_safe(problem, sw, hp, ac, sf):
    occ, s, g = problem
    params = AdaptiveAStarParams(stage_weight=sw, heading_penalty=hp, adaptive_connectivity=ac, safety_filter=sf)
    r = plan(GridMap(occ), s, g, planner="adaptive", params=params)
    if r.success:
        check_path(occ, r, s, g, False, knights_allowed=ac)
        if sf:
            assert_eq7_holds(occ, r.path_cells.tolist(), 1.0)
        tr = r.trace
        assert set(tr.connectivity.tolist()) <= ({5, 8, 13, 16} if ac else {8})
    if not ac and not sf:  # full 8-neighbourhood, best-first: finds a path whenever one exists
        assert r.success == math.isfinite(oracle_length(occ, s, g, RING, False))
