"""Exact clearance of cell centres to obstacle *squares*: the field the ``robot`` safety profile uses.

A circular robot of radius ``r`` whose centre stands at a cell centre touches an obstacle exactly
when the distance from that centre to the nearest obstacle cell's square (not its centre) is below
``r``. For a cell offset ``(dx, dy)`` (integers, in cells) that distance is
``sqrt(f(dx)^2 + f(dy)^2)`` with ``f(0) = 0`` and ``f(k) = |k| - 1/2``: an obstacle square's
nearest point to a lattice point is a corner, an edge midpoint or the point itself.

:func:`square_clearance_cells` computes it for every cell in ``O(H W)`` by Felzenszwalb and
Huttenlocher's separable lower-envelope transform (Theory of Computing 8, 2012), adapted to ``f``:

1. Along each column, the nearest obstacle row ``g`` gives ``G = f(g)^2`` exactly (``f`` is
   monotone in ``|dy|``).
2. Along each row, ``D(x) = min(G(x), min_{x' != x} (|x - x'| - 1/2)^2 + G(x'))``. For ``x' < x``
   the term is the parabola ``(x - (x' + 1/2))^2 + G(x')``, for ``x' > x`` the parabola
   ``(x - (x' - 1/2))^2 + G(x')``. Taking *every* parabola over *every* ``x`` only adds terms that
   are larger than the true ones (a parabola on the wrong side of its ``x'`` overestimates), so the
   minimum is exact. The parabolas sit at the half-integers ``k - 1/2`` (``k = 0..W``) with height
   ``min(G(k - 1), G(k))``, and one lower envelope of ``W + 1`` parabolas per row gives ``D``.

The map border is not an obstacle (as :meth:`GridMap.clearance_at`); a map without obstacles has
``inf`` everywhere. The tests compare it with the brute-force distance to every obstacle square.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["square_clearance_cells", "footprint_radius_cells"]


@njit(cache=True)
def _columns(occ):
    h, w = occ.shape
    inf = np.inf
    g = np.empty((h, w), np.float64)
    for x in range(w):
        last = -1
        for y in range(h):
            if occ[y, x]:
                last = y
            g[y, x] = inf if last < 0 else float(y - last)
        last = -1
        for y in range(h - 1, -1, -1):
            if occ[y, x]:
                last = y
            if last >= 0 and float(last - y) < g[y, x]:
                g[y, x] = float(last - y)
        for y in range(h):
            d = g[y, x]
            if d == inf:
                continue
            f = 0.0 if d == 0.0 else d - 0.5
            g[y, x] = f * f
    return g


@njit(cache=True)
def _rows(G):
    h, w = G.shape
    inf = np.inf
    out = np.empty((h, w), np.float64)
    q = np.empty(w + 1, np.float64)   # vertex positions of the parabolas in the envelope
    fq = np.empty(w + 1, np.float64)  # their heights
    z = np.empty(w + 2, np.float64)   # envelope breakpoints
    for y in range(h):
        k = -1
        for j in range(w + 1):
            a = G[y, j - 1] if j >= 1 else inf
            b = G[y, j] if j < w else inf
            hj = a if a < b else b
            if hj == inf:
                continue
            pos = j - 0.5
            if k < 0:
                k = 0
                q[0] = pos
                fq[0] = hj
                z[0] = -inf
                z[1] = inf
                continue
            s = ((hj + pos * pos) - (fq[k] + q[k] * q[k])) / (2.0 * pos - 2.0 * q[k])
            while s <= z[k]:
                k -= 1
                if k < 0:
                    break
                s = ((hj + pos * pos) - (fq[k] + q[k] * q[k])) / (2.0 * pos - 2.0 * q[k])
            k += 1
            q[k] = pos
            fq[k] = hj
            z[k] = s if k > 0 else -inf
            z[k + 1] = inf
        if k < 0:
            for x in range(w):
                out[y, x] = inf
            continue
        m = 0
        for x in range(w):
            while z[m + 1] < x:
                m += 1
            d = x - q[m]
            v = d * d + fq[m]
            g0 = G[y, x]
            out[y, x] = math.sqrt(g0 if g0 < v else v)
    return out


def square_clearance_cells(occupancy: np.ndarray) -> np.ndarray:
    """``[H, W]`` exact distance [cells] from each cell centre to the nearest obstacle square.

    0 on obstacle cells, 0.5 beside one orthogonally, ``sqrt(0.5)`` diagonally; ``inf`` everywhere
    when there is no obstacle.
    """
    occ = np.ascontiguousarray(np.asarray(occupancy, dtype=np.bool_))
    if occ.ndim != 2:
        raise ValueError(f"occupancy must be 2-D, got shape {occ.shape}")
    if not occ.any():
        return np.full(occ.shape, np.inf)
    return _rows(_columns(occ))


def footprint_radius_cells(radius_m: float, resolution_m: float) -> float:
    """Clearance [cells] a cell centre needs so that a disc of ``radius_m`` moving along any legal
    grid move (orthogonal, diagonal without corner cutting, knight with its crossed cells free)
    between two such cells keeps ``radius_m`` from every obstacle square.

    A cell centre with clearance ``>= R`` has an obstacle-free open disc of radius ``R`` around it.
    On an orthogonal move the point half-way, 1/2 cell from both ends, keeps ``radius_m`` if the
    two discs of radius ``R`` cover the disc of radius ``radius_m`` around it, which needs
    ``R = sqrt(r^2 + (1/2)^2)`` (``r`` in cells); the diagonal and knight moves, whose crossed
    cells are free too, are covered by the same ``R`` once ``r >= 1/2`` (checked exactly in
    tests/test_robot_safety.py). Below half a cell the 1-Lipschitz bound ``r + sqrt(2)/2`` is used.
    At 0.4 m on a 5 cm map this adds 0.8 mm, on a 0.2 m map 12 mm.
    """
    r = float(radius_m) / float(resolution_m)
    if r >= 0.5:
        return math.sqrt(r * r + 0.25)
    return r + math.sqrt(0.5)
