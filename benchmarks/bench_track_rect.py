"""Benchmark: one DWA control step for the 1 m x 2 m rectangle (the oriented polygon checked along
the rollouts and the safety filter's manoeuvre, core/control/footprint_check.py) beside the same
step for the disc of its inscribed radius (0.5 m: the peer, what the rectangle's centre checks run
with), interleaved in the same run on the same inputs.

Scenes: the robot on the rectangle's planned path, at the tightest point of the middle of the path
(heading along it, 0.8 m/s), two movers near it: the ROS ``depot`` map (0.05 m/cell), the bundled
``tunnel:11`` (0.2 m/cell) and a generated 2.5 m roadway with a 60 degree bend (0.1 m/cell).

Each scene runs with the two movers and without them. Printed: medians [ms] over the repetitions
and rectangle / disc, the CPU time of the whole run, the load average, and the worst ratio beside
the target (the rectangle's step within 5x the disc's).

The rectangle's step is fast because the polygon is rarely measured exactly: the clearance field's
covering and inscribed discs settle most poses (core/control/footprint_bounds.py), the safety
filter's manoeuvre is asked first (it refuses cheaply) and the movers are walked by sphere tracing.

Run: ``python benchmarks/bench_track_rect.py [--repeats N]``.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from spraypath.core.control import DwaParams, RobotParams, RobotState, TrackPath, clearance_field, dwa_step  # noqa: E402
from spraypath.core.control.dwa import exact_clearance_needed_m  # noqa: E402
from spraypath.core.control.scenario import plan_for_tracking  # noqa: E402
from spraypath.core.io import load_map  # noqa: E402

RECT = RobotParams(length_m=2.0, width_m=1.0)
DISC = RobotParams(radius_m=RECT.inscribed_radius_m)
_ROS = REPO.parent / "shared" / "benchmarks" / "ros_maps"


def _bend(width_m: float = 2.5, res: float = 0.1, turn_deg: float = 60.0, leg_m: float = 6.0, room_m: float = 3.2):
    """Two 3.2 m rooms joined by a roadway ``width_m`` wide bending by ``turn_deg`` halfway (as
    tests/test_footprint_polygon.py's ``bend_roadway``): ``(grid, start, goal)``."""
    from spraypath.core.grid import GridMap

    ys, xs = np.mgrid[0:140, 0:200]
    px, py = (xs + 0.5) * res, (ys + 0.5) * res

    def seg(a, b):
        vx, vy = b[0] - a[0], b[1] - a[1]
        t = np.clip(((px - a[0]) * vx + (py - a[1]) * vy) / (vx * vx + vy * vy), 0.0, 1.0)
        return np.hypot(a[0] + t * vx - px, a[1] + t * vy - py)

    a = (2.5, 2.5)
    b = (a[0] + leg_m, a[1])
    t = math.radians(turn_deg)
    c = (b[0] + leg_m * math.cos(t), b[1] + leg_m * math.sin(t))
    free = np.minimum(seg(a, b), seg(b, c)) <= width_m / 2
    for cx, cy in (a, c):
        free |= (np.abs(px - cx) <= room_m / 2) & (np.abs(py - cy) <= room_m / 2)
    return (GridMap(~free, resolution=res, name="bend"), (int(a[0] / res), int(a[1] / res)),
            (int(c[0] / res), int(c[1] / res)))


def scene(name: str):
    if name == "depot":
        g = load_map(_ROS / "depot.yaml")
        s, t = (60, 150), (540, 150)
    elif name == "tunnel":
        g = load_map("tunnel:11")
        s, t = g.meta["start"], g.meta["goal"]
    else:
        g, s, t = _bend()
    pp = plan_for_tracking(g, s, t, robot=RECT)
    if not pp.success:
        raise SystemExit(f"{name}: no plan for the rectangle: {pp.reason}")
    path = TrackPath.from_points(pp.path_m)
    ss = np.linspace(0.2, 0.8, 200) * path.length_m
    at = float(ss[int(np.argmin(clearance_field(g).at(path.points_at(ss))))])
    p0, p1 = path.point_at(at), path.point_at(at + 0.3)
    yaw = math.atan2(p1[1] - p0[1], p1[0] - p0[0])
    state = RobotState(float(p0[0]), float(p0[1]), yaw, 0.8, 0.2)
    n = np.array([-math.sin(yaw), math.cos(yaw)])
    fwd = np.array([math.cos(yaw), math.sin(yaw)])
    movers = np.array([[*(p0 + 2.5 * fwd + 1.5 * n), *(-0.5 * n), 0.3],
                       [*(p0 + 3.5 * fwd - 1.8 * n), *(0.6 * n), 0.3]])
    return g, path, at, state, movers


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=200)
    args = ap.parse_args()
    p = DwaParams()
    print(f"DWA step, {p.n_v * p.n_omega} samples, safety filter on; x{args.repeats} interleaved; "
          f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print(f"{'scene':<14} {'res':>5} {'disc [ms]':>9} {'rect [ms]':>9} {'rect/disc':>9}  disc (v, w)    rect (v, w)")
    cpu0 = time.process_time()
    worst = 0.0
    for name, movers_on in [(n, m) for n in ("depot", "tunnel", "bend") for m in (True, False)]:
        g, path, at, state, movers = scene(name)
        if not movers_on:
            movers = movers[:0]
        f = clearance_field(g, exact_m=max(1.0, exact_clearance_needed_m(params=p, robot=RECT)))
        dd = dwa_step(state, path, movers, clearance=f, progress_s=at, robot=DISC)  # warm-up
        dr = dwa_step(state, path, movers, clearance=f, progress_s=at, robot=RECT)
        td, tr = [], []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            dwa_step(state, path, movers, clearance=f, progress_s=at, robot=DISC)
            td.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            dwa_step(state, path, movers, clearance=f, progress_s=at, robot=RECT)
            tr.append(time.perf_counter() - t0)
        md, mr = statistics.median(td) * 1e3, statistics.median(tr) * 1e3
        worst = max(worst, mr / md)
        label = f"{name}{'' if movers_on else ' (no mv)'}"
        print(f"{label:<14} {g.resolution:>5g} {md:>9.3f} {mr:>9.3f} {mr / md:>8.1f}x  ({dd.v_mps:.2f}, {dd.omega_radps:+.2f})"
              f"   ({dr.v_mps:.2f}, {dr.omega_radps:+.2f})  centre clearance {float(f.at(state.xy)):.2f} m")
    print(f"worst rect/disc {worst:.1f}x (target <= 5x); CPU {time.process_time() - cpu0:.1f} s; "
          f"load average after: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
