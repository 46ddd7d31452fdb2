"""Spray parameters: the boom on the robot, the jet, the roadway section, and the spray rate.

Sources (docs/paper-notes.md, "Spray coverage"): the paper plans the drive only; the spraying
figures are mining shotcrete practice: the nozzle 1-2 m from the surface, ideally 1.0-1.5 m, the jet
perpendicular to the surface (incidence errors raise rebound and weaken compaction), spraying from
the bottom of the rib up to the shoulder and the crown, a layer 75-150 mm thick. Every other default
is **our assumption** and says so in its docstring.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

__all__ = ["SprayParams"]


def _num(name: str, v, *, lo: float | None = None, hi: float | None = None, lo_open: bool = False, unit: str = "") -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ValueError(f"SprayParams.{name} must be a number{unit}, got {v!r}")
    f = float(v)
    rng = f"{'(' if lo_open else '['}{'-inf' if lo is None else f'{lo:g}'}, {'inf' if hi is None else f'{hi:g}'}]"
    bad = not math.isfinite(f) or (lo is not None and (f < lo or (lo_open and f <= lo))) or (hi is not None and f > hi)
    if bad:
        raise ValueError(f"SprayParams.{name} must be finite and in {rng}{unit}, got {v!r}")
    return f


def _pair(name: str, v, *, lo: float, unit: str) -> tuple[float, float]:
    try:
        a, b = v
    except (TypeError, ValueError):
        raise ValueError(f"SprayParams.{name} must be two numbers (min, max){unit}, got {v!r}") from None
    a = _num(name, a, lo=lo, unit=unit)
    b = _num(name, b, lo=lo, unit=unit)
    if b < a:
        raise ValueError(f"SprayParams.{name} must have min <= max{unit}, got {v!r}")
    return (a, b)


@dataclass(frozen=True)
class SprayParams:
    """Everything the spray model assumes, in SI units (m, s, deg). Keyword-only use is intended:
    ``SprayParams(reach_m=(0.5, 4.0))``. Validation names the field, the value and its range."""

    reach_m: tuple[float, float] = (0.5, 3.5)
    """Nozzle-to-surface distances the jet can spray [m], (min, max), min >= 0. Ours: practice
    sprays from 1-2 m; we let the boom's nozzle reach out to 3.5 m (lower quality, reported as such)
    so that a robot on a 4-6 m roadway's centreline reaches both ribs and the crown, and 0.5 m is the
    closest the nozzle may be held."""
    standoff_m: tuple[float, float] = (1.0, 1.5)
    """Best stand-off range [m], (min, max): practice, "ideally 1-1.5 m". Distances inside it are
    good quality; outside it (but within reach) fair. Min >= 0."""
    max_incidence_deg: float = 45.0
    """Largest angle between the jet and the surface normal that still counts as sprayed [deg], in
    (0, 90]. Ours: practice wants the jet perpendicular; 45 deg is where rebound is taken to become
    unacceptable."""
    good_incidence_deg: float = 15.0
    """Largest incidence that is good quality [deg], in [0, max_incidence_deg]. Ours."""
    boom_height_m: float = 1.2
    """Height of the boom's pivot above the floor [m], >= 0. Ours (a turret-mounted boom). Drawn
    in the studio; the jet starts at the nozzle (``nozzle_lift_m``)."""
    nozzle_lift_m: tuple[float, float] = (0.5, 3.5)
    """Heights the boom can lift the nozzle to, straight above the pivot [m], (min, max), min >= 0.
    For each band the nozzle is lifted to where a jet along the band's normal would have the mid
    stand-off (a rib band: the band's own height, a horizontal jet), clipped to this range. Ours."""
    boom_forward_m: float = 0.3
    """Forward offset of the pivot from the robot centre along its heading [m]. Ours."""
    boom_lateral_m: float = 0.0
    """Leftward offset of the pivot from the robot centre [m]. Ours (on the centreline)."""
    wall_height_m: float = 2.5
    """Height of the vertical rib, floor to the spring line of the roof [m], > 0. Ours (a 3.5-4.5 m
    high coal roadway with a 1-2 m arch). The studio draws the walls at this height in the Spray view."""
    rib_bands: int = 2
    """Height bands the rib is split into (equal, floor to wall height), 1..8. Ours: lower and upper rib."""
    roof_rise_m: float | None = None
    """Rise of the roof arch above the spring line [m], >= 0. None: the tunnel generator's arch where
    the map is a generated roadway (``min(0.35 span, 2 m)``, the geometry the studio draws), else 0
    (no roof bands: only the rib is modelled)."""
    roof_span_m: float | None = None
    """Span of the roof arch [m], > 0. None: the generated roadway's widest span (roadway width max
    + 2 meander), else 5 m. Only used when the rise is > 0."""
    roof_bands: int = 2
    """Bands of each half-arch, 1..8 (default 2: shoulder, crown), split at equal arch angles."""
    scope_m: float = 5.0
    """Rib cells within this distance of the path, measured through the free space, are the
    surfaces to spray [m], > 0. Ours: a 4-6 m roadway's ribs and the mouths of its junctions, not
    the far side of a pillar."""
    pose_step_m: float = 0.25
    """Spacing of the robot poses sampled along the path [m], > 0. Ours."""
    spray_rate_m2pmin: float = 2.0
    """Area sprayed per minute at the layer thickness [m^2/min], > 0. Ours: ~12 m^3/h of wet mix at a
    100 mm layer, within the 4-25 m^3/h robotic spraying machines deliver."""
    layer_thickness_m: float = 0.1
    """Shotcrete layer thickness [m], in (0, 1]. Practice: 75-150 mm; 100 mm default."""
    rebound_fraction: float = 0.1
    """Fraction of the sprayed material that rebounds [-], in [0, 0.9]. Ours (wet mix: 5-15 %)."""
    station_setup_s: float = 30.0
    """Time to stop, stabilise and position the boom at each station [s], >= 0. Ours."""
    drive_speed_mps: float = 0.5
    """Mean driving speed along the path when spraying [m/s], > 0. Ours (the paper's limit is 1.5
    m/s; a spraying robot creeps)."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "reach_m", _pair("reach_m", self.reach_m, lo=0.0, unit=" [m]"))
        object.__setattr__(self, "nozzle_lift_m", _pair("nozzle_lift_m", self.nozzle_lift_m, lo=0.0, unit=" [m]"))
        object.__setattr__(self, "standoff_m", _pair("standoff_m", self.standoff_m, lo=0.0, unit=" [m]"))
        if self.reach_m[1] <= 0:
            raise ValueError(f"SprayParams.reach_m max must be > 0 [m], got {self.reach_m!r}")
        spec: dict[str, dict[str, Any]] = {
            "max_incidence_deg": dict(lo=0.0, hi=90.0, lo_open=True, unit=" [deg]"),
            "good_incidence_deg": dict(lo=0.0, hi=90.0, unit=" [deg]"),
            "boom_height_m": dict(lo=0.0, unit=" [m]"),
            "boom_forward_m": dict(unit=" [m]"),
            "boom_lateral_m": dict(unit=" [m]"),
            "wall_height_m": dict(lo=0.0, lo_open=True, unit=" [m]"),
            "scope_m": dict(lo=0.0, lo_open=True, unit=" [m]"),
            "pose_step_m": dict(lo=0.0, lo_open=True, unit=" [m]"),
            "spray_rate_m2pmin": dict(lo=0.0, lo_open=True, unit=" [m^2/min]"),
            "layer_thickness_m": dict(lo=0.0, hi=1.0, lo_open=True, unit=" [m]"),
            "rebound_fraction": dict(lo=0.0, hi=0.9, unit=""),
            "station_setup_s": dict(lo=0.0, unit=" [s]"),
            "drive_speed_mps": dict(lo=0.0, lo_open=True, unit=" [m/s]"),
        }
        for name, kw in spec.items():
            object.__setattr__(self, name, _num(name, getattr(self, name), **kw))
        if self.good_incidence_deg > self.max_incidence_deg:
            raise ValueError(f"SprayParams.good_incidence_deg ({self.good_incidence_deg:g}) must be <= "
                             f"max_incidence_deg ({self.max_incidence_deg:g}) [deg]")
        for name in ("rib_bands", "roof_bands"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= 8:
                raise ValueError(f"SprayParams.{name} must be an integer in [1, 8], got {v!r}")
        if self.roof_rise_m is not None:
            object.__setattr__(self, "roof_rise_m", _num("roof_rise_m", self.roof_rise_m, lo=0.0, unit=" [m]"))
        if self.roof_span_m is not None:
            object.__setattr__(self, "roof_span_m", _num("roof_span_m", self.roof_span_m, lo=0.0, lo_open=True, unit=" [m]"))

    def to_dict(self) -> dict:
        """Plain JSON-ready dict of every field."""
        return {f.name: (list(v) if isinstance(v := getattr(self, f.name), tuple) else v) for f in fields(self)}
