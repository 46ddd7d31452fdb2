"""The core runs behind the animations, as plain functions (no viser): what to compute for "A*
search", "Q-learning repair", "B-spline", "DWA tracking" and "the whole fused method" on one map.

All computing is core's: ``core.planners.plan``, ``core.safety.run_pipeline`` and
``core.control.tracking_run.tracking_run`` (plan on the map inflated by the robot, place the
Sec 4.4 obstacles from a seed or take the user's placed obstacles, simulate, optionally under a
robustness condition's disturbances). The functions take a ``task``
(:class:`studio.anim.player.BackgroundTask` or None) to report progress between stages and to stop
there when cancelled; a whole run can also go to a child process (:func:`call_in_process`), which
Cancel terminates.
"""

from __future__ import annotations

import multiprocessing as mp
import time
from dataclasses import dataclass
from typing import Any, Callable, Sequence

from spraypath.core.grid import GridMap
from spraypath.core.robot import RobotParams
from spraypath.core.safety.profile import SafetyParams

__all__ = ["AnimationRun", "KINDS", "compute", "pipeline_params", "tracking_run", "call_in_process",
           "CONDITION_LABELS", "condition_key", "condition_pair"]


def _conditions() -> dict[str, str]:
    from spraypath.core.experiments.robustness import CONDITIONS

    return {k: f"{k}: {c.description}" for k, c in CONDITIONS.items()}


CONDITION_LABELS: dict[str, str] = _conditions()
"""Disturbance conditions (``core.experiments.robustness.CONDITIONS``): key -> dropdown label."""


def condition_key(value: Any) -> str:
    """The condition key of a dropdown label or key; ValueError for anything else (a tab may send
    any string)."""
    v = str(value)
    if v in CONDITION_LABELS:
        return v
    for k, label in CONDITION_LABELS.items():
        if label == v:
            return k
    raise ValueError(f"unknown disturbance condition {v[:60]!r}; one of {', '.join(CONDITION_LABELS)}")

KINDS = {
    "method": "Whole fused method (A*, Q-learning, B-spline, DWA)",
    "astar": "A* search",
    "qlearning": "Q-learning repair of unsafe segments",
    "bspline": "B-spline smoothing",
    "dwa": "DWA tracking (moving + unknown obstacle)",
}
"""Animation kinds: key -> label of the Animate panel's dropdown."""


@dataclass(frozen=True)
class AnimationRun:
    """What one "Compute" produced: the core results an animation is built from."""

    kind: str
    grid: GridMap
    start: tuple[int, int]
    goal: tuple[int, int]
    plan: Any = None
    """A :class:`core.results.PlanResult` (A* search)."""
    pipeline: Any = None
    """A :class:`core.safety.PipelineResult` (Q-learning, B-spline, whole method)."""
    tracking: Any = None
    """A :class:`core.control.scenario.TrackingRun` (DWA, whole method)."""
    elapsed_s: float = 0.0
    notes: tuple[str, ...] = ()


def pipeline_params(params: Any = None, *, mode: str = "full") -> Any:
    """``params`` (a PipelineParams or None) with the given mode (the Q-learning stage must run)."""
    from dataclasses import replace

    from spraypath.core.safety import PipelineParams

    p = params if isinstance(params, PipelineParams) else PipelineParams()
    return p if p.mode == mode else replace(p, mode=mode)


def _disturbances(condition: str, variant: str, seed: int) -> dict[str, Any]:
    """Keyword arguments of :func:`core.control.tracking_run.tracking_run` for a condition and a
    DWA variant (``core.experiments.robustness``): its disturbances, DWA and note."""
    from spraypath.core.experiments.robustness import condition_disturbances, dwa_params

    return dict(disturbances=condition_disturbances(condition, int(seed)), dwa=dwa_params(variant, condition),
                note=f"disturbance: {CONDITION_LABELS[condition]}" if condition != "nominal" else "")


def condition_pair(grid: GridMap, start, goal, *, seed: int = 0, conditions: Sequence[str] = ("nominal", "combined"),
                   variant: str = "baseline", placed: Sequence[Any] = (), check: Callable[[], None] | None = None,
                   robot: RobotParams | None = None, safety: SafetyParams | None = None) -> tuple:
    """The same plan and seeded world tracked under each of ``conditions`` (for the comparison
    view), for the tab's ``robot``: a tuple of ``TrackingRun`` (without a plan: one failed run per
    condition)."""
    from spraypath.core.control.scenario import TrackingRun
    from spraypath.core.control.tracking_run import disturbed_run, tracking_scenario

    keys = [condition_key(c) for c in conditions]
    s = grid.check_free_cell(start, name="start")
    g = grid.check_free_cell(goal, name="goal")
    rb = robot if robot is not None else RobotParams()
    unknown = safety.unknown if safety is not None else "obstacle"
    pp, sc = tracking_scenario(grid, s, g, seed=int(seed), placed=tuple(placed), robot=rb, unknown=unknown)
    known = grid.resolve_unknown(unknown)
    out = []
    for k in keys:
        if check is not None:
            check()
        out.append(TrackingRun(pp, None, None) if sc is None else
                   disturbed_run(known, pp, sc, robot=rb, **_disturbances(k, variant, seed)))
    return tuple(out)


def tracking_run(grid: GridMap, start: tuple[int, int], goal: tuple[int, int], *, seed: int = 0,
                 placed: Sequence[Any] = (), condition: str = "nominal", variant: str = "baseline",
                 robot: RobotParams | None = None, safety: SafetyParams | None = None) -> Any:
    """:func:`core.control.tracking_run.tracking_run` with a disturbance ``condition`` and DWA
    ``variant`` named as the studio's dropdowns name them: "nominal" with "baseline" is the paper's
    Sec 4.4 scenario from ``seed`` (or the placed obstacles), anything else adds that condition's
    disturbances (``core.experiments.robustness``)."""
    from spraypath.core.api import track

    condition = condition_key(condition)
    extra = _disturbances(condition, variant, seed) if condition != "nominal" or variant != "baseline" else {}
    return track(grid, start, goal, seed=int(seed), placed=tuple(placed), robot=robot, safety=safety, **extra).run


def compute(kind: str, grid: GridMap, start: tuple[int, int], goal: tuple[int, int], *, planner: str = "adaptive",
            planner_params: Any = None, pipeline: Any = None, seed: int = 0, placed: Sequence[Any] = (),
            plan_result: Any = None, task: Any = None, condition: str = "nominal", variant: str = "baseline",
            robot: RobotParams | None = None, safety: SafetyParams | None = None) -> AnimationRun:
    """Run the core for animation ``kind`` (a key of :data:`KINDS`).

    ``plan_result`` (a PlanResult already computed for this map) is reused by "astar"; ``pipeline``
    (PipelineParams) parameterises the Q-learning / B-spline stages; ``seed`` places the Sec 4.4
    obstacles; ``placed`` are the studio's placed obstacles (they replace the scenario's);
    ``condition`` and ``variant`` pick the DWA run's disturbances and DWA (:func:`tracking_run`).
    Every kind plans and drives for ``robot`` in the ``safety`` profile (None: the defaults, the
    0.4 m robot), through the front door (:func:`core.api.plan`, :func:`core.api.track`).
    """
    if kind not in KINDS:
        raise ValueError(f"unknown animation {kind!r}; one of {', '.join(KINDS)}")
    t0 = time.perf_counter()
    s = grid.check_free_cell(start, name="start")
    g = grid.check_free_cell(goal, name="goal")

    def say(f: float | None, msg: str) -> None:
        if task is not None:
            task.progress(f, msg)

    out: dict[str, Any] = {}
    notes: list[str] = []
    if kind == "astar":
        if plan_result is not None:
            out["plan"] = plan_result
        else:
            from spraypath.core.api import Problem, plan
            from spraypath.core.planners import PLANNERS
            from spraypath.core.safety import PipelineParams

            say(0.1, f"Searching ({planner} A*)")
            name = planner if planner in PLANNERS else "adaptive"
            stages = PipelineParams() if planner_params is None else (
                PipelineParams(adaptive=planner_params) if name == "adaptive" else PipelineParams(traditional=planner_params))
            out["plan"] = plan(Problem(grid, s, g, planner=name, robot=robot or RobotParams(),
                                       safety=safety or SafetyParams(), params=stages)).search
    if kind in ("qlearning", "bspline", "method"):
        from spraypath.core.api import Problem, plan

        say(0.05, "Planning: adaptive A*, unsafe segments, Q-learning, B-spline")
        pp = pipeline_params(pipeline, mode="full")
        pr = plan(Problem(grid, s, g, planner="pipeline", robot=robot or pp.robot, safety=safety or pp.safety,
                          params=pp)).pipeline
        assert pr is not None
        out["pipeline"] = pr
        if not pr.success:
            notes.append(f"no path: {pr.reason}")
    if kind in ("dwa", "method") and not notes:
        say(0.45 if kind == "method" else 0.1, "Tracking with DWA" + (" through the placed obstacles" if placed else f" (Sec 4.4 scenario, seed {seed})"))
        out["tracking"] = tracking_run(grid, s, g, seed=seed, placed=placed, condition=condition, variant=variant,
                                       robot=robot, safety=safety)
        tr = out["tracking"]
        if not tr.plan.success:
            notes.append(f"tracking: no path ({tr.plan.reason})")
    say(1.0, "Done")
    return AnimationRun(kind=kind, grid=grid, start=s, goal=g, elapsed_s=time.perf_counter() - t0, notes=tuple(notes), **out)


# ---------------------------------------------------------------------------------------------- child process
def _child(conn: Any, fn: Callable[..., Any], args: tuple, kwargs: dict) -> None:  # pragma: no cover - child process
    try:
        conn.send(("ok", fn(*args, **kwargs)))
    except BaseException as exc:
        conn.send(("err", f"{type(exc).__name__}: {exc}"))
    finally:
        conn.close()


def call_in_process(fn: Callable[..., Any], *args: Any, task: Any = None, poll_s: float = 0.1, **kwargs: Any) -> Any:
    """``fn(*args, **kwargs)`` in a spawned child process; ``task.cancel()`` terminates it (the
    parent then raises ``TaskCancelled`` from ``task.check()``). A ValueError in the child comes
    back as ValueError, anything else as RuntimeError."""
    ctx = mp.get_context("spawn")
    parent, child = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_child, args=(child, fn, args, kwargs), daemon=True)
    proc.start()
    child.close()
    try:
        while True:
            if parent.poll(poll_s):
                try:
                    kind, payload = parent.recv()
                except EOFError:
                    raise RuntimeError("the worker process ended without a result") from None
                if kind == "ok":
                    return payload
                if payload.startswith("ValueError: "):
                    raise ValueError(payload[len("ValueError: "):])
                raise RuntimeError(payload)
            if task is not None and task.cancelled:
                task.check()
            if not proc.is_alive() and not parent.poll(0):
                raise RuntimeError(f"the worker process died (exit code {proc.exitcode})")
    finally:
        if proc.is_alive():
            proc.terminate()
        proc.join(1.0)
        parent.close()
