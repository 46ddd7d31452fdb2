"""``GridMap.meta`` conventions shared by every reader and writer.

Keys with a fixed meaning:

* ``"start"``, ``"goal"``: cells ``(x, y)`` as tuples of ints (a map's suggested task; generators
  and the bundled map set them, ``spraypath plan`` uses them when ``--start``/``--goal`` are absent).
* ``"origin_yaw_rad"``: the ROS map origin's yaw; a :class:`GridMap` itself is never rotated.
* ``"frame_id"``: the ROS frame a map came in (a bag's ``header.frame_id``); bags we write use it.
* ``"generator"``: how a generated map was made (kind, spec, seed, parameters).
* ``"format"``, ``"source"``: which reader produced the grid and from what file or spec; plus one
  key named after the format (``"ros"``, ``"image"``) with that reader's settings. These describe
  one load, so writers do not store them (:data:`TRANSIENT_KEYS`).

Everything else is carried through save/load as JSON.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from .errors import MapFormatError

__all__ = ["TRANSIENT_KEYS", "meta_to_json", "meta_from_json", "meta_cell", "dumps_meta", "check_meta_cells"]

TRANSIENT_KEYS = frozenset({"format", "source", "ros", "image", "native", "bag"})
"""Meta keys a reader sets about the load itself; writers leave them out."""


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        f = float(value)
        return f if math.isfinite(f) else str(f)  # JSON has no NaN/inf; keep them readable
    if value is None or isinstance(value, str):
        return value
    if isinstance(value, Path):
        return str(value)
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return _jsonable(dataclasses.asdict(value))
    return str(value)


def meta_to_json(meta: dict) -> dict:
    """The persistent part of ``meta`` as JSON-safe values (tuples become lists)."""
    return {str(k): _jsonable(v) for k, v in meta.items() if k not in TRANSIENT_KEYS}


def meta_cell(value: Any, *, key: str, source: object) -> tuple[int, int]:
    """``value`` as an ``(x, y)`` tuple of ints, or MapFormatError naming ``source`` and ``key``."""
    ok = isinstance(value, (list, tuple, np.ndarray)) and len(value) == 2
    if ok:
        try:
            x, y = (int(v) for v in value)
            ok = all(not isinstance(v, bool) and float(v) == int(v) for v in value)
        except (TypeError, ValueError):
            ok = False
    if not ok:
        raise MapFormatError(f"{source}: {key} must be a cell [x, y] of two integers, got {value!r}")
    return (x, y)


def meta_from_json(meta: Any, *, source: object) -> dict:
    """Meta read from a file: a dict with ``start``/``goal`` turned back into ``(x, y)`` tuples."""
    if meta is None:
        return {}
    if not isinstance(meta, dict):
        raise MapFormatError(f"{source}: stored metadata must be a mapping, got {type(meta).__name__}")
    out = dict(meta)
    for key in ("start", "goal"):
        if key in out and out[key] is not None:
            out[key] = meta_cell(out[key], key=key, source=source)
    return out


def check_meta_cells(meta: dict, width: int, height: int, *, source: object) -> None:
    """MapFormatError naming ``source`` if ``meta["start"]``/``["goal"]`` lie off a ``width x height`` map."""
    for key in ("start", "goal"):
        c = meta.get(key)
        if c is not None and not (0 <= c[0] < width and 0 <= c[1] < height):
            raise MapFormatError(f"{source}: {key} {tuple(c)} lies outside the {width} x {height} map")


def dumps_meta(meta: dict) -> str:
    """``meta_to_json(meta)`` as a compact JSON string."""
    return json.dumps(meta_to_json(meta), separators=(",", ":"), allow_nan=False)
