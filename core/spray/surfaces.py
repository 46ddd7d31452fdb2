"""Spray surfaces: the rib cells of a 2-D grid, lifted to a roadway section split into height bands.

A **rib cell** is an obstacle cell with a free 8-neighbour (known free: unknown, unmapped cells
are neither rib nor air a jet is known to cross). Each rib cell carries

* a unit normal into the free space and the face point where the normal leaves the cell (the gradient of the occupancy blurred over one cell; where
  that vanishes, a thin wall, the direction of a free 4-neighbour),
* a rib length: ``resolution * hypot(n_x, n_y)`` with ``n_x``, ``n_y`` its free faces across x
  and y, which is exact for straight walls along the axes and for 45-degree staircases,
* the wall above it: a vertical rib from the floor to ``wall_height_m``, then (when the roof arch is
  known) a half-arch, semi-elliptic like the studio's roof (:func:`studio.scene.meshing.arch_mesh`), that
  rises ``rise`` over half the ``span``, leaning inward along the normal.

The section is split into **bands** (:class:`Band`): ``rib_bands`` equal bands of the rib and
``roof_bands`` bands of the half-arch at equal arch angles (default: lower rib, upper rib, shoulder,
crown). An element is one (rib cell, band); its area is the rib length times the band's profile
length (the arch's curvature along the roadway is ignored, and the two ribs of a roadway each own
half of the crown).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..grid import GridMap
from .params import SprayParams

__all__ = ["Band", "RoofSection", "Surfaces", "roof_section", "free_mask", "rib_cells", "in_scope", "build_surfaces"]


@dataclass(frozen=True)
class Band:
    """One height band of the roadway section above every rib cell."""

    name: str
    """``"rib 1"``.. from the floor up, then ``"shoulder"``/``"crown"`` (or ``"roof k"``)."""
    kind: str
    """``"rib"`` (vertical) or ``"roof"`` (the arch)."""
    z_lo_m: float
    """Lower edge height [m]."""
    z_hi_m: float
    """Upper edge height [m]."""
    z_m: float
    """Target height [m]: the band's middle (arch: at the middle arch angle)."""
    inward_m: float
    """Horizontal offset of the target from the rib face into the roadway [m] (0 for a rib band)."""
    normal_h: float
    """Horizontal part of the surface's unit normal (along the rib normal, into the roadway)."""
    normal_z: float
    """Vertical part of the surface's unit normal (negative: the arch faces down)."""
    profile_m: float
    """Length of the band's profile across the section [m] (its area per metre of rib)."""
    inward_lo_m: float = 0.0
    """Inward offset of the band's lower edge [m] (0 for a rib band)."""
    inward_hi_m: float = 0.0
    """Inward offset of the band's upper edge [m] (0 for a rib band)."""


@dataclass(frozen=True)
class RoofSection:
    """The roadway roof over the ribs: spring line height, arch span and rise [m]."""

    wall_height_m: float
    span_m: float
    rise_m: float
    source: str
    """``"tunnel generator"``, ``"params"`` or ``"none"``."""


def roof_section(grid: GridMap, params: SprayParams) -> RoofSection:
    """The roof the spray model assumes: the tunnel generator's arch where the map was generated
    (the same ``min(0.35 span, 2 m)`` rise and ``roadway_width_max + 2 meander`` span the studio
    draws), the params' values where given, else no arch."""
    g = grid.meta.get("generator")
    gen: dict = g if isinstance(g, dict) else {}
    gp = gen.get("params", {}) if isinstance(gen.get("params"), dict) else {}
    is_tunnel = gen.get("kind") == "tunnel" or isinstance(grid.meta.get("tunnel"), dict)
    span = params.roof_span_m
    source = "params"
    if span is None:
        if is_tunnel and "roadway_width_max_m" in gp:
            span = float(gp["roadway_width_max_m"]) + 2.0 * float(gp.get("meander_m", 0.0))
            source = "tunnel generator"
        else:
            span = 5.0
    rise = params.roof_rise_m
    if rise is None:
        if is_tunnel:
            rise = min(0.35 * span, 2.0)
            source = "tunnel generator"
        else:
            rise = 0.0
    if rise <= 0.0:
        source = "none"
    return RoofSection(wall_height_m=params.wall_height_m, span_m=float(span), rise_m=float(rise), source=source)


def _ellipse_arc(a: float, r: float, t0: float, t1: float, n: int = 32) -> float:
    t = np.linspace(t0, t1, n + 1)
    return float(np.hypot(np.diff(a * (1 - np.cos(t))), np.diff(r * np.sin(t))).sum())


def make_bands(section: RoofSection, params: SprayParams) -> tuple[Band, ...]:
    """The bands of the section: ``rib_bands`` of the rib, then ``roof_bands`` of the half-arch."""
    out = []
    h = section.wall_height_m
    k = params.rib_bands
    for i in range(k):
        lo, hi = h * i / k, h * (i + 1) / k
        out.append(Band(f"rib {i + 1}" if k > 1 else "rib", "rib", lo, hi, (lo + hi) / 2, 0.0, 1.0, 0.0, hi - lo))
    if section.rise_m > 0.0:
        a, r = section.span_m / 2.0, section.rise_m
        m = params.roof_bands
        names = ["shoulder", "crown"] if m == 2 else [f"roof {j + 1}" for j in range(m)]
        for j in range(m):
            t0, t1 = (math.pi / 2) * j / m, (math.pi / 2) * (j + 1) / m
            tm = (t0 + t1) / 2
            # point on the arch: inward u = a (1 - cos t), height h + r sin t; normal into the air
            nh, nz = math.cos(tm) / a, -math.sin(tm) / r
            nn = math.hypot(nh, nz)
            out.append(Band(names[j], "roof", h + r * math.sin(t0), h + r * math.sin(t1), h + r * math.sin(tm),
                            a * (1 - math.cos(tm)), nh / nn, nz / nn, _ellipse_arc(a, r, t0, t1),
                            a * (1 - math.cos(t0)), a * (1 - math.cos(t1))))
    return tuple(out)


def free_mask(grid: GridMap) -> np.ndarray:
    """``[H, W]`` known free cells: not obstacles and not unknown (unmapped space is neither a wall
    to spray nor air a jet is known to cross)."""
    return grid.known_free


def rib_cells(grid: GridMap) -> np.ndarray:
    """``(R, 2)`` ``[x, y]`` of every obstacle cell with a known free 8-neighbour (row-major order)."""
    occ = grid.occupancy
    free = np.pad(free_mask(grid), 1, constant_values=False)
    h, w = occ.shape
    near_free = np.zeros_like(occ)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            if dx or dy:
                near_free |= free[1 + dy:1 + dy + h, 1 + dx:1 + dx + w]
    ys, xs = np.nonzero(occ & near_free)
    return np.stack([xs, ys], axis=1).astype(np.int64)


@dataclass(frozen=True)
class Surfaces:
    """The rib cells in scope and the bands above them (arrays read-only)."""

    cells: np.ndarray
    """``(R, 2)`` rib cells ``[x, y]``."""
    normal_grid: np.ndarray
    """``(R, 2)`` unit normals into the free space, grid frame (x along columns, y along rows)."""
    roof_normal_grid: np.ndarray
    """``(R, 2)`` the normals smoothed along the rib (Gaussian over ~0.5 m): the arch follows the
    roadway's course, not the rib's cell-scale roughness. Roof bands use these."""
    face_grid: np.ndarray
    """``(R, 2)`` where the normal from each cell's centre leaves the cell (the rib face the jet
    is aimed at), grid coordinates with cell centres at integers (as :meth:`GridMap.world_to_grid`)."""
    length_m: np.ndarray
    """``(R,)`` rib length of each cell [m]."""
    bands: tuple[Band, ...]
    section: RoofSection
    area_m2: np.ndarray
    """``(R, B)`` element areas [m^2]."""

    @property
    def n_bands(self) -> int:
        return len(self.bands)


def _normals(grid: GridMap, cells: np.ndarray) -> np.ndarray:
    free_all = free_mask(grid)
    """Unit normals into the free space: the Gaussian-weighted (sigma 1 cell, 5 x 5) mean offset of
    the free cells around each rib cell, the gradient of the blurred occupancy at the cell (off-map
    cells repeat the nearest edge cell). Where that vanishes (a thin wall), a free neighbour's
    direction."""
    occ = grid.occupancy
    h, w = occ.shape
    x, y = cells[:, 0], cells[:, 1]
    n = np.zeros((len(cells), 2))
    for dy in range(-2, 3):
        yy = np.clip(y + dy, 0, h - 1)
        for dx in range(-2, 3):
            if dx == 0 and dy == 0:
                continue
            wgt = math.exp(-(dx * dx + dy * dy) / 2.0)
            f = free_all[yy, np.clip(x + dx, 0, w - 1)]
            n[:, 0] += wgt * dx * f
            n[:, 1] += wgt * dy * f
    norm = np.hypot(n[:, 0], n[:, 1])
    weak = norm < 1e-6
    if weak.any():  # thin walls: a free neighbour's direction (incidence on ribs is two-sided)
        fb = np.zeros((int(weak.sum()), 2))
        for k, (cx, cy) in enumerate(cells[weak]):
            for dx, dy in ((0, 1), (0, -1), (1, 0), (-1, 0), (1, 1), (-1, 1), (1, -1), (-1, -1)):
                xx, yy = cx + dx, cy + dy
                if 0 <= xx < w and 0 <= yy < h and free_all[yy, xx]:
                    fb[k] = (dx, dy)
                    break
        n[weak] = fb
        norm = np.hypot(n[:, 0], n[:, 1])
    return n / np.maximum(norm, 1e-12)[:, None]


def _smooth_normals(cells: np.ndarray, normal: np.ndarray, radius_cells: float) -> np.ndarray:
    """Gaussian (sigma = radius / 2) average of the unit normals of the rib cells within
    ``radius_cells`` of each rib cell, renormalised (the cell's own normal where they cancel)."""
    from scipy.spatial import cKDTree

    if len(cells) < 2 or radius_cells <= 1.0:
        return normal.copy()
    tree = cKDTree(cells.astype(np.float64))
    m = tree.sparse_distance_matrix(tree, radius_cells, output_type="coo_matrix")
    w = np.exp(-2.0 * (m.data / radius_cells) ** 2)
    out = np.zeros_like(normal)
    for k in range(2):
        out[:, k] = np.bincount(m.row, weights=w * normal[m.col, k], minlength=len(cells))
    out += normal  # the cell itself (distance 0 entries are dropped by the sparse matrix)
    nn = np.hypot(out[:, 0], out[:, 1])
    weak = nn < 1e-6
    out[weak] = normal[weak]
    nn[weak] = 1.0
    return out / nn[:, None]


def _lengths(grid: GridMap, cells: np.ndarray) -> np.ndarray:
    free = np.pad(free_mask(grid), 1, constant_values=False)
    x, y = cells[:, 0] + 1, cells[:, 1] + 1
    nx = free[y, x - 1].astype(int) + free[y, x + 1]
    ny = free[y - 1, x].astype(int) + free[y + 1, x]
    return grid.resolution * np.hypot(nx, ny)


def in_scope(grid: GridMap, cells: np.ndarray, points_m: np.ndarray, scope_m: float) -> np.ndarray:
    """``(R,)`` bool: rib ``cells`` with a free 8-neighbour within ``scope_m`` of ``points_m``
    measured *through the free space* (a 5-7 chamfer distance over 8 moves from the points' cells,
    :func:`core.spray._kernel.geodesic_within`), so the far side of a pillar is not in a roadway's
    scope."""
    from . import _kernel

    pts = np.asarray(points_m, dtype=np.float64).reshape(-1, 2)
    out = np.zeros(len(cells), bool)
    if len(pts) == 0 or len(cells) == 0:
        return out
    c = np.unique(grid.world_to_cell(pts), axis=0)
    dist = _kernel.geodesic_within(np.ascontiguousarray(free_mask(grid)), np.ascontiguousarray(c[:, 0]),
                                   np.ascontiguousarray(c[:, 1]), scope_m / grid.resolution)
    reached = np.pad(np.isfinite(dist), 1, constant_values=False)
    x, y = cells[:, 0] + 1, cells[:, 1] + 1
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            if dx or dy:
                out |= reached[y + dy, x + dx]
    return out


def build_surfaces(grid: GridMap, params: SprayParams, *, scope_points_m: np.ndarray | None = None) -> Surfaces:
    """The rib cells within ``params.scope_m`` of ``scope_points_m`` through the free space
    (:func:`in_scope`; map-frame points densely along the path; None: every rib cell), with
    normals, lengths, bands and element areas."""
    cells = rib_cells(grid)
    if scope_points_m is not None and len(cells):
        cells = cells[in_scope(grid, cells, scope_points_m, params.scope_m)]
    section = roof_section(grid, params)
    bands = make_bands(section, params)
    normal = _normals(grid, cells) if len(cells) else np.zeros((0, 2))
    length = _lengths(grid, cells) if len(cells) else np.zeros(0)
    prof = np.array([b.profile_m for b in bands])
    area = length[:, None] * prof[None, :]
    m = np.maximum(np.abs(normal).max(axis=1), 1e-12) if len(cells) else np.ones(0)
    face = cells + 0.5 * normal / m[:, None]
    has_roof = any(b.kind == "roof" for b in bands)
    roof_n = _smooth_normals(cells, normal, max(2.0, 0.5 / grid.resolution)) if has_roof and len(cells) else normal.copy()
    for a in (cells, normal, length, area, face, roof_n):
        a.setflags(write=False)
    return Surfaces(cells=cells, normal_grid=normal, roof_normal_grid=roof_n, face_grid=face, length_m=length, bands=bands, section=section,
                    area_m2=area)
