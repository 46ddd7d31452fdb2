"""The planners' move graph as a ``scipy.sparse`` matrix: the oracle for tests and the benchmark peer.

Node ``y * W + x`` is cell ``(x, y)``; an edge joins two cells when the move between them is legal
under :mod:`core.planners.neighbourhoods` (same rule as the compiled search), weighted by its
Euclidean length. ``scipy.sparse.csgraph.dijkstra`` on it gives the optimal lengths that
traditional A* (8) and fixed16 (16) must reproduce.
"""

from __future__ import annotations

import numpy as np
from scipy import sparse

from ..grid import GridMap
from .neighbourhoods import MOVES, through_cells

__all__ = ["grid_graph", "node_index"]


def node_index(grid: GridMap, cell) -> int:
    """Graph node of cell ``(x, y)``."""
    return int(cell[1]) * grid.width + int(cell[0])


def grid_graph(grid: GridMap, *, connectivity: int = 8, corner_cutting: bool = False) -> sparse.csr_matrix:
    """Directed graph of legal moves (8: inner ring; 16: plus knight moves), ``(H*W, H*W)`` CSR."""
    if connectivity not in (8, 16):
        raise ValueError(f"connectivity must be 8 or 16, got {connectivity!r}")
    h, w = grid.shape
    pad = 2
    free = np.pad(~grid.occupancy, pad, constant_values=False)

    def shifted(dx: int, dy: int) -> np.ndarray:
        """free[y + dy, x + dx] for every map cell (x, y)."""
        return free[pad + dy : pad + dy + h, pad + dx : pad + dx + w]

    src = shifted(0, 0)
    rows, cols, vals = [], [], []
    ys, xs = np.mgrid[0:h, 0:w]
    for dx, dy in MOVES[:connectivity].tolist():
        ok = src & shifted(dx, dy)
        beside = [shifted(cx, cy) for cx, cy in through_cells(dx, dy)]
        if abs(dx) == 1 and abs(dy) == 1 and corner_cutting:
            ok &= beside[0] | beside[1]
        else:
            for b in beside:
                ok &= b
        y0, x0 = ys[ok], xs[ok]
        rows.append(y0 * w + x0)
        cols.append((y0 + dy) * w + (x0 + dx))
        vals.append(np.full(len(y0), float(np.hypot(dx, dy))))
    n = h * w
    return sparse.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)
    )
