"""Named planning errors: what a caller did wrong, with the cell, its metres and the numbers.

All are ``ValueError`` subclasses, so code that catches ``ValueError`` keeps working; the CLI maps
every :class:`PlanningError` to one line on stderr and exit status 2, the studio to a notice.
Modelled on Nav2's ``planner_exceptions.hpp`` (``StartOccupied``, ``GoalOutsideMapBounds``,
``NoValidPathCouldBeFound``).
"""

from __future__ import annotations

__all__ = [
    "PlanningError",
    "OffMap",
    "StartBlocked",
    "GoalBlocked",
    "FootprintBlocked",
    "StartFootprintBlocked",
    "GoalFootprintBlocked",
    "NoPath",
    "blocked_error",
    "MapFormatError",
    "MapTooLarge",
]


class PlanningError(ValueError):
    """A request the planners cannot serve (bad start/goal, no room for the robot)."""


class OffMap(PlanningError):
    """A start or goal cell outside the map."""


class StartBlocked(PlanningError):
    """The start cell is an obstacle or unknown."""


class GoalBlocked(PlanningError):
    """The goal cell is an obstacle or unknown."""


class FootprintBlocked(PlanningError):
    """A start or goal cell is free, but too close to a wall for the robot's footprint."""


class StartFootprintBlocked(FootprintBlocked, StartBlocked):
    """The robot cannot stand at the start."""


class GoalFootprintBlocked(FootprintBlocked, GoalBlocked):
    """The robot cannot stand at the goal."""


class NoPath(PlanningError):
    """No path exists for the robot (raised only where a caller asks for one, e.g. tracking or
    spraying); ``reason`` is the planner's own reason."""

    def __init__(self, message: str = "", *, reason: str = "") -> None:
        super().__init__(message)
        self.reason = reason or message


def blocked_error(name: str, *, footprint: bool = False) -> type[PlanningError]:
    """The error class for a blocked ``name`` (``"start"``/``"goal"``; anything else: PlanningError)."""
    if name == "start":
        return StartFootprintBlocked if footprint else StartBlocked
    if name == "goal":
        return GoalFootprintBlocked if footprint else GoalBlocked
    return FootprintBlocked if footprint else PlanningError


class MapFormatError(ValueError):
    """A map or scenario file that cannot be read: the message names the file and what is wrong.

    A subclass of ValueError, so the CLI turns it into a one-line error (exit status 2).
    """


class MapTooLarge(MapFormatError):
    """A map whose size (read from a file header or a generator's parameters) exceeds the cell cap.

    Raised before anything of the size is decoded or allocated (see :mod:`core.io.limits`);
    ``cells`` is the size asked for and ``limit`` the cap in force.
    """

    def __init__(self, message: str, *, cells: int, limit: int) -> None:
        super().__init__(message)
        self.cells = int(cells)
        self.limit = int(limit)
