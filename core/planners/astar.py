"""Traditional A* (paper Sec 2.1.1, Eq 1-2): 8-connected, Euclidean heuristic, step costs 1 and sqrt(2).

Eq 1: f(n) = g(n) + h(n). Eq 2: h(n) = sqrt((x_n - x_g)^2 + (y_n - y_g)^2), the Euclidean distance
from node n to the goal (the paper writes (x_s, y_s) for "the current node"). Moves are the 8 of
the inner ring, each costing its length. With consistent h and a closed set that is never
reopened, the path is optimal on that graph; the tests check it against
``scipy.sparse.csgraph.dijkstra`` and the MovingAI optima.

Corner cutting (``AStarParams.corner_cutting``): a diagonal move may pass one blocked orthogonal
cell, never two. The paper's baseline cuts corners (its Fig 7a grazes obstacle vertices), so the
experiments turn it on; the MovingAI optima are for no corner cutting, the default here.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..grid import GridMap
from ..params import param, validate_params
from ..results import PlanResult
from ._common import build_result, expansions, no_path_reason, timed_search, validate

__all__ = ["AStarParams", "plan_traditional_astar"]


@dataclass(frozen=True)
class AStarParams:
    """Parameters of traditional A* and the fixed-neighbourhood planners."""

    corner_cutting: bool = param(
        False, source="Fig 7a",
        doc="""Allow a diagonal move beside ONE blocked orthogonal cell (never between two). bool. The
        paper's baseline does (Fig 7a); MovingAI optima assume it does not. Default False. Knight moves
        always need both cells they cross free.""")

    def __post_init__(self) -> None:
        validate_params(self)


def plan_traditional_astar(grid: GridMap, start, goal, *, params: AStarParams = AStarParams(),
                           measure_on: GridMap | None = None) -> PlanResult:
    """Traditional A* (Eq 1-2) from cell ``start`` to cell ``goal`` (both ``(x, y)``).

    Raises ValueError if start or goal is off the map, blocked or not integer. No path is a
    failed result whose reason says why (e.g. start and goal in separate free regions).
    ``measure_on``: the grid the result's metrics are measured on (default ``grid``; same shape), e.g.
    the real map when ``grid`` is its configuration space (the ``robot`` safety profile).
    """
    if not isinstance(params, AStarParams):
        raise ValueError(f"traditional A* takes AStarParams, got {type(params).__name__}")
    grid = grid.resolve_unknown("obstacle") if isinstance(grid, GridMap) else grid  # unknown is never free here
    s, g = validate(grid, start, goal)
    out, dt = timed_search(grid, s, g, mode=8, corner_cutting=params.corner_cutting)
    reason = ""
    if not out["found"]:
        reason = no_path_reason(grid, s, g, len(out["order"]), corner_cutting=params.corner_cutting) or (
            f"goal unreachable: open list exhausted after {expansions(len(out['order']))}"
        )
    return build_result("traditional", grid, s, g, out, dt, params, reason=reason, measure_on=measure_on)
