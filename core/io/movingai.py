"""MovingAI grid benchmarks: ``.map`` files and ``.scen`` scenario files (read only).

Format (N. Sturtevant, "Benchmarks for Grid-Based Pathfinding", IEEE TCIAIG 4(2), 2012):

* ``.map``: header lines ``type octile``, ``height H``, ``width W``, ``map``, then H rows of W
  characters. ``.`` and ``G`` are passable; ``@ O T S W`` are blocked. Any other character is an
  error.
* ``.scen`` (``version 1``): tab-separated ``bucket map W H start_x start_y goal_x goal_y
  optimal_length``; x is the column, y the row (row 0 = the top line of the map).

Cell ``(x, y)`` of the returned grid is the file's row ``y``, column ``x``, so scenario coordinates
apply unchanged (see ``docs/conventions.md``: MovingAI maps are the one format not flipped; they
simply appear mirrored in the map frame). Resolution 1 m/cell, origin (0, 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..grid import GridMap
from .errors import MapFormatError
from .limits import check_cells, resolve_limit

__all__ = ["ScenEntry", "load_movingai_map", "load_movingai_scen", "PASSABLE", "BLOCKED"]

PASSABLE = frozenset(".G")
"""Characters of a passable cell."""
BLOCKED = frozenset("@OTSW")
"""Characters of a blocked cell (out of bounds, tree, swamp, water count as obstacles)."""


@dataclass(frozen=True)
class ScenEntry:
    """One line of a MovingAI ``.scen`` file."""

    bucket: int
    """Difficulty bucket (scenarios are grouped by optimal length)."""
    map_name: str
    """Map file the scenario refers to, as written in the file (may include a directory)."""
    width: int
    """Map width [cells] the scenario was made for."""
    height: int
    """Map height [cells] the scenario was made for."""
    start: tuple[int, int]
    """Start cell ``(x, y)``."""
    goal: tuple[int, int]
    """Goal cell ``(x, y)``."""
    optimal_length: float
    """Optimal 8-connected length [cells], costs 1 and sqrt(2), no corner cutting."""


def _read_lines(path: Path, *, limit: int | None = None) -> list[str]:
    if limit is None:
        raw = path.read_bytes()  # OSError (missing file) propagates as is
    else:
        with open(path, "rb") as fh:
            raw = fh.read(limit)
    try:
        text = raw.decode("ascii")
    except UnicodeDecodeError as exc:
        raise MapFormatError(f"{path}: not an ASCII MovingAI file (byte {exc.start} is 0x{raw[exc.start]:02x})") from None
    return text.splitlines()


def _header_int(path: Path, lines: list[str], i: int, key: str) -> int:
    if i >= len(lines):
        raise MapFormatError(f"{path}: header ends before the '{key} N' line (line {i + 1})")
    parts = lines[i].split()
    if len(parts) != 2 or parts[0].lower() != key:
        raise MapFormatError(f"{path}: line {i + 1}: expected '{key} N', got {lines[i]!r}")
    try:
        value = int(parts[1])
    except ValueError:
        raise MapFormatError(f"{path}: line {i + 1}: {key} must be an integer, got {parts[1]!r}") from None
    if value < 1:
        raise MapFormatError(f"{path}: line {i + 1}: {key} must be >= 1, got {value}")
    return value


def load_movingai_map(path: str | Path, *, max_cells: int | None = None, resolution: float | None = None) -> GridMap:
    """Read a MovingAI ``.map`` file into a :class:`GridMap` (y = the file's row).

    The format stores no scale: ``resolution`` [m/cell] gives it one; without it 1 m/cell is
    assumed and ``meta["resolution_assumed"]`` is True, so messages in metres can say so.

    Raises :class:`MapFormatError` naming the file and the problem (bad header, wrong row count
    or width, an unknown character with its line and column); :class:`MapTooLarge` if the header
    declares more than ``max_cells`` cells (None: the cap in force, :mod:`core.io.limits`), before
    the rows are read; OSError if the file cannot be read.
    """
    path = Path(path)
    cap = resolve_limit(max_cells)
    lines = _read_lines(path, limit=4096)  # the header; the rows are read once its size is checked
    lines = lines[:4] if len(lines) > 4 else lines
    if not lines or lines[0].split()[:1] != ["type"] or len(lines[0].split()) != 2:
        got = lines[0] if lines else "an empty file"
        raise MapFormatError(f"{path}: line 1: expected 'type octile', got {got!r}")
    map_type = lines[0].split()[1]
    if map_type != "octile":
        raise MapFormatError(f"{path}: line 1: unsupported map type {map_type!r} (only 'octile')")
    # height and width may come in either order
    keys = {}
    for i in (1, 2):
        if i >= len(lines):
            raise MapFormatError(f"{path}: header ends at line {i}; expected 'height H' and 'width W'")
        key = lines[i].split()[0].lower() if lines[i].split() else ""
        if key not in ("height", "width") or key in keys:
            raise MapFormatError(f"{path}: line {i + 1}: expected 'height H' or 'width W', got {lines[i]!r}")
        keys[key] = _header_int(path, lines, i, key)
    height, width = keys["height"], keys["width"]
    check_cells(width, height, what=f"{path}: MovingAI header", limit=cap)
    lines = _read_lines(path)
    if len(lines) < 4 or lines[3].strip() != "map":
        got = lines[3] if len(lines) > 3 else "end of file"
        raise MapFormatError(f"{path}: line 4: expected 'map', got {got!r}")
    rows = lines[4:]
    while rows and rows[-1].strip() == "":  # tolerate trailing blank lines
        rows.pop()
    if len(rows) != height:
        raise MapFormatError(f"{path}: header says height {height} but the file has {len(rows)} map rows")
    occ = np.zeros((height, width), dtype=bool)
    allowed = PASSABLE | BLOCKED
    for y, row in enumerate(rows):
        lineno = y + 5
        if len(row) != width:
            raise MapFormatError(f"{path}: line {lineno}: row has {len(row)} characters, header says width {width}")
        bad = set(row) - allowed
        if bad:
            col = min(row.index(c) for c in bad)
            raise MapFormatError(
                f"{path}: line {lineno}, column {col + 1}: unknown map character {row[col]!r} "
                f"(passable: '.', 'G'; blocked: '@', 'O', 'T', 'S', 'W')"
            )
        chars = np.frombuffer(row.encode("ascii"), dtype=np.uint8)
        occ[y] = (chars != ord(".")) & (chars != ord("G"))
    meta: dict = {"format": "movingai", "source": str(path)}
    if resolution is None:
        meta["resolution_assumed"] = True
    return GridMap(occ, resolution=1.0 if resolution is None else float(resolution), origin=(0.0, 0.0), name=path.name,
                   meta=meta)


def load_movingai_scen(path: str | Path) -> list[ScenEntry]:
    """Read a MovingAI ``.scen`` file (``version 1``) into a list of :class:`ScenEntry`.

    Raises :class:`MapFormatError` naming the file, the line and the bad field.
    """
    path = Path(path)
    lines = _read_lines(path)
    if not lines or lines[0].split() not in (["version", "1"], ["version", "1.0"]):
        got = lines[0] if lines else "an empty file"
        raise MapFormatError(f"{path}: line 1: expected 'version 1', got {got!r}")
    out: list[ScenEntry] = []
    for i, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        parts = line.split("\t") if "\t" in line else line.split()
        parts = [p.strip() for p in parts if p.strip() != ""]
        if len(parts) != 9:
            raise MapFormatError(f"{path}: line {i}: expected 9 fields (bucket map W H sx sy gx gy length), got {len(parts)}")
        try:
            b, w, h, sx, sy, gx, gy = (int(parts[k]) for k in (0, 2, 3, 4, 5, 6, 7))
        except ValueError:
            raise MapFormatError(f"{path}: line {i}: bucket, W, H and coordinates must be integers: {line!r}") from None
        try:
            length = float(parts[8])
        except ValueError:
            raise MapFormatError(f"{path}: line {i}: optimal length must be a number, got {parts[8]!r}") from None
        if not math.isfinite(length) or length < 0:
            raise MapFormatError(f"{path}: line {i}: optimal length must be finite and >= 0, got {parts[8]!r}")
        if w < 1 or h < 1:
            raise MapFormatError(f"{path}: line {i}: map size must be >= 1, got {w} x {h}")
        for name, (x, y) in (("start", (sx, sy)), ("goal", (gx, gy))):
            if not (0 <= x < w and 0 <= y < h):
                raise MapFormatError(f"{path}: line {i}: {name} ({x}, {y}) lies outside the {w} x {h} map")
        out.append(ScenEntry(b, parts[1], w, h, (sx, sy), (gx, gy), length))
    return out
