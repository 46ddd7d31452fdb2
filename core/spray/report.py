"""The spray report (the JSON ``spraypath spray --out`` writes) and the stations CSV."""

from __future__ import annotations

import csv
import io
import math
from typing import Any

import numpy as np

from ..frames import MapFrame
from .coverage import CoverageResult
from .plan import PassResult, SprayPlan

__all__ = ["spray_report", "stations_csv", "route_figures", "json_clean"]


def json_clean(v: Any) -> Any:
    """``v`` with every non-finite float (NaN, inf) as None, through dicts, lists and tuples: JSON
    has no NaN."""
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {k: json_clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [json_clean(x) for x in v]
    return v



def route_figures(cov: CoverageResult, plan: SprayPlan) -> dict:
    """Coverage, quality, length, stations and time of one route (the pass comparison's rows)."""
    return {
        "coverage": cov.coverage, "area_coverage": cov.area_coverage, "good_area_fraction": cov.good_area_fraction,
        "length_m": cov.path_length_m, "stations": len(plan.stations), "time_s": plan.time_s,
        "median_standoff_m": float(np.nanmedian(cov.best_standoff_m)) if cov.covered.any() else None,
    }


def spray_report(cov: CoverageResult, plan: SprayPlan, *, route: str = "transit",
                 pass_result: PassResult | None = None, transit_plan: SprayPlan | None = None,
                 extra: dict | None = None) -> dict:
    """JSON-ready dict: ``coverage``, ``area_coverage``, ``wall_length_m``, ``covered_length_m``,
    ``uncovered`` (polylines [m]), ``stations`` (``x_m``, ``y_m``, ``yaw_rad``, ``targets``,
    ``spray_s``, ...), ``time_s`` (driving + spraying), ``params``, and the details. Every point
    and heading is in the **map frame** (``frame``: map_server's origin and resolution)."""
    g = cov.grid
    to_map = MapFrame.of(g).points if g is not None else np.asarray
    out = {
        "coverage": cov.coverage,
        "area_coverage": cov.area_coverage,
        "wall_length_m": cov.wall_length_m,
        "covered_length_m": cov.covered_length_m,
        "uncovered_length_m": cov.uncovered_length_m,
        "uncovered": [np.round(to_map(p), 4).tolist() for p in cov.uncovered],
        "stations": [s.to_dict(cov) for s in plan.stations],
        "time_s": plan.time_s,
        "drive_s": plan.drive_s,
        "spray_s": plan.spray_s,
        "setup_s": plan.setup_s,
        "material_m3": plan.material_m3,
        "station_lower_bound": plan.lower_bound,
        "route": route,
        "path_length_m": cov.path_length_m,
        "path_m": np.round(to_map(_path_of(cov)), 4).tolist(),
        "frame": None if g is None else MapFrame.of(g).to_dict(g.resolution),
        "area_m2": cov.area_m2,
        "covered_area_m2": cov.covered_area_m2,
        "good_area_fraction": cov.good_area_fraction,
        "band_coverage": dict(cov.band_coverage),
        "roof": cov.summary()["roof"],
        "compute_s": cov.time_s,
        "params": cov.params.to_dict(),
        "footprint": cov.footprint,
        "boom_pivot_body_m": None if cov.pivot_body_m is None else [float(v) for v in cov.pivot_body_m],
    }
    if pass_result is not None and transit_plan is not None:
        out["compare"] = {
            "transit": route_figures(pass_result.transit, transit_plan),
            "standoff": route_figures(pass_result.spray, plan),
            "offset_m": pass_result.offset_m,
            "min_clearance_m": pass_result.min_clearance_m,
            "clearance": pass_result.clearance,
            "kinks": pass_result.kinks,
        }
        if pass_result.poses_m is not None:
            f = MapFrame.of(g) if g is not None else MapFrame()
            q = pass_result.poses_m
            xy = f.points(q[:, :2]) if g is not None else q[:, :2]
            yaw = f.headings(q[:, 2]) if g is not None else q[:, 2]
            out["compare"]["poses_m"] = np.round(np.column_stack([xy, yaw]), 4).tolist()
    if extra:
        out.update(extra)
    return json_clean(out)


def _path_of(cov: CoverageResult) -> np.ndarray:
    return cov.poses[:, :2]


def stations_csv(cov: CoverageResult, plan: SprayPlan) -> str:
    """One row per station: order, position, heading, arc length, targets, area, time, material,
    aim; positions and headings in the map frame."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["station", "x_m", "y_m", "yaw_rad", "s_m", "targets", "area_m2", "spray_s", "material_m3",
                "aim_x_m", "aim_y_m", "aim_z_m"])
    for i, s in enumerate(plan.stations):
        d = s.to_dict(cov)
        w.writerow([i + 1, f"{d['x_m']:.4f}", f"{d['y_m']:.4f}", f"{d['yaw_rad']:.5f}", f"{s.s_m:.3f}", len(s.elements),
                    f"{s.area_m2:.4f}", f"{s.spray_s:.2f}", f"{s.material_m3:.5f}", *(f"{v:.4f}" for v in d["aim_m"])])
    return buf.getvalue()
