"""Frame builders: animation step n -> what to draw, read from the core's traces only.

Each builder wraps one core result and answers ``frame(n)`` with a small frozen record of the
arrays to draw at step ``n``. Nothing is computed here beyond slicing and selecting what the trace
already holds, so "frame n shows what the trace holds at n" can be checked against the trace arrays
(tests/test_animation_frames.py).

* :class:`AStarFrames`: ``core.results.SearchTrace`` of a :class:`~core.results.PlanResult`: the
  first ``counts[n]`` expanded nodes (in expansion order) and the neighbourhood chosen at each
  (adaptive A*); the last frame adds the path and the open list.
* :class:`QLearningFrames`: the repairs of ``core.safety`` (``RepairResult.repairs[i].trace``): for
  each unsafe segment, one frame per kept episode (the agent's trajectory, the returns so far),
  then one result frame (the greedy rollout, the policy and max-Q over the window, accepted or not).
* :class:`BSplineFrames`: ``core.safety.bspline.SmoothResult``: the control polygon, then the
  curve sample by sample.
* :class:`DwaFrames`: ``core.control.simulate.TrackResult``: per control step the robot's pose,
  the trail so far, the movers, the unknown cells sensed by then, the candidate fan and the chosen
  rollout, the global path in force, the events so far, (v, omega).
* :class:`SequenceFrames`: several builders one after another (the whole fused method).

Frame counts are bounded (``max_frames``): long traces are strided, the first and last steps kept.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence, TypeAlias, Union

import numpy as np

__all__ = [
    "AStarFrame",
    "AStarFrames",
    "QFrame",
    "QLearningFrames",
    "BSplineFrame",
    "BSplineFrames",
    "DwaFrame",
    "DwaFrames",
    "SequenceFrames",
    "StageFrames",
    "StageFrame",
    "Frames",
    "strided_steps",
]

_EMPTY2 = np.zeros((0, 2), np.int64)
_EMPTYF = np.zeros((0, 2), np.float64)


def strided_steps(n_steps: int, max_frames: int) -> np.ndarray:
    """Indices ``0..n_steps-1`` thinned to at most ``max_frames``, evenly, first and last kept."""
    if n_steps <= 0:
        return np.zeros(0, np.int64)
    if max_frames < 2:
        raise ValueError(f"max_frames must be >= 2, got {max_frames!r}")
    if n_steps <= max_frames:
        return np.arange(n_steps, dtype=np.int64)
    return np.unique(np.round(np.linspace(0, n_steps - 1, max_frames)).astype(np.int64))


# ---------------------------------------------------------------------------------------------- A*
@dataclass(frozen=True)
class AStarFrame:
    """A* at one frame: the first ``n_expanded`` nodes of ``trace.expanded_cells``."""

    index: int
    n_expanded: int
    """Nodes expanded so far (a prefix of the trace)."""
    expanded_cells: np.ndarray
    """``(n_expanded, 2)`` ``trace.expanded_cells[:n_expanded]``."""
    connectivity: np.ndarray
    """``(n_expanded,)`` ``trace.connectivity[:n_expanded]`` (adaptive A*), else empty."""
    current: tuple[int, int] | None
    """The node expanded last (``expanded_cells[-1]``), None before the first."""
    current_connectivity: int | None
    current_entropy: float | None
    final: bool
    """The last frame: the search is over, the path and the open list are shown."""
    path_cells: np.ndarray
    """``(N, 2)`` the path (final frame only, else empty)."""
    open_cells: np.ndarray
    """``trace.open_cells`` (final frame only, else empty)."""
    caption: str


class AStarFrames:
    """Frames of an A* search from its :class:`~core.results.PlanResult`."""

    kind = "astar"
    label = "A* search"
    suggested_fps = 20.0

    def __init__(self, result: Any, *, max_frames: int = 240) -> None:
        self.result = result
        tr = result.trace
        self.trace = tr
        self.expanded = np.asarray(tr.expanded_cells).reshape(-1, 2)
        e = len(self.expanded)
        conn = np.asarray(tr.connectivity).reshape(-1)
        self.adaptive = len(conn) == e and e > 0
        self.connectivity = conn if self.adaptive else np.zeros(0, np.int8)
        ent = np.asarray(tr.entropy).reshape(-1)
        self.entropy = ent if len(ent) == e else np.zeros(0, np.float32)
        # counts[n] = nodes expanded at frame n: 0, ..., e, then one more frame (the path).
        steps = strided_steps(e + 1, max(2, max_frames - 1))
        self.counts = np.concatenate([steps, [e]]).astype(np.int64)
        self.n_frames = int(len(self.counts))

    def frame(self, n: int) -> AStarFrame:
        n = _check_index(n, self.n_frames)
        k = int(self.counts[n])
        final = n == self.n_frames - 1
        cur = _cell(self.expanded[k - 1]) if k > 0 else None
        cc = int(self.connectivity[k - 1]) if (k > 0 and self.adaptive) else None
        ce = float(self.entropy[k - 1]) if (k > 0 and len(self.entropy)) else None
        r = self.result
        e = len(self.expanded)
        if final:
            if r.success:
                cap = (f"Search done: {e} nodes expanded; path {r.metrics.length_m:.2f} m, "
                       f"{r.metrics.path_nodes} nodes, {r.metrics.unsafe_nodes} unsafe")
            else:
                cap = f"Search done: {e} nodes expanded; no path ({r.reason})"
        elif k == 0:
            cap = f"{r.planner} A*: the search starts at {tuple(r.start)}"
        else:
            cap = f"Expanded {k} / {e}: node {cur}"
            if cc is not None:
                cap += f", {cc}-neighbourhood"
            if ce is not None:
                cap += f" (entropy {ce:.2f} bits)"
        return AStarFrame(
            index=n, n_expanded=k, expanded_cells=self.expanded[:k],
            connectivity=self.connectivity[:k] if self.adaptive else np.zeros(0, np.int8),
            current=cur, current_connectivity=cc, current_entropy=ce, final=final,
            path_cells=np.asarray(r.path_cells) if final else _EMPTY2,
            open_cells=np.asarray(self.trace.open_cells).reshape(-1, 2) if final else _EMPTY2,
            caption=cap,
        )


# ---------------------------------------------------------------------------------------------- Q
@dataclass(frozen=True)
class QFrame:
    """Q-learning at one frame: one episode of one segment's learning, or its result."""

    index: int
    segment: int
    """Index into the repairs (``RepairResult.repairs``)."""
    n_segments: int
    repair: Any
    """The :class:`~core.safety.qlearning.SegmentRepair`."""
    window: tuple[int, int, int, int]
    """``(x0, y0, x1, y1)`` of the learning window (``trace.window``)."""
    kept: int | None
    """Index into ``trace.episodes`` of the episode shown (None on the result frame)."""
    episode: int
    """Episode number (0-based): ``trace.episodes[kept]``; on the result frame the last one run."""
    n_episodes: int
    """Episodes run for this segment (``len(trace.returns)``)."""
    trajectory: np.ndarray
    """``(n, 2)`` cells: ``trace.trajectory(kept)``, or its first points while the agent is walked
    along it step by step (empty on the result frame)."""
    agent: tuple[int, int] | None
    """Where the agent is at the end of the trajectory shown."""
    returns: np.ndarray
    """``trace.returns[:episode + 1]``: the learning curve so far."""
    final: bool
    """The result frame: greedy rollout, policy and max-Q are the trace's final ones."""
    greedy_cells: np.ndarray
    """``repair.new_cells`` on the result frame, else empty."""
    greedy_now_cells: np.ndarray
    """``(n, 2)`` the current greedy route while learning: the trace's latest kept greedy
    route rolled out at or before ``episode`` (``trace.greedy_route(trace.greedy_index_at(episode))``);
    empty before the first check and on the result frame."""
    greedy_now_episode: int
    """The episode after which :attr:`greedy_now_cells` was rolled out; -1 when there is none."""
    old_cells: np.ndarray
    """``repair.old_cells`` (the unsafe route being replaced)."""
    caption: str


class QLearningFrames:
    """Frames of the Q-learning repair of every unsafe segment (a ``RepairResult``)."""

    kind = "qlearning"
    label = "Q-learning repair"
    suggested_fps = 25.0

    def __init__(self, repair_result: Any, *, max_episode_frames: int = 120, walk_episodes: int = 2,
                 max_walk_frames: int = 30) -> None:
        self.repair_result = repair_result
        self.repairs = tuple(getattr(repair_result, "repairs", ()) or ())
        # rows: (segment, kept index or None = result frame, points shown or None = the whole trajectory)
        rows: list[tuple[int, int | None, int | None]] = []
        for si, rep in enumerate(self.repairs):
            k = len(rep.trace.episodes)
            kept = strided_steps(k, max(2, max_episode_frames))
            # the first ``walk_episodes`` kept episodes and the last one are walked step by step, so the
            # agent is seen exploring; the others show one frame per episode (the learning progresses)
            walk = set(kept[: max(0, walk_episodes)].tolist()) | ({int(kept[-1])} if walk_episodes > 0 and len(kept) else set())
            for j in kept:
                j = int(j)
                n_pts = int(rep.trace.lengths[j])
                if j in walk and n_pts > 2:
                    for m in strided_steps(n_pts, max(2, max_walk_frames))[1:]:
                        rows.append((si, j, int(m) + 1))
                else:
                    rows.append((si, j, None))
            rows.append((si, None, None))
        self._rows = rows
        self.n_frames = len(rows)
        self.segment_first_frame = tuple(next(i for i, r in enumerate(rows) if r[0] == s) for s in range(len(self.repairs)))

    def frame(self, n: int) -> QFrame:
        n = _check_index(n, self.n_frames)
        si, j, m = self._rows[n]
        rep = self.repairs[si]
        tr = rep.trace
        n_ep = int(len(tr.returns))
        if j is None:
            ep = n_ep - 1
            traj = _EMPTY2
            agent = _cell(rep.new_cells[-1]) if len(rep.new_cells) else None
            verdict = "accepted" if rep.accepted else f"kept the old route: {rep.reason}"
            if n_ep:
                cap = (f"Segment {si + 1}/{len(self.repairs)}: learned in {n_ep} episodes; greedy route "
                       f"{len(rep.new_cells)} cells, min clearance {rep.new_min_clearance_cells:.2f} cells "
                       f"(old {rep.old_min_clearance_cells:.2f}); {verdict}")
            else:
                cap = f"Segment {si + 1}/{len(self.repairs)}: no learning ran; {verdict}"
        else:
            ep = int(tr.episodes[j])
            full = np.asarray(tr.trajectory(j))
            traj = full if m is None else full[:m]
            agent = _cell(traj[-1]) if len(traj) else None
            reached = tuple(full[-1]) == tuple(rep.segment.sub_goal) if len(full) else False
            cap = (f"Segment {si + 1}/{len(self.repairs)}, episode {ep + 1}/{n_ep}: return "
                   f"{float(tr.returns[ep]):.1f}, {int(tr.episode_lengths[ep])} steps, "
                   + ("reached the sub-goal" if reached else "did not reach the sub-goal"))
            if m is not None and m < len(full):
                cap = (f"Segment {si + 1}/{len(self.repairs)}, episode {ep + 1}/{n_ep}: the agent explores, "
                       f"step {m - 1} of {len(full) - 1}" + (" (subsampled)" if int(tr.episode_lengths[ep]) > len(full) - 1 else ""))
        gi = -1
        if j is not None and hasattr(tr, "greedy_index_at"):
            gi = tr.greedy_index_at(ep)
        g_now = np.asarray(tr.greedy_route(gi)) if gi >= 0 else _EMPTY2
        g_ep = int(tr.greedy_episodes[gi]) if gi >= 0 else -1
        x0, y0, x1, y1 = (int(v) for v in tr.window)
        return QFrame(
            index=n, segment=si, n_segments=len(self.repairs), repair=rep, window=(x0, y0, x1, y1),
            kept=j, episode=ep, n_episodes=n_ep, trajectory=traj, agent=agent,
            returns=np.asarray(tr.returns[: ep + 1]) if n_ep else np.zeros(0, np.float32),
            final=j is None, greedy_cells=np.asarray(rep.new_cells) if j is None else _EMPTY2,
            greedy_now_cells=g_now, greedy_now_episode=g_ep,
            old_cells=np.asarray(rep.old_cells), caption=cap,
        )


# ---------------------------------------------------------------------------------------------- B-spline
@dataclass(frozen=True)
class BSplineFrame:
    index: int
    control_points_m: np.ndarray
    curve_m: np.ndarray
    """``smooth.points_m[:n_samples]``."""
    n_samples: int
    final: bool
    caption: str


class BSplineFrames:
    """Frames of the B-spline smoothing: the control polygon, then the curve drawn out."""

    kind = "bspline"
    label = "B-spline smoothing"
    suggested_fps = 20.0

    def __init__(self, smooth: Any, *, max_frames: int = 40) -> None:
        self.smooth = smooth
        self.points = np.asarray(smooth.points_m, dtype=np.float64).reshape(-1, 2)
        m = len(self.points)
        self.counts = np.concatenate([[0], strided_steps(m + 1, max(2, max_frames - 1))[1:]]).astype(np.int64)
        self.n_frames = int(len(self.counts))

    def frame(self, n: int) -> BSplineFrame:
        n = _check_index(n, self.n_frames)
        k = int(self.counts[n])
        s = self.smooth
        final = n == self.n_frames - 1
        if final:
            cap = (f"B-spline: {s.length_m:.2f} m, min clearance {s.min_clearance_m:.2f} m "
                   f"(bound {s.bound_m:.2f} m: {'met' if s.meets_bound else 'not met everywhere'}), "
                   f"max curvature {s.max_curvature_1pm:.2f} 1/m")
        elif k == 0:
            cap = f"B-spline: {len(s.control_points_m)} control points from the repaired path"
        else:
            cap = f"B-spline: sample {k} / {len(self.points)}"
        return BSplineFrame(n, np.asarray(s.control_points_m).reshape(-1, 2), self.points[:k], k, final, cap)


# ---------------------------------------------------------------------------------------------- DWA
@dataclass(frozen=True)
class DwaFrame:
    """Tracking at one control step (a row of ``TrackResult.trajectory``)."""

    index: int
    step: int
    """Row of the trajectory."""
    t_s: float
    pose: tuple[float, float, float]
    """``(x, y, yaw)`` [m, m, rad]."""
    v_mps: float
    omega_radps: float
    trail_m: np.ndarray
    """``trajectory[:step + 1, 1:3]``."""
    movers_m: np.ndarray
    """``(K, 2)`` ``mover_positions[step]``."""
    n_sensed: int
    """Unknown cells sensed by ``t_s``: ``sensed_cells[:n_sensed]``."""
    sensed_cells: np.ndarray
    fan_m: np.ndarray
    """``(F', P, 2)`` the non-NaN candidate rollouts of this step (chosen first)."""
    chosen_m: np.ndarray
    """``(P', 2)`` the chosen rollout (empty in recovery or at the last row)."""
    target_m: np.ndarray | None
    mode: str
    plan_index: int
    """Index into ``TrackResult.plans`` of the global path in force (last re-plan at or before t)."""
    events: tuple[Any, ...]
    """``Event`` s with ``t_s`` at or before this step's time."""
    final: bool
    caption: str


class DwaFrames:
    """Frames of a DWA tracking run (``core.control.simulate.TrackResult``)."""

    kind = "dwa"
    label = "DWA tracking"

    def __init__(self, track: Any, *, scenario: Any = None, max_frames: int = 1200) -> None:
        self.track = track
        self.scenario = scenario
        self.traj = np.asarray(track.trajectory, dtype=np.float64).reshape(-1, 6)
        self.steps = strided_steps(len(self.traj), max_frames)
        self.n_frames = int(len(self.steps))
        self.times = self.traj[:, 0]
        self.plan_times = np.array([float(t) for t, _ in track.plans]) if track.plans else np.zeros(0)
        self.sensed_times = np.asarray(track.sensed_times_s, dtype=np.float64).reshape(-1)
        self.event_times = np.array([e.t_s for e in track.events], dtype=np.float64)
        dt = float(np.median(np.diff(self.times))) if len(self.times) > 1 else 0.1
        stride = float(np.median(np.diff(self.steps))) if len(self.steps) > 1 else 1.0
        self.suggested_fps = float(max(1.0, min(60.0, 1.0 / max(dt * stride, 1e-3))))
        """Real time at speed 1."""

    def frame(self, n: int) -> DwaFrame:
        n = _check_index(n, self.n_frames)
        tr = self.track
        k = int(self.steps[n])
        t = float(self.times[k])
        eps = 1e-9
        row = self.traj[k]
        n_sensed = int(np.searchsorted(self.sensed_times, t + eps, side="right"))
        fan = np.asarray(tr.fan[k]) if tr.fan.size else np.zeros((0, 0, 2), np.float32)
        fan = fan[np.isfinite(fan).all(axis=(1, 2))] if fan.size else fan.reshape(0, 0, 2)
        ch = np.asarray(tr.chosen[k]) if len(tr.chosen) else np.zeros((0, 2), np.float32)
        ch = ch[np.isfinite(ch).all(axis=1)]
        tg = np.asarray(tr.targets[k]) if len(tr.targets) else None
        tg = tg if tg is not None and np.isfinite(tg).all() else None
        pi = max(0, int(np.searchsorted(self.plan_times, t + eps, side="right")) - 1)
        ne = int(np.searchsorted(self.event_times, t + eps, side="right"))
        events = tuple(tr.events[:ne])
        final = n == self.n_frames - 1
        mode = str(tr.modes[k]) if len(tr.modes) > k else ""
        cap = f"t = {t:.1f} s: v {row[4]:.2f} m/s, omega {row[5]:+.2f} rad/s" + (f" ({mode})" if mode and mode != "dwa" else "")
        if events:
            last = events[-1]
            cap += f"; {last.kind} at {last.t_s:.1f} s" + (f": {last.detail}" if last.detail else "")
        if final:
            m = tr.metrics
            cap = (f"Tracking {'reached the goal' if m.success else 'ended: ' + m.reason} at t = {m.duration_s:.1f} s; "
                   f"{m.distance_m:.1f} m driven, min clearance {m.min_clearance_static_m:.2f} m (walls), "
                   f"{m.replans} re-plan(s), {m.sensed_cells} cell(s) sensed")
        return DwaFrame(
            index=n, step=k, t_s=t, pose=(float(row[1]), float(row[2]), float(row[3])), v_mps=float(row[4]),
            omega_radps=float(row[5]), trail_m=self.traj[: k + 1, 1:3],
            movers_m=np.asarray(tr.mover_positions[k]).reshape(-1, 2), n_sensed=n_sensed,
            sensed_cells=np.asarray(tr.sensed_cells).reshape(-1, 2)[:n_sensed], fan_m=fan, chosen_m=ch, target_m=tg,
            mode=mode, plan_index=pi, events=events, final=final, caption=cap,
        )

    def velocity_series(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(t, v, omega)`` of every trajectory row (for the plots)."""
        return self.traj[:, 0].copy(), self.traj[:, 4].copy(), self.traj[:, 5].copy()


# ---------------------------------------------------------------------------------------------- sequence
StageFrames: TypeAlias = Union[AStarFrames, QLearningFrames, BSplineFrames, DwaFrames]
"""The builder of one stage of the method."""
StageFrame: TypeAlias = Union[AStarFrame, QFrame, BSplineFrame, DwaFrame]
"""What a stage builder's ``frame(n)`` returns."""


@dataclass(frozen=True)
class _Part:
    label: str
    frames: StageFrames
    first: int


class SequenceFrames:
    """Builders played one after another: frame ``n`` is ``(part index, local frame)``."""

    kind = "sequence"
    label = "Whole fused method"

    def __init__(self, parts: Sequence[tuple[str, StageFrames | None]]) -> None:
        ps: list[_Part] = []
        first = 0
        for label, fr in parts:
            if fr is None or fr.n_frames == 0:
                continue
            ps.append(_Part(label, fr, first))
            first += fr.n_frames
        self.parts = tuple(ps)
        self.n_frames = first
        self.starts = np.array([p.first for p in ps], dtype=np.int64)
        self.suggested_fps = 20.0

    def locate(self, n: int) -> tuple[int, int]:
        """``(part index, frame index within that part)`` of global frame ``n``."""
        n = _check_index(n, self.n_frames)
        i = int(np.searchsorted(self.starts, n, side="right")) - 1
        return i, n - int(self.starts[i])

    def frame(self, n: int) -> tuple[int, StageFrame]:
        i, k = self.locate(n)
        return i, self.parts[i].frames.frame(k)


def _cell(xy: Any) -> tuple[int, int]:
    """A cell ``(x, y)`` of ints from a row of a ``(N, 2)`` cell array."""
    return int(xy[0]), int(xy[1])


def _check_index(n: Any, total: int) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)):
        raise ValueError(f"frame index must be an integer, got {n!r}")
    if not 0 <= int(n) < total:
        raise IndexError(f"frame {n} out of range [0, {total})")
    return int(n)


Frames: TypeAlias = Union[StageFrames, SequenceFrames]
"""Any frame builder: one stage, or the whole method's stages one after another."""
