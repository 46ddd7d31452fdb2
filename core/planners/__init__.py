"""Grid planners: traditional A* (Eq 1-2), fixed 5/8/13/16 neighbourhoods, adaptive A* (Eq 3-7).

Every planner is ``plan_*(grid, start, goal, *, params) -> PlanResult``. The registry
(:mod:`core.planners.registry`: name, label, function, params class, the pipeline included) is the
one list the CLI, the studio and the experiments read; :data:`PLANNERS` maps the grid planners'
names to their functions, and :func:`plan` dispatches by name.
"""

from __future__ import annotations

from typing import Callable

from ..grid import GridMap
from ..results import PlanResult
from .adaptive_astar import AdaptiveAStarParams as AdaptiveAStarParams
from .adaptive_astar import plan_adaptive_astar as plan_adaptive_astar
from .astar import AStarParams as AStarParams
from .astar import plan_traditional_astar as plan_traditional_astar
from .fixed import plan_fixed as plan_fixed
from .fixed import plan_fixed5 as plan_fixed5
from .fixed import plan_fixed8 as plan_fixed8
from .fixed import plan_fixed13 as plan_fixed13
from .fixed import plan_fixed16 as plan_fixed16

from .registry import GRID_PLANNERS, PlannerEntry, planner_entry, planner_names, planner_registry, register_planner

PLANNERS: dict[str, Callable[..., PlanResult]] = {e.name: e.run for e in GRID_PLANNERS}
"""Grid planner name -> ``plan_*(grid, start, goal, *, params)``, from :data:`GRID_PLANNERS` (the
registry, :mod:`core.planners.registry`; :func:`planner_registry` adds the pipeline, which
``core.safety.pipeline`` registers)."""


def plan(grid: GridMap, start, goal, *, planner: str = "adaptive", params=None,
         measure_on: GridMap | None = None) -> PlanResult:
    """Plan with the grid planner named ``planner`` (a key of :data:`PLANNERS`); ``params=None``
    runs it with its params class's defaults. ``measure_on``: the grid the result's metrics are
    measured on (default ``grid``), as the planners' keyword."""
    entry = next((e for e in GRID_PLANNERS if e.name == planner), None) if isinstance(planner, str) else None
    if entry is None:
        raise ValueError(f"unknown planner {planner!r}; choose one of {', '.join(PLANNERS)}")
    p = entry.params_cls() if params is None else params
    if measure_on is None:
        return entry.run(grid, start, goal, params=p)
    return entry.run(grid, start, goal, params=p, measure_on=measure_on)


__all__ = [
    "PLANNERS",
    "GRID_PLANNERS",
    "PlannerEntry",
    "planner_entry",
    "planner_names",
    "planner_registry",
    "register_planner",
    "plan",
    "AStarParams",
    "AdaptiveAStarParams",
    "plan_traditional_astar",
    "plan_adaptive_astar",
    "plan_fixed",
    "plan_fixed5",
    "plan_fixed8",
    "plan_fixed13",
    "plan_fixed16",
]
