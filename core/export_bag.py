"""Plans and tracking runs as ROS 2 bags that ``ros2 bag play``, RViz and Foxglove read.

Everything is in metres in the map's frame (``meta["frame_id"]``, default ``map``): points and
headings computed in the grid frame are rotated by :attr:`GridMap.yaw_rad` about the origin
(:class:`core.frames.MapFrame`, :func:`core.frames.path_in_map_frame`), so a map with a yawed origin
lines up with its OccupancyGrid in RViz. Messages are stamped with
ROS time: the bag starts at ``stamp_ns`` (the current wall-clock time unless given) and a run's
message at simulated time ``t`` is recorded at ``stamp_ns + t``, its header stamped the same.
Message types are ROS 2 Humble's (:data:`core.io.rosbag.ROS_DISTRO`).

Topics of :func:`write_plan_bag`:

* ``/map`` ``nav_msgs/msg/OccupancyGrid``: the grid planned on (transient-local, like
  map_server's, so RViz gets it whenever it subscribes);
* ``/plan`` ``nav_msgs/msg/Path``: the smoothed curve (the B-spline of the pipeline), or the cell
  path's centres for a planner without one;
* ``/plan_cells`` ``nav_msgs/msg/Path``: the centres of the cell path.

:func:`write_track_bag` adds, per control step of the simulation (the DWA's period, ``dt_s``):

* ``/plan`` again at each global re-plan's time (the first at t = 0);
* ``/odom`` ``nav_msgs/msg/Odometry``: the robot's pose and velocity (forward, turn rate) in its
  ``base_link`` frame;
* ``/tf`` ``tf2_msgs/msg/TFMessage``: the same pose as the transform map frame -> ``base_link``
  (so RViz's TF, robot model and ``base_link``-framed displays follow the robot);
* ``/cmd_vel`` ``geometry_msgs/msg/Twist``: the command chosen at that step (the velocity the robot
  then drove for one period), and a zero command at the end of the run, so a robot driven by
  ``ros2 bag play`` stops;
* ``/obstacles`` ``visualization_msgs/msg/MarkerArray``: each moving obstacle as a cylinder of
  its radius (namespace ``movers``), the unknown static obstacle's cells as a cube list
  (``unknown_obstacle``), and the cells the robot has sensed so far (``sensed``).

:func:`write_spray_bag` (``spraypath spray --out-bag``) holds ``/map``, ``/plan`` (the path the
robot sprays from) and two latched ``MarkerArray`` topics: ``/spray/stations`` (an arrow per
station, facing the robot's heading, namespace ``stations``; a line from each station's nozzle
pivot to its aim point, ``aim``) and ``/spray/coverage`` (every rib and roof element's target point
at its height, coloured by quality, :data:`QUALITY_RGBA`, namespace ``coverage``).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from .frames import MapFrame, MapPath, path_in_map_frame
from .grid import GridMap

__all__ = ["write_plan_bag", "write_track_bag", "write_spray_bag", "PLAN_TOPICS", "TRACK_TOPICS", "SPRAY_TOPICS",
           "QUALITY_RGBA"]

PLAN_TOPICS = {"/map": "nav_msgs/msg/OccupancyGrid", "/plan": "nav_msgs/msg/Path", "/plan_cells": "nav_msgs/msg/Path"}
"""Topics a plan bag holds, with their types."""
TRACK_TOPICS = {**PLAN_TOPICS, "/odom": "nav_msgs/msg/Odometry", "/tf": "tf2_msgs/msg/TFMessage",
                "/cmd_vel": "geometry_msgs/msg/Twist",
                "/obstacles": "visualization_msgs/msg/MarkerArray"}
"""Topics a run bag can hold (``/plan_cells`` only when the tracked path is a cell path)."""
SPRAY_TOPICS = {"/map": "nav_msgs/msg/OccupancyGrid", "/plan": "nav_msgs/msg/Path",
                "/spray/stations": "visualization_msgs/msg/MarkerArray", "/spray/coverage": "visualization_msgs/msg/MarkerArray"}
"""Topics a spray bag holds."""
QUALITY_RGBA = {0: (0.9, 0.1, 0.1, 0.9), 1: (1.0, 0.8, 0.0, 0.9), 2: (0.1, 0.8, 0.2, 0.9)}
"""Colour of a sprayed element by :data:`core.spray.coverage.QUALITY` code: uncovered red, fair
yellow, good green."""

_MOVER_RGBA = (1.0, 0.55, 0.0, 0.9)
_UNKNOWN_RGBA = (0.6, 0.2, 0.8, 0.6)
_SENSED_RGBA = (0.9, 0.1, 0.1, 0.9)


def _now_ns() -> int:
    return time.time_ns()


def _path(grid: GridMap, points_m: Any) -> MapPath:
    """A grid-frame path [m] in the map frame, positions and headings (:func:`core.frames.path_in_map_frame`)."""
    return path_in_map_frame(grid, np.asarray(points_m, dtype=np.float64).reshape(-1, 2))


def _cells_m(grid: GridMap, cells: Any) -> np.ndarray:
    """Map-frame centres [m] of ``(N, 2)`` cells."""
    return grid.cell_to_map_m(np.asarray(cells, dtype=np.int64).reshape(-1, 2)).reshape(-1, 2)


def _map_m(grid: GridMap, points_m: Any) -> np.ndarray:
    """Grid-frame points [m] -> map-frame points [m] (:class:`core.frames.MapFrame`)."""
    return MapFrame.of(grid).points(np.asarray(points_m, dtype=np.float64).reshape(-1, 2))


def write_plan_bag(path: str | Path, grid: GridMap, *, curve_m: Any, cells: Any = None, stamp_ns: int | None = None,
                   storage: str = "mcap", curve_frame: str = "grid", yaw_rad: Any = None) -> dict[str, int]:
    """Write ``/map``, ``/plan`` (``curve_m``, ``(N, 2)`` metres in the grid frame, as planners
    return them, or with ``curve_frame="map"`` already in the map frame, as their JSON holds them)
    and ``/plan_cells`` (``cells``, ``(M, 2)`` cells, if given) to a new bag directory ``path``;
    returns messages per topic. ``yaw_rad`` ``(N,)``: the robot's heading [rad] at each point of
    ``curve_m``, in the same frame (the grid frame's get the origin's yaw added), for each pose's
    orientation; None: the direction of travel."""
    if curve_frame not in ("grid", "map"):
        raise ValueError(f"curve_frame must be 'grid' or 'map', got {curve_frame!r}")
    from .io import rosbag as rb

    t0 = _now_ns() if stamp_ns is None else int(stamp_ns)
    frame = rb._frame(grid)
    with rb.BagWriter(path, storage=storage) as bag:
        bag.write("/map", rb.grid_to_occupancy_grid(grid, stamp_ns=t0, frame_id=frame), t0, latched=True)
        if curve_frame == "grid":
            curve = path_in_map_frame(grid, np.asarray(curve_m, dtype=np.float64).reshape(-1, 2), yaw_rad=yaw_rad)
        else:
            pts = np.asarray(curve_m, dtype=np.float64).reshape(-1, 2)
            curve = MapPath.of_map_points(pts) if yaw_rad is None else MapPath.of_map_poses(pts, yaw_rad)
        bag.write("/plan", rb.path_msg(curve, stamp_ns=t0, frame_id=frame), t0, latched=True)
        if cells is not None:
            c = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
            bag.write("/plan_cells", rb.path_msg(_path(grid, grid.cell_to_grid_m(c)), stamp_ns=t0, frame_id=frame), t0,
                      latched=True)
        counts = bag.counts
    return dict(counts)


def _is_cell_path(grid: GridMap, points_m: np.ndarray) -> np.ndarray | None:
    """The cells whose centres ``points_m`` are, or None if they are not all cell centres."""
    if len(points_m) == 0:
        return None
    cells = grid.world_to_cell(points_m)
    return cells if np.allclose(grid.cell_to_grid_m(cells), points_m, atol=1e-9 + 1e-6 * grid.resolution) else None


def write_track_bag(path: str | Path, grid: GridMap, run: Any, *, stamp_ns: int | None = None,
                    storage: str = "mcap") -> dict[str, int]:
    """Write a :class:`core.control.TrackingRun` (plan, scenario, simulation) on ``grid`` to a new
    bag directory ``path`` (topics in the module doc); returns messages per topic. A run whose
    plan failed gives a bag with ``/map`` only."""
    from .io import rosbag as rb

    t0 = _now_ns() if stamp_ns is None else int(stamp_ns)
    frame = rb._frame(grid)

    def at(t_s: float) -> int:
        return t0 + int(round(float(t_s) * 1e9))

    res = run.result
    with rb.BagWriter(path, storage=storage) as bag:
        bag.write("/map", rb.grid_to_occupancy_grid(grid, stamp_ns=t0, frame_id=frame), t0, latched=True)
        if run.plan.success:
            pm = np.asarray(run.plan.path_m, dtype=np.float64)
            cells = _is_cell_path(grid, pm)
            if cells is not None:
                bag.write("/plan_cells", rb.path_msg(_path(grid, grid.cell_to_grid_m(cells)), stamp_ns=t0, frame_id=frame),
                          t0, latched=True)
            plans = res.plans if res is not None else ((0.0, pm),)
            for t_s, p in plans:
                bag.write("/plan", rb.path_msg(_path(grid, p), stamp_ns=at(t_s), frame_id=frame), at(t_s), latched=True)
        if res is not None:
            traj = np.array(res.trajectory, dtype=np.float64)
            traj[:, 1:4] = MapFrame.of(grid).poses(traj[:, 1:4])  # [x, y, yaw]: positions and headings
            movers = np.asarray(res.mover_positions, dtype=np.float64)
            sc = run.scenario
            static_pts = _cells_m(grid, sc.static_cells) if sc is not None and len(sc.static_cells) else np.zeros((0, 2))
            sensed_pts = _cells_m(grid, res.sensed_cells) if len(res.sensed_cells) else np.zeros((0, 2))
            sensed_t = np.asarray(res.sensed_times_s, dtype=np.float64)
            radii = np.asarray(res.mover_radii, dtype=np.float64)
            cube = (grid.resolution, grid.resolution, 0.3)
            for i, (t_s, x, y, yaw, v, w) in enumerate(traj):
                ns = at(t_s)
                bag.write("/odom", rb.odometry_msg(x, y, yaw, v, w, stamp_ns=ns, frame_id=frame), ns)
                bag.write("/tf", rb.tf_msg(x, y, yaw, stamp_ns=ns, frame_id=frame), ns)
                if i + 1 < len(traj):
                    bag.write("/cmd_vel", rb.twist_msg(traj[i + 1, 4], traj[i + 1, 5]), ns)
                else:
                    bag.write("/cmd_vel", rb.twist_msg(0.0, 0.0), ns)  # the run is over: stop
                markers = []
                for k, r in enumerate(radii):
                    mx, my = _map_m(grid, movers[i, k])[0]
                    markers.append(rb.marker("cylinder", ns="movers", id=k, stamp_ns=ns, frame_id=frame, xy_m=(mx, my),
                                             z_m=0.25, scale=(2 * r, 2 * r, 0.5), rgba=_MOVER_RGBA))
                if len(static_pts):
                    markers.append(rb.marker("cube_list", ns="unknown_obstacle", id=0, stamp_ns=ns, frame_id=frame,
                                             z_m=0.15, scale=cube, rgba=_UNKNOWN_RGBA, points_m=static_pts))
                seen = sensed_pts[sensed_t <= t_s + 1e-9]
                if len(seen):
                    markers.append(rb.marker("cube_list", ns="sensed", id=0, stamp_ns=ns, frame_id=frame,
                                             z_m=0.2, scale=cube, rgba=_SENSED_RGBA, points_m=seen))
                if markers:
                    bag.write("/obstacles", rb.marker_array(markers), ns)
        counts = bag.counts
    return dict(counts)


def write_spray_bag(path: str | Path, grid: GridMap, cov: Any, plan: Any, *, stamp_ns: int | None = None,
                    storage: str = "mcap") -> dict[str, int]:
    """Write a spray coverage (:class:`core.spray.CoverageResult`) and its station plan
    (:class:`core.spray.SprayPlan`) on ``grid`` to a new bag directory ``path`` (topics in the
    module doc); returns messages per topic."""
    from .io import rosbag as rb

    t0 = _now_ns() if stamp_ns is None else int(stamp_ns)
    frame = rb._frame(grid)
    poses = np.asarray(cov.poses, dtype=np.float64).reshape(-1, 3)
    stations = []
    for i, st in enumerate(plan.stations):
        xy = _map_m(grid, [st.x_m, st.y_m])[0]
        stations.append(rb.marker("arrow", ns="stations", id=i, stamp_ns=t0, frame_id=frame, xy_m=xy, z_m=0.1,
                                  yaw_rad=float(MapFrame.of(grid).headings(st.yaw_rad)), scale=(0.8, 0.15, 0.15),
                                  rgba=(0.1, 0.4, 1.0, 1.0)))
    if plan.stations:
        segs = []
        for st in plan.stations:
            nz = _map_m(grid, np.asarray(cov.nozzle_m, dtype=np.float64)[st.pose_index])[0]
            aim = np.asarray(st.aim_m, dtype=np.float64)
            a_xy = _map_m(grid, aim[:2])[0]
            segs += [(nz[0], nz[1], float(cov.params.boom_height_m)), (a_xy[0], a_xy[1], float(aim[2]))]
        stations.append(rb.marker("line_list", ns="aim", id=0, stamp_ns=t0, frame_id=frame, scale=(0.03, 0.0, 0.0),
                                  rgba=(0.1, 0.4, 1.0, 0.8), points_m=segs))
    tgt = np.asarray(cov.target_m, dtype=np.float64).reshape(-1, 3)
    quality = np.asarray(cov.quality).reshape(-1)
    ok = np.isfinite(tgt).all(axis=1)
    pts = np.column_stack([_map_m(grid, tgt[ok, :2]), tgt[ok, 2]]) if ok.any() else np.zeros((0, 3))
    cols = [QUALITY_RGBA[int(q)] for q in quality[ok]]
    coverage = [rb.marker("sphere_list", ns="coverage", id=0, stamp_ns=t0, frame_id=frame, scale=(0.15, 0.15, 0.15),
                          points_m=pts, colors=cols)] if len(pts) else []
    with rb.BagWriter(path, storage=storage) as bag:
        bag.write("/map", rb.grid_to_occupancy_grid(grid, stamp_ns=t0, frame_id=frame), t0, latched=True)
        bag.write("/plan", rb.path_msg(_path(grid, poses[:, :2]), stamp_ns=t0, frame_id=frame), t0, latched=True)
        bag.write("/spray/stations", rb.marker_array(stations), t0, latched=True)
        bag.write("/spray/coverage", rb.marker_array(coverage), t0, latched=True)
        counts = bag.counts
    return dict(counts)
