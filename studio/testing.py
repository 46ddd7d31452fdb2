"""A headless stand-in for a browser tab, for tests and benchmarks (no Chromium needed).

:class:`FakeClient` speaks viser's websocket protocol: it connects with the ``viser-v<version>``
subprotocol, reports a camera (which is what makes the server treat it as connected), answers
localStorage requests from a dict (so it can "reload" with the same session id), decodes every
frame the server sends (counting bytes per message type) and can send scene clicks and
rectangle selects as the real client does.
"""

from __future__ import annotations

import threading
import time
from collections import defaultdict
from typing import TYPE_CHECKING, Any, Literal, Sequence

import msgspec
import numpy as np
import zstandard

if TYPE_CHECKING:
    from viser._messages import KeyModifier

__all__ = ["FakeClient", "frame_messages", "sleeping_plan", "spinning_plan", "wait_for"]


def wait_for(pred, timeout: float = 60.0, step: float = 0.02):
    """Poll ``pred()`` every ``step`` seconds until it returns something truthy, and return that;
    raise ``AssertionError`` after ``timeout`` seconds (a deadline for tests, not a timing)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        v = pred()
        if v:
            return v
        time.sleep(step)
    raise AssertionError("condition not met in time")


def sleeping_plan(req: Any) -> None:
    """A planning-child target for tests: sleeps ``req.params`` seconds (a planner that runs long)."""
    time.sleep(float(req.params or 60.0))


def spinning_plan(req: Any, progress: Any = None, *, pid_dir: str | None = None) -> None:
    """A planner for tests that does not end by itself and keeps a core busy. With ``pid_dir`` (or
    ``$SPRAYPATH_TEST_PID_DIR``) it first writes an empty file named by its process id there, so
    a test can tell the computation runs and see when its process is gone; it returns once a file
    ``stop`` appears there (so a run on a thread, which nothing can kill, ends with the test).
    Pass ``pid_dir`` (``functools.partial``) to a child from a forkserver: the forkserver's
    environment is the one it started with, not the test's."""
    import os
    from pathlib import Path

    d = pid_dir or os.environ.get("SPRAYPATH_TEST_PID_DIR")
    if d:
        (Path(d) / str(os.getpid())).write_text("")
    x, n = 0, 0
    while True:
        x = (x * 1103515245 + 12345) % 2147483648
        n += 1
        if n % 100_000 == 0 and d and (Path(d) / "stop").exists():
            return


def frame_messages(frame: bytes) -> list[dict]:
    """The message dicts of one server -> client websocket frame (binary payloads not resolved)."""
    inner_len = int.from_bytes(frame[0:8], "little")
    comp_len = int.from_bytes(frame[8:16], "little")
    inner = zstandard.ZstdDecompressor().decompress(frame[16 : 16 + comp_len], max_output_size=inner_len)
    doc = msgspec.msgpack.decode(inner)
    return list(doc.get("messages", []))


def _vec3(v: Sequence[float] | np.ndarray) -> tuple[float, float, float]:
    x, y, z = (float(c) for c in v)
    return x, y, z


def _vec2(v: Sequence[float] | np.ndarray) -> tuple[float, float]:
    x, y = (float(c) for c in v)
    return x, y


class FakeClient:
    """One fake browser tab connected to a viser server on ``127.0.0.1:port``."""

    def __init__(self, port: int, *, storage: dict[str, str] | None = None, aspect: float = 1.6, width: int = 1280,
                 path: str = "", headers: dict[str, str] | None = None) -> None:
        import viser
        from viser import _messages
        from websockets.sync.client import connect
        from websockets.typing import Subprotocol

        self._m = _messages
        self.storage = storage if storage is not None else {}
        """This tab's localStorage (share the dict between two clients to model one browser)."""
        self.frames: list[tuple[float, int, list[str]]] = []
        """``(time, bytes, message types)`` of every frame received."""
        self.bytes_by_type: defaultdict[str, float] = defaultdict(float)
        self.named: list[tuple[float, str, str]] = []
        """``(time, message type, node name)`` of every received message that names a scene node."""
        self.lock = threading.Lock()
        self.ws = connect(f"ws://127.0.0.1:{port}{path}", subprotocols=[Subprotocol(f"viser-v{viser.__version__}")], max_size=2**28,
                          open_timeout=10, additional_headers=headers)
        self._closed = False
        self._thread = threading.Thread(target=self._recv_loop, daemon=True)
        self._thread.start()
        self.camera: dict[str, Any] = dict(  # Any: the fields of viser's ViewerCameraMessage, of several types
            wxyz=(1.0, 0.0, 0.0, 0.0), position=(0.0, 0.0, 10.0), fov=1.309, near=0.01, far=1000.0,
            image_height=int(width / aspect), image_width=width, look_at=(0.0, 0.0, 0.0), up_direction=(0.0, 0.0, 1.0),
        )
        self.send_camera()

    # ------------------------------------------------------------------ io
    def _send(self, msg: Any) -> None:
        self.ws.send(msgspec.msgpack.encode(msg.as_serializable_dict()))

    def send_camera(self, **changes: Any) -> None:
        self.camera.update(changes)
        self._send(self._m.ViewerCameraMessage(**self.camera))

    def _recv_loop(self) -> None:
        while not self._closed:
            try:
                frame = self.ws.recv(timeout=0.5)
            except TimeoutError:
                continue
            except Exception:
                return
            if not isinstance(frame, (bytes, bytearray)):
                continue
            try:
                msgs = frame_messages(bytes(frame))
            except Exception:
                continue
            types = [m.get("type", "?") for m in msgs]
            with self.lock:
                self.frames.append((time.monotonic(), len(frame), types))
                for t in types:
                    self.bytes_by_type[t] += len(frame) / max(1, len(types))
                now = self.frames[-1][0]
                self.named.extend((now, m.get("type", "?"), m["name"]) for m in msgs if isinstance(m.get("name"), str))
            for m in msgs:
                self._react(m)

    def _react(self, m: dict) -> None:
        t = m.get("type")
        if t == "LocalStorageGetItemRequestMessage":
            self._send(self._m.LocalStorageGetItemResponseMessage(value=self.storage.get(m["key"]), error=None,
                                                                 request_uuid=m["request_uuid"]))
        elif t == "LocalStorageSetItemMessage":
            self.storage[m["key"]] = m["value"]
        elif t == "LocalStorageRemoveItemMessage":
            self.storage.pop(m["key"], None)

    def close(self) -> None:
        self._closed = True
        try:
            self.ws.close()
        except Exception:
            pass
        self._thread.join(2.0)

    # ------------------------------------------------------------------ gestures
    def click(self, origin, direction, *, modifier: KeyModifier | None = None, screen_pos=(0.5, 0.5)) -> None:
        d = np.asarray(direction, dtype=np.float64)
        d = d / np.linalg.norm(d)
        self._send(self._m.ScenePointerMessage(
            event_type="click", ray_origin=_vec3(origin), ray_direction=_vec3(d),
            screen_pos=(_vec2(screen_pos),), modifier=modifier))

    def click_cell(self, grid, cell, *, height_m: float = 10.0, modifier: KeyModifier | None = None) -> None:
        """Click straight down onto the floor centre of ``cell``."""
        x, y = grid.cell_to_grid_m(cell)
        self.click((x, y, height_m), (0.0, 0.0, -1.0), modifier=modifier)

    def drag(self, name: str, phase: Literal["start", "update", "end"], point, *, grab=None, owner: str = "",
             modifier: KeyModifier | None = None,
             instance_index: int | None = None) -> None:
        """One scene-node drag message on node ``name`` (``phase`` ``"start"``/``"update"``/``"end"``)
        with the pointer at world ``point`` on the drag plane, as the browser sends it. ``owner``
        is the scene's owner id (``str(client_id)`` for a node made on ``client.scene``)."""
        g = _vec3(grab if grab is not None else point)
        self._send(self._m.SceneNodeDragMessage(
            phase=phase, name=name, instance_index=instance_index, start_position=g, start_screen_pos=(0.5, 0.5),
            end_position=_vec3(point), end_screen_pos=(0.5, 0.5), button="left", modifier=modifier,
            owner=owner))

    def rect_select(self, screen_min, screen_max, *, modifier: KeyModifier | None = None) -> None:
        self._send(self._m.ScenePointerMessage(
            event_type="rect-select", ray_origin=None, ray_direction=None,
            screen_pos=(_vec2(screen_min), _vec2(screen_max)), modifier=modifier))

    def send_gui(self, component_uuid: str, updates: dict[str, Any]) -> None:
        """Send a GUI update as a (possibly hostile) browser would: ``{"value": v}`` or anything."""
        self._send(self._m.GuiUpdateMessage(uuid=component_uuid, updates=updates))

    def start_upload(self, component_uuid: str, filename: str, *, size_bytes: int, part_count: int) -> str:
        """Declare an upload (and send no parts); returns its transfer id."""
        import uuid as _uuid

        tid = _uuid.uuid4().hex
        self._send(self._m.FileTransferStartUpload(
            source_component_uuid=component_uuid, transfer_uuid=tid, filename=filename,
            mime_type="application/octet-stream", part_count=part_count, size_bytes=size_bytes))
        return tid

    def send_part(self, component_uuid: str, transfer_id: str, index: int, content: bytes) -> None:
        self._send(self._m.FileTransferPart(source_component_uuid=component_uuid, transfer_uuid=transfer_id,
                                            part_index=index, content=content))

    def upload(self, component_uuid: str, filename: str, content: bytes, *, chunk: int = 512 * 1024) -> None:
        """Upload a file through an upload button (its handle's ``_impl.uuid``), as the browser does."""
        import uuid as _uuid

        tid = _uuid.uuid4().hex
        parts = [content[i : i + chunk] for i in range(0, len(content), chunk)]
        self._send(self._m.FileTransferStartUpload(
            source_component_uuid=component_uuid, transfer_uuid=tid, filename=filename,
            mime_type="application/octet-stream", part_count=len(parts), size_bytes=len(content)))
        for i, p in enumerate(parts):
            self._send(self._m.FileTransferPart(source_component_uuid=component_uuid, transfer_uuid=tid, part_index=i,
                                                content=p))

    # ------------------------------------------------------------------ measuring
    def mark(self) -> int:
        with self.lock:
            return len(self.frames)

    def bytes_since(self, mark: int) -> int:
        with self.lock:
            return sum(b for _, b, _ in self.frames[mark:])

    def types_since(self, mark: int) -> list[str]:
        with self.lock:
            return [t for _, _, ts in self.frames[mark:] for t in ts]

    def wait_quiet(self, quiet_s: float = 0.3, timeout_s: float = 10.0, *, since: int | None = None) -> None:
        """Wait until no frame has arrived for ``quiet_s`` (and, with ``since``, until at least one
        frame arrived after that :meth:`mark`)."""
        end = time.monotonic() + timeout_s
        while since is not None and self.mark() <= since and time.monotonic() < end:
            time.sleep(0.005)
        while time.monotonic() < end:
            with self.lock:
                last = self.frames[-1][0] if self.frames else 0.0
            if time.monotonic() - last >= quiet_s:
                return
            time.sleep(0.05)


# ---------------------------------------------------------------------- without a server
class RecordedNode:
    """A scene node a :class:`RecordingScene` made: its kind, name, keyword arguments and the
    arrays it was given (``args``), with the ``visible``/``remove()`` of a viser handle."""

    def __init__(self, scene: "RecordingScene", kind: str, name: str, args: tuple, kw: dict) -> None:
        self.scene, self.kind, self.name, self.args, self.kw = scene, kind, name, args, kw
        self.visible = kw.get("visible", True)
        self.removed = False
        for k in ("position", "wxyz", "scale"):
            setattr(self, k, kw.get(k))

    def remove(self) -> None:
        self.removed = True
        if self.scene.nodes.get(self.name) is self:
            del self.scene.nodes[self.name]

    def on_drag(self, *a: Any, **k: Any):
        return lambda fn: fn


class RecordingScene:
    """A stand-in for ``viser.SceneApi`` that records the live nodes by name (for drawing tests)."""

    def __init__(self) -> None:
        self.nodes: dict[str, RecordedNode] = {}

    def __getattr__(self, attr: str):
        if not attr.startswith("add_"):
            raise AttributeError(attr)

        def add(name: str, *args: Any, **kw: Any) -> RecordedNode:
            old = self.nodes.get(name)
            if old is not None:
                old.removed = True
            node = self.nodes[name] = RecordedNode(self, attr[4:], name, args, kw)
            return node

        return add
