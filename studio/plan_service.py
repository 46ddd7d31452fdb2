"""Planning for the studio: which planners exist, one run as data, and a worker off the event loop.

* :func:`planner_choices` lists what the core offers: its planner registry
  (:func:`core.planners.planner_registry`, the fused pipeline included), each with its label and
  params dataclass, so a new planner shows up without a studio change.
* :func:`run_plan` runs one :class:`PlanRequest` and returns a :class:`PlanOutcome`: the core's
  result plus the arrays the scene draws (raw path, repaired segments, smoothed curve, unsafe
  nodes and segments), already in metres.
* :class:`PlanWorker` runs requests on a background thread, one at a time, newest wins. A request
  on a map of at least ``process_threshold_cells`` cells (the studio: every request,
  ``process_threshold_cells=0``) runs in a child process, so Cancel (and SIGTERM, and closing the
  tab) kills the computation itself, whatever kernel it is in; below the threshold it runs on a
  thread and Cancel only discards the result (for tests and embedding). Progress (the pipeline's
  stage and the elapsed time) is reported through the session's ``plan_status`` event.
"""

from __future__ import annotations

import dataclasses
import math
import multiprocessing as mp
import threading
import time
import traceback
from multiprocessing.connection import wait
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from spraypath.core.grid import Cell, GridMap
from spraypath.core.results import PlanMetrics, PlanResult
from spraypath.core.robot import RobotParams
from spraypath.core.api import Problem
from spraypath.core.planners.registry import PlannerEntry, planner_registry
from spraypath.core.api import plan as core_plan
from spraypath.core.safety.pipeline import PipelineParams
from spraypath.core.safety.profile import SafetyModel, SafetyParams
from spraypath.core.safety.stages import AStarFigures, BSplineFigures, QLearningFigures, SegmentFigures

__all__ = [
    "planner_choices",
    "PlanRequest",
    "PlanOutcome",
    "run_plan",
    "PlanWorker",
    "metrics_rows",
    "footprint_samples",
]

def planner_choices() -> dict[str, PlannerEntry]:
    """Planner name -> the core's :class:`~core.planners.registry.PlannerEntry` (name, label,
    function, params class), in the order the dropdown shows them."""
    return {e.name: e for e in planner_registry()}


@dataclass(frozen=True)
class PlanRequest:
    """Everything one planning run needs (picklable, so it can go to a child process)."""

    planner: str
    grid: GridMap
    start: Cell
    goal: Cell
    params: Any = None
    robot: RobotParams | None = None
    """The robot (footprint radius and margin); None = :class:`core.robot.RobotParams` defaults.
    For the pipeline it replaces ``PipelineParams.robot``."""
    safety: SafetyParams | None = None
    """Safety profile and unknown policy; None = the ``robot`` profile, unknown read as obstacle.
    For the pipeline it replaces ``PipelineParams.safety``."""


@dataclass(frozen=True)
class PlanOutcome:
    """One finished run, ready to draw: metres in the **grid frame** throughout (the map frame when the yaw is 0; exports apply the yaw)."""

    planner: str
    label: str
    grid: GridMap
    start: Cell
    goal: Cell
    elapsed_s: float
    """Wall time of the whole request [s] (search, repair, smoothing and bookkeeping)."""
    result: PlanResult | None = None
    """The grid planner's result (for the pipeline: its A* stage)."""
    pipeline: Any = None
    """The pipeline's own result object, when the planner is the pipeline."""
    error: str = ""
    """Why nothing was planned (a bad start, an exception); "" otherwise."""
    raw_path_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    repaired_segments_m: tuple[np.ndarray, ...] = ()
    smoothed_m: np.ndarray | None = None
    export_path_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    """What an export writes by default: the smoothed curve if any, else the repaired path, else raw."""
    unsafe_nodes_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    unsafe_segments_m: tuple[np.ndarray, ...] = ()
    extra_rows: tuple[tuple[str, str], ...] = ()
    """Stage metrics beyond :class:`core.results.PlanMetrics` (label, formatted value)."""
    robot: RobotParams | None = None
    """The robot the plan was made for."""
    safety: dict = field(default_factory=dict)
    """How safe, in metres (the core's): profile, thresholds (:meth:`SafetyModel.describe`),
    ``smoothed_min_clearance_m`` (None without a smoothed curve) and ``footprint_clear``."""
    final_metrics: PlanMetrics | None = None
    """Metrics of the final cell path (the repaired path for the pipeline), on the real map."""
    footprint_path_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    """``(N, 2)`` grid-frame samples [m] of the line the robot's footprint is swept along (the
    smoothed curve, else the cell path), about half a cell apart."""
    footprint_clearance_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """``(N,)`` exact clearance [m] (:meth:`GridMap.clearance_at`) of :attr:`footprint_path_m`;
    for a rectangular robot the polygon's exact clearance at each of :attr:`footprint_poses_m`."""
    footprint_poses_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    """``(M, 3)`` ``[x, y, yaw]`` grid frame: a rectangular robot's poses along the path (the
    lattice's, in-place turns included); empty for the disc."""
    final_yaw_rad: np.ndarray | None = None
    """``(len(export_path_m),)`` the robot's heading [rad, grid frame] at each point of
    :attr:`export_path_m` when the planner knows it (a rectangular robot); None: the direction of travel."""

    @property
    def path_m(self) -> np.ndarray:
        """The output path [m]: :attr:`export_path_m` (the name every result type uses)."""
        return self.export_path_m

    @property
    def success(self) -> bool:
        return not self.error and self.result is not None and self.result.success

    @property
    def reason(self) -> str:
        if self.error:
            return self.error
        if self.result is not None and not self.result.success:
            return self.result.reason
        return ""

    def metrics_dict(self) -> dict[str, Any]:
        """Metrics as plain data for the JSON export (metres; positions in the map frame)."""
        g = self.grid
        d: dict[str, Any] = {
            "planner": self.planner,
            "success": self.success,
            "reason": self.reason,
            "start": list(self.start),
            "goal": list(self.goal),
            "elapsed_s": self.elapsed_s,
            "map": {"name": g.name, "width": g.width, "height": g.height, "resolution_m": g.resolution,
                    "origin_m": list(g.origin), "yaw_rad": g.yaw_rad},
            "frame": {"frame_id": "map", "origin": [g.origin[0], g.origin[1], g.yaw_rad], "resolution_m": g.resolution},
            "safety": self.safety.get("profile"),
            "robot": None if self.robot is None else _robot_dict(self.robot),
            "smoothed_min_clearance_m": _finite(self.safety.get("smoothed_min_clearance_m")),
            "footprint_clear": self.safety.get("footprint_clear"),
            "safety_model": {k: v for k, v in self.safety.items() if k not in ("smoothed_min_clearance_m", "footprint_clear")},
        }
        if self.result is not None:
            d["metrics"] = self.result.metrics.to_dict()
        if self.final_metrics is not None:
            d["final_metrics"] = self.final_metrics.to_dict()
        pr = self.pipeline
        if pr is not None and hasattr(pr, "stages"):
            d["pipeline"] = {
                "mode": getattr(pr, "mode", None),
                "final_metrics": pr.metrics.to_dict() if getattr(pr, "metrics", None) is not None else None,
                "stages": [s.to_dict() for s in pr.stages],
                "unsafe_segments": len(getattr(pr, "segments", ()) or ()),
            }
        return d


def _finite(v: Any) -> Any:
    return None if v is None or (isinstance(v, float) and not math.isfinite(v)) else v


def _robot_dict(r: RobotParams) -> dict[str, Any]:
    d: dict[str, Any] = {"radius_m": r.radius_m, "margin_m": r.margin_m}
    if r.footprint is not None:
        d.update(length_m=r.length_m, width_m=r.width_m, offset_m=r.offset_m)
    return d


def _drawn_unsafe(grid: GridMap, cells: np.ndarray, segments: Any) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
    """The core's unsafe nodes (``cells``) and unsafe segments (Sec 2.3.2) of a path, in metres to draw."""
    p = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    nodes = grid.cell_to_grid_m(p) if len(p) else np.zeros((0, 2))
    return nodes, tuple(grid.cell_to_grid_m(np.asarray(s.cells, np.int64).reshape(-1, 2)) for s in segments)


def footprint_samples(grid: GridMap, points_m: np.ndarray, *, max_points: int = 20000) -> tuple[np.ndarray, np.ndarray]:
    """``(samples, clearance)``: the polyline ``points_m`` (grid frame [m]) resampled about half a
    cell apart (at most ``max_points`` samples, every vertex kept), and the exact clearance [m] of
    each sample to the nearest obstacle square of ``grid`` (:meth:`GridMap.clearance_at`)."""
    p = np.asarray(points_m, dtype=np.float64).reshape(-1, 2)
    if len(p) < 2:
        return p.copy(), (grid.clearance_at(p) if len(p) else np.zeros(0))
    seg = np.hypot(*np.diff(p, axis=0).T)
    total = float(seg.sum())
    ds = max(0.5 * grid.resolution, total / max(1, max_points - len(p)))
    parts = [p[:1]]
    for a, b, L in zip(p[:-1], p[1:], seg):
        k = max(1, int(math.ceil(L / ds)))
        t = np.arange(1, k + 1)[:, None] / k
        parts.append(a + (b - a) * t)
    q = np.concatenate(parts)
    return q, np.asarray(grid.clearance_at(q), dtype=np.float64).reshape(-1)


def _safety_outcome(model: SafetyModel, cells: np.ndarray, line_m: np.ndarray | None, info: dict) -> dict[str, Any]:
    """The ``safety`` dict (the core's: ``info``), the final cell path's metrics and the footprint
    samples of one plan."""
    from spraypath.core.safety.profile import profile_metrics

    p = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    line = model.map_grid.cell_to_grid_m(p) if line_m is None or len(line_m) < 2 else np.asarray(line_m, np.float64)
    fp, fc = footprint_samples(model.map_grid, line) if len(line) else (np.zeros((0, 2)), np.zeros(0))
    return dict(safety=dict(info), robot=model.robot, final_metrics=profile_metrics(model, p) if len(p) else None,
                footprint_path_m=fp, footprint_clearance_m=fc)


def problem_for(grid: GridMap, start: Cell, goal: Cell, *, planner: str, params: Any, robot: RobotParams,
                safety: SafetyParams) -> Problem:
    """The front door's :class:`core.api.Problem` for one studio request: ``params`` is the chosen
    planner's params dataclass (the pipeline's ``PipelineParams``, adaptive A*'s
    ``AdaptiveAStarParams``, the other grid planners' ``AStarParams``)."""
    if isinstance(params, PipelineParams):
        stages = params
    elif planner == "adaptive" and params is not None:
        stages = PipelineParams(adaptive=params)
    elif params is not None:
        stages = PipelineParams(traditional=params)
    else:
        stages = PipelineParams()
    return Problem(grid, start, goal, planner=planner, robot=robot, safety=safety, params=stages)


def run_plan(req: PlanRequest, progress: Callable[[float, str], None] | None = None) -> PlanOutcome:
    """Run one request and package it for drawing. Never raises for a planning failure: a bad
    start/goal or an exception becomes ``PlanOutcome.error``. ``progress(fraction, stage)`` is told
    as each stage of the pipeline starts (:func:`core.safety.pipeline.run_pipeline`)."""
    choices = planner_choices()
    t0 = time.perf_counter()
    choice = choices.get(req.planner)
    base: dict[str, Any] = dict(planner=req.planner, label=choice.label if choice else req.planner, grid=req.grid, start=req.start, goal=req.goal)
    if choice is None:
        return PlanOutcome(**base, elapsed_s=0.0, error=f"unknown planner {req.planner!r}")
    params = req.params
    if params is None and choice.params_cls is not None:
        params = choice.params_cls()
    robot = req.robot if isinstance(req.robot, RobotParams) else RobotParams()
    safety = req.safety if isinstance(req.safety, SafetyParams) else SafetyParams()
    try:
        report = core_plan(problem_for(req.grid, req.start, req.goal, planner=req.planner, params=params,
                                       robot=robot, safety=safety), progress=progress)
        out = report.pipeline if report.pipeline is not None else report.search
        model = report.model
    except ValueError as exc:
        return PlanOutcome(**base, elapsed_s=time.perf_counter() - t0, error=str(exc))
    except Exception as exc:  # a core bug: show it, keep the studio alive
        traceback.print_exc()
        return PlanOutcome(**base, elapsed_s=time.perf_counter() - t0, error=f"{type(exc).__name__}: {exc}")
    if report.oriented is not None:
        return _oriented_outcome(base, report, t0)
    if isinstance(out, PlanResult):
        nodes, segs = _drawn_unsafe(req.grid, report.unsafe_cells, report.unsafe_segments)
        info = dict(model.describe(), smoothed_min_clearance_m=None, footprint_clear=report.footprint_clear)
        extra: dict[str, Any] = _safety_outcome(model, out.path_cells, None, info) if out.success else dict(robot=robot)
        return PlanOutcome(
            **base, elapsed_s=time.perf_counter() - t0, result=out, raw_path_m=np.asarray(out.path_m),
            export_path_m=np.asarray(out.path_m), unsafe_nodes_m=nodes, unsafe_segments_m=segs, **extra,
        )
    return _pipeline_outcome(base, out, t0, model, report.unsafe_cells)


def _oriented_outcome(base: dict, report: Any, t0: float) -> PlanOutcome:
    """Package a rectangular robot's plan (:class:`core.safety.oriented.OrientedPlan`): the
    lattice's poses (drawn as the swept footprint, exported with their headings) and the polygon's
    clearance at each."""
    op, out = report.oriented, report.search
    robot = report.problem.robot
    info = {"profile": "robot", "unknown": report.problem.safety.unknown, "unsafe_rule": "clearance < threshold",
            "unsafe_threshold_m": robot.margin_m, "footprint": robot.describe_footprint(),
            "smoothed_min_clearance_m": report.smoothed_min_clearance_m, "footprint_clear": report.footprint_clear}
    rows: list[tuple[str, str]] = [("Footprint", f"{robot.describe_footprint()}, heading-aware lattice")]
    rows += [("Note", n) for n in report.notes]
    if not op.success:
        return PlanOutcome(**base, elapsed_s=time.perf_counter() - t0, result=out, robot=robot, safety=info,
                           extra_rows=tuple(rows))
    lat = op.lattice
    pc = np.asarray(op.path_cells, np.int64).reshape(-1, 2)
    turns = int(np.count_nonzero(np.all(np.diff(pc, axis=0) == 0, axis=1))) if len(pc) > 1 else 0
    rows += [("Heading bins", f"{lat.heading_bins} ({turns} turns in place)"),
             ("Poses", f"{len(op.poses_m)} ({int(np.count_nonzero(op.unsafe))} closer than the margin)")]
    if op.repair is not None:
        rp = op.repair
        rows.append(("Q-learning repair", f"{rp.n_accepted}/{len(rp.segments)} accepted, {len(rp.segments_after)} "
                                          f"left, {rp.time_s * 1e3:.1f} ms"))
    poses = np.asarray(op.poses_m, np.float64)
    nodes = poses[op.unsafe, :2] if op.unsafe.any() else np.zeros((0, 2))
    return PlanOutcome(
        **base, elapsed_s=time.perf_counter() - t0, result=out, raw_path_m=np.asarray(out.path_m),
        smoothed_m=None if report.curve_m is None else np.asarray(report.curve_m, np.float64),
        export_path_m=poses[:, :2].copy(), final_yaw_rad=poses[:, 2].copy(), unsafe_nodes_m=nodes,
        extra_rows=tuple(rows), robot=robot, safety=info, final_metrics=report.metrics,
        footprint_path_m=poses[:, :2].copy(), footprint_clearance_m=np.asarray(op.clearance_m, np.float64),
        footprint_poses_m=poses)


def _pipeline_outcome(base: dict, pr: Any, t0: float, model: SafetyModel, unsafe_cells: np.ndarray) -> PlanOutcome:
    """Package a ``core.safety.pipeline.PipelineResult``: A* stage, unsafe segments (on the A*
    path), accepted Q-learning repairs, B-spline curve and per-stage figures."""
    g: GridMap = base["grid"]
    astar = getattr(pr, "plan", None)
    if not isinstance(astar, PlanResult):
        return PlanOutcome(**base, elapsed_s=time.perf_counter() - t0, pipeline=pr, error="the pipeline returned no A* result")
    raw = np.asarray(astar.path_m)
    raw_cells = np.asarray(astar.path_cells)
    reps: list[np.ndarray] = []
    rep = getattr(pr, "repair", None)
    # Repairs run in rounds: a later round may replace an earlier accepted route, so draw only the
    # accepted routes that are still part of the final path.
    final_cells = {tuple(c) for c in np.asarray(getattr(pr, "final_path_cells", np.zeros((0, 2))), dtype=np.int64).tolist()}
    for r in getattr(rep, "repairs", ()) or ():
        new_cells = np.asarray(r.new_cells)
        if getattr(r, "accepted", False) and len(new_cells) >= 2 and all(tuple(c) in final_cells for c in new_cells.astype(np.int64).tolist()):
            reps.append(g.cell_to_grid_m(new_cells.astype(np.float64)))
    smoothed = getattr(pr, "smoothed_m", None)
    if smoothed is not None:
        smoothed = np.asarray(smoothed, dtype=np.float64).reshape(-1, 2)
    final = np.asarray(pr.path_m, dtype=np.float64).reshape(-1, 2)
    nodes, _ = _drawn_unsafe(g, unsafe_cells, ())
    segs: list[np.ndarray] = []
    for sg in getattr(pr, "segments", ()) or ():
        i0, i1 = int(sg.sub_start_index), int(sg.sub_goal_index)
        segs.append(g.cell_to_grid_m(raw_cells[i0 : i1 + 1].astype(np.float64)))
    rows: list[tuple[str, str]] = [("Pipeline mode", str(getattr(pr, "mode", "")))]
    for st in getattr(pr, "stages", ()) or ():
        fg = st.figures
        if isinstance(fg, AStarFigures):
            rows.append(("A* stage", f"{fg.planner}, {st.time_s * 1e3:.1f} ms"))
        elif isinstance(fg, SegmentFigures):
            rel = "<" if model.strict else "<="
            rows.append(("Unsafe segments", f"{fg.n_segments} ({fg.segment_unsafe_nodes} nodes at {rel} {fg.threshold_m:.2f} m)"))
        elif isinstance(fg, QLearningFigures):
            rows.append(("Q-learning repair", f"{fg.n_accepted}/{fg.n_segments} accepted, {fg.segments_after} left, "
                                              f"{st.time_s * 1e3:.1f} ms"))
        elif isinstance(fg, BSplineFigures):
            mc = fg.min_clearance_m_curve
            rows.append(("B-spline", f"{fg.length_m_curve:.2f} m, {st.time_s * 1e3:.1f} ms"))
            if mc is not None and math.isfinite(mc):
                bound, poly = fg.bound_m, fg.polyline_min_clearance_m
                if fg.meets_bound:
                    note = f"bound {bound:.2f} m met"
                elif poly is not None and mc >= poly - 1e-6:
                    # The grid path itself is closer than radius + margin: the curve keeps its clearance.
                    note = f"bound {bound:.2f} m; the cell path itself keeps only {poly:.2f} m"
                else:
                    note = f"bound {bound:.2f} m NOT met"
                rows.append(("Curve min clearance", f"{mc:.2f} m ({note})"))
            k = fg.max_curvature_1pm
            if k is not None and math.isfinite(k):
                rows.append(("Curve max curvature", f"{k:.2f} 1/m"))
    fm = getattr(pr, "metrics", None)
    if fm is not None and pr.success:
        rows.append(("Final cell path", f"{fm.length_m:.2f} m, {fm.path_nodes} nodes, {fm.unsafe_nodes} unsafe"))
    err = ""
    if not pr.success and astar.success:
        err = str(pr.reason or "pipeline failed")
    extra: dict[str, Any] = dict(robot=model.robot, safety=dict(getattr(pr, "safety", {}) or {}))
    if pr.success:
        extra = _safety_outcome(model, pr.final_path_cells, smoothed, extra["safety"])
    return PlanOutcome(
        **base, elapsed_s=time.perf_counter() - t0, result=astar, pipeline=pr, error=err,
        raw_path_m=raw, repaired_segments_m=tuple(reps), smoothed_m=smoothed, export_path_m=final,
        unsafe_nodes_m=nodes, unsafe_segments_m=tuple(segs), extra_rows=tuple(rows), **extra,
    )


def _profile_text(outcome: PlanOutcome) -> str:
    sf, r = outcome.safety, outcome.robot
    prof = sf.get("profile", "robot")
    unk = sf.get("unknown", "obstacle")
    if prof == "robot" and r is not None and r.footprint is not None:
        txt = f"robot ({r.describe_footprint()}, unsafe below {r.margin_m:.2f} m)"
    elif prof == "robot" and r is not None:
        txt = f"robot (radius {r.radius_m:.2f} m + margin {r.margin_m:.2f} m)"
    else:
        txt = "paper (the paper's grid-cell definitions)"
    return txt + ("; unknown read as free" if unk == "free" else "")


def metrics_rows(outcome: PlanOutcome) -> list[tuple[str, str]]:
    """(label, value with unit) rows for the metrics table: how safe first, in metres (profile,
    exact min clearance of the cell path, of the smoothed curve, footprint clear, unsafe nodes),
    then the search figures and the stages."""
    rows: list[tuple[str, str]] = [("Planner", outcome.label)]
    if not outcome.success:
        rows.append(("Result", f"no path: {outcome.reason}"))
    sf = outcome.safety
    if sf:
        rows.append(("Safety profile", _profile_text(outcome)))
    fm = outcome.final_metrics
    if outcome.success and fm is not None:
        mc = fm.min_clearance_m
        what = "footprint" if len(outcome.footprint_poses_m) else "cell path"
        rows.append((f"Min clearance, {what}", "none near" if not math.isfinite(mc) else f"{mc:.2f} m (exact)"))
        sm = sf.get("smoothed_min_clearance_m")
        if sm is not None:
            rows.append(("Min clearance, smoothed", "none near" if not math.isfinite(sm) else f"{sm:.2f} m (exact)"))
        fc = sf.get("footprint_clear")
        if fc is not None:
            along = "smoothed curve" if sm is not None else ("poses" if len(outcome.footprint_poses_m) else "cell path")
            rows.append(("Footprint clear", f"yes (swept along the {along})" if fc else f"NO: the robot touches a wall along the {along}"))
        thr = sf.get("unsafe_threshold_m")
        rel = "<" if "<=" not in str(sf.get("unsafe_rule", "<")) else "<="
        rows.append(("Unsafe nodes", f"{fm.unsafe_nodes}" + (f" (clearance {rel} {thr:.2f} m)" if thr is not None else "")))
    r = outcome.result
    if r is not None and r.success:
        m = r.metrics
        pipe = outcome.pipeline is not None
        pre = "A* " if pipe else ""
        rows += [
            (f"{pre}path length", f"{m.length_m:.2f} m ({m.length_cells:.1f} cells)"),
            (f"{pre}path nodes", f"{m.path_nodes}"),
            ("Expanded nodes", f"{m.expanded}"),
            ("Search time", f"{m.time_s * 1e3:.1f} ms"),
        ]
        if pipe:
            rows += [
                ("A* unsafe nodes", f"{m.unsafe_nodes}"),
                ("A* min clearance", "none near" if not math.isfinite(m.min_clearance_m) else f"{m.min_clearance_m:.2f} m"),
            ]
        rows.append((f"{pre}mean / max turn", f"{m.mean_turn_deg:.1f} / {m.max_turn_deg:.1f} deg"))
    rows = [(k[0].upper() + k[1:], v) for k, v in rows]
    rows += list(outcome.extra_rows)
    rows.append(("Total time", f"{outcome.elapsed_s * 1e3:.1f} ms"))
    return rows


# ------------------------------------------------------------------------------------ worker
def _warm_up() -> None:
    """Compile or cache-load the kernels of the pipeline (:func:`core.warmup.warmup`, the one
    warm-up path; adaptive and traditional A*, Q-learning, the B-spline, for the default robot: the
    studio's first plan) so they exist before a fork. Not every planner's: on a fresh install that
    would compile the heading-aware lattice and the rest before the first child could fork (most of
    the first plan's wait). A child that needs another kernel loads it from the cache, which the
    studio's background warm-up (:func:`studio.commands.studio._warm_in_background`) fills."""
    from spraypath.core.warmup import warmup

    warmup("pipeline")


def _die_with_parent() -> None:  # pragma: no cover - runs in a child process
    """In a planning child: exit as soon as the studio process is gone.

    Two guards: on Linux the kernel sends SIGKILL when the child's parent (the forkserver, which
    itself exits when the studio does) dies, even while compiled code holds the GIL; and a thread
    waits on multiprocessing's parent sentinel (closed when the studio dies) and exits."""
    import os
    import signal
    import sys

    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG
        except Exception:
            pass
    parent = mp.parent_process()
    if parent is None:
        return
    sentinel = parent.sentinel

    def watch() -> None:
        from multiprocessing.connection import wait

        try:
            wait([sentinel])
        except Exception:
            pass
        os._exit(3)

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


def _send_outcome(conn, req: PlanRequest, target: Callable[..., Any] | None = None) -> None:  # pragma: no cover
    """Run ``req`` in this child and send its progress and result on ``conn``. The outcome goes
    without its map (the parent holds that very map and puts it back: half the bytes)."""

    def progress(fraction: float, stage: str) -> None:  # to the parent, which shows it
        conn.send(("progress", (float(fraction), str(stage))))

    try:
        out = target(req) if target is not None else run_plan(req, progress)
        if isinstance(out, PlanOutcome):
            out = dataclasses.replace(out, grid=None)  # type: ignore[arg-type]  # the parent puts its map back
        conn.send(("ok", out))
    except BaseException as exc:
        try:
            conn.send(("err", f"{type(exc).__name__}: {exc}"))
        except Exception:
            pass


def _child_main(conn, req: PlanRequest, target: Callable[..., Any] | None = None, *, guard: bool = True) -> None:  # pragma: no cover
    if guard:
        _die_with_parent()
    try:
        _send_outcome(conn, req, target)
    finally:
        conn.close()


def _spare_main(requests, conn) -> None:  # pragma: no cover - a spare planning child
    """A planning child forked ahead of time (:func:`refill_spare`): guarded like every child,
    it waits for a request on ``requests`` and runs it as :func:`_child_main` would; then it waits
    for the next one (the worker hands a child that delivered back as the spare, so a toggle pays
    neither a fork nor a cold child). It exits when ``requests`` is closed, and like every planning
    child it is killed, not asked, when its run is cancelled."""
    _die_with_parent()
    try:
        while True:
            try:
                req = requests.recv()
            except (EOFError, OSError):
                return
            if not isinstance(req, PlanRequest):
                return
            _send_outcome(conn, req)
    finally:
        requests.close()
        conn.close()


def _context() -> Any:
    """forkserver where the platform has it, else spawn; never plain fork.

    A forked child inherits every file descriptor of the studio: the listening socket (so a
    killed studio's orphan kept the port and the restarted studio moved to port+1, a new origin
    that lost every tab's session) and the read end of its own result pipe (so it blocked for
    ever writing a result nobody would read). The forkserver is a clean process started with
    only its own pipes; it preloads :mod:`studio.plan_service` and compiles the kernels once
    (``_warm_up``), then forks each planning child from that state."""
    if "forkserver" in mp.get_all_start_methods():
        ctx = mp.get_context("forkserver")
        ctx.set_forkserver_preload(["spraypath.studio._plan_child"])
        return ctx
    return mp.get_context("spawn")


def prestart_children() -> None:
    """Start the planning forkserver now (it imports the planners and loads their kernels, a second
    or two), so the first Plan does not wait for it. Nothing to do without a forkserver."""
    ctx = _context()
    if ctx.get_start_method() == "forkserver":
        from multiprocessing import forkserver

        forkserver.ensure_running()
    refill_spare_async()


_spare_lock = threading.Lock()
_spare: tuple[Any, Any, Any] | None = None
"""One idle planning child, forked ahead of time: (process, request sender, result receiver)."""


def _close_spare(sp: tuple[Any, Any, Any]) -> None:
    proc, requests, results = sp
    for c in (requests, results):
        try:
            c.close()
        except OSError:
            pass
    if proc.is_alive():
        proc.terminate()
    proc.join(1.0)


def refill_spare() -> None:
    """Fork the spare planning child if there is none, so the next request only crosses a pipe
    (the fork, the child's start-up and its guards are paid before the click, not after it). A
    spare is a planning child like any other: killed with the computation it runs, it exits with
    the studio, and it has only its own two pipes."""
    global _spare
    with _spare_lock:
        if _spare is not None and _spare[0].is_alive():
            return
    ctx = _context()
    req_r, req_w = ctx.Pipe(duplex=False)
    res_r, res_w = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_spare_main, args=(req_r, res_w), daemon=True, name="spraypath-plan")
    proc.start()
    req_r.close()
    res_w.close()
    new = (proc, req_w, res_r)
    with _spare_lock:
        old, _spare = _spare, new
    if old is not None:
        _close_spare(old)


def refill_spare_async() -> None:
    """:func:`refill_spare` on a short-lived thread (off the planning and event threads)."""
    threading.Thread(target=refill_spare, name="plan-spare", daemon=True).start()


def _take_spare(req: PlanRequest) -> tuple[Any, Any, Any] | None:
    """Hand ``req`` to the spare child; ``(process, result connection, request connection)``,
    None if there is no live spare."""
    global _spare
    with _spare_lock:
        sp, _spare = _spare, None
    if sp is None:
        return None
    proc, requests, results = sp
    try:
        if not proc.is_alive():
            raise BrokenPipeError
        requests.send(req)
    except (OSError, ValueError):
        _close_spare(sp)
        return None
    return proc, results, requests


def _give_back(proc: Any, results: Any, requests: Any) -> bool:
    """Make a child that has just delivered its result the spare again (it waits for the next
    request, with every kernel it ran already loaded; a colder spare forked meanwhile is ended);
    False (the caller ends it) if it is gone or something is left in its pipe."""
    global _spare
    if not proc.is_alive() or results.poll(0):
        return False
    with _spare_lock:
        old, _spare = _spare, (proc, requests, results)
    if old is not None:  # off the worker's path: the plan is delivered first
        threading.Thread(target=_close_spare, args=(old,), name="plan-spare-close", daemon=True).start()
    return True


def start_child(req: PlanRequest, target: Callable[[PlanRequest], Any] | None = None) -> tuple[Any, Any]:
    """Start a planning child for ``req`` (``target(req)`` instead of :func:`run_plan`, for
    tests; it must be importable). Returns ``(process, connection to read the result from)``.
    A plain request goes to the spare child when there is one (:func:`refill_spare`)."""
    if target is None:
        got = _take_spare(req)
        if got is not None:
            proc, results, requests = got
            # the spare waits for another request after this one: the caller either hands it back
            # (:func:`_give_back`, with this connection) or ends it
            proc.spraypath_requests = requests
            return proc, results
    ctx = _context()
    parent, child = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_child_main, args=(child, req, target), daemon=True, name="spraypath-plan")
    proc.start()
    child.close()
    return proc, parent


class PlanWorker:
    """One planning thread per session: ``submit`` a request, newest wins; ``cancel`` stops it.

    ``session`` needs ``emit(event, **payload)`` and ``set_plan(outcome)`` (a
    :class:`studio.session.Session`). Results of superseded or cancelled runs are dropped.
    """

    def __init__(self, session: Any, *, process_threshold_cells: int = 1_000_000, tick_s: float = 0.25) -> None:
        self.session = session
        self.process_threshold_cells = int(process_threshold_cells)
        self.tick_s = tick_s
        self._cv = threading.Condition()
        self._pending: tuple[int, PlanRequest] | None = None
        self._running: int | None = None
        self._cancelled: set[int] = set()
        self._next = 1
        self._stop = False
        self._proc: Any = None
        self.last_outcome: PlanOutcome | None = None
        self._thread = threading.Thread(target=self._loop, name=f"plan-{getattr(session, 'id', '?')}", daemon=True)
        self._thread.start()

    @property
    def busy(self) -> bool:
        with self._cv:
            return self._pending is not None or self._running is not None

    def submit(self, req: PlanRequest) -> int:
        """Queue ``req``; a queued request is replaced, a running one cancelled."""
        with self._cv:
            job = self._next
            self._next += 1
            if self._pending is not None:
                self._cancelled.add(self._pending[0])
            if self._running is not None:
                self._cancelled.add(self._running)
                self._kill_child()
            self._pending = (job, req)
            self._cv.notify_all()
        return job

    def cancel(self) -> bool:
        """Cancel the queued and the running request; True if there was one."""
        with self._cv:
            had = self._pending is not None or self._running is not None
            if self._pending is not None:
                self._cancelled.add(self._pending[0])
                self._pending = None
            if self._running is not None:
                self._cancelled.add(self._running)
                self._kill_child()
            self._cv.notify_all()
        if had:
            self.session.emit("plan_status", status="cancelled", message="Planning cancelled", progress=None)
        return had

    def wait_idle(self, timeout: float = 30.0) -> bool:
        """Block until nothing is queued or running (for tests and scripts)."""
        end = time.monotonic() + timeout
        with self._cv:
            while self._pending is not None or self._running is not None:
                left = end - time.monotonic()
                if left <= 0:
                    return False
                self._cv.wait(left)
        return True

    def stop(self) -> None:
        with self._cv:
            self._stop = True
            self._kill_child()
            self._cv.notify_all()

    def _kill_child(self) -> None:
        """SIGTERM the running child (its default action: it dies at once, inside a compiled
        kernel too); :meth:`_execute` follows up with SIGKILL if it is still there."""
        p = self._proc
        if p is not None and p.is_alive():
            p.terminate()

    def _loop(self) -> None:
        while True:
            with self._cv:
                while self._pending is None and not self._stop:
                    self._cv.wait()
                if self._stop:
                    return
                job, req = self._pending  # type: ignore[misc]
                self._pending = None
                self._running = job
            try:
                outcome = self._execute(job, req)
            except Exception as exc:  # never let the worker die
                traceback.print_exc()
                outcome = PlanOutcome(req.planner, req.planner, req.grid, req.start, req.goal, 0.0, error=f"{type(exc).__name__}: {exc}")
            with self._cv:
                cancelled = job in self._cancelled
                self._cancelled.discard(job)
                self._running = None
                self._cv.notify_all()
            if cancelled or outcome is None:
                self._refill(req)
                continue
            self.last_outcome = outcome
            self.session.set_plan(outcome)
            if outcome.success:
                msg = f"{outcome.label}: {outcome.elapsed_s * 1e3:.0f} ms"
                self.session.emit("plan_status", status="done", message=msg, progress=1.0)
            else:
                self.session.emit("plan_status", status="failed", message=outcome.reason, progress=None)
            self._refill(req)

    def _refill(self, req: PlanRequest) -> None:
        """After a run in a child (delivered, failed or killed): fork the next one's spare."""
        if req.grid.width * req.grid.height >= self.process_threshold_cells:
            refill_spare_async()

    def _is_cancelled(self, job: int) -> bool:
        with self._cv:
            return self._is_cancelled_locked(job)

    def _is_cancelled_locked(self, job: int) -> bool:
        return job in self._cancelled or self._stop

    def _execute(self, job: int, req: PlanRequest) -> PlanOutcome | None:
        cells = req.grid.width * req.grid.height
        self.session.emit("plan_status", status="running", message=f"Planning ({req.planner})...", progress=None)
        if cells < self.process_threshold_cells:
            box: dict[str, PlanOutcome] = {}
            t = threading.Thread(target=lambda: box.setdefault("out", run_plan(req)), daemon=True)
            t0 = time.perf_counter()
            t.start()
            while t.is_alive():
                t.join(self.tick_s)
                if self._is_cancelled(job):
                    return None  # the thread finishes on its own; its result is dropped
                if t.is_alive():
                    self._tick(req, t0)
            return box.get("out")
        t0 = time.perf_counter()
        proc, parent = start_child(req)
        with self._cv:
            self._proc = proc
            if self._is_cancelled_locked(job):
                self._kill_child()
        stage: tuple[float, str] | None = None
        delivered = False
        try:
            while True:
                if self._is_cancelled(job):
                    return None
                # the result, or the child's death, ends the wait at once (no fixed tick)
                if wait([parent, proc.sentinel], self.tick_s) and parent.poll(0):
                    try:
                        kind, payload = parent.recv()
                    except EOFError:
                        return None if self._is_cancelled(job) else PlanOutcome(
                            req.planner, req.planner, req.grid, req.start, req.goal, time.perf_counter() - t0,
                            error="the planning process ended without a result")
                    if kind == "progress":
                        stage = payload
                        self._tick(req, t0, stage)
                        continue
                    if self._is_cancelled(job):
                        return None
                    if kind == "ok":
                        delivered = True
                        # the child's copy of the map is this map: give the outcome the session's own
                        # object, as a plan made on a thread has (panels compare them by identity)
                        return dataclasses.replace(payload, grid=req.grid) if isinstance(payload, PlanOutcome) else payload
                    return PlanOutcome(req.planner, req.planner, req.grid, req.start, req.goal, time.perf_counter() - t0, error=payload)
                if not proc.is_alive() and not parent.poll(0):
                    return None if self._is_cancelled(job) else PlanOutcome(
                        req.planner, req.planner, req.grid, req.start, req.goal, time.perf_counter() - t0,
                        error=f"the planning process died (exit code {proc.exitcode})")
                self._tick(req, t0, stage)
        finally:
            with self._cv:
                self._proc = None
                reuse = delivered and not self._is_cancelled_locked(job)
            requests = getattr(proc, "spraypath_requests", None)
            # the child that delivered waits for the next request as the spare; any other is ended
            if not (reuse and requests is not None and _give_back(proc, parent, requests)):
                if requests is not None:
                    requests.close()
                if proc.is_alive():
                    proc.terminate()
                proc.join(1.0)
                if proc.is_alive():  # it ignored SIGTERM: it must not go on computing
                    proc.kill()
                    proc.join(1.0)
                parent.close()

    def _tick(self, req: PlanRequest, t0: float, stage: tuple[float, str] | None = None) -> None:
        dt = time.perf_counter() - t0
        if stage is None:
            self.session.emit("plan_status", status="running", message=f"Planning ({req.planner})... {dt:.1f} s", progress=None)
        else:
            self.session.emit("plan_status", status="running", message=f"Planning ({req.planner}): {stage[1]}... {dt:.1f} s",
                              progress=stage[0])
