"""spraypath's native map file: one ``.npz`` holding the grid and all its metadata, exactly.

Arrays in the archive (``numpy.savez_compressed``, no pickles):

* ``format``: the string ``"spraypath-map"``; ``version``: int, currently 1.
* ``shape``: int ``[H, W]``; ``occupancy_bits``: ``numpy.packbits`` of ``occupancy[y, x]`` in C order
  (a plain bool array ``occupancy [H, W]`` is accepted instead, for hand-made files).
* ``resolution``: float [m/cell]; ``origin``: float ``[x, y]`` [m]; ``name``: string.
* ``meta_json``: ``GridMap.meta`` as JSON (start/goal come back as ``(x, y)`` tuples).

Save then load gives back the same occupancy, resolution, origin, name and metadata.
"""

from __future__ import annotations

import json
import math
import zipfile
from pathlib import Path

import numpy as np

from ..grid import GridMap, resolution_problem
from .atomic import atomic_open
from .errors import MapFormatError, MapTooLarge
from .limits import check_cells, resolve_limit
from .meta import check_meta_cells, dumps_meta, meta_from_json

__all__ = ["load_native_map", "save_native_map", "NATIVE_SUFFIX", "FORMAT_TAG", "VERSION"]

NATIVE_SUFFIX = ".npz"
FORMAT_TAG = "spraypath-map"
VERSION = 1
MAX_FIELD_BYTES = 64 * 1024 * 1024
"""Largest array other than the occupancy that a ``.npz`` map may declare (name, metadata) [bytes]."""


def save_native_map(grid: GridMap, path: str | Path) -> Path:
    """Write ``grid`` to ``path`` (``.npz``) atomically; the file name must end in ``.npz``."""
    path = Path(path)
    if path.suffix.lower() != NATIVE_SUFFIX:
        raise MapFormatError(f"{path}: a native spraypath map is written to a .npz file")
    assert grid.unknown is not None  # GridMap stores an all-False mask for "no unknown cells"
    with atomic_open(path, "wb") as fh:  # a file object stops numpy from appending another .npz
        np.savez_compressed(
            fh,
            format=np.array(FORMAT_TAG),
            version=np.array(VERSION, dtype=np.int64),
            shape=np.array(grid.shape, dtype=np.int64),
            occupancy_bits=np.packbits(grid.occupancy.ravel()),
            resolution=np.array(grid.resolution, dtype=np.float64),
            origin=np.array(grid.origin, dtype=np.float64),
            name=np.array(grid.name),
            meta_json=np.array(dumps_meta(grid.meta)),
            unknown_bits=np.packbits(grid.unknown.ravel()),
            yaw_rad=np.array(grid.yaw_rad, dtype=np.float64),
        )
    return path


def _scalar_str(z, key: str, path: Path) -> str:
    a = z[key]
    if a.shape != () or a.dtype.kind != "U":
        raise MapFormatError(f"{path}: '{key}' must be a string, got an array of {a.dtype} with shape {a.shape}")
    return str(a)


def _read_npy_header(fp) -> tuple[tuple[int, ...], np.dtype]:
    fmt = np.lib.format
    version = fmt.read_magic(fp)
    if version == (1, 0):
        shape, _order, dtype = fmt.read_array_header_1_0(fp)
    elif version == (2, 0):
        shape, _order, dtype = fmt.read_array_header_2_0(fp)
    else:
        # (3, 0): utf8 field names; numpy has no public reader for it
        shape, _order, dtype = fmt._read_array_header(fp, version)  # type: ignore[attr-defined]
    return tuple(int(s) for s in shape), dtype


def npz_headers(path: Path) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    """``{array name: (shape, dtype)}`` of every ``.npy`` member of a ``.npz``, from the headers
    only (no array is decompressed). MapFormatError if the archive or a header is broken."""
    out: dict[str, tuple[tuple[int, ...], np.dtype]] = {}
    try:
        with zipfile.ZipFile(path) as zf:
            for info in zf.infolist():
                if not info.filename.endswith(".npy"):
                    continue
                with zf.open(info) as fp:
                    out[info.filename[:-4]] = _read_npy_header(fp)
    except (zipfile.BadZipFile, ValueError, OSError, EOFError, KeyError, RuntimeError, NotImplementedError) as exc:
        raise MapFormatError(f"{path}: not a spraypath .npz map ({exc})") from None
    return out


def _check_declared_sizes(path: Path, headers: dict, cap: int) -> None:
    """Every array's declared size against the cell cap, before any array is read."""
    for name, (shape, dtype) in headers.items():
        if dtype.hasobject:
            raise MapFormatError(f"{path}: '{name}' holds Python objects (pickles are not read)")
        count = math.prod(shape)
        if name == "occupancy" and len(shape) == 2:
            check_cells(shape[1], shape[0], what=f"{path}: 'occupancy'", limit=cap)
        elif name == "occupancy_bits":
            if count > (cap + 7) // 8:
                raise MapTooLarge(
                    f"{path}: 'occupancy_bits' holds {count:,} bytes ({8 * count:,} cells), more than the cap "
                    f"of {cap:,} cells", cells=8 * count, limit=cap,
                )
        elif count * dtype.itemsize > MAX_FIELD_BYTES:
            raise MapTooLarge(
                f"{path}: '{name}' declares {count * dtype.itemsize:,} bytes (at most {MAX_FIELD_BYTES:,})",
                cells=count, limit=cap,
            )


def load_native_map(path: str | Path, *, max_cells: int | None = None) -> GridMap:
    """Read a ``.npz`` written by :func:`save_native_map`, validating every field.

    Raises :class:`MapFormatError` naming the file and the field that is wrong, and
    :class:`MapTooLarge` if the map has more than ``max_cells`` cells (None: the cap in force,
    :mod:`core.io.limits`), checked from the ``.npy`` headers before any array is decompressed.
    """
    path = Path(path)
    if not path.is_file():
        raise MapFormatError(f"{path}: native map file not found")
    cap = resolve_limit(max_cells)
    if not zipfile.is_zipfile(path):
        with open(path, "rb") as fh:
            single = fh.read(6) == b"\x93NUMPY"
        what = "a single .npy array" if single else "not a zip archive"
        raise MapFormatError(f"{path}: not a spraypath .npz map ({what})")
    _check_declared_sizes(path, npz_headers(path), cap)
    try:
        z = np.load(path, allow_pickle=False)
    except (zipfile.BadZipFile, ValueError, OSError, EOFError) as exc:
        raise MapFormatError(f"{path}: not a spraypath .npz map ({exc})") from None
    if not isinstance(z, np.lib.npyio.NpzFile):
        raise MapFormatError(f"{path}: not a spraypath .npz map (a single .npy array)")
    try:
        with z:
            keys = set(z.files)
            if "occupancy" in keys:
                required = {"occupancy", "resolution", "origin"}
            else:
                required = {"shape", "occupancy_bits", "resolution", "origin"}
            missing = sorted(required - keys)
            if missing:
                raise MapFormatError(f"{path}: missing field(s) {', '.join(missing)}")
            if "format" in keys and _scalar_str(z, "format", path) != FORMAT_TAG:
                raise MapFormatError(f"{path}: 'format' is {str(z['format'])!r}, expected {FORMAT_TAG!r}")
            if "version" in keys:
                v = z["version"]
                if v.shape != () or v.dtype.kind not in "iu" or int(v) > VERSION or int(v) < 1:
                    raise MapFormatError(f"{path}: unsupported version {v!r} (this spraypath reads 1..{VERSION})")
            if "occupancy" in keys:
                occ = z["occupancy"]
                if occ.ndim != 2 or occ.dtype != np.bool_ or 0 in occ.shape:
                    raise MapFormatError(f"{path}: 'occupancy' must be a non-empty 2-D bool array, got {occ.dtype} {occ.shape}")
            else:
                shape = z["shape"]
                if shape.shape != (2,) or shape.dtype.kind not in "iu" or (shape < 1).any():
                    raise MapFormatError(f"{path}: 'shape' must be two positive integers [H, W], got {shape!r}")
                h, w = (int(s) for s in shape)
                check_cells(w, h, what=f"{path}: 'shape'", limit=cap)
                bits = z["occupancy_bits"]
                if bits.ndim != 1 or bits.dtype != np.uint8:
                    raise MapFormatError(f"{path}: 'occupancy_bits' must be a 1-D uint8 array, got {bits.dtype} {bits.shape}")
                need = (h * w + 7) // 8
                if bits.size != need:
                    raise MapFormatError(f"{path}: 'occupancy_bits' has {bits.size} bytes, a {w} x {h} map needs {need}")
                occ = np.unpackbits(bits, count=h * w).astype(bool).reshape(h, w)
            res = z["resolution"]
            if res.shape != () or res.dtype.kind not in "fiu" or resolution_problem(float(res)) is not None:
                raise MapFormatError(f"{path}: 'resolution' {resolution_problem(res) or 'must be a number'}, got {res!r}")
            origin = z["origin"]
            if origin.shape != (2,) or origin.dtype.kind not in "fiu" or not np.isfinite(origin).all():
                raise MapFormatError(f"{path}: 'origin' must be two finite numbers [x, y] in metres, got {origin!r}")
            name = _scalar_str(z, "name", path) if "name" in keys else path.name
            meta = {}
            if "meta_json" in keys:
                text = _scalar_str(z, "meta_json", path)
                try:
                    meta = json.loads(text)
                except json.JSONDecodeError as exc:
                    raise MapFormatError(f"{path}: 'meta_json' is not valid JSON ({exc})") from None
            meta = meta_from_json(meta, source=f"{path}: meta_json")
            unknown = None
            if "unknown_bits" in keys:
                ub = z["unknown_bits"]
                hh, ww = occ.shape
                if ub.ndim != 1 or ub.dtype != np.uint8 or ub.size != (hh * ww + 7) // 8:
                    raise MapFormatError(f"{path}: 'unknown_bits' must be {(hh * ww + 7) // 8} uint8 bytes for a {ww} x {hh} map")
                unknown = np.unpackbits(ub, count=hh * ww).astype(bool).reshape(hh, ww)
            yaw = float(meta.pop("origin_yaw_rad", 0.0) or 0.0)
            if "yaw_rad" in keys:
                ya = z["yaw_rad"]
                if ya.shape != () or ya.dtype.kind not in "fiu" or not math.isfinite(float(ya)):
                    raise MapFormatError(f"{path}: 'yaw_rad' must be a finite number [rad], got {ya!r}")
                yaw = float(ya)
    except (zipfile.BadZipFile, ValueError, OSError, EOFError) as exc:
        if isinstance(exc, MapFormatError):
            raise
        raise MapFormatError(f"{path}: corrupt .npz map ({exc})") from None
    check_meta_cells(meta, occ.shape[1], occ.shape[0], source=f"{path}: meta")
    meta["format"] = "native"
    meta["source"] = str(path)
    return GridMap(occ, resolution=float(res), origin=(float(origin[0]), float(origin[1])), name=name, meta=meta,
                   unknown=unknown, yaw_rad=yaw)
