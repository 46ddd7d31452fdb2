"""``spraypath plan MAP --start X,Y --goal X,Y``: plan one path, print its metrics, write JSON.

MAP may be a ROS 2 bag (``--map-topic``, ``--map-time``); ``--out-bag DIR`` writes the map, the
smoothed curve and the cell path as a ROS 2 bag (:func:`core.export_bag.write_plan_bag`).

Exit status: 0 on a path, 1 when the planner finds none (the reason is printed), 2 for a bad map,
a blocked or off-map start/goal, or a bad option (one line on stderr, via ``studio.cli``).
"""

from __future__ import annotations

import argparse
import sys

from ._bagopts import add_bag_out_options, add_map_source_options, check_bag_out

class _PlannerNames:
    """The ``--planner`` choices: the names of the core's planner registry
    (:func:`core.planners.planner_names`), read when argparse first needs them, so building the
    parser (``spraypath --help``, every other command) does not import the planners."""

    def __iter__(self):
        from spraypath.core.planners import planner_names

        return iter(planner_names())

    def __contains__(self, name: object) -> bool:
        return name in tuple(self)


PLANNER_CHOICES = _PlannerNames()


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "plan",
        help="plan a path on a map and print its metrics",
        description="Plan a path from START to GOAL (grid cells x,y) on MAP and print the metrics the "
        "paper's Tables 4-5 report. With --out, write the result as JSON (planner, success, reason, "
        "cells, points_m, poses_m, metrics, safety, robot, footprint_clear). Safety is measured for the robot's "
        "footprint in metres by default (--safety robot); --safety paper uses the paper's grid-cell "
        "definitions. --robot-length/--robot-width make the robot a rectangle with a heading, planned in "
        "(x, y, heading). Outputs in metres are in the map frame (the origin's yaw applied).",
    )
    p.add_argument("map", metavar="MAP",
                   help="a map file (.map, .yaml, .png, .pgm, .npz), a ROS 2 bag (directory, .mcap, .db3), "
                        "random:SIZE:DENSITY:SEED, or tunnel:SEED")
    p.add_argument("--start", metavar="X,Y", help="start cell (default: the map's own start, if it has one)")
    p.add_argument("--goal", metavar="X,Y", help="goal cell (default: the map's own goal, if it has one)")
    p.add_argument("--planner", choices=PLANNER_CHOICES, default="adaptive", metavar="NAME",
                   help="planner, one of %(choices)s (default %(default)s); pipeline = adaptive A* + Q-learning "
                        "+ B-spline")
    p.add_argument("--corner-cut", action="store_true",
                   help="let diagonal moves pass one blocked orthogonal cell (the paper's traditional A* does)")
    p.add_argument("--out", metavar="FILE.json", help="write the result as JSON")
    from ._params import add_param_options

    add_param_options(p, "plan")

    add_bag_out_options(p, "/map, /plan (the smoothed curve) and /plan_cells (the cell path)")
    add_map_source_options(p)
    p.set_defaults(func=run)


def parse_cell(text: str, name: str) -> tuple[int, int]:
    """``"12,7"`` -> ``(12, 7)``; ValueError naming the option otherwise."""
    parts = text.replace(" ", "").split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        return int(parts[0]), int(parts[1])
    except ValueError:
        raise ValueError(f"--{name} must be two integers X,Y (grid cells), got {text!r}") from None


def problem_from_sections(grid, start, goal, sec: dict, *, planner: str, corner_cut: bool = False):
    """The front door's :class:`core.api.Problem` from the CLI's parameter sections (``--set``,
    ``--params``, ``--robot-radius``, ...): the same problem the Python API and the studio build."""
    import dataclasses

    from spraypath.core.api import Problem

    adaptive, astar = sec["adaptive"], sec["astar"]
    if corner_cut:
        if sec["safety"].profile == "robot":
            raise ValueError("--corner-cut needs --safety paper: in the robot profile a diagonal move keeps the "
                             "footprint clear only with both cells beside it free")
        adaptive = dataclasses.replace(adaptive, corner_cutting=True)
        astar = dataclasses.replace(astar, corner_cutting=True)
    params = dataclasses.replace(sec["pipeline"], adaptive=adaptive, traditional=astar, qlearning=sec["qlearning"],
                                 bspline=sec["bspline"], lattice=sec["lattice"])
    return Problem(grid, start, goal, planner=planner, robot=sec["robot"], safety=sec["safety"], params=params)


def _run_planner(grid, start, goal, args, sec: dict):
    """Plan through the front door (:func:`core.api.plan`); returns the result's JSON dict (metres in
    the map frame)."""
    from spraypath.core.api import plan

    return plan(problem_from_sections(grid, start, goal, sec, planner=args.planner,
                                      corner_cut=args.corner_cut)).to_dict()


def _fmt(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.4g}" if abs(v) < 1e-3 and v != 0 else f"{v:.3f}"
    return str(v)


def metrics_table(metrics: dict) -> str:
    """The metrics as aligned ``name  value`` lines."""
    units = {
        "length_cells": "cells", "length_m": "m", "time_s": "s", "min_clearance_cells": "cells",
        "min_clearance_m": "m", "mean_turn_deg": "deg", "max_turn_deg": "deg",
    }
    width = max(len(k) for k in metrics)
    return "\n".join(f"  {k:<{width}}  {_fmt(v)} {units.get(k, '')}".rstrip() for k, v in metrics.items())


def run(args: argparse.Namespace) -> int:
    from ._params import (check_endpoints_for_cli, endpoints_for_cli, list_params, load_map_for_cli, params_from_args,
                          scale_hint, scale_text)

    if args.list_params:
        print(list_params("plan"))
        return 0
    sec = params_from_args(args, "plan")
    out_bag = check_bag_out(args)  # a bad --out-bag fails before any work
    grid = load_map_for_cli(args, "plan")
    start, goal, note = endpoints_for_cli(grid, args.start, args.goal, robot=sec["robot"], parse_cell=parse_cell)
    if note:
        print(note, file=sys.stderr)
    check_endpoints_for_cli(grid, start, goal, safety=sec["safety"], robot=sec["robot"],
                            lattice=sec["lattice"])  # before any work
    from spraypath.core.warmup import warmup_plan

    # Compile (fresh install) or cache-load the kernels of this plan first (those only), so time_s
    # is the search's own.
    pb = problem_from_sections(grid, start, goal, sec, planner=args.planner, corner_cut=args.corner_cut)
    t_warm = warmup_plan(args.planner, robot=pb.robot, safety=pb.safety, params=pb.params)
    if t_warm > 3.0:
        print(f"(compiled the numba kernels in {t_warm:.0f} s; later runs load them from the cache)", file=sys.stderr)
    data = _run_planner(grid, start, goal, args, sec)
    rb = sec["robot"]
    print(f"map      {grid.name or args.map}: {grid.width} x {grid.height} cells, {scale_text(grid)}"
          + (f", {grid.unknown_fraction:.0%} unknown" if grid.has_unknown else ""))
    print(f"planner  {data.get('planner', args.planner)}   start {list(start)} -> goal {list(goal)}")
    print(f"safety   {sec['safety'].profile} profile: robot {rb.describe_footprint()} + margin {rb.margin_m:.2f} m"
          if sec["safety"].profile == "robot" else "safety   paper profile (grid-cell definitions)")
    for n in data.get("notes") or ():
        print(f"note     {n}")
    if args.out:
        from spraypath.core.export import document_to_json
        from spraypath.core.io.atomic import atomic_write_text

        atomic_write_text(args.out, document_to_json(data))  # a full disk keeps the previous file
    if not data["success"]:
        print(f"no path: {data['reason']}{scale_hint(grid)}", file=sys.stderr)
        if args.out:
            print(f"wrote    {args.out}")
        if out_bag is not None:
            print(f"no bag written to {out_bag}: there is no path", file=sys.stderr)
        return 1
    print(metrics_table(data["metrics"]))
    if data.get("smoothed_min_clearance_m") is not None:
        print(f"  {'smoothed_min_clearance_m':<19}  {data['smoothed_min_clearance_m']:.3f} m")
    print(f"  footprint_clear      {data.get('footprint_clear')}")
    if args.out:
        print(f"wrote    {args.out}")
    if out_bag is not None:
        from spraypath.core.export import followed_path_m
        from spraypath.core.export_bag import write_plan_bag

        poses = data.get("poses_m") or []  # [x, y, yaw] of the followed path, map frame: the robot's heading
        if len(poses) >= 2:
            import numpy as np

            q = np.asarray(poses, np.float64).reshape(-1, 3)
            counts = write_plan_bag(out_bag, grid, curve_m=q[:, :2], yaw_rad=q[:, 2], cells=data["cells"],
                                    curve_frame="map", storage=args.bag_format)
        else:
            counts = write_plan_bag(out_bag, grid, curve_m=followed_path_m(data), cells=data["cells"],
                                    curve_frame="map", storage=args.bag_format)
        print(f"wrote    {out_bag} ({args.bag_format} bag: {', '.join(counts)})")
    return 0
