"""The robot model every stage shares: footprint and limits of the differential-drive sprayer.

One :class:`RobotParams` is the single source of truth for the footprint (``radius_m``,
``margin_m``) that the ``robot`` safety profile plans with (:mod:`core.safety.profile`), the
B-spline keeps and the DWA collides at, and for the speed limits of Eq 16-17 (:mod:`core.control`).

**Disc or rectangle.** By default the robot is a disc of ``radius_m``. Giving ``length_m`` and
``width_m`` (and optionally ``offset_m``) makes it a rectangle with a heading
(:attr:`RobotParams.footprint`, a :class:`core.footprint.Footprint`): planning then searches
``(x, y, heading)`` with the oriented polygon (:mod:`core.planners.lattice`), and ``radius_m`` is
not used by the planner (stages that still model a disc say so where they run).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

from .footprint import Footprint
from .params import param, validate_params

__all__ = ["RobotParams"]


@dataclass(frozen=True)
class RobotParams:
    """Limits and footprint of the differential-drive spraying robot.

    Speed limits are the paper's (Sec 3.1); the paper gives no acceleration limits or footprint, so
    the defaults below are ours (docs/paper-notes.md, "Eq 16-17 kinematics").
    """

    v_min_mps: float = param(
        0.0, unit="m/s", lo=0.0, hi="v_max_mps", source="Sec 3.1",
        doc="""Min linear speed [m/s]. Paper Sec 3.1 (no reversing).""")
    v_max_mps: float = param(
        1.5, unit="m/s", lo=0.01, hi=20.0, source="Sec 3.1",
        doc="""Max linear speed [m/s]. Paper Sec 3.1.""",
        why="""20 m/s (72 km/h) is beyond any ground robot; below 0.01 m/s the simulated time of a run (length
        / speed) has no useful end""")
    omega_max_radps: float = param(
        1.5, unit="rad/s", lo=0.0, lo_open=True, hi=20.0, source="Sec 3.1",
        doc="""Max |angular speed| [rad/s]; omega in [-omega_max, omega_max]. Paper Sec 3.1.""",
        why="""20 rad/s is three turns a second""")
    accel_mps2: float = param(
        1.0, unit="m/s^2", lo=0.01, hi=100.0,
        doc="""Max linear acceleration and braking [m/s^2]. Ours (a heavy tracked/wheeled platform; 1.5 m/s
        reached in 1.5 s, stops from 1.5 m/s within 1.125 m).""",
        why="""every rollout checks the braking distance v^2 / 2a: at 0.01 m/s^2 that is already kilometres""")
    alpha_radps2: float = param(
        3.0, unit="rad/s^2", lo=0.0, lo_open=True, hi=1000.0,
        doc="""Max angular acceleration [rad/s^2]. Ours (full turn rate reached in 0.5 s).""",
        why="""far beyond any drive""")
    radius_m: float = param(
        0.4, unit="m", lo=0.0, lo_open=True, hi=50.0,
        doc="""Circular footprint radius [m]; a collision is clearance < radius. The ``robot`` safety profile
        plans in the configuration space of this disc, the B-spline keeps radius + margin, the DWA
        collides at it. Ours (a 0.8 m wide shotcrete carrier).""",
        why="""the studio's largest robot; radius + margin is also held to 500 cells of the map
        (core.clearance.MAX_FOOTPRINT_RADIUS_CELLS), the reach of the exact clearance checks""")
    margin_m: float = param(
        0.1, unit="m", lo=0.0, hi=50.0,
        doc="""Safety margin [m] on top of the radius: a path node or curve point with clearance below
        ``radius_m + margin_m`` is *unsafe* (``robot`` profile), the bound Q-learning and the B-spline
        work to keep. Ours.""",
        why="""as the radius""")
    length_m: float | None = param(
        None, kind="float", unit="m", lo=0.0, hi=100.0, lo_open=True,
        doc="""Body length [m] along the heading of a rectangular footprint; None (default) = the disc of
        ``radius_m``. Needs ``width_m`` too. Ours (a shotcrete carrier is about 2 m long).""")
    width_m: float | None = param(
        None, kind="float", unit="m", lo=0.0, hi=100.0, lo_open=True,
        doc="""Body width [m] across the heading of a rectangular footprint; None (default) = the disc.
        Needs ``length_m`` too. Ours (about 1 m).""")
    offset_m: float = param(
        0.0, unit="m", lo=-50.0, hi=50.0,
        doc="""Where the rotation centre (the axle midpoint the robot turns about) sits along the heading,
        measured from the body centre [m]: positive ahead of it, negative behind it (a carrier whose boom
        reaches out ahead of its axle has a negative offset). |offset_m| < length_m / 2. Only with
        ``length_m`` and ``width_m``. Default 0 (turns about the body centre).""")

    def __post_init__(self) -> None:
        validate_params(self)
        if (self.length_m is None) != (self.width_m is None):
            given = "length_m" if self.width_m is None else "width_m"
            missing = "width_m" if self.width_m is None else "length_m"
            raise ValueError(f"RobotParams.{given} needs RobotParams.{missing} too (a rectangular footprint "
                             "has both; neither = the disc of radius_m)")
        if self.length_m is None:
            if self.offset_m != 0.0:
                raise ValueError(f"RobotParams.offset_m {self.offset_m:g} m needs a rectangular footprint "
                                 "(length_m and width_m); the disc turns about its centre")
        elif abs(self.offset_m) >= 0.5 * self.length_m:
            raise ValueError(f"RobotParams.offset_m {self.offset_m:g} m puts the rotation centre outside the "
                             f"body (|offset_m| must be < length_m / 2 = {0.5 * self.length_m:g} m)")

    @cached_property
    def footprint(self) -> Footprint | None:
        """The rectangular footprint polygon (body frame, rotation centre at the origin), or None for
        the disc of ``radius_m``."""
        if self.length_m is None or self.width_m is None:
            return None
        return Footprint.rectangle(self.length_m, self.width_m, self.offset_m)

    @property
    def is_disc(self) -> bool:
        """True for the disc of ``radius_m`` (no ``length_m``/``width_m``)."""
        return self.length_m is None

    @property
    def circumscribed_radius_m(self) -> float:
        """Radius [m] of the disc about the rotation centre that holds the footprint at every heading
        (what turning in place sweeps): ``radius_m`` for the disc."""
        fp = self.footprint
        return self.radius_m if fp is None else fp.circumscribed_radius_m

    @property
    def inscribed_radius_m(self) -> float:
        """Radius [m] of the largest disc about the rotation centre inside the footprint: ``radius_m``
        for the disc, ``min(width_m / 2, length_m / 2 - |offset_m|)`` for the rectangle."""
        fp = self.footprint
        return self.radius_m if fp is None else fp.inscribed_radius_m

    def describe_footprint(self) -> str:
        """One phrase for messages: ``"radius 0.40 m"`` or ``"1.00 m x 2.00 m rectangle"`` (with its offset)."""
        if self.length_m is None or self.width_m is None:
            return f"radius {self.radius_m:.2f} m"
        off = f", rotation centre {self.offset_m:+.2f} m from the body centre" if self.offset_m else ""
        return f"{self.width_m:.2f} m x {self.length_m:.2f} m rectangle{off}"

    @property
    def bound_m(self) -> float:
        """``radius_m + margin_m`` [m]: the clearance a safe path node keeps."""
        return self.radius_m + self.margin_m

    def braking_distance_m(self, v_mps: float) -> float:
        """Distance [m] to stop from ``v_mps`` at full braking."""
        return float(v_mps) ** 2 / (2.0 * self.accel_mps2)


