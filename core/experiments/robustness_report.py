"""The robustness sweep's output folder: records.csv, summary.csv, report.md and PNG figures.

Per condition and variant: the success rate with its 95 % Wilson interval; every contact by class
(:data:`core.control.simulate.CONTACT_CLASSES`: the robot drove into a static obstacle, into a
mover, or a mover struck it while it stood or braked at its limit) and the at-fault collisions (the
first two) with their interval; the fraction of runs with an oscillation episode at each turn-rate
threshold of :data:`~core.experiments.robustness.OSC_THRESHOLDS` (beside the paper's ~20 %, Sec
4.6.2); path-following error, time to goal, re-plans and stuck recoveries; the targets of the
strategies checked against the numbers; each variant against the baseline on the same runs. The
report states numbers only: every sentence that says why cites a number of the same run. All files
are written atomically (temp file in the folder, fsync, os.replace).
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

__all__ = ["RobustRunInfo", "summarise_robustness", "write_robustness_report", "PAPER_OSCILLATION_RATE",
           "SUMMARY_COLUMNS", "TARGETS"]

PAPER_OSCILLATION_RATE = 0.20
"""The paper's "local oscillation in about 20% of cases" (Sec 4.6.2, pedestrians)."""

TARGETS = {"single_success": 0.95, "combined_success": 0.90, "oscillation_factor": 0.5}
"""What the strategies (the ``all`` variant) aim at: no at-fault collision in any condition; success
>= 95 % in each single condition and >= 90 % combined; under pedestrians at most half the baseline's
oscillating fraction at each threshold."""


def _osc_cols() -> list[str]:
    from .robustness import OSC_THRESHOLDS

    out = []
    for t in OSC_THRESHOLDS:
        out += [f"oscillating_rate_{t:g}", f"oscillating_ci_low_{t:g}", f"oscillating_ci_high_{t:g}"]
    return out


SUMMARY_COLUMNS = ("condition", "variant", "footprint", "runs", "successes", "success_rate", "success_ci_low", "success_ci_high",
                   "at_fault_collisions", "at_fault_rate", "at_fault_ci_low", "at_fault_ci_high", "contacts_static",
                   "contacts_mover", "struck_while_stopped", "struck_standing", "struck_braking", "runs_struck",
                   "stuck", "timeouts")
"""The first columns of summary.csv (then the oscillation rates per threshold and the rest)."""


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
    load: str = ""
    """The machine's load while the sweep ran (e.g. the load average before and after)."""
    robot: str = ""
    """The robot tracked (:meth:`core.robot.RobotParams.describe_footprint` and its margin); "" = not said."""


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

    lo, hi = wilson_interval(k, n)
    # clamped here, at the call site: wilson_interval's bounds can miss 0 and 1 by a rounding error
    # (an upper bound of 0.9999999999999999 for k = n); its own fix is not this module's business
    if n > 0 and k == n:
        hi = 1.0
    if n > 0 and k == 0:
        lo = 0.0
    return lo, hi


def _q(vals: list[float], q: float) -> float | None:
    return float(np.percentile(vals, q)) if vals else None


def summarise_robustness(records: Sequence[Record]) -> list[Record]:
    """One row per (condition, variant) over the planned runs, in first-seen order."""
    from .robustness import OSC_THRESHOLDS

    groups: dict[tuple[str, str], list[Record]] = {}
    for r in records:
        if not r.get("planned"):
            continue
        groups.setdefault((r["condition"], r["variant"]), []).append(r)
    out = []
    for (cond, var), rs in groups.items():
        n = len(rs)
        k = sum(bool(r["success"]) for r in rs)
        lo, hi = _wilson(k, n)
        af = sum(int(r.get("at_fault") or 0) for r in rs)
        alo, ahi = _wilson(af, n)
        clear = [r["min_clearance_m"] for r in rs if r.get("min_clearance_m") is not None]
        osc = [r["oscillation"] for r in rs if r.get("oscillation") is not None]
        perr = [r["path_error_mean_m"] for r in rs if r.get("path_error_mean_m") is not None]
        ttg = [r["time_to_goal_s"] for r in rs if r.get("time_to_goal_s") is not None]
        reasons: dict[str, int] = {}
        for r in rs:
            reasons[r["reason"]] = reasons.get(r["reason"], 0) + 1
        row: Record = {
            "condition": cond, "variant": var,
            "footprint": "; ".join(dict.fromkeys(str(r.get("footprint", "")) for r in rs)), "runs": n, "successes": k, "success_rate": k / n,
            "success_ci_low": lo, "success_ci_high": hi, "at_fault_collisions": af, "at_fault_rate": af / n,
            "at_fault_ci_low": alo, "at_fault_ci_high": ahi,
            "contacts_static": sum(int(r.get("contacts_static") or 0) for r in rs),
            "contacts_mover": sum(int(r.get("contacts_mover") or 0) for r in rs),
            "struck_while_stopped": sum(int(r.get("struck_while_stopped") or 0) for r in rs),
            "struck_standing": sum(int(r.get("struck_standing") or 0) for r in rs),
            "struck_braking": sum(int(r.get("struck_braking") or 0) for r in rs),
            "runs_struck": sum(int(r.get("struck_while_stopped") or 0) > 0 for r in rs),
            "stuck": reasons.get("stuck", 0), "timeouts": reasons.get("timeout", 0),
        }
        for t in OSC_THRESHOLDS:
            ok = sum(bool(r.get(f"oscillating_{t:g}")) for r in rs)
            olo, ohi = _wilson(ok, n)
            row[f"oscillating_rate_{t:g}"] = ok / n
            row[f"oscillating_ci_low_{t:g}"] = olo
            row[f"oscillating_ci_high_{t:g}"] = ohi
        row.update({
            "min_clearance_min_m": min(clear) if clear else None, "min_clearance_p5_m": _q(clear, 5),
            "min_clearance_median_m": _q(clear, 50),
            "oscillation_median_per_m": _q(osc, 50), "oscillation_p90_per_m": _q(osc, 90),
            "path_error_mean_m": float(np.mean(perr)) if perr else None,
            "path_error_p95_median_m": _q([r["path_error_p95_m"] for r in rs if r.get("path_error_p95_m") is not None], 50),
            "time_to_goal_median_s": _q(ttg, 50),
            "time_to_goal_mean_s": float(np.mean(ttg)) if ttg else None,
            "filter_stops_mean": float(np.mean([r.get("filter_stops") or 0 for r in rs])),
            "replans_mean": float(np.mean([r.get("replans") or 0 for r in rs])),
            "stuck_events_mean": float(np.mean([r.get("stuck_events") or 0 for r in rs])),
            "recovered_events_mean": float(np.mean([r.get("recovered_events") or 0 for r in rs])),
            "beta_mean": float(np.mean([r.get("beta") or 1.0 for r in rs])),
        })
        out.append(row)
    return out


def _pct(v: Any, digits: int = 0) -> str:
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{100 * v:.{digits}f}%"


def _num(v: Any, digits: int = 3) -> str:
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.{digits}f}"


def _ci(r: Record, rate: str, lo: str, hi: str) -> str:
    return f"{_pct(r[rate])} [{_pct(r[lo])}, {_pct(r[hi])}]"


def _table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return out


def _paired(records: Sequence[Record], a: str, b: str) -> list[Record]:
    """Per condition: runs where both variants ran, and how their outcomes differ."""
    by: dict[tuple, dict[str, Record]] = {}
    for r in records:
        if r.get("planned"):
            by.setdefault((r["condition"], r["map_spec"], r["seed"]), {})[r["variant"]] = r
    out: dict[str, Record] = {}
    for (cond, _m, _s), d in by.items():
        if a not in d or b not in d:
            continue
        row = out.setdefault(cond, {"condition": cond, "pairs": 0, "a_success": 0, "b_success": 0,
                                    "a_at_fault": 0, "b_at_fault": 0, "fixed": 0, "broken": 0,
                                    "a_oscillating": 0, "b_oscillating": 0})
        row["pairs"] += 1
        for v, tag in ((a, "a"), (b, "b")):
            row[f"{tag}_success"] += bool(d[v]["success"])
            row[f"{tag}_at_fault"] += int(d[v].get("at_fault") or 0)
            row[f"{tag}_oscillating"] += bool(d[v].get("oscillating"))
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
    from .robustness import OSC_THRESHOLDS

    conds = list(dict.fromkeys(r["condition"] for r in summary))
    vars_ = list(dict.fromkeys(r["variant"] for r in summary))
    files = []
    width = 0.8 / max(1, len(vars_))

    def save(fig, name):
        with atomic_open(out / name, "wb") as fh:  # a failed write keeps the previous plot
            fig.savefig(fh, format="png", dpi=110, bbox_inches="tight")
        plt.close(fig)
        files.append(name)

    def bars(ax, key, lo_key=None, hi_key=None):
        for j, d in enumerate(vars_):
            rows = {r["condition"]: r for r in summary if r["variant"] == d}
            x = np.arange(len(conds)) + (j - (len(vars_) - 1) / 2) * width
            p = np.array([rows[c][key] if c in rows else np.nan for c in conds], dtype=float)
            err = None
            if lo_key:
                lo = np.array([rows[c][lo_key] if c in rows else np.nan for c in conds], dtype=float)
                hi = np.array([rows[c][hi_key] if c in rows else np.nan for c in conds], dtype=float)
                err = [np.maximum(p - lo, 0), np.maximum(hi - p, 0)]
            ax.bar(x, p, width, label=d, yerr=err, capsize=2)
        ax.set_xticks(np.arange(len(conds)), conds, rotation=25, fontsize=8)

    for key, lo, hi, label, name in (("success_rate", "success_ci_low", "success_ci_high",
                                      "success rate (95% Wilson CI)", "success_rate.png"),
                                     ("at_fault_rate", "at_fault_ci_low", "at_fault_ci_high",
                                      "runs with an at-fault collision (95% CI)", "at_fault.png")):
        fig, ax = plt.subplots(figsize=(1.6 + 1.1 * len(conds), 3.6))
        bars(ax, key, lo, hi)
        ax.set_ylim(0, 1.05)
        ax.set_ylabel(label)
        ax.legend(fontsize=7, ncol=2)
        save(fig, name)

    # contacts by class: stacked per condition and variant
    fig, ax = plt.subplots(figsize=(1.6 + 1.1 * len(conds), 3.6))
    for j, d in enumerate(vars_):
        rows = {r["condition"]: r for r in summary if r["variant"] == d}
        x = np.arange(len(conds)) + (j - (len(vars_) - 1) / 2) * width
        bottom = np.zeros(len(conds))
        for cls, col, lab in (("contacts_static", "tab:red", "drove into static"),
                              ("contacts_mover", "tab:orange", "drove into mover"),
                              ("struck_while_stopped", "tab:blue", "struck while stopped/braking")):
            h = np.array([rows[c][cls] if c in rows else 0 for c in conds], dtype=float)
            ax.bar(x, h, width, bottom=bottom, color=col, edgecolor="k", linewidth=0.3, label=lab if j == 0 else None)
            bottom += h
    ax.set_xticks(np.arange(len(conds)), conds, rotation=25, fontsize=8)
    ax.set_ylabel("contacts (bars: " + ", ".join(vars_) + ")")
    ax.legend(fontsize=7)
    save(fig, "contacts.png")

    fig, axes = plt.subplots(1, len(OSC_THRESHOLDS), figsize=(3.0 + 2.6 * len(OSC_THRESHOLDS), 3.6), sharey=True)
    for ax, t in zip(np.atleast_1d(axes), OSC_THRESHOLDS):
        bars(ax, f"oscillating_rate_{t:g}", f"oscillating_ci_low_{t:g}", f"oscillating_ci_high_{t:g}")
        ax.axhline(PAPER_OSCILLATION_RATE, color="red", lw=0.8, ls="--")
        ax.set_title(f"|omega| >= {t:g} rad/s", fontsize=9)
    np.atleast_1d(axes)[0].set_ylabel("runs that oscillate (95% CI)")
    np.atleast_1d(axes)[-1].legend(fontsize=7)
    save(fig, "oscillation.png")

    for key, label, name in (("path_error_mean_m", "mean path-following error [m]", "path_error.png"),
                             ("time_to_goal_s", "time to goal [s] (runs that got there)", "time_to_goal.png")):
        fig, ax = plt.subplots(figsize=(1.6 + 0.5 * len(conds) * len(vars_), 3.6))
        data, labels = [], []
        for c in conds:
            for d in vars_:
                vals = [r[key] for r in records if r.get("planned") and r["condition"] == c and r["variant"] == d
                        and r.get(key) is not None]
                data.append(vals or [np.nan])
                labels.append(f"{c}\n{d}" if len(vars_) > 1 else c)
        ax.boxplot(data, showfliers=True)
        ax.set_xticks(np.arange(1, len(labels) + 1), labels, rotation=40, fontsize=6)
        ax.set_ylabel(label)
        save(fig, name)
    return files, ""


def _targets(summary: Sequence[Record]) -> tuple[list[str], list[Record]]:
    """The targets of the ``all`` variant against this run's numbers: (report lines, rows)."""
    from .robustness import OSC_THRESHOLDS

    by = {(r["condition"], r["variant"]): r for r in summary}
    rows: list[Record] = []
    lines: list[str] = []
    if not any(v == "all" for _c, v in by):
        return ["The `all` variant is not in this sweep, so the targets are not checked."], rows
    for (c, v), r in by.items():
        if v != "all":
            continue
        need = TARGETS["combined_success"] if c == "combined" else TARGETS["single_success"]
        rows.append({"condition": c, "target": "no at-fault collision", "value": f"{r['at_fault_collisions']} of {r['runs']}",
                     "ci": f"[{_pct(r['at_fault_ci_low'], 1)}, {_pct(r['at_fault_ci_high'], 1)}]",
                     "met": r["at_fault_collisions"] == 0})
        rows.append({"condition": c, "target": f"success >= {need:.0%}", "value": _pct(r["success_rate"], 1),
                     "ci": f"[{_pct(r['success_ci_low'], 1)}, {_pct(r['success_ci_high'], 1)}]",
                     "met": r["success_rate"] >= need})
    base, allv = by.get(("pedestrians", "baseline")), by.get(("pedestrians", "all"))
    if base and allv:
        for t in OSC_THRESHOLDS:
            b, a = base[f"oscillating_rate_{t:g}"], allv[f"oscillating_rate_{t:g}"]
            rows.append({"condition": "pedestrians", "target": f"oscillation at {t:g} rad/s <= half the baseline's",
                         "value": f"{_pct(a, 1)} vs baseline {_pct(b, 1)}",
                         "ci": f"[{_pct(allv[f'oscillating_ci_low_{t:g}'], 1)}, {_pct(allv[f'oscillating_ci_high_{t:g}'], 1)}]",
                         "met": a <= TARGETS["oscillation_factor"] * b if b > 0 else a == 0})
    lines += _table(["condition", "target (all strategies on)", "measured", "95% CI", "met"],
                    [[x["condition"], x["target"], x["value"], x["ci"], "yes" if x["met"] else "**no**"] for x in rows])
    return lines, rows


def write_robustness_report(out: Path, records: Sequence[Record], info: RobustRunInfo, *,
                            plots: bool = True) -> tuple[dict[str, Path], str]:
    """Write the folder; ``(paths, console summary)``."""
    from .robustness import CONDITIONS, OSC_THRESHOLDS, VARIANTS

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    summary = summarise_robustness(records)
    first = ("condition", "seed", "map", "map_spec", "variant", "success", "at_fault", "contacts_static",
             "contacts_mover", "struck_while_stopped", "min_clearance_m", "oscillation")
    paths = {"records": out / "records.csv", "summary": out / "summary.csv", "report": out / "report.md"}
    atomic_write_text(paths["records"], _csv_text(records, first), newline="")
    atomic_write_text(paths["summary"], _csv_text(summary, SUMMARY_COLUMNS + tuple(_osc_cols())), newline="")
    plot_files, plot_note = _plots(out, summary, records) if plots else ([], "plots skipped (--no-plots)")
    for f in plot_files:
        paths[f] = out / f
    n_runs = len(records)
    planned = sum(bool(r.get("planned")) for r in records)
    vars_ = list(dict.fromkeys(r["variant"] for r in summary))
    L = ["# Robustness of DWA tracking under the disturbances of paper Sec 4.6", ""]
    L.append(f"`{info.command}`" if info.command else "")
    L += ["", f"- runs: {n_runs} ({info.n_tasks} tasks of map x seed x condition, one run per variant); "
              f"{planned} with a plan", f"- maps: {', '.join(info.maps)}; seeds: {_seeds(info.seeds)}",
          f"- ran {info.executor} in {info.wall_s:.1f} s: **{n_runs / info.wall_s:.2f} runs/s**" if info.wall_s > 0 else ""]
    if info.robot:
        L.append(f"- robot: {info.robot}")
    if info.load:
        L.append(f"- machine load: {info.load}")
    L += [f"- note: {n}" for n in info.notes]
    L += ["", "## Conditions", ""]
    L += _table(["condition", "what is disturbed"], [[c.name, c.description] for c in CONDITIONS.values()
                                                     if any(r["condition"] == c.name for r in summary)])
    L += ["", "## Variants", ""]
    L += _table(["variant", "what it changes"], [[VARIANTS[v].name, VARIANTS[v].description] for v in vars_
                                                 if v in VARIANTS])
    L += ["", "## Contacts, and whose fault they are", "",
          "Contacts are measured on the true world (true pose, true map with its unknown cells and small obstacles, "
          "true movers) with exact geometry: the robot's disc against the obstacle squares and small-obstacle discs, "
          "and against each mover's disc, at the first instant of contact (the stretch between two checks is proved "
          "free or bisected to 1 mm). Each contact is classified there: *static* (the robot drove into a static "
          "obstacle), *mover* (the robot drove into a mover: it was moving and not braking at its limit, or the mover "
          "was not closing in), *struck* (a mover closing in struck the robot while it stood still or braked at its "
          "limit: the command at the wheels was the lowest speed its dynamic window allowed). **At-fault collisions = "
          "static + mover**; one ends the run. A struck robot goes on (the pedestrian walks through). Success = goal "
          "reached without an at-fault collision. Intervals are 95% Wilson score intervals.", ""]
    rows = []
    for r in summary:
        rows.append([r["condition"], r["variant"], r["runs"], _ci(r, "success_rate", "success_ci_low", "success_ci_high"),
                     _ci(r, "at_fault_rate", "at_fault_ci_low", "at_fault_ci_high"), r["contacts_static"],
                     r["contacts_mover"], f"{r['struck_while_stopped']} ({r['struck_standing']} / {r['struck_braking']})",
                     r["stuck"], r["timeouts"], _num(r["min_clearance_min_m"]), _num(r["path_error_mean_m"]),
                     _num(r["time_to_goal_median_s"], 1)])
    L += ["## Results per condition and variant", ""]
    L += _table(["condition", "variant", "runs", "success [95% CI]", "at-fault runs [95% CI]", "drove into static",
                 "drove into mover", "struck (standing / braking)", "stuck", "timeout", "min clearance [m]",
                 "mean path error [m]", "median time to goal [s]"], rows)
    L += ["", "## Oscillation at three turn-rate thresholds", "",
          "Our definition (the paper gives none): a *reversal* is a change from a significant left turn to a "
          "significant right turn or back (|omega| >= the threshold, smaller values skipped), and a run *oscillates* "
          "when 3 reversals fall within 3 s (left-right-left-right weaving). The paper reports local oscillation in "
          f"about {PAPER_OSCILLATION_RATE:.0%} of cases with pedestrians (Sec 4.6.2).", ""]
    hdr = ["condition", "variant"] + [f"oscillating at {t:g} rad/s [95% CI]" for t in OSC_THRESHOLDS]
    rows = [[r["condition"], r["variant"]] + [_ci(r, f"oscillating_rate_{t:g}", f"oscillating_ci_low_{t:g}",
                                                  f"oscillating_ci_high_{t:g}") for t in OSC_THRESHOLDS]
            for r in summary]
    L += _table(hdr, rows)
    ped = [r for r in summary if r["condition"] == "pedestrians" and r["variant"] == "baseline"]
    if ped:
        p = ped[0]
        t0 = OSC_THRESHOLDS[0]
        inside = p[f"oscillating_ci_low_{t0:g}"] <= PAPER_OSCILLATION_RATE <= p[f"oscillating_ci_high_{t0:g}"]
        L += ["", f"With pedestrians the baseline oscillates (at {t0:g} rad/s) in {_pct(p[f'oscillating_rate_{t0:g}'])} "
                  f"of runs (95% CI {_pct(p[f'oscillating_ci_low_{t0:g}'])}-{_pct(p[f'oscillating_ci_high_{t0:g}'])}); "
                  f"the paper's {PAPER_OSCILLATION_RATE:.0%} is {'inside' if inside else 'outside'} that interval."]
    L += ["", "## Targets", ""]
    tl, _ = _targets(summary)
    L += tl
    others = [v for v in vars_ if v != "baseline"]
    if "baseline" in vars_ and others:
        L += ["", "## Each variant against the baseline, on the same runs", "",
              "Where a variant is the same DWA as the baseline in a condition (e.g. the delay compensation without "
              "delay) the two give the same runs.", ""]
        rows = []
        for v in others:
            for p in _paired(records, "baseline", v):
                rows.append([v, p["condition"], p["pairs"], f"{p['a_success']} -> {p['b_success']}",
                             f"{p['a_at_fault']} -> {p['b_at_fault']}", f"{p['a_oscillating']} -> {p['b_oscillating']}",
                             p["fixed"], p["broken"]])
        L += _table(["variant", "condition", "paired runs", "successes", "at-fault collisions",
                     "oscillating runs (0.3 rad/s)", "fixed", "broken"], rows)
    L += ["", "## Files", "", "- `records.csv`: one row per run (condition, seed, map, variant, success, at-fault, "
          "contacts by class, min clearance, oscillation per threshold, path error, time to goal, re-plans, ...)",
          "- `summary.csv`: one row per condition and variant (the tables above as data)"]
    L += [f"- `{f}`" for f in plot_files]
    if plot_note:
        L.append(f"- {plot_note}")
    L.append("")
    atomic_write_text(paths["report"], "\n".join(L), newline="")
    console = []
    for r in summary:
        console.append(f"{r['condition']:<12} {r['variant']:<13} success {_pct(r['success_rate']):>5} "
                       f"[{_pct(r['success_ci_low'])}, {_pct(r['success_ci_high'])}]  at-fault "
                       f"{r['at_fault_collisions']:>3}  struck {r['struck_while_stopped']:>3}  oscillating "
                       + " / ".join(_pct(r[f"oscillating_rate_{t:g}"]) for t in OSC_THRESHOLDS))
    return paths, "\n".join(console)


def _seeds(seeds: Sequence[int]) -> str:
    s = sorted(set(seeds))
    if not s:
        return "-"
    if s == list(range(s[0], s[-1] + 1)) and len(s) > 2:
        return f"{s[0]}..{s[-1]}"
    return ",".join(map(str, s))
