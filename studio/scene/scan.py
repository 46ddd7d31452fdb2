"""Drawing a 3-D scan: its surface coloured by spray quality or by shotcrete depth.

The scan is drawn as its drawing mesh (:func:`core.scan.display.decimate`, at most
:data:`studio.scanfiles.DRAW_FACES` triangles), one mesh node per colour class (viser's simple
mesh has one colour), all classes of one colour mode under one frame, so switching the mode is a
visibility change of two frames and sends no geometry again. Node names::

    /sp/ext/scan                     the scan (lifted LIFT_M above the grid's floor quad)
    /sp/ext/scan/{quality,thickness} one frame per colour mode
    /sp/ext/scan/<mode>/c<k>         the triangles of class k

Triangles are wound with their normal into the roadway and drawn front side only, so from outside
the roadway the near rib and the roof are culled and the inside shows (floor, far rib, far roof).
The class of a drawn triangle is the class covering the most area among the scan faces merged
into it (:func:`core.scan.display.class_per_drawn`); the legend's areas are the whole scan's.
"""

from __future__ import annotations

import html
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from viser import SceneApi

    from spraypath.core.scan.display import DrawMesh

__all__ = ["ROOT", "LIFT_M", "MODES", "Classes", "quality_classes", "thickness_classes", "ScanLayer", "legend_html"]

ROOT = "/sp/ext/scan"
LIFT_M = 0.02
"""The scan is drawn this much above the grid's floor quad [m] (display only), so its floor does not
flicker against it."""
MODES = {"quality": "Coverage quality", "thickness": "Shotcrete thickness"}
"""Colour modes: key -> label."""

FLOOR_RGB = (120, 114, 106)
PLAIN_RGB = (170, 164, 150)
GOOD_RGB = (46, 184, 92)
FAIR_RGB = (236, 176, 36)
MISS_RGB = (214, 40, 40)
SCALE_RGB = (214, 60, 200)
THICK_RGBS = ((198, 226, 255), (120, 180, 240), (60, 120, 220), (40, 60, 170), (30, 20, 110))
"""Shotcrete depth bins, light (the layer alone) to dark (deep over-break)."""


@dataclass(frozen=True)
class Classes:
    """A labelling of the scan's faces for one colour mode."""

    per_face: np.ndarray
    """``(F,)`` int64 class of each scan face, 0 .. len(labels) - 1."""
    labels: tuple[str, ...]
    colours: tuple[tuple[int, int, int], ...]


def quality_classes(face_quality: np.ndarray) -> Classes:
    """Classes of :func:`core.scan.display.face_quality` (floor -1, uncovered 0, fair 1, good 2)."""
    return Classes(np.asarray(face_quality, np.int64) + 1, ("floor (not sprayed)", "uncovered", "fair", "good"),
                   (FLOOR_RGB, MISS_RGB, FAIR_RGB, GOOD_RGB))


def thickness_edges_m(layer_m: float) -> np.ndarray:
    """Upper edges of the thickness bins [m]: the layer alone, then up to +5, +15, +25 cm of over-break."""
    return layer_m + np.array([0.0, 0.05, 0.15, 0.25])


def thickness_classes(depth_m: np.ndarray, *, sprayed: np.ndarray, underbreak: np.ndarray, layer_m: float) -> Classes:
    """Classes of the shotcrete thickness per face (:func:`core.scan.display.shotcrete_depth_m`): the
    floor, under-break (scale before spraying), then five thickness bins (:func:`thickness_edges_m`)."""
    e = thickness_edges_m(layer_m)
    bins = np.searchsorted(e, np.asarray(depth_m, np.float64), side="left")  # 0 .. 4
    c = np.where(~np.asarray(sprayed, bool), 0, np.where(np.asarray(underbreak, bool), 1, 2 + bins)).astype(np.int64)
    cm = [f"{v * 100:.0f}" for v in e]
    labels = ("floor (not sprayed)", "under-break: scale first", f"the layer alone ({cm[0]} cm)", f"{cm[0]}-{cm[1]} cm",
              f"{cm[1]}-{cm[2]} cm", f"{cm[2]}-{cm[3]} cm", f"> {cm[3]} cm")
    return Classes(c, labels, (FLOOR_RGB, SCALE_RGB) + THICK_RGBS)


def legend_html(title: str, classes: Classes, areas_m2: np.ndarray, note: str = "") -> str:
    """A legend: swatch, label and the class's area on the whole scan."""
    rows = "".join(
        f"<tr><td><span style='color:rgb{tuple(c)}'>■</span> {html.escape(lab)}</td>"
        f"<td style='text-align:right;padding-left:8px'>{a:,.1f} m²</td></tr>"
        for lab, c, a in zip(classes.labels, classes.colours, areas_m2))
    extra = f"<div style='opacity:.75'>{html.escape(note)}</div>" if note else ""
    return f"<div style='font-size:0.85em'><b>{html.escape(title)}</b><table>{rows}</table>{extra}</div>"


class ScanLayer:
    """The scan's nodes in one tab's scene (see the module docstring)."""

    def __init__(self, scene: SceneApi) -> None:
        self.scene = scene
        self.root: Any = None
        self.frames: dict[str, Any] = {}
        self.nodes: dict[str, list[Any]] = {}
        self.drawn: dict[str, np.ndarray] = {}
        """Per mode, ``(D, 3)`` uint8 colour of every drawn triangle (tests)."""
        self.class_faces: dict[str, list[int]] = {}
        """Per mode, the triangle count of each class mesh drawn (benchmarks: what the page must draw)."""
        self.mode = "thickness"
        self.visible = True

    def _root(self) -> None:
        if self.root is None:
            self.root = self.scene.add_frame(ROOT, show_axes=False, position=(0.0, 0.0, LIFT_M), visible=self.visible)

    def draw(self, mode: str, mesh: DrawMesh, drawn_class: np.ndarray, classes: Classes) -> None:
        """(Re)draw colour mode ``mode``: the triangles of each class as one mesh node."""
        if mode not in MODES:
            raise ValueError(f"unknown colour mode {mode!r}")
        self._root()
        self.drop(mode)
        fr = self.scene.add_frame(f"{ROOT}/{mode}", show_axes=False, visible=mode == self.mode)
        self.frames[mode] = fr
        handles = []
        counts = []
        rgb = np.zeros((mesh.n_faces, 3), np.uint8)
        for k, colour in enumerate(classes.colours):
            sel = np.nonzero(drawn_class == k)[0]
            if len(sel) == 0:
                continue
            rgb[sel] = colour
            f = mesh.faces[sel]
            counts.append(len(sel))
            used, inv = np.unique(f, return_inverse=True)
            handles.append(self.scene.add_mesh_simple(
                f"{ROOT}/{mode}/c{k}", mesh.vertices[used], inv.reshape(-1, 3).astype(np.uint32), color=colour,
                flat_shading=True, side="front", cast_shadow=False, receive_shadow=False))
        self.nodes[mode] = handles
        self.drawn[mode] = rgb
        self.class_faces[mode] = counts

    def show(self, mode: str) -> None:
        """Show colour mode ``mode`` (the other one hidden)."""
        if mode not in MODES:
            raise ValueError(f"unknown colour mode {mode!r}")
        self.mode = mode
        for m, fr in self.frames.items():
            fr.visible = m == mode

    def set_visible(self, on: bool) -> None:
        self.visible = bool(on)
        if self.root is not None:
            self.root.visible = self.visible

    def drop(self, mode: str) -> None:
        for h in self.nodes.pop(mode, []):
            try:
                h.remove()
            except Exception:
                pass
        fr = self.frames.pop(mode, None)
        if fr is not None:
            try:
                fr.remove()
            except Exception:
                pass
        self.drawn.pop(mode, None)
        self.class_faces.pop(mode, None)

    def clear(self) -> None:
        for m in list(self.frames):
            self.drop(m)
        if self.root is not None:
            try:
                self.root.remove()
            except Exception:
                pass
            self.root = None

    def colours(self) -> np.ndarray:
        """``(D, 3)`` the colours of the mode shown now (empty if it is not drawn)."""
        return self.drawn.get(self.mode, np.zeros((0, 3), np.uint8))
