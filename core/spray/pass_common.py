"""What both stand-off passes share (:func:`core.spray.plan.standoff_pass` for the disc,
:func:`core.spray.pass_oriented.standoff_pass_oriented` for a rectangle): the result and the
offset of each transit pose toward a rib."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..grid import GridMap
from .coverage import CoverageResult

__all__ = ["PassResult"]


@dataclass(frozen=True)
class PassResult:
    """A spray-pass route and how it compares with the transit path."""

    path_m: np.ndarray
    """``(N, 2)`` the pass route [m] (grid frame; out along the left rib, back along the right)."""
    offset_m: float
    """Target clearance from the rib the pass keeps [m]."""
    min_clearance_m: float
    """Least exact clearance of the route [m]: of its points (>= the robot radius + margin by
    construction) for the disc, of the footprint polygon at its poses (>= the margin) for a rectangle
    (``clearance``)."""
    transit: CoverageResult
    spray: CoverageResult
    poses_m: np.ndarray | None = None
    """``(N, 3)`` ``[x, y, heading]`` of the route (grid frame), turns in place included, for a
    rectangular footprint (:mod:`core.spray.pass_oriented`); None for the disc (the heading is the
    direction of travel)."""
    clearance: str = "point"
    """What ``min_clearance_m`` measures: ``"point"`` (the route's points, the disc) or ``"polygon"``
    (the footprint at each pose, exact polygon to obstacle square)."""
    kinks: int = 0
    """Rectangle: moves of ``poses_m`` that neither head along both poses' headings nor turn in place
    (:func:`core.spray.pass_oriented._drivable`); 0 for the disc."""


def _side_offsets(grid: GridMap, pts: np.ndarray, normal: np.ndarray, target: float, max_m: float) -> np.ndarray:
    """Shift along ``normal`` [m] from each point to where the distance to the wall ahead along the
    normal is ``target`` (0 when the wall is closer than that, capped at ``max_m``)."""
    res = grid.resolution
    steps = np.arange(0.0, max_m + target + res, res / 2.0)
    probe = pts[:, None, :] + steps[None, :, None] * normal[:, None, :]
    c = grid.world_to_cell(probe.reshape(-1, 2))
    inside = (c[:, 0] >= 0) & (c[:, 0] < grid.width) & (c[:, 1] >= 0) & (c[:, 1] < grid.height)
    blocked: np.ndarray = np.ones(len(c), bool)  # flat, then (points, steps)
    blocked[inside] = grid.occupancy[c[inside, 1], c[inside, 0]]
    blocked[~inside] = False
    blocked = blocked.reshape(len(pts), len(steps))
    hit = np.where(blocked.any(1), blocked.argmax(1), len(steps) - 1)
    wall = steps[hit]
    wall = np.where(blocked.any(1), wall, np.inf)  # no wall within range: a junction or opening
    return np.clip(wall - target, 0.0, max_m)
