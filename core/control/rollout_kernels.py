"""Inner pieces of the DWA's rollout kernel (:func:`core.control.dwa._evaluate`, paper Sec 2.4 and
the Eq 16-17 arcs) that skip work whose outcome is known, with results equal to the plain loops.

Each helper returns exactly what the plain computation returns (the same floating-point operations
on every term that can matter); it only leaves out terms that provably cannot change the result,
with a margin far above the rounding of those terms:

* :func:`clear_moving_below`: ``min(c, clearance to the movers)`` as the kernel's
  ``_clear_moving`` then ``if cm < c`` give it, with no square root for a mover whose squared
  distance already shows it is farther than ``c``;
* :func:`path_distance2`: the smallest squared distance from a point to a polyline's segments,
  starting at the segment nearest to the previous query and leaving out a segment whose bounding
  box is already farther (the minimum of a set does not depend on the order it is taken in);
* :func:`cost_order`: the admissible samples in cost order, as numpy's stable argsort gives them.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["clear_moving_below", "path_boxes", "path_distance2", "obstacles_bad", "cost_order", "SKIP_MARGIN_M", "SKIP_MARGIN_M2"]

SKIP_MARGIN_M = 1e-9
"""A mover term is left out only when it is provably above ``c`` by this much [m] (rounding of
the terms is below 1e-12 m for coordinates within 1000 km)."""
SKIP_MARGIN_M2 = 1e-9
"""A segment is left out only when its box is farther than the best squared distance by this
[m^2] (its own squared distance rounds by far less)."""


@njit(cache=True, inline="always")
def clear_moving_below(px, py, t, movers, growth, c):
    """``min(c, cm)`` for ``cm`` the clearance [m] from (px, py) at rollout time ``t`` to the known
    movers (each at its constant-velocity prediction, its disc grown by ``growth * t``, and where
    it is now: :func:`core.control.dwa._clear_moving`), bit for bit.

    A term ``sqrt(q) - r - g`` with ``q >= (c + r + g + margin)^2`` is above ``c`` and cannot
    lower it, so its square root is not taken."""
    best = math.inf
    for k in range(movers.shape[0]):
        r = movers[k, 4]
        mx = movers[k, 0] + movers[k, 2] * t
        my = movers[k, 1] + movers[k, 3] * t
        q = (px - mx) ** 2 + (py - my) ** 2
        gt = growth * t
        lim = (c + r + gt) * (1.0 + 1e-12) + SKIP_MARGIN_M
        if not (lim < 0.0 or q >= lim * lim):
            d = math.sqrt(q) - r - gt
            if d < best:
                best = d
        q = (px - movers[k, 0]) ** 2 + (py - movers[k, 1]) ** 2
        lim = (c + r) * (1.0 + 1e-12) + SKIP_MARGIN_M
        if not (lim < 0.0 or q >= lim * lim):
            d = math.sqrt(q) - r
            if d < best:
                best = d
    return best if best < c else c


@njit(cache=True)
def path_boxes(path_pts):
    """``(S, 4)`` bounding boxes ``[x_lo, x_hi, y_lo, y_hi]`` of the S segments of a polyline."""
    n_seg = max(path_pts.shape[0] - 1, 0)
    out = np.empty((n_seg, 4))
    for s in range(n_seg):
        ax, ay = path_pts[s, 0], path_pts[s, 1]
        bx, by = path_pts[s + 1, 0], path_pts[s + 1, 1]
        out[s, 0] = min(ax, bx)
        out[s, 1] = max(ax, bx)
        out[s, 2] = min(ay, by)
        out[s, 3] = max(ay, by)
    return out


@njit(cache=True, inline="always")
def _segment_d2(ex, ey, path_pts, sgi):
    """Squared distance [m^2] from (ex, ey) to segment ``sgi`` (the DWA's path term)."""
    ax = path_pts[sgi, 0]
    ay = path_pts[sgi, 1]
    bx = path_pts[sgi + 1, 0] - ax
    by = path_pts[sgi + 1, 1] - ay
    l2 = bx * bx + by * by
    u = 0.0
    if l2 > 0.0:
        u = ((ex - ax) * bx + (ey - ay) * by) / l2
        if u < 0.0:
            u = 0.0
        elif u > 1.0:
            u = 1.0
    return (ex - ax - u * bx) ** 2 + (ey - ay - u * by) ** 2


@njit(cache=True, inline="always")
def path_distance2(ex, ey, path_pts, boxes, hint):
    """``(d2, nearest)``: the smallest squared distance [m^2] from (ex, ey) to the segments of
    ``path_pts`` (the minimum over every segment of the plain loop's value, bit for bit) and the
    segment that gave it; ``hint`` (a segment index) is tried first. A segment whose box
    (:func:`path_boxes`) is farther than the best so far plus :data:`SKIP_MARGIN_M2` is skipped."""
    n_seg = boxes.shape[0]
    best = _segment_d2(ex, ey, path_pts, hint)
    if best != best:  # NaN: the plain loop's minimum ignores it
        best = math.inf
    near = hint
    for sgi in range(n_seg):
        if sgi == hint:
            continue
        dx = max(boxes[sgi, 0] - ex, ex - boxes[sgi, 1], 0.0)
        dy = max(boxes[sgi, 2] - ey, ey - boxes[sgi, 3], 0.0)
        if dx * dx + dy * dy > best + SKIP_MARGIN_M2:
            continue
        d2 = _segment_d2(ex, ey, path_pts, sgi)
        if d2 < best:
            best = d2
            near = sgi
    return best, near


@njit(cache=True)
def obstacles_bad(o):
    """0 for a valid ``(K, 5)`` movers array (:data:`core.control.dwa.OBSTACLE_COLUMNS`), 1 if a value
    is not finite, 2 if a radius is negative (the first of the two checks that fails)."""
    for k in range(o.shape[0]):
        for j in range(o.shape[1]):
            if not math.isfinite(o[k, j]):
                return 1
    for k in range(o.shape[0]):
        if o[k, 4] < 0.0:
            return 2
    return 0


@njit(cache=True)
def cost_order(cost, adm):
    """``(order, ok)``: the indices of the ``adm`` samples in increasing ``cost``, ties in index order
    (``cand[np.argsort(cost[cand], kind="stable")]`` with ``cand = np.flatnonzero(adm)``: a stable
    sort's order is unique without NaN); ``ok`` False, and no order, when one of those costs is NaN."""
    n = 0
    for i in range(adm.shape[0]):
        if adm[i]:
            n += 1
    cand = np.empty(n, np.int64)
    c = np.empty(n)
    k = 0
    for i in range(adm.shape[0]):
        if adm[i]:
            if cost[i] != cost[i]:
                return cand[:0], False
            cand[k] = i
            c[k] = cost[i]
            k += 1
    return cand[np.argsort(c, kind="mergesort")], True
