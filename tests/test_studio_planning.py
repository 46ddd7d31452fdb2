"""The studio's plan packaging draws what the core computed, and nothing stale."""

from __future__ import annotations

import numpy as np

from spraypath import core
from spraypath.studio.plan_service import PlanRequest, run_plan


def test_drawn_repairs_are_all_on_the_final_path():
    # tunnel:7 needs several repair rounds; a route replaced by a later round must not be drawn.
    g = core.load_map("tunnel:7")
    from spraypath.core.safety.profile import SafetyParams

    # the paper profile: its cell thresholds leave stretches that later rounds re-plan
    out = run_plan(PlanRequest("pipeline", g, tuple(g.meta["start"]), tuple(g.meta["goal"]),
                               safety=SafetyParams(profile="paper")))
    pr = out.pipeline
    assert pr is not None and pr.success
    rounds = {r.round for r in pr.repair.repairs if r.accepted}
    assert len(rounds) > 1, "the map should exercise later repair rounds"
    final = {tuple(c) for c in pr.final_path_m.round(6).tolist()}
    assert out.repaired_segments_m, "accepted repairs should be drawn"
    for seg in out.repaired_segments_m:
        assert all(tuple(p) in final for p in np.asarray(seg).round(6).tolist())
    n_accepted = sum(1 for r in pr.repair.repairs if r.accepted)
    assert len(out.repaired_segments_m) < n_accepted  # some accepted routes were superseded
