"""The stand-off spray pass of a robot with a rectangular footprint (:func:`standoff_pass_oriented`).

The disc's pass (:func:`core.spray.plan.standoff_pass`) offsets the transit path toward each rib
and keeps its *points* ``radius + margin`` from the walls. A rectangle's safety is a property of
its poses (the oriented polygon, :mod:`core.footprint`), so here every pose of the route is
``(x, y, heading)`` and is measured with the exact polygon-to-square clearance
(:func:`core.clearance.polygon.poses_clearance_m`), which must stay at least ``margin_m`` (the
``robot`` profile's rule for a footprint, as the planner's):

1. **Legs.** At every transit pose, the offset toward the rib (left, then right) that puts the
   rotation centre at ``max(mid stand-off, half the body's width + margin)`` from the wall along the
   normal (median-filtered and smoothed over ~2 m, as the disc's, then changing by at most
   ``tan(MAX_VEER_DEG)`` per metre along the path), the heading along the leg's
   tangent (a differential drive heads where it goes). Where the footprint keeps less than the
   margin, the offset there and around is shrunk (x 0.6, and never above its running mean, so the
   leg bends back smoothly) until every pose is clear; a pose still short after that is the transit
   pose itself (the planner's).
2. **Turning round.** The robot drives out along the left rib and back along the right, forward
   both ways (the paper's robot does not reverse, ``v_min_mps = 0``), so at the far end it turns in
   place, drives across, and turns in place again. Turns are sampled so that no body point moves
   more than half a cell between poses (each sample a pose of the route, checked like the others).
   The cross-over is the last leg pose (from the far end) where that manoeuvre, to the right leg's
   pose there or up to 3 m back along it, keeps the margin at every pose.
3. **Drivable.** Every move between two poses of the route heads within ``TURN_TOL_DEG`` of both
   poses' headings, or is a turn in place: where a leg bends back on itself or jumps to a transit
   pose, the robot turns in place, drives straight and turns again (each pose checked), or that
   pose is dropped; ``kinks`` counts the moves left that are neither (0 on the maps we test).

The coverage figures of the route are computed from these poses (:func:`core.spray.coverage.coverage_from_poses`),
the boom pivot turned with each heading (:func:`core.spray.coverage.boom_pivot_m`).
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage

from ..clearance.polygon import poses_clearance_m
from ..errors import NoPath
from ..grid import GridMap
from ..robot import RobotParams
from .coverage import CoverageResult, coverage_from_poses, poses_along, spray_coverage
from .params import SprayParams
from .pass_common import PassResult, _side_offsets

__all__ = ["standoff_pass_oriented", "pose_clearance_m", "turn_poses"]

_EPS = 1e-9
MAX_VEER_DEG = 15.0
"""The offset legs veer from the transit path at most this steeply (their offset changes by at most
``tan(MAX_VEER_DEG)`` per metre along it)."""
TURN_TOL_DEG = 15.0
"""A move between two poses of the route heads within this many degrees of both poses' headings
(else the robot turns in place first, :func:`_drivable`)."""


def pose_clearance_m(grid: GridMap, robot: RobotParams, poses_m: np.ndarray, *, cap_m: float = math.inf) -> np.ndarray:
    """``(N,)`` the exact clearance [m] of the footprint at grid-frame poses ``(N, 3)`` to the obstacle
    squares of ``grid``; 0 where the polygon leaves the map (off-map counts as an obstacle, the
    planner's rule)."""
    fp = robot.footprint
    if fp is None:
        raise ValueError("pose_clearance_m is for a rectangular footprint (length_m and width_m)")
    q = np.asarray(poses_m, np.float64).reshape(-1, 3)
    cl = poses_clearance_m(grid, fp, q, cap_m=cap_m)
    if len(q):
        v = fp.vertices_m
        c, s = np.cos(q[:, 2]), np.sin(q[:, 2])
        wx = q[:, 0, None] + c[:, None] * v[None, :, 0] - s[:, None] * v[None, :, 1]
        wy = q[:, 1, None] + s[:, None] * v[None, :, 0] + c[:, None] * v[None, :, 1]
        gxy = grid.world_to_grid(np.column_stack([wx.ravel(), wy.ravel()])).reshape(len(q), -1, 2)
        off = ((gxy[..., 0] < -0.5) | (gxy[..., 1] < -0.5) | (gxy[..., 0] > grid.width - 0.5)
               | (gxy[..., 1] > grid.height - 0.5)).any(axis=1)
        cl = np.where(off, 0.0, cl)
    return cl


def turn_poses(x: float, y: float, yaw0: float, yaw1: float, *, r_circ_m: float, step_m: float) -> np.ndarray:
    """``(K, 3)`` poses of a turn in place at ``(x, y)`` from ``yaw0`` to ``yaw1`` the short way
    round, both ends included, no body point (within ``r_circ_m`` of the rotation centre) moving
    more than ``step_m`` between two of them."""
    d = (yaw1 - yaw0 + math.pi) % (2.0 * math.pi) - math.pi
    n = max(1, int(math.ceil(abs(d) * r_circ_m / step_m)))
    t = np.linspace(0.0, 1.0, n + 1)
    return np.column_stack([np.full(n + 1, x), np.full(n + 1, y), yaw0 + t * d])


def _tangent_yaw(pts: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """Heading along a polyline's points (central differences; ``fallback`` where it does not move)."""
    if len(pts) < 2:
        return fallback.copy()
    d = np.gradient(pts, axis=0)
    moving = np.hypot(d[:, 0], d[:, 1]) > 1e-9
    return np.where(moving, np.arctan2(d[:, 1], d[:, 0]), fallback)


def _slope_limited(off: np.ndarray, slope: float) -> np.ndarray:
    """The largest offsets at most ``off`` that change by at most ``slope`` from one pose to the next
    (a forward and a backward sweep): the leg veers from the transit path at a bounded angle."""
    o = off.copy()
    for i in range(1, len(o)):
        o[i] = min(o[i], o[i - 1] + slope)
    for i in range(len(o) - 2, -1, -1):
        o[i] = min(o[i], o[i + 1] + slope)
    return o


def _leg(grid: GridMap, chk: GridMap, robot: RobotParams, poses: np.ndarray, side: float, target: float,
         max_shift: float, k: int) -> np.ndarray:
    """One offset leg (step 1 of the module doc): ``(P, 3)`` poses, every one keeping the margin
    unless the transit pose there does not."""
    pts = poses[:, :2]
    margin = robot.margin_m
    nrm = side * np.column_stack([-np.sin(poses[:, 2]), np.cos(poses[:, 2])])
    off = _side_offsets(grid, pts, nrm, target, max_shift)
    off = ndimage.median_filter(off, size=k, mode="nearest")
    off = ndimage.uniform_filter1d(off, size=k, mode="nearest")
    step = float(np.median(np.hypot(*np.diff(pts, axis=0).T))) if len(pts) > 1 else 0.0
    slope = step * math.tan(math.radians(MAX_VEER_DEG))
    off = _slope_limited(off, slope)
    grow = max(1, k // 4)
    q = np.column_stack([pts, poses[:, 2]])
    for _ in range(40):
        leg = pts + off[:, None] * nrm
        q = np.column_stack([leg, _tangent_yaw(leg, poses[:, 2])])
        bad = pose_clearance_m(chk, robot, q, cap_m=margin + 1.0) < margin + _EPS
        if not bad.any():
            return q
        bad = ndimage.binary_dilation(bad, iterations=grow)
        off[bad] *= 0.6
        off[bad & (off < 0.02)] = 0.0
        off = np.minimum(off, ndimage.uniform_filter1d(off, size=max(3, (k // 2) | 1), mode="nearest"))
        off = _slope_limited(off, slope)
    bad = pose_clearance_m(chk, robot, q, cap_m=margin + 1.0) < margin + _EPS
    q[bad] = poses[bad]  # the transit pose (the planner's) where no offset keeps the margin
    return q


def _crossover(chk: GridMap, robot: RobotParams, left: np.ndarray, right: np.ndarray, *, step_m: float,
               pose_step_m: float) -> tuple[int, int, np.ndarray]:
    """``(i, j, poses)``: the turn round from ``left[i]`` to the return along ``right[j]`` (step 2 of
    the module doc): turn in place to face ``right[j]``, drive straight to it, turn in place to face
    back along the right leg (its heading + pi). NoPath when no pose of the legs allows it."""
    r_circ = robot.circumscribed_radius_m
    margin = robot.margin_m
    n = min(len(left), len(right))
    back = [0] + [int(round(b / max(pose_step_m, 1e-9))) for b in (0.5, 1.0, 2.0, 3.0)]
    stride = max(1, int(round(0.25 / max(pose_step_m, 1e-9))))
    for i in range(n - 1, -1, -stride):
        a = left[i]
        for m in back:
            j = i - m
            if j < 0:
                break
            b = right[j]
            dx, dy = b[0] - a[0], b[1] - a[1]
            dist = math.hypot(dx, dy)
            ret = b[2] + math.pi
            if dist < 1e-6:
                q = turn_poses(a[0], a[1], a[2], ret, r_circ_m=r_circ, step_m=step_m)
            else:
                head = math.atan2(dy, dx)
                t = np.linspace(0.0, 1.0, max(2, int(math.ceil(dist / step_m)) + 1))
                line = np.column_stack([a[0] + t * dx, a[1] + t * dy, np.full(len(t), head)])
                q = np.vstack([turn_poses(a[0], a[1], a[2], head, r_circ_m=r_circ, step_m=step_m), line[1:-1],
                               turn_poses(b[0], b[1], head, ret, r_circ_m=r_circ, step_m=step_m)])
            if bool((pose_clearance_m(chk, robot, q, cap_m=margin + 1.0) >= margin + _EPS).all()):
                return i, j, q
    raise NoPath(f"the stand-off pass finds no place to turn the {robot.describe_footprint()} round (turning in place "
                 f"sweeps its {r_circ:.2f} m circumscribed disc, and the margin is {margin:g} m): spray from the "
                 "planned path (route 'transit')")


def _ang(a: float) -> float:
    return abs((a + math.pi) % (2.0 * math.pi) - math.pi)


def _drivable(chk: GridMap, robot: RobotParams, route: np.ndarray, *, step_m: float, tol_rad: float,
              window: int) -> tuple[np.ndarray, int]:
    """``route`` as a differential drive drives it: every move between two poses heads within
    ``tol_rad`` of both poses' headings, or is a turn in place. Where a move does not (a kink where
    an offset leg bends back, the heading jumping to a transit pose), the robot turns in place to
    face the next pose, drives straight to it (poses ``step_m`` apart) and turns in place to its
    heading, each inserted pose checked to keep the margin; a pose that cannot be reached so is
    dropped (the next ones, up to ``window``, are tried from the same pose). Where none within the
    window can be reached, the next pose is kept as it is and counted: ``(poses, kinks)``."""
    r_circ = robot.circumscribed_radius_m
    margin = robot.margin_m
    out = [route[0]]
    kinks = 0
    i, n = 1, len(route)
    while i < n:
        a = out[-1]
        for j in range(i, min(n, i + window)):
            b = route[j]
            dx, dy = b[0] - a[0], b[1] - a[1]
            dist = math.hypot(dx, dy)
            if dist <= 1e-9:
                q = turn_poses(a[0], a[1], a[2], b[2], r_circ_m=r_circ, step_m=step_m)[1:]
            else:
                head = math.atan2(dy, dx)
                if _ang(head - a[2]) <= tol_rad and _ang(head - b[2]) <= tol_rad:
                    out.append(b)
                    break
                t = np.linspace(0.0, 1.0, max(2, int(math.ceil(dist / step_m)) + 1))
                line = np.column_stack([a[0] + t * dx, a[1] + t * dy, np.full(len(t), head)])
                q = np.vstack([turn_poses(a[0], a[1], a[2], head, r_circ_m=r_circ, step_m=step_m)[1:], line[1:],
                               turn_poses(b[0], b[1], head, b[2], r_circ_m=r_circ, step_m=step_m)[1:]])
            if bool((pose_clearance_m(chk, robot, q, cap_m=margin + 1.0) >= margin + _EPS).all()):
                out.extend(q)
                break
        else:  # nothing within the window is reachable so: keep the next pose as it is (counted)
            j = i
            out.append(route[i])
            kinks += 1
        i = j + 1
    return np.array(out), kinks


def standoff_pass_oriented(grid: GridMap, path_m: np.ndarray, *, params: SprayParams = SprayParams(),
                           robot: RobotParams, unknown: str = "obstacle"):
    """The there-and-back stand-off pass of a rectangular ``robot`` along ``path_m`` (grid frame
    [m]; see the module doc), with the coverage of both routes: a :class:`core.spray.plan.PassResult`
    whose ``poses_m`` are the route's poses and ``min_clearance_m`` the least exact polygon
    clearance among them. ``unknown``: what unknown cells are for the footprint check (the safety
    profile's policy, :meth:`GridMap.resolve_unknown`)."""
    from .coverage import boom_pivot_m

    if robot.footprint is None:
        raise ValueError("standoff_pass_oriented is for a rectangular footprint (length_m and width_m)")
    boom_pivot_m(params, robot)  # a pivot off the body fails before any work
    chk = grid.resolve_unknown(unknown)
    p = np.asarray(path_m, dtype=np.float64).reshape(-1, 2)
    step = min(params.pose_step_m, 2 * grid.resolution)
    poses, _ = poses_along(p, step)
    s_mid = 0.5 * (params.standoff_m[0] + params.standoff_m[1])
    half = float(np.abs(robot.footprint.vertices_m[:, 1]).max())
    target = max(s_mid, half + robot.margin_m)
    half_w = float(np.nanmedian(grid.clearance_at(poses[:, :2]))) if len(poses) else 0.0
    max_shift = max(0.0, 3.0 * half_w)
    k = max(3, int(round(2.0 / max(params.pose_step_m, grid.resolution))) | 1)
    left = _leg(grid, chk, robot, poses, 1.0, target, max_shift, k)
    right = _leg(grid, chk, robot, poses, -1.0, target, max_shift, k)
    i, j, cross = _crossover(chk, robot, left, right, step_m=0.5 * grid.resolution, pose_step_m=step)
    back = right[: j + 1][::-1].copy()
    back[:, 2] = back[:, 2] + math.pi
    route = np.vstack([left[: i + 1], cross[1:-1], back])
    route[:, 2] = (route[:, 2] + math.pi) % (2.0 * math.pi) - math.pi
    route, kinks = _drivable(chk, robot, route, step_m=0.5 * grid.resolution, tol_rad=math.radians(TURN_TOL_DEG),
                             window=max(2, int(round(2.0 / step))))
    route[:, 2] = (route[:, 2] + math.pi) % (2.0 * math.pi) - math.pi
    cl = pose_clearance_m(chk, robot, route)
    seg = np.hypot(*np.diff(route[:, :2], axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    transit: CoverageResult = spray_coverage(grid, p, params=params, robot=robot)
    from .coverage import _scope_points

    # the coverage from poses about pose_step_m apart in motion (travel + turning at the circumscribed radius)
    dyaw = np.abs((np.diff(route[:, 2]) + math.pi) % (2.0 * math.pi) - math.pi)
    m = np.concatenate([[0.0], np.cumsum(seg + robot.circumscribed_radius_m * dyaw)])
    tick = np.floor(m / params.pose_step_m)
    keep = np.concatenate([[True], tick[1:] != tick[:-1]])
    keep[-1] = True
    spray = coverage_from_poses(grid, route[keep], params=params, pose_s_m=s[keep],
                                scope_points_m=_scope_points(grid, p), path_length_m=float(s[-1]), robot=robot)
    route.setflags(write=False)
    path = np.ascontiguousarray(route[:, :2])
    path.setflags(write=False)
    return PassResult(path_m=path, offset_m=target, min_clearance_m=float(cl.min()) if len(cl) else math.inf,
                      transit=transit, spray=spray, poses_m=route, clearance="polygon", kinks=kinks)
