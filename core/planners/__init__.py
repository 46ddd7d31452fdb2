"""Grid planners: traditional A* (Eq 1-2), fixed 5/8/13/16 neighbourhoods, adaptive A* (Eq 3-7).

Every planner is ``plan_*(grid, start, goal, *, params) -> PlanResult``; :data:`PLANNERS` maps the
names the CLI and the studio use to them, and :func:`plan` dispatches by name.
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

PLANNERS: dict[str, Callable[..., PlanResult]] = {
    "traditional": plan_traditional_astar,
    "adaptive": plan_adaptive_astar,
    "fixed5": plan_fixed5,
    "fixed8": plan_fixed8,
    "fixed13": plan_fixed13,
    "fixed16": plan_fixed16,
}
"""Planner name -> ``plan_*(grid, start, goal, *, params)``. "adaptive" takes
:class:`AdaptiveAStarParams`, the others :class:`AStarParams`."""


def plan(grid: GridMap, start, goal, *, planner: str = "adaptive", params=None) -> PlanResult:
    """Plan with the planner named ``planner`` (a key of :data:`PLANNERS`); ``params=None`` = its defaults."""
    try:
        fn = PLANNERS[planner]
    except (KeyError, TypeError):
        raise ValueError(f"unknown planner {planner!r}; choose one of {', '.join(PLANNERS)}") from None
    return fn(grid, start, goal, params=params)


__all__ = [
    "PLANNERS",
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
