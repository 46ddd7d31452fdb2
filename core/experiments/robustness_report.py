"""The robustness sweep's output folder: records.csv, summary.csv, report.md and PNG plots.

Per condition and DWA variant: the success rate with its 95 % Wilson interval, the collision
count, the distributions of the minimum clearance and of the oscillation measure, the fraction of
runs with an oscillation episode (beside the paper's ~20 %, Sec 4.6.2), path-following error, time
to goal, re-plans and stuck recoveries; then the baseline vs improved DWA on the same runs. All
files are written atomically (temp file in the folder, fsync, os.replace).
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..io.atomic import atomic_open, atomic_write_text
from .sweep import Record

__all__ = ["RobustRunInfo", "summarise_robustness", "write_robustness_report", "PAPER_OSCILLATION_RATE"]

PAPER_OSCILLATION_RATE = 0.20
"""The paper's "local oscillation in about 20% of cases" (Sec 4.6.2, pedestrians)."""


@dataclass
class RobustRunInfo:
    """How the sweep ran, for the report header."""

    command: str = ""
    wall_s: float = 0.0
    executor: str = "serially"
    n_tasks: int = 0
    seeds: tuple[int, ...] = ()
    maps: tuple[str, ...] = ()
    notes: list[str] = field(default_factory=list)


def _csv_text(rows: Sequence[Record], first: Sequence[str] = ()) -> str:
    cols: list[str] = [c for c in first]
    for r in rows:
        for k in r:
            if k not in cols:
                cols.append(k)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for r in rows:
        w.writerow(["" if r.get(c) is None else (repr(r[c]) if isinstance(r[c], float) else r[c]) for c in cols])
    return buf.getvalue()


def _wilson(k: int, n: int) -> tuple[float, float]:
    from ..control.tracking_metrics import wilson_interval

    return wilson_interval(k, n)


def _q(vals: list[float], q: float) -> float | None:
    return float(np.percentile(vals, q)) if vals else None


def summarise_robustness(records: Sequence[Record]) -> list[Record]:
    """One row per (condition, DWA variant) over the planned runs, in first-seen order."""
    groups: dict[tuple[str, str], list[Record]] = {}
    for r in records:
        if not r.get("planned"):
            continue
        groups.setdefault((r["condition"], r["dwa"]), []).append(r)
    out = []
    for (cond, dwa), rs in groups.items():
        n = len(rs)
        k = sum(bool(r["success"]) for r in rs)
        lo, hi = _wilson(k, n)
        osc_k = sum(bool(r.get("oscillating")) for r in rs)
        olo, ohi = _wilson(osc_k, n)
        clear = [r["min_clearance_m"] for r in rs if r.get("min_clearance_m") is not None]
        osc = [r["oscillation"] for r in rs if r.get("oscillation") is not None]
        perr = [r["path_error_mean_m"] for r in rs if r.get("path_error_mean_m") is not None]
        ttg = [r["time_to_goal_s"] for r in rs if r.get("time_to_goal_s") is not None]
        reasons: dict[str, int] = {}
        for r in rs:
            reasons[r["reason"]] = reasons.get(r["reason"], 0) + 1
        out.append({
            "condition": cond, "dwa": dwa, "runs": n, "successes": k, "success_rate": k / n,
            "success_ci_low": lo, "success_ci_high": hi, "collisions": sum(int(r.get("collisions") or 0) for r in rs),
            "stuck": reasons.get("stuck", 0), "timeouts": reasons.get("timeout", 0),
            "min_clearance_min_m": min(clear) if clear else None, "min_clearance_p5_m": _q(clear, 5),
            "min_clearance_median_m": _q(clear, 50),
            "oscillation_median_per_m": _q(osc, 50), "oscillation_p90_per_m": _q(osc, 90),
            "oscillating_runs": osc_k, "oscillating_rate": osc_k / n, "oscillating_ci_low": olo,
            "oscillating_ci_high": ohi,
            "path_error_mean_m": float(np.mean(perr)) if perr else None,
            "path_error_p95_median_m": _q([r["path_error_p95_m"] for r in rs if r.get("path_error_p95_m") is not None], 50),
            "time_to_goal_median_s": _q(ttg, 50),
            "replans_mean": float(np.mean([r.get("replans") or 0 for r in rs])),
            "stuck_events_mean": float(np.mean([r.get("stuck_events") or 0 for r in rs])),
            "recovered_events_mean": float(np.mean([r.get("recovered_events") or 0 for r in rs])),
        })
    return out


def _pct(v: Any, digits: int = 0) -> str:
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{100 * v:.{digits}f}%"


def _num(v: Any, digits: int = 3) -> str:
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.{digits}f}"


def _table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return out


def _paired(records: Sequence[Record], a: str, b: str) -> list[Record]:
    """Per condition: runs where both variants ran, and how their outcomes differ."""
    by: dict[tuple, dict[str, Record]] = {}
    for r in records:
        if r.get("planned"):
            by.setdefault((r["condition"], r["map_spec"], r["seed"]), {})[r["dwa"]] = r
    out: dict[str, Record] = {}
    for (cond, _m, _s), d in by.items():
        if a not in d or b not in d:
            continue
        row = out.setdefault(cond, {"condition": cond, "pairs": 0, f"{a}_success": 0, f"{b}_success": 0,
                                    f"{a}_collisions": 0, f"{b}_collisions": 0, "fixed": 0, "broken": 0,
                                    f"{a}_oscillating": 0, f"{b}_oscillating": 0})
        row["pairs"] += 1
        for v in (a, b):
            row[f"{v}_success"] += bool(d[v]["success"])
            row[f"{v}_collisions"] += int(d[v].get("collisions") or 0)
            row[f"{v}_oscillating"] += bool(d[v].get("oscillating"))
        row["fixed"] += (not d[a]["success"]) and bool(d[b]["success"])
        row["broken"] += bool(d[a]["success"]) and not d[b]["success"]
    return list(out.values())


def _plots(out: Path, summary: Sequence[Record], records: Sequence[Record]) -> tuple[list[str], str]:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return [], "plots skipped: matplotlib is not installed (pip install 'spraypath[plots]')"
    conds = list(dict.fromkeys(r["condition"] for r in summary))
    dwas = list(dict.fromkeys(r["dwa"] for r in summary))
    files = []

    def save(fig, name):
        with atomic_open(out / name, "wb") as fh:  # a failed write keeps the previous plot
            fig.savefig(fh, format="png", dpi=110, bbox_inches="tight")
        plt.close(fig)
        files.append(name)

    fig, ax = plt.subplots(figsize=(1.2 + 1.1 * len(conds), 3.6))
    width = 0.8 / max(1, len(dwas))
    for j, d in enumerate(dwas):
        rows = {r["condition"]: r for r in summary if r["dwa"] == d}
        x = np.arange(len(conds)) + (j - (len(dwas) - 1) / 2) * width
        p = np.array([rows[c]["success_rate"] if c in rows else np.nan for c in conds])
        lo = np.array([rows[c]["success_ci_low"] if c in rows else np.nan for c in conds])
        hi = np.array([rows[c]["success_ci_high"] if c in rows else np.nan for c in conds])
        ax.bar(x, p, width, label=d, yerr=[p - lo, hi - p], capsize=3)
    ax.set_xticks(np.arange(len(conds)), conds, rotation=20)
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("success rate (95% Wilson CI)")
    ax.legend(fontsize=8)
    save(fig, "success_rate.png")

    for key, label, name, ref in (("min_clearance_m", "min clearance [m] (radius 0.4 m)", "clearance.png", 0.4),
                                  ("oscillation", "turn reversals per metre", "oscillation.png", None)):
        fig, ax = plt.subplots(figsize=(1.2 + 1.1 * len(conds), 3.6))
        data, labels = [], []
        for c in conds:
            for d in dwas:
                vals = [r[key] for r in records if r.get("planned") and r["condition"] == c and r["dwa"] == d
                        and r.get(key) is not None]
                data.append(vals or [np.nan])
                labels.append(f"{c}\n{d}" if len(dwas) > 1 else c)
        ax.boxplot(data, showfliers=True)
        ax.set_xticks(np.arange(1, len(labels) + 1), labels, rotation=30, fontsize=7)
        if ref is not None:
            ax.axhline(ref, color="red", lw=0.8, ls="--")
        ax.set_ylabel(label)
        save(fig, name)
    return files, ""


def write_robustness_report(out: Path, records: Sequence[Record], info: RobustRunInfo, *,
                            plots: bool = True) -> tuple[dict[str, Path], str]:
    """Write the folder; ``(paths, console summary)``."""
    from .robustness import CONDITIONS

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    summary = summarise_robustness(records)
    first = ("condition", "seed", "map", "map_spec", "dwa", "success", "collisions", "min_clearance_m", "oscillation")
    paths = {"records": out / "records.csv", "summary": out / "summary.csv", "report": out / "report.md"}
    atomic_write_text(paths["records"], _csv_text(records, first), newline="")
    atomic_write_text(paths["summary"], _csv_text(summary), newline="")
    plot_files, plot_note = _plots(out, summary, records) if plots else ([], "plots skipped (--no-plots)")
    for f in plot_files:
        paths[f] = out / f
    n_runs = len(records)
    planned = sum(bool(r.get("planned")) for r in records)
    L = ["# Robustness of DWA tracking under disturbances (paper Sec 4.6.2)", ""]
    L.append(f"`{info.command}`" if info.command else "")
    L += ["", f"- runs: {n_runs} ({info.n_tasks} tasks of map x seed x condition, one run per DWA variant); "
              f"{planned} with a plan", f"- maps: {', '.join(info.maps)}; seeds: {_seeds(info.seeds)}",
          f"- ran {info.executor} in {info.wall_s:.1f} s: **{n_runs / info.wall_s:.2f} runs/s**" if info.wall_s > 0 else "",
          ]
    L += [f"- note: {n}" for n in info.notes]
    L += ["", "## Conditions", ""]
    L += _table(["condition", "what is disturbed"], [[c.name, c.description] for c in CONDITIONS.values()
                                                     if any(r["condition"] == c.name for r in summary)])
    L += ["", "## Results per condition and DWA variant", "",
          "Success = goal reached without collision; collisions are exact against the true world (the true pose, "
          "the true static map including unknown cells, the true movers), never the robot's belief. The interval "
          "is the 95% Wilson score interval.", ""]
    rows = []
    for r in summary:
        rows.append([r["condition"], r["dwa"], r["runs"], f"{_pct(r['success_rate'])} [{_pct(r['success_ci_low'])}, "
                     f"{_pct(r['success_ci_high'])}]", r["collisions"], r["stuck"], r["timeouts"],
                     _num(r["min_clearance_min_m"]), _num(r["min_clearance_median_m"]),
                     _num(r["path_error_mean_m"]), _num(r["time_to_goal_median_s"], 1), _num(r["replans_mean"], 2),
                     _num(r["stuck_events_mean"], 2)])
    L += _table(["condition", "DWA", "runs", "success [95% CI]", "collisions", "stuck", "timeout",
                 "min clearance [m]", "median min clearance [m]", "mean path error [m]", "median time to goal [s]",
                 "re-plans / run", "stuck events / run"], rows)
    L += ["", "## Oscillation", "",
          "Our definition (the paper gives none): a *reversal* is a change from a significant left turn to a "
          "significant right turn or back (|omega| >= 0.3 rad/s, smaller values skipped); `oscillation` is reversals "
          "per metre travelled, and a run *oscillates* when 3 reversals fall within 3 s (left-right-left-right "
          f"weaving). The paper reports local oscillation in about {PAPER_OSCILLATION_RATE:.0%} of cases with "
          "pedestrians (Sec 4.6.2).", ""]
    rows = [[r["condition"], r["dwa"], f"{_pct(r['oscillating_rate'])} [{_pct(r['oscillating_ci_low'])}, "
             f"{_pct(r['oscillating_ci_high'])}]", _num(r["oscillation_median_per_m"]), _num(r["oscillation_p90_per_m"])]
            for r in summary]
    L += _table(["condition", "DWA", "runs that oscillate [95% CI]", "median reversals / m", "p90 reversals / m"], rows)
    ped = [r for r in summary if r["condition"] == "pedestrians" and r["dwa"] == "baseline"]
    nom = [r for r in summary if r["condition"] == "nominal" and r["dwa"] == "baseline"]
    if ped:
        p = ped[0]
        inside = p["oscillating_ci_low"] <= PAPER_OSCILLATION_RATE <= p["oscillating_ci_high"]
        L += ["", f"With pedestrians the baseline DWA oscillates in {_pct(p['oscillating_rate'])} of runs "
                  f"(95% CI {_pct(p['oscillating_ci_low'])}-{_pct(p['oscillating_ci_high'])}); the paper's "
                  f"{PAPER_OSCILLATION_RATE:.0%} is {'inside' if inside else 'outside'} that interval"
              + (f" (nominal: {_pct(nom[0]['oscillating_rate'])})." if nom else ".")]
    pairs = _paired(records, "baseline", "improved")
    if pairs:
        L += ["", "## Baseline vs improved DWA, on the same runs", "",
              "`improved` compensates the robot's known actuation delay (`DwaParams.latency_steps`): it decides from "
              "the pose predicted after the commands still on their way to the wheels, with the movers advanced as "
              "far, so each command suits the moment it is applied. The sweep showed the delay to be the disturbance "
              "that collides most (a 0.2 s late command turns too late at a corner). With no delay the two variants "
              "are the same DWA, so nominal, pose, slip, sensing and pedestrians must agree run for run.", ""]
        rows = [[p["condition"], p["pairs"], f"{p['baseline_success']} -> {p['improved_success']}",
                 f"{p['baseline_collisions']} -> {p['improved_collisions']}",
                 f"{p['baseline_oscillating']} -> {p['improved_oscillating']}", p["fixed"], p["broken"]] for p in pairs]
        L += _table(["condition", "paired runs", "successes", "collisions", "oscillating runs", "fixed", "broken"], rows)
    L += ["", "## Files", "", "- `records.csv`: one row per run (`condition, seed, map, dwa, success, collisions, "
          "min_clearance_m, oscillation`, path error, time to goal, re-plans, stuck recoveries, ...)",
          "- `summary.csv`: the tables above as data"]
    L += [f"- `{f}`" for f in plot_files]
    if plot_note:
        L.append(f"- {plot_note}")
    L.append("")
    atomic_write_text(paths["report"], "\n".join(L), newline="")
    console = []
    for r in summary:
        console.append(f"{r['condition']:<12} {r['dwa']:<9} success {_pct(r['success_rate']):>5} "
                       f"[{_pct(r['success_ci_low'])}, {_pct(r['success_ci_high'])}]  collisions {r['collisions']:>3}  "
                       f"min clearance {_num(r['min_clearance_min_m'])} m  oscillating {_pct(r['oscillating_rate'])}")
    return paths, "\n".join(console)


def _seeds(seeds: Sequence[int]) -> str:
    s = sorted(set(seeds))
    if not s:
        return "-"
    if s == list(range(s[0], s[-1] + 1)) and len(s) > 2:
        return f"{s[0]}..{s[-1]}"
    return ",".join(map(str, s))
