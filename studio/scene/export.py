"""The 3D scene as a file: a standalone HTML page or a ``.viser`` recording.

viser 1.1.1 serialises only the server-wide scene (``ViserServer.get_scene_serializer()`` and
``server.scene.as_html()``), while each studio tab draws into its own client scene. So an export
starts a private, throw-away ``ViserServer`` on 127.0.0.1 (an ephemeral port, no client ever
connects), draws the session into its shared scene with the same :class:`SceneLayer` the tab
uses, serialises it and stops the server. The HTML page embeds viser's client build and the
scene; it opens offline in any browser. The ``.viser`` file plays back with viser's client
(``?playbackPath=``) or ``viser-client``.
"""

from __future__ import annotations

import contextlib
import io
import threading
from typing import Any

from .camera import camera_pose_for
from .layers import SceneLayer, setup_lighting

__all__ = ["scene_html", "scene_recording"]

_LOCK = threading.Lock()


@contextlib.contextmanager
def _scratch_server():
    import viser

    with contextlib.redirect_stdout(io.StringIO()):  # viser prints a banner for every server
        server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        yield server
    finally:
        with contextlib.redirect_stdout(io.StringIO()):
            server.stop()


def _draw(server: Any, session: Any) -> None:
    setup_lighting(server.scene)
    layer = SceneLayer(server.scene, session, subscribe=False)
    layer.draw_all()
    pos, look = camera_pose_for(session.grid, "oblique", panel_fraction=0.0)
    server.initial_camera.position = tuple(pos)
    server.initial_camera.look_at = tuple(look)
    server.initial_camera.up = (0.0, 0.0, 1.0)


def scene_html(session: Any, *, dark_mode: bool = True) -> str:
    """A self-contained HTML page of the session's scene (map, robot, markers, plan)."""
    with _LOCK, _scratch_server() as server:
        _draw(server, session)
        return server.scene.as_html(dark_mode=dark_mode)


def scene_recording(session: Any) -> bytes:
    """The session's scene as a ``.viser`` recording."""
    with _LOCK, _scratch_server() as server:
        _draw(server, session)
        return server.get_scene_serializer().serialize()
