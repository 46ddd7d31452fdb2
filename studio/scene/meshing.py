"""Geometry the studio sends: obstacle chunks as merged boxes, the roof arch, the robot model.

Obstacles are drawn in square *chunks* of cells (32 x 32 up to 640-cell maps, larger above so a
2000 x 2000 map stays at a few hundred scene nodes). Inside a chunk, runs of obstacle cells are
greedily merged into rectangles (:func:`greedy_boxes`): each rectangle is one instance of a unit
box in a batched mesh, so a toggle resends one chunk's rectangles and nothing else, and a solid
roadway wall costs a handful of instances instead of one per cell.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = [
    "greedy_boxes",
    "chunk_size_for",
    "chunk_slices",
    "unit_box",
    "arch_mesh",
    "robot_parts",
    "cone_mesh",
]


@njit(cache=True)
def _greedy_boxes(occ: np.ndarray) -> np.ndarray:
    h, w = occ.shape
    used = np.zeros((h, w), np.bool_)
    out = np.empty((h * w, 4), np.int32)
    n = 0
    for y in range(h):
        x = 0
        while x < w:
            if occ[y, x] and not used[y, x]:
                x1 = x
                while x1 + 1 < w and occ[y, x1 + 1] and not used[y, x1 + 1]:
                    x1 += 1
                y1 = y
                while y1 + 1 < h:
                    ok = True
                    for xx in range(x, x1 + 1):
                        if not occ[y1 + 1, xx] or used[y1 + 1, xx]:
                            ok = False
                            break
                    if not ok:
                        break
                    y1 += 1
                for yy in range(y, y1 + 1):
                    for xx in range(x, x1 + 1):
                        used[yy, xx] = True
                out[n, 0] = x
                out[n, 1] = y
                out[n, 2] = x1 - x + 1
                out[n, 3] = y1 - y + 1
                n += 1
                x = x1 + 1
            else:
                x += 1
    return out[:n]


def greedy_boxes(occ: np.ndarray) -> np.ndarray:
    """Cover the True cells of a bool ``[H, W]`` array with disjoint rectangles.

    Returns ``(K, 4)`` int32 rows ``[x0, y0, w, h]`` (cells, ``x`` the column). Greedy: each
    rectangle takes the longest run along x from its first cell, then grows along y while the
    whole run stays filled. Exact cover, not minimal.
    """
    a = np.ascontiguousarray(np.asarray(occ, dtype=np.bool_))
    if a.ndim != 2:
        raise ValueError(f"occupancy must be 2-D, got shape {a.shape}")
    if a.size == 0 or not a.any():
        return np.zeros((0, 4), np.int32)
    return _greedy_boxes(a)


def chunk_size_for(shape: tuple[int, int]) -> int:
    """Chunk side [cells]: 32 up to 640-cell maps, then the multiple of 32 that keeps about 20
    chunks a side (128 for 2000 x 2000)."""
    side = max(int(shape[0]), int(shape[1]))
    return 32 * max(1, math.ceil(side / (32 * 20)))


def chunk_slices(shape: tuple[int, int], size: int):
    """Yield ``(cx, cy, ys, xs)``: chunk index and the numpy slices of each chunk of ``shape``."""
    h, w = int(shape[0]), int(shape[1])
    for cy in range((h + size - 1) // size):
        for cx in range((w + size - 1) // size):
            yield cx, cy, slice(cy * size, min(h, (cy + 1) * size)), slice(cx * size, min(w, (cx + 1) * size))


def unit_box() -> tuple[np.ndarray, np.ndarray]:
    """Vertices ``(8, 3)`` and faces ``(10, 3)`` of the box [-0.5, 0.5]^2 x [0, 1] (outward
    winding; no bottom face, which stands on the floor and is never seen), the instance shape of
    the obstacle chunks: scale (w, h, height), place at the rectangle's floor centre."""
    v = np.array(
        [[-0.5, -0.5, 0], [0.5, -0.5, 0], [0.5, 0.5, 0], [-0.5, 0.5, 0],
         [-0.5, -0.5, 1], [0.5, -0.5, 1], [0.5, 0.5, 1], [-0.5, 0.5, 1]],
        dtype=np.float32,
    )  # fmt: skip
    f = np.array(
        [[4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4],
         [1, 2, 6], [1, 6, 5], [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7]],
        dtype=np.uint32,
    )  # fmt: skip
    return v, f


def arch_mesh(length_m: float, span_m: float, rise_m: float, wall_m: float, *, segments: int = 24) -> tuple[np.ndarray, np.ndarray]:
    """A roadway roof: straight side walls of height ``wall_m`` then a semi-elliptic arch of
    ``rise_m``, spanning ``span_m`` across y and running ``length_m`` along x, centred on the
    origin at floor level. Open surface (render double-sided)."""
    prof = [(-span_m / 2, 0.0)]
    for i in range(segments + 1):
        a = math.pi * (1 - i / segments)
        prof.append((span_m / 2 * math.cos(a), wall_m + rise_m * math.sin(a)))
    prof.append((span_m / 2, 0.0))
    n = len(prof)
    xs = np.array([-length_m / 2, length_m / 2])
    verts = np.array([[x, y, z] for x in xs for (y, z) in prof], dtype=np.float32)
    faces = []
    for i in range(n - 1):
        a, b = i, i + 1
        c, d = n + i, n + i + 1
        faces += [[a, c, b], [b, c, d]]
    return verts, np.array(faces, dtype=np.uint32)


def cone_mesh(radius: float, height: float, *, sections: int = 20) -> tuple[np.ndarray, np.ndarray]:
    """A closed cone along +z, base at z = 0."""
    import trimesh

    m = trimesh.creation.cone(radius=radius, height=height, sections=sections)
    return np.asarray(m.vertices, np.float32), np.asarray(m.faces, np.uint32)


def robot_parts(radius_m: float, *, length_m: float | None = None, width_m: float | None = None,
                offset_m: float = 0.0) -> list[tuple[str, np.ndarray, np.ndarray, tuple[int, int, int]]]:
    """The shotcrete robot as coloured parts ``(name, vertices, faces, rgb)`` in its body frame
    (x forward, z up, origin at the rotation centre on the floor).

    A disc robot (``length_m`` None): scaled so the footprint fits the circle of ``radius_m`` the
    planner and DWA assume, centred on the origin. A rectangle (``length_m`` and ``width_m`` [m],
    the rotation centre ``offset_m`` ahead of the body centre, as :class:`core.robot.RobotParams`):
    the model stretched so its plan view spans exactly ``length_m`` along x and ``width_m`` along
    y, its centre at ``x = -offset_m`` (``radius_m`` is not used), heights those of the model whose
    footprint is the rectangle's shorter side.

    Tracked chassis, cab, concrete hopper, a slewing turret with a two-section boom folded for
    travel and the spray nozzle at its tip, all from trimesh primitives.
    """
    if length_m is not None or width_m is not None:
        dims = (length_m, width_m, offset_m)
        if (length_m is None or width_m is None or not all(isinstance(v, (int, float)) and math.isfinite(v) for v in dims)
                or length_m <= 0 or width_m <= 0 or abs(offset_m) >= 0.5 * length_m):
            raise ValueError(f"robot rectangle must have finite length_m, width_m > 0 and |offset_m| < length_m / 2 "
                             f"[m], got {length_m!r} x {width_m!r}, offset {offset_m!r}")
        base = _disc_parts(min(length_m / 1.7, width_m / 1.05))
        allv = np.concatenate([v for _, v, _, _ in base])
        lo, hi = allv[:, :2].min(axis=0), allv[:, :2].max(axis=0)
        sx, sy = length_m / (hi[0] - lo[0]), width_m / (hi[1] - lo[1])
        cx, cy = 0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1])
        out = []
        for name, v, f, col in base:
            w = v.astype(np.float64)
            w[:, 0] = (w[:, 0] - cx) * sx - offset_m
            w[:, 1] = (w[:, 1] - cy) * sy
            out.append((name, w.astype(np.float32), f, col))
        return out
    return _disc_parts(radius_m)


def _disc_parts(radius_m: float) -> list[tuple[str, np.ndarray, np.ndarray, tuple[int, int, int]]]:
    """:func:`robot_parts` of the disc robot of ``radius_m``."""
    import trimesh
    from trimesh.transformations import rotation_matrix, translation_matrix

    r = float(radius_m)
    if not math.isfinite(r) or r <= 0:
        raise ValueError(f"robot radius must be > 0 [m], got {radius_m!r}")
    length, width = 1.7 * r, 1.05 * r  # diagonal ~ 2r: the footprint fits the circle
    track_w, track_h = 0.24 * width, 0.28 * r
    body_h = 0.32 * r
    parts: list[tuple[str, trimesh.Trimesh, tuple[int, int, int]]] = []

    def box(ext, centre):
        m = trimesh.creation.box(extents=ext)
        m.apply_translation(centre)
        return m

    for side in (-1, 1):
        parts.append((f"track{'LR'[side > 0]}", box((length, track_w, track_h), (0, side * (width - track_w) / 2, track_h / 2)), (38, 38, 42)))
    parts.append(("chassis", box((length * 0.92, width - 2 * track_w + 0.02 * r, body_h), (0, 0, track_h * 0.55 + body_h / 2)), (242, 184, 24)))
    deck = track_h * 0.55 + body_h
    parts.append(("cab", box((0.34 * r, 0.3 * width, 0.36 * r), (0.02 * length, -0.3 * width, deck + 0.18 * r)), (52, 60, 70)))
    parts.append(("lamp", box((0.04 * r, 0.5 * width, 0.06 * r), (0.46 * length, 0.0, track_h * 0.55 + body_h * 0.7)), (255, 244, 200)))
    turret = trimesh.creation.cylinder(radius=0.2 * r, height=0.16 * r, sections=24)
    turret.apply_translation((0.26 * length, 0, deck + 0.08 * r))
    parts.append(("turret", turret, (226, 120, 30)))
    pivot = np.array([0.26 * length, 0.0, deck + 0.2 * r])
    # Boom in travel position, folded over the body: the first section rises backwards, the
    # second reaches forwards and up, the nozzle at its tip points forwards (the spray head).
    seg1, seg2 = 0.62 * r, 0.78 * r
    p1 = pivot + seg1 * np.array([-math.cos(math.radians(28)), 0, math.sin(math.radians(28))])
    p2 = p1 + seg2 * np.array([math.cos(math.radians(14)), 0, math.sin(math.radians(14))])
    post = trimesh.creation.box(extents=(0.12 * r, 0.16 * r, 0.2 * r))
    post.apply_translation(pivot - np.array([0, 0, 0.06 * r]))
    parts.append(("mast", post, (226, 120, 30)))
    for name, a, b, rad in (("boom1", pivot, p1, 0.07 * r), ("boom2", p1, p2, 0.055 * r)):
        cyl = trimesh.creation.cylinder(radius=rad, segment=np.array([a, b]), sections=16)
        parts.append((name, cyl, (236, 128, 36)))
    for name, at, rad in (("joint", p1, 0.09 * r), ("wrist", p2, 0.07 * r)):
        j = trimesh.creation.icosphere(subdivisions=2, radius=rad)
        j.apply_translation(at)
        parts.append((name, j, (60, 66, 74)))
    noz = trimesh.creation.cone(radius=0.065 * r, height=0.24 * r, sections=16)
    noz.apply_transform(rotation_matrix(math.radians(70), (0, 1, 0)))  # +z -> forward and a little up
    noz.apply_transform(translation_matrix(p2))
    parts.append(("nozzle", noz, (190, 196, 206)))
    hopper = trimesh.creation.box(extents=(0.34 * r, 0.5 * width, 0.22 * r))
    hopper.apply_translation((-0.36 * length, 0.0, deck + 0.11 * r))
    parts.append(("hopper", hopper, (150, 150, 146)))
    return [(n, np.asarray(m.vertices, np.float32), np.asarray(m.faces, np.uint32), c) for n, m, c in parts]


def cylinder_mesh(radius: float, height: float, *, sections: int = 24) -> tuple[np.ndarray, np.ndarray]:
    """``(vertices float32, faces uint32)`` of an upright cylinder of ``radius`` [m], base at z = 0,
    top at ``height`` [m] (placed obstacles, the DWA's movers)."""
    import trimesh

    m = trimesh.creation.cylinder(radius=radius, height=height, sections=sections)
    m.apply_translation((0, 0, height / 2))
    return np.asarray(m.vertices, np.float32), np.asarray(m.faces, np.uint32)


def yaw_quat(yaw: float) -> tuple[float, float, float, float]:
    """viser's ``wxyz`` of a rotation by ``yaw`` [rad] about +z."""
    return (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))


def polyline_segments(points_xy: np.ndarray, z: float, *, placeholder: bool = True) -> np.ndarray:
    """``(n - 1, 2, 3)`` float32 segments of the polyline ``points_xy`` (n x 2, metres) at height
    ``z``. Fewer than two points: with ``placeholder`` one zero-length segment hidden below the
    floor (z = -10), so a line-segments node keeps a valid shape; without, ``(0, 2, 3)``."""
    p = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
    if len(p) < 2:
        if placeholder:
            return np.zeros((1, 2, 3), np.float32) + np.array([0, 0, -10], np.float32)
        return np.zeros((0, 2, 3), np.float32)
    p3 = np.column_stack([p, np.full(len(p), z)])
    return np.stack([p3[:-1], p3[1:]], axis=1).astype(np.float32)


def visible_robot_radius_m(radius_m: float, resolution_m: float) -> float:
    """Radius [m] the robot model is drawn with: the robot's ``radius_m``, at least 0.45 cell so
    it stays visible on a coarse map."""
    return float(max(float(radius_m), 0.45 * resolution_m))
