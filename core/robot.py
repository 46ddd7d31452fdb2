"""The robot model every stage shares: footprint and limits of the differential-drive sprayer.

One :class:`RobotParams` is the single source of truth for the footprint (``radius_m``,
``margin_m``) that the ``robot`` safety profile plans with (:mod:`core.safety.profile`), the
B-spline keeps and the DWA collides at, and for the speed limits of Eq 16-17 (:mod:`core.control`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["RobotParams"]


def _check(name: str, value: float, *, lo: float | None = None, hi: float | None = None, lo_open: bool = False,
           unit: str = "") -> float:
    """Validate one finite float field; raise ValueError naming field, value and range."""
    try:
        f = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number{unit}, got {value!r}") from None
    rng = f"{'(' if lo_open else '['}{lo if lo is not None else '-inf'}, {hi if hi is not None else 'inf'}]"
    if not math.isfinite(f):
        raise ValueError(f"{name} must be finite and in {rng}{unit}, got {value!r}")
    if (lo is not None and (f < lo or (lo_open and f <= lo))) or (hi is not None and f > hi):
        raise ValueError(f"{name} must be in {rng}{unit}, got {value!r}")
    return f



@dataclass(frozen=True)
class RobotParams:
    """Limits and footprint of the differential-drive spraying robot.

    Speed limits are the paper's (Sec 3.1); the paper gives no acceleration limits or footprint, so
    the defaults below are ours (docs/paper-notes.md, "Eq 16-17 kinematics").
    """

    v_min_mps: float = 0.0
    """Min linear speed [m/s]. Paper Sec 3.1 (no reversing). Must be in [0, v_max_mps]."""
    v_max_mps: float = 1.5
    """Max linear speed [m/s]. Paper Sec 3.1. Must be > 0."""
    omega_max_radps: float = 1.5
    """Max |angular speed| [rad/s]; omega in [-omega_max, omega_max]. Paper Sec 3.1. Must be > 0."""
    accel_mps2: float = 1.0
    """Max linear acceleration and braking [m/s^2]. Ours (a heavy tracked/wheeled platform; 1.5 m/s
    reached in 1.5 s, stops from 1.5 m/s within 1.125 m). Must be > 0."""
    alpha_radps2: float = 3.0
    """Max angular acceleration [rad/s^2]. Ours (full turn rate reached in 0.5 s). Must be > 0."""
    radius_m: float = 0.4
    """Circular footprint radius [m]; a collision is clearance < radius. The ``robot`` safety profile
    plans in the configuration space of this disc, the B-spline keeps radius + margin, the DWA
    collides at it. Ours (a 0.8 m wide shotcrete carrier). Must be > 0."""
    margin_m: float = 0.1
    """Safety margin [m] on top of the radius: a path node or curve point with clearance below
    ``radius_m + margin_m`` is *unsafe* (``robot`` profile), the bound Q-learning and the B-spline
    work to keep. Ours. Must be >= 0."""

    def __post_init__(self) -> None:
        _check("v_max_mps", self.v_max_mps, lo=0.0, lo_open=True, unit=" [m/s]")
        _check("v_min_mps", self.v_min_mps, lo=0.0, hi=float(self.v_max_mps), unit=" [m/s]")
        _check("omega_max_radps", self.omega_max_radps, lo=0.0, lo_open=True, unit=" [rad/s]")
        _check("accel_mps2", self.accel_mps2, lo=0.0, lo_open=True, unit=" [m/s^2]")
        _check("alpha_radps2", self.alpha_radps2, lo=0.0, lo_open=True, unit=" [rad/s^2]")
        _check("radius_m", self.radius_m, lo=0.0, lo_open=True, unit=" [m]")
        _check("margin_m", self.margin_m, lo=0.0, unit=" [m]")
        for name in ("v_min_mps", "v_max_mps", "omega_max_radps", "accel_mps2", "alpha_radps2", "radius_m", "margin_m"):
            object.__setattr__(self, name, float(getattr(self, name)))

    @property
    def bound_m(self) -> float:
        """``radius_m + margin_m`` [m]: the clearance a safe path node keeps."""
        return self.radius_m + self.margin_m

    def braking_distance_m(self, v_mps: float) -> float:
        """Distance [m] to stop from ``v_mps`` at full braking."""
        return float(v_mps) ** 2 / (2.0 * self.accel_mps2)


