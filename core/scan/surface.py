"""The scanned surface as triangles in the roadway frame: what is sprayed and measured.

A mesh scan is used face by face. A point cloud is first meshed as a **tube** around the roadway
axis (:func:`tube_mesh`): the points are binned by station ``u`` along the axis and by angle
``theta`` about the axis line (``v = 0``, ``z = centre_z``); each bin's vertex lies at the bin's
centre at the median distance of its points from the axis line; neighbouring bins are joined into
triangles (a bin without points leaves a hole, as the scan does). That assumes the section is
star-shaped from the axis line, which a roadway's is (machines standing in it are not meshed
faithfully).

Every face carries its centre, area and unit normal **oriented into the roadway** (towards the
axis line), and is labelled *floor* when that normal points up within 45 deg and its centre is
below ``floor_max_z_m``: the floor is not sprayed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import ScanFormatError

__all__ = ["Surface", "surface_from_mesh", "tube_mesh", "axis_height"]

FLOOR_MAX_Z_M = 0.25
"""Faces with an upward normal below this height [m] are the floor (not sprayed). Ours."""


@dataclass(frozen=True, eq=False)
class Surface:
    """Triangles in the roadway frame (arrays read-only)."""

    vertices: np.ndarray
    """``(V, 3)`` [m]."""
    faces: np.ndarray
    """``(F, 3)`` vertex indices (degenerate faces removed)."""
    centres: np.ndarray
    """``(F, 3)`` face centres [m]."""
    normals: np.ndarray
    """``(F, 3)`` unit normals into the roadway."""
    areas: np.ndarray
    """``(F,)`` [m^2]."""
    floor: np.ndarray
    """``(F,)`` bool: floor faces (not sprayed)."""
    centre_z_m: float
    """Height of the axis line the normals face [m]."""
    source: str
    """``"mesh"`` or ``"tube"`` (meshed from points)."""
    face_index: np.ndarray
    """``(F,)`` index of each face in the scan's own face list (-1 for a tube)."""

    @property
    def n_faces(self) -> int:
        return int(len(self.faces))

    def mesh(self):
        """The surface as a ``trimesh.Trimesh`` (not processed: faces keep their order)."""
        import trimesh

        return trimesh.Trimesh(vertices=self.vertices, faces=self.faces, process=False, validate=False)


def axis_height(vertices: np.ndarray) -> float:
    """Half the roadway's height (the 98th percentile of the heights above the floor) [m]."""
    z = np.asarray(vertices, np.float64)[:, 2]
    return 0.5 * float(np.percentile(z, 98.0))


def surface_from_mesh(vertices: np.ndarray, faces: np.ndarray, *, centre_z_m: float | None = None, source: str = "mesh",
                      face_index: np.ndarray | None = None) -> Surface:
    """The :class:`Surface` of roadway-frame ``vertices`` and ``faces`` (see the module docstring)."""
    v = np.array(vertices, dtype=np.float64, copy=True).reshape(-1, 3)  # ours: read-only below
    f = np.asarray(faces, np.int64).reshape(-1, 3)
    idx = np.arange(len(f)) if face_index is None else np.asarray(face_index, np.int64)
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    cr = np.cross(b - a, c - a)
    dbl = np.linalg.norm(cr, axis=1)
    keep = dbl > 1e-12
    if not keep.any():
        raise ScanFormatError("the scan has no face of non-zero area")
    f, cr, dbl, idx = f[keep], cr[keep], dbl[keep], idx[keep]
    cen = (a[keep] + b[keep] + c[keep]) / 3.0
    n = cr / dbl[:, None]
    zc = axis_height(v) if centre_z_m is None else float(centre_z_m)
    radial = cen.copy()
    radial[:, 0] = 0.0
    radial[:, 2] -= zc
    flip = (n * radial).sum(axis=1) > 0
    n[flip] *= -1.0
    floor = (n[:, 2] > math.cos(math.radians(45.0))) & (cen[:, 2] < FLOOR_MAX_Z_M)
    f = np.ascontiguousarray(f)
    area = 0.5 * dbl
    for arr in (v, f, cen, n, area, floor, idx):
        arr.setflags(write=False)
    return Surface(vertices=v, faces=f, centres=cen, normals=n, areas=area, floor=floor,
                   centre_z_m=zc, source=source, face_index=idx)


def tube_mesh(points: np.ndarray, *, station_m: float = 0.1, angle_step_m: float = 0.1,
              centre_z_m: float | None = None, max_bins: int = 20_000_000) -> Surface:
    """The tube mesh of roadway-frame ``points`` (see the module docstring): bins ``station_m``
    long and, at the median radius, about ``angle_step_m`` wide."""
    p = np.asarray(points, np.float64).reshape(-1, 3)
    zc = axis_height(p) if centre_z_m is None else float(centre_z_m)
    dv, dz = p[:, 1], p[:, 2] - zc
    rho = np.hypot(dv, dz)
    theta = np.arctan2(dz, dv)
    r_typ = float(np.median(rho))
    n_t = max(8, int(math.ceil(2 * math.pi * r_typ / angle_step_m)))
    u0 = float(p[:, 0].min())
    n_s = int(math.floor((float(p[:, 0].max()) - u0) / station_m)) + 1
    if n_s * n_t > max_bins:
        raise ScanFormatError(f"the tube of {n_s} x {n_t} bins is more than {max_bins:,}: use a coarser step")
    si = np.clip(((p[:, 0] - u0) / station_m).astype(np.int64), 0, n_s - 1)
    ti = np.clip(((theta + math.pi) / (2 * math.pi) * n_t).astype(np.int64), 0, n_t - 1)
    key = si * n_t + ti
    order = np.lexsort((rho, key))
    ks, rs = key[order], rho[order]
    starts = np.concatenate([[0], np.nonzero(np.diff(ks))[0] + 1])
    ends = np.concatenate([starts[1:], [len(ks)]])
    mids = (starts + ends - 1) // 2
    med = np.where((ends - starts) % 2 == 1, rs[mids], 0.5 * (rs[mids] + rs[np.minimum(mids + 1, ends - 1)]))
    bins = ks[starts]
    vid = np.full(n_s * n_t, -1, np.int64)
    vid[bins] = np.arange(len(bins))
    bs, bt = np.divmod(bins, n_t)
    th = (bt + 0.5) / n_t * 2 * math.pi - math.pi
    verts = np.column_stack([u0 + (bs + 0.5) * station_m, med * np.cos(th), zc + med * np.sin(th)])
    grid = vid.reshape(n_s, n_t)
    a = grid[:-1, :]
    b = grid[1:, :]
    c = np.roll(grid, -1, axis=1)[1:, :]
    d = np.roll(grid, -1, axis=1)[:-1, :]
    tris = []
    for t1, t2, t3 in ((a, b, c), (a, c, d)):
        ok = (t1 >= 0) & (t2 >= 0) & (t3 >= 0)
        tris.append(np.column_stack([t1[ok], t2[ok], t3[ok]]))
    faces = np.vstack(tris)
    if len(faces) == 0:
        raise ScanFormatError("the point cloud is too sparse to mesh: no neighbouring bins both hold points")
    s = surface_from_mesh(verts, faces, centre_z_m=zc, source="tube")
    object.__setattr__(s, "face_index", np.full(s.n_faces, -1, np.int64))
    s.face_index.setflags(write=False)
    return s
