"""Toggle -> new plan: the plan is drawn first, its footprint texture after it (never a superseded
plan's), the texture travels as a palette PNG, and a planning child that delivered serves the
next request (a cancelled one is killed and never reused)."""

from __future__ import annotations

import io
import threading
import time

import numpy as np
import pytest

import spraypath.studio.plan_service as planning
import spraypath.studio.scene.footprint as fpmod
from spraypath.core.grid import GridMap
from spraypath.core.io import load_map
from spraypath.studio.plan_service import PlanRequest, PlanWorker, run_plan
from spraypath.studio.scene.footprint import PALETTE, footprint_index, footprint_rgba, palette_png
from spraypath.studio.scene.layers import SceneLayer
from spraypath.studio.session import MapState, Session, default_endpoints
from spraypath.studio.testing import RecordingScene


def room(door=(15, 25)) -> GridMap:
    occ = np.zeros((40, 60), bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    occ[:, 30] = True
    occ[door[0]:door[1], 30] = False
    return GridMap(occ, resolution=0.1, name="room")


class LoggingScene(RecordingScene):
    """Records every image added, in order (a replaced node is gone from ``nodes``)."""

    def __init__(self) -> None:
        super().__init__()
        self.images: list[tuple[str, np.ndarray, dict]] = []

    def add_image(self, name, image, **kw):
        self.images.append((name, np.array(image), kw))
        return RecordingScene.__getattr__(self, "add_image")(name, image, **kw)


def _footprints(scene: LoggingScene) -> list[np.ndarray]:
    return [img for name, img, _ in scene.images if name == "/sp/plan/footprint"]


def _expected(out) -> np.ndarray:
    r = out.robot
    return footprint_rgba(out.footprint_path_m, out.footprint_clearance_m, r.radius_m, r.bound_m,
                          pixel_m=min(0.5 * out.grid.resolution, r.radius_m / 6))[0]


@pytest.fixture()
def two_plans():
    g = room()
    a = run_plan(PlanRequest("adaptive", g, (10, 20), (50, 20)))
    b = run_plan(PlanRequest("adaptive", g, (10, 10), (50, 32)))
    assert a.success and b.success and not np.array_equal(_expected(a), _expected(b))
    sess = Session(MapState(g, (10, 20), (50, 20)), session_id="toggletest1")
    scene = LoggingScene()
    layer = SceneLayer(scene, sess)
    layer.draw_all()
    yield sess, scene, layer, a, b
    layer.close()


def test_palette_png_decodes_to_exactly_the_palette_pixels():
    from PIL import Image

    rng = np.random.default_rng(3)
    idx = rng.integers(0, 3, size=(37, 53)).astype(np.uint8)
    im = Image.open(io.BytesIO(palette_png(idx)))
    assert im.mode == "P"  # a palette PNG, not RGBA
    np.testing.assert_array_equal(np.asarray(im.convert("RGBA")), PALETTE[idx])
    # a real footprint: its PNG is the RGBA texture, pixel for pixel
    out = run_plan(PlanRequest("pipeline", room(door=(16, 25)), (10, 20), (50, 20)))
    r = out.robot
    fi, _ = footprint_index(out.footprint_path_m, out.footprint_clearance_m, r.radius_m, r.bound_m, pixel_m=0.02)
    assert (fi == 2).any() and (fi == 1).any()  # tight in the door, loose elsewhere
    np.testing.assert_array_equal(np.asarray(Image.open(io.BytesIO(palette_png(fi))).convert("RGBA")), PALETTE[fi])


def test_the_plan_is_drawn_before_its_footprint_texture(two_plans, monkeypatch):
    sess, scene, layer, a, _ = two_plans
    gate, entered = threading.Event(), threading.Event()
    real = fpmod.footprint_texture

    def slow(outcome):
        entered.set()
        assert gate.wait(30)
        return real(outcome)

    monkeypatch.setattr(fpmod, "footprint_texture", slow)
    sess.set_plan(a)  # returns with the path drawn, the texture still being made
    assert entered.wait(30)
    assert "/sp/plan/raw" in scene.nodes and "/sp/plan/footprint" not in scene.nodes
    gate.set()
    assert layer.wait_footprint(30)
    (img,) = _footprints(scene)
    np.testing.assert_array_equal(img, _expected(a))
    assert not scene.nodes["/sp/plan/footprint"].removed


@pytest.mark.parametrize("stage", ["footprint_texture", "palette_png"])
def test_a_superseded_plans_footprint_is_never_drawn(two_plans, monkeypatch, stage):
    """Plan A's texture is being made (rasterised, or encoded) when plan B arrives: only B's is drawn."""
    sess, scene, layer, a, b = two_plans
    gate, entered = threading.Event(), threading.Event()
    real = getattr(fpmod, stage)
    calls = []

    def slow(x):
        calls.append(x)
        if len(calls) == 1:  # plan A's
            entered.set()
            assert gate.wait(30)
        return real(x)

    monkeypatch.setattr(fpmod, stage, slow)
    sess.set_plan(a)
    assert entered.wait(30)
    sess.set_plan(b)
    gate.set()
    assert layer.wait_footprint(30)
    imgs = _footprints(scene)
    assert len(imgs) == 1, "a stale texture was drawn"
    np.testing.assert_array_equal(imgs[0], _expected(b))
    assert layer._painter.dropped >= 1 and layer._painter.drawn == 1


def test_a_texture_delivered_after_a_newer_plan_is_dropped(two_plans):
    sess, scene, layer, a, b = two_plans
    sess.set_plan(a)
    assert layer.wait_footprint(30)
    gen_a = layer._plan_gen
    idx, box = fpmod.footprint_texture(a)
    sess.set_plan(None)  # the plan is cleared: nothing may bring A's texture back
    layer._paint_footprint(gen_a, idx, box, palette_png(idx))
    assert "/sp/plan/footprint" not in scene.nodes or scene.nodes["/sp/plan/footprint"].removed
    sess.set_plan(b)
    layer._paint_footprint(gen_a, idx, box, palette_png(idx))  # late, for the plan before
    assert layer.wait_footprint(30)
    live = scene.nodes["/sp/plan/footprint"]
    assert not live.removed
    np.testing.assert_array_equal(live.args[0], _expected(b))


def test_a_closed_layer_draws_no_texture(two_plans):
    sess, scene, layer, a, _ = two_plans
    layer.close()
    layer.draw_plan(a)
    assert layer.wait_footprint(5)
    assert _footprints(scene) == []


def _session(spec: str) -> Session:
    g = load_map(spec)
    s, t = default_endpoints(g)
    return Session(MapState(g, s, t), session_id="toggletest2")


def test_a_planning_child_that_delivered_serves_the_next_request():
    s = _session("random:50:0.1:2")
    s.worker = PlanWorker(s, process_threshold_cells=0, tick_s=0.05)
    plans = []
    s.on("plan", lambda outcome: plans.append(outcome))
    try:
        s.planner = "adaptive"
        pids = []
        for _ in range(3):
            s.request_plan()
            assert s.worker.wait_idle(60)
            assert plans[-1].success and plans[-1].grid is s.grid  # the session's own map object
            t0 = time.monotonic()  # the first plan's child is fresh: a spare is forked after it
            while (sp := planning._spare) is None and time.monotonic() - t0 < 60:
                time.sleep(0.01)
            assert sp is not None and sp[0].is_alive()
            pids.append(sp[0].pid)
        assert pids[1] == pids[2]  # the child that planned waits for the next request
        # its outcome equals the same plan run here
        here = run_plan(PlanRequest("adaptive", s.grid, s.start, s.goal, robot=s.robot, safety=s.safety))
        np.testing.assert_array_equal(plans[-1].raw_path_m, here.raw_path_m)
    finally:
        s.worker.stop()


def test_a_cancelled_planning_child_is_killed_not_reused():
    import os

    s = _session("random:600:0.2:2")
    s.worker = PlanWorker(s, process_threshold_cells=0, tick_s=0.05)
    try:
        s.planner = "pipeline"
        for _ in range(5):
            s.request_plan()
            t0 = time.monotonic()
            while s.worker._proc is None and time.monotonic() - t0 < 30:
                time.sleep(0.002)
            proc = s.worker._proc
            if proc is None or not s.worker.cancel():
                assert s.worker.wait_idle(60)
                continue  # it finished before the cancel: try again
            assert s.worker.wait_idle(30)
            proc.join(5)
            assert not proc.is_alive()
            with planning._spare_lock:
                sp = planning._spare
            assert sp is None or sp[0].pid != proc.pid
            assert os.getpid() != proc.pid
            return
        pytest.skip("every plan finished before it could be cancelled")
    finally:
        s.worker.stop()
