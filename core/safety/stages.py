"""Typed figures of each pipeline stage (Fig 1): what :class:`~core.safety.pipeline.StageMetrics`
carries beside the cell path's metrics, one frozen record type per stage.

Read them as attributes (``result.stage("qlearning").figures.n_accepted``); the JSON keys of
``spraypath plan --out`` (``stages[i]``) are these field names, unchanged.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, Union

__all__ = ["AStarFigures", "SegmentFigures", "QLearningFigures", "BSplineFigures", "StageFigures"]


@dataclass(frozen=True)
class AStarFigures:
    """The A* stage (Eq 1-7)."""

    planner: str
    """``"adaptive"`` or ``"traditional"`` (the pipeline's mode)."""
    search_time_s: float
    """The search's own time [s] (the stage's ``time_s`` adds the safety profile's bookkeeping)."""


@dataclass(frozen=True)
class SegmentFigures:
    """The unsafe-segment stage (Sec 2.3.2) on the A* path."""

    n_segments: int
    segment_unsafe_nodes: int
    """Unsafe nodes inside the segments."""
    threshold_cells: float
    threshold_m: float


@dataclass(frozen=True)
class QLearningFigures:
    """The Q-learning repair (Eq 11-15)."""

    n_segments: int
    """Segments the repair worked on (its rounds included)."""
    n_accepted: int
    """Re-planned routes accepted into the path."""
    loops_removed: int
    rounds: int
    segments_after: int
    """Unsafe segments left on the repaired path."""
    segment_unsafe_nodes_after: int


@dataclass(frozen=True)
class BSplineFigures:
    """The cubic B-spline (Eq 8-10)."""

    length_m_curve: float
    min_clearance_m_curve: float
    """Exact clearance [m] of the curve's chords to the obstacle squares."""
    polyline_min_clearance_m: float
    """The same of the cell path it smoothed."""
    bound_m: float
    """radius + margin [m] (robot profile): what the curve keeps where the cell path does."""
    meets_bound: bool
    max_curvature_1pm: float
    max_heading_change_deg: float
    fallback_nodes: int
    kept_corners: int
    samples: int


StageFigures = Union[AStarFigures, SegmentFigures, QLearningFigures, BSplineFigures]


def figures_dict(figures: StageFigures | None) -> dict[str, Any]:
    """The figures as a plain dict (the JSON keys)."""
    return {} if figures is None else asdict(figures)
