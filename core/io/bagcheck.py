"""What a ROS 2 bag must pass before ``rosbags`` reads it: a bound on what it unpacks, and its
files inside its folder.

``rosbags`` unpacks what a bag holds without a bound: an MCAP chunk is decompressed whole before
its declared size is compared, a rosbag2 folder with ``compression_mode: file`` is decompressed
into a temporary folder, a message-compressed bag's messages one by one. A 50 KB file can so
declare 4 KiB and unpack to gigabytes. :func:`prepare_bag` therefore reads the bag first, without
keeping what it unpacks:

* **Budget.** Everything a bag unpacks counts against one budget, :func:`core.io.limits.unpack_budget`
  (16 bytes per cell of the map cell cap, 400 MB at the default cap), refused with one line
  naming the file and the numbers (:class:`UnpackRefused`).
* **MCAP chunks.** Each chunk record's declared unpacked size is checked against what is left of
  the budget before anything is unpacked; then its zstd or lz4 payload is decompressed in blocks
  of :data:`BLOCK` bytes that are counted and dropped, stopping one byte past the declared size,
  so a chunk that declares little and unpacks to much costs at most its declared size (a frame
  header that declares more than the chunk does is refused unread). The summary's chunk indexes,
  which ``rosbags`` reads chunks by, must repeat those chunks' offsets and sizes.
* **Compressed files** (``compression_mode: file``): decompressed here, in blocks, into a
  temporary copy of the bag, counted against the budget (a declared frame size above it is
  refused unread); ``rosbags`` then reads the uncompressed copy and never decompresses a file.
  Message-compressed bags are read by :func:`core.io.rosbag.load_bag_map` with
  :func:`unpack_bounded`.
* **Files inside the folder.** ``metadata.yaml``'s ``relative_file_paths`` must be relative names
  without ``..`` whose file (``rosbags`` takes the last component) is inside the bag folder once
  links are resolved; every refusal is the one message :data:`BAG_FILES_REFUSED`, whether or not
  the named file exists.
"""

from __future__ import annotations

import contextlib
import os
import re
import struct
from pathlib import Path, PurePath, PurePosixPath
from typing import Any, BinaryIO, Callable

from .errors import MapFormatError
from .limits import BAG_BYTES_PER_CELL, unpack_budget

__all__ = ["UnpackRefused", "Budget", "BLOCK", "BAG_FILES_REFUSED", "bag_files", "check_mcap", "prepare_bag",
           "unpack_bounded", "read_metadata"]

BLOCK = 1 << 20
"""Most bytes unpacked (or read) at once while counting [bytes]."""
MCAP_MAGIC = b"\x89MCAP"
BAG_FILES_REFUSED = ("metadata.yaml's relative_file_paths must name files inside the bag folder (relative names, "
                     "no absolute path, no '..', no link out of the folder)")
"""The one message for a bag file named outside its folder: it says nothing of what is there."""
_COMPRESSIONS = ("zstd", "lz4")


class UnpackRefused(MapFormatError):
    """A bag that would unpack more than it may. ``unpacked`` is the size declared or reached
    [bytes], ``budget`` the budget [bytes]; ``over_budget`` is False when the bag lies about a
    size (raising the cell cap would not help) and True when it is over the budget."""

    def __init__(self, message: str, *, unpacked: int, budget: int, over_budget: bool) -> None:
        super().__init__(message)
        self.unpacked = int(unpacked)
        self.budget = int(budget)
        self.over_budget = bool(over_budget)


class Budget:
    """What a bag may still unpack, under the cell cap ``cap`` [cells]."""

    def __init__(self, cap: int) -> None:
        self.cap = int(cap)
        self.limit = unpack_budget(self.cap)
        self.used = 0

    @property
    def left(self) -> int:
        return max(0, self.limit - self.used)

    def describe(self) -> str:
        return (f"the unpacking budget of {self.limit:,} bytes for a bag ({BAG_BYTES_PER_CELL} bytes per cell of the "
                f"{self.cap:,}-cell map cap)")

    def refuse_declared(self, what: str, declared: int) -> UnpackRefused:
        spent = f" after {self.used:,} bytes unpacked before it" if self.used else ""
        return UnpackRefused(f"{what} declares {declared:,} bytes unpacked{spent}, over {self.describe()}; "
                             "refused before unpacking", unpacked=declared + self.used, budget=self.limit,
                             over_budget=True)


class _Over(Exception):
    """Raised inside the counters when the output passes the limit."""

    def __init__(self, reached: int, *, declared: bool = False) -> None:
        super().__init__(reached)
        self.reached = reached
        self.declared = declared


def _decompressor(compression: str) -> Any:
    if compression == "zstd":
        try:
            from compression import zstd  # Python 3.14
        except ImportError:
            from backports import zstd
        return zstd.ZstdDecompressor()
    import lz4.frame

    return lz4.frame.LZ4FrameDecompressor()


def _declared_size(head: bytes, compression: str) -> int | None:
    """The content size a zstd or lz4 frame header declares [bytes] (None: not declared)."""
    try:
        if compression == "zstd":
            try:
                from compression import zstd
            except ImportError:
                from backports import zstd
            size = zstd.get_frame_info(head).decompressed_size
            return None if size is None else int(size)
        import lz4.frame

        size = int(lz4.frame.get_frame_info(head).get("content_size") or 0)
        return size or None
    except Exception:  # too short or not a frame: the decompressor says so
        return None


class _Counter:
    """Decompresses what it is fed, in blocks of at most :data:`BLOCK` bytes, handing each block
    to ``sink`` and counting them; raises :class:`_Over` once more than ``limit`` bytes came out
    (or the first frame's header declares more). Concatenated frames are read one after the other,
    as ``zstd.decompress`` does. A damaged stream stops the count (``broken``): the reader that
    comes after reports it."""

    def __init__(self, compression: str, limit: int, sink: Callable[[bytes], object] | None = None, *,
                 check_header: bool = True) -> None:
        self.compression = compression
        self.limit = int(limit)
        self.sink = sink
        self.total = 0
        self.broken = False
        self._d = _decompressor(compression)
        self._check_header = check_header

    def feed(self, data: bytes) -> None:
        if self.broken or not data:
            return
        idle = 0  # calls that gave nothing without wanting input: a stuck stream, not a long one
        if self._check_header:
            self._check_header = False
            declared = _declared_size(bytes(data[:64]), self.compression)
            if declared is not None and declared > self.limit:
                raise _Over(declared, declared=True)
        while True:
            if self._d.eof:
                data = (self._d.unused_data or b"") + data
                if not data:
                    return
                self._d = _decompressor(self.compression)
            try:
                out = self._d.decompress(data, max_length=min(BLOCK, self.limit + 1 - self.total))
            except Exception:  # a damaged frame: stop counting; the reader reports it
                self.broken = True
                return
            data = b""
            self.total += len(out)
            if self.total > self.limit:
                raise _Over(self.total)
            stuck = not out and not self._d.eof and not self._d.needs_input  # (an empty frame is not stuck)
            idle = idle + 1 if stuck else 0
            if idle > 64:
                self.broken = True
                return
            if out and self.sink is not None:
                self.sink(out)  # its errors (a full disk) are the caller's
            if self._d.needs_input and not self._d.eof:
                return


def unpack_bounded(data: bytes, compression: str, limit: int, *, strict: bool = False) -> tuple[bytes, bool]:
    """``(at most limit bytes of data unpacked, whether there was more)``; ``compression`` is
    ``zstd`` or ``lz4``. Never holds more than ``limit`` bytes of output. Frame headers are not
    trusted: the output is counted. A damaged or cut stream gives what came out before the damage,
    or with ``strict`` raises ValueError."""
    parts: list[bytes] = []
    c = _Counter(compression, limit, sink=parts.append, check_header=False)
    try:
        c.feed(bytes(data))
    except _Over:
        return b"".join(parts), True
    if strict and (c.broken or not c._d.eof):
        raise ValueError(f"damaged or cut {compression} data")
    return b"".join(parts), False


def _copy_counted(fh: BinaryIO, n: int, counter: _Counter) -> None:
    """Feed ``n`` bytes of ``fh`` to ``counter`` in blocks."""
    while n > 0:
        block = fh.read(min(BLOCK, n))
        if not block:
            return
        n -= len(block)
        counter.feed(block)


def _walk_records(fh: BinaryIO, start: int, end: int, on: Callable[[int, int, int], None]) -> None:
    """Call ``on(offset, opcode, length)`` for each record from ``start`` to ``end``; ``on`` may
    read the record's body from ``fh``."""
    pos = start
    while pos + 9 <= end:
        fh.seek(pos)
        head = fh.read(9)
        if len(head) < 9:
            return
        op, n = head[0], struct.unpack_from("<Q", head, 1)[0]
        on(pos, op, n)
        pos += 9 + n


def check_mcap(f: Path, budget: Budget, *, label: str | None = None) -> None:
    """Refuse the MCAP file ``f`` if its compressed chunks declare, or unpack to, more than what
    is left of ``budget`` (which they are then charged), if a chunk unpacks to more than it
    declares, or if the summary's chunk indexes do not repeat the chunks. Nothing unpacked is kept.
    Not an MCAP file, or unreadable: nothing to check (the reader says so)."""
    name = label or str(f)
    try:
        fh = open(f, "rb")
    except OSError:
        return
    with fh:
        if fh.read(8)[:5] != MCAP_MAGIC:
            return
        size = os.fstat(fh.fileno()).st_size
        chunks: dict[int, tuple[str, int, int]] = {}
        indexes: list[tuple[int, str, int, int]] = []

        def on(pos: int, op: int, n: int) -> None:
            if op == 0x06 and n >= 40:
                body = fh.read(32)
                if len(body) < 32:
                    return
                usize, = struct.unpack_from("<Q", body, 16)
                clen, = struct.unpack_from("<I", body, 28)
                if clen > min(n - 40, 64):
                    return  # malformed: the reader refuses it
                comp = fh.read(clen).decode("utf-8", "replace")
                csize_b = fh.read(8)
                if len(csize_b) < 8:
                    return
                csize, = struct.unpack_from("<Q", csize_b)
                chunks[pos] = (comp, csize, usize)
                if comp not in _COMPRESSIONS:
                    return  # stored as is (its bytes are in the file), or a compression the reader refuses
                what = f"{name}: the MCAP chunk at byte {pos:,}"
                if usize > budget.left:
                    raise budget.refuse_declared(what, usize)
                counter = _Counter(comp, usize)
                try:
                    _copy_counted(fh, csize, counter)  # as many as the reader reads, even past the record
                except _Over as over:
                    how = (f"its {comp} frame declares {over.reached:,}; refused before unpacking" if over.declared
                           else f"refused after unpacking {over.reached:,} bytes of it")
                    raise UnpackRefused(f"{what} unpacks to more than the {usize:,} bytes it declares ({how})",
                                        unpacked=over.reached, budget=budget.limit, over_budget=False) from None
                budget.used += usize
            elif op == 0x08 and n >= 48:
                body = fh.read(min(n, 16 << 20))  # its message index offsets grow with the channels: 10 bytes each
                try:
                    off, = struct.unpack_from("<Q", body, 16)
                    mlen, = struct.unpack_from("<I", body, 32)
                    p = 36 + mlen + 8
                    clen, = struct.unpack_from("<I", body, p)
                    comp = body[p + 4: p + 4 + clen].decode("utf-8", "replace")
                    csize, usize = struct.unpack_from("<QQ", body, p + 4 + clen)
                except struct.error:
                    off, comp, csize, usize = -1, "?", -1, -1  # an index the reader cannot parse either
                indexes.append((off, comp, csize, usize))

        _walk_records(fh, 8, size, on)
        # the summary as the reader finds it: from the footer's summary start, wherever that is
        if size >= 8 + 37:
            fh.seek(size - 37)
            footer = fh.read(37)
            if footer[:9] == b"\x02\x14" + b"\x00" * 7:
                summary_start, = struct.unpack_from("<Q", footer, 9)
                if 8 <= summary_start < size - 37:
                    _walk_records(fh, summary_start, size - 37, lambda pos, op, n: on(pos, op, n) if op == 0x08 else None)
        for off, comp, csize, usize in indexes:
            if chunks.get(off) != (comp, csize, usize):
                raise UnpackRefused(
                    f"{name}: a chunk index in the MCAP summary (offset {off:,}, {csize:,} bytes packed, {usize:,} "
                    "unpacked) does not match the chunk at that offset; refused before unpacking",
                    unpacked=max(usize, 0), budget=budget.limit, over_budget=False)


# ------------------------------------------------------------------------------- rosbag2 folders
def read_metadata(path: Path) -> dict[str, Any]:
    """The ``rosbag2_bagfile_information`` of the folder ``path`` (aliases refused), or {} if it
    has none; MapFormatError for a YAML the safe reader refuses."""
    from .yamlsafe import load_yaml

    try:
        doc = load_yaml((path / "metadata.yaml").read_bytes(), source=f"{path}: metadata.yaml")
    except ValueError as exc:
        raise MapFormatError(str(exc)) from None
    info = doc.get("rosbag2_bagfile_information") if isinstance(doc, dict) else None
    return info if isinstance(info, dict) else {}


def bag_files(path: Path, info: dict[str, Any]) -> list[Path]:
    """The storage files ``metadata.yaml`` names, as the reader finds them (the last component of
    each name, in ``path``); MapFormatError :data:`BAG_FILES_REFUSED` for any that is absolute,
    holds ``..``, is empty or not text, or resolves (through a link) outside ``path``."""
    raw = info.get("relative_file_paths")
    if raw is None:
        return []
    if not isinstance(raw, list):
        raise MapFormatError(f"{path}: {BAG_FILES_REFUSED}")
    root = path.resolve()
    out = []
    for x in raw:
        ok = isinstance(x, str) and x.strip() != "" and "\x00" not in x
        if ok:
            p = PurePosixPath(x.replace("\\", "/"))
            ok = not (p.is_absolute() or ".." in p.parts or x.startswith("~") or re.match(r"^[A-Za-z]:", x))
        name = PurePath(x).name if ok else ""
        if not name or name in (".", ".."):
            raise MapFormatError(f"{path}: {BAG_FILES_REFUSED}")
        target = path / name
        try:
            target.resolve().relative_to(root)
        except (ValueError, OSError, RuntimeError):
            raise MapFormatError(f"{path}: {BAG_FILES_REFUSED}") from None
        out.append(target)
    return out


def _unpack_file(src: Path, dst: Path, budget: Budget) -> None:
    """Decompress the zstd file ``src`` to ``dst`` in blocks, charged to ``budget``."""
    limit = budget.left
    with open(src, "rb") as fin, open(dst, "wb") as fout:
        counter = _Counter("zstd", limit, sink=fout.write)
        try:
            _copy_counted(fin, os.fstat(fin.fileno()).st_size, counter)
        except _Over as over:
            fout.close()
            dst.unlink(missing_ok=True)
            if over.declared:
                raise budget.refuse_declared(f"{src}: its zstd frame", over.reached) from None
            room = budget.describe() if not budget.used else f"the {limit:,} bytes left of {budget.describe()}"
            raise UnpackRefused(f"{src}: the zstd-compressed bag file unpacks to more than {room}; refused after "
                                f"unpacking {over.reached:,} bytes of it (none kept)",
                                unpacked=over.reached + budget.used, budget=budget.limit, over_budget=True) from None
    budget.used += counter.total


def prepare_bag(path: Path, *, cap: int, stack: contextlib.ExitStack) -> Path:
    """Check the bag at ``path`` (module docstring) and return what ``rosbags`` should open:
    ``path`` itself, or for a file-compressed folder an uncompressed copy in a temporary folder
    that ``stack`` removes. Raises :class:`UnpackRefused` or MapFormatError."""
    budget = Budget(cap)
    if not path.is_dir():
        if path.suffix.lower() == ".mcap":
            check_mcap(path, budget)
        return path
    info = read_metadata(path)
    files = bag_files(path, info)
    storage = str(info.get("storage_identifier") or "")
    mode = str(info.get("compression_mode") or "").lower()
    fmt = str(info.get("compression_format") or "")
    if mode != "file" or fmt != "zstd":  # other formats: the reader refuses them before unpacking
        if storage == "mcap":
            for f in files:
                check_mcap(f, budget)
        return path
    import shutil
    import tempfile

    import yaml

    tmp = Path(tempfile.mkdtemp(prefix="spraypath-bag-"))
    stack.callback(shutil.rmtree, tmp, True)
    copy = tmp / path.name
    copy.mkdir()
    if any(not f.exists() for f in files):
        return path  # the reader names the missing file before it unpacks any
    for f in files:
        if not f.is_file():
            raise MapFormatError(f"{path}: {f.name}, named in metadata.yaml, is not a file")
    names = []
    for f in files:
        out = copy / f.stem
        _unpack_file(f, out, budget)
        if storage == "mcap":
            check_mcap(out, budget, label=f"{f} (unpacked)")
        names.append(out.name)
    meta = dict(info, relative_file_paths=names, compression_mode="", compression_format="")
    if isinstance(meta.get("files"), list):
        meta["files"] = [dict(e, path=n) if isinstance(e, dict) else e for e, n in zip(meta["files"], names)]
    (copy / "metadata.yaml").write_text(yaml.safe_dump({"rosbag2_bagfile_information": meta}, sort_keys=False))
    return copy
