"""Headings along a path of map-frame points [m], and the one check of such a point array.

Below every module that writes a path with orientations: the exporters (:mod:`core.export`, CSV,
JSON, ``nav_msgs/Path`` YAML) and the ROS 2 bag writer (:mod:`core.io.rosbag`), so neither has to
import the other. :mod:`core.export` re-exports :func:`path_yaws_rad`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["as_path_points", "path_yaws_rad"]


def as_path_points(points_m: Any) -> np.ndarray:
    """``points_m`` as an ``(N, 2)`` float64 array of finite map-frame metres (``(0, 2)`` when
    empty); ValueError naming the shape or the non-finite values otherwise."""
    p = np.asarray(points_m, dtype=np.float64)
    if p.size == 0:
        return np.zeros((0, 2))
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"path points must be an (N, 2) array of map-frame metres, got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError("path points must be finite (found NaN or inf)")
    return p


def path_yaws_rad(points_m: Any) -> np.ndarray:
    """Heading [rad] at each point of an ``(N, 2)`` polyline: the direction of the segment that
    leaves it; the last point repeats the previous heading. Repeated points inherit the heading
    of the previous point (0 for a path that never moves)."""
    p = as_path_points(points_m)
    n = len(p)
    yaw = np.zeros(n)
    if n < 2:
        return yaw
    d = np.diff(p, axis=0)
    moving = np.hypot(d[:, 0], d[:, 1]) > 0
    seg = np.arctan2(d[:, 1], d[:, 0])
    last = 0.0
    if moving.any():
        last = float(seg[np.argmax(moving)])  # a path that starts with a repeat takes the first real heading
    for i in range(n - 1):
        if moving[i]:
            last = float(seg[i])
        yaw[i] = last
    yaw[-1] = last
    return yaw
