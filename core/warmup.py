"""Compile (first run) or load from numba's on-disk cache every compiled kernel, once per process.

A fresh install has an empty numba cache: the first plan would otherwise spend tens of seconds in
the JIT and report that as search time. Long-running front ends (the studio) call :func:`warmup`
in a background thread at start-up; one-shot commands (``spraypath plan``, ``track``) call it
before they time anything, so the times they print are the algorithms' own. From the second
process on, the kernels load from the cache in well under a second.
"""

from __future__ import annotations

import threading
import time

import numpy as np

__all__ = ["warmup", "is_warm"]

_lock = threading.Lock()
_done: set[str] = set()

PARTS = ("planners", "pipeline", "tracking")
"""What :func:`warmup` can prepare, cheapest first."""


def is_warm(part: str = "pipeline") -> bool:
    """True once :func:`warmup` has prepared ``part`` in this process."""
    return part in _done


def _tiny_grid():
    from .grid import GridMap

    occ = np.zeros((24, 24), dtype=bool)
    occ[6:18, 11] = True  # a wall to plan around: exercises every branch that matters
    occ[4, 4] = occ[19, 17] = True
    return GridMap(occ, resolution=0.5, name="warmup")


def warmup(*parts: str) -> float:
    """Prepare the kernels behind ``parts`` (default: all of :data:`PARTS`); return seconds spent.

    Idempotent and thread-safe: a part already prepared costs nothing.
    """
    want = parts or PARTS
    bad = [p for p in want if p not in PARTS]
    if bad:
        raise ValueError(f"unknown warm-up part(s) {bad}; choose from {PARTS}")
    t0 = time.perf_counter()
    with _lock:
        grid = None
        start, goal = (2, 12), (21, 12)
        if "planners" in want or "pipeline" in want or "tracking" in want:
            if "planners" not in _done:
                from .planners import PLANNERS

                grid = grid or _tiny_grid()
                for fn in PLANNERS.values():
                    fn(grid, start, goal)
                from .api import plan
                from .robot import RobotParams

                plan(grid, start, goal, robot=RobotParams(length_m=1.5, width_m=0.6))  # the heading-aware lattice
                # the exact clearance of points along a path (the studio's footprint samples): every
                # ring scan of core.clearance.squares, near and far from the obstacles, off the map too
                xy = np.stack(np.meshgrid(np.linspace(-2.0, 14.0, 9), np.linspace(-2.0, 14.0, 9)), -1).reshape(-1, 2)
                grid.clearance_at(xy)
                _done.add("planners")
        if ("pipeline" in want or "tracking" in want) and "pipeline" not in _done:
            from .safety import PipelineParams, run_pipeline

            grid = grid or _tiny_grid()
            for mode in ("full", "traditional+bspline"):
                run_pipeline(grid, start, goal, params=PipelineParams(mode=mode))
            from .footprint import Footprint
            from .planners.lattice import plan_lattice
            from .safety.qlearning_oriented import repair_oriented

            lat = plan_lattice(grid, start, goal, footprint=Footprint.rectangle(1.5, 0.6))
            if lat.success:  # a margin no pose keeps: the rectangle's repair learns every kernel
                repair_oriented(grid, lat.cells, lat.bins, tables=lat.tables, margin_m=10.0)
            _done.add("pipeline")
        if "tracking" in want and "tracking" not in _done:
            from .control import run_tracking

            run_tracking(grid or _tiny_grid(), start, goal, seed=0)
            _done.add("tracking")
    return time.perf_counter() - t0
