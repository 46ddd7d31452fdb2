"""Size caps for scan files, checked from the file size and the counts a header declares before
the body is parsed.

A scanner file is untrusted in the studio and big anyway: a 40 m roadway at survey density is
10^6-10^7 points. :func:`probe` reads only what it must to learn how big the scan *says* it is:

* PLY: the ASCII header up to ``end_header`` (``element vertex N``, ``element face M``); a binary
  body shorter than its fixed-size vertex block is refused as truncated (after the caps);
* STL: binary, the face count at byte 80 (the file size must be ``84 + 50 n``); ASCII, the
  ``facet`` keywords counted while streaming;
* OBJ: ``v`` and ``f`` lines counted while streaming (a polygon of k corners is k - 2 triangles,
  counted as one face here; the cap is on lines);
* GLB: the JSON chunk's accessors (``POSITION`` counts, ``indices`` counts / 3);
* XYZ text: lines counted while streaming.

:func:`check_declared` then holds them to :class:`ScanLimits`. Streaming counts read the file in
1 MiB blocks, so their memory is bounded whatever the file claims.
"""

from __future__ import annotations

import json
import struct
from dataclasses import dataclass
from pathlib import Path

from ..params import param, validate_params
from .errors import ScanFormatError, ScanTooLarge

__all__ = ["ScanLimits", "Declared", "probe", "check_declared", "MESH_SUFFIXES", "POINT_SUFFIXES", "SCAN_SUFFIXES"]

MESH_SUFFIXES = (".ply", ".obj", ".stl", ".glb")
"""Triangle mesh files (a PLY without faces is a point cloud)."""
POINT_SUFFIXES = (".xyz", ".pts", ".txt")
"""Plain text point clouds: ``x y z`` per line (commas allowed, further columns ignored)."""
SCAN_SUFFIXES = MESH_SUFFIXES + (".xyz",)
"""The endings every MAP argument reads as a scan (``.pts``/``.txt`` only through :func:`core.scan.load_scan`)."""

_BLOCK = 1 << 20
_PLY_HEADER_MAX = 64 * 1024
_GLB_JSON_MAX = 16 * 1024 * 1024
_PLY_SIZES = {"char": 1, "uchar": 1, "int8": 1, "uint8": 1, "short": 2, "ushort": 2, "int16": 2, "uint16": 2,
              "int": 4, "uint": 4, "int32": 4, "uint32": 4, "float": 4, "float32": 4, "double": 8, "float64": 8}


@dataclass(frozen=True)
class ScanLimits:
    """Caps on a scan file, checked before its body is parsed."""

    max_file_bytes: int = param(
        2_000_000_000, lo=1,
        doc="""Largest scan file [bytes], >= 1. Ours: 2 GB holds ~80 M binary PLY points.""")
    max_points: int = param(
        20_000_000, lo=1,
        doc="""Most vertices or points a scan may declare [-], >= 1. Ours: ~0.5 GB of float64 coordinates.""")
    max_faces: int = param(
        20_000_000, lo=1,
        doc="""Most faces (triangles; OBJ face lines) a scan may declare [-], >= 1. Ours.""")

    def __post_init__(self) -> None:
        validate_params(self)


@dataclass(frozen=True)
class Declared:
    """What a file's header (or a streaming count) says it holds."""

    format: str
    """``"ply"``, ``"stl"``, ``"obj"``, ``"glb"`` or ``"xyz"``."""
    points: int
    """Vertices (points of a cloud)."""
    faces: int
    """Faces (0: a point cloud)."""
    bytes: int
    """File size."""
    problem: str = ""
    """What is wrong with the body that the header shows (a truncated PLY), reported after the caps."""


def _stream_count(path: Path, patterns: tuple[bytes, ...], *, starts: tuple[bytes, ...] = ()) -> list[int]:
    """Occurrences of each byte pattern in the file (plus 1 for each of ``starts`` the file begins
    with), read in 1 MiB blocks with an overlap so a pattern split across blocks is counted once."""
    counts = [0] * len(patterns)
    keep = max(len(p) for p in patterns) - 1
    with open(path, "rb") as f:
        buf = f.read(_BLOCK)
        for i, s in enumerate(starts):
            counts[i] += buf.startswith(s)
        while True:
            for i, p in enumerate(patterns):
                counts[i] += buf.count(p)
            nxt = f.read(_BLOCK)
            if not nxt:
                break
            tail = buf[-keep:] if keep else b""
            for i, p in enumerate(patterns):  # the tail's own matches were counted already
                counts[i] -= tail.count(p)
            buf = tail + nxt
    return counts


def _ply(path: Path, size: int) -> Declared:
    with open(path, "rb") as f:
        head = f.read(_PLY_HEADER_MAX)
    if not head.startswith(b"ply"):
        raise ScanFormatError(f"{path}: not a PLY file (it does not start with 'ply')")
    end = head.find(b"end_header")
    if end < 0:
        raise ScanFormatError(f"{path}: PLY header has no 'end_header' in its first {_PLY_HEADER_MAX // 1024} KiB")
    body_at = head.find(b"\n", end)
    body_at = len(head) if body_at < 0 else body_at + 1
    counts: dict[str, int] = {}
    fmt = ""
    current = ""
    stride: dict[str, int | None] = {}
    for raw in head[:end].decode("ascii", "replace").splitlines():
        words = raw.split()
        if not words:
            continue
        if words[0] == "format" and len(words) >= 2:
            fmt = words[1]
        elif words[0] == "element" and len(words) >= 3:
            current = words[1]
            try:
                n = int(words[2])
            except ValueError:
                raise ScanFormatError(f"{path}: PLY element {current!r} count {words[2]!r} is not an integer") from None
            if n < 0:
                raise ScanFormatError(f"{path}: PLY element {current!r} count {n} is negative")
            counts[current] = n
            stride[current] = 0
        elif words[0] == "property" and current:
            s = stride.get(current)
            if len(words) >= 2 and words[1] == "list":
                stride[current] = None  # variable size
            elif s is not None and len(words) >= 2:
                stride[current] = s + _PLY_SIZES.get(words[1], 0) if words[1] in _PLY_SIZES else None
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise ScanFormatError(f"{path}: PLY format {fmt or '(none)'!r} is not ascii or binary")
    if "vertex" not in counts:
        raise ScanFormatError(f"{path}: PLY header declares no 'element vertex'")
    nv, nf = counts["vertex"], counts.get("face", 0)
    vs = stride.get("vertex")
    problem = ""
    if fmt != "ascii" and vs and size - body_at < nv * vs:
        # the vertex block alone must fit in the body
        problem = (f"{path}: PLY is truncated: {nv:,} vertices of {vs} bytes need {nv * vs:,} bytes, "
                   f"the body has {size - body_at:,}")
    return Declared("ply", nv, nf, size, problem)


def _stl(path: Path, size: int) -> Declared:
    with open(path, "rb") as f:
        head = f.read(84)
    if len(head) >= 84:
        (n,) = struct.unpack("<I", head[80:84])
        if size == 84 + 50 * n:
            return Declared("stl", 3 * n, n, size)
    if head.lstrip().lower().startswith(b"solid"):
        (facets,) = _stream_count(path, (b"endfacet",))
        return Declared("stl", 3 * facets, facets, size)
    if len(head) >= 84:
        raise ScanFormatError(f"{path}: binary STL declares {n:,} faces ({84 + 50 * n:,} bytes) but the file has {size:,} bytes")
    raise ScanFormatError(f"{path}: not an STL file (too short, and not ASCII 'solid')")


def _obj(path: Path, size: int) -> Declared:
    nv, nf = _stream_count(path, (b"\nv ", b"\nf "), starts=(b"v ", b"f "))
    return Declared("obj", nv, nf, size)


def _xyz(path: Path, size: int) -> Declared:
    with open(path, "rb") as f:
        n = 0
        last = b""
        while True:
            block = f.read(_BLOCK)
            if not block:
                break
            n += block.count(b"\n")
            last = block
    if last and not last.endswith(b"\n"):
        n += 1
    return Declared("xyz", n, 0, size)


def _glb(path: Path, size: int) -> Declared:
    with open(path, "rb") as f:
        head = f.read(20)
        if len(head) < 20 or head[:4] != b"glTF":
            raise ScanFormatError(f"{path}: not a GLB file (no 'glTF' magic)")
        version, total = struct.unpack("<II", head[4:12])
        clen, ctype = struct.unpack("<I4s", head[12:20])
        if version != 2:
            raise ScanFormatError(f"{path}: GLB version {version} is not 2")
        if total > size:
            raise ScanFormatError(f"{path}: GLB declares {total:,} bytes, the file has {size:,}")
        if ctype != b"JSON" or clen > _GLB_JSON_MAX or clen > size - 20:
            raise ScanFormatError(f"{path}: GLB's first chunk is not a JSON chunk of at most {_GLB_JSON_MAX // (1 << 20)} MiB")
        text = f.read(clen)
    try:
        doc = json.loads(text)
        acc = doc.get("accessors", [])
        nv = nf = 0
        for mesh in doc.get("meshes", []):
            for prim in mesh.get("primitives", []):
                pos = prim.get("attributes", {}).get("POSITION")
                if pos is not None:
                    nv += int(acc[pos]["count"])
                if prim.get("indices") is not None:
                    nf += int(acc[prim["indices"]]["count"]) // 3
    except (ValueError, KeyError, IndexError, TypeError, AttributeError):
        raise ScanFormatError(f"{path}: GLB's JSON chunk is not valid glTF (meshes, accessors)") from None
    return Declared("glb", nv, nf, size)


def probe(path: str | Path) -> Declared:
    """The format and declared size of the scan file ``path`` (by its ending; see the module
    docstring), without parsing its body. :class:`ScanFormatError` for a file that is not what its
    ending says."""
    p = Path(path)
    suffix = p.suffix.lower()
    if not p.is_file():
        raise ScanFormatError(f"{p}: scan file not found" if not p.exists() else f"{p}: is not a file")
    size = p.stat().st_size
    if size == 0:
        raise ScanFormatError(f"{p}: the file is empty")
    if suffix == ".ply":
        return _ply(p, size)
    if suffix == ".stl":
        return _stl(p, size)
    if suffix == ".obj":
        return _obj(p, size)
    if suffix == ".glb":
        return _glb(p, size)
    if suffix in POINT_SUFFIXES:
        return _xyz(p, size)
    raise ScanFormatError(f"{p}: unknown scan file type {p.suffix or '(no extension)'!r}; "
                          f"scans are {', '.join(MESH_SUFFIXES + POINT_SUFFIXES)}")


def check_declared(path: str | Path, limits: ScanLimits = ScanLimits()) -> Declared:
    """:func:`probe`, then :class:`ScanTooLarge` if the file size (checked first, before any of it is
    read) or a declared count exceeds ``limits``."""
    p = Path(path)
    if p.is_file():
        size = p.stat().st_size
        if size > limits.max_file_bytes:
            raise ScanTooLarge(f"{p}: {size:,} bytes is more than the cap of {limits.max_file_bytes:,} bytes",
                               what="bytes", value=size, limit=limits.max_file_bytes)
    d = probe(p)
    if d.points > limits.max_points:
        raise ScanTooLarge(f"{p}: declares {d.points:,} points, more than the cap of {limits.max_points:,}",
                           what="points", value=d.points, limit=limits.max_points)
    if d.faces > limits.max_faces:
        raise ScanTooLarge(f"{p}: declares {d.faces:,} faces, more than the cap of {limits.max_faces:,}",
                           what="faces", value=d.faces, limit=limits.max_faces)
    if d.problem:
        raise ScanFormatError(d.problem)
    return d
