"""The one grid -> map frame serializer (core.frames), against a hand-written rotation and
translation, and every exporter against it on a map whose origin has a yaw."""

from __future__ import annotations

import csv
import io
import json
import math

import numpy as np
import pytest

from spraypath.core.frames import MapFrame, MapPath, path_in_map_frame, wrap_angle_rad
from spraypath.core.grid import GridMap


def _oracle_points(xy: np.ndarray, ox: float, oy: float, yaw: float) -> np.ndarray:
    """Map_server's frame written out by hand: p_map = o + R(yaw) (p_grid - o), one point at a time."""
    out = []
    for x, y in np.asarray(xy, float).reshape(-1, 2):
        dx, dy = x - ox, y - oy
        out.append((ox + math.cos(yaw) * dx - math.sin(yaw) * dy, oy + math.sin(yaw) * dx + math.cos(yaw) * dy))
    return np.array(out).reshape(-1, 2)


def _same_angle(a, b, tol: float = 1e-9) -> bool:
    d = (np.asarray(a, float) - np.asarray(b, float) + math.pi) % (2 * math.pi) - math.pi
    return bool(np.all(np.abs(d) <= tol))


@pytest.mark.parametrize("seed", range(8))
def test_map_frame_matches_a_hand_written_rotation(seed):
    rng = np.random.default_rng(seed)
    ox, oy = rng.uniform(-50, 50, 2)
    yaw = float(rng.uniform(-math.pi, math.pi))
    f = MapFrame(float(ox), float(oy), yaw)
    pts = rng.uniform(-20, 80, (25, 2))
    np.testing.assert_allclose(f.points(pts), _oracle_points(pts, ox, oy, yaw), atol=1e-9)
    np.testing.assert_allclose(f.points(pts[3]), _oracle_points(pts[3], ox, oy, yaw)[0], atol=1e-9)  # one point
    np.testing.assert_allclose(f.points_to_grid(f.points(pts)), pts, atol=1e-9)  # round trip map -> grid
    np.testing.assert_allclose(f.points(f.points_to_grid(pts)), pts, atol=1e-9)
    # distances are kept (a rigid motion) and the origin is fixed
    q = f.points(pts)
    np.testing.assert_allclose(np.hypot(*(q[1:] - q[:-1]).T), np.hypot(*(pts[1:] - pts[:-1]).T), atol=1e-9)
    np.testing.assert_allclose(f.points([ox, oy]), [ox, oy], atol=1e-12)
    h = rng.uniform(-10, 10, 25)
    mh = np.asarray(f.headings(h))
    assert np.all(mh >= -math.pi) and np.all(mh < math.pi)
    assert _same_angle(mh, h + yaw)
    # a heading is a direction on the ground: a unit step along it turns with the points
    step = np.column_stack([np.cos(h), np.sin(h)])
    turned = f.points(pts + step) - f.points(pts)
    np.testing.assert_allclose(turned, np.column_stack([np.cos(mh), np.sin(mh)]), atol=1e-9)
    poses = f.poses(np.column_stack([pts, h]))
    np.testing.assert_allclose(poses[:, :2], q, atol=1e-12)
    assert _same_angle(poses[:, 2], mh, 1e-12)


def test_zero_yaw_is_the_identity_copy():
    f = MapFrame(3.0, -2.0, 0.0)
    p = np.array([[1.0, 2.0], [4.5, -1.0]])
    out = f.points(p)
    np.testing.assert_array_equal(out, p)
    out[0, 0] = 99.0
    assert p[0, 0] == 1.0  # a copy, never the caller's array


def test_wrap_angle():
    assert wrap_angle_rad(math.pi) == pytest.approx(-math.pi)
    assert wrap_angle_rad(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert isinstance(wrap_angle_rad(0.5), float)


@pytest.mark.parametrize("seed", range(4))
def test_path_in_map_frame_headings_follow_the_rotation(seed):
    rng = np.random.default_rng(100 + seed)
    g = GridMap(np.zeros((30, 40), bool), resolution=0.25, origin=tuple(rng.uniform(-5, 5, 2)),
                yaw_rad=float(rng.uniform(-3, 3)))
    pts = np.cumsum(rng.uniform(-0.5, 1.0, (12, 2)), axis=0) + 1.0
    mp = path_in_map_frame(g, pts)
    np.testing.assert_allclose(mp.points_m, _oracle_points(pts, *g.origin, g.yaw_rad), atol=1e-9)
    d = np.diff(pts, axis=0)
    grid_heading = np.r_[np.arctan2(d[:, 1], d[:, 0]), math.atan2(d[-1, 1], d[-1, 0])]
    assert _same_angle(mp.yaw_rad, grid_heading + g.yaw_rad)  # the origin's yaw added to the heading
    given = rng.uniform(-math.pi, math.pi, len(pts))
    assert _same_angle(path_in_map_frame(g, pts, yaw_rad=given).yaw_rad, given + g.yaw_rad)
    with pytest.raises(ValueError, match="one heading per point"):
        path_in_map_frame(g, pts, yaw_rad=given[:-1])


# ------------------------------------------------------------------ every exporter on a yawed map
YAW = 0.7


@pytest.fixture(scope="module")
def yawed():
    """A small roadway with a yawed, shifted origin, planned once by the front door (pipeline)."""
    from spraypath.core.api import Problem, plan

    occ = np.zeros((24, 60), bool)
    occ[:3, :] = occ[-3:, :] = True
    occ[8:16, 25:30] = True
    g = GridMap(occ, resolution=0.2, origin=(12.5, -3.0), yaw_rad=YAW)
    rep = plan(Problem(g, (4, 12), (55, 12), planner="pipeline"))
    assert rep.success
    return g, rep


def test_plan_document_uses_the_serializer(yawed):
    g, rep = yawed
    d = rep.to_dict()
    assert d["frame"]["origin"] == [12.5, -3.0, YAW]
    np.testing.assert_allclose(d["points_m"], _oracle_points(rep.path.points_m, 12.5, -3.0, YAW), atol=1e-9)
    np.testing.assert_allclose(d["points_m"], rep.path.in_map_frame().points_m, atol=1e-12)
    np.testing.assert_allclose(d["smoothed_m"], path_in_map_frame(g, rep.curve_m).points_m, atol=1e-12)
    mp = path_in_map_frame(g, rep.poses_m[:, :2], yaw_rad=rep.poses_m[:, 2])
    poses = np.asarray(d["poses_m"])
    np.testing.assert_allclose(poses[:, :2], mp.points_m, atol=1e-12)
    assert _same_angle(poses[:, 2], mp.yaw_rad, 1e-12)
    # and back: the reader of a plan file gives the grid-frame curve
    back = g.from_map_frame(np.asarray(d["smoothed_m"]))
    np.testing.assert_allclose(back, rep.curve_m, atol=1e-9)


def test_path_exports_agree_with_the_serializer(yawed):
    from spraypath.core.export import path_to_csv, path_to_json, path_to_ros_yaml, read_path_ros_yaml

    g, rep = yawed
    mp = path_in_map_frame(g, rep.followed_m)
    rows = list(csv.DictReader(io.StringIO(path_to_csv(mp))))
    np.testing.assert_allclose([[float(r["x_m"]), float(r["y_m"])] for r in rows], mp.points_m, atol=2e-6)
    assert _same_angle([float(r["yaw_rad"]) for r in rows], mp.yaw_rad, 2e-6)
    doc = json.loads(path_to_json(mp))
    np.testing.assert_allclose(doc["points_m"], mp.points_m, atol=2e-6)
    assert _same_angle(doc["yaw_rad"], mp.yaw_rad, 2e-6)
    text = path_to_ros_yaml(mp)
    np.testing.assert_allclose(read_path_ros_yaml(text), mp.points_m, atol=2e-6)
    zs = [float(line.split(":")[1]) for line in text.splitlines() if line.startswith("      z: ") and "." in line]
    ws = [float(line.split(":")[1]) for line in text.splitlines() if line.startswith("      w: ")]
    qz = np.asarray(zs[1::2])  # position z, then orientation z, per pose
    assert _same_angle(2 * np.arctan2(qz, np.asarray(ws)), mp.yaw_rad, 1e-6)


def test_map_path_is_accepted_by_the_bag_path_message():
    from spraypath.core.io.rosbag import path_msg

    pytest.importorskip("rosbags")
    mp = MapPath(points_m=np.array([[0.0, 0.0], [1.0, 0.0]]), yaw_rad=np.array([0.3, -0.2]))
    msg = path_msg(mp, stamp_ns=0)
    yaw = [2 * math.atan2(p.pose.orientation.z, p.pose.orientation.w) for p in msg.poses]
    assert yaw == pytest.approx([0.3, -0.2])


def _bag_messages(bag) -> dict:
    from rosbags.highlevel import AnyReader

    out: dict = {}
    with AnyReader([bag]) as r:
        for c, _t_ns, raw in r.messages():
            out.setdefault(c.topic, []).append(r.deserialize(raw, c.msgtype))
    return out


def test_plan_bag_agrees_with_the_serializer(yawed, tmp_path):
    pytest.importorskip("rosbags")
    from spraypath.core.export_bag import write_plan_bag

    g, rep = yawed
    write_plan_bag(tmp_path / "plan", g, curve_m=rep.followed_m, cells=rep.path.cells)
    msgs = _bag_messages(tmp_path / "plan")
    for topic, pts in (("/plan", rep.followed_m), ("/plan_cells", rep.path.points_m)):
        (msg,) = msgs[topic]
        mp = path_in_map_frame(g, pts)
        got = np.array([[p.pose.position.x, p.pose.position.y] for p in msg.poses])
        yaw = np.array([2 * math.atan2(p.pose.orientation.z, p.pose.orientation.w) for p in msg.poses])
        np.testing.assert_allclose(got, mp.points_m, atol=1e-9)
        assert _same_angle(yaw, mp.yaw_rad, 1e-9)


@pytest.fixture(scope="module")
def yawed_track(yawed):
    from spraypath.core.api import Problem, track

    g, _ = yawed
    return g, track(Problem(g, (4, 12), (55, 12)), seed=1)


def test_track_document_and_bag_agree_with_the_serializer(yawed_track, tmp_path):
    pytest.importorskip("rosbags")
    from spraypath.core.export_bag import write_track_bag

    g, tr = yawed_track
    res = tr.result
    assert res is not None and len(res.trajectory) > 5
    traj = np.asarray(res.trajectory, np.float64)  # grid frame: t, x, y, yaw, v, omega
    want = MapFrame.of(g).poses(traj[:, 1:4])
    np.testing.assert_allclose(want[:, :2], _oracle_points(traj[:, 1:3], 12.5, -3.0, YAW), atol=1e-9)
    rows = np.asarray(tr.to_dict()["trajectory"]["rows"], np.float64)
    np.testing.assert_allclose(rows[:, 1:3], want[:, :2], atol=1e-5)
    assert _same_angle(rows[:, 3], want[:, 2], 1e-5)
    write_track_bag(tmp_path / "run", g, tr.run)
    odom = _bag_messages(tmp_path / "run")["/odom"]
    got = np.array([[m.pose.pose.position.x, m.pose.pose.position.y,
                     2 * math.atan2(m.pose.pose.orientation.z, m.pose.pose.orientation.w)] for m in odom])
    np.testing.assert_allclose(got[:, :2], want[:, :2], atol=1e-9)
    assert _same_angle(got[:, 2], want[:, 2], 1e-9)


def test_spray_document_agrees_with_the_serializer(yawed):
    from spraypath.core.api import Problem, spray

    g, rep = yawed
    sr = spray(Problem(g, (4, 12), (55, 12)), path_m=rep.followed_m)
    d = sr.to_dict()
    assert d["frame"]["origin"] == [12.5, -3.0, YAW]
    poses = np.asarray(sr.coverage.poses, np.float64)  # grid frame, resampled along the path
    np.testing.assert_allclose(d["path_m"], _oracle_points(poses[:, :2], 12.5, -3.0, YAW), atol=2e-4)
    assert sr.stations.stations
    for st, row in zip(sr.stations.stations, d["stations"]):
        np.testing.assert_allclose([row["x_m"], row["y_m"]], _oracle_points([st.x_m, st.y_m], 12.5, -3.0, YAW)[0],
                                   atol=1e-9)
        assert _same_angle(row["yaw_rad"], st.yaw_rad + YAW)


def test_studio_exports_agree_with_the_serializer():
    from spraypath.core.export import read_path_csv
    from spraypath.studio.panels.export import WHICH, export_file
    from spraypath.studio.plan_service import PlanRequest, run_plan
    from spraypath.studio.session import MapState, Session

    occ = np.zeros((40, 60), bool)
    occ[:3, :] = occ[-3:, :] = True
    occ[17:23, 28:32] = True
    g = GridMap(occ, resolution=0.1, origin=(2.0, 3.0), yaw_rad=-1.2)
    sess = Session(MapState(g, (8, 20), (52, 20)), session_id="framestest01")
    sess.plan = run_plan(PlanRequest("pipeline", g, (8, 20), (52, 20)))
    assert sess.plan.success
    for which, grid_pts in ((WHICH[0], sess.plan.path_m), (WHICH[1], sess.plan.raw_path_m)):
        mp = path_in_map_frame(g, grid_pts)
        text = export_file(sess, "csv", which)[1].decode()
        np.testing.assert_allclose(read_path_csv(text), mp.points_m, atol=2e-6)
        yaw = [float(r["yaw_rad"]) for r in csv.DictReader(io.StringIO(text))]
        assert _same_angle(yaw, mp.yaw_rad, 2e-6)
        doc = json.loads(export_file(sess, "json", which)[1])
        np.testing.assert_allclose(doc["points_m"], mp.points_m, atol=2e-6)
        assert _same_angle(doc["yaw_rad"], mp.yaw_rad, 2e-6)
