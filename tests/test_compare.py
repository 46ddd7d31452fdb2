"""The comparison view's logic (studio.anim.compare_runs): every entry runs through core on the same map,
and the side-by-side table holds the core's own metrics, the best per row and the differences
relative to the first column."""

from __future__ import annotations

import math

import numpy as np
import pytest

from spraypath.core.safety import PipelineParams, run_pipeline
from spraypath.studio.anim.compare_runs import CHOICES, comparison_table, run_comparison, run_entry, table_html
from spraypath.studio.session import default_endpoints
from tests._anim_maps import small_tunnel


@pytest.fixture(scope="module")
def setup():
    g = small_tunnel()
    s, t = default_endpoints(g)
    return g, s, t


@pytest.fixture(scope="module")
def cmp(setup):
    g, s, t = setup
    return run_comparison(g, s, t, ["traditional", "adaptive", "fixed16", "full"])


def _row(rows, key):
    return next(r for r in rows if r.key == key)


def test_every_entry_is_the_core_result_on_the_same_map(setup, cmp):
    g, s, t = setup
    assert [e.key for e in cmp.entries] == ["traditional", "adaptive", "fixed16", "full"]
    for e in cmp.entries:
        if e.key in ("traditional", "adaptive", "fixed16"):
            from spraypath.core.safety.profile import plan_with_profile

            ref = plan_with_profile(g, s, t, planner=e.key)  # the studio plans in the robot profile
            assert np.array_equal(e.result.path_cells, ref.path_cells)
            assert np.array_equal(e.path_m, ref.path_m) and e.smoothed_m is None
        else:
            ref = run_pipeline(g, s, t, params=PipelineParams(mode="full"))
            assert np.array_equal(e.result.final_path_cells, ref.final_path_cells)
            assert np.allclose(e.path_m, ref.smoothed_m) and e.smoothed_m is not None
        assert tuple(e.result.start) == tuple(s) and tuple(e.result.goal) == tuple(t)


def test_table_values_are_the_core_metrics(cmp):
    rows = comparison_table(cmp)
    getters = {
        "length_m": lambda m: m.length_m, "path_nodes": lambda m: m.path_nodes, "expanded": lambda m: m.expanded,
        "unsafe_nodes": lambda m: m.unsafe_nodes, "min_clearance_m": lambda m: m.min_clearance_m,
        "mean_turn_deg": lambda m: m.mean_turn_deg, "time_ms": lambda m: m.time_s * 1e3,
    }
    for key, get in getters.items():
        r = _row(rows, key)
        for e, v in zip(cmp.entries, r.values):
            want = float(get(e.metrics))
            assert v == pytest.approx(want) if math.isfinite(want) else v is None
    full = cmp.entries[3]
    assert _row(rows, "curve_length_m").values[3] == pytest.approx(full.result.stage("bspline").extra["length_m_curve"])
    assert _row(rows, "curve_clearance_m").values[3] == pytest.approx(full.result.smooth.min_clearance_m)
    assert _row(rows, "curve_length_m").values[0] is None
    assert not any(r.key.startswith("track") for r in rows)  # not tracked


def test_best_per_row_and_relative_difference(cmp):
    for r in comparison_table(cmp):
        vals = [v for v in r.values if v is not None]
        if len(vals) < 2:
            assert not any(r.best)
            continue
        best = min(vals) if r.better == "min" else max(vals)
        for v, b, txt in zip(r.values, r.best, r.texts):
            if v is not None and abs(v - best) < 1e-12:
                assert b, (r.key, r.values, r.best)
            if b:
                assert v is not None and (abs(v - best) < 1e-9 * max(1, abs(best)) or txt == r.texts[r.values.index(best)])
        ref = r.values[0]
        assert r.rel[0] == ""
        for v, d in zip(r.values[1:], r.rel[1:]):
            if v is None or ref is None:
                assert d == ""
            elif ref != 0:
                assert d == f"{100 * (v - ref) / abs(ref):+.1f}%"


def test_adaptive_expands_fewer_nodes_than_traditional(cmp):
    """The highlighted difference the paper is about (Table 4): adaptive A* expands far fewer nodes."""
    r = _row(comparison_table(cmp), "expanded")
    trad, adapt = r.values[0], r.values[1]
    assert adapt < trad and r.best[1] and not r.best[0]
    assert r.rel[1].startswith("-")


def test_html_has_one_column_per_entry_with_its_colour(cmp):
    h = table_html(cmp)
    for e in cmp.entries:
        assert e.label.replace("&", "&amp;") in h
    assert h.count("<tr>") == len(comparison_table(cmp))
    assert "rgb(40,110,255)" in h and "rgb(255,140,0)" in h  # the legend swatches
    assert "font-weight:700" in h


def test_tracking_rows_come_from_the_track_results(setup):
    g, s, t = setup
    c = run_comparison(g, s, t, ["adaptive", "full"], track=True, seed=0)
    rows = comparison_table(c)
    succ = _row(rows, "tracking_success")
    for e, v, txt in zip(c.entries, succ.values, succ.texts):
        assert e.tracking is not None
        assert v == (1.0 if e.tracking.metrics.success else 0.0)
        assert txt == ("yes" if e.tracking.metrics.success else f"no: {e.tracking.metrics.reason}")
        # tracked along its own path
        assert np.allclose(e.tracking.trajectory[0, 1:3], e.path_m[0])
    ttg = _row(rows, "time_to_goal_s")
    for e, v in zip(c.entries, ttg.values):
        m = e.tracking.metrics
        assert v == (pytest.approx(m.time_to_goal_s) if m.success else None)
    assert c.scenario_notes  # one shared Sec 4.4 world, described


def test_progress_and_cancel_hooks(setup):
    g, s, t = setup
    seen = []
    run_comparison(g, s, t, ["traditional", "adaptive"], progress=lambda f, m: seen.append((f, m)))
    assert seen[0][0] == 0.0 and seen[-1] == (1.0, "Done") and all(0 <= f <= 1 for f, _ in seen)

    class Stop(Exception):
        pass

    calls = []

    def check():
        calls.append(1)
        if len(calls) > 1:
            raise Stop

    with pytest.raises(Stop):
        run_comparison(g, s, t, ["traditional", "adaptive", "full"], check=check)


def test_bad_requests_raise_value_error(setup):
    g, s, t = setup
    with pytest.raises(ValueError, match="at least two"):
        run_comparison(g, s, t, ["adaptive", "adaptive"])
    with pytest.raises(ValueError, match="unknown comparison entry"):
        run_entry(g, s, t, "nope")
    blocked = next((x, y) for y in range(g.height) for x in range(g.width) if g.occupancy[y, x])
    with pytest.raises(ValueError):
        run_comparison(g, blocked, t, ["traditional", "adaptive"])


def test_choices_cover_planners_and_pipeline_modes():
    from spraypath.core.planners import PLANNERS
    from spraypath.core.safety.pipeline import parse_mode

    for k in CHOICES:
        assert k in PLANNERS or parse_mode(k)
    assert set(PLANNERS) <= set(CHOICES)
