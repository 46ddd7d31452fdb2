"""Benchmark: the first plan after a fresh install, when numba's on-disk cache is empty.

Two measurements, each in fresh processes with ``NUMBA_CACHE_DIR`` set to a new empty folder (so
every kernel compiles, as on a machine that has never run spraypath), median of ``--repeats``:

* **CLI**: wall time (and CPU time, user + system, which the machine's load inflates far less) of
  ``spraypath plan tunnel:7`` (the default planner, adaptive A*, for the
  default 0.4 m robot), from starting the process to its exit; then the same command again, now
  loading the kernels from the cache that the first run wrote (the peer: a warm start).
* **Studio**: a process that starts the studio on ``tunnel:7`` as ``spraypath studio`` does (the
  server, then the kernels warmed in the background) and connects a headless tab
  (``studio.testing.FakeClient``) at once; the time from the start of the process until the
  tab's session holds its first plan (the studio plans the default ``pipeline`` on connect).
  Peer: the same with the cache the first run wrote.

The load average is printed beside the figures: compile times scale with the machine's load.

Run: ``python benchmarks/bench_first_plan.py [--repeats 3]``
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

STUDIO_CHILD = r"""
import time, sys
t0 = time.perf_counter()
from spraypath.studio.app import StudioApp
from spraypath.studio.commands.studio import _warm_in_background
from spraypath.studio.testing import FakeClient
app = StudioApp("tunnel:7", port=0, workspace=sys.argv[1], verbose=False, session_lookup_timeout_s=1.0)
_warm_in_background()
c = FakeClient(app.port)
while not app.sessions:
    time.sleep(0.01)
s = next(iter(app.sessions.values()))
while s.plan is None:
    time.sleep(0.01)
took = time.perf_counter() - t0
print(f"{took:.3f} {s.planner} {s.plan.success}", flush=True)
c.close()
app.stop()
"""


def _run(cmd: list[str], cache: Path, cwd: Path) -> tuple[float, float, str]:
    """(wall s, CPU s of the process and the children it waited for, stdout)."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache))
    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
        t0 = time.perf_counter()
        p = subprocess.Popen(cmd, env=env, stdout=out, stderr=err, text=True, cwd=cwd)
        _pid, status, ru = os.wait4(p.pid, 0)
        dt = time.perf_counter() - t0
        code = os.waitstatus_to_exitcode(status)
        out.seek(0)
        err.seek(0)
        if code != 0:
            raise RuntimeError(f"{' '.join(cmd[:3])} failed ({code}): {err.read()[-2000:]}")
        return dt, ru.ru_utime + ru.ru_stime, out.read()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--cli-only", action="store_true", help="only the CLI measurement")
    args = ap.parse_args()
    exe = Path(sys.executable)
    cli = [str(exe.parent / "spraypath"), "plan", "tunnel:7"]
    res: dict[str, list[float]] = {"cli_cold": [], "cli_warm": [], "studio_cold": [], "studio_warm": []}
    cpu: dict[str, list[float]] = {"cli_cold": [], "cli_warm": []}
    loads = [os.getloadavg()[0]]
    for _ in range(args.repeats):
        with tempfile.TemporaryDirectory(prefix="bench-first-") as tmp:
            t = Path(tmp)
            cache = t / "numba"
            cache.mkdir()
            for key in ("cli_cold", "cli_warm"):
                wall, cpu_s, _ = _run(cli, cache, t)
                res[key].append(wall)
                cpu[key].append(cpu_s)
            loads.append(os.getloadavg()[0])
            if args.cli_only:
                print(f"  cli_cold {res['cli_cold'][-1]:.1f} s (CPU {cpu['cli_cold'][-1]:.1f} s), "
                      f"cli_warm {res['cli_warm'][-1]:.1f} s (CPU {cpu['cli_warm'][-1]:.1f} s)", flush=True)
                continue
            cache2 = t / "numba2"
            cache2.mkdir()
            for key in ("studio_cold", "studio_warm"):
                ws = t / f"ws-{key}"
                _, _, out = _run([str(exe), "-c", STUDIO_CHILD, str(ws)], cache2, t)
                res[key].append(float(out.split()[0]))
            loads.append(os.getloadavg()[0])
        print("  " + ", ".join(f"{k} {v[-1]:.1f} s" for k, v in res.items()), flush=True)
    print(f"\nfirst plan after a fresh install (empty numba cache), median of {args.repeats}; load average "
          f"{min(loads):.1f}-{max(loads):.1f} (1 min)")
    print("| entry point | empty cache: wall [s] (CPU [s]) | warm cache (peer): wall [s] (CPU [s]) |")
    print("|---|---|---|")
    med = statistics.median
    print(f"| `spraypath plan tunnel:7` (process start to exit) | {med(res['cli_cold']):.1f} ({med(cpu['cli_cold']):.1f}) | "
          f"{med(res['cli_warm']):.1f} ({med(cpu['cli_warm']):.1f}) |")
    if not args.cli_only:
        print(f"| studio on tunnel:7: process start to the tab's first plan | {med(res['studio_cold']):.1f} | "
              f"{med(res['studio_warm']):.1f} |")


if __name__ == "__main__":
    main()
