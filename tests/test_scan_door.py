"""The front door's scan entry (``spraypath.spray_scan``): a scan file, a loaded scan or a prepared
one in; the route for the robot, the real surface's coverage, the shotcrete and the stations out,
the same as the scan pipeline's own steps; robot-safe by default; one-line errors; and the CLI's
``spray SCAN`` and the studio's Scan tab go through it."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import spraypath
from spraypath.core.api import Problem, ScanReport, plan, spray_scan
from spraypath.core.errors import PlanningError
from spraypath.core.robot import RobotParams
from spraypath.core.scan import GridParams, load_scan, prepare_scan
from spraypath.core.scan import synthetic as syn
from spraypath.core.scan.pipeline import spray_scan as spray_prepared

REPO = Path(__file__).resolve().parent.parent
SCAN = REPO / "assets" / "roadway_scan.ply"


@pytest.fixture(scope="module")
def prepared():
    return prepare_scan(load_scan(SCAN), grid=GridParams(resolution_m=0.2))


@pytest.fixture(scope="module")
def report(prepared):
    return spray_scan(prepared)


def test_the_door_is_exported_and_gives_a_frozen_report(report):
    assert spraypath.spray_scan is spray_scan and spraypath.ScanReport is ScanReport
    assert isinstance(report, ScanReport)
    with pytest.raises(AttributeError):
        report.problem = None  # type: ignore[misc]


def test_the_route_is_planned_for_the_default_robot_and_keeps_its_footprint_clear(report, prepared):
    pb = report.problem
    assert pb.grid is prepared.grid and pb.planner == "pipeline" and pb.robot == RobotParams()
    assert report.plan is not None and report.plan.success and report.plan.footprint_clear
    # the route driven, measured against the grid independently of the plan: every point keeps
    # more than the robot's radius from the nearest obstacle square (unknown read as obstacle)
    g = prepared.grid.resolve_unknown("obstacle")
    assert float(np.min(g.clearance_at(report.path_m))) > pb.robot.radius_m
    np.testing.assert_allclose(report.path_m, report.plan.followed_m)


def test_the_door_equals_the_pipelines_own_steps(report, prepared):
    """The same prepared scan through core.scan's steps with the same problem: the same numbers."""
    pb = Problem(prepared.grid, planner="pipeline")
    planned = plan(pb)
    inner = spray_prepared(prepared, planned.followed_m, plan=planned)
    a, b = report.to_dict(), inner.to_dict()
    for k in ("coverage", "covered_faces", "time_s", "material_m3", "path_length_m", "design"):
        assert a[k] == b[k], k
    assert a["thickness"] == b["thickness"] and len(a["stations"]) == len(b["stations"])
    assert report.stations_csv() == inner.stations_csv()


def test_a_design_file_gives_the_bundled_scans_exact_fill(prepared, tmp_path):
    """The oracle: the bundled scan's generator knows its fill and under-break to the arch."""
    design = tmp_path / "design.json"
    design.write_text(json.dumps({"arch": {"span_m": 5, "wall_height_m": 2.5, "rise_m": 1.5}}))
    r = spray_scan(prepared, design=str(design))
    th = r.to_dict()["thickness"]
    known = syn.bundled_scan()
    assert th["fill_m3"] == pytest.approx(known.fill_m3, rel=0.01)
    assert th["underbreak_m3"] == pytest.approx(known.underbreak_m3, rel=0.02)
    assert r.design_note.startswith("design profile: arch")


def test_a_file_a_scan_and_a_prepared_scan_give_the_same_plan(report, prepared):
    from_file = spray_scan(str(SCAN), resolution_m=0.2)
    from_scan = spray_scan(load_scan(SCAN), resolution_m=0.2)
    for r in (from_file, from_scan):
        assert r.prepared.grid.shape == prepared.grid.shape
        assert np.array_equal(r.prepared.grid.occupancy, prepared.grid.occupancy)
        np.testing.assert_array_equal(r.path_m, report.path_m)
        assert r.to_dict()["time_s"] == report.to_dict()["time_s"]


def test_the_robot_changes_the_route(report, prepared):
    big = RobotParams(radius_m=0.6)
    r = spray_scan(prepared, robot=big)
    assert r.problem.robot == big and r.plan.footprint_clear
    g = prepared.grid.resolve_unknown("obstacle")
    assert float(np.min(g.clearance_at(r.path_m))) > 0.6
    assert not np.array_equal(r.path_m, report.path_m)
    with pytest.raises(PlanningError, match="^no cell of the map has room for a robot of radius 3.00 m"):
        spray_scan(prepared, robot=RobotParams(radius_m=3.0))  # wider than the roadway


def test_a_given_path_is_sprayed_as_given(prepared):
    path = np.array([[1.0, 0.0], [15.0, 0.0]])
    r = spray_scan(prepared, path_m=path)
    assert r.plan is None
    np.testing.assert_array_equal(r.path_m, path)
    assert r.problem.start == tuple(int(v) for v in prepared.grid.world_to_cell(path[0]))


@pytest.mark.parametrize("kw, msg", [
    (dict(path_m=np.zeros((2, 2)), start=(1, 1)), r"^give either path_m or start/goal, not both$"),
    (dict(resolution_m=0.0), r"^resolution_m must be a positive number of metres, got 0\.0$"),
    (dict(resolution_m=float("nan")), r"^resolution_m must be a positive number of metres"),
])
def test_bad_arguments_are_one_line_value_errors(kw, msg):
    with pytest.raises(ValueError, match=msg):
        spray_scan(str(SCAN), **kw)


def test_the_cli_spray_scan_goes_through_the_door(tmp_path, capsys, monkeypatch, prepared):
    import spraypath.core.api as api
    from spraypath.studio.cli import main

    calls = []
    real = api.spray_scan

    def spy(*a, **kw):
        calls.append(kw)
        return real(*a, **kw)

    monkeypatch.setattr(api, "spray_scan", spy)
    rc = main(["spray", str(SCAN), "--resolution", "0.2", "--robot-radius", "0.5", "--out", str(tmp_path / "s.json")])
    err = capsys.readouterr().err
    assert rc == 0, err
    assert len(calls) == 1 and calls[0]["robot"].radius_m == 0.5
    doc = json.loads((tmp_path / "s.json").read_text())
    door = real(prepared, robot=RobotParams(radius_m=0.5))
    assert doc["time_s"] == pytest.approx(door.to_dict()["time_s"]) and doc["path_m"] == door.to_dict()["path_m"]


def test_the_studio_scan_tab_sprays_for_the_tabs_robot(tmp_path):
    """The Scan tab's coverage (the pipeline's own route on the scan's grid) is planned for the
    Robot section's robot: a wider robot, a route that keeps more clearance."""
    from spraypath.studio.app import StudioApp
    from spraypath.studio.testing import FakeClient, wait_for

    app = StudioApp(str(SCAN), port=0, workspace=tmp_path / "ws", verbose=False, plan_on_connect=False,
                    session_lookup_timeout_s=1.0)
    c = None
    try:
        c = FakeClient(app.port)
        s = wait_for(lambda: list(app.sessions.values())[:1])[0]
        wait_for(lambda: "ready" in s.extras)
        panel = s.extras["scan"]
        routes = {}
        for radius in (0.4, 0.6):
            s.set_robot(RobotParams(radius_m=radius))
            panel.spray = None
            assert panel.compute_coverage(use_plan=False) is not None
            sp = wait_for(lambda: panel.spray, 180)
            assert sp.plan is not None and sp.plan.problem.robot.radius_m == radius and sp.plan.footprint_clear
            g = sp.prepared.grid.resolve_unknown("obstacle")
            assert float(np.min(g.clearance_at(sp.path_m))) > radius
            routes[radius] = sp.path_m
        assert not np.array_equal(routes[0.4], routes[0.6])
    finally:
        if c is not None:
            c.close()
        app.stop()
