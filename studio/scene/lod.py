"""Level of detail for the obstacle chunks of a big map: which chunks are 3D blocks, which are flat.

The scene draws obstacles in square chunks (:func:`studio.scene.meshing.chunk_size_for`). On a small
map every chunk is a batched mesh of merged boxes (:func:`studio.scene.meshing.greedy_boxes`). On a big
one, a software renderer cannot draw one box per obstacle run (a 2000 x 2000 random map at 10% is
about 350 000 boxes), so a chunk has one of two representations:

``"blocks"``
    the 3D boxes, as on a small map;
``"flat"``
    one floor texture of the chunk (:func:`chunk_rgba`: one pixel per cell, the wall colour with
    a darker rim on the obstacle cells that face free space, transparent elsewhere): two
    triangles and a PNG of a few kilobytes, whatever the chunk holds.

:func:`choose_blocks` decides, from numbers only (no viser): everything is blocks while the
whole map's obstacle cells fit :attr:`LodParams.block_budget`; otherwise, in this order while
the budget lasts: the chunk edited last (always, even over the budget), the chunks the camera
is close to (one of their cells spans at least :attr:`LodParams.near_px` screen pixels), nearest
first, then the other recently edited chunks (:attr:`LodParams.keep_edited`, newest first).
Everything else is flat. The cost of a chunk is its number of obstacle cells (an upper bound of
its boxes, known without meshing).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np

__all__ = ["FLAT_WALL_RGB", "LodParams", "CameraView", "chunk_costs", "choose_blocks", "chunk_rgba", "cell_pixels", "FLAT", "BLOCKS"]

FLAT = "flat"
BLOCKS = "blocks"
FLAT_WALL_RGB = (176, 166, 154)
"""Colour of a wall on a flat chunk: the lit top of a block as the scene's lights show it (the
texture is not lit), so flat and 3D chunks side by side read as the same walls."""


@dataclass(frozen=True)
class LodParams:
    """When the studio draws obstacle chunks as 3D blocks rather than flat textures."""

    block_budget: int = 50_000
    """Obstacle cells [count] drawn as blocks at most (over all block chunks; a chunk's cells
    bound its merged boxes). A map with fewer obstacle cells is drawn in blocks throughout."""
    near_px: float = 3.0
    """A chunk becomes blocks when one cell at its nearest point spans at least this many screen
    pixels [px] (closer camera, larger cells)."""
    keep_edited: int = 8
    """The chunks edited most recently [count] are blocks whatever the camera (edits are seen in
    3D where they happen) while the budget left by the chunks near the camera lasts; the last one
    edited is blocks even beyond the budget."""

    def __post_init__(self) -> None:
        if not (isinstance(self.block_budget, int) and self.block_budget >= 0):
            raise ValueError(f"block_budget must be an int >= 0, got {self.block_budget!r}")
        if not (math.isfinite(self.near_px) and self.near_px > 0):
            raise ValueError(f"near_px must be > 0 [px], got {self.near_px!r}")
        if not (isinstance(self.keep_edited, int) and self.keep_edited >= 0):
            raise ValueError(f"keep_edited must be an int >= 0, got {self.keep_edited!r}")


@dataclass(frozen=True)
class CameraView:
    """What the LOD choice needs of a camera: where it is and how many pixels a radian spans."""

    position: tuple[float, float, float]
    """Camera position [m], scene (grid) frame."""
    fov_rad: float = 1.309
    """Vertical field of view [rad]."""
    image_height_px: float = 800.0
    """Height of the canvas [px]."""

    @property
    def px_per_rad(self) -> float:
        return float(self.image_height_px) / max(float(self.fov_rad), 1e-6)


def chunk_costs(occupancy: np.ndarray, size: int) -> np.ndarray:
    """Obstacle cells per chunk: ``[ny, nx]`` int64, chunk ``(cx, cy)`` at ``[cy, cx]``."""
    occ = np.asarray(occupancy, dtype=bool)
    h, w = occ.shape
    ny, nx = -(-h // size), -(-w // size)
    pad = np.zeros((ny * size, nx * size), np.int32)
    pad[:h, :w] = occ
    return pad.reshape(ny, size, nx, size).sum(axis=(1, 3), dtype=np.int64)


def cell_pixels(view: CameraView, resolution_m: float, distance_m: np.ndarray) -> np.ndarray:
    """Screen size [px] of one cell of ``resolution_m`` seen face-on at ``distance_m``."""
    d = np.maximum(np.asarray(distance_m, dtype=np.float64), 1e-9)
    return float(resolution_m) / d * view.px_per_rad


def choose_blocks(
    costs: np.ndarray,
    size: int,
    *,
    resolution_m: float,
    origin_m: Sequence[float] = (0.0, 0.0),
    view: CameraView | None = None,
    edited: Iterable[tuple[int, int]] = (),
    params: LodParams | None = None,
) -> frozenset[tuple[int, int]]:
    """The chunks ``(cx, cy)`` (with at least one obstacle cell) to draw as 3D blocks.

    ``costs`` is :func:`chunk_costs`; ``edited`` lists edited chunks, newest first; ``view`` the
    camera (None: no chunk is near). See the module text for the rule.
    """
    p = params if params is not None else LodParams()
    c = np.asarray(costs, dtype=np.int64)
    ny, nx = c.shape
    nz = c > 0
    if int(c.sum()) <= p.block_budget:
        ys, xs = np.nonzero(nz)
        return frozenset(zip(xs.tolist(), ys.tolist()))
    out: set[tuple[int, int]] = set()
    used = 0
    recent = [(int(k[0]), int(k[1])) for k in list(edited)[: p.keep_edited]]
    recent = [k for k in recent if 0 <= k[0] < nx and 0 <= k[1] < ny and nz[k[1], k[0]]]

    def take(key: tuple[int, int], *, always: bool = False) -> None:
        nonlocal used
        cost = int(c[key[1], key[0]])
        if key not in out and (always or used + cost <= p.block_budget):
            out.add(key)
            used += cost

    if recent:
        take(recent[0], always=True)
    if view is None:
        for key in recent[1:]:
            take(key)
        return frozenset(out)
    ys, xs = np.nonzero(nz)
    res = float(resolution_m)
    ext = size * res
    x0 = float(origin_m[0]) + xs * ext
    y0 = float(origin_m[1]) + ys * ext
    px, py, pz = (float(v) for v in view.position)
    dx = np.maximum(np.maximum(x0 - px, px - (x0 + ext)), 0.0)
    dy = np.maximum(np.maximum(y0 - py, py - (y0 + ext)), 0.0)
    dist = np.sqrt(dx * dx + dy * dy + pz * pz)
    near = cell_pixels(view, res, dist) >= p.near_px
    for i in np.nonzero(near)[0][np.argsort(dist[near], kind="stable")]:
        take((int(xs[i]), int(ys[i])))
    for key in recent[1:]:
        take(key)
    return frozenset(out)


def chunk_rgba(occupancy: np.ndarray, rgb: Sequence[int] = FLAT_WALL_RGB, *, rim: float = 0.68) -> np.ndarray:
    """The flat representation of one chunk: ``[h, w, 4]`` uint8 in grid order (row 0 = y0),
    ``rgb`` on obstacle cells, darkened by ``rim`` on those with a free 4-neighbour inside the
    chunk (the outline of each wall, so a block of walls reads as relief from afar), transparent
    on free cells."""
    occ = np.asarray(occupancy, dtype=bool)
    h, w = occ.shape
    img = np.zeros((h, w, 4), np.uint8)
    if not occ.any():
        return img
    inner = occ.copy()
    inner[1:, :] &= occ[:-1, :]
    inner[:-1, :] &= occ[1:, :]
    inner[:, 1:] &= occ[:, :-1]
    inner[:, :-1] &= occ[:, 1:]
    base = np.asarray(rgb, dtype=np.float64)[:3]
    img[occ, :3] = np.clip(base * rim, 0, 255).astype(np.uint8)
    img[inner, :3] = np.clip(base, 0, 255).astype(np.uint8)
    img[occ, 3] = 255
    return img
