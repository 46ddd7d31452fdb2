"""``spraypath plan MAP --start X,Y --goal X,Y``: plan one path, print its metrics, write JSON.

MAP may be a ROS 2 bag (``--map-topic``, ``--map-time``); ``--out-bag DIR`` writes the map, the
smoothed curve and the cell path as a ROS 2 bag (:func:`core.export_bag.write_plan_bag`).

Exit status: 0 on a path, 1 when the planner finds none (the reason is printed), 2 for a bad map,
a blocked or off-map start/goal, or a bad option (one line on stderr, via ``studio.cli``).
"""

from __future__ import annotations

import argparse
import json
import sys

from ._bagopts import add_bag_out_options, add_map_source_options, check_bag_out, map_source_kwargs

PLANNER_CHOICES = ("traditional", "adaptive", "fixed5", "fixed8", "fixed13", "fixed16", "pipeline")


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "plan",
        help="plan a path on a map and print its metrics",
        description="Plan a path from START to GOAL (grid cells x,y) on MAP and print the metrics the "
        "paper's Tables 4-5 report. With --out, write the result as JSON (planner, success, reason, "
        "cells, points_m, metrics).",
    )
    p.add_argument("map", metavar="MAP",
                   help="a map file (.map, .yaml, .png, .pgm, .npz), a ROS 2 bag (directory, .mcap, .db3), "
                        "random:SIZE:DENSITY:SEED, or tunnel:SEED")
    p.add_argument("--start", metavar="X,Y", help="start cell (default: the map's own start, if it has one)")
    p.add_argument("--goal", metavar="X,Y", help="goal cell (default: the map's own goal, if it has one)")
    p.add_argument("--planner", choices=PLANNER_CHOICES, default="adaptive",
                   help="planner (default adaptive); pipeline = adaptive A* + Q-learning + B-spline")
    p.add_argument("--corner-cut", action="store_true",
                   help="let diagonal moves pass one blocked orthogonal cell (the paper's traditional A* does)")
    p.add_argument("--out", metavar="FILE.json", help="write the result as JSON")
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


def _endpoint(args_value: str | None, grid, name: str) -> tuple[int, int]:
    if args_value is not None:
        return parse_cell(args_value, name)
    meta = grid.meta.get(name)
    if meta is None:
        raise ValueError(f"no --{name} given and the map {grid.name or ''} has no {name} of its own; pass --{name} X,Y")
    return int(meta[0]), int(meta[1])


def _run_planner(grid, start, goal, args):
    if args.planner == "pipeline":
        try:
            from core.safety.pipeline import run_pipeline
        except ImportError:
            raise ValueError("pipeline not available (core.safety.pipeline is not installed yet)") from None
        from core.planners import AdaptiveAStarParams, AStarParams
        from core.safety import PipelineParams

        cut = bool(args.corner_cut)
        params = PipelineParams(adaptive=AdaptiveAStarParams(corner_cutting=cut), traditional=AStarParams(corner_cutting=cut))
        return run_pipeline(grid, start, goal, params=params)
    from core.planners import AdaptiveAStarParams, AStarParams, plan

    if args.planner == "adaptive":
        params = AdaptiveAStarParams(corner_cutting=args.corner_cut)
    else:
        params = AStarParams(corner_cutting=args.corner_cut)
    return plan(grid, start, goal, planner=args.planner, params=params)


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


def to_json(data: dict) -> str:
    """JSON with one top-level key per line and each value compact (paths stay readable)."""
    lines = [f" {json.dumps(k)}: {json.dumps(v, separators=(', ', ': '))}" for k, v in data.items()]
    return "{\n" + ",\n".join(lines) + "\n}\n"


def run(args: argparse.Namespace) -> int:
    from core.io import load_map

    out_bag = check_bag_out(args)  # a bad --out-bag fails before any work
    grid = load_map(args.map, **map_source_kwargs(args))
    start = _endpoint(args.start, grid, "start")
    goal = _endpoint(args.goal, grid, "goal")
    from core.warmup import warmup

    # Compile (fresh install) or cache-load the kernels first, so time_s is the search's own.
    t_warm = warmup("pipeline" if args.planner == "pipeline" else "planners")
    if t_warm > 3.0:
        print(f"(compiled the numba kernels in {t_warm:.0f} s; later runs load them from the cache)", file=sys.stderr)
    result = _run_planner(grid, start, goal, args)
    data = result.to_dict()
    print(f"map      {grid.name or args.map}: {grid.width} x {grid.height} cells, {grid.resolution:g} m/cell")
    print(f"planner  {data.get('planner', args.planner)}   start {list(start)} -> goal {list(goal)}")
    if args.out:
        with open(args.out, "w", encoding="utf-8") as fh:
            fh.write(to_json(data))
    if not data["success"]:
        print(f"no path: {data['reason']}", file=sys.stderr)
        if args.out:
            print(f"wrote    {args.out}")
        if out_bag is not None:
            print(f"no bag written to {out_bag}: there is no path", file=sys.stderr)
        return 1
    print(metrics_table(data["metrics"]))
    if args.out:
        print(f"wrote    {args.out}")
    if out_bag is not None:
        from core.export_bag import write_plan_bag

        counts = write_plan_bag(out_bag, grid, curve_m=plan_curve_m(result), cells=plan_cells(result),
                                storage=args.bag_format)
        print(f"wrote    {out_bag} ({args.bag_format} bag: {', '.join(counts)})")
    return 0


def plan_curve_m(result):
    """The path a robot follows, in metres: the pipeline's smoothed curve when there is one, else
    the centres of the cell path."""
    sm = getattr(result, "smoothed_m", None)
    if sm is not None and len(sm) >= 2:
        return sm
    return result.final_path_m if hasattr(result, "final_path_m") else result.path_m


def plan_cells(result):
    """The cell path (the pipeline's final one, or the planner's)."""
    return result.final_path_cells if hasattr(result, "final_path_cells") else result.path_cells
