"""``spraypath experiment robustness``: DWA tracking under disturbances over conditions x seeds x maps.

    spraypath experiment robustness [--seeds N] [--conditions LIST] [--maps LIST] [--variants LIST]
                                    [--robot-radius M | --robot-length M --robot-width M [--robot-offset M]]
                                    [--margin M] [--set robot.FIELD=VALUE ...]
                                    [--workers K | --scheduler ADDR] [--out DIR]

The robot is the default disc unless the robot options say otherwise: the same options, parsed and
validated as ``plan`` and ``track`` parse them (:func:`studio.commands._params.params_from_args`,
section ``robot`` only); a rectangle is planned with its heading and collided with as the oriented
polygon, and records.csv, summary.csv and report.md name the footprint.

Writes ``DIR`` (default ``./spraypath-results/robustness``): report.md, records.csv (one row per
run), summary.csv and PNG plots. Not a subcommand of its own: :mod:`studio.commands.experiment`
adds these options and hands ``robustness`` over to :func:`run`.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time

from ._params import add_robot_options


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options only ``robustness`` takes (``--seeds``, ``--workers``, ``--scheduler``, ``--out``
    are shared with the other experiments)."""
    g = p.add_argument_group("robustness")
    g.add_argument("--conditions", metavar="LIST",
                   help="robustness: comma-separated conditions (default all: nominal,pose,sensing,turning,delay,slip,"
                   "pedestrians,small,combined)")
    g.add_argument("--maps", metavar="LIST",
                   help="robustness: comma-separated maps: tunnel,tb3_sandbox,depot,warehouse or map files "
                   "(default tunnel,depot; tunnel = tunnel:SEED; the Nav2 maps come from shared/benchmarks/ros_maps)")
    g.add_argument("--variants", "--dwa", dest="dwa", metavar="LIST",
                   help="robustness: variants, any of baseline,latency,filter,speed_penalty,beta,heuristic,ekf,all "
                   "(default baseline,all)")
    g.add_argument("--no-pipeline", action="store_true",
                   help="robustness: plan with adaptive A* only (faster) instead of the full pipeline")
    add_robot_options(g, prefix="robustness: ")
    g.add_argument("--set", metavar="robot.FIELD=VALUE", action="append", default=[], dest="set_params",
                   help="robustness: set a robot parameter, repeatable (e.g. robot.v_max_mps=1.0; see "
                        "`spraypath track --list-params`)")
    p.set_defaults(safety=None, unknown=None)


def robot_from_args(args: argparse.Namespace):
    """The :class:`~core.robot.RobotParams` the robot options give (as ``plan``/``track`` parse
    them), or None when none is given (the sweep's default disc); ValueError (one line) otherwise."""
    given = any(getattr(args, o, None) is not None for o in ("robot_radius", "robot_length", "robot_width",
                                                             "robot_offset", "margin"))
    if not given and not getattr(args, "set_params", None):
        return None
    from ._params import params_from_args

    return params_from_args(args, "robustness")["robot"]


def _names(text: str | None, allowed, what: str, default, *, files: bool = False):
    if text is None:
        return tuple(default)
    from pathlib import Path

    items = tuple(s.strip() for s in text.split(",") if s.strip())
    bad = [s for s in items if s not in allowed and not (files and Path(s).is_file())]
    if bad or not items:
        raise ValueError(f"--{what} {text!r}: unknown {', '.join(bad) or '(empty)'}; choose from {', '.join(allowed)}")
    return tuple(dict.fromkeys(items))


def run(args: argparse.Namespace) -> int:
    from spraypath.studio.commands.experiment import parse_seeds, parse_workers

    import os

    from spraypath.core.experiments.robustness import (CONDITIONS, DEFAULT_MAPS, DEFAULT_SEEDS, DEFAULT_VARIANTS, MAPS,
                                                       VARIANTS, available_maps, build_robust_tasks, map_label)
    from spraypath.core.experiments.robustness import PLAN_MARGIN_M
    from spraypath.core.experiments.robustness_report import RobustRunInfo, write_robustness_report
    from spraypath.core.robot import RobotParams
    from spraypath.core.experiments.sweep import run_sweep

    for opt in ("sizes", "densities"):
        if getattr(args, opt, None):
            raise ValueError(f"--{opt} does not apply to robustness (maps come from --maps)")
    if getattr(args, "param", None):
        raise ValueError("--param does not apply to robustness")
    seeds = parse_seeds(args.seeds) or tuple(range(1, DEFAULT_SEEDS + 1))
    workers = parse_workers(args.workers)
    conditions = _names(args.conditions, tuple(CONDITIONS), "conditions", CONDITIONS)
    maps = _names(args.maps, MAPS, "maps", DEFAULT_MAPS, files=True)
    variants = _names(args.dwa, tuple(VARIANTS), "variants", DEFAULT_VARIANTS)
    usable, notes = available_maps(maps)
    for n in notes:
        print(f"spraypath experiment robustness: {n}", file=sys.stderr)
    if not usable:
        raise ValueError(f"--maps {','.join(maps)}: none of these maps is available here")
    robot = robot_from_args(args)
    tasks = build_robust_tasks(seeds=seeds, conditions=conditions, maps=usable, variants=variants,
                               use_pipeline=not args.no_pipeline, robot=robot)
    from spraypath.studio.commands._common import check_out_dir

    out = check_out_dir(args.out or "spraypath-results/robustness")  # fail now, not after the sweep
    executor = f"on Dask ({args.scheduler})" if args.scheduler else (f"on {workers} processes" if workers > 1 else "serially")
    from spraypath.studio.commands._common import internal_errors

    load0 = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    t0 = time.perf_counter()
    with internal_errors("the robustness sweep"):  # every input is checked by now: a ValueError here is ours
        records = run_sweep(tasks, workers=workers, scheduler=args.scheduler, progress=not args.no_progress,
                            desc="robustness")
    wall = time.perf_counter() - t0
    load1 = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    info = RobustRunInfo(
        command="spraypath " + " ".join(shlex.quote(a) for a in sys.argv[1:]) if sys.argv[1:2] == ["experiment"]
        else "spraypath experiment robustness",
        wall_s=wall, executor=executor, n_tasks=len(tasks), seeds=tuple(seeds),
        maps=tuple(map_label(m) for m in usable), notes=notes,
        robot=(robot.describe_footprint() + f", margin {robot.margin_m:g} m") if robot is not None
        else f"the default disc ({RobotParams().describe_footprint()}, margin {PLAN_MARGIN_M:g} m)",
        load=f"1-minute load average {load0:.2f} at the start, {load1:.2f} at the end, on {os.cpu_count()} cores",
    )
    with internal_errors("writing the robustness report"):
        paths, console = write_robustness_report(out, records, info, plots=not args.no_plots)
    print(console)
    print(f"{len(records)} runs ({len(tasks)} tasks x {len(variants)} DWA variants) {executor} in {wall:.1f} s "
          f"({len(records) / wall:.2f} runs/s); wrote {paths['report']}")
    return 0
