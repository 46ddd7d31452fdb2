"""The core runs behind the animations, as plain functions (no viser): what to compute for "A*
search", "Q-learning repair", "B-spline", "DWA tracking" and "the whole fused method" on one map.

All computing is core's: ``core.planners.plan``, ``core.safety.run_pipeline``,
``core.control.scenario.run_tracking`` (plan on the map inflated by the robot, place the Sec 4.4
obstacles from a seed, simulate) or, when the user placed obstacles in the studio,
``core.control.scenario.plan_for_tracking`` + ``core.control.simulate.simulate`` in a
``core.control.world.World`` made of those obstacles. The functions take a ``task``
(:class:`studio.anim.player.BackgroundTask` or None) to report progress between stages and to stop
there when cancelled; a whole run can also go to a child process (:func:`call_in_process`), which
Cancel terminates.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import time
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np

from core.grid import GridMap

__all__ = ["AnimationRun", "KINDS", "compute", "pipeline_params", "tracking_run", "placed_world", "call_in_process",
           "CONDITION_LABELS", "condition_key", "condition_pair"]


def _conditions() -> dict[str, str]:
    from core.experiments.robustness import CONDITIONS

    return {k: f"{k}: {c.description}" for k, c in CONDITIONS.items()}


CONDITION_LABELS: dict[str, str] = _conditions()
"""Disturbance conditions (``core.experiments.robustness.CONDITIONS``): key -> dropdown label."""


def condition_key(value: Any) -> str:
    """The condition key of a dropdown label or key; ValueError for anything else (a tab may send
    any string)."""
    v = str(value)
    if v in CONDITION_LABELS:
        return v
    for k, label in CONDITION_LABELS.items():
        if label == v:
            return k
    raise ValueError(f"unknown disturbance condition {v[:60]!r}; one of {', '.join(CONDITION_LABELS)}")

KINDS = {
    "method": "Whole fused method (A*, Q-learning, B-spline, DWA)",
    "astar": "A* search",
    "qlearning": "Q-learning repair of unsafe segments",
    "bspline": "B-spline smoothing",
    "dwa": "DWA tracking (moving + unknown obstacle)",
}
"""Animation kinds: key -> label of the Animate panel's dropdown."""


@dataclass(frozen=True)
class AnimationRun:
    """What one "Compute" produced: the core results an animation is built from."""

    kind: str
    grid: GridMap
    start: tuple[int, int]
    goal: tuple[int, int]
    plan: Any = None
    """A :class:`core.results.PlanResult` (A* search)."""
    pipeline: Any = None
    """A :class:`core.safety.PipelineResult` (Q-learning, B-spline, whole method)."""
    tracking: Any = None
    """A :class:`core.control.scenario.TrackingRun` (DWA, whole method)."""
    elapsed_s: float = 0.0
    notes: tuple[str, ...] = ()


def pipeline_params(params: Any = None, *, mode: str = "full") -> Any:
    """``params`` (a PipelineParams or None) with the given mode (the Q-learning stage must run)."""
    from dataclasses import replace

    from core.safety import PipelineParams

    p = params if isinstance(params, PipelineParams) else PipelineParams()
    return p if p.mode == mode else replace(p, mode=mode)


def _disc_cells(grid: GridMap, x_m: float, y_m: float, radius_m: float) -> np.ndarray:
    """Free cells whose centres lie within ``radius_m`` of ``(x_m, y_m)`` (at least the cell under it):
    the user's placed disc as the grid cells the World takes."""
    r = int(math.ceil(radius_m / grid.resolution)) + 1
    c0 = grid.world_to_cell(np.array([x_m, y_m]))
    xs, ys = np.meshgrid(np.arange(c0[0] - r, c0[0] + r + 1), np.arange(c0[1] - r, c0[1] + r + 1))
    cells = np.stack([xs.ravel(), ys.ravel()], axis=1)
    on = (cells[:, 0] >= 0) & (cells[:, 0] < grid.width) & (cells[:, 1] >= 0) & (cells[:, 1] < grid.height)
    cells = cells[on]
    d = np.hypot(*(grid.cell_to_world(cells) - np.array([x_m, y_m])).T)
    cells = cells[(d <= radius_m) | (cells == c0).all(axis=1)]
    return cells[~grid.occupancy[cells[:, 1], cells[:, 0]]].astype(np.int64)


def placed_world(grid: GridMap, placed: Sequence[Any], *, sensor_range_m: float | None = None) -> Any:
    """A ``core.control.world.World`` of the studio's placed obstacles (``studio.session.PlacedObstacle``):
    each moving one a disc at constant velocity that bounces off walls, each unknown one the disc
    of cells under it."""
    from core.control.scenario import ScenarioParams
    from core.control.world import MovingObstacle, World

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


def _scenario(grid: GridMap, start, goal, *, seed: int, placed: Sequence[Any]):
    """``(plan, scenario)``: the plan and the Sec 4.4 scenario from ``seed`` (timed by a dry run), or
    the placed obstacles' world; scenario None without a plan."""
    from core.control.robot import RobotParams, RobotState
    from core.control.scenario import Scenario, make_replanner, plan_for_tracking, timed_scenario

    pp = plan_for_tracking(grid, start, goal)
    if not pp.success:
        return pp, None
    path = np.asarray(pp.path_m, dtype=np.float64)
    if not placed:
        return pp, timed_scenario(grid, path, seed=int(seed), robot=RobotParams(), planner=make_replanner())
    world = placed_world(grid, placed)
    d = path[min(1, len(path) - 1)] - path[0]
    yaw = float(math.atan2(d[1], d[0])) if np.hypot(*d) > 0 else 0.0
    st = RobotState(float(path[0, 0]), float(path[0, 1]), yaw)
    return pp, Scenario(world=world, path_m=path, start_state=st, goal_m=path[-1].copy(),
                        static_cells=world.unknown_cells, static_centre_m=None, crossing_m=None, seed=int(seed),
                        notes=(f"{len(world.movers)} moving and {len(world.unknown_cells)} unknown cell(s), placed in the studio",))


def _disturbed(grid: GridMap, pp: Any, sc: Any, *, seed: int, condition: str, variant: str) -> Any:
    """The ``TrackingRun`` of scenario ``sc`` under ``condition`` (its pedestrians join the world)."""
    from dataclasses import replace

    from core.control.scenario import TrackingRun
    from core.experiments.robustness import run_condition

    res, world = run_condition(grid, sc, condition=condition, seed=int(seed), variant=variant, record_fan=True)
    notes = sc.notes + ((f"disturbance: {CONDITION_LABELS[condition]}",) if condition != "nominal" else ())
    return TrackingRun(pp, replace(sc, world=world, notes=notes), res)


def condition_pair(grid: GridMap, start, goal, *, seed: int = 0, conditions: Sequence[str] = ("nominal", "combined"),
                   variant: str = "baseline", placed: Sequence[Any] = (), check: Callable[[], None] | None = None) -> tuple:
    """The same plan and seeded world tracked under each of ``conditions`` (for the comparison
    view): a tuple of ``TrackingRun`` (without a plan: one failed run per condition)."""
    from core.control.scenario import TrackingRun

    keys = [condition_key(c) for c in conditions]
    s = grid.check_free_cell(start, name="start")
    g = grid.check_free_cell(goal, name="goal")
    pp, sc = _scenario(grid, s, g, seed=int(seed), placed=tuple(placed))
    out = []
    for k in keys:
        if check is not None:
            check()
        out.append(TrackingRun(pp, None, None) if sc is None else _disturbed(grid, pp, sc, seed=seed, condition=k,
                                                                             variant=variant))
    return tuple(out)


def tracking_run(grid: GridMap, start: tuple[int, int], goal: tuple[int, int], *, seed: int = 0,
                 placed: Sequence[Any] = (), condition: str = "nominal", variant: str = "baseline") -> Any:
    """A ``TrackingRun``: with no placed obstacles the paper's Sec 4.4 scenario from ``seed``
    (``run_tracking``); otherwise the same plan, tracked through the placed obstacles. A
    ``condition`` other than "nominal" (or a DWA ``variant`` other than "baseline") adds that
    condition's disturbances (``core.experiments.robustness``): noisy pose, delay, slip, sensing
    noise, wandering pedestrians."""
    from core.control.scenario import Scenario, TrackingRun, make_replanner, plan_for_tracking, run_tracking

    placed = tuple(placed)
    condition = condition_key(condition)
    if condition != "nominal" or variant != "baseline":
        pp, sc = _scenario(grid, start, goal, seed=int(seed), placed=placed)
        if sc is None:
            return TrackingRun(pp, None, None)
        return _disturbed(grid, pp, sc, seed=int(seed), condition=condition, variant=variant)
    if not placed:
        return run_tracking(grid, start, goal, seed=int(seed))
    from core.control.dwa import DwaParams
    from core.control.robot import RobotParams, RobotState
    from core.control.simulate import simulate

    robot, dwa = RobotParams(), DwaParams()
    pp = plan_for_tracking(grid, start, goal, robot=robot, margin_m=dwa.safety_margin_m)
    if not pp.success:
        return TrackingRun(pp, None, None)
    world = placed_world(grid, placed)
    path = np.asarray(pp.path_m, dtype=np.float64)
    d = path[min(1, len(path) - 1)] - path[0]
    yaw = float(math.atan2(d[1], d[0])) if np.hypot(*d) > 0 else 0.0
    st = RobotState(float(path[0, 0]), float(path[0, 1]), yaw)
    sc = Scenario(world=world, path_m=path, start_state=st, goal_m=path[-1].copy(), static_cells=world.unknown_cells,
                  static_centre_m=None, crossing_m=None, seed=int(seed),
                  notes=(f"{len(world.movers)} moving and {len(world.unknown_cells)} unknown cell(s), placed in the studio",))
    res = simulate(grid, world, path, st, path[-1], robot=robot, dwa=dwa,
                   planner=make_replanner(robot=robot, margin_m=dwa.safety_margin_m))
    return TrackingRun(pp, sc, res)


def compute(kind: str, grid: GridMap, start: tuple[int, int], goal: tuple[int, int], *, planner: str = "adaptive",
            planner_params: Any = None, pipeline: Any = None, seed: int = 0, placed: Sequence[Any] = (),
            plan_result: Any = None, task: Any = None, condition: str = "nominal", variant: str = "baseline") -> AnimationRun:
    """Run the core for animation ``kind`` (a key of :data:`KINDS`).

    ``plan_result`` (a PlanResult already computed for this map) is reused by "astar"; ``pipeline``
    (PipelineParams) parameterises the Q-learning / B-spline stages; ``seed`` places the Sec 4.4
    obstacles; ``placed`` are the studio's placed obstacles (they replace the scenario's);
    ``condition`` and ``variant`` pick the DWA run's disturbances and DWA (:func:`tracking_run`).
    """
    if kind not in KINDS:
        raise ValueError(f"unknown animation {kind!r}; one of {', '.join(KINDS)}")
    t0 = time.perf_counter()
    s = grid.check_free_cell(start, name="start")
    g = grid.check_free_cell(goal, name="goal")

    def say(f: float | None, msg: str) -> None:
        if task is not None:
            task.progress(f, msg)

    out: dict[str, Any] = {}
    notes: list[str] = []
    if kind == "astar":
        if plan_result is not None:
            out["plan"] = plan_result
        else:
            from core.planners import PLANNERS, plan

            say(0.1, f"Searching ({planner} A*)")
            out["plan"] = plan(grid, s, g, planner=planner if planner in PLANNERS else "adaptive", params=planner_params)
    if kind in ("qlearning", "bspline", "method"):
        from core.safety import run_pipeline

        say(0.05, "Planning: adaptive A*, unsafe segments, Q-learning, B-spline")
        pr = run_pipeline(grid, s, g, params=pipeline_params(pipeline, mode="full"))
        out["pipeline"] = pr
        if not pr.success:
            notes.append(f"no path: {pr.reason}")
    if kind in ("dwa", "method") and not notes:
        say(0.45 if kind == "method" else 0.1, "Tracking with DWA" + (" through the placed obstacles" if placed else f" (Sec 4.4 scenario, seed {seed})"))
        out["tracking"] = tracking_run(grid, s, g, seed=seed, placed=placed, condition=condition, variant=variant)
        tr = out["tracking"]
        if not tr.plan.success:
            notes.append(f"tracking: no path ({tr.plan.reason})")
    say(1.0, "Done")
    return AnimationRun(kind=kind, grid=grid, start=s, goal=g, elapsed_s=time.perf_counter() - t0, notes=tuple(notes), **out)


# ---------------------------------------------------------------------------------------------- child process
def _child(conn: Any, fn: Callable[..., Any], args: tuple, kwargs: dict) -> None:  # pragma: no cover - child process
    try:
        conn.send(("ok", fn(*args, **kwargs)))
    except BaseException as exc:
        conn.send(("err", f"{type(exc).__name__}: {exc}"))
    finally:
        conn.close()


def call_in_process(fn: Callable[..., Any], *args: Any, task: Any = None, poll_s: float = 0.1, **kwargs: Any) -> Any:
    """``fn(*args, **kwargs)`` in a spawned child process; ``task.cancel()`` terminates it (the
    parent then raises ``TaskCancelled`` from ``task.check()``). A ValueError in the child comes
    back as ValueError, anything else as RuntimeError."""
    ctx = mp.get_context("spawn")
    parent, child = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_child, args=(child, fn, args, kwargs), daemon=True)
    proc.start()
    child.close()
    try:
        while True:
            if parent.poll(poll_s):
                try:
                    kind, payload = parent.recv()
                except EOFError:
                    raise RuntimeError("the worker process ended without a result") from None
                if kind == "ok":
                    return payload
                if payload.startswith("ValueError: "):
                    raise ValueError(payload[len("ValueError: "):])
                raise RuntimeError(payload)
            if task is not None and task.cancelled:
                task.check()
            if not proc.is_alive() and not parent.poll(0):
                raise RuntimeError(f"the worker process died (exit code {proc.exitcode})")
    finally:
        if proc.is_alive():
            proc.terminate()
        proc.join(1.0)
        parent.close()
