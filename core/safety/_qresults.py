"""What Q-learning re-planning returns: :class:`QLearningTrace`, :class:`SegmentRepair`,
:class:`RepairResult` (frozen, their arrays read-only).

Part of :mod:`core.safety.qlearning` (which describes the method and re-exports every name here).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..results import readonly
from .segments import UnsafeSegment

__all__ = ["QLearningTrace", "SegmentRepair", "RepairResult"]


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
    """``(h, w)`` greedy action (index into :data:`~core.safety.qlearning.ACTIONS`) per window cell; -1 on obstacles."""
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
    """The segment, as found on the path given to :func:`~core.safety.qlearning.replan_segment`."""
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
    """``(M, 2)`` the repaired path (loops cut, see :func:`~core.safety.qlearning.remove_loops`)."""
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
