"""Live dragging of the start and goal (studio.live): through a real server and viser's drag
messages (studio.testing.FakeClient), and the newest-wins slot on its own."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from spraypath.core.io import load_map
from spraypath.studio.app import StudioApp
from spraypath.studio.live import LiveDrag, drag_cell
from spraypath.studio.scene.layers import SceneLayer
from spraypath.studio.session import MapState, Session
from spraypath.studio.testing import FakeClient, RecordingScene, wait_for

MAP = "random:40x30:0.12:7:2"
"""2 m cells: the default robot (0.4 m) fits through every free cell, a wall cell is refused."""



@pytest.fixture()
def live_app(tmp_path):
    a = StudioApp(MAP, port=0, workspace=tmp_path, verbose=False, session_lookup_timeout_s=1.0)
    c = FakeClient(a.port)
    try:
        s = wait_for(lambda: next(iter(a.sessions.values()), None))
        wait_for(lambda: "ready" in s.extras)
        wait_for(lambda: s.plan is not None)
        s.worker.wait_idle(60)
        c.wait_quiet(0.5)
        yield a, c, s
    finally:
        c.close()
        a.stop()


def _floor(grid, cell):
    x, y = grid.cell_to_grid_m(cell)
    return (float(x), float(y), 0.0)


def _above(grid):
    wm, hm = grid.size_m
    return (grid.origin[0] + wm / 2, grid.origin[1] + hm / 2 - 20.0, 60.0)


def _free_cells_towards(s, n):
    """``n`` free cells (footprint fits, not the start) along the map from the goal."""
    g = s.grid
    out = []
    for y, x in sorted(np.argwhere(~g.occupancy).tolist(), key=lambda c: (abs(c[0] - s.goal[1]), -c[1])):
        cell = (int(x), int(y))
        if cell in (s.start, s.goal) or cell in out:
            continue
        try:
            s.check_endpoint(cell, "goal")
        except ValueError:
            continue
        out.append(cell)
        if len(out) == n:
            break
    return out


def test_dragging_the_goal_replans_live_and_commits_on_release(live_app):
    app, c, s = live_app
    g = s.grid
    owner = str(s.client.client_id)
    c.send_camera(position=_above(g))
    time.sleep(0.3)
    old_goal, plans_before, revision = s.goal, s.plan_count, len(s.history_labels)
    path = _free_cells_towards(s, 5)
    live = s.extras["live"]
    c.drag("/sp/goal", "start", _floor(g, old_goal), owner=owner)
    seen = []
    for cell in path:
        c.drag("/sp/goal", "update", _floor(g, cell), owner=owner)
        wait_for(lambda: s.layer.outcome is not None and s.layer.outcome.goal == cell, timeout=10)
        seen.append(s.layer.outcome)
        # the marker follows; the session's goal (and its history) does not change mid-drag
        assert np.allclose(s.layer.marker_position("goal"), g.cell_to_grid_m(cell))
        assert s.goal == old_goal and len(s.history_labels) == revision
    assert all(o.planner == "adaptive" and o.success for o in seen)
    assert all(np.allclose(o.raw_path_m[-1], g.cell_to_grid_m(o.goal)) for o in seen)
    assert len({tuple(map(tuple, o.raw_path_m)) for o in seen}) == len(seen)  # a new path for each cell
    live.wait_idle()
    assert live.stats.drawn >= len(path) and s.plan_count == plans_before  # live plans are not the session's
    c.drag("/sp/goal", "end", _floor(g, path[-1]), owner=owner)
    wait_for(lambda: s.goal == path[-1])
    assert s.history_labels[-1] == f"goal -> {path[-1]}" and len(s.history_labels) == revision + 1
    # the session's planner (the fused pipeline) re-plans on release
    wait_for(lambda: s.plan is not None and s.plan.goal == path[-1] and s.plan_count > plans_before, timeout=60)
    assert s.plan.planner == s.planner == "pipeline"


def test_a_refused_cell_is_told_and_the_goal_stays_on_the_last_valid_one(live_app):
    app, c, s = live_app
    g = s.grid
    owner = str(s.client.client_id)
    c.send_camera(position=_above(g))
    time.sleep(0.3)
    notes = []
    s.on("notify", lambda title, body="", level="info": notes.append((title, body)))
    ok = _free_cells_towards(s, 1)[0]
    wall = next((int(x), int(y)) for y, x in np.argwhere(g.occupancy))
    live = s.extras["live"]
    c.drag("/sp/goal", "start", _floor(g, s.goal), owner=owner)
    c.drag("/sp/goal", "update", _floor(g, ok), owner=owner)
    wait_for(lambda: s.layer.outcome is not None and s.layer.outcome.goal == ok)
    c.drag("/sp/goal", "update", _floor(g, wall), owner=owner)
    wait_for(lambda: live.stats.refused >= 1)
    live.wait_idle()
    assert np.allclose(s.layer.marker_position("goal"), g.cell_to_grid_m(ok))  # did not follow onto the wall
    assert any(t == "Goal not moved" and "obstacle" in b.lower() for t, b in notes), notes
    # off the map (the pointer beyond the edge) and a non-finite pointer are ignored
    c.drag("/sp/goal", "update", (-50.0, -50.0, 0.0), owner=owner)
    c.drag("/sp/goal", "update", (float("nan"), 0.0, 0.0), owner=owner)
    c.drag("/sp/goal", "end", _floor(g, wall), owner=owner)
    wait_for(lambda: s.goal == ok)
    assert not g.occupancy[s.goal[1], s.goal[0]]


def test_dragging_the_robot_moves_the_start(live_app):
    app, c, s = live_app
    g = s.grid
    owner = str(s.client.client_id)
    c.send_camera(position=_above(g))
    time.sleep(0.3)
    part = "/sp/robot/chassis"
    assert part in s.layer.scene._handle_from_node_name if hasattr(s.layer.scene, "_handle_from_node_name") else True
    target = next(cell for cell in _free_cells_towards(s, 40) if abs(cell[0] - s.start[0]) + abs(cell[1] - s.start[1]) > 3)
    c.drag(part, "start", _floor(g, s.start), owner=owner)
    c.drag(part, "update", _floor(g, target), owner=owner)
    wait_for(lambda: s.layer.outcome is not None and s.layer.outcome.start == target)
    c.drag(part, "end", _floor(g, target), owner=owner)
    wait_for(lambda: s.start == target)


def test_dragging_a_placed_obstacle_moves_it_on_release(live_app):
    app, c, s = live_app
    g = s.grid
    owner = str(s.client.client_id)
    c.send_camera(position=_above(g))
    time.sleep(0.3)
    x0, y0 = (float(v) for v in g.cell_to_grid_m((10, 10)))
    assert s.place_obstacle("unknown", (x0, y0)) == 0
    wait_for(lambda: "placed/0" in s.layer._nodes)
    n = len(s.history_labels)
    c.drag("/sp/placed/0", "start", (x0, y0, 0.0), owner=owner)
    c.drag("/sp/placed/0", "update", (x0 + 7.0, y0 + 3.0, 0.0), owner=owner)
    wait_for(lambda: np.allclose(s.layer._nodes["placed/0"].position[:2], (x0 + 7.0, y0 + 3.0)))
    assert (s.obstacles[0].x_m, s.obstacles[0].y_m) == (x0, y0)  # not moved before the release
    c.drag("/sp/placed/0", "update", (-500.0, y0, 0.0), owner=owner)  # off the map: kept on its edge
    c.drag("/sp/placed/0", "end", (-500.0, y0, 0.0), owner=owner)
    wait_for(lambda: s.obstacles[0].x_m != x0)
    assert s.obstacles[0].x_m == g.origin[0] and np.isclose(s.obstacles[0].y_m, y0)
    assert len(s.history_labels) == n + 1 and s.history_labels[-1] == "edit obstacle 0"


def test_drag_cell_is_the_floor_under_the_pointer():
    g = load_map(MAP)
    cam = (10.0, -30.0, 50.0)
    for cell in [(0, 0), (5, 7), (g.width - 1, g.height - 1)]:
        target = np.array([*g.cell_to_grid_m(cell), 0.0])
        on_plane = np.asarray(cam) + 0.37 * (target - np.asarray(cam))  # any point of the ray
        assert drag_cell(g, cam, on_plane) == cell
    assert drag_cell(g, cam, (cam[0], cam[1] + 1.0, cam[2] + 1.0)) is None  # above the horizon
    assert drag_cell(g, cam, (-100.0, -100.0, 0.0)) is None  # off the map
    assert drag_cell(g, cam, cam) is None


def test_stale_requests_are_dropped_not_queued(monkeypatch):
    """A planner slower than the pointer: only the newest cell waits; the others are dropped."""
    import spraypath.studio.plan_service as planning

    g = load_map(MAP)
    free = [(int(x), int(y)) for y, x in np.argwhere(~g.occupancy)]
    sess = Session(MapState(g, free[0], free[-1]))
    sess.layer = SceneLayer(RecordingScene(), sess)
    sess.layer.draw_all()
    real = planning.run_plan
    gate = threading.Event()
    started = []

    def slow(req):
        started.append(req.goal)
        gate.wait(10)
        return real(req)

    monkeypatch.setattr(planning, "run_plan", slow)
    live = LiveDrag(sess)
    try:
        cam = (0.0, 0.0, 80.0)
        cells = [c for c in free[len(free) // 2 :] if _fits(sess, c)][:12]
        live.on_drag("goal", "start", cam, _floor(g, sess.goal))  # still on the goal's own cell
        live.on_drag("goal", "update", cam, _floor(g, sess.goal))
        assert live.stats.submitted == 0
        live.on_drag("goal", "update", cam, _floor(g, cells[0]))
        wait_for(lambda: started)  # the first request is running (blocked)
        for cell in cells[1:]:
            live.on_drag("goal", "update", cam, _floor(g, cell))
        gate.set()
        live.wait_idle()
        # the running one, then the newest; everything in between was dropped unplanned
        assert started == [cells[0], cells[-1]]
        assert live.stats.submitted == len(cells) and live.stats.dropped == len(cells) - 2
        assert live.stats.planned == len(started)
        assert sess.layer.outcome.goal == cells[-1]
    finally:
        live.stop()


def _fits(sess, cell):
    try:
        sess.check_endpoint(cell, "goal")
        return cell != sess.start
    except ValueError:
        return False
