"""spraypath: safe paths for shotcrete (concrete-spraying) robots in coal-mine roadways.

A Python implementation of adaptive A* + Q-learning + DWA fusion with dynamic heuristic adjustment
(the pipeline of Fig 1: adaptive A*, Eq 3-7; unsafe segments, Sec 2.3.2; Q-learning re-planning,
Eq 11-15; cubic B-spline, Eq 8-10; DWA tracking, Eq 16-17), with an interactive 3D studio.

The front door (the same entry points the CLI and every studio tab call)::

    import spraypath

    grid = spraypath.load_map("tunnel:7")   # or a ROS YAML, a MovingAI .map, a bag, ...
    report = spraypath.plan(grid)           # the default 0.4 m robot: its footprint is kept clear
    run = spraypath.track(grid, seed=1)     # the same robot driven by the DWA among obstacles
    sprayed = spraypath.spray(grid)         # rib and roof coverage, spray stations
    scanned = spraypath.spray_scan("roadway.ply")  # a 3-D scan: its grid, route, real surface, shotcrete

Sub-packages: :mod:`spraypath.core` (the algorithms, headless: numpy, scipy, numba; never viser)
and :mod:`spraypath.studio` (the viser app and the ``spraypath`` command line).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__all__ = ["load_map", "plan", "track", "spray", "spray_scan", "Problem", "PlanReport", "TrackReport", "SprayReport",
           "ScanReport",
           "GridMap", "RobotParams", "SafetyParams", "PipelineParams", "core", "studio", "__version__"]

# name -> the module it lives in; imported when first used, so `spraypath --help` stays quick
_LAZY = {
    "load_map": "spraypath.core.io",
    "plan": "spraypath.core.api",
    "track": "spraypath.core.api",
    "spray": "spraypath.core.api",
    "spray_scan": "spraypath.core.api",
    "ScanReport": "spraypath.core.api",
    "Problem": "spraypath.core.api",
    "PlanReport": "spraypath.core.api",
    "TrackReport": "spraypath.core.api",
    "SprayReport": "spraypath.core.api",
    "GridMap": "spraypath.core.grid",
    "RobotParams": "spraypath.core.robot",
    "SafetyParams": "spraypath.core.safety.profile",
    "PipelineParams": "spraypath.core.safety.pipeline",
}

if TYPE_CHECKING:
    from .core.api import PlanReport, Problem, ScanReport, SprayReport, TrackReport, plan, spray, spray_scan, track
    from .core.grid import GridMap
    from .core.io import load_map
    from .core.robot import RobotParams
    from .core.safety.pipeline import PipelineParams
    from .core.safety.profile import SafetyParams


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    if name in ("core", "studio"):
        return importlib.import_module(f"spraypath.{name}")
    if name == "__version__":
        from importlib.metadata import PackageNotFoundError, version

        try:
            return version("spraypath")
        except PackageNotFoundError:  # pragma: no cover - run from a tree that is not installed
            return "0+unknown"
    raise AttributeError(f"module 'spraypath' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
