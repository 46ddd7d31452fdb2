"""Occupancy grid: the one map type every part of spraypath shares.

Conventions (see ``docs/conventions.md``):

* ``occupancy[y, x]`` is ``True`` for an obstacle cell. ``x`` is the column, ``y`` the row.
  Cells are addressed as ``(x, y)`` tuples or ``(N, 2)`` integer arrays of ``[x, y]``.
* ``resolution`` is metres per cell; ``origin`` is the map-frame position [m] of the *outer
  corner* of cell (0, 0). The centre of cell (x, y) is ``origin + (x + 0.5, y + 0.5) * resolution``.
  Row ``y = 0`` is the bottom of the map in the map frame (ROS convention); file readers that store
  rows top-down (PGM, PNG) flip on load.
* ``unknown[y, x]`` marks cells nobody has observed (ROS trinary "unknown", SLAM's grey 205).
  They are disjoint from the obstacles; planning treats them as obstacles unless told otherwise
  (:meth:`GridMap.resolve_unknown`).
* ``yaw_rad`` is the map origin's yaw (map_server's third ``origin`` value). All metres inside
  spraypath are in the **grid frame**: the map frame rotated by ``-yaw_rad`` about ``origin``, in
  which the cells are axis-aligned squares. It *is* the map frame when the yaw is 0 (all generated,
  bundled and most SLAM maps). Everything a user takes out is converted with
  :meth:`GridMap.to_map_frame` (points) and :meth:`GridMap.yaw_to_map_frame` (headings), exactly as
  map_server defines the frame; :meth:`GridMap.from_map_frame` converts user input back.
* The grid is immutable. An edit returns a new :class:`GridMap`, so a derived field (clearance,
  entropy, the obstacle KD-tree) can never go stale: each is computed lazily, once, per instance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import Iterable, Sequence

import numpy as np

from .clearance.squares import centre_edt_cells, footprint_radius_cells, points_clearance_cells, square_clearance_cells
from .compat import GridMapAliases
from .errors import OffMap, blocked_error
from .frames import MapFrame

__all__ = ["GridMap", "Cell", "as_cell", "MIN_RESOLUTION_M", "MAX_RESOLUTION_M", "resolution_problem"]

Cell = tuple[int, int]
"""A grid cell as ``(x, y)``: column, row."""

_SQRT2 = math.sqrt(2.0)
_RING = ((1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1))
"""The 8 inner-ring offsets ``(dx, dy)``."""


MIN_RESOLUTION_M = 1e-4
"""Finest map resolution accepted [m/cell]: 0.1 mm, 500 times finer than a ROS map's 5 cm. Finer
cells make every length in cells (the robot's radius, a path, a clearance scan) explode: at
``1e-45`` m/cell a 0.4 m robot would be ``4e44`` cells wide and the planning never ends."""

MAX_RESOLUTION_M = 1000.0
"""Coarsest map resolution accepted [m/cell]: a kilometre per cell, far beyond any robot map;
beyond it metres stop fitting the cell arithmetic (``1e300`` m/cell overflows to infinity)."""


def resolution_problem(resolution: object) -> str | None:
    """Why ``resolution`` [m/cell] is not a usable map resolution (a phrase such as ``"must be
    ..."``), or None. The one rule every map reader and :class:`GridMap` apply."""
    try:
        res = float(resolution)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return "must be a number [m/cell]"
    if not math.isfinite(res) or not MIN_RESOLUTION_M <= res <= MAX_RESOLUTION_M:
        return (f"must be a finite number in [{MIN_RESOLUTION_M:g}, {MAX_RESOLUTION_M:g}] m/cell "
                f"(beyond it lengths in cells, such as the robot's radius, explode or overflow)")
    return None


def as_cell(value: Sequence[int] | np.ndarray, *, name: str = "cell") -> Cell:
    """Return ``value`` as an ``(x, y)`` tuple of Python ints, or raise ValueError naming it."""
    try:
        x, y = value
        xi, yi = int(x), int(y)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be two integers (x, y), got {value!r}") from exc
    if xi != x or yi != y:
        raise ValueError(f"{name} must be integer cell coordinates (x, y), got {value!r}")
    return (xi, yi)


@dataclass(frozen=True, eq=False)
class GridMap(GridMapAliases):
    """An immutable occupancy grid with metric metadata and lazily cached derived fields.

    Build one with ``GridMap(occupancy, resolution=0.1, origin=(0.0, 0.0))``; edit with
    :meth:`with_obstacles`, :meth:`with_free` or :meth:`with_occupancy`, which return new grids.
    """

    occupancy: np.ndarray
    """Bool array ``[H, W]``, ``True`` = obstacle. Stored as a read-only copy."""
    resolution: float = 1.0
    """Cell size [m/cell]: finite, in [:data:`MIN_RESOLUTION_M`, :data:`MAX_RESOLUTION_M`]."""
    origin: tuple[float, float] = (0.0, 0.0)
    """Map-frame position [m] of the outer corner of cell (0, 0)."""
    name: str = ""
    """Free-form label (the file or generator spec it came from)."""
    meta: dict = field(default_factory=dict, repr=False)
    """Extra metadata carried through save/load (e.g. generator parameters, start/goal)."""
    unknown: np.ndarray | None = field(default=None, repr=False)
    """Bool array ``[H, W]``, ``True`` = unknown (never observed). None = no unknown cells. Stored
    as a read-only copy with obstacles removed (an obstacle is known)."""
    yaw_rad: float = 0.0
    """Yaw of the map origin [rad] (map_server ``origin[2]``), counter-clockwise. See the module
    doc: it is applied to every output in metres. Must be finite."""

    def __post_init__(self) -> None:
        occ = np.asarray(self.occupancy)
        if occ.ndim != 2:
            raise ValueError(f"occupancy must be a 2-D array [H, W], got shape {occ.shape}")
        if occ.shape[0] < 1 or occ.shape[1] < 1:
            raise ValueError(f"occupancy must have at least one cell, got shape {occ.shape}")
        if occ.dtype != np.bool_:
            if not np.issubdtype(occ.dtype, np.number):
                raise ValueError(f"occupancy must be boolean or numeric, got dtype {occ.dtype}")
            occ = occ != 0
        occ = np.array(occ, dtype=np.bool_, copy=True, order="C")
        occ.setflags(write=False)
        object.__setattr__(self, "occupancy", occ)
        why = resolution_problem(self.resolution)
        if why is not None:
            raise ValueError(f"resolution {why}, got {self.resolution!r}")
        object.__setattr__(self, "resolution", float(self.resolution))
        try:
            ox, oy = (float(v) for v in self.origin)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"origin must be (x, y) in metres, got {self.origin!r}") from exc
        if not (math.isfinite(ox) and math.isfinite(oy)):
            raise ValueError(f"origin must be finite, got {self.origin!r}")
        object.__setattr__(self, "origin", (ox, oy))
        object.__setattr__(self, "meta", dict(self.meta))
        if self.unknown is None:
            unk = np.zeros(occ.shape, dtype=np.bool_)
        else:
            unk = np.asarray(self.unknown)
            if unk.shape != occ.shape:
                raise ValueError(f"unknown mask shape {unk.shape} does not match occupancy {occ.shape}")
            unk = np.array(unk != 0, dtype=np.bool_, copy=True, order="C") & ~occ
        unk.setflags(write=False)
        object.__setattr__(self, "unknown", unk)
        try:
            yaw = float(self.yaw_rad)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"yaw_rad must be a number [rad], got {self.yaw_rad!r}") from exc
        if not math.isfinite(yaw):
            raise ValueError(f"yaw_rad must be finite [rad], got {self.yaw_rad!r}")
        object.__setattr__(self, "yaw_rad", yaw)

    # ------------------------------------------------------------------ shape and bounds
    @property
    def height(self) -> int:
        """Number of rows (cells along y)."""
        return int(self.occupancy.shape[0])

    @property
    def width(self) -> int:
        """Number of columns (cells along x)."""
        return int(self.occupancy.shape[1])

    @property
    def shape(self) -> tuple[int, int]:
        """``(height, width)``, numpy order."""
        return (self.height, self.width)

    @property
    def size_m(self) -> tuple[float, float]:
        """Map extent ``(width_m, height_m)`` [m]."""
        return (self.width * self.resolution, self.height * self.resolution)

    @property
    def obstacle_fraction(self) -> float:
        """Fraction of cells that are obstacles."""
        return float(self.occupancy.mean())

    @property
    def unknown_fraction(self) -> float:
        """Fraction of cells that are unknown."""
        return float(self._unknown.mean())

    @property
    def has_unknown(self) -> bool:
        """True if any cell is unknown."""
        return bool(self._unknown.any())

    @property
    def _unknown(self) -> np.ndarray:
        """:attr:`unknown`, which ``__post_init__`` always stores as an array (None becomes all False)."""
        unk = self.unknown
        assert unk is not None
        return unk

    @property
    def unknown_mask(self) -> np.ndarray:
        """``[H, W]`` bool, True = unknown: :attr:`unknown` typed as the array it always is once the
        grid is built (the field's ``None`` is only a constructor argument)."""
        return self._unknown

    @property
    def known_free(self) -> np.ndarray:
        """``[H, W]`` bool: observed and free."""
        return ~(self.occupancy | self.unknown)

    def resolve_unknown(self, policy: str = "obstacle") -> "GridMap":
        """The grid planning sees: unknown cells become obstacles (``"obstacle"``, the default and
        the safe choice) or free (``"free"``). Returns ``self`` when there is no unknown cell; the
        result has no unknown cells and is cached per policy."""
        if policy not in ("obstacle", "free"):
            raise ValueError(f"unknown policy must be 'obstacle' or 'free', got {policy!r}")
        if not self.has_unknown:
            return self
        cache = self.__dict__.setdefault("_resolved", {})
        if policy not in cache:
            occ = self.occupancy | self.unknown if policy == "obstacle" else self.occupancy
            cache[policy] = GridMap(occ, resolution=self.resolution, origin=self.origin, name=self.name,
                                    meta=self.meta, yaw_rad=self.yaw_rad)
        return cache[policy]

    def in_bounds(self, cell: Sequence[int] | np.ndarray) -> bool:
        """True if cell ``(x, y)`` lies on the map."""
        x, y = int(cell[0]), int(cell[1])
        return 0 <= x < self.width and 0 <= y < self.height

    def is_free(self, cell: Sequence[int]) -> bool:
        """True if cell ``(x, y)`` is on the map and not an obstacle."""
        return self.in_bounds(cell) and not bool(self.occupancy[int(cell[1]), int(cell[0])])

    def check_free_cell(self, cell: Sequence[int], *, name: str = "cell") -> Cell:
        """Validate ``cell`` for planning: on the map and free, else :class:`~core.errors.OffMap`,
        :class:`~core.errors.StartBlocked` or :class:`~core.errors.GoalBlocked` (all ValueError)
        naming the cell and its map-frame metres."""
        try:
            c = as_cell(cell, name=name)
        except ValueError as exc:
            raise OffMap(str(exc)) from None
        if not self.in_bounds(c):
            raise OffMap(
                f"{name} {c} is off the map (map is {self.width} x {self.height} cells, "
                f"x in [0, {self.width - 1}], y in [0, {self.height - 1}])"
            )
        if self.occupancy[c[1], c[0]]:
            wx, wy = self.cell_to_map_m(c)
            raise blocked_error(name)(f"{name} {c} (at {wx:.3f}, {wy:.3f} m) is an obstacle cell")
        if self._unknown[c[1], c[0]]:
            wx, wy = self.cell_to_map_m(c)
            raise blocked_error(name)(f"{name} {c} (at {wx:.3f}, {wy:.3f} m) is in unknown (unmapped) space")
        return c

    # ------------------------------------------------------------------ frames
    def to_map_frame(self, xy_m: Sequence[float] | np.ndarray) -> np.ndarray:
        """Grid-frame metres ``(x, y)`` (or ``(N, 2)``) -> map-frame metres: rotate by
        :attr:`yaw_rad` about :attr:`origin` (map_server's frame; :meth:`core.frames.MapFrame.points`).
        The identity when yaw is 0."""
        return self.map_frame.points(xy_m)

    def from_map_frame(self, xy_m: Sequence[float] | np.ndarray) -> np.ndarray:
        """Map-frame metres -> grid-frame metres (the inverse of :meth:`to_map_frame`)."""
        return self.map_frame.points_to_grid(xy_m)

    def yaw_to_map_frame(self, yaw_rad):
        """Grid-frame heading(s) [rad] -> map-frame heading(s), wrapped to [-pi, pi)
        (:meth:`core.frames.MapFrame.headings`)."""
        return self.map_frame.headings(yaw_rad)

    @cached_property
    def map_frame(self) -> MapFrame:
        """The map frame (origin and yaw) every output in metres is written in (:mod:`core.frames`)."""
        return MapFrame(float(self.origin[0]), float(self.origin[1]), float(self.yaw_rad))

    def cell_to_grid_m(self, cell: Sequence[float] | np.ndarray) -> np.ndarray:
        """Cell ``(x, y)`` (or ``(N, 2)`` cells) -> grid-frame metres of the cell centre(s) (the map
        frame when :attr:`yaw_rad` is 0; see :meth:`to_map_frame`)."""
        c = np.asarray(cell, dtype=np.float64)
        return (c + 0.5) * self.resolution + np.asarray(self.origin)

    def cell_to_map_m(self, cell: Sequence[float] | np.ndarray) -> np.ndarray:
        """Cell ``(x, y)`` (or ``(N, 2)`` cells) -> **map-frame** metres of the cell centre(s): the
        grid-frame centres turned by the origin's yaw (:meth:`to_map_frame`), what a user is shown."""
        return self.to_map_frame(self.cell_to_grid_m(cell))

    def world_to_cell(self, xy_m: Sequence[float] | np.ndarray) -> np.ndarray:
        """Grid-frame metres ``(x, y)`` (or ``(N, 2)``) -> integer cell(s) containing the point(s).

        Points off the map give cells off the map; check with :meth:`in_bounds`.
        """
        p = np.asarray(xy_m, dtype=np.float64)
        return np.floor((p - np.asarray(self.origin)) / self.resolution).astype(np.int64)

    def map_to_cell(self, xy_m: Sequence[float] | np.ndarray) -> np.ndarray:
        """Map-frame metres (what a user gives) -> integer cell(s): :meth:`from_map_frame` then
        :meth:`world_to_cell`."""
        return self.world_to_cell(self.from_map_frame(xy_m))

    def world_to_grid(self, xy_m: Sequence[float] | np.ndarray) -> np.ndarray:
        """Grid-frame metres -> continuous cell coordinates (cell centres at integers)."""
        p = np.asarray(xy_m, dtype=np.float64)
        return (p - np.asarray(self.origin)) / self.resolution - 0.5

    def __setstate__(self, state: dict) -> None:
        """Unpickling (a planning child's copy, ``copy.deepcopy``) keeps the grid immutable:
        numpy's unpickled arrays are writeable, so the occupancy, the unknown mask and every
        cached field (also those in per-radius caches) are made read-only again. Read-only is also
        the array type the compiled kernels were warmed for: a writeable copy is a different numba
        signature, which a planning child would load from the disk cache on every plan."""
        for v in state.values():
            for a in (v.values() if isinstance(v, dict) else (v,)):
                if isinstance(a, np.ndarray):
                    a.setflags(write=False)
        self.__dict__.update(state)

    # ------------------------------------------------------------------ derived fields (cached)
    @cached_property
    def clearance_cells(self) -> np.ndarray:
        """Distance [cells] from each cell centre to the nearest obstacle cell centre, ``[H, W]``.

        ``scipy.ndimage.distance_transform_edt`` on the free mask: 0 on obstacles, 1 beside an
        obstacle orthogonally, sqrt(2) diagonally. The map border is not an obstacle; a map with no
        obstacle at all has ``inf`` everywhere. Read-only.
        """
        if not self.occupancy.any():
            out = np.full(self.shape, np.inf)
        else:
            out = centre_edt_cells(self.occupancy)  # distance_transform_edt's values, faster
        out = np.asarray(out, dtype=np.float64)
        out.setflags(write=False)
        return out

    @cached_property
    def clearance_m(self) -> np.ndarray:
        """:attr:`clearance_cells` in metres."""
        out = self.clearance_cells * self.resolution
        out.setflags(write=False)
        return out

    @cached_property
    def square_clearance_cells(self) -> np.ndarray:
        """Exact distance [cells] from each cell centre to the nearest obstacle cell's *square*,
        ``[H, W]`` (:func:`core.clearance.square_clearance_cells`): 0 on obstacles, 0.5 beside
        one orthogonally. What a disc robot centred on the cell keeps. Read-only."""
        out = np.asarray(square_clearance_cells(self.occupancy), dtype=np.float64)
        out.setflags(write=False)
        return out

    @cached_property
    def square_clearance_m(self) -> np.ndarray:
        """:attr:`square_clearance_cells` in metres."""
        out = self.square_clearance_cells * self.resolution
        out.setflags(write=False)
        return out

    def footprint_free(self, radius_m: float) -> np.ndarray:
        """``[H, W]`` bool: cells a disc robot of ``radius_m`` may stand on and move between (the
        configuration space), i.e. ``square_clearance_cells >= footprint_radius_cells(radius_m)``
        (see :func:`core.clearance.footprint_radius_cells`). Cached per radius. Read-only."""
        r = float(radius_m)
        if not math.isfinite(r) or r < 0.0:
            raise ValueError(f"radius_m must be a finite number >= 0 [m], got {radius_m!r}")
        cache = self.__dict__.setdefault("_footprint_free", {})
        if r not in cache:
            if r == 0.0:
                m = ~self.occupancy
            else:
                m = self.square_clearance_cells >= footprint_radius_cells(r, self.resolution) - 1e-12
            m = np.ascontiguousarray(m)
            m.setflags(write=False)
            cache[r] = m
        return cache[r]

    @cached_property
    def obstacle_centres_m(self) -> np.ndarray:
        """``(K, 2)`` grid-frame centres [m] of all obstacle cells."""
        ys, xs = np.nonzero(self.occupancy)
        return self.cell_to_grid_m(np.stack([xs, ys], axis=1))

    @cached_property
    def _obstacle_tree(self):
        from scipy.spatial import cKDTree

        ys, xs = np.nonzero(self.occupancy)
        return cKDTree(np.stack([xs, ys], axis=1).astype(np.float64)) if len(xs) else None

    def clearance_at(self, xy_m: np.ndarray) -> np.ndarray:
        """Exact distance [m] from grid-frame point(s) to the nearest obstacle cell's *square*.

        Unlike :attr:`clearance_cells` (centre to centre), this measures to the cell's boundary,
        which is what a circular robot of radius r must keep above r. 0 inside an obstacle cell,
        ``inf`` if the map has no obstacle. Points off the map are measured the same way (the
        border is not an obstacle). ``(N, 2)`` in gives ``(N,)`` out; one ``(2,)`` point gives a
        scalar. Computed by :func:`core.clearance.squares.points_clearance_cells` (ring scans; the
        KD-tree of obstacle cells only for points far from every obstacle).
        """
        p = np.atleast_2d(np.asarray(xy_m, dtype=np.float64))
        out = points_clearance_cells(self.occupancy, self.world_to_grid(p), tree=lambda: self._obstacle_tree)
        out = out * self.resolution
        return out if np.ndim(xy_m) > 1 else out[0]

    @cached_property
    def inner_ring_entropy(self) -> np.ndarray:
        """Local occupancy entropy [bits] of each cell's 8-neighbour inner ring, ``[H, W]``.

        With p the fraction of the 8 inner-ring cells that are obstacles (off-map counts as
        obstacle), H = -p log2 p - (1 - p) log2 (1 - p). H > 0 exactly when the inner ring holds an
        obstacle, the test adaptive A* uses to switch connectivity (Fig 5-6). Read-only.
        """
        h = _ENTROPY_OF_COUNT[_inner_ring_counts(self.occupancy)]  # 9 possible values: a table
        h.setflags(write=False)
        return h

    def inner_ring_entropy_at(self, cells) -> np.ndarray:
        """:attr:`inner_ring_entropy` at ``(N, 2)`` cells ``[x, y]`` on the map, without building the
        ``[H, W]`` field (the planners' trace of a 4000 x 4000 map needs it at the expanded cells only)."""
        c = np.asarray(cells, np.int64).reshape(-1, 2)
        counts = np.zeros(len(c), np.int64)
        for dx, dy in _RING:
            x, y = c[:, 0] + dx, c[:, 1] + dy
            inside = (x >= 0) & (y >= 0) & (x < self.width) & (y < self.height)
            blocked = ~inside
            blocked[inside] = self.occupancy[y[inside], x[inside]]
            counts += blocked
        return _ENTROPY_OF_COUNT[counts]

    # ------------------------------------------------------------------ edits (return new grids)
    def with_occupancy(self, occupancy: np.ndarray) -> "GridMap":
        """A new grid with the same metadata and the given occupancy (same shape)."""
        occ = np.asarray(occupancy)
        if occ.shape != self.shape:
            raise ValueError(f"occupancy shape {occ.shape} does not match the map's {self.shape}")
        unk = self.unknown & ~occ.astype(bool) if self.has_unknown else None
        return GridMap(occ, resolution=self.resolution, origin=self.origin, name=self.name, meta=self.meta,
                       unknown=unk, yaw_rad=self.yaw_rad)

    def with_unknown(self, unknown: np.ndarray | None) -> "GridMap":
        """A new grid with the same obstacles and metadata and the given unknown mask."""
        return GridMap(self.occupancy, resolution=self.resolution, origin=self.origin, name=self.name,
                       meta=self.meta, unknown=unknown, yaw_rad=self.yaw_rad)

    def _edit(self, cells: Iterable[Sequence[int]] | np.ndarray, value: bool) -> "GridMap":
        c = np.asarray(list(cells) if not isinstance(cells, np.ndarray) else cells, dtype=np.int64)
        if c.size == 0:
            return self
        c = c.reshape(-1, 2)
        bad = (c[:, 0] < 0) | (c[:, 0] >= self.width) | (c[:, 1] < 0) | (c[:, 1] >= self.height)
        if bad.any():
            raise OffMap(f"cell {tuple(int(v) for v in c[bad][0])} is off the map ({self.width} x {self.height})")
        occ = self.occupancy.copy()
        occ[c[:, 1], c[:, 0]] = value
        new = self.with_occupancy(occ)
        if not value and new.has_unknown:  # painting free space marks it as known
            unk = new._unknown.copy()
            unk[c[:, 1], c[:, 0]] = False
            new = new.with_unknown(unk)
        if value and "clearance_cells" in self.__dict__:
            # Adding obstacles only lowers distances: new EDT = min(old EDT, distance to the new
            # cells), which is exact and cheap when few cells are added.
            new.__dict__["clearance_cells"] = _clearance_after_adding(self.clearance_cells, c)
        if value and "square_clearance_cells" in self.__dict__:
            sq = _square_clearance_after_adding(self.square_clearance_cells, c)  # exact, local
            sq.setflags(write=False)
            new.__dict__["square_clearance_cells"] = sq
        return new

    def with_obstacles(self, cells: Iterable[Sequence[int]] | np.ndarray) -> "GridMap":
        """A new grid with the given ``(x, y)`` cells made obstacles."""
        return self._edit(cells, True)

    def with_free(self, cells: Iterable[Sequence[int]] | np.ndarray) -> "GridMap":
        """A new grid with the given ``(x, y)`` cells made free."""
        return self._edit(cells, False)

    def toggled(self, cell: Sequence[int]) -> "GridMap":
        """A new grid with one cell's state flipped."""
        c = as_cell(cell)
        if not self.in_bounds(c):
            raise OffMap(f"cell {c} is off the map ({self.width} x {self.height})")
        return self._edit([c], not bool(self.occupancy[c[1], c[0]]))

    def __repr__(self) -> str:
        return (
            f"GridMap({self.width}x{self.height} cells, {self.resolution:g} m/cell, origin={self.origin}, "
            + (f"yaw={self.yaw_rad:g} rad, " if self.yaw_rad else "")
            + f"obstacles={self.obstacle_fraction:.1%}, "
            + (f"unknown={self.unknown_fraction:.1%}, " if self.has_unknown else "")
            + f"name={self.name!r})"
        )


def _ring_entropy(k: int) -> float:
    p = k / 8.0
    return 0.0 if k in (0, 8) else -(p * math.log2(p) + (1 - p) * math.log2(1 - p))


_ENTROPY_OF_COUNT = np.array([_ring_entropy(k) for k in range(9)])
"""Inner-ring entropy [bits] of a cell with k obstacle cells among its 8 neighbours."""


def _inner_ring_counts(occ: np.ndarray) -> np.ndarray:
    """``[H, W]`` uint8: obstacle cells among each cell's 8 neighbours (off-map counts as obstacle)."""
    pad = np.pad(np.asarray(occ, dtype=np.uint8), 1, constant_values=1)
    h, w = occ.shape
    out = np.zeros((h, w), np.uint8)
    for dy in (0, 1, 2):
        for dx in (0, 1, 2):
            if dy != 1 or dx != 1:
                out += pad[dy:dy + h, dx:dx + w]
    return out


def _square_clearance_after_adding(old: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """Exact :attr:`GridMap.square_clearance_cells` after adding obstacle ``cells`` to a grid whose
    field was ``old`` [cells]: ``min(old, distance to the new squares)``, the latter computed only
    in the window where it can be smaller than every old value."""
    h, w = old.shape
    top = float(old.max())  # every value is finite once there is one obstacle
    if not math.isfinite(top):  # no obstacle before: the new cells are all there is
        mask = np.zeros((h, w), bool)
        mask[cells[:, 1], cells[:, 0]] = True
        return square_clearance_cells(mask)
    r = int(math.ceil(top)) + 1
    x0, x1 = max(0, int(cells[:, 0].min()) - r), min(w, int(cells[:, 0].max()) + r + 1)
    y0, y1 = max(0, int(cells[:, 1].min()) - r), min(h, int(cells[:, 1].max()) + r + 1)
    mask = np.zeros((y1 - y0, x1 - x0), bool)
    mask[cells[:, 1] - y0, cells[:, 0] - x0] = True
    out = np.array(old, dtype=np.float64, copy=True)
    np.minimum(out[y0:y1, x0:x1], square_clearance_cells(mask), out=out[y0:y1, x0:x1])
    return out


def _clearance_after_adding(old: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """Exact EDT after adding obstacle ``cells`` to a grid whose EDT was ``old`` [cells]."""
    h, w = old.shape
    out = np.array(old, dtype=np.float64, copy=True)
    if len(cells) > 64:  # many cells: a full recompute is simpler and as fast
        mask = out == 0
        mask[cells[:, 1], cells[:, 0]] = True
        out = centre_edt_cells(mask)  # distance_transform_edt's values, faster
        out.setflags(write=False)
        return out
    finite = old[np.isfinite(old)]
    reach = float(finite.max()) if finite.size else float(max(h, w)) * _SQRT2
    for x, y in cells:
        r = int(math.ceil(min(reach, max(h, w) * _SQRT2)))
        x0, x1 = max(0, x - r), min(w, x + r + 1)
        y0, y1 = max(0, y - r), min(h, y + r + 1)
        yy, xx = np.mgrid[y0:y1, x0:x1]
        d = np.hypot(xx - x, yy - y)
        np.minimum(out[y0:y1, x0:x1], d, out=out[y0:y1, x0:x1])
    out.setflags(write=False)
    return out
