"""Studio state logic without a browser: session edits and history, re-plan on edit, the
planning worker, parameter forms, uploads/downloads, exports and the autosave workspace."""

from __future__ import annotations

import contextlib
import json
import threading
import time

import numpy as np
import pytest

from spraypath.core.export import read_path_csv, read_path_json, read_path_ros_yaml
from spraypath.core.grid import GridMap
from spraypath.core.io import MapFormatError, load_map, save_map
from spraypath.studio.mapfiles import UploadCollector, map_npz_bytes, map_zip_bytes, safe_stem
from spraypath.studio.params_gui import ParamsForm, field_docs, param_fields, unit_of
from spraypath.studio.plan_service import PlanRequest, PlanWorker, metrics_rows, planner_choices, run_plan
from spraypath.studio.session import MapState, PlacedObstacle, Session, default_endpoints
from spraypath.studio.workspace import Workspace


def small_grid(w=24, h=16, walls=tuple((10, y) for y in range(0, 12))):
    occ = np.zeros((h, w), bool)
    for x, y in walls:
        occ[y, x] = True
    return GridMap(occ, resolution=0.5, origin=(1.0, 2.0), name="test-map", meta={"start": (2, 2), "goal": (20, 3)})


def make_session(grid=None):
    g = grid if grid is not None else small_grid()
    s, t = default_endpoints(g)
    return Session(MapState(g, s, t), session_id="testsession1")


class Events:
    def __init__(self, session, *names):
        self.log = []
        for n in names:
            session.on(n, lambda n=n, **kw: self.log.append((n, kw)))

    def names(self):
        return [n for n, _ in self.log]


# ------------------------------------------------------------------ edits and history
def test_toggle_undo_redo_restore_exact_states():
    s = make_session()
    g0 = s.grid
    ev = Events(s, "state")
    assert s.toggle((5, 5)) and s.grid.occupancy[5, 5]
    assert s.toggle((6, 5)) and s.grid.occupancy[5, 6]
    assert g0.occupancy[5, 5] == False  # noqa: E712  (grids are never mutated)
    assert s.undo() and not s.grid.occupancy[5, 6] and s.grid.occupancy[5, 5]
    assert s.undo() and np.array_equal(s.grid.occupancy, g0.occupancy)
    assert not s.undo()  # nothing left
    assert s.redo() and s.grid.occupancy[5, 5] and not s.grid.occupancy[5, 6]
    s.toggle((0, 0))
    assert not s.can_redo  # a new edit drops the redo branch
    assert ev.names() == ["state"] * 6
    assert ev.log[2][1]["label"].startswith("undo")


def test_start_and_goal_cells_are_protected_and_movable():
    s = make_session()
    start = s.start
    assert not s.toggle(start)  # refuses to wall in the start
    assert s.paint([start, (5, 5)], True) == 1
    assert not s.grid.occupancy[start[1], start[0]]
    assert not s.set_start((10, 0))  # an obstacle
    assert not s.set_goal(start)  # same as the start
    assert s.set_start((3, 3)) and s.start == (3, 3)
    assert s.undo() and s.start == start


def test_brush_stroke_is_one_undo_step():
    s = make_session()
    before = s.grid.occupancy.copy()
    for x in range(3, 8):
        s.paint([(x, 8)], True, stroke="stroke-1")
    assert s.grid.occupancy[8, 3:8].all()
    assert len(s.history_labels) == 1
    s.undo()
    assert np.array_equal(s.grid.occupancy, before)
    s.paint([(3, 9)], True, stroke="stroke-2")
    s.paint([(4, 9)], True, stroke="stroke-3")
    assert len(s.history_labels) == 2


def test_clear_load_and_placed_obstacles():
    s = make_session()
    i = s.place_obstacle("moving", (4.0, 5.0), heading_rad=0.5)
    assert i == 0 and s.obstacles[0].speed_mps == s.obstacle_speed_mps
    assert s.update_obstacle(0, heading_rad=1.0) and s.obstacles[0].heading_rad == 1.0
    s.place_obstacle("unknown", (6.0, 5.0))
    assert s.nearest_obstacle(np.array([6.1, 5.0]), within_m=0.5) == 1
    assert s.clear() and not s.grid.occupancy.any() and s.obstacles == ()
    s.undo()
    assert s.grid.occupancy.any() and len(s.obstacles) == 2
    other = load_map("random:30:0.2:3")
    assert s.load(other, "random")
    assert s.grid.shape == (30, 30) and s.grid.is_free(s.start) and s.grid.is_free(s.goal)
    with pytest.raises(ValueError):
        PlacedObstacle("flying", 0, 0)
    with pytest.raises(ValueError):
        PlacedObstacle("moving", 0, 0, radius_m=0)


def test_default_endpoints_fall_back_to_free_cells():
    occ = np.zeros((10, 10), bool)
    occ[5, 0] = True
    g = GridMap(occ, meta={"start": (0, 5), "goal": (99, 99)})
    s, t = default_endpoints(g)
    assert g.is_free(s) and g.is_free(t) and s != t


# ------------------------------------------------------------------ planning
def test_run_plan_every_planner_and_metrics_rows():
    g = small_grid()
    s, t = default_endpoints(g)
    choices = planner_choices()
    assert {"traditional", "adaptive", "fixed5", "fixed8", "fixed13", "fixed16"} <= set(choices)
    for key in choices:
        out = run_plan(PlanRequest(key, g, s, t, None))
        assert out.success, (key, out.reason)
        assert np.allclose(out.raw_path_m[0], g.cell_to_grid_m(s)) and np.allclose(out.raw_path_m[-1], g.cell_to_grid_m(t))
        assert len(out.export_path_m) >= 2
        labels = [k for k, _ in metrics_rows(out)]
        assert "Total time" in labels
    bad = run_plan(PlanRequest("adaptive", g, (10, 0), t, None))  # start on a wall
    assert not bad.success and "start" in bad.reason


def test_pipeline_outcome_has_every_stage_layer():
    from spraypath.core.robot import RobotParams

    g = load_map("tunnel:7")
    # robot profile (the default): a 0.3 m margin makes the A* path's tight stretches unsafe
    out = run_plan(PlanRequest("pipeline", g, g.meta["start"], g.meta["goal"], None, robot=RobotParams(margin_m=0.3)))
    assert out.success
    assert out.smoothed_m is not None and len(out.smoothed_m) > len(out.raw_path_m)
    assert len(out.unsafe_segments_m) >= 1 and len(out.unsafe_nodes_m) >= 1
    assert len(out.repaired_segments_m) >= 1
    np.testing.assert_allclose(out.export_path_m, out.smoothed_m)
    d = out.metrics_dict()
    assert d["pipeline"]["stages"][0]["name"] == "astar"


class FakeSession(Session):
    pass


def test_worker_replans_on_edit_and_newest_wins():
    from spraypath.core.robot import RobotParams

    s = make_session()
    s.set_robot(RobotParams(radius_m=0.1))  # small enough for the one-cell (0.5 m) gap below
    s.worker = PlanWorker(s)
    plans = []
    s.on("plan", lambda outcome: plans.append(outcome))
    s.on("state", lambda **kw: s.request_plan() if s.auto_replan else None)
    try:
        s.planner = "traditional"
        assert s.request_plan()
        assert s.worker.wait_idle(30)
        first = plans[-1]
        assert first.success
        # wall off the direct route: the new plan must go around, on the new grid
        for y in range(0, 16):
            if y != 15:
                s.paint([(15, y)], True)
        assert s.worker.wait_idle(30)
        last = plans[-1]
        assert last.grid is s.grid
        assert last.success and all(s.grid.is_free(tuple(c)) for c in last.result.path_cells)
        assert any(tuple(c) == (15, 15) for c in last.result.path_cells)
        assert len(plans) <= 1 + 15  # superseded runs may be dropped, never more than one per request
    finally:
        s.worker.stop()


def test_worker_cancel_drops_the_result():
    s = make_session(load_map("random:300:0.1:1"))
    gate = threading.Event()
    s.worker = PlanWorker(s, tick_s=0.01)
    statuses = []
    s.on("plan_status", lambda status, **kw: statuses.append(status))
    plans = []
    s.on("plan", lambda outcome: plans.append(outcome))
    import spraypath.studio.plan_service as planning

    real = planning.run_plan

    def slow(req):
        gate.wait(5)
        return real(req)

    planning.run_plan = slow
    try:
        s.request_plan()
        time.sleep(0.1)
        assert s.worker.busy
        assert s.worker.cancel()
        gate.set()
        assert s.worker.wait_idle(30)
        time.sleep(0.2)
        assert plans == [] and "cancelled" in statuses
    finally:
        planning.run_plan = real
        s.worker.stop()


def test_worker_process_mode_can_be_killed():
    s = make_session()
    s.worker = PlanWorker(s, process_threshold_cells=0, tick_s=0.05)  # every request in a child process
    plans = []
    s.on("plan", lambda outcome: plans.append(outcome))
    try:
        s.planner = "adaptive"
        s.request_plan()
        assert s.worker.wait_idle(60)
        assert plans and plans[-1].success
        s.request_plan()
        time.sleep(0.05)
        s.worker.cancel()
        assert s.worker.wait_idle(30)
    finally:
        s.worker.stop()


# ------------------------------------------------------------------ parameter forms
class _H:
    def __init__(self, label, value, **kw):
        self.label, self.value, self.kw, self.cbs, self.visible = label, value, kw, [], True

    def on_update(self, cb):
        self.cbs.append(cb)
        return cb


class FakeGui:
    def __init__(self):
        self.inputs = {}

    @contextlib.contextmanager
    def add_folder(self, label, **kw):
        yield self

    def _add(self, label, value, **kw):
        h = _H(label, value, **kw)
        self.inputs[label] = h
        return h

    def add_checkbox(self, label, value, **kw):
        return self._add(label, value, **kw)

    def add_number(self, label, value, **kw):
        return self._add(label, value, **kw)

    def add_text(self, label, value, **kw):
        return self._add(label, value, **kw)

    def add_dropdown(self, label, options, initial_value=None, **kw):
        return self._add(label, initial_value, options=options, **kw)

    def add_markdown(self, text, **kw):
        return _H("md", text)


def test_params_forms_follow_the_dataclasses():
    for c in planner_choices().values():
        cls = c.params_cls
        assert cls is not None
        specs = param_fields(cls)
        docs = field_docs(cls)
        assert {f.name for f in specs if f.kind != "nested"} <= set(docs), f"{cls.__name__}: a field has no docstring"
        gui = FakeGui()
        form = ParamsForm(gui, cls)
        assert form.value() == cls()  # the GUI starts at the paper's defaults
    from spraypath.core.planners import AdaptiveAStarParams

    gui = FakeGui()
    form = ParamsForm(gui, AdaptiveAStarParams)
    label = next(k for k in gui.inputs if k.startswith("safety_threshold_cells"))
    assert "[cells]" in label
    gui.inputs[label].value = 0.5
    assert form.value().safety_threshold_cells == 0.5
    gui.inputs[label].value = 7.0
    with pytest.raises(ValueError, match="safety_threshold_cells"):
        form.value()
    form.reset()
    assert form.value() == AdaptiveAStarParams()
    assert unit_of("Max speed [m/s]. Range [0, 1.5].") == "m/s"
    assert unit_of("in [0, 1.5] only") == ""


def test_pipeline_params_form_has_every_stage():
    import spraypath.core.safety.pipeline as pl

    gui = FakeGui()
    form = ParamsForm(gui, pl.PipelineParams, choices={"mode": pl.MODES})
    assert form.value() == pl.PipelineParams()
    mode = gui.inputs["mode"]
    assert mode.kw["options"] == tuple(pl.MODES)
    mode.value = "adaptive+q"
    assert form.value().mode == "adaptive+q"
    names = set(gui.inputs)
    for stage_field in ("alpha", "gamma", "episodes", "heading_weight"):
        assert any(n.startswith(stage_field) for n in names), stage_field


# ------------------------------------------------------------------ uploads, downloads, exports
def test_upload_every_format_and_reject_bad_files(tmp_path, movingai_dir):
    c = UploadCollector()
    try:
        g, _ = c.add("arena.map", (movingai_dir / "arena.map").read_bytes())
        assert g.shape == (49, 49)
        src = small_grid()
        files = save_map(src, tmp_path / "m.yaml")
        yaml_p = next(f for f in files if str(f).endswith(".yaml"))
        pgm_p = next(f for f in files if str(f).endswith(".pgm"))
        g, msg = c.add("m.yaml", yaml_p.read_bytes())
        assert g is None and "m.pgm" in msg
        g, _ = c.add("m.pgm", pgm_p.read_bytes())
        assert np.array_equal(g.occupancy, src.occupancy) and g.resolution == src.resolution
        name, data = map_zip_bytes(src, start=(2, 2), goal=(20, 3))
        g, _ = c.add(name, data)
        assert np.array_equal(g.occupancy, src.occupancy) and tuple(g.meta["goal"]) == (20, 3)
        name, data = map_npz_bytes(src)
        g, _ = c.add(name, data)
        assert np.array_equal(g.occupancy, src.occupancy)
        for bad_name, bad in [("x.map", b"garbage"), ("x.txt", b"hello"), ("x.zip", b"PK-not"), ("x.png", b""),
                              ("x.yaml", b"resolution: 1\n")]:
            with pytest.raises(MapFormatError):
                c.add(bad_name, bad)
    finally:
        c.close()
    assert safe_stem("tunnel:7") == "tunnel_7" and safe_stem("") == "map"


def test_exports_parse_back_in_map_frame_metres():
    from spraypath.studio.panels.export import export_file

    s = make_session()
    with pytest.raises(ValueError, match="Plan"):
        export_file(s, "csv")
    s.planner = "adaptive"
    s.plan = run_plan(PlanRequest("adaptive", s.grid, s.start, s.goal, None))
    want = s.plan.export_path_m
    for kind, reader in (("csv", read_path_csv), ("json", read_path_json), ("ros", read_path_ros_yaml)):
        name, data = export_file(s, kind)
        back = reader(data.decode())
        np.testing.assert_allclose(back, want, atol=1e-5)
        assert name.startswith("test-map-adaptive")
    assert np.allclose(want[0], s.grid.cell_to_grid_m(s.start))  # metres, origin applied
    name, data = export_file(s, "metrics")
    doc = json.loads(data)
    assert doc["success"] and doc["metrics"]["path_nodes"] == len(want)


def test_workspace_round_trip_and_restore(tmp_path):
    ws = Workspace(tmp_path / "ws")
    s = make_session()
    s.toggle((5, 5))
    s.place_obstacle("moving", (3.0, 4.0), heading_rad=0.25)
    s.set_view("overlay_entropy", True)
    s.planner = "traditional"
    ws.save(s)
    assert ws.flush(10)
    d = tmp_path / "ws" / s.id
    assert ws.map_path(s.id).is_file() and ws.map_path(s.id).parent == d and (d / "state.json").is_file()
    saved = ws.load(s.id)
    assert np.array_equal(saved.state.grid.occupancy, s.grid.occupancy)
    assert saved.state.start == s.start and saved.state.goal == s.goal
    assert saved.state.obstacles == s.obstacles
    assert saved.settings["planner"] == "traditional" and saved.settings["view"]["overlay_entropy"]
    assert ws.sessions(None) == []  # no owner, no listing
    s.owner = "browser-a"
    ws.save(s)
    assert ws.flush(10)
    assert ws.sessions("browser-a")[0][0] == s.id and ws.sessions("browser-b") == []
    assert ws.load("nosuchsession") is None
    assert ws.load("../../etc") is None
    # many quick saves coalesce, the last one wins
    for i in range(20):
        s.toggle((1, 10 + i % 5))
        ws.save(s)
    ws.flush(10)
    assert np.array_equal(ws.load(s.id).state.grid.occupancy, s.grid.occupancy)


def test_params_forms_take_range_and_hint_from_the_field_metadata():
    """Number inputs get min/max from each field's range; the hover text carries unit, range and
    source; a pair field edits as 'low, high' (core.params metadata, no source parsing)."""
    from spraypath.core.control import ScenarioParams
    from spraypath.core.params import param_specs
    from spraypath.core.safety import QLearningParams

    gui = FakeGui()
    form = ParamsForm(gui, QLearningParams)
    alpha = gui.inputs["alpha"]
    assert alpha.kw["min"] == 0.0 and alpha.kw["max"] == 1.0
    assert "Eq 15" in alpha.kw["hint"] and "(0, 1]" in alpha.kw["hint"]
    eps_min = gui.inputs["epsilon_min"]
    assert eps_min.kw["max"] == QLearningParams().epsilon  # a bound naming another field
    assert gui.inputs["episodes"].kw["min"] == 1 and gui.inputs["episodes"].kw["max"] == 1_000_000
    assert gui.inputs["seed"].kw["max"] is None  # beyond what a browser number holds
    assert gui.inputs["q_init"].kw["options"] == param_specs(QLearningParams)["q_init"].choices
    assert form.value() == QLearningParams()
    gui = FakeGui()
    form = ParamsForm(gui, ScenarioParams)
    h = gui.inputs["static_fraction"]
    assert h.value == "0.4, 0.7"
    h.value = "0.5, 0.6"
    assert form.value().static_fraction == (0.5, 0.6)
    h.value = "0.6, 0.5"
    with pytest.raises(ValueError, match="static_fraction"):
        form.value()
