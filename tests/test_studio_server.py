"""The studio on a real ViserServer (port 0) with headless websocket clients (studio.testing):
clicks reach the right cell, two tabs are isolated, a reload restores the workspace, a toggle
re-sends one small chunk, re-plan on edit, uploads and scene exports."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest

from spraypath.core.io import load_map
from spraypath.studio.app import STORAGE_KEY, StudioApp
from spraypath.studio.session import session_id_from_secret
from spraypath.studio.testing import FakeClient, wait_for



@pytest.fixture(scope="module")
def app(tmp_path_factory):
    ws = tmp_path_factory.mktemp("ws")
    a = StudioApp("random:40x30:0.15:5", port=0, workspace=ws, verbose=False, session_lookup_timeout_s=2.0)
    yield a
    a.stop()


def connect(app, storage=None):
    before = set(app.sessions)
    c = FakeClient(app.port, storage=storage)
    (cid,) = wait_for(lambda: [k for k in app.sessions if k not in before][:1])
    s = app.sessions[cid]
    wait_for(lambda: "ready" in s.extras)
    s.worker.wait_idle(30)
    c.wait_quiet()
    return c, s


def free_cell_far_from(session, n=0):
    g = session.grid
    ys, xs = np.nonzero(~g.occupancy)
    cells = [(int(x), int(y)) for x, y in zip(xs, ys) if (int(x), int(y)) not in (session.start, session.goal)]
    return cells[len(cells) // 3 + n]


def test_bound_to_localhost_and_url(app):
    assert app.server.get_host() == "127.0.0.1"
    assert app.url == f"http://127.0.0.1:{app.port}"


def test_click_toggles_the_cell_under_the_ray_and_replans(app):
    c, s = connect(app)
    try:
        cell = free_cell_far_from(s)
        plans = []
        s.on("plan", lambda outcome: plans.append(outcome))
        c.click_cell(s.grid, cell)
        wait_for(lambda: s.grid.occupancy[cell[1], cell[0]])
        assert s.history_labels[-1] == f"toggle {cell}"
        s.worker.wait_idle(30)
        wait_for(lambda: plans and plans[-1].grid is s.grid)  # re-planned on the edited map
        # an oblique click through the top of the new wall picks that wall again
        h = s.layer.wall_height_m
        x, y = s.grid.cell_to_grid_m(cell)
        c.click((x - 2.0, y, h + 2.0), (2.0, 0.0, -2.0 - 0.5 * h))
        wait_for(lambda: not s.grid.occupancy[cell[1], cell[0]])
        # undo and redo through the toolbar
        s.extras["toolbar"]["actions"].value = "Undo"
        wait_for(lambda: s.grid.occupancy[cell[1], cell[0]])
    finally:
        c.close()


def test_two_tabs_are_isolated_and_reload_restores(app, tmp_path):
    storage_a: dict = {}
    a, sa = connect(app, storage_a)
    b, sb = connect(app, {})
    try:
        assert sa.id != sb.id
        secret_a = storage_a[STORAGE_KEY]  # the browser keeps a secret; the id is derived from it
        assert session_id_from_secret(secret_a) == sa.id and secret_a != sa.id
        cell = free_cell_far_from(sa, 3)
        a.click_cell(sa.grid, cell)
        wait_for(lambda: sa.grid.occupancy[cell[1], cell[0]])
        time.sleep(0.3)
        assert not sb.grid.occupancy[cell[1], cell[0]]
        # B's own edit does not leak into A
        cell_b = free_cell_far_from(sb, 7)
        b.click_cell(sb.grid, cell_b)
        wait_for(lambda: sb.grid.occupancy[cell_b[1], cell_b[0]])
        assert not sa.grid.occupancy[cell_b[1], cell_b[0]]
        # the autosave file holds A's edit
        app.workspace.flush(10)
        saved = load_map(app.workspace.map_path(sa.id))
        assert saved.occupancy[cell[1], cell[0]] and not saved.occupancy[cell_b[1], cell_b[0]]
        state = json.loads((app.workspace.session_dir(sa.id) / "state.json").read_text())
        assert state["session_id"] == sa.id
        # a second tab of the same browser while A is open gets its own session
        a2, sa2 = connect(app, storage_a)
        try:
            assert sa2.id != sa.id
        finally:
            a2.close()
            wait_for(lambda: sa2.id not in app._live_ids)
        storage_a[STORAGE_KEY] = secret_a
        # reload A: same localStorage, its map comes back
        a.close()
        wait_for(lambda: sa.id not in app._live_ids)
        a, sa_back = connect(app, storage_a)
        assert sa_back.id == sa.id and sa_back is not sa
        assert sa_back.grid.occupancy[cell[1], cell[0]]
    finally:
        a.close()
        b.close()


def test_rect_select_and_modifier_click_paint(app):
    c, s = connect(app)
    try:
        from spraypath.studio.scene.geometry import CameraModel

        cam = CameraModel.from_viser(s.client.camera)
        g = s.grid
        centre = np.array([*g.cell_to_grid_m((g.width // 2, g.height // 2)), 0.0])
        uv, _ = cam.project(np.array([centre - [1.0, 1.0, 0], centre + [1.0, 1.0, 0]]))
        c.rect_select(uv.min(axis=0), uv.max(axis=0), modifier="cmd/ctrl+shift")
        wait_for(lambda: s.history_labels and s.history_labels[-1] == "fill rectangle")
        cx, cy = g.width // 2, g.height // 2
        assert s.grid.occupancy[cy, cx]
        c.rect_select(uv.min(axis=0), uv.max(axis=0), modifier="alt")
        wait_for(lambda: s.history_labels[-1] == "clear rectangle")
        assert not s.grid.occupancy[cy, cx]
        cell = free_cell_far_from(s, 11)
        c.click_cell(s.grid, cell, modifier="shift")
        wait_for(lambda: s.grid.occupancy[cell[1], cell[0]])
        c.click_cell(s.grid, cell, modifier="cmd/ctrl")
        wait_for(lambda: not s.grid.occupancy[cell[1], cell[0]])
    finally:
        c.close()


def test_click_modes_place_start_goal_and_obstacles(app):
    c, s = connect(app)
    try:
        cell = free_cell_far_from(s, 20)
        s.set_mode("start")
        c.click_cell(s.grid, cell)
        wait_for(lambda: s.start == cell)
        g_cell = free_cell_far_from(s, 30)
        s.set_mode("goal")
        c.click_cell(s.grid, g_cell)
        wait_for(lambda: s.goal == g_cell)
        assert s.start == cell  # placing the goal left the start where it was
        s.set_mode("moving")
        c.click_cell(s.grid, free_cell_far_from(s, 40))
        wait_for(lambda: len(s.obstacles) == 1)
        target = s.obstacles[0].xy + np.array([0.0, 3.0])
        c.click((target[0], target[1], 5.0), (0, 0, -1))  # second click aims it: +y
        wait_for(lambda: abs(s.obstacles[0].heading_rad - np.pi / 2) < 1e-6)
        s.set_mode("unknown")
        c.click_cell(s.grid, free_cell_far_from(s, 60))
        wait_for(lambda: len(s.obstacles) == 2 and s.obstacles[1].kind == "unknown")
        s.set_mode("toggle")
    finally:
        c.close()


def test_bad_upload_notifies_and_keeps_the_map(app):
    c, s = connect(app)
    try:
        up = s.extras["panels"]["map"].upload
        before = s.grid
        mark = c.mark()
        c.upload(up._impl.uuid, "broken.map", b"type octile\nheight 3\nwidth x\n")
        wait_for(lambda: "NotificationShowMessage" in c.types_since(mark))
        assert s.grid is before
        good = load_map("random:12:0.1:2")
        from spraypath.studio.mapfiles import map_npz_bytes

        name, data = map_npz_bytes(good)
        c.upload(up._impl.uuid, name, data)
        wait_for(lambda: s.grid.shape == (12, 12))
    finally:
        c.close()


def test_export_buttons_send_downloads(app):
    from spraypath.core.robot import RobotParams

    c, s = connect(app)
    try:
        # a 0.4 m robot needs more than half a 1 m cell beside a wall: this random map boxes it in
        s.set_robot(RobotParams(radius_m=0.2))
        s.request_plan()
        s.worker.wait_idle(60)
        wait_for(lambda: s.plan is not None and s.plan.success, timeout=60)
        panel = s.extras["panels"]["export"]
        for key in ("csv", "json", "ros", "metrics", "html"):
            mark = c.mark()
            panel.button(key).value = True
            wait_for(lambda: "FileTransferStartDownload" in c.types_since(mark), timeout=60)
    finally:
        c.close()


def test_one_toggle_resends_only_its_chunk_under_32_kib(tmp_path):
    a = StudioApp("random:200:0.2:3", port=0, workspace=tmp_path, verbose=False, session_lookup_timeout_s=1.0,
                  plan_on_connect=False)
    try:
        c, s = connect(a)
        s.auto_replan = False
        c.wait_quiet(1.0)
        cell = free_cell_far_from(s, 5)
        mark = c.mark()
        c.click_cell(s.grid, cell)
        wait_for(lambda: s.grid.occupancy[cell[1], cell[0]])
        c.wait_quiet(1.0, since=mark)
        types = c.types_since(mark)
        assert types.count("BatchedMeshesMessage") == 1, types  # one chunk, nothing else re-sent
        assert "MeshMessage" not in types, types
        assert c.bytes_since(mark) < 32 * 1024, c.bytes_since(mark)
        c.close()
    finally:
        a.stop()


def test_every_map_plan_and_view_control_works(app):
    c, s = connect(app)
    try:
        mp = s.extras["panels"]["map"]
        # new random map from the GUI fields
        mp.width.value, mp.height.value, mp.density.value, mp.seed.value = 25, 18, 0.1, 4
        mp.resolution.value = 0.5
        mp.new_random.value = True
        wait_for(lambda: s.grid.shape == (18, 25) and s.grid.resolution == 0.5)
        # new tunnel map, then a preset
        mp.tunnel_seed.value = 3
        mp.new_tunnel.value = True
        wait_for(lambda: s.grid.name == "tunnel:3", timeout=60)
        if mp.load_preset is not None:
            mp.load_preset.value = True
            wait_for(lambda: s.history_labels[-1] == mp.preset.value, timeout=60)
        n_walls = int(s.grid.occupancy.sum())
        mp.clear.value = True
        wait_for(lambda: not s.grid.occupancy.any())
        s.undo()
        assert int(s.grid.occupancy.sum()) == n_walls
        s.place_obstacle("unknown", tuple(s.grid.cell_to_grid_m(s.start) + 0.5))
        mp.remove_placed.value = True
        wait_for(lambda: s.obstacles == ())
        # downloads arrive
        for button in (mp.download_zip, mp.download_npz):
            mark = c.mark()
            button.value = True
            wait_for(lambda: "FileTransferStartDownload" in c.types_since(mark))
        # saved workspaces: refresh and open this tab's own save
        app.workspace.flush(10)
        mp.refresh_saved.value = True
        opts = [o for o in mp.saved.options if o.split()[0] == s.id]
        assert opts
        mp.saved.value = opts[0]
        mp.open_saved.value = True
        # plan panel: planner choice re-plans with that planner; a bad parameter is refused
        pp = s.extras["panels"]["plan"]
        plans = []
        s.on("plan", lambda outcome: plans.append(outcome))
        label = next(o for o in pp.planner.options if o.startswith("Traditional"))
        pp.planner.value = label
        wait_for(lambda: plans and plans[-1].planner == "traditional")
        form = pp.forms["AStarParams"][1]
        from spraypath.core.planners import AStarParams

        assert form.value() == AStarParams()
        adaptive_label = next(o for o in pp.planner.options if o.startswith("Adaptive"))
        pp.planner.value = adaptive_label
        wait_for(lambda: plans[-1].planner == "adaptive")
        aform = pp.forms["AdaptiveAStarParams"][1]
        field = next(h for n, (spec, h) in aform._inputs.items() if n == "safety_threshold_cells")
        field.value = 9.0  # out of range: rejected, shown, not stored
        assert pp.error.visible and "safety_threshold_cells" in pp.error.content
        field.value = 0.5
        wait_for(lambda: not pp.error.visible)
        assert s.params["AdaptiveAStarParams"].safety_threshold_cells == 0.5
        pp.resets["AdaptiveAStarParams"].value = True
        wait_for(lambda: s.params["AdaptiveAStarParams"].safety_threshold_cells == 1.0)
        pp.auto.value = False
        assert not s.auto_replan
        pp.auto.value = True
        # view panel: every toggle reaches the scene layer
        vp = s.extras["panels"]["view"]
        s.worker.wait_idle(30)
        for key in ("overlay_connectivity", "overlay_entropy", "overlay_clearance", "overlay_open_closed"):
            vp.toggles[key].value = True
            wait_for(lambda: key.replace("overlay_", "") in s.layer.overlay_layers)
            vp.toggles[key].value = False
            wait_for(lambda: key.replace("overlay_", "") not in s.layer.overlay_layers)
        for key in ("walls", "robot", "grid_lines", "path_raw", "unsafe"):
            vp.toggles[key].value = False
            assert getattr(s.view, key) is False
            vp.toggles[key].value = True
        vp.wall_height.value = 0.5
        assert s.layer.wall_height_m == 0.5
        vp.camera.value = "Top"
    finally:
        c.close()


def test_server_restart_restores_the_tab_and_explicit_map_wins(tmp_path):
    storage: dict = {}
    a = StudioApp(None, port=0, workspace=tmp_path, verbose=False, session_lookup_timeout_s=2.0, plan_on_connect=False)
    try:
        c, s = connect(a, storage)
        cell = free_cell_far_from(s, 9)
        s.toggle(cell)
        sid = s.id
        c.close()
    finally:
        a.stop()  # flushes the autosave
    b = StudioApp(None, port=0, workspace=tmp_path, verbose=False, session_lookup_timeout_s=2.0, plan_on_connect=False)
    try:
        c, s = connect(b, storage)
        assert s.id == sid and s.grid.occupancy[cell[1], cell[0]]  # restart lost nothing
        c.close()
    finally:
        b.stop()
    # a map named on the command line opens instead; the earlier work stays saved under its id
    d = StudioApp("random:20:0.1:9", port=0, workspace=tmp_path, verbose=False, session_lookup_timeout_s=2.0,
                  plan_on_connect=False)
    try:
        c, s = connect(d, storage)
        assert s.grid.shape == (20, 20) and s.id != sid
        assert d.workspace.load(sid).state.grid.occupancy[cell[1], cell[0]]
        c.close()
    finally:
        d.stop()


def test_open_a_bag_with_a_topic_pick_and_export_bags(app, tmp_path):
    pytest.importorskip("rosbags")
    from spraypath.core.grid import GridMap
    from spraypath.core.io import rosbag as rb

    a = GridMap(np.zeros((14, 22), bool), resolution=0.5, origin=(0.0, 0.0))
    b = a.with_obstacles([(5, y) for y in range(0, 10)])
    with rb.BagWriter(tmp_path / "two") as bag:
        bag.write("/map", rb.grid_to_occupancy_grid(a), 10**9, latched=True)
        bag.write("/costmap", rb.grid_to_occupancy_grid(b), 10**9, latched=True)
    c, s = connect(app)
    try:
        mp = s.extras["panels"]["map"]
        assert not mp.bag_topic.visible
        c.upload(mp.upload._impl.uuid, "two.mcap", (tmp_path / "two" / "two.mcap").read_bytes())
        # the panel shows the dropdown, then fills its options: wait for both
        wait_for(lambda: mp.bag_topic.visible and tuple(mp.bag_topic.options) == ("/costmap", "/map")
                 and mp.bag_topic.value == "/map")
        assert tuple(mp.bag_topic.options) == ("/costmap", "/map") and mp.bag_topic.value == "/map"
        mp.bag_topic.value = "/costmap"
        mp.bag_open.value = True
        wait_for(lambda: s.grid.shape == (14, 22) and s.grid.occupancy[:10, 5].all())
        s.worker.wait_idle(30)
        wait_for(lambda: s.plan is not None and s.plan.grid is s.grid)
        panel = s.extras["panels"]["export"]
        for key in ("bag", "mcap"):
            mark = c.mark()
            panel.button(key).value = True
            wait_for(lambda: "FileTransferStartDownload" in c.types_since(mark), timeout=60)
    finally:
        c.close()
