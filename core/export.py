"""Headless exporters: a planned path as CSV, JSON or a ROS ``nav_msgs/Path`` YAML, metrics as JSON.

Every exporter writes **metres in the map frame** (``docs/conventions.md``): give it a
:class:`core.frames.MapPath` (:func:`core.frames.path_in_map_frame` of a grid-frame path, as
planners return them: the one place the origin's yaw is applied to positions and headings), or
``(N, 2)`` points already in the map frame; never cells.
Each pose also carries a heading ``yaw_rad``, because ``nav_msgs/Path`` poses need an orientation
and a controller following a CSV usually wants one: the robot's own heading when the caller gives
it (``yaw_rad=``, e.g. the poses of a rectangular robot's heading-aware plan, map frame), else the
direction of travel (the heading of the segment leaving the point, the last point repeating the
previous heading).

Each writer has a reader (``read_path_csv``, ``read_path_json``, ``read_path_ros_yaml``) that
parses the text back into an ``(N, 2)`` array, so an export can be checked by a round trip. The
studio only calls these; it never formats a path itself.
"""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import asdict, is_dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from .frames import MapPath
from .headings import as_path_points as _as_points
from .headings import path_yaws_rad as path_yaws_rad

__all__ = [
    "path_yaws_rad",
    "path_to_csv",
    "path_to_json",
    "path_to_ros_yaml",
    "metrics_to_json",
    "document_to_json",
    "followed_path_m",
    "read_path_csv",
    "read_path_json",
    "read_path_ros_yaml",
    "PATH_CSV_COLUMNS",
]

PATH_CSV_COLUMNS = ("index", "x_m", "y_m", "yaw_rad", "s_m")
"""Columns of :func:`path_to_csv`: waypoint index, map-frame position [m], heading [rad], arc
length from the first point [m]."""


def _arc_length(p: np.ndarray) -> np.ndarray:
    if len(p) == 0:
        return np.zeros(0)
    return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(p, axis=0).T))])


def _points_and_yaws(points_m: Any, yaw_rad: Any) -> tuple[np.ndarray, np.ndarray]:
    """``(points, headings)`` of a :class:`~core.frames.MapPath` (its own headings unless
    ``yaw_rad`` is given) or of map-frame points."""
    if isinstance(points_m, MapPath):
        p = _as_points(points_m.points_m)
        return p, _yaws(p, points_m.yaw_rad if yaw_rad is None else yaw_rad)
    p = _as_points(points_m)
    return p, _yaws(p, yaw_rad)


def _yaws(p: np.ndarray, yaw_rad: Any) -> np.ndarray:
    """The heading of each point: ``yaw_rad`` (``(N,)`` finite radians) when given, else the
    direction of travel (:func:`path_yaws_rad`)."""
    if yaw_rad is None:
        return path_yaws_rad(p)
    y = np.asarray(yaw_rad, dtype=np.float64).reshape(-1)
    if len(y) != len(p):
        raise ValueError(f"yaw_rad must hold one heading per point ({len(p)}), got {len(y)}")
    if not np.all(np.isfinite(y)):
        raise ValueError("yaw_rad must be finite (found NaN or inf)")
    return y


def path_to_csv(points_m: Any, *, yaw_rad: Any = None) -> str:
    """The path as CSV with a header row (:data:`PATH_CSV_COLUMNS`), metres and radians; ``yaw_rad``:
    the robot's heading at each point (default: the direction of travel)."""
    p, yaw = _points_and_yaws(points_m, yaw_rad)
    s = _arc_length(p)
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(PATH_CSV_COLUMNS)
    for i, ((x, y), th, si) in enumerate(zip(p, yaw, s)):
        w.writerow([i, f"{x:.6f}", f"{y:.6f}", f"{th:.6f}", f"{si:.6f}"])
    return out.getvalue()


def read_path_csv(text: str) -> np.ndarray:
    """Parse :func:`path_to_csv` output back into an ``(N, 2)`` array [m]."""
    rows = list(csv.DictReader(io.StringIO(text)))
    if rows and not {"x_m", "y_m"} <= set(rows[0]):
        raise ValueError(f"CSV has no x_m, y_m columns (columns: {sorted(rows[0])})")
    return np.array([[float(r["x_m"]), float(r["y_m"])] for r in rows], dtype=np.float64).reshape(-1, 2)


def _plain(value: Any) -> Any:
    """JSON-safe copy: dataclasses to dicts, numpy to lists, non-finite floats to None."""
    if is_dataclass(value) and not isinstance(value, type):
        return _plain(asdict(value))
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        f = float(value)
        return f if math.isfinite(f) else None
    if value is None or isinstance(value, str):
        return value
    return str(value)


def path_to_json(
    points_m: Any,
    *,
    frame_id: str = "map",
    cells: Any = None,
    planner: str | None = None,
    metrics: Any = None,
    extra: Mapping[str, Any] | None = None,
    yaw_rad: Any = None,
) -> str:
    """The path as a JSON document: ``{"frame_id", "units": "m", "points_m": [[x, y], ...],
    "yaw_rad": [...], "length_m", "cells"?, "planner"?, "metrics"?, ...extra}``.

    ``metrics`` may be a :class:`core.results.PlanMetrics`, any dataclass or a dict; ``yaw_rad``
    the robot's heading at each point (default: the direction of travel).
    """
    p, yaw = _points_and_yaws(points_m, yaw_rad)
    doc: dict[str, Any] = {
        "frame_id": frame_id,
        "units": "m",
        "points_m": [[round(float(x), 6), round(float(y), 6)] for x, y in p],
        "yaw_rad": [round(float(v), 6) for v in yaw],
        "length_m": float(_arc_length(p)[-1]) if len(p) else 0.0,
    }
    if cells is not None:
        c = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
        doc["cells"] = c.tolist()
    if planner is not None:
        doc["planner"] = planner
    if metrics is not None:
        doc["metrics"] = _plain(metrics.to_dict() if hasattr(metrics, "to_dict") else metrics)
    if extra:
        doc.update(_plain(dict(extra)))
    return json.dumps(doc, indent=2)


def read_path_json(text: str) -> np.ndarray:
    """Parse :func:`path_to_json` output back into an ``(N, 2)`` array [m]."""
    doc = json.loads(text)
    if "points_m" not in doc:
        raise ValueError("JSON path has no 'points_m' key")
    return np.asarray(doc["points_m"], dtype=np.float64).reshape(-1, 2)


def path_to_ros_yaml(points_m: Any, *, frame_id: str = "map", stamp_s: float = 0.0, z_m: float = 0.0,
                     yaw_rad: Any = None) -> str:
    """The path as a ROS 2 ``nav_msgs/msg/Path`` in YAML (the ``ros2 topic echo`` layout).

    ``header: {stamp: {sec, nanosec}, frame_id}`` and one ``geometry_msgs/PoseStamped`` per point,
    position in metres in ``frame_id`` and orientation the yaw (``yaw_rad``, the robot's heading,
    default the direction of travel) as a unit quaternion about +z.
    ``ros2 topic pub /plan nav_msgs/msg/Path "$(cat path.yaml)"`` publishes it.
    """
    p, yaws = _points_and_yaws(points_m, yaw_rad)
    if not math.isfinite(stamp_s) or stamp_s < 0:
        raise ValueError(f"stamp_s must be a finite time >= 0 [s], got {stamp_s!r}")
    sec = int(math.floor(stamp_s))
    nanosec = int(round((stamp_s - sec) * 1e9))
    if nanosec >= 1_000_000_000:
        sec, nanosec = sec + 1, 0
    fid = json.dumps(str(frame_id))  # a quoted YAML scalar, safe for any frame name
    lines = ["header:", "  stamp:", f"    sec: {sec}", f"    nanosec: {nanosec}", f"  frame_id: {fid}", "poses:"]
    if len(p) == 0:
        lines[-1] = "poses: []"
    for (x, y), yaw in zip(p, yaws):
        lines += [
            "- header:",
            "    stamp:",
            f"      sec: {sec}",
            f"      nanosec: {nanosec}",
            f"    frame_id: {fid}",
            "  pose:",
            "    position:",
            f"      x: {x:.6f}",
            f"      y: {y:.6f}",
            f"      z: {z_m:.6f}",
            "    orientation:",
            "      x: 0.0",
            "      y: 0.0",
            f"      z: {math.sin(yaw / 2):.9f}",
            f"      w: {math.cos(yaw / 2):.9f}",
        ]
    return "\n".join(lines) + "\n"


def read_path_ros_yaml(text: str) -> np.ndarray:
    """Parse a ``nav_msgs/Path`` YAML (ours or ``ros2 topic echo``'s) into ``(N, 2)`` [m]."""
    from .io.yamlsafe import load_yaml

    doc = load_yaml(text, source="nav_msgs/Path YAML")  # no aliases (a bomb), YAMLRefused otherwise
    if not isinstance(doc, dict) or "poses" not in doc:
        raise ValueError("not a nav_msgs/Path YAML: no 'poses' key")
    pts = [[float(ps["pose"]["position"]["x"]), float(ps["pose"]["position"]["y"])] for ps in doc["poses"] or []]
    return np.asarray(pts, dtype=np.float64).reshape(-1, 2)


def metrics_to_json(metrics: Any, *, extra: Mapping[str, Any] | None = None) -> str:
    """Metrics as pretty JSON: a :class:`core.results.PlanMetrics` (or any dataclass/dict), or a
    sequence of them (one per planner); infinities become ``null``."""
    if isinstance(metrics, Sequence) and not isinstance(metrics, (str, bytes, Mapping)):
        doc: Any = [_plain(m.to_dict() if hasattr(m, "to_dict") else m) for m in metrics]
    else:
        doc = _plain(metrics.to_dict() if hasattr(metrics, "to_dict") else metrics)
    if extra:
        doc = {"metrics": doc, **_plain(dict(extra))}
    return json.dumps(doc, indent=2)


def document_to_json(data: Mapping[str, Any]) -> str:
    """A result document (``plan --out``, ``spray --out``) as JSON text: one top-level key per
    line, each value compact, so that long paths stay readable and diffable."""
    lines = [f" {json.dumps(k)}: {json.dumps(v, separators=(', ', ': '))}" for k, v in data.items()]
    return "{\n" + ",\n".join(lines) + "\n}\n"


def followed_path_m(data: Mapping[str, Any]) -> Any:
    """The path a robot follows, map-frame metres, from a plan document (``plan --out``): the
    pipeline's smoothed curve when there is one, else the centres of the cell path."""
    sm = data.get("smoothed_m")
    return sm if sm is not None and len(sm) >= 2 else data["points_m"]
