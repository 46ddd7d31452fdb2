"""The DWA's clearance field: exact distance from any point to the nearest obstacle square, fast.

A lattice of ``sub`` points per cell side (:func:`lattice_subdivision`) holds the cell centres,
edge midpoints and corners; its EDT with feature transform is exact at lattice points, and a query
anywhere measures the few obstacle squares touching the features around it (:class:`ClearanceField`).
The numba kernels take :meth:`ClearanceField.kernel_args` so callers (the DWA's rollouts) stay
independent of the storage.
"""

from __future__ import annotations

import math
import weakref

import numpy as np
from numba import njit
from scipy import ndimage

from ..grid import GridMap

__all__ = ["ClearanceField", "clearance_field", "lattice_subdivision", "static_clearance_pair", "static_clearance",
           "border_distance"]


@njit(cache=True)
def _squares_near(gx, gy, i0, j0, lo, hi, feat, occ, lw, lh, w, h, sub):
    """Smallest squared distance [cells^2] from (gx, gy) to the obstacle squares touching the
    features of lattice points (i0 + lo .. i0 + hi - 1, j0 + lo .. j0 + hi - 1)."""
    best = math.inf
    last1 = -1  # the two features measured last (neighbours mostly share features)
    last2 = -1
    for di in range(lo, hi):
        ii = i0 + di
        if ii < 0 or ii >= lh:
            continue
        for dj in range(lo, hi):
            jj = j0 + dj
            if jj < 0 or jj >= lw:
                continue
            q = feat[ii * lw + jj]
            if q < 0 or q == last1 or q == last2:
                continue
            last2 = last1
            last1 = q
            qi = q // lw
            qj = q - qi * lw
            for cx in range((qj - 1) // sub, qj // sub + 1):
                if cx < 0 or cx >= w:
                    continue
                for cy in range((qi - 1) // sub, qi // sub + 1):
                    if cy < 0 or cy >= h or not occ[cy, cx]:
                        continue
                    ddx = abs(gx - cx) - 0.5
                    ddy = abs(gy - cy) - 0.5
                    if ddx < 0.0:
                        ddx = 0.0
                    if ddy < 0.0:
                        ddy = 0.0
                    d2 = ddx * ddx + ddy * ddy
                    if d2 < best:
                        best = d2
    return best


@njit(cache=True)
def static_clearance_pair(px, py, fa, far_m):
    """``(estimate, lower)`` distance [m] from (px, py) to the nearest obstacle square; 0 off the map.

    ``fa`` is :meth:`ClearanceField.kernel_args`. ``feat`` holds, for every point of the lattice, the flat index of its nearest obstacle
    lattice point; the candidates are the obstacle squares touching the features of the 4 x 4
    lattice points around (px, py), and the result is exact (estimate = lower). When the lattice
    distance already proves the clearance exceeds ``far_m``, the lattice is interpolated instead:
    ``estimate`` is the bilinear value (smooth, for cost terms), ``lower`` a guaranteed lower bound
    (the best of the 4 surrounding lattice values less the distance to each; for skipping ahead).
    """
    feat, dist, occ, lw, lh, w, h, res, ox, oy = fa
    gx = (px - ox) / res - 0.5
    gy = (py - oy) / res - 0.5
    if gx < -0.5 or gx > w - 0.5 or gy < -0.5 or gy > h - 0.5:
        return 0.0, 0.0
    sub = (lw - 1) // w  # lattice points per cell side
    lj = sub * (gx + 0.5)
    li = sub * (gy + 0.5)
    j0 = int(lj)
    i0 = int(li)
    if j0 > lw - 2:
        j0 = lw - 2
    if i0 > lh - 2:
        i0 = lh - 2
    # a lower bound from the 4 lattice points around p: exact there and 1-Lipschitz in between, so
    # max_i(d_i - |p - c_i|) (within 0.1 cell of the truth where the field is locally linear)
    fj = lj - j0
    fi = li - i0
    if fj > 1.0:
        fj = 1.0
    if fi > 1.0:
        fi = 1.0
    b = i0 * lw + j0
    d00 = dist[b]
    d01 = dist[b + 1]
    d10 = dist[b + lw]
    d11 = dist[b + lw + 1]
    sp = 1.0 / sub  # lattice spacing [cells]
    lo = d00 - sp * math.sqrt(fi * fi + fj * fj)
    t = d01 - sp * math.sqrt(fi * fi + (1.0 - fj) ** 2)
    if t > lo:
        lo = t
    t = d10 - sp * math.sqrt((1.0 - fi) ** 2 + fj * fj)
    if t > lo:
        lo = t
    t = d11 - sp * math.sqrt((1.0 - fi) ** 2 + (1.0 - fj) ** 2)
    if t > lo:
        lo = t
    if lo == math.inf:  # no obstacle on the map at all
        return math.inf, math.inf
    lower = (lo - 1e-6 * (1.0 + lo)) * res  # the float32 lattice, rounded down
    if lower > far_m:
        est = ((1 - fi) * ((1 - fj) * d00 + fj * d01) + fi * ((1 - fj) * d10 + fj * d11)) * res
        if est < lower:
            est = lower
        return est, lower
    # the 2 x 2 lattice points around p find the nearest square whenever it is within half a cell
    # (checked on 10^6 random points, tests/test_dwa.py); farther out, the 4 x 4 block does
    best = _squares_near(gx, gy, i0, j0, 0, 2, feat, occ, lw, lh, w, h, sub)
    if best >= 0.25:
        best = min(best, _squares_near(gx, gy, i0, j0, -1, 3, feat, occ, lw, lh, w, h, sub))
    if best == math.inf:
        return math.inf, math.inf
    d = math.sqrt(best) * res
    return d, d


@njit(cache=True)
def border_distance(px, py, fa):
    """Distance [m] from (px, py) to the map's edge (negative off the map)."""
    w, h, res, ox, oy = fa[5], fa[6], fa[7], fa[8], fa[9]
    return min(px - ox, ox + w * res - px, py - oy, oy + h * res - py)


@njit(cache=True)
def static_clearance(px, py, fa, far_m):
    """Distance [m] from (px, py) to the nearest obstacle square (0 off the map); exact up to
    ``far_m``, an interpolated value above (see :func:`static_clearance_pair`)."""
    return static_clearance_pair(px, py, fa, far_m)[0]


@njit(cache=True)
def _static_clearance_many(pts, fa, far_m):
    out = np.empty(pts.shape[0])
    for i in range(pts.shape[0]):
        out[i] = static_clearance(pts[i, 0], pts[i, 1], fa, far_m)
    return out


def lattice_subdivision(resolution_m: float, shape: tuple[int, int] = (1, 1), *, max_points: int = 4_000_000) -> int:
    """Lattice points per cell side: even, so cell centres, edges and corners are lattice points;
    fine enough for a spacing of at most 5 cm (2 at 0.1 m/cell and finer, 20 at 1 m/cell) unless
    the lattice would exceed ``max_points`` (then coarser, never below 2). A finer lattice gives a
    tighter cheap lower bound, so the DWA needs fewer exact queries."""
    sub = 2 * max(1, int(math.ceil(resolution_m / 0.1 - 1e-9)))
    h, w = shape
    while sub > 2 and (sub * h + 1) * (sub * w + 1) > max_points:
        sub -= 2
    return sub


def _lattice_mask(occ: np.ndarray, sub: int) -> np.ndarray:
    """Lattice ``(sub*H+1, sub*W+1)``: True where the point lies in a closed obstacle square."""
    h, w = occ.shape
    mask = np.zeros((sub * h + 1, sub * w + 1), dtype=bool)
    for di in range(sub + 1):
        for dj in range(sub + 1):
            mask[di:di + sub * h:sub, dj:dj + sub * w:sub] |= occ
    return mask


def _lattice_edt(mask: np.ndarray, sub: int) -> tuple[np.ndarray, np.ndarray]:
    """Distances [cells] (float32) and flat nearest-obstacle indices (int32, -1 if none) on a lattice."""
    lh, lw = mask.shape
    if not mask.any():
        return np.full(mask.shape, np.inf, np.float32), np.full(mask.shape, -1, np.int32)
    d, idx = ndimage.distance_transform_edt(~mask, sampling=1.0 / sub, return_indices=True)
    feat = (idx[0].astype(np.int64) * lw + idx[1]).astype(np.int32)
    return d.astype(np.float32), feat


_FIELDS: "weakref.WeakKeyDictionary[GridMap, tuple[np.ndarray, np.ndarray]]" = weakref.WeakKeyDictionary()
"""Cached ``(dist, feat)`` lattices per grid. The values must not refer to their grid (a field does):
a weak-key entry whose value holds its key is never freed, and a simulation that senses cells
makes a new grid and field every time (issue 15 found 9 GB in one sweep worker)."""


class ClearanceField:
    """Exact distance to the nearest obstacle square for a disc robot, precomputed for one GridMap.

    Built once per (immutable) grid: an EDT with feature transform on a lattice of ``sub`` points
    per cell side (``(sub*H+1, sub*W+1)``, ``sub`` even, :func:`lattice_subdivision`), which holds
    the cell centres, edge midpoints and corners. Every coordinate of a lattice point is a multiple
    of the spacing and so is every side of every obstacle square, so the nearest point of the
    union of squares to a lattice point is itself a lattice point: the lattice EDT is exact there.
    A query at any point measures the obstacle squares touching the features of the 2 x 2 (within
    half a cell) or 4 x 4 surrounding lattice points (equal to ``GridMap.clearance_at`` on 10^6
    random points; tests/test_dwa.py); the DWA asks for exactness only near its safety bar and
    otherwise interpolates. Off the map counts as an obstacle (clearance 0): the robot must stay
    on its map.

    Use :func:`clearance_field` (cached per grid instance, never stale because grids never change)
    and :meth:`with_obstacles` for a local, exact update when sensed obstacles are added.
    """

    __slots__ = ("grid", "dist", "feat", "__weakref__")

    def __init__(self, grid: GridMap, dist: np.ndarray, feat: np.ndarray) -> None:
        self.grid = grid
        self.dist = dist
        self.feat = feat
        for a in (self.dist, self.feat):
            a.setflags(write=False)

    @classmethod
    def build(cls, grid: GridMap) -> "ClearanceField":
        """Full lattice EDT of ``grid`` (prefer :func:`clearance_field`, which caches)."""
        sub = lattice_subdivision(grid.resolution, grid.shape)
        d, f = _lattice_edt(_lattice_mask(grid.occupancy, sub), sub)
        return cls(grid, d, f)

    @property
    def sub(self) -> int:
        """Lattice points per cell side (:func:`lattice_subdivision`)."""
        return (self.dist.shape[1] - 1) // self.grid.width

    def kernel_args(self):
        """The tuple the numba kernels (:func:`static_clearance_pair`, :func:`static_clearance`,
        :func:`border_distance`) take for this field."""
        g = self.grid
        return (self.feat.reshape(-1), self.dist.reshape(-1), g.occupancy, self.dist.shape[1], self.dist.shape[0],
                g.width, g.height, g.resolution, g.origin[0], g.origin[1])

    def at(self, points_m: np.ndarray, *, far_m: float = math.inf) -> np.ndarray:
        """Clearance [m] at ``(N, 2)`` map-frame points (``(N,)``; a scalar for one ``(2,)`` point).

        Values above ``far_m`` may be returned as a lower bound that is still above ``far_m``.
        """
        p = np.ascontiguousarray(np.atleast_2d(np.asarray(points_m, dtype=np.float64)))
        out = _static_clearance_many(p, self.kernel_args(), float(far_m))
        return out if np.ndim(points_m) > 1 else float(out[0])

    @property
    def centre_clearance_m(self) -> np.ndarray:
        """``[H, W]`` exact distance [m] from each cell centre to the nearest obstacle square."""
        k = self.sub
        return self.dist[k // 2::k, k // 2::k].astype(np.float64) * self.grid.resolution

    def with_obstacles(self, cells: np.ndarray, *, cap_m: float = 3.0) -> "ClearanceField":
        """The field of ``grid.with_obstacles(cells)``, updated in a window around the new cells.

        Exact wherever the new clearance is <= ``cap_m``; elsewhere it stays a valid upper bound
        above ``cap_m`` (the old obstacles are still there). The new field is cached for the new grid.
        """
        c = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
        new_grid = self.grid.with_obstacles(c)
        if len(c) == 0:
            return self
        if not np.isfinite(self.dist).any():  # the old map had no obstacle at all: rebuild
            out = ClearanceField.build(new_grid)
            _FIELDS[new_grid] = (out.dist, out.feat)
            return out
        lh, lw = self.dist.shape
        k = self.sub
        e = int(math.ceil(k * (cap_m / new_grid.resolution + 1.0)))  # window margin [lattice points]
        i_lo, i_hi = k * int(c[:, 1].min()), k * int(c[:, 1].max()) + k
        j_lo, j_hi = k * int(c[:, 0].min()), k * int(c[:, 0].max()) + k
        # inner window: where the new cells can lower a clearance below cap; outer: its sources
        ii0, ii1, ij0, ij1 = max(0, i_lo - e), min(lh - 1, i_hi + e), max(0, j_lo - e), min(lw - 1, j_hi + e)
        oi0, oi1, oj0, oj1 = max(0, ii0 - e), min(lh - 1, ii1 + e), max(0, ij0 - e), min(lw - 1, ij1 + e)
        # lattice rows oi0..oi1 touch cells (oi0 - k)//k .. oi1//k
        cy0, cy1 = max(0, (oi0 - k) // k), min(new_grid.height - 1, oi1 // k)
        cx0, cx1 = max(0, (oj0 - k) // k), min(new_grid.width - 1, oj1 // k)
        sub_mask = _lattice_mask(new_grid.occupancy[cy0:cy1 + 1, cx0:cx1 + 1], k)
        sub_d, sub_idx = _sub_edt(sub_mask, k)
        # sub lattice point (a, b) is global lattice point (k*cy0 + a, k*cx0 + b)
        a0, a1 = ii0 - k * cy0, ii1 - k * cy0 + 1
        b0, b1 = ij0 - k * cx0, ij1 - k * cx0 + 1
        d_new = sub_d[a0:a1, b0:b1]
        gi = sub_idx[0][a0:a1, b0:b1].astype(np.int64) + k * cy0
        gj = sub_idx[1][a0:a1, b0:b1].astype(np.int64) + k * cx0
        dist = np.array(self.dist, copy=True)
        feat = np.array(self.feat, copy=True)
        old = dist[ii0:ii1 + 1, ij0:ij1 + 1]
        better = d_new < old
        old[better] = d_new[better]
        ftile = feat[ii0:ii1 + 1, ij0:ij1 + 1]
        ftile[better] = (gi * lw + gj)[better].astype(np.int32)
        out = ClearanceField(new_grid, dist, feat)
        _FIELDS[new_grid] = (out.dist, out.feat)
        return out


def _sub_edt(mask: np.ndarray, sub: int):
    if not mask.any():
        z = np.zeros(mask.shape, np.int32)
        return np.full(mask.shape, np.inf, np.float32), (z, z)
    d, idx = ndimage.distance_transform_edt(~mask, sampling=1.0 / sub, return_indices=True)
    return d.astype(np.float32), (idx[0], idx[1])


def clearance_field(grid: GridMap) -> ClearanceField:
    """The :class:`ClearanceField` of ``grid``, built on first use and kept as long as the grid lives."""
    if not isinstance(grid, GridMap):
        raise ValueError(f"grid must be a GridMap, got {type(grid).__name__}")
    cached = _FIELDS.get(grid)
    f = None if cached is None else ClearanceField(grid, *cached)
    if f is None:
        f = ClearanceField.build(grid)
        _FIELDS[grid] = (f.dist, f.feat)
    return f
