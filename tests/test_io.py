"""core.io: ROS map_server YAML + PGM, images, the native .npz, load_map/save_map and their errors.

Oracles: the shared Nav2 maps (their YAML read independently with PyYAML, their pixels with Pillow)
and map_server's pixel rule written out in numpy here; properties: save then load is the identity.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from PIL import Image

from spraypath.core.grid import GridMap
from spraypath.core.io import (
    MapFormatError,
    describe_map,
    list_presets,
    load_image_map,
    load_map,
    load_native_map,
    load_ros_map,
    save_map,
)
from spraypath.core.io.native import save_native_map
from spraypath.core.io.ros import save_ros_map

REAL_ROS = {  # name: (width, height) in pixels, from ../shared/benchmarks/README.md
    "depot": (604, 307),
    "tb3_sandbox": (384, 384),
    "warehouse": (1006, 1674),
}


def _pgm(path: Path, pixels: np.ndarray, maxval: int = 255) -> Path:
    pixels = np.asarray(pixels)
    h, w = pixels.shape
    data = pixels.astype(">u2").tobytes() if maxval > 255 else pixels.astype(np.uint8).tobytes()
    path.write_bytes(f"P5\n{w} {h}\n{maxval}\n".encode() + data)
    return path


def _yaml(path: Path, **keys) -> Path:
    doc = {"image": "m.pgm", "resolution": 0.1, "origin": [0.0, 0.0, 0.0], "negate": 0,
           "occupied_thresh": 0.65, "free_thresh": 0.196}
    doc.update(keys)
    doc = {k: v for k, v in doc.items() if v is not None}
    path.write_text(yaml.safe_dump(doc))
    return path


def _expected_trinary(v: np.ndarray, occ_th: float, free_th: float, negate: bool = False):
    """map_server, trinary, grey 8-bit: p = 1 - v / 255 = (255 - v) / 255 (or v / 255 if negate)."""
    p = v / 255.0 if negate else 1.0 - v / 255.0
    occupied = p > occ_th
    free = p < free_th
    return occupied, ~(occupied | free)


# --------------------------------------------------------------------------- real ROS maps
@pytest.mark.parametrize("name", sorted(REAL_ROS))
def test_real_ros_maps_shape_resolution_origin_and_pixels(ros_maps_dir, name):
    yaml_path = ros_maps_dir / f"{name}.yaml"
    doc = yaml.safe_load(yaml_path.read_text())
    g = load_map(str(yaml_path))
    w, h = REAL_ROS[name]
    assert (g.width, g.height) == (w, h)
    assert g.resolution == pytest.approx(float(doc["resolution"]))
    assert g.origin == pytest.approx((float(doc["origin"][0]), float(doc["origin"][1])))
    assert g.yaw_rad == pytest.approx(float(doc["origin"][2]))
    assert g.meta["format"] == "ros" and g.meta["source"] == str(yaml_path)
    # Pixel oracle: flip the image rows, apply map_server's trinary rule with the file's thresholds.
    v = np.asarray(Image.open(ros_maps_dir / doc["image"]), dtype=np.float64)[::-1]
    occupied, unknown = _expected_trinary(v, doc["occupied_thresh"], doc["free_thresh"], bool(doc["negate"]))
    # Unknown is its own state (ROS trinary): not an obstacle cell, but planned as one by default.
    assert np.array_equal(g.occupancy, occupied)
    assert np.array_equal(g.unknown, unknown)
    assert np.array_equal(g.resolve_unknown("obstacle").occupancy, occupied | unknown)
    assert g.meta["ros"]["unknown_cells"] == int(unknown.sum())
    # depot's free_thresh 0.25 makes its grey 205 (p = 50/255 = 0.196) free; the others keep it unknown.
    assert (unknown.sum() > 0) == (name != "depot")
    g_free = load_map(str(yaml_path), unknown_is_obstacle=False)
    assert np.array_equal(g_free.occupancy, occupied) and not g_free.has_unknown
    # Cell centres: origin + (x + 0.5, y + 0.5) * resolution, and back.
    c = np.array([[0, 0], [w - 1, h - 1], [w // 3, h // 2]])
    centres = g.cell_to_grid_m(c)
    assert np.allclose(centres, np.asarray(g.origin) + (c + 0.5) * g.resolution)
    assert np.array_equal(g.world_to_cell(centres), c)


def test_invalid_image_yaml_names_yaml_and_missing_image(ros_maps_dir):
    path = ros_maps_dir / "invalid_image.yaml"
    with pytest.raises(MapFormatError) as info:
        load_map(str(path))
    msg = str(info.value)
    assert str(path) in msg and "invalid.png" in msg and "not found" in msg
    assert "\n" not in msg


# --------------------------------------------------------------------------- y flip, thresholds, modes
def test_one_dark_pixel_in_the_top_row_lands_at_y_h_minus_1(tmp_path):
    px = np.full((5, 7), 254, np.uint8)
    px[0, 2] = 0  # image row 0 = top
    _pgm(tmp_path / "m.pgm", px)
    g = load_ros_map(_yaml(tmp_path / "m.yaml", origin=[1.0, -2.0, 0.0]))
    assert (g.width, g.height) == (7, 5)
    assert np.argwhere(g.occupancy).tolist() == [[4, 2]]  # [y, x]: y = H - 1
    wx, wy = g.cell_to_grid_m((2, 4))
    assert (wx, wy) == pytest.approx((1.0 + 2.5 * 0.1, -2.0 + 4.5 * 0.1))
    # The plain image reader flips the same way.
    assert np.argwhere(load_image_map(tmp_path / "m.pgm").occupancy).tolist() == [[4, 2]]


@pytest.mark.parametrize("negate", [0, 1])
@pytest.mark.parametrize("occ_th,free_th", [(0.65, 0.196), (0.5, 0.1), (0.9, 0.6)])
def test_trinary_thresholds_and_negate_match_map_server(tmp_path, negate, occ_th, free_th):
    v = np.arange(256, dtype=np.uint8).reshape(16, 16)
    _pgm(tmp_path / "m.pgm", v)
    path = _yaml(tmp_path / "m.yaml", negate=negate, occupied_thresh=occ_th, free_thresh=free_th)
    occupied, unknown = _expected_trinary(v[::-1].astype(float), occ_th, free_th, bool(negate))
    assert unknown.any() and occupied.any() and (~occupied & ~unknown).any()
    g = load_ros_map(path)
    assert np.array_equal(g.occupancy, occupied) and np.array_equal(g.unknown, unknown)
    assert np.array_equal(load_ros_map(path, unknown_is_obstacle=False).occupancy, occupied)
    assert g.meta["ros"]["unknown_cells"] == int(unknown.sum())


def test_strict_threshold_comparisons(tmp_path):
    # p = (255 - v) / 255: v = 0 -> p = 1; v = 255 -> p = 0. With occupied_thresh = 1.0 nothing is
    # occupied (p > 1 never holds); with free_thresh = 0.0 nothing is free (p < 0 never holds).
    v = np.array([[0, 255]], np.uint8)
    _pgm(tmp_path / "m.pgm", v)
    g = load_ros_map(_yaml(tmp_path / "m.yaml", occupied_thresh=1.0, free_thresh=0.0), unknown_is_obstacle=False)
    assert not g.occupancy.any() and g.meta["ros"]["unknown_cells"] == 2


def test_raw_mode_uses_values_as_percent(tmp_path):
    v = np.array([[0, 50, 64, 66, 100, 101, 205, 255]], np.uint8)
    _pgm(tmp_path / "m.pgm", v)
    path = _yaml(tmp_path / "m.yaml", mode="raw", occupied_thresh=0.65, free_thresh=0.2, negate=1)
    g = load_ros_map(path, unknown_is_obstacle=False)
    # raw: value/100 thresholded; > 100 unknown; negate ignored (as in map_server).
    assert g.occupancy[0].tolist() == [False, False, False, True, True, False, False, False]
    assert g.meta["ros"]["unknown_cells"] == 2 + 3  # 50, 64 between thresholds; 101, 205, 255 unknown
    assert load_ros_map(path).resolve_unknown().occupancy[0].tolist() == [False, True, True, True, True, True, True, True]


def test_scale_mode_alpha_is_unknown_and_trinary_averages_alpha(tmp_path):
    rgba = np.zeros((1, 4, 4), np.uint8)
    rgba[0, :, :3] = [[255, 255, 255], [255, 255, 255], [0, 0, 0], [0, 0, 0]]
    rgba[0, :, 3] = [255, 0, 255, 128]
    Image.fromarray(rgba, "RGBA").save(tmp_path / "m.png")
    scale = _yaml(tmp_path / "s.yaml", image="m.png", mode="scale")
    g = load_ros_map(scale, unknown_is_obstacle=False)
    assert g.occupancy[0].tolist() == [False, False, True, False]
    assert g.meta["ros"]["unknown_cells"] == 2  # the two non-opaque pixels
    # trinary: shade = (R + G + B + A) / 4: white+transparent -> 0.75 -> p 0.25 (unknown at 0.196);
    # black+alpha 128 -> shade 0.125 -> p 0.875 (occupied).
    tri = _yaml(tmp_path / "t.yaml", image="m.png", mode="trinary")
    g = load_ros_map(tri, unknown_is_obstacle=False)
    assert g.occupancy[0].tolist() == [False, False, True, True]
    assert g.meta["ros"]["unknown_cells"] == 1


def test_colour_and_16_bit_images(tmp_path):
    rgb = np.zeros((2, 2, 3), np.uint8)
    rgb[0, 0] = [255, 255, 255]
    rgb[0, 1] = [255, 0, 0]  # mean 85 -> p = 0.667 > 0.65: occupied
    rgb[1, 0] = [255, 255, 0]  # mean 170 -> p = 0.333: unknown
    rgb[1, 1] = [0, 0, 0]
    Image.fromarray(rgb, "RGB").save(tmp_path / "c.png")
    g = load_ros_map(_yaml(tmp_path / "c.yaml", image="c.png"), unknown_is_obstacle=False)
    assert g.occupancy[::-1].tolist() == [[False, True], [False, True]]
    v16 = np.array([[0, 65535, 30000]], dtype=np.uint16)
    _pgm(tmp_path / "d.pgm", v16, maxval=65535)
    g = load_ros_map(_yaml(tmp_path / "d.yaml", image="d.pgm"), unknown_is_obstacle=False)
    assert g.occupancy[0].tolist() == [True, False, False] and g.meta["ros"]["unknown_cells"] == 1


def test_image_path_relative_to_yaml_folder_and_absolute(tmp_path, monkeypatch):
    sub = tmp_path / "maps"
    sub.mkdir()
    _pgm(sub / "m.pgm", np.array([[0, 254]], np.uint8))
    _yaml(sub / "rel.yaml", image="m.pgm")
    ab = _yaml(tmp_path / "abs.yaml", image=str(sub / "m.pgm"))
    monkeypatch.chdir(tmp_path)
    assert load_map("maps/rel.yaml").occupancy.tolist() == [[True, False]]
    assert load_map(str(ab)).occupancy.tolist() == [[True, False]]


def test_optional_keys_default_to_map_server_saver_values(tmp_path):
    _pgm(tmp_path / "m.pgm", np.array([[0, 150, 205]], np.uint8))  # p = 1, 0.41, 0.196
    (tmp_path / "m.yaml").write_text("image: m.pgm\nresolution: 0.5\norigin: [0, 0, 0]\n")
    g = load_ros_map(tmp_path / "m.yaml", unknown_is_obstacle=False)
    assert g.meta["ros"]["mode"] == "trinary" and g.meta["ros"]["negate"] == 0
    assert g.meta["ros"]["occupied_thresh"] == 0.65 and g.meta["ros"]["free_thresh"] == 0.25
    assert g.occupancy[0].tolist() == [True, False, False] and g.meta["ros"]["unknown_cells"] == 1


# --------------------------------------------------------------------------- bad ROS files
BAD_YAML = {
    "junk": ("image: [unclosed\nresolution: 0.1\n", "not valid YAML"),
    "tab": ("image: m.pgm\n\tresolution: 0.1\n", "not valid YAML"),
    "list": ("- image\n- resolution\n", "expected a mapping"),
    "scalar": ("just some words\n", "expected a mapping"),
    "empty": ("", "empty file"),
    "missing_image": ("resolution: 0.1\norigin: [0, 0, 0]\n", "missing required key(s) image"),
    "missing_two": ("image: m.pgm\n", "resolution, origin"),
    "res_text": ("image: m.pgm\nresolution: fine\norigin: [0, 0, 0]\n", "'resolution' must be a number"),
    "res_negative": ("image: m.pgm\nresolution: -0.05\norigin: [0, 0, 0]\n", "'resolution' must be a finite number in [0.0001, 1000] m/cell"),
    "res_zero": ("image: m.pgm\nresolution: 0\norigin: [0, 0, 0]\n", "'resolution' must be a finite number in [0.0001, 1000] m/cell"),
    "res_nan": ("image: m.pgm\nresolution: .nan\norigin: [0, 0, 0]\n", "'resolution' must be finite"),
    "res_bool": ("image: m.pgm\nresolution: true\norigin: [0, 0, 0]\n", "'resolution' must be a number"),
    "origin_short": ("image: m.pgm\nresolution: 0.1\norigin: [0, 0]\n", "'origin' must be a list [x, y, yaw]"),
    "origin_text": ("image: m.pgm\nresolution: 0.1\norigin: [0, a, 0]\n", "'origin' element 1"),
    "image_empty": ("image: ''\nresolution: 0.1\norigin: [0, 0, 0]\n", "'image' must be a non-empty"),
    "image_number": ("image: 5\nresolution: 0.1\norigin: [0, 0, 0]\n", "'image' must be a non-empty"),
    "occ_high": ("image: m.pgm\nresolution: 0.1\norigin: [0, 0, 0]\noccupied_thresh: 1.5\n", "'occupied_thresh' must be in [0, 1]"),
    "free_negative": ("image: m.pgm\nresolution: 0.1\norigin: [0, 0, 0]\nfree_thresh: -0.1\n", "'free_thresh' must be in [0, 1]"),
    "free_ge_occ": ("image: m.pgm\nresolution: 0.1\norigin: [0, 0, 0]\nfree_thresh: 0.7\noccupied_thresh: 0.65\n", "must be smaller than"),
    "mode": ("image: m.pgm\nresolution: 0.1\norigin: [0, 0, 0]\nmode: fancy\n", "'mode' must be one of"),
    "negate": ("image: m.pgm\nresolution: 0.1\norigin: [0, 0, 0]\nnegate: 2\n", "'negate' must be 0 or 1"),
    "start": ("image: m.pgm\nresolution: 0.1\norigin: [0, 0, 0]\nspraypath_start: [9, 0]\n", "spraypath_start [9, 0] lies outside"),
    "meta_goal": ("image: m.pgm\nresolution: 0.1\norigin: [0, 0, 0]\nspraypath_meta: {goal: [0, 3]}\n", "spraypath_meta: goal (0, 3) lies outside"),
    "meta_list": ("image: m.pgm\nresolution: 0.1\norigin: [0, 0, 0]\nspraypath_meta: [1]\n", "stored metadata must be a mapping"),
    "start_text": ("image: m.pgm\nresolution: 0.1\norigin: [0, 0, 0]\nspraypath_goal: [a, 0]\n", "spraypath_goal must be a cell"),
}


@pytest.mark.parametrize("case", sorted(BAD_YAML))
def test_bad_ros_yaml_is_named_with_the_problem(tmp_path, case):
    text, expected = BAD_YAML[case]
    _pgm(tmp_path / "m.pgm", np.array([[0, 254]], np.uint8))
    path = tmp_path / f"{case}.yaml"
    path.write_text(text)
    with pytest.raises(MapFormatError) as info:
        load_map(str(path))
    msg = str(info.value)
    assert str(path) in msg and expected in msg, msg
    assert "\n" not in msg


@pytest.mark.parametrize(
    "content,expected",
    [
        (b"P5\n30 10\n255\n" + bytes(100), "truncated"),
        (b"this is not an image at all", "not a readable image"),
        (b"", "not a readable image"),
    ],
    ids=["truncated", "text", "empty"],
)
def test_bad_image_behind_a_yaml_names_both_files(tmp_path, content, expected):
    (tmp_path / "m.pgm").write_bytes(content)
    path = _yaml(tmp_path / "m.yaml")
    with pytest.raises(MapFormatError) as info:
        load_map(str(path))
    msg = str(info.value)
    assert str(path) in msg and str(tmp_path / "m.pgm") in msg and expected in msg, msg


def test_bad_plain_images_are_named(tmp_path):
    (tmp_path / "t.pgm").write_bytes(b"P5\n30 10\n255\n" + bytes(10))
    with pytest.raises(MapFormatError, match=r"t\.pgm.*truncated"):
        load_map(str(tmp_path / "t.pgm"))
    with pytest.raises(ValueError, match="threshold"):
        load_image_map(tmp_path / "t.pgm", threshold=1.5)


def test_bad_movingai_char_through_load_map(tmp_path):
    path = tmp_path / "bad.map"
    path.write_text("type octile\nheight 2\nwidth 3\nmap\n...\n.x.\n")
    with pytest.raises(MapFormatError) as info:
        load_map(str(path))
    assert str(path) in str(info.value) and "'x'" in str(info.value)


# --------------------------------------------------------------------------- images
def test_image_threshold_and_negate(tmp_path):
    v = np.array([[0, 100, 127, 128, 200, 255]], np.uint8)
    Image.fromarray(v).save(tmp_path / "g.png")
    assert load_image_map(tmp_path / "g.png").occupancy[0].tolist() == [True, True, True, False, False, False]
    assert load_image_map(tmp_path / "g.png", threshold=0.8).occupancy[0].tolist() == [True, True, True, True, True, False]
    assert load_image_map(tmp_path / "g.png", negate=True).occupancy[0].tolist() == [False, False, False, True, True, True]
    g = load_image_map(tmp_path / "g.png", resolution=0.25, origin=(1.0, 2.0))
    assert g.resolution == 0.25 and g.origin == (1.0, 2.0)
    g = load_map(str(tmp_path / "g.png"), image_threshold=0.8)
    assert g.occupancy.sum() == 5 and g.resolution == 1.0 and g.origin == (0.0, 0.0)


def test_image_stored_metadata_is_used_checked_or_ignored(tmp_path):
    px = b"\x00\xfe"
    (tmp_path / "ok.pgm").write_bytes(b'P5\n# spraypath {"resolution": 0.5, "origin": [1, 2], "meta": {"start": [1, 0]}}\n2 1\n255\n' + px)
    g = load_map(str(tmp_path / "ok.pgm"))
    assert g.resolution == 0.5 and g.origin == (1.0, 2.0) and g.meta["start"] == (1, 0)
    (tmp_path / "junk.pgm").write_bytes(b"P5\n# spraypath {not json\n2 1\n255\n" + px)
    g = load_map(str(tmp_path / "junk.pgm"))
    assert g.resolution == 1.0 and g.occupancy.tolist() == [[True, False]]
    (tmp_path / "res.pgm").write_bytes(b'P5\n# spraypath {"resolution": -1}\n2 1\n255\n' + px)
    with pytest.raises(MapFormatError, match=r"res\.pgm: bad stored spraypath metadata.*resolution"):
        load_map(str(tmp_path / "res.pgm"))
    (tmp_path / "start.pgm").write_bytes(b'P5\n# spraypath {"meta": {"start": [5, 0]}}\n2 1\n255\n' + px)
    with pytest.raises(MapFormatError, match=r"start\.pgm.*start \(5, 0\) lies outside the 2 x 1 map"):
        load_map(str(tmp_path / "start.pgm"))


# --------------------------------------------------------------------------- round trips
def _grids():
    return st.builds(
        lambda w, h, seed, p, res, ox, oy: GridMap(
            np.random.default_rng(seed).random((h, w)) < p, resolution=res, origin=(ox, oy), name=f"g{seed}"
        ),
        st.integers(1, 40), st.integers(1, 40), st.integers(0, 2**31), st.floats(0.0, 1.0),
        st.sampled_from([0.05, 0.1, 0.2, 1.0, 0.03, 1 / 3]),
        st.floats(-100, 100, allow_nan=False), st.floats(-100, 100, allow_nan=False),
    )


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(grid=_grids(), suffix=st.sampled_from([".yaml", ".npz", ".png", ".pgm"]))
def test_save_then_load_is_the_identity(tmp_path, grid, suffix):
    path = tmp_path / f"m{suffix}"
    written = save_map(grid, path)
    assert all(p.is_file() for p in written)
    back = load_map(str(path))
    assert back.occupancy.shape == grid.occupancy.shape
    assert np.array_equal(back.occupancy, grid.occupancy)
    assert back.resolution == grid.resolution
    assert back.origin == grid.origin
    assert back.name == grid.name


def _meta_sans_transient(meta):
    return {k: v for k, v in meta.items() if k not in ("format", "source", "ros", "image")}


@pytest.mark.parametrize("suffix", [".yaml", ".npz", ".png", ".pgm"])
def test_round_trip_keeps_start_goal_yaw_and_meta(tmp_path, suffix):
    g = GridMap(np.eye(6, 9, dtype=bool), resolution=0.05, origin=(-10.0, 2.5), name="eye", yaw_rad=0.25,
                meta={"start": (0, 5), "goal": (8, 0),
                      "generator": {"kind": "test", "params": {"a": 1.5, "b": [1, 2]}}, "note": "é"})
    save_map(g, tmp_path / f"m{suffix}")
    back = load_map(str(tmp_path / f"m{suffix}"))
    assert np.array_equal(back.occupancy, g.occupancy)
    assert back.yaw_rad == pytest.approx(0.25)
    assert back.meta["start"] == (0, 5) and isinstance(back.meta["start"], tuple)
    assert _meta_sans_transient(back.meta) == {
        "start": (0, 5), "goal": (8, 0),
        "generator": {"kind": "test", "params": {"a": 1.5, "b": [1, 2]}}, "note": "é",
    }


def test_ros_writer_output_is_plain_map_server_input(tmp_path):
    g = GridMap(np.array([[True, False, False], [False, False, True]]), resolution=0.1, origin=(1.0, 2.0),
                meta={"start": (1, 0), "goal": (1, 1)}, yaw_rad=-0.5)
    yaml_path, pgm_path = save_ros_map(g, tmp_path / "out.yaml")
    assert pgm_path == tmp_path / "out.pgm"
    doc = yaml.safe_load(yaml_path.read_text())
    assert doc["image"] == "out.pgm" and doc["mode"] == "trinary" and doc["negate"] == 0
    assert doc["origin"] == [1.0, 2.0, -0.5] and doc["resolution"] == 0.1
    assert doc["spraypath_start"] == [1, 0] and doc["spraypath_goal"] == [1, 1]
    px = np.asarray(Image.open(pgm_path))
    assert px.tolist() == [[254, 254, 0], [0, 254, 254]]  # top row = y = 1
    occupied, unknown = _expected_trinary(px[::-1].astype(float), doc["occupied_thresh"], doc["free_thresh"])
    assert not unknown.any() and np.array_equal(occupied, g.occupancy)


def test_native_round_trip_is_exact_and_packed(tmp_path):
    rng = np.random.default_rng(5)
    g = GridMap(rng.random((13, 29)) < 0.4, resolution=0.123456789, origin=(-1e-3, 7.75), name="n",
                meta={"start": (0, 0), "goal": (28, 12), "arr": np.arange(3), "x": np.float32(0.5)})
    path = save_native_map(g, tmp_path / "m.npz")
    with np.load(path) as z:
        assert z["occupancy_bits"].dtype == np.uint8 and z["occupancy_bits"].size == (13 * 29 + 7) // 8
    back = load_native_map(path)
    assert np.array_equal(back.occupancy, g.occupancy) and back.resolution == g.resolution
    assert back.origin == g.origin and back.name == "n"
    assert back.meta["arr"] == [0, 1, 2] and back.meta["x"] == 0.5 and back.meta["format"] == "native"
    # Hand-made files with a plain bool occupancy array load too.
    np.savez(tmp_path / "plain.npz", occupancy=g.occupancy, resolution=0.5, origin=np.array([0.0, 0.0]))
    assert np.array_equal(load_map(str(tmp_path / "plain.npz")).occupancy, g.occupancy)


def _native_fields(**changes):
    g = GridMap(np.zeros((3, 4), bool))
    fields = dict(format=np.array("spraypath-map"), version=np.array(1), shape=np.array([3, 4]),
                  occupancy_bits=np.packbits(g.occupancy.ravel()), resolution=np.array(0.1),
                  origin=np.array([0.0, 0.0]), name=np.array("x"), meta_json=np.array("{}"))
    fields.update(changes)
    return {k: v for k, v in fields.items() if v is not None}


BAD_NATIVE = {
    "missing_bits": (dict(occupancy_bits=None), "missing field(s) occupancy_bits"),
    "missing_res": (dict(resolution=None), "missing field(s) resolution"),
    "short_bits": (dict(occupancy_bits=np.zeros(1, np.uint8)), "has 1 bytes, a 4 x 3 map needs 2"),
    "bits_dtype": (dict(occupancy_bits=np.zeros(2, np.int32)), "'occupancy_bits' must be a 1-D uint8"),
    "shape": (dict(shape=np.array([3, 0])), "'shape' must be two positive integers"),
    "res_neg": (dict(resolution=np.array(-1.0)), "'resolution' must be a finite number in [0.0001, 1000] m/cell"),
    "res_nan": (dict(resolution=np.array(np.nan)), "'resolution' must be a finite number in [0.0001, 1000] m/cell"),
    "origin": (dict(origin=np.array([0.0, np.inf])), "'origin' must be two finite numbers"),
    "origin_len": (dict(origin=np.array([0.0])), "'origin' must be two finite numbers"),
    "format": (dict(format=np.array("other")), "expected 'spraypath-map'"),
    "version": (dict(version=np.array(99)), "unsupported version"),
    "meta_json": (dict(meta_json=np.array("{not json")), "'meta_json' is not valid JSON"),
    "meta_list": (dict(meta_json=np.array("[1, 2]")), "stored metadata must be a mapping"),
    "meta_start": (dict(meta_json=np.array(json.dumps({"start": [4, 0]}))), "meta: start (4, 0) lies outside"),
    "meta_goal": (dict(meta_json=np.array(json.dumps({"goal": [1.5, 0]}))), "goal must be a cell"),
    "name": (dict(name=np.array([1, 2])), "'name' must be a string"),
}


@pytest.mark.parametrize("case", sorted(BAD_NATIVE))
def test_bad_native_files_are_named(tmp_path, case):
    changes, expected = BAD_NATIVE[case]
    path = tmp_path / f"{case}.npz"
    np.savez(path, **_native_fields(**changes))
    with pytest.raises(MapFormatError) as info:
        load_map(str(path))
    assert str(path) in str(info.value) and expected in str(info.value), str(info.value)


def test_native_not_a_zip_and_pickles_refused(tmp_path):
    (tmp_path / "junk.npz").write_bytes(b"not a zip file")
    with pytest.raises(MapFormatError, match=r"junk\.npz: not a spraypath \.npz map"):
        load_map(str(tmp_path / "junk.npz"))
    np.savez(tmp_path / "obj.npz", **_native_fields(name=np.array([{"a": 1}], dtype=object)))
    with pytest.raises(MapFormatError, match=r"obj\.npz"):
        load_map(str(tmp_path / "obj.npz"))


# --------------------------------------------------------------------------- load_map / save_map dispatch
def test_generator_specs():
    g = load_map("random:200:0.1:1")
    assert g.shape == (200, 200) and g.occupancy.sum() == 4000
    assert g.meta["start"] == (3, 3) and g.meta["goal"] == (195, 195)
    assert not g.occupancy[3, 3] and not g.occupancy[195, 195]
    assert g.name == "random:200:0.1:1" and g.meta["format"] == "random"
    assert g.meta["generator"]["spec"] == "random:200:0.1:1"
    h = load_map("random:60x40:0.2:3:0.5")
    assert (h.width, h.height) == (60, 40) and h.resolution == 0.5 and h.occupancy.sum() == 480
    assert np.array_equal(load_map("random:60X40:0.2:3:0.5").occupancy, h.occupancy)
    t = load_map("tunnel:7")
    assert (t.width, t.height) == (200, 100) and t.resolution == 0.2 and t.meta["format"] == "tunnel"
    assert load_map("tunnel:7:0.1").shape == (200, 400)


@pytest.mark.parametrize(
    "spec,expected",
    [
        ("random:50:0.1", "random needs random:SIZE:DENSITY:SEED"),
        ("random:50:abc:1", "DENSITY must be a number"),
        ("random:50:1.5:1", "DENSITY must be in [0, 1]"),
        ("random:50:nan:1", "DENSITY must be in [0, 1]"),
        ("random:0:0.1:1", "SIZE must be >= 1"),
        ("random:5x:0.1:1", "SIZE height must be an integer"),
        ("random:50:0.1:-1", "SEED must be >= 0"),
        ("random:50:0.1:1:0", "RESOLUTION must be in (0, inf]"),
        ("random:3:1.0:1", "only 7 cells"),
        ("tunnel:", "SEED must be an integer"),
        ("tunnel:7:2", "RESOLUTION must be in (0, 1]"),
        ("tunnel:7:0.1:3", "tunnel needs tunnel:SEED[:RESOLUTION]"),
        ("preset:no_such_map", "no bundled map named 'no_such_map'"),
        ("nowhere_at_all", "no such file, and not a generator spec"),
        ("", "empty"),
    ],
)
def test_bad_specs_name_the_spec_and_the_accepted_forms(spec, expected):
    with pytest.raises(MapFormatError) as info:
        load_map(spec)
    msg = str(info.value)
    assert expected in msg, msg
    if spec:
        assert repr(spec) in msg
    assert "random:SIZE:DENSITY:SEED" in msg and "tunnel:SEED" in msg and ".yaml" in msg


def test_missing_files_and_unknown_extensions(tmp_path):
    with pytest.raises(MapFormatError, match=r"missing\.yaml: map file not found"):
        load_map(str(tmp_path / "missing.yaml"))
    (tmp_path / "m.txt").write_text("hello")
    with pytest.raises(MapFormatError, match=r"unknown map file type '\.txt'.*Accepted"):
        load_map(str(tmp_path / "m.txt"))
    with pytest.raises(MapFormatError, match="is not a file"):
        load_map(str(tmp_path))
    with pytest.raises(MapFormatError, match=r"cannot write maps of type '\.map'.*\.yaml"):
        save_map(GridMap(np.zeros((2, 2), bool)), tmp_path / "x.map")


def test_presets_and_the_bundled_default_map():
    names = list_presets()
    assert "tunnel_default.yaml" in names and "presets/arena.map" in names
    assert "presets/tb3_sandbox.yaml" in names and not any(n.endswith(".pgm") for n in names)
    d = load_map("preset:tunnel_default")
    assert (d.width, d.height) == (200, 100) and d.resolution == 0.2 and d.origin == (0.0, 0.0)
    assert d.meta["start"] and d.meta["goal"] and not d.occupancy[d.meta["start"][1], d.meta["start"][0]]
    assert load_map("preset:arena").shape == (49, 49)
    assert load_map("maze-128-128-2").shape == (128, 128)  # bare name, not a file here
    assert load_map("preset:tb3_sandbox.yaml").shape == (384, 384)


def test_describe_map_is_one_line():
    text = describe_map(load_map("random:30:0.1:2"))
    assert "30 x 30 cells" in text and "1 m/cell" in text and "start (3, 3), goal (28, 28)" in text
    assert "\n" not in text
