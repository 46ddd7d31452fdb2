"""What every grid planner does around the compiled search: validate, time, build the result."""

from __future__ import annotations

import time

import numpy as np

from ..grid import Cell, GridMap
from ..results import PlanResult, SearchTrace
from . import _kernel


def expansions(n: int) -> str:
    """``"1 expansion"``, ``"5 expansions"``."""
    return f"{n} expansion" if n == 1 else f"{n} expansions"


def validate(grid: GridMap, start, goal) -> tuple[Cell, Cell]:
    """Check the arguments at the API boundary: a GridMap, and start/goal free cells on it."""
    if not isinstance(grid, GridMap):
        raise ValueError(f"grid must be a core.GridMap, got {type(grid).__name__}")
    if (grid.width + 2 * _kernel.PAD) * (grid.height + 2 * _kernel.PAD) >= 2**31:
        raise ValueError(f"map {grid.width} x {grid.height} is too large for the planners (node ids are int32)")
    s = grid.check_free_cell(start, name="start")
    g = grid.check_free_cell(goal, name="goal")
    return s, g


def timed_search(grid: GridMap, start: Cell, goal: Cell, **kwargs) -> tuple[dict, float]:
    """Run the kernel (compiled beforehand, so the time excludes JIT) and return (output, seconds)."""
    _kernel.warm_up(_kernel.is_plain(kwargs["mode"], kwargs.get("stage_weight", False), kwargs.get("heading_weight", 0.0),
                                     kwargs.get("safety_threshold_cells")))
    t0 = time.perf_counter()
    out = _kernel.run_search(grid.occupancy, start, goal, **kwargs)
    return out, time.perf_counter() - t0


def exists_8_path(grid: GridMap, start: Cell, goal: Cell, *, corner_cutting: bool) -> bool:
    """True if an 8-connected path joins start and goal (exhaustive search; the legality rule applies).

    A knight move needs the three cells it crosses free, which form an orthogonal chain, so this
    also decides 16-connected reachability.
    """
    return _kernel.run_search(grid.occupancy, start, goal, mode=8, corner_cutting=corner_cutting)["found"]


def no_path_reason(grid: GridMap, start: Cell, goal: Cell, n_expanded: int, *, corner_cutting: bool) -> str | None:
    """The reason text when no 8-connected path exists at all, else None (the planner is to blame).

    Corner cutting never changes which cells are connected (a diagonal that may cut a corner has
    a free orthogonal cell beside it, hence an orthogonal detour), only how long paths are.
    """
    if exists_8_path(grid, start, goal, corner_cutting=corner_cutting):
        return None
    return (
        f"goal unreachable: open list exhausted after {expansions(n_expanded)}; no 8-connected path "
        "joins start and goal (they lie in separate free regions)"
    )


def build_result(
    name: str,
    grid: GridMap,
    start: Cell,
    goal: Cell,
    out: dict,
    time_s: float,
    params,
    *,
    reason: str = "",
    record_connectivity: bool = False,
    measure_on: GridMap | None = None,
) -> PlanResult:
    """Turn the kernel output into a :class:`PlanResult` with metrics and the search trace.

    ``measure_on``: the grid the metrics are measured on (default ``grid``, the one searched); the
    planners' keyword of the same name, checked here."""
    if measure_on is not None and (not isinstance(measure_on, GridMap) or measure_on.shape != grid.shape):
        raise ValueError("measure_on must be a GridMap of the searched grid's shape "
                         f"{grid.shape}, got {getattr(measure_on, 'shape', type(measure_on).__name__)}")
    order = out["order"]
    if record_connectivity:
        conn = out["conn"].astype(np.int8)
        ent = grid.inner_ring_entropy_at(order).astype(np.float32)
    else:
        conn = np.zeros(0, np.int8)
        ent = np.zeros(0, np.float32)
    trace = SearchTrace(expanded_cells=order, connectivity=conn, entropy=ent, open_cells=out["open"],
                        released_pattern=int(out.get("rounds_pattern", 0)),
                        released_safety=int(out.get("rounds_safety", 0)))
    return PlanResult.from_path(
        name,
        grid,
        start,
        goal,
        out["path"] if out["found"] else None,
        expanded=len(order),
        time_s=time_s,
        reason=reason,
        trace=trace,
        params=params,
        measure_on=measure_on,
    )
