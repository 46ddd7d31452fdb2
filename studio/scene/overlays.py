"""Floor-texture overlays: RGBA images of per-cell data, and the colours and legends they use.

Each overlay is a ``[H, W, 4]`` uint8 image indexed like the grid (``[y, x]``, row 0 = y = 0,
the bottom of the map). viser's ``add_image`` puts an image's row 0 at the plane's -y edge, so
the grid order is already right; :func:`to_texture` only enlarges it with nearest-neighbour
repeats so cells stay crisp when the browser filters the texture (checked in a browser: the
connectivity overlay lies under the path it came from).

The numbers come from core (``GridMap.inner_ring_entropy``, ``GridMap.clearance_m``, the planner's
``SearchTrace``); this module only colours them.
"""

from __future__ import annotations

import numpy as np

from spraypath.core.grid import GridMap

__all__ = [
    "CONNECTIVITY_COLOURS",
    "PATH_COLOURS",
    "colormap",
    "connectivity_rgba",
    "entropy_rgba",
    "clearance_rgba",
    "open_closed_rgba",
    "to_texture",
    "legend_html",
]

CONNECTIVITY_COLOURS: dict[int, tuple[int, int, int]] = {
    5: (0, 200, 230),
    8: (70, 100, 255),
    13: (255, 170, 0),
    16: (235, 50, 150),
}
"""Colour of the neighbourhood size chosen at an expanded node (Fig 5-6)."""

PATH_COLOURS: dict[str, tuple[int, int, int]] = {
    "raw": (40, 110, 255),
    "repaired": (255, 150, 20),
    "smoothed": (20, 200, 110),
    "unsafe": (235, 30, 40),
    "start": (40, 200, 70),
    "goal": (230, 40, 200),
    "closed": (90, 150, 255),
    "open": (255, 225, 60),
    "moving": (255, 110, 30),
    "unknown": (150, 90, 210),
}

UNKNOWN_RGBA = (44, 48, 64, 255)
"""Colour of unknown (unmapped) floor: a flat dim slate, darker than the known floor and bluer
than the background."""
FLOOR_RGB = (72, 70, 66)
"""Colour of the (known) floor."""
FOOTPRINT_RGB = (120, 200, 255)
"""The robot's swept footprint where it keeps radius + margin."""
FOOTPRINT_UNSAFE_RGB = (235, 30, 40)
"""The robot's swept footprint where it keeps less than radius + margin."""

# Control points of two perceptual maps (sampled from matplotlib's inferno and turbo).
_INFERNO = np.array(
    [[0, 0, 4], [40, 11, 84], [101, 21, 110], [159, 42, 99], [212, 72, 66], [245, 125, 21], [250, 193, 39], [252, 255, 164]],
    dtype=np.float64,
)
_TURBO = np.array(
    [[48, 18, 59], [70, 107, 227], [40, 187, 236], [50, 241, 152], [164, 252, 60], [237, 208, 58], [251, 128, 34], [210, 49, 5], [122, 4, 3]],
    dtype=np.float64,
)


def colormap(values: np.ndarray, name: str = "inferno") -> np.ndarray:
    """RGB uint8 ``[..., 3]`` of ``values`` in [0, 1] on a piecewise-linear colour map."""
    lut = {"inferno": _INFERNO, "turbo": _TURBO}[name]
    v = np.clip(np.nan_to_num(np.asarray(values, dtype=np.float64)), 0.0, 1.0)
    pos = v * (len(lut) - 1)
    i = np.minimum(pos.astype(np.int64), len(lut) - 2)
    f = (pos - i)[..., None]
    rgb = lut[i] * (1 - f) + lut[i + 1] * f
    return np.round(rgb).astype(np.uint8)


def _blank(grid: GridMap) -> np.ndarray:
    return np.zeros((grid.height, grid.width, 4), np.uint8)


def connectivity_rgba(grid: GridMap, expanded_cells: np.ndarray, connectivity: np.ndarray, *, fixed: int | None = None, alpha: int = 215) -> np.ndarray:
    """Expanded cells coloured by the neighbourhood chosen there (``fixed`` when the planner
    records none, e.g. 8 for traditional A*)."""
    img = _blank(grid)
    e = np.asarray(expanded_cells, dtype=np.int64).reshape(-1, 2)
    k = np.asarray(connectivity).reshape(-1)
    if len(e) == 0:
        return img
    if len(k) != len(e):
        if fixed is None:
            return img
        k = np.full(len(e), fixed)
    for n, col in CONNECTIVITY_COLOURS.items():
        sel = e[k == n]
        img[sel[:, 1], sel[:, 0], :3] = col
        img[sel[:, 1], sel[:, 0], 3] = alpha
    return img


def entropy_rgba(grid: GridMap, *, alpha: int = 200) -> np.ndarray:
    """Inner-ring entropy [bits] of the free cells (0 transparent, 1 bit bright)."""
    h = np.asarray(grid.inner_ring_entropy)
    img = _blank(grid)
    img[..., :3] = colormap(h, "inferno")
    img[..., 3] = np.where((h > 0) & ~grid.occupancy, alpha, 0).astype(np.uint8)
    return img


def clearance_rgba(grid: GridMap, *, max_m: float | None = None, alpha: int = 190) -> np.ndarray:
    """Clearance [m] of the free cells, red (tight) to blue (open), saturating at ``max_m``
    (default: 10 cells)."""
    c = np.asarray(grid.clearance_m, dtype=np.float64)
    top = float(max_m) if max_m else 10.0 * grid.resolution
    v = np.where(np.isfinite(c), c / top, 1.0)
    img = _blank(grid)
    img[..., :3] = colormap(1.0 - np.clip(v, 0, 1), "turbo")
    img[..., 3] = np.where(grid.occupancy, 0, alpha).astype(np.uint8)
    return img


def open_closed_rgba(grid: GridMap, expanded_cells: np.ndarray, open_cells: np.ndarray, *, alpha: int = 170) -> np.ndarray:
    """Closed set (expanded nodes) and the open list when the search stopped."""
    img = _blank(grid)
    for cells, key in ((expanded_cells, "closed"), (open_cells, "open")):
        c = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
        if len(c):
            img[c[:, 1], c[:, 0], :3] = PATH_COLOURS[key]
            img[c[:, 1], c[:, 0], 3] = alpha
    return img


def to_texture(rgba: np.ndarray, *, max_px: int = 2048) -> np.ndarray:
    """The texture for ``add_image``: grid order (row 0 = y = 0 at the -y edge), each cell
    repeated to about ``max_px`` pixels on the long side (at most 8x); a grid larger than
    ``max_px`` is subsampled to it."""
    img = np.ascontiguousarray(rgba)
    h, w = img.shape[:2]
    side = max(h, w)
    if side > max_px:
        step = int(np.ceil(side / max_px))
        return np.ascontiguousarray(img[::step, ::step])
    k = int(max(1, min(8, max_px // side)))
    if k > 1:
        img = np.repeat(np.repeat(img, k, axis=0), k, axis=1)
    return img


def _swatch(rgb: tuple[int, int, int], text: str) -> str:
    r, g, b = rgb
    return (
        f'<span style="display:inline-flex;align-items:center;margin:1px 8px 1px 0;white-space:nowrap">'
        f'<span style="width:11px;height:11px;border-radius:2px;background:rgb({r},{g},{b});'
        f'display:inline-block;margin-right:4px;border:1px solid #0003"></span>{text}</span>'
    )


def _gradient(name: str, left: str, right: str, reverse: bool = False) -> str:
    vals = np.linspace(0, 1, 8)
    cols = colormap(vals[::-1] if reverse else vals, name)
    stops = ",".join(f"rgb({r},{g},{b})" for r, g, b in cols)
    return (
        f'<div style="display:flex;align-items:center;gap:4px;font-size:0.85em">{left}'
        f'<span style="flex:1;height:9px;border-radius:2px;background:linear-gradient(90deg,{stops})"></span>{right}</div>'
    )


def legend_html(resolution_m: float) -> str:
    """The colour legend of every path layer and overlay, as HTML for the GUI."""
    c = CONNECTIVITY_COLOURS
    P = PATH_COLOURS
    rows = [
        "<b>Paths</b><br>"
        + _swatch(P["raw"], "A* path")
        + _swatch(P["repaired"], "Q-learning repair")
        + _swatch(P["smoothed"], "B-spline")
        + _swatch(P["unsafe"], "unsafe nodes / segments"),
        "<b>Robot footprint</b> (swept along the path)<br>"
        + _swatch(FOOTPRINT_RGB, "clearance &ge; radius + margin")
        + _swatch(FOOTPRINT_UNSAFE_RGB, "clearance &lt; radius + margin"),
        "<b>Floor</b><br>" + _swatch(FLOOR_RGB, "mapped") + _swatch(UNKNOWN_RGBA[:3], "unknown (unmapped)"),
        "<b>Markers</b><br>"
        + _swatch(P["start"], "start")
        + _swatch(P["goal"], "goal")
        + _swatch(P["moving"], "moving obstacle")
        + _swatch(P["unknown"], "unknown static obstacle"),
        "<b>Connectivity chosen</b><br>" + "".join(_swatch(col, f"{n}") for n, col in c.items()),
        "<b>Search sets</b><br>" + _swatch(P["closed"], "closed (expanded)") + _swatch(P["open"], "open"),
        "<b>Entropy</b> (bits)" + _gradient("inferno", "0", "1"),
        "<b>Clearance</b> (m)" + _gradient("turbo", "0", f"&ge;{10 * resolution_m:g}", reverse=True),
    ]
    return '<div style="font-size:0.82em;line-height:1.45">' + "<br>".join(rows) + "</div>"
