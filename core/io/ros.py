"""ROS map_server maps: a YAML file of metadata beside an image (PGM, PNG), read and write.

Semantics follow Nav2's ``nav2_map_server/src/map_io.cpp`` (``loadMapYaml``, ``loadMapFromFile``):

* ``image``: the image file, absolute or relative to the YAML's folder.
* ``resolution`` [m/pixel]; ``origin`` ``[x, y, yaw]``: pose of the image's lower-left pixel's outer
  corner. The yaw becomes :attr:`GridMap.yaw_rad`: the grid stays axis-aligned in its own frame and
  every output in metres is rotated into the map frame (:meth:`GridMap.to_map_frame`).
* Per pixel, ``shade`` in [0, 1] is the mean of its R, G, B channels (for trinary mode with an
  alpha channel the alpha is averaged in as a fourth channel, as map_server does); the occupancy
  probability is ``p = 1 - shade`` (``p = shade`` if ``negate``), i.e. ``p = (255 - v) / 255`` for an
  8-bit grey value ``v``.
* ``mode: trinary`` (default): occupied if ``p > occupied_thresh``, free if ``p < free_thresh``,
  else unknown. ``mode: scale``: the same, except any pixel that is not fully opaque is unknown
  (map_server would give the in-between pixels a cost 1-99; a boolean grid calls them unknown).
  ``mode: raw``: the grey value ``v = round(255 * shade)`` *is* the occupancy in percent (``negate``
  ignored, as in map_server); ``v`` in 0..100 is thresholded as ``p = v / 100``, ``v > 100`` is
  unknown.
* Unknown cells are kept as their own state (:attr:`GridMap.unknown`, ROS trinary); planning treats
  them as obstacles unless asked otherwise. ``unknown_is_obstacle=False`` reads them as free.
* SLAM tools (gmapping, slam_toolbox, cartographer's saver) write unknown space as grey 205, whose
  ``p = 0.196`` reads as *free* under a ``free_thresh`` above 0.196 (e.g. Nav2's depot map's 0.25).
  When such pixels cover more than :data:`UNKNOWN_GREY_WARN_FRACTION` of the image, the loader warns
  once (:class:`UnknownGreyWarning`, also kept in ``meta["warnings"]``, its fix in
  ``meta["warning_fixes"]``), and ``unknown_value=205`` reads that exact value as unknown whatever
  the thresholds say.
* Image rows run top-down; ``y = 0`` is the image's *bottom* row, so the centre of cell ``(x, y)``
  is ``origin + (x + 0.5, y + 0.5) * resolution``.

``image``, ``resolution`` and ``origin`` are required; ``negate`` (0), ``occupied_thresh`` (0.65),
``free_thresh`` (0.25) and ``mode`` (trinary) default to map_server's saver values when absent.
Extra keys ``spraypath_start``/``spraypath_goal`` (cells ``[x, y]``), ``spraypath_name`` and
``spraypath_meta`` carry spraypath's metadata; map_server ignores keys it does not know.

The writer saves a trinary PGM (0 occupied, 254 free) and the YAML beside it, so that save then
load gives the same grid, resolution, origin, yaw, start/goal and metadata.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import numpy as np

from ..grid import GridMap, resolution_problem
from .atomic import atomic_write_many
from .errors import MapFormatError, MapLoadWarning, MapTooLarge
from .image import _stored_json, brightness, pgm_bytes, read_image_channels
from .meta import check_meta_cells, meta_cell, meta_from_json, meta_to_json
from .yamlsafe import MAX_YAML_BYTES, YAMLRefused, load_yaml

__all__ = ["load_ros_map", "save_ros_map", "ROS_SUFFIXES", "MODES", "UnknownGreyWarning",
           "SLAM_UNKNOWN_VALUE", "UNKNOWN_GREY_WARN_FRACTION"]

SLAM_UNKNOWN_VALUE = 205
"""The grey value SLAM map savers write for unknown space."""

UNKNOWN_GREY_WARN_FRACTION = 0.02
"""Warn when pixels of value 205 that read as free cover more than this share of the image."""


class UnknownGreyWarning(MapLoadWarning):
    """A map's thresholds read SLAM's unknown grey (205) as free space; its ``fix`` is
    ``unknown_value=205`` (:class:`~core.io.errors.MapLoadWarning`)."""

ROS_SUFFIXES = (".yaml", ".yml")
"""File name endings read and written as ROS map_server YAML."""

MODES = ("trinary", "scale", "raw")
"""map_server's map modes."""

_DEFAULTS: dict[str, Any] = {"negate": 0, "occupied_thresh": 0.65, "free_thresh": 0.25, "mode": "trinary"}
_WRITE_FREE_THRESH = 0.1  # below 205's p = 0.196, so the unknown grey we write reads back as unknown
_OCCUPIED_PIXEL = 0
_FREE_PIXEL = 254


_NUMBER_TEXT = re.compile(r"^\s*[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?\s*$")


def _as_number(value: Any) -> float | None:
    """``value`` as map_server's yaml-cpp ``as<double>()`` reads it: a YAML number, or a (quoted)
    string holding a decimal number such as ``"0.05"`` or ``1e-3``; None if it is neither."""
    if isinstance(value, bool):
        return None
    if isinstance(value, (int, float)):
        return float(value)
    if isinstance(value, str) and len(value) <= 64 and _NUMBER_TEXT.match(value):
        return float(value)
    return None


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def _number(doc: dict, key: str, path: Path) -> float:
    value = _as_number(doc[key])
    if value is None:
        raise MapFormatError(f"{path}: '{key}' must be a number, got {_short(doc[key])}")
    if not math.isfinite(value):
        raise MapFormatError(f"{path}: '{key}' must be finite, got {_short(doc[key])}")
    return value


def _read_yaml(path: Path) -> dict:
    if not path.is_file():
        raise MapFormatError(f"{path}: map YAML file not found")
    size = path.stat().st_size
    if size > MAX_YAML_BYTES:
        raise MapFormatError(f"{path}: a map YAML of {size:,} bytes is larger than the {MAX_YAML_BYTES:,} accepted")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise MapFormatError(f"{path}: not a text YAML file (byte {exc.start} is not UTF-8)") from None
    try:
        doc = load_yaml(text, source=path)
    except YAMLRefused as exc:
        raise MapFormatError(str(exc)) from None
    if not isinstance(doc, dict):
        raise MapFormatError(
            f"{path}: expected a mapping of map_server keys (image, resolution, origin, ...), "
            f"got {'an empty file' if doc is None else type(doc).__name__}"
        )
    return doc


def _parse(doc: dict, path: Path) -> dict[str, Any]:
    missing = [k for k in ("image", "resolution", "origin") if k not in doc]
    if missing:
        raise MapFormatError(f"{path}: missing required key(s) {', '.join(missing)} (map_server needs image, resolution, origin)")
    out: dict[str, Any] = {}
    image = doc["image"]
    if not isinstance(image, str) or not image.strip():
        raise MapFormatError(f"{path}: 'image' must be a non-empty file name, got {_short(image)}")
    out["image"] = image
    res = _number(doc, "resolution", path)
    why = resolution_problem(res)
    if why is not None:
        raise MapFormatError(f"{path}: 'resolution' {why}, got {_short(doc['resolution'])}")
    out["resolution"] = res
    origin = doc["origin"]
    if not isinstance(origin, list) or len(origin) != 3:
        raise MapFormatError(f"{path}: 'origin' must be a list [x, y, yaw] of 3 numbers, got {_short(origin)}")
    vals = []
    for i, v in enumerate(origin):
        f = _as_number(v)
        if f is None or not math.isfinite(f):
            raise MapFormatError(f"{path}: 'origin' element {i} must be a finite number, got {_short(v)}")
        vals.append(f)
    out["origin"] = vals
    for key in ("occupied_thresh", "free_thresh"):
        t = _number(doc, key, path) if key in doc else _DEFAULTS[key]
        if not (0.0 <= t <= 1.0):
            raise MapFormatError(f"{path}: '{key}' must be in [0, 1], got {_short(doc[key])}")
        out[key] = float(t)
    if not out["free_thresh"] < out["occupied_thresh"]:
        raise MapFormatError(
            f"{path}: 'free_thresh' ({out['free_thresh']}) must be smaller than "
            f"'occupied_thresh' ({out['occupied_thresh']})"
        )
    negate = doc.get("negate", _DEFAULTS["negate"])
    if negate not in (0, 1) or isinstance(negate, float):  # True/False compare equal to 1/0
        raise MapFormatError(f"{path}: 'negate' must be 0 or 1 (or true/false), got {_short(negate)}")
    out["negate"] = int(negate)
    mode = doc.get("mode", _DEFAULTS["mode"])
    if not isinstance(mode, str) or mode.lower() not in MODES:
        raise MapFormatError(f"{path}: 'mode' must be one of {', '.join(MODES)}, got {_short(mode)}")
    out["mode"] = mode.lower()
    return out


def classify_pixels(
    colour: np.ndarray, alpha: np.ndarray | None, maxval: int, *, mode: str, negate: bool,
    occupied_thresh: float, free_thresh: float,
) -> tuple[np.ndarray, np.ndarray]:
    """map_server's pixel rule: ``(occupied, unknown)`` bool masks, top row first (see module doc).

    ``colour``/``alpha`` are integer channel values up to ``maxval`` (:func:`read_image_channels`).
    """
    if mode == "raw":
        v = np.rint(brightness(colour, maxval) * 255.0)
        unknown = v > 100
        p = v / 100.0
    else:
        if mode == "trinary" and alpha is not None:
            rgb = colour[:, :, 0] * 3 if colour.shape[2] == 1 else colour.sum(axis=2)
            shade = (rgb + alpha) / (4.0 * maxval)
        else:
            shade = brightness(colour, maxval)
        p = shade if negate else 1.0 - shade
        unknown = np.zeros(p.shape, dtype=bool)
        if mode == "scale" and alpha is not None:
            unknown |= alpha < maxval
    occupied = (p > occupied_thresh) & ~unknown
    free = (p < free_thresh) & ~unknown
    unknown = ~(occupied | free)
    return occupied, unknown


def load_ros_map(
    path: str | Path, *, unknown_is_obstacle: bool = True, unknown_value: int | None = None, max_cells: int | None = None,
) -> GridMap:
    """Read a ROS map_server YAML and its image into a :class:`GridMap` (see the module docstring).

    Every problem raises :class:`MapFormatError` naming the file: a missing or non-YAML file, a
    document that is not a mapping, missing keys, wrong types, a resolution that is not > 0,
    thresholds outside [0, 1] or ``free_thresh >= occupied_thresh``, an unknown mode, an image that
    does not exist or cannot be decoded; YAML aliases (see :mod:`core.io.yamlsafe`). An image
    larger than ``max_cells`` (None: the cap in force, :mod:`core.io.limits`) raises
    :class:`MapTooLarge` from its header, before it is decoded.
    """
    path = Path(path)
    doc = _read_yaml(path)
    p = _parse(doc, path)
    image_path = Path(p["image"])
    if not image_path.is_absolute():
        image_path = path.parent / image_path
    if not image_path.is_file():
        raise MapFormatError(f"{path}: image {p['image']!r} not found (looked for {image_path})")
    try:
        colour, alpha, maxval = read_image_channels(image_path, max_cells=max_cells)
    except MapTooLarge as exc:
        raise MapTooLarge(f"{path}: its {exc}", cells=exc.cells, limit=exc.limit) from None
    except MapFormatError as exc:
        raise MapFormatError(f"{path}: cannot load its image: {exc}") from None
    occupied, unknown = classify_pixels(
        colour, alpha, maxval, mode=p["mode"], negate=bool(p["negate"]),
        occupied_thresh=p["occupied_thresh"], free_thresh=p["free_thresh"],
    )
    warnings_list: list[str] = []
    fixes: list[dict | None] = []
    grey = None
    if colour.shape[2] == 1 and maxval == 255 and p["mode"] != "raw":
        grey = colour[:, :, 0] == SLAM_UNKNOWN_VALUE
    if unknown_value is not None:
        v = int(unknown_value)
        if not 0 <= v <= maxval:
            raise MapFormatError(f"{path}: unknown_value must be a pixel value in [0, {maxval}], got {unknown_value!r}")
        mask = np.all(colour == v, axis=2)
        unknown = unknown | mask
        occupied = occupied & ~mask
    elif grey is not None:
        share = float((grey & ~unknown & ~occupied).mean())
        if share > UNKNOWN_GREY_WARN_FRACTION:
            fact = (f"{path.name}: {share:.0%} of the pixels have value {SLAM_UNKNOWN_VALUE}, the grey SLAM tools write "
                    f"for unknown space, and this map's free_thresh {p['free_thresh']:g} reads them as FREE")
            fix = {"keyword": "unknown_value", "value": SLAM_UNKNOWN_VALUE, "effect": "to read them as unknown"}
            warnings_list.append(fact)
            fixes.append(fix)
            import warnings as _w

            _w.warn(UnknownGreyWarning(fact, fix=fix), stacklevel=2)
    n_unknown = int(unknown.sum())
    if not unknown_is_obstacle:
        unknown = np.zeros_like(unknown)
    occ = occupied[::-1]  # image row 0 is the top; map row y = 0 is the bottom
    unk = unknown[::-1]

    meta = meta_from_json(doc.get("spraypath_meta"), source=f"{path}: spraypath_meta")
    h, w = occ.shape
    for key in ("start", "goal"):
        yaml_key = f"spraypath_{key}"
        if doc.get(yaml_key) is not None:
            cell = meta_cell(doc[yaml_key], key=yaml_key, source=path)
            if not (0 <= cell[0] < w and 0 <= cell[1] < h):
                raise MapFormatError(f"{path}: {yaml_key} {list(cell)} lies outside the {w} x {h} map")
            meta[key] = cell
    check_meta_cells(meta, w, h, source=f"{path}: spraypath_meta")
    meta.pop("origin_yaw_rad", None)
    if warnings_list:
        meta["warnings"] = warnings_list
        meta["warning_fixes"] = fixes
    meta["format"] = "ros"
    meta["source"] = str(path)
    meta["ros"] = {
        "image": str(image_path),
        "mode": p["mode"],
        "negate": p["negate"],
        "occupied_thresh": p["occupied_thresh"],
        "free_thresh": p["free_thresh"],
        "unknown_cells": n_unknown,
        "unknown_is_obstacle": bool(unknown_is_obstacle),
        "unknown_value": None if unknown_value is None else int(unknown_value),
    }
    name = doc.get("spraypath_name")
    name = name if isinstance(name, str) and name else path.name
    return GridMap(occ, resolution=p["resolution"], origin=(p["origin"][0], p["origin"][1]), name=name, meta=meta,
                   unknown=unk, yaw_rad=p["origin"][2])


def _dump_yaml(doc: dict) -> str:
    """YAML with block mappings and short lists of scalars in flow style (``origin: [x, y, yaw]``)."""
    import yaml

    class _Dumper(yaml.SafeDumper):
        pass

    def _list(dumper, data):
        flat = all(isinstance(v, (int, float, str, bool)) or v is None for v in data)
        return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=flat)

    _Dumper.add_representer(list, _list)
    return yaml.dump(doc, Dumper=_Dumper, sort_keys=False, default_flow_style=False, allow_unicode=True)


def save_ros_map(grid: GridMap, path: str | Path) -> tuple[Path, Path]:
    """Write ``grid`` as ``path`` (YAML) plus a trinary PGM beside it; returns ``(yaml, pgm)``.

    Both are written atomically (:func:`core.io.atomic.atomic_write_many`).
    The PGM has the YAML's name with ``.pgm``: 0 for obstacles, 254 for free cells, 205 for unknown
    cells, top row first. ``meta["start"]``/``["goal"]`` become ``spraypath_start``/``spraypath_goal``,
    the yaw is :attr:`GridMap.yaw_rad` and the rest of the metadata goes to ``spraypath_meta``.
    """

    path = Path(path)
    if path.suffix.lower() not in ROS_SUFFIXES:
        raise MapFormatError(f"{path}: a ROS map is written to a .yaml file")
    pgm = path.with_suffix(".pgm")
    pixels = np.where(grid.occupancy[::-1], _OCCUPIED_PIXEL, _FREE_PIXEL).astype(np.uint8)
    assert grid.unknown is not None  # GridMap stores an all-False mask for "no unknown cells"
    pixels[grid.unknown[::-1]] = SLAM_UNKNOWN_VALUE  # p = 0.196: unknown between free_thresh 0.1 and 0.65
    pgm_data = pgm_bytes(pixels, comment=_stored_json(grid))

    meta = meta_to_json(grid.meta)
    meta.pop("warnings", None)
    meta.pop("warning_fixes", None)
    yaw = float(meta.pop("origin_yaw_rad", 0.0) or 0.0) or grid.yaw_rad
    start, goal = meta.pop("start", None), meta.pop("goal", None)
    doc: dict[str, Any] = {
        "image": pgm.name,
        "mode": "trinary",
        "resolution": grid.resolution,
        "origin": [grid.origin[0], grid.origin[1], yaw],
        "negate": 0,
        "occupied_thresh": _DEFAULTS["occupied_thresh"],
        "free_thresh": _WRITE_FREE_THRESH,
    }
    extra: dict[str, Any] = {}
    if grid.name:
        extra["spraypath_name"] = grid.name
    if start is not None:
        extra["spraypath_start"] = [int(v) for v in start]
    if goal is not None:
        extra["spraypath_goal"] = [int(v) for v in goal]
    if meta:
        extra["spraypath_meta"] = meta
    text = (
        "# ROS map_server map written by spraypath. Pixels: 0 occupied, 254 free; y = 0 is the\n"
        "# image's bottom row. map_server ignores the spraypath_* keys (start/goal are cells [x, y]).\n"
    )
    text += _dump_yaml(doc)
    if extra:
        text += _dump_yaml(extra)
    # Both files are written and fsynced before either replaces its target: a failure (a full
    # disk) leaves the previous pair intact, never a new PGM beside an old YAML.
    atomic_write_many([(pgm, pgm_data), (path, text.encode("utf-8"))])
    return path, pgm
