"""Clearance-keeping cubic B-spline smoothing of a grid path (Sec 2.2, Eq 8-10; Sec 4.5 (4)).

The curve is Eq 8, ``B(u) = sum_j P_j H_{j,3}(u)``: a cubic B-spline whose control points are the
path nodes (the paper's "cubic uniform B-spline" post-processing), on a clamped uniform knot
vector so that it starts at the start and ends at the goal. The basis functions ``H_{j,k}`` of
Eq 9-10 (Cox-de Boor) are evaluated by :class:`scipy.interpolate.BSpline` (de Boor's algorithm);
nothing here re-implements them.

A B-spline cuts corners, and a robot of radius ``r`` following it may touch a wall the grid path
kept clear of (PythonRobotics issue #1230 reports exactly this for its smoother). So the curve is
checked against the obstacle squares (:meth:`GridMap.clearance_at`) and fixed where it cuts too
close, locally: the multiplicity of the control points of the offending knot span is raised (a
doubled control point pulls the curve towards the node; a tripled one makes the curve pass
through the node along the straight polyline edges on either side, i.e. "keep the polyline
locally"). Repeat until no span is violated.

**The guarantee** (docs/paper-notes.md, "Eq 8-10 B-spline"). With ``b = robot_radius_m +
margin_m``: every point of the curve on the knot span of control points ``C_i..C_{i+3}`` has
clearance ``>= min(b, c_i)``, where ``c_i`` is the exact minimum clearance of the grid polyline
between the path nodes those control points stand for. So where the polyline keeps ``b`` the
curve keeps ``b``; where the polyline itself is closer than ``b`` the curve is never closer than
the polyline it replaces, there. The check runs on samples at most ``check_step_cells`` apart
along the curve; clearance is 1-Lipschitz, so between two samples it can be lower by at most half
that step.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import BSpline

from ..clearance import clearance_capped_m as _clearance_capped_m
from ..clearance import polyline_clearance_m as polyline_clearance_m
from ..clearance.squares import check_radius_cells
from ..grid import GridMap
from ..params import param, validate_params
from ..results import readonly
from ..threads import kept_pool, resolve_workers
from .segments import check_path_cells

__all__ = ["BSplineParams", "SmoothResult", "smooth_bspline", "polyline_clearance_m"]


@dataclass(frozen=True)
class BSplineParams:
    """Cubic B-spline smoothing (Eq 8-10) with a clearance guarantee."""

    spacing_m: float | None = param(
        None, kind="float", unit="m", lo=1e-4, hi=1000.0,
        doc="""Spacing [m] of the returned samples along the curve; None = half a grid cell. In [1e-4, 1000]
        m, the finest and coarsest map resolutions; the curve's length / spacing is also capped at
        ``MAX_CURVE_SAMPLES`` (2 million samples, about 200 MB), an error naming this field beyond.""")
    robot_radius_m: float = param(
        0.4, unit="m", lo=0.0, hi=50.0,
        doc="""Robot radius [m] the curve must keep from every obstacle square. At most 50 m (the
        studio's largest robot); radius + margin must also be at most 500 cells of the map (the
        clearance checks scan that far around each sample).""")
    margin_m: float = param(
        0.1, unit="m", lo=0.0, hi=50.0,
        doc="""Extra clearance [m] on top of the radius. At most 50 m, as the radius.""")
    degree: int = param(
        3, choices=(3,), source="Eq 8-10",
        doc="""B-spline degree. The paper's curve is cubic; fixed at 3.""")
    check_step_cells: float = param(
        0.1, unit="cells", lo=1e-3, hi=1.0,
        doc="""Spacing [cells] of the clearance check samples along the curve. At least 1e-3 cells (the
        check is then exact to half a thousandth of a cell); the number of check samples is also capped
        at ``MAX_CHECK_SAMPLES`` (10 million), an error naming this field beyond, so the check is never
        coarsened silently.""")
    max_iterations: int = param(
        10, lo=1, hi=100,
        doc="""Rounds of local fixing (raising control point multiplicity).""")

    def __post_init__(self) -> None:
        validate_params(self)

    @property
    def bound_m(self) -> float:
        """Required clearance ``robot_radius_m + margin_m`` [m]."""
        return float(self.robot_radius_m) + float(self.margin_m)


@dataclass(frozen=True)
class SmoothResult:
    """A smoothed path: samples, their headings and curvature, clearance, and where it fell back."""

    points_m: np.ndarray
    """``(M, 2)`` map-frame samples [m], ``spacing_m`` apart along the curve, start and goal included."""
    heading_rad: np.ndarray
    """``(M,)`` tangent direction at each sample [rad]."""
    curvature_1pm: np.ndarray
    """``(M,)`` signed curvature ``(x'y'' - y'x'') / |v|^3`` [1/m]; NaN where the curve stops at a
    kept polyline corner (zero speed: the tangent turns there at once)."""
    max_curvature_1pm: float
    """Largest ``|curvature|`` over the regular samples [1/m] (kept corners are counted in
    ``kept_corners`` and show in ``max_heading_change_deg``)."""
    max_heading_change_deg: float
    """Largest heading change between consecutive samples [deg]."""
    length_m: float
    """Length of the curve [m]."""
    min_clearance_m: float
    """Smallest exact clearance (distance to the nearest obstacle square, as
    :meth:`GridMap.clearance_at`) over the check samples [m]."""
    polyline_min_clearance_m: float
    """Exact smallest clearance of the polyline the curve replaces [m]."""
    bound_m: float
    """``robot_radius_m + margin_m`` [m]."""
    meets_bound: bool
    """True when ``min_clearance_m >= bound_m`` everywhere (else the polyline itself is closer than
    the bound somewhere, and the curve keeps the polyline's clearance there)."""
    multiplicity: np.ndarray
    """``(N,)`` multiplicity of each path node as a control point: 1 plain, 2 tightened, 3 the
    curve keeps the polyline through that node."""
    kept_corners: int
    """Nodes with multiplicity 3 where the polyline turns (the curve has a corner there)."""
    iterations: int
    """Fixing rounds used (1 = the plain spline was already clear)."""
    control_points_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    """``(K, 2)`` the control points of the final spline (repeats included) [m]."""

    def __post_init__(self) -> None:
        for name in ("points_m", "heading_rad", "curvature_1pm", "multiplicity", "control_points_m"):
            object.__setattr__(self, name, readonly(np.asarray(getattr(self, name))))

    @property
    def path_m(self) -> np.ndarray:
        """The output path ``(M, 2)`` [m]: :attr:`points_m` (the name every result type uses)."""
        return self.points_m

    @property
    def max_curvature(self) -> float:
        """Alias of :attr:`max_curvature_1pm` [1/m]."""
        return self.max_curvature_1pm

    @property
    def fallback_nodes(self) -> np.ndarray:
        """Indices of the path nodes whose multiplicity was raised (the parts that fell back)."""
        return np.nonzero(self.multiplicity > 1)[0]

    @property
    def polyline_nodes(self) -> np.ndarray:
        """Indices of the path nodes the curve passes through along the polyline (multiplicity 3)."""
        return np.nonzero(self.multiplicity >= 3)[0]

    def to_dict(self) -> dict:
        """Plain-JSON summary with the samples."""

        def f(v: float):
            return None if not math.isfinite(v) else v

        return {
            "points_m": self.points_m.tolist(),
            "max_curvature_1pm": f(self.max_curvature_1pm),
            "max_heading_change_deg": f(self.max_heading_change_deg),
            "length_m": self.length_m,
            "min_clearance_m": f(self.min_clearance_m),
            "polyline_min_clearance_m": f(self.polyline_min_clearance_m),
            "bound_m": self.bound_m,
            "meets_bound": self.meets_bound,
            "fallback_nodes": self.fallback_nodes.tolist(),
            "kept_corners": self.kept_corners,
            "iterations": self.iterations,
        }


# ---------------------------------------------------------------------------------------------
# the spline
# ---------------------------------------------------------------------------------------------


def _as_points_m(path, grid: GridMap, units: str) -> np.ndarray:
    a = np.asarray(path)
    if a.size == 0:
        return np.zeros((0, 2))
    if a.ndim != 2 or a.shape[1] != 2:
        raise ValueError(f"path must be an (N, 2) array, got shape {a.shape}")
    if units not in ("auto", "cells", "m"):
        raise ValueError(f"units must be 'auto', 'cells' or 'm', got {units!r}")
    if units == "cells" or (units == "auto" and np.issubdtype(a.dtype, np.integer)):
        return grid.cell_to_grid_m(check_path_cells(grid, a, name="path"))
    if not np.issubdtype(a.dtype, np.number):
        raise ValueError(f"path must be numeric, got dtype {a.dtype}")
    p = a.astype(np.float64)
    if not np.isfinite(p).all():
        raise ValueError("path points must be finite (no NaN or inf)")
    return p


def _clamped_uniform_knots(m: int) -> np.ndarray:
    """Clamped uniform knot vector for ``m`` control points of a cubic (length ``m + 4``)."""
    inner = np.arange(1, m - 3) / (m - 3)
    return np.concatenate([np.zeros(4), inner, np.ones(4)])


def _samples_per_span(ctrl: np.ndarray, t: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
    """Parameter samples ``u`` and the knot span of each, so that consecutive samples are at most
    ``step`` apart along the curve.

    The derivative of the cubic with knots ``t`` is a quadratic B-spline with control points
    ``Q_i = 3 (C_{i+1} - C_i) / (t_{i+4} - t_{i+1})``; on span ``j`` it is a convex combination of
    ``Q_j..Q_{j+2}`` (partition of unity), so the speed there is at most ``max |Q_j..Q_{j+2}|`` and
    ``c`` samples evenly spaced in ``u`` over the span (width ``h``) are at most ``max|Q| h / c``
    apart in arc length. On an interior span ``max|Q| h`` is the longest of its three control
    polygon edges; on the clamped end spans the knots are closer and the speed up to three times
    that, which this bound covers too."""
    d = np.diff(ctrl, axis=0)
    q = 3.0 * np.hypot(d[:, 0], d[:, 1]) / (t[4 : len(ctrl) + 3] - t[1 : len(ctrl)])
    n_spans = len(ctrl) - 3
    h = 1.0 / n_spans  # clamped uniform knots: every span has the same width
    vmax = np.maximum(np.maximum(q[:-2], q[1:-1]), q[2:])  # speed bound per span
    want = np.ceil(vmax * h / step)  # float: a cast of a huge count to int would wrap round
    total = float(np.maximum(2.0, want).sum()) if len(want) else 0.0
    if not math.isfinite(total) or total > MAX_CHECK_SAMPLES:
        raise ValueError(
            f"BSplineParams.check_step_cells: checking this curve every {step:g} m needs {total:.3g} samples, "
            f"more than the cap of {MAX_CHECK_SAMPLES:,}; use a larger check_step_cells")
    counts = np.maximum(2, want.astype(np.int64))
    span = np.repeat(np.arange(n_spans), counts)
    first = np.repeat(np.cumsum(counts) - counts, counts)
    frac = (np.arange(counts.sum()) - first) / counts[span]
    u = np.append((span + frac) / n_spans, 1.0)
    return u, np.append(span, n_spans - 1)


def _span_keys(vidx: np.ndarray) -> np.ndarray:
    """One int per knot span naming its four control vertices ``vidx[i..i+3]``: consecutive entries
    of ``vidx`` differ by 0 or 1, so the first vertex and the three steps identify them."""
    a, b, c, d = vidx[:-3], vidx[1:-2], vidx[2:-1], vidx[3:]
    return a * 8 + (b - a) * 4 + (c - b) * 2 + (d - c)


MAX_CURVE_SAMPLES = 2_000_000
"""Most output samples of one curve (length / ``spacing_m``): about 100 bytes each while computed."""

MAX_CHECK_SAMPLES = 10_000_000
"""Most clearance check samples of one curve (length / ``check_step_cells``, bounded above by its
control polygon): about 80 bytes each while checked."""

_SPLIT_MIN = 4096  # fewer samples than this are checked on one thread
_MAX_CHUNKS = 8  # the samples split into at most this many chunks for the two threads


def _evaluate_checked(spline: BSpline, u: np.ndarray, grid: GridMap, cap: float,
                      workers: int) -> tuple[np.ndarray, np.ndarray]:
    """The curve at ``u`` and its clearance capped at ``cap`` [m]; with ``workers > 1`` and enough
    samples the second half is evaluated on a kept pool thread while this one does the first (the
    clearance kernel releases the GIL). Each sample is computed alone: the same values either way."""
    if workers <= 1 or len(u) < _SPLIT_MIN:
        xy = spline(u)
        return xy, _clearance_capped_m(grid, xy, cap)

    def part(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p = spline(v)
        return p, _clearance_capped_m(grid, p, cap)

    # Chunks taken from a shared counter, not two fixed halves: when the cores are shared (another
    # process busy) and the helper thread is slow to run, this thread takes its chunks, and waits
    # at most for the one chunk the helper is in (or not at all when it never started).
    n_chunks = max(2, min(_MAX_CHUNKS, len(u) // (_SPLIT_MIN // 2)))
    bounds = np.linspace(0, len(u), n_chunks + 1).astype(np.int64)
    parts: list = [None] * n_chunks
    lock = threading.Lock()
    taken = [0]

    def drain() -> None:
        while True:
            with lock:
                i = taken[0]
                taken[0] += 1
            if i >= n_chunks:
                return
            parts[i] = part(u[bounds[i] : bounds[i + 1]])

    fut = kept_pool(1).submit(drain)
    drain()
    if not fut.cancel():
        fut.result()
    return np.concatenate([a for a, _ in parts]), np.concatenate([b for _, b in parts])


def _checked_samples(spline: BSpline, u: np.ndarray, span: np.ndarray, vidx: np.ndarray,
                     prev: tuple | None, grid: GridMap, cap: float,
                     workers: int = 1) -> tuple[np.ndarray, np.ndarray, tuple]:
    """The curve at ``u`` and its clearance capped at ``cap`` [m], reusing from ``prev`` (the last
    iteration's spans) the samples and clearance of every interior span whose four control
    vertices are unchanged; the clamped end spans (the first and last three) are always evaluated.
    Returns ``(xy, clear, state)``; ``state`` is the next call's ``prev``."""
    n_spans = len(vidx) - 3
    keys = _span_keys(vidx)
    interior = np.zeros(n_spans, bool)
    interior[3 : max(3, n_spans - 3)] = True
    starts = np.searchsorted(span, np.arange(n_spans + 1))
    starts[-1] = len(u)
    src = np.full(n_spans, -1)  # the previous span with the same vertices, if reusable
    if prev is not None:
        p_keys, p_interior, p_starts, p_xy, p_clear = prev
        order = np.argsort(p_keys)
        j = np.minimum(np.searchsorted(p_keys[order], keys), len(order) - 1)
        cand = order[j]
        ok = interior & (p_keys[cand] == keys) & p_interior[cand]
        src[ok] = cand[ok]
    hit = src >= 0
    xy = np.empty((len(u), 2))
    clear = np.empty(len(u))
    fresh = ~hit[span]
    if fresh.any():
        xy[fresh], clear[fresh] = _evaluate_checked(spline, u[fresh], grid, cap, workers)
    if prev is not None and hit.any():
        idx = np.nonzero(~fresh)[0]
        s = span[idx]
        from_idx = p_starts[src[s]] + (idx - starts[s])
        xy[idx] = p_xy[from_idx]
        clear[idx] = p_clear[from_idx]
    return xy, clear, (keys, interior, starts, xy, clear)


def smooth_bspline(
    path,
    grid: GridMap,
    *,
    params: BSplineParams = BSplineParams(),
    units: str = "auto",
    workers: int | None = None,
) -> SmoothResult:
    """Smooth a path with a clearance-keeping cubic B-spline (Eq 8-10), sampled every ``spacing_m``.

    ``path`` is an ``(N, 2)`` array of cells ``[x, y]`` (integer dtype, or ``units="cells"``) or of
    map-frame metres (float dtype, or ``units="m"``). See the module docstring for the guarantee.
    ``workers``: threads for the curve's clearance checks (None = every core, :mod:`core.threads`);
    the result is the same for every value.
    """
    n_workers = resolve_workers(workers)
    if not isinstance(params, BSplineParams):
        raise ValueError(f"params must be a BSplineParams, got {type(params).__name__}")
    if not isinstance(grid, GridMap):
        raise ValueError(f"grid must be a GridMap, got {type(grid).__name__}")
    pts = _as_points_m(path, grid, units)
    res = grid.resolution
    bound = params.bound_m
    check_radius_cells(bound, res, name="BSplineParams.robot_radius_m + margin_m")
    spacing = float(params.spacing_m) if params.spacing_m is not None else 0.5 * res
    if len(pts):
        keep = np.ones(len(pts), bool)
        keep[1:] = np.any(np.diff(pts, axis=0) != 0, axis=1)
        node_of = np.nonzero(keep)[0]  # index in the given path of each distinct node
        pts = pts[keep]
    n = len(pts)
    if n == 0:
        raise ValueError("path is empty")
    if n == 1:
        c = float(grid.clearance_at(pts[0]))
        return SmoothResult(
            points_m=pts.copy(), heading_rad=np.zeros(1), curvature_1pm=np.zeros(1), max_curvature_1pm=0.0,
            max_heading_change_deg=0.0, length_m=0.0, min_clearance_m=c, polyline_min_clearance_m=c,
            bound_m=bound, meets_bound=c >= bound, multiplicity=np.ones(len(keep), np.int64), kept_corners=0,
            iterations=1, control_points_m=pts.copy(),
        )

    # Nodes as control points; fewer than 4 distinct nodes: add edge midpoints (same polyline).
    orig = np.arange(n, dtype=np.float64)  # fractional index: midpoints sit between nodes
    ctrl_nodes = pts
    while len(ctrl_nodes) < 4:
        mids = 0.5 * (ctrl_nodes[:-1] + ctrl_nodes[1:])
        both = np.empty((2 * len(ctrl_nodes) - 1, 2))
        both[0::2], both[1::2] = ctrl_nodes, mids
        o = np.empty(2 * len(orig) - 1)
        o[0::2], o[1::2] = orig, 0.5 * (orig[:-1] + orig[1:])
        ctrl_nodes, orig = both, o
    nv = len(ctrl_nodes)

    # Exact clearance of each polyline edge, capped at the bound (only the part below it matters).
    edge_clear = polyline_clearance_m(grid, ctrl_nodes, cap_m=bound + res)
    poly_min = float(edge_clear.min()) if len(edge_clear) else math.inf
    if poly_min >= bound + res - 1e-12:  # the cap: report the true minimum
        poly_min = float(polyline_clearance_m(grid, ctrl_nodes).min())

    cap = bound + res  # the checks need exact values only below the bound
    mult = np.ones(nv, np.int64)
    mult[0] = mult[-1] = 1  # the clamped knots already pin the ends
    step = float(params.check_step_cells) * res
    iterations = 0
    # An interior span of a uniform cubic B-spline is fixed by its four control points alone (the
    # knots' scale does not matter), so a span whose four control vertices are unchanged since an
    # earlier iteration keeps its samples and their clearance: only the spans around a raised
    # multiplicity are evaluated and checked again.
    prev = None
    while True:
        iterations += 1
        vidx = np.repeat(np.arange(nv), mult)  # control point -> vertex
        ctrl = ctrl_nodes[vidx]
        t = _clamped_uniform_knots(len(ctrl))
        spline = BSpline(t, ctrl, 3, extrapolate=False)
        u, span = _samples_per_span(ctrl, t, step)
        xy, clear, prev = _checked_samples(spline, u, span, vidx, prev, grid, cap, n_workers)
        # Requirement of span i: min(bound, polyline clearance between vertices vidx[i]..vidx[i+3]).
        # (A span's four control points always cover 1 to 3 polyline edges: multiplicity <= 3.)
        lo, hi = vidx[:-3], vidx[3:]
        req = np.full(len(lo), np.inf)
        for k in range(3):
            has = lo + k < hi
            req[has] = np.minimum(req[has], edge_clear[lo[has] + k])
        req = np.minimum(req, bound)
        bad_spans = np.unique(span[clear < req[span] - 1e-9])
        if len(bad_spans) == 0 or iterations >= int(params.max_iterations):
            break
        raised = False
        for i in bad_spans.tolist():
            verts = vidx[i : i + 4]
            inner = [v for v in verts[1:3] if mult[v] < 3]
            cand = inner if inner else [v for v in verts if mult[v] < 3]
            for v in set(cand):
                mult[v] += 1
                raised = True
        if not raised:
            break

    # Output samples: uniform arc length over the dense samples.
    d = np.hypot(*np.diff(xy, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(d)])
    length = float(s[-1])
    want = math.ceil(length / spacing) + 1 if math.isfinite(length / spacing) else math.inf
    if want > MAX_CURVE_SAMPLES:
        raise ValueError(
            f"BSplineParams.spacing_m = {spacing:g} m gives {float(want):.3g} samples along the {length:.4g} m curve, "
            f"more than the cap of {MAX_CURVE_SAMPLES:,}; use a larger spacing_m")
    n_out = max(2, int(want))
    s_out = np.linspace(0.0, length, n_out) if length > 0 else np.zeros(2)
    u_out = np.interp(s_out, s, u)
    u_out[0], u_out[-1] = 0.0, 1.0
    pout = spline(u_out)
    d1 = spline(u_out, nu=1)
    d2 = spline(u_out, nu=2)
    speed = np.hypot(d1[:, 0], d1[:, 1])
    regular = speed > 1e-9 * max(1.0, float(np.median(speed)) if len(speed) else 1.0)
    curv = np.full(len(u_out), np.nan)
    curv[regular] = (d1[regular, 0] * d2[regular, 1] - d1[regular, 1] * d2[regular, 0]) / speed[regular] ** 3
    heading = np.arctan2(d1[:, 1], d1[:, 0])
    chord = np.diff(pout, axis=0)
    chord_h = np.arctan2(chord[:, 1], chord[:, 0]) if len(chord) else np.zeros(0)
    for i in np.nonzero(~regular)[0]:  # zero speed: use the chord after (or before) the sample
        heading[i] = chord_h[min(int(i), len(chord_h) - 1)] if len(chord_h) else 0.0
    dh = np.abs((np.diff(heading) + np.pi) % (2 * np.pi) - np.pi)
    finite = curv[np.isfinite(curv)]

    # Multiplicity per given path node (midpoints added for short paths are not nodes).
    node_mult = np.ones(len(keep), np.int64)
    is_node = orig == np.round(orig)
    node_mult[node_of[orig[is_node].astype(np.int64)]] = mult[is_node]
    turns = np.zeros(nv, bool)
    if nv >= 3:
        e = np.diff(ctrl_nodes, axis=0)
        cross = e[:-1, 0] * e[1:, 1] - e[:-1, 1] * e[1:, 0]
        dot = (e[:-1] * e[1:]).sum(axis=1)
        turns[1:-1] = (np.abs(cross) > 1e-12 * (np.abs(dot) + 1)) | (dot < 0)
    min_clear = float(clear.min())
    if min_clear >= cap - 1e-12:  # everything beyond the cap: measure the true minimum
        min_clear = float(np.min(grid.clearance_at(xy)))
    return SmoothResult(
        points_m=pout,
        heading_rad=heading,
        curvature_1pm=curv,
        max_curvature_1pm=float(np.abs(finite).max()) if len(finite) else 0.0,
        max_heading_change_deg=float(np.degrees(dh.max())) if len(dh) else 0.0,
        length_m=length,
        min_clearance_m=min_clear,
        polyline_min_clearance_m=poly_min,
        bound_m=bound,
        meets_bound=min_clear >= bound - 1e-9,
        multiplicity=node_mult,
        kept_corners=int(np.count_nonzero((mult >= 3) & turns)),
        iterations=iterations,
        control_points_m=ctrl,
    )

