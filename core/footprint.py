"""The robot's footprint as a convex polygon in its body frame, and the one check of such a polygon.

**Body frame** (metres): the origin is the **rotation centre** (the point the robot turns about,
the midpoint of a differential drive's axle), +x points along the heading, +y to the left. A pose
``(x, y, yaw)`` puts the rotation centre at ``(x, y)`` and turns the body frame by ``yaw``
(counter-clockwise from the frame's +x axis). Everything that checks a footprint against the map
(:mod:`core.clearance.polygon`) and every heading-aware planner (:mod:`core.planners.lattice`)
reads a :class:`Footprint`.

The default footprint of a shotcrete carrier is a rectangle ``length_m`` x ``width_m``
(:meth:`Footprint.rectangle`) whose rotation centre sits ``offset_m`` ahead of the body centre
along the heading (negative: behind it, as for a carrier whose boom reaches out ahead of its axle).

Two discs describe the polygon for the checks that need a disc:

* the **circumscribed** radius (the farthest vertex from the rotation centre) bounds what turning in
  place sweeps: the disc of that radius about the rotation centre holds the polygon at every heading;
* the **inscribed** radius (the nearest edge from the rotation centre) is the largest disc about the
  rotation centre inside the polygon: a pose whose rotation centre is closer than that to an
  obstacle collides at every heading.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["Footprint", "check_convex_polygon"]


def check_convex_polygon(vertices_m: Any, *, name: str = "footprint polygon") -> np.ndarray:
    """``vertices_m`` as a read-only ``(n, 2)`` float64 array of a convex polygon in the body frame,
    counter-clockwise, that holds the rotation centre (the origin) strictly inside; ValueError with
    one line naming what is wrong otherwise (too few vertices, not finite, zero area, repeated
    vertices, non-convex or self-intersecting, rotation centre outside). A clockwise polygon is
    returned reversed; collinear vertices are allowed (a corner of 180 degrees)."""
    try:
        v = np.array(vertices_m, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a list of (x, y) vertices [m], got {vertices_m!r}") from None
    if v.ndim != 2 or v.shape[1] != 2 or len(v) < 3:
        raise ValueError(f"{name} must be 3 or more (x, y) vertices [m], got shape {v.shape}")
    if not np.all(np.isfinite(v)):
        raise ValueError(f"{name} vertices must be finite numbers [m]")
    e = np.roll(v, -1, axis=0) - v
    if np.any(np.hypot(e[:, 0], e[:, 1]) <= 0.0):
        raise ValueError(f"{name} repeats a vertex (two consecutive vertices coincide)")
    area2 = float(np.sum(v[:, 0] * np.roll(v[:, 1], -1) - np.roll(v[:, 0], -1) * v[:, 1]))
    scale = float(np.max(np.abs(v)))
    if abs(area2) <= 1e-12 * max(scale * scale, 1e-300):
        d = v - v[0]
        spread = np.abs(d[:, 0, None] * d[None, :, 1] - d[:, 1, None] * d[None, :, 0]).max()
        if spread > 1e-12 * max(scale * scale, 1e-300):  # not all on one line: the edges cross
            raise ValueError(f"{name} must be convex and not self-intersecting")
        raise ValueError(f"{name} has zero area")
    if area2 < 0.0:
        v = v[::-1].copy()
        e = np.roll(v, -1, axis=0) - v
    turn = e[:, 0] * np.roll(e[:, 1], -1) - e[:, 1] * np.roll(e[:, 0], -1)  # cross of consecutive edges
    tol = 1e-12 * max(scale * scale, 1e-300)
    ang = np.arctan2(turn, np.sum(e * np.roll(e, -1, axis=0), axis=1))  # exterior angle at each vertex
    if np.any(turn < -tol) or abs(float(np.sum(ang)) - 2.0 * math.pi) > 1e-6:
        raise ValueError(f"{name} must be convex and not self-intersecting")
    inside = e[:, 0] * (0.0 - v[:, 1]) - e[:, 1] * (0.0 - v[:, 0])  # origin left of every edge
    if np.any(inside <= tol):
        raise ValueError(f"{name} must hold the rotation centre (the body frame's origin) strictly inside")
    v.setflags(write=False)
    return v


@dataclass(frozen=True, eq=False)
class Footprint:
    """A convex footprint polygon in the body frame [m] (see the module doc for the frame)."""

    vertices_m: np.ndarray
    """``(n, 2)`` vertices [m], body frame, counter-clockwise (validated by :func:`check_convex_polygon`)."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "vertices_m", check_convex_polygon(self.vertices_m))

    @classmethod
    def rectangle(cls, length_m: float, width_m: float, offset_m: float = 0.0) -> Footprint:
        """The ``length_m`` x ``width_m`` rectangle (length along the heading) whose rotation centre
        sits ``offset_m`` ahead of the body centre (negative: behind)."""
        for nm, val in (("length_m", length_m), ("width_m", width_m)):
            if not isinstance(val, (int, float)) or isinstance(val, bool) or not math.isfinite(val) or val <= 0:
                raise ValueError(f"footprint {nm} must be a finite number > 0 [m], got {val!r}")
        if not isinstance(offset_m, (int, float)) or isinstance(offset_m, bool) or not math.isfinite(offset_m):
            raise ValueError(f"footprint offset_m must be a finite number [m], got {offset_m!r}")
        if abs(offset_m) >= 0.5 * length_m:
            raise ValueError(f"footprint offset_m {offset_m:g} m puts the rotation centre outside the body "
                             f"(|offset_m| must be < length_m / 2 = {0.5 * length_m:g} m)")
        back, front = -offset_m - 0.5 * length_m, -offset_m + 0.5 * length_m
        hw = 0.5 * width_m
        return cls(np.array([[back, -hw], [front, -hw], [front, hw], [back, hw]], dtype=np.float64))

    @property
    def circumscribed_radius_m(self) -> float:
        """Distance [m] from the rotation centre to the farthest vertex: the radius of the disc that
        turning in place sweeps."""
        return float(np.max(np.hypot(self.vertices_m[:, 0], self.vertices_m[:, 1])))

    @property
    def inscribed_radius_m(self) -> float:
        """Distance [m] from the rotation centre to the nearest edge: the largest disc about the
        rotation centre inside the polygon."""
        v = self.vertices_m
        e = np.roll(v, -1, axis=0) - v
        cross = e[:, 0] * (-v[:, 1]) - e[:, 1] * (-v[:, 0])
        return float(np.min(cross / np.hypot(e[:, 0], e[:, 1])))

    @property
    def area_m2(self) -> float:
        """Area [m^2] of the polygon."""
        v = self.vertices_m
        return 0.5 * float(np.sum(v[:, 0] * np.roll(v[:, 1], -1) - np.roll(v[:, 0], -1) * v[:, 1]))

    def posed(self, x_m: float, y_m: float, yaw_rad: float) -> np.ndarray:
        """``(n, 2)`` the vertices [m] with the rotation centre at ``(x_m, y_m)`` and the heading ``yaw_rad``."""
        c, s = math.cos(yaw_rad), math.sin(yaw_rad)
        v = self.vertices_m
        return np.stack([x_m + c * v[:, 0] - s * v[:, 1], y_m + s * v[:, 0] + c * v[:, 1]], axis=1)

    def scaled(self, factor: float) -> np.ndarray:
        """``(n, 2)`` the vertices times ``factor`` (``1 / resolution``: in cells), contiguous float64."""
        return np.ascontiguousarray(self.vertices_m * float(factor))

    def key(self, resolution_m: float) -> tuple[float, ...]:
        """A hashable key of the polygon in cells at ``resolution_m`` (for caching per map scale)."""
        keys = self.__dict__.setdefault("_keys", {})
        k = keys.get(resolution_m)
        if k is None:
            k = keys[resolution_m] = tuple(float(round(c, 12)) for c in (self.vertices_m / float(resolution_m)).ravel())
        return k

    def describe(self) -> dict[str, Any]:
        """Plain-JSON summary: vertices [m], circumscribed and inscribed radius [m]."""
        return {"vertices_m": self.vertices_m.tolist(), "circumscribed_radius_m": self.circumscribed_radius_m,
                "inscribed_radius_m": self.inscribed_radius_m}
