"""What a viewer needs to draw a scanned surface, computed on the whole surface.

* :func:`face_quality` and :func:`shotcrete_depth_m`: per face of the
  :class:`~core.scan.surface.Surface`, the spray quality (:mod:`core.scan.coverage`) and the
  shotcrete thickness (over-break + layer, normal to the design profile, :mod:`core.scan.thickness`);
* :func:`decimate`: a drawing mesh of at most ``max_faces`` triangles by **vertex clustering**:
  vertices are snapped to cubes of side ``cell_m`` (the smallest side, grown by 1.25x steps from
  ``sqrt(2 * area / max_faces)``, that leaves at most ``max_faces`` triangles), each cube's vertices
  merge into their mean, triangles left with fewer than three cubes drop out and triangles on the
  same three cubes merge. Every surface face maps to the drawn triangle it became (``owner``); a
  face that collapsed maps to the drawn triangle whose centroid is nearest its centre, so every
  face's area counts towards the colour of the triangle drawn where it is. The winding of every face is made to
  agree with the surface's normal (into the roadway), so a renderer that culls back faces shows
  the inside of the roadway from outside it (the near rib and the roof seen from above are culled);
* :func:`class_per_drawn`: the class (of any per-face labelling) each drawn triangle shows: the
  class that covers the most area among the faces merged into it.

Figures (areas, volumes, coverage) are never taken from the drawing mesh: :func:`class_areas`
sums them on the whole surface.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .surface import Surface
from .thickness import Thickness

__all__ = ["DrawMesh", "decimate", "class_per_drawn", "class_areas", "face_quality", "shotcrete_depth_m", "FLOOR"]

FLOOR = -1
"""The class of a floor face in :func:`face_quality` (not sprayed)."""


@dataclass(frozen=True, eq=False)
class DrawMesh:
    """A triangle mesh to draw and the map from the surface's faces to its triangles."""

    vertices: np.ndarray
    """``(V, 3)`` float32 [m] (roadway frame)."""
    faces: np.ndarray
    """``(D, 3)`` int64, wound so that their normal points into the roadway."""
    owner: np.ndarray
    """``(F,)`` int64: the drawn triangle each surface face became (a collapsed face: the nearest one)."""
    cell_m: float
    """Cube side of the clustering [m]; 0 when the surface was small enough to draw as it is."""

    @property
    def n_faces(self) -> int:
        return int(len(self.faces))


def _inward(surface: Surface) -> np.ndarray:
    """The surface's faces wound so that ``(b - a) x (c - a)`` points along its normal."""
    v, f = surface.vertices, surface.faces
    cr = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    flip = (cr * surface.normals).sum(axis=1) < 0
    out = f.copy()
    out[flip] = f[flip][:, [0, 2, 1]]
    return out


def _cluster(v: np.ndarray, f: np.ndarray, cell: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vertex clustering at ``cell``: (cluster vertices, drawn faces, owner per face)."""
    q = np.floor((v - v.min(axis=0)) / cell).astype(np.int64)
    span = q.max(axis=0) + 1
    key = (q[:, 0] * span[1] + q[:, 1]) * span[2] + q[:, 2]
    uk, inv = np.unique(key, return_inverse=True)
    n = len(uk)
    cnt = np.bincount(inv, minlength=n).astype(np.float64)
    pos = np.column_stack([np.bincount(inv, weights=v[:, k], minlength=n) for k in range(3)]) / cnt[:, None]
    g = inv[f]
    ok = (g[:, 0] != g[:, 1]) & (g[:, 1] != g[:, 2]) & (g[:, 0] != g[:, 2])
    owner = np.full(len(f), -1, np.int64)
    if not ok.any():
        return pos, np.zeros((0, 3), np.int64), owner
    gk = g[ok]
    r = np.argmin(gk, axis=1)  # rotate each triangle to start at its smallest cluster: keeps the winding
    idx = (r[:, None] + np.arange(3)[None, :]) % 3
    gk = np.take_along_axis(gk, idx, axis=1)
    tri, tinv = np.unique(gk, axis=0, return_inverse=True)
    owner[np.nonzero(ok)[0]] = tinv.reshape(-1)
    used = np.unique(tri)
    remap = np.full(n, -1, np.int64)
    remap[used] = np.arange(len(used))
    return pos[used], remap[tri], owner


def decimate(surface: Surface, *, max_faces: int = 60_000) -> DrawMesh:
    """The drawing mesh of ``surface`` with at most ``max_faces`` triangles (see the module
    docstring); the surface itself, rewound, when it has no more than that."""
    if max_faces < 1:
        raise ValueError(f"max_faces must be >= 1, got {max_faces}")
    f = _inward(surface)
    v = surface.vertices
    if len(f) <= max_faces:
        return DrawMesh(vertices=v.astype(np.float32), faces=f, owner=np.arange(len(f), dtype=np.int64), cell_m=0.0)
    cell = math.sqrt(2.0 * float(surface.areas.sum()) / max_faces)
    for _ in range(60):
        pos, tri, owner = _cluster(v, f, cell)
        if 0 < len(tri) <= max_faces:
            from scipy.spatial import cKDTree

            lost = owner < 0
            if lost.any():
                _, near = cKDTree(pos[tri].mean(axis=1)).query(surface.centres[lost])
                owner[lost] = near
            return DrawMesh(vertices=pos.astype(np.float32), faces=tri, owner=owner, cell_m=float(cell))
        cell *= 1.25
    raise ValueError(f"cannot cluster the surface into {max_faces:,} triangles")  # 1.25^60 x the first guess: unreachable


def class_per_drawn(classes: np.ndarray, weights: np.ndarray, owner: np.ndarray, n_drawn: int, *,
                    n_classes: int, offset: int = 0) -> np.ndarray:
    """``(n_drawn,)`` int64: for each drawn triangle, the class (``classes`` per surface face,
    values ``offset .. offset + n_classes - 1``) with the most ``weights`` (areas) among the faces
    merged into it; ties go to the lower class."""
    c = np.asarray(classes, np.int64) - offset
    if len(c) and (c.min() < 0 or c.max() >= n_classes):
        raise ValueError(f"classes must lie in [{offset}, {offset + n_classes - 1}]")
    table = np.zeros((n_drawn, n_classes))
    np.add.at(table, (owner, c), np.asarray(weights, np.float64))
    return np.argmax(table, axis=1).astype(np.int64) + offset


def class_areas(classes: np.ndarray, areas: np.ndarray, *, n_classes: int, offset: int = 0) -> np.ndarray:
    """``(n_classes,)`` the area of each class on the whole surface [m^2]."""
    return np.bincount(np.asarray(classes, np.int64) - offset, weights=np.asarray(areas, np.float64), minlength=n_classes)


def face_quality(surface: Surface, targets: np.ndarray, quality: np.ndarray) -> np.ndarray:
    """``(F,)`` int64 per surface face: :data:`FLOOR` for a face not sprayed, else the quality of
    :class:`~core.scan.coverage.ScanCoverage` (0 uncovered, 1 fair, 2 good)."""
    out = np.full(surface.n_faces, FLOOR, np.int64)
    out[np.asarray(targets, np.int64)] = np.asarray(quality, np.int64)
    return out


def shotcrete_depth_m(th: Thickness) -> np.ndarray:
    """``(F,)`` the shotcrete thickness at each face [m]: from the rock to the lining's inner face,
    normal to the design profile: the over-break (:attr:`~core.scan.thickness.Thickness.deviation_m`
    where it is beyond the tolerance) plus the layer; the layer alone elsewhere (under-break is
    scaled back to the profile first); 0 on faces that get none (the floor)."""
    t = th.params.layer_thickness_m
    return np.where(th.sprayed, np.where(th.overbreak, th.deviation_m, 0.0) + t, 0.0)
