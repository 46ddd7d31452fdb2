"""The rectangular robot: heading-aware plan time beside the disc planner's, and whether any pose hits.

A 1.0 m x 2.0 m shotcrete carrier (``--length``/``--width``, margin 0.1 m) on the bundled maps and
the Nav2 SLAM maps of the shared benchmark maps (``../shared/benchmarks/ros_maps/``: depot and
tb3_sandbox at 5 cm, warehouse at 3 cm), each through the front door (``core.plan``: endpoint
checks, the search, the measurement of the result). Endpoints: the map's own when the rectangle fits
there, else :func:`core.safety.oriented.footprint_endpoints` (the ends of a long route, where the
rectangle can stand); the same for every planner of a map.

The named peer is **the disc planner**: the front door's default planner (adaptive A*, Eq 3-7) for
the disc inscribed in the rectangle (radius 0.5 m: the disc that passes wherever the rectangle does,
and more). Each plan runs once to warm up (kernels, tables, the map's fields), then ``--repeats``
times interleaved (disc, rectangle, disc, ...); medians of wall time and of process CPU time (the
machine is shared: CPU time is the steadier figure), and the ratio rectangle / disc of both. Also
printed: whether the covering disc (radius 1.12 m) finds a path at all, the rectangle's expansions
and the backward heuristic search's closed cells, path lengths, and the check that no pose of the
rectangle's path meets an obstacle (exact polygon clearance of every pose, uncapped, and the
motion check between poses: ``footprint_clear``). A map where the carrier fits at no two far-apart
places (the TurtleBot sandbox) is run with a TurtleBot-sized rectangle, 0.3 m x 0.45 m, instead
(marked ``*``).

``--planner pipeline`` compares the fused pipelines instead: for the rectangle the lattice, the
Q-learning repair over (cell, heading) states and the B-spline; for the disc adaptive A*, its
Q-learning repair and the B-spline.

Run: ``python benchmarks/bench_footprint.py [--repeats 5] [--maps-dir DIR] [--planner pipeline]``
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
import warnings
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from spraypath import core  # noqa: E402
from spraypath.core.clearance.polygon import poses_clearance_m  # noqa: E402
from spraypath.core.errors import PlanningError  # noqa: E402
from spraypath.core.robot import RobotParams  # noqa: E402
from spraypath.core.safety.oriented import footprint_endpoints, footprint_headings  # noqa: E402

BUNDLED = ("preset:arena", "preset:maze-128-128-2", "preset:depot", "preset:tb3_sandbox", "tunnel:7")
ROS = ("depot.yaml", "tb3_sandbox.yaml", "warehouse.yaml")
SMALL = RobotParams(length_m=0.45, width_m=0.3, margin_m=0.05)
"""The rectangle for maps too small for the carrier (a TurtleBot 3 is about 0.3 m across)."""


def _endpoints(grid, robot):
    s, g = grid.meta.get("start"), grid.meta.get("goal")
    base = grid.resolve_unknown("obstacle")
    if s is not None and g is not None:
        s, g = (int(s[0]), int(s[1])), (int(g[0]), int(g[1]))
        if all(base.is_free(c) and footprint_headings(base, robot, c).any() for c in (s, g)):
            return s, g, "map's own"
    s, g = footprint_endpoints(grid, robot=robot)
    return s, g, "chosen"


def _timed(problem):
    w0, c0 = time.perf_counter(), time.process_time()
    rep = core.plan(problem)
    return rep, time.perf_counter() - w0, time.process_time() - c0


def bench_map(name: str, grid, robot: RobotParams, repeats: int, planner: str = "adaptive") -> dict | None:
    try:
        s, g, how = _endpoints(grid, robot)
    except PlanningError as exc:
        print(f"{name}: skipped ({exc})")
        return None
    disc = RobotParams(radius_m=robot.inscribed_radius_m, margin_m=robot.margin_m)
    covering = RobotParams(radius_m=robot.circumscribed_radius_m, margin_m=robot.margin_m)
    p_disc = core.Problem(grid, s, g, robot=disc, planner=planner)
    p_rect = core.Problem(grid, s, g, robot=robot, planner=planner)
    try:
        cov_ok = core.plan(core.Problem(grid, s, g, robot=covering)).success
    except PlanningError:
        cov_ok = False  # the covering disc cannot even stand there
    core.plan(p_disc)
    core.plan(p_rect)  # warm-up: kernels, the lattice's tables, the map's fields
    dw, dc, rw, rc = [], [], [], []
    rd = rr = None
    for _ in range(repeats):
        rd, w, c = _timed(p_disc)
        dw.append(w)
        dc.append(c)
        rr, w, c = _timed(p_rect)
        rw.append(w)
        rc.append(c)
    assert rd is not None and rr is not None
    row = {"map": name, "cells": f"{grid.width}x{grid.height}", "res": grid.resolution, "ends": how,
           "disc_ms": 1e3 * statistics.median(dw), "rect_ms": 1e3 * statistics.median(rw),
           "disc_cpu": 1e3 * statistics.median(dc), "rect_cpu": 1e3 * statistics.median(rc),
           "disc_ok": rd.success, "rect_ok": rr.success, "cov_ok": cov_ok,
           "disc_len": rd.metrics.length_m if rd.success else math.nan,
           "rect_len": rr.metrics.length_m if rr.success else math.nan}
    if rr.success:
        op = rr.oriented
        exact = poses_clearance_m(op.model.map_grid, robot.footprint, op.poses_m)  # uncapped, every pose
        row.update(expanded=op.lattice.expanded, back=op.lattice.backward_closed, poses=len(op.poses_m),
                   hits=int(np.count_nonzero(exact <= 0.0)), min_clear=float(exact.min()),
                   clear=rr.footprint_clear, in_place=int(np.count_nonzero(op.lattice.in_place)))
    else:
        row.update(expanded=rr.oriented.lattice.expanded if rr.oriented is not None else 0, back=0, poses=0,
                   hits=0, min_clear=math.nan, clear=False, in_place=0, reason=rr.reason)
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--length", type=float, default=2.0, help="robot length [m] (default 2.0)")
    ap.add_argument("--width", type=float, default=1.0, help="robot width [m] (default 1.0)")
    ap.add_argument("--maps-dir", default=str(REPO.parent / "shared" / "benchmarks" / "ros_maps"))
    ap.add_argument("--planner", default="adaptive", choices=("adaptive", "pipeline"),
                    help="the front door's planner for both robots (default adaptive: the lattice for the rectangle)")
    args = ap.parse_args()
    robot = RobotParams(length_m=args.length, width_m=args.width)
    specs = [(s, s) for s in BUNDLED]
    d = Path(args.maps_dir)
    if d.is_dir():
        specs += [(f"ros:{n}", str(d / n)) for n in ROS if (d / n).exists()]
    else:
        print(f"(no shared ROS maps at {d}: bundled maps only)")
    import os

    print(f"planner {args.planner}; load average {os.getloadavg()[0]:.2f} at start")
    print(f"robot {robot.describe_footprint()}, margin {robot.margin_m} m; peer: the same planner for the inscribed disc "
          f"(radius {robot.inscribed_radius_m:.2f} m); covering disc radius {robot.circumscribed_radius_m:.2f} m; "
          f"{args.repeats} repeats")
    rows = []
    for name, spec in specs:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the SLAM maps' grey-as-free notice
            grid = core.load_map(spec)
        r = bench_map(name, grid, robot, args.repeats, args.planner)
        if r is None:
            r = bench_map(name + "*", grid, SMALL, args.repeats, args.planner)
        if r is not None:
            rows.append(r)
    hdr = (f"{'map':<24} {'cells':>10} {'res':>5} {'disc ms':>8} {'rect ms':>8} {'ratio':>6} {'disc cpu':>9} "
           f"{'rect cpu':>9} {'ratio':>6} {'cover':>5} {'expanded':>9} {'back':>8} {'len disc/rect m':>16} "
           f"{'poses':>6} {'hits':>5} {'min clr m':>9} {'clear':>6}")
    print(hdr)
    for r in rows:
        lens = f"{r['disc_len']:.1f}/{r['rect_len']:.1f}"
        print(f"{r['map']:<24} {r['cells']:>10} {r['res']:>5g} {r['disc_ms']:>8.1f} {r['rect_ms']:>8.1f} "
              f"{r['rect_ms'] / r['disc_ms']:>6.1f} {r['disc_cpu']:>9.1f} {r['rect_cpu']:>9.1f} "
              f"{r['rect_cpu'] / max(r['disc_cpu'], 1e-9):>6.1f} {'yes' if r['cov_ok'] else 'no':>5} "
              f"{r['expanded']:>9} {r['back']:>8} {lens:>16} {r['poses']:>6} {r['hits']:>5} {r['min_clear']:>9.3f} "
              f"{str(r['clear']):>6}" + (f"  ({r['reason']})" if "reason" in r else ""))
    slam = [r for r in rows if r["map"].startswith("ros:") and r["res"] == 0.05 and r["rect_ok"]]
    if slam:
        print(f"5 cm SLAM maps: rectangle / disc median wall {statistics.median(r['rect_ms'] / r['disc_ms'] for r in slam):.1f}x, "
              f"CPU {statistics.median(r['rect_cpu'] / max(r['disc_cpu'], 1e-9) for r in slam):.1f}x (target <= 5x)")
    print(f"poses meeting an obstacle, all maps: {sum(r['hits'] for r in rows)} of {sum(r['poses'] for r in rows)}")
    print(f"load average {os.getloadavg()[0]:.2f} at the end")


if __name__ == "__main__":
    main()
