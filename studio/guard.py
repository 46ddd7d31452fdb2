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
  after a timeout.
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
def guarded_serve(gate: ConnectionGate):
    """While active, a viser server started in this process serves through ``gate``.

    viser 1.1 (``viser/infra/_infra.py``) starts ``websockets.asyncio.server.serve(ws_handler, host,
    port, process_request=viser_http_server, ...)`` on its own thread while ``ViserServer()`` waits
    for it to listen; we swap ``serve`` for that window only, under a lock, so the hook is installed
    exactly once per server and nothing else in the process is affected.
    """
    import viser.infra._infra as infra_mod

    srv_mod = infra_mod.websockets.asyncio.server
    with _INSTALL:
        real = srv_mod.serve

        def serve(handler: Any, host: Any = None, port: Any = None, **kw: Any) -> Any:
            inner = kw.get("process_request")
            kw["process_request"] = lambda connection, request: gate.process_request(connection, request, inner)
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
    """Caps uploads of one tab's GUI (``client.gui``) by declared size, parts and time.

    ``notify(title, body)`` tells the tab. The browser declares ``size_bytes`` in
    ``FileTransferStartUpload`` before sending any part; an upload over ``max_bytes`` is refused
    there, so nothing is buffered. A part that would take the transfer past its declared size
    drops it. :meth:`reap` drops transfers older than ``timeout_s`` (the app calls it periodically).
    """

    def __init__(self, gui_api: Any, connection: Any, *, max_bytes: int, timeout_s: float,
                 notify: Callable[[str, str], None]) -> None:
        from viser import _messages

        self.gui_api = gui_api
        self.max_bytes = int(max_bytes)
        self.timeout_s = float(timeout_s)
        self.notify = notify
        self.started: dict[str, float] = {}
        """transfer id -> monotonic start time, of the transfers in flight."""
        self.refused: list[str] = []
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
        with contextlib.suppress(Exception):
            self.notify(title, body)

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
        with self._lock:
            self.started[m.transfer_uuid] = time.monotonic()
        orig(client_id, m)
        if m.transfer_uuid not in self.gui_api._current_file_upload_states:
            with self._lock:
                self.started.pop(m.transfer_uuid, None)

    def _part(self, orig: Callable, client_id: Any, m: Any) -> None:
        state = self.gui_api._current_file_upload_states.get(m.transfer_uuid)
        if state is None:
            return
        if state["transferred_bytes"] + len(m.content) > state["total_bytes"]:
            self.gui_api._current_file_upload_states.pop(m.transfer_uuid, None)
            with self._lock:
                self.started.pop(m.transfer_uuid, None)
            self._say("Upload dropped", f"{state['filename']}: more data than the declared {state['total_bytes']} bytes")
            return
        orig(client_id, m)
        if m.transfer_uuid not in self.gui_api._current_file_upload_states:
            with self._lock:
                self.started.pop(m.transfer_uuid, None)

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
            if state is not None:
                n += 1
                self._say("Upload dropped", f"{state['filename']}: not finished within {self.timeout_s:g} s; try again")
        return n
