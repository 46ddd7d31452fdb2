"""Stuck detection and recovery for DWA tracking (ours; the paper's DWA, Sec 2.4, has none):
the parameters :class:`RecoveryParams` and the stages :data:`RECOVERY_STAGES` that
:mod:`core.control.tracker` runs when progress along the path stalls."""

from __future__ import annotations

from dataclasses import dataclass

from ..params import param, validate_params

__all__ = ["RecoveryParams", "RECOVERY_STAGES"]


@dataclass(frozen=True)
class RecoveryParams:
    """Stuck detection and recovery (ours; the paper's DWA has none)."""

    stuck_window_s: float = param(
        5.0, unit="s", lo=0.0, lo_open=True, hi=3600.0,
        doc="""Window [s] over which progress along the path is measured.""",
        why="""an hour of simulated time""")
    stuck_progress_m: float = param(
        0.2, unit="m", lo=0.0, lo_open=True, hi=1000.0,
        doc="""Progress [m] below which the robot is stuck over the window.""",
        why="""beyond any map""")
    rotate_timeout_s: float = param(
        3.0, unit="s", lo=0.0, lo_open=True, hi=3600.0,
        doc="""Max time [s] of turning in place toward the escape heading.""",
        why="""an hour of simulated time""")
    escape_m: float = param(
        0.6, unit="m", lo=0.0, lo_open=True, hi=100.0,
        doc="""Longest straight escape [m] the escape stage drives.""",
        why="""a recovery drives metres, not kilometres""")
    escape_min_m: float = param(
        0.15, unit="m", lo=0.0, lo_open=True, hi=100.0,
        doc="""Shortest free straight line [m] worth escaping along; with none, the stage only turns toward
        the look-ahead point.""",
        why="""as escape_m""")
    escape_timeout_s: float = param(4.0, unit="s", lo=0.0, lo_open=True, hi=3600.0, doc="""Max time [s] of driving the escape.""",
        why="""an hour of simulated time""")
    rotate_tolerance_rad: float = param(
        0.15, unit="rad", lo=0.0, lo_open=True, hi=6.3,
        doc="""Heading error [rad] at which rotating in place ends.""",
        why="""a full turn""")
    lookahead_gain: float = param(3.0, lo=1.0, hi=100.0, doc="""Look-ahead multiplier during the push-forward stage.""",
        why="""any useful push-forward""")
    lookahead_boost_s: float = param(
        5.0, unit="s", lo=0.0, lo_open=True, hi=3600.0,
        doc="""Duration [s] of the push-forward stage.""",
        why="""an hour of simulated time""")
    max_recoveries: int = param(
        6, lo=1, hi=1000,
        doc="""Stuck events allowed in one incident (between recoveries) before the run is declared stuck;
        each goes one stage further: escape, push look-ahead, re-plan, escape, ...""",
        why="""each recovery is simulated seconds""")

    def __post_init__(self) -> None:
        validate_params(self)


RECOVERY_STAGES = ("escape", "lookahead", "replan")
"""Recovery stages tried in turn on each stuck event: "escape" turns in place toward the free
straight line (static map and movers where they are now) whose end is nearest the look-ahead
point and drives along it; "lookahead" pushes the look-ahead further along the path; "replan"
asks the caller for a new global path from here."""
