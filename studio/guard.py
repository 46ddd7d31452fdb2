"""The studio's gates: who may connect, which GUI values and uploads the server accepts.

A browser tab is untrusted input. Three gates sit between it and a :class:`studio.session.Session`
(see SECURITY.md for the threat model):

* :class:`ConnectionGate` checks every HTTP request and websocket handshake before viser sees it:
  the ``Host`` header (against DNS rebinding), the ``Origin`` header of a websocket (any web page
  can open a websocket to 127.0.0.1; only pages served by the studio itself may), and, when the
  studio listens on a non-loopback address, a secret token in the URL path (``/t/<token>/``). It is
  hooked into viser 1.1's websockets server by :func:`guarded_serve`, which wraps the
  ``process_request`` callback viser passes to ``websockets.asyncio.server.serve`` and reports a
  failed bind instead of letting viser retry port after port for ever.
* :func:`gate_gui_updates` replaces viser's handler of ``GuiUpdateMessage`` for one tab with one
  that first checks the value against what the control offers (a dropdown's options, a number's
  min/max and integer-ness, a checkbox's bool, ...). viser itself would store any value (or any
  property, ``max`` and ``options`` included) a client sends.
* :class:`UploadGate` refuses an upload whose declared size is over the cap before a byte is
  buffered, drops a transfer whose parts exceed its declared size, and drops unfinished uploads
  after a timeout. With an :class:`UploadBudget` account it also refuses an upload that would take
  the bytes in flight over the tab's or the whole server's budget.
* :class:`MessageGuard` checks every websocket message a tab sends before viser decodes it: a
  size cap far below viser's 50 MiB, only message types the server handles, only their fields,
  and no large nested structure (a few MiB of msgpack empty arrays would decode to GBs of lists).
* :func:`disable_share_tunnel` and :func:`gate_form_dirty` take out two viser relays a tab could
  abuse: the public share tunnel and the form "dirty" broadcast.
* :class:`RateLimited` and :class:`OneAtATime` keep one tab's flood from starving the others: log
  lines and notices at a bounded rate with a count, and one Plan in flight per tab.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import errno
import hmac
import http
import ipaddress
import math
import secrets
import socket
import sys
import threading
import time
from typing import Any, Callable
from urllib.parse import urlsplit

__all__ = [
    "ConnectionGate",
    "guarded_serve",
    "is_loopback_host",
    "check_gui_value",
    "gate_gui_updates",
    "UploadGate",
    "UploadLimits",
    "UploadBudget",
    "UploadAccount",
    "MessageGuard",
    "MAX_MESSAGE_BYTES",
    "disable_share_tunnel",
    "gate_form_dirty",
    "RateLimited",
    "OneAtATime",
    "quiet_websockets_logger",
    "new_token",
]

_LOOPBACK_NAMES = {"localhost", "localhost.localdomain", "ip6-localhost", "ip6-loopback"}


def new_token() -> str:
    """A URL-safe secret of 32 random bytes (256 bits)."""
    return secrets.token_urlsafe(32)


def is_loopback_host(host: str) -> bool:
    """True for ``localhost`` and loopback addresses (127.0.0.0/8, ::1)."""
    h = (host or "").strip().strip("[]").lower()
    if h in _LOOPBACK_NAMES:
        return True
    try:
        return ipaddress.ip_address(h).is_loopback
    except ValueError:
        return False


def _is_wildcard(host: str) -> bool:
    return (host or "").strip().strip("[]") in ("", "0.0.0.0", "::")


def _split_host_port(value: str) -> tuple[str, int | None] | None:
    """``("host", port)`` of a Host header value; None if malformed."""
    v = (value or "").strip()
    if not v:
        return None
    try:
        parts = urlsplit("//" + v)
        return (parts.hostname or "").lower(), parts.port
    except ValueError:
        return None


class ConnectionGate:
    """Decides, per HTTP request or websocket handshake, whether it may reach the studio.

    ``bind_host`` is the address the server listens on. Allowed names in ``Host`` and ``Origin``
    are the loopback names, ``bind_host`` itself (unless it is a wildcard) and ``extra_hosts``;
    for a wildcard bind (``0.0.0.0``) also this machine's host name and addresses, and any IP literal as Host.
    ``token``: required in the path (``/t/<token>/...``) of every request when not None.
    """

    def __init__(self, bind_host: str, *, token: str | None = None, extra_hosts: tuple[str, ...] = ()) -> None:
        self.bind_host = bind_host
        self.token = token
        names = set(_LOOPBACK_NAMES) | {"127.0.0.1", "::1"}
        if not _is_wildcard(bind_host):
            names.add(bind_host.strip("[]").lower())
        else:
            try:
                hn = socket.gethostname()
                names.add(hn.lower())
                for info in socket.getaddrinfo(hn, None):
                    names.add(str(info[4][0]).lower())
            except OSError:
                pass
        self.extra_hosts = frozenset(h.strip("[]").lower() for h in extra_hosts if h)
        """``--allow-host`` names (e.g. a TLS proxy's public name): accepted on any port."""
        self.allowed_hosts = frozenset(names)
        self.port: int | None = None
        """The bound port, set once the server listens (Origin and Host must name it)."""
        self.refusals: list[str] = []
        """Why requests were refused (newest last, at most 100): for logs and tests."""
        self.ports_in_use: list[int] = []
        """Ports that were taken when the server tried them (it moved on to the next)."""
        self.bind_error: OSError | None = None
        self.bind_failed = threading.Event()

    # ------------------------------------------------------------------ checks
    def _name_ok(self, host: str | None, port: int | None, *, ip_literal: bool) -> bool:
        """``host[:port]`` names this studio: an ``--allow-host`` name (any port: a proxy), or a
        loopback name, the bound address, this machine's names (wildcard bind) on our port; with
        ``ip_literal`` (a Host header under a wildcard bind) any IP address on our port. A DNS
        rebinding attack always arrives with the attacker's *name*, never an IP literal."""
        if not host:
            return False
        h = host.strip("[]")
        if h in self.extra_hosts:
            return True
        if port is not None and self.port is not None and port != self.port:
            return False
        if h in self.allowed_hosts or is_loopback_host(h):
            return True
        if ip_literal and _is_wildcard(self.bind_host):
            try:
                ipaddress.ip_address(h)
                return True
            except ValueError:
                return False
        return False

    def parse_path(self, path: str) -> dict[str, str] | None:
        """``{"share": ...}`` (possibly empty) if ``path`` is a studio page path carrying the right
        token, else None. Paths: ``/``, ``/s/<share>``; with a token ``/t/<token>`` before them."""
        segs = [s for s in path.partition("?")[0].split("/") if s]
        out: dict[str, str] = {}
        if self.token is not None:
            if len(segs) < 2 or segs[0] != "t" or not hmac.compare_digest(segs[1].encode(), self.token.encode()):
                return None
            segs = segs[2:]
        if not segs:
            return out
        if len(segs) == 2 and segs[0] == "s" and 8 <= len(segs[1]) <= 200:
            out["share"] = segs[1]
            return out
        return None

    def check(self, headers: Any, path: str, *, websocket: bool) -> str | None:
        """Why this request is refused, or None if it may pass."""
        get_all = getattr(headers, "get_all", None)
        if get_all is not None and (len(get_all("Host")) != 1 or len(get_all("Origin")) > 1):
            return "more than one Host or Origin header"
        hp = _split_host_port(headers.get("Host", ""))
        if hp is None or not self._name_ok(hp[0], hp[1], ip_literal=True):
            return f"Host {headers.get('Host', '')!r} is not an allowed name for this studio"
        origin = headers.get("Origin")
        if websocket and origin is not None:  # browsers always send it; other clients are not a web page
            try:
                o = urlsplit(origin)
                oh, op = (o.hostname or "").lower(), o.port
                default = {"http": 80, "https": 443}.get(o.scheme)
                same_origin = default is not None and oh == hp[0] and (op or default) == (hp[1] or 80)
                ok = default is not None and (same_origin or self._name_ok(oh, op or default, ip_literal=False))
            except ValueError:
                ok = False
            if not ok:
                return f"Origin {origin!r} is not this studio"
        if self.parse_path(path) is None:
            if self.token is not None:
                return "missing or wrong access token"
            if websocket:
                return f"unknown path {path.partition('?')[0]!r}"
        return None

    def _refuse(self, why: str) -> None:
        self.refusals.append(why)
        del self.refusals[:-100]
        print(f"spraypath studio: refused a connection: {why}", file=sys.stderr, flush=True)

    def process_request(self, connection: Any, request: Any, inner: Callable[..., Any] | None) -> Any:
        """The ``process_request`` hook: refuse, or pass on (page paths rewritten to ``/``)."""
        websocket = (request.headers.get("Upgrade") or "").lower() == "websocket"
        why = self.check(request.headers, request.path, websocket=websocket)
        if why is not None:
            self._refuse(why)
            return connection.respond(http.HTTPStatus.FORBIDDEN, "Forbidden: " + why + "\n")
        if not websocket and self.parse_path(request.path) is not None:
            request = dataclasses.replace(request, path="/")  # viser serves its index.html for "/"
        return inner(connection, request) if inner is not None else None


class _BindWatch:
    """Wraps one ``websockets.asyncio.server.serve`` attempt: "address in use" lets viser try the
    next port (and is recorded); any other bind error is reported and the attempt loop parked."""

    def __init__(self, inner: Any, gate: ConnectionGate, port: int) -> None:
        self.inner, self.gate, self.port = inner, gate, port

    async def __aenter__(self) -> Any:
        try:
            out = await self.inner.__aenter__()
        except OSError as exc:
            if exc.errno == errno.EADDRINUSE:
                self.gate.ports_in_use.append(int(self.port))
                raise
            self.gate.bind_error = exc
            self.gate.bind_failed.set()
            await asyncio.Event().wait()  # never retry another port on an address we cannot bind
            raise
        socks = getattr(out.server, "sockets", None) or []
        if socks:
            self.gate.port = int(socks[0].getsockname()[1])
        return out

    async def __aexit__(self, *exc: Any) -> Any:
        return await self.inner.__aexit__(*exc)


_INSTALL = threading.Lock()


@contextlib.contextmanager
def guarded_serve(gate: ConnectionGate, *, message_guard: "MessageGuard | None" = None):
    """While active, a viser server started in this process serves through ``gate``.

    viser 1.1 (``viser/infra/_infra.py``) starts ``websockets.asyncio.server.serve(ws_handler, host,
    port, process_request=viser_http_server, max_size=50 MiB, ...)`` on its own thread while
    ``ViserServer()`` waits for it to listen; we swap ``serve`` for that window only, under a lock,
    so the hook is installed exactly once per server and nothing else in the process is affected.
    With ``message_guard`` the server also takes its ``max_size`` and checks every incoming message
    (:meth:`MessageGuard.wrap_handler`); the server's log goes through
    :func:`quiet_websockets_logger` (a connection closed before its handshake is one debug line,
    not a traceback).
    """
    import viser.infra._infra as infra_mod

    srv_mod: Any = infra_mod.websockets.asyncio.server  # Any: patched below (its serve class swapped for a function)
    with _INSTALL:
        real = srv_mod.serve

        def serve(handler: Any, host: Any = None, port: Any = None, **kw: Any) -> Any:
            inner = kw.get("process_request")
            kw["process_request"] = lambda connection, request: gate.process_request(connection, request, inner)
            kw["logger"] = quiet_websockets_logger()
            if message_guard is not None:
                kw["max_size"] = message_guard.max_message_bytes
                handler = message_guard.wrap_handler(handler)
            return _BindWatch(real(handler, host, port, **kw), gate, port)

        srv_mod.serve = serve
        try:
            yield gate
        finally:
            srv_mod.serve = real


# ---------------------------------------------------------------------------------------------- GUI values
_MAX_TEXT = 10_000


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(float(v))


def _slack(bound: Any, step: Any, whole: bool) -> float:
    """How far past ``bound`` a value may lie and still be the bound: a slider computes ``min + k *
    step`` in floating point, off by rounding relative to the bound and the step, never by a step.
    A whole-number control has no slack (-1 is not 0), and the slack never grows with the *other*
    bound (a seed's max of 2^31 - 1 once let -1 through a min of 0)."""
    if whole:
        return 0.0
    st = abs(float(step)) if _is_number(step) else 0.0
    return 1e-9 * max(abs(float(bound)), min(st, 1.0), 1e-300)


def _fmt(v: Any) -> str:
    s = repr(v)
    return s if len(s) <= 60 else s[:57] + "..."


def check_gui_value(handle: Any, updates: Any) -> str | None:
    """Why a browser's update of ``handle`` is refused (None: accept). The browser only ever sends
    ``{"value": v}``, with ``v`` one of the choices or inside the range the control shows."""
    from viser import _gui_handles as gh

    if not isinstance(updates, dict) or set(updates) != {"value"}:
        return "only its value can be changed"
    impl = handle._impl
    props = impl.props
    v = updates["value"]
    if getattr(props, "disabled", False):
        return "the control is disabled"
    cur = impl.value
    if isinstance(handle, gh.GuiButtonHandle):
        return None if v is True else f"a button takes no value {_fmt(v)}"
    if isinstance(handle, (gh.GuiDropdownHandle, gh.GuiButtonGroupHandle)):
        opts = tuple(getattr(props, "options", ()) or ())
        return None if isinstance(v, str) and v in opts else f"{_fmt(v)} is not one of its choices"
    if isinstance(handle, gh.GuiCheckboxHandle):
        return None if isinstance(v, bool) else f"{_fmt(v)} is not true/false"
    if isinstance(handle, gh.GuiTextHandle):
        if not isinstance(v, str):
            return f"{_fmt(v)} is not text"
        return None if len(v) <= _MAX_TEXT else f"text longer than {_MAX_TEXT} characters"
    if isinstance(handle, (gh.GuiNumberHandle, gh.GuiSliderHandle)):
        if not _is_number(v):
            return f"{_fmt(v)} is not a finite number"
        lo, hi = getattr(props, "min", None), getattr(props, "max", None)
        whole = isinstance(cur, int) and not isinstance(cur, bool)
        step = getattr(props, "step", None)
        if lo is not None and v < lo - _slack(lo, step, whole):  # slack: a slider's min + k * step in floating point
            return f"{_fmt(v)} is below its minimum {lo:g}"
        if hi is not None and v > hi + _slack(hi, step, whole):
            return f"{_fmt(v)} is above its maximum {hi:g}"
        if isinstance(cur, int) and not isinstance(cur, bool) and float(v) != int(v):
            return f"{_fmt(v)} is not a whole number"
        return None
    if isinstance(handle, (gh.GuiVector2Handle, gh.GuiVector3Handle, gh.GuiMultiSliderHandle)):
        n = len(cur) if isinstance(cur, tuple) else None
        if not isinstance(v, (list, tuple)) or (n is not None and len(v) != n) or not all(_is_number(x) for x in v):
            return f"{_fmt(v)} is not {n or 'a list of'} finite numbers"
        lo, hi = getattr(props, "min", None), getattr(props, "max", None)
        for i, x in enumerate(v):
            lo_i = lo[i] if isinstance(lo, (tuple, list)) else lo
            hi_i = hi[i] if isinstance(hi, (tuple, list)) else hi
            if (lo_i is not None and x < lo_i) or (hi_i is not None and x > hi_i):
                return f"{_fmt(v)} is outside its range"
        return None
    if isinstance(handle, (gh.GuiRgbHandle, gh.GuiRgbaHandle)):
        n = len(cur)
        ok = isinstance(v, (list, tuple)) and len(v) == n and all(isinstance(x, int) and not isinstance(x, bool) and 0 <= x <= 255 for x in v)
        return None if ok else f"{_fmt(v)} is not a colour"
    return "this control takes no value from the browser"


def gate_gui_updates(gui_api: Any, connection: Any, on_refused: Callable[[Any, str], None]) -> None:
    """Route ``connection``'s ``GuiUpdateMessage``s for ``gui_api`` through :func:`check_gui_value`.

    viser registers ``gui_api._handle_gui_updates`` on the client's connection (viser/_gui_api.py);
    we put a checking wrapper in its place in the handler list. A refused update is not applied,
    the control is set back to the server's value, and ``on_refused(handle, why)`` is called.
    """
    from viser import _messages

    handlers = connection._incoming_handlers.get(_messages.GuiUpdateMessage, [])
    orig = gui_api._handle_gui_updates
    try:
        i = handlers.index(orig)
    except ValueError:
        return

    async def gated(client_id: Any, message: Any) -> None:
        handle = gui_api._gui_input_handle_from_uuid.get(message.uuid)
        if handle is None:
            return
        try:
            why = check_gui_value(handle, message.updates)
        except Exception as exc:  # a value we cannot even inspect is refused
            why = f"unreadable value ({type(exc).__name__})"
        if why is not None:
            with contextlib.suppress(Exception):  # put the browser's control back to the server's value
                connection.queue_message(_messages.GuiUpdateMessage(message.uuid, {"value": handle._impl.value}))
            with contextlib.suppress(Exception):
                on_refused(handle, why)
            return
        await orig(client_id, message)

    handlers[i] = gated


# ---------------------------------------------------------------------------------------------- uploads
class UploadGate:
    """Caps uploads of one tab's GUI (``client.gui``) by declared size, parts, time and budget.

    ``notify(title, body)`` tells the tab. The browser declares ``size_bytes`` in
    ``FileTransferStartUpload`` before sending any part; an upload over ``max_bytes`` is refused
    there, so nothing is buffered. With ``account`` (this tab's :class:`UploadAccount`) the declared
    size is also taken from the ``"memory"`` budget there, and an upload that does not fit the
    tab's or the server's budget is refused the same way; the bytes are given back when the upload
    is dropped, reaped, or once the upload button's callbacks have read the finished file (the
    button's value is then cleared, so a finished upload does not stay in memory). A part that
    would take the transfer past its declared size drops it. :meth:`reap` drops transfers older
    than ``timeout_s`` (the app calls it periodically); :meth:`close` gives everything back.
    """

    def __init__(self, gui_api: Any, connection: Any, *, max_bytes: int, timeout_s: float,
                 notify: Callable[[str, str], None], account: "UploadAccount | None" = None) -> None:
        from viser import _messages

        self.gui_api = gui_api
        self.max_bytes = int(max_bytes)
        self.timeout_s = float(timeout_s)
        self.notify = notify
        self.account = account
        self.started: dict[str, float] = {}
        """transfer id -> monotonic start time, of the transfers in flight."""
        self.refused: list[str] = []
        self._taken: dict[str, int] = {}
        """transfer id -> bytes taken from the account (in flight, or finished and not yet read)."""
        self._held: dict[str, tuple[str, Any, int]] = {}
        """upload button uuid -> (transfer id, finished file, callbacks still to run)."""
        self._lock = threading.Lock()
        for cls, name, wrap in (
            (_messages.FileTransferStartUpload, "_handle_file_transfer_start", self._start),
            (_messages.FileTransferPart, "_handle_file_transfer_part", self._part),
        ):
            handlers = connection._incoming_handlers.get(cls, [])
            orig = getattr(gui_api, name)
            if orig in handlers:
                handlers[handlers.index(orig)] = (lambda o, w: lambda cid, m: w(o, cid, m))(orig, wrap)

    def _say(self, title: str, body: str) -> None:
        self.refused.append(body)
        del self.refused[:-100]
        with contextlib.suppress(Exception):
            self.notify(title, body)

    def _give_back(self, tid: str) -> None:
        with self._lock:
            n = self._taken.pop(tid, None)
        if n is not None and self.account is not None:
            self.account.give("memory", n)

    def _start(self, orig: Callable, client_id: Any, m: Any) -> None:
        size, parts = m.size_bytes, m.part_count
        name = str(m.filename)[:100]
        if not (isinstance(size, int) and isinstance(parts, int)) or size < 0 or parts < 0 or parts > max(size, 1):
            self._say("Upload refused", f"{name}: the browser declared an impossible size")
            return
        if size > self.max_bytes:
            self._say("Upload refused; map unchanged",
                      f"{name}: {size / 2**20:.1f} MiB is over the upload limit of {self.max_bytes / 2**20:.0f} MiB")
            return
        tid = m.transfer_uuid
        if not isinstance(tid, str) or tid in self.started or tid in self._taken:
            return
        if self.account is not None:
            why = self.account.take("memory", size)
            if why is not None:
                self._say("Upload refused; map unchanged", f"{name}: {why}")
                return
            with self._lock:
                self._taken[tid] = size
        handle = self.gui_api._gui_input_handle_from_uuid.get(m.source_component_uuid)
        if handle is not None:
            self._wrap_callbacks(handle)
        with self._lock:
            self.started[tid] = time.monotonic()
        orig(client_id, m)
        if tid not in self.gui_api._current_file_upload_states:  # refused by viser, or empty and finished
            with self._lock:
                self.started.pop(tid, None)
            self._give_back(tid)  # nothing buffered (an empty file holds no bytes)

    def _part(self, orig: Callable, client_id: Any, m: Any) -> None:
        state = self.gui_api._current_file_upload_states.get(m.transfer_uuid)
        if state is None:
            return
        if state["transferred_bytes"] + len(m.content) > state["total_bytes"]:
            self.gui_api._current_file_upload_states.pop(m.transfer_uuid, None)
            with self._lock:
                self.started.pop(m.transfer_uuid, None)
            self._give_back(m.transfer_uuid)
            self._say("Upload dropped", f"{state['filename']}: more data than the declared {state['total_bytes']} bytes")
            return
        parts, count = state["parts"], state["part_count"]
        last = m.part_index not in parts and 0 <= m.part_index < count and len(parts) == count - 1
        impl = getattr(self.gui_api._gui_input_handle_from_uuid.get(m.source_component_uuid), "_impl", None)
        before = getattr(impl, "value", None)
        if last:  # viser finishes the upload in this call and hands the file to the callbacks
            self._expect(m.source_component_uuid, m.transfer_uuid)
        orig(client_id, m)
        if m.transfer_uuid not in self.gui_api._current_file_upload_states:
            with self._lock:
                self.started.pop(m.transfer_uuid, None)
            self._finished(m.transfer_uuid, m.source_component_uuid, before)

    # -------------------------------------------------------------- finished files
    def _expect(self, button_uuid: Any, tid: str) -> None:
        """Before the last part: keep the transfer's bytes taken until the button's callbacks
        (which viser starts in the same call, on other threads) have read the file."""
        handle = self.gui_api._gui_input_handle_from_uuid.get(button_uuid)
        if handle is None:
            return
        self._wrap_callbacks(handle)  # callbacks added since the upload started, too
        ncb = len(handle._impl.update_cb)
        if ncb == 0:
            return
        with self._lock:
            old = self._held.get(button_uuid)
            self._held[button_uuid] = (tid, None, ncb)
        if old is not None:  # an earlier file of this button, replaced before it was read
            self._give_back(old[0])

    def _finished(self, tid: str, button_uuid: Any, before: Any = None) -> None:
        """A transfer left viser's table: if it became the button's value, its bytes stay taken
        until the callbacks have read it (:meth:`_consumed`); otherwise they come back now."""
        impl = getattr(self.gui_api._gui_input_handle_from_uuid.get(button_uuid), "_impl", None)
        value = getattr(impl, "value", None)
        with self._lock:
            held = self._held.get(button_uuid)
            mine = held is not None and held[0] == tid
            if mine and held is not None and held[1] is None:
                if value is before or not getattr(value, "content", b""):  # no file was handed over
                    del self._held[button_uuid]
                    mine = False
                else:
                    self._held[button_uuid] = (tid, value, held[2])
        if not mine:
            self._give_back(tid)

    def _consumed(self, button_uuid: str, value: Any) -> None:
        """One upload callback of the button returned, having read ``value``."""
        with self._lock:
            held = self._held.get(button_uuid)
            if held is None or (held[1] is not None and held[1] is not value):
                return
            tid, _, left = held
            if left > 1:
                self._held[button_uuid] = (tid, value, left - 1)
                return
            del self._held[button_uuid]
        handle = self.gui_api._gui_input_handle_from_uuid.get(button_uuid)
        impl = getattr(handle, "_impl", None)
        if impl is not None and impl.value is value:
            with contextlib.suppress(Exception):
                impl.value = type(value)("", b"")  # the button's empty value, as viser creates it
        self._give_back(tid)

    def _wrap_callbacks(self, handle: Any) -> None:
        """Wrap the button's upload callbacks so the gate learns when the file has been read."""
        import inspect

        impl = handle._impl
        uid = impl.uuid
        cbs = impl.update_cb
        for i, cb in enumerate(list(cbs)):
            if getattr(cb, "_upload_gate", None) is self:
                continue
            if inspect.iscoroutinefunction(cb):
                async def wrapped_async(event: Any, cb: Any = cb) -> Any:
                    value = impl.value
                    try:
                        return await cb(event)
                    finally:
                        self._consumed(uid, value)

                wrapped: Any = wrapped_async
            else:
                def wrapped_sync(event: Any, cb: Any = cb) -> Any:
                    value = impl.value
                    try:
                        return cb(event)
                    finally:
                        self._consumed(uid, value)

                wrapped = wrapped_sync
            wrapped._upload_gate = self
            cbs[i] = wrapped

    # -------------------------------------------------------------- housekeeping
    def reap(self, now: float | None = None) -> int:
        """Drop the transfers unfinished after ``timeout_s``; returns how many."""
        now = time.monotonic() if now is None else now
        with self._lock:
            old = [t for t, t0 in self.started.items() if now - t0 > self.timeout_s]
            for t in old:
                self.started.pop(t, None)
        n = 0
        for t in old:
            state = self.gui_api._current_file_upload_states.pop(t, None)
            self._give_back(t)
            if state is not None:
                n += 1
                self._say("Upload dropped", f"{state['filename']}: not finished within {self.timeout_s:g} s; try again")
        return n

    def close(self) -> None:
        """The tab closed: drop its transfers and give back every byte it holds."""
        with self._lock:
            tids = list(self.started) + list(self._taken)
            self.started.clear()
            self._held.clear()
        for t in tids:
            self.gui_api._current_file_upload_states.pop(t, None)
            self._give_back(t)


@dataclasses.dataclass(frozen=True)
class UploadLimits:
    """How many bytes uploads may hold at once, across all tabs and per tab [bytes].

    ``memory``: the declared sizes of uploads in flight (viser buffers every part in memory until
    the last one arrives), and of finished uploads until the upload button's callback has read them.
    ``disk``: the received files the studio keeps in its temporary folders between uploads (the
    first half of a ROS map pair, a bag waiting for a topic pick, an image a later YAML may name).
    The real peak is up to twice the memory figure for a moment: viser joins the parts into one
    ``bytes`` object before dropping them.
    """

    memory_total_bytes: int = 512 * 2**20
    """All tabs' uploads in flight [bytes] (default 512 MiB)."""
    memory_per_tab_bytes: int = 256 * 2**20
    """One tab's uploads in flight [bytes] (default 256 MiB, one upload of the largest size)."""
    disk_total_bytes: int = 1024 * 2**20
    """All tabs' kept upload files [bytes] (default 1 GiB)."""
    disk_per_tab_bytes: int = 512 * 2**20
    """One tab's kept upload files [bytes] (default 512 MiB)."""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 0:
                raise ValueError(f"UploadLimits.{f.name} must be a whole number of bytes >= 0, got {v!r}")

    @classmethod
    def for_upload_cap(cls, max_upload_bytes: int) -> "UploadLimits":
        """The limits for a largest single upload of ``max_upload_bytes``: one such upload in
        flight per tab, two in the whole server; on disk twice that per tab, four times in all."""
        m = int(max_upload_bytes)
        return cls(memory_total_bytes=2 * m, memory_per_tab_bytes=m, disk_total_bytes=4 * m, disk_per_tab_bytes=2 * m)


class UploadBudget:
    """Counts the bytes uploads hold (``"memory"`` and ``"disk"``) against :class:`UploadLimits`.

    Each tab takes and gives bytes through its own :meth:`account`; a request that would take the
    tab or the server over its limit is refused with a sentence saying which.
    """

    KINDS = ("memory", "disk")

    def __init__(self, limits: UploadLimits) -> None:
        self.limits = limits
        self._lock = threading.Lock()
        self._total = {k: 0 for k in self.KINDS}
        self._accounts: set[UploadAccount] = set()

    def account(self, name: str = "") -> "UploadAccount":
        acc = UploadAccount(self, name)
        with self._lock:
            self._accounts.add(acc)
        return acc

    def held(self, kind: str) -> int:
        """Bytes of ``kind`` held by all tabs now."""
        with self._lock:
            return self._total[kind]

    def _limits(self, kind: str) -> tuple[int, int]:
        lim = self.limits
        return ((lim.memory_total_bytes, lim.memory_per_tab_bytes) if kind == "memory"
                else (lim.disk_total_bytes, lim.disk_per_tab_bytes))

    def _take(self, acc: "UploadAccount", kind: str, n: int) -> str | None:
        if kind not in self.KINDS:
            raise ValueError(f"unknown upload budget {kind!r}")
        n = max(0, int(n))
        total_cap, tab_cap = self._limits(kind)
        mib = 2**20
        with self._lock:
            mine, total = acc._held[kind], self._total[kind]
            if mine + n > tab_cap:
                what = "in flight" if kind == "memory" else "kept on the server"
                return (f"this tab already has {mine / mib:.1f} MiB of uploads {what}; with this one it would be over "
                        f"the limit of {tab_cap / mib:.0f} MiB per tab" + ("; wait for them to finish" if kind == "memory" else ""))
            if total + n > total_cap:
                what = "receiving" if kind == "memory" else "keeping"
                return (f"the server is already {what} {total / mib:.1f} MiB of uploads for all tabs (limit "
                        f"{total_cap / mib:.0f} MiB); try again in a moment")
            acc._held[kind] = mine + n
            self._total[kind] = total + n
        return None

    def _give(self, acc: "UploadAccount", kind: str, n: int) -> None:
        with self._lock:
            n = min(max(0, int(n)), acc._held[kind])
            acc._held[kind] -= n
            self._total[kind] -= n

    def _close(self, acc: "UploadAccount") -> None:
        with self._lock:
            for k in self.KINDS:
                self._total[k] -= acc._held[k]
                acc._held[k] = 0
            self._accounts.discard(acc)


class UploadAccount:
    """One tab's share of an :class:`UploadBudget`: ``take(kind, n)`` returns None (granted) or why
    not; ``give(kind, n)`` returns bytes; ``close()`` returns all of them (the tab closed)."""

    def __init__(self, budget: UploadBudget, name: str = "") -> None:
        self.budget = budget
        self.name = name
        self._held = {k: 0 for k in UploadBudget.KINDS}

    def take(self, kind: str, n: int) -> str | None:
        return self.budget._take(self, kind, n)

    def give(self, kind: str, n: int) -> None:
        self.budget._give(self, kind, n)

    def held(self, kind: str) -> int:
        with self.budget._lock:
            return self._held[kind]

    def close(self) -> None:
        self.budget._close(self)


# ---------------------------------------------------------------------------------------------- messages
MAX_MESSAGE_BYTES = 4 * 2**20
"""Largest websocket message a tab may send [bytes]. viser's own limit is 50 MiB; its browser
client sends uploads in parts of 512 KiB (``UploadButton.tsx``), and every other message it sends
is far smaller (a camera pose, a GUI value, a pointer ray)."""
MAX_STRUCTURED_BYTES = 64 * 2**10
"""Largest msgpack array or map a message field may be [bytes]. Large payloads are byte strings
(an upload part) or text; a large array of tiny elements is what expands on decoding (each empty
array, one byte on the wire, becomes a Python list of 56+ bytes)."""
MAX_FIELDS = 32
"""Most top-level fields a message may have (viser's have at most 10)."""

_BIN_OR_STR = frozenset((0xC4, 0xC5, 0xC6, 0xD9, 0xDA, 0xDB)) | frozenset(range(0xA0, 0xC0))


def _msgpack_map_len(raw: bytes) -> int | None:
    """The entry count of a msgpack map at the start of ``raw`` (None if it is not a map)."""
    if not raw:
        return None
    b = raw[0]
    if 0x80 <= b <= 0x8F:
        return b & 0x0F
    if b == 0xDE and len(raw) >= 3:
        return int.from_bytes(raw[1:3], "big")
    if b == 0xDF and len(raw) >= 5:
        return int.from_bytes(raw[1:5], "big")
    return None


class MessageGuard:
    """Checks every websocket message a tab sends before viser decodes it (viser decodes whatever
    arrives, on its event loop, up to 50 MiB: one message can freeze every tab and pin GBs).

    A message passes only if it is a binary frame of at most ``max_message_bytes``, a msgpack map
    of at most ``max_fields`` entries whose ``type`` names a message the server has a handler for
    (on the viser server or on this tab's connection), whose fields are that message's fields (all
    the required ones, no others), and in which no array or map field is larger than
    ``max_structured_bytes`` (byte strings and text may be larger). This is read from the raw bytes
    (msgspec decodes the top level to raw slices without building the values). Anything else is
    dropped and counted in :attr:`dropped`, and logged at most once a second with a count.
    """

    def __init__(self, *, max_message_bytes: int = MAX_MESSAGE_BYTES, max_structured_bytes: int = MAX_STRUCTURED_BYTES,
                 max_fields: int = MAX_FIELDS) -> None:
        import collections

        import msgspec

        self.max_message_bytes = int(max_message_bytes)
        self.max_structured_bytes = int(max_structured_bytes)
        self.max_fields = int(max_fields)
        self.server_handlers: dict[Any, Any] = {}
        """The viser server's handler table (``WebsockServer._incoming_handlers``), set by the app."""
        self._client_handlers: dict[int, dict[Any, Any]] = {}
        self.dropped: collections.Counter[str] = collections.Counter()
        """Dropped messages by kind of fault (``"unexpected ShareUrlRequest"`` names a viser
        message type; whatever else a tab sends never becomes a key, so the counter stays small)."""
        self.passed = 0
        self._top = msgspec.msgpack.Decoder(dict[str, msgspec.Raw])
        self._msgspec = msgspec
        self._types: dict[str, Any] | None = None
        self._fields: dict[Any, tuple[frozenset[str], frozenset[str]]] = {}
        self._count_lock = threading.Lock()
        self.log = RateLimited(
            lambda why, more: print(f"spraypath studio: dropped a message from a tab: {why}"
                                    + (f" (and {more} more dropped since the last report)" if more else ""),
                                    file=sys.stderr, flush=True))

    # -------------------------------------------------------------- binding
    def bind(self, ws_connection: Any, client_handlers: dict[Any, Any]) -> None:
        """Messages on ``ws_connection`` may also be of the types of ``client_handlers`` (the
        viser client connection's handler table)."""
        self._client_handlers[id(ws_connection)] = client_handlers

    def wrap_handler(self, handler: Callable[[Any], Any]) -> Callable[[Any], Any]:
        """A websockets connection handler that checks ``connection.recv()`` and turns an
        exception out of ``handler`` into one log line instead of a traceback."""

        async def guarded(connection: Any) -> None:
            orig = connection.recv

            async def recv(*a: Any, **k: Any) -> Any:
                while True:
                    raw = await orig(*a, **k)
                    why = self.check(raw, self._client_handlers.get(id(connection)))
                    if why is None:
                        return raw
                    self._drop(*why)

            connection.recv = recv
            try:
                await handler(connection)
            except Exception as exc:  # the connection is closed by websockets; one line, not a traceback
                self.log(f"its connection handler failed ({type(exc).__name__}: {str(exc)[:200]})")
            finally:
                self._client_handlers.pop(id(connection), None)

        return guarded

    # -------------------------------------------------------------- checks
    def _drop(self, kind: str, why: str) -> None:
        with self._count_lock:
            self.dropped[kind] += 1
        self.log(why)

    def _message_types(self) -> dict[str, Any]:
        if self._types is None:
            from viser.infra._messages import Message

            self._types = {c.__name__: c for c in Message.get_subclasses()}
        return self._types

    def _field_names(self, cls: Any) -> tuple[frozenset[str], frozenset[str]]:
        """(allowed, required) wire field names of message class ``cls``."""
        out = self._fields.get(cls)
        if out is None:
            from viser.infra._messages import wire_field_names

            allowed = frozenset(wire_field_names(cls))
            required = frozenset(f.name for f in dataclasses.fields(cls) if f.init and f.name in allowed
                                 and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING)
            out = self._fields[cls] = (allowed, required)
        return out

    def check(self, raw: Any, client_handlers: dict[Any, Any] | None = None) -> tuple[str, str] | None:
        """``(kind, why)`` the message ``raw`` is dropped, or None if viser may decode it."""
        if not isinstance(raw, (bytes, bytearray, memoryview)):
            return "text frame", "a text frame (viser speaks binary msgpack)"
        if len(raw) > self.max_message_bytes:
            return "too large", f"a message of {len(raw):,} bytes (limit {self.max_message_bytes:,})"
        n = _msgpack_map_len(bytes(raw[:5]))
        if n is None:
            return "not a map", "not a msgpack map"
        if n > self.max_fields:
            return "too many fields", f"a message of {n:,} fields (limit {self.max_fields})"
        ms = self._msgspec
        try:
            doc = self._top.decode(raw)
            t = doc.get("type")
            name = ms.msgpack.decode(t, type=str) if t is not None and len(memoryview(t)) <= 200 else None
        except (ms.DecodeError, ms.ValidationError, RecursionError):
            return "not msgpack", "not a valid msgpack message"
        cls = self._message_types().get(name) if name is not None else None
        if cls is None:
            return "unknown type", f"unknown message type {_fmt(name)}"
        if not (self.server_handlers.get(cls) or (client_handlers or {}).get(cls)):
            return f"unexpected {name}", f"a {name}, which the studio does not take from a tab"
        allowed, required = self._field_names(cls)
        keys = set(doc) - {"type"}
        if not keys <= allowed or not required <= keys:
            return "wrong fields", f"{name}: fields {sorted(keys)!r:.120} are not its fields"
        for k, v in doc.items():
            mv = memoryview(v)
            if len(mv) > self.max_structured_bytes and mv[0] not in _BIN_OR_STR:
                return "large structure", (f"{name}: field {k!r} is a {len(mv):,}-byte structure "
                                           f"(limit {self.max_structured_bytes:,})")
        with self._count_lock:
            self.passed += 1
        return None


# ---------------------------------------------------------------------------------------------- viser relays
def disable_share_tunnel(server: Any) -> None:
    """Turn off viser's public share tunnel on ``server`` (a ``viser.ViserServer``).

    viser registers handlers for ``ShareUrlRequest`` / ``ShareUrlDisconnect`` that any tab may
    send, hidden button or not; each request starts a tunnel to a public relay in a child process
    that inherits the studio's listening socket (and keeps the port after the studio is killed).
    The handlers are removed, and ``request_share_url`` on this server does nothing.
    """
    from viser import _messages

    ws = server._websock_server
    for cls in (_messages.ShareUrlRequest, _messages.ShareUrlDisconnect):
        ws._incoming_handlers.pop(cls, None)

    def refuse(*_a: Any, **_k: Any) -> None:
        return None

    server.request_share_url = refuse
    server.disconnect_share_url = refuse


def gate_form_dirty(gui_api: Any, handlers: dict[Any, Any]) -> None:
    """Relay a ``GuiFormDirtyMessage`` only if it names a form of ``gui_api``.

    viser's handler (``GuiApi._handle_gui_form_dirty``) re-broadcasts every such message, whatever
    its uuid, and the broadcast buffer keeps one per uuid for ever, replaying them to every new tab:
    a tab sending random uuids grows the server without bound. ``handlers`` is the handler table
    the api registered on (the viser server's for ``server.gui``, the tab's connection for
    ``client.gui``). A message for one of the api's own forms is relayed as before (viser keeps
    one per form, which is what a late tab needs to show the form as edited).
    """
    from viser import _messages
    from viser._gui_handles import GuiFormHandle

    lst = handlers.get(_messages.GuiFormDirtyMessage, [])
    orig = gui_api._handle_gui_form_dirty
    if orig not in lst:
        return

    async def gated(client_id: Any, message: Any) -> None:
        uid = getattr(message, "uuid", None)
        if isinstance(uid, str) and isinstance(gui_api._container_handle_from_uuid.get(uid), GuiFormHandle):
            await orig(client_id, message)

    lst[lst.index(orig)] = gated


# ---------------------------------------------------------------------------------------------- rates
class RateLimited:
    """Passes events on at a bounded rate; the ones in between are counted, not lost.

    ``emit(event, more)`` is called with an event and how many events were held back since the
    last call (so the calls account for every event: ``sum(1 + more)``). At most ``burst`` calls
    at once, then one per ``1 / per_s`` seconds; :meth:`flush` (the app calls it every second)
    emits the newest held event once the rate allows, so a burst that stops is still reported.
    """

    def __init__(self, emit: Callable[[Any, int], None], *, per_s: float = 1.0, burst: int = 1,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.emit = emit
        self.per_s = float(per_s)
        self.burst = max(1, int(burst))
        self.clock = clock
        self._tokens = float(self.burst)
        self._t = clock()
        self._held = 0
        self._newest: Any = None
        self._lock = threading.Lock()
        self.seen = 0
        """Events passed in."""
        self.emitted = 0
        """Calls of ``emit``."""

    @property
    def pending(self) -> int:
        """Events held back and not yet reported."""
        with self._lock:
            return self._held

    def _refill(self) -> None:
        now = self.clock()
        self._tokens = min(float(self.burst), self._tokens + (now - self._t) * self.per_s)
        self._t = now

    def __call__(self, event: Any) -> bool:
        """Emit ``event`` now (True) or hold it back (False)."""
        with self._lock:
            self.seen += 1
            self._refill()
            if self._tokens < 1.0:
                self._held += 1
                self._newest = event
                return False
            self._tokens -= 1.0
            more, self._held, self._newest = self._held, 0, None
            self.emitted += 1
        with contextlib.suppress(Exception):
            self.emit(event, more)
        return True

    def flush(self) -> bool:
        """Emit the newest held event (with the count of the others) if the rate allows."""
        with self._lock:
            if not self._held:
                return False
            self._refill()
            if self._tokens < 1.0:
                return False
            self._tokens -= 1.0
            event, more = self._newest, self._held - 1
            self._held, self._newest = 0, None
            self.emitted += 1
        with contextlib.suppress(Exception):
            self.emit(event, more)
        return True


class OneAtATime:
    """At most one job in flight; presses meanwhile coalesce into one queued run.

    ``press()`` returns at once. A thread of its own calls ``start()`` (which begins the job and
    returns False if there was nothing to do) and then ``wait_done(timeout_s)`` until that returns
    True; presses that arrive meanwhile set one flag, so however many there were, one more run
    follows, and it reads the state when it starts (newest wins). For the Plan button: 1000
    presses while a plan runs cost one more plan, not 1000 cancelled ones.
    """

    def __init__(self, start: Callable[[], Any], wait_done: Callable[[float], bool], *, name: str = "one-at-a-time") -> None:
        self._start = start
        self._wait_done = wait_done
        self.name = name
        self._cv = threading.Condition()
        self._queued = False
        self._closed = False
        self._thread: threading.Thread | None = None
        self.presses = 0
        self.runs = 0
        """Jobs started."""
        self.coalesced = 0
        """Presses that found a run already queued (merged into it)."""

    def press(self) -> None:
        with self._cv:
            if self._closed:
                return
            self.presses += 1
            if self._queued:
                self.coalesced += 1
            self._queued = True
            if self._thread is None:
                self._thread = threading.Thread(target=self._loop, name=self.name, daemon=True)
                self._thread.start()
            self._cv.notify_all()

    def drop_queued(self) -> bool:
        """Forget a queued run (Cancel: nothing starts after the running job); True if there was one."""
        with self._cv:
            had, self._queued = self._queued, False
            return had

    def close(self) -> None:
        with self._cv:
            self._closed = True
            self._cv.notify_all()

    @property
    def closed(self) -> bool:
        return self._closed

    def _loop(self) -> None:
        while True:
            with self._cv:
                while not self._queued and not self._closed:
                    self._cv.wait()
                if self._closed:
                    return
                self._queued = False
            try:
                started = self._start()
            except Exception:
                import traceback

                traceback.print_exc()
                started = False
            if started is False:
                continue
            with self._cv:
                self.runs += 1
            while not self._closed:
                try:
                    if self._wait_done(0.25):
                        break
                except Exception:
                    break


# ---------------------------------------------------------------------------------------------- logs
class _HandshakeNoise:
    """logging filter: "opening handshake failed" (a port scan, a bare TCP connect, a half-sent
    request) becomes one debug line on ``spraypath.studio.websocket`` instead of a traceback."""

    def filter(self, record: Any) -> bool:
        import logging

        if record.getMessage() != "opening handshake failed":
            return True
        exc = record.exc_info[1] if record.exc_info else None
        cause = getattr(exc, "__cause__", None) or exc
        logging.getLogger("spraypath.studio.websocket").debug(
            "a connection closed before its websocket handshake (%s)", type(cause).__name__ if cause else "no detail")
        return False


_QUIET: Any = None


def quiet_websockets_logger() -> Any:
    """The logger the studio's websockets server logs to: ``websockets.server.studio`` (so a
    logging set-up for ``websockets`` still applies) with the handshake-noise filter; what it logs
    otherwise is unchanged."""
    global _QUIET
    import logging

    if _QUIET is None:
        lg = logging.getLogger("websockets.server.studio")
        lg.addFilter(_HandshakeNoise())
        _QUIET = lg
    return _QUIET
