"""Benchmark: the robustness sweep, serial against a 2-process pool, in one run.

The sweep: maps ``tunnel`` (tunnel:SEED) and ``depot`` (Nav2, when present), seeds 1..15, all 7
conditions, the baseline DWA only (so every run is its own simulation): 210 runs. Each is a full
tracking run under its disturbances (plans and the Sec 4.4 scenario are built once per map and
seed in each process and shared by that seed's conditions). The same task list runs serially and
on ``--workers`` (2) processes; the records must be identical (wall-clock fields aside).

Printed: wall time [s] and runs/s of each, their CPU seconds (what the runs would take on idle
cores: the machine is shared, and its load average is printed too), and pool / serial (> 1 = the
pool is faster). The
target: 200 runs on 2 workers in under 5 minutes. One repetition: the machine is shared,
so this is measured once, not in a loop.

Run: ``python benchmarks/bench_robustness.py [--seeds 15] [--workers 2]`` (about 5 minutes).
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))


def _cpu() -> float:
    """User + system CPU seconds of this process and its finished children (the pool's workers)."""
    a, b = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return a.ru_utime + a.ru_stime + b.ru_utime + b.ru_stime


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=15)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    from spraypath.core.experiments.robustness import CONDITIONS, available_maps, build_robust_tasks
    from spraypath.core.experiments.sweep import comparable, run_sweep
    from spraypath.core.warmup import warmup

    warmup("tracking")
    maps, notes = available_maps(("tunnel", "depot"))
    for n in notes:
        print("note:", n)
    tasks = build_robust_tasks(seeds=range(1, args.seeds + 1), conditions=list(CONDITIONS), maps=maps,
                               variants=("baseline",))
    print(f"{len(tasks)} runs: maps {', '.join(maps)}, seeds 1..{args.seeds}, {len(CONDITIONS)} conditions, baseline DWA")
    res = {}
    # the pool first: forked workers would otherwise inherit the plans the serial run cached
    for label, workers in ((f"pool x{args.workers}", args.workers), ("serial", 1)):
        cpu0 = _cpu()
        t0 = time.perf_counter()
        recs = run_sweep(tasks, workers=workers)
        wall = time.perf_counter() - t0
        cpu = _cpu() - cpu0
        res[label] = (wall, recs)
        print(f"{label:<10} {wall:7.1f} s  {len(recs) / wall:6.2f} runs/s  (CPU {cpu:6.1f} s, "
              f"{len(recs) / cpu * workers:5.2f} runs/s if each of its {workers} process(es) had a core; "
              f"load average {os.getloadavg()[0]:.1f})")
    (wp, rp), (ws, rs) = res.values()
    same = comparable(rs) == comparable(rp)
    print(f"pool / serial speed-up: {ws / wp:.2f}x; identical records: {same}; "
          f"target {len(tasks)} runs on {args.workers} workers < 300 s: {'met' if wp < 300 else 'MISSED'}")
    coll = sum(r["collisions"] for r in rs if r["condition"] == "nominal")
    print(f"nominal collisions: {coll}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
