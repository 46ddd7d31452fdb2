"""Studio pieces of issue 15: a disturbance condition in the DWA animation (the noisy pose cloud,
wandering pedestrians) and the comparison of one seed under two conditions, on a real StudioApp
with a headless fake tab (studio.testing.FakeClient)."""

from __future__ import annotations

import time

import numpy as np
import pytest

from spraypath.core.io import save_map
from spraypath.studio.anim.frames import DwaFrames
from spraypath.studio.anim.runs import CONDITION_LABELS, condition_key, condition_pair, tracking_run
from tests._anim_maps import small_tunnel


def _wait(cond, timeout_s=60.0):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.05)
    return False


@pytest.fixture(scope="module")
def studio(tmp_path_factory):
    from spraypath.studio.app import StudioApp
    from spraypath.studio.testing import FakeClient

    path = tmp_path_factory.mktemp("rob") / "small.npz"
    save_map(small_tunnel(), str(path))
    app = StudioApp(str(path), port=0, autosave=False, verbose=False, plan_on_connect=False)
    client = FakeClient(app.port)
    assert _wait(lambda: app.sessions and "compare" in next(iter(app.sessions.values())).extras, 30)
    session = next(iter(app.sessions.values()))
    yield app, client, session
    client.close()
    app.stop()


def test_condition_keys_are_checked():
    assert condition_key("pose") == "pose" and condition_key(CONDITION_LABELS["delay"]) == "delay"
    with pytest.raises(ValueError, match="unknown disturbance"):
        condition_key("../../etc/passwd")


def test_core_runs_under_a_condition_carry_its_disturbances():
    g = small_tunnel()
    s, t = g.meta["start"], g.meta["goal"]
    tr = tracking_run(g, s, t, seed=1, condition="combined")
    assert tr.result is not None and tr.result.estimates is not None
    assert sum(m.mode == "wander" for m in tr.scenario.world.movers) >= 1
    assert tr.result.mover_positions.shape[1] == len(tr.scenario.world.movers)
    a, b = condition_pair(g, s, t, seed=1, conditions=("nominal", "pose"))
    assert np.array_equal(a.result.plans[0][1], b.result.plans[0][1])  # the same plan
    assert a.result.estimates is None and b.result.estimates is not None


def test_animation_under_pose_noise_draws_the_belief_cloud(studio):
    _app, _client, s = studio
    p = s.extras["animate"]
    p.h.condition.value = CONDITION_LABELS["pose"]
    try:
        task = p.start_compute("dwa")
        assert task is not None and task.wait(90) and task.status == "done", (task.status, task.error)
        p.player.pause()
        assert isinstance(p.frames, DwaFrames)
        est = p.run.tracking.result.estimates
        assert est is not None
        n = p.player.n_frames // 2
        p.player.seek(n)
        k = p.frames.frame(n).step
        cloud = s.client.scene.get_handle_by_name("/sp/ext/anim/belief")
        assert cloud is not None and cloud.visible
        pts = np.asarray(cloud.points)[:, :2]
        assert np.allclose(pts[-1], est[k, :2], atol=1e-4)  # the newest point is the belief now
        assert not np.allclose(pts[-1], p.run.tracking.result.trajectory[k, 1:3], atol=1e-4)
        p.clear()
        assert p._belief is None
    finally:
        p.h.condition.value = CONDITION_LABELS["nominal"]


def test_animation_rejects_an_unknown_condition(studio):
    _app, _client, s = studio
    p = s.extras["animate"]
    p.h.condition._impl.value = "evil"  # what a tampered tab could send
    try:
        assert p.start_compute("dwa") is None
    finally:
        p.h.condition.value = CONDITION_LABELS["nominal"]


def test_compare_same_seed_under_two_conditions(studio):
    _app, _client, s = studio
    c = s.extras["compare"]
    task = c.start_conditions("nominal", "pedestrians")
    assert task is not None and task.wait(120) and task.status == "done", (task.status, task.error)
    (ka, ra), (kb, rb) = c.conditions
    assert (ka, kb) == ("nominal", "pedestrians")
    assert np.array_equal(ra.result.plans[0][1], rb.result.plans[0][1])
    assert rb.result.mover_positions.shape[1] > ra.result.mover_positions.shape[1]  # the pedestrians
    drawn = [n for n in c.cond_nodes if n.name.endswith(("cond0", "cond1"))]
    assert len(drawn) == 2
    assert np.allclose(drawn[0].points[:, 0, :2], ra.result.trajectory[:-1, 1:3], atol=1e-4)
    table = c.h.cond_table.content
    assert "nominal" in table and "pedestrians" in table and "Collisions" in table
    c.clear()
    assert c.cond_nodes == [] and c.conditions is None
