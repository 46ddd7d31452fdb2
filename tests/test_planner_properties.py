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

from spraypath.core.grid import GridMap
from spraypath.core.planners import PLANNERS, AdaptiveAStarParams, AStarParams, plan
from spraypath.core.planners.adaptive_astar import safety_violations
from spraypath.core.planners.graph import grid_graph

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
    st.sampled_from(sorted(PLANNERS) + ["adaptive-pruned"]),
    st.booleans(),
    st.sampled_from([0.5, 1.0, 1.2]),
)
def test_every_planner_path_is_legal_and_failures_explained(problem, name, corner_cutting, threshold):
    occ, s, g = problem
    grid = GridMap(occ)
    pruned = name == "adaptive-pruned"
    if name.startswith("adaptive"):
        name = "adaptive"
        params = AdaptiveAStarParams(corner_cutting=corner_cutting, safety_threshold_cells=threshold, complete=not pruned)
    else:
        params = AStarParams(corner_cutting=corner_cutting)
    r = plan(grid, s, g, planner=name, params=params)
    reachable = math.isfinite(oracle_length(occ, s, g, RING, corner_cutting))
    if r.success:
        assert reachable
        check_path(occ, r, s, g, corner_cutting, knights_allowed=name in ("adaptive", "fixed13", "fixed16"))
        if name == "adaptive" and r.trace.released_safety == 0:
            assert_eq7_holds(occ, r.path_cells.tolist(), threshold)
    elif reachable:
        # scipy finds a path and the planner does not: only the paper's pruned searches may, and say why
        assert pruned or name in ("fixed5", "fixed13"), f"{name} missed a path: {r.reason}"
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
        if sf and r.trace.released_safety == 0:
            assert_eq7_holds(occ, r.path_cells.tolist(), 1.0)
        tr = r.trace
        assert set(tr.connectivity.tolist()) <= ({5, 8, 13, 16} if ac else {8})
    # complete search: finds a path whenever one exists, whatever terms are on
    assert r.success == math.isfinite(oracle_length(occ, s, g, RING, False))


def eq7_graph(occ: np.ndarray, start, goal, threshold: float, inclusive: bool) -> sparse.csr_matrix:
    """The moves adaptive A* may take without relaxing Eq 7, written out from the paper's rules: from
    a cell with a clear inner ring the 8 ring moves; from a cell with an obstacle there the 16 moves
    minus those passing an inner-ring obstacle closer than ``threshold`` (``inclusive``: or exactly
    at it, moves out of the start and into the goal exempt). All of them legal."""
    h, w = occ.shape
    rows, cols = [], []
    for y in range(h):
        for x in range(w):
            obstacles = [(cx, cy) for cx, cy in RING if not free(occ, x + cx, y + cy)]
            for dx, dy in (RING + KNIGHTS) if obstacles else RING:
                if not legal(occ, (x, y), (x + dx, y + dy), False):
                    continue
                exempt = inclusive and ((x, y) == tuple(start) or (x + dx, y + dy) == tuple(goal))
                if not exempt:
                    ds = []
                    for cx, cy in obstacles:
                        t = max(0.0, min(1.0, (cx * dx + cy * dy) / (dx * dx + dy * dy)))
                        ds.append(math.hypot(cx - t * dx, cy - t * dy))
                    if any((d <= threshold + 1e-9) if inclusive else (d < threshold - 1e-9) for d in ds):
                        continue
                rows.append(y * w + x)
                cols.append((y + dy) * w + x + dx)
    return sparse.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(h * w, h * w))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(problems(max_side=20), st.sampled_from(["strict", "inclusive"]), st.sampled_from([1.0, 1.2]))
def test_adaptive_succeeds_iff_scipy_finds_a_path(problem, eq7, threshold):
    """Completeness: adaptive A* (defaults, either Eq 7 mode) finds a path iff scipy's Dijkstra on the
    8-connected graph does; and it relaxes Eq 7 only when no path keeps to Eq 7 (scipy on that graph)."""
    occ, s, g = problem
    grid = GridMap(occ)
    r = plan(grid, s, g, planner="adaptive", params=AdaptiveAStarParams(eq7=eq7, safety_threshold_cells=threshold))
    w = occ.shape[1]
    reachable = math.isfinite(oracle_length(occ, s, g, RING, False))
    assert r.success == reachable, r.reason
    if not reachable:
        assert "no 8-connected path" in r.reason
        return
    check_path(occ, r, s, g, False, knights_allowed=True)
    safe = math.isfinite(dijkstra(eq7_graph(occ, s, g, threshold, eq7 == "inclusive"), indices=s[1] * w + s[0])[g[1] * w + g[0]])
    assert (r.trace.released_safety == 0) == safe, "Eq 7 is relaxed exactly when no Eq 7-safe path exists"
    if safe:
        assert not safety_violations(grid, r.path_cells, threshold, eq7=eq7)
    pruned = plan(grid, s, g, planner="adaptive", params=AdaptiveAStarParams(eq7=eq7, safety_threshold_cells=threshold, complete=False))
    released = r.trace.released_pattern + r.trace.released_safety
    assert pruned.success == (released == 0), "a release happens exactly where the paper's pruned search fails"
    if pruned.success:
        np.testing.assert_array_equal(pruned.path_cells, r.path_cells)
