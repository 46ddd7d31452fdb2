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
"""

from __future__ import annotations

import copy
import math
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.core.extending import intrinsic
from numba.typed import Dict

from .. import threads as _threads
from ..grid import GridMap
from ..params import check_number, param, validate_params
from ..planners.neighbourhoods import INNER_RING, legality_masks
from ..results import readonly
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

ACTIONS = np.array([[0, 1], [0, -1], [-1, 0], [1, 0], [-1, 1], [1, 1], [-1, -1], [1, -1]], dtype=np.int64)
"""Eq 12, as ``[dx, dy]`` rows in the map frame (+y is Up)."""
ACTION_NAMES = ("Up", "Down", "Left", "Right", "Up-Left", "Up-Right", "Down-Left", "Down-Right")

_DX = ACTIONS[:, 0].copy()
_DY = ACTIONS[:, 1].copy()
_RING_DX = np.array([d[0] for d in INNER_RING], np.int64)
_RING_DY = np.array([d[1] for d in INNER_RING], np.int64)


def _action_masks() -> np.ndarray:
    """Per action of :data:`ACTIONS`: the bits of the inner-ring cells (``INNER_RING`` order) that must
    be free for the move to be legal, from the planners' one rule (:func:`legality_masks` without
    corner cutting): the target, and for a diagonal both orthogonal cells beside it."""
    required, _ = legality_masks(corner_cutting=False)
    return np.array([required[INNER_RING.index((dx, dy))] for dx, dy in ACTIONS.tolist()], np.int64)


_REQUIRED = _action_masks()



@dataclass(frozen=True)
class QLearningParams:
    """Tabular Q-learning for one unsafe segment. Defaults: Sec 3.1 and Eq 14, plus our choices."""

    alpha: float = param(
        0.1, lo=0.0, hi=1.0, lo_open=True, source="Eq 15, Sec 3.1",
        doc="""Learning rate of Eq 15 [-]. Paper Sec 3.1.""")
    gamma: float = param(
        0.9, lo=0.0, hi=1.0, hi_open=True, source="Eq 15, Sec 3.1",
        doc="""Discount factor of Eq 15 [-]. Paper Sec 3.1.""")
    epsilon: float = param(
        0.2, lo=0.0, hi=1.0, source="Sec 3.1",
        doc="""Exploration rate of the epsilon-greedy policy at the first episode [-]. Paper Sec 3.1. In [0, 1].""")
    epsilon_decay: float = param(
        1.0, lo=0.0, hi=1.0, lo_open=True,
        doc="""Per-episode factor on epsilon (the abstract's "adaptive exploration") [-]. 1 = constant (the
        paper's 0.2 throughout).""")
    epsilon_min: float = param(0.0, lo=0.0, hi="epsilon", doc="""Floor for the decayed epsilon [-].""")
    reward_goal: float = param(
        100.0, lo=0.0, hi=1e12, lo_open=True, source="Eq 14",
        doc="""Reward on entering the sub-goal [-]. Eq 14.""")
    reward_collision: float = param(
        -50.0, lo=-1e12, hi=0.0, hi_open=True, source="Eq 14",
        doc="""Reward of a collision (obstacle, off the window, cut corner) [-]. Eq 14.""")
    step_cost: float = param(
        1.0, lo=0.0, hi=1e12, source="Eq 14",
        doc="""Constant cost of every other step (the ``-1`` of Eq 14) [-].""")
    distance_weight: float = param(
        0.2, unit="1/cell", lo=0.0, hi=1e12, source="Eq 14",
        doc="""lambda of Eq 14: cost per cell of Euclidean distance to the sub-goal [1/cell].""")
    clearance_weight: float = param(
        1.0, unit="1/cell", lo=0.0, hi=1e12,
        doc="""Cost per cell of clearance missing below ``clearance_target_cells`` [1/cell]. Ours, not in
        the paper (see module doc); 0 gives Eq 14 exactly.""")
    clearance_target_cells: float = param(
        3.0, unit="cells", lo=0.0, hi=1e12, lo_open=True,
        doc="""Clearance above which a cell costs nothing extra [cells].""")
    q_init: str = param(
        "heuristic", choices=("heuristic", "zero"),
        doc="""Initial Q-table: ``"heuristic"`` (optimistic values of the straight obstacle-free run to
        the sub-goal, see ``_init_q``; ours, learns far faster) or ``"zero"`` (all 0, the textbook
        start; the paper does not say). Either converges to the same Q*.""")
    episodes: int = param(
        2000, lo=1, hi=1_000_000,
        doc="""Cap on learning episodes per segment, each from the sub-start (see ``check_every``).""")
    check_every: int = param(
        50, lo=0, hi=1_000_000,
        doc="""Every this many episodes the greedy route is rolled out; 0 = never (run all episodes).""")
    patience: int = param(
        3, lo=1, hi=1_000,
        doc="""Stop learning once the greedy route has reached the sub-goal, unchanged, at this many
        checks in a row.""")
    max_steps_per_episode: int | None = param(
        None, kind="int", lo=1, hi=10_000_000,
        doc="""Step cap per episode; None = 4 x (window width + height).""")
    window_margin_cells: int = param(
        3, unit="cells", lo=0, hi=10_000,
        doc="""Cells added on each side of the segment's bounding box to make the learning window in the
        first repair round; round ``k`` (0-based) uses ``window_margin_cells * (k + 1)`` (see
        ``repair_rounds``).""")
    repair_rounds: int = param(
        3, lo=1, hi=20,
        doc="""Rounds of :func:`repair_path` (ours; the paper re-plans each segment once, = 1). After a
        round the unsafe segments of the repaired path are found again and those still unsafe are
        re-planned with a wider window and a stronger clearance term (``round_clearance_growth``),
        if the window holds a route whose nodes all keep more clearance than the segment's worst node;
        a later round's route replaces the current one only if it passes the acceptance rule *and*
        improves the route (higher min clearance, or fewer nodes at or below the threshold at the same
        min). Stops early when a round changes nothing. Default 3: on ``tunnel:7`` round 0 leaves 3
        nodes beside a wall, rounds 1-2 remove them; on the paper maps 72 -> 56 unsafe nodes
        (docs/paper-notes.md, "Eq 11-15").""")
    round_clearance_growth: float = param(
        3.0, lo=1.0, hi=100.0,
        doc="""Factor on ``clearance_weight`` per repair round (round ``k`` uses ``clearance_weight *
        round_clearance_growth**k``: 1, 3, 9; ours) [-]. A wider window alone does not help: with
        gamma = 0.9 each extra step of a detour costs about ``(1 - gamma) * reward_goal`` = 10 of
        discounted goal reward, far more than weight 1 saves per wall-side node, so the learned route
        stays by the wall. Weight 9 outweighs it; using it from round 0 on every segment makes learning
        slower and worse (more greedy rollouts that fail), so it is kept for the segments that need it.
        ``clearance_weight = 0`` stays 0 (Eq 14 exactly) in every round.""")
    clearance_target_extra_m: float = param(
        0.1, unit="m", lo=0.0, hi=1e6,
        doc="""Robot safety profile only: the clearance term's target is the robot's ``radius + margin``
        plus this [m] (the paper profile uses ``clearance_target_cells``). Ours.""")
    window_margin_m: float = param(
        0.6, unit="m", lo=0.0, hi=1e6,
        doc="""Robot safety profile only: the first round's window margin [m] (at least
        ``window_margin_cells`` cells), grown per round as ``window_margin_cells`` is; wide enough for a
        route that keeps ``radius + margin`` beside the old one. Ours.""")
    max_window_cells: int = param(
        250_000, unit="cells", lo=4, hi=4_000_000,
        doc="""Largest learning window [cells]; a segment whose window is larger is kept with a reason
        (its Q-table would take 64 bytes per cell).""",
        why="""its Q-table takes 64 bytes per cell: 4 million cells is 256 MB per segment, learned on several
        threads at once""")
    seed: int = param(0, lo=0, hi=2**63 - 1, doc="""Seed of the kernel's generator (mixed with the segment's index).""")
    trace_max_episodes: int = param(
        200, lo=0, hi=100_000,
        doc="""At most this many episodes' trajectories are kept in the trace (evenly spaced, first and
        last included).""")
    trace_max_points: int = param(
        200, lo=2, hi=100_000,
        doc="""Each kept trajectory (and greedy route) is subsampled to at most this many points (ends
        kept). In [2, 100_000].""")
    trace_max_greedy: int = param(
        40, lo=0, hi=10_000,
        doc="""At most this many of the greedy routes rolled out every ``check_every`` episodes are kept in
        the trace (evenly spaced, the last check included), for the studio's "greedy path while
        learning".""")

    def __post_init__(self) -> None:
        validate_params(self)
        if self.max_steps_per_episode is not None and self.episodes * self.max_steps_per_episode > MAX_LEARNING_STEPS:
            raise ValueError(
                f"QLearningParams.episodes = {self.episodes} x max_steps_per_episode = {self.max_steps_per_episode} "
                f"is {self.episodes * self.max_steps_per_episode:,} steps per segment, more than the cap of "
                f"{MAX_LEARNING_STEPS:,}; lower one of them")


MAX_LEARNING_STEPS = 2_000_000_000
"""Most learning steps per segment and round (``episodes * max_steps_per_episode`` when the step cap
is given): tens of seconds of the learning kernel; beyond, one repair takes hours."""


# ---------------------------------------------------------------------------------------------
# numba kernels
# ---------------------------------------------------------------------------------------------


@njit(cache=True, nogil=True)
def _splitmix64(x):
    x = x + np.uint64(0x9E3779B97F4A7C15)
    z = x
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


@njit(cache=True, nogil=True)
def _rand(x):
    """xorshift64*: the next state after the uint64 ``x`` and a float in [0, 1) drawn from it."""
    x ^= x >> np.uint64(12)
    x ^= x << np.uint64(25)
    x ^= x >> np.uint64(27)
    return x, float((x * np.uint64(0x2545F4914F6CDD1D)) >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@njit(cache=True, nogil=True)
def _ring_mask(blocked, x, y):
    """Bit ``j`` set when inner-ring cell ``INNER_RING[j]`` of ``(x, y)`` is blocked or off the window."""
    h, w = blocked.shape
    r = 0
    for j in range(8):
        nx = x + _RING_DX[j]
        ny = y + _RING_DY[j]
        if nx < 0 or ny < 0 or nx >= w or ny >= h or blocked[ny, nx]:
            r |= 1 << j
    return r


@njit(cache=True, nogil=True)
def _transitions(blocked, clear, gx, gy, step_cost, distance_weight, clearance_weight, clearance_target):
    """Eq 13 and Eq 14 tabulated: next state (-1 = collision) and reward of each (cell, action).

    A move is legal by the planners' rule (:data:`_REQUIRED`, from :func:`legality_masks`), with the
    window's edge as the map's edge."""
    h, w = blocked.shape
    n = h * w
    nxt = np.full((n, 8), -1, np.int32)
    rew = np.zeros((n, 8), np.float64)
    enter = np.empty(n, np.float64)  # Eq 14's "otherwise" reward, charged on the cell entered
    for y in range(h):
        for x in range(w):
            d = math.sqrt(float((x - gx) * (x - gx) + (y - gy) * (y - gy)))
            short = clearance_target - clear[y, x]
            r = -step_cost - distance_weight * d
            if short > 0.0:
                r -= clearance_weight * short
            enter[y * w + x] = r
    for y in range(h):
        for x in range(w):
            if blocked[y, x]:
                continue
            s = y * w + x
            ring = _ring_mask(blocked, x, y)
            for a in range(8):
                if ring & _REQUIRED[a]:
                    continue  # into an obstacle or off the window, or a diagonal past a blocked corner
                t = (y + _DY[a]) * w + x + _DX[a]
                nxt[s, a] = t
                rew[s, a] = enter[t]
    return nxt, rew


@njit(cache=True, nogil=True)
def _init_q(nxt, rew, goal, width, gamma, step_cost, lam, r_goal, r_col):
    """Optimistic Q-table from the obstacle-free, clearance-free straight run to the goal.

    ``V0(k)`` for a cell ``k`` king moves (Chebyshev distance) from the goal: ``V0(1) = r_goal``,
    ``V0(k) = -step_cost - lam * (k - 1) + gamma * V0(k - 1)`` (the cell entered next is at
    least ``k - 1`` cells from the goal, and its Euclidean distance is at least that). Every real
    route is at least as long and pays at least as much, so ``V0 >= V*``: the table is optimistic,
    and the greedy agent heads for the goal and learns where walls and clearance cost more.
    ``Q0(s, a) = r(s, a) + gamma * V0(s')``, with ``s' = s`` and ``r = r_col`` on a collision.
    """
    n = nxt.shape[0]
    gx = goal % width
    gy = goal // width
    kmax = 0
    cheb = np.empty(n, np.int64)
    for s in range(n):
        k = max(abs(s % width - gx), abs(s // width - gy))
        cheb[s] = k
        if k > kmax:
            kmax = k
    v = np.zeros(kmax + 1, np.float64)
    if kmax >= 1:
        v[1] = r_goal
    for k in range(2, kmax + 1):
        v[k] = -step_cost - lam * (k - 1) + gamma * v[k - 1]
    q = np.zeros((n, 8), np.float64)
    for s in range(n):
        for a in range(8):
            t = nxt[s, a]
            if t < 0:
                q[s, a] = r_col + gamma * v[cheb[s]]
            elif t == goal:
                q[s, a] = r_goal
            else:
                q[s, a] = rew[s, a] + gamma * v[cheb[t]]
    return q


@njit(cache=True, nogil=True)
def _reachable(nxt, start, goal):
    """Breadth-first search over the tabulated moves: True if ``goal`` is reachable from ``start``."""
    n = nxt.shape[0]
    seen = np.zeros(n, np.bool_)
    queue = np.empty(n, np.int32)
    queue[0] = start
    seen[start] = True
    head, tail = 0, 1
    while head < tail:
        s = queue[head]
        head += 1
        if s == goal:
            return True
        for a in range(8):
            t = nxt[s, a]
            if t >= 0 and not seen[t]:
                seen[t] = True
                queue[tail] = t
                tail += 1
    return False


@njit(cache=True, nogil=True)
def _safe_route_exists(blocked, clear, thr, sx, sy, gx, gy):
    """Breadth-first search over legal king moves (no corner cutting past ``blocked``) that enter
    only cells with ``clear > thr`` (the goal excepted): True if one joins start to goal."""
    h, w = blocked.shape
    seen = np.zeros((h, w), np.bool_)
    qx = np.empty(h * w, np.int32)
    qy = np.empty(h * w, np.int32)
    qx[0], qy[0] = sx, sy
    seen[sy, sx] = True
    head, tail = 0, 1
    while head < tail:
        x, y = qx[head], qy[head]
        head += 1
        if x == gx and y == gy:
            return True
        ring = _ring_mask(blocked, x, y)
        for a in range(8):
            if ring & _REQUIRED[a]:
                continue
            nx, ny = x + _DX[a], y + _DY[a]
            if seen[ny, nx]:
                continue
            if clear[ny, nx] <= thr and not (nx == gx and ny == gy):
                continue
            seen[ny, nx] = True
            qx[tail], qy[tail] = nx, ny
            tail += 1
    return False


@njit(cache=True, nogil=True)
def _greedy(amax, nxt, start, goal, seen, out):
    """Greedy rollout from ``start`` along the first best action of each state (``amax``, kept by
    :func:`_learn`), into the caller's buffers: ``out[:m]`` is the route. Returns ``(m, status)``:
    0 reached the goal, 1 collision, 2 revisited a cell. ``seen`` must be all False and is left so."""
    s = start
    out[0] = s
    m = 1
    seen[s] = True
    status = 0
    while s != goal:
        t = nxt[s, amax[s]]
        if t < 0:
            status = 1
            break
        if seen[t]:
            status = 2
            break
        seen[t] = True
        out[m] = t
        m += 1
        s = t
    for i in range(m):
        seen[out[i]] = False
    return m, status


@njit(cache=True, nogil=True)
def _thin(ids, lens, eps, n):
    """Keep every other stored route (in place, valid points only); returns how many remain."""
    half = 0
    for i in range(0, n, 2):
        for j in range(lens[i]):
            ids[half, j] = ids[i, j]
        lens[half] = lens[i]
        eps[half] = eps[i]
        half += 1
    return half


@njit(cache=True, nogil=True)
def _store(ids, lens, eps, k, e, traj, m):
    """Write trajectory ``traj[:m]`` (window state ids) of episode ``e`` into slot ``k``, subsampled
    to the buffer's width (ends kept). Only the valid points are written: :func:`_cells` pads."""
    max_pts = ids.shape[1]
    n = m if m <= max_pts else max_pts
    if m <= max_pts:
        for i in range(n):
            ids[k, i] = traj[i]
    else:
        for i in range(n):
            ids[k, i] = traj[int(round(i * (m - 1) / (max_pts - 1)))]
    lens[k] = n
    eps[k] = e


@njit(cache=True, nogil=True)
def _cells(ids, lens, n, width, x0, y0):
    """The first ``n`` stored routes as grid cells ``[x, y]`` (window offset added), zero-padded past
    each one's length to the longest: ``(n, P, 2)``, ``P = max(lens[:n])``."""
    p = 0
    for k in range(n):
        p = max(p, lens[k])
    out = np.zeros((n, p, 2), np.int32)
    for k in range(n):
        for i in range(lens[k]):
            v = ids[k, i]
            y = v // width
            out[k, i, 0] = v - y * width + x0
            out[k, i, 1] = y + y0
    return out


# ---------------------------------------------------------------------------------------------
# Eq 15's row update as one vector operation (update_row, a numba intrinsic)
# ---------------------------------------------------------------------------------------------
# Kept in this file so that numba's on-disk cache of _learn, which is keyed on this file alone,
# follows every edit of it.
#
# One Q-learning update of a Q-table row and the row's greedy summary, as one vector operation.
#
# :func:`update_row` is the inner step of :func:`core.safety.qlearning._learn` (Eq 15): it sets
# ``q[s, a] = old + alpha * (target - old)`` and returns, for the updated row, the maximum over the 8
# actions, the first action holding it, and whether any value equals the running maximum of the
# values before it (a *tie*, where the greedy choice has to draw from the generator). It is a numba
# intrinsic written in LLVM IR: the row (8 doubles) is loaded once as a vector *before* the store,
# the new value is inserted into the register, and the maximum and the tie test are a 3-step prefix
# maximum over the lanes. The plain loop (store, then reload and scan the row element by element)
# gives the same values; this form avoids reloading a row just written (a wide load the processor
# cannot forward from the narrower store) and some 50 scalar instructions per learning step: on the
# learning runs of the 10 paper maps, 20 ns per step became 15 ns. ``tests/test_qlearning.py``
# checks it against the plain loop on random rows, ties included; the repairs stay the same bit for
# bit.
#
# Semantics, the plain loop's: ``max`` is the maximum (the plain loop keeps the first maximal entry,
# this one may keep a later equal one: the same number, only a zero's sign could differ);
# ``argmax`` is the first index
# whose value equals the maximum, which is the plain loop's choice whenever ``tie`` is False (then
# the maximum is unique); ``tie`` is ``any(row[b] == max(row[:b]) for b in 1..7)``.


def _update_row(typingctx, q, s, a, alpha, target):
    """``q[s, a] += alpha * (target - q[s, a])``; returns ``(max, argmax, tie)`` of row ``s`` after it.

    ``q`` is a C-contiguous ``(n, 8)`` float64 array; ``s`` and ``a`` are integers (``0 <= a < 8``,
    not checked, as in the plain loop with bounds checks off); ``alpha`` and ``target`` floats."""
    if not (isinstance(q, types.Array) and q.ndim == 2 and q.dtype == types.float64 and q.layout == "C"):
        return None
    sig = types.Tuple((types.float64, types.int64, types.boolean))(q, s, a, alpha, target)

    def codegen(context, builder, signature, args):
        q_ty, s_ty, a_ty, alpha_ty, target_ty = signature.args
        ary = context.make_array(q_ty)(context, builder, args[0])
        row = context.cast(builder, args[1], s_ty, types.intp)
        col = context.cast(builder, args[2], a_ty, types.intp)
        al = context.cast(builder, args[3], alpha_ty, types.float64)
        tg = context.cast(builder, args[4], target_ty, types.float64)
        f64 = ir.DoubleType()
        v8 = ir.VectorType(f64, 8)
        i32 = ir.IntType(32)
        i8 = ir.IntType(8)
        base = builder.gep(ary.data, [builder.mul(row, ir.Constant(row.type, 8))])
        v = builder.load(builder.bitcast(base, v8.as_pointer()), align=8)
        lane = builder.trunc(col, i32)
        old = builder.extract_element(v, lane)
        new = builder.fadd(old, builder.fmul(al, builder.fsub(tg, old)))  # Eq 15, same operations
        builder.store(new, builder.gep(base, [col]))
        v = builder.insert_element(v, new, lane)

        ninf = ir.Constant(v8, [float("-inf")] * 8)

        def shift(x, k):  # lane i <- lane i - k, -inf shifted in
            return builder.shuffle_vector(x, ninf, ir.Constant(ir.VectorType(i32, 8), [i - k if i >= k else 8 for i in range(8)]))

        pre = v  # inclusive prefix maximum
        for k in (1, 2, 4):
            sh = shift(pre, k)
            pre = builder.select(builder.fcmp_ordered(">", sh, pre), sh, pre)
        before = shift(pre, 1)  # maximum of the lanes before each lane (-inf for lane 0)
        tie = builder.icmp_unsigned("!=", builder.bitcast(builder.fcmp_ordered("==", v, before), i8), ir.Constant(i8, 0))
        best = builder.extract_element(pre, ir.Constant(i32, 7))
        splat = builder.shuffle_vector(builder.insert_element(ir.Constant(v8, ir.Undefined), best, ir.Constant(i32, 0)),
                                       ir.Constant(v8, ir.Undefined), ir.Constant(ir.VectorType(i32, 8), [0] * 8))
        hits = builder.bitcast(builder.fcmp_ordered("==", v, splat), i8)
        cttz = builder.module.declare_intrinsic("llvm.cttz", [i8], fnty=ir.FunctionType(i8, [i8, ir.IntType(1)]))
        first = builder.zext(builder.call(cttz, [hits, ir.Constant(ir.IntType(1), 0)]), ir.IntType(64))
        return context.make_tuple(builder, signature.return_type, [best, first, tie])

    return sig, codegen


update_row: Any = intrinsic(_update_row)
"""``update_row(q, s, a, alpha, target) -> (max, argmax, tie)``, callable from numba code only."""


@njit(cache=True, nogil=True, inline="always")
def _scan(q, s, vmax, amax, tie):
    """Row ``s`` of ``q``: its maximum, the first action holding it (the greedy rollout's choice, and
    the learning step's when no value ties), and whether any value equals the running maximum of the
    values before it (a tie, where :func:`_learn`'s greedy choice draws from the generator). The
    initial summary; each update then comes from :func:`update_row`."""
    best = q[s, 0]
    a = 0
    t = False
    for b in range(1, 8):
        v = q[s, b]
        t |= v == best
        gt = v > best
        a = b if gt else a
        best = v if gt else best
    vmax[s] = best
    amax[s] = a
    tie[s] = t


@njit(cache=True, nogil=True)
def _learn(
    nxt, rew, start, goal, episodes, max_steps, alpha, gamma, eps0, eps_decay, eps_min,
    r_goal, r_col, seed, n_keep, max_pts, width, x0, y0, check_every, patience, q0, n_gkeep,
):
    """Eq 15 over at most ``episodes`` episodes from ``start``.

    ``q0`` is the initial Q-table (updated in place). Returns ``(q, returns, lengths, tr_pts, tr_len,
    tr_ep, n_tr, ran, g_pts, g_len, g_ep, vmax, amax)``. Every ``check_every``
    episodes (0 = never) the greedy route is rolled out; learning stops once it has reached the
    goal along the same route at ``patience`` checks in a row (``ran`` episodes were run). The
    trace keeps at most ``n_keep`` evenly spaced episodes: every ``stride``-th one, and when the
    buffer is full every other kept one is dropped and the stride doubles; the last episode is
    always kept. Trajectories are written as grid cells (window offset ``x0, y0`` added). The
    greedy routes of the checks are kept the same way (at most ``n_gkeep``, the last check always
    kept), each with the index of the episode after which it was rolled out: ``(g_pts, g_len, g_ep)``
    are returned after ``ran``. ``vmax``/``amax`` are the final table's maximum and first best
    action per state (what the greedy rollout and the policy read).
    """
    q = q0
    # Per state, kept up to date with q (only row s changes at a step, and it is rescanned then):
    # vmax = max_a Q(s, a); amax = the first action with that value; tie = some Q(s, b) equals the
    # maximum of Q(s, 0..b-1), so the greedy choice must draw (see _scan). The greedy step then
    # reads one cached action instead of scanning the row on the path from one state to the next.
    vmax = np.empty(q.shape[0], np.float64)
    amax = np.empty(q.shape[0], np.int64)
    tie = np.empty(q.shape[0], np.bool_)
    for s in range(q.shape[0]):
        _scan(q, s, vmax, amax, tie)
    returns = np.zeros(episodes, np.float64)
    lengths = np.zeros(episodes, np.int32)
    n_keep = min(n_keep, episodes)
    max_pts = min(max_pts, max_steps + 1)
    tr_ids = np.empty((n_keep, max_pts), np.int32)  # state ids; cells at the end (_cells)
    tr_len = np.zeros(n_keep, np.int32)
    tr_ep = np.zeros(n_keep, np.int32)
    n_tr = 0
    stride = 1
    traj = np.empty(max_steps + 1, np.int32)
    state = _splitmix64(np.uint64(seed))
    if state == np.uint64(0):
        state = np.uint64(0x9E3779B97F4A7C15)
    n_checks = episodes // check_every if check_every > 0 else 0
    n_gkeep = min(n_gkeep, n_checks)
    g_ids = np.empty((n_gkeep, max_pts), np.int32)
    g_len = np.zeros(n_gkeep, np.int32)
    g_ep = np.zeros(n_gkeep, np.int32)
    n_g = 0
    g_stride = 1
    g_cur = np.empty(q.shape[0] + 1, np.int32)  # greedy route of this check (buffers swap per check)
    g_prev = np.empty(q.shape[0] + 1, np.int32)  # and of the previous one
    g_seen = np.zeros(q.shape[0], np.bool_)
    prev_len = 0
    last_check = -1
    eps = eps0
    stable = 0
    ran = episodes
    m = 1
    for e in range(episodes):
        s = start
        g = 0.0
        traj[0] = s
        m = 1
        # the trajectory is kept only if this episode is stored, or may be the last one (learning
        # stops only after a check, or at the cap)
        rec = n_keep > 0 and (e % stride == 0 or e == episodes - 1 or (check_every > 0 and (e + 1) % check_every == 0))
        for _t in range(max_steps):
            # epsilon-greedy action, ties broken uniformly at random
            state, u = _rand(state)
            if u < eps:
                state, u = _rand(state)
                a = int(u * 8.0)
                if a > 7:
                    a = 7
            elif not tie[s]:
                a = amax[s]
            else:  # the rare row with equal values: scan it again, drawing as the tie-break says
                best = q[s, 0]
                a = 0
                ties = 1
                for b in range(1, 8):
                    v = q[s, b]
                    if v > best:
                        best = v
                        a = b
                        ties = 1
                    elif v == best:
                        ties += 1
                        state, u = _rand(state)
                        if u * ties < 1.0:
                            a = b
            t = nxt[s, a]
            done = False
            if t < 0:  # collision: stay, pay
                r = r_col
                t = s
            elif t == goal:
                r = r_goal
                done = True
            else:
                r = rew[s, a]
            if done:
                target = r
            else:
                target = r + gamma * vmax[t]
            # Eq 15, q[s, a] += alpha * (target - q[s, a]), and the row's summary (update_row)
            mq, best_a, has_tie = update_row(q, s, a, alpha, target)
            vmax[s] = mq
            amax[s] = best_a
            tie[s] = has_tie
            g += r
            s = t
            if rec:
                traj[m] = s
            m += 1
            if done:
                break
        returns[e] = g
        lengths[e] = m - 1
        if n_keep > 0 and e % stride == 0:
            if n_tr == n_keep:  # thin: keep every other, double the stride
                n_tr = _thin(tr_ids, tr_len, tr_ep, n_tr)
                stride *= 2
            if e % stride == 0 and n_tr < n_keep:
                _store(tr_ids, tr_len, tr_ep, n_tr, e, traj, m)
                n_tr += 1
        eps = eps * eps_decay
        if eps < eps_min:
            eps = eps_min
        if check_every > 0 and (e + 1) % check_every == 0:
            m_r, status = _greedy(amax, nxt, start, goal, g_seen, g_cur)
            route = g_cur[:m_r]
            c = (e + 1) // check_every - 1
            if n_gkeep > 0:
                last_check = e
                if c % g_stride == 0:
                    if n_g == n_gkeep:  # thin: keep every other, double the stride
                        n_g = _thin(g_ids, g_len, g_ep, n_g)
                        g_stride *= 2
                    if c % g_stride == 0 and n_g < n_gkeep:
                        _store(g_ids, g_len, g_ep, n_g, e, route, route.shape[0])
                        n_g += 1
            same = status == 0 and m_r == prev_len
            if same:
                for i in range(m_r):
                    if g_cur[i] != g_prev[i]:
                        same = False
                        break
            if same:
                stable += 1
            else:
                stable = 1 if status == 0 else 0
            g_cur, g_prev, prev_len = g_prev, g_cur, m_r  # this route is the next check's previous one
            if stable >= patience:
                ran = e + 1
                break
    last = ran - 1
    if n_keep > 0 and (n_tr == 0 or tr_ep[n_tr - 1] != last):
        k = n_tr if n_tr < n_keep else n_keep - 1
        _store(tr_ids, tr_len, tr_ep, k, last, traj, m)
        n_tr = k + 1
    if n_gkeep > 0 and last_check >= 0 and (n_g == 0 or g_ep[n_g - 1] != last_check):
        k = n_g if n_g < n_gkeep else n_gkeep - 1
        _store(g_ids, g_len, g_ep, k, last_check, g_prev, prev_len)  # the last check's route
        n_g = k + 1
    return (q, returns[:ran], lengths[:ran], _cells(tr_ids, tr_len, n_tr, width, x0, y0), tr_len[:n_tr],
            tr_ep[:n_tr], n_tr, ran, _cells(g_ids, g_len, n_g, width, x0, y0), g_len[:n_g], g_ep[:n_g],
            vmax, amax)


@njit(cache=True, nogil=True)
def _solve(blocked, clear, sx, sy, gx, gy, x0, y0, step_cost, distance_weight, clearance_weight,
           clearance_target, gamma, reward_goal, reward_collision, alpha, epsilon, epsilon_decay,
           epsilon_min, episodes, max_steps, seed, check_every, patience, heuristic_init,
           trace_max_episodes, trace_max_points, trace_max_greedy):
    """One segment, start to finish, in one compiled call (Eq 13-15, the greedy rollout, the trace).

    ``blocked``/``clear`` are the window, ``(sx, sy)``/``(gx, gy)`` the sub-start and sub-goal in
    window cells, ``(x0, y0)`` the window's lower-left cell on the map; the rest are the fields of
    :class:`QLearningParams` of the same names (``clearance_weight`` already scaled for the round,
    ``heuristic_init`` = ``q_init == "heuristic"``, ``max_steps`` resolved, ``seed`` mixed with the
    segment). Called with keywords. Releases the GIL, so threads can run segments side by side.
    A first element False (sub-goal unreachable in the window) means nothing else was computed.
    """
    h, w = blocked.shape
    s0, s1 = sy * w + sx, gy * w + gx
    nxt, rew = _transitions(blocked, clear, gx, gy, step_cost, distance_weight, clearance_weight, clearance_target)
    if not _reachable(nxt, s0, s1):
        e32 = np.zeros(0, np.int32)
        return (False, np.zeros((0, 0), np.int8), np.zeros((0, 0), np.float32), np.zeros(0, np.float32),
                e32, np.zeros((0, 0, 2), np.int32), e32, e32, np.zeros((0, 2), np.int64), 0,
                np.zeros((0, 0, 2), np.int32), e32, e32, np.inf)
    if heuristic_init:
        q = _init_q(nxt, rew, s1, w, gamma, step_cost, distance_weight, reward_goal, reward_collision)
    else:
        q = np.zeros((h * w, 8), np.float64)
    q, returns, lengths, tr_pts, tr_len, tr_ep, _n, _ran, g_pts, g_len, g_ep, vmax, amax = _learn(
        nxt, rew, s0, s1, episodes, max_steps, alpha, gamma, epsilon, epsilon_decay, epsilon_min,
        reward_goal, reward_collision, seed, trace_max_episodes, trace_max_points, w, x0, y0,
        check_every, patience, q, trace_max_greedy,
    )
    # the greedy route and policy from the learner's per-state summary (first best action, maximum)
    states = np.empty(h * w + 1, np.int32)
    m, status = _greedy(amax, nxt, s0, s1, np.zeros(h * w, np.bool_), states)
    route = np.empty((m, 2), np.int64)  # grid cells [x, y]
    for i in range(m):
        route[i, 0] = states[i] % w + x0
        route[i, 1] = states[i] // w + y0
    new_min = np.inf  # the route's min clearance strictly between its end points (the acceptance rule)
    for i in range(1, m - 1):
        c = clear[states[i] // w, states[i] % w]
        if c < new_min:
            new_min = c
    policy = np.full((h, w), -1, np.int8)
    max_q = np.full((h, w), np.nan, np.float32)
    for y in range(h):
        for x in range(w):
            if blocked[y, x]:
                continue
            s = y * w + x
            policy[y, x] = amax[s]
            max_q[y, x] = vmax[s]
    return (True, policy, max_q, returns.astype(np.float32), lengths, tr_pts, tr_len, tr_ep, route, status, g_pts,
            g_len, g_ep, new_min)


# ---------------------------------------------------------------------------------------------
# results
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class QLearningTrace:
    """What the studio animates for one segment's learning; bounded in size by the params.

    Coordinates are grid cells ``[x, y]`` (not window-relative). ``points[i, :lengths[i]]`` is the
    trajectory of episode ``episodes[i]``, subsampled to at most ``trace_max_points`` points.
    ``policy[y, x]`` / ``max_q[y, x]`` are indexed relative to the window's lower-left corner
    ``(window[0], window[1])``.
    """

    window: tuple[int, int, int, int] = (0, 0, -1, -1)
    """``(x0, y0, x1, y1)`` inclusive cell bounds of the learning window."""
    returns: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float32))
    """Undiscounted return of every episode, ``(E,)``."""
    episode_lengths: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int32))
    """Steps taken in every episode, ``(E,)``."""
    episodes: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int32))
    """Indices of the episodes whose trajectories are kept, ``(K,)``."""
    points: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 2), np.int32))
    """``(K, P, 2)`` kept trajectories, padded with zeros past ``lengths``; ``P = max(lengths)``
    (at most ``trace_max_points``)."""
    lengths: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int32))
    """``(K,)`` number of valid points of each kept trajectory."""
    policy: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), np.int8))
    """``(h, w)`` greedy action (index into :data:`ACTIONS`) per window cell; -1 on obstacles."""
    max_q: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), np.float32))
    """``(h, w)`` max over actions of Q per window cell; NaN on obstacles."""
    greedy_episodes: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int32))
    """``(G,)`` increasing: the episode after which each kept greedy route was rolled out (every
    ``check_every`` episodes; at most ``trace_max_greedy`` kept, the last check included)."""
    greedy_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 2), np.int32))
    """``(G, P, 2)`` the greedy routes from the sub-start (reaching the sub-goal or not: it ends
    where the greedy policy hit a wall or looped), subsampled to ``trace_max_points``; padded with
    zeros past ``greedy_lengths``, ``P = max(greedy_lengths)``."""
    greedy_lengths: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int32))
    """``(G,)`` number of valid points of each kept greedy route."""

    def __post_init__(self) -> None:
        for name in ("returns", "episode_lengths", "episodes", "points", "lengths", "policy", "max_q",
                     "greedy_episodes", "greedy_points", "greedy_lengths"):
            object.__setattr__(self, name, readonly(np.asarray(getattr(self, name))))

    @classmethod
    def _own(cls, **fields) -> "QLearningTrace":
        """A trace of arrays nothing else holds (the learner's fresh C-contiguous output): made
        read-only in place, without the checks of ``__init__``. Every field must be given."""
        t = object.__new__(cls)
        for name, v in fields.items():
            if name != "window":
                v.flags.writeable = False
        t.__dict__.update(fields)
        return t

    def trajectory(self, i: int) -> np.ndarray:
        """The ``i``-th kept trajectory as an ``(n, 2)`` array of cells."""
        return self.points[i, : int(self.lengths[i])]

    def greedy_index_at(self, episode: int) -> int:
        """Index of the latest kept greedy route rolled out at or before ``episode``; -1 if none."""
        return int(np.searchsorted(self.greedy_episodes, int(episode), side="right")) - 1

    def greedy_route(self, i: int) -> np.ndarray:
        """The ``i``-th kept greedy route as an ``(n, 2)`` array of cells."""
        return self.greedy_points[i, : int(self.greedy_lengths[i])]


@dataclass(frozen=True)
class SegmentRepair:
    """The outcome of re-planning one unsafe segment."""

    segment: UnsafeSegment
    """The segment, as found on the path given to :func:`replan_segment`."""
    accepted: bool
    """True when the learned route replaced the old one."""
    reason: str
    """Why the old route was kept ("" when accepted)."""
    old_cells: np.ndarray
    """``(k, 2)`` the old route, sub-start to sub-goal inclusive."""
    new_cells: np.ndarray
    """``(m, 2)`` the greedy rollout, sub-start first (reaching the sub-goal or not); empty if no
    learning ran."""
    old_min_clearance_cells: float
    """Min clearance of the old route's replaceable nodes (strictly between the end points) [cells]."""
    new_min_clearance_cells: float
    """Min clearance of the rollout's nodes strictly between the end points [cells] (inf if none;
    NaN if no learning ran)."""
    time_s: float
    """Wall time of this repair [s]."""
    trace: QLearningTrace = field(default_factory=QLearningTrace)
    round: int = 0
    """Repair round (0 = the first pass on the given path; ``k`` = a segment still unsafe after
    round ``k - 1``, found on the path that round produced, window margin ``k + 1`` times the first
    round's)."""

    @property
    def cells(self) -> np.ndarray:
        """The route in effect, sub-start to sub-goal inclusive: new if accepted, else old."""
        return self.new_cells if self.accepted else self.old_cells

    def __post_init__(self) -> None:
        object.__setattr__(self, "old_cells", readonly(np.asarray(self.old_cells, np.int64).reshape(-1, 2)))
        object.__setattr__(self, "new_cells", readonly(np.asarray(self.new_cells, np.int64).reshape(-1, 2)))

    def to_dict(self) -> dict:
        """Plain-JSON summary (without the trace arrays)."""

        def f(v: float):
            return None if not math.isfinite(v) else v

        return {
            "segment": self.segment.to_dict(),
            "accepted": self.accepted,
            "reason": self.reason,
            "old_cells": self.old_cells.tolist(),
            "new_cells": self.new_cells.tolist(),
            "old_min_clearance_cells": f(self.old_min_clearance_cells),
            "new_min_clearance_cells": f(self.new_min_clearance_cells),
            "window": list(self.trace.window),
            "time_s": self.time_s,
            "round": self.round,
        }


@dataclass(frozen=True)
class RepairResult:
    """All unsafe segments of a path, each one's repair, and the repaired path."""

    original_cells: np.ndarray
    """``(N, 2)`` the path given."""
    path_cells: np.ndarray
    """``(M, 2)`` the repaired path (loops cut, see :func:`remove_loops`)."""
    segments: tuple[UnsafeSegment, ...]
    """Unsafe segments re-planned, round by round: round 0's are those of the original path, in
    order; round ``k``'s were found on the path after round ``k - 1`` (``repairs[i].round``)."""
    repairs: tuple[SegmentRepair, ...]
    """One repair per segment, same order."""
    loops_removed: int
    """Nodes dropped by cutting loops where repaired routes crossed the path."""
    time_s: float
    """Wall time of all repairs [s]."""
    rounds: int = 1
    """Repair rounds that ran (``<= params.repair_rounds``)."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "original_cells", readonly(np.asarray(self.original_cells, np.int64).reshape(-1, 2)))
        object.__setattr__(self, "path_cells", readonly(np.asarray(self.path_cells, np.int64).reshape(-1, 2)))

    @property
    def n_accepted(self) -> int:
        """Number of segments whose learned route was accepted."""
        return sum(r.accepted for r in self.repairs)


# ---------------------------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------------------------


def remove_loops(path_cells: np.ndarray) -> np.ndarray:
    """Cut every loop: when a cell appears again, drop everything between its two visits.

    Only nodes are removed and each remaining step is a step of the input, so legality is kept and
    no node's clearance can fall.
    """
    p = np.asarray(path_cells, np.int64).reshape(-1, 2)
    if len(p) < 2:
        return p.copy()
    lo = p.min(axis=0)
    key = (p[:, 1] - lo[1]) * (int(p[:, 0].max() - lo[0]) + 1) + (p[:, 0] - lo[0])
    return p[_kept_nodes(key)]


@njit(cache=True)
def _kept_nodes(key):
    """Indices of the nodes :func:`remove_loops` keeps, for one int key per cell: walk the path,
    and at a cell already on the kept route cut the route back to its first visit."""
    pos = Dict.empty(types.int64, types.int64)  # key -> its index in the kept route
    out = np.empty(len(key), np.int64)
    m = 0
    for i in range(len(key)):
        k = key[i]
        j = pos.get(k, -1)
        if j >= 0:
            for d in range(j + 1, m):
                pos.pop(key[out[d]])
            m = j + 1
            continue
        pos[k] = m
        out[m] = i
        m += 1
    return out[:m]


_NO_CELLS = readonly(np.zeros((0, 2), np.int64))
_NO_TRACE = QLearningTrace()


# ---------------------------------------------------------------------------------------------
# public API
# ---------------------------------------------------------------------------------------------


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


def _field(grid: GridMap, clearance: np.ndarray | None) -> np.ndarray:
    if clearance is None:
        return grid.clearance_cells
    c = np.asarray(clearance, dtype=np.float64)
    if c.shape != grid.shape:
        raise ValueError(f"clearance field shape {c.shape} does not match the map's {grid.shape}")
    return c


@dataclass(slots=True)
class _Job:
    """One segment's learning, prepared in Python (:func:`_prepare`) so that :func:`_run` is only
    compiled code (no GIL) and :func:`_finish` turns its output into a :class:`SegmentRepair`."""

    segment: UnsafeSegment
    round_index: int
    old: np.ndarray
    old_min: float
    window: tuple[int, int, int, int]
    blocked: np.ndarray = None  # type: ignore[assignment]
    clear: np.ndarray = None  # type: ignore[assignment]
    start: tuple[int, int] = (0, 0)
    goal: tuple[int, int] = (0, 0)
    safe_threshold: float | None = None
    improve: tuple[float, bool] | None = None  # later rounds: (threshold [cells], strict) of the "improves" rule
    x0: int = 0
    y0: int = 0
    max_steps: int = 0
    seed: int = 0
    kwargs: dict = None  # type: ignore[assignment]  # the params' and round's keywords (_kernel_kwargs)
    time_s: float = 0.0  # wall time spent on this segment so far [s]
    out: tuple | None = None  # _solve's output; None when the safe-route check said no


def _keep(job: _Job, reason: str, new=None, new_min: float = math.nan, trace: QLearningTrace | None = None,
          t0: float = 0.0) -> SegmentRepair:
    return SegmentRepair(
        segment=job.segment, accepted=False, reason=reason, old_cells=job.old,
        new_cells=_NO_CELLS if new is None else new, old_min_clearance_cells=job.old_min,
        new_min_clearance_cells=new_min, time_s=job.time_s + time.perf_counter() - t0,
        trace=_NO_TRACE if trace is None else trace, round=job.round_index,
    )


def _prepare(grid: GridMap, p: np.ndarray, segs: Sequence[UnsafeSegment], params: QLearningParams,
             round_index: int, thresholds: Sequence[float | None], *,
             clearance: np.ndarray, improve: tuple[float, bool] | None = None) -> list[SegmentRepair | _Job]:
    """The Python half of the re-plan of each segment of ``segs`` (segments of the path ``p``)
    before learning: the window and the kernel's arguments (a :class:`_Job`), or the final
    :class:`SegmentRepair` when there is nothing to learn. Every segment's old route bounds and min
    clearance come from one pass over the path (``reduceat``).

    ``round_index`` scales the window margin by ``round_index + 1`` (linear growth, as
    ``QLearningParams.window_margin_cells`` says; ours, the paper has no window) and the clearance
    weight by ``round_clearance_growth**round_index`` and is mixed into the seed (round 0 is
    :func:`replan_segment` itself). With a threshold (``thresholds[i]`` not None) segment ``i`` is
    kept, without learning, unless the window holds a route whose every node between the end points
    has a clearance above it (later rounds: nothing left to gain). ``improve`` (later rounds of
    :func:`repair_path`: its segment threshold and ``strict``) makes :func:`_finish` keep an
    accepted route that does not improve on the current one."""
    t0 = time.perf_counter()
    n_seg = len(segs)
    if n_seg == 0:
        return []
    ss = np.fromiter((s.sub_start_index for s in segs), np.int64, n_seg)
    sg = np.fromiter((s.sub_goal_index for s in segs), np.int64, n_seg)
    # reduceat over [ss, sg] (old route, inclusive) and [ss + 1, sg) (its replaceable nodes); one
    # extra row so that the index len(p) is valid. A pair with i >= j gives row i: only for the
    # routes with nothing to re-plan (sg - ss < 2), whose minimum is then set to inf.
    ext = np.concatenate([p, p[-1:]])
    bounds = np.stack([ss, sg + 1], axis=1).ravel()
    lo = np.minimum.reduceat(ext, bounds, axis=0)[0::2].tolist()
    hi = np.maximum.reduceat(ext, bounds, axis=0)[0::2].tolist()
    cv = np.append(clearance[p[:, 1], p[:, 0]], math.inf)
    mins = np.minimum.reduceat(cv, np.stack([ss + 1, sg], axis=1).ravel())[0::2]
    mins[sg - ss < 2] = math.inf
    old_mins = mins.tolist()
    m = int(params.window_margin_cells) * (round_index + 1)
    kw = _kernel_kwargs(params, round_index)
    w_max, h_max = grid.width - 1, grid.height - 1
    occ = grid.occupancy
    shared = (time.perf_counter() - t0) / n_seg  # the one pass, shared out
    out: list[SegmentRepair | _Job] = []
    for k, segment in enumerate(segs):
        t1 = time.perf_counter()
        a, b = int(ss[k]), int(sg[k])
        (lx, ly), (hx, hy) = lo[k], hi[k]
        x0, y0 = max(0, lx - m), max(0, ly - m)
        x1, y1 = min(w_max, hx + m), min(h_max, hy + m)
        win = (x0, y0, x1, y1)
        job = _Job(segment, round_index, p[a : b + 1], old_mins[k], win, time_s=shared)
        if b - a < 2:
            out.append(_keep(job, "nothing to re-plan: the unsafe run is only the fixed start or goal node", t0=t1))
            continue
        n_win = (x1 - x0 + 1) * (y1 - y0 + 1)
        if n_win > params.max_window_cells:
            out.append(_keep(job, f"window of {n_win} cells exceeds max_window_cells={params.max_window_cells}",
                             trace=_window_only(win), t0=t1))
            continue
        job.blocked = np.ascontiguousarray(occ[y0 : y1 + 1, x0 : x1 + 1])
        job.clear = np.ascontiguousarray(clearance[y0 : y1 + 1, x0 : x1 + 1])  # inf (no obstacle) is fine: never short
        h, w = y1 - y0 + 1, x1 - x0 + 1
        job.max_steps = int(params.max_steps_per_episode) if params.max_steps_per_episode is not None else 4 * (w + h)
        job.seed = (int(params.seed) * 0x9E3779B1 + 0x632BE5AB * (segment.first_index + 1) + 0x2545F491 * round_index) % (2**63)
        job.start = (segment.sub_start[0] - x0, segment.sub_start[1] - y0)
        job.goal = (segment.sub_goal[0] - x0, segment.sub_goal[1] - y0)
        thr = thresholds[k]
        job.safe_threshold = None if thr is None else float(thr)
        job.x0, job.y0, job.kwargs, job.improve = x0, y0, kw, improve
        job.time_s += time.perf_counter() - t1
        out.append(job)
    return out


def _kernel_kwargs(params: QLearningParams, round_index: int) -> dict:
    """:func:`_solve`'s keywords that depend on the params and the round only (cached)."""
    key = (params, round_index)
    got = _KWARGS.get(key)
    if got is None:
        got = dict(
            step_cost=float(params.step_cost), distance_weight=float(params.distance_weight),
            clearance_weight=float(params.clearance_weight * params.round_clearance_growth**round_index),
            clearance_target=float(params.clearance_target_cells), gamma=float(params.gamma),
            reward_goal=float(params.reward_goal), reward_collision=float(params.reward_collision),
            alpha=float(params.alpha), epsilon=float(params.epsilon), epsilon_decay=float(params.epsilon_decay),
            epsilon_min=float(params.epsilon_min), episodes=int(params.episodes),
            check_every=int(params.check_every), patience=int(params.patience),
            heuristic_init=params.q_init == "heuristic", trace_max_episodes=int(params.trace_max_episodes),
            trace_max_points=int(params.trace_max_points), trace_max_greedy=int(params.trace_max_greedy),
        )
        if len(_KWARGS) > 64:
            _KWARGS.clear()
        _KWARGS[key] = got
    return got


_KWARGS: dict[tuple[QLearningParams, int], dict] = {}


def _window_only(win: tuple[int, int, int, int]) -> QLearningTrace:
    """An empty trace that names its window (no learning ran); shares the empty read-only arrays."""
    t = copy.copy(_NO_TRACE)
    object.__setattr__(t, "window", win)
    return t


def _run(job: _Job) -> None:
    """The compiled half (releases the GIL; safe on any thread): the safe-route check of later
    rounds, then :func:`_solve`. Writes ``job.out`` and adds its wall time to ``job.time_s``."""
    t0 = time.perf_counter()
    (sx, sy), (gx, gy) = job.start, job.goal
    if job.safe_threshold is not None and not _safe_route_exists(
            job.blocked, job.clear, job.safe_threshold + 1e-9, sx, sy, gx, gy):
        job.out = None
    else:
        job.out = _solve(job.blocked, job.clear, sx, sy, gx, gy, x0=job.x0, y0=job.y0, max_steps=job.max_steps,
                         seed=job.seed, **job.kwargs)
    job.time_s += time.perf_counter() - t0


def _finish(job: _Job, clearance: np.ndarray) -> SegmentRepair:
    """The Python half after learning: the greedy route, its clearance and the acceptance rule."""
    t0 = time.perf_counter()
    win = job.window
    if job.out is None:
        assert job.safe_threshold is not None
        return _keep(job, f"no route in the round {job.round_index} window keeps a clearance above "
                          f"{job.safe_threshold:.2f} cells", trace=_window_only(win), t0=t0)
    (ok, policy, max_q, returns, lengths, tr_pts, tr_len, tr_ep, new, status, g_pts, g_len, g_ep, route_min) = job.out
    if not ok:
        return _keep(job, "no collision-free route in the window", trace=_window_only(win), t0=t0)
    trace = QLearningTrace._own(
        window=win, returns=returns, episode_lengths=lengths, episodes=tr_ep,
        points=tr_pts, lengths=tr_len, policy=policy, max_q=max_q,
        greedy_episodes=g_ep, greedy_points=g_pts, greedy_lengths=g_len,
    )
    new_min = float(route_min) if status == 0 else math.nan  # the window's clearance is the field's
    if status != 0:
        why = "it hit an obstacle or the window edge" if status == 1 else "it ran into a loop"
        return _keep(job, f"greedy rollout did not reach the sub-goal ({why})", new, new_min, trace, t0=t0)
    if new_min < job.old_min - 1e-9:
        return _keep(job, f"new segment's min clearance {new_min:.2f} < old {job.old_min:.2f}", new, new_min, trace,
                     t0=t0)
    if job.improve is not None:  # a later round: the route must also improve on the current one
        thr, strict = job.improve
        n_old, n_new = _n_unsafe(clearance, job.old[1:-1], thr, strict), _n_unsafe(clearance, new[1:-1], thr, strict)
        if not (new_min > job.old_min + 1e-9 or (new_min >= job.old_min - 1e-9 and n_new < n_old)):
            return _keep(job, f"round {job.round_index} route does not improve on the current one (min clearance "
                              f"{new_min:.2f} vs {job.old_min:.2f}, {n_new} vs {n_old} nodes <= threshold)",
                         new, new_min, trace, t0=t0)
    return SegmentRepair(
        segment=job.segment, accepted=True, reason="", old_cells=job.old, new_cells=new,
        old_min_clearance_cells=job.old_min, new_min_clearance_cells=new_min,
        time_s=job.time_s + time.perf_counter() - t0, trace=trace, round=job.round_index,
    )


def _n_unsafe(clearance: np.ndarray, cells: np.ndarray, thr: float, strict: bool) -> int:
    """Nodes of ``cells`` at or below the segment threshold (below it when ``strict``), as
    :func:`~core.safety.segments.find_unsafe_segments` counts them."""
    if len(cells) == 0:
        return 0
    c = clearance[cells[:, 1], cells[:, 0]]
    return int(np.count_nonzero(c < thr - 1e-9 if strict else c <= thr + 1e-9))


def _replan(grid: GridMap, p: np.ndarray, segment: UnsafeSegment, params: QLearningParams,
            round_index: int = 0, safe_threshold_cells: float | None = None, *,
            clearance: np.ndarray) -> SegmentRepair:
    """:func:`replan_segment` after validation, on this thread: :func:`_prepare`, :func:`_run`,
    :func:`_finish`."""
    job = _prepare(grid, p, [segment], params, round_index, [safe_threshold_cells], clearance=clearance)[0]
    if isinstance(job, SegmentRepair):
        return job
    _run(job)
    return _finish(job, clearance)


def resolve_workers(workers: int | None) -> int:
    """Threads for :func:`repair_path`: ``workers`` itself (an int >= 1), or for None every core this
    process may use, at most the cap of an enclosing :func:`core.threads.threads_cap`
    (:func:`core.threads.resolve_workers`)."""
    return _threads.resolve_workers(workers)


def _replan_all(grid: GridMap, cur: np.ndarray, segs: Sequence[UnsafeSegment], params: QLearningParams,
                round_index: int, clear: np.ndarray, workers: int,
                improve: tuple[float, bool] | None = None) -> list[SegmentRepair]:
    """One round: a re-plan of every segment of ``cur`` (they are disjoint and each learns alone).
    The windows are cut here (:func:`_prepare`), the compiled learning of up to ``workers`` segments
    runs side by side on threads (:func:`_run` holds no GIL, so the threads never wait on Python
    work), and the results are built here (:func:`_finish`), in ``segs`` order whatever order the
    segments ran in. The largest windows start first, so a long one is not left for last."""
    prepared = _prepare(grid, cur, segs, params, round_index,
                        [None if round_index == 0 else s.min_clearance_cells for s in segs], clearance=clear,
                        improve=improve)
    jobs = [j for j in prepared if isinstance(j, _Job)]
    n = min(workers, len(jobs))
    if n <= 1:
        for j in jobs:
            _run(j)
    else:
        jobs.sort(key=lambda j: -j.blocked.size)
        todo = iter(jobs)
        lock = threading.Lock()
        ran: deque[_Job] = deque()  # learned on a helper thread, not yet finished
        finished: dict[int, SegmentRepair] = {}

        def drain() -> None:  # a helper takes the next job until none is left
            while True:
                with lock:
                    j = next(todo, None)
                if j is None:
                    return
                _run(j)
                ran.append(j)

        def finish_ran() -> None:
            while ran:
                j = ran.popleft()
                finished[id(j)] = _finish(j, clear)

        helpers = [_threads.kept_pool(n - 1).submit(drain) for _ in range(n - 1)]
        try:
            while True:  # the calling thread learns too, and builds the results (Python) while the
                finish_ran()  # helpers learn (compiled, no GIL)
                with lock:
                    mine = next(todo, None)
                if mine is None:
                    break
                _run(mine)
                finished[id(mine)] = _finish(mine, clear)
        finally:
            for f in helpers:
                f.result()
        finish_ran()
        return [j if isinstance(j, SegmentRepair) else finished[id(j)] for j in prepared]
    return [j if isinstance(j, SegmentRepair) else _finish(j, clear) for j in prepared]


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
