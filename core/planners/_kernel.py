"""The compiled best-first search every grid planner runs (numba, ``cache=True``).

One kernel serves traditional A* (Eq 1-2), the fixed 5/8/13/16 neighbourhoods and adaptive A*
(Eq 3-7); flags pick the neighbourhood rule and the extra cost terms. All compiled code lives in
this one file on purpose: numba's on-disk cache is invalidated only when the file holding the
cached function changes, so a kernel must not depend on compiled helpers in other files.

Data layout: the occupancy grid is padded by 2 obstacle cells on every side and flattened, so a
neighbour is ``u + offset`` with no bounds check (a knight move reaches 2 cells) and off-map
cells read as obstacles. Per node, in preallocated arrays: ``state`` (0 unseen, 1 open,
2 closed), ``g``, ``f``, ``parent``; the open list is a binary heap of ``(f, h, node)``
with lazy deletion, ordered by ``f`` with ties broken toward smaller ``h``; in the rare case it
fills its ``n`` slots, stale entries are compacted out. Only ``state`` is zero-filled; the other arrays are written on discovery,
so a search touches memory in proportion to what it explores. A closed node is never reopened,
so there are at most ``H * W`` expansions: the search always ends.

Callers validate everything first (see :func:`run_search`); nothing here raises.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

PAD = 2
"""Obstacle cells padded on every side (a knight move reaches 2 cells)."""

MODE_ADAPTIVE = 0
"""``mode`` value: choose 5/8/13/16 per node (Fig 5-6). Other modes are the fixed size itself."""


# ----------------------------------------------------------------------------- open list
# A binary min-heap with its keys stored inline (hf = f, hh = h for ties, hn = node), so a sift
# never chases node ids into the big per-node arrays (that cache-misses on large grids). A node
# whose f improves is pushed again; the stale entry is skipped when popped (lazy deletion).


@njit(cache=True, inline="always")
def _before(fa, ha, fb, hb):
    """True if key (fa, ha) pops before (fb, hb): smaller f, then smaller h (nearer the goal)."""
    return fa < fb or (fa == fb and ha < hb)


@njit(cache=True)
def _compact(hf, hh, hn, size, state, f):
    """Drop stale entries (node closed, or f since improved) and re-heapify in place; new size.

    Each open node then has exactly one entry, so the heap fits in ``n`` slots again. Called only
    when the heap is full, which needs many more improvements than a grid search makes.
    """
    k = 0
    for i in range(size):
        v = hn[i]
        if state[v] == 1 and hf[i] == f[v]:
            hf[k] = hf[i]
            hh[k] = hh[i]
            hn[k] = v
            k += 1
    for start in range((k - 2) // 2, -1, -1):  # Floyd's heapify
        i = start
        fv = hf[i]
        hv = hh[i]
        node = hn[i]
        while True:
            child = 2 * i + 1
            if child >= k:
                break
            right = child + 1
            if right < k and _before(hf[right], hh[right], hf[child], hh[child]):
                child = right
            if not _before(hf[child], hh[child], fv, hv):
                break
            hf[i] = hf[child]
            hh[i] = hh[child]
            hn[i] = hn[child]
            i = child
        hf[i] = fv
        hh[i] = hv
        hn[i] = node
    return k


@njit(cache=True, inline="always")
def _push(hf, hh, hn, size, fv, hv, node):
    """Insert at slot ``size`` (capacity checked by the caller) and sift up."""
    i = size
    while i > 0:
        parent = (i - 1) >> 1
        if not _before(fv, hv, hf[parent], hh[parent]):
            break
        hf[i] = hf[parent]
        hh[i] = hh[parent]
        hn[i] = hn[parent]
        i = parent
    hf[i] = fv
    hh[i] = hv
    hn[i] = node


@njit(cache=True, inline="always")
def _pop(hf, hh, hn, size):
    """Remove the root of a heap of ``size`` entries and return its node (size - 1 remain)."""
    top = hn[0]
    size -= 1
    if size > 0:
        fv = hf[size]
        hv = hh[size]
        node = hn[size]
        i = 0
        while True:
            child = 2 * i + 1
            if child >= size:
                break
            right = child + 1
            if right < size and _before(hf[right], hh[right], hf[child], hh[child]):
                child = right
            if not _before(hf[child], hh[child], fv, hv):
                break
            hf[i] = hf[child]
            hh[i] = hh[child]
            hn[i] = hn[child]
            i = child
        hf[i] = fv
        hh[i] = hv
        hn[i] = node
    return top


# ----------------------------------------------------------------------------- rules (Eq 6, Fig 5-6)
@njit(cache=True)
def snap_heading(dx, dy):
    """Index 0..7 of the inner-ring direction nearest ``(dx, dy)`` (k points at k * 45 deg)."""
    if dx == 0 and dy == 0:
        return 0
    k = int(math.floor(math.atan2(dy, dx) / (math.pi / 4.0) + 0.5))
    return k % 8


@njit(cache=True)
def quadrants_match(mx, my, tx, ty):
    """Fig 5a: movement vector ``m`` and target vector ``t`` lie in the same closed quadrant.

    "Same" when no component has opposite signs; a zero component matches either side.
    """
    return mx * tx >= 0 and my * ty >= 0


@njit(cache=True)
def select_connectivity(ring_has_obstacle, mx, my, tx, ty):
    """Fig 5-6: 5 (clear, same quadrant), 8 (clear, different), 13 (obstacle, same), 16 (obstacle, different)."""
    same = quadrants_match(mx, my, tx, ty)
    if ring_has_obstacle:
        return 13 if same else 16
    return 5 if same else 8


@njit(cache=True)
def heading_penalty(ax, ay, bx, by):
    """Eq 6 normalised: distance of the child from the line (grandparent, parent) per unit step.

    ``a`` = grandparent -> parent, ``b`` = parent -> child. Returns |a x b| / (|a| |b|), the sine
    of the turning angle, in [0, 1]; 1 for turns over 90 deg (where the sine would fall again);
    0 if either vector is zero (no grandparent).
    """
    na = math.sqrt(ax * ax + ay * ay)
    nb = math.sqrt(bx * bx + by * by)
    if na == 0.0 or nb == 0.0:
        return 0.0
    if ax * bx + ay * by < 0:
        return 1.0
    return abs(ax * by - ay * bx) / (na * nb)


# ----------------------------------------------------------------------------- the search
@njit(cache=True)
def search(
    occ,
    wp,
    start,
    goal,
    sx,
    sy,
    gx,
    gy,
    mode,
    move_off,
    move_dx,
    move_dy,
    move_cost,
    ring_off,
    required,
    any_free,
    forbidden,
    stage_weight,
    heading_weight,
):
    """Best-first search on the padded, flattened grid ``occ`` (uint8, 1 = obstacle).

    ``start``/``goal`` are padded flat indices; ``(sx, sy)``, ``(gx, gy)`` their cells. ``mode``
    is 5, 8, 13 or 16 (fixed neighbourhood) or :data:`MODE_ADAPTIVE`. ``required``/``any_free``
    are the legality masks and ``forbidden`` the Eq 7 masks (all zero = no safety filter) from
    :mod:`core.planners.neighbourhoods`. ``stage_weight`` turns on the (1 + r/R) weight of Eq 3,
    ``heading_weight`` > 0 adds ``heading_weight * C(n)`` (Eq 6) to f.

    f = g + w h + c C(n), with h the Euclidean distance to the goal (Eq 2).

    Returns ``(found, path, order, conn, open_nodes, n_safety, n_pattern)``: the path as padded
    indices start first (empty if not found), the expansion order, the neighbourhood size used at
    each expansion, the open list at the end, the number of otherwise-legal moves the Eq 7 filter
    discarded and the number of legal inner-ring moves a 5/13 pattern left out.
    """
    n = occ.size
    state = np.zeros(n, np.uint8)
    g = np.empty(n, np.float64)
    f = np.empty(n, np.float64)
    parent = np.empty(n, np.int32)
    # heap capacity n: np.empty only reserves it; pages are touched as the heap grows
    hf = np.empty(n, np.float64)
    hh = np.empty(n, np.float64)
    hn = np.empty(n, np.int32)
    order = np.empty(n, np.int32)
    conn = np.empty(n, np.int8)

    big_r = math.sqrt(float((sx - gx) ** 2 + (sy - gy) ** 2))
    h0 = big_r
    g[start] = 0.0
    f[start] = (1.0 + (1.0 if (stage_weight and big_r > 0.0) else 0.0)) * h0
    parent[start] = -1
    hf[0] = f[start]
    hh[0] = h0
    hn[0] = start
    state[start] = 1
    size = 1
    n_exp = 0
    n_safety = 0
    n_pattern = 0
    found = False

    while size > 0:
        u = _pop(hf, hh, hn, size)
        size -= 1
        if state[u] == 2:  # stale entry of a node already expanded
            continue
        state[u] = 2
        if u == goal:
            found = True
            break

        uy = u // wp - PAD
        ux = u - (uy + PAD) * wp - PAD
        ring = 0
        for j in range(8):
            if occ[u + ring_off[j]] != 0:
                ring |= 1 << j

        # Movement vector: grandparent -> parent (the last move); at the start, toward the goal.
        p = parent[u]
        has_heading = p >= 0
        if has_heading:
            py = p // wp - PAD
            px = p - (py + PAD) * wp - PAD
            mx = ux - px
            my = uy - py
        else:
            mx = gx - sx
            my = gy - sy

        if mode == MODE_ADAPTIVE:
            size_n = select_connectivity(ring != 0, mx, my, gx - ux, gy - uy)
        else:
            size_n = mode
        heading = snap_heading(mx, my) if (size_n == 5 or size_n == 13) else 0
        order[n_exp] = u
        conn[n_exp] = size_n
        n_exp += 1

        m_end = 16 if (size_n == 13 or size_n == 16) else 8
        gu = g[u]
        for m in range(m_end):
            # legality: inner-ring cells the move needs free, then (knights) the target cell
            if (ring & required[m]) != 0:
                continue
            a = any_free[m]
            if a != 0 and (ring & a) == a:
                continue
            v = u + move_off[m]
            if m >= 8 and occ[v] != 0:
                continue
            if state[v] == 2:
                continue
            if m < 8 and (size_n == 5 or size_n == 13):
                d = (m - heading) % 8
                if d == 3 or d == 4 or d == 5:  # one of the three backward moves
                    n_pattern += 1
                    continue
            if (ring & forbidden[m]) != 0:  # Eq 7 safety filter (forbidden = 0 when off)
                n_safety += 1
                continue

            dx = move_dx[m]
            dy = move_dy[m]
            vx = ux + dx
            vy = uy + dy
            ng = gu + move_cost[m]
            hv = math.sqrt(float((vx - gx) * (vx - gx) + (vy - gy) * (vy - gy)))
            w = 1.0
            if stage_weight and big_r > 0.0:
                w = 1.0 + hv / big_r
            nf = ng + w * hv
            if heading_weight > 0.0 and has_heading:
                nf += heading_weight * heading_penalty(mx, my, dx, dy)

            if state[v] == 0 or nf < f[v]:
                state[v] = 1
                g[v] = ng
                f[v] = nf
                parent[v] = u
                if size == n:
                    size = _compact(hf, hh, hn, size, state, f)
                _push(hf, hh, hn, size, nf, hv, v)
                size += 1

    if found:
        k = 0
        v = goal
        while v != -1:
            k += 1
            v = parent[v]
        path = np.empty(k, np.int32)
        v = goal
        while v != -1:
            k -= 1
            path[k] = v
            v = parent[v]
    else:
        path = np.empty(0, np.int32)
    # the open list: live heap entries, each node once
    open_nodes = np.empty(size, np.int32)
    k = 0
    for i in range(size):
        v = hn[i]
        if state[v] == 1:
            state[v] = 3
            open_nodes[k] = v
            k += 1
    return found, path, order[:n_exp].copy(), conn[:n_exp].copy(), open_nodes[:k].copy(), n_safety, n_pattern


# ----------------------------------------------------------------------------- Python side
def pad_occupancy(occupancy: np.ndarray) -> np.ndarray:
    """Occupancy ``[H, W]`` bool -> padded ``[H + 4, W + 4]`` uint8, off-map cells = 1."""
    return np.pad(occupancy.astype(np.uint8), PAD, constant_values=1)


def unpad(indices: np.ndarray, wp: int) -> np.ndarray:
    """Padded flat indices -> ``(N, 2)`` int32 cells ``[x, y]``."""
    idx = np.asarray(indices, dtype=np.int64)
    y = idx // wp - PAD
    x = idx % wp - PAD
    return np.stack([x, y], axis=1).astype(np.int32)


def move_tables(wp: int):
    """Flat offsets, dx, dy and Euclidean costs of the 16 moves, and the 8 inner-ring offsets."""
    from .neighbourhoods import INNER_RING, MOVES

    dx = MOVES[:, 0].astype(np.int64)
    dy = MOVES[:, 1].astype(np.int64)
    off = dy * wp + dx
    cost = np.hypot(dx, dy).astype(np.float64)
    ring = np.array([cy * wp + cx for cx, cy in INNER_RING], dtype=np.int64)
    return off, dx, dy, cost, ring


def run_search(
    occupancy: np.ndarray,
    start: tuple[int, int],
    goal: tuple[int, int],
    *,
    mode: int,
    corner_cutting: bool,
    stage_weight: bool = False,
    heading_weight: float = 0.0,
    safety_threshold_cells: float | None = None,
):
    """Validate-free wrapper: pad the grid, build the tables, run :func:`search`, unpad the output.

    ``start`` and ``goal`` must already be free cells on the map (callers use
    ``GridMap.check_free_cell``). Returns a dict with ``found``, ``path`` (``(N, 2)`` cells),
    ``order`` (``(K, 2)`` expanded cells), ``conn`` (int8 per expansion), ``open`` (cells),
    ``n_safety``, ``n_pattern``.
    """
    from .neighbourhoods import legality_masks, safety_masks

    occ = pad_occupancy(occupancy)
    wp = occ.shape[1]
    flat = occ.ravel()
    off, dx, dy, cost, ring = move_tables(wp)
    required, any_free = legality_masks(bool(corner_cutting))
    forbidden = np.zeros(16, np.int64) if safety_threshold_cells is None else safety_masks(float(safety_threshold_cells))
    s = (start[1] + PAD) * wp + start[0] + PAD
    t = (goal[1] + PAD) * wp + goal[0] + PAD
    found, path, order, conn, open_nodes, n_safety, n_pattern = search(
        flat,
        np.int64(wp),
        np.int64(s),
        np.int64(t),
        np.int64(start[0]),
        np.int64(start[1]),
        np.int64(goal[0]),
        np.int64(goal[1]),
        np.int64(mode),
        off,
        dx,
        dy,
        cost,
        ring,
        required,
        any_free,
        forbidden,
        bool(stage_weight),
        float(heading_weight),
    )
    return {
        "found": bool(found),
        "path": unpad(path, wp),
        "order": unpad(order, wp),
        "conn": conn,
        "open": unpad(open_nodes, wp),
        "n_safety": int(n_safety),
        "n_pattern": int(n_pattern),
    }


_warm = False


def warm_up() -> None:
    """Compile (or load from the on-disk cache) the kernel once, so timed runs exclude it."""
    global _warm
    if not _warm:
        occ = np.zeros((3, 3), dtype=bool)
        run_search(occ, (0, 0), (2, 2), mode=MODE_ADAPTIVE, corner_cutting=False, stage_weight=True,
                   heading_weight=1.0, safety_threshold_cells=1.0)
        _warm = True
