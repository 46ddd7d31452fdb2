"""View tab: camera presets, scene layers, path layers, overlays and the colour legend."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Mapping

from ..scene.overlays import legend_html
from ..scene.camera import auto_wall_height_m, frame_camera

if TYPE_CHECKING:
    from viser import GuiButtonGroupHandle, GuiCheckboxHandle, GuiEvent, GuiHtmlHandle, GuiSliderHandle

    from ..session import MapState, Session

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


def build(session: Session) -> ViewHandles:
    gui = session.gui
    assert gui is not None, "panels are built for a live tab (session.gui set)"
    toggles: dict[str, GuiCheckboxHandle] = {}
    with gui.add_folder("Camera", expand_by_default=True):
        grp = gui.add_button_group("View", ("Oblique", "Top"))

        @grp.on_click
        def _(e: GuiEvent[GuiButtonGroupHandle]) -> None:
            if session.client is not None:
                frame_camera(session.client.camera, session.grid, "top" if e.target.value == "Top" else "oblique")

    def _checkbox(key: str, label: str) -> None:
        val = getattr(session.view, key)
        if val is None and key == "roof" and session.layer is not None:
            val = session.layer.roof_visible
        cb = gui.add_checkbox(label, bool(val))
        toggles[key] = cb

        @cb.on_update
        def _(_e: GuiEvent[GuiCheckboxHandle]) -> None:
            session.set_view(key, bool(cb.value))

    with gui.add_folder("Scene", expand_by_default=True):
        for key, label in _LAYERS:
            _checkbox(key, label)
        wh = gui.add_slider("Wall height [m]", min=0.05, max=6.0, step=0.05,
                            initial_value=round(float(session.view.wall_height_m or auto_wall_height_m(session.grid)), 2),
                            hint="Height of the obstacle blocks [m] (display only; planning is 2-D).")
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
        legend = gui.add_html(legend_html(session.grid.resolution))

    def _on_state(old: MapState, new: MapState, label: str) -> None:
        if old.grid.resolution != new.grid.resolution:
            legend.content = legend_html(new.grid.resolution)
        if old.grid.shape != new.grid.shape or old.grid.resolution != new.grid.resolution:
            if not session.view.wall_height_m:
                guard["on"] = True
                try:
                    wh.value = round(auto_wall_height_m(new.grid), 2)  # type: ignore[misc]  # viser's value setter is apart from its getter: mypy reads it read-only
                finally:
                    guard["on"] = False

    session.on("state", _on_state)
    return ViewHandles(camera=grp, toggles=toggles, wall_height=wh, legend=legend)
