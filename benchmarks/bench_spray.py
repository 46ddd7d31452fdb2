"""Spray coverage: our numba cell-walk kernel against plain numpy ray casting of the same rays.

Cases

* ``tunnel:7`` (the bundled roadway, 200 x 100 at 0.2 m): coverage of the pipeline's smoothed path
  (``spraypath.plan``, the default robot; target < 50 ms after warm-up);
* ROS ``depot`` (5 cm cells): coverage of the front door's adaptive-A* path for the default robot
  (``spraypath.plan(..., planner="adaptive")``) between two far free cells;
* a 2000 x 2000 serpentine roadway at 0.25 m (500 m x 500 m, 5 m wide with rough walls) along its
  ~3.3 km centreline (target < 2 s).

``ours`` is the whole :func:`core.spray.spray_coverage` (scope, surfaces, the visibility kernel with
reach and incidence, per-element best pose, fractions, uncovered polylines). The peer is plain
numpy: per pose, every rib cell within reach horizontally gets a ray sampled every 1/8 cell from
the nozzle to the cell's face point, vectorised over the rays; a ray is clear when its first
obstacle sample lies in the target cell. The peer does the 2-D line of sight only (less work than
ours), and sampling can step over a cell corner, so the table also gives how often the two agree.
On the big map the peer runs on the first ``--peer-poses`` poses and its time is scaled up to all
poses (stated in the table).

``ours`` is the inner coverage (the named figure against the peer). Beside it, ``door``: the front
door users call, ``spraypath.spray(Problem.for_path(grid, path), path_m=path)`` on the same path
(coverage plus the spray stations, :func:`core.spray.spray_plan`), median of the same repeats,
interleaved with ``ours``; ``door / ours`` is what the stations and the front door add.

Run: ``.venv/bin/python benchmarks/bench_spray.py [--repeats 7]``
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from spraypath.core import load_map  # noqa: E402
from spraypath.core.api import Problem, plan, spray  # noqa: E402
from spraypath.core.grid import GridMap  # noqa: E402
from spraypath.core.spray import SprayParams, nozzle_points, poses_along, spray_coverage  # noqa: E402
from spraypath.core.spray import _kernel  # noqa: E402
from spraypath.core.spray.surfaces import build_surfaces  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
ROS = REPO.parent / "shared" / "benchmarks" / "ros_maps"


def serpentine(n: int = 2000, res: float = 0.25, width_m: float = 5.0, legs: int = 7, seed: int = 0):
    """A rock block with ``legs`` parallel roadways joined at alternate ends, rough walls; its centreline."""
    rng = np.random.default_rng(seed)
    occ = np.ones((n, n), bool)
    half = int(round(width_m / res / 2))
    margin = 40
    ys = np.linspace(margin + half, n - margin - half, legs).astype(int)
    x0, x1 = margin + half, n - margin - half
    pts = []
    for k, y in enumerate(ys):
        occ[y - half:y + half, x0 - half:x1 + half] = False
        a, b = (x0, x1) if k % 2 == 0 else (x1, x0)
        pts += [(a, y), (b, y)]
        if k + 1 < legs:
            xe = b
            occ[y:ys[k + 1] + 1, xe - half:xe + half] = False
    # rough walls: rock bumps along every wall
    free = ~occ
    from scipy import ndimage

    edge = free & ~ndimage.binary_erosion(free, iterations=3)
    cand = np.argwhere(edge)
    pick = cand[rng.choice(len(cand), size=len(cand) // 40, replace=False)]
    for y, x in pick:
        r = int(rng.integers(1, 3))
        occ[max(0, y - r):y + r + 1, max(0, x - r):x + r + 1] = True
    path = (np.array(pts, float) + 0.5) * res
    g = GridMap(occ, resolution=res, name=f"serpentine:{n}")
    return g, path


def numpy_los(grid: GridMap, cov_params: SprayParams, path_m: np.ndarray, *, max_poses: int | None = None):
    """The peer: sampled numpy ray casting of every (pose, rib cell within reach) ray.

    Returns (seconds, rays, set of (pose, rib) pairs seen, poses used)."""
    p = cov_params
    poses, _ = poses_along(path_m, p.pose_step_m)
    if max_poses is not None:
        poses = poses[:max_poses]
    surf = build_surfaces(grid, p, scope_points_m=_dense(path_m, grid.resolution / 2))
    t0 = time.perf_counter()
    noz = grid.world_to_grid(nozzle_points(poses, p)) + 0.5
    face = surf.face_grid + 0.5 - 1e-7 * surf.normal_grid
    cells = surf.cells
    occ = grid.occupancy
    seen = set()
    rays = 0
    reach_cells = p.reach_m[1] / grid.resolution
    for i, n in enumerate(noz):
        d = face - n
        L = np.hypot(d[:, 0], d[:, 1])
        k = np.nonzero(L <= reach_cells + 1.0)[0]
        if len(k) == 0:
            continue
        rays += len(k)
        ns = int(math.ceil(L[k].max() * 8)) + 2
        t = np.linspace(0.0, 1.0, ns)
        pts = n[None, None, :] + t[None, :, None] * d[k, None, :]  # (K, S, 2)
        cx = np.floor(pts[..., 0]).astype(np.int64)
        cy = np.floor(pts[..., 1]).astype(np.int64)
        cx = np.clip(cx, 0, grid.width - 1)
        cy = np.clip(cy, 0, grid.height - 1)
        hit = occ[cy, cx]
        # beyond each ray's own end the samples repeat the end (t in [0, 1] per ray): fine
        first = np.where(hit.any(1), hit.argmax(1), -1)
        ok = first >= 0
        fx = cx[np.arange(len(k)), np.maximum(first, 0)]
        fy = cy[np.arange(len(k)), np.maximum(first, 0)]
        vis = ok & (fx == cells[k, 0]) & (fy == cells[k, 1])
        for r in k[vis]:
            seen.add((i, int(r)))
    return time.perf_counter() - t0, rays, seen, len(poses)


def _dense(p, step):
    seg = np.hypot(*np.diff(p, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    q = np.linspace(0.0, s[-1], max(2, int(math.ceil(s[-1] / step)) + 1))
    return np.column_stack([np.interp(q, s, p[:, 0]), np.interp(q, s, p[:, 1])])


def kernel_los_pairs(grid, p, path_m, max_poses=None):
    """The (pose, rib) pairs our walk sees for the same rays (2-D line of sight only)."""
    poses, _ = poses_along(path_m, p.pose_step_m)
    if max_poses is not None:
        poses = poses[:max_poses]
    surf = build_surfaces(grid, p, scope_points_m=_dense(path_m, grid.resolution / 2))
    noz = grid.world_to_grid(nozzle_points(poses, p)) + 0.5
    face = surf.face_grid + 0.5 - 1e-7 * surf.normal_grid
    occ = np.ascontiguousarray(grid.occupancy.view(np.uint8))
    seen = set()
    reach_cells = p.reach_m[1] / grid.resolution
    for i, n in enumerate(noz):
        d = face - n
        k = np.nonzero(np.hypot(d[:, 0], d[:, 1]) <= reach_cells + 1.0)[0]
        for r in k:
            c = surf.cells[r]
            if _kernel.los_entry(occ, n[0], n[1], face[r, 0], face[r, 1], int(c[0]), int(c[1])) >= 0:
                seen.add((i, int(r)))
    return seen


def med(fn, repeats):
    ts = []
    out = None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts), out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--peer-poses", type=int, default=400)
    args = ap.parse_args()
    p = SprayParams()
    cases = []
    g = load_map("tunnel:7")
    pr = plan(Problem(g, planner="pipeline"))
    assert pr.curve_m is not None
    cases.append(("`tunnel:7` pipeline curve", g, np.asarray(pr.curve_m), None))
    if (ROS / "depot.yaml").exists():
        gd = load_map(str(ROS / "depot.yaml"))
        free = np.argwhere(gd.clearance_m > 0.6)
        a = free[np.argmin(free[:, 1])]
        b = free[np.argmax(free[:, 1])]
        pd = plan(Problem(gd, (int(a[1]), int(a[0])), (int(b[1]), int(b[0])), planner="adaptive"))
        if pd.success:
            cases.append(("ROS `depot` A* path", gd, pd.followed_m, None))
    gs, ps = serpentine()
    cases.append(("2000 x 2000 serpentine", gs, ps, args.peer_poses))

    spray_coverage(g, cases[0][2], params=p)  # warm-up (compile or cache-load)
    spray(Problem.for_path(g, cases[0][2]), path_m=cases[0][2], params=p)
    rows = []
    for name, grid, path, peer_poses in cases:
        reps = args.repeats if grid.width * grid.height < 1_000_000 else 3
        t_o, t_d = [], []
        cov = None
        for i in range(reps):  # interleaved, alternating which goes first
            for which in (("ours", "door") if i % 2 == 0 else ("door", "ours")):
                t0 = time.perf_counter()
                if which == "ours":
                    cov = spray_coverage(grid, path, params=p)
                    t_o.append(time.perf_counter() - t0)
                else:
                    sr = spray(Problem.for_path(grid, path), path_m=path, params=p)
                    t_d.append(time.perf_counter() - t0)
        assert cov is not None and sr.coverage.coverage == cov.coverage
        t_ours, t_door = statistics.median(t_o), statistics.median(t_d)
        t_peer, rays, seen_np, used = numpy_los(grid, p, path, max_poses=peer_poses)
        scale = len(cov.poses) / used
        seen_k = kernel_los_pairs(grid, p, path, max_poses=peer_poses)
        union = len(seen_np | seen_k)
        agree = 1.0 - len(seen_np ^ seen_k) / union if union else 1.0
        peer_full = t_peer * scale
        rows.append((name, grid, cov, t_ours, peer_full, rays, used, agree, len(seen_np - seen_k), len(seen_k - seen_np),
                     t_door, len(sr.stations.stations)))
        print(f"{name}: ours {t_ours * 1e3:.1f} ms, door {t_door * 1e3:.1f} ms, peer {peer_full * 1e3:.0f} ms"
              f"{'' if scale == 1 else f' (scaled from {used} of {len(cov.poses)} poses)'}, "
              f"coverage {cov.coverage:.3f}, path {cov.path_length_m:.0f} m", flush=True)
    print()
    print("| case | cells | m/cell | path [m] | poses | rib [m] | pairs | ours [ms] | numpy peer [ms] | peer / ours | "
          "LOS agreement | peer-only / ours-only | door [ms] (stations) | door / ours |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for name, grid, cov, t_ou, t_p, _rays, used, agree, po, ko, t_dd, n_st in rows:
        note = "" if used == len(cov.poses) else f" (x{len(cov.poses) / used:.0f} from {used} poses)"
        print(f"| {name} | {grid.width} x {grid.height} | {grid.resolution:g} | {cov.path_length_m:.0f} | {len(cov.poses)} | "
              f"{cov.wall_length_m:.0f} | {len(cov.pair_pose)} | **{t_ou * 1e3:.1f}** | {t_p * 1e3:.0f}{note} | "
              f"{t_p / t_ou:.0f}x | {agree:.4f} | {po} / {ko} | {t_dd * 1e3:.1f} ({n_st}) | {t_dd / t_ou:.2f} |")


if __name__ == "__main__":
    main()
