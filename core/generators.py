"""Seeded map generators: the paper's random grids and a coal-mine roadway map.

* :func:`random_map`: the random obstacle grids of the paper's Section 3 (30x30 to 200x200 cells,
  10 % obstacle density, start and goal kept free), with the start/goal pairs of Section 3.2.1
  (:func:`paper_start_goal`).
* :func:`tunnel_map`: an underground coal-mine roadway at a given resolution: a main roadway 4-6 m
  wide with irregular, smoothly varying walls, cross-cuts through to a parallel return roadway
  (the rock left between them is the pillars), a dead-end branch, parked equipment along the walls
  and rubble. All its dimensions are in :class:`TunnelParams`, in metres. The bundled default map
  (``assets/tunnel_default.yaml``) is ``tunnel_map(7)``.

Every generator takes an ``int`` seed or a ``numpy.random.Generator`` and is deterministic under it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy import ndimage

from .grid import GridMap, as_cell
from .params import param, validate_params

__all__ = [
    "random_map",
    "paper_start_goal",
    "PAPER_START_GOAL",
    "TunnelParams",
    "tunnel_map",
    "parse_size",
]

PAPER_START_GOAL: dict[int, tuple[tuple[int, int], tuple[int, int]]] = {
    30: ((3, 3), (28, 28)),
    50: ((3, 3), (48, 45)),
    100: ((3, 3), (95, 95)),
    200: ((3, 3), (195, 195)),
}
"""Start and goal cells ``(x, y)`` of the paper's Section 3.2.1 for each square map size."""


def _rng(seed) -> tuple[np.random.Generator, int | None]:
    """A Generator from an int seed (>= 0) or a Generator; also the int seed (None if given a Generator)."""
    if isinstance(seed, np.random.Generator):
        return seed, None
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)):
        raise ValueError(f"seed must be an int >= 0 or a numpy.random.Generator, got {seed!r}")
    if seed < 0:
        raise ValueError(f"seed must be >= 0, got {seed}")
    return np.random.default_rng(int(seed)), int(seed)


def parse_size(size: int | Sequence[int]) -> tuple[int, int]:
    """``size`` (an int N for N x N, or ``(W, H)``) as ``(W, H)``; ValueError unless both >= 1."""
    if isinstance(size, (int, np.integer)) and not isinstance(size, bool):
        w = h = int(size)
    else:
        try:
            w, h = (int(v) for v in size)  # type: ignore[union-attr]
        except (TypeError, ValueError):
            raise ValueError(f"size must be an int N (N x N cells) or (W, H), got {size!r}") from None
    if w < 1 or h < 1:
        raise ValueError(f"size must be at least 1 x 1 cells, got {w} x {h}")
    return w, h


def paper_start_goal(size: int | Sequence[int]) -> tuple[tuple[int, int], tuple[int, int]]:
    """The paper's start and goal cells for a map of ``size`` (Sec 3.2.1).

    30 -> (3, 3), (28, 28); 50 -> (3, 3), (48, 45); 100 -> (3, 3), (95, 95); 200 -> (3, 3),
    (195, 195). Any other size W x H: (3, 3), (W - 5, H - 5), or the corners (0, 0),
    (W - 1, H - 1) on maps smaller than 9 cells a side. The paper's coordinates are used as 0-based
    cells ``(x, y)`` (see docs/paper-notes.md, "Maps").
    """
    w, h = parse_size(size)
    if w == h and w in PAPER_START_GOAL:
        return PAPER_START_GOAL[w]
    if w >= 9 and h >= 9:
        return (3, 3), (w - 5, h - 5)
    return (0, 0), (w - 1, h - 1)


def random_map(
    size: int | Sequence[int],
    density: float,
    *,
    seed,
    keep_free: Sequence[Sequence[int]] | None = None,
    resolution: float = 1.0,
    name: str | None = None,
) -> GridMap:
    """A random obstacle grid as in the paper's Section 3: exactly ``round(density * W * H)`` obstacles.

    The obstacle cells are drawn uniformly without replacement from all cells except those in
    ``keep_free`` (default: the paper's start and goal for this size, :func:`paper_start_goal`),
    which stay free. ``density`` in [0, 1]; a density whose obstacle count exceeds the cells left is
    a ValueError. ``meta["start"]``/``meta["goal"]`` are set to the paper's pair by default, or to
    ``keep_free`` when it holds exactly two cells.
    """
    w, h = parse_size(size)
    d = float(density)
    if not (0.0 <= d <= 1.0):
        raise ValueError(f"density must be in [0, 1] (fraction of cells that are obstacles), got {density!r}")
    rng, int_seed = _rng(seed)
    start: tuple[int, int] | None
    goal: tuple[int, int] | None
    if keep_free is None:
        start, goal = paper_start_goal((w, h))
        kept = [start, goal]
    else:
        kept = [as_cell(c, name="keep_free cell") for c in keep_free]
        start, goal = (kept[0], kept[1]) if len(kept) == 2 else (None, None)
    for c in kept:
        if not (0 <= c[0] < w and 0 <= c[1] < h):
            raise ValueError(f"keep_free cell {c} is off the {w} x {h} map")
    n_cells = w * h
    n_obst = int(math.floor(d * n_cells + 0.5))  # round half up, not to even
    kept_flat = np.unique(np.array([c[1] * w + c[0] for c in kept], dtype=np.int64))
    candidates = np.setdiff1d(np.arange(n_cells, dtype=np.int64), kept_flat, assume_unique=True)
    if n_obst > candidates.size:
        raise ValueError(
            f"density {d} asks for {n_obst} obstacles but only {candidates.size} cells of the "
            f"{w} x {h} map may hold one ({len(kept_flat)} kept free)"
        )
    chosen = rng.choice(candidates, size=n_obst, replace=False) if n_obst else np.empty(0, np.int64)
    occ = np.zeros(n_cells, dtype=bool)
    occ[chosen] = True
    label = name if name is not None else f"random:{w}x{h}:{d:g}:{int_seed if int_seed is not None else 'rng'}"
    meta: dict = {
        "generator": {"kind": "random", "size": [w, h], "density": d, "seed": int_seed, "obstacles": n_obst},
    }
    if start is not None:
        meta["start"], meta["goal"] = start, goal
    return GridMap(occ.reshape(h, w), resolution=resolution, origin=(0.0, 0.0), name=label, meta=meta)


# ---------------------------------------------------------------------------------------------
# Coal-mine roadway
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TunnelParams:
    """Dimensions of a generated coal-mine roadway map [m]. Defaults: a 40 m x 20 m panel at 0.2 m/cell.

    Layout (map frame, x along the roadway): a main roadway along y = ``roadway_centre_y_m``, a
    parallel return roadway along y = ``return_centre_y_m``, cross-cuts between them every
    ``crosscut_spacing_m`` (the rock blocks between roadways and cross-cuts are the pillars), and
    ``branch_count`` branches leaving the main roadway's other side and running off the map. Every
    wall is smooth noise (a long wave plus short roughness) so that each passage's wall-to-wall width
    always stays within its ``*_width_min_m``..``*_width_max_m`` range.
    """

    resolution: float = param(
        0.2, unit="m/cell", lo=1e-4, hi=1.0,
        doc="""Cell size [m/cell]. 0.2 m gives 200 x 100 cells for the default 40 m x 20 m.""")
    length_m: float = param(
        40.0, unit="m", lo=10.0, hi=100_000.0,
        doc="""Map extent along the roadway (x) [m]. The roadways run off both ends. At most 100 km (the
        map is also held to the cell cap of :mod:`core.io.limits`).""")
    height_m: float = param(
        20.0, unit="m", lo=0.0, lo_open=True, hi=10_000.0,
        doc="""Map extent across the roadway (y) [m]. At most 10 km. Must hold both roadways with rock around them.""")
    roadway_width_min_m: float = param(
        4.0, unit="m", lo=0.0, lo_open=True, hi=1000.0,
        doc="""Narrowest main-roadway width, wall to wall [m]. Ours: 4-6 m, a typical coal-mine roadway.""")
    roadway_width_max_m: float = param(
        6.0, unit="m", lo="roadway_width_min_m", hi=1000.0,
        doc="""Widest main-roadway width, wall to wall [m].""")
    roadway_centre_y_m: float = param(6.5, unit="m", lo=0.0, hi=10_000.0, doc="""Mean y of the main roadway's centreline [m].""")
    meander_m: float = param(1.0, unit="m", lo=0.0, hi=1000.0, doc="""Amplitude of the roadways' centreline wander [m].""")
    meander_wavelength_m: float = param(
        24.0, unit="m", lo=0.1, hi=1e6,
        doc="""Wavelength of the centreline wander [m].""")
    wall_wavelength_m: float = param(
        8.0, unit="m", lo=0.1, hi=1e6,
        doc="""Wavelength of each wall's slow width variation [m].""")
    wall_roughness_m: float = param(
        0.2, unit="m", lo=0.0, hi=250.0,
        doc="""Amplitude of each wall's short-scale roughness [m]. >= 0 and <= (max - min) / 4 of every
        passage's width range (the rest of that quarter is the slow wave).""")
    roughness_wavelength_m: float = param(
        1.2, unit="m", lo=0.1, hi=1e6,
        doc="""Wavelength of the wall roughness [m].""")
    return_roadway: bool = param(True, doc="""Whether to cut the parallel return roadway (and the cross-cuts to it).""")
    return_centre_y_m: float = param(15.5, unit="m", lo=0.0, hi=10_000.0, doc="""Mean y of the return roadway's centreline [m].""")
    return_width_min_m: float = param(
        4.0, unit="m", lo=0.0, lo_open=True, hi=1000.0,
        doc="""Narrowest return-roadway width [m].""")
    return_width_max_m: float = param(
        5.0, unit="m", lo="return_width_min_m", hi=1000.0,
        doc="""Widest return-roadway width [m].""")
    crosscut_spacing_m: float = param(
        14.0, unit="m", lo=1.0, hi=1e6,
        doc="""Distance between neighbouring cross-cuts [m]. floor(length / spacing) cross-cuts, centred. At
        least 1 m (cross-cuts are metres wide), and at most 10 000 cross-cuts in all.""")
    crosscut_jitter_m: float = param(
        1.5, unit="m", lo=0.0, hi=1000.0,
        doc="""Random shift of each cross-cut along x, uniform in +-jitter [m].""")
    crosscut_width_min_m: float = param(
        4.0, unit="m", lo=0.0, lo_open=True, hi=1000.0,
        doc="""Narrowest cross-cut (and branch) width [m].""")
    crosscut_width_max_m: float = param(
        5.0, unit="m", lo="crosscut_width_min_m", hi=1000.0,
        doc="""Widest cross-cut (and branch) width [m].""")
    crosscut_meander_m: float = param(
        0.3, unit="m", lo=0.0, hi=1000.0,
        doc="""Amplitude of a cross-cut's centreline wander [m].""")
    branch_count: int = param(
        1, lo=0, hi=10_000,
        doc="""Branches leaving the main roadway away from the return roadway, between cross-cuts. In [0,
        10 000] (there is at most one between two cross-cuts).""")
    equipment_count: int = param(
        3, lo=0, hi=1_000,
        doc="""Parked machines (rectangles against a roadway wall). Fewer if they do not fit. In [0, 1000]:
        each is up to 50 placement attempts against every machine placed before.""")
    equipment_length_min_m: float = param(
        2.0, unit="m", lo=0.0, lo_open=True, hi=1000.0,
        doc="""Shortest machine along the roadway [m].""")
    equipment_length_max_m: float = param(
        4.0, unit="m", lo="equipment_length_min_m", hi=1000.0,
        doc="""Longest machine along the roadway [m].""")
    equipment_depth_min_m: float = param(
        1.0, unit="m", lo=0.0, lo_open=True, hi=1000.0,
        doc="""Narrowest machine across the roadway [m].""")
    equipment_depth_max_m: float = param(
        1.5, unit="m", lo="equipment_depth_min_m", hi=1000.0,
        doc="""Widest machine across the roadway [m]. >= min, and < roadway_width_min_m - min_passage_m.""")
    rubble_count: int = param(
        10, lo=0, hi=10_000,
        doc="""Rubble heaps (blobs of 2-4 overlapping discs). In [0, 10 000]: each is up to 50 placement
        attempts (10 000 heaps take seconds).""")
    rubble_radius_min_m: float = param(
        0.15, unit="m", lo=0.0, lo_open=True, hi=100.0,
        doc="""Smallest disc radius of a rubble heap [m].""")
    rubble_radius_max_m: float = param(
        0.4, unit="m", lo="rubble_radius_min_m", hi=100.0,
        doc="""Largest disc radius of a rubble heap [m].""")
    rubble_wall_offset_m: float = param(
        2.0, unit="m", lo=0.0, hi=1000.0,
        doc="""Rubble heaps lie within this distance of a wall [m] (2 m reaches the middle of a 4 m roadway).""")
    end_margin_m: float = param(
        1.5, unit="m", lo=0.0, hi=50_000.0,
        doc="""Start and goal lie this far from the map's left and right ends, on a roadway centreline [m].""")
    goal_in_return_roadway: bool = param(
        True,
        doc="""Put the goal in the return roadway (the path must then turn through a cross-cut, past pillar
        corners) rather than at the far end of the main roadway. Ignored without a return roadway.""")
    keepout_m: float = param(
        2.5, unit="m", lo=0.5, hi=1000.0,
        doc="""No equipment or rubble within this distance of the start or the goal [m].""")
    min_passage_m: float = param(
        1.2, unit="m", lo=0.0, lo_open=True, hi=1000.0,
        doc="""If equipment and rubble cut the start from the goal, a band this wide is cleared along the
        main centreline [m].""")

    def grid_size(self) -> tuple[int, int]:
        """``(width, height)`` [cells] of the map these parameters give (length and height over
        the resolution), known before anything is generated."""
        return int(round(self.length_m / self.resolution)), int(round(self.height_m / self.resolution))

    def __post_init__(self) -> None:
        def check(name: str, ok: bool, rule: str) -> None:
            if not ok:
                raise ValueError(f"TunnelParams.{name} = {getattr(self, name)!r}: must be {rule}")

        validate_params(self)
        quarter = min(
            (self.roadway_width_max_m - self.roadway_width_min_m) / 4,
            (self.crosscut_width_max_m - self.crosscut_width_min_m) / 4,
            (self.return_width_max_m - self.return_width_min_m) / 4 if self.return_roadway else math.inf,
        )
        check("wall_roughness_m", self.wall_roughness_m <= quarter + 1e-12,
              f"<= a quarter of the narrowest width range ({quarter:g} m) so widths stay in range")
        check("equipment_depth_max_m", self.equipment_depth_max_m < self.roadway_width_min_m - self.min_passage_m,
              f"< roadway_width_min_m - min_passage_m ({self.roadway_width_min_m - self.min_passage_m:g} m)")
        main_lo = self.roadway_centre_y_m - self.meander_m - self.roadway_width_max_m / 2
        main_hi = self.roadway_centre_y_m + self.meander_m + self.roadway_width_max_m / 2
        check("roadway_centre_y_m", main_lo >= 0.5, f"at least meander_m + roadway_width_max_m / 2 + 0.5 = "
              f"{self.meander_m + self.roadway_width_max_m / 2 + 0.5:g} m from the map's bottom edge")
        top = self.height_m - 0.5
        if self.return_roadway:
            ret_lo = self.return_centre_y_m - self.meander_m - self.return_width_max_m / 2
            ret_hi = self.return_centre_y_m + self.meander_m + self.return_width_max_m / 2
            check("return_centre_y_m", ret_lo >= main_hi + 1.0,
                  f"far enough above the main roadway to leave >= 1 m of pillar (its lowest wall {ret_lo:g} m "
                  f"vs the main roadway's highest {main_hi:g} m)")
            check("return_centre_y_m", ret_hi <= top, f"at least {ret_hi - self.return_centre_y_m + 0.5:g} m below the map's top edge")
        else:
            check("roadway_centre_y_m", main_hi <= top, "low enough to leave 0.5 m of rock below the map's top edge")
        check("end_margin_m", 2 * self.end_margin_m < self.length_m - 1.0, "less than half the map length")
        n_cc = self.length_m // self.crosscut_spacing_m
        check("crosscut_spacing_m", n_cc <= MAX_CROSSCUTS,
              f"at least length_m / {MAX_CROSSCUTS} = {self.length_m / MAX_CROSSCUTS:g} m (at most {MAX_CROSSCUTS} "
              f"cross-cuts; this gives {n_cc:.0f})")


MAX_CROSSCUTS = 10_000
"""Most cross-cuts of one tunnel map (``length_m // crosscut_spacing_m``); each is a passage of its
own noise and a block of cells."""


def _cols(xs: np.ndarray, lo: float, hi: float, res: float) -> slice:
    """The columns whose centres ``xs`` may lie in ``[lo, hi]`` [m], with a cell of slack on each
    side: every cell outside the slice is farther than half a cell from the interval, so an
    elementwise test on the slice gives the same cells as on the whole map."""
    n = len(xs)
    a = int(np.clip(math.floor(lo / res - 0.5) - 1, 0, n))
    b = int(np.clip(math.ceil(hi / res - 0.5) + 2, 0, n))
    return slice(a, max(a, b))


def _noise(rng: np.random.Generator, t: np.ndarray, wavelength: float) -> np.ndarray:
    """Smooth value noise in [-1, 1] along ``t`` [m]: PCHIP through uniform knots half a wavelength apart.

    PCHIP never overshoots its knot values, so the result provably stays in [-1, 1].
    """
    from scipy.interpolate import PchipInterpolator

    step = wavelength / 2.0
    t0 = float(t.min()) - rng.uniform(0.0, step) - step
    n = int(math.ceil((float(t.max()) - t0) / step)) + 3
    knots = t0 + step * np.arange(n)
    values = rng.uniform(-1.0, 1.0, size=n)
    return np.clip(PchipInterpolator(knots, values)(t), -1.0, 1.0)


class _Passage:
    """A straight passage with noisy walls: along axis ``s`` (x for roadways, y for cross-cuts).

    ``centre(s)`` is the centreline's cross coordinate; ``lo(s)``/``hi(s)`` the two walls. Each wall
    is ``centre +- (mid / 2 + slow * wave + rough * roughness)`` with ``slow + rough = (max - min) / 4``,
    so ``hi - lo`` stays within [min, max].
    """

    def __init__(self, rng, s: np.ndarray, centre0: float, meander: float, width_min: float, width_max: float, p: TunnelParams):
        quarter = (width_max - width_min) / 4.0
        rough = min(p.wall_roughness_m, quarter)
        slow = quarter - rough
        mid = (width_min + width_max) / 2.0
        self.s = s
        self.centre = centre0 + meander * _noise(rng, s, p.meander_wavelength_m)
        half_lo = mid / 2 + slow * _noise(rng, s, p.wall_wavelength_m) + rough * _noise(rng, s, p.roughness_wavelength_m)
        half_hi = mid / 2 + slow * _noise(rng, s, p.wall_wavelength_m) + rough * _noise(rng, s, p.roughness_wavelength_m)
        self.lo = self.centre - half_lo
        self.hi = self.centre + half_hi


def tunnel_map(seed, *, params: TunnelParams = TunnelParams(), name: str | None = None, **overrides) -> GridMap:
    """A coal-mine roadway map (see :class:`TunnelParams`), deterministic under ``seed``.

    Keyword ``overrides`` replace fields of ``params`` (``tunnel_map(7, resolution=0.1)``).
    ``meta["start"]``/``meta["goal"]`` hold cells near the left end of the main roadway and the
    right end of the return roadway (or of the main one: ``goal_in_return_roadway``), on the
    centrelines, each with >= 0.5 m clearance and connected to the other (checked with
    ``scipy.ndimage.label`` on 4-connected free cells; if equipment or rubble cut them apart, a
    ``min_passage_m`` band is cleared along every centreline and ``meta["tunnel"]["carved"]`` is True).
    ``meta["tunnel"]`` also records the features: cross-cut, branch and equipment positions [m].
    """
    p = params
    if overrides:
        bad = sorted(set(overrides) - {f.name for f in dataclasses.fields(TunnelParams)})
        if bad:
            raise ValueError(f"unknown TunnelParams field(s) {', '.join(bad)}")
        p = dataclasses.replace(p, **overrides)
    rng, int_seed = _rng(seed)
    r_main, r_ret, r_cc, r_eq, r_rub = rng.spawn(5)

    res = p.resolution
    w, h = p.grid_size()
    from .limits import check_cells

    check_cells(w, h, what=f"tunnel map ({p.length_m:g} m x {p.height_m:g} m at {res:g} m/cell)")
    xs = (np.arange(w) + 0.5) * res
    ys = (np.arange(h) + 0.5) * res
    X, Y = np.meshgrid(xs, ys)  # [H, W]

    # Roadways: the walls are functions of x.
    main = _Passage(r_main, xs, p.roadway_centre_y_m, p.meander_m, p.roadway_width_min_m, p.roadway_width_max_m, p)
    free = (Y >= main.lo[None, :]) & (Y <= main.hi[None, :])
    ret = None
    if p.return_roadway:
        ret = _Passage(r_ret, xs, p.return_centre_y_m, p.meander_m, p.return_width_min_m, p.return_width_max_m, p)
        free |= (Y >= ret.lo[None, :]) & (Y <= ret.hi[None, :])

    # Cross-cuts (main <-> return) and branches (main -> off the map's bottom): walls are functions of y.
    n_cc = max(1, int(p.length_m // p.crosscut_spacing_m))
    cc_x = [p.length_m / 2 + (k - (n_cc - 1) / 2) * p.crosscut_spacing_m for k in range(n_cc)]
    cc_x = [x + r_cc.uniform(-p.crosscut_jitter_m, p.crosscut_jitter_m) for x in cc_x]
    if p.return_roadway:
        br_x = [(a + b) / 2 for a, b in zip([0.0] + cc_x, cc_x + [p.length_m])][1:-1] or [p.length_m / 2]
    else:
        br_x = list(cc_x)
        cc_x = []
    br_x = br_x[: p.branch_count]
    junctions: list[list[float]] = []
    crosscuts, branches = [], []
    cuts: list[tuple[_Passage, int]] = []  # cross-cut passages and their junction column
    for kind, xs_k in (("crosscut", cc_x), ("branch", br_x)):
        for xk in xs_k:
            cut = _Passage(r_cc, ys, xk, p.crosscut_meander_m, p.crosscut_width_min_m, p.crosscut_width_max_m, p)
            i = int(np.clip(round(xk / res - 0.5), 0, w - 1))
            cc = _cols(xs, float(cut.lo.min()), float(cut.hi.max()), res)  # the only columns it can open
            Yc, Xc = Y[:, cc], X[:, cc]
            if kind == "crosscut":
                assert ret is not None
                span = (Yc >= main.centre[i]) & (Yc <= ret.centre[i])
                crosscuts.append(round(xk, 3))
                cuts.append((cut, i))
            else:
                span = Yc <= main.centre[i]
                branches.append(round(xk, 3))
            free[:, cc] |= span & (Xc >= cut.lo[:, None]) & (Xc <= cut.hi[:, None])
            junctions.append([round(float(cut.lo.min()), 3), round(float(cut.hi.max()), 3)])
    rock = ~free

    # Start and goal on the main centreline near each end.
    def cell_at(road: _Passage, x_m: float) -> tuple[int, int]:
        i = int(np.clip(math.floor(x_m / res), 0, w - 1))
        j = int(np.clip(math.floor(road.centre[i] / res), 0, h - 1))
        return (i, j)

    goal_road = ret if (ret is not None and p.goal_in_return_roadway) else main
    start, goal = cell_at(main, p.end_margin_m), cell_at(goal_road, p.length_m - p.end_margin_m)
    ends_m = np.array([[(c[0] + 0.5) * res, (c[1] + 0.5) * res] for c in (start, goal)])

    def near_ends(x0, y0, x1, y1, margin):
        """True if the box [x0, x1] x [y0, y1] comes within ``margin`` of the start or goal."""
        dx = np.maximum(0.0, np.maximum(x0 - ends_m[:, 0], ends_m[:, 0] - x1))
        dy = np.maximum(0.0, np.maximum(y0 - ends_m[:, 1], ends_m[:, 1] - y1))
        return bool((np.hypot(dx, dy) < margin).any())

    # Parked equipment: rectangles against a roadway wall, clear of junctions and of each other.
    clutter = np.zeros_like(rock)
    equipment: list[list[float]] = []
    roadways = [main] + ([ret] if ret is not None else [])
    spans: list[tuple[int, float, float]] = []  # (roadway index, x0, x1) of placed machines
    for _ in range(p.equipment_count):
        for _attempt in range(50):
            k = 0 if (ret is None or r_eq.uniform() < 0.7) else 1
            road = roadways[k]
            length = r_eq.uniform(p.equipment_length_min_m, p.equipment_length_max_m)
            depth = r_eq.uniform(p.equipment_depth_min_m, p.equipment_depth_max_m)
            x0 = r_eq.uniform(0.5, p.length_m - 0.5 - length)
            x1 = x0 + length
            lower = bool(r_eq.uniform() < 0.5)
            if any(x0 < b + 0.5 and x1 > a - 0.5 for a, b in junctions):
                continue
            if any(kk == k and x0 < b + 1.0 and x1 > a - 1.0 for kk, a, b in spans):
                continue
            cols = slice(int(x0 / res), int(math.ceil(x1 / res)))
            if lower:
                y0 = float(road.lo[cols].mean())
                y1 = y0 + depth
            else:
                y1 = float(road.hi[cols].mean())
                y0 = y1 - depth
            if near_ends(x0, y0, x1, y1, p.keepout_m):
                continue
            bc, br = _cols(xs, x0, x1, res), _cols(ys, y0, y1, res)
            clutter[br, bc] |= (X[br, bc] >= x0) & (X[br, bc] <= x1) & (Y[br, bc] >= y0) & (Y[br, bc] <= y1)
            spans.append((k, x0, x1))
            equipment.append([round(x0, 3), round(y0, 3), round(x1, 3), round(y1, 3)])
            break

    # Rubble: blobs of overlapping discs near a wall of any roadway.
    rubble = 0
    for _ in range(p.rubble_count):
        for _attempt in range(50):
            road = roadways[int(r_rub.integers(len(roadways)))]
            xc = r_rub.uniform(0.0, p.length_m)
            i = int(np.clip(xc / res, 0, w - 1))
            off = r_rub.uniform(0.0, p.rubble_wall_offset_m)
            yc = road.lo[i] + off if r_rub.uniform() < 0.5 else road.hi[i] - off
            n_disc = int(r_rub.integers(2, 5))
            radii = r_rub.uniform(p.rubble_radius_min_m, p.rubble_radius_max_m, size=n_disc)
            offsets = r_rub.normal(0.0, 1.0, size=(n_disc, 2)) * radii[:, None]
            reach = float((np.hypot(*offsets.T) + radii).max())
            if near_ends(xc, yc, xc, yc, p.keepout_m + reach):
                continue
            for (ox, oy), r in zip(offsets, radii):
                bc, br = _cols(xs, xc + ox - r, xc + ox + r, res), _cols(ys, yc + oy - r, yc + oy + r, res)
                Xb, Yb = X[br, bc], Y[br, bc]
                clutter[br, bc] |= (Xb - xc - ox) ** 2 + (Yb - yc - oy) ** 2 <= r * r
            rubble += 1
            break

    occ = rock | clutter
    # Start/goal clearance >= 0.5 m and connectivity (4-connected, valid for every move set).
    carved = False
    labels, _ = ndimage.label(~occ)
    if labels[start[1], start[0]] == 0 or labels[start[1], start[0]] != labels[goal[1], goal[0]]:
        # Clear a band along every centreline (roadways, and cross-cuts between the two roadway
        # centrelines). Centrelines are >= 2 m from rock by construction, so only clutter goes.
        half = p.min_passage_m / 2
        band = np.zeros_like(rock)
        for road in roadways:
            band |= np.abs(Y - road.centre[None, :]) <= half
        for cut, i in cuts:
            assert ret is not None  # a cross-cut joins the main and the return roadway
            band |= (np.abs(X - cut.centre[:, None]) <= half) & (Y >= main.centre[i]) & (Y <= ret.centre[i])
        occ = occ & ~(band & ~rock)
        carved = True
        labels, _ = ndimage.label(~occ)
        if labels[start[1], start[0]] == 0 or labels[start[1], start[0]] != labels[goal[1], goal[0]]:  # pragma: no cover
            raise RuntimeError("tunnel_map: start and goal are not connected after carving (a generator bug)")

    label = name if name is not None else (f"tunnel:{int_seed}" if int_seed is not None else "tunnel:rng")
    meta = {
        "start": start,
        "goal": goal,
        "generator": {"kind": "tunnel", "seed": int_seed, "params": dataclasses.asdict(p)},
        "tunnel": {
            "main_centre_y_m": p.roadway_centre_y_m,
            "crosscuts_x_m": crosscuts,
            "branches_x_m": branches,
            "junctions_x_m": junctions,
            "equipment_boxes_m": equipment,
            "rubble_heaps": rubble,
            "carved": carved,
        },
    }
    grid = GridMap(occ, resolution=res, origin=(0.0, 0.0), name=label, meta=meta)
    for key, c in (("start", start), ("goal", goal)):
        if grid.clearance_m[c[1], c[0]] < 0.5:  # pragma: no cover - guaranteed by keepout_m >= 0.5
            raise RuntimeError(f"tunnel_map: {key} {c} has clearance {grid.clearance_m[c[1], c[0]]:.2f} m < 0.5 m")
    return grid
