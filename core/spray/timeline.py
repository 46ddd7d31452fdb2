"""The spray plan in time: the robot drives the path, stops at each station, sets up, and sprays
its targets band by band from the floor up (practice: the rib from the bottom up, then the
shoulder and the crown). :func:`spray_timeline` turns a plan into frames for an animation; the
times are the model's (driving at ``drive_speed_mps``, ``station_setup_s``, area over
``spray_rate_m2pmin``), the frames a compressed sampling of them."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .coverage import CoverageResult
from .plan import SprayPlan

__all__ = ["SprayFrame", "SprayTimeline", "spray_timeline"]


@dataclass(frozen=True)
class SprayFrame:
    pose: tuple[float, float, float]
    """Robot ``(x_m, y_m, yaw_rad)``, map frame."""
    time_s: float
    """Model time since the start [s]."""
    done: int
    """Elements sprayed so far: the first ``done`` of :attr:`SprayTimeline.order`."""
    station: int
    """Index of the station being sprayed (-1 while driving)."""
    aim_m: tuple[float, float, float] | None
    """Where the boom points (the band's area-weighted centre), or None."""
    caption: str


@dataclass(frozen=True)
class SprayTimeline:
    frames: tuple[SprayFrame, ...]
    order: np.ndarray
    """Element ids in spray order (station by station, each band from the floor up)."""
    total_s: float

    @property
    def n_frames(self) -> int:
        return len(self.frames)


def spray_timeline(cov: CoverageResult, plan: SprayPlan, *, max_drive_frames: int = 240,
                   frames_per_band: int = 3) -> SprayTimeline:
    """Frames of driving (at most ``max_drive_frames``, evenly along the path, plus each station's
    pose) and spraying (``frames_per_band`` per band of each station)."""
    p = cov.params
    B = cov.surfaces.n_bands
    area = cov.surfaces.area_m2.ravel()
    poses, s = cov.poses, cov.pose_s_m
    if len(poses) == 0:
        return SprayTimeline((), np.zeros(0, np.int64), 0.0)
    v = p.drive_speed_mps
    rate = p.spray_rate_m2pmin / 60.0
    stride = max(1, int(np.ceil(len(poses) / max(1, max_drive_frames))))
    by_pose = {st.pose_index: k for k, st in enumerate(plan.stations)}
    order: list[int] = []
    frames: list[SprayFrame] = []
    t_stop = 0.0  # time spent stopped so far
    done = 0
    for i in range(len(poses)):
        at_station = i in by_pose
        if not at_station and i % stride and i != len(poses) - 1:
            continue
        px, py, pyaw = (float(x) for x in poses[i])
        pose = (px, py, pyaw)
        t_drive = s[i] / v
        frames.append(SprayFrame(pose, t_drive + t_stop, done, -1, None, f"driving: {s[i]:.1f} m of {s[-1]:.1f} m"))
        if not at_station:
            continue
        k = by_pose[i]
        st = plan.stations[k]
        t_stop += p.station_setup_s
        frames.append(SprayFrame(pose, t_drive + t_stop, done, k, None,
                                 f"station {k + 1}/{len(plan.stations)}: setting up the boom"))
        bands = st.elements % B
        for b in range(B):
            el = st.elements[bands == b]
            if len(el) == 0:
                continue
            # within a band, sweep along the rib (by arc position of the target)
            tg = cov.target_m.reshape(-1, 3)[el]
            c, sn = np.cos(pose[2]), np.sin(pose[2])
            el = el[np.argsort((tg[:, 0] - pose[0]) * c + (tg[:, 1] - pose[1]) * sn, kind="stable")]
            chunks = np.array_split(el, min(frames_per_band, len(el)))
            for ch in chunks:
                order.extend(int(e) for e in ch)
                done += len(ch)
                a = float(area[ch].sum())
                t_stop += a / rate
                t = cov.target_m.reshape(-1, 3)[ch]
                w = area[ch] if a > 0 else np.ones(len(ch))
                ax, ay, az = (float(x) for x in (t * w[:, None]).sum(0) / w.sum())
                aim = (ax, ay, az)
                frames.append(SprayFrame(pose, t_drive + t_stop, done, k, aim,
                                         f"station {k + 1}/{len(plan.stations)}: spraying the {cov.surfaces.bands[b].name}"))
    order_a = np.asarray(order, dtype=np.int64)
    order_a.setflags(write=False)
    total = frames[-1].time_s if frames else 0.0
    return SprayTimeline(tuple(frames), order_a, float(total))
