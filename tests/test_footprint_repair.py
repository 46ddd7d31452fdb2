"""The Q-learning repair (Eq 11-15) for a rectangular robot: unsafe poses measured by the polygon's
clearance in metres, re-planned over (cell, heading) states, and the result clear of every
obstacle by the exact polygon check (and the oracle of tests/test_footprint_polygon.py)."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from spraypath import core
from spraypath.core.clearance.polygon import poses_clearance_m
from spraypath.core.planners.lattice import LatticeParams, plan_lattice
from spraypath.core.safety.qlearning import QLearningParams
from spraypath.core.safety.qlearning_oriented import pose_segments, poses_clearance_cells, repair_oriented
from tests.test_footprint_polygon import (CARRIER, _check_lattice_moves, assert_path_clear, bend_roadway,
                                          oracle_pose_clearance)

HUG = LatticeParams(unsafe_weight=0.0)
"""A lattice that does not seek the margin: its path hugs the walls, so there is something to repair."""


def test_pose_segments_bracket_each_run_with_safe_poses():
    c = np.array([0.05, 0.2, 0.05, 0.06, 0.3, 0.3, 0.01])
    segs = pose_segments(c, 0.1)
    assert [(s.first_index, s.last_index, s.sub_start_index, s.sub_goal_index) for s in segs] == [
        (0, 0, 0, 1), (2, 3, 1, 4), (6, 6, 5, 6)]
    assert segs[0].touches_start and segs[2].touches_goal and not segs[1].touches_start
    assert segs[1].min_clearance_m == pytest.approx(0.05)
    assert pose_segments(np.array([0.2, 0.3]), 0.1) == ()


@pytest.mark.slow
def test_the_repair_on_the_bend_keeps_the_polygon_clear_and_never_closer():
    """On the bending roadway, a wall-hugging lattice path has unsafe poses; the repair accepts
    routes for some of them, leaves fewer unsafe poses and no lower minimum, every move of the
    result is a lattice move or a turn in place where the circumscribed disc is clear, and every
    pose and motion is clear by the oracle."""
    grid, s, g = bend_roadway()
    pb = core.Problem(grid, s, g, robot=CARRIER, planner="pipeline",
                      params=core.PipelineParams(mode="adaptive+q", lattice=HUG))
    rep = core.plan(pb)
    op = rep.oriented
    assert rep.success and op.repair is not None
    assert [st.name for st in rep.stages] == ["lattice", "qlearning"]
    assert rep.stages[1].figures.n_segments == len(op.repair.segments) >= 2
    assert op.repair.n_accepted >= 1 and any("Q-learning repair" in n for n in rep.notes)
    n_before, n_after = int(op.lattice_unsafe.sum()), int(op.path_unsafe.sum())
    assert n_after < n_before
    assert op.path_min_clearance_m >= op.lattice_min_clearance_m - 1e-12
    assert rep.footprint_clear
    _check_lattice_moves(op.repair, op.model.map_grid, CARRIER)
    assert_path_clear(rep)
    # the followed poses are the repaired path's, and what the report says it measured
    assert len(rep.poses_m) == len(op.path_cells)
    exact = poses_clearance_m(op.model.map_grid, CARRIER.footprint, rep.poses_m)
    assert exact.min() == pytest.approx(op.path_min_clearance_m, abs=1e-12)
    assert int(np.count_nonzero(exact < CARRIER.margin_m - 1e-9)) == n_after
    d = rep.to_dict()
    assert d["repairs"] and any(r["accepted"] for r in d["repairs"]) and d["lattice"]["repaired_unsafe_poses"] == n_after


def test_the_repair_is_seeded_and_keeps_the_ends_and_turns_in_place():
    """The same seed gives the same path; the path's first and last pose never move; a turn in
    place of the input outside every segment stays."""
    room = np.ones((60, 80), bool)
    room[3:57, 3:77] = False
    room[3:27, 40:43] = True  # a wall to pass close by
    from spraypath.core.grid import GridMap

    grid = GridMap(room, resolution=0.1)
    west = np.array([8])
    lat = plan_lattice(grid, (20, 30), (60, 30), footprint=CARRIER.footprint, margin_m=0.1,
                       params=LatticeParams(unsafe_weight=0.0, turn_cost_m_per_rad=0.0,
                                            turn_in_place_cost_m_per_rad=0.0), start_bins=west)
    assert lat.success and lat.in_place[0]
    a = repair_oriented(grid, lat.cells, lat.bins, tables=lat.tables, margin_m=0.3)
    b = repair_oriented(grid, lat.cells, lat.bins, tables=lat.tables, margin_m=0.3)
    assert np.array_equal(a.cells, b.cells) and np.array_equal(a.bins, b.bins)
    assert tuple(a.cells[0]) == tuple(lat.cells[0]) and tuple(a.cells[-1]) == tuple(lat.cells[-1])
    assert a.bins[0] == lat.bins[0] and a.bins[-1] == lat.bins[-1]
    assert a.segments and a.in_place[0]  # the turn round at the start is out of reach of the wall
    c0 = poses_clearance_cells(grid, lat.tables, lat.cells, lat.bins, math.inf)
    c1 = poses_clearance_cells(grid, lat.tables, a.cells, a.bins, math.inf)
    assert c1.min() >= c0.min() - 1e-12 and (c1 < 3.0).sum() < (c0 < 3.0).sum()
    other = repair_oriented(grid, lat.cells, lat.bins, tables=lat.tables, margin_m=0.3,
                            params=QLearningParams(seed=5))
    assert other.cells[0].tolist() == a.cells[0].tolist()


@pytest.mark.slow
@pytest.mark.parametrize("hug", [False, True])
def test_every_pose_on_a_5cm_slam_map_is_clear_after_repair_and_smoothing(ros_maps_dir, hug):
    """The full pipeline (lattice, Q-learning repair, B-spline) for the 1 m x 2 m carrier on the
    5 cm depot SLAM map: every pose the robot follows is clear by the exact polygon check and the
    motion check, the twenty closest by the oracle; with a wall-hugging lattice the repair lowers
    the unsafe poses and never the minimum."""
    from spraypath.core.safety.oriented import footprint_endpoints

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        grid = core.load_map(str(ros_maps_dir / "depot.yaml"))
    assert grid.resolution == pytest.approx(0.05)
    s, g = footprint_endpoints(grid, robot=CARRIER)
    params = core.PipelineParams(lattice=HUG) if hug else core.PipelineParams()
    rep = core.plan(core.Problem(grid, s, g, robot=CARRIER, planner="pipeline", params=params))
    op = rep.oriented
    assert rep.success and op.repair is not None and rep.footprint_clear
    mg = op.model.map_grid
    exact = poses_clearance_m(mg, CARRIER.footprint, rep.poses_m)
    assert exact.min() > 0.0
    for i in np.argsort(exact)[:20]:
        assert oracle_pose_clearance(mg, CARRIER, rep.poses_m[i]) > 0.0
    assert op.path_min_clearance_m >= op.lattice_min_clearance_m - 1e-12
    assert int(op.path_unsafe.sum()) <= int(op.lattice_unsafe.sum())
    if hug:
        assert op.repair.n_accepted >= 1 and int(op.path_unsafe.sum()) < int(op.lattice_unsafe.sum())
        _check_lattice_moves(op.repair, mg, CARRIER)


def test_the_caches_follow_the_footprint_and_the_map():
    """The lattice's tables, the repair's masks and the map's fields are cached (the studio's
    first plan after a footprint change builds only the new footprint's): planning A, then B, then
    A again gives A's poses; an edited map gives the poses a cold process gets on it."""
    from spraypath.core.grid import GridMap
    from spraypath.core.planners import lattice
    from spraypath.core.robot import RobotParams
    from spraypath.core.safety import qlearning_oriented

    grid, s, g = bend_roadway()
    other = RobotParams(length_m=1.8, width_m=0.9, offset_m=-0.2)

    def poses(grid_, robot):
        pb = core.Problem(grid_, s, g, robot=robot, planner="pipeline", params=core.PipelineParams(lattice=HUG))
        return core.plan(pb).poses_m

    a = poses(grid, CARRIER)
    b = poses(grid, other)
    assert len(a) != len(b) or not np.allclose(a, b)
    assert np.array_equal(poses(grid, CARRIER), a)
    occ = grid.occupancy.copy()
    y, x = np.argwhere(~occ)[len(np.argwhere(~occ)) // 2]
    occ[y - 1:y + 2, x - 1:x + 2] = True  # an edit: a new map object, as the studio's edits make
    edited = GridMap(occ, resolution=grid.resolution)
    warm = poses(edited, CARRIER)
    lattice._build_tables.cache_clear()
    qlearning_oriented._target_masks_cached.cache_clear()
    cold = poses(GridMap(occ.copy(), resolution=grid.resolution), CARRIER)
    assert np.array_equal(warm, cold)
