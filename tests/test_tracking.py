"""Tracking in a world with moving and unknown obstacles (Sec 2.4, 4.4): the paper's scenario on
random, MovingAI and ROS maps, obstacles appearing ahead, dead ends, the world model, the CLI."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy import ndimage

from spraypath.core.control import (
    DwaParams,
    MovingObstacle,
    RobotParams,
    RobotState,
    ScenarioParams,
    SimParams,
    World,
    paper_scenario,
    plan_for_tracking,
    run_tracking,
    simulate,
)
from spraypath.core.clearance import clearance_field
from spraypath.core.control.dwa import RecoveryParams
from spraypath.core.control.path import TrackPath
from spraypath.core.control.scenario import cspace_grid, make_replanner
from spraypath.core.control.simulate import EVENT_KINDS
from spraypath.core.grid import GridMap
from spraypath.core.io import load_map, load_movingai_scen

R = RobotParams()


def check_run(run, *, dwa: DwaParams = DwaParams()) -> None:
    """Independent checks of a finished run: goal, no contact with the true world, limits kept."""
    res, sc = run.result, run.scenario
    assert res is not None, run.plan.reason
    assert res.metrics.reason == "goal", [(e.t_s, e.kind, e.detail) for e in res.events]
    assert res.success and res.metrics.collisions == 0
    tr = res.trajectory
    true = sc.world.true_grid
    # oracle: exact distance to every obstacle square of the TRUE map at every recorded pose
    assert true.clearance_at(tr[:, 1:3]).min() >= R.radius_m
    if len(sc.world.movers):
        d = np.hypot(*(res.mover_positions - tr[:, None, 1:3]).transpose(2, 0, 1)) - res.mover_radii
        assert d.min() >= R.radius_m
    # the dynamic window was honoured: limits and accelerations
    v, w = tr[:, 4], tr[:, 5]
    assert v.min() >= -1e-12 and v.max() <= R.v_max_mps + 1e-9 and np.abs(w).max() <= R.omega_max_radps + 1e-9
    assert np.abs(np.diff(v)).max() <= R.accel_mps2 * dwa.dt_s + 1e-9
    assert np.abs(np.diff(w)).max() <= R.alpha_radps2 * dwa.dt_s + 1e-9
    assert np.hypot(*(tr[-1, 1:3] - res.goal_m)) <= SimParams().goal_tolerance_m + 1e-9
    assert {e.kind for e in res.events} <= set(EVENT_KINDS)
    assert res.fan.shape[1] <= 15


def far_pair(grid: GridMap, seed: int, max_m: float) -> tuple[tuple[int, int], tuple[int, int]]:
    """Two cells of the largest free region (for the robot), about ``max_m`` apart."""
    free = (clearance_field(grid).centre_clearance_m >= R.radius_m + 0.2) & grid.known_free
    lab, _ = ndimage.label(free)
    big = np.argmax(np.bincount(lab.ravel())[1:]) + 1
    ys, xs = np.nonzero(lab == big)
    rng = np.random.default_rng(seed)
    i = int(rng.integers(len(xs)))
    d = np.hypot(xs - xs[i], ys - ys[i]) * grid.resolution
    j = int(np.argmax(np.where(d <= max_m, d, -1.0)))
    return (int(xs[i]), int(ys[i])), (int(xs[j]), int(ys[j]))


# ---------------------------------------------------------------- the paper's scenario, 20 seeds
RANDOM_CASES = [("random:30:0.1:1", 0), ("random:30:0.1:2", 1), ("random:30:0.15:3", 2), ("random:40:0.15:5", 3),
                ("random:30:0.2:7", 4), ("random:30:0.1:9", 5), ("random:40:0.1:11", 6), ("random:30:0.15:13", 7)]


@pytest.mark.parametrize("spec, seed", RANDOM_CASES)
def test_paper_scenario_random_maps(spec, seed):
    g = load_map(spec)
    run = run_tracking(g, g.meta["start"], g.meta["goal"], seed=seed)
    check_run(run)


MOVINGAI_CASES = [("arena.map", "arena.map.scen", k) for k in range(4)] + [
    ("random-32-32-20.map", "random-32-32-20-random-1.scen", k) for k in range(4)]


@pytest.mark.parametrize("map_name, scen_name, k", MOVINGAI_CASES)
def test_paper_scenario_movingai_maps(movingai_dir, map_name, scen_name, k):
    g = load_map(movingai_dir / map_name)
    scen = [s for s in load_movingai_scen(movingai_dir / scen_name) if s.optimal_length > 20][::7][k]
    run = run_tracking(g, scen.start, scen.goal, seed=10 + k)
    check_run(run)


ROS_CASES = [("depot.yaml", 0, 14.0), ("depot.yaml", 1, 14.0), ("depot.yaml", 2, 14.0), ("tb3_sandbox.yaml", 3, 6.0)]


@pytest.mark.parametrize("map_name, seed, span_m", ROS_CASES)
def test_paper_scenario_ros_maps(ros_maps_dir, map_name, seed, span_m):
    """0.05 m/cell: the 0.8 m robot is 16 cells across."""
    g = load_map(ros_maps_dir / map_name)
    s, t = far_pair(g, seed, span_m)
    run = run_tracking(g, s, t, seed=seed)
    check_run(run)


@pytest.mark.parametrize("seed", [0, 1])
def test_paper_scenario_tunnel(seed):
    g = load_map("tunnel:7")
    run = run_tracking(g, g.meta["start"], g.meta["goal"], seed=seed)
    check_run(run)
    assert len(run.scenario.world.movers) == 1 and len(run.scenario.static_cells) > 0
    kinds = [e.kind for e in run.result.events]
    assert "sensed" in kinds and "replan" in kinds  # the unknown obstacle was on the path


# ---------------------------------------------------------------- the mover meets the robot
def test_mover_meets_the_robot_and_is_avoided():
    """Sec 4.4's point is that the DWA avoids a moving obstacle: the mover must actually come close.
    Its crossing is timed by a mover-free dry run; timed by a fixed 0.8 m/s instead, the faster DWA
    robot was past the crossing first and the mover stayed > 1.4 m away on most seeds of this map."""
    g = load_map("tunnel:7")
    gaps = []
    for seed in range(4):
        run = run_tracking(g, g.meta["start"], g.meta["goal"], seed=seed)
        check_run(run)  # goal, no contact with the map or the mover
        assert len(run.scenario.world.movers) == 1
        assert any("the dry run" in n for n in run.scenario.notes), run.scenario.notes
        gaps.append(run.result.metrics.min_clearance_moving_m - R.radius_m)  # surface to surface
    assert sum(gap < 0.8 for gap in gaps) >= 3, gaps


@pytest.mark.parametrize("seed", [0, 3])
def test_dry_run_stops_past_the_latest_crossing_and_times_the_mover_as_a_full_one(seed):
    """The dry run only times the mover, so it ends (``until_m``) once the robot is past the
    latest possible crossing: the drive up to there is the full dry run's, and the mover is the one
    a dry run to the goal would have timed."""
    from dataclasses import replace

    from spraypath.core.control.scenario import timed_scenario

    g = load_map("tunnel:7")
    pp = plan_for_tracking(g, g.meta["start"], g.meta["goal"])
    p, d = ScenarioParams(), DwaParams()
    planner = make_replanner(robot=R, margin_m=d.safety_margin_m)
    sc0 = paper_scenario(g, pp.path_m, seed=seed, params=p, robot=R)
    w0 = replace(sc0.world, movers=())
    until = p.mover_fraction[1] * TrackPath.from_points(sc0.path_m).length_m + p.arrival_match_m + 1.0
    run = dict(robot=R, dwa=d, sim=SimParams(record_fan=False), planner=planner)
    full = simulate(g, w0, sc0.path_m, sc0.start_state, sc0.goal_m, **run)
    short = simulate(g, w0, sc0.path_m, sc0.start_state, sc0.goal_m, until_m=until, **run)
    assert full.metrics.reason == "goal" and short.metrics.reason == "passed"
    assert short.events[-1].kind == "passed" and "passed" in EVENT_KINDS
    n = len(short.trajectory)
    assert n < 0.8 * len(full.trajectory)
    assert np.array_equal(short.trajectory, full.trajectory[:n])
    assert TrackPath.from_points(sc0.path_m).project(short.trajectory[-1, 1:3])[0] >= until
    timed = timed_scenario(g, pp.path_m, seed=seed, robot=R, dwa=d, scenario=p, planner=planner)
    ref = paper_scenario(g, pp.path_m, seed=seed, params=p, robot=R, arrival=full.trajectory[:, :3])
    assert timed.world.movers == ref.world.movers and timed.notes == ref.notes
    with pytest.raises(ValueError, match="until_m"):
        simulate(g, w0, sc0.path_m, sc0.start_state, sc0.goal_m, until_m=-1.0, **run)


def test_mover_is_on_the_path_when_the_dry_run_robot_passes():
    """``arrival`` times the mover: at the dry run's time of nearest approach it is on the crossing
    (closed-form route, no robot to yield to), for back-and-forth and one-way movers alike."""
    g = load_map("tunnel:7")
    pp = plan_for_tracking(g, g.meta["start"], g.meta["goal"])
    path = TrackPath.from_points(pp.path_m)
    # a fake dry run: along the path at 0.37 m/s (slower than the 0.8 m/s default guess)
    t = np.linspace(0.0, path.length_m / 0.37, 2000)
    arrival = np.column_stack([t, path.points_at(t * 0.37)])
    for repeat in ("pingpong", "once"):
        p = ScenarioParams(mover_repeat=repeat)
        guess = paper_scenario(g, pp.path_m, seed=5, params=p)
        sc = paper_scenario(g, pp.path_m, seed=5, params=p, arrival=arrival)
        assert np.array_equal(sc.crossing_m, guess.crossing_m)  # only the timing changes
        m = sc.world.movers[0]
        s_cross = path.project(sc.crossing_m)[0]
        assert np.hypot(*(m.route_state(s_cross / 0.37)[0] - sc.crossing_m)) < 0.05
        # without a dry run: on the crossing when a robot at arrival_speed_mps would be
        t_guess = s_cross / p.arrival_speed_mps
        assert np.hypot(*(guess.world.movers[0].route_state(t_guess)[0] - sc.crossing_m)) < 0.05
        assert m != guess.world.movers[0]
    with pytest.raises(ValueError, match="arrival"):
        paper_scenario(g, pp.path_m, seed=5, arrival=np.zeros((3, 2)))
    with pytest.raises(ValueError, match="mover_timing"):
        ScenarioParams(mover_timing="guess")


# ---------------------------------------------------------------- scenario placement
def test_scenario_is_deterministic_and_placed_relative_to_the_path():
    g = load_map("tunnel:7")
    pp = plan_for_tracking(g, g.meta["start"], g.meta["goal"])
    a = paper_scenario(g, pp.path_m, seed=3)
    b = paper_scenario(g, pp.path_m, seed=3)
    c = paper_scenario(g, pp.path_m, seed=4)
    assert np.array_equal(a.static_cells, b.static_cells) and a.world.movers == b.world.movers
    assert not np.array_equal(a.static_cells, c.static_cells) or a.world.movers != c.world.movers
    path = TrackPath.from_points(pp.path_m)
    L = path.length_m
    for sc in (a, c):
        p = ScenarioParams()
        s_static = path.project(sc.static_centre_m)[0] / L
        s_cross = path.project(sc.crossing_m)[0] / L
        assert p.static_fraction[0] - 1e-6 <= s_static <= p.static_fraction[1] + 1e-6
        assert p.mover_fraction[0] - 1e-6 <= s_cross <= p.mover_fraction[1] + 1e-6
        assert not g.occupancy[sc.static_cells[:, 1], sc.static_cells[:, 0]].any()  # unknown = free on the known map
        centres = g.cell_to_grid_m(sc.static_cells)
        for end in (pp.path_m[0], pp.path_m[-1]):
            assert np.hypot(*(centres - end).T).min() > R.radius_m + p.endpoint_clearance_m
        # never makes the goal unreachable for the robot's footprint
        true_cs = cspace_grid(sc.world.true_grid, R.radius_m + DwaParams().safety_margin_m)
        from spraypath.core.planners import plan

        start = tuple(int(v) for v in g.world_to_cell(pp.path_m[0]))
        goal = tuple(int(v) for v in g.world_to_cell(pp.path_m[-1]))
        assert plan(true_cs, start, goal, planner="traditional").success
        m = sc.world.movers[0]
        assert m.mode == "waypoints" and len(m.waypoints_m) == 2


def test_scenario_bad_arguments():
    g = load_map("tunnel:7")
    with pytest.raises(ValueError, match="seed"):
        paper_scenario(g, np.array([[1.0, 1.0], [2.0, 1.0]]), seed=1.5)
    with pytest.raises(ValueError, match="static_fraction"):
        ScenarioParams(static_fraction=(0.7, 0.4))
    with pytest.raises(ValueError, match="mover_radius_m"):
        ScenarioParams(mover_radius_m=0.0)
    with pytest.raises(ValueError, match="start"):
        run_tracking(g, (0, 0), g.meta["goal"], seed=1)  # the corner cell is rock


# ---------------------------------------------------------------- obstacles appearing ahead
def corridor_world(block_rows: range, *, length=200, width=30, res=0.1) -> tuple[GridMap, World, np.ndarray]:
    occ = np.zeros((width + 2, length), bool)
    occ[0, :] = occ[-1, :] = True
    g = GridMap(occ, resolution=res)
    y_mid = (width + 2) * res / 2
    path = np.array([[0.6, y_mid], [(length - 6) * res, y_mid]])
    cells = np.array([(x, y) for x in range(100, 104) for y in block_rows])
    return g, World(known=g, unknown_cells=cells), path


def test_obstacle_blocking_the_whole_corridor_stops_the_robot_without_contact():
    g, world, path = corridor_world(range(1, 31))
    start = RobotState(path[0, 0], path[0, 1], 0.0)
    res = simulate(g, world, path, start, planner=make_replanner(), sim=SimParams(timeout_s=40.0))
    kinds = [e.kind for e in res.events]
    assert "sensed" in kinds and "replan" in kinds and "collision" not in kinds
    assert res.metrics.reason in ("stuck", "timeout") and not res.success
    assert world.true_grid.clearance_at(res.trajectory[:, 1:3]).min() >= R.radius_m
    assert res.trajectory[:, 1].max() < 10.0 - R.radius_m  # stopped in front of it


@pytest.mark.parametrize("with_planner", [True, False])
def test_obstacle_appearing_ahead_is_avoided_or_the_robot_stops(with_planner):
    """Half the corridor blocked by an unknown obstacle: with a planner the robot re-plans round it;
    without one the DWA and its recoveries have to manage. Never a collision."""
    g, world, path = corridor_world(range(1, 17))
    start = RobotState(path[0, 0], path[0, 1], 0.0)
    res = simulate(g, world, path, start, planner=make_replanner() if with_planner else None,
                   sim=SimParams(timeout_s=60.0))
    assert "collision" not in [e.kind for e in res.events]
    assert world.true_grid.clearance_at(res.trajectory[:, 1:3]).min() >= R.radius_m
    if with_planner:
        assert res.success and res.metrics.replans >= 1
    else:
        assert res.metrics.reason in ("goal", "stuck", "timeout")


def test_late_sensing_still_no_contact():
    """A short sensor range (2 m, just above the 1.125 m braking distance + horizon)."""
    g, world, path = corridor_world(range(1, 31))
    world = World(known=g, unknown_cells=world.unknown_cells, sensor_range_m=2.0)
    res = simulate(g, world, path, RobotState(path[0, 0], path[0, 1], 0.0), sim=SimParams(timeout_s=30.0))
    assert "collision" not in [e.kind for e in res.events]
    assert world.true_grid.clearance_at(res.trajectory[:, 1:3]).min() >= R.radius_m


# ---------------------------------------------------------------- stuck detection and recovery
def dead_end() -> tuple[GridMap, np.ndarray]:
    """A corridor ending in a wall; the goal is beyond it, reached by a loop round the top. The
    path handed to the robot goes straight through the wall (a stale plan)."""
    occ = np.zeros((60, 120), bool)
    occ[0, :] = occ[-1, :] = True
    occ[:, 0] = occ[:, -1] = True
    occ[:40, 60:64] = True  # the wall: open above y = 4 m
    occ[20:24, 10:60] = True  # the corridor's roof, so the way round is a real detour
    g = GridMap(occ, resolution=0.1)
    path = np.array([[1.0, 1.0], [10.0, 1.0]])
    return g, path


def test_stuck_in_a_dead_end_is_detected_and_recovered_by_replanning():
    g, path = dead_end()
    world = World(known=g)
    res = simulate(g, world, path, RobotState(1.0, 1.0, 0.0), planner=make_replanner(),
                   sim=SimParams(timeout_s=120.0))
    kinds = [e.kind for e in res.events]
    assert "stuck" in kinds and "recovered" in kinds and "replan" in kinds
    stuck = [e for e in res.events if e.kind == "stuck"]
    assert "escape" in stuck[0].detail  # the first recovery tried is the escape
    assert res.success, [(e.t_s, e.kind, e.detail) for e in res.events]
    assert g.clearance_at(res.trajectory[:, 1:3]).min() >= R.radius_m


def test_stuck_without_a_way_out_gives_up_without_contact():
    g, path = dead_end()
    occ = g.occupancy.copy()
    occ[:, 60:64] = True  # close the top as well: the goal is unreachable
    g = g.with_occupancy(occ)
    rec = RecoveryParams(stuck_window_s=3.0, max_recoveries=3)
    res = simulate(g, World(known=g), path, RobotState(1.0, 1.0, 0.0), planner=make_replanner(), recovery=rec,
                   sim=SimParams(timeout_s=120.0))
    kinds = [e.kind for e in res.events]
    assert kinds.count("stuck") == 4 and "giving up" in [e for e in res.events if e.kind == "stuck"][-1].detail
    assert res.metrics.reason == "stuck" and not res.success
    assert "collision" not in kinds
    assert g.clearance_at(res.trajectory[:, 1:3]).min() >= R.radius_m
    assert set(res.modes) >= {"rotate", "dwa"}


# ---------------------------------------------------------------- the world
def test_waypoint_motion_closed_form():
    m = MovingObstacle((0, 0), waypoints_m=((0.0, 0.0), (2.0, 0.0)), speed_mps=1.0)
    assert m.route_state(0.5)[0] == pytest.approx([0.5, 0.0])
    p, v = m.route_state(2.5)  # pingpong: on the way back
    assert p == pytest.approx([1.5, 0.0]) and v == pytest.approx([-1.0, 0.0])
    once = MovingObstacle((0, 0), waypoints_m=((0.0, 0.0), (2.0, 0.0)), speed_mps=1.0, repeat="once")
    p, v = once.route_state(5.0)
    assert p == pytest.approx([2.0, 0.0]) and v == pytest.approx([0.0, 0.0])
    cyc = MovingObstacle((0, 0), waypoints_m=((0.0, 0.0), (2.0, 0.0), (2.0, 2.0)), speed_mps=1.0, repeat="cycle")
    L = 4 + math.sqrt(8)
    assert cyc.route_state(L + 0.5)[0] == pytest.approx([0.5, 0.0])
    with pytest.raises(ValueError, match="repeat"):
        MovingObstacle((0, 0), waypoints_m=((0, 0), (1, 0)), repeat="bounce")
    with pytest.raises(ValueError, match="radius_m"):
        MovingObstacle((0, 0), radius_m=-1.0)


def test_bouncing_mover_stays_in_free_space():
    g = load_map("random:30:0.1:1")
    world = World(known=g, movers=(MovingObstacle((2.5, 2.5), (0.9, 0.55), radius_m=0.3),))
    ws = world.initial_state()
    pos = []
    for _ in range(1500):
        ws.step(0.05)
        pos.append(ws.positions[0].copy())
    pos = np.array(pos)
    assert g.clearance_at(pos).min() >= 0.3 - 1e-9
    assert (pos >= 0.3 - 1e-9).all() and (pos <= 30 - 0.3 + 1e-9).all()
    assert np.hypot(*(pos[-1] - pos[0])) > 1.0  # it really moves


def test_sensing_range_and_yielding_movers():
    g = GridMap(np.zeros((40, 40), bool), resolution=0.25)
    world = World(known=g, unknown_cells=np.array([[20, 20], [39, 39]]),
                  movers=(MovingObstacle((0, 0), waypoints_m=((2.0, 5.0), (8.0, 5.0)), speed_mps=1.0),),
                  sensor_range_m=2.0)
    ws = world.initial_state()
    centre = g.cell_to_grid_m((20, 20))
    assert len(ws.sense(centre + [2.5, 0.0])) == 0  # square edge at 2.375 m
    assert ws.sense(centre + [2.1, 0.0]).tolist() == [[20, 20]]
    assert len(ws.sense(centre)) == 0  # already sensed
    assert len(ws.visible_movers(np.array([2.0, 9.0]))) == 0
    assert len(ws.visible_movers(np.array([2.0, 7.0]))) == 1
    # a robot standing on the route: the mover waits, then turns round
    robot = np.array([3.0, 5.0])
    for _ in range(20):
        ws.step(0.1, robot, 0.4)
    assert np.hypot(*(ws.positions[0] - robot)) >= 0.7
    for _ in range(40):
        ws.step(0.1, robot, 0.4)
    assert ws.positions[0][0] < 2.3 and ws.velocities[0][0] <= 0.0


def test_world_validation():
    g = GridMap(np.zeros((5, 5), bool))
    with pytest.raises(ValueError, match="off the map"):
        World(known=g, unknown_cells=np.array([[7, 0]]))
    with pytest.raises(ValueError, match="sensor_range_m"):
        World(known=g, sensor_range_m=0.0)
    with pytest.raises(ValueError, match="known"):
        World(known="map")


# ---------------------------------------------------------------- determinism, data, CLI
def test_runs_are_deterministic_and_serialisable():
    g = load_map("random:20:0.1:2")
    a = run_tracking(g, g.meta["start"], g.meta["goal"], seed=2)
    b = run_tracking(g, g.meta["start"], g.meta["goal"], seed=2)
    assert np.array_equal(a.result.trajectory, b.result.trajectory)
    assert np.array_equal(a.result.mover_positions, b.result.mover_positions)
    assert [(e.t_s, e.kind) for e in a.result.events] == [(e.t_s, e.kind) for e in b.result.events]
    r = a.result
    n = len(r.trajectory)
    assert r.trajectory.shape == (n, 6) and r.mover_positions.shape[0] == n == len(r.modes) == len(r.targets)
    assert r.fan.shape[:2] == (n, 15) and r.chosen.shape[0] == n
    text = json.dumps(a.to_dict(fan=True))
    d = json.loads(text)
    assert d["metrics"]["success"] is True and len(d["trajectory"]["rows"]) == n


def test_simulate_bad_arguments():
    g = GridMap(np.zeros((10, 10), bool))
    w = World(known=g)
    s = RobotState(1.0, 1.0, 0.0)
    with pytest.raises(ValueError, match="goal_tolerance_m"):
        SimParams(goal_tolerance_m=0.0)
    with pytest.raises(ValueError, match="substeps"):
        SimParams(substeps=0)
    with pytest.raises(ValueError, match="shape"):
        simulate(GridMap(np.zeros((11, 10), bool)), w, np.array([[1.0, 1.0], [5.0, 5.0]]), s)
    with pytest.raises(ValueError, match="start_state"):
        simulate(g, w, np.array([[1.0, 1.0], [5.0, 5.0]]), (1.0, 1.0, 0.0))


def test_cli_track(tmp_path, capsys):
    from spraypath.studio.cli import main

    out = tmp_path / "run.json"
    code = main(["track", "random:30:0.1:1", "--seed", "1", "--out", str(out)])
    text = capsys.readouterr().out
    assert code == 0 and "goal" in text
    d = json.loads(out.read_text())
    assert d["metrics"]["success"] and d["trajectory"]["rows"] and d["events"][-1]["kind"] == "goal"
    # a failed run: the goal is walled off
    from spraypath.core.io import save_map

    occ = np.zeros((10, 20), bool)
    occ[:, 10] = True
    split = tmp_path / "split.npz"
    save_map(GridMap(occ, resolution=1.0), split)
    assert main(["track", str(split), "--start", "2,5", "--goal", "17,5"]) == 1
    capsys.readouterr()
    for bad in (["--start", "nope"], ["--start", "999,0"], ["--goal", "10,5"]):  # not a cell, off the map, a wall
        assert main(["track", str(split), "--start", "2,5", "--goal", "17,5", *bad]) == 2
        err = capsys.readouterr().err
        assert "error" in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_core_tracking_run_is_the_paper_run_or_the_disturbed_one():
    """core.control.tracking_run: nominal = run_tracking (same plan, same trajectory); with a
    condition's disturbances the same plan and scenario, the pedestrians in the world, the note kept,
    and the run = robustness.run_condition's (one disturbed simulation, not a copy)."""
    from spraypath.core.control.scenario import run_tracking
    from spraypath.core.control.tracking_run import tracking_run, tracking_scenario
    from spraypath.core.experiments.robustness import condition_disturbances, dwa_params, run_condition
    from tests._anim_maps import small_tunnel

    g = small_tunnel()
    s, t = g.meta["start"], g.meta["goal"]
    a, b = tracking_run(g, s, t, seed=0), run_tracking(g, s, t, seed=0)
    assert np.array_equal(a.result.trajectory, b.result.trajectory)
    d = condition_disturbances("combined", 2)
    run = tracking_run(g, s, t, seed=2, disturbances=d, dwa=dwa_params("baseline", "combined"), note="combined")
    assert run.scenario.notes[-1] == "combined" and run.result.estimates is not None
    assert sum(m.mode == "wander" for m in run.scenario.world.movers) == d.pedestrians.count
    _, sc = tracking_scenario(g, s, t, seed=2)
    res, world = run_condition(g, sc, condition="combined", seed=2, record_fan=True)
    assert np.array_equal(res.trajectory, run.result.trajectory)
