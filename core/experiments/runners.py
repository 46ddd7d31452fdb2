"""The paper's experiments as sweeps: Table 4 (map sizes), Table 5 (obstacle rates), the pipeline ablations.

Each experiment is an :class:`ExperimentDef` (defaults from the paper) and a runner that turns one
:class:`~core.experiments.sweep.Task` (one seeded map) into records, one per variant:

* ``table4`` (Sec 3.2.1): 30, 50, 100, 200 cells at 10% obstacles, the paper's start/goal pairs,
  seeds 1..10 (MATLAB ``rng(1)``-``rng(10)``), traditional vs adaptive A*.
* ``table5`` (Sec 3.2.1.1): the 50x50 map, (3,3)->(48,45), at 0, 5, 10, 15, 20% obstacles.
* ``pipeline`` (Sec 2, 4.3-4.4): the fused pipeline and its ablations on the Table 4 maps of 30 and
  50 cells: A* only (traditional, adaptive), + Q-learning, + B-spline, and DWA tracking past one
  moving and one unknown static obstacle (adaptive A* + DWA, full pipeline + DWA; Fig 13).

**Disconnected maps** (decision, docs/paper-notes.md "Sec 3 experiments"): a map whose start and
goal are not connected (4-connected free cells, which is exactly connectivity for 8-connected moves
without corner cutting, so every planner has a path) is redrawn with seed ``seed + 1000 * k`` for
k = 1, 2, ... (at most :data:`MAX_REDRAWS`); records carry ``map_seed`` and ``redraws``. A planner
that still finds no path on an accepted map is a counted failure (``success=False``), and means
are taken over the maps where every variant succeeded.

**Ablations** (Table 4/5, measured explanations): beside ``adaptive`` every run also plans with
one of its terms off (:data:`ABLATIONS`: C(n), the stage weight, the Eq 7 filter, adaptive
connectivity replaced by fixed 8 or fixed 16) and with each Eq 7 mode (:data:`EQ7_VARIANTS`),
all on the same map, so the report's explanations come from numbers of the same command. The
option ``eq7`` (CLI ``--eq7``) sets the mode of ``adaptive`` and of every ablation.

**Traditional A*** runs with ``corner_cutting=True`` by default: the paper's Fig 7 shows its
baseline grazing obstacle vertices, and its 200x200 lengths fit corner-cutting optima. The option
``corner_cutting`` (CLI ``--no-corner-cutting``) switches it off.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from .sweep import Record, Task

__all__ = [
    "ABLATIONS",
    "EQ7_VARIANTS",
    "PAPER_Q",
    "ExperimentDef",
    "EXPERIMENTS",
    "PIPELINE_VARIANTS",
    "MAX_REDRAWS",
    "REDRAW_STRIDE",
    "build_tasks",
    "draw_map",
    "start_goal_for",
    "apply_overrides",
    "validate_task",
    "turn_nodes",
    "TRACKING_VARIANTS",
]

MAX_REDRAWS = 50
"""How many times a disconnected map is redrawn before the task is reported as a failure."""
REDRAW_STRIDE = 1000
"""Redraw k of seed s uses map seed ``s + REDRAW_STRIDE * k``."""
TIME_REPEATS = 3
"""Table 4/5 searches are run this many times per map; the fastest time is recorded."""


@dataclass(frozen=True)
class ExperimentDef:
    """An experiment's defaults (the paper's) and where they come from."""

    name: str
    title: str
    source: str
    sizes: tuple[int, ...]
    densities: tuple[float, ...]
    seeds: tuple[int, ...]
    variants: tuple[str, ...]
    options: tuple[tuple[str, Any], ...] = ()


PIPELINE_VARIANTS = (
    "traditional",
    "traditional+bspline",
    "adaptive",
    "adaptive+q",
    "full",
    "adaptive+q:paper",
    "full:paper",
    "adaptive+dwa",
    "full+dwa",
)
"""Pipeline ablations: A* only (traditional, adaptive), + Q-learning, + B-spline (``full`` =
adaptive + Q + B-spline), the same with the paper's own Q-learning (``:paper``, :data:`PAPER_Q`),
+ DWA tracking (Sec 4.4, Fig 13: adaptive A* + DWA, and the full pipeline + DWA) past one moving
and one unknown static obstacle placed from the map seed."""

PAPER_Q = {"clearance_weight": 0.0, "repair_rounds": 1, "q_init": "zero"}
"""The paper's own Q-learning (variants ``*:paper``): Eq 14 with only the sign fix, i.e. no
clearance term, one repair round (each unsafe segment re-planned once), zero initial Q-table."""

ABLATIONS: dict[str, dict[str, Any]] = {
    "adaptive:no-heading": {"heading_penalty": False},
    "adaptive:no-stage": {"stage_weight": False},
    "adaptive:no-eq7": {"safety_filter": False},
    "adaptive:fixed8": {"adaptive_connectivity": False, "fixed_connectivity": 8},
    "adaptive:fixed16": {"adaptive_connectivity": False, "fixed_connectivity": 16},
}
"""Adaptive A* with one term switched off (C(n) of Eq 6, the stage weight of Eq 3-5, the Eq 7
filter, adaptive connectivity of Fig 5-6 replaced by a fixed 8 or 16 neighbourhood)."""

EQ7_VARIANTS: dict[str, dict[str, Any]] = {
    "adaptive:strict": {"eq7": "strict"},
    "adaptive:inclusive": {"eq7": "inclusive"},
}
"""Adaptive A* in each Eq 7 mode, whatever ``--eq7`` says (the report's sensitivity table)."""

ASTAR_VARIANTS = ("traditional", "adaptive", *ABLATIONS, *EQ7_VARIANTS)
"""Table 4/5 variants: the paper's two planners, then the ablations and the Eq 7 modes."""

EXPERIMENTS: dict[str, ExperimentDef] = {
    "table4": ExperimentDef(
        "table4",
        "Traditional vs adaptive A* on maps of different sizes",
        "Sec 3.2.1, Table 4",
        sizes=(30, 50, 100, 200),
        densities=(0.10,),
        seeds=tuple(range(1, 11)),
        variants=ASTAR_VARIANTS,
        options=(("corner_cutting", True), ("time_repeats", TIME_REPEATS)),
    ),
    "table5": ExperimentDef(
        "table5",
        "Traditional vs adaptive A* on the 50x50 map at different obstacle rates",
        "Sec 3.2.1.1, Table 5",
        sizes=(50,),
        densities=(0.0, 0.05, 0.10, 0.15, 0.20),
        seeds=tuple(range(1, 11)),
        variants=ASTAR_VARIANTS,
        options=(("corner_cutting", True), ("time_repeats", TIME_REPEATS)),
    ),
    "pipeline": ExperimentDef(
        "pipeline",
        "The fused pipeline and its ablations",
        "Sec 2 (Fig 1), Sec 4.3-4.4",
        sizes=(30, 50),
        densities=(0.10,),
        seeds=tuple(range(1, 11)),
        variants=PIPELINE_VARIANTS,
        options=(("corner_cutting", True),),
    ),
}
"""The built-in experiments with the paper's defaults."""


def start_goal_for(size: int) -> tuple[tuple[int, int], tuple[int, int]]:
    """Our start and goal cells for a ``size x size`` map: the paper's pairs via ``paper_start_goal``."""
    from ..generators import paper_start_goal

    s, g = paper_start_goal(size)
    return (int(s[0]), int(s[1])), (int(g[0]), int(g[1]))


def build_tasks(
    name: str,
    *,
    sizes: Sequence[int] | None = None,
    densities: Sequence[float] | None = None,
    seeds: Sequence[int] | None = None,
    variants: Sequence[str] | None = None,
    options: Sequence[tuple[str, Any]] | dict[str, Any] | None = None,
) -> list[Task]:
    """One task per (size, density, seed) of experiment ``name``; ``None`` keeps the paper's default."""
    if name not in EXPERIMENTS:
        raise ValueError(f"unknown experiment {name!r}; choose from {', '.join(EXPERIMENTS)}")
    d = EXPERIMENTS[name]
    opts = dict(d.options)
    opts.update(dict(options.items() if isinstance(options, dict) else (options or ())))
    tasks = []
    for size in sizes or d.sizes:
        for density in d.densities if densities is None else densities:
            for seed in d.seeds if seeds is None else seeds:
                tasks.append(
                    Task(
                        experiment=name,
                        size=int(size),
                        density=float(density),
                        seed=int(seed),
                        variants=tuple(variants or d.variants),
                        options=tuple(sorted(opts.items())),
                        runner=RUNNERS[name],
                        warm=WARM[name],
                    )
                )
    return tasks


# ------------------------------------------------------------------------------------- maps
def _connected(occupancy: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> bool:
    """Start and goal in one 4-connected free component (= 8-connected without corner cutting)."""
    from scipy import ndimage

    if occupancy[start[1], start[0]] or occupancy[goal[1], goal[0]]:
        return False
    labels, _ = ndimage.label(~occupancy)
    return bool(labels[start[1], start[0]] == labels[goal[1], goal[0]])


def draw_map(size: int, density: float, seed: int, start: tuple[int, int], goal: tuple[int, int]):
    """``(grid, map_seed, redraws)``: the seeded random map, redrawn until start and goal connect.

    Returns ``(None, last_seed, MAX_REDRAWS + 1)`` when no connected map was found.
    """
    from ..generators import random_map

    for k in range(MAX_REDRAWS + 1):
        map_seed = seed + REDRAW_STRIDE * k
        grid = random_map(size, density, seed=map_seed, keep_free=(start, goal))
        if _connected(grid.occupancy, start, goal):
            grid.clearance_cells  # noqa: B018 - computed (and cached) once here, outside every timed stage
            return grid, map_seed, k
    return None, map_seed, MAX_REDRAWS + 1


def apply_overrides(obj: Any, overrides: dict[str, Any]) -> Any:
    """``obj`` (a frozen dataclass) with dotted-name fields replaced: ``{"q.alpha": 0.2}``.

    Unknown names raise ValueError listing the fields that exist.
    """
    if not overrides:
        return obj
    direct: dict[str, Any] = {}
    nested: dict[str, dict[str, Any]] = {}
    for k, v in overrides.items():
        head, _, rest = k.partition(".")
        if rest:
            nested.setdefault(head, {})[rest] = v
        else:
            direct[head] = v
    names = {f.name for f in dataclasses.fields(obj)}
    for k in list(direct) + list(nested):
        if k not in names:
            raise ValueError(f"{type(obj).__name__} has no field {k!r}; fields: {', '.join(sorted(names))}")
    for k, sub in nested.items():
        direct[k] = apply_overrides(getattr(obj, k), sub)
    for k, v in list(direct.items()):
        cur = getattr(obj, k)
        if isinstance(cur, bool) and not isinstance(v, bool):
            raise ValueError(f"{type(obj).__name__}.{k} must be true or false, got {v!r}")
        if isinstance(cur, float) and isinstance(v, int) and not isinstance(v, bool):
            direct[k] = float(v)
    return dataclasses.replace(obj, **direct)


def _base_record(task: Task, start, goal, map_seed: int, redraws: int, grid) -> Record:
    return {
        "experiment": task.experiment,
        "params": str(task.option("params_label", "")),
        "size": task.size,
        "density": task.density,
        "seed": task.seed,
        "map_seed": map_seed,
        "redraws": redraws,
        "obstacle_fraction": None if grid is None else round(float(grid.obstacle_fraction), 6),
        "start_x": start[0],
        "start_y": start[1],
        "goal_x": goal[0],
        "goal_y": goal[1],
    }


def _finite(v: Any) -> Any:
    if isinstance(v, (np.floating, np.integer, np.bool_)):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def _metric_fields(m: Any, prefix: str = "") -> Record:
    """Flatten a PlanMetrics-like dataclass (or dict) into ``prefix + name`` scalar fields."""
    d = dataclasses.asdict(m) if dataclasses.is_dataclass(m) and not isinstance(m, type) else dict(m)
    return {prefix + k: _finite(v) for k, v in d.items() if isinstance(v, (int, float, bool, np.number, type(None)))}


def _task_start_goal(task: Task):
    if task.start is not None and task.goal is not None:
        return task.start, task.goal
    return start_goal_for(task.size)


def _overrides_for(task: Task, variant_key: str) -> dict[str, Any]:
    """Options ``<variant_key>.<field>`` as a field->value dict (the ``--param`` CLI option)."""
    pre = variant_key + "."
    return {k[len(pre):]: v for k, v in task.options if k.startswith(pre)}


def validate_task(task: Task) -> None:
    """Build every parameter object ``task`` would use, so bad options fail before a sweep starts."""
    if task.experiment in ("table4", "table5"):
        from ..planners import PLANNERS

        for v in task.variants:
            if v not in PLANNERS and v not in ABLATIONS and v not in EQ7_VARIANTS:
                raise ValueError(f"unknown planner {v!r}; choose from {', '.join([*PLANNERS, *ABLATIONS, *EQ7_VARIANTS])}")
            _planner_params(task, v)
    elif task.experiment == "pipeline":
        for v in task.variants:
            if v in TRACKING_VARIANTS:
                _tracking_kwargs(task)
            elif v.endswith("+dwa"):
                raise ValueError(f"unknown tracking variant {v!r}; choose from {', '.join(TRACKING_VARIANTS)}")
            else:
                _pipeline_params(task, v)


# ---------------------------------------------------------------------------- A* runner (T4, T5)
def _planner_params(task: Task, planner: str):
    """The parameter object for ``planner`` on this task, or None for the planner's defaults."""
    from .. import planners as P

    if planner in ABLATIONS or planner in EQ7_VARIANTS:
        base = _planner_params(task, "adaptive")
        return dataclasses.replace(base, **{**ABLATIONS, **EQ7_VARIANTS}[planner])
    over = _overrides_for(task, planner)
    if planner == "traditional":
        base = P.AStarParams(corner_cutting=bool(task.option("corner_cutting", True)))
        return apply_overrides(base, over)
    if planner == "adaptive":
        return apply_overrides(_adaptive_base(task), over)
    if over:
        raise ValueError(f"--param {planner}.*: only traditional and adaptive take parameters here")
    return None


def _adaptive_base(task: Task):
    """AdaptiveAStarParams with the task's Eq 7 mode (option ``eq7``; default the params' own)."""
    from .. import planners as P

    mode = task.option("eq7", None)
    if mode is None:
        return P.AdaptiveAStarParams()
    return P.AdaptiveAStarParams(eq7=str(mode))  # type: ignore[arg-type]  # the params class checks the value


def knight_steps(path_cells: np.ndarray) -> int:
    """Steps of a path that are knight moves (``(±1, ±2)`` / ``(±2, ±1)``)."""
    p = np.asarray(path_cells, dtype=np.int64).reshape(-1, 2)
    if len(p) < 2:
        return 0
    d = np.abs(np.diff(p, axis=0))
    return int(np.count_nonzero(d.sum(axis=1) == 3))


def run_astar_map(task: Task) -> list[Record]:
    """Table 4 / Table 5 runner: each planner of ``task.variants`` on the task's seeded map, through
    the front door (:func:`core.api.plan`) in the paper's safety profile (its grid cells)."""
    from ..api import Problem, plan
    from ..safety.pipeline import PipelineParams
    from ..safety.profile import SafetyParams

    paper = SafetyParams(profile="paper")

    def search(grid, name: str, params):
        if params is None:
            stages = PipelineParams()
        else:
            stages = PipelineParams(adaptive=params) if name == "adaptive" else PipelineParams(traditional=params)
        return plan(Problem(grid, start, goal, planner=name, safety=paper, params=stages)).search

    start, goal = _task_start_goal(task)
    grid, map_seed, redraws = draw_map(task.size, task.density, task.seed, start, goal)
    base = _base_record(task, start, goal, map_seed, redraws, grid)
    out = []
    for v in task.variants:
        rec = dict(base, variant=v)
        if grid is None:
            rec.update(success=False, reason=f"no connected map in {MAX_REDRAWS} redraws")
        else:
            params = _planner_params(task, v)
            name = "adaptive" if (v in ABLATIONS or v in EQ7_VARIANTS) else v
            res = search(grid, name, params)
            # The search is deterministic; repeat it and keep the fastest time, which filters out
            # interruptions on a shared machine (everything but the time is the same each repeat).
            best = res.metrics.time_s
            for _ in range(max(0, int(task.option("time_repeats", 1)) - 1)):
                best = min(best, search(grid, name, params).metrics.time_s)
            rec.update(success=bool(res.success), reason=res.reason)
            fields = _metric_fields(res.metrics)
            fields["time_s"] = float(best)
            if not res.success:  # a failed search has no path: keep only what the search did
                fields = {k: (v if k in ("expanded", "time_s") else None) for k, v in fields.items()}
            rec.update(fields)
            rec.update(dataclasses.asdict(PathShape.of(res)))
        out.append(rec)
    return out


@dataclass(frozen=True)
class PathShape:
    """The Table 4/5 columns that one A* result gives beyond its :class:`PlanMetrics`.

    Computed from the typed result (never read back from a record by key), so each field has one
    type: ``None`` where the search found no path.
    """

    turn_nodes: int | None
    """Start, goal and every waypoint where the move changes (:func:`turn_nodes`)."""
    unsafe_fraction: float | None
    """Unsafe nodes / path nodes."""
    knight_steps: int | None
    """Moves of the 13/16-neighbourhoods' knight pattern (:func:`knight_steps`)."""
    knight_share: float | None
    """Knight steps / moves."""
    released_pattern: int
    """Expansions where the pruned search released its pattern (> 0: ``complete=False`` finds no path)."""
    released_safety: int
    """Expansions where the Eq 7 filter was released."""
    pruned_failed: bool
    """The paper's pruned search alone finds no path on this map."""
    eq7_relaxed: bool
    """No path keeps to Eq 7 on this map."""

    @classmethod
    def of(cls, res: Any) -> PathShape:
        ok = bool(res.success)
        n = int(res.metrics.path_nodes) if ok else 0
        k = knight_steps(res.path_cells) if ok else None
        return cls(
            turn_nodes=turn_nodes(res.path_cells) if ok else None,
            unsafe_fraction=(int(res.metrics.unsafe_nodes) / n) if n else None,
            knight_steps=k,
            knight_share=(k / (n - 1)) if k is not None and n > 1 else None,
            released_pattern=int(res.trace.released_pattern),
            released_safety=int(res.trace.released_safety),
            pruned_failed=bool(res.trace.released_pattern or res.trace.released_safety),
            eq7_relaxed=bool(res.trace.released_safety),
        )


def turn_nodes(path_cells: np.ndarray) -> int:
    """Start, goal and every waypoint where the move changes: an alternative reading of "path nodes".

    A straight run of equal moves counts once, so this is the node count of the path with its
    collinear waypoints removed (what a MATLAB plot of the path's corners would show).
    """
    p = np.asarray(path_cells, dtype=np.int64).reshape(-1, 2)
    if len(p) < 3:
        return int(len(p))
    d = np.diff(p, axis=0)
    return int(2 + np.count_nonzero(np.any(d[1:] != d[:-1], axis=1)))


# ---------------------------------------------------------------------------- pipeline runner
TRACKING_VARIANTS = {"adaptive+dwa": False, "full+dwa": True}
"""Tracking variants -> whether the global path comes from the full pipeline (else adaptive A*)."""


def _pipeline_params(task: Task, mode: str):
    """PipelineParams for ``mode``: the ``paper`` safety profile (option ``safety``), adaptive A* in
    the task's Eq 7 mode, traditional A* with the task's corner rule, Q-learning seeded from the map
    seed, then any ``pipeline.*`` overrides; ``mode:paper`` then gets the paper's Q-learning."""
    from ..planners import AStarParams
    from ..safety.pipeline import PipelineParams

    mode, _, flavour = mode.partition(":")
    if flavour not in ("", "paper"):
        raise ValueError(f"unknown pipeline variant suffix {flavour!r} (only ':paper')")
    from ..safety.profile import SafetyParams

    base = PipelineParams(mode=mode)
    base = dataclasses.replace(
        base,
        # the reproduction measures with the paper's cell definitions (unsafe <= 1 cell, segments <= 2)
        safety=SafetyParams(profile=str(task.option("safety", "paper"))),
        adaptive=_adaptive_base(task),
        traditional=AStarParams(corner_cutting=bool(task.option("corner_cutting", True))),
        qlearning=dataclasses.replace(base.qlearning, seed=task.seed),
    )
    base = apply_overrides(base, _overrides_for(task, "pipeline"))
    if flavour == "paper":  # after the overrides: the paper's Q-learning whatever --param says
        base = dataclasses.replace(base, qlearning=dataclasses.replace(base.qlearning, **PAPER_Q))
    return base


def _tracking_kwargs(task: Task) -> dict[str, Any]:
    """``run_tracking`` keyword arguments: the defaults, no candidate fans kept, ``tracking.*`` overrides."""
    from ..control.dwa import DwaParams, RecoveryParams
    from ..control.robot import RobotParams
    from ..control.scenario import ScenarioParams
    from ..control.simulate import SimParams

    base = {"robot": RobotParams(), "dwa": DwaParams(), "recovery": RecoveryParams(),
            "sim": SimParams(record_fan=False), "scenario": ScenarioParams()}
    over = _overrides_for(task, "tracking")
    groups: dict[str, dict[str, Any]] = {}
    for k, v in over.items():
        head, _, rest = k.partition(".")
        if head not in base or not rest:
            raise ValueError(f"--param tracking.{k}: expected tracking.{{{','.join(base)}}}.FIELD")
        groups.setdefault(head, {})[rest] = v
    return {k: apply_overrides(v, groups.get(k, {})) for k, v in base.items()}


def run_pipeline_map(task: Task) -> list[Record]:
    """Pipeline runner: each mode of ``task.variants`` on the seeded map; ``*+dwa`` also tracks it.

    ``success`` is whether a global path was found (so the paired means keep every map on which
    all planners succeeded); whether the robot then reached the goal is ``track_success``.
    """
    from ..api import Problem, plan

    start, goal = _task_start_goal(task)
    grid, map_seed, redraws = draw_map(task.size, task.density, task.seed, start, goal)
    base = _base_record(task, start, goal, map_seed, redraws, grid)
    out = []
    for v in task.variants:
        rec = dict(base, variant=v)
        if grid is None:
            rec.update(success=False, reason=f"no connected map in {MAX_REDRAWS} redraws")
        elif v in TRACKING_VARIANTS:
            rec.update(_tracking_fields(task, grid, start, goal, use_pipeline=TRACKING_VARIANTS[v]))
        else:
            pp = _pipeline_params(task, v)
            pr = plan(Problem(grid, start, goal, planner="pipeline", robot=pp.robot, safety=pp.safety, params=pp)).pipeline
            rec.update(_pipeline_fields(pr))
        out.append(rec)
    return out


def _pipeline_fields(res: Any) -> Record:
    """A PipelineResult as flat fields: before (the A* path) and after (the final path), per stage."""
    from ..safety.stages import BSplineFigures, QLearningFigures, SegmentFigures
    rec: Record = {"success": bool(res.success), "reason": str(res.reason)}
    before = res.plan.metrics
    rec["time_s"] = float(res.metrics.time_s)
    for st in res.stages:
        rec[f"{st.name}_time_s"] = float(st.time_s)
    if not res.success:
        return rec
    after = res.metrics
    rec.update(
        length_cells=float(after.length_cells),
        path_nodes=int(after.path_nodes),
        turn_nodes=turn_nodes(res.final_path_cells),
        expanded=int(before.expanded),
        unsafe_before=int(before.unsafe_nodes),
        unsafe_after=int(after.unsafe_nodes),
        unsafe_le_sqrt2_before=int(before.unsafe_le_sqrt2),
        unsafe_le_sqrt2_after=int(after.unsafe_le_sqrt2),
        turns_over_45=int(after.turns_over_45),
        min_clearance_before_cells=_finite(float(before.min_clearance_cells)),
        min_clearance_after_cells=_finite(float(after.min_clearance_cells)),
        length_before_cells=float(before.length_cells),
        mean_turn_deg=float(after.mean_turn_deg),
        max_turn_deg=float(after.max_turn_deg),
        segments_before=len(res.segments),
    )
    figs = {st.name: st.figures for st in res.stages}
    seg = figs.get("segments")
    assert isinstance(seg, SegmentFigures)
    rec["seg_unsafe_before"] = seg.segment_unsafe_nodes
    q = figs.get("qlearning")
    if isinstance(q, QLearningFigures):
        rec.update(segments_after=q.segments_after, segments_replanned=q.n_accepted,
                   seg_unsafe_after=q.segment_unsafe_nodes_after)
    else:
        rec.update(segments_after=len(res.segments), seg_unsafe_after=seg.segment_unsafe_nodes)
    b = figs.get("bspline")
    if isinstance(b, BSplineFigures):
        rec.update(
            curve_length_m=_finite(b.length_m_curve),
            curve_min_clearance_m=_finite(b.min_clearance_m_curve),
            curve_max_curvature_1pm=_finite(b.max_curvature_1pm),
            curve_max_turn_deg=_finite(b.max_heading_change_deg),
            curve_meets_bound=b.meets_bound,
        )
    return rec


def _tracking_fields(task: Task, grid, start, goal, *, use_pipeline: bool) -> Record:
    """Plan (the full pipeline or adaptive A*), add the Sec 4.4 obstacles from the map seed, track."""
    import time

    from ..api import track

    t0 = time.perf_counter()
    run = track(grid, start, goal, seed=task.seed, use_pipeline=use_pipeline, **_tracking_kwargs(task)).run
    rec: Record = {"success": bool(run.plan.success), "reason": str(run.plan.reason), "plan_source": run.plan.source}
    res = run.result
    if res is not None:
        m = res.metrics.to_dict()
        ms = m.pop("dwa_step_ms_median", None)
        rec.update({f"track_{k}": _finite(v) for k, v in m.items()})
        rec["track_dwa_step_time_s"] = None if ms is None else ms / 1000.0  # wall clock: excluded from equality
        rec["track_success"] = bool(res.metrics.success)
        # driven length of the runs that reached the goal (a run that stopped early is not "shorter")
        rec["track_goal_distance_m"] = _finite(float(res.metrics.distance_m)) if res.metrics.success else None
        notes = getattr(run.scenario, "notes", ())
        rec["scenario_notes"] = "; ".join(notes) if notes else ""
    rec["time_s"] = time.perf_counter() - t0
    return rec


RUNNERS = {"table4": run_astar_map, "table5": run_astar_map, "pipeline": run_pipeline_map}
"""Experiment name -> the runner its tasks name (:attr:`Task.runner`)."""

WARM = {"table4": ("planners",), "table5": ("planners",), "pipeline": ("pipeline", "tracking")}
"""Experiment name -> the :func:`core.warmup.warmup` parts its tasks prepare (:attr:`Task.warm`)."""
