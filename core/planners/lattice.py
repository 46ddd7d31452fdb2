"""Heading-aware planning for an oriented footprint: a state lattice in ``(x, y, heading)``.

A disc looks the same at every heading; a 1 m x 2 m shotcrete carrier does not. Its covering disc
(radius 1.12 m) finds no way through a 2 m drift with a bend, its inscribed disc (0.5 m) lets the
corners hit the rib. This planner searches the poses of the footprint polygon itself
(:class:`core.footprint.Footprint`), as Nav2's Smac State Lattice planner does.

**States.** The rotation centre on a cell centre, the heading on one of ``heading_bins`` bins
(``2 pi k / K``, grid frame). A state is *clear* when the polygon there meets no obstacle square
(touching counts as meeting); off-map cells are obstacles. This is exact: the cells the polygon
meets at each bin are a precomputed mask (:func:`core.clearance.polygon.sweep_spans` with
``delta = 0``), tested with row prefix sums of the occupancy.

**Moves** (the primitives), from heading bin ``k``:

* drive one of the 16 moves of :data:`core.planners.neighbourhoods.MOVES` while the heading goes to
  bin ``k - 1``, ``k`` or ``k + 1``, when the move's direction lies within half a bin of the mean of
  the two headings (the chord of a turn from one heading to the other points along that mean; the
  robot's heading thus never differs from its direction of travel by more than half a bin,
  11.25 degrees with 16 bins). Position and heading change linearly along the move. The motion is
  checked with a conservative swept mask: the cells within ``sweep_step_cells / 2`` of the polygon
  at samples of the motion at most ``sweep_step_cells`` apart in body-point displacement, which
  holds every cell the moving polygon meets (:mod:`core.clearance.polygon`). Cost: the move's
  length plus ``turn_cost_m_per_rad`` per radian turned.
* turn in place by one bin, only where the disc of the circumscribed radius about the rotation
  centre is clear (then the polygon meets nothing at any heading). Cost: ``turn_cost_m_per_rad +
  turn_in_place_cost_m_per_rad`` per radian.

A move that ends in a state whose polygon keeps less than ``margin`` from an obstacle (the robot's
``margin_m``: *unsafe*, exact at the state by a mask of the cells within the margin) costs
``1 + unsafe_weight`` times as much, so the search keeps the margin wherever the map allows.

**Heuristic.** The cost-to-go of the inscribed disc about the rotation centre (a clear state's
centre always has room for it): a backward A* from the goal towards the start over the cells where
that disc fits, by the 8 inner-ring moves with their lengths divided by 1.0797 (the most an
8-connected detour lengthens a knight move), so it never exceeds the 16-move lattice's cost, with
the obstacle-free distance as its (consistent) heuristic. It runs until it reaches the start, and on
for the cells the lattice search asks about (reverse resumable A*, Silver 2005) for up to 5000 more
cells; a cell it has not closed then gets a lower bound from its open list. The lattice search is
weighted A* (``heuristic_weight``; 1 = the cheapest lattice path, an admissible heuristic).

The goal is the goal cell at any heading; the start is the start cell at every clear heading (or at
the given ones). The paper's adaptive A* (Eq 3-7) stays the disc robot's planner.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numba import njit

from ..clearance.polygon import motion_samples, padded_row_sums, spans_hit, sweep_spans
from ..footprint import Footprint
from ..grid import Cell, GridMap
from ..params import param, validate_params
from .neighbourhoods import MOVES

__all__ = ["LatticeParams", "LatticeTables", "LatticeResult", "lattice_tables", "plan_lattice", "headings_clear",
           "bin_yaw", "border_field"]


@dataclass(frozen=True)
class LatticeParams:
    """The heading-aware lattice planner (for a robot with a rectangular footprint)."""

    heading_bins: int = param(
        16, choices=(8, 16),
        doc="""Heading bins over the full turn (16: every 22.5 deg; 8: every 45 deg, coarser and faster).
        The robot's heading stays within half a bin of its direction of travel. Default 16 (Nav2's
        Smac planners default to 72 bins with longer primitives).""")
    turn_cost_m_per_rad: float = param(
        0.5, unit="m/rad", lo=0.0, hi=1000.0,
        doc="""Cost [m of path] of each radian the heading turns, on the move or in place: a larger value
        prefers straighter paths. Ours.""")
    turn_in_place_cost_m_per_rad: float = param(
        1.0, unit="m/rad", lo=0.0, hi=1000.0,
        doc="""Extra cost [m of path] per radian of turning in place (allowed only where the circumscribed
        disc is clear), on top of ``turn_cost_m_per_rad``. Ours.""")
    unsafe_weight: float = param(
        4.0, lo=0.0, hi=1000.0,
        doc="""A move ending where the footprint keeps less than the robot's margin from an obstacle costs
        (1 + this) times as much. 0: the margin is only measured, not sought. Ours.""")
    heuristic_weight: float = param(
        1.5, lo=1.0, hi=10.0,
        doc="""Weight on the cost-to-go heuristic: 1 finds the cheapest lattice path (tens of times more
        expansions on a 5 cm map); above 1 searches less and may return a path up to that factor dearer.
        Default 1.5 (paths a few percent longer; adaptive A*'s stage weight starts at 2).""")
    max_expansions: int = param(
        10_000_000, lo=1, hi=500_000_000,
        why="""13 bytes per state touched: 5e8 states is 6.5 GB""",
        doc="""Lattice states the search may expand before it gives up: bounds the time and memory (13 bytes
        per state it touches) of a search on a big map that cannot succeed. Default 10 M.""")
    sweep_step_cells: float = param(
        0.25, unit="cells", lo=0.01, hi=1.0,
        doc="""Sampling step [cells] of the swept masks of the moves, in body-point displacement; the masks
        are inflated by half of it (conservative: a move clearing an obstacle by less is refused).""")

    def __post_init__(self) -> None:
        validate_params(self)


# ------------------------------------------------------------------------------------------ tables
@dataclass(frozen=True, eq=False)
class LatticeTables:
    """The precomputed lattice of one footprint at one map scale, heading count and margin."""

    bins: int
    vb: np.ndarray
    """``(n, 2)`` the footprint's vertices [cells], body frame."""
    r_circ: float
    """Circumscribed radius [cells] about the rotation centre."""
    r_in: float
    """Inscribed radius [cells] about the rotation centre."""
    margin: float
    """The margin [cells] below which a state is unsafe."""
    delta: float
    """Inflation [cells] of the swept masks (half the sampling step)."""
    prim_first: np.ndarray
    """``(K + 1,)`` primitives of heading ``k`` are ``prim_first[k]:prim_first[k + 1]``."""
    prim_dx: np.ndarray
    prim_dy: np.ndarray
    prim_k1: np.ndarray
    """End heading bin of each primitive."""
    prim_len: np.ndarray
    """Chord length [cells]."""
    prim_turn: np.ndarray
    """|heading change| [rad]."""
    sweep_spans: np.ndarray
    sweep_off: np.ndarray
    """Swept mask of primitive ``p``: ``sweep_spans[sweep_off[p]:sweep_off[p + 1]]``."""
    state_spans: np.ndarray
    state_off: np.ndarray
    """Exact mask of a state at bin ``k``: ``state_spans[state_off[k]:state_off[k + 1]]``."""
    unsafe_spans: np.ndarray
    unsafe_off: np.ndarray
    """Cells closer than the margin to the polygon at bin ``k``."""
    pad: int
    """Cells of obstacle padding the row sums need (the farthest span reach + 2)."""

    @property
    def n_primitives(self) -> int:
        return int(len(self.prim_dx))


def bin_yaw(k: int | np.ndarray, bins: int) -> np.ndarray | float:
    """Heading [rad] of bin ``k`` of ``bins``, grid frame, in [-pi, pi)."""
    a = 2.0 * math.pi * np.asarray(k, np.float64) / bins
    out = (a + math.pi) % (2.0 * math.pi) - math.pi
    return float(out) if np.ndim(out) == 0 else out


def _spans_table(masks: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    off = np.zeros(len(masks) + 1, np.int64)
    off[1:] = np.cumsum([len(m) for m in masks])
    spans = np.concatenate(masks) if masks else np.zeros((0, 3), np.int32)
    return np.ascontiguousarray(spans, np.int32), off


@lru_cache(maxsize=16)
def _build_tables(key: tuple[float, ...], bins: int, margin: float, step: float) -> LatticeTables:
    vb = np.asarray(key, np.float64).reshape(-1, 2)
    r_circ = float(np.max(np.hypot(vb[:, 0], vb[:, 1])))
    fp = Footprint(vb)
    r_in = fp.inscribed_radius_m  # in cells: the key is in cells
    half = math.pi / bins
    dx, dy, k1s, lens, turns, sweeps, first = [], [], [], [], [], [], [0]
    for k in range(bins):
        th0 = 2.0 * math.pi * k / bins
        for dk in (-1, 0, 1):
            mean = th0 + dk * half
            for mx, my in MOVES.tolist():
                phi = math.atan2(my, mx)
                if abs((phi - mean + math.pi) % (2.0 * math.pi) - math.pi) > half + 1e-9:
                    continue
                samples = motion_samples(0.0, 0.0, th0, float(mx), float(my), th0 + 2.0 * dk * half, r_circ=r_circ,
                                         step=step)
                sweeps.append(sweep_spans(vb, samples, 0.5 * step))
                dx.append(mx)
                dy.append(my)
                k1s.append((k + dk) % bins)
                lens.append(math.hypot(mx, my))
                turns.append(abs(2.0 * dk * half))
        first.append(len(dx))
    states = [sweep_spans(vb, np.array([[0.0, 0.0, 2.0 * math.pi * k / bins]]), 0.0) for k in range(bins)]
    unsafe = [sweep_spans(vb, np.array([[0.0, 0.0, 2.0 * math.pi * k / bins]]), margin, strict=True)
              for k in range(bins)]
    sw, sw_off = _spans_table(sweeps)
    st, st_off = _spans_table(states)
    us, us_off = _spans_table(unsafe)
    reach = 0
    for s in (sw, st, us):
        if len(s):
            reach = max(reach, int(np.abs(s).max()))
    ro = lambda a, t: np.ascontiguousarray(np.asarray(a, t))  # noqa: E731
    return LatticeTables(bins=bins, vb=vb, r_circ=r_circ, r_in=r_in, margin=margin, delta=0.5 * step,
                         prim_first=ro(first, np.int64), prim_dx=ro(dx, np.int64), prim_dy=ro(dy, np.int64),
                         prim_k1=ro(k1s, np.int64), prim_len=ro(lens, np.float64), prim_turn=ro(turns, np.float64),
                         sweep_spans=sw, sweep_off=sw_off, state_spans=st, state_off=st_off, unsafe_spans=us,
                         unsafe_off=us_off, pad=reach + 3)


BUDGET_FACTOR = 1.0
BUDGET_MIN = 5000
"""After reaching the start, the backward search may close ``BUDGET_FACTOR`` times the cells that
took plus ``BUDGET_MIN`` more for the cells the lattice search asks about; beyond, a lower bound
stands in (measured on the benchmark maps: more resumes cost more than the better guidance saves)."""
MAX_FOOTPRINT_CELLS = 400.0
"""Largest circumscribed radius [cells] the lattice takes (the masks grow with its square)."""


def lattice_tables(footprint: Footprint, resolution_m: float, *, bins: int = 16, margin_m: float = 0.0,
                   step_cells: float = 0.25) -> LatticeTables:
    """The lattice of ``footprint`` at ``resolution_m`` [m/cell] (cached per footprint in cells, bin
    count, margin and step). ValueError when the footprint spans more than
    :data:`MAX_FOOTPRINT_CELLS` cells of radius at this resolution."""
    r = footprint.circumscribed_radius_m / resolution_m
    if r > MAX_FOOTPRINT_CELLS:
        raise ValueError(f"footprint reaches {footprint.circumscribed_radius_m:.2f} m = {r:.0f} cells from its "
                         f"rotation centre at {resolution_m:g} m/cell; the lattice takes at most "
                         f"{MAX_FOOTPRINT_CELLS:.0f} cells (use a coarser map)")
    return _build_tables(footprint.key(resolution_m), int(bins), round(float(margin_m) / resolution_m, 12),
                         float(step_cells))


def border_field(grid: GridMap) -> np.ndarray:
    """``[H, W]`` the centre-to-square clearance [cells] with the map's outer edge counted as an
    obstacle too (the lattice treats off-map cells as obstacles). Cached per grid."""
    f = grid.__dict__.get("_border_field")
    if f is None:
        h, w = grid.shape
        xs = np.arange(w, dtype=np.float64)
        ys = np.arange(h, dtype=np.float64)
        bx = np.minimum(xs + 0.5, w - 0.5 - xs)
        by = np.minimum(ys + 0.5, h - 0.5 - ys)
        f = np.minimum(grid.square_clearance_cells, np.minimum(by[:, None], bx[None, :]))
        f = np.ascontiguousarray(f)
        f.setflags(write=False)
        grid.__dict__["_border_field"] = f
    return f


def _padded_free(grid: GridMap, r_in: float) -> np.ndarray:
    """The cells where the inscribed disc of radius ``r_in`` [cells] fits (map edge included), padded
    by one blocked cell on every side and flattened: the backward search's graph. Cached per grid."""
    cache = grid.__dict__.setdefault("_lattice_free", {})
    if r_in not in cache:
        if len(cache) > 2:
            cache.clear()
        h, w = grid.shape
        f = np.zeros((h + 2, w + 2), np.bool_)
        f[1:-1, 1:-1] = border_field(grid) >= r_in - 1e-9
        cache[r_in] = f.ravel()
    return cache[r_in]


def _row_sums(grid: GridMap, pad: int) -> np.ndarray:
    cache = grid.__dict__.setdefault("_lattice_row_sums", {})
    if pad not in cache:
        if len(cache) > 2:
            cache.clear()
        cache[pad] = padded_row_sums(grid.occupancy, pad)
    return cache[pad]


# ------------------------------------------------------------------------------------------ kernels
@njit(cache=True)
def _push(keys, vals, n, key, val):
    if n == keys.shape[0]:
        k2 = np.empty(2 * n, np.float64)
        v2 = np.empty(2 * n, np.int64)
        k2[:n] = keys
        v2[:n] = vals
        keys, vals = k2, v2
    i = n
    while i > 0:
        p = (i - 1) >> 1
        if keys[p] <= key:
            break
        keys[i] = keys[p]
        vals[i] = vals[p]
        i = p
    keys[i] = key
    vals[i] = val
    return keys, vals, n + 1


@njit(cache=True)
def _pop(keys, vals, n):
    key, val = keys[0], vals[0]
    n -= 1
    if n > 0:
        lk, lv = keys[n], vals[n]
        i = 0
        while True:
            c = 2 * i + 1
            if c >= n:
                break
            if c + 1 < n and keys[c + 1] < keys[c]:
                c += 1
            if keys[c] >= lk:
                break
            keys[i] = keys[c]
            vals[i] = vals[c]
            i = c
        keys[i] = lk
        vals[i] = lv
    return key, val, n


@njit(cache=True)
def _octile(dx, dy, unit):
    """The 8-connected distance of ``(dx, dy)`` without obstacles, a straight move costing ``unit``:
    the backward search's consistent heuristic."""
    ax, ay = abs(dx), abs(dy)
    return unit * (max(ax, ay) + (math.sqrt(2.0) - 1.0) * min(ax, ay))


@njit(cache=True)
def _up(hk, hv, pos, i, key, v):
    """Place cell ``v`` with ``key`` at heap slot ``i`` or above (the backward search's heap keeps
    each cell once, ``pos[v]`` its slot: an improved cell moves up in place)."""
    while i > 0:
        p = (i - 1) >> 1
        if hk[p] <= key:
            break
        hk[i] = hk[p]
        q = hv[p]
        hv[i] = q
        pos[q] = i
        i = p
    hk[i] = key
    hv[i] = v
    pos[v] = i


@njit(cache=True)
def _down(hk, hv, pos, n):
    """Remove the root of the backward heap of ``n`` entries; ``(cell, n - 1)``."""
    v = hv[0]
    n -= 1
    if n > 0:
        key, last = hk[n], hv[n]
        i = 0
        while True:
            c = 2 * i + 1
            if c >= n:
                break
            if c + 1 < n and hk[c + 1] < hk[c]:
                c += 1
            if hk[c] >= key:
                break
            hk[i] = hk[c]
            q = hv[c]
            hv[i] = q
            pos[q] = i
            i = c
        hk[i] = key
        hv[i] = last
        pos[last] = i
    return v, n


@njit(cache=True)
def _resume(target, bg, bseen, hk, hv, pos, n, freep, wp, sx, sy, off, mdx, mdy, mcost, limit):
    """Resume the backward A* (from the goal towards the start ``(sx, sy)``, padded cell
    coordinates) over the ``freep`` cells (the padded grid, flattened, ``wp`` wide: no bounds
    checks) by the 8 moves (offsets ``off``, steps ``(mdx, mdy)``, costs ``mcost``), with the
    obstacle-free 8-connected distance as its consistent heuristic, until ``target`` is closed,
    nothing is left open or it has closed ``limit`` cells; ``(n, closed)``. A closed cell's ``bg``
    is its exact cost-to-go."""
    closed = 0
    unit = mcost[0]  # the cost of a straight move
    while n > 0 and bseen[target] != 2 and closed < limit:
        u, n = _down(hk, hv, pos, n)
        bseen[u] = 2
        closed += 1
        uy = u // wp
        ux = u - uy * wp
        gu = bg[u]
        for m in range(8):
            v = u + off[m]
            if not freep[v] or bseen[v] == 2:
                continue
            nd = gu + mcost[m]
            if bseen[v] == 0:
                bseen[v] = 1
                bg[v] = nd
                _up(hk, hv, pos, n, nd + _octile(ux + mdx[m] - sx, uy + mdy[m] - sy, unit), v)
                n += 1
            elif nd < bg[v]:
                bg[v] = nd
                _up(hk, hv, pos, pos[v], nd + _octile(ux + mdx[m] - sx, uy + mdy[m] - sy, unit), v)
    return n, closed


@njit(cache=True)
def headings_clear(sums, pad, spans, off, bins, x, y):
    """``(bins,)`` bool: at which heading bins the state mask at cell ``(x, y)`` holds no obstacle."""
    out = np.zeros(bins, np.bool_)
    for k in range(bins):
        out[k] = not spans_hit(sums, pad, spans, off[k], off[k + 1], x, y)
    return out


@njit(cache=True)
def _search(field, sums, pad, freep, off, mdx, mdy, mcost, gx, gy, sx, sy, start_states, bins,
            prim_first, prim_dx, prim_dy, prim_k1, prim_len, prim_turn, sw_spans, sw_off, us_spans, us_off,
            r_in, r_circ, margin, delta, unsafe_w, hw, turn_c, place_c, budget_factor, budget_min, max_exp, seen, g,
            parent):
    """A* over the lattice. Heuristic: the backward search's exact cost-to-go (:func:`_resume`),
    resumed for each cell asked about while it has closed at most ``budget_factor`` times the cells
    it needed to reach the start plus ``budget_min``; a cell it has not closed then gets the lower
    bound ``max(oct(c - goal), F - oct(c - start))``, ``oct`` the obstacle-free distance and ``F``
    its smallest open key (every unclosed cell's cost-to-go plus ``oct`` to the start is at least
    ``F``: the heuristic is consistent).
    ``(goal_state, expanded, order, backward_closed)``; goal_state -1: no path, -2: the start
    cannot reach the goal even as the inscribed disc, -3: ``max_exp`` states expanded."""
    h, w = field.shape
    wp = w + 2
    npad = (h + 2) * wp
    bg = np.empty(npad, np.float64)
    bseen = np.zeros(npad, np.uint8)
    hk = np.empty(npad, np.float64)
    hc = np.empty(npad, np.int64)
    pos = np.empty(npad, np.int64)
    psx, psy = sx + 1, sy + 1
    g0 = (gy + 1) * wp + gx + 1
    bg[g0] = 0.0
    bseen[g0] = 1
    _up(hk, hc, pos, 0, _octile(gx - sx, gy - sy, mcost[0]), g0)
    s0 = psy * wp + psx
    bn, n_back = _resume(s0, bg, bseen, hk, hc, pos, 1, freep, wp, psx, psy, off, mdx, mdy, mcost, npad + 1)
    if bseen[s0] != 2:
        return -2, 0, np.zeros(0, np.int64), n_back
    budget = budget_factor * n_back + budget_min
    keys = np.empty(4096, np.float64)
    vals = np.empty(4096, np.int64)
    n = 0
    order = np.empty(1024, np.int64)
    n_exp = 0
    for i in range(start_states.shape[0]):
        s = start_states[i]
        seen[s] = 1
        g[s] = 0.0
        parent[s] = -1
        keys, vals, n = _push(keys, vals, n, hw * bg[s0], s)
    hcell = np.empty(h * w, np.float64)  # the heuristic of a cell, once asked (hknown)
    hcell[sy * w + sx] = bg[s0]
    hknown = np.zeros(h * w, np.uint8)
    hknown[sy * w + sx] = 1
    dturn = 2.0 * math.pi / bins
    far = r_circ + delta + 1e-9
    while n > 0:
        f, s, n = _pop(keys, vals, n)
        if seen[s] == 2:
            continue
        seen[s] = 2
        c = s // bins
        k = s - c * bins
        x, y = c % w, c // w
        if n_exp == order.shape[0]:
            o2 = np.empty(2 * n_exp, np.int64)
            o2[:n_exp] = order
            order = o2
        order[n_exp] = c
        n_exp += 1
        if x == gx and y == gy:
            return s, n_exp, order[:n_exp], n_back
        if n_exp >= max_exp:
            return -3, n_exp, order[:n_exp], n_back
        gs = g[s]
        fc = field[y, x]
        for p in range(prim_first[k], prim_first[k + 1]):
            nx, ny = x + prim_dx[p], y + prim_dy[p]
            if nx < 0 or ny < 0 or nx >= w or ny >= h:
                continue
            k1 = prim_k1[p]
            ns = (ny * w + nx) * bins + k1
            if seen[ns] == 2:
                continue
            fn = field[ny, nx]
            if fn < r_in - 1e-9:
                continue  # the inscribed disc meets an obstacle: every heading collides
            if min(fc, fn) - 0.5 * prim_len[p] <= far:
                if spans_hit(sums, pad, sw_spans, sw_off[p], sw_off[p + 1], x, y):
                    continue
            unsafe = False
            if margin > 0.0 and fn < r_circ + margin:
                unsafe = spans_hit(sums, pad, us_spans, us_off[k1], us_off[k1 + 1], nx, ny)
            cost = prim_len[p] + turn_c * prim_turn[p]
            if unsafe:
                cost *= 1.0 + unsafe_w
            ng = gs + cost
            if seen[ns] != 0 and ng >= g[ns]:
                continue
            nc = ny * w + nx
            if not hknown[nc]:
                pc = (ny + 1) * wp + nx + 1
                if bseen[pc] != 2 and n_back < budget:
                    bn, more = _resume(pc, bg, bseen, hk, hc, pos, bn, freep, wp, psx, psy, off, mdx, mdy, mcost,
                                       budget - n_back)
                    n_back += more
                if bseen[pc] == 2:
                    hcell[nc] = bg[pc]
                elif bn == 0:
                    hcell[nc] = np.inf  # the backward search is exhausted: the goal is out of reach
                else:
                    hcell[nc] = max(_octile(nx - gx, ny - gy, mcost[0]), hk[0] - _octile(nx - sx, ny - sy, mcost[0]))
                hknown[nc] = 1
            hv = hcell[nc]
            if hv == np.inf:
                continue
            seen[ns] = 1
            g[ns] = ng
            parent[ns] = s
            keys, vals, n = _push(keys, vals, n, ng + hw * hv, ns)
        if fc > r_circ + 1e-9:  # the circumscribed disc is clear: turn in place
            for dk in (-1, 1):
                k1 = (k + dk) % bins
                ns = c * bins + k1
                if seen[ns] == 2:
                    continue
                unsafe = False
                if margin > 0.0 and fc < r_circ + margin:
                    unsafe = spans_hit(sums, pad, us_spans, us_off[k1], us_off[k1 + 1], x, y)
                cost = (turn_c + place_c) * dturn
                if unsafe:
                    cost *= 1.0 + unsafe_w
                ng = gs + cost
                if seen[ns] == 0 or ng < g[ns]:
                    seen[ns] = 1
                    g[ns] = ng
                    parent[ns] = s
                    keys, vals, n = _push(keys, vals, n, ng + hw * hcell[c], ns)
    return -1, n_exp, order[:n_exp], n_back


# ------------------------------------------------------------------------------------------ driver
@dataclass(frozen=True, eq=False)
class LatticeResult:
    """One lattice search: the poses of the path (cell + heading bin), what it cost, how long."""

    success: bool
    reason: str
    """Why there is no path ("" on success)."""
    start: Cell
    goal: Cell
    cells: np.ndarray
    """``(M, 2)`` int64 the rotation centre's cell at each pose (repeated where it turns in place)."""
    bins: np.ndarray
    """``(M,)`` int64 the heading bin at each pose."""
    yaw_rad: np.ndarray
    """``(M,)`` the heading [rad] at each pose, grid frame, in [-pi, pi)."""
    in_place: np.ndarray
    """``(M - 1,)`` bool: the move from pose i to i + 1 turns in place."""
    expanded: int
    """Lattice states expanded."""
    time_s: float
    """Wall time of the search [s] (tables, heuristic and search)."""
    backward_closed: int
    """Cells the backward cost-to-go search closed (the heuristic's work)."""
    order: np.ndarray
    """``(E, 2)`` int32 the cell of each expanded state, in order (the search trace)."""
    tables: LatticeTables
    params: LatticeParams

    @property
    def heading_bins(self) -> int:
        return self.tables.bins

    def path_cells(self) -> np.ndarray:
        """``(N, 2)`` the cell path with the in-place turns' repeats removed."""
        c = self.cells
        if len(c) == 0:
            return c
        keep = np.ones(len(c), bool)
        keep[1:] = np.any(np.diff(c, axis=0) != 0, axis=1)
        return c[keep]


KNIGHT_RATIO = (1.0 + math.sqrt(2.0)) / math.sqrt(5.0)
"""How much longer the shortest 8-connected route of a knight move is than the move (1.0797): the
heuristic's 8-connected distances divided by it never exceed the 16-move distance."""


@lru_cache(maxsize=1)
def _heuristic_moves() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The backward search's moves: the 8 inner-ring moves, each costing its length divided by
    :data:`KNIGHT_RATIO` (so its distances are a consistent lower bound of the 16-move lattice's,
    at half the work of searching all 16 moves)."""
    m = np.asarray(MOVES, np.int64)[:8]
    c = np.hypot(m[:, 0], m[:, 1]).astype(np.float64) / (KNIGHT_RATIO * (1.0 + 1e-12))
    return np.ascontiguousarray(m[:, 0]), np.ascontiguousarray(m[:, 1]), c


def plan_lattice(grid: GridMap, start: Cell, goal: Cell, *, footprint: Footprint, margin_m: float = 0.0,
                 params: LatticeParams = LatticeParams(), start_bins: np.ndarray | None = None) -> LatticeResult:
    """Search the lattice of ``footprint`` on ``grid`` (its obstacles as they are: resolve unknown
    cells first) from cell ``start`` (every clear heading, or ``start_bins``) to cell ``goal`` (any
    heading). Start and goal are expected on the map; a start where the footprint fits at no
    heading, or a goal where it fits at none, is a failed result with the reason (callers wanting
    an error check :func:`headings_clear` first)."""
    if not isinstance(params, LatticeParams):
        raise ValueError(f"params must be a LatticeParams, got {type(params).__name__}")
    t0 = time.perf_counter()
    tab = lattice_tables(footprint, grid.resolution, bins=params.heading_bins, margin_m=margin_m,
                         step_cells=params.sweep_step_cells)
    h, w = grid.shape
    nstates = h * w * tab.bins
    if nstates >= 2**31 - 1:
        raise ValueError(f"map {w} x {h} with {tab.bins} heading bins has too many states for the lattice (int32 ids)")
    field = border_field(grid)
    sums = _row_sums(grid, tab.pad)
    sx, sy = int(start[0]), int(start[1])
    gx, gy = int(goal[0]), int(goal[1])

    def result(reason: str, expanded: int = 0, n_back: int = 0, order: np.ndarray | None = None,
               states: np.ndarray | None = None) -> LatticeResult:
        st = np.zeros(0, np.int64) if states is None else states
        cell = st // tab.bins
        cells = np.stack([cell % w, cell // w], axis=1).astype(np.int64).reshape(-1, 2)
        bins_ = (st - cell * tab.bins).astype(np.int64)
        in_place = np.all(np.diff(cells, axis=0) == 0, axis=1) if len(cells) > 1 else np.zeros(0, bool)
        o = np.zeros(0, np.int64) if order is None else order
        return LatticeResult(success=states is not None, reason=reason, start=(sx, sy), goal=(gx, gy), cells=cells,
                             bins=bins_, yaw_rad=np.asarray(bin_yaw(bins_, tab.bins), np.float64).reshape(-1),
                             in_place=in_place, expanded=int(expanded), time_s=time.perf_counter() - t0,
                             backward_closed=int(n_back), order=np.stack([o % w, o // w], axis=1).astype(np.int32),
                             tables=tab, params=params)

    clear_s = headings_clear(sums, tab.pad, tab.state_spans, tab.state_off, tab.bins, sx, sy)
    if start_bins is not None:
        want = np.zeros(tab.bins, bool)
        want[np.asarray(start_bins, np.int64) % tab.bins] = True
        clear_s &= want
    clear_g = headings_clear(sums, tab.pad, tab.state_spans, tab.state_off, tab.bins, gx, gy)
    if not clear_s.any() or not clear_g.any():
        return result(f"the footprint fits at no heading at the {'start' if not clear_s.any() else 'goal'}")
    freep = _padded_free(grid, tab.r_in)
    mdx, mdy, mc = _heuristic_moves()
    off = np.ascontiguousarray(mdy * (w + 2) + mdx)
    starts = (np.int64(sy * w + sx) * tab.bins + np.nonzero(clear_s)[0]).astype(np.int64)
    seen = np.zeros(nstates, np.uint8)
    g = np.empty(nstates, np.float64)
    parent = np.empty(nstates, np.int32)
    res = grid.resolution
    goal_s, n_exp, order, n_back = _search(
        field, sums, tab.pad, freep, off, mdx, mdy, mc, gx, gy, sx, sy, starts, tab.bins, tab.prim_first, tab.prim_dx,
        tab.prim_dy, tab.prim_k1, tab.prim_len, tab.prim_turn, tab.sweep_spans, tab.sweep_off, tab.unsafe_spans,
        tab.unsafe_off, float(tab.r_in), float(tab.r_circ), float(tab.margin), float(tab.delta),
        float(params.unsafe_weight), float(params.heuristic_weight), float(params.turn_cost_m_per_rad) / res,
        float(params.turn_in_place_cost_m_per_rad) / res, float(BUDGET_FACTOR), int(BUDGET_MIN),
        int(params.max_expansions), seen, g, parent)
    if goal_s == -2:
        return result("no path: not even the footprint's inscribed disc gets from the start to the goal",
                      n_back=n_back)
    if goal_s == -3:
        return result(f"no path found for the footprint within {n_exp} expansions (lattice.max_expansions)",
                      expanded=n_exp, n_back=n_back, order=order)
    if goal_s < 0:
        return result(f"no path for the footprint at any heading: the lattice search ran out after {n_exp} "
                      "expansions", expanded=n_exp, n_back=n_back, order=order)
    chain = []
    s = int(goal_s)
    while s >= 0:
        chain.append(s)
        s = int(parent[s])
    return result("", expanded=n_exp, n_back=n_back, order=order, states=np.asarray(chain[::-1], np.int64))
