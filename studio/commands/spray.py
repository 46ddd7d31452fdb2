"""``spraypath spray MAP``: what a path lets the shotcrete robot spray, and where it must stop.

    spraypath spray MAP [--plan PLAN.json | --start X,Y --goal X,Y] [--reach-m MIN,MAX]
                        [--standoff-m MIN,MAX] [--pass transit|standoff] [--boom-setback-m M] [--out SPRAY.json]
                        [--csv STATIONS.csv]

The path is the smoothed curve of a ``spraypath plan --planner pipeline --out PLAN.json`` (its
``points_m`` otherwise), or, without ``--plan``, the pipeline's curve from START to GOAL (default:
the map's own). ``--pass standoff`` drives a there-and-back pass that keeps the best stand-off from
each rib instead, and compares it with the transit path; a rectangular robot
(``--robot-length``/``--robot-width``) drives it with its heading, turning round in place at the far
end, every pose keeping the footprint polygon's clearance above the margin, and its boom pivot sits
``--boom-setback-m`` behind its front edge. ``--out`` writes the report as JSON
(``coverage``, ``area_coverage``, ``wall_length_m``, ``covered_length_m``, ``uncovered``,
``stations``, ``time_s``, ``params``, ...); ``--csv`` one row per spray station. Exit status 0 on
success, 1 when no path is found, 2 for bad input (one line on stderr).

MAP may be a 3-D scan (``.ply``, ``.obj``, ``.stl``, ``.glb``, ``.xyz``; ``--unit``, ``--up``,
``--resolution``): the path is planned on its grid and the scan's own faces are sprayed (3-D line of
sight, real stand-off and incidence), and the report adds ``thickness`` (``fill_m3``, ``layer_m3``,
``underbreak_m2``, the patches to scale) to the design profile of ``--design-profile FILE`` (else
the roadway's median cross-section, as the report says); the CSV adds each station's fill and layer.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any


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
    p.add_argument("--boom-setback-m", metavar="M", type=float, default=None,
                   help="rectangular robot (--robot-length/--robot-width): the boom pivot sits this far behind the "
                        "body's front edge, on its centreline [m] (default 0.3); the disc's is 0.3 m ahead of its centre")
    p.add_argument("--pass", dest="route", choices=("transit", "standoff"), default="transit",
                   help="transit: spray from the planned path; standoff: a there-and-back pass at the best stand-off")
    p.add_argument("--out", metavar="SPRAY.json", help="write the spray report as JSON")
    p.add_argument("--csv", metavar="STATIONS.csv", help="write the spray stations as CSV")
    g = p.add_argument_group("3-D scans (MAP a .ply, .obj, .stl, .glb or .xyz scan)")
    g.add_argument("--design-profile", metavar="FILE",
                   help="the design cross-section: v,z lines [m] (CSV/text) or JSON {points: [[v, z], ...]} or "
                        "{arch: {span_m, wall_height_m, rise_m}} (default: the roadway's median cross-section)")
    g.add_argument("--unit", choices=("m", "mm"), default="m", help="the scan's unit (default m)")
    g.add_argument("--up", choices=("z", "y"), default="z", help="the scan's up axis (default z)")
    g.add_argument("--layer-m", metavar="T", type=float, default=None,
                   help="shotcrete layer thickness inside the design profile [m] (default 0.1)")
    g.add_argument("--tolerance-m", metavar="M", type=float, default=None,
                   help="deviation from the design profile counted as on it [m] (default 0.03)")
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
    kw: dict[str, Any] = {}  # SprayParams' keyword arguments, of several types
    if reach is not None:
        kw["reach_m"] = reach
    if standoff is not None:
        kw["standoff_m"] = standoff
    if args.wall_height_m is not None:
        kw["wall_height_m"] = args.wall_height_m
    if args.boom_setback_m is not None:
        kw["boom_setback_m"] = args.boom_setback_m
    scan_file = _is_scan(args.map)
    if args.layer_m is not None:
        kw["layer_thickness_m"] = args.layer_m
    if scan_file and args.wall_height_m is not None:
        raise ValueError("--wall-height-m is for 2-D maps: a scan has its real ribs and roof")
    params = SprayParams(**kw)
    sec = params_from_args(args, "spray")
    if scan_file:
        if args.route != "transit":
            raise ValueError("--pass standoff is for 2-D maps; a scan is sprayed from the planned path (--pass transit)")
        if out_bag is not None:
            raise ValueError("--out-bag is for 2-D maps; write a scan's report with --out and --csv")
        return _run_scan(args, params, sec)
    if args.design_profile or args.tolerance_m is not None:
        raise ValueError("--design-profile and --tolerance-m need a 3-D scan as MAP")
    if args.plan and (args.start or args.goal):
        raise ValueError("give either --plan or --start/--goal, not both")
    grid = load_map_for_cli(args, "spray")
    from spraypath.core.warmup import warmup

    t_warm = warmup("pipeline")
    if t_warm > 3.0:
        print(f"(compiled the numba kernels in {t_warm:.0f} s; later runs load them from the cache)", file=sys.stderr)
    robot = sec["robot"]
    from spraypath.core.api import Problem, spray
    from spraypath.core.errors import NoPath
    from .plan import problem_from_sections

    if args.plan:
        path = read_plan_path(args.plan, grid, what=f"--plan {args.plan}")
        source = f"plan {args.plan}"
        ends = Problem.for_path(grid, path)
        problem = problem_from_sections(grid, ends.start, ends.goal, sec, planner="pipeline")
        try:
            sprayed = spray(problem, path_m=path, params=params, route=args.route)
        except NoPath as exc:  # e.g. no place along the path to turn a rectangle round: exit 1
            print(f"no route: {exc}", file=sys.stderr)
            return 1
    else:
        start, goal, note = endpoints_for_cli(grid, args.start, args.goal, robot=robot, parse_cell=parse_cell)
        if note:
            print(note, file=sys.stderr)
        problem = problem_from_sections(grid, start, goal, sec, planner="pipeline")
        try:
            sprayed = spray(problem, params=params, route=args.route)
        except NoPath as exc:  # a planning failure is exit 1 with its reason, as plan's
            from ._params import scale_hint

            print(f"no path: {exc.reason}{scale_hint(grid)}", file=sys.stderr)
            return 1
        source = f"pipeline {list(start)} -> {list(goal)}"
    cov, plan = sprayed.coverage, sprayed.stations
    data = sprayed.to_dict()
    from ._params import scale_text

    print(f"map       {grid.name or args.map}: {grid.width} x {grid.height} cells, {scale_text(grid)}")
    print(f"path      {source}; route {args.route}, {cov.path_length_m:.1f} m, {len(cov.poses)} poses")
    section = cov.surfaces.section
    roof = (f"arch span {section.span_m:.1f} m rise {section.rise_m:.1f} m ({section.source})" if section.rise_m > 0
            else "no roof arch")
    print(f"surfaces  rib {cov.wall_length_m:.1f} m, wall {section.wall_height_m:g} m, {roof}; "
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


def _is_scan(spec: str) -> bool:
    from spraypath.core.scan.headers import MESH_SUFFIXES, POINT_SUFFIXES

    p = Path(spec)
    return p.suffix.lower() in MESH_SUFFIXES + POINT_SUFFIXES and p.is_file()


def _run_scan(args: argparse.Namespace, params, sec: dict) -> int:
    """``spray`` on a 3-D scan (see the module docstring)."""
    from spraypath.core.errors import NoPath
    from spraypath.core.export import document_to_json as to_json
    from spraypath.core.io.limits import max_cells
    from spraypath.core.io.plan_file import read_plan_path
    from spraypath.core.api import spray_scan
    from spraypath.core.scan import GridParams, ThicknessParams, load_profile, load_scan, prepare_scan
    from spraypath.core.warmup import warmup

    from ._params import endpoints_for_cli
    from .plan import parse_cell, problem_from_sections
    from .scan import check_resolution

    from ._params import map_resolution

    given = map_resolution(args)  # --resolution: for a scan, the grid's cell [m]
    res = check_resolution(given if given is not None else 0.1)
    design = load_profile(args.design_profile) if args.design_profile else None
    tkw: dict[str, Any] = {"layer_thickness_m": params.layer_thickness_m}
    if args.tolerance_m is not None:
        tkw["tolerance_m"] = args.tolerance_m
    tparams = ThicknessParams(**tkw)
    if args.plan and (args.start or args.goal):
        raise ValueError("give either --plan or --start/--goal, not both")
    scan = load_scan(args.map, unit=args.unit, up=args.up)
    prepared = prepare_scan(scan, grid=GridParams(resolution_m=res), max_cells=max_cells())
    grid = prepared.grid
    t_warm = warmup("pipeline")
    if t_warm > 3.0:
        print(f"(compiled the numba kernels in {t_warm:.0f} s; later runs load them from the cache)", file=sys.stderr)
    if args.plan:
        path = read_plan_path(args.plan, grid, what=f"--plan {args.plan}")
        result = spray_scan(prepared, design=design, params=params, thickness=tparams, path_m=path,
                            robot=sec["robot"], safety=sec["safety"])
        source = f"plan {args.plan}"
    else:
        start, goal, note = endpoints_for_cli(grid, args.start, args.goal, robot=sec["robot"], parse_cell=parse_cell)
        if note:
            print(note, file=sys.stderr)
        problem = problem_from_sections(grid, start, goal, sec, planner="pipeline")
        try:
            result = spray_scan(prepared, problem.start, problem.goal, design=design, params=params, thickness=tparams,
                                robot=problem.robot, safety=problem.safety, stages=problem.params)
        except NoPath as exc:
            print(f"no path: {exc.reason}", file=sys.stderr)
            return 1
        source = f"pipeline {list(start)} -> {list(goal)}"
    data = result.to_dict()
    th = data["thickness"]
    cov = result.coverage
    print(f"scan      {args.map}: {scan.describe()}")
    print(f"grid      {grid.width} x {grid.height} cells, {grid.resolution:g} m/cell, {grid.unknown_fraction:.1%} unknown")
    print(f"path      {source}; {cov.path_length_m:.1f} m, {len(cov.poses)} poses; {cov.rays:,} rays ({cov.engine})")
    print(f"coverage  {cov.area_coverage:.1%} of {cov.area_m2:.1f} m^2 of rib and roof ({len(cov.targets):,} faces); "
          f"good quality {cov.good_area_fraction:.1%}")
    print(f"design    {result.design_note}")
    print(f"thickness fill {th['fill_m3']:.2f} m^3 + layer {th['layer_m3']:.2f} m^3 ({th['layer_thickness_m']:g} m) = "
          f"{th['total_m3']:.2f} m^3; over-break {th['overbreak_m2']:.1f} m^2 (max {th['max_overbreak_m']:.2f} m)")
    print(f"scale     under-break {th['underbreak_m2']:.2f} m^2 in {len(th['scale'])} patches "
          f"(max {th['max_underbreak_depth_m']:.2f} m deep, {th['underbreak_m3']:.3f} m^3): scale before spraying")
    st = result.stations
    print(f"stations  {len(st.stations)} (lower bound {st.lower_bound}); time {st.time_s / 60:.1f} min = drive "
          f"{st.drive_s / 60:.1f} + set-up {st.setup_s / 60:.1f} + spray {st.spray_s / 60:.1f}; material "
          f"{st.material_m3:.2f} m^3")
    if args.out:
        write_atomic(args.out, to_json(data))
        print(f"wrote     {args.out}")
    if args.csv:
        write_atomic(args.csv, result.stations_csv())
        print(f"wrote     {args.csv}")
    return 0
