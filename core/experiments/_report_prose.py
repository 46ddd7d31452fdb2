"""The prose of an experiment report: the header, the verdicts on the paper's claims with the
measured reasons behind each, the paper's own inconsistencies, the definitions behind the numbers.

Every sentence is built from numbers computed in the run (:mod:`core.experiments.analysis`) or from
the paper's tables (:mod:`core.experiments.paper_tables`), never written by hand. Part of
:mod:`core.experiments.report` (which writes the folder and re-exports the public names).
"""

from __future__ import annotations

import os
import platform
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from . import analysis as an
from . import paper_tables as pt
from ._report_tables import (
    ABLATION_LABEL,
    _both_means,
    _mean_of,
    _pooled,
    _present,
    _ratio_to,
    markdown_table,
)
from .sweep import Record

__all__ = ["RunInfo"]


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


# ------------------------------------------------------------------------------- claims and why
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


def _verdict_lines(results: Sequence[an.ClaimResult]) -> list[str]:
    out = []
    for r in results:
        cfg = (lambda c: f"{c[0]}") if r.claim.experiment == "table4" else (lambda c: f"{c[1]:.0%}")
        ours = ", ".join(f"{cfg(c)}: {an.fmt_pct(v)}" for c, v in zip(r.configs, r.ours_pct))
        out.append(f"  {r.verdict:<9} {r.claim.text} [{r.claim.band}] -- ours {ours}{_how_outside(r)} "
                   f"(paper's own table: {r.paper_verdict})")
    return out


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


# ------------------------------------------------------------------------------ pipeline claims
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
