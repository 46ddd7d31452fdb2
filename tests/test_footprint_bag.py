"""ROS 2 bags carry the robot's heading: each ``/plan`` pose and each ``/odom`` pose is oriented by
the robot's yaw in the map frame (the map origin's yaw included), read back with a fresh Humble
typestore (tests/test_rosbag.py's reader)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from spraypath.core.grid import GridMap
from tests.test_footprint_polygon import CARRIER, bend_roadway
from tests.test_rosbag import _messages

YAW0, ORIGIN = 0.7, (3.0, -2.0)


def _yaw(q) -> float:
    assert abs(q.x) < 1e-12 and abs(q.y) < 1e-12 and math.isclose(q.z * q.z + q.w * q.w, 1.0, abs_tol=1e-12)
    return 2.0 * math.atan2(q.z, q.w)


def _same_angle(a, b) -> bool:
    return math.isclose(math.cos(a - b), 1.0, abs_tol=1e-12)


def _turning_room() -> GridMap:
    occ = np.ones((60, 80), bool)
    occ[3:57, 3:77] = False
    return GridMap(occ, resolution=0.1, origin=ORIGIN, yaw_rad=YAW0)


def test_plan_bag_poses_face_the_robots_heading_turns_in_place_included(tmp_path):
    """A rectangle that turns round in place at its start: the bag's /plan has a pose per lattice
    pose, the turns' poses at one position with different orientations, each the robot's heading
    plus the origin's yaw (not the direction of travel, which a turn in place has none of)."""
    from spraypath.core.export_bag import write_plan_bag
    from spraypath.core.planners.lattice import LatticeParams, plan_lattice

    g = _turning_room()
    lat = plan_lattice(g, (20, 30), (60, 30), footprint=CARRIER.footprint, margin_m=0.1, start_bins=np.array([8]),
                       params=LatticeParams(turn_cost_m_per_rad=0.0, turn_in_place_cost_m_per_rad=0.0))
    assert lat.success and lat.in_place[:3].all()
    pts = g.cell_to_grid_m(lat.cells)
    write_plan_bag(tmp_path / "b", g, curve_m=pts, yaw_rad=lat.yaw_rad, cells=lat.path_cells(), stamp_ns=10**9)
    (_, plan), = _messages(tmp_path / "b")["/plan"]
    assert len(plan.poses) == len(lat.cells)
    got = np.array([[p.pose.position.x, p.pose.position.y] for p in plan.poses])
    np.testing.assert_allclose(got, g.to_map_frame(pts), atol=1e-9)
    for p, yaw in zip(plan.poses, lat.yaw_rad):
        assert _same_angle(_yaw(p.pose.orientation), yaw + YAW0)
    assert len({round(_yaw(p.pose.orientation), 6) for p in plan.poses[:4]}) == 4  # turning on the spot
    with pytest.raises(ValueError, match="one heading per point"):
        write_plan_bag(tmp_path / "c", g, curve_m=pts, yaw_rad=lat.yaw_rad[:-1])


@pytest.mark.slow
def test_cli_and_studio_plan_bags_of_a_rectangle_carry_its_heading(tmp_path):
    """``spraypath plan --out-bag`` and the studio's bag export, for the carrier on a yawed bend:
    every /plan pose is a pose of ``poses_m`` (map frame), oriented by its yaw."""
    import json

    from spraypath.core.io.native import save_native_map
    from spraypath.studio.bagfiles import plan_bag_file
    from spraypath.studio.cli import main
    from spraypath.studio.plan_service import PlanRequest, run_plan

    grid, s, g = bend_roadway()
    turned = GridMap(grid.occupancy, resolution=grid.resolution, origin=ORIGIN, yaw_rad=YAW0)
    path = save_native_map(turned, tmp_path / "bend.npz")
    out = tmp_path / "plan.json"
    assert main(["plan", str(path), "--start", f"{s[0]},{s[1]}", "--goal", f"{g[0]},{g[1]}", "--planner", "pipeline",
                 "--robot-length", "2.0", "--robot-width", "1.0", "--out", str(out), "--out-bag",
                 str(tmp_path / "cli_bag")]) == 0
    poses = np.asarray(json.loads(out.read_text())["poses_m"])
    (_, plan), = _messages(tmp_path / "cli_bag")["/plan"]
    assert len(plan.poses) == len(poses) >= 2
    for p, (x, y, yaw) in zip(plan.poses, poses):
        assert math.isclose(p.pose.position.x, x, abs_tol=1e-9) and math.isclose(p.pose.position.y, y, abs_tol=1e-9)
        assert _same_angle(_yaw(p.pose.orientation), yaw)
    # the studio's export of the same plan
    o = run_plan(PlanRequest("pipeline", turned, s, g, robot=CARRIER))
    assert o.success and o.final_yaw_rad is not None
    name, data = plan_bag_file(o, packing="mcap")
    (tmp_path / name).write_bytes(data)
    (_, plan), = _messages(tmp_path / name)["/plan"]
    assert len(plan.poses) == len(o.final_yaw_rad)
    for p, yaw in zip(plan.poses, o.final_yaw_rad):
        assert _same_angle(_yaw(p.pose.orientation), yaw + YAW0)


@pytest.mark.slow
def test_track_bag_odom_faces_the_simulated_heading_in_the_map_frame(tmp_path):
    """A real DWA run on a yawed map: each /odom pose is the trajectory's pose in the map frame,
    oriented by the robot's simulated heading plus the origin's yaw."""
    from spraypath import core
    from spraypath.core.export_bag import write_track_bag

    g = _turning_room()
    rep = core.track(g, (10, 30), (60, 30), seed=1)
    assert rep.result is not None and len(rep.result.trajectory) >= 3
    write_track_bag(tmp_path / "b", g, rep.run, stamp_ns=10**9)
    odom = _messages(tmp_path / "b")["/odom"]
    traj = np.asarray(rep.result.trajectory)
    assert len(odom) == len(traj)
    xy = g.to_map_frame(traj[:, 1:3])
    for (_, o), (x, y), yaw in zip(odom, xy, traj[:, 3]):
        assert math.isclose(o.pose.pose.position.x, x, abs_tol=1e-9) and math.isclose(o.pose.pose.position.y, y,
                                                                                       abs_tol=1e-9)
        assert _same_angle(_yaw(o.pose.pose.orientation), yaw + YAW0)
