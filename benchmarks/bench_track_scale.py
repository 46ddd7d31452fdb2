"""``spraypath track`` at scale: wall time and peak memory against ``plan --planner pipeline``.

Two maps: a generated 2000 x 2000 coal-mine panel (``tunnel:7`` at 0.05 m/cell, 100 m x 100 m,
written once with ``spraypath generate``, not timed) and the biggest real SLAM map in
``../shared/benchmarks/ros_maps/`` (by cell count). On each, the CLI commands run as subprocesses,
as a user runs them: ``spraypath plan MAP --planner pipeline`` (the named peer) and
``spraypath track MAP`` (plan, the paper's Sec 4.4 scenario with its dry run, the DWA simulation
with re-plans), alternately, ``--repeats`` times each after one untimed run of each (numba's
on-disk cache). Wall time is measured around the subprocess; peak RSS is the child's own
``ru_maxrss`` (``os.wait4``). Targets (issue "big maps"): track peak RSS < 1 GB and track wall
< 3x the plan's, on the same map, in this one run.

Under load: ``--neighbours N`` (default 1) starts N busy-loop processes (``while True: pass``,
one core each) before the timed runs and stops them after, so that both commands run with a
CPU-bound neighbour on the machine (target: track still < 3x plan). ``--neighbours 0``: none.

Run: ``python benchmarks/bench_track_scale.py [--repeats 3] [--maps-dir DIR] [--neighbours 1]``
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

REPO = Path(__file__).resolve().parent.parent
CLI = [sys.executable, "-m", "spraypath.studio.cli"]


def run_measured(cmd: list[str]) -> tuple[float, float, int, list[str]]:
    """``(wall_s, peak_rss_mb, exit status, stdout lines)``: the child's own ``ru_maxrss``."""
    with tempfile.TemporaryFile("w+") as out:
        t0 = time.perf_counter()
        p = subprocess.Popen(cmd, cwd=REPO, stdout=out, stderr=subprocess.DEVNULL, text=True)
        _pid, status, ru = os.wait4(p.pid, 0)
        wall = time.perf_counter() - t0
        p.returncode = os.waitstatus_to_exitcode(status)
        out.seek(0)
        lines = out.read().strip().splitlines()
    return wall, ru.ru_maxrss / 1024.0, p.returncode, lines


def biggest_ros_map(d: Path) -> Path | None:
    """The ROS map YAML in ``d`` whose image has the most pixels (PGM header)."""
    best, best_n = None, -1
    for y in sorted(d.glob("*.yaml")):
        img = None
        for line in y.read_text().splitlines():
            if line.strip().startswith("image:"):
                img = y.parent / line.split(":", 1)[1].strip()
        if img is None or not img.is_file():
            continue
        with open(img, "rb") as f:
            tokens: list[bytes] = []
            while len(tokens) < 3:
                raw = f.readline()
                if not raw:
                    break
                tokens += raw.split(b"#")[0].split()
        if len(tokens) >= 3 and tokens[0] in (b"P5", b"P2"):
            n = int(tokens[1]) * int(tokens[2])
            if n > best_n:
                best, best_n = y, n
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3, help="timed runs of each command per map (default 3)")
    ap.add_argument("--maps-dir", default=str(REPO.parent / "shared" / "benchmarks" / "ros_maps"),
                    help="directory of real ROS maps; the biggest is used")
    ap.add_argument("--neighbours", type=int, default=1,
                    help="busy-loop processes running beside the timed commands (default 1; 0 = none)")
    args = ap.parse_args()
    if args.neighbours < 0:
        ap.error(f"--neighbours must be >= 0, got {args.neighbours}")

    tmp = Path(tempfile.mkdtemp(prefix="bench_track_scale_"))
    gen = tmp / "tunnel2000.yaml"
    subprocess.run(CLI + ["generate", "tunnel:7:0.05", "--set", "length_m=100", "--set", "height_m=100",
                          "--out", str(gen)], cwd=REPO, check=True, stdout=subprocess.DEVNULL)
    maps = [("generated tunnel:7 2000x2000 @ 0.05 m", gen)]
    real = biggest_ros_map(Path(args.maps_dir))
    if real is not None:
        maps.append((f"real SLAM {real.name}", real))
    else:
        print(f"(no ROS map found in {args.maps_dir}; generated map only)")

    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} at start; "
          f"{args.neighbours} busy-loop neighbour process(es) during the runs")
    neighbours = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(args.neighbours)]
    try:
        rows = measure(maps, args.repeats)
    finally:
        for p in neighbours:
            p.kill()
            p.wait()
    print()
    print("| map | plan --planner pipeline: wall median, peak RSS | track: wall median, peak RSS | "
          "track / plan wall | targets (RSS < 1 GB, wall < 3x) |")
    print("|---|---|---|---|---|")
    for label, plan_wall, plan_rss, track_wall, track_rss, _res in rows:
        ok = ("met" if track_rss < 1024 and track_wall < 3 * plan_wall else
              "RSS " + ("ok" if track_rss < 1024 else "missed") + ", wall " + ("ok" if track_wall < 3 * plan_wall else "missed"))
        print(f"| {label} | {plan_wall:.2f} s, {plan_rss:.0f} MB | {track_wall:.2f} s, {track_rss:.0f} MB | "
              f"{track_wall / plan_wall:.2f}x | {ok} |")
    print(f"\n{args.repeats} timed runs of each command per map, {args.neighbours} busy-loop neighbour(s); "
          f"load average {os.getloadavg()[0]:.1f} at the end")


def measure(maps: list[tuple[str, Path]], repeats: int) -> list[tuple]:
    """Per map: (label, plan wall median, plan peak RSS, track wall median, track peak RSS, result line)."""
    rows = []
    for label, path in maps:
        plan_cmd = CLI + ["plan", str(path), "--planner", "pipeline"]
        track_cmd = CLI + ["track", str(path)]
        for cmd in (plan_cmd, track_cmd):  # untimed: numba's cache, the OS page cache
            run_measured(cmd)
        pw, pr, tw, tr = [], [], [], []
        result = ""
        for _ in range(repeats):
            w, r, _code, _lines = run_measured(plan_cmd)
            pw.append(w)
            pr.append(r)
            w, r, code, lines = run_measured(track_cmd)
            tw.append(w)
            tr.append(r)
            result = next((ln for ln in lines if ln.startswith("result:")), f"exit {code}")
        rows.append((label, statistics.median(pw), max(pr), statistics.median(tw), max(tr), result))
        print(f"{label}: plan {statistics.median(pw):.2f} s / {max(pr):.0f} MB; "
              f"track {statistics.median(tw):.2f} s / {max(tr):.0f} MB ({result[:60]}...)", flush=True)
    return rows


if __name__ == "__main__":
    main()
