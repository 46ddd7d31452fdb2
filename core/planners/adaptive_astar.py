"""Adaptive A* (paper Sec 2.1.2, Eq 3-7, Fig 5-6), every term switchable to measure its effect.

In the paper's order:

1. **Evaluation function, Eq 3-5.** f(n) = g(n) + (1 + r/R) h(n) + C(n), with h the Euclidean
   distance to the goal (Eq 2), R the start -> goal distance and r the node -> goal distance (the
   paper prints Eq 4 and Eq 5 identically; we read them from the text). The stage weight is 2 at
   the start and falls to 1 at the goal (:func:`stage_weight`). C(n) is added to f only, as Eq 3
   writes it, never accumulated into g.
2. **Heading penalty C(n), Eq 6** (:func:`heading_penalty`): the distance of the candidate child
   from the line through (grandparent, parent), divided by the step length, i.e. the sine of the
   turning angle, in [0, 1]; 1 for turns over 90 deg. The printed Eq 6 is a dot product, not the
   perpendicular distance the text describes; we compute the distance. At the start (no
   grandparent) C = 0. Scaled by ``heading_weight``.
3. **Connectivity switching, Fig 5-6** (:func:`select_connectivity`): is there an obstacle in the
   parent's inner ring (off-map counts; equivalently ``grid.inner_ring_entropy > 0``)? Does the
   movement quadrant (grandparent -> parent) equal the target quadrant (parent -> goal)? No
   obstacle: 5 if same, 8 if not; obstacle: 13 if same, 16 if not. At the start the movement
   direction is the direction to the goal, so 5 or 13. The 5/13 patterns are those of
   :mod:`core.planners.fixed`.
4. **Child-node safety filter, Eq 7** (:func:`safety_distance`): when the parent's inner ring holds
   obstacles, discard a candidate child if any of those obstacle cell centres lies too close to
   the SEGMENT parent -> child: closer than ``safety_threshold_cells`` (``eq7="strict"``), or
   closer or exactly at it with moves out of the start and into the goal exempt
   (``eq7="inclusive"``, Sec 1.3's "greater than one grid unit"). The printed Eq 7 is a
   point-to-line distance (and, like Eq 6, printed as a dot product); a line would discard moves
   away from an obstacle behind the parent, so we use the segment.

The node state is the cell; parent pointers give the heading (as the paper's MATLAB does). An open
node takes a new parent when that lowers its f (= lowers g + C(n), h being the same). Closed nodes
are never reopened. With the stage weight > 1 the search is not optimal; that is the paper's
trade (shorter search, longer path). Move legality is that of every planner
(:mod:`core.planners.neighbourhoods`).

**Completeness** (``complete=True``, the default; docs/paper-notes.md "Completeness"): the moves
the 5/13 patterns leave out and those Eq 7 discards are deferred, not dropped, and released only
when the open list runs empty (pattern moves first, Eq 7's last). Where the paper's pruned search
finds a path the result is identical to it; where it would report "no path" although one exists,
the search goes on and finds one. So adaptive A* succeeds iff an 8-connected path exists.
``complete=False`` is the paper's pruned search, which can miss paths.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Literal, Sequence

import numpy as np

from ..grid import GridMap
from ..params import param, validate_params
from ..results import PlanResult
from . import _kernel
from ._common import build_result, expansions, no_path_reason, timed_search, validate
from .neighbourhoods import INNER_RING, eq7_discards, segment_distance

__all__ = [
    "AdaptiveAStarParams",
    "EQ7_MODES",
    "plan_adaptive_astar",
    "stage_weight",
    "heading_penalty",
    "quadrants_match",
    "select_connectivity",
    "safety_distance",
    "safety_violations",
]

_MAX_THRESHOLD = 1.5
EQ7_MODES = ("strict", "inclusive")
"""The two readings of Eq 7's threshold (see :attr:`AdaptiveAStarParams.eq7`)."""


@dataclass(frozen=True)
class AdaptiveAStarParams:
    """Parameters of adaptive A*; each paper term can be switched off to measure its effect."""

    stage_weight: bool = param(
        True, source="Eq 3-5",
        doc="""Use the stage weight (1 + r/R) on h (Eq 3-5). False: weight 1 (plain A* cost). Paper: on.""")
    stage_gain: float = param(
        1.0, lo=0.0, lo_open=True, hi=100.0, source="Eq 3-5, Sec 4.6.1",
        doc="""Gain k of the stage weight 1 + k r/R: 1 is Eq 3's weight, 2 at the start falling to 1 at the
        goal; Sec 4.6.1 lowers the start weight to 1.2 (k = 0.2) when the sensors' confidence is low.
        Ignored when ``stage_weight`` is False.""",
        why="""a start weight of 101 is already a greedy search""")
    heading_penalty: bool = param(True, source="Eq 6", doc="""Add the heading penalty C(n) of Eq 6 to f. Paper: on.""")
    heading_weight: float = param(
        1.0, unit="cells", lo=0.0, hi=1e6, source="Eq 6",
        doc="""Multiplier of C(n) [cells of cost per unit of C], finite and >= 0. The paper adds C(n)
        unscaled (1.0). Ignored when ``heading_penalty`` is False.""",
        why="""weights are relative; 1e6 is any useful ratio""")
    adaptive_connectivity: bool = param(
        True, source="Fig 5-6",
        doc="""Switch among 5/8/13/16 neighbourhoods per node (Fig 5-6). False: the fixed
        ``fixed_connectivity`` neighbourhood. Paper: on.""")
    fixed_connectivity: int = param(
        8, choices=(8, 16),
        doc="""Neighbourhood used at every node when ``adaptive_connectivity`` is False: 8 (inner ring) or
        16 (plus knight moves). Ignored otherwise. Default 8.""")
    safety_filter: bool = param(
        True, source="Eq 7",
        doc="""Discard child nodes too close to inner-ring obstacles (Eq 7). Paper: on.""")
    safety_threshold_cells: float = param(
        1.0, unit="cells", lo=0.0, hi=_MAX_THRESHOLD, source="Eq 7 (value ours)",
        doc="""Eq 7 threshold [cells], in [0, 1.5]: a child is discarded when an inner-ring obstacle centre
        lies strictly closer than this to the segment parent -> child. The paper gives no value; 1.0
        forbids grazing an obstacle vertex diagonally (0.707) and knight moves squeezing past (0.894)
        while straight moves alongside a wall (1.0) stay allowed. Above sqrt(2) every move out of a
        cell beside an obstacle would be discarded.""")
    corner_cutting: bool = param(
        False,
        doc="""Allow a diagonal move beside one blocked orthogonal cell (never between two). With the
        safety filter on at threshold >= 0.71 such moves are discarded anyway. Default False.""")
    eq7: Literal["strict", "inclusive"] = param(
        "strict", choices=EQ7_MODES, source="Eq 7, Sec 1.3",
        doc="""Eq 7's comparison: ``"strict"`` discards a child when an inner-ring obstacle lies closer
        than ``safety_threshold_cells`` to the step (d < 1: a straight move alongside a wall stays
        allowed); ``"inclusive"`` discards d <= threshold (the paper's "distance greater than one grid
        unit", Sec 1.3) and exempts moves out of the start and into the goal. The default is argued in
        docs/paper-notes.md ("Eq 7: strict or inclusive").""")
    complete: bool = param(
        True,
        doc="""Defer (never drop) the moves the 5/13 patterns and Eq 7 leave out, releasing them only when
        the open list runs empty, so a path is found whenever one exists (identical to the paper's
        search wherever that succeeds). False: the paper's pruned search, which can miss a path.""")

    def __post_init__(self) -> None:
        validate_params(self)


# ----------------------------------------------------------------------------- Eq 3-5
def stage_weight(r: float, big_r: float, gain: float = 1.0) -> float:
    """Stage-adjusted heuristic weight of Eq 3: 1 + gain r/R (with the paper's gain 1: 2 at the
    start, 1 at the goal; 1 if R = 0)."""
    return 1.0 + float(gain) * float(r) / float(big_r) if big_r > 0 else 1.0


# ----------------------------------------------------------------------------- Eq 6
def heading_penalty(grandparent: Sequence[float], parent: Sequence[float], child: Sequence[float]) -> float:
    """Heading penalty C(n), Eq 6: distance of ``child`` from the line (grandparent, parent) per unit step.

    Equals the sine of the turning angle, in [0, 1]; 1 for any turn over 90 deg. Runs the compiled
    function the search uses.
    """
    ax, ay = float(parent[0]) - float(grandparent[0]), float(parent[1]) - float(grandparent[1])
    bx, by = float(child[0]) - float(parent[0]), float(child[1]) - float(parent[1])
    return float(_kernel.heading_penalty(ax, ay, bx, by))


# ----------------------------------------------------------------------------- Fig 5-6
def quadrants_match(movement: Sequence[float], target: Sequence[float]) -> bool:
    """Fig 5a: the movement and target vectors lie in the same closed quadrant (no opposite signs)."""
    return bool(_kernel.quadrants_match(float(movement[0]), float(movement[1]), float(target[0]), float(target[1])))


def select_connectivity(ring_has_obstacle: bool, movement: Sequence[float], target: Sequence[float]) -> int:
    """Fig 5-6: the neighbourhood size (5, 8, 13 or 16) adaptive A* samples at a parent node."""
    return int(
        _kernel.select_connectivity(
            bool(ring_has_obstacle), float(movement[0]), float(movement[1]), float(target[0]), float(target[1])
        )
    )


# ----------------------------------------------------------------------------- Eq 7
def safety_distance(obstacle: Sequence[float], parent: Sequence[float], child: Sequence[float]) -> float:
    """Eq 7 as we compute it: distance [cells] from an obstacle cell centre to the segment parent -> child."""
    return segment_distance(obstacle, parent, child)


def safety_violations(
    grid: GridMap, path_cells: np.ndarray, threshold_cells: float, *, eq7: str = "strict"
) -> list[tuple[int, tuple[int, int], float]]:
    """Steps of a path that break Eq 7: ``(step index, obstacle cell, distance)`` for each inner-ring
    obstacle of the step's parent (off-map cells included) that Eq 7 (mode ``eq7``) discards; in
    ``inclusive`` mode the first and the last step are exempt."""
    if eq7 not in EQ7_MODES:
        raise ValueError(f"eq7 must be one of {', '.join(EQ7_MODES)}, got {eq7!r}")
    inclusive = eq7 == "inclusive"
    p = np.asarray(path_cells, dtype=np.int64).reshape(-1, 2)
    out = []
    for i in range(len(p) - 1):
        if inclusive and (i == 0 or i == len(p) - 2):
            continue
        a, b = p[i], p[i + 1]
        for cx, cy in INNER_RING:
            o = (int(a[0]) + cx, int(a[1]) + cy)
            if grid.is_free(o):
                continue
            d = segment_distance(o, a, b)
            if eq7_discards(d, threshold_cells, inclusive=inclusive):
                out.append((i, o, d))
    return out


# ----------------------------------------------------------------------------- the planner
def _run(grid: GridMap, s, g, params: AdaptiveAStarParams):
    return timed_search(
        grid,
        s,
        g,
        mode=_kernel.MODE_ADAPTIVE if params.adaptive_connectivity else params.fixed_connectivity,
        corner_cutting=params.corner_cutting,
        stage_weight=params.stage_gain if params.stage_weight else 0.0,
        heading_weight=params.heading_weight if params.heading_penalty else 0.0,
        safety_threshold_cells=params.safety_threshold_cells if params.safety_filter else None,
        eq7_inclusive=params.eq7 == "inclusive",
        complete=params.complete,
    )


def _moves(n: int) -> str:
    return f"{n} move" if n == 1 else f"{n} moves"


def _failure_reason(grid: GridMap, s, g, out: dict, params: AdaptiveAStarParams) -> str:
    """Say why adaptive A* found no path: no path at all, or which of its restrictions closed it.

    Re-runs the search with the Eq 7 filter off, and with fixed 8-connectivity, to tell which
    restriction discarded the moves that would have reached the goal (only on failure, so it
    costs nothing on success).
    """
    n = len(out["order"])
    base = no_path_reason(grid, s, g, n, corner_cutting=params.corner_cutting)
    if base is not None:
        return base
    if params.complete:  # cannot happen (the complete search fails only without an 8-path): say so
        return f"internal error: the complete search exhausted after {expansions(n)} although an 8-connected path exists"
    head = f"goal unreachable: open list exhausted after {expansions(n)}; a path exists under 8-connectivity"
    safety = (
        f"the Eq 7 safety filter ({params.eq7}, threshold {params.safety_threshold_cells:g} cells) discarded "
        f"{_moves(out['n_safety'])}"
    )
    pattern = f"the 5/13-neighbourhoods (no backward moves) left out {_moves(out['n_pattern'])}"
    ok_unfiltered = params.safety_filter and _run(grid, s, g, replace(params, safety_filter=False))[0]["found"]
    ok_unrestricted = params.adaptive_connectivity and _run(
        grid, s, g, replace(params, adaptive_connectivity=False, fixed_connectivity=8))[0]["found"]
    if ok_unfiltered and ok_unrestricted:
        return f"{head}, but {safety} and {pattern}; switching off either one finds a path"
    if ok_unfiltered:
        return f"{head}, but the Eq 7 safety filter closed every gap: {safety}"
    if ok_unrestricted:
        return f"{head}, but the connectivity restriction cut it off: {pattern}"
    return f"{head}, but {safety} and {pattern}; only switching off both finds a path"


def plan_adaptive_astar(grid: GridMap, start, goal, *, params: AdaptiveAStarParams = AdaptiveAStarParams(),
                        measure_on: GridMap | None = None) -> PlanResult:
    """Adaptive A* (Eq 3-7, Fig 5-6) from cell ``start`` to cell ``goal`` (both ``(x, y)``).

    The trace records, per expanded node, the neighbourhood size chosen (``trace.connectivity``;
    8 throughout when ``adaptive_connectivity`` is off) and the inner-ring entropy behind it
    (``trace.entropy``), and how often deferred moves had to be released
    (``trace.released_pattern`` / ``trace.released_safety``: non-zero exactly where the paper's
    pruned search would have found no path). Raises ValueError for a start/goal off the map,
    blocked or not integer; no path is a failed result whose reason says why (with
    ``complete=True`` only "no 8-connected path"; otherwise which restriction closed the way).
    ``measure_on``: the grid the result's metrics are measured on (default ``grid``; same shape), e.g.
    the real map when ``grid`` is its configuration space (the ``robot`` safety profile).
    """
    if not isinstance(params, AdaptiveAStarParams):
        raise ValueError(f"adaptive A* takes AdaptiveAStarParams, got {type(params).__name__}")
    grid = grid.resolve_unknown("obstacle") if isinstance(grid, GridMap) else grid  # unknown is never free here
    s, g = validate(grid, start, goal)
    out, dt = _run(grid, s, g, params)
    reason = "" if out["found"] else _failure_reason(grid, s, g, out, params)
    return build_result("adaptive", grid, s, g, out, dt, params, reason=reason, record_connectivity=True,
                        measure_on=measure_on)
