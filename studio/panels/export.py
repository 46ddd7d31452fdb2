"""Export tab: the path (CSV, JSON, ROS nav_msgs/Path YAML; metres, map frame), the plan as a
ROS 2 bag (/map, /plan, /plan_cells; :mod:`studio.bagfiles`), the metrics (JSON) and the scene
(standalone HTML, .viser recording), as browser downloads."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from viser import Icon

from ..mapfiles import safe_stem

if TYPE_CHECKING:
    from viser import GuiButtonHandle, GuiDropdownHandle

    from spraypath.core.frames import MapPath

    from ..plan_service import PlanOutcome
    from ..session import Session

TAB = "Export"
ORDER = 10

WHICH = ("Final path (smoothed if any)", "Raw A* path", "Smoothed curve")


def path_for_export(outcome: PlanOutcome | None, which: str) -> MapPath | None:
    """The path the dropdown names in the map frame (positions and headings, the map origin's yaw
    applied by :func:`core.frames.path_in_map_frame`), or None if the plan has no such path. The
    headings are the robot's own where the plan has them (a rectangle's poses, final path only),
    else the direction of travel."""
    from spraypath.core.frames import path_in_map_frame

    if outcome is None or not outcome.success:
        return None
    p: np.ndarray | None
    if which == WHICH[1]:
        p = outcome.raw_path_m
    elif which == WHICH[2]:
        p = outcome.smoothed_m
    else:
        p = outcome.path_m
    if p is None or len(p) == 0:
        return None
    p = np.asarray(p, dtype=np.float64).reshape(-1, 2)
    yaw = None
    fy = getattr(outcome, "final_yaw_rad", None)  # grid frame
    if which == WHICH[0] and fy is not None and len(fy) == len(p):
        yaw = np.asarray(fy, np.float64).reshape(-1)
    return path_in_map_frame(outcome.grid, p, yaw_rad=yaw)


def export_file(session: Session, kind: str, which: str = WHICH[0]) -> tuple[str, bytes]:
    """``(file name, bytes)`` of one export; ValueError (shown to the user) if there is nothing
    to export. ``kind``: ``csv``, ``json``, ``ros``, ``bag`` (zip), ``mcap``, ``metrics``, ``html``,
    ``viser``."""
    from spraypath.core.export import metrics_to_json, path_to_csv, path_to_json, path_to_ros_yaml

    out = session.plan
    stem = safe_stem(session.grid.name, "spraypath")
    if kind in ("html", "viser"):
        from ..scene.export import scene_html, scene_recording

        if kind == "html":
            return f"{stem}-scene.html", scene_html(session).encode("utf-8")
        return f"{stem}-scene.viser", scene_recording(session)
    if kind in ("bag", "mcap"):
        from ..bagfiles import plan_bag_file

        return plan_bag_file(out, packing="zip" if kind == "bag" else "mcap")
    if out is None:
        raise ValueError("nothing planned yet: press Plan first")
    if kind == "metrics":
        return f"{stem}-{out.planner}-metrics.json", metrics_to_json(out.metrics_dict()).encode()
    p = path_for_export(out, which)
    if p is None:
        raise ValueError(f"the last plan has no {which.lower()}" + ("" if out.success else f" ({out.reason})"))
    tag = f"{stem}-{out.planner}"
    if kind == "csv":
        return f"{tag}-path.csv", path_to_csv(p).encode()
    if kind == "json":
        md = out.metrics_dict()
        cells = out.result.path_cells if which == WHICH[1] and out.result is not None else None
        return f"{tag}-path.json", path_to_json(p, cells=cells, planner=out.planner, metrics=out.result.metrics if out.result else None,
                                                extra={k: md[k] for k in ("map", "frame", "safety", "robot")} | {"path": which}
                                                ).encode()
    if kind == "ros":
        return f"{tag}-path.yaml", path_to_ros_yaml(p, frame_id="map").encode()
    raise ValueError(f"unknown export {kind!r}")


@dataclass(frozen=True)
class ExportHandles:
    """The Export tab's inputs: the path choice and one download button per file."""

    which: GuiDropdownHandle
    """Which path to export (final, raw A*, smoothed)."""
    csv: GuiButtonHandle
    json: GuiButtonHandle
    ros: GuiButtonHandle
    """The path as ROS nav_msgs/Path YAML."""
    bag: GuiButtonHandle
    """The plan as a ROS 2 bag folder in a .zip."""
    mcap: GuiButtonHandle
    metrics: GuiButtonHandle
    html: GuiButtonHandle
    """The scene as a standalone HTML page."""
    viser: GuiButtonHandle
    """The scene as a ``.viser`` recording."""

    def button(self, kind: str) -> GuiButtonHandle:
        """The download button of ``kind`` (one of :data:`EXPORT_KINDS`)."""
        if kind not in EXPORT_KINDS:
            raise KeyError(kind)
        return getattr(self, kind)


EXPORT_KINDS = ("csv", "json", "ros", "bag", "mcap", "metrics", "html", "viser")
"""The download buttons of :class:`ExportHandles`."""


def build(session: Session) -> ExportHandles:
    gui = session.gui
    assert gui is not None, "panels are built for a live tab (session.gui set)"
    buttons: dict[str, GuiButtonHandle] = {}
    gui.add_markdown("Paths are written in **metres in the map frame** (the map's origin and resolution applied).")
    which = gui.add_dropdown("Path", WHICH, initial_value=WHICH[0])

    def _send(kind: str) -> None:
        try:
            name, data = export_file(session, kind, which.value)
        except (ValueError, OSError) as exc:
            session.notify("Nothing exported", str(exc), "warning")
            return
        if session.client is not None:
            session.client.send_file_download(name, data, save_immediately=True)

    def _button(kind: str, label: str) -> None:
        b = gui.add_button(label, icon=Icon.DOWNLOAD)
        b.on_click(lambda _e: _send(kind))
        buttons[kind] = b

    with gui.add_folder("Path", expand_by_default=True):
        for kind, label in (("csv", "Path as CSV"), ("json", "Path as JSON"), ("ros", "Path as ROS nav_msgs/Path YAML")):
            _button(kind, label)
    with gui.add_folder("ROS 2 bag", expand_by_default=False):
        gui.add_markdown("<small>The map, the smoothed curve (<code>/plan</code>) and the cell path "
                         "(<code>/plan_cells</code>), ROS 2 Humble messages. The .zip is the rosbag2 folder "
                         "(<code>ros2 bag play</code>); the .mcap opens in Foxglove.</small>")
        for kind, label in (("bag", "Plan as ROS 2 bag (.zip folder)"), ("mcap", "Plan as ROS 2 bag (.mcap file)")):
            _button(kind, label)
    with gui.add_folder("Metrics", expand_by_default=True):
        _button("metrics", "Metrics as JSON")
    with gui.add_folder("Scene", expand_by_default=True):
        _button("html", "Scene as standalone HTML")
        _button("viser", "Scene as .viser recording")
    return ExportHandles(which=which, csv=buttons["csv"], json=buttons["json"], ros=buttons["ros"], bag=buttons["bag"],
                         mcap=buttons["mcap"], metrics=buttons["metrics"], html=buttons["html"], viser=buttons["viser"])
