"""A fast, exact test of the oriented footprint's clearance against a bar: disc bounds first, the
exact polygon clearance only near the bar.

The exact clearance ``C`` of the convex footprint at a pose (:func:`poly_static_clearance`: the separating-axis distance to every obstacle square near the polygon, and
the distance to the map's edge) scans the squares of the polygon's bounding box, hundreds to
thousands at 5 cm a cell. Most poses a DWA rollout or a backup manoeuvre visits are either far from
everything or plainly in a wall, and two bounds from the centre clearance field
(:mod:`core.clearance.field`, one lookup per disc) settle them:

* **Covering discs** ``D_i`` (centre ``p_i``, radius ``rho_i``, body frame, the polygon cut into
  ``k`` slabs along its longer side, each slab's part inside the disc through its bounding box's
  corners): the polygon lies in their union, so ``C >= min_i (d(p_i) - rho_i)`` with ``d`` the
  field's guaranteed *lower* bound of the distance to the nearest obstacle square.
* **Inscribed discs** ``E_i`` (the same centres, radius the centre's distance to the polygon's
  boundary): each lies in the polygon, so ``C <= max(0, d(p_i) - r_i)``, taken only where the field
  says its value is *exact*.

The map's edge is measured at the polygon's vertices (exact, the polygon is convex). So a pose is
settled as clear when the lower bound reaches the bar, as failing when the upper bound is below it,
and only in between (the bar within ``max_i rho_i - r_in`` plus the field's slack of the polygon's
clearance, a few centimetres) is the exact clearance computed: the answer is always the exact one.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..clearance.field import _clearance3, static_clearance_pair
from ..clearance.polygon import polygon_box_distance, pose_vertices
from ..clearance.squares import point_box_distance

__all__ = ["disc_cover", "cover_array", "clearance_at_least", "poly_static_clearance"]

COVER_LOSS_M = 0.03
"""Largest excess [m] of a covering disc over the footprint's half-width: the band above the bar in
which the covering discs cannot prove a pose clear (the exact clearance decides there)."""


def _clip_x(v: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """The convex polygon ``v`` ``(n, 2)`` cut to ``lo <= x <= hi`` (Sutherland-Hodgman)."""
    def cut(poly: list, keep, at) -> list:
        out = []
        for i in range(len(poly)):
            a, b = poly[i], poly[(i + 1) % len(poly)]
            ka, kb = keep(a), keep(b)
            if ka:
                out.append(a)
            if ka != kb:
                t = (at - a[0]) / (b[0] - a[0])
                out.append((at, a[1] + t * (b[1] - a[1])))
        return out

    poly = [tuple(p) for p in v]
    poly = cut(poly, lambda p: p[0] >= lo, lo)
    poly = cut(poly, lambda p: p[0] <= hi, hi) if poly else poly
    return np.array(poly, np.float64).reshape(-1, 2)


def _inside_distance(v: np.ndarray, p: np.ndarray) -> float:
    """Distance [m] from ``p`` inside the convex counter-clockwise polygon ``v`` to its boundary
    (0 outside or on it)."""
    best = math.inf
    n = len(v)
    for i in range(n):
        a, b = v[i], v[(i + 1) % n]
        e = b - a
        cross = e[0] * (p[1] - a[1]) - e[1] * (p[0] - a[0])  # >= 0 left of (inside) the edge
        best = min(best, cross / math.hypot(e[0], e[1]))
    return max(0.0, best)


def disc_cover(vertices_m: np.ndarray, *, loss_m: float = COVER_LOSS_M, max_discs: int = 16) -> np.ndarray:
    """``(k, 4)`` the discs ``[cx, cy, rho, r_in]`` (body frame [m]) of the convex counter-clockwise
    footprint ``vertices_m`` ``(n, 2)`` (see the module doc): the polygon cut along its longer
    bounding-box side into the fewest equal slabs (at most ``max_discs``) whose covering discs exceed
    the short half-extent by at most ``loss_m``; each centre's covering radius ``rho`` and inscribed
    radius ``r_in`` (its distance to the polygon's boundary, 0 on or outside it)."""
    v = np.asarray(vertices_m, np.float64)
    swap = np.ptp(v[:, 1]) > np.ptp(v[:, 0])
    w = v[:, ::-1] if swap else v  # the longer side along x (a reflection: the polygon turns clockwise)
    lo, hi = float(w[:, 0].min()), float(w[:, 0].max())
    half_w = 0.5 * float(np.ptp(w[:, 1]))
    k = 1
    while k < max_discs and math.hypot(half_w, 0.5 * (hi - lo) / k) - half_w > loss_m:
        k += 1
    cs, rs = [], []
    for i in range(k):
        a, b = lo + (hi - lo) * i / k, lo + (hi - lo) * (i + 1) / k
        part = _clip_x(w, a, b)
        y0, y1 = float(part[:, 1].min()), float(part[:, 1].max())
        c = np.array([0.5 * (a + b), 0.5 * (y0 + y1)])
        cs.append(c)
        rs.append(float(np.max(np.hypot(part[:, 0] - c[0], part[:, 1] - c[1]))) * (1.0 + 1e-12) + 1e-12)
    centres = np.array(cs)
    if swap:
        centres = centres[:, ::-1].copy()
    r_in = np.array([_inside_distance(v, c) for c in centres])
    return np.ascontiguousarray(np.c_[centres, np.array(rs), r_in], np.float64)


_COVERS: dict[bytes, np.ndarray] = {}


def cover_array(vertices_m: np.ndarray) -> np.ndarray:
    """:func:`disc_cover` of ``vertices_m``, computed once per footprint."""
    v = np.ascontiguousarray(vertices_m, np.float64)
    key = v.tobytes()
    got = _COVERS.get(key)
    if got is None:
        got = _COVERS.setdefault(key, disc_cover(v))
    return got


@njit(cache=True)
def clearance_at_least(vb, r_circ, cov, x, y, yaw, fa, need, cap):
    """A value ``c`` of the footprint ``vb``'s static clearance at the pose ``(x, y, yaw)`` for the
    test ``C >= need`` (``need <= cap``), ``cov`` its :func:`disc_cover`: when
    ``c >= need`` it is a lower bound of ``min(C, cap)`` (so ``C >= need``, and ``c - need`` of
    body-point motion keeps it); when ``c < need``, ``C < need`` too. Exact where the bounds do not
    settle it (:func:`poly_static_clearance` capped at ``cap``)."""
    co, si = math.cos(yaw), math.sin(yaw)
    # the map's edge, at the vertices (exact)
    w, h, res, ox, oy = fa[7], fa[8], fa[9], fa[10], fa[11]
    edge = cap
    for i in range(vb.shape[0]):
        px = x + co * vb[i, 0] - si * vb[i, 1]
        py = y + si * vb[i, 0] + co * vb[i, 1]
        bd = min(px - ox, ox + w * res - px, py - oy, oy + h * res - py)
        if bd < edge:
            edge = bd
    if edge < need:
        return max(edge, 0.0)
    lower = edge
    upper = edge
    for i in range(cov.shape[0]):
        px = x + co * cov[i, 0] - si * cov[i, 1]
        py = y + si * cov[i, 0] + co * cov[i, 1]
        rho, r_in = cov[i, 2], cov[i, 3]
        est, lo, exact = _clearance3(px, py, fa, cap + rho)
        if lo - rho < lower:
            lower = lo - rho
        if exact and lo <= cap + rho and r_in > 0.0:  # est is the exact distance here
            u = max(est - r_in, 0.0)
            if u < upper:
                upper = u
    if lower >= need:
        return min(lower, cap)
    if upper < need:
        return upper
    return poly_static_clearance(vb, r_circ, x, y, yaw, fa, cap)


@njit(cache=True)
def poly_static_clearance(vb, r_circ, x, y, yaw, fa, cap):
    """Exact clearance [m] of the footprint ``vb`` (body frame [m]) at the grid-frame pose ``(x, y,
    yaw)`` to the obstacle squares and the edge of the map of ``fa`` (a
    :meth:`~core.clearance.ClearanceField.kernel_args`), capped at ``cap``; 0 where it meets one.
    The squares come from the field's occupancy, the field's lower bound only skips far poses."""
    occ = fa[4]
    w, h, res, ox, oy = fa[7], fa[8], fa[9], fa[10], fa[11]
    pv = pose_vertices(vb, x, y, yaw)
    best = cap
    xmin, xmax, ymin, ymax = pv[0, 0], pv[0, 0], pv[0, 1], pv[0, 1]
    for i in range(pv.shape[0]):
        px, py = pv[i, 0], pv[i, 1]
        xmin = min(xmin, px)
        xmax = max(xmax, px)
        ymin = min(ymin, py)
        ymax = max(ymax, py)
        bd = min(px - ox, ox + w * res - px, py - oy, oy + h * res - py)  # a convex set: its vertices
        if bd <= 0.0:
            return 0.0
        if bd < best:
            best = bd
    _c, c_lo = static_clearance_pair(x, y, fa, best + r_circ)
    if c_lo - r_circ >= best:
        return best
    lo_x = max(0, int(math.floor((xmin - best - ox) / res)))
    hi_x = min(w - 1, int(math.floor((xmax + best - ox) / res)))
    lo_y = max(0, int(math.floor((ymin - best - oy) / res)))
    hi_y = min(h - 1, int(math.floor((ymax + best - oy) / res)))
    for yy in range(lo_y, hi_y + 1):
        y0 = oy + yy * res
        for xx in range(lo_x, hi_x + 1):
            if not occ[yy, xx]:
                continue
            x0 = ox + xx * res
            if point_box_distance(x, y, x0, y0, x0 + res, y0 + res) - r_circ >= best:
                continue
            d = polygon_box_distance(pv, x0, y0, x0 + res, y0 + res)
            if d < best:
                best = d
                if best <= 0.0:
                    return 0.0
    return best
