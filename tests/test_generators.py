"""core.generators: the paper's random maps and the coal-mine roadway generator.

Properties: determinism under a seed, exact obstacle counts, kept-free cells, start/goal
connectivity (scipy.ndimage.label), wall-to-wall widths inside the configured range.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import ndimage

from spraypath.core.generators import PAPER_START_GOAL, TunnelParams, paper_start_goal, random_map, tunnel_map
from spraypath.core.io import load_map


# --------------------------------------------------------------------------- random maps (paper Sec 3)
def test_paper_start_goal_pairs():
    assert paper_start_goal(30) == ((3, 3), (28, 28))
    assert paper_start_goal(50) == ((3, 3), (48, 45))
    assert paper_start_goal(100) == ((3, 3), (95, 95))
    assert paper_start_goal(200) == ((3, 3), (195, 195))
    assert paper_start_goal(500) == ((3, 3), (495, 495))
    assert paper_start_goal((60, 40)) == ((3, 3), (55, 35))
    assert paper_start_goal((30, 50)) == ((3, 3), (25, 45))  # not square: the generic rule
    assert paper_start_goal(4) == ((0, 0), (3, 3))


@pytest.mark.parametrize("size", sorted(PAPER_START_GOAL))
def test_paper_sizes_at_ten_percent(size):
    g = random_map(size, 0.1, seed=1)
    start, goal = PAPER_START_GOAL[size]
    assert g.shape == (size, size) and g.occupancy.sum() == round(0.1 * size * size)
    assert g.meta["start"] == start and g.meta["goal"] == goal
    assert not g.occupancy[start[1], start[0]] and not g.occupancy[goal[1], goal[0]]


@settings(max_examples=60, deadline=None)
@given(w=st.integers(1, 60), h=st.integers(1, 60), density=st.floats(0.0, 1.0), seed=st.integers(0, 2**32))
def test_density_is_exact_and_kept_cells_stay_free(w, h, density, seed):
    start, goal = paper_start_goal((w, h))
    kept = {start, goal}
    n = math.floor(density * (w * h) + 0.5)  # as random_map rounds: density times the cell count
    if n > w * h - len(kept):
        with pytest.raises(ValueError, match="obstacles but only"):
            random_map((w, h), density, seed=seed)
        return
    g = random_map((w, h), density, seed=seed)
    assert int(g.occupancy.sum()) == n
    for x, y in kept:
        assert not g.occupancy[y, x]
    assert g.meta["generator"]["obstacles"] == n


def test_deterministic_under_seed_and_generator():
    a = random_map(100, 0.2, seed=3)
    assert np.array_equal(a.occupancy, random_map(100, 0.2, seed=3).occupancy)
    assert not np.array_equal(a.occupancy, random_map(100, 0.2, seed=4).occupancy)
    b = random_map(100, 0.2, seed=np.random.default_rng(3))
    c = random_map(100, 0.2, seed=np.random.default_rng(3))
    assert np.array_equal(b.occupancy, c.occupancy) and b.meta["generator"]["seed"] is None


def test_keep_free_custom_cells_and_meta():
    cells = [(0, 0), (9, 9), (5, 5)]
    g = random_map(10, 0.9, seed=0, keep_free=cells)
    assert g.occupancy.sum() == 90 and not any(g.occupancy[y, x] for x, y in cells)
    assert "start" not in g.meta  # three cells: not a start/goal pair
    g = random_map(10, 0.5, seed=0, keep_free=[(1, 2), (7, 8)])
    assert g.meta["start"] == (1, 2) and g.meta["goal"] == (7, 8)
    assert random_map(10, 1.0, seed=0, keep_free=[]).occupancy.all()


def test_obstacles_are_uniform_over_the_other_cells():
    # Every non-kept cell of a 6 x 6 map is an obstacle with probability 4/34 (36 * 0.1 -> 4 obstacles).
    counts = np.zeros((6, 6))
    trials = 3000
    for s in range(trials):
        counts += random_map(6, 0.1, seed=s, keep_free=[(0, 0), (5, 5)]).occupancy
    freq = counts / trials
    assert freq[0, 0] == 0 and freq[5, 5] == 0
    others = np.delete(freq.ravel(), [0, 35])
    sigma = math.sqrt((4 / 34) * (1 - 4 / 34) / trials)
    assert np.abs(others - 4 / 34).max() < 5 * sigma
    assert counts.sum() == 4 * trials


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(size=10, density=1.2, seed=0), "density must be in"),
        (dict(size=10, density=float("nan"), seed=0), "density must be in"),
        (dict(size=0, density=0.1, seed=0), "at least 1 x 1"),
        (dict(size=10, density=0.1, seed=-1), "seed must be >= 0"),
        (dict(size=10, density=0.1, seed=1.5), "seed must be an int"),
        (dict(size=10, density=0.1, seed=True), "seed must be an int"),
        (dict(size=10, density=0.1, seed=0, keep_free=[(10, 0)]), "off the 10 x 10 map"),
        (dict(size=10, density=0.1, seed=0, resolution=-1.0), "resolution"),
    ],
)
def test_random_map_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        random_map(**kwargs)


# --------------------------------------------------------------------------- coal-mine roadway
def _connected(grid, a, b) -> bool:
    labels, _ = ndimage.label(~grid.occupancy)  # 4-connected
    return labels[a[1], a[0]] != 0 and labels[a[1], a[0]] == labels[b[1], b[0]]


def _runs(column: np.ndarray) -> list[tuple[int, int]]:
    """Maximal runs of True in a 1-D bool array as [start, end) pairs."""
    d = np.diff(np.concatenate([[0], column.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def _plain_columns(grid) -> list[int]:
    """Columns whose cell centres lie outside every cross-cut/branch junction (+1 cell)."""
    res = grid.resolution
    xs = (np.arange(grid.width) + 0.5) * res
    bad = np.zeros(grid.width, bool)
    for a, b in grid.meta["tunnel"]["junctions_x_m"]:
        bad |= (xs >= a - res) & (xs <= b + res)
    return list(np.flatnonzero(~bad))


def test_default_tunnel_is_200_by_100_at_0_2_m_and_deterministic():
    g = tunnel_map(7)
    assert (g.width, g.height) == (200, 100) and g.resolution == 0.2 and g.origin == (0.0, 0.0)
    assert np.array_equal(g.occupancy, tunnel_map(7).occupancy) and g.meta == tunnel_map(7).meta
    assert not np.array_equal(g.occupancy, tunnel_map(8).occupancy)
    a, b = tunnel_map(np.random.default_rng(5)), tunnel_map(np.random.default_rng(5))
    assert np.array_equal(a.occupancy, b.occupancy) and a.meta["generator"]["seed"] is None
    assert g.name == "tunnel:7" and g.meta["generator"]["params"] == dataclasses.asdict(TunnelParams())


@pytest.mark.parametrize("seed", range(12))
def test_start_goal_free_clear_and_connected(seed):
    g = tunnel_map(seed)
    start, goal = g.meta["start"], g.meta["goal"]
    for x, y in (start, goal):
        assert g.is_free((x, y)) and g.clearance_m[y, x] >= 0.5
    assert start[0] * g.resolution < 3.0 and (g.width - goal[0]) * g.resolution < 3.0  # near the ends
    assert _connected(g, start, goal)


def test_goal_in_the_return_roadway_or_the_main_one():
    g = tunnel_map(4)
    p = TunnelParams()
    gy = (g.meta["goal"][1] + 0.5) * g.resolution
    sy = (g.meta["start"][1] + 0.5) * g.resolution
    assert abs(gy - p.return_centre_y_m) <= p.meander_m + g.resolution
    assert abs(sy - p.roadway_centre_y_m) <= p.meander_m + g.resolution
    h = tunnel_map(4, goal_in_return_roadway=False)
    assert abs((h.meta["goal"][1] + 0.5) * h.resolution - p.roadway_centre_y_m) <= p.meander_m + h.resolution
    assert h.meta["goal"][0] == g.meta["goal"][0] and _connected(h, h.meta["start"], h.meta["goal"])


def test_heavy_clutter_is_carved_open():
    # Many machines and rubble heaps: some seeds block the roadway; the generator must clear a band.
    carved = 0
    for seed in range(4):
        g = tunnel_map(seed, rubble_count=200, rubble_wall_offset_m=3.0, rubble_radius_max_m=0.8, equipment_count=8)
        assert _connected(g, g.meta["start"], g.meta["goal"])
        for x, y in (g.meta["start"], g.meta["goal"]):
            assert g.clearance_m[y, x] >= 0.5
        carved += g.meta["tunnel"]["carved"]
    assert carved >= 1  # the carving path was exercised


@pytest.mark.parametrize("seed", [0, 7, 21])
@pytest.mark.parametrize("resolution", [0.1, 0.2])
def test_roadway_widths_stay_in_range(seed, resolution):
    """Walls only (no equipment/rubble): each plain column holds the main roadway (4-6 m) and the
    return roadway (4-5 m), wall to wall, to within one cell."""
    p = TunnelParams(resolution=resolution)
    g = tunnel_map(seed, params=p, equipment_count=0, rubble_count=0)
    res = g.resolution
    for i in _plain_columns(g):
        runs = _runs(~g.occupancy[:, i])
        assert len(runs) == 2, (i, runs)
        (m0, m1), (r0, r1) = runs
        assert p.roadway_width_min_m - res - 1e-9 <= (m1 - m0) * res <= p.roadway_width_max_m + res + 1e-9
        assert p.return_width_min_m - res - 1e-9 <= (r1 - r0) * res <= p.return_width_max_m + res + 1e-9
        assert r0 > m1  # a pillar between them


def test_main_roadway_free_width_from_the_clearance_field():
    """On the full default map, the free width across the main roadway (twice the largest clearance
    in a column, plus the cell itself) never exceeds 6 m and is >= 4 m in most plain columns."""
    g = tunnel_map(7)
    res = g.resolution
    start_row = g.meta["start"][1]
    widths = []
    for i in _plain_columns(g):
        runs = [r for r in _runs(~g.occupancy[:, i]) if r[0] < g.height / 2]  # main roadway half
        lo, hi = min(r[0] for r in runs), max(r[1] for r in runs)
        widths.append(2 * g.clearance_m[lo:hi, i].max() + res)
    widths = np.array(widths)
    assert widths.max() <= 6.0 + 2 * res
    assert np.median(widths) >= 4.0 - 2 * res
    assert g.clearance_m[start_row, g.meta["start"][0]] >= 2.0 - res  # start on the centreline


def test_crosscuts_pillars_equipment_and_rubble_exist():
    g = tunnel_map(7)
    t = g.meta["tunnel"]
    assert len(t["crosscuts_x_m"]) == 2 and len(t["branches_x_m"]) == 1
    walls = tunnel_map(7, equipment_count=0, rubble_count=0)
    # Each cross-cut joins main and return roadway: a free vertical run through both centrelines.
    for xk in t["crosscuts_x_m"]:
        col = ~walls.occupancy[:, int(xk / g.resolution)]
        run = [r for r in _runs(col) if r[0] * g.resolution < 6.5 < r[1] * g.resolution]
        assert run and run[0][1] * g.resolution > 15.5
    # Pillars: rock blocks that touch no map edge (the one between the two cross-cuts).
    labels, n = ndimage.label(walls.occupancy)
    edge = set(labels[0]) | set(labels[-1]) | set(labels[:, 0]) | set(labels[:, -1])
    inner = [k for k in range(1, n + 1) if k not in edge]
    assert len(inner) >= 1
    assert max((labels == k).sum() for k in inner) * g.resolution**2 > 20.0  # m^2: a real pillar
    # Equipment boxes are obstacles, inside the map, and sit against a wall (rock next to them).
    assert len(t["equipment_boxes_m"]) == 3
    for x0, y0, x1, y1 in t["equipment_boxes_m"]:
        cx, cy = g.world_to_cell([(x0 + x1) / 2, (y0 + y1) / 2])
        assert g.occupancy[cy, cx] and not walls.occupancy[cy, cx]
        assert 1.0 <= y1 - y0 <= 1.5 and 2.0 <= x1 - x0 <= 4.0
    assert t["rubble_heaps"] == 10
    clutter = g.occupancy & ~walls.occupancy
    assert clutter.sum() > 0


def test_resolution_scales_the_grid_not_the_layout():
    coarse, fine = tunnel_map(3), tunnel_map(3, resolution=0.1)
    assert fine.shape == (2 * coarse.height, 2 * coarse.width)
    assert fine.meta["tunnel"]["crosscuts_x_m"] == coarse.meta["tunnel"]["crosscuts_x_m"]
    # Same metric layout: the fine map, downsampled 2x2 (any cell obstacle), mostly matches.
    down = fine.occupancy.reshape(coarse.height, 2, coarse.width, 2).mean(axis=(1, 3)) >= 0.5
    assert (down == coarse.occupancy).mean() > 0.97


def test_loading_the_spec_matches_the_function_and_the_bundled_map():
    assert np.array_equal(load_map("tunnel:7").occupancy, tunnel_map(7).occupancy)
    bundled = load_map("preset:tunnel_default")
    g = tunnel_map(7)
    assert np.array_equal(bundled.occupancy, g.occupancy), "assets/ is stale: regenerate (assets/README.md)"
    assert bundled.meta["start"] == g.meta["start"] and bundled.meta["goal"] == g.meta["goal"]
    assert bundled.resolution == g.resolution and bundled.origin == g.origin


@pytest.mark.parametrize(
    "changes,match",
    [
        (dict(resolution=0.0), "resolution"),
        (dict(resolution=float("nan")), r"resolution must be finite and in \(0, 1\] \[m/cell\], got nan"),
        (dict(length_m=5.0), "length_m"),
        (dict(roadway_width_min_m=7.0), "roadway_width_max_m"),
        (dict(roadway_width_min_m=-1.0), "roadway_width_min_m"),
        (dict(wall_roughness_m=0.6), "wall_roughness_m"),
        (dict(equipment_count=-1), "equipment_count"),
        (dict(equipment_count=True), "equipment_count"),
        (dict(equipment_count=2.0), "equipment_count"),
        (dict(keepout_m=0.1), "keepout_m"),
        (dict(roadway_centre_y_m=2.0), "roadway_centre_y_m"),
        (dict(return_centre_y_m=11.0), "return_centre_y_m"),
        (dict(height_m=15.0), "return_centre_y_m"),
        (dict(equipment_depth_max_m=3.5), "equipment_depth_max_m"),
        (dict(end_margin_m=25.0), "end_margin_m"),
    ],
)
def test_tunnel_params_validation_names_the_field(changes, match):
    with pytest.raises(ValueError, match=f"TunnelParams.{match}"):
        TunnelParams(**changes)


def test_tunnel_map_argument_errors():
    with pytest.raises(ValueError, match="unknown TunnelParams field"):
        tunnel_map(1, no_such_field=3)
    with pytest.raises(ValueError, match="seed"):
        tunnel_map(-3)
    g = tunnel_map(1, return_roadway=False, height_m=12.0)
    assert g.height == 60 and _connected(g, g.meta["start"], g.meta["goal"])
