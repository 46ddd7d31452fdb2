"""The studio's first plan after the footprint changes, on 500 x 500 maps (target: under 2 s).

The studio plans a map under a million cells on a thread of its own process
(``studio.plan_service.PlanWorker``), by :func:`studio.plan_service.run_plan`; this calls it the
same way. A new footprint (another length or width in the Robot section) finds none of its
lattice's tables cached (the swept masks of every move at every heading), while the map's own
fields are (the same map was planned before). So, per map and planner (``adaptive``, which plans a
rectangle with the heading-aware lattice, and ``pipeline``: the lattice, the Q-learning repair and
the B-spline), for ``--sizes`` footprints never used before in the process, 1.0-1.3 m wide and
2.0-2.6 m long: the wall time of the **first** plan with the new footprint, then of the same plan
again (everything cached); interleaved with the **named peer**, the same planner for the disc
inscribed in that rectangle (the disc's first plan after a radius change). Medians over the sizes,
and the maximum of the first plans; the load average is printed beside them (the machine may be
shared).

Maps, 500 x 500 cells: ``tunnel:7`` generated at 4 cm (its first 500 columns; a coal-mine roadway
20 m long), and the Nav2 warehouse SLAM map (3 cm) of the shared benchmark maps, cut to the 500 x
500 window with the most free cells, when ``--maps-dir`` has it. Endpoints: the ends of a long route
where the largest rectangle fits (:func:`core.safety.oriented.footprint_endpoints`), the same for
every size.

Run: ``python benchmarks/bench_footprint_studio.py [--sizes 5] [--maps-dir DIR]``
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
import warnings
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from spraypath import core  # noqa: E402
from spraypath.core.grid import GridMap  # noqa: E402
from spraypath.core.robot import RobotParams  # noqa: E402
from spraypath.core.safety.oriented import footprint_endpoints  # noqa: E402
from spraypath.core.warmup import warmup  # noqa: E402
from spraypath.studio.plan_service import PlanRequest, run_plan  # noqa: E402

N = 500


def _crop_free(grid: GridMap, name: str) -> GridMap:
    """The ``N x N`` window of ``grid`` with the most free, known cells (a 50-cell search step)."""
    free = ~grid.resolve_unknown("obstacle").occupancy
    h, w = free.shape
    best, at = -1, (0, 0)
    for y in range(0, max(1, h - N + 1), 50):
        for x in range(0, max(1, w - N + 1), 50):
            n = int(free[y:y + N, x:x + N].sum())
            if n > best:
                best, at = n, (y, x)
    y, x = at
    occ = np.ascontiguousarray(grid.occupancy[y:y + N, x:x + N])
    unk = grid.unknown[y:y + N, x:x + N] if grid.unknown is not None else None
    return GridMap(occ, resolution=grid.resolution, unknown=unk, name=name)


def _maps(maps_dir: Path) -> list[GridMap]:
    t = core.load_map("tunnel:7:0.04")
    out = [GridMap(np.ascontiguousarray(t.occupancy[:N, :N]), resolution=t.resolution, name="tunnel:7@4cm[500x500]")]
    wh = maps_dir / "warehouse.yaml"
    if wh.exists():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            out.append(_crop_free(core.load_map(str(wh)), "warehouse@3cm[500x500]"))
    else:
        print(f"(no {wh}: the generated roadway only)")
    return out


def _timed(req: PlanRequest) -> tuple[float, bool]:
    t0 = time.perf_counter()
    out = run_plan(req)
    return time.perf_counter() - t0, bool(out.success)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, default=5, help="footprints never used before, per map and planner")
    ap.add_argument("--maps-dir", default=str(REPO.parent / "shared" / "benchmarks" / "ros_maps"))
    args = ap.parse_args()
    t_w = warmup("planners", "pipeline")
    print(f"warm-up {t_w:.1f} s; load average {os.getloadavg()[0]:.2f} at start")
    rng = np.random.default_rng(0)
    used: set[tuple[float, float]] = set()
    rows = []
    for grid in _maps(Path(args.maps_dir)):
        s, g = footprint_endpoints(grid, robot=RobotParams(length_m=2.6, width_m=1.3))
        run_plan(PlanRequest("adaptive", grid, s, g, robot=RobotParams()))  # the map's own fields, once
        for planner in ("adaptive", "pipeline"):
            first, again, disc_first, ok = [], [], [], True
            for _ in range(args.sizes):
                while True:
                    size = (round(float(rng.uniform(2.0, 2.6)), 3), round(float(rng.uniform(1.0, 1.3)), 3))
                    if size not in used:
                        used.add(size)
                        break
                rect = RobotParams(length_m=size[0], width_m=size[1])
                disc = RobotParams(radius_m=round(rect.inscribed_radius_m + 1e-3 * len(used), 4))  # a new radius too
                dt, good = _timed(PlanRequest(planner, grid, s, g, robot=rect))
                first.append(dt)
                ok &= good
                again.append(_timed(PlanRequest(planner, grid, s, g, robot=rect))[0])
                disc_first.append(_timed(PlanRequest(planner, grid, s, g, robot=disc))[0])
            rows.append((grid.name, planner, statistics.median(first), max(first), statistics.median(again),
                         statistics.median(disc_first), ok, os.getloadavg()[0]))
    print(f"{'map':<26} {'planner':<9} {'first ms':>9} {'max ms':>8} {'again ms':>9} {'disc 1st':>9} {'ratio':>6} "
          f"{'all ok':>6} {'load':>5}")
    for name, planner, f, fmax, a, d, ok, load in rows:
        print(f"{name:<26} {planner:<9} {1e3 * f:>9.0f} {1e3 * fmax:>8.0f} {1e3 * a:>9.0f} {1e3 * d:>9.0f} "
              f"{f / max(d, 1e-9):>6.1f} {str(ok):>6} {load:>5.2f}")
    worst = max(r[3] for r in rows)
    print(f"slowest first plan after a footprint change: {worst:.2f} s (target < 2 s)")


if __name__ == "__main__":
    main()
