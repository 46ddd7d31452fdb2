"""One tracking run as a front end asks for it: the paper's Sec 4.4 scenario from a seed, or a
world of obstacles the user placed, optionally under disturbances.

:func:`tracking_run` plans the path the disc robot can follow (:func:`~core.control.scenario.plan_for_tracking`),
builds the scenario (:func:`~core.control.scenario.timed_scenario`, or :func:`placed_world` for
placed obstacles) and simulates it. With ``disturbances`` (a :class:`~core.control.disturbances.Disturbances`,
e.g. a robustness condition's from :func:`core.experiments.robustness.condition_disturbances`)
the pedestrians join the world and every stretch between collision checks is proved free, as the
robustness sweep runs it (:func:`disturbed_run`).

A placed obstacle is any object with ``kind`` (``"moving"`` or ``"unknown"``), ``x_m``, ``y_m``,
``radius_m``, ``heading_rad`` and ``speed_mps`` (the studio's ``PlacedObstacle``): a moving one is a
disc at constant velocity that bounces off walls, an unknown one the disc of cells under it.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any, Sequence

import numpy as np

from ..grid import GridMap
from .disturbances import Disturbances
from .dwa import DwaParams
from .robot import RobotParams, RobotState
from .scenario import (PlannedPath, Scenario, ScenarioParams, TrackingRun, make_replanner, plan_for_tracking,
                       run_tracking, timed_scenario)
from .simulate import SimParams, TrackResult, simulate
from .world import MovingObstacle, World

__all__ = ["tracking_run", "tracking_scenario", "disturbed_run", "simulate_disturbed", "placed_world"]


def _disc_cells(grid: GridMap, x_m: float, y_m: float, radius_m: float) -> np.ndarray:
    """Free cells whose centres lie within ``radius_m`` of ``(x_m, y_m)`` (at least the cell under it)."""
    r = int(math.ceil(radius_m / grid.resolution)) + 1
    c0 = grid.world_to_cell(np.array([x_m, y_m]))
    xs, ys = np.meshgrid(np.arange(c0[0] - r, c0[0] + r + 1), np.arange(c0[1] - r, c0[1] + r + 1))
    cells = np.stack([xs.ravel(), ys.ravel()], axis=1)
    on = (cells[:, 0] >= 0) & (cells[:, 0] < grid.width) & (cells[:, 1] >= 0) & (cells[:, 1] < grid.height)
    cells = cells[on]
    d = np.hypot(*(grid.cell_to_world(cells) - np.array([x_m, y_m])).T)
    cells = cells[(d <= radius_m) | (cells == c0).all(axis=1)]
    return cells[~grid.occupancy[cells[:, 1], cells[:, 0]]].astype(np.int64)


def placed_world(grid: GridMap, placed: Sequence[Any], *, sensor_range_m: float | None = None) -> World:
    """A :class:`World` of placed obstacles (see the module doc) on ``grid``."""
    movers, cells = [], []
    for o in placed:
        if o.kind == "moving":
            v = (o.speed_mps * math.cos(o.heading_rad), o.speed_mps * math.sin(o.heading_rad))
            movers.append(MovingObstacle(position_m=(o.x_m, o.y_m), velocity_mps=v, radius_m=o.radius_m))
        else:
            cells.append(_disc_cells(grid, o.x_m, o.y_m, o.radius_m))
    unknown = np.concatenate(cells) if cells else np.zeros((0, 2), np.int64)
    rng = ScenarioParams().sensor_range_m if sensor_range_m is None else float(sensor_range_m)
    return World(known=grid, unknown_cells=unknown, movers=tuple(movers), sensor_range_m=rng)


def _placed_scenario(grid: GridMap, path: np.ndarray, placed: Sequence[Any], seed: int) -> Scenario:
    world = placed_world(grid, placed)
    d = path[min(1, len(path) - 1)] - path[0]
    yaw = float(math.atan2(d[1], d[0])) if np.hypot(*d) > 0 else 0.0
    st = RobotState(float(path[0, 0]), float(path[0, 1]), yaw)
    return Scenario(world=world, path_m=path, start_state=st, goal_m=path[-1].copy(), static_cells=world.unknown_cells,
                    static_centre_m=None, crossing_m=None, seed=int(seed),
                    notes=(f"{len(world.movers)} moving and {len(world.unknown_cells)} unknown cell(s), placed in the studio",))


def tracking_scenario(grid: GridMap, start, goal, *, seed: int, placed: Sequence[Any] = (),
                      robot: RobotParams = RobotParams(), unknown: str = "obstacle",
                      use_pipeline: bool = True) -> tuple[PlannedPath, Scenario | None]:
    """``(plan, scenario)``: the plan for ``robot`` and the Sec 4.4 scenario from ``seed`` (timed
    by a dry run), or the placed obstacles' world; the scenario is None without a plan."""
    pp = plan_for_tracking(grid, start, goal, robot=robot, unknown=unknown, use_pipeline=use_pipeline)
    if not pp.success:
        return pp, None
    path = np.asarray(pp.path_m, dtype=np.float64)
    known = grid.resolve_unknown(unknown)
    if not placed:
        return pp, timed_scenario(known, path, seed=int(seed), robot=robot, planner=make_replanner(robot=robot))
    return pp, _placed_scenario(known, path, placed, seed)


def simulate_disturbed(grid: GridMap, scenario: Scenario, *, disturbances: Disturbances, dwa: DwaParams = DwaParams(),
                       record_fan: bool = True, robot: RobotParams = RobotParams(),
                       advice: Any = None, estimator: Any = None,
                       replan_margin_m: float | None = None) -> tuple[TrackResult, World]:
    """Track ``scenario`` under ``disturbances``: their pedestrians and small obstacles join the
    world, every stretch between collision checks is proved free. ``advice`` (a
    :class:`~core.control.strategies.ReplanAdvice`) is handed to the simulator's re-plans,
    ``estimator`` (a :class:`~core.control.estimation.EkfParams`) replaces the localiser by an EKF,
    ``replan_margin_m`` is the margin re-plans inflate by beyond the radius (None: the DWA's default).
    ``(result, world with the pedestrians)``."""
    world = disturbances.with_pedestrians(scenario.world, scenario.path_m)
    res = simulate(grid, world, scenario.path_m, scenario.start_state, scenario.goal_m, robot=robot, dwa=dwa,
                   sim=SimParams(record_fan=record_fan, exact_collisions=True),
                   planner=make_replanner(robot=robot) if replan_margin_m is None else
                   make_replanner(robot=robot, margin_m=float(replan_margin_m)),
                   disturbances=disturbances, advice=advice, estimator=estimator)
    return res, world


def disturbed_run(grid: GridMap, planned: PlannedPath, scenario: Scenario, *, disturbances: Disturbances,
                  dwa: DwaParams = DwaParams(), note: str = "", robot: RobotParams = RobotParams(),
                  advice: Any = None, estimator: Any = None, replan_margin_m: float | None = None) -> TrackingRun:
    """:func:`simulate_disturbed` with the candidate fan recorded, as a :class:`TrackingRun`;
    ``note`` joins the scenario's notes."""
    res, world = simulate_disturbed(grid, scenario, disturbances=disturbances, dwa=dwa, robot=robot, advice=advice,
                                    estimator=estimator, replan_margin_m=replan_margin_m)
    notes = scenario.notes + ((note,) if note else ())
    return TrackingRun(planned, replace(scenario, world=world, notes=notes), res)


def tracking_run(grid: GridMap, start, goal, *, seed: int = 0, placed: Sequence[Any] = (),
                 disturbances: Disturbances | None = None, dwa: DwaParams | None = None, note: str = "",
                 robot: RobotParams = RobotParams(), unknown: str = "obstacle", use_pipeline: bool = True,
                 replan: bool = True, sim: SimParams | None = None, scenario: Any = None,
                 recovery: Any = None) -> TrackingRun:
    """A :class:`TrackingRun` for ``robot`` (its footprint in the plan, its limits in the DWA, its
    disc in the simulator's collisions): with no placed obstacles the paper's Sec 4.4 scenario from
    ``seed`` (:func:`~core.control.scenario.run_tracking`); otherwise the same plan tracked through
    the placed obstacles. ``disturbances`` (None: none) runs it as :func:`disturbed_run` does, by
    default with every coping strategy and the safety filter's bounds from the disturbances
    (:func:`~core.control.strategies.coping_setup`); a given ``dwa``'s filter bounds are widened
    to the disturbances' (never narrower than what the robot's own disturbances need).
    ``dwa`` None otherwise: :class:`DwaParams` (the safety filter on)."""
    placed = tuple(placed)
    if disturbances is not None:
        from .strategies import coping_setup

        pp, sc = tracking_scenario(grid, start, goal, seed=int(seed), placed=placed, robot=robot, unknown=unknown,
                                   use_pipeline=use_pipeline)
        if sc is None:
            return TrackingRun(pp, None, None)
        known = grid.resolve_unknown(unknown)
        d, advice, ekf = coping_setup(disturbances, resolution_m=known.resolution, dwa=dwa)
        return disturbed_run(known, pp, sc, disturbances=disturbances, dwa=d, note=note, robot=robot, advice=advice,
                             estimator=ekf, replan_margin_m=robot.margin_m if dwa is None else None)
    if dwa is None:
        dwa = DwaParams()
    if not placed:
        kw: dict[str, Any] = {}
        for name, v in (("sim", sim), ("scenario", scenario), ("recovery", recovery)):
            if v is not None:
                kw[name] = v
        return run_tracking(grid, start, goal, seed=int(seed), dwa=dwa, robot=robot, unknown=unknown,
                            use_pipeline=use_pipeline, replan=replan, **kw)
    pp = plan_for_tracking(grid, start, goal, robot=robot, margin_m=dwa.safety_margin_m, unknown=unknown,
                           use_pipeline=use_pipeline)
    if not pp.success:
        return TrackingRun(pp, None, None)
    known = grid.resolve_unknown(unknown)
    path = np.asarray(pp.path_m, dtype=np.float64)
    sc = _placed_scenario(known, path, placed, seed)
    res = simulate(known, sc.world, path, sc.start_state, path[-1], robot=robot, dwa=dwa,
                   sim=sim if sim is not None else SimParams(),
                   planner=make_replanner(robot=robot, margin_m=dwa.safety_margin_m) if replan else None)
    return TrackingRun(pp, sc, res)
