"""Studio geometry: click rays to cells, camera model, rectangle select, brushes, box merging."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spraypath.core.grid import GridMap
from spraypath.studio.scene.geometry import CameraModel, matrix_to_quat, quat_to_matrix, brush_cells, line_cells, ray_floor_point, ray_to_cell, rect_select_cells
from spraypath.studio.scene.meshing import chunk_size_for, greedy_boxes, robot_parts, unit_box
from spraypath.studio.scene.camera import _look_rotation, camera_pose_for


def _grid(w=20, h=10, res=0.5, origin=(-3.0, 2.0), walls=()):
    occ = np.zeros((h, w), bool)
    for x, y in walls:
        occ[y, x] = True
    return GridMap(occ, resolution=res, origin=origin)


def test_straight_down_click_picks_the_cell_under_it():
    g = _grid()
    for cell in [(0, 0), (19, 9), (7, 3), (12, 8)]:
        x, y = g.cell_to_grid_m(cell)
        # anywhere inside the cell, not only its centre
        for dx, dy in [(0, 0), (0.2, -0.2), (-0.24, 0.24)]:
            assert ray_to_cell(g, (x + dx, y + dy, 5.0), (0, 0, -1)) == cell


def test_oblique_click_goes_through_the_floor_plane():
    g = _grid()
    target = np.array([*g.cell_to_grid_m((5, 4)), 0.0])
    origin = target + np.array([-3.0, -4.0, 6.0])
    assert ray_to_cell(g, origin, target - origin) == (5, 4)


def test_click_on_a_wall_picks_the_wall_not_the_floor_behind_it():
    g = _grid(walls=[(5, 4)])
    h = 1.0
    top_centre = np.array([*g.cell_to_grid_m((5, 4)), h])
    origin = top_centre + np.array([-6.0, 0.0, 3.0])  # shallow ray: meets the floor far behind the wall
    d = top_centre - origin + np.array([0.0, 0.0, -0.01])
    floor = ray_floor_point(origin, d)
    assert tuple(g.world_to_cell(floor)) != (5, 4)
    assert ray_to_cell(g, origin, d, wall_height_m=h) == (5, 4)
    # the same ray with flat walls lands on the floor cell
    assert ray_to_cell(g, origin, d, wall_height_m=0.0) == tuple(int(v) for v in g.world_to_cell(floor))
    # hitting the wall's side face
    side = np.array([g.cell_to_grid_m((5, 4))[0] - 0.25, g.cell_to_grid_m((5, 4))[1], 0.4])
    o2 = side + np.array([-4.0, 0.0, 0.5])
    assert ray_to_cell(g, o2, side - o2, wall_height_m=h) == (5, 4)


def test_misses_return_none():
    g = _grid()
    assert ray_to_cell(g, (0, 5, 5), (0, 0, 1)) is None  # up into the sky
    assert ray_to_cell(g, (0, 5, 5), (1, 0, 0)) is None  # horizontal
    assert ray_to_cell(g, (100, 100, 5), (0, 0, -1)) is None  # off the map


@settings(max_examples=60, deadline=None)
@given(st.floats(0.05, 0.95), st.floats(0.05, 0.95), st.floats(20, 80), st.floats(-170, 170))
def test_camera_ray_and_projection_are_inverse(u, v, elev_deg, az_deg):
    look = np.array([1.0, 2.0, 0.0])
    e, a = math.radians(elev_deg), math.radians(az_deg)
    pos = look + 10 * np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)])
    rot = _look_rotation(pos, look)
    q = matrix_to_quat(rot)
    np.testing.assert_allclose(quat_to_matrix(q), rot, atol=1e-9)
    cam = CameraModel(q, tuple(pos), 1.2, 1.5)
    o, d = cam.ray((u, v))
    uv, front = cam.project((o + 7.0 * d)[None, :])
    assert front[0]
    np.testing.assert_allclose(uv[0], (u, v), atol=1e-6)


def test_camera_matches_viser_click_ray():
    # A click recorded from viser 1.1.1 in Chromium: camera pose, fov, aspect, screen position, ray.
    cam = CameraModel((-0.1759199, 0.33985114, 0.82047324, -0.4247082), (3.0, 3.0, 3.0), 1.3089969389957472, 1.6)
    _, d = cam.ray((0.312890625, 0.500625))
    np.testing.assert_allclose(d, (-0.22906807376717314, -0.8194784592235088, -0.5253407203418186), atol=1e-6)


def test_rect_select_from_above_selects_the_cells_under_the_rectangle():
    g = _grid(w=10, h=10, res=1.0, origin=(0.0, 0.0))
    look = np.array([5.0, 5.0, 0.0])
    pos = np.array([5.0, 5.0 - 1e-6, 20.0])
    cam = CameraModel(matrix_to_quat(_look_rotation(pos, look)), tuple(pos), 1.0, 1.0)
    # screen rect covering world x in [2, 4], y in [6, 8] (v grows downwards = -y)
    corners = np.array([[2.0, 8.0, 0.0], [4.0, 6.0, 0.0]])
    uv, _ = cam.project(corners)
    cells = rect_select_cells(g, cam, uv[0], uv[1])
    got = {tuple(c) for c in cells.tolist()}
    assert got == {(x, y) for x in (2, 3) for y in (6, 7)}


def test_line_and_brush():
    line = line_cells((0, 0), (5, 2))
    assert tuple(line[0]) == (0, 0) and tuple(line[-1]) == (5, 2)
    assert np.all(np.abs(np.diff(line, axis=0)).max(axis=1) == 1)  # 8-connected, no gaps
    g = _grid(w=10, h=10)
    b = brush_cells(g, np.array([[0, 0]]), 1.0)
    assert {tuple(c) for c in b.tolist()} == {(0, 0), (1, 0), (0, 1)}
    assert len(brush_cells(g, np.array([[5, 5]]), 0)) == 1
    assert len(brush_cells(g, np.array([[5, 5]]), 2.0)) == 13


@settings(max_examples=80, deadline=None)
@given(st.integers(1, 40), st.integers(1, 40), st.floats(0, 1), st.integers(0, 2**31 - 1))
def test_greedy_boxes_cover_exactly(h, w, p, seed):
    occ = np.random.default_rng(seed).random((h, w)) < p
    boxes = greedy_boxes(occ)
    cover = np.zeros((h, w), np.int32)
    for x, y, bw, bh in boxes:
        assert bw >= 1 and bh >= 1
        cover[y : y + bh, x : x + bw] += 1
    assert np.array_equal(cover, occ.astype(np.int32))  # every obstacle once, nothing else


def test_greedy_boxes_merge_solid_walls():
    occ = np.zeros((32, 32), bool)
    occ[:, :10] = True
    occ[20:, :] = True
    assert len(greedy_boxes(occ)) <= 3


def test_chunking_and_models():
    assert chunk_size_for((200, 200)) == 32
    assert chunk_size_for((2000, 2000)) == 128
    v, f = unit_box()
    assert v.min() == -0.5 and v[:, 2].max() == 1.0 and f.max() == 7
    parts = robot_parts(0.4)
    names = {p[0] for p in parts}
    assert {"chassis", "boom1", "boom2", "nozzle"} <= names
    allv = np.concatenate([p[1] for p in parts])
    assert np.hypot(allv[:, 0], allv[:, 1]).max() <= 0.4 * 1.35  # the folded boom stays near the footprint
    assert allv[:, 2].min() >= -1e-6  # nothing below the floor
    with pytest.raises(ValueError):
        robot_parts(0.0)


def _extents(parts):
    allv = np.concatenate([p[1] for p in parts]).astype(np.float64)
    return allv.min(axis=0), allv.max(axis=0)


@pytest.mark.parametrize("length,width,offset", [(2.0, 1.0, 0.0), (3.2, 1.4, -0.6), (0.45, 0.3, 0.1)])
def test_the_robot_model_spans_the_rectangle_about_its_rotation_centre(length, width, offset):
    """A rectangular robot's model spans exactly length x width in plan view, its centre ``offset``
    behind the rotation centre (the frame's origin, where the heading turns it); other sizes give
    other extents, and a bad rectangle is refused."""
    parts = robot_parts(0.4, length_m=length, width_m=width, offset_m=offset)
    assert {"chassis", "boom1", "nozzle"} <= {p[0] for p in parts}
    lo, hi = _extents(parts)
    assert hi[0] - lo[0] == pytest.approx(length, abs=1e-5) and hi[1] - lo[1] == pytest.approx(width, abs=1e-5)
    assert 0.5 * (lo[0] + hi[0]) == pytest.approx(-offset, abs=1e-5) and 0.5 * (lo[1] + hi[1]) == pytest.approx(0.0, abs=1e-5)
    assert lo[2] >= -1e-6 and hi[2] > 0.1 * width
    lo2, hi2 = _extents(robot_parts(0.4, length_m=length * 1.5, width_m=width * 0.8, offset_m=offset))
    assert hi2[0] - lo2[0] == pytest.approx(1.5 * length, abs=1e-5) and hi2[1] - lo2[1] == pytest.approx(0.8 * width, abs=1e-5)
    for bad in (dict(length_m=length, width_m=0.0), dict(length_m=length, width_m=width, offset_m=length),
                dict(length_m=length)):
        with pytest.raises(ValueError):
            robot_parts(0.4, **bad)


def test_the_studio_draws_the_session_robot_scaled_and_turned_to_its_heading():
    """The scene's robot model follows the Robot section: a rectangle's mesh spans its length and
    width (a new size re-draws it), and after a plan the frame faces the plan's heading at the start."""
    from spraypath.core.robot import RobotParams
    from spraypath.studio.plan_service import PlanRequest, run_plan
    from spraypath.studio.scene.layers import SceneLayer
    from spraypath.studio.session import MapState, Session
    from spraypath.studio.testing import RecordingScene

    occ = np.ones((60, 80), bool)
    occ[3:57, 3:77] = False
    g = GridMap(occ, resolution=0.1)
    sess = Session(MapState(g, (20, 15), (45, 45)))
    scene = RecordingScene()
    layer = SceneLayer(scene, sess)
    layer.draw_all()

    def robot_extent():
        parts = [n for k, n in scene.nodes.items() if k.startswith("/sp/robot/") and not n.removed]
        assert parts
        allv = np.concatenate([np.asarray(n.args[0], np.float64) for n in parts])
        return allv.max(axis=0) - allv.min(axis=0)

    disc = robot_extent()
    assert disc[0] < 2 * 0.4 + 1e-6
    for length, width in ((2.0, 1.0), (2.6, 1.2)):
        sess.set_robot(RobotParams(length_m=length, width_m=width, offset_m=-0.2))
        ext = robot_extent()
        assert ext[0] == pytest.approx(length, abs=1e-5) and ext[1] == pytest.approx(width, abs=1e-5)
    out = run_plan(PlanRequest("adaptive", g, (20, 15), (45, 45), robot=sess.robot))
    assert abs(out.footprint_poses_m[0][2]) > 0.3  # not the default heading
    assert out.success and out.footprint_poses_m is not None
    layer.draw_plan(out)
    w, x, y, z = scene.nodes["/sp/robot"].wxyz
    assert math.cos(2 * math.atan2(z, w) - out.footprint_poses_m[0][2]) == pytest.approx(1.0)


@pytest.mark.parametrize("shape,res", [((100, 200), 0.2), ((30, 30), 1.0), ((2000, 2000), 0.05), ((10, 400), 0.1)])
def test_camera_framing_sees_the_whole_map(shape, res):
    g = GridMap(np.zeros(shape, bool), resolution=res, origin=(1.0, -2.0))
    for view in ("oblique", "top"):
        pos, look = camera_pose_for(g, view, aspect=1.6)
        cam = CameraModel(matrix_to_quat(_look_rotation(pos, look)), tuple(pos), 1.309, 1.6)
        wm, hm = g.size_m
        corners = np.array([[x, y, 0.0] for x in (1.0, 1.0 + wm) for y in (-2.0, -2.0 + hm)])
        uv, front = cam.project(corners)
        assert front.all()
        assert uv[:, 0].min() >= 0.0 and uv[:, 0].max() <= 0.75  # clear of the control panel
        assert uv[:, 1].min() >= 0.0 and uv[:, 1].max() <= 1.0
