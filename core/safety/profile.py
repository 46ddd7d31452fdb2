"""Safety profiles: how "safe" is measured, in the robot's metres or in the paper's grid cells.

The paper measures safety in grid cells: an *unsafe node* lies within one grid unit of an obstacle
(Sec 3.2.1), a segment is unsafe at "<= 2 grid units" (Sec 2.3.2) and Eq 7 discards moves that pass
within one cell of an obstacle. On the paper's abstract 1-unit grids that is the whole story; on a
real 5 cm SLAM map it means 5-10 cm, while the robot is 0.8 m wide. So spraypath has two profiles:

``robot`` (the default for ``plan``, ``track``, the studio and every export)
    * Every planner searches the **configuration space** of the robot's disc
      (:class:`~core.robot.RobotParams` ``radius_m``): a cell is traversable only if the exact
      distance from its centre to the nearest obstacle cell's *square* is at least the radius
      (plus the sub-millimetre to centimetre allowance of
      :func:`core.clearance.footprint_radius_cells` that makes every legal move between two such
      cells keep the radius too, so the cell polyline keeps it, not only its nodes).
    * A node is **unsafe** when that clearance is below ``radius_m + margin_m`` [m]; the
      unsafe-segment threshold (Sec 2.3.2) is the same bound, so Q-learning re-plans exactly the
      stretches closer than the bound, measuring the real map's exact clearance.
    * The B-spline keeps ``radius_m + margin_m`` wherever the cell polyline does and never comes
      closer than the polyline elsewhere (:mod:`core.safety.bspline`), hence never closer than the
      radius: the footprint swept along the smoothed curve touches no obstacle.

``paper`` (the default for ``experiment table4|table5``: the reproduction)
    * Planners search the grid itself; unsafe nodes and segments use the paper's cell
      definitions on the centre-to-centre clearance (:data:`core.results.UNSAFE_CLEARANCE_CELLS`,
      :data:`core.safety.segments.DEFAULT_SEGMENT_THRESHOLD_CELLS`).

Both profiles read unknown cells as obstacles unless ``unknown="free"``.

:func:`safety_model` derives, once per map and robot, what every stage measures with (a
:class:`SafetyModel`); :func:`plan_with_profile` runs one planner in a profile; the pipeline
(:func:`core.safety.pipeline.run_pipeline`) uses the same model in every stage.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numba import njit
from scipy import ndimage

from ..clearance import footprint_radius_cells
from ..clearance.squares import check_radius_cells
from ..errors import blocked_error
from ..grid import Cell, GridMap
from ..params import param, validate_params
from ..results import UNSAFE_CLEARANCE_CELLS, PlanMetrics, PlanResult, path_metrics
from ..robot import RobotParams
from .segments import DEFAULT_SEGMENT_THRESHOLD_CELLS

__all__ = [
    "SAFETY_PROFILES",
    "UNKNOWN_POLICIES",
    "SafetyParams",
    "SafetyModel",
    "safety_model",
    "plan_with_profile",
    "no_footprint_path_reason",
    "default_endpoints",
]

SAFETY_PROFILES = ("robot", "paper")
"""The named safety profiles (see the module doc)."""

UNKNOWN_POLICIES = ("obstacle", "free")
"""How planning reads unknown cells."""


@dataclass(frozen=True)
class SafetyParams:
    """Which safety profile the stages measure with, and how unknown space is read."""

    profile: str = param(
        "robot", choices=SAFETY_PROFILES,
        doc="""``"robot"`` (metres, the robot's footprint; default) or ``"paper"`` (the paper's grid-cell
        definitions, for reproducing Tables 4-5). See :mod:`core.safety.profile`.""")
    unknown: str = param(
        "obstacle", choices=UNKNOWN_POLICIES,
        doc="""How unknown (unmapped) cells are planned: ``"obstacle"`` (default, safe) or ``"free"``.""")

    def __post_init__(self) -> None:
        validate_params(self)


@dataclass(frozen=True, eq=False)
class SafetyModel:
    """What the stages measure safety with, for one map, robot and profile (derived, read-only)."""

    profile: str
    """``"robot"`` or ``"paper"``."""
    robot: RobotParams
    """The robot (its ``radius_m``/``margin_m`` matter in the robot profile only)."""
    map_grid: GridMap
    """The map with unknown cells resolved: the real obstacles clearance is measured to."""
    search_grid: GridMap
    """The grid planners and Q-learning move on: :attr:`map_grid` itself (paper) or its
    configuration space (robot: obstacle = cell the footprint cannot occupy)."""
    clearance_cells: np.ndarray
    """``[H, W]`` clearance [cells] the unsafe tests read: exact centre-to-square (robot) or the
    paper's centre-to-centre EDT."""
    node_threshold_cells: float
    """A path node is unsafe at clearance below (robot) / at or below (paper) this [cells]."""
    segment_threshold_cells: float
    """The unsafe-segment threshold of Sec 2.3.2 [cells] (robot: the same as the node's)."""
    strict: bool
    """True: unsafe at ``clearance < threshold`` (robot); False: at ``<= threshold`` (paper)."""
    footprint_cells: float
    """Clearance [cells] a cell needs to be traversable (robot), 0 in the paper profile."""
    unknown: str = "obstacle"
    """How unknown cells were read (:data:`UNKNOWN_POLICIES`)."""

    @property
    def bound_m(self) -> float:
        """The clearance [m] a safe node keeps: ``radius + margin`` (robot); the node threshold in
        metres (paper)."""
        if self.profile == "robot":
            return self.robot.bound_m
        return self.node_threshold_cells * self.map_grid.resolution

    def unsafe_mask(self, cells: np.ndarray, *, threshold_cells: float | None = None) -> np.ndarray:
        """``(N,)`` bool: which ``(N, 2)`` cells are unsafe nodes (or unsafe at ``threshold_cells``)."""
        p = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
        t = self.node_threshold_cells if threshold_cells is None else float(threshold_cells)
        c = self.clearance_cells[p[:, 1], p[:, 0]]
        return c < t - 1e-9 if self.strict else c <= t + 1e-9

    def count_unsafe(self, cells: np.ndarray) -> int:
        """Number of unsafe nodes among ``cells``."""
        return int(np.count_nonzero(self.unsafe_mask(cells)))

    def min_clearance_m(self, cells: np.ndarray) -> float:
        """Exact smallest distance [m] from the cells' centres to an obstacle square (inf if none)."""
        p = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
        if len(p) == 0:
            return math.inf
        return float(self.map_grid.square_clearance_m[p[:, 1], p[:, 0]].min())

    def check_endpoint(self, cell, *, name: str, grid: GridMap | None = None) -> Cell:
        """Validate a start/goal cell: on the map, free, known (unless unknown is read as free) and,
        in the robot profile, with room for the footprint. Raises the named
        :class:`~core.errors.PlanningError` with the cell, its map-frame metres and the numbers."""
        g = self.map_grid if grid is None else grid
        c = g.check_free_cell(cell, name=name)
        if self.profile == "robot" and self.map_grid.square_clearance_m[c[1], c[0]] < self.robot.radius_m - 1e-9:
            have = float(self.map_grid.square_clearance_m[c[1], c[0]])
            need = self.robot.radius_m
            wx, wy = self.map_grid.to_map_frame(self.map_grid.cell_to_grid_m(c))
            raise blocked_error(name, footprint=True)(
                f"{name} {c} at ({wx:.2f}, {wy:.2f}) m is {have:.2f} m from a wall; the robot needs "
                f"{need:.2f} m (robot.radius_m = {self.robot.radius_m:.2f}; --robot-radius on the command line)"
            )
        return c

    def search_grid_for(self, start: Cell, goal: Cell) -> GridMap:
        """:attr:`search_grid`, with ``start`` and ``goal`` admitted when the disc fits there
        (clearance >= radius) although they miss the configuration space's move allowance
        (:func:`core.clearance.footprint_radius_cells`; only below half a cell of radius does that
        allowance exceed the radius). Cached per pair."""
        occ = self.search_grid.occupancy
        blocked = [c for c in (start, goal) if occ[c[1], c[0]]]
        if not blocked:
            return self.search_grid
        cache = self.__dict__.setdefault("_endpoint_grids", {})
        key = (tuple(start), tuple(goal))
        if key not in cache:
            o = occ.copy()
            for x, y in blocked:
                o[y, x] = False
            if len(cache) > 4:
                cache.clear()
            cache[key] = self.search_grid.with_occupancy(o)
        return cache[key]

    def describe(self) -> dict:
        """Plain-JSON summary for results: profile, robot footprint and the thresholds in metres."""
        res = self.map_grid.resolution
        return {
            "profile": self.profile,
            "unknown": self.unknown,
            "unsafe_rule": "clearance < threshold" if self.strict else "clearance <= threshold",
            "clearance": "centre to obstacle square (exact)" if self.profile == "robot" else "centre to centre",
            "unsafe_threshold_m": self.node_threshold_cells * res,
            "segment_threshold_m": self.segment_threshold_cells * res,
            "footprint_clearance_m": self.footprint_cells * res,
        }


def safety_model(
    grid: GridMap,
    *,
    safety: SafetyParams = SafetyParams(),
    robot: RobotParams = RobotParams(),
    segment_threshold_cells: float = DEFAULT_SEGMENT_THRESHOLD_CELLS,
) -> SafetyModel:
    """Derive the :class:`SafetyModel` for ``grid`` (cached per grid, profile, unknown policy and
    footprint, so repeated plans on one map pay for the fields once; grids are immutable, so the
    cache can never go stale). ``segment_threshold_cells`` is the paper profile's Sec 2.3.2 value."""
    if not isinstance(grid, GridMap):
        raise ValueError(f"grid must be a core.GridMap, got {type(grid).__name__}")
    if not isinstance(safety, SafetyParams):
        raise ValueError(f"safety must be a SafetyParams, got {type(safety).__name__}")
    if not isinstance(robot, RobotParams):
        raise ValueError(f"robot must be a RobotParams, got {type(robot).__name__}")
    key = (safety.profile, safety.unknown, float(segment_threshold_cells),
           robot.radius_m if safety.profile == "robot" else None, robot.margin_m if safety.profile == "robot" else None)
    cache = grid.__dict__.setdefault("_safety_models", {})
    if key in cache:
        m = cache[key]
        return m if m.robot == robot else replace(m, robot=robot)
    base = grid.resolve_unknown(safety.unknown)
    if safety.profile == "paper":
        model = SafetyModel(
            profile="paper", robot=robot, map_grid=base, search_grid=base, clearance_cells=base.clearance_cells,
            node_threshold_cells=UNSAFE_CLEARANCE_CELLS, segment_threshold_cells=float(segment_threshold_cells),
            strict=False, footprint_cells=0.0, unknown=safety.unknown,
        )
    else:
        # radius + margin in cells bounds every clearance scan of the plan: refuse it up front
        check_radius_cells(robot.bound_m, base.resolution, name="the robot's radius + margin")
        free = base.footprint_free(robot.radius_m)
        cspace = GridMap(~free, resolution=base.resolution, origin=base.origin, name=base.name, meta=base.meta,
                         yaw_rad=base.yaw_rad)
        b = robot.bound_m / base.resolution
        model = SafetyModel(
            profile="robot", robot=robot, map_grid=base, search_grid=cspace,
            clearance_cells=base.square_clearance_cells, node_threshold_cells=b, segment_threshold_cells=b,
            strict=True, footprint_cells=footprint_radius_cells(robot.radius_m, base.resolution),
            unknown=safety.unknown,
        )
    if len(cache) > 8:
        cache.clear()
    cache[key] = model
    return model


def _bottleneck_clearance_cells(field: np.ndarray, start: Cell, goal: Cell) -> float:
    """Largest ``t`` such that start and goal are joined through cells with ``field >= t`` (4-connected,
    which joins the same cells as 8-connected moves without corner cutting); 0 if not even the
    free cells join them."""
    vals = np.unique(field[np.isfinite(field) & (field > 0)])
    vals = np.concatenate([vals, [np.inf]]) if np.isinf(field).any() else vals
    lo, hi = 0, len(vals) - 1
    best = 0.0

    def joined(t: float) -> bool:
        lab, _ = ndimage.label(field >= t)
        a, b = lab[start[1], start[0]], lab[goal[1], goal[0]]
        return bool(a) and a == b

    while lo <= hi:
        mid = (lo + hi) // 2
        if joined(float(vals[mid])):
            best = float(vals[mid])
            lo = mid + 1
        else:
            hi = mid - 1
    return best


def _gap_width_cells(occ: np.ndarray, cell, t: float) -> float | None:
    """Width [cells] of the gap at ``cell``, whose clearance to the nearest obstacle square is
    ``t``: ``t`` plus the exact centre-to-square distance to the nearest obstacle square on the
    other side (in the half-plane facing away from the nearest one), looked for within
    ``2 t + 2`` cells. None when there is none there: the cell passes one obstacle, not a gap."""
    h, w = occ.shape
    x, y = int(cell[0]), int(cell[1])
    k = int(math.ceil(2.0 * t + 2.0))
    y0, x0 = max(0, y - k), max(0, x - k)
    ys, xs = np.nonzero(occ[y0: y + k + 1, x0: x + k + 1])
    if len(xs) == 0:
        return None
    xs, ys = xs + x0, ys + y0
    qx = np.clip(x, xs - 0.5, xs + 0.5)  # nearest point of each square to the centre
    qy = np.clip(y, ys - 0.5, ys + 0.5)
    d = np.hypot(x - qx, y - qy)
    j = int(np.argmin(d))
    if d[j] <= 0:
        return 0.0
    ux, uy = (qx[j] - x) / d[j], (qy[j] - y) / d[j]  # towards the nearest square
    other = (qx - x) * ux + (qy - y) * uy < -1e-9
    if not other.any():
        return None
    return float(d[j] + d[other].min())


def _have_need(have_m: float, need_m: float) -> tuple[str, str]:
    """``have`` and ``need`` [m] as text that never reads as equal: "0.50 m" and "more than
    0.50 m" when the need is the clearance itself plus a hair (a radius under half a cell), else
    with as many decimals (2 to 4) as tell them apart."""
    if 0.0 <= need_m - have_m <= 1e-6 * max(1.0, need_m):
        return f"{have_m:.2f} m", f"more than {have_m:.2f} m"
    for d in (2, 3, 4):
        a, b = f"{have_m:.{d}f}", f"{need_m:.{d}f}"
        if a != b:
            return f"{a} m", f"{b} m"
    return f"{have_m:.4f} m", f"{need_m:.4f} m"


def no_footprint_path_reason(model: SafetyModel, start: Cell, goal: Cell) -> str | None:
    """Why the robot profile found no path: the numbers a user needs (robot radius, the widest
    route's narrowest gap and where it is), or that not even a point robot gets through. None when
    the footprint does fit through (then the planner itself is to blame).

    A start or goal the disc fits on but cannot move off (its clearance is under what every move
    needs, :func:`core.clearance.footprint_radius_cells`) is named as such: "the start (x, y) m is
    0.50 m from an obstacle; the robot needs more than 0.50 m". A gap is measured across, from the
    obstacle nearest its narrowest cell to the nearest one on the other side. On a map that stores
    no scale (``meta["resolution_assumed"]``) the message says 1 m/cell (or what was used) was assumed."""
    g = model.map_grid
    field = g.square_clearance_cells
    r = model.robot.radius_m
    res = g.resolution
    need_cells = model.footprint_cells
    t = _bottleneck_clearance_cells(field, start, goal)
    if t >= need_cells - 1e-12:
        return None
    scale = (f" (the map stores no scale: {res:g} m/cell was assumed)" if g.meta.get("resolution_assumed") else "")
    if t <= 0.0:
        return (f"no path for a robot of radius {r:.2f} m, and none for a point robot either: start and goal "
                f"lie in separate free regions{scale}")
    # Where is the bottleneck? Plan through the cells that keep t and take its narrowest node.
    from ..planners import AStarParams, plan

    wide = GridMap(field < t, resolution=g.resolution, origin=g.origin, yaw_rad=g.yaw_rad)
    pr = plan(wide, start, goal, planner="traditional", params=AStarParams(corner_cutting=False))
    ends = [(name, c) for name, c in (("start", start), ("goal", goal))
            if field[c[1], c[0]] < need_cells - 1e-12]
    parts = []
    for name, c in ends:  # an endpoint the disc fits on but cannot leave: say so, there
        have, need = _have_need(float(field[c[1], c[0]]) * res, need_cells * res)
        wx, wy = g.to_map_frame(g.cell_to_grid_m(c))
        parts.append(f"the {name} ({wx:.2f}, {wy:.2f}) m is {have} from an obstacle; the robot needs {need}")
    gap = ""
    if pr.success and len(pr.path_cells):
        inner = pr.path_cells[1:-1] if len(pr.path_cells) > 2 else pr.path_cells[:0]
        along = field[inner[:, 1], inner[:, 0]] if len(inner) else np.zeros(0)
        if len(along) and (not ends or float(along.min()) < need_cells - 1e-12):
            k = int(np.argmin(along))
            tk = float(along[k])
            wx, wy = g.to_map_frame(g.cell_to_grid_m(inner[k]))
            have, need = _have_need(tk * res, need_cells * res)
            width = _gap_width_cells(g.occupancy, inner[k], tk)
            where = (f"narrows to a {width * res:.2f} m gap at ({wx:.2f}, {wy:.2f}) m" if width is not None
                     else f"passes {have} from an obstacle at ({wx:.2f}, {wy:.2f}) m")
            gap = f"the widest route {'from it ' if ends else ''}{where} (clearance {have}, the robot needs {need})"
    elif not ends:
        have, need = _have_need(t * res, need_cells * res)
        gap = f"the widest route keeps only {have} of clearance (the robot needs {need})"
    if ends:
        body = "; ".join(parts) + (f", and {gap}" if gap else "")
        return f"no path for a robot of radius {r:.2f} m: {body}{scale}; a smaller robot.radius_m (--robot-radius) may pass"
    return f"no path for a robot of radius {r:.2f} m; a point robot would pass, but {gap}{scale}; a smaller robot.radius_m (--robot-radius) may pass"


def plan_with_profile(
    grid: GridMap,
    start,
    goal,
    *,
    planner: str = "adaptive",
    params=None,
    safety: SafetyParams = SafetyParams(),
    robot: RobotParams = RobotParams(),
) -> PlanResult:
    """Run the planner named ``planner`` (:data:`core.planners.PLANNERS`) in a safety profile.

    Robot profile: the planner searches the configuration space (:attr:`SafetyModel.search_grid`);
    a start or goal the footprint cannot occupy raises :class:`~core.errors.FootprintBlocked`, and
    a failed search says whether a point robot would have passed and where the gap is. The result's
    metrics are measured on the real map (:attr:`SafetyModel.map_grid`): ``min_clearance_m`` exact
    to the obstacle squares, ``unsafe_nodes`` by the profile's rule.
    """
    from ..planners import plan

    model = safety_model(grid, safety=safety, robot=robot)
    s = model.check_endpoint(start, name="start", grid=grid if safety.unknown == "obstacle" else model.map_grid)
    g = model.check_endpoint(goal, name="goal", grid=grid if safety.unknown == "obstacle" else model.map_grid)
    search = model.search_grid_for(s, g)
    pr = plan(search, s, g, planner=planner, params=params, measure_on=measure_grid(model, search))
    return reprofile(pr, model, measured=True)


def measure_grid(model: SafetyModel, search: GridMap) -> GridMap | None:
    """What to pass the planners as ``measure_on`` when they search ``search`` (from
    :meth:`SafetyModel.search_grid_for`): the real map when that is another grid (robot: the
    configuration space), else None (it is the map)."""
    return None if search is model.map_grid else model.map_grid


def reprofile(pr: PlanResult, model: SafetyModel, *, measured: bool = False) -> PlanResult:
    """``pr`` (planned on ``model.search_grid``) with metrics on the real map and, in the robot
    profile, a failure reason that gives the footprint's numbers. ``measured``: ``pr.metrics``
    were already measured on ``model.map_grid`` (the planner ran with ``measure_on=``
    :func:`measure_grid`), so only the profile's own rules are applied to them."""
    metrics = profile_metrics(model, pr.path_cells, expanded=pr.metrics.expanded, time_s=pr.metrics.time_s,
                              base=pr.metrics if measured else None)
    reason = pr.reason
    if not pr.success and model.profile == "robot":
        reason = no_footprint_path_reason(model, pr.start, pr.goal) or pr.reason
    return replace(pr, metrics=metrics, reason=reason)


def profile_metrics(model: SafetyModel, cells: np.ndarray, *, expanded: int = 0, time_s: float = 0.0,
                    base: PlanMetrics | None = None):
    """:func:`core.results.path_metrics` on the real map, with ``unsafe_nodes`` by the profile's
    rule and ``min_clearance_m`` the exact centre-to-square clearance. ``base``: those metrics of
    ``cells`` already measured on ``model.map_grid`` (not measured again)."""
    m = path_metrics(model.map_grid, cells, expanded=expanded, time_s=time_s) if base is None else base
    p = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    if len(p) == 0:
        return m
    return replace(m, unsafe_nodes=model.count_unsafe(p), min_clearance_m=model.min_clearance_m(p))


@njit(cache=True)
def _bfs4(free, sy, sx):
    """4-connected BFS distances [steps] over ``free`` from (sx, sy); -1 where unreached."""
    h, w = free.shape
    dist = np.full((h, w), -1, np.int64)
    qy = np.empty(h * w, np.int64)
    qx = np.empty(h * w, np.int64)
    head, tail = 0, 0
    dist[sy, sx] = 0
    qy[tail] = sy
    qx[tail] = sx
    tail += 1
    while head < tail:
        y, x = qy[head], qx[head]
        head += 1
        d = dist[y, x] + 1
        for k in range(4):
            ny = y + (1 if k == 0 else -1 if k == 1 else 0)
            nx = x + (1 if k == 2 else -1 if k == 3 else 0)
            if 0 <= ny < h and 0 <= nx < w and free[ny, nx] and dist[ny, nx] < 0:
                dist[ny, nx] = d
                qy[tail] = ny
                qx[tail] = nx
                tail += 1
    return dist


def default_endpoints(grid: GridMap, *, robot: RobotParams = RobotParams(),
                      safety: SafetyParams = SafetyParams()) -> tuple[Cell, Cell]:
    """A start and a goal for a map that has none of its own: two cells of the largest known-free
    region the robot's footprint fits (configuration space; unknown space is never used), away
    from the image border, far apart *along the free space*: the ends of a long geodesic found by
    a double BFS sweep, each moved to the roomiest cell within 5% of the geodesic length of its
    end. Raises :class:`~core.errors.PlanningError` when the footprint fits nowhere."""
    from ..errors import PlanningError

    model = safety_model(grid, safety=SafetyParams(profile="robot", unknown="obstacle"), robot=robot)
    free = ~model.search_grid.occupancy
    border = max(1, int(math.ceil(model.robot.bound_m / grid.resolution)))
    if free.shape[0] > 2 * border and free.shape[1] > 2 * border:
        free = free.copy()
        free[:border, :] = False
        free[-border:, :] = False
        free[:, :border] = False
        free[:, -border:] = False
    lab, n = ndimage.label(free)
    if n == 0:
        raise PlanningError(f"no cell of the map has room for a robot of radius {robot.radius_m:.2f} m "
                            "(robot.radius_m, --robot-radius); give a start and a goal")
    sizes = np.bincount(lab.ravel())[1:]
    region = lab == (int(np.argmax(sizes)) + 1)
    ys, xs = np.nonzero(region)
    clear = grid.square_clearance_cells
    k = int(np.argmax(clear[ys, xs]))
    d0 = _bfs4(region, int(ys[k]), int(xs[k]))
    b = np.unravel_index(int(np.argmax(d0)), d0.shape)
    db = _bfs4(region, int(b[0]), int(b[1]))
    c = np.unravel_index(int(np.argmax(db)), db.shape)
    dc = _bfs4(region, int(c[0]), int(c[1]))
    span = int(db[c])

    def roomiest(dist: np.ndarray) -> Cell:
        near = (dist >= 0) & (dist <= max(1, span // 20))
        yy, xx = np.nonzero(near)
        j = int(np.argmax(clear[yy, xx]))
        return (int(xx[j]), int(yy[j]))

    return roomiest(db), roomiest(dc)
