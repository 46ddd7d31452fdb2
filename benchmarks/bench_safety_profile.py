"""What the ``robot`` safety profile costs against the ``paper`` profile, on 200x200 and 2000x2000.

Maps: the paper's random maps (``random_map(n, 0.1, seed)``, 1 m cells) resampled 10x to 0.1 m
cells, so that obstacles are 1 m blocks and a 0.8 m robot fits between many of them: 20 -> 200x200
and 200 -> 2000x2000 cells. Start and goal: the robot profile's default endpoints (a long geodesic
through the largest region the footprint fits), the same cells for both profiles.

Each profile runs the full pipeline (adaptive A* + Q-learning + B-spline; ``--mode adaptive``: the
search and metrics only, which isolates what the profile itself costs, since Q-learning then
repairs different segments in each profile). "cold" is the first plan
on a fresh grid (it computes the fields: the paper profile's centre EDT, the robot profile's exact
centre-to-square field and configuration space); "warm" a second plan on the same grid (the fields
are cached on the immutable grid). Medians over ``--repeats`` fresh grids per seed and over seeds.
The named peer is the ``paper`` profile itself; the ratio is robot / paper.

Every timed plan goes through the front door, as users call it: ``spraypath.plan(Problem(grid, s,
t, planner="pipeline", safety=SafetyParams(profile=...), params=PipelineParams(mode=...)))``. After
the warm plan, the inner ``run_pipeline`` runs once more on the same grid (``inner warm``), so the
front door's own cost shows as ``door/inner`` (about 1 expected).

Run: ``python benchmarks/bench_safety_profile.py [--repeats 3] [--seeds 3] [--big-seeds 1]``
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from spraypath.core import GridMap, random_map  # noqa: E402
from spraypath.core.safety import PipelineParams, run_pipeline  # noqa: E402
from spraypath.core.safety.profile import SafetyParams, default_endpoints  # noqa: E402
from spraypath.core.warmup import warmup  # noqa: E402
from spraypath.core.api import Problem, plan  # noqa: E402


def resampled(n_paper: int, seed: int, k: int = 10) -> GridMap:
    g = random_map(n_paper, 0.1, seed=seed)
    occ = np.kron(g.occupancy, np.ones((k, k), bool))
    return GridMap(occ, resolution=1.0 / k, name=f"random:{n_paper}:0.1:{seed} x{k}")


MODE = "full"


def time_profile(occ_grid: GridMap, s, t, profile: str) -> tuple[float, float, float, bool]:
    """(cold, warm, inner warm) [s] and success of one profile on a fresh copy of the grid."""
    fresh = GridMap(occ_grid.occupancy, resolution=occ_grid.resolution)
    safety = SafetyParams(profile=profile)
    p = PipelineParams(mode=MODE)
    t0 = time.perf_counter()
    r = plan(Problem(fresh, s, t, planner="pipeline", safety=safety, params=p))
    cold = time.perf_counter() - t0
    t0 = time.perf_counter()
    plan(Problem(fresh, s, t, planner="pipeline", safety=safety, params=p))
    warm = time.perf_counter() - t0
    t0 = time.perf_counter()
    run_pipeline(fresh, s, t, params=PipelineParams(mode=MODE, safety=safety))
    inner = time.perf_counter() - t0
    return cold, warm, inner, r.success


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--big-seeds", type=int, default=1)
    ap.add_argument("--mode", default="full", help="pipeline mode: full (default) or adaptive (A* only)")
    ap.add_argument("--sizes", default="200,2000", help="comma-separated map sides in cells (multiples of 10)")
    args = ap.parse_args()
    sizes = [int(v) for v in args.sizes.split(",")]
    global MODE
    MODE = args.mode
    warmup("pipeline")
    print(f"{'map':>10}  {'profile':>7}  {'cold ms':>9}  {'warm ms':>9}  {'inner warm':>10}  {'door/inner':>10}")
    for n_paper, seeds in [(n // 10, args.seeds if n < 1000 else args.big_seeds) for n in sizes]:
        rows: dict[str, list[tuple[float, float, float]]] = {"paper": [], "robot": []}
        for seed in range(1, seeds + 1):
            g = resampled(n_paper, seed)
            s, t = default_endpoints(g)
            for prof in ("paper", "robot"):  # one untimed run per map: first-touch effects
                time_profile(g, s, t, prof)
            for _ in range(args.repeats):
                for prof in ("paper", "robot"):
                    cold, warm, inner, ok = time_profile(g, s, t, prof)
                    rows[prof].append((cold, warm, inner))
                    if not ok:
                        print(f"  (seed {seed} {prof}: no path)")
        name = f"{n_paper * 10}x{n_paper * 10}"
        med = {}
        for prof in ("paper", "robot"):
            c = statistics.median(v[0] for v in rows[prof]) * 1e3
            w = statistics.median(v[1] for v in rows[prof]) * 1e3
            i = statistics.median(v[2] for v in rows[prof]) * 1e3
            med[prof] = (c, w)
            print(f"{name:>10}  {prof:>7}  {c:9.1f}  {w:9.1f}  {i:10.1f}  {w / i:10.3f}")
        sys.stdout.flush()
        print(f"{name:>10}  robot/paper ratio: cold {med['robot'][0] / med['paper'][0]:.2f}x, "
              f"warm {med['robot'][1] / med['paper'][1]:.2f}x")


if __name__ == "__main__":
    main()
