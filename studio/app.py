"""The studio server: one viser server, one :class:`Session` per browser tab.

``StudioApp(map_spec, host=..., port=..., workspace=...)`` loads the map (raising ValueError for
a bad one before anything starts), starts viser on ``host:port`` (127.0.0.1 unless told
otherwise) and, for every tab that connects:

1. finds its session id (kept in the tab's localStorage) and restores that session from the
   workspace, or starts a new one from the command-line map;
2. builds the tab's own GUI (``client.gui``: a toolbar, then one tab per panel of
   :mod:`studio.panels`) and scene (``client.scene`` drawn by a :class:`SceneLayer`);
3. wires the editing gestures (click, modifier drags, rectangle selects) to session edits, and
   session events to autosave, re-plan-on-edit, the toolbar and notifications.

All gesture handling for a tab runs on that tab's own single-thread executor, so edits apply in
the order they were made and never block viser's event loop; planning runs on the tab's
:class:`PlanWorker`.
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import re
import sys
import threading
import time
import traceback
import uuid
from dataclasses import fields, is_dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, cast

import numpy as np

from spraypath.core.grid import GridMap

from . import live
from . import panels as panel_registry
from .scene.geometry import CameraModel, brush_cells, line_cells, ray_floor_point, ray_to_cell, rect_select_cells
from .edit_queue import EditQueue
from .plan_service import PlanWorker, planner_choices
from .scene.camera import frame_camera
from .scene.layers import SceneLayer, setup_lighting
from .guard import (
    ConnectionGate, MessageGuard, OneAtATime, RateLimited, UploadBudget, UploadGate, UploadLimits, disable_share_tunnel,
    gate_form_dirty, gate_gui_updates, guarded_serve, is_loopback_host, new_token,
)
from .mapfiles import MAX_UPLOAD_BYTES
from .session import (
    MODES, MapState, Session, default_endpoints, is_secret, new_secret, secret_digest, session_id_from_secret,
)
from .workspace import BadWorkspace, SavedSession, Workspace, default_workspace_root

if TYPE_CHECKING:
    from typing import NotRequired, TypedDict

    from viser import ClientHandle, GuiApi
    from viser._messages import HotkeyKey, KeyModifier, LiteralColor

    class _Claim(TypedDict):
        """Which session a newly connected tab gets (:meth:`StudioApp._claim_session`)."""

        sid: NotRequired[str]
        saved: SavedSession | None
        owner: str
        notice: tuple[str, str] | None

__all__ = ["StudioApp", "STORAGE_KEY", "BROWSER_KEY"]

STORAGE_KEY = "spraypath-session"
"""localStorage key under which a browser tab keeps its session secret (the id is derived from it)."""
BROWSER_KEY = "spraypath-browser"
"""localStorage key of the browser's own secret: which saved workspaces this browser may list."""

_TOKEN = re.compile(r"^[A-Za-z0-9_-]{16,128}$")

_LEVEL_COLOUR: dict[str, LiteralColor] = {"info": "blue", "warning": "yellow", "error": "red"}


def _restore_params(settings: dict) -> dict[str, Any]:
    """Params objects from their saved dicts, for the planners the core offers now."""
    out: dict[str, Any] = {}
    from spraypath.core.robot import RobotParams
    from spraypath.core.safety.profile import SafetyParams

    saved = settings.get("params") if isinstance(settings, dict) else None
    if not isinstance(saved, dict):
        return out
    for cls in [c.params_cls for c in planner_choices().values()] + [RobotParams, SafetyParams]:
        if cls is None or cls.__name__ not in saved or not isinstance(saved[cls.__name__], dict):
            continue
        try:
            out[cls.__name__] = _build(cls, saved[cls.__name__])
        except (TypeError, ValueError):
            continue
    return out


def _view_value_ok(view: Any, key: str, value: Any) -> bool:
    """A saved view setting is restored only if the setting exists and the value has its type."""
    if key.startswith("_") or not hasattr(view, key):
        return False
    default = type(view)().__getattribute__(key)
    if isinstance(default, bool) or (key == "roof"):
        return isinstance(value, bool) or (key == "roof" and value is None)
    if isinstance(default, float):
        return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and 0 <= value <= 100
    return False


def _build(cls: type, d: dict) -> Any:
    kw = {}
    for f in fields(cls):
        if f.name not in d:
            continue
        v = d[f.name]
        default = getattr(cls(), f.name)
        if is_dataclass(default) and isinstance(v, dict):
            v = _build(type(default), v)
        elif isinstance(default, tuple) and isinstance(v, list):
            v = tuple(v)
        kw[f.name] = v
    return cls(**kw)


class StudioApp:
    """The running studio. ``app.url`` is where to point a browser; ``app.stop()`` ends it.

    Security (SECURITY.md): every HTTP request and websocket handshake passes a
    :class:`studio.guard.ConnectionGate` (Host, Origin, and the access ``token`` when not on
    loopback); every websocket message passes a :class:`studio.guard.MessageGuard` (size, type,
    fields, no expanding structures) before viser decodes it; every GUI value a tab sends is
    checked against its control, and refusals are logged and told at a bounded rate; uploads are
    capped by declared size, time and a memory and disk budget across tabs (``upload_limits``,
    derived from ``max_upload_bytes`` unless given); one Plan press runs at a time per tab; the
    share tunnel is off; a tab reclaims only the session whose secret its browser holds; the
    workspace folder is locked against a second studio.
    """

    def __init__(
        self,
        map_spec: str | None = None,
        *,
        host: str = "127.0.0.1",
        port: int = 8080,
        workspace: str | Path | None = None,
        autosave: bool = True,
        verbose: bool = True,
        plan_on_connect: bool | None = None,
        process_threshold_cells: int = 0,
        session_lookup_timeout_s: float = 3.0,
        token: str | None = None,
        allowed_hosts: tuple[str, ...] = (),
        max_upload_bytes: int = MAX_UPLOAD_BYTES,
        upload_timeout_s: float = 120.0,
        save_timeout_s: float = 60.0,
        map_options: dict | None = None,
        upload_limits: UploadLimits | None = None,
    ) -> None:
        from spraypath.core.io import load_map

        if token is not None and not _TOKEN.match(token):
            raise ValueError("--token must be 16 to 128 characters from A-Z, a-z, 0-9, '-' and '_'")
        self.explicit_map = map_spec is not None
        if map_spec is None:
            from spraypath.core.assets import DEFAULT_MAP, asset_path

            map_spec = str(asset_path(DEFAULT_MAP))
        self.map_spec = str(map_spec)
        self.map_options: dict = dict(map_options or {})  # the Map tab re-reads the map file with them
        # a bad map fails here, before the server starts; map_options: load_map's map_topic/map_time_s (bags)
        from .scanfiles import open_scan_spec

        self.initial_scan = open_scan_spec(self.map_spec, resolution_m=self.map_options.get("resolution"))
        """The 3-D scan ``map_spec`` names (the Scan tab draws it), or None."""
        self.initial_grid: GridMap = (self.initial_scan.grid if self.initial_scan is not None
                                      else load_map(self.map_spec, **(map_options or {})))
        if self.initial_scan is not None:
            self.initial_scan.warm()  # its drawing mesh and thickness, before the first tab asks
        for k in ("format", "source"):
            self.initial_grid.meta.pop(k, None)
        self.workspace: Workspace | None = (  # locked: a second studio on this folder fails here (WorkspaceInUse)
            Workspace(workspace or default_workspace_root(), save_timeout_s=save_timeout_s, exclusive=True)
            if autosave else None
        )
        if plan_on_connect is None:  # test hook: SPRAYPATH_STUDIO_INITIAL_PLAN=0 opens tabs unplanned
            plan_on_connect = os.environ.get("SPRAYPATH_STUDIO_INITIAL_PLAN", "1") != "0"
        self.plan_on_connect = plan_on_connect
        self.process_threshold_cells = int(process_threshold_cells)
        self.session_lookup_timeout_s = float(session_lookup_timeout_s)
        self.max_upload_bytes = int(max_upload_bytes)
        self.upload_timeout_s = float(upload_timeout_s)
        self.upload_budget = UploadBudget(upload_limits or UploadLimits.for_upload_cap(self.max_upload_bytes))
        """Bytes all tabs' uploads hold in memory and on disk (SECURITY.md)."""
        self.message_guard = MessageGuard()
        """Checks every websocket message before viser decodes it."""
        self.started_s = time.time()
        self.sessions: dict[int, Session] = {}
        """Live sessions by viser client id."""
        self._live_ids: set[str] = set()
        self._lock = threading.Lock()
        self._stopping = threading.Event()
        self.final_save_errors: list[str] = []
        """Why the saves :meth:`stop` made failed (empty: all on disk)."""
        self.connect_hooks: list[Callable[[Session], None]] = []
        """Extensions: called with each new session after its GUI and scene are built."""

        self.host = host
        self.requested_port = int(port)
        self.token: str | None = token if token is not None else (None if is_loopback_host(host) else new_token())
        """Access token required in every URL (``/t/<token>/``); None on loopback without ``--token``."""
        self.gate = ConnectionGate(host, token=self.token, extra_hosts=tuple(allowed_hosts))
        try:
            self.server = self._start_server(host, int(port))
        except BaseException:
            if self.workspace is not None:
                self.workspace.close()  # the folder's lock goes with the failed start
            raise
        self._harden_server()
        self.server.gui.configure_theme(
            control_width="large", show_share_button=False, brand_color=(214, 140, 30), dark_mode=True,
        )
        setup_lighting(self.server.scene)
        self.server.scene.world_axes.visible = False
        frame_camera(self.server.initial_camera, self.initial_grid)
        self.server.on_client_connect(self._on_connect)
        self.server.on_client_disconnect(self._on_disconnect)
        self._reaper = threading.Thread(target=self._reap_loop, name="studio-upload-reaper", daemon=True)
        self._reaper.start()

    def _harden_server(self) -> None:
        """Take out the viser relays a tab could abuse and bind the message guard to each tab."""
        ws = self.server._websock_server
        disable_share_tunnel(self.server)
        gate_form_dirty(self.server.gui, ws._incoming_handlers)
        self.message_guard.server_handlers = ws._incoming_handlers

        def bind(conn: Any) -> None:  # runs before viser reads the tab's first message
            live = ws._live_connections.get(conn.client_id)
            if live is not None:
                self.message_guard.bind(live, conn._incoming_handlers)

        ws.on_client_connect(bind)

    def _start_server(self, host: str, port: int) -> Any:
        """A viser server behind :attr:`gate`. An address that cannot be bound raises OSError at
        once (one line); only "address in use" moves on to the next port."""
        import viser

        box: dict[str, Any] = {}
        done = threading.Event()

        def make() -> None:
            try:
                box["server"] = viser.ViserServer(host=host, port=port, label="spraypath studio", verbose=False)
            except BaseException as exc:  # reported below
                box["error"] = exc
            finally:
                done.set()

        out = io.StringIO()
        with guarded_serve(self.gate, message_guard=self.message_guard), \
                contextlib.redirect_stdout(out):  # we print our own one-line URL
            threading.Thread(target=make, name="studio-viser-start", daemon=True).start()
            while not done.wait(0.05):
                if self.gate.bind_failed.is_set():
                    break
        if self.gate.bind_failed.is_set() and "server" not in box:
            exc = self.gate.bind_error
            if exc is None:
                why = "unknown error"
            elif isinstance(exc.errno, int) and exc.errno > 0:
                why = os.strerror(exc.errno)
            else:
                why = exc.strerror or str(exc) or type(exc).__name__
            raise OSError(f"cannot listen on {host}:{port}: {why}")
        if "error" in box:
            raise box["error"]
        return box["server"]

    # ------------------------------------------------------------------ lifecycle
    @property
    def port(self) -> int:
        return self.server.get_port()

    @property
    def port_note(self) -> str:
        """"" or why the port differs from the one asked for (it was in use)."""
        if self.requested_port and self.port != self.requested_port:
            used = sorted(set(self.gate.ports_in_use))
            taken = ", ".join(str(p) for p in used) if used else str(self.requested_port)
            return f"port {taken} in use; serving on port {self.port} instead"
        return ""

    @property
    def public_host(self) -> str:
        """The host name a browser should use: the bound address, or this machine's name for a
        wildcard bind (``0.0.0.0``)."""
        h = self.host
        if h in ("0.0.0.0", "", "::"):
            import socket

            h = socket.gethostname() or "localhost"
        return h

    @property
    def url(self) -> str:
        host = self.public_host
        if ":" in host and not host.startswith("["):
            host = f"[{host}]"
        base = f"http://{host}:{self.port}"
        return base + (f"/t/{self.token}/" if self.token else "")

    def stop(self) -> bool:
        """Save every session, stop the server and release the workspace. Returns False if a
        final save failed or did not finish in time; :attr:`final_save_errors` says which."""
        self._stopping.set()
        with self._lock:
            sessions = list(self.sessions.values())
        n_errors = len(self.workspace.errors) if self.workspace is not None else 0
        for s in sessions:
            if s.worker is not None:
                s.worker.stop()
            if self.workspace is not None:
                self.workspace.save(s)
        if self.workspace is not None:
            flushed = self.workspace.flush(60.0)
            self.final_save_errors = list(self.workspace.errors[n_errors:])
            if not flushed:
                self.final_save_errors.append("a save did not finish within 60 s")
        with contextlib.redirect_stdout(io.StringIO()):
            self.server.stop()
        if self.workspace is not None:
            self.workspace.close()
        return not self.final_save_errors

    def _reap_loop(self) -> None:
        while not self._stopping.wait(1.0):
            with self._lock:
                gates = [s.extras.get("upload_gate") for s in self.sessions.values()]
                limits = [r for s in self.sessions.values() for r in s.extras.get("rate_limits", ())]
            for g in gates:
                if g is not None:
                    try:
                        g.reap()
                    except Exception:
                        traceback.print_exc()
            for r in limits + [self.message_guard.log]:  # report the counts of held-back log lines
                r.flush()

    def _refusal_reporter(self, holder: dict[str, Session]) -> tuple[Callable[[Any, str], None], list[RateLimited]]:
        """``refused(handle, why)`` for :func:`gate_gui_updates`: one log line and one notice per
        refusal, at most one line a second and a burst of 20 notices then one a second, each with
        the count of those held back (a tab sending 10 000 bad values writes a handful of lines)."""

        def log(ev: tuple[str, str], more: int) -> None:
            print(f"spraypath studio: refused a GUI value for {ev[0]!r}: {ev[1]}"
                  + (f" (and {more} more refused from this tab since the last report)" if more else ""),
                  file=sys.stderr, flush=True)

        def tell(ev: tuple[str, str], more: int) -> None:
            if "s" in holder:
                holder["s"].notify("Value refused", f"{ev[0]}: {ev[1]}" + (f" (and {more} more refused)" if more else ""),
                                   "warning")

        logs, notes = RateLimited(log, per_s=1.0, burst=1), RateLimited(tell, per_s=1.0, burst=20)

        def refused(handle: Any, why: str) -> None:
            label = getattr(handle._impl.props, "label", "") or "a control"
            logs((label, why))
            notes((label, why))

        return refused, [logs, notes]

    def _press_plan(self, session: Session) -> None:
        """The Plan button / Ctrl+Enter: one plan in flight per tab, presses meanwhile coalesce."""
        gate = session.extras.get("plan_gate")
        if gate is None:
            session.request_plan()
        else:
            gate.press()

    # ------------------------------------------------------------------ sessions
    def _storage(self, client: Any, key: str) -> Any:
        try:
            return client.local_storage.get_item(key, timeout=self.session_lookup_timeout_s)
        except Exception:
            return None

    def _claim_session(self, client: Any) -> _Claim:
        """Which session a newly connected tab gets.

        The browser keeps a session *secret* (``STORAGE_KEY``) and a browser secret
        (``BROWSER_KEY``). The session id is derived from the session secret, so a tab reclaims a
        saved workspace only by presenting its secret; a value that is not a secret, or the secret
        of a workspace another open tab holds, gets a new session (and a new secret). A saved
        workspace is restored unless an explicit MAP was given on the command line and it was
        saved before this run. A workspace that cannot be read is set aside (kept, renamed) and
        the tab is told so. Returns ``{"sid", "saved", "owner", "notice"}``."""
        secret = self._storage(client, STORAGE_KEY)
        browser = self._storage(client, BROWSER_KEY)
        if not is_secret(browser):
            browser = new_secret()
            with contextlib.suppress(Exception):
                client.local_storage.set_item(BROWSER_KEY, browser)
        out: _Claim = {"saved": None, "owner": secret_digest(browser), "notice": None}
        with self._lock:
            if is_secret(secret):
                sid = session_id_from_secret(secret)
                if sid not in self._live_ids:
                    self._live_ids.add(sid)
                    out["sid"] = sid
        if "sid" in out and self.workspace is not None:
            try:
                saved = self.workspace.load(out["sid"])
            except BadWorkspace as exc:
                out["notice"] = self._set_aside(out["sid"], str(exc))
                saved = None
            if saved is not None and (not self.explicit_map or saved.saved_at >= self.started_s):
                out["saved"] = saved
            elif saved is not None:  # kept under its id; this run's map gets a session of its own
                with self._lock:
                    self._live_ids.discard(out.pop("sid"))
        if "sid" not in out:
            secret = new_secret()
            with self._lock:
                out["sid"] = session_id_from_secret(secret)
                self._live_ids.add(out["sid"])
            with contextlib.suppress(Exception):
                client.local_storage.set_item(STORAGE_KEY, secret)
        return out

    def _set_aside(self, sid: str, why: str) -> tuple[str, str]:
        try:
            dest = self.workspace.set_aside(sid, why)  # type: ignore[union-attr]
            kept = f"it was set aside on the server as `{dest.name}`"
        except OSError as exc:
            kept = f"it could not be moved aside ({exc.strerror or exc})"
        print(f"spraypath studio: workspace {sid} not restored: {why}; {kept}", file=sys.stderr, flush=True)
        return ("Workspace not restored", f"Your saved workspace could not be read ({why}); {kept}. This tab starts from the default map.")

    def _claim_session_id(self, client: Any) -> tuple[str, bool]:
        """``(session id, restored?)`` (kept for callers of the earlier API)."""
        c = self._claim_session(client)
        return c["sid"], c["saved"] is not None

    def new_session(self, session_id: str | None = None, *, restore: bool = False,
                    saved: SavedSession | None = None) -> Session:
        """A session for a new tab: restored from ``saved`` (or, with ``restore``, from the
        workspace), or the command-line map."""
        if saved is None and restore and session_id and self.workspace is not None:
            try:
                saved = self.workspace.load(session_id)
            except BadWorkspace:
                saved = None
        if saved is not None:
            session = Session(saved.state, session_id=session_id)
            st = saved.settings or {}
            if isinstance(st.get("planner"), str) and st["planner"] in planner_choices():
                session.planner = st["planner"]
            if isinstance(st.get("auto_replan"), bool):
                session.auto_replan = st["auto_replan"]
            view = st.get("view")
            for k, v in (view.items() if isinstance(view, dict) else ()):
                if _view_value_ok(session.view, k, v):
                    setattr(session.view, k, v)
            session.params.update(_restore_params(st))
            session.extras["restored_from"] = saved.saved_at
            session.owner = saved.owner
            session.share_digests = list(saved.share_digests)
        else:
            grid = self.initial_grid
            s, g = default_endpoints(grid)
            session = Session(MapState(grid, s, g), session_id=session_id)
            if "pipeline" in planner_choices():
                session.planner = "pipeline"
        session.app = self
        session.workspace = self.workspace
        return session

    def _on_connect(self, client: Any) -> None:
        try:
            self._setup_client(client)
        except Exception:
            traceback.print_exc()
            try:
                client.add_notification("Studio error", "This tab could not be set up; see the server log.", color="red")
            except Exception:
                pass

    def _request_of(self, client: Any) -> Any:
        """The websocket handshake request of ``client`` (path and headers), or None."""
        conn = getattr(self.server, "_websock_server", None)
        conn = getattr(conn, "_live_connections", {}).get(client.client_id) if conn is not None else None
        return getattr(conn, "request", None)

    def _open_share(self, share: str) -> tuple[SavedSession | None, str]:
        sid, _, token = share.partition(".")
        if self.workspace is None or not token or not self.workspace.share_matches(sid, token):
            return None, "This share link is not valid (or the workspace is gone)."
        try:
            saved = self.workspace.load(sid)
        except BadWorkspace:
            saved = None
        return (saved, "") if saved is not None else (None, "The shared workspace could not be read.")

    def _setup_client(self, client: Any) -> None:
        conn = client.gui._websock_interface
        holder: dict[str, Session] = {}
        refused, rate_limits = self._refusal_reporter(holder)
        gate_gui_updates(client.gui, conn, refused)
        gate_form_dirty(client.gui, conn._incoming_handlers)
        account = self.upload_budget.account(str(client.client_id))
        upload_gate = UploadGate(
            client.gui, conn, max_bytes=self.max_upload_bytes, timeout_s=self.upload_timeout_s,
            notify=lambda title, body: holder["s"].notify(title, body, "error") if "s" in holder else None,
            account=account,
        )
        req = self._request_of(client)
        page = self.gate.parse_path(req.path) if req is not None else None
        claim = self._claim_session(client)
        try:
            self._setup_claimed(client, claim, page, req, holder, upload_gate)
            holder["s"].extras["rate_limits"] = rate_limits
        except BaseException:
            with self._lock:  # a tab that failed to set up must not keep its session locked
                self._live_ids.discard(claim["sid"])
                if self.sessions.get(client.client_id) is holder.get("s"):
                    self.sessions.pop(client.client_id, None)
            upload_gate.close()
            account.close()
            raise

    def _setup_claimed(self, client: Any, claim: _Claim, page: dict[str, str] | None, req: Any,
                       holder: dict[str, Session], upload_gate: UploadGate) -> None:
        sid = claim["sid"]
        shared_note = None
        saved = claim["saved"]
        share_digest = secret_digest(page["share"]) if page and page.get("share") else None
        if share_digest is not None and not (saved is not None and saved.opened_share == share_digest):
            shared, err = self._open_share(page["share"])  # type: ignore[index]
            if shared is not None:
                saved = SavedSession(sid, shared.state, shared.settings, time.time())
                shared_note = ("Shared workspace opened", "This tab holds your own copy of the shared workspace.")
            else:
                share_digest = None
                shared_note = ("Share link not opened", err)
        session = self.new_session(sid, saved=saved)
        session.owner = claim["owner"]
        if share_digest is not None:
            session.extras["opened_share"] = share_digest  # a reload of this link keeps this copy
        elif saved is not None and saved.opened_share:
            session.extras["opened_share"] = saved.opened_share
        if shared_note is not None:
            session.extras.pop("restored_from", None)
        holder["s"] = session
        session.extras["upload_gate"] = upload_gate
        session.extras["upload_account"] = upload_gate.account  # the Map panel's files count against it too
        session.extras.setdefault("cleanup", []).extend(
            [upload_gate.close] + ([upload_gate.account.close] if upload_gate.account is not None else []))
        host = req.headers.get("Host") if req is not None else None
        session.extras["base_url"] = (f"http://{host}" if host else self.url.rstrip("/").split("/t/")[0]) + (
            f"/t/{self.token}/" if self.token else "/")
        session.client = client
        session.gui = client.gui
        executor = EditQueue(name=f"edit-{sid}")  # a daemon: a stuck edit cannot hold the studio open
        session.extras["executor"] = executor
        session.worker = PlanWorker(session, process_threshold_cells=self.process_threshold_cells)
        worker = session.worker
        plan_gate = OneAtATime(session.request_plan, lambda t: worker.wait_idle(t), name=f"plan-press-{sid}")
        session.extras["plan_gate"] = plan_gate
        session.extras.setdefault("cleanup", []).append(plan_gate.close)
        layer = SceneLayer(client.scene, session, on_node=lambda h, kind: self._attach_drag(session, h, kind))
        session.layer = layer
        with self._lock:
            self.sessions[client.client_id] = session

        self._build_gui(session)
        live.attach(self, session)
        layer.draw_all()
        frame_camera(client.camera, session.grid)
        self._wire(session)
        for hook in list(self.connect_hooks):
            try:
                hook(session)
            except Exception:
                traceback.print_exc()
        if self.workspace is not None:
            self.workspace.save(session)
        if claim["notice"] is not None:
            session.notify(*claim["notice"], "warning")
        if shared_note is not None:
            session.notify(*shared_note, "info" if saved is not None else "warning")
        elif "restored_from" in session.extras:
            ts = time.strftime("%Y-%m-%d %H:%M", time.localtime(session.extras["restored_from"]))
            session.notify("Workspace restored", f"Your last map ({session.grid.name or 'unnamed'}, saved {ts}) is back.", "info")
        if self.plan_on_connect and session.start is not None and session.goal is not None:
            session.request_plan()
        session.extras["ready"] = time.time()

    def share_link(self, session: Session) -> str:
        """A new secret link that opens a copy of ``session``'s workspace in another browser."""
        token = new_secret()
        with session.lock:
            session.share_digests.append(secret_digest(token))
        if self.workspace is not None:
            self.workspace.save(session)
        return f"{session.extras.get('base_url', self.url.rstrip('/') + '/')}s/{session.id}.{token}"

    def _on_disconnect(self, client: Any) -> None:
        with self._lock:
            session = self.sessions.pop(client.client_id, None)
            if session is not None:
                self._live_ids.discard(session.id)
        if session is None:
            return
        session.extras["closed"] = True
        if session.worker is not None:
            session.worker.stop()
        if session.layer is not None:
            session.layer.close()
        if self.workspace is not None:
            self.workspace.save(session)
        for fn in session.extras.get("cleanup", []):
            try:
                fn()
            except Exception:
                pass
        ex = session.extras.get("executor")
        if ex is not None:
            ex.shutdown(wait=False)

    # ------------------------------------------------------------------ GUI
    def _build_gui(self, session: Session) -> None:
        gui = cast("GuiApi", session.gui)  # set by _setup_claimed, which builds the GUI
        tb: dict[str, Any] = {}
        session.extras["toolbar"] = tb
        tb["status"] = gui.add_markdown(self._status_text(session))
        tb["actions"] = gui.add_button_group("", ("Plan", "Cancel", "Undo", "Redo"))
        tb["progress"] = gui.add_progress_bar(0.0, animated=True, visible=False, color="orange")
        tb["plan_status"] = gui.add_markdown("", visible=False)

        def cancel(quiet: bool = False) -> None:
            gate = session.extras.get("plan_gate")
            queued = gate.drop_queued() if gate is not None else False  # a queued Plan press goes too
            if session.worker is not None and not session.worker.cancel() and not queued and not quiet:
                session.notify("Nothing to cancel", "No plan is running.", "info")

        cancels = OneAtATime(cancel, lambda _t: True, name=f"cancel-press-{session.id}")
        session.extras.setdefault("cleanup", []).append(cancels.close)

        @tb["actions"].on_click
        async def _(e) -> None:
            # On viser's event loop, and it never blocks: a flood of presses from one tab queues
            # nothing in viser's thread pool, which every tab's callbacks share. Plan and Cancel
            # presses coalesce (one in flight per tab), Undo and Redo go to the tab's edit queue.
            v = e.target.value
            if v == "Plan":
                self._press_plan(session)
            elif v == "Cancel":
                cancels.press()
            elif v == "Undo":
                self._run(session, session.undo)
            elif v == "Redo":
                self._run(session, session.redo)

        key: HotkeyKey
        mod: KeyModifier
        fn: Callable[[], Any]
        for label, key, mod, fn in (
            ("Undo", "Z", "cmd/ctrl", session.undo),
            ("Redo", "Z", "cmd/ctrl+shift", session.redo),
            ("Redo ", "Y", "cmd/ctrl", session.redo),
            ("Plan", "enter", "cmd/ctrl", lambda: self._press_plan(session)),
        ):
            async def trigger(_e: Any, f: Callable[[], Any] = fn) -> None:  # on the event loop, like the toolbar
                self._run(session, f)

            try:
                cmd = gui.add_command(label.strip(), hotkey=key, modifier=mod)
                cmd.on_trigger(trigger)
            except Exception:
                pass

        quiet_cancels = OneAtATime(lambda: cancel(quiet=True), lambda _t: True, name=f"escape-press-{session.id}")
        session.extras["cleanup"].append(quiet_cancels.close)

        async def escape(_e: Any) -> None:  # Escape cancels without a "nothing to cancel" notice
            quiet_cancels.press()

        try:
            esc = gui.add_command("Cancel planning", hotkey="escape")
            esc.on_trigger(escape)
        except Exception:
            pass

        found = panel_registry.discover()
        tabs_in_use = list(dict.fromkeys(list(panel_registry.TAB_ORDER) + [t for t, *_ in found]))
        group = gui.add_tab_group()
        built: dict[str, Any] = {}
        session.extras["panels"] = built
        session.extras["tabs"] = {}
        for tab_name in tabs_in_use:
            mods = [(o, n, m) for t, o, n, m in found if t == tab_name]
            tab = group.add_tab(tab_name, icon=panel_registry.TAB_ICONS.get(tab_name))
            session.extras["tabs"][tab_name] = tab
            with tab:
                if not mods:
                    gui.add_markdown(panel_registry.PLACEHOLDERS.get(tab_name, ""))
                for _o, name, module in mods:
                    try:
                        built[name] = module.build(session)
                    except Exception as exc:
                        traceback.print_exc()
                        gui.add_markdown(f"**Panel `{name}` failed to load:** {exc}")

    def _status_text(self, session: Session) -> str:
        g = session.grid
        wm, hm = g.size_m
        s = "none" if session.start is None else f"({session.start[0]}, {session.start[1]})"
        t = "none" if session.goal is None else f"({session.goal[0]}, {session.goal[1]})"
        name = (g.name or "unnamed map").replace("|", "/")
        return (
            f"**{name}** &nbsp;·&nbsp; {g.width} x {g.height} cells, {g.resolution:g} m/cell ({wm:g} x {hm:g} m)  \n"
            f"start {s} &nbsp;·&nbsp; goal {t} &nbsp;·&nbsp; {g.obstacle_fraction:.1%} walls &nbsp;·&nbsp; mode: {MODES[session.mode].lower()}"
        )

    # ------------------------------------------------------------------ wiring
    def _run(self, session: Session, fn: Callable[..., Any], *args: Any) -> None:
        """Run an edit on the session's own ordered executor."""
        ex = session.extras.get("executor")

        def job() -> None:
            try:
                fn(*args)
            except Exception as exc:
                traceback.print_exc()
                session.notify("Edit failed", str(exc), "error")

        if ex is None:
            job()
        else:
            try:
                ex.submit(job)
            except RuntimeError:  # executor shut down (tab closing)
                pass

    def _wire(self, session: Session) -> None:
        client = cast("ClientHandle", session.client)  # set by _setup_claimed, which wires the tab
        tb = session.extras["toolbar"]

        def on_notify(title: str, body: str = "", level: str = "info") -> None:
            if session.extras.get("closed"):
                return
            try:
                client.add_notification(title, body, color=_LEVEL_COLOUR.get(level, "blue"),
                                        auto_close_seconds=8.0 if level == "error" else 4.0)
            except Exception:
                pass

        session.on("notify", on_notify)

        def on_state(old: MapState, new: MapState, label: str) -> None:
            if session.extras.get("closed"):
                if self.workspace is not None:
                    self.workspace.save(session)
                return
            tb["status"].content = self._status_text(session)
            og, ng = old.grid, new.grid
            if og.shape != ng.shape or og.resolution != ng.resolution or og.origin != ng.origin:
                frame_camera(client.camera, ng)
            if self.workspace is not None:
                self.workspace.save(session)
            if session.auto_replan and new.start is not None and new.goal is not None:
                session.request_plan()
            elif session.plan is not None:
                tb["plan_status"].content = "_Map edited: the plan shown is stale; press Plan._"
                tb["plan_status"].visible = True

        session.on("state", on_state)
        session.on("mode", lambda mode: setattr(tb["status"], "content", self._status_text(session)))

        def on_status(status: str, message: str = "", progress: float | None = None) -> None:
            if session.extras.get("closed"):
                return
            running = status == "running"
            tb["progress"].visible = running
            if running:
                tb["progress"].value = 100.0 if progress is None else float(np.clip(progress * 100, 0, 100))
            icon = {"done": "✔", "failed": "✖", "cancelled": "■", "running": "…"}.get(status, "")
            tb["plan_status"].content = f"{icon} {message}" if message else ""
            tb["plan_status"].visible = bool(message)

        session.on("plan_status", on_status)

        def on_view(key: str, value: Any) -> None:
            if self.workspace is not None:
                self.workspace.save(session)

        session.on("view", on_view)
        session.on("plan", lambda outcome: self.workspace.save(session) if self.workspace is not None else None)

        sc = client.scene

        @sc.on_click()
        def _(e) -> None:
            self._run(session, self.handle_click, session, e.ray_origin, e.ray_direction)

        @sc.on_click(modifier="shift")
        def _(e) -> None:
            self._run(session, self.handle_brush_click, session, e.ray_origin, e.ray_direction, True)

        @sc.on_click(modifier="cmd/ctrl")
        def _(e) -> None:
            self._run(session, self.handle_brush_click, session, e.ray_origin, e.ray_direction, False)

        @sc.on_rect_select(modifier="cmd/ctrl+shift")
        def _(e) -> None:
            self._run(session, self.handle_rect, session, CameraModel.from_viser(e.client.camera), e.screen_min, e.screen_max, True)

        @sc.on_rect_select(modifier="alt")
        def _(e) -> None:
            self._run(session, self.handle_rect, session, CameraModel.from_viser(e.client.camera), e.screen_min, e.screen_max, False)

    def _attach_drag(self, session: Session, handle: Any, kind: str) -> None:
        if kind in ("start", "goal") or kind.startswith("placed/"):
            live.attach_marker_drag(session, handle, kind)
            return
        for mod, obstacle in (("shift", True), ("cmd/ctrl", False)):

            async def on_drag(e, obstacle=obstacle) -> None:
                cam = CameraModel.from_viser(e.client.camera)
                point = e.start_position if e.phase == "start" else e.end_position
                self._run(session, self.handle_stroke, session, e.phase, cam, point, obstacle)

            try:
                handle.on_drag("left", modifier=mod)(on_drag)
            except Exception:
                traceback.print_exc()

    # ------------------------------------------------------------------ gesture handlers (edit thread)
    def _cell_of_ray(self, session: Session, origin, direction) -> tuple[int, int] | None:
        layer = session.layer
        cell = ray_to_cell(session.grid, origin, direction, wall_height_m=layer.wall_height_m if layer else 0.0)
        if cell is not None and layer is not None and session.grid.occupancy[cell[1], cell[0]] and \
                layer.chunk_representation((cell[0] // layer.chunk_size, cell[1] // layer.chunk_size)) == "flat":
            cell = ray_to_cell(session.grid, origin, direction)  # a flat chunk's walls have no height: the floor cell
        return cell

    def handle_click(self, session: Session, origin, direction) -> None:
        """A plain click: the current mode's action at the clicked cell / floor point."""
        mode = session.mode
        if mode == "toggle":
            cell = self._cell_of_ray(session, origin, direction)
            if cell is not None:
                session.toggle(cell)
            return
        if mode in ("start", "goal"):
            cell = ray_to_cell(session.grid, origin, direction, wall_height_m=0.0)
            hit_wall = self._cell_of_ray(session, origin, direction)
            if hit_wall is not None and session.grid.occupancy[hit_wall[1], hit_wall[0]]:
                cell = hit_wall  # let _set_endpoint refuse it with a message
            if cell is not None:
                (session.set_start if mode == "start" else session.set_goal)(cell)
            return
        p = ray_floor_point(origin, direction)
        if p is None:
            return
        g = session.grid
        i: int | None  # a placed obstacle's index
        if mode == "moving" and session.pending_heading is not None and session.pending_heading < len(session.obstacles):
            i = session.pending_heading
            o = session.obstacles[i]
            d = p - o.xy
            if float(np.hypot(*d)) > 1e-6:
                session.update_obstacle(i, heading_rad=float(math.atan2(d[1], d[0])))
            session.pending_heading = None
            return
        if not (g.origin[0] <= p[0] <= g.origin[0] + g.size_m[0] and g.origin[1] <= p[1] <= g.origin[1] + g.size_m[1]):
            return
        if mode in ("moving", "unknown"):
            heading = 0.0
            if session.goal is not None:
                d = session.grid.cell_to_grid_m(session.goal) - p
                heading = float(math.atan2(d[1], d[0]))
            i = session.place_obstacle(mode, (float(p[0]), float(p[1])), heading_rad=heading)
            if mode == "moving" and i is not None:
                session.pending_heading = i
                session.notify("Moving obstacle placed", "Click again to aim it (its heading).", "info")
        elif mode == "erase_marker":
            i = session.nearest_obstacle(p, within_m=max(2 * session.obstacle_radius_m, 2 * g.resolution))
            if i is not None:
                session.remove_obstacle(i)

    def handle_brush_click(self, session: Session, origin, direction, obstacle: bool) -> None:
        cell = self._cell_of_ray(session, origin, direction)
        if cell is not None:
            session.paint(brush_cells(session.grid, np.array([cell]), session.brush_radius_cells), obstacle)

    def handle_rect(self, session: Session, cam: CameraModel, smin, smax, obstacle: bool) -> None:
        cells = rect_select_cells(session.grid, cam, smin, smax, wall_height_m=session.layer.wall_height_m if session.layer else 0.0)
        n = session.paint(cells, obstacle, label=f"{'fill' if obstacle else 'clear'} rectangle")
        if n == 0 and len(cells) == 0:
            session.notify("Rectangle outside the map", "Drag the rectangle over map cells.", "info")

    def handle_stroke(self, session: Session, phase: str, cam: CameraModel, point, obstacle: bool) -> None:
        st = session.extras.setdefault("stroke", {})
        origin = np.asarray(cam.position)
        d = np.asarray(point, dtype=np.float64) - origin
        n = float(np.linalg.norm(d))
        if n < 1e-12:
            return
        cell = self._cell_of_ray(session, origin, d / n)
        if phase == "start" or "id" not in st:
            st.clear()
            st["id"] = uuid.uuid4().hex
            st["last"] = None
        if cell is not None:
            last = st.get("last")
            centres = line_cells(last, cell) if last is not None else np.array([cell])
            session.paint(brush_cells(session.grid, centres, session.brush_radius_cells), obstacle,
                          label=f"{'paint' if obstacle else 'erase'} stroke", stroke=st["id"])
            st["last"] = cell
        if phase == "end":
            st.clear()
