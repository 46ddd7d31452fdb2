"""The fused pipeline of Fig 1: A* -> unsafe segments -> Q-learning repair -> B-spline smoothing.

One call, :func:`run_pipeline`, runs the stages a ``mode`` names and keeps every stage's result
and metrics, so the studio and the experiments can show the path before and after each stage.
The ablations the paper compares are modes of the same call:

=========================  ===========  ==========  ==========
mode                       A*           Q-learning  B-spline
=========================  ===========  ==========  ==========
``traditional``            traditional  -           -
``adaptive``               adaptive     -           -
``adaptive+q``             adaptive     yes         -
``full``                   adaptive     yes         yes
``traditional+bspline``    traditional  -           yes
=========================  ===========  ==========  ==========

Any ``{traditional|adaptive}[+q][+bspline]`` is accepted (``full`` = ``adaptive+q+bspline``). The
unsafe segments (Sec 2.3.2) are found on the A* path in every mode, so the "before" is always
there. The final path is the repaired cell path (or the A* path without ``+q``); the smoothed
curve, when asked for, is in :attr:`PipelineResult.smoothed_m`. The repair runs in rounds
(``QLearningParams.repair_rounds``, default 3): segments still unsafe after a round are found on
the repaired path and re-planned with a wider window and a stronger clearance term
(docs/paper-notes.md, "Eq 11-15", "Repair rounds"); ``repair_rounds=1`` is the paper's single pass.
"""

from __future__ import annotations

import math
import time
import dataclasses
from dataclasses import asdict, dataclass, field, is_dataclass
from typing import Any, Callable

import numpy as np

from ..frames import MapFrame
from ..grid import GridMap
from ..params import param, validate_params
from ..planners import AdaptiveAStarParams, AStarParams, plan
from ..planners.lattice import LatticeParams
from ..planners.registry import PlannerEntry, register_planner
from ..results import PlanMetrics, PlanResult
from ..robot import RobotParams
from .bspline import BSplineParams, SmoothResult, polyline_clearance_m, smooth_bspline
from .stages import AStarFigures, BSplineFigures, QLearningFigures, SegmentFigures, StageFigures, figures_dict
from .profile import SafetyModel, SafetyParams, measure_grid, profile_metrics, reprofile, safety_model
from .qlearning import QLearningParams, RepairResult, repair_path, resolve_workers
from .segments import DEFAULT_SEGMENT_THRESHOLD_CELLS, UnsafeSegment, find_unsafe_segments

__all__ = ["MODES", "PipelineParams", "StageMetrics", "PipelineResult", "run_pipeline", "parse_mode",
           "planner_result_dict"]

MODES = ("traditional", "adaptive", "adaptive+q", "full", "traditional+bspline")
"""The ablations the paper compares (others of the form ``planner[+q][+bspline]`` work too)."""


def parse_mode(mode: str) -> tuple[str, bool, bool]:
    """``mode`` -> ``(planner, repair, smooth)``; ValueError naming the accepted forms."""
    if not isinstance(mode, str):
        raise ValueError(f"mode must be a string such as {', '.join(MODES)}; got {mode!r}")
    m = mode.strip().lower()
    if m == "full":
        m = "adaptive+q+bspline"
    parts = m.split("+")
    extras = parts[1:]
    ok = parts[0] in ("traditional", "adaptive") and len(set(extras)) == len(extras) and set(extras) <= {"q", "bspline"}
    if not ok:
        raise ValueError(f"mode must be one of {', '.join(MODES)} (or planner[+q][+bspline]), got {mode!r}")
    return parts[0], "q" in extras, "bspline" in extras


@dataclass(frozen=True)
class PipelineParams:
    """Every stage's parameters, and which stages run."""

    mode: str = param(
        "full", kind="text",
        doc="""Which stages run, see :data:`MODES`. Default ``"full"`` (adaptive A* + Q-learning + B-spline).""")
    adaptive: AdaptiveAStarParams = param(
        default_factory=AdaptiveAStarParams, source="Eq 3-7",
        doc="""Adaptive A* (Eq 3-7), used by the ``adaptive*``/``full`` modes.""")
    traditional: AStarParams = param(
        default_factory=AStarParams, source="Eq 1-2",
        doc="""Traditional A* (Eq 1-2), used by the ``traditional*`` modes.""")
    segment_threshold_cells: float = param(
        DEFAULT_SEGMENT_THRESHOLD_CELLS, unit="cells", lo=0.0, hi=1e6, source="Sec 2.3.2",
        doc="""Unsafe-segment threshold [cells]: a node is unsafe at clearance <= this (Sec 2.3.2: 2).""",
        why="""beyond any map""")
    qlearning: QLearningParams = param(
        default_factory=QLearningParams, source="Eq 11-15",
        doc="""Q-learning repair (Eq 11-15).""")
    bspline: BSplineParams = param(
        default_factory=BSplineParams, source="Eq 8-10",
        doc="""B-spline smoothing (Eq 8-10). Its ``robot_radius_m``/``margin_m`` are set from
        :attr:`robot` when the pipeline runs (one robot model for every stage).""")
    robot: RobotParams = param(
        default_factory=RobotParams,
        doc="""The robot: footprint (``radius_m``, ``margin_m``) for the robot profile and the B-spline.""")
    safety: SafetyParams = param(
        default_factory=SafetyParams,
        doc="""Safety profile (``robot``: metres and the footprint, default; ``paper``: the paper's cell
        definitions) and how unknown cells are read. See :mod:`core.safety.profile`.""")
    lattice: LatticeParams = param(
        default_factory=LatticeParams,
        doc="""The heading-aware lattice that plans for a robot with a rectangular footprint (``robot.length_m``
        and ``width_m``) instead of the disc planners. See :mod:`core.planners.lattice`.""")

    def __post_init__(self) -> None:
        parse_mode(self.mode)
        validate_params(self)

    @property
    def planner(self) -> str:
        """``"adaptive"`` or ``"traditional"``."""
        return parse_mode(self.mode)[0]

    @property
    def repair(self) -> bool:
        """True when the Q-learning stage runs."""
        return parse_mode(self.mode)[1]

    @property
    def smooth(self) -> bool:
        """True when the B-spline stage runs."""
        return parse_mode(self.mode)[2]


@dataclass(frozen=True)
class StageMetrics:
    """One stage's figures: the path after the stage, and the stage's own time."""

    name: str
    """``"astar"``, ``"segments"``, ``"qlearning"`` or ``"bspline"``."""
    time_s: float
    """Wall time of the stage [s]."""
    metrics: PlanMetrics
    """Metrics of the cell path after this stage (for ``bspline``: of the cell path it smoothed)."""
    figures: StageFigures | None = None
    """The stage's own figures, typed (:mod:`core.safety.stages`)."""

    @property
    def extra(self) -> dict:
        """:attr:`figures` as a plain dict (the JSON keys of ``stages[i]``)."""
        return figures_dict(self.figures)

    def to_dict(self) -> dict:
        d = {"name": self.name, "time_s": self.time_s, "metrics": self.metrics.to_dict()}
        d.update({k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in self.extra.items()})
        return d


@dataclass(frozen=True)
class PipelineResult:
    """Everything one pipeline run produced, stage by stage."""

    mode: str
    """The mode that ran."""
    success: bool
    """True when A* found a path (the later stages never fail: they keep what they cannot improve)."""
    reason: str
    """Why it failed ("" on success)."""
    start: tuple[int, int]
    goal: tuple[int, int]
    plan: PlanResult
    """The A* result."""
    segments: tuple[UnsafeSegment, ...]
    """Unsafe segments of the A* path (Sec 2.3.2), found in every mode."""
    repair: RepairResult | None
    """The Q-learning repair (None unless the mode has ``+q``)."""
    smooth: SmoothResult | None
    """The B-spline (None unless the mode has ``+bspline``)."""
    final_path_cells: np.ndarray
    """``(N, 2)`` the final cell path: repaired if repaired, else the A* path."""
    final_path_m: np.ndarray
    """``(N, 2)`` centres [m] of :attr:`final_path_cells`, **grid frame** (:meth:`GridMap.to_map_frame` for the map frame)."""
    metrics: PlanMetrics
    """Metrics of :attr:`final_path_cells`; ``time_s`` is the whole pipeline, ``expanded`` A*'s."""
    stages: tuple[StageMetrics, ...]
    """Per-stage figures, in order."""
    params: PipelineParams
    safety: dict = field(default_factory=dict)
    """How safe, in metres: the profile and thresholds (:meth:`SafetyModel.describe`),
    ``smoothed_min_clearance_m`` (exact clearance of the curve's chords, None without the
    B-spline) and ``footprint_clear`` (the robot's disc swept along the smoothed curve, or along
    the cell path without it, touches no obstacle square)."""
    grid: GridMap | None = field(default=None, repr=False, compare=False)
    """The map planned on (for converting outputs to the map frame)."""

    def __post_init__(self) -> None:
        for name, dt in (("final_path_cells", np.int64), ("final_path_m", np.float64)):
            a = np.ascontiguousarray(np.asarray(getattr(self, name), dt).reshape(-1, 2))
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    @property
    def path_m(self) -> np.ndarray:
        """The output path ``(M, 2)`` [m]: the smoothed curve when the B-spline ran (2 points or
        more), else :attr:`final_path_m`. Every result type names its output path ``path_m``
        (:attr:`PlanResult.path_m`, :attr:`SmoothResult.path_m`, ``PassResult.path_m``,
        ``TrackResult.path_m``)."""
        sm = self.smoothed_m
        return sm if sm is not None and len(sm) >= 2 else self.final_path_m

    @property
    def path_cells(self) -> np.ndarray:
        """``(N, 2)`` the final cell path: :attr:`final_path_cells` (the name :class:`PlanResult` uses)."""
        return self.final_path_cells

    @property
    def smoothed_m(self) -> np.ndarray | None:
        """``(M, 2)`` the smoothed curve [m], or None without the B-spline stage."""
        return None if self.smooth is None else self.smooth.points_m


    def stage(self, name: str) -> StageMetrics:
        """The stage called ``name``; KeyError if it did not run."""
        for s in self.stages:
            if s.name == name:
                return s
        raise KeyError(f"stage {name!r} did not run (stages: {', '.join(s.name for s in self.stages)})")

    def to_dict(self) -> dict[str, Any]:
        """The JSON written by ``spraypath plan --planner pipeline``: the keys of
        :meth:`PlanResult.to_dict` plus ``mode``, ``stages`` and ``smoothed_m``."""
        to_map = MapFrame.of(self.grid).points if self.grid is not None else np.asarray
        return {
            "planner": "pipeline",
            "mode": self.mode,
            "success": self.success,
            "reason": self.reason,
            "start": list(self.start),
            "goal": list(self.goal),
            "frame": _frame_dict(self.grid),
            "safety": self.safety.get("profile"),
            "robot": {"radius_m": self.params.robot.radius_m, "margin_m": self.params.robot.margin_m},
            "cells": self.final_path_cells.tolist(),
            "points_m": to_map(self.final_path_m).tolist(),
            "metrics": self.metrics.to_dict(),
            "smoothed_min_clearance_m": _finite(self.safety.get("smoothed_min_clearance_m")),
            "footprint_clear": self.safety.get("footprint_clear"),
            "safety_model": {k: v for k, v in self.safety.items() if k not in ("smoothed_min_clearance_m", "footprint_clear")},
            "stages": [s.to_dict() for s in self.stages],
            "smoothed_m": None if self.smooth is None else to_map(self.smooth.points_m).tolist(),
            "segments": [s.to_dict() for s in self.segments],
            "repairs": None if self.repair is None else [r.to_dict() for r in self.repair.repairs],
            "params": _params_dict(self.params),
        }


def _finite(v):
    return None if v is None or (isinstance(v, float) and not math.isfinite(v)) else v


def _frame_dict(grid: GridMap | None) -> dict | None:
    """The map frame the metres are in: map_server's origin ``[x, y, yaw]`` and the resolution."""
    if grid is None:
        return None
    return MapFrame.of(grid).to_dict(grid.resolution)


def footprint_check(model: SafetyModel, points_m: np.ndarray, *, max_curvature_1pm: float = 0.0) -> tuple[float, bool]:
    """``(min_clearance_m, footprint_clear)`` of a grid-frame curve sampled as ``points_m``.

    The clearance is exact for the polyline through the samples (distance from each chord to the
    nearest obstacle square, :func:`~core.safety.bspline.polyline_clearance_m`, scanned up to
    ``radius + margin + 0.5 m``; a curve that stays farther from every obstacle reports its
    samples' exact point clearance); the curve strays
    from a chord of length ``L`` by at most ``kappa L^2 / 8`` (its sagitta), which is taken off
    before comparing with the robot's radius. ``footprint_clear``: the disc swept along the curve
    touches no obstacle square.
    """
    p = np.asarray(points_m, dtype=np.float64).reshape(-1, 2)
    if len(p) == 0:
        return math.inf, True
    g = model.map_grid
    if not g.occupancy.any():
        return math.inf, True
    if len(p) == 1:
        c = float(g.clearance_at(p[0]))
        return c, c >= model.robot.radius_m
    # The exact chord distance is only needed a little beyond the bound: the minimum over the chords
    # is exact as soon as one chord comes within the cap, and "clear" is decided well below it. An
    # uncapped scan would visit the whole map for every chord (30 s on a 1.7 M-cell SLAM map).
    cap = model.robot.bound_m + max(0.5, 2.0 * model.map_grid.resolution)
    edge = polyline_clearance_m(g, p, cap_m=cap)
    if edge.min() >= cap - 1e-9:  # never within the cap of an obstacle: exact point clearance instead
        return float(g.clearance_at(p).min()), True
    chord = np.hypot(*np.diff(p, axis=0).T)
    sag = max(float(max_curvature_1pm), 0.0) * chord**2 / 8.0 if math.isfinite(max_curvature_1pm) else np.full_like(chord, np.inf)
    return float(edge.min()), bool((edge - sag >= model.robot.radius_m - 1e-9).all())


def planner_result_dict(grid: GridMap, result: Any, *, safety: SafetyParams, robot: RobotParams) -> dict:
    """The plain-JSON document of a single planner's result (``result`` from
    :func:`core.safety.profile.plan_with_profile` on ``grid``), with the same safety keys as
    :meth:`PipelineResult.to_dict`: ``frame``, ``safety`` (profile name), ``robot`` (radius_m,
    margin_m), ``points_m`` in the map frame, ``smoothed_min_clearance_m`` (None: a cell path has no
    curve), ``footprint_clear`` (:func:`footprint_check` of the cell path) and ``safety_model``."""
    model = safety_model(grid, safety=safety, robot=robot)
    data = result.to_dict()
    data["frame"] = _frame_dict(grid)
    data["safety"] = safety.profile
    data["robot"] = {"radius_m": robot.radius_m, "margin_m": robot.margin_m}
    data["points_m"] = MapFrame.of(grid).points(result.path_m).tolist()
    data["smoothed_min_clearance_m"] = None
    data["footprint_clear"] = footprint_check(model, result.path_m)[1] if result.success else False
    data["safety_model"] = model.describe()
    return data


def _params_dict(p: Any) -> Any:
    if is_dataclass(p) and not isinstance(p, type):
        return asdict(p)
    return None


class _Measure:
    """Profile metrics of the cell paths of one run, computed once per path: the A* path is measured
    for its result, the astar and segments stages, and (without repair) the final metrics; the
    repaired path for the qlearning and bspline stages and the final metrics."""

    def __init__(self, model: SafetyModel) -> None:
        self.model = model
        self._done: dict[int, tuple[np.ndarray, PlanMetrics]] = {}

    def seed(self, cells: np.ndarray, metrics: PlanMetrics) -> None:
        self._done[id(cells)] = (cells, metrics)

    def __call__(self, cells: np.ndarray, *, expanded: int = 0, time_s: float = 0.0) -> PlanMetrics:
        hit = self._done.get(id(cells))
        if hit is None or hit[0] is not cells:
            hit = (cells, profile_metrics(self.model, cells))
            self._done[id(cells)] = hit
        return dataclasses.replace(hit[1], expanded=int(expanded), time_s=float(time_s))


def _stage(name: str, measure: _Measure, cells: np.ndarray, t_s: float, figures: StageFigures,
           expanded: int = 0) -> StageMetrics:
    return StageMetrics(name=name, time_s=t_s, metrics=measure(cells, expanded=expanded, time_s=t_s), figures=figures)


def profile_qlearning_params(q: QLearningParams, model: SafetyModel) -> QLearningParams:
    """The Q-learning parameters a profile runs with. Paper: ``q`` itself. Robot: the clearance term's
    target and the window margin come from metres (``q.clearance_target_extra_m`` above the robot's
    ``radius + margin``; ``q.window_margin_m``, at least ``q.window_margin_cells`` cells), so a 5 cm
    map learns in a window wide enough to hold a route that keeps the footprint's bound."""
    if model.profile != "robot":
        return q
    res = model.map_grid.resolution
    target = (model.robot.bound_m + q.clearance_target_extra_m) / res
    margin = max(int(q.window_margin_cells), int(math.ceil(q.window_margin_m / res - 1e-9)))
    return dataclasses.replace(q, clearance_target_cells=target, window_margin_cells=margin)


def run_pipeline(grid: GridMap, start, goal, *, params: PipelineParams = PipelineParams(),
                 workers: int | None = None, progress: Callable[[float, str], None] | None = None) -> PipelineResult:
    """Plan from ``start`` to ``goal`` (cells ``(x, y)``) with the stages ``params.mode`` names.

    ``workers``: threads for the Q-learning repair, which re-plans a round's unsafe segments side
    by side (:func:`~core.safety.qlearning.repair_path`); None (default) = every core, 1 = one after
    another. It changes the wall time only: the result is the same for every value.

    ``progress(fraction, stage)``, when given, is called as each stage starts (a rough fraction of
    the work in [0, 1] and the stage's name), for a progress bar; it may raise to abandon the run.

    Raises ValueError for a bad start/goal (off the map, blocked) or bad params; no path is a
    failed result (``success=False`` and the planner's reason).
    """
    if not isinstance(params, PipelineParams):
        raise ValueError(f"params must be a PipelineParams, got {type(params).__name__}")
    if not isinstance(grid, GridMap):
        raise ValueError(f"grid must be a GridMap, got {type(grid).__name__}")
    planner, do_repair, do_smooth = parse_mode(params.mode)
    workers = resolve_workers(workers)

    def say(fraction: float, stage: str) -> None:
        if progress is not None:
            progress(fraction, stage)

    say(0.0, "clearance and configuration space")
    t_all = time.perf_counter()
    model = safety_model(grid, safety=params.safety, robot=params.robot,
                         segment_threshold_cells=params.segment_threshold_cells)
    endpoint_grid = grid if params.safety.unknown == "obstacle" else model.map_grid
    s_cell = model.check_endpoint(start, name="start", grid=endpoint_grid)
    g_cell = model.check_endpoint(goal, name="goal", grid=endpoint_grid)
    safety_info = model.describe()

    say(0.1, f"{planner} A* search")
    t0 = time.perf_counter()
    search = model.search_grid_for(s_cell, g_cell)
    pr = plan(search, s_cell, g_cell, planner=planner,
              params=params.adaptive if planner == "adaptive" else params.traditional, measure_on=measure_grid(model, search))
    pr = reprofile(pr, model, measured=True)
    t_plan = time.perf_counter() - t0
    measure = _Measure(model)
    measure.seed(pr.path_cells, pr.metrics)  # reprofile measured the A* path already
    stages = [_stage("astar", measure, pr.path_cells, t_plan, AStarFigures(planner=planner,
                     search_time_s=pr.metrics.time_s), pr.metrics.expanded)]
    if not pr.success:
        return PipelineResult(
            mode=params.mode, success=False, reason=pr.reason, start=pr.start, goal=pr.goal, plan=pr, segments=(),
            repair=None, smooth=None, final_path_cells=np.zeros((0, 2), np.int64), final_path_m=np.zeros((0, 2)),
            metrics=profile_metrics(model, np.zeros((0, 2), np.int64), expanded=pr.metrics.expanded,
                                    time_s=time.perf_counter() - t_all),
            stages=tuple(stages), params=params, safety=dict(safety_info, footprint_clear=False,
                                                             smoothed_min_clearance_m=None), grid=grid,
        )

    seg_kw: dict[str, Any] = dict(threshold_cells=model.segment_threshold_cells, clearance=model.clearance_cells, strict=model.strict)
    say(0.3, "unsafe segments")
    t0 = time.perf_counter()
    segs = find_unsafe_segments(model.map_grid, pr.path_cells, **seg_kw)
    t_seg = time.perf_counter() - t0
    stages.append(_stage("segments", measure, pr.path_cells, t_seg, SegmentFigures(
        n_segments=len(segs), segment_unsafe_nodes=int(sum(s.n_unsafe for s in segs)),
        threshold_cells=float(model.segment_threshold_cells),
        threshold_m=float(model.segment_threshold_cells * grid.resolution))))

    cells = pr.path_cells
    rep = None
    if do_repair:
        say(0.35, f"Q-learning repair of {len(segs)} unsafe segment{'s' if len(segs) != 1 else ''}")
        t0 = time.perf_counter()
        rep = repair_path(search, cells, params=profile_qlearning_params(params.qlearning, model),
                          seg_threshold_cells=model.segment_threshold_cells, clearance=model.clearance_cells,
                          strict=model.strict, workers=workers)
        t_rep = time.perf_counter() - t0
        cells = rep.path_cells
        after = find_unsafe_segments(model.map_grid, cells, **seg_kw)
        stages.append(_stage("qlearning", measure, cells, t_rep, QLearningFigures(
            n_segments=len(rep.segments), n_accepted=rep.n_accepted, loops_removed=rep.loops_removed,
            rounds=rep.rounds, segments_after=len(after),
            segment_unsafe_nodes_after=int(sum(s.n_unsafe for s in after)))))

    sm = None
    if do_smooth:
        say(0.8, "B-spline smoothing")
        t0 = time.perf_counter()
        bs = dataclasses.replace(params.bspline, robot_radius_m=params.robot.radius_m, margin_m=params.robot.margin_m)
        sm = smooth_bspline(cells, model.map_grid, params=bs, workers=workers)
        t_sm = time.perf_counter() - t0
        stages.append(_stage("bspline", measure, cells, t_sm, BSplineFigures(
            length_m_curve=sm.length_m, min_clearance_m_curve=sm.min_clearance_m,
            polyline_min_clearance_m=sm.polyline_min_clearance_m, bound_m=sm.bound_m, meets_bound=sm.meets_bound,
            max_curvature_1pm=sm.max_curvature_1pm, max_heading_change_deg=sm.max_heading_change_deg,
            fallback_nodes=int(len(sm.fallback_nodes)), kept_corners=sm.kept_corners, samples=int(len(sm.points_m)))))
        curve_min, clear_ok = footprint_check(model, sm.points_m, max_curvature_1pm=sm.max_curvature_1pm)
    else:
        curve_min, clear_ok = footprint_check(model, model.map_grid.cell_to_grid_m(cells))
        curve_min = None
    safety_info = dict(safety_info, smoothed_min_clearance_m=curve_min, footprint_clear=clear_ok)

    total = time.perf_counter() - t_all
    return PipelineResult(
        mode=params.mode, success=True, reason="", start=pr.start, goal=pr.goal, plan=pr, segments=segs,
        repair=rep, smooth=sm, final_path_cells=cells, final_path_m=grid.cell_to_grid_m(cells),
        metrics=measure(cells, expanded=pr.metrics.expanded, time_s=total),
        stages=tuple(stages), params=params, safety=safety_info, grid=grid,
    )


# The pipeline in the one planner registry (core.planners.planner_registry), offered first; the
# registry sits below this package and does not import it.
register_planner(PlannerEntry("pipeline", "Fused: adaptive A* + Q-learning + B-spline", run_pipeline, PipelineParams,
                              is_pipeline=True))
