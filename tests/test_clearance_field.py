"""The lazily built, tiled clearance field against the full one (one EDT of the whole lattice) and
against the exact point-to-square distance (``GridMap.clearance_at``); tracking with either field
gives the same run."""

from __future__ import annotations

import math
from unittest import mock

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from spraypath.core.clearance import ClearanceField, clearance_field
from spraypath.core.clearance import field as field_module
from spraypath.core.clearance.field import _FIELDS, _clearance3
from spraypath.core.control import RobotParams, RobotState, World, simulate
from spraypath.core.grid import GridMap


def tiled():
    """Small maps are built whole at the first query; these tests want them tile by tile."""
    return mock.patch.object(field_module, "FULL_BUILD_POINTS", 0)


def blobs(seed: int, shape=(90, 130), res=0.05, n=25) -> GridMap:
    """Sparse rectangles on a map wider than a tile window, so tiles hold capped values."""
    rng = np.random.default_rng(seed)
    occ = np.zeros(shape, bool)
    for _ in range(n):
        y, x = rng.integers(0, shape[0]), rng.integers(0, shape[1])
        occ[y:y + rng.integers(1, 6), x:x + rng.integers(1, 6)] = True
    return GridMap(occ, resolution=res, origin=(-1.0, 0.5))


def full_dist(f: ClearanceField) -> np.ndarray:
    """The whole lattice ``[lh, lw]`` of a fully built field."""
    t = f.tiles
    out = np.empty((t.lh, t.lw), np.float32)
    for ty in range(t.table.shape[0]):
        for tx in range(t.table.shape[1]):
            a0, a1 = ty * t.tl, min(t.lh, (ty + 1) * t.tl)
            b0, b1 = tx * t.tl, min(t.lw, (tx + 1) * t.tl)
            out[a0:a1, b0:b1] = t.dist[t.table[ty, tx], : a1 - a0, : b1 - b0]
    return out


def check_tiles(lazy: ClearanceField, full: ClearanceField) -> bool:
    """Tile by tile: the lazy values equal the full ones where the lazy tile holds a feature, and
    are a lower bound at least the tile's reach elsewhere. True when some value was such a bound."""
    F = full_dist(full)
    t = lazy.tiles
    capped = False
    for ty, tx in np.argwhere(t.table >= 0):
        a0, a1 = ty * t.tl, min(t.lh, (ty + 1) * t.tl)
        b0, b1 = tx * t.tl, min(t.lw, (tx + 1) * t.tl)
        d = t.dist[t.table[ty, tx], : a1 - a0, : b1 - b0]
        f = t.feat[t.table[ty, tx], : a1 - a0, : b1 - b0]
        ref = F[a0:a1, b0:b1]
        assert np.array_equal(d[f >= 0], ref[f >= 0])
        assert (ref[f < 0] >= t.reach - 1e-6).all() and (d[f < 0] <= ref[f < 0]).all()
        capped |= bool((f < 0).any())
    return capped


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), exact=st.sampled_from([0.2, 0.4, 1.0]))
def test_lazy_field_equals_the_full_one_where_both_exist(seed, exact):
    with tiled():
        lazy_equals_full(seed, exact)


def lazy_equals_full(seed, exact):
    g = blobs(seed % 50)
    full = ClearanceField.build(g)
    lazy = clearance_field(GridMap(g.occupancy, resolution=g.resolution, origin=g.origin), exact_m=exact)
    rng = np.random.default_rng(seed)
    pts = np.asarray(g.origin) + rng.random((600, 2)) * np.asarray(g.size_m)
    got = lazy.at(pts)
    assert np.allclose(got, full.at(pts), atol=1e-9)
    assert np.allclose(got, g.clearance_at(pts), atol=1e-9)
    capped = check_tiles(lazy, full)
    if exact <= 0.4:  # the windows did not cover the map: some values are only lower bounds
        assert capped
    # the kernel the DWA calls: exact up to exact_m, never above the truth
    fa = lazy.kernel_args()
    for p, want in zip(pts[:200], g.clearance_at(pts[:200])):
        e, lo, ok = _clearance3(p[0], p[1], fa, math.inf)
        assert lo <= want + 1e-9
        if want <= exact:
            assert ok and abs(e - want) < 1e-9


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(1, 150))
def test_lazy_field_after_sensing_equals_a_fresh_full_field(seed, n):
    with tiled():
        after_sensing(seed, n)


def after_sensing(seed, n):
    g = blobs(seed % 50, n=0 if seed % 9 == 0 else 25)  # sometimes no obstacle before the update
    lazy = clearance_field(g, exact_m=0.5)
    rng = np.random.default_rng(seed)
    pts = np.asarray(g.origin) + rng.random((500, 2)) * np.asarray(g.size_m)
    lazy.at(pts[:250])  # some tiles built before the update, some after
    cells = np.stack([rng.integers(0, g.width, n), rng.integers(0, g.height, n)], axis=1)
    f2 = lazy.with_obstacles(cells)
    assert _FIELDS[f2.grid] is f2.tiles
    ref = ClearanceField.build(f2.grid)
    check_tiles(f2, ref)  # the tiles kept and lowered, before any new one is built
    assert np.allclose(f2.at(pts), ref.at(pts), atol=1e-9)
    check_tiles(f2, ref)
    assert np.allclose(lazy.at(pts), g.clearance_at(pts), atol=1e-9)  # the old field is untouched


def test_lazy_field_builds_only_what_is_asked_for():
    occ = np.zeros((2000, 2000), bool)
    occ[::97, :] = True  # walls every ~5 m
    g = GridMap(occ, resolution=0.05)
    f = clearance_field(g)
    f.ensure_disc((50.0, 50.0), 2.5)
    assert 0 < f.nbytes < 10e6  # the whole lattice would be 4001 x 4001 x 8 bytes = 128 MB
    assert f.at(np.array([50.0, 50.0])) == g.clearance_at(np.array([50.0, 50.0]))


def test_empty_map_lazy_field_is_inf():
    g = GridMap(np.zeros((300, 300), bool), resolution=0.05)
    assert clearance_field(g).at(np.array([7.0, 7.0])) == math.inf


def test_tracking_is_the_same_with_the_lazy_and_the_full_field():
    """A corridor with a pillar, wider than a tile window: the simulation with the lazy tiles and
    with the full field (put in the cache) drive the same trajectory."""
    occ = np.zeros((60, 240), bool)
    occ[0, :] = occ[-1, :] = True
    occ[22:34, 110:122] = True  # a pillar to pass
    occ[40:, 60:64] = True
    runs = []
    for full in (False, True):
        g = GridMap(occ.copy(), resolution=0.05)
        if full:
            _FIELDS[g] = ClearanceField.build(g).tiles
        path = np.array([[0.5, 1.5], [6.0, 1.2], [11.5, 1.4]])
        world = World(known=g, unknown_cells=np.array([[150, 28], [150, 29]]), movers=(), sensor_range_m=2.0)
        with tiled():
            res = simulate(g, world, path, RobotState(0.5, 1.5, 0.0), robot=RobotParams())
        if not full:
            assert _FIELDS[g].n_built < _FIELDS[g].table.size  # the lazy run built only a part of the map
        runs.append(res)
    a, b = runs
    assert a.metrics.reason == b.metrics.reason
    assert np.array_equal(a.trajectory, b.trajectory)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(1, 40), density=st.sampled_from([0.0, 0.02, 0.2]))
def test_square_clearance_after_adding_obstacles_equals_a_fresh_transform(seed, n, density):
    rng = np.random.default_rng(seed)
    g = GridMap(rng.random((37, 53)) < density)
    _ = g.square_clearance_cells  # cached: the edit carries it over locally
    cells = np.stack([rng.integers(0, g.width, n), rng.integers(0, g.height, n)], axis=1)
    g2 = g.with_obstacles(cells)
    assert "square_clearance_cells" in g2.__dict__
    fresh = GridMap(g2.occupancy).square_clearance_cells
    assert np.array_equal(g2.square_clearance_cells, fresh)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000), density=st.sampled_from([0.0, 0.1, 0.5, 1.0]))
def test_inner_ring_entropy_table_equals_the_formula(seed, density):
    from scipy import ndimage

    rng = np.random.default_rng(seed)
    g = GridMap(rng.random((23, 31)) < density)
    occ = np.pad(g.occupancy.astype(np.float64), 1, constant_values=1.0)
    kernel = np.ones((3, 3))
    kernel[1, 1] = 0.0
    p = ndimage.convolve(occ, kernel, mode="constant", cval=1.0)[1:-1, 1:-1] / 8.0
    with np.errstate(divide="ignore", invalid="ignore"):
        want = np.nan_to_num(-(p * np.log2(p) + (1 - p) * np.log2(1 - p)), nan=0.0)
    assert np.allclose(g.inner_ring_entropy, want, rtol=0, atol=1e-15)
    assert ((g.inner_ring_entropy > 0) == (want > 0)).all()


def test_points_at_exact_is_point_at():
    from spraypath.core.control import TrackPath

    rng = np.random.default_rng(3)
    tp = TrackPath.from_points(np.cumsum(rng.normal(size=(40, 2)), axis=0))
    s = np.concatenate([[-1.0, 0.0, tp.length_m, tp.length_m + 2.0], rng.uniform(0, tp.length_m, 300)])
    assert np.array_equal(tp.points_at_exact(s), np.array([tp.point_at(v) for v in s]))


def test_small_lattices_are_built_whole_at_the_first_query():
    g = blobs(1)
    f = clearance_field(g)
    f.ensure_disc((0.0, 1.0), 0.2)
    assert (f.tiles.table >= 0).all()
    assert np.array_equal(full_dist(f), full_dist(ClearanceField.build(g)))


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000), tiles_only=st.booleans())
def test_tiles_hold_scipys_edt_of_the_lattice_bit_for_bit(seed, tiles_only):
    """The tiles are filled from the feature transform alone (compiled); their distances equal
    scipy's distance_transform_edt of the whole lattice, as float32, bit for bit, wherever a tile
    holds a feature, and each feature is a lattice point at that distance inside an obstacle."""
    from scipy import ndimage

    g = blobs(seed % 50, shape=(60, 70))
    f = clearance_field(GridMap(g.occupancy, resolution=g.resolution, origin=g.origin), exact_m=0.3)
    t = f.tiles
    if tiles_only:
        with tiled():
            t.build_many([tuple(v) for v in np.argwhere(t.table < 0)])
    else:
        t.build_all_from_full()
    mask = field_module._lattice_mask(g.occupancy, t.sub)
    ref = ndimage.distance_transform_edt(~mask, sampling=1.0 / t.sub).astype(np.float32)
    got = full_dist(f)
    feat = np.empty((t.lh, t.lw), np.int64)
    for ty, tx in np.argwhere(t.table >= 0):
        a0, a1 = ty * t.tl, min(t.lh, (ty + 1) * t.tl)
        b0, b1 = tx * t.tl, min(t.lw, (tx + 1) * t.tl)
        feat[a0:a1, b0:b1] = t.feat[t.table[ty, tx], : a1 - a0, : b1 - b0]
    has = feat >= 0
    assert has.any() and np.array_equal(got[has], ref[has])
    assert (got[~has] <= ref[~has]).all() and (ref[~has] >= t.reach - 1e-6).all()
    fi, fj = np.divmod(feat[has], t.lw)
    assert mask[fi, fj].all()
    ii, jj = np.nonzero(has)
    assert np.array_equal(np.sqrt(((fi - ii) / t.sub) ** 2 + ((fj - jj) / t.sub) ** 2).astype(np.float32), got[has])


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 10_000), c=st.floats(0.0, 1.5))
def test_centre_closer_than_is_the_centre_clearance_compared(seed, c):
    """The configuration-space test in one compiled pass: the same cells as comparing the
    ``centre_clearance_m`` array (with the float32 lattice rounding of its values)."""
    g = blobs(seed % 50, shape=(40, 55), res=[0.05, 0.1, 1.0][seed % 3])
    f = clearance_field(g)
    got = f.centre_closer_than(c)
    assert got.dtype == bool and got.shape == g.shape
    assert np.array_equal(got, f.centre_clearance_m < c)
    cells = np.argwhere(np.ones(g.shape, bool))[:: 7][:, ::-1]  # [x, y]
    assert np.array_equal(f.centre_clearance_m_at(cells), f.centre_clearance_m[cells[:, 1], cells[:, 0]])
    # at a value the field holds exactly, the cells at it are not closer
    v = float(np.unique(f.centre_clearance_m)[seed % 5])
    assert np.array_equal(f.centre_closer_than(v), f.centre_clearance_m < v)
    assert not f.centre_closer_than(v)[f.centre_clearance_m == v].any()
    for bad in (math.nan, -0.1, "0.5"):
        try:
            f.centre_closer_than(bad)  # type: ignore[arg-type]
        except ValueError as exc:
            assert "clearance_m" in str(exc)
        else:
            raise AssertionError(f"centre_closer_than({bad!r}) did not raise")


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000), density=st.sampled_from([0.0005, 0.02, 0.3, 0.97]),
       shape=st.tuples(st.integers(1, 70), st.integers(1, 70)))
def test_centre_edt_is_scipys_bit_for_bit(seed, density, shape):
    """GridMap.clearance_cells (the paper's centre-to-centre EDT) comes from scipy's feature
    transform and one compiled pass: the values of distance_transform_edt itself, bit for bit."""
    from scipy import ndimage

    from spraypath.core.clearance.squares import centre_edt_cells

    occ = np.random.default_rng(seed).random(shape) < density
    occ.flat[seed % occ.size] = True  # at least one obstacle
    got = centre_edt_cells(occ)
    want = ndimage.distance_transform_edt(~occ)
    assert got.dtype == np.float64 and np.array_equal(got, want)
    assert np.array_equal(GridMap(occ).clearance_cells, want)
    assert np.isinf(centre_edt_cells(np.zeros(shape, bool))).all()  # no obstacle: as GridMap says


def test_centre_edt_on_a_slam_map(ros_maps_dir):
    from scipy import ndimage

    from spraypath.core.io import load_map

    g = load_map(ros_maps_dir / "tb3_sandbox.yaml")
    assert np.array_equal(g.clearance_cells, ndimage.distance_transform_edt(~g.occupancy))
