"""Old Python names, kept for one release, each warning with :class:`DeprecationWarning`.

``core.plan`` used to be the raw grid search and returned a :class:`~core.results.PlanResult`;
it is now the front door (:func:`core.api.plan`), robot-safe by default, and returns a
:class:`~core.api.PlanReport`. The PlanResult attributes old code reads on it still work here,
with a warning naming the new spelling. JSON document keys are not Python names: they stay.
"""

from __future__ import annotations

import warnings
from typing import TYPE_CHECKING, Any

import numpy as np

__all__ = ["PlanResultAliases", "GridMapAliases"]


def _warn(old: str, new: str) -> None:
    warnings.warn(f"PlanReport.{old} is deprecated: use {new} (core.plan now returns a PlanReport)",
                  DeprecationWarning, stacklevel=3)


class PlanResultAliases:
    """The :class:`~core.results.PlanResult` attributes on :class:`~core.api.PlanReport`."""

    search: Any
    path: Any

    @property
    def path_m(self) -> np.ndarray:
        _warn("path_m", "report.path.points_m (cell centres) or report.followed_m (the curve to follow)")
        return self.path.points_m

    @property
    def path_cells(self) -> np.ndarray:
        _warn("path_cells", "report.path.cells")
        return self.path.cells

    @property
    def trace(self) -> Any:
        _warn("trace", "report.search.trace")
        return self.search.trace


class GridMapAliases:
    """Old :class:`~core.grid.GridMap` names. ``cell_to_world`` returned **grid-frame** metres
    although its name said world; it is :meth:`~core.grid.GridMap.cell_to_grid_m` now, and the
    true map-frame conversion is :meth:`~core.grid.GridMap.cell_to_map_m`."""

    if TYPE_CHECKING:
        def cell_to_grid_m(self, cell: Any) -> np.ndarray: ...

    def cell_to_world(self, cell: Any) -> np.ndarray:
        warnings.warn("GridMap.cell_to_world is deprecated: use GridMap.cell_to_grid_m (the cell centres in the grid "
                      "frame, what it always returned) or GridMap.cell_to_map_m (the map frame, the origin's yaw "
                      "applied)", DeprecationWarning, stacklevel=2)
        return self.cell_to_grid_m(cell)
