"""A* with a fixed 5, 8, 13 or 16 neighbourhood (paper Sec 2.1.2 (2), Fig 4 and 6).

The cost is traditional A*'s (Eq 1-2: f = g + h, Euclidean h, each move costing its length); only
the move set changes (:func:`core.planners.neighbourhoods.pattern_moves`):

* 8: the inner ring. Same graph as :func:`~core.planners.astar.plan_traditional_astar`.
* 16: the inner ring plus the 8 knight moves (Fu et al.). Optimal on that graph.
* 5: the forward five inner-ring moves (Jin et al.): those within 90 deg of the movement heading,
  the last move (grandparent -> parent) snapped to the nearest of 8 directions; at the start, the
  direction to the goal.
* 13: the forward five plus the 8 knight moves.

The state is the cell (as in the paper's MATLAB), so with 5 or 13 the moves out of a cell depend
on how the search first reached it: neither is optimal, and either can miss a path that exists
(it cannot step backward); the failure reason then says so.
"""

from __future__ import annotations

from ..grid import GridMap
from ..results import PlanResult
from ._common import build_result, expansions, no_path_reason, timed_search, validate
from .astar import AStarParams
from .neighbourhoods import CONNECTIVITIES

__all__ = ["plan_fixed", "plan_fixed5", "plan_fixed8", "plan_fixed13", "plan_fixed16"]


def plan_fixed(grid: GridMap, start, goal, *, connectivity: int, params: AStarParams = AStarParams(),
               measure_on: GridMap | None = None) -> PlanResult:
    """A* over a fixed ``connectivity`` (5, 8, 13 or 16) neighbourhood; result named ``fixed<N>``.
    ``measure_on``: the grid the result's metrics are measured on (default ``grid``; same shape), e.g.
    the real map when ``grid`` is its configuration space (the ``robot`` safety profile).
    """
    if connectivity not in CONNECTIVITIES or isinstance(connectivity, bool):
        raise ValueError(f"connectivity must be one of {CONNECTIVITIES}, got {connectivity!r}")
    if not isinstance(params, AStarParams):
        raise ValueError(f"fixed-neighbourhood A* takes AStarParams, got {type(params).__name__}")
    grid = grid.resolve_unknown("obstacle") if isinstance(grid, GridMap) else grid  # unknown is never free here
    s, g = validate(grid, start, goal)
    out, dt = timed_search(grid, s, g, mode=int(connectivity), corner_cutting=params.corner_cutting)
    reason = ""
    if not out["found"]:
        n = len(out["order"])
        reason = no_path_reason(grid, s, g, n, corner_cutting=params.corner_cutting) or (
            f"goal unreachable: open list exhausted after {expansions(n)}; a path exists under "
            f"8-connectivity, but the fixed {connectivity}-neighbourhood never steps backward: it left "
            f"out {out['n_pattern']} legal backward move(s)"
        )
    return build_result(f"fixed{connectivity}", grid, s, g, out, dt, params, reason=reason, measure_on=measure_on)


def plan_fixed5(grid: GridMap, start, goal, *, params: AStarParams = AStarParams(),
                measure_on: GridMap | None = None) -> PlanResult:
    """A* over the forward 5-neighbourhood (see :func:`plan_fixed`)."""
    return plan_fixed(grid, start, goal, connectivity=5, params=params, measure_on=measure_on)


def plan_fixed8(grid: GridMap, start, goal, *, params: AStarParams = AStarParams(),
                measure_on: GridMap | None = None) -> PlanResult:
    """A* over the 8-neighbourhood (see :func:`plan_fixed`)."""
    return plan_fixed(grid, start, goal, connectivity=8, params=params, measure_on=measure_on)


def plan_fixed13(grid: GridMap, start, goal, *, params: AStarParams = AStarParams(),
                measure_on: GridMap | None = None) -> PlanResult:
    """A* over the forward 13-neighbourhood (see :func:`plan_fixed`)."""
    return plan_fixed(grid, start, goal, connectivity=13, params=params, measure_on=measure_on)


def plan_fixed16(grid: GridMap, start, goal, *, params: AStarParams = AStarParams(),
                measure_on: GridMap | None = None) -> PlanResult:
    """A* over the 16-neighbourhood (see :func:`plan_fixed`)."""
    return plan_fixed(grid, start, goal, connectivity=16, params=params, measure_on=measure_on)
