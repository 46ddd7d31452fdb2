"""``spraypath track``: plan, add the paper's Section 4.4 obstacles, and track the path with DWA.

    spraypath track MAP [--start X,Y] [--goal X,Y] [--seed N] [--out FILE.json] [--out-bag DIR]

MAP is anything ``core.io.load_map`` reads (a file, ``random:SIZE:DENSITY:SEED``, ``tunnel:SEED``,
``preset:NAME``, a ROS 2 bag with ``--map-topic``/``--map-time``). Start and goal are cells ``x,y`` (column, row); they default to the map's own
(``meta["start"]``, ``meta["goal"]``). Prints the metrics and events; ``--out`` writes the
trajectory, events, metrics, obstacles and plans as JSON; ``--out-bag`` the run as a ROS 2 bag
(:func:`core.export_bag.write_track_bag`: /map, /plan, /odom, /tf, /cmd_vel, /obstacles). Exit status 0 when the robot reached the
goal, 1 when the run failed (no plan, collision, stuck, timeout), 2 on bad input.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path

from ._bagopts import add_bag_out_options, add_map_source_options, check_bag_out


def _cell(text: str | None, name: str):
    if text is None:
        return None
    parts = text.replace(" ", "").split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        return (int(parts[0]), int(parts[1]))
    except ValueError:
        raise ValueError(f"{name} must be a cell X,Y (two integers: column, row), got {text!r}") from None


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "track",
        help="track the planned path with DWA past a moving and an unknown obstacle (paper Sec 4.4)",
        description="Plan (adaptive A* + Q-learning + B-spline), add one moving obstacle crossing the "
        "path and one unknown static obstacle on it (placed from --seed), and track the path with "
        "the Dynamic Window Approach. Exit 0 when the goal is reached, 1 when the run fails, 2 on bad input.",
    )
    p.add_argument("map", metavar="MAP", help="map file or generator spec (random:SIZE:DENSITY:SEED, tunnel:SEED, preset:NAME)")
    p.add_argument("--start", metavar="X,Y", help="start cell (column,row); default: the map's own start")
    p.add_argument("--goal", metavar="X,Y", help="goal cell (column,row); default: the map's own goal")
    p.add_argument("--seed", type=int, default=0, help="scenario seed: where the two obstacles go (default 0)")
    p.add_argument("--out", metavar="FILE.json", help="write trajectory, events, metrics and obstacles as JSON")
    p.add_argument("--fan", action="store_true", help="include the DWA candidate fans in --out (large)")
    p.add_argument("--no-pipeline", action="store_true", help="plan with adaptive A* only (no Q-learning or B-spline)")
    from ._params import add_param_options

    add_param_options(p, "track")

    add_bag_out_options(p, "the run (/map, /plan, /odom and /tf at the control rate, /cmd_vel, /obstacles markers)")
    add_map_source_options(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ._params import check_endpoints_for_cli, endpoints_for_cli, list_params, load_map_for_cli, params_from_args

    if args.list_params:
        print(list_params("track"))
        return 0
    sec = params_from_args(args, "track")
    if sec["safety"].profile != "robot":
        raise ValueError("track always plans for the robot's footprint (--safety robot); --safety paper is for plan and experiment")
    out_bag = check_bag_out(args)  # a bad --out-bag fails before any work
    grid = load_map_for_cli(args, "track")
    # default endpoints where the tracker's planner can join them: it plans on the map inflated by
    # radius + the DWA's safety margin, a little more than the plan command's footprint
    room = replace(sec["robot"], radius_m=sec["robot"].radius_m + sec["dwa"].safety_margin_m)
    start, goal, note = endpoints_for_cli(grid, args.start, args.goal, robot=room,
                                          parse_cell=lambda t, n: _cell(t, f"--{n}"))
    if note:
        print(note, file=sys.stderr)
    check_endpoints_for_cli(grid, start, goal, safety=sec["safety"], robot=sec["robot"])  # before any work
    out = Path(args.out) if args.out else None
    if out is not None and out.suffix.lower() != ".json":
        raise ValueError(f"--out must name a .json file, got {args.out!r}")

    from spraypath.core.warmup import warmup

    t_warm = warmup("tracking")  # compile or cache-load the kernels before anything is timed
    if t_warm > 3.0:
        print(f"(compiled the numba kernels in {t_warm:.0f} s; later runs load them from the cache)", file=sys.stderr)
    from spraypath.studio.commands._common import nonnegative_int

    nonnegative_int(args.seed, "--seed")
    from spraypath.core.api import Problem, track

    problem = Problem(grid, start, goal, robot=sec["robot"], safety=sec["safety"])
    report = track(problem, seed=args.seed, use_pipeline=not args.no_pipeline, dwa=sec["dwa"], sim=sec["sim"],
                   scenario=sec["scenario"])
    trun = report.run
    from ._params import scale_hint, scale_text

    print(f"map {grid.name or args.map}: {grid.width} x {grid.height} cells, {scale_text(grid)}; "
          f"start {tuple(start)} goal {tuple(goal)}; seed {args.seed}")
    print(f"plan: {trun.plan.source or 'failed'}" + (f" ({trun.plan.reason}{scale_hint(grid)})" if trun.plan.reason else "")
          + (f", {len(trun.plan.path_m)} points" if trun.plan.success else ""))
    if trun.scenario is not None:
        for note in trun.scenario.notes:
            print(f"scenario: {note}")
    if trun.result is not None:
        for e in trun.result.events:
            print(f"  t={e.t_s:7.2f} s  {e.kind:<9} {e.detail}")
        m = trun.result.metrics
        print(
            f"result: {m.reason}; time to goal "
            + (f"{m.time_to_goal_s:.1f} s" if m.success else "-")
            + f"; distance {m.distance_m:.2f} m; min clearance static {m.min_clearance_static_m:.3f} m, "
            f"moving {m.min_clearance_moving_m:.3f} m; collisions {m.collisions}; re-plans {m.replans}; "
            f"stuck {m.stuck_events} / recovered {m.recovered_events}; DWA step {m.dwa_step_ms_median:.2f} ms median"
        )
    if out is not None:
        from spraypath.core.io.atomic import atomic_write_text

        out.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(out, json.dumps(report.to_dict(fan=args.fan)))  # a full disk keeps the previous file
        print(f"wrote {out}")
    if out_bag is not None:
        from spraypath.core.export_bag import write_track_bag

        counts = write_track_bag(out_bag, grid, trun, storage=args.bag_format)
        print(f"wrote {out_bag} ({args.bag_format} bag: " + ", ".join(f"{t} {n}" for t, n in counts.items()) + ")")
    if not trun.success:
        print("spraypath track: the robot did not reach the goal", file=sys.stderr)
        return 1
    return 0
