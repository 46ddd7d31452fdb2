"""``spraypath experiment {table4,table5,pipeline}``: rerun the paper's Tables 4-5 and the pipeline ablations.

Writes a folder (default ``./spraypath-results/<experiment>``) with report.md (our table beside the
paper's, ratios, verdicts on the paper's claims), records.csv (one row per map and variant),
summary.csv, ratios.csv and PNG plots (with matplotlib). ``--workers N`` runs on a local process
pool, ``--scheduler ADDRESS`` on a dask.distributed cluster; the records are the same either way
(except for wall-clock times).
"""

from __future__ import annotations

import argparse
import itertools
import os
import shlex
import sys
import time

EXPERIMENT_NAMES = ("table4", "table5", "pipeline", "robustness")


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "experiment",
        help="rerun the paper's Table 4 / Table 5 or the pipeline ablations, with a report",
        description="Rerun one of the paper's experiments on seeded random maps and write a report "
        "folder: report.md (our table beside the paper's, ratios, computed verdicts on the paper's "
        "claims), records.csv, summary.csv, ratios.csv and PNG plots. table4: Sec 3.2.1 (sizes 30, 50, "
        "100, 200 at 10%%, seeds 1..10); table5: Sec 3.2.1.1 (50x50 at 0-20%%); pipeline: A* only, "
        "+ Q-learning, + B-spline, + DWA tracking.",
    )
    p.add_argument("experiment", metavar="{table4,table5,pipeline,robustness}",
                   help="which experiment to run (robustness: DWA tracking under disturbances)")
    p.add_argument("--seeds", metavar="SEEDS",
                   help="a count N (seeds 1..N), a range A-B, or a list 1,4,7 (default: 10, as the paper)")
    p.add_argument("--sizes", metavar="N,N,...", help="map sizes [cells], e.g. 30,50 (default: the paper's)")
    p.add_argument("--densities", metavar="D,D,...",
                   help="obstacle rates as fractions or percentages, e.g. 0,0.05,0.1 or 0%%,5%%,10%% (default: the paper's)")
    p.add_argument("--workers", metavar="N", default="1",
                   help="processes in a local pool (default 1 = run in this process; 'auto' = one per CPU)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="send the work to a dask.distributed scheduler (tcp://host:8786), or 'local[:N]' "
                   "for a throw-away LocalCluster; needs the 'dask' extra")
    p.add_argument("--out", metavar="DIR", help="output folder (default ./spraypath-results/<experiment>)")
    p.add_argument("--no-corner-cutting", action="store_true",
                   help="run traditional A* without corner cutting (default: corner cutting, as the paper's Fig 7a)")
    p.add_argument("--eq7", metavar="{strict,inclusive}",
                   help="Eq 7's threshold test for adaptive A* (and the pipeline): strict discards a child closer "
                   "than 1 cell to an inner-ring obstacle, inclusive also at exactly 1 cell with start and goal "
                   "exempt (default: AdaptiveAStarParams' own, see docs/paper-notes.md)")
    p.add_argument("--param", action="append", default=[], metavar="NAME=V[,V...]",
                   help="override a parameter: traditional.FIELD, adaptive.FIELD (table4/5), pipeline.FIELD[.SUB] "
                   "or tracking.{robot,dwa,recovery,sim,scenario}.FIELD (pipeline), e.g. "
                   "adaptive.safety_threshold_cells=1.5 or pipeline.qlearning.alpha=0.1,0.2; several values "
                   "make a grid (repeatable)")
    p.add_argument("--no-plots", action="store_true", help="do not draw PNG plots")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    from . import robustness as _robustness

    _robustness.add_arguments(p)
    p.set_defaults(func=run)


# ------------------------------------------------------------------------------ option parsing
def parse_seeds(text: str | None) -> tuple[int, ...] | None:
    """``"10"`` -> 1..10, ``"3-7"`` -> 3..7, ``"1,4,9"`` -> (1, 4, 9)."""
    if text is None:
        return None
    t = text.strip()
    try:
        if "," in t:
            seeds = tuple(int(s) for s in t.split(",") if s.strip())
        elif "-" in t.lstrip("-"):
            a, _, b = t.partition("-")
            lo, hi = int(a), int(b)
            if hi < lo:
                raise ValueError
            seeds = tuple(range(lo, hi + 1))
        else:
            n = int(t)
            if n < 1:
                raise ValueError
            seeds = tuple(range(1, n + 1))
    except ValueError:
        raise ValueError(f"--seeds {text!r}: expected a count N >= 1, a range A-B or a list 1,4,7") from None
    if not seeds or any(s < 0 for s in seeds):
        raise ValueError(f"--seeds {text!r}: seeds must be integers >= 0")
    return seeds


def parse_sizes(text: str | None) -> tuple[int, ...] | None:
    """``"30,50"`` -> (30, 50); each >= 10."""
    if text is None:
        return None
    try:
        sizes = tuple(int(s) for s in text.split(",") if s.strip())
    except ValueError:
        raise ValueError(f"--sizes {text!r}: expected integers such as 30,50,100") from None
    if not sizes or any(s < 10 for s in sizes):
        raise ValueError(f"--sizes {text!r}: each size must be an integer >= 10 [cells]")
    return sizes


def parse_densities(text: str | None) -> tuple[float, ...] | None:
    """``"0,0.05"`` or ``"0%,5%"`` -> (0.0, 0.05)."""
    if text is None:
        return None
    out = []
    for item in (s.strip() for s in text.split(",")):
        if not item:
            continue
        try:
            v = float(item[:-1]) / 100.0 if item.endswith("%") else float(item)
        except ValueError:
            raise ValueError(f"--densities {text!r}: {item!r} is not a number") from None
        if not 0.0 <= v < 1.0 or (not item.endswith("%") and v >= 1.0):
            raise ValueError(f"--densities {text!r}: {item!r} must be a fraction in [0, 1) or a percentage like 10%")
        out.append(round(v, 10))
    if not out:
        raise ValueError(f"--densities {text!r}: give at least one density")
    return tuple(out)


def parse_workers(text: str) -> int:
    """``"auto"`` -> CPU count; otherwise an integer >= 1."""
    if text == "auto":
        return max(1, os.cpu_count() or 1)
    try:
        n = int(text)
    except ValueError:
        raise ValueError(f"--workers {text!r}: expected an integer >= 1 or 'auto'") from None
    if n < 1:
        raise ValueError(f"--workers {text!r}: expected an integer >= 1 or 'auto'")
    return n


def _value(text: str):
    low = text.lower()
    if low in ("true", "false"):
        return low == "true"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def parse_params(items: list[str]) -> list[dict]:
    """``["a.x=1,2", "b.y=3"]`` -> the grid ``[{a.x: 1, b.y: 3}, {a.x: 2, b.y: 3}]`` (``[{}]`` if none)."""
    axes = []
    for item in items:
        name, sep, vals = item.partition("=")
        name = name.strip()
        head = name.partition(".")[0]
        if not sep or not vals.strip() or head not in ("traditional", "adaptive", "pipeline", "tracking") or "." not in name:
            raise ValueError(
                f"--param {item!r}: expected traditional.FIELD=V, adaptive.FIELD=V, pipeline.FIELD[.SUB]=V or "
                f"tracking.{{robot,dwa,recovery,sim,scenario}}.FIELD=V (V may be V1,V2,...)"
            )
        axes.append([(name, _value(v.strip())) for v in vals.split(",")])
    return [dict(combo) for combo in itertools.product(*axes)] if axes else [{}]


# ----------------------------------------------------------------------------------------- run
def run(args: argparse.Namespace) -> int:
    if args.experiment not in EXPERIMENT_NAMES:
        raise ValueError(f"unknown experiment {args.experiment!r}; choose one of {', '.join(EXPERIMENT_NAMES)}")
    if args.experiment == "robustness":
        from . import robustness as _robustness

        return _robustness.run(args)
    seeds = parse_seeds(args.seeds)
    sizes = parse_sizes(args.sizes)
    densities = parse_densities(args.densities)
    workers = parse_workers(args.workers)
    grid = parse_params(args.param)
    from spraypath.core.planners.adaptive_astar import EQ7_MODES, AdaptiveAStarParams

    eq7 = args.eq7 if args.eq7 is not None else AdaptiveAStarParams().eq7
    if eq7 not in EQ7_MODES:
        raise ValueError(f"--eq7 {args.eq7!r}: choose one of {', '.join(EQ7_MODES)}")

    from spraypath.core.experiments import EXPERIMENTS, RunInfo, build_tasks, run_sweep, write_report
    from spraypath.core.experiments.runners import validate_task

    d = EXPERIMENTS[args.experiment]
    tasks = []
    for point in grid:
        opts = {"corner_cutting": not args.no_corner_cutting, "eq7": eq7, **point}
        if point:
            opts["params_label"] = " ".join(f"{k}={v}" for k, v in point.items())
        ts = build_tasks(args.experiment, sizes=sizes, densities=densities, seeds=seeds, options=opts)
        validate_task(ts[0])  # bad --param names/values fail here, in one line
        tasks += ts
    out = args.out or os.path.join("spraypath-results", args.experiment)
    executor = f"on Dask ({args.scheduler})" if args.scheduler else (f"on {workers} processes" if workers > 1 else "serially")
    from spraypath.core.io.limits import check_cells

    from spraypath.studio.commands._common import check_out_dir

    for t in tasks:  # every map the sweep would generate, against the cell cap, before it runs
        check_cells(t.size, t.size, what=f"--sizes {t.size}", limit=None)
    out = check_out_dir(out)  # fail now, not after the sweep
    t0 = time.perf_counter()
    records = run_sweep(tasks, workers=workers, scheduler=args.scheduler, progress=not args.no_progress,
                        desc=args.experiment)
    wall = time.perf_counter() - t0
    info = RunInfo(
        experiment=args.experiment,
        command="spraypath " + " ".join(shlex.quote(a) for a in sys.argv[1:]) if sys.argv[1:2] == ["experiment"]
        else f"spraypath experiment {args.experiment}",
        wall_s=wall,
        executor=executor,
        n_tasks=len(tasks),
        seeds=tuple(sorted({t.seed for t in tasks})),
        options={"corner_cutting": not args.no_corner_cutting, "eq7": eq7},
    )
    paths, console = write_report(out, records, info, title=d.title, source=d.source, plots=not args.no_plots)
    print(console)
    others = ", ".join(str(p.relative_to(out)) for k, p in paths.items() if k != "report")
    print(f"{len(tasks)} maps x {len(d.variants)} variants, run {executor} in {wall:.2f} s; "
          f"wrote {paths['report']} (+ {others})")
    return 0
