"""The one planner registry: every planner the CLI, the studio and the experiments offer, in order.

Each :class:`PlannerEntry` names a planner (the key ``spraypath plan --planner`` takes), gives its
label (the studio's dropdown), its function ``run(grid, start, goal, *, params)`` and its params
dataclass. The grid planners (:data:`GRID_PLANNERS`) are the ``plan_*`` functions of this
package; :func:`planner_registry` offers the planners of higher layers in front of them, the fused
pipeline (adaptive A* + Q-learning + B-spline, :func:`core.safety.pipeline.run_pipeline`). A new
grid planner is one entry here.

``core.safety`` builds on ``core.planners``, so this module does not import it: the pipeline module
registers its entry (:func:`register_planner`) when it is imported. Importing any part of ``core``
imports ``core.safety`` (``core/__init__.py``), so the pipeline is registered before anyone can ask.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

from .adaptive_astar import AdaptiveAStarParams, plan_adaptive_astar
from .astar import AStarParams, plan_traditional_astar
from .fixed import plan_fixed5, plan_fixed8, plan_fixed13, plan_fixed16

__all__ = ["PlannerEntry", "GRID_PLANNERS", "planner_registry", "planner_entry", "planner_names", "register_planner"]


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


_REGISTERED: list[PlannerEntry] = []
"""Planners of higher layers (:func:`register_planner`), in the order they were registered."""


def register_planner(entry: PlannerEntry) -> None:
    """Offer ``entry`` in :func:`planner_registry`, before the grid planners: how a layer above this
    package (``core.safety.pipeline``) adds its planner without this package importing it. An entry
    of the same name replaces the earlier one in its place (a module imported again registers
    again); a grid planner's name is refused."""
    if not isinstance(entry, PlannerEntry):
        raise ValueError(f"entry must be a PlannerEntry, got {type(entry).__name__}")
    if any(e.name == entry.name for e in GRID_PLANNERS):
        raise ValueError(f"planner name {entry.name!r} is taken by a grid planner")
    for i, e in enumerate(_REGISTERED):
        if e.name == entry.name:
            _REGISTERED[i] = entry
            return
    _REGISTERED.append(entry)


def planner_registry() -> tuple[PlannerEntry, ...]:
    """Every planner, the pipeline first (the order of the studio's dropdown and the CLI's help)."""
    return (*_REGISTERED, *GRID_PLANNERS)


def planner_names() -> tuple[str, ...]:
    """The names of :func:`planner_registry`, in order (the CLI's ``--planner`` choices)."""
    return tuple(e.name for e in planner_registry())


def planner_entry(name: str) -> PlannerEntry:
    """The entry called ``name``; ValueError listing the names otherwise."""
    for e in planner_registry():
        if e.name == name:
            return e
    raise ValueError(f"unknown planner {name!r}; choose one of {', '.join(planner_names())}")
