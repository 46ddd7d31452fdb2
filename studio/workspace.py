"""Autosave: every session's map and settings live in a folder, so a restart loses nothing.

Layout under the workspace root (default ``~/.spraypath/workspace``, ``--workspace DIR``)::

    <root>/<session id>/map.npz      the edited map (core.io native format; start/goal in meta)
    <root>/<session id>/state.json   start, goal, placed obstacles, planner, view, saved_at, revision

A browser tab keeps its session id in localStorage, so a reload or a server restart brings the
same tab back to the same folder; a second tab gets its own id and folder. Writes are atomic (a
temporary file renamed into place) and run on one background thread, newest request wins, so a
burst of edits on a 2000 x 2000 map costs one write, not one per edit. ``flush()`` waits for it.
"""

from __future__ import annotations

import json
import os
import re
import threading
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

from core.grid import GridMap

from .session import MapState, PlacedObstacle, Session

__all__ = ["Workspace", "default_workspace_root", "SavedSession"]

_SID = re.compile(r"^[A-Za-z0-9_-]{4,64}$")


def default_workspace_root() -> Path:
    """``$SPRAYPATH_WORKSPACE`` if set, else ``~/.spraypath/workspace``."""
    env = os.environ.get("SPRAYPATH_WORKSPACE")
    return Path(env).expanduser() if env else Path.home() / ".spraypath" / "workspace"


class SavedSession:
    """A session as read back from disk."""

    def __init__(self, session_id: str, state: MapState, settings: dict[str, Any], saved_at: float) -> None:
        self.session_id = session_id
        self.state = state
        self.settings = settings
        self.saved_at = saved_at


class Workspace:
    """The autosave folder. ``save(session)`` schedules a write; ``load(sid)`` reads one back."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root).expanduser()
        try:
            self.root.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OSError(f"cannot create the workspace folder {self.root}: {exc.strerror or exc}") from None
        if not os.access(self.root, os.W_OK):
            raise OSError(f"the workspace folder {self.root} is not writable")
        self._cv = threading.Condition()
        self._queue: dict[str, tuple[Session, int]] = {}
        self._writing = 0
        self._revision: dict[str, int] = {}
        self.errors: list[str] = []
        self._thread = threading.Thread(target=self._loop, name="workspace-autosave", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------------ paths
    def session_dir(self, session_id: str) -> Path:
        if not _SID.match(session_id):
            raise ValueError(f"bad session id {session_id!r}")
        return self.root / session_id

    def sessions(self) -> list[tuple[str, float]]:
        """``(session id, saved_at)`` of every saved session, newest first."""
        out = []
        for d in self.root.iterdir() if self.root.is_dir() else []:
            st = d / "state.json"
            if d.is_dir() and _SID.match(d.name) and st.is_file() and (d / "map.npz").is_file():
                try:
                    out.append((d.name, float(json.loads(st.read_text()).get("saved_at", st.stat().st_mtime))))
                except (OSError, ValueError):
                    continue
        return sorted(out, key=lambda t: -t[1])

    # ------------------------------------------------------------------ writing
    def save(self, session: Session) -> None:
        """Schedule an autosave of ``session`` (returns at once)."""
        with self._cv:
            rev = self._revision.get(session.id, 0) + 1
            self._revision[session.id] = rev
            self._queue[session.id] = (session, rev)
            self._cv.notify_all()

    def flush(self, timeout: float = 30.0) -> bool:
        """Wait until every scheduled write is on disk."""
        end = time.monotonic() + timeout
        with self._cv:
            while self._queue or self._writing:
                left = end - time.monotonic()
                if left <= 0:
                    return False
                self._cv.wait(left)
        return True

    def _loop(self) -> None:
        while True:
            with self._cv:
                while not self._queue:
                    self._cv.wait()
                sid, (session, rev) = next(iter(self._queue.items()))
                del self._queue[sid]
                self._writing += 1
            try:
                self.write_now(session, revision=rev)
            except Exception as exc:  # keep autosaving the others; report
                msg = f"autosave of session {sid} failed: {exc}"
                self.errors.append(msg)
                session.notify("Autosave failed", str(exc), "error")
            finally:
                with self._cv:
                    self._writing -= 1
                    self._cv.notify_all()

    def write_now(self, session: Session, *, revision: int = 0) -> Path:
        """Write ``session`` synchronously; returns its folder."""
        from core.io import save_map

        with session.lock:
            st = session.state
            plan = _plan_summary(session)
            settings = {
                "planner": session.planner,
                "auto_replan": session.auto_replan,
                "view": asdict(session.view),
                "params": {k: _params_dict(v) for k, v in session.params.items()},
            }
        d = self.session_dir(session.id)
        d.mkdir(parents=True, exist_ok=True)
        grid = st.grid
        meta = dict(grid.meta)
        if st.start is not None:
            meta["start"] = tuple(st.start)
        if st.goal is not None:
            meta["goal"] = tuple(st.goal)
        g = GridMap(grid.occupancy, resolution=grid.resolution, origin=grid.origin, name=grid.name, meta=meta,
                    unknown=grid.unknown, yaw_rad=grid.yaw_rad)
        tmp_map = d / "map.tmp.npz"
        save_map(g, tmp_map)
        os.replace(tmp_map, d / "map.npz")
        doc = {
            "session_id": session.id,
            "saved_at": time.time(),
            "revision": revision,
            "map_name": grid.name,
            "shape": [grid.height, grid.width],
            "obstacle_cells": int(grid.occupancy.sum()),
            "start": list(st.start) if st.start is not None else None,
            "goal": list(st.goal) if st.goal is not None else None,
            "obstacles": [o.to_dict() for o in st.obstacles],
            "settings": settings,
            "plan": plan,
        }
        tmp = d / "state.tmp.json"
        tmp.write_text(json.dumps(doc, indent=1))
        os.replace(tmp, d / "state.json")
        return d

    # ------------------------------------------------------------------ reading
    def load(self, session_id: str) -> SavedSession | None:
        """The saved session ``session_id``, or None if there is none (or it is unreadable)."""
        from core.io import load_map

        try:
            d = self.session_dir(session_id)
        except ValueError:
            return None
        if not (d / "map.npz").is_file() or not (d / "state.json").is_file():
            return None
        try:
            doc = json.loads((d / "state.json").read_text())
            grid = load_map(d / "map.npz")
        except (OSError, ValueError) as exc:
            self.errors.append(f"cannot restore session {session_id}: {exc}")
            return None
        for k in ("format", "source", "native"):
            grid.meta.pop(k, None)

        def cell(v):
            return (int(v[0]), int(v[1])) if v is not None else None

        start, goal = cell(doc.get("start")), cell(doc.get("goal"))
        if start is not None and not grid.is_free(start):
            start = None
        if goal is not None and not grid.is_free(goal):
            goal = None
        obs = []
        for o in doc.get("obstacles", []):
            try:
                obs.append(PlacedObstacle.from_dict(o))
            except (TypeError, ValueError, KeyError):
                continue
        return SavedSession(session_id, MapState(grid, start, goal, tuple(obs)), doc.get("settings", {}), float(doc.get("saved_at", 0.0)))


def _plan_summary(session: Session) -> dict[str, Any] | None:
    """What the last plan was (for people and test hooks; plans are recomputed, not restored)."""
    out = session.plan
    if out is None:
        return None
    p = getattr(out, "final_path_m", None)
    return {
        "count": session.plan_count,
        "planner": out.planner,
        "success": bool(out.success),
        "reason": out.reason,
        "elapsed_s": float(out.elapsed_s),
        "final_points": 0 if p is None else int(len(p)),
        "length_m": float(out.result.metrics.length_m) if out.result is not None and out.success else None,
    }


def _params_dict(p: Any) -> Any:
    try:
        return asdict(p)
    except TypeError:
        return None
