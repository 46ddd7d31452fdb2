"""Comparison logic: several planners or pipeline ablations on the same map, and their metrics
side by side with the differences highlighted. No viser here: the Compare panel draws.

* :data:`CHOICES`: what can be compared: the grid planners of ``core.planners`` (traditional,
  fixed 5/8/13/16, adaptive) and the fused pipeline's ablations (``core.safety.pipeline`` modes
  ``adaptive+q``, ``full`` and ``traditional+bspline``).
* :func:`run_comparison` runs each on the same grid, start and goal (through core only) and,
  optionally, tracks every path with the DWA through one shared Sec 4.4 world (the obstacles are
  placed from ``seed`` relative to the first entry's path, so every column meets the same ones).
* :func:`comparison_table` lays the core's own figures out in rows (length, path nodes, expanded
  nodes, unsafe nodes, minimum clearance, time, and tracking success), marks the best value per row
  and gives each column's difference relative to the first; :func:`table_html` renders it.
"""

from __future__ import annotations

import html
import math
import time
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np

from spraypath.core.grid import GridMap

__all__ = ["CHOICES", "DESCRIPTIONS", "DEFAULT_KEYS", "CompareEntry", "Comparison", "TableRow", "run_entry", "run_comparison",
           "comparison_table", "table_html", "PALETTE"]

DESCRIPTIONS: dict[str, str] = {
    "traditional": "Traditional A*, 8-connected (Eq 1-2)",
    "fixed5": "A* over the forward 5-neighbourhood",
    "fixed8": "A* over the 8-neighbourhood",
    "fixed13": "A* over the forward 13-neighbourhood",
    "fixed16": "A* over the 16-neighbourhood",
    "adaptive": "Adaptive A*: 5/8/13/16 by local entropy, heading penalty, Eq 7 filter (Eq 3-7)",
    "adaptive+q": "Adaptive A*, then Q-learning re-planning of the unsafe segments (pipeline mode adaptive+q)",
    "full": "The fused method: adaptive A* + Q-learning + B-spline (pipeline mode full)",
    "traditional+bspline": "Traditional A* smoothed by the B-spline, no repair (pipeline mode traditional+bspline)",
}
"""What each entry runs (GUI hints)."""

CHOICES: dict[str, str] = {
    "traditional": "Traditional A*",
    "fixed5": "Fixed 5-nbhd",
    "fixed8": "Fixed 8-nbhd",
    "fixed13": "Fixed 13-nbhd",
    "fixed16": "Fixed 16-nbhd",
    "adaptive": "Adaptive A*",
    "adaptive+q": "Adaptive + Q",
    "full": "Fused (full)",
    "traditional+bspline": "Traditional + B-spline",
}
"""Entry key -> label. Keys of ``core.planners.PLANNERS`` run that planner; the others are
``core.safety.pipeline`` modes."""

DEFAULT_KEYS = ("traditional", "adaptive", "full")

PALETTE: tuple[tuple[int, int, int], ...] = (
    (40, 110, 255), (255, 140, 0), (20, 190, 100), (200, 60, 220), (230, 40, 40), (0, 190, 200),
    (150, 110, 60), (120, 120, 120), (250, 210, 20),
)
"""Distinct path colours, one per column (in order)."""


@dataclass(frozen=True)
class CompareEntry:
    """One column: a planner or pipeline mode's result on the shared map."""

    key: str
    label: str
    result: Any
    """``core.results.PlanResult`` (planners) or ``core.safety.PipelineResult`` (modes)."""
    path_m: np.ndarray
    """``(N, 2)`` what is drawn: the smoothed curve if the entry smooths, else the final cell path [m]."""
    smoothed_m: np.ndarray | None
    tracking: Any = None
    """``core.control.simulate.TrackResult`` of the DWA tracking ``path_m`` (None if not tracked)."""
    tracking_error: str = ""

    @property
    def metrics(self) -> Any:
        """The core's ``PlanMetrics`` of the final cell path (``result.metrics``)."""
        return self.result.metrics

    @property
    def success(self) -> bool:
        return bool(self.result.success)

    @property
    def is_pipeline(self) -> bool:
        return hasattr(self.result, "stages")

    def stage_extra(self, stage: str, key: str) -> Any:
        if not self.is_pipeline:
            return None
        try:
            return self.result.stage(stage).extra.get(key)
        except KeyError:
            return None


@dataclass(frozen=True)
class Comparison:
    grid: GridMap
    start: tuple[int, int]
    goal: tuple[int, int]
    entries: tuple[CompareEntry, ...]
    tracked: bool = False
    seed: int = 0
    scenario_notes: tuple[str, ...] = ()
    elapsed_s: float = 0.0


def run_entry(grid: GridMap, start, goal, key: str, *, planner_params: dict[str, Any] | None = None,
              pipeline_params: Any = None) -> CompareEntry:
    """Run one entry through core. ``planner_params``: params objects by class name (the Plan tab's);
    ``pipeline_params``: a PipelineParams whose stages' parameters the modes use."""
    from dataclasses import replace

    from spraypath.core.planners import PLANNERS, planner_entry

    if key not in CHOICES:
        raise ValueError(f"unknown comparison entry {key!r}; one of {', '.join(CHOICES)}")
    from spraypath.core.api import Problem, plan
    from spraypath.core.robot import RobotParams
    from spraypath.core.safety.profile import SafetyParams

    pp = planner_params or {}
    # the Plan tab's robot and safety profile (the robot profile by default) hold for every entry
    robot = pp.get("RobotParams") if isinstance(pp.get("RobotParams"), RobotParams) else RobotParams()
    safety = pp.get("SafetyParams") if isinstance(pp.get("SafetyParams"), SafetyParams) else SafetyParams()
    if key in PLANNERS:
        cls = planner_entry(key).params_cls
        p = pp.get(cls.__name__)
        from spraypath.core.safety import PipelineParams

        p = p if isinstance(p, cls) else cls()
        stages = PipelineParams(adaptive=p) if key == "adaptive" else PipelineParams(traditional=p)
        r = plan(Problem(grid, start, goal, planner=key, robot=robot, safety=safety, params=stages)).search
        return CompareEntry(key, CHOICES[key], r, np.asarray(r.path_m), None)
    from spraypath.core.safety import PipelineParams

    base = pipeline_params if isinstance(pipeline_params, PipelineParams) else pp.get("PipelineParams")
    base = base if isinstance(base, PipelineParams) else PipelineParams()
    report = plan(Problem(grid, start, goal, planner="pipeline", robot=robot, safety=safety,
                          params=replace(base, mode=key)))
    r = report.pipeline
    assert r is not None
    sm = r.smoothed_m
    path = np.asarray(r.path_m)
    return CompareEntry(key, CHOICES[key], r, path, None if sm is None else np.asarray(sm))


def _track_all(grid: GridMap, entries: list[CompareEntry], seed: int, check: Callable[[], None] | None,
               progress: Callable[[float | None, str], None] | None, f0: float) -> tuple[list[CompareEntry], tuple[str, ...]]:
    """Track every successful entry's path through one Sec 4.4 world placed on the first path."""
    from dataclasses import replace

    from spraypath.core.control.robot import RobotState
    from spraypath.core.control.scenario import make_replanner, timed_scenario
    from spraypath.core.control.simulate import simulate

    ok = [e for e in entries if e.success and len(e.path_m) >= 2]
    if not ok:
        return entries, ("nothing to track: no entry found a path",)
    replanner = make_replanner()
    # the mover is timed by a dry run along the first path, as in `spraypath track`
    sc = timed_scenario(grid, np.asarray(ok[0].path_m, dtype=np.float64), seed=int(seed), planner=replanner)
    out = []
    n = len(entries)
    for i, e in enumerate(entries):
        if check is not None:
            check()
        if not (e.success and len(e.path_m) >= 2):
            out.append(e)
            continue
        if progress is not None:
            progress(f0 + (1 - f0) * i / n, f"Tracking {e.label} with DWA")
        p = np.asarray(e.path_m, dtype=np.float64)
        d = p[1] - p[0]
        st = RobotState(float(p[0, 0]), float(p[0, 1]), float(math.atan2(d[1], d[0])))
        try:
            res = simulate(grid, sc.world, p, st, p[-1], planner=replanner)
            out.append(replace(e, tracking=res))
        except ValueError as exc:
            out.append(replace(e, tracking_error=str(exc)))
    return out, tuple(sc.notes)


def run_comparison(grid: GridMap, start, goal, keys: Sequence[str], *, planner_params: dict[str, Any] | None = None,
                   pipeline_params: Any = None, track: bool = False, seed: int = 0,
                   progress: Callable[[float | None, str], None] | None = None,
                   check: Callable[[], None] | None = None) -> Comparison:
    """Run every entry of ``keys`` on the same map (at least two, no repeats); with ``track``, track
    each path with the DWA in one shared Sec 4.4 world. ``progress(fraction, message)`` is called
    between entries, ``check()`` too (it may raise to cancel)."""
    keys = list(dict.fromkeys(keys))
    if len(keys) < 2:
        raise ValueError("choose at least two planners or modes to compare")
    s = grid.check_free_cell(start, name="start")
    g = grid.check_free_cell(goal, name="goal")
    t0 = time.perf_counter()
    entries: list[CompareEntry] = []
    share = 0.5 if track else 1.0
    for i, k in enumerate(keys):
        if check is not None:
            check()
        if progress is not None:
            progress(share * i / len(keys), f"Planning: {CHOICES.get(k, k)}")
        entries.append(run_entry(grid, s, g, k, planner_params=planner_params, pipeline_params=pipeline_params))
    notes: tuple[str, ...] = ()
    if track:
        entries, notes = _track_all(grid, entries, seed, check, progress, share)
    if progress is not None:
        progress(1.0, "Done")
    return Comparison(grid, s, g, tuple(entries), tracked=bool(track), seed=int(seed), scenario_notes=notes,
                      elapsed_s=time.perf_counter() - t0)


# ---------------------------------------------------------------------------------------------- table
@dataclass(frozen=True)
class TableRow:
    key: str
    label: str
    values: tuple[float | None, ...]
    """The number compared (None where it does not apply)."""
    texts: tuple[str, ...]
    best: tuple[bool, ...]
    """True where this column has the best value of the row (ties: every best column)."""
    rel: tuple[str, ...]
    """Difference relative to the first column, e.g. ``"+12.3%"`` ("" for the first column or n/a)."""
    better: str
    """``"min"``, ``"max"`` or ``""`` (not ranked)."""


def _num(v: Any) -> float | None:
    if v is None or isinstance(v, bool):
        return None
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def _rows_spec(cmp: Comparison) -> list[tuple[str, str, str, Callable[[CompareEntry], Any], Callable[[Any], str]]]:
    """(key, label, better, value getter, formatter)."""
    ok = lambda f: (lambda e: f(e) if e.success else None)  # noqa: E731
    spec: list[tuple[str, str, str, Callable[[CompareEntry], Any], Callable[[Any], str]]] = [
        ("length_m", "Path length [m]", "min", ok(lambda e: e.metrics.length_m), lambda v: f"{v:.2f}"),
        ("path_nodes", "Path nodes", "min", ok(lambda e: e.metrics.path_nodes), lambda v: f"{int(v)}"),
        ("expanded", "Expanded nodes", "min", lambda e: e.metrics.expanded, lambda v: f"{int(v)}"),
        ("unsafe_nodes", "Unsafe nodes", "min", ok(lambda e: e.metrics.unsafe_nodes), lambda v: f"{int(v)}"),
        ("min_clearance_m", "Min clearance [m]", "max", ok(lambda e: e.metrics.min_clearance_m), lambda v: f"{v:.2f}"),
        ("mean_turn_deg", "Mean turn [deg]", "min", ok(lambda e: e.metrics.mean_turn_deg), lambda v: f"{v:.1f}"),
        ("time_ms", "Time [ms]", "min", lambda e: e.metrics.time_s * 1e3, lambda v: f"{v:.1f}"),
    ]
    if any(e.smoothed_m is not None for e in cmp.entries):
        spec += [
            ("curve_length_m", "Curve length [m]", "min", lambda e: e.stage_extra("bspline", "length_m_curve"), lambda v: f"{v:.2f}"),
            ("curve_clearance_m", "Curve min clearance [m]", "max", lambda e: e.stage_extra("bspline", "min_clearance_m_curve"),
             lambda v: f"{v:.2f}"),
        ]
    if cmp.tracked:
        tr = lambda f: (lambda e: f(e.tracking) if e.tracking is not None else None)  # noqa: E731
        spec += [
            ("tracking_success", "Tracking success", "max", tr(lambda t: 1.0 if t.metrics.success else 0.0),
             lambda v: "yes" if v else "no"),
            ("time_to_goal_s", "Time to goal [s]", "min", tr(lambda t: t.metrics.time_to_goal_s), lambda v: f"{v:.1f}"),
            ("track_clearance_m", "Tracking min clearance [m]", "max", tr(lambda t: t.metrics.min_clearance_static_m),
             lambda v: f"{v:.2f}"),
        ]
    return spec


def comparison_table(cmp: Comparison) -> list[TableRow]:
    """The rows of the side-by-side table, the values read from the core results."""
    rows: list[TableRow] = []
    for key, label, better, get, fmt in _rows_spec(cmp):
        vals = tuple(_num(get(e)) for e in cmp.entries)
        texts = []
        for e, v in zip(cmp.entries, vals):
            if v is not None:
                texts.append(fmt(v))
            elif key == "tracking_success" and e.tracking_error:
                texts.append("error")
            elif not e.success and key not in ("expanded", "time_ms"):
                texts.append("no path")
            else:
                texts.append("–")
        if key == "tracking_success":
            texts = [t if v is None or v else f"no: {e.tracking.metrics.reason}" for t, v, e in zip(texts, vals, cmp.entries)]
        present = [v for v in vals if v is not None]
        best_v = (min(present) if better == "min" else max(present)) if present and len(present) > 1 else None
        # ties at the precision shown count as best too (0.45 and 0.449 both read "0.45")
        best = tuple(v is not None and best_v is not None and (abs(v - best_v) <= 1e-9 * max(1.0, abs(best_v)) or fmt(v) == fmt(best_v))
                     for v in vals)
        ref = vals[0]
        rel = []
        for i, v in enumerate(vals):
            if i == 0 or v is None or ref is None or key == "tracking_success":
                rel.append("")
            elif ref == 0:
                rel.append("" if v == 0 else f"{v - ref:+.3g}")
            else:
                rel.append(f"{100.0 * (v - ref) / abs(ref):+.1f}%")
        rows.append(TableRow(key, label, vals, tuple(texts), best, tuple(rel), better))
    return rows


def _swatch(rgb: tuple[int, int, int]) -> str:
    r, g, b = rgb
    return (f'<span style="display:inline-block;width:18px;height:4px;border-radius:2px;vertical-align:middle;'
            f'background:rgb({r},{g},{b});margin-right:4px"></span>')


def table_html(cmp: Comparison, rows: list[TableRow] | None = None, *, colours: Sequence[tuple[int, int, int]] = PALETTE) -> str:
    """The table as HTML: one column per entry (its path colour in the header, the legend), best
    per row in bold green, the difference to the first column in small print."""
    rows = comparison_table(cmp) if rows is None else rows
    th = "padding:2px 6px;text-align:right;font-weight:600;vertical-align:bottom"
    head = f'<th style="{th};text-align:left">Metric</th>' + "".join(
        f'<th style="{th}">{_swatch(colours[i % len(colours)])}<br>{html.escape(e.label)}</th>' for i, e in enumerate(cmp.entries))
    body = []
    for r in rows:
        cells = [f'<td style="padding:2px 6px;white-space:nowrap;opacity:0.8">{html.escape(r.label)}'
                 f'{" &darr;" if r.better == "min" else (" &uarr;" if r.better == "max" else "")}</td>']
        for t, b, d in zip(r.texts, r.best, r.rel):
            style = "padding:2px 6px;text-align:right;font-variant-numeric:tabular-nums;white-space:nowrap"
            if b:
                style += ";font-weight:700;color:#37b24d;background:#37b24d1f"
            extra = f'<br><span style="font-size:0.8em;opacity:0.65;font-weight:400">{html.escape(d)}</span>' if d else ""
            cells.append(f'<td style="{style}">{html.escape(t)}{extra}</td>')
        body.append("<tr>" + "".join(cells) + "</tr>")
    foot = ('<div style="font-size:0.78em;opacity:0.7;margin-top:4px">Best per row in <b style="color:#37b24d">bold green</b> '
            '(&darr; lower is better, &uarr; higher); small print: difference to the first column. Metrics of the final '
            'cell path (core PlanMetrics); time is the search, or the whole pipeline for the fused modes.</div>')
    if cmp.tracked:
        foot += ('<div style="font-size:0.78em;opacity:0.7">Thin darker line of each colour: the path the robot '
                 'actually drove (DWA).</div>')
    if cmp.tracked and cmp.scenario_notes:
        foot += ('<div style="font-size:0.78em;opacity:0.7">Tracking: one Sec 4.4 world for every column (seed '
                 f'{cmp.seed}): ' + html.escape("; ".join(cmp.scenario_notes)) + "</div>")
    return (f'<div style="font-size:0.82em;overflow-x:auto"><table style="border-collapse:collapse;width:100%">'
            f'<thead><tr style="border-bottom:1px solid #8884">{head}</tr></thead><tbody>{"".join(body)}</tbody></table>{foot}</div>')
