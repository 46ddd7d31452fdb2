"""Move sets of the grid planners: the 8-cell inner ring, the 8 knight moves, and the 5/8/13/16 patterns.

Every planner in :mod:`core.planners` draws its moves from the 16 below and obeys one legality
rule (``docs/paper-notes.md``, "Eq 1-2"):

* a move ends on a free cell of the map;
* a diagonal move ``(±1, ±1)`` never passes between two blocked orthogonal cells; without corner
  cutting it needs *both* orthogonal cells free;
* a knight move ``(±1, ±2)`` / ``(±2, ±1)`` needs both cells its segment passes through free: for
  ``(2, 1)`` the cells ``(1, 0)`` and ``(1, 1)`` relative to the parent, whatever the corner rule;
* a move costs its Euclidean length (1, sqrt(2), sqrt(5)).

Cells off the map count as obstacles. Move ``m`` of :data:`MOVES` is inner ring for ``m < 8``
(counter-clockwise from +x, so move ``k`` points at ``k * 45`` degrees) and knight for ``m >= 8``.
The pure-Python functions here are the reference the tests check paths against; the compiled
search (:mod:`core.planners._kernel`) uses the bit-mask tables built by :func:`legality_masks`.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from ..grid import GridMap

__all__ = [
    "INNER_RING",
    "KNIGHT",
    "MOVES",
    "CONNECTIVITIES",
    "snap_heading",
    "forward_five",
    "pattern_moves",
    "move_index",
    "through_cells",
    "is_legal_move",
    "path_violations",
    "legality_masks",
    "safety_masks",
    "eq7_discards",
    "segment_distance",
]

INNER_RING: tuple[tuple[int, int], ...] = ((1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1))
"""The 8 inner-ring moves, counter-clockwise from +x (index k points at k * 45 deg)."""
KNIGHT: tuple[tuple[int, int], ...] = ((2, 1), (1, 2), (-1, 2), (-2, 1), (-2, -1), (-1, -2), (1, -2), (2, -1))
"""The 8 knight moves that the 16-neighbourhood adds (Fu et al.), counter-clockwise from 26.6 deg."""
MOVES = np.array(INNER_RING + KNIGHT, dtype=np.int64)
"""``(16, 2)`` all moves ``[dx, dy]``: inner ring first, then knight moves."""
MOVES.setflags(write=False)
CONNECTIVITIES = (5, 8, 13, 16)
"""The neighbourhood sizes the planners use."""

_RING_INDEX = {d: k for k, d in enumerate(INNER_RING)}


def snap_heading(dx: float, dy: float) -> int:
    """Index 0..7 of the inner-ring direction nearest to the vector ``(dx, dy)`` (0 for a zero vector).

    Knight headings snap to the diagonal (26.6 deg is nearer 45 than 0); integer vectors never tie.
    """
    if dx == 0 and dy == 0:
        return 0
    return int(round(math.atan2(dy, dx) / (math.pi / 4))) % 8


def forward_five(heading: int) -> tuple[int, ...]:
    """The 5-neighbourhood: inner-ring move indices within 90 deg of direction ``heading`` (0..7).

    These are the heading itself, the two moves 45 deg either side and the two at 90 deg: the
    inner ring minus its three backward cells (Jin et al.; paper Fig 6a).
    """
    return tuple((heading + k) % 8 for k in (-2, -1, 0, 1, 2))


def pattern_moves(connectivity: int, heading: int = 0) -> tuple[int, ...]:
    """Move indices (into :data:`MOVES`) of a 5/8/13/16 neighbourhood for a movement ``heading`` (0..7).

    8 is the inner ring and 16 adds the knight moves; both ignore the heading. 5 is
    :func:`forward_five`; 13 is the forward five plus the 8 knight moves (16 minus the three
    backward inner-ring moves, as 5 is 8 minus them).
    """
    if connectivity == 8:
        return tuple(range(8))
    if connectivity == 16:
        return tuple(range(16))
    if connectivity == 5:
        return tuple(sorted(forward_five(heading)))
    if connectivity == 13:
        return tuple(sorted(forward_five(heading))) + tuple(range(8, 16))
    raise ValueError(f"connectivity must be one of {CONNECTIVITIES}, got {connectivity!r}")


def move_index(dx: int, dy: int) -> int:
    """Index into :data:`MOVES` of the move ``(dx, dy)``; ValueError if it is not one of the 16."""
    for m, (mx, my) in enumerate(MOVES.tolist()):
        if mx == dx and my == dy:
            return m
    raise ValueError(f"({dx}, {dy}) is not an inner-ring or knight move")


def through_cells(dx: int, dy: int) -> tuple[tuple[int, int], ...]:
    """Cells (relative to the parent) that move ``(dx, dy)`` passes beside or through, target excluded.

    Diagonal: the two orthogonal cells it squeezes between. Knight ``(2, 1)``: ``(1, 0)`` and
    ``(1, 1)``, the cells its segment crosses. Orthogonal: none.
    """
    sx, sy = (dx > 0) - (dx < 0), (dy > 0) - (dy < 0)
    if abs(dx) + abs(dy) == 1:
        return ()
    if abs(dx) == 1 and abs(dy) == 1:
        return ((dx, 0), (0, dy))
    if abs(dx) == 2 and abs(dy) == 1:
        return ((sx, 0), (sx, sy))
    if abs(dx) == 1 and abs(dy) == 2:
        return ((0, sy), (sx, sy))
    raise ValueError(f"({dx}, {dy}) is not an inner-ring or knight move")


def _blocked(grid: GridMap, x: int, y: int) -> bool:
    return not grid.is_free((x, y))


def is_legal_move(grid: GridMap, a: Sequence[int], b: Sequence[int], *, corner_cutting: bool = False) -> bool:
    """True if the step from cell ``a`` to cell ``b`` obeys the module's legality rule."""
    ax, ay, bx, by = int(a[0]), int(a[1]), int(b[0]), int(b[1])
    dx, dy = bx - ax, by - ay
    if (dx, dy) not in _RING_INDEX and (dx, dy) not in KNIGHT:
        return False
    if _blocked(grid, ax, ay) or _blocked(grid, bx, by):
        return False
    beside = [_blocked(grid, ax + cx, ay + cy) for cx, cy in through_cells(dx, dy)]
    if abs(dx) == 1 and abs(dy) == 1:
        return not any(beside) if not corner_cutting else not all(beside)
    return not any(beside)


def path_violations(
    grid: GridMap, path_cells: np.ndarray, *, corner_cutting: bool = False, allowed: Sequence[int] = CONNECTIVITIES
) -> list[str]:
    """Every way ``path_cells`` breaks the legality rule, as readable strings (empty = legal).

    ``allowed`` limits the move set: ``(8,)`` allows only inner-ring steps; any set containing 13
    or 16 allows knight steps too.
    """
    p = np.asarray(path_cells, dtype=np.int64).reshape(-1, 2)
    knights = any(c in (13, 16) for c in allowed)
    out = []
    for i, (x, y) in enumerate(p.tolist()):
        if not grid.is_free((x, y)):
            out.append(f"node {i} {(x, y)} is blocked or off the map")
    for i in range(len(p) - 1):
        a, b = p[i].tolist(), p[i + 1].tolist()
        d = (b[0] - a[0], b[1] - a[1])
        if d in KNIGHT and not knights:
            out.append(f"step {i} {tuple(a)}->{tuple(b)} is a knight move outside the move set")
        elif not is_legal_move(grid, a, b, corner_cutting=corner_cutting):
            out.append(f"step {i} {tuple(a)}->{tuple(b)} is illegal")
    return out


def segment_distance(point: Sequence[float], a: Sequence[float], b: Sequence[float]) -> float:
    """Distance from ``point`` to the segment ``a``-``b`` (to ``a`` if the segment is a point)."""
    px, py = float(point[0]) - float(a[0]), float(point[1]) - float(a[1])
    vx, vy = float(b[0]) - float(a[0]), float(b[1]) - float(a[1])
    vv = vx * vx + vy * vy
    t = 0.0 if vv == 0.0 else min(1.0, max(0.0, (px * vx + py * vy) / vv))
    return math.hypot(px - t * vx, py - t * vy)


def legality_masks(corner_cutting: bool) -> tuple[np.ndarray, np.ndarray]:
    """Per-move bit masks over the 8 inner-ring cells for the compiled search.

    Bit ``j`` stands for inner-ring cell ``INNER_RING[j]`` being an obstacle. Move ``m`` is legal
    from a parent with ring mask ``r`` iff ``r & required[m] == 0`` and, where ``any_free[m] != 0``,
    ``r & any_free[m] != any_free[m]`` (not every one of them blocked); a knight move's target, in
    the outer ring, is checked separately.
    """
    required = np.zeros(16, dtype=np.int64)
    any_free = np.zeros(16, dtype=np.int64)
    for m, (dx, dy) in enumerate(MOVES.tolist()):
        bits = [1 << _RING_INDEX[c] for c in through_cells(dx, dy)]
        if m < 8:
            required[m] |= 1 << m  # the target is itself an inner-ring cell
        if m < 8 and abs(dx) == 1 and abs(dy) == 1 and corner_cutting:
            any_free[m] = bits[0] | bits[1]
        else:
            for b in bits:
                required[m] |= b
    return required, any_free


def eq7_discards(distance: float, threshold_cells: float, *, inclusive: bool = False) -> bool:
    """Eq 7's test on one obstacle: ``distance < threshold`` (strict) or ``<= threshold`` (inclusive).

    Both with a 1e-9 tolerance, so that a straight move alongside a wall (distance exactly 1)
    survives a strict threshold of 1 and is discarded by an inclusive one.
    """
    if inclusive:
        return distance <= threshold_cells + 1e-9
    return distance < threshold_cells - 1e-9


def safety_masks(threshold_cells: float, *, inclusive: bool = False) -> np.ndarray:
    """Eq 7 as bit masks: bit ``j`` of ``forbidden[m]`` is set when an obstacle at inner-ring cell ``j``
    lies closer than ``threshold_cells`` (``inclusive``: or exactly at it) to the segment parent ->
    parent + MOVES[m].

    Distances are point-to-segment (see :func:`segment_distance`), compared by :func:`eq7_discards`.
    """
    forbidden = np.zeros(16, dtype=np.int64)
    for m, (dx, dy) in enumerate(MOVES.tolist()):
        for j, c in enumerate(INNER_RING):
            if eq7_discards(segment_distance(c, (0, 0), (dx, dy)), threshold_cells, inclusive=inclusive):
                forbidden[m] |= 1 << j
    return forbidden
