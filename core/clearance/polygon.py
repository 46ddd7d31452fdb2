"""Exact clearance of an oriented convex polygon to the obstacle squares, and its footprint masks.

The robot's footprint (:class:`core.footprint.Footprint`) at a pose ``(x, y, yaw)`` is a convex
polygon; the obstacles are the closed unit squares of the occupied cells (cell coordinates here:
cell centres at integers, a square spans ``[i - 1/2, i + 1/2]``). Two questions, both exact:

* **Distance** from the posed polygon to one square (:func:`polygon_box_distance`): 0 when they
  meet (touching counts), by the separating axis theorem on the square's two axes and the polygon's
  edge normals; otherwise the nearest pair is a polygon vertex and the square or a square corner and
  a polygon edge (two disjoint convex polygons), so the minimum of those point distances.
* **Clearance** of a pose (:func:`polygon_clearance_cells`): the smallest such distance over the
  obstacle squares, capped. The centre-to-square field of the map (``GridMap.square_clearance_cells``)
  bounds it from both sides (the polygon holds its rotation centre and lies within the circumscribed
  radius ``R`` of it), so a pose far from everything costs one lookup and the others scan only the
  squares that can be nearest.

**Masks.** A planner that keeps the rotation centre on cell centres and the heading on bins asks the
same question many times, so the cells a footprint can touch are precomputed relative to the cell
of the rotation centre, as row spans ``(dy, x0, x1)`` (a convex polygon meets a contiguous run of
squares in each row): :func:`sweep_spans` marks every cell whose square lies within ``delta`` of
the polygon at any of a list of poses. A pose collides exactly when an obstacle lies in its mask
(``delta = 0``, touching counts), which a row prefix sum of the occupancy answers in one subtraction
per span (:func:`spans_hit`, :func:`padded_row_sums`; off-map cells are obstacles there).

**Between poses** (a motion from one pose to the next, position and heading interpolated
linearly), a mask is built from samples of the motion at most ``step`` apart in the displacement
of any body point (:func:`motion_samples`): every point of the body at an intermediate pose lies
within ``step / 2`` of where it is at the nearest sample, so a square that the moving body touches
lies within ``step / 2`` of the body at some sample. The mask with ``delta = step / 2`` therefore
holds every cell the motion touches: a conservative swept mask (it may refuse a motion that
clears a wall by less than ``step / 2``, never accept one that touches it).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .squares import point_box_distance, point_segment_distance

__all__ = ["pose_vertices", "polygon_box_distance", "polygon_clearance_cells", "motion_samples", "sweep_spans",
           "padded_row_sums", "spans_hit", "poses_clearance_m", "motion_clearance_m", "polygons_raster"]


@njit(cache=True)
def pose_vertices(vb, x, y, yaw):
    """``(n, 2)`` the body-frame vertices ``vb`` turned by ``yaw`` and moved to ``(x, y)``."""
    n = vb.shape[0]
    out = np.empty((n, 2))
    c, s = math.cos(yaw), math.sin(yaw)
    for i in range(n):
        out[i, 0] = x + c * vb[i, 0] - s * vb[i, 1]
        out[i, 1] = y + s * vb[i, 0] + c * vb[i, 1]
    return out


@njit(cache=True)
def polygon_box_distance(pv, x0, y0, x1, y1):
    """Exact distance from the convex counter-clockwise polygon ``pv`` ``(n, 2)`` to the closed box
    ``[x0, x1] x [y0, y1]``; 0 when they meet (touching included)."""
    n = pv.shape[0]
    xmin, xmax, ymin, ymax = pv[0, 0], pv[0, 0], pv[0, 1], pv[0, 1]
    for i in range(1, n):
        xmin = min(xmin, pv[i, 0])
        xmax = max(xmax, pv[i, 0])
        ymin = min(ymin, pv[i, 1])
        ymax = max(ymax, pv[i, 1])
    separated = xmax < x0 or xmin > x1 or ymax < y0 or ymin > y1
    if not separated:
        for i in range(n):
            j = i + 1 if i + 1 < n else 0
            ex, ey = pv[j, 0] - pv[i, 0], pv[j, 1] - pv[i, 1]
            # outward normal (ey, -ex): the polygon's largest projection is at this edge
            pmax = pv[i, 0] * ey - pv[i, 1] * ex
            smin = min(x0 * ey, x1 * ey) + min(-y0 * ex, -y1 * ex)
            if smin > pmax:
                separated = True
                break
    if not separated:
        return 0.0
    d = np.inf
    for i in range(n):
        d = min(d, point_box_distance(pv[i, 0], pv[i, 1], x0, y0, x1, y1))
    for i in range(n):
        j = i + 1 if i + 1 < n else 0
        ax, ay, bx, by = pv[i, 0], pv[i, 1], pv[j, 0], pv[j, 1]
        d = min(d, point_segment_distance(x0, y0, ax, ay, bx, by), point_segment_distance(x1, y0, ax, ay, bx, by))
        d = min(d, point_segment_distance(x0, y1, ax, ay, bx, by), point_segment_distance(x1, y1, ax, ay, bx, by))
    return d


@njit(cache=True)
def _pose_clearance(occ, field, vb, r_circ, x, y, yaw, cap):
    h, w = occ.shape
    cx = min(max(int(math.floor(x + 0.5)), 0), w - 1)
    cy = min(max(int(math.floor(y + 0.5)), 0), h - 1)
    off = math.sqrt((x - cx) ** 2 + (y - cy) ** 2)
    f = field[cy, cx]
    if f - off - r_circ >= cap:
        return cap
    # the polygon holds its rotation centre: its clearance is at most the centre's
    reach = min(cap, f + off)
    pv = pose_vertices(vb, x, y, yaw)
    xmin, xmax, ymin, ymax = pv[0, 0], pv[0, 0], pv[0, 1], pv[0, 1]
    for i in range(1, pv.shape[0]):
        xmin = min(xmin, pv[i, 0])
        xmax = max(xmax, pv[i, 0])
        ymin = min(ymin, pv[i, 1])
        ymax = max(ymax, pv[i, 1])
    lo_x = max(0, int(math.ceil(xmin - reach - 0.5)))
    hi_x = min(w - 1, int(math.floor(xmax + reach + 0.5)))
    lo_y = max(0, int(math.ceil(ymin - reach - 0.5)))
    hi_y = min(h - 1, int(math.floor(ymax + reach + 0.5)))
    best = cap
    for yy in range(lo_y, hi_y + 1):
        for xx in range(lo_x, hi_x + 1):
            if not occ[yy, xx]:
                continue
            x0, y0, x1, y1 = xx - 0.5, yy - 0.5, xx + 0.5, yy + 0.5
            if point_box_distance(x, y, x0, y0, x1, y1) - r_circ >= best:
                continue
            d = polygon_box_distance(pv, x0, y0, x1, y1)
            if d < best:
                best = d
                if best == 0.0:
                    return 0.0
    return best


@njit(cache=True)
def polygon_clearance_cells(occ, field, vb, poses, cap):
    """Exact distance [cells] from the footprint ``vb`` (body frame, cells) at each pose ``(x, y,
    yaw)`` of ``poses`` ``(M, 3)`` (continuous cell coordinates) to the nearest obstacle square of
    ``occ``, capped at ``cap``; 0 where it meets one. ``field``: the map's centre-to-square field
    (:func:`core.clearance.square_clearance_cells`). The map border is not an obstacle here."""
    m = poses.shape[0]
    out = np.empty(m)
    r_circ = 0.0
    for i in range(vb.shape[0]):
        r_circ = max(r_circ, math.sqrt(vb[i, 0] ** 2 + vb[i, 1] ** 2))
    for i in range(m):
        out[i] = _pose_clearance(occ, field, vb, r_circ, poses[i, 0], poses[i, 1], poses[i, 2], cap)
    return out


@njit(cache=True)
def _row_extent(pv, ylo, yhi):
    """``(a, b, ok)``: the x-range of the polygon's part within ``ylo <= y <= yhi``."""
    n = pv.shape[0]
    a, b = np.inf, -np.inf
    for i in range(n):
        j = i + 1 if i + 1 < n else 0
        px, py, qx, qy = pv[i, 0], pv[i, 1], pv[j, 0], pv[j, 1]
        if py == qy:
            if ylo <= py <= yhi:
                a = min(a, px, qx)
                b = max(b, px, qx)
            continue
        t1 = (ylo - py) / (qy - py)
        t2 = (yhi - py) / (qy - py)
        tmin = max(0.0, min(t1, t2))
        tmax = min(1.0, max(t1, t2))
        if tmin <= tmax:
            xa = px + tmin * (qx - px)
            xb = px + tmax * (qx - px)
            a = min(a, xa, xb)
            b = max(b, xa, xb)
    return a, b, a <= b


@njit(cache=True)
def _sweep_grid(vb, poses, delta, tol):
    """Local bool grid (and its lower-left cell) of the cells whose square lies within ``tol``
    (about ``delta``) of the polygon at any of ``poses`` (relative to cell (0, 0))."""
    m = poses.shape[0]
    n = vb.shape[0]
    gx0, gy0, gx1, gy1 = np.inf, np.inf, -np.inf, -np.inf
    for k in range(m):
        pv = pose_vertices(vb, poses[k, 0], poses[k, 1], poses[k, 2])
        for i in range(n):
            gx0 = min(gx0, pv[i, 0])
            gx1 = max(gx1, pv[i, 0])
            gy0 = min(gy0, pv[i, 1])
            gy1 = max(gy1, pv[i, 1])
    ix0 = int(math.ceil(gx0 - delta - 0.5)) - 1
    iy0 = int(math.ceil(gy0 - delta - 0.5)) - 1
    ix1 = int(math.floor(gx1 + delta + 0.5)) + 1
    iy1 = int(math.floor(gy1 + delta + 0.5)) + 1
    g = np.zeros((iy1 - iy0 + 1, ix1 - ix0 + 1), np.bool_)
    for k in range(m):
        pv = pose_vertices(vb, poses[k, 0], poses[k, 1], poses[k, 2])
        ymin, ymax = pv[0, 1], pv[0, 1]
        for i in range(1, n):
            ymin = min(ymin, pv[i, 1])
            ymax = max(ymax, pv[i, 1])
        for j in range(int(math.ceil(ymin - delta - 0.5)) - 1, int(math.floor(ymax + delta + 0.5)) + 2):
            a, b, ok = _row_extent(pv, j - 0.5 - delta, j + 0.5 + delta)
            if not ok:
                continue
            lo = int(math.ceil(a - delta - 0.5)) - 1
            hi = int(math.floor(b + delta + 0.5)) + 1
            left = lo
            while left <= hi and polygon_box_distance(pv, left - 0.5, j - 0.5, left + 0.5, j + 0.5) > tol:
                left += 1
            if left > hi:
                continue
            right = hi
            while right > left and polygon_box_distance(pv, right - 0.5, j - 0.5, right + 0.5, j + 0.5) > tol:
                right -= 1
            for i in range(left, right + 1):  # a convex set meets a contiguous run of a row's squares
                g[j - iy0, i - ix0] = True
    return g, ix0, iy0


def sweep_spans(vb: np.ndarray, poses: np.ndarray, delta: float, *, strict: bool = False) -> np.ndarray:
    """``(S, 3)`` int32 row spans ``(dy, x0, x1)`` (cells relative to cell (0, 0), where the poses'
    coordinates start) of every cell whose square lies within ``delta`` [cells] of the polygon
    ``vb`` (body frame, cells) at any of ``poses`` ``(M, 3)`` (cells, radians): distance ``<=
    delta`` (touching included; 1e-9 cells of rounding allowed), or ``< delta`` when ``strict``."""
    tol = float(delta) - 1e-9 if strict else float(delta) + 1e-9
    g, ix0, iy0 = _sweep_grid(np.ascontiguousarray(vb, np.float64), np.ascontiguousarray(poses, np.float64),
                              float(delta), tol)
    return _grid_spans(g, ix0, iy0)


@njit(cache=True)
def _grid_spans(g, ix0, iy0):
    """``(S, 3)`` int32 the runs of True of each row of ``g`` as ``(row + iy0, first + ix0, last + ix0)``."""
    h, w = g.shape
    n = 0
    for r in range(h):
        for c in range(w):
            if g[r, c] and (c == 0 or not g[r, c - 1]):
                n += 1
    out = np.empty((n, 3), np.int32)
    k = 0
    for r in range(h):
        c = 0
        while c < w:
            if g[r, c]:
                a = c
                while c + 1 < w and g[r, c + 1]:
                    c += 1
                out[k, 0], out[k, 1], out[k, 2] = r + iy0, a + ix0, c + ix0
                k += 1
            c += 1
    return out


def motion_samples(x0: float, y0: float, yaw0: float, x1: float, y1: float, yaw1: float, *, r_circ: float,
                   step: float) -> np.ndarray:
    """``(S, 3)`` poses along the motion from ``(x0, y0, yaw0)`` to ``(x1, y1, yaw1)`` (position and
    heading linear in one parameter; the heading the short way round), both ends included, so close
    that no point of a body within ``r_circ`` of its rotation centre moves more than ``step``
    between two neighbours (displacement <= |translation| + r_circ |rotation|)."""
    dyaw = (yaw1 - yaw0 + math.pi) % (2.0 * math.pi) - math.pi
    disp = math.hypot(x1 - x0, y1 - y0) + r_circ * abs(dyaw)
    n = max(1, int(math.ceil(disp / step - 1e-12)))
    t = np.linspace(0.0, 1.0, n + 1)
    return np.stack([x0 + t * (x1 - x0), y0 + t * (y1 - y0), yaw0 + t * dyaw], axis=1)


def padded_row_sums(occupancy: np.ndarray, pad: int) -> np.ndarray:
    """``(H + 2 pad, W + 2 pad + 1)`` int32 prefix sums along each row of the occupancy padded with
    ``pad`` obstacle cells on every side: cells ``x0..x1`` of row ``y`` hold
    ``s[y + pad, x1 + pad + 1] - s[y + pad, x0 + pad]`` obstacles (off-map cells count)."""
    occ = np.asarray(occupancy, dtype=bool)
    h, w = occ.shape
    p = np.ones((h + 2 * pad, w + 2 * pad), dtype=np.int32)
    p[pad:pad + h, pad:pad + w] = occ
    s = np.zeros((h + 2 * pad, w + 2 * pad + 1), dtype=np.int32)
    np.cumsum(p, axis=1, out=s[:, 1:])
    return s


@njit(cache=True)
def spans_hit(sums, pad, spans, lo, hi, cx, cy):
    """True when a span ``spans[lo:hi]`` placed at cell ``(cx, cy)`` holds an obstacle (or leaves
    the padded map, which counts as one), by the row sums of :func:`padded_row_sums`."""
    hh, ww = sums.shape
    for i in range(lo, hi):
        r = cy + spans[i, 0] + pad
        a = cx + spans[i, 1] + pad
        b = cx + spans[i, 2] + pad + 1
        if r < 0 or r >= hh or a < 0 or b >= ww:
            return True
        if sums[r, b] - sums[r, a] != 0:
            return True
    return False


def poses_clearance_m(grid, footprint, poses_m: np.ndarray, *, cap_m: float = math.inf) -> np.ndarray:
    """Exact clearance [m] of ``footprint`` at grid-frame poses ``(M, 3)`` ``[x_m, y_m, yaw_rad]`` to
    the obstacle squares of ``grid`` (0 where it meets one), capped at ``cap_m``."""
    p = np.asarray(poses_m, np.float64).reshape(-1, 3)
    if len(p) == 0:
        return np.zeros(0)
    g = np.empty_like(p)
    g[:, :2] = grid.world_to_grid(p[:, :2])
    g[:, 2] = p[:, 2]
    cap = cap_m / grid.resolution if math.isfinite(cap_m) else math.inf
    out = polygon_clearance_cells(grid.occupancy, grid.square_clearance_cells, footprint.scaled(1.0 / grid.resolution),
                                  np.ascontiguousarray(g), float(cap))
    return out * grid.resolution


@njit(cache=True)
def _motion_lows(occ, field, vb, poses, r_circ, step, cap):
    """Per motion between consecutive ``poses`` (cells, radians): a lower bound of the footprint's
    clearance along it, and the number of poses measured. First from its two ends: a pose at
    parameter t has moved no body point farther than ``t D`` from the first end and ``(1 - t) D``
    from the second (``D``: the displacement bound of :func:`motion_samples`), so the clearance is
    at least ``min(c0, c1) - D / 2``. Where that is not positive, the smallest exact clearance of
    samples at most ``step`` apart (those of :func:`motion_samples`), less half the step. Clearances
    are capped at ``cap`` (at least ``D / 2`` is asked of the ends)."""
    m = poses.shape[0]
    lows = np.full(max(m - 1, 0), np.inf)
    total = 0
    c_prev = -1.0
    cap_prev = -1.0
    for i in range(m - 1):
        x0, y0, a0 = poses[i, 0], poses[i, 1], poses[i, 2]
        x1, y1, a1 = poses[i + 1, 0], poses[i + 1, 1], poses[i + 1, 2]
        da = (a1 - a0 + math.pi) % (2.0 * math.pi) - math.pi
        disp = math.sqrt((x1 - x0) ** 2 + (y1 - y0) ** 2) + r_circ * abs(da)
        want = max(cap, 0.5 * disp + step)
        if c_prev >= 0.0 and cap_prev >= want:
            c0 = c_prev
        else:
            c0 = _pose_clearance(occ, field, vb, r_circ, x0, y0, a0, want)
            total += 1
        c1 = _pose_clearance(occ, field, vb, r_circ, x1, y1, a1, want)
        total += 1
        c_prev, cap_prev = c1, want
        if min(c0, c1) - 0.5 * disp > 0.0:
            lows[i] = min(min(c0, c1) - 0.5 * disp, cap)
            continue
        n = max(1, int(math.ceil(disp / step - 1e-12)))
        best = min(c0, c1, cap)
        for j in range(1, n):
            t = j / n
            c = _pose_clearance(occ, field, vb, r_circ, x0 + t * (x1 - x0), y0 + t * (y1 - y0), a0 + t * da, cap)
            if c < best:
                best = c
        lows[i] = best - 0.5 * step
        total += n - 1
    return lows, total


def motion_clearance_m(grid, footprint, poses_m: np.ndarray, *, step_m: float | None = None,
                       cap_m: float = math.inf) -> tuple[np.ndarray, int]:
    """``(per_motion_lower_m, samples)``: for each motion between consecutive grid-frame poses
    ``(M, 3)`` (position and heading interpolated linearly, the heading the short way round), a
    lower bound [m] on the footprint's clearance anywhere along it (:func:`_motion_lows`: from the
    two ends where they are clear enough, else the smallest exact clearance, capped at ``cap_m``, of
    samples at most ``step_m`` apart in body-point displacement (default a tenth of a cell;
    :func:`motion_samples`), less ``step_m / 2``). ``> 0`` proves the motion touches no obstacle
    square. Also returns how many poses were measured."""
    p = np.asarray(poses_m, np.float64).reshape(-1, 3)
    step = float(step_m) if step_m is not None else 0.1 * grid.resolution
    if len(p) < 2:
        return np.zeros(0), 0
    g = np.empty_like(p)
    g[:, :2] = grid.world_to_grid(p[:, :2])
    g[:, 2] = p[:, 2]
    res = grid.resolution
    cap = cap_m / res if math.isfinite(cap_m) else math.inf
    lows, n = _motion_lows(grid.occupancy, grid.square_clearance_cells, footprint.scaled(1.0 / res),
                           np.ascontiguousarray(g), footprint.circumscribed_radius_m / res, step / res, float(cap))
    return lows * res, int(n)


@njit(cache=True)
def polygons_raster(vb, poses, x0, y0, px, w, h, flags):
    """``[h, w]`` uint8 raster (row 0 at ``y0``, pixels ``px`` wide from ``x0``) of the union of the
    polygon ``vb`` (body frame) at ``poses`` ``(M, 3)``: 0 outside, 1 inside some pose, 2 inside a
    pose whose ``flags[i]`` is set (a pixel counts when its centre is inside, edges included). What
    the studio draws as a rectangular robot's swept footprint."""
    out = np.zeros((h, w), np.uint8)
    n = vb.shape[0]
    for i in range(poses.shape[0]):
        pv = pose_vertices(vb, poses[i, 0], poses[i, 1], poses[i, 2])
        xmin, xmax, ymin, ymax = pv[0, 0], pv[0, 0], pv[0, 1], pv[0, 1]
        for k in range(1, n):
            xmin = min(xmin, pv[k, 0])
            xmax = max(xmax, pv[k, 0])
            ymin = min(ymin, pv[k, 1])
            ymax = max(ymax, pv[k, 1])
        c0 = max(0, int(math.floor((xmin - x0) / px)))
        c1 = min(w - 1, int(math.ceil((xmax - x0) / px)))
        r0 = max(0, int(math.floor((ymin - y0) / px)))
        r1 = min(h - 1, int(math.ceil((ymax - y0) / px)))
        v = np.uint8(2 if flags[i] else 1)
        for r in range(r0, r1 + 1):
            cy = y0 + (r + 0.5) * px
            for c in range(c0, c1 + 1):
                if out[r, c] >= v:
                    continue
                cx = x0 + (c + 0.5) * px
                inside = True
                for k in range(n):
                    j = k + 1 if k + 1 < n else 0
                    if (pv[j, 0] - pv[k, 0]) * (cy - pv[k, 1]) - (pv[j, 1] - pv[k, 1]) * (cx - pv[k, 0]) < 0.0:
                        inside = False
                        break
                if inside:
                    out[r, c] = v
    return out
