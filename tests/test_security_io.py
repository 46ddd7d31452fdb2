"""Issue 16, core.io and CLI half: hostile and broken inputs fail safe, outputs are atomic.

Every test builds a real hostile file (a tiny PNG whose IHDR declares 30000 x 30000 pixels, a PGM
header of 100000 x 100000, a 600-byte YAML alias bomb, ...) or a real fault (a disk that fills up
mid-write), and checks the outcome: one line naming what is wrong and exit status 2 (1 for an
unexpected error), nothing decoded or allocated at the hostile size, previous outputs intact and
no temp file left behind. Test names say what is attacked.
"""

from __future__ import annotations

import errno
import io
import json
import os
import struct
import subprocess
import sys
import zipfile
import zlib
from pathlib import Path

import numpy as np
import pytest

from spraypath.core.io import MapFormatError, MapTooLarge, cell_limit, load_map
from spraypath.core.io import atomic as atomic_mod
from spraypath.core.io.limits import DEFAULT_MAX_CELLS
from spraypath.core.io.yamlsafe import YAMLRefused, load_yaml
from spraypath.studio.cli import main

REPO = Path(__file__).resolve().parent.parent


# --------------------------------------------------------------------------------- helpers
def run(capsys, *argv):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)


def png_declaring(width: int, height: int, idat: bytes = b"") -> bytes:
    """A PNG whose IHDR declares ``width x height`` 8-bit grey pixels, with ``idat`` as its data."""
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", ihdr) + _chunk(b"IDAT", idat or zlib.compress(b"\0" * 64)) + _chunk(b"IEND", b"")


def valid_png_bomb(width: int, height: int) -> bytes:
    """A complete, decodable all-black grey PNG of ``width x height``: a few hundred KB that would
    decode to width * height bytes (and int64 channels in our reader: 8x that)."""
    comp = zlib.compressobj(9)
    row = b"\0" * (width + 1)  # filter byte + pixels
    parts = [comp.compress(row) for _ in range(height)]
    parts.append(comp.flush())
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", ihdr) + _chunk(b"IDAT", b"".join(parts)) + _chunk(b"IEND", b"")


def npy_header_only(shape, dtype) -> bytes:
    """The header of a ``.npy`` array of ``shape`` and ``dtype`` with no data after it."""
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": np.lib.format.dtype_to_descr(np.dtype(dtype)),
                                               "fortran_order": False, "shape": tuple(shape)})
    return buf.getvalue()


def npz_with(path: Path, members: dict[str, bytes]) -> Path:
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name, data in members.items():
            zf.writestr(name + ".npy", data)
    return path


def npy(arr) -> bytes:
    buf = io.BytesIO()
    np.save(buf, np.asarray(arr), allow_pickle=False)
    return buf.getvalue()


ALIAS_BOMB = """\
image: m.pgm
resolution: 0.05
origin: [0.0, 0.0, 0.0]
spraypath_meta:
  a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]
  b: &b [*a,*a,*a,*a,*a,*a,*a,*a,*a]
  c: &c [*b,*b,*b,*b,*b,*b,*b,*b,*b]
  d: &d [*c,*c,*c,*c,*c,*c,*c,*c,*c]
  e: &e [*d,*d,*d,*d,*d,*d,*d,*d,*d]
  f: &f [*e,*e,*e,*e,*e,*e,*e,*e,*e]
  g: &g [*f,*f,*f,*f,*f,*f,*f,*f,*f]
  h: &h [*g,*g,*g,*g,*g,*g,*g,*g,*g]
  i: &i [*h,*h,*h,*h,*h,*h,*h,*h,*h]
  j: &j [*i,*i,*i,*i,*i,*i,*i,*i,*i]
"""
"""Under 600 bytes; its metadata expands to 9^10 (3.5 billion) strings when walked."""


def tiny_ros_pair(folder: Path, yaml_text: str) -> Path:
    """A 3 x 2 PGM ``m.pgm`` beside ``map.yaml`` holding ``yaml_text``."""
    (folder / "m.pgm").write_bytes(b"P5\n3 2\n255\n" + bytes([0, 254, 254, 254, 254, 0]))
    y = folder / "map.yaml"
    y.write_text(yaml_text)
    return y


def no_temp_files(folder: Path) -> bool:
    return not [p for p in folder.iterdir() if p.name.endswith(atomic_mod.TEMP_SUFFIX)]


# ========================================================================= 5. one cell cap
def test_default_cap_admits_a_5000_square_map_and_not_one_cell_more():
    assert DEFAULT_MAX_CELLS == 25_000_000
    from spraypath.core.io.limits import check_cells

    check_cells(5000, 5000, what="x")
    with pytest.raises(MapTooLarge, match="5001 x 5000 = 25,005,000 cells is more than the cap of 25,000,000"):
        check_cells(5001, 5000, what="x")


def test_png_whose_ihdr_declares_30000x30000_is_refused_from_its_header(tmp_path, capsys):
    f = tmp_path / "bomb.png"
    f.write_bytes(png_declaring(30000, 30000))
    assert f.stat().st_size < 200
    with pytest.raises(MapTooLarge) as info:
        load_map(f)
    assert info.value.cells == 900_000_000 and info.value.limit == DEFAULT_MAX_CELLS
    rc, out, err = run(capsys, "convert", f, tmp_path / "o.npz")
    line = one_line(err)
    assert rc == 2 and "DecompressionBomb" not in err
    assert "30000 x 30000 = 900,000,000 cells" in line and "cap of 25,000,000 cells" in line and "--max-cells" in line
    assert not (tmp_path / "o.npz").exists() and no_temp_files(tmp_path)


def test_huge_png_with_the_cap_raised_past_pillows_own_limit_is_still_one_line(tmp_path, capsys):
    f = tmp_path / "bomb.png"
    f.write_bytes(png_declaring(30000, 30000))
    rc, _, err = run(capsys, "convert", f, tmp_path / "o.npz", "--max-cells", "1000000000")
    line = one_line(err)
    assert rc == 2 and "30000 x 30000 image is more than Pillow's decompression-bomb limit" in line
    assert "pass --max-cells" not in line
    assert not (tmp_path / "o.npz").exists()


def test_valid_compressed_png_just_over_the_cap_is_refused_before_decoding(tmp_path, monkeypatch):
    f = tmp_path / "dense.png"
    f.write_bytes(valid_png_bomb(5100, 5000))  # 25.5 M cells, a few hundred KB
    assert f.stat().st_size < 1_000_000
    from PIL import ImageFile

    def no_decoding(self, *a, **k):  # the cap must fire before Pillow decodes a single pixel
        raise AssertionError("decoded")

    monkeypatch.setattr(ImageFile.ImageFile, "load", no_decoding)
    with pytest.raises(MapTooLarge, match="5100 x 5000"):
        load_map(f)


def test_pgm_header_of_100000x100000_is_refused_from_its_header(tmp_path, capsys):
    f = tmp_path / "bomb.pgm"
    f.write_bytes(b"P5\n# a comment\n100000 100000\n255\n" + b"\0" * 100)
    rc, _, err = run(capsys, "plan", f, "--start", "0,0", "--goal", "1,1")
    assert rc == 2 and "100000 x 100000 = 10,000,000,000 cells" in one_line(err)


def test_ros_yaml_pointing_at_a_huge_pgm_names_the_yaml_and_the_size(tmp_path):
    (tmp_path / "m.pgm").write_bytes(b"P5 40000 40000 255\n")
    y = tmp_path / "map.yaml"
    y.write_text("image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n")
    with pytest.raises(MapTooLarge) as info:
        load_map(y)
    assert str(y) in str(info.value) and "40000 x 40000" in str(info.value)


@pytest.mark.parametrize("side", [6000, 65535])
def test_other_image_format_named_png_with_huge_logical_size_is_refused(side, tmp_path):
    # A GIF (not a PNG) under a .png name: its logical screen is checked from Pillow's lazy open,
    # both under Pillow's own bomb limit (6000 x 6000 = 36 M) and over it (65535 x 65535).
    gif = b"GIF89a" + struct.pack("<HHBBB", side, side, 0, 0, 0)
    gif += b"," + struct.pack("<HHHHB", 0, 0, side, side, 0) + b"\x02\x02\x44\x01\x00;"
    f = tmp_path / "notpng.png"
    f.write_bytes(gif)
    with pytest.raises(MapTooLarge, match=f"{side} x {side}" if side == 6000 else "bomb"):
        load_map(f)


def test_movingai_header_declaring_100000x100000_is_refused_before_reading_rows(tmp_path, capsys):
    f = tmp_path / "bomb.map"
    f.write_text("type octile\nheight 100000\nwidth 100000\nmap\n....\n")
    rc, _, err = run(capsys, "convert", f, tmp_path / "o.npz")
    assert rc == 2 and "MovingAI header: 100000 x 100000" in one_line(err)


def test_npz_whose_occupancy_header_declares_100000x100000_is_refused_unread(tmp_path):
    f = npz_with(tmp_path / "bomb.npz", {
        "occupancy": npy_header_only((100000, 100000), np.bool_),  # 10 GB declared, no data
        "resolution": npy(1.0), "origin": npy([0.0, 0.0]),
    })
    with pytest.raises(MapTooLarge, match="'occupancy': 100000 x 100000"):
        load_map(f)


def test_npz_shape_field_of_100000x100000_is_refused_before_unpacking(tmp_path):
    f = npz_with(tmp_path / "shape.npz", {
        "shape": npy(np.array([100000, 100000], dtype=np.int64)),
        "occupancy_bits": npy(np.zeros(8, dtype=np.uint8)),
        "resolution": npy(1.0), "origin": npy([0.0, 0.0]),
    })
    with pytest.raises(MapTooLarge, match="'shape': 100000 x 100000"):
        load_map(f)


def test_npz_occupancy_bits_declaring_a_zip_bomb_is_refused_unread(tmp_path):
    f = npz_with(tmp_path / "bits.npz", {
        "shape": npy(np.array([10, 10], dtype=np.int64)),
        "occupancy_bits": npy_header_only((10**10,), np.uint8),
        "resolution": npy(1.0), "origin": npy([0.0, 0.0]),
    })
    with pytest.raises(MapTooLarge, match="occupancy_bits"):
        load_map(f)


def test_npz_metadata_string_declaring_gigabytes_is_refused_unread(tmp_path):
    f = npz_with(tmp_path / "meta.npz", {
        "occupancy": npy(np.zeros((2, 2), dtype=bool)),
        "resolution": npy(1.0), "origin": npy([0.0, 0.0]),
        "meta_json": npy_header_only((), np.dtype("<U500000000")),  # 2 GB declared
    })
    with pytest.raises(MapTooLarge, match="meta_json"):
        load_map(f)


def test_npz_that_is_a_bare_npy_array_is_refused_without_loading_it(tmp_path):
    f = tmp_path / "bare.npz"
    f.write_bytes(npy_header_only((100000, 100000), np.bool_))
    with pytest.raises(MapFormatError, match="single .npy array"):
        load_map(f)


def test_tunnel_spec_at_a_millimetre_resolution_is_refused_before_generating(capsys, tmp_path):
    with pytest.raises(MapTooLarge, match="40000 x 20000 = 800,000,000 cells"):
        load_map("tunnel:1:0.001")
    rc, _, err = run(capsys, "plan", "tunnel:1:0.001")
    assert rc == 2 and "tunnel:1:0.001" in one_line(err)


def test_generate_with_a_100_km_tunnel_is_refused_before_generating(capsys, tmp_path):
    out = tmp_path / "t.yaml"
    rc, _, err = run(capsys, "generate", "tunnel:1", "--set", "length_m=100000", "--out", out)
    line = one_line(err)
    assert rc == 2 and "500000 x 100 = 50,000,000 cells" in line and "cap of 25,000,000" in line
    assert "100000 m x 20 m at 0.2 m/cell" in line
    assert not out.exists() and not (tmp_path / "t.pgm").exists()


def test_random_spec_of_100000_cells_a_side_is_refused_before_allocating(capsys):
    rc, _, err = run(capsys, "plan", "random:100000:0.1:1")
    assert rc == 2 and "100000 x 100000 = 10,000,000,000 cells" in one_line(err)


def test_experiment_with_size_100000_is_refused_before_the_sweep(capsys, tmp_path, monkeypatch):
    import spraypath.core.experiments

    def no_sweep(*a, **k):
        raise AssertionError("the sweep ran")

    monkeypatch.setattr(core.experiments, "run_sweep", no_sweep)
    out = tmp_path / "res"
    rc, _, err = run(capsys, "experiment", "table4", "--sizes", "100000", "--seeds", "1", "--out", out)
    assert rc == 2 and "--sizes 100000: 100000 x 100000" in one_line(err)
    assert not out.exists()


def test_max_cells_option_lowers_and_raises_the_cap_on_the_command_line(capsys, tmp_path):
    img = np.full((100, 120), 255, dtype=np.uint8)
    from PIL import Image

    f = tmp_path / "m.png"
    Image.fromarray(img).save(f)
    rc, _, err = run(capsys, "convert", f, tmp_path / "a.npz", "--max-cells", "11999")
    assert rc == 2 and "120 x 100 = 12,000 cells is more than the cap of 11,999 cells" in one_line(err)
    rc, out, err = run(capsys, "convert", f, tmp_path / "a.npz", "--max-cells", "12000")
    assert rc == 0 and "120 x 100 cells" in out
    rc, _, err = run(capsys, "convert", f, tmp_path / "a.npz", "--max-cells", "lots")
    assert rc == 2 and "--max-cells" in one_line(err)
    # the cap applies for the command only
    from spraypath.core.io.limits import max_cells

    assert max_cells() == DEFAULT_MAX_CELLS


def test_max_cells_option_raises_the_cap_above_the_default_for_a_generator(capsys, tmp_path):
    with cell_limit(1000):
        with pytest.raises(MapTooLarge):
            load_map("random:40:0.1:1")
    rc, out, _ = run(capsys, "generate", "random:40:0.1:1", "--out", tmp_path / "r.npz", "--max-cells", "1600")
    assert rc == 0
    rc, _, err = run(capsys, "generate", "random:40:0.1:1", "--out", tmp_path / "r.npz", "--max-cells", "1599")
    assert rc == 2 and "1,600 cells" in one_line(err)


def test_max_cells_option_is_on_every_command_that_loads_a_map():
    from spraypath.studio.cli import build_parser

    parser = build_parser()
    for cmd, extra in (("plan", ["m"]), ("track", ["m"]), ("spray", ["m"]), ("convert", ["a", "b"]), ("generate", ["s", "--out", "o"]),
                       ("experiment", ["table4"]), ("studio", [])):
        args = parser.parse_args([cmd, *extra, "--max-cells", "5", "--debug"])
        assert args.max_cells == "5" and args.debug is True


# ===================================================================== 6. YAML alias bombs
def test_alias_bomb_yaml_map_is_refused_by_convert_without_hanging_or_a_zero_byte_output(tmp_path):
    y = tiny_ros_pair(tmp_path, ALIAS_BOMB)
    assert y.stat().st_size <= 600
    old = tmp_path / "out.npz"
    old.write_bytes(b"previous output")
    # A subprocess with a timeout, so a regression fails instead of hanging the suite.
    proc = subprocess.run([sys.executable, "-m", "spraypath.studio.cli", "convert", str(y), str(old)], cwd=REPO,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2, proc.stderr
    line = one_line(proc.stderr)
    assert "aliases (*a) are not accepted" in line and "line 6" in line and str(y) in line
    assert old.read_bytes() == b"previous output" and no_temp_files(tmp_path)


def test_alias_in_a_required_map_key_is_refused_before_it_reaches_an_error_message(tmp_path):
    y = tiny_ros_pair(tmp_path, "big: &x [1, 2, 3]\nimage: m.pgm\nresolution: *x\norigin: [0, 0, 0]\n")
    with pytest.raises(MapFormatError, match=r"aliases \(\*x\)"):
        load_map(y)


def test_merge_key_alias_is_refused():
    from spraypath.core.io.yamlsafe import YAMLAliasRefused

    with pytest.raises(YAMLAliasRefused, match="aliases"):
        load_yaml("base: &b {a: 1}\nother:\n  <<: *b\n")


def test_anchor_without_alias_is_harmless_and_accepted():
    assert load_yaml("a: &x 1\nb: 2\n") == {"a": 1, "b": 2}


def test_deeply_nested_yaml_is_refused_in_one_line_not_a_recursion_error(tmp_path, capsys):
    y = tiny_ros_pair(tmp_path, "image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nspraypath_meta: "
                      + "[" * 5000 + "]" * 5000 + "\n")
    rc, _, err = run(capsys, "convert", y, tmp_path / "o.npz")
    assert rc == 2 and "nested deeper than 100 levels" in one_line(err)


def test_oversized_yaml_map_file_is_refused_before_it_is_read(tmp_path):
    y = tiny_ros_pair(tmp_path, "image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n")
    with open(y, "a") as fh:
        fh.write("#" * (17 * 1024 * 1024))
    with pytest.raises(MapFormatError, match="larger than the"):
        load_map(y)


def test_alias_bomb_in_a_nav_msgs_path_yaml_is_refused():
    from spraypath.core.export import read_path_ros_yaml

    with pytest.raises(YAMLRefused, match="aliases"):
        read_path_ros_yaml("p: &p [{pose: {position: {x: 1, y: 2}}}]\nposes: *p\n")


def test_alias_bomb_yaml_uploaded_to_the_studio_is_refused_by_name(tmp_path):
    from spraypath.studio.mapfiles import UploadCollector

    up = UploadCollector()
    try:
        with pytest.raises(MapFormatError) as info:
            up.add("bomb.yaml", ALIAS_BOMB.encode())
    finally:
        up.close()
    msg = str(info.value)
    assert msg.startswith("bomb.yaml:") and "aliases" in msg and "spraypath-upload" not in msg


# ================================================================= 8. last-resort handler
def test_unexpected_exception_is_one_line_with_a_debug_hint_and_exit_1(capsys, monkeypatch):
    import spraypath.core.io

    def broken(*a, **k):
        raise RuntimeError("an internal bug\nwith a second line")

    monkeypatch.setattr(core.io, "load_map", broken)
    rc, _, err = run(capsys, "convert", "random:10:0.1:1", "x.npz")
    line = one_line(err)
    assert rc == 1
    assert line.startswith("spraypath convert: internal error: RuntimeError: an internal bug")
    assert "rerun with --debug" in line


def test_debug_option_prints_the_traceback_of_an_unexpected_exception(capsys, monkeypatch):
    import spraypath.core.io

    def broken(*a, **k):
        raise RuntimeError("an internal bug")

    monkeypatch.setattr(core.io, "load_map", broken)
    rc, _, err = run(capsys, "convert", "random:10:0.1:1", "x.npz", "--debug")
    assert rc == 1 and "Traceback" in err and "RuntimeError: an internal bug" in err


def test_out_of_memory_during_a_command_is_one_line_not_a_traceback(capsys, monkeypatch):
    import spraypath.core.io

    def oom(*a, **k):
        raise MemoryError()

    monkeypatch.setattr(core.io, "load_map", oom)
    rc, _, err = run(capsys, "convert", "random:10:0.1:1", "x.npz")
    assert rc == 1 and "MemoryError" in one_line(err)


# ======================================================================= 9. atomic outputs
class _FullDisk:
    """A file object that accepts ``budget`` bytes, then fails like a full disk (ENOSPC)."""

    def __init__(self, raw, budget: int) -> None:
        self._raw, self._left = raw, budget

    def write(self, data):
        if len(data) > self._left:
            self._raw.write(data[: self._left])
            self._left = 0
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        self._left -= len(data)
        return self._raw.write(data)

    def __getattr__(self, name):
        return getattr(self._raw, name)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self._raw.close()


def full_disk(monkeypatch, budget: int = 20, only: str | None = None) -> None:
    """Make atomic writes fail with ENOSPC after ``budget`` bytes (for targets containing ``only``)."""
    real = atomic_mod._fdopen

    def fdopen(fd, *a, **k):
        raw = real(fd, *a, **k)
        name = os.readlink(f"/proc/self/fd/{fd}")
        return raw if only is not None and only not in name else _FullDisk(raw, budget)

    monkeypatch.setattr(atomic_mod, "_fdopen", fdopen)


needs_proc = pytest.mark.skipif(not Path("/proc/self/fd").is_dir(), reason="needs /proc/self/fd")


def test_atomic_write_replaces_the_file_and_keeps_its_permissions(tmp_path):
    f = tmp_path / "a.txt"
    f.write_text("old")
    os.chmod(f, 0o640)
    atomic_mod.atomic_write_text(f, "new")
    assert f.read_text() == "new" and (f.stat().st_mode & 0o777) == 0o640 and no_temp_files(tmp_path)


@needs_proc
def test_full_disk_mid_write_leaves_the_previous_file_intact_and_no_temp(tmp_path, monkeypatch):
    f = tmp_path / "a.bin"
    f.write_bytes(b"previous content")
    full_disk(monkeypatch, budget=5)
    with pytest.raises(OSError) as info:
        atomic_mod.atomic_write_bytes(f, b"x" * 1000)
    assert info.value.errno == errno.ENOSPC
    assert f.read_bytes() == b"previous content" and no_temp_files(tmp_path)


def test_full_disk_at_fsync_leaves_the_previous_file_intact_and_no_temp(tmp_path, monkeypatch):
    f = tmp_path / "a.bin"
    f.write_bytes(b"previous content")

    def fsync(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(atomic_mod.os, "fsync", fsync)
    with pytest.raises(OSError):
        atomic_mod.atomic_write_bytes(f, b"new")
    assert f.read_bytes() == b"previous content" and no_temp_files(tmp_path)


def test_out_into_a_missing_folder_names_the_file_not_a_temp_name(tmp_path, capsys):
    out = tmp_path / "no" / "such" / "dir" / "plan.json"
    rc, _, err = run(capsys, "plan", "random:20:0.1:1", "--out", out)
    line = err.strip().splitlines()[-1]
    assert rc == 2 and str(out) in line and "No such file or directory" in line and ".tmp" not in line


def test_exception_while_producing_content_leaves_the_previous_file_intact(tmp_path):
    f = tmp_path / "a.txt"
    f.write_text("previous")
    with pytest.raises(ZeroDivisionError):
        with atomic_mod.atomic_open(f, "w") as fh:
            fh.write("half")
            raise ZeroDivisionError
    assert f.read_text() == "previous" and no_temp_files(tmp_path)


@needs_proc
@pytest.mark.parametrize("name", ["out.npz", "out.png", "out.pgm"])
def test_convert_on_a_full_disk_keeps_the_previous_map(name, tmp_path, monkeypatch, capsys):
    out = tmp_path / name
    assert run(capsys, "convert", "random:30:0.1:1", out)[0] == 0
    before = out.read_bytes()
    full_disk(monkeypatch, budget=50)
    rc, _, err = run(capsys, "convert", "random:30:0.2:2", out)
    assert rc == 2 and "No space left on device" in one_line(err)
    assert out.read_bytes() == before and no_temp_files(tmp_path)


@needs_proc
@pytest.mark.parametrize("failing", [".yaml", ".pgm"])
def test_convert_to_ros_on_a_full_disk_keeps_the_previous_yaml_and_pgm_pair(failing, tmp_path, monkeypatch, capsys):
    out = tmp_path / "out.yaml"
    assert run(capsys, "convert", "random:30:0.1:1", out)[0] == 0
    before = (out.read_bytes(), (tmp_path / "out.pgm").read_bytes())
    full_disk(monkeypatch, budget=10, only=failing)
    rc, _, err = run(capsys, "convert", "random:30:0.2:2", out)
    assert rc == 2 and "No space left" in one_line(err)
    assert (out.read_bytes(), (tmp_path / "out.pgm").read_bytes()) == before and no_temp_files(tmp_path)
    assert load_map(out).meta["generator"]["spec"] == "random:30:0.1:1"


@needs_proc
def test_generate_on_a_full_disk_keeps_the_previous_file(tmp_path, monkeypatch, capsys):
    out = tmp_path / "g.npz"
    assert run(capsys, "generate", "random:20:0.1:1", "--out", out)[0] == 0
    before = out.read_bytes()
    full_disk(monkeypatch)
    assert run(capsys, "generate", "random:20:0.1:2", "--out", out)[0] == 2
    assert out.read_bytes() == before and no_temp_files(tmp_path)


@needs_proc
def test_plan_out_on_a_full_disk_keeps_the_previous_json(tmp_path, monkeypatch, capsys):
    out = tmp_path / "plan.json"
    out.write_text('{"previous": true}\n')
    full_disk(monkeypatch)
    rc, _, err = run(capsys, "plan", "random:20:0.1:1", "--out", out)
    assert rc == 2 and "No space left" in err.strip().splitlines()[-1]
    assert json.loads(out.read_text()) == {"previous": True} and no_temp_files(tmp_path)


@needs_proc
def test_track_out_on_a_full_disk_keeps_the_previous_json(tmp_path, monkeypatch, capsys):
    out = tmp_path / "run.json"
    out.write_text('{"previous": true}\n')
    full_disk(monkeypatch)
    rc, _, err = run(capsys, "track", "random:30:0.1:1", "--seed", "1", "--out", out)
    assert rc == 2 and "No space left" in err.strip().splitlines()[-1]
    assert json.loads(out.read_text()) == {"previous": True} and no_temp_files(tmp_path)


@needs_proc
@pytest.mark.parametrize("failing", ["records.csv", "report.md", "ratios.png"])
def test_experiment_files_on_a_full_disk_keep_the_previous_report(failing, tmp_path, monkeypatch, capsys):
    pytest.importorskip("matplotlib")
    out = tmp_path / "res"
    argv = ["experiment", "table4", "--sizes", "30", "--seeds", "1", "--out", out, "--no-progress"]
    assert run(capsys, *argv)[0] == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert failing in before
    full_disk(monkeypatch, budget=10, only=failing)
    rc, _, err = run(capsys, *argv, "--seeds", "2")
    assert rc == 2 and "No space left" in one_line(err)
    assert (out / failing).read_bytes() == before[failing] and no_temp_files(out)


# ======================================================================== 14. small ones
def test_negative_start_reaches_the_off_the_map_message_not_a_usage_error(capsys):
    rc, _, err = run(capsys, "plan", "random:20:0.1:1", "--start", "-1,3", "--goal", "5,5")
    line = one_line(err)
    assert rc == 2 and "off the map" in line and "(-1, 3)" in line


def test_negative_goal_of_track_reaches_the_off_the_map_message(capsys):
    rc, _, err = run(capsys, "track", "random:20:0.1:1", "--start", "3,3", "--goal", "-2,-7")
    assert rc == 2 and "off the map" in err.strip().splitlines()[-1]


def test_negative_track_seed_names_the_option(capsys):
    rc, _, err = run(capsys, "track", "random:20:0.1:1", "--seed", "-5")
    assert rc == 2 and one_line(err) == "spraypath track: error: --seed must be an integer >= 0, got -5"


@pytest.mark.parametrize("text,value", [("1e-3", 0.001), ("1e-300", 1e-300), ('"0.05"', 0.05), ("5E-2", 0.05)])
def test_yaml_resolution_without_a_dot_is_a_number_as_map_server_reads_it(text, value, tmp_path):
    y = tiny_ros_pair(tmp_path, f"image: m.pgm\nresolution: {text}\norigin: [-1e-3, 2e1, 0]\n")
    g = load_map(y)
    assert g.resolution == value and g.origin == (-0.001, 20.0)


def test_yaml_resolution_that_is_not_a_number_is_still_refused(tmp_path):
    y = tiny_ros_pair(tmp_path, "image: m.pgm\nresolution: fast\norigin: [0, 0, 0]\n")
    with pytest.raises(MapFormatError, match="'resolution' must be a number, got 'fast'"):
        load_map(y)


def test_yaml_integers_stay_integers_with_the_float_resolver():
    assert load_yaml("a: 7\nb: -3\nc: 1.5\nd: 1e3\ne: 0x1F\n") == {"a": 7, "b": -3, "c": 1.5, "d": 1000.0, "e": 31}


def test_experiment_out_under_a_file_fails_before_the_sweep_runs(capsys, tmp_path, monkeypatch):
    import spraypath.core.experiments

    def no_sweep(*a, **k):
        raise AssertionError("the sweep ran")

    monkeypatch.setattr(core.experiments, "run_sweep", no_sweep)
    blocker = tmp_path / "file"
    blocker.write_text("x")
    rc, _, err = run(capsys, "experiment", "table4", "--sizes", "30", "--seeds", "1", "--out", blocker / "sub")
    assert rc == 2 and "--out" in one_line(err) and "cannot write there" in err


def test_robustness_experiment_out_under_a_file_fails_before_the_sweep_runs(capsys, tmp_path, monkeypatch):
    import spraypath.core.experiments.sweep

    def no_sweep(*a, **k):
        raise AssertionError("the sweep ran")

    monkeypatch.setattr(core.experiments.sweep, "run_sweep", no_sweep)
    blocker = tmp_path / "file"
    blocker.write_text("x")
    rc, _, err = run(capsys, "experiment", "robustness", "--seeds", "1", "--out", blocker / "sub")
    assert rc == 2 and "cannot write there" in err.strip().splitlines()[-1]


@needs_proc
def test_spray_out_on_a_full_disk_keeps_the_previous_json(tmp_path, monkeypatch, capsys):
    out = tmp_path / "spray.json"
    out.write_text('{"previous": true}\n')
    full_disk(monkeypatch)
    rc, _, err = run(capsys, "spray", "tunnel:7", "--out", out)
    assert rc == 2 and "No space left" in err.strip().splitlines()[-1]
    assert json.loads(out.read_text()) == {"previous": True} and no_temp_files(tmp_path)


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_experiment_out_in_a_read_only_folder_fails_before_the_sweep_runs(capsys, tmp_path, monkeypatch):
    import spraypath.core.experiments

    monkeypatch.setattr(core.experiments, "run_sweep", lambda *a, **k: (_ for _ in ()).throw(AssertionError("ran")))
    ro = tmp_path / "ro"
    ro.mkdir()
    os.chmod(ro, 0o500)
    try:
        rc, _, err = run(capsys, "experiment", "table4", "--sizes", "30", "--seeds", "1", "--out", ro / "res")
    finally:
        os.chmod(ro, 0o700)
    assert rc == 2 and "cannot write there" in one_line(err)
