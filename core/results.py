"""The one result type every grid planner returns, and the path metrics it carries.

A planner is a function ``plan_*(grid, start, goal, *, params) -> PlanResult``. Failures are data:
``success=False`` with a ``reason``; only malformed arguments raise ``ValueError`` at the boundary.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from .grid import GridMap

__all__ = [
    "PlanMetrics",
    "SearchTrace",
    "PlanResult",
    "path_metrics",
    "UNSAFE_CLEARANCE_CELLS",
    "UNSAFE_SQRT2_CELLS",
    "SHARP_TURN_DEG",
    "turning_angles_deg",
    "path_length_cells",
]

UNSAFE_CLEARANCE_CELLS = 1.0 + 1e-9
"""A node is *unsafe* in the ``paper`` profile (the paper's Table 4/5 count, "<= 1 grid unit") when
its centre-to-centre clearance is <= 1 cell, i.e. an obstacle lies in its 4-neighbourhood. The
paper's own traditional-A* unsafe shares fit this reading and not the 8-neighbourhood one
(docs/paper-notes.md, "Unsafe nodes")."""
UNSAFE_SQRT2_CELLS = math.sqrt(2.0) + 1e-9
"""The second, wider count: an obstacle in the node's 8-neighbourhood (clearance <= sqrt(2) cells)."""
SHARP_TURN_DEG = 45.0 + 1e-6
"""A heading change above this [deg] counts in :attr:`PlanMetrics.turns_over_45` (a plain 8-connected
path turns by exactly 45 deg; knight/diagonal switches turn by 18.4-36.9 deg)."""


def readonly(a: np.ndarray) -> np.ndarray:
    """``a`` as a C-contiguous array that cannot be written (a copy only when ``a`` is not
    contiguous); what every frozen result type stores."""
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


def path_length_cells(path_cells: np.ndarray) -> float:
    """Polyline length [cells] of an ``(N, 2)`` path."""
    p = np.asarray(path_cells, dtype=np.float64)
    if len(p) < 2:
        return 0.0
    return float(np.hypot(*np.diff(p, axis=0).T).sum())


def turning_angles_deg(points: np.ndarray) -> np.ndarray:
    """Absolute heading change [deg] at each interior vertex of a polyline (``N - 2`` values).

    Repeated points are skipped so a zero-length step does not count as a turn.
    """
    p = np.asarray(points, dtype=np.float64)
    if len(p) < 3:
        return np.zeros(0)
    d = np.diff(p, axis=0)
    if not np.all((d[:, 0] != 0) | (d[:, 1] != 0)):  # repeated points: drop them, difference again
        keep = np.ones(len(p), dtype=bool)
        keep[1:] = np.any(d != 0, axis=1)
        p = p[keep]
        if len(p) < 3:
            return np.zeros(0)
        d = np.diff(p, axis=0)
    h = np.arctan2(d[:, 1], d[:, 0])
    turn = np.abs((np.diff(h) + np.pi) % (2 * np.pi) - np.pi)
    return np.degrees(turn)


@dataclass(frozen=True)
class PlanMetrics:
    """What the paper's Tables 4-5 report, plus clearance and turning figures."""

    length_cells: float = 0.0
    """Polyline length [cells] (the paper's "path length (grid unit)")."""
    length_m: float = 0.0
    """Polyline length [m]."""
    path_nodes: int = 0
    """Number of waypoints in the path, start and goal included (the paper's "number of nodes")."""
    expanded: int = 0
    """Nodes popped from the open list and expanded."""
    time_s: float = 0.0
    """Wall time of the search [s] (compiled code; excludes one-off JIT compile)."""
    unsafe_nodes: int = 0
    """Path nodes the active safety definition calls unsafe: by default the ``paper`` profile's,
    clearance <= 1 cell centre to centre (= :attr:`unsafe_le1`)."""
    min_clearance_cells: float = math.inf
    """Smallest centre-to-centre clearance over the path nodes [cells]."""
    min_clearance_m: float = math.inf
    """:attr:`min_clearance_cells` in metres."""
    mean_turn_deg: float = 0.0
    """Mean absolute heading change over interior vertices [deg]."""
    max_turn_deg: float = 0.0
    """Largest absolute heading change at any vertex [deg]."""
    unsafe_le1: int = 0
    """Path nodes with clearance <= 1 cell (an obstacle in the 4-neighbourhood): the paper profile."""
    unsafe_le_sqrt2: int = 0
    """Path nodes with clearance <= sqrt(2) cells (an obstacle in the 8-neighbourhood)."""
    turns_over_45: int = 0
    """Interior vertices where the heading changes by more than 45 deg."""

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON dict (infinities become ``None``)."""
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in asdict(self).items()}


def _node_clearance(grid: GridMap, p: np.ndarray) -> np.ndarray:
    """The EDT's values at the path nodes: from the cached field if the grid has it, else by a local
    search around each node (:func:`core.clearance.node_clearance_cells`), so that measuring a path
    never costs a whole-map EDT (the robot profile's grids need none otherwise)."""
    if "clearance_cells" in grid.__dict__:
        return grid.clearance_cells[p[:, 1], p[:, 0]]
    from .clearance import node_clearance_cells

    c = node_clearance_cells(grid.occupancy, p, square_field=grid.__dict__.get("square_clearance_cells"))
    return grid.clearance_cells[p[:, 1], p[:, 0]] if c is None else c


def path_metrics(
    grid: GridMap,
    path_cells: np.ndarray,
    *,
    expanded: int = 0,
    time_s: float = 0.0,
    unsafe_clearance_cells: float = UNSAFE_CLEARANCE_CELLS,
) -> PlanMetrics:
    """Metrics of an ``(N, 2)`` ``[x, y]`` cell path on ``grid``.

    ``unsafe_nodes`` counts the nodes with centre-to-centre clearance <= ``unsafe_clearance_cells``
    (default: the paper profile, 1 cell); ``unsafe_le1`` and ``unsafe_le_sqrt2`` are always the
    two fixed cell definitions.
    """
    p = np.asarray(path_cells, dtype=np.int64).reshape(-1, 2)
    if len(p) == 0:
        return PlanMetrics(expanded=int(expanded), time_s=float(time_s))
    clear = _node_clearance(grid, p)
    turns = turning_angles_deg(p)
    length = path_length_cells(p)
    mc = float(clear.min())
    return PlanMetrics(
        length_cells=length,
        length_m=length * grid.resolution,
        path_nodes=int(len(p)),
        expanded=int(expanded),
        time_s=float(time_s),
        unsafe_nodes=int(np.count_nonzero(clear <= float(unsafe_clearance_cells))),
        min_clearance_cells=mc,
        min_clearance_m=mc * grid.resolution,
        mean_turn_deg=float(turns.mean()) if len(turns) else 0.0,
        max_turn_deg=float(turns.max()) if len(turns) else 0.0,
        unsafe_le1=int(np.count_nonzero(clear <= UNSAFE_CLEARANCE_CELLS)),
        unsafe_le_sqrt2=int(np.count_nonzero(clear <= UNSAFE_SQRT2_CELLS)),
        turns_over_45=int(np.count_nonzero(turns > SHARP_TURN_DEG)),
    )


@dataclass(frozen=True)
class SearchTrace:
    """What the studio animates: the search in the order it happened.

    ``expanded_cells[i]`` is the i-th node expanded. For adaptive A*, ``connectivity[i]`` (5, 8, 13
    or 16) is the neighbourhood chosen there and ``entropy[i]`` the inner-ring entropy [bits] behind
    the choice; for fixed-neighbourhood planners both are empty. ``open_cells`` is the open list
    when the search stopped.
    """

    expanded_cells: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.int32))
    connectivity: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int8))
    entropy: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float32))
    open_cells: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.int32))
    released_pattern: int = 0
    """Times adaptive A*'s complete search released the moves its 5/13 patterns had deferred (the
    open list had run empty); > 0 exactly when the paper's pruned search would have failed."""
    released_safety: int = 0
    """Times it released the moves Eq 7 had discarded (after the pattern moves were used up)."""

    def __post_init__(self) -> None:
        for name in ("expanded_cells", "connectivity", "entropy", "open_cells"):
            object.__setattr__(self, name, readonly(np.asarray(getattr(self, name))))
        for name in ("released_pattern", "released_safety"):
            object.__setattr__(self, name, int(getattr(self, name)))


@dataclass(frozen=True)
class PlanResult:
    """One planner run: the path in cells and metres, its metrics, and the search trace."""

    planner: str
    """Planner name (``traditional``, ``adaptive``, ``fixed5`` ...)."""
    success: bool
    """True when a path from start to goal was found."""
    reason: str
    """Why the planner failed ("" on success)."""
    start: tuple[int, int]
    goal: tuple[int, int]
    path_cells: np.ndarray
    """``(N, 2)`` int ``[x, y]`` cells, start first; empty on failure."""
    path_m: np.ndarray
    """``(N, 2)`` cell centres [m], **grid frame** (the map frame only when the yaw is 0; :meth:`GridMap.to_map_frame`)."""
    metrics: PlanMetrics
    trace: SearchTrace = field(default_factory=SearchTrace)
    params: Any = None
    """The frozen parameter object the planner ran with."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "path_cells", readonly(np.asarray(self.path_cells, dtype=np.int64).reshape(-1, 2)))
        object.__setattr__(self, "path_m", readonly(np.asarray(self.path_m, dtype=np.float64).reshape(-1, 2)))

    @classmethod
    def from_path(
        cls,
        planner: str,
        grid: GridMap,
        start: tuple[int, int],
        goal: tuple[int, int],
        path_cells: np.ndarray | None,
        *,
        expanded: int,
        time_s: float,
        reason: str = "",
        trace: SearchTrace | None = None,
        params: Any = None,
        measure_on: GridMap | None = None,
    ) -> "PlanResult":
        """Build a result (success iff ``path_cells`` is non-empty), computing metrics (on
        ``measure_on`` if given, else on ``grid``) and metres."""
        p = np.zeros((0, 2), np.int64) if path_cells is None else np.asarray(path_cells, np.int64).reshape(-1, 2)
        ok = len(p) > 0
        return cls(
            planner=planner,
            success=ok,
            reason="" if ok else (reason or "no path found"),
            start=tuple(int(v) for v in start),  # type: ignore[arg-type]
            goal=tuple(int(v) for v in goal),  # type: ignore[arg-type]
            path_cells=p,
            path_m=grid.cell_to_grid_m(p) if ok else np.zeros((0, 2)),
            metrics=path_metrics(grid if measure_on is None else measure_on, p, expanded=expanded, time_s=time_s),
            trace=trace if trace is not None else SearchTrace(),
            params=params,
        )

    def to_dict(self) -> dict[str, Any]:
        """The JSON form written by ``spraypath plan --out``."""
        return {
            "planner": self.planner,
            "success": self.success,
            "reason": self.reason,
            "start": list(self.start),
            "goal": list(self.goal),
            "cells": self.path_cells.tolist(),
            "points_m": self.path_m.tolist(),
            "metrics": self.metrics.to_dict(),
            "params": asdict(self.params) if self.params is not None and hasattr(self.params, "__dataclass_fields__") else None,
        }
