"""Benchmark: the EKF's consistency (is its pose bound a bound?) per disturbance condition.

For each condition of :func:`spraypath.core.experiments.ekf_consistency.consistency_conditions`
(the sweep's pose noise alone and with delay, slip, turning deviation or sensing noise, and the
sweep's ``combined``), maps tunnel and depot, seeds 1..SEEDS, and both filters (``plain``:
``EkfParams()``, the filter before the slip-bias and correlated-localiser states; ``informed``:
``ekf_for(disturbances)``), one tracking run with the ``all`` variant's DWA. Printed: per condition
and filter, the fraction of control steps whose true position error exceeded the bound, the mean
position NEES (2 for a consistent filter) and the fraction above 11.6 (0.3 %), the largest error,
successes, at-fault runs; CPU seconds and the load average.

Run: ``python benchmarks/bench_ekf_consistency.py [--seeds 6] [--workers 2] [--conditions combined,pose]``.
"""

from __future__ import annotations

import argparse
import os
import resource
import time
from concurrent.futures import ProcessPoolExecutor


def _cpu() -> float:
    a, b = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return a.ru_utime + a.ru_stime + b.ru_utime + b.ru_stime


def _one(args):
    from spraypath.core.experiments.ekf_consistency import run_consistency

    return [run_consistency(args[0], args[1], c, f) for c in args[2] for f in args[3]]


def main() -> int:
    from spraypath.core.experiments.ekf_consistency import consistency_conditions, format_table, summarise

    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=6)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--maps", default="tunnel,depot")
    ap.add_argument("--conditions", default=",".join(consistency_conditions()))
    ap.add_argument("--filters", default="main,dd,informed")
    a = ap.parse_args()
    conds, filters = a.conditions.split(","), a.filters.split(",")
    jobs = [(m, s, conds, filters) for m in a.maps.split(",") for s in range(1, a.seeds + 1)]
    t0, c0 = time.perf_counter(), _cpu()
    with ProcessPoolExecutor(a.workers) as ex:
        recs = [r for rs in ex.map(_one, jobs) for r in rs]
    print(format_table(summarise(recs)))
    print(f"\n{len(recs)} runs, wall {time.perf_counter() - t0:.0f} s, CPU {_cpu() - c0:.0f} s, "
          f"load average {os.getloadavg()[0]:.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
