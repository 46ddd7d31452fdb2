"""3-D scans in the studio, GUI-free: opening one, and which one a tab's map came from.

A scan opens from the command line (``spraypath studio SCAN``: the operator's file, the core's
caps), from the Map tab's bundled files (``preset:NAME``, checked against the listed names by the
Map tab) or as an upload (the upload's own bytes, after the upload caps; :data:`UPLOAD_LIMITS`
hold it to a size the studio can draw and spray, checked from the file size and header before the
body is parsed, :func:`core.scan.load_scan`). Mesh files are parsed from their bytes with no
resolver, so an OBJ's ``mtllib`` or a glTF's external buffer never makes the server read another
file. A bad scan is one :class:`core.io.MapFormatError` line naming the file.

Opening gives a :class:`ScanDoc`: the scan in the roadway frame (:func:`core.scan.prepare_scan`),
its grid (the tab's map) and, computed once and shared by every tab that shows it, its thickness
to the design profile and its drawing mesh (:mod:`core.scan.display`). A tab keeps the scans it
opened in ``session.extras["scans"]`` (:func:`register`); :func:`scan_of` is the one its current
map came from (edits keep the grid's ``meta["scan"]``, so an edited grid still shows its scan).
"""

from __future__ import annotations

import json
import threading
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from spraypath.core.grid import GridMap
    from spraypath.core.scan import PreparedScan, Thickness
    from spraypath.core.scan.display import DrawMesh
    from spraypath.core.scan.profile import DesignProfile

    from .session import Session

__all__ = ["ScanDoc", "UPLOAD_LIMITS", "DRAW_FACES", "KEEP_SCANS", "is_scan_name", "open_scan", "open_scan_spec",
           "register", "scan_of"]

DRAW_FACES = 60_000
"""Most triangles drawn of a scan. Ours: SwiftShader (software WebGL) draws 60 k triangles in a
frame well under a second, and the mesh is ~2 MB on the wire; every figure comes from the whole scan."""
KEEP_SCANS = 3
"""Scans a tab keeps (its undo history may go back to them); older ones are let go."""


def _upload_limits() -> Any:
    from spraypath.core.scan import ScanLimits

    from .mapfiles import MAX_UPLOAD_BYTES

    return ScanLimits(max_file_bytes=MAX_UPLOAD_BYTES, max_points=4_000_000, max_faces=4_000_000)


UPLOAD_LIMITS = _upload_limits()
"""Caps on an uploaded or bundled scan (ours): the upload cap in bytes, 4 M points and 4 M faces
(~100 MB of coordinates in memory; a 40 m roadway at survey density is 1 M points)."""


def is_scan_name(name: str | Path) -> bool:
    """True for a file name with a scan ending the studio opens as a scan (.ply .obj .stl .glb .xyz)."""
    from .mapfiles import SCAN_SUFFIXES

    return Path(str(name)).suffix.lower() in SCAN_SUFFIXES


def _key(meta: Any) -> str:
    return json.dumps(meta, sort_keys=True, default=str)


class ScanDoc:
    """One opened scan: the prepared scan, its grid, and what is computed once for drawing it."""

    def __init__(self, prepared: PreparedScan, label: str) -> None:
        self.prepared = prepared
        self.label = label
        """The name shown (the file's, never a server path)."""
        self.grid: GridMap = prepared.grid
        self._key = _key(prepared.grid.meta.get("scan"))
        self._lock = threading.Lock()
        self._mesh: DrawMesh | None = None
        self._thickness: tuple[DesignProfile, Thickness] | None = None

    def matches(self, grid: GridMap) -> bool:
        """True if ``grid`` is this scan's grid, or an edit or a saved copy of it."""
        m = grid.meta.get("scan")
        return m is not None and (m is self.grid.meta.get("scan") or _key(m) == self._key)

    def draw_mesh(self) -> DrawMesh:
        """The drawing mesh (at most :data:`DRAW_FACES` triangles), computed once."""
        from spraypath.core.scan.display import decimate

        with self._lock:
            if self._mesh is None:
                self._mesh = decimate(self.prepared.surface, max_faces=DRAW_FACES)
            return self._mesh

    def thickness(self) -> tuple[DesignProfile, Thickness]:
        """The design (the roadway's median cross-section) and the thickness to it, computed once."""
        from spraypath.core.scan import median_profile, thickness

        with self._lock:
            if self._thickness is None:
                surf = self.prepared.surface
                design = median_profile(surf.centres, centre_z_m=surf.centre_z_m)
                self._thickness = (design, thickness(surf, design))
            return self._thickness

    def warm(self) -> threading.Thread:
        """Compute the drawing mesh and the thickness on a daemon thread (before a tab asks)."""
        def job() -> None:
            try:
                self.draw_mesh()
                self.thickness()
            except Exception:  # the tab that asks computes again and reports it
                pass

        t = threading.Thread(target=job, name="scan-warm", daemon=True)
        t.start()
        return t


def open_scan(path: str | Path, *, label: str | None = None, limits: Any = None, resolution_m: float | None = None,
              max_cells: int | None = None) -> ScanDoc:
    """Open the scan file ``path`` (caps ``limits``: None the core's; ``resolution_m`` None: the
    grid's default 0.1 m) as a :class:`ScanDoc`. A bad file raises :class:`core.io.MapFormatError`
    naming ``label`` (default the file's name) in one line."""
    from spraypath.core.io import MapFormatError, MapTooLarge
    from spraypath.core.io.limits import resolve_limit
    from spraypath.core.scan import GridParams, ScanFormatError, ScanLimits, ScanTooLarge, load_scan, prepare_scan
    from spraypath.core.scan.pipeline import DEFAULT_RESOLUTION_M

    p = Path(path)
    name = label or p.name
    cells = resolve_limit(max_cells)
    try:
        scan = load_scan(p, limits=limits if limits is not None else ScanLimits())
        gp = GridParams(resolution_m=DEFAULT_RESOLUTION_M if resolution_m is None else float(resolution_m))
        prepared = prepare_scan(scan, grid=gp, max_cells=cells)
    except ScanTooLarge as exc:
        msg = str(exc).replace(str(p), name)
        if exc.what == "cells":
            raise MapTooLarge(msg, cells=exc.value, limit=exc.limit) from None
        raise MapFormatError(msg) from None
    except (ScanFormatError, ValueError) as exc:
        raise MapFormatError(str(exc).replace(str(p), name).splitlines()[0] if str(exc) else f"{name}: not a usable scan") from None
    g = prepared.grid
    g.meta["format"] = "scan"
    g.meta["source"] = Path(name).name
    return ScanDoc(prepared, Path(name).name)


def open_scan_spec(spec: str, *, resolution_m: float | None = None, limits: Any = None) -> ScanDoc | None:
    """The :class:`ScanDoc` of a map argument naming a scan file (a path, ``preset:NAME`` or a
    bundled name), else None (the map is not a scan: read it with :func:`core.io.load_map`)."""
    from spraypath.core.io.dispatch import _find_preset

    text = spec.strip()
    path: Path | None = None
    if text.lower().startswith("preset:"):
        path = _find_preset(text.split(":", 1)[1])
    else:
        p = Path(text).expanduser()
        path = p if p.is_file() else (_find_preset(text) if len(p.parts) == 1 else None)
    if path is None or not is_scan_name(path):
        return None
    return open_scan(path, label=path.name, resolution_m=resolution_m, limits=limits)


def register(session: Session, doc: ScanDoc) -> None:
    """Keep ``doc`` with the tab (newest first, at most :data:`KEEP_SCANS`)."""
    scans: list[ScanDoc] = session.extras.setdefault("scans", [])
    if doc in scans:
        scans.remove(doc)
    scans.insert(0, doc)
    del scans[KEEP_SCANS:]


def scan_of(session: Session) -> ScanDoc | None:
    """The scan the tab's current map came from, or None."""
    g = session.grid
    for doc in session.extras.get("scans", ()):
        if doc.matches(g):
            return doc
    return None
