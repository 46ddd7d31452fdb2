"""Spray plan: where to stop and spray, and a spray-pass route that keeps the best stand-off.

**Stations** (:func:`spray_plan`): the candidate stops are the coverage poses; pose ``p`` can spray
the elements it reaches (:attr:`CoverageResult.pair_pose`). Choosing few stops that spray every
reachable element is set cover; the greedy rule (take the pose that adds the most uncovered area,
ties to the better stand-off) is within ``ln(n) + 1`` of optimal (Chvatal 1979). The plan reports
a lower bound on the optimum, the larger of

* ``ceil(reachable area / largest area one pose reaches)``, and
* the size of a set of elements no two of which one pose can spray (any plan needs a separate stop
  for each), grown greedily from the elements with the fewest poses.

After the greedy choice each element is sprayed from the chosen station with its best quality, and
the stations are ordered along the path (:func:`plan_stations`, which plans the faces of a 3-D
scan too). A station's spraying time is its area over
``spray_rate_m2pmin``; its material the area times the layer over (1 - rebound). Total time =
driving (path length / ``drive_speed_mps``) + per station (``station_setup_s`` + spraying).

**Spray pass** (:func:`standoff_pass`; a rectangular footprint: :mod:`core.spray.pass_oriented`,
every pose ``(x, y, heading)`` keeping the polygon's clearance above the margin): a route that keeps the nozzle at the best stand-off from
each rib: at every pose of the transit path, the offset point on the left (then the right) whose
clearance is ``max(mid stand-off, robot radius + margin)`` (the wall offset inside the robot's
configuration space), driven out along the left rib and back along the right (a there-and-back).
Both routes are measured on the same walls: the rib in scope of the transit path.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from ..frames import MapFrame
from ..grid import GridMap
from ..robot import RobotParams
from .coverage import CoverageResult, spray_coverage
from .params import SprayParams
from .pass_common import PassResult, _side_offsets

__all__ = ["Station", "SprayPlan", "spray_plan", "plan_stations", "standoff_pass", "PassResult"]


@dataclass(frozen=True)
class Station:
    """One stop: where, which elements, how long."""

    pose_index: int
    """Index into :attr:`CoverageResult.poses`."""
    x_m: float
    """Position [m] (grid frame; :meth:`to_dict` gives the map frame)."""
    y_m: float
    yaw_rad: float
    s_m: float
    """Arc length along the path [m]."""
    elements: np.ndarray
    """Element ids ``r * B + b`` sprayed from here (read-only)."""
    area_m2: float
    spray_s: float
    material_m3: float
    aim_m: tuple[float, float, float]
    """Area-weighted centre of the targets [m] (where the boom points; grid frame)."""

    def to_dict(self, cov: CoverageResult) -> dict:
        """JSON-ready, positions and heading in the **map frame** (the grid's origin yaw applied)."""
        B = cov.surfaces.n_bands
        r, b = np.divmod(self.elements, B)
        g = cov.grid
        f = MapFrame.of(g) if g is not None else MapFrame()  # no grid: the grid frame as it is
        xy = f.points(np.array([self.x_m, self.y_m]))
        piv = f.points(np.asarray(cov.nozzle_m[self.pose_index], np.float64)) if g is not None else cov.nozzle_m[self.pose_index]
        yaw = f.headings(self.yaw_rad) if g is not None else self.yaw_rad
        aim = np.array(self.aim_m)
        tp = cov.target_m[r, b]
        if g is not None:
            aim[:2] = f.points(aim[:2])
            tp = np.column_stack([f.points(tp[:, :2]), tp[:, 2]]) if len(tp) else tp
        return {
            "x_m": float(xy[0]), "y_m": float(xy[1]), "yaw_rad": float(yaw), "s_m": self.s_m,
            "pivot_m": [float(piv[0]), float(piv[1])],
            "targets": int(len(self.elements)), "area_m2": self.area_m2, "spray_s": self.spray_s,
            "material_m3": self.material_m3, "aim_m": [float(v) for v in aim],
            "target_points_m": np.round(tp, 3).tolist(),
            "target_bands": [cov.surfaces.bands[int(k)].name for k in b],
        }


@dataclass(frozen=True)
class SprayPlan:
    """Stations ordered along the path, with time and material."""

    stations: tuple[Station, ...]
    lower_bound: int
    """No plan of the coverage's poses has fewer stations."""
    reachable_elements: int
    drive_s: float
    spray_s: float
    setup_s: float
    material_m3: float

    @property
    def time_s(self) -> float:
        """Driving + per-station set-up + spraying [s]."""
        return self.drive_s + self.setup_s + self.spray_s

    @property
    def gap(self) -> int:
        """Stations above the lower bound."""
        return len(self.stations) - self.lower_bound


def spray_plan(cov: CoverageResult) -> SprayPlan:
    """Greedy stations covering every element ``cov`` reaches (see the module docstring)."""
    from .coverage import band_nozzle_heights

    nz_band = band_nozzle_heights(cov.surfaces.bands, cov.params)
    target = cov.target_m.reshape(-1, 3)

    def standoff(pp: np.ndarray, pe: np.ndarray) -> np.ndarray:
        # stand-off of chosen pairs: recomputed from the pose and the target (cheap, exact)
        tgt = target[pe]
        noz = cov.nozzle_m[pp]
        nz = nz_band[pe % cov.surfaces.n_bands]
        return np.sqrt(((tgt[:, :2] - noz) ** 2).sum(1) + (tgt[:, 2] - nz) ** 2)

    return plan_stations(params=cov.params, area_m2=cov.surfaces.area_m2.ravel(), pair_pose=cov.pair_pose,
                         pair_elem=cov.pair_elem, pair_standoff=standoff, poses=cov.poses, pose_s_m=cov.pose_s_m,
                         target_m=target, path_length_m=cov.path_length_m)


def plan_stations(*, params: SprayParams, area_m2: np.ndarray, pair_pose: np.ndarray, pair_elem: np.ndarray,
                  pair_standoff, poses: np.ndarray, pose_s_m: np.ndarray, target_m: np.ndarray,
                  path_length_m: float, volume_m3: np.ndarray | None = None) -> SprayPlan:
    """The station plan of any surface elements (the rib bands of :func:`spray_plan`, the faces of
    a 3-D scan): greedy set cover of the elements over the poses that can spray them (``pair_pose``,
    ``pair_elem``), the lower bound, each element sprayed from the chosen station with the least
    stand-off error (``pair_standoff(poses, elems)`` gives the stand-off [m] of pairs). A station's
    spraying time is its shotcrete volume over the spray rate's volume (``spray_rate_m2pmin`` at
    ``layer_thickness_m``), its material that volume over (1 - rebound); ``volume_m3`` per element
    (None: the area times the layer, so the time is the area over the spray rate)."""
    p = params
    area = np.asarray(area_m2, np.float64)
    vol = area * p.layer_thickness_m if volume_m3 is None else np.asarray(volume_m3, np.float64)
    n_el = len(area)
    P = len(poses)
    drive = path_length_m / p.drive_speed_mps
    if len(pair_pose) == 0:
        return SprayPlan((), 0, 0, drive, 0.0, 0.0, 0.0)
    by_pose = bool((np.diff(pair_pose) >= 0).all())  # pairs made pose by pose need no sort
    order = np.arange(len(pair_pose)) if by_pose else np.argsort(pair_pose, kind="stable")
    indptr = np.concatenate([[0], np.cumsum(np.bincount(pair_pose, minlength=P))])
    elems = pair_elem[order]
    reach = np.zeros(n_el, bool)
    reach[elems] = True
    w = np.where(area > 0, area, 1e-9)  # zero-length diagonal rib cells still need a stop
    left = reach.copy()
    gain = np.bincount(pair_pose, weights=w[pair_elem], minlength=P)
    max_set = float(gain.max())
    chosen: list[int] = []
    # lazy greedy: a pose's gain only falls as elements are taken
    import heapq

    heap = [(-g, i) for i, g in enumerate(gain) if g > 0]
    heapq.heapify(heap)
    while left.any() and heap:
        g, i = heapq.heappop(heap)
        e = elems[indptr[i]:indptr[i + 1]]
        real = float(w[e[left[e]]].sum())
        if real <= 0:
            continue
        if heap and real < -heap[0][0] - 1e-12:
            heapq.heappush(heap, (-real, i))
            continue
        chosen.append(i)
        left[e] = False
    # lower bounds
    lb_area = int(math.ceil(float(w[reach].sum()) / max_set - 1e-9)) if max_set > 0 else 0
    eorder = np.argsort(pair_elem, kind="stable")
    poses_of = (np.concatenate([[0], np.cumsum(np.bincount(pair_elem, minlength=n_el))]), pair_pose[eorder])
    lb_pack = _packing_bound(poses_of, indptr, elems, reach)
    lb = max(lb_area, lb_pack, 1 if reach.any() else 0)
    # assign each element to the chosen station with the best stand-off
    chosen_set = np.zeros(P, bool)
    chosen_set[chosen] = True
    s_lo, s_hi = p.standoff_m
    owner = np.full(n_el, -1)
    k = chosen_set[pair_pose]
    pp, pe = pair_pose[k], pair_elem[k]
    d = pair_standoff(pp, pe)
    e_err = np.maximum(s_lo - d, 0) + np.maximum(d - s_hi, 0)
    o = np.lexsort((pp, e_err, pe))
    first = np.ones(len(o), bool)
    first[1:] = pe[o][1:] != pe[o][:-1]
    owner[pe[o][first]] = pp[o][first]
    stations = []
    rate = p.spray_rate_m2pmin * p.layer_thickness_m / 60.0  # m^3/s
    for i in sorted(chosen, key=lambda j: (pose_s_m[j], j)):
        el = np.nonzero(owner == i)[0]
        if len(el) == 0:
            continue
        a = float(area[el].sum())
        v = float(vol[el].sum())
        t = target_m[el]
        ax, ay, az = (float(c) for c in ((t * area[el, None]).sum(0) / a if a > 0 else t.mean(0)))
        el.setflags(write=False)
        x, y, yaw = poses[i]
        stations.append(Station(int(i), float(x), float(y), float(yaw), float(pose_s_m[i]), el, a, v / rate,
                                v / (1.0 - p.rebound_fraction), (ax, ay, az)))
    spray = float(sum(s.spray_s for s in stations))
    mat = float(sum(s.material_m3 for s in stations))
    return SprayPlan(tuple(stations), int(lb), int(reach.sum()), drive, spray,
                     len(stations) * p.station_setup_s, mat)


def _packing_bound(poses_of, indptr, elems, reach) -> int:
    """Greedy set of elements pairwise without a common pose (each needs its own station), from
    the elements with the fewest poses (:func:`core.spray._kernel.packing_bound`)."""
    from . import _kernel

    eptr, eposes = poses_of
    cnt = np.diff(eptr)
    order = np.argsort(np.where(reach, cnt, np.iinfo(np.int64).max), kind="stable")
    return int(_kernel.packing_bound(order, np.ascontiguousarray(reach), np.ascontiguousarray(eptr, dtype=np.int64),
                                     np.ascontiguousarray(eposes, dtype=np.int64), len(indptr) - 1))


def standoff_pass(grid: GridMap, path_m: np.ndarray, *, params: SprayParams = SprayParams(),
                  robot_radius_m: float = 0.4, margin_m: float = 0.1, robot: RobotParams | None = None,
                  unknown: str = "obstacle") -> PassResult:
    """The there-and-back spray pass of ``path_m`` (see the module docstring), with the coverage of
    both routes. Where the roadway is too narrow to offset, the pass stays on the transit path.

    ``robot`` (a :class:`core.robot.RobotParams`) wins over ``robot_radius_m``/``margin_m``; with a
    rectangular footprint the pass is :func:`core.spray.pass_oriented.standoff_pass_oriented` (every
    pose ``(x, y, heading)`` keeps the polygon's clearance above the margin, ``unknown`` cells
    resolved by that policy)."""
    from .coverage import poses_along

    if robot is not None:
        if robot.footprint is not None:
            from .pass_oriented import standoff_pass_oriented

            return standoff_pass_oriented(grid, path_m, params=params, robot=robot, unknown=unknown)
        robot_radius_m, margin_m = robot.radius_m, robot.margin_m

    p = np.asarray(path_m, dtype=np.float64).reshape(-1, 2)
    poses, _ = poses_along(p, min(params.pose_step_m, 2 * grid.resolution))
    pts = poses[:, :2]
    # the nozzle sprays the rib horizontally: keep the mid stand-off from it, or the safe distance
    s_mid = 0.5 * (params.standoff_m[0] + params.standoff_m[1])
    safe = robot_radius_m + margin_m
    target = max(s_mid, safe)
    half_w = float(np.nanmedian(grid.clearance_at(pts))) if len(pts) else 0.0
    max_shift = max(0.0, 3.0 * half_w)
    legs = []
    for side in (1.0, -1.0):
        nrm = side * np.column_stack([-np.sin(poses[:, 2]), np.cos(poses[:, 2])])
        off = _side_offsets(grid, pts, nrm, target, max_shift)
        # openings (junctions) read as huge offsets: a running median, then smoothing, over ~2 m
        k = max(3, int(round(2.0 / max(params.pose_step_m, grid.resolution))) | 1)
        off = ndimage.median_filter(off, size=k, mode="nearest")
        off = ndimage.uniform_filter1d(off, size=k, mode="nearest")
        leg = pts + off[:, None] * nrm
        # keep the route in configuration space: pull points back toward the transit path
        for _ in range(12):
            cl = grid.clearance_at(leg)
            bad = cl < safe
            if not bad.any():
                break
            off[bad] *= 0.6
            off[bad & (off < 0.05)] = 0.0
            leg = pts + off[:, None] * nrm
        legs.append(leg)
    route = np.vstack([legs[0], legs[1][::-1]])
    # the cross-over at the far end and the return to the start are straight moves: check them
    route = _safe_polyline(grid, route, safe, p)
    min_cl = float(np.min(grid.clearance_at(route))) if len(route) else math.inf
    transit = spray_coverage(grid, p, params=params, robot=robot)
    spray = spray_coverage(grid, route, params=params, scope_path_m=p, robot=robot)  # the same walls as the transit
    route.setflags(write=False)
    return PassResult(path_m=route, offset_m=target, min_clearance_m=min_cl, transit=transit, spray=spray)


def _safe_polyline(grid: GridMap, route: np.ndarray, safe: float, transit: np.ndarray) -> np.ndarray:
    """Densify the route and drop points closer than ``safe`` to a wall (replaced by the transit
    path's nearest point, which the planner kept clear)."""
    seg = np.hypot(*np.diff(route, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    step = grid.resolution / 2.0
    q = np.linspace(0.0, s[-1], max(2, int(math.ceil(s[-1] / step)) + 1))
    dense = np.column_stack([np.interp(q, s, route[:, 0]), np.interp(q, s, route[:, 1])])
    cl = grid.clearance_at(dense)
    bad = cl < safe
    if bad.any():
        from scipy.spatial import cKDTree

        tp = _dense(transit, step)
        _, j = cKDTree(tp).query(dense[bad])
        dense[bad] = tp[j]
    return dense


def _dense(p: np.ndarray, step: float) -> np.ndarray:
    if len(p) < 2:
        return p
    seg = np.hypot(*np.diff(p, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    q = np.linspace(0.0, s[-1], max(2, int(math.ceil(s[-1] / step)) + 1))
    return np.column_stack([np.interp(q, s, p[:, 0]), np.interp(q, s, p[:, 1])])
