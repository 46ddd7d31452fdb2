"""Planning and measuring a robot with a rectangular footprint, in the ``robot`` safety profile.

A :class:`~core.robot.RobotParams` with ``length_m`` and ``width_m`` is an oriented polygon
(:attr:`RobotParams.footprint`), so its safety is a property of poses ``(x, y, heading)``, not of
cells: :func:`plan_oriented` plans with the heading-aware lattice (:mod:`core.planners.lattice`)
on the map with unknown cells resolved, then measures what it found independently of the
lattice's masks, with the exact polygon clearance (:mod:`core.clearance.polygon`):

* ``clearance_m``: the exact distance from the footprint at each pose of the path to the nearest
  obstacle square (``min_clearance_m`` its minimum, exact);
* ``unsafe``: the poses whose footprint keeps less than the robot's ``margin_m`` (the robot
  profile's rule, with the polygon's clearance instead of the disc's ``radius_m + margin_m``);
* ``footprint_clear``: every motion between two poses (position and heading interpolated linearly)
  is proven clear: at samples at most the lattice's sweep step apart in body-point displacement the
  exact clearance exceeds half that step, so nothing in between can touch an obstacle.

What "unsafe" and the thresholds mean for the disc (``radius_m``, the cell-centre clearance) does
not apply here; the :class:`~core.safety.profile.SafetyModel` kept beside the plan is the one of the
footprint's inscribed disc (the resolved map, its clearance fields).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass

import numpy as np

from ..clearance.polygon import motion_clearance_m, poses_clearance_m
from ..errors import PlanningError, blocked_error
from ..grid import Cell, GridMap
from ..planners.lattice import LatticeParams, LatticeResult, _row_sums, border_field, headings_clear, lattice_tables
from ..planners.lattice import plan_lattice
from ..results import PlanResult, SearchTrace
from ..robot import RobotParams
from .bspline import BSplineParams, SmoothResult, smooth_bspline
from ._qparams import QLearningParams
from .qlearning_oriented import OrientedRepair, repair_oriented
from .profile import SafetyModel, SafetyParams, default_endpoints, safety_model

__all__ = ["OrientedPlan", "plan_oriented", "disc_model", "check_footprint_endpoint", "footprint_endpoints",
           "footprint_headings", "PIPELINE_NOTE", "REPAIR_NOTE", "SMOOTH_KEPT", "SMOOTH_DROPPED"]

PIPELINE_NOTE = ("with a rectangular footprint the pipeline starts from the heading-aware lattice path (instead of "
                 "adaptive A*)")
"""What a pipeline plan for a rectangular footprint says about its stages."""
REPAIR_NOTE = ("the Q-learning repair re-plans the poses where the rectangle keeps less than the margin, over "
               "(cell, heading) states with the lattice's moves and turns in place: {n} segment(s), {a} route(s) "
               "accepted, {left} unsafe pose(s) left")
"""What a pipeline plan for a rectangular footprint says about its Q-learning repair."""
SMOOTH_KEPT = ("the B-spline curve is kept: the rectangle heading along its tangent touches no obstacle (exact "
               "check) and comes no closer to one than the lattice path does (or keeps the margin)")
SMOOTH_DROPPED = "the B-spline curve is not kept ({why}): the robot follows the lattice path"


def _inscribed_disc(robot: RobotParams) -> RobotParams:
    fp = robot.footprint
    if fp is None:
        return robot
    return dataclasses.replace(robot, length_m=None, width_m=None, offset_m=0.0, radius_m=fp.inscribed_radius_m)


def disc_model(grid: GridMap, *, robot: RobotParams, safety: SafetyParams) -> SafetyModel:
    """The :class:`SafetyModel` of the footprint's inscribed disc (the map with unknown cells
    resolved and its clearance fields). ValueError for the ``paper`` profile, which measures grid
    cells and has no footprint."""
    if robot.footprint is None:
        raise ValueError("disc_model is for a robot with a rectangular footprint (length_m and width_m)")
    if safety.profile != "robot":
        raise ValueError(f"a rectangular footprint ({robot.describe_footprint()}) is planned in the robot safety "
                         "profile; the paper profile measures grid cells (use --safety robot)")
    return safety_model(grid, safety=safety, robot=_inscribed_disc(robot))


def footprint_headings(grid: GridMap, robot: RobotParams, cell: Cell, *, params: LatticeParams = LatticeParams()
                       ) -> np.ndarray:
    """``(bins,)`` bool: at which heading bins the footprint centred on ``cell`` (its rotation
    centre on the cell centre) meets no obstacle square of ``grid`` (off-map cells count)."""
    fp = robot.footprint
    if fp is None:
        raise ValueError("footprint_headings needs a rectangular footprint")
    tab = lattice_tables(fp, grid.resolution, bins=params.heading_bins, margin_m=robot.margin_m,
                         step_cells=params.sweep_step_cells)
    sums = _row_sums(grid, tab.pad)
    return headings_clear(sums, tab.pad, tab.state_spans, tab.state_off, tab.bins, int(cell[0]), int(cell[1]))


def check_footprint_endpoint(model: SafetyModel, robot: RobotParams, cell, *, name: str, grid: GridMap | None = None,
                             params: LatticeParams = LatticeParams()) -> Cell:
    """Validate a start/goal for a rectangular footprint: on the map, free, known (unless unknown
    is read as free) and room for the polygon at some heading bin. Raises the named
    :class:`~core.errors.PlanningError` with the cell, its map-frame metres and the numbers."""
    g = model.map_grid if grid is None else grid
    c = g.check_free_cell(cell, name=name)
    if not footprint_headings(model.map_grid, robot, c, params=params).any():
        wall = float(border_field(model.map_grid)[c[1], c[0]]) * model.map_grid.resolution
        wx, wy = model.map_grid.to_map_frame(model.map_grid.cell_to_grid_m(c))
        raise blocked_error(name, footprint=True)(
            f"{name} {c} at ({wx:.2f}, {wy:.2f}) m: the {robot.describe_footprint()} fits there at no heading "
            f"(the nearest wall is {wall:.2f} m from its rotation centre; it needs {robot.inscribed_radius_m:.2f} m "
            f"across and {robot.circumscribed_radius_m:.2f} m to turn in place; --robot-length/--robot-width)")
    return c


def footprint_endpoints(grid: GridMap, *, robot: RobotParams, safety: SafetyParams = SafetyParams(),
                        params: LatticeParams = LatticeParams()) -> tuple[Cell, Cell]:
    """:func:`core.safety.profile.default_endpoints` for a rectangular footprint: the ends of a long
    route through the largest region its inscribed disc fits, each moved to the nearest cell (within
    four circumscribed radii) where it can turn in place, else the nearest where the polygon fits
    at some heading; PlanningError (one line) when there is none, or both ends are one cell."""
    s, g = default_endpoints(grid, robot=_inscribed_disc(robot), safety=safety)
    base = grid.resolve_unknown("obstacle")
    reach = max(2, int(math.ceil(4.0 * robot.circumscribed_radius_m / base.resolution)))
    field = border_field(base)
    r_in = robot.inscribed_radius_m / base.resolution
    r_circ = robot.circumscribed_radius_m / base.resolution
    h, w = base.shape
    out = []
    for name, (cx, cy) in (("start", s), ("goal", g)):
        ys, xs = np.mgrid[max(0, cy - reach):min(h, cy + reach + 1), max(0, cx - reach):min(w, cx + reach + 1)]
        ok = field[ys, xs] >= r_in - 1e-9
        xs, ys = xs[ok], ys[ok]
        # nearest first among the cells where it can turn in place (the circumscribed disc clear of
        # walls and of the map edge), then among the others
        f = field[ys, xs]
        order = np.lexsort((-f, (xs - cx) ** 2 + (ys - cy) ** 2, f <= r_circ))
        found = None
        for i in order[:4000]:
            c = (int(xs[i]), int(ys[i]))
            if footprint_headings(base, robot, c, params=params).any():
                found = c
                break
        if found is None:
            raise PlanningError(f"the {robot.describe_footprint()} fits at no heading near the {name} chosen for this "
                                "map (an end of its longest route); give --start and --goal")
        out.append(found)
    if out[0] == out[1]:
        raise PlanningError(f"the {robot.describe_footprint()} fits only around one place of this map's largest "
                            "free region; give --start and --goal")
    return out[0], out[1]


@dataclass(frozen=True, eq=False)
class OrientedPlan:
    """A heading-aware plan and its figures, measured with the exact polygon clearance."""

    lattice: LatticeResult
    """The lattice search's own result (poses as cells and heading bins, the trace)."""
    result: PlanResult
    """The cell path (in-place turns' repeats removed) as a :class:`PlanResult`: metrics on the real
    map, ``min_clearance_m`` the polygon's and ``unsafe_nodes`` the unsafe poses."""
    model: SafetyModel
    """The inscribed disc's model (the resolved map the figures are measured on)."""
    robot: RobotParams
    poses_m: np.ndarray
    """``(M, 3)`` ``[x_m, y_m, yaw_rad]`` of every pose the robot follows, grid frame: the kept
    B-spline curve's samples with the tangent heading, else the lattice's poses (in-place turns
    included)."""
    clearance_m: np.ndarray
    """``(M,)`` exact clearance [m] of the footprint at each pose, capped at ``margin_m`` + 2 cells."""
    min_clearance_m: float
    """The smallest clearance [m] of the footprint over the poses, exact (inf without a path)."""
    unsafe: np.ndarray
    """``(M,)`` bool: the footprint keeps less than ``margin_m`` there."""
    footprint_clear: bool
    """Every motion between consecutive poses is proven to touch no obstacle square."""
    motion_samples: int
    """How many poses the motion check measured."""
    notes: tuple[str, ...] = ()
    smooth: SmoothResult | None = None
    """The B-spline curve the robot follows (the pipeline, when the polygon along it checks out)."""
    lattice_min_clearance_m: float = math.inf
    """The smallest exact clearance [m] of the footprint over the lattice's own poses."""
    lattice_unsafe: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0, bool))
    """``(len(lattice.cells),)`` bool: the lattice's poses closer than the margin."""
    smooth_time_s: float = 0.0
    """Wall time [s] of the B-spline and its check (0 without one)."""
    repair: OrientedRepair | None = None
    """The Q-learning repair of the lattice path's unsafe poses (the pipeline with ``+q``)."""
    path_min_clearance_m: float = math.inf
    """The smallest exact clearance [m] of the footprint over the poses of the (repaired) lattice
    path, the cell path of :attr:`result` with its headings (the lattice's own without a repair)."""
    path_unsafe: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0, bool))
    """``(len(path_cells),)`` bool: the (repaired) lattice path's poses closer than the margin."""
    path_cells: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 2), np.int64))
    """``(M, 2)`` the (repaired) lattice path's rotation-centre cells, repeated where it turns in place."""
    path_bins: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0, np.int64))
    """``(M,)`` its heading bins."""

    @property
    def success(self) -> bool:
        return self.lattice.success


def _exact_min(grid: GridMap, robot: RobotParams, poses: np.ndarray, capped: np.ndarray, cap: float) -> float:
    """The exact smallest clearance over ``poses`` given their clearance capped at ``cap``: the
    capped minimum when below the cap, else branch and bound on the poses ordered by the lower
    bound ``field - R`` of their clearance."""
    if len(poses) == 0:
        return math.inf
    m = float(capped.min())
    if m < cap - 1e-12:
        return m
    fp = robot.footprint
    assert fp is not None
    r = fp.circumscribed_radius_m
    cells = grid.world_to_cell(poses[:, :2])
    h, w = grid.shape
    cx, cy = np.clip(cells[:, 0], 0, w - 1), np.clip(cells[:, 1], 0, h - 1)
    lower = grid.square_clearance_m[cy, cx] - r - grid.resolution
    best = math.inf
    for i in np.argsort(lower):
        if lower[i] >= best:
            break
        best = min(best, float(poses_clearance_m(grid, fp, poses[i:i + 1])[0]))
    return best


@dataclass(frozen=True)
class _Measured:
    clearance: np.ndarray
    minimum: float
    unsafe: np.ndarray
    clear: bool
    samples: int


def _measure(grid: GridMap, robot: RobotParams, poses: np.ndarray, step: float) -> _Measured:
    """The exact figures of the footprint along ``poses`` (grid frame): clearance at each (capped
    a little above the margin), its exact minimum, the unsafe poses and the motion check."""
    fp = robot.footprint
    assert fp is not None
    cap = robot.margin_m + 2.0 * grid.resolution  # enough to tell unsafe poses; the minimum is made exact below
    clear = poses_clearance_m(grid, fp, poses, cap_m=cap)
    lows, n = motion_clearance_m(grid, fp, poses, step_m=step, cap_m=step)
    ok = bool(len(lows) == 0 or float(lows.min()) > 0.0) and bool(np.all(clear > 0.0))
    return _Measured(clear, _exact_min(grid, robot, poses, clear, cap), clear < robot.margin_m - 1e-9, ok, int(n))


def plan_oriented(grid: GridMap, start, goal, *, robot: RobotParams, safety: SafetyParams = SafetyParams(),
                  params: LatticeParams = LatticeParams(), notes: tuple[str, ...] = (),
                  smooth: BSplineParams | None = None, repair: QLearningParams | None = None,
                  start_yaw_rad: float | None = None) -> OrientedPlan:
    """Plan ``start`` -> ``goal`` (cells) for the rectangular footprint of ``robot`` and measure it
    (see the module doc). With ``repair`` (the pipeline's Q-learning, Eq 11-15), the lattice path's
    unsafe poses are re-planned over (cell, heading) states (:mod:`core.safety.qlearning_oriented`).
    With ``smooth`` (the pipeline's B-spline), the (repaired) path is smoothed
    (:func:`core.safety.bspline.smooth_bspline`, keeping the inscribed disc's radius + margin) and
    the curve kept only when the rectangle heading along its tangent is proven clear along all of
    it and keeps at least ``min(margin, the path's clearance)``; a path with turns in place stays
    the lattice path (its turns in place stay such). With ``start_yaw_rad`` (grid frame [rad]: a
    robot re-planning from where it stands) the search starts at the two heading bins either side of
    it (the one nearest when it is on a bin), so the path begins the way the body points (turning in
    place only where the lattice finds room); at every clear bin when neither fits there. Raises the named
    :class:`~core.errors.PlanningError` for a start or goal where the footprint fits at no heading;
    no path is a failed plan with its reason."""
    fp = robot.footprint
    if fp is None:
        raise ValueError("plan_oriented needs a robot with a rectangular footprint (length_m and width_m)")
    model = disc_model(grid, robot=robot, safety=safety)
    on = grid if safety.unknown == "obstacle" else model.map_grid
    s = check_footprint_endpoint(model, robot, start, name="start", grid=on, params=params)
    g = check_footprint_endpoint(model, robot, goal, name="goal", grid=on, params=params)
    mg = model.map_grid
    lat = None
    if start_yaw_rad is not None:
        u = (float(start_yaw_rad) / (2.0 * math.pi) * params.heading_bins) % params.heading_bins
        lo = int(math.floor(u + 1e-9)) % params.heading_bins
        near = [lo] if abs(u - round(u)) < 1e-9 else [lo, (lo + 1) % params.heading_bins]
        lat = plan_lattice(mg, s, g, footprint=fp, margin_m=robot.margin_m, params=params,
                           start_bins=np.array(near, np.int64))
        if not lat.success and lat.reason.startswith("the footprint fits at no heading at the start"):
            lat = None
    if lat is None:
        lat = plan_lattice(mg, s, g, footprint=fp, margin_m=robot.margin_m, params=params)
    trace = SearchTrace(expanded_cells=lat.order)
    if not lat.success:
        pr = PlanResult.from_path("lattice", mg, s, g, None, expanded=lat.expanded, time_s=lat.time_s,
                                  reason=lat.reason, trace=trace, params=params)
        return OrientedPlan(lattice=lat, result=pr, model=model, robot=robot, poses_m=np.zeros((0, 3)),
                            clearance_m=np.zeros(0), min_clearance_m=math.inf, unsafe=np.zeros(0, bool),
                            footprint_clear=False, motion_samples=0, notes=notes)
    step = params.sweep_step_cells * mg.resolution

    def poses_of(cells: np.ndarray, yaw: np.ndarray) -> np.ndarray:
        return np.concatenate([mg.cell_to_grid_m(cells), np.asarray(yaw, np.float64)[:, None]], axis=1)

    m_lat = _measure(mg, robot, poses_of(lat.cells, lat.yaw_rad), step)
    rep = None
    cells, bins, yaw, in_place = lat.cells, lat.bins, lat.yaw_rad, lat.in_place
    m = m_lat
    if repair is not None:
        rep = repair_oriented(mg, lat.cells, lat.bins, tables=lat.tables, margin_m=robot.margin_m, params=repair)
        cells, bins, yaw, in_place = rep.cells, rep.bins, rep.yaw_rad, rep.in_place
        m = _measure(mg, robot, poses_of(cells, yaw), step)
        notes = notes + (REPAIR_NOTE.format(n=len(rep.segments), a=rep.n_accepted,
                                            left=int(np.count_nonzero(m.unsafe))),)
    keep = np.ones(len(cells), bool)
    keep[1:] = ~in_place
    path = cells[keep]
    pr = PlanResult.from_path("lattice", mg, s, g, path, expanded=lat.expanded, time_s=lat.time_s,
                              reason=lat.reason, trace=trace, params=params)
    poses = poses_of(cells, yaw)
    metrics = dataclasses.replace(pr.metrics, min_clearance_m=m.minimum, min_clearance_cells=m.minimum / mg.resolution,
                                  unsafe_nodes=int(np.count_nonzero(m.unsafe)))
    pr = dataclasses.replace(pr, metrics=metrics)
    follow, sm = m, None
    t_sm = time.perf_counter()
    if smooth is not None:
        why = ""
        if in_place.any():
            why = "the path turns in place, which a curve's tangent cannot"
        elif len(path) < 3:
            why = "the path is too short to smooth"
        else:
            bs = dataclasses.replace(smooth, robot_radius_m=fp.inscribed_radius_m, margin_m=robot.margin_m)
            cand = smooth_bspline(path, mg, params=bs, workers=1)
            cposes = np.concatenate([np.asarray(cand.points_m, np.float64),
                                     np.asarray(cand.heading_rad, np.float64)[:, None]], axis=1)
            mc = _measure(mg, robot, cposes, step)
            if not mc.clear:
                why = "the rectangle along it would touch an obstacle"
            elif mc.minimum < min(robot.margin_m, m.minimum) - 1e-9:
                why = f"it comes closer to an obstacle ({mc.minimum:.3f} m) than the path it smooths does"
            else:
                follow, sm, poses = mc, cand, cposes
        notes = notes + ((SMOOTH_KEPT,) if sm is not None else (SMOOTH_DROPPED.format(why=why),))
    return OrientedPlan(lattice=lat, result=pr, model=model, robot=robot, poses_m=poses, clearance_m=follow.clearance,
                        min_clearance_m=follow.minimum, unsafe=follow.unsafe, footprint_clear=follow.clear,
                        motion_samples=follow.samples, notes=notes, smooth=sm, lattice_min_clearance_m=m_lat.minimum,
                        lattice_unsafe=m_lat.unsafe, smooth_time_s=time.perf_counter() - t_sm if smooth is not None else 0.0,
                        repair=rep, path_min_clearance_m=m.minimum, path_unsafe=m.unsafe,
                        path_cells=np.asarray(cells, np.int64), path_bins=np.asarray(bins, np.int64))
