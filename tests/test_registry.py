"""The one planner registry (core.planners.registry) and the one output-path name on every result."""

from __future__ import annotations

import numpy as np
import pytest

from spraypath.core.grid import GridMap
from spraypath.core.planners import PLANNERS, plan, planner_entry, planner_names, planner_registry
from spraypath.core.safety import PipelineParams, run_pipeline


S, G = (8, 15), (32, 15)


def _grid():
    occ = np.zeros((30, 40), bool)
    occ[12:, 20] = True  # a wall from the top edge; the robot (0.4 m) passes through the 1.2 m gap below it
    return GridMap(occ, resolution=0.1)


def test_registry_lists_every_planner_once_with_its_params_class():
    names = planner_names()
    assert len(set(names)) == len(names)
    assert names[0] == "pipeline" and set(names) == set(PLANNERS) | {"pipeline"}
    for e in planner_registry():
        assert e.label and e.label != e.name
        assert e.params_cls() is not None  # every params class builds with its defaults
        assert (e.name == "pipeline") == e.is_pipeline
    assert planner_entry("pipeline").params_cls is PipelineParams
    with pytest.raises(ValueError, match="unknown planner 'dijkstra'.*pipeline"):
        planner_entry("dijkstra")


@pytest.mark.parametrize("name", planner_names())
def test_each_entry_runs_with_its_defaults_and_names_its_output_path_m(name):
    g = _grid()
    e = planner_entry(name)
    r = e.run(g, S, G, params=e.params_cls())
    assert r.success
    p = np.asarray(r.path_m)
    assert p.ndim == 2 and p.shape[1] == 2 and len(p) >= 2
    # the output path joins start and goal cell centres
    assert np.allclose(p[0], g.cell_to_grid_m(S)) and np.allclose(p[-1], g.cell_to_grid_m(G), atol=1e-6)
    assert np.array_equal(r.path_cells[0], list(S)) and np.array_equal(r.path_cells[-1], list(G))


def test_plan_with_params_none_uses_the_entry_defaults():
    g = _grid()
    for name in PLANNERS:
        a, b = plan(g, S, G, planner=name), plan(g, S, G, planner=name,
                                                           params=planner_entry(name).params_cls())
        assert np.array_equal(a.path_cells, b.path_cells)


def test_pipeline_path_m_is_the_smoothed_curve_or_the_final_cells():
    g = _grid()
    full = run_pipeline(g, S, G, params=PipelineParams(mode="full"))
    assert full.path_m is full.smoothed_m and full.smooth.path_m is full.smooth.points_m
    bare = run_pipeline(g, S, G, params=PipelineParams(mode="adaptive"))
    assert bare.smoothed_m is None and np.array_equal(bare.path_m, bare.final_path_m)
    assert np.array_equal(bare.path_cells, bare.final_path_cells)


def test_the_pipeline_registers_itself_and_a_planner_of_a_higher_layer_can_be_added(monkeypatch):
    """core.planners does not import core.safety: the pipeline module registers its entry."""
    from spraypath.core.planners import registry
    from spraypath.core.safety import pipeline

    assert planner_registry()[0].run is pipeline.run_pipeline
    monkeypatch.setattr(registry, "_REGISTERED", list(registry._REGISTERED))
    extra = registry.PlannerEntry("demo", "Demo planner", run_pipeline, PipelineParams, is_pipeline=True)
    registry.register_planner(extra)
    assert planner_names()[:2] == ("pipeline", "demo") and planner_entry("demo") is extra
    again = registry.PlannerEntry("demo", "Demo planner, again", run_pipeline, PipelineParams, is_pipeline=True)
    registry.register_planner(again)  # the same name replaces the entry in its place
    assert planner_names()[:2] == ("pipeline", "demo") and planner_entry("demo") is again
    with pytest.raises(ValueError, match="'adaptive' is taken by a grid planner"):
        registry.register_planner(registry.PlannerEntry("adaptive", "x", run_pipeline, PipelineParams))
    with pytest.raises(ValueError, match="entry must be a PlannerEntry"):
        registry.register_planner("pipeline")  # type: ignore[arg-type]


def test_importing_only_the_registry_offers_the_pipeline_first():
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    code = "from core.planners.registry import planner_names; print(','.join(planner_names()))"
    out = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().split(",") == list(planner_names())
