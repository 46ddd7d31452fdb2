"""The tracking simulation: step the world and the DWA-driven robot until goal, collision or timeout.

Each control period ``dt_s`` (DwaParams):

1. **Sense.** Unknown static cells within sensor range enter the known map (a new GridMap and a
   locally updated clearance field); if that pulls any remaining path point below the safety bar
   (robot radius + DWA margin) the global path is re-planned from the robot's position.
2. **Decide.** :class:`~core.control.tracker.DwaTracker` runs :func:`~core.control.dwa.dwa_step` with
   the known static map and the movers in sensor range (constant-velocity prediction), or a
   recovery stage; a "replan" recovery calls the planner.
3. **Move.** The robot follows the commanded (v, omega) exactly (closed-form arc) while the movers
   move; both are checked in ``substeps`` sub-steps against the *true* world: static clearance with
   the exact ``GridMap.clearance_at`` of the true map, movers disc to disc. A collision ends the
   run, as do reaching the goal (within ``goal_tolerance_m``), giving up after repeated stuck
   recoveries, and the timeout.

**Disturbances** (:mod:`core.control.disturbances`, optional): the DWA then decides from an
estimated pose, sees the movers and the unknown cells through its noisy sensor, and its commands
reach the wheels late and with slip; wandering pedestrians join the movers. Collisions and clearances
are always measured on the *true* pose against the *true* world. With ``SimParams.exact_collisions``
the stretch between two checks is also covered: clearance is 1-Lipschitz along the motion, so a
stretch whose end clearances could dip below the radius in between is bisected until it provably
does not (or a sample inside it collides).

Everything is deterministic: the same inputs (and disturbance seed) give the same :class:`TrackResult`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from ..clearance.field import EXACT_M, ClearanceField, clearance_field
from ..grid import GridMap
from ..results import readonly
from ..params import check_number, param, validate_params
from .dwa import DwaParams, RecoveryParams, exact_clearance_needed_m, rollout_points
from .path import TrackPath
from .robot import RobotParams, RobotState, arc_rollout
from .tracker import DwaTracker
from .world import World

__all__ = ["SimParams", "Event", "TrackMetrics", "TrackResult", "simulate", "EVENT_KINDS", "Planner"]

EVENT_KINDS = ("sensed", "replan", "stuck", "recovered", "collision", "goal", "timeout", "passed")
"""Kinds of :class:`Event` (a run that gives up after repeated stuck recoveries ends with a
"stuck" event whose detail says so)."""

Planner = Callable[[GridMap, np.ndarray, np.ndarray], "np.ndarray | None"]
"""``planner(known_grid, from_xy_m, goal_xy_m) -> (N, 2) path [m] or None`` (re-planning)."""


MAX_SIM_STEPS = 1_000_000
"""Most control steps of one simulated run (``timeout_s / dt_s``): a day of simulated time at the
paper's 0.1 s period is 864 000; each step is one DWA decision and, recorded, a frame."""

MAX_RUN_ROLLOUT_POINTS = 5e9
"""Most rollout check points of one simulated run (control steps x
:func:`~core.control.dwa.rollout_points` per decision), minutes of DWA at worst: the defaults on a
40 m roadway need about 2e7, a 5 km path 2e9; a 1 ms control period (500 time steps per rollout)
on the same roadway would need 5e10."""


def check_run_budget(timeout_s: float, *, dwa: DwaParams, robot: RobotParams) -> int:
    """The control steps of a run of ``timeout_s`` simulated seconds, or ValueError naming the
    fields when they exceed :data:`MAX_SIM_STEPS` or the run's rollout points exceed
    :data:`MAX_RUN_ROLLOUT_POINTS` (checked before the run, so it is refused at once)."""
    dt = dwa.dt_s
    n_max = int(math.ceil(timeout_s / dt - 1e-9))
    if n_max > MAX_SIM_STEPS:
        raise ValueError(
            f"SimParams.timeout_s: {timeout_s:g} s of simulated time at DwaParams.dt_s = {dt:g} s is {n_max:,} control "
            f"steps, more than the cap of {MAX_SIM_STEPS:,}; use a shorter timeout_s or a larger dt_s")
    per = rollout_points(params=dwa, robot=robot)
    if n_max * per > MAX_RUN_ROLLOUT_POINTS:
        raise ValueError(
            f"DwaParams.dt_s = {dt:g} s: up to {n_max:,} control steps ({timeout_s:g} s of simulated time) of {per:,} "
            f"rollout check points each is {n_max * per:.3g} points, more than the cap of {MAX_RUN_ROLLOUT_POINTS:.0e} "
            f"for one run; use a larger dt_s or check_step_m, fewer samples, or a shorter SimParams.timeout_s")
    return n_max


@dataclass(frozen=True)
class SimParams:
    """Simulation settings (ours)."""

    goal_tolerance_m: float = param(
        0.3, unit="m", lo=0.0, lo_open=True, hi=100.0,
        doc="""The goal is reached when the robot's centre is this close [m].""",
        why="""beyond any goal region""")
    timeout_s: float | None = param(
        None, kind="float", unit="s", lo=0.0, lo_open=True, hi=86400.0,
        doc="""Simulated time limit [s]; None = 30 s + 4 x path length / v_max.""",
        why="""a day of simulated time; timeout / dt_s control steps are also capped (MAX_SIM_STEPS)""")
    substeps: int = param(4, lo=1, hi=100, doc="""Collision checks per control period of the true motion.""")
    record_fan: bool = param(True, doc="""Keep up to DwaParams.fan_size candidate rollouts per step for drawing.""")
    exact_collisions: bool = param(
        False,
        doc="""Also prove every stretch between two collision checks free (Lipschitz bisection down to
        1 mm); False checks the ``substeps`` samples only (the behaviour before disturbances).""")

    def __post_init__(self) -> None:
        validate_params(self)


@dataclass(frozen=True)
class Event:
    """Something that happened during a run."""

    t_s: float
    """Simulated time [s]."""
    kind: str
    """One of :data:`EVENT_KINDS`."""
    detail: str = ""
    """Human-readable detail."""
    xy_m: tuple[float, float] | None = None
    """Robot position [m] at the event."""

    def to_dict(self) -> dict[str, Any]:
        return {"t_s": round(self.t_s, 6), "kind": self.kind, "detail": self.detail,
                "xy_m": None if self.xy_m is None else [round(v, 6) for v in self.xy_m]}


@dataclass(frozen=True)
class TrackMetrics:
    """How the run went."""

    success: bool
    """Goal reached without collision."""
    reason: str
    """"goal", "collision", "stuck", "timeout", or "passed" (a run with ``until_m`` that got there)."""
    time_to_goal_s: float
    """Simulated time [s] at the goal (``nan`` when not reached)."""
    duration_s: float
    """Simulated time [s] of the run."""
    distance_m: float
    """Distance travelled [m]."""
    min_clearance_static_m: float
    """Smallest robot-centre clearance [m] to the true static map (collision when < radius)."""
    min_clearance_moving_m: float
    """Smallest centre distance minus mover radius [m] (collision when < robot radius; ``inf`` with no movers)."""
    collisions: int
    """Number of collisions (0 or 1: a collision ends the run)."""
    replans: int
    """Successful global re-plans."""
    stuck_events: int
    recovered_events: int
    sensed_cells: int
    """Unknown cells that entered the known map."""
    steps: int
    """Control steps."""
    dwa_step_ms_median: float
    """Median wall time [ms] of a DWA step (informative only)."""

    def to_dict(self) -> dict[str, Any]:
        out = {}
        for k, v in self.__dict__.items():
            out[k] = None if isinstance(v, float) and not math.isfinite(v) else v
        return out


@dataclass(frozen=True)
class TrackResult:
    """One tracking run: what the robot did, what the obstacles did, and why it ended."""

    trajectory: np.ndarray
    """``(N, 6)`` ``[t, x, y, yaw, v, omega]`` per control step, the start first."""
    mover_positions: np.ndarray
    """``(N, K, 2)`` mover centres [m] at the same times."""
    mover_radii: np.ndarray
    """``(K,)`` [m]."""
    fan: np.ndarray
    """``(N, F, P, 2)`` float32 candidate rollouts per step (NaN-padded; the chosen one first)."""
    chosen: np.ndarray
    """``(N, P, 2)`` float32 chosen rollout per step (NaN where none: recovery or last step)."""
    targets: np.ndarray
    """``(N, 2)`` look-ahead point per step (NaN while rotating)."""
    modes: np.ndarray
    """``(N,)`` str: "dwa", "rotate", "lookahead", "stopped" ("" on the last row)."""
    events: tuple[Event, ...]
    sensed_cells: np.ndarray
    """``(n, 2)`` cells that entered the known map, in order."""
    sensed_times_s: np.ndarray
    """``(n,)`` when each was sensed."""
    plans: tuple[tuple[float, np.ndarray], ...]
    """``(t_s, path_m)`` of the initial path and every re-plan."""
    known_grid: GridMap
    """The known map at the end of the run."""
    goal_m: np.ndarray
    metrics: TrackMetrics
    estimates: np.ndarray | None = None
    """``(N, 3)`` ``[x, y, yaw]`` the robot believed at each control step (with pose noise; NaN on
    the last row); None without disturbances (the belief is the truth)."""
    misplaced_cells: int = 0
    """Detected unknown cells that entered the known map elsewhere than their true cell (range noise
    and pose error)."""

    @property
    def success(self) -> bool:
        return self.metrics.success

    @property
    def path_m(self) -> np.ndarray:
        """The driven path ``(N, 2)`` ``[x, y]`` [m] (columns 1-2 of :attr:`trajectory`; the name
        every result type uses for its output path)."""
        return self.trajectory[:, 1:3]

    def to_dict(self, *, fan: bool = False) -> dict[str, Any]:
        """Plain-JSON dict (the candidate fan only when ``fan=True``: it is large)."""
        def r(a):
            return np.round(np.asarray(a, dtype=np.float64), 5).tolist()
        out = {
            "metrics": self.metrics.to_dict(),
            "events": [e.to_dict() for e in self.events],
            "trajectory": {"columns": ["t_s", "x_m", "y_m", "yaw_rad", "v_mps", "omega_radps"],
                           "rows": r(self.trajectory)},
            "obstacles": {"radii_m": r(self.mover_radii), "positions_m": r(self.mover_positions)},
            "sensed": {"cells": self.sensed_cells.tolist(), "times_s": r(self.sensed_times_s)},
            "plans": [{"t_s": float(t), "path_m": r(p)} for t, p in self.plans],
            "goal_m": r(self.goal_m),
            "modes": self.modes.tolist(),
        }
        if fan:
            out["fan"] = [[[q for q in c if np.isfinite(q).all()] for c in step] for step in np.round(self.fan, 4).tolist()]
        return out


def _blocked_by_new(path: TrackPath, s_from: float, old: ClearanceField, new: ClearanceField, bar: float,
                    cells: np.ndarray) -> bool:
    """True when the new ``cells`` pull a remaining path point below ``bar``. Only the points within
    ``bar`` of a new cell's square can be (elsewhere the new clearance is the old one)."""
    step = 0.5 * new.grid.resolution
    s = np.arange(max(0.0, s_from), path.length_m + step, step)
    pts = path.points_at_exact(s) if len(s) < 5000 else path.points_m
    g = new.grid
    c = g.cell_to_world(np.asarray(cells, dtype=np.int64).reshape(-1, 2))
    half = 0.5 * g.resolution
    lo, hi = c.min(axis=0) - half - bar, c.max(axis=0) + half + bar
    pts = pts[((pts >= lo) & (pts <= hi)).all(axis=1)]
    if len(pts):
        d = np.maximum(np.abs(pts[:, None, :] - c[None, :, :]) - half, 0.0)
        pts = pts[np.hypot(d[..., 0], d[..., 1]).min(axis=1) < bar + 1e-9]
    if not len(pts):
        return False
    c_new = np.asarray(new.at(pts, far_m=bar))  # above the bar a lower bound is as good
    c_old = np.asarray(old.at(pts, far_m=bar))
    return bool(((c_new < bar) & (c_new < c_old - 1e-12)).any())


def simulate(
    grid_known: GridMap,
    world: World,
    path_m: np.ndarray,
    start_state: RobotState,
    goal_m: np.ndarray | None = None,
    *,
    robot: RobotParams = RobotParams(),
    dwa: DwaParams = DwaParams(),
    recovery: RecoveryParams = RecoveryParams(),
    sim: SimParams = SimParams(),
    planner: Planner | None = None,
    disturbances=None,
    until_m: float | None = None,
) -> TrackResult:
    """Track ``path_m`` from ``start_state`` in ``world`` until goal, collision, stuck or timeout.

    ``grid_known`` is what the robot knows at the start (normally ``world.known``). ``goal_m``
    defaults to the path's end. ``planner`` re-plans the global path when a sensed obstacle blocks
    it or a stuck recovery asks for it (no re-planning when None). ``disturbances`` (a
    :class:`~core.control.disturbances.Disturbances`) adds pose noise, actuation delay and slip,
    sensing noise and dropouts; its pedestrians must already be in ``world``
    (:meth:`~core.control.disturbances.Disturbances.with_pedestrians`). ``until_m`` [m] ends the
    run (``reason`` "passed") once the robot's projection onto ``path_m`` is that far along it, for
    a run that only needs the first part of the drive (the scenario's dry run).
    """
    if not isinstance(grid_known, GridMap):
        raise ValueError(f"grid_known must be a GridMap, got {type(grid_known).__name__}")
    if not isinstance(world, World):
        raise ValueError(f"world must be a World, got {type(world).__name__}")
    if grid_known.shape != world.known.shape:
        raise ValueError(f"grid_known shape {grid_known.shape} differs from the world's {world.known.shape}")
    if not isinstance(start_state, RobotState):
        raise ValueError(f"start_state must be a RobotState, got {type(start_state).__name__}")
    path = TrackPath.from_points(path_m)
    goal = path.goal_m.copy() if goal_m is None else np.asarray(goal_m, dtype=np.float64).reshape(2)
    if not np.isfinite(goal).all():
        raise ValueError(f"goal_m must be finite, got {goal_m!r}")
    timeout = sim.timeout_s if sim.timeout_s is not None else 30.0 + 4.0 * path.length_m / robot.v_max_mps
    if until_m is not None:
        until_m = check_number("until_m", until_m, lo=0.0, unit="m")
    dt = dwa.dt_s
    n_max = check_run_budget(timeout, dwa=dwa, robot=robot)

    dist_state = None
    if disturbances is not None:
        from .disturbances import Disturbances

        if not isinstance(disturbances, Disturbances):
            raise ValueError(f"disturbances must be a Disturbances, got {type(disturbances).__name__}")
        dist_state = disturbances.start(dt) if disturbances.active else None
    estimates: list[tuple[float, float, float]] = []
    ws = world.initial_state()
    known = grid_known
    field_ = clearance_field(known, exact_m=max(EXACT_M, exact_clearance_needed_m(params=dwa, robot=robot)))
    true_grid = world.true_grid
    tracker = DwaTracker(path, params=dwa, robot=robot, recovery=recovery)
    bar = robot.radius_m + dwa.safety_margin_m
    n_pts = int(math.ceil(dwa.horizon_s / dt - 1e-9)) + 1
    fan_k = dwa.fan_size if sim.record_fan else 0
    radii = ws.radii

    state = start_state
    t = 0.0
    rows = [state_row(t, state)]
    movers_hist = [ws.positions.copy()]
    fans: list[np.ndarray] = []
    chosen: list[np.ndarray] = []
    targets: list[np.ndarray] = []
    modes: list[str] = []
    events: list[Event] = []
    sensed_c: list[np.ndarray] = []
    sensed_t: list[np.ndarray] = []
    plans: list[tuple[float, np.ndarray]] = [(0.0, path.points_m.copy())]
    dwa_ms: list[float] = []
    min_static = float(true_grid.clearance_at(state.xy))
    min_moving = _moving_clearance(state.xy, ws.positions, radii)
    distance = 0.0
    reason = "timeout"
    replans = 0
    t_goal = math.nan

    def ev(kind: str, detail: str = "") -> None:
        events.append(Event(t, kind, detail, (state.x_m, state.y_m)))

    def replan(why: str, belief: RobotState) -> None:
        nonlocal replans
        if planner is None:
            ev("replan", f"{why}; no planner, keeping the path")
            return
        try:
            new_path = planner(known, belief.xy, goal)
        except ValueError as exc:  # e.g. a noisy pose estimate inside an obstacle cell
            ev("replan", f"{why}; re-planning failed ({exc}), keeping the path")
            return
        if new_path is None or len(new_path) < 1:
            ev("replan", f"{why}; re-planning failed, keeping the path")
            return
        tracker.set_path(new_path, t_s=t, state=belief)
        # planning caches its safety model on the known grid, and the model refers back to the
        # grid: a cycle only the cyclic collector frees, late. Each re-plan plans on a new known
        # grid with whole-map fields (tens of MB on a 2000 x 2000 map): drop the cache, so the
        # grid is freed as soon as sensing replaces it.
        known.__dict__.pop("_safety_models", None)
        plans.append((t, tracker.path.points_m.copy()))
        replans += 1
        ev("replan", f"{why}; new path {tracker.path.length_m:.2f} m")

    if min_static < robot.radius_m or min_moving < robot.radius_m:
        ev("collision", "the start pose already overlaps an obstacle")
        reason = "collision"
        n_max = 0
    elif np.hypot(*(state.xy - goal)) <= sim.goal_tolerance_m:
        ev("goal", "start is within the goal tolerance")
        reason, t_goal, n_max = "goal", 0.0, 0

    for _k in range(n_max):
        # what the robot believes: its pose (noisy localisation) and, through it, what it senses
        est = state if dist_state is None else dist_state.estimate(state)
        estimates.append((est.x_m, est.y_m, est.yaw_rad))
        # 1. sense unknown static cells
        new_cells = ws.sense(state.xy) if dist_state is None else dist_state.sense(ws, state, est, known)
        if len(new_cells):
            old_field = field_
            field_ = field_.with_obstacles(new_cells)
            known = field_.grid
            sensed_c.append(new_cells)
            sensed_t.append(np.full(len(new_cells), t))
            centre = known.cell_to_world(new_cells).mean(axis=0)
            ev("sensed", f"{len(new_cells)} unknown cell(s) around ({centre[0]:.2f}, {centre[1]:.2f}) m")
            if _blocked_by_new(tracker.path, tracker.progress_s, old_field, field_, bar, new_cells):
                replan("sensed obstacle blocks the path", est)
        # 2. decide
        visible = ws.visible_movers(state.xy)
        if dist_state is not None:
            visible = dist_state.observe_movers(visible, state, est)
        t0 = time.perf_counter()
        out = tracker.step(t, est, visible, field_)
        if out.dwa is not None:
            dwa_ms.append((time.perf_counter() - t0) * 1e3)
        for kind, detail in out.events:
            if kind == "give_up":
                ev("stuck", f"giving up: {detail}")
            else:
                ev(kind, detail)
        if out.replan:
            replan("stuck recovery", est)
        modes.append(out.mode)
        if out.dwa is not None:
            d = out.dwa
            targets.append(d.target_m)
            chosen.append(d.trajectory[:, :2].astype(np.float32))
            f = np.full((fan_k, n_pts, 2), np.nan, np.float32)
            if fan_k:
                f[: len(d.fan)] = d.fan[:fan_k]
            fans.append(f)
        else:
            targets.append(np.full(2, np.nan))
            chosen.append(np.full((n_pts, 2), np.nan, np.float32))
            fans.append(np.full((fan_k, n_pts, 2), np.nan, np.float32))
        if tracker.gave_up and state.v_mps <= 1e-9:
            reason = "stuck"
            break
        # 3. move robot and movers together, checking the true world
        v, w = out.v_mps, out.omega_radps
        if dist_state is not None:
            v, w = dist_state.actuate(v, w, robot)  # late and slipping
        h = dt / sim.substeps
        sub_t = np.arange(1, sim.substeps + 1) * h
        poses = arc_rollout(state.x_m, state.y_m, state.yaw_rad, np.array([v]), np.array([w]), sub_t)[0]
        hit = ""
        cs_all = true_grid.clearance_at(poses[:, :2])
        prev_cs = float(true_grid.clearance_at(state.xy)) if sim.exact_collisions else 0.0
        for j in range(sim.substeps):
            p = poses[j, :2]
            prev_movers = ws.positions.copy() if sim.exact_collisions else None
            ws.step(h, p, robot.radius_m, robot_yaw_rad=float(poses[j, 2]), robot_stop_m=robot.braking_distance_m(v))
            cs = float(cs_all[j])
            cm = _moving_clearance(p, ws.positions, radii)
            if sim.exact_collisions:
                a_pose = poses[j - 1] if j else np.array([state.x_m, state.y_m, state.yaw_rad])
                assert prev_movers is not None  # copied above when exact_collisions
                u_hit, c_lo_s, c_lo_m = _between(true_grid, a_pose, v, w, h, prev_cs, cs, prev_movers, ws.positions,
                                                 radii, robot.radius_m, b_xy=p)
                prev_cs = cs
                if u_hit is not None:
                    min_static, min_moving = min(min_static, c_lo_s), min(min_moving, c_lo_m)
                    q = arc_rollout(a_pose[0], a_pose[1], a_pose[2], np.array([v]), np.array([w]),
                                    np.array([u_hit * h]))[0, 0]
                    poses = np.vstack([poses[:j], q[None, :]])
                    hit = (f"static obstacle (clearance {c_lo_s:.3f} m < radius {robot.radius_m} m)"
                           if c_lo_s < robot.radius_m - 1e-9 else
                           f"moving obstacle (clearance {c_lo_m:.3f} m < radius {robot.radius_m} m)")
                    break
            min_static, min_moving = min(min_static, cs), min(min_moving, cm)
            if not _on_map(true_grid, p):
                hit = "the robot left the map"
            elif cs < robot.radius_m - 1e-9:
                hit = f"static obstacle (clearance {cs:.3f} m < radius {robot.radius_m} m)"
            elif cm < robot.radius_m - 1e-9:
                hit = f"moving obstacle (clearance {cm:.3f} m < radius {robot.radius_m} m)"
            if hit:
                poses = poses[: j + 1]
                break
        end = poses[-1]
        distance += float(np.hypot(*np.diff(np.vstack([state.xy, poses[:, :2]]), axis=0).T).sum())
        t = round(t + (len(poses) * h), 9)
        state = RobotState(float(end[0]), float(end[1]), float((end[2] + math.pi) % (2 * math.pi) - math.pi), v, w)
        rows.append(state_row(t, state))
        movers_hist.append(ws.positions.copy())
        if hit:
            ev("collision", hit)
            reason = "collision"
            break
        if np.hypot(*(state.xy - goal)) <= sim.goal_tolerance_m:
            ev("goal", f"reached in {t:.1f} s")
            reason, t_goal = "goal", t
            break
        if until_m is not None and path.project(state.xy)[0] >= until_m:
            ev("passed", f"{until_m:.2f} m along the path")
            reason = "passed"
            break
    else:
        if n_max > 0:
            ev("timeout", f"no goal after {timeout:.1f} s")

    n = len(rows)
    k = len(radii)
    # pad the per-step decision arrays for the final row
    while len(fans) < n:
        fans.append(np.full((fan_k, n_pts, 2), np.nan, np.float32))
        chosen.append(np.full((n_pts, 2), np.nan, np.float32))
        targets.append(np.full(2, np.nan))
        modes.append("")
    while len(estimates) < n:
        estimates.append((math.nan, math.nan, math.nan))
    metrics = TrackMetrics(
        success=reason == "goal",
        reason=reason,
        time_to_goal_s=t_goal,
        duration_s=t,
        distance_m=distance,
        min_clearance_static_m=min_static,
        min_clearance_moving_m=min_moving,
        collisions=int(reason == "collision"),
        replans=replans,
        stuck_events=sum(e.kind == "stuck" for e in events),
        recovered_events=sum(e.kind == "recovered" for e in events),
        sensed_cells=int(sum(len(c) for c in sensed_c)),
        steps=n - 1,
        dwa_step_ms_median=float(np.median(dwa_ms)) if dwa_ms else math.nan,
    )
    return TrackResult(
        trajectory=readonly(np.array(rows)),
        mover_positions=readonly(np.array(movers_hist).reshape(n, k, 2)),
        mover_radii=readonly(radii),
        fan=readonly(np.array(fans, dtype=np.float32).reshape(n, fan_k, n_pts, 2)),
        chosen=readonly(np.array(chosen, dtype=np.float32)),
        targets=readonly(np.array(targets)),
        modes=np.array(modes, dtype=str),
        events=tuple(events),
        sensed_cells=readonly(np.concatenate(sensed_c) if sensed_c else np.zeros((0, 2), np.int64)),
        sensed_times_s=readonly(np.concatenate(sensed_t) if sensed_t else np.zeros(0)),
        plans=tuple(plans),
        known_grid=known,
        goal_m=readonly(goal),
        metrics=metrics,
        estimates=readonly(np.array(estimates, dtype=np.float64).reshape(n, 3)) if dist_state is not None else None,
        misplaced_cells=0 if dist_state is None else dist_state.misplaced_cells,
    )


def state_row(t: float, s: RobotState) -> list[float]:
    """``[t, x, y, yaw, v, omega]``."""
    return [t, s.x_m, s.y_m, s.yaw_rad, s.v_mps, s.omega_radps]


def _arc_point(x: float, y: float, th: float, v: float, w: float, t: float) -> tuple[float, float]:
    """Position after ``t`` seconds of constant ``(v, w)`` from ``(x, y, th)`` (the closed-form arc)."""
    phi = w * t
    s = v * t
    if abs(phi) < 1e-6:
        f, g = 1.0 - phi * phi / 6.0, phi / 2.0 - phi ** 3 / 24.0
    else:
        f, g = math.sin(phi) / phi, (1.0 - math.cos(phi)) / phi
    c0, s0 = math.cos(th), math.sin(th)
    return x + s * (c0 * f - s0 * g), y + s * (s0 * f + c0 * g)


def _between(true_grid: GridMap, a_pose: np.ndarray, v: float, w: float, h: float, c_a: float, c_b: float,
             movers_a: np.ndarray, movers_b: np.ndarray, radii: np.ndarray, radius: float,
             tol_m: float = 1e-3, b_xy: np.ndarray | None = None) -> tuple[float | None, float, float]:
    """Cover the stretch between two collision checks: the robot on its arc from ``a_pose`` for
    ``h`` seconds (to ``b_xy``), the movers linearly from ``movers_a`` to ``movers_b``.

    Static clearance is 1-Lipschitz in position and the robot moves ``|v| dt`` metres in ``dt``, so
    over a piece of arc length ``L`` with end clearances ``c0, c1`` it stays above
    ``(c0 + c1 - L) / 2``; the distance to a mover is Lipschitz with the relative speed. A piece
    whose bound is below ``radius`` is halved and its midpoint sampled, until the bound clears it
    or the piece is shorter than ``tol_m`` of motion (its samples decide). Returns ``(u, cs, cm)``:
    ``u`` in (0, 1) the fraction of the stretch at the first colliding sample and the static and
    moving clearances there, or ``(None, inf, inf)`` when the stretch is free.
    """
    speed = abs(v)
    k = len(radii)
    x0, y0, th0 = float(a_pose[0]), float(a_pose[1]), float(a_pose[2])
    r = radius - 1e-9
    if not k and 0.5 * (c_a + c_b - speed * h) >= r:
        return None, math.inf, math.inf  # the usual case: nothing near

    def robot_at(u: float) -> np.ndarray:
        return np.array(_arc_point(x0, y0, th0, v, w, u * h))

    def mover_dist(u: float, p: np.ndarray) -> np.ndarray:
        m = movers_a + u * (movers_b - movers_a)
        return np.hypot(m[:, 0] - p[0], m[:, 1] - p[1]) - radii

    pb = robot_at(1.0) if b_xy is None else np.asarray(b_xy, dtype=np.float64)
    none = np.zeros(0)  # no movers: never read (every use below is behind ``k``)
    m0 = mover_dist(0.0, np.array([x0, y0])) if k else none
    m1 = mover_dist(1.0, pb) if k else none
    mv = np.hypot(*(movers_b - movers_a).T) / h if k else none
    stack = [(0.0, 1.0, c_a, c_b, m0, m1)]  # earliest piece on top
    while stack:
        u0, u1, s0, s1, ma, mb = stack.pop()
        dur = (u1 - u0) * h
        ok_s = 0.5 * (s0 + s1 - speed * dur) >= r
        ok_m = (not k) or bool((0.5 * (ma + mb - (speed + mv) * dur) >= r).all())
        if ok_s and ok_m:
            continue
        reach = (speed + (float(mv.max()) if k else 0.0)) * dur
        if reach <= tol_m:
            continue  # both ends are free samples and nothing moves more than tol_m in between
        um = 0.5 * (u0 + u1)
        pm = robot_at(um)
        sm = float(true_grid.clearance_at(pm))
        mm = mover_dist(um, pm) if k else none
        if sm < r or (k and float(mm.min()) < r):
            return um, sm, (float(mm.min()) if k else math.inf)
        stack.append((um, u1, sm, s1, mm, mb))
        stack.append((u0, um, s0, sm, ma, mm))
    return None, math.inf, math.inf


def _moving_clearance(p: np.ndarray, positions: np.ndarray, radii: np.ndarray) -> float:
    if not len(radii):
        return math.inf
    return float((np.hypot(*(positions - p).T) - radii).min())


def _on_map(g: GridMap, p: np.ndarray) -> bool:
    lo = np.asarray(g.origin)
    hi = lo + np.asarray(g.size_m)
    return bool((p >= lo).all() and (p <= hi).all())

