"""Q-learning re-planning of unsafe path segments (Sec 2.3, Eq 11-15).

Each unsafe segment (:mod:`core.safety.segments`) becomes a small Markov decision process over the
cells of a local window: the bounding box of the path from its sub-start to its sub-goal, grown by
``window_margin_cells`` and clipped to the map. The window is ours: the paper (Sec 2.3.2) re-plans
"between the sub-start and sub-goal points" and says nothing of the region the agent may use.

* **State (Eq 11)** ``s_t = (x_t, y_t, O_t)``. On a static map the 8-neighbour obstacle vector
  ``O_t`` is a function of the cell, so the cell alone indexes the Q-table: one row per window cell.
* **Actions (Eq 12)** the 8 moves Up, Down, Left, Right, Up-Left, Up-Right, Down-Left, Down-Right
  (``ACTIONS``, map frame: Up is +y).
* **Transitions (Eq 13)** deterministic. A *collision* is a move into an obstacle cell, off the
  window, or diagonally past a blocked orthogonal cell: the planners' one legality rule
  (:func:`core.planners.neighbourhoods.legality_masks` without corner cutting, the window's edge as
  the map's). On a collision the agent stays where it is and the episode goes on (it pays
  ``reward_collision``).
* **Reward (Eq 14)** ``reward_goal`` on entering the sub-goal (the episode ends); ``reward_collision``
  on a collision; otherwise ``-step_cost - distance_weight * d_goal(s') - clearance_weight *
  max(0, clearance_target_cells - clearance(s'))``, charged on the cell ``s'`` the move enters.
  The paper prints ``-1 + lambda * d_goal``, which pays the agent for walking away from the goal;
  we take the sign that penalises distance (docs/paper-notes.md, "Eq 11-15 Q-learning"). The
  clearance term is ours (Fig 12 shows the new segment moving away from the walls, which Eq 14
  alone does not reward); ``clearance_weight = 0`` gives Eq 14 exactly.
* **Update (Eq 15)** ``Q(s,a) += alpha * (r + gamma * max_a' Q(s',a') - Q(s,a))``; no bootstrap
  from the terminal sub-goal. Epsilon-greedy with ties broken at random; epsilon may decay per
  episode (the abstract's "adaptive exploration strategy"). The paper does not say how Q starts.
  By default (``q_init="heuristic"``, ours) Q starts at the value of the straight obstacle-free run
  to the sub-goal (``_init_q``), an optimistic table: every real route pays at least as much, so the
  greedy agent heads for the sub-goal and learns where walls and clearance cost more.
  ``q_init="zero"`` starts at 0 (the textbook start), which, with every step reward negative, also
  makes untried actions look best. Either way the table converges to the same Q*
  (tests/test_qlearning_oracle.py checks the learned values against value iteration on small
  grids).

The learning loop, the greedy rollout and a reachability check are numba kernels with a private
xorshift64* generator seeded from ``params.seed``, the segment's first path index and the repair
round, so the same seed gives the same trace and path, and no global random state is touched. The
kernels release the GIL, and :func:`repair_path` re-plans the segments of a round on several
threads (``workers``); as no segment's stream depends on when or where it runs, the result is the
same for any number of workers.

After learning, the greedy policy is rolled out from the sub-start. The new segment replaces the
old one only if it reaches the sub-goal and its minimum clearance is no lower than the old
segment's. It is legal (8-connected steps on free cells, no corner cutting) by construction: the
agent can only make the moves the planners' rule allows (the tests check every learned route
against :func:`~core.planners.neighbourhoods.is_legal_move`). Otherwise the old one stays and
:attr:`SegmentRepair.reason` says why.

:func:`repair_path` repeats this (ours, ``repair_rounds``): segments still unsafe on the repaired
path are re-planned with a wider window and a stronger clearance term, and such a route is taken
only if it also improves the one it replaces (round 0 alone is the paper's single pass).

**Files.** This module is the public API (:func:`replan_segment`, :func:`repair_path`) and
re-exports every public name of the others: :mod:`._qparams` (:data:`ACTIONS`, the move tables,
:class:`QLearningParams`), :mod:`._qresults` (:class:`QLearningTrace`, :class:`SegmentRepair`,
:class:`RepairResult`), :mod:`._qdriver` (windows, the kernels' arguments, the threads,
:func:`remove_loops`) and :mod:`._qkernels` (the numba kernels, Eq 15's row update
:func:`~core.safety._qkernels.update_row` and its plain-loop reference).
"""

from __future__ import annotations

import time

import numpy as np

from ..grid import GridMap
from ..params import check_number
from ._qdriver import _field, _replan, _replan_all
from ._qdriver import _solve as _solve
from ._qdriver import _transitions as _transitions
from ._qdriver import remove_loops as remove_loops
from ._qdriver import resolve_workers as resolve_workers
from ._qkernels import update_row as update_row
from ._qkernels import update_row_reference as update_row_reference
from ._qparams import ACTION_NAMES as ACTION_NAMES
from ._qparams import ACTIONS as ACTIONS
from ._qparams import MOVES as MOVES
from ._qparams import MoveTables as MoveTables
from ._qparams import QLearningParams as QLearningParams
from ._qresults import QLearningTrace as QLearningTrace
from ._qresults import RepairResult as RepairResult
from ._qresults import SegmentRepair as SegmentRepair
from .segments import DEFAULT_SEGMENT_THRESHOLD_CELLS, UnsafeSegment, check_path_cells, unsafe_segments_of

__all__ = [
    "ACTIONS",
    "ACTION_NAMES",
    "QLearningParams",
    "QLearningTrace",
    "SegmentRepair",
    "RepairResult",
    "replan_segment",
    "repair_path",
    "resolve_workers",
    "remove_loops",
]


def replan_segment(
    grid: GridMap,
    path_cells,
    segment: UnsafeSegment,
    *,
    params: QLearningParams = QLearningParams(),
    clearance: np.ndarray | None = None,
) -> SegmentRepair:
    """Re-plan one unsafe segment of ``path_cells`` by tabular Q-learning in a local window.

    The agent moves on ``grid``'s free cells; ``clearance`` ``[H, W]`` [cells] is the field its
    clearance term and the acceptance rule measure (default :attr:`GridMap.clearance_cells`; the
    ``robot`` profile passes the configuration-space grid and the exact clearance of the real map).

    ``segment`` must come from :func:`find_unsafe_segments` on the same path. Returns a
    :class:`SegmentRepair`; the old route stays (``accepted=False``) with a reason when the window
    holds no collision-free route, the greedy rollout does not reach the sub-goal, or the new
    route's min clearance is lower than the old one's.
    """
    if not isinstance(params, QLearningParams):
        raise ValueError(f"params must be a QLearningParams, got {type(params).__name__}")
    if not isinstance(segment, UnsafeSegment):
        raise ValueError(f"segment must be an UnsafeSegment, got {type(segment).__name__}")
    p = check_path_cells(grid, path_cells)
    ss, sg = segment.sub_start_index, segment.sub_goal_index
    if not (0 <= ss <= sg < len(p)) or tuple(p[ss]) != segment.sub_start or tuple(p[sg]) != segment.sub_goal:
        raise ValueError("segment does not belong to path_cells (find it with find_unsafe_segments on this path)")
    return _replan(grid, p, segment, params, clearance=_field(grid, clearance))


def repair_path(
    grid: GridMap,
    path_cells,
    *,
    params: QLearningParams = QLearningParams(),
    seg_threshold_cells: float = DEFAULT_SEGMENT_THRESHOLD_CELLS,
    clearance: np.ndarray | None = None,
    strict: bool = False,
    workers: int | None = None,
) -> RepairResult:
    """Find every unsafe segment of ``path_cells`` and re-plan each by Q-learning (Sec 2.3.2).

    Round 0 re-plans each segment of the original path (its end points are safe nodes, or the
    fixed start/goal, and are never moved). The accepted routes are spliced in, and loops, where
    a new route crosses the path, are cut. Then, up to ``params.repair_rounds - 1`` times, the
    unsafe segments of the repaired path are found again and re-planned (round ``k``: window margin
    ``(k + 1) * window_margin_cells``, clearance weight ``round_clearance_growth**k`` times the
    base; skipped, with a reason, when no route in the window keeps every node above the
    segment's min clearance, as then nothing can improve); such a route is spliced in only if it is accepted and improves on the
    route it replaces (a higher min clearance, or as high with fewer nodes at or below the
    threshold); otherwise ``accepted`` is False and the reason says so. Rounds stop early when one
    changes nothing. Every node of the result is a node of the original path or of an accepted
    route, so the result's min clearance is never lower than the original's.

    ``clearance`` and ``strict`` are as in :func:`~core.safety.segments.find_unsafe_segments` (the
    ``robot`` profile: the agent moves on the configuration-space ``grid`` and clearance is the
    real map's exact field, unsafe below the threshold).

    ``workers``: threads that re-plan the segments of a round side by side (the compiled learner
    releases the GIL); None (default) = every core this process may use, 1 = one after another.
    The result is the same for any value: each segment learns with its own generator, seeded from
    ``params.seed``, the segment's first path index and the round (never from the order it runs in),
    and the repairs are kept in path order.
    """
    t0 = time.perf_counter()
    p = check_path_cells(grid, path_cells)
    if not isinstance(params, QLearningParams):
        raise ValueError(f"params must be a QLearningParams, got {type(params).__name__}")
    n_workers = resolve_workers(workers)
    all_segs: list[UnsafeSegment] = []
    all_reps: list[SegmentRepair] = []
    cur = p
    loops = 0
    rounds = 0
    clear = _field(grid, clearance)
    thr = check_number("seg_threshold_cells", seg_threshold_cells, lo=0.0, unit="cells")

    for k in range(int(params.repair_rounds)):
        segs = unsafe_segments_of(cur, clear, thr, strict)  # as find_unsafe_segments; cur is checked
        if not segs:
            break
        rounds += 1
        reps = _replan_all(grid, cur, segs, params, k, clear, n_workers, None if k == 0 else (thr, strict))
        all_segs.extend(segs)
        all_reps.extend(reps)
        if not any(r.accepted for r in reps):
            break
        pieces: list[np.ndarray] = []
        cursor = 0
        for s, r in zip(segs, reps):
            pieces.append(cur[cursor : s.sub_start_index])
            pieces.append(r.cells[:-1])
            cursor = s.sub_goal_index
        pieces.append(cur[cursor:])
        joined = np.concatenate(pieces, axis=0)
        nxt = remove_loops(joined)
        loops += len(joined) - len(nxt)
        cur = nxt
    return RepairResult(
        original_cells=p, path_cells=cur, segments=tuple(all_segs), repairs=tuple(all_reps),
        loops_removed=loops, time_s=time.perf_counter() - t0, rounds=rounds,
    )
