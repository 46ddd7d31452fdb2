"""The compiled best-first searches every grid planner runs (numba, ``cache=True``).

Two kernels: :func:`search_plain` for plain A* (Eq 1-2) over 8 or 16 moves (traditional A*,
fixed8, fixed16), with an exact bucket queue that only a consistent heuristic allows; and
:func:`search` for everything else (fixed 5/13 neighbourhoods and adaptive A*, Eq 3-7), with a
binary heap, where flags pick the neighbourhood rule and the extra cost terms. All compiled code
lives in this one file on purpose: numba's on-disk cache is invalidated only when the file holding
the cached function changes, so a kernel must not depend on compiled helpers in other files.

Data layout: the occupancy grid is padded by 2 obstacle cells on every side and flattened, so a
neighbour is ``u + offset`` with no bounds check (a knight move reaches 2 cells) and off-map
cells read as obstacles. Per node, in preallocated arrays: ``state`` (0 unseen, 1 open,
2 closed), ``g``, ``parent`` and the open list's own fields. Ties in f break toward the smaller h
(larger g). Only ``state`` is zero-filled; the other arrays are written on discovery, so a search
touches memory in proportion to what it explores. A closed node is never reopened, so there are
at most ``H * W`` expansions: the search always ends.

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


# ----------------------------------------------------------------------------- open list of search()
# A binary min-heap with decrease-key. Keys live inline (hf = f, hh = h for ties, hn = node) so a
# sift never chases node ids into the big per-node arrays (that cache-misses on large grids);
# pos[node] is the node's slot, so an improved node moves up in place instead of being pushed
# again (a stale duplicate would cost a full pop later). At most one entry per node: n slots.


@njit(cache=True, inline="always")
def _before(fa, ha, fb, hb):
    """True if key (fa, ha) pops before (fb, hb): smaller f, then smaller h (nearer the goal)."""
    return fa < fb or (fa == fb and ha < hb)


@njit(cache=True, inline="always")
def _sift_up(hf, hh, hn, pos, i, fv, hv, node):
    """Place ``node`` with key (fv, hv) at slot ``i`` or above it."""
    while i > 0:
        parent = (i - 1) >> 1
        if not _before(fv, hv, hf[parent], hh[parent]):
            break
        hf[i] = hf[parent]
        hh[i] = hh[parent]
        moved = hn[parent]
        hn[i] = moved
        pos[moved] = i
        i = parent
    hf[i] = fv
    hh[i] = hv
    hn[i] = node
    pos[node] = i


@njit(cache=True, inline="always")
def _pop(hf, hh, hn, pos, size):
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
            moved = hn[child]
            hn[i] = moved
            pos[moved] = i
            i = child
        hf[i] = fv
        hh[i] = hv
        hn[i] = node
        pos[node] = i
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
@njit(cache=True, inline="always")
def _relax(state, g, parent, hf, hh, hn, pos, size, u, v, ux, uy, dx, dy, ng, gx, gy, big_r, stage_weight,
           heading_weight, has_heading, mx, my):
    """Offer the move u -> v (cost so far ``ng``) to the open list; return the new heap size.

    f = g + w h + c C(n) (Eq 3-6). An unseen node is pushed; an open one takes u as its parent
    when that lowers its f (it moves up in place).
    """
    vx = ux + dx
    vy = uy + dy
    hv = math.sqrt(float((vx - gx) * (vx - gx) + (vy - gy) * (vy - gy)))
    w = 1.0
    if stage_weight > 0.0 and big_r > 0.0:
        w = 1.0 + stage_weight * hv / big_r
    nf = ng + w * hv
    if heading_weight > 0.0 and has_heading:
        nf += heading_weight * heading_penalty(mx, my, dx, dy)
    if state[v] == 0:
        state[v] = 1
        g[v] = ng
        parent[v] = u
        _sift_up(hf, hh, hn, pos, size, nf, hv, v)
        return size + 1
    i = pos[v]
    if nf < hf[i]:
        g[v] = ng
        parent[v] = u
        _sift_up(hf, hh, hn, pos, i, nf, hv, v)
    return size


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
    complete,
    exempt_ends,
):
    """Best-first search on the padded, flattened grid ``occ`` (uint8, 1 = obstacle).

    ``start``/``goal`` are padded flat indices; ``(sx, sy)``, ``(gx, gy)`` their cells. ``mode``
    is 5, 8, 13 or 16 (fixed neighbourhood) or :data:`MODE_ADAPTIVE`. ``required``/``any_free``
    are the legality masks and ``forbidden`` the Eq 7 masks (all zero = no safety filter) from
    :mod:`core.planners.neighbourhoods`. ``stage_weight`` > 0 is the gain ``k`` of the (1 + k r/R)
    weight of Eq 3 (1 = the paper's, from 2 at the start to 1 at the goal; 0 = off),
    ``heading_weight`` > 0 adds ``heading_weight * C(n)`` (Eq 6) to f.

    f = g + w h + c C(n), with h the Euclidean distance to the goal (Eq 2).

    ``exempt_ends``: the Eq 7 filter is not applied to a move out of the start or into the goal
    (the ``inclusive`` mode). ``complete``: a legal move that the 5/13 pattern leaves out or that
    Eq 7 discards is *deferred*, not dropped (per-node bit masks). Only when the open list runs
    empty are deferred moves released into it, first the pattern's (Eq 7 still applies to them,
    so a move that fails it is deferred again, to the second tier), then, if the open list runs
    empty again with no pattern moves left, Eq 7's. Until the first release the search is exactly
    the pruned one, so a release happens iff the pruned search finds no path. On failure every
    legal move of every closed node has been tried: the closed set is closed under the legal
    moves, so no path exists (docs/paper-notes.md, "Completeness").

    Returns ``(found, path, order, conn, open_cells, n_safety, n_pattern, rounds_pattern,
    rounds_safety)``: the path as ``(N, 2)`` int32 cells ``[x, y]`` start first (empty if not
    found), the expanded cells in order, the neighbourhood size used at each expansion, the open
    list at the end, the number of otherwise-legal moves the Eq 7 filter discarded, the number of
    legal inner-ring moves a 5/13 pattern left out, and how many times deferred pattern / Eq 7
    moves were released (0 and 0 when ``complete`` is False or the pruned search succeeded).
    """
    n = occ.size
    state = np.zeros(n, np.uint8)
    g = np.empty(n, np.float64)
    parent = np.empty(n, np.int32)
    pos = np.empty(n, np.int32)
    # heap capacity n (one entry per node at most): np.empty only reserves it
    hf = np.empty(n, np.float64)
    hh = np.empty(n, np.float64)
    hn = np.empty(n, np.int32)
    order = np.empty((n, 2), np.int32)
    conn = np.empty(n, np.int8)
    # deferred moves (complete search): bit m of dmask1[e] / dmask2[e] = move m of the e-th
    # expanded node, left out by the 5/13 pattern / discarded by Eq 7; dlist* hold the expansion
    # indices with a non-zero mask. Indexed by expansion, not by node, so the writes are
    # sequential (no page touched per scattered node); written at expansion, so np.empty suffices.
    nd = n if complete else 1
    dmask1 = np.empty(nd, np.int32)
    dmask2 = np.empty(nd, np.int32)
    dlist1 = np.empty(nd, np.int32)
    dlist2 = np.empty(2 * nd, np.int32)
    n_d1 = 0
    n_d2 = 0
    rounds_pattern = 0
    rounds_safety = 0

    big_r = math.sqrt(float((sx - gx) ** 2 + (sy - gy) ** 2))
    h0 = big_r
    g[start] = 0.0
    parent[start] = -1
    hf[0] = ((1.0 + stage_weight) if (stage_weight > 0.0 and big_r > 0.0) else 1.0) * h0
    hh[0] = h0
    hn[0] = start
    pos[start] = 0
    state[start] = 1
    size = 1
    need_heading = mode == MODE_ADAPTIVE or mode == 5 or mode == 13 or heading_weight > 0.0
    n_exp = 0
    n_safety = 0
    n_pattern = 0
    found = False

    while True:
        if size == 0:
            if not complete or (n_d1 == 0 and n_d2 == 0):
                break
            # release deferred moves: the pattern's first, Eq 7's only when no pattern move is left
            tier = 1 if n_d1 > 0 else 2
            count = n_d1 if tier == 1 else n_d2
            if tier == 1:
                rounds_pattern += 1
                n_d1 = 0
            else:
                rounds_safety += 1
                n_d2 = 0
            for k in range(count):
                ei = dlist1[k] if tier == 1 else dlist2[k]
                bits = dmask1[ei] if tier == 1 else dmask2[ei]
                if bits == 0:
                    continue
                if tier == 1:
                    dmask1[ei] = 0
                else:
                    dmask2[ei] = 0
                ux = order[ei, 0]
                uy = order[ei, 1]
                u = (uy + PAD) * wp + ux + PAD
                ring = 0
                for j in range(8):
                    if occ[u + ring_off[j]] != 0:
                        ring |= 1 << j
                p = parent[u]
                has_heading = p >= 0
                mx = 0
                my = 0
                if has_heading:
                    py = p // wp - PAD
                    px = p - (py + PAD) * wp - PAD
                    mx = ux - px
                    my = uy - py
                else:
                    mx = gx - sx
                    my = gy - sy
                gu = g[u]
                for m in range(16):
                    if (bits >> m) & 1 == 0:
                        continue
                    v = u + move_off[m]
                    if state[v] == 2:
                        continue
                    if tier == 1 and (ring & forbidden[m]) != 0 and not (exempt_ends and (u == start or v == goal)):
                        if dmask2[ei] == 0:
                            dlist2[n_d2] = ei
                            n_d2 += 1
                        dmask2[ei] |= 1 << m
                        continue
                    size = _relax(state, g, parent, hf, hh, hn, pos, size, u, v, ux, uy, move_dx[m], move_dy[m],
                                  gu + move_cost[m], gx, gy, big_r, stage_weight, heading_weight, has_heading, mx, my)
            continue
        u = _pop(hf, hh, hn, pos, size)
        size -= 1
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
        mx = 0
        my = 0
        if not need_heading:
            pass
        elif has_heading:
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
        order[n_exp, 0] = ux
        order[n_exp, 1] = uy
        conn[n_exp] = size_n
        n_exp += 1

        m_end = 16 if (size_n == 13 or size_n == 16) else 8
        ei = n_exp - 1
        if complete:
            dmask1[ei] = 0
            dmask2[ei] = 0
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
            sv = state[v]
            if sv == 2:
                continue
            if m < 8 and (size_n == 5 or size_n == 13):
                d = (m - heading) % 8
                if d == 3 or d == 4 or d == 5:  # one of the three backward moves
                    n_pattern += 1
                    if complete:
                        if dmask1[ei] == 0:
                            dlist1[n_d1] = ei
                            n_d1 += 1
                        dmask1[ei] |= 1 << m
                    continue
            # Eq 7 safety filter (forbidden = 0 when off)
            if (ring & forbidden[m]) != 0 and not (exempt_ends and (u == start or v == goal)):
                n_safety += 1
                if complete:
                    if dmask2[ei] == 0:
                        dlist2[n_d2] = ei
                        n_d2 += 1
                    dmask2[ei] |= 1 << m
                continue
            size = _relax(state, g, parent, hf, hh, hn, pos, size, u, v, ux, uy, move_dx[m], move_dy[m],
                          gu + move_cost[m], gx, gy, big_r, stage_weight, heading_weight, has_heading, mx, my)

    if found:
        k = 0
        v = goal
        while v != -1:
            k += 1
            v = parent[v]
        path = np.empty((k, 2), np.int32)
        v = goal
        while v != -1:
            k -= 1
            vy = v // wp
            path[k, 0] = v - vy * wp - PAD
            path[k, 1] = vy - PAD
            v = parent[v]
    else:
        path = np.empty((0, 2), np.int32)
    open_cells = np.empty((size, 2), np.int32)
    for i in range(size):
        v = hn[i]
        vy = v // wp
        open_cells[i, 0] = v - vy * wp - PAD
        open_cells[i, 1] = vy - PAD
    return (found, path, order[:n_exp].copy(), conn[:n_exp].copy(), open_cells, n_safety, n_pattern,
            rounds_pattern, rounds_safety)


# ----------------------------------------------------------------------------- plain A*: bucket queue
BUCKET_WIDTH = 1.0 / 4096.0
"""Width [cells of f] of one bucket of :func:`search_plain`'s open list."""
N_BUCKETS = 32768
"""Buckets in the circular array: they span N_BUCKETS * BUCKET_WIDTH = 8 cells of f, more than the
largest spread of open keys (2 * sqrt 5 = 4.47, see :func:`search_plain`)."""


@njit(cache=True)
def search_plain(occ, wp, start, goal, gx, gy, n_moves, move_off, move_dx, move_dy, move_cost, ring_off, required, any_free):
    """:func:`search` for plain A* (Eq 1-2) over the first ``n_moves`` moves (8 or 16): no stage
    weight, heading, pattern or safety terms, and a faster open list that only plain A* allows.

    With a consistent h (Euclidean, moves costing their length) the popped f never decreases, and
    every open key lies in [f_min, f_min + 2 c_max]: a node's key is f(u) + c + h(v) - h(u) for the
    parent u it was reached from, with f(u) <= f_min and |h(v) - h(u)| <= c. So the open list is a
    circular array of buckets of width :data:`BUCKET_WIDTH` holding doubly linked lists; a pop
    advances to the first non-empty bucket and takes the smallest (f, h) in it, exactly the node a
    binary heap would pop (the bucket of a key is monotone in the key), in O(1) per operation
    instead of O(log n). About 1.6-1.9x faster than the heap on the benchmark maps. A key that
    rounding puts below the current bucket goes into the current bucket, where the exact scan
    still orders it.

    Same arguments and results as :func:`search` (``conn`` holds ``n_moves`` throughout; the two
    counters are 0). The tests check both kernels against the same scipy oracle.
    """
    n = occ.size
    mask = N_BUCKETS - 1
    inv_width = 1.0 / BUCKET_WIDTH
    state = np.zeros(n, np.uint8)
    g = np.empty(n, np.float64)
    f = np.empty(n, np.float64)
    h = np.empty(n, np.float64)
    parent = np.empty(n, np.int32)
    nxt = np.empty(n, np.int32)
    prv = np.empty(n, np.int32)
    slot_of = np.empty(n, np.int32)
    head = np.full(N_BUCKETS, -1, np.int32)
    order = np.empty((n, 2), np.int32)

    sy = start // wp - PAD
    sx = start - (sy + PAD) * wp - PAD
    h0 = math.sqrt(float((sx - gx) ** 2 + (sy - gy) ** 2))
    base = h0  # f of the start: the smallest key there will ever be
    g[start] = 0.0
    f[start] = h0
    h[start] = h0
    parent[start] = -1
    state[start] = 1
    slot_of[start] = 0
    head[0] = start
    nxt[start] = -1
    prv[start] = -1
    cur = 0  # absolute index of the current bucket; its slot is cur & mask
    n_open = 1
    n_exp = 0
    found = False

    while n_open > 0:
        while head[cur & mask] == -1:
            cur += 1
        slot = cur & mask
        u = head[slot]
        v = nxt[u]
        while v != -1:  # the exact minimum (f, then h) of this bucket
            if f[v] < f[u] or (f[v] == f[u] and h[v] < h[u]):
                u = v
            v = nxt[v]
        before = prv[u]  # unlink u (written out: calling a helper here costs ~25%)
        after = nxt[u]
        if before == -1:
            head[slot] = after
        else:
            nxt[before] = after
        if after != -1:
            prv[after] = before
        n_open -= 1
        state[u] = 2
        if u == goal:
            found = True
            break
        uy = np.int64(np.uint32(u) // np.uint32(wp)) - PAD  # unsigned: no floor-division fix-up
        ux = u - (uy + PAD) * wp - PAD
        order[n_exp, 0] = ux
        order[n_exp, 1] = uy
        n_exp += 1
        ring = 0
        for j in range(8):
            if occ[u + ring_off[j]] != 0:
                ring |= 1 << j
        gu = g[u]
        for m in range(n_moves):
            if (ring & required[m]) != 0:
                continue
            a = any_free[m]
            if a != 0 and (ring & a) == a:
                continue
            v = u + move_off[m]
            if m >= 8 and occ[v] != 0:
                continue
            sv = state[v]
            if sv == 2:
                continue
            ng = gu + move_cost[m]
            if sv == 0:
                vx = ux + move_dx[m]
                vy = uy + move_dy[m]
                hv = math.sqrt(float((vx - gx) * (vx - gx) + (vy - gy) * (vy - gy)))
                state[v] = 1
                g[v] = ng
                parent[v] = u
                h[v] = hv
                fv = ng + hv
                f[v] = fv
                b = np.int64((fv - base) * inv_width)
                if b < cur:
                    b = cur  # type: ignore[assignment]  # numba types both int64
                sl = b & mask  # link v at the head of bucket sl
                slot_of[v] = sl
                first = head[sl]
                nxt[v] = first
                prv[v] = -1
                if first != -1:
                    prv[first] = v
                head[sl] = v
                n_open += 1
            elif ng < g[v]:
                g[v] = ng
                parent[v] = u
                fv = ng + h[v]
                f[v] = fv
                b = np.int64((fv - base) * inv_width)
                if b < cur:
                    b = cur  # type: ignore[assignment]  # numba types both int64
                sl = b & mask
                old = slot_of[v]
                if sl != old:  # move v from bucket old to bucket sl
                    before = prv[v]
                    after = nxt[v]
                    if before == -1:
                        head[old] = after
                    else:
                        nxt[before] = after
                    if after != -1:
                        prv[after] = before
                    slot_of[v] = sl
                    first = head[sl]
                    nxt[v] = first
                    prv[v] = -1
                    if first != -1:
                        prv[first] = v
                    head[sl] = v

    if found:
        k = 0
        v = goal
        while v != -1:
            k += 1
            v = parent[v]
        path = np.empty((k, 2), np.int32)
        v = goal
        while v != -1:
            k -= 1
            vy = v // wp
            path[k, 0] = v - vy * wp - PAD
            path[k, 1] = vy - PAD
            v = parent[v]
    else:
        path = np.empty((0, 2), np.int32)
    open_cells = np.empty((n_open, 2), np.int32)
    i = 0
    for slot in range(N_BUCKETS):
        v = head[slot]
        while v != -1:
            vy = v // wp
            open_cells[i, 0] = v - vy * wp - PAD
            open_cells[i, 1] = vy - PAD
            i += 1
            v = nxt[v]
    conn = np.full(n_exp, n_moves, np.int8)
    return found, path, order[:n_exp].copy(), conn, open_cells, 0, 0


# ----------------------------------------------------------------------------- Python side
def pad_occupancy(occupancy: np.ndarray) -> np.ndarray:
    """Occupancy ``[H, W]`` bool -> padded ``[H + 4, W + 4]`` uint8, off-map cells = 1."""
    h, w = occupancy.shape
    out = np.ones((h + 2 * PAD, w + 2 * PAD), np.uint8)
    out[PAD : PAD + h, PAD : PAD + w] = occupancy
    return out


_TABLES: dict = {}


def move_tables(wp: int):
    """Flat offsets, dx, dy and Euclidean costs of the 16 moves, and the 8 inner-ring offsets
    (for a padded row width ``wp``; cached, the kernel only reads them)."""
    if wp not in _TABLES:
        if len(_TABLES) > 64:
            _TABLES.clear()
        _TABLES[wp] = _move_tables(wp)
    return _TABLES[wp]


def _move_tables(wp: int):
    from .neighbourhoods import INNER_RING, MOVES

    dx = MOVES[:, 0].astype(np.int64)
    dy = MOVES[:, 1].astype(np.int64)
    off = dy * wp + dx
    cost = np.hypot(dx, dy).astype(np.float64)
    ring = np.array([cy * wp + cx for cx, cy in INNER_RING], dtype=np.int64)
    return off, dx, dy, cost, ring


_MASKS: dict = {}


def _masks(corner_cutting: bool, threshold: float | None, inclusive: bool = False):
    """Legality and Eq 7 masks, built once per setting (private copies the kernel only reads)."""
    key = (corner_cutting, None if threshold is None else float(threshold), bool(inclusive))
    if key not in _MASKS:
        from .neighbourhoods import legality_masks, safety_masks

        required, any_free = legality_masks(corner_cutting)
        forbidden = (np.zeros(16, np.int64) if threshold is None
                     else safety_masks(float(threshold), inclusive=bool(inclusive)))
        if len(_MASKS) > 64:
            _MASKS.clear()
        _MASKS[key] = (required, any_free, forbidden)
    return _MASKS[key]


def run_search(
    occupancy: np.ndarray,
    start: tuple[int, int],
    goal: tuple[int, int],
    *,
    mode: int,
    corner_cutting: bool,
    stage_weight: float = 0.0,
    heading_weight: float = 0.0,
    safety_threshold_cells: float | None = None,
    eq7_inclusive: bool = False,
    complete: bool = False,
):
    """Validate-free wrapper: pad the grid, build the tables, run :func:`search_plain` (plain
    8/16-connected A*) or :func:`search` (everything else).

    ``start`` and ``goal`` must already be free cells on the map (callers use
    ``GridMap.check_free_cell``). ``eq7_inclusive``: Eq 7 discards distances <= the threshold
    (else <), and exempts moves out of the start and into the goal. ``complete``: defer, never
    drop, the moves the 5/13 patterns and Eq 7 leave out (see :func:`search`). Returns a dict
    with ``found``, ``path`` (``(N, 2)`` cells), ``order`` (``(K, 2)`` expanded cells), ``conn``
    (int8 per expansion), ``open`` (cells), ``n_safety``, ``n_pattern``, ``rounds_pattern``,
    ``rounds_safety``.
    """
    occ = pad_occupancy(occupancy)
    wp = occ.shape[1]
    flat = occ.ravel()
    off, dx, dy, cost, ring = move_tables(wp)
    required, any_free, forbidden = _masks(bool(corner_cutting), safety_threshold_cells, bool(eq7_inclusive))
    s = (start[1] + PAD) * wp + start[0] + PAD
    t = (goal[1] + PAD) * wp + goal[0] + PAD
    plain = mode in (8, 16) and float(stage_weight) == 0.0 and heading_weight == 0.0 and safety_threshold_cells is None
    if plain:
        found, path, order, conn, open_nodes, n_safety, n_pattern = search_plain(
            flat, np.int64(wp), np.int64(s), np.int64(t), np.int64(goal[0]), np.int64(goal[1]),
            np.int64(mode), off, dx, dy, cost, ring, required, any_free,
        )
        rounds_pattern = rounds_safety = 0
    else:
        found, path, order, conn, open_nodes, n_safety, n_pattern, rounds_pattern, rounds_safety = search(
            flat, np.int64(wp), np.int64(s), np.int64(t), np.int64(start[0]), np.int64(start[1]),
            np.int64(goal[0]), np.int64(goal[1]), np.int64(mode), off, dx, dy, cost, ring,
            required, any_free, forbidden, float(stage_weight), float(heading_weight), bool(complete),
            bool(eq7_inclusive and safety_threshold_cells is not None),
        )
    return {
        "found": bool(found),
        "path": path,
        "order": order,
        "conn": conn,
        "open": open_nodes,
        "n_safety": int(n_safety),
        "n_pattern": int(n_pattern),
        "rounds_pattern": int(rounds_pattern),
        "rounds_safety": int(rounds_safety),
    }


_warm = False


def warm_up() -> None:
    """Compile (or load from the on-disk cache) both kernels once, so timed runs exclude it."""
    global _warm
    if not _warm:
        occ = np.zeros((3, 3), dtype=bool)
        run_search(occ, (0, 0), (2, 2), mode=MODE_ADAPTIVE, corner_cutting=False, stage_weight=True,
                   heading_weight=1.0, safety_threshold_cells=1.0, complete=True)
        run_search(occ, (0, 0), (2, 2), mode=8, corner_cutting=False)
        _warm = True
