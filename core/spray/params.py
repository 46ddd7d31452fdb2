"""Spray parameters: the boom on the robot, the jet, the roadway section, and the spray rate.

Sources (docs/paper-notes.md, "Spray coverage"): the paper plans the drive only; the spraying
figures are mining shotcrete practice: the nozzle 1-2 m from the surface, ideally 1.0-1.5 m, the jet
perpendicular to the surface (incidence errors raise rebound and weaken compaction), spraying from
the bottom of the rib up to the shoulder and the crown, a layer 75-150 mm thick. Every other default
is **our assumption** and says so in its docstring.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

from ..params import param, validate_params

__all__ = ["SprayParams"]



@dataclass(frozen=True)
class SprayParams:
    """Everything the spray model assumes, in SI units (m, s, deg). Keyword-only use is intended:
    ``SprayParams(reach_m=(0.5, 4.0))``. Validation names the field, the value and its range."""

    reach_m: tuple[float, float] = param(
        (0.5, 3.5), unit="m", lo=0.0, hi=100.0,
        doc="""Nozzle-to-surface distances the jet can spray [m], (min, max), min >= 0. Ours: practice
        sprays from 1-2 m; we let the boom's nozzle reach out to 3.5 m (lower quality, reported as such)
        so that a robot on a 4-6 m roadway's centreline reaches both ribs and the crown, and 0.5 m is the
        closest the nozzle may be held.""",
        why="""a boom of metres, not hundreds""")
    standoff_m: tuple[float, float] = param(
        (1.0, 1.5), unit="m", lo=0.0, hi=100.0, source="practice",
        doc="""Best stand-off range [m], (min, max): practice, "ideally 1-1.5 m". Distances inside it are
        good quality; outside it (but within reach) fair. Min >= 0.""",
        why="""a boom of metres, not hundreds""")
    max_incidence_deg: float = param(
        45.0, unit="deg", lo=0.0, hi=90.0, lo_open=True,
        doc="""Largest angle between the jet and the surface normal that still counts as sprayed [deg], in
        (0, 90]. Ours: practice wants the jet perpendicular; 45 deg is where rebound is taken to become
        unacceptable.""")
    good_incidence_deg: float = param(
        15.0, unit="deg", lo=0.0, hi="max_incidence_deg",
        doc="""Largest incidence that is good quality [deg], in [0, max_incidence_deg]. Ours.""")
    boom_height_m: float = param(
        1.2, unit="m", lo=0.0, hi=100.0,
        doc="""Height of the boom's pivot above the floor [m], >= 0. Ours (a turret-mounted boom). Drawn
        in the studio; the jet starts at the nozzle (``nozzle_lift_m``).""",
        why="""as the reach""")
    nozzle_lift_m: tuple[float, float] = param(
        (0.5, 3.5), unit="m", lo=0.0, hi=100.0,
        doc="""Heights the boom can lift the nozzle to, straight above the pivot [m], (min, max), min >= 0.
        For each band the nozzle is lifted to where a jet along the band's normal would have the mid
        stand-off (a rib band: the band's own height, a horizontal jet), clipped to this range. Ours.""",
        why="""a boom of metres, not hundreds""")
    boom_forward_m: float = param(
        0.3, unit="m", lo=-100.0, hi=100.0,
        doc="""Forward offset of the pivot from the robot centre along its heading [m], for the disc robot. Ours.
        A rectangular footprint places the pivot from the body instead (``boom_setback_m``).""",
        why="""as the reach""")
    boom_lateral_m: float = param(
        0.0, unit="m", lo=-100.0, hi=100.0,
        doc="""Leftward offset of the pivot from the robot centre (a rectangle: from its centreline) [m]. Ours (on
        the centreline). For a rectangle |boom_lateral_m| < width_m / 2 (the pivot on the body).""",
        why="""as the reach""")
    boom_setback_m: float = param(
        0.3, unit="m", lo=0.0, hi=100.0,
        doc="""For a rectangular footprint (``RobotParams.length_m``/``width_m``): how far behind the body's front
        edge the pivot sits, on its centreline [m], >= 0 and < length_m (the pivot on the body). The pivot is then
        ``length_m / 2 - offset_m - boom_setback_m`` ahead of the rotation centre, turned with the heading of
        each pose; ``boom_forward_m`` is for the disc only. Ours: a turret at the front of the carrier, 0.3 m
        behind its front edge (the default disc's pivot sits 0.1 m behind its front).""",
        why="""as the reach""")
    wall_height_m: float = param(
        2.5, unit="m", lo=0.0, lo_open=True, hi=100.0,
        doc="""Height of the vertical rib, floor to the spring line of the roof [m], > 0. Ours (a 3.5-4.5 m
        high coal roadway with a 1-2 m arch). The studio draws the walls at this height in the Spray view.""",
        why="""a roadway, not a shaft""")
    rib_bands: int = param(
        2, lo=1, hi=8,
        doc="""Height bands the rib is split into (equal, floor to wall height), 1..8. Ours: lower and upper rib.""")
    roof_rise_m: float | None = param(
        None, kind="float", unit="m", lo=0.0, hi=100.0,
        doc="""Rise of the roof arch above the spring line [m], >= 0. None: the tunnel generator's arch where
        the map is a generated roadway (``min(0.35 span, 2 m)``, the geometry the studio draws), else 0
        (no roof bands: only the rib is modelled).""",
        why="""as wall_height_m""")
    roof_span_m: float | None = param(
        None, kind="float", unit="m", lo=0.0, lo_open=True, hi=1000.0,
        doc="""Span of the roof arch [m], > 0. None: the generated roadway's widest span (roadway width max
        + 2 meander), else 5 m. Only used when the rise is > 0.""",
        why="""beyond any roadway""")
    roof_bands: int = param(
        2, lo=1, hi=8,
        doc="""Bands of each half-arch, 1..8 (default 2: shoulder, crown), split at equal arch angles.""")
    scope_m: float = param(
        5.0, unit="m", lo=0.0, lo_open=True, hi=1000.0,
        doc="""Rib cells within this distance of the path, measured through the free space, are the
        surfaces to spray [m], > 0. Ours: a 4-6 m roadway's ribs and the mouths of its junctions, not
        the far side of a pillar.""",
        why="""beyond any roadway section""")
    pose_step_m: float = param(
        0.25, unit="m", lo=0.01, hi=100.0,
        doc="""Spacing of the robot poses sampled along the path [m], > 0. Ours.""",
        why="""poses along the path are length / pose_step_m: 1 cm steps already give 100 per metre""")
    spray_rate_m2pmin: float = param(
        2.0, unit="m^2/min", lo=0.0, lo_open=True, hi=10000.0,
        doc="""Area sprayed per minute at the layer thickness [m^2/min], > 0. Ours: ~12 m^3/h of wet mix at a
        100 mm layer, within the 4-25 m^3/h robotic spraying machines deliver.""",
        why="""far beyond any pump""")
    layer_thickness_m: float = param(
        0.1, unit="m", lo=0.0, hi=1.0, lo_open=True, source="practice",
        doc="""Shotcrete layer thickness [m], in (0, 1]. Practice: 75-150 mm; 100 mm default.""")
    rebound_fraction: float = param(
        0.1, lo=0.0, hi=0.9,
        doc="""Fraction of the sprayed material that rebounds [-], in [0, 0.9]. Ours (wet mix: 5-15 %).""")
    station_setup_s: float = param(
        30.0, unit="s", lo=0.0, hi=86400.0,
        doc="""Time to stop, stabilise and position the boom at each station [s], >= 0. Ours.""",
        why="""a day""")
    drive_speed_mps: float = param(
        0.5, unit="m/s", lo=0.0, lo_open=True, hi=20.0,
        doc="""Mean driving speed along the path when spraying [m/s], > 0. Ours (the paper's limit is 1.5
        m/s; a spraying robot creeps).""",
        why="""as the robot's top speed""")

    def __post_init__(self) -> None:
        validate_params(self)
        if self.reach_m[1] <= 0:
            raise ValueError(f"SprayParams.reach_m max must be > 0 [m], got {self.reach_m!r}")

    def to_dict(self) -> dict:
        """Plain JSON-ready dict of every field."""
        return {f.name: (list(v) if isinstance(v := getattr(self, f.name), tuple) else v) for f in fields(self)}
