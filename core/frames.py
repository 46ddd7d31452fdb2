"""Grid frame -> map frame: the one place the map origin's yaw is applied to what a user takes out.

Inside spraypath every metre is in the **grid frame**: the map frame rotated by ``-yaw`` about the
map origin (map_server's ``origin: [x, y, yaw]``), where the cells are axis-aligned squares
(:mod:`core.grid`). Every export (the ``plan``/``track``/``spray --out`` JSON, the path CSV, JSON
and ``nav_msgs/Path`` YAML, the bags' ``/plan``, ``/plan_cells``, ``/odom`` and ``/tf``, the studio's
downloads) writes the **map frame**. :class:`MapFrame` owns that transform, for positions
(rotation by the yaw about the origin) and headings (the yaw added, wrapped to ``[-pi, pi)``);
:func:`path_in_map_frame` turns a grid-frame path into the :class:`MapPath` every path exporter
writes. :meth:`GridMap.to_map_frame <core.grid.GridMap.to_map_frame>` and its siblings delegate
here.

With yaw 0 (generated, bundled and most SLAM maps) the grid frame *is* the map frame and the
positions are returned unchanged (a copy).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["MapFrame", "MapPath", "path_in_map_frame", "wrap_angle_rad"]


def wrap_angle_rad(a: Any) -> Any:
    """Angle(s) [rad] wrapped to ``[-pi, pi)``; a float for a scalar, else an array."""
    out = (np.asarray(a, dtype=np.float64) + math.pi) % (2.0 * math.pi) - math.pi
    return float(out) if out.ndim == 0 else out


@dataclass(frozen=True)
class MapFrame:
    """The map frame of one grid: map_server's origin ``(x, y)`` [m] and its yaw [rad].

    A grid-frame point ``p`` is ``o + R(yaw) (p - o)`` in the map frame (``o`` the origin, ``R``
    the rotation about +z); a grid-frame heading ``h`` is ``h + yaw``."""

    origin_x_m: float = 0.0
    """x of the outer corner of cell (0, 0) [m], map frame."""
    origin_y_m: float = 0.0
    """y of the outer corner of cell (0, 0) [m], map frame."""
    yaw_rad: float = 0.0
    """The origin's yaw [rad]: the grid frame's x axis in the map frame."""

    @classmethod
    def of(cls, grid: Any) -> MapFrame:
        """The map frame of a :class:`~core.grid.GridMap` (its ``origin`` and ``yaw_rad``)."""
        return cls(float(grid.origin[0]), float(grid.origin[1]), float(grid.yaw_rad))

    def _turn(self, xy_m: Any, sign: float) -> np.ndarray:
        p = np.asarray(xy_m, dtype=np.float64)
        if self.yaw_rad == 0.0:
            return p.copy()
        c, s = math.cos(self.yaw_rad), sign * math.sin(self.yaw_rad)
        o = np.array([self.origin_x_m, self.origin_y_m])
        d = p - o
        out = np.empty_like(d)
        out[..., 0] = c * d[..., 0] - s * d[..., 1]
        out[..., 1] = s * d[..., 0] + c * d[..., 1]
        return out + o

    def points(self, xy_m: Any) -> np.ndarray:
        """Grid-frame point(s) ``(x, y)`` or ``(..., 2)`` [m] -> map-frame point(s) [m]."""
        return self._turn(xy_m, 1.0)

    def points_to_grid(self, xy_m: Any) -> np.ndarray:
        """Map-frame point(s) [m] -> grid-frame point(s) [m] (the inverse of :meth:`points`)."""
        return self._turn(xy_m, -1.0)

    def headings(self, yaw_rad: Any) -> Any:
        """Grid-frame heading(s) [rad] -> map-frame heading(s), wrapped to ``[-pi, pi)``."""
        return wrap_angle_rad(np.asarray(yaw_rad, dtype=np.float64) + self.yaw_rad)

    def poses(self, poses_m: Any) -> np.ndarray:
        """``(N, 3)`` grid-frame poses ``[x_m, y_m, yaw_rad]`` -> map-frame poses."""
        q = np.asarray(poses_m, dtype=np.float64).reshape(-1, 3)
        if len(q) == 0:
            return q.copy()
        return np.column_stack([self.points(q[:, :2]), np.asarray(self.headings(q[:, 2])).reshape(-1)])

    def to_dict(self, resolution_m: float | None = None) -> dict[str, Any]:
        """The ``frame`` entry of every JSON document: ``{"frame_id": "map", "origin": [x, y, yaw]}``
        and ``resolution_m`` when given."""
        d: dict[str, Any] = {"frame_id": "map", "origin": [self.origin_x_m, self.origin_y_m, self.yaw_rad]}
        if resolution_m is not None:
            d["resolution_m"] = resolution_m
        return d


@dataclass(frozen=True, eq=False)
class MapPath:
    """A path as every exporter writes it: positions and headings in the **map frame**."""

    points_m: np.ndarray
    """``(N, 2)`` positions [m], map frame."""
    yaw_rad: np.ndarray
    """``(N,)`` headings [rad], map frame (given headings wrapped to ``[-pi, pi)``, the direction
    of travel in atan2's ``(-pi, pi]``)."""

    def __len__(self) -> int:
        return len(self.points_m)

    @classmethod
    def of_map_points(cls, points_m: Any) -> MapPath:
        """A path whose ``(N, 2)`` points are already in the map frame (e.g. read back from a plan
        document), each heading the direction of travel (:func:`core.headings.path_yaws_rad`)."""
        from .headings import as_path_points, path_yaws_rad

        q = as_path_points(points_m)
        return cls(points_m=q, yaw_rad=path_yaws_rad(q))

    @classmethod
    def of_map_poses(cls, points_m: Any, yaw_rad: Any) -> MapPath:
        """A path whose ``(N, 2)`` points and ``(N,)`` headings [rad] are already in the map frame
        (e.g. a plan document's ``poses_m``: a rectangle's own heading, turns in place included);
        headings wrapped to ``[-pi, pi)``. ValueError unless there is one finite heading per point."""
        from .headings import as_path_points

        q = as_path_points(points_m)
        h = np.asarray(yaw_rad, dtype=np.float64).reshape(-1)
        if len(h) != len(q):
            raise ValueError(f"yaw_rad must hold one heading per point ({len(q)}), got {len(h)}")
        if not np.all(np.isfinite(h)):
            raise ValueError("yaw_rad must be finite (found NaN or inf)")
        return cls(points_m=q, yaw_rad=np.asarray(wrap_angle_rad(h), np.float64).reshape(-1))


def path_in_map_frame(grid: Any, points_m: Any, *, yaw_rad: Any = None) -> MapPath:
    """A grid-frame path (``(N, 2)`` [m], as planners return it) in the map frame of ``grid``.

    ``yaw_rad``: the robot's heading at each point in the grid frame (e.g. a rectangular robot's
    lattice poses); default the direction of travel (:func:`core.headings.path_yaws_rad`: the
    segment leaving each point, the last repeating the one before). Either way the origin's yaw is
    added, so a heading means the same direction on the ground in both frames."""
    from .headings import as_path_points

    p = as_path_points(points_m)
    f = MapFrame.of(grid)
    q = f.points(p).reshape(-1, 2)
    if yaw_rad is None:
        # The direction of travel of the map-frame points: the grid-frame one plus the yaw, in
        # atan2's range (what the path exports have always written).
        return MapPath.of_map_points(q)
    h = np.asarray(yaw_rad, dtype=np.float64).reshape(-1)
    if len(h) != len(p):
        raise ValueError(f"yaw_rad must hold one heading per point ({len(p)}), got {len(h)}")
    if not np.all(np.isfinite(h)):
        raise ValueError("yaw_rad must be finite (found NaN or inf)")
    return MapPath(points_m=q, yaw_rad=np.asarray(f.headings(h), np.float64).reshape(-1))
