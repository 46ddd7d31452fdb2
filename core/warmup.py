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

__all__ = ["warmup", "warmup_plan", "is_warm"]

_lock = threading.Lock()
_done: set[str] = set()

PARTS = ("planners", "pipeline", "tracking")
"""What :func:`warmup` can prepare, cheapest first."""


def is_warm(part: str = "pipeline") -> bool:
    """True once :func:`warmup` has prepared ``part`` in this process."""
    return part in _done


def warmup_plan(planner: str = "adaptive", *, robot=None, safety=None, params=None) -> float:
    """Prepare only what one :func:`core.api.plan` with this planner, robot and safety profile
    needs (one plan on a 24 x 24 map); return seconds spent. What a one-shot ``spraypath plan``
    calls: on a fresh install it compiles the kernels of that plan and no others (the other
    planners', the heading-aware lattice's), which :func:`warmup` ``("planners")`` would all compile.

    Idempotent and thread-safe per (planner, robot, safety profile, stage parameters).
    """
    from .api import plan
    from .robot import RobotParams
    from .safety.profile import SafetyParams

    robot = robot if robot is not None else RobotParams()
    safety = safety if safety is not None else SafetyParams()
    key = f"plan:{planner}:{'disc' if robot.is_disc else 'rect'}:{safety.profile}:{safety.unknown}:{params!r}"
    t0 = time.perf_counter()
    with _lock:
        if key not in _done:
            try:
                plan(_tiny_grid(), (2, 12), (21, 12), planner=planner, robot=robot, safety=safety, params=params)
            except ValueError:
                pass  # e.g. a footprint too big for the tiny map: the real plan compiles what is left
            _done.add(key)
    return time.perf_counter() - t0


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
