"""From raw records to the paper's tables: means and stds, ratios, and verdicts on the paper's claims.

* :func:`summarise` groups records by (experiment, size, density, variant) and gives the mean and
  sample std (ddof=1, as MATLAB's ``std``) of each metric over the *paired* maps: the maps on which
  every variant found a path, so both rows of a comparison average over the same maps.
  Failures are counted per variant (``n_failed``), never averaged in.
* :func:`ratios` gives adaptive/traditional ratios of the means, ours and the paper's.
* :data:`CLAIMS` are the paper's quantitative statements (abstract, Sec 4.1.1-4.1.3) as thresholded
  comparisons; :func:`evaluate_claims` applies each one to our ratios *and* to the paper's own
  ratios, so a verdict is computed from numbers, never written by hand. The tolerance bands are
  part of each :class:`Claim` and are printed in the report.
"""

from __future__ import annotations

import math
from collections import defaultdict
from dataclasses import dataclass
from typing import Any, Iterable, Sequence

import numpy as np

from . import paper_tables as pt
from .sweep import Record

__all__ = [
    "ASTAR_METRICS",
    "summarise",
    "ratios",
    "Claim",
    "ClaimResult",
    "CLAIMS",
    "evaluate_claims",
    "paper_ratio",
    "paired_seeds",
    "PIPELINE_METRICS",
    "PipelineClaim",
    "PIPELINE_CLAIMS",
    "evaluate_pipeline_claims",
]

ASTAR_METRICS = (
    "time_s",
    "length_cells",
    "path_nodes",
    "turn_nodes",
    "unsafe_nodes",
    "unsafe_le1",
    "unsafe_le_sqrt2",
    "expanded",
    "min_clearance_cells",
    "mean_turn_deg",
    "max_turn_deg",
    "turns_over_45",
    "knight_steps",
    "knight_share",
    "pruned_failed",
    "eq7_relaxed",
)
"""Metrics summarised for the A* tables (Table 4 / Table 5). ``pruned_failed``'s mean is the share of
maps where the paper's pruned search would have found no path, ``eq7_relaxed``'s the share where no
path keeps to Eq 7 (so the complete search relaxed it)."""

PIPELINE_METRICS = (
    "time_s",
    "astar_time_s",
    "qlearning_time_s",
    "bspline_time_s",
    "length_cells",
    "path_nodes",
    "turn_nodes",
    "unsafe_before",
    "unsafe_after",
    "unsafe_le_sqrt2_before",
    "unsafe_le_sqrt2_after",
    "turns_over_45",
    "seg_unsafe_before",
    "seg_unsafe_after",
    "min_clearance_before_cells",
    "min_clearance_after_cells",
    "mean_turn_deg",
    "max_turn_deg",
    "segments_before",
    "segments_after",
    "segments_replanned",
    "curve_length_m",
    "curve_min_clearance_m",
    "curve_max_turn_deg",
    "curve_max_curvature_1pm",
    "track_success",
    "track_collisions",
    "track_distance_m",
    "track_goal_distance_m",
    "track_time_to_goal_s",
    "track_min_clearance_static_m",
    "track_min_clearance_moving_m",
    "track_replans",
)
"""Metrics summarised for the pipeline ablations (those a variant does not produce stay empty)."""

_GROUP = ("experiment", "params", "size", "density", "variant")
_CFG = _GROUP[:4]


def _key(r: Record, keys: Sequence[str]) -> tuple:
    return tuple(r.get(k) for k in keys)


def paired_seeds(records: Iterable[Record], *, variants: Sequence[str] | None = None) -> dict[tuple, set[int]]:
    """For each (experiment, params, size, density): the seeds on which every variant (or ``variants``) succeeded."""
    seen: dict[tuple, dict[int, dict[str, bool]]] = defaultdict(lambda: defaultdict(dict))
    for r in records:
        seen[_key(r, _CFG)][r["seed"]][r["variant"]] = bool(r.get("success"))
    out = {}
    for cfg, by_seed in seen.items():
        want = set(variants) if variants else set().union(*(set(v) for v in by_seed.values()))
        out[cfg] = {s for s, ok in by_seed.items() if want <= set(ok) and all(ok[v] for v in want)}
    return out


def _mean_std(values: Sequence[float | None]) -> tuple[float | None, float | None]:
    v = [float(x) for x in values if x is not None and not (isinstance(x, float) and math.isnan(x))]
    if not v:
        return None, None
    a = np.asarray(v)
    return float(a.mean()), float(a.std(ddof=1)) if len(a) > 1 else 0.0


def summarise(records: Sequence[Record], *, metrics: Sequence[str] = ASTAR_METRICS) -> list[Record]:
    """One row per (experiment, params, size, density, variant): counts, then ``<m>_mean`` / ``<m>_std``.

    Means run over the paired maps (:func:`paired_seeds`); ``n_maps`` counts all maps of the group,
    ``n_failed`` the maps where this variant found no path, ``n_redrawn`` the maps whose seed had to
    be redrawn because start and goal were disconnected.
    """
    pairs = paired_seeds(records)
    groups: dict[tuple, list[Record]] = defaultdict(list)
    for r in records:
        groups[_key(r, _GROUP)].append(r)
    rows = []
    for key in sorted(groups, key=lambda k: tuple((x is None, x) for x in k)):
        rs = groups[key]
        cfg = key[:4]
        use = [r for r in rs if r["seed"] in pairs.get(cfg, set())]
        row: Record = dict(zip(_GROUP, key))
        row["n_maps"] = len(rs)
        row["n_failed"] = sum(1 for r in rs if not r.get("success"))
        row["n_paired"] = len(use)
        row["n_redrawn"] = sum(1 for r in rs if (r.get("redraws") or 0) > 0)
        for m in metrics:
            if any(m in r for r in rs):
                row[f"{m}_mean"], row[f"{m}_std"] = _mean_std([r.get(m) for r in use])
        rows.append(row)
    return rows


def _find(summary: Sequence[Record], size: int, density: float, variant: str) -> Record | None:
    for r in summary:
        if r["size"] == size and abs(float(r["density"]) - density) < 1e-9 and r["variant"] == variant:
            return r
    return None


def paper_ratio(experiment: str, size: int, density: float, metric: str) -> float | None:
    """Adaptive/traditional ratio of the paper's means for one configuration (None if not printed)."""
    a: pt.Table4Row | pt.Table5Row | None
    t: pt.Table4Row | pt.Table5Row | None
    if experiment == "table5" and size == 50:
        a, t = pt.table5_row(density, "adaptive"), pt.table5_row(density, "traditional")
    elif experiment == "table4" and abs(density - 0.10) < 1e-9:
        a, t = pt.table4_row(size, "adaptive"), pt.table4_row(size, "traditional")
    else:
        return None
    # the paper has one node count, and one unsafe count ("<= 1 grid unit": our unsafe_le1)
    metric = {"turn_nodes": "path_nodes", "unsafe_le1": "unsafe_nodes"}.get(metric, metric)
    if a is None or t is None or not hasattr(a, metric):
        return None
    am, tm = getattr(a, metric).mean, getattr(t, metric).mean
    return am / tm if tm else None


def ratios(
    summary: Sequence[Record],
    *,
    num: str = "adaptive",
    den: str = "traditional",
    metrics: Sequence[str] = ASTAR_METRICS,
) -> list[Record]:
    """Per (experiment, params, size, density): ``<m>`` = mean(num)/mean(den), ours; ``paper_<m>`` the paper's."""
    out = []
    cfgs = sorted({(r["experiment"], r.get("params") or "", r["size"], r["density"]) for r in summary})
    for exp, params, size, density in cfgs:
        sub = [r for r in summary if (r.get("params") or "") == params]
        a, t = _find(sub, size, density, num), _find(sub, size, density, den)
        if a is None or t is None:
            continue
        row: Record = {"experiment": exp, "params": params, "size": size, "density": density, "ratio": f"{num}/{den}"}
        for m in metrics:
            am, tm = a.get(f"{m}_mean"), t.get(f"{m}_mean")
            row[m] = am / tm if am is not None and tm not in (None, 0) else None
            if num == "adaptive" and den == "traditional":
                row[f"paper_{m}"] = paper_ratio(exp, size, density, m)
        out.append(row)
    return out


# ------------------------------------------------------------------------------------- claims
@dataclass(frozen=True)
class Claim:
    """A quantitative claim of the paper, as a band on the adaptive/traditional change of a metric.

    ``change_pct = 100 * (ratio - 1)``: negative = adaptive has less. The claim holds for one
    configuration when ``lo_pct <= change_pct <= hi_pct``.
    """

    key: str
    experiment: str
    """``table4`` or ``table5``: which sweep's ratios the claim is tested on."""
    text: str
    """The claim, in the paper's words."""
    source: str
    metric: str
    lo_pct: float
    hi_pct: float
    sizes: tuple[int, ...] = ()
    """Configurations it applies to (empty = all in the sweep)."""
    densities: tuple[float, ...] = ()

    def applies(self, size: int, density: float) -> bool:
        return (not self.sizes or size in self.sizes) and (
            not self.densities or any(abs(density - d) < 1e-9 for d in self.densities)
        )

    @property
    def band(self) -> str:
        return f"{self.lo_pct:+g}% .. {self.hi_pct:+g}%"


CLAIMS: tuple[Claim, ...] = (
    Claim("nodes_30pct_fewer", "table4", "about 30% fewer path nodes", "Abstract; Sec 4.1.1",
          "path_nodes", -40.0, -20.0),
    Claim("turn_nodes_30pct_fewer", "table4", "about 30% fewer path nodes, reading nodes as turning points",
          "Abstract; Sec 4.1.1 (alternative reading)", "turn_nodes", -40.0, -20.0),
    Claim("length_10pct_longer", "table4", "paths about 10% longer", "Abstract; Sec 4.1.1; Sec 4.1.3 ('10% ± 1')",
          "length_cells", 5.0, 15.0),
    Claim("unsafe_35_50pct_fewer", "table4", "35-50% fewer unsafe nodes", "Sec 4.1.1",
          "unsafe_le1", -55.0, -30.0),
    Claim("time_similar_30", "table4", "similar search time on 30x30", "Sec 4.1.1",
          "time_s", -10.0, 10.0, sizes=(30,)),
    Claim("time_10_20pct_less", "table4", "10-20% less search time on 50x50 to 200x200", "Sec 4.1.1",
          "time_s", -25.0, -5.0, sizes=(50, 100, 200)),
    Claim("time_20pct_less_200", "table4", "about 20% less computational time on 200x200", "Abstract",
          "time_s", -25.0, -15.0, sizes=(200,)),
    Claim("t5_length_same_low_density", "table5", "nearly the same length at 0% and 5% obstacles", "Sec 4.1.2",
          "length_cells", -3.0, 3.0, densities=(0.0, 0.05)),
    Claim("t5_length_longer_high_density", "table5", "noticeably longer paths at 10% obstacles or more", "Sec 4.1.2",
          "length_cells", 5.0, 25.0, densities=(0.10, 0.15, 0.20)),
    Claim("t5_fewer_nodes_all", "table5", "fewer nodes than traditional A* at every density", "Sec 4.1.2",
          "path_nodes", -100.0, -5.0),
    Claim("t5_fewer_turn_nodes_all", "table5", "fewer nodes at every density, reading nodes as turning points",
          "Sec 4.1.2 (alternative reading)", "turn_nodes", -100.0, -5.0),
    Claim("t5_unsafe_40pct_20", "table5", "unsafe nodes 40% ± 5 fewer at 20% obstacles", "Sec 4.1.3",
          "unsafe_le1", -45.0, -35.0, densities=(0.20,)),
)
"""The paper's quantitative claims about adaptive vs traditional A*, with our tolerance bands."""


@dataclass(frozen=True)
class ClaimResult:
    """A claim tested on one sweep: per-configuration changes, ours and the paper's, and verdicts."""

    claim: Claim
    configs: tuple[tuple[int, float], ...]
    ours_pct: tuple[float | None, ...]
    paper_pct: tuple[float | None, ...]
    verdict: str
    """``agrees`` (every configuration in the band), ``partly`` (some), ``disagrees`` (none),
    ``n/a`` (no configuration to test)."""
    paper_verdict: str
    """The same test applied to the paper's own table."""
    same_direction: bool
    """Whether our change has the paper's sign in every configuration."""


def _verdict(values: Sequence[float | None], lo: float, hi: float) -> str:
    vs = [v for v in values if v is not None]
    if not vs:
        return "n/a"
    inside = sum(lo <= v <= hi for v in vs)
    return "agrees" if inside == len(vs) else ("partly" if inside else "disagrees")


def evaluate_claims(ratio_rows: Sequence[Record], experiment: str, claims: Sequence[Claim] = CLAIMS) -> list[ClaimResult]:
    """Test each claim of ``experiment`` on our ratios and on the paper's (from :func:`ratios`)."""
    out = []
    for c in claims:
        if c.experiment != experiment:
            continue
        rows = [r for r in ratio_rows if c.applies(r["size"], float(r["density"]))]
        ours = tuple(None if r.get(c.metric) is None else 100.0 * (r[c.metric] - 1.0) for r in rows)
        paper = tuple(None if r.get(f"paper_{c.metric}") is None else 100.0 * (r[f"paper_{c.metric}"] - 1.0) for r in rows)
        same = all(
            o is None or p is None or (o == 0 and p == 0) or (o * p > 0) for o, p in zip(ours, paper)
        )
        out.append(
            ClaimResult(
                claim=c,
                configs=tuple((r["size"], float(r["density"])) for r in rows),
                ours_pct=ours,
                paper_pct=paper,
                verdict=_verdict(ours, c.lo_pct, c.hi_pct),
                paper_verdict=_verdict(paper, c.lo_pct, c.hi_pct),
                same_direction=same,
            )
        )
    return out


# ------------------------------------------------------------------------------ pipeline claims
@dataclass(frozen=True)
class PipelineClaim:
    """A qualitative claim of the paper about the pipeline stages, as a comparison of two means.

    Holds for one configuration when ``mean(lhs) OP rhs``, ``rhs`` being another (variant, metric)
    mean or a number. The paper gives no figures for these, so there is no paper column.
    """

    key: str
    text: str
    source: str
    lhs: tuple[str, str]
    op: str
    rhs: tuple[str, str] | float

    def describe(self) -> str:
        r = f"{self.rhs[1]}({self.rhs[0]})" if isinstance(self.rhs, tuple) else f"{self.rhs:g}"
        return f"{self.lhs[1]}({self.lhs[0]}) {self.op} {r}"


PIPELINE_CLAIMS: tuple[PipelineClaim, ...] = (
    PipelineClaim("q_fewer_unsafe", "Q-learning re-planning of unsafe segments improves safety (fewer unsafe nodes)",
                  "Sec 2.3.2; Sec 4.3; Sec 4.5 (3)", ("adaptive+q", "unsafe_after"), "<", ("adaptive", "unsafe_after")),
    PipelineClaim("q_fewer_threshold_nodes", "after the repair fewer nodes lie within the Sec 2.3.2 threshold (<= 2 cells)",
                  "Sec 2.3.2; Fig 12", ("adaptive+q", "seg_unsafe_after"), "<", ("adaptive+q", "seg_unsafe_before")),
    PipelineClaim("q_keeps_clearance", "the repair does not bring the path closer to obstacles",
                  "Sec 4.3 ('increasing clearance')", ("adaptive+q", "min_clearance_after_cells"), ">=",
                  ("adaptive", "min_clearance_after_cells")),
    PipelineClaim("bspline_smoother", "cubic B-spline smoothing reduces sharp turning angles",
                  "Sec 2.2; Sec 4.5 (4)", ("full", "curve_max_turn_deg"), "<", ("adaptive+q", "max_turn_deg")),
    PipelineClaim("dwa_avoids", "with DWA the robot avoids the moving and the unknown static obstacle (>= 90% of runs reach the goal)",
                  "Sec 4.4; Fig 13", ("full+dwa", "track_success"), ">=", 0.9),
    PipelineClaim("dwa_no_collision", "no collisions while tracking the fused path", "Sec 4.4",
                  ("full+dwa", "track_collisions"), "<=", 0.0),
    PipelineClaim("q_longer_tracked_path", "the fusion with Q-learning yields a longer driven path than adaptive A* + DWA "
                  "(runs that reached the goal)",
                  "Sec 4.4 (Fig 13b vs 13a)", ("full+dwa", "track_goal_distance_m"), ">", ("adaptive+dwa", "track_goal_distance_m")),
)
"""The paper's statements about the fused pipeline (Sec 4.3-4.5), as computed comparisons."""


@dataclass(frozen=True)
class PipelineClaimResult:
    claim: PipelineClaim
    configs: tuple[tuple[int, float], ...]
    lhs: tuple[float | None, ...]
    rhs: tuple[float | None, ...]
    holds: tuple[bool | None, ...]
    verdict: str


_OPS = {"<": lambda a, b: a < b, "<=": lambda a, b: a <= b, ">": lambda a, b: a > b, ">=": lambda a, b: a >= b}


def evaluate_pipeline_claims(summary: Sequence[Record], claims: Sequence[PipelineClaim] = PIPELINE_CLAIMS) -> list[PipelineClaimResult]:
    """Test each pipeline claim per (size, density) on the summary's means."""
    cfgs = sorted({(r["size"], float(r["density"])) for r in summary})
    out = []
    for c in claims:
        ls, rs, hs = [], [], []
        for size, d in cfgs:
            a = _find(summary, size, d, c.lhs[0])
            lv = None if a is None else a.get(f"{c.lhs[1]}_mean")
            if isinstance(c.rhs, tuple):
                b = _find(summary, size, d, c.rhs[0])
                rv = None if b is None else b.get(f"{c.rhs[1]}_mean")
            else:
                rv = float(c.rhs)
            ls.append(lv)
            rs.append(rv)
            hs.append(None if lv is None or rv is None else bool(_OPS[c.op](lv, rv)))
        known = [h for h in hs if h is not None]
        verdict = "n/a" if not known else ("agrees" if all(known) else ("partly" if any(known) else "disagrees"))
        out.append(PipelineClaimResult(c, tuple(cfgs), tuple(ls), tuple(rs), tuple(hs), verdict))
    return out


def fmt_pct(v: Any) -> str:
    """``+10.2%`` / ``-31.0%`` / ``n/a``."""
    return "n/a" if v is None else f"{v:+.1f}%"
