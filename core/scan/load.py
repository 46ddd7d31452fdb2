"""Scan loaders: triangle meshes (PLY, OBJ, STL, GLB through trimesh) and point clouds (a PLY of
vertices only, plain ``x y z`` text).

Every loader takes the file's **unit** (``"m"`` or ``"mm"``) and **up axis** (``"z"`` or ``"y"``:
survey and GIS tools write z up, many graphics and scanner-viewer exports y up) and returns a
:class:`Scan` in metres with z up, in the scan's own frame otherwise (the floor and the roadway
axis are found later, :mod:`core.scan.frame`). The size caps (:class:`~core.scan.headers.ScanLimits`)
are checked from the file size and the header before the body is parsed; a bad file is one
:class:`~core.scan.errors.ScanFormatError` line naming the file. Mesh files are parsed from their
bytes with no resolver, so a file never makes the loader read another file (an OBJ's ``mtllib``,
a glTF's external buffers).
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import ScanFormatError, ScanTooLarge
from .headers import POINT_SUFFIXES, ScanLimits, check_declared

__all__ = ["Scan", "load_scan", "UNITS", "UP_AXES", "to_z_up"]

UNITS = {"m": 1.0, "mm": 0.001}
"""Accepted units and their size in metres."""
UP_AXES = ("z", "y")
"""Accepted up axes of a file."""
MIN_POINTS = 16
"""Fewest points a scan must have to find a floor and an axis in it."""


@dataclass(frozen=True, eq=False)
class Scan:
    """A scan in metres, z up (arrays read-only)."""

    points: np.ndarray
    """``(N, 3)`` float64 vertices of the mesh, or the points of a cloud [m]."""
    faces: np.ndarray | None
    """``(M, 3)`` int64 vertex indices of the triangles; None for a point cloud."""
    name: str = ""
    """The file it came from."""
    unit: str = "m"
    """The unit of the file (the arrays are always metres)."""
    up: str = "z"
    """The up axis of the file (the arrays are always z up)."""

    def __post_init__(self) -> None:
        p = np.array(self.points, dtype=np.float64, copy=True).reshape(-1, 3)  # ours: read-only below
        p.setflags(write=False)
        object.__setattr__(self, "points", p)
        if self.faces is not None:
            f = np.array(self.faces, dtype=np.int64, copy=True).reshape(-1, 3)
            if len(f) and (f.min() < 0 or f.max() >= len(p)):
                raise ScanFormatError(f"{self.name or 'scan'}: a face refers to a vertex that does not exist")
            f.setflags(write=False)
            object.__setattr__(self, "faces", f)

    @property
    def is_mesh(self) -> bool:
        """True for a triangle mesh with at least one face."""
        return self.faces is not None and len(self.faces) > 0

    def describe(self) -> str:
        """One line: kind, counts and extent."""
        lo, hi = self.points.min(0), self.points.max(0)
        ext = " x ".join(f"{v:.1f}" for v in hi - lo)
        kind = f"mesh of {len(self.faces):,} faces, {len(self.points):,} vertices" if self.is_mesh and self.faces is not None \
            else f"point cloud of {len(self.points):,} points"
        return f"{kind}, {ext} m"


def to_z_up(points: np.ndarray, up: str) -> np.ndarray:
    """``points`` with ``up`` turned to +z by a proper rotation (y up: a quarter turn about x,
    ``(x, y, z) -> (x, -z, y)``)."""
    if up == "z":
        return points
    return np.column_stack([points[:, 0], -points[:, 2], points[:, 1]])


def _check_options(unit: str, up: str) -> None:
    if unit not in UNITS:
        raise ValueError(f"unit must be one of {', '.join(UNITS)}, got {unit!r}")
    if up not in UP_AXES:
        raise ValueError(f"up axis must be one of {', '.join(UP_AXES)}, got {up!r}")


def _read_xyz(path: Path, data: bytes) -> np.ndarray:
    text = data.replace(b",", b" ").replace(b";", b" ").decode("utf-8", "replace")
    try:
        arr = np.loadtxt(io.StringIO(text), usecols=(0, 1, 2), comments=("#", "//"), dtype=np.float64, ndmin=2)
    except ValueError as exc:
        first = str(exc).splitlines()[0] if str(exc) else "bad number"
        raise ScanFormatError(f"{path}: not a point list of 'x y z' lines ({first})") from None
    return arr


def _read_mesh(path: Path, data: bytes, fmt: str) -> tuple[np.ndarray, np.ndarray | None]:
    import trimesh

    try:
        obj = trimesh.load(io.BytesIO(data), file_type=fmt, process=False)
    except Exception as exc:  # trimesh raises many kinds on a damaged file
        msg = str(exc).replace("\n", " ")[:160] or exc.__class__.__name__
        raise ScanFormatError(f"{path}: cannot read the {fmt.upper()} file ({msg})") from None
    if isinstance(obj, trimesh.Scene):
        parts = [g for g in obj.dump() if isinstance(g, (trimesh.Trimesh, trimesh.PointCloud))]
        meshes = [g for g in parts if isinstance(g, trimesh.Trimesh) and len(g.faces)]
        if meshes:
            obj = trimesh.util.concatenate(meshes)
        elif parts:
            obj = trimesh.PointCloud(np.vstack([np.asarray(g.vertices) for g in parts]))
        else:
            raise ScanFormatError(f"{path}: the {fmt.upper()} file holds no mesh or points")
    if isinstance(obj, trimesh.Trimesh):
        v, f = np.asarray(obj.vertices, np.float64), np.asarray(obj.faces, np.int64)
        return v, (f if len(f) else None)
    if isinstance(obj, trimesh.PointCloud):
        return np.asarray(obj.vertices, np.float64), None
    raise ScanFormatError(f"{path}: the {fmt.upper()} file holds no mesh or points (got {type(obj).__name__})")


def load_scan(path: str | Path, *, unit: str = "m", up: str = "z", limits: ScanLimits = ScanLimits()) -> Scan:
    """Read the mesh or point cloud ``path`` (by its ending: ``.ply``, ``.obj``, ``.stl``,
    ``.glb``; ``.xyz``/``.pts``/``.txt`` text) in ``unit`` with ``up`` as its up axis.

    The caps of ``limits`` are checked from the file size and header first
    (:func:`~core.scan.headers.check_declared`), the parsed counts again after; non-finite
    coordinates are refused for a mesh and dropped from a cloud (the count is in the error if too
    few are left)."""
    _check_options(unit, up)
    p = Path(path).expanduser()
    declared = check_declared(p, limits)
    data = p.read_bytes()
    faces: np.ndarray | None
    if p.suffix.lower() in POINT_SUFFIXES:
        pts, faces = _read_xyz(p, data), None
    else:
        pts, faces = _read_mesh(p, data, declared.format)
    del data
    if len(pts) > limits.max_points:
        raise ScanTooLarge(f"{p}: holds {len(pts):,} points, more than the cap of {limits.max_points:,}",
                           what="points", value=len(pts), limit=limits.max_points)
    if faces is not None and len(faces) > limits.max_faces:
        raise ScanTooLarge(f"{p}: holds {len(faces):,} faces, more than the cap of {limits.max_faces:,}",
                           what="faces", value=len(faces), limit=limits.max_faces)
    finite = np.isfinite(pts).all(axis=1)
    if not finite.all():
        if faces is not None:
            raise ScanFormatError(f"{p}: {int((~finite).sum()):,} vertices have non-finite coordinates")
        pts = pts[finite]
    if len(pts) < MIN_POINTS:
        raise ScanFormatError(f"{p}: {len(pts)} usable points; a scan needs at least {MIN_POINTS}")
    pts = to_z_up(pts * UNITS[unit], up)
    return Scan(points=pts, faces=faces, name=str(p), unit=unit, up=up)
