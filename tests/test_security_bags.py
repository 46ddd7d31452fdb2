"""Hostile ROS 2 bags: decompression bombs and metadata that points outside the bag.

The bombs are made here, in ``tmp_path``, the way an attacker would: an MCAP chunk that declares
4 KiB and holds a 48 KB zstd frame of 1.5 GB (or an lz4 frame of 1 GB), a chunk that declares more
than the budget, a chunk index that disagrees with its chunk, a rosbag2 folder with
``compression_mode: file`` whose 76 KB file unpacks to 2.9 GB, a message-compressed bag whose
map message unpacks to 1 GB. Oracles: the refusal is one line naming the file and the numbers;
the bytes actually unpacked are counted by wrapping the decompressors (bounded by what the chunk
declares, or the budget); in a child process, peak RSS growth and the largest file written are
bounded by the OS (``ru_maxrss``, ``RLIMIT_FSIZE``) far below what the unfixed readers use.
"""

from __future__ import annotations

import io
import json
import os
import struct
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rosbags")

import yaml  # noqa: E402

from spraypath.core.grid import GridMap  # noqa: E402
from spraypath.core.io import MapFormatError, load_map  # noqa: E402
from spraypath.core.io import bagcheck  # noqa: E402
from spraypath.core.io import limits  # noqa: E402
from spraypath.core.io import rosbag as rb  # noqa: E402

try:
    from compression import zstd  # type: ignore[import-not-found]
except ImportError:
    from backports import zstd
import lz4.frame  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
MAGIC = b"\x89MCAP0\r\n"
MiB = 1 << 20


# ------------------------------------------------------------------ crafting bombs
def _rec(op: int, body: bytes) -> bytes:
    return bytes([op]) + struct.pack("<Q", len(body)) + body


def _s(text: str) -> bytes:
    b = text.encode()
    return struct.pack("<I", len(b)) + b


def zstd_zeros(mib: int, *, declare: bool = False) -> bytes:
    """One zstd frame of ``mib`` MiB of zeros (48 KB for 1.5 GB); ``declare``: many 1 MiB frames
    whose headers each declare their size (what ``zstd.compress`` writes)."""
    if declare:
        return zstd.compress(bytes(MiB)) * mib
    c = zstd.ZstdCompressor()
    block = bytes(MiB)
    return b"".join([c.compress(block, mode=zstd.ZstdCompressor.CONTINUE) for _ in range(mib)] + [c.flush()])


def lz4_zeros(mib: int) -> bytes:
    """One lz4 frame of ``mib`` MiB of zeros whose header declares no size (4 MB for 1 GB)."""
    c = lz4.frame.LZ4FrameCompressor()
    block = bytes(MiB)
    return b"".join([c.begin()] + [c.compress(block) for _ in range(mib)] + [c.flush()])


def mcap_file(usize: int, comp: str, payload: bytes, *, index: tuple[int, int] | None = None) -> bytes:
    """A ros2-profile MCAP holding one chunk that declares ``usize`` bytes unpacked; ``index``:
    also a summary with a chunk index for it declaring (compressed, unpacked) sizes."""
    head = MAGIC + _rec(0x01, _s("ros2") + _s("bomb"))
    chunk_at = len(head)
    chunk = _rec(0x06, struct.pack("<QQQI", 0, 1, usize, 0) + _s(comp) + struct.pack("<Q", len(payload)) + payload)
    body = head + chunk + _rec(0x0F, struct.pack("<I", 0))
    summary_start = 0
    if index is not None:
        summary_start = len(body)
        csize, isize = index
        body += _rec(0x08, struct.pack("<QQQQ", 0, 1, chunk_at, len(chunk)) + struct.pack("<I", 0)
                     + struct.pack("<Q", 0) + _s(comp) + struct.pack("<QQ", csize, isize))
    return body + _rec(0x02, struct.pack("<QQI", summary_start, 0, 0)) + MAGIC


def map_bag(path: Path, size: int = 8) -> Path:
    """A real bag (our writer: zstd-compressed MCAP chunks) with one /map of ``size`` x ``size``."""
    g = GridMap(np.eye(size, dtype=bool))
    with rb.BagWriter(path) as b:
        b.write("/map", rb.grid_to_occupancy_grid(g), 10**9, latched=True)
    return path


def file_compressed(bag: Path, payload: bytes | None = None) -> Path:
    """``bag`` turned into ``compression_mode: file``: its .mcap zstd-compressed (or replaced by
    ``payload``) as ``<name>.mcap.zstd``, as ``ros2 bag record --compression-mode file`` writes."""
    meta_path = bag / "metadata.yaml"
    meta = yaml.safe_load(meta_path.read_text())
    info = meta["rosbag2_bagfile_information"]
    (mcap,) = [bag / n for n in info["relative_file_paths"]]
    data = zstd.compress(mcap.read_bytes()) if payload is None else payload
    mcap.unlink()
    (bag / f"{mcap.name}.zstd").write_bytes(data)
    info.update(compression_mode="file", compression_format="zstd", relative_file_paths=[f"{mcap.name}.zstd"])
    for f in info.get("files") or []:
        f["path"] = f"{mcap.name}.zstd"
    meta_path.write_text(yaml.safe_dump(meta))
    return bag


@pytest.fixture()
def unpacked(monkeypatch):
    """Counts every byte the zstd/lz4 decompressors used by the bag checks hand out."""
    seen = {"bytes": 0}
    real = bagcheck._decompressor

    class Counting:
        def __init__(self, d):
            self._d = d

        def decompress(self, data, max_length=-1):
            out = self._d.decompress(data, max_length=max_length)
            seen["bytes"] += len(out)
            return out

        def __getattr__(self, name):
            return getattr(self._d, name)

    monkeypatch.setattr(bagcheck, "_decompressor", lambda comp: Counting(real(comp)))
    return seen


# ------------------------------------------------------------------ MCAP chunks
@pytest.mark.parametrize("kind", ["zstd one frame, no size", "zstd frames declaring 1 MiB each", "lz4 one frame",
                                  "zstd: 500 empty frames, then the bomb"])
def test_mcap_chunk_that_declares_4_kib_and_holds_a_bomb_is_refused_after_4_kib(tmp_path, unpacked, kind):
    payload = {"zstd one frame, no size": lambda: zstd_zeros(1500),
               "zstd frames declaring 1 MiB each": lambda: zstd_zeros(1500, declare=True),
               "lz4 one frame": lambda: lz4_zeros(600),
               "zstd: 500 empty frames, then the bomb": lambda: zstd.compress(b"") * 500 + zstd_zeros(1500)}[kind]()
    comp = "lz4" if kind.startswith("lz4") else "zstd"
    f = tmp_path / "bomb.mcap"
    f.write_bytes(mcap_file(4096, comp, payload))
    assert f.stat().st_size < 3 * MiB
    with pytest.raises(MapFormatError) as e:
        load_map(f)
    msg = str(e.value)
    assert "\n" not in msg and str(f) in msg
    assert "MCAP chunk at byte 33" in msg and "more than the 4,096 bytes it declares" in msg
    assert unpacked["bytes"] <= 4097  # not a byte more than it declares (plus the one that shows the lie)


def test_mcap_chunk_declaring_more_than_the_budget_is_refused_unread_and_the_budget_follows_the_cap(tmp_path, unpacked):
    cap = 5_000_000  # 16 bytes per cell: 80,000,000 bytes, above the 64 MiB floor
    assert limits.unpack_budget(cap) == limits.BAG_BYTES_PER_CELL * cap == 80_000_000
    f = tmp_path / "big.mcap"
    f.write_bytes(mcap_file(80_000_001, "zstd", zstd.compress(b"\0" * 1000)))
    with pytest.raises(bagcheck.UnpackRefused) as e:
        load_map(f, max_cells=cap)
    msg = str(e.value)
    assert "declares 80,000,001 bytes unpacked" in msg and "budget of 80,000,000 bytes" in msg
    assert "5,000,000-cell map cap" in msg and "refused before unpacking" in msg
    assert e.value.over_budget and unpacked["bytes"] == 0
    # a larger cap raises the budget: the chunk passes the budget; its frame still holds less than it says
    with pytest.raises(MapFormatError) as e2:
        load_map(f, max_cells=6_000_000)
    assert "declares 80,000,001 bytes unpacked" not in str(e2.value)
    # the CLI names the flag that raises it
    from spraypath.studio.cli import main

    rc = main(["convert", str(f), str(tmp_path / "o.npz"), "--max-cells", str(cap)])
    assert rc == 2


def test_cli_refusal_is_one_line_with_the_max_cells_hint(tmp_path, capsys):
    from spraypath.studio.cli import main

    f = tmp_path / "big.mcap"
    f.write_bytes(mcap_file(limits.unpack_budget() + 1, "zstd", zstd.compress(b"\0" * 1000)))
    rc = main(["convert", str(f), str(tmp_path / "o.npz")])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "Traceback" not in err
    assert "budget of 400,000,000 bytes" in err and "--max-cells" in err


def test_mcap_chunk_index_that_disagrees_with_its_chunk_is_refused(tmp_path, unpacked):
    payload = zstd.compress(b"\0" * 4096)
    ok = tmp_path / "ok.mcap"
    ok.write_bytes(mcap_file(4096, "zstd", payload, index=(len(payload), 4096)))
    bagcheck.check_mcap(ok, bagcheck.Budget(limits.DEFAULT_MAX_CELLS))  # index and chunk agree: passes
    lying = tmp_path / "lying.mcap"  # the reader reads chunks by the index: it must repeat the chunk
    lying.write_bytes(mcap_file(4096, "zstd", payload, index=(len(payload) + 10**6, 4096)))
    with pytest.raises(bagcheck.UnpackRefused) as e:
        load_map(lying)
    assert "chunk index in the MCAP summary" in str(e.value) and "does not match" in str(e.value)


def test_a_real_bag_passes_and_is_charged_what_its_chunks_declare(tmp_path):
    bag = map_bag(tmp_path / "b", size=40)
    budget = bagcheck.Budget(limits.DEFAULT_MAX_CELLS)
    bagcheck.check_mcap(bag / "b.mcap", budget)
    assert 1600 < budget.used < 10_000  # the 40 x 40 grid and its records
    assert load_map(bag).shape == (40, 40)


def test_a_damaged_mcap_is_salvaged_without_unpacking_more_than_its_chunks_declare(tmp_path, unpacked):
    # a cut file: the checks see no whole chunk; the salvage that names topics unpacks within bounds
    f = tmp_path / "cut.mcap"
    f.write_bytes(mcap_file(4096, "zstd", zstd_zeros(1500))[:-60])
    with pytest.raises(MapFormatError) as e:
        load_map(f)
    assert "cut.mcap" in str(e.value)
    assert unpacked["bytes"] <= 2 * 4097


# ------------------------------------------------------------------ rosbag2 folders
def test_file_compressed_bag_bomb_is_refused_within_the_budget_and_leaves_no_file(tmp_path, unpacked, monkeypatch):
    import tempfile

    scratch = tmp_path / "tmp"
    scratch.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))
    bag = file_compressed(map_bag(tmp_path / "b"), payload=zstd_zeros(2900))
    assert sum(p.stat().st_size for p in bag.iterdir()) < 200_000
    cap = 1_000_000  # budget: the 64 MiB floor
    with pytest.raises(bagcheck.UnpackRefused) as e:
        load_map(bag, max_cells=cap)
    msg = str(e.value)
    assert str(bag / "b.mcap.zstd") in msg and "\n" not in msg
    assert f"budget of {limits.MIN_UNPACK_BUDGET:,} bytes" in msg and "none kept" in msg
    assert unpacked["bytes"] <= limits.MIN_UNPACK_BUDGET + 1
    assert list(scratch.iterdir()) == []  # the partial copy is gone


def test_file_compressed_bag_whose_frame_declares_more_than_the_budget_is_refused_unread(tmp_path, unpacked):
    c = zstd.ZstdCompressor()
    c.set_pledged_input_size(limits.MIN_UNPACK_BUDGET + 1)
    head = c.compress(bytes(1000), mode=zstd.ZstdCompressor.FLUSH_BLOCK)  # a frame header that declares the size
    bag = file_compressed(map_bag(tmp_path / "b"), payload=head)
    with pytest.raises(bagcheck.UnpackRefused) as e:
        load_map(bag, max_cells=1_000_000)
    assert f"declares {limits.MIN_UNPACK_BUDGET + 1:,} bytes unpacked" in str(e.value)
    assert "refused before unpacking" in str(e.value) and unpacked["bytes"] == 0


def test_an_honest_file_compressed_bag_is_read(tmp_path):
    bag = file_compressed(map_bag(tmp_path / "b", size=30))
    g = load_map(bag)
    assert g.shape == (30, 30) and np.array_equal(g.occupancy, np.eye(30, dtype=bool))
    assert rb.grid_topics(bag) == ["/map"]


def _message_compressed(path: Path, data_for_map: bytes | None) -> Path:
    """A rosbag2 folder with ``compression_mode: message``: written uncompressed, then each stored
    message replaced by its zstd form (or the /map message by ``data_for_map``)."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    g = GridMap(np.eye(12, dtype=bool))
    msg = rb.grid_to_occupancy_grid(g)
    raw = bytes(rb.typestore().serialize_cdr(msg, rb.OCCUPANCY_GRID))
    with Writer(path, version=8, storage_plugin=StoragePlugin.SQLITE3) as w:
        conn = w.add_connection("/map", rb.OCCUPANCY_GRID, typestore=rb.typestore())
        w.write(conn, 10**9, zstd.compress(raw) if data_for_map is None else data_for_map)
    meta = yaml.safe_load((path / "metadata.yaml").read_text())
    meta["rosbag2_bagfile_information"].update(compression_mode="message", compression_format="zstd")
    (path / "metadata.yaml").write_text(yaml.safe_dump(meta))
    return path


def test_message_compressed_bag_reads_and_its_bomb_is_refused_at_one_grid(tmp_path, unpacked):
    g = load_map(_message_compressed(tmp_path / "ok", None))
    assert g.shape == (12, 12) and np.array_equal(g.occupancy, np.eye(12, dtype=bool))
    bomb = _message_compressed(tmp_path / "bomb", zstd_zeros(1000))
    unpacked["bytes"] = 0
    cap = 1_000_000
    with pytest.raises(bagcheck.UnpackRefused) as e:
        load_map(bomb, max_cells=cap)
    assert f"unpacks to more than {cap + 4096:,} bytes" in str(e.value)
    assert unpacked["bytes"] <= cap + 4097


# ------------------------------------------------------------------ bounded in a child process
CHILD = textwrap.dedent("""
    import json, resource, signal, sys
    from spraypath.core.io import load_map
    from spraypath.core.io.limits import unpack_budget
    import spraypath.core.io.rosbag as rb
    CAP = 1_000_000
    # no file may grow past the budget (and a bit): a write beyond fails with EFBIG instead of killing us
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (unpack_budget(CAP) + (16 << 20),) * 2)
    rb.typestore()
    out = {}
    for case, path in json.loads(sys.argv[1]).items():
        before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        try:
            load_map(path, max_cells=CAP)
            out[case] = ["loaded", 0]
        except Exception as exc:
            out[case] = [type(exc).__name__ + ": " + str(exc),
                         (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before) * 1024]
    print(json.dumps(out))
""")


def test_bombs_keep_memory_and_disk_bounded_in_a_child_process(tmp_path):
    (tmp_path / "zstd.mcap").write_bytes(mcap_file(4096, "zstd", zstd_zeros(1500)))   # 1.5 GB
    (tmp_path / "lz4.mcap").write_bytes(mcap_file(4096, "lz4", lz4_zeros(1000)))      # 1 GB
    file_compressed(map_bag(tmp_path / "filebag"), payload=zstd_zeros(2900))            # 2.9 GB on disk
    _message_compressed(tmp_path / "msgbag", zstd_zeros(1000))                          # 1 GB message
    cases = {"zstd chunk": tmp_path / "zstd.mcap", "lz4 chunk": tmp_path / "lz4.mcap",
             "file-compressed": tmp_path / "filebag", "message-compressed": tmp_path / "msgbag"}
    env = dict(os.environ, PYTHONPATH=str(ROOT), TMPDIR=str(tmp_path))
    r = subprocess.run([sys.executable, "-c", CHILD, json.dumps({k: str(v) for k, v in cases.items()})],
                       capture_output=True, text=True, env=env, cwd=ROOT, timeout=240)
    assert r.returncode == 0, r.stderr[-2000:]
    got = json.loads(r.stdout.strip().splitlines()[-1])
    for case, (what, grew) in got.items():
        assert what.startswith("UnpackRefused: "), (case, what)  # not a write that failed at the file-size limit
        assert grew < 500 * MiB, (case, grew)
    assert "refused before unpacking" in got["zstd chunk"][0] or "refused after unpacking 4,097" in got["zstd chunk"][0]


# ------------------------------------------------------------------ the studio
def _zip(files: dict[str, bytes], folder: str = "b") -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for name, data in files.items():
            z.writestr(f"{folder}/{name}", data)
    return buf.getvalue()


def test_studio_upload_of_bag_bombs_is_refused_naming_the_upload(tmp_path, unpacked):
    from spraypath.studio.mapfiles import UploadCollector

    bag = file_compressed(map_bag(tmp_path / "b"), payload=zstd_zeros(1000))
    col = UploadCollector()
    try:
        with pytest.raises(MapFormatError) as e:
            col.add("bomb.mcap", mcap_file(4096, "zstd", zstd_zeros(1500)))
        assert str(e.value).startswith("bomb.mcap: the MCAP chunk at byte 33 unpacks to more than the 4,096 bytes")
        with pytest.raises(MapFormatError) as e:
            col.add("bag.zip", _zip({f.name: f.read_bytes() for f in bag.iterdir()}))
        msg = str(e.value)
        assert msg.startswith("bag.zip/b.mcap.zstd: the zstd-compressed bag file unpacks to more than"), msg
        assert "/tmp" not in msg and "spraypath-" not in msg
        # the same bomb under a plain .mcap name (rosbags decompresses whatever metadata.yaml names)
        meta = (bag / "metadata.yaml").read_text().replace("b.mcap.zstd", "b.mcap")
        with pytest.raises(MapFormatError) as e:
            col.add("disguised.zip", _zip({"metadata.yaml": meta.encode(), "b.mcap": (bag / "b.mcap.zstd").read_bytes()}))
        assert str(e.value).startswith("disguised.zip/b.mcap: the zstd-compressed bag file unpacks"), str(e.value)
        assert unpacked["bytes"] <= 4097 + 2 * (limits.unpack_budget() + 1)
        # an honest file-compressed bag, zipped, opens
        honest = file_compressed(map_bag(tmp_path / "h", size=10))
        grid, _ = col.add("honest.zip", _zip({f.name: f.read_bytes() for f in honest.iterdir()}, folder="h"))
        assert grid is not None and grid.shape == (10, 10)
    finally:
        col.close()


# ------------------------------------------------------------------ metadata pointing outside the upload
def _metadata_listing(bag: Path, paths: list[str]) -> str:
    """``bag``'s metadata.yaml with its topic list emptied (so a damaged bag's topics come from its
    files) and its files replaced by ``paths``."""
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())
    info = meta["rosbag2_bagfile_information"]
    info["relative_file_paths"] = paths
    info["topics_with_message_count"] = []
    return yaml.safe_dump(meta)


def test_zipped_bag_metadata_pointing_outside_the_upload_reads_nothing_and_says_one_thing(tmp_path, monkeypatch):
    from spraypath.studio.mapfiles import UploadCollector

    secret = tmp_path / "elsewhere" / "secret_bag"  # a real bag on the server, outside any upload
    secret.parent.mkdir()
    with rb.BagWriter(secret) as b:
        b.write("/secret_topic", rb.twist_msg(0.1, 0.2), 10**9)
    secret_file = secret / "secret_bag.mcap"
    assert secret_file.is_file()
    opened: list[str] = []
    real_open = open

    def spy_open(file, *a, **k):
        opened.append(str(file))
        return real_open(file, *a, **k)

    decoy = map_bag(tmp_path / "decoy")
    pointers = {
        "absolute, exists": str(secret_file),
        "absolute, missing": str(secret.parent / "no_such_bag.mcap"),
        "../, exists": "../" * 30 + os.path.relpath(secret_file, "/"),  # up to / from any upload folder
        "../, missing": "../" * 30 + os.path.relpath(secret.parent / "nothing_here.mcap", "/"),
    }
    messages = {}
    col = UploadCollector()
    try:
        import builtins

        monkeypatch.setattr(builtins, "open", spy_open)
        monkeypatch.setattr(io, "open", spy_open)  # Path.open / read_bytes
        for case, pointer in pointers.items():
            files = {"metadata.yaml": _metadata_listing(decoy, [pointer]).encode(), "decoy.mcap": b"\x89MCAP0\r\n cut"}
            with pytest.raises(MapFormatError) as e:
                col.add("bag.zip", _zip(files))
            messages[case] = str(e.value)
    finally:
        monkeypatch.undo()
        col.close()
    assert len(set(messages.values())) == 1, messages  # the same words whether the file exists or not
    (msg,) = set(messages.values())
    assert msg == f"bag.zip: {bagcheck.BAG_FILES_REFUSED}"
    assert "secret" not in msg
    assert not [f for f in opened if "elsewhere" in f]  # nothing outside the upload was opened


def test_bag_folder_whose_file_links_out_of_it_is_refused_like_any_outside_path(tmp_path):
    secret = tmp_path / "elsewhere"
    with rb.BagWriter(secret / "s") as b:
        b.write("/secret_topic", rb.twist_msg(0.1, 0.2), 10**9)
    decoy = map_bag(tmp_path / "decoy")
    msgs = []
    for i, target in enumerate([secret / "s" / "s.mcap", secret / "missing.mcap"]):
        bag = tmp_path / f"bag{i}"
        bag.mkdir()
        (bag / "metadata.yaml").write_text(_metadata_listing(decoy, ["link.mcap"]))
        (bag / "link.mcap").symlink_to(target)
        with pytest.raises(MapFormatError) as e:
            load_map(bag)
        msgs.append(str(e.value).replace(str(bag), "BAG"))
    assert msgs[0] == msgs[1] == f"BAG: {bagcheck.BAG_FILES_REFUSED}"
    # a link that stays inside the folder is fine
    inside = tmp_path / "inside"
    inside.mkdir()
    (inside / "real.mcap").write_bytes((decoy / "decoy.mcap").read_bytes())
    (inside / "link.mcap").symlink_to(inside / "real.mcap")
    (inside / "metadata.yaml").write_text((decoy / "metadata.yaml").read_text().replace("decoy.mcap", "link.mcap"))
    assert load_map(inside).shape == (8, 8)
