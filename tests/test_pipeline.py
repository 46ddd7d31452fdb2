"""The fused pipeline (Fig 1): every mode, every benchmark map, the JSON form, the CLI."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy import ndimage

from spraypath.core import GridMap, MapFormatError, load_map, random_map
from spraypath.core.planners import plan
from spraypath.core.planners.neighbourhoods import is_legal_move
from spraypath.core.safety.pipeline import parse_mode
from spraypath.core.safety import MODES, QLearningParams
from spraypath.core.safety import PipelineParams as _PipelineParams
from spraypath.core.safety import run_pipeline as _run_pipeline
from spraypath.core.safety.profile import SafetyParams

# These tests check the paper's pipeline (Sec 2.3.2, Eq 8-15) as the paper defines it, on the
# paper's grids and the MovingAI maps (1 m cells): the ``paper`` safety profile. The ``robot``
# profile (the default) is tested in tests/test_robot_safety.py.
PAPER = SafetyParams(profile="paper")


def PipelineParams(**kw):  # noqa: N802 - the paper-profile PipelineParams of this module
    kw.setdefault("safety", PAPER)
    return _PipelineParams(**kw)


def run_pipeline(g, s, t, *, params=None):
    return _run_pipeline(g, s, t, params=params if params is not None else PipelineParams())



SHARED = Path(__file__).resolve().parent.parent.parent / "shared" / "benchmarks"
BENCH_MAPS = sorted(SHARED.glob("movingai/*.map")) + sorted(SHARED.glob("ros_maps/*.yaml"))


def far_apart_free_cells(grid: GridMap) -> tuple[tuple[int, int], tuple[int, int]]:
    """Two far-apart cells of the largest 4-connected free region (double sweep from its centroid)."""
    lab, _ = ndimage.label(grid.known_free)
    big = int(np.argmax(np.bincount(lab.ravel())[1:]) + 1)
    ys, xs = np.nonzero(lab == big)
    a = int(np.argmax(np.hypot(xs - xs.mean(), ys - ys.mean())))
    b = int(np.argmax(np.hypot(xs - xs[a], ys - ys[a])))
    return (int(xs[a]), int(ys[a])), (int(xs[b]), int(ys[b]))


def _clear(g: GridMap, cells: np.ndarray) -> np.ndarray:
    return g.clearance_cells[cells[:, 1], cells[:, 0]]


def legal_steps(g: GridMap, cells) -> np.ndarray:
    """Per step of a cell path: one king move that the planners' rule allows (no corner cutting)."""
    p = np.asarray(cells, np.int64).reshape(-1, 2)
    return np.array([max(abs(b[0] - a[0]), abs(b[1] - a[1])) == 1 and is_legal_move(g, a, b)
                     for a, b in zip(p[:-1].tolist(), p[1:].tolist())], bool)


def check_result(g: GridMap, r) -> None:
    """What every successful run must satisfy, whatever the map."""
    assert r.success and r.reason == ""
    a_star = r.plan.path_cells
    final = r.final_path_cells
    assert tuple(final[0]) == r.start and tuple(final[-1]) == r.goal
    assert not g.occupancy[final[:, 1], final[:, 0]].any()
    assert np.allclose(r.final_path_m, g.cell_to_grid_m(final))
    old_steps = {(tuple(a), tuple(b)) for a, b in zip(a_star[:-1].tolist(), a_star[1:].tolist())}
    ok = legal_steps(g, final)
    assert all(ok[i] or (tuple(a), tuple(b)) in old_steps for i, (a, b) in enumerate(zip(final[:-1].tolist(), final[1:].tolist())))
    assert _clear(g, final).min() >= _clear(g, a_star).min() - 1e-12  # never loses clearance
    if r.smooth is not None:
        sm = r.smooth
        slack = 0.5 * r.params.bspline.check_step_cells * g.resolution
        assert sm.min_clearance_m >= min(sm.bound_m, sm.polyline_min_clearance_m) - slack
        assert np.allclose(sm.points_m[0], g.cell_to_grid_m(r.start)) and np.allclose(sm.points_m[-1], g.cell_to_grid_m(r.goal))
    d = json.loads(json.dumps(r.to_dict()))  # plain JSON
    assert d["planner"] == "pipeline" and d["cells"] == final.tolist()
    assert [s["name"] for s in d["stages"]] == [s.name for s in r.stages]


@pytest.mark.parametrize("path", BENCH_MAPS, ids=[p.name for p in BENCH_MAPS])
def test_full_pipeline_on_every_benchmark_map(path):
    try:
        g = load_map(path)
    except MapFormatError:
        assert path.name == "invalid_image.yaml"  # the one deliberately bad input
        return
    start, goal = far_apart_free_cells(g)
    r = run_pipeline(g, start, goal)
    check_result(g, r)
    assert [s.name for s in r.stages] == ["astar", "segments", "qlearning", "bspline"]
    for rep in r.repair.repairs:
        assert rep.accepted or rep.reason


@pytest.fixture(scope="module")
def paper_200():
    g = random_map(200, 0.1, seed=1)
    return g, (3, 3), (195, 195)


@pytest.mark.parametrize("mode", MODES)
def test_every_mode_runs_its_stages(paper_200, mode):
    g, s, t = paper_200
    r = run_pipeline(g, s, t, params=PipelineParams(mode=mode))
    check_result(g, r)
    planner, rep, smooth = parse_mode(mode)
    names = [x.name for x in r.stages]
    assert names == ["astar", "segments"] + (["qlearning"] if rep else []) + (["bspline"] if smooth else [])
    assert r.plan.planner == planner
    ref = plan(g, s, t, planner=planner)
    assert np.array_equal(r.plan.path_cells, ref.path_cells)
    assert (r.repair is not None) == rep and (r.smooth is not None) == smooth
    assert (r.smoothed_m is not None) == smooth
    if not rep:
        assert np.array_equal(r.final_path_cells, r.plan.path_cells)
    assert r.stage("astar").metrics.unsafe_nodes == r.plan.metrics.unsafe_nodes
    assert r.stage("segments").extra["n_segments"] == len(r.segments)
    d = r.to_dict()
    assert set(d["metrics"]) == set(ref.to_dict()["metrics"])
    assert (d["smoothed_m"] is None) == (not smooth)
    assert d["metrics"]["expanded"] == ref.metrics.expanded


def test_full_mode_leaves_no_unsafe_node_on_the_default_map():
    # The bundled default map: the single repair pass left 3 nodes beside a wall (and a curve at
    # 0.14 m); the repair rounds take every node above the Sec 2.3.2 threshold.
    g = load_map("tunnel:7")
    one = run_pipeline(g, g.meta["start"], g.meta["goal"], params=PipelineParams(qlearning=QLearningParams(repair_rounds=1)))
    r = run_pipeline(g, g.meta["start"], g.meta["goal"])
    assert one.stage("qlearning").extra["segment_unsafe_nodes_after"] > 0
    q = r.stage("qlearning").extra
    assert q["segment_unsafe_nodes_after"] == 0 and q["segments_after"] == 0 and q["rounds"] >= 2
    assert r.metrics.unsafe_nodes == 0 < r.plan.metrics.unsafe_nodes
    assert r.metrics.min_clearance_cells > 2.0 >= one.metrics.min_clearance_cells
    assert r.smooth.min_clearance_m > one.smooth.min_clearance_m
    assert legal_steps(g, r.final_path_cells).all()
    assert {rp["round"] for rp in r.to_dict()["repairs"]} == set(range(q["rounds"]))


def test_full_mode_improves_safety_on_the_paper_map(paper_200):
    g, s, t = paper_200
    full = run_pipeline(g, s, t)
    q = full.stage("qlearning")
    assert q.extra["n_accepted"] >= 1
    assert q.extra["segment_unsafe_nodes_after"] < full.stage("segments").extra["segment_unsafe_nodes"]
    assert full.metrics.unsafe_nodes < full.plan.metrics.unsafe_nodes
    assert full.metrics.time_s >= sum(x.time_s for x in full.stages) - 1e-6
    b = full.stage("bspline").extra
    assert b["max_heading_change_deg"] <= full.stage("qlearning").metrics.max_turn_deg + 1e-6
    assert math.isfinite(b["max_curvature_1pm"])


def test_same_params_same_result(paper_200):
    g, s, t = paper_200
    p = PipelineParams(qlearning=QLearningParams(seed=3))
    a, b = run_pipeline(g, s, t, params=p), run_pipeline(g, s, t, params=p)
    assert np.array_equal(a.final_path_cells, b.final_path_cells)
    assert np.array_equal(a.smoothed_m, b.smoothed_m)


def test_no_path_is_a_failed_result():
    occ = np.zeros((20, 20), bool)
    occ[:, 10] = True
    g = GridMap(occ)
    r = run_pipeline(g, (2, 2), (17, 17))
    assert not r.success and r.reason
    assert r.final_path_cells.shape == (0, 2) and r.repair is None and r.smooth is None
    d = json.loads(json.dumps(r.to_dict()))
    assert d["success"] is False and d["cells"] == [] and d["smoothed_m"] is None


def test_bad_start_raises():
    g = random_map(30, 0.1, seed=1)
    blocked = tuple(int(v) for v in np.argwhere(g.occupancy)[0][::-1])
    with pytest.raises(ValueError):
        run_pipeline(g, blocked, (28, 28))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"mode": "astar+q"}, "mode"),
        ({"mode": "adaptive+q+q"}, "mode"),
        ({"mode": 3}, "mode"),
        ({"segment_threshold_cells": math.nan}, "segment_threshold_cells"),
        ({"segment_threshold_cells": -1.0}, "segment_threshold_cells"),
        ({"qlearning": {"alpha": 0.1}}, "qlearning"),
        ({"bspline": None}, "bspline"),
    ],
)
def test_bad_pipeline_params_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        PipelineParams(**kwargs)


def test_mode_grammar():
    assert parse_mode("full") == ("adaptive", True, True)
    assert parse_mode("traditional+bspline") == ("traditional", False, True)
    assert parse_mode("traditional+q+bspline") == ("traditional", True, True)
    assert PipelineParams(mode="adaptive+q").repair and not PipelineParams(mode="adaptive+q").smooth


def test_cli_plan_with_pipeline_writes_stages_and_curve(tmp_path):
    from spraypath.studio.cli import main

    out = tmp_path / "p.json"
    rc = main(["plan", "random:60:0.1:2", "--start", "3,3", "--goal", "55,55", "--planner", "pipeline", "--out", str(out),
               "--safety", "paper"])
    assert rc == 0
    d = json.loads(out.read_text())
    assert d["planner"] == "pipeline" and d["success"]
    assert [s["name"] for s in d["stages"]] == ["astar", "segments", "qlearning", "bspline"]
    assert len(d["smoothed_m"]) > 2 and len(d["smoothed_m"][0]) == 2
    ref = plan(load_map("random:60:0.1:2"), (3, 3), (55, 55), planner="adaptive").to_dict()
    assert set(d["metrics"]) == set(ref["metrics"])
