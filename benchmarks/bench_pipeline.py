"""The fused pipeline on the paper's 200x200 / 10% maps: time per mode and per stage, and what
each stage does to the path (unsafe nodes, min clearance, length).

Seeds 1-10 of ``random_map(200, 0.1)``, start (3, 3), goal (195, 195) (Sec 3.2.1). Each mode runs
``--repeats`` times per map after one warm-up run (JIT compile / cache load excluded); a map's time
is the median of its repeats, and the table gives the median over the maps. The named peer is
traditional A* alone (the paper's baseline), run in the same process: the ratio says what the
safety stages cost on top of a plain search.

These are the paper's 1 m grids, so the ``paper`` safety profile runs (benchmarks/bench_safety_profile.py
compares it with the ``robot`` profile).

Every mode runs through the front door, as users call it: ``spraypath.plan(Problem(grid, start,
goal, planner="pipeline", safety=paper, params=PipelineParams(mode=...)))``. Beside it, interleaved
repeat by repeat, the inner ``run_pipeline`` on the same problem (``inner ms``); ``door/inner`` is
the front door's own cost (``Problem`` validation, the report's metrics), which should be about 1.

The mode table runs with the default ``workers`` (every core). A second table runs ``full`` with
the Q-learning repair serial (``workers=1``, the named peer) and parallel (``workers=N``, default
every core) side by side (the inner ``run_pipeline``: the front door has no ``workers`` knob and
always uses every core), and the front door beside them, interleaved run by run on each map so
that all see the same load, and checks that all give the same path.

Run: ``python benchmarks/bench_pipeline.py [--repeats 3] [--seeds 10]``
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from spraypath.core import random_map  # noqa: E402
from spraypath.core.safety import MODES, run_pipeline  # noqa: E402
from spraypath.core.safety import PipelineParams as _PipelineParams  # noqa: E402
from spraypath.core.safety.profile import SafetyParams  # noqa: E402
from spraypath.core.safety.qlearning import resolve_workers  # noqa: E402
from spraypath.core.api import Problem, plan  # noqa: E402

PAPER = SafetyParams(profile="paper")


def door(g, start, goal, p):
    """The front door on the same problem (the user-facing call)."""
    return plan(Problem(g, start, goal, planner="pipeline", safety=PAPER, params=p))


def PipelineParams(**kw):  # noqa: N802 - the paper's maps, measured with the paper's cell definitions
    return _PipelineParams(safety=SafetyParams(profile="paper"), **kw)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--workers", type=int, default=None, help="threads of the parallel run (default: every core)")
    args = ap.parse_args()
    maps = [random_map(200, 0.1, seed=s) for s in range(1, args.seeds + 1)]
    start, goal = (3, 3), (195, 195)
    for m in MODES:  # warm-up: compile / load every kernel once
        run_pipeline(maps[0], start, goal, params=PipelineParams(mode=m))
        door(maps[0], start, goal, PipelineParams(mode=m))

    results: dict[str, list] = {m: [] for m in MODES}
    inner: dict[str, list] = {m: [] for m in MODES}
    same = {m: 0 for m in MODES}
    for g in maps:
        for m in MODES:
            p = PipelineParams(mode=m)
            times, itimes, last, ilast = [], [], None, None
            for i in range(args.repeats):
                for which in (("door", "inner") if i % 2 == 0 else ("inner", "door")):
                    t = time.perf_counter()
                    if which == "door":
                        last = door(g, start, goal, p)
                        times.append(time.perf_counter() - t)
                    else:
                        ilast = run_pipeline(g, start, goal, params=p)
                        itimes.append(time.perf_counter() - t)
            assert last is not None and last.pipeline is not None and ilast is not None
            results[m].append((statistics.median(times), last.pipeline))
            inner[m].append(statistics.median(itimes))
            same[m] += bool(np.array_equal(last.path.cells, ilast.final_path_cells))

    med = statistics.median
    print(f"200x200 / 10% obstacles, seeds 1-{args.seeds}, start {start} goal {goal}; median over maps of "
          f"the median of {args.repeats} runs")
    print(f"{'mode':<22} {'total ms':>8} {'vs trad':>7} {'astar':>6} {'q':>6} {'bspline':>7} "
          f"{'unsafe':>6} {'minclr':>6} {'length':>7} {'nodes':>5} {'maxturn':>7} {'ok':>5} {'inner ms':>8} "
          f"{'door/inner':>10} {'same':>5}")
    base = med(t for t, _ in results["traditional"])
    for m in MODES:
        rows = results[m]
        tot = med(t for t, _ in rows)

        def stage_ms(name: str) -> str:
            vals = [r.stage(name).time_s for _, r in rows if any(s.name == name for s in r.stages)]
            return f"{med(vals) * 1e3:.1f}" if vals else "-"

        ok = sum(r.success for _, r in rows)
        print(f"{m:<22} {tot * 1e3:>8.1f} {tot / base:>6.1f}x {stage_ms('astar'):>6} {stage_ms('qlearning'):>6} "
              f"{stage_ms('bspline'):>7} {med(r.metrics.unsafe_nodes for _, r in rows):>6.0f} "
              f"{med(r.metrics.min_clearance_cells for _, r in rows):>6.2f} {med(r.metrics.length_cells for _, r in rows):>7.1f} "
              f"{med(r.metrics.path_nodes for _, r in rows):>5.0f} {med(r.metrics.max_turn_deg for _, r in rows):>7.1f} "
              f"{ok:>2}/{len(rows)} {med(inner[m]) * 1e3:>8.1f} "
              f"{med(t / it for (t, _), it in zip(rows, inner[m])):>10.3f} {same[m]:>2}/{len(rows)}")
    full = [r for _, r in results["full"]]
    segs = [len(r.segments) for r in full]
    acc = [r.repair.n_accepted for r in full]
    rep_t = [rp.time_s for r in full for rp in r.repair.repairs]
    sm = [r.smooth for r in full]
    print(f"full: segments per map median {med(segs):.0f}, accepted {med(acc):.0f}; per-segment repair median "
          f"{med(rep_t) * 1e3:.2f} ms, max {max(rep_t) * 1e3:.1f} ms")
    print(f"full: smoothed curve max curvature median {med(s.max_curvature_1pm for s in sm):.2f} 1/m, max heading "
          f"change median {med(s.max_heading_change_deg for s in sm):.1f} deg, min clearance median "
          f"{med(s.min_clearance_m for s in sm):.3f} m (bound {sm[0].bound_m:.2f} m, met on "
          f"{sum(s.meets_bound for s in sm)}/{len(sm)}), fallback nodes median {med(len(s.fallback_nodes) for s in sm):.0f}")
    t_full = med(t for t, _ in results["full"])
    print(f"full pipeline median {t_full * 1e3:.1f} ms (target < 100 ms)")
    serial_vs_parallel(maps, start, goal, args.repeats, args.workers)


def _same_or_none(a: np.ndarray | None, b: np.ndarray | None) -> bool:
    """Both None, or equal arrays (what ``np.array_equal`` says of them)."""
    return (a is None and b is None) or (a is not None and b is not None and bool(np.array_equal(a, b)))


def serial_vs_parallel(maps, start, goal, repeats: int, workers: int | None) -> None:
    """``full`` with the repair on one thread and on ``workers``, interleaved on every map."""
    n = resolve_workers(workers)
    p = PipelineParams(mode="full")
    rows = []  # per map: (serial total, parallel total, serial q, parallel q, same path, door total)
    for g in maps:
        tot: dict[int, list[float]] = {1: [], n: []}
        q: dict[int, list[float]] = {1: [], n: []}
        dtot: list[float] = []
        last = {}
        for _ in range(repeats):
            for w in (1, n):
                t = time.perf_counter()
                r = run_pipeline(g, start, goal, params=p, workers=w)
                tot[w].append(time.perf_counter() - t)
                q[w].append(r.stage("qlearning").time_s)
                last[w] = r
            t = time.perf_counter()
            dr = door(g, start, goal, p)
            dtot.append(time.perf_counter() - t)
        same = bool(np.array_equal(last[1].final_path_cells, last[n].final_path_cells)
                    and _same_or_none(last[1].smoothed_m, last[n].smoothed_m)
                    and np.array_equal(dr.path.cells, last[n].final_path_cells)
                    and _same_or_none(dr.curve_m, last[n].smoothed_m))
        rows.append((statistics.median(tot[1]), statistics.median(tot[n]), statistics.median(q[1]),
                     statistics.median(q[n]), same, statistics.median(dtot)))
    med = statistics.median
    print(f"\nfull, Q-learning repair serial (workers=1, peer) vs parallel (workers={n}); "
          f"median over maps of the median of {repeats} interleaved runs")
    print(f"{'':<16} {'total ms':>8} {'q ms':>6}")
    print(f"{'serial':<16} {med(r[0] for r in rows) * 1e3:>8.1f} {med(r[2] for r in rows) * 1e3:>6.1f}")
    print(f"{f'parallel ({n})':<16} {med(r[1] for r in rows) * 1e3:>8.1f} {med(r[3] for r in rows) * 1e3:>6.1f}")
    print(f"{'front door':<16} {med(r[5] for r in rows) * 1e3:>8.1f} {'':>6}  (door / parallel inner, median of "
          f"per-map ratios: {med(r[5] / r[1] for r in rows):.3f})")
    print(f"speed-up (median of per-map serial/parallel): total {med(r[0] / r[1] for r in rows):.2f}x, "
          f"q {med(r[2] / r[3] for r in rows):.2f}x; same path (serial, parallel, door) on {sum(r[4] for r in rows)}/{len(rows)} maps; "
          f"target: parallel full < 30 ms")


if __name__ == "__main__":
    main()
