"""A scan sliced into an occupancy grid over the robot's height band.

In the roadway frame (:mod:`core.scan.frame`; z up from the floor), a cell of the grid is

* **occupied** when the scan has a point in the cell at a height inside the band
  (``band_m``, default 0.05-2.0 m above the floor: the robot's body, above floor roughness);
* **free** when it has floor points (below the band's bottom) and none in the band;
* **unknown** when the scan has no point in it at all, or only points above the band (a roof seen
  over rock the scanner never saw behind): nobody knows whether the robot may stand there.

A mesh is sampled on its surface (area-weighted, an explicit seed) at ``samples_per_cell`` points
per cell area on average, its vertices and face centres added, so a continuous floor leaves no
cell unobserved; a point cloud is used as it is (a sparse cloud at a fine resolution leaves
unknown cells: choose a coarser one). The grid's origin and cells are in the roadway frame, its
yaw 0: the map frame of every output is the roadway frame, whose transform from the scan's frame
is in ``meta["scan"]["frame"]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..grid import GridMap
from ..params import param, validate_params
from .errors import ScanFormatError, ScanTooLarge

__all__ = ["GridParams", "sample_surface", "points_to_grid"]


@dataclass(frozen=True)
class GridParams:
    """How a scan becomes a grid."""

    resolution_m: float = param(
        0.1, unit="m", lo=0.005, hi=5.0,
        doc="""Cell size [m], in [0.005, 5]. Ours: 0.1 m resolves a 0.4 m robot's clearance in a 4-6 m roadway.""")
    band_m: tuple[float, float] = param(
        (0.05, 2.0), unit="m", lo=0.0, hi=50.0,
        doc="""Heights above the floor that block the robot [m], (min, max), in [0, 50]. Ours: above floor
        roughness and noise (5 cm), up to a spraying robot's folded boom (2 m).""")
    samples_per_cell: float = param(
        16.0, lo=1.0, hi=1000.0,
        doc="""Mean surface samples of a mesh per cell area, in [1, 1000]. Ours: at 16 a continuous floor
        leaves a cell unsampled with probability e^-16.""")
    max_samples: int = param(
        20_000_000, lo=1000, hi=100_000_000,
        doc="""Cap on a mesh's surface samples [-], in [1000, 1e8]. Ours (~0.5 GB at 2e7).""",
        why="""each sample is 24 bytes plus its sort keys: 1e8 samples take about 5 GB""")
    margin_cells: int = param(
        2, lo=0, hi=100,
        doc="""Unknown cells around the scan's extent, 0..100. Ours.""")

    def __post_init__(self) -> None:
        validate_params(self)
        if self.band_m[1] <= self.band_m[0]:
            raise ValueError(f"GridParams.band_m must have max > min [m], got {self.band_m!r}")


def sample_surface(vertices: np.ndarray, faces: np.ndarray, *, count: int, seed: int = 0) -> np.ndarray:
    """About ``count`` points on the triangles, then every vertex a face uses and every face centre
    (a vertex no face uses is not surface). Each face gets ``floor(k)`` points and one more with
    probability ``frac(k)``, ``k`` its share of ``count`` by area (stratified: no face is left
    without its share by chance), uniform inside it (``seed``)."""
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    total = float(area.sum())
    out = [v[np.unique(f)], (a + b + c) / 3.0]
    if count > 0 and total > 0:
        rng = np.random.default_rng(seed)
        share = area * (count / total)
        n_f = np.floor(share).astype(np.int64) + (rng.random(len(f)) < share - np.floor(share))
        k = np.repeat(np.arange(len(f)), n_f)
        count = len(k)
        r1, r2 = rng.random(count), rng.random(count)
        flip = r1 + r2 > 1.0
        r1[flip], r2[flip] = 1.0 - r1[flip], 1.0 - r2[flip]
        out.insert(0, a[k] + r1[:, None] * (b[k] - a[k]) + r2[:, None] * (c[k] - a[k]))
    return np.vstack(out)


def surface_samples_needed(vertices: np.ndarray, faces: np.ndarray, params: GridParams) -> int:
    """Samples for ``params.samples_per_cell`` per cell of the mesh's area, capped."""
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    area = 0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1).sum()
    return int(min(params.max_samples, math.ceil(area / params.resolution_m ** 2 * params.samples_per_cell)))


def points_to_grid(points: np.ndarray, params: GridParams = GridParams(), *, name: str = "", meta: dict | None = None,
                   max_cells: int = 25_000_000) -> GridMap:
    """The grid of roadway-frame ``points`` ``(N, 3)`` (see the module docstring).

    :class:`ScanTooLarge` before anything is allocated when the extent at the resolution is more
    than ``max_cells`` cells."""
    p = np.asarray(points, np.float64).reshape(-1, 3)
    if len(p) == 0:
        raise ScanFormatError(f"{name or 'scan'}: no points to make a grid of")
    res = params.resolution_m
    m = params.margin_cells
    lo = p[:, :2].min(axis=0) - m * res
    hi = p[:, :2].max(axis=0) + m * res
    w = int(math.ceil((hi[0] - lo[0]) / res)) + 1
    h = int(math.ceil((hi[1] - lo[1]) / res)) + 1
    if w * h > max_cells:
        raise ScanTooLarge(f"{name or 'scan'}: {hi[0] - lo[0]:.1f} m x {hi[1] - lo[1]:.1f} m at {res:g} m/cell is "
                           f"{w} x {h} = {w * h:,} cells, more than the cap of {max_cells:,} cells",
                           what="cells", value=w * h, limit=max_cells)
    cx = np.clip(((p[:, 0] - lo[0]) / res).astype(np.int64), 0, w - 1)
    cy = np.clip(((p[:, 1] - lo[1]) / res).astype(np.int64), 0, h - 1)
    z = p[:, 2]
    z_lo, z_hi = params.band_m
    occ = np.zeros((h, w), bool)
    floor = np.zeros((h, w), bool)
    band = (z >= z_lo) & (z <= z_hi)
    occ[cy[band], cx[band]] = True
    below = z < z_lo
    floor[cy[below], cx[below]] = True
    unknown = ~occ & ~floor
    meta = dict(meta or {})
    meta.setdefault("format", "scan")
    return GridMap(occ, resolution=res, origin=(float(lo[0]), float(lo[1])), name=name, meta=meta, unknown=unknown)
