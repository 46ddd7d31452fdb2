"""The fast polygon checks of the tracker (core/control/footprint_bounds.py, the DWA's pick and the
safety filter's mover walk in core/control/footprint_check.py) against independent computations:
the covering discs by sampling, the bracketed clearance test by the exact rational oracle of
tests/test_footprint_polygon.py, the pick by the plain rule (the first candidate, cheapest first,
that passes both checks), and the filter's walk over the movers by dense sampling in time."""

from __future__ import annotations

import math

import numpy as np
import pytest

from spraypath.core.clearance import clearance_field
from spraypath.core.control import footprint_check as fpc
from spraypath.core.control.footprint_bounds import clearance_at_least, disc_cover, poly_static_clearance
from spraypath.core.control.safety_filter import braking_pieces
from spraypath.core.footprint import Footprint
from spraypath.core.grid import GridMap
from tests.test_footprint_polygon import CARRIER, oracle_pose_clearance


def _inside(v: np.ndarray, p: np.ndarray) -> np.ndarray:
    """``(M,)`` bool: points ``p`` ``(M, 2)`` in the convex counter-clockwise polygon ``v``."""
    ok = np.ones(len(p), bool)
    for a, b in zip(v, np.roll(v, -1, axis=0)):
        ok &= (b[0] - a[0]) * (p[:, 1] - a[1]) - (b[1] - a[1]) * (p[:, 0] - a[0]) >= -1e-12
    return ok


def _seg_dist(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    t = np.clip(((p - a) @ ab) / float(ab @ ab), 0.0, 1.0)
    return np.hypot(*(a + t[:, None] * ab - p).T)


def _poly_point(v: np.ndarray, q: np.ndarray) -> float:
    """Distance from point ``q`` to the convex polygon ``v`` (0 inside), plain numpy."""
    if _inside(v, q[None, :])[0]:
        return 0.0
    return float(min(_seg_dist(q[None, :], a, b)[0] for a, b in zip(v, np.roll(v, -1, axis=0))))


HEXAGON = np.array([[1.2, 0.0], [0.6, 0.7], [-0.6, 0.8], [-1.1, 0.1], [-0.7, -0.6], [0.5, -0.7]])


@pytest.mark.parametrize("verts", [Footprint.rectangle(2.0, 1.0).vertices_m, Footprint.rectangle(2.0, 1.0, 0.4).vertices_m,
                                   Footprint.rectangle(1.0, 3.0).vertices_m, HEXAGON])
def test_the_covering_discs_cover_and_the_inscribed_discs_are_inside(verts):
    v = np.asarray(verts, np.float64)
    cov = disc_cover(v)
    assert 1 <= len(cov) <= 16
    rng = np.random.default_rng(3)
    lo, hi = v.min(axis=0), v.max(axis=0)
    p = rng.uniform(lo, hi, (20000, 2))
    p = np.vstack([p[_inside(v, p)], v])  # the vertices too
    d = np.min(np.hypot(p[:, None, 0] - cov[None, :, 0], p[:, None, 1] - cov[None, :, 1]) - cov[None, :, 2], axis=1)
    assert (d <= 1e-9).all()  # every point of the polygon lies in some covering disc
    ang = np.linspace(0.0, 2.0 * math.pi, 720, endpoint=False)
    ring = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    for cx, cy, rho, r_in in cov:
        assert r_in >= 0.0 and rho >= r_in
        if r_in > 0.0:
            assert _inside(v, np.array([cx, cy]) + (r_in - 1e-9) * ring).all()
    if len(v) == 4:  # a rectangle: the covering discs exceed its half-width by at most the loss
        half_w = 0.5 * min(np.ptp(v[:, 0]), np.ptp(v[:, 1]))
        assert cov[:, 2].max() - half_w <= 0.03 + 1e-9


@pytest.mark.parametrize("res", [0.05, 0.1])
def test_the_bracketed_test_decides_as_the_exact_clearance(res):
    """``clearance_at_least`` settles ``C >= need`` exactly as the polygon's exact clearance does
    (the oracle's, and the exact kernel's), and when it says yes its value is a lower bound."""
    rng = np.random.default_rng(int(res * 100))
    n = int(round(6.0 / res))
    occ = np.zeros((n, n), bool)
    occ[rng.integers(0, n, 25), rng.integers(0, n, 25)] = True  # 25 scattered cells
    occ[n // 2 - 3:n // 2 + 3, n // 3:2 * n // 3] = True  # a wall
    grid = GridMap(occ, resolution=res, name="rand")
    f = clearance_field(grid, exact_m=2.0)
    f.ensure_box((0.0, 0.0), (6.0, 6.0))
    fa = f.kernel_args()
    vb = np.ascontiguousarray(CARRIER.footprint.vertices_m)
    r_circ = CARRIER.footprint.circumscribed_radius_m
    cov = disc_cover(vb)
    poses = np.c_[rng.uniform(1.2, 4.8, (150, 2)), rng.uniform(-math.pi, math.pi, 150)]
    decided = {True: 0, False: 0}
    for p in poses:
        exact = poly_static_clearance(vb, r_circ, p[0], p[1], p[2], fa, math.inf)
        pv = CARRIER.footprint.posed(*p)
        edge = float(min(pv[:, 0].min(), 6.0 - pv[:, 0].max(), pv[:, 1].min(), 6.0 - pv[:, 1].max()))
        o = min(oracle_pose_clearance(grid, CARRIER, p, pad=1.0 / res) * res, edge)
        if o <= 1.0 - 1e-9:
            assert exact == pytest.approx(o, abs=1e-9)
        for need in (0.0, 0.02, 0.05, 0.1, 0.3, 0.6):
            if abs(exact - need) < 1e-9:
                continue
            cap = need + 0.25
            c = clearance_at_least(vb, r_circ, cov, p[0], p[1], p[2], fa, need, cap)
            assert (c >= need) == (exact >= need), (p, need, c, exact)
            if c >= need:
                assert c <= min(exact, cap) + 1e-12
            decided[bool(c >= need)] += 1
    assert min(decided.values()) > 10, decided  # both answers were asked for


def _scene():
    """A 3 m wide corridor with a pillar, the carrier in it at speed, two movers ahead."""
    occ = np.zeros((60, 120), bool)
    occ[:15, :] = True
    occ[45:, :] = True
    occ[27:33, 70:76] = True  # a pillar on the centre line
    grid = GridMap(occ, resolution=0.1, name="corridor")
    f = clearance_field(grid, exact_m=2.0)
    f.ensure_box((0.0, 0.0), (12.0, 6.0))
    movers = np.array([[6.0, 4.0, 0.0, -0.5, 0.3], [7.5, 2.0, -0.3, 0.4, 0.3]])
    return grid, f, movers


def test_the_pick_is_the_first_candidate_that_passes_both_checks():
    from spraypath.core.control import DwaParams
    from spraypath.core.control.safety_filter import FilterContext

    grid, f, movers = _scene()
    fa = f.kernel_args()
    params = DwaParams()
    robot = CARRIER
    vs1 = np.linspace(0.2, 1.0, 9)
    ws1 = np.linspace(-0.6, 0.6, 13)
    vs, ws = np.repeat(vs1, len(ws1)), np.tile(ws1, len(vs1))
    rng = np.random.default_rng(0)
    vb = np.ascontiguousarray(robot.footprint.vertices_m)
    r_circ = robot.footprint.circumscribed_radius_m
    cov = disc_cover(vb)
    step = fpc.polygon_step_m(params)
    fp = params.filter
    picks = set()
    for x0, y0, th0 in ((3.5, 3.0, 0.0), (4.2, 2.6, 0.2), (5.0, 3.3, -0.1)):
        order = rng.permutation(len(vs))
        for bar in (0.05, 0.3):
            best, flags, refused = fpc.pick_polygon(order, vs, ws, x0=x0, y0=y0, th0=th0, robot=robot, params=params,
                                                    fa=fa, movers=movers, bar=bar, ctx=FilterContext())
            want = -1
            for i in order:
                roll = fpc.rollout_clear(vb, r_circ, cov, 0.0, -1.0, x0, y0, th0, vs[i], ws[i], params.horizon_s,
                                         params.braking_tail, robot.accel_mps2, fa, movers, params.mover_growth_mps,
                                         bar, step)
                sl = fpc.manoeuvre_slack(vb, r_circ, cov, 0.0, -1.0, x0, y0, th0, vs[i], ws[i], params.dt_s,
                                         robot.accel_mps2, robot.alpha_radps2, fa, movers, 0.0, 0.0, 0.0,
                                         fp.pose_error_m, fp.yaw_error_rad, fp.v_slip, fp.omega_slip,
                                         fp.sigmas * fp.v_slip_sigma, fp.sigmas * fp.omega_slip_sigma, fp.margin_m,
                                         fp.range_error_m, fp.mover_margin_m, fp.mover_speed_mps, fp.mover_error_m,
                                         fp.blind_range_m, 0.0, fp.rest_margin_m, step)
                if refused[i]:
                    assert not roll
                if flags[i] == 0:
                    assert sl < 0.0
                if roll and sl >= 0.0:
                    want = int(i)
                    break
            assert best == want
            picks.add(best)
    assert len(picks) >= 2  # the scenes ask different things


def test_the_filter_walk_keeps_the_movers_worst_case_discs_at_every_instant():
    """Without slip (the tube is the pose error only), a manoeuvre the filter accepts keeps the
    bar from every mover's worst-case disc (seen ``t0`` ago, growing at the worst-case speed) at
    every one of 3000 instants of its braking, by plain numpy geometry."""
    occ = np.zeros((80, 80), bool)
    grid = GridMap(occ, resolution=0.1, name="floor")
    f = clearance_field(grid, exact_m=2.0)
    f.ensure_box((0.0, 0.0), (8.0, 8.0))
    fa = f.kernel_args()
    vb = np.ascontiguousarray(CARRIER.footprint.vertices_m)
    r_circ = CARRIER.footprint.circumscribed_radius_m
    cov = disc_cover(vb)
    rng = np.random.default_rng(5)
    a_brake, dt, s_mover, t0, bar_m = 0.5, 0.1, 1.2, 0.2, 0.05
    n_ok = n_no = 0
    for _ in range(120):
        v = float(rng.uniform(0.2, 1.2))
        om = float(rng.uniform(-0.5, 0.5))
        mv = np.array([[*rng.uniform(4.8, 7.5, 2), 0.0, 0.0, 0.3]])
        sl = fpc.manoeuvre_slack(vb, r_circ, cov, 0.0, -1.0, 4.0, 4.0, 0.0, v, om, dt, a_brake, 1.0, fa, mv, t0, 0.0,
                                 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, bar_m, s_mover, 0.0, 0.0, 0.0, 0.0, 0.02)
        if sl < 0.0:
            n_no += 1
            continue
        n_ok += 1
        kappa = om / v
        sp, sv, *_rest, n_used = braking_pieces(v, kappa, a_brake, dt)
        for tau in np.linspace(0.0, n_used * dt, 3000):
            j = min(int(tau / dt), n_used - 1)
            sig = sp[j] + sv[j] * min(tau - j * dt, dt)
            phi = kappa * sig
            if abs(kappa) < 1e-12:
                x, y = 4.0 + sig, 4.0
            else:
                x, y = 4.0 + math.sin(phi) / kappa, 4.0 + (1.0 - math.cos(phi)) / kappa
            pv = CARRIER.footprint.posed(x, y, phi)
            gap = _poly_point(pv, mv[0, :2]) - mv[0, 4] - s_mover * (t0 + tau)
            assert gap >= bar_m - 1e-9, (v, om, tau, gap)
    assert n_ok >= 10 and n_no >= 10


def test_a_replan_starts_the_way_the_body_points():
    """In an open room, the heading-aware re-plan for a robot facing away from the goal begins the
    way it faces (within the bins either side), not behind it."""
    from spraypath.core.control.scenario import make_replanner

    grid = GridMap(np.zeros((80, 80), bool), resolution=0.1, name="room")
    rp = make_replanner(robot=CARRIER)
    xy = np.array([4.0, 4.0])
    goal = np.array([1.5, 4.0])
    for yaw in (0.0, 0.3, -1.0):
        path = rp(grid, xy, goal, yaw_rad=yaw)
        assert path is not None
        d = path[2] - path[0]
        off = abs((math.atan2(d[1], d[0]) - yaw + math.pi) % (2.0 * math.pi) - math.pi)
        assert off <= 2.0 * math.pi / 16 + 0.2, (yaw, path[:4])
    free = rp(grid, xy, goal)  # no heading: any
    assert free is not None and free[-1][0] < 2.0


def test_sensed_cells_that_pull_the_body_below_the_margin_block_the_path():
    """A 2.2 m roadway, the path on its centre line: cells sensed where the 1 m wide body along the
    path would keep less than the margin block it (the oracle agrees), cells against the far wall
    do not, and neither do cells behind the robot."""
    from spraypath.core.control.path import TrackPath

    occ = np.zeros((50, 120), bool)
    occ[:14, :] = True
    occ[36:, :] = True
    grid = GridMap(occ, resolution=0.1, name="roadway")
    old = clearance_field(grid, exact_m=2.0)
    path = TrackPath.from_points(np.array([[2.0, 2.5], [10.0, 2.5]]))
    for row, blocked in ((30, True), (35, False)):  # squares from y = 3.0 m (touching) / 3.5 m (the wall)
        cells = np.array([[60, row], [61, row]])
        new = old.with_obstacles(cells)
        g2 = grid.with_obstacles(cells)
        o = min(oracle_pose_clearance(g2, CARRIER, (x, 2.5, 0.0), pad=10.0) for x in np.arange(5.0, 7.5, 0.05))
        assert (o * grid.resolution < 0.05) == blocked
        assert fpc.blocked_by_new(path, 0.0, old, new, CARRIER, 0.05, cells) == blocked
        assert not fpc.blocked_by_new(path, 8.0, old, new, CARRIER, 0.05, cells)  # already past them
