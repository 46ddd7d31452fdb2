"""The global path the DWA tracks: a polyline in metres with its arc length (paper Sec 2.4)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["TrackPath"]


@dataclass(frozen=True)
class TrackPath:
    """A global path as a polyline in metres with its cumulative arc length."""

    points_m: np.ndarray
    """``(N, 2)`` map-frame points [m], N >= 1, consecutive duplicates removed."""
    s_m: np.ndarray
    """``(N,)`` arc length [m] at each point, ``s_m[0] = 0``."""

    @classmethod
    def from_points(cls, path_m: np.ndarray | "TrackPath") -> "TrackPath":
        """Validate an ``(N, 2)`` path [m] (finite, N >= 1) and drop repeated points."""
        if isinstance(path_m, TrackPath):
            return path_m
        p = np.asarray(path_m, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 2 or len(p) < 1:
            raise ValueError(f"path_m must be an (N, 2) array of metres with N >= 1, got shape {p.shape}")
        if not np.isfinite(p).all():
            raise ValueError("path_m must be finite (no NaN or inf)")
        keep = np.ones(len(p), dtype=bool)
        keep[1:] = np.hypot(*np.diff(p, axis=0).T) > 1e-9
        p = np.ascontiguousarray(p[keep])
        s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(p, axis=0).T))])
        p.setflags(write=False)
        s.setflags(write=False)
        return cls(p, s)

    @property
    def length_m(self) -> float:
        """Total length [m]."""
        return float(self.s_m[-1])

    @property
    def goal_m(self) -> np.ndarray:
        """Last point [m]."""
        return self.points_m[-1]

    def point_at(self, s: float) -> np.ndarray:
        """Point [m] at arc length ``s`` (clamped to the path)."""
        p, sm = self.points_m, self.s_m
        if len(p) == 1 or s <= 0.0:
            return p[0].copy()
        if s >= sm[-1]:
            return p[-1].copy()
        i = int(np.searchsorted(sm, s, side="right")) - 1
        u = (s - sm[i]) / (sm[i + 1] - sm[i])
        return p[i] + u * (p[i + 1] - p[i])

    def points_at(self, s: np.ndarray) -> np.ndarray:
        """``(K, 2)`` points [m] at arc lengths ``s`` (clamped to the path)."""
        s = np.asarray(s, dtype=np.float64)
        if len(self.points_m) == 1:
            return np.repeat(self.points_m[:1], len(s), axis=0)
        return np.stack([np.interp(s, self.s_m, self.points_m[:, 0]), np.interp(s, self.s_m, self.points_m[:, 1])], axis=1)

    def points_at_exact(self, s: np.ndarray) -> np.ndarray:
        """``(K, 2)`` points [m] at arc lengths ``s``, each exactly :meth:`point_at` (its arithmetic,
        vectorised; :meth:`points_at` interpolates with ``np.interp``)."""
        s = np.asarray(s, dtype=np.float64).reshape(-1)
        p, sm = self.points_m, self.s_m
        out = np.repeat(p[:1], len(s), axis=0)
        if len(p) == 1:
            return out
        out[s >= sm[-1]] = p[-1]
        mid = np.nonzero((s > 0.0) & (s < sm[-1]))[0]
        i = np.searchsorted(sm, s[mid], side="right") - 1
        u = (s[mid] - sm[i]) / (sm[i + 1] - sm[i])
        out[mid] = p[i] + u[:, None] * (p[i + 1] - p[i])
        return out

    def project(self, xy_m: np.ndarray, *, s_from: float = 0.0, s_to: float = math.inf) -> tuple[float, float]:
        """``(s, distance)``: the nearest point of the part of the path in [s_from, s_to] to ``xy_m``."""
        p, sm = self.points_m, self.s_m
        q = np.asarray(xy_m, dtype=np.float64)
        if len(p) == 1:
            return 0.0, float(np.hypot(*(q - p[0])))
        i0 = max(0, int(np.searchsorted(sm, s_from, side="right")) - 1)
        i1 = min(len(p) - 1, int(np.searchsorted(sm, s_to, side="left")))
        if i1 <= i0:
            i1 = min(len(p) - 1, i0 + 1)
            i0 = i1 - 1
        a = p[i0:i1]
        d = p[i0 + 1:i1 + 1] - a
        L2 = (d**2).sum(axis=1)
        u = np.clip(((q - a) * d).sum(axis=1) / L2, 0.0, 1.0)
        near = a + u[:, None] * d
        dist = np.hypot(*(near - q).T)
        k = int(np.argmin(dist))
        return float(sm[i0 + k] + u[k] * (sm[i0 + k + 1] - sm[i0 + k])), float(dist[k])

    def window(self, s_from: float, s_to: float) -> np.ndarray:
        """The points covering arc lengths [s_from, s_to] (at least two unless the path is a point)."""
        sm = self.s_m
        i0 = max(0, int(np.searchsorted(sm, s_from, side="right")) - 1)
        i1 = min(len(sm) - 1, int(np.searchsorted(sm, s_to, side="left")))
        if i1 <= i0:
            i1 = min(len(sm) - 1, i0 + 1)
            i0 = max(0, i1 - 1)
        return self.points_m[i0:i1 + 1]
