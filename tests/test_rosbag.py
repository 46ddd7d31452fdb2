"""ROS 2 bags in and out (core.io.rosbag, core.export_bag, ``--map-topic``/``--out-bag``).

Oracles: bags written with ``rosbags`` directly (not our writer) from map_server's own rules on the
real Nav2 maps, compared with ``core.io``'s YAML+PGM loader; ROS's definition of the OccupancyGrid
frame written out by hand; every message we write deserialised with a fresh ROS 2 Humble
typestore and its type hash checked against Humble's.
"""

from __future__ import annotations

import math
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rosbags")

from rosbags.rosbag2 import Reader, StoragePlugin, Writer  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

from spraypath.core.grid import GridMap  # noqa: E402
from spraypath.core.io import MapFormatError, load_map, load_ros_map  # noqa: E402
from spraypath.core.io import rosbag as rb  # noqa: E402
from spraypath.studio.cli import main  # noqa: E402

HUMBLE = get_typestore(Stores.ROS2_HUMBLE)
T = HUMBLE.types


def run(capsys, *argv):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


# ------------------------------------------------------------------ raw messages built with rosbags only
def raw_grid_msg(data, w, h, *, res=0.05, origin=(0.0, 0.0), quat=(0.0, 0.0, 0.0, 1.0), frame="map", sec=1):
    """An OccupancyGrid built from the rosbags Humble classes directly (no spraypath code)."""
    Time = T["builtin_interfaces/msg/Time"]
    hdr = T["std_msgs/msg/Header"](stamp=Time(sec=sec, nanosec=0), frame_id=frame)
    pose = T["geometry_msgs/msg/Pose"](
        position=T["geometry_msgs/msg/Point"](x=float(origin[0]), y=float(origin[1]), z=0.0),
        orientation=T["geometry_msgs/msg/Quaternion"](x=quat[0], y=quat[1], z=quat[2], w=quat[3]),
    )
    info = T["nav_msgs/msg/MapMetaData"](map_load_time=Time(sec=sec, nanosec=0), resolution=float(res),
                                         width=int(w), height=int(h), origin=pose)
    return T["nav_msgs/msg/OccupancyGrid"](header=hdr, info=info, data=np.asarray(data, dtype=np.int8).reshape(-1))


def write_raw_bag(path: Path, messages, *, storage=StoragePlugin.MCAP):
    """``messages``: (topic, msgtype, msg, t_ns). Written with the rosbags Writer directly."""
    with Writer(path, version=8, storage_plugin=storage) as w:
        conns = {}
        for topic, msgtype, msg, t_ns in messages:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype, typestore=HUMBLE)
            w.write(conns[topic], t_ns, HUMBLE.serialize_cdr(msg, msgtype))
    return path


def yaw_quat(yaw):
    return (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))


def ros_cell_centre(origin, yaw, res, x, y):
    """ROS's definition: cell (x, y)'s centre is the origin pose applied to ((x + .5) res, (y + .5) res)."""
    c, s = math.cos(yaw), math.sin(yaw)
    lx, ly = (x + 0.5) * res, (y + 0.5) * res
    return np.array([origin[0] + c * lx - s * ly, origin[1] + s * lx + c * ly])


# ------------------------------------------------------------------ reading semantics
def test_data_is_row_major_from_cell_00_without_a_flip(tmp_path):
    # 3 x 2: row y = 0 is data[0:3], row y = 1 is data[3:6]
    msg = raw_grid_msg([100, 0, -1, 0, 0, 100], 3, 2, res=0.5, origin=(2.0, -1.0))
    bag = write_raw_bag(tmp_path / "b", [("/map", "nav_msgs/msg/OccupancyGrid", msg, 10**9)])
    g = load_map(bag)
    assert g.shape == (2, 3) and g.resolution == 0.5 and g.origin == (2.0, -1.0) and g.yaw_rad == 0.0
    assert g.occupancy.tolist() == [[True, False, False], [False, False, True]]
    assert g.unknown.tolist() == [[False, False, True], [False, False, False]]
    assert g.meta["frame_id"] == "map" and g.meta["bag"]["topic"] == "/map"
    np.testing.assert_allclose(g.cell_to_grid_m((2, 1)), [2.0 + 2.5 * 0.5, -1.0 + 1.5 * 0.5])


def test_probabilities_are_thresholded_like_map_server_trinary(tmp_path):
    values = np.array(list(range(0, 101)) + [-1, -2, -128, 101, 127], dtype=np.int16)
    msg = raw_grid_msg(values.astype(np.int8), len(values), 1)
    bag = write_raw_bag(tmp_path / "b", [("/map", "nav_msgs/msg/OccupancyGrid", msg, 10**9)])
    g = load_map(bag)
    p = values / 100.0
    valid = (values >= 0) & (values <= 100)
    want_occ = valid & (p > 0.65)
    want_free = valid & (p < 0.25)
    assert g.occupancy[0].tolist() == want_occ.tolist()
    assert g.unknown[0].tolist() == (~want_occ & ~want_free).tolist()
    assert not g.occupancy[0, 65] and g.occupancy[0, 66] and g.unknown[0, 25] and not g.unknown[0, 24]
    # other thresholds, as map_server's parameters
    g2 = rb.load_bag_map(bag, occupied_thresh=0.5, free_thresh=0.1)
    assert g2.occupancy[0].tolist() == (valid & (p > 0.5)).tolist()
    assert (~g2.occupancy[0] & ~g2.unknown[0]).tolist() == (valid & (p < 0.1)).tolist()
    # unknown read as free on request
    g3 = load_map(bag, unknown_is_obstacle=False)
    assert not g3.has_unknown and g3.occupancy[0].tolist() == want_occ.tolist()
    with pytest.raises(MapFormatError, match="free_thresh"):
        rb.load_bag_map(bag, occupied_thresh=0.2, free_thresh=0.3)


@pytest.mark.parametrize("yaw", [0.0, 0.7, -2.5, math.pi])
def test_origin_yaw_comes_from_the_quaternion_and_frames_match_ros(tmp_path, yaw):
    msg = raw_grid_msg(np.zeros(12), 4, 3, res=0.25, origin=(1.0, 2.0), quat=yaw_quat(yaw), frame="odom")
    bag = write_raw_bag(tmp_path / "b", [("/map", "nav_msgs/msg/OccupancyGrid", msg, 10**9)])
    g = load_map(bag)
    assert math.isclose(math.cos(g.yaw_rad), math.cos(yaw), abs_tol=1e-12)
    assert math.isclose(math.sin(g.yaw_rad), math.sin(yaw), abs_tol=1e-12)
    assert g.meta["frame_id"] == "odom"
    for x, y in [(0, 0), (3, 0), (1, 2), (3, 2)]:
        np.testing.assert_allclose(g.to_map_frame(g.cell_to_grid_m((x, y))), ros_cell_centre((1.0, 2.0), yaw, 0.25, x, y),
                                   atol=1e-12)


def test_tilted_or_zero_quaternion_is_rejected(tmp_path):
    tilt = (math.sin(0.1), 0.0, 0.0, math.cos(0.1))
    bag = write_raw_bag(tmp_path / "t", [("/map", "nav_msgs/msg/OccupancyGrid", raw_grid_msg([0, 0], 2, 1, quat=tilt), 10**9)])
    with pytest.raises(MapFormatError, match="tilted"):
        load_map(bag)
    bag = write_raw_bag(tmp_path / "z", [("/map", "nav_msgs/msg/OccupancyGrid", raw_grid_msg([0, 0], 2, 1, quat=(0, 0, 0, 0)), 10**9)])
    with pytest.raises(MapFormatError, match="not a rotation quaternion"):
        load_map(bag)
    # a non-unit quaternion about z is normalised
    bag = write_raw_bag(tmp_path / "n", [("/map", "nav_msgs/msg/OccupancyGrid",
                                          raw_grid_msg([0, 0], 2, 1, quat=(0, 0, 2 * math.sin(0.3), 2 * math.cos(0.3))), 10**9)])
    assert math.isclose(load_map(bag).yaw_rad, 0.6)


def test_malformed_grid_messages(tmp_path):
    bad = raw_grid_msg([0, 0, 0], 2, 2)  # 3 values for 4 cells
    bag = write_raw_bag(tmp_path / "b", [("/map", "nav_msgs/msg/OccupancyGrid", bad, 10**9)])
    with pytest.raises(MapFormatError, match="data holds 3 values but width x height = 2 x 2 = 4"):
        load_map(bag)
    bag = write_raw_bag(tmp_path / "e", [("/map", "nav_msgs/msg/OccupancyGrid", raw_grid_msg([], 0, 0), 10**9)])
    with pytest.raises(MapFormatError, match="empty"):
        load_map(bag)
    bag = write_raw_bag(tmp_path / "r", [("/map", "nav_msgs/msg/OccupancyGrid", raw_grid_msg([0], 1, 1, res=0.0), 10**9)])
    with pytest.raises(MapFormatError, match="resolution"):
        load_map(bag)


def test_latest_message_by_default_and_map_time(tmp_path, capsys):
    t0 = 1_700_000_000 * 10**9
    a = raw_grid_msg([100, 0, 0, 0], 2, 2)
    b = raw_grid_msg([0, 0, 0, 100], 2, 2)
    bag = write_raw_bag(tmp_path / "b", [
        ("/scan_stamp", "std_msgs/msg/String", T["std_msgs/msg/String"](data="x"), t0),
        ("/map", "nav_msgs/msg/OccupancyGrid", a, t0 + 10**9),
        ("/map", "nav_msgs/msg/OccupancyGrid", b, t0 + 3 * 10**9),
    ])
    assert load_map(bag).occupancy[1, 1] and not load_map(bag).occupancy[0, 0]
    g = load_map(bag, map_time_s=2.0)
    assert g.occupancy[0, 0] and not g.occupancy[1, 1] and g.meta["bag"]["time_s"] == 1.0
    assert load_map(bag, map_time_s=3.0).occupancy[1, 1]
    with pytest.raises(MapFormatError, match=r"no '/map' message at or before 0.5 s; the first is at 1.000 s"):
        load_map(bag, map_time_s=0.5)
    rc, out, err = run(capsys, "convert", bag, tmp_path / "m.npz", "--map-time", "1.5")
    assert rc == 0 and err == ""
    assert load_map(tmp_path / "m.npz").occupancy[0, 0]


def test_map_topic_picks_among_several_grids(tmp_path):
    a = raw_grid_msg([100, 0], 2, 1)
    b = raw_grid_msg([0, 100], 2, 1)
    bag = write_raw_bag(tmp_path / "b", [("/map", "nav_msgs/msg/OccupancyGrid", a, 10**9),
                                         ("/global_costmap/costmap", "nav_msgs/msg/OccupancyGrid", b, 10**9)])
    assert rb.grid_topics(bag) == ["/global_costmap/costmap", "/map"]
    assert load_map(bag).occupancy[0].tolist() == [True, False]
    assert load_map(bag, map_topic="/global_costmap/costmap").occupancy[0].tolist() == [False, True]


# ------------------------------------------------------------------ the real Nav2 maps
@pytest.mark.parametrize("name,yaw", [("tb3_sandbox", None), ("depot", None), ("warehouse", None), ("tb3_sandbox", 0.4)])
@pytest.mark.parametrize("storage", [StoragePlugin.MCAP, StoragePlugin.SQLITE3])
def test_real_nav2_maps_in_a_bag_read_as_their_yaml(tmp_path, ros_maps_dir, name, yaw, storage):
    if name == "warehouse" and storage == StoragePlugin.SQLITE3:
        pytest.skip("one storage is enough for the 1.7 M cell map")
    import yaml
    from PIL import Image

    src = ros_maps_dir / f"{name}.yaml"
    doc = yaml.safe_load(src.read_text())
    if yaw is not None:  # the same map with a yawed origin
        doc["origin"][2] = yaw
        shutil.copy(ros_maps_dir / doc["image"], tmp_path / doc["image"])
        src = tmp_path / f"{name}.yaml"
        src.write_text(yaml.safe_dump(doc))
    # map_server's loadMapFromFile, trinary, written out: p = (255 - v) / 255 (negate 0), then
    # data[width * (height - row - 1) + col] for image pixel (row, col)
    assert doc.get("mode", "trinary") == "trinary" and int(doc.get("negate", 0)) == 0
    img = np.asarray(Image.open(ros_maps_dir / doc["image"]).convert("L"), dtype=np.float64)
    p = (255.0 - img) / 255.0
    value = np.where(p > doc["occupied_thresh"], 100, np.where(p < doc["free_thresh"], 0, -1)).astype(np.int8)
    data = value[::-1].reshape(-1)
    h, w = img.shape
    msg = raw_grid_msg(data, w, h, res=doc["resolution"], origin=doc["origin"][:2], quat=yaw_quat(doc["origin"][2]))
    bag = write_raw_bag(tmp_path / "bag", [("/map", "nav_msgs/msg/OccupancyGrid", msg, 10**9)], storage=storage)

    import warnings

    with warnings.catch_warnings():  # the loader may warn about SLAM grey; the message holds the same cells
        warnings.simplefilter("ignore")
        ref = load_ros_map(src)
    got = load_map(bag)
    assert got.shape == ref.shape == (h, w)
    assert np.array_equal(got.occupancy, ref.occupancy)
    assert np.array_equal(got.unknown, ref.unknown)
    assert got.resolution == ref.resolution and got.origin == ref.origin
    assert math.isclose(got.yaw_rad, ref.yaw_rad, abs_tol=1e-12)
    if name == "tb3_sandbox":
        assert got.has_unknown and got.occupancy.any()
    # and back out through our writer: the same message content
    out = tmp_path / "ours"
    with rb.BagWriter(out, storage="mcap" if storage == StoragePlugin.MCAP else "sqlite3") as b:
        b.write("/map", rb.grid_to_occupancy_grid(got, stamp_ns=10**9), 10**9, latched=True)
    back = _messages(out)["/map"][0][1]
    assert np.array_equal(np.asarray(back.data), data)
    assert math.isclose(back.info.origin.orientation.z, msg.info.origin.orientation.z, abs_tol=1e-12)


# ------------------------------------------------------------------ round trips through our writer
@pytest.mark.parametrize("storage", ["mcap", "sqlite3", "db3"])
def test_grid_bag_grid_round_trip(tmp_path, storage):
    rng = np.random.default_rng(3)
    occ = rng.random((37, 53)) < 0.25
    unk = (rng.random((37, 53)) < 0.15) & ~occ
    g = GridMap(occ, resolution=0.05, origin=(-3.25, 7.5), unknown=unk, yaw_rad=1.1, meta={"frame_id": "world"})
    with rb.BagWriter(tmp_path / "b", storage=storage) as b:
        b.write("/map", rb.grid_to_occupancy_grid(g, stamp_ns=5 * 10**9), 5 * 10**9, latched=True)
    files = sorted(p.name for p in (tmp_path / "b").iterdir())
    assert files == ["b.db3" if storage != "mcap" else "b.mcap", "metadata.yaml"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b"]  # no temporary folder left
    back = load_map(tmp_path / "b")
    assert np.array_equal(back.occupancy, g.occupancy) and np.array_equal(back.unknown, g.unknown)
    assert back.resolution == g.resolution and back.origin == g.origin
    assert math.isclose(back.yaw_rad, 1.1, abs_tol=1e-12) and back.meta["frame_id"] == "world"
    # the single storage file is a bag too
    single = load_map(next((tmp_path / "b").glob("b.*3")) if storage != "mcap" else tmp_path / "b" / "b.mcap")
    assert np.array_equal(single.occupancy, g.occupancy)
    # ROS's frame, by hand
    for x, y in [(0, 0), (52, 0), (10, 30)]:
        np.testing.assert_allclose(back.to_map_frame(back.cell_to_grid_m((x, y))),
                                   ros_cell_centre((-3.25, 7.5), 1.1, 0.05, x, y), atol=1e-9)


def test_writer_is_atomic_and_never_overwrites(tmp_path):
    g = GridMap(np.zeros((3, 3), bool))
    with pytest.raises(RuntimeError, match="boom"):
        with rb.BagWriter(tmp_path / "b") as b:
            b.write("/map", rb.grid_to_occupancy_grid(g), 1)
            raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []  # nothing half-written
    (tmp_path / "b").mkdir()
    with pytest.raises(ValueError, match="already exists"):
        rb.BagWriter(tmp_path / "b")
    with pytest.raises(ValueError, match="bag format must be one of"):
        rb.BagWriter(tmp_path / "c", storage="zip")


# ------------------------------------------------------------------ every message we write is Humble's
def _messages(bag: Path) -> dict:
    """``{topic: [(t_ns, msg), ...]}`` deserialised with a fresh Humble typestore; also checks each
    connection's message definition (and, for a bag folder, its type hash) is Humble's own."""
    ts = get_typestore(Stores.ROS2_HUMBLE)
    out: dict = {}
    with Reader(bag) as r:
        for c in r.connections:
            assert c.msgtype in ts.fielddefs
            assert c.msgdef.data == ts.generate_msgdef(c.msgtype, ros_version=2)[0], c.msgtype
            if bag.is_dir():  # the type hash lives in metadata.yaml
                assert c.digest == ts.hash_rihs01(c.msgtype), c.msgtype
        for c, t_ns, raw in r.messages():
            out.setdefault(c.topic, []).append((t_ns, ts.deserialize_cdr(raw, c.msgtype)))
    return out


def test_plan_out_bag_messages(tmp_path, capsys):
    rc, out, err = run(capsys, "plan", "tunnel:7", "--planner", "pipeline", "--out", tmp_path / "p.json",
                       "--out-bag", tmp_path / "pb")
    assert rc == 0, err
    import json

    res = json.loads((tmp_path / "p.json").read_text())
    msgs = _messages(tmp_path / "pb")
    assert set(msgs) == {"/map", "/plan", "/plan_cells"}
    grid = load_map("tunnel:7")
    (t_map, m), = msgs["/map"]
    back = rb.occupancy_grid_to_grid(m)
    assert np.array_equal(back.occupancy, grid.occupancy) and back.resolution == grid.resolution
    (t_plan, plan), = msgs["/plan"]
    pts = np.array([[p.pose.position.x, p.pose.position.y] for p in plan.poses])
    np.testing.assert_allclose(pts, np.asarray(res["smoothed_m"]), atol=1e-12)
    assert plan.header.frame_id == "map" and plan.header.stamp.sec == t_plan // 10**9
    (_, cells), = msgs["/plan_cells"]
    cpts = np.array([[p.pose.position.x, p.pose.position.y] for p in cells.poses])
    np.testing.assert_allclose(cpts, grid.cell_to_grid_m(np.asarray(res["cells"])), atol=1e-12)
    # each pose faces the next point
    q = plan.poses[0].pose.orientation
    d = pts[1] - pts[0]
    assert math.isclose(2 * math.atan2(q.z, q.w), math.atan2(d[1], d[0]), abs_tol=1e-9)
    # and the bag is a map argument again
    assert np.array_equal(load_map(tmp_path / "pb").occupancy, grid.occupancy)


def test_plan_bag_on_a_yawed_map_is_in_the_map_frame(tmp_path):
    from spraypath.core.export_bag import write_plan_bag
    from spraypath.core.planners import plan

    g0 = load_map("random:30:0.1:4:0.5")
    g = GridMap(g0.occupancy, resolution=0.5, origin=(4.0, -1.0), yaw_rad=0.6)
    r = plan(g, g0.meta["start"], g0.meta["goal"])
    assert r.success
    counts = write_plan_bag(tmp_path / "b", g, curve_m=r.path_m, cells=r.path_cells, stamp_ns=7 * 10**9, storage="sqlite3")
    assert counts == {"/map": 1, "/plan": 1, "/plan_cells": 1}
    msgs = _messages(tmp_path / "b")
    (_, cells), = msgs["/plan_cells"]
    cpts = np.array([[p.pose.position.x, p.pose.position.y] for p in cells.poses])
    want = np.array([ros_cell_centre((4.0, -1.0), 0.6, 0.5, x, y) for x, y in r.path_cells])
    np.testing.assert_allclose(cpts, want, atol=1e-9)
    (t, m), = msgs["/map"]
    assert t == 7 * 10**9 and math.isclose(2 * math.atan2(m.info.origin.orientation.z, m.info.origin.orientation.w), 0.6)


def test_track_bag_on_a_yawed_map_is_in_the_map_frame(tmp_path):
    """A hand-made run (grid-frame metres, as the simulator gives them) on a map whose origin is
    yawed: every position, heading and marker comes out in the map frame by ROS's definition."""
    from types import SimpleNamespace

    from spraypath.core.export_bag import write_track_bag

    yaw, origin, res = 0.9, (3.0, -2.0), 0.5
    g = GridMap(np.zeros((20, 30), bool), resolution=res, origin=origin, yaw_rad=yaw)
    cells = np.array([[2, 3], [3, 3], [4, 4], [5, 5]])
    path = g.cell_to_grid_m(cells)
    traj = np.array([[0.0, *path[0], 0.0, 0.0, 0.0], [0.1, *path[1], 0.5, 0.4, 0.2], [0.2, *path[2], 0.6, 0.8, -0.1]])
    movers = np.array([[[g.cell_to_grid_m((10, 10))]], [[g.cell_to_grid_m((10, 11))]], [[g.cell_to_grid_m((10, 12))]]]).reshape(3, 1, 2)
    static = np.array([[7, 7], [7, 8]])
    run = SimpleNamespace(
        plan=SimpleNamespace(success=True, path_m=path),
        scenario=SimpleNamespace(static_cells=static),
        result=SimpleNamespace(trajectory=traj, plans=((0.0, path),), sensed_cells=static[:1], sensed_times_s=np.array([0.1]),
                               mover_radii=np.array([0.3]), mover_positions=movers),
    )
    write_track_bag(tmp_path / "b", g, run, stamp_ns=10**9)
    msgs = _messages(tmp_path / "b")
    (_, pc), = msgs["/plan_cells"]  # the tracked path is a cell path
    np.testing.assert_allclose([[p.pose.position.x, p.pose.position.y] for p in pc.poses],
                               [ros_cell_centre(origin, yaw, res, x, y) for x, y in cells], atol=1e-9)
    for i, (t, o) in enumerate(msgs["/odom"]):
        assert t == 10**9 + round(traj[i, 0] * 1e9)
        np.testing.assert_allclose([o.pose.pose.position.x, o.pose.pose.position.y],
                                   ros_cell_centre(origin, yaw, res, *cells[i]), atol=1e-9)
        q = o.pose.pose.orientation
        assert math.isclose(math.cos(2 * math.atan2(q.z, q.w) - (traj[i, 3] + yaw)), 1.0, abs_tol=1e-12)
        assert o.twist.twist.linear.x == traj[i, 4]  # body frame: unchanged
        t_tf, tf = msgs["/tf"][i]  # the same pose as map -> base_link, at the same time
        (tr,) = tf.transforms
        assert t_tf == t and tr.header.frame_id == o.header.frame_id and tr.child_frame_id == "base_link"
        assert (tr.header.stamp.sec, tr.header.stamp.nanosec) == (o.header.stamp.sec, o.header.stamp.nanosec)
        assert [tr.transform.translation.x, tr.transform.translation.y, tr.transform.translation.z] == [
            o.pose.pose.position.x, o.pose.pose.position.y, 0.0]
        r = tr.transform.rotation
        assert [r.x, r.y, r.z, r.w] == [q.x, q.y, q.z, q.w]
        markers = {m.ns: m for m in msgs["/obstacles"][i][1].markers}
        np.testing.assert_allclose([markers["movers"].pose.position.x, markers["movers"].pose.position.y],
                                   ros_cell_centre(origin, yaw, res, 10, 10 + i), atol=1e-9)
        np.testing.assert_allclose([[p.x, p.y] for p in markers["unknown_obstacle"].points],
                                   [ros_cell_centre(origin, yaw, res, x, y) for x, y in static], atol=1e-9)
        assert ("sensed" in markers) == (traj[i, 0] >= 0.1)
    assert [(c.linear.x, c.angular.z) for _, c in msgs["/cmd_vel"]] == [(0.4, 0.2), (0.8, -0.1), (0.0, 0.0)]


@pytest.mark.slow
def test_track_out_bag_messages(tmp_path, capsys):
    rc, out, err = run(capsys, "track", "tunnel:7", "--seed", "0", "--out", tmp_path / "t.json",
                       "--out-bag", tmp_path / "tb", "--bag-format", "db3")
    assert rc in (0, 1), err
    import json

    res = json.loads((tmp_path / "t.json").read_text())
    assert (tmp_path / "tb" / "tb.db3").is_file()
    msgs = _messages(tmp_path / "tb")
    assert {"/map", "/plan", "/odom", "/tf", "/cmd_vel", "/obstacles"} <= set(msgs)
    traj = np.asarray(res["trajectory"]["rows"])
    odom = msgs["/odom"]
    assert len(odom) == len(traj) == len(msgs["/tf"])
    t0 = odom[0][0]
    got = np.array([[(t - t0) / 1e9, o.pose.pose.position.x, o.pose.pose.position.y,
                     2 * math.atan2(o.pose.pose.orientation.z, o.pose.pose.orientation.w),
                     o.twist.twist.linear.x, o.twist.twist.angular.z] for t, o in odom])
    np.testing.assert_allclose(got[:, :3], traj[:, :3], atol=2e-5)  # the JSON is rounded to 1e-5
    np.testing.assert_allclose(np.cos(got[:, 3] - traj[:, 3]), 1.0, atol=1e-8)
    np.testing.assert_allclose(got[:, 4:], traj[:, 4:], atol=2e-5)
    assert all(o.header.frame_id == "map" and o.child_frame_id == "base_link" for _, o in odom)
    # the control rate: one odometry per DWA period
    np.testing.assert_allclose(np.diff(got[:, 0])[:-1], 0.1, atol=1e-6)
    # /cmd_vel at step i is the command the robot then drove: the velocity of row i + 1; a stop last
    cmds = msgs["/cmd_vel"]
    assert len(cmds) == len(traj)
    cv = np.array([[c.linear.x, c.angular.z] for _, c in cmds])
    np.testing.assert_allclose(cv[:-1], traj[1:, 4:], atol=2e-5)
    assert cv[-1].tolist() == [0.0, 0.0]
    # the movers as cylinders of their radius where the JSON says they were
    obs = msgs["/obstacles"]
    assert len(obs) == len(traj)
    pos = np.asarray(res["obstacles"]["positions_m"])
    radii = np.asarray(res["obstacles"]["radii_m"])
    for i in (0, len(obs) // 2, len(obs) - 1):
        movers = [m for m in obs[i][1].markers if m.ns == "movers"]
        assert len(movers) == len(radii)
        for k, m in enumerate(movers):
            assert m.type == 3 and math.isclose(m.scale.x, 2 * radii[k], abs_tol=2e-5)
            np.testing.assert_allclose([m.pose.position.x, m.pose.position.y], pos[i, k], atol=2e-5)
    unknown = [m for m in obs[0][1].markers if m.ns == "unknown_obstacle"]
    assert len(unknown) == 1 and len(unknown[0].points) == len(res["scenario"]["static_cells"])
    # re-plans: one /plan per plan in the run, at its time
    assert len(msgs["/plan"]) == len(res["plans"])
    for (t, p), want in zip(msgs["/plan"], res["plans"]):
        assert math.isclose((t - t0) / 1e9, want["t_s"], abs_tol=1e-6)
        assert len(p.poses) == len(want["path_m"])


# ------------------------------------------------------------------ bad bags: one clear line, exit 2
@pytest.fixture()
def two_topic_bag(tmp_path):
    return write_raw_bag(tmp_path / "src", [
        ("/scan", "std_msgs/msg/String", T["std_msgs/msg/String"](data="x" * 5000), 10**9),
        ("/costmap", "nav_msgs/msg/OccupancyGrid", raw_grid_msg(np.zeros(400), 20, 20), 10**9),
    ])


def _one_line_exit_2(capsys, *argv):
    rc, out, err = run(capsys, *argv)
    assert rc == 2, (out, err)
    assert err.count("\n") == 1 and "Traceback" not in err
    return err


def test_bag_without_the_topic(capsys, two_topic_bag):
    err = _one_line_exit_2(capsys, "plan", two_topic_bag, "--start", "1,1", "--goal", "5,5")
    assert "no topic '/map'" in err and "/scan (std_msgs/msg/String, 1 msg)" in err
    assert "/costmap (nav_msgs/msg/OccupancyGrid, 1 msg)" in err and "--map-topic (/costmap)" in err
    rc, out, _ = run(capsys, "plan", two_topic_bag, "--map-topic", "/costmap", "--start", "1,1", "--goal", "5,5")
    assert rc == 0


def test_bag_topic_of_the_wrong_type(capsys, two_topic_bag):
    err = _one_line_exit_2(capsys, "track", two_topic_bag, "--map-topic", "/scan", "--start", "1,1", "--goal", "5,5")
    assert "topic '/scan' is std_msgs/msg/String, not nav_msgs/msg/OccupancyGrid" in err
    assert "OccupancyGrid topics: /costmap" in err


@pytest.mark.parametrize("storage", [StoragePlugin.MCAP, StoragePlugin.SQLITE3])
@pytest.mark.parametrize("keep", [0.0, 0.02, 0.5, 0.98])
def test_truncated_bags(capsys, tmp_path, storage, keep):
    src = write_raw_bag(tmp_path / "src", [
        ("/scan", "std_msgs/msg/String", T["std_msgs/msg/String"](data="x" * 5000), 10**9),
        ("/map", "nav_msgs/msg/OccupancyGrid", raw_grid_msg(np.zeros(400), 20, 20), 10**9),
    ], storage=storage)
    bag = tmp_path / "cut"
    shutil.copytree(src, bag)
    f = next(p for p in bag.iterdir() if p.suffix in (".mcap", ".db3"))
    f.rename(bag / f"cut{f.suffix}")
    f = bag / f"cut{f.suffix}"
    data = (src / f"src{f.suffix}").read_bytes()
    f.write_bytes(data[: int(len(data) * keep)])
    import yaml

    meta = yaml.safe_load((bag / "metadata.yaml").read_text())
    info = meta["rosbag2_bagfile_information"]
    info["relative_file_paths"] = [f.name]
    info["files"][0]["path"] = f.name
    (bag / "metadata.yaml").write_text(yaml.safe_dump(meta))
    if storage == StoragePlugin.SQLITE3 and keep == 0.98:
        # sqlite3 may not need the file's tail (free pages): then the bag is read, and read right
        try:
            g = load_map(bag)
        except MapFormatError as exc:
            assert "truncated or damaged" in str(exc)
        else:
            assert g.shape == (20, 20) and not g.occupancy.any()
        return
    err = _one_line_exit_2(capsys, "plan", bag, "--start", "1,1", "--goal", "5,5")
    assert "truncated or damaged" in err
    assert "/map (nav_msgs/msg/OccupancyGrid" in err and "/scan (std_msgs/msg/String" in err  # from metadata.yaml
    # the storage file on its own: the topics its readable part names, or a plain statement
    err = _one_line_exit_2(capsys, "plan", f, "--start", "1,1", "--goal", "5,5")
    assert "truncated or damaged" in err
    if storage == StoragePlugin.MCAP and keep == 0.98:
        assert "/map (nav_msgs/msg/OccupancyGrid)" in err


def test_our_truncated_mcap_file_still_names_its_topics(capsys, tmp_path):
    g = GridMap(np.random.default_rng(0).random((50, 70)) < 0.3)
    with rb.BagWriter(tmp_path / "b") as b:  # zstd-compressed chunks
        b.write("/map", rb.grid_to_occupancy_grid(g), 10**18, latched=True)
        for i in range(200):
            b.write("/cmd_vel", rb.twist_msg(0.5, 0.1), 10**18 + i)
    data = (tmp_path / "b" / "b.mcap").read_bytes()
    (tmp_path / "cut.mcap").write_bytes(data[: len(data) // 2])
    err = _one_line_exit_2(capsys, "plan", tmp_path / "cut.mcap", "--start", "1,1", "--goal", "5,5")
    assert "truncated or damaged" in err
    assert "/map (nav_msgs/msg/OccupancyGrid)" in err and "/cmd_vel (geometry_msgs/msg/Twist)" in err


def test_not_a_bag_and_missing_bags(capsys, tmp_path):
    (tmp_path / "d").mkdir()
    err = _one_line_exit_2(capsys, "plan", tmp_path / "d", "--start", "1,1", "--goal", "5,5")
    assert "not a rosbag2 bag directory (no metadata.yaml" in err
    err = _one_line_exit_2(capsys, "plan", tmp_path / "nope.mcap", "--start", "1,1", "--goal", "5,5")
    assert "not found" in err
    (tmp_path / "junk.mcap").write_bytes(b"not an mcap file at all")
    err = _one_line_exit_2(capsys, "convert", tmp_path / "junk.mcap", tmp_path / "o.npz")
    assert "junk.mcap: cannot read the bag" in err


def test_out_bag_is_checked_before_any_work(capsys, tmp_path):
    (tmp_path / "exists").mkdir()
    err = _one_line_exit_2(capsys, "plan", "random:20:0.1:1", "--out-bag", tmp_path / "exists")
    assert "already exists" in err
    err = _one_line_exit_2(capsys, "track", "random:20:0.1:1", "--out-bag", tmp_path / "exists")
    assert "already exists" in err


def test_clear_line_without_rosbags(monkeypatch, tmp_path, capsys, two_topic_bag):
    rb.typestore.cache_clear()
    for mod in [m for m in sys.modules if m == "rosbags" or m.startswith("rosbags.")]:
        monkeypatch.delitem(sys.modules, mod)
    monkeypatch.setitem(sys.modules, "rosbags", None)
    try:
        assert not rb.rosbags_available()
        err = _one_line_exit_2(capsys, "plan", two_topic_bag, "--map-topic", "/costmap", "--start", "1,1", "--goal", "2,2")
        assert "pip install 'spraypath[bags]'" in err
        err = _one_line_exit_2(capsys, "plan", "random:20:0.1:1", "--out-bag", tmp_path / "x")
        assert "pip install 'spraypath[bags]'" in err
    finally:
        rb.typestore.cache_clear()


# ------------------------------------------------------------------ studio: open a bag, export bags
def _zip_dir(d: Path) -> bytes:
    import io
    import zipfile

    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for f in sorted(d.iterdir()):
            z.write(f, arcname=f"{d.name}/{f.name}")
    return buf.getvalue()


def test_studio_upload_accepts_bags_with_a_topic_pick(tmp_path, two_topic_bag):
    from spraypath.studio.mapfiles import UploadCollector

    one = write_raw_bag(tmp_path / "one", [("/map", "nav_msgs/msg/OccupancyGrid", raw_grid_msg([100, 0, -1, 0], 2, 2), 10**9)])
    two = write_raw_bag(tmp_path / "two", [("/map", "nav_msgs/msg/OccupancyGrid", raw_grid_msg([100, 0], 2, 1), 10**9),
                                           ("/costmap", "nav_msgs/msg/OccupancyGrid", raw_grid_msg([0, 100], 2, 1), 10**9)],
                        storage=StoragePlugin.SQLITE3)
    c = UploadCollector()
    try:
        g, msg = c.add("one.mcap", (one / "one.mcap").read_bytes())
        assert g.occupancy.tolist() == [[True, False], [False, False]] and g.unknown[1, 0] and msg == ""
        g, _ = c.add("one.zip", _zip_dir(one))
        assert g.occupancy[0, 0] and c.bag_topics == []
        # several grids: nothing loaded until a topic is picked, and only the bag's own topics
        g, msg = c.add("two.zip", _zip_dir(two))
        assert g is None and c.bag_topics == ["/costmap", "/map"] and "pick one" in msg
        with pytest.raises(MapFormatError, match="not a map topic"):
            c.open_bag_topic("/etc/passwd")
        assert c.open_bag_topic("/costmap").occupancy[0].tolist() == [False, True]
        assert c.open_bag_topic("/map").occupancy[0].tolist() == [True, False]
        # a bag whose only grid is not /map is opened from that grid
        g, _ = c.add("src.mcap", (two_topic_bag / "src.mcap").read_bytes())
        assert g.shape == (20, 20)
        # a bag with no grid at all: the clear line, naming the topics and not our temp folder
        nogrid = write_raw_bag(tmp_path / "ng", [("/scan", "std_msgs/msg/String", T["std_msgs/msg/String"](data="x"), 10**9)])
        with pytest.raises(MapFormatError, match=r"ng.mcap: no topic '/map'; topics in the bag: /scan") as ei:
            c.add("ng.mcap", (nogrid / "ng.mcap").read_bytes())
        assert "spraypath-upload" not in str(ei.value)
        with pytest.raises(MapFormatError, match="truncated or damaged"):
            c.add("cut.mcap", (one / "one.mcap").read_bytes()[:200])
        assert c.bag_topics == []
    finally:
        c.close()


def _unzip_bag(tmp_path: Path, name: str, data: bytes) -> Path:
    import io
    import zipfile

    with zipfile.ZipFile(io.BytesIO(data)) as z:
        z.extractall(tmp_path / "x")
    (d,) = list((tmp_path / "x").iterdir())
    assert d.name == name[: -len(".zip")]
    return d


def test_studio_exports_the_plan_as_a_bag(tmp_path):
    from spraypath.studio.panels.export import export_file
    from spraypath.studio.plan_service import PlanRequest, run_plan
    from spraypath.studio.session import MapState, Session, default_endpoints

    occ = np.zeros((16, 24), bool)
    occ[0:12, 10] = True
    g = GridMap(occ, resolution=0.5, origin=(1.0, 2.0), name="bag-map", yaw_rad=0.3)
    st, gl = default_endpoints(g)
    s = Session(MapState(g, st, gl), session_id="bagsession1")
    with pytest.raises(ValueError, match="Plan"):
        export_file(s, "bag")
    s.plan = run_plan(PlanRequest("adaptive", s.grid, s.start, s.goal, None))
    name, data = export_file(s, "bag")
    assert name.endswith(".zip")
    msgs = _messages(_unzip_bag(tmp_path, name, data))
    assert set(msgs) == {"/map", "/plan", "/plan_cells"}
    (_, plan), = msgs["/plan"]
    pts = np.array([[p.pose.position.x, p.pose.position.y] for p in plan.poses])
    np.testing.assert_allclose(pts, g.to_map_frame(s.plan.export_path_m), atol=1e-9)
    back = rb.occupancy_grid_to_grid(msgs["/map"][0][1])
    assert np.array_equal(back.occupancy, occ) and math.isclose(back.yaw_rad, 0.3)
    name, data = export_file(s, "mcap")
    assert name.endswith(".mcap")
    (tmp_path / name).write_bytes(data)
    assert set(_messages(tmp_path / name)) == {"/map", "/plan", "/plan_cells"}


@pytest.mark.slow
def test_studio_exports_a_dwa_run_as_a_bag(tmp_path):
    from spraypath.studio.bagfiles import run_bag_file
    from spraypath.studio.anim.runs import compute

    g = load_map("tunnel:7")
    run = compute("astar", g, g.meta["start"], g.meta["goal"])
    with pytest.raises(ValueError, match="no DWA tracking"):
        run_bag_file(run)
    run = compute("dwa", g, g.meta["start"], g.meta["goal"], seed=1)
    name, data = run_bag_file(run)
    msgs = _messages(_unzip_bag(tmp_path, name, data))
    assert {"/map", "/plan", "/odom", "/cmd_vel", "/obstacles"} <= set(msgs)
    assert len(msgs["/odom"]) == len(run.tracking.result.trajectory)


def test_metadata_yaml_bomb_is_refused(capsys, tmp_path):
    bag = write_raw_bag(tmp_path / "b", [("/map", "nav_msgs/msg/OccupancyGrid", raw_grid_msg([0, 0], 2, 1), 10**9)])
    bomb = "a: &a [x, x, x, x, x, x, x, x, x]\n" + "".join(
        f"{chr(98 + i)}: &{chr(98 + i)} [*{chr(97 + i)}, *{chr(97 + i)}, *{chr(97 + i)}, *{chr(97 + i)}]\n" for i in range(9))
    (bag / "metadata.yaml").write_text(bomb)
    err = _one_line_exit_2(capsys, "plan", bag, "--start", "0,0", "--goal", "1,0")
    assert "aliases" in err


@pytest.mark.slow
def test_spray_out_bag_stations_and_coverage(tmp_path, capsys):
    import json

    rc, out, err = run(capsys, "spray", "tunnel:7", "--out", tmp_path / "s.json", "--out-bag", tmp_path / "sb")
    assert rc == 0, err
    rep = json.loads((tmp_path / "s.json").read_text())
    msgs = _messages(tmp_path / "sb")
    assert set(msgs) == {"/map", "/plan", "/spray/stations", "/spray/coverage"}
    (_, st), = msgs["/spray/stations"]
    arrows = [m for m in st.markers if m.ns == "stations"]
    assert len(arrows) == len(rep["stations"]) > 0
    for m, s in zip(arrows, rep["stations"]):  # the report's stations, map frame
        assert m.type == 0
        np.testing.assert_allclose([m.pose.position.x, m.pose.position.y], [s["x_m"], s["y_m"]], atol=1e-9)
        assert math.isclose(math.cos(2 * math.atan2(m.pose.orientation.z, m.pose.orientation.w) - s["yaw_rad"]), 1.0,
                            abs_tol=1e-9)
    (aim,) = [m for m in st.markers if m.ns == "aim"]
    assert len(aim.points) == 2 * len(rep["stations"])
    for k, s in enumerate(rep["stations"]):
        np.testing.assert_allclose([aim.points[2 * k + 1].x, aim.points[2 * k + 1].y, aim.points[2 * k + 1].z], s["aim_m"],
                                   atol=1e-9)
    (_, cv), = msgs["/spray/coverage"]
    (m,) = cv.markers
    assert len(m.points) == len(m.colors) > 0
    from spraypath.core.export_bag import QUALITY_RGBA

    from spraypath.core.export_bag import write_spray_bag
    from spraypath.core.spray import spray_coverage, spray_plan

    # one point per element at its target, coloured by its quality: a coverage computed here on a
    # path through the roadway, written on a yawed copy of the map
    g0 = load_map("tunnel:7")
    (_, plan), = msgs["/plan"]
    path = np.array([[p.pose.position.x, p.pose.position.y] for p in plan.poses])  # no yaw: grid = map frame
    g = GridMap(g0.occupancy, resolution=g0.resolution, origin=g0.origin, yaw_rad=0.5)
    cov = spray_coverage(g, path)
    write_spray_bag(tmp_path / "own", g, cov, spray_plan(cov), stamp_ns=10**9)
    (_, cv), = _messages(tmp_path / "own")["/spray/coverage"]
    (m,) = cv.markers
    tgt = np.asarray(cov.target_m).reshape(-1, 3).copy()
    ok = np.isfinite(tgt).all(axis=1)
    q = np.asarray(cov.quality).reshape(-1)[ok]
    tgt[:, :2] = g.to_map_frame(tgt[:, :2])
    np.testing.assert_allclose([[p.x, p.y, p.z] for p in m.points], tgt[ok], atol=1e-9)
    got = [min(QUALITY_RGBA, key=lambda k: sum((a - b) ** 2 for a, b in zip(QUALITY_RGBA[k], (c.r, c.g, c.b, c.a))))
           for c in m.colors]
    assert got == q.tolist()
    assert {0, 2} <= set(got)  # some good, some uncovered on this roadway


def test_mcap_chunks_declaring_more_than_the_unpacking_budget_are_refused(capsys, tmp_path, monkeypatch):
    from spraypath.core import limits  # where the cap and the budget live (core.io.limits re-exports them)

    g = GridMap(np.zeros((40, 40), bool))
    with rb.BagWriter(tmp_path / "b") as b:
        b.write("/map", rb.grid_to_occupancy_grid(g), 10**9, latched=True)
    assert load_map(tmp_path / "b").shape == (40, 40)
    monkeypatch.setattr(limits, "MIN_UNPACK_BUDGET", 1000)  # with --max-cells 10: a 1,000-byte budget
    for bag in (tmp_path / "b", tmp_path / "b" / "b.mcap"):  # the 1.6 kB grid's chunk declares more than that
        err = _one_line_exit_2(capsys, "plan", bag, "--start", "1,1", "--goal", "5,5", "--max-cells", "10")
        assert "b.mcap: the MCAP chunk at byte" in err and "budget of 1,000 bytes" in err
        assert "refused before unpacking" in err and "--max-cells" in err
