"""The compiled ray caster of :mod:`core.scan.raycast` (numba, ``cache=True``): triangles binned in
a uniform grid of cubes, rays walked through it cell by cell (Amanatides & Woo 1987), each
triangle met tested by Moller-Trumbore (1997). All compiled code of the package is in this file.

Callers validate everything first; nothing here raises.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange


@njit(cache=True)
def bin_triangles(v0, v1, v2, lo, cell, dims):
    """CSR ``(start, items)`` of the triangles overlapping each cell by bounding box (conservative)."""
    nx, ny, nz = dims[0], dims[1], dims[2]
    n = v0.shape[0]
    counts = np.zeros(nx * ny * nz + 1, np.int64)
    box = np.empty((n, 6), np.int64)
    for i in range(n):
        for a in range(3):
            mn = min(v0[i, a], v1[i, a], v2[i, a])
            mx = max(v0[i, a], v1[i, a], v2[i, a])
            d = dims[a]
            i0 = int(math.floor((mn - lo[a]) / cell))
            i1 = int(math.floor((mx - lo[a]) / cell))
            box[i, a] = min(max(i0, 0), d - 1)
            box[i, 3 + a] = min(max(i1, 0), d - 1)
        for x in range(box[i, 0], box[i, 3] + 1):
            for y in range(box[i, 1], box[i, 4] + 1):
                for z in range(box[i, 2], box[i, 5] + 1):
                    counts[(x * ny + y) * nz + z + 1] += 1
    for k in range(1, counts.shape[0]):
        counts[k] += counts[k - 1]
    items = np.empty(counts[-1], np.int64)
    fill = counts[:-1].copy()
    for i in range(n):
        for x in range(box[i, 0], box[i, 3] + 1):
            for y in range(box[i, 1], box[i, 4] + 1):
                for z in range(box[i, 2], box[i, 5] + 1):
                    c = (x * ny + y) * nz + z
                    items[fill[c]] = i
                    fill[c] += 1
    return counts, items


@njit(cache=True)
def _mt(ox, oy, oz, dx, dy, dz, v0, v1, v2, i):
    """Moller-Trumbore: the ray parameter of the hit on triangle ``i`` (both sides), or -1."""
    e1x = v1[i, 0] - v0[i, 0]
    e1y = v1[i, 1] - v0[i, 1]
    e1z = v1[i, 2] - v0[i, 2]
    e2x = v2[i, 0] - v0[i, 0]
    e2y = v2[i, 1] - v0[i, 1]
    e2z = v2[i, 2] - v0[i, 2]
    px = dy * e2z - dz * e2y
    py = dz * e2x - dx * e2z
    pz = dx * e2y - dy * e2x
    det = e1x * px + e1y * py + e1z * pz
    if abs(det) < 1e-14:
        return -1.0
    inv = 1.0 / det
    tx = ox - v0[i, 0]
    ty = oy - v0[i, 1]
    tz = oz - v0[i, 2]
    u = (tx * px + ty * py + tz * pz) * inv
    if u < 0.0 or u > 1.0:
        return -1.0
    qx = ty * e1z - tz * e1y
    qy = tz * e1x - tx * e1z
    qz = tx * e1y - ty * e1x
    w = (dx * qx + dy * qy + dz * qz) * inv
    if w < 0.0 or u + w > 1.0:
        return -1.0
    return (e2x * qx + e2y * qy + e2z * qz) * inv


@njit(cache=True, parallel=True)
def first_hits(origins, dirs, tmax, v0, v1, v2, lo, cell, dims, start, items, skip, out_face, out_t):
    """For each ray (unit ``dirs``), the nearest triangle hit with ``0 < t <= tmax`` (other than
    ``skip[r]`` when >= 0; -1 where none) and its ``t``. With ``skip`` the caller's target face, a
    hit before the target is an occluder."""
    nx, ny, nz = dims[0], dims[1], dims[2]
    for r in prange(origins.shape[0]):  # rays are independent: spread over the cores
        ox, oy, oz = origins[r, 0], origins[r, 1], origins[r, 2]
        dx, dy, dz = dirs[r, 0], dirs[r, 1], dirs[r, 2]
        best_t = tmax[r]
        best = -1
        # clip the ray to the grid's box
        t0 = 0.0
        t1 = tmax[r]
        o = (ox, oy, oz)
        d = (dx, dy, dz)
        ok = True
        for a in range(3):
            lo_a = lo[a]
            hi_a = lo[a] + dims[a] * cell
            if abs(d[a]) < 1e-15:
                if o[a] < lo_a or o[a] > hi_a:
                    ok = False
            else:
                ta = (lo_a - o[a]) / d[a]
                tb = (hi_a - o[a]) / d[a]
                if ta > tb:
                    ta, tb = tb, ta
                t0 = max(t0, ta)
                t1 = min(t1, tb)
        if not ok or t0 > t1:
            out_face[r] = -1
            out_t[r] = math.inf
            continue
        px = ox + dx * t0
        py = oy + dy * t0
        pz = oz + dz * t0
        ix = min(max(int(math.floor((px - lo[0]) / cell)), 0), nx - 1)
        iy = min(max(int(math.floor((py - lo[1]) / cell)), 0), ny - 1)
        iz = min(max(int(math.floor((pz - lo[2]) / cell)), 0), nz - 1)
        sx = 1 if dx > 0 else -1
        sy = 1 if dy > 0 else -1
        sz = 1 if dz > 0 else -1
        big = math.inf
        tdx = cell / abs(dx) if abs(dx) > 1e-15 else big
        tdy = cell / abs(dy) if abs(dy) > 1e-15 else big
        tdz = cell / abs(dz) if abs(dz) > 1e-15 else big
        nxt_x = (lo[0] + (ix + (1 if sx > 0 else 0)) * cell - ox) / dx if abs(dx) > 1e-15 else big
        nxt_y = (lo[1] + (iy + (1 if sy > 0 else 0)) * cell - oy) / dy if abs(dy) > 1e-15 else big
        nxt_z = (lo[2] + (iz + (1 if sz > 0 else 0)) * cell - oz) / dz if abs(dz) > 1e-15 else big
        while True:
            c = (ix * ny + iy) * nz + iz
            for k in range(start[c], start[c + 1]):
                f = items[k]
                if f == skip[r]:
                    continue
                t = _mt(ox, oy, oz, dx, dy, dz, v0, v1, v2, f)
                if t > 1e-9 and t < best_t:
                    best_t = t
                    best = f
            t_exit = min(nxt_x, nxt_y, nxt_z)
            if best >= 0 and best_t <= t_exit:
                break
            if t_exit > t1:
                break
            if nxt_x <= nxt_y and nxt_x <= nxt_z:
                ix += sx
                nxt_x += tdx
                if ix < 0 or ix >= nx:
                    break
            elif nxt_y <= nxt_z:
                iy += sy
                nxt_y += tdy
                if iy < 0 or iy >= ny:
                    break
            else:
                iz += sz
                nxt_z += tdz
                if iz < 0 or iz >= nz:
                    break
        out_face[r] = best
        out_t[r] = best_t if best >= 0 else math.inf
