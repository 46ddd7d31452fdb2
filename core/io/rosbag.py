"""ROS 2 bags (rosbag2, MCAP or sqlite3 ``.db3``): maps in, and the writer plan and run bags use.

Needs the optional pure-Python ``rosbags`` package (``pip install 'spraypath[bags]'``); without it
every function here raises :class:`MapFormatError` saying so. Messages are built, checked and
serialised with the ``rosbags`` typestore of :data:`ROS_DISTRO` (ROS 2 Humble).

**Reading** (:func:`load_bag_map`): a rosbag2 directory (the folder holding ``metadata.yaml``) or a
single ``.mcap`` / ``.db3`` storage file. ``topic`` (default ``/map``) must carry
``nav_msgs/msg/OccupancyGrid``. The latest message on it is taken; with ``time_s``, the latest one
recorded at or before ``time_s`` seconds after the bag's first message. The message becomes a
:class:`GridMap` exactly as ROS defines an OccupancyGrid (``docs/conventions.md``):

* ``data`` is row-major starting with cell (0, 0): ``data[y * width + x]`` is cell ``(x, y)``,
  i.e. ``occupancy[y, x]`` (no image flip: row ``y = 0`` is the first row of ``data``);
* ``info.origin`` is the pose of cell (0, 0)'s outer corner in ``header.frame_id``: its position's
  x, y is :attr:`GridMap.origin`, its quaternion's yaw (about +z) :attr:`GridMap.yaw_rad` (the grid
  frame is the map frame rotated by that yaw about the origin; every output in metres is rotated
  back with :meth:`GridMap.to_map_frame`). A pose tilted out of the plane (roll or pitch) is
  rejected;
* ``info.resolution`` is a float32 on the wire: it is read as the shortest decimal that is that
  float32 (``0.05``, not ``0.05000000074505806``), so a map's resolution survives a round trip;
* ``-1`` is unknown; ``0..100`` is an occupancy probability ``p = v / 100``, thresholded like
  map_server's trinary mode: occupied if ``p > occupied_thresh``, free if ``p < free_thresh``,
  else unknown (defaults 0.65 and 0.25, map_server's); any other value is unknown.
* unknown cells are :attr:`GridMap.unknown` (their own state, disjoint from the obstacles; planning
  treats them as obstacles), or free with ``unknown_is_obstacle=False``, as for YAML maps.

``meta["bag"]`` records the bag, topic, message time, thresholds and unknown-cell count (one load's
facts, not saved by other writers); ``meta["frame_id"]`` the map's frame (``header.frame_id``).

Every problem is one :class:`MapFormatError` line naming the bag and the topics it does have: no
such topic, a topic of another type, a truncated or unreadable bag, an empty or malformed grid.

**Writing** (:class:`BagWriter`): a rosbag2 directory (format version 8, which Humble's rosbag2
reads), MCAP (zstd-compressed chunks) by default or sqlite3 on request, written in a temporary folder beside the target and
moved into place when complete, so a failed export leaves nothing half-written. It never replaces
an existing path. :func:`grid_to_occupancy_grid` is the inverse of the reading rules (100 occupied,
0 free, -1 for :attr:`GridMap.unknown`); the message builders (``path_msg``, ``odometry_msg``, ``twist_msg``,
``marker_*``) are what :mod:`core.export_bag` composes.
"""

from __future__ import annotations

import contextlib
import math
import os
import shutil
import tempfile
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterable, Iterator, Literal, Sequence

import numpy as np

from ..grid import GridMap, resolution_problem
from .errors import MapFormatError

if TYPE_CHECKING:  # rosbags is an optional extra
    from rosbags.rosbag2 import Writer

__all__ = [
    "BAG_SUFFIXES", "STORAGES", "ROS_DISTRO", "OCCUPANCY_GRID", "INSTALL_HINT",
    "rosbags_available", "is_bag_path", "bag_topics", "grid_topics", "load_bag_map",
    "occupancy_grid_to_grid", "grid_to_occupancy_grid", "BagWriter", "typestore", "new_msg",
    "stamp", "pose", "yaw_to_quaternion", "quaternion_to_yaw", "path_msg", "odometry_msg",
    "twist_msg", "marker", "marker_array",
]

BAG_SUFFIXES = (".mcap", ".db3")
"""Single-file storages :func:`load_bag_map` reads (a rosbag2 directory is read as well)."""
STORAGES = ("mcap", "sqlite3")
"""rosbag2 storage plugins :class:`BagWriter` writes (``.mcap`` / ``.db3`` files)."""
ROS_DISTRO = "humble"
"""The ROS 2 distribution whose message definitions (``rosbags`` typestore) we write and read."""
OCCUPANCY_GRID = "nav_msgs/msg/OccupancyGrid"
INSTALL_HINT = "ROS 2 bags need the optional 'rosbags' package: pip install 'spraypath[bags]' (or pip install rosbags)"

_BAG_VERSION: Literal[8] = 8  # rosbag2 metadata version: 9 changed the QoS encoding to names Humble cannot parse
_OCC_DEFAULTS = {"occupied_thresh": 0.65, "free_thresh": 0.25}


def rosbags_available() -> bool:
    """True when the optional ``rosbags`` package is importable."""
    try:
        import rosbags.rosbag2  # noqa: F401
        import rosbags.typesys  # noqa: F401
    except ImportError:
        return False
    return True


@lru_cache(maxsize=1)
def typestore():
    """The ``rosbags`` typestore of :data:`ROS_DISTRO` (MapFormatError if rosbags is missing)."""
    try:
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise MapFormatError(INSTALL_HINT) from None
    return get_typestore(Stores.ROS2_HUMBLE)


def is_bag_path(path: str | Path) -> bool:
    """True for a rosbag2 directory (holds ``metadata.yaml``) or a ``.mcap`` / ``.db3`` path."""
    p = Path(path)
    if p.is_dir():
        return (p / "metadata.yaml").is_file()
    return p.suffix.lower() in BAG_SUFFIXES


# ---------------------------------------------------------------------------------------- reading
@contextlib.contextmanager
def _open_reader(path: Path, cap: int | None = None) -> Iterator[Any]:
    """An open ``rosbags`` Reader of the bag at ``path``, closed on leaving the block. The bag first
    passes :func:`core.io.bagcheck.prepare_bag` (unpacking budget under the cell cap ``cap``, None:
    the cap in force; its files inside its folder; YAML without aliases)."""
    from .bagcheck import prepare_bag
    from .limits import resolve_limit

    typestore()  # the install hint first
    from rosbags.rosbag2 import Reader

    if not path.exists():
        raise MapFormatError(f"{path}: bag not found")
    if path.is_dir() and not (path / "metadata.yaml").is_file():
        raise MapFormatError(f"{path}: not a rosbag2 directory (no metadata.yaml in it)")
    cap = resolve_limit(cap)
    with contextlib.ExitStack() as stack:
        target = prepare_bag(path, cap=cap, stack=stack)
        try:
            reader = Reader(target)
            reader.open()
        except Exception as exc:  # rosbags raises its own errors, sqlite/apsw ones, struct/zstd ones
            salvaged = _salvage_topics(path, cap)
            where = (_describe_topics(salvaged) if salvaged else "no topic list could be read from it")
            why = _why(exc)
            for p in dict.fromkeys((str(target), str(path))):
                why = why.replace(p + os.sep, "").replace(f"'{p}'", "it").replace(p, "it")
            raise MapFormatError(f"{path}: cannot read the bag, it is truncated or damaged ({why}); {where}") from None
        try:
            yield reader
        finally:
            reader.close()


SALVAGE_BYTES = 64 * 1024 * 1024
"""Most bytes of a damaged storage file read to find its topics [bytes]."""


def _salvage_topics(path: Path, cap: int) -> dict[str, tuple[str, int]]:
    """Best-effort ``{topic: (type, count)}`` of a bag rosbags cannot open: from a directory's
    ``metadata.yaml``, else the schema and channel records readable from the first
    :data:`SALVAGE_BYTES` of a truncated MCAP file (unpacking at most the bag's budget), else the
    topics table of a damaged sqlite3 file (counts -1 where unknown). Only files inside the bag
    folder are read (:func:`core.io.bagcheck.bag_files`). Never raises."""
    from .bagcheck import Budget, bag_files, read_metadata

    try:
        if path.is_dir():
            info = read_metadata(path)
            out = {}
            for t in info.get("topics_with_message_count") or []:
                md = t["topic_metadata"]
                out[str(md["name"])] = (str(md["type"]), int(t.get("message_count", -1)))
            if out:
                return dict(sorted(out.items()))
            files = bag_files(path, info)
        else:
            files = [path]
        out = {}
        budget = Budget(cap)
        for f in files:
            if not f.is_file():
                continue
            if f.suffix.lower() == ".mcap":
                with open(f, "rb") as fh:
                    out.update(_mcap_channels(fh.read(SALVAGE_BYTES), budget))
            elif f.suffix.lower() == ".db3":
                import sqlite3

                con = sqlite3.connect(f"file:{f}?mode=ro&immutable=1", uri=True)
                try:
                    for name, ty in con.execute("SELECT name, type FROM topics"):
                        out[str(name)] = (str(ty), -1)
                finally:
                    con.close()
        return dict(sorted(out.items()))
    except Exception:
        return {}


def _mcap_channels(buf: bytes, budget: Any) -> dict[str, tuple[str, int]]:
    """Topics (count -1) of the complete schema/channel records at an MCAP file's start. A chunk
    is unpacked only as far as it declares and what is left of ``budget`` allows
    (:func:`core.io.bagcheck.unpack_bounded`), so a damaged chunk cannot unpack more."""
    import struct

    from .bagcheck import unpack_bounded

    def walk(b: bytes, pos: int, schemas: dict, out: dict) -> None:
        while pos + 9 <= len(b):
            op, n = b[pos], struct.unpack_from("<Q", b, pos + 1)[0]
            body = b[pos + 9: pos + 9 + n]
            partial = len(body) < n  # the truncation point: only a chunk is read on, as far as it goes
            if partial and op != 0x06:
                return
            pos += 9 + n
            if op == 0x03:  # schema: id u16, name str, encoding str, data bytes
                sid = struct.unpack_from("<H", body, 0)[0]
                ln = struct.unpack_from("<I", body, 2)[0]
                schemas[sid] = body[6: 6 + ln].decode("utf-8", "replace")
            elif op == 0x04:  # channel: id u16, schema id u16, topic str, ...
                sid = struct.unpack_from("<H", body, 2)[0]
                ln = struct.unpack_from("<I", body, 4)[0]
                out[body[8: 8 + ln].decode("utf-8", "replace")] = (schemas.get(sid, "?"), -1)
            elif op == 0x06:  # chunk: start, end u64, size u64, crc u32, compression str, records
                size = struct.unpack_from("<Q", body, 16)[0]
                ln = struct.unpack_from("<I", body, 28)[0]
                comp = body[32: 32 + ln].decode()
                data = body[32 + ln + 8:]
                if comp in ("zstd", "lz4"):  # a cut frame's first part is unpacked too
                    limit = min(size, budget.left)
                    data, _more = unpack_bounded(data, comp, limit)
                    budget.used += len(data)
                elif comp:
                    continue
                walk(data[:size], 0, schemas, out)
                if partial:
                    return

    out: dict[str, tuple[str, int]] = {}
    if buf[:5] == b"\x89MCAP":
        walk(buf, 8, {}, out)
    return out


def _why(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or exc.__class__.__name__
    return text if len(text) <= 200 else text[:197] + "..."


def _topics_of(reader) -> dict[str, tuple[str, int]]:
    return {name: (info.msgtype or "?", int(info.msgcount)) for name, info in sorted(reader.topics.items())}


def _describe_topics(topics: dict[str, tuple[str, int]]) -> str:
    if not topics:
        return "the bag has no topics"

    def count(n: int) -> str:
        return "" if n < 0 else f", {n} msg{'s' if n != 1 else ''}"

    return "topics in the bag: " + ", ".join(f"{t} ({ty}{count(n)})" for t, (ty, n) in topics.items())


def bag_topics(path: str | Path, *, max_cells: int | None = None) -> dict[str, tuple[str, int]]:
    """``{topic: (message type, message count)}`` of a bag, sorted by topic; ``max_cells`` (None:
    the cap in force) sets the unpacking budget (:func:`core.io.limits.unpack_budget`)."""
    with _open_reader(Path(path), max_cells) as reader:
        return _topics_of(reader)


def grid_topics(path: str | Path, *, max_cells: int | None = None) -> list[str]:
    """The bag's ``nav_msgs/msg/OccupancyGrid`` topics that hold at least one message."""
    return [t for t, (ty, n) in bag_topics(path, max_cells=max_cells).items() if ty == OCCUPANCY_GRID and n > 0]


def _check_thresh(occupied_thresh: float, free_thresh: float) -> None:
    for name, v in (("occupied_thresh", occupied_thresh), ("free_thresh", free_thresh)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and 0.0 <= v <= 1.0):
            raise MapFormatError(f"{name} must be in [0, 1], got {v!r}")
    if not free_thresh < occupied_thresh:
        raise MapFormatError(f"free_thresh ({free_thresh}) must be smaller than occupied_thresh ({occupied_thresh})")


def _messages(reader: Any, conns: list, *, path: Path, topic: str, cap: int) -> Iterator[tuple[Any, int, bytes]]:
    """``reader.messages(conns)``, except that a message-compressed bag's messages are unpacked
    here, each to at most one grid of the cap (``cap + 4096`` bytes) and all of them within the
    bag's unpacking budget (:func:`core.io.limits.unpack_budget`), not by ``rosbags`` unbounded."""
    if reader.compression_mode != "message":
        yield from reader.messages(connections=conns)
        return
    from .bagcheck import Budget, UnpackRefused, unpack_bounded

    storages = getattr(reader.storage, "storages", None)
    if storages is None or reader.compression_format != "zstd":
        raise MapFormatError(f"{path}: message-compressed bags ({reader.compression_format}) cannot be read here")
    budget = Budget(cap)
    one = cap + 4096  # one byte per cell plus a header
    for storage in storages:
        mine = [c for c in storage.connections if c.topic == topic and c.msgtype == OCCUPANCY_GRID]
        if not mine:
            continue
        for conn, t_ns, data in storage.messages(mine):
            limit = min(one, budget.left)
            raw, more = unpack_bounded(data, "zstd", limit, strict=True)
            if more:
                if limit == one:
                    msg = (f"{path}: a compressed {topic!r} message unpacks to more than {one:,} bytes, more than a grid "
                           f"of the cap of {cap:,} cells holds; refused after unpacking {one:,} bytes of it")
                else:
                    msg = (f"{path}: the compressed {topic!r} messages unpack to more than {budget.describe()}; "
                           f"refused after unpacking {budget.used + limit:,} bytes")
                raise UnpackRefused(msg, unpacked=budget.used + limit + 1, budget=budget.limit, over_budget=True)
            budget.used += len(raw)
            yield conn, t_ns, raw


def load_bag_map(
    path: str | Path,
    *,
    topic: str = "/map",
    time_s: float | None = None,
    occupied_thresh: float = _OCC_DEFAULTS["occupied_thresh"],
    free_thresh: float = _OCC_DEFAULTS["free_thresh"],
    unknown_is_obstacle: bool = True,
    max_cells: int | None = None,
) -> GridMap:
    """The OccupancyGrid on ``topic`` of the bag at ``path`` as a :class:`GridMap` (module doc).

    ``time_s`` [s after the bag's first message]: take the latest message recorded at or before
    it instead of the bag's latest. ``occupied_thresh`` / ``free_thresh`` in [0, 1]: map_server's
    trinary thresholds on ``p = value / 100``. A grid of more than ``max_cells`` cells (None: the
    cap in force, :mod:`core.io.limits`) raises :class:`MapTooLarge`, judged from the message's
    size before it is decoded.
    """
    from .limits import check_cells, resolve_limit

    cap = resolve_limit(max_cells)
    path = Path(path)
    _check_thresh(occupied_thresh, free_thresh)
    if time_s is not None and not (isinstance(time_s, (int, float)) and math.isfinite(time_s) and time_s >= 0):
        raise MapFormatError(f"map time must be a number of seconds >= 0 after the bag's start, got {time_s!r}")
    with _open_reader(path, cap) as reader:
        topics = _topics_of(reader)
        if topic not in topics:
            grids = [t for t, (ty, _n) in topics.items() if ty == OCCUPANCY_GRID]
            hint = f"; pick one with --map-topic ({', '.join(grids)})" if grids else ""
            raise MapFormatError(f"{path}: no topic {topic!r}; {_describe_topics(topics)}{hint}")
        msgtype, count = topics[topic]
        if msgtype != OCCUPANCY_GRID:
            grids = [t for t, (ty, _n) in topics.items() if ty == OCCUPANCY_GRID]
            hint = f"; OccupancyGrid topics: {', '.join(grids)}" if grids else "; none is an OccupancyGrid"
            raise MapFormatError(f"{path}: topic {topic!r} is {msgtype}, not {OCCUPANCY_GRID}; {_describe_topics(topics)}{hint}")
        start_ns = int(reader.start_time) if reader.message_count else 0
        cutoff = None if time_s is None else start_ns + int(round(time_s * 1e9))
        conns = [c for c in reader.connections if c.topic == topic]
        chosen: tuple[int, bytes] | None = None
        first_ns: int | None = None
        try:
            for _conn, t_ns, raw in _messages(reader, conns, path=path, topic=topic, cap=cap):
                first_ns = t_ns if first_ns is None else min(first_ns, t_ns)
                if cutoff is not None and t_ns > cutoff:
                    continue
                if chosen is None or t_ns >= chosen[0]:
                    chosen = (t_ns, bytes(raw))
        except MapFormatError:
            raise
        except Exception as exc:
            raise MapFormatError(f"{path}: the bag is truncated or damaged ({_why(exc)}); {_describe_topics(topics)}") from None
    if chosen is None:
        if first_ns is None:
            raise MapFormatError(f"{path}: topic {topic!r} has no messages; {_describe_topics(topics)}")
        raise MapFormatError(
            f"{path}: no {topic!r} message at or before {time_s:g} s; the first is at "
            f"{(first_ns - start_ns) / 1e9:.3f} s after the bag's start"
        )
    t_ns, raw = chosen
    if len(raw) > cap + 4096:  # one byte per cell plus a header: too big to be within the cap
        from .errors import MapTooLarge

        raise MapTooLarge(f"{path}: the {topic!r} message holds {len(raw):,} bytes, more than a grid of the cap of "
                          f"{cap:,} cells", cells=len(raw), limit=cap)
    try:
        msg = typestore().deserialize_cdr(raw, OCCUPANCY_GRID)
    except Exception as exc:
        raise MapFormatError(f"{path}: the {topic!r} message at {(t_ns - start_ns) / 1e9:.3f} s is not a valid "
                             f"{OCCUPANCY_GRID} ({_why(exc)})") from None
    src = f"{path} {topic}"
    check_cells(msg.info.width, msg.info.height, what=src, limit=cap)
    grid = occupancy_grid_to_grid(msg, occupied_thresh=occupied_thresh, free_thresh=free_thresh,
                                  unknown_is_obstacle=unknown_is_obstacle, source=src,
                                  name=f"{path.name}{topic}")
    grid.meta["format"] = "bag"
    grid.meta["source"] = str(path)
    grid.meta["bag"].update({
        "path": str(path), "topic": topic, "time_ns": int(t_ns),
        "time_s": round((t_ns - start_ns) / 1e9, 9), "messages_on_topic": int(count),
    })
    return grid


def quaternion_to_yaw(x: float, y: float, z: float, w: float, *, source: str = "origin") -> float:
    """Yaw [rad] about +z of a planar rotation quaternion; MapFormatError if it is tilted or zero.

    The quaternion is normalised first; roll or pitch above 1e-6 rad cannot be a 2-D map frame.
    """
    q = np.array([x, y, z, w], dtype=np.float64)
    n = float(np.linalg.norm(q))
    if not np.isfinite(q).all() or n < 1e-9:
        raise MapFormatError(f"{source}: orientation ({x}, {y}, {z}, {w}) is not a rotation quaternion")
    x, y, z, w = q / n
    # z-axis of the rotated frame: its tilt from +z is the roll/pitch
    zz = 1.0 - 2.0 * (x * x + y * y)
    if zz < math.cos(1e-6):
        tilt = math.degrees(math.acos(max(-1.0, min(1.0, zz))))
        raise MapFormatError(f"{source}: the map origin is tilted {tilt:.3g} deg out of the x-y plane (roll/pitch); "
                             "a 2-D map needs a rotation about z only")
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def yaw_to_quaternion(yaw_rad: float) -> tuple[float, float, float, float]:
    """``(x, y, z, w)`` of the rotation by ``yaw_rad`` about +z."""
    return (0.0, 0.0, math.sin(yaw_rad / 2.0), math.cos(yaw_rad / 2.0))


def occupancy_grid_to_grid(
    msg: Any,
    *,
    occupied_thresh: float = _OCC_DEFAULTS["occupied_thresh"],
    free_thresh: float = _OCC_DEFAULTS["free_thresh"],
    unknown_is_obstacle: bool = True,
    source: str = "OccupancyGrid",
    name: str = "",
) -> GridMap:
    """A deserialised ``nav_msgs/msg/OccupancyGrid`` -> :class:`GridMap` (rules in the module doc)."""
    _check_thresh(occupied_thresh, free_thresh)
    info = msg.info
    w, h = int(info.width), int(info.height)
    # float32 on the wire: take the shortest decimal that is that float32 (0.05, not 0.0500000007)
    res = float(np.format_float_positional(np.float32(info.resolution), unique=True, trim="-"))
    if w < 1 or h < 1:
        raise MapFormatError(f"{source}: the grid is empty ({w} x {h} cells)")
    if resolution_problem(res) is not None:
        raise MapFormatError(f"{source}: resolution {resolution_problem(res)}, got {res!r}")
    data = np.asarray(msg.data)
    if data.size != w * h:
        raise MapFormatError(f"{source}: data holds {data.size} values but width x height = {w} x {h} = {w * h}")
    v = data.astype(np.int16).reshape(h, w)  # row-major from cell (0, 0): v[y, x] is cell (x, y)
    valid = (v >= 0) & (v <= 100)
    p = v / 100.0
    occupied = valid & (p > occupied_thresh)
    free = valid & (p < free_thresh)
    unknown = ~(occupied | free)
    pos = info.origin.position
    ori = info.origin.orientation
    ox, oy = float(pos.x), float(pos.y)
    if not (math.isfinite(ox) and math.isfinite(oy)):
        raise MapFormatError(f"{source}: origin position ({pos.x}, {pos.y}) is not finite")
    yaw = quaternion_to_yaw(float(ori.x), float(ori.y), float(ori.z), float(ori.w), source=source)
    frame = str(msg.header.frame_id or "map")
    meta = {
        "frame_id": frame,
        "bag": {
            "frame_id": frame,
            "occupied_thresh": float(occupied_thresh),
            "free_thresh": float(free_thresh),
            "unknown_cells": int(unknown.sum()),
            "unknown_is_obstacle": bool(unknown_is_obstacle),
            "origin_z_m": float(pos.z),
        },
    }
    return GridMap(occupied, resolution=res, origin=(ox, oy), name=name, meta=meta,
                   unknown=unknown if unknown_is_obstacle else None, yaw_rad=yaw)


def grid_to_occupancy_grid(grid: GridMap, *, stamp_ns: int = 0, frame_id: str | None = None) -> Any:
    """A :class:`GridMap` as a ``nav_msgs/msg/OccupancyGrid``: 100 obstacle, 0 free, -1 for
    :attr:`GridMap.unknown`, row-major from cell (0, 0); the origin pose at ``grid.origin`` facing
    :attr:`GridMap.yaw_rad`; ``header.frame_id`` ``frame_id`` or ``meta["frame_id"]`` or ``map``."""
    data = np.where(grid.occupancy, 100, 0).astype(np.int8)
    data[grid.unknown] = -1
    yaw = float(grid.yaw_rad)
    return new_msg(
        OCCUPANCY_GRID,
        header=_header(stamp_ns, frame_id or _frame(grid)),
        info=new_msg(
            "nav_msgs/msg/MapMetaData",
            map_load_time=stamp(stamp_ns),
            resolution=float(grid.resolution),
            width=grid.width,
            height=grid.height,
            origin=pose(grid.origin[0], grid.origin[1], yaw),
        ),
        data=data.reshape(-1),
    )


def _frame(grid: GridMap) -> str:
    f = grid.meta.get("frame_id")
    return f if isinstance(f, str) and f else "map"


# ---------------------------------------------------------------------------------------- messages
_NUMPY = {"bool": np.bool_, "byte": np.uint8, "char": np.uint8, "int8": np.int8, "uint8": np.uint8,
          "int16": np.int16, "uint16": np.uint16, "int32": np.int32, "uint32": np.uint32,
          "int64": np.int64, "uint64": np.uint64, "float32": np.float32, "float64": np.float64}


def _default_base(name: str):
    if name == "bool":
        return False
    if name in ("string", "wstring"):
        return ""
    if name.startswith("float"):
        return 0.0
    return 0


def _default_field(ts, desc):
    kind, rest = desc
    kind = getattr(kind, "value", kind)
    if kind == 1:  # BASE
        return _default_base(rest[0])
    if kind == 2:  # NAME
        return new_msg(rest, _ts=ts)
    sub, n = rest
    skind = getattr(sub[0], "value", sub[0])
    if kind == 3:  # ARRAY of fixed length n
        if skind == 1 and sub[1][0] in _NUMPY:
            return np.zeros(n, dtype=_NUMPY[sub[1][0]])
        return [_default_field(ts, sub) for _ in range(n)]
    # SEQUENCE
    if skind == 1 and sub[1][0] in _NUMPY:
        return np.zeros(0, dtype=_NUMPY[sub[1][0]])
    return []


def new_msg(typename: str, _ts=None, **fields):
    """A message of ``typename`` from the typestore, every field not given at its zero default
    (a ``geometry_msgs/msg/Quaternion`` defaults to the identity, w = 1, as in ROS)."""
    ts = _ts or typestore()
    if typename not in ts.fielddefs:
        raise ValueError(f"unknown message type {typename!r} in the {ROS_DISTRO} typestore")
    _consts, fdefs = ts.fielddefs[typename]
    names = {n for n, _ in fdefs}
    bad = set(fields) - names
    if bad:
        raise ValueError(f"{typename} has no field(s) {', '.join(sorted(bad))}")
    kwargs = {}
    for n, desc in fdefs:
        if n in fields:
            kwargs[n] = fields[n]
        elif typename == "geometry_msgs/msg/Quaternion" and n == "w":
            kwargs[n] = 1.0
        else:
            kwargs[n] = _default_field(ts, desc)
    return ts.types[typename](**kwargs)


def stamp(t_ns: int):
    """``builtin_interfaces/msg/Time`` of ``t_ns`` nanoseconds (>= 0)."""
    t_ns = int(t_ns)
    if t_ns < 0:
        raise ValueError(f"a ROS time must be >= 0 ns, got {t_ns}")
    return new_msg("builtin_interfaces/msg/Time", sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)


def _header(t_ns: int, frame_id: str):
    return new_msg("std_msgs/msg/Header", stamp=stamp(t_ns), frame_id=str(frame_id))


def pose(x_m: float, y_m: float, yaw_rad: float = 0.0, z_m: float = 0.0):
    """``geometry_msgs/msg/Pose`` at ``(x, y, z)`` [m] facing ``yaw_rad`` about +z."""
    qx, qy, qz, qw = yaw_to_quaternion(float(yaw_rad))
    return new_msg(
        "geometry_msgs/msg/Pose",
        position=new_msg("geometry_msgs/msg/Point", x=float(x_m), y=float(y_m), z=float(z_m)),
        orientation=new_msg("geometry_msgs/msg/Quaternion", x=qx, y=qy, z=qz, w=qw),
    )


def path_msg(points_m: Any, *, stamp_ns: int, frame_id: str = "map"):
    """``nav_msgs/msg/Path`` through a :class:`core.frames.MapPath` (its positions and headings) or
    ``(N, 2)`` map-frame points [m], each pose then facing the direction of travel
    (:func:`core.export.path_yaws_rad`)."""
    from ..frames import MapPath
    from ..headings import path_yaws_rad

    if isinstance(points_m, MapPath):
        p, yaws = np.asarray(points_m.points_m, np.float64).reshape(-1, 2), np.asarray(points_m.yaw_rad, np.float64)
    else:
        p = np.asarray(points_m, dtype=np.float64).reshape(-1, 2)
        yaws = path_yaws_rad(p)
    hdr = _header(stamp_ns, frame_id)
    poses = [new_msg("geometry_msgs/msg/PoseStamped", header=hdr, pose=pose(x, y, th)) for (x, y), th in zip(p, yaws)]
    return new_msg("nav_msgs/msg/Path", header=hdr, poses=poses)


def odometry_msg(x_m: float, y_m: float, yaw_rad: float, v_mps: float, omega_radps: float, *, stamp_ns: int,
                 frame_id: str = "map", child_frame_id: str = "base_link"):
    """``nav_msgs/msg/Odometry``: pose in ``frame_id``, twist (forward speed, turn rate) in the
    robot's ``child_frame_id``, as ROS defines them."""
    twist = new_msg("geometry_msgs/msg/Twist",
                    linear=new_msg("geometry_msgs/msg/Vector3", x=float(v_mps)),
                    angular=new_msg("geometry_msgs/msg/Vector3", z=float(omega_radps)))
    return new_msg(
        "nav_msgs/msg/Odometry",
        header=_header(stamp_ns, frame_id),
        child_frame_id=child_frame_id,
        pose=new_msg("geometry_msgs/msg/PoseWithCovariance", pose=pose(x_m, y_m, yaw_rad)),
        twist=new_msg("geometry_msgs/msg/TwistWithCovariance", twist=twist),
    )


def tf_msg(x_m: float, y_m: float, yaw_rad: float, *, stamp_ns: int, frame_id: str = "map",
           child_frame_id: str = "base_link"):
    """``tf2_msgs/msg/TFMessage`` holding one ``geometry_msgs/msg/TransformStamped``: the pose of
    ``child_frame_id`` in ``frame_id`` (``(x, y)`` [m], ``yaw_rad`` about +z), as a localiser
    broadcasts it on ``/tf``, so that RViz can place the robot's frame and what is drawn in it."""
    qx, qy, qz, qw = yaw_to_quaternion(float(yaw_rad))
    tr = new_msg(
        "geometry_msgs/msg/TransformStamped",
        header=_header(stamp_ns, frame_id),
        child_frame_id=child_frame_id,
        transform=new_msg("geometry_msgs/msg/Transform",
                          translation=new_msg("geometry_msgs/msg/Vector3", x=float(x_m), y=float(y_m), z=0.0),
                          rotation=new_msg("geometry_msgs/msg/Quaternion", x=qx, y=qy, z=qz, w=qw)),
    )
    return new_msg("tf2_msgs/msg/TFMessage", transforms=[tr])


def twist_msg(v_mps: float, omega_radps: float):
    """``geometry_msgs/msg/Twist``: ``linear.x`` [m/s], ``angular.z`` [rad/s] (a ``/cmd_vel``)."""
    return new_msg("geometry_msgs/msg/Twist",
                   linear=new_msg("geometry_msgs/msg/Vector3", x=float(v_mps)),
                   angular=new_msg("geometry_msgs/msg/Vector3", z=float(omega_radps)))


MARKER_TYPES = {"arrow": 0, "cube": 1, "sphere": 2, "cylinder": 3, "line_strip": 4, "line_list": 5, "cube_list": 6,
                "sphere_list": 7, "text": 9}
"""``visualization_msgs/msg/Marker`` type constants we use."""


def marker(kind: str, *, ns: str, id: int, stamp_ns: int, frame_id: str = "map", xy_m=(0.0, 0.0), z_m: float = 0.0,
           scale=(1.0, 1.0, 1.0), rgba=(1.0, 1.0, 1.0, 1.0), points_m: Iterable[Sequence[float]] = (),
           text: str = "", lifetime_s: float = 0.0, delete: bool = False, yaw_rad: float = 0.0,
           colors: Iterable[Sequence[float]] = ()):
    """A ``visualization_msgs/msg/Marker`` of ``kind`` (:data:`MARKER_TYPES`), in metres, its pose
    at ``xy_m``, ``z_m`` facing ``yaw_rad``; ``points_m`` are ``(x, y)`` or ``(x, y, z)`` for list
    and strip kinds, ``colors`` optional per-point RGBA; ``delete`` makes a DELETE action for
    ``(ns, id)``."""
    if kind not in MARKER_TYPES:
        raise ValueError(f"marker kind must be one of {', '.join(MARKER_TYPES)}, got {kind!r}")
    pts = [new_msg("geometry_msgs/msg/Point", x=float(p[0]), y=float(p[1]), z=float(p[2]) if len(p) > 2 else z_m)
           for p in points_m]
    life_ns = int(round(max(0.0, lifetime_s) * 1e9))
    r, g, b, a = (float(c) for c in rgba)
    cols = [new_msg("std_msgs/msg/ColorRGBA", r=float(c[0]), g=float(c[1]), b=float(c[2]), a=float(c[3])) for c in colors]
    return new_msg(
        "visualization_msgs/msg/Marker",
        header=_header(stamp_ns, frame_id), ns=ns, id=int(id), type=MARKER_TYPES[kind], action=2 if delete else 0,
        pose=pose(xy_m[0], xy_m[1], yaw_rad, z_m),
        scale=new_msg("geometry_msgs/msg/Vector3", x=float(scale[0]), y=float(scale[1]), z=float(scale[2])),
        color=new_msg("std_msgs/msg/ColorRGBA", r=r, g=g, b=b, a=a),
        lifetime=new_msg("builtin_interfaces/msg/Duration", sec=life_ns // 1_000_000_000, nanosec=life_ns % 1_000_000_000),
        points=pts, colors=cols, text=text,
    )


def marker_array(markers: Iterable[Any]):
    """``visualization_msgs/msg/MarkerArray`` of ``markers``."""
    return new_msg("visualization_msgs/msg/MarkerArray", markers=list(markers))


# ---------------------------------------------------------------------------------------- writing
def _qos(latched: bool):
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    zero = QosTime(0, 0)
    return Qos(
        history=QosHistory.KEEP_LAST, depth=1 if latched else 10, reliability=QosReliability.RELIABLE,
        durability=QosDurability.TRANSIENT_LOCAL if latched else QosDurability.VOLATILE,
        deadline=zero, lifespan=zero, liveliness=QosLiveliness.AUTOMATIC, liveliness_lease_duration=zero,
        avoid_ros_namespace_conventions=False,
    )


def _fsync_tree(root: Path) -> None:
    for dirpath, _dirs, files in os.walk(root):
        for f in files:
            fd = os.open(os.path.join(dirpath, f), os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
        fd = os.open(dirpath, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def check_bag_target(path: str | Path, *, storage: str = "mcap") -> Path:
    """Validate a bag output path before any work: it must not exist, its parent must be a
    folder; ``storage`` one of :data:`STORAGES` (``db3`` is taken for ``sqlite3``). Returns it."""
    path = Path(path)
    if storage not in STORAGES + ("db3",):
        raise ValueError(f"bag format must be one of {', '.join(STORAGES)} (or db3), got {storage!r}")
    if not path.name or path.name in (".", ".."):
        raise ValueError(f"bag output {str(path)!r} must name a new directory")
    if path.exists() or path.is_symlink():
        raise ValueError(f"bag output {path} already exists; rosbag2 bags are directories and are never overwritten: "
                         "name a new one or remove it")
    parent = path.parent if str(path.parent) else Path(".")
    if parent.exists() and not parent.is_dir():
        raise ValueError(f"bag output {path}: {parent} is not a directory")
    typestore()  # the install hint before any work
    return path


class BagWriter:
    """Write a rosbag2 bag directory atomically::

        with BagWriter("run_bag", storage="mcap") as bag:
            bag.write("/map", grid_msg, t_ns, latched=True)

    Topics are added on first write (the message's type from the typestore; ``latched`` gives the
    topic transient-local durability, as map_server's ``/map`` has, so a late subscriber still
    gets it). Messages are serialised to CDR; on leaving the block the bag is closed, synced and
    moved from a temporary folder beside ``path`` to ``path``. On an error nothing is left behind.
    """

    def __init__(self, path: str | Path, *, storage: str = "mcap") -> None:
        self.path = check_bag_target(path, storage=storage)
        self.storage = "sqlite3" if storage == "db3" else storage
        self._tmp: Path | None = None
        self._writer: Writer | None = None
        self._conns: dict[str, Any] = {}
        self.counts: dict[str, int] = {}
        self.custom_data: dict[str, str] = {"spraypath.ros_distro": ROS_DISTRO}

    def __enter__(self) -> "BagWriter":
        from rosbags.rosbag2 import StoragePlugin, Writer

        parent = self.path.parent if str(self.path.parent) else Path(".")
        parent.mkdir(parents=True, exist_ok=True)
        self._tmp = Path(tempfile.mkdtemp(prefix=f".{self.path.name}.", suffix=".tmp", dir=parent))
        plugin = StoragePlugin.MCAP if self.storage == "mcap" else StoragePlugin.SQLITE3
        self._writer = writer = Writer(self._tmp / self.path.name, version=_BAG_VERSION, storage_plugin=plugin)
        if self.storage == "mcap":
            # zstd-compressed MCAP chunks: every MCAP reader (rosbag2's plugin, Foxglove) decompresses them
            from rosbags.rosbag2 import CompressionFormat, CompressionMode

            writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        writer.open()
        return self

    def write(self, topic: str, msg: Any, t_ns: int, *, latched: bool = False) -> None:
        """Serialise ``msg`` and record it on ``topic`` at ``t_ns`` (ns since the epoch)."""
        if self._writer is None:
            raise RuntimeError("BagWriter.write outside its with-block")
        ts = typestore()
        msgtype = msg.__msgtype__
        conn = self._conns.get(topic)
        if conn is None:
            conn = self._writer.add_connection(topic, msgtype, typestore=ts, offered_qos_profiles=[_qos(latched)])
            self._conns[topic] = conn
            self.counts[topic] = 0
        elif conn.msgtype != msgtype:
            raise ValueError(f"topic {topic} carries {conn.msgtype}, not {msgtype}")
        self._writer.write(conn, int(t_ns), bytes(ts.serialize_cdr(msg, msgtype)))
        self.counts[topic] += 1

    def __exit__(self, exc_type, exc, tb) -> None:
        writer, self._writer = self._writer, None
        tmp, self._tmp = self._tmp, None
        try:
            if exc_type is None and writer is not None and tmp is not None:
                for k, v in self.custom_data.items():
                    writer.set_custom_data(k, v)
                writer.close()
                _fsync_tree(tmp)
                if self.path.exists():
                    raise ValueError(f"bag output {self.path} appeared while writing; the bag was not moved there")
                os.replace(tmp / self.path.name, self.path)
                fd = os.open(self.path.parent if str(self.path.parent) else ".", os.O_RDONLY)
                try:
                    os.fsync(fd)
                finally:
                    os.close(fd)
            elif writer is not None:
                try:
                    writer.abort()
                except Exception:
                    pass
        finally:
            if tmp is not None:
                shutil.rmtree(tmp, ignore_errors=True)
