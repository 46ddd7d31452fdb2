"""The studio plans for the real robot (issue 10, item 8): the robot profile by default and its
Robot section, the swept footprint ribbon, unknown space as a flat layer (not walls), the camera on
the mapped region, start/goal markers that refuse cells the footprint cannot occupy, metrics in
metres first, map warnings, and exports in the map frame. Headless: a recording scene and a fake
GUI stand in for the browser; clearances are checked against brute force over the obstacle squares."""

from __future__ import annotations

import contextlib
import json
import math
from dataclasses import replace

import numpy as np
import pytest

from spraypath.core.errors import FootprintBlocked
from spraypath.core.export import read_path_csv, read_path_json, read_path_ros_yaml
from spraypath.core.grid import GridMap
from spraypath.core.robot import RobotParams
from spraypath.core.safety.profile import SafetyParams, safety_model
from spraypath.studio.plan_service import PlanRequest, metrics_rows, run_plan
from spraypath.studio.scene.camera import camera_pose_for, known_box_m
from spraypath.studio.scene.layers import SceneLayer, footprint_rgba
from spraypath.studio.session import MapState, Session, default_endpoints
from spraypath.studio.testing import RecordingScene

R = RobotParams()  # radius 0.4 m, margin 0.1 m


def brute_clearance_m(grid: GridMap, pts: np.ndarray) -> np.ndarray:
    """Exact distance from each grid-frame point to the nearest obstacle square, by brute force."""
    ys, xs = np.nonzero(grid.occupancy)
    r = grid.resolution
    x0 = grid.origin[0] + xs * r
    y0 = grid.origin[1] + ys * r
    out = []
    for px, py in np.asarray(pts, dtype=np.float64).reshape(-1, 2):
        dx = np.maximum(np.maximum(x0 - px, px - (x0 + r)), 0.0)
        dy = np.maximum(np.maximum(y0 - py, py - (y0 + r)), 0.0)
        out.append(float(np.hypot(dx, dy).min()) if len(xs) else math.inf)
    return np.array(out)


def room(w=60, h=40, res=0.1, door=(15, 25), unknown_block=None, yaw=0.0, origin=(1.0, -2.0)) -> GridMap:
    """A walled room split by a wall at x = w/2 with a door (rows door[0]..door[1]-1)."""
    occ = np.zeros((h, w), bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    occ[:, w // 2] = True
    occ[door[0] : door[1], w // 2] = False
    unk = None
    if unknown_block is not None:
        (ux0, ux1), (uy0, uy1) = unknown_block
        unk = np.zeros((h, w), bool)
        unk[uy0:uy1, ux0:ux1] = True
    return GridMap(occ, resolution=res, origin=origin, name="room", unknown=unk, yaw_rad=yaw)


def session_for(grid, start, goal) -> Session:
    return Session(MapState(grid, start, goal), session_id="robottest01")


class CaptureWorker:
    """Records the requests a session submits."""

    def __init__(self):
        self.requests = []

    def submit(self, req):
        self.requests.append(req)
        return len(self.requests)


# ------------------------------------------------------------------ a fake GUI for panel builds
class _Handle:
    def __init__(self, label, value=None, **kw):
        self.label, self.value, self.kw = label, value, kw
        self.content = kw.get("content", "")
        self.visible = kw.get("visible", True)
        self.options = kw.get("options")
        self.min, self.max = kw.get("min"), kw.get("max")
        self._upd, self._click = [], []

    def on_update(self, cb):
        self._upd.append(cb)
        return cb

    def on_click(self, cb):
        self._click.append(cb)
        return cb

    def set(self, value):
        """What the browser does: change the value, then run the callbacks."""
        self.value = value
        for cb in list(self._upd):
            cb(None)


class FakeGui:
    def __init__(self):
        self.by_label: dict[str, _Handle] = {}

    @contextlib.contextmanager
    def add_folder(self, label, **kw):
        yield self

    def _add(self, label, value=None, **kw):
        h = _Handle(label, value, **kw)
        self.by_label[label] = h
        return h

    def add_checkbox(self, label, value, **kw):
        return self._add(label, value, **kw)

    def add_number(self, label, value, **kw):
        return self._add(label, value, **kw)

    def add_text(self, label, value, **kw):
        return self._add(label, value, **kw)

    def add_slider(self, label, **kw):
        return self._add(label, kw.pop("initial_value", None), **kw)

    def add_dropdown(self, label, options, initial_value=None, **kw):
        return self._add(label, initial_value, options=tuple(options), **kw)

    def add_button(self, label, **kw):
        return self._add(label, False, **kw)

    def add_button_group(self, label, options, **kw):
        return self._add(label, None, options=tuple(options), **kw)

    def add_upload_button(self, label, **kw):
        h = self._add(label, None, **kw)
        h.on_upload = h.on_click
        return h

    def add_markdown(self, content="", **kw):
        return _Handle("md", content=content, **kw)

    def add_html(self, content="", **kw):
        return _Handle("html", content=content, **kw)

    def add_divider(self, **kw):
        return _Handle("divider")


# ------------------------------------------------------------------ (a) the robot profile by default
def test_every_studio_plan_uses_the_robot_profile_by_default():
    # The door is 1.0 m wide: a point robot hugs its frame, the robot keeps its radius.
    g = room()
    s, t = (10, 20), (50, 20)
    keys = ["pipeline", "adaptive", "traditional", "fixed5", "fixed8", "fixed13", "fixed16"]
    for key in keys:
        out = run_plan(PlanRequest(key, g, s, t))
        assert out.success, (key, out.reason)
        assert out.safety["profile"] == "robot" and out.robot == R
        cells = out.pipeline.final_path_cells if out.pipeline is not None else out.result.path_cells
        c = brute_clearance_m(g, g.cell_to_grid_m(cells))
        assert c.min() >= R.radius_m - 1e-9, (key, c.min())
        assert out.final_metrics.min_clearance_m == pytest.approx(c.min(), abs=1e-9)
    # the paper profile, asked for, plans on the grid itself and comes closer than the radius
    paper = run_plan(PlanRequest("traditional", g, (31, 5), (31, 34), safety=SafetyParams(profile="paper")))
    assert paper.success and paper.safety["profile"] == "paper"
    assert brute_clearance_m(g, paper.raw_path_m).min() < R.radius_m
    robot = run_plan(PlanRequest("traditional", g, (31, 5), (31, 34)))
    assert not robot.success  # (31, 5) is 0.05 m from the wall: the robot cannot stand there
    assert "start" in robot.reason and "robot needs" in robot.reason


def test_session_requests_carry_its_robot_and_the_robot_section_replans():
    from spraypath.studio.panels import plan as plan_panel

    g = room()
    sess = session_for(g, (10, 20), (50, 20))
    sess.gui = FakeGui()
    sess.worker = CaptureWorker()
    h = plan_panel.build(sess)
    # the pipeline's own form has no robot/safety inputs: the Robot section owns them
    form = h.forms["PipelineParams"][1]
    assert "robot" not in form._nested and "safety" not in form._nested
    assert sess.request_plan()
    req = sess.worker.requests[-1]
    assert req.robot == R and req.safety == SafetyParams()
    h.radius_m.set(0.25)
    req = sess.worker.requests[-1]
    assert req.robot.radius_m == 0.25 and sess.robot.radius_m == 0.25
    h.profile.set("paper")
    assert sess.worker.requests[-1].safety.profile == "paper"
    h.unknown.set("free")
    assert sess.worker.requests[-1].safety == SafetyParams(profile="paper", unknown="free")
    n = len(sess.worker.requests)
    h.margin_m.set(-1.0)  # refused with a message naming the field, nothing re-planned
    assert h.error.visible and "margin_m" in h.error.content
    h.margin_m.set(0.1)
    assert not h.error.visible
    h.radius_m.set(float("nan"))  # the core's own check
    assert h.error.visible and "radius_m" in h.error.content
    h.radius_m.set(0.25)
    n = len(sess.worker.requests)
    h.radius_m.set(500.0)  # beyond the input's own range: the browser may send anything
    assert h.error.visible and "radius_m" in h.error.content
    assert len(sess.worker.requests) == n and sess.robot.radius_m == 0.25
    assert len(sess.worker.requests) == n and sess.robot.margin_m == R.margin_m
    # the pipeline run replaces the form's robot and profile with the Robot section's
    out = run_plan(replace(sess.worker.requests[-1], planner="pipeline", params=form.value(),
                           robot=RobotParams(radius_m=0.25), safety=SafetyParams()))
    assert out.pipeline.params.robot.radius_m == 0.25 and out.safety["profile"] == "robot"
    assert out.safety["footprint_clearance_m"] >= 0.25


def test_robot_settings_survive_a_workspace_round_trip(tmp_path):
    from spraypath.studio.app import _restore_params
    from spraypath.studio.workspace import Workspace

    g = room(unknown_block=((40, 55), (5, 35)), yaw=0.4)
    sess = session_for(g, (10, 20), (35, 20))
    sess.set_robot(RobotParams(radius_m=0.3, margin_m=0.2), SafetyParams(profile="paper"))
    ws = Workspace(tmp_path / "ws")
    ws.save(sess)
    assert ws.flush(10)
    saved = ws.load(sess.id)
    assert np.array_equal(saved.state.grid.unknown, g.unknown) and saved.state.grid.yaw_rad == pytest.approx(0.4)
    params = _restore_params(saved.settings)
    assert params["RobotParams"] == RobotParams(radius_m=0.3, margin_m=0.2)
    assert params["SafetyParams"] == SafetyParams(profile="paper")


# ------------------------------------------------------------------ (b) the swept footprint
def _pixel_centres(img, box):
    h, w = img.shape[:2]
    px = (box[2] - box[0]) / w
    xs = box[0] + (np.arange(w) + 0.5) * px
    ys = box[1] + (np.arange(h) + 0.5) * px
    return np.meshgrid(xs, ys), px


def _dist_to_polyline(X, Y, p):
    d = np.full(X.shape, np.inf)
    for a, b in zip(p[:-1], p[1:]):
        ab = b - a
        t = np.clip(((X - a[0]) * ab[0] + (Y - a[1]) * ab[1]) / max(ab @ ab, 1e-18), 0, 1)
        d = np.minimum(d, np.hypot(X - a[0] - t * ab[0], Y - a[1] - t * ab[1]))
    return d


def test_footprint_texture_is_the_swept_disc_red_where_tight():
    # an L-shaped path, sampled 5 cm apart, with a corner far sharper than the radius (a ribbon
    # mesh offset by the radius folds over itself there); samples near the corner keep 0.45 m
    leg = np.arange(0.0, 2.0, 0.05)
    p = np.vstack([np.column_stack([leg, 0 * leg]), np.column_stack([0 * leg + 2.0, leg]), [[2.0, 2.0]]])
    c = np.where((p[:, 0] > 1.8) & (p[:, 1] < 0.2), 0.45, 1.0)
    img, box = footprint_rgba(p, c, 0.4, 0.5, pixel_m=0.02)
    (X, Y), px = _pixel_centres(img, box)
    d = _dist_to_polyline(X, Y, p)
    on = img[..., 3] > 0
    assert np.all(on[d <= 0.4 - 1.5 * px]) and not np.any(on[d > 0.4 + 1.5 * px])  # the union of discs
    red = on & (img[..., 0] > 200) & (img[..., 1] < 100)
    tight = p[c < 0.5]
    near_tight = np.min([np.hypot(X - a, Y - b) for a, b in tight], axis=0)
    assert np.all(red[near_tight <= 0.02]) and not np.any(red[on & (X < 1.3)]) and not np.any(red[on & (Y > 0.7)])
    assert red.any() and (on & ~red).any()


def test_footprint_is_drawn_along_the_smoothed_curve_red_where_tight():
    # a 0.9 m door: the centre keeps 0.45 m, between the radius (0.4) and radius + margin (0.5)
    g = room(door=(16, 25))
    out = run_plan(PlanRequest("pipeline", g, (10, 20), (50, 20)))
    assert out.success
    fp, fc = out.footprint_path_m, out.footprint_clearance_m
    # along the smoothed curve, sampled at most half a cell apart
    assert np.allclose(fp[0], out.smoothed_m[0]) and np.allclose(fp[-1], out.smoothed_m[-1])
    assert np.hypot(*np.diff(fp, axis=0).T).max() <= 0.5 * g.resolution + 1e-9
    np.testing.assert_allclose(fc, brute_clearance_m(g, fp), atol=1e-9)  # exact clearance
    sess = session_for(g, (10, 20), (50, 20))
    scene = RecordingScene()
    layer = SceneLayer(scene, sess)
    layer.draw_all()
    sess.set_plan(out)
    assert layer.wait_footprint()  # drawn after the plan, on the layer's painter thread
    node = scene.nodes["/sp/plan/footprint"]
    assert node.kind == "image" and node.kw["position"][2] < 0.1
    img = node.args[0]
    x0 = node.kw["position"][0] - node.kw["render_width"] / 2
    y0 = node.kw["position"][1] - node.kw["render_height"] / 2
    (X, Y), px = _pixel_centres(img, (x0, y0, x0 + node.kw["render_width"], y0 + node.kw["render_height"]))
    d = _dist_to_polyline(X, Y, fp)
    on = img[..., 3] > 0
    assert np.all(on[d <= R.radius_m - 1.5 * px]) and not np.any(on[d > R.radius_m + 1.5 * px])
    red = on & (img[..., 0] > 200) & (img[..., 1] < 100)
    # red only round the doorway (the wall at x = 30), where the clearance is below radius + margin
    door_x = g.cell_to_grid_m((30, 0))[0]
    assert red.any() and np.all(np.abs(X[red] - door_x) < 1.2)
    tight = fp[fc < R.bound_m - 1e-9]
    ij = np.floor((tight - [x0, y0]) / px).astype(int)  # the pixels holding a tight sample
    assert len(tight) and np.all(red[ij[:, 1], ij[:, 0]])
    # the View toggle hides it
    sess.set_view("footprint", False)
    assert not node.visible
    sess.set_view("footprint", True)
    assert node.visible


# ------------------------------------------------------------------ (c) unknown space is not walls
def test_unknown_space_is_a_flat_layer_and_never_walls():
    g = room(unknown_block=((40, 55), (5, 35)))
    sess = session_for(g, (10, 20), (35, 20))
    scene = RecordingScene()
    layer = SceneLayer(scene, sess)
    layer.draw_all()
    # walls: exactly the obstacle cells, none in unknown space
    covered = np.zeros(g.shape, bool)
    res = g.resolution
    for name, node in scene.nodes.items():
        if not name.startswith("/sp/walls/"):
            continue
        pos, scl = node.kw["batched_positions"], node.kw["batched_scales"]
        for (cx, cy, _), (sx, sy, _) in zip(pos, scl):
            x0 = int(round((cx - sx / 2 - g.origin[0]) / res))
            y0 = int(round((cy - sy / 2 - g.origin[1]) / res))
            covered[y0 : y0 + int(round(sy / res)), x0 : x0 + int(round(sx / res))] = True
    assert np.array_equal(covered, g.occupancy)
    # unknown: one flat image on the floor, opaque exactly on unknown cells
    node = scene.nodes["/sp/unknown"]
    assert node.kind == "image" and node.kw["position"][2] < 0.05
    tex = node.args[0]
    k = tex.shape[0] // g.height
    alpha = tex[::k, ::k, 3] > 0
    assert np.array_equal(alpha, g.unknown)
    assert node.kw["render_width"] == pytest.approx(g.size_m[0])
    sess.set_view("unknown", False)
    assert not node.visible
    sess.set_view("unknown", True)
    # erasing unknown cells marks them observed: the layer follows
    assert sess.paint([(45, 10), (46, 10)], False) == 2
    assert not sess.grid.unknown[10, 45]
    tex2 = scene.nodes["/sp/unknown"].args[0]
    assert tex2[10 * k, 45 * k, 3] == 0 and tex2[11 * k, 45 * k, 3] > 0
    # a map without unknown space has no such layer
    sess.load(room(), "plain room")
    assert "/sp/unknown" not in scene.nodes


# ------------------------------------------------------------------ (d) the camera frames the mapped region
def test_camera_frames_the_mapped_region_of_a_mostly_unknown_map():
    occ = np.zeros((200, 200), bool)
    unk = np.ones((200, 200), bool)
    unk[80:110, 60:100] = False  # the mapped part: 40 x 30 cells
    occ[80, 60:100] = occ[109, 60:100] = True
    g = GridMap(occ, resolution=0.05, origin=(-5.0, -5.0), unknown=unk)
    x0, y0, x1, y1 = known_box_m(g)
    kx0, kx1 = -5.0 + 60 * 0.05, -5.0 + 100 * 0.05
    ky0, ky1 = -5.0 + 80 * 0.05, -5.0 + 110 * 0.05
    assert x0 <= kx0 and x1 >= kx1 and y0 <= ky0 and y1 >= ky1  # all of it
    assert (x1 - x0) < 1.3 * (kx1 - kx0) and (y1 - y0) < 1.5 * (ky1 - ky0)  # and little else
    pos, look = camera_pose_for(g)
    assert x0 <= look[0] <= x1 and y0 - (y1 - y0) <= look[1] <= y1
    whole = GridMap(occ, resolution=0.05, origin=(-5.0, -5.0))
    wpos, wlook = camera_pose_for(whole)
    assert np.linalg.norm(pos - look) < 0.4 * np.linalg.norm(wpos - wlook)
    assert known_box_m(whole) == (-5.0, -5.0, 5.0, 5.0)


# ------------------------------------------------------------------ (e) start/goal markers refuse the footprint's cells
def test_start_and_goal_refuse_cells_the_footprint_cannot_occupy():
    g = room(unknown_block=((40, 55), (5, 35)))
    sess = session_for(g, (10, 20), (35, 20))
    notes = []
    sess.on("notify", lambda **kw: notes.append(kw))
    tight = (2, 20)  # free, 0.15 m from the west wall
    with pytest.raises(FootprintBlocked) as exc:
        safety_model(g).check_endpoint(tight, name="start")
    assert not sess.set_start(tight) and sess.start == (10, 20)
    assert notes[-1]["body"] == str(exc.value) and "from a wall" in notes[-1]["body"]
    assert "0.40 m" in notes[-1]["body"] and notes[-1]["level"] == "warning"
    assert not sess.set_goal((45, 20)) and "unknown" in notes[-1]["body"]  # unknown space
    assert sess.set_goal((20, 20)) and sess.goal == (20, 20)
    # a smaller robot, or the paper profile, may stand there
    sess.set_robot(RobotParams(radius_m=0.05))
    assert sess.set_start(tight)
    sess.set_robot(RobotParams(), SafetyParams(profile="paper"))
    assert sess.set_start((1, 21))
    sess.set_robot(RobotParams(), SafetyParams(unknown="free"))
    assert sess.set_goal((45, 20))  # unknown read as free


# ------------------------------------------------------------------ (f) metres first
def test_metrics_table_puts_the_safety_figures_in_metres_first():
    g = room(door=(16, 25))
    out = run_plan(PlanRequest("pipeline", g, (10, 20), (50, 20)))
    rows = metrics_rows(out)
    labels = [k for k, _ in rows]
    assert labels[:6] == ["Planner", "Safety profile", "Min clearance, cell path", "Min clearance, smoothed",
                          "Footprint clear", "Unsafe nodes"]
    vals = dict(rows)
    assert vals["Safety profile"] == "robot (radius 0.40 m + margin 0.10 m)"
    cells = out.pipeline.final_path_cells
    want = brute_clearance_m(g, g.cell_to_grid_m(cells)).min()
    assert vals["Min clearance, cell path"] == f"{want:.2f} m (exact)"
    assert vals["Min clearance, smoothed"] == f"{out.pipeline.safety['smoothed_min_clearance_m']:.2f} m (exact)"
    assert vals["Footprint clear"].startswith("yes" if out.pipeline.safety["footprint_clear"] else "NO")
    n_unsafe = int(np.count_nonzero(brute_clearance_m(g, g.cell_to_grid_m(cells)) < R.bound_m - 1e-9))
    assert vals["Unsafe nodes"] == f"{n_unsafe} (clearance < 0.50 m)" and n_unsafe > 0
    single = dict(metrics_rows(run_plan(PlanRequest("adaptive", g, (10, 20), (50, 20)))))
    assert "Min clearance, smoothed" not in single and single["Footprint clear"].endswith("cell path)")
    paper = dict(metrics_rows(run_plan(PlanRequest("adaptive", g, (10, 20), (50, 20), safety=SafetyParams(profile="paper")))))
    assert paper["Safety profile"].startswith("paper")


# ------------------------------------------------------------------ (g) map warnings
def test_map_warnings_are_shown_on_load(tmp_path):
    from PIL import Image

    from spraypath.core.io import load_map
    from spraypath.studio.panels import map as map_panel

    # a SLAM map whose free_thresh reads the unknown grey 205 as free
    px = np.full((40, 60), 205, np.uint8)
    px[10:30, 10:50] = 254
    px[10, 10:50] = px[29, 10:50] = 0
    Image.fromarray(px).save(tmp_path / "slam.pgm")
    (tmp_path / "slam.yaml").write_text("image: slam.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 0\n"
                                        "occupied_thresh: 0.65\nfree_thresh: 0.25\n")
    g = load_map(tmp_path / "slam.yaml")
    warns = g.meta.get("warnings")
    assert warns, "the core should warn about grey 205 read as free"
    sess = session_for(room(), (10, 20), (50, 20))
    sess.gui = FakeGui()
    h = map_panel.build(sess)
    assert not h.warnings.visible
    notes = []
    sess.on("notify", lambda **kw: notes.append(kw))
    assert sess.load(g, "slam")
    (body,) = [n["body"] for n in notes if n["title"] == "Map warning"]
    # the loader's fact, with the fix worded as the studio's own switch (not a CLI flag or a keyword)
    assert body.startswith(warns[0]) and "switch on 'Read SLAM grey as unknown' in the Map tab" in body
    assert "--unknown-value" not in body and "unknown_value=" not in body
    assert h.warnings.visible and "205" in h.warnings.content and "Read SLAM grey as unknown" in h.warnings.content
    sess.load(room(), "room")
    assert not h.warnings.visible


def _slam_files(folder):
    from PIL import Image

    px = np.full((40, 60), 205, np.uint8)
    px[10:30, 10:50] = 254
    px[10, 10:50] = px[29, 10:50] = 0
    Image.fromarray(px).save(folder / "slam.pgm")
    (folder / "slam.yaml").write_text("image: slam.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 0\n"
                                      "occupied_thresh: 0.65\nfree_thresh: 0.25\n")
    return folder / "slam.yaml"


def test_slam_grey_switch_rereads_the_map_file_and_follows_the_map(tmp_path):
    from spraypath.core.io import load_map
    from spraypath.studio.panels import map as map_panel

    yaml_path = _slam_files(tmp_path)
    grey = load_map(yaml_path, unknown_value=205)
    sess = session_for(room(), (10, 20), (50, 20))
    sess.gui = FakeGui()
    h = map_panel.build(sess)
    notes = []
    sess.on("notify", lambda **kw: notes.append(kw))
    # a generated map is not a ROS file: the switch says so and stays off
    h.slam_grey.set(True)
    assert not h.slam_grey.value and "only a map read from a ROS map file" in notes[-1]["body"]
    assert sess.grid.name == "room"
    # a ROS map loaded by spec (a preset or a path): read by its thresholds, then re-read with 205 unknown
    map_panel._load_spec(sess, str(yaml_path), "slam.yaml")
    assert not h.slam_grey.value and not sess.grid.has_unknown
    h.slam_grey.set(True)
    assert np.array_equal(sess.grid.unknown, grey.unknown) and sess.grid.meta["ros"]["unknown_value"] == 205
    assert not map_panel.warnings_markdown(sess.grid) and not h.warnings.visible
    assert notes[-1]["title"] == "Map re-read"
    h.slam_grey.set(False)  # back to the thresholds' reading, the warning with it
    assert not sess.grid.has_unknown and h.warnings.visible
    sess.undo()  # each re-read is one undoable load; the switch follows the map shown
    assert sess.grid.has_unknown and h.slam_grey.value
    sess.load(room(), "room")
    assert not h.slam_grey.value


def test_slam_grey_switch_on_an_upload_and_on_the_map_the_studio_opened_with(tmp_path):
    from types import SimpleNamespace

    from spraypath.core.io import load_map
    from spraypath.studio.panels import map as map_panel

    yaml_path = _slam_files(tmp_path)
    grey = load_map(yaml_path, unknown_value=205)
    # the studio's own map (spraypath studio slam.yaml): re-read with the command's options
    app = SimpleNamespace(initial_grid=load_map(yaml_path), map_spec=str(yaml_path), map_options={"map_topic": "/map"})
    sess = Session(MapState(app.initial_grid, (12, 15), (45, 15)), session_id="robottest02")
    sess.app = app
    sess.gui = FakeGui()
    h = map_panel.build(sess)
    h.slam_grey.set(True)
    assert np.array_equal(sess.grid.unknown, grey.unknown)
    # an upload of the YAML and its image: re-read from the uploaded copy
    sess2 = session_for(room(), (10, 20), (50, 20))
    sess2.gui = FakeGui()
    h2 = map_panel.build(sess2)
    for name in ("slam.yaml", "slam.pgm"):  # what the browser does: a value, then the upload callbacks
        h2.upload.value = SimpleNamespace(name=name, content=(tmp_path / name).read_bytes())
        for cb in h2.upload._click:
            cb(None)
    assert sess2.grid.shape == (40, 60) and not sess2.grid.has_unknown
    h2.slam_grey.set(True)
    assert np.array_equal(sess2.grid.unknown, grey.unknown) and sess2.grid.meta["ros"]["unknown_value"] == 205


# ------------------------------------------------------------------ (h) the map frame
def test_exports_and_metrics_are_in_the_map_frame_with_yaw():
    from spraypath.studio.panels.export import WHICH, export_file

    yaw = 0.5
    g = room(door=(16, 25), yaw=yaw, origin=(2.0, 3.0))
    sess = session_for(g, (10, 20), (50, 20))
    sess.plan = run_plan(PlanRequest("pipeline", g, (10, 20), (50, 20)))
    assert sess.plan.success
    grid_frame = sess.plan.export_path_m
    c, s = math.cos(yaw), math.sin(yaw)
    d = grid_frame - np.array([2.0, 3.0])
    want = np.column_stack([c * d[:, 0] - s * d[:, 1], s * d[:, 0] + c * d[:, 1]]) + np.array([2.0, 3.0])  # by hand
    for kind, reader in (("csv", read_path_csv), ("json", read_path_json), ("ros", read_path_ros_yaml)):
        _, data = export_file(sess, kind)
        back = reader(data.decode())
        np.testing.assert_allclose(back, want, atol=1e-5)
        assert np.abs(back - grid_frame).max() > 0.5  # really rotated
    _, data = export_file(sess, "csv", WHICH[1])
    np.testing.assert_allclose(read_path_csv(data.decode()), g.to_map_frame(sess.plan.raw_path_m), atol=1e-5)
    _, data = export_file(sess, "json")
    doc = json.loads(data)
    assert doc["frame"]["origin"] == [2.0, 3.0, yaw] and doc["safety"] == "robot"
    _, data = export_file(sess, "metrics")
    m = json.loads(data)
    assert m["frame"]["origin"][2] == yaw and m["robot"] == {"radius_m": 0.4, "margin_m": 0.1}
    assert m["footprint_clear"] in (True, False) and m["smoothed_min_clearance_m"] > 0.4


# ------------------------------------------------------------------ defaults for maps without start/goal
def test_default_endpoints_stay_in_known_space_where_the_robot_fits(ros_maps_dir):
    from spraypath.core.io import load_map

    g = load_map(ros_maps_dir / "tb3_sandbox.yaml")
    assert g.unknown_fraction > 0.5
    s, t = default_endpoints(g)
    fits = g.known_free & g.resolve_unknown("obstacle").footprint_free(R.radius_m)
    for c in (s, t):
        assert c is not None and fits[c[1], c[0]], c
    assert s != t


def test_footprint_clear_of_a_single_planner_agrees_with_a_dense_brute_force_check():
    g = room(door=(16, 25))
    for safety in (SafetyParams(), SafetyParams(profile="paper")):
        out = run_plan(PlanRequest("adaptive", g, (10, 20), (50, 20), safety=safety))
        assert out.success
        p = out.raw_path_m
        dense = np.concatenate([a + (b - a) * np.linspace(0, 1, 60)[:, None] for a, b in zip(p[:-1], p[1:])])
        brute = brute_clearance_m(g, dense).min()
        # a chord's exact clearance lies within 1/120 of its length of the densest samples' minimum
        step = np.hypot(*np.diff(p, axis=0).T).max() / 59
        if out.safety["footprint_clear"]:
            assert brute >= R.radius_m - 1e-9
        else:
            assert brute < R.radius_m + step / 2
    assert run_plan(PlanRequest("adaptive", g, (10, 20), (50, 20))).safety["footprint_clear"] is True
    assert run_plan(PlanRequest("adaptive", g, (31, 5), (31, 34), safety=SafetyParams(profile="paper"))
                    ).safety["footprint_clear"] is False
