"""The paper's experiments as sweeps: Table 4 (map sizes), Table 5 (obstacle rates), the pipeline ablations.

Each experiment is an :class:`ExperimentDef` (defaults from the paper) and a runner that turns one
:class:`~core.experiments.sweep.Task` (one seeded map) into records, one per variant:

* ``table4`` (Sec 3.2.1): 30, 50, 100, 200 cells at 10% obstacles, the paper's start/goal pairs,
  seeds 1..10 (MATLAB ``rng(1)``-``rng(10)``), traditional vs adaptive A*.
* ``table5`` (Sec 3.2.1.1): the 50x50 map, (3,3)->(48,45), at 0, 5, 10, 15, 20% obstacles.
* ``pipeline`` (Sec 2, 4.3-4.4): the fused pipeline and its ablations on the Table 4 maps: A* only,
  + Q-learning, + B-spline, + DWA tracking.

**Disconnected maps** (decision, docs/paper-notes.md "Sec 3 experiments"): a map whose start and
goal are not connected (4-connected free cells, which is exactly connectivity for 8-connected moves
without corner cutting, so every planner has a path) is redrawn with seed ``seed + 1000 * k`` for
k = 1, 2, ... (at most :data:`MAX_REDRAWS`); records carry ``map_seed`` and ``redraws``. A planner
that still finds no path on an accepted map is a counted failure (``success=False``), and means
are taken over the maps where every variant succeeded.

**Traditional A*** runs with ``corner_cutting=True`` by default: the paper's Fig 7 shows its
baseline grazing obstacle vertices, and its 200x200 lengths fit corner-cutting optima. The option
``corner_cutting`` (CLI ``--no-corner-cutting``) switches it off.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np

from .paper_tables import PAPER_START_GOAL
from .sweep import Record, Task, register_runner

__all__ = [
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
]

MAX_REDRAWS = 50
"""How many times a disconnected map is redrawn before the task is reported as a failure."""
REDRAW_STRIDE = 1000
"""Redraw k of seed s uses map seed ``s + REDRAW_STRIDE * k``."""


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
    "full+dwa",
)
"""Pipeline ablations: A* only (traditional, adaptive), + Q-learning, + B-spline (``full`` =
adaptive + Q + B-spline), + DWA tracking of the full pipeline's path in the simulated world."""

EXPERIMENTS: dict[str, ExperimentDef] = {
    "table4": ExperimentDef(
        "table4",
        "Traditional vs adaptive A* on maps of different sizes",
        "Sec 3.2.1, Table 4",
        sizes=(30, 50, 100, 200),
        densities=(0.10,),
        seeds=tuple(range(1, 11)),
        variants=("traditional", "adaptive"),
        options=(("corner_cutting", True),),
    ),
    "table5": ExperimentDef(
        "table5",
        "Traditional vs adaptive A* on the 50x50 map at different obstacle rates",
        "Sec 3.2.1.1, Table 5",
        sizes=(50,),
        densities=(0.0, 0.05, 0.10, 0.15, 0.20),
        seeds=tuple(range(1, 11)),
        variants=("traditional", "adaptive"),
        options=(("corner_cutting", True),),
    ),
    "pipeline": ExperimentDef(
        "pipeline",
        "The fused pipeline and its ablations",
        "Sec 2 (Fig 1), Sec 4.3-4.4",
        sizes=(30, 50, 100),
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
    d = dataclasses.asdict(m) if dataclasses.is_dataclass(m) else dict(m)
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
            if v not in PLANNERS:
                raise ValueError(f"unknown planner {v!r}; choose from {', '.join(PLANNERS)}")
            _planner_params(task, v)
    elif task.experiment == "pipeline":
        for v in task.variants:
            if not v.endswith("+dwa"):
                _pipeline_params(task, v)


# ---------------------------------------------------------------------------- A* runner (T4, T5)
def _planner_params(task: Task, planner: str):
    """The parameter object for ``planner`` on this task, or None for the planner's defaults."""
    from .. import planners as P

    over = _overrides_for(task, planner)
    if planner == "traditional":
        base = P.AStarParams(corner_cutting=bool(task.option("corner_cutting", True)))
        return apply_overrides(base, over)
    if planner == "adaptive":
        return apply_overrides(P.AdaptiveAStarParams(), over)
    if over:
        raise ValueError(f"--param {planner}.*: only traditional and adaptive take parameters here")
    return None


def run_astar_map(task: Task) -> list[Record]:
    """Table 4 / Table 5 runner: each planner of ``task.variants`` on the task's seeded map."""
    from ..planners import plan

    start, goal = _task_start_goal(task)
    grid, map_seed, redraws = draw_map(task.size, task.density, task.seed, start, goal)
    base = _base_record(task, start, goal, map_seed, redraws, grid)
    out = []
    for v in task.variants:
        rec = dict(base, variant=v)
        if grid is None:
            rec.update(success=False, reason=f"no connected map in {MAX_REDRAWS} redraws")
        else:
            res = plan(grid, start, goal, planner=v, params=_planner_params(task, v))
            rec.update(success=bool(res.success), reason=res.reason)
            fields = _metric_fields(res.metrics)
            if not res.success:  # a failed search has no path: keep only what the search did
                fields = {k: (v if k in ("expanded", "time_s") else None) for k, v in fields.items()}
            rec.update(fields)
            rec["turn_nodes"] = turn_nodes(res.path_cells) if res.success else None
            n = rec.get("path_nodes") or 0
            rec["unsafe_fraction"] = (rec["unsafe_nodes"] / n) if n else None
        out.append(rec)
    return out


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


def _warm_astar() -> None:
    """Compile the planners once per process so no JIT time lands in a timed search."""
    from ..generators import random_map
    from ..planners import AStarParams, plan

    g = random_map(12, 0.1, seed=0, keep_free=((1, 1), (10, 10)))
    for cc in (True, False):
        plan(g, (1, 1), (10, 10), planner="traditional", params=AStarParams(corner_cutting=cc))
    plan(g, (1, 1), (10, 10), planner="adaptive")


# ---------------------------------------------------------------------------- pipeline runner
def _pipeline_params(task: Task, mode: str):
    from ..safety.pipeline import PipelineParams

    p = PipelineParams(mode=mode)
    over = dict(_overrides_for(task, "pipeline"))
    return apply_overrides(p, over)


def run_pipeline_map(task: Task) -> list[Record]:
    """Pipeline runner: each mode of ``task.variants`` on the seeded map; ``full+dwa`` also tracks."""
    from ..safety.pipeline import run_pipeline

    start, goal = _task_start_goal(task)
    grid, map_seed, redraws = draw_map(task.size, task.density, task.seed, start, goal)
    base = _base_record(task, start, goal, map_seed, redraws, grid)
    out = []
    for v in task.variants:
        rec = dict(base, variant=v)
        if grid is None:
            rec.update(success=False, reason=f"no connected map in {MAX_REDRAWS} redraws")
            out.append(rec)
            continue
        if v.endswith("+dwa"):
            rec.update(_run_tracking(task, grid, start, goal, mode=v[: -len("+dwa")]))
        else:
            res = run_pipeline(grid, start, goal, params=_pipeline_params(task, v))
            rec.update(_pipeline_fields(res))
        out.append(rec)
    return out


def _pipeline_fields(res: Any) -> Record:
    """Flatten a PipelineResult: before (A* stage) and after (final path) metrics, stage times."""
    return _flatten_result(res)


def _flatten_result(res: Any) -> Record:
    rec: Record = {"success": bool(getattr(res, "success", False)), "reason": str(getattr(res, "reason", ""))}
    fn = getattr(res, "to_record", None)
    if callable(fn):
        rec.update({k: _finite(v) for k, v in fn().items()})
        return rec
    metrics = getattr(res, "metrics", None)
    if metrics is not None:
        rec.update(_metric_fields(metrics))
    return rec


def _run_tracking(task: Task, grid, start, goal, *, mode: str) -> Record:
    from ..control.scenario import run_tracking

    seed = task.seed  # tracking's stochastic parts (dynamic obstacles) follow the map seed
    kwargs: dict[str, Any] = {"seed": seed}
    res = run_tracking(grid, start, goal, **kwargs)
    return _flatten_result(res)


def _warm_pipeline() -> None:
    _warm_astar()


register_runner("table4", run_astar_map, warm=_warm_astar)
register_runner("table5", run_astar_map, warm=_warm_astar)
register_runner("pipeline", run_pipeline_map, warm=_warm_pipeline)
