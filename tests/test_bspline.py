"""Cubic B-spline smoothing (Eq 8-10): curvature on known curves, and the clearance guarantee
(robot radius + margin, or never closer than the polyline it replaces) checked against an
independent rebuild of the spline on MovingAI, random and ROS maps."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import ndimage
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.interpolate import BSpline

from spraypath.core import GridMap, load_map, random_map
from spraypath.core.planners import plan
from spraypath.core.safety import BSplineParams, smooth_bspline


def _grid(w: int, h: int, obstacles, resolution: float = 1.0) -> GridMap:
    occ = np.zeros((h, w), bool)
    for x, y in obstacles:
        occ[y, x] = True
    return GridMap(occ, resolution=resolution)


def far_apart_free_cells(grid: GridMap) -> tuple[tuple[int, int], tuple[int, int]]:
    """Two far-apart cells of the largest 4-connected free region (double sweep from its centroid)."""
    lab, n = ndimage.label(grid.known_free)
    big = int(np.argmax(np.bincount(lab.ravel())[1:]) + 1)
    ys, xs = np.nonzero(lab == big)
    a = int(np.argmax(np.hypot(xs - xs.mean(), ys - ys.mean())))
    b = int(np.argmax(np.hypot(xs - xs[a], ys - ys[a])))
    return (int(xs[a]), int(ys[a])), (int(xs[b]), int(ys[b]))


def _rebuild(sr) -> tuple[BSpline, np.ndarray]:
    """The final spline from its control points, with our own clamped uniform knots, and the node
    index each control point stands for (repeats share a node)."""
    c = sr.control_points_m
    m = len(c)
    t = np.concatenate([np.zeros(4), np.arange(1, m - 3) / (m - 3), np.ones(4)])
    new = np.ones(m, bool)
    new[1:] = np.any(np.diff(c, axis=0) != 0, axis=1)
    return BSpline(t, c, 3), np.cumsum(new) - 1


def _polyline_min(grid: GridMap, pts: np.ndarray, step_m: float) -> float:
    """Oracle: clearance of a polyline by dense sampling (an upper bound on the exact minimum)."""
    out = math.inf
    for a, b in zip(pts[:-1], pts[1:]):
        k = max(2, int(math.ceil(np.hypot(*(b - a)) / step_m)) + 1)
        s = a + np.linspace(0, 1, k)[:, None] * (b - a)
        out = min(out, float(np.min(grid.clearance_at(s))))
    return out


def check_guarantee(grid: GridMap, sr, params: BSplineParams) -> None:
    """Every span keeps min(bound, clearance of the polyline it stands for), on dense samples."""
    spline, node = _rebuild(sr)
    nodes = sr.control_points_m[np.r_[0, np.nonzero(np.diff(node))[0] + 1]]
    res = grid.resolution
    step = 0.05 * res
    slack = 0.5 * params.check_step_cells * res + step  # Lipschitz between the checker's samples + ours
    m = len(sr.control_points_m)
    edge_min = [_polyline_min(grid, nodes[j : j + 2], 0.01 * res) for j in range(len(nodes) - 1)]
    for i in range(m - 3):
        lo, hi = node[i], node[i + 3]
        req = min(params.bound_m, min(edge_min[lo:hi]))
        u0, u1 = i / (m - 3), (i + 1) / (m - 3)
        length = np.hypot(*np.diff(sr.control_points_m[i : i + 4], axis=0).T).sum()
        u = np.linspace(u0, u1, max(3, int(math.ceil(length / step)) + 1))
        c = grid.clearance_at(spline(u))
        assert c.min() >= req - slack, (i, float(c.min()), req)
    # Global form, and consistency with the reported figures.
    assert sr.min_clearance_m >= min(params.bound_m, sr.polyline_min_clearance_m) - slack
    assert sr.meets_bound == (sr.min_clearance_m >= params.bound_m - 1e-9)
    assert np.allclose(sr.points_m[0], nodes[0]) and np.allclose(sr.points_m[-1], nodes[-1])


# ------------------------------------------------------------------ curvature and geometry


def test_points_on_a_circle_give_curvature_one_over_r():
    r = 7.5
    th = np.linspace(0.0, 1.5 * np.pi, 300)
    pts = np.stack([20 + r * np.cos(th), 20 + r * np.sin(th)], axis=1)
    g = GridMap(np.zeros((40, 40), bool), resolution=1.0)
    sr = smooth_bspline(pts, g, params=BSplineParams(robot_radius_m=0.0, margin_m=0.0, spacing_m=0.2))
    k = sr.curvature_1pm[20:-20]  # away from the clamped ends
    assert np.allclose(k, 1.0 / r, rtol=0.01)  # counter-clockwise: positive
    assert sr.length_m == pytest.approx(1.5 * np.pi * r, rel=0.01)
    # Clockwise the sign flips; scaling the map scales the curvature.
    sr2 = smooth_bspline(pts[::-1] * 2.0, GridMap(np.zeros((80, 80), bool)), params=BSplineParams(spacing_m=0.4))
    assert np.allclose(sr2.curvature_1pm[20:-20], -1.0 / (2 * r), rtol=0.01)


def test_straight_path_stays_straight():
    g = _grid(30, 10, [(0, 0)])
    path = np.array([[x, 5] for x in range(2, 28)])
    sr = smooth_bspline(path, g, params=BSplineParams(spacing_m=0.25))
    assert np.allclose(sr.points_m[:, 1], 5.5)
    assert np.allclose(sr.heading_rad, 0.0)
    assert np.nanmax(np.abs(sr.curvature_1pm)) < 1e-9 and sr.max_heading_change_deg < 1e-6
    d = np.hypot(*np.diff(sr.points_m, axis=0).T)
    assert np.allclose(d, 0.25, rtol=0.02)
    assert sr.length_m == pytest.approx(25.0)
    assert (sr.multiplicity == 1).all() and sr.iterations == 1


def test_spacing_is_respected_and_ends_are_the_path_ends():
    g = _grid(20, 20, [(10, 10)])
    path = np.array([[2, 2], [3, 3], [4, 4], [5, 4], [6, 4], [7, 5], [8, 6], [8, 7], [8, 8]])
    sr = smooth_bspline(path, g, params=BSplineParams(spacing_m=0.1))
    d = np.hypot(*np.diff(sr.points_m, axis=0).T)
    assert d.max() < 0.105 and d.min() > 0.09
    assert np.allclose(sr.points_m[0], g.cell_to_grid_m([2, 2])) and np.allclose(sr.points_m[-1], g.cell_to_grid_m([8, 8]))
    assert len(sr.heading_rad) == len(sr.curvature_1pm) == len(sr.points_m)


# ------------------------------------------------------------------ the clearance fix


def test_plain_spline_cutting_a_corner_is_fixed_locally():
    # East along y = 2, then north along x = 6, with an obstacle inside the corner at (5, 3): the
    # polyline keeps exactly 0.5 m there; the plain spline cuts the corner to ~0.47 m.
    g = _grid(12, 12, [(5, 3)])
    path = np.array([[x, 2] for x in range(0, 7)] + [[6, y] for y in range(3, 10)])
    params = BSplineParams()  # 0.4 + 0.1 = 0.5 m
    c = g.cell_to_grid_m(path)
    m = len(c)
    t = np.concatenate([np.zeros(4), np.arange(1, m - 3) / (m - 3), np.ones(4)])
    plain = BSpline(t, c, 3)(np.linspace(0, 1, 4000))
    assert g.clearance_at(plain).min() < params.bound_m - 0.02  # the problem is real
    sr = smooth_bspline(path, g, params=params)
    assert sr.meets_bound and sr.min_clearance_m >= params.bound_m - 1e-9
    assert sr.iterations >= 2
    fb = sr.fallback_nodes
    assert 0 < len(fb) <= 5 and set(fb.tolist()) <= set(range(3, 10))  # only around the corner
    check_guarantee(g, sr, params)


def test_polyline_closer_than_the_bound_is_never_undercut():
    # At 0.1 m/cell the bound 0.5 m is 5 cells: the grid path itself is closer than that.
    g = random_map(40, 0.15, seed=5, resolution=0.1)
    start, goal = far_apart_free_cells(g)
    res = plan(g, start, goal, planner="traditional")
    params = BSplineParams()
    sr = smooth_bspline(res.path_cells, g, params=params)
    assert sr.polyline_min_clearance_m < params.bound_m and not sr.meets_bound
    assert sr.min_clearance_m >= sr.polyline_min_clearance_m - 0.5 * params.check_step_cells * g.resolution
    check_guarantee(g, sr, params)


def test_metres_and_cells_give_the_same_curve():
    g = random_map(30, 0.1, seed=2, resolution=0.5)
    res = plan(g, (3, 3), (28, 28), planner="traditional")
    a = smooth_bspline(res.path_cells, g)
    b = smooth_bspline(res.path_m, g)
    c = smooth_bspline(res.path_cells.astype(float), g, units="cells")
    assert np.allclose(a.points_m, b.points_m) and np.allclose(a.points_m, c.points_m)


def test_short_paths():
    g = _grid(10, 10, [(9, 9)])
    one = smooth_bspline(np.array([[3, 3]]), g)
    assert one.points_m.shape == (1, 2) and one.length_m == 0.0
    two = smooth_bspline(np.array([[1, 1], [2, 2]]), g, params=BSplineParams(spacing_m=0.1))
    assert np.allclose(np.diff(two.points_m[:, 0]), np.diff(two.points_m[:, 1]))  # on the diagonal
    assert two.length_m == pytest.approx(math.sqrt(2))
    three = smooth_bspline(np.array([[1, 1], [2, 1], [3, 2]]), g)
    assert three.multiplicity.shape == (3,)
    dup = smooth_bspline(np.array([[1, 1], [1, 1], [2, 1], [3, 1], [4, 1]]), g)
    assert dup.multiplicity.shape == (5,)


@pytest.mark.parametrize(
    "path, match",
    [
        (np.zeros((0, 2)), "empty"),
        (np.array([[0.5, np.nan], [1.0, 1.0]]), "finite"),
        (np.array([1.0, 2.0]), r"\(N, 2\)"),
        (np.array([[0, 0], [50, 0]]), "off the map"),
    ],
)
def test_bad_paths_raise(path, match):
    with pytest.raises(ValueError, match=match):
        smooth_bspline(path, _grid(10, 10, [(9, 9)]))


@pytest.mark.parametrize(
    "field, bad",
    [
        ("spacing_m", 0.0), ("spacing_m", -1.0), ("spacing_m", math.nan),
        ("robot_radius_m", -0.1), ("robot_radius_m", math.nan), ("robot_radius_m", math.inf),
        ("margin_m", -0.01), ("degree", 2), ("degree", 5),
        ("check_step_cells", 0.0), ("check_step_cells", 2.0), ("check_step_cells", math.nan),
        ("max_iterations", 0), ("max_iterations", 1.5),
    ],
)
def test_bad_params_raise_naming_the_field(field, bad):
    with pytest.raises(ValueError, match=field):
        BSplineParams(**{field: bad})


# ------------------------------------------------------------------ benchmark maps


MOVINGAI_MAPS = ["arena.map", "random-64-64-20.map", "room-64-64-8.map", "maze-128-128-2.map", "lak303d.map"]


@pytest.mark.parametrize("name", MOVINGAI_MAPS)
def test_guarantee_on_movingai_maps(movingai_dir, name):
    g = load_map(movingai_dir / name)
    start, goal = far_apart_free_cells(g)
    res = plan(g, start, goal, planner="traditional")
    assert res.success
    params = BSplineParams()
    sr = smooth_bspline(res.path_cells, g, params=params)
    check_guarantee(g, sr, params)


@pytest.mark.parametrize("seed, density", [(1, 0.1), (2, 0.2)])
def test_guarantee_on_random_maps(seed, density):
    g = random_map(100, density, seed=seed)
    res = plan(g, (3, 3), (95, 95), planner="adaptive")
    assert res.success
    params = BSplineParams(robot_radius_m=0.3, margin_m=0.1)
    sr = smooth_bspline(res.path_cells, g, params=params)
    check_guarantee(g, sr, params)


@pytest.mark.parametrize("name", ["tb3_sandbox.yaml", "depot.yaml"])
def test_guarantee_on_ros_maps(ros_maps_dir, name):
    g = load_map(ros_maps_dir / name)
    start, goal = far_apart_free_cells(g)
    res = plan(g, start, goal, planner="traditional")
    assert res.success
    params = BSplineParams(robot_radius_m=0.2, margin_m=0.05)
    sr = smooth_bspline(res.path_cells, g, params=params)
    check_guarantee(g, sr, params)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(4, 40))
def test_reused_spans_equal_a_fresh_evaluation(seed, n):
    """The check loop reuses the samples and clearance of interior spans whose four control vertices
    did not change; after raising multiplicities they equal a fresh evaluation of the new curve."""
    from spraypath.core.safety.bspline import _checked_samples, _clamped_uniform_knots, _clearance_capped_m, _samples_per_span

    rng = np.random.default_rng(seed)
    g = random_map(30, 0.1, seed=seed % 7)
    nodes = rng.uniform(0.5, 28.5, size=(n, 2)) * g.resolution
    mult = np.ones(n, np.int64)
    prev = None
    for _ in range(3):
        vidx = np.repeat(np.arange(n), mult)
        ctrl = nodes[vidx]
        t = _clamped_uniform_knots(len(ctrl))
        spline = BSpline(t, ctrl, 3, extrapolate=False)
        u, span = _samples_per_span(ctrl, t, 0.1 * g.resolution)
        xy, clear, prev = _checked_samples(spline, u, span, vidx, prev, g, 2.0)
        assert np.allclose(xy, spline(u), rtol=0, atol=1e-9)
        assert np.allclose(clear, _clearance_capped_m(g, spline(u), 2.0), rtol=0, atol=1e-9)
        raise_at = rng.choice(n, size=min(n, 3), replace=False)
        mult[raise_at] = np.minimum(mult[raise_at] + 1, 3)


def test_workers_do_not_change_the_curve():
    """The clearance checks split over two threads (enough samples) give the one-thread result."""
    g = random_map(60, 0.1, seed=3)
    pr = plan(g, (2, 2), (57, 57), planner="traditional")
    one = smooth_bspline(pr.path_cells, g, params=BSplineParams(check_step_cells=0.01), workers=1)
    two = smooth_bspline(pr.path_cells, g, params=BSplineParams(check_step_cells=0.01), workers=2)
    assert np.array_equal(one.points_m, two.points_m) and one.min_clearance_m == two.min_clearance_m
    assert np.array_equal(one.multiplicity, two.multiplicity) and one.iterations == two.iterations
    with pytest.raises(ValueError, match="workers must be an int >= 1"):
        smooth_bspline(pr.path_cells, g, workers=0)


def test_split_check_does_not_wait_for_a_helper_that_never_runs():
    """The two-thread clearance check takes chunks from a shared counter: with the pool's thread
    busy elsewhere (cores shared), this thread checks every chunk and returns without waiting for
    it, with the values of the one-thread check bit for bit."""
    import threading

    from spraypath.core.safety.bspline import _SPLIT_MIN, _evaluate_checked
    from spraypath.core.threads import kept_pool

    g = random_map(60, 0.1, seed=3)
    ctrl = np.column_stack([np.linspace(1, 58, 40), 30 + 10 * np.sin(np.linspace(0, 6, 40))]) * g.resolution
    t = np.concatenate([[0, 0, 0], np.linspace(0, 1, len(ctrl) - 2), [1, 1, 1]])
    spline = BSpline(t, ctrl, 3)
    u = np.linspace(0, 1, 3 * _SPLIT_MIN + 17)
    one = _evaluate_checked(spline, u, g, 2.0, workers=1)
    two = _evaluate_checked(spline, u, g, 2.0, workers=2)
    release = threading.Event()
    blocker = kept_pool(1).submit(release.wait, 60.0)  # the helper thread is taken
    try:
        busy = _evaluate_checked(spline, u, g, 2.0, workers=2)
        assert not blocker.done()  # returned while the helper was still blocked
    finally:
        release.set()
        blocker.result()
    for got in (two, busy):
        assert np.array_equal(got[0], one[0]) and np.array_equal(got[1], one[1])


@settings(deadline=None, max_examples=60)
@given(seed=st.integers(0, 10_000), n=st.integers(4, 14), triple=st.booleans())
def test_check_samples_are_at_most_one_step_apart_along_the_curve(seed, n, triple):
    """The guarantee's Lipschitz slack needs consecutive check samples no farther than
    ``check_step_cells`` apart in arc length, on every span: the clamped end spans too, where the
    curve moves up to three times faster than on an interior span of the same control polygon."""
    from spraypath.core.safety.bspline import _clamped_uniform_knots, _samples_per_span

    rng = np.random.default_rng(seed)
    scale = rng.choice([0.05, 1.0, 3.0], size=(n, 1))
    nodes = np.cumsum(rng.normal(size=(n, 2)) * scale, axis=0)
    mult = np.ones(n, np.int64)
    if triple:  # kept corners: repeated control points (zero-length control polygon edges)
        mult[rng.choice(n, size=n // 3, replace=False)] = 3
    ctrl = nodes[np.repeat(np.arange(n), mult)]
    t = _clamped_uniform_knots(len(ctrl))
    spline = BSpline(t, ctrl, 3)
    step = 0.1
    u, span = _samples_per_span(ctrl, t, step)
    assert u[0] == 0.0 and u[-1] == 1.0 and np.all(np.diff(u) > 0)
    fine = np.linspace(0.0, 1.0, 41)  # arc length between consecutive samples, by fine chords
    uu = u[:-1, None] + (u[1:] - u[:-1])[:, None] * fine[None, :]
    xy = spline(uu.ravel()).reshape(len(u) - 1, len(fine), 2)
    arc = np.hypot(*np.diff(xy, axis=1).transpose(2, 0, 1)).sum(axis=1)
    assert arc.max() <= step * (1 + 1e-9)
