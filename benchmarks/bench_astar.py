"""Benchmark: traditional and adaptive A* against scipy's Dijkstra and a pure-Python heapq A*.

Maps are the paper's random maps (``core.generators.random_map``, seed 1) at 30 ... 2000 cells a
side and 10% / 20% obstacles, start and goal from ``paper_start_goal`` ((3, 3) -> the paper's goal
up to 200, (N - 5, N - 5) above). All four searches use the same 8-connected graph without corner
cutting. Printed per map: medians [ms] of 7 (<= 200), 5 (500) or 3 (>= 1000) interleaved
repetitions (each repetition runs every method once) of

* ``trad``: ``plan_traditional_astar`` end to end (validation, padding, kernel, PlanResult with
  metrics; the map's clearance field is cached on the grid by a warm-up call first);
* ``kernel``: the kernel part of that (``metrics.time_s``);
* ``adapt``: ``plan_adaptive_astar`` with the paper's settings, end to end (its complete search);
* ``door trad`` / ``door adapt``: the same two searches through the front door, as users call
  them: ``spraypath.plan(Problem(grid, s, t, planner=..., safety=SafetyParams(profile="paper")))``
  (the paper's grid cells; ``Problem`` validation, the same search on the same graph, and the
  report's metrics: unsafe nodes and segments, the exact footprint check). ``door/trad`` is the
  front door's overhead on the inner planner (the planners' own figures stay the named ones,
  against scipy and Python); ``same`` checks both give the same expansions and length;
* ``pruned``: the same with ``complete=False`` (the paper's pruned search): the peer for the cost
  of completeness, reported as adapt/pruned;
* ``scipy``: ``scipy.sparse.csgraph.dijkstra(G, indices=start)`` (single source, all targets; the
  graph build ``build`` is timed apart and excluded);
* ``python``: a plain heapq A* in pure Python (5 repetitions up to 200, 3 at 500, 1 at 1000,
  skipped at 2000);

and the ratios scipy/trad and python/trad (> 1 = ours faster), expansions of both A*s, and
whether the lengths agree with scipy. Then the numba compile time in a fresh process with an
empty cache, and the start-up of a second process that loads the kernel from that cache.

A second table (200, 1000 and 2000 cells) puts traditional A* beside two C references
(``benchmarks/c/astar_ref.c``, built here with ``gcc -O3``, called through ctypes on the same
occupancy; skipped without gcc): ``C heap``, the textbook binary-heap A* with lazy deletion, and
``C bucket``, a bucket queue of the same design as our kernel's. Same graph, same tie rule;
each call pads its own grid and allocates its own arrays, as ours does. Medians of interleaved
repetitions (11 at 200, 5 at 1000, 3 at 2000; the order alternates). Columns: ``trad`` (the
planner's own call, ``plan_traditional_astar``, end to end), ``kernel`` (its compiled part), the
two C times, ``trad / C heap`` (< 1 = ours faster; the target is <= 0.8), and ``front door``:
``spraypath.plan(grid, planner="traditional")``, which plans for the default 0.4 m robot with
footprint safety (the configuration space, the exact clearance metrics, the swept-footprint
check), with its kernel time and the C heap A* run on the same configuration space.
``lengths``: ours equal both C references' (to 1e-9 cells; the C bucket queue also gives the
same cells), and the front door's its C peer's.

Last, the front door's own cost measured steadily: CPU time (``time.process_time``, which load from
other processes inflates far less than wall time) per call of the inner planner and of the front
door on the same problem, in interleaved blocks of calls (median of the blocks' means), on 30x30,
200x200, 500x500 and 1000x1000 at 10%; the table's ``door/trad`` from a few wall-clock repetitions
is noisy on a loaded machine, this one is not.

Run: ``python benchmarks/bench_astar.py`` (about 1 minute on 2 cores; ``--quick`` for 30-200;
``--c-only`` for the C table alone, ``--overhead-only`` for the last table alone).
"""

from __future__ import annotations

import argparse
import ctypes
import dataclasses
import heapq
import math
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from scipy.sparse.csgraph import dijkstra  # noqa: E402

from spraypath.core.generators import random_map  # noqa: E402
from spraypath.core.planners import AdaptiveAStarParams, AStarParams, plan_adaptive_astar, plan_traditional_astar  # noqa: E402
from spraypath.core.planners.graph import grid_graph, node_index  # noqa: E402
from spraypath.core.safety.profile import SafetyParams  # noqa: E402
from spraypath.core.api import Problem, plan as front_plan  # noqa: E402

PAPER = SafetyParams(profile="paper")

SIZES = (30, 50, 100, 200, 500, 1000, 2000)
DENSITIES = (0.1, 0.2)
_SQRT2 = math.sqrt(2.0)


def python_astar(occ: np.ndarray, start, goal) -> tuple[float, int]:
    """Plain heapq A* (8-connected, Euclidean h, no corner cutting): (length, expansions)."""
    h, w = occ.shape
    blocked = occ.ravel().tolist()
    n = h * w
    g = [math.inf] * n
    closed = [False] * n
    gx, gy = goal
    s = start[1] * w + start[0]
    t = goal[1] * w + goal[0]
    g[s] = 0.0
    heap = [(math.hypot(start[0] - gx, start[1] - gy), s)]
    moves = [(1, 0, 1.0), (-1, 0, 1.0), (0, 1, 1.0), (0, -1, 1.0),
             (1, 1, _SQRT2), (-1, 1, _SQRT2), (1, -1, _SQRT2), (-1, -1, _SQRT2)]
    expanded = 0
    while heap:
        _, u = heapq.heappop(heap)
        if closed[u]:
            continue
        closed[u] = True
        if u == t:
            return g[u], expanded
        expanded += 1
        uy, ux = divmod(u, w)
        for dx, dy, c in moves:
            vx, vy = ux + dx, uy + dy
            if not (0 <= vx < w and 0 <= vy < h):
                continue
            v = vy * w + vx
            if blocked[v] or closed[v]:
                continue
            if dx and dy and (blocked[uy * w + vx] or blocked[vy * w + ux]):
                continue
            ng = g[u] + c
            if ng < g[v]:
                g[v] = ng
                heapq.heappush(heap, (ng + math.hypot(vx - gx, vy - gy), v))
    return math.inf, expanded


PRUNED = AdaptiveAStarParams(complete=False)


def build_c_refs(tmp: Path):
    """Compile benchmarks/c/astar_ref.c with gcc -O3; (heap, bucket) callables or None without gcc."""
    cc = shutil.which("gcc")
    if cc is None:
        return None
    so = tmp / "astar_ref.so"
    subprocess.run([cc, "-O3", "-shared", "-fPIC", "-o", str(so), str(REPO / "benchmarks" / "c" / "astar_ref.c"), "-lm"],
                   check=True)
    lib = ctypes.CDLL(str(so))
    p, i = ctypes.c_void_p, ctypes.c_int

    def wrap(fn):
        fn.restype = ctypes.c_int64
        fn.argtypes = [p, i, i, i, i, i, i, p, p, p]

        def run(occ: np.ndarray, s, t):
            o = np.ascontiguousarray(occ, np.uint8)
            h, w = o.shape
            length, expanded = ctypes.c_double(), ctypes.c_int64()
            path = np.empty((h * w, 2), np.int32)
            k = fn(o.ctypes.data, h, w, s[0], s[1], t[0], t[1], ctypes.byref(length), ctypes.byref(expanded),
                   path.ctypes.data)
            return length.value, expanded.value, path[:k]
        return run

    return wrap(lib.astar_heap), wrap(lib.astar_bucket)


def bench_c(n: int, density: float, c_heap, c_bucket) -> dict:
    """Traditional A* (the planner's call and the front door) against the C references."""
    import spraypath
    from spraypath.core.safety.profile import safety_model

    grid = random_map(n, density, seed=1)
    s, t = grid.meta["start"], grid.meta["goal"]
    params = AStarParams(corner_cutting=False)
    fd = spraypath.plan(grid, planner="traditional")  # warm: kernels, the map's fields
    search = safety_model(grid, safety=fd.problem.safety, robot=fd.problem.robot).search_grid_for(s, t)
    occ, socc = grid.occupancy, search.occupancy
    runs = {
        "trad": lambda: plan_traditional_astar(grid, s, t, params=params),
        "heap": lambda: c_heap(occ, s, t),
        "bucket": lambda: c_bucket(occ, s, t),
        "front": lambda: spraypath.plan(grid, planner="traditional"),
        "fheap": lambda: c_heap(socc, s, t),
    }
    reps = 11 if n <= 200 else (5 if n <= 1000 else 3)
    times: dict[str, list[float]] = {k: [] for k in runs}
    kern: dict[str, list[float]] = {"trad": [], "front": []}
    out: dict = {}
    for i in range(reps):
        for k, fn in (list(runs.items())[::-1] if i % 2 else runs.items()):
            t0 = time.perf_counter()
            out[k] = fn()
            times[k].append(time.perf_counter() - t0)
        kern["trad"].append(out["trad"].metrics.time_s)
        kern["front"].append(out["front"].search.metrics.time_s)
    med = {k: statistics.median(v) for k, v in times.items()}
    trad, front = out["trad"], out["front"]
    same = (math.isclose(trad.metrics.length_cells, out["heap"][0], abs_tol=1e-9)
            and math.isclose(trad.metrics.length_cells, out["bucket"][0], abs_tol=1e-9)
            and np.array_equal(trad.path_cells, out["bucket"][2]))
    f_len = front.search.metrics.length_cells if front.success else math.inf
    f_same = (not front.success and not math.isfinite(out["fheap"][0])) or math.isclose(f_len, out["fheap"][0], abs_tol=1e-9)
    return {"n": n, "density": density, "reps": reps, **med,
            "kernel": statistics.median(kern["trad"]), "fkernel": statistics.median(kern["front"]),
            "same": same, "f_same": f_same, "front_ok": front.success, "len": trad.metrics.length_cells, "f_len": f_len}


def bench_map(n: int, density: float) -> dict:
    grid = random_map(n, density, seed=1)
    s, t = grid.meta["start"], grid.meta["goal"]
    reps = 7 if n <= 200 else (5 if n <= 500 else 3)
    params = AStarParams(corner_cutting=False)
    door_trad = Problem(grid, s, t, planner="traditional", safety=PAPER)
    door_trad = door_trad.with_(params=dataclasses.replace(door_trad.params, traditional=params))
    plan_traditional_astar(grid, s, t, params=params)  # warm: kernel loaded, clearance cached
    plan_adaptive_astar(grid, s, t)
    front_plan(door_trad)
    front_plan(Problem(grid, s, t, planner="adaptive", safety=PAPER))
    t0 = time.perf_counter()
    graph = grid_graph(grid, connectivity=8, corner_cutting=False)
    build_s = time.perf_counter() - t0
    src, dst = node_index(grid, s), node_index(grid, t)
    py_reps = 5 if n <= 200 else (3 if n <= 500 else (1 if n <= 1000 else 0))
    runs = {
        "trad": lambda: plan_traditional_astar(grid, s, t, params=params),
        "adapt": lambda: plan_adaptive_astar(grid, s, t),
        "door_trad": lambda: front_plan(Problem(grid, s, t, planner="traditional", safety=PAPER,
                                                params=door_trad.params)),
        "door_adapt": lambda: front_plan(Problem(grid, s, t, planner="adaptive", safety=PAPER)),
        "pruned": lambda: plan_adaptive_astar(grid, s, t, params=PRUNED),
        "scipy": lambda: dijkstra(graph, directed=True, indices=src),
        "python": lambda: python_astar(grid.occupancy, s, t),
    }
    # Interleaved: each repetition runs every method once (alternating the order), so load from
    # other processes on the shared machine, and cache state, hit all of them alike.
    times: dict[str, list[float]] = {k: [] for k in runs}
    out: dict = {}
    kernel = []
    for i in range(reps):
        # every other repetition in reverse order, so no method always runs right after another
        for k, fn in (list(runs.items())[::-1] if i % 2 else runs.items()):
            if k == "python" and i >= py_reps:
                continue
            t0 = time.perf_counter()
            out[k] = fn()
            times[k].append(time.perf_counter() - t0)
        kernel.append(out["trad"].metrics.time_s)
    med = {k: (statistics.median(v) if v else math.nan) for k, v in times.items()}
    trad, adapt, dist, py = out["trad"], out["adapt"], out["scipy"], out.get("python")
    dt, da = out["door_trad"].search.metrics, out["door_adapt"].search.metrics
    same = (dt.expanded == trad.metrics.expanded and dt.length_cells == trad.metrics.length_cells
            and da.expanded == adapt.metrics.expanded and da.length_cells == adapt.metrics.length_cells)
    trad_s, adapt_s, scipy_s, py_s = med["trad"], med["adapt"], med["scipy"], med["python"]
    kern_s = statistics.median(kernel)
    best = float(dist[dst])
    agree = trad.success and math.isclose(trad.metrics.length_cells, best, abs_tol=1e-6)
    if py is not None:
        agree = agree and math.isclose(py[0], best, abs_tol=1e-6)
    return {
        "n": n, "density": density, "reps": reps, "py_reps": py_reps,
        "trad": trad_s, "kernel": kern_s, "adapt": adapt_s, "pruned": med["pruned"], "scipy": scipy_s, "build": build_s, "python": py_s,
        "exp_trad": trad.metrics.expanded, "exp_adapt": adapt.metrics.expanded,
        "len_trad": trad.metrics.length_cells, "len_adapt": adapt.metrics.length_cells if adapt.success else math.nan,
        "adapt_ok": adapt.success, "agree": agree, "door_trad": med["door_trad"], "door_adapt": med["door_adapt"],
        "same": same,
    }


def compile_times() -> tuple[tuple[float, float], tuple[float, float]]:
    """((import s, first plan s) in a fresh process with an empty numba cache, the same for a
    second process that finds the cache the first one wrote)."""
    code = (
        "import time; t=time.perf_counter(); import numpy as np; "
        "from spraypath.core.planners import plan_adaptive_astar, plan_traditional_astar; "
        "from spraypath.core.grid import GridMap; "
        "t1=time.perf_counter(); g=GridMap(np.zeros((5, 5), bool)); "
        "plan_adaptive_astar(g, (0, 0), (4, 4)); plan_traditional_astar(g, (0, 0), (4, 4)); "
        "print(t1-t, time.perf_counter()-t1)"
    )
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)

        def run() -> tuple[float, float]:
            out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True, cwd=REPO)
            a, b = out.stdout.split()
            return float(a), float(b)

        cold = run()
        warm = run()
    return cold, warm


def front_door_overhead(sizes=(30, 200, 500, 1000), blocks: int = 9) -> None:
    """CPU time per call [ms] of each inner planner and of the front door on the same problem."""
    print("\nfront door's own cost: CPU ms per call (median over interleaved blocks), paper profile; "
          f"load average {os.getloadavg()[0]:.1f}")
    print("| map | trad | door trad | door - trad | adapt | door adapt | door - adapt | door/adapt |")
    print("|---|---|---|---|---|---|---|---|")
    for n in sizes:
        grid = random_map(n, 0.1, seed=1)
        s, t = grid.meta["start"], grid.meta["goal"]
        calls = max(2, int(400 / max(1.0, (n / 30) ** 1.5)))
        fns = {
            "trad": lambda: plan_traditional_astar(grid, s, t),
            "door_trad": lambda: front_plan(Problem(grid, s, t, planner="traditional", safety=PAPER)),
            "adapt": lambda: plan_adaptive_astar(grid, s, t),
            "door_adapt": lambda: front_plan(Problem(grid, s, t, planner="adaptive", safety=PAPER)),
        }
        per: dict[str, list[float]] = {k: [] for k in fns}
        for f in fns.values():
            f()
        for b in range(blocks):
            for k, f in (list(fns.items())[::-1] if b % 2 else fns.items()):
                c0 = time.process_time()
                for _ in range(calls):
                    f()
                per[k].append((time.process_time() - c0) / calls)
        m = {k: statistics.median(v) * 1e3 for k, v in per.items()}
        print(f"| {n}x{n} 10% | {m['trad']:.3f} | {m['door_trad']:.3f} | {m['door_trad'] - m['trad']:+.3f} | "
              f"{m['adapt']:.3f} | {m['door_adapt']:.3f} | {m['door_adapt'] - m['adapt']:+.3f} | "
              f"{m['door_adapt'] / m['adapt']:.2f} |", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="sizes 30-200 only")
    ap.add_argument("--c-only", action="store_true", help="only the table against the C references")
    ap.add_argument("--overhead-only", action="store_true", help="only the front door's own cost")
    args = ap.parse_args()
    if args.overhead_only:
        front_door_overhead()
        return
    sizes = [n for n in SIZES if n <= 200] if args.quick else SIZES
    cold, warm = ((math.nan, math.nan), (math.nan, math.nan)) if args.c_only else compile_times()
    ms = lambda v: "-" if math.isnan(v) else (f"{v * 1e3:.3g}" if v < 1 else f"{v * 1e3:.0f}")  # noqa: E731
    ratio = lambda a, b: "-" if math.isnan(a) else f"{a / b:.2f}"  # noqa: E731
    if not args.c_only:
        print("| map | trad ms | kernel ms | adapt ms | adapt/pruned | scipy ms (build) | python ms | scipy/trad | python/trad "
              "| expanded trad / adapt | length trad / adapt | agree | door trad / adapt ms | door/trad, door/adapt "
              "| scipy/door trad | same |")
        print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for n in ([] if args.c_only else sizes):
        for d in DENSITIES:
            r = bench_map(n, d)
            py = ms(r["python"]) + ("" if r["py_reps"] in (0, 5) else f" (x{r['py_reps']})")
            print(
                f"| {n}x{n} {d:.0%} | {ms(r['trad'])} | {ms(r['kernel'])} | {ms(r['adapt'])} | "
                f"{ratio(r['adapt'], r['pruned'])} | "
                f"{ms(r['scipy'])} ({ms(r['build'])}) | {py} | {ratio(r['scipy'], r['trad'])} | "
                f"{ratio(r['python'], r['trad'])} | {r['exp_trad']} / {r['exp_adapt']} | "
                f"{r['len_trad']:.1f} / {r['len_adapt']:.1f}{'' if r['adapt_ok'] else ' (fail)'} | "
                f"{'yes' if r['agree'] else 'NO'} | {ms(r['door_trad'])} / {ms(r['door_adapt'])} | "
                f"{ratio(r['door_trad'], r['trad'])}, {ratio(r['door_adapt'], r['adapt'])} | "
                f"{ratio(r['scipy'], r['door_trad'])} | {'yes' if r['same'] else 'NO'} |",
                flush=True,
            )
    tmp = Path(tempfile.mkdtemp(prefix="bench-astar-"))
    refs = build_c_refs(tmp)
    if refs is None:
        print("\n(no gcc: the C references are skipped)")
    else:
        print(f"\nTraditional A* against C (gcc -O3), load average {os.getloadavg()[0]:.1f} at the start\n")
        print("| map | trad ms | kernel ms | C heap ms | C bucket ms | trad / C heap | kernel / C heap | trad / C bucket "
              "| front door ms (kernel) | C heap on its grid ms | front / C | lengths equal |")
        print("|---|---|---|---|---|---|---|---|---|---|---|---|")
        for n in [n for n in (200, 1000, 2000) if n in sizes]:
            for d in DENSITIES:
                r = bench_c(n, d, *refs)
                fl = f"{r['f_len']:.1f}" if r["front_ok"] else "no path"
                print(f"| {n}x{n} {d:.0%} | {ms(r['trad'])} | {ms(r['kernel'])} | {ms(r['heap'])} | {ms(r['bucket'])} | "
                      f"{r['trad'] / r['heap']:.2f} | {r['kernel'] / r['heap']:.2f} | {r['trad'] / r['bucket']:.2f} | "
                      f"{ms(r['front'])} ({ms(r['fkernel'])}) | {ms(r['fheap'])} | {r['front'] / r['fheap']:.2f} | "
                      f"{'yes' if r['same'] else 'NO'} ({r['len']:.1f}); front {'yes' if r['f_same'] else 'NO'} ({fl}) |",
                      flush=True)
        print(f"load average at the end {os.getloadavg()[0]:.1f}")
        shutil.rmtree(tmp, ignore_errors=True)
    if args.c_only:
        return
    print(f"\nnumba, fresh process with an empty cache: import {cold[0]:.2f} s, first plans (compile both "
          f"kernels) {cold[1]:.2f} s; second process (loads that cache): import {warm[0]:.2f} s, first plans "
          f"{warm[1]:.2f} s")
    front_door_overhead()


if __name__ == "__main__":
    main()
