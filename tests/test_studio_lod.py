"""Level of detail of the obstacle chunks (studio.scene.lod) through the server-side scene API: which
chunks are 3D blocks and which are flat textures, that together they draw every obstacle cell
exactly once, and that an edit re-sends only its chunk (headless: a RecordingScene, no browser)."""

from __future__ import annotations

import numpy as np
import pytest

from spraypath.core.io import load_map
from spraypath.studio.scene.lod import CameraView, LodParams, cell_pixels, choose_blocks, chunk_costs, chunk_rgba
from spraypath.studio.scene.layers import SceneLayer
from spraypath.studio.session import MapState, Session
from spraypath.studio.testing import RecordingScene

BIG = "random:800:0.1:5"
"""64 000 obstacle cells in 64-cell chunks: over the default block budget (50 000)."""


def _layer(spec: str, params: LodParams | None = None):
    g = load_map(spec)
    free = np.argwhere(~g.occupancy)
    sess = Session(MapState(g, (int(free[0][1]), int(free[0][0])), (int(free[-1][1]), int(free[-1][0]))))
    scene = RecordingScene()
    layer = SceneLayer(scene, sess)
    if params is not None:
        layer.lod_params = params
    layer.draw_all()
    return sess, scene, layer


def _drawn_cells(scene: RecordingScene, grid) -> np.ndarray:
    """How many times each cell is drawn as a wall: block instances plus flat-texture pixels."""
    res, (ox, oy) = grid.resolution, grid.origin
    count = np.zeros(grid.shape, np.int32)
    for name, node in scene.nodes.items():
        if name.startswith("/sp/walls/"):
            for (cx, cy, _), (sx, sy, _) in zip(node.kw["batched_positions"], node.kw["batched_scales"]):
                x0 = int(round((cx - sx / 2 - ox) / res))
                y0 = int(round((cy - sy / 2 - oy) / res))
                count[y0 : y0 + int(round(sy / res)), x0 : x0 + int(round(sx / res))] += 1
        elif name.startswith("/sp/walls_flat/"):
            img = node.args[0]
            w, h = node.kw["render_width"], node.kw["render_height"]
            assert img.shape[:2] == (round(h / res), round(w / res))  # one pixel per cell
            x0 = int(round((node.kw["position"][0] - w / 2 - ox) / res))
            y0 = int(round((node.kw["position"][1] - h / 2 - oy) / res))
            count[y0 : y0 + img.shape[0], x0 : x0 + img.shape[1]] += img[..., 3] > 0
    return count


def _view_above(grid, cell, height_m) -> CameraView:
    x, y = grid.cell_to_grid_m(cell)
    return CameraView((float(x), float(y), float(height_m)), 1.309, 800.0)


def test_chunk_costs_count_obstacle_cells_per_chunk():
    rng = np.random.default_rng(0)
    occ = rng.random((70, 45)) < 0.3
    c = chunk_costs(occ, 16)
    assert c.shape == (5, 3)
    for cy in range(5):
        for cx in range(3):
            assert c[cy, cx] == occ[cy * 16 : (cy + 1) * 16, cx * 16 : (cx + 1) * 16].sum()


def test_small_maps_are_blocks_throughout():
    sess, scene, layer = _layer("random:200:0.2:3")
    assert layer.flat_chunk_keys == []
    assert len(layer.chunk_keys) == int((chunk_costs(sess.grid.occupancy, layer.chunk_size) > 0).sum())
    assert np.array_equal(_drawn_cells(scene, sess.grid), sess.grid.occupancy.astype(np.int32))


def test_big_map_opens_flat_and_every_obstacle_is_drawn_once():
    sess, scene, layer = _layer(BIG)
    g = sess.grid
    assert int(g.occupancy.sum()) > LodParams().block_budget
    assert layer.chunk_keys == [] and len(layer.flat_chunk_keys) == int((chunk_costs(g.occupancy, layer.chunk_size) > 0).sum())
    assert np.array_equal(_drawn_cells(scene, g), g.occupancy.astype(np.int32))
    node = next(n for k, n in scene.nodes.items() if k.startswith("/sp/walls_flat/"))
    assert node.kind == "image" and node.kw["format"] == "png" and node.kw["position"][2] < 0.1


def test_the_camera_brings_near_chunks_in_3d_within_the_budget():
    sess, scene, layer = _layer(BIG)
    g = sess.grid
    cs = layer.chunk_size
    costs = chunk_costs(g.occupancy, cs)
    near = _view_above(g, (400, 400), 8.0)  # 8 m above a 1 m cell: ~60 px per cell below it
    n = layer.set_camera(near)
    blocks = set(layer.chunk_keys)
    assert (400 // cs, 400 // cs) in blocks and n == len(blocks)
    assert sum(int(costs[cy, cx]) for cx, cy in blocks) <= LodParams().block_budget
    assert len(layer.flat_chunk_keys) > 0  # not everything fits the budget
    # the chosen chunks are the nearest ones: none left flat is nearer than a chosen one
    centre = g.cell_to_grid_m((400, 400))

    def dist(key):
        x0, y0 = key[0] * cs + g.origin[0], key[1] * cs + g.origin[1]
        dx = max(x0 - centre[0], 0, centre[0] - (x0 + cs))
        dy = max(y0 - centre[1], 0, centre[1] - (y0 + cs))
        return float(np.hypot(dx, dy))

    far_chosen = max(dist(k) for k in blocks)
    skipped = [k for k in layer.flat_chunk_keys if dist(k) < far_chosen]
    # a nearer chunk is left flat only when it did not fit the budget that was left
    used = sum(int(costs[cy, cx]) for cx, cy in blocks)
    assert all(used + costs[k[1], k[0]] > LodParams().block_budget for k in skipped)
    assert np.array_equal(_drawn_cells(scene, g), g.occupancy.astype(np.int32))
    # far away again: everything flat
    far = _view_above(g, (400, 400), 3000.0)
    assert float(cell_pixels(far, g.resolution, 3000.0)) < LodParams().near_px
    layer.set_camera(far)
    assert layer.chunk_keys == []
    assert np.array_equal(_drawn_cells(scene, g), g.occupancy.astype(np.int32))


def test_an_edit_on_a_big_map_resends_only_its_chunk_as_blocks():
    sess, scene, layer = _layer(BIG)
    g = sess.grid
    cs = layer.chunk_size
    layer.set_camera(_view_above(g, (0, 0), 3000.0))
    before = dict(scene.nodes)
    cell = next((int(x), int(y)) for y, x in np.argwhere(~g.occupancy) if 300 <= x < 320 and 300 <= y < 320)
    assert sess.toggle(cell)
    changed = {k for k in set(before) | set(scene.nodes) if before.get(k) is not scene.nodes.get(k)}
    key = (cell[0] // cs, cell[1] // cs)
    assert {k for k in changed if k.startswith("/sp/walls")} == {f"/sp/walls/c{key[0]}_{key[1]}",
                                                                f"/sp/walls_flat/c{key[0]}_{key[1]}"}
    assert layer.chunk_representation(key) == "blocks"
    assert np.array_equal(_drawn_cells(scene, sess.grid), sess.grid.occupancy.astype(np.int32))
    # a second edit in the same chunk re-sends that chunk only (its blocks)
    before = dict(scene.nodes)
    assert sess.toggle(cell)
    changed = {k for k in set(before) | set(scene.nodes) if before.get(k) is not scene.nodes.get(k)}
    assert {k for k in changed if k.startswith("/sp/walls")} == {f"/sp/walls/c{key[0]}_{key[1]}"}
    # the edited chunk stays blocks when the camera moves away; older edits give way
    layer.set_camera(_view_above(g, (0, 0), 3000.0))
    assert layer.chunk_keys == [key]


def test_edited_chunks_kept_in_3d_are_the_newest_ones():
    p = LodParams(keep_edited=2)
    costs = np.full((4, 4), 100, np.int64)
    out = choose_blocks(costs, 10, resolution_m=1.0, edited=[(3, 3), (0, 1), (2, 2)], params=LodParams(block_budget=50, keep_edited=2))
    assert out == {(3, 3)}  # the last edit is kept even beyond the budget, the others only within it
    out = choose_blocks(costs, 10, resolution_m=1.0, edited=[(3, 3), (0, 1), (2, 2)], params=LodParams(block_budget=250, keep_edited=2))
    assert out == {(3, 3), (0, 1)}  # the two newest within the budget; the third is past keep_edited
    # near the camera first, then the older edits with what is left of the budget
    cam = CameraView((5.0, 5.0, 2.0))  # 2 m above chunk (0, 0) of 10 m chunks: near; the far corner is not
    out = choose_blocks(costs, 10, resolution_m=1.0, view=cam, edited=[(3, 3), (2, 2)], params=LodParams(block_budget=300))
    assert {(3, 3), (0, 0)} <= out and (2, 2) not in out and len(out) == 3
    out = choose_blocks(costs, 10, resolution_m=1.0, edited=[(3, 3)], params=p)
    assert out == frozenset(zip(*np.nonzero(costs.T)))  # 1600 cells fit the default budget: all blocks
    empty = np.zeros((4, 4), np.int64)
    empty[1, 1] = 5
    assert choose_blocks(empty, 10, resolution_m=1.0, params=LodParams(block_budget=0)) == frozenset()
    assert choose_blocks(empty, 10, resolution_m=1.0, edited=[(2, 2)], params=LodParams(block_budget=0)) == frozenset()


def test_chunk_texture_is_opaque_exactly_on_obstacles():
    rng = np.random.default_rng(1)
    occ = rng.random((33, 20)) < 0.4
    img = chunk_rgba(occ, (96, 84, 72))
    assert img.shape == (33, 20, 4) and img.dtype == np.uint8
    assert np.array_equal(img[..., 3] > 0, occ)
    # a wall's rim (an obstacle cell with a free 4-neighbour) is darker than its inside
    solid = np.zeros((9, 9), bool)
    solid[2:7, 2:7] = True
    t = chunk_rgba(solid, (96, 84, 72))
    assert t[4, 4, 0] > t[2, 4, 0] and t[2, 2, 0] == t[6, 6, 0]


def test_walls_toggle_hides_flat_chunks_too():
    sess, scene, layer = _layer(BIG)
    sess.set_view("walls", False)
    assert all(not n.visible for k, n in scene.nodes.items() if k.startswith("/sp/walls"))
    sess.set_view("walls", True)
    assert all(n.visible for k, n in scene.nodes.items() if k.startswith("/sp/walls"))


def test_lod_params_are_checked():
    for bad in (dict(block_budget=-1), dict(near_px=0.0), dict(near_px=float("nan")), dict(keep_edited=-2)):
        with pytest.raises(ValueError):
            LodParams(**bad)


def test_a_tab_whose_camera_comes_close_gets_blocks_there(tmp_path):
    """The wiring: a tab's camera messages reach the LOD choice (studio.live.CameraLod)."""
    import time

    from spraypath.studio.app import StudioApp
    from spraypath.studio.testing import FakeClient

    app = StudioApp(BIG, port=0, workspace=tmp_path, verbose=False, session_lookup_timeout_s=1.0, plan_on_connect=False)
    c = FakeClient(app.port)
    try:
        end = time.monotonic() + 60
        while time.monotonic() < end and not (app.sessions and "ready" in next(iter(app.sessions.values())).extras):
            time.sleep(0.05)
        s = next(iter(app.sessions.values()))
        lay = s.layer
        key = (400 // lay.chunk_size, 400 // lay.chunk_size)
        assert lay.chunk_representation(key) == "flat"
        k = len(c.named)
        x, y = s.grid.cell_to_grid_m((400, 400))
        c.send_camera(position=(float(x), float(y), 8.0))
        while time.monotonic() < end and lay.chunk_representation(key) != "blocks":
            time.sleep(0.05)
        assert lay.chunk_representation(key) == "blocks"
        c.wait_quiet(0.5, since=k)
        assert f"/sp/walls/c{key[0]}_{key[1]}" in {nm for _, _, nm in c.named[k:]}
    finally:
        c.close()
        app.stop()


def test_a_click_over_a_flat_chunk_picks_the_floor_cell_under_it():
    """A flat chunk's walls lie on the floor: a slanted ray over one picks the cell it meets on
    the floor, not the first wall it would cross at full block height."""
    from types import SimpleNamespace

    from spraypath.studio.app import StudioApp

    sess, scene, layer = _layer(BIG)
    g = sess.grid
    sess.layer = layer
    app = SimpleNamespace(_cell_of_ray=StudioApp._cell_of_ray)
    rng = np.random.default_rng(2)
    checked = 0
    for _ in range(200):
        target = np.array([*g.cell_to_grid_m((int(rng.integers(100, 700)), int(rng.integers(100, 700)))), 0.0])
        o = target + np.array([0.0, -40.0, 30.0])  # 37 degrees above the horizon
        d = (target - o) / np.linalg.norm(target - o)
        cell = app._cell_of_ray(app, sess, o, d)
        floor = tuple(int(v) for v in g.world_to_cell(target[:2]))
        assert cell == floor
        checked += 1
    assert checked == 200 and layer.chunk_keys == []
