"""``spraypath scan SCAN``: a 3-D tunnel scan (mesh or point cloud) to an occupancy grid.

    spraypath scan SCAN [--resolution M] [--out GRID.yaml] [--unit m|mm] [--up z|y]
                        [--band-m MIN,MAX] [--seed N]

Finds the floor plane (RANSAC, ``--seed``) and the roadway axis (PCA of the floor), and slices the
scan over the robot's height band above the floor into a grid in the roadway frame; cells the scan
never saw are unknown (205 in the PGM). ``--out`` writes it by extension (``.yaml``: ROS
map_server YAML + PGM beside it; ``.npz``; ``.png``/``.pgm``). Exit 0 on success, 2 for a bad file
or option (one line on stderr).
"""

from __future__ import annotations

import argparse
import math


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "scan",
        help="a 3-D tunnel scan (PLY, OBJ, STL, GLB mesh or point cloud; XYZ points) to an occupancy grid",
        description="Find the floor (RANSAC) and the roadway axis (PCA) of a scan and slice it over the robot's "
        "height band into an occupancy grid in the roadway frame (x along the axis, z up from the floor); "
        "cells the scan never saw are unknown. Exit 0 on success, 2 on bad input.",
    )
    p.add_argument("scan", metavar="SCAN", help="a mesh (.ply, .obj, .stl, .glb) or point cloud (.ply, .xyz, .pts, .txt)")
    p.add_argument("--resolution", metavar="M", type=float, default=0.1, help="cell size [m] (default 0.1)")
    p.add_argument("--out", metavar="GRID.yaml", help="write the grid (.yaml ROS map + PGM, .npz, .png, .pgm)")
    p.add_argument("--unit", choices=("m", "mm"), default="m", help="the scan's unit (default m)")
    p.add_argument("--up", choices=("z", "y"), default="z", help="the scan's up axis (default z)")
    p.add_argument("--band-m", metavar="MIN,MAX", default="0.05,2.0",
                   help="heights above the floor that block the robot [m] (default 0.05,2.0)")
    p.add_argument("--seed", type=int, default=0, help="seed of the floor's RANSAC and the mesh sampling (default 0)")
    p.set_defaults(func=run)


def parse_band(text: str) -> tuple[float, float]:
    """``--band-m MIN,MAX`` as two metres with 0 <= MIN < MAX."""
    parts = text.replace(" ", "").split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        a, b = float(parts[0]), float(parts[1])
    except ValueError:
        raise ValueError(f"--band-m must be two numbers MIN,MAX in metres, got {text!r}") from None
    if not (math.isfinite(a) and math.isfinite(b)) or a < 0 or b <= a:
        raise ValueError(f"--band-m must be finite metres with 0 <= MIN < MAX, got {text!r}")
    return (a, b)


def check_resolution(value: float) -> float:
    """``--resolution`` in [0.005, 5] m."""
    if not (math.isfinite(value) and 0.005 <= value <= 5.0):
        raise ValueError(f"--resolution must be in [0.005, 5] m, got {value!r}")
    return value


def run(args: argparse.Namespace) -> int:
    from spraypath.core.io import describe_map, save_map
    from spraypath.core.io.dispatch import WRITABLE_SUFFIXES
    from spraypath.core.io.limits import max_cells
    from spraypath.core.scan import GridParams, load_scan, prepare_scan

    from ._common import nonnegative_int

    res = check_resolution(args.resolution)
    band = parse_band(args.band_m)
    seed = nonnegative_int(args.seed, "--seed")
    if args.out is not None:
        from pathlib import Path

        out = Path(args.out)
        if out.suffix.lower() not in WRITABLE_SUFFIXES:
            raise ValueError(f"--out {args.out}: cannot write maps of type {out.suffix or '(no extension)'!r}; "
                             f"writable: {', '.join(WRITABLE_SUFFIXES)}")
        if not (out.parent if str(out.parent) else Path(".")).is_dir():
            raise ValueError(f"--out {args.out}: folder {out.parent} does not exist")
    scan = load_scan(args.scan, unit=args.unit, up=args.up)
    prepared = prepare_scan(scan, grid=GridParams(resolution_m=res, band_m=band), seed=seed, max_cells=max_cells())
    fr, grid = prepared.frame, prepared.grid
    n = fr.floor.normal
    print(f"scan      {args.scan}: {scan.describe()}")
    print(f"floor     normal ({n[0]:.3f}, {n[1]:.3f}, {n[2]:.3f}), {fr.floor.inliers:,} points; "
          f"{fr.floor_width_m:.2f} m wide, {fr.floor_length_m:.2f} m long along the axis")
    print(f"grid      {describe_map(grid)}, {grid.unknown_fraction:.1%} unknown; band {band[0]:g}-{band[1]:g} m")
    if args.out:
        written = save_map(grid, args.out)
        print(f"wrote     {', '.join(str(p) for p in written)}")
    return 0
