"""View tab: camera presets, scene layers, path layers, overlays and the colour legend."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Mapping

from ..scene.overlays import legend_html
from ..scene.camera import auto_wall_height_m, frame_camera

if TYPE_CHECKING:
    from viser import GuiButtonGroupHandle, GuiCheckboxHandle, GuiHtmlHandle, GuiSliderHandle

TAB = "View"
ORDER = 10

_LAYERS = [
    ("walls", "Walls"),
    ("roof", "Roof arch"),
    ("robot", "Robot"),
    ("grid_lines", "Cell grid lines"),
    ("unknown", "Unknown space (flat, dim)"),
]
_PATHS = [
    ("path_raw", "A* path (raw)"),
    ("path_repaired", "Repaired segments"),
    ("path_smoothed", "Smoothed curve"),
    ("unsafe", "Unsafe nodes and segments"),
    ("footprint", "Robot footprint (red: < radius + margin)"),
]
_OVERLAYS = [
    ("overlay_connectivity", "Connectivity per expanded node"),
    ("overlay_entropy", "Local entropy heatmap"),
    ("overlay_clearance", "Clearance heatmap"),
    ("overlay_open_closed", "Open and closed sets"),
]


@dataclass(frozen=True)
class ViewHandles:
    """The View tab's inputs."""

    camera: GuiButtonGroupHandle
    """Oblique / Top camera presets."""
    toggles: Mapping[str, GuiCheckboxHandle]
    """One checkbox per scene layer, path layer and overlay, keyed by its
    :class:`studio.session.ViewSettings` field (``walls``, ``raw``, ``overlay_clearance`` ...)."""
    wall_height: GuiSliderHandle
    """Height of the obstacle blocks [m] (display only)."""
    legend: GuiHtmlHandle
    """The colour legend."""


def build(session: Any) -> ViewHandles:
    gui = session.gui
    h: dict[str, Any] = {}
    toggles: dict[str, Any] = {}
    with gui.add_folder("Camera", expand_by_default=True):
        grp = gui.add_button_group("View", ("Oblique", "Top"))
        h["camera"] = grp

        @grp.on_click
        def _(e) -> None:
            if session.client is not None:
                frame_camera(session.client.camera, session.grid, "top" if e.target.value == "Top" else "oblique")

    def _checkbox(key: str, label: str) -> None:
        val = getattr(session.view, key)
        if val is None and key == "roof" and session.layer is not None:
            val = session.layer.roof_visible
        cb = gui.add_checkbox(label, bool(val))
        toggles[key] = cb
        cb.on_update(lambda _e, k=key, c=cb: session.set_view(k, bool(c.value)))

    with gui.add_folder("Scene", expand_by_default=True):
        for key, label in _LAYERS:
            _checkbox(key, label)
        wh = gui.add_slider("Wall height [m]", min=0.05, max=6.0, step=0.05,
                            initial_value=round(float(session.view.wall_height_m or auto_wall_height_m(session.grid)), 2),
                            hint="Height of the obstacle blocks [m] (display only; planning is 2-D).")
        h["wall_height"] = wh
        guard = {"on": False}

        @wh.on_update
        def _(_e) -> None:
            if not guard["on"]:
                session.set_view("wall_height_m", float(wh.value))

    with gui.add_folder("Paths", expand_by_default=True):
        for key, label in _PATHS:
            _checkbox(key, label)
    with gui.add_folder("Overlays (floor)", expand_by_default=True):
        for key, label in _OVERLAYS:
            _checkbox(key, label)
    with gui.add_folder("Legend", expand_by_default=True):
        h["legend"] = gui.add_html(legend_html(session.grid.resolution))

    def _on_state(old, new, label) -> None:
        if old.grid.resolution != new.grid.resolution:
            h["legend"].content = legend_html(new.grid.resolution)
        if old.grid.shape != new.grid.shape or old.grid.resolution != new.grid.resolution:
            if not session.view.wall_height_m:
                guard["on"] = True
                try:
                    h["wall_height"].value = round(auto_wall_height_m(new.grid), 2)
                finally:
                    guard["on"] = False

    session.on("state", _on_state)
    return ViewHandles(toggles=toggles, **h)
