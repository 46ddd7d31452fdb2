"""Live interaction: drag the start or goal and the plan follows; the camera drives the LOD.

:class:`LiveDrag` (one per session) takes viser's scene-node drag events on the start and goal
markers (and the robot, which stands on the start). While the pointer moves, each new cell under
it is checked on the server (in bounds, known free, room for the robot's footprint:
:meth:`studio.session.Session.check_endpoint`, the same check and message as a click), the
marker moves there, and a plan with adaptive A* (:data:`LIVE_PLANNER`) is drawn for it. Requests
go to a single slot, newest wins: one planning thread takes the latest, a request that is
overtaken before it starts is dropped (counted in :attr:`LiveStats.dropped`), never queued. On
release the cell becomes the session's start/goal (one undoable edit) and the session's own
planner (the fused pipeline by default) re-plans it as for any edit. A placed (DWA) obstacle
follows the pointer on the floor (clamped to the map) and moves on release, one undo step; it is
not in the grid, so the global plan does not change while it moves.

:class:`CameraLod` feeds the camera of a tab to :meth:`studio.scene.layers.SceneLayer.set_camera` (the
level of detail of :mod:`studio.scene.lod`), at most every :attr:`CameraLod.interval_s`, newest wins.
"""

from __future__ import annotations

import threading
import time
import traceback
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from spraypath.core.errors import PlanningError
from spraypath.core.grid import Cell

from .scene.geometry import ray_floor_point
from .scene.lod import CameraView

__all__ = ["LIVE_PLANNER", "LiveStats", "LiveDrag", "CameraLod", "drag_cell", "attach"]

LIVE_PLANNER = "adaptive"
"""The planner that follows a drag (fast: a few ms on 200 x 200)."""


def drag_cell(grid: Any, camera_position, pointer_position) -> Cell | None:
    """The cell of the floor under the pointer: the ray from the camera through the pointer's
    point on viser's drag plane, cut with the floor (z = 0); None off the map or above the
    horizon."""
    o = np.asarray(camera_position, dtype=np.float64)
    d = np.asarray(pointer_position, dtype=np.float64) - o
    n = float(np.linalg.norm(d))
    if not np.isfinite(n) or n < 1e-12:
        return None
    p = ray_floor_point(o, d / n)
    if p is None:
        return None
    c = grid.world_to_cell(np.asarray(p[:2], dtype=np.float64))
    cell = (int(c[0]), int(c[1]))
    return cell if grid.in_bounds(cell) else None


@dataclass
class LiveStats:
    """Counters of one session's live drags (the benchmark and the tests read them)."""

    submitted: int = 0
    """Cells sent to the planning slot."""
    dropped: int = 0
    """Requests overtaken by a newer one before they started (never planned)."""
    planned: int = 0
    """Live plans computed."""
    drawn: int = 0
    """Live plans drawn (sent to the browser)."""
    refused: int = 0
    """Cells refused (a wall, unknown, no room for the footprint, off the map)."""
    commits: int = 0
    """Drags that ended in a new start/goal."""


class LiveDrag:
    """Start/goal dragging for one session (see the module text)."""

    def __init__(self, session: Any, *, run_edit: Callable[[Callable[[], Any]], None] | None = None) -> None:
        self.session = session
        self.run_edit = run_edit or (lambda fn: fn())
        self.stats = LiveStats()
        self._cv = threading.Condition()
        self._slot: tuple[int, str, Cell] | None = None
        self._gen = 0
        self._drag: dict[str, Any] | None = None
        """The drag in progress: ``kind``, ``cell`` (last accepted), ``gen``, ``refused`` (messages shown)."""
        self._stop = False
        self._busy = False
        self._placed: dict[str, Any] | None = None
        """The placed obstacle being dragged: ``i``, ``xy`` (where it is drawn)."""
        self._thread = threading.Thread(target=self._loop, name=f"live-{getattr(session, 'id', '?')}", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        with self._cv:
            self._stop = True
            self._cv.notify_all()

    @property
    def dragging(self) -> str | None:
        d = self._drag
        return None if d is None else d["kind"]

    def wait_idle(self, timeout: float = 10.0) -> bool:
        end = time.monotonic() + timeout
        with self._cv:
            while self._slot is not None or self._busy:
                left = end - time.monotonic()
                if left <= 0:
                    return False
                self._cv.wait(left)
        return True

    # ------------------------------------------------------------------ events (viser's event loop)
    def on_drag(self, kind: str, phase: str, camera_position, pointer_position) -> None:
        """One drag event on the ``kind`` (``"start"``/``"goal"``) marker, or on placed obstacle
        ``"placed/<i>"``; cheap (no planning)."""
        if kind.startswith("placed/"):
            self._drag_placed(kind, phase, camera_position, pointer_position)
            return
        if kind not in ("start", "goal"):
            return
        cell = drag_cell(self.session.grid, camera_position, pointer_position)
        if phase == "start" or self._drag is None or self._drag["kind"] != kind:
            with self._cv:
                self._gen += 1
                cur = getattr(self.session, kind)
                self._drag = {"kind": kind, "cell": cur, "gen": self._gen, "refused": set(), "origin": cur,
                              "last_seen": cur}  # the pointer still on the marker's own cell: nothing to plan
        if phase == "end":
            self._end(cell)
            return
        if cell is None or cell == self._drag.get("last_seen"):
            return
        self._drag["last_seen"] = cell
        with self._cv:
            if self._slot is not None:
                self.stats.dropped += 1
            self._slot = (self._drag["gen"], kind, cell)
            self.stats.submitted += 1
            self._cv.notify_all()

    def _drag_placed(self, kind: str, phase: str, camera_position, pointer_position) -> None:
        """A placed (DWA) obstacle follows the pointer on the floor, clamped to the map; release
        moves it (one undo step). It is not in the grid, so the global plan does not change."""
        try:
            i = int(kind.split("/", 1)[1])
        except ValueError:
            return
        s = self.session
        g = s.grid
        o = np.asarray(camera_position, dtype=np.float64)
        d = np.asarray(pointer_position, dtype=np.float64) - o
        n = float(np.linalg.norm(d))
        p = ray_floor_point(o, d / n) if np.isfinite(n) and n > 1e-12 else None
        st = self._placed if phase != "start" else None
        if st is None or st["i"] != i:
            st = self._placed = {"i": i, "xy": None}
        if p is not None and 0 <= i < len(s.obstacles):
            (x0, y0), (wm, hm) = g.origin, g.size_m
            xy = (float(np.clip(p[0], x0, x0 + wm)), float(np.clip(p[1], y0, y0 + hm)))
            st["xy"] = xy
            if s.layer is not None:
                s.layer.move_placed(i, xy)
        if phase == "end":
            self._placed = None
            xy = st.get("xy")

            def commit() -> None:
                if xy is not None and 0 <= i < len(s.obstacles):
                    s.update_obstacle(i, x_m=xy[0], y_m=xy[1])

            self.run_edit(commit)

    def _end(self, cell: Cell | None) -> None:
        d = self._drag
        with self._cv:
            if self._slot is not None:
                self.stats.dropped += 1
                self._slot = None
            self._gen += 1  # live results still in flight are not drawn
            self._drag = None
        if d is not None:
            self.run_edit(lambda: self._finish(d, cell))

    def _finish(self, d: dict, cell: Cell | None) -> None:
        """On the edit thread: the release cell if valid (else the last valid one) becomes the
        start/goal."""
        final = d["cell"]
        if cell is not None and cell != final and self._accept(d, cell, notify=True):
            final = cell
        self._commit(d["kind"], final, d["origin"])

    # ------------------------------------------------------------------ worker
    def _loop(self) -> None:
        while True:
            with self._cv:
                while self._slot is None and not self._stop:
                    self._cv.wait()
                if self._stop:
                    return
                gen, kind, cell = self._slot
                self._slot = None
                self._busy = True
            try:
                self._live(gen, kind, cell)
            except Exception:
                traceback.print_exc()
            finally:
                with self._cv:
                    self._busy = False
                    self._cv.notify_all()

    def _current(self, gen: int) -> dict | None:
        d = self._drag
        return d if d is not None and d["gen"] == gen and self._gen == gen else None

    def _accept(self, d: dict, cell: Cell, *, notify: bool) -> bool:
        """Is ``cell`` a valid ``d["kind"]``? Refusals are told once per drag and reason."""
        s = self.session
        kind = d["kind"]
        other = s.goal if kind == "start" else s.start
        try:
            s.check_endpoint(cell, kind)
            if cell == other:
                raise PlanningError(f"{cell} is already the {'goal' if kind == 'start' else 'start'}.")
        except PlanningError as exc:
            self.stats.refused += 1
            msg = str(exc)
            key = msg.split(" at ")[0].split("(")[0]
            if notify and key not in d["refused"]:
                d["refused"].add(key)
                s.notify(f"{kind.capitalize()} not moved", msg, "warning")
            return False
        return True

    def _live(self, gen: int, kind: str, cell: Cell) -> None:
        from .plan_service import PlanRequest, run_plan

        d = self._current(gen)
        if d is None or not self._accept(d, cell, notify=True):
            return
        d["cell"] = cell
        s = self.session
        layer = s.layer
        if layer is not None:
            layer.move_marker(kind, cell)
        st = s.state
        start, goal = (cell, st.goal) if kind == "start" else (st.start, cell)
        if start is None or goal is None:
            return
        out = run_plan(PlanRequest(LIVE_PLANNER, st.grid, start, goal, None, robot=s.robot, safety=s.safety))
        self.stats.planned += 1
        if self._current(gen) is None or layer is None or s.grid is not st.grid:
            return
        layer.draw_plan(out, footprint=False)  # the ribbon comes with the plan on release
        self.stats.drawn += 1

    def _commit(self, kind: str, cell: Cell | None, origin: Cell | None) -> None:
        s = self.session
        moved = cell is not None and cell != origin and (s.set_start if kind == "start" else s.set_goal)(cell)
        if moved:
            self.stats.commits += 1
            if not s.auto_replan:
                s.request_plan()
            return
        if s.layer is not None:  # back where it was: the markers and the plan of the session
            s.layer.draw_markers(s.state)
            s.layer.draw_plan(s.plan)


class CameraLod:
    """Camera updates of one tab -> :meth:`SceneLayer.set_camera`, throttled, newest wins."""

    interval_s = 0.25

    def __init__(self, layer: Any) -> None:
        self.layer = layer
        self._cv = threading.Condition()
        self._view: CameraView | None = None
        self._stop = False
        self._thread = threading.Thread(target=self._loop, name="studio-lod", daemon=True)
        self._thread.start()

    def update(self, view: CameraView) -> None:
        with self._cv:
            self._view = view
            self._cv.notify_all()

    def stop(self) -> None:
        with self._cv:
            self._stop = True
            self._cv.notify_all()

    def _loop(self) -> None:
        while True:
            with self._cv:
                while self._view is None and not self._stop:
                    self._cv.wait()
                if self._stop:
                    return
                view, self._view = self._view, None
            try:
                if not getattr(self.layer, "closed", False):
                    self.layer.set_camera(view)
            except Exception:
                traceback.print_exc()
            time.sleep(self.interval_s)


def attach(app: Any, session: Any) -> LiveDrag:
    """Wire a live browser tab: the camera's LOD feed and start/goal dragging (the markers'
    drag callbacks are attached as the scene layer draws them, through ``app._attach_drag``)."""
    live = LiveDrag(session, run_edit=lambda fn: app._run(session, fn))
    session.extras["live"] = live
    lod = CameraLod(session.layer)
    session.extras["camera_lod"] = lod
    client = session.client

    def on_camera(cam: Any) -> None:
        try:
            lod.update(CameraView(tuple(float(v) for v in cam.position), float(cam.fov), float(cam.image_height or 800)))
        except (TypeError, ValueError, AttributeError):
            pass

    try:
        client.camera.on_update(on_camera)
    except Exception:
        traceback.print_exc()
    session.extras.setdefault("cleanup", []).extend([live.stop, lod.stop])
    return live


def attach_marker_drag(session: Any, handle: Any, kind: str) -> None:
    """Make ``handle`` (the start/goal marker or a robot part) draggable for ``kind``."""

    async def on_drag(e: Any) -> None:
        live = session.extras.get("live")
        if live is None:
            return
        live.on_drag(kind, e.phase, e.client.camera.position, e.end_position)

    try:
        handle.on_drag("left")(on_drag)
    except Exception:
        traceback.print_exc()
