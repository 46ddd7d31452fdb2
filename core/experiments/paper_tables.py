"""The paper's Table 4 and Table 5 as data, with their source, and the paper's own consistency checks.

Source: *Adaptive A*-Q-Learning-DWA Fusion with Dynamic Heuristic Adjustment for Safe Path Planning
in Spraying Robots*, Section 3.2.1 ("Simulation Experiments with Different Map Sizes", Table 4) and
Section 3.2.1.1 ("... Different Obstacle Rates", Table 5); the claims are from the abstract and
Sections 4.1.1-4.1.3. Every value is printed in the paper as ``mean ± std``; it is stored here as a
:class:`Stat`. Values were transcribed from ``../shared/paper/*.txt`` and checked against it twice
(``tests/test_experiments.py`` re-parses the text and compares every cell).

:func:`paper_consistency` recomputes what the paper derives from its own means (ratios, the
percentages quoted in Sec 4.1) and flags where the printed figures do not follow from the table,
so the report can name them as the paper's inconsistencies rather than as our disagreements.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = [
    "Stat",
    "Table4Row",
    "Table5Row",
    "TABLE4",
    "TABLE5",
    "TABLE4_SOURCE",
    "TABLE5_SOURCE",
    "PAPER_START_GOAL",
    "PaperCheck",
    "paper_consistency",
]

TABLE4_SOURCE = "Sec 3.2.1, Table 4 (\"Experimental data of traditional and adaptive A* algorithm\")"
TABLE5_SOURCE = "Sec 3.2.1.1, Table 5 (\"Comparison of result parameters at different obstacle rates\")"

PAPER_START_GOAL: dict[int, tuple[tuple[int, int], tuple[int, int]]] = {
    30: ((3, 3), (28, 28)),
    50: ((3, 3), (48, 45)),
    100: ((3, 3), (95, 95)),
    200: ((3, 3), (195, 195)),
}
"""Start and goal as printed in Sec 3.2.1 (MATLAB coordinates; ``core.generators.paper_start_goal``
decides how they map onto our 0-based cells)."""


@dataclass(frozen=True)
class Stat:
    """A ``mean ± std`` cell of a paper table (``std`` 0 where the paper prints a bare number)."""

    mean: float
    std: float = 0.0

    def __str__(self) -> str:
        return f"{self.mean:g} ± {self.std:g}" if self.std else f"{self.mean:g}"


@dataclass(frozen=True)
class Table4Row:
    """One line of Table 4: a map size and an algorithm, 10 maps at 10% obstacles (rng(1)-rng(10))."""

    size: int
    """Map side [cells] (square maps)."""
    planner: str
    """``traditional`` or ``adaptive``."""
    time_s: Stat
    """Search time [s], MATLAB 2024b on an Intel i5-8300H."""
    length_cells: Stat
    """Path length [grid units]."""
    path_nodes: Stat
    """Number of path nodes."""
    unsafe_nodes: Stat
    """Unsafe nodes (Sec 3.2.1: nodes within <= 1 grid unit of the nearest obstacle)."""


@dataclass(frozen=True)
class Table5Row:
    """One line of Table 5: the 50x50 map, (3,3)->(48,45), at one obstacle rate."""

    density: float
    """Obstacle rate (fraction, 0.10 = 10%)."""
    planner: str
    """``traditional`` or ``adaptive``."""
    length_cells: Stat
    """Path length [grid units]."""
    path_nodes: Stat
    """Number of nodes."""
    unsafe_nodes: Stat
    """Unsafe nodes."""
    length_ratio: Stat | None = None
    """The printed "Length Ratio" (on the traditional row only; the table merges the two rows)."""
    node_ratio: Stat | None = None
    """The printed "Node Ratio" (on the traditional row only)."""


S = Stat
TABLE4: tuple[Table4Row, ...] = (
    Table4Row(30, "traditional", S(0.43, 0.05), S(36.284, 1.2), S(30, 2), S(15, 1)),
    Table4Row(30, "adaptive", S(0.45, 0.05), S(42.614, 1.5), S(22, 1), S(4, 1)),
    Table4Row(50, "traditional", S(1.36, 0.10), S(61.983, 1.8), S(47, 3), S(16, 2)),
    Table4Row(50, "adaptive", S(1.29, 0.10), S(68.242, 2.0), S(33, 2), S(9, 2)),
    Table4Row(100, "traditional", S(4.61, 0.52), S(131.450, 2.5), S(97, 4), S(31, 2)),
    Table4Row(100, "adaptive", S(4.26, 0.50), S(145.249, 2.8), S(65, 3), S(16, 2)),
    Table4Row(200, "traditional", S(15.29, 1.30), S(274.63, 4.5), S(200, 6), S(70, 2)),
    Table4Row(200, "adaptive", S(12.51, 1.10), S(305.45, 5.0), S(134, 4), S(39, 2)),
)
"""Table 4, row by row, as printed."""

TABLE5: tuple[Table5Row, ...] = (
    Table5Row(0.00, "traditional", S(61.55, 1.5), S(45, 2), S(0), S(1.033, 0.05), S(1.956, 0.1)),
    Table5Row(0.00, "adaptive", S(59.56, 1.3), S(23, 1), S(0)),
    Table5Row(0.05, "traditional", S(61.98, 1.5), S(45, 2), S(10, 1), S(0.988, 0.05), S(1.60, 0.1)),
    Table5Row(0.05, "adaptive", S(62.72, 1.4), S(28, 1), S(6, 1)),
    Table5Row(0.10, "traditional", S(61.98, 1.6), S(47, 2), S(16, 2), S(0.908, 0.05), S(1.42, 0.1)),
    Table5Row(0.10, "adaptive", S(68.24, 1.7), S(33, 2), S(9, 2)),
    Table5Row(0.15, "traditional", S(62.36, 1.6), S(48, 3), S(20, 2), S(0.871, 0.05), S(1.37, 0.1)),
    Table5Row(0.15, "adaptive", S(71.58, 1.7), S(35, 2), S(13, 2)),
    Table5Row(0.20, "traditional", S(63.54, 1.5), S(48, 3), S(26, 2), S(0.842, 0.05), S(1.26, 0.1)),
    Table5Row(0.20, "adaptive", S(75.46, 1.8), S(38, 2), S(16, 2)),
)
"""Table 5, row by row, as printed."""
del S


def table4_row(size: int, planner: str) -> Table4Row | None:
    """The Table 4 row for ``size`` and ``planner`` (None when the paper has no such row)."""
    return next((r for r in TABLE4 if r.size == size and r.planner == planner), None)


def table5_row(density: float, planner: str) -> Table5Row | None:
    """The Table 5 row for ``density`` (fraction) and ``planner`` (None when absent)."""
    return next((r for r in TABLE5 if abs(r.density - density) < 1e-9 and r.planner == planner), None)


@dataclass(frozen=True)
class PaperCheck:
    """One statement the paper makes about its own numbers, recomputed from its tables."""

    name: str
    """Short identifier."""
    source: str
    """Where the paper says it."""
    printed: str
    """What the paper prints or claims."""
    recomputed: str
    """What its own table gives."""
    consistent: bool
    """Whether the two agree (within the stated tolerance)."""


def _less(pct: float) -> str:
    """``12.3% less`` or ``4.7% more`` for a reduction in percent."""
    return f"{pct:.1f}% less" if pct >= 0 else f"{-pct:.1f}% more"


def _octile(dx: int, dy: int) -> float:
    """Shortest 8-connected path length between cells ``dx``, ``dy`` apart on an empty grid."""
    dx, dy = abs(dx), abs(dy)
    return max(dx, dy) - min(dx, dy) + math.sqrt(2.0) * min(dx, dy)


def paper_consistency() -> list[PaperCheck]:
    """Recompute the paper's derived figures from its own Tables 4-5 and flag what does not follow.

    Checks (each a :class:`PaperCheck`): Table 5's printed ratios against the ratios of its means
    in both directions; Sec 4.1.1's "about 30% fewer nodes", "about 10% longer", "10-20% less search
    time for 50x50 to 200x200", "35-50% fewer unsafe nodes"; Sec 4.1.3's "10% ± 1 length growth on
    30x30 to 200x200", "45 -> 23 nodes at 5%", "50% ± 5 fewer unsafe nodes on 200x200", "40% ± 5 on
    50x50 at 20%"; lengths against geometric lower bounds (8-connected optimum, straight line);
    Table 4's 50x50 row against Table 5's 10% row (the same experiment); and the mean step
    length / (nodes - 1) against the longest move of each planner (sqrt 2, sqrt 5).
    """
    checks: list[PaperCheck] = []
    t4 = {(r.size, r.planner): r for r in TABLE4}
    t5 = {(round(r.density, 2), r.planner): r for r in TABLE5}

    # Table 5 ratios: traditional/adaptive or adaptive/traditional?
    for d in (0.0, 0.05, 0.10, 0.15, 0.20):
        tr, ad = t5[(d, "traditional")], t5[(d, "adaptive")]
        assert tr.length_ratio is not None and tr.node_ratio is not None
        for what, printed, a, t in (
            ("length", tr.length_ratio.mean, ad.length_cells.mean, tr.length_cells.mean),
            ("node", tr.node_ratio.mean, ad.path_nodes.mean, tr.path_nodes.mean),
        ):
            ad_tr, tr_ad = a / t, t / a
            checks.append(
                PaperCheck(
                    name=f"table5_{what}_ratio_{int(d * 100)}pct",
                    source="Sec 3.1 ('path length ratios (improved vs. traditional)'), Table 5",
                    printed=f"{what} ratio {printed:g} (said to be improved/traditional)",
                    recomputed=f"adaptive/traditional = {ad_tr:.3f}, traditional/adaptive = {tr_ad:.3f}",
                    consistent=abs(ad_tr - printed) <= 0.01,
                )
            )

    def pct_less(a: float, t: float) -> float:
        return 100.0 * (1.0 - a / t)

    sizes = (30, 50, 100, 200)
    node_red = {s: pct_less(t4[(s, "adaptive")].path_nodes.mean, t4[(s, "traditional")].path_nodes.mean) for s in sizes}
    checks.append(
        PaperCheck(
            "table4_nodes_about_30pct_fewer",
            "Abstract, Sec 4.1.1",
            "about 30% fewer nodes",
            ", ".join(f"{s}: {v:.1f}%" for s, v in node_red.items()),
            all(20.0 <= v <= 40.0 for v in node_red.values()),
        )
    )
    growth = {s: -pct_less(t4[(s, "adaptive")].length_cells.mean, t4[(s, "traditional")].length_cells.mean) for s in sizes}
    checks.append(
        PaperCheck(
            "table4_length_about_10pct_longer",
            "Abstract, Sec 4.1.1",
            "paths about 10% longer",
            ", ".join(f"{s}: +{v:.1f}%" for s, v in growth.items()),
            all(5.0 <= v <= 15.0 for v in growth.values()),
        )
    )
    checks.append(
        PaperCheck(
            "table4_length_growth_10pct_pm1",
            "Sec 4.1.3",
            "length growth stable at 10% ± 1 on 30x30 to 200x200 at 10%",
            ", ".join(f"{s}: +{v:.1f}%" for s, v in growth.items()),
            all(9.0 <= v <= 11.0 for v in growth.values()),
        )
    )
    t_red = {s: pct_less(t4[(s, "adaptive")].time_s.mean, t4[(s, "traditional")].time_s.mean) for s in sizes}
    checks.append(
        PaperCheck(
            "table4_time_10_20pct_less",
            "Sec 4.1.1",
            "similar time on 30x30; 10-20% less search time on 50x50 to 200x200",
            ", ".join(f"{s}: {_less(v)}" for s, v in t_red.items()),
            abs(t_red[30]) <= 10.0 and all(10.0 <= t_red[s] <= 20.0 for s in (50, 100, 200)),
        )
    )
    checks.append(
        PaperCheck(
            "abstract_time_20pct_200",
            "Abstract",
            "about 20% less computational time on 200x200",
            f"200: {_less(t_red[200])}",
            15.0 <= t_red[200] <= 25.0,
        )
    )
    u_red = {s: pct_less(t4[(s, "adaptive")].unsafe_nodes.mean, t4[(s, "traditional")].unsafe_nodes.mean) for s in sizes}
    checks.append(
        PaperCheck(
            "table4_unsafe_35_50pct_fewer",
            "Sec 4.1.1",
            "35-50% fewer unsafe nodes",
            ", ".join(f"{s}: {v:.1f}%" for s, v in u_red.items()),
            all(35.0 <= v <= 50.0 for v in u_red.values()),
        )
    )
    checks.append(
        PaperCheck(
            "sec413_unsafe_200_50pct_pm5",
            "Sec 4.1.3",
            "200x200 at 10%: unsafe nodes reduced by 50% ± 5",
            f"{u_red[200]:.1f}%",
            45.0 <= u_red[200] <= 55.0,
        )
    )
    u20 = pct_less(t5[(0.2, "adaptive")].unsafe_nodes.mean, t5[(0.2, "traditional")].unsafe_nodes.mean)
    checks.append(
        PaperCheck(
            "sec413_unsafe_50x50_20pct_40pm5",
            "Sec 4.1.3",
            "50x50 at 20%: unsafe nodes decrease by 40% ± 5",
            f"{u20:.1f}%",
            35.0 <= u20 <= 45.0,
        )
    )
    checks.append(
        PaperCheck(
            "sec413_45_to_23_nodes_at_5pct",
            "Sec 4.1.3",
            "at 5% density traditional 45 nodes, adaptive 23 (Table 5), '70% of invalid searches' removed",
            f"Table 5 at 5%: {t5[(0.05, 'traditional')].path_nodes.mean:g} -> {t5[(0.05, 'adaptive')].path_nodes.mean:g}; "
            f"23 is the 0% row; 45 -> 23 is {pct_less(23, 45):.0f}% fewer",
            t5[(0.05, "adaptive")].path_nodes.mean == 23 and abs(pct_less(23, 45) - 70) <= 5,
        )
    )
    # Geometric lower bounds on the 50x50 map, (3,3)->(48,45).
    straight = math.hypot(45, 42)
    octile = _octile(45, 42)
    for label, value, in (
        ("Table 5 0% traditional", t5[(0.0, "traditional")].length_cells.mean),
        ("Table 5 5% traditional", t5[(0.05, "traditional")].length_cells.mean),
        ("Table 5 10% traditional", t5[(0.10, "traditional")].length_cells.mean),
        ("Table 4 50x50 traditional", t4[(50, "traditional")].length_cells.mean),
    ):
        checks.append(
            PaperCheck(
                "lower_bound_" + label.lower().replace("table ", "table").replace(" ", "_").replace("%", "pct"),
                label,
                f"8-connected A* length {value:g}",
                f"shortest 8-connected path on an EMPTY 50x50 map is {octile:.3f}",
                value >= octile - 1e-6,
            )
        )
    checks.append(
        PaperCheck(
            "lower_bound_table5_0pct_adaptive",
            "Table 5 0% adaptive",
            f"length {t5[(0.0, 'adaptive')].length_cells.mean:g}",
            f"straight-line distance (3,3)->(48,45) is {straight:.3f}",
            t5[(0.0, "adaptive")].length_cells.mean >= straight - 1e-6,
        )
    )
    for s, (st, gl) in PAPER_START_GOAL.items():
        v = t4[(s, "traditional")].length_cells.mean
        if s == 50:
            continue  # checked above
        ob = _octile(gl[0] - st[0], gl[1] - st[1])
        checks.append(
            PaperCheck(
                f"lower_bound_table4_{s}_traditional",
                f"Table 4 {s}x{s} traditional",
                f"length {v:g}",
                f"8-connected optimum on an empty map is {ob:.3f}",
                v >= ob - 1e-6,
            )
        )
    # Table 4 50x50 and Table 5 10% are the same configuration.
    tr4, tr5 = t4[(50, "traditional")], t5[(0.1, "traditional")]
    ad4, ad5 = t4[(50, "adaptive")], t5[(0.1, "adaptive")]
    same_means = (
        abs(tr4.length_cells.mean - tr5.length_cells.mean) < 0.01
        and abs(ad4.length_cells.mean - ad5.length_cells.mean) < 0.01
        and tr4.path_nodes.mean == tr5.path_nodes.mean
        and ad4.path_nodes.mean == ad5.path_nodes.mean
    )
    same_stds = (tr4.length_cells.std, ad4.length_cells.std, tr4.path_nodes.std) == (
        tr5.length_cells.std,
        ad5.length_cells.std,
        tr5.path_nodes.std,
    )
    checks.append(
        PaperCheck(
            "table4_50_equals_table5_10pct",
            "Table 4 (50x50) vs Table 5 (10%)",
            "the same configuration reported twice",
            f"means {'equal' if same_means else 'differ'}; stds "
            f"{'equal' if same_stds else f'differ (length {tr4.length_cells.std:g}/{tr5.length_cells.std:g}, {ad4.length_cells.std:g}/{ad5.length_cells.std:g}; nodes {tr4.path_nodes.std:g}/{tr5.path_nodes.std:g})'}",
            same_means and same_stds,
        )
    )
    # If "path nodes" are the waypoints of a grid path, length / (nodes - 1) is the mean step, at most
    # sqrt(2) for 8-connected traditional A* and sqrt(5) (a knight move) for the 16-connected adaptive A*.
    rows: list[tuple[str, Table4Row | Table5Row]] = [(f"Table 4 {r.size}x{r.size} {r.planner}", r) for r in TABLE4]
    rows += [(f"Table 5 {r.density:.0%} {r.planner}", r) for r in TABLE5]
    for label, r in rows:
        limit = math.sqrt(2.0) if r.planner == "traditional" else math.sqrt(5.0)
        step = r.length_cells.mean / (r.path_nodes.mean - 1.0)
        checks.append(
            PaperCheck(
                "mean_step_" + label.lower().replace("table ", "table").replace(" ", "_").replace("%", "pct"),
                label,
                f"length {r.length_cells.mean:g} over {r.path_nodes.mean:g} path nodes",
                f"mean step {step:.3f} cells; a {'8' if r.planner == 'traditional' else '16'}-connected step is "
                f"at most {limit:.3f}" + (", so these 'nodes' cannot all be waypoints" if step > limit + 1e-9 else ""),
                step <= limit + 1e-9,
            )
        )
    share = {s: 100.0 * t4[(s, "traditional")].unsafe_nodes.mean / t4[(s, "traditional")].path_nodes.mean for s in sizes}
    checks.append(
        PaperCheck(
            "intro_65pct_nodes_within_one_cell",
            "Sec 1.2",
            "traditional A*: 65% of nodes within one grid unit of obstacles",
            "Table 4 unsafe/path nodes: " + ", ".join(f"{s}: {v:.0f}%" for s, v in share.items()),
            all(55.0 <= v <= 75.0 for v in share.values()),
        )
    )
    return checks
