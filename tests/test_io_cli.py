"""``spraypath convert`` and ``spraypath generate``: files written, exit codes, one-line errors."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from spraypath.core.generators import tunnel_map
from spraypath.core.io import load_map
from spraypath.studio.cli import main

REPO = Path(__file__).resolve().parent.parent


def run(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def test_convert_ros_to_every_format(capsys, tmp_path, ros_maps_dir):
    src = ros_maps_dir / "tb3_sandbox.yaml"
    ref = load_map(str(src))
    for name in ("a.yaml", "b.npz", "c.png", "d.pgm"):
        rc, out, err = run(capsys, "convert", str(src), str(tmp_path / name))
        assert rc == 0 and err == ""
        assert out.startswith("wrote ") and str(tmp_path / name) in out
        assert "384 x 384 cells" in out and "0.05 m/cell" in out and "origin (-10, -10) m" in out
        back = load_map(str(tmp_path / name))
        assert np.array_equal(back.occupancy, ref.occupancy) and back.origin == ref.origin
    assert (tmp_path / "a.pgm").is_file()  # the ROS writer puts the image beside the YAML


def test_convert_prints_a_loader_warning_as_one_line(capsys, tmp_path, ros_maps_dir):
    rc, out, err = run(capsys, "convert", str(ros_maps_dir / "depot.yaml"), str(tmp_path / "d.npz"))
    assert rc == 0 and out.startswith("wrote ")
    (line,) = err.splitlines()  # not Python's warning format (file, line number, source line)
    assert line.startswith("spraypath convert: warning: depot.yaml: ") and "--unknown-value 205" in line


def test_convert_unknown_free_and_movingai_and_spec(capsys, tmp_path, ros_maps_dir, movingai_dir):
    rc, _, _ = run(capsys, "convert", str(ros_maps_dir / "tb3_sandbox.yaml"), str(tmp_path / "f.npz"), "--unknown-free")
    assert rc == 0
    free = load_map(str(ros_maps_dir / "tb3_sandbox.yaml"), unknown_is_obstacle=False)
    assert np.array_equal(load_map(str(tmp_path / "f.npz")).occupancy, free.occupancy)
    rc, out, _ = run(capsys, "convert", str(movingai_dir / "arena.map"), str(tmp_path / "arena.yaml"))
    assert rc == 0 and "49 x 49 cells" in out
    rc, out, _ = run(capsys, "convert", "random:30:0.1:4", str(tmp_path / "r.yaml"))
    assert rc == 0 and "start (3, 3), goal (28, 28)" in out
    doc = yaml.safe_load((tmp_path / "r.yaml").read_text())
    assert doc["spraypath_start"] == [3, 3] and doc["spraypath_goal"] == [28, 28]


@pytest.mark.parametrize(
    "argv,expected",
    [
        (["convert", "nowhere.yaml", "x.npz"], "nowhere.yaml: map file not found"),
        (["convert", "random:30:0.1", "x.npz"], "bad map spec 'random:30:0.1'"),
        (["convert", "random:30:0.1:1", "x.map"], "cannot write maps of type '.map'"),
        (["convert", "{ros}/invalid_image.yaml", "x.npz"], "image 'invalid.png' not found"),
        (["generate", "tunnel:abc", "--out", "x.yaml"], "SEED must be an integer"),
        (["generate", "somefile.yaml", "--out", "x.yaml"], "SPEC must be random:"),
        (["generate", "tunnel:1", "--set", "bogus=1", "--out", "x.yaml"], "--set 'bogus=1'"),
        (["generate", "tunnel:1", "--set", "rubble_count=many", "--out", "x.yaml"], "rubble_count must be an integer"),
        (["generate", "tunnel:1", "--set", "roadway_width_min_m=9", "--out", "x.yaml"], "TunnelParams.roadway_width_max_m"),
        (["generate", "tunnel:1:abc", "--set", "rubble_count=3", "--out", "x.yaml"], "RESOLUTION must be a number"),
        (["generate", "random:20:0.1:1", "--set", "length_m=50", "--out", "x.yaml"], "--set applies to tunnel"),
    ],
)
def test_bad_input_exits_2_with_one_line(capsys, tmp_path, monkeypatch, ros_maps_dir, argv, expected):
    monkeypatch.chdir(tmp_path)
    argv = [a.replace("{ros}", str(ros_maps_dir)) for a in argv]
    rc, out, err = run(capsys, *argv)
    assert rc == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"spraypath {argv[0]}: error: ") and expected in lines[0], err
    assert not list(tmp_path.iterdir())  # nothing written


def test_generate_tunnel_reproduces_the_bundled_map(capsys, tmp_path):
    rc, out, err = run(capsys, "generate", "tunnel:7", "--out", str(tmp_path / "t.yaml"))
    assert rc == 0 and err == "" and "200 x 100 cells" in out
    assert (tmp_path / "t.yaml").read_text() == (REPO / "assets" / "tunnel_default.yaml").read_text().replace(
        "tunnel_default.pgm", "t.pgm"
    )
    assert (tmp_path / "t.pgm").read_bytes() == (REPO / "assets" / "tunnel_default.pgm").read_bytes()


def test_generate_with_overrides_and_other_formats(capsys, tmp_path):
    rc, _, _ = run(capsys, "generate", "tunnel:3:0.1", "--set", "length_m=60", "--set", "rubble_count=0",
                   "--out", str(tmp_path / "t.npz"))
    assert rc == 0
    g = load_map(str(tmp_path / "t.npz"))
    ref = tunnel_map(3, resolution=0.1, length_m=60.0, rubble_count=0)
    assert np.array_equal(g.occupancy, ref.occupancy) and g.shape == (200, 600)
    assert g.meta["generator"]["overrides"] == {"length_m": 60.0, "rubble_count": 0, "resolution": 0.1}
    rc, out, _ = run(capsys, "generate", "random:40x20:0.2:9", "--out", str(tmp_path / "r.png"))
    assert rc == 0 and "40 x 20 cells" in out
    assert load_map(str(tmp_path / "r.png")).occupancy.sum() == 160


def test_console_script_prints_no_traceback(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "spraypath.studio.cli", "convert", str(tmp_path / "junk.yaml"), str(tmp_path / "o.npz")],
        cwd=REPO, capture_output=True, text=True, timeout=60,
    )
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.strip() == f"spraypath convert: error: {tmp_path / 'junk.yaml'}: map file not found"
