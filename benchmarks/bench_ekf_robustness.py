"""Benchmark: the robustness sweep's ``all`` variant with the safety filter's unstick switch off and
on (``DwaParams.filter_unstick_static``; the CLI's ``--set`` sets robot fields only, so this goes
through :func:`spraypath.core.experiments.robustness.run_condition`'s ``dwa_overrides``).

Per condition and switch: success with its 95 % Wilson interval, at-fault collisions (static /
mover), struck contacts, stuck / timeout, runs oscillating (0.3 rad/s detector), the EKF's
bound-exceeded share of steps; CPU seconds and the load average.

Run: ``python benchmarks/bench_ekf_robustness.py [--seeds 10] [--conditions combined] [--workers 2]``.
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
    from spraypath.core.control.tracking_metrics import measure_run
    from spraypath.core.experiments.robustness import run_condition, world_for

    m, s, conds, switches, variant, ekf = args
    from spraypath.core.experiments.ekf_consistency import ekf_params_for
    from spraypath.core.experiments.robustness import condition_disturbances
    _spec, grid, _pp, sc = world_for(m, s)
    out = []
    for c in conds:
        for on in switches:
            if sc is None:
                continue
            res, _w = run_condition(grid, sc, condition=c, seed=s, variant=variant,
                                    dwa_overrides={"filter_unstick_static": on},
                                    ekf_params=ekf_params_for(ekf, condition_disturbances(c, s)))
            mt = res.metrics
            log = res.estimate_log
            out.append(dict(map=m, seed=s, condition=c, unstick=on, success=bool(mt.success), reason=mt.reason,
                            static=int(mt.contacts_static), mover=int(mt.contacts_mover), struck=int(mt.struck),
                            osc=bool(measure_run(res).oscillating), steps=len(log),
                            exceeded=int((log[:, 0] > log[:, 1]).sum()) if len(log) else 0))
    return out


def main() -> int:
    from spraypath.core.control.tracking_metrics import wilson_interval

    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--maps", default="tunnel,depot")
    ap.add_argument("--conditions", default="combined")
    ap.add_argument("--variant", default="all")
    ap.add_argument("--switch", default="off,on", help="unstick settings to run (off, on)")
    ap.add_argument("--ekf", default="informed", help="the EKF (ekf_consistency.FILTERS; main: the filter before)")
    a = ap.parse_args()
    sw = [x == "on" for x in a.switch.split(",")]
    jobs = [(m, s, a.conditions.split(","), sw, a.variant, a.ekf) for m in a.maps.split(",") for s in range(1, a.seeds + 1)]
    t0, c0 = time.perf_counter(), _cpu()
    with ProcessPoolExecutor(a.workers) as ex:
        recs = [r for rs in ex.map(_one, jobs) for r in rs]
    print("| condition | unstick | success [95 % Wilson] | at-fault (static / mover) | struck | stuck / timeout "
          "| oscillating | EKF error > bound |\n|" + "---|" * 8)
    for c in a.conditions.split(","):
        for on in sw:
            rs = [r for r in recs if r["condition"] == c and r["unstick"] == on]
            n, k = len(rs), sum(r["success"] for r in rs)
            lo, hi = wilson_interval(k, n)
            st, mv = sum(r["static"] for r in rs), sum(r["mover"] for r in rs)
            steps = sum(r["steps"] for r in rs)
            ex_ = f"{100 * sum(r['exceeded'] for r in rs) / steps:.2f} %" if steps else "-"
            print(f"| {c} | {'on' if on else 'off'} | {k} / {n} [{100 * lo:.0f} %, {100 * hi:.0f} %] | {st + mv} ({st} / {mv}) "
                  f"| {sum(r['struck'] for r in rs)} | {sum(r['reason'] == 'stuck' for r in rs)} / "
                  f"{sum(r['reason'] == 'timeout' for r in rs)} | {sum(r['osc'] for r in rs)} | {ex_} |")
    for r in recs:
        if r["static"] or r["mover"]:
            print(f"at-fault: {r['map']} seed {r['seed']} {r['condition']} unstick={r['unstick']} {r['reason']}")
    print(f"\n{len(recs)} runs, wall {time.perf_counter() - t0:.0f} s, CPU {_cpu() - c0:.0f} s, "
          f"load average {os.getloadavg()[0]:.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
