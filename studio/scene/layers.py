"""The drawing layer: one :class:`SceneLayer` draws one session into one viser scene.

The scene is the map frame, metres, +z up (``docs/conventions.md``). Node names::

    /sp/floor                 the floor (a quad at z = 0; takes the paint/erase drags)
    /sp/gridlines             cell grid lines
    /sp/walls/c{cx}_{cy}      obstacle chunk: batched unit boxes, one per merged rectangle
    /sp/walls_flat/c{cx}_{cy} the same chunk drawn flat (a floor texture; big maps, far away)
    /sp/roof                  semi-transparent roadway vault(s)
    /sp/start, /sp/goal       markers;  /sp/robot   the shotcrete robot (a frame with its parts)
    /sp/placed/{i}            placed moving / unknown static obstacles
    /sp/unknown               unknown (unmapped) space: a flat dim floor texture, never walls
    /sp/plan/{raw,raw_nodes,repaired,smoothed,unsafe_nodes,unsafe_segments}
    /sp/plan/footprint        the robot's swept footprint (a floor texture: a ribbon of its width,
                              drawn after the plan by :class:`footprint.FootprintPainter`)
    /sp/overlay/{connectivity,entropy,clearance,open_closed}   floor textures

The scene is drawn in the grid frame (the map frame when the map's origin has no yaw); only
``grid.occupancy`` becomes walls, ``grid.unknown`` is the flat unknown layer, and the camera frames
the mapped (known) region, so a SLAM map that is mostly unknown shows its roadways.

A grid edit re-sends only the chunks whose cells changed (a 32 x 32 chunk is a few hundred
bytes to about 22 KB in the worst, checkerboard case), shadows are off everywhere, and a wall
height change only rescales the chunk nodes. The layer listens to the session's ``state``,
``plan`` and ``view`` events; extensions draw their own nodes under ``/sp/ext/<name>`` with
:attr:`SceneLayer.scene` and may call :meth:`SceneLayer.draw_plan` with another outcome.
"""

from __future__ import annotations

import math
import threading
from typing import Any, Callable

import numpy as np

from spraypath.core.grid import GridMap

from . import overlays as ov
from .camera import auto_wall_height_m, marker_size_m
from .footprint import FootprintPainter, add_index_image, footprint_poses_rgba, footprint_rgba
from .lod import BLOCKS, FLAT, CameraView, LodParams, choose_blocks, chunk_costs, chunk_rgba
from .meshing import (arch_mesh, chunk_size_for, cone_mesh, cylinder_mesh, greedy_boxes, polyline_segments, robot_parts,
                      unit_box, visible_robot_radius_m, yaw_quat)
from ..session import MapState, Session

__all__ = ["setup_lighting", "SceneLayer", "footprint_rgba", "footprint_poses_rgba", "unknown_rgba", "ROOT"]

ROOT = "/sp"
_IDENTITY = (1.0, 0.0, 0.0, 0.0)
WALL_RGB = np.array([96, 84, 72], dtype=np.float64)
FLOOR_RGB = ov.FLOOR_RGB
ROOF_RGB = (196, 192, 182)
UNKNOWN_RGBA = ov.UNKNOWN_RGBA
FOOTPRINT_RGB = ov.FOOTPRINT_RGB
FOOTPRINT_UNSAFE_RGB = ov.FOOTPRINT_UNSAFE_RGB


def unknown_rgba(grid: GridMap) -> np.ndarray:
    """``[H, W, 4]`` uint8: :data:`UNKNOWN_RGBA` on unknown cells, transparent elsewhere."""
    img = np.zeros((grid.height, grid.width, 4), np.uint8)
    img[grid.unknown] = UNKNOWN_RGBA
    return img


def setup_lighting(scene: Any) -> None:
    """Lights for a mine: no environment map, a warm hemisphere, a key light from the south-west
    and a weak fill from the north-east, no shadows (cheap and readable)."""
    try:
        scene.configure_environment_map(hdri=None)
    except Exception:
        pass
    scene.configure_default_lights(enabled=False, cast_shadow=False)
    scene.add_light_hemisphere(f"{ROOT}_lights/hemi", sky_color=(226, 230, 238), ground_color=(70, 62, 54), intensity=1.1)
    scene.add_light_directional(f"{ROOT}_lights/key", color=(255, 244, 228), intensity=1.9, position=(-40.0, -70.0, 100.0))
    scene.add_light_directional(f"{ROOT}_lights/fill", color=(200, 214, 255), intensity=0.5, position=(60.0, 50.0, 40.0))


class SceneLayer:
    """Draws ``session`` into ``scene`` (a viser ``SceneApi``) and keeps it in step.

    ``on_node(handle, kind)`` is called for every node that accepts editing gestures as it is
    (re)created: ``kind`` is ``"floor"`` or ``"walls"``; the app attaches its drag callbacks there.
    """

    def __init__(self, scene: Any, session: Session, *, on_node: Callable[[Any, str], None] | None = None, subscribe: bool = True) -> None:
        self.scene = scene
        self.session = session
        self.on_node = on_node
        self.lock = threading.RLock()
        self._grid: GridMap | None = None
        self._chunk = 32
        self._chunks: dict[tuple[int, int], Any] = {}
        self._flat: dict[tuple[int, int], Any] = {}
        """Chunks drawn flat (:mod:`studio.scene.lod`), by key; a key is in one of the two dicts."""
        self.lod_params = LodParams()
        self._costs: np.ndarray | None = None
        self._edited: list[tuple[int, int]] = []
        self._view: CameraView | None = None
        self._nodes: dict[str, Any] = {}
        self._plan_nodes: dict[str, Any] = {}
        self._overlay_nodes: dict[str, Any] = {}
        self._overlay_key: dict[str, Any] = {}
        self._box_v, self._box_f = unit_box()
        self._robot_parts: dict[tuple, list] = {}
        self._robot_key: tuple | None = None
        self.outcome: Any = None
        self._plan_gen = 0
        """Plans drawn so far: a footprint texture is drawn only for the newest."""
        self._painter = FootprintPainter(self._paint_footprint, lambda: self._plan_gen,
                                         name=f"footprint-{getattr(session, 'id', '?')}")
        self.closed = False
        self._unsubs: list[Callable[[], None]] = []
        if subscribe:
            self._unsubs += [
                session.on("state", self._on_state),
                session.on("plan", self._on_plan),
                session.on("view", self._on_view),
                session.on("robot", self._on_robot),
            ]

    def close(self) -> None:
        self.closed = True
        self._painter.stop()
        for off in self._unsubs:
            off()
        self._unsubs.clear()

    # ------------------------------------------------------------------ helpers
    @property
    def wall_height_m(self) -> float:
        g = self.session.grid
        h = float(self.session.view.wall_height_m)
        return h if h > 0 else auto_wall_height_m(g)

    @property
    def roof_visible(self) -> bool:
        """``view.roof``; None (the default) means: on for a generated roadway map only."""
        v = self.session.view.roof
        if v is None:
            return isinstance(self.session.grid.meta.get("tunnel"), dict)
        return bool(v)

    def _put(self, key: str, handle: Any) -> Any:
        self._nodes[key] = handle
        return handle

    def _drop(self, store: dict, key: str | tuple[int, int]) -> None:
        h = store.pop(key, None)
        if h is not None:
            try:
                h.remove()
            except Exception:
                pass

    # ------------------------------------------------------------------ whole scene
    def draw_all(self) -> None:
        """(Re)draw everything for the session's current state and plan."""
        with self.lock:
            st = self.session.state
            self._draw_base(st.grid)
            self._draw_all_chunks(st.grid)
            self._draw_unknown(st.grid)
            self.draw_markers(st)
            self.draw_plan(self.session.plan)

    def _draw_base(self, grid: GridMap) -> None:
        sc = self.scene
        self._grid = grid
        self._chunk = chunk_size_for(grid.shape)
        for key in ("floor", "gridlines", "roof"):
            self._drop(self._nodes, key)
        for k in list(self._chunks):
            self._drop(self._chunks, k)
        for k in list(self._flat):
            self._drop(self._flat, k)
        self._costs = chunk_costs(grid.occupancy, self._chunk)
        self._edited = []
        wm, hm = grid.size_m
        ox, oy = grid.origin
        v = np.array([[ox, oy, 0], [ox + wm, oy, 0], [ox + wm, oy + hm, 0], [ox, oy + hm, 0]], np.float32)
        f = np.array([[0, 1, 2], [0, 2, 3]], np.uint32)
        floor = sc.add_mesh_simple(
            f"{ROOT}/floor", v, f, color=FLOOR_RGB, flat_shading=True, side="double",
            cast_shadow=False, receive_shadow=False,
        )
        self._put("floor", floor)
        if self.on_node is not None:
            self.on_node(floor, "floor")
        view = self.session.view
        centre = (ox + wm / 2, oy + hm / 2, 0.002 * max(grid.resolution, 0.01))
        section = grid.resolution * (10 if max(grid.shape) <= 400 else 50)
        self._put(
            "gridlines",
            sc.add_grid(
                f"{ROOT}/gridlines", width=wm, height=hm, plane="xy", cell_size=grid.resolution,
                section_size=section, cell_color=(86, 84, 80), section_color=(104, 101, 96),
                cell_thickness=0.7, section_thickness=1.0, fade_distance=max(60.0, 3 * max(wm, hm)),
                shadow_opacity=0.0, position=centre, visible=view.grid_lines and max(grid.shape) <= 1200,
            ),
        )
        self._draw_roof(grid)

    def _draw_roof(self, grid: GridMap) -> None:
        self._drop(self._nodes, "roof")
        self._drop(self._nodes, "roof_ribs")
        if not self.roof_visible:  # drawn when first shown: most maps never show it
            return
        h = self.wall_height_m
        wm, hm = grid.size_m
        ox, oy = grid.origin
        vaults: list[tuple[float | None, float]] = []  # (centre y [m], span [m]) of each roadway's vault
        tun = grid.meta.get("tunnel") if isinstance(grid.meta.get("tunnel"), dict) else None
        gen = (grid.meta.get("generator") or {}).get("params", {}) if isinstance(grid.meta.get("generator"), dict) else {}
        if tun and "main_centre_y_m" in tun:
            meander = float(gen.get("meander_m", 0.0))
            vaults.append((float(tun["main_centre_y_m"]), float(gen.get("roadway_width_max_m", 5.0)) + 2 * meander))
            if gen.get("return_roadway") and "return_centre_y_m" in gen:
                vaults.append((float(gen["return_centre_y_m"]), float(gen.get("return_width_max_m", 5.0)) + 2 * meander))
        if not vaults:  # one vault over the whole map along its long side (its span from the map's size)
            vaults.append((None, 0.0))
        verts, faces = [], []
        ribs = []
        n = 0
        for cy, span in vaults:
            if cy is None:
                along_x = wm >= hm
                length, span = (wm, hm) if along_x else (hm, wm)
                v, f = arch_mesh(length, span, 0.35 * span, h)
                if not along_x:
                    v = v[:, [1, 0, 2]].copy()
                    f = f[:, ::-1].copy()
                v = v + np.array([ox + wm / 2, oy + hm / 2, 0.0], np.float32)
            else:
                v, f = arch_mesh(wm, span, min(0.35 * span, 2.0), h)
                v = v + np.array([ox + wm / 2, oy + cy, 0.0], np.float32)
            verts.append(v)
            faces.append(f + n)
            n += len(v)
            ribs.append(_arch_ribs(v))
        self._drop(self._nodes, "roof_ribs")
        rib_segs = np.concatenate(ribs) if ribs else np.zeros((0, 2, 3), np.float32)
        if len(rib_segs):
            self._put("roof_ribs", self.scene.add_line_segments(
                f"{ROOT}/roof_ribs", rib_segs, (112, 108, 102), thickness=1.0, thickness_units="screen",
                visible=self.roof_visible))
        self._put(
            "roof",
            self.scene.add_mesh_simple(
                f"{ROOT}/roof", np.concatenate(verts), np.concatenate(faces), color=ROOF_RGB, opacity=0.10,
                side="double", flat_shading=False, cast_shadow=False, receive_shadow=False,
                visible=self.roof_visible,
            ),
        )

    # ------------------------------------------------------------------ unknown space
    def _draw_unknown(self, grid: GridMap) -> None:
        """Unknown cells as one flat dim texture just above the floor (below the overlays), never
        as walls; nothing when the map has no unknown cell."""
        self._drop(self._nodes, "unknown")
        if not grid.has_unknown:
            return
        wm, hm = grid.size_m
        z = 0.002 * max(1.0, grid.resolution * 10)
        self._put("unknown", self.scene.add_image(
            f"{ROOT}/unknown", ov.to_texture(unknown_rgba(grid)), render_width=wm, render_height=hm, format="png",
            position=(grid.origin[0] + wm / 2, grid.origin[1] + hm / 2, z), cast_shadow=False, receive_shadow=False,
            visible=bool(self.session.view.unknown)))

    @property
    def unknown_layer(self) -> Any:
        """The unknown-space node (None when the map has no unknown cell)."""
        return self._nodes.get("unknown")

    # ------------------------------------------------------------------ walls
    def _draw_all_chunks(self, grid: GridMap) -> None:
        blocks = self._choose_blocks(grid)
        assert self._costs is not None  # _choose_blocks computed them
        ys, xs = np.nonzero(self._costs)
        for cx, cy in sorted(zip(xs.tolist(), ys.tolist())):
            self._draw_chunk_as(grid, cx, cy, BLOCKS if (cx, cy) in blocks else FLAT)

    def _choose_blocks(self, grid: GridMap) -> frozenset[tuple[int, int]]:
        if self._costs is None:
            self._costs = chunk_costs(grid.occupancy, self._chunk)
        return choose_blocks(self._costs, self._chunk, resolution_m=grid.resolution, origin_m=grid.origin,
                             view=self._view, edited=self._edited, params=self.lod_params)

    def _draw_chunk_as(self, grid: GridMap, cx: int, cy: int, rep: str) -> None:
        if rep == BLOCKS:
            self._drop(self._flat, (cx, cy))
            self._draw_chunk(grid, cx, cy)
        else:
            self._drop(self._chunks, (cx, cy))
            self._draw_flat_chunk(grid, cx, cy)

    def _draw_flat_chunk(self, grid: GridMap, cx: int, cy: int) -> None:
        """The chunk as one floor texture (:func:`studio.scene.lod.chunk_rgba`), just above the floor."""
        cs = self._chunk
        y0, x0 = cy * cs, cx * cs
        sub = grid.occupancy[y0 : y0 + cs, x0 : x0 + cs]
        if not sub.any():
            self._drop(self._flat, (cx, cy))
            return
        res = grid.resolution
        h, w = sub.shape
        z = 0.003 * max(1.0, res * 10)
        self._flat[(cx, cy)] = self.scene.add_image(
            f"{ROOT}/walls_flat/c{cx}_{cy}", chunk_rgba(sub), render_width=w * res, render_height=h * res,
            format="png", position=(grid.origin[0] + (x0 + w / 2) * res, grid.origin[1] + (y0 + h / 2) * res, z),
            cast_shadow=False, receive_shadow=False, visible=self.session.view.walls)

    def chunk_representation(self, key: tuple[int, int]) -> str | None:
        """``"blocks"``, ``"flat"`` or None (no obstacle in chunk ``key``)."""
        return BLOCKS if key in self._chunks else FLAT if key in self._flat else None

    def set_camera(self, view: CameraView | None) -> int:
        """The camera moved: chunks it came close to become blocks, those it left become flat
        (:func:`studio.scene.lod.choose_blocks`). Returns the number of chunks re-sent."""
        with self.lock:
            self._view = view
            grid = self._grid
            if grid is None or self._costs is None:
                return 0
            want = self._choose_blocks(grid)
            n = 0
            for key in [k for k in self._flat if k in want]:
                self._draw_chunk_as(grid, key[0], key[1], BLOCKS)
                n += 1
            for key in [k for k in self._chunks if k not in want]:
                self._draw_chunk_as(grid, key[0], key[1], FLAT)
                n += 1
            return n

    def _draw_chunk(self, grid: GridMap, cx: int, cy: int) -> None:
        cs = self._chunk
        name = f"{ROOT}/walls/c{cx}_{cy}"
        y0, x0 = cy * cs, cx * cs
        sub = grid.occupancy[y0 : y0 + cs, x0 : x0 + cs]
        boxes = greedy_boxes(sub)
        if len(boxes) == 0:
            self._drop(self._chunks, (cx, cy))
            return
        res = grid.resolution
        bx = (x0 + boxes[:, 0] + boxes[:, 2] / 2.0) * res + grid.origin[0]
        by = (y0 + boxes[:, 1] + boxes[:, 3] / 2.0) * res + grid.origin[1]
        pos = np.column_stack([bx, by, np.zeros(len(boxes))]).astype(np.float32)
        scl = np.column_stack([boxes[:, 2] * res, boxes[:, 3] * res, np.ones(len(boxes))]).astype(np.float32)
        # Deterministic per-box shade so merged rock faces do not look like one plastic slab.
        hsh = ((x0 + boxes[:, 0]) * 73856093 ^ (y0 + boxes[:, 1]) * 19349663) % 1000 / 1000.0
        col = np.clip(WALL_RGB[None, :] * (0.9 + 0.16 * hsh[:, None]), 0, 255).astype(np.uint8)
        wxyz = np.tile(np.array(_IDENTITY, np.float32), (len(boxes), 1))
        h = self.scene.add_batched_meshes_simple(
            name, self._box_v, self._box_f, batched_wxyzs=wxyz, batched_positions=pos, batched_scales=scl,
            batched_colors=col, lod="off", flat_shading=True, cast_shadow=False, receive_shadow=False,
            scale=(1.0, 1.0, self.wall_height_m), visible=self.session.view.walls,
        )
        self._chunks[(cx, cy)] = h
        if self.on_node is not None:
            self.on_node(h, "walls")

    def update_grid(self, old: GridMap, new: GridMap) -> int:
        """Redraw what changed from ``old`` to ``new``; returns the number of chunks re-sent
        (-1 when the geometry changed and everything was redrawn)."""
        with self.lock:
            if self._grid is None or old.shape != new.shape or old.resolution != new.resolution or old.origin != new.origin:
                self._draw_base(new)
                self._draw_all_chunks(new)
                self._draw_unknown(new)
                self._overlay_key.clear()
                return -1
            self._grid = new
            if old.unknown is not new.unknown and not np.array_equal(old.unknown_mask, new.unknown_mask):
                self._draw_unknown(new)
            if old.occupancy is new.occupancy:
                return 0
            diff = old.occupancy != new.occupancy
            ys, xs = np.nonzero(diff)
            cs = self._chunk
            keys = sorted(set(zip((xs // cs).tolist(), (ys // cs).tolist())))
            # only the edited chunks are re-sent: they become blocks (the newest first, see
            # studio.scene.lod), every other chunk keeps what it is until the camera moves
            self._costs = chunk_costs(new.occupancy, cs) if self._costs is None else self._costs
            for cx, cy in keys:
                self._costs[cy, cx] = int(new.occupancy[cy * cs : (cy + 1) * cs, cx * cs : (cx + 1) * cs].sum())
                if (cx, cy) in self._edited:
                    self._edited.remove((cx, cy))
                self._edited.insert(0, (cx, cy))
            del self._edited[self.lod_params.keep_edited :]
            want = self._choose_blocks(new)
            for cx, cy in keys:
                self._draw_chunk_as(new, cx, cy, BLOCKS if (cx, cy) in want else FLAT)
            if keys:
                for k in ("entropy", "clearance"):
                    if self._overlay_key.get(k) is not None:
                        self._overlay_key[k] = None
                self._refresh_overlays()
            return len(keys)

    # ------------------------------------------------------------------ markers, robot, placed obstacles
    def draw_markers(self, st: MapState) -> None:
        with self.lock:
            g = st.grid
            s = marker_size_m(g)
            for key, cell in (("start", st.start), ("goal", st.goal)):
                self._drop(self._nodes, key)
                self._drop(self._nodes, key + "_label")
                if cell is None:
                    continue
                x, y = g.cell_to_grid_m(cell)
                col = ov.PATH_COLOURS[key]
                v, f = _marker_mesh(s, flag=(key == "goal"))
                h = self._put(key, self.scene.add_mesh_simple(f"{ROOT}/{key}", v, f, color=col, flat_shading=True,
                                                              position=(x, y, 0.0), cast_shadow=False, receive_shadow=False))
                if self.on_node is not None:
                    self.on_node(h, key)  # draggable: studio.live
                self._put(key + "_label", self.scene.add_label(
                    f"{ROOT}/{key}_label", "Start" if key == "start" else "Goal", position=(x, y, 3.4 * s),
                    anchor="bottom-center", font_screen_scale=0.9))
            self._draw_robot(st)
            self._draw_placed(st)

    def move_marker(self, key: str, cell: tuple[int, int]) -> None:
        """Move the ``"start"``/``"goal"`` marker (its label, and the robot for the start) to
        ``cell`` without re-creating it (a live drag: the node being dragged must survive)."""
        with self.lock:
            g = self.session.grid
            x, y = (float(v) for v in g.cell_to_grid_m(cell))
            h = self._nodes.get(key)
            if h is not None:
                h.position = (x, y, 0.0)
            lab = self._nodes.get(key + "_label")
            if lab is not None:
                lab.position = (x, y, 3.4 * marker_size_m(g))
            if key == "start" and "robot" in self._nodes:
                self._nodes["robot"].position = (x, y, 0.0)

    def move_placed(self, i: int, xy: tuple[float, float]) -> None:
        """Move placed obstacle ``i``'s body to ``xy`` [m] during a drag (its arrow and label
        follow when the move is committed and the obstacles are redrawn)."""
        with self.lock:
            h = self._nodes.get(f"placed/{i}")
            if h is not None:
                h.position = (float(xy[0]), float(xy[1]), 0.0)

    def marker_position(self, key: str) -> tuple[float, float] | None:
        """Where the ``"start"``/``"goal"`` marker is drawn [m] (None without it)."""
        h = self._nodes.get(key)
        return None if h is None or h.position is None else (float(h.position[0]), float(h.position[1]))

    def _robot_yaw(self, st: MapState) -> float:
        out = self.outcome
        g = st.grid
        if st.start is None:
            return 0.0
        p0 = g.cell_to_grid_m(st.start)
        poses = getattr(out, "footprint_poses_m", None) if out is not None else None
        if poses is not None and len(poses) and getattr(out, "start", None) == st.start:
            return float(poses[0][2])  # a rectangle's plan: its own heading at the start
        if out is not None and getattr(out, "start", None) == st.start:
            path = out.smoothed_m if getattr(out, "smoothed_m", None) is not None and len(out.smoothed_m) > 1 else out.raw_path_m
            if path is not None and len(path) > 1:
                d = np.asarray(path[min(3, len(path) - 1)]) - p0
                if np.hypot(*d) > 0:
                    return float(math.atan2(d[1], d[0]))
        if st.goal is not None:
            d = g.cell_to_grid_m(st.goal) - p0
            return float(math.atan2(d[1], d[0]))
        return 0.0

    def robot_radius_m(self, grid: GridMap) -> float:
        """Radius [m] of the robot model: the session's robot (the Plan tab's Robot section),
        at least 0.45 cell so it stays visible on a coarse map."""
        return visible_robot_radius_m(self.session.robot.radius_m, grid.resolution)

    def robot_model_key(self, grid: GridMap) -> tuple[float, float | None, float | None, float]:
        """``(radius_m, length_m, width_m, offset_m)`` of the robot model drawn: the session's robot
        (a rectangle as it is; a disc at least 0.45 cell, :meth:`robot_radius_m`)."""
        rb = self.session.robot
        if rb.length_m is not None and rb.width_m is not None:
            return (round(float(rb.radius_m), 4), float(rb.length_m), float(rb.width_m), float(rb.offset_m))
        return (round(self.robot_radius_m(grid), 4), None, None, 0.0)

    def _draw_robot(self, st: MapState) -> None:
        if st.start is None:
            self._drop(self._nodes, "robot")
            return
        x, y = st.grid.cell_to_grid_m(st.start)
        yaw = self._robot_yaw(st)
        key = self.robot_model_key(st.grid)
        frame = self._nodes.get("robot")
        if frame is None or self._robot_key != key:
            self._drop(self._nodes, "robot")
            frame = self.scene.add_frame(f"{ROOT}/robot", show_axes=False, position=(x, y, 0.0), wxyz=yaw_quat(yaw),
                                         visible=self.session.view.robot)
            parts = self._robot_parts.get(key)
            if parts is None:
                if len(self._robot_parts) > 8:
                    self._robot_parts.clear()
                r, length, width, offset = key
                parts = self._robot_parts[key] = robot_parts(r, length_m=length, width_m=width, offset_m=offset)
            for name, v, f, col in parts:
                h = self.scene.add_mesh_simple(f"{ROOT}/robot/{name}", v, f, color=col, flat_shading=True,
                                               cast_shadow=False, receive_shadow=False)
                if self.on_node is not None:
                    self.on_node(h, "start")  # the robot stands on the start: dragging it drags the start
            self._robot_key = key
            self._put("robot", frame)
        else:
            frame.position = (x, y, 0.0)
            frame.wxyz = yaw_quat(yaw)

    def _draw_placed(self, st: MapState) -> None:
        for k in [k for k in self._nodes if k.startswith("placed/")]:
            self._drop(self._nodes, k)
        s = marker_size_m(st.grid)
        for i, o in enumerate(st.obstacles):
            col = ov.PATH_COLOURS[o.kind]
            height = min(1.8, 3.0 * s) if o.kind == "moving" else min(1.2, 2.0 * s)
            v, f = cylinder_mesh(o.radius_m, height, sections=24 if o.kind == "moving" else 6)
            h = self._put(f"placed/{i}", self.scene.add_mesh_simple(
                f"{ROOT}/placed/{i}", v, f, color=col, opacity=0.92 if o.kind == "moving" else 0.75,
                flat_shading=True, position=(o.x_m, o.y_m, 0.0), cast_shadow=False, receive_shadow=False))
            if self.on_node is not None:
                self.on_node(h, f"placed/{i}")  # draggable: studio.live
            if o.kind == "moving":
                L = max(o.radius_m * 1.5, o.speed_mps * 2.0)  # arrow: 2 s of travel
                d = np.array([math.cos(o.heading_rad), math.sin(o.heading_rad)])
                a = np.array([o.x_m, o.y_m]) + d * o.radius_m
                b = a + d * L
                z = height * 0.5
                self._put(f"placed/{i}/arrow", self.scene.add_line_segments(
                    f"{ROOT}/placed/{i}_arrow", np.array([[[*a, z], [*b, z]]], np.float32), col,
                    thickness=4.0, thickness_units="screen"))
                cv, cf = cone_mesh(0.35 * o.radius_m + 0.05, 0.8 * o.radius_m + 0.1)
                # cone along +z -> along heading: rotate +z to +x (about y by +90 deg) then yaw
                rot = _quat_mul(yaw_quat(o.heading_rad), (math.cos(math.pi / 4), 0.0, math.sin(math.pi / 4), 0.0))
                self._put(f"placed/{i}/tip", self.scene.add_mesh_simple(
                    f"{ROOT}/placed/{i}_tip", cv, cf, color=col, position=(*b, z), wxyz=rot, flat_shading=True,
                    cast_shadow=False, receive_shadow=False))
            else:
                self._put(f"placed/{i}/label", self.scene.add_label(
                    f"{ROOT}/placed/{i}_label", "?", position=(o.x_m, o.y_m, height * 1.1), anchor="bottom-center"))

    # ------------------------------------------------------------------ plan
    def draw_plan(self, outcome: Any, *, footprint: bool = True) -> None:
        """Draw a :class:`studio.plan_service.PlanOutcome` (None clears the plan layers). The
        swept-footprint texture follows on the layer's painter thread (:class:`FootprintPainter`:
        its raster and PNG cost more than the plan's lines), and only if no newer plan was drawn
        meanwhile; without ``footprint`` it is left out (a live drag)."""
        with self.lock:
            self.outcome = outcome
            self._plan_gen += 1
            for k in list(self._plan_nodes):
                self._drop(self._plan_nodes, k)
            self._overlay_key.pop("connectivity", None)
            self._overlay_key.pop("open_closed", None)
            if outcome is None:
                self._refresh_overlays()
                return
            g = outcome.grid
            view = self.session.view
            z0 = max(0.02, 0.08 * g.resolution)
            sc = self.scene
            raw = outcome.raw_path_m
            if raw is not None and len(raw) >= 2:
                self._plan_nodes["raw"] = sc.add_line_segments(
                    f"{ROOT}/plan/raw", polyline_segments(raw, z0, placeholder=False), ov.PATH_COLOURS["raw"], thickness=4.0,
                    thickness_units="screen", visible=view.path_raw)
            reps = [r for r in outcome.repaired_segments_m if len(r) >= 2]
            if reps:
                segs = np.concatenate([polyline_segments(r, z0 * 1.6, placeholder=False) for r in reps])
                self._plan_nodes["repaired"] = sc.add_line_segments(
                    f"{ROOT}/plan/repaired", segs, ov.PATH_COLOURS["repaired"], thickness=5.0, thickness_units="screen",
                    visible=view.path_repaired)
            sm = outcome.smoothed_m
            if sm is not None and len(sm) >= 2:
                self._plan_nodes["smoothed"] = sc.add_line_segments(
                    f"{ROOT}/plan/smoothed", polyline_segments(sm, z0 * 2.0, placeholder=False), ov.PATH_COLOURS["smoothed"], thickness=5.0,
                    thickness_units="screen", visible=view.path_smoothed)
            useg = [u for u in outcome.unsafe_segments_m if len(u) >= 2]
            if useg:
                segs = np.concatenate([polyline_segments(u, z0 * 0.8, placeholder=False) for u in useg])
                self._plan_nodes["unsafe_segments"] = sc.add_line_segments(
                    f"{ROOT}/plan/unsafe_segments", segs, ov.PATH_COLOURS["unsafe"], thickness=9.0, thickness_units="screen",
                    visible=view.unsafe)
            if footprint:  # the texture comes after the plan, off its path (:class:`FootprintPainter`)
                self._painter.submit(self._plan_gen, outcome)
            un = outcome.unsafe_nodes_m
            if un is not None and len(un):
                pts = np.column_stack([un, np.full(len(un), z0 * 2.4)]).astype(np.float32)
                self._plan_nodes["unsafe_nodes"] = sc.add_point_cloud(
                    f"{ROOT}/plan/unsafe_nodes", pts, np.array(ov.PATH_COLOURS["unsafe"], np.uint8),
                    point_size=0.38 * g.resolution, point_shape="circle", point_shading="flat", visible=view.unsafe)
            self._refresh_overlays()
            st = self.session.state
            if st.start is not None and "robot" in self._nodes:
                self._nodes["robot"].wxyz = yaw_quat(self._robot_yaw(st))

    def _paint_footprint(self, gen: int, index: np.ndarray, box: tuple[float, float, float, float], png: bytes) -> None:
        """The painter's texture for plan number ``gen``: drawn only if that plan is still the one
        shown (checked under the lock that :meth:`draw_plan` holds, so a newer plan's drawing
        either comes first and this is dropped, or comes after and removes it)."""
        with self.lock:
            if self.closed or gen != self._plan_gen or self.outcome is None:
                self._painter.dropped += 1
                return
            z = 0.6 * max(0.02, 0.08 * self.outcome.grid.resolution)
            self._drop(self._plan_nodes, "footprint")
            self._plan_nodes["footprint"] = add_index_image(self.scene, f"{ROOT}/plan/footprint", index, box, z=z,
                                                            visible=bool(self.session.view.footprint), png=png)

    def wait_footprint(self, timeout: float = 30.0) -> bool:
        """Block until the newest plan's footprint texture is drawn or dropped (tests, benchmarks)."""
        return self._painter.wait_idle(timeout)

    # ------------------------------------------------------------------ overlays
    _OVERLAYS = ("connectivity", "entropy", "clearance", "open_closed")

    def _overlay_image(self, key: str) -> np.ndarray | None:
        g = self.session.grid
        out = self.outcome
        if key == "entropy":
            return ov.entropy_rgba(g)
        if key == "clearance":
            return ov.clearance_rgba(g)
        if out is None or out.result is None or out.grid.shape != g.shape:
            return None
        tr = out.result.trace
        if key == "connectivity":
            fixed = {"traditional": 8, "fixed5": 5, "fixed8": 8, "fixed13": 13, "fixed16": 16}.get(out.result.planner, 8)
            return ov.connectivity_rgba(out.grid, tr.expanded_cells, tr.connectivity, fixed=fixed)
        if key == "open_closed":
            return ov.open_closed_rgba(out.grid, tr.expanded_cells, tr.open_cells)
        return None

    def _refresh_overlays(self) -> None:
        view = self.session.view
        g = self.session.grid
        for i, key in enumerate(self._OVERLAYS):
            want = bool(getattr(view, f"overlay_{key}"))
            ident = (id(self.outcome) if key in ("connectivity", "open_closed") else id(g), g.shape)
            if not want:
                h = self._overlay_nodes.get(key)
                if h is not None:
                    h.visible = False
                continue
            if self._overlay_key.get(key) == ident and key in self._overlay_nodes:
                self._overlay_nodes[key].visible = True
                continue
            self._drop(self._overlay_nodes, key)
            img = self._overlay_image(key)
            self._overlay_key[key] = ident
            if img is None:
                continue
            wm, hm = g.size_m
            z = (0.004 + 0.003 * i) * max(1.0, g.resolution * 10)
            self._overlay_nodes[key] = self.scene.add_image(
                f"{ROOT}/overlay/{key}", ov.to_texture(img), render_width=wm, render_height=hm, format="png",
                position=(g.origin[0] + wm / 2, g.origin[1] + hm / 2, z), cast_shadow=False, receive_shadow=False)

    # ------------------------------------------------------------------ events
    def _on_state(self, old: MapState, new: MapState, label: str) -> None:
        if self.closed:
            return
        with self.lock:
            redrawn = self.update_grid(old.grid, new.grid)
            if redrawn == -1 or old.start != new.start or old.goal != new.goal or old.obstacles != new.obstacles:
                self.draw_markers(new)

    def _on_plan(self, outcome: Any) -> None:
        if not self.closed:
            self.draw_plan(outcome)

    def _on_robot(self, robot: Any = None, safety: Any = None) -> None:
        """A new robot radius: redraw the robot model (the ribbon follows the next plan)."""
        if self.closed:
            return
        with self.lock:
            self._draw_robot(self.session.state)

    def _on_view(self, key: str, value: Any) -> None:
        with self.lock:
            if key == "walls":
                for h in [*self._chunks.values(), *self._flat.values()]:
                    h.visible = bool(value)
            elif key == "wall_height_m":
                hh = self.wall_height_m
                for h in self._chunks.values():
                    h.scale = (1.0, 1.0, hh)
                self._draw_roof(self.session.grid)
            elif key == "roof":
                if self.roof_visible and "roof" not in self._nodes:
                    self._draw_roof(self.session.grid)
                for k in ("roof", "roof_ribs"):
                    if k in self._nodes:
                        self._nodes[k].visible = self.roof_visible
            elif key == "robot" and "robot" in self._nodes:
                self._nodes["robot"].visible = bool(value)
            elif key == "grid_lines" and "gridlines" in self._nodes:
                self._nodes["gridlines"].visible = bool(value)
            elif key == "unknown" and "unknown" in self._nodes:
                self._nodes["unknown"].visible = bool(value)
            elif key in ("path_raw", "path_repaired", "path_smoothed", "unsafe", "footprint"):
                names = {"path_raw": ("raw", "raw_nodes"), "path_repaired": ("repaired",), "path_smoothed": ("smoothed",),
                         "unsafe": ("unsafe_nodes", "unsafe_segments"), "footprint": ("footprint",)}[key]
                for n in names:
                    if n in self._plan_nodes:
                        self._plan_nodes[n].visible = bool(value)
            elif key.startswith("overlay_"):
                self._refresh_overlays()

    # ------------------------------------------------------------------ introspection (tests, benchmarks)
    @property
    def chunk_size(self) -> int:
        return self._chunk

    @property
    def chunk_keys(self) -> list[tuple[int, int]]:
        """Chunks drawn as 3D blocks."""
        return sorted(self._chunks)

    @property
    def flat_chunk_keys(self) -> list[tuple[int, int]]:
        """Chunks drawn flat (:mod:`studio.scene.lod`)."""
        return sorted(self._flat)

    @property
    def plan_layers(self) -> list[str]:
        return sorted(self._plan_nodes)

    @property
    def overlay_layers(self) -> list[str]:
        return sorted(k for k, h in self._overlay_nodes.items() if getattr(h, "visible", True))


def _arch_ribs(verts: np.ndarray, *, spacing_m: float = 2.5) -> np.ndarray:
    """Steel-arch support lines over an :func:`arch_mesh` (its vertices, two end profiles),
    every ``spacing_m`` along the roadway: ``(K, 2, 3)`` segments."""
    v = np.asarray(verts, np.float64)
    n = len(v) // 2
    a, b = v[:n], v[n:]
    axis = b[0] - a[0]
    length = float(np.linalg.norm(axis))
    if length <= 0:
        return np.zeros((0, 2, 3), np.float32)
    k = max(2, int(length / spacing_m) + 1)
    out = []
    for t in np.linspace(0.0, 1.0, k):
        prof = a + t * axis
        p = prof[1:-1][::2]  # skip the floor-level end points; every other profile point is smooth enough
        out.append(np.stack([p[:-1], p[1:]], axis=1))
    return np.concatenate(out).astype(np.float32)


def _quat_mul(a, b):
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return (
        w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
        w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
        w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
        w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
    )


def _marker_mesh(s: float, *, flag: bool) -> tuple[np.ndarray, np.ndarray]:
    """A pad, a pole and a ball (start) or a flag (goal), base at the origin, size ``s`` [m]."""
    import trimesh

    parts = []
    pad = trimesh.creation.cylinder(radius=0.55 * s, height=0.06 * s, sections=32)
    pad.apply_translation((0, 0, 0.03 * s))
    parts.append(pad)
    pole = trimesh.creation.cylinder(radius=0.06 * s, height=3.0 * s, sections=12)
    pole.apply_translation((0, 0, 1.5 * s))
    parts.append(pole)
    if flag:
        fl = trimesh.creation.box(extents=(1.0 * s, 0.05 * s, 0.6 * s))
        fl.apply_translation((0.5 * s, 0, 2.65 * s))
        parts.append(fl)
    else:  # the robot stands on the start: a ring and a pin floating above it, no pole through it
        parts = [trimesh.creation.annulus(r_min=0.62 * s, r_max=0.8 * s, height=0.05 * s, sections=40)]
        parts[0].apply_translation((0, 0, 0.025 * s))
        pin = trimesh.creation.cone(radius=0.22 * s, height=0.55 * s, sections=20)
        pin.apply_transform(trimesh.transformations.rotation_matrix(math.pi, (1, 0, 0)))
        pin.apply_translation((0, 0, 2.6 * s))
        ball = trimesh.creation.icosphere(subdivisions=2, radius=0.24 * s)
        ball.apply_translation((0, 0, 2.75 * s))
        parts += [pin, ball]
    m = trimesh.util.concatenate(parts)
    return np.asarray(m.vertices, np.float32), np.asarray(m.faces, np.uint32)  # type: ignore[attr-defined]  # trimesh annotates concatenate as returning any Geometry; of meshes it returns a Trimesh
