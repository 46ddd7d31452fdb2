"""The cell cap, as :mod:`core.io` has always offered it: :mod:`core.limits` holds it (one place, so
the generators can check a size without importing :mod:`core.io`, which reads their maps)."""

from __future__ import annotations

from ..limits import BAG_BYTES_PER_CELL as BAG_BYTES_PER_CELL
from ..limits import DEFAULT_MAX_CELLS as DEFAULT_MAX_CELLS
from ..limits import MIN_UNPACK_BUDGET as MIN_UNPACK_BUDGET
from ..limits import cell_limit as cell_limit
from ..limits import check_cells as check_cells
from ..limits import max_cells as max_cells
from ..limits import resolve_limit as resolve_limit
from ..limits import unpack_budget as unpack_budget

__all__ = ["DEFAULT_MAX_CELLS", "BAG_BYTES_PER_CELL", "MIN_UNPACK_BUDGET", "max_cells", "cell_limit", "check_cells",
           "resolve_limit", "unpack_budget"]
