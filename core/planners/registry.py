"""The one planner registry: every planner the CLI, the studio and the experiments offer, in order.

Each :class:`PlannerEntry` names a planner (the key ``spraypath plan --planner`` takes), gives its
label (the studio's dropdown), its function ``run(grid, start, goal, *, params)`` and its params
dataclass. The grid planners (:data:`GRID_PLANNERS`) are the ``plan_*`` functions of this
package; :func:`planner_registry` adds the fused pipeline (adaptive A* + Q-learning + B-spline,
:func:`core.safety.pipeline.run_pipeline`) in front of them. A new planner is one entry here.

``core.safety`` builds on ``core.planners``, so the pipeline's entry is made when first asked for
(an ordinary import inside :func:`planner_registry`), not when this package is imported.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Any, Callable

from .adaptive_astar import AdaptiveAStarParams, plan_adaptive_astar
from .astar import AStarParams, plan_traditional_astar
from .fixed import plan_fixed5, plan_fixed8, plan_fixed13, plan_fixed16

__all__ = ["PlannerEntry", "GRID_PLANNERS", "planner_registry", "planner_entry", "planner_names"]


@dataclass(frozen=True)
class PlannerEntry:
    """One planner: its name, label, function and params class."""

    name: str
    """Key on the command line (``--planner``), in saved results and in the studio."""
    label: str
    """What the studio shows."""
    run: Callable[..., Any]
    """``run(grid, start, goal, *, params) -> PlanResult`` (the pipeline: ``PipelineResult``)."""
    params_cls: type
    """The frozen params dataclass ``run`` takes (``run``'s default when not given)."""
    is_pipeline: bool = False
    """True for the fused pipeline (its result has stages; ``params_cls`` is ``PipelineParams``)."""


GRID_PLANNERS: tuple[PlannerEntry, ...] = (
    PlannerEntry("adaptive", "Adaptive A* (5/8/13/16)", plan_adaptive_astar, AdaptiveAStarParams),
    PlannerEntry("traditional", "Traditional A* (8-connected)", plan_traditional_astar, AStarParams),
    PlannerEntry("fixed5", "Fixed 5-neighbourhood", plan_fixed5, AStarParams),
    PlannerEntry("fixed8", "Fixed 8-neighbourhood", plan_fixed8, AStarParams),
    PlannerEntry("fixed13", "Fixed 13-neighbourhood", plan_fixed13, AStarParams),
    PlannerEntry("fixed16", "Fixed 16-neighbourhood", plan_fixed16, AStarParams),
)
"""The grid planners (Eq 1-7), in the order they are offered."""


@lru_cache(maxsize=1)
def planner_registry() -> tuple[PlannerEntry, ...]:
    """Every planner, the pipeline first (the order of the studio's dropdown and the CLI's help)."""
    from ..safety.pipeline import PipelineParams, run_pipeline

    pipeline = PlannerEntry("pipeline", "Fused: adaptive A* + Q-learning + B-spline", run_pipeline, PipelineParams,
                            is_pipeline=True)
    return (pipeline, *GRID_PLANNERS)


def planner_names() -> tuple[str, ...]:
    """The names of :func:`planner_registry`, in order (the CLI's ``--planner`` choices)."""
    return tuple(e.name for e in planner_registry())


def planner_entry(name: str) -> PlannerEntry:
    """The entry called ``name``; ValueError listing the names otherwise."""
    for e in planner_registry():
        if e.name == name:
            return e
    raise ValueError(f"unknown planner {name!r}; choose one of {', '.join(planner_names())}")
