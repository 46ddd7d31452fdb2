"""The rectangular robot: its footprint, the exact oriented-polygon clearance, the swept masks and
the heading-aware lattice, each checked against an independent implementation written here.

The oracle (:func:`oracle_distance`) knows nothing of the core's code: whether a closed polygon and
a closed square meet is decided in exact rational arithmetic (:class:`fractions.Fraction` of the
very floats the core sees: a vertex inside the other shape, or two edges that cross or touch, by
orientation signs), and the distance of two disjoint ones is the smallest distance between their
edges, segment by segment. The core's answer (separating axes, then vertex-to-shape distances)
must agree on random poses, on poses that touch a square exactly, and on poses a hair apart.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest

from spraypath.core.clearance.polygon import (motion_samples, padded_row_sums, polygon_box_distance, polygon_clearance_cells,
                                    spans_hit, sweep_spans)
from spraypath.core.clearance.squares import square_clearance_cells
from spraypath.core.footprint import Footprint, check_convex_polygon
from spraypath.core.robot import RobotParams

# ------------------------------------------------------------------------------------------ oracle


def _orient(a, b, c) -> int:
    v = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
    return (v > 0) - (v < 0)


def _on_segment(a, b, p) -> bool:
    return min(a[0], b[0]) <= p[0] <= max(a[0], b[0]) and min(a[1], b[1]) <= p[1] <= max(a[1], b[1])


def _segments_meet(a, b, c, d) -> bool:
    """Closed segments AB and CD share a point (exact: Fractions in, signs out)."""
    o1, o2, o3, o4 = _orient(a, b, c), _orient(a, b, d), _orient(c, d, a), _orient(c, d, b)
    if o1 != o2 and o3 != o4 and o1 * o2 <= 0 and o3 * o4 <= 0 and (o1 != 0 or o2 != 0 or o3 != 0 or o4 != 0):
        return True
    return ((o1 == 0 and _on_segment(a, b, c)) or (o2 == 0 and _on_segment(a, b, d))
            or (o3 == 0 and _on_segment(c, d, a)) or (o4 == 0 and _on_segment(c, d, b)))


def _inside_closed(poly, p) -> bool:
    """``p`` in the closed convex polygon ``poly`` (counter-clockwise or clockwise)."""
    signs = {_orient(poly[i], poly[(i + 1) % len(poly)], p) for i in range(len(poly))}
    return not (1 in signs and -1 in signs)


def _seg_point(p, a, b) -> float:
    ax, ay, bx, by, px, py = map(float, (a[0], a[1], b[0], b[1], p[0], p[1]))
    vx, vy = bx - ax, by - ay
    ll = vx * vx + vy * vy
    t = 0.0 if ll == 0 else max(0.0, min(1.0, ((px - ax) * vx + (py - ay) * vy) / ll))
    return math.hypot(ax + t * vx - px, ay + t * vy - py)


def _edge_distance(P, S) -> float:
    """Smallest distance between an edge of ``P`` and an edge of ``S`` (floats): 0 for two edges
    that cross, else the nearest endpoint-to-edge distance."""
    best = math.inf
    for i in range(len(P)):
        a, b = P[i], P[(i + 1) % len(P)]
        for j in range(len(S)):
            c, d = S[j], S[(j + 1) % len(S)]
            if _orient(a, b, c) * _orient(a, b, d) < 0 and _orient(c, d, a) * _orient(c, d, b) < 0:
                return 0.0
            best = min(best, _seg_point(a, c, d), _seg_point(b, c, d), _seg_point(c, a, b), _seg_point(d, a, b))
    return best


def oracle_distance(poly_xy: np.ndarray, cx: int, cy: int) -> float:
    """Distance from the closed convex polygon (vertex floats) to the closed unit square centred on
    integer (cx, cy): 0 when they meet, else the smallest edge-to-edge distance. Boundaries more
    than 1e-7 apart meet only if one shape holds the other (decided in floats); closer ones are
    decided exactly."""
    Pf = [(float(x), float(y)) for x, y in poly_xy]
    Sf = [(cx - 0.5, cy - 0.5), (cx + 0.5, cy - 0.5), (cx + 0.5, cy + 0.5), (cx - 0.5, cy + 0.5)]
    d = _edge_distance(Pf, Sf)
    if d > 1e-7:
        return 0.0 if _inside_closed(Pf, (float(cx), float(cy))) or _inside_closed(Sf, Pf[0]) else d
    P = [(Fraction(x), Fraction(y)) for x, y in Pf]
    h = Fraction(1, 2)
    S = [(cx - h, cy - h), (cx + h, cy - h), (cx + h, cy + h), (cx - h, cy + h)]
    meet = any(_inside_closed(S, p) for p in P) or any(_inside_closed(P, q) for q in S) or any(
        _segments_meet(P[i], P[(i + 1) % len(P)], S[j], S[(j + 1) % 4]) for i in range(len(P)) for j in range(4))
    return 0.0 if meet else d


def posed(vb: np.ndarray, x: float, y: float, yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.stack([x + c * vb[:, 0] - s * vb[:, 1], y + s * vb[:, 0] + c * vb[:, 1]], axis=1)


def core_distance(poly_xy: np.ndarray, cx: int, cy: int) -> float:
    return float(polygon_box_distance(np.ascontiguousarray(poly_xy, np.float64), cx - 0.5, cy - 0.5, cx + 0.5,
                                      cy + 0.5))


def test_the_oracle_itself_on_hand_cases():
    sq = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
    assert oracle_distance(sq + [3.0, 0.0], 0, 0) == pytest.approx(1.5)  # edge 1.5 from the square
    assert oracle_distance(sq + [1.5, 0.0], 0, 0) == 0.0  # touching edge to edge
    assert oracle_distance(sq + [1.5, 1.5], 0, 0) == 0.0  # touching corner to corner
    assert oracle_distance(sq + [1.5, 1.5 + 1e-9], 0, 0) == pytest.approx(1e-9, rel=1e-6)
    assert oracle_distance(sq * 5, 0, 0) == 0.0  # the square inside the polygon
    assert oracle_distance(sq * 0.1, 0, 0) == 0.0  # the polygon inside the square
    assert oracle_distance(sq + [3.0, 3.0], 0, 0) == pytest.approx(math.hypot(1.5, 1.5))
    plus = np.array([[-3.0, -0.1], [3.0, -0.1], [3.0, 0.1], [-3.0, 0.1]])  # crosses without a vertex inside
    assert oracle_distance(plus, 0, 0) == 0.0


# ------------------------------------------------------------------------------------------ robot model
def test_the_disc_stays_the_default():
    r = RobotParams()
    assert r.footprint is None and r.is_disc
    assert r.circumscribed_radius_m == r.inscribed_radius_m == r.radius_m == 0.4


@pytest.mark.parametrize("length,width,offset", [(2.0, 1.0, 0.0), (2.0, 1.0, -0.4), (3.0, 0.8, 0.9), (1.0, 1.0, 0.0)])
def test_rectangle_geometry_and_the_offset_sign(length, width, offset):
    r = RobotParams(length_m=length, width_m=width, offset_m=offset)
    v = r.footprint.vertices_m
    # the rotation centre sits `offset` ahead of the body centre: the body centre is at x = -offset
    assert v[:, 0].min() == pytest.approx(-offset - length / 2) and v[:, 0].max() == pytest.approx(-offset + length / 2)
    assert v[:, 1].min() == pytest.approx(-width / 2) and v[:, 1].max() == pytest.approx(width / 2)
    assert r.circumscribed_radius_m == pytest.approx(math.hypot(length / 2 + abs(offset), width / 2))
    assert r.inscribed_radius_m == pytest.approx(min(width / 2, length / 2 - abs(offset)))
    assert r.footprint.area_m2 == pytest.approx(length * width)
    # heading pi/2: the front of the body points up
    p = r.footprint.posed(1.0, 2.0, math.pi / 2)
    assert p[:, 1].max() == pytest.approx(2.0 - offset + length / 2)


@pytest.mark.parametrize("kw,msg", [
    (dict(length_m=2.0), r"RobotParams\.length_m needs RobotParams\.width_m"),
    (dict(width_m=1.0), r"RobotParams\.width_m needs RobotParams\.length_m"),
    (dict(length_m=0.0, width_m=1.0), r"RobotParams\.length_m must be in \(0, 100\] \[m\], got 0\.0"),
    (dict(length_m=2.0, width_m=-1.0), r"RobotParams\.width_m must be in \(0, 100\]"),
    (dict(length_m=math.nan, width_m=1.0), r"RobotParams\.length_m must be finite"),
    (dict(length_m=2.0, width_m=math.inf), r"RobotParams\.width_m must be finite"),
    (dict(length_m=2.0, width_m=1.0, offset_m=1.0), r"puts the rotation centre outside the body"),
    (dict(length_m=2.0, width_m=1.0, offset_m=-1.5), r"\|offset_m\| must be < length_m / 2 = 1 m"),
    (dict(offset_m=0.2), r"offset_m 0\.2 m needs a rectangular footprint"),
])
def test_bad_footprints_are_one_line_errors(kw, msg):
    with pytest.raises(ValueError, match=msg) as exc:
        RobotParams(**kw)
    assert "\n" not in str(exc.value)


@pytest.mark.parametrize("verts,msg", [
    ([[0, 0], [1, 0]], "3 or more"),
    ([[0, 0], [1, 0], [math.nan, 1]], "finite"),
    ([[-1, 0], [0, 0], [1, 0]], "zero area"),
    ([[-1, -1], [1, -1], [1, -1], [-1, 1]], "repeats a vertex"),
    ([[-1, -1], [1, -1], [-1, 1], [1, 1]], "convex and not self-intersecting"),  # a bow tie
    ([[-1, -1], [1, -1], [0.0, -0.5], [1, 1], [-1, 1]], "convex and not self-intersecting"),  # a notch
    ([[1, 1], [2, 1], [2, 2], [1, 2]], "rotation centre"),
    ([[0, -1], [1, -1], [1, 1], [0, 1]], "rotation centre"),  # on the boundary is not inside
])
def test_bad_polygons_are_refused(verts, msg):
    with pytest.raises(ValueError, match=msg):
        check_convex_polygon(verts)


def test_a_pentagram_winds_twice_and_is_refused():
    a = np.arange(5) * 4 * np.pi / 5
    with pytest.raises(ValueError, match="self-intersecting"):
        Footprint(np.c_[np.cos(a), np.sin(a)])


def test_a_clockwise_polygon_is_turned_counter_clockwise():
    v = check_convex_polygon([[1, 1], [1, -1], [-1, -1], [-1, 1]])
    e = np.roll(v, -1, axis=0) - v
    assert np.all(e[:, 0] * np.roll(e[:, 1], -1) - e[:, 1] * np.roll(e[:, 0], -1) > 0)


# ------------------------------------------------------------------------------------------ exact distance
RECT = RobotParams(length_m=2.0, width_m=1.0, offset_m=-0.3).footprint.vertices_m * 2.2  # cells
HEX = np.array([[math.cos(t), math.sin(t)] for t in np.arange(6) * np.pi / 3]) * 1.7 + [0.4, 0.0]


@pytest.mark.parametrize("vb", [RECT, HEX], ids=["rectangle", "hexagon"])
def test_polygon_square_distance_matches_the_oracle_on_random_poses(vb):
    rng = np.random.default_rng(7)
    meets = 0
    for _ in range(400):
        x, y, yaw = rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-math.pi, math.pi)
        P = posed(vb, x, y, yaw)
        ours, ref = core_distance(P, 0, 0), oracle_distance(P, 0, 0)
        assert (ours == 0.0) == (ref == 0.0), (x, y, yaw, ours, ref)
        assert ours == pytest.approx(ref, abs=1e-9)
        meets += ref == 0.0
    assert 40 < meets < 360  # both outcomes well represented


def test_touching_and_a_hair_apart():
    vb = np.array([[-1.0, -0.5], [1.0, -0.5], [1.0, 0.5], [-1.0, 0.5]])
    cases = [
        (1.5, 0.0, 0.0),    # the polygon's right edge on the square's left edge... shifted: x0 = 0.5
        (-1.5, 0.0, 0.0),   # left edge touches
        (0.0, 1.0, 0.0),    # bottom edge on the square's top edge
        (1.5, 1.0, 0.0),    # corner to corner
        (0.0, -1.0, 0.0),
    ]
    for x, y, yaw in cases:
        P = posed(vb, x, y, yaw)
        assert oracle_distance(P, 0, 0) == 0.0
        assert core_distance(P, 0, 0) == 0.0
        for eps in (1e-9, 1e-6):
            Q = P + [math.copysign(eps, x) if x else 0.0, math.copysign(eps, y) if y else 0.0]
            ref = oracle_distance(Q, 0, 0)
            assert ref > 0.0
            assert core_distance(Q, 0, 0) == pytest.approx(ref, rel=1e-6, abs=1e-15)
    # a rotated corner exactly on the square's edge: the vertex (0.5, 0.2) of a diamond
    diamond = np.array([[0.5, 0.2], [1.5, -0.8], [2.5, 0.2], [1.5, 1.2]])
    assert oracle_distance(diamond, 0, 0) == 0.0 and core_distance(diamond, 0, 0) == 0.0


def _random_map(seed: int, size: int = 40, density: float = 0.06) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.random((size, size)) < density


def test_pose_clearance_is_the_oracles_minimum_over_every_square():
    occ = _random_map(3)
    field = square_clearance_cells(occ)
    ys, xs = np.nonzero(occ)
    rng = np.random.default_rng(11)
    poses = np.c_[rng.uniform(0, 39, 150), rng.uniform(0, 39, 150), rng.uniform(-4, 4, 150)]
    ours = polygon_clearance_cells(occ, field, np.ascontiguousarray(RECT), poses, np.inf)
    capped = polygon_clearance_cells(occ, field, np.ascontiguousarray(RECT), poses, 1.0)
    for i, (x, y, yaw) in enumerate(poses):
        P = posed(RECT, x, y, yaw)
        near = [(cx, cy) for cx, cy in zip(xs, ys) if math.hypot(cx - x, cy - y) < 12.0]
        ref = min(oracle_distance(P, int(cx), int(cy)) for cx, cy in near)
        if ref < 12.0 - 3.0:  # beyond: a square outside `near` might be nearer
            assert ours[i] == pytest.approx(ref, abs=1e-9)
            assert capped[i] == pytest.approx(min(ref, 1.0), abs=1e-9)
    assert (ours == 0).any() and (ours > 0).any()


def test_a_map_without_obstacles_has_infinite_clearance():
    occ = np.zeros((10, 10), bool)
    out = polygon_clearance_cells(occ, square_clearance_cells(occ), np.ascontiguousarray(RECT),
                                  np.array([[5.0, 5.0, 0.3]]), np.inf)
    assert out[0] == np.inf


# ------------------------------------------------------------------------------------------ masks
def _in_spans(spans: np.ndarray) -> set[tuple[int, int]]:
    return {(int(x), int(dy)) for dy, x0, x1 in spans for x in range(x0, x1 + 1)}


@pytest.mark.parametrize("delta,strict", [(0.0, False), (0.3, False), (0.3, True), (1.0, True)])
def test_a_mask_holds_exactly_the_cells_within_delta(delta, strict):
    rng = np.random.default_rng(int(delta * 10) + strict)
    for _ in range(3):
        yaw = rng.uniform(-math.pi, math.pi)
        poses = np.array([[rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), yaw]])
        cells = _in_spans(sweep_spans(RECT, poses, delta, strict=strict))
        P = posed(RECT, *poses[0])
        for cx in range(-7, 8):
            for cy in range(-7, 8):
                d = oracle_distance(P, cx, cy)
                want = d < delta if strict else d <= delta
                if abs(d - delta) > 1e-6:  # leave the rounding allowance alone
                    assert ((cx, cy) in cells) == want, (cx, cy, d)


def test_a_swept_mask_holds_every_cell_the_moving_polygon_meets():
    r = float(np.max(np.hypot(RECT[:, 0], RECT[:, 1])))
    step = 0.25
    samples = motion_samples(0.0, 0.0, 0.2, 2.0, 1.0, 0.2 + math.pi / 8, r_circ=r, step=step)
    # consecutive samples move no body point farther than `step`
    for a, b in zip(samples[:-1], samples[1:]):
        assert np.hypot(*(posed(RECT, *b) - posed(RECT, *a)).T).max() <= step + 1e-12
    cells = _in_spans(sweep_spans(RECT, samples, 0.5 * step))
    fine = motion_samples(0.0, 0.0, 0.2, 2.0, 1.0, 0.2 + math.pi / 8, r_circ=r, step=0.01)
    met = set()
    for p in fine[::4]:
        P = posed(RECT, *p)
        (x0, y0), (x1, y1) = P.min(axis=0), P.max(axis=0)
        for cx in range(math.ceil(x0 - 0.5), math.floor(x1 + 0.5) + 1):  # squares the bounding box meets
            for cy in range(math.ceil(y0 - 0.5), math.floor(y1 + 0.5) + 1):
                if (cx, cy) not in met and oracle_distance(P, cx, cy) == 0.0:
                    met.add((cx, cy))
    assert met and met <= cells
    assert len(cells) < 1.4 * len(met)  # conservative by half a step, not by much


def test_spans_hit_counts_obstacles_and_the_map_edge():
    occ = _random_map(5, 30, 0.03)
    pad = 12
    sums = padded_row_sums(occ, pad)
    spans = sweep_spans(RECT, np.array([[0.0, 0.0, 0.7]]), 0.0)
    cells = _in_spans(spans)
    for cx in range(0, 30, 3):
        for cy in range(0, 30, 3):
            want = any(not (0 <= cx + dx < 30 and 0 <= cy + dy < 30) or occ[cy + dy, cx + dx] for dx, dy in cells)
            assert spans_hit(sums, pad, spans, 0, len(spans), cx, cy) == want


# ------------------------------------------------------------------------------------------ the lattice
CARRIER = RobotParams(length_m=2.0, width_m=1.0)  # a 1 m x 2 m shotcrete carrier, turning about its centre


def _seg_dist(px, py, a, b):
    vx, vy = b[0] - a[0], b[1] - a[1]
    t = np.clip(((px - a[0]) * vx + (py - a[1]) * vy) / (vx * vx + vy * vy), 0.0, 1.0)
    return np.hypot(a[0] + t * vx - px, a[1] + t * vy - py)


def bend_roadway(width_m: float = 1.7, res: float = 0.1, turn_deg: float = 60.0, leg_m: float = 6.0,
                 room_m: float = 3.2):
    """Two 3.2 m rooms joined by a roadway ``width_m`` wide (wall to wall) that bends by
    ``turn_deg`` halfway: ``(grid, start, goal)``, start and goal at the rooms' centres."""
    from spraypath.core.grid import GridMap

    ys, xs = np.mgrid[0:140, 0:200]
    px, py = (xs + 0.5) * res, (ys + 0.5) * res
    a = (2.5, 2.5)
    b = (a[0] + leg_m, a[1])
    t = math.radians(turn_deg)
    c = (b[0] + leg_m * math.cos(t), b[1] + leg_m * math.sin(t))
    free = np.minimum(_seg_dist(px, py, a, b), _seg_dist(px, py, b, c)) <= width_m / 2
    for cx, cy in (a, c):
        free |= (np.abs(px - cx) <= room_m / 2) & (np.abs(py - cy) <= room_m / 2)
    return GridMap(~free, resolution=res, name="bend"), (int(a[0] / res), int(a[1] / res)), (int(c[0] / res),
                                                                                             int(c[1] / res))


def _obstacle_squares_meeting(grid, P: np.ndarray, pad: float = 0.0):
    """Obstacle squares (cells) whose square overlaps the bounding box of ``P`` (cell coordinates)
    grown by ``pad``: the only ones that can lie within ``pad`` of the polygon."""
    (x0, y0), (x1, y1) = P.min(axis=0) - pad, P.max(axis=0) + pad
    xs = range(max(0, math.ceil(x0 - 0.5)), min(grid.width - 1, math.floor(x1 + 0.5)) + 1)
    ys = range(max(0, math.ceil(y0 - 0.5)), min(grid.height - 1, math.floor(y1 + 0.5)) + 1)
    return [(x, y) for y in ys for x in xs if grid.occupancy[y, x]]


def oracle_pose_clearance(grid, robot: RobotParams, pose_m, *, pad: float = 0.0) -> float:
    """The oracle's clearance [cells] of the footprint at a grid-frame pose, up to ``pad`` (inf
    beyond); off-map cells count as obstacles (the planner's rule)."""
    vb = robot.footprint.vertices_m / grid.resolution
    gx, gy = grid.world_to_grid(np.asarray(pose_m[:2]))
    P = posed(vb, gx, gy, pose_m[2])
    lo, hi = P.min(axis=0), P.max(axis=0)
    if lo[0] < -0.5 or lo[1] < -0.5 or hi[0] > grid.width - 0.5 or hi[1] > grid.height - 0.5:
        return 0.0  # leaves the map
    d = [oracle_distance(P, x, y) for x, y in _obstacle_squares_meeting(grid, P, pad)]
    return min(d, default=math.inf)


def assert_path_clear(report, *, motions: bool = True):
    """Every pose of the plan is clear by the oracle; with ``motions``, every motion too (position
    and heading linear between poses, no body point moving more than ``D``): either both ends keep
    more than ``D / 2`` (nothing between can come closer than their minimum less ``D / 2``), or
    samples at most the lattice's sweep step apart keep more than half the step."""
    g, rb = report.oriented.model.map_grid, report.problem.robot
    q = report.poses_m
    assert len(q) >= 1
    for pose in q:
        assert oracle_pose_clearance(g, rb, pose) > 0.0, pose
    if not motions:
        return
    step = report.problem.params.lattice.sweep_step_cells * g.resolution
    r = rb.circumscribed_radius_m
    for a, b in zip(q[:-1], q[1:]):
        turn = abs((b[2] - a[2] + math.pi) % (2 * math.pi) - math.pi)
        half = 0.5 * (math.hypot(b[0] - a[0], b[1] - a[1]) + r * turn)
        pad = half / g.resolution + 1e-6
        if min(oracle_pose_clearance(g, rb, a, pad=pad), oracle_pose_clearance(g, rb, b, pad=pad)) * g.resolution > half:
            continue
        for p in motion_samples(*a, *b, r_circ=r, step=step):
            assert oracle_pose_clearance(g, rb, p, pad=0.5 * step / g.resolution + 1e-9) * g.resolution > 0.5 * step


def test_the_bend_needs_the_polygon():
    """A roadway 1.7 m wide with a 60 degree bend, between the carrier's width (1 m) and its
    circumscribed diameter (2.24 m): the covering disc has no path, the polygon planner has one,
    and every pose and every motion of it is clear by the oracle."""
    from spraypath import core

    grid, s, g = bend_roadway()
    covering = core.plan(grid, s, g, robot=RobotParams(radius_m=CARRIER.circumscribed_radius_m))
    assert not covering.success and "no path for a robot of radius 1.12 m" in covering.reason
    rep = core.plan(grid, s, g, robot=CARRIER)
    assert rep.success and rep.oriented is not None and rep.footprint_clear
    assert rep.min_clearance_m > 0.0
    assert_path_clear(rep)
    # the heading turns through the bend: it ends 60 degrees from where the roadway started
    yaw = rep.poses_m[:, 2]
    assert np.ptp(np.unwrap(yaw)) >= math.radians(60.0) - math.pi / 16 - 1e-9


def test_the_inscribed_disc_lets_the_corners_hit_the_rib():
    """The inscribed disc (0.5 m) finds a path through the same bend, but the carrier following it
    (heading along the path) meets the rib: why the polygon is planned, not the disc."""
    from spraypath import core
    from spraypath.core.headings import path_yaws_rad

    grid, s, g = bend_roadway()
    disc = core.plan(grid, s, g, robot=RobotParams(radius_m=CARRIER.inscribed_radius_m), planner="pipeline")
    assert disc.success
    p = disc.followed_m
    poses = np.c_[p, path_yaws_rad(p)]
    hits = [pose for pose in poses[::3] if oracle_pose_clearance(grid, CARRIER, pose) == 0.0]
    assert hits


def _check_lattice_moves(lat, grid, robot):
    """Each move turns by one bin at most; a driving move keeps the heading within half a bin of
    its direction of travel; a turn in place happens only where the circumscribed disc is clear."""
    half = math.pi / lat.heading_bins
    field = grid.square_clearance_cells
    r = robot.circumscribed_radius_m / grid.resolution
    for i in range(len(lat.cells) - 1):
        (x0, y0), (x1, y1) = lat.cells[i], lat.cells[i + 1]
        a0, a1 = lat.yaw_rad[i], lat.yaw_rad[i + 1]
        turn = (a1 - a0 + math.pi) % (2 * math.pi) - math.pi
        assert abs(turn) <= 2 * half + 1e-9
        if lat.in_place[i]:
            assert field[y0, x0] > r
        else:
            travel = math.atan2(y1 - y0, x1 - x0)
            assert abs((travel - (a0 + turn / 2) + math.pi) % (2 * math.pi) - math.pi) <= half + 1e-9


def test_moves_keep_the_heading_within_half_a_bin_of_travel():
    from spraypath import core

    grid, s, g = bend_roadway()
    rep = core.plan(grid, s, g, robot=CARRIER)
    assert rep.success and len(rep.oriented.lattice.cells) > 50
    _check_lattice_moves(rep.oriented.lattice, grid, CARRIER)


def test_turning_in_place_only_where_the_circumscribed_disc_is_clear():
    """Facing away from the goal: in an open room the carrier turns round in place (free here),
    in a dead-end drift 1.4 m wide it cannot turn round at all (no in-place turn: the 2.24 m disc
    does not fit; no reversing), so there is no path."""
    from spraypath.core.grid import GridMap
    from spraypath.core.planners.lattice import LatticeParams, plan_lattice

    free_turns = LatticeParams(turn_cost_m_per_rad=0.0, turn_in_place_cost_m_per_rad=0.0)
    occ = np.ones((60, 60), bool)
    occ[3:57, 3:57] = False  # a 5.4 m room
    room = GridMap(occ, resolution=0.1)
    west = np.array([8])  # heading bin 8 of 16: pi, away from the goal
    lat = plan_lattice(room, (30, 30), (45, 30), footprint=CARRIER.footprint, margin_m=0.1, params=free_turns,
                       start_bins=west)
    assert lat.success and lat.in_place.any() and lat.yaw_rad[0] == pytest.approx(-math.pi)
    _check_lattice_moves(lat, room, CARRIER)
    occ = np.ones((40, 120), bool)
    occ[13:27, 3:117] = False  # a drift 1.4 m wide, closed at both ends
    drift = GridMap(occ, resolution=0.1)
    assert plan_lattice(drift, (40, 20), (80, 20), footprint=CARRIER.footprint, params=free_turns).success
    stuck = plan_lattice(drift, (40, 20), (80, 20), footprint=CARRIER.footprint, params=free_turns,
                         start_bins=west)
    assert not stuck.success and "no path" in stuck.reason


def test_paths_on_other_maps_are_clear_pose_by_pose():
    from spraypath import core

    small = RobotParams(length_m=1.2, width_m=0.6, offset_m=-0.2, margin_m=0.05)
    for spec, robot in (("tunnel:3", small), ("tunnel:11", CARRIER), ("preset:arena", RobotParams(
            length_m=2.5, width_m=1.2, margin_m=0.2))):
        grid = core.load_map(spec)
        pb = core.Problem(grid, robot=robot)
        rep = core.plan(pb)
        assert rep.success, (spec, rep.reason)
        assert rep.footprint_clear
        assert_path_clear(rep, motions=False)


def test_a_start_without_room_and_the_paper_profile_are_refused():
    from spraypath import core
    from spraypath.core.errors import StartFootprintBlocked

    grid, s, g = bend_roadway()
    with pytest.raises(StartFootprintBlocked, match=r"fits there at no heading"):
        core.plan(grid, (s[0], s[1] + 14), g, robot=CARRIER)  # 0.1 m from the room's wall
    with pytest.raises(ValueError, match="robot safety profile"):
        core.plan(grid, s, g, robot=CARRIER, safety=core.SafetyParams(profile="paper"))


def test_plan_out_poses_are_in_the_map_frame_with_the_robots_heading():
    from spraypath import core
    from spraypath.core.grid import GridMap

    grid, s, g = bend_roadway()
    yaw0 = 0.7
    turned = GridMap(grid.occupancy, resolution=grid.resolution, origin=(3.0, -2.0), yaw_rad=yaw0)
    rep = core.plan(turned, s, g, robot=CARRIER, planner="pipeline")
    d = rep.to_dict()
    assert d["planner"] == "lattice" and d["requested_planner"] == "pipeline" and d["notes"]
    poses = np.asarray(d["poses_m"])
    rp = rep.oriented.repair  # the pipeline's poses: the lattice path after the Q-learning repair
    assert len(poses) == len(rp.cells)
    assert np.allclose(poses[:, :2], turned.to_map_frame(turned.cell_to_grid_m(rp.cells)))
    want = (rp.yaw_rad + yaw0 + math.pi) % (2 * math.pi) - math.pi
    assert np.allclose(np.cos(poses[:, 2] - want), 1.0)
    # the disc's plan writes poses too: the heading of the segment leaving each point
    disc = core.plan(grid, s, g, robot=RobotParams(radius_m=0.5)).to_dict()
    pts = np.asarray(disc["poses_m"])
    seg = np.diff(pts[:, :2], axis=0)
    assert np.allclose(pts[:-1, 2], np.arctan2(seg[:, 1], seg[:, 0]))


def test_exports_write_the_given_heading():
    from spraypath.core.export import path_to_csv, path_to_json, path_to_ros_yaml

    pts = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.0]])
    yaw = np.array([0.1, 0.2, 1.2])  # the last one turns in place
    csv = path_to_csv(pts, yaw_rad=yaw)
    assert [float(r.split(",")[3]) for r in csv.splitlines()[1:]] == pytest.approx(yaw.tolist())
    import json

    assert json.loads(path_to_json(pts, yaw_rad=yaw))["yaw_rad"] == pytest.approx(yaw.tolist())
    ros = path_to_ros_yaml(pts, yaw_rad=yaw)
    zs = [float(line.split(":")[1]) for line in ros.splitlines() if line.strip().startswith("z:") and "." in line
          and "position" not in line]
    assert zs[1::2] == pytest.approx([math.sin(v / 2) for v in yaw], abs=1e-9)
    with pytest.raises(ValueError, match="one heading per point"):
        path_to_csv(pts, yaw_rad=yaw[:2])


def test_cli_takes_the_rectangle_and_refuses_bad_ones(tmp_path, capsys):
    from spraypath.studio.cli import main

    out = tmp_path / "plan.json"
    assert main(["plan", "tunnel:11", "--robot-length", "2.0", "--robot-width", "1.0", "--out", str(out)]) == 0
    import json

    d = json.loads(out.read_text())
    assert d["planner"] == "lattice" and d["robot"]["length_m"] == 2.0 and len(d["poses_m"]) >= 2
    capsys.readouterr()
    for argv, msg in ((["--robot-length", "2.0"], "needs RobotParams.width_m"),
                      (["--robot-length", "0", "--robot-width", "1"], "length_m must be in (0, 100]"),
                      (["--set", "robot.length_m=2", "--set", "robot.width_m=1", "--robot-offset", "1.2"],
                       "rotation centre outside the body")):
        assert main(["plan", "tunnel:11", *argv]) == 2
        err = capsys.readouterr().err.strip()
        assert msg in err and len(err.splitlines()) == 1


# ------------------------------------------------------------------------------------------ the studio
def test_studio_plans_a_rectangle_and_draws_its_oriented_footprint():
    from spraypath.studio.plan_service import PlanRequest, metrics_rows, run_plan
    from spraypath.studio.scene.layers import footprint_poses_rgba

    grid, s, g = bend_roadway()
    out = run_plan(PlanRequest("pipeline", grid, s, g, robot=CARRIER))
    assert out.success and out.safety["footprint_clear"]
    poses = out.footprint_poses_m
    assert len(poses) >= 2 and out.final_yaw_rad is not None and len(out.final_yaw_rad) == len(out.export_path_m)
    rows = dict(metrics_rows(out))
    assert "1.00 m x 2.00 m rectangle" in rows["Footprint"] and "Note" in rows
    img, (x0, y0, x1, y1) = footprint_poses_rgba(poses, out.footprint_clearance_m, CARRIER.footprint, CARRIER.margin_m,
                                                 pixel_m=0.05)
    h, w = img.shape[:2]
    px = (x1 - x0) / w
    fp = CARRIER.footprint.vertices_m
    rng = np.random.default_rng(3)
    covered = np.argwhere(img[..., 3] > 0)
    empty = np.argwhere(img[..., 3] == 0)
    for r, c in np.concatenate([covered[rng.choice(len(covered), 150)], empty[rng.choice(len(empty), 150)]]):
        p = (float(x0 + (c + 0.5) * px), float(y0 + (r + 0.5) * px))
        inside = [_inside_closed([(float(a), float(b)) for a, b in posed(fp, *q)], p) for q in poses]
        assert any(inside) == (img[r, c, 3] > 0)
        unsafe = [i for i, yes in enumerate(inside) if yes and out.footprint_clearance_m[i] < CARRIER.margin_m]
        assert bool(unsafe) == (img[r, c, 3] == 150)  # red where a pose closer than the margin covers it
    assert (img[..., 3] == 150).any() == bool((out.footprint_clearance_m < CARRIER.margin_m).any())


def test_studio_robot_section_switches_to_a_rectangle_and_exports_its_heading():
    from test_studio_robot import CaptureWorker, FakeGui, session_for

    from spraypath.studio.panels import export as export_panel
    from spraypath.studio.panels import plan as plan_panel
    from spraypath.studio.plan_service import run_plan

    grid, s, g = bend_roadway()
    sess = session_for(grid, s, g)
    sess.gui = FakeGui()
    sess.worker = CaptureWorker()
    h = plan_panel.build(sess)
    assert not h.length_m.visible
    h.shape.set("rectangle")
    assert h.length_m.visible and not h.radius_m.visible
    h.length_m.set(2.0)
    h.width_m.set(1.0)
    req = sess.worker.requests[-1]
    assert req.robot.footprint is not None and (req.robot.length_m, req.robot.width_m) == (2.0, 1.0)
    n = len(sess.worker.requests)
    h.offset_m.set(1.5)  # outside the body: the core's one-line message, nothing re-planned
    assert h.error.visible and "outside the body" in h.error.content and len(sess.worker.requests) == n
    h.offset_m.set(-0.3)
    assert not h.error.visible and sess.robot.offset_m == -0.3
    with pytest.raises(ValueError, match="fits there at no heading"):
        sess.check_endpoint((s[0], s[1] + 14), "start")
    sess.set_plan(run_plan(sess.worker.requests[-1]))
    name, data = export_panel.export_file(sess, "csv")
    rows = [r.split(",") for r in data.decode().splitlines()[1:]]
    yaw = np.array([float(r[3]) for r in rows])
    assert np.allclose(yaw, sess.plan.final_yaw_rad)  # the robot's own heading (the map has no yaw)
    h.shape.set("disc")
    assert sess.robot.footprint is None and h.radius_m.visible


def test_the_lattice_search_stops_at_its_expansion_limit():
    from spraypath.core.planners.lattice import LatticeParams, plan_lattice

    grid, s, g = bend_roadway()
    full = plan_lattice(grid, s, g, footprint=CARRIER.footprint, margin_m=0.1)
    assert full.success and full.expanded > 20
    cut = plan_lattice(grid, s, g, footprint=CARRIER.footprint, margin_m=0.1, params=LatticeParams(max_expansions=20))
    assert not cut.success and cut.expanded == 20 and "lattice.max_expansions" in cut.reason


def test_the_pipeline_keeps_the_b_spline_only_where_the_rectangle_along_it_checks_out():
    from spraypath import core
    from spraypath.core.safety.oriented import footprint_endpoints

    grid = core.load_map("tunnel:5")
    s, g = footprint_endpoints(grid, robot=CARRIER)
    rep = core.plan(grid, s, g, robot=CARRIER, planner="pipeline")
    assert rep.success and rep.curve_m is not None and any("curve is kept" in n for n in rep.notes)
    assert [st.name for st in rep.stages] == ["lattice", "qlearning", "bspline"]
    q = rep.poses_m
    assert np.allclose(q[:, :2], rep.curve_m)
    # the heading is the curve's tangent: the direction to the next sample, up to the sampling
    d = np.diff(q[:, :2], axis=0)
    travel = np.arctan2(d[:, 1], d[:, 0])
    assert np.median(np.abs(np.angle(np.exp(1j * (travel - q[:-1, 2]))))) < 0.05
    assert rep.footprint_clear and rep.smoothed_min_clearance_m >= min(CARRIER.margin_m, rep.min_clearance_m) - 1e-9
    assert_path_clear(rep)
    d = rep.to_dict()
    assert d["smoothed_m"] is not None and len(d["poses_m"]) == len(rep.curve_m) and d["lattice"]["smoothed"]
    # the bend's curve would cut closer than the lattice path: the lattice path stays, with the reason
    grid, s, g = bend_roadway()
    rep = core.plan(grid, s, g, robot=CARRIER, planner="pipeline")
    assert rep.success and rep.curve_m is None and any("curve is not kept" in n for n in rep.notes)
    assert len(rep.poses_m) == len(rep.oriented.path_cells)
    # no smoothing without the mode's B-spline
    rep = core.plan(core.Problem(grid, s, g, robot=CARRIER, planner="pipeline",
                                 params=core.PipelineParams(mode="adaptive+q")))
    assert rep.curve_m is None and not any("B-spline" in n for n in rep.notes)
