"""Drawing the animations into a viser scene (a tab's ``client.scene`` or, for a recording, a
scratch server's ``server.scene``).

One drawer per frame builder of :mod:`studio.anim.frames`. A drawer creates its nodes once, under
``/sp/ext/anim/<kind>`` (studio/scene/layers.py's extension namespace), and then, frame by frame, only updates
them: positions and orientations of the robot, movers and agent; the points of line sets whose
size is fixed for the whole animation (padded with zero-length segments), so colours are sent once;
the floor texture of the A* search; visibility. No node is created per frame.

Colours: A* expansions by the neighbourhood chosen (studio.scene.overlays.CONNECTIVITY_COLOURS, the same
legend as the overlay), paths as studio.scene.overlays.PATH_COLOURS.
"""

from __future__ import annotations

import math
import threading
from typing import Any, Sequence, TypeAlias, Union, overload

import numpy as np

from spraypath.core.grid import GridMap
from spraypath.core.robot import RobotParams

from ..scene import overlays as ov
from ..scene.meshing import cylinder_mesh, polyline_segments, visible_robot_radius_m, yaw_quat
from .frames import AStarFrames, BSplineFrames, DwaFrames, Frames, QLearningFrames, SequenceFrames, StageFrames

__all__ = ["ANIM_ROOT", "make_drawer", "Drawer", "StageDrawer", "AStarDrawer", "QLearningDrawer", "BSplineDrawer", "DwaDrawer",
           "SequenceDrawer", "SceneHider", "floor_texture", "layer_z", "fixed_polyline", "COLOURS"]

ANIM_ROOT = "/sp/ext/anim"

COLOURS = {
    "agent": (255, 120, 20),
    "trajectory_old": (255, 214, 160),
    "trajectory_new": (230, 90, 0),
    "window": (250, 250, 250),
    "greedy": (20, 200, 110),
    "control": (150, 170, 160),
    "fan": (120, 200, 255),
    "chosen": (255, 230, 40),
    "trail": (40, 120, 255),
    "tracked_path": (255, 255, 255),
    "sensed": (150, 90, 210),
    "ghost": (190, 160, 230),
    "mover": ov.PATH_COLOURS["moving"],
    "target": (255, 60, 200),
    "sensor": (120, 200, 255),
}


def fixed_polyline(points_xy: np.ndarray, n_segments: int, z: float) -> np.ndarray:
    """``(n_segments, 2, 3)`` float32 segments of the polyline ``points_xy``; unused segments are
    zero-length at its last point (or all at the origin, hidden below the floor, if it is empty),
    so a line set keeps its size while the polyline grows."""
    p = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
    out = np.zeros((max(n_segments, 0), 2, 3), np.float32)
    if n_segments <= 0:
        return out
    if len(p) == 0:
        out[:, :, 2] = -10.0
        return out
    m = min(len(p) - 1, n_segments)
    p3 = np.column_stack([p, np.full(len(p), z)]).astype(np.float32)
    if m > 0:
        out[:m, 0] = p3[:m]
        out[:m, 1] = p3[1 : m + 1]
    out[m:] = p3[m]
    return out


def _boxes_mesh(grid: GridMap, cells: np.ndarray, height: float, shrink: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """One mesh of the cells' blocks (merged rectangles), z from 0 to ``height``."""
    from ..scene.meshing import greedy_boxes, unit_box

    c = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    bv, bf = unit_box()
    if len(c) == 0:
        return np.zeros((0, 3), np.float32), np.zeros((0, 3), np.uint32)
    x0, y0 = c.min(axis=0)
    x1, y1 = c.max(axis=0)
    occ = np.zeros((y1 - y0 + 1, x1 - x0 + 1), bool)
    occ[c[:, 1] - y0, c[:, 0] - x0] = True
    boxes = greedy_boxes(occ)
    res = grid.resolution
    vs, fs = [], []
    for i, (bx, by, bw, bh) in enumerate(boxes):
        cx = (x0 + bx + bw / 2.0) * res + grid.origin[0]
        cy = (y0 + by + bh / 2.0) * res + grid.origin[1]
        v = bv * np.array([bw * res - shrink, bh * res - shrink, height], np.float32) + np.array([cx, cy, 0], np.float32)
        vs.append(v)
        fs.append(bf + 8 * i)
    return np.concatenate(vs).astype(np.float32), np.concatenate(fs).astype(np.uint32)


def _ring(radius: float, z: float, n: int = 64) -> np.ndarray:
    a = np.linspace(0, 2 * math.pi, n + 1)
    p = np.column_stack([radius * np.cos(a), radius * np.sin(a)])
    return polyline_segments(p, z)


def floor_texture(rgba: np.ndarray, *, max_px: int = 1024) -> np.ndarray:
    """A grid-indexed ``[H, W, 4]`` image (row 0 = y = 0) as the texture of a floor ``add_image``:
    :func:`studio.scene.overlays.to_texture` (grid order is already right for viser's plane; cells
    repeated up to about ``max_px`` pixels so they stay crisp), with the animations' default size."""
    return ov.to_texture(rgba, max_px=max_px)


def layer_z(grid: GridMap, level: float) -> float:
    """Height [m] of a flat layer: a few mm above the floor and the planning overlays, scaled with the map."""
    return float(level * max(0.02, 0.08 * grid.resolution))


class SceneHider:
    """Hide some of the studio's own nodes (the planned paths, the parked robot) while an animation
    plays, and put back their visibility afterwards. Works by node name through the public
    ``scene.get_handle_by_name``; names that do not exist are ignored."""

    def __init__(self, scene: Any) -> None:
        self.scene = scene
        self._saved: dict[str, bool] = {}

    def hide(self, names: Sequence[str]) -> None:
        for n in names:
            h = self.scene.get_handle_by_name(n) if hasattr(self.scene, "get_handle_by_name") else None
            if h is None:
                continue
            if n not in self._saved:
                self._saved[n] = bool(h.visible)
            h.visible = False

    def restore(self) -> None:
        for n, vis in self._saved.items():
            h = self.scene.get_handle_by_name(n) if hasattr(self.scene, "get_handle_by_name") else None
            if h is not None:
                h.visible = vis
        self._saved.clear()

    @property
    def hidden(self) -> list[str]:
        return sorted(self._saved)


class _Drawer:
    kind = "base"

    def __init__(self, scene: Any, grid: GridMap, frames: Any, root: str) -> None:
        self.scene = scene
        self.grid = grid
        self.frames = frames
        self.root = root
        self.lock = threading.RLock()
        self.nodes: dict[str, Any] = {}
        self.visible = True
        self.shown: int | None = None
        self.frame_root = scene.add_frame(root, show_axes=False)

    def _add(self, key: str, handle: Any) -> Any:
        self.nodes[key] = handle
        return handle

    def set_visible(self, visible: bool) -> None:
        with self.lock:
            self.visible = bool(visible)
            self.frame_root.visible = self.visible

    def show(self, n: int) -> Any:
        with self.lock:
            fr = self.frames.frame(n)
            self._draw(fr)
            self.shown = n
            return fr

    def show_done(self) -> None:
        """The state after this stage, while a later stage of a sequence plays."""
        self.show(self.frames.n_frames - 1)

    def _draw(self, fr: Any) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def remove(self) -> None:
        with self.lock:
            try:
                self.frame_root.remove()
            except Exception:
                pass
            self.nodes.clear()

    def hides(self) -> list[str]:
        """Names of the studio's nodes to hide while this drawer is shown."""
        return []


# ---------------------------------------------------------------------------------------------- A*
class AStarDrawer(_Drawer):
    """Expanded nodes as a floor texture coloured by connectivity, the current node, then the path."""

    kind = "astar"

    def __init__(self, scene: Any, grid: GridMap, frames: AStarFrames, root: str, *, max_px: int | None = None) -> None:
        super().__init__(scene, grid, frames, root)
        # one texture per frame: crisp (2x or more) on small maps, subsampled to 512 px on big ones
        # (a 1000 x 1000 search at full resolution is ~150 KB and ~100 ms of PNG per frame)
        self.max_px = int(max_px) if max_px is not None else (1024 if max(grid.shape) <= 512 else 512)
        g = grid
        wm, hm = g.size_m
        r = frames.result
        self.fixed = {"traditional": 8, "fixed5": 5, "fixed8": 8, "fixed13": 13, "fixed16": 16}.get(r.planner, 8)
        blank = np.zeros((g.height, g.width, 4), np.uint8)
        self._add("expanded", scene.add_image(
            f"{root}/expanded", floor_texture(blank, max_px=self.max_px), render_width=wm, render_height=hm,
            format="png", position=(g.origin[0] + wm / 2, g.origin[1] + hm / 2, layer_z(g, 0.45)),
            cast_shadow=False, receive_shadow=False))
        s = float(max(0.6 * g.resolution, 0.004 * max(wm, hm)))
        self._add("current", scene.add_icosphere(
            f"{root}/current", radius=s, color=(255, 255, 255), subdivisions=2, position=(0.0, 0.0, -10.0),
            cast_shadow=False, receive_shadow=False))
        path = np.asarray(r.path_m) if r.success else np.zeros((0, 2))
        self._add("path", scene.add_line_segments(
            f"{root}/path", polyline_segments(path, layer_z(g, 1.3)), ov.PATH_COLOURS["raw"], thickness=4.0,
            thickness_units="screen", visible=False))
        self._last_k = -1

    def _draw(self, fr: Any) -> None:
        g = self.grid
        if fr.n_expanded != self._last_k or fr.final:
            img = ov.connectivity_rgba(g, fr.expanded_cells, fr.connectivity if len(fr.connectivity) else np.zeros(0),
                                       fixed=self.fixed)
            if fr.final and len(fr.open_cells):
                oc = fr.open_cells
                img[oc[:, 1], oc[:, 0], :3] = ov.PATH_COLOURS["open"]
                img[oc[:, 1], oc[:, 0], 3] = 170
            self.nodes["expanded"].image = floor_texture(img, max_px=self.max_px)
            self._last_k = fr.n_expanded
        cur = self.nodes["current"]
        if fr.current is not None and not fr.final:
            x, y = g.cell_to_grid_m(fr.current)
            cur.position = (float(x), float(y), layer_z(g, 2.0))
            cur.color = ov.CONNECTIVITY_COLOURS.get(fr.current_connectivity or 0, (255, 255, 255))
            cur.visible = True
        else:
            cur.visible = False
        self.nodes["path"].visible = bool(fr.final)

    def show_done(self) -> None:
        self.show(self.frames.n_frames - 1)
        self.nodes["expanded"].visible = False

    def show(self, n: int) -> Any:
        self.nodes["expanded"].visible = True
        return super().show(n)

    def hides(self) -> list[str]:
        return ["/sp/plan/raw", "/sp/plan/raw_nodes", "/sp/plan/repaired", "/sp/plan/smoothed",
                "/sp/plan/unsafe_nodes", "/sp/plan/unsafe_segments", "/sp/overlay/connectivity", "/sp/overlay/open_closed"]


# ---------------------------------------------------------------------------------------------- Q-learning
_ARROW_DIRS = None


def _action_dirs() -> np.ndarray:
    global _ARROW_DIRS
    if _ARROW_DIRS is None:
        from spraypath.core.safety.qlearning import ACTIONS

        d = np.asarray(ACTIONS, dtype=np.float64)
        _ARROW_DIRS = d / np.hypot(d[:, 0], d[:, 1])[:, None]
    return _ARROW_DIRS


class QLearningDrawer(_Drawer):
    """One segment at a time: its window, the old route, the agent's episode trajectory, and on the
    result frame the greedy route with the policy (arrows coloured by max-Q) or the max-Q heatmap.
    Segments already learned keep their accepted routes drawn."""

    kind = "qlearning"

    def __init__(self, scene: Any, grid: GridMap, frames: QLearningFrames, root: str, *, policy: bool = True,
                 max_q: bool = True) -> None:
        super().__init__(scene, grid, frames, root)
        self.show_policy = bool(policy)
        self.show_max_q = bool(max_q)
        g = grid
        self._seg = -1
        self.z = layer_z(g, 1.6)
        p_max = max([int(r.trace.points.shape[1]) for r in frames.repairs if r.trace.points.ndim == 3] + [2])
        self.n_traj = p_max - 1
        g_max = max([int(r.trace.greedy_points.shape[1]) for r in frames.repairs
                     if getattr(r.trace, "greedy_points", np.zeros((0,))).ndim == 3] + [2])
        self.n_greedy_now = g_max - 1
        # the current greedy route while learning, under the agent's trajectory
        self._add("greedy_now", scene.add_line_segments(
            f"{root}/greedy_now", fixed_polyline(np.zeros((0, 2)), self.n_greedy_now, self.z), COLOURS["greedy"],
            thickness=3.0, thickness_units="screen", visible=False))
        self._add("traj", scene.add_line_segments(
            f"{root}/trajectory", fixed_polyline(np.zeros((0, 2)), self.n_traj, self.z), COLOURS["trajectory_new"],
            thickness=4.0, thickness_units="screen"))
        s = float(max(0.45 * g.resolution, 0.05))
        self._add("agent", scene.add_icosphere(
            f"{root}/agent", radius=s, color=COLOURS["agent"], subdivisions=2, position=(0.0, 0.0, -10.0),
            cast_shadow=False, receive_shadow=False))
        self._add("window", scene.add_line_segments(
            f"{root}/window", np.zeros((4, 2, 3), np.float32), COLOURS["window"], thickness=2.0, thickness_units="screen"))
        self._add("old", scene.add_line_segments(
            f"{root}/old", polyline_segments(np.zeros((0, 2)), self.z), ov.PATH_COLOURS["unsafe"], thickness=6.0,
            thickness_units="screen"))
        self._add("ends", scene.add_point_cloud(
            f"{root}/ends", np.zeros((2, 3), np.float32), np.array([[40, 200, 70], [230, 40, 200]], np.uint8),
            point_size=0.5 * g.resolution, point_shape="circle", point_shading="flat"))
        # accepted routes of every segment, shown once that segment is learned
        for i, rep in enumerate(frames.repairs):
            cells = rep.cells
            self._add(f"route{i}", scene.add_line_segments(
                f"{root}/route{i}", polyline_segments(g.cell_to_grid_m(cells) if len(cells) else np.zeros((0, 2)), self.z * 1.05),
                ov.PATH_COLOURS["repaired"] if rep.accepted else ov.PATH_COLOURS["raw"], thickness=5.0,
                thickness_units="screen", visible=False))
        self._per_seg: list[str] = []

    def _segment_nodes(self, si: int) -> None:
        """(Re)build what belongs to segment ``si``: window, old route, ends, policy, heatmap, greedy."""
        for k in self._per_seg:
            h = self.nodes.pop(k, None)
            if h is not None:
                h.remove()
        self._per_seg = []
        g = self.grid
        sc = self.scene
        rep = self.frames.repairs[si]
        tr = rep.trace
        x0, y0, x1, y1 = (int(v) for v in tr.window)
        if x1 >= x0 and y1 >= y0:
            lo = np.array([x0, y0]) * g.resolution + np.asarray(g.origin)
            hi = np.array([x1 + 1, y1 + 1]) * g.resolution + np.asarray(g.origin)
            corners = np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]], [lo[0], lo[1]]])
            self.nodes["window"].points = polyline_segments(corners, self.z)
            self.nodes["window"].visible = True
        else:
            self.nodes["window"].visible = False
        old = g.cell_to_grid_m(rep.old_cells) if len(rep.old_cells) else np.zeros((0, 2))
        self.nodes["old"].points = polyline_segments(old, self.z * 0.9)
        ends = g.cell_to_grid_m(np.array([rep.segment.sub_start, rep.segment.sub_goal]))
        self.nodes["ends"].points = np.column_stack([ends, np.full(2, self.z * 1.3)]).astype(np.float32)
        pol = np.asarray(tr.policy)
        mq = np.asarray(tr.max_q, dtype=np.float64)
        if pol.size and mq.size:
            free = pol >= 0
            ys, xs = np.nonzero(free)
            q = mq[ys, xs]
            finite = np.isfinite(q)
            lo_q, hi_q = (float(np.min(q[finite])), float(np.max(q[finite]))) if finite.any() else (0.0, 1.0)
            v = (q - lo_q) / (hi_q - lo_q) if hi_q > lo_q else np.ones_like(q)
            d = _action_dirs()[pol[ys, xs].astype(np.int64)]
            centres = g.cell_to_grid_m(np.column_stack([xs + x0, ys + y0]))
            L = 0.4 * g.resolution
            a = np.column_stack([centres - d * L, np.full(len(xs), self.z * 1.1)])
            b = np.column_stack([centres + d * L, np.full(len(xs), self.z * 1.1)])
            k = "arrows"
            self.nodes[k] = sc.add_arrows(
                f"{self.root}/arrows", np.stack([a, b], axis=1).astype(np.float32), ov.colormap(v, "turbo"),
                shaft_radius=0.06 * g.resolution, head_radius=0.17 * g.resolution, head_length=0.32 * g.resolution,
                visible=False)
            self._per_seg.append(k)
            img = np.zeros((mq.shape[0], mq.shape[1], 4), np.uint8)
            vv = np.where(np.isfinite(mq), (mq - lo_q) / (hi_q - lo_q) if hi_q > lo_q else 1.0, 0.0)
            img[..., :3] = ov.colormap(vv, "turbo")
            img[..., 3] = np.where(np.isfinite(mq), 150, 0).astype(np.uint8)
            w_m = (x1 - x0 + 1) * g.resolution
            h_m = (y1 - y0 + 1) * g.resolution
            k = "heat"
            self.nodes[k] = sc.add_image(
                f"{self.root}/heat", floor_texture(img, max_px=512), render_width=w_m, render_height=h_m, format="png",
                position=(g.origin[0] + x0 * g.resolution + w_m / 2, g.origin[1] + y0 * g.resolution + h_m / 2, self.z * 0.6),
                cast_shadow=False, receive_shadow=False, visible=False)
            self._per_seg.append(k)
        greedy = g.cell_to_grid_m(rep.new_cells) if len(rep.new_cells) else np.zeros((0, 2))
        self.nodes["greedy"] = sc.add_line_segments(
            f"{self.root}/greedy", polyline_segments(greedy, self.z * 1.2), COLOURS["greedy"] if rep.accepted else (160, 160, 160),
            thickness=6.0, thickness_units="screen", visible=False)
        self._per_seg.append("greedy")
        self._seg = si

    def _draw(self, fr: Any) -> None:
        g = self.grid
        if fr.segment != self._seg:
            self._segment_nodes(fr.segment)
        for i in range(fr.n_segments):
            h = self.nodes.get(f"route{i}")
            if h is not None:
                h.visible = i < fr.segment or (i == fr.segment and fr.final)
        traj = g.cell_to_grid_m(fr.trajectory) if len(fr.trajectory) else np.zeros((0, 2))
        self.nodes["traj"].points = fixed_polyline(traj, self.n_traj, self.z * 1.15)
        self.nodes["traj"].visible = not fr.final
        g_now = getattr(fr, "greedy_now_cells", np.zeros((0, 2)))
        if len(g_now) >= 2 and not fr.final:
            self.nodes["greedy_now"].points = fixed_polyline(g.cell_to_grid_m(g_now), self.n_greedy_now, self.z * 1.12)
            self.nodes["greedy_now"].visible = True
        else:
            self.nodes["greedy_now"].visible = False
        ag = self.nodes["agent"]
        if fr.agent is not None:
            x, y = g.cell_to_grid_m(fr.agent)
            ag.position = (float(x), float(y), self.z * 1.3 + 0.3 * g.resolution)
            ag.visible = True
        else:
            ag.visible = False
        if "greedy" in self.nodes:
            self.nodes["greedy"].visible = bool(fr.final)
        if "arrows" in self.nodes:
            self.nodes["arrows"].visible = bool(fr.final and self.show_policy)
        if "heat" in self.nodes:
            self.nodes["heat"].visible = bool(fr.final and self.show_max_q)
        self.nodes["old"].visible = not (fr.final and fr.repair.accepted)

    def set_options(self, *, policy: bool | None = None, max_q: bool | None = None) -> None:
        with self.lock:
            if policy is not None:
                self.show_policy = bool(policy)
            if max_q is not None:
                self.show_max_q = bool(max_q)
            if self.shown is not None:
                self.show(self.shown)

    def show_done(self) -> None:
        with self.lock:
            if self.frames.n_frames:
                self.show(self.frames.n_frames - 1)
            for k in ("traj", "greedy_now", "agent", "window", "old", "ends", "greedy", "arrows", "heat"):
                if k in self.nodes:
                    self.nodes[k].visible = False
            for i in range(len(self.frames.repairs)):
                h = self.nodes.get(f"route{i}")
                if h is not None:
                    h.visible = True

    def show(self, n: int) -> Any:
        with self.lock:
            for k in ("window", "ends"):
                self.nodes[k].visible = True
            return super().show(n)

    def hides(self) -> list[str]:
        return ["/sp/plan/repaired", "/sp/plan/smoothed", "/sp/overlay/connectivity", "/sp/overlay/open_closed"]


# ---------------------------------------------------------------------------------------------- B-spline
class BSplineDrawer(_Drawer):
    """The control polygon, then the smoothed curve drawn out sample by sample."""

    kind = "bspline"

    def __init__(self, scene: Any, grid: GridMap, frames: BSplineFrames, root: str) -> None:
        super().__init__(scene, grid, frames, root)
        g = grid
        self.z = layer_z(g, 2.0)
        self.n = max(1, len(frames.points) - 1)
        cp = np.asarray(frames.smooth.control_points_m).reshape(-1, 2)
        self._add("control", scene.add_line_segments(
            f"{root}/control", polyline_segments(cp, self.z * 0.95), COLOURS["control"], thickness=1.5, thickness_units="screen"))
        self._add("control_pts", scene.add_point_cloud(
            f"{root}/control_pts", np.column_stack([cp, np.full(len(cp), self.z)]).astype(np.float32) if len(cp) else np.zeros((1, 3), np.float32),
            np.array(COLOURS["control"], np.uint8), point_size=0.35 * g.resolution, point_shape="circle", point_shading="flat"))
        self._add("curve", scene.add_line_segments(
            f"{root}/curve", fixed_polyline(np.zeros((0, 2)), self.n, self.z * 1.1), ov.PATH_COLOURS["smoothed"],
            thickness=5.0, thickness_units="screen"))

    def _draw(self, fr: Any) -> None:
        self.nodes["curve"].points = fixed_polyline(fr.curve_m, self.n, self.z * 1.1)
        for k in ("control", "control_pts"):
            self.nodes[k].visible = not fr.final

    def hides(self) -> list[str]:
        return ["/sp/plan/smoothed"]


# ---------------------------------------------------------------------------------------------- DWA
class DwaDrawer(_Drawer):
    """The shotcrete robot driving, the movers moving, the unknown obstacle appearing when sensed,
    the fan of predicted rollouts and the chosen one, the trail and the global path in force."""

    kind = "dwa"

    def __init__(self, scene: Any, grid: GridMap, frames: DwaFrames, root: str, *, robot_radius_m: float | None = None) -> None:
        super().__init__(scene, grid, frames, root)
        from ..scene.meshing import robot_parts

        g = grid
        tr = frames.track
        self.z = layer_z(g, 1.8)
        n = len(frames.traj)
        self.n_trail = max(1, n - 1)
        fan = np.asarray(tr.fan)
        self.fan_k = int(fan.shape[1]) if fan.ndim == 4 else 0
        self.fan_p = int(fan.shape[2]) if fan.ndim == 4 else 0
        self.chosen_p = int(np.asarray(tr.chosen).shape[1]) if np.asarray(tr.chosen).ndim == 3 else 0
        # the global path(s): initial and every re-plan
        for i, (_t, p) in enumerate(tr.plans):
            self._add(f"plan{i}", scene.add_line_segments(
                f"{root}/plan{i}", polyline_segments(np.asarray(p), self.z * 0.8), COLOURS["tracked_path"] if i == 0 else ov.PATH_COLOURS["repaired"],
                thickness=2.5, thickness_units="screen", visible=i == 0))
        self._add("trail", scene.add_line_segments(
            f"{root}/trail", fixed_polyline(np.zeros((0, 2)), self.n_trail, self.z), COLOURS["trail"], thickness=4.0,
            thickness_units="screen"))
        if self.fan_k and self.fan_p > 1:
            self._add("fan", scene.add_line_segments(
                f"{root}/fan", np.zeros((self.fan_k * (self.fan_p - 1), 2, 3), np.float32) + np.array([0, 0, -10], np.float32),
                COLOURS["fan"], thickness=2.0, thickness_units="screen"))
        if self.chosen_p > 1:
            self._add("chosen", scene.add_line_segments(
                f"{root}/chosen", fixed_polyline(np.zeros((0, 2)), self.chosen_p - 1, self.z * 1.2), COLOURS["chosen"],
                thickness=4.0, thickness_units="screen"))
        s = float(max(0.3 * g.resolution, 0.06))
        self._add("target", scene.add_icosphere(
            f"{root}/target", radius=s, color=COLOURS["target"], subdivisions=1, position=(0, 0, -10),
            cast_shadow=False, receive_shadow=False))
        # the robot: the studio's shotcrete model (scene.meshing.robot_parts), on a frame that moves
        r = float(robot_radius_m) if robot_radius_m else round(visible_robot_radius_m(RobotParams().radius_m, g.resolution), 4)
        self.robot = self._add("robot", scene.add_frame(f"{root}/robot", show_axes=False, position=tuple(frames.traj[0, 1:3]) + (0.0,),
                                                        wxyz=yaw_quat(float(frames.traj[0, 3]))))
        for name, v, f, col in robot_parts(r):
            scene.add_mesh_simple(f"{root}/robot/{name}", v, f, color=col, flat_shading=True, cast_shadow=False, receive_shadow=False)
        sensor = getattr(getattr(frames.scenario, "world", None), "sensor_range_m", None)
        if sensor:
            self._add("sensor", scene.add_line_segments(
                f"{root}/robot/sensor", _ring(float(sensor), self.z * 0.5), COLOURS["sensor"], thickness=1.0,
                thickness_units="screen"))
        # movers
        radii = np.asarray(tr.mover_radii, dtype=np.float64).reshape(-1)
        height = float(min(1.8, max(0.6, 4 * g.resolution)))
        for i, rr in enumerate(radii):
            v, f = cylinder_mesh(float(rr), height)
            p0 = np.asarray(tr.mover_positions[0, i])
            self._add(f"mover{i}", scene.add_mesh_simple(
                f"{root}/mover{i}", v, f, color=COLOURS["mover"], flat_shading=True,
                position=(float(p0[0]), float(p0[1]), 0.0), cast_shadow=False, receive_shadow=False))
        # unknown static obstacle: a ghost of what is there, solid once sensed (one node per sensing step)
        wall_h = float(min(1.2, max(0.3, 3 * g.resolution)))
        unknown = np.asarray(getattr(getattr(frames.scenario, "world", None), "unknown_cells", np.zeros((0, 2))), dtype=np.int64).reshape(-1, 2)
        if len(unknown):
            v, f = _boxes_mesh(g, unknown, wall_h, shrink=0.0)
            self._add("ghost", scene.add_mesh_simple(
                f"{root}/ghost", v, f, color=COLOURS["ghost"], opacity=0.35, flat_shading=True, cast_shadow=False,
                receive_shadow=False))
            self._add("ghost_label", scene.add_label(
                f"{root}/ghost_label", "unknown obstacle", position=tuple(g.cell_to_grid_m(unknown).mean(axis=0)) + (wall_h * 1.6,),
                anchor="bottom-center", font_screen_scale=0.8))
        st = frames.sensed_times
        cells = np.asarray(tr.sensed_cells, dtype=np.int64).reshape(-1, 2)
        self._groups: list[tuple[int, str]] = []  # (cells sensed up to and including this group, node key)
        if len(cells):
            bounds = np.flatnonzero(np.diff(st)) + 1
            starts = np.concatenate([[0], bounds])
            ends = np.concatenate([bounds, [len(cells)]])
            for gi, (a, b) in enumerate(zip(starts, ends)):
                v, f = _boxes_mesh(g, cells[a:b], wall_h, shrink=0.0)
                key = f"sensed{gi}"
                self._add(key, scene.add_mesh_simple(
                    f"{root}/{key}", v, f, color=COLOURS["sensed"], flat_shading=True, cast_shadow=False,
                    receive_shadow=False, visible=False))
                self._groups.append((int(b), key))
        self._plan_shown = 0

    def _draw(self, fr: Any) -> None:
        x, y, yaw = fr.pose
        self.robot.position = (x, y, 0.0)
        self.robot.wxyz = yaw_quat(yaw)
        self.nodes["trail"].points = fixed_polyline(fr.trail_m, self.n_trail, self.z)
        for i in range(len(fr.movers_m)):
            p = fr.movers_m[i]
            self.nodes[f"mover{i}"].position = (float(p[0]), float(p[1]), 0.0)
        for upto, key in self._groups:
            self.nodes[key].visible = fr.n_sensed >= upto
        if "fan" in self.nodes:
            pts = np.zeros((self.fan_k, max(self.fan_p - 1, 0), 2, 3), np.float32)
            pts[..., 2] = -10.0
            for j, c in enumerate(fr.fan_m[: self.fan_k]):
                pts[j] = fixed_polyline(c, self.fan_p - 1, self.z * 1.1)
            self.nodes["fan"].points = pts.reshape(-1, 2, 3)
        if "chosen" in self.nodes:
            self.nodes["chosen"].points = fixed_polyline(fr.chosen_m, self.chosen_p - 1, self.z * 1.2)
        tg = self.nodes["target"]
        if fr.target_m is not None:
            tg.position = (float(fr.target_m[0]), float(fr.target_m[1]), self.z * 1.3)
            tg.visible = True
        else:
            tg.visible = False
        if fr.plan_index != self._plan_shown:
            for i in range(len(self.frames.track.plans)):
                h = self.nodes.get(f"plan{i}")
                if h is not None:
                    h.visible = i == fr.plan_index
            self._plan_shown = fr.plan_index

    def hides(self) -> list[str]:
        return ["/sp/robot", "/sp/plan/raw", "/sp/plan/raw_nodes", "/sp/plan/repaired", "/sp/plan/smoothed",
                "/sp/plan/unsafe_nodes", "/sp/plan/unsafe_segments"] + [f"/sp/placed/{i}" for i in range(64)] + \
               [f"/sp/placed/{i}_arrow" for i in range(64)] + [f"/sp/placed/{i}_tip" for i in range(64)] + \
               [f"/sp/placed/{i}_label" for i in range(64)]


# ---------------------------------------------------------------------------------------------- sequence
class SequenceDrawer:
    """Draw a :class:`SequenceFrames`: the current part's drawer plays, earlier parts show their end
    state, later parts are hidden."""

    kind = "sequence"

    def __init__(self, scene: Any, grid: GridMap, frames: SequenceFrames, root: str, **options: Any) -> None:
        self.scene = scene
        self.grid = grid
        self.frames = frames
        self.root = root
        self.lock = threading.RLock()
        self.drawers: list[StageDrawer] = [make_drawer(scene, grid, p.frames, f"{root}/{i}_{p.frames.kind}", **options) for i, p in enumerate(frames.parts)]
        self.part = -1
        self.shown: int | None = None
        for d in self.drawers:
            d.set_visible(False)

    def show(self, n: int) -> Any:
        with self.lock:
            i, k = self.frames.locate(n)
            if i != self.part:
                for j, d in enumerate(self.drawers):
                    if j < i:
                        d.set_visible(True)
                        d.show_done()
                    elif j > i:
                        d.set_visible(False)
                self.drawers[i].set_visible(True)
                self.part = i
            fr = self.drawers[i].show(k)
            self.shown = n
            return fr

    @property
    def current(self) -> Any:
        return self.drawers[self.part] if 0 <= self.part < len(self.drawers) else None

    def set_visible(self, visible: bool) -> None:
        for j, d in enumerate(self.drawers):
            d.set_visible(bool(visible) and j <= self.part)

    def set_options(self, **kw: Any) -> None:
        for d in self.drawers:
            if hasattr(d, "set_options"):
                d.set_options(**kw)

    def hides(self) -> list[str]:
        out: list[str] = []
        for d in self.drawers:
            out += d.hides()
        return sorted(set(out))

    def remove(self) -> None:
        for d in self.drawers:
            d.remove()


StageDrawer: TypeAlias = Union[AStarDrawer, QLearningDrawer, BSplineDrawer, DwaDrawer]
"""The drawer of one stage's frames."""
Drawer: TypeAlias = Union[StageDrawer, SequenceDrawer]
"""What :func:`make_drawer` returns."""


@overload
def make_drawer(scene: Any, grid: GridMap, frames: SequenceFrames, root: str = ANIM_ROOT, **options: Any) -> SequenceDrawer: ...
@overload
def make_drawer(scene: Any, grid: GridMap, frames: StageFrames, root: str = ANIM_ROOT, **options: Any) -> StageDrawer: ...
def make_drawer(scene: Any, grid: GridMap, frames: Frames, root: str = ANIM_ROOT, **options: Any) -> Drawer:
    """The drawer of a frame builder of :mod:`studio.anim.frames`."""
    if isinstance(frames, SequenceFrames):
        return SequenceDrawer(scene, grid, frames, root, **options)
    if isinstance(frames, AStarFrames):
        return AStarDrawer(scene, grid, frames, root)
    if isinstance(frames, QLearningFrames):
        return QLearningDrawer(scene, grid, frames, root, policy=options.get("policy", True), max_q=options.get("max_q", False))
    if isinstance(frames, BSplineFrames):
        return BSplineDrawer(scene, grid, frames, root)
    if isinstance(frames, DwaFrames):
        return DwaDrawer(scene, grid, frames, root, robot_radius_m=options.get("robot_radius_m"))
    raise TypeError(f"no drawer for {type(frames).__name__}")
