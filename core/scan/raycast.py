"""3-D ray casting against the scanned surface: which face a ray meets first.

Engines, chosen by :func:`pick_engine` (``engine="auto"``):

* ``"embree"``: trimesh's Embree intersector, when ``embreex`` is installed (trimesh's ray module
  picks it itself: ``trimesh.ray.has_embree``);
* ``"trimesh"``: trimesh's plain intersector (``trimesh.ray.ray_triangle``), which needs ``rtree``
  for its triangle tree;
* ``"grid"``: our own, when neither is installed (neither is a dependency of spraypath): the
  triangles binned in a uniform grid of cubes, each ray walked through it and tested against the
  triangles it meets (Moller-Trumbore), compiled with numba (:mod:`core.scan._kernel`). Exact:
  the same nearest hit as a brute-force test of every face (``tests/test_scan.py`` checks it).

Every engine answers :meth:`RayCaster.first_hit`: the nearest face each ray meets within its
length, and the distance to it.
"""

from __future__ import annotations

import importlib.util
import math
from typing import Any

import numpy as np

__all__ = ["RayCaster", "pick_engine", "ENGINES"]

ENGINES = ("auto", "embree", "trimesh", "grid")


def _has(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):
        return False


def pick_engine(engine: str = "auto") -> str:
    """The engine ``auto`` resolves to here (see the module docstring), or ``engine`` checked."""
    if engine not in ENGINES:
        raise ValueError(f"ray engine must be one of {', '.join(ENGINES)}, got {engine!r}")
    if engine == "embree" and not _has("embreex"):
        raise ValueError("ray engine 'embree' needs the embreex package, which is not installed")
    if engine == "trimesh" and not _has("rtree"):
        raise ValueError("ray engine 'trimesh' needs the rtree package, which is not installed")
    if engine != "auto":
        return engine
    if _has("embreex"):
        return "embree"
    if _has("rtree"):
        return "trimesh"
    return "grid"


class RayCaster:
    """Nearest-hit queries on one triangle mesh (``vertices`` ``(V, 3)``, ``faces`` ``(F, 3)``)."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, *, engine: str = "auto") -> None:
        self.engine = pick_engine(engine)
        self.vertices = np.ascontiguousarray(np.asarray(vertices, np.float64).reshape(-1, 3))
        self.faces = np.ascontiguousarray(np.asarray(faces, np.int64).reshape(-1, 3))
        self._mesh: Any = None
        if self.engine == "grid":
            self._build_grid()
        else:
            import trimesh

            m = trimesh.Trimesh(vertices=self.vertices, faces=self.faces, process=False, validate=False)
            if self.engine == "embree":
                from trimesh.ray import ray_pyembree

                self._mesh = ray_pyembree.RayMeshIntersector(m)
            else:
                from trimesh.ray import ray_triangle

                self._mesh = ray_triangle.RayMeshIntersector(m)

    def _build_grid(self) -> None:
        from . import _kernel

        v = self.vertices
        f = self.faces
        self.v0 = np.ascontiguousarray(v[f[:, 0]])
        self.v1 = np.ascontiguousarray(v[f[:, 1]])
        self.v2 = np.ascontiguousarray(v[f[:, 2]])
        lo = v.min(axis=0) - 1e-6
        hi = v.max(axis=0) + 1e-6
        area = 0.5 * np.linalg.norm(np.cross(self.v1 - self.v0, self.v2 - self.v0), axis=1).sum()
        # cubes about two mean triangle edges wide: a few triangles each on a surface
        cell = max(2.0 * math.sqrt(max(area, 1e-12) / max(len(f), 1) * 2.0), 1e-3)
        ext = hi - lo
        while True:
            dims = np.maximum(np.ceil(ext / cell).astype(np.int64), 1)
            if int(np.prod(dims)) <= 8_000_000:
                break
            cell *= 1.25
        self.lo = np.ascontiguousarray(lo)
        self.cell = float(cell)
        self.dims = np.ascontiguousarray(dims)
        self.start, self.items = _kernel.bin_triangles(self.v0, self.v1, self.v2, self.lo, self.cell, self.dims)

    def first_hit(self, origins: np.ndarray, directions: np.ndarray, max_t: np.ndarray | float = math.inf,
                  skip: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``(face, t)``: for each ray (directions normalised here) the nearest face hit at
        ``0 < t <= max_t`` [m] other than ``skip`` (a face index per ray, -1 for none), -1 and inf
        where none."""
        o = np.ascontiguousarray(np.asarray(origins, np.float64).reshape(-1, 3))
        d = np.asarray(directions, np.float64).reshape(-1, 3)
        d = np.ascontiguousarray(d / np.maximum(np.linalg.norm(d, axis=1), 1e-300)[:, None])
        n = len(o)
        tmax = np.ascontiguousarray(np.broadcast_to(np.asarray(max_t, np.float64), (n,)).copy())
        sk = np.full(n, -1, np.int64) if skip is None else np.ascontiguousarray(np.asarray(skip, np.int64))
        if n == 0:
            return np.zeros(0, np.int64), np.zeros(0)
        if self.engine == "grid":
            from . import _kernel

            face = np.empty(n, np.int64)
            t = np.empty(n)
            _kernel.first_hits(o, d, tmax, self.v0, self.v1, self.v2, self.lo, self.cell, self.dims, self.start,
                               self.items, sk, face, t)
            return face, t
        return self._first_hit_trimesh(o, d, tmax, sk)

    def _first_hit_trimesh(self, o, d, tmax, sk) -> tuple[np.ndarray, np.ndarray]:
        # every hit along each ray, then the nearest one not skipped and within reach
        assert self._mesh is not None
        loc, ray, tri = self._mesh.intersects_location(o, d, multiple_hits=True)
        face = np.full(len(o), -1, np.int64)
        t = np.full(len(o), math.inf)
        if len(ray):
            tt = ((loc - o[ray]) * d[ray]).sum(axis=1)
            ok = (tt > 1e-9) & (tt <= tmax[ray]) & (tri != sk[ray])
            ray, tri, tt = ray[ok], tri[ok], tt[ok]
            order = np.lexsort((tt, ray))
            ray, tri, tt = ray[order], tri[order], tt[order]
            first = np.ones(len(ray), bool)
            first[1:] = ray[1:] != ray[:-1]
            face[ray[first]] = tri[first]
            t[ray[first]] = tt[first]
        return face, t
