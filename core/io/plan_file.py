"""Read back a plan document written by ``spraypath plan --out`` (or the studio's JSON export).

The document's metres are in the map frame (``frame``: map_server's origin ``[x, y, yaw]`` and the
resolution). :func:`read_plan_path` checks that it was made for the same map frame, takes the
smoothed curve (else the cell centres), and returns it in the grid frame that the core computes
in, so a spray or tracking run can follow a path planned earlier. Every problem is a
``ValueError`` naming the file and what is wrong.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..grid import GridMap

__all__ = ["read_plan_path"]


def read_plan_path(path: str | Path, grid: GridMap, *, what: str | None = None) -> np.ndarray:
    """The followed path of the plan document at ``path``, ``(N, 2)`` grid-frame metres of ``grid``.

    ``what`` names the file in messages (default ``plan file PATH``; the CLI passes its option).
    Refused: a missing or unreadable file, not a JSON object, a plan that found no path, a map frame
    (origin, yaw, resolution) other than ``grid``'s, no path, non-finite points, a point off the map.
    """
    label = what or f"plan file {path}"
    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ValueError(f"{label}: no such file") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{label}: not a readable JSON plan ({exc.__class__.__name__})") from None
    if not isinstance(doc, dict):
        raise ValueError(f"{label}: expected a JSON object from `spraypath plan --out`")
    if doc.get("success") is False:
        raise ValueError(f"{label}: the plan found no path ({doc.get('reason') or 'no reason given'})")
    frame = doc.get("frame")
    if isinstance(frame, dict) and isinstance(frame.get("origin"), list) and len(frame["origin"]) == 3:
        try:
            o = [float(v) for v in frame["origin"]]
            res = float(frame.get("resolution_m", grid.resolution))
        except (TypeError, ValueError):
            raise ValueError(f"{label}: its 'frame' is not an origin [x, y, yaw] and a resolution") from None
        mine = [grid.origin[0], grid.origin[1], grid.yaw_rad]
        if any(abs(a - b) > 1e-6 for a, b in zip(o, mine)) or abs(res - grid.resolution) > 1e-9:
            raise ValueError(f"{label}: the plan's map frame (origin {o}, {res:g} m/cell) is not this map's "
                             f"(origin {mine}, {grid.resolution:g} m/cell)")
    pts = doc.get("smoothed_m") or doc.get("points_m")
    if not pts:
        raise ValueError(f"{label}: no 'smoothed_m' or 'points_m' path in it")
    try:
        arr = np.asarray(pts, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{label}: the path must be a list of [x_m, y_m] points") from None
    if arr.ndim != 2 or arr.shape[1] != 2 or len(arr) < 1 or not np.isfinite(arr).all():
        raise ValueError(f"{label}: the path must be a list of finite [x_m, y_m] points")
    arr = grid.from_map_frame(arr)  # the plan's metres are in the map frame; ours in the grid frame
    cells = grid.world_to_cell(arr)
    off = (cells[:, 0] < 0) | (cells[:, 0] >= grid.width) | (cells[:, 1] < 0) | (cells[:, 1] >= grid.height)
    if off.any():
        i = int(np.argmax(off))
        q = grid.to_map_frame(arr[i])
        raise ValueError(f"{label}: point {i} ({q[0]:.3f}, {q[1]:.3f} m) is off the map "
                         f"{grid.name or ''} (is the plan for another map?)")
    return arr
