"""``spraypath spray MAP``: what a path lets the shotcrete robot spray, and where it must stop.

    spraypath spray MAP [--plan PLAN.json | --start X,Y --goal X,Y] [--reach-m MIN,MAX]
                        [--standoff-m MIN,MAX] [--pass transit|standoff] [--out SPRAY.json]
                        [--csv STATIONS.csv]

The path is the smoothed curve of a ``spraypath plan --planner pipeline --out PLAN.json`` (its
``points_m`` otherwise), or, without ``--plan``, the pipeline's curve from START to GOAL (default:
the map's own). ``--pass standoff`` drives a there-and-back pass that keeps the best stand-off from
each rib instead, and compares it with the transit path. ``--out`` writes the report as JSON
(``coverage``, ``area_coverage``, ``wall_length_m``, ``covered_length_m``, ``uncovered``,
``stations``, ``time_s``, ``params``, ...); ``--csv`` one row per spray station. Exit status 0 on
success, 1 when no path is found, 2 for bad input (one line on stderr).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "spray",
        help="spray coverage of a path: what the nozzle reaches, spray stations, what is missed",
        description="Which rib and roof stretches the robot can spray from a path (line of sight, reach, "
        "incidence), a plan of spray stations (greedy set cover with a lower bound), the time (driving + "
        "spraying) and material, and the uncovered stretches in metres. Exit 0 on success, 1 when no "
        "path is found, 2 on bad input.",
    )
    p.add_argument("map", metavar="MAP",
                   help="a map file (.map, .yaml, .png, .pgm, .npz), random:SIZE:DENSITY:SEED, or tunnel:SEED")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--plan", metavar="PLAN.json", help="the path from `spraypath plan --out` (smoothed_m, else points_m)")
    p.add_argument("--start", metavar="X,Y", help="start cell (default: the map's own start)")
    p.add_argument("--goal", metavar="X,Y", help="goal cell (default: the map's own goal)")
    p.add_argument("--reach-m", metavar="MIN,MAX", help="nozzle-to-surface distances the jet sprays [m] (default 0.5,3.5)")
    p.add_argument("--standoff-m", metavar="MIN,MAX", help="best stand-off range [m] (default 1.0,1.5)")
    p.add_argument("--wall-height-m", metavar="H", type=float, help="rib height, floor to the roof's spring line [m] (default 2.5)")
    p.add_argument("--pass", dest="route", choices=("transit", "standoff"), default="transit",
                   help="transit: spray from the planned path; standoff: a there-and-back pass at the best stand-off")
    p.add_argument("--out", metavar="SPRAY.json", help="write the spray report as JSON")
    p.add_argument("--csv", metavar="STATIONS.csv", help="write the spray stations as CSV")
    from ._bagopts import add_bag_out_options, add_map_source_options

    add_bag_out_options(p, "/map, /plan, the stations (/spray/stations) and the coverage by quality (/spray/coverage) as markers")
    add_map_source_options(p)
    from ._params import add_param_options

    add_param_options(p, "spray")
    p.set_defaults(func=run)


def _pair(text: str | None, name: str) -> tuple[float, float] | None:
    if text is None:
        return None
    parts = text.replace(" ", "").split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        a, b = float(parts[0]), float(parts[1])
    except ValueError:
        raise ValueError(f"--{name} must be two numbers MIN,MAX in metres, got {text!r}") from None
    if not (math.isfinite(a) and math.isfinite(b)) or a < 0 or b < a or b <= 0:
        raise ValueError(f"--{name} must be finite metres with 0 <= MIN <= MAX and MAX > 0, got {text!r}")
    return (a, b)


def write_atomic(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically (:func:`core.io.atomic.atomic_write_text`)."""
    from spraypath.core.io.atomic import atomic_write_text

    atomic_write_text(path, text, newline="")


def _check_out(path: str | None, suffix: str, name: str) -> None:
    if path is None:
        return
    p = Path(path)
    if p.suffix.lower() != suffix:
        raise ValueError(f"--{name} must name a {suffix} file, got {path!r}")
    if not (p.parent if str(p.parent) else Path(".")).is_dir():
        raise ValueError(f"--{name} {path}: folder {p.parent} does not exist")


def run(args: argparse.Namespace) -> int:

    from spraypath.core.spray import SprayParams, stations_csv

    from ._params import endpoints_for_cli, list_params, load_map_for_cli, params_from_args
    from spraypath.core.export import document_to_json as to_json
    from spraypath.core.io.plan_file import read_plan_path

    from .plan import parse_cell

    if args.list_params:
        print(list_params("spray"))
        return 0
    reach = _pair(args.reach_m, "reach-m")
    standoff = _pair(args.standoff_m, "standoff-m")
    _check_out(args.out, ".json", "out")
    _check_out(args.csv, ".csv", "csv")
    from ._bagopts import check_bag_out

    out_bag = check_bag_out(args)  # a bad --out-bag fails before any work
    kw = {}
    if reach is not None:
        kw["reach_m"] = reach
    if standoff is not None:
        kw["standoff_m"] = standoff
    if args.wall_height_m is not None:
        kw["wall_height_m"] = args.wall_height_m
    params = SprayParams(**kw)
    sec = params_from_args(args, "spray")
    if args.plan and (args.start or args.goal):
        raise ValueError("give either --plan or --start/--goal, not both")
    grid = load_map_for_cli(args, "spray")
    from spraypath.core.warmup import warmup

    t_warm = warmup("pipeline")
    if t_warm > 3.0:
        print(f"(compiled the numba kernels in {t_warm:.0f} s; later runs load them from the cache)", file=sys.stderr)
    robot = sec["robot"]
    from spraypath.core.api import spray
    from spraypath.core.errors import NoPath
    from .plan import problem_from_sections

    if args.plan:
        path = read_plan_path(args.plan, grid, what=f"--plan {args.plan}")
        source = f"plan {args.plan}"
        ends = [tuple(int(v) for v in grid.world_to_cell(path[i])) for i in (0, -1)]
        problem = problem_from_sections(grid, ends[0], ends[1], sec, planner="pipeline")
        sprayed = spray(problem, path_m=path, params=params, route=args.route)
    else:
        start, goal, note = endpoints_for_cli(grid, args.start, args.goal, robot=robot, parse_cell=parse_cell)
        if note:
            print(note, file=sys.stderr)
        problem = problem_from_sections(grid, start, goal, sec, planner="pipeline")
        try:
            sprayed = spray(problem, params=params, route=args.route)
        except NoPath as exc:  # a planning failure is exit 1 with its reason, as plan's
            print(f"no path: {exc.reason}", file=sys.stderr)
            return 1
        source = f"pipeline {list(start)} -> {list(goal)}"
    cov, plan = sprayed.coverage, sprayed.stations
    data = sprayed.to_dict()
    print(f"map       {grid.name or args.map}: {grid.width} x {grid.height} cells, {grid.resolution:g} m/cell")
    print(f"path      {source}; route {args.route}, {cov.path_length_m:.1f} m, {len(cov.poses)} poses")
    sec = cov.surfaces.section
    roof = f"arch span {sec.span_m:.1f} m rise {sec.rise_m:.1f} m ({sec.source})" if sec.rise_m > 0 else "no roof arch"
    print(f"surfaces  rib {cov.wall_length_m:.1f} m, wall {sec.wall_height_m:g} m, {roof}; "
          f"bands {', '.join(b.name for b in cov.surfaces.bands)}")
    print(f"coverage  {cov.coverage:.1%} of the rib length ({cov.covered_length_m:.1f} m), {cov.area_coverage:.1%} of "
          f"the area ({cov.covered_area_m2:.1f} of {cov.area_m2:.1f} m^2); good quality {cov.good_area_fraction:.1%}")
    print(f"uncovered {cov.uncovered_length_m:.1f} m in {len(cov.uncovered)} stretches")
    print(f"stations  {len(plan.stations)} (lower bound {plan.lower_bound}); time {plan.time_s / 60:.1f} min = drive "
          f"{plan.drive_s / 60:.1f} + set-up {plan.setup_s / 60:.1f} + spray {plan.spray_s / 60:.1f}; material "
          f"{plan.material_m3:.2f} m^3")
    if "compare" in data:
        t, s = data["compare"]["transit"], data["compare"]["standoff"]
        print(f"compare   transit: {t['coverage']:.1%} coverage, {t['good_area_fraction']:.1%} good, {t['length_m']:.1f} m"
              f"  |  standoff pass: {s['coverage']:.1%}, {s['good_area_fraction']:.1%} good, {s['length_m']:.1f} m")
    if args.out:
        write_atomic(args.out, to_json(data))
        print(f"wrote     {args.out}")
    if args.csv:
        write_atomic(args.csv, stations_csv(cov, plan))
        print(f"wrote     {args.csv}")
    if out_bag is not None:
        from spraypath.core.export_bag import write_spray_bag

        counts = write_spray_bag(out_bag, grid, cov, plan, storage=args.bag_format)
        print(f"wrote     {out_bag} ({args.bag_format} bag: {', '.join(counts)})")
    return 0
