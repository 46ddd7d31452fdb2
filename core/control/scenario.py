"""The paper's Section 4.4 experiment: track the planned path past one moving and one unknown obstacle.

"The real-time obstacle avoidance capability of the integrated system is evaluated by adding one
moving obstacle and one unknown static obstacle to the original path" (Sec 4.4). The paper gives
no placement, so :func:`paper_scenario` places both deterministically from a seed, relative to the
path (docs/paper-notes.md, "Sec 4.4 scenario"):

* the **unknown static obstacle** is a disc of cells centred on the path at 40-70 % of its length,
  absent from the planning map; it must leave the goal reachable for the robot's footprint (for a
  rectangle, a heading-aware path keeping the DWA's safety margin) and stay clear of start and goal
  (otherwise another spot, then a smaller disc, is tried);
* the **moving obstacle** goes back and forth across the path, along the path's normal at 20-40 %
  of its length, between the walls (or ``mover_span_m`` each side), timed to be on the path when
  the robot, at ``arrival_speed_mps``, would get there.

:func:`run_tracking` is the whole chain: plan (the safety pipeline when ``core.safety.pipeline`` is
present, else adaptive A*) on the map inflated by the robot's radius, build the scenario, simulate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from scipy import ndimage

from ..clearance import clearance_field, polyline_clearance_m, square_clearance_cells
from ..errors import PlanningError
from ..grid import GridMap, as_cell
from ..params import param, validate_params
from .dwa import DwaParams, RecoveryParams
from .path import TrackPath
from .robot import RobotParams, RobotState
from .simulate import SimParams, TrackResult, simulate
from .world import MovingObstacle, World

__all__ = ["ScenarioParams", "Scenario", "paper_scenario", "PlannedPath", "plan_for_tracking", "make_replanner",
           "cspace_grid", "TrackingRun", "run_tracking", "timed_scenario"]



@dataclass(frozen=True)
class ScenarioParams:
    """Where and how big the Section 4.4 obstacles are (ours; the paper shows one figure)."""

    static_fraction: tuple[float, float] = param(
        (0.4, 0.7), lo=0.0, hi=1.0,
        doc="""Range of path-length fractions for the unknown static obstacle's centre. Within [0, 1].""")
    static_radius_m: float = param(
        0.5, unit="m", lo=0.0, lo_open=True, hi=100.0,
        doc="""Radius [m] of the unknown obstacle's disc of cells (at least the one cell under its centre).""",
        why="""an obstacle larger than any roadway""")
    mover_fraction: tuple[float, float] = param(
        (0.2, 0.4), lo=0.0, hi=1.0,
        doc="""Range of path-length fractions where the mover crosses the path. Within [0, 1].""")
    mover_radius_m: float = param(0.3, unit="m", lo=0.0, lo_open=True, hi=100.0, doc="""Mover disc radius [m] (a person).""",
        why="""as static_radius_m""")
    mover_speed_mps: tuple[float, float] = param(
        (0.4, 0.8), unit="m/s", lo=0.0, hi=100.0, source="Sec 4.6.2",
        doc="""Range of mover speeds [m/s] (Sec 4.6.2 has pedestrians at 0.5-1.5 m/s). Low >= 0.""",
        why="""faster than any mover""")
    mover_span_m: float = param(
        4.0, unit="m", lo=0.0, lo_open=True, hi=10000.0,
        doc="""Max distance [m] the mover goes on each side of the path (less where walls are closer).""",
        why="""beyond any map""")
    mover_end_gap_m: float = param(
        0.3, unit="m", lo=0.0, hi=1000.0,
        doc="""At each end of its route the mover keeps at least this gap [m] from a robot on the path
        (so the robot can pass while the mover is at either end).""",
        why="""beyond any map""")
    mover_repeat: str = param(
        "pingpong", choices=("pingpong", "once"),
        doc="""The mover's route: "pingpong" (back and forth across the path) or "once" (cross and stop).""")
    mover_timing: str = param(
        "dry-run", choices=("dry-run", "speed"),
        doc="""How :func:`run_tracking` times the mover's crossing: "dry-run" (simulate the robot once
        without the mover and put the mover on the path when that robot passes nearest the crossing)
        or "speed" (``arrival_speed_mps``). :func:`paper_scenario` alone uses the speed unless given
        ``arrival``.""")
    arrival_speed_mps: float = param(
        0.8, unit="m/s", lo=0.0, lo_open=True, hi=100.0,
        doc="""Mean robot speed [m/s] assumed to time the mover's crossing without a dry run (and when the
        dry run never came within ``arrival_match_m`` of the crossing).""",
        why="""faster than any robot""")
    arrival_match_m: float = param(
        1.0, unit="m", lo=0.0, lo_open=True, hi=1000.0,
        doc="""A dry run's nearest approach to the crossing must be within this [m] to time the mover.""",
        why="""beyond any map""")
    sensor_range_m: float = param(
        5.0, unit="m", lo=0.0, lo_open=True, hi=1000.0,
        doc="""The robot's sensor range [m] (World.sensor_range_m).""",
        why="""beyond any robot sensor""")
    endpoint_clearance_m: float = param(
        1.0, unit="m", lo=0.0, hi=1000.0,
        doc="""Both obstacles stay at least this far [m] (surface to robot surface) from start and goal.""",
        why="""beyond any map""")
    attempts: int = param(24, lo=1, hi=10000, doc="""Placements tried per obstacle before giving up on it.""",
        why="""each attempt is a placement and a dry run""")
    detour_clearance_m: float | None = param(
        None, kind="float", unit="m", lo=0.0, lo_open=True, hi=10.0,
        doc="""Clearance [m] the detour round the unknown obstacle must keep for the obstacle to be placed
        there; None = robot radius + the DWA's safety margin.""",
        why="""wider than any roadway the obstacle could block""")

    def __post_init__(self) -> None:
        validate_params(self)


@dataclass(frozen=True)
class Scenario:
    """A Section 4.4 set-up: the true world, the path, the robot's start."""

    world: World
    path_m: np.ndarray
    """The planned path [m] the robot tracks."""
    start_state: RobotState
    """At the path's start, facing along it, at rest."""
    goal_m: np.ndarray
    static_cells: np.ndarray
    """``(n, 2)`` cells of the unknown static obstacle (empty if none could be placed)."""
    static_centre_m: np.ndarray | None
    crossing_m: np.ndarray | None
    """Where the mover's route crosses the path (None if no mover could be placed)."""
    seed: int
    notes: tuple[str, ...] = ()
    """What was placed where, and anything that could not be placed."""


def cspace_grid(grid: GridMap, clearance_m: float, *, keep_free: tuple = ()) -> GridMap:
    """The robot's configuration space: ``grid`` with every cell whose centre is closer than
    ``clearance_m`` to an obstacle square made an obstacle.

    ``keep_free`` holds ``(cell, min_m)`` pairs: that cell and its 8 neighbours stay free where their
    centres keep at least ``min_m`` (so a robot standing just inside the margin can still leave).
    """
    f = clearance_field(grid)
    occ = grid.occupancy | f.centre_closer_than(clearance_m)
    for cell, min_m in keep_free:
        x, y = cell
        ring = np.array([(x + dx, y + dy) for dy in (-1, 0, 1) for dx in (-1, 0, 1)], dtype=np.int64)
        ring = ring[(ring[:, 0] >= 0) & (ring[:, 0] < grid.width) & (ring[:, 1] >= 0) & (ring[:, 1] < grid.height)]
        ok = ring[f.centre_clearance_m_at(ring) >= min_m]
        occ[ok[:, 1], ok[:, 0]] = False
    return grid.with_occupancy(occ)


@dataclass(frozen=True)
class PlannedPath:
    """A global path for tracking and how it was obtained."""

    success: bool
    path_m: np.ndarray
    """``(N, 2)`` [m]; empty on failure."""
    source: str
    """"pipeline-smoothed", "pipeline-cells", "adaptive" (or another planner name), or "" on failure."""
    reason: str = ""
    details: dict = field(default_factory=dict)


def _segment_clearance_ok(points_m: np.ndarray, grid: GridMap, min_m: float) -> np.ndarray:
    """``(N-1,)`` bool: does each segment of the polyline keep ``min_m`` from every obstacle square?
    (Exact: :func:`core.clearance.polyline_clearance_m`.)"""
    p = np.asarray(points_m, dtype=np.float64).reshape(-1, 2)
    if len(p) < 2:
        return np.ones(0, dtype=bool)
    return polyline_clearance_m(grid, p, cap_m=min_m + grid.resolution) >= min_m


def _repair(cells: np.ndarray, cs: GridMap, grid: GridMap, min_m: float) -> np.ndarray:
    """Replace each segment that passes closer than ``min_m`` to an obstacle (a knight move past a
    corner, a long Q-learning or smoothing shortcut) by the 8-connected A* path between its ends."""
    from ..planners import plan

    cells = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    ok = _segment_clearance_ok(grid.cell_to_grid_m(cells), grid, min_m)
    if ok.all():
        return cells
    out = [cells[:1]]
    for i, good in enumerate(ok):
        a, b = cells[i], cells[i + 1]
        if not good:
            sub = plan(cs, tuple(int(v) for v in a), tuple(int(v) for v in b), planner="traditional")
            if sub.success and len(sub.path_cells) >= 2:
                out.append(np.asarray(sub.path_cells, dtype=np.int64)[1:])
                continue
        out.append(b[None, :])
    return np.concatenate(out)


def plan_for_tracking(grid: GridMap, start, goal, *, robot: RobotParams = RobotParams(),
                      margin_m: float = DwaParams().safety_margin_m, use_pipeline: bool = True,
                      planner: str = "adaptive", unknown: str = "obstacle", planner_params: Any = None,
                      start_yaw_rad: float | None = None) -> PlannedPath:
    """Plan a path the disc robot can follow: on the map inflated by radius + margin.

    Uses ``core.safety.pipeline.run_pipeline`` (adaptive A* + Q-learning + B-spline) when present
    and ``use_pipeline``; its smoothed curve is taken when it keeps radius + margin/2 from every
    obstacle of ``grid``, else its cell path. Without the pipeline (or if it fails), the
    ``planner`` of ``core.planners`` on the same inflated map. Start and goal are checked as the
    ``robot`` safety profile checks them (:meth:`core.safety.profile.SafetyModel.check_endpoint`:
    the footprint must fit, with the numbers in the message); unknown cells are obstacles unless
    ``unknown="free"``. Cell paths are then *repaired*:
    every segment passing closer than radius + margin/2 to an obstacle (a 16-neighbourhood knight
    move past a corner is the usual one) is replaced by the 8-connected A* path between its ends.
    ``planner_params`` parameterises ``planner`` (None: its defaults). ``start_yaw_rad`` (grid frame)
    is the heading a rectangular robot starts at: its heading-aware plan begins that way (the disc
    has no heading to keep).
    """
    from ..safety.profile import SafetyParams, no_footprint_path_reason, safety_model

    if robot.footprint is not None:
        return _plan_rectangle(grid, start, goal, robot=robot, use_pipeline=use_pipeline, unknown=unknown,
                               start_yaw_rad=start_yaw_rad)
    model = safety_model(grid, safety=SafetyParams(profile="robot", unknown=unknown), robot=robot)
    s = model.check_endpoint(start, name="start", grid=grid if unknown == "obstacle" else model.map_grid)
    g = model.check_endpoint(goal, name="goal", grid=grid if unknown == "obstacle" else model.map_grid)
    grid = model.map_grid  # unknown cells resolved
    cs = cspace_grid(grid, robot.radius_m + margin_m, keep_free=((s, robot.radius_m), (g, robot.radius_m)))
    keep_m = robot.radius_m + 0.5 * margin_m
    details: dict[str, Any] = {"cspace_clearance_m": robot.radius_m + margin_m}
    cells = None
    source = ""
    if use_pipeline:
        from ..safety.bspline import BSplineParams
        from ..safety.pipeline import PipelineParams, run_pipeline

        if (cs.occupancy == grid.occupancy).all():
            # coarse map: inflation changes nothing, so this is the paper's pipeline on the map
            # itself, the curve keeping the radius (+ half our margin) from every obstacle square
            bs = BSplineParams(robot_radius_m=robot.radius_m, margin_m=0.5 * margin_m)
        else:
            # fine map: on the inflated map the robot is a point; keep the curve a cell off it
            bs = BSplineParams(robot_radius_m=0.0, margin_m=grid.resolution)
        # cs is already the robot's configuration space (inflated by radius + margin), so the
        # pipeline runs on it with the paper's cell definitions (no second inflation)
        res = run_pipeline(cs, s, g, params=PipelineParams(bspline=bs, safety=SafetyParams(profile="paper")))
        details["pipeline"] = "ok" if res.success else f"failed: {res.reason}"
        if res.success:
            sm = getattr(res, "smoothed_m", None)
            if sm is not None and len(sm) >= 2 and _segment_clearance_ok(np.asarray(sm), grid, keep_m).all():
                return PlannedPath(True, np.asarray(sm, dtype=np.float64), "pipeline-smoothed", "", details)
            if sm is not None and len(sm) >= 2:
                details["smoothed"] = "rejected: passes closer than radius + margin/2 to an obstacle"
            cells = np.asarray(res.final_path_cells)
            source = "pipeline-cells"
    if cells is None or not len(cells):
        from ..planners import plan

        pr = plan(cs, s, g, planner=planner, params=planner_params)
        if not pr.success and planner != "traditional":
            # adaptive A* can miss a path that exists (its 5/13 patterns and Eq 7 filter): say so, use A*
            details[planner] = f"failed: {pr.reason}"
            pr, planner = plan(cs, s, g, planner="traditional"), "traditional"
        if not pr.success:
            why = no_footprint_path_reason(model, s, g) or (
                f"no path for the robot's footprint (the map inflated by radius + margin = "
                f"{robot.radius_m + margin_m:.2f} m): {planner}: {pr.reason}")
            return PlannedPath(False, np.zeros((0, 2)), "", why, details)
        cells, source = np.asarray(pr.path_cells), planner
    fixed = _repair(cells, cs, grid, keep_m)
    if len(fixed) != len(cells) or (fixed != cells).any():
        details["repaired_segments"] = int((~_segment_clearance_ok(grid.cell_to_grid_m(cells), grid, keep_m)).sum())
        source += "+repaired"
    return PlannedPath(True, grid.cell_to_grid_m(fixed), source, "", details)


REPLAN_MARGINS_M = (0.05, 0.02)
"""Tighter margins [m] beyond the radius a re-plan tries, in turn, when none exists with its own
(a sensed obstacle narrowed the roadway, or the robot stands inside the margin of one sensed
late). The DWA and its safety filter keep their own margins along any path."""


def _replan_margins(margin_m: float) -> list[float]:
    return [float(margin_m)] + [m for m in REPLAN_MARGINS_M if m < margin_m]


def _plan_rectangle(grid: GridMap, start, goal, *, robot: RobotParams, use_pipeline: bool,
                    unknown: str, start_yaw_rad: float | None = None) -> PlannedPath:
    """A rectangular robot's path for tracking: the heading-aware lattice with the exact polygon
    clearance (:func:`core.safety.oriented.plan_oriented`, keeping ``robot.margin_m``), smoothed by
    the B-spline when ``use_pipeline`` and the polygon along the curve checks out. The path is the
    poses' positions (an in-place turn's repeats dropped); ``details`` has the plan's figures.
    ``start_yaw_rad``: the heading the robot starts at (see ``plan_oriented``)."""
    from ..safety.bspline import BSplineParams
    from ..safety.oriented import plan_oriented
    from ..safety.profile import SafetyParams

    op = plan_oriented(grid, start, goal, robot=robot, safety=SafetyParams(profile="robot", unknown=unknown),
                       smooth=BSplineParams() if use_pipeline else None, start_yaw_rad=start_yaw_rad)
    details: dict[str, Any] = {"footprint": robot.describe_footprint(), "notes": list(op.notes)}
    if not op.success:
        return PlannedPath(False, np.zeros((0, 2)), "", f"no path for the {robot.describe_footprint()}: "
                           f"{op.result.reason}", details)
    poses = np.asarray(op.poses_m, np.float64).reshape(-1, 3)
    keep = np.ones(len(poses), bool)
    keep[1:] = np.hypot(*np.diff(poses[:, :2], axis=0).T) > 1e-9
    details.update(poses=int(len(poses)), footprint_clear=bool(op.footprint_clear), min_clearance_m=float(op.min_clearance_m))
    return PlannedPath(True, poses[keep, :2].copy(), "lattice+bspline" if op.smooth is not None else "lattice", "",
                       details)


def make_replanner(*, robot: RobotParams = RobotParams(), margin_m: float = DwaParams().safety_margin_m,
                   use_pipeline: bool = False, planner: str = "adaptive"):
    """A :data:`~core.control.simulate.Planner` for re-planning from the robot's position.

    Re-plans use adaptive A* on the inflated known map by default (fast); the path starts at the
    robot's position. The simulator may advise it (``takes_advice``): ``heading_beta`` multiplies
    the heading cost of Eq 6 (C'(n) = beta C(n), Sec 4.6.1) and ``stage_gain`` sets the stage
    weight 1 + gain r/R (Sec 4.6.1: 1.2 at the start when the sensors' confidence is low). It also
    takes the robot's heading (``takes_yaw``, ``yaw_rad``, grid frame): a rectangular robot's
    re-plan starts the way its body points (a path that began behind it would need a turn in place
    where there may be no room for one).
    """
    def replan(known: GridMap, xy_m: np.ndarray, goal_m: np.ndarray, *, heading_beta: float = 1.0,
               stage_gain: float = 1.0, yaw_rad: float | None = None):
        s = tuple(int(v) for v in known.world_to_cell(xy_m))
        g = tuple(int(v) for v in known.world_to_cell(goal_m))
        if not (known.is_free(s) and known.is_free(g)):
            return None
        pparams = None
        if planner == "adaptive" and (heading_beta != 1.0 or stage_gain != 1.0):
            from ..planners.adaptive_astar import AdaptiveAStarParams

            base = AdaptiveAStarParams()
            pparams = replace(base, heading_weight=base.heading_weight * float(heading_beta), stage_gain=float(stage_gain))
        pp = None
        for m in _replan_margins(margin_m):  # the widest margin a path exists with
            try:
                pp = plan_for_tracking(known, s, g, robot=robot, margin_m=m, use_pipeline=use_pipeline,
                                       planner=planner, planner_params=pparams,
                                       start_yaw_rad=yaw_rad if robot.footprint is not None else None)
            except PlanningError:
                if robot.footprint is None:
                    raise
                return None  # the rectangle fits at no heading where it stands: keep the path
            if pp.success:
                break
        if pp is None or not pp.success:
            return None
        # from the robot itself to its cell centre, then on (dropping that centre could cut a corner)
        return np.vstack([np.asarray(xy_m, dtype=np.float64).reshape(1, 2), pp.path_m])
    replan.takes_advice = True  # type: ignore[attr-defined]
    replan.takes_yaw = True  # type: ignore[attr-defined]
    return replan


def _reachable(grid: GridMap, cells: np.ndarray, start: tuple[int, int], goal: tuple[int, int],
               clearance_m: float) -> bool:
    """With ``cells`` added as obstacles, is ``goal`` 4-connected to ``start`` through cells whose
    centres keep ``clearance_m`` from every obstacle square? (Uses the map's cached field plus the
    exact distance to the few new squares, so no new field is built per try.)"""
    free = ~clearance_field(grid).centre_closer_than(clearance_m)
    c = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    if len(c):
        r = int(math.ceil(clearance_m / grid.resolution)) + 1
        x0, x1 = max(0, int(c[:, 0].min()) - r), min(grid.width, int(c[:, 0].max()) + r + 1)
        y0, y1 = max(0, int(c[:, 1].min()) - r), min(grid.height, int(c[:, 1].max()) + r + 1)
        mask = np.zeros((y1 - y0, x1 - x0), bool)
        mask[c[:, 1] - y0, c[:, 0] - x0] = True
        near = square_clearance_cells(mask)  # centre-to-square distance [cells] to the new cells
        free[y0:y1, x0:x1] &= near * grid.resolution >= clearance_m
    free[start[1], start[0]] = free[goal[1], goal[0]] = True
    lab, _ = ndimage.label(free)
    return bool(lab[start[1], start[0]] == lab[goal[1], goal[0]] != 0)


def _footprint_reachable(grid: GridMap, cells: np.ndarray, start: tuple[int, int], goal: tuple[int, int],
                         robot: RobotParams) -> bool:
    """With ``cells`` added as obstacles, does the heading-aware lattice find the rectangular
    footprint of ``robot`` a path from ``start`` to ``goal`` keeping the DWA's safety margin by the
    exact polygon clearance (:func:`core.safety.oriented.plan_oriented`)? The inscribed disc's
    corridor (:func:`_reachable`) is necessary only: a body longer than it is wide may not get past
    an obstacle that leaves the disc room."""
    from ..safety.oriented import plan_oriented
    from ..safety.profile import SafetyParams

    try:
        op = plan_oriented(grid.with_obstacles(cells), start, goal, robot=robot, safety=SafetyParams(profile="robot"))
    except PlanningError:
        return False
    return bool(op.success and op.min_clearance_m >= DwaParams().safety_margin_m)


def _disc_cells(grid: GridMap, centre: np.ndarray, radius_m: float) -> np.ndarray:
    r_cells = int(math.ceil(radius_m / grid.resolution)) + 1
    c0 = grid.world_to_cell(centre)
    xs = np.arange(c0[0] - r_cells, c0[0] + r_cells + 1)
    ys = np.arange(c0[1] - r_cells, c0[1] + r_cells + 1)
    xx, yy = np.meshgrid(xs, ys)
    cells = np.stack([xx.ravel(), yy.ravel()], axis=1)
    cells = cells[(cells[:, 0] >= 0) & (cells[:, 0] < grid.width) & (cells[:, 1] >= 0) & (cells[:, 1] < grid.height)]
    d = np.hypot(*(grid.cell_to_grid_m(cells) - centre).T)
    keep = (d <= radius_m) | ((cells == c0).all(axis=1))
    cells = cells[keep]
    return cells[~grid.occupancy[cells[:, 1], cells[:, 0]]]


def _tangent(path: TrackPath, s: float) -> np.ndarray:
    h = max(0.25, 0.5 * path.length_m / max(len(path.points_m), 1))
    d = path.point_at(min(s + h, path.length_m)) - path.point_at(max(s - h, 0.0))
    n = float(np.hypot(*d))
    return d / n if n > 0 else np.array([1.0, 0.0])


def paper_scenario(grid: GridMap, path_m: np.ndarray, *, seed: int, params: ScenarioParams = ScenarioParams(),
                   robot: RobotParams = RobotParams(), arrival: np.ndarray | None = None) -> Scenario:
    """Place one unknown static obstacle on the path and one mover across it (Sec 4.4), from ``seed``.

    ``grid`` is the planning map. Deterministic: the same grid, path, seed (and ``arrival``) give
    the same scenario. An obstacle that cannot be placed within ``params.attempts`` tries is left
    out and said so in :attr:`Scenario.notes` (e.g. a path too short or corridors too narrow).

    ``arrival`` times the mover: ``(N, 3)`` ``[t_s, x_m, y_m]`` of the robot driving this scenario
    without the mover (a :attr:`TrackResult.trajectory`'s first three columns); the mover is then on
    the path when that robot passes nearest the crossing (if it came within
    ``params.arrival_match_m``). Without it, a robot at ``params.arrival_speed_mps`` is assumed.
    The placement does not depend on ``arrival``, only the mover's phase does.
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise ValueError(f"seed must be an integer, got {seed!r}")
    if arrival is not None:
        arrival = np.asarray(arrival, dtype=np.float64)
        if arrival.ndim != 2 or arrival.shape[1] < 3 or not len(arrival) or not np.isfinite(arrival[:, :3]).all():
            raise ValueError(f"arrival must be a finite (N, 3) array [t_s, x_m, y_m], got shape {arrival.shape}")
    path = TrackPath.from_points(path_m)
    if len(path.points_m) < 2:
        raise ValueError("path_m must have at least two distinct points")
    rng = np.random.default_rng(int(seed))
    L = path.length_m
    start_xy, goal_xy = path.points_m[0], path.goal_m
    start_c = as_cell(tuple(int(v) for v in grid.world_to_cell(start_xy)))
    goal_c = as_cell(tuple(int(v) for v in grid.world_to_cell(goal_xy)))
    bar = robot.inscribed_radius_m + DwaParams().safety_margin_m if params.detour_clearance_m is None else params.detour_clearance_m
    notes: list[str] = []

    # --- the unknown static obstacle, on the path
    static_cells = np.zeros((0, 2), np.int64)
    static_centre = None
    radius = params.static_radius_m
    for attempt in range(params.attempts):
        if attempt and attempt % 8 == 0:
            radius *= 0.5  # hard to place: try a smaller one
        f = rng.uniform(*params.static_fraction)
        centre = path.point_at(f * L)
        need = radius + robot.inscribed_radius_m + params.endpoint_clearance_m
        if min(np.hypot(*(centre - start_xy)), np.hypot(*(centre - goal_xy))) < need:
            continue
        cells = _disc_cells(grid, centre, radius)
        if not len(cells):
            continue
        if not _reachable(grid, cells, start_c, goal_c, bar):
            continue
        if robot.footprint is not None and not _footprint_reachable(grid, cells, start_c, goal_c, robot):
            continue
        static_cells, static_centre = cells, centre
        notes.append(f"unknown static obstacle: {len(cells)} cell(s), radius {radius:.2f} m, at "
                     f"({centre[0]:.2f}, {centre[1]:.2f}) m = {f:.0%} of the path")
        break
    else:
        notes.append("unknown static obstacle: could not be placed (path too short or no detour)")
    tfield = clearance_field(grid).with_obstacles(static_cells)  # local update, no rebuild

    # --- the mover, across the path
    mover = None
    crossing = None
    rm = params.mover_radius_m
    for _attempt in range(params.attempts):
        f = rng.uniform(*params.mover_fraction)
        u = rng.uniform(*params.mover_speed_mps)
        forward = bool(rng.integers(2))
        sc = f * L
        c = path.point_at(sc)
        need = rm + robot.inscribed_radius_m + params.endpoint_clearance_m
        if min(np.hypot(*(c - start_xy)), np.hypot(*(c - goal_xy))) < need:
            continue
        t_vec = _tangent(path, sc)
        n_vec = np.array([-t_vec[1], t_vec[0]])
        step = 0.5 * grid.resolution
        ext = []
        for sign in (-1.0, 1.0):
            k = np.arange(1, int(params.mover_span_m / step) + 1) * step
            pts = c + sign * k[:, None] * n_vec
            ok = np.asarray(tfield.at(pts)) >= rm + 0.05
            first_bad = int(np.argmin(ok)) if not ok.all() else len(ok)
            ext.append(float(k[first_bad - 1]) if first_bad > 0 else 0.0)
        if tfield.at(c) < rm + 0.05:
            continue
        a_pt, b_pt = c - ext[0] * n_vec, c + ext[1] * n_vec
        span = ext[0] + ext[1]
        # at either end of its route the mover must leave the robot room on the path
        if min(ext) < rm + bar + params.mover_end_gap_m:
            continue
        d_start = _seg_dist(start_xy, a_pt, b_pt)
        d_goal = _seg_dist(goal_xy, a_pt, b_pt)
        if min(d_start, d_goal) < need:
            continue
        t_meet, timed_by = sc / params.arrival_speed_mps, f"a robot at {params.arrival_speed_mps:g} m/s"
        if arrival is not None:
            dist = np.hypot(*(arrival[:, 1:3] - c).T)
            near = int(np.argmin(dist))
            if dist[near] <= params.arrival_match_m:
                t_meet, timed_by = float(arrival[near, 0]), "the dry run"
        if u <= 0.0:
            phase = 0.0
        else:
            at = ext[0] if forward else 2 * span - ext[0]  # route distance where it is on the path
            phase = ((at - t_meet * u) % (2 * span)) / u
        wait = 0.0
        if params.mover_repeat == "once":
            # start so as to reach the crossing at t_meet (waiting at the end first if it is far
            # off), then carry on to the far end and stop
            d0 = ext[0] - t_meet * u
            phase = max(d0, 0.0) / u if u > 0 else 0.0
            wait = max(-d0, 0.0) / u if u > 0 else 0.0
        mover = MovingObstacle(position_m=tuple(a_pt), radius_m=rm, waypoints_m=(tuple(a_pt), tuple(b_pt)),
                               speed_mps=u, repeat=params.mover_repeat, phase_s=phase, start_time_s=wait)
        p0, _ = mover.route_state(0.0)
        if np.hypot(*(p0 - start_xy)) < rm + robot.inscribed_radius_m + 0.2:
            mover = None
            continue
        crossing = c
        notes.append(f"mover: radius {rm:.2f} m, {u:.2f} m/s, back and forth over {span:.2f} m across the path at "
                     f"({c[0]:.2f}, {c[1]:.2f}) m = {f:.0%} of the path, on it at t = {t_meet:.1f} s "
                     f"(when {timed_by} gets there)")
        break
    else:
        notes.append("mover: could not be placed (path too short or too narrow for a crossing)")

    heading_pt = path.point_at(min(1.0, L))
    d0 = heading_pt - start_xy
    yaw = math.atan2(d0[1], d0[0]) if np.hypot(*d0) > 0 else 0.0
    world = World(known=grid, unknown_cells=static_cells, movers=(mover,) if mover else (),
                  sensor_range_m=params.sensor_range_m)
    return Scenario(
        world=world, path_m=path.points_m.copy(), start_state=RobotState(float(start_xy[0]), float(start_xy[1]), yaw),
        goal_m=goal_xy.copy(), static_cells=static_cells, static_centre_m=static_centre, crossing_m=crossing,
        seed=int(seed), notes=tuple(notes),
    )


def _seg_dist(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    d = b - a
    L2 = float(d @ d)
    u = 0.0 if L2 == 0 else min(1.0, max(0.0, float((p - a) @ d) / L2))
    return float(np.hypot(*(a + u * d - p)))


@dataclass(frozen=True)
class TrackingRun:
    """Plan + scenario + simulation."""

    plan: PlannedPath
    scenario: Scenario | None
    result: TrackResult | None

    @property
    def success(self) -> bool:
        return self.result is not None and self.result.success

    def to_dict(self, *, fan: bool = False, grid: GridMap | None = None) -> dict[str, Any]:
        """Plain-JSON dict. With ``grid``, every position and heading is in its map frame (the
        origin's yaw applied, :meth:`GridMap.to_map_frame`); without it, in the grid frame."""
        out = self._to_dict(fan=fan)
        if grid is not None and grid.yaw_rad != 0.0:
            _rotate_run_dict(out, grid, trajectory=None if self.result is None else self.result.trajectory)
        if grid is not None:
            out["frame"] = {"frame_id": "map", "origin": [grid.origin[0], grid.origin[1], grid.yaw_rad]}
        tr = out.get("trajectory")
        if tr is not None:  # the robot's pose [x, y, yaw] per control step (the frame of the positions)
            out["poses_m"] = [row[1:4] for row in tr["rows"]]
        return out

    def _to_dict(self, *, fan: bool = False) -> dict[str, Any]:
        out: dict[str, Any] = {
            "plan": {"success": self.plan.success, "source": self.plan.source, "reason": self.plan.reason,
                     "details": self.plan.details, "path_m": np.round(self.plan.path_m, 5).tolist()},
        }
        if self.scenario is not None:
            sc = self.scenario
            out["scenario"] = {
                "seed": sc.seed, "notes": list(sc.notes), "static_cells": sc.static_cells.tolist(),
                "static_centre_m": None if sc.static_centre_m is None else np.round(sc.static_centre_m, 5).tolist(),
                "crossing_m": None if sc.crossing_m is None else np.round(sc.crossing_m, 5).tolist(),
                "movers": [{"radius_m": m.radius_m, "speed_mps": m.speed_mps, "waypoints_m": [list(p) for p in m.waypoints_m],
                            "repeat": m.repeat, "phase_s": m.phase_s} for m in sc.world.movers],
                "sensor_range_m": sc.world.sensor_range_m,
            }
        if self.result is not None:
            out.update(self.result.to_dict(fan=fan))
        return out


def _rotate_run_dict(d: dict[str, Any], grid: GridMap, *, trajectory: np.ndarray | None = None) -> None:
    """Rotate every grid-frame position and heading of a :meth:`TrackingRun.to_dict` into the map frame.
    ``trajectory``: the run's exact ``(N, 6)`` rows, turned by :meth:`core.frames.MapFrame.poses` and
    rounded once (not the document's rounded copy, which would round twice)."""
    def pts(v):
        a = np.asarray(v, dtype=np.float64)
        return v if a.size == 0 else np.round(grid.to_map_frame(a), 5).tolist()

    d["plan"]["path_m"] = pts(d["plan"]["path_m"])
    sc = d.get("scenario")
    if sc:
        for k in ("static_centre_m", "crossing_m"):
            if sc.get(k) is not None:
                sc[k] = pts(sc[k])
        for m in sc.get("movers", []):
            m["waypoints_m"] = pts(m["waypoints_m"])
    tr = d.get("trajectory")
    if tr and tr["rows"]:
        rows = np.array(trajectory if trajectory is not None else tr["rows"], dtype=np.float64).reshape(-1, 6)
        rows[:, 1:4] = grid.map_frame.poses(rows[:, 1:4])
        tr["rows"] = np.round(rows, 5).tolist()
    ob = d.get("obstacles")
    if ob and np.asarray(ob["positions_m"]).size:
        ob["positions_m"] = pts(ob["positions_m"])
    for p in d.get("plans", []):
        p["path_m"] = pts(p["path_m"])
    if "goal_m" in d:
        d["goal_m"] = pts(d["goal_m"])
    if "fan" in d:
        d["fan"] = [[pts(c) if len(c) else c for c in step] for step in d["fan"]]


def timed_scenario(grid: GridMap, path_m: np.ndarray, *, seed: int, robot: RobotParams = RobotParams(),
                   dwa: DwaParams = DwaParams(), recovery: RecoveryParams = RecoveryParams(),
                   sim: SimParams = SimParams(), scenario: ScenarioParams = ScenarioParams(),
                   planner=None) -> Scenario:
    """:func:`paper_scenario` on ``path_m``, with the mover timed as ``scenario.mover_timing`` says.

    With ``"dry-run"`` the robot first drives the scenario without the mover, until it is past the
    mover's latest possible crossing (``mover_fraction[1]`` of the path + ``arrival_match_m`` +
    1 m), and the mover is timed to meet it where it came nearest the crossing; the placement is
    the same.
    """
    sc = paper_scenario(grid, path_m, seed=seed, params=scenario, robot=robot)
    if scenario.mover_timing == "dry-run" and len(sc.world.movers):
        # the same world without the mover, driven until past the latest possible crossing (the
        # rest of the drive cannot time the mover); the timeout as before, should it never get there
        w0 = replace(sc.world, movers=())
        reach_m = scenario.mover_fraction[1] * TrackPath.from_points(sc.path_m).length_m
        dry_sim = replace(sim, record_fan=False, timeout_s=15.0 + 3.0 * reach_m / robot.v_max_mps)
        dry = simulate(grid, w0, sc.path_m, sc.start_state, sc.goal_m, robot=robot, dwa=dwa, recovery=recovery,
                       sim=dry_sim, planner=planner, until_m=reach_m + scenario.arrival_match_m + 1.0)
        sc = paper_scenario(grid, path_m, seed=seed, params=scenario, robot=robot, arrival=dry.trajectory[:, :3])
    return sc


def run_tracking(grid: GridMap, start, goal, *, seed: int, robot: RobotParams = RobotParams(),
                 dwa: DwaParams = DwaParams(), recovery: RecoveryParams = RecoveryParams(),
                 sim: SimParams = SimParams(), scenario: ScenarioParams = ScenarioParams(),
                 use_pipeline: bool = True, replan: bool = True, unknown: str = "obstacle") -> TrackingRun:
    """Plan from ``start`` to ``goal`` (cells), add the Sec 4.4 obstacles from ``seed``, and track.

    A failed plan is data (``plan.success`` False, no scenario or result). With
    ``scenario.mover_timing == "dry-run"`` the robot first drives the scenario without the mover
    (up to the mover's latest possible crossing), and the mover is timed to meet it there.
    """
    if sim.timeout_s is not None:  # refuse a run that could not finish before planning it
        from .simulate import check_run_budget

        check_run_budget(sim.timeout_s, dwa=dwa, robot=robot)
    pp = plan_for_tracking(grid, start, goal, robot=robot, margin_m=dwa.safety_margin_m, use_pipeline=use_pipeline,
                           unknown=unknown)
    if not pp.success:
        return TrackingRun(pp, None, None)
    grid = grid.resolve_unknown(unknown)
    planner = make_replanner(robot=robot, margin_m=dwa.safety_margin_m) if replan else None
    sc = timed_scenario(grid, pp.path_m, seed=seed, robot=robot, dwa=dwa, recovery=recovery, sim=sim,
                        scenario=scenario, planner=planner)
    res = simulate(grid, sc.world, sc.path_m, sc.start_state, sc.goal_m, robot=robot, dwa=dwa, recovery=recovery,
                   sim=sim, planner=planner)
    return TrackingRun(pp, sc, res)
