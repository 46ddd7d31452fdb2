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
   the exact ``GridMap.clearance_at`` of the true map (and the small obstacles' discs), movers disc
   to disc. Each contact is classified at its first instant (:data:`CONTACT_CLASSES`): the robot
   drove into a static obstacle or a mover (at fault: it ends the run), or a mover struck it while
   it stood or braked at its limit (recorded; the run goes on). Reaching the goal (within
   ``goal_tolerance_m``), giving up after repeated stuck recoveries and the timeout end it too.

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

import dataclasses
import math
import time
from collections import deque
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from ..clearance.field import EXACT_M, ClearanceField, clearance_field
from ..grid import GridMap
from ..results import readonly
from ..params import check_number, param, validate_params
from .dwa import DwaParams, RecoveryParams, exact_clearance_needed_m, rollout_points
from .exact_cover import _between
from .path import TrackPath
from .robot import RobotParams, RobotState, arc_rollout
from .tracker import DwaTracker
from .world import World

__all__ = ["SimParams", "Event", "Contact", "TrackMetrics", "TrackResult", "simulate", "EVENT_KINDS", "Planner",
           "CONTACT_CLASSES", "classify_contact"]

EVENT_KINDS = ("sensed", "replan", "stuck", "recovered", "collision", "struck", "goal", "timeout", "passed")
"""Kinds of :class:`Event` (a run that gives up after repeated stuck recoveries ends with a
"stuck" event whose detail says so; "struck" is a mover walking into the robot while it stood or
braked at its limit, which does not end the run)."""

CONTACT_CLASSES = ("static", "mover", "struck")
"""Who caused a contact (:func:`classify_contact`):

* ``"static"``: the robot drove into a static obstacle (a wall, an unknown cell, a small obstacle,
  or off its map). At fault; ends the run.
* ``"mover"``: the robot drove into a moving obstacle: it was moving toward the mover's centre and
  not braking at its limit, or the mover was not closing in. At fault; ends the run.
* ``"struck"``: a mover struck the robot while the robot stood still (its disc not translating),
  braked at its limit (the command at the wheels was the lowest speed its dynamic window allowed)
  and the mover was closing in, or moved with no velocity component toward the mover's centre
  (away from it or square to it: the safety filter's evasive commands) and the mover was closing in. Not the robot's fault; recorded, and the run goes on (the mover
  walks through, as a blind pedestrian would).

"At-fault collisions" are ``static`` + ``mover``."""


def classify_contact(*, static: bool, robot_v_mps: float, at_brake_limit: bool, mover_closing_mps: float = 0.0,
                     stopped_tol_mps: float = 1e-6, robot_toward_mps: float | None = None) -> str:
    """The class (:data:`CONTACT_CLASSES`) of a contact at its first instant.

    ``static``: the obstacle is static. ``robot_v_mps``: the robot's executed linear speed [m/s];
    ``at_brake_limit``: the command at the wheels was its dynamic window's lowest speed;
    ``mover_closing_mps``: the mover's own velocity component [m/s] toward the robot's centre;
    ``robot_toward_mps``: the robot's velocity component [m/s] toward the mover's centre (None: not
    known). A robot whose velocity has no component toward the mover (it moves away or square to
    it) does not drive into it: a mover closing in on it struck it.
    """
    if static:
        return "static"
    if abs(robot_v_mps) <= stopped_tol_mps:
        return "struck"  # a disc that does not translate cannot run into anything
    if at_brake_limit and mover_closing_mps > 1e-9:
        return "struck"
    if robot_toward_mps is not None and robot_toward_mps <= 0.0 and mover_closing_mps > 1e-9:
        return "struck"  # moving away from the mover or square to it: the mover ran into the robot
    return "mover"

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
class Contact:
    """One contact between the robot's disc and an obstacle, at its first instant (exact geometry:
    disc to obstacle squares or to small-obstacle discs, disc to mover disc)."""

    t_s: float
    """Simulated time [s]."""
    kind: str
    """One of :data:`CONTACT_CLASSES`."""
    xy_m: tuple[float, float]
    """Robot centre [m]."""
    clearance_m: float
    """Robot centre to the obstacle's surface [m] (below the robot's radius)."""
    mover: int
    """Index of the mover in the world (-1 for a static obstacle)."""
    robot_v_mps: float
    """Executed linear speed [m/s]."""
    command_v_mps: float
    """Linear speed [m/s] the wheels were commanded (after any actuation delay, before slip)."""
    at_brake_limit: bool
    """The command at the wheels was the dynamic window's lowest speed."""
    mover_speed_mps: float = 0.0
    """The mover's speed [m/s]."""
    mover_closing_mps: float = 0.0
    """The mover's velocity component [m/s] toward the robot's centre (> 0: closing in)."""
    detail: str = ""

    def to_dict(self) -> dict[str, Any]:
        return {"t_s": round(self.t_s, 6), "kind": self.kind, "xy_m": [round(v, 6) for v in self.xy_m],
                "clearance_m": round(self.clearance_m, 6), "mover": self.mover,
                "robot_v_mps": round(self.robot_v_mps, 6), "command_v_mps": round(self.command_v_mps, 6),
                "at_brake_limit": self.at_brake_limit, "mover_speed_mps": round(self.mover_speed_mps, 6),
                "mover_closing_mps": round(self.mover_closing_mps, 6), "detail": self.detail}


@dataclass(frozen=True)
class TrackMetrics:
    """How the run went."""

    success: bool
    """Goal reached without an at-fault collision (a mover striking the robot while it stood or
    braked at its limit does not end the run; :attr:`struck` counts those)."""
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
    """At-fault collisions (0 or 1: one ends the run): ``contacts_static + contacts_mover``."""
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
    contacts_static: int = 0
    """Contacts of class "static" (:data:`CONTACT_CLASSES`): the robot drove into a static obstacle."""
    contacts_mover: int = 0
    """Contacts of class "mover": the robot drove into a moving obstacle."""
    struck: int = 0
    """Contacts of class "struck": a mover struck the robot while it stood or braked at its limit."""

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
    contacts: tuple[Contact, ...] = ()
    """Every contact, classified (:data:`CONTACT_CLASSES`), in order."""
    filter_stops: int = 0
    """Control steps at which the safety filter admitted no command and the robot braked at its
    limit (0 with the filter off)."""
    beta: float = 1.0
    """The dynamic error coefficient the last re-plan used (with ``ReplanAdvice.beta``; else the
    value the history gave at the end, or 1)."""
    turn_deviation_m: float = 0.0
    """Mean deviation [m] of the estimated pose from the tracked path while turning (with
    ``ReplanAdvice.beta``; 0 otherwise)."""
    estimate_error_mean_m: float = math.nan
    """With an estimator: mean distance [m] between the estimated and the true position."""
    estimate_error_max_m: float = math.nan
    """With an estimator: the largest such distance [m]."""
    bound_exceeded_steps: int = 0
    """With an estimator: control steps at which that distance exceeded the estimator's bound."""
    estimate_log: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 3)))
    """With an estimator: ``(steps, 3)`` position error [m], bound [m] and position NEES per step."""
    low_confidence: bool = False
    """A re-plan used the lowered heuristic weight (``ReplanAdvice.low_confidence`` and a pose +
    range error bound at or above its threshold then)."""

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
            "contacts": [c.to_dict() for c in self.contacts],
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
    c = g.cell_to_grid_m(np.asarray(cells, dtype=np.int64).reshape(-1, 2))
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
    advice=None,
    estimator=None,
) -> TrackResult:
    """Track ``path_m`` from ``start_state`` in ``world`` until goal, collision, stuck or timeout.

    ``grid_known`` is what the robot knows at the start (normally ``world.known``). ``goal_m``
    defaults to the path's end. ``planner`` re-plans the global path when a sensed obstacle blocks
    it or a stuck recovery asks for it (no re-planning when None). ``disturbances`` (a
    :class:`~core.control.disturbances.Disturbances`) adds pose noise, actuation delay and slip,
    sensing noise and dropouts; its pedestrians must already be in ``world``
    (:meth:`~core.control.disturbances.Disturbances.with_pedestrians`). ``until_m`` [m] ends the
    run (``reason`` "passed") once the robot's projection onto ``path_m`` is that far along it, for
    a run that only needs the first part of the drive (the scenario's dry run). ``advice`` (a
    :class:`~core.control.strategies.ReplanAdvice`) makes the re-plans use the Sec 4.6.1
    strategies (the measured beta on the heading cost, a lower heuristic weight at low confidence).
    ``estimator`` (a :class:`~core.control.estimation.EkfParams`) replaces a noisy localiser's pose
    (``disturbances.pose`` active; an exact one is kept) by an EKF's (wheel odometry, LiDAR scans
    against the known map, the localiser as a second sensor) and hands its covariance bound to the
    safety filter (Sec 4.6.1, strategy (a)).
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
        if dist_state is not None:
            dist_state.last_applied = (start_state.v_mps, start_state.omega_radps)
    estimates: list[tuple[float, float, float]] = []
    ws = world.initial_state()
    known = grid_known
    field_ = clearance_field(known, exact_m=max(EXACT_M, exact_clearance_needed_m(params=dwa, robot=robot)))
    true_grid = world.true_grid
    tracker = DwaTracker(path, params=dwa, robot=robot, recovery=recovery)
    bar = robot.inscribed_radius_m + dwa.safety_margin_m
    # a rectangle: its polygon against the true world, exact (clearance of the body; contact below 0)
    poly = None
    if robot.footprint is not None:
        from .footprint_check import PolygonContacts

        poly = PolygonContacts(world, robot)
    rr = robot.radius_m if poly is None else 2e-9  # the polygon's clearance is 0 where it touches: contact below 1e-9 m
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
    static_at = world.true_static_clearance
    pose0 = np.array([state.x_m, state.y_m, state.yaw_rad])
    min_static = float(static_at(state.xy)) if poly is None else float(poly.static(pose0[None, :])[0])
    min_moving = (_moving_clearance(state.xy, ws.positions, radii) if poly is None else
                  float(poly.movers(pose0, ws.positions, radii).min()) if len(radii) else math.inf)
    distance = 0.0
    reason = "timeout"
    replans = 0
    t_goal = math.nan

    def ev(kind: str, detail: str = "") -> None:
        events.append(Event(t, kind, detail, (state.x_m, state.y_m)))

    contacts: list[Contact] = []
    in_contact: set[int] = set()  # movers touching the robot now (a contact is counted at its onset)
    brake_q: deque[bool] = deque([True] * (0 if dist_state is None else dist_state.d.actuation.delay_steps))
    filter_stops = 0

    def contact(kind: str, pose, clearance: float, mover: int, v_exec: float, v_applied: float, at_lim: bool,
                t_c: float, mover_speed: float = 0.0, closing: float = 0.0, detail: str = "") -> None:
        contacts.append(Contact(float(t_c), kind, (float(pose[0]), float(pose[1])), float(clearance), int(mover),
                                float(v_exec), float(v_applied), bool(at_lim), float(mover_speed), float(closing),
                                detail))

    def contact_mover(i_m: int, pose, clearance: float, v_exec: float, v_applied: float, at_lim: bool, t_c: float,
                      mover_vel: np.ndarray) -> str:
        """Classify and record the onset of a contact with mover ``i_m``; the class."""
        d = np.asarray(pose[:2], dtype=np.float64) - ws.positions[i_m]
        n = float(np.hypot(*d))
        closing = float(mover_vel @ d) / n if n > 1e-12 else float(np.hypot(*mover_vel))
        toward = None
        if len(pose) > 2 and n > 1e-12:  # the robot's velocity component toward the mover's centre
            toward = -v_exec * float(math.cos(pose[2]) * d[0] + math.sin(pose[2]) * d[1]) / n
        kind = classify_contact(static=False, robot_v_mps=v_exec, at_brake_limit=at_lim, mover_closing_mps=closing,
                                robot_toward_mps=toward)
        contact(kind, pose, clearance, i_m, v_exec, v_applied, at_lim, t_c, float(np.hypot(*mover_vel)), closing)
        in_contact.add(i_m)
        if kind == "struck":
            t_now = t_c
            events.append(Event(t_now, "struck", f"mover {i_m} struck the robot ({'standing' if abs(v_exec) <= 1e-6 else 'braking at its limit' if at_lim else 'moving away'}, "
                                                  f"mover closing at {closing:.2f} m/s)", (float(pose[0]), float(pose[1]))))
        return kind

    from .strategies import ReplanAdvice, TurnDeviation

    adv = advice if advice is not None else ReplanAdvice()
    turns = TurnDeviation()
    fb = dwa.filter
    low_used = [False]
    betas: list[float] = []

    def replan(why: str, belief: RobotState) -> None:
        nonlocal replans
        if planner is None:
            ev("replan", f"{why}; no planner, keeping the path")
            return
        kw = {}
        if adv.active and getattr(planner, "takes_advice", False):
            if adv.beta:
                kw["heading_beta"] = turns.beta(adv)
                betas.append(kw["heading_beta"])
            pose_b = ekf.pose_error_bound_m() if ekf is not None else fb.pose_error_m
            if adv.low_confidence and pose_b + fb.range_error_m >= adv.confidence_threshold_m:
                kw["stage_gain"] = adv.low_confidence_gain
                low_used[0] = True
        if getattr(planner, "takes_yaw", False):  # a heading-aware re-plan starts the way the body points
            kw["yaw_rad"] = belief.yaw_rad
        try:
            new_path = planner(known, belief.xy, goal, **kw)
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

    if min_static < rr or min_moving < rr:
        ev("collision", "the start pose already overlaps an obstacle")
        contact("static" if min_static < rr else "mover", state.xy, min(min_static, min_moving), -1,
                0.0, 0.0, True, 0.0, detail="the start pose already overlaps an obstacle")
        reason = "collision"
        n_max = 0
    elif np.hypot(*(state.xy - goal)) <= sim.goal_tolerance_m:
        ev("goal", "start is within the goal tolerance")
        reason, t_goal, n_max = "goal", 0.0, 0

    ekf = None
    ekf_stats = [0, 0, 0.0, 0.0]  # steps, steps whose error exceeded the bound, max error, sum of errors
    wheel = (start_state.v_mps, start_state.omega_radps)
    if estimator is not None:
        from .estimation import Ekf, EkfParams

        if not isinstance(estimator, EkfParams):
            raise ValueError(f"estimator must be an EkfParams, got {type(estimator).__name__}")
    if estimator is not None and disturbances is not None and disturbances.pose.active:
        # the EKF replaces a noisy localiser; a robot whose localiser is exact keeps it (no fusion
        # of odometry and scans can beat an exact pose, and in our runs it made the pose worse)
        ekf = Ekf(estimator, np.array([start_state.x_m, start_state.y_m, start_state.yaw_rad]),
                  seed=disturbances.seed if disturbances is not None else 0)
        if dist_state is None:
            est = start_state

    for _k in range(n_max):
        # what the robot believes: its pose (noisy localisation) and, through it, what it senses
        est = state if dist_state is None else dist_state.estimate(state)
        if ekf is not None:
            if _k:
                ekf.predict(wheel[0], wheel[1], dt)
            ekf.update_scan(np.array([state.x_m, state.y_m, state.yaw_rad]), true_grid, known)
            pn = disturbances.pose if disturbances is not None else None
            ekf.update_pose(np.array([est.x_m, est.y_m, est.yaw_rad]), pn.sigma_xy_m if pn is not None else 0.0,
                            pn.sigma_yaw_rad if pn is not None else 0.0)
            est = RobotState(float(ekf.x[0]), float(ekf.x[1]), float((ekf.x[2] + math.pi) % (2 * math.pi) - math.pi),
                             state.v_mps, state.omega_radps)
            err, bound = ekf.check(state.xy)
            tracker.pose_error_m = bound
            tracker.yaw_error_rad = ekf.yaw_error_bound_rad()
            ekf_stats[0] += 1
            ekf_stats[1] += err > bound
            ekf_stats[2] = max(ekf_stats[2], err)
            ekf_stats[3] += err
        if dist_state is not None and dist_state.d.actuation.active:
            # the robot's velocity is what its wheel odometry says: the command at the wheels, not
            # the slipping ground speed (the dynamic window limits the wheels' command)
            est = RobotState(est.x_m, est.y_m, est.yaw_rad, *dist_state.last_applied)
        estimates.append((est.x_m, est.y_m, est.yaw_rad))
        # 1. sense unknown static cells
        new_cells = ws.sense(state.xy) if dist_state is None else dist_state.sense(ws, state, est, known)
        small = ws.small_in_range(state.xy)
        if len(small):
            sc_cells = _small_cells(known, world.small_obstacles[small], state, est, dist_state)
            new_cells = np.unique(np.vstack([np.asarray(new_cells, np.int64).reshape(-1, 2), sc_cells]), axis=0)
            if len(new_cells):
                new_cells = new_cells[~known.occupancy[new_cells[:, 1], new_cells[:, 0]]]
        if len(new_cells):
            old_field = field_
            field_ = field_.with_obstacles(new_cells)
            known = field_.grid
            sensed_c.append(new_cells)
            sensed_t.append(np.full(len(new_cells), t))
            centre = known.cell_to_grid_m(new_cells).mean(axis=0)
            ev("sensed", f"{len(new_cells)} unknown cell(s) around ({centre[0]:.2f}, {centre[1]:.2f}) m")
            if robot.footprint is not None:  # the body along the path (exact), core.control.footprint_check
                from .footprint_check import blocked_by_new

                blocked = blocked_by_new(tracker.path, tracker.progress_s, old_field, field_, robot,
                                         dwa.safety_margin_m, new_cells)
            else:
                blocked = _blocked_by_new(tracker.path, tracker.progress_s, old_field, field_, bar, new_cells)
            if blocked:
                replan("sensed obstacle blocks the path", est)
        # 2. decide
        visible = ws.visible_movers(state.xy)
        if dist_state is not None:
            visible = dist_state.observe_movers(visible, state, est)
        t0 = time.perf_counter()
        out = tracker.step(t, est, visible, field_)
        if out.dwa is not None:
            dwa_ms.append((time.perf_counter() - t0) * 1e3)
            filter_stops += int(getattr(out.dwa, "filter_stop", False))
        for kind, detail in out.events:
            if kind == "give_up":
                ev("stuck", f"giving up: {detail}")
            else:
                ev(kind, detail)
        if out.replan:
            replan("stuck recovery", est)
        modes.append(out.mode)
        if adv.beta:
            turns.add(tracker.path.project(est.xy, s_from=tracker.progress_s - 1.0, s_to=tracker.progress_s + 1.0)[1],
                      out.omega_radps, adv)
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
        v_cmd, w_cmd = out.v_mps, out.omega_radps
        v, w = v_cmd, w_cmd
        brake_q.append(bool(out.at_brake_limit))
        at_limit = brake_q.popleft()  # the flag of the command that reaches the wheels now
        if dist_state is not None:
            v, w = dist_state.actuate(v_cmd, w_cmd, robot)  # late and slipping
            v_cmd = dist_state.last_applied[0]
            wheel = dist_state.last_applied
        else:
            wheel = (v, w)
        h = dt / sim.substeps
        sub_t = np.arange(1, sim.substeps + 1) * h
        poses = arc_rollout(state.x_m, state.y_m, state.yaw_rad, np.array([v]), np.array([w]), sub_t)[0]
        hit = ""
        if poly is None:
            cs_all = np.atleast_1d(np.asarray(static_at(poses[:, :2]), dtype=np.float64))
            prev_cs = float(static_at(state.xy)) if sim.exact_collisions else 0.0
        else:
            cs_all = poly.static(poses)
            prev_cs = float(poly.static(np.array([[state.x_m, state.y_m, state.yaw_rad]]))[0])
        n_kept = sim.substeps
        for j in range(sim.substeps):
            p = poses[j, :2]
            prev_movers = ws.positions.copy()
            ws.step(h, p, robot.circumscribed_radius_m, robot_yaw_rad=float(poses[j, 2]), robot_stop_m=robot.braking_distance_m(v))
            cs = float(cs_all[j])
            cm_vec = _mover_clearances(p, ws.positions, radii) if poly is None else poly.movers(poses[j], ws.positions, radii)
            a_pose = poses[j - 1] if j else np.array([state.x_m, state.y_m, state.yaw_rad])
            if sim.exact_collisions:
                # cover the stretch a_pose -> p; a mover that strikes the robot there is recorded
                # and left out of the rest of the cover (it is in contact), an at-fault hit ends it
                u0, c0 = 0.0, prev_cs
                while True:
                    act = np.array([i not in in_contact for i in range(len(radii))], dtype=bool)
                    q0 = _pose_after(a_pose, v, w, u0 * h)
                    m0 = prev_movers + u0 * (ws.positions - prev_movers)
                    if poly is None:
                        u_hit, c_lo_s, _c_lo_m = _between(static_at, q0, v, w, (1.0 - u0) * h, c0, cs, m0[act],
                                                          ws.positions[act], radii[act], robot.radius_m, b_xy=p)
                    else:
                        u_hit, c_lo_s, _c_lo_m = poly.between(q0, v, w, (1.0 - u0) * h, c0, cs, m0[act],
                                                              ws.positions[act], radii[act])
                    if u_hit is None:
                        break
                    u_abs = u0 + u_hit * (1.0 - u0)
                    q = _pose_after(a_pose, v, w, u_abs * h)
                    mq = prev_movers + u_abs * (ws.positions - prev_movers)
                    min_static = min(min_static, c_lo_s)
                    if c_lo_s < rr - 1e-9:
                        contact("static", q, c_lo_s, -1, v, v_cmd, at_limit, t + (j + u_abs) * h)
                        hit = f"static obstacle (clearance {c_lo_s:.3f} m < {_what(robot)})"
                    else:
                        dm = (np.hypot(mq[:, 0] - q[0], mq[:, 1] - q[1]) - radii if poly is None
                              else poly.movers(q, mq, radii))
                        dm[~act] = np.inf
                        i_m = int(np.argmin(dm))
                        min_moving = min(min_moving, float(dm[i_m]))
                        kind = contact_mover(i_m, q, float(dm[i_m]), v, v_cmd, at_limit, t + (j + u_abs) * h,
                                             (ws.positions[i_m] - prev_movers[i_m]) / h)
                        if kind != "struck":
                            hit = (f"moving obstacle {i_m} (clearance {dm[i_m]:.3f} m < {_what(robot)})")
                    if hit:
                        poses = np.vstack([poses[:j], q[None, :]])
                        n_kept = j + 1
                        break
                    u0, c0 = u_abs, float(static_at(q[:2]) if poly is None else poly.static(q[None, :])[0])
                if hit:
                    break
                prev_cs = cs
            min_static = min(min_static, cs)
            if len(radii):
                min_moving = min(min_moving, float(cm_vec.min()))
            if not _on_map(true_grid, p):
                hit = "the robot left the map"
                contact("static", poses[j], cs, -1, v, v_cmd, at_limit, t + (j + 1) * h)
            elif cs < rr - 1e-9:
                hit = f"static obstacle (clearance {cs:.3f} m < {_what(robot)})"
                contact("static", poses[j], cs, -1, v, v_cmd, at_limit, t + (j + 1) * h)
            else:
                for i_np in np.flatnonzero(cm_vec < rr - 1e-9):
                    i_m = int(i_np)
                    if i_m in in_contact:
                        continue
                    kind = contact_mover(i_m, poses[j], float(cm_vec[i_m]), v, v_cmd, at_limit, t + (j + 1) * h,
                                         (ws.positions[i_m] - prev_movers[i_m]) / h)
                    if kind != "struck":
                        hit = f"moving obstacle {i_m} (clearance {cm_vec[i_m]:.3f} m < {_what(robot)})"
                        break
            # a contact ends once the discs are apart again
            for i_m in [i for i in in_contact if cm_vec[i] >= rr - 1e-9]:
                in_contact.discard(i_m)
            if hit:
                poses = poses[: j + 1]
                n_kept = j + 1
                break
        del n_kept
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
        contacts_static=sum(c.kind == "static" for c in contacts),
        contacts_mover=sum(c.kind == "mover" for c in contacts),
        struck=sum(c.kind == "struck" for c in contacts),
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
        contacts=tuple(contacts),
        filter_stops=filter_stops,
        beta=(betas[-1] if betas else (turns.beta(adv) if adv.beta else 1.0)),
        estimate_error_mean_m=ekf_stats[3] / ekf_stats[0] if ekf_stats[0] else math.nan,
        estimate_error_max_m=ekf_stats[2] if ekf_stats[0] else math.nan,
        bound_exceeded_steps=int(ekf_stats[1]),
        estimate_log=np.array(ekf.history, dtype=np.float64).reshape(-1, 3) if ekf is not None else np.zeros((0, 3)),
        turn_deviation_m=turns.mean_m,
        low_confidence=bool(low_used[0]),
    )


def _what(robot: RobotParams) -> str:
    """What a contact's clearance is compared with, for its message."""
    if robot.footprint is None:
        return f"radius {robot.radius_m} m"
    return f"0 m: the {robot.describe_footprint()} touches it"


def state_row(t: float, s: RobotState) -> list[float]:
    """``[t, x, y, yaw, v, omega]``."""
    return [t, s.x_m, s.y_m, s.yaw_rad, s.v_mps, s.omega_radps]


def _pose_after(a_pose: np.ndarray, v: float, w: float, t: float) -> np.ndarray:
    """``[x, y, yaw]`` after ``t`` seconds of constant ``(v, w)`` from ``a_pose``."""
    if t <= 0.0:
        return np.asarray(a_pose, dtype=np.float64)[:3].copy()
    return arc_rollout(float(a_pose[0]), float(a_pose[1]), float(a_pose[2]), np.array([v]), np.array([w]),
                       np.array([t]))[0, 0]


def _mover_clearances(p: np.ndarray, positions: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """``(K,)`` centre distance from ``p`` to each mover less its radius [m]."""
    if not len(radii):
        return np.zeros(0)
    return np.hypot(positions[:, 0] - p[0], positions[:, 1] - p[1]) - radii


def _moving_clearance(p: np.ndarray, positions: np.ndarray, radii: np.ndarray) -> float:
    if not len(radii):
        return math.inf
    return float((np.hypot(*(positions - p).T) - radii).min())


def _small_cells(known: GridMap, discs: np.ndarray, true: RobotState, est: RobotState, dist_state) -> np.ndarray:
    """The ``(n, 2)`` known-map cells a detected small obstacle enters as: every cell its disc
    overlaps, the disc placed where the robot measures it (range noise and the pose estimate, as
    for unknown cells). A disc smaller than a cell becomes that whole cell (a grid cannot hold less)."""
    centres = np.asarray(discs[:, :2], dtype=np.float64)
    if dist_state is not None:
        centres = dist_state.measure_points(centres, true, est)
    out = []
    res = known.resolution
    for (x, y), r in zip(centres, discs[:, 2]):
        lo = known.world_to_cell(np.array([x - r, y - r]))
        hi = known.world_to_cell(np.array([x + r, y + r]))
        xs, ys = np.meshgrid(np.arange(lo[0], hi[0] + 1), np.arange(lo[1], hi[1] + 1))
        cells = np.stack([xs.ravel(), ys.ravel()], axis=1).astype(np.int64)
        on = (cells[:, 0] >= 0) & (cells[:, 0] < known.width) & (cells[:, 1] >= 0) & (cells[:, 1] < known.height)
        cells = cells[on]
        if not len(cells):
            continue
        c = known.cell_to_grid_m(cells)
        d = np.hypot(np.maximum(np.abs(c[:, 0] - x) - 0.5 * res, 0.0), np.maximum(np.abs(c[:, 1] - y) - 0.5 * res, 0.0))
        out.append(cells[d < r])
    return np.concatenate(out) if out else np.zeros((0, 2), np.int64)


def _on_map(g: GridMap, p: np.ndarray) -> bool:
    lo = np.asarray(g.origin)
    hi = lo + np.asarray(g.size_m)
    return bool((p >= lo).all() and (p <= hi).all())

