"""The DWA's clearance field: exact distance from any point to the nearest obstacle square, fast.

A lattice of ``sub`` points per cell side (:func:`lattice_subdivision`) holds the cell centres,
edge midpoints and corners. Every coordinate of a lattice point is a multiple of the spacing and
so is every side of every obstacle square, so the nearest point of the union of squares to a
lattice point is itself a lattice point: the lattice EDT (with its feature transform) is exact
there. A query anywhere measures the obstacle squares touching the features of the 2 x 2 (within
half a cell) or 4 x 4 lattice points around it (:func:`static_clearance_pair`).

**Tiles, built lazily.** The lattice is stored in square tiles of at least ``TILE_CELLS`` cells a side,
built when a query first needs them (:meth:`ClearanceField.ensure_box`, called by the DWA for
the box its rollouts can reach, and by :meth:`ClearanceField.at` for its points), so a robot
tracking a path on a 2000 x 2000 map builds the corridor it drives through, not the whole map
(issue: 3.65 GB peak on a 1984 x 1984 map). A tile is the EDT of a window reaching ``exact_m``
(plus two cells) beyond it: a lattice value up to that reach is exact (an obstacle outside the
window is farther); a larger one is stored as the reach itself with no feature, a valid lower
bound. Where the window covers the whole map every value is exact and the tiles are those of the
full EDT (:meth:`ClearanceField.build`); tests compare the two. A lattice of up to
:data:`FULL_BUILD_POINTS` points is built whole at its first query (cheaper than windows). The numba kernels
take :meth:`ClearanceField.kernel_args`, so callers (the DWA's rollouts) never see the storage.
"""

from __future__ import annotations

import math
import weakref
from typing import TYPE_CHECKING

import numpy as np
from numba import njit
from scipy import ndimage

from ..params import check_number
from .squares import points_clearance_cells

if TYPE_CHECKING:  # core.grid imports this package (a GridMap's clearance fields are computed here)
    from ..grid import GridMap

__all__ = ["ClearanceField", "clearance_field", "lattice_subdivision", "static_clearance_pair", "static_clearance",
           "border_distance", "TILE_CELLS", "EXACT_M", "FULL_BUILD_POINTS"]

TILE_CELLS = 32
"""Cells per side of one lattice tile, at least (a tile side is a power of two of lattice points)."""
EXACT_M = 2.0
"""Default distance [m] up to which a lazily built field is exact (beyond: a lower bound at least
this large). The DWA needs radius + 1.5 safety margins + clearance influence (1.475 m by default)."""
FULL_BUILD_POINTS = 8_000_000
"""Lattices up to this many points are built whole at the first query (one EDT of the map is then
cheaper than windows with their margins: a 1674 x 1006 SLAM map at 3 cm has 6.7 M points, about
0.8 s and 50 MB); larger ones tile by tile."""


# ====================================================================== kernels
@njit(cache=True, inline="always")
def _dist_at(table, pdist, shift, ii, jj):
    """Lattice distance [cells] at (ii, jj) >= 0; -1 when its tile is not built. Tiles are
    ``2**shift`` lattice points a side (shifts and masks, not divisions, in the inner loops)."""
    t = table[ii >> shift, jj >> shift]
    if t < 0:
        return -1.0
    m = (1 << shift) - 1
    return pdist[t, ii & m, jj & m]


@njit(cache=True)
def _squares_near(gx, gy, i0, j0, lo, hi, fa):
    """``(best, exact)``: smallest squared distance [cells^2] from (gx, gy) to the obstacle squares
    touching the features of lattice points (i0 + lo .. i0 + hi - 1, j0 + lo .. j0 + hi - 1);
    ``exact`` is False when one of them has no feature (beyond a tile's exact reach, or unbuilt)."""
    table, pdist, pfeat, shift, occ, lw, lh, w, h, res, ox, oy, sub = fa
    m = (1 << shift) - 1
    best = math.inf
    exact = True
    last1 = -1  # the two features measured last (neighbours mostly share features)
    last2 = -1
    ia, ib, ja, jb = i0 + lo, i0 + hi - 1, j0 + lo, j0 + hi - 1
    if ia >= 0 and ja >= 0 and ib < lh and jb < lw and ia >> shift == ib >> shift and ja >> shift == jb >> shift:
        t = table[ia >> shift, ja >> shift]  # the whole block in one tile (nearly always): read it directly
        if t >= 0:
            pf = pfeat[t]
            pd = pdist[t]
            for ii in range(ia & m, (ib & m) + 1):
                for jj in range(ja & m, (jb & m) + 1):
                    q = pf[ii, jj]
                    if q < 0:
                        if pd[ii, jj] != math.inf:
                            exact = False
                        continue
                    if q == last1 or q == last2:
                        continue
                    last2 = last1
                    last1 = q
                    b = _squares_of_feature(gx, gy, q, occ, lw, w, h, sub)
                    if b < best:
                        best = b
            return best, exact
    for di in range(lo, hi):
        ii = i0 + di
        if ii < 0 or ii >= lh:
            continue
        for dj in range(lo, hi):
            jj = j0 + dj
            if jj < 0 or jj >= lw:
                continue
            t = table[ii >> shift, jj >> shift]
            if t < 0:
                exact = False
                continue
            q = pfeat[t, ii & m, jj & m]
            if q < 0:
                if pdist[t, ii & m, jj & m] != math.inf:
                    exact = False  # beyond the tile's exact reach (inf: no obstacle on the map)
                continue
            if q == last1 or q == last2:
                continue
            last2 = last1
            last1 = q
            b = _squares_of_feature(gx, gy, q, occ, lw, w, h, sub)
            if b < best:
                best = b
    return best, exact


@njit(cache=True)
def _squares_of_feature(gx, gy, q, occ, lw, w, h, sub):
    """Smallest squared distance [cells^2] from (gx, gy) to the obstacle squares touching the
    lattice point with flat index ``q``."""
    best = math.inf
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


@njit(cache=True, inline="always")
def _clearance3(px, py, fa, far_m):
    """``(estimate, lower, exact)`` distance [m] from (px, py) to the nearest obstacle square
    (see :func:`static_clearance_pair`); ``exact`` is False where the value is only a lower bound
    (beyond the tiles' exact reach, or a tile not built: then 0, which blocks)."""
    table, pdist, pfeat, shift, occ, lw, lh, w, h, res, ox, oy, sub = fa
    gx = (px - ox) / res - 0.5
    gy = (py - oy) / res - 0.5
    if gx < -0.5 or gx > w - 0.5 or gy < -0.5 or gy > h - 0.5:
        return 0.0, 0.0, True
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
    m = (1 << shift) - 1
    t = table[i0 >> shift, j0 >> shift]
    if t >= 0 and (i0 & m) < m and (j0 & m) < m:  # the 2 x 2 block in one tile (nearly always)
        a = i0 & m
        b = j0 & m
        d00 = pdist[t, a, b]
        d01 = pdist[t, a, b + 1]
        d10 = pdist[t, a + 1, b]
        d11 = pdist[t, a + 1, b + 1]
    else:
        d00 = _dist_at(table, pdist, shift, i0, j0)
        d01 = _dist_at(table, pdist, shift, i0, j0 + 1)
        d10 = _dist_at(table, pdist, shift, i0 + 1, j0)
        d11 = _dist_at(table, pdist, shift, i0 + 1, j0 + 1)
    if d00 < 0.0 or d01 < 0.0 or d10 < 0.0 or d11 < 0.0:
        return 0.0, 0.0, False  # a tile the caller did not ensure: blocked, never optimistic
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
        return math.inf, math.inf, True
    lower = (lo - 1e-6 * (1.0 + lo)) * res  # the float32 lattice, rounded down
    if lower > far_m:
        est = ((1 - fi) * ((1 - fj) * d00 + fj * d01) + fi * ((1 - fj) * d10 + fj * d11)) * res
        if est < lower:
            est = lower
        return est, lower, True
    # the 2 x 2 lattice points around p find the nearest square whenever it is within half a cell
    # (checked on 10^6 random points, tests/test_dwa.py); farther out, the 4 x 4 block does
    best, exact = _squares_near(gx, gy, i0, j0, 0, 2, fa)
    if best >= 0.25 or not exact:
        b2, e2 = _squares_near(gx, gy, i0, j0, -1, 3, fa)
        best = min(best, b2)
        exact = exact and e2
    if not exact:
        return lower, lower, False
    if best == math.inf:
        return math.inf, math.inf, True
    d = math.sqrt(best) * res
    return d, d, True


@njit(cache=True, inline="always")
def static_clearance_pair(px, py, fa, far_m):
    """``(estimate, lower)`` distance [m] from (px, py) to the nearest obstacle square; 0 off the map.

    ``fa`` is :meth:`ClearanceField.kernel_args`; the tiles around (px, py) must have been built
    (:meth:`ClearanceField.ensure_box`; an unbuilt tile reads as 0, which blocks). The candidates
    are the obstacle squares touching the features of the 4 x 4 lattice points around (px, py),
    and the result is exact (estimate = lower) up to the field's :attr:`~ClearanceField.exact_m`.
    When the lattice distance already proves the clearance exceeds ``far_m``, the lattice is
    interpolated instead: ``estimate`` is the bilinear value (smooth, for cost terms), ``lower`` a
    guaranteed lower bound (the best of the 4 surrounding lattice values less the distance to
    each; for skipping ahead). Beyond ``exact_m`` both are that lower bound.
    """
    e, lo, _ok = _clearance3(px, py, fa, far_m)
    return e, lo


@njit(cache=True, inline="always")
def border_distance(px, py, fa):
    """Distance [m] from (px, py) to the map's edge (negative off the map)."""
    w, h, res, ox, oy = fa[7], fa[8], fa[9], fa[10], fa[11]
    return min(px - ox, ox + w * res - px, py - oy, oy + h * res - py)


@njit(cache=True, inline="always")
def static_clearance(px, py, fa, far_m):
    """Distance [m] from (px, py) to the nearest obstacle square (0 off the map); exact up to
    ``far_m`` (and ``exact_m``), an interpolated value above (see :func:`static_clearance_pair`)."""
    return _clearance3(px, py, fa, far_m)[0]


@njit(cache=True)
def _static_clearance_many(pts, fa, far_m):
    out = np.empty(pts.shape[0])
    ok = np.empty(pts.shape[0], np.bool_)
    for i in range(pts.shape[0]):
        e, _lo, x = _clearance3(pts[i, 0], pts[i, 1], fa, far_m)
        out[i] = e
        ok[i] = x
    return out, ok


@njit(cache=True)
def _lower_by_cells(dist, feat, i0, j0, ni, nj, cells, sub, lw):
    """Lower tile values (lattice rows i0.., columns j0..) to the distance to new obstacle
    ``cells`` ``(n, 2)`` ``[x, y]`` where that is smaller, with the new feature: the nearest
    lattice point of the cell's square, the distance computed as the lattice EDT computes it."""
    sp = 1.0 / sub
    for a in range(ni):
        i = i0 + a
        for b in range(nj):
            j = j0 + b
            best = float(dist[a, b])
            bq = -2
            for k in range(cells.shape[0]):
                cx = cells[k, 0]
                cy = cells[k, 1]
                ii = min(max(i, sub * cy), sub * (cy + 1))
                jj = min(max(j, sub * cx), sub * (cx + 1))
                d = math.sqrt(((i - ii) * sp) ** 2 + ((j - jj) * sp) ** 2)
                if d < best:
                    best = d
                    bq = ii * lw + jj
            if bq != -2:
                dist[a, b] = best
                feat[a, b] = bq


# ====================================================================== the lattice and its tiles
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


def _window_edt(occ: np.ndarray, sub: int, cy0: int, cy1: int, cx0: int, cx1: int):
    """EDT [cells] (float64) and global lattice row/column of the features (int64) over the lattice
    of cells ``cy0..cy1 x cx0..cx1`` (its point (a, b) is global lattice point (sub*cy0 + a,
    sub*cx0 + b)); None when the window holds no obstacle."""
    mask = _lattice_mask(occ[cy0:cy1 + 1, cx0:cx1 + 1], sub)
    if not mask.any():
        return None
    d, idx = ndimage.distance_transform_edt(~mask, sampling=1.0 / sub, return_indices=True)
    return d, idx[0].astype(np.int64) + sub * cy0, idx[1].astype(np.int64) + sub * cx0


def _window_ft(occ: np.ndarray, sub: int, cy0: int, cy1: int, cx0: int, cx1: int) -> np.ndarray | None:
    """The feature transform (``(2, h, w)`` int32, window-local lattice row/column of the nearest
    obstacle lattice point) over the lattice of cells ``cy0..cy1 x cx0..cx1``, as
    :func:`_window_edt` computes it; None when the window holds no obstacle."""
    mask = _lattice_mask(occ[cy0:cy1 + 1, cx0:cx1 + 1], sub)
    if not mask.any():
        return None
    return ndimage.distance_transform_edt(~mask, sampling=1.0 / sub, return_distances=False, return_indices=True)


@njit(cache=True)
def _fill_tile(d, f, ft, a0, a1, b0, b1, wi0, wj0, s, cap, lw):
    """A tile's slot (``d`` float32 [cells], ``f`` flat global feature index) for the global lattice
    rows ``a0..a1-1`` and columns ``b0..b1-1`` from a window's feature transform ``ft`` (window point
    (0, 0) is global (wi0, wj0)): the distance computed as ``scipy.ndimage.distance_transform_edt``
    computes it from its feature transform (the same float64 operations, ``s`` = the sampling),
    values above ``cap`` as ``cap`` with no feature. The rest of the slot (an edge tile's part
    beyond the lattice, never read) is 0 / -1."""
    d[:, :] = 0.0
    f[:, :] = -1
    for a in range(a1 - a0):
        ia = a0 + a - wi0
        for b in range(b1 - b0):
            jb = b0 + b - wj0
            fi = ft[0, ia, jb]
            fj = ft[1, ia, jb]
            di = float(fi - ia) * s
            dj = float(fj - jb) * s
            dd = math.sqrt(di * di + dj * dj)
            if dd > cap:
                d[a, b] = cap
            else:
                d[a, b] = dd
                f[a, b] = (fi + wi0) * lw + (fj + wj0)


@njit(cache=True)
def _centre_closer_than(sq, res, clearance_m):
    """``float64(float32(sq)) * res < clearance_m`` per cell: the operations of
    :meth:`ClearanceField.centre_clearance_m_at`, compiled (tested equal)."""
    h, w = sq.shape
    out = np.empty((h, w), np.bool_)
    for y in range(h):
        for x in range(w):
            out[y, x] = np.float64(np.float32(sq[y, x])) * res < clearance_m
    return out


class _Pool:
    """Append-only storage of tiles, shared by a field and the fields derived from it by sensing:
    a tile is never changed once written (a changed tile is a new slot), so every field's table
    keeps reading what it read."""

    __slots__ = ("dist", "feat", "dmax", "n")

    def __init__(self, tl: int, fdt) -> None:
        self.dist = np.empty((0, tl, tl), np.float32)
        self.feat = np.empty((0, tl, tl), fdt)
        self.dmax = np.empty(0)  # largest value of each tile [cells]
        self.n = 0

    def alloc(self, k: int) -> np.ndarray:
        """``k`` new slots (the arrays grow by doubling; kernels take them anew every call)."""
        need = self.n + k
        if need > len(self.dist):
            cap = max(need, 2 * len(self.dist), 8)
            for name in ("dist", "feat", "dmax"):
                old = getattr(self, name)
                new = np.empty((cap,) + old.shape[1:], old.dtype)
                new[: self.n] = old[: self.n]
                setattr(self, name, new)
        out = np.arange(self.n, need)
        self.n = need
        return out


class _Tiles:
    """The built tiles of one grid's lattice. Holds no reference to its grid (the weak-key cache's
    values must not hold their keys: a simulation that senses cells makes a new grid every time).

    ``table[ty, tx]`` is the pool slot of tile (ty, tx) or -1; slot ``k`` holds ``dist[k]``
    (float32 [cells]) and ``feat[k]`` (flat global lattice index of the nearest obstacle lattice
    point, -1 where the value is only the lower bound ``reach``).
    """

    __slots__ = ("occ", "sub", "shift", "tl", "lh", "lw", "reach", "exact_m", "table", "pool", "full", "__weakref__")

    def __init__(self, occ: np.ndarray, sub: int, reach: int, exact_m: float, pool: _Pool | None = None) -> None:
        h, w = occ.shape
        self.occ = occ
        self.sub = sub
        self.shift = int(math.ceil(math.log2(sub * TILE_CELLS)))
        self.tl = 1 << self.shift  # lattice points a tile side: a power of two, >= TILE_CELLS cells
        self.lh, self.lw = sub * h + 1, sub * w + 1
        self.reach = reach  # [cells] a window reaches beyond its tiles
        self.exact_m = exact_m
        self.table = np.full((-(-self.lh // self.tl), -(-self.lw // self.tl)), -1, np.int32)
        self.pool = pool if pool is not None else _Pool(self.tl, np.int32 if self.lh * self.lw < 2**31 else np.int64)
        self.full = False  # every tile built (tiles are never unbuilt): ensure_box has nothing to check

    @property
    def dist(self) -> np.ndarray:
        return self.pool.dist

    @property
    def feat(self) -> np.ndarray:
        return self.pool.feat

    @property
    def n_built(self) -> int:
        """Tiles this field has built (or kept)."""
        return int((self.table >= 0).sum())

    @property
    def nbytes(self) -> int:
        """Bytes of the pool (shared with the fields derived from this one) and the table."""
        p = self.pool
        return int(p.dist[: p.n].nbytes + p.feat[: p.n].nbytes + self.table.nbytes)

    def _slots(self, k: int) -> np.ndarray:
        return self.pool.alloc(k)

    def build(self, ty0: int, ty1: int, tx0: int, tx1: int) -> None:
        """Build the missing tiles of rows ty0..ty1 x columns tx0..tx1 from one window EDT."""
        missing = np.argwhere(self.table[ty0:ty1 + 1, tx0:tx1 + 1] < 0) + (ty0, tx0)
        if not len(missing):
            return
        ty0, tx0 = int(missing[:, 0].min()), int(missing[:, 1].min())
        ty1, tx1 = int(missing[:, 0].max()), int(missing[:, 1].max())
        tl, sub = self.tl, self.sub
        h, w = self.occ.shape
        i0, i1 = ty0 * tl, min(self.lh, (ty1 + 1) * tl)  # lattice rows [i0, i1)
        j0, j1 = tx0 * tl, min(self.lw, (tx1 + 1) * tl)
        # cells whose squares hold those lattice points, then the window around them
        m = self.reach
        cy0, cy1 = max(0, i0 // sub - 1 - m), min(h - 1, (i1 - 1) // sub + 1 + m)
        cx0, cx1 = max(0, j0 // sub - 1 - m), min(w - 1, (j1 - 1) // sub + 1 + m)
        whole = cy0 == 0 and cx0 == 0 and cy1 == h - 1 and cx1 == w - 1  # nothing beyond: exact everywhere
        ft = _window_ft(self.occ, sub, cy0, cy1, cx0, cx1)
        cap = math.inf if whole else float(m)
        for ty, tx in missing.tolist():
            if self.table[ty, tx] >= 0:
                continue
            a0, a1 = ty * tl, min(self.lh, (ty + 1) * tl)
            b0, b1 = tx * tl, min(self.lw, (tx + 1) * tl)
            (k,) = self._slots(1)
            d = self.dist[k]
            f = self.feat[k]
            if ft is None:
                d[:] = cap
                f[:] = -1
            else:
                _fill_tile(d, f, ft, a0, a1, b0, b1, sub * cy0, sub * cx0, 1.0 / sub, cap, self.lw)
            self.pool.dmax[k] = float(d.max())
            self.table[ty, tx] = k

    @property
    def eager(self) -> bool:
        """Small lattice: build every tile at the first query (:data:`FULL_BUILD_POINTS`)."""
        return self.lh * self.lw <= FULL_BUILD_POINTS

    def build_many(self, todo) -> None:
        """Build the tiles ``[(ty, tx), ...]``, one window per aligned block of 4 x 4 tiles."""
        if todo and self.eager:
            self.build_all_from_full()
            return
        blocks: dict[tuple[int, int], list[tuple[int, int]]] = {}
        for ty, tx in todo:
            blocks.setdefault((ty // 4, tx // 4), []).append((ty, tx))
        for group in blocks.values():
            a = np.array(group)
            self.build(int(a[:, 0].min()), int(a[:, 0].max()), int(a[:, 1].min()), int(a[:, 1].max()))

    def build_all_from_full(self) -> None:
        """Every tile, from one EDT of the whole lattice (exact everywhere)."""
        self.build(0, self.table.shape[0] - 1, 0, self.table.shape[1] - 1)
        self.full = True

    def derived(self, occ: np.ndarray, cells: np.ndarray) -> "_Tiles":
        """The tiles of ``occ`` (these tiles' occupancy with ``cells`` added): every built tile is
        kept, and where a new cell can come closer than a tile's largest value, the tile's values
        are lowered to the distance to the new squares (exact: adding obstacles only lowers
        distances, and a value held as the lower bound ``reach`` becomes exact once a new square is
        nearer)."""
        out = _Tiles(occ, self.sub, self.reach, self.exact_m, pool=self.pool)
        out.table[:] = self.table
        out.full = self.full  # the same tiles built (some of them lowered)
        built = np.argwhere(self.table >= 0)
        if not len(built):
            return out
        tl, sub = self.tl, self.sub
        slots = self.table[built[:, 0], built[:, 1]]
        # each built tile's box in continuous cell coordinates, and its largest stored value
        y0 = built[:, 0] * tl / sub - 0.5
        x0 = built[:, 1] * tl / sub - 0.5
        y1, x1 = y0 + tl / sub, x0 + tl / sub
        dmax = self.pool.dmax[slots]
        c = np.ascontiguousarray(np.asarray(cells, dtype=np.int64).reshape(-1, 2))
        cf = c.astype(np.float64)
        # a first cut by the new cells' bounding box, then tile by cell
        bx0, by0 = cf.min(axis=0) - 0.5
        bx1, by1 = cf.max(axis=0) + 0.5
        gap = np.hypot(np.maximum(np.maximum(x0 - bx1, bx0 - x1), 0.0), np.maximum(np.maximum(y0 - by1, by0 - y1), 0.0))
        cand = np.nonzero(gap < dmax + 1e-6)[0]
        if not len(cand):
            return out
        # the tiles to lower get new slots (copies); the others stay shared
        new = np.full(len(slots), -1, np.int64)
        new[cand] = out._slots(len(cand))
        p = self.pool
        p.dist[new[cand]] = p.dist[slots[cand]]
        p.feat[new[cand]] = p.feat[slots[cand]]
        out.table[built[cand, 0], built[cand, 1]] = new[cand]
        if len(c) > 64:  # many new cells: one EDT of them over the window they reach
            self._lower_by_window(out, built[cand], new[cand], c, float(dmax[cand].max()))
        else:
            self._lower_each(out, built, new, cand, c, x0, y0, x1, y1, dmax)
        p.dmax[new[cand]] = p.dist[new[cand]].reshape(len(cand), -1).max(axis=1)
        return out

    def _lower_each(self, out, built, new, cand, c, x0, y0, x1, y1, dmax) -> None:
        """:meth:`derived` for a few new cells: each tile against the cells that can reach it."""
        tl, sub = self.tl, self.sub
        cf = c.astype(np.float64)
        for k in cand:
            dx = np.maximum(np.maximum(x0[k] - (cf[:, 0] + 0.5), (cf[:, 0] - 0.5) - x1[k]), 0.0)
            dy = np.maximum(np.maximum(y0[k] - (cf[:, 1] + 0.5), (cf[:, 1] - 0.5) - y1[k]), 0.0)
            near = np.hypot(dx, dy) < dmax[k] + 1e-6
            if near.any():
                ty, tx = built[k]
                ni, nj = min(tl, self.lh - ty * tl), min(tl, self.lw - tx * tl)
                _lower_by_cells(out.dist[new[k]], out.feat[new[k]], ty * tl, tx * tl, ni, nj,
                                np.ascontiguousarray(c[near]), sub, self.lw)

    def _lower_by_window(self, out: "_Tiles", tiles: np.ndarray, slots: np.ndarray, cells: np.ndarray,
                         reach: float) -> None:
        """:meth:`derived` for many new cells: the EDT of the new cells alone over their bounding
        box grown by ``reach`` [cells] (farther, no tile value can drop), min-combined into
        ``tiles`` (their pool ``slots`` in ``out``)."""
        h, w = self.occ.shape
        sub, tl = self.sub, self.tl
        r = int(math.ceil(min(reach, float(max(h, w))))) + 2
        cx0, cy0 = (max(0, int(v) - r) for v in cells.min(axis=0))
        cx1, cy1 = (min(hi - 1, int(v) + r) for v, hi in zip(cells.max(axis=0), (w, h)))
        mask_cells = np.zeros((cy1 - cy0 + 1, cx1 - cx0 + 1), bool)
        mask_cells[cells[:, 1] - cy0, cells[:, 0] - cx0] = True
        d, gi, gj = _window_edt(mask_cells, sub, 0, cy1 - cy0, 0, cx1 - cx0)
        gi += sub * cy0
        gj += sub * cx0
        wi0, wj0 = sub * cy0, sub * cx0  # global lattice index of window point (0, 0)
        for (ty, tx), k in zip(tiles, slots):
            a0, a1 = max(ty * tl, wi0), min((ty + 1) * tl, self.lh, wi0 + d.shape[0])
            b0, b1 = max(tx * tl, wj0), min((tx + 1) * tl, self.lw, wj0 + d.shape[1])
            if a0 >= a1 or b0 >= b1:
                continue
            dn = d[a0 - wi0:a1 - wi0, b0 - wj0:b1 - wj0]
            td = out.dist[k][a0 - ty * tl:a1 - ty * tl, b0 - tx * tl:b1 - tx * tl]
            tf = out.feat[k][a0 - ty * tl:a1 - ty * tl, b0 - tx * tl:b1 - tx * tl]
            lower = dn < td
            td[lower] = dn[lower]
            tf[lower] = (gi[a0 - wi0:a1 - wi0, b0 - wj0:b1 - wj0] * self.lw + gj[a0 - wi0:a1 - wi0, b0 - wj0:b1 - wj0])[lower]


_FIELDS: "weakref.WeakKeyDictionary[GridMap, _Tiles]" = weakref.WeakKeyDictionary()
"""The lazily built tiles per grid. The values must not refer to their grid (a field does): a
weak-key entry whose value holds its key is never freed, and a simulation that senses cells
makes a new grid and field every time (one sweep worker once held 9 GB)."""


def _check_grid(grid) -> None:
    """ValueError unless ``grid`` is a :class:`~core.grid.GridMap`, known by what this module reads
    of it (its occupancy array and its derived clearance fields): core.grid imports this package,
    so this module does not import core.grid back."""
    if not (isinstance(getattr(grid, "occupancy", None), np.ndarray) and hasattr(type(grid), "square_clearance_cells")
            and hasattr(type(grid), "with_obstacles")):
        raise ValueError(f"grid must be a GridMap, got {type(grid).__name__}")


def _reach_cells(grid: GridMap, exact_m: float) -> int:
    return int(math.ceil(exact_m / grid.resolution)) + 2


class ClearanceField:
    """Exact distance to the nearest obstacle square for a disc robot, for one GridMap.

    Built on demand per (immutable) grid, in tiles (module docstring): an EDT with feature
    transform on a lattice of ``sub`` points per cell side (``(sub*H+1, sub*W+1)``, ``sub`` even,
    :func:`lattice_subdivision`), which holds the cell centres, edge midpoints and corners. A query
    at any point measures the obstacle squares touching the features of the 2 x 2 (within half a
    cell) or 4 x 4 surrounding lattice points (equal to ``GridMap.clearance_at`` on 10^6 random
    points; tests/test_dwa.py); the DWA asks for exactness only near its safety bar and otherwise
    interpolates. Off the map counts as an obstacle (clearance 0): the robot must stay on its map.

    Use :func:`clearance_field` (cached per grid instance, never stale because grids never change)
    and :meth:`with_obstacles` when sensed obstacles are added (the built tiles are updated locally).
    """

    __slots__ = ("grid", "tiles", "__weakref__")

    def __init__(self, grid: GridMap, tiles: _Tiles) -> None:
        self.grid = grid
        self.tiles = tiles

    @classmethod
    def build(cls, grid: GridMap) -> "ClearanceField":
        """Every tile at once, from one EDT of the whole lattice (exact everywhere; not cached).
        Prefer :func:`clearance_field`, which builds what is asked for and caches."""
        _check_grid(grid)
        t = _Tiles(grid.occupancy, lattice_subdivision(grid.resolution, grid.shape), max(grid.shape) + 2, math.inf)
        t.build_all_from_full()
        return cls(grid, t)

    @property
    def sub(self) -> int:
        """Lattice points per cell side (:func:`lattice_subdivision`)."""
        return self.tiles.sub

    @property
    def exact_m(self) -> float:
        """Distance [m] up to which every value is exact (beyond: a lower bound at least this large)."""
        return self.tiles.exact_m

    @property
    def nbytes(self) -> int:
        """Bytes held by the built tiles."""
        return self.tiles.nbytes

    @property
    def complete(self) -> bool:
        """True once every tile is built (:meth:`ensure_box` then has nothing to do)."""
        return self.tiles.full

    def kernel_args(self) -> tuple:
        """The tuple the numba kernels (:func:`static_clearance_pair`, :func:`static_clearance`,
        :func:`border_distance`) take for this field. Build the tiles they will read first
        (:meth:`ensure_box`)."""
        g, t = self.grid, self.tiles
        return (t.table, t.dist, t.feat, t.shift, g.occupancy, t.lw, t.lh, g.width, g.height, g.resolution,
                g.origin[0], g.origin[1], t.sub)

    def ensure_box(self, lo_m, hi_m) -> None:
        """Build the tiles a query anywhere in the grid-frame box ``lo_m``..``hi_m`` [m] reads."""
        g, t = self.grid, self.tiles
        if t.full:
            return
        res, ox, oy = g.resolution, float(g.origin[0]), float(g.origin[1])
        j = (t.sub * ((float(lo_m[0]) - ox) / res), t.sub * ((float(hi_m[0]) - ox) / res))
        i = (t.sub * ((float(lo_m[1]) - oy) / res), t.sub * ((float(hi_m[1]) - oy) / res))
        ny, nx = t.table.shape
        ty0, ty1 = (int(min(max(math.floor(v), 0), t.lh - 1)) // t.tl for v in (i[0] - 2, i[1] + 3))
        tx0, tx1 = (int(min(max(math.floor(v), 0), t.lw - 1)) // t.tl for v in (j[0] - 2, j[1] + 3))
        if (t.table[ty0:ty1 + 1, tx0:tx1 + 1] < 0).any():
            if t.eager:
                t.build_all_from_full()
            else:
                t.build(ty0, min(ty1, ny - 1), tx0, min(tx1, nx - 1))

    def ensure_disc(self, xy_m, radius_m: float) -> None:
        """:meth:`ensure_box` for the disc of ``radius_m`` [m] around ``xy_m``."""
        x, y = float(xy_m[0]), float(xy_m[1])
        r = float(radius_m) + self.grid.resolution
        self.ensure_box((x - r, y - r), (x + r, y + r))

    def _ensure_points(self, p: np.ndarray) -> None:
        g, t = self.grid, self.tiles
        if not len(p):
            return
        li = t.sub * ((p[:, 1] - g.origin[1]) / g.resolution)
        lj = t.sub * ((p[:, 0] - g.origin[0]) / g.resolution)
        ok = np.isfinite(li) & np.isfinite(lj)
        li, lj = li[ok], lj[ok]
        tiles = set()
        for di in (-2, 3):
            ti = np.clip(np.floor(li + di), 0, t.lh - 1).astype(np.int64) // t.tl
            for dj in (-2, 3):
                tj = np.clip(np.floor(lj + dj), 0, t.lw - 1).astype(np.int64) // t.tl
                tiles.update(np.unique(ti * t.table.shape[1] + tj).tolist())
        todo = [divmod(k, t.table.shape[1]) for k in tiles]
        t.build_many([(a, b) for a, b in todo if t.table[a, b] < 0])

    def at(self, points_m: np.ndarray, *, far_m: float = math.inf) -> np.ndarray | float:
        """Clearance [m] at ``(N, 2)`` map-frame points (``(N,)``; a scalar for one ``(2,)`` point).

        Values above ``far_m`` may be returned as a lower bound that is still above ``far_m``.
        Below it every value is exact: beyond the tiles' exact reach by an exact scan of the map
        (:func:`core.clearance.squares.points_clearance_cells`).
        """
        p = np.ascontiguousarray(np.atleast_2d(np.asarray(points_m, dtype=np.float64)))
        self._ensure_points(p)
        out, ok = _static_clearance_many(p, self.kernel_args(), float(far_m))
        fix = np.nonzero(~ok & (out <= far_m))[0]
        if len(fix):
            g = self.grid
            out[fix] = points_clearance_cells(g.occupancy, g.world_to_grid(p[fix]),
                                              tree=lambda: g._obstacle_tree) * g.resolution
        return out if np.ndim(points_m) > 1 else float(out[0])

    @property
    def centre_clearance_m(self) -> np.ndarray:
        """``[H, W]`` exact distance [m] from each cell centre to the nearest obstacle square: the
        lattice's values there (float32), from :attr:`GridMap.square_clearance_cells` without
        building any tile."""
        return self.centre_clearance_m_at(None)

    def centre_clearance_m_at(self, cells: np.ndarray | None) -> np.ndarray:
        """:attr:`centre_clearance_m` at the ``(n, 2)`` cells ``[x, y]`` only (``(n,)``; the whole
        ``[H, W]`` array for None): the one place that rounds the centre values as the lattice
        holds them (float32), for the callers that need a few cells of a big map."""
        g = self.grid
        sq = g.square_clearance_cells if cells is None else g.square_clearance_cells[cells[:, 1], cells[:, 0]]
        return sq.astype(np.float32).astype(np.float64) * g.resolution

    def centre_closer_than(self, clearance_m: float) -> np.ndarray:
        """``[H, W]`` bool: cells whose centre is closer than ``clearance_m`` [m] to an obstacle
        square, i.e. ``centre_clearance_m < clearance_m`` in one compiled pass (no ``[H, W]``
        float temporaries)."""
        c = check_number("clearance_m", clearance_m, lo=0.0, unit="m")
        g = self.grid
        return _centre_closer_than(g.square_clearance_cells, float(g.resolution), c)

    def with_obstacles(self, cells: np.ndarray, *, cap_m: float | None = None) -> "ClearanceField":
        """The field of ``grid.with_obstacles(cells)``: the built tiles are kept, lowered where the
        new cells come closer (:meth:`_Tiles.derived`); the rest is built from the new grid when
        asked for. A lattice small enough to be built whole (:attr:`_Tiles.eager`) is built here
        first, so that this field and the new one share it. Exact as any field (``cap_m`` is
        accepted for compatibility and ignored). The new field is cached for the new grid."""
        c = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
        new_grid = self.grid.with_obstacles(c)
        if len(c) == 0:
            return self
        if self.tiles.eager and self.tiles.n_built == 0:
            # a small lattice is built whole at its first query either way: build it here, once,
            # for both fields (the new one lowers the tiles near the new cells) rather than twice
            self.tiles.build_all_from_full()
        out = ClearanceField(new_grid, self.tiles.derived(new_grid.occupancy, c))
        _FIELDS[new_grid] = out.tiles
        return out


def clearance_field(grid: GridMap, *, exact_m: float = EXACT_M) -> ClearanceField:
    """The :class:`ClearanceField` of ``grid``, its tiles built on demand and kept as long as the
    grid lives; exact up to at least ``exact_m`` [m]."""
    _check_grid(grid)
    if not (isinstance(exact_m, (int, float)) and exact_m > 0):
        raise ValueError(f"exact_m must be a number > 0 [m], got {exact_m!r}")
    t = _FIELDS.get(grid)
    if t is None or t.exact_m < exact_m:
        t = _Tiles(grid.occupancy, lattice_subdivision(grid.resolution, grid.shape), _reach_cells(grid, exact_m),
                   float(exact_m))
        _FIELDS[grid] = t
    return ClearanceField(grid, t)
