"""``spraypath experiment robustness``: DWA tracking under disturbances over conditions x seeds x maps.

    spraypath experiment robustness [--seeds N] [--conditions LIST] [--maps LIST] [--variants LIST]
                                    [--workers K | --scheduler ADDR] [--out DIR]

Writes ``DIR`` (default ``./spraypath-results/robustness``): report.md, records.csv (one row per
run), summary.csv and PNG plots. Not a subcommand of its own: :mod:`studio.commands.experiment`
adds these options and hands ``robustness`` over to :func:`run`.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time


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
    from spraypath.core.experiments.robustness_report import RobustRunInfo, write_robustness_report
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
    tasks = build_robust_tasks(seeds=seeds, conditions=conditions, maps=usable, variants=variants,
                               use_pipeline=not args.no_pipeline)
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
        load=f"1-minute load average {load0:.2f} at the start, {load1:.2f} at the end, on {os.cpu_count()} cores",
    )
    with internal_errors("writing the robustness report"):
        paths, console = write_robustness_report(out, records, info, plots=not args.no_plots)
    print(console)
    print(f"{len(records)} runs ({len(tasks)} tasks x {len(variants)} DWA variants) {executor} in {wall:.1f} s "
          f"({len(records) / wall:.2f} runs/s); wrote {paths['report']}")
    return 0
