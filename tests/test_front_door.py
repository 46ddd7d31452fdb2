"""The front door (core.api): one Problem, and plan / track / spray robot-safe by default, giving the
same answer from the Python API, the CLI and the studio."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree

from spraypath import core
from spraypath.core.api import Problem, plan, spray, track
from spraypath.core.robot import RobotParams
from spraypath.core.safety.profile import SafetyParams

REPO = Path(__file__).resolve().parent.parent


def exact_clearance_m(grid, points_m: np.ndarray, *, reach_m: float = 3.0) -> np.ndarray:
    """Independent oracle: the exact distance [m] from each grid-frame point to the nearest obstacle
    cell's square (brute force over the squares near it), capped at ``reach_m``."""
    occ = grid.resolve_unknown("obstacle").occupancy
    ys, xs = np.nonzero(occ)
    r = grid.resolution
    centres = np.column_stack([(xs + 0.5) * r, (ys + 0.5) * r])
    tree = cKDTree(centres)
    out = np.full(len(points_m), reach_m)
    for i, p in enumerate(np.asarray(points_m, float)):
        idx = tree.query_ball_point(p, reach_m + r)
        if idx:
            d = np.maximum(np.abs(centres[idx] - p) - r / 2, 0.0)
            out[i] = min(reach_m, float(np.hypot(d[:, 0], d[:, 1]).min()))
    return out


def dense(points: np.ndarray, step: float) -> np.ndarray:
    out = [points[:1]]
    for a, b in zip(points[:-1], points[1:]):
        n = max(1, int(np.ceil(np.hypot(*(b - a)) / step)))
        t = np.linspace(0, 1, n + 1)[1:, None]
        out.append(a + t * (b - a))
    return np.vstack(out)


@pytest.fixture(scope="module")
def tunnel():
    return core.load_map("tunnel:7")


def test_plan_with_no_other_argument_keeps_the_default_robots_footprint_clear(tunnel):
    import spraypath

    report = spraypath.plan(tunnel, tunnel.meta["start"], tunnel.meta["goal"])  # the front door, nothing else
    robot = RobotParams()
    assert report.problem.robot == robot and report.problem.safety.profile == "robot"
    assert report.success and report.footprint_clear
    assert report.metrics.unsafe_nodes == 0
    clear = exact_clearance_m(tunnel, dense(report.followed_m, tunnel.resolution / 4))
    assert clear.min() >= robot.radius_m - 1e-9  # the disc swept along the path touches nothing
    assert report.min_clearance_m == pytest.approx(exact_clearance_m(tunnel, report.path.points_m).min(), abs=1e-9)
    assert report.min_clearance_m >= robot.radius_m + robot.margin_m - 1e-9


def test_the_paper_profile_only_when_asked_for(tunnel):
    point = plan(tunnel, safety=SafetyParams(profile="paper"))
    robot = plan(tunnel)
    assert point.success and robot.success
    assert point.min_clearance_m < robot.min_clearance_m  # the point robot hugs the wall


def test_a_problem_without_endpoints_takes_the_maps_own(tunnel):
    pb = Problem(tunnel)
    assert pb.start == tuple(tunnel.meta["start"]) and pb.goal == tuple(tunnel.meta["goal"])
    with pytest.raises(ValueError, match="unknown planner"):
        Problem(tunnel, planner="dijkstra")
    with pytest.raises(TypeError, match="Problem.robot"):
        Problem(tunnel, robot=0.4)  # type: ignore[arg-type]


@pytest.mark.parametrize("planner", ["adaptive", "pipeline"])
def test_python_cli_and_studio_give_the_same_robot_safe_plan(tunnel, planner, tmp_path):
    from spraypath.studio.plan_service import PlanRequest, run_plan

    s, g = tuple(tunnel.meta["start"]), tuple(tunnel.meta["goal"])
    py = plan(tunnel, s, g, planner=planner)
    out = tmp_path / "plan.json"
    cli = subprocess.run([sys.executable, "-m", "spraypath.studio.cli", "plan", "tunnel:7", "--planner", planner, "--out", str(out)],
                         cwd=REPO, capture_output=True, text=True, timeout=300)
    assert cli.returncode == 0, cli.stderr
    doc = json.loads(out.read_text())
    studio = run_plan(PlanRequest(planner, tunnel, s, g, None))
    assert studio.success and doc["success"] and py.success
    assert doc["cells"] == py.path.cells.tolist()
    np.testing.assert_array_equal(np.asarray(studio.final_metrics.to_dict()["path_nodes"] if studio.final_metrics
                                             else studio.result.metrics.path_nodes), py.metrics.path_nodes)
    assert doc["footprint_clear"] is True and studio.safety["footprint_clear"] is True and py.footprint_clear
    assert doc["robot"] == {"radius_m": 0.4, "margin_m": 0.1}
    assert doc["metrics"]["unsafe_nodes"] == py.metrics.unsafe_nodes == 0
    studio_path = studio.export_path_m if planner != "pipeline" else np.asarray(studio.pipeline.final_path_m)
    np.testing.assert_allclose(studio_path, py.path.points_m)


def test_track_drives_the_problems_robot(tunnel):
    small = track(tunnel, seed=3, robot=RobotParams(radius_m=0.3))
    big = track(tunnel, seed=3, robot=RobotParams(radius_m=0.4))
    assert small.run.plan.success and big.run.plan.success
    # the plan keeps each robot's own radius + margin, and the simulator drove that robot
    assert not np.array_equal(np.asarray(small.run.plan.path_m), np.asarray(big.run.plan.path_m))
    for rep, r in ((small, 0.3), (big, 0.4)):
        traj = np.asarray(rep.result.trajectory)[:, 1:3]  # columns t, x, y, yaw, v, omega
        assert exact_clearance_m(tunnel, traj[:: max(1, len(traj) // 400)]).min() >= r - 0.05


def test_spray_plans_for_the_problems_robot(tunnel):
    a = spray(tunnel, robot=RobotParams(radius_m=0.3))
    b = spray(tunnel, robot=RobotParams(radius_m=0.45))
    assert a.plan is not None and b.plan is not None and a.plan.footprint_clear and b.plan.footprint_clear
    assert a.plan.problem.robot.radius_m == 0.3 and b.plan.problem.robot.radius_m == 0.45
    assert not np.array_equal(a.plan.followed_m, b.plan.followed_m)
    assert 0.0 < a.to_dict()["coverage"] <= 1.0


def test_the_animate_tabs_runs_use_the_tabs_robot():
    from spraypath.studio.anim.runs import compute

    g = core.load_map("tunnel:7")
    s, t = tuple(g.meta["start"]), tuple(g.meta["goal"])
    runs = {r: compute("astar", g, s, t, robot=RobotParams(radius_m=r)) for r in (0.3, 0.45)}
    for r, run in runs.items():
        res = run.plan
        assert res.success
        assert exact_clearance_m(g, res.path_m).min() >= r - 1e-9  # the A* shown is the robot's own search
    assert runs[0.3].plan.path_cells.tolist() != runs[0.45].plan.path_cells.tolist()
    q = {r: compute("qlearning", g, s, t, robot=RobotParams(radius_m=r)) for r in (0.3, 0.45)}
    assert all(run.pipeline.params.robot.radius_m == r for r, run in q.items())
    assert q[0.3].pipeline.final_path_cells.tolist() != q[0.45].pipeline.final_path_cells.tolist()


@pytest.mark.slow
def test_the_dwa_animation_and_the_comparison_drive_the_tabs_robot():
    from spraypath.studio.anim.runs import compute, condition_pair

    g = core.load_map("tunnel:7")
    s, t = tuple(g.meta["start"]), tuple(g.meta["goal"])
    a = compute("dwa", g, s, t, seed=3, robot=RobotParams(radius_m=0.3)).tracking
    b = compute("dwa", g, s, t, seed=3, robot=RobotParams(radius_m=0.4)).tracking
    assert a.plan.success and b.plan.success
    assert not np.array_equal(np.asarray(a.plan.path_m), np.asarray(b.plan.path_m))
    pair = condition_pair(g, s, t, seed=3, conditions=("nominal", "combined"), robot=RobotParams(radius_m=0.4))
    assert all(np.array_equal(np.asarray(r.plan.path_m), np.asarray(b.plan.path_m)) for r in pair)


def test_old_planresult_names_on_the_report_warn_and_still_answer(tunnel):
    report = plan(tunnel)
    with pytest.warns(DeprecationWarning, match="report.path.cells"):
        cells = report.path_cells
    np.testing.assert_array_equal(cells, report.path.cells)
    with pytest.warns(DeprecationWarning, match="report.search.trace"):
        assert report.trace is report.search.trace
    with pytest.warns(DeprecationWarning, match="followed_m"):
        np.testing.assert_array_equal(report.path_m, report.path.points_m)


def test_the_compare_and_spray_tabs_use_the_tabs_robot(tunnel):
    from spraypath.studio.anim.compare_runs import run_entry
    from spraypath.studio.panels.spray import compute_spray
    from spraypath.core.spray import SprayParams

    s, g = tuple(tunnel.meta["start"]), tuple(tunnel.meta["goal"])
    paths = {}
    for r in (0.3, 0.45):
        e = run_entry(tunnel, s, g, "adaptive", planner_params={"RobotParams": RobotParams(radius_m=r)})
        assert e.success
        assert exact_clearance_m(tunnel, np.asarray(e.path_m)).min() >= r - 1e-9
        paths[r] = np.asarray(e.path_m)
    assert not np.array_equal(paths[0.3], paths[0.45])
    # the spray tab's stand-off pass keeps the tab's robot off the rib: a wider robot, a farther route
    path = plan(tunnel, planner="pipeline").followed_m
    near = compute_spray(tunnel, path, SprayParams(), "standoff", robot=RobotParams(radius_m=0.3))
    far = compute_spray(tunnel, path, SprayParams(), "standoff", robot=RobotParams(radius_m=0.45))
    for run, r in ((near, 0.3), (far, 0.45)):
        route = np.asarray(run.pass_result.path_m)
        assert exact_clearance_m(tunnel, route[:: max(1, len(route) // 300)]).min() >= r - 1e-6
    assert not np.array_equal(np.asarray(near.pass_result.path_m), np.asarray(far.pass_result.path_m))


def test_track_under_disturbances_defaults_to_every_strategy_with_the_disturbances_bounds(tunnel, monkeypatch):
    """``track(..., disturbances=...)`` hands the simulator the safety filter with the worst-case
    bounds of those disturbances, the delay compensated, beta, the lower heuristic weight and the EKF;
    a DWA the caller gives keeps its own settings but never a narrower filter bound."""
    import importlib

    from spraypath.core.control.disturbances import Actuation, Disturbances, PoseNoise, SmallObstacles
    from spraypath.core.control.dwa import DwaParams
    from spraypath.core.control.safety_filter import bounds_for

    tr = importlib.import_module("spraypath.core.control.tracking_run")  # the module, not the function
    seen = []

    class Stop(Exception):
        pass

    def capture(grid, scenario, **kw):
        seen.append((grid, kw))
        raise Stop

    monkeypatch.setattr(tr, "simulate_disturbed", capture)
    dist = Disturbances(pose=PoseNoise(sigma_xy_m=0.05, sigma_yaw_rad=0.02), actuation=Actuation(delay_steps=2),
                        small=SmallObstacles(count=1), seed=4)
    for dwa in (None, DwaParams(n_v=11, filter_pose_error_m=0.5)):
        with pytest.raises(Stop):
            track(tunnel, seed=3, disturbances=dist, dwa=dwa)
    (grid, default), (_, given) = seen
    need = bounds_for(dist, resolution_m=grid.resolution)
    d = default["dwa"]
    assert d.safety_filter and d.latency_steps == 2 and d.w_speed_change > 0
    assert d.filter.pose_error_m == pytest.approx(need.pose_error_m) and need.pose_error_m > 0.15  # 3.44 x 5 cm
    assert d.filter.blind_range_m == pytest.approx(need.blind_range_m) and 0.5 < need.blind_range_m < 1.0
    assert d.filter.yaw_error_rad == pytest.approx(0.06)
    assert default["advice"].beta and default["advice"].low_confidence and default["estimator"] is not None
    g = given["dwa"]
    assert g.n_v == 11 and g.latency_steps == 0 and g.w_speed_change == 0.0  # the caller's DWA as given
    assert g.filter.pose_error_m == 0.5  # wider than needed: kept
    assert g.filter.yaw_error_rad == pytest.approx(need.yaw_error_rad)
    assert g.filter.blind_range_m == pytest.approx(need.blind_range_m)
    assert not given["advice"].active and given["estimator"] is None
