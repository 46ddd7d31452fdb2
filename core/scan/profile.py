"""Design profiles: the cross-section a roadway is meant to have, swept along its (straight) axis.

A profile is a closed polygon in the cross-section plane ``(v, z)`` of the roadway frame (``v``
across the axis, 0 at the middle of the floor; ``z`` up from the floor) [m]. It is given as

* an **arch** (:func:`arch_profile`): vertical ribs ``wall_height_m`` high, ``span_m`` apart, under
  a semi-elliptic arch of ``rise_m`` (the section :mod:`core.spray` assumes for a generated roadway);
* a **polyline** from a file (:func:`load_profile`): ``v,z`` points from one floor corner over the
  roof to the other, closed along the floor; CSV/text (two numbers a line, ``#`` comments) or JSON
  (``{"points": [[v, z], ...]}`` or ``{"arch": {"span_m": .., "wall_height_m": .., "rise_m": ..}}``);
* the roadway's own **median cross-section** (:func:`median_profile`), when no design is given.

:meth:`DesignProfile.radius_at` casts rays from the profile's centre (the polygon's centroid) and
gives, for each direction, the distance to the profile and the cosine between the ray and the
profile's normal there (to turn a radial depth into a depth normal to the profile). A profile must
be star-shaped from its centre (every ray meets it once), as roadway sections are.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import ScanFormatError

__all__ = ["DesignProfile", "arch_profile", "polyline_profile", "load_profile", "median_profile"]

MAX_PROFILE_BYTES = 1_000_000
"""Largest design profile file read [bytes]."""


@dataclass(frozen=True, eq=False)
class DesignProfile:
    """A closed cross-section polygon ``(K, 2)`` ``[v, z]`` [m] (read-only) and where it came from."""

    polygon: np.ndarray
    source: str
    """``"arch"``, ``"file NAME"`` or ``"median cross-section"``."""

    def __post_init__(self) -> None:
        p = np.array(self.polygon, dtype=np.float64).reshape(-1, 2)
        if len(p) > 1 and np.allclose(p[0], p[-1]):
            p = p[:-1]
        if len(p) < 3 or not np.isfinite(p).all():
            raise ScanFormatError(f"design profile ({self.source}): needs at least 3 finite points [v, z] in metres")
        if _area(p) < 0:
            p = p[::-1].copy()
        if _area(p) < 1e-6:
            raise ScanFormatError(f"design profile ({self.source}): encloses no area")
        p.setflags(write=False)
        object.__setattr__(self, "polygon", p)
        c = self.centre
        t = np.linspace(-math.pi, math.pi, 721)[:-1]
        hits = _hits(p, c, t)
        if (hits != 1).any():
            bad = float(np.degrees(t[np.argmax(hits != 1)]))
            raise ScanFormatError(f"design profile ({self.source}): not star-shaped from its centre "
                                  f"({c[0]:.2f}, {c[1]:.2f}) m: the ray at {bad:.1f} deg meets it {int(hits[hits != 1][0])} times")

    @property
    def centre(self) -> np.ndarray:
        """The polygon's centroid ``[v, z]`` [m]: where rays are cast from."""
        p = self.polygon
        q = np.roll(p, -1, axis=0)
        cr = p[:, 0] * q[:, 1] - q[:, 0] * p[:, 1]
        a = cr.sum() / 2.0
        return np.array([((p[:, 0] + q[:, 0]) * cr).sum() / (6 * a), ((p[:, 1] + q[:, 1]) * cr).sum() / (6 * a)])

    @property
    def perimeter_m(self) -> float:
        """Length of the polygon [m], the floor included."""
        return float(np.linalg.norm(np.roll(self.polygon, -1, axis=0) - self.polygon, axis=1).sum())

    @property
    def area_m2(self) -> float:
        """Cross-section area [m^2]."""
        return float(_area(self.polygon))

    def radius_at(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For directions ``theta`` [rad] (from +v towards +z about :attr:`centre`): the distance to
        the profile [m] and ``cos`` of the angle between the ray and the profile's normal."""
        return _ray_polygon(self.polygon, self.centre, np.asarray(theta, np.float64))

    def to_dict(self) -> dict:
        return {"source": self.source, "polygon_m": np.round(self.polygon, 4).tolist(),
                "area_m2": self.area_m2, "perimeter_m": self.perimeter_m}


def _area(p: np.ndarray) -> float:
    q = np.roll(p, -1, axis=0)
    return float((p[:, 0] * q[:, 1] - q[:, 0] * p[:, 1]).sum() / 2.0)


def _segments(poly: np.ndarray, c: np.ndarray, theta: np.ndarray):
    a = poly - c
    b = np.roll(poly, -1, axis=0) - c
    d = np.stack([np.cos(theta), np.sin(theta)], axis=1)  # (T, 2)
    e = b - a  # (K, 2)
    # solve t d = a + s e  for t >= 0, s in [0, 1)
    den = d[:, None, 0] * e[None, :, 1] - d[:, None, 1] * e[None, :, 0]  # (T, K)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (a[None, :, 0] * e[None, :, 1] - a[None, :, 1] * e[None, :, 0]) / den
        s = (a[None, :, 0] * d[:, None, 1] - a[None, :, 1] * d[:, None, 0]) / den
    ok = (np.abs(den) > 1e-15) & (s >= -1e-9) & (s <= 1.0 + 1e-9) & (t > 0)
    return t, ok, e, d


def _hits(poly: np.ndarray, c: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Distinct crossings of each ray (a ray through a vertex meets both its edges once)."""
    t, ok, _, _ = _segments(poly, c, theta)
    t = np.sort(np.where(ok, t, np.inf), axis=1)
    with np.errstate(invalid="ignore"):
        step = np.diff(np.concatenate([np.full((len(t), 1), -np.inf), t], axis=1), axis=1)
    new = np.isfinite(t) & (step > 1e-9 * (1 + np.abs(t)))
    return new.sum(axis=1)



def _ray_polygon(poly: np.ndarray, c: np.ndarray, theta: np.ndarray, chunk: int = 4096) -> tuple[np.ndarray, np.ndarray]:
    rho = np.empty(len(theta))
    cos = np.empty(len(theta))
    for i in range(0, len(theta), chunk):
        t, ok, e, d = _segments(poly, c, theta[i:i + chunk])
        t = np.where(ok, t, np.inf)
        k = np.argmin(t, axis=1)
        r = t[np.arange(len(k)), k]
        seg = e[k]
        n = np.stack([seg[:, 1], -seg[:, 0]], axis=1) / np.linalg.norm(seg, axis=1)[:, None]
        rho[i:i + chunk] = r
        cos[i:i + chunk] = np.abs((n * d).sum(axis=1))
    return rho, cos


def polyline_profile(points, *, source: str = "polyline") -> DesignProfile:
    """A profile from ``(K, 2)`` ``[v, z]`` points from one floor corner over the roof to the other
    (closed along the floor)."""
    return DesignProfile(np.asarray(points, np.float64), source=source)


def arch_profile(*, span_m: float, wall_height_m: float, rise_m: float, arch_points: int = 64) -> DesignProfile:
    """Vertical ribs ``wall_height_m`` high ``span_m`` apart under a semi-elliptic arch rising
    ``rise_m`` (0: a flat roof) [m], the floor at z = 0, centred on v = 0."""
    for name, v in (("span_m", span_m), ("wall_height_m", wall_height_m)):
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"arch {name} must be a finite number > 0 [m], got {v!r}")
    if not (math.isfinite(rise_m) and rise_m >= 0):
        raise ValueError(f"arch rise_m must be a finite number >= 0 [m], got {rise_m!r}")
    a = span_m / 2.0
    t = np.linspace(math.pi, 0.0, arch_points + 1)
    arch = np.column_stack([a * np.cos(t), wall_height_m + rise_m * np.sin(t)])
    if rise_m == 0:
        arch = arch[[0, -1]]
    pts = np.vstack([[[-a, 0.0]], arch, [[a, 0.0]]])
    return DesignProfile(pts, source=f"arch span {span_m:g} m, wall {wall_height_m:g} m, rise {rise_m:g} m")


def _profile_from_doc(doc, name: str) -> DesignProfile:
    if isinstance(doc, dict) and isinstance(doc.get("arch"), dict):
        a = doc["arch"]
        try:
            return arch_profile(span_m=float(a["span_m"]), wall_height_m=float(a["wall_height_m"]),
                                rise_m=float(a.get("rise_m", 0.0)))
        except (KeyError, TypeError, ValueError) as exc:
            raise ScanFormatError(f"design profile {name}: arch needs span_m, wall_height_m, rise_m ({exc})") from None
    pts = doc.get("points") if isinstance(doc, dict) else doc
    try:
        arr = np.asarray(pts, dtype=np.float64)
    except (TypeError, ValueError):
        raise ScanFormatError(f"design profile {name}: 'points' must be a list of [v, z] pairs in metres") from None
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ScanFormatError(f"design profile {name}: 'points' must be a list of [v, z] pairs in metres")
    return DesignProfile(arr, source=f"file {name}")


def load_profile(path: str | Path) -> DesignProfile:
    """A design profile file (see the module docstring); :class:`ScanFormatError` naming the file."""
    p = Path(path).expanduser()
    if not p.is_file():
        raise ScanFormatError(f"design profile {p}: file not found")
    if p.stat().st_size > MAX_PROFILE_BYTES:
        raise ScanFormatError(f"design profile {p}: larger than {MAX_PROFILE_BYTES:,} bytes")
    text = p.read_text(encoding="utf-8", errors="replace")
    if p.suffix.lower() == ".json":
        try:
            doc = json.loads(text)
        except ValueError as exc:
            raise ScanFormatError(f"design profile {p}: not JSON ({exc})") from None
        return _profile_from_doc(doc, p.name)
    rows = []
    for i, line in enumerate(text.splitlines(), 1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.replace(",", " ").replace(";", " ").split()
        try:
            if len(parts) < 2:
                raise ValueError
            rows.append((float(parts[0]), float(parts[1])))
        except ValueError:
            if not rows and any(c.isalpha() for c in line):
                continue  # a header line such as "v_m,z_m"
            raise ScanFormatError(f"design profile {p}: line {i} is not two numbers 'v z' [m]: {line[:60]!r}") from None
    return DesignProfile(np.array(rows).reshape(-1, 2), source=f"file {p.name}")


def median_profile(centres: np.ndarray, *, centre_z_m: float, bins: int = 360, station_m: float = 1.0) -> DesignProfile:
    """The roadway's median cross-section: the points' (face centres') distances from the axis
    line (``v = 0``, ``z = centre_z_m``) binned by direction (``bins``) and by station
    (``station_m``), the median in each bin; each station's directions without points interpolated
    around the circle from its others (a station seeing fewer than 1/8 of the directions is left
    out); then the median over the stations of each direction. A pocket or a bump shorter than half
    the roadway does not move the median."""
    p = np.asarray(centres, np.float64).reshape(-1, 3)
    dv, dz = p[:, 1], p[:, 2] - centre_z_m
    rho = np.hypot(dv, dz)
    th = np.arctan2(dz, dv)
    ti = np.clip(((th + math.pi) / (2 * math.pi) * bins).astype(np.int64), 0, bins - 1)
    si = ((p[:, 0] - p[:, 0].min()) / station_m).astype(np.int64)
    n_s = int(si.max()) + 1
    key = si * bins + ti
    order = np.lexsort((rho, key))
    ks, rs = key[order], rho[order]
    starts = np.concatenate([[0], np.nonzero(np.diff(ks))[0] + 1])
    ends = np.concatenate([starts[1:], [len(ks)]])
    med = rs[(starts + ends - 1) // 2]
    table = np.full((n_s, bins), np.nan)
    table.ravel()[ks[starts]] = med
    ang = (np.arange(bins) + 0.5) / bins * 2 * math.pi - math.pi
    rows = []
    for row in table:  # each station's section, its unseen directions interpolated around the circle
        seen = ~np.isnan(row)
        if seen.sum() >= max(3, bins // 8):
            rows.append(np.interp(ang, ang[seen], row[seen], period=2 * math.pi))
    if not rows:
        raise ScanFormatError("the scan sees too few directions around its axis for a median cross-section")
    prof = np.median(np.array(rows), axis=0)
    poly = np.column_stack([prof * np.cos(ang), centre_z_m + prof * np.sin(ang)])
    return DesignProfile(poly, source="median cross-section")
