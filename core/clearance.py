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
from functools import lru_cache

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


def _point_square(px: float, py: float, cx: int, cy: int) -> float:
    dx = max(abs(px - cx) - 0.5, 0.0)
    dy = max(abs(py - cy) - 0.5, 0.0)
    return math.hypot(dx, dy)


def _segment_square(ax: float, ay: float, bx: float, by: float, cx: int, cy: int) -> float:
    """Exact distance from segment AB to the unit square centred on integer ``(cx, cy)``."""
    x0, x1, y0, y1 = cx - 0.5, cx + 0.5, cy - 0.5, cy + 0.5
    # intersection (Liang-Barsky)
    t0, t1 = 0.0, 1.0
    dx, dy = bx - ax, by - ay
    hit = True
    for p, q in ((-dx, ax - x0), (dx, x1 - ax), (-dy, ay - y0), (dy, y1 - ay)):
        if p == 0.0:
            if q < 0.0:
                hit = False
                break
        else:
            r = q / p
            if p < 0.0:
                t0 = max(t0, r)
            else:
                t1 = min(t1, r)
            if t0 > t1:
                hit = False
                break
    if hit:
        return 0.0
    best = min(_point_square(ax, ay, cx, cy), _point_square(bx, by, cx, cy))
    ll = dx * dx + dy * dy
    for qx, qy in ((x0, y0), (x0, y1), (x1, y0), (x1, y1)):
        t = min(1.0, max(0.0, ((qx - ax) * dx + (qy - ay) * dy) / ll)) if ll > 0 else 0.0
        best = min(best, math.hypot(ax + t * dx - qx, ay + t * dy - qy))
    return best


# The legal moves (up to symmetry) and the cells each needs free: orthogonal; diagonal with both
# cells beside it (no corner cutting); knight with the two cells its segment crosses
# (core.planners.neighbourhoods.through_cells).
_MOVES = (
    ((1, 0), ((0, 0), (1, 0))),
    ((1, 1), ((0, 0), (1, 1), (1, 0), (0, 1))),
    ((2, 1), ((0, 0), (2, 1), (1, 0), (1, 1))),
)


@lru_cache(maxsize=256)
def footprint_radius_cells(radius_m: float, resolution_m: float) -> float:
    """Clearance [cells] a cell centre must keep to be in the configuration space of a disc of
    ``radius_m``: the smallest threshold ``T >= r`` (``r`` in cells) such that a disc moving along
    *any* legal grid move between cells whose centre-to-square clearance is ``>= T`` (orthogonal,
    diagonal without corner cutting, knight with its crossed cells free) keeps ``r`` from every
    obstacle square, so the whole cell polyline keeps the radius, not only its nodes.

    Computed exactly: for each move type, every obstacle square that comes closer than ``r`` to the
    move's segment must be closer than ``T`` to one of the cells the move needs; ``T`` is ``r`` or
    just above the largest such "allowed but violating" clearance. Obstacle squares sit on the
    lattice, so for most radii ``T = r`` exactly (e.g. 0.4 m at 5 cm or 20 cm per cell); a radius
    below half a cell needs ``T`` just above 0.5 cells, where a knight move could pass an obstacle
    corner.
    """
    r = float(radius_m) / float(resolution_m)
    if not math.isfinite(r) or r < 0.0:
        raise ValueError(f"radius must be finite and >= 0, got {radius_m!r} m at {resolution_m!r} m/cell")
    if r == 0.0:
        return 0.0
    worst = -1.0
    k = int(math.ceil(r)) + 3
    for (mx, my), cells in _MOVES:
        for ox in range(-k, k + mx + 1):
            for oy in range(-k, k + my + 1):
                if (ox, oy) in cells:
                    continue
                if _segment_square(0.0, 0.0, float(mx), float(my), ox, oy) < r - 1e-12:
                    worst = max(worst, min(_point_square(float(cx), float(cy), ox, oy) for cx, cy in cells))
    return r if worst < r - 1e-12 else worst + 1e-9


@njit(cache=True)
def _node_clearance(occ, xs, ys, budget):
    h, w = occ.shape
    n = xs.shape[0]
    out = np.empty(n, np.float64)
    visited = 0
    for i in range(n):
        x, y = xs[i], ys[i]
        if occ[y, x]:
            out[i] = 0.0
            continue
        best = np.inf
        k = 1
        kmax = max(h, w)
        while k <= kmax and best > k * k:
            for dx in range(-k, k + 1):
                for dy in (-k, k):
                    xx, yy = x + dx, y + dy
                    if 0 <= xx < w and 0 <= yy < h and occ[yy, xx]:
                        d = dx * dx + dy * dy
                        if d < best:
                            best = d
            for dy in range(-k + 1, k):
                for dx in (-k, k):
                    xx, yy = x + dx, y + dy
                    if 0 <= xx < w and 0 <= yy < h and occ[yy, xx]:
                        d = dx * dx + dy * dy
                        if d < best:
                            best = d
            visited += 8 * k
            if visited > budget:
                return out, False
            k += 1
        out[i] = math.sqrt(best)
    return out, True


def node_clearance_cells(occupancy: np.ndarray, cells: np.ndarray, *, budget: int = 20_000_000) -> np.ndarray | None:
    """Centre-to-centre distance [cells] from each ``(N, 2)`` cell to the nearest obstacle cell: the
    values ``distance_transform_edt`` gives at those cells (``inf`` without obstacles), by searching
    square rings around each cell until no nearer obstacle can exist. For a path's nodes this avoids
    a whole-map EDT; None when more than ``budget`` ring cells would be visited (then use the EDT)."""
    c = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    occ = np.ascontiguousarray(np.asarray(occupancy, dtype=np.bool_))
    if len(c) == 0:
        return np.zeros(0)
    out, ok = _node_clearance(occ, np.ascontiguousarray(c[:, 0]), np.ascontiguousarray(c[:, 1]), int(budget))
    return out if ok else None
