"""The compiled line-of-sight and visibility kernels of the spray model (numba, ``cache=True``).

All compiled code lives in this one file (numba's on-disk cache is invalidated per file).

Coordinates are *grid-continuous with corners at integers*: cell ``(i, j)`` is the square
``[i, i + 1] x [j, j + 1]`` (callers add 0.5 to :meth:`GridMap.world_to_grid`). Lengths are in
cells unless a name says metres.

Line of sight is an exact cell walk (Amanatides & Woo 1987): the segment visits exactly the cells
whose interior it crosses, in order. Where the segment passes exactly through a cell corner, both
cells beside the corner count as touched (a supercover step), so a ray grazing an obstacle's corner
is blocked: the walk never reports a sight line that an exact segment/square test would refuse.
Callers validate everything first; nothing here raises.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..clearance.squares import point_box_distance

_EPS = 1e-12


@njit(cache=True)
def los_entry(occ, ax, ay, bx, by, tx, ty):
    """Walk from point ``a`` toward point ``b`` through ``occ`` (uint8 [H, W], 1 = obstacle).

    With ``(tx, ty)`` a target cell (>= 0): return the segment parameter ``t`` in [0, 1] at which the
    walk enters the target cell when every cell before it is free, else -1. With ``tx < 0`` (a
    point target in the air): return 1.0 when every cell the whole segment touches is free, else -1.
    Cells off the map count as free (a segment between two on-map points never leaves the map).
    """
    h, w = occ.shape
    ix = int(math.floor(ax))
    iy = int(math.floor(ay))
    if 0 <= ix < w and 0 <= iy < h and occ[iy, ix] != 0:
        return -1.0
    dx = bx - ax
    dy = by - ay
    sx = 1 if dx > 0 else (-1 if dx < 0 else 0)
    sy = 1 if dy > 0 else (-1 if dy < 0 else 0)
    inf = 1e300
    if sx != 0:
        tdx = abs(1.0 / dx)
        nxb = ix + 1.0 if sx > 0 else float(ix)
        tmx = (nxb - ax) / dx
    else:
        tdx = inf
        tmx = inf
    if sy != 0:
        tdy = abs(1.0 / dy)
        nyb = iy + 1.0 if sy > 0 else float(iy)
        tmy = (nyb - ay) / dy
    else:
        tdy = inf
        tmy = inf
    endx = int(math.floor(bx))
    endy = int(math.floor(by))
    for _ in range(4 * (abs(endx - ix) + abs(endy - iy)) + 8):
        if ix == endx and iy == endy:
            return 1.0 if tx < 0 else -1.0  # reached the end cell (a target cell is handled on entry)
        if abs(tmx - tmy) <= _EPS:  # through a corner: both side cells are touched
            t = tmx
            if t > 1.0 + _EPS:
                return 1.0 if tx < 0 else -1.0
            c1x, c1y = ix + sx, iy
            c2x, c2y = ix, iy + sy
            hit_target = (c1x == tx and c1y == ty) or (c2x == tx and c2y == ty)
            if hit_target:
                return t
            for cx, cy in ((c1x, c1y), (c2x, c2y)):
                if 0 <= cx < w and 0 <= cy < h and occ[cy, cx] != 0:
                    return -1.0
            ix += sx
            iy += sy
            tmx += tdx
            tmy += tdy
        elif tmx < tmy:
            t = tmx
            if t > 1.0 + _EPS:
                return 1.0 if tx < 0 else -1.0
            ix += sx
            tmx += tdx
        else:
            t = tmy
            if t > 1.0 + _EPS:
                return 1.0 if tx < 0 else -1.0
            iy += sy
            tmy += tdy
        if ix == tx and iy == ty:
            return t
        if 0 <= ix < w and 0 <= iy < h and occ[iy, ix] != 0:
            return -1.0
    return -1.0


@njit(cache=True)
def visibility_pairs(occ, rib_index, rib_face, rib_normal, roof_normal, band_z, band_u, band_ch, band_cz, noz, band_noz_z, res,
                     reach_lo, reach_hi, cos_min, out_pose, out_elem, out_dist, out_cos):
    """Every (pose, element) pair a pose can spray: line of sight, reach and incidence.

    ``noz`` ``(P, 2)``: nozzle positions (grid corner coordinates); ``band_noz_z`` ``(B,)`` the
    nozzle's height [m] when it sprays each band.
    ``rib_index`` [H, W]: rib number per cell, -1 elsewhere; ``rib_face`` ``(R, 2)`` the point
    where the normal from the cell's centre leaves the cell (its face, grid corner coordinates);
    ``rib_normal`` ``(R, 2)`` unit normals into the free space (grid frame); ``roof_normal``
    ``(R, 2)`` the smoothed normals the roof bands lean along. Bands (``B``): height
    ``band_z`` [m], inward offset ``band_u`` [cells] (0 for a vertical rib band, > 0 for a roof band
    above the roadway), and the 3-D normal ``(band_ch * n, band_cz)`` pointing into the air.
    Element ``e = r * B + b``. A rib band is aimed at the face point (a hair inside the cell) and
    its target is where that ray enters the cell; a roof band's target is the point
    ``face + u n`` in the air above the roadway.

    Writes up to ``len(out_pose)`` pairs: the pose, the element, the nozzle-to-surface distance [m]
    and cos(incidence). Returns the number of pairs found (more than the capacity means the
    caller must retry with bigger arrays; the extra pairs were counted, not written).
    """
    h, w = occ.shape
    n_b = band_z.shape[0]
    cap = out_pose.shape[0]
    n = 0
    rc = int(math.ceil(reach_hi / res)) + 1
    for p in range(noz.shape[0]):
        ax = noz[p, 0]
        ay = noz[p, 1]
        cx0 = int(math.floor(ax))
        cy0 = int(math.floor(ay))
        if not (0 <= cx0 < w and 0 <= cy0 < h) or occ[cy0, cx0] != 0:
            continue
        for y in range(max(0, cy0 - rc), min(h, cy0 + rc + 1)):
            for x in range(max(0, cx0 - rc), min(w, cx0 + rc + 1)):
                r = rib_index[y, x]
                if r < 0:
                    continue
                nx = rib_normal[r, 0]
                ny = rib_normal[r, 1]
                ccx = x + 0.5
                ccy = y + 0.5
                fx = rib_face[r, 0]
                fy = rib_face[r, 1]
                aimx = fx - 1e-7 * nx
                aimy = fy - 1e-7 * ny
                # horizontal distance to the nearest point of the cell: a cheap reach reject
                if point_box_distance(ax, ay, ccx - 0.5, ccy - 0.5, ccx + 0.5, ccy + 0.5) * res > reach_hi:
                    continue
                t_rib = -2.0  # not walked yet
                for b in range(n_b):
                    u = band_u[b]
                    if u <= 0.0:
                        if t_rib == -2.0:
                            t_rib = los_entry(occ, ax, ay, aimx, aimy, x, y)
                        if t_rib < 0.0:
                            continue
                        sx = ax + t_rib * (aimx - ax)
                        sy = ay + t_rib * (aimy - ay)
                    else:
                        sx = fx + u * roof_normal[r, 0]
                        sy = fy + u * roof_normal[r, 1]
                        if not (0.0 <= sx < w and 0.0 <= sy < h):
                            continue
                        if occ[int(math.floor(sy)), int(math.floor(sx))] != 0:
                            continue
                    hx = (sx - ax) * res
                    hy = (sy - ay) * res
                    dz = band_z[b] - band_noz_z[b]
                    d = math.sqrt(hx * hx + hy * hy + dz * dz)
                    if d < reach_lo or d > reach_hi or d <= 0.0:
                        continue
                    if u > 0.0:
                        if los_entry(occ, ax, ay, sx, sy, -1, -1) < 0.0:
                            continue
                        c = -(hx * band_ch[b] * roof_normal[r, 0] + hy * band_ch[b] * roof_normal[r, 1] + dz * band_cz[b]) / d
                    else:
                        c = abs(hx * nx + hy * ny) / d
                    if c < cos_min:
                        continue
                    if n < cap:
                        out_pose[n] = p
                        out_elem[n] = r * n_b + b
                        out_dist[n] = d
                        out_cos[n] = c
                    n += 1
    return n


@njit(cache=True)
def best_per_element(n_elem, pose, elem, dist, cosv, s_lo, s_hi, best_pose, best_dist, best_cos):
    """Per element, the pair with the best quality: the least stand-off error (distance outside
    ``[s_lo, s_hi]``), then the smaller incidence. Writes ``best_*`` (pose -1 where none)."""
    err = np.full(n_elem, np.inf)
    for i in range(n_elem):
        best_pose[i] = -1
    for k in range(pose.shape[0]):
        e = elem[k]
        d = dist[k]
        ek = s_lo - d if d < s_lo else (d - s_hi if d > s_hi else 0.0)
        if ek < err[e] - 1e-12 or (abs(ek - err[e]) <= 1e-12 and cosv[k] > best_cos[e]):
            err[e] = ek
            best_pose[e] = pose[k]
            best_dist[e] = d
            best_cos[e] = cosv[k]


@njit(cache=True)
def geodesic_within(free, seeds_x, seeds_y, limit):
    """Chamfer (5-7) distance [cells] through ``free`` (bool [H, W]) from the seed cells, explored
    only up to ``limit`` cells: Dial's bucket queue over 8 moves (orthogonal 5, diagonal 7, i.e.
    1 and 1.4 cells; diagonal moves need both orthogonal cells free). Returns the distances in cells
    (inf beyond the limit or unreachable). Each cell is settled once: O(cells reached)."""
    h, w = free.shape
    big = np.iinfo(np.int64).max
    dist = np.full((h, w), big, np.int64)
    lim = int(math.floor(limit * 5.0 + 1e-9))
    nb = 8  # > the largest edge weight: a circular array of buckets
    cap = 1024
    buckets = np.empty((nb, cap), np.int64)
    count = np.zeros(nb, np.int64)
    live = 0
    for i in range(seeds_x.shape[0]):
        x = seeds_x[i]
        y = seeds_y[i]
        if 0 <= x < w and 0 <= y < h and free[y, x] and dist[y, x] != 0:
            dist[y, x] = 0
            if count[0] == cap:
                nbk = np.empty((nb, 2 * cap), np.int64)
                nbk[:, :cap] = buckets
                buckets = nbk
                cap *= 2
            buckets[0, count[0]] = y * w + x
            count[0] += 1
            live += 1
    d = 0
    while live > 0 and d <= lim:
        b = d % nb
        while count[b] > 0:
            count[b] -= 1
            live -= 1
            u = buckets[b, count[b]]
            y = u // w
            x = u - y * w
            if dist[y, x] != d:
                continue  # a stale entry: settled earlier at a smaller distance
            for dy in range(-1, 2):
                for dx in range(-1, 2):
                    if dx == 0 and dy == 0:
                        continue
                    xx = x + dx
                    yy = y + dy
                    if not (0 <= xx < w and 0 <= yy < h) or not free[yy, xx]:
                        continue
                    step = 5
                    if dx != 0 and dy != 0:
                        if not free[y, xx] or not free[yy, x]:
                            continue
                        step = 7
                    nd = d + step
                    if nd > lim or nd >= dist[yy, xx]:
                        continue
                    dist[yy, xx] = nd
                    nbi = nd % nb
                    if count[nbi] == cap:
                        nbk = np.empty((nb, 2 * cap), np.int64)
                        nbk[:, :cap] = buckets
                        buckets = nbk
                        cap *= 2
                    buckets[nbi, count[nbi]] = yy * w + xx
                    count[nbi] += 1
                    live += 1
        d += 1
    out = np.full((h, w), np.inf)
    for y in range(h):
        for x in range(w):
            if dist[y, x] != big:
                out[y, x] = dist[y, x] / 5.0
    return out


@njit(cache=True)
def packing_bound(order, reach, eptr, eposes, n_poses):
    """Greedy count of elements pairwise without a common pose, taken in ``order`` while
    ``reach`` (each needs its own station: a lower bound on any plan's stations)."""
    used = np.zeros(n_poses, np.bool_)
    n = 0
    for j in range(order.shape[0]):
        e = order[j]
        if not reach[e]:
            break
        hit = False
        for k in range(eptr[e], eptr[e + 1]):
            if used[eposes[k]]:
                hit = True
                break
        if hit:
            continue
        n += 1
        for k in range(eptr[e], eptr[e + 1]):
            used[eposes[k]] = True
    return n
