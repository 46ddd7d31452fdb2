"""Export a whole run (map, paths, overlays, and the animation in time) as a viser recording or
a standalone HTML page that plays back without the server.

viser 1.1.1 records only the server-wide scene: ``ViserServer.get_scene_serializer()`` snapshots
``server.scene`` and then records every scene message sent after it, with
``StateSerializer.insert_sleep(dt)`` advancing the recording clock. A studio tab draws into its own
client scene, so, as studio.scene.export does for the static scene, a private throw-away
``ViserServer`` on 127.0.0.1 (ephemeral port, no client) gets the session's scene drawn by the same
:class:`studio.scene.layers.SceneLayer`, then the same animation drawer the tab uses plays every frame
into it with a sleep of one frame period between frames.

* ``.viser``: ``serializer.serialize()``; plays back in viser's client (``?playbackPath=`` or
  ``viser-client``), with its own play/pause, scrub bar and speed.
* HTML: ``serializer.as_html()``: viser's static client build (``viser/client/build/index.html``)
  with the recording embedded as base64 (``window.__VISER_EMBED_DATA__``); one file that plays in
  any browser, offline. GUI elements (the plots) are not part of a scene recording.
"""

from __future__ import annotations

from typing import Any, Callable

from ..scene.export import _LOCK, _scratch_server
from .frames import SequenceFrames, strided_steps

__all__ = ["record", "recording_bytes", "recording_html", "frame_schedule", "decode_recording"]

# One scratch viser server at a time, shared with the static scene export.


def frame_schedule(frames: Any, *, max_frames: int = 1500) -> list[tuple[int, float]]:
    """``(frame index, seconds it stays on screen)`` of every frame recorded: all frames (strided
    to ``max_frames``), each part of a sequence at its own suggested rate, the last frame held 2 s."""
    n = int(frames.n_frames)
    if n == 0:
        return []
    idx = strided_steps(n, max(2, max_frames))
    out: list[tuple[int, float]] = []
    for a, b in zip(idx, list(idx[1:]) + [None]):
        if isinstance(frames, SequenceFrames):
            part = frames.parts[frames.locate(int(a))[0]].frames
            fps = float(getattr(part, "suggested_fps", 20.0))
        else:
            fps = float(getattr(frames, "suggested_fps", 20.0))
        span = 1 if b is None else int(b - a)
        out.append((int(a), span / max(fps, 1e-3)))
    out[-1] = (out[-1][0], max(out[-1][1], 2.0))
    return out


def record(session: Any, frames: Any, *, grid: Any = None, options: dict | None = None, max_frames: int = 1500,
           progress: Callable[[float, str], None] | None = None, html: bool = False, dark_mode: bool = False) -> bytes | str:
    """Draw ``session``'s scene and play ``frames`` into a scratch server's recording; returns the
    ``.viser`` bytes, or the standalone HTML page with ``html=True``."""
    from .draw import SceneHider, make_drawer
    from ..scene.camera import camera_pose_for
    from ..scene.layers import SceneLayer

    g = grid if grid is not None else session.grid
    sched = frame_schedule(frames, max_frames=max_frames)
    with _LOCK, _scratch_server() as server:
        sc = server.scene
        sc.configure_default_lights(enabled=True, cast_shadow=False)
        sc.world_axes.visible = False
        layer = SceneLayer(sc, session, subscribe=False)
        layer.draw_all()
        pos, look = camera_pose_for(g, "oblique")
        server.initial_camera.position = tuple(pos)
        server.initial_camera.look_at = tuple(look)
        server.initial_camera.up = (0.0, 0.0, 1.0)
        drawer = make_drawer(sc, g, frames, **(options or {}))
        SceneHider(sc).hide(drawer.hides())
        if sched:
            drawer.show(sched[0][0])
        ser = server.get_scene_serializer()
        for i, (k, dt) in enumerate(sched):
            if i:
                drawer.show(k)
            ser.insert_sleep(float(dt))
            if progress is not None and i % 50 == 0:
                progress(i / max(1, len(sched)), f"Recording frame {i + 1} / {len(sched)}")
        return ser.as_html(dark_mode=dark_mode) if html else ser.serialize()


def recording_bytes(session: Any, frames: Any, **kw: Any) -> bytes:
    """The run as a ``.viser`` recording."""
    out = record(session, frames, html=False, **kw)
    assert isinstance(out, bytes)
    return out


def recording_html(session: Any, frames: Any, **kw: Any) -> str:
    """The run as one self-contained HTML page that plays back offline."""
    out = record(session, frames, html=True, **kw)
    assert isinstance(out, str)
    return out


def decode_recording(data: bytes) -> dict:
    """The message list of a ``.viser`` recording (for tests): ``{"durationSeconds", "messages", ...}``."""
    import msgspec.msgpack
    import zstandard

    inner_size = int.from_bytes(data[:8], "little")
    raw = zstandard.ZstdDecompressor().decompress(data[8:], max_output_size=inner_size)
    n = int.from_bytes(raw[:8], "little")
    return msgspec.msgpack.decode(raw[8 : 8 + n])

