"""The roadway frame of a scan: the floor plane and the roadway axis.

* **Floor** (:func:`find_floor`): RANSAC over planes through three random points (an explicit
  seed) whose normal is within ``up_tolerance_deg`` of the file's up axis; of the planes that hold
  at least ``dominant_fraction`` of the best plane's inliers, the **lowest** is the floor (a flat
  roof or a bench holds many points too, but lies higher). The plane is refined by least squares
  (SVD) over its inliers, twice.
* **Axis** (:func:`roadway_frame`): the first principal direction (PCA) of the floor inliers,
  levelled. A roadway is long and narrow, so its floor's long direction is its course.

The **roadway frame** is right-handed and metric: ``x`` (``u``) along the axis from the floor's
first point, ``y`` (``v``) across it, 0 at the middle of the floor's width (its 2nd-98th
percentile), ``z`` up from the floor plane. It is the map frame of the grid made from the scan
(:mod:`core.scan.occupancy`), and the frame every 3-D figure of :mod:`core.scan` is in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import ScanFormatError

__all__ = ["Plane", "RoadwayFrame", "find_floor", "roadway_frame"]


@dataclass(frozen=True)
class Plane:
    """A plane ``normal . p = offset`` with a unit normal."""

    normal: tuple[float, float, float]
    offset: float
    inliers: int
    """Points within the threshold, of the points it was fitted to."""


@dataclass(frozen=True)
class RoadwayFrame:
    """The rigid transform from the scan's frame (metres, z up) to the roadway frame."""

    rotation: np.ndarray
    """``(3, 3)`` proper rotation (read-only)."""
    translation: np.ndarray
    """``(3,)`` [m] (read-only): ``p_road = rotation @ p_scan + translation``."""
    floor: Plane
    """The floor plane in the scan's frame."""
    floor_width_m: float
    """The floor's width across the axis (2nd-98th percentile of its inliers) [m]."""
    floor_length_m: float
    """The floor's length along the axis (its inliers' extent) [m]."""

    def apply(self, points: np.ndarray) -> np.ndarray:
        """``(N, 3)`` scan-frame points in the roadway frame."""
        return np.asarray(points, np.float64) @ self.rotation.T + self.translation

    def apply_vectors(self, vectors: np.ndarray) -> np.ndarray:
        """``(N, 3)`` directions (normals) in the roadway frame."""
        return np.asarray(vectors, np.float64) @ self.rotation.T

    @property
    def matrix(self) -> np.ndarray:
        """``(4, 4)`` homogeneous scan-to-roadway transform."""
        m = np.eye(4)
        m[:3, :3] = self.rotation
        m[:3, 3] = self.translation
        return m

    def to_dict(self) -> dict:
        """JSON-ready: the 4x4 transform (row-major), the floor plane and the floor's size."""
        return {"scan_to_map": np.round(self.matrix, 9).tolist(),
                "floor": {"normal": list(self.floor.normal), "offset_m": self.floor.offset, "inliers": self.floor.inliers},
                "floor_width_m": self.floor_width_m, "floor_length_m": self.floor_length_m}


def _fit_plane(p: np.ndarray) -> tuple[np.ndarray, float]:
    c = p.mean(axis=0)
    _, _, vt = np.linalg.svd(p - c, full_matrices=False)
    n = vt[-1]
    if n[2] < 0:
        n = -n
    return n, float(n @ c)


def find_floor(points: np.ndarray, *, seed: int = 0, threshold_m: float = 0.03, up_tolerance_deg: float = 30.0,
               iterations: int = 600, sample: int = 20000, dominant_fraction: float = 0.5) -> Plane:
    """The floor plane of ``points`` ``(N, 3)`` [m, z up] (see the module docstring).

    ``threshold_m`` is the inlier distance [m]; ``iterations`` the RANSAC draws; ``sample`` the
    points (drawn with ``seed``) the candidates are scored on. :class:`ScanFormatError` when no
    plane near horizontal holds enough points."""
    pts = np.asarray(points, np.float64).reshape(-1, 3)
    if len(pts) < 3:
        raise ScanFormatError("the scan has fewer than 3 points: no floor plane")
    rng = np.random.default_rng(seed)
    sub = pts[rng.choice(len(pts), size=min(sample, len(pts)), replace=False)] if len(pts) > sample else pts
    tri = sub[rng.integers(0, len(sub), size=(iterations, 3))]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norm = np.linalg.norm(n, axis=1)
    ok = norm > 1e-9
    n = n[ok] / norm[ok, None]
    n *= np.where(n[:, 2] < 0, -1.0, 1.0)[:, None]
    tri0 = tri[ok, 0]
    up_ok = n[:, 2] >= math.cos(math.radians(up_tolerance_deg))
    n, tri0 = n[up_ok], tri0[up_ok]
    if len(n) == 0:
        raise ScanFormatError(f"no plane within {up_tolerance_deg:g} deg of horizontal in the scan: is --up right?")
    d = (n * tri0).sum(axis=1)
    counts = np.zeros(len(n), np.int64)
    for i in range(0, len(n), 64):
        dist = np.abs(sub @ n[i:i + 64].T - d[i:i + 64])
        counts[i:i + 64] = (dist < threshold_m).sum(axis=0)
    best = int(counts.max())
    if best < max(3, int(0.02 * len(sub))):
        raise ScanFormatError(f"no floor: the best horizontal plane holds {best} of {len(sub)} sampled points")
    cand = np.nonzero(counts >= dominant_fraction * best)[0]
    k = int(cand[np.argmin(d[cand])])
    normal, offset = n[k], float(d[k])
    for _ in range(2):  # refine on every point
        inl = np.abs(pts @ normal - offset) < threshold_m
        if inl.sum() < 3:
            break
        normal, offset = _fit_plane(pts[inl])
    inliers = int((np.abs(pts @ normal - offset) < threshold_m).sum())
    return Plane(normal=(float(normal[0]), float(normal[1]), float(normal[2])), offset=offset, inliers=inliers)


def _rotation_to_z(n: np.ndarray) -> np.ndarray:
    """The rotation turning unit ``n`` to +z about the axis ``n x z`` (identity when parallel)."""
    z = np.array([0.0, 0.0, 1.0])
    v = np.cross(n, z)
    s, c = float(np.linalg.norm(v)), float(n @ z)
    if s < 1e-12:
        return np.eye(3)
    k = v / s
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + s * kx + (1 - c) * (kx @ kx)


def roadway_frame(points: np.ndarray, *, seed: int = 0, threshold_m: float = 0.03, up_tolerance_deg: float = 30.0) -> RoadwayFrame:
    """The roadway frame of ``points`` ``(N, 3)`` (see the module docstring); the floor by
    :func:`find_floor` with ``seed``."""
    pts = np.asarray(points, np.float64).reshape(-1, 3)
    floor = find_floor(pts, seed=seed, threshold_m=threshold_m, up_tolerance_deg=up_tolerance_deg)
    n = np.array(floor.normal)
    r1 = _rotation_to_z(n)
    inl = pts[np.abs(pts @ n - floor.offset) < threshold_m] @ r1.T
    xy = inl[:, :2] - inl[:, :2].mean(axis=0)
    w, vec = np.linalg.eigh(np.cov(xy.T))
    a = vec[:, int(np.argmax(w))]
    if a[0] < 0 or (abs(a[0]) < 1e-12 and a[1] < 0):
        a = -a  # the axis points along +x of the scan where it can
    phi = math.atan2(a[1], a[0])
    c, s = math.cos(-phi), math.sin(-phi)
    r2 = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    rot = r2 @ r1
    road = inl @ r2.T
    u0 = float(road[:, 0].min())
    v_lo, v_hi = np.percentile(road[:, 1], [2.0, 98.0])
    t = np.array([-u0, -0.5 * float(v_lo + v_hi), -floor.offset])
    rot.setflags(write=False)
    t.setflags(write=False)
    return RoadwayFrame(rotation=rot, translation=t, floor=floor, floor_width_m=float(v_hi - v_lo),
                        floor_length_m=float(road[:, 0].max() - u0))
