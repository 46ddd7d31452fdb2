"""Safe in motion: who caused each contact, the disturbances of paper Sec 4.6, the DWA's safety
filter (worst-case swept disc against exact geometry) and the robustness sweep's summary."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from spraypath.core.control import DwaParams, MovingObstacle, RobotParams, RobotState, SimParams, World, simulate
from spraypath.core.control.simulate import CONTACT_CLASSES, classify_contact
from spraypath.core.grid import GridMap

R = RobotParams()


def _corridor(w=100, h=30, res=0.1) -> GridMap:
    occ = np.zeros((h, w), bool)
    occ[0, :] = occ[-1, :] = True
    occ[:, 0] = occ[:, -1] = True
    return GridMap(occ, resolution=res)


# ---------------------------------------------------------------- collision accounting
def test_classify_contact_rules():
    assert CONTACT_CLASSES == ("static", "mover", "struck")
    assert classify_contact(static=True, robot_v_mps=0.0, at_brake_limit=True) == "static"
    assert classify_contact(static=False, robot_v_mps=0.0, at_brake_limit=False) == "struck"
    assert classify_contact(static=False, robot_v_mps=0.8, at_brake_limit=False, mover_closing_mps=1.0) == "mover"
    assert classify_contact(static=False, robot_v_mps=0.8, at_brake_limit=True, mover_closing_mps=1.0) == "struck"
    # braking hard into a mover that is not coming at it is still the robot's doing
    assert classify_contact(static=False, robot_v_mps=0.8, at_brake_limit=True, mover_closing_mps=-0.2) == "mover"
    # moving away from a mover (or square to it) that closes in: struck; any component toward it: at fault
    assert classify_contact(static=False, robot_v_mps=0.8, at_brake_limit=False, mover_closing_mps=1.0,
                            robot_toward_mps=-0.5) == "struck"
    assert classify_contact(static=False, robot_v_mps=0.8, at_brake_limit=False, mover_closing_mps=1.0,
                            robot_toward_mps=0.0) == "struck"
    assert classify_contact(static=False, robot_v_mps=0.8, at_brake_limit=False, mover_closing_mps=1.0,
                            robot_toward_mps=0.01) == "mover"
    assert classify_contact(static=False, robot_v_mps=0.8, at_brake_limit=False, mover_closing_mps=0.0,
                            robot_toward_mps=-0.5) == "mover"


def test_robot_driving_into_an_unseen_wall_is_a_static_contact():
    g = _corridor()
    wall = np.array([(40, y) for y in range(1, 29)])
    world = World(known=g, unknown_cells=wall, sensor_range_m=0.01)  # seen only once touched
    path = np.array([[1.0, 1.5], [8.0, 1.5]])
    res = simulate(g, world, path, RobotState(1.0, 1.5, 0.0), dwa=DwaParams(safety_filter=False),
                   sim=SimParams(record_fan=False, timeout_s=20.0, exact_collisions=True))
    assert res.metrics.reason == "collision" and res.metrics.collisions == 1
    assert [c.kind for c in res.contacts] == ["static"]
    c = res.contacts[0]
    assert c.mover == -1 and c.robot_v_mps > 0.1 and c.clearance_m < R.radius_m
    # exact geometry: the wall's face is at x = 4.0 m
    assert abs((4.0 - c.xy_m[0]) - c.clearance_m) < 1e-6
    assert res.metrics.contacts_static == 1 and res.metrics.struck == 0


def test_a_blind_mover_walking_into_a_standing_robot_is_struck_and_the_run_goes_on():
    g = _corridor()
    occ = g.occupancy.copy()
    occ[1:29, 14] = True  # a wall 0.415 m in front of the robot: it cannot move forward
    g = g.with_occupancy(occ)
    mover = MovingObstacle((0.985, 2.7), velocity_mps=(0.0, -1.0), radius_m=0.2, yields=False)
    world = World(known=g, movers=(mover,), sensor_range_m=0.01)
    path = np.array([[0.985, 1.5], [8.0, 1.5]])  # a stale plan through the wall
    res = simulate(g, world, path, RobotState(0.985, 1.5, 0.0), dwa=DwaParams(safety_filter=False),
                   sim=SimParams(record_fan=False, timeout_s=3.0, exact_collisions=True))
    kinds = [c.kind for c in res.contacts]
    assert kinds and kinds[0] == "struck", res.contacts
    c = res.contacts[0]
    assert c.mover == 0 and abs(c.robot_v_mps) <= 1e-6 and c.mover_closing_mps > 0.5
    # disc to disc at the contact instant
    assert res.metrics.collisions == 0 and res.metrics.reason != "collision"
    assert res.metrics.struck == len([k for k in kinds if k == "struck"]) >= 1
    assert "struck" in [e.kind for e in res.events]


def test_robot_driving_into_a_standing_unseen_mover_is_its_fault():
    g = _corridor()
    mover = MovingObstacle((4.0, 1.5), velocity_mps=(0.0, 0.0), radius_m=0.3, yields=False)
    world = World(known=g, movers=(mover,), sensor_range_m=0.01)
    path = np.array([[1.0, 1.5], [8.0, 1.5]])
    res = simulate(g, world, path, RobotState(1.0, 1.5, 0.0), dwa=DwaParams(safety_filter=False),
                   sim=SimParams(record_fan=False, timeout_s=20.0, exact_collisions=True))
    assert [c.kind for c in res.contacts] == ["mover"]
    c = res.contacts[0]
    assert c.robot_v_mps > 0.1 and res.metrics.collisions == 1 and res.metrics.contacts_mover == 1
    assert abs(np.hypot(c.xy_m[0] - 4.0, c.xy_m[1] - 1.5) - 0.3 - c.clearance_m) < 1e-6


# ---------------------------------------------------------------- the safety filter
from spraypath.core.clearance import clearance_field  # noqa: E402
from spraypath.core.control.dwa import dwa_step  # noqa: E402
from spraypath.core.control.safety_filter import (FilterContext, SafetyFilterParams, backup_plan, bounds_for,  # noqa: E402
                                        slack_of, tube_radii)


def _scene(rng):
    occ = np.zeros((40, 40), bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    for _ in range(int(rng.integers(3, 9))):
        x, y = rng.integers(2, 36, 2)
        occ[y:y + int(rng.integers(1, 5)), x:x + int(rng.integers(1, 5))] = True
    g = GridMap(occ, resolution=0.1)
    cc = clearance_field(g).centre_clearance_m
    ys, xs = np.nonzero(cc >= 0.5)
    if not len(xs):
        return None
    k = int(rng.integers(len(xs)))
    xy = g.cell_to_grid_m((int(xs[k]), int(ys[k]))) + rng.uniform(-0.05, 0.05, 2)
    movers = []
    for _ in range(int(rng.integers(0, 4))):
        ang, d = rng.uniform(-np.pi, np.pi), rng.uniform(0.9, 3.5)
        movers.append([xy[0] + d * np.cos(ang), xy[1] + d * np.sin(ang), *rng.uniform(-1, 1, 2), 0.3])
    params = SafetyFilterParams(
        pose_error_m=float(rng.choice([0.0, rng.uniform(0, 0.1)])), yaw_error_rad=float(rng.uniform(0, 0.05)),
        v_slip=float(rng.uniform(0, 0.1)), omega_slip=float(rng.uniform(0, 0.15)),
        v_slip_sigma=float(rng.uniform(0, 0.1)), omega_slip_sigma=float(rng.uniform(0, 0.1)),
        mover_speed_mps=float(rng.uniform(0, 1.5)), mover_error_m=float(rng.uniform(0, 0.05)),
        range_error_m=float(rng.uniform(0, 0.05)), blind_range_m=float(rng.choice([0.0, 1.0, 2.0])))
    ctx = FilterContext(t0_s=float(rng.choice([0.0, 0.1, 0.2])), tube_m=float(rng.uniform(0, 0.03)),
                        yaw_rad=float(rng.uniform(0, 0.02)), travel_m=float(rng.uniform(0, 0.2)))
    return g, xy, float(rng.uniform(-np.pi, np.pi)), np.array(movers).reshape(-1, 5), params, ctx


def _oracle_slack(g, xy, yaw, v, w, movers, p: SafetyFilterParams, ctx: FilterContext, dt=0.1) -> float:
    """The backup manoeuvre sampled every 2 ms, exact clearance to the squares (GridMap.clearance_at),
    movers' worst-case discs, the tube written plainly: the smallest slack [m]."""
    plan = backup_plan(v, w, dt=dt, accel_mps2=R.accel_mps2)
    n = 50  # samples per period: every 2 ms
    ts = np.arange(len(plan) * n + 1) * (dt / n)
    pts = np.empty((len(ts), 2))
    x, y, th = xy[0], xy[1], yaw
    pts[0] = x, y
    for j, (vj, wj) in enumerate(plan):  # piecewise constant commands, each an arc (closed form)
        u = np.arange(1, n + 1) * (dt / n)
        if abs(wj) < 1e-12:
            px, py, pth = x + vj * u * np.cos(th), y + vj * u * np.sin(th), th + 0 * u
        else:
            px = x + vj / wj * (np.sin(th + wj * u) - np.sin(th))
            py = y - vj / wj * (np.cos(th + wj * u) - np.cos(th))
            pth = th + wj * u
        pts[1 + j * n: 1 + (j + 1) * n] = np.stack([px, py], axis=1)
        x, y, th = px[-1], py[-1], pth[-1]
    tube_m = tube_radii(plan, dt=dt, params=p, times_s=ts, e0_m=ctx.tube_m, yaw0_rad=ctx.yaw_rad, with_pose=False)
    tube_s = tube_radii(plan, dt=dt, params=p, times_s=ts, e0_m=ctx.tube_m, yaw0_rad=ctx.yaw_rad, with_pose=True)
    es = g.clearance_at(pts) - (R.radius_m + p.margin_m + p.range_error_m + tube_s)
    # a robot that starts inside the static barrier may dip 2 mm below where it starts (and must end
    # up better off); one outside must keep it
    slack = float((es - min(0.0, float(es[0]) - 0.002)).min())
    for m in movers:
        gap = np.hypot(pts[:, 0] - m[0], pts[:, 1] - m[1]) - m[4] - p.mover_speed_mps * (ctx.t0_s + ts)
        slack = min(slack, float((gap - (R.radius_m + p.mover_margin_m + p.mover_error_m + tube_m)).min()))
    if p.blind_range_m > 0:
        travel = sum(vj for vj, _ in plan) * dt
        slack = min(slack, p.blind_range_m - R.radius_m - p.margin_m - v * dt - (ctx.travel_m + travel + tube_s[-1]))
    return slack


def test_filter_never_admits_a_command_whose_worst_case_disc_enters_a_margin():
    """Random scenes, random bounds, random commands: whatever the filter admits keeps every margin
    on the exact geometry (the oracle samples the manoeuvre every 2 ms, far finer than the filter)."""
    rng = np.random.default_rng(7)
    admitted = refused = 0
    for _ in range(40):
        sc = _scene(rng)
        if sc is None:
            continue
        g, xy, yaw, movers, p, ctx = sc
        f = clearance_field(g, exact_m=3.0)
        f.ensure_disc(xy, 3.0)
        for _k in range(12):
            v, w = float(rng.uniform(0, 1.5)), float(rng.uniform(-1.5, 1.5))
            s = slack_of(v, w, x0=xy[0], y0=xy[1], th0=yaw, dt=0.1, robot=R, fa=f.kernel_args(), movers=movers,
                         params=p, ctx=ctx)
            if s >= 0:
                admitted += 1
                assert _oracle_slack(g, xy, yaw, v, w, movers, p, ctx) >= -1e-6, (v, w, s, p, ctx)
            else:
                refused += 1
    assert admitted >= 30 and refused >= 30  # both sides were exercised


def test_tube_bounds_the_slipping_robot():
    """Monte Carlo: executed v and omega off by any bias within the bounds (changing every period),
    heading off by the yaw bound: the true centre stays within the tube of the nominal one."""
    rng = np.random.default_rng(3)
    p = SafetyFilterParams(v_slip=0.08, omega_slip=0.12, yaw_error_rad=0.03)
    dt = 0.1
    for _ in range(40):
        v, w = float(rng.uniform(0.1, 1.5)), float(rng.uniform(-1.5, 1.5))
        plan = backup_plan(v, w, dt=dt, accel_mps2=R.accel_mps2)
        n = 50
        h = dt / n
        ts = np.arange(1, len(plan) * n + 1) * h
        tube = tube_radii(plan, dt=dt, params=p, times_s=ts)
        nom = np.zeros(3)
        tru = np.array([0.0, 0.0, rng.uniform(-1, 1) * p.yaw_error_rad])
        for j, (vj, wj) in enumerate(plan):
            ev, ew = rng.uniform(-1, 1) * p.v_slip, rng.uniform(-1, 1) * p.omega_slip
            for q in range(n):
                nom += h * np.array([vj * np.cos(nom[2]), vj * np.sin(nom[2]), wj])
                tru += h * np.array([vj * (1 + ev) * np.cos(tru[2]), vj * (1 + ev) * np.sin(tru[2]), wj * (1 + ew)])
                assert np.hypot(*(tru[:2] - nom[:2])) <= tube[j * n + q] + 1e-9


def _assert_evasive(g, xy, yaw, v, w, movers, p, ctx, dt=0.1):
    """An evasive command: its backup manoeuvre keeps the barrier against the movers' current discs
    (the oracle with movers standing still) and, sampled every 2 ms on the exact arc, never brings the
    robot's centre nearer any mover's centre (a turn on the spot translates nothing)."""
    if v <= 1e-9:
        return
    assert _oracle_slack(g, xy, yaw, v, w, movers, replace(p, mover_speed_mps=0.0), ctx) >= -1e-6
    plan = backup_plan(v, w, dt=dt, accel_mps2=R.accel_mps2)
    x, y, th = xy[0], xy[1], yaw
    pts = [(x, y)]
    for vj, wj in plan:
        for _ in range(50):
            h = dt / 50
            x, y, th = x + vj * h * np.cos(th + 0.5 * wj * h), y + vj * h * np.sin(th + 0.5 * wj * h), th + wj * h
            pts.append((x, y))
    pts = np.asarray(pts)
    for m in movers:
        dist = np.hypot(pts[:, 0] - m[0], pts[:, 1] - m[1])
        assert np.all(np.diff(dist) >= -1e-9), (v, w, m)


def test_dwa_step_with_the_filter_only_picks_admitted_commands():
    rng = np.random.default_rng(11)
    picked = stopped = evasive = 0
    for _ in range(25):
        sc = _scene(rng)
        if sc is None:
            continue
        g, xy, yaw, movers, p, ctx = sc
        st = RobotState(xy[0], xy[1], yaw, float(rng.uniform(0, 1.5)), float(rng.uniform(-1.5, 1.5)))
        path = np.array([xy, xy + 3.0 * np.array([np.cos(yaw), np.sin(yaw)])])
        d = dwa_step(st, path, movers, params=DwaParams(safety_filter=True).with_filter(p), clearance=g, filter_context=ctx)
        mv = movers if ctx.movers is None else ctx.movers
        if d.ok and d.filter_flags is not None and (d.filter_flags == 2).any():
            evasive += 1
            _assert_evasive(g, xy, yaw, d.v_mps, d.omega_radps, mv, p, ctx)
        elif d.ok:
            picked += 1
            assert _oracle_slack(g, xy, yaw, d.v_mps, d.omega_radps, mv, p, ctx) >= -1e-6
            assert d.filter_flags[np.flatnonzero(d.filter_flags == 1)].size == 1
        else:
            stopped += d.filter_stop
            lo = max(0.0, st.v_mps - R.accel_mps2 * 0.1)
            assert abs(d.v_mps - lo) < 1e-12  # brakes at its limit
    assert picked >= 5


def test_bounds_for_a_condition():
    from spraypath.core.control.disturbances import Actuation, Disturbances, PoseNoise, RangeSensing, SmallObstacles

    d = Disturbances(pose=PoseNoise(sigma_xy_m=0.05, sigma_yaw_rad=0.02), actuation=Actuation(v_bias=0.05, omega_bias=0.1,
                     v_slip_sigma=0.1), sensing=RangeSensing(range_sigma_m=0.02), small=SmallObstacles(count=2))
    b = bounds_for(d, resolution_m=0.05)
    assert 3.4 * 0.05 < b.pose_error_m < 3.5 * 0.05 and b.yaw_error_rad == pytest.approx(0.06)
    assert b.v_slip == 0.05 and b.omega_slip == 0.1 and b.v_slip_sigma == 0.1
    assert b.range_error_m == pytest.approx(np.sqrt(2) * 0.05)  # 6 cm of noise can move a 5 cm cell by one
    assert bounds_for(d, resolution_m=0.2).range_error_m == 0.0  # but not a 20 cm one
    # seen within 1 m of the disc, but its cells (5 cm) may reach a cell diagonal nearer
    assert b.blind_range_m == pytest.approx(1.0 - np.sqrt(2) * 0.05)
    assert bounds_for(d, resolution_m=0.2).blind_range_m == pytest.approx(1.0 - np.sqrt(2) * 0.2)
    assert bounds_for(Disturbances(), resolution_m=0.1) == SafetyFilterParams()


# ---------------------------------------------------------------- the disturbances of Sec 4.6
def test_pedestrians_do_not_yield_and_small_obstacles_are_small_and_near_the_path():
    from spraypath.core.control.disturbances import Disturbances, Pedestrians, SmallObstacles
    from spraypath.core.control.path import TrackPath

    g = _corridor(w=200, h=40)
    path = np.array([[1.0, 2.0], [19.0, 2.0]])
    d = Disturbances(pedestrians=Pedestrians(count=3), small=SmallObstacles(count=4), seed=5)
    w = d.with_pedestrians(World(known=g), path)
    peds = [m for m in w.movers if m.mode == "wander"]
    assert len(peds) == 3 and all(not w.mover_yields(i) for i in range(len(w.movers)))
    so = w.small_obstacles
    assert len(so) == 4 and (so[:, 2] * 2 < 0.1).all() and (so[:, 2] >= 0.02).all()
    tp = TrackPath.from_points(path)
    assert all(tp.project(p)[1] <= 0.3 + 1e-9 for p in so[:, :2])
    # a small obstacle is a true static obstacle: measured disc to disc
    p = so[0, :2] + np.array([so[0, 2] + 0.1, 0.0])
    assert w.true_static_clearance(p) == pytest.approx(0.1)
    # seen only within its detection range
    ws = w.initial_state()
    far = so[0, :2] + np.array([0.0, 1.5])
    assert 0 not in ws.small_in_range(far).tolist()
    assert 0 in ws.small_in_range(so[0, :2] + np.array([0.0, 0.9])).tolist()


def test_turning_bias_magnitude_stays_in_its_band():
    from spraypath.core.control.disturbances import Actuation, Disturbances

    for seed in range(30):
        st = Disturbances(actuation=Actuation(omega_bias=0.11, omega_bias_min=0.06), seed=seed).start(0.1)
        assert 0.06 <= abs(st.omega_factor - 1.0) <= 0.11


@pytest.mark.slow
def test_a_small_sweep_writes_the_summary_with_its_columns(tmp_path):
    import csv

    from spraypath.studio.cli import main

    out = tmp_path / "rob"
    rc = main(["experiment", "robustness", "--seeds", "2", "--conditions", "delay", "--maps", "tunnel",
               "--variants", "baseline,filter", "--no-pipeline", "--no-plots", "--no-progress", "--out", str(out)])
    assert rc == 0
    rows = list(csv.DictReader(open(out / "summary.csv")))
    assert [(r["condition"], r["variant"]) for r in rows] == [("delay", "baseline"), ("delay", "filter")]
    need = ["condition", "variant", "runs", "successes", "at_fault_collisions", "contacts_static", "contacts_mover",
            "struck_while_stopped", "oscillating_rate_0.3", "oscillating_rate_0.5", "oscillating_rate_0.7"]
    assert all(c in rows[0] for c in need), list(rows[0])
    for r in rows:
        assert int(r["runs"]) == 2
        assert int(r["at_fault_collisions"]) == int(r["contacts_static"]) + int(r["contacts_mover"])
    recs = list(csv.DictReader(open(out / "records.csv")))
    assert len(recs) == 4
    report = (out / "report.md").read_text()
    assert "## Targets" in report and "struck" in report


# ---------------------------------------------------------------- state estimation
def test_rays_are_cast_exactly_through_the_grid():
    from spraypath.core.control.estimation import cast_rays

    occ = np.zeros((20, 30), bool)
    occ[:, 25] = True  # a wall whose face is at x = 2.5 m
    occ[15, :] = True  # and one at y = 1.5 m
    g = GridMap(occ, resolution=0.1)
    angles = np.array([0.0, np.pi / 2, np.pi / 4, np.pi])
    r = cast_rays(g.occupancy, 0.1, 0.0, 0.0, 1.03, 0.52, 0.0, angles, 5.0)
    assert r[0] == pytest.approx(2.5 - 1.03)
    assert r[1] == pytest.approx(1.5 - 0.52)
    assert r[2] == pytest.approx((1.5 - 0.52) * np.sqrt(2))  # hits the y wall first, diagonally
    assert r[3] == pytest.approx(1.03)  # leaving the map is a return at its edge
    assert cast_rays(g.occupancy, 0.1, 0.0, 0.0, 1.03, 0.52, 0.0, angles, 0.5)[0] == 0.5  # max range


def test_ekf_beats_the_noisy_localiser_and_its_bound_holds():
    from spraypath.core.control.disturbances import Disturbances, PoseNoise
    from spraypath.core.control.estimation import EkfParams

    occ = np.zeros((40, 120), bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    occ[25:, 40:44] = True  # features along the corridor, so the scan fixes x as well as y
    occ[:12, 80:84] = True
    g = GridMap(occ, resolution=0.1)
    path = np.array([[1.0, 1.8], [11.0, 1.8]])
    d = Disturbances(pose=PoseNoise(sigma_xy_m=0.05, sigma_yaw_rad=0.02), seed=4)
    res = simulate(g, World(known=g), path, RobotState(1.0, 1.8, 0.0), disturbances=d, estimator=EkfParams(),
                   dwa=DwaParams(safety_filter=False), sim=SimParams(record_fan=False, timeout_s=30.0))
    assert res.success
    raw = simulate(g, World(known=g), path, RobotState(1.0, 1.8, 0.0), disturbances=d,
                   dwa=DwaParams(safety_filter=False), sim=SimParams(record_fan=False, timeout_s=30.0))
    e_raw = np.hypot(*(raw.estimates[:-1, :2] - raw.trajectory[:-1, 1:3]).T).mean()
    assert res.estimate_error_mean_m < 0.5 * e_raw
    assert res.bound_exceeded_steps <= 0.05 * res.metrics.steps


# ---------------------------------------------------------------- getting out of a margin, re-planning tighter
def test_a_robot_inside_the_known_margin_moves_away_instead_of_standing_for_good():
    """An obstacle sensed late enters the known map as whole cells, which can leave the robot nearer
    to them than its radius. The DWA then admits only rollouts that come no closer than now (less
    a slack) and the filter only manoeuvres that end further out, so the robot can get away; a
    floor at radius + hard margin failed every rollout at its first point and the robot stood."""
    from spraypath.core.control.dwa import INSIDE_SLACK_M, safety_bar

    g = _corridor()
    occ = g.occupancy.copy()
    occ[14:17, 40] = True  # a block of cells at x 4.0-4.1 m, y 1.4-1.7 m
    g = g.with_occupancy(occ)
    xy = np.array([3.7, 1.55])
    c0 = float(g.clearance_at(xy[None])[0])
    assert c0 == pytest.approx(0.3) and c0 < R.radius_m
    p = DwaParams()
    assert safety_bar(c0, params=p, robot=R) == pytest.approx(c0 - INSIDE_SLACK_M)
    assert safety_bar(0.42, params=p, robot=R) == pytest.approx(0.41)  # outside: the hard floor as before
    # a mover walking through the robot (struck) lowers nothing: the static map keeps the floor
    assert safety_bar(-0.1, params=p, robot=R, c_static=1.0) == pytest.approx(0.41)
    for yaw, goal in ((np.pi, [1.0, 1.55]), (0.75 * np.pi, [2.9, 2.35])):  # straight away, or away at 45 deg
        st = RobotState(xy[0], xy[1], yaw, 0.0, 0.0)
        d = dwa_step(st, np.array([xy, goal]), None, params=p, clearance=g)
        assert d.ok and d.v_mps > 0.0 and not d.filter_stop
        assert g.clearance_at(d.trajectory[:, :2]).min() >= c0 - INSIDE_SLACK_M - 1e-9
    # facing the block, nothing that moves forward is admissible: it turns in place or stands
    d = dwa_step(RobotState(xy[0], xy[1], 0.0, 0.0, 0.0), np.array([xy, [8.0, 1.55]]), None, params=p, clearance=g)
    assert d.v_mps == 0.0 or g.clearance_at(d.trajectory[:, :2]).min() >= c0 - INSIDE_SLACK_M - 1e-9


def test_a_replan_takes_a_tighter_margin_only_when_its_own_finds_no_path():
    from spraypath.core.control.scenario import REPLAN_MARGINS_M, make_replanner

    g = _corridor(w=200, h=60, res=0.05)
    occ = g.occupancy.copy()
    occ[1:20, 100] = occ[39:59, 100] = True  # a wall across at x = 5 m, a 0.95 m gap at y 1.0-1.95 m
    g = g.with_occupancy(occ)  # its middle keeps 0.475 m: radius + 0.075, not radius + 0.1
    replan = make_replanner(margin_m=0.1)
    start, goal = np.array([2.0, 1.475]), np.array([8.0, 1.475])
    path = replan(g, start, goal)
    assert path is not None and np.allclose(path[0], start) and np.allclose(path[-1], goal, atol=0.1)
    dense = np.vstack([a + t * (b - a) for a, b in zip(path[:-1], path[1:]) for t in np.linspace(0, 1, 20)])
    c = g.clearance_at(dense)
    assert c.min() >= R.radius_m + min(REPLAN_MARGINS_M) / 2 - 1e-9  # the repaired path keeps half the tighter margin
    assert c.min() < R.radius_m + 0.1  # and its own margin did not fit
    open_ = _corridor(w=200, h=60, res=0.05)
    wide = make_replanner(margin_m=0.1)(open_, start, goal)
    assert wide is not None and open_.clearance_at(wide).min() >= R.radius_m + 0.05 - 1e-9  # its own margin
    occ[29, 100] = True  # a cell in the middle of the gap: two of 0.45 m, too narrow for any margin
    blocked = g.with_occupancy(occ)
    assert make_replanner(margin_m=0.1)(blocked, start, goal) is None  # half-width 0.25 m: no margin fits


def test_a_robot_frozen_by_a_mover_gets_out_of_its_way():
    """The freezing robot of passive safety: a mover stands 3 cm beyond the barrier behind and to the
    side of a robot at rest. Every moving command's worst-case disc (1.5 m/s from standstill) is
    refused; the evasive command moves away from it (never closing in, keeping its current disc), and
    with ``filter_evade_movers=False`` the robot stays frozen."""
    g = GridMap(np.zeros((60, 60), dtype=bool), resolution=0.1)
    xy = np.array([2.0, 3.0])
    st = RobotState(xy[0], xy[1], 0.0, 0.0, 0.0)
    path = np.array([xy, xy + [3.0, 0.0]])
    mv = np.array([[xy[0] - 0.45, xy[1] - 0.6, 0.0, 0.0, 0.3]])  # 0.75 m centre to centre
    on = dwa_step(st, path, mv, params=DwaParams(), clearance=g)
    off = dwa_step(st, path, mv, params=DwaParams(filter_evade_movers=False), clearance=g)
    assert off.v_mps == 0.0 and not (off.filter_flags == 2).any()
    assert on.filter_flags[np.flatnonzero(on.filter_flags == 2)].size == 1 and on.v_mps > 0.0
    _assert_evasive(g, xy, 0.0, on.v_mps, on.omega_radps, mv, DwaParams().filter, FilterContext())


def test_a_robot_held_inside_the_static_barrier_turns_toward_a_way_out():
    """A robot at rest 5 mm inside the filter's static barrier beside a wall, facing along it: the
    slip tube grows along any translation, so every forward command is refused and it stands. With
    ``filter_unstick_static`` it turns on the spot away from the wall (no translation: it drives into
    nothing); from the heading it turns to a forward command passes the full check. Off: it stands."""
    from spraypath.core.control.safety_filter import slack_of, unstick

    g = _corridor()
    fb = SafetyFilterParams(pose_error_m=0.03, yaw_error_rad=0.02, v_slip=0.05, omega_slip=0.1, v_slip_sigma=0.1,
                            omega_slip_sigma=0.1)
    y = 0.1 + R.radius_m + fb.margin_m + fb.pose_error_m - 0.005  # the wall's face is at y = 0.1 m
    st = RobotState(3.0, y, 0.0, 0.0, 0.0)
    path = np.array([[3.0, y], [8.0, y]])
    f = clearance_field(g)
    f.ensure_disc(np.array([3.0, y]), 2.0)
    fa = f.kernel_args()
    none = np.zeros((0, 5))
    assert slack_of(R.accel_mps2 * 0.1, 0.0, x0=3.0, y0=y, th0=0.0, dt=0.1, robot=R, fa=fa, movers=none, params=fb) < 0
    runs = {}
    for on in (True, False):
        p = DwaParams(filter_unstick_static=on).with_filter(replace(fb, unstick_static=on))
        runs[on] = dwa_step(st, path, None, params=p, clearance=g)
    assert runs[False].v_mps == 0.0 and runs[False].omega_radps == 0.0
    on = runs[True]
    assert on.v_mps == 0.0 and on.omega_radps > 0.0  # on the spot, turning away from the wall below
    assert (on.filter_flags == 2).sum() == 1
    # the heading unstick aims at: the nearest to the target from which the slowest straight command passes
    heads = [k * 2 * np.pi / 36 for k in range(36)]
    ok = [slack_of(R.accel_mps2 * 0.1, 0.0, x0=3.0, y0=y, th0=h, dt=0.1, robot=R, fa=fa, movers=none, params=fb) >= 0
          for h in heads]
    assert not ok[0] and any(ok)
    want = min((h for h, k in zip(heads, ok) if k), key=lambda h: abs(np.remainder(h + np.pi, 2 * np.pi) - np.pi))
    assert 0.0 < want < np.pi  # away from the wall
    # outside the barrier nothing changes: the robot drives on
    st2 = RobotState(3.0, y + 0.03, 0.0, 0.0, 0.0)
    p = DwaParams(filter_unstick_static=True).with_filter(replace(fb, unstick_static=True))
    d = dwa_step(st2, np.array([[3.0, y + 0.03], [8.0, y + 0.03]]), None, params=p, clearance=g)
    assert d.v_mps > 0.0 and not (d.filter_flags == 2).any()
    # a robot still moving, or with commands pending that move it, is left to brake
    flags = np.full(len(on.samples), -1, np.int8)
    order = np.flatnonzero(on.admissible)
    best = int(np.flatnonzero((on.samples[:, 0] == 0.0) & (on.samples[:, 1] == 0.0))[0])
    i, ch = unstick(best, order[:0], flags, on.samples[:, 0], on.samples[:, 1], x0=3.0, y0=y, th0=0.0, v0=0.05,
                    target=np.array([8.0, y]), dt=0.1, robot=R, fa=fa, movers=none, params=fb)
    assert (i, ch) == (best, False)
