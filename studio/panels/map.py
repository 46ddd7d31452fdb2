"""Map tab: click modes and brush, undo/redo/clear, new random or tunnel maps, presets,
upload and download, saved workspaces."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Iterable

from viser import Icon

from ..mapfiles import UploadCollector, map_npz_bytes, map_zip_bytes, safe_stem
from ..session import MODES, SLAM_GREY_SWITCH, map_warnings

if TYPE_CHECKING:
    from viser import (GuiApi, GuiButtonHandle, GuiCheckboxHandle, GuiDropdownHandle, GuiEvent, GuiMarkdownHandle,
                       GuiNumberHandle, GuiSliderHandle, GuiUploadButtonHandle)

    from spraypath.core.grid import GridMap

    from ..session import MapState, Session

TAB = "Map"
ORDER = 10

GESTURES = """\
**Click** a cell: the mode's action. **Shift + drag**: paint walls; **Ctrl + drag**: erase
(brush radius below). **Ctrl + Shift + drag**: fill a rectangle; **Alt + drag**: clear a
rectangle. **Drag the start, the goal** (or the robot) and the plan follows; drag a placed
obstacle to move it. Plain drag elsewhere orbits, right drag pans, wheel zooms.
**Ctrl+Z / Ctrl+Shift+Z**: undo/redo.
"""


def _spec_reread(spec: str, options: dict | None = None):
    """``reread(unknown_value)``: ``load_map(spec, **options)`` with that unknown value."""
    def reread(unknown_value: int | None) -> Any:
        from spraypath.core.io import load_map

        return load_map(spec, **{**(options or {}), "unknown_value": unknown_value})

    return reread


def _load_spec(session: Session, spec: str, label: str) -> None:
    from spraypath.core.io import load_map

    client = session.client
    note = client.add_notification("Loading map", spec, loading=True, with_close_button=False) if client else None
    try:
        t0 = time.perf_counter()
        from ..scanfiles import UPLOAD_LIMITS, is_scan_name, open_scan_spec, register

        doc = open_scan_spec(spec, limits=UPLOAD_LIMITS) if spec.startswith("preset:") and is_scan_name(spec) else None
        if doc is not None:  # a bundled 3-D scan: the Scan tab draws it
            register(session, doc)
        grid = doc.grid if doc is not None else load_map(spec)
        session.load(grid, label, reread=None if doc is not None else _spec_reread(spec))
        if note is not None:
            note.title, note.body, note.loading, note.with_close_button = "Map loaded", f"{label} ({time.perf_counter() - t0:.1f} s)", False, True
            note.auto_close_seconds = 3.0
    except (ValueError, OSError) as exc:
        if note is not None:
            note.remove()
        session.notify("Map not loaded", str(exc), "error")


def warnings_markdown(grid: GridMap) -> str:
    """The map's loader warnings (``meta["warnings"]``) as a notice for the Map tab ("" if none)."""
    ws = map_warnings(grid)
    if not ws:
        return ""
    return "**⚠ Map warning:** " + "  \n**⚠ Map warning:** ".join(w.replace("|", "/") for w in ws)


def _out_of_range(handles: Iterable[GuiNumberHandle | GuiSliderHandle]) -> str:
    """"" if every number handle's value is within its own min/max (and whole if it started
    whole), else what is wrong: the server's check, whatever the browser sent."""
    import math

    for hd in handles:
        v, lo, hi = hd.value, getattr(hd, "min", None), getattr(hd, "max", None)
        label = getattr(hd, "label", "value")
        if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
            return f"{label}: {v!r} is not a number"
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            return f"{label}: {v:g} is outside [{lo:g}, {hi:g}]"
    return ""


def _unexpected_upload_error(name: str, exc: Exception) -> str:
    kind = type(exc).__name__
    if "DecompressionBomb" in kind:
        return f"{name}: the image is too large to decode safely (a decompression bomb?)"
    return f"{name}: the file could not be read ({kind})"


@dataclass(frozen=True)
class MapHandles:
    """The Map tab's inputs. ``preset``/``load_preset`` are None when no preset is bundled; the
    saved-workspace inputs are None without a workspace (``--no-autosave``)."""

    warnings: GuiMarkdownHandle
    """The map's load warnings (hidden when there are none)."""
    mode: GuiDropdownHandle
    """What a click on the map does (labels of :data:`studio.session.MODES`)."""
    remove_placed: GuiButtonHandle
    clear: GuiButtonHandle
    width: GuiNumberHandle
    """New random map: width [cells]."""
    height: GuiNumberHandle
    """New random map: height [cells]."""
    density: GuiSliderHandle
    """New random map: obstacle density (fraction of cells)."""
    seed: GuiNumberHandle
    """New random map: seed."""
    resolution: GuiNumberHandle
    """New random map: resolution [m/cell]."""
    new_random: GuiButtonHandle
    tunnel_seed: GuiNumberHandle
    new_tunnel: GuiButtonHandle
    upload: GuiUploadButtonHandle
    bag_topic: GuiDropdownHandle
    """The uploaded bag's OccupancyGrid topics (visible when there are several)."""
    bag_open: GuiButtonHandle
    download_zip: GuiButtonHandle
    download_npz: GuiButtonHandle
    slam_grey: GuiCheckboxHandle
    """*Read SLAM grey as unknown*: re-reads the current ROS map file with ``unknown_value=205``."""
    preset: GuiDropdownHandle | None = None
    load_preset: GuiButtonHandle | None = None
    saved: GuiDropdownHandle | None = None
    """This browser's saved workspaces."""
    refresh_saved: GuiButtonHandle | None = None
    open_saved: GuiButtonHandle | None = None
    share: GuiButtonHandle | None = None
    share_link: GuiMarkdownHandle | None = None


def reads_slam_grey_as_unknown(grid: Any) -> bool:
    """True when ``grid`` is a ROS map read with ``unknown_value=205`` (SLAM's unknown grey)."""
    from spraypath.core.io.ros import SLAM_UNKNOWN_VALUE

    ros = grid.meta.get("ros")
    return isinstance(ros, dict) and ros.get("unknown_value") == SLAM_UNKNOWN_VALUE


def _slam_grey_switch(session: Session, gui: GuiApi) -> GuiCheckboxHandle:
    """The *Read SLAM grey as unknown* switch: re-reads the current map's ROS file (the map the
    tab opened with, a preset or an upload) with ``unknown_value=205`` or without, as one
    undoable load; it follows the map shown, and says so when the map is not from a ROS file."""
    from spraypath.core.io.ros import SLAM_UNKNOWN_VALUE

    app = getattr(session, "app", None)
    if "map_reread" not in session.extras and app is not None and session.grid is getattr(app, "initial_grid", None):
        session.extras["map_reread"] = _spec_reread(app.map_spec, getattr(app, "map_options", None))
    box = gui.add_checkbox(SLAM_GREY_SWITCH, reads_slam_grey_as_unknown(session.grid),
                           hint=f"Re-read this ROS map file with pixels of value {SLAM_UNKNOWN_VALUE} (the grey SLAM "
                                "tools write for unknown space) as unknown, whatever its free_thresh says "
                                "(the CLI's --unknown-value 205). Undoable.")

    @box.on_update
    def _(_e) -> None:
        want = bool(box.value)
        if want == reads_slam_grey_as_unknown(session.grid):
            return  # already read so (or the switch following a new map)
        reread = session.extras.get("map_reread")
        if reread is None or "ros" not in session.grid.meta:
            session.notify("SLAM grey", "only a map read from a ROS map file (.yaml + image) can be re-read; "
                           "this one is not (generated, a bag, another format, or restored from the workspace)",
                           "warning")
            box.value = reads_slam_grey_as_unknown(session.grid)  # type: ignore[misc]  # viser's value setter is apart from its getter: mypy reads it read-only
            return
        try:
            grid = reread(SLAM_UNKNOWN_VALUE if want else None)
        except (ValueError, OSError) as exc:
            session.notify("Map not re-read", str(exc), "error")
            box.value = reads_slam_grey_as_unknown(session.grid)  # type: ignore[misc]  # viser's value setter is apart from its getter: mypy reads it read-only
            return
        label = f"{grid.name or 'map'}, grey {SLAM_UNKNOWN_VALUE} {'unknown' if want else 'by thresholds'}"
        if session.load(grid, label, keep_endpoints=True, reread=reread) and want:
            n = int(grid.meta["ros"].get("unknown_cells", 0))
            session.notify("Map re-read", f"{grid.name or 'the map'}: pixels of value {SLAM_UNKNOWN_VALUE} read as "
                           f"unknown ({n:,} unknown cells); undo to go back", "info")

    def _follow(old: Any, new: Any, label: str) -> None:
        value = reads_slam_grey_as_unknown(new.grid)
        if box.value != value:
            box.value = value  # type: ignore[misc]  # viser's value setter is apart from its getter: mypy reads it read-only

    session.on("state", _follow)
    return box


def build(session: Session) -> MapHandles:
    gui = session.gui
    assert gui is not None, "panels are built for a live tab (session.gui set)"
    md = warnings_markdown(session.grid)
    warnings = gui.add_markdown(md, visible=bool(md))
    slam_grey = _slam_grey_switch(session, gui)
    if md and session.client is not None:  # the map this tab opens with: say it once, as a notice
        for text in map_warnings(session.grid):
            try:
                session.client.add_notification("Map warning", text, color="yellow", auto_close_seconds=12.0)
            except Exception:
                pass

    def _warnings_changed(old: MapState, new: MapState, label: str) -> None:
        if old.grid.meta.get("warnings") != new.grid.meta.get("warnings"):
            text = warnings_markdown(new.grid)
            warnings.content = text
            warnings.visible = bool(text)

    session.on("state", _warnings_changed)
    labels = list(MODES.values())
    key_of = {v: k for k, v in MODES.items()}

    with gui.add_folder("Edit", expand_by_default=True):
        mode_dd = gui.add_dropdown("Click does", labels, initial_value=MODES[session.mode], hint="What a click on the map does.")

        @mode_dd.on_update
        def _(_e: GuiEvent[GuiDropdownHandle[str]]) -> None:
            session.set_mode(key_of[mode_dd.value])

        def _mode_changed(mode: str) -> None:
            if MODES[mode] != mode_dd.value:
                mode_dd.value = MODES[mode]  # type: ignore[misc]  # viser's value setter is apart from its getter: mypy reads it read-only

        session.on("mode", _mode_changed)
        gui.add_markdown(GESTURES)
        brush = gui.add_slider("Brush radius [cells]", min=0, max=10, step=1, initial_value=int(session.brush_radius_cells),
                               hint="Radius of the Shift/Ctrl-drag brush, centre to centre [cells]. 0 = one cell.")

        @brush.on_update
        def _(_e) -> None:
            session.brush_radius_cells = float(brush.value)

        with gui.add_folder("Placed obstacles (DWA)", expand_by_default=False):
            rad = gui.add_number("Radius [m]", session.obstacle_radius_m, min=0.05, max=10.0, step=0.05,
                                 hint="Footprint radius of the next placed obstacle [m].")
            spd = gui.add_number("Speed [m/s]", session.obstacle_speed_mps, min=0.0, max=5.0, step=0.05,
                                 hint="Speed of the next moving obstacle [m/s]; click twice: place, then aim.")

            @rad.on_update
            def _(_e) -> None:
                if rad.value > 0:
                    session.obstacle_radius_m = float(rad.value)

            @spd.on_update
            def _(_e) -> None:
                if spd.value >= 0:
                    session.obstacle_speed_mps = float(spd.value)

            rm = gui.add_button("Remove all placed obstacles", icon=Icon.TRASH)

            @rm.on_click
            def _(_e) -> None:
                from dataclasses import replace

                if session.obstacles:
                    session.apply(replace(session.state, obstacles=()), "remove placed obstacles")

        clear = gui.add_button("Clear all walls", icon=Icon.TRASH, color="red", hint="Remove every obstacle cell (undoable).")

        @clear.on_click
        def _(_e) -> None:
            session.clear()

    with gui.add_folder("New map", expand_by_default=False):
        w = gui.add_number("Width [cells]", 200, min=2, max=4000, step=1)
        hh = gui.add_number("Height [cells]", 200, min=2, max=4000, step=1)
        dens = gui.add_slider("Obstacle density", min=0.0, max=0.6, step=0.01, initial_value=0.1,
                              hint="Fraction of obstacle cells (the paper uses 0.10 to 0.25).")
        seed = gui.add_number("Seed", 1, min=0, max=2**31 - 1, step=1)
        res = gui.add_number("Resolution [m/cell]", 1.0, min=0.01, max=10.0, step=0.01)
        rnd = gui.add_button("New random map", icon=Icon.DICE)

        @rnd.on_click
        def _(_e) -> None:
            bad = _out_of_range((w, hh, dens, seed, res))
            if bad:
                session.notify("New map refused", bad, "warning")
                return
            spec = f"random:{int(w.value)}x{int(hh.value)}:{float(dens.value):g}:{int(seed.value)}:{float(res.value):g}"
            _load_spec(session, spec, spec)

        gui.add_divider()
        tseed = gui.add_number("Tunnel seed", 7, min=0, max=2**31 - 1, step=1,
                               hint="Seed of the coal-mine roadway generator (tunnel:7 is the bundled map).")
        tun = gui.add_button("New tunnel map", icon=Icon.WALL)

        @tun.on_click
        def _(_e) -> None:
            bad = _out_of_range((tseed,))
            if bad:
                session.notify("New map refused", bad, "warning")
                return
            spec = f"tunnel:{int(tseed.value)}"
            _load_spec(session, spec, spec)

        gui.add_divider()
        from spraypath.core.io import list_presets

        presets = list_presets()
        pre: GuiDropdownHandle[str] | None = None
        load: GuiButtonHandle | None = None
        if presets:
            pre = gui.add_dropdown("Preset", presets, initial_value=presets[0])
            load = gui.add_button("Load preset")

            @load.on_click
            def _(_e) -> None:
                name = pre.value
                if name not in presets:  # the server's own list, whatever the browser sent
                    session.notify("Preset refused", "not one of the listed presets", "warning")
                    return
                _load_spec(session, f"preset:{name}", name)

    collector = UploadCollector(account=session.extras.get("upload_account"))  # its files count against the tab's disk budget
    session.extras.setdefault("cleanup", []).append(collector.close)
    with gui.add_folder("Open / save", expand_by_default=False):
        up = gui.add_upload_button("Upload map", icon=Icon.UPLOAD,
                                   hint="MovingAI .map; ROS .yaml then its .pgm (or both in a .zip); .png/.pgm image; .npz; "
                                        "ROS 2 bag (.mcap, .db3, or its folder in a .zip); 3-D scan (.ply, .obj, .stl, .glb, .xyz)")
        gui.add_markdown("A ROS map is two files: upload the `.yaml`, then its image (or a `.zip` of both). "
                         "A ROS 2 bag is read from its `nav_msgs/OccupancyGrid` topic (latest message).")
        bag_topic = gui.add_dropdown("Bag map topic", ("(none)",), visible=False,
                                     hint="The uploaded bag has several OccupancyGrid topics: pick one.")
        bag_open = gui.add_button("Open topic", icon=Icon.FOLDER_OPEN, visible=False)

        def _loaded(grid, label: str) -> None:
            from ..scanfiles import register

            if collector.last_scan is not None and collector.last_scan.grid is grid:  # a 3-D scan: the Scan tab draws it
                register(session, collector.last_scan)
            session.load(grid, label, reread=collector.last_reread)
            session.notify("Map uploaded", f"{label}: {grid.width} x {grid.height} cells, {grid.resolution:g} m/cell", "info")

        @up.on_upload
        def _(_e) -> None:
            f = up.value
            try:
                grid, msg = collector.add(f.name, f.content)
            except (ValueError, OSError) as exc:
                bag_topic.visible = bag_open.visible = False
                session.notify("Upload rejected; map unchanged", str(exc), "error")
                return
            except Exception as exc:  # e.g. PIL's DecompressionBombError: the tab must hear of it too
                import traceback

                traceback.print_exc()
                bag_topic.visible = bag_open.visible = False
                session.notify("Upload rejected; map unchanged", _unexpected_upload_error(f.name, exc), "error")
                return
            bag_topic.visible = bag_open.visible = bool(collector.bag_topics)
            if grid is None:
                if collector.bag_topics:
                    bag_topic.options = tuple(collector.bag_topics)
                    bag_topic.value = "/map" if "/map" in collector.bag_topics else collector.bag_topics[0]  # type: ignore[misc]  # viser's value setter is apart from its getter: mypy reads it read-only
                    session.notify("Upload: pick a map topic", msg, "info")
                else:
                    session.notify("Upload: one more file", msg, "info")
                return
            _loaded(grid, f.name)

        @bag_open.on_click
        def _(_e) -> None:
            try:
                grid = collector.open_bag_topic(str(bag_topic.value))  # checked against the bag's own topics
            except (ValueError, OSError) as exc:
                session.notify("Map not loaded", str(exc), "error")
                return
            _loaded(grid, f"bag topic {bag_topic.value}")

        dz = gui.add_button("Download YAML + PGM (.zip)", icon=Icon.DOWNLOAD)
        dn = gui.add_button("Download native (.npz)", icon=Icon.DOWNLOAD)

        def _send(fn) -> None:
            st = session.state
            name, data = fn(st.grid, start=st.start, goal=st.goal, stem=safe_stem(st.grid.name, "spraypath-map"))
            if session.client is not None:
                session.client.send_file_download(name, data, save_immediately=True)

        dz.on_click(lambda _e: _send(map_zip_bytes))
        dn.on_click(lambda _e: _send(map_npz_bytes))

    pick: GuiDropdownHandle[str] | None = None
    refresh: GuiButtonHandle | None = None
    open_b: GuiButtonHandle | None = None
    share_b: GuiButtonHandle | None = None
    share_md: GuiMarkdownHandle | None = None
    workspace = session.workspace
    if workspace is not None:
        with gui.add_folder("Saved workspaces", expand_by_default=False):
            gui.add_markdown(f"Autosaved on the server (this tab: `{session.id}`). Only this browser's "
                             "workspaces are listed; share one with a link.")

            def _owned() -> dict[str, str]:
                out = {}
                for sid, ts in workspace.sessions(session.owner)[:30]:
                    out[f"{sid}  {time.strftime('%Y-%m-%d %H:%M', time.localtime(ts))}"] = sid
                return out

            owned = {"map": _owned()}
            pick = gui.add_dropdown("Saved", list(owned["map"]) or ["(none)"])
            refresh = gui.add_button("Refresh list")
            open_b = gui.add_button("Open in this tab")
            share_b = gui.add_button("Share this workspace", icon=Icon.SHARE,
                                     hint="Make a secret link that opens a copy of this workspace in another browser.")
            share_md = gui.add_markdown("", visible=False)

            @refresh.on_click
            def _(_e) -> None:
                owned["map"] = _owned()
                pick.options = list(owned["map"]) or ["(none)"]

            @open_b.on_click
            def _(_e) -> None:
                sid = owned["map"].get(pick.value, "")
                # checked again on the server: listed for this browser, and still owned by it
                if not sid or sid not in dict(workspace.sessions(session.owner)):
                    session.notify("Nothing opened", "pick one of this browser's saved workspaces", "warning")
                    return
                from ..workspace import BadWorkspace

                try:
                    saved = workspace.load(sid)
                except BadWorkspace as exc:
                    session.notify("Nothing opened", f"that workspace cannot be read: {exc}", "warning")
                    return
                if saved is None:
                    session.notify("Nothing opened", "that workspace is gone", "warning")
                    return
                session.apply(saved.state, f"open workspace {sid}")

            @share_b.on_click
            def _(_e) -> None:
                app = session.app
                if app is None:
                    return
                link = app.share_link(session)
                share_md.content = f"Share link (anyone with it gets a copy of this workspace):\n\n`{link}`"
                share_md.visible = True
    return MapHandles(
        warnings=warnings, mode=mode_dd, remove_placed=rm, clear=clear, width=w, height=hh, density=dens, seed=seed,
        resolution=res, new_random=rnd, tunnel_seed=tseed, new_tunnel=tun, upload=up, bag_topic=bag_topic,
        bag_open=bag_open, download_zip=dz, download_npz=dn, slam_grey=slam_grey, preset=pre, load_preset=load, saved=pick,
        refresh_saved=refresh, open_saved=open_b, share=share_b, share_link=share_md,
    )
