"""The front door: one problem, and :func:`plan`, :func:`track` and :func:`spray` on it.

Every consumer (the Python API, the CLI's ``plan``/``track``/``spray``, the studio's panels and
animations) builds a :class:`Problem` and calls these, so the robot, the safety profile and every
stage's parameters travel together, and the answer is the same from every entry point:

>>> import spraypath
>>> grid = spraypath.load_map("tunnel:7")
>>> report = spraypath.plan(grid)                # the map's own start and goal, the default robot
>>> report.footprint_clear, report.min_clearance_m > report.problem.robot.radius_m
(True, True)

**Safe for the robot by default.** A :class:`Problem` carries :class:`~core.robot.RobotParams`
(a 0.4 m disc with a 0.1 m margin) and the ``robot`` safety profile
(:class:`~core.safety.profile.SafetyParams`): planners search the robot's configuration space,
unsafe nodes are those closer than radius + margin [m], and the report measures the footprint
swept along the path exactly. The paper's grid-cell definitions (Sec 2.3.2, 3.2.1) apply only with
``safety=SafetyParams(profile="paper")``, as the Table 4/5 reproduction asks for.

**A rectangular robot.** A :class:`~core.robot.RobotParams` with ``length_m`` and ``width_m`` is an
oriented polygon: :func:`plan` then searches ``(x, y, heading)`` with the heading-aware lattice
(:mod:`core.planners.lattice`, whatever :attr:`Problem.planner` names; for ``"pipeline"`` the
lattice path takes adaptive A*'s place, the Q-learning repair re-plans its unsafe poses over (cell,
heading) states (:mod:`core.safety.qlearning_oriented`) and the B-spline curve is kept only where
the polygon along it checks out, as the report's :attr:`PlanReport.notes` say) and measures every
pose with the exact polygon clearance (:mod:`core.safety.oriented`).
:func:`track` drives it with the polygon: the DWA's rollouts, its safety filter and the simulator's
collisions check the oriented footprint (:mod:`core.control.footprint_check`).

**Planners.** ``planner="pipeline"`` runs all stages of Fig 1 (adaptive A*, Eq 3-7; unsafe
segments, Sec 2.3.2; Q-learning re-planning, Eq 11-15; cubic B-spline, Eq 8-10); any other name of
:func:`core.planners.planner_names` runs that one grid search in the problem's safety profile.
The reports hold the core's own result objects too (:attr:`PlanReport.search` with the A* trace
the studio animates, :attr:`PlanReport.pipeline`), so nothing is re-derived downstream.

Units: metres, grid frame (the map's lower-left corner, x along columns) in the arrays;
:meth:`PlanReport.to_dict` writes the map frame (the origin's yaw applied), as every export does.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Any, Callable, Sequence

import numpy as np

from .compat import PlanResultAliases
from .errors import NoPath
from .frames import MapFrame, MapPath, path_in_map_frame
from .grid import Cell, GridMap
from .results import PlanMetrics, PlanResult
from .robot import RobotParams
from .safety.pipeline import PipelineParams, PipelineResult, StageMetrics
from .safety.profile import SafetyModel, SafetyParams
from .safety.segments import UnsafeSegment
from .safety.stages import AStarFigures

if TYPE_CHECKING:
    from os import PathLike

    from .scan.pipeline import PreparedScan, ScanSpray
    from .scan.load import Scan
    from .scan.profile import DesignProfile
    from .scan.thickness import ThicknessParams
    from .spray.params import SprayParams

__all__ = ["Problem", "Path", "StageMetrics", "PlanReport", "TrackReport", "SprayReport", "ScanReport", "plan", "track",
           "spray", "spray_scan"]


@functools.cache
def _default(cls: type) -> Any:
    """One shared default instance of a frozen parameter class: a plan through the front door
    with the defaults does not build and validate the whole parameter tree again (10 validations,
    about 0.3 ms a call)."""
    return cls()


@dataclass(frozen=True, eq=False)
class Problem:
    """Everything a plan, a tracking run or a spray plan needs: the map, the endpoints, the robot,
    the safety profile and every stage's parameters. Immutable; derive variants with
    :meth:`with_`.

    ``start``/``goal`` None take the map's own (``grid.meta``), else two far-apart cells of the
    largest region the footprint fits (:func:`core.safety.profile.default_endpoints`)."""

    grid: GridMap
    start: Cell | None = None
    """Start cell ``(x, y)`` (column, row)."""
    goal: Cell | None = None
    """Goal cell ``(x, y)``."""
    planner: str = "adaptive"
    """A name of :func:`core.planners.planner_names`: ``"pipeline"`` or one grid planner."""
    robot: RobotParams = field(default_factory=lambda: _default(RobotParams))
    """The robot: footprint radius and margin [m], speed limits. It replaces ``params.robot``."""
    safety: SafetyParams = field(default_factory=lambda: _default(SafetyParams))
    """Safety profile (``robot``, the default, or ``paper``) and how unknown cells are read.
    It replaces ``params.safety``."""
    params: PipelineParams = field(default_factory=lambda: _default(PipelineParams))
    """Every planning stage's parameters (adaptive A*, traditional A*, Q-learning, B-spline, the
    pipeline's mode); the grid planners read ``params.adaptive`` (adaptive) or
    ``params.traditional`` (traditional, fixed*)."""

    def __post_init__(self) -> None:
        if not isinstance(self.grid, GridMap):
            raise TypeError(f"Problem.grid must be a GridMap, got {type(self.grid).__name__}")
        for name, cls in (("robot", RobotParams), ("safety", SafetyParams), ("params", PipelineParams)):
            if not isinstance(getattr(self, name), cls):
                raise TypeError(f"Problem.{name} must be a {cls.__name__}, got {type(getattr(self, name)).__name__}")
        from .planners import planner_names

        if self.planner not in planner_names():
            raise ValueError(f"unknown planner {self.planner!r}; choose one of {', '.join(planner_names())}")
        if self.start is None or self.goal is None:
            s, g = _default_endpoints(self.grid, self.robot, self.safety)
            object.__setattr__(self, "start", self.start if self.start is not None else s)
            object.__setattr__(self, "goal", self.goal if self.goal is not None else g)
        for name in ("start", "goal"):
            c = getattr(self, name)
            object.__setattr__(self, name, (int(c[0]), int(c[1])))

    @cached_property
    def stage_params(self) -> PipelineParams:
        """:attr:`params` with :attr:`robot` and :attr:`safety` in it (what the pipeline runs with)."""
        if self.params.robot == self.robot and self.params.safety == self.safety:
            return self.params
        return dataclasses.replace(self.params, robot=self.robot, safety=self.safety)

    @property
    def planner_params(self) -> Any:
        """The parameters of the single grid planner :attr:`planner` names."""
        return self.params.adaptive if self.planner == "adaptive" else self.params.traditional

    @classmethod
    def for_path(cls, grid: GridMap, path_m: np.ndarray, **fields: Any) -> Problem:
        """The problem a given path solves (its first and last points' cells as start and goal;
        ``path_m`` grid frame [m]): for spraying or tracking a path planned elsewhere."""
        p = np.asarray(path_m, dtype=np.float64).reshape(-1, 2)
        if len(p) == 0:
            raise ValueError("the path has no points")
        a, b = grid.world_to_cell(p[0]), grid.world_to_cell(p[-1])
        return cls(grid, (int(a[0]), int(a[1])), (int(b[0]), int(b[1])), **fields)

    def with_(self, **changes: Any) -> Problem:
        """A copy with ``changes`` (any field; endpoints kept unless given)."""
        return dataclasses.replace(self, **changes)


def _default_endpoints(grid: GridMap, robot: RobotParams, safety: SafetyParams) -> tuple[Cell, Cell]:
    meta_s, meta_g = grid.meta.get("start"), grid.meta.get("goal")
    if meta_s is not None and meta_g is not None:
        return (int(meta_s[0]), int(meta_s[1])), (int(meta_g[0]), int(meta_g[1]))
    if robot.footprint is not None:
        from .safety.oriented import footprint_endpoints

        return footprint_endpoints(grid, robot=robot, safety=safety)
    from .safety.profile import default_endpoints

    return default_endpoints(grid, robot=robot, safety=safety)


@dataclass(frozen=True, eq=False)
class Path:
    """A path on one map: its cells and their centres in metres, **grid frame**.

    :meth:`in_map_frame` (:func:`core.frames.path_in_map_frame`) is its serializer: the one place
    the map origin's yaw is applied, to positions and headings."""

    grid: GridMap = field(repr=False)
    cells: np.ndarray
    """``(N, 2)`` int64 cells ``(x, y)``."""
    points_m: np.ndarray
    """``(N, 2)`` cell centres [m], grid frame."""

    def __post_init__(self) -> None:
        c = np.ascontiguousarray(np.asarray(self.cells, np.int64).reshape(-1, 2))
        p = np.ascontiguousarray(np.asarray(self.points_m, np.float64).reshape(-1, 2))
        c.setflags(write=False)
        p.setflags(write=False)
        object.__setattr__(self, "cells", c)
        object.__setattr__(self, "points_m", p)

    def __len__(self) -> int:
        return len(self.cells)

    def points_map_m(self) -> np.ndarray:
        """``(N, 2)`` the centres [m] in the **map frame** (origin and yaw applied)."""
        return MapFrame.of(self.grid).points(self.points_m)

    def in_map_frame(self, *, yaw_rad: np.ndarray | None = None) -> MapPath:
        """The path as every exporter writes it: centres and headings in the **map frame**;
        ``yaw_rad`` grid-frame headings (default the direction of travel)."""
        return path_in_map_frame(self.grid, self.points_m, yaw_rad=yaw_rad)


@dataclass(frozen=True, eq=False)
class PlanReport(PlanResultAliases):
    """What :func:`plan` gives: the path, how safe it is in metres, and the core's own results.

    The path to follow is :attr:`curve_m` when the B-spline ran, else :attr:`path`'s centres
    (:attr:`followed_m`)."""

    problem: Problem
    success: bool
    reason: str
    """Why there is no path ("" on success)."""
    path: Path
    """The final cell path: the Q-learning-repaired one for the pipeline, else the search's."""
    curve_m: np.ndarray | None
    """``(M, 2)`` the smoothed curve [m], grid frame; None without the B-spline stage."""
    metrics: PlanMetrics
    """Metrics of :attr:`path` on the real map (``time_s``: the whole plan)."""
    min_clearance_m: float
    """Exact smallest distance [m] from the cell path's centres to an obstacle square."""
    smoothed_min_clearance_m: float | None
    """Exact clearance [m] of the smoothed curve's chords; None without a curve."""
    footprint_clear: bool
    """The robot's disc swept along :attr:`followed_m` touches no obstacle square."""
    stages: tuple[StageMetrics, ...]
    """Per stage, in order (one ``astar`` stage for a single planner): the time, the cell path's
    metrics and the stage's typed figures (:mod:`core.safety.stages`)."""
    search: PlanResult
    """The A* search's own result, with the trace the studio animates."""
    model: SafetyModel = field(repr=False)
    """What every figure here was measured with (the profile's thresholds, the real map)."""
    unsafe_cells: np.ndarray = field(repr=False)
    """``(K, 2)`` the unsafe nodes of the search's path, by the profile's rule."""
    unsafe_segments: tuple[UnsafeSegment, ...] = ()
    """The unsafe segments (Sec 2.3.2) of the search's path: what Q-learning re-plans."""
    pipeline: PipelineResult | None = None
    """The pipeline's own result (segments, repairs, B-spline) when :attr:`Problem.planner` is it."""
    oriented: Any = None
    """For a rectangular footprint: the :class:`core.safety.oriented.OrientedPlan` (the lattice's
    poses, the polygon's clearance at each); None for the disc."""
    notes: tuple[str, ...] = ()
    """What the plan wants its reader to know (e.g. which stages a rectangular footprint skipped)."""

    @property
    def planner(self) -> str:
        return self.problem.planner

    @property
    def poses_m(self) -> np.ndarray:
        """``(M, 3)`` ``[x_m, y_m, yaw_rad]`` along :attr:`followed_m`, grid frame: the lattice's
        poses for a rectangular footprint (the robot's own heading, in-place turns included), else
        the followed path's points with the heading of the segment leaving each."""
        if self.oriented is not None:
            return np.asarray(self.oriented.poses_m, np.float64).reshape(-1, 3)
        from .headings import path_yaws_rad

        p = np.asarray(self.followed_m, np.float64).reshape(-1, 2) if self.success else np.zeros((0, 2))
        return np.concatenate([p, path_yaws_rad(p)[:, None]], axis=1) if len(p) else np.zeros((0, 3))

    def poses_map_m(self) -> np.ndarray:
        """:attr:`poses_m` in the **map frame** (positions and headings turned by the origin's yaw)."""
        return MapFrame.of(self.problem.grid).poses(self.poses_m)

    @property
    def followed_m(self) -> np.ndarray:
        """``(M, 2)`` [m], grid frame: the curve the robot follows (smoothed, else the cell path)."""
        c = self.curve_m
        return c if c is not None and len(c) >= 2 else self.path.points_m

    def to_dict(self) -> dict[str, Any]:
        """The JSON ``spraypath plan --out`` writes (metres in the map frame; keys in the README),
        built on demand by the core's own serializers, with ``poses_m`` (``[x, y, yaw]`` per pose
        of the followed path, map frame) and ``notes``."""
        if self.oriented is not None:
            d = _oriented_dict(self)
        elif self.pipeline is not None:
            d = self.pipeline.to_dict()
        else:
            from .safety.pipeline import planner_result_dict

            pb = self.problem
            d = planner_result_dict(pb.grid, self.search, safety=pb.safety, robot=pb.robot)
        d["poses_m"] = self.poses_map_m().tolist()
        d["notes"] = list(self.notes)
        return d


def plan(problem: Problem | GridMap, start: Cell | None = None, goal: Cell | None = None, *,
         planner: str | None = None, robot: RobotParams | None = None, safety: SafetyParams | None = None,
         params: PipelineParams | None = None,
         progress: Callable[[float, str], None] | None = None) -> PlanReport:
    """Plan ``problem`` (or a :class:`Problem` built from a grid and the keywords): the one entry
    point every consumer calls. Robot-safe by default (see the module doc).

    Raises :class:`~core.errors.FootprintBlocked` / :class:`~core.errors.PlanningError` (both
    ValueError) for a start or goal the robot cannot stand on; a search that finds no path is a
    report with ``success`` False and its ``reason``. ``progress(fraction, stage)`` is called as
    each pipeline stage starts (it may raise to abandon the run).
    """
    pb = _problem(problem, start, goal, planner=planner, robot=robot, safety=safety, params=params)
    from .planners import planner_entry

    if pb.robot.footprint is not None:
        return _footprint_report(pb)
    if planner_entry(pb.planner).is_pipeline:
        return _pipeline_report(pb, progress)
    return _single_report(pb)


def _problem(problem: Problem | GridMap, start: Cell | None, goal: Cell | None, **kw: Any) -> Problem:
    given = {k: v for k, v in kw.items() if v is not None}
    if isinstance(problem, Problem):
        if start is not None:
            given["start"] = start
        if goal is not None:
            given["goal"] = goal
        return problem.with_(**given) if given else problem
    return Problem(problem, start, goal, **given)


def _single_report(pb: Problem) -> PlanReport:
    from .safety.pipeline import footprint_check
    from .safety.profile import plan_with_profile, safety_model

    res = plan_with_profile(pb.grid, pb.start, pb.goal, planner=pb.planner, params=pb.planner_params,
                            safety=pb.safety, robot=pb.robot)
    model = safety_model(pb.grid, safety=pb.safety, robot=pb.robot)
    clear = footprint_check(model, res.path_m)[1] if res.success else False
    cells, segments = _unsafe(model, res.path_cells)
    return PlanReport(model=model, unsafe_cells=cells, unsafe_segments=segments,
        problem=pb, success=bool(res.success), reason=str(res.reason),
        path=Path(pb.grid, res.path_cells, res.path_m), curve_m=None, metrics=res.metrics,
        min_clearance_m=float(res.metrics.min_clearance_m) if res.success else math.inf,
        smoothed_min_clearance_m=None, footprint_clear=bool(clear),
        stages=(StageMetrics("astar", float(res.metrics.time_s), res.metrics,
                             AStarFigures(planner=pb.planner, search_time_s=float(res.metrics.time_s))),),
        search=res)


def _pipeline_report(pb: Problem, progress: Callable[[float, str], None] | None = None) -> PlanReport:
    from .safety.pipeline import run_pipeline

    from .safety.profile import safety_model

    stages = pb.stage_params
    pr = run_pipeline(pb.grid, pb.start, pb.goal, params=stages, progress=progress)
    model = safety_model(pb.grid, safety=pb.safety, robot=pb.robot,
                         segment_threshold_cells=stages.segment_threshold_cells)
    a_cells = np.asarray(pr.plan.path_cells, np.int64).reshape(-1, 2)
    curve = None if pr.smooth is None else np.asarray(pr.smooth.points_m, np.float64).reshape(-1, 2)
    sm = pr.safety.get("smoothed_min_clearance_m")
    return PlanReport(
        model=model, unsafe_cells=a_cells[model.unsafe_mask(a_cells)] if len(a_cells) else a_cells,
        unsafe_segments=tuple(pr.segments),
        problem=pb, success=bool(pr.success), reason=str(pr.reason),
        path=Path(pb.grid, pr.final_path_cells, pr.final_path_m), curve_m=curve, metrics=pr.metrics,
        min_clearance_m=float(pr.metrics.min_clearance_m) if pr.success else math.inf,
        smoothed_min_clearance_m=None if sm is None else float(sm),
        footprint_clear=bool(pr.safety.get("footprint_clear", False)) if pr.success else False,
        stages=tuple(pr.stages),
        search=pr.plan, pipeline=pr)


def _footprint_report(pb: Problem) -> PlanReport:
    """A rectangular footprint: the heading-aware lattice, measured with the exact polygon clearance;
    the pipeline smooths it when the polygon along the curve checks out (:mod:`core.safety.oriented`)."""
    import time

    from .planners import planner_entry
    from .safety.oriented import PIPELINE_NOTE, plan_oriented
    from .safety.pipeline import parse_mode

    from .safety.stages import QLearningFigures

    t0 = time.perf_counter()
    pipe = planner_entry(pb.planner).is_pipeline
    _, do_repair, do_smooth = parse_mode(pb.params.mode)
    smooth = pb.params.bspline if pipe and do_smooth else None
    repair = pb.params.qlearning if pipe and do_repair else None
    op = plan_oriented(pb.grid, pb.start, pb.goal, robot=pb.robot, safety=pb.safety, params=pb.params.lattice,
                       notes=(PIPELINE_NOTE,) if pipe else (), smooth=smooth, repair=repair)
    res = op.result
    metrics = dataclasses.replace(res.metrics, time_s=time.perf_counter() - t0)
    cells = np.asarray(op.lattice.cells, np.int64).reshape(-1, 2)
    lu = np.asarray(op.lattice_unsafe, bool)
    unsafe_cells = np.unique(cells[lu], axis=0) if op.success and lu.any() else np.zeros((0, 2), np.int64)
    stages = [StageMetrics("lattice", float(op.lattice.time_s), res.metrics)]
    if op.repair is not None:
        rp = op.repair
        left = rp.segments_after
        stages.append(StageMetrics("qlearning", float(rp.time_s), res.metrics, QLearningFigures(
            n_segments=len(rp.segments), n_accepted=rp.n_accepted, loops_removed=rp.loops_removed, rounds=rp.rounds,
            segments_after=len(left), segment_unsafe_nodes_after=int(sum(sg.n_unsafe for sg in left)))))
    curve = None
    if op.smooth is not None:
        curve = np.asarray(op.smooth.points_m, np.float64).reshape(-1, 2)
        stages.append(StageMetrics("bspline", float(op.smooth_time_s), res.metrics))
    return PlanReport(model=op.model, unsafe_cells=unsafe_cells, unsafe_segments=(), problem=pb,
                      success=bool(op.success), reason=str(res.reason),
                      path=Path(pb.grid, res.path_cells, res.path_m), curve_m=curve, metrics=metrics,
                      min_clearance_m=float(op.path_min_clearance_m),
                      smoothed_min_clearance_m=None if curve is None else float(op.min_clearance_m),
                      footprint_clear=bool(op.footprint_clear), stages=tuple(stages), search=res,
                      oriented=op, notes=tuple(op.notes))


def _oriented_dict(report: PlanReport) -> dict[str, Any]:
    """The ``plan --out`` document of a rectangular footprint's plan: the keys of a disc plan's
    (``robot`` with the footprint), plus ``lattice`` (its figures)."""
    from .safety.pipeline import _frame_dict

    pb, op = report.problem, report.oriented
    g = pb.grid
    rb = pb.robot
    fp = rb.footprint
    assert fp is not None
    fin = (lambda v: None if v is None or not math.isfinite(v) else float(v))  # noqa: E731
    lat = op.lattice
    return {
        "planner": "lattice",
        "requested_planner": pb.planner,
        "success": report.success,
        "reason": report.reason,
        "start": list(report.search.start),
        "goal": list(report.search.goal),
        "frame": _frame_dict(g),
        "safety": pb.safety.profile,
        "robot": {"radius_m": rb.radius_m, "margin_m": rb.margin_m, "length_m": rb.length_m, "width_m": rb.width_m,
                  "offset_m": rb.offset_m, "circumscribed_radius_m": rb.circumscribed_radius_m,
                  "inscribed_radius_m": rb.inscribed_radius_m},
        "cells": report.path.cells.tolist(),
        "points_m": report.path.points_map_m().tolist(),
        "metrics": report.metrics.to_dict(),
        "smoothed_min_clearance_m": None if report.smoothed_min_clearance_m is None
        else fin(report.smoothed_min_clearance_m),
        "footprint_clear": report.footprint_clear,
        "min_clearance_m": fin(report.min_clearance_m),
        "safety_model": {"profile": "robot", "unknown": pb.safety.unknown, "footprint": "oriented polygon",
                         "unsafe_rule": "footprint clearance < margin_m", "clearance": "polygon to obstacle square (exact)",
                         "unsafe_threshold_m": rb.margin_m, "vertices_m": fp.vertices_m.tolist()},
        "lattice": {"heading_bins": lat.heading_bins, "expanded": lat.expanded, "backward_closed": lat.backward_closed,
                    "poses": int(len(lat.cells)), "in_place_turns": int(np.count_nonzero(lat.in_place)),
                    "unsafe_poses": int(np.count_nonzero(op.lattice_unsafe)), "time_s": lat.time_s,
                    "smoothed": op.smooth is not None, "followed_unsafe_poses": int(np.count_nonzero(op.unsafe)),
                    "motion_samples": op.motion_samples,
                    "repaired_unsafe_poses": None if op.repair is None else int(np.count_nonzero(op.path_unsafe))},
        "stages": [s.to_dict() for s in report.stages],
        "smoothed_m": None if report.curve_m is None else MapFrame.of(g).points(report.curve_m).tolist(),
        "segments": [] if op.repair is None else [sg.to_dict() for sg in op.repair.segments],
        "repairs": None if op.repair is None else [r.to_dict() for r in op.repair.repairs],
        "params": dataclasses.asdict(pb.params.lattice),
    }


def _unsafe(model: SafetyModel, cells: np.ndarray) -> tuple[np.ndarray, tuple[UnsafeSegment, ...]]:
    """The unsafe nodes and segments of a cell path by the profile's rules (robot: exact clearance
    below radius + margin; paper: the paper's cell definitions)."""
    from .safety.segments import unsafe_segments_of

    p = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    if len(p) == 0:
        return p, ()
    # the planner's own path on the model's map: find_unsafe_segments without re-validating it
    segs = unsafe_segments_of(p, model.clearance_cells, float(model.segment_threshold_cells), model.strict)
    return p[model.unsafe_mask(p)], tuple(segs)


# ------------------------------------------------------------------------------------------- tracking
@dataclass(frozen=True, eq=False)
class TrackReport:
    """What :func:`track` gives: the plan that was tracked and the DWA run (Eq 16-17) through the
    scenario's moving and unknown obstacles."""

    problem: Problem
    run: Any
    """The :class:`core.control.scenario.TrackingRun` (plan, scenario, simulation result)."""

    @property
    def success(self) -> bool:
        return bool(self.run.success)

    @property
    def result(self) -> Any:
        """The simulation's :class:`core.control.simulate.TrackResult` (None without a plan)."""
        return self.run.result

    def to_dict(self, *, fan: bool = False) -> dict[str, Any]:
        """The JSON ``spraypath track --out`` writes (map frame): the run, ``poses_m`` ``[x, y, yaw]``
        per control step of the trajectory, and ``robot`` (its footprint)."""
        out = self.run.to_dict(fan=fan, grid=self.problem.grid)
        rb = self.problem.robot
        out["robot"] = {"radius_m": rb.radius_m, "margin_m": rb.margin_m, "length_m": rb.length_m,
                        "width_m": rb.width_m, "offset_m": rb.offset_m,
                        "footprint": "disc" if rb.footprint is None else "oriented polygon",
                        "vertices_m": None if rb.footprint is None else rb.footprint.vertices_m.tolist()}
        return out


def track(problem: Problem | GridMap, start: Cell | None = None, goal: Cell | None = None, *, seed: int = 0,
          placed: Sequence[Any] = (), disturbances: Any = None, robot: RobotParams | None = None,
          safety: SafetyParams | None = None, dwa: Any = None, sim: Any = None, scenario: Any = None,
          recovery: Any = None, use_pipeline: bool = True, replan: bool = True, note: str = "") -> TrackReport:
    """Plan ``problem`` for tracking and drive it with the DWA: the paper's Sec 4.4 scenario from
    ``seed`` (one moving and one unknown obstacle), or the ``placed`` obstacles instead, optionally
    under ``disturbances`` (:class:`core.control.disturbances.Disturbances`). The robot is the
    problem's everywhere: the plan's footprint, the DWA's limits and the simulator's collisions.

    Safe by default: the DWA's safety filter is on (:mod:`core.control.safety_filter`); under
    ``disturbances`` without ``dwa`` every Sec 4.6 coping strategy is on with the filter's
    worst-case bounds taken from those disturbances (:func:`core.control.strategies.coping_setup`),
    and a given ``dwa``'s filter bounds are widened to them. ``dwa=DwaParams(safety_filter=False)``
    is the paper's DWA."""
    pb = _problem(problem, start, goal, planner=None, robot=robot, safety=safety, params=None)
    from .control.tracking_run import tracking_run

    kw: dict[str, Any] = {}
    for name, v in (("dwa", dwa), ("sim", sim), ("scenario", scenario), ("recovery", recovery)):
        if v is not None:
            kw[name] = v
    run = tracking_run(pb.grid, pb.start, pb.goal, seed=int(seed), placed=tuple(placed), disturbances=disturbances,
                       robot=pb.robot, unknown=pb.safety.unknown, use_pipeline=use_pipeline, replan=replan,
                       note=note, **kw)
    return TrackReport(problem=pb, run=run)


# ------------------------------------------------------------------------------------------- spraying
@dataclass(frozen=True, eq=False)
class SprayReport:
    """What :func:`spray` gives: the plan sprayed from, the coverage of the rib and roof and the
    spray stations (:mod:`core.spray`)."""

    problem: Problem
    plan: PlanReport | None
    """The plan the path came from (None when a path was given)."""
    coverage: Any
    """:class:`core.spray.coverage.CoverageResult` of the route sprayed from."""
    stations: Any
    """:class:`core.spray.plan.SprayPlan`: where the robot stops and what it sprays there."""
    route: str = "transit"
    """``"transit"`` (spray from the planned path) or ``"standoff"`` (the there-and-back pass)."""
    passed: Any = None
    """:class:`core.spray.plan.PassResult` of the stand-off pass (``route="standoff"``)."""
    transit_stations: Any = None
    """The stations of the transit route, beside the stand-off pass's (``route="standoff"``)."""

    def to_dict(self) -> dict[str, Any]:
        """The JSON ``spraypath spray --out`` writes (map frame)."""
        from .spray.report import spray_report

        if self.route == "standoff":
            return spray_report(self.coverage, self.stations, route="standoff", pass_result=self.passed,
                                transit_plan=self.transit_stations)
        return spray_report(self.coverage, self.stations, route="transit")


def spray(problem: Problem | GridMap, start: Cell | None = None, goal: Cell | None = None, *,
          path_m: np.ndarray | None = None, params: Any = None, route: str = "transit",
          robot: RobotParams | None = None, safety: SafetyParams | None = None) -> SprayReport:
    """What a path lets the robot spray: the rib and roof coverage and the spray stations.

    Without ``path_m`` (grid frame [m]) the problem is planned with the fused pipeline (the
    smoothed curve is what the robot drives), whatever :attr:`Problem.planner` says.
    ``route="standoff"`` drives the there-and-back stand-off pass, offset from the rib by the
    robot's radius + margin at least; a rectangular footprint's pass keeps the polygon's exact
    clearance above the margin at every pose, turns in place included (:mod:`core.spray.pass_oriented`).
    The boom pivot follows from the robot (:func:`core.spray.coverage.boom_pivot_m`: a rectangle's
    sits ``boom_setback_m`` behind its front edge), turned with each pose's heading."""
    if route not in ("transit", "standoff"):
        raise ValueError(f"route must be 'transit' or 'standoff', got {route!r}")
    pb = _problem(problem, start, goal, planner=None, robot=robot, safety=safety, params=None)
    from .spray import SprayParams, spray_coverage, spray_plan, standoff_pass
    from .spray.coverage import boom_pivot_m

    sp = params if params is not None else SprayParams()
    boom_pivot_m(sp, pb.robot)  # a boom pivot off the footprint fails before any planning
    report = None
    if path_m is None:
        report = plan(pb.with_(planner="pipeline"))
        if not report.success:
            raise NoPath(f"nothing to spray: no path ({report.reason})", reason=report.reason)
        path_m = report.followed_m
    path = np.asarray(path_m, np.float64).reshape(-1, 2)
    if route == "standoff":
        res = standoff_pass(pb.grid, path, params=sp, robot=pb.robot, unknown=pb.safety.unknown)
        return SprayReport(problem=pb, plan=report, coverage=res.spray, stations=spray_plan(res.spray),
                           route="standoff", passed=res, transit_stations=spray_plan(res.transit))
    cov = spray_coverage(pb.grid, path, params=sp, robot=pb.robot)
    return SprayReport(problem=pb, plan=report, coverage=cov, stations=spray_plan(cov))


# ------------------------------------------------------------------------------------ spraying a scan
@dataclass(frozen=True, eq=False)
class ScanReport:
    """What :func:`spray_scan` gives: the problem on the scan's grid, the prepared scan and its
    spray plan (:class:`core.scan.pipeline.ScanSpray`). Metres in the roadway frame (the grid's
    map frame) throughout."""

    problem: Problem
    """The scan's grid, the endpoints, the robot and the safety profile the route was planned for."""
    prepared: PreparedScan
    """:class:`core.scan.pipeline.PreparedScan`: the roadway frame, the grid and the surface."""
    result: ScanSpray
    """:class:`core.scan.pipeline.ScanSpray`: route, coverage, thickness, stations."""

    @property
    def plan(self) -> PlanReport | None:
        """The plan of the route (None when a path was given)."""
        return self.result.plan

    @property
    def path_m(self) -> np.ndarray:
        """``(N, 2)`` the route driven [m] (roadway frame)."""
        return self.result.path_m

    @property
    def coverage(self) -> Any:
        """:class:`core.scan.coverage.ScanCoverage` of the real rib and roof."""
        return self.result.coverage

    @property
    def thickness(self) -> Any:
        """:class:`core.scan.thickness.Thickness` to the design profile."""
        return self.result.thickness

    @property
    def stations(self) -> Any:
        """:class:`core.spray.plan.SprayPlan`: the stations, their time and material."""
        return self.result.stations

    @property
    def design_note(self) -> str:
        return self.result.design_note

    def to_dict(self) -> dict[str, Any]:
        """The JSON ``spraypath spray SCAN --out`` writes (:meth:`core.scan.pipeline.ScanSpray.to_dict`)."""
        return self.result.to_dict()

    def stations_csv(self) -> str:
        return self.result.stations_csv()


def spray_scan(scan: str | PathLike[str] | Scan | PreparedScan, start: Cell | None = None, goal: Cell | None = None, *,
               path_m: np.ndarray | None = None, params: SprayParams | None = None,
               design: DesignProfile | str | PathLike[str] | None = None, thickness: ThicknessParams | None = None,
               robot: RobotParams | None = None, safety: SafetyParams | None = None,
               stages: PipelineParams | None = None, resolution_m: float = 0.1, unit: str = "m", up: str = "z",
               seed: int = 0, engine: str = "auto") -> ScanReport:
    """Spray a scanned roadway: the route, the coverage of its real surface, the shotcrete to
    the design profile and the stations (:mod:`core.scan`).

    ``scan``: a scan file (a mesh or a point cloud; read with ``unit`` and ``up``, gridded at
    ``resolution_m`` [m/cell] with RANSAC ``seed``), a loaded :class:`core.scan.load.Scan`, or a
    :class:`core.scan.pipeline.PreparedScan`. Without ``path_m`` (roadway frame [m]) the route is
    the fused pipeline's (Fig 1) on the scan's grid from ``start`` to ``goal`` (None: two
    far-apart cells the footprint fits), for ``robot`` (default the 0.4 m disc) in ``safety``'s
    profile (default ``robot``) with ``stages``' parameters. ``design``: a
    :class:`core.scan.profile.DesignProfile` or a profile file; None: the roadway's median
    cross-section. ``thickness`` None: the layer of ``params`` (default
    :class:`core.spray.params.SprayParams`) and the default tolerance. Raises
    :class:`core.errors.NoPath` when there is no route, ValueError for a bad argument."""
    from pathlib import Path as FilePath

    from .limits import max_cells
    from .scan.load import Scan, load_scan
    from .scan.occupancy import GridParams
    from .scan.pipeline import PreparedScan, prepare_scan
    from .scan.pipeline import spray_scan as spray_prepared
    from .scan.profile import DesignProfile, load_profile
    from .spray.params import SprayParams

    if path_m is not None and (start is not None or goal is not None):
        raise ValueError("give either path_m or start/goal, not both")
    if isinstance(scan, PreparedScan):
        prepared = scan
    else:
        if not (isinstance(resolution_m, (int, float)) and math.isfinite(resolution_m) and resolution_m > 0):
            raise ValueError(f"resolution_m must be a positive number of metres, got {resolution_m!r}")
        loaded = scan if isinstance(scan, Scan) else load_scan(FilePath(scan), unit=unit, up=up)
        prepared = prepare_scan(loaded, grid=GridParams(resolution_m=float(resolution_m)), seed=int(seed),
                                max_cells=max_cells())
    if design is not None and not isinstance(design, DesignProfile):
        design = load_profile(FilePath(design))
    sp = params if params is not None else _default(SprayParams)
    fields: dict[str, Any] = {k: v for k, v in (("robot", robot), ("safety", safety), ("params", stages)) if v is not None}
    report = None
    if path_m is not None:
        path = np.asarray(path_m, dtype=np.float64).reshape(-1, 2)
        pb = Problem.for_path(prepared.grid, path, planner="pipeline", **fields)
    else:
        pb = Problem(prepared.grid, start, goal, planner="pipeline", **fields)
        report = plan(pb)
        if not report.success:
            raise NoPath(f"nothing to spray: no path through the scan's grid ({report.reason})", reason=report.reason)
        path = report.followed_m
    result = spray_prepared(prepared, path, design=design, params=sp, thickness_params=thickness, plan=report,
                            engine=engine)
    return ScanReport(problem=pb, prepared=prepared, result=result)
