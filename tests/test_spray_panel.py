"""The Spray tab in a real studio (StudioApp on port 0, a headless fake tab): coverage drawn on the
walls in quality colours, stations and booms, the animation filling in, edits re-running it,
exports, and server-side validation of what the tab sends."""

from __future__ import annotations

import csv
import io
import json
import time

import numpy as np
import pytest

from spraypath.core.io import save_map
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

    path = tmp_path_factory.mktemp("spray") / "small.npz"
    save_map(small_tunnel(), str(path))
    app = StudioApp(str(path), port=0, autosave=False, verbose=False, plan_on_connect=True)
    client = FakeClient(app.port)
    assert _wait(lambda: app.sessions and "spray" in next(iter(app.sessions.values())).extras, 30)
    session = next(iter(app.sessions.values()))
    assert _wait(lambda: session.plan is not None and session.plan.success, 90)
    yield app, client, session
    client.close()
    app.stop()


def _compute(panel):
    task = panel.start()
    assert task is not None and task.wait(90)
    assert task.status == "done", (task.status, task.error)
    assert _wait(lambda: panel.run is not None and "walls" in panel.nodes, 10)
    panel.player.pause()
    return panel.run


def test_coverage_is_drawn_on_the_walls_in_quality_colours(studio):
    from spraypath.studio.panels.spray import FAIR_RGB, GOOD_RGB, MISS_RGB

    _app, _client, s = studio
    p = s.extras["spray"]
    run = _compute(p)
    cov = run.coverage
    walls = p.nodes["walls"]
    q = cov.quality.ravel()
    B = cov.surfaces.n_bands
    n_rib = sum(b.kind == "rib" for b in cov.surfaces.bands)
    assert len(walls.batched_positions) == len(cov.surfaces.cells) * n_rib
    assert len(walls.batched_positions) + len(p.nodes["roof"].batched_positions) == q.size
    col = p.colours()
    assert (col[q == 2] == GOOD_RGB).all() and (col[q == 1] == FAIR_RGB).all() and (col[q == 0] == MISS_RGB).all()
    # the panels sit on the rib faces, bands stacked up the wall and onto the arch
    pos = np.asarray(walls.batched_positions).reshape(len(cov.surfaces.cells), n_rib, 3)
    roof = np.asarray(p.nodes["roof"].batched_positions).reshape(len(cov.surfaces.cells), B - n_rib, 3)
    assert np.allclose(pos[:, 0, 2], 0.0) and (roof[:, -1, 2] > cov.params.wall_height_m).all()
    d = np.hypot(*(pos[:, 0, :2] - cov.face_m).T)
    assert d.max() < 0.05
    # the 3D walls were raised to the rib height
    assert s.view.wall_height_m == pytest.approx(cov.params.wall_height_m)
    # one boom per station, from the pivot to its targets' centre
    booms = np.asarray(p.nodes["booms"].points)
    assert len(booms) == len(run.plan.stations)
    np.testing.assert_allclose(booms[:, 1], [st.aim_m for st in run.plan.stations], atol=1e-4)
    assert "Coverage (rib length)" in p.h.metrics.content and f"{run.report['coverage']:.1%}" in p.h.metrics.content


def test_animation_fills_the_covered_surface_over_time(studio):
    from spraypath.studio.panels.spray import GOOD_RGB, PENDING_RGB

    _app, _client, s = studio
    p = s.extras["spray"]
    run = p.run or _compute(p)
    tl = run.timeline
    p.player.seek(0)
    col0 = p.colours()
    q = run.coverage.quality.ravel()
    assert (col0[q > 0] == PENDING_RGB).all()
    mid = next(i for i, f in enumerate(tl.frames) if f.done > 0)
    p.player.seek(mid)
    colm = p.colours()
    sprayed = tl.order[: tl.frames[mid].done]
    assert not (colm[sprayed] == PENDING_RGB).all(axis=1).any()
    assert p.nodes["jet"].visible == (tl.frames[mid].aim_m is not None)
    assert np.allclose(p.nodes["robot"].position[:2], tl.frames[mid].pose[:2])
    p.player.seek(tl.n_frames - 1)
    coln = p.colours()
    assert ((coln == GOOD_RGB).all(axis=1) == (q == 2)).all()


def test_exports_are_the_report_and_the_stations(studio):
    _app, _client, s = studio
    p = s.extras["spray"]
    run = p.run or _compute(p)
    name, data = p.export_file("json")
    assert name.endswith(".json")
    d = json.loads(data)
    assert {"coverage", "area_coverage", "wall_length_m", "covered_length_m", "uncovered", "stations", "time_s",
            "params"} <= d.keys()
    assert d["coverage"] == pytest.approx(run.coverage.coverage)
    name, data = p.export_file("csv")
    rows = list(csv.DictReader(io.StringIO(data.decode())))
    assert len(rows) == len(run.plan.stations)


def test_bad_values_from_the_tab_are_refused_on_the_server(studio):
    _app, _client, s = studio
    p = s.extras["spray"]
    before = p.run
    p.h.reach.value = (3.0, 1.0)
    try:
        assert p.start() is None
        assert "reach\\_m must have min" in p.h.status.content
        assert p.run is before
    finally:
        p.h.reach.value = (0.5, 3.5)


def test_an_edit_re_runs_the_coverage(studio):
    _app, _client, s = studio
    p = s.extras["spray"]
    run = p.run or _compute(p)
    g = s.grid
    # block a free cell beside the path: the plan is redone and so is the coverage
    path = run.coverage.poses[:, :2]
    cells = g.world_to_cell(path[len(path) // 2])
    free = np.argwhere(~g.occupancy)
    dd = np.hypot(free[:, 1] - cells[0], free[:, 0] - cells[1])
    target = free[np.argsort(dd)[6]]
    s.toggle((int(target[1]), int(target[0])))
    assert _wait(lambda: p.run is not None and p.run is not run and p.run.grid is s.grid, 90)
    assert p.run.grid.occupancy[target[0], target[1]]


def test_the_boom_setback_input_reaches_the_spray_parameters_and_bad_values_are_refused(studio):
    _app, _client, s = studio
    p = s.extras["spray"]
    before = p.run
    try:
        p.h.setback.value = 0.8
        assert p.params().boom_setback_m == 0.8
        p.h.setback.value = -0.5  # a value the page's own min would stop, sent anyway
        assert p.start() is None
        assert "boom\\_setback\\_m" in p.h.status.content or "boom_setback_m" in p.h.status.content, p.h.status.content
        assert p.run is before
    finally:
        p.h.setback.value = 0.3
