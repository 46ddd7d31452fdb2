"""The robot model every stage shares: footprint and limits of the differential-drive sprayer.

One :class:`RobotParams` is the single source of truth for the footprint (``radius_m``,
``margin_m``) that the ``robot`` safety profile plans with (:mod:`core.safety.profile`), the
B-spline keeps and the DWA collides at, and for the speed limits of Eq 16-17 (:mod:`core.control`).
"""

from __future__ import annotations

from dataclasses import dataclass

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

    def __post_init__(self) -> None:
        validate_params(self)

    @property
    def bound_m(self) -> float:
        """``radius_m + margin_m`` [m]: the clearance a safe path node keeps."""
        return self.radius_m + self.margin_m

    def braking_distance_m(self, v_mps: float) -> float:
        """Distance [m] to stop from ``v_mps`` at full braking."""
        return float(v_mps) ** 2 / (2.0 * self.accel_mps2)


