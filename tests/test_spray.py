"""Spray coverage (core.spray) against independent geometry: exact segment/square tests, analytic
shadows, a straight corridor, monotonicity in reach, and the spray plan's own promises."""

from __future__ import annotations

import math

import numpy as np
import pytest

from spraypath.core.grid import GridMap
from spraypath.core.spray import (SprayParams, coverage_from_poses, poses_along, rib_cells, spray_coverage, spray_plan,
                        standoff_pass)
from spraypath.core.spray import _kernel


# ----------------------------------------------------------------------------- independent oracles
def seg_hits_squares(a, b, squares, *, t_max=1.0):
    """True where the closed segment a + t (b - a), t in [0, t_max], meets the closed unit squares
    with lower-left corners ``squares`` ``(K, 2)`` (Liang-Barsky, vectorised)."""
    a = np.asarray(a, float)
    d = np.asarray(b, float) - a
    lo = np.full(len(squares), 0.0)
    hi = np.full(len(squares), t_max)
    ok = np.ones(len(squares), bool)
    for k in range(2):
        s0 = squares[:, k].astype(float)
        s1 = s0 + 1.0
        if abs(d[k]) < 1e-15:
            ok &= (a[k] >= s0) & (a[k] <= s1)
            continue
        t0 = (s0 - a[k]) / d[k]
        t1 = (s1 - a[k]) / d[k]
        lo = np.maximum(lo, np.minimum(t0, t1))
        hi = np.minimum(hi, np.maximum(t0, t1))
    return ok & (lo <= hi)


def entry_t(a, b, cell):
    """Segment parameter at which a -> b enters the closed unit square of ``cell``."""
    d = np.asarray(b, float) - np.asarray(a, float)
    lo = 0.0
    for k in range(2):
        if abs(d[k]) < 1e-15:
            continue
        t0 = (cell[k] - a[k]) / d[k]
        t1 = (cell[k] + 1 - a[k]) / d[k]
        lo = max(lo, min(t0, t1))
    return lo


def corridor(width_cells=10, length_cells=60, wall=5, res=0.1):
    h = width_cells + 2 * wall
    occ = np.zeros((h, length_cells), bool)
    occ[:wall] = True
    occ[wall + width_cells:] = True
    return GridMap(occ, resolution=res, name="corridor")


FLAT = dict(boom_forward_m=0.0, boom_lateral_m=0.0)


# ----------------------------------------------------------------------------- the line-of-sight walk
def test_los_walk_matches_exact_segment_square_test():
    rng = np.random.default_rng(4)
    occ = rng.random((40, 50)) < 0.12
    squares = np.argwhere(occ)[:, ::-1]  # [x, y]
    occ8 = occ.view(np.uint8)
    agree = 0
    for _ in range(3000):
        a = rng.uniform([0, 0], [50, 40])
        b = rng.uniform([0, 0], [50, 40])
        if occ[int(a[1]), int(a[0])] or occ[int(b[1]), int(b[0])]:
            continue
        walk = _kernel.los_entry(occ8, a[0], a[1], b[0], b[1], -1, -1) >= 0
        exact = not seg_hits_squares(a, b, squares).any()
        assert walk == exact, (a, b)
        agree += 1
    assert agree > 1000


def test_los_entry_to_a_target_cell_is_the_exact_entry_point():
    rng = np.random.default_rng(5)
    occ = rng.random((30, 30)) < 0.15
    squares = np.argwhere(occ)[:, ::-1]
    occ8 = occ.view(np.uint8)
    seen = 0
    for _ in range(2000):
        a = rng.uniform([0, 0], [30, 30])
        if occ[int(a[1]), int(a[0])]:
            continue
        tx, ty = squares[rng.integers(len(squares))]
        b = (tx + 0.5, ty + 0.5)
        t = _kernel.los_entry(occ8, a[0], a[1], b[0], b[1], int(tx), int(ty))
        te = entry_t(a, b, (tx, ty))
        others = squares[~((squares[:, 0] == tx) & (squares[:, 1] == ty))]
        blocked = seg_hits_squares(a, b, others, t_max=te).any()
        if t >= 0:
            seen += 1
            assert t == pytest.approx(te, abs=1e-9)
        assert (t >= 0) == (not blocked), (a, (tx, ty))
    assert seen > 100


# ----------------------------------------------------------------------------- geometry
def test_straight_corridor_with_reach_at_least_its_width_covers_both_ribs():
    g = corridor(width_cells=10)  # 1.0 m wide, walls below y = 0.5 m and above y = 1.5 m
    w = 1.0
    path = np.array([[0.0 + 1e-6, 1.0], [6.0 - 1e-6, 1.0]])
    p = SprayParams(reach_m=(0.0, w), max_incidence_deg=45.0, **FLAT)
    cov = spray_coverage(g, path, params=p)
    ribs = rib_cells(g)
    assert len(cov.surfaces.cells) == len(ribs) == 120  # both ribs, 60 cells each
    assert cov.coverage == 1.0
    assert cov.area_coverage == 1.0
    assert cov.wall_length_m == pytest.approx(2 * 6.0)
    assert cov.uncovered == []
    # no jet is shorter than half the width; the best stand-off leans toward the 1.0-1.5 m range
    assert np.nanmin(cov.best_standoff_m) >= 0.5 - 1e-9
    assert np.nanmax(cov.best_standoff_m) <= w + 1e-9


def test_reach_below_the_standoff_gives_nothing():
    g = corridor(width_cells=10)
    path = np.array([[0.0 + 1e-6, 1.0], [6.0 - 1e-6, 1.0]])
    # the nozzle is 0.5 m from both ribs everywhere (horizontal jets at each band's height)
    none = spray_coverage(g, path, params=SprayParams(reach_m=(0.0, 0.49), **FLAT))
    assert none.coverage == 0.0 and none.area_coverage == 0.0 and len(none.pair_pose) == 0
    assert len(spray_plan(none).stations) == 0
    some = spray_coverage(g, path, params=SprayParams(reach_m=(0.0, 0.51), **FLAT))
    assert some.coverage > 0.9


def test_pillar_hides_exactly_its_analytic_shadow():
    res = 0.1
    occ = np.zeros((60, 80), bool)
    occ[50:] = True  # far wall: face on y = 50 (grid corner coordinates)
    occ[20:25, 30:35] = True  # pillar [30, 35] x [20, 25]
    g = GridMap(occ, resolution=res)
    n = np.array([31.37, 3.71])  # nozzle (grid corner coordinates); world = n * res
    pose = np.array([[n[0] * res, n[1] * res, 0.0]])
    p = SprayParams(reach_m=(0.0, 100.0), max_incidence_deg=90.0, good_incidence_deg=10.0, rib_bands=1,
                    scope_m=50.0, **FLAT)
    cov = coverage_from_poses(g, pose, params=p)
    cells = cov.surfaces.cells
    far = cells[:, 1] == 50
    assert far.sum() == 80
    corners = np.array([[30, 20], [35, 20], [30, 25], [35, 25]], float)
    xs = n[0] + (corners[:, 0] - n[0]) * (50 - n[1]) / (corners[:, 1] - n[1])
    lo, hi = xs.min(), xs.max()
    entry_x = cells[far, 0] + 0.5  # the jet is aimed at the middle of each cell's face on y = 50
    expect = (entry_x < lo) | (entry_x > hi)
    got = cov.covered[far, 0]
    assert (~expect).sum() >= 5  # the shadow is several cells wide
    np.testing.assert_array_equal(got, expect)


def test_coverage_never_falls_when_reach_grows(tunnel7_path):
    g, path = tunnel7_path
    prev = None
    for r in (1.0, 1.8, 2.6, 3.5, 5.0):
        cov = spray_coverage(g, path, params=SprayParams(reach_m=(0.5, r)))
        if prev is not None:
            assert not (prev.covered & ~cov.covered).any()  # the covered set only grows
            assert cov.coverage >= prev.coverage and cov.area_coverage >= prev.area_coverage
        prev = cov
    assert prev.coverage > 0.5


@pytest.fixture(scope="module")
def tunnel7_path():
    from spraypath.core import load_map, run_pipeline

    g = load_map("tunnel:7")
    pr = run_pipeline(g, g.meta["start"], g.meta["goal"])
    return g, np.asarray(pr.smoothed_m)


def test_every_sprayed_element_has_a_clear_ray_from_its_station_within_reach(tunnel7_path):
    g, path = tunnel7_path
    p = SprayParams()
    cov = spray_coverage(g, path, params=p)
    plan = spray_plan(cov)
    squares = np.argwhere(g.occupancy)[:, ::-1]
    B = cov.surfaces.n_bands
    s_mid = sum(p.standoff_m) / 2
    assigned = np.zeros(cov.covered.size, bool)
    checked = 0
    for st in plan.stations:
        n = (g.world_to_grid(cov.nozzle_m[st.pose_index]) + 0.5)
        for e in st.elements:
            r, b = divmod(int(e), B)
            band = cov.surfaces.bands[b]
            cell = cov.surfaces.cells[r]
            assigned[e] = True
            face = cov.surfaces.face_grid[r] + 0.5
            if band.kind == "rib":
                c = face - 1e-7 * cov.surfaces.normal_grid[r]
                te = entry_t(n, c, cell)
                target = n + te * (c - n)
                others = squares[~((squares[:, 0] == cell[0]) & (squares[:, 1] == cell[1]))]
                assert not seg_hits_squares(n, c, others, t_max=te).any()
            else:
                target = face + band.inward_m / g.resolution * cov.surfaces.roof_normal_grid[r]
                assert not seg_hits_squares(n, target, squares).any()
            z = min(max(band.z_m + s_mid * band.normal_z, p.nozzle_lift_m[0]), p.nozzle_lift_m[1])
            d = math.sqrt(float(((target - n) ** 2).sum()) * g.resolution**2 + (band.z_m - z) ** 2)
            assert p.reach_m[0] - 1e-9 <= d <= p.reach_m[1] + 1e-9
            checked += 1
    assert checked > 500
    # the plan sprays every element the path reaches, each from one station
    np.testing.assert_array_equal(assigned, cov.covered.ravel())


def test_plan_order_bound_time_and_material(tunnel7_path):
    g, path = tunnel7_path
    p = SprayParams()
    cov = spray_coverage(g, path, params=p)
    plan = spray_plan(cov)
    s = [st.s_m for st in plan.stations]
    assert s == sorted(s)
    assert 1 <= plan.lower_bound <= len(plan.stations)
    area = sum(st.area_m2 for st in plan.stations)
    assert area == pytest.approx(cov.covered_area_m2)
    assert plan.spray_s == pytest.approx(area / p.spray_rate_m2pmin * 60)
    assert plan.drive_s == pytest.approx(cov.path_length_m / p.drive_speed_mps)
    assert plan.time_s == pytest.approx(plan.drive_s + plan.spray_s + len(plan.stations) * p.station_setup_s)
    assert plan.material_m3 == pytest.approx(area * p.layer_thickness_m / (1 - p.rebound_fraction))
    # greedy never needs more stations than poses that spray anything, and a single pose covers its own set
    assert len(plan.stations) <= len(np.unique(cov.pair_pose))


def test_uncovered_polylines_are_the_uncovered_rib_in_metres(tunnel7_path):
    g, path = tunnel7_path
    cov = spray_coverage(g, path)
    pts = np.vstack(cov.uncovered)
    miss = cov.surfaces.cells[~cov.length_covered_cells]
    assert len(pts) == len(miss)
    got = {tuple(c) for c in g.world_to_cell(pts).tolist()}
    assert got == {tuple(c) for c in miss.tolist()}
    for poly in cov.uncovered:  # consecutive points are neighbouring cells
        if len(poly) > 1:
            assert np.hypot(*np.diff(poly, axis=0).T).max() <= math.sqrt(2) * g.resolution + 1e-9


def test_scope_excludes_the_far_side_of_a_pillar():
    occ = np.zeros((40, 40), bool)
    occ[18:22, 1:39] = True  # a long pillar; the path below it
    g = GridMap(occ, resolution=0.1)
    path = np.array([[1.5, 1.0], [2.5, 1.0]])
    # the pillar's far side is ~1.15 m away in a straight line, >= 2 m around the pillar
    cov = spray_coverage(g, path, params=SprayParams(scope_m=1.5))
    ys = cov.surfaces.cells[:, 1]
    assert (ys == 18).any() and not (ys == 21).any()


def test_standoff_pass_keeps_the_best_standoff_better_than_transit(tunnel7_path):
    g, path = tunnel7_path
    res = standoff_pass(g, path)
    assert res.offset_m == pytest.approx(1.25)
    s_lo, s_hi = res.spray.params.standoff_m

    def err(c):
        d = c.best_standoff_m[c.covered]
        return np.mean(np.maximum(s_lo - d, 0) + np.maximum(d - s_hi, 0))

    assert res.spray.good_area_fraction > res.transit.good_area_fraction
    assert err(res.spray) < err(res.transit)
    assert res.spray.coverage >= res.transit.coverage
    # the pass is in configuration space wherever the transit path is
    dense, _ = poses_along(path, g.resolution / 8)
    assert res.min_clearance_m >= min(0.5, float(np.min(g.clearance_at(dense[:, :2])))) - 1e-3


@pytest.mark.parametrize("kw", [dict(reach_m=(2.0, 1.0)), dict(reach_m=(0.0, 0.0)), dict(standoff_m=(1.0,)),
                                dict(max_incidence_deg=0.0), dict(max_incidence_deg=95.0), dict(rib_bands=0),
                                dict(good_incidence_deg=50.0), dict(spray_rate_m2pmin=0.0),
                                dict(layer_thickness_m=float("nan")), dict(pose_step_m=-1.0)])
def test_params_refuse_bad_values_naming_the_field(kw):
    with pytest.raises(ValueError, match=next(iter(kw))):
        SprayParams(**kw)


def test_poses_follow_the_path():
    poses, s = poses_along(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]), 0.25)
    assert s[-1] == pytest.approx(2.0) and len(poses) == 9
    assert poses[0, 2] == pytest.approx(0.0) and poses[-1, 2] == pytest.approx(math.pi / 2)


def test_ros_map_coverage_runs_at_5cm(ros_maps_dir):
    from spraypath.core import load_map
    from spraypath.core.planners import plan

    yamls = sorted(ros_maps_dir.rglob("*.yaml"))
    if not yamls:
        pytest.skip("no ROS maps")
    g = load_map(str(yamls[0]))
    free = np.argwhere(g.clearance_m > 0.6)
    assert len(free) > 10
    rng = np.random.default_rng(0)
    for _ in range(20):
        a, b = free[rng.choice(len(free), 2, replace=False)]
        pr = plan(g, (int(a[1]), int(a[0])), (int(b[1]), int(b[0])))
        if pr.success and pr.metrics.length_m > 5:
            break
    assert pr.success
    cov = spray_coverage(g, pr.path_m)
    assert 0.0 < cov.coverage <= 1.0 and cov.wall_length_m > 0
    assert not (cov.covered & ~cov.covered).any()


def test_timeline_sprays_every_station_target_once_and_ends_at_the_plan_time(tunnel7_path):
    from spraypath.core.spray import spray_timeline

    g, path = tunnel7_path
    cov = spray_coverage(g, path)
    plan = spray_plan(cov)
    tl = spray_timeline(cov, plan)
    want = np.sort(np.concatenate([st.elements for st in plan.stations]))
    np.testing.assert_array_equal(np.sort(tl.order), want)
    assert tl.total_s == pytest.approx(plan.time_s)
    t = [f.time_s for f in tl.frames]
    d = [f.done for f in tl.frames]
    assert t == sorted(t) and d == sorted(d) and d[-1] == len(want)
    # bands fill from the floor up at every station
    B = cov.surfaces.n_bands
    for st in plan.stations:
        pos = np.isin(tl.order, st.elements)
        b = tl.order[pos] % B
        assert list(b) == sorted(b)


def test_origin_yaw_changes_only_the_output_frame():
    from spraypath.core.spray import spray_report

    occ = corridor(width_cells=10).occupancy
    g0 = GridMap(occ, resolution=0.1, origin=(2.0, -1.0))
    g1 = GridMap(occ, resolution=0.1, origin=(2.0, -1.0), yaw_rad=0.4)
    path = np.array([[2.0 + 1e-6, 0.0], [8.0 - 1e-6, 0.0]])  # grid frame, the centreline
    p = SprayParams(reach_m=(0.0, 1.0), **FLAT)
    c0, c1 = spray_coverage(g0, path, params=p), spray_coverage(g1, path, params=p)
    np.testing.assert_array_equal(c0.covered, c1.covered)
    r0, r1 = spray_report(c0, spray_plan(c0)), spray_report(c1, spray_plan(c1))
    assert r0["coverage"] == r1["coverage"] == 1.0
    s0, s1 = r0["stations"][0], r1["stations"][0]
    np.testing.assert_allclose(g1.to_map_frame(np.array([s0["x_m"], s0["y_m"]])), [s1["x_m"], s1["y_m"]], atol=1e-9)
    assert s1["yaw_rad"] == pytest.approx(s0["yaw_rad"] + 0.4)
    assert r1["frame"]["origin"] == [2.0, -1.0, 0.4]


def test_unknown_space_is_neither_rib_nor_clear_air():
    occ = np.zeros((20, 40), bool)
    occ[15:] = True  # a wall above
    unknown = np.zeros_like(occ)
    unknown[:5] = True  # unmapped below
    unknown[10, 20] = True  # an unknown cell between the nozzle and the wall
    g = GridMap(occ, resolution=0.1, unknown=unknown)
    p = SprayParams(reach_m=(0.0, 2.0), max_incidence_deg=80.0, rib_bands=1, scope_m=3.0, **FLAT)
    pose = np.array([[2.05, 0.75, 0.0]])
    cov = coverage_from_poses(g, pose, params=p)
    assert (cov.surfaces.cells[:, 1] == 15).all()  # only the wall: unknown borders are no rib
    # the unknown cell casts exactly the shadow an obstacle there would
    un = unknown.copy()
    un[10, 20] = False
    ob = coverage_from_poses(GridMap(occ, resolution=0.1, unknown=un).with_obstacles([(20, 10)]), pose, params=p)
    wall = ob.surfaces.cells[:, 1] == 15
    np.testing.assert_array_equal(ob.surfaces.cells[wall], cov.surfaces.cells)
    np.testing.assert_array_equal(ob.covered[wall], cov.covered)
    shadowed = ~cov.covered[:, 0]
    assert shadowed.any()
    xs = cov.surfaces.cells[shadowed, 0]
    # analytic: the cell [20, 21] x [10, 11] seen from (20.5, 7.5) shades x in [19, 22] on y = 15
    # (the rib cells aimed at 19.5, 20.5, 21.5); cells 0, 1 and 39 are beyond the 2 m reach
    assert set(xs.tolist()) == {0, 1, 19, 20, 21, 39}


def test_station_lower_bound_never_exceeds_the_true_optimum():
    """On small instances, brute force over the poses: bound <= optimum <= greedy."""
    import itertools

    rng = np.random.default_rng(11)
    checked = 0
    for _trial in range(6):
        occ = np.zeros((30, 40), bool)
        occ[:4] = occ[26:] = True
        for _ in range(6):  # pillars and bumps
            x, y = rng.integers(2, 38), rng.integers(6, 24)
            occ[y:y + 2, x:x + 2] = True
        g = GridMap(occ, resolution=0.1)
        poses = np.column_stack([rng.uniform(0.3, 3.7, 9), rng.uniform(0.7, 2.3, 9), np.zeros(9)])
        poses = poses[~g.occupancy[g.world_to_cell(poses[:, :2])[:, 1], g.world_to_cell(poses[:, :2])[:, 0]]]
        p = SprayParams(reach_m=(0.0, 1.2), rib_bands=1, scope_m=3.0, **FLAT)
        cov = coverage_from_poses(g, poses, params=p, scope_points_m=poses[:, :2])
        plan = spray_plan(cov)
        if plan.reachable_elements == 0:
            continue
        sets = [set(cov.pair_elem[cov.pair_pose == i].tolist()) for i in range(len(poses))]
        universe = set().union(*sets)
        best = None
        for k in range(1, len(poses) + 1):
            if any(set().union(*c) == universe for c in itertools.combinations(sets, k)):
                best = k
                break
        assert plan.lower_bound <= best <= len(plan.stations)
        checked += 1
    assert checked >= 4
