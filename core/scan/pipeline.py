"""The scan pipeline: a scan in, the roadway frame, the grid, the surface, and the spray plan out.

* :func:`prepare_scan`: the floor and the axis (:func:`~core.scan.frame.roadway_frame`), the scan in
  the roadway frame, its grid (:func:`~core.scan.occupancy.points_to_grid`; a mesh sampled on its
  surface first) and its surface (a mesh's faces, or a point cloud's tube mesh);
* :func:`scan_grid`: a scan file straight to a :class:`~core.grid.GridMap` (what
  :func:`core.io.load_map` does with a scan file);
* :func:`spray_scan`: along a path (the front door :func:`core.api.spray_scan` plans it with the
  fused pipeline on the grid unless one is given), the coverage of the real surface, the thickness
  to the design profile (the given one, else the roadway's median cross-section) and the stations
  with their time and material.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..grid import GridMap
from ..spray.params import SprayParams
from ..spray.plan import SprayPlan
from ..spray.report import json_clean
from .coverage import ScanCoverage, scan_coverage, scan_stations
from .errors import ScanFormatError
from .frame import RoadwayFrame, roadway_frame
from .headers import ScanLimits
from .load import Scan, load_scan
from .occupancy import GridParams, points_to_grid, sample_surface, surface_samples_needed
from .profile import DesignProfile, median_profile
from .surface import Surface, surface_from_mesh, tube_mesh
from .thickness import Thickness, ThicknessParams, thickness

__all__ = ["PreparedScan", "ScanSpray", "prepare_scan", "scan_grid", "spray_scan", "DEFAULT_RESOLUTION_M"]

DEFAULT_RESOLUTION_M = 0.1
"""Grid resolution of a scan read as a MAP without one [m/cell]."""


@dataclass(frozen=True, eq=False)
class PreparedScan:
    """A scan in the roadway frame, with its grid and its surface."""

    scan: Scan
    frame: RoadwayFrame
    points: np.ndarray
    """``(N, 3)`` the scan's points (vertices) in the roadway frame [m] (read-only)."""
    grid: GridMap
    surface: Surface
    grid_params: GridParams


def _tube_step(points: np.ndarray) -> float:
    """A bin size giving ~9 points per tube bin: sqrt(9 * area / points), area ~ 2 pi r L [m]."""
    r = float(np.median(np.hypot(points[:, 1], points[:, 2] - 0.5 * np.percentile(points[:, 2], 98))))
    length = float(np.ptp(points[:, 0]))
    area = max(2 * math.pi * r * length, 1e-6)
    return float(np.clip(math.sqrt(9.0 * area / len(points)), 0.05, 0.5))


def _grid(scan: Scan, frame: RoadwayFrame, pts: np.ndarray, gp: GridParams, *, seed: int, name: str,
          max_cells: int) -> GridMap:
    meta: dict[str, Any] = {
        "format": "scan", "source": scan.name,
        "scan": {"kind": "mesh" if scan.is_mesh else "points", "points": int(len(scan.points)),
                 "faces": int(len(scan.faces)) if scan.faces is not None else 0, "unit": scan.unit, "up": scan.up,
                 "band_m": list(gp.band_m), "seed": int(seed), "frame": frame.to_dict()},
    }
    if scan.is_mesh and scan.faces is not None:
        pts = sample_surface(pts, scan.faces, count=surface_samples_needed(pts, scan.faces, gp), seed=seed)
    return points_to_grid(pts, gp, name=name, meta=meta, max_cells=max_cells)


def prepare_scan(scan: Scan, *, grid: GridParams = GridParams(), seed: int = 0, max_cells: int = 25_000_000) -> PreparedScan:
    """The roadway frame, grid and surface of ``scan`` (RANSAC and surface sampling with ``seed``)."""
    frame = roadway_frame(scan.points, seed=seed)
    pts = frame.apply(scan.points)
    pts.setflags(write=False)
    g = _grid(scan, frame, pts, grid, seed=seed, name=Path(scan.name).name if scan.name else "", max_cells=max_cells)
    if scan.is_mesh and scan.faces is not None:
        surf = surface_from_mesh(pts, scan.faces)
    else:
        step = _tube_step(pts)
        surf = tube_mesh(pts, station_m=step, angle_step_m=step)
        g.meta["scan"]["tube_step_m"] = step
    return PreparedScan(scan=scan, frame=frame, points=pts, grid=g, surface=surf, grid_params=grid)


def scan_grid(path: str | Path, *, resolution_m: float = DEFAULT_RESOLUTION_M, unit: str = "m", up: str = "z",
              band_m: tuple[float, float] = (0.05, 2.0), seed: int = 0, max_cells: int = 25_000_000,
              limits: ScanLimits = ScanLimits()) -> GridMap:
    """The occupancy grid of the scan file ``path`` (as :func:`prepare_scan` makes it, without the
    surface)."""
    scan = load_scan(path, unit=unit, up=up, limits=limits)
    gp = GridParams(resolution_m=resolution_m, band_m=band_m)
    frame = roadway_frame(scan.points, seed=seed)
    return _grid(scan, frame, frame.apply(scan.points), gp, seed=seed, name=Path(path).name, max_cells=max_cells)


@dataclass(frozen=True, eq=False)
class ScanSpray:
    """The spray plan of a scanned roadway."""

    prepared: PreparedScan
    path_m: np.ndarray
    """``(N, 2)`` the route driven [m] (roadway frame = the grid's map frame)."""
    plan: Any
    """The :class:`core.api.PlanReport` of the route (None when a path was given)."""
    coverage: ScanCoverage
    thickness: Thickness
    stations: SprayPlan
    design_note: str
    """Where the design profile came from (said in every output)."""

    def to_dict(self) -> dict:
        """JSON-ready report (roadway frame, metres): ``coverage``, ``thickness`` (``fill_m3``,
        ``layer_m3``, ``underbreak_m2``, ...), ``stations``, ``time_s``, ``material_m3``, ..."""
        cov, th, st = self.coverage, self.thickness, self.stations
        surf = cov.surface
        areas = surf.areas
        vol = th.volume_m3
        tv = vol[cov.targets]
        unc = ~cov.covered
        stations = []
        for s in st.stations:
            f = cov.targets[s.elements]
            stations.append({
                "x_m": s.x_m, "y_m": s.y_m, "yaw_rad": s.yaw_rad, "s_m": s.s_m, "faces": int(len(f)),
                "area_m2": s.area_m2, "fill_m3": float(th.fill_m3[f].sum()), "layer_m3": float(th.layer_m3[f].sum()),
                "volume_m3": float(vol[f].sum()), "spray_s": s.spray_s, "material_m3": s.material_m3,
                "aim_m": [float(v) for v in s.aim_m],
            })
        summary = th.summary(areas)
        summary["uncovered_m3"] = float(tv[unc].sum())
        out = {
            "coverage": cov.area_coverage, "area_coverage": cov.area_coverage, "good_area_fraction": cov.good_area_fraction,
            "area_m2": cov.area_m2, "covered_area_m2": cov.covered_area_m2, "uncovered_area_m2": float(areas[cov.targets][unc].sum()),
            "faces": int(surf.n_faces), "target_faces": int(len(cov.targets)), "covered_faces": int(cov.covered.sum()),
            "thickness": summary, "design": self.design_note,
            "stations": stations, "station_lower_bound": st.lower_bound,
            "time_s": st.time_s, "drive_s": st.drive_s, "spray_s": st.spray_s, "setup_s": st.setup_s,
            "material_m3": st.material_m3, "path_length_m": cov.path_length_m,
            "path_m": np.round(self.path_m, 4).tolist(),
            "rays": cov.rays, "ray_engine": cov.engine, "surface": surf.source,
            "frame": {"frame_id": "map", "roadway_frame": self.prepared.frame.to_dict()},
            "grid": {"width": self.prepared.grid.width, "height": self.prepared.grid.height,
                     "resolution_m": self.prepared.grid.resolution, "origin": list(self.prepared.grid.origin),
                     "unknown_fraction": self.prepared.grid.unknown_fraction},
            "params": cov.params.to_dict(),
        }
        return json_clean(out)

    def stations_csv(self) -> str:
        """One row per station: position, heading, faces, area, fill, layer, volume, time, material."""
        import csv
        import io

        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(["station", "x_m", "y_m", "yaw_rad", "s_m", "faces", "area_m2", "fill_m3", "layer_m3", "volume_m3",
                    "spray_s", "material_m3", "aim_x_m", "aim_y_m", "aim_z_m"])
        for i, s in enumerate(self.to_dict()["stations"]):
            w.writerow([i + 1, f"{s['x_m']:.4f}", f"{s['y_m']:.4f}", f"{s['yaw_rad']:.5f}", f"{s['s_m']:.3f}", s["faces"],
                        f"{s['area_m2']:.4f}", f"{s['fill_m3']:.5f}", f"{s['layer_m3']:.5f}", f"{s['volume_m3']:.5f}",
                        f"{s['spray_s']:.2f}", f"{s['material_m3']:.5f}", *(f"{v:.4f}" for v in s["aim_m"])])
        return buf.getvalue()


def spray_scan(prepared: PreparedScan, path_m: np.ndarray, *, design: DesignProfile | None = None,
               params: SprayParams = SprayParams(), thickness_params: ThicknessParams | None = None, plan: Any = None,
               engine: str = "auto") -> ScanSpray:
    """The spray plan of ``prepared`` along ``path_m`` (roadway frame [m]; see the module
    docstring). ``plan``: the :class:`core.api.PlanReport` the path came from, kept in the result
    (the front door, :func:`core.api.spray_scan`, plans the route for the robot when none is
    given). ``thickness_params`` None: the layer of ``params`` and the default tolerance."""
    report = plan
    path = np.asarray(path_m, np.float64).reshape(-1, 2)
    if not np.isfinite(path).all() or len(path) == 0:
        raise ScanFormatError("the path must be finite points [m] in the roadway frame")
    surf = prepared.surface
    if design is None:
        design = median_profile(surf.centres, centre_z_m=surf.centre_z_m)
        note = ("no design profile given: the design is the roadway's own median cross-section along its axis "
                f"(area {design.area_m2:.2f} m^2)")
    else:
        note = f"design profile: {design.source}"
    tp = thickness_params if thickness_params is not None else ThicknessParams(layer_thickness_m=params.layer_thickness_m)
    th = thickness(surf, design, tp)
    cov = scan_coverage(surf, path, params=params, engine=engine)
    st = scan_stations(cov, th.volume_m3)
    path.setflags(write=False)
    return ScanSpray(prepared=prepared, path_m=path, plan=report, coverage=cov, thickness=th, stations=st, design_note=note)
