"""Two of the paper's coping strategies for internal uncertainty (Sec 4.6.1) that act on the next
global plan, as the simulator's re-plans use them.

* **The dynamic error coefficient beta** (Sec 4.6.1: "correction of turning costs using the dynamic
  error coefficient beta based on historical motion data, C'(n) = beta x C(n)"). The paper gives
  no formula; ours: while the robot turns (``|omega| >= turn_threshold_radps``) it measures its
  own deviation from the path it tracks (from its pose estimate: what the robot can know), and
  ``beta = clip(1 + mean deviation / beta_ref_m, 1, beta_max)``; a re-plan then weighs adaptive
  A*'s heading penalty (Eq 6) by beta, so a robot that turns badly plans fewer turns.
* **A lower heuristic weight when the sensors' confidence is low** (Sec 4.6.1: "decreasing 1 + r/R
  from 2 to 1.2"): the stage weight becomes 1 + 0.2 r/R (2 -> 1.2 at the start), a search closer
  to plain A* (shorter paths, less greedy). Confidence is low when the robot's bound on its pose
  and range errors (the safety filter's ``pose_error_m + range_error_m``, or a state estimator's)
  reaches ``confidence_threshold_m``.

Both are off by default (the paper's pipeline); :class:`ReplanAdvice` switches them.

:func:`coping_setup` is what a robot under known disturbances tracks with unless told otherwise
(the front door's :func:`core.api.track`): every strategy at once, the robustness sweep's ``all``
variant, with the safety filter's bounds from the disturbances.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from ..params import param, validate_params

__all__ = ["ReplanAdvice", "TurnDeviation", "SPEED_CHANGE_WEIGHT", "coping_setup", "widen_filter"]

SPEED_CHANGE_WEIGHT = 0.3
"""Weight of the speed-change penalty (``DwaParams.w_speed_change``) when every strategy is on
(ours; the paper gives none)."""


@dataclass(frozen=True)
class ReplanAdvice:
    """Which Sec 4.6.1 strategies the re-plans use, and their constants (units in the field docs)."""

    beta: bool = param(
        False, source="Sec 4.6.1",
        doc="""Weigh adaptive A*'s heading cost by the measured dynamic error coefficient beta (C' = beta C).""")
    beta_ref_m: float = param(
        0.04, unit="m", lo=0.0, lo_open=True, hi=10.0,
        doc="""Mean turning deviation [m] at which beta is 2 (the middle of the paper's 3-5 cm). Ours.""",
        why="""a turning deviation of metres is no path following""")
    beta_max: float = param(3.0, lo=1.0, hi=100.0, doc="""Largest beta. Ours.""",
        why="""a heading cost a hundred times the paper's""")
    turn_threshold_radps: float = param(
        0.3, unit="rad/s", lo=0.0, lo_open=True, hi=100.0,
        doc="""|omega| [rad/s] from which a control step counts as turning.""",
        why="""faster than any robot turns""")
    low_confidence: bool = param(
        False, source="Sec 4.6.1",
        doc="""Lower the stage weight's gain to ``low_confidence_gain`` while the sensors' confidence is low.""")
    low_confidence_gain: float = param(
        0.2, lo=0.0, lo_open=True, hi=100.0, source="Sec 4.6.1",
        doc="""Gain k of 1 + k r/R when confidence is low: 0.2 makes the start weight 1.2 (paper: 2 -> 1.2).""",
        why="""a stage weight a hundred times the distance cost""")
    confidence_threshold_m: float = param(
        0.05, unit="m", lo=0.0, hi=1000.0,
        doc="""Pose + range error bound [m] from which the sensors' confidence counts as low. Ours.""",
        why="""beyond any map""")

    def __post_init__(self) -> None:
        validate_params(self)

    @property
    def active(self) -> bool:
        return self.beta or self.low_confidence


class TurnDeviation:
    """The robot's measured deviation from its path while turning (the history beta comes from)."""

    def __init__(self) -> None:
        self.total_m = 0.0
        self.n = 0

    def add(self, deviation_m: float, omega_radps: float, advice: ReplanAdvice) -> None:
        """One control step: its deviation [m] from the tracked path and its turn rate [rad/s]."""
        if abs(omega_radps) >= advice.turn_threshold_radps:
            self.total_m += abs(float(deviation_m))
            self.n += 1

    @property
    def mean_m(self) -> float:
        """Mean deviation [m] over the turning steps (0 before any)."""
        return self.total_m / self.n if self.n else 0.0

    def beta(self, advice: ReplanAdvice) -> float:
        """``clip(1 + mean / beta_ref_m, 1, beta_max)``."""
        return min(advice.beta_max, max(1.0, 1.0 + self.mean_m / advice.beta_ref_m))


def widen_filter(dwa: Any, disturbances: Any, *, resolution_m: float) -> Any:
    """``dwa`` (a :class:`~core.control.dwa.DwaParams`) with each safety-filter bound at least what
    ``disturbances`` demand (:func:`~core.control.safety_filter.bounds_for`): a bound given wider
    is kept, none is left narrower than the robot's own disturbances. Unchanged with the filter off."""
    if not dwa.safety_filter:
        return dwa
    from .safety_filter import SafetyFilterParams, bounds_for

    given = dwa.filter
    need = bounds_for(disturbances, resolution_m=float(resolution_m), base=given)
    widest = {f.name: max(getattr(given, f.name), getattr(need, f.name)) for f in dataclasses.fields(SafetyFilterParams)
              if f.name not in ("max_checks",)}
    return dwa.with_filter(dataclasses.replace(given, **widest))


def coping_setup(disturbances: Any, *, resolution_m: float, dwa: Any = None) -> tuple[Any, ReplanAdvice, Any]:
    """``(dwa, advice, estimator)`` for tracking under ``disturbances`` (a
    :class:`~core.control.disturbances.Disturbances`) on a map of ``resolution_m`` cells.

    Without ``dwa``: every Sec 4.6 strategy (the robustness sweep's ``all`` variant): the safety
    filter with the disturbances' bounds and the known actuation delay compensated, the
    speed-change penalty, beta and the lower heuristic weight for re-plans, and the EKF told the
    disturbances' slip and localiser bounds (:func:`~core.control.estimation.ekf_for`; it replaces only a noisy localiser). With
    ``dwa``: that DWA, its safety filter's bounds widened to the disturbances' (:func:`widen_filter`),
    the paper's re-plans and the localiser as it is."""
    if dwa is None:
        from .dwa import DwaParams
        from .estimation import ekf_for

        base = DwaParams(latency_steps=int(disturbances.actuation.delay_steps), w_speed_change=SPEED_CHANGE_WEIGHT)
        return (widen_filter(base, disturbances, resolution_m=resolution_m),
                ReplanAdvice(beta=True, low_confidence=True), ekf_for(disturbances))
    return widen_filter(dwa, disturbances, resolution_m=resolution_m), ReplanAdvice(), None
