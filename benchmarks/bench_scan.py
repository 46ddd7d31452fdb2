"""Tunnel scans: a 40 m roadway scan to a grid, its coverage and its thickness, beside a plain-numpy
ray-casting peer.

Cases

* ``mesh``: the synthetic 40 m roadway (:func:`core.scan.synthetic.synthetic_roadway`, 5 m span,
  over-break pockets, 5 mm noise) as a ~200 k-face binary PLY in a survey frame (tilted, turned,
  moved): load, frame + grid + surface (:func:`core.scan.prepare_scan`), thickness to the arch,
  coverage of the real surface along the centreline (3-D ray casting), the stations;
* ``cloud``: 1 M points sampled on the same roadway (as a binary PLY of points): load, frame +
  grid + tube mesh, thickness.

``ours`` for the rays is :class:`core.scan.RayCaster` (the engine trimesh's ray module would pick:
Embree with embreex, trimesh's own with rtree, else our numba grid walker; the table names it).
The peer is plain numpy Moller-Trumbore vectorised over every face, one ray at a time, run on
``--peer-rays`` of the coverage's rays and scaled up to all of them (stated in the table); the
table gives how often the two agree on the first face hit.

``door``: the front door users call, ``spraypath.spray_scan`` (:func:`core.api.spray_scan`), beside
the inner figures: on the prepared scan with the same path and design (against the inner
thickness + coverage + stations, interleaved run by run; ``door / inner`` is what the door adds),
and from the PLY file itself (load, grid, surface, spray: against the mesh total).

Also printed: the machine's load average before and after (other jobs share the machine), and
the total of the mesh case against the 10 s target on 2 cores.

Run: ``.venv/bin/python benchmarks/bench_scan.py [--repeats 3] [--peer-rays 60]``
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from spraypath.core.api import spray_scan  # noqa: E402
from spraypath.core.scan import load_scan, prepare_scan, thickness  # noqa: E402
from spraypath.core.scan import synthetic as syn  # noqa: E402
from spraypath.core.scan.coverage import face_nozzle_heights, scan_coverage, scan_stations  # noqa: E402
from spraypath.core.scan.raycast import RayCaster  # noqa: E402
from spraypath.core.spray import SprayParams, nozzle_points, poses_along  # noqa: E402


def peer_first_hit(o: np.ndarray, d: np.ndarray, v0: np.ndarray, v1: np.ndarray, v2: np.ndarray,
                   tmax: np.ndarray) -> np.ndarray:
    """Plain numpy Moller-Trumbore: each ray against every face at once; the nearest face hit
    within ``tmax`` (-1 where none)."""
    d = d / np.linalg.norm(d, axis=1)[:, None]
    e1, e2 = v1 - v0, v2 - v0
    out = np.full(len(o), -1)
    for r in range(len(o)):
        p = np.cross(d[r], e2)
        det = np.einsum("ij,ij->i", e1, p)
        ok = np.abs(det) > 1e-14
        inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
        tv = o[r] - v0
        u = np.einsum("ij,ij->i", tv, p) * inv
        q = np.cross(tv, e1)
        w = (q @ d[r]) * inv
        t = np.einsum("ij,ij->i", e2, q) * inv
        hit = ok & (u >= 0) & (u <= 1) & (w >= 0) & (u + w <= 1) & (t > 1e-9) & (t <= tmax[r])
        if hit.any():
            out[r] = int(np.argmin(np.where(hit, t, np.inf)))
    return out


def median_time(fn, repeats: int):
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def coverage_rays(surface, path: np.ndarray, params: SprayParams, n: int, seed: int = 0):
    """``n`` of the rays the coverage casts (pairs within reach and incidence), drawn with ``seed``."""
    poses, _ = poses_along(path, params.pose_step_m)
    noz = nozzle_points(poses, params)
    targets = np.nonzero(~surface.floor)[0]
    nz = face_nozzle_heights(surface, targets, params)
    rng = np.random.default_rng(seed)
    o: list[np.ndarray] = []
    d: list[np.ndarray] = []
    tm: list[float] = []
    sk: list[int] = []
    while len(o) < n:
        i = int(rng.integers(len(poses)))
        k = int(rng.integers(len(targets)))
        org = np.array([noz[i, 0], noz[i, 1], nz[k]])
        v = surface.centres[targets[k]] - org
        dist = float(np.linalg.norm(v))
        if params.reach_m[0] <= dist <= params.reach_m[1] and -(v @ surface.normals[targets[k]]) / dist >= np.cos(np.radians(45)):
            o.append(org)
            d.append(v)
            tm.append(dist - 1e-3)
            sk.append(int(targets[k]))
    return np.array(o), np.array(d), np.array(tm), np.array(sk)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--peer-rays", type=int, default=60)
    args = ap.parse_args()
    load0 = os.getloadavg()
    print(f"machine: {os.cpu_count()} cores; load average before {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f}")
    s = syn.synthetic_roadway(length_m=40.0, station_m=0.08, profile_step_m=0.08, seed=1,
                              boxes=syn.DEFAULT_BOXES + (syn.Box("left", (24.0, 31.0), (0.5, 2.2), 0.3),))
    print(f"roadway: 40 m, {len(s.faces):,} faces, {len(s.vertices):,} vertices; exact fill {s.fill_m3:.3f} m^3, "
          f"under-break {s.underbreak_m3:.3f} m^3")
    params = SprayParams()
    with tempfile.TemporaryDirectory() as tmp:
        mesh_path = Path(tmp) / "roadway.ply"
        mesh_path.write_bytes(syn.ply_bytes(syn.transform(s.vertices), s.faces))
        cloud = syn.sample_cloud(s, count=1_000_000, seed=2)
        cloud_path = Path(tmp) / "cloud.ply"
        cloud_path.write_bytes(syn.ply_bytes(syn.transform(cloud)))
        # warm the compiled kernels once (numba's cache), as every command does before timing
        small = syn.synthetic_roadway(length_m=4.0, station_m=0.5, profile_step_m=0.5, boxes=())
        RayCaster(small.vertices, small.faces).first_hit(np.zeros((1, 3)), np.ones((1, 3)))
        rows = []
        t_load, scan = median_time(lambda: load_scan(mesh_path), args.repeats)
        t_prep, pr = median_time(lambda: prepare_scan(scan), args.repeats)
        t_th, th = median_time(lambda: thickness(pr.surface, s.profile), args.repeats)
        path = np.array([[0.3, 0.0], [39.7, 0.0]])
        t_cov, cov = median_time(lambda: scan_coverage(pr.surface, path, params=params), args.repeats)
        t_st, plan = median_time(lambda: scan_stations(cov, th.volume_m3), args.repeats)
        total = t_load + t_prep + t_th + t_cov + t_st
        summ = th.summary(pr.surface.areas)
        rows += [("mesh: load PLY", t_load, f"{len(scan.faces):,} faces"),
                 ("mesh: frame + grid + surface", t_prep, f"grid {pr.grid.width} x {pr.grid.height} at 0.1 m, "
                  f"{pr.grid.unknown_fraction:.0%} unknown"),
                 ("mesh: thickness", t_th, f"fill {summ['fill_m3']:.3f} m^3 ({summ['fill_m3'] / s.fill_m3 - 1:+.2%} "
                  f"vs exact), under-break {summ['underbreak_m2']:.2f} m^2"),
                 ("mesh: coverage (3-D rays)", t_cov, f"{cov.rays:,} rays ({cov.engine}), {cov.area_coverage:.1%} covered"),
                 ("mesh: stations", t_st, f"{len(plan.stations)} stations, {plan.time_s / 60:.0f} min"),
                 ("mesh: total", total, "target < 10 s on 2 cores")]
        # the front door on the same prepared scan, path and design, interleaved with the inner steps
        t_in, t_door, cpu_in, cpu_door = [], [], [], []
        for i in range(args.repeats):
            for which in (("inner", "door") if i % 2 == 0 else ("door", "inner")):
                c0, w0 = time.process_time(), time.perf_counter()
                if which == "inner":
                    th_i = thickness(pr.surface, s.profile)
                    scan_stations(scan_coverage(pr.surface, path, params=params), th_i.volume_m3)
                    t_in.append(time.perf_counter() - w0)
                    cpu_in.append(time.process_time() - c0)
                else:
                    door = spray_scan(pr, path_m=path, design=s.profile, params=params)
                    t_door.append(time.perf_counter() - w0)
                    cpu_door.append(time.process_time() - c0)
        m_in, m_door = statistics.median(t_in), statistics.median(t_door)
        t_file, door_file = median_time(lambda: spray_scan(mesh_path, path_m=path, design=s.profile, params=params),
                                        args.repeats)
        rows += [("mesh: inner thickness + coverage + stations", m_in, f"CPU {statistics.median(cpu_in):.3f} s"),
                 ("mesh: door spray_scan(prepared, path_m)", m_door,
                  f"door / inner {m_door / m_in:.2f} (CPU {statistics.median(cpu_door):.3f} s); "
                  f"{len(door.stations.stations)} stations, {door.coverage.area_coverage:.1%} covered"),
                 ("mesh: door spray_scan(PLY file, path_m)", t_file,
                  f"door / mesh total {t_file / total:.2f}; grid {door_file.prepared.grid.width} x "
                  f"{door_file.prepared.grid.height}")]
        # the peer on a sample of the coverage's rays
        rc = RayCaster(pr.surface.vertices, pr.surface.faces)
        o, d, tm, sk = coverage_rays(pr.surface, path, params, args.peer_rays)
        t_ours_s, (ours, _) = median_time(lambda: rc.first_hit(o, d, max_t=tm), args.repeats)
        v0 = np.ascontiguousarray(pr.surface.vertices[pr.surface.faces[:, 0]])
        v1 = np.ascontiguousarray(pr.surface.vertices[pr.surface.faces[:, 1]])
        v2 = np.ascontiguousarray(pr.surface.vertices[pr.surface.faces[:, 2]])
        t_peer_s, peer = median_time(lambda: peer_first_hit(o, d, v0, v1, v2, tm), 1)
        agree = float((peer == ours).mean())
        per_ray_ours = t_cov / max(cov.rays, 1)
        per_ray_peer = t_peer_s / len(o)
        rows += [(f"rays: ours on {len(o)} rays", t_ours_s, f"{rc.engine}"),
                 (f"rays: numpy peer on {len(o)} rays", t_peer_s, f"agrees on {agree:.0%} of the rays"),
                 ("rays: peer scaled to the coverage", per_ray_peer * cov.rays,
                  f"{per_ray_peer * 1e3:.1f} ms/ray vs ours {per_ray_ours * 1e6:.2f} us/ray (whole coverage)")]
        t_cload, cscan = median_time(lambda: load_scan(cloud_path), args.repeats)
        t_cprep, cpr = median_time(lambda: prepare_scan(cscan), args.repeats)
        t_cth, cth = median_time(lambda: thickness(cpr.surface, s.profile), args.repeats)
        csum = cth.summary(cpr.surface.areas)
        rows += [("cloud: load 1 M points", t_cload, ""),
                 ("cloud: frame + grid + tube mesh", t_cprep, f"{cpr.surface.n_faces:,} tube faces"),
                 ("cloud: thickness", t_cth, f"fill {csum['fill_m3']:.3f} m^3 ({csum['fill_m3'] / s.fill_m3 - 1:+.2%} vs exact)")]
    w = max(len(r[0]) for r in rows)
    print(f"\n{'stage'.ljust(w)}  median s  notes (medians of {args.repeats})")
    for name, t, note in rows:
        print(f"{name.ljust(w)}  {t:8.3f}  {note}")
    load1 = os.getloadavg()
    print(f"\nload average after {load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f}")


if __name__ == "__main__":
    main()
