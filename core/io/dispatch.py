"""One map argument for every command: a file, a generator spec or a bundled preset.

Accepted forms of ``spec`` (:func:`load_map`):

* a file path, read by its extension: ``.map`` MovingAI, ``.yaml``/``.yml`` ROS map_server,
  ``.png``/``.pgm`` image (dark = obstacle), ``.npz`` spraypath native;
* a ROS 2 bag: a rosbag2 directory (holding ``metadata.yaml``) or a ``.mcap``/``.db3`` file, read
  from its ``nav_msgs/msg/OccupancyGrid`` topic ``map_topic`` (default ``/map``) at ``map_time_s``
  (default: the latest message); see :mod:`core.io.rosbag` (needs the optional ``rosbags``);
* ``random:SIZE:DENSITY:SEED[:RESOLUTION]``: the paper's random map, SIZE = ``N`` or ``WxH``
  (``random:200:0.1:1``), with the paper's start/goal in ``meta``;
* ``tunnel:SEED[:RESOLUTION]``: the coal-mine roadway generator (``tunnel:7`` is the bundled map);
* ``preset:NAME``: a bundled map in ``assets/`` or ``assets/presets/`` (extension optional); a
  bare name that is not a file in the working directory is looked up the same way;
* a 3-D scan (``.ply``, ``.obj``, ``.stl``, ``.glb`` mesh or point cloud, ``.xyz`` points; metres,
  z up): sliced into a grid at 0.1 m over the robot's height band (:func:`core.scan.scan_grid`;
  ``spraypath scan`` chooses the resolution, unit and up axis).

:func:`save_map` writes by extension: ``.yaml``/``.yml`` (ROS YAML + PGM beside it), ``.npz``,
``.png``/``.pgm``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from ..grid import GridMap
from .errors import MapFormatError, MapTooLarge
from .limits import check_cells, resolve_limit
from .image import IMAGE_SUFFIXES, load_image_map, save_image_map
from .native import NATIVE_SUFFIX, load_native_map, save_native_map
from .ros import ROS_SUFFIXES, load_ros_map, save_ros_map
from .rosbag import BAG_SUFFIXES, is_bag_path, load_bag_map

__all__ = ["load_map", "save_map", "load_tunnel_spec", "describe_map", "list_presets", "ACCEPTED_FORMS", "WRITABLE_SUFFIXES", "MAP_SUFFIXES",
           "SCAN_MAP_SUFFIXES"]

SCAN_MAP_SUFFIXES = (".ply", ".obj", ".stl", ".glb", ".xyz")
"""3-D scan endings :func:`load_map` slices into a grid (:data:`core.scan.SCAN_SUFFIXES`)."""
MAP_SUFFIXES = (".map",) + ROS_SUFFIXES + IMAGE_SUFFIXES + (NATIVE_SUFFIX,) + BAG_SUFFIXES + SCAN_MAP_SUFFIXES
"""File name endings :func:`load_map` reads (a rosbag2 directory is read as well)."""
WRITABLE_SUFFIXES = ROS_SUFFIXES + (NATIVE_SUFFIX,) + IMAGE_SUFFIXES
"""File name endings :func:`save_map` writes."""

ACCEPTED_FORMS = (
    "a map file (.map MovingAI, .yaml/.yml ROS map_server, .png/.pgm image, .npz spraypath), "
    "a ROS 2 bag (rosbag2 directory, .mcap or .db3, with a nav_msgs/OccupancyGrid topic), "
    "a 3-D scan (.ply, .obj, .stl, .glb mesh or point cloud, .xyz points), "
    "random:SIZE:DENSITY:SEED[:RESOLUTION] (SIZE = N or WxH, e.g. random:200:0.1:1), "
    "tunnel:SEED[:RESOLUTION] (e.g. tunnel:7), or preset:NAME (a bundled map)"
)
"""The map argument forms, for error messages and ``--help``."""


def _bad(spec: str, what: str) -> MapFormatError:
    return MapFormatError(f"bad map spec {spec!r}: {what}. Accepted: {ACCEPTED_FORMS}")


def _int(spec: str, field: str, text: str, *, minimum: int) -> int:
    try:
        v = int(text)
    except ValueError:
        raise _bad(spec, f"{field} must be an integer, got {text!r}") from None
    if v < minimum:
        raise _bad(spec, f"{field} must be >= {minimum}, got {v}")
    return v


def _float(spec: str, field: str, text: str, *, lo: float, hi: float, lo_open: bool = False) -> float:
    try:
        v = float(text)
    except ValueError:
        raise _bad(spec, f"{field} must be a number, got {text!r}") from None
    ok = math.isfinite(v) and (v > lo if lo_open else v >= lo) and v <= hi
    if not ok:
        raise _bad(spec, f"{field} must be in {'(' if lo_open else '['}{lo:g}, {hi:g}], got {text!r}")
    return v


def _load_random(spec: str, *, max_cells: int | None = None) -> GridMap:
    from ..generators import random_map

    parts = spec.split(":")
    if len(parts) not in (4, 5):
        raise _bad(spec, "random needs random:SIZE:DENSITY:SEED[:RESOLUTION]")
    size_text = parts[1].lower()
    if "x" in size_text:
        wh = size_text.split("x")
        if len(wh) != 2:
            raise _bad(spec, f"SIZE must be N or WxH, got {parts[1]!r}")
        size = (_int(spec, "SIZE width", wh[0], minimum=1), _int(spec, "SIZE height", wh[1], minimum=1))
    else:
        n = _int(spec, "SIZE", size_text, minimum=1)
        size = (n, n)
    density = _float(spec, "DENSITY", parts[2], lo=0.0, hi=1.0)
    seed = _int(spec, "SEED", parts[3], minimum=0)
    res = _float(spec, "RESOLUTION", parts[4], lo=0.0, hi=math.inf, lo_open=True) if len(parts) == 5 else 1.0
    check_cells(size[0], size[1], what=f"map spec {spec!r}", limit=max_cells)
    try:
        grid = random_map(size, density, seed=seed, resolution=res, name=spec)
    except ValueError as exc:
        raise _bad(spec, str(exc)) from None
    grid.meta["generator"]["spec"] = spec
    return _tag(grid, "random", spec)


def load_tunnel_spec(spec: str, *, max_cells: int | None = None, **overrides) -> GridMap:
    """``tunnel:SEED[:RESOLUTION]`` with extra :class:`~core.generators.TunnelParams` overrides.

    The overrides (and the spec's resolution) are recorded in ``meta["generator"]["overrides"]``.
    The size the parameters give (length and height over resolution) is checked against
    ``max_cells`` (None: the cap in force, :mod:`core.io.limits`) before anything is generated.
    """
    import dataclasses

    from ..generators import TunnelParams, tunnel_map

    parts = spec.split(":")
    if len(parts) not in (2, 3) or parts[0].lower() != "tunnel":
        raise _bad(spec, "tunnel needs tunnel:SEED[:RESOLUTION]")
    seed = _int(spec, "SEED", parts[1], minimum=0)
    overrides = dict(overrides)
    if len(parts) == 3:
        overrides["resolution"] = _float(spec, "RESOLUTION", parts[2], lo=0.0, hi=1.0, lo_open=True)
    try:
        bad = sorted(set(overrides) - {f.name for f in dataclasses.fields(TunnelParams)})
        if bad:
            raise ValueError(f"unknown TunnelParams field(s) {', '.join(bad)}")
        params = TunnelParams(**overrides)
    except (TypeError, ValueError) as exc:
        raise _bad(spec, str(exc)) from None
    width, height = params.grid_size()
    check_cells(width, height, what=f"map spec {spec!r} ({params.length_m:g} m x {params.height_m:g} m at "
                f"{params.resolution:g} m/cell)", limit=max_cells)
    try:
        grid = tunnel_map(seed, params=params, name=spec)
    except ValueError as exc:
        raise _bad(spec, str(exc)) from None
    grid.meta["generator"]["spec"] = spec
    if overrides:
        grid.meta["generator"]["overrides"] = overrides
    return _tag(grid, "tunnel", spec)


def _tag(grid: GridMap, fmt: str, source: str) -> GridMap:
    grid.meta["format"] = fmt
    grid.meta["source"] = source
    return grid


def list_presets() -> list[str]:
    """Names (file names relative to ``assets/``) of the bundled maps."""
    from ..assets import assets_dir

    root = assets_dir()
    out = []
    for folder in (root, root / "presets"):
        if folder.is_dir():
            for f in sorted(folder.iterdir()):
                if not f.is_file() or f.suffix.lower() not in MAP_SUFFIXES:
                    continue
                if f.suffix.lower() in IMAGE_SUFFIXES and any(f.with_suffix(s).is_file() for s in ROS_SUFFIXES):
                    continue  # the image of a ROS map, listed as its YAML
                out.append(str(f.relative_to(root)))
    return out


def _find_preset(name: str) -> Path | None:
    from ..assets import assets_dir

    root = assets_dir()
    for folder in (root, root / "presets"):
        cand = folder / name
        if cand.is_file() and cand.suffix.lower() in MAP_SUFFIXES:
            return cand
        for suffix in MAP_SUFFIXES:
            c = folder / f"{name}{suffix}"
            if c.is_file():
                return c
    return None


SCALED_ONLY = "a resolution is given only to maps that store no scale (a MovingAI .map, a plain .png/.pgm image)"


def _load_file(
    path: Path, *, unknown_is_obstacle: bool, image_threshold: float, max_cells: int, unknown_value: int | None = None,
    map_topic: str = "/map", map_time_s: float | None = None, resolution: float | None = None,
) -> GridMap:
    suffix = path.suffix.lower()
    if resolution is not None and suffix not in (".map",) + IMAGE_SUFFIXES:
        raise MapFormatError(f"{path}: it stores its own scale; {SCALED_ONLY}")
    if suffix in BAG_SUFFIXES or path.is_dir():
        return load_bag_map(path, topic=map_topic, time_s=map_time_s, unknown_is_obstacle=unknown_is_obstacle,
                            max_cells=max_cells)
    if suffix == ".map":
        from .movingai import load_movingai_map

        return load_movingai_map(path, max_cells=max_cells, resolution=resolution)
    if suffix in ROS_SUFFIXES:
        return load_ros_map(path, unknown_is_obstacle=unknown_is_obstacle, unknown_value=unknown_value, max_cells=max_cells)
    if suffix in IMAGE_SUFFIXES:
        grid = load_image_map(path, threshold=image_threshold, max_cells=max_cells)
        if resolution is not None:
            if not grid.meta.get("resolution_assumed"):
                raise MapFormatError(f"{path}: it stores its own scale ({grid.resolution:g} m/cell); {SCALED_ONLY}")
            grid = load_image_map(path, threshold=image_threshold, max_cells=max_cells, resolution=resolution)
        return grid
    if suffix == NATIVE_SUFFIX:
        return load_native_map(path, max_cells=max_cells)
    if suffix in SCAN_MAP_SUFFIXES:
        return _load_scan_map(path, max_cells=max_cells)
    raise MapFormatError(f"{path}: unknown map file type {path.suffix or '(no extension)'!r}. Accepted: {ACCEPTED_FORMS}")


def _check_resolution(resolution: object) -> float | None:
    if resolution is None:
        return None
    if isinstance(resolution, (int, float)) and not isinstance(resolution, bool):
        v = float(resolution)
        if math.isfinite(v) and v > 0:
            return v
    raise MapFormatError(f"resolution must be a finite number > 0 [m/cell], got {resolution!r}")


def _load_scan_map(path: Path, *, max_cells: int) -> GridMap:
    from ..scan import ScanFormatError, ScanTooLarge, scan_grid

    try:
        grid = scan_grid(path, max_cells=max_cells)
    except ScanTooLarge as exc:
        if exc.what == "cells":
            raise MapTooLarge(str(exc), cells=exc.value, limit=exc.limit) from None
        raise MapFormatError(str(exc)) from None
    except ScanFormatError as exc:
        raise MapFormatError(str(exc)) from None
    return _tag(grid, "scan", str(path))


def load_map(
    spec: str | Path, *, unknown_is_obstacle: bool = True, image_threshold: float = 0.5,
    unknown_value: int | None = None, max_cells: int | None = None, map_topic: str = "/map",
    map_time_s: float | None = None, resolution: float | None = None,
) -> GridMap:
    """Load a map from any accepted form (see the module docstring).

    ``unknown_is_obstacle`` applies to ROS maps' and bags' unknown cells (False: they are free);
    ``image_threshold`` is the brightness below which an image pixel is an obstacle;
    ``map_topic`` / ``map_time_s`` pick a bag's OccupancyGrid topic and message (seconds after the
    bag's start; None = the latest), and are ignored for other forms. ``resolution`` [m/cell, finite
    > 0] gives a map that stores no scale (MovingAI ``.map``, a plain image) its metres per cell;
    without it such a map is read at 1 m/cell with ``meta["resolution_assumed"]`` True, and any
    other map refuses it (it has its own scale; a generator spec takes its RESOLUTION field).
    A spec that fits no form raises :class:`MapFormatError` naming it and listing the forms; a map
    with more than ``max_cells`` cells (None: the cap in force, :mod:`core.io.limits`) raises
    :class:`MapTooLarge`, checked from the file's header or the generator's parameters before
    anything is decoded or generated.
    """
    max_cells = resolve_limit(max_cells)
    resolution = _check_resolution(resolution)
    opts: dict[str, Any] = {"unknown_is_obstacle": unknown_is_obstacle, "image_threshold": image_threshold, "max_cells": max_cells,
            "unknown_value": unknown_value, "resolution": resolution}
    if isinstance(spec, Path):
        text = str(spec)
    elif isinstance(spec, str):
        text = spec.strip()
    else:
        raise MapFormatError(f"map spec must be a string or path, got {type(spec).__name__}. Accepted: {ACCEPTED_FORMS}")
    if not text:
        raise _bad(text, "empty")
    head = text.split(":", 1)[0].lower() if ":" in text else ""
    if resolution is not None and head in ("random", "tunnel"):
        raise _bad(text, f"a generator takes its resolution as its RESOLUTION field; {SCALED_ONLY}")
    if head == "random":
        return _load_random(text, max_cells=max_cells)
    if head == "tunnel":
        return load_tunnel_spec(text, max_cells=max_cells)
    if head == "preset":
        name = text.split(":", 1)[1]
        found = _find_preset(name) if name else None
        if found is None:
            raise _bad(text, f"no bundled map named {name!r} (bundled: {', '.join(list_presets()) or 'none'})")
        return _load_file(found, **opts)
    path = Path(text).expanduser()
    if path.is_file() or (path.is_dir() and is_bag_path(path)):
        return _load_file(path, **opts, map_topic=map_topic, map_time_s=map_time_s)
    if path.is_dir():
        raise MapFormatError(f"{path}: is not a file, and not a rosbag2 bag directory (no metadata.yaml in it). Accepted: {ACCEPTED_FORMS}")
    if path.exists():
        raise MapFormatError(f"{path}: is not a file. Accepted: {ACCEPTED_FORMS}")
    if len(path.parts) == 1:
        found = _find_preset(text)
        if found is not None:
            return _load_file(found, **opts)
    if path.suffix.lower() in MAP_SUFFIXES:
        raise MapFormatError(f"{path}: map file not found")
    raise _bad(text, "no such file, and not a generator spec")


def save_map(grid: GridMap, path: str | Path) -> list[Path]:
    """Write ``grid`` by the extension of ``path``; returns every file written.

    ``.yaml``/``.yml``: ROS map_server YAML plus a PGM beside it; ``.npz``: native; ``.png``/``.pgm``:
    image. Other extensions raise :class:`MapFormatError` listing the writable ones.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix in ROS_SUFFIXES:
        return list(save_ros_map(grid, path))
    if suffix == NATIVE_SUFFIX:
        return [save_native_map(grid, path)]
    if suffix in IMAGE_SUFFIXES:
        return [save_image_map(grid, path)]
    raise MapFormatError(
        f"{path}: cannot write maps of type {path.suffix or '(no extension)'!r}; writable: "
        f"{', '.join(WRITABLE_SUFFIXES)} (ROS YAML + PGM, spraypath .npz, image)"
    )


def describe_map(grid: GridMap) -> str:
    """One line: size in cells and metres, resolution, origin, obstacle share, start/goal."""
    wm, hm = grid.size_m
    text = (
        f"{grid.width} x {grid.height} cells ({wm:g} m x {hm:g} m), {grid.resolution:g} m/cell, "
        f"origin ({grid.origin[0]:g}, {grid.origin[1]:g}) m, {grid.obstacle_fraction:.1%} obstacles"
    )
    if grid.meta.get("start") is not None and grid.meta.get("goal") is not None:
        text += f", start {tuple(grid.meta['start'])}, goal {tuple(grid.meta['goal'])}"
    return text
