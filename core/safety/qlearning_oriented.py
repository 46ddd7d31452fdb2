"""Q-learning repair of the unsafe poses of an oriented footprint's path (Eq 11-15 over (x, y, heading)).

The disc robot's repair (:mod:`core.safety.qlearning`) learns over the cells of a window, since a
disc is the same at every heading. A rectangle is not: here the same method runs over the states
of the heading-aware lattice (:mod:`core.planners.lattice`) inside the window.

* **Unsafe poses and segments** (Sec 2.3.2 in metres): a pose of the path (rotation centre on a
  cell centre, heading on a bin) is unsafe when the footprint polygon there keeps less than the
  robot's ``margin_m`` from an obstacle square (exact, :func:`core.clearance.polygon.poses_clearance_m`).
  A segment is a maximal run of unsafe poses; the last safe pose before it is the sub-start, the
  first safe pose after it the sub-goal (or the path's first/last pose, which never moves), as
  :mod:`core.safety.segments` does for cells.
* **States (Eq 11)** ``(x, y, k)``: a window cell and a heading bin. The window is the bounding box
  of the segment's poses grown by ``window_margin_m`` (at least ``window_margin_cells``), times
  ``round + 1``; the footprint may reach beyond it (collisions are checked on the whole map).
* **Actions (Eq 12)** the lattice's primitives from bin ``k`` (one of the 16 moves while the heading
  goes to ``k - 1``, ``k`` or ``k + 1``) and the two turns in place by one bin. Eq 12's eight moves
  would let the body slide sideways, which a differential drive cannot.
* **Transitions (Eq 13)** deterministic; a collision (the primitive's swept mask meets an obstacle
  square or the map edge, or it leaves the window; a turn in place where the circumscribed disc
  about the rotation centre is not clear) stays and pays ``reward_collision``.
* **Reward (Eq 14)** as the disc's: ``reward_goal`` on entering the sub-goal *state* (its cell at
  the path's heading there, so the rest of the path follows unchanged), else ``-step_cost -
  distance_weight * d_goal - clearance_weight * max(0, target - c)``, with ``c`` the footprint's
  exact clearance [cells] at the state entered and ``target = margin_m + clearance_target_extra_m``.
* **Update (Eq 15)**, epsilon-greedy, the optimistic start (``q_init``), the checks of the greedy
  route every ``check_every`` episodes and ``patience``: as the disc's (:mod:`._qkernels_oriented`).

A learned route replaces the segment only if its greedy rollout reaches the sub-goal state and its
smallest footprint clearance strictly between the end points is no lower than the old route's (the
disc's rule); later rounds (``repair_rounds``) re-plan the segments still unsafe with a wider window
and a stronger clearance term, and take a route only if it also improves on the current one (a
higher minimum, or as high with fewer unsafe poses). Loops in (cell, heading) are cut. Every motion
of the result is a lattice primitive whose swept mask is clear, or a turn in place where the
circumscribed disc is clear: the result keeps the polygon off every obstacle, and the poses where
the robot turns in place stay turns in place.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
from numba import njit

from ..clearance.polygon import polygon_clearance_cells, sweep_spans
from ..grid import GridMap
from ..planners.lattice import LatticeTables, _row_sums, bin_yaw, border_field, headings_clear
from ._qkernels import kept_nodes
from ._qkernels_oriented import oriented_solve, oriented_transitions
from ._qparams import QLearningParams

__all__ = ["PoseSegment", "PoseRepair", "OrientedRepair", "pose_segments", "repair_oriented", "poses_clearance_cells"]


@dataclass(frozen=True)
class PoseSegment:
    """One maximal run of unsafe poses of a heading-aware path (indices into its poses)."""

    first_index: int
    last_index: int
    sub_start_index: int
    """The last safe pose before the run, or 0 (the start) if the run touches it."""
    sub_goal_index: int
    """The first safe pose after the run, or the last pose (the goal) if the run touches it."""
    min_clearance_m: float
    """Smallest footprint clearance [m] over the run (capped a little above the margin)."""
    touches_start: bool
    touches_goal: bool

    @property
    def n_unsafe(self) -> int:
        return self.last_index - self.first_index + 1

    def to_dict(self) -> dict[str, Any]:
        return {"first_index": self.first_index, "last_index": self.last_index,
                "sub_start_index": self.sub_start_index, "sub_goal_index": self.sub_goal_index,
                "min_clearance_m": self.min_clearance_m, "touches_start": self.touches_start,
                "touches_goal": self.touches_goal, "poses": self.n_unsafe}


@dataclass(frozen=True, eq=False)
class PoseRepair:
    """The re-plan of one segment: accepted or not, why, and the figures."""

    segment: PoseSegment
    accepted: bool
    reason: str
    """Why the old route stays ("" when accepted)."""
    round: int
    old_min_clearance_m: float
    """The old route's smallest footprint clearance [m] strictly between its end points (capped)."""
    new_min_clearance_m: float
    """The learned route's (nan without one)."""
    window: tuple[int, int, int, int]
    """``(x0, y0, x1, y1)`` the learning window [cells], inclusive."""
    episodes: int
    """Episodes learned."""
    old_states: np.ndarray
    """``(k, 3)`` int64 ``[x, y, bin]`` of the old route (end points included)."""
    new_states: np.ndarray
    """``(m, 3)`` the learned route (empty without one)."""
    time_s: float

    def to_dict(self) -> dict[str, Any]:
        fin = (lambda v: None if not math.isfinite(v) else float(v))  # noqa: E731
        return {"segment": self.segment.to_dict(), "accepted": self.accepted, "reason": self.reason,
                "round": self.round, "old_min_clearance_m": fin(self.old_min_clearance_m),
                "new_min_clearance_m": fin(self.new_min_clearance_m), "window": list(self.window),
                "episodes": self.episodes, "old_poses": int(len(self.old_states)),
                "new_poses": int(len(self.new_states)), "time_s": self.time_s}


@dataclass(frozen=True, eq=False)
class OrientedRepair:
    """The repaired heading-aware path and what each segment's re-plan did."""

    cells: np.ndarray
    """``(M, 2)`` int64 the rotation centre's cell at each pose (repeated where it turns in place)."""
    bins: np.ndarray
    """``(M,)`` int64 the heading bin at each pose."""
    heading_bins: int
    segments: tuple[PoseSegment, ...]
    """Every segment worked on, all rounds."""
    repairs: tuple[PoseRepair, ...]
    loops_removed: int
    rounds: int
    segments_after: tuple[PoseSegment, ...]
    """The unsafe segments left on the repaired path."""
    time_s: float

    @property
    def n_accepted(self) -> int:
        return sum(r.accepted for r in self.repairs)

    @property
    def yaw_rad(self) -> np.ndarray:
        """``(M,)`` heading [rad] at each pose, grid frame."""
        return np.asarray(bin_yaw(self.bins, self.heading_bins), np.float64).reshape(-1)

    @property
    def in_place(self) -> np.ndarray:
        """``(M - 1,)`` bool: the move from pose i to i + 1 turns in place."""
        c = self.cells
        return np.all(np.diff(c, axis=0) == 0, axis=1) if len(c) > 1 else np.zeros(0, bool)


def poses_clearance_cells(grid: GridMap, tab: LatticeTables, cells: np.ndarray, bins: np.ndarray,
                          cap_cells: float) -> np.ndarray:
    """Exact clearance [cells] of the footprint at the lattice poses ``(cells, bins)``, capped."""
    c = np.asarray(cells, np.int64).reshape(-1, 2)
    if len(c) == 0:
        return np.zeros(0)
    poses = np.empty((len(c), 3), np.float64)
    poses[:, :2] = c
    poses[:, 2] = np.asarray(bin_yaw(np.asarray(bins, np.int64), tab.bins), np.float64).reshape(-1)
    return polygon_clearance_cells(grid.occupancy, grid.square_clearance_cells, np.ascontiguousarray(tab.vb),
                                   poses, float(cap_cells))


def pose_segments(clear_m: np.ndarray, margin_m: float) -> tuple[PoseSegment, ...]:
    """Maximal runs of poses whose footprint clearance ``clear_m`` [m] is below ``margin_m``."""
    clear = np.asarray(clear_m, np.float64).reshape(-1)
    n = len(clear)
    unsafe = clear < margin_m - 1e-9
    if n == 0 or not unsafe.any():
        return ()
    d = np.diff(unsafe, prepend=False, append=False).nonzero()[0]
    out = []
    for f, e in zip(d[0::2].tolist(), d[1::2].tolist()):
        la = e - 1
        out.append(PoseSegment(first_index=f, last_index=la, sub_start_index=max(f - 1, 0),
                               sub_goal_index=min(la + 1, n - 1), min_clearance_m=float(clear[f:la + 1].min()),
                               touches_start=f == 0, touches_goal=la == n - 1))
    return tuple(out)


def _n_unsafe(clear: np.ndarray, thr: float) -> int:
    return int(np.count_nonzero(clear < thr - 1e-9))


def _replan(grid: GridMap, tab: LatticeTables, field: np.ndarray, sums: np.ndarray, states: np.ndarray,
            clear: np.ndarray, seg: PoseSegment, params: QLearningParams, round_index: int, target: float,
            margin: float, win_margin: int) -> PoseRepair:
    """Learn one segment's route (``states`` ``(M, 3)`` the current path, ``clear`` its capped
    clearance [cells]); the acceptance rule of the module doc."""
    t0 = time.perf_counter()
    res = grid.resolution
    a, b = seg.sub_start_index, seg.sub_goal_index
    old = states[a:b + 1]
    old_min = float(clear[a + 1:b].min()) if b - a >= 2 else math.inf
    h_map, w_map = grid.shape
    m = win_margin * (round_index + 1)
    x0, y0 = max(0, int(old[:, 0].min()) - m), max(0, int(old[:, 1].min()) - m)
    x1, y1 = min(w_map - 1, int(old[:, 0].max()) + m), min(h_map - 1, int(old[:, 1].max()) + m)
    win = (x0, y0, x1, y1)

    def keep(reason: str, new: np.ndarray | None = None, new_min: float = math.nan, episodes: int = 0) -> PoseRepair:
        return PoseRepair(segment=seg, accepted=False, reason=reason, round=round_index,
                          old_min_clearance_m=old_min * res, new_min_clearance_m=new_min * res, window=win,
                          episodes=episodes, old_states=old, new_states=np.zeros((0, 3), np.int64) if new is None else new,
                          time_s=time.perf_counter() - t0)

    if b - a < 2:
        return keep("nothing to re-plan: the unsafe run is only the fixed start or goal pose")
    if tuple(old[0]) == tuple(old[-1]):
        return keep("the sub-start and sub-goal are the same pose")
    w, h = x1 - x0 + 1, y1 - y0 + 1
    bins = tab.bins
    n_states = w * h * bins
    if n_states > params.max_window_cells:
        return keep(f"window of {w * h} cells x {bins} headings = {n_states} states exceeds "
                    f"max_window_cells={params.max_window_cells}")
    ys, xs = np.mgrid[y0:y1 + 1, x0:x1 + 1]
    cells = np.stack([xs.ravel(), ys.ravel()], axis=1)
    fits = field[cells[:, 1], cells[:, 0]] >= tab.r_in - 1e-9
    st_clear = np.zeros((w * h, bins), np.float64)
    if fits.any():
        # the exact clearance of the states whose polygon is clear (the others are never entered: 0)
        # and only those near an obstacle (a mask of the cells within the target of the polygon
        # meets one) need the exact scan: the others keep at least the target, all the reward asks
        ok = _clear_states(sums, tab.pad, tab.state_spans, tab.state_off, bins, cells[fits])
        spans, off = _target_masks(tab, target)
        far = _clear_states(sums, tab.pad, spans, off, bins, cells[fits])
        idx = np.nonzero(fits)[0]
        st_clear[idx] = np.where(far, target, 0.0)
        ci, ki = np.nonzero(ok & ~far)
        if len(ci):
            st_clear[idx[ci], ki] = poses_clearance_cells(grid, tab, cells[idx[ci]], ki, target)
    n_act = int(np.max(np.diff(tab.prim_first))) + 2
    gx, gy = int(old[-1, 0]) - x0, int(old[-1, 1]) - y0
    cw = float(params.clearance_weight * params.round_clearance_growth ** round_index)
    nxt, rew = oriented_transitions(
        field, sums, tab.pad, x0, y0, w, h, bins, n_act, tab.prim_first, tab.prim_dx, tab.prim_dy, tab.prim_k1,
        tab.prim_len, tab.sweep_spans, tab.sweep_off, float(tab.r_in), float(tab.r_circ), float(tab.delta),
        np.ascontiguousarray(st_clear.ravel()), gx, gy, float(params.step_cost), float(params.distance_weight), cw,
        float(target))

    def sid(p: np.ndarray) -> int:
        return int(((int(p[1]) - y0) * w + int(p[0]) - x0) * bins + int(p[2]))

    max_steps = (int(params.max_steps_per_episode) if params.max_steps_per_episode is not None
                 else 4 * (w + h) + 2 * bins)
    seed = (int(params.seed) * 0x9E3779B1 + 0x632BE5AB * (seg.first_index + 1) + 0x2545F491 * round_index) % (2**63)
    ok, route, status, ran, _returns = oriented_solve(
        nxt, rew, sid(old[0]), sid(old[-1]), w, bins, float(params.step_cost), float(params.distance_weight),
        float(params.gamma), float(params.reward_goal), float(params.reward_collision), float(params.alpha),
        float(params.epsilon), float(params.epsilon_decay), float(params.epsilon_min), int(params.episodes),
        int(max_steps), int(seed), int(params.check_every), int(params.patience), params.q_init == "heuristic")
    if not ok:
        return keep("no collision-free route in the window")
    c = route // bins
    new = np.stack([c % w + x0, c // w + y0, route - c * bins], axis=1).astype(np.int64)
    new_clear = st_clear.ravel()[route]
    new_min = float(new_clear[1:-1].min()) if len(route) > 2 else math.inf
    if status != 0:
        why = "it collided" if status == 1 else "it ran into a loop"
        return keep(f"greedy rollout did not reach the sub-goal ({why})", new, new_min, ran)
    if new_min < old_min - 1e-9:
        return keep(f"new route's min footprint clearance {new_min * res:.3f} m < old {old_min * res:.3f} m", new,
                    new_min, ran)
    if round_index > 0:
        n_old, n_new = _n_unsafe(clear[a + 1:b], margin), _n_unsafe(new_clear[1:-1], margin)
        if not (new_min > old_min + 1e-9 or n_new < n_old):
            return keep(f"round {round_index} route does not improve on the current one (min clearance "
                        f"{new_min * res:.3f} vs {old_min * res:.3f} m, {n_new} vs {n_old} unsafe poses)", new,
                        new_min, ran)
    return PoseRepair(segment=seg, accepted=True, reason="", round=round_index, old_min_clearance_m=old_min * res,
                      new_min_clearance_m=new_min * res, window=win, episodes=ran, old_states=old, new_states=new,
                      time_s=time.perf_counter() - t0)


@lru_cache(maxsize=8)
def _target_masks_cached(key: tuple[float, ...], bins: int, target: float) -> tuple[np.ndarray, np.ndarray]:
    vb = np.asarray(key, np.float64).reshape(-1, 2)
    masks = [sweep_spans(vb, np.array([[0.0, 0.0, 2.0 * math.pi * k / bins]]), target, strict=True)
             for k in range(bins)]
    off = np.zeros(bins + 1, np.int64)
    off[1:] = np.cumsum([len(m) for m in masks])
    return np.ascontiguousarray(np.concatenate(masks), np.int32), off


def _target_masks(tab: LatticeTables, target: float) -> tuple[np.ndarray, np.ndarray]:
    """Per heading bin, the cells closer than ``target`` [cells] to the footprint (row spans, as
    :func:`core.clearance.polygon.sweep_spans`): no obstacle there means a clearance of at least
    ``target``. Cached per footprint (in cells), bins and target."""
    return _target_masks_cached(tuple(float(v) for v in tab.vb.ravel()), int(tab.bins), round(float(target), 12))


@njit(cache=True)
def _clear_states(sums, pad, spans, off, bins, cells):
    """``(len(cells), bins)`` bool: the footprint at each cell and heading bin meets no obstacle."""
    out = np.zeros((cells.shape[0], bins), np.bool_)
    for i in range(cells.shape[0]):
        out[i] = headings_clear(sums, pad, spans, off, bins, cells[i, 0], cells[i, 1])
    return out


def _remove_loops(states: np.ndarray, width: int, bins: int) -> np.ndarray:
    key = (states[:, 1] * width + states[:, 0]) * bins + states[:, 2]
    return states[kept_nodes(np.ascontiguousarray(key, np.int64))]


def repair_oriented(grid: GridMap, cells: np.ndarray, bins: np.ndarray, *, tables: LatticeTables, margin_m: float,
                    params: QLearningParams = QLearningParams()) -> OrientedRepair:
    """Repair the unsafe poses of the lattice path ``(cells, bins)`` on ``grid`` (its unknown cells
    resolved) for the footprint of ``tables`` (see the module doc). ``margin_m``: a pose keeping
    less than this [m] is unsafe. Never returns a path with a lower smallest clearance."""
    if not isinstance(params, QLearningParams):
        raise ValueError(f"params must be a QLearningParams, got {type(params).__name__}")
    t0 = time.perf_counter()
    res = grid.resolution
    states = np.concatenate([np.asarray(cells, np.int64).reshape(-1, 2),
                             np.asarray(bins, np.int64).reshape(-1, 1)], axis=1)
    margin = float(margin_m) / res
    target = max(margin + float(params.clearance_target_extra_m) / res, 1e-6)
    cap = target
    win_margin = max(int(params.window_margin_cells), int(math.ceil(params.window_margin_m / res - 1e-9)))
    field = border_field(grid)
    sums = _row_sums(grid, tables.pad)
    all_segs: list[PoseSegment] = []
    all_reps: list[PoseRepair] = []
    loops = rounds = 0
    clear = poses_clearance_cells(grid, tables, states[:, :2], states[:, 2], cap)
    for k in range(int(params.repair_rounds)):
        segs = pose_segments(clear * res, margin_m)
        if not segs:
            break
        rounds += 1
        reps = [_replan(grid, tables, field, sums, states, clear, s, params, k, target, margin, win_margin)
                for s in segs]
        all_segs.extend(segs)
        all_reps.extend(reps)
        if not any(r.accepted for r in reps):
            break
        pieces, cursor = [], 0
        for s, r in zip(segs, reps):
            if not r.accepted:
                continue
            pieces.append(states[cursor:s.sub_start_index])
            pieces.append(r.new_states[:-1])
            cursor = s.sub_goal_index
        pieces.append(states[cursor:])
        joined = np.concatenate(pieces, axis=0)
        states = _remove_loops(joined, grid.width, tables.bins)
        loops += len(joined) - len(states)
        clear = poses_clearance_cells(grid, tables, states[:, :2], states[:, 2], cap)
    return OrientedRepair(cells=np.ascontiguousarray(states[:, :2]), bins=np.ascontiguousarray(states[:, 2]),
                          heading_bins=tables.bins, segments=tuple(all_segs), repairs=tuple(all_reps),
                          loops_removed=loops, rounds=rounds, segments_after=pose_segments(clear * res, margin_m),
                          time_s=time.perf_counter() - t0)
