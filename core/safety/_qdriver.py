"""The Python half of Q-learning re-planning: windows, the kernels' arguments, threads, results.

Part of :mod:`core.safety.qlearning` (which describes the method and whose public functions run
this). A segment's re-plan is three steps: :func:`_prepare` (Python: the window, the old route's
clearance, the kernel's arguments, a :class:`_Job`), :func:`_run` (compiled, no GIL: the safe-route
check of later rounds and :func:`core.safety._qkernels.solve`) and :func:`_finish` (Python: the
acceptance rule, a :class:`~core.safety.qlearning.SegmentRepair`). :func:`_replan_all` runs the
compiled step of a round's segments on a kept thread pool (:mod:`core.threads`).
"""

from __future__ import annotations

import copy
import math
import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..grid import GridMap
from ..results import readonly
from ..threads import kept_pool
from ..threads import resolve_workers as _resolve_workers
from ._qkernels import kept_nodes, safe_route_exists, solve, transitions
from ._qparams import MOVES, QLearningParams
from ._qresults import QLearningTrace, SegmentRepair
from .segments import UnsafeSegment

__all__ = ["remove_loops", "resolve_workers"]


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
    return p[kept_nodes(key)]


def _transitions(blocked, clear, gx, gy, step_cost, distance_weight, clearance_weight, clearance_target):
    """Eq 13-14 tabulated on a window (:func:`core.safety._qkernels.transitions`) with the move
    tables :data:`~core.safety._qparams.MOVES`: ``(next state, reward)`` per (cell, action)."""
    return transitions(blocked, clear, gx, gy, step_cost, distance_weight, clearance_weight, clearance_target, *MOVES)


def _solve(*args, **kwargs):
    """One segment in one compiled call (:func:`core.safety._qkernels.solve`, same arguments) with
    the move tables :data:`~core.safety._qparams.MOVES`."""
    return solve(*args, **{**kwargs, **_MOVES_KW})


_MOVES_KW = MOVES._asdict()
_NO_CELLS = readonly(np.zeros((0, 2), np.int64))
_NO_TRACE = QLearningTrace()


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
    :func:`~core.safety.qlearning.replan_segment` itself). With a threshold (``thresholds[i]`` not
    None) segment ``i`` is kept, without learning, unless the window holds a route whose every node
    between the end points has a clearance above it (later rounds: nothing left to gain).
    ``improve`` (later rounds of :func:`~core.safety.qlearning.repair_path`: its segment threshold
    and ``strict``) makes :func:`_finish` keep an accepted route that does not improve on the
    current one."""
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
    if job.safe_threshold is not None and not safe_route_exists(
            job.blocked, job.clear, job.safe_threshold + 1e-9, sx, sy, gx, gy, *MOVES):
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
    """:func:`~core.safety.qlearning.replan_segment` after validation, on this thread: :func:`_prepare`, :func:`_run`,
    :func:`_finish`."""
    job = _prepare(grid, p, [segment], params, round_index, [safe_threshold_cells], clearance=clearance)[0]
    if isinstance(job, SegmentRepair):
        return job
    _run(job)
    return _finish(job, clearance)


def resolve_workers(workers: int | None) -> int:
    """Threads for :func:`~core.safety.qlearning.repair_path`: ``workers`` itself (an int >= 1), or
    for None every core this process may use, at most the cap of an enclosing
    :func:`core.threads.threads_cap` (:func:`core.threads.resolve_workers`)."""
    return _resolve_workers(workers)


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

        helpers = [kept_pool(n - 1).submit(drain) for _ in range(n - 1)]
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
            for f in helpers:  # a helper that never started (cores shared) is not waited for
                if not f.cancel():
                    f.result()
        finish_ran()
        return [j if isinstance(j, SegmentRepair) else finished[id(j)] for j in prepared]
    return [j if isinstance(j, SegmentRepair) else _finish(j, clear) for j in prepared]
