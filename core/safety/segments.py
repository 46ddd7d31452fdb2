"""Unsafe path segments (Sec 2.3.2): maximal runs of path nodes too close to an obstacle.

The paper: "each node's distance to the nearest obstacle" is checked; "consecutive nodes within a
predefined safety threshold (e.g., <= 2 grid units) mark the segment as unsafe. The last safe node
before this segment is set as the sub-start point, and the first safe node after it as the
sub-goal point." The distance is :attr:`GridMap.clearance_cells` (centre to centre), and a node is
unsafe when it is ``<= threshold``.

Edge cases, as decided here (docs/paper-notes.md, "Sec 2.3.2 unsafe segments"):

* **The run touches the start** (the start node itself is unsafe): there is no safe node before
  it, so the sub-start is the start node, which cannot move. ``sub_start_index == first_index ==
  0`` and ``touches_start`` is True. Likewise at the goal: ``sub_goal_index == last_index ==
  N - 1``, ``touches_goal``.
* **The whole path is unsafe**: one segment, sub-start = start, sub-goal = goal.
* **Two runs one safe node apart**: two segments that share that node (the first one's sub-goal
  is the second one's sub-start). The paper defines a segment as a run of consecutive unsafe
  nodes, and a safe node is a fixed waypoint; keeping them apart also keeps each Q-learning window
  small. Each repair keeps its own end points, so repairing both is consistent.
* **No unsafe node**: the empty tuple.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import OffMap
from ..grid import GridMap
from ..params import check_number

__all__ = ["UnsafeSegment", "find_unsafe_segments", "DEFAULT_SEGMENT_THRESHOLD_CELLS"]

DEFAULT_SEGMENT_THRESHOLD_CELLS = 2.0
"""Sec 2.3.2: a node is unsafe at a clearance "<= 2 grid units"."""


@dataclass(frozen=True)
class UnsafeSegment:
    """One maximal run of unsafe nodes of a path, and the safe nodes that bracket it.

    Indices are into the path the segment was found on. The nodes a re-planner may replace are
    those strictly between ``sub_start_index`` and ``sub_goal_index``.
    """

    first_index: int
    """Index of the first unsafe node of the run."""
    last_index: int
    """Index of the last unsafe node of the run (inclusive)."""
    sub_start_index: int
    """Index of the last safe node before the run, or 0 (the start itself) if the run touches it."""
    sub_goal_index: int
    """Index of the first safe node after the run, or N - 1 (the goal) if the run touches it."""
    sub_start: tuple[int, int]
    """Cell ``(x, y)`` at ``sub_start_index``."""
    sub_goal: tuple[int, int]
    """Cell ``(x, y)`` at ``sub_goal_index``."""
    cells: np.ndarray
    """``(k, 2)`` int ``[x, y]`` cells of the unsafe run (``first_index..last_index``), read-only."""
    min_clearance_cells: float
    """Smallest clearance over the run [cells], on the field the segments were found with."""
    touches_start: bool
    """True when the start node itself is unsafe (the sub-start is the start, which cannot move)."""
    touches_goal: bool
    """True when the goal node itself is unsafe (the sub-goal is the goal)."""

    @property
    def n_unsafe(self) -> int:
        """Number of unsafe nodes in the run."""
        return self.last_index - self.first_index + 1

    def to_dict(self) -> dict:
        """Plain-JSON form."""
        return {
            "first_index": self.first_index,
            "last_index": self.last_index,
            "sub_start_index": self.sub_start_index,
            "sub_goal_index": self.sub_goal_index,
            "sub_start": list(self.sub_start),
            "sub_goal": list(self.sub_goal),
            "cells": self.cells.tolist(),
            "min_clearance_cells": self.min_clearance_cells,
            "touches_start": self.touches_start,
            "touches_goal": self.touches_goal,
        }


def _threshold_cells(grid: GridMap, threshold_cells: float, threshold_m: float | None) -> float:
    if threshold_m is not None:
        return check_number("threshold_m", threshold_m, lo=0.0, unit="m") / grid.resolution
    return check_number("threshold_cells", threshold_cells, lo=0.0, unit="cells")


def check_path_cells(grid: GridMap, path_cells, *, name: str = "path_cells") -> np.ndarray:
    """Validate an ``(N, 2)`` ``[x, y]`` cell path on ``grid`` (integers, on the map); return int64."""
    try:
        raw = np.asarray(path_cells)
    except Exception as exc:  # pragma: no cover - numpy accepts nearly anything
        raise ValueError(f"{name} must be an (N, 2) array of [x, y] cells") from exc
    if raw.size == 0:
        return np.zeros((0, 2), np.int64)
    if raw.ndim != 2 or raw.shape[1] != 2:
        raise ValueError(f"{name} must be an (N, 2) array of [x, y] cells, got shape {raw.shape}")
    if not np.issubdtype(raw.dtype, np.number):
        raise ValueError(f"{name} must be numeric, got dtype {raw.dtype}")
    p = raw.astype(np.int64)
    if not np.array_equal(p, raw):
        raise ValueError(f"{name} must hold integer cell coordinates")
    off = (p[:, 0] < 0) | (p[:, 0] >= grid.width) | (p[:, 1] < 0) | (p[:, 1] >= grid.height)
    if off.any():
        i = int(np.nonzero(off)[0][0])
        raise OffMap(f"{name}[{i}] = {tuple(p[i])} is off the map ({grid.width} x {grid.height})")
    return p


def find_unsafe_segments(
    grid: GridMap,
    path_cells,
    *,
    threshold_cells: float = DEFAULT_SEGMENT_THRESHOLD_CELLS,
    threshold_m: float | None = None,
    clearance: np.ndarray | None = None,
    strict: bool = False,
) -> tuple[UnsafeSegment, ...]:
    """Maximal runs of consecutive path nodes with ``clearance_cells <= threshold`` (Sec 2.3.2).

    ``threshold_m``, when given, overrides ``threshold_cells`` (converted with the grid's
    resolution). ``clearance`` ``[H, W]`` [cells] replaces the field measured (default
    :attr:`GridMap.clearance_cells`, the paper's centre-to-centre distance; the ``robot`` profile
    passes the exact centre-to-square field), and ``strict=True`` makes a node unsafe at
    ``clearance < threshold`` instead of ``<=`` (the robot profile's "closer than radius + margin").
    Returns the segments in path order; the empty tuple when every node is safe.
    """
    t = _threshold_cells(grid, threshold_cells, threshold_m)
    p = check_path_cells(grid, path_cells)
    field = grid.clearance_cells if clearance is None else clearance
    if field.shape != grid.shape:
        raise ValueError(f"clearance field shape {field.shape} does not match the map's {grid.shape}")
    return unsafe_segments_of(p, field, t, strict)


def unsafe_segments_of(p: np.ndarray, field: np.ndarray, threshold_cells: float,
                       strict: bool = False) -> tuple[UnsafeSegment, ...]:
    """:func:`find_unsafe_segments` on arguments already checked: ``p`` an int64 ``(N, 2)`` path on
    the map of ``field`` ``[H, W]`` [cells], ``threshold_cells`` a number (for the repair loop,
    which calls it on paths it built itself)."""
    n = len(p)
    if n == 0:
        return ()
    t = threshold_cells
    clear = field[p[:, 1], p[:, 0]]
    unsafe = clear < t - 1e-9 if strict else clear <= t + 1e-9
    if not unsafe.any():
        return ()
    # Run boundaries: where the unsafe flag switches (on at a run's first node, off after its last).
    d = np.diff(unsafe, prepend=False, append=False).nonzero()[0]
    firsts, lasts = d[0::2], d[1::2] - 1
    # each run's minimum: reduceat over [first, last + 1) (every other slice is a safe gap)
    bounds = d if d[-1] < n else d[:-1]
    mins = np.minimum.reduceat(clear, bounds)[0::2].tolist()
    ro = p.copy()  # the runs' cells are read-only views of one copy
    ro.setflags(write=False)
    xy = p.tolist()
    out = []
    new = object.__new__
    for f, la, mc in zip(firsts.tolist(), lasts.tolist(), mins):
        ss = f - 1 if f > 0 else 0
        sg = la + 1 if la < n - 1 else n - 1
        seg = new(UnsafeSegment)  # a frozen dataclass: its fields set directly, as __init__ would
        seg.__dict__.update(
            first_index=f, last_index=la, sub_start_index=ss, sub_goal_index=sg,
            sub_start=(xy[ss][0], xy[ss][1]), sub_goal=(xy[sg][0], xy[sg][1]), cells=ro[f : la + 1],
            min_clearance_cells=float(mc), touches_start=f == 0, touches_goal=la == n - 1,
        )
        out.append(seg)
    return tuple(out)
