"""Camera framing: the mapped (known) region of a map, the default wall and marker sizes read from
it, and the camera pose that frames it in the part of the window the control panel leaves free
(viser cameras follow the OpenCV convention: x right, y down, z forward).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from spraypath.core.grid import GridMap

__all__ = ["known_box_m", "auto_wall_height_m", "marker_size_m", "camera_pose_for", "frame_camera"]


def known_box_m(grid: GridMap) -> tuple[float, float, float, float]:
    """``(x0, y0, x1, y1)`` [m, grid frame] of the mapped (known: free or obstacle) region, padded
    by 5% of its size (at least 2 cells) and clipped to the map; the whole map when nothing is
    unknown (or nothing is known)."""
    ox, oy = grid.origin
    wm, hm = grid.size_m
    whole = (ox, oy, ox + wm, oy + hm)
    if not grid.has_unknown:
        return whole
    known = ~grid.unknown
    cols, rows = np.nonzero(known.any(axis=0))[0], np.nonzero(known.any(axis=1))[0]
    if len(cols) == 0:
        return whole
    r = grid.resolution
    x0, x1 = ox + cols[0] * r, ox + (cols[-1] + 1) * r
    y0, y1 = oy + rows[0] * r, oy + (rows[-1] + 1) * r
    pad = max(2 * r, 0.05 * max(x1 - x0, y1 - y0))
    return (max(ox, x0 - pad), max(oy, y0 - pad), min(ox + wm, x1 + pad), min(oy + hm, y1 + pad))


def _view_size_m(grid: GridMap) -> tuple[float, float]:
    x0, y0, x1, y1 = known_box_m(grid)
    return (x1 - x0, y1 - y0)


def auto_wall_height_m(grid: GridMap) -> float:
    """Default block height [m]: a cut-away view, 7% of the short side of the mapped region, between
    2 cells and 3 m (a roadway is about 3 m high), low enough to see into the roadways from above."""
    wm, hm = _view_size_m(grid)
    return float(np.clip(0.07 * min(wm, hm), 2.0 * grid.resolution, 3.0))


def marker_size_m(grid: GridMap) -> float:
    """Scale of the start/goal markers [m]: readable from a view of the mapped region, at least
    0.6 cell."""
    return float(max(0.6 * grid.resolution, 0.012 * max(_view_size_m(grid))))


def _look_rotation(pos: np.ndarray, look: np.ndarray) -> np.ndarray:
    """OpenCV camera-to-world rotation (x right, y down, z forward) looking from pos at look, +z up."""
    fwd = look - pos
    fwd = fwd / np.linalg.norm(fwd)
    right = np.cross(fwd, [0.0, 0.0, 1.0])
    if np.linalg.norm(right) < 1e-9:
        right = np.array([1.0, 0.0, 0.0])
    right = right / np.linalg.norm(right)
    down = np.cross(fwd, right)
    return np.column_stack([right, down, fwd])


def _project(pos: np.ndarray, rot: np.ndarray, pts: np.ndarray, tan_v: float, aspect: float) -> np.ndarray:
    pc = (pts - pos) @ rot
    z = np.maximum(pc[:, 2], 1e-9)
    return np.column_stack([(pc[:, 0] / z / (tan_v * aspect) + 1) / 2, (pc[:, 1] / z / tan_v + 1) / 2])


def camera_pose_for(
    grid: GridMap, view: str = "oblique", *, fov_rad: float = 1.309, aspect: float = 1.6, panel_fraction: float = 0.27,
    height_m: float | None = None, azimuth_deg: float = 25.0, elevation_deg: float = 50.0,
) -> tuple[np.ndarray, np.ndarray]:
    """``(position, look_at)`` framing the mapped region (:func:`known_box_m`: the whole map unless
    it has unknown space; floor corners and wall tops) in the part of the window the control panel
    (``panel_fraction`` of the width, on the right) leaves free: ``"oblique"`` from the south (-y;
    ``azimuth_deg`` turns the camera towards the west/-x), ``elevation_deg`` up, or ``"top"``."""
    bx0, by0, bx1, by1 = known_box_m(grid)
    wm, hm = bx1 - bx0, by1 - by0
    ox, oy = bx0, by0
    h = auto_wall_height_m(grid) if height_m is None else float(height_m)
    xs, ys = [ox, ox + wm], [oy, oy + hm]
    pts = np.array([[x, y, z] for x in xs for y in ys for z in (0.0, h)])
    u0, u1 = 0.03, max(0.3, 1.0 - panel_fraction - 0.02)
    v0, v1 = 0.07, 0.95
    tan_v = math.tan(fov_rad / 2)
    if view == "top":
        direction = np.array([0.0, -1e-3, 1.0])
    else:
        elev, az = math.radians(elevation_deg), math.radians(azimuth_deg)
        direction = np.array([-math.cos(elev) * math.sin(az), -math.cos(elev) * math.cos(az), math.sin(elev)])
    direction = direction / np.linalg.norm(direction)
    look = np.array([ox + wm / 2, oy + hm / 2, 0.0])
    extent = max(wm, hm, 1e-3)
    d = extent
    for _ in range(6):
        lo, hi = 1e-3 * extent, 1e3 * extent
        for _ in range(40):  # smallest distance at which the projected box fits the free region
            mid = math.sqrt(lo * hi)
            pos = look + mid * direction
            uv = _project(pos, _look_rotation(pos, look), pts, tan_v, aspect)
            fits = (uv[:, 0].max() - uv[:, 0].min() <= u1 - u0) and (uv[:, 1].max() - uv[:, 1].min() <= v1 - v0)
            lo, hi = (lo, mid) if fits else (mid, hi)
        d = hi
        pos = look + d * direction
        rot = _look_rotation(pos, look)
        uv = _project(pos, rot, pts, tan_v, aspect)
        du = (u0 + u1) / 2 - (uv[:, 0].min() + uv[:, 0].max()) / 2
        dv = (v0 + v1) / 2 - (uv[:, 1].min() + uv[:, 1].max()) / 2
        dist = float(np.linalg.norm(pos - look))
        # move the look-at point so the box centre lands on the region centre (right: -du, down: -dv)
        shift = -(du * 2 * tan_v * aspect) * dist * rot[:, 0] - (dv * 2 * tan_v) * dist * rot[:, 1]
        shift[2] = 0.0
        look = look + shift
    pos = look + d * direction
    return pos, look


def frame_camera(camera: Any, grid: GridMap, view: str = "oblique", *, height_m: float | None = None, **pose: Any) -> None:
    """Point a ``viser.CameraHandle`` (or ``server.initial_camera``) at the whole map."""
    try:
        aspect = float(getattr(camera, "aspect", 1.6) or 1.6)
    except (TypeError, ValueError, ZeroDivisionError):
        aspect = 1.6
    pos, look = camera_pose_for(grid, view, aspect=aspect, height_m=height_m, **pose)
    if hasattr(type(camera), "up_direction"):
        camera.up_direction = (0.0, 0.0, 1.0)
    elif hasattr(type(camera), "up"):
        camera.up = (0.0, 0.0, 1.0)
    camera.position = tuple(pos)
    camera.look_at = tuple(look)
    try:
        camera.far = float(max(1000.0, 10 * max(grid.size_m)))
        camera.near = float(max(0.01, 0.002 * min(_view_size_m(grid))))
    except (AttributeError, TypeError, ValueError):
        pass
