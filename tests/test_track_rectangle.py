"""Tracking a rectangular robot (issue 26, item 4): the DWA's rollouts, its safety filter and the
simulator's collisions check the oriented polygon (core/control/footprint_check.py).

The oracle is the one the polygon tests use (tests/test_footprint_polygon.py: exact rational
polygon/square intersection, edge-to-edge distances), knowing nothing of the core's kernels.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from spraypath.core.control.footprint_check import PolygonContacts, poly_point_distance
from spraypath.core.control.robot import RobotState
from spraypath.core.control.simulate import SimParams, simulate
from spraypath.core.control.world import MovingObstacle, World
from spraypath.core.grid import GridMap
from spraypath.core.robot import RobotParams
from tests.test_footprint_polygon import CARRIER, bend_roadway, oracle_pose_clearance, posed


def _trajectory_poses(res) -> np.ndarray:
    return np.asarray(res.trajectory, np.float64)[:, 1:4]


def test_the_tracked_carrier_clears_the_bend_at_every_pose():
    """A 1.7 m roadway with a 60 degree bend and the 1 m x 2 m carrier (the covering disc has no path
    there, tests/test_footprint_polygon.py): tracked with the DWA, it reaches the goal and every pose
    of its trajectory is clear of the rib by the oracle."""
    from spraypath.core.control.scenario import make_replanner, plan_for_tracking

    grid, s, g = bend_roadway()
    pp = plan_for_tracking(grid, s, g, robot=CARRIER)
    assert pp.success and pp.source.startswith("lattice")
    path = pp.path_m
    d = path[1] - path[0]
    st = RobotState(float(path[0, 0]), float(path[0, 1]), math.atan2(d[1], d[0]))
    res = simulate(grid, World(known=grid), path, st, path[-1], robot=CARRIER, sim=SimParams(exact_collisions=True),
                   planner=make_replanner(robot=CARRIER))
    assert res.metrics.collisions == 0 and res.success, res.metrics.reason
    poses = _trajectory_poses(res)
    assert np.ptp(np.unwrap(poses[:, 2])) >= math.radians(45.0)  # it did turn through the bend
    clear = [oracle_pose_clearance(grid, CARRIER, p) for p in poses]
    assert min(clear) > 0.0
    # the simulator's own minimum is the polygon's (exact, so never above the oracle's)
    assert res.metrics.min_clearance_static_m <= min(clear) * grid.resolution + 1e-9


def test_the_paper_scenario_with_the_carrier_never_touches_the_rib():
    """The Sec 4.4 scenario (an unknown obstacle, a mover) through the front door: no at-fault
    collision, and the trajectory's poses are clear by the oracle on the true map; ``to_dict`` gives
    ``poses_m`` [x, y, yaw] per control step and the footprint."""
    from spraypath import core

    grid, s, g = bend_roadway(width_m=2.5)
    rep = core.track(grid, s, g, robot=CARRIER, seed=1)
    r = rep.run.result
    assert r is not None and r.metrics.collisions == 0
    # the unknown obstacle leaves the body a way round (the scenario checks it with the heading-aware
    # lattice, not the inscribed disc) and the carrier gets there
    assert r.metrics.success, r.metrics.reason
    true_grid = rep.run.scenario.world.true_grid
    poses = _trajectory_poses(r)
    assert len(poses) > 20 and np.hypot(*(poses[-1, :2] - poses[0, :2])) > 3.0  # it went somewhere
    assert min(oracle_pose_clearance(true_grid, CARRIER, p) for p in poses) > 0.0
    d = rep.to_dict()
    want = np.c_[grid.to_map_frame(poses[:, :2]), grid.yaw_to_map_frame(poses[:, 2])]
    assert np.allclose(np.asarray(d["poses_m"]), want, atol=1e-4)
    assert d["robot"]["length_m"] == 2.0 and d["robot"]["footprint"] == "oriented polygon"


def _corner_world(res: float = 0.1):
    """An open floor; the robot drives +x along y = 2 m to x = 4 m; one unknown cell (never sensed:
    the sensor reaches 1 cm) sits where the carrier's front-right corner sweeps at the end, 0.37-0.47 m
    right of the centre line and 0.5-0.6 m beyond the goal, which no disc of the inscribed radius
    (0.5 m) centred on the line before the goal comes within 0.54 m of."""
    occ = np.zeros((40, 80), bool)
    grid = GridMap(occ, resolution=res, name="floor")
    goal = np.array([4.0, 2.0])
    cell = grid.world_to_cell(goal + np.array([0.55, -0.42]))
    world = World(known=grid, unknown_cells=np.array([cell]), sensor_range_m=0.01)
    path = np.array([[1.5, 2.0], [4.0, 2.0]])
    return grid, world, path, goal, cell


def test_the_simulator_sees_a_corner_only_contact_the_inscribed_disc_misses():
    grid, world, path, goal, cell = _corner_world()
    st = RobotState(1.5, 2.0, 0.0)
    sim = SimParams(goal_tolerance_m=0.05, exact_collisions=True)
    disc = simulate(grid, world, path, st, goal, robot=RobotParams(radius_m=CARRIER.inscribed_radius_m), sim=sim)
    assert disc.success and disc.metrics.collisions == 0
    rect = simulate(grid, world, path, st, goal, robot=CARRIER, sim=sim)
    assert rect.metrics.reason == "collision" and rect.metrics.collisions == 1
    (c,) = rect.contacts
    assert c.kind == "static"
    # the oracle agrees the body meets that square where the simulator stopped it, and the inscribed
    # disc there does not
    end = _trajectory_poses(rect)[-1]
    gx, gy = grid.world_to_grid(end[:2])
    P = posed(CARRIER.footprint.vertices_m / grid.resolution, gx, gy, end[2])
    from tests.test_footprint_polygon import oracle_distance

    assert oracle_distance(P, int(cell[0]), int(cell[1])) == 0.0
    sq_lo = grid.cell_to_grid_m(cell) - 0.5 * grid.resolution
    near = np.clip(end[:2], sq_lo, sq_lo + grid.resolution)
    assert np.hypot(*(near - end[:2])) > CARRIER.inscribed_radius_m


@pytest.mark.parametrize("seed", [0, 1])
def test_polygon_contacts_are_the_oracles(seed):
    """The simulator's polygon clearances against an independent computation on random poses: the
    squares by the oracle, a mover's disc by brute-force sampling of the polygon's boundary."""
    rng = np.random.default_rng(seed)
    occ = rng.random((30, 30)) < 0.05
    grid = GridMap(occ, resolution=0.2, name="rand")
    world = World(known=grid)
    pc = PolygonContacts(world, CARRIER)
    poses = np.c_[rng.uniform(1.0, 5.0, (40, 2)), rng.uniform(-math.pi, math.pi, 40)]
    got = pc.static(poses)
    for p, c in zip(poses, got):
        o = oracle_pose_clearance(grid, CARRIER, p, pad=100.0)
        if o == 0.0:
            assert c == 0.0
        else:
            assert c == pytest.approx(o * grid.resolution, abs=1e-9)
    # movers: distance from the polygon to a disc's centre, less its radius
    for p in poses[:10]:
        q = p[:2] + rng.uniform(-2.0, 2.0, 2)
        pv = CARRIER.footprint.posed(*p)
        t = np.linspace(0.0, 1.0, 4001)[:, None]
        bd = np.vstack([a + t * (b - a) for a, b in zip(pv, np.roll(pv, -1, axis=0))])
        inside = all((b[0] - a[0]) * (q[1] - a[1]) - (b[1] - a[1]) * (q[0] - a[0]) >= 0
                     for a, b in zip(pv, np.roll(pv, -1, axis=0)))
        want = 0.0 if inside else float(np.hypot(*(bd - q).T).min())
        assert poly_point_distance(np.ascontiguousarray(pv), q[0], q[1]) == pytest.approx(want, abs=1e-3)
        assert pc.movers(p, q[None, :], np.array([0.3]))[0] == pytest.approx(want - 0.3, abs=1e-3)


def test_a_mover_touching_only_the_corner_is_a_contact():
    """A standing mover just off the front-right corner's path: the inscribed disc passes it, the
    carrier's body meets it (the mover counts as a contact with the polygon, exact)."""
    occ = np.zeros((40, 80), bool)
    grid = GridMap(occ, resolution=0.1, name="floor")
    goal = np.array([4.0, 2.0])
    mover = MovingObstacle(position_m=(4.0 + 0.55, 2.0 - 0.42 - 0.1), radius_m=0.1)
    world = World(known=grid, movers=(mover,), sensor_range_m=0.01, movers_yield=False)
    path = np.array([[1.5, 2.0], [4.0, 2.0]])
    st = RobotState(1.5, 2.0, 0.0)
    sim = SimParams(goal_tolerance_m=0.05, exact_collisions=True)
    disc = simulate(grid, world, path, st, goal, robot=RobotParams(radius_m=CARRIER.inscribed_radius_m), sim=sim)
    assert disc.metrics.collisions == 0 and disc.metrics.min_clearance_moving_m > 0.0
    rect = simulate(grid, world, path, st, goal, robot=CARRIER, sim=sim)
    assert rect.metrics.reason == "collision" and rect.contacts and rect.contacts[0].kind in ("mover", "struck")


def test_the_scenario_leaves_the_body_a_way_past_its_unknown_obstacle():
    """On the 2.5 m bend roadway the unknown obstacle the scenario places leaves the inscribed disc
    room on every try; the scenario keeps only a placement where the 1 m x 2 m body has a
    heading-aware path on the true map that keeps the DWA's margin (the planner's own exact check)."""
    from spraypath.core.control import DwaParams
    from spraypath.core.control.scenario import paper_scenario, plan_for_tracking
    from spraypath.core.safety.oriented import plan_oriented
    from spraypath.core.safety.profile import SafetyParams

    grid, s, g = bend_roadway(width_m=2.5)
    pp = plan_for_tracking(grid, s, g, robot=CARRIER)
    placed = 0
    for seed in (1, 2):
        sc = paper_scenario(grid, pp.path_m, seed=seed, robot=CARRIER)
        if not len(sc.static_cells):
            continue
        placed += 1
        op = plan_oriented(sc.world.true_grid, s, g, robot=CARRIER, safety=SafetyParams(profile="robot"))
        assert op.success and op.min_clearance_m >= DwaParams().safety_margin_m
    assert placed >= 1
