"""Autosave: every session's map and settings live in a folder, so a restart loses nothing.

Layout under the workspace root (default ``~/.spraypath/workspace``, ``--workspace DIR``)::

    <root>/<session id>/map-<revision>.npz   the edited map (core.io native format; start/goal in meta)
    <root>/<session id>/state.json           the manifest: which map file, start, goal, placed
                                             obstacles, planner, view, owner, saved_at, revision

A browser tab keeps its session *secret* in localStorage; the session id is derived from it
(:func:`studio.session.session_id_from_secret`), so a reload or a server restart brings the same
tab back to the same folder, and no other tab can claim it.

Durability: a save writes the new map file (temporary name, fsync, rename), then the manifest
(temporary name, fsync, rename, fsync of the folder), and only then deletes the previous map file.
``state.json`` is the commit point: a crash at any moment leaves a manifest naming a complete map
file that matches it. Stray temporary files are removed when the workspace opens.

Writes run on one dispatcher thread, newest request per session wins (a burst of edits on a
2000 x 2000 map costs one write, not one per edit). Each write runs on its own thread with a time
limit: a session whose save hangs (a pathological map) is reported and skipped, and every other
session keeps saving. ``flush()`` waits for the queue.

A folder whose files cannot be read back (``state.json`` not an object, fields of the wrong type,
a garbage map) makes :meth:`Workspace.load` raise :class:`BadWorkspace`; the app then moves it
aside with :meth:`Workspace.set_aside` (kept, renamed ``<id>.broken-<time>``) and says so.
"""

from __future__ import annotations

import dataclasses
import hmac
import json
import math
import os
import re
import secrets
import shutil
import threading
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any


from .session import MapState, PlacedObstacle, Session, secret_digest

from spraypath.core.io.atomic import _fsync_dir  # the one durable-rename helper

__all__ = ["Workspace", "default_workspace_root", "SavedSession", "BadWorkspace"]

_SID = re.compile(r"^[A-Za-z0-9_-]{4,64}$")
_MAP_FILE = re.compile(r"^map(-[A-Za-z0-9]{1,40})?\.npz$")


def default_workspace_root() -> Path:
    """``$SPRAYPATH_WORKSPACE`` if set, else ``~/.spraypath/workspace``."""
    env = os.environ.get("SPRAYPATH_WORKSPACE")
    return Path(env).expanduser() if env else Path.home() / ".spraypath" / "workspace"


class BadWorkspace(ValueError):
    """A saved session's files exist but cannot be restored; the message says why."""


class SavedSession:
    """A session as read back from disk."""

    def __init__(self, session_id: str, state: MapState, settings: dict[str, Any], saved_at: float,
                 owner: str | None = None, share_digests: list[str] | None = None) -> None:
        self.session_id = session_id
        self.state = state
        self.settings = settings
        self.saved_at = saved_at
        self.owner = owner
        self.share_digests = list(share_digests or [])
        self.opened_share: str | None = None
        """Digest of the share link this session was copied from (a reload keeps the copy)."""


def _fsync_file(p: Path) -> None:
    with open(p, "rb+") as f:
        os.fsync(f.fileno())


class _SaveRaced(Exception):
    """A save committed while :meth:`Workspace.load` read; read again."""


def _is_cell(v: Any) -> bool:
    return (isinstance(v, (list, tuple)) and len(v) == 2
            and all(isinstance(x, int) and not isinstance(x, bool) for x in v))


class Workspace:
    """The autosave folder. ``save(session)`` schedules a write; ``load(sid)`` reads one back."""

    def __init__(self, root: str | Path, *, save_timeout_s: float = 60.0) -> None:
        self.root = Path(root).expanduser()
        try:
            self.root.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OSError(f"cannot create the workspace folder {self.root}: {exc.strerror or exc}") from None
        if not os.access(self.root, os.W_OK):
            raise OSError(f"the workspace folder {self.root} is not writable")
        self.save_timeout_s = float(save_timeout_s)
        """Time limit of one session's save [s]; a slower save is reported and the others go on."""
        self._cv = threading.Condition()
        self._queue: dict[str, tuple[Session, int]] = {}
        self._busy: set[str] = set()
        self._stuck: set[str] = set()
        self._writing = 0
        self._revision: dict[str, int] = {}
        self.errors: list[str] = []
        self.removed_tmp = self._clean_tmp()
        """Stray temporary files removed when the workspace opened (left by a crash)."""
        self._thread = threading.Thread(target=self._loop, name="workspace-autosave", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------------ paths
    def session_dir(self, session_id: str) -> Path:
        if not isinstance(session_id, str) or not _SID.match(session_id):
            raise ValueError(f"bad session id {session_id!r}")
        return self.root / session_id

    def map_path(self, session_id: str) -> Path:
        """The map file the committed ``state.json`` of ``session_id`` names."""
        d = self.session_dir(session_id)
        try:
            doc = json.loads((d / "state.json").read_text())
            name = doc.get("map_file", "map.npz") if isinstance(doc, dict) else "map.npz"
        except (OSError, ValueError):
            name = "map.npz"
        return d / (name if isinstance(name, str) and _MAP_FILE.match(name) else "map.npz")

    def _clean_tmp(self) -> list[Path]:
        out = []
        try:
            dirs = [d for d in self.root.iterdir() if d.is_dir() and _SID.match(d.name)]
        except OSError:
            return out
        for d in dirs:
            try:
                for f in d.iterdir():
                    if f.is_file() and (f.name.endswith(".tmp") or ".tmp." in f.name):
                        f.unlink()
                        out.append(f)
            except OSError:
                continue
        return out

    def _read_doc(self, d: Path) -> dict[str, Any] | None:
        try:
            doc = json.loads((d / "state.json").read_text())
        except (OSError, ValueError, RecursionError):
            return None
        return doc if isinstance(doc, dict) else None

    def sessions(self, owner: str | None) -> list[tuple[str, float]]:
        """``(session id, saved_at)`` of the saved sessions of browser ``owner`` (a
        :func:`studio.session.secret_digest`), newest first. ``owner=None`` lists none."""
        if not owner:
            return []
        out = []
        try:
            dirs = list(self.root.iterdir())
        except OSError:
            return []
        for d in dirs:
            if not (_SID.match(d.name) and d.is_dir()):
                continue
            doc = self._read_doc(d)
            if doc is None or not isinstance(doc.get("owner"), str) or not hmac.compare_digest(doc["owner"], owner):
                continue
            ts = doc.get("saved_at")
            out.append((d.name, float(ts) if isinstance(ts, (int, float)) and math.isfinite(ts) else 0.0))
        return sorted(out, key=lambda t: -t[1])

    def share_matches(self, session_id: str, token: str) -> bool:
        """True if ``token`` is a share token handed out for ``session_id``."""
        try:
            d = self.session_dir(session_id)
        except ValueError:
            return False
        doc = self._read_doc(d)
        shares = doc.get("shares") if doc else None
        if not isinstance(shares, list):
            return False
        want = secret_digest(token)
        return any(isinstance(s, str) and hmac.compare_digest(s, want) for s in shares)

    def set_aside(self, session_id: str, reason: str) -> Path:
        """Move a session folder that cannot be restored out of the way (kept for the user);
        returns its new path. The new name is not a session id, so it is never loaded again."""
        d = self.session_dir(session_id)
        dest = self.root / f"{session_id}.broken-{time.strftime('%Y%m%d-%H%M%S')}-{secrets.token_hex(2)}"
        os.replace(d, dest)
        try:
            (dest / "WHY.txt").write_text(f"spraypath set this workspace aside: {reason}\n")
        except OSError:
            pass
        return dest

    # ------------------------------------------------------------------ writing
    def save(self, session: Session) -> None:
        """Schedule an autosave of ``session`` (returns at once)."""
        with self._cv:
            rev = self._revision.get(session.id, 0) + 1
            self._revision[session.id] = rev
            self._queue[session.id] = (session, rev)
            self._cv.notify_all()

    def flush(self, timeout: float = 30.0) -> bool:
        """Wait until every scheduled write is on disk (False on timeout or a stuck save)."""
        end = time.monotonic() + timeout
        with self._cv:
            while self._queue or self._writing:
                left = end - time.monotonic()
                if left <= 0:
                    return False
                self._cv.wait(left)
        return True

    @property
    def stuck(self) -> set[str]:
        """Sessions whose save is past its time limit (still running on its own thread)."""
        with self._cv:
            return set(self._stuck)

    def _next(self) -> tuple[str, Session, int] | None:
        for sid, (session, rev) in self._queue.items():
            if sid not in self._busy:
                del self._queue[sid]
                return sid, session, rev
        return None

    def _loop(self) -> None:
        while True:
            with self._cv:
                while (item := self._next()) is None:
                    self._cv.wait()
                sid, session, rev = item
                self._busy.add(sid)
                self._writing += 1
            done = threading.Event()

            def job(sid: str = sid, session: Session = session, rev: int = rev, done: threading.Event = done) -> None:
                try:
                    self.write_now(session, revision=rev)
                except Exception as exc:  # keep autosaving the others; report
                    self.errors.append(f"autosave of session {sid} failed: {exc}")
                    session.notify("Autosave failed", str(exc) or type(exc).__name__, "error")
                finally:
                    with self._cv:
                        self._busy.discard(sid)
                        self._stuck.discard(sid)
                        self._writing -= 1
                        self._cv.notify_all()
                    done.set()

            threading.Thread(target=job, name=f"autosave-{sid}", daemon=True).start()
            if not done.wait(self.save_timeout_s):
                with self._cv:
                    self._stuck.add(sid)
                self.errors.append(f"autosave of session {sid} took over {self.save_timeout_s:g} s; other sessions go on")
                session.notify("Autosave is stuck",
                               f"Saving this workspace took over {self.save_timeout_s:g} s; your edits may not be saved.", "error")

    def write_now(self, session: Session, *, revision: int = 0) -> Path:
        """Write ``session`` synchronously (map file, then the ``state.json`` manifest); returns its folder."""
        from spraypath.core.io import save_map

        with session.lock:
            st = session.state
            plan = _plan_summary(session)
            settings = {
                "planner": session.planner,
                "auto_replan": session.auto_replan,
                "view": asdict(session.view),
                "params": {k: _params_dict(v) for k, v in session.params.items()},
            }
            owner = session.owner
            shares = list(session.share_digests)
            opened_share = session.extras.get("opened_share")
        d = self.session_dir(session.id)
        d.mkdir(parents=True, exist_ok=True)
        grid = st.grid
        meta = dict(grid.meta)
        if st.start is not None:
            meta["start"] = tuple(st.start)
        if st.goal is not None:
            meta["goal"] = tuple(st.goal)
        g = dataclasses.replace(grid, meta=meta)  # keeps unknown cells and the origin yaw
        tag = f"{int(revision)}{secrets.token_hex(3)}"
        map_name = f"map-{tag}.npz"
        tmp_map = d / f"map-{tag}.tmp.npz"
        save_map(g, tmp_map)
        _fsync_file(tmp_map)
        os.replace(tmp_map, d / map_name)
        doc = {
            "session_id": session.id,
            "map_file": map_name,
            "owner": owner,
            "shares": shares,
            "opened_share": opened_share if isinstance(opened_share, str) else None,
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
        tmp = d / "state.json.tmp"
        with open(tmp, "w") as f:
            f.write(json.dumps(doc, indent=1))
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, d / "state.json")  # the commit point
        _fsync_dir(d)
        for old in d.iterdir():  # previous map files: no manifest names them any more
            if old.name != map_name and _MAP_FILE.match(old.name):
                try:
                    old.unlink()
                except OSError:
                    pass
        return d

    # ------------------------------------------------------------------ reading
    def load(self, session_id: str) -> SavedSession | None:
        """The saved session ``session_id``; None if there is none. Raises :class:`BadWorkspace`
        (naming what is wrong) if its files exist but cannot be restored.

        A save may commit while this reads: the ``state.json`` read first can name a map file that
        the save then deletes. So a missing or unreadable map file is only an error when
        ``state.json`` still names it on a second look; otherwise the read starts again."""
        for _ in range(4):
            try:
                return self._load_once(session_id)
            except _SaveRaced:
                continue
        return self._load_once(session_id, final=True)

    def _load_once(self, session_id: str, *, final: bool = False) -> SavedSession | None:
        from spraypath.core.io import load_map

        try:
            d = self.session_dir(session_id)
        except ValueError:
            return None
        if not (d / "state.json").is_file():
            return None
        try:
            doc = json.loads((d / "state.json").read_text())
        except (OSError, ValueError, RecursionError) as exc:
            raise BadWorkspace(f"state.json is not readable JSON ({type(exc).__name__})") from None
        if not isinstance(doc, dict):
            raise BadWorkspace(f"state.json holds a {type(doc).__name__}, not an object")
        map_file = doc.get("map_file", "map.npz")
        if not isinstance(map_file, str) or not _MAP_FILE.match(map_file):
            raise BadWorkspace("state.json names no valid map file")
        for key, ok in (
            ("start", lambda v: v is None or _is_cell(v)),
            ("goal", lambda v: v is None or _is_cell(v)),
            ("obstacles", lambda v: isinstance(v, list) and all(isinstance(o, dict) for o in v)),
            ("settings", lambda v: isinstance(v, dict)),
            ("saved_at", lambda v: isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)),
            ("owner", lambda v: v is None or isinstance(v, str)),
            ("shares", lambda v: isinstance(v, list) and all(isinstance(s, str) for s in v)),
            ("opened_share", lambda v: v is None or isinstance(v, str)),
        ):
            if key in doc and not ok(doc[key]):
                raise BadWorkspace(f"state.json field {key!r} has the wrong type ({type(doc[key]).__name__})")
        def raced() -> bool:  # did a save commit a new map file meanwhile?
            try:
                again = json.loads((d / "state.json").read_text())
            except (OSError, ValueError, RecursionError):
                return False
            return not final and isinstance(again, dict) and again.get("map_file", "map.npz") != map_file

        if not (d / map_file).is_file():
            if raced():
                raise _SaveRaced
            raise BadWorkspace(f"the map file {map_file} is missing")
        try:
            grid = load_map(d / map_file)
        except Exception as exc:  # a garbage file: any error of any reader
            if raced():
                raise _SaveRaced from None
            msg = str(exc).replace(str(d) + os.sep, "")
            raise BadWorkspace(f"the map file {map_file} is not readable: {msg[:200]}") from None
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
        saved = SavedSession(session_id, MapState(grid, start, goal, tuple(obs)), doc.get("settings", {}),
                             float(doc.get("saved_at", 0.0)), doc.get("owner"), doc.get("shares", []))
        saved.opened_share = doc.get("opened_share")
        return saved

    def remove(self, session_id: str) -> None:
        """Delete a saved session (tests and tools)."""
        shutil.rmtree(self.session_dir(session_id), ignore_errors=True)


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
