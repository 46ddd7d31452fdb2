"""Spraying with a rectangular robot (issue 26, item 5): the boom pivot follows from the footprint
and each pose's heading, and the stand-off pass keeps the footprint polygon's clearance above the
margin at every pose (checked by the independent oracle of tests/test_footprint_polygon.py)."""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest

from spraypath import core
from spraypath.core.api import spray
from spraypath.core.robot import RobotParams
from spraypath.core.safety.oriented import footprint_endpoints
from spraypath.core.spray import SprayParams, nozzle_points, spray_coverage
from spraypath.core.spray.coverage import boom_pivot_m
from spraypath.studio.cli import main
from tests.test_footprint_polygon import CARRIER, oracle_pose_clearance

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


@pytest.fixture(scope="module")
def tunnel_pass():
    grid = core.load_map("tunnel:7")
    s, g = footprint_endpoints(grid, robot=CARRIER)
    return grid, s, g, spray(grid, s, g, robot=CARRIER, route="standoff")


def _oracle_margin_ok(grid, robot, poses) -> list:
    """The poses the oracle finds closer than the margin to an obstacle square (or off the map)."""
    m_cells = robot.margin_m / grid.resolution
    bad = []
    for q in poses:
        d = oracle_pose_clearance(grid, robot, q, pad=m_cells + 1.0)
        if not d >= m_cells - 1e-9:
            bad.append((q, d))
    return bad


def test_the_pivot_against_a_hand_computation_for_a_few_headings():
    """The 2 m x 1 m body turning 0.3 m behind its centre (offset -0.3): its front edge is 1.3 m ahead
    of the rotation centre, the pivot 0.3 m behind that and 0.2 m left: (1.0, 0.2) in the body frame,
    turned with the heading; the disc's is (boom_forward_m, boom_lateral_m) whatever its radius."""
    rb = RobotParams(length_m=2.0, width_m=1.0, offset_m=-0.3)
    p = SprayParams(boom_lateral_m=0.2)
    assert boom_pivot_m(p, rb) == pytest.approx((1.0, 0.2))
    poses = np.array([[5.0, 5.0, 0.0], [5.0, 5.0, math.pi / 2], [5.0, 5.0, math.pi], [2.0, 3.0, math.pi / 4],
                      [0.0, 0.0, -math.pi / 2]])
    r2 = math.sqrt(0.5)
    hand = np.array([[6.0, 5.2], [4.8, 6.0], [4.0, 4.8], [2.0 + 0.8 * r2, 3.0 + 1.2 * r2], [0.2, -1.0]])
    assert nozzle_points(poses, p, rb) == pytest.approx(hand, abs=1e-12)
    # the default: 0.3 m behind the front of the 1 m x 2 m carrier turning about its centre
    assert boom_pivot_m(SprayParams(), CARRIER) == pytest.approx((0.7, 0.0))
    for r in (0.3, 0.6):
        assert boom_pivot_m(SprayParams(), RobotParams(radius_m=r)) == pytest.approx((0.3, 0.0))


@pytest.mark.parametrize("kw,msg", [(dict(boom_setback_m=2.0), "boom_setback_m 2 m must be less than its length"),
                                    (dict(boom_lateral_m=0.5), r"\|boom_lateral_m\| 0.5 m less than half its width")])
def test_a_pivot_off_the_body_is_one_line(kw, msg):
    with pytest.raises(ValueError, match=msg) as e:
        boom_pivot_m(SprayParams(**kw), CARRIER)
    assert "\n" not in str(e.value)
    grid = core.load_map("tunnel:7")
    with pytest.raises(ValueError, match=msg):  # the front door, before any planning
        spray(grid, (10, 30), (20, 30), robot=CARRIER, params=SprayParams(**kw))


def test_the_coverage_changes_because_the_pivot_moved():
    """The same path and poses for the disc and the rectangle: the figures differ, and the
    rectangle's are exactly those of a disc whose pivot is put where the rectangle's is (so the
    pivot, nothing else, made the difference)."""
    grid = core.load_map("tunnel:7")
    path = core.plan(grid, planner="pipeline").followed_m
    disc = spray_coverage(grid, path, robot=RobotParams())
    rect = spray_coverage(grid, path, robot=CARRIER)
    moved = spray_coverage(grid, path, params=SprayParams(boom_forward_m=0.7), robot=RobotParams())
    assert np.array_equal(disc.poses, rect.poses)
    assert rect.nozzle_m - disc.nozzle_m == pytest.approx(0.4 * np.column_stack([np.cos(disc.poses[:, 2]),
                                                                                 np.sin(disc.poses[:, 2])]))
    assert not np.array_equal(disc.covered, rect.covered)
    assert (disc.area_coverage, disc.good_area_fraction) != (rect.area_coverage, rect.good_area_fraction)
    assert np.array_equal(rect.covered, moved.covered) and rect.area_coverage == moved.area_coverage
    assert rect.pivot_body_m == (0.7, 0.0) and disc.pivot_body_m == (0.3, 0.0)
    assert rect.footprint == CARRIER.describe_footprint()


def test_the_standoff_pass_keeps_every_pose_of_the_rectangle_clear_on_the_tunnel(tunnel_pass):
    """The bundled tunnel (0.2 m cells), the 1 m x 2 m carrier: every pose of the pass (turns in
    place included) keeps the margin by the oracle, the route is a differential drive's (each step
    along the heading or a turn in place), and it sprays better than the transit path."""
    grid, s, g, rep = tunnel_pass
    res = rep.passed
    q = np.asarray(res.poses_m)
    assert res.clearance == "polygon" and res.min_clearance_m >= CARRIER.margin_m
    chk = grid.resolve_unknown("obstacle")
    assert not _oracle_margin_ok(chk, CARRIER, q)
    # the oracle can fail: the same poses pushed 0.6 m sideways meet the rib somewhere
    side = q.copy()
    side[:, 0] -= 0.6 * np.sin(q[:, 2])
    side[:, 1] += 0.6 * np.cos(q[:, 2])
    assert _oracle_margin_ok(chk, CARRIER, side[::5])
    d = np.diff(q[:, :2], axis=0)
    step = np.hypot(d[:, 0], d[:, 1])
    moving = step > 1e-9
    ang = np.arctan2(d[moving, 1], d[moving, 0])
    # a move heads along both its poses' headings (within 15 degrees), else it is a turn in place
    dev = np.maximum(np.abs(np.angle(np.exp(1j * (ang - q[:-1][moving, 2])))),
                     np.abs(np.angle(np.exp(1j * (ang - q[1:][moving, 2])))))
    assert np.max(dev) <= math.radians(15) + 1e-9
    turns = ~moving
    assert turns.sum() >= 2 and res.kinks == 0  # turned round in place at the far end
    # out and back: the route ends near where it started, heading the other way
    assert np.hypot(*(q[-1, :2] - q[0, :2])) < 3.0
    assert abs(np.angle(np.exp(1j * (q[-1, 2] - q[0, 2])))) > math.radians(120)
    # the coverage is from the real pivots of the route's poses
    cov = rep.coverage
    assert cov.nozzle_m == pytest.approx(nozzle_points(cov.poses, cov.params, CARRIER))
    t = res.transit
    assert cov.good_area_fraction > t.good_area_fraction and cov.area_coverage >= t.area_coverage - 0.02


def test_the_standoff_pass_on_a_5cm_slam_map(ros_maps_dir):
    """The 5 cm depot SLAM map (unknown cells as obstacles): every pose keeps the margin by our exact
    check and by the oracle, and the pass sprays better than the transit path."""
    from spraypath.core.spray.pass_oriented import pose_clearance_m

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        grid = core.load_map(str(ros_maps_dir / "depot.yaml"))
    assert grid.resolution == pytest.approx(0.05)
    s, g = footprint_endpoints(grid, robot=CARRIER)
    rep = spray(grid, s, g, robot=CARRIER, route="standoff")
    q = np.asarray(rep.passed.poses_m)
    chk = grid.resolve_unknown("obstacle")
    exact = pose_clearance_m(chk, CARRIER, q)
    assert exact.min() >= CARRIER.margin_m and rep.passed.min_clearance_m == pytest.approx(exact.min())
    assert not _oracle_margin_ok(chk, CARRIER, q)
    assert rep.coverage.good_area_fraction > rep.passed.transit.good_area_fraction


def test_the_cli_sprays_a_rectangle_on_the_standoff_pass(tmp_path, tunnel_pass, capsys):
    grid, s, g, rep = tunnel_pass
    out = tmp_path / "pass.json"
    argv = ["spray", "tunnel:7", "--start", f"{s[0]},{s[1]}", "--goal", f"{g[0]},{g[1]}", "--robot-length", "2.0",
            "--robot-width", "1.0"]
    assert main([*argv, "--pass", "standoff", "--out", str(out)]) == 0
    d = json.loads(out.read_text())
    c = d["compare"]
    assert d["route"] == "standoff" and c["clearance"] == "polygon" and c["min_clearance_m"] >= 0.1
    assert d["footprint"] == CARRIER.describe_footprint() and d["boom_pivot_body_m"] == pytest.approx([0.7, 0.0])
    poses = np.asarray(c["poses_m"])
    assert poses.shape[1] == 3 and len(poses) == len(rep.passed.poses_m)
    # each station's pivot: 0.7 m ahead along its heading (the tunnel's map frame is the grid's)
    for st in d["stations"]:
        assert st["pivot_m"] == pytest.approx([st["x_m"] + 0.7 * math.cos(st["yaw_rad"]),
                                               st["y_m"] + 0.7 * math.sin(st["yaw_rad"])], abs=2e-4)
    capsys.readouterr()
    # bad footprint or boom: one line, exit 2
    for bad in (["--robot-length", "0", "--robot-width", "1.0"], ["--robot-length", "2.0"],
                ["--robot-length", "2.0", "--robot-width", "1.0", "--boom-setback-m", "2.5"]):
        argv2 = ["spray", "tunnel:7", "--pass", "standoff", *bad]
        assert main(argv2) == 2
        err = capsys.readouterr().err.strip()
        assert err and "\n" not in err, err


def test_the_studio_sprays_a_rectangle_on_the_standoff_pass(tunnel_pass):
    from spraypath.studio.panels.spray import compute_spray

    grid, s, g, rep = tunnel_pass
    path = rep.plan.followed_m
    run = compute_spray(grid, path, SprayParams(), "standoff", robot=CARRIER)
    assert run.pass_result.clearance == "polygon" and run.pass_result.min_clearance_m >= CARRIER.margin_m
    assert run.report["compare"]["clearance"] == "polygon"
    assert run.coverage.pivot_body_m == (0.7, 0.0)
