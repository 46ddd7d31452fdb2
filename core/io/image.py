"""Plain image maps (PNG, PGM): read with a brightness threshold, write black-on-white.

Image rows are stored top row first; the map frame has row ``y = 0`` at the bottom, so rows are
flipped on read and on write (``docs/conventions.md``). Reading: a pixel whose normalised
brightness (mean of its colour channels, 0 = black, 1 = white) is below ``threshold`` is an
obstacle ("dark = obstacle"), unless ``negate``. Writing: obstacle 0 (black), free 255 (white).

The writers also store the grid's resolution, origin, name and metadata (JSON) in the file, as a
``spraypath`` PNG text chunk or a ``# spraypath {...}`` PGM header comment; the reader restores
them when present, so save then load gives back the same :class:`GridMap`. Files written by other
tools simply have none, and get ``resolution`` (default 1 m/cell) and ``origin`` (default 0, 0).

The pixel decoding (:func:`read_image_channels`) is shared with the ROS map_server reader.
"""

from __future__ import annotations

import contextlib
import json
import struct
import warnings
from pathlib import Path

import numpy as np

from ..grid import GridMap
from .atomic import atomic_open
from .errors import MapFormatError, MapTooLarge
from .limits import check_cells, resolve_limit
from .meta import check_meta_cells, meta_from_json, meta_to_json

__all__ = [
    "load_image_map", "save_image_map", "read_image_channels", "image_header_size", "brightness", "write_pgm",
    "IMAGE_SUFFIXES",
]

IMAGE_SUFFIXES = (".png", ".pgm")
"""File name endings read and written as plain image maps."""

_TEXT_KEY = "spraypath"
_PGM_COMMENT = b"# spraypath "


_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_PNM_MAGICS = (b"P1", b"P2", b"P3", b"P4", b"P5", b"P6")


def _pnm_size(fh) -> tuple[int, int] | None:
    """Width and height from a PNM (P1-P6) header; the file is positioned after the magic number."""
    tokens: list[int] = []
    digits = b""
    while len(tokens) < 2:
        c = fh.read(1)
        if c == b"#" and not digits:
            fh.readline()  # a comment runs to the end of the line (ours holds the metadata JSON)
            continue
        if c.isdigit() and len(digits) < 64:
            digits += c
            continue
        if digits and (c == b"" or c.isspace() or c == b"#"):
            tokens.append(int(digits))
            digits = b""
            if c == b"#":
                fh.readline()
            continue
        if c.isspace() and not digits:
            continue
        return None  # not a well-formed header: let the decoder report it
    return tokens[0], tokens[1]


def image_header_size(path: Path) -> tuple[int, int] | None:
    """``(width, height)`` declared by a PNG ``IHDR`` or a PNM (PGM/PPM/PBM) header, read without
    decoding anything; None for other formats or a header too broken to read."""
    with open(path, "rb") as fh:
        head = fh.read(8)
        if head == _PNG_SIGNATURE:
            chunk = fh.read(16)
            if len(chunk) == 16 and chunk[4:8] == b"IHDR":
                w, h = struct.unpack(">II", chunk[8:16])
                return int(w), int(h)
            return None
        if head[:2] in _PNM_MAGICS and (len(head) < 3 or head[2:3].isspace() or head[2:3] == b"#"):
            fh.seek(2)
            return _pnm_size(fh)
    return None


@contextlib.contextmanager
def _open_image(path: Path):
    """Pillow's lazy open (header only), without its DecompressionBombWarning: our cap is checked."""
    from PIL import Image

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", Image.DecompressionBombWarning)
        with Image.open(path) as im:
            yield im


def read_image_channels(path: Path, *, max_cells: int | None = None) -> tuple[np.ndarray, np.ndarray | None, int]:
    """Decode an image file into ``(colour, alpha, maxval)``, top row first, as integers.

    ``colour`` is ``int64 [H, W, C]`` (C = 1 for grey, 3 for colour), ``alpha`` ``int64 [H, W]``
    (``maxval`` = opaque) or ``None`` if the image has none; ``maxval`` is 255 for 8-bit images and
    65535 for 16-bit ones. Callers form brightness as ``channel sum / (count * maxval)`` in one
    division, as map_server does (ImageMagick's ``scaleQuantumToDouble`` of the channel mean).
    Raises :class:`MapFormatError` naming the file if it is missing, unreadable or truncated, and
    :class:`MapTooLarge` if its declared size exceeds ``max_cells`` (None: the cap in force, see
    :mod:`core.io.limits`), checked from the header before any pixel is decoded.
    """
    from PIL import Image, UnidentifiedImageError

    if not path.is_file():
        raise MapFormatError(f"{path}: image file not found")
    cap = resolve_limit(max_cells)
    declared = image_header_size(path)
    if declared is not None:
        check_cells(*declared, what=f"{path}: image", limit=cap)
    try:
        with _open_image(path) as im:
            check_cells(*im.size, what=f"{path}: image", limit=cap)  # any other format, before decoding
            im.load()
            if im.mode == "P":
                im = im.convert("RGBA" if "transparency" in im.info else "RGB")
            elif im.mode == "1":
                im = im.convert("L")
            elif im.mode == "PA":
                im = im.convert("RGBA")
            mode = im.mode
            arr = np.asarray(im)
    except MapTooLarge:
        raise
    except Image.DecompressionBombError:  # only if the cap was raised above Pillow's own limit
        size = f"{declared[0]} x {declared[1]} " if declared else ""
        raise MapTooLarge(
            f"{path}: a {size}image is more than Pillow's decompression-bomb limit of "
            f"{2 * (Image.MAX_IMAGE_PIXELS or 0):,} pixels, whatever the cell cap",  # set, or no bomb error
            cells=declared[0] * declared[1] if declared else 0, limit=cap,
        ) from None
    except UnidentifiedImageError:
        raise MapFormatError(f"{path}: not a readable image (unknown or corrupt format)") from None
    except (OSError, SyntaxError, ValueError) as exc:  # Pillow: truncated data, bad header
        raise MapFormatError(f"{path}: cannot read image: {exc}") from None
    if mode in ("L", "LA", "RGB", "RGBA", "RGBX"):
        maxval = 255
    elif mode.startswith("I;16") or mode == "I":
        maxval = 65535
    else:
        raise MapFormatError(f"{path}: unsupported image mode {mode!r} (use grey, grey+alpha, RGB or RGBA)")
    a = arr.astype(np.int64)
    if a.ndim == 2:
        return a[:, :, None], None, maxval
    if mode == "LA":
        return a[:, :, :1], a[:, :, 1], maxval
    if mode == "RGBA":
        return a[:, :, :3], a[:, :, 3], maxval
    return a[:, :, :3], None, maxval


def brightness(colour: np.ndarray, maxval: int) -> np.ndarray:
    """Mean of the colour channels in [0, 1] (grey counts as R = G = B), ``float64 [H, W]``."""
    if colour.shape[2] == 1:
        return colour[:, :, 0] / float(maxval)
    return colour.sum(axis=2) / (3.0 * maxval)


def _stored_fields(path: Path) -> dict | None:
    """The ``spraypath`` metadata a writer of this module stored in the file, or None."""
    text = None
    if path.suffix.lower() == ".png":
        from PIL import Image

        try:
            with _open_image(path) as im:
                text = im.info.get(_TEXT_KEY) if hasattr(im, "info") else None
        except (OSError, Image.DecompressionBombError):
            return None
    else:  # our writer puts the comment on the line right after the magic number
        with open(path, "rb") as fh:
            magic = fh.readline(8)
            line = fh.readline() if magic in (b"P5\n", b"P2\n") else b""
        if line.startswith(_PGM_COMMENT):
            text = line[len(_PGM_COMMENT) :].decode("utf-8", "replace")
    if not text:
        return None
    try:
        fields = json.loads(text)
    except json.JSONDecodeError:
        return None
    return fields if isinstance(fields, dict) else None


def load_image_map(
    path: str | Path,
    *,
    threshold: float = 0.5,
    negate: bool = False,
    resolution: float | None = None,
    origin: tuple[float, float] | None = None,
    max_cells: int | None = None,
) -> GridMap:
    """Read a PNG/PGM image as an occupancy grid: brightness < ``threshold`` is an obstacle.

    ``threshold`` in [0, 1] is on the normalised brightness (mean of the colour channels; alpha is
    ignored). ``negate=True`` makes bright pixels obstacles instead. ``resolution`` [m/cell] and
    ``origin`` [m] override what the file stores (a file written by :func:`save_image_map`), else
    1 m/cell at (0, 0) (then ``meta["resolution_assumed"]`` is True). Rows are flipped: the image's bottom row is ``y = 0``. An image larger
    than ``max_cells`` (None: the cap in force, :mod:`core.io.limits`) raises :class:`MapTooLarge`
    before it is decoded.
    """
    path = Path(path)
    t = float(threshold)
    if not (0.0 <= t <= 1.0):
        raise ValueError(f"image threshold must be in [0, 1] (normalised brightness), got {threshold!r}")
    colour, _alpha, maxval = read_image_channels(path, max_cells=max_cells)
    shade = brightness(colour, maxval)
    occ = (shade > t) if negate else (shade < t)
    stored = _stored_fields(path) or {}
    res = resolution if resolution is not None else stored.get("resolution", 1.0)
    org = origin if origin is not None else stored.get("origin", (0.0, 0.0))
    meta = meta_from_json(stored.get("meta", {}), source=path)
    check_meta_cells(meta, occ.shape[1], occ.shape[0], source=f"{path}: stored spraypath metadata")
    meta.update({"format": "image", "source": str(path), "image": {"threshold": t, "negate": bool(negate)}})
    if resolution is None and "resolution" not in stored:
        meta["resolution_assumed"] = True  # a plain image has no scale: 1 m/cell, and messages say so
    elif resolution is not None:
        meta.pop("resolution_assumed", None)
    try:
        yaw = stored.get("yaw_rad", meta.pop("origin_yaw_rad", 0.0))
        ox, oy = (float(v) for v in org)
        return GridMap(occ[::-1], resolution=res, origin=(ox, oy), name=stored.get("name", path.name), meta=meta,
                       yaw_rad=yaw)
    except (TypeError, ValueError) as exc:
        raise MapFormatError(f"{path}: bad stored spraypath metadata: {exc}") from None


def pgm_bytes(pixels: np.ndarray, *, comment: str | None = None) -> bytes:
    """8-bit grey ``pixels [H, W]`` (top row first) as the bytes of a binary PGM (P5), with a comment."""
    pixels = np.ascontiguousarray(pixels, dtype=np.uint8)
    h, w = pixels.shape
    head = b"P5\n"
    if comment is not None:
        head += _PGM_COMMENT + comment.replace("\n", " ").encode("utf-8") + b"\n"
    head += f"{w} {h}\n255\n".encode("ascii")
    return head + pixels.tobytes()


def write_pgm(path: Path, pixels: np.ndarray, *, comment: str | None = None) -> None:
    """Write 8-bit grey ``pixels [H, W]`` (top row first) as a binary PGM (P5), with a comment,
    atomically (:mod:`core.io.atomic`)."""
    with atomic_open(path, "wb") as fh:
        fh.write(pgm_bytes(pixels, comment=comment))


def _stored_json(grid: GridMap) -> str:
    fields = {
        "resolution": grid.resolution,
        "origin": list(grid.origin),
        "yaw_rad": grid.yaw_rad,
        "name": grid.name,
        "meta": meta_to_json(grid.meta),
    }
    return json.dumps(fields, separators=(",", ":"), allow_nan=False)


def save_image_map(grid: GridMap, path: str | Path) -> Path:
    """Write ``grid`` as a PNG or PGM: obstacle black (0), free white (255), top row = ``y = H-1``.

    Resolution, origin, name and metadata go into the file (see the module docstring). The file is
    written atomically: a failed write leaves any previous file intact.
    """
    path = Path(path)
    pixels = np.where(grid.occupancy[::-1], 0, 255).astype(np.uint8)
    suffix = path.suffix.lower()
    if suffix == ".pgm":
        write_pgm(path, pixels, comment=_stored_json(grid))
    elif suffix == ".png":
        from PIL import Image, PngImagePlugin

        info = PngImagePlugin.PngInfo()
        info.add_text(_TEXT_KEY, _stored_json(grid))
        with atomic_open(path, "wb") as fh:
            Image.fromarray(pixels).save(fh, format="PNG", pnginfo=info)
    else:
        raise MapFormatError(f"{path}: not an image file name (use {' or '.join(IMAGE_SUFFIXES)})")
    return path
