"""Write an experiment's output folder: report.md, records.csv, summary.csv, ratios.csv, PNG plots.

The report puts our table beside the paper's (Tables 4-5), the adaptive/traditional ratios of
both, the verdict on each of the paper's claims (computed by :mod:`core.experiments.analysis`, not
written by hand), the paper's own inconsistencies (:func:`paper_tables.paper_consistency`) and the
definitions behind our numbers. Plots need matplotlib (the optional extra ``plots``); without it
the report says so and the rest is written.
"""

from __future__ import annotations

import csv
import math
import os
import platform
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..io.atomic import atomic_open, atomic_write_text
from . import analysis as an
from . import paper_tables as pt
from .sweep import Record

__all__ = ["RunInfo", "write_report", "write_csv", "read_csv", "markdown_table", "PIPELINE_METRICS"]

PLANNER_LABEL = {"traditional": "Traditional A*", "adaptive": "Adaptive A*"}


@dataclass
class RunInfo:
    """How the sweep was run, for the report header."""

    experiment: str
    command: str = ""
    wall_s: float = 0.0
    executor: str = "serial"
    n_tasks: int = 0
    seeds: tuple[int, ...] = ()
    options: dict[str, Any] = field(default_factory=dict)


def _savefig(fig, path: Path) -> None:
    """``fig`` as a PNG at ``path``, written atomically."""
    with atomic_open(path, "wb") as fh:
        fig.savefig(fh, format="png", dpi=110)

# ----------------------------------------------------------------------------------------- CSV
def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ""
    return str(v)


def write_csv(path: Path, rows: Sequence[Record]) -> list[str]:
    """Write ``rows`` (union of keys, first-seen order) to ``path``; return the column names."""
    cols: list[str] = []
    for r in rows:
        for k in r:
            if k not in cols:
                cols.append(k)
    with atomic_open(path, "w", newline="") as f:  # a failed write keeps the previous file
        w = csv.writer(f)
        w.writerow(cols)
        for r in rows:
            w.writerow([_cell(r.get(c)) for c in cols])
    return cols


def _parse(v: str) -> Any:
    if v == "":
        return None
    if v in ("True", "False"):
        return v == "True"
    try:
        return int(v)
    except ValueError:
        pass
    try:
        return float(v)
    except ValueError:
        return v


def read_csv(path: Path) -> list[Record]:
    """Read a CSV written by :func:`write_csv` back into typed records (ints, floats, bools, None)."""
    with open(path, newline="") as f:
        return [{k: _parse(v) for k, v in row.items()} for row in csv.DictReader(f)]


# ------------------------------------------------------------------------------------ markdown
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


def _find(summary: Sequence[Record], size: int, density: float, variant: str) -> Record:
    for r in summary:
        if r["size"] == size and abs(float(r["density"]) - density) < 1e-9 and r["variant"] == variant:
            return r
    return {}


def _configs(summary: Sequence[Record]) -> list[tuple[int, float]]:
    return sorted({(r["size"], float(r["density"])) for r in summary})


def _fail_note(row: Record) -> str:
    n = row.get("n_failed") or 0
    return f" ({n} failed)" if n else ""


_LEGEND = (
    "Mean ± sample std over the seeds. *Path nodes* = waypoints of the path (our reading of the paper's "
    "'number of path nodes'); *turn nodes* = start, goal and the waypoints where the move changes (an "
    "alternative reading); *unsafe <= 1* = path nodes whose centre-to-centre clearance is <= 1 cell (an "
    "obstacle in the 4-neighbourhood: the paper profile's count, Sec 3.2.1's '<= 1 grid unit', which the "
    "verdicts use); *unsafe <= sqrt 2* = an obstacle in the 8-neighbourhood (the wider count); *expanded* = "
    "nodes popped from the open list. Times: ours in ms, the paper's in s."
)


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


# ------------------------------------------------------------------------------ claims and why
def _mean_of(summary: Sequence[Record], variant: str, metric: str) -> float | None:
    vals = [v for r in summary if r["variant"] == variant and (v := r.get(f"{metric}_mean")) is not None]
    return float(np.mean(vals)) if vals else None


def _both_means(summary: Sequence[Record], metric: str) -> tuple[float, float] | None:
    """:func:`_mean_of` for traditional and adaptive A*, or None unless both are known."""
    tr, ad = (_mean_of(summary, v, metric) for v in ("traditional", "adaptive"))
    return None if tr is None or ad is None else (tr, ad)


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


_MIN_GAP = 0.02
"""Below this distance of the adaptive/traditional ratio from 1 an ablation's "share of the gap" is
not quoted (it would divide by noise)."""


def _ablation_effects(summary: Sequence[Record], metric: str) -> str:
    """One measured sentence: the pooled adaptive/traditional ratio of ``metric`` and what each
    ablation makes of it, with the share of the gap to traditional A* (ratio 1) it removes."""
    full = _pooled(summary, "adaptive", metric)
    if full is None:
        return ""
    parts = []
    best = None
    for v, label in ABLATION_LABEL.items():
        if v == "adaptive" or not _present(summary, v):
            continue
        x = _pooled(summary, v, metric)
        if x is None:
            continue
        gap = full - 1.0
        share = None if abs(gap) < _MIN_GAP else (full - x) / gap
        parts.append(f"{label} {x:.3f}" + ("" if share is None else f" ({share:+.0%} of the gap)"))
        if share is not None and (best is None or share > best[1]):
            best = (label, share, x)
    if not parts:
        return ""
    s = f"Ablations (ratio to traditional A*, mean over the configurations; adaptive A* {full:.3f}): " + "; ".join(parts) + ". "
    if abs(full - 1.0) < _MIN_GAP:
        s += f"Adaptive A* is within {_MIN_GAP:.0%} of traditional A* here, so no share of the gap is computed. "
    elif best is not None and best[1] > 0:
        s += f"Largest single effect: {best[0]} ({full:.3f} -> {best[2]:.3f}). "
    elif best is not None:
        s += "No single term switched off brings it closer to traditional A*. "
    return s


def _why(res: an.ClaimResult, summary: Sequence[Record], ratio_rows: Sequence[Record], corner_cutting: bool) -> str:
    """The measured explanation of one claim: only numbers computed in this run (and the paper's table)."""
    m = res.claim.metric
    cfgs = [c for c in res.configs]
    if m == "time_s":
        sub = [r for r in summary if (r["size"], float(r["density"])) in cfgs]
        t_ms = _mean_of(sub, "traditional", "time_s")
        a_ms = _mean_of(sub, "adaptive", "time_s")
        s = ""
        if t_ms is not None and a_ms is not None:
            s += (f"Our compiled searches take {t_ms * 1e3:.3g} ms (traditional) and {a_ms * 1e3:.3g} ms (adaptive) "
                  f"on average (fastest of repeated runs); the paper's MATLAB times are seconds, so only ratios compare. ")
        exp = [_ratio_to(summary, c[0], c[1], "adaptive", "expanded") for c in cfgs]
        tim = [_ratio_to(summary, c[0], c[1], "adaptive", "time_s") for c in cfgs]
        if all(e is not None for e in exp) and exp:
            s += ("Expanded nodes adaptive/traditional: " + ", ".join(f"{e:.2f}" for e in exp)
                  + "; time: " + ", ".join("n/a" if t is None else f"{t:.2f}" for t in tim) + ". ")
            ok = [(e, t) for e, t in zip(exp, tim) if t is not None]
            if ok:
                per = [t / e for e, t in ok]
                s += f"Time per expansion, adaptive/traditional: {min(per):.2f}-{max(per):.2f}. "
        return s + _ablation_effects([r for r in summary if (r["size"], float(r["density"])) in cfgs], "time_s")
    sub = [r for r in summary if (r["size"], float(r["density"])) in cfgs]
    if m in ("path_nodes", "turn_nodes"):
        if m == "turn_nodes":
            tn = _both_means(sub, "turn_nodes")
            pn = _both_means(sub, "path_nodes")
            sh = [_mean_of(sub, v, "turns_over_45") for v in ("traditional", "adaptive")]
            if tn is None or pn is None:
                return ""
            s = f"Turn nodes: traditional {tn[0]:.1f} of {pn[0]:.1f} waypoints, adaptive {tn[1]:.1f} of {pn[1]:.1f}. "
            if None not in sh:
                s += f"Turns above 45 deg: traditional {sh[0]:.1f}, adaptive {sh[1]:.1f} per path. "
            noc = _mean_of(sub, "adaptive:no-heading", "turn_nodes")
            noc45 = _mean_of(sub, "adaptive:no-heading", "turns_over_45")
            if noc is not None and noc45 is not None and sh[1] is not None:
                rel = "fewer" if tn[1] < noc else ("more" if tn[1] > noc else "as many")
                s += (f"C(n) off: {noc:.1f} turn nodes and {noc45:.1f} turns above 45 deg; on: {tn[1]:.1f} and "
                      f"{sh[1]:.1f} ({rel} turn nodes with C(n)). ")
            return s + _ablation_effects(sub, "turn_nodes")
        steps, ks = [], []
        for v in ("traditional", "adaptive"):
            ln, nn = _mean_of(sub, v, "length_cells"), _mean_of(sub, v, "path_nodes")
            steps.append(None if not ln or not nn or nn <= 1 else ln / (nn - 1))
            ks.append(_mean_of(sub, v, "knight_share"))
        s = "Path nodes are the waypoints of the returned path, start and goal included (docs/paper-notes.md). "
        if steps[0] and steps[1]:
            s += (f"Mean step: adaptive {steps[1]:.2f} cells, traditional {steps[0]:.2f} (knight 2.24, diagonal 1.41, "
                  f"straight 1). ")
        if ks[1] is not None:
            kn = _mean_of(sub, "adaptive", "knight_steps")
            s += f"Knight moves are {ks[1]:.0%} of adaptive A*'s steps ({kn:.1f} per path). "
        s += _ablation_effects(sub, "path_nodes")
        bad = [c for c in pt.paper_consistency() if c.name.startswith("mean_step") and not c.consistent]
        if bad:
            s += (f"The paper's own figures imply mean steps longer than a knight move in {len(bad)} rows ("
                  + ", ".join(c.source for c in bad) + "), so its 'nodes' cannot all be waypoints there.")
        return s
    if m == "length_cells":
        cut = "with corner cutting" if corner_cutting else "without corner cutting"
        mean_ours = [v for v in res.ours_pct if v is not None]
        s = (f"Adaptive A* is {np.mean(mean_ours):+.1f}% longer on average; traditional A* ({cut}) returns the "
             f"8-connected optimum. ") if mean_ours else ""
        return s + _ablation_effects(sub, "length_cells")
    if m in ("unsafe_le1", "unsafe_nodes"):
        s = "Unsafe = clearance <= 1 cell centre to centre (an obstacle in the 4-neighbourhood). "
        fr = {}
        for v in ("traditional", "adaptive"):
            n = _mean_of(sub, v, "path_nodes")
            for k in ("unsafe_le1", "unsafe_le_sqrt2"):
                u = _mean_of(sub, v, k)
                fr[(v, k)] = None if u is None or not n else u / n
        if None not in fr.values():
            s += (f"Share of path nodes unsafe: traditional {fr[('traditional', 'unsafe_le1')]:.0%}, adaptive "
                  f"{fr[('adaptive', 'unsafe_le1')]:.0%} (<= sqrt 2: {fr[('traditional', 'unsafe_le_sqrt2')]:.0%} and "
                  f"{fr[('adaptive', 'unsafe_le_sqrt2')]:.0%}). ")
        dens = sorted({c[1] for c in cfgs})
        s += "A random free cell has an obstacle among its 4 / 8 neighbours with probability " + ", ".join(
            f"{1 - (1 - p) ** 4:.0%} / {1 - (1 - p) ** 8:.0%} at {p:.0%}" for p in dens) + ". "
        return s + _ablation_effects(sub, "unsafe_le1")
    return ""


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


def _count_of(r: Record, share: float | None) -> str:
    """A boolean's mean over the paired maps as ``k/n``."""
    n = r.get("n_paired") or 0
    return "n/a" if share is None else f"{round(share * n)}/{n}"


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


def _how_outside(r: an.ClaimResult) -> str:
    """For configurations outside the band: stronger than claimed, weaker, or the opposite way."""
    lo, hi = r.claim.lo_pct, r.claim.hi_pct
    mid = 0.5 * (lo + hi)
    tags = []
    for v in r.ours_pct:
        if v is None or lo <= v <= hi:
            continue
        if lo <= 0.0 <= hi:  # a "no change" band
            tags.append("outside")
        elif v * mid < 0 or v == 0:
            tags.append("opposite direction")
        elif abs(v) > max(abs(lo), abs(hi)):
            tags.append("stronger than claimed")
        else:
            tags.append("weaker than claimed")
    tags = list(dict.fromkeys(tags))
    return f" ({', '.join(tags)})" if tags else ""


def _claims_md(results: Sequence[an.ClaimResult], summary, ratio_rows, corner_cutting: bool) -> list[str]:
    head = ["Claim", "Source", "Band tested", "Ours", "Verdict", "Paper's own table", "Why"]
    rows = []
    for r in results:
        cfg = lambda c: f"{c[0]}" if r.claim.experiment == "table4" else f"{c[1]:.0%}"  # noqa: E731
        ours = ", ".join(f"{cfg(c)}: {an.fmt_pct(v)}" for c, v in zip(r.configs, r.ours_pct)) or "n/a"
        paper = ", ".join(f"{cfg(c)}: {an.fmt_pct(v)}" for c, v in zip(r.configs, r.paper_pct)) or "n/a"
        verdict = f"**{r.verdict}**" + _how_outside(r)
        rows.append([
            r.claim.text, r.claim.source, r.claim.band, ours, verdict,
            f"{paper} ({r.paper_verdict})", _why(r, summary, ratio_rows, corner_cutting),
        ])
    n_agree = sum(r.verdict == "agrees" for r in results)
    n_part = sum(r.verdict == "partly" for r in results)
    n_dis = sum(r.verdict == "disagrees" for r in results)
    lines = [
        "## Verdicts on the paper's claims",
        "",
        f"Each claim is a band on the adaptive/traditional change `100 * (ratio - 1)` of the means, "
        f"tested on every configuration it covers: **agrees** = all inside the band, **partly** = some, "
        f"**disagrees** = none. The same test is applied to the paper's own table. "
        f"Summary: {n_agree} agree, {n_part} partly, {n_dis} disagree.",
        "",
        markdown_table(head, rows),
        "",
    ]
    return lines


def _consistency_md() -> list[str]:
    checks = pt.paper_consistency()
    bad = [c for c in checks if not c.consistent]
    lines = [
        "## The paper's own consistency",
        "",
        f"{len(bad)} of {len(checks)} checks: statements that do not follow from the paper's own tables (recomputed by "
        "`core.experiments.paper_tables.paper_consistency`). These are the paper's inconsistencies, not "
        "disagreements with our runs:",
        "",
    ]
    lines.append(markdown_table(
        ["Check", "Where", "Printed / claimed", "Recomputed from its table"],
        [[c.name, c.source, c.printed, c.recomputed] for c in bad],
    ))
    lines.append("")
    return lines


def _decisions_md(info: RunInfo, records: Sequence[Record]) -> list[str]:
    cc = info.options.get("corner_cutting", True)
    redrawn = sorted({(r["size"], r["density"], r["seed"], r["map_seed"]) for r in records if (r.get("redraws") or 0) > 0})
    failed = sorted({(r["size"], r["density"], r["seed"], r["variant"], r.get("reason", "")) for r in records if not r.get("success")})
    lines = [
        "## Definitions and decisions behind these numbers",
        "",
        "- **Maps**: `core.generators.random_map(size, density, seed=s)`: exactly round(density * N^2) obstacle "
        "cells drawn uniformly without replacement (numpy `default_rng(s)`, not MATLAB's `rng(s)`, so the maps "
        "are not the paper's maps), start and goal kept free. Start/goal: the paper's pairs as 0-based cells.",
        f"- **Disconnected maps** are redrawn, not counted: if start and goal are not 4-connected (= connected "
        f"for 8-connected moves without corner cutting), seed s is replaced by s + {1000} k, k = 1, 2, ...; "
        f"{len(redrawn)} map(s) redrawn in this run"
        + (": " + ", ".join(f"{s}x{s} {d:.0%} seed {sd} -> {ms}" for s, d, sd, ms in redrawn) if redrawn else "")
        + ".",
        f"- **Failures**: a planner that finds no path on an accepted map is counted (column n_failed) and left "
        f"out of the means; means are over the maps where every variant succeeded. {len(failed)} failure(s)"
        + (": " + "; ".join(f"{s}x{s} {d:.0%} seed {sd} {v}: {why}" for s, d, sd, v, why in failed[:10]) if failed else "")
        + ".",
        f"- **Traditional A*** uses corner cutting = **{cc}** (option `--no-corner-cutting`): the paper's Fig 7a "
        "shows its baseline grazing obstacle vertices, and its 200x200 lengths fit corner-cutting optima.",
        "- **Path nodes** = waypoints of the returned path incl. start and goal; **unsafe nodes** (paper profile) = "
        "path nodes with centre-to-centre clearance <= 1 cell (`unsafe_le1`, an obstacle in the 4-neighbourhood; "
        "the verdicts use it), with the 8-neighbourhood count (<= sqrt 2, `unsafe_le_sqrt2`) beside it; "
        "**expanded** = nodes popped from the open list (docs/paper-notes.md, 'Unsafe nodes').",
        f"- **Adaptive A*** runs with Eq 7 **{info.options.get('eq7', 'strict')}** (option `--eq7`) and its complete "
        "search: moves its 5/13 patterns leave out and those Eq 7 discards are deferred and released only when the "
        "open list runs empty, so it finds a path on every connected map and is identical to the paper's search "
        "wherever that succeeds (docs/paper-notes.md, 'Completeness').",
        "- **Search time**: wall time of the compiled search (numba), JIT compilation excluded by a warm-up run "
        "per process, fastest of 3 repeats per map (table4/table5); it is the only field that varies from run to run. The paper's times are MATLAB 2024b on an "
        "i5-8300H, seconds against our milliseconds; compare ratios only.",
        "- **Statistics**: mean and sample standard deviation (ddof = 1, as MATLAB's `std`) over the seeds.",
        "",
    ]
    return lines


def _header_md(info: RunInfo, title: str, source: str) -> list[str]:
    import numpy

    try:
        import numba

        nb = numba.__version__
    except ImportError:  # pragma: no cover
        nb = "n/a"
    return [
        f"# spraypath experiment {info.experiment}: {title}",
        "",
        f"Paper: {source}. Command: `{info.command or 'spraypath experiment ' + info.experiment}`.",
        "",
        f"{info.n_tasks} maps, seeds {_seed_text(info.seeds)}, run {info.executor} in {info.wall_s:.2f} s wall "
        f"(Python {platform.python_version()}, numpy {numpy.__version__}, numba {nb}, {os.cpu_count()} CPUs).",
        "",
    ]


def _seed_text(seeds: Sequence[int]) -> str:
    s = sorted(set(seeds))
    if s and s == list(range(s[0], s[-1] + 1)) and len(s) > 2:
        return f"{s[0]}..{s[-1]}"
    return ", ".join(map(str, s)) or "n/a"


# ------------------------------------------------------------------------------------ pipeline
PIPELINE_METRICS = an.PIPELINE_METRICS


def _cell_of(r: Record, m: str, *, digits: int = 2, scale: float = 1.0) -> str:
    mean = r.get(f"{m}_mean")
    if mean is None:
        return "-"
    return _num(mean * scale, (r.get(f"{m}_std") or 0.0) * scale, digits)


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


def _paper_q_md(summary: Sequence[Record]) -> list[str]:
    """Each pipeline claim with our Q-learning and with the paper's own (``:paper`` variants)."""
    if not any(r["variant"].endswith(":paper") for r in summary):
        return []
    swap = {"adaptive+q": "adaptive+q:paper", "full": "full:paper"}
    ours = an.evaluate_pipeline_claims(summary)
    paper_claims = []
    for c in an.PIPELINE_CLAIMS:
        if c.lhs[0] not in swap and not (isinstance(c.rhs, tuple) and c.rhs[0] in swap):
            continue
        rhs = (swap.get(c.rhs[0], c.rhs[0]), c.rhs[1]) if isinstance(c.rhs, tuple) else c.rhs
        paper_claims.append(an.PipelineClaim(c.key, c.text, c.source, (swap.get(c.lhs[0], c.lhs[0]), c.lhs[1]), c.op, rhs))
    paper = {r.claim.key: r for r in an.evaluate_pipeline_claims(summary, paper_claims)}
    rows, depends = [], []
    for r in ours:
        pr = paper.get(r.claim.key)
        if pr is None:
            continue
        fmt = lambda res: ", ".join(  # noqa: E731
            f"{c[0]}: {'n/a' if a is None else f'{a:.3g}'} vs {'n/a' if b is None else f'{b:.3g}'}"
            for c, a, b in zip(res.configs, res.lhs, res.rhs))
        if r.verdict == "agrees" and pr.verdict != "agrees":
            note = "holds only with our additions"
            depends.append(r.claim.text)
        elif r.verdict == pr.verdict:
            note = "same verdict"
        else:
            note = f"ours {r.verdict}, paper's {pr.verdict}"
        rows.append([r.claim.text, f"`{pr.claim.describe()}`", fmt(r), f"**{r.verdict}**", fmt(pr), f"**{pr.verdict}**", note])
    lines = [
        "## Our Q-learning against the paper's own",
        "",
        "The same claims with the paper's Q-learning (`*:paper`: Eq 14 with only the sign fix; no clearance term, "
        "one repair round, zero initial Q-table) in place of ours (clearance term, up to 3 repair rounds with wider "
        "windows, heuristic initial Q). Both keep our acceptance rule (a re-planned segment replaces the old one "
        "only if it keeps more clearance).",
        "",
        markdown_table(["Claim", "Test (paper's Q)", "ours per size", "verdict", "paper's Q per size", "verdict", ""], rows),
        "",
        ("Improvements that depend on our additions: " + "; ".join(depends) + ".") if depends
        else "No claim holds with our Q-learning and fails with the paper's.",
        "",
    ]
    return lines


def _pipeline_claims_md(results: Sequence[an.PipelineClaimResult]) -> list[str]:
    rows = []
    for r in results:
        per = ", ".join(
            f"{c[0]}: {'n/a' if lh is None else f'{lh:.3g}'} vs {'n/a' if v is None else f'{v:.3g}'}"
            for c, lh, v in zip(r.configs, r.lhs, r.rhs)
        )
        rows.append([r.claim.text, r.claim.source, f"`{r.claim.describe()}`", per, f"**{r.verdict}**"])
    return [
        "## Verdicts on the paper's pipeline claims",
        "",
        "The paper gives no numbers for these (Sec 4.3-4.5 show single figures); each is tested as a comparison "
        "of our means per map size: **agrees** = holds on every size, **partly** = on some, **disagrees** = none.",
        "",
        markdown_table(["Claim", "Source", "Test", "Ours per size (lhs vs rhs)", "Verdict"], rows),
        "",
    ]


# ---------------------------------------------------------------------------------------- plots
def _plots(out: Path, experiment: str, summary: Sequence[Record], ratio_rows: Sequence[Record]) -> tuple[list[str], str]:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return [], "Plots skipped: matplotlib is not installed (pip install 'spraypath[plots]')."
    files = []
    if experiment in ("table4", "table5") and ratio_rows:
        xs = [f"{r['size']}" if experiment == "table4" else f"{float(r['density']):.0%}" for r in ratio_rows]
        metrics = [("path_nodes", "path nodes"), ("length_cells", "length"), ("unsafe_le1", "unsafe nodes (<= 1)")]
        if experiment == "table4":
            metrics.append(("time_s", "search time"))
        fig, axes = plt.subplots(1, len(metrics), figsize=(3.4 * len(metrics), 3.2), constrained_layout=True)
        for ax, (m, label) in zip(np.atleast_1d(axes), metrics):
            x = np.arange(len(xs))
            ours = [np.nan if r[m] is None else r[m] for r in ratio_rows]
            paper = [np.nan if r.get(f"paper_{m}") is None else r[f"paper_{m}"] for r in ratio_rows]
            ax.bar(x - 0.2, ours, 0.4, label="ours")
            ax.bar(x + 0.2, paper, 0.4, label="paper")
            ax.axhline(1.0, color="k", lw=0.8)
            ax.set_xticks(x, xs)
            ax.set_title(f"{label}: adaptive / traditional")
            ax.set_xlabel("map size" if experiment == "table4" else "obstacle rate")
        np.atleast_1d(axes)[0].legend(loc="lower left", fontsize=8, framealpha=0.9)
        _savefig(fig, out / "ratios.png")
        plt.close(fig)
        files.append("ratios.png")

        fig, axes = plt.subplots(1, 3, figsize=(11, 3.3), constrained_layout=True)
        for ax, (m, label) in zip(axes, metrics[:3]):
            for v, c in (("traditional", "C0"), ("adaptive", "C1")):
                ys, es, ps, pe = [], [], [], []
                for r in ratio_rows:
                    s = _find(summary, r["size"], float(r["density"]), v)
                    ys.append(s.get(f"{m}_mean") or np.nan)
                    es.append(s.get(f"{m}_std") or 0.0)
                    prow = (pt.table4_row(r["size"], v) if experiment == "table4" else pt.table5_row(float(r["density"]), v))
                    st = getattr(prow, m, None) if prow else None
                    ps.append(st.mean if st else np.nan)
                    pe.append(st.std if st else 0.0)
                x = np.arange(len(xs))
                ax.errorbar(x - 0.05, ys, es, fmt="o-", color=c, label=f"{v} (ours)", capsize=3)
                ax.errorbar(x + 0.05, ps, pe, fmt="s--", color=c, alpha=0.6, label=f"{v} (paper)", capsize=3)
            ax.set_xticks(np.arange(len(xs)), xs)
            ax.set_title(label)
        axes[0].legend(fontsize=7)
        _savefig(fig, out / "metrics.png")
        plt.close(fig)
        files.append("metrics.png")
    elif experiment == "pipeline" and summary:
        present = [m for m in ("unsafe_before", "unsafe_after", "min_clearance_after_cells", "length_cells")
                   if any(r.get(f"{m}_mean") is not None for r in summary)]
        if present:
            variants = sorted(dict.fromkeys(r["variant"] for r in summary if not r["variant"].endswith("+dwa")),
                              key=_variant_key)
            cfgs = _configs(summary)
            fig, axes = plt.subplots(1, len(present), figsize=(3.6 * len(present), 3.4), constrained_layout=True)
            for ax, m in zip(np.atleast_1d(axes), present):
                x = np.arange(len(cfgs))
                w = 0.8 / max(1, len(variants))
                for i, v in enumerate(variants):
                    ys = [(_find(summary, s, d, v).get(f"{m}_mean") or np.nan) for s, d in cfgs]
                    ax.bar(x + (i - (len(variants) - 1) / 2) * w, ys, w, label=v)
                ax.set_xticks(x, [f"{s}" for s, _ in cfgs])
                ax.set_title(m.replace("_", " "))
            np.atleast_1d(axes)[0].legend(fontsize=7)
            _savefig(fig, out / "pipeline.png")
            plt.close(fig)
            files.append("pipeline.png")
    return files, ""


# ---------------------------------------------------------------------------------------- main
def _verdict_lines(results: Sequence[an.ClaimResult]) -> list[str]:
    out = []
    for r in results:
        cfg = (lambda c: f"{c[0]}") if r.claim.experiment == "table4" else (lambda c: f"{c[1]:.0%}")
        ours = ", ".join(f"{cfg(c)}: {an.fmt_pct(v)}" for c, v in zip(r.configs, r.ours_pct))
        out.append(f"  {r.verdict:<9} {r.claim.text} [{r.claim.band}] -- ours {ours}{_how_outside(r)} "
                   f"(paper's own table: {r.paper_verdict})")
    return out


def write_report(
    out_dir: str | os.PathLike,
    records: Sequence[Record],
    info: RunInfo,
    *,
    title: str = "",
    source: str = "",
    plots: bool = True,
) -> tuple[dict[str, Path], str]:
    """Write the output folder for one experiment.

    Returns ``({"report": path, "records": ..., "summary": ..., ...}, console_text)``; the console
    text is the tables and one verdict line per claim, for the CLI to print.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    exp = info.experiment
    paths: dict[str, Path] = {}
    write_csv(out / "records.csv", records)
    paths["records"] = out / "records.csv"
    metrics = an.ASTAR_METRICS if exp in ("table4", "table5") else PIPELINE_METRICS
    summary = an.summarise(records, metrics=metrics)
    write_csv(out / "summary.csv", summary)
    paths["summary"] = out / "summary.csv"
    all_ratios: list[Record] = an.ratios(summary) if exp in ("table4", "table5") else []
    if all_ratios:
        write_csv(out / "ratios.csv", all_ratios)
        paths["ratios"] = out / "ratios.csv"
    lines = _header_md(info, title, source)
    console: list[str] = []
    labels = list(dict.fromkeys((r.get("params") or "") for r in summary))
    files: list[str] = []
    note = "" if plots else "Plots skipped (--no-plots)."
    for gi, label in enumerate(labels):
        sub = [r for r in summary if (r.get("params") or "") == label]
        rat = [r for r in all_ratios if (r.get("params") or "") == label]
        part: list[str] = []
        if label:
            part += [f"# Parameters: {label}", ""]
        if exp in ("table4", "table5"):
            tables = _table4_md(sub, rat) if exp == "table4" else _table5_md(sub, rat)
            results = an.evaluate_claims(rat, exp)
            part += tables
            part += _claims_md(results, sub, rat, bool(info.options.get("corner_cutting", True)))
            extra = _smooth_md(sub) + _ablation_md(sub) + _eq7_md(sub)
            part += extra
            console += ([f"== {label}"] if label else []) + tables + _eq7_md(sub)
            console += ["Verdicts on the paper's claims (ours vs its band):"] + _verdict_lines(results) + [""]
        else:
            tables = _pipeline_md(sub)
            results_p = an.evaluate_pipeline_claims(sub)
            part += tables + _pipeline_claims_md(results_p) + _paper_q_md(sub)
            console += ([f"== {label}"] if label else []) + tables
            console += ["Verdicts on the paper's pipeline claims:"] + [
                f"  {r.verdict:<9} {r.claim.text} [{r.claim.describe()}]" for r in results_p
            ] + [""]
        if plots:
            sub_dir = out if gi == 0 else out / f"params{gi}"
            sub_dir.mkdir(exist_ok=True)
            fs, note = _plots(sub_dir, exp, sub, rat)
            fs = [str((sub_dir / f).relative_to(out)) for f in fs]
            part += [f"![{f}]({f})" for f in fs] + ([""] if fs else [])
            files += fs
        lines += part
    if exp in ("table4", "table5"):
        lines += _consistency_md()
        checks = pt.paper_consistency()
        bad = sum(not c.consistent for c in checks)
        console.append(f"{bad} of {len(checks)} checks on the paper's own numbers fail "
                       "(report.md, 'The paper's own consistency').")
    lines += _decisions_md(info, records)
    lines += ["## Files", ""]
    lines += [f"- `{p.name}`" for p in paths.values()]
    lines += [f"- `{f}`" for f in files]
    if note:
        lines += ["", note]
    lines.append("")
    atomic_write_text(out / "report.md", "\n".join(lines))
    paths["report"] = out / "report.md"
    for f in files:
        paths[f] = out / f
    return paths, "\n".join(console)
