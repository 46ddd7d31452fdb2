"""Memory budget: peak RSS and wall time of every CLI command on 2000x2000 and 4000x4000 maps.

Each command runs as its own subprocess (``python -m spraypath.studio.cli ...``, as ``spraypath`` runs it);
its peak resident set size is the child's own ``ru_maxrss`` from ``os.wait4`` (not the maximum
over all children), its wall time is measured around it. The maps are ``random:N:0.1:1`` (the
paper's 10% density, 1 m cells, the generator's start and goal near opposite corners), given as
specs (generated inside each command, as a user would) or, for ``convert``, read from the file
``generate`` wrote. The named peer is the baseline of the same interpreter: ``plan`` on the
bundled ``tunnel:7`` map (imports, numba kernels loaded from the cache), so a row's excess over
it is what the map costs.

A watchdog kills a child whose RSS passes ``--cap-gb`` (default 8 GB; the machine is shared) or
that runs longer than ``--timeout`` seconds, and the row says so.

Run: ``python benchmarks/bench_memory.py [--sizes 2000,4000] [--only plan,track] [--cap-gb 8]``
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PLANNERS = ("traditional", "adaptive", "fixed5", "fixed8", "fixed13", "fixed16", "pipeline")


def commands(n: int, tmp: Path) -> list[tuple[str, list[str]]]:
    """``(label, argv after the program)`` of every command on the ``n x n`` map, in run order."""
    spec = f"random:{n}:0.1:1"
    yaml = tmp / f"random{n}.yaml"
    plan_json = tmp / f"plan{n}.json"
    rows = [("generate (.yaml)", ["generate", spec, "--out", str(yaml)]),
            ("convert .yaml -> .npz", ["convert", str(yaml), str(tmp / f"random{n}.npz")])]
    for p in PLANNERS:
        extra = ["--out", str(plan_json)] if p == "pipeline" else []
        rows.append((f"plan --planner {p}", ["plan", spec, "--planner", p, *extra]))
    rows.append(("spray --plan PLAN.json", ["spray", spec, "--plan", str(plan_json), "--out", str(tmp / "spray.json")]))
    rows.append(("track", ["track", spec, "--out", str(tmp / "track.json")]))
    rows.append(("experiment table4", ["experiment", "table4", "--sizes", str(n), "--seeds", "1", "--workers", "1",
                                       "--no-plots", "--no-progress", "--out", str(tmp / f"exp{n}")]))
    return rows


def _rss_kb(pid: int) -> int:
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
    except OSError:
        pass
    return 0


def run(argv: list[str], *, cap_kb: int, timeout_s: float) -> tuple[int, float, float, str]:
    """Run ``python -m spraypath.studio.cli argv``: ``(exit code, peak RSS [MB], wall [s], note)``."""
    t0 = time.perf_counter()
    p = subprocess.Popen([sys.executable, "-m", "spraypath.studio.cli", *argv], cwd=ROOT, stdout=subprocess.DEVNULL,
                         stderr=subprocess.PIPE, start_new_session=True)
    why: list[str] = []
    done = threading.Event()

    def watch() -> None:
        while not done.wait(0.2):
            if _rss_kb(p.pid) > cap_kb:
                why.append(f"killed above the {cap_kb / 2**20:.0f} GB cap")
            elif time.perf_counter() - t0 > timeout_s:
                why.append(f"killed after {timeout_s:.0f} s")
            else:
                continue
            os.killpg(p.pid, signal.SIGKILL)
            return

    w = threading.Thread(target=watch, daemon=True)
    w.start()
    _, status, usage = os.wait4(p.pid, 0)
    wall = time.perf_counter() - t0
    done.set()
    w.join()
    p.returncode = os.waitstatus_to_exitcode(status)
    err = p.stderr.read().decode(errors="replace").strip().splitlines() if p.stderr else []
    p.stderr.close()
    note = why[0] if why else ("" if p.returncode == 0 else (err[-1] if err else f"exit {p.returncode}"))
    if len(note) > 70:
        note = note[:67] + "..."
    return p.returncode, usage.ru_maxrss / 1024.0, wall, note


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="2000,4000", help="map sizes N (N x N cells), comma-separated")
    ap.add_argument("--only", default="", help="run only commands whose label starts with one of these (comma-separated)")
    ap.add_argument("--cap-gb", type=float, default=8.0, help="kill a child whose RSS passes this [GB]")
    ap.add_argument("--timeout", type=float, default=900.0, help="kill a child after this many seconds")
    args = ap.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    only = [s.strip() for s in args.only.split(",") if s.strip()]
    cap_kb = int(args.cap_gb * 2**20)
    with open("/proc/loadavg") as f:
        load = f.read().split()[0]
    print(f"peak RSS (own ru_maxrss) and wall of each command as a subprocess; {os.cpu_count()} cores, "
          f"load average {load} at the start")
    tmp = Path(tempfile.mkdtemp(prefix="spraypath-mem-"))
    try:
        code, base_mb, base_s, note = run(["plan", "tunnel:7"], cap_kb=cap_kb, timeout_s=args.timeout)
        print(f"baseline (peer): plan tunnel:7 (the bundled 200x100 map): {base_mb:.0f} MB, {base_s:.1f} s {note}")
        print(f"| command | {' | '.join(f'{n}x{n} peak RSS [MB] | wall [s]' for n in sizes)} |")
        print(f"|---|{'---|---|' * len(sizes)}")
        table: dict[str, list[str]] = {}
        for n in sizes:
            for label, argv in commands(n, tmp):
                if only and not any(label.startswith(o) for o in only):
                    continue
                code, mb, wall, note = run(argv, cap_kb=cap_kb, timeout_s=args.timeout)
                cell = f"{mb:,.0f}" + (f" ({note})" if note else "")
                table.setdefault(label, []).extend([cell, f"{wall:.1f}"])
                print(f"  {n}: {label}: {mb:,.0f} MB, {wall:.1f} s {note}", flush=True)
        for label, cells in table.items():
            print(f"| `{label}` | {' | '.join(cells)} |")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
