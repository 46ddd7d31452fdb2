"""Completeness of adaptive A* and the pipeline on every line of every MovingAI ``.scen`` file.

Each scenario's optimal length (an external oracle, 8-connected without corner cutting) says a
path exists; adaptive A* and the full pipeline must find one on every line. The paper's pruned
search (``complete=False``) is run beside it to show where the completeness fix is needed.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from spraypath.core.io.movingai import load_movingai_map, load_movingai_scen
from spraypath.core.planners import AdaptiveAStarParams, plan_adaptive_astar
from spraypath.core.planners.neighbourhoods import path_violations
from spraypath.core.safety.pipeline import PipelineParams, run_pipeline
from spraypath.core.safety.profile import SafetyParams

MOVINGAI = Path(__file__).resolve().parent.parent.parent / "shared" / "benchmarks" / "movingai"  # as conftest.py
SCENS = sorted(p.name for p in MOVINGAI.glob("*.scen")) if MOVINGAI.is_dir() else []


def _load(movingai_dir: Path, scen_name: str):
    scens = load_movingai_scen(movingai_dir / scen_name)
    assert scens, f"{scen_name} has no scenarios"
    grid = load_movingai_map(movingai_dir / Path(scens[0].map_name).name)
    return grid, scens


def test_there_are_scenario_files(movingai_dir):
    assert len(SCENS) >= 2


@pytest.mark.parametrize("scen_name", SCENS)
@pytest.mark.parametrize("eq7", ["strict", "inclusive"])
def test_adaptive_solves_every_scenario_line(movingai_dir, scen_name, eq7):
    grid, scens = _load(movingai_dir, scen_name)
    missed, pruned_missed, bad = [], 0, []
    for s in scens:
        r = plan_adaptive_astar(grid, s.start, s.goal, params=AdaptiveAStarParams(eq7=eq7))
        if not r.success:
            missed.append((s.start, s.goal, r.reason))
            continue
        p = r.path_cells
        if tuple(p[0]) != s.start or tuple(p[-1]) != s.goal or path_violations(grid, p):
            bad.append((s.start, s.goal))
        # never shorter than the 8-connected optimum by more than knight moves can save: a legal
        # knight move (sqrt 5) replaces at worst 3 orthogonal ring moves through its crossed cells
        if r.metrics.length_cells < s.optimal_length * 5 ** 0.5 / 3 - 1e-4:  # file lengths have 5 decimals
            bad.append((s.start, s.goal, r.metrics.length_cells, s.optimal_length))
        released = r.trace.released_pattern + r.trace.released_safety
        pruned = plan_adaptive_astar(grid, s.start, s.goal, params=AdaptiveAStarParams(eq7=eq7, complete=False))
        pruned_missed += not pruned.success
        assert pruned.success == (released == 0)
        if pruned.success:
            np.testing.assert_array_equal(pruned.path_cells, p)
    assert not missed, f"{len(missed)} of {len(scens)} lines missed, e.g. {missed[:2]}"
    assert not bad, bad[:3]
    if scen_name.startswith("random-32-32-20"):
        # the paper's pruned search misses paths here (strict: through its 5/13 patterns)
        assert pruned_missed >= 1


@pytest.mark.parametrize("scen_name", SCENS)
def test_pipeline_solves_every_scenario_line(movingai_dir, scen_name):
    """The full pipeline in the paper profile: MovingAI maps are abstract unit grids (the scenarios
    put starts beside walls, where the robot profile's 0.4 m disc on 1 m cells does not fit)."""
    grid, scens = _load(movingai_dir, scen_name)
    params = PipelineParams(mode="full", safety=SafetyParams(profile="paper"))
    missed = []
    for s in scens:
        res = run_pipeline(grid, s.start, s.goal, params=params)
        if not res.success:
            missed.append((s.start, s.goal, res.reason))
            continue
        fin = res.final_path_cells
        assert tuple(fin[0]) == s.start and tuple(fin[-1]) == s.goal
        assert not path_violations(grid, fin, allowed=(5, 8, 13, 16))
    assert not missed, f"{len(missed)} of {len(scens)} lines missed, e.g. {missed[:2]}"
