"""Coverage of a path: which rib elements the nozzle can spray from the robot's poses along it.

The robot drives a path (the smoothed curve of :func:`core.safety.run_pipeline`, or a cell path);
poses are sampled every ``pose_step_m`` with the heading along the path. The nozzle's pivot sits
``boom_forward_m`` ahead of the rotation centre and ``boom_lateral_m`` left for the disc robot; for a
rectangular footprint (:attr:`core.robot.RobotParams.footprint`) it sits on the body, ``boom_setback_m``
behind its front edge and ``boom_lateral_m`` left of its centreline (:func:`boom_pivot_m`), turned
with each pose's heading (:func:`nozzle_points`); for each band the boom lifts the nozzle
straight up to the height from which a jet along the band's normal has the mid stand-off (a rib
band: its own height), within ``nozzle_lift_m`` (:func:`band_nozzle_heights`). An element (rib cell,
band; :mod:`core.spray.surfaces`) is **covered** when some pose

1. sees it: the 2-D segment from the nozzle to the target (a rib band: where the ray aimed at the
   cell's face point enters the cell) crosses only free cells (an exact cell
   walk at the grid's resolution, :func:`core.spray._kernel.los_entry`; the walls are vertical, so
   the 3-D jet is blocked exactly when its floor projection is);
2. reaches it: the 3-D nozzle-to-surface distance is within ``reach_m``;
3. meets it squarely enough: the angle between the jet and the surface normal is at most
   ``max_incidence_deg``.

Each covered element keeps its best pose: the smallest stand-off error (distance outside
``standoff_m``), then the smallest incidence; its quality is **good** when that stand-off is
inside ``standoff_m`` and the incidence at most ``good_incidence_deg``, else **fair**.

Frames: every point here is in grid-frame metres (as everywhere inside spraypath, see
:mod:`core.grid`); :func:`core.spray.spray_report` converts what a user takes out to the map frame.

Figures: ``coverage`` is the fraction of the rib length (the rib cells in scope) whose every rib
band (floor to spring line) is covered; ``area_coverage`` the covered fraction of all elements'
area, roof bands included; ``uncovered`` the stretches of rib not length-covered as polylines in
metres in the map frame.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..grid import GridMap
from ..robot import RobotParams
from . import _kernel
from .params import SprayParams
from .surfaces import Surfaces, build_surfaces

__all__ = ["CoverageResult", "band_nozzle_heights", "boom_pivot_m", "poses_along", "nozzle_points", "spray_coverage", "coverage_from_poses", "QUALITY"]

QUALITY = {0: "uncovered", 1: "fair", 2: "good"}
"""Quality codes of :attr:`CoverageResult.quality`."""


def band_nozzle_heights(bands, params: SprayParams) -> np.ndarray:
    """``(B,)`` nozzle height [m] for each band: where a jet along the band's normal has the mid
    stand-off (rib bands: the band's height), clipped to ``nozzle_lift_m``."""
    s_mid = 0.5 * (params.standoff_m[0] + params.standoff_m[1])
    lo, hi = params.nozzle_lift_m
    return np.array([min(max(b.z_m + s_mid * b.normal_z, lo), hi) for b in bands], dtype=np.float64)


def poses_along(path_m: np.ndarray, step_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Poses ``(P, 3)`` ``[x, y, yaw]`` every ``step_m`` along a polyline (both ends
    included; the yaw is the direction of travel), and their arc lengths ``(P,)`` [m]."""
    p = np.asarray(path_m, dtype=np.float64).reshape(-1, 2)
    if len(p) == 0:
        raise ValueError("the path is empty")
    if not np.isfinite(p).all():
        raise ValueError("the path has non-finite points")
    if len(p) > 1:
        keep = np.concatenate([[True], np.hypot(*np.diff(p, axis=0).T) > 1e-12])
        p = p[keep]
    if len(p) == 1:
        return np.array([[p[0, 0], p[0, 1], 0.0]]), np.zeros(1)
    seg = np.hypot(*np.diff(p, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    n = max(2, int(math.ceil(s[-1] / step_m)) + 1)
    q = np.linspace(0.0, s[-1], n)
    x = np.interp(q, s, p[:, 0])
    y = np.interp(q, s, p[:, 1])
    i = np.clip(np.searchsorted(s, q, side="right") - 1, 0, len(seg) - 1)
    d = np.diff(p, axis=0)[i]
    yaw = np.arctan2(d[:, 1], d[:, 0])
    return np.column_stack([x, y, yaw]), q


def boom_pivot_m(params: SprayParams, robot: RobotParams | None = None) -> tuple[float, float]:
    """The boom pivot in the robot's body frame ``(forward, left)`` [m] from the rotation centre.

    The disc robot (``robot`` None or a :class:`core.robot.RobotParams` without ``length_m``):
    ``(boom_forward_m, boom_lateral_m)``. A rectangular footprint: on the body,
    ``boom_setback_m`` behind its front edge (the footprint's largest body-frame x, which already
    holds the rotation centre's ``offset_m``) and ``boom_lateral_m`` left of its centreline:
    ``(length_m / 2 - offset_m - boom_setback_m, boom_lateral_m)``. ValueError (one line) when that
    point is not strictly inside the footprint (a boom on the body)."""
    fp = robot.footprint if robot is not None else None
    if robot is None or fp is None:
        return float(params.boom_forward_m), float(params.boom_lateral_m)
    v = fp.vertices_m
    fwd = float(v[:, 0].max()) - float(params.boom_setback_m)
    lat = float(params.boom_lateral_m)
    e = np.roll(v, -1, axis=0) - v
    inside = e[:, 0] * (lat - v[:, 1]) - e[:, 1] * (fwd - v[:, 0])  # left of every (counter-clockwise) edge
    if not bool(np.all(inside > 1e-12)):
        raise ValueError(f"the boom pivot ({fwd:+.2f} m ahead, {lat:+.2f} m left of the rotation centre) is off the "
                         f"{robot.describe_footprint()}: boom_setback_m {params.boom_setback_m:g} m must be less than "
                         f"its length and |boom_lateral_m| {abs(lat):g} m less than half its width")
    return fwd, lat


def nozzle_points(poses: np.ndarray, params: SprayParams, robot: RobotParams | None = None) -> np.ndarray:
    """``(P, 2)`` nozzle-pivot positions [m] of robot poses ``[x, y, yaw]`` (same frame): the
    body-frame pivot of :func:`boom_pivot_m` turned by each heading."""
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    f, lat = boom_pivot_m(params, robot)
    return np.column_stack([poses[:, 0] + f * c - lat * s, poses[:, 1] + f * s + lat * c])


@dataclass(frozen=True)
class CoverageResult:
    """What a path lets the robot spray. Arrays are read-only; ``(R, B)`` arrays are per element."""

    params: SprayParams
    surfaces: Surfaces
    poses: np.ndarray
    """``(P, 3)`` robot poses ``[x_m, y_m, yaw_rad]`` along the path (grid frame)."""
    pose_s_m: np.ndarray
    """``(P,)`` arc length of each pose along the path [m]."""
    nozzle_m: np.ndarray
    """``(P, 2)`` nozzle pivot positions [m] (grid frame): :func:`nozzle_points` of the poses."""
    covered: np.ndarray
    """``(R, B)`` bool."""
    best_pose: np.ndarray
    """``(R, B)`` index of the best pose (-1 where uncovered)."""
    best_standoff_m: np.ndarray
    """``(R, B)`` nozzle-to-surface distance from the best pose [m] (nan where uncovered)."""
    best_incidence_deg: np.ndarray
    """``(R, B)`` incidence from the best pose [deg] (nan where uncovered)."""
    quality: np.ndarray
    """``(R, B)`` int8: 0 uncovered, 1 fair, 2 good (:data:`QUALITY`)."""
    pair_pose: np.ndarray
    """``(K,)`` every (pose, element) pair that can spray: the pose..."""
    pair_elem: np.ndarray
    """... and the element ``r * B + b``."""
    target_m: np.ndarray
    """``(R, B, 3)`` target point of each element [m] (rib face, or on the arch; grid frame)."""
    face_m: np.ndarray
    """``(R, 2)`` rib face points [m] (grid frame)."""
    normal_m: np.ndarray
    """``(R, 2)`` unit normals of the rib into the roadway (grid frame)."""
    roof_normal_m: np.ndarray
    """``(R, 2)`` smoothed normals the roof bands lean along (grid frame)."""
    coverage: float
    """Fraction of the rib length with every rib band covered, 0..1 (0 when there is no rib)."""
    area_coverage: float
    """Covered fraction of the elements' area (roof bands included), 0..1."""
    wall_length_m: float
    """Rib length in scope [m]."""
    covered_length_m: float
    """Rib length with every rib band covered [m]."""
    area_m2: float
    """Area of all elements [m^2]."""
    covered_area_m2: float
    """Covered area [m^2]."""
    good_area_fraction: float
    """Fraction of the covered area that is good quality, 0..1."""
    band_coverage: dict
    """Band name -> covered fraction of its area."""
    uncovered: list = field(default_factory=list)
    """Uncovered rib stretches: a list of ``(N, 2)`` polylines [m] (grid frame; N = 1 for a lone cell)."""
    path_length_m: float = 0.0
    time_s: float = 0.0
    """Wall time of the computation [s]."""
    grid: GridMap | None = None
    """The map it was computed on (its :meth:`GridMap.to_map_frame` converts the points for output)."""
    pivot_body_m: tuple[float, float] | None = None
    """The boom pivot in the body frame ``(forward, left)`` [m] the nozzle points were turned from
    (:func:`boom_pivot_m`; None: the disc's ``(boom_forward_m, boom_lateral_m)``)."""
    footprint: str = "disc"
    """The robot the pivot was placed for (:meth:`core.robot.RobotParams.describe_footprint`, or ``"disc"``)."""

    @property
    def uncovered_length_m(self) -> float:
        return self.wall_length_m - self.covered_length_m

    @property
    def length_covered_cells(self) -> np.ndarray:
        """``(R,)`` bool: every rib band of the cell covered."""
        rib = np.array([b.kind == "rib" for b in self.surfaces.bands])
        return np.asarray(self.covered[:, rib].all(axis=1))

    def summary(self) -> dict:
        return {
            "coverage": self.coverage, "area_coverage": self.area_coverage, "wall_length_m": self.wall_length_m,
            "covered_length_m": self.covered_length_m, "uncovered_length_m": self.uncovered_length_m,
            "area_m2": self.area_m2, "covered_area_m2": self.covered_area_m2,
            "good_area_fraction": self.good_area_fraction, "band_coverage": dict(self.band_coverage),
            "path_length_m": self.path_length_m, "poses": int(len(self.poses)),
            "roof": {"wall_height_m": self.surfaces.section.wall_height_m, "span_m": self.surfaces.section.span_m,
                     "rise_m": self.surfaces.section.rise_m, "source": self.surfaces.section.source},
        }


def _ro(*arrays: np.ndarray) -> None:
    for a in arrays:
        a.setflags(write=False)


def _scope_points(grid: GridMap, path_m: np.ndarray) -> np.ndarray:
    p = np.asarray(path_m, dtype=np.float64).reshape(-1, 2)
    if len(p) < 2:
        return p
    step = grid.resolution / 2.0
    seg = np.hypot(*np.diff(p, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    q = np.linspace(0.0, s[-1], max(2, int(math.ceil(s[-1] / step)) + 1))
    return np.column_stack([np.interp(q, s, p[:, 0]), np.interp(q, s, p[:, 1])])


def spray_coverage(grid: GridMap, path_m: np.ndarray, *, params: SprayParams = SprayParams(),
                   scope_path_m: np.ndarray | None = None, robot: RobotParams | None = None) -> CoverageResult:
    """Coverage of the polyline ``path_m`` ``(N, 2)`` [m] (see the module docstring).

    The surfaces are the rib within ``params.scope_m`` of ``scope_path_m`` (default: of the path
    itself); pass another route's path to compare two routes on the same walls. ``robot`` (a
    :class:`core.robot.RobotParams`) places the boom pivot (:func:`boom_pivot_m`; None: the disc's)."""
    if not isinstance(grid, GridMap):
        raise ValueError(f"grid must be a GridMap, got {type(grid).__name__}")
    if not isinstance(params, SprayParams):
        raise ValueError(f"params must be a SprayParams, got {type(params).__name__}")
    t0 = time.perf_counter()
    poses, s = poses_along(path_m, params.pose_step_m)
    p = np.asarray(path_m, dtype=np.float64).reshape(-1, 2)
    length = float(np.hypot(*np.diff(p, axis=0).T).sum()) if len(p) > 1 else 0.0
    sp = p if scope_path_m is None else np.asarray(scope_path_m, dtype=np.float64).reshape(-1, 2)
    return coverage_from_poses(grid, poses, params=params, pose_s_m=s, scope_points_m=_scope_points(grid, sp),
                               path_length_m=length, t0=t0, robot=robot)


def coverage_from_poses(grid: GridMap, poses: np.ndarray, *, params: SprayParams = SprayParams(),
                        pose_s_m: np.ndarray | None = None, scope_points_m: np.ndarray | None = None,
                        path_length_m: float = 0.0, t0: float | None = None, robot: RobotParams | None = None) -> CoverageResult:
    """Coverage from explicit robot poses ``(P, 3)`` ``[x_m, y_m, yaw_rad]``. The scope is the rib
    within ``scope_m`` of ``scope_points_m`` (default: of the poses); ``robot`` places the boom
    pivot (:func:`boom_pivot_m`)."""
    t0 = time.perf_counter() if t0 is None else t0
    poses = np.ascontiguousarray(np.asarray(poses, dtype=np.float64).reshape(-1, 3))
    if not np.isfinite(poses).all():
        raise ValueError("poses must be finite")
    pose_s = np.zeros(len(poses)) if pose_s_m is None else np.asarray(pose_s_m, dtype=np.float64)
    surf = build_surfaces(grid, params, scope_points_m=poses[:, :2] if scope_points_m is None else scope_points_m)
    R, B = len(surf.cells), surf.n_bands
    pivot = boom_pivot_m(params, robot)
    noz_m = nozzle_points(poses, params, robot)
    noz_g = np.ascontiguousarray(grid.world_to_grid(noz_m) + 0.5) if len(poses) else np.zeros((0, 2))
    from .surfaces import free_mask

    occ = np.ascontiguousarray((~free_mask(grid)).view(np.uint8))  # unknown blocks the jet, as walls do
    rib_index = np.full(grid.shape, -1, np.int32)
    if R:
        rib_index[surf.cells[:, 1], surf.cells[:, 0]] = np.arange(R, dtype=np.int32)
    bz = np.array([b.z_m for b in surf.bands])
    bu = np.array([b.inward_m for b in surf.bands]) / grid.resolution
    bh = np.array([b.normal_h for b in surf.bands])
    bzn = np.array([b.normal_z for b in surf.bands])
    noz_z = band_nozzle_heights(surf.bands, params)
    cos_min = math.cos(math.radians(params.max_incidence_deg)) - 1e-12
    lo, hi = params.reach_m
    # room for every rib cell a pose's reach window can hold on two walls (a retry, rare, re-runs
    # the kernel with the exact count)
    per_pose = min(R, 4 * int(math.ceil(hi / grid.resolution)) + 8) * B
    cap = int(min(max(4096, len(poses) * per_pose), 4_000_000))
    while True:
        op = np.empty(cap, np.int32)
        oe = np.empty(cap, np.int64)
        od = np.empty(cap)
        oc = np.empty(cap)
        n = _kernel.visibility_pairs(occ, rib_index, np.ascontiguousarray(surf.face_grid + 0.5), np.ascontiguousarray(surf.normal_grid),
                                     np.ascontiguousarray(surf.roof_normal_grid),
                                     bz, bu, bh, bzn, noz_g, noz_z, grid.resolution, lo, hi, cos_min,
                                     op, oe, od, oc)
        if n <= cap:
            break
        cap = int(n * 1.1) + 16
    op, oe, od, oc = op[:n], oe[:n], od[:n], oc[:n]
    if n < cap // 2:  # do not keep a mostly empty buffer alive
        op, oe, od, oc = op.copy(), oe.copy(), od.copy(), oc.copy()
    n_el = R * B
    bp = np.full(n_el, -1, np.int64)
    bd: np.ndarray = np.full(n_el, np.nan)  # flat, then (R, B)
    bc = np.full(n_el, -np.inf)
    _kernel.best_per_element(n_el, op, oe, od, oc, params.standoff_m[0], params.standoff_m[1], bp, bd, bc)
    covered = (bp >= 0).reshape(R, B)
    inc = np.where(covered.ravel(), np.degrees(np.arccos(np.clip(bc, -1.0, 1.0))), np.nan).reshape(R, B)
    bd = bd.reshape(R, B)
    s_lo, s_hi = params.standoff_m
    good = covered & (bd >= s_lo - 1e-9) & (bd <= s_hi + 1e-9) & (inc <= params.good_incidence_deg + 1e-9)
    quality = np.where(good, 2, np.where(covered, 1, 0)).astype(np.int8)

    # target points (grid-frame metres, like every point inside spraypath) for drawing and the boom
    n_w = np.array(surf.normal_grid, dtype=np.float64)
    roof_w = np.array(surf.roof_normal_grid, dtype=np.float64)
    face = grid.cell_to_grid_m(surf.face_grid) if R else np.zeros((0, 2))
    tgt = np.zeros((R, B, 3))
    for b, band in enumerate(surf.bands):
        tgt[:, b, :2] = face + band.inward_m * (roof_w if band.kind == "roof" else n_w)
        tgt[:, b, 2] = band.z_m

    rib = np.array([b.kind == "rib" for b in surf.bands])
    len_cov = covered[:, rib].all(axis=1) if R else np.zeros(0, bool)
    wall = float(surf.length_m.sum())
    cov_len = float(surf.length_m[len_cov].sum())
    area = float(surf.area_m2.sum())
    cov_area = float(surf.area_m2[covered].sum())
    good_area = float(surf.area_m2[good].sum())
    band_cov = {}
    for b, band in enumerate(surf.bands):
        tot = float(surf.area_m2[:, b].sum())
        band_cov[band.name] = float(surf.area_m2[covered[:, b], b].sum() / tot) if tot > 0 else 0.0
    unc = uncovered_polylines(grid, surf.cells[~len_cov]) if R else []
    face = np.ascontiguousarray(face)
    n_w = np.ascontiguousarray(n_w)
    _ro(covered, bp, bd, inc, quality, op, oe, tgt, poses, pose_s, noz_m, face, n_w)
    return CoverageResult(
        params=params, surfaces=surf, poses=poses, pose_s_m=pose_s, nozzle_m=noz_m, covered=covered,
        best_pose=bp.reshape(R, B), best_standoff_m=bd, best_incidence_deg=inc, quality=quality,
        pair_pose=op, pair_elem=oe, target_m=tgt, face_m=face, normal_m=n_w, roof_normal_m=np.ascontiguousarray(roof_w),
        coverage=cov_len / wall if wall > 0 else 0.0, area_coverage=cov_area / area if area > 0 else 0.0,
        wall_length_m=wall, covered_length_m=cov_len, area_m2=area, covered_area_m2=cov_area,
        good_area_fraction=good_area / cov_area if cov_area > 0 else 0.0, band_coverage=band_cov,
        uncovered=unc, path_length_m=float(path_length_m), time_s=time.perf_counter() - t0, grid=grid,
        pivot_body_m=pivot, footprint="disc" if robot is None else robot.describe_footprint(),
    )


def uncovered_polylines(grid: GridMap, cells: np.ndarray) -> list[np.ndarray]:
    """Chains of 8-connected rib cells as polylines [m] of their centres (grid frame).

    Each connected group is walked from an end (a cell with the fewest neighbours), always to the
    nearest unvisited neighbour; where the walk must jump, a new polyline starts.
    """
    cells = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    if len(cells) == 0:
        return []
    key = {(int(x), int(y)): i for i, (x, y) in enumerate(cells)}
    nbrs = []
    for x, y in cells.tolist():
        nbrs.append([key[(x + dx, y + dy)] for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (-1, 1), (1, -1), (-1, -1))
                     if (x + dx, y + dy) in key])
    seen = np.zeros(len(cells), bool)
    order = np.argsort([len(n) for n in nbrs], kind="stable")
    out = []
    for s in order:
        if seen[s]:
            continue
        chain = [s]
        seen[s] = True
        cur = s
        while True:
            cand = [j for j in nbrs[cur] if not seen[j]]
            if not cand:
                break
            # orthogonal neighbours first (a staircase is walked cell by cell)
            cx, cy = cells[cur]
            cand.sort(key=lambda j: abs(cells[j][0] - cx) + abs(cells[j][1] - cy))
            cur = cand[0]
            seen[cur] = True
            chain.append(cur)
        out.append(grid.cell_to_grid_m(cells[chain]))
    return out
