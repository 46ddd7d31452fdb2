"""Screen, ray and cell geometry for the studio's editing gestures (pure numpy, no viser).

The scene is the map frame with +z up (``docs/conventions.md``): the floor is the plane z = 0 and
each obstacle cell is a block from z = 0 to ``wall_height_m``. A click arrives as a camera ray
(viser's ``SceneClickEvent.ray_origin`` / ``ray_direction``); :func:`ray_to_cell` walks it through
that height field and returns the first block it enters, or the floor cell under it, so a click on
the top or the side of a wall picks that wall and a click on the floor picks the floor cell.

viser cameras follow the OpenCV convention (x right, y down, z forward; ``wxyz`` rotates camera to
world; ``fov`` is the vertical field of view); :class:`CameraModel` turns a normalised screen
position (0..1, origin top left, as viser reports it) into a ray and projects points back, which is
what a rectangle select and a brush stroke need.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from spraypath.core.grid import GridMap

__all__ = [
    "CameraModel",
    "ray_floor_point",
    "ray_to_cell",
    "rect_select_cells",
    "line_cells",
    "brush_cells",
    "quat_to_matrix",
    "matrix_to_quat",
]


def quat_to_matrix(wxyz: Sequence[float]) -> np.ndarray:
    """3x3 rotation matrix of a unit quaternion ``(w, x, y, z)``."""
    w, x, y, z = (float(v) for v in wxyz)
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if n == 0.0:
        raise ValueError("quaternion has zero norm")
    w, x, y, z = w / n, x / n, y / n, z / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_to_quat(m: np.ndarray) -> tuple[float, float, float, float]:
    """Unit quaternion ``(w, x, y, z)`` of a 3x3 rotation matrix (Shepperd's method)."""
    r = np.asarray(m, dtype=np.float64)
    tr = r[0, 0] + r[1, 1] + r[2, 2]
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        q = (0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s)
    elif r[0, 0] > r[1, 1] and r[0, 0] > r[2, 2]:
        s = math.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2]) * 2
        q = ((r[2, 1] - r[1, 2]) / s, 0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s)
    elif r[1, 1] > r[2, 2]:
        s = math.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2]) * 2
        q = ((r[0, 2] - r[2, 0]) / s, (r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s)
    else:
        s = math.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1]) * 2
        q = ((r[1, 0] - r[0, 1]) / s, (r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s)
    n = math.sqrt(sum(v * v for v in q))
    return tuple(float(v / n) for v in q)  # type: ignore[return-value]


@dataclass(frozen=True)
class CameraModel:
    """A pinhole camera as viser reports it: pose (OpenCV axes), vertical fov [rad], aspect w/h."""

    wxyz: tuple[float, float, float, float]
    position: tuple[float, float, float]
    fov_rad: float
    aspect: float

    @classmethod
    def from_viser(cls, camera) -> "CameraModel":
        """From a ``viser.CameraHandle`` (``client.camera``)."""
        return cls(
            tuple(float(v) for v in camera.wxyz),  # type: ignore[arg-type]
            tuple(float(v) for v in camera.position),  # type: ignore[arg-type]
            float(camera.fov),
            float(camera.aspect),
        )

    def ray(self, screen_uv: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
        """World ray ``(origin, unit direction)`` through normalised screen point ``(u, v)``."""
        u, v = float(screen_uv[0]), float(screen_uv[1])
        t = math.tan(self.fov_rad / 2.0)
        d_cam = np.array([(2.0 * u - 1.0) * t * self.aspect, (2.0 * v - 1.0) * t, 1.0])
        d = quat_to_matrix(self.wxyz) @ d_cam
        return np.asarray(self.position, dtype=np.float64), d / np.linalg.norm(d)

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Normalised screen ``(u, v)`` of ``(N, 3)`` world points, and a mask of those in front."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        r = quat_to_matrix(self.wxyz)
        pc = (p - np.asarray(self.position)) @ r  # == (R^T (p - c))^T
        z = pc[:, 2]
        front = z > 1e-9
        zs = np.where(front, z, 1.0)
        t = math.tan(self.fov_rad / 2.0)
        u = (pc[:, 0] / zs / (t * self.aspect) + 1.0) / 2.0
        v = (pc[:, 1] / zs / t + 1.0) / 2.0
        return np.stack([u, v], axis=1), front


def _ray(origin: Sequence[float] | np.ndarray, direction: Sequence[float] | np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """``(origin, unit direction)`` as float arrays of 3, or None for a ray that is not one: not three
    finite numbers each, or a direction of zero (or overflowing) length. A browser sends these."""
    try:
        o = np.asarray(origin, dtype=np.float64).reshape(3)
        d = np.asarray(direction, dtype=np.float64).reshape(3)
    except (TypeError, ValueError):
        return None
    if not (np.isfinite(o).all() and np.isfinite(d).all()):
        return None
    with np.errstate(over="ignore"):
        n = float(np.linalg.norm(d))
    if not (math.isfinite(n) and n > 0.0):
        return None
    return o, d / n


def ray_floor_point(origin: Sequence[float] | np.ndarray, direction: Sequence[float] | np.ndarray, *, z_m: float = 0.0) -> np.ndarray | None:
    """Map-frame ``(x, y)`` [m] where the ray meets the plane ``z = z_m``, or None if it never does
    (or the ray is not finite, or meets the plane so far away that the point is not finite)."""
    r = _ray(origin, direction)
    if r is None:
        return None
    o, d = r
    if abs(d[2]) < 1e-12:
        return None
    t = (z_m - o[2]) / d[2]
    if t < 0:
        return None
    p = (o + t * d)[:2]
    return p if np.isfinite(p).all() else None


def _floor_cell(grid: GridMap, p: np.ndarray | None) -> tuple[int, int] | None:
    """The cell under grid-frame point ``p`` [m], or None off the map (tested in floating point
    before any cast, so a point 1e300 m away is off the map, not an overflowed integer)."""
    if p is None:
        return None
    g = (np.asarray(p, dtype=np.float64) - np.asarray(grid.origin)) / grid.resolution  # as GridMap.world_to_cell
    if not (np.isfinite(g).all() and 0.0 <= g[0] < grid.width and 0.0 <= g[1] < grid.height):
        return None
    return (min(int(math.floor(g[0])), grid.width - 1), min(int(math.floor(g[1])), grid.height - 1))


def ray_to_cell(
    grid: GridMap,
    origin: Sequence[float],
    direction: Sequence[float],
    *,
    wall_height_m: float = 0.0,
) -> tuple[int, int] | None:
    """The cell a camera ray picks: the first obstacle block it enters, else the floor cell it hits.

    Blocks are the obstacle cells extruded from z = 0 to ``wall_height_m``. Returns None when the
    ray misses the map (points at the sky, or meets the floor off the map) or is not a ray (not
    finite, zero direction). The walk through the blocks is clipped to the map's extent, so it
    visits at most ``width + height + 4`` cells however far away the ray meets the floor (a
    grazing ray, nearly parallel to the floor, meets it kilometres off).
    """
    r = _ray(origin, direction)
    if r is None:
        return None
    o, d = r
    hw = float(wall_height_m)
    h = hw if math.isfinite(hw) and hw > 0.0 else 0.0
    if abs(d[2]) < 1e-12:
        return None
    if d[2] > 0:  # looking up: only a camera below the floor can see it
        return _floor_cell(grid, ray_floor_point(o, d))
    t_floor = -o[2] / d[2]
    if t_floor < 0:
        return None
    t_enter = max(0.0, (h - o[2]) / d[2]) if h > 0 else t_floor
    if h > 0 and t_enter < t_floor:
        a = grid.world_to_grid((o + t_enter * d)[:2]) + 0.5  # cell units, cell (i, j) spans [i, i+1)
        b = grid.world_to_grid((o + t_floor * d)[:2]) + 0.5
        seg = _clip_to_box(a, b, -1.0, -1.0, grid.width + 1.0, grid.height + 1.0)
        if seg is not None:
            for cx, cy in _traverse(seg[0], seg[1], max_steps=grid.width + grid.height + 4):
                if 0 <= cx < grid.width and 0 <= cy < grid.height and grid.occupancy[cy, cx]:
                    return (cx, cy)
    return _floor_cell(grid, (o + t_floor * d)[:2])


def _clip_to_box(a: np.ndarray, b: np.ndarray, x0: float, y0: float, x1: float, y1: float
                 ) -> tuple[np.ndarray, np.ndarray] | None:
    """The part of segment a -> b inside the box ``[x0, x1] x [y0, y1]`` (Liang-Barsky), None if
    it misses the box or is not finite."""
    if not (np.isfinite(a).all() and np.isfinite(b).all()):
        return None
    t0, t1 = 0.0, 1.0
    dx, dy = float(b[0] - a[0]), float(b[1] - a[1])
    for p, q in ((-dx, a[0] - x0), (dx, x1 - a[0]), (-dy, a[1] - y0), (dy, y1 - a[1])):
        if p == 0.0:
            if q < 0.0:
                return None
            continue
        t = q / p
        if p < 0.0:
            if t > t1:
                return None
            t0 = max(t0, t)
        else:
            if t < t0:
                return None
            t1 = min(t1, t)
    d = np.array([dx, dy])
    return a + t0 * d, a + t1 * d


def _traverse(a: np.ndarray, b: np.ndarray, *, max_steps: int):
    """Cells (integer squares) crossed by the segment a -> b, in order (Amanatides-Woo), at most
    ``max_steps + 1`` of them (the caller clips the segment to the map, so that is never short)."""
    x, y = int(math.floor(a[0])), int(math.floor(a[1]))
    x1, y1 = int(math.floor(b[0])), int(math.floor(b[1]))
    dx, dy = b[0] - a[0], b[1] - a[1]
    sx = 1 if dx > 0 else -1
    sy = 1 if dy > 0 else -1
    tdx = abs(1.0 / dx) if dx != 0 else math.inf
    tdy = abs(1.0 / dy) if dy != 0 else math.inf
    tmx = ((x + (sx > 0)) - a[0]) / dx if dx != 0 else math.inf
    tmy = ((y + (sy > 0)) - a[1]) / dy if dy != 0 else math.inf
    n = min(abs(x1 - x) + abs(y1 - y), int(max_steps))
    yield x, y
    for _ in range(n):
        if tmx < tmy:
            x += sx
            tmx += tdx
        else:
            y += sy
            tmy += tdy
        yield x, y


def rect_select_cells(
    grid: GridMap,
    camera: CameraModel,
    screen_min: Sequence[float],
    screen_max: Sequence[float],
    *,
    wall_height_m: float = 0.0,
) -> np.ndarray:
    """``(N, 2)`` cells whose floor centre (or, for an obstacle, top centre) projects inside the
    screen rectangle ``[screen_min, screen_max]`` (normalised 0..1 coordinates)."""
    u0, v0 = (min(float(screen_min[i]), float(screen_max[i])) for i in range(2))
    u1, v1 = (max(float(screen_min[i]), float(screen_max[i])) for i in range(2))
    ys, xs = np.mgrid[0 : grid.height, 0 : grid.width]
    cells = np.stack([xs.ravel(), ys.ravel()], axis=1)
    centres = grid.cell_to_grid_m(cells)
    inside = np.zeros(len(cells), dtype=bool)
    for z in (0.0, float(wall_height_m)) if wall_height_m > 0 else (0.0,):
        pts = np.column_stack([centres, np.full(len(cells), z)])
        uv, front = camera.project(pts)
        hit = front & (uv[:, 0] >= u0) & (uv[:, 0] <= u1) & (uv[:, 1] >= v0) & (uv[:, 1] <= v1)
        if z > 0.0:
            hit &= grid.occupancy.ravel()
        inside |= hit
    return cells[inside].astype(np.int64)


def line_cells(a: Sequence[int], b: Sequence[int]) -> np.ndarray:
    """``(N, 2)`` cells of a Bresenham line from cell a to cell b, both included."""
    x0, y0 = int(a[0]), int(a[1])
    x1, y1 = int(b[0]), int(b[1])
    dx, dy = abs(x1 - x0), -abs(y1 - y0)
    sx = 1 if x0 < x1 else -1
    sy = 1 if y0 < y1 else -1
    err = dx + dy
    out = [(x0, y0)]
    while (x0, y0) != (x1, y1):
        e2 = 2 * err
        if e2 >= dy:
            err += dy
            x0 += sx
        if e2 <= dx:
            err += dx
            y0 += sy
        out.append((x0, y0))
    return np.array(out, dtype=np.int64)


def brush_cells(grid: GridMap, centres: np.ndarray, radius_cells: float) -> np.ndarray:
    """On-map cells within ``radius_cells`` (centre to centre) of any of the ``(N, 2)`` centre
    cells; radius 0 gives the centres themselves."""
    c = np.asarray(centres, dtype=np.int64).reshape(-1, 2)
    r = max(0.0, float(radius_cells))
    ri = int(math.floor(r))
    oy, ox = np.mgrid[-ri : ri + 1, -ri : ri + 1]
    keep = ox**2 + oy**2 <= r * r + 1e-9
    offs = np.stack([ox[keep], oy[keep]], axis=1)
    allc = (c[:, None, :] + offs[None, :, :]).reshape(-1, 2)
    on = (allc[:, 0] >= 0) & (allc[:, 0] < grid.width) & (allc[:, 1] >= 0) & (allc[:, 1] < grid.height)
    allc = allc[on]
    if len(allc) == 0:
        return allc
    return np.unique(allc, axis=0)
