"""The robot's swept footprint as a floor texture, and the painter that draws it off the plan's path.

* :func:`footprint_index` / :func:`footprint_poses_index`: the swept disc (or a rectangle's union
  of oriented polygons) as a ``uint8`` index image: 0 outside, 1 covered, 2 covered where the
  clearance is tight. :func:`footprint_rgba` / :func:`footprint_poses_rgba` colour it with
  :data:`PALETTE`.
* :func:`palette_png`: that index image as a 2-bit palette PNG with transparency (a few KB, about
  10x faster to encode than the RGBA PNG viser would make of the same pixels).
* :class:`FootprintPainter`: one thread per scene layer that rasterises, encodes and sends the
  newest plan's texture after the plan itself is drawn; a texture whose plan was superseded in
  the meantime is dropped, never drawn.
"""

from __future__ import annotations

import io
import math
import threading
import traceback
from typing import Any, Callable

import numpy as np

from . import overlays as ov

__all__ = ["PALETTE", "footprint_index", "footprint_rgba", "footprint_poses_index", "footprint_poses_rgba",
           "footprint_texture", "palette_png", "add_index_image", "FootprintPainter"]

PALETTE = np.array([(0, 0, 0, 0), (*ov.FOOTPRINT_RGB, 92), (*ov.FOOTPRINT_UNSAFE_RGB, 150)], dtype=np.uint8)
"""RGBA of the index image's values: 0 transparent, 1 the ribbon, 2 the ribbon where tight."""

Box = tuple[float, float, float, float]


def footprint_poses_index(poses_m: np.ndarray, clearance_m: np.ndarray, footprint: Any, margin_m: float, *,
                          pixel_m: float, max_px: int = 1024) -> tuple[np.ndarray, Box]:
    """A rectangular robot's footprint swept along its poses ``(M, 3)`` (grid frame [m, rad]) as an
    index image (:data:`PALETTE`): the union of the oriented polygon at every pose
    (:func:`core.clearance.polygon.polygons_raster`), 2 where a pose whose polygon keeps less than
    ``margin_m`` (``clearance_m[i]``) covers the pixel. Returns ``(index [h, w], (x0, y0, x1, y1))``."""
    from spraypath.core.clearance.polygon import polygons_raster

    q = np.ascontiguousarray(np.asarray(poses_m, dtype=np.float64).reshape(-1, 3))
    c = np.asarray(clearance_m, dtype=np.float64).reshape(-1)
    r = float(footprint.circumscribed_radius_m)
    lo, hi = q[:, :2].min(axis=0) - r - 2 * pixel_m, q[:, :2].max(axis=0) + r + 2 * pixel_m
    px = float(max(pixel_m, (hi - lo).max() / max_px))
    w, h = (int(math.ceil(v)) for v in (hi - lo) / px)
    tight = np.ascontiguousarray(c < float(margin_m) - 1e-9) if len(c) == len(q) else np.zeros(len(q), bool)
    cover = polygons_raster(np.ascontiguousarray(footprint.vertices_m, np.float64), q, float(lo[0]), float(lo[1]),
                            px, w, h, tight)
    idx = np.zeros((h, w), np.uint8)
    idx[cover == 1] = 1
    idx[cover == 2] = 2
    return idx, (float(lo[0]), float(lo[1]), float(lo[0] + w * px), float(lo[1] + h * px))


def footprint_poses_rgba(poses_m: np.ndarray, clearance_m: np.ndarray, footprint: Any, margin_m: float, *,
                         pixel_m: float, max_px: int = 1024) -> tuple[np.ndarray, Box]:
    """:func:`footprint_poses_index` coloured: ``(rgba [h, w, 4], box)``, red
    (:data:`overlays.FOOTPRINT_UNSAFE_RGB`) where a tight pose covers the pixel."""
    idx, box = footprint_poses_index(poses_m, clearance_m, footprint, margin_m, pixel_m=pixel_m, max_px=max_px)
    return PALETTE[idx], box


def footprint_index(points_m: np.ndarray, clearance_m: np.ndarray, radius_m: float, bound_m: float, *,
                    pixel_m: float, max_px: int = 1024) -> tuple[np.ndarray, Box]:
    """The robot's disc swept along the polyline ``points_m`` (grid frame [m]) as an index image
    (:data:`PALETTE`) in grid order (row 0 at -y), and the ``(x0, y0, x1, y1)`` [m] it covers. A
    pixel is covered when its centre lies within ``radius_m`` of the polyline (the exact swept
    disc, up to one pixel); it is 2 (tight) when the nearest stretch of the path keeps less than
    ``bound_m`` (radius + margin; the smaller clearance of the stretch's two samples), else 1.
    Pixels are ``pixel_m`` wide, coarser if the texture would exceed ``max_px`` a side."""
    from scipy.spatial import cKDTree

    p = np.asarray(points_m, dtype=np.float64).reshape(-1, 2)
    c = np.asarray(clearance_m, dtype=np.float64).reshape(-1)
    r = float(radius_m)
    lo, hi = p.min(axis=0) - r - 2 * pixel_m, p.max(axis=0) + r + 2 * pixel_m
    px = float(max(pixel_m, (hi - lo).max() / max_px))
    w, h = (int(math.ceil(v)) for v in (hi - lo) / px)
    # the polyline, densified to half a pixel; each point carries its stretch's clearance
    if len(p) > 1:
        seg = np.hypot(*np.diff(p, axis=0).T)
        k = np.maximum(1, np.ceil(seg / (0.5 * px)).astype(np.int64))
        i = np.repeat(np.arange(len(p) - 1), k)
        t = (np.arange(int(k.sum())) - np.repeat(np.cumsum(k) - k, k) + 1) / np.repeat(k, k)
        q = np.concatenate([p[:1], p[i] + (p[i + 1] - p[i]) * t[:, None]])
        qc = np.concatenate([c[:1], np.minimum(c[:-1], c[1:])[i]])
    else:
        q, qc = p, c[:1]
    ij = np.clip(np.floor((q - lo) / px).astype(np.int64), 0, [w - 1, h - 1])
    # the seed pixels (those holding a sample, row-major) and the smallest clearance in each
    lin = ij[:, 1] * w + ij[:, 0]
    order = np.argsort(lin, kind="stable")
    lin_sorted = lin[order]
    first = np.flatnonzero(np.r_[True, lin_sorted[1:] != lin_sorted[:-1]])
    seed_lin = lin_sorted[first]
    seed_c = np.minimum.reduceat(qc[order], first)
    sy, sx = np.divmod(seed_lin, w)
    # nearest seed of each pixel within the radius: only the band round the path is searched
    # (every pixel within kk pixels of a seed, kk > the radius in pixels), not the whole texture
    kk = int(math.ceil(r / px)) + 1
    off = np.arange(-kk, kk + 1)
    cy = np.clip(sy[:, None, None] + off[None, :, None], 0, h - 1)
    cx = np.clip(sx[:, None, None] + off[None, None, :], 0, w - 1)
    band = np.zeros(h * w, bool)
    band[(cy * w + cx).reshape(-1)] = True
    by, bx = np.divmod(np.flatnonzero(band), w)
    dist, idx = cKDTree(np.column_stack([sx, sy])).query(np.column_stack([bx, by]), distance_upper_bound=r / px + 1e-9)
    inside_b = np.isfinite(dist) & (dist * px <= r)
    bx, by, idx = bx[inside_b], by[inside_b], idx[inside_b]
    tight = seed_c[idx] < bound_m - 1e-9
    out = np.zeros((h, w), np.uint8)
    out[by, bx] = np.where(tight, 2, 1)
    return out, (float(lo[0]), float(lo[1]), float(lo[0] + w * px), float(lo[1] + h * px))


def footprint_rgba(points_m: np.ndarray, clearance_m: np.ndarray, radius_m: float, bound_m: float, *,
                   pixel_m: float, max_px: int = 1024) -> tuple[np.ndarray, Box]:
    """:func:`footprint_index` coloured: ``(rgba [h, w, 4] in grid order (row 0 at -y), box)``, red
    (:data:`overlays.FOOTPRINT_UNSAFE_RGB`) where tight, else :data:`overlays.FOOTPRINT_RGB`."""
    idx, box = footprint_index(points_m, clearance_m, radius_m, bound_m, pixel_m=pixel_m, max_px=max_px)
    return PALETTE[idx], box


def footprint_texture(outcome: Any) -> tuple[np.ndarray, Box] | None:
    """The index image and box of a :class:`studio.plan_service.PlanOutcome`'s swept footprint
    (None when it has none: a failed plan, no robot, no samples). The disc along the smoothed
    curve (or the cell path), red where the exact clearance is below radius + margin; a
    rectangular robot: the union of its oriented rectangles at the plan's poses, red where the
    polygon keeps less than the margin."""
    robot = getattr(outcome, "robot", None)
    pts = getattr(outcome, "footprint_path_m", None)
    clr = getattr(outcome, "footprint_clearance_m", None)
    poses = getattr(outcome, "footprint_poses_m", None)
    if robot is None or pts is None or clr is None or len(pts) < 1 or not outcome.success:
        return None
    g = outcome.grid
    if robot.footprint is not None and poses is not None and len(poses):
        return footprint_poses_index(poses, clr, robot.footprint, robot.margin_m,
                                     pixel_m=min(0.5 * g.resolution, robot.inscribed_radius_m / 6))
    if len(pts) < 2:
        return None
    return footprint_index(pts, clr, robot.radius_m, robot.bound_m, pixel_m=min(0.5 * g.resolution, robot.radius_m / 6))


def palette_png(index: np.ndarray, palette: np.ndarray = PALETTE) -> bytes:
    """``index`` (``uint8 [h, w]``, values < ``len(palette)``) as a palette PNG whose colours and
    alphas are ``palette`` (RGBA rows): decoded, it is exactly ``palette[index]``."""
    from PIL import Image

    pal = np.asarray(palette, np.uint8)
    img = Image.fromarray(np.ascontiguousarray(index, np.uint8), mode="P")
    img.putpalette(pal[:, :3].reshape(-1).tolist())
    buf = io.BytesIO()
    img.save(buf, format="PNG", compress_level=1, transparency=bytes(pal[:, 3].tolist()))
    return buf.getvalue()


def add_index_image(scene: Any, name: str, index: np.ndarray, box: Box, *, z: float, visible: bool,
                    palette: np.ndarray = PALETTE, png: bytes | None = None) -> Any:
    """Add the index image as a floor texture covering ``box`` at height ``z``. A viser scene gets
    the palette PNG (:func:`palette_png`, or ``png`` if given) through viser's own image message;
    any other scene (a test's recorder) gets ``scene.add_image`` of the RGBA pixels."""
    x0, y0, x1, y1 = box
    width, height = float(x1 - x0), float(y1 - y0)
    position = ((x0 + x1) / 2, (y0 + y1) / 2, float(z))
    try:
        from viser import SceneApi, _messages
        from viser._scene_handles import ImageHandle
    except ImportError:  # pragma: no cover - viser is a studio dependency
        SceneApi = None  # type: ignore[misc, assignment]
    if SceneApi is None or not isinstance(scene, SceneApi):
        return scene.add_image(name, palette[index], render_width=width, render_height=height, format="png",
                               position=position, cast_shadow=False, receive_shadow=False, visible=visible)
    msg = _messages.ImageMessage(name=name, props=_messages.ImageProps(
        _format="png", _data=palette_png(index, palette) if png is None else png, render_width=width,
        render_height=height, cast_shadow=False, receive_shadow=False, scale=1.0))
    handle = ImageHandle._make(scene, msg, name, (1.0, 0.0, 0.0, 0.0), position, visible)
    handle._image = palette[index]
    handle._jpeg_quality = None
    handle._user_format = "png"
    return handle


class FootprintPainter:
    """Draws plans' footprint textures on one thread, newest first, never a stale one.

    ``submit(gen, outcome)`` queues the texture of plan number ``gen`` (replacing a queued one);
    the thread rasterises and encodes it (:func:`footprint_texture`, :func:`palette_png`) and
    hands ``(gen, index, box, png)`` to ``deliver``, which draws it only if ``gen`` is still the
    layer's plan (it checks under the layer's lock). ``current()`` is asked before the work
    starts and after it, so a texture superseded meanwhile costs no drawing at all."""

    def __init__(self, deliver: Callable[[int, np.ndarray, Box, bytes], None], current: Callable[[], int],
                 *, name: str = "footprint") -> None:
        self._deliver = deliver
        self._current = current
        self._cv = threading.Condition()
        self._job: tuple[int, Any] | None = None
        self._busy = False
        self._stop = False
        self._thread: threading.Thread | None = None
        self._name = name
        self.drawn = 0
        """Textures delivered (for tests and benchmarks)."""
        self.dropped = 0
        """Textures skipped because a newer plan came first."""

    def submit(self, gen: int, outcome: Any) -> None:
        with self._cv:
            if self._stop:
                return
            if self._job is not None:
                self.dropped += 1
            self._job = (gen, outcome)
            if self._thread is None:
                self._thread = threading.Thread(target=self._loop, name=self._name, daemon=True)
                self._thread.start()
            self._cv.notify_all()

    def wait_idle(self, timeout: float = 30.0) -> bool:
        """Block until nothing is queued or being drawn (tests, benchmarks)."""
        import time

        end = time.monotonic() + timeout
        with self._cv:
            while self._job is not None or self._busy:
                left = end - time.monotonic()
                if left <= 0:
                    return False
                self._cv.wait(left)
        return True

    def stop(self) -> None:
        with self._cv:
            self._stop = True
            self._job = None
            self._cv.notify_all()

    def _loop(self) -> None:
        while True:
            with self._cv:
                while self._job is None and not self._stop:
                    self._cv.wait()
                if self._stop:
                    return
                gen, outcome = self._job  # type: ignore[misc]
                self._job = None
                self._busy = True
            try:
                if gen == self._current():
                    tex = footprint_texture(outcome)
                    if tex is not None and gen == self._current():
                        png = palette_png(tex[0])
                        if gen == self._current():
                            self._deliver(gen, tex[0], tex[1], png)
                            self.drawn += 1
                        else:
                            self.dropped += 1
                    elif tex is not None:
                        self.dropped += 1
                else:
                    self.dropped += 1
            except Exception:  # a drawing bug must not stop later plans' textures
                traceback.print_exc()
            finally:
                with self._cv:
                    self._busy = False
                    self._cv.notify_all()
