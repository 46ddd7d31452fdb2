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

__all__ = ["square_clearance_cells", "footprint_radius_cells", "check_radius_cells", "MAX_FOOTPRINT_RADIUS_CELLS", "node_clearance_cells", "point_box_distance",
           "point_segment_distance", "segment_hits_box", "segment_box_distance", "edge_clearance_cells",
           "point_clearance_cells", "point_clearance_cells_field", "edge_clearance_cells_field", "points_clearance_cells", "clearance_capped_m", "polyline_clearance_m"]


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


@njit(cache=True)
def point_box_distance(px, py, x0, y0, x1, y1):
    """Distance from point (px, py) to the closed box [x0, x1] x [y0, y1] (0 inside)."""
    dx = max(x0 - px, 0.0, px - x1)
    dy = max(y0 - py, 0.0, py - y1)
    return math.sqrt(dx * dx + dy * dy)


@njit(cache=True)
def point_segment_distance(px, py, ax, ay, bx, by):
    """Distance from point (px, py) to the segment AB."""
    vx, vy = bx - ax, by - ay
    ll = vx * vx + vy * vy
    t = 0.0
    if ll > 0.0:
        t = ((px - ax) * vx + (py - ay) * vy) / ll
        t = min(1.0, max(0.0, t))
    qx, qy = ax + t * vx - px, ay + t * vy - py
    return math.sqrt(qx * qx + qy * qy)


@njit(cache=True)
def segment_hits_box(ax, ay, bx, by, x0, y0, x1, y1):
    """Liang-Barsky: does segment AB meet the closed box [x0, x1] x [y0, y1]?"""
    t0, t1 = 0.0, 1.0
    dx, dy = bx - ax, by - ay
    for k in range(4):
        if k == 0:
            p, q = -dx, ax - x0
        elif k == 1:
            p, q = dx, x1 - ax
        elif k == 2:
            p, q = -dy, ay - y0
        else:
            p, q = dy, y1 - ay
        if p == 0.0:
            if q < 0.0:
                return False
        else:
            r = q / p
            if p < 0.0:
                if r > t1:
                    return False
                if r > t0:
                    t0 = r
            else:
                if r < t0:
                    return False
                if r < t1:
                    t1 = r
    return True


@njit(cache=True)
def segment_box_distance(ax, ay, bx, by, x0, y0, x1, y1):
    """Exact distance from segment AB to the closed box [x0, x1] x [y0, y1] (0 if they meet): the
    nearest pair is an end of the segment and the box, or a corner of the box and the segment."""
    if segment_hits_box(ax, ay, bx, by, x0, y0, x1, y1):
        return 0.0
    d = min(point_box_distance(ax, ay, x0, y0, x1, y1), point_box_distance(bx, by, x0, y0, x1, y1))
    d = min(d, point_segment_distance(x0, y0, ax, ay, bx, by), point_segment_distance(x1, y0, ax, ay, bx, by))
    return min(d, point_segment_distance(x0, y1, ax, ay, bx, by), point_segment_distance(x1, y1, ax, ay, bx, by))


def _point_square(px: float, py: float, cx: int, cy: int) -> float:
    return point_box_distance(px, py, cx - 0.5, cy - 0.5, cx + 0.5, cy + 0.5)


def _segment_square(ax: float, ay: float, bx: float, by: float, cx: int, cy: int) -> float:
    """Exact distance from segment AB to the unit square centred on integer ``(cx, cy)``."""
    return segment_box_distance(ax, ay, bx, by, cx - 0.5, cy - 0.5, cx + 0.5, cy + 0.5)


# The legal moves (up to symmetry) and the cells each needs free: orthogonal; diagonal with both
# cells beside it (no corner cutting); knight with the two cells its segment crosses
# (core.planners.neighbourhoods.through_cells).
_MOVES = (
    ((1, 0), ((0, 0), (1, 0))),
    ((1, 1), ((0, 0), (1, 1), (1, 0), (0, 1))),
    ((2, 1), ((0, 0), (2, 1), (1, 0), (1, 1))),
)
_MOVE_XY = np.array([m for m, _ in _MOVES], dtype=np.int64)
_MOVE_CELLS = np.array([list(c) + [c[0]] * (4 - len(c)) for _, c in _MOVES], dtype=np.int64)  # padded with (0, 0)
_MOVE_NCELLS = np.array([len(c) for _, c in _MOVES], dtype=np.int64)

MAX_FOOTPRINT_RADIUS_CELLS = 500.0
"""Largest robot radius, and radius + margin, in cells (metres / resolution) that is planned for.
The exact clearance checks of a path (the footprint swept along the cell path, the smoothed curve)
scan the box of cells within radius + margin of each sample near a wall, ``(2 r + 3)^2`` cells: at
500 cells a million cells per sample, tens of seconds for a path of a few thousand samples; a
2000-cell radius (20 m at 1 cm/cell) would take hours. 500 cells is the default 0.4 m robot with its
0.1 m margin on a 1 mm/cell map (ROS maps are 5 cm/cell: 10 cells). A larger value is refused with
the numbers (:func:`check_radius_cells`)."""


def check_radius_cells(length_m: float, resolution_m: float, *, name: str = "a robot radius") -> float:
    """``length_m / resolution_m`` [cells], or ValueError naming ``name``, both numbers and the cap
    when it is not finite or exceeds :data:`MAX_FOOTPRINT_RADIUS_CELLS` (see there)."""
    r = float(length_m) / float(resolution_m)
    if not math.isfinite(r) or r < 0.0:
        raise ValueError(f"{name} must be finite and >= 0, got {length_m!r} m at {resolution_m!r} m/cell")
    if r > MAX_FOOTPRINT_RADIUS_CELLS:
        raise ValueError(
            f"{name} of {float(length_m):g} m is {r:.6g} cells at {float(resolution_m):g} m/cell, more than the "
            f"{MAX_FOOTPRINT_RADIUS_CELLS:g} cells the exact clearance checks can scan in time; use a map of at "
            f"least {float(length_m) / MAX_FOOTPRINT_RADIUS_CELLS:.3g} m/cell or a smaller value")
    return r


@njit(cache=True)
def _footprint_worst(r, moves, cells, ncells):
    """The largest clearance ``min_c |c - square|`` over the cells ``c`` a move needs, among obstacle
    squares that come closer than ``r`` to the move's segment (``-1`` if none): the quantity
    :func:`footprint_radius_cells` needs, computed over the squares that can matter only.

    Only a square whose distance ``d0`` from cell (0, 0) (one of every move's cells) is at least
    ``r - 1e-12`` can raise the result above ``r``, and a square with ``d0 > r + sqrt(5)`` is farther
    than ``r`` from a segment of length ``<= sqrt(5)`` that starts at (0, 0). So each column ``ox``
    scans only the rows of the annulus ``r - 1 <= d0 <= r + 3`` (with a row of slack on each side),
    ``O(r)`` squares per move instead of ``O(r^2)``, with the same floating-point operations on each
    square as a scan of the whole ``(2 k + 1)^2`` box (``k = ceil(r) + 3``), so the same result."""
    k = int(math.ceil(r)) + 3
    worst = -1.0
    lo_r = r - 1.0
    hi_r = r + 3.0
    for m in range(moves.shape[0]):
        mx = moves[m, 0]
        my = moves[m, 1]
        nc = ncells[m]
        for ox in range(-k, k + mx + 1):
            fx = abs(ox) - 0.5 if ox != 0 else 0.0
            if fx > hi_r:
                continue
            top = math.sqrt(hi_r * hi_r - fx * fx)
            oy_out = int(math.floor(top + 0.5)) + 1  # |oy| beyond this: d0 > r + 3
            inner2 = lo_r * lo_r - fx * fx if lo_r > 0.0 else -1.0
            oy_in = int(math.floor(math.sqrt(inner2) + 0.5)) - 1 if inner2 > 0.0 else 0  # |oy| below: d0 < r - 1
            if oy_in < 0:
                oy_in = 0
            for side in range(2):
                if side == 0:
                    a = max(-k, -oy_out)
                    b = min(k + my, -oy_in)
                else:
                    a = max(-k, oy_in, 1)
                    b = min(k + my, oy_out)
                for oy in range(a, b + 1):
                    skip = False
                    for j in range(nc):
                        if cells[m, j, 0] == ox and cells[m, j, 1] == oy:
                            skip = True
                    if skip:
                        continue
                    x0, y0, x1, y1 = ox - 0.5, oy - 0.5, ox + 0.5, oy + 0.5
                    if segment_box_distance(0.0, 0.0, float(mx), float(my), x0, y0, x1, y1) < r - 1e-12:
                        best = np.inf
                        for j in range(nc):
                            d = point_box_distance(float(cells[m, j, 0]), float(cells[m, j, 1]), x0, y0, x1, y1)
                            if d < best:
                                best = d
                        if best > worst:
                            worst = best
    return worst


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
    corner. The squares are scanned in a compiled kernel over the thin annulus where they can
    matter (:func:`_footprint_worst`): ``O(r)`` work, the same value as the plain scan of every
    square within ``r + 3`` cells.

    A radius of more than :data:`MAX_FOOTPRINT_RADIUS_CELLS` cells is refused (ValueError naming the
    radius, the resolution and the cap): the path checks would not finish.
    """
    r = check_radius_cells(radius_m, resolution_m)
    if r == 0.0:
        return 0.0
    worst = float(_footprint_worst(r, _MOVE_XY, _MOVE_CELLS, _MOVE_NCELLS))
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


@njit(cache=True)
def _node_clearance_annulus(occ, sq, xs, ys):
    """:func:`_node_clearance` given ``sq``, the exact centre-to-square field: the nearest obstacle
    centre of a cell lies between ``sq`` and ``sq + sqrt(1/2)`` cells away (the nearest square's
    centre is at most half a diagonal beyond the square), so only that annulus is searched."""
    h, w = occ.shape
    n = xs.shape[0]
    out = np.empty(n, np.float64)
    for i in range(n):
        x, y = xs[i], ys[i]
        lo = sq[y, x]
        if occ[y, x] or lo == 0.0:
            out[i] = 0.0
            continue
        if lo == np.inf:
            out[i] = np.inf
            continue
        hi = lo + math.sqrt(0.5) + 1e-9
        lo2 = (lo - 1e-9) * (lo - 1e-9)
        hi2 = hi * hi
        r = int(math.floor(hi))
        best = np.inf
        for dx in range(-r, r + 1):
            xx = x + dx
            if xx < 0 or xx >= w:
                continue
            top = hi2 - dx * dx
            if top < 0.0:
                continue
            bot = lo2 - dx * dx
            dy0 = int(math.ceil(math.sqrt(bot))) if bot > 0.0 else 0
            dy1 = int(math.floor(math.sqrt(top)))
            for dy in range(dy0, dy1 + 1):
                for yy in (y + dy, y - dy):
                    if 0 <= yy < h and occ[yy, xx]:
                        d = float(dx * dx + dy * dy)
                        if d < best:
                            best = d
        out[i] = math.sqrt(best)
    return out


def node_clearance_cells(occupancy: np.ndarray, cells: np.ndarray, *, budget: int = 20_000_000,
                         square_field: np.ndarray | None = None) -> np.ndarray | None:
    """Centre-to-centre distance [cells] from each ``(N, 2)`` cell to the nearest obstacle cell: the
    values ``distance_transform_edt`` gives at those cells (``inf`` without obstacles), by searching
    square rings around each cell until no nearer obstacle can exist. For a path's nodes this avoids
    a whole-map EDT; None when more than ``budget`` ring cells would be visited (then use the EDT).
    With ``square_field`` (:func:`square_clearance_cells` of the same occupancy) only the thin
    annulus where the nearest centre can be is searched (O(d) cells per node instead of O(d^2))."""
    c = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    occ = np.ascontiguousarray(np.asarray(occupancy, dtype=np.bool_))
    if len(c) == 0:
        return np.zeros(0)
    xs, ys = np.ascontiguousarray(c[:, 0]), np.ascontiguousarray(c[:, 1])
    if square_field is not None:
        if square_field.shape != occ.shape:
            raise ValueError(f"square_field shape {square_field.shape} does not match the occupancy's {occ.shape}")
        return _node_clearance_annulus(occ, np.ascontiguousarray(square_field, dtype=np.float64), xs, ys)
    out, ok = _node_clearance(occ, xs, ys, int(budget))
    return out if ok else None


# ---------------------------------------------------------------------------------------------
# exact clearance of points and polyline edges (numba), capped scans
# ---------------------------------------------------------------------------------------------
@njit(cache=True)
def edge_clearance_cells(occ, pts, cap):
    """Exact distance [cells] from each polyline edge ``pts[i] -> pts[i+1]`` (continuous cell
    coordinates, centres at integers) to the nearest obstacle square, capped at ``cap``."""
    h, w = occ.shape
    n = pts.shape[0]
    out = np.full(max(n - 1, 0), cap)
    reach = int(math.ceil(cap)) + 1
    for i in range(n - 1):
        ax, ay, bx, by = pts[i, 0], pts[i, 1], pts[i + 1, 0], pts[i + 1, 1]
        lo_x = max(0, int(math.floor(min(ax, bx))) - reach)
        hi_x = min(w - 1, int(math.ceil(max(ax, bx))) + reach)
        lo_y = max(0, int(math.floor(min(ay, by))) - reach)
        hi_y = min(h - 1, int(math.ceil(max(ay, by))) + reach)
        best = cap
        # every point of the edge lies within a quarter of its length of A, its midpoint or B, so
        # a square that far beyond the best distance from all three cannot improve it
        q = 0.25 * math.sqrt((bx - ax) ** 2 + (by - ay) ** 2)
        for y in range(lo_y, hi_y + 1):
            for x in range(lo_x, hi_x + 1):
                if not occ[y, x]:
                    continue
                x0, y0, x1, y1 = x - 0.5, y - 0.5, x + 0.5, y + 0.5
                if point_box_distance(ax, ay, x0, y0, x1, y1) - q >= best:
                    if point_box_distance(bx, by, x0, y0, x1, y1) - q >= best and point_box_distance(
                        0.5 * (ax + bx), 0.5 * (ay + by), x0, y0, x1, y1
                    ) - q >= best:
                        continue
                d = segment_box_distance(ax, ay, bx, by, x0, y0, x1, y1)
                if d < best:
                    best = d
                if best == 0.0:
                    break
            if best == 0.0:
                break
        out[i] = best
    return out


@njit(cache=True, nogil=True)
def point_clearance_cells(occ, pts, cap):
    """Exact distance [cells] from each point (continuous cell coordinates) to the nearest
    obstacle square, capped at ``cap``. Cells beyond the map are not obstacles."""
    n = pts.shape[0]
    out = np.full(n, cap)
    reach = int(math.ceil(cap)) + 1
    for i in range(n):
        px, py = pts[i, 0], pts[i, 1]
        out[i] = _scan_point(occ, px, py, int(math.floor(px + 0.5)), int(math.floor(py + 0.5)), reach, cap)
    return out


@njit(cache=True)
def _scan_point(occ, px, py, cx, cy, reach, cap):
    """Distance from (px, py) to the nearest obstacle square within ``reach`` cells of cell
    (cx, cy), capped at ``cap``."""
    h, w = occ.shape
    best = cap
    for y in range(max(0, cy - reach), min(h - 1, cy + reach) + 1):
        for x in range(max(0, cx - reach), min(w - 1, cx + reach) + 1):
            if occ[y, x]:
                d = point_box_distance(px, py, x - 0.5, y - 0.5, x + 0.5, y + 0.5)
                if d < best:
                    best = d
    return best


@njit(cache=True)
def _near_cell(px, py, h, w):
    cx = min(max(int(math.floor(px + 0.5)), 0), w - 1)
    cy = min(max(int(math.floor(py + 0.5)), 0), h - 1)
    return cx, cy, math.sqrt((px - cx) ** 2 + (py - cy) ** 2)


@njit(cache=True, nogil=True)
def point_clearance_cells_field(occ, field, pts, cap):
    """:func:`point_clearance_cells` with the centre-to-square field ``field`` of the same map
    (:func:`square_clearance_cells`) as a guide: clearance is 1-Lipschitz, so a point at distance
    ``o`` from its nearest cell centre ``c`` has clearance in ``[field[c] - o, field[c] + o]``. A
    point whose lower bound reaches ``cap`` is not scanned, and the others scan only as far as
    their upper bound. Same values."""
    h, w = occ.shape
    n = pts.shape[0]
    out = np.full(n, cap)
    for i in range(n):
        px, py = pts[i, 0], pts[i, 1]
        cx, cy, off = _near_cell(px, py, h, w)
        f = field[cy, cx]
        if f - off >= cap:
            continue
        out[i] = _scan_point(occ, px, py, cx, cy, int(math.ceil(min(cap, f + off))) + 1, cap)
    return out


@njit(cache=True)
def edge_clearance_cells_field(occ, field, pts, cap):
    """:func:`edge_clearance_cells` with ``field`` as a guide: every point of an edge of length
    ``L`` lies within ``L / 2`` of its midpoint ``m``, so the edge's clearance is at least
    ``field[c] - |m - c| - L / 2`` (``c`` the cell centre nearest ``m``); an edge whose bound
    reaches ``cap`` is not scanned, and at most ``field[c] + |m - c|`` (the midpoint's), so the
    others scan only that far. Same values (an uncapped scan no longer visits the whole map)."""
    h, w = occ.shape
    n = pts.shape[0]
    out = np.full(max(n - 1, 0), cap)
    for i in range(n - 1):
        ax, ay, bx, by = pts[i, 0], pts[i, 1], pts[i + 1, 0], pts[i + 1, 1]
        cx, cy, off = _near_cell(0.5 * (ax + bx), 0.5 * (ay + by), h, w)
        f = field[cy, cx]
        if f - off - 0.5 * math.sqrt((bx - ax) ** 2 + (by - ay) ** 2) >= cap:
            continue
        # the midpoint's clearance bounds the edge's from above: scan no farther than that
        out[i] = edge_clearance_cells(occ, pts[i : i + 2], min(cap, f + off + 1e-6))[0]
    return out


def _cached_field(grid):
    """The grid's centre-to-square field when something already computed it (the robot profile
    always has), else None: the plain scans are then used rather than computing it here."""
    return grid.__dict__.get("square_clearance_cells")


def clearance_capped_m(grid, xy_m: np.ndarray, cap_m: float) -> np.ndarray:
    """Exact clearance [m] of grid-frame points to the obstacle squares of ``grid``, capped at
    ``cap_m`` (equal to :meth:`GridMap.clearance_at` wherever that is below the cap)."""
    g = np.ascontiguousarray(grid.world_to_grid(xy_m))
    field = _cached_field(grid)
    if field is not None:
        return point_clearance_cells_field(grid.occupancy, field, g, float(cap_m / grid.resolution)) * grid.resolution
    return point_clearance_cells(grid.occupancy, g, float(cap_m / grid.resolution)) * grid.resolution


def polyline_clearance_m(grid, points_m: np.ndarray, *, cap_m: float = math.inf) -> np.ndarray:
    """Exact distance [m] from each edge of a grid-frame polyline to the nearest obstacle square.

    Capped at ``cap_m`` (the scan only looks that far; ``inf`` is replaced by the map diagonal).
    ``(N, 2)`` in, ``(N - 1,)`` out.
    """
    p = np.ascontiguousarray(grid.world_to_grid(np.asarray(points_m, np.float64).reshape(-1, 2)))
    diag = math.hypot(grid.width, grid.height) + 2.0
    cap = min(diag, cap_m / grid.resolution) if math.isfinite(cap_m) else diag
    field = _cached_field(grid)
    if field is not None:
        return edge_clearance_cells_field(grid.occupancy, field, p, float(cap)) * grid.resolution
    return edge_clearance_cells(grid.occupancy, p, float(cap)) * grid.resolution


@njit(cache=True)
def _ring_clearance(occ, pts, budget):
    """Exact distance [cells] from each point (continuous cell coordinates) to the nearest obstacle
    square, by scanning square rings of cells around it: a cell on ring ``k`` (Chebyshev distance
    ``k`` from the point's nearest cell centre) is at least ``k - 1`` away, so the scan stops once
    the best distance found is ``<= k - 1``. ``ok[i]`` is False when point ``i`` would need more
    than ``budget`` cells (a sparse map: then ask a KD-tree)."""
    h, w = occ.shape
    n = pts.shape[0]
    out = np.full(n, np.inf)
    ok = np.ones(n, np.bool_)
    for i in range(n):
        px, py = pts[i, 0], pts[i, 1]
        cx, cy = int(math.floor(px + 0.5)), int(math.floor(py + 0.5))
        k = max(0, -cx, cx - (w - 1), -cy, cy - (h - 1))  # the first ring that meets the map
        best = np.inf
        visited = 0
        while best > k - 1:
            xa, xb = max(0, cx - k), min(w - 1, cx + k)
            ya, yb = max(0, cy - k + 1), min(h - 1, cy + k - 1)
            for y in (cy - k, cy + k):
                if 0 <= y < h:
                    for x in range(xa, xb + 1):
                        if occ[y, x]:
                            d = point_box_distance(px, py, x - 0.5, y - 0.5, x + 0.5, y + 0.5)
                            if d < best:
                                best = d
                if k == 0:
                    break
            for x in (cx - k, cx + k):
                if 0 <= x < w:
                    for y in range(ya, yb + 1):
                        if occ[y, x]:
                            d = point_box_distance(px, py, x - 0.5, y - 0.5, x + 0.5, y + 0.5)
                            if d < best:
                                best = d
                if k == 0:
                    break
            visited += 8 * k + 1
            if cx - k <= 0 and cx + k >= w - 1 and cy - k <= 0 and cy + k >= h - 1:
                break  # every cell of the map seen
            if visited > budget:
                ok[i] = False
                break
            k += 1
        out[i] = best
    return out, ok


def points_clearance_cells(occupancy: np.ndarray, pts_cells: np.ndarray, *, tree=None, budget: int = 250_000) -> np.ndarray:
    """Exact distance [cells] from ``(N, 2)`` points (continuous cell coordinates, centres at
    integers) to the nearest obstacle square; ``inf`` without obstacles. The border is not an
    obstacle. Ring scans around each point (:func:`_ring_clearance`); a point farther than about
    ``sqrt(budget) / 2`` cells from every obstacle asks ``tree()`` (a ``cKDTree`` of the obstacle
    cell centres, built only then) for the squares within reach."""
    occ = np.ascontiguousarray(np.asarray(occupancy, dtype=np.bool_))
    g = np.ascontiguousarray(np.asarray(pts_cells, dtype=np.float64).reshape(-1, 2))
    if not occ.any():
        return np.full(len(g), np.inf)
    out, ok = _ring_clearance(occ, g, int(budget))
    far = np.nonzero(~ok)[0]
    if len(far):
        if tree is None:
            from scipy.spatial import cKDTree

            ys, xs = np.nonzero(occ)
            t = cKDTree(np.stack([xs, ys], axis=1).astype(np.float64))
        else:
            t = tree()
        d0, _ = t.query(g[far], k=1)
        for j, i in enumerate(far):
            # the nearest square lies among centres within d0 + (sqrt(2) - 1) / 2 of the point
            c = t.data[t.query_ball_point(g[i], float(d0[j]) + 0.2072)]
            dd = np.maximum(np.abs(g[i] - c) - 0.5, 0.0)
            out[i] = float(np.sqrt((dd**2).sum(axis=1)).min())
    return out


@njit(cache=True)
def _edt_from_ft(ft):
    """``sqrt((fi - i)^2 + (fj - j)^2)`` per cell of a feature transform ``(2, H, W)``: the float64
    operations ``scipy.ndimage.distance_transform_edt`` applies to its own feature transform."""
    h, w = ft.shape[1], ft.shape[2]
    out = np.empty((h, w), np.float64)
    for i in range(h):
        for j in range(w):
            di = float(ft[0, i, j] - i)
            dj = float(ft[1, i, j] - j)
            out[i, j] = math.sqrt(di * di + dj * dj)
    return out


def centre_edt_cells(occupancy: np.ndarray) -> np.ndarray:
    """Distance [cells] from each cell centre to the nearest obstacle cell centre, ``[H, W]``
    float64: ``scipy.ndimage.distance_transform_edt(~occupancy)`` bit for bit (its feature
    transform, then the distances in one compiled pass instead of through ``(2, H, W)`` float64
    temporaries: a third of the time and memory on a 2000 x 2000 map); ``inf`` everywhere when
    there is no obstacle, as :attr:`GridMap.clearance_cells`."""
    from scipy import ndimage

    occ = np.asarray(occupancy, dtype=bool)
    if not occ.any():
        return np.full(occ.shape, np.inf)
    ft = ndimage.distance_transform_edt(~occ, return_distances=False, return_indices=True)
    return _edt_from_ft(ft)
