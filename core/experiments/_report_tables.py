"""The Markdown tables of an experiment report: Tables 4-5 beside the paper's, the ablations, Eq 7,
smoothness, the pipeline stages; and the lookups in a sweep's summary they and the prose share.

Part of :mod:`core.experiments.report` (which writes the folder and re-exports the public names).
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from . import analysis as an
from . import paper_tables as pt
from .sweep import Record

__all__ = ["markdown_table", "PLANNER_LABEL", "ABLATION_LABEL", "ABLATION_COLUMNS", "PIPELINE_METRICS"]

PLANNER_LABEL = {"traditional": "Traditional A*", "adaptive": "Adaptive A*"}
"""The planners' names in the Tables 4-5 rows."""

PIPELINE_METRICS = an.PIPELINE_METRICS
"""The metrics a pipeline report summarises (:data:`core.experiments.analysis.PIPELINE_METRICS`)."""


# ------------------------------------------------------------------------------ summary lookups
def _find(summary: Sequence[Record], size: int, density: float, variant: str) -> Record:
    for r in summary:
        if r["size"] == size and abs(float(r["density"]) - density) < 1e-9 and r["variant"] == variant:
            return r
    return {}


def _configs(summary: Sequence[Record]) -> list[tuple[int, float]]:
    return sorted({(r["size"], float(r["density"])) for r in summary})


def _mean_of(summary: Sequence[Record], variant: str, metric: str) -> float | None:
    vals = [v for r in summary if r["variant"] == variant and (v := r.get(f"{metric}_mean")) is not None]
    return float(np.mean(vals)) if vals else None


def _both_means(summary: Sequence[Record], metric: str) -> tuple[float, float] | None:
    """:func:`_mean_of` for traditional and adaptive A*, or None unless both are known."""
    tr, ad = (_mean_of(summary, v, metric) for v in ("traditional", "adaptive"))
    return None if tr is None or ad is None else (tr, ad)


def _ratio_to(summary: Sequence[Record], size: int, d: float, variant: str, metric: str, den: str = "traditional"):
    a, t = _find(summary, size, d, variant), _find(summary, size, d, den)
    am, tm = a.get(f"{metric}_mean"), t.get(f"{metric}_mean")
    return None if am is None or not tm else am / tm


def _pooled(summary: Sequence[Record], variant: str, metric: str, den: str = "traditional") -> float | None:
    """Mean over the sweep's configurations of the per-configuration ratio variant/den (the
    configurations where both exist)."""
    vals = [_ratio_to(summary, s, d, variant, metric, den) for s, d in _configs(summary)]
    vals = [v for v in vals if v is not None]
    return float(np.mean(vals)) if vals else None


def _present(summary: Sequence[Record], variant: str) -> bool:
    return any(r["variant"] == variant for r in summary)


def _fail_note(row: Record) -> str:
    n = row.get("n_failed") or 0
    return f" ({n} failed)" if n else ""


def _count_of(r: Record, share: float | None) -> str:
    """A boolean's mean over the paired maps as ``k/n``."""
    n = r.get("n_paired") or 0
    return "n/a" if share is None else f"{round(share * n)}/{n}"


# ----------------------------------------------------------------------------------- formatting
def markdown_table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    """A GitHub-flavoured Markdown table."""
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    for r in rows:
        out.append("| " + " | ".join(str(c) for c in r) + " |")
    return "\n".join(out)


def _ms(mean: Any, std: Any, scale: float = 1.0, digits: int = 3) -> str:
    if mean is None:
        return "n/a"
    m, s = mean * scale, (std or 0.0) * scale
    return f"{m:.{digits}g} ± {s:.2g}"


def _num(mean: Any, std: Any, digits: int = 1) -> str:
    if mean is None:
        return "n/a"
    return f"{mean:.{digits}f} ± {(std or 0.0):.{digits}f}"


def _ratio(v: Any) -> str:
    return "n/a" if v is None else f"{v:.3f}"


def _stat(s: pt.Stat | None) -> str:
    return "n/a" if s is None else str(s)


def _cell_of(r: Record, m: str, *, digits: int = 2, scale: float = 1.0) -> str:
    mean = r.get(f"{m}_mean")
    if mean is None:
        return "-"
    return _num(mean * scale, (r.get(f"{m}_std") or 0.0) * scale, digits)


_LEGEND = (
    "Mean ± sample std over the seeds. *Path nodes* = waypoints of the path (our reading of the paper's "
    "'number of path nodes'); *turn nodes* = start, goal and the waypoints where the move changes (an "
    "alternative reading); *unsafe <= 1* = path nodes whose centre-to-centre clearance is <= 1 cell (an "
    "obstacle in the 4-neighbourhood: the paper profile's count, Sec 3.2.1's '<= 1 grid unit', which the "
    "verdicts use); *unsafe <= sqrt 2* = an obstacle in the 8-neighbourhood (the wider count); *expanded* = "
    "nodes popped from the open list. Times: ours in ms, the paper's in s."
)


# ----------------------------------------------------------------------------------- Tables 4-5
def _table4_md(summary: Sequence[Record], ratio_rows: Sequence[Record]) -> list[str]:
    lines = []
    head = [
        "Map", "Algorithm", "Search time, ours [ms]", "paper [s]", "Path length, ours", "paper",
        "Path nodes, ours", "paper", "Turn nodes, ours", "Unsafe <= 1, ours", "paper", "Unsafe <= sqrt 2, ours",
        "Expanded, ours",
    ]
    rows = []
    for size, d in _configs(summary):
        for v in ("traditional", "adaptive"):
            r = _find(summary, size, d, v)
            if not r:
                continue
            p = pt.table4_row(size, v) if abs(d - 0.1) < 1e-9 else None
            rows.append([
                f"{size}x{size}" + ("" if abs(d - 0.1) < 1e-9 else f" at {d:.0%}"),
                PLANNER_LABEL.get(v, v) + _fail_note(r),
                _ms(r.get("time_s_mean"), r.get("time_s_std"), 1000.0),
                _stat(p.time_s if p else None),
                _num(r.get("length_cells_mean"), r.get("length_cells_std"), 2),
                _stat(p.length_cells if p else None),
                _num(r.get("path_nodes_mean"), r.get("path_nodes_std")),
                _stat(p.path_nodes if p else None),
                _num(r.get("turn_nodes_mean"), r.get("turn_nodes_std")),
                _num(r.get("unsafe_le1_mean"), r.get("unsafe_le1_std")),
                _stat(p.unsafe_nodes if p else None),
                _num(r.get("unsafe_le_sqrt2_mean"), r.get("unsafe_le_sqrt2_std")),
                _num(r.get("expanded_mean"), r.get("expanded_std"), 0),
            ])
    lines += ["## Table 4: ours beside the paper's", "", _LEGEND, "", markdown_table(head, rows), ""]
    head = ["Map", "time, ours", "paper", "length, ours", "paper", "path nodes, ours", "paper",
            "turn nodes, ours", "unsafe <= 1, ours", "paper", "unsafe <= sqrt 2, ours", "expanded, ours"]
    rows = [
        [f"{r['size']}x{r['size']}", _ratio(r["time_s"]), _ratio(r.get("paper_time_s")),
         _ratio(r["length_cells"]), _ratio(r.get("paper_length_cells")),
         _ratio(r["path_nodes"]), _ratio(r.get("paper_path_nodes")), _ratio(r.get("turn_nodes")),
         _ratio(r.get("unsafe_le1")), _ratio(r.get("paper_unsafe_le1")), _ratio(r.get("unsafe_le_sqrt2")),
         _ratio(r["expanded"])]
        for r in ratio_rows
    ]
    lines += ["### Adaptive / traditional ratios of the means", "", markdown_table(head, rows), ""]
    return lines


def _table5_md(summary: Sequence[Record], ratio_rows: Sequence[Record]) -> list[str]:
    head = ["Obstacle rate", "Algorithm", "Path length, ours", "paper", "Path nodes, ours", "paper",
            "Turn nodes, ours", "Unsafe <= 1, ours", "paper", "Unsafe <= sqrt 2, ours", "Search time, ours [ms]",
            "Expanded, ours"]
    rows = []
    for size, d in _configs(summary):
        for v in ("traditional", "adaptive"):
            r = _find(summary, size, d, v)
            if not r:
                continue
            p = pt.table5_row(d, v) if size == 50 else None
            rows.append([
                f"{d:.0%}" + ("" if size == 50 else f" ({size}x{size})"),
                PLANNER_LABEL.get(v, v) + _fail_note(r),
                _num(r.get("length_cells_mean"), r.get("length_cells_std"), 2),
                _stat(p.length_cells if p else None),
                _num(r.get("path_nodes_mean"), r.get("path_nodes_std")),
                _stat(p.path_nodes if p else None),
                _num(r.get("turn_nodes_mean"), r.get("turn_nodes_std")),
                _num(r.get("unsafe_le1_mean"), r.get("unsafe_le1_std")),
                _stat(p.unsafe_nodes if p else None),
                _num(r.get("unsafe_le_sqrt2_mean"), r.get("unsafe_le_sqrt2_std")),
                _ms(r.get("time_s_mean"), r.get("time_s_std"), 1000.0),
                _num(r.get("expanded_mean"), r.get("expanded_std"), 0),
            ])
    lines = ["## Table 5: ours beside the paper's", "", _LEGEND, "", markdown_table(head, rows), ""]
    head = ["Obstacle rate", "length adaptive/trad., ours", "paper (means)", "length trad./adaptive, ours",
            "paper (printed 'Length Ratio')", "nodes adaptive/trad., ours", "paper (means)",
            "nodes trad./adaptive, ours", "paper (printed 'Node Ratio')", "turn nodes adaptive/trad., ours",
            "unsafe <= 1 adaptive/trad., ours", "paper", "unsafe <= sqrt 2, ours"]
    rows = []
    for r in ratio_rows:
        p = pt.table5_row(float(r["density"]), "traditional") if r["size"] == 50 else None
        inv = lambda x: None if not x else 1.0 / x  # noqa: E731
        rows.append([
            f"{float(r['density']):.0%}",
            _ratio(r["length_cells"]), _ratio(r.get("paper_length_cells")),
            _ratio(inv(r["length_cells"])), _stat(p.length_ratio if p else None),
            _ratio(r["path_nodes"]), _ratio(r.get("paper_path_nodes")),
            _ratio(inv(r["path_nodes"])), _stat(p.node_ratio if p else None), _ratio(r.get("turn_nodes")),
            _ratio(r.get("unsafe_le1")), _ratio(r.get("paper_unsafe_le1")), _ratio(r.get("unsafe_le_sqrt2")),
        ])
    lines += [
        "### Ratios",
        "",
        "The paper's printed *Length Ratio* and *Node Ratio* are traditional/adaptive, although "
        "Sec 3.1 calls them 'improved vs. traditional' (see *The paper's own consistency* below); "
        "both directions are shown.",
        "",
        markdown_table(head, rows),
        "",
    ]
    return lines


# ------------------------------------------------------------------ ablations, Eq 7, smoothness
ABLATION_LABEL = {
    "adaptive": "adaptive A* (all terms)",
    "adaptive:no-heading": "C(n) off (Eq 6)",
    "adaptive:no-stage": "stage weight off (Eq 3-5)",
    "adaptive:no-eq7": "Eq 7 filter off",
    "adaptive:fixed8": "fixed 8 (no adaptive connectivity)",
    "adaptive:fixed16": "fixed 16 (no adaptive connectivity)",
}
"""Rows of the ablation table, in order."""


ABLATION_COLUMNS = (
    ("time_s", "time"), ("length_cells", "length"), ("path_nodes", "path nodes"), ("turn_nodes", "turn nodes"),
    ("unsafe_le1", "unsafe <= 1"), ("unsafe_le_sqrt2", "unsafe <= sqrt 2"), ("expanded", "expanded"),
)
"""The Table 4 columns each ablation row shows as a ratio to traditional A*."""


def _ablation_md(summary: Sequence[Record]) -> list[str]:
    """Each ablation's effect on every Table 4 column, per configuration, as ratios to traditional A*."""
    if not any(_present(summary, v) for v in ABLATION_LABEL if v != "adaptive"):
        return []
    head = ["Map", "Variant"] + [lab for _, lab in ABLATION_COLUMNS] + [
        "knight share", "turns > 45 deg", "mean turn [deg]", "max turn [deg]"]
    rows = []
    for size, d in _configs(summary):
        where = f"{size}x{size} at {d:.0%}"
        for v in ["traditional", *ABLATION_LABEL]:
            r = _find(summary, size, d, v)
            if not r:
                continue
            cells = [where, ABLATION_LABEL.get(v, "traditional A*") + _fail_note(r)]
            cells += ["1" if v == "traditional" else _ratio(_ratio_to(summary, size, d, v, m)) for m, _ in ABLATION_COLUMNS]
            ks = r.get("knight_share_mean")
            cells += ["-" if ks is None else f"{ks:.0%}", _num(r.get("turns_over_45_mean"), r.get("turns_over_45_std")),
                      _num(r.get("mean_turn_deg_mean"), r.get("mean_turn_deg_std")),
                      _num(r.get("max_turn_deg_mean"), r.get("max_turn_deg_std"))]
            rows.append(cells)
    return [
        "## Ablations: what each term of adaptive A* does",
        "",
        "Every map is also planned with one term of adaptive A* switched off (same map, same Eq 7 mode). "
        "Ratio columns are means of the variant over traditional A*'s on the same maps (1 = no difference); "
        "the last four are the variant's own means: share of steps that are knight moves, heading changes "
        "above 45 deg per path, mean and largest heading change at a waypoint. The 'Why' column of the verdicts "
        "quotes these rows.",
        "",
        markdown_table(head, rows),
        "",
    ]


def _eq7_md(summary: Sequence[Record]) -> list[str]:
    """The Eq 7 sensitivity table: both modes on the same maps."""
    modes = [v for v in ("adaptive:strict", "adaptive:inclusive") if _present(summary, v)]
    if not modes:
        return []
    head = ["Map", "Eq 7", "length", "length / trad.", "path nodes", "unsafe <= 1", "/ trad.", "unsafe <= sqrt 2",
            "/ trad.", "paper's pruned search fails", "Eq 7 relaxed"]
    rows = []
    for size, d in _configs(summary):
        for v in modes:
            r = _find(summary, size, d, v)
            if not r:
                continue
            pf, rs = r.get("pruned_failed_mean"), r.get("eq7_relaxed_mean")
            rows.append([
                f"{size}x{size} at {d:.0%}", v.split(":")[1],
                _num(r.get("length_cells_mean"), r.get("length_cells_std"), 2),
                _ratio(_ratio_to(summary, size, d, v, "length_cells")),
                _num(r.get("path_nodes_mean"), r.get("path_nodes_std")),
                _num(r.get("unsafe_le1_mean"), r.get("unsafe_le1_std")),
                _ratio(_ratio_to(summary, size, d, v, "unsafe_le1")),
                _num(r.get("unsafe_le_sqrt2_mean"), r.get("unsafe_le_sqrt2_std")),
                _ratio(_ratio_to(summary, size, d, v, "unsafe_le_sqrt2")),
                _count_of(r, pf),
                _count_of(r, rs),
            ])
    return [
        "## Eq 7 sensitivity: strict (d < 1) or inclusive (d <= 1, start and goal exempt)",
        "",
        "Both modes on the same maps. *Paper's pruned search fails* = maps on which the paper's search "
        "(moves outside the 5/13 patterns and Eq 7 discards dropped, `complete=False`) finds no path although "
        "one exists; our complete search still finds one there. *Eq 7 relaxed* = maps on which no path keeps to "
        "Eq 7, so the complete search had to release Eq 7's discarded moves (its path then breaks Eq 7 where it must).",
        "",
        markdown_table(head, rows),
        "",
    ]


def _smooth_md(summary: Sequence[Record]) -> list[str]:
    """Smoothness by heading change, not by turn-node count."""
    rows = []
    for size, d in _configs(summary):
        for v in ("traditional", "adaptive"):
            r = _find(summary, size, d, v)
            if not r or r.get("turns_over_45_mean") is None:
                continue
            ks = r.get("knight_share_mean")
            rows.append([f"{size}x{size} at {d:.0%}", PLANNER_LABEL.get(v, v),
                         _num(r.get("turn_nodes_mean"), r.get("turn_nodes_std")),
                         _num(r.get("turns_over_45_mean"), r.get("turns_over_45_std")),
                         _num(r.get("mean_turn_deg_mean"), r.get("mean_turn_deg_std")),
                         _num(r.get("max_turn_deg_mean"), r.get("max_turn_deg_std")),
                         "-" if ks is None else f"{ks:.0%}"])
    if not rows:
        return []
    t45 = _both_means(summary, "turns_over_45")
    tn = _both_means(summary, "turn_nodes")
    mt = _both_means(summary, "max_turn_deg")
    text = ""
    if t45 is not None and tn is not None and mt is not None:
        text = (f"Over this sweep, traditional A* has {tn[0]:.1f} turn nodes and {t45[0]:.1f} turns above 45 deg per "
                f"path, adaptive A* {tn[1]:.1f} and {t45[1]:.1f}; the largest heading change averages {mt[0]:.0f} deg "
                f"and {mt[1]:.0f} deg. By turns above 45 deg adaptive A* is "
                f"{'smoother' if t45[1] < t45[0] else ('no smoother' if t45[1] == t45[0] else 'rougher')}; by its "
                f"largest turn it is {'smoother' if mt[1] < mt[0] else 'not smoother'}.")
    return [
        "## Smoothness: heading changes",
        "",
        "A turn node counts a knight/diagonal switch of 18-37 deg like a right angle, so smoothness is judged by "
        "heading changes: turns above 45 deg per path, mean and largest change at a waypoint [deg]. " + text,
        "",
        markdown_table(["Map", "Algorithm", "turn nodes", "turns > 45 deg", "mean turn [deg]", "max turn [deg]",
                        "knight share"], rows),
        "",
    ]


# ------------------------------------------------------------------------------------- pipeline
_VARIANT_ORDER = ("traditional", "traditional+bspline", "adaptive", "adaptive+q", "full", "adaptive+q:paper", "full:paper",
                  "adaptive+dwa", "full+dwa")


def _variant_key(v: str) -> tuple[int, str]:
    return (_VARIANT_ORDER.index(v) if v in _VARIANT_ORDER else len(_VARIANT_ORDER), v)


def _pipeline_md(summary: Sequence[Record]) -> list[str]:
    plan_rows, track_rows = [], []
    for size, d in _configs(summary):
        here = [x for x in summary if x["size"] == size and abs(float(x["density"]) - d) < 1e-9]
        for r in sorted(here, key=lambda x: _variant_key(x["variant"])):
            ok = f"{r['n_maps'] - r['n_failed']}/{r['n_maps']}"
            where = f"{size}x{size} at {d:.0%}"
            if r["variant"] in ("adaptive+dwa", "full+dwa"):
                rate = r.get("track_success_mean")
                track_rows.append([
                    where, r["variant"], ok, "-" if rate is None else f"{rate:.0%}",
                    _cell_of(r, "track_collisions"), _cell_of(r, "track_goal_distance_m", digits=1),
                    _cell_of(r, "track_time_to_goal_s", digits=1), _cell_of(r, "track_min_clearance_static_m"),
                    _cell_of(r, "track_min_clearance_moving_m"), _cell_of(r, "track_replans", digits=1),
                    _cell_of(r, "time_s", digits=2),
                ])
            else:
                turn = "curve_max_turn_deg" if r.get("curve_max_turn_deg_mean") is not None else "max_turn_deg"
                plan_rows.append([
                    where, r["variant"], ok, _cell_of(r, "unsafe_before", digits=1), _cell_of(r, "unsafe_after", digits=1),
                    _cell_of(r, "unsafe_le_sqrt2_before", digits=1), _cell_of(r, "unsafe_le_sqrt2_after", digits=1),
                    _cell_of(r, "seg_unsafe_before", digits=1), _cell_of(r, "seg_unsafe_after", digits=1),
                    _cell_of(r, "min_clearance_before_cells"), _cell_of(r, "min_clearance_after_cells"),
                    _cell_of(r, "segments_replanned", digits=1), _cell_of(r, "length_cells"),
                    _cell_of(r, "curve_length_m"), _cell_of(r, "curve_min_clearance_m"), _cell_of(r, turn, digits=1) + (" (curve)" if turn.startswith("curve") else ""),
                    _cell_of(r, "time_s", digits=2, scale=1000.0),
                ])
    lines = [
        "## Pipeline ablations: planning stages",
        "",
        "Mean ± sample std over the paired maps. *Unsafe* = path nodes with clearance <= 1 cell (Tables 4-5's "
        "count, paper profile); *<= sqrt 2* = an obstacle in the 8-neighbourhood; *<= 2 cells* = nodes within the "
        "Sec 2.3.2 re-planning threshold; *before* = the A* path, *after* = the final cell path; clearance = "
        "centre-to-centre [cells]; *max turn* of the B-spline curve where the mode smooths, else of the cell path. "
        "`full` = adaptive A* + Q-learning + B-spline; `:paper` = the same with the paper's own Q-learning "
        "(Eq 14 with the sign fix only: no clearance term, one repair round, zero initial Q).",
        "",
        markdown_table(
            ["Map", "Variant", "paths found", "unsafe before", "unsafe after", "<= sqrt 2 before", "<= sqrt 2 after",
             "<= 2 cells before", "<= 2 cells after",
             "min clearance before", "after", "segments re-planned", "length [cells]", "curve length [m]",
             "curve min clearance [m]", "max turn [deg]", "time [ms]"],
            plan_rows,
        ),
        "",
    ]
    if track_rows:
        lines += [
            "## Pipeline ablations: DWA tracking (Sec 4.4)",
            "",
            "One moving and one unknown static obstacle per map, placed from the map seed "
            "(`core.control.scenario.paper_scenario`). *planned* = a global path was found; *reached goal* = "
            "share of runs that reached the goal without collision; distance and time to goal over those runs; clearances are robot-centre distances [m] "
            "(a collision is < robot radius); time = wall time of plan + simulation [s].",
            "",
            markdown_table(
                ["Map", "Variant", "planned", "reached goal", "collisions", "distance to goal [m]", "time to goal [s]",
                 "min clearance static [m]", "moving [m]", "re-plans", "wall time [s]"],
                track_rows,
            ),
            "",
        ]
    return lines
