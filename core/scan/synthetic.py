"""A synthetic roadway scan with known over-break and under-break, to test the scan pipeline on.

:func:`synthetic_roadway` sweeps a design profile (:func:`core.scan.profile.arch_profile`) along a
straight axis as a structured tube mesh: vertex ``(i, j)`` is the profile's point ``s_j`` at station
``u_i``, moved along the profile's outward normal by the over-break (+) or under-break (-) at it
plus Gaussian range noise (``noise_m``, an explicit seed). Every profile corner is a vertex, so
every face lies on one edge of the profile swept (on the profile exactly, where nothing moves it).

Over-break **pockets** and under-break **bumps** sit on the ribs' straight parts: a rib vertex
whose station and height are inside the box is moved by the box's depth. On a flat rib the volume
between the profile and the moved surface is the integral of the piecewise-linear displacement,
``depth * sum(du * ds)`` over the moved vertices (each vertex's hat function over its six
triangles integrates to ``du * ds``): :attr:`SyntheticScan.fill_m3` and
:attr:`SyntheticScan.underbreak_m3` are those exact values (noise excluded: it has mean 0).

:func:`transform` puts the scan in another pose (tilted, turned and moved, in mm or y-up) so the
loaders and the frame finder have work to do; :func:`ply_bytes` writes it as a binary PLY.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .profile import DesignProfile, arch_profile

__all__ = ["Box", "SyntheticScan", "synthetic_roadway", "transform", "ply_bytes", "sample_cloud"]


@dataclass(frozen=True)
class Box:
    """A rib region moved along the profile's normal: ``side`` ``"left"`` (v < 0) or ``"right"``,
    stations ``u_m`` and heights ``z_m`` (min, max) [m], ``depth_m`` out of (+) or into (-) the rock."""

    side: str
    u_m: tuple[float, float]
    z_m: tuple[float, float]
    depth_m: float


DEFAULT_BOXES = (
    Box("left", (4.0, 9.0), (0.6, 2.0), 0.25),
    Box("right", (12.0, 15.0), (0.8, 1.8), 0.15),
    Box("right", (5.0, 7.0), (0.7, 1.6), -0.12),
)
"""Two over-break pockets and one under-break bump."""


@dataclass(frozen=True, eq=False)
class SyntheticScan:
    """The mesh (roadway frame: floor z = 0, axis along x) and what is known about it."""

    vertices: np.ndarray
    faces: np.ndarray
    profile: DesignProfile
    boxes: tuple[Box, ...]
    displacement_m: np.ndarray
    """``(V,)`` each vertex's move along the profile normal, noise excluded [m]."""
    fill_m3: float
    """Exact over-break volume (see the module docstring) [m^3]."""
    underbreak_m3: float
    """Exact under-break volume [m^3]."""
    length_m: float


def _resample(poly: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
    """The closed polygon resampled with every corner kept, edges cut into equal pieces <= step;
    the points and their outward normals (the mean of the two edges' normals at a corner)."""
    out, nrm = [], []
    k = len(poly)
    for i in range(k):
        a, b = poly[i], poly[(i + 1) % k]
        n = max(1, int(math.ceil(np.linalg.norm(b - a) / step - 1e-9)))
        e = (b - a) / np.linalg.norm(b - a)
        for j in range(n):
            out.append(a + (b - a) * j / n)
            nrm.append(np.array([e[1], -e[0]]))  # counter-clockwise polygon: outward is to the right
    pts, en = np.array(out), np.array(nrm)
    # a corner point takes the mean of its own edge's and the previous edge's normal
    corner = np.zeros(len(pts), bool)
    idx = 0
    for i in range(k):
        corner[idx] = True
        a, b = poly[i], poly[(i + 1) % k]
        idx += max(1, int(math.ceil(np.linalg.norm(b - a) / step - 1e-9)))
    prev = np.roll(en, 1, axis=0)
    vn = np.where(corner[:, None], en + prev, en)
    vn /= np.linalg.norm(vn, axis=1)[:, None]
    return pts, vn


def synthetic_roadway(*, length_m: float = 20.0, span_m: float = 5.0, wall_height_m: float = 2.5, rise_m: float = 1.5,
                      station_m: float = 0.1, profile_step_m: float = 0.1, boxes: tuple[Box, ...] = DEFAULT_BOXES,
                      noise_m: float = 0.005, seed: int = 0) -> SyntheticScan:
    """The synthetic roadway mesh (see the module docstring), ``length_m`` long."""
    profile = arch_profile(span_m=span_m, wall_height_m=wall_height_m, rise_m=rise_m)
    pts, nrm = _resample(np.asarray(profile.polygon), profile_step_m)
    n_u = int(math.ceil(length_m / station_m)) + 1
    u = np.linspace(0.0, length_m, n_u)
    du = np.full(n_u, length_m / (n_u - 1))
    du[[0, -1]] *= 0.5
    seg = np.linalg.norm(np.roll(pts, -1, axis=0) - pts, axis=1)
    ds = 0.5 * (seg + np.roll(seg, 1))
    J = len(pts)
    disp = np.zeros((n_u, J))
    a = span_m / 2.0
    on_rib = (np.abs(np.abs(nrm[:, 0]) - 1.0) < 1e-12) & (pts[:, 1] > 0) & (pts[:, 1] < wall_height_m)
    fill = under = 0.0
    for b in boxes:
        side = (pts[:, 0] < 0) if b.side == "left" else (pts[:, 0] > 0)
        rows = (u >= b.u_m[0]) & (u <= b.u_m[1])
        cols = on_rib & side & (pts[:, 1] >= b.z_m[0]) & (pts[:, 1] <= b.z_m[1]) & (np.abs(np.abs(pts[:, 0]) - a) < 1e-9)
        disp[np.ix_(rows, cols)] += b.depth_m
        vol = abs(b.depth_m) * float(du[rows].sum() * ds[cols].sum())
        if b.depth_m > 0:
            fill += vol
        else:
            under += vol
    rng = np.random.default_rng(seed)
    move = disp + (rng.normal(0.0, noise_m, size=disp.shape) if noise_m > 0 else 0.0)
    vv = pts[None, :, 0] + move * nrm[None, :, 0]
    vz = pts[None, :, 1] + move * nrm[None, :, 1]
    verts = np.column_stack([np.repeat(u, J), vv.ravel(), vz.ravel()])
    grid = np.arange(n_u * J).reshape(n_u, J)
    p00, p10 = grid[:-1, :], grid[1:, :]
    p11, p01 = np.roll(grid, -1, axis=1)[1:, :], np.roll(grid, -1, axis=1)[:-1, :]
    faces = np.vstack([np.column_stack([p00.ravel(), p10.ravel(), p11.ravel()]),
                       np.column_stack([p00.ravel(), p11.ravel(), p01.ravel()])])
    return SyntheticScan(vertices=verts, faces=faces, profile=profile, boxes=tuple(boxes), displacement_m=disp.ravel(),
                         fill_m3=fill, underbreak_m3=under, length_m=float(length_m))


def transform(points: np.ndarray, *, tilt_deg: float = 3.0, yaw_deg: float = 30.0, offset_m=(12.0, -4.0, 1.5),
              unit: str = "m", up: str = "z") -> np.ndarray:
    """Roadway-frame points in another pose: tilted about x by ``tilt_deg``, turned about z by
    ``yaw_deg``, moved by ``offset_m``, then written in ``unit`` with ``up`` as the up axis (the
    inverse of what :func:`core.scan.load.load_scan` undoes)."""
    p = np.asarray(points, np.float64)
    t, y = math.radians(tilt_deg), math.radians(yaw_deg)
    rx = np.array([[1, 0, 0], [0, math.cos(t), -math.sin(t)], [0, math.sin(t), math.cos(t)]])
    rz = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])
    q = p @ (rz @ rx).T + np.asarray(offset_m, np.float64)
    if up == "y":  # z-up (x, y, z) is written as y-up (x, z, -y)
        q = np.column_stack([q[:, 0], q[:, 2], -q[:, 1]])
    return q / (0.001 if unit == "mm" else 1.0)


def sample_cloud(scan: SyntheticScan, *, count: int, noise_m: float = 0.005, seed: int = 0) -> np.ndarray:
    """``count`` points on the synthetic mesh (area-weighted) with Gaussian noise along the faces'
    normals: a terrestrial scanner's point cloud of the same roadway."""
    v, f = scan.vertices, scan.faces
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    cr = np.cross(b - a, c - a)
    area = 0.5 * np.linalg.norm(cr, axis=1)
    rng = np.random.default_rng(seed)
    k = rng.choice(len(f), size=count, p=area / area.sum())
    r1, r2 = rng.random(count), rng.random(count)
    flip = r1 + r2 > 1
    r1[flip], r2[flip] = 1 - r1[flip], 1 - r2[flip]
    p = a[k] + r1[:, None] * (b[k] - a[k]) + r2[:, None] * (c[k] - a[k])
    n = cr[k] / (2 * area[k])[:, None]
    return p + rng.normal(0.0, noise_m, size=count)[:, None] * n


def ply_bytes(points: np.ndarray, faces: np.ndarray | None = None, *, comment: str = "spraypath synthetic roadway") -> bytes:
    """A binary little-endian PLY of float32 vertices (and int32 triangles)."""
    v = np.ascontiguousarray(np.asarray(points, "<f4").reshape(-1, 3))
    head = ["ply", "format binary_little_endian 1.0", f"comment {comment}", f"element vertex {len(v)}",
            "property float x", "property float y", "property float z"]
    body = [v.tobytes()]
    if faces is not None and len(faces):
        f = np.asarray(faces, "<i4").reshape(-1, 3)
        head += [f"element face {len(f)}", "property list uchar int vertex_indices"]
        rec = np.empty(len(f), dtype=[("n", "u1"), ("i", "<i4", (3,))])
        rec["n"] = 3
        rec["i"] = f
        body.append(rec.tobytes())
    head.append("end_header")
    return ("\n".join(head) + "\n").encode("ascii") + b"".join(body)




BUNDLED = {"length_m": 20.0, "station_m": 0.2, "profile_step_m": 0.2, "noise_m": 0.005, "seed": 7}
"""The parameters of the bundled example scan ``assets/roadway_scan.ply``."""
BUNDLED_POSE = {"tilt_deg": 2.0, "yaw_deg": 25.0, "offset_m": (105.0, 42.0, -3.0)}
"""Its pose in the scanner's (survey) frame: metres, z up."""


def bundled_scan() -> SyntheticScan:
    """The synthetic roadway of the bundled example scan (roadway frame)."""
    return synthetic_roadway(**BUNDLED)  # type: ignore[arg-type]


def bundled_scan_bytes() -> bytes:
    """The bytes of ``assets/roadway_scan.ply``: :func:`bundled_scan` in :data:`BUNDLED_POSE`, binary PLY."""
    s = bundled_scan()
    return ply_bytes(transform(s.vertices, **BUNDLED_POSE), s.faces,  # type: ignore[arg-type]
                     comment="spraypath synthetic roadway: core.scan.synthetic.bundled_scan_bytes()")
